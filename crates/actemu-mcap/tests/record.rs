//! End-to-end tests of the recorder and the log tools: lockstep and real-time
//! runs of a rig of the shipped Flixan models, decoded by the Python `mcap`
//! packages, verified by replay, tampered with, killed and terminated.

use actemu_core::testing::servo_with_float;
use actemu_core::{
    ActuatorDescription, ChannelConfig, CommandTimeout, Executive, Failure, FailureAction,
    FailureCommand, FailureKind, InputBus, PlantSpec, PositionLimits, RateLimit, RigDescription,
    SchedConfig, TimeoutAction, failure_log, failure_queue, output_ring,
};
use actemu_mcap::{
    LogCompression, LogConfig, Recorder, TickMsg, VerifyStop, log_csv, log_info, recover, rewrite,
    ring_capacity_ticks, verify,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("actemu-mcap-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A rig of three shipped Flixan models (discretized at `dt`) plus the
/// core's 3-state servo, with limits, a rate limit and a command timeout.
fn rig_record(dt: f64) -> RigDescription {
    let inp = actemu_models::read_inp(
        manifest_dir().join("../../launch-configs/models/actor_models.inp"),
    )
    .unwrap();
    let mut rec = RigDescription::new("test-rig", dt, 42)
        .config("rigs/test.toml", "name = \"test-rig\"\nrate_hz = 1000\n");
    let mut taken = 0;
    for d in &inp.data_sets {
        let Ok(m) = d.build() else { continue };
        let (Ok(nominal), Ok(float)) = (m.ss.discretize(dt), m.float_ss.discretize(dt)) else {
            continue;
        };
        let plant = PlantSpec {
            nominal,
            float: Some(float),
            delta_state: m.delta_state,
            delta_dot_state: m.delta_dot_state,
        };
        let cfg = ChannelConfig {
            name: format!("act{taken}"),
            position_limits: Some(PositionLimits {
                min_rad: -0.3,
                max_rad: 0.3,
            }),
            rate_limit: Some(RateLimit {
                up_rad_s: 2.0,
                down_rad_s: 2.0,
            }),
            ..Default::default()
        };
        rec = rec.actuator(
            ActuatorDescription::new(&cfg, &plant)
                .model(d.title.clone())
                .continuous(&m.ss, Some(&m.float_ss)),
        );
        taken += 1;
        if taken == 3 {
            break;
        }
    }
    assert_eq!(taken, 3, "three shipped models build");
    let cfg = ChannelConfig {
        name: "servo".into(),
        timeout: Some(CommandTimeout {
            after_s: 0.02,
            action: TimeoutAction::Hold,
        }),
        ..Default::default()
    };
    rec.actuator(
        ActuatorDescription::new(&cfg, &servo_with_float(dt, 60.0)).model("core servo fixture"),
    )
}

/// Command of channel `ch` at tick `k`.
fn cmd(ch: usize, k: u64) -> f64 {
    0.2 * (k as f64 * 0.013 + ch as f64).sin()
}

fn python() -> Option<PathBuf> {
    actemu_testkit::python(
        &["mcap", "mcap_ros2"],
        "crates/actemu-msgs/tests/requirements.txt",
    )
}

/// Decodes `log` with Python; returns (counts.json, joint_states.csv).
fn python_decode(log: &Path, dir: &Path) -> Option<(serde_json::Value, String)> {
    let py = python()?;
    let out = Command::new(py)
        .arg(manifest_dir().join("tests/decode_log.py"))
        .arg(log)
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "decode_log.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let counts: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("counts.json")).unwrap()).unwrap();
    Some((
        counts,
        std::fs::read_to_string(dir.join("joint_states.csv")).unwrap(),
    ))
}

/// Runs `ticks` lockstep ticks through the executive's own input bus and
/// failure queue into a recorder thread; returns the log path.
fn lockstep_log(dir: &Path, ticks: u64, cfg: &LogConfig) -> PathBuf {
    let rec = rig_record(1e-3);
    let n = rec.actuators.len();
    let path = dir.join("lockstep.mcap");
    let mut bus = InputBus::new(n);
    let mut w = bus.writer();
    let (mut ftx, frx) = failure_queue(16);
    let (fsink, flog) = failure_log(64);
    // Lockstep outruns the recorder: a ring for the whole run means no drop.
    let (sink, rx) = output_ring(ticks as usize + 1, n, 1);
    let recorder = Recorder::spawn(cfg, &path, &rec, rx, Some(flog)).unwrap();
    let mut sim = Executive::new(rec.build_rig().unwrap(), SchedConfig::new(rec.period_ns()))
        .inputs(bus.into_sampler())
        .failures(frx)
        .failure_log(fsink)
        .output(sink)
        .into_lockstep();
    for k in 0..ticks {
        for ch in 0..n {
            // The servo's commands stop at tick 1000: its timeout fires.
            if ch == 3 && k >= 1000 {
                continue;
            }
            let v = if ch == 2 && k == 300 {
                f64::NAN
            } else {
                cmd(ch, k)
            };
            w.stage_cmd_with(ch, v, k + 1, k * 1_000_000).unwrap();
            w.stage_load_with(ch, 5.0 * (k as f64 * 0.002).cos(), k + 1, k * 1_000_000)
                .unwrap();
        }
        w.publish();
        let failure = |channel, action| FailureCommand { channel, action };
        match k {
            500 => ftx
                .send(failure(1, FailureAction::Set(Failure::Stuck)))
                .unwrap(),
            900 => ftx
                .send(failure(1, FailureAction::Clear(FailureKind::Stuck)))
                .unwrap(),
            1200 => ftx
                .send(failure(
                    0,
                    FailureAction::Set(Failure::Drift { rate_rad_s: 0.05 }),
                ))
                .unwrap(),
            _ => {}
        }
        sim.step();
    }
    drop(sim);
    let s = recorder.finish().unwrap();
    assert_eq!(s.ticks, ticks);
    assert_eq!(s.dropped_ticks, 0);
    assert_eq!(
        s.failure_commands,
        [500, 900, 1200].iter().filter(|&&k| k < ticks).count() as u64
    );
    path
}

fn csv_delta_columns(csv: &str, n: usize) -> Vec<(u64, Vec<u64>)> {
    csv.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let d = (0..n)
                .map(|i| f[2 + 4 * i].parse::<f64>().unwrap().to_bits())
                .collect();
            (f[0].parse().unwrap(), d)
        })
        .collect()
}

