//! The port against real DDS peers in other processes: the ros2-client test
//! peer (`actemu-ros2-peer`) and a Python Eclipse Cyclone DDS client.
//!
//! Every test re-runs itself inside a private loopback-only network namespace
//! (`actemu_ros2::netns::rerun_test_in_netns`); no DDS participant ever
//! starts in the host namespace.

// Channel-indexed loops read closer to the model than zipped iterators here.
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

use actemu_core::testing::servo_with_float;
use actemu_core::{
    ChannelConfig, ChannelInput, ChannelStatus, Executive, Flags, InputBus, OutputRecord, Rig,
    RigBuilder, RunReport, SchedConfig, failure_queue, output_ring,
};
use actemu_ros2::{PortHandle, Ros2Config, SpawnOptions, netns, spawn};
use actemu_testkit::Ros2PeerLog;
use std::collections::HashMap;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

const DT: f64 = 1e-3;
const PEER: &str = env!("CARGO_BIN_EXE_actemu-ros2-peer");

fn names() -> Vec<String> {
    ["rudder", "elevon_l", "elevon_r"]
        .map(String::from)
        .to_vec()
}

fn rig() -> Rig {
    let mut b = RigBuilder::new(DT);
    for (i, _) in names().iter().enumerate() {
        b = b.channel(
            ChannelConfig::default(),
            servo_with_float(DT, 40.0 + 10.0 * i as f64),
        );
    }
    b.build().unwrap()
}

/// Every tick the rig ran: its sampled inputs and statuses.
type Record = Vec<(u64, Vec<ChannelInput>, Vec<ChannelStatus>)>;

struct Emulator {
    rt: tokio::runtime::Runtime,
    port: Option<PortHandle>,
    stop: Arc<AtomicBool>,
    exec: Option<JoinHandle<Result<RunReport, actemu_core::SchedError>>>,
    recorder: Option<JoinHandle<Record>>,
}

impl Emulator {
    /// A 3-actuator rig at 1 kHz in real time, with the ROS 2 port and a
    /// second output ring recording every tick for the comparison.
    fn start(cfg: &Ros2Config) -> Emulator {
        let n = names().len();
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let mut bus = InputBus::new(n);
        let w = bus.writer();
        let (ftx, frx) = failure_queue(16);
        // 4 s of ticks: the port's task, descheduled on a loaded 2-core
        // machine, must not lose one (the test checks ticks_dropped == 0).
        let (port_sink, port_rx) = output_ring(4096, n, 1);
        let (rec_sink, mut rec_rx) = output_ring(1 << 15, n, 1);
        // The port is woken by each tick, as `actemu run` does it.
        let (ntx, nrx) = actemu_core::notify::tick_notifier(cfg.state_decimation).unwrap();
        let port = spawn(
            rt.handle(),
            cfg,
            &names(),
            DT,
            w,
            port_rx,
            SpawnOptions {
                failures: Some(ftx),
                lockstep: false,
                permit: None,
                other_ports: None,
                tick_waiter: Some(nrx),
                rig_name: "dds-test".into(),
            },
        )
        .unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let exec = Executive::new(rig(), SchedConfig::new(1_000_000))
            .inputs(bus.into_sampler())
            .failures(frx)
            .output(port_sink)
            .notifier(ntx)
            .output(rec_sink)
            .spawn(stop.clone())
            .unwrap();
        let recorder = std::thread::spawn(move || {
            let mut rec: Record = Vec::new();
            let mut cur: Option<(u64, Vec<ChannelInput>, Vec<ChannelStatus>)> = None;
            loop {
                match rec_rx.pop() {
                    Some(OutputRecord::Tick { tick, .. }) => {
                        if let Some(c) = cur.take() {
                            rec.push(c);
                        }
                        cur = Some((tick, Vec::new(), Vec::new()));
                    }
                    Some(OutputRecord::Channel { input, status, .. }) => {
                        let c = cur.as_mut().unwrap();
                        c.1.push(input);
                        c.2.push(status);
                    }
                    None if rec_rx.is_abandoned() => break,
                    None => std::thread::sleep(std::time::Duration::from_micros(200)),
                }
            }
            rec.extend(cur);
            assert_eq!(rec_rx.dropped_ticks(), 0, "the test's recorder fell behind");
            rec
        });
        Emulator {
            rt,
            port: Some(port),
            stop,
            exec: Some(exec),
            recorder: Some(recorder),
        }
    }

