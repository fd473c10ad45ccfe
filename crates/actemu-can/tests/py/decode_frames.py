"""Loads a DBC exported by actemu-can and decodes frames given as hex.

Usage: decode_frames.py RIG.dbc FRAMES.txt
FRAMES.txt: one frame per line, `<id hex> <data hex>`; the id as on the
wire (extended ids without the DBC's bit 31). Prints one JSON object per
frame: {"message": name, "is_fd": bool, "signals": {name: value}}, with
VAL_ tables kept as their numeric values (decode_choices=False).
"""
import json
import sys

import cantools

db = cantools.database.load_file(sys.argv[1])
for line in open(sys.argv[2]):
    ident, data = line.split()
    try:
        msg = db.get_message_by_frame_id(int(ident, 16))
    except KeyError:
        # cantools 45 keys 29-bit messages by the DBC id (bit 31 set).
        msg = db.get_message_by_frame_id(int(ident, 16) | 0x80000000)
        assert msg.is_extended_frame
    sig = msg.decode(bytes.fromhex(data), decode_choices=False, scaling=True)
    print(json.dumps({"message": msg.name, "is_fd": msg.is_fd,
                      "cycle_time": msg.cycle_time,
                      "signals": {k: float(v) for k, v in sig.items()}}))
