"""Decodes every channel of an actemu MCAP log with the `mcap` and
`mcap-ros2-support` packages (no actemu code), the way Foxglove-era tools
read it, and writes what it decoded for the Rust test to compare:

    decode_log.py LOG OUT_DIR

OUT_DIR/counts.json: messages decoded per topic, schema name per topic,
metadata record names; OUT_DIR/joint_states.csv: `tick,<position...>` per
joint_states message, floats as repr() (shortest round trip).
"""
import json
import os
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main() -> int:
    log, out = sys.argv[1], sys.argv[2]
    counts, schemas = {}, {}
    rows = []
    names = None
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
                for iv in decoded.interface_values:
                    assert list(iv.interface_names) == ["position", "velocity", "acceleration", "command", "load_torque", "flags"], iv.interface_names
            elif t.endswith("/actemu/tick"):
                assert len(decoded.delta) == len(decoded.cmd) == len(decoded.flags)
            elif t.endswith("/events"):
                assert isinstance(decoded.kind, str) and decoded.kind
            elif t.endswith("/timing"):
                assert decoded.tet_ns >= 0
            elif t.endswith("/commands") or t.endswith("/load_torque"):
                assert len(decoded.data) > 0
    with open(os.path.join(out, "counts.json"), "w") as f:
        json.dump({"counts": counts, "schemas": schemas, "metadata": meta, "names": names}, f)
    with open(os.path.join(out, "joint_states.csv"), "w") as f:
        f.write("\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
