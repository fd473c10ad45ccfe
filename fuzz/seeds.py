#!/usr/bin/env python3
"""Writes the seed inputs of every fuzz target into fuzz/seeds/<target>/.

The seeds are real inputs: the shipped .Inp file and rigs, the profiles of
the tests, the CDR vectors of actemu-msgs (encoded by rosbags), CAN frames
and iceoryx2 payloads laid out as the wire tables in the crates' docs say,
and the messages of a small log recorded by `actemu sim` (given with
--log). `run.sh` minimizes them with the fuzzers' findings into
fuzz/corpus/<target>/, which is what is committed.
"""
import argparse
import json
import math
import pathlib
import re
import struct

ROOT = pathlib.Path(__file__).resolve().parent.parent
OUT = ROOT / "fuzz" / "seeds"


def put(target, name, data):
    d = OUT / target
    d.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    (d / name).write_bytes(data)


def inp_seeds():
    text = (ROOT / "launch-configs/models/actor_models.inp").read_text()
    put("inp", "actor_models.inp", text)
    lines = text.splitlines(keepends=True)
    starts = [i for i, l in enumerate(lines)
              if l.startswith(("ACTUATOR INPUT DATA", "BATCH MODE", "CONVERT TO MATLAB"))]
    for n, (a, b) in enumerate(zip(starts, starts[1:] + [len(lines)])):
        put("inp", f"block-{n:02}.inp", "".join(lines[a:b]))


def rig_seeds():
    for p in sorted((ROOT / "launch-configs").glob("*.toml")):
        put("rig", p.name, p.read_text())
    # Inline models (no .Inp file), every port section and effect.
    put("rig", "inline.toml", """\
[rig]
name = "inline"
rate_hz = 1000
seed = 7

[[actuator]]
name = "fin"
model = { type = "simple", kc = 9.57, ka = 4.72, ksv = 0.325, kact = 2.34e6, klod = 3.6e6, kbck = 8.4e6, r = 0.3, jl = 3.9333, kg = 0.0, bg = 8.3333, kfb = 32.64, compensator = [0] }
limits = { min_deg = -20.0, max_deg = 20.0 }
rate_limit = { deg_s = 100.0 }
deadband = { width_deg = 0.01 }
delay = { ticks = 2 }
timeout = { after_s = 0.1, action = "hold" }
allow_unstable = true

[shm]

[can]
interface = "vcan0"
counter_bits = 8
mode_byte = true

[log]
format = "csv"
""")


def profile_seeds():
    put("profile", "three-rows.csv",
        "t,elevon_lo.cmd,elevon_ri.cmd,elevon_li.tl\n0,0.1,-0.05,0\n0.3,-0.2,0.02,500\n0.6,0,0,-300\n")
    put("profile", "spaces.csv",
        "# a comment\nt, elevon_lo.cmd, elevon_lo.tl, elevon_li.cmd, elevon_ro.cmd, elevon_ro.tl\n"
        "0, 0.1, 0, , -0.1, 10\n0.25, , 300, 0.05, , \n")
    put("profile", "empty-cells.csv", "t, a.cmd, b.tl\n0, 0.1,\n0.0025, , 5\n0.003, 0.2, \n")
    put("profile", "hold.csv", "t,a.cmd,b.cmd,a.tl,b.tl\n0,0.1,,,\n0.25,,-0.2,300,0.5\n")
    put("profile", "nan.csv", "t,rudder.cmd,rudder.tl\n0,NaN,inf\n1e-3,0.1,-inf\n")


def cdr_seeds():
    d = json.loads((ROOT / "crates/actemu-msgs/tests/fixtures/cdr_vectors.json").read_text())
    sel = {
        "std_msgs/msg/Float64MultiArray": 0,
        "control_msgs/msg/MultiDOFCommand": 1,
        "std_msgs/msg/String": 2,
        "sensor_msgs/msg/JointState": 3,
        "control_msgs/msg/DynamicJointState": 4,
    }
    for i, v in enumerate(d["vectors"]):
        t = v.get("ros_type") or v.get("type")
        if t in sel:
            put("cdr", f"vector-{i:02}-{t.split('/')[-1]}", bytes([sel[t]]) + bytes.fromhex(v["cdr_hex"]))
    for i, r in enumerate(["rudder stuck", "* clear", "elevon_lo oscillatory 0.01 5",
                           "fin_1 intermittent 0.1 2 5", "rudder hardover max",
                           "elevon_ri drift -0.002", "* delayed 3", "rudder clear float",
                           "elevon_lo hardover -"]):
        put("cdr", f"request-{i}", bytes([7]) + r.encode())
        body = r.encode()
        cdr = b"\x00\x01\x00\x00" + struct.pack("<I", len(body) + 1) + body + b"\x00"
        put("cdr", f"request-cdr-{i}", bytes([2]) + cdr)


