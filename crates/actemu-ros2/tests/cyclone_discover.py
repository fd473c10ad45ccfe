"""Does an Eclipse Cyclone DDS participant discover the actemu node?

Subscribes (best-effort) to ``rt/<prefix>/joint_states`` on a domain and
counts the samples that arrive, until ``min_states`` arrived, the stop file
exists, or the deadline passed; prints ``seen=<n>`` and ``first_s=<seconds
to the first sample, or -1>``.

usage: cyclone_discover.py <prefix without leading slash> <domain> <min_states> <deadline_s> [stop_file]
Needs CYCLONEDDS_URI naming the interface to use; runs only in a private netns.
"""
import os
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cyclone_peer import JointState  # noqa: E402


def main():
    prefix, domain = sys.argv[1], int(sys.argv[2])
    min_states, deadline = int(sys.argv[3]), float(sys.argv[4])
    stop_file = sys.argv[5] if len(sys.argv) > 5 else None
    dp = DomainParticipant(domain)
    be = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
    r = DataReader(dp, Topic(dp, f"rt/{prefix}/joint_states", JointState), qos=be)
    seen, first = 0, -1.0
    t0 = time.monotonic()
    while time.monotonic() - t0 < deadline and seen < min_states:
        if stop_file and os.path.exists(stop_file):
            break
        for s in r.take(N=100):
            if isinstance(s, InvalidSample):
                continue
            seen += 1
            if first < 0:
                first = time.monotonic() - t0
        time.sleep(0.01)
    print(f"seen={seen}")
    print(f"first_s={first:.3f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
