#!/usr/bin/env python3
"""Independent CDR oracle for actemu-msgs.

Two encoders that share no code with the Rust crate (nor with each other)
check its bytes and schemas:

* ``rosbags`` (its own CDR serializer, and its built-in ROS 2 Jazzy type store,
  so its field lists do not come from our schema text), and
* ``mcap_ros2`` from ``mcap-ros2-support`` (the serializer/decoder Foxglove's
  Python tooling uses), built from OUR schema text.

Usage:

``cdr_oracle.py gen``
    Encode every case in ``CASES`` with rosbags and write
    ``tests/fixtures/cdr_vectors.json`` (committed; the Rust test
    ``cdr_vectors`` compares the crate's bytes with it). Also checks that
    rosbags and mcap_ros2 (fed with the independent definitions below)
    agree byte for byte.

``cdr_oracle.py check FILE``
    FILE is written by the Rust test ``python_oracle``: the crate's schema
    texts and its encoding of every case. Checks that each schema parses in
    mcap_ros2 and has the Jazzy field lists, that both Python decoders read
    our bytes back to the case value, that both Python encoders produce our
    bytes exactly, and that an MCAP file written with our schema and bytes is
    decoded by ``mcap.reader`` + ``mcap_ros2.decoder.DecoderFactory``.

Pinned for CI: mcap==1.6.0, mcap-ros2-support==0.6.0, rosbags==0.11.9
(numpy comes with rosbags).
"""

import dataclasses
import io
import json
import math
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HERE = Path(__file__).resolve().parent
FIXTURE = HERE / "fixtures" / "cdr_vectors.json"

# control_msgs is not in rosbags' Jazzy store. These are the field lines of
# ros-controls/control_msgs (Jazzy release, 5.x) control_msgs/msg/*.msg,
# written in upstream's own style (relative names within the package), typed
# here independently of the Rust crate's text.
CONTROL_MSGS = {
    "control_msgs/msg/InterfaceValue": "string[] interface_names\nfloat64[] values\n",
    "control_msgs/msg/DynamicJointState": (
        "std_msgs/Header header\nstring[] joint_names\nInterfaceValue[] interface_values\n"
    ),
    "control_msgs/msg/MultiDOFCommand": (
        "string[] dof_names\nfloat64[] values\nfloat64[] values_dot\n"
    ),
}

SEP80 = "=" * 80


FIELDDEFS = {}


def jazzy_store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in CONTROL_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    FIELDDEFS.update(ts.fielddefs)
    return ts


def t(sec, nanosec):
    return {"sec": sec, "nanosec": nanosec}


def hdr(sec, nanosec, frame_id):
    return {"stamp": t(sec, nanosec), "frame_id": frame_id}


