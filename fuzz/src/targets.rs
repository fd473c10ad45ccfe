//! The bodies of actemu's fuzz targets: each takes arbitrary bytes, feeds
//! them to one reader or wire decoder the way the program does, and checks
//! what must hold whatever the bytes (no panic, no allocation beyond the
//! input's size, round trips where the format has one).
//!
//! One definition, two drivers: the `cargo fuzz` binaries in
//! `fuzz/fuzz_targets/` call these under libFuzzer, and the root test
//! `tests/fuzz_props.rs` includes this file (`#[path]`) and runs the same
//! bodies on the committed corpus and a few hundred seeded mutations of it
//! under `cargo test`. So this file uses only crates that the root package
//! has as dependencies.

use std::path::{Path, PathBuf};

/// The `.Inp` reader: parse, then build, analyse and print every data set
/// the way `actemu model show/check/qdr/matlab` do.
pub fn inp(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = actemu_models::parse_inp(text, "fuzz.Inp") else {
        return;
    };
    let _ = file.titles();
    for set in &file.data_sets {
        let _ = set.validate();
        let Ok(model) = set.build() else {
            continue;
        };
        let _ = model.eigenvalues();
        let _ = model.coupled_eigenvalues();
        let _ = model.is_stable();
        let qdr = actemu_models::QdrSystem::continuous(&model.data.title, &[], &model.ss);
        let text = qdr.to_qdr();
        let _ = actemu_models::to_matlab(&qdr, &actemu_models::function_name(&model.data.title));
        let _ = actemu_models::parse_qdr(&text, "fuzz.Qdr");
        if let Ok(d) = actemu_lti::zoh(&model.ss, 1e-3) {
            let _ = actemu_models::QdrSystem::discrete(&model.data.title, &[], &d).to_qdr();
        }
    }
}

/// Path names that could make a model read block or never end (a device,
/// a FIFO, procfs): a fuzzer that spells one would hang, not find a bug.
/// Refusing them is the loader's job (issue 11, "a model path that names
/// /dev/zero"); the target only keeps the fuzzer out of them.
fn names_a_special_file(text: &str) -> bool {
    ["/dev", "/proc", "/sys", "/run", "\\", "//"]
        .iter()
        .any(|p| text.contains(p))
}

/// The rig loader: `rig::parse` as `actemu check` runs it on a rig file in
/// `dir` (model files are found relative to it), then the loaded rig is
/// described, built and stepped for a few ticks as `run` would.
pub fn rig(data: &[u8], dir: &Path) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if names_a_special_file(text) {
        return;
    }
    let path = dir.join("fuzz.toml");
    let Ok(rig) = actemu_runtime::rig::parse(&path, text) else {
        return;
    };
    let _ = rig.info(true);
    let _ = rig.description();
    let mut sim = rig.lockstep();
    let mut inputs = actemu_runtime::InputFrame::new(rig.actuators.len());
    for k in 0..4u64 {
        for ch in 0..rig.actuators.len() {
            inputs.set_cmd(ch, 0.01 * k as f64, k + 1, 0);
            inputs.set_load(ch, 1.0, k + 1, 0);
        }
        sim.step_with(inputs.channels());
    }
    let _ = sim.status();
}

/// The directory of the shipped rigs, whose `models/` the rig target's
/// inputs name, given the repository root.
pub fn rig_dir(repo_root: &Path) -> PathBuf {
    repo_root.join("launch-configs")
}

/// Actuator names the profile target's rigs have (those of the shipped
/// rigs and of the tests' profiles).
const PROFILE_NAMES: &[&str] = &[
    "a",
    "b",
    "rudder",
    "elevator",
    "fin",
    "elevon_lo",
    "elevon_li",
    "elevon_ri",
    "elevon_ro",
];