    fn port(&self) -> &PortHandle {
        self.port.as_ref().unwrap()
    }

    fn stop(mut self) -> (actemu_ros2::PortStats, RunReport, Record) {
        self.stop.store(true, Ordering::Relaxed);
        let report = self.exec.take().unwrap().join().unwrap().unwrap();
        let rec = self.recorder.take().unwrap().join().unwrap();
        let stats = self.port.take().unwrap().shutdown();
        self.rt.shutdown_timeout(std::time::Duration::from_secs(1));
        (stats, report, rec)
    }
}

/// Replays the recorded sampled inputs through a `LockstepRunner` on the same
/// rig, with the ROS 2 failure requests re-applied at the ticks they acted
/// (the FAILURE flag of channel 0 rises and falls there), and returns the
/// statuses by record index.
fn lockstep_statuses(rec: &Record) -> Vec<Vec<ChannelStatus>> {
    use actemu_core::{Failure, FailureAction, FailureCommand};
    let mut ls = Executive::new(rig(), SchedConfig::new(1_000_000)).into_lockstep();
    let mut failed = false;
    rec.iter()
        .map(|(_, inputs, status)| {
            let now = status[0].flags.contains(Flags::FAILURE);
            if now != failed {
                let action = if now {
                    FailureAction::Set(Failure::Stuck)
                } else {
                    FailureAction::ClearAll
                };
                ls.rig_mut()
                    .apply(FailureCommand { channel: 0, action })
                    .unwrap();
                failed = now;
            }
            ls.step_with(inputs).to_vec()
        })
        .collect()
}

struct PeerOutput {
    /// stamp → (position, velocity, effort)
    js: Vec<(i64, Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// stamp → 7 values per joint
    djs: Vec<(i64, bool, Vec<f64>)>,
    diag: Vec<String>,
    sent_cmd: Vec<Vec<f64>>,
    sent_named: Vec<Vec<f64>>,
    sent_load: Vec<Vec<f64>>,
}

fn parse_peer(stdout: &str, n: usize) -> PeerOutput {
    let log = Ros2PeerLog::parse(stdout, n);
    let sent = |kind: &str| -> Vec<Vec<f64>> {
        log.sent
            .iter()
            .filter(|(k, _)| k == kind)
            .map(|(_, v)| v.clone())
            .collect()
    };
    PeerOutput {
        js: log
            .joint_states
            .iter()
            .map(|(stamp, v)| {
                assert_eq!(v.len(), 3 * n, "JS {stamp}: {v:?}");
                (
                    *stamp,
                    v[..n].to_vec(),
                    v[n..2 * n].to_vec(),
                    v[2 * n..].to_vec(),
                )
            })
            .collect(),
        sent_cmd: sent("cmd"),
        sent_named: sent("named"),
        sent_load: sent("load"),
        djs: log.dynamic_joint_states,
        diag: log.diagnostics,
    }
}

/// Tick-indexed stamps (`stamps = "tick"`): these tests find each
/// sample's tick from its stamp; the default deadline stamps have their own
/// test.
fn test_cfg() -> Ros2Config {
    Ros2Config {
        namespace: "/hil".into(),
        node_name: "emu".into(),
        diagnostics_period_s: 0.25,
        stamps: actemu_ros2::StampMode::Tick,
        ..Ros2Config::default()
    }
}

fn tick_of(stamp: i64, epoch: i64) -> u64 {
    ((stamp - epoch) as f64 / (DT * 1e9)).round() as u64
}

#[test]
fn ros2_client_peer_commands_in_states_out_equal_lockstep() {
    if !netns::rerun_test_in_netns("ros2_client_peer_commands_in_states_out_equal_lockstep") {
        return;
    }
    let n = names().len();
    let emu = Emulator::start(&test_cfg());
    let epoch = emu.port().stamp_epoch_ns();
    assert_eq!(emu.port().topic_prefix(), "/hil/emu");
    let out = Command::new(PEER)
        // Until 2500 joint states arrived (besides the scenario's events):
        // well over a second of /diagnostics periods after the last reject.
        .args([
            "scenario",
            "/hil/emu",
            &names().join(","),
            "40",
            "200",
            "2500",
        ])
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    assert!(out.status.success(), "peer failed: {out:?}");
    let (stats, report, rec) = emu.stop();
    let stdout = String::from_utf8(out.stdout).unwrap();
    let peer = parse_peer(&stdout, n);
    eprintln!("port stats: {stats:?}");
    eprintln!("run: {} ticks, {} overruns", report.ticks, report.overruns);

    // Counters: 40 commands, 3 named, 1 load torque; 3 wrong lengths (cmd
    // n+1, load n−1, named values/names mismatch), 1 unknown name; 2 failure
    // requests applied, 1 refused.
    assert_eq!(stats.commands, 40);
    assert_eq!(stats.commands_named, 3);
    assert_eq!(stats.load_torques, 1);
    assert_eq!(stats.rejected_length, 3);
    assert_eq!(stats.rejected_name, 1);
    assert_eq!(stats.failure_requests, 2);
    assert_eq!(stats.failure_rejected, 1);
    assert_eq!(stats.read_errors, 0);
    assert_eq!(stats.ticks_dropped, 0);
    assert!(stats.diagnostics >= 2, "{stats:?}");
    // diagnostic_updater's names (`<node>: <task>`, `<node>/<actuator>`,
    // spaces printed as `_`) and the rig's name as hardware_id.
    for want in [
        "emu:_timing",
        "emu:_ros2_port",
        "emu/rudder",
        "emu/elevon_r",
    ] {
        assert!(
            peer.diag.iter().any(|d| d == want),
            "{want}: {:?}",
            peer.diag
        );
    }
    assert!(
        stdout
            .lines()
            .filter(|l| l.starts_with("DIAG "))
            .all(|l| l.split_whitespace().nth(3) == Some("dds-test")),
        "hardware_id"
    );
    // The port's level judges each period: WARN in the period of the
    // rejects, OK again once a period passed without any.
    let port_levels: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("DIAG "))
        .filter(|l| l.split_whitespace().nth(1) == Some("emu:_ros2_port"))
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert!(
        port_levels.contains(&"1"),
        "no WARN for the rejects: {port_levels:?}"
    );
    assert_eq!(port_levels.last(), Some(&"0"), "{port_levels:?}");

