//! The transport and the data types against vectors pydronecan produced
//! (`tests/py/dronecan_vectors.py` → `tests/data/dronecan_vectors.txt`).

use super::dsdl::{self, ActuatorStatus, NodeHealth, NodeInfo, NodeMode, NodeStatus};
use super::transport::*;

const VECTORS: &str = include_str!("../../tests/data/dronecan_vectors.txt");

fn hex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

/// The frames (29-bit id, bytes) of a vector.
fn frames(name: &str) -> Vec<(u32, Vec<u8>)> {
    let v: Vec<_> = VECTORS
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            (f[0] == "frame" && f[1] == name)
                .then(|| (u32::from_str_radix(f[2], 16).unwrap(), hex(f[3])))
        })
        .collect();
    assert!(!v.is_empty(), "no vector {name}");
    v
}

fn payload(name: &str) -> Vec<u8> {
    VECTORS
        .lines()
        .find_map(|l| l.strip_prefix(&format!("payload {name} ")).map(hex))
        .or_else(|| {
            VECTORS
                .lines()
                .any(|l| l == format!("payload {name} "))
                .then(Vec::new)
        })
        .unwrap_or_else(|| panic!("no payload {name}"))
}

#[test]
fn signatures_and_crc_seeds_match_pydronecan() {
    let types = [
        dsdl::NODE_STATUS,
        dsdl::GET_NODE_INFO,
        dsdl::ARRAY_COMMAND,
        dsdl::ACTUATOR_STATUS,
    ];
    for t in types {
        let line = VECTORS
            .lines()
            .find(|l| l.starts_with(&format!("crc {} ", t.name)))
            .unwrap();
        let f: Vec<&str> = line.split(' ').collect();
        assert_eq!(f[2].parse::<u16>().unwrap(), t.id, "{}", t.name);
        assert_eq!(
            u64::from_str_radix(f[3], 16).unwrap(),
            t.signature,
            "{}",
            t.name
        );
        assert_eq!(
            u16::from_str_radix(f[4], 16).unwrap(),
            t.crc_seed,
            "{}",
            t.name
        );
    }
}

#[test]
fn identifiers_round_trip_and_anonymous_ones_are_none() {
    for (raw, want) in [
        (
            0x1401552a,
            CanId {
                priority: 20,
                kind: TransferKind::Message,
                data_type_id: 341,
                source: 42,
                dest: 0,
            },
        ),
        (
            0x1e01aa8a,
            CanId {
                priority: 30,
                kind: TransferKind::Request,
                data_type_id: 1,
                source: 10,
                dest: 42,
            },
        ),
        (
            0x1e010aaa,
            CanId {
                priority: 30,
                kind: TransferKind::Response,
                data_type_id: 1,
                source: 42,
                dest: 10,
            },
        ),
    ] {
        assert_eq!(CanId::parse(raw), Some(want));
        assert_eq!(want.raw(), raw);
    }
    assert_eq!(CanId::parse(0x1003_f200), None);
    // A service to node 0.
    assert_eq!(CanId::parse(0x1e01_808a), None);
}

/// Every vector, split by this crate, gives pydronecan's frames bit for bit.
#[test]
fn split_transfers_equal_pydronecan_frames() {
    let seeds = [
        ("node_status", dsdl::NODE_STATUS.crc_seed),
        ("array_1", dsdl::ARRAY_COMMAND.crc_seed),
        ("array_3", dsdl::ARRAY_COMMAND.crc_seed),
        ("array_15", dsdl::ARRAY_COMMAND.crc_seed),
        ("array_nonfinite", dsdl::ARRAY_COMMAND.crc_seed),
        ("status", dsdl::ACTUATOR_STATUS.crc_seed),
        ("status_nan", dsdl::ACTUATOR_STATUS.crc_seed),
        ("gni_request", dsdl::GET_NODE_INFO.crc_seed),
        ("gni_response", dsdl::GET_NODE_INFO.crc_seed),
        ("getset_req_index", dsdl::PARAM_GETSET.crc_seed),
        ("getset_req_name", dsdl::PARAM_GETSET.crc_seed),
        ("getset_req_set", dsdl::PARAM_GETSET.crc_seed),
        ("getset_resp_int", dsdl::PARAM_GETSET.crc_seed),
        ("getset_resp_real", dsdl::PARAM_GETSET.crc_seed),
        ("getset_resp_empty", dsdl::PARAM_GETSET.crc_seed),
    ];
    for (name, seed) in seeds {
        let want = frames(name);
        let p = payload(name);
        let tid = want[0].1.last().unwrap() & 0x1F;
        let mut out = [Frame8::default(); 32];
        let n = split_transfer(&p, tid, seed, &mut out).unwrap();
        assert_eq!(n, frames_for(p.len()), "{name}");
        let got: Vec<Vec<u8>> = out[..n].iter().map(|f| f.bytes().to_vec()).collect();
        let want_bytes: Vec<Vec<u8>> = want.iter().map(|f| f.1.clone()).collect();
        assert_eq!(got, want_bytes, "{name}");
        // And they reassemble to the payload.
        let id = CanId::parse(want[0].0).unwrap();
        let mut r = Reassembler::new(seed, 128, 2_000_000_000);
        for (i, f) in want.iter().enumerate() {
            let v = r.on_frame(id.source, &f.1, 1000 + i as u64);
            if i + 1 < want.len() {
                assert_eq!(v, Reassembled::Pending, "{name} frame {i}");
            } else {
                assert_eq!(
                    v,
                    Reassembled::Transfer {
                        transfer_id: tid,
                        payload: &p
                    },
                    "{name}"
                );
            }
        }
    }
    let mut short = [Frame8::default(); 1];
    assert_eq!(split_transfer(&[0; 8], 0, 0, &mut short), None);
}

