"""A DroneCAN autopilot for actemu's DroneCAN node: a pydronecan node
(node id 10) that asks for GetNodeInfo, lists the parameters with
param.GetSet (by index, by name, and one refused set), drives two actuators with
uavcan.equipment.actuator.ArrayCommand in phases, sends refused commands and
malformed transfers (as a second autopilot, node 11, frame by frame), and
prints every Status and NodeStatus it receives from the target as one JSON
object per line, then a summary line.

    autopilot.py IFACE TARGET_NODE_ID

Phases (50 Hz ArrayCommand, actuator ids 0 and 1):
    p1   0: POSITION 0.05 rad,  1: UNITLESS -0.5   (1.5 s)
    bad  refused commands, then malformed transfers (no value 0.15 may ever apply)
    p2   0: UNITLESS 0.25,      1: POSITION 0.02   (1.5 s)
"""
import json
import math
import sys
import time

import dronecan
from dronecan import transport, uavcan

IFACE, TARGET = sys.argv[1], int(sys.argv[2])
Cmd = uavcan.equipment.actuator.Command
UNITLESS, POSITION, FORCE = 0, 1, 2

# pydronecan's own SocketCAN driver: make_node picks its python-can driver,
# whose flush_tx_buffer raises NotImplementedError on python-can 4.6's
# socketcan bus.
node = dronecan.node.Node(dronecan.driver.SocketCAN(IFACE), node_id=10)
phase = "start"


def emit(**kw):
    print(json.dumps(kw), flush=True)


def on_status(e):
    if e.transfer.source_node_id == TARGET:
        m = e.message
        emit(kind="status", phase=phase, id=m.actuator_id, position=m.position,
             force=m.force, speed=m.speed, power=m.power_rating_pct)


def on_node_status(e):
    if e.transfer.source_node_id == TARGET:
        m = e.message
        emit(kind="node_status", phase=phase, health=m.health, mode=m.mode,
             uptime=m.uptime_sec, vssc=m.vendor_specific_status_code)


node.add_handler(uavcan.equipment.actuator.Status, on_status)
node.add_handler(uavcan.protocol.NodeStatus, on_node_status)


def spin_for(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        node.spin(min(0.005, max(0.0, end - time.monotonic())))


def array(cmds):
    return uavcan.equipment.actuator.ArrayCommand(
        commands=[Cmd(actuator_id=a, command_type=t, command_value=v) for a, t, v in cmds])


# Requests sent, per service (a retry is a second request).
requests = {"node_info": 0, "param": 0}

# GetNodeInfo, retried until answered (60 s).
info = []
deadline = time.monotonic() + 60
while not info:
    assert time.monotonic() < deadline, "no GetNodeInfo response in 60 s"
    requests["node_info"] += 1
    node.request(uavcan.protocol.GetNodeInfo.Request(), TARGET,
                 lambda e: e is not None and info.append(e.response), timeout=2)
    spin_for(2.0)
r = info[0]


def call(req):
    """One service call to the target, answered within 2 s (retried)."""
    got = []
    for _ in range(10):
        requests["param"] += 1
        node.request(req, TARGET, lambda e: e is not None and got.append(e.response), timeout=2)
        end = time.monotonic() + 2.0
        while not got and time.monotonic() < end:
            node.spin(0.005)
        if got:
            return got[0]
    raise AssertionError(f"no response to {req}")


def value_of(v):
    field = dronecan.get_active_union_field(v)
    return None if field == "empty" else getattr(v, field)


P = uavcan.protocol.param
# Every parameter by index, until the empty name that ends the list.
for i in range(64):
    p = call(P.GetSet.Request(index=i))
    name = p.name.decode()
    emit(kind="param", index=i, name=name, value=value_of(p.value), default=value_of(p.default_value),
         max=value_of(p.max_value), min=value_of(p.min_value))
    if not name:
        break
p = call(P.GetSet.Request(name=list(b"tvc_pitch.travel_rad")))
emit(kind="param_by_name", name=p.name.decode(), value=value_of(p.value))
p = call(P.GetSet.Request(name=list(b"node_id"), value=P.Value(integer_value=7)))
emit(kind="param_set", name=p.name.decode(), value=value_of(p.value))
emit(kind="node_info", name=r.name.decode(), unique_id=bytes(list(r.hardware_version.unique_id)).hex(),
     sw=[r.software_version.major, r.software_version.minor], uptime=r.status.uptime_sec,
     mode=r.status.mode, health=r.status.health)

sent = {}


def drive(name, cmds, seconds):
    global phase
    phase = name
    n = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        node.broadcast(array(cmds))
        n += 1
        spin_for(0.02)
    sent[name] = n


drive("p1", [(0, POSITION, 0.05), (1, UNITLESS, -0.5)], 1.5)

phase = "bad"
# Refused commands, each its own transfer from node 10.
for cmds in ([(0, FORCE, 1.0)], [(1, POSITION, math.nan)], [(0, UNITLESS, 1.5)], [(7, POSITION, 0.3)]):
    node.broadcast(array(cmds))
    spin_for(0.02)

# Malformed transfers from node 11, frame by frame: 2 commands = 8 bytes,
# so 2 frames (CRC + 5 bytes, then 3 bytes).
poison = array([(0, POSITION, 0.15), (1, POSITION, 0.15)])


def frames(tid):
    t = transport.Transfer(transfer_id=tid, source_node_id=11, payload=poison, transfer_priority=16)
    return [(f.message_id, bytearray(f.bytes)) for f in t.to_frames()]


def send(frame):
    node.can_driver.send(frame[0], bytes(frame[1]), extended=True)


f = frames(1)
f[0][1][0] ^= 0xFF  # the transfer CRC
send(f[0]); send(f[1])
f = frames(2)
f[1][1][-1] ^= 0x20  # the toggle of the second frame
send(f[0]); send(f[1])
f = frames(3)
send(f[0])  # truncated: the end never comes
spin_for(1.5)  # past the node's 1 s transfer timeout
f = frames(4)
send(f[1])  # an end without its start
spin_for(0.1)

drive("p2", [(0, UNITLESS, 0.25), (1, POSITION, 0.02)], 1.5)
phase = "end"
spin_for(1.5)  # a NodeStatus after the refused input
emit(kind="summary", sent=sent, transfers=sum(sent.values()), node_info_requests=requests["node_info"],
     param_requests=requests["param"])
node.close()