# (ROS type, case name, value). Values are chosen to exercise alignment: the
# string lengths put the next u32/f64 at every offset modulo 8, and include
# empty sequences, empty strings, a negative time and non-ASCII UTF-8. Floats
# are exact in JSON (repr round-trips).
CASES = [
    ("builtin_interfaces/msg/Time", "positive", t(1765584000, 123456789)),
    ("builtin_interfaces/msg/Time", "negative_1_7_s", t(-2, 300000000)),
    ("std_msgs/msg/Header", "frame", hdr(5, 6, "base_link")),
    ("std_msgs/msg/Header", "empty_frame", hdr(0, 0, "")),
    ("std_msgs/msg/MultiArrayDimension", "dim", {"label": "act", "size": 4, "stride": 4}),
    (
        "std_msgs/msg/MultiArrayLayout",
        "two_dims",
        {
            "dim": [
                {"label": "rows", "size": 2, "stride": 6},
                {"label": "c", "size": 3, "stride": 3},
            ],
            "data_offset": 1,
        },
    ),
    (
        "std_msgs/msg/Float64MultiArray",
        "flat_forward_command",
        {"layout": {"dim": [], "data_offset": 0}, "data": [0.01, -0.25, 1e-300, 123456.789]},
    ),
    (
        "std_msgs/msg/Float64MultiArray",
        "labelled_dim_misaligns_data",
        {
            "layout": {"dim": [{"label": "ab", "size": 2, "stride": 2}], "data_offset": 0},
            "data": [-0.0, 2.5],
        },
    ),
    ("std_msgs/msg/Float64MultiArray", "empty", {"layout": {"dim": [], "data_offset": 0}, "data": []}),
    ("std_msgs/msg/String", "event", {"data": "failure set: act2 stuck"}),
    ("std_msgs/msg/String", "utf8", {"data": "δc → δ"}),
    (
        "sensor_msgs/msg/JointState",
        "three_actuators",
        {
            "header": hdr(12, 500000000, "rig"),
            "name": ["elevon_l", "elevon_r", "tvc_pitch"],
            "position": [0.01, -0.02, 0.125],
            "velocity": [0.5, -0.75, 0.0],
            "effort": [-12.5, 3.0, 1000.25],
        },
    ),
    (
        "sensor_msgs/msg/JointState",
        "odd_frame_empty_velocity",
        {
            "header": hdr(1, 2, "abcde"),
            "name": ["δ1"],
            "position": [3.141592653589793],
            "velocity": [],
            "effort": [2.718281828459045],
        },
    ),
    (
        "control_msgs/msg/InterfaceValue",
        "pos_vel",
        {"interface_names": ["position", "velocity"], "values": [0.1, -0.2]},
    ),
    (
        "control_msgs/msg/DynamicJointState",
        "two_actuators_six_interfaces",
        {
            "header": hdr(3, 4, ""),
            "joint_names": ["a1", "a2"],
            "interface_values": [
                {
                    "interface_names": [
                        "position",
                        "velocity",
                        "acceleration",
                        "command",
                        "load_torque",
                        "flags",
                    ],
                    "values": [0.01, 0.2, -3.5, 0.0125, -40.0, 0.0],
                },
                {
                    "interface_names": [
                        "position",
                        "velocity",
                        "acceleration",
                        "command",
                        "load_torque",
                        "flags",
                    ],
                    "values": [-0.01, 0.0, 1.5, -0.01, 12.0, 5.0],
                },
            ],
        },
    ),
    (
        "control_msgs/msg/MultiDOFCommand",
        "named_commands",
        {"dof_names": ["tvc_yaw", "tvc_pitch"], "values": [0.05, -0.05], "values_dot": []},
    ),
    (
        "control_msgs/msg/MultiDOFCommand",
        "with_rates",
        {"dof_names": ["x"], "values": [1.0], "values_dot": [0.5]},
    ),
    ("diagnostic_msgs/msg/KeyValue", "kv", {"key": "overruns", "value": "0"}),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        "warn",
        {
            "level": 1,
            "name": "actemu: timing",
            "message": "2 overruns",
            "hardware_id": "rig0",
            "values": [{"key": "tet_p99_us", "value": "41.5"}, {"key": "overruns", "value": "2"}],
        },
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        "two_statuses",
        {
            "header": hdr(100, 0, ""),
            "status": [
                {"level": 0, "name": "a", "message": "", "hardware_id": "", "values": []},
                {
                    "level": 3,
                    "name": "stale channel",
                    "message": "cmd",
                    "hardware_id": "x",
                    "values": [{"key": "age_ms", "value": "250"}],
                },
            ],
        },
    ),
    ("rosgraph_msgs/msg/Clock", "sim_time", {"clock": t(42, 1000)}),
]


# --- rosbags: dict <-> message objects -------------------------------------


def to_rosbags(ts, typename, value):
    _consts, fields = ts.fielddefs[typename]
    kwargs = {}
    for fname, (node, sub) in fields:
        v = value[fname]
        if node == 1:  # BASE
            kwargs[fname] = v
        elif node == 2:  # NAME
            kwargs[fname] = to_rosbags(ts, sub, v)
        elif node == 4:  # SEQUENCE
            (enode, esub), _bound = sub
            if enode == 1 and esub[0] == "string":
                kwargs[fname] = list(v)
            elif enode == 1:
                kwargs[fname] = np.array(v, dtype=np.dtype(esub[0]))
            else:
                kwargs[fname] = [to_rosbags(ts, esub, e) for e in v]
        else:
            raise NotImplementedError(f"{typename}.{fname}: node type {node}")
    return ts.types[typename](**kwargs)