#[test]
fn payloads_equal_pydronecan_encodings() {
    let ns = NodeStatus {
        uptime_sec: 123456,
        health: NodeHealth::Warning,
        mode: NodeMode::Operational,
        sub_mode: 5,
        vendor_specific_status_code: 0xBEEF,
    };
    assert_eq!(ns.encode().to_vec(), payload("node_status"));
    let st = ActuatorStatus {
        actuator_id: 3,
        position: 0.25,
        force: -1.5,
        speed: 2.0,
        power_rating_pct: 127,
    };
    assert_eq!(st.encode().to_vec(), payload("status"));
    assert_eq!(ActuatorStatus::decode(&payload("status")), Some(st));
    // pydronecan writes NaN as 0x7fff, half as 0x7e00: both NaN. 65504 and
    // −0.001 round alike.
    let st = ActuatorStatus {
        actuator_id: 200,
        position: f32::NAN,
        force: 65504.0,
        speed: -0.001,
        power_rating_pct: 42,
    };
    let (mine, theirs) = (st.encode(), payload("status_nan"));
    assert_eq!(mine[3..], theirs[3..]);
    assert!(ActuatorStatus::decode(&theirs).unwrap().position.is_nan());
    // Saturated cast: a finite value beyond float16 is clamped, as pydronecan does.
    let big = ActuatorStatus { force: 1e6, ..st }.encode();
    assert_eq!(big[3..5], theirs[3..5]);
    let info = NodeInfo {
        software_version: (0, 4),
        hardware_version: (0, 0),
        unique_id: core::array::from_fn(|i| i as u8),
        name: "org.actemu.stage1".into(),
    };
    let status = NodeStatus {
        uptime_sec: 77,
        health: NodeHealth::Ok,
        mode: NodeMode::Operational,
        sub_mode: 0,
        vendor_specific_status_code: 0,
    };
    let mut out = [0; dsdl::NODE_INFO_FIXED_LEN + dsdl::MAX_NAME_LEN];
    let n = info.encode(&status, &mut out);
    assert_eq!(out[..n].to_vec(), payload("gni_response"));
}

#[test]
fn array_commands_decode_like_pydronecan_wrote_them() {
    use dsdl::ActuatorCommand as C;
    let got: Vec<C> = dsdl::decode_array_command(&payload("array_3"))
        .unwrap()
        .collect();
    assert_eq!(got.len(), 3);
    assert_eq!((got[0].actuator_id, got[0].command_type), (0, 1));
    assert!((got[0].value - 0.1).abs() < 1e-4);
    assert_eq!(
        (got[1].actuator_id, got[1].command_type, got[1].value),
        (1, 0, -0.5)
    );
    assert_eq!((got[2].command_type, got[2].value), (2, 3.0));
    let got: Vec<C> = dsdl::decode_array_command(&payload("array_15"))
        .unwrap()
        .collect();
    assert_eq!(got.len(), 15);
    assert_eq!(got[14].value, 7.0 / 8.0);
    // pydronecan sends NaN as NaN but clamps ±inf and 70000 to ±65504.
    let got: Vec<C> = dsdl::decode_array_command(&payload("array_nonfinite"))
        .unwrap()
        .collect();
    assert!(got[0].value.is_nan());
    assert_eq!(
        (got[1].value, got[2].value, got[3].value),
        (65504.0, -65504.0, 65504.0)
    );
    let mut buf = [0; 60];
    let n = dsdl::encode_array_command(
        &[C {
            actuator_id: 3,
            command_type: 1,
            value: 0.25,
        }],
        &mut buf,
    )
    .unwrap();
    assert_eq!(buf[..n].to_vec(), payload("array_1"));
    // Not a whole number of commands, or more than 15.
    assert!(dsdl::decode_array_command(&[0; 5]).is_none());
    assert!(dsdl::decode_array_command(&[0; 64]).is_none());
    assert_eq!(dsdl::decode_array_command(&[]).unwrap().count(), 0);
}