    // Every command that was sampled was applied (cmd_applied, no limits
    // configured) with the value sent under its port sequence number. Sample
    // & hold: a message superseded before the next tick's sample is never
    // seen (a scheduling hiccup can deliver two at once), but the last of
    // each phase is held for 100 ms and must be.
    let applied = |seq: u64, ch: usize| {
        rec.iter()
            .find(|(_, i, _)| i[ch].cmd.seq == seq)
            .map(|(_, i, s)| (i[ch].cmd.value, s[ch].cmd_applied))
    };
    let mut sampled = 0;
    for (i, v) in peer.sent_cmd.iter().enumerate() {
        for ch in 0..n {
            match applied(i as u64 + 1, ch) {
                Some(got) => {
                    assert_eq!(got, (v[ch], v[ch]), "cmd {i} ch {ch}");
                    sampled += 1;
                }
                None => assert!(i + 1 < peer.sent_cmd.len(), "last command never sampled"),
            }
        }
    }
    assert!(sampled > n * peer.sent_cmd.len() / 2, "{sampled} samples");
    assert_eq!(peer.sent_named.len(), 3);
    let sel: Vec<usize> = (1..n).rev().collect();
    for (j, v) in peer.sent_named.iter().enumerate() {
        for (k, &ch) in sel.iter().enumerate() {
            match applied(41 + j as u64, ch) {
                Some(got) => assert_eq!(got, (v[k], v[k]), "named {j}"),
                None => assert!(j < 2, "last named command never sampled"),
            }
        }
        // The actuator left out keeps its last plain command.
        assert!(applied(41 + j as u64, 0).is_none());
    }
    let last = &rec.last().unwrap().2;
    assert_eq!(last[0].last_seq, 40);
    assert_eq!(last[1].last_seq, 43);
    // The bad messages never reached the tick: 0.3 was never commanded.
    assert!(
        rec.iter()
            .all(|(_, i, _)| i.iter().all(|c| c.cmd.value != 0.3))
    );
    // Load torque staged.
    let tl = &peer.sent_load[0];
    assert!((0..n).all(|ch| last[ch].load_torque == tl[ch]));
    // The failure was set and cleared from ROS 2.
    let first_fail = rec
        .iter()
        .position(|(_, _, s)| s[0].flags.contains(Flags::FAILURE))
        .expect("rudder stuck never became active");
    assert!(
        !last[0].flags.contains(Flags::FAILURE),
        "rudder clear did not clear"
    );
    assert!(
        rec[first_fail..]
            .iter()
            .any(|(_, _, s)| !s[0].flags.contains(Flags::FAILURE))
    );