def plain(obj):
    """rosbags / mcap_ros2 message objects -> plain dicts and lists."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    if isinstance(obj, (list, tuple)):
        return [plain(e) for e in obj]
    if isinstance(obj, (str, int, float)):
        return obj
    if dataclasses.is_dataclass(obj):
        # A rosbags message: its fields are those of the type's fielddefs
        # (the dataclass also carries the constants and __msgtype__).
        names = [n for n, _ in FIELDDEFS[obj.__msgtype__][1]]
        return {n: plain(getattr(obj, n)) for n in names}
    if hasattr(obj, "__slots__"):
        return {k: plain(getattr(obj, k)) for k in obj.__slots__}
    raise TypeError(f"cannot convert {type(obj)}")


def same(a, b):
    """Structural equality with floats compared bit for bit (-0.0 != 0.0)."""
    if isinstance(a, float) or isinstance(b, float):
        return (
            isinstance(a, (int, float))
            and isinstance(b, (int, float))
            and math.copysign(1.0, a) == math.copysign(1.0, b)
            and float(a) == float(b)
        )
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


def rosbags_encode(ts, typename, value):
    return bytes(ts.serialize_cdr(to_rosbags(ts, typename, value), typename, little_endian=True))


# --- gen ----------------------------------------------------------------------


def short(typename):
    """`pkg/msg/Type` -> `pkg/Type`, the form .msg field lines use."""
    return typename.replace("/msg/", "/")


def independent_schema(ts, typename):
    """A ros2msg schema built from rosbags' Jazzy field lists (not ours)."""
    base = {"int32", "uint32", "float64", "string", "byte", "uint8"}

    def text(tn):
        consts, fields = ts.fielddefs[tn]
        lines = [f"{ctype} {cname}={cval}" for cname, ctype, cval in consts]
        deps = []
        for fname, (node, sub) in fields:
            if node == 1:
                lines.append(f"{sub[0]} {fname}")
            elif node == 2:
                lines.append(f"{short(sub)} {fname}")
                deps.append(sub)
            elif node == 4:
                (enode, esub), _ = sub
                if enode == 1:
                    lines.append(f"{esub[0]}[] {fname}")
                else:
                    lines.append(f"{short(esub)}[] {fname}")
                    deps.append(esub)
        assert all(d not in base for d in deps)
        return "\n".join(lines), deps

    out, seen, todo = [], set(), [typename]
    first = True
    while todo:
        tn = todo.pop(0)
        if tn in seen:
            continue
        seen.add(tn)
        body, deps = text(tn)
        out.append(body if first else f"{SEP80}\nMSG: {tn}\n{body}")
        first = False
        todo.extend(deps)
    return "\n".join(out)


def gen():
    import importlib.metadata as md

    ts = jazzy_store()
    vectors = []
    for typename, case, value in CASES:
        data = rosbags_encode(ts, typename, value)
        # Second, unrelated encoder on the same (rosbags-derived) definitions.
        enc = serialize_dynamic(typename, independent_schema(ts, typename))[typename]
        data2 = enc(value)
        if data != data2:
            sys.exit(f"{typename}/{case}: rosbags {data.hex()} != mcap_ros2 {data2.hex()}")
        back = plain(ts.deserialize_cdr(data, typename))
        if not same(back, value):
            sys.exit(f"{typename}/{case}: rosbags round trip {back} != {value}")
        vectors.append({"ros_type": typename, "case": case, "value": value, "cdr_hex": data.hex()})
    doc = {
        "generated_by": "crates/actemu-msgs/tests/cdr_oracle.py gen",
        "encoder": "rosbags serialize_cdr (ROS 2 Jazzy store), cross-checked with mcap_ros2",
        "versions": {p: md.version(p) for p in ("rosbags", "mcap", "mcap-ros2-support", "numpy")},
        "vectors": vectors,
    }
    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    FIXTURE.write_text(json.dumps(doc, indent=1, ensure_ascii=False) + "\n")
    print(f"wrote {len(vectors)} vectors to {FIXTURE}")


# --- check --------------------------------------------------------------------