fn array3() -> (u8, Vec<Vec<u8>>) {
    let f = frames("array_3");
    (
        CanId::parse(f[0].0).unwrap().source,
        f.into_iter().map(|f| f.1).collect(),
    )
}

fn reassembler() -> Reassembler {
    Reassembler::new(dsdl::ARRAY_COMMAND.crc_seed, 60, 1_000_000_000)
}

#[test]
fn a_bad_crc_a_wrong_toggle_or_transfer_id_refuse_the_transfer() {
    let (src, f) = array3();
    // Bad CRC: one payload bit flipped in the last frame.
    let mut r = reassembler();
    let mut last = f[1].clone();
    last[0] ^= 1;
    assert_eq!(r.on_frame(src, &f[0], 0), Reassembled::Pending);
    assert_eq!(
        r.on_frame(src, &last, 1),
        Reassembled::Malformed(Malformed::Crc)
    );
    // Wrong toggle on the second frame.
    let mut t = f[1].clone();
    *t.last_mut().unwrap() ^= 0x20;
    assert_eq!(r.on_frame(src, &f[0], 2), Reassembled::Pending);
    assert_eq!(
        r.on_frame(src, &t, 3),
        Reassembled::Malformed(Malformed::Toggle)
    );
    // A first frame with toggle 1.
    let mut t0 = f[0].clone();
    *t0.last_mut().unwrap() ^= 0x20;
    assert_eq!(
        r.on_frame(src, &t0, 4),
        Reassembled::Malformed(Malformed::Toggle)
    );
    // Another transfer ID in the continuation.
    let mut id = f[1].clone();
    *id.last_mut().unwrap() ^= 0x01;
    assert_eq!(r.on_frame(src, &f[0], 5), Reassembled::Pending);
    assert_eq!(
        r.on_frame(src, &id, 6),
        Reassembled::Malformed(Malformed::TransferId)
    );
    // The dropped transfer's end frame now has no start.
    assert_eq!(
        r.on_frame(src, &f[1], 7),
        Reassembled::Malformed(Malformed::NoStart)
    );
    // An empty frame, a 9-byte one, a short first frame.
    assert_eq!(
        r.on_frame(src, &[], 8),
        Reassembled::Malformed(Malformed::NoTail)
    );
    assert_eq!(
        r.on_frame(src, &[0; 9], 8),
        Reassembled::Malformed(Malformed::Length)
    );
    assert_eq!(
        r.on_frame(src, &f[0][1..], 8),
        Reassembled::Malformed(Malformed::Length)
    );
    // After all that, the transfer itself goes through.
    assert_eq!(r.on_frame(src, &f[0], 9), Reassembled::Pending);
    assert!(matches!(
        r.on_frame(src, &f[1], 10),
        Reassembled::Transfer {
            transfer_id: 31,
            ..
        }
    ));
    assert_eq!(r.dropped(), DroppedTransfers::default());
}

#[test]
fn incomplete_transfers_time_out_or_are_interrupted_and_sources_never_mix() {
    let (src, f) = array3();
    let mut r = reassembler();
    // Truncated: the start only; the end arrives after the timeout.
    assert_eq!(r.on_frame(src, &f[0], 0), Reassembled::Pending);
    assert_eq!(
        r.on_frame(src, &f[1], 1_000_000_001),
        Reassembled::Malformed(Malformed::NoStart)
    );
    assert_eq!(r.dropped().timed_out, 1);
    // Or expire() finds it.
    assert_eq!(r.on_frame(src, &f[0], 2_000_000_000), Reassembled::Pending);
    r.expire(2_500_000_000);
    assert_eq!(r.dropped().timed_out, 1);
    r.expire(3_000_000_001);
    assert_eq!(r.dropped().timed_out, 2);
    // A new start interrupts an incomplete transfer of the same source.
    let mut other = f[0].clone();
    *other.last_mut().unwrap() = tail_byte(true, false, false, 3);
    assert_eq!(r.on_frame(src, &f[0], 4_000_000_000), Reassembled::Pending);
    // A second source's transfer does not disturb it.
    assert_eq!(
        r.on_frame(src + 1, &other, 4_000_000_001),
        Reassembled::Pending
    );
    assert!(matches!(
        r.on_frame(src, &f[1], 4_000_000_002),
        Reassembled::Transfer { .. }
    ));
    assert_eq!(r.on_frame(src, &other, 4_000_000_003), Reassembled::Pending);
    assert_eq!(r.on_frame(src, &f[0], 4_000_000_004), Reassembled::Pending);
    assert_eq!(r.dropped().interrupted, 1);
}