    // Published states equal a LockstepRunner fed the same sampled inputs
    // (and the same failure requests at the same ticks), bit for bit.
    let ls = lockstep_statuses(&rec);
    for (i, r) in rec.iter().enumerate() {
        assert_eq!(ls[i], r.2, "real time and lockstep differ at record {i}");
    }
    let by_tick: HashMap<u64, usize> = rec.iter().enumerate().map(|(i, r)| (r.0, i)).collect();
    let mut compared = 0;
    for (stamp, pos, vel, eff) in &peer.js {
        let idx = by_tick[&tick_of(*stamp, epoch)];
        let s = &ls[idx];
        for ch in 0..n {
            assert_eq!(
                pos[ch].to_bits(),
                s[ch].delta.to_bits(),
                "tick {idx} ch {ch}"
            );
            assert_eq!(vel[ch].to_bits(), s[ch].delta_dot.to_bits());
            assert_eq!(eff[ch].to_bits(), s[ch].load_torque.to_bits());
        }
        compared += 1;
    }
    for (stamp, names_ok, v) in &peer.djs {
        assert!(names_ok);
        let idx = by_tick[&tick_of(*stamp, epoch)];
        let s = &ls[idx];
        for ch in 0..n {
            let want = [
                s[ch].delta,
                s[ch].delta_dot,
                s[ch].delta_ddot,
                s[ch].cmd_applied,
                s[ch].load_torque,
                s[ch].flags.0 as f64,
                s[ch].last_seq as f64,
            ];
            for (k, w) in want.iter().enumerate() {
                assert_eq!(
                    v[7 * ch + k].to_bits(),
                    w.to_bits(),
                    "djs tick {idx} ch {ch} if {k}"
                );
            }
        }
    }
    // Best-effort: most, not necessarily all, states arrive.
    assert!(compared > 200, "only {compared} joint states compared");
    assert!(peer.djs.len() > 200);
    // The actuators moved.
    assert!(peer.js.iter().any(|(_, p, _, _)| p[0] > 0.01));
}