#[test]
fn lockstep_log_decodes_in_python_matches_csv_and_replays_bit_for_bit() {
    let dir = tmp("lockstep");
    let ticks = 2000;
    let log = lockstep_log(&dir, ticks, &LogConfig::default());

    let info = log_info(&log).unwrap();
    println!("{info}");
    assert_eq!(info.ticks, ticks);
    assert_eq!(
        (info.first_tick, info.last_tick),
        (Some(0), Some(ticks - 1))
    );
    assert_eq!(info.dropped_ticks, 0);
    assert!(info.finished);
    assert_eq!(info.channels.len(), 7);
    assert!(info.channels.iter().all(|c| c.encoding == "cdr"));
    let set: Vec<_> = info
        .failures
        .iter()
        .filter(|f| f.kind == "failure_set")
        .map(|f| (f.tick, f.actuator.as_str()))
        .collect();
    // A command queued before tick k's sample acts at tick k.
    assert_eq!(set, [(500, "act1"), (1200, "act0")]);
    assert!(
        info.failures
            .iter()
            .any(|f| f.kind == "failure_cleared" && f.tick == 900)
    );
    assert_eq!(info.events.get("rejected_input"), Some(&1));
    assert_eq!(info.events.get("timeout"), Some(&1));

    let report = verify(&log).unwrap();
    println!("{report}");
    assert!(report.passed(), "{report}");
    assert_eq!(report.ticks_checked, ticks);
    assert_eq!(report.failures_applied, 3);
    assert_eq!(report.joint_states_checked, ticks);

    let mut csv = Vec::new();
    assert_eq!(log_csv(&log, &mut csv, false).unwrap().rows, ticks);
    let csv = String::from_utf8(csv).unwrap();
    assert!(
        csv.starts_with("tick,t,act0.delta,act0.delta_dot,act0.delta_ddot,act0.flags,act1.delta")
    );
    let ours = csv_delta_columns(&csv, 4);

    if let Some((counts, js)) = python_decode(&log, &dir) {
        let c = &counts["counts"];
        for t in [
            "joint_states",
            "dynamic_joint_states",
            "commands",
            "load_torque",
            "timing",
            "actemu/tick",
        ] {
            assert_eq!(c[format!("/test_rig/{t}")], ticks, "{t}: {counts}");
        }
        assert!(c["/test_rig/events"].as_u64().unwrap() >= 5, "{counts}");
        assert_eq!(
            counts["schemas"]["/test_rig/actemu/tick"],
            "actemu_msgs/msg/Tick"
        );
        assert_eq!(
            counts["schemas"]["/test_rig/joint_states"],
            "sensor_msgs/msg/JointState"
        );
        // Every actuator carries the one interface list of actemu-msgs, each
        // value equal to its field of the lossless tick (checked in Python).
        assert_eq!(
            counts["interfaces"],
            serde_json::json!([actemu_msgs::DYNAMIC_INTERFACES]),
            "{counts}"
        );
        let meta: Vec<&str> = counts["metadata"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert!(
            meta.contains(&"actemu")
                && meta.contains(&"actemu.actuator.3")
                && meta.contains(&"actemu.summary"),
            "{meta:?}"
        );
        let theirs: Vec<(u64, Vec<u64>)> = js
            .lines()
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[0].parse().unwrap(),
                    f[1..]
                        .iter()
                        .map(|v| v.parse::<f64>().unwrap().to_bits())
                        .collect(),
                )
            })
            .collect();
        assert_eq!(theirs.len(), ours.len());
        assert_eq!(
            theirs, ours,
            "python-decoded δ equals log csv δ, bit for bit"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_log_with_one_altered_output_sample_fails_verification_at_that_tick() {
    let dir = tmp("tamper");
    let log = lockstep_log(
        &dir,
        1500,
        &LogConfig {
            compression: LogCompression::Lz4,
            ..Default::default()
        },
    );
    let topic = "/test_rig/actemu/tick";
    let bad = dir.join("bad.mcap");
    rewrite(&log, &bad, &LogConfig::default(), |t, seq, data| {
        if t == topic && seq == 777 {
            let mut m: TickMsg = actemu_msgs::decode_cdr(data).unwrap();
            m.delta[2] = f64::from_bits(m.delta[2].to_bits() ^ 1);
            actemu_msgs::encode_cdr_le(&m, data).unwrap();
        }
    })
    .unwrap();
    let r = verify(&bad).unwrap();
    println!("{r}");
    assert!(!r.passed());
    let m = r.mismatch.as_ref().unwrap();
    assert_eq!((m.tick, m.channel, m.field), (777, 2, "delta"));
    assert_eq!(r.ticks_checked, 777);

    // The same for the ROS topic: joint_states must agree with the tick record.
    let bad_js = dir.join("bad_js.mcap");
    rewrite(&log, &bad_js, &LogConfig::default(), |t, seq, data| {
        if t == "/test_rig/joint_states" && seq == 1234 {
            let mut m: actemu_msgs::sensor_msgs::JointState =
                actemu_msgs::decode_cdr(data).unwrap();
            m.position[0] += 1e-9;
            actemu_msgs::encode_cdr_le(&m, data).unwrap();
        }
    })
    .unwrap();
    let r = verify(&bad_js).unwrap();
    let m = r.mismatch.as_ref().unwrap();
    assert_eq!(
        (m.tick, m.channel, m.field),
        (1234, 0, "joint_states.position")
    );

    // An unaltered rewrite still verifies.
    let same = dir.join("same.mcap");
    rewrite(&log, &same, &LogConfig::default(), |_, _, _| {}).unwrap();
    assert!(verify(&same).unwrap().passed());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_log_with_dropped_ticks_verifies_up_to_the_gap() {
    let dir = tmp("gap");
    let log = lockstep_log(&dir, 400, &LogConfig::default());
    let cut = dir.join("gap.mcap");
    rewrite(&log, &cut, &LogConfig::default(), |t, seq, data| {
        if t == "/test_rig/actemu/tick" && seq == 200 {
            let mut m: TickMsg = actemu_msgs::decode_cdr(data).unwrap();
            m.tick = 201; // as if tick 200 had been dropped
            actemu_msgs::encode_cdr_le(&m, data).unwrap();
        }
    })
    .unwrap();
    let r = verify(&cut).unwrap();
    assert_eq!(
        r.stopped,
        Some(VerifyStop::Gap {
            expected: 200,
            found: 201
        })
    );
    assert_eq!(r.ticks_checked, 200);
    assert!(!r.passed());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs a real-time executive at 1 kHz with a command writer thread and a
/// failure sender, recording through the recorder thread, until `stop`.
fn real_time_run(
    path: &Path,
    cfg: &LogConfig,
    stop: &'static AtomicBool,
    max_ticks: Option<u64>,
) -> (u64, actemu_mcap::RecordSummary) {
    let dt = 1e-3;
    let rec = rig_record(dt);
    let n = rec.actuators.len();
    let mut bus = InputBus::new(n);
    let mut w = bus.writer();
    let (mut ftx, frx) = failure_queue(16);
    let (fsink, flog) = failure_log(64);
    let (sink, rx) = output_ring(ring_capacity_ticks(1.0 / dt, n), n, 1);
    let recorder = Recorder::spawn(cfg, path, &rec, rx, Some(flog)).unwrap();
    let mut exec = Executive::new(rec.build_rig().unwrap(), SchedConfig::new(rec.period_ns()))
        .inputs(bus.into_sampler())
        .failures(frx)
        .failure_log(fsink)
        .output(sink);
    if let Some(m) = max_ticks {
        exec = exec.max_ticks(m);
    }
    let done = Arc::new(AtomicBool::new(false));
    let done2 = done.clone();
    let feeder = std::thread::spawn(move || {
        let t0 = Instant::now();
        let mut k = 0u64;
        let mut failed = false;
        while !done2.load(Ordering::Relaxed) {
            for ch in 0..n {
                w.stage_cmd(ch, cmd(ch, k)).unwrap();
                w.stage_load(ch, 3.0).unwrap();
            }
            w.publish();
            if !failed && t0.elapsed() > Duration::from_millis(300) {
                let _ = ftx.send(FailureCommand {
                    channel: 0,
                    action: FailureAction::Set(Failure::Oscillatory {
                        amplitude_rad: 0.02,
                        frequency_hz: 5.0,
                    }),
                });
                failed = true;
            }
            k += 1;
            std::thread::sleep(Duration::from_micros(700));
        }
    });
    let report = exec.run(stop).unwrap();
    done.store(true, Ordering::Relaxed);
    feeder.join().unwrap();
    let ticks = report.ticks;
    drop(report);
    (ticks, recorder.finish().unwrap())
}

#[test]
fn a_real_time_runs_log_replays_bit_for_bit() {
    static STOP: AtomicBool = AtomicBool::new(false);
    let dir = tmp("realtime");
    let path = dir.join("rt.mcap");
    let (ticks, s) = real_time_run(&path, &LogConfig::default(), &STOP, Some(1200));
    assert_eq!(s.ticks, ticks);
    assert_eq!(s.dropped_ticks, 0);
    assert_eq!(s.failure_commands, 1);
    let r = verify(&path).unwrap();
    println!("{r}");
    assert!(r.passed(), "{r}");
    assert_eq!(r.ticks_checked, ticks);
    assert_eq!(r.failures_applied, 1);
    let info = log_info(&path).unwrap();
    assert_eq!(info.ticks, ticks);
    assert!(s.writer_cpu_ns > 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The child side of the signal tests: when `ACTEMU_MCAP_CHILD_LOG` is set
/// this test runs a real-time recording into that file until SIGTERM (or
/// SIGKILL); otherwise it does nothing.
#[test]
fn child_process_records_until_signalled() {
    static STOP: AtomicBool = AtomicBool::new(false);
    let Some(path) = std::env::var_os("ACTEMU_MCAP_CHILD_LOG") else {
        return;
    };
    extern "C" fn on_term(_: libc::c_int) {
        STOP.store(true, Ordering::SeqCst);
    }
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe { libc::signal(libc::SIGTERM, on_term as *const () as libc::sighandler_t) };
    let cfg = LogConfig {
        chunk_size_bytes: 16 * 1024,
        ..Default::default()
    };
    let (ticks, s) = real_time_run(Path::new(&path), &cfg, &STOP, None);
    println!("child finished: {ticks} ticks, {} written", s.ticks);
}

fn spawn_child(log: &Path) -> std::process::Child {
    actemu_testkit::rerun_test("child_process_records_until_signalled")
        .env("ACTEMU_MCAP_CHILD_LOG", log)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// Waits until the log has grown past `bytes` (several chunks).
fn wait_for_size(log: &Path, bytes: u64, child: &mut std::process::Child) {
    let t0 = Instant::now();
    loop {
        if std::fs::metadata(log).map(|m| m.len()).unwrap_or(0) > bytes {
            return;
        }
        if let Some(st) = child.try_wait().unwrap() {
            panic!("child exited early: {st}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "the log never grew past {bytes} bytes"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn kill_9_mid_run_keeps_every_complete_chunk_and_recover_finishes_the_log() {
    let dir = tmp("kill9");
    let log = dir.join("killed.mcap");
    let mut child = spawn_child(&log);
    wait_for_size(&log, 200_000, &mut child);
    actemu_testkit::send_signal(&child, libc::SIGKILL);
    let st = child.wait().unwrap();
    assert!(!st.success());

    let cut = log_info(&log).unwrap();
    println!("{cut}");
    assert!(!cut.finished);
    assert!(cut.ticks > 100, "{cut}");
    assert_eq!(cut.first_tick, Some(0));
    // What is there replays, but an unfinished log does not pass.
    let r = verify(&log).unwrap();
    assert!(r.mismatch.is_none() && r.stopped.is_none(), "{r}");
    assert!(r.ticks_checked > 100, "{r}");
    assert!(!r.finished && !r.passed(), "{r}");
    assert!(r.to_string().contains("NOT passed"), "{r}");

    let fixed = dir.join("recovered.mcap");
    let s = recover(&log, &fixed).unwrap();
    // The kill can split the last tick across the lost chunk: recover
    // keeps whole ticks only, so exactly the ticks every per-tick channel
    // has (here every channel but the events is per tick).
    let whole = cut
        .channels
        .iter()
        .filter(|c| !c.topic.ends_with("/events"))
        .map(|c| c.messages)
        .min()
        .unwrap();
    assert!(whole + 1 >= cut.ticks && whole <= cut.ticks, "{cut}");
    assert_eq!(s.ticks, whole, "{s}");
    let info = log_info(&fixed).unwrap();
    assert!(info.finished && info.damage.is_empty(), "{info}");
    assert_eq!(info.ticks, whole);
    assert_eq!(info.last_tick, Some(whole - 1));
    for c in info
        .channels
        .iter()
        .filter(|c| !c.topic.ends_with("/events"))
    {
        assert_eq!(
            c.messages, whole,
            "{} ends on a whole tick:\n{info}",
            c.topic
        );
    }
    assert!(verify(&fixed).unwrap().passed());
    if let Some((counts, _)) = python_decode(&fixed, &dir) {
        assert_eq!(counts["counts"]["/test_rig/actemu/tick"], whole, "{counts}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_mid_run_finishes_the_log_cleanly() {
    let dir = tmp("sigterm");
    let log = dir.join("term.mcap");
    let mut child = spawn_child(&log);
    wait_for_size(&log, 100_000, &mut child);
    actemu_testkit::sigterm(&child);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "child: {}", out.status);
    let info = log_info(&log).unwrap();
    println!("{info}");
    assert!(info.finished, "{info}");
    assert_eq!(info.dropped_ticks, 0);
    let r = verify(&log).unwrap();
    assert!(r.passed(), "{r}");
    assert!(r.finished);
    if let Some((counts, _)) = python_decode(&log, &dir) {
        assert_eq!(
            counts["counts"]["/test_rig/actemu/tick"], info.ticks,
            "{counts}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ring_drops_are_counted_logged_and_stop_replay_at_the_gap() {
    let dir = tmp("drops");
    let rec = rig_record(1e-3);
    let n = rec.actuators.len();
    let path = dir.join("drops.mcap");
    // A 4-tick ring drained every 10 ticks: 6 of every 10 ticks are dropped.
    let (sink, mut rx) = output_ring(4, n, 1);
    let mut sim = Executive::new(rec.build_rig().unwrap(), SchedConfig::new(rec.period_ns()))
        .output(sink)
        .into_lockstep();
    let mut log = actemu_mcap::LogWriter::create(&path, &LogConfig::default(), &rec).unwrap();
    for k in 0..100 {
        sim.step();
        if k % 10 == 9 {
            log.drain(&mut rx, None).unwrap();
        }
    }
    assert_eq!(
        log.stats().dropped_ticks,
        60,
        "ticks 4..=9 of every 10 dropped"
    );
    let s = log.finish().unwrap();
    assert_eq!((s.ticks, s.dropped_ticks), (40, 60));
    let info = log_info(&path).unwrap();
    assert_eq!(info.dropped_ticks, 60);
    assert!(
        info.events.get("dropped_ticks").is_some_and(|&c| c >= 9),
        "{info}"
    );
    let r = verify(&path).unwrap();
    assert_eq!(
        r.stopped,
        Some(VerifyStop::Gap {
            expected: 4,
            found: 10
        })
    );
    assert_eq!(r.ticks_checked, 4);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn decimated_topics_hold_every_nth_tick_and_the_log_still_replays() {
    let dir = tmp("decimate");
    let cfg = LogConfig {
        joint_states_every: 10,
        dynamic_joint_states_every: 5,
        timing_every: 100,
        ..Default::default()
    };
    let log = lockstep_log(&dir, 600, &cfg);
    let info = log_info(&log).unwrap();
    let count = |t: &str| {
        info.channels
            .iter()
            .find(|c| c.topic == format!("/test_rig/{t}"))
            .map(|c| c.messages)
    };
    assert_eq!(count("joint_states"), Some(60));
    assert_eq!(count("dynamic_joint_states"), Some(120));
    assert_eq!(count("timing"), Some(6));
    assert_eq!(count("actemu/tick"), Some(600));
    let r = verify(&log).unwrap();
    assert!(r.passed(), "{r}");
    assert_eq!(r.joint_states_checked, 60);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn log_config_reads_from_toml_and_rejects_unknown_keys() {
    let c: LogConfig =
        toml::from_str("compression = \"lz4\"\nchunk_size_bytes = 65536\njoint_states_every = 4\n")
            .unwrap();
    assert_eq!(c.compression, LogCompression::Lz4);
    assert_eq!(c.chunk_size_bytes, 65536);
    assert_eq!(c.joint_states_every, 4);
    assert_eq!(c.commands_every, 1);
    assert!(c.validate().is_ok());
    let e = toml::from_str::<LogConfig>("compresion = \"lz4\"\n").unwrap_err();
    assert!(e.to_string().contains("compresion"), "{e}");
}

#[test]
fn a_zstd_log_falls_back_to_lz4_chunks_while_the_ring_is_backed_up_and_still_replays() {
    let dir = tmp("fallback");
    let rec = rig_record(1e-3);
    let n = rec.actuators.len();
    let path = dir.join("fallback.mcap");
    // 1000 ticks wait in a 1024-tick ring when the writer starts: above
    // half full it writes lz4 chunks, below an eighth zstd again.
    let (sink, mut rx) = output_ring(1024, n, 1);
    let mut sim = Executive::new(rec.build_rig().unwrap(), SchedConfig::new(rec.period_ns()))
        .output(sink)
        .into_lockstep();
    let cfg = LogConfig {
        chunk_size_bytes: 4096,
        ..Default::default()
    };
    assert_eq!(cfg.compression, LogCompression::Zstd);
    let mut log = actemu_mcap::LogWriter::create(&path, &cfg, &rec).unwrap();
    log.fall_back_on_backlog(rx.capacity_ticks());
    let mut inputs = vec![actemu_core::ChannelInput::default(); n];
    for k in 0..1000u64 {
        for (ch, x) in inputs.iter_mut().enumerate() {
            x.cmd = actemu_core::Sample {
                value: cmd(ch, k),
                seq: k + 1,
                stamp_ns: k * 1_000_000,
            };
        }
        sim.step_with(&inputs);
    }
    log.drain(&mut rx, None).unwrap();
    let s = log.finish().unwrap();
    assert_eq!((s.ticks, s.dropped_ticks), (1000, 0));

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let codecs: Vec<&str> = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compression.as_str())
        .collect();
    let first_lz4 = codecs.iter().position(|&c| c == "lz4").expect("lz4 chunks");
    let last_lz4 = codecs.iter().rposition(|&c| c == "lz4").unwrap();
    assert!(
        codecs[last_lz4 + 1..].iter().all(|&c| c == "zstd") && last_lz4 + 1 < codecs.len(),
        "zstd again once the ring drained: {codecs:?}"
    );
    assert!(
        codecs[..first_lz4].iter().all(|&c| c == "zstd"),
        "{codecs:?}"
    );
    let info = log_info(&path).unwrap();
    assert_eq!(info.events.get("compression"), Some(&2), "{info}");
    assert!(info.finished);
    let r = verify(&path).unwrap();
    assert!(r.passed(), "{r:?}");
    assert_eq!(r.ticks_checked, 1000);
    // The Python `mcap` reader (Foxglove's format, chunk by chunk) reads
    // the mixed file whole.
    if let Some((counts, _)) = python_decode(&path, &dir) {
        let c = &counts["counts"];
        for t in ["joint_states", "dynamic_joint_states", "actemu/tick"] {
            assert_eq!(c[format!("/test_rig/{t}")], 1000, "{t}: {counts}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
