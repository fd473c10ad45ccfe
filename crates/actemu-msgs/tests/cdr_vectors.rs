//! The crate's CDR bytes and schemas against independent encoders.
//!
//! `fixtures/cdr_vectors.json` holds values and their CDR_LE payloads as
//! encoded by the `rosbags` Python package from its own ROS 2 Jazzy type
//! store (cross-checked there with `mcap_ros2`); `cdr_oracle.py gen`
//! regenerates it. The live test runs `cdr_oracle.py check` on this crate's
//! schemas and bytes when a Python with `mcap-ros2-support` and `rosbags` is
//! found, and says loudly when it is skipped.

use std::fmt::Debug;
use std::path::{Path, PathBuf};
use std::process::Command;

use actemu_msgs::{
    RosMessage, builtin_interfaces, control_msgs, decode_cdr, diagnostic_msgs, encode_cdr_le,
    rosgraph_msgs, sensor_msgs, std_msgs,
};
use actemu_testkit::hex_bytes;
use serde_json::{Value, json};

/// Type-erased operations on one message type.
#[derive(Clone, Copy)]
struct Codec {
    ros_type: &'static str,
    schema: &'static str,
    /// JSON value → (our CDR payload, the value re-serialized to JSON).
    encode: fn(&Value) -> (Vec<u8>, Value),
    /// CDR payload → the decoded value as JSON.
    decode: fn(&[u8]) -> Value,
}

fn codec<T: RosMessage + PartialEq + Debug>() -> Codec {
    Codec {
        ros_type: T::ROS_TYPE,
        schema: T::SCHEMA,
        encode: |v| {
            let msg: T = serde_json::from_value(v.clone())
                .unwrap_or_else(|e| panic!("{}: fixture value {v}: {e}", T::ROS_TYPE));
            let mut buf = Vec::new();
            encode_cdr_le(&msg, &mut buf).unwrap();
            (buf, serde_json::to_value(&msg).unwrap())
        },
        decode: |b| {
            let msg: T = decode_cdr(b).unwrap_or_else(|e| panic!("{e}"));
            serde_json::to_value(&msg).unwrap()
        },
    }
}

fn codecs() -> Vec<Codec> {
    vec![
        codec::<builtin_interfaces::Time>(),
        codec::<std_msgs::Header>(),
        codec::<std_msgs::MultiArrayDimension>(),
        codec::<std_msgs::MultiArrayLayout>(),
        codec::<std_msgs::Float64MultiArray>(),
        codec::<std_msgs::String>(),
        codec::<sensor_msgs::JointState>(),
        codec::<control_msgs::InterfaceValue>(),
        codec::<control_msgs::DynamicJointState>(),
        codec::<control_msgs::MultiDOFCommand>(),
        codec::<diagnostic_msgs::KeyValue>(),
        codec::<diagnostic_msgs::DiagnosticStatus>(),
        codec::<diagnostic_msgs::DiagnosticArray>(),
        codec::<rosgraph_msgs::Clock>(),
    ]
}

fn find(codecs: &[Codec], ros_type: &str) -> Codec {
    *codecs
        .iter()
        .find(|c| c.ros_type == ros_type)
        .unwrap_or_else(|| panic!("fixture names unknown type {ros_type}"))
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn vectors() -> Vec<Value> {
    let path = manifest_dir().join("tests/fixtures/cdr_vectors.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc: Value = serde_json::from_str(&text).unwrap();
    doc["vectors"].as_array().expect("vectors array").clone()
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn every_type_encodes_to_the_bytes_of_the_independent_rosbags_encoder() {
    let codecs = codecs();
    let mut covered = std::collections::BTreeSet::new();
    let mut failures = Vec::new();
    for v in vectors() {
        let ros_type = v["ros_type"].as_str().unwrap();
        let case = v["case"].as_str().unwrap();
        let want = v["cdr_hex"].as_str().unwrap();
        let c = find(&codecs, ros_type);
        covered.insert(ros_type.to_owned());

        let (ours, reserialized) = (c.encode)(&v["value"]);
        // No field dropped or renamed between the fixture and our struct.
        assert_eq!(
            reserialized, v["value"],
            "{ros_type}/{case}: json round trip"
        );
        if hex(&ours) != want {
            failures.push(format!(
                "{ros_type}/{case}:\n  expected (rosbags) {want}\n  got (actemu-msgs) {}",
                hex(&ours)
            ));
        }
        // And we read the independent encoder's bytes back to the value.
        assert_eq!(
            (c.decode)(&hex_bytes(want)),
            v["value"],
            "{ros_type}/{case}: decode"
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let all: std::collections::BTreeSet<_> = codecs.iter().map(|c| c.ros_type.to_owned()).collect();
    assert_eq!(covered, all, "every type has at least one fixture vector");
}

#[test]
fn python_mcap_ros2_and_rosbags_read_our_schemas_and_bytes() {
    let Some(py) = actemu_testkit::python(
        &["mcap", "mcap_ros2", "rosbags"],
        "crates/actemu-msgs/tests/requirements.txt",
    ) else {
        return;
    };

    let codecs = codecs();
    let types: Vec<Value> = codecs
        .iter()
        .map(|c| json!({"ros_type": c.ros_type, "schema": c.schema}))
        .collect();
    let vecs: Vec<Value> = vectors()
        .into_iter()
        .map(|v| {
            let c = find(&codecs, v["ros_type"].as_str().unwrap());
            let (ours, _) = (c.encode)(&v["value"]);
            json!({"ros_type": v["ros_type"], "case": v["case"], "value": v["value"],
                   "our_hex": hex(&ours)})
        })
        .collect();
    let input = Path::new(env!("CARGO_TARGET_TMPDIR")).join("actemu_msgs_oracle_input.json");
    std::fs::write(&input, json!({"types": types, "vectors": vecs}).to_string()).unwrap();

    let out = Command::new(&py)
        .arg(manifest_dir().join("tests/cdr_oracle.py"))
        .arg("check")
        .arg(&input)
        .output()
        .expect("run cdr_oracle.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}{stderr}");
    assert!(
        out.status.success(),
        "cdr_oracle.py check failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains(", 0 failures"), "{stdout}");
}