/// The profile CSV reader: parse for a rig of [`PROFILE_NAMES`], then the
/// tick arithmetic `sim` does with it (`ticks_through_last_row`) and the
/// stager over every row's tick, at three rates.
pub fn profile(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let names: Vec<String> = PROFILE_NAMES.iter().map(|s| s.to_string()).collect();
    let Ok(p) = actemu_runtime::profile::parse(Path::new("fuzz.csv"), text, &names) else {
        return;
    };
    for dt in [1e-3, 5e-4, 1.0 / 3000.0] {
        let _ = p.ticks_through_last_row(dt);
        let mut stager = actemu_runtime::profile::Stager::new(&p, names.len(), dt);
        let mut last = 0;
        for i in 0..p.rows.len() {
            let k = p.row_tick(i, dt);
            assert!(k >= last, "row ticks must not decrease ({k} after {last})");
            last = k;
            let _ = stager.inputs(k);
        }
    }
}

/// A scratch file for one reader call, private to this thread.
fn scratch(name: &str) -> PathBuf {
    let dir = if Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    let thread = format!("{:?}", std::thread::current().id());
    let thread: String = thread.chars().filter(char::is_ascii_digit).collect();
    dir.join(format!(
        "actemu-fuzz-{}-{thread}-{name}",
        std::process::id()
    ))
}

/// The MCAP reader: the bytes as a log file, read by every log tool
/// (`log info`, `log csv`, `replay`'s rig record and `--verify`, `log
/// recover`). The readers take a path, so the bytes go to a scratch file
/// (in /dev/shm where there is one).
pub fn mcap(data: &[u8]) {
    let input = scratch("in.mcap");
    let output = scratch("out.mcap");
    std::fs::write(&input, data).expect("writing the scratch log");
    let _ = actemu_mcap::log_info(&input);
    let _ = actemu_mcap::log_csv(&input, &mut std::io::sink(), false);
    let _ = actemu_mcap::log_csv(&input, &mut std::io::sink(), true);
    let _ = actemu_mcap::recorded_rig(&input);
    let _ = actemu_mcap::verify(&input);
    let _ = std::fs::remove_file(&output);
    if actemu_mcap::recover(&input, &output).is_ok() {
        let _ = actemu_mcap::log_info(&output);
    }
    let _ = std::fs::remove_file(&output);
    let _ = std::fs::remove_file(&input);
}

/// Takes the next byte, or 0 at the end.
/// The DroneCAN node's receive decision: frames (29-bit id, classic or
/// FD, any bytes, at increasing times) through `NodeDecoder::on_frame` for
/// node 42 with 3 actuators (ids 0, 1, 2; travel on the first two), with
/// `expire` between some of them. Then the transport's split and
/// reassembly of the remaining bytes as one payload.
pub fn dronecan_rx(mut data: &[u8]) {
    use actemu_can::dronecan::transport::{Frame8, Reassembled, Reassembler, split_transfer};
    use actemu_can::dronecan::{MappedActuator, NodeDecoder, NodeEvent, dsdl};
    let map = [
        MappedActuator {
            ch: 0,
            name: "a".into(),
            actuator_id: 0,
            travel_rad: Some(0.2),
            moment_arm_m: None,
        },
        MappedActuator {
            ch: 1,
            name: "b".into(),
            actuator_id: 1,
            travel_rad: Some(1.0),
            moment_arm_m: None,
        },
        MappedActuator {
            ch: 2,
            name: "c".into(),
            actuator_id: 2,
            travel_rad: None,
            moment_arm_m: None,
        },
    ];
    let mut d = NodeDecoder::new(42, &map, 1_000_000);
    let mut now = 0u64;
    let mut frames = 0;
    while data.len() >= 6 && frames < 4096 {
        frames += 1;
        let id = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
        let flags = data[4];
        let len = (data[5] as usize % 65).min(data.len() - 6);
        let frame = &data[6..6 + len];
        data = &data[6 + len..];
        now += (flags as u64 >> 2) * 100_000;
        if flags & 0x80 != 0 {
            d.expire(now);
        }
        d.on_frame(
            id,
            flags & 1 == 0,
            flags & 2 != 0,
            frame,
            now,
            |e| match e {
                NodeEvent::Command { ch, cmd_rad } => {
                    assert!(
                        ch < 3 && cmd_rad.is_finite() && cmd_rad.abs() <= 65504.0,
                        "{e:?}"
                    );
                    if ch < 2 {
                        // UNITLESS is within the travel; POSITION any finite float16.
                        assert!(cmd_rad.abs() <= 65504.0);
                    }
                }
                NodeEvent::Rejected { ch, .. } => assert!(ch < 3),
                NodeEvent::NodeInfoRequest {
                    source,
                    transfer_id,
                    ..
                } => {
                    assert!((1..=127).contains(&source) && source != 42 && transfer_id < 32)
                }
                _ => {}
            },
        );
    }
    // What splits reassembles, byte for byte.
    let payload = &data[..data.len().min(128)];
    let mut split = [Frame8::default(); 20];
    let n = split_transfer(payload, 5, dsdl::ARRAY_COMMAND.crc_seed, &mut split)
        .expect("20 frames hold 128 bytes");
    let mut r = Reassembler::new(dsdl::ARRAY_COMMAND.crc_seed, 128, 1_000_000);
    for (i, f) in split[..n].iter().enumerate() {
        match r.on_frame(7, f.bytes(), 0) {
            Reassembled::Transfer {
                transfer_id,
                payload: got,
            } => {
                assert_eq!(
                    (i + 1, transfer_id, got),
                    (n, 5, payload),
                    "reassembled early or wrong"
                );
            }
            Reassembled::Pending => assert!(i + 1 < n, "the last frame must complete the transfer"),
            other => panic!("frame {i} of a good transfer: {other:?}"),
        }
    }
}

