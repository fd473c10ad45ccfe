"""A slow subscriber of a free-running actemu lockstep run: Eclipse Cyclone DDS (Python).

Subscribes reliable, keep-all, with room for only MAX_SAMPLES unread samples
(so Cyclone withholds its acknowledgments while the reader is full: the
back-pressure actemu must follow), to ``~/joint_states`` and ``/clock``;
takes a few samples at a time with a pause, until ``expected`` distinct
ticks arrived or the deadline passed. Prints ``first=``, ``last=``,
``distinct=``, ``duplicates=``, ``missing=`` (ticks absent between first and
last) and ``clocks=``.

usage: cyclone_collect.py <prefix without leading slash> <dt_ns> <expected>
Needs CYCLONEDDS_URI set to use lo with multicast; runs only in a netns.
"""
import os
import sys
import time

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.internal import InvalidSample
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cyclone_peer import JointState  # noqa: E402
from cyclone_sim import Clock  # noqa: E402

MAX_SAMPLES = 16
DEADLINE_S = 120.0


def main():
    prefix, dt_ns, expected = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    dp = DomainParticipant(0)
    q = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.History.KeepAll,
        Policy.ResourceLimits(max_samples=MAX_SAMPLES, max_instances=1, max_samples_per_instance=MAX_SAMPLES),
    )
    js_r = DataReader(dp, Topic(dp, f"rt/{prefix}/joint_states", JointState), qos=q)
    clock_r = DataReader(
        dp,
        Topic(dp, "rt/clock", Clock),
        qos=Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(1)),
    )
    ticks, dups, clocks = set(), 0, 0
    t0 = time.monotonic()
    while len(ticks) < expected and time.monotonic() - t0 < DEADLINE_S:
        for s in js_r.take(N=4):
            if isinstance(s, InvalidSample):
                continue
            k = (s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec) // dt_ns
            if k in ticks:
                dups += 1
            ticks.add(k)
        clocks += sum(1 for s in clock_r.take(N=100) if not isinstance(s, InvalidSample))
        # Slower than the emulator: its window fills and it must wait.
        time.sleep(0.002)
    first, last = (min(ticks), max(ticks)) if ticks else (-1, -1)
    print(f"first={first}")
    print(f"last={last}")
    print(f"distinct={len(ticks)}")
    print(f"duplicates={dups}")
    print(f"missing={(last - first + 1) - len(ticks) if ticks else 0}")
    print(f"clocks={clocks}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
