"""A Foxglove WebSocket client (subprotocol foxglove.sdk.v1, the SDK's name for the
Foxglove WebSocket protocol with inline schemas) for the live
view test (tests/live.rs): connects to `actemu run`'s live view, checks the
serverInfo and advertise messages, subscribes to the joint states, commands,
timing and events channels, decodes their CDR payloads by hand and prints
what it received as JSON lines on stdout:

  {"topic": t, "schema": name, "schema_encoding": e, "encoding": m}      (each channel)
  {"first_tick": k}
  {"tick": k, "names": [...], "delta_bits": "%016x ...", "n_cmd": n,
   "joint_states_hex": payload, "commands_hex": payload}                  (N_TICKS lines)
  {"event": kind, "tick": k, "channel": c, "actuator": a}                  (each event)

Usage: foxglove_client.py URL PREFIX N_TICKS EVENT_KIND EVENT_TICK
       foxglove_client.py --stall URL PREFIX
With --stall it subscribes to every channel, prints {"subscribed": n} and
then never reads again (a stalled viewer) until it is killed.
It exits once it has N_TICKS ticks whose joint states and timing both
arrived and, if the first tick it received came before EVENT_TICK, an
event of EVENT_KIND; or fails after 60 s.
"""

import asyncio
import json
import struct
import sys

import websockets


class Cdr:
    """A CDR little-endian reader (XCDR1: alignment from after the 4-byte
    encapsulation header)."""

    def __init__(self, data):
        if data[:2] != b"\x00\x01":
            raise ValueError(f"not CDR_LE: {data[:4].hex()}")
        self.b = data[4:]
        self.p = 0

    def _take(self, fmt, size):
        self.p += (-self.p) % size
        (v,) = struct.unpack_from("<" + fmt, self.b, self.p)
        self.p += size
        return v

    def u32(self):
        return self._take("I", 4)

    def i32(self):
        return self._take("i", 4)

    def u64(self):
        return self._take("Q", 8)

    def i64(self):
        return self._take("q", 8)

    def string(self):
        n = self.u32()
        s = self.b[self.p : self.p + n - 1].decode()
        self.p += n
        return s

    def time(self):
        return self.i32(), self.u32()

    def strings(self):
        return [self.string() for _ in range(self.u32())]

    def f64_bits(self):
        n = self.u32()
        return [self._take("Q", 8) for _ in range(n)]


def bits_to_f64(b):
    return struct.unpack("<d", struct.pack("<Q", b))[0]


def joint_state(data):
    c = Cdr(data)
    stamp = c.time()
    c.string()
    names = c.strings()
    position = c.f64_bits()
    c.f64_bits()
    c.f64_bits()
    return stamp, names, position


def timing(data):
    c = Cdr(data)
    stamp = c.time()
    return stamp, c.u64()


def float64_array(data):
    c = Cdr(data)
    for _ in range(c.u32()):
        c.string(), c.u32(), c.u32()
    c.u32()
    return [bits_to_f64(b) for b in c.f64_bits()]


def event(data):
    c = Cdr(data)
    stamp = c.time()
    tick = c.u64()
    kind = c.string()
    channel = c.i32()
    actuator = c.string()
    return stamp, tick, kind, channel, actuator


async def main(url, prefix, n_ticks, event_kind, event_tick):
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, proxy=None) as ws:
        info = json.loads(await ws.recv())
        assert info["op"] == "serverInfo", info
        assert "actemu" in info["name"], info
        want = {
            f"{prefix}/joint_states": 1,
            f"{prefix}/timing": 2,
            f"{prefix}/commands": 3,
            f"{prefix}/events": 4,
        }
        channels = {}
        while not set(want) <= set(channels):
            msg = await ws.recv()
            if isinstance(msg, str):
                m = json.loads(msg)
                if m["op"] == "advertise":
                    for ch in m["channels"]:
                        channels[ch["topic"]] = ch
        for t, c in sorted(channels.items()):
            print(json.dumps({"topic": t, "schema": c["schemaName"], "schema_encoding": c["schemaEncoding"], "encoding": c["encoding"]}), flush=True)
        for topic, sub in want.items():
            ch = channels[topic]
            assert ch["schemaEncoding"] == "ros2msg" and ch["encoding"] == "cdr", ch
        subs = [{"id": sub, "channelId": channels[t]["id"]} for t, sub in want.items()]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        joints, ticks, cmds = {}, {}, {}
        done, seen_event, first = 0, False, None
        while done < n_ticks or (not seen_event and first is not None and first < event_tick):
            msg = await ws.recv()
            if isinstance(msg, str):
                continue
            op, sub, _log_time = struct.unpack_from("<BIQ", msg, 0)
            if op != 1:
                continue
            payload = bytes(msg[13:])
            if sub == 1:
                stamp, names, position = joint_state(payload)
                joints[stamp] = (names, position, payload)
            elif sub == 2:
                stamp, tick = timing(payload)
                ticks[stamp] = tick
                if first is None:
                    first = tick
                    print(json.dumps({"first_tick": tick}), flush=True)
            elif sub == 3:
                # Sent just before the timing of the same tick: the last one.
                cmds["last"] = (float64_array(payload), payload)
            elif sub == 4:
                stamp, tick, kind, channel, actuator = event(payload)
                print(json.dumps({"event": kind, "tick": tick, "channel": channel, "actuator": actuator}), flush=True)
                seen_event = seen_event or kind == event_kind
            for stamp in [s for s in joints if s in ticks]:
                names, position, raw = joints.pop(stamp)
                cmd, cmd_raw = cmds.get("last", ([], b""))
                if done < n_ticks:
                    print(json.dumps({"tick": ticks.pop(stamp), "names": names, "delta_bits": " ".join("%016x" % b for b in position), "n_cmd": len(cmd), "joint_states_hex": raw.hex(), "commands_hex": cmd_raw.hex()}), flush=True)
                    done += 1


async def stall(url, prefix):
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, proxy=None, ping_interval=None) as ws:
        channels = []
        while len(channels) < 6:
            m = json.loads(await ws.recv())
            if m["op"] == "advertise":
                channels += [c for c in m["channels"] if c["topic"].startswith(prefix + "/")]
        subs = [{"id": i + 1, "channelId": c["id"]} for i, c in enumerate(channels)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        print(json.dumps({"subscribed": len(subs)}), flush=True)
        await asyncio.sleep(3600)


if __name__ == "__main__":
    if sys.argv[1] == "--stall":
        asyncio.run(stall(sys.argv[2], sys.argv[3]))
        sys.exit(0)
    url, prefix, n, kind, at = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5])
    asyncio.run(asyncio.wait_for(main(url, prefix, n, kind, at), 60))