#[test]
fn a_repeated_transfer_id_is_a_duplicate_until_the_timeout() {
    let f = frames("array_1");
    let src = CanId::parse(f[0].0).unwrap().source;
    let mut r = reassembler();
    assert!(matches!(
        r.on_frame(src, &f[0].1, 0),
        Reassembled::Transfer { transfer_id: 0, .. }
    ));
    assert_eq!(r.on_frame(src, &f[0].1, 10), Reassembled::Duplicate);
    assert!(matches!(
        r.on_frame(src, &f[0].1, 1_000_000_011),
        Reassembled::Transfer { .. }
    ));
    // The next transfer ID is a new transfer; so is one from another source.
    let mut next = f[0].1.clone();
    *next.last_mut().unwrap() = tail_byte(true, true, false, 1);
    assert!(matches!(
        r.on_frame(src, &next, 1_000_000_012),
        Reassembled::Transfer { transfer_id: 1, .. }
    ));
    assert!(matches!(
        r.on_frame(src + 1, &next, 1_000_000_013),
        Reassembled::Transfer { .. }
    ));
    // Too long for the type (15 commands max = 60 bytes).
    let mut r = Reassembler::new(dsdl::ARRAY_COMMAND.crc_seed, 4, 1_000_000_000);
    let (src, f) = array3();
    assert_eq!(
        r.on_frame(src, &f[0], 0),
        Reassembled::Malformed(Malformed::TooLong)
    );
}

/// No frame sequence panics the reassembler or delivers more than its limit.
#[test]
fn any_frames_give_a_verdict() {
    let mut x: u64 = 0x2545_F491_4F6C_DD1D;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut r = Reassembler::new(dsdl::ARRAY_COMMAND.crc_seed, 60, 1000);
    let mut buf = [0u8; 10];
    for t in 0..200_000u64 {
        let v = next();
        let len = (v % 11) as usize;
        for b in buf.iter_mut().take(len) {
            *b = next() as u8;
        }
        if let Reassembled::Transfer { payload, .. } =
            r.on_frame((v >> 8) as u8 % 3, &buf[..len], t)
        {
            assert!(payload.len() <= 60);
        }
    }
}

#[test]
fn unique_ids_are_stable_and_differ_by_name() {
    assert_eq!(dsdl::unique_id_of("stage1"), dsdl::unique_id_of("stage1"));
    assert_ne!(dsdl::unique_id_of("stage1"), dsdl::unique_id_of("stage2"));
    // FNV-1a 128 of "" is its offset basis.
    assert_eq!(dsdl::unique_id_of("")[..4], [0x6c, 0x62, 0x27, 0x2e]);
}

#[test]
fn param_getset_requests_decode_and_responses_encode_like_pydronecan() {
    use dsdl::{ParamInfo, ParamRequest, ParamValue, decode_param_request, encode_param_response};
    let p = payload("getset_req_index");
    assert_eq!(
        decode_param_request(&p),
        Some(ParamRequest {
            index: 1234,
            value: ParamValue::Empty,
            name: b""
        })
    );
    let p = payload("getset_req_name");
    assert_eq!(
        decode_param_request(&p).unwrap().name,
        b"tvc_pitch.travel_rad"
    );
    let p = payload("getset_req_set");
    let r = decode_param_request(&p).unwrap();
    assert_eq!((r.value, r.name), (ParamValue::Real(0.5), &b"node_id"[..]));
    // A tag beyond the union, a value cut short, a name too long.
    assert_eq!(decode_param_request(&[0, 7]), None);
    assert_eq!(decode_param_request(&[0, 1, 0, 0]), None);
    assert_eq!(decode_param_request(&[0; 95]), None);
    assert_eq!(decode_param_request(&[0]), None);
    let mut out = [0; dsdl::MAX_PARAM_RESPONSE];
    let info = ParamInfo {
        name: "tvc_pitch.actuator_id".into(),
        value: ParamValue::Integer(1),
        max: ParamValue::Integer(255),
        min: ParamValue::Integer(0),
    };
    let n = encode_param_response(Some(&info), &mut out);
    assert_eq!(out[..n].to_vec(), payload("getset_resp_int"));
    let info = ParamInfo {
        name: "tvc_pitch.travel_rad".into(),
        value: ParamValue::Real(0.174_532_925_199_432_95_f64 as f32),
        max: ParamValue::Empty,
        min: ParamValue::Empty,
    };
    let n = encode_param_response(Some(&info), &mut out);
    assert_eq!(out[..n].to_vec(), payload("getset_resp_real"));
    let n = encode_param_response(None, &mut out);
    assert_eq!(out[..n].to_vec(), payload("getset_resp_empty"));
}
