"""Writes the DroneCAN transport vectors the actemu-can unit tests check
against (tests/data/dronecan_vectors.txt), produced by pydronecan itself:
frames from pydronecan's Transfer.to_frames, CRCs from its DSDL parser.

    python tests/py/dronecan_vectors.py > tests/data/dronecan_vectors.txt

Line formats (hex, no 0x):
    crc <full type name> <data type id> <signature> <base crc>
    frame <vector name> <29-bit can id> <data bytes>
    payload <vector name> <payload bytes, before the transfer CRC>
"""
import math

import dronecan
from dronecan import transport, uavcan

def frames(name, msg, tid, src, dest=None, prio=16, request=None):
    service = request is not None
    t = transport.Transfer(
        transfer_id=tid,
        source_node_id=src,
        dest_node_id=dest,
        payload=msg,
        transfer_priority=prio,
        request_not_response=bool(request),
        service_not_message=service,
    )
    print(f"payload {name} {bytes(t.payload).hex()}")
    for f in t.to_frames():
        print(f"frame {name} {f.message_id:08x} {bytes(f.bytes).hex()}")

for n in [
    "uavcan.protocol.NodeStatus",
    "uavcan.protocol.GetNodeInfo",
    "uavcan.equipment.actuator.ArrayCommand",
    "uavcan.equipment.actuator.Status",
]:
    t = dronecan.TYPENAMES[n]
    print(f"crc {n} {t.default_dtid} {t.get_data_type_signature():016x} {t.base_crc:04x}")

ns = uavcan.protocol.NodeStatus(uptime_sec=123456, health=1, mode=0, sub_mode=5,
                                vendor_specific_status_code=0xBEEF)
frames("node_status", ns, tid=5, src=42, prio=20)

Cmd = uavcan.equipment.actuator.Command
def array(cmds):
    return uavcan.equipment.actuator.ArrayCommand(
        commands=[Cmd(actuator_id=a, command_type=t, command_value=v) for a, t, v in cmds])

frames("array_1", array([(3, 1, 0.25)]), tid=0, src=10)
frames("array_3", array([(0, 1, 0.1), (1, 0, -0.5), (2, 2, 3.0)]), tid=31, src=10)
frames("array_15", array([(i, i % 5, (i - 7) / 8.0) for i in range(15)]), tid=17, src=127)
frames("array_nonfinite", array([(0, 1, math.nan), (1, 1, math.inf), (2, 0, -math.inf), (3, 1, 70000.0)]),
       tid=2, src=10)

st = uavcan.equipment.actuator.Status(actuator_id=3, position=0.25, force=-1.5, speed=2.0,
                                      power_rating_pct=127)
frames("status", st, tid=9, src=42)
st = uavcan.equipment.actuator.Status(actuator_id=200, position=math.nan, force=65504.0,
                                      speed=-0.001, power_rating_pct=42)
frames("status_nan", st, tid=31, src=1, prio=31)

req = uavcan.protocol.GetNodeInfo.Request()
frames("gni_request", req, tid=7, src=10, dest=42, prio=30, request=True)
resp = uavcan.protocol.GetNodeInfo.Response()
resp.status = uavcan.protocol.NodeStatus(uptime_sec=77, health=0, mode=0, sub_mode=0,
                                         vendor_specific_status_code=0)
resp.software_version.major = 0
resp.software_version.minor = 4
resp.software_version.optional_field_flags = 0
resp.hardware_version.unique_id = list(range(16))
resp.name = list(b"org.actemu.stage1")
frames("gni_response", resp, tid=7, src=42, dest=10, prio=30, request=False)

# uavcan.protocol.param.GetSet (service 11): requests by index and by name
# (a set, too), and responses with integer, real and empty values.
t = dronecan.TYPENAMES["uavcan.protocol.param.GetSet"]
print(f"crc uavcan.protocol.param.GetSet {t.default_dtid} {t.get_data_type_signature():016x} {t.base_crc:04x}")
P = uavcan.protocol.param
frames("getset_req_index", P.GetSet.Request(index=1234), tid=3, src=10, dest=42, prio=30, request=True)
frames("getset_req_name", P.GetSet.Request(index=0, name=list(b"tvc_pitch.travel_rad")), tid=4, src=10,
       dest=42, prio=30, request=True)
frames("getset_req_set", P.GetSet.Request(index=0, value=P.Value(real_value=0.5), name=list(b"node_id")),
       tid=5, src=10, dest=42, prio=30, request=True)
r = P.GetSet.Response(name=list(b"tvc_pitch.actuator_id"))
r.value = P.Value(integer_value=1)
r.default_value = P.Value(integer_value=1)
r.max_value = P.NumericValue(integer_value=255)
r.min_value = P.NumericValue(integer_value=0)
frames("getset_resp_int", r, tid=3, src=42, dest=10, prio=30, request=False)
r = P.GetSet.Response(name=list(b"tvc_pitch.travel_rad"))
r.value = P.Value(real_value=0.17453292519943295)
r.default_value = P.Value(real_value=0.17453292519943295)
frames("getset_resp_real", r, tid=4, src=42, dest=10, prio=30, request=False)
frames("getset_resp_empty", P.GetSet.Response(), tid=6, src=42, dest=10, prio=30, request=False)