#[test]
fn peer_restart_is_served_while_the_rate_holds() {
    if !netns::rerun_test_in_netns("peer_restart_is_served_while_the_rate_holds") {
        return;
    }
    let emu = Emulator::start(&test_cfg());
    let epoch = emu.port().stamp_epoch_ns();
    let args = ["listen", "/hil/emu", &names().join(","), "100000"];
    let mut first = Command::new(PEER)
        .args(args)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    let before = emu.port().stats();
    // SIGKILL: the peer vanishes without saying goodbye (its DDS lease expires).
    first.kill().unwrap();
    first.wait().unwrap();
    let t_kill = tick_of(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as i64,
        epoch,
    );
    // Until 300 joint states arrived (60 s deadline), not a count in a
    // wall-clock window; 150 of them must be from after the kill (on a
    // loaded machine the first ones can be ticks whose deadline, their
    // stamp, came before the kill but which were published after it).
    let out = Command::new(PEER)
        .args([
            "listen",
            "/hil/emu",
            &names().join(","),
            "60000",
            "0",
            "300",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let (stats, report, _rec) = emu.stop();
    let peer = parse_peer(&String::from_utf8(out.stdout).unwrap(), names().len());
    // The port kept draining every tick (nothing dropped), kept publishing,
    // and the new peer got states from after the kill.
    assert_eq!(stats.ticks_dropped, 0);
    assert_eq!(report.dropped_ticks, [0, 0]);
    assert!(stats.states_published > before.states_published);
    let after: Vec<u64> = peer
        .js
        .iter()
        .map(|j| tick_of(j.0, epoch))
        .filter(|&k| k > t_kill)
        .collect();
    assert!(
        after.len() >= 150,
        "the restarted peer got {} states after the kill",
        after.len()
    );
    eprintln!(
        "restart: {} ticks, {} overruns, new peer got {} states",
        report.ticks,
        report.overruns,
        after.len()
    );
}

/// topic_based_ros2_control-style wiring: `~/commands` as
/// sensor_msgs/JointState (position by joint name) on a remapped topic, the
/// states on a remapped absolute `/joint_states`. A command naming an
/// unknown joint is rejected whole and counted; the good ones move every
/// actuator to the commanded position.
#[test]
fn joint_state_commands_on_remapped_topics() {
    if !netns::rerun_test_in_netns("joint_state_commands_on_remapped_topics") {
        return;
    }
    let mut cfg = Ros2Config {
        commands_type: actemu_ros2::CommandsType::JointState,
        ..test_cfg()
    };
    cfg.topics.commands = Some("hw/joint_commands".into());
    cfg.topics.joint_states = Some("/joint_states".into());
    let emu = Emulator::start(&cfg);
    let out = Command::new(PEER)
        .args([
            "jscmd",
            "/hil/emu/hw/joint_commands",
            "/joint_states",
            &names().join(","),
            "0.05",
        ])
        .output()
        .unwrap();
    let (stats, _, rec) = emu.stop();
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(stdout.contains("REACHED"), "{stdout}\n{stats:?}");
    assert_eq!(stats.rejected_name, 1, "{stats:?}");
    assert!(stats.commands >= 1, "{stats:?}");
    let last = &rec.last().unwrap().2;
    assert!(last.iter().all(|s| s.cmd_applied == 0.05), "{last:?}");
}

/// The default stamps: each state's `header.stamp` is the wall-clock time
/// of its tick's deadline. On the period grid, never after the sample
/// arrived, and within a tick plus transport of the arrival (median), with
/// no drift from the first samples to the last.
#[test]
fn states_are_stamped_with_their_tick_deadline_on_the_wall_clock() {
    if !netns::rerun_test_in_netns("states_are_stamped_with_their_tick_deadline_on_the_wall_clock")
    {
        return;
    }
    let cfg = Ros2Config {
        stamps: actemu_ros2::StampMode::Deadline,
        ..test_cfg()
    };
    let wall = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as i64
    };
    let t0 = wall();
    let emu = Emulator::start(&cfg);
    // Until 2000 joint states arrived (60 s deadline).
    let out = Command::new(PEER)
        .args([
            "listen",
            "/hil/emu",
            &names().join(","),
            "60000",
            "0",
            "2000",
        ])
        .output()
        .unwrap();
    let (_stats, report, _rec) = emu.stop();
    let t1 = wall();
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    // RECV <stamp_ns> <wall-clock receive time, ns>
    let recv: Vec<(i64, i64)> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("RECV "))
        .map(|l| {
            let (a, b) = l.split_once(' ').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    assert!(recv.len() >= 2000, "{} states", recv.len());
    let first = recv[0].0;
    for &(stamp, at) in &recv {
        assert!(
            t0 < stamp && stamp < t1,
            "stamp {stamp} outside the run {t0}..{t1}"
        );
        assert_eq!(
            (stamp - first) % 1_000_000,
            0,
            "stamp {stamp} off the 1 ms grid"
        );
        assert!(stamp < at, "stamp {stamp} after its arrival {at}");
    }
    let median = |v: &[(i64, i64)]| {
        let mut d: Vec<i64> = v.iter().map(|(s, a)| a - s).collect();
        d.sort();
        d[d.len() / 2]
    };
    let (head, tail) = (median(&recv[..500]), median(&recv[recv.len() - 500..]));
    eprintln!(
        "arrival − stamp: median {head} ns (first 500), {tail} ns (last 500); {} ticks, {} skipped periods",
        report.ticks, report.skipped_periods
    );
    // A tick (the sample is computed after its deadline) plus transport,
    // and on a loaded machine the port's wake-up: 0.1–0.6 ms median on a
    // quiet one, 3.6 ms seen with every core busy (903 of 3300 periods
    // skipped). The bounds still refuse the old stamps (start time + k·dt),
    // which were 32 ms behind at start and fell back by every skipped
    // period (65 → 314 ms under load).
    // A starved run (a loop that skipped over a tenth of its periods,
    // e.g. with every core busy) measures the scheduler, not the stamps:
    // 25–35 ms medians were seen with 1600 of 4500 periods skipped. The
    // grid and ordering checks above hold there too; the stamps' lag over
    // a long run is the bench's (`ros2_latency --stamps`).
    if report.skipped_periods * 10 > report.ticks + report.skipped_periods {
        eprintln!(
            "lag bounds not checked: {} of {} periods skipped",
            report.skipped_periods,
            report.ticks + report.skipped_periods
        );
        return;
    }
    assert!(head < 20_000_000 && tail < 20_000_000, "{head} {tail}");
    assert!((tail - head).abs() < 10_000_000, "drift: {head} → {tail}");
}

fn python() -> Option<std::path::PathBuf> {
    actemu_testkit::python(&["cyclonedds"], "crates/actemu-ros2/tests/requirements.txt")
}

#[test]
fn cyclone_dds_python_peer_reads_states_and_moves_the_actuators() {
    if !netns::rerun_test_in_netns("cyclone_dds_python_peer_reads_states_and_moves_the_actuators") {
        return;
    }
    let Some(py) = python() else { return };
    let n = names().len();
    let emu = Emulator::start(&test_cfg());
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_peer.py");
    let out = Command::new(py)
        .arg(script)
        .args(["hil/emu", &names().join(",")])
        .env(
            "CYCLONEDDS_URI",
            "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>",
        )
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    let (stats, _report, rec) = emu.stop();
    let stdout = String::from_utf8(out.stdout).unwrap();
    eprintln!("{stdout}\nport stats: {stats:?}");
    assert!(out.status.success());
    let kv: HashMap<&str, &str> = stdout.lines().filter_map(|l| l.split_once('=')).collect();
    assert_eq!(
        kv["done"], "True",
        "the states never carried the command: {stdout}"
    );
    assert!(kv["joint_states"].parse::<u32>().unwrap() >= 150);
    assert!(kv["dynamic_joint_states"].parse::<u32>().unwrap() >= 150);
    assert_eq!(kv["names"], names().join(","));
    assert_eq!(kv["interfaces"], actemu_ros2::DYNAMIC_INTERFACES.join(","));
    // What Cyclone sent was applied, and Cyclone saw the actuators move to it.
    let sent: Vec<f64> = kv["sent"].split(',').map(|s| s.parse().unwrap()).collect();
    assert_eq!(sent.len(), n);
    assert!(stats.commands >= 1);
    let last = &rec.last().unwrap().2;
    for ch in 0..n {
        assert_eq!(last[ch].cmd_applied, sent[ch]);
    }
    let seen: Vec<f64> = kv["last_position"]
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    for ch in 0..n {
        assert!(
            (seen[ch] - sent[ch]).abs() < 0.05 * sent[ch].abs(),
            "ch {ch}: Cyclone saw {} for command {}",
            seen[ch],
            sent[ch]
        );
    }
    let seen_cmd: Vec<f64> = kv["last_command"]
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(seen_cmd, sent);
}

#[test]
fn spawn_refuses_the_host_network_namespace() {
    // Runs in the host namespace on purpose, but only where the independent
    // check agrees this is the host's (PID 1's) namespace: with the test
    // interlock on, spawn must refuse before any DDS entity exists.
    if netns::refuse_host_netns().is_ok() {
        return;
    }
    if std::env::var_os(netns::REQUIRE_ENV).is_none_or(|v| v != "1") {
        // This very test again, with the interlock switched on.
        let st = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["spawn_refuses_the_host_network_namespace", "--exact"])
            .env(netns::REQUIRE_ENV, "1")
            .status()
            .unwrap();
        assert!(st.success(), "{st}");
        return;
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let mut bus = InputBus::new(3);
    let (_sink, rx) = output_ring(4, 3, 1);
    let r = spawn(
        rt.handle(),
        &Ros2Config::default(),
        &names(),
        DT,
        bus.writer(),
        rx,
        SpawnOptions::default(),
    );
    let e = r.unwrap_err();
    assert!(matches!(e, actemu_ros2::PortOpenError::Netns(_)), "{e}");
    assert!(
        e.to_string()
            .contains("refusing to start a DDS participant: this is the host's network namespace"),
        "{e}"
    );
}

#[test]
fn lockstep_publishes_clock_and_stamps_with_model_time() {
    if !netns::rerun_test_in_netns("lockstep_publishes_clock_and_stamps_with_model_time") {
        return;
    }
    let n = names().len();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let mut bus = InputBus::new(n);
    let (sink, rx) = output_ring(256, n, 1);
    let port = spawn(
        rt.handle(),
        &test_cfg(),
        &names(),
        DT,
        bus.writer(),
        rx,
        SpawnOptions {
            failures: None,
            lockstep: true,
            permit: None,
            other_ports: None,
            tick_waiter: None,
            rig_name: "dds-test".into(),
        },
    )
    .unwrap();
    assert_eq!(port.stamp_epoch_ns(), 0);
    let mut ls = Executive::new(rig(), SchedConfig::new(1_000_000))
        .inputs(bus.into_sampler())
        .output(sink)
        .into_lockstep();
    // Until 100 /clock messages arrived (60 s deadline).
    let mut peer = Command::new(PEER)
        .args(["listen", "/hil/emu", &names().join(","), "60000", "100"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // An external clock stepping the lockstep rig: one tick per 2 ms of wall
    // time, i.e. model time runs at half speed.
    let mut ticks = 0u64;
    while peer.try_wait().unwrap().is_none() && ticks < 60_000 {
        ls.step();
        ticks += 1;
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let out = peer.wait_with_output().unwrap();
    let stats = port.shutdown();
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    Ros2PeerLog::parse(&stdout, n).assert_clock_in_model_time(
        ticks,
        1_000_000,
        &format!("{stats:?}"),
    );
    // States are stamped with model time: the same tick base as /clock.
    let peer = parse_peer(&stdout, n);
    assert!(!peer.js.is_empty());
    assert!(
        peer.js
            .iter()
            .all(|j| j.0 % 1_000_000 == 0 && j.0 < ticks as i64 * 1_000_000)
    );
}

/// Two network namespaces joined by a veth pair, made inside this test's
/// own private namespace: this one (`dv0`, 198.18.0.1/24) and a child
/// (`dv1`, 198.18.0.2/24) held open by a `sleep` in it. 198.18.0.0/15 is
/// the benchmarking range; these addresses exist only in the two
/// namespaces, and nothing is routed anywhere else.
struct VethPair {
    holder: std::process::Child,
}

impl VethPair {
    fn new() -> VethPair {
        let sh = |script: &str| {
            let st = Command::new("sh").args(["-c", script]).status().unwrap();
            assert!(st.success(), "{script}: {st}");
        };
        let holder = Command::new("unshare")
            .args(["-n", "sleep", "600"])
            .spawn()
            .unwrap();
        let pid = holder.id();
        // Until the holder is in its own namespace (generous deadline).
        let own = std::fs::read_link("/proc/self/ns/net").unwrap();
        let t0 = std::time::Instant::now();
        while std::fs::read_link(format!("/proc/{pid}/ns/net")).is_ok_and(|n| n == own) {
            assert!(t0.elapsed().as_secs() < 60, "unshare never moved");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        sh(&format!(
            "ip link add dv0 type veth peer name dv1 && ip link set dv1 netns {pid} \
             && ip addr add 198.18.0.1/24 dev dv0 && ip link set dv0 up"
        ));
        // Multicast routed to the veth there (the peer's only interface).
        sh(&format!(
            "nsenter -t {pid} -n sh -c 'ip link set lo up && ip addr add 198.18.0.2/24 dev dv1 && ip link set dv1 up && ip route add 224.0.0.0/4 dev dv1'"
        ));
        VethPair { holder }
    }

    /// `program` run in the child namespace.
    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("nsenter");
        c.args(["-t", &self.holder.id().to_string(), "-n", "--"])
            .arg(program);
        c
    }
}

impl Drop for VethPair {
    fn drop(&mut self) {
        let _ = self.holder.kill();
        let _ = self.holder.wait();
    }
}

fn cyclone_uri(interface: &str) -> String {
    format!(
        "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"{interface}\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>"
    )
}

/// A Cyclone DDS peer counting `~/joint_states` of `/hil/<node>` on
/// `domain` (until `min` arrived, `stop_file` exists, or 60 s), through
/// `interface`; `veth`: in the child namespace.
fn discover(
    py: &std::path::Path,
    veth: Option<&VethPair>,
    interface: &str,
    node: &str,
    domain: u16,
    min: u32,
    stop_file: &std::path::Path,
) -> std::process::Child {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cyclone_discover.py");
    let mut c = match veth {
        Some(v) => v.command(py),
        None => Command::new(py),
    };
    c.arg(script)
        .args([
            &format!("hil/{node}"),
            &domain.to_string(),
            &min.to_string(),
            "60",
        ])
        .arg(stop_file)
        .env("CYCLONEDDS_URI", cyclone_uri(interface))
        .stdout(Stdio::piped())
        .spawn()
        .unwrap()
}

fn seen(child: std::process::Child) -> (u32, String) {
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success(), "{stdout}");
    let n = stdout
        .lines()
        .find_map(|l| l.strip_prefix("seen="))
        .unwrap_or_else(|| panic!("{stdout}"))
        .parse()
        .unwrap();
    (n, stdout)
}

/// The discovery range and the domain on a network of two namespaces: a
/// Cyclone DDS peer across the veth pair discovers the node under SUBNET
/// (on its domain only), and not under LOCALHOST, OFF or SUBNET pinned to
/// `lo`. Each negative is judged while a positive control (a peer that does
/// see the node, or the node's own publish count for OFF) shows the node
/// was up and discoverable, plus 3 s.
#[test]
fn discovery_range_and_domain_across_a_veth_pair() {
    use actemu_ros2::DiscoveryRange as R;
    if !netns::rerun_test_in_netns("discovery_range_and_domain_across_a_veth_pair") {
        return;
    }
    let Some(py) = python() else { return };
    let veth = VethPair::new();
    let dir = std::env::temp_dir().join(format!("actemu-discovery-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = |node: &str, domain: u16, range: R, interfaces: &[&str]| Ros2Config {
        node_name: node.into(),
        domain_id: Some(domain),
        discovery_range: Some(range),
        interfaces: interfaces.iter().map(|s| s.to_string()).collect(),
        ..test_cfg()
    };
    let window = std::time::Duration::from_secs(3);

    // SUBNET, domain 7: the remote peer on domain 7 sees the node; one on
    // domain 8 does not.
    let emu = Emulator::start(&cfg("subnet", 7, R::Subnet, &[]));
    let stop = dir.join("subnet.stop");
    let other = discover(&py, Some(&veth), "dv1", "subnet", 8, 1, &stop);
    let (n, out) = seen(discover(&py, Some(&veth), "dv1", "subnet", 7, 20, &stop));
    assert!(
        n >= 20,
        "SUBNET: the peer across the veth saw {n} states\n{out}"
    );
    std::thread::sleep(window);
    std::fs::write(&stop, "").unwrap();
    let (n, out) = seen(other);
    assert_eq!(n, 0, "another domain saw the node\n{out}");
    eprintln!("SUBNET: seen across the veth on domain 7, not on domain 8");
    emu.stop();

    // SUBNET pinned to dv0 (the key `interfaces`): still seen across it.
    let emu = Emulator::start(&cfg("pinned", 7, R::Subnet, &["dv0"]));
    let (n, out) = seen(discover(
        &py,
        Some(&veth),
        "dv1",
        "pinned",
        7,
        20,
        &dir.join("never"),
    ));
    assert!(n >= 20, "interfaces = [dv0]: {n}\n{out}");
    emu.stop();

    // LOCALHOST, and SUBNET pinned to lo: a peer on this host (lo) sees the
    // node, the one across the veth does not.
    for (node, range, ifs) in [
        ("local", R::Localhost, &[][..]),
        ("lo_only", R::Subnet, &["lo"][..]),
    ] {
        let emu = Emulator::start(&cfg(node, 7, range, ifs));
        let stop = dir.join(format!("{node}.stop"));
        let remote = discover(&py, Some(&veth), "dv1", node, 7, 1, &stop);
        let (n, out) = seen(discover(
            &py,
            None,
            "lo",
            node,
            7,
            20,
            &stop.with_extension("never"),
        ));
        assert!(
            n >= 20,
            "{range:?} {ifs:?}: the peer on this host saw {n}\n{out}"
        );
        std::thread::sleep(window);
        std::fs::write(&stop, "").unwrap();
        let (n, out) = seen(remote);
        assert_eq!(n, 0, "{range:?} {ifs:?}: seen across the veth\n{out}");
        eprintln!("{range:?} {ifs:?}: seen on this host, not across the veth");
        emu.stop();
    }

    // OFF: nothing discovers the node, here or across the veth, while it
    // publishes (its own count shows it).
    let emu = Emulator::start(&cfg("off", 7, R::Off, &[]));
    let stop = dir.join("off.stop");
    let remote = discover(&py, Some(&veth), "dv1", "off", 7, 1, &stop);
    let local = discover(&py, None, "lo", "off", 7, 1, &stop);
    let t0 = std::time::Instant::now();
    while emu.port().stats().states_published < 1000 {
        assert!(t0.elapsed().as_secs() < 60, "the node never published");
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(window);
    std::fs::write(&stop, "").unwrap();
    for (what, p) in [("across the veth", remote), ("on this host", local)] {
        let (n, out) = seen(p);
        assert_eq!(n, 0, "OFF: seen {what}\n{out}");
    }
    let (stats, _, _) = emu.stop();
    eprintln!(
        "OFF: unseen while it published {} states",
        stats.states_published
    );
    let _ = std::fs::remove_dir_all(&dir);
}
