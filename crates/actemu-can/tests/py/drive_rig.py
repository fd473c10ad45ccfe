"""A foreign CAN peer: drives actuator 0 of an actemu rig through the DBC.

Usage: drive_rig.py RIG.dbc IFACE NAME DELTA_CMD SECONDS
Sends NAME_CMD (delta_cmd = DELTA_CMD, rolling counter) about every ms
for at least SECONDS and until the decoded delta has settled within 2e-3
of DELTA_CMD (a 60 s deadline: on a loaded one-CPU guest the rig runs
slower than the wall clock), encoding with cantools, reads NAME_STATE frames with
python-can and decodes them with cantools. Prints one JSON line per state
frame received after the first 100 ms: {"raw": hex, "signals": {...}},
then a summary line {"sent": N, "last_counter": c}.
"""
import json
import sys
import time

import can
import cantools

dbc, iface, name, value, seconds = sys.argv[1:6]
db = cantools.database.load_file(dbc)
cmd = db.get_message_by_name(f"{name}_CMD")
state = db.get_message_by_name(f"{name}_STATE")
bus = can.Bus(interface="socketcan", channel=iface, fd=True,
              can_filters=[{"can_id": state.frame_id, "can_mask": 0x7FF}])
counter_bits = cmd.get_signal_by_name(f"{name}_cmd_counter").length
sent = 0
t0 = time.monotonic()
out = []
settled = False
while True:
    elapsed = time.monotonic() - t0
    if (elapsed >= float(seconds) and settled) or elapsed > 60.0:
        break
    c = sent % (1 << counter_bits)
    data = cmd.encode({f"{name}_delta_cmd": float(value), f"{name}_cmd_counter": c})
    bus.send(can.Message(arbitration_id=cmd.frame_id, data=data, is_extended_id=False))
    sent += 1
    deadline = time.monotonic() + 0.001
    while (left := deadline - time.monotonic()) > 0:
        m = bus.recv(timeout=left)
        if m is not None and time.monotonic() - t0 > 0.1:
            sig = state.decode(m.data, decode_choices=False)
            out.append({"raw": m.data.hex(), "signals": {k: float(v) for k, v in sig.items()}})
            settled = abs(float(sig[f"{name}_delta"]) - float(value)) < 2e-3
for o in out:
    print(json.dumps(o))
print(json.dumps({"sent": sent, "last_counter": (sent - 1) % (1 << counter_bits)}))
bus.shutdown()
