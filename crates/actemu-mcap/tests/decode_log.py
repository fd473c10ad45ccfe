"""Decodes every channel of an actemu MCAP log with the `mcap` and
`mcap-ros2-support` packages (no actemu code), the way Foxglove-era tools
read it, and writes what it decoded for the Rust test to compare:

    decode_log.py LOG OUT_DIR

OUT_DIR/counts.json: messages decoded per topic, schema name per topic,
metadata record names, the distinct interface-name lists of
dynamic_joint_states (the Rust test compares them with
actemu_msgs::DYNAMIC_INTERFACES); OUT_DIR/joint_states.csv: `tick,<position...>` per
joint_states message, floats as repr() (shortest round trip).
"""
import json
import os
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

# What each dynamic_joint_states interface must equal, as a field of the
# same tick's lossless /actemu/tick message (an independent oracle of the
# mapping; an interface missing here fails the decode).
TICK_FIELD = {
    "position": "delta",
    "velocity": "delta_dot",
    "acceleration": "delta_ddot",
    "command": "cmd_applied",
    "load_torque": "load_torque",
    "flags": "flags",
    "last_seq": "last_seq",
}


def main() -> int:
    log, out = sys.argv[1], sys.argv[2]
    counts, schemas = {}, {}
    rows = []
    names = None
    interfaces = []
    ticks = {}
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        for topic, ch in channels.items():
            schemas[topic] = summary.schemas[ch.schema_id].name
        meta = [m.name for m in reader.iter_metadata()]
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            t = channel.topic
            counts[t] = counts.get(t, 0) + 1
            if t.endswith("/joint_states"):
                names = list(decoded.name)
                rows.append(",".join([str(message.sequence)] + [repr(float(p)) for p in decoded.position]))
            elif t.endswith("/dynamic_joint_states"):
                assert list(decoded.joint_names) == names or names is None
                tick = ticks.get(message.sequence)
                for j, iv in enumerate(decoded.interface_values):
                    got = list(iv.interface_names)
                    if got not in interfaces:
                        interfaces.append(got)
                    assert len(iv.values) == len(got), (got, iv.values)
                    for name, value in zip(got, iv.values):
                        if tick is not None:
                            want = float(getattr(tick, TICK_FIELD[name])[j])
                            assert value == want or (value != value and want != want), (message.sequence, j, name, value, want)
            elif t.endswith("/actemu/tick"):
                assert len(decoded.delta) == len(decoded.cmd) == len(decoded.flags)
                # Written before the tick's other messages; keep only the newest.
                ticks = {message.sequence: decoded}
            elif t.endswith("/events"):
                assert isinstance(decoded.kind, str) and decoded.kind
            elif t.endswith("/timing"):
                assert decoded.tet_ns >= 0
            elif t.endswith("/commands") or t.endswith("/load_torque"):
                assert len(decoded.data) > 0
    with open(os.path.join(out, "counts.json"), "w") as f:
        json.dump({"counts": counts, "schemas": schemas, "metadata": meta, "names": names, "interfaces": interfaces}, f)
    with open(os.path.join(out, "joint_states.csv"), "w") as f:
        f.write("\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