def can_seeds():
    def cmd(order, value_raw, counter, mode=None):
        b = struct.pack(order + "h", value_raw) + bytes([counter])
        return b if mode is None else b + bytes([mode])

    def frame(kind, payload):
        return bytes([kind, len(payload)]) + payload

    # config byte: bit0 big endian, bit1 8-bit counters, bit2 mode byte,
    # bit3/4 range limits, bits 5.. resolution.
    put("can_wire", "classic-le", bytes([0]) + b"".join(
        frame(0, cmd("<", 1000 * k, k % 16)) for k in range(6))
        + frame(1, cmd("<", -250, 0)) + frame(1, cmd("<", 250, 1)))
    put("can_wire", "mode-byte-8bit-be", bytes([0b110 | 1]) + b"".join(
        frame(0, cmd(">", -300 * k, k, k % 2)) for k in range(4)))
    put("can_wire", "limits-invalid", bytes([0b11000]) + frame(0, cmd("<", -32768, 0))
        + frame(0, cmd("<", 32767, 1)) + frame(1, cmd("<", 20000, 0)) + frame(0, cmd("<", 5, 3)))
    state = struct.pack("<hhhBB", 1234, -50, 32767, 0x35, 7)
    put("can_wire", "state", bytes([0]) + frame(2, state) + frame(2, struct.pack("<hhhBB", -32768, 0, 1, 0xF0, 0)))
    put("can_wire", "fd-state", bytes([0]) + frame(2, state * 8))


def dronecan_seeds():
    """Frames pydronecan produced (crates/actemu-can/tests/data/dronecan_vectors.txt),
    each as id (u32 LE), flags (bit0 standard id, bit1 FD, bit7 expire
    first, bits 2-6 time step in 100 us), length, bytes."""
    vectors = ROOT / "crates/actemu-can/tests/data/dronecan_vectors.txt"
    frames = {}
    for line in vectors.read_text().splitlines():
        f = line.split(" ")
        if f[0] == "frame":
            frames.setdefault(f[1], []).append((int(f[2], 16), bytes.fromhex(f[3])))

    def rec(can_id, data, flags=0b100):
        return struct.pack("<I", can_id) + bytes([flags, len(data)]) + data

    allf = b"".join(rec(i, d) for fs in frames.values() for i, d in fs)
    put("dronecan_rx", "pydronecan-vectors", allf)
    (i0, a0), (i1, a1) = frames["array_3"]
    bad_crc = bytes([a0[0] ^ 0xFF]) + a0[1:]
    bad_toggle = a1[:-1] + bytes([a1[-1] ^ 0x20])
    put("dronecan_rx", "malformed", rec(i0, bad_crc) + rec(i1, a1) + rec(i0, a0) + rec(i1, bad_toggle)
        + rec(i1, a1) + rec(i0, b"") + rec(i0, a0, 0x02) + rec(0x123, a0, 0x01))
    put("dronecan_rx", "timeout", rec(i0, a0) + rec(i1, a1, 0x80 | (60 << 2)) + rec(i0, a0) + rec(i1, a1)
        + b"payload-to-split-and-reassemble-over-several-frames")


def shm_seeds():
    def payload(n, seq, mask, count, values):
        v = list(values) + [0.0] * (64 - len(values))
        return bytes([n - 1]) + struct.pack("<QQQII", seq, 1_000_000 * seq, mask, count, 0) + struct.pack("<64d", *v)

    put("shm_payload", "one-channel", payload(1, 1, 1, 1, [0.1]))
    put("shm_payload", "four-channels", payload(4, 7, 0b1011, 4, [0.1, -0.2, 0.0, 0.3]))
    put("shm_payload", "nan-inf", payload(2, 2, 3, 2, [math.nan, math.inf]))
    put("shm_payload", "wrong-count", payload(4, 3, 1, 5, [0.1]))
    put("shm_payload", "mask-beyond", payload(3, 4, 0b1000, 3, [0.0] * 4))
    put("shm_payload", "sixty-four", payload(64, 9, (1 << 64) - 1, 64, [0.001 * i for i in range(64)]))


def mcap_seeds(log):
    if log is None:
        return
    for p in log:
        p = pathlib.Path(p)
        put("mcap", p.name, p.read_bytes())
        data = p.read_bytes()
        put("mcap", "cut-" + p.name, data[: len(data) * 2 // 3])


def messages_of_log(log):
    """Tick and timing messages of a log as cdr seeds (selector 5 and 6),
    read with the mcap package when it is there."""
    try:
        from mcap.reader import make_reader
    except ImportError:
        return
    for p in log or []:
        with open(p, "rb") as f:
            seen = {}
            for schema, channel, message in make_reader(f).iter_messages():
                sel = {"actemu_msgs/msg/Tick": 5, "actemu_msgs/msg/TickTiming": 6}.get(schema.name if schema else "")
                if sel is None:
                    m = re.search(r"(tick|timing)$", channel.topic)
                    sel = {"tick": 5, "timing": 6}.get(m.group(1)) if m else None
                if sel is None or seen.get(sel, 0) >= 2:
                    continue
                seen[sel] = seen.get(sel, 0) + 1
                put("cdr", f"log-{sel}-{seen[sel]}", bytes([sel]) + message.data)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--log", nargs="*", help="small MCAP logs recorded by actemu sim")
    a = ap.parse_args()
    inp_seeds()
    rig_seeds()
    profile_seeds()
    cdr_seeds()
    can_seeds()
    dronecan_seeds()
    shm_seeds()
    mcap_seeds(a.log)
    messages_of_log(a.log)