fn take(data: &mut &[u8]) -> u8 {
    match data.split_first() {
        Some((b, rest)) => {
            *data = rest;
            *b
        }
        None => 0,
    }
}

/// The CAN wire decoders of `actemu-can`: a config chosen by the first
/// byte (byte order, 4- or 8-bit counters, mode byte, range limits, one of
/// five resolutions), then frames `[kind, len, payload…]` decoded as
/// commands, load torques or state records, their counters fed to one
/// [`actemu_can::CounterTracker`] per kind. What decodes must encode back
/// to the same value, and a state record to the same bytes.
pub fn can_wire(mut data: &[u8]) {
    use actemu_can::{ByteOrder, CanConfig, CounterTracker, StateValues, WireFlags};
    let c = take(&mut data);
    const LSB: [f64; 5] = [1e-4, 1e-3, 1e-2, 0.1, 1.0 / 4096.0];
    let lsb = LSB[(c as usize >> 5) % LSB.len()];
    let mut cfg = CanConfig {
        byte_order: if c & 1 == 0 {
            ByteOrder::Little
        } else {
            ByteOrder::Big
        },
        counter_bits: if c & 2 == 0 { 4 } else { 8 },
        mode_byte: c & 4 != 0,
        ..CanConfig::default()
    };
    cfg.scaling.cmd_rad_per_lsb = lsb;
    cfg.scaling.load_per_lsb = lsb;
    if c & 8 != 0 {
        cfg.scaling.cmd_max_abs_rad = Some(1.0);
    }
    if c & 16 != 0 {
        cfg.scaling.load_max_abs = Some(100.0);
    }
    let mut cmd_counters = CounterTracker::new(cfg.counter_bits);
    let mut load_counters = CounterTracker::new(cfg.counter_bits);
    let mut last_seq = 0;
    while !data.is_empty() {
        let kind = take(&mut data) % 3;
        let len = (take(&mut data) as usize % 65).min(data.len());
        let (frame, rest) = data.split_at(len);
        data = rest;
        match kind {
            0 => {
                if let Ok(cmd) = actemu_can::decode_command(&cfg, frame) {
                    let (bytes, n) =
                        actemu_can::encode_command(&cfg, cmd.cmd_rad, cmd.counter, cmd.mode);
                    assert_eq!(
                        &bytes[..n],
                        frame,
                        "a command must encode back to its bytes"
                    );
                    if let Ok(actemu_can::Accepted { seq, .. }) = cmd_counters.accept(cmd.counter) {
                        assert!(seq > last_seq, "sequence numbers must increase");
                        assert_eq!(
                            CounterTracker::echo_of(cfg.counter_bits, seq),
                            cmd.counter,
                            "the echo of an accepted frame is its counter"
                        );
                        last_seq = seq;
                    }
                }
            }
            1 => {
                if let Ok(load) = actemu_can::decode_load(&cfg, frame) {
                    let bytes = actemu_can::encode_load(&cfg, load.load, load.counter);
                    assert_eq!(
                        &bytes[..],
                        frame,
                        "a load torque must encode back to its bytes"
                    );
                    let _ = load_counters.accept(load.counter);
                }
            }
            _ => {
                // State records use the default resolutions, for which
                // raw·lsb/lsb rounds back to raw exactly.
                let cfg = CanConfig {
                    byte_order: cfg.byte_order,
                    ..CanConfig::default()
                };
                if let Some(s) = actemu_can::decode_state(&cfg, frame) {
                    let v = StateValues {
                        delta: s.values[0].unwrap_or(f64::NAN),
                        delta_dot: s.values[1].unwrap_or(f64::NAN),
                        delta_ddot: s.values[2].unwrap_or(f64::NAN),
                        flags: WireFlags(s.flags.0),
                        counter: s.counter,
                        echo: s.echo,
                    };
                    let mut out = [0u8; actemu_can::STATE_RECORD_LEN];
                    let clamped = actemu_can::encode_state(&cfg, &v, &mut out);
                    assert!(!clamped, "a decoded record is within range");
                    assert_eq!(
                        &out[..],
                        &frame[..actemu_can::STATE_RECORD_LEN],
                        "a state record must encode back to its bytes"
                    );
                }
            }
        }
    }
}