def sections(schema):
    """Split a ros2msg schema into {type name: text}; the first is the root."""
    parts = schema.split(f"\n{SEP80}\n")
    yield None, parts[0]
    for p in parts[1:]:
        head, _, body = p.partition("\n")
        assert head.startswith("MSG: "), head
        yield head[5:], body


def full_name(short):
    pkg, name = short.split("/")[0], short.split("/")[-1]
    return f"{pkg}/msg/{name}"


def check(path):
    doc = json.loads(Path(path).read_text())
    ts = jazzy_store()
    failures = []
    decoders = {}
    encoders = {}

    for ty in doc["types"]:
        name, schema = ty["ros_type"], ty["schema"]
        # 1. mcap_ros2 parses the schema and yields a decoder for the root.
        dec = generate_dynamic(name, schema)
        if name not in dec:
            failures.append(f"{name}: mcap_ros2 found no decoder in the schema")
            continue
        decoders[name] = dec[name]
        encoders[name] = serialize_dynamic(name, schema)[name]
        # 2. Every section's fields and constants equal the Jazzy ones.
        for sec_name, body in sections(schema):
            tn = name if sec_name is None else full_name(sec_name)
            ours = get_types_from_msg(body + "\n", tn)[tn]
            want = ts.fielddefs[tn]
            if (list(ours[0]), list(ours[1])) != (list(want[0]), list(want[1])):
                failures.append(f"{name}: section {tn} fields {ours} != Jazzy {want}")

    mcap_buf = io.BytesIO()
    w = Writer(mcap_buf)
    w.start(profile="ros2", library="actemu-msgs cdr_oracle")
    channels = {}
    for ty in doc["types"]:
        sid = w.register_schema(name=ty["ros_type"], encoding="ros2msg", data=ty["schema"].encode())
        channels[ty["ros_type"]] = w.register_channel(
            topic="/" + ty["ros_type"], message_encoding="cdr", schema_id=sid
        )

    for i, v in enumerate(doc["vectors"]):
        name, case, value = v["ros_type"], v["case"], v["value"]
        ours = bytes.fromhex(v["our_hex"])
        tag = f"{name}/{case}"
        # 3. Both Python decoders read our bytes back to the value.
        got = plain(decoders[name](ours))
        if not same(got, value):
            failures.append(f"{tag}: mcap_ros2 decodes our bytes as {got}, want {value}")
        got = plain(ts.deserialize_cdr(ours, name))
        if not same(got, value):
            failures.append(f"{tag}: rosbags decodes our bytes as {got}, want {value}")
        # 4. Both Python encoders produce exactly our bytes.
        theirs = encoders[name](value)
        if theirs != ours:
            failures.append(f"{tag}: mcap_ros2 (our schema) {theirs.hex()} != ours {ours.hex()}")
        theirs = rosbags_encode(ts, name, value)
        if theirs != ours:
            failures.append(f"{tag}: rosbags (Jazzy) {theirs.hex()} != ours {ours.hex()}")
        w.add_message(channels[name], log_time=i, publish_time=i, data=ours, sequence=i)
    w.finish()

    # 5. A whole MCAP file with our schemas and bytes decodes through the
    # standard reader + DecoderFactory path, as `actemu log` users will read it.
    mcap_buf.seek(0)
    reader = make_reader(mcap_buf, decoder_factories=[DecoderFactory()])
    n = 0
    for schema, _channel, message, decoded in reader.iter_decoded_messages():
        want = doc["vectors"][message.log_time]
        if schema.name != want["ros_type"] or not same(plain(decoded), want["value"]):
            failures.append(f"mcap: message {message.log_time} decoded as {plain(decoded)}")
        n += 1
    if n != len(doc["vectors"]):
        failures.append(f"mcap: read {n} messages, wrote {len(doc['vectors'])}")

    for f in failures:
        print("FAIL", f)
    print(
        f"cdr_oracle check: {len(doc['types'])} schemas, {len(doc['vectors'])} vectors, "
        f"{n} MCAP messages, {len(failures)} failures"
    )
    return 1 if failures else 0


if __name__ == "__main__":
    if sys.argv[1:] == ["gen"]:
        gen()
    elif len(sys.argv) == 3 and sys.argv[1] == "check":
        sys.exit(check(sys.argv[2]))
    else:
        sys.exit(__doc__)
