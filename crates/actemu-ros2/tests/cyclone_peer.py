"""A foreign DDS peer for the actemu ROS 2 port: Eclipse Cyclone DDS (Python).

Uses the ROS 2 DDS names directly: topics ``rt/<ns>/<node>/...`` and types
``<pkg>::msg::dds_::<Type>_``; types are ``final`` (XCDR1, as RustDDS speaks).
Reads joint states and dynamic joint states, sends a constant command on
``~/commands`` until the states carry it (and at least MIN_STATES of each
kind arrived; DEADLINE_S at most) and prints ``key=value`` lines for the
test (``done=True`` when the events happened).

usage: cyclone_peer.py <ns/node without leading slash> <names,comma,separated>
Needs CYCLONEDDS_URI set to use lo with multicast; runs only in a netns.
"""
import sys
import time
from dataclasses import dataclass

import cyclonedds.idl.annotations as annotate
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint32
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str
    size: uint32
    stride: uint32


@dataclass
@annotate.final
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: sequence[MultiArrayDimension]
    data_offset: uint32


@dataclass
@annotate.final
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout
    data: sequence[float64]


@dataclass
@annotate.final
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
@annotate.final
class InterfaceValue(IdlStruct, typename="control_msgs::msg::dds_::InterfaceValue_"):
    interface_names: sequence[str]
    values: sequence[float64]


@dataclass
@annotate.final
class DynamicJointState(IdlStruct, typename="control_msgs::msg::dds_::DynamicJointState_"):
    header: Header
    joint_names: sequence[str]
    interface_values: sequence[InterfaceValue]


MIN_STATES = 150
DEADLINE_S = 60.0


def main():
    prefix, names = sys.argv[1], sys.argv[2].split(",")
    n = len(names)
    dp = DomainParticipant(0)
    be = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
    rel = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.History.KeepLast(10))
    js_r = DataReader(dp, Topic(dp, f"rt/{prefix}/joint_states", JointState), qos=be)
    djs_r = DataReader(dp, Topic(dp, f"rt/{prefix}/dynamic_joint_states", DynamicJointState), qos=be)
    cmd_w = DataWriter(dp, Topic(dp, f"rt/{prefix}/commands", Float64MultiArray), qos=rel)
    sent = [0.02 * (1 if ch % 2 == 0 else -1) * (ch + 1) for ch in range(n)]
    counts = {"joint_states": 0, "dynamic_joint_states": 0}
    last_js = last_djs = None
    first_state = None

    def done():
        # The events the test needs, not a count in a time window: enough
        # states of both kinds, and the latest ones carry the command (the
        # command applied, the position within 5 % of it).
        if last_js is None or last_djs is None:
            return False
        if min(counts.values()) < MIN_STATES:
            return False
        ifs = last_djs.interface_values
        ci = list(ifs[0].interface_names).index("command")
        applied = all(iv.values[ci] == sent[c] for c, iv in enumerate(ifs))
        near = all(abs(p - sent[c]) < 0.05 * abs(sent[c]) for c, p in enumerate(last_js.position))
        return applied and near

    t0 = time.monotonic()
    # A generous deadline (a loaded 2-core machine); the loop ends on the
    # event long before it.
    while time.monotonic() - t0 < DEADLINE_S and not done():
        if first_state is not None:
            # Reliable, keep-last: resent until the states carry it.
            cmd_w.write(Float64MultiArray(MultiArrayLayout([], 0), sent))
        for s in js_r.take(N=200):
            if isinstance(s, InvalidSample):
                continue
            counts["joint_states"] += 1
            last_js = s
            first_state = first_state or time.monotonic()
        for s in djs_r.take(N=200):
            if isinstance(s, InvalidSample):
                continue
            counts["dynamic_joint_states"] += 1
            last_djs = s
        time.sleep(0.01)
    print(f"done={done()}")
    print(f"seconds={time.monotonic() - t0:.2f}")
    for k, v in counts.items():
        print(f"{k}={v}")
    print("names=" + ",".join(last_js.name))
    print("sent=" + ",".join(repr(v) for v in sent))
    print("last_position=" + ",".join(repr(v) for v in last_js.position))
    ifs = last_djs.interface_values
    print("interfaces=" + ",".join(ifs[0].interface_names))
    ci = list(ifs[0].interface_names).index("command")
    print("last_command=" + ",".join(repr(iv.values[ci]) for iv in ifs))


if __name__ == "__main__":
    main()