/// Reads a little-endian `u64` at `off`, 0 past the end.
fn u64_at(data: &[u8], off: usize) -> u64 {
    let mut b = [0u8; 8];
    for (i, x) in b.iter_mut().enumerate() {
        *x = data.get(off + i).copied().unwrap_or(0);
    }
    u64::from_le_bytes(b)
}

/// The iceoryx2 input payloads: the bytes laid over a `Command` and a
/// `LoadTorque` (every bit pattern is one a client can publish), decoded by
/// the rule `ShmPort::poll` applies, for a rig of 1–64 channels (the first
/// byte); a `State` from the same bytes is read the way clients read it.
/// Every channel handed on must be one the rig has and the mask named.
pub fn shm_payload(data: &[u8]) {
    use actemu_shm::{Command, Input, LoadTorque, MAX_CHANNELS, State, StateChannel};
    let n = (data.first().copied().unwrap_or(0) as usize % MAX_CHANNELS) + 1;
    let body = data.get(1..).unwrap_or(&[]);
    let mut cmd = Command::new(n);
    cmd.seq = u64_at(body, 0);
    cmd.t_ns = u64_at(body, 8);
    cmd.valid_mask = u64_at(body, 16);
    let head = u64_at(body, 24);
    cmd.n_channels = head as u32;
    cmd._reserved = (head >> 32) as u32;
    for (i, v) in cmd.values.iter_mut().enumerate() {
        *v = f64::from_bits(u64_at(body, 32 + 8 * i));
    }
    let load = LoadTorque {
        seq: cmd.seq,
        t_ns: cmd.t_ns,
        valid_mask: cmd.valid_mask,
        n_channels: cmd.n_channels,
        _reserved: cmd._reserved,
        values: cmd.values,
    };
    let mut seen = 0u64;
    let r = actemu_shm::decode_command(&cmd, n, |input| {
        let Input::Command {
            channel,
            value,
            seq,
            ..
        } = input
        else {
            panic!("a command message gave {input:?}");
        };
        assert!(channel < n, "channel {channel} of a {n}-channel rig");
        assert_eq!(value.to_bits(), cmd.values[channel].to_bits());
        assert_eq!(seq, cmd.seq);
        seen |= 1 << channel;
    });
    match r {
        Ok(()) => assert_eq!(seen, cmd.valid_mask, "every valid channel, once"),
        Err(_) => assert_eq!(seen, 0, "a rejected message hands on nothing"),
    }
    let mut seen = 0u64;
    let r2 = actemu_shm::decode_load_torque(&load, n, |input| {
        let Input::LoadTorque { channel, .. } = input else {
            panic!("a load-torque message gave {input:?}");
        };
        assert!(channel < n, "channel {channel} of a {n}-channel rig");
        seen |= 1 << channel;
    });
    assert_eq!(r.is_ok(), r2.is_ok(), "one rule for both payloads");
    if r2.is_ok() {
        assert_eq!(seen, load.valid_mask);
    }
    let mut state = State::new(n);
    state.tick = cmd.seq;
    state.n_channels = cmd.n_channels;
    for (i, ch) in state.channels.iter_mut().enumerate() {
        let w = |j: usize| u64_at(body, 64 * i + 8 * j);
        *ch = StateChannel {
            cmd_applied: f64::from_bits(w(0)),
            load_torque: f64::from_bits(w(1)),
            delta: f64::from_bits(w(2)),
            delta_dot: f64::from_bits(w(3)),
            delta_ddot: f64::from_bits(w(4)),
            last_seq: w(5),
            flags: w(6) as u32,
            _reserved: (w(6) >> 32) as u32,
        };
    }
    let valid = state.valid_channels();
    assert!(valid.len() <= MAX_CHANNELS);
    for ch in valid {
        let s = actemu_core::ChannelStatus::from(ch);
        assert_eq!(StateChannel::from(&s).flags, ch.flags);
    }
}

