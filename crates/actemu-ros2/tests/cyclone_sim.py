"""A vehicle simulator driving actemu in lockstep: Eclipse Cyclone DDS (Python).

actemu runs with ``[ros2] clock = "follow"`` (``actemu run --lockstep``). For
each step k this simulator sends the inputs scheduled for that step on
``~/commands`` and ``~/load_torque`` (reliable, and waits until actemu has
acknowledged them), publishes ``/clock`` = k·dt, and waits for the
``~/joint_states`` stamped k·dt before it goes on, as a co-simulation that
reads δ back each step does. It prints one line per step,
``state=<k>:<position repr>,...`` (Python's repr round-trips float64
exactly), then ``steps=<n>``.

usage: cyclone_sim.py <prefix without leading slash> <names,comma,separated>
                      <dt_ns> <steps> <schedule>
schedule: ``k:c0/c1/...:l0/l1/...;k:...`` commands and load torques per step.
Needs CYCLONEDDS_URI set to use lo with multicast; runs only in a netns.
"""
import os
import sys
import time
from dataclasses import dataclass

import cyclonedds.idl.annotations as annotate
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cyclone_peer import (  # noqa: E402
    Float64MultiArray,
    JointState,
    MultiArrayLayout,
    Time,
)


@dataclass
@annotate.final
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


DEADLINE_S = 60.0


def wait_until(what, cond):
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > DEADLINE_S:
            sys.exit(f"timed out waiting for {what}")
        time.sleep(0.01)


def main():
    prefix, names = sys.argv[1], sys.argv[2].split(",")
    dt_ns, steps = int(sys.argv[3]), int(sys.argv[4])
    schedule = {}
    for item in filter(None, sys.argv[5].split(";")):
        k, cmds, loads = item.split(":")
        schedule[int(k)] = ([float(v) for v in cmds.split("/")], [float(v) for v in loads.split("/")])
    dp = DomainParticipant(0)
    rel = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.History.KeepLast(10),
    )
    states_q = Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=1)),
        Policy.History.KeepAll,
    )
    cmd_w = DataWriter(dp, Topic(dp, f"rt/{prefix}/commands", Float64MultiArray), qos=rel)
    load_w = DataWriter(dp, Topic(dp, f"rt/{prefix}/load_torque", Float64MultiArray), qos=rel)
    clock_w = DataWriter(dp, Topic(dp, "rt/clock", Clock), qos=rel)
    js_r = DataReader(dp, Topic(dp, f"rt/{prefix}/joint_states", JointState), qos=states_q)
    for what, ent in [("commands", cmd_w), ("load_torque", load_w), ("clock", clock_w)]:
        wait_until(f"actemu's {what} reader", lambda e=ent: len(e.get_matched_subscriptions()) > 0)
    wait_until("actemu's joint_states writer", lambda: len(js_r.get_matched_publications()) > 0)

    def send_clock(k):
        ns = k * dt_ns
        clock_w.write(Clock(Time(ns // 1_000_000_000, ns % 1_000_000_000)))

    seen = {}
    for k in range(steps):
        if k in schedule:
            cmds, loads = schedule[k]
            cmd_w.write(Float64MultiArray(MultiArrayLayout([], 0), cmds))
            load_w.write(Float64MultiArray(MultiArrayLayout([], 0), loads))
            # Delivered (acknowledged by actemu's readers) before the clock
            # that releases step k.
            if not (cmd_w.wait_for_acks(duration(seconds=30)) and load_w.wait_for_acks(duration(seconds=30))):
                sys.exit(f"step {k}: inputs not acknowledged")
        send_clock(k)
        t0 = last_clock = time.monotonic()
        while k not in seen:
            for s in js_r.take(N=100):
                if isinstance(s, InvalidSample):
                    continue
                tick = (s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec) // dt_ns
                if tick in seen:
                    sys.exit(f"tick {tick} received twice")
                if tick > k:
                    sys.exit(f"tick {tick} arrived while the clock was at step {k}")
                seen[tick] = list(s.position)
            now = time.monotonic()
            if now - t0 > DEADLINE_S:
                sys.exit(f"step {k}: no state stamped {k * dt_ns} ns")
            # /clock is best-effort on actemu's side: say it again while
            # waiting (a simulator publishes its clock continuously).
            if now - last_clock > 0.2:
                send_clock(k)
                last_clock = now
            time.sleep(0.0002)
        print(f"state={k}:" + ",".join(repr(v) for v in seen[k]))
    print(f"steps={steps}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
