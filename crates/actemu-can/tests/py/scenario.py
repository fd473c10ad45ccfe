"""A foreign CAN peer that plays a script against an actemu rig: good
frames encoded with cantools from the rig's DBC, raw (malformed) frames,
and waits paced by the state frames it receives (never by the clock).

Usage: scenario.py RIG.dbc IFACE SCRIPT

SCRIPT, one step per line:
  cmd NAME VALUE COUNTER [hold]  encode NAME_CMD (delta_cmd, counter, mode)
                                 with cantools and send it
  raw ID HEX [fd]                send a raw frame (11-bit hex id, hex
                                 payload; fd: as a CAN FD frame)
  states NAME N                  read until N more NAME_STATE frames came
  echo NAME C                    read until a NAME_STATE frame echoes C

Every wait gives up after 60 s (a stuck run: exit 1, saying what it waited
for and what it saw). Prints one JSON line per state frame received:
{"name": NAME, "raw": hex, "signals": {...}} (decoded by cantools), then
{"done": true, "sent": frames sent}.
"""
import json
import sys
import time

import can
import cantools

dbc, iface, script = sys.argv[1:4]
db = cantools.database.load_file(dbc)
states = {m.frame_id: m for m in db.messages if m.name.endswith("_STATE")}
bus = can.Bus(interface="socketcan", channel=iface, fd=True,
              can_filters=[{"can_id": i, "can_mask": 0x7FF} for i in states])
out = []
sent = 0


def read_until(what, done):
    """Reads state frames until done(name, signals) is true (60 s)."""
    deadline = time.monotonic() + 60.0
    last = None
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            sys.exit(f"scenario.py: no {what} within 60 s (last state: {last})")
        m = bus.recv(timeout=min(left, 1.0))
        if m is None or m.arbitration_id not in states:
            continue
        msg = states[m.arbitration_id]
        name = msg.name[: -len("_STATE")]
        sig = {k: float(v) for k, v in
               msg.decode(m.data, decode_choices=False).items()}
        out.append({"name": name, "raw": m.data.hex(), "signals": sig})
        last = out[-1]
        if done(name, sig):
            return


for line in open(script):
    words = line.split()
    if not words or words[0].startswith("#"):
        continue
    op = words[0]
    if op == "cmd":
        name, value, counter = words[1], float(words[2]), int(words[3])
        msg = db.get_message_by_name(f"{name}_CMD")
        signals = {f"{name}_delta_cmd": value, f"{name}_cmd_counter": counter}
        if any(s.name == f"{name}_mode" for s in msg.signals):
            signals[f"{name}_mode"] = 1 if words[4:] == ["hold"] else 0
        data = msg.encode(signals)
        bus.send(can.Message(arbitration_id=msg.frame_id, data=data,
                             is_extended_id=False))
        sent += 1
    elif op == "raw":
        fd = words[3:] == ["fd"]
        bus.send(can.Message(arbitration_id=int(words[1], 16),
                             data=bytes.fromhex(words[2]),
                             is_extended_id=False, is_fd=fd))
        sent += 1
    elif op == "states":
        name, n = words[1], int(words[2])
        seen = [0]

        def count(got, _sig, name=name, n=n, seen=seen):
            seen[0] += got == name
            return seen[0] >= n
        read_until(f"{n} {name} states", count)
    elif op == "echo":
        name, c = words[1], int(words[2])
        read_until(f"{name} echo {c}",
                   lambda got, sig, name=name, c=c:
                   got == name and sig[f"{name}_cmd_echo"] == c)
    else:
        sys.exit(f"scenario.py: unknown step {line!r}")

for o in out:
    print(json.dumps(o))
print(json.dumps({"done": True, "sent": sent}))
bus.shutdown()