/// Decodes `payload` as a `T`; what decodes must encode to bytes that
/// decode to the same encoding (NaN payloads make `==` on the messages
/// useless, the bytes are exact).
fn cdr_round_trip<T: actemu_msgs::RosMessage>(payload: &[u8]) -> Option<T> {
    let msg = actemu_msgs::decode_cdr::<T>(payload).ok()?;
    let mut once = Vec::new();
    actemu_msgs::encode_cdr_le(&msg, &mut once).expect("a decoded message encodes");
    let again = actemu_msgs::decode_cdr::<T>(&once).expect("an encoded message decodes");
    let mut twice = Vec::new();
    actemu_msgs::encode_cdr_le(&again, &mut twice).expect("a decoded message encodes");
    assert_eq!(once, twice, "{} does not round-trip", T::ROS_TYPE);
    Some(msg)
}

/// The rig names a `~/set_failure` request is checked against.
const FAILURE_NAMES: &[&str] = &["rudder", "elevon_lo", "elevon_ri", "fin_1"];

/// The CDR decoders: the first byte picks a message type of those the
/// ROS 2 port subscribes to (`~/commands`, `~/load_torque`,
/// `~/commands_named`, `~/set_failure`) or the MCAP log stores, the rest
/// is the serialized payload (encapsulation header first). A decoded
/// `set_failure` string goes on to the failure-request parser, whose
/// accepted requests must print and parse back to themselves.
pub fn cdr(data: &[u8]) {
    use actemu_msgs::{control_msgs, sensor_msgs, std_msgs};
    let Some((&which, payload)) = data.split_first() else {
        return;
    };
    match which % 8 {
        0 => {
            let _ = cdr_round_trip::<std_msgs::Float64MultiArray>(payload);
        }
        1 => {
            let _ = cdr_round_trip::<control_msgs::MultiDOFCommand>(payload);
        }
        2 => {
            if let Some(m) = cdr_round_trip::<std_msgs::String>(payload) {
                failure_request(&m.data);
            }
        }
        3 => {
            let _ = cdr_round_trip::<sensor_msgs::JointState>(payload);
        }
        4 => {
            let _ = cdr_round_trip::<control_msgs::DynamicJointState>(payload);
        }
        5 => {
            let _ = cdr_round_trip::<actemu_mcap::TickMsg>(payload);
        }
        6 => {
            let _ = cdr_round_trip::<actemu_mcap::TimingMsg>(payload);
        }
        _ => {
            // The request text as it arrives in a std_msgs/String, without
            // the CDR around it.
            if let Ok(text) = std::str::from_utf8(payload) {
                failure_request(text);
            }
        }
    }
}

/// The `~/set_failure` request parser (`actemu_core::FailureRequest`).
fn failure_request(text: &str) {
    let Ok(r) = actemu_core::FailureRequest::parse(text) else {
        return;
    };
    let _ = r.channels(FAILURE_NAMES);
    let _ = r.commands(FAILURE_NAMES);
    let printed = r.to_string();
    let back = actemu_core::FailureRequest::parse(&printed)
        .unwrap_or_else(|e| panic!("{printed:?} (printed from {text:?}) does not parse: {e}"));
    assert_eq!(back.to_string(), printed, "a request prints back to itself");
}
