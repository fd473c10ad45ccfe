//! `actemu run` with its ROS 2 port against real DDS peers in other
//! processes: the ros2-client test peer (`actemu-ros2-peer`, built with the
//! workspace: `cargo build -p actemu-ros2 --bins`) and the Eclipse Cyclone DDS
//! Python peer. The received states equal what `actemu sim` computes for the
//! applied inputs, bit for bit; bad input is rejected and counted; failures
//! set over `~/set_failure` show in the flags; a restarted peer is served;
//! lockstep publishes `/clock`.
//!
//! Every test that starts DDS re-runs itself inside a private loopback-only
//! network namespace (`actemu_ros2::netns::rerun_test_in_netns`), where it
//! starts `actemu run` and the peers; no DDS participant ever starts in the
//! host namespace. The one test in the host namespace checks that `actemu
//! run` refuses there (the port's guard refuses before any DDS entity exists).

// Channel-indexed loops read closer to the record layout here.
#![allow(clippy::needless_range_loop)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_ros2::netns;
use actemu_testkit::{Profile, Ros2PeerLog, number_after};

use crate::util::{cmd, describe, read_csv, root, shipped_with_name, sim_rows, temp_dir, write};

const NAMES: [&str; 4] = ["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"];
const DT: f64 = 1e-3;

/// The ros2-client peer, built next to `actemu` by a workspace build.
fn peer() -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_actemu")).with_file_name("actemu-ros2-peer");
    assert!(
        p.exists(),
        "{} is missing: build it with `cargo build -p actemu-ros2 --bins` (a workspace `cargo test` does)",
        p.display()
    );
    p
}

/// The shuttle elevon rig (4 actuators, 1 kHz) with the iceoryx2 port off
/// and `[ros2]` at `/hil/<node>`.
fn rig_copy(test: &str, node: &str) -> (PathBuf, PathBuf) {
    rig_copy_with(test, node, "")
}

/// [`rig_copy`] with more `[ros2]` keys.
fn rig_copy_with(test: &str, node: &str, ros2_keys: &str) -> (PathBuf, PathBuf) {
    let dir = temp_dir(&format!("ros2-{test}"));
    let name = format!("t-ros2-{test}-{}", std::process::id());
    let text = format!(
        "{}\n[shm]\nenabled = false\n\n[ros2]\nnamespace = \"/hil\"\nnode_name = \"{node}\"\ndiagnostics_period_s = 0.25\n{ros2_keys}",
        shipped_with_name("shuttle-elevons.toml", &name)
    );
    let path = write(&dir, "rig.toml", &text);
    (dir, path)
}

/// `actemu run <rig> <args>`; stderr lines arrive on the receiver.
// The caller waits for the child it gets back.
#[allow(clippy::zombie_processes)]
fn start(dir: &Path, rig: &Path, args: &[&str]) -> (Child, mpsc::Receiver<String>) {
    crate::util::spawn_run(dir, rig, args)
}

/// Waits for the banner line giving the stamps' epoch (the port is up),
/// returns the epoch and the lines so far.
fn wait_epoch(rx: &mpsc::Receiver<String>) -> (i64, String) {
    let mut seen = String::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) {
        let Ok(l) = rx.recv_timeout(Duration::from_secs(60)) else {
            break;
        };
        seen.push_str(&l);
        seen.push('\n');
        if let Some(rest) = l.trim().strip_prefix("ros2: header stamps are ") {
            let e = rest.split(' ').next().unwrap().parse().unwrap();
            return (e, seen);
        }
    }
    panic!("the ROS 2 port did not start:\n{seen}");
}

/// SIGTERM, then the rest of stderr; the run must exit 0.
fn stop(child: Child, rx: &mpsc::Receiver<String>) -> String {
    crate::util::stop_run(child, rx)
}

/// A dynamic joint state as the peer printed it: the tick (from the stamp)
/// and 7 values per joint (`actemu_ros2::DYNAMIC_INTERFACES`).
struct Djs {
    tick: u64,
    v: Vec<f64>,
}

impl Djs {
    fn get(&self, ch: usize, i: usize) -> f64 {
        self.v[7 * ch + i]
    }
    fn seq(&self, ch: usize) -> u64 {
        self.get(ch, 6) as u64
    }
    fn flags(&self, ch: usize) -> u64 {
        self.get(ch, 5) as u64
    }
}

struct PeerOut {
    js: Vec<u64>,
    djs: Vec<Djs>,
    names_ok: bool,
    /// In the port's acceptance order: (kind, values).
    sent: Vec<(String, Vec<f64>)>,
    diag: usize,
}

fn parse_peer(stdout: &str, epoch: i64) -> PeerOut {
    let tick = |stamp: i64| ((stamp - epoch) as f64 / (DT * 1e9)).round() as u64;
    let log = Ros2PeerLog::parse(stdout, NAMES.len());
    let mut p = PeerOut {
        js: log.joint_states.iter().map(|(st, _)| tick(*st)).collect(),
        // Before `djs` takes the states.
        names_ok: log.dynamic_joint_states.iter().all(|d| d.1),
        djs: log
            .dynamic_joint_states
            .into_iter()
            .map(|(st, _, v)| Djs { tick: tick(st), v })
            .collect(),
        sent: log.sent,
        diag: log.diagnostics.len(),
    };
    p.djs.sort_by_key(|d| d.tick);
    p.djs.dedup_by_key(|d| d.tick);
    p
}

#[test]
fn actemu_run_refuses_ros2_in_the_host_network_namespace() {
    // In the host namespace on purpose, only where the independent check
    // agrees this is not a private namespace: the port's guard must refuse
    // before any DDS entity exists, and the run must not start.
    if netns::check_private_netns().is_ok() {
        return;
    }
    let (dir, rig) = rig_copy("host", "emu_host");
    let out = cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .arg("--duration=1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        err.contains("error: ros2 port: refusing to start a DDS participant: network interfaces"),
        "{}",
        describe(&out)
    );
    assert!(
        !err.contains("actemu run: duration reached"),
        "{}",
        describe(&out)
    );
}

#[test]
fn invalid_ros2_keys_are_refused_with_their_place() {
    let dir = temp_dir("ros2-keys");
    let base = shipped_with_name("shuttle-elevons.toml", "t-ros2-keys");
    let text =
        format!("{base}\n[ros2]\nstates_qos = {{ reliability = \"best_effort\", depth = 0 }}\n");
    let line = text.lines().count();
    let col = text.lines().last().unwrap().find("0 }").unwrap() + 1;
    write(&dir, "rig.toml", &text);
    let out = cmd()
        .current_dir(&dir)
        .args(["check", "rig.toml"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(&format!(
            "rig.toml:{line}:{col}: ros2.states_qos.depth: must be ≥ 1 (got 0)"
        )),
        "{}",
        describe(&out)
    );
    let text = format!("{base}\n[ros2]\ndomian_id = 3\n");
    let line = text.lines().count();
    write(&dir, "rig.toml", &text);
    let out = cmd()
        .current_dir(&dir)
        .args(["check", "rig.toml"])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(&format!(
            "rig.toml:{line}:1: ros2.domian_id: unknown key `domian_id`"
        )),
        "{}",
        describe(&out)
    );
}

/// Whether a change of echoed sequence number or load torque follows a gap
/// in the received ticks (so its tick is unknown).
fn input_hidden_by_a_gap(djs: &[Djs]) -> bool {
    djs.windows(2).any(|w| {
        let (a, b) = (&w[0], &w[1]);
        b.tick != a.tick + 1
            && (0..NAMES.len())
                .any(|c| a.seq(c) != b.seq(c) || a.get(c, 4).to_bits() != b.get(c, 4).to_bits())
    })
}

#[test]
fn ros2_states_equal_sim_for_the_applied_inputs_bad_input_is_counted_failures_show() {
    if !netns::rerun_test_in_netns(
        "ros2::ros2_states_equal_sim_for_the_applied_inputs_bad_input_is_counted_failures_show",
    ) {
        return;
    }
    let n = NAMES.len();
    // Reliable states (and reliable readers in the peer): the comparison
    // needs every tick where an input was applied.
    let (dir, rig) = rig_copy_with(
        "e2e",
        "emu",
        "states_qos = { reliability = \"reliable\", depth = 64 }\n",
    );
    // Still, a reliable writer never waits (a full window fails the publish,
    // counted), so a sample can be lost on a loaded machine; where a lost one
    // hides the tick an input was applied at, the applied inputs cannot be
    // reconstructed, and the scenario runs again on a fresh run (up to 3
    // times; the loss itself is not what this test checks).
    let mut attempt = 0;
    let (p, stderr) = loop {
        attempt += 1;
        let (child, rx) = start(&dir, &rig, &[]);
        let (epoch, _) = wait_epoch(&rx);
        // 20 commands at 50 Hz, 3 named commands, 4 bad messages, a load
        // torque, a failure set and cleared and a bad failure request.
        let out = Command::new(peer())
            .env("ACTEMU_PEER_STATES_RELIABLE", "1")
            .args(["scenario", "/hil/emu", &NAMES.join(","), "20", "50"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", describe(&out));
        let stderr = stop(child, &rx);
        let p = parse_peer(&String::from_utf8(out.stdout).unwrap(), epoch);
        if attempt < 3 && input_hidden_by_a_gap(&p.djs) {
            eprintln!("attempt {attempt}: a lost state hides when an input was applied; again");
            continue;
        }
        // The peer's state readers may match after its first commands went
        // out (discovery on a loaded machine): then the start of the input
        // history is unknown, and the scenario runs again.
        if attempt < 3
            && p.djs
                .first()
                .is_some_and(|f| (0..n).any(|c| f.seq(c) != 0 || f.get(c, 4) != 0.0))
        {
            eprintln!("attempt {attempt}: the first state already had inputs applied; again");
            continue;
        }
        break (p, stderr);
    };
    assert!(p.names_ok, "joint names in config order");
    assert!(p.diag > 0, "no /diagnostics received");
    assert!(p.djs.len() > 500, "{} dynamic joint states", p.djs.len());
    assert!(!p.js.is_empty());

    // Port sequence numbers go to accepted input messages in order: the 20
    // commands, the 3 named ones, the load torque (bad ones get none).
    let kinds: Vec<&str> = p.sent.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(kinds.len(), 24, "{kinds:?}");
    let seq_of = |s: u64| &p.sent[(s - 1) as usize];
    // The named commands set channels n-1, …, 1 (the peer's scenario).
    let named_value = |vals: &[f64], ch: usize| -> Option<f64> {
        (1..n).rev().position(|c| c == ch).map(|k| vals[k])
    };

    let first = &p.djs[0];
    assert!(
        (0..n).all(|c| first.seq(c) == 0 && first.get(c, 4) == 0.0),
        "the first state received already had inputs applied: start earlier"
    );
    // The applied inputs as a profile: a cell where a channel's echoed
    // sequence number or sampled load torque changed from the tick before.
    let mut profile = Profile::new(&NAMES);
    let mut applied = Vec::new();
    for j in 1..p.djs.len() {
        let (prev, s) = (&p.djs[j - 1], &p.djs[j]);
        let new_cmd: Vec<bool> = (0..n).map(|c| s.seq(c) != prev.seq(c)).collect();
        let new_tl = (0..n).any(|c| s.get(c, 4).to_bits() != prev.get(c, 4).to_bits());
        if !(new_cmd.contains(&true) || new_tl) {
            continue;
        }
        assert_eq!(
            s.tick,
            prev.tick + 1,
            "a gap in the received states hides the tick an input was applied at"
        );
        let mut cmd = vec![None; n];
        for c in 0..n {
            if new_cmd[c] {
                let (kind, vals) = seq_of(s.seq(c));
                let v = match kind.as_str() {
                    "cmd" => vals[c],
                    "named" => named_value(vals, c).expect("a named command for this channel"),
                    k => panic!("seq {} is a {k} message", s.seq(c)),
                };
                applied.push(s.seq(c));
                cmd[c] = Some(v);
            }
        }
        let tl: Vec<Option<f64>> = (0..n).map(|c| new_tl.then(|| s.get(c, 4))).collect();
        profile.row(s.tick as f64 * DT, &cmd, &tl);
    }
    // The load torque the peer sent arrived as sent.
    let last = p.djs.last().unwrap();
    let (_, tl) = seq_of(24);
    for c in 0..n {
        assert_eq!(last.get(c, 4), tl[c]);
    }
    applied.sort();
    applied.dedup();
    assert!(applied.len() >= 20, "applied {applied:?}");

    // The failure: `elevon_lo stuck` set, then cleared, shows in its flags.
    let failure = 1 << 4;
    let failed: Vec<u64> = p
        .djs
        .iter()
        .filter(|d| d.flags(0) & failure != 0)
        .map(|d| d.tick)
        .collect();
    assert!(failed.len() > 20, "the failure never showed in the flags");
    assert_eq!(
        last.flags(0) & failure,
        0,
        "the failure was cleared at the end"
    );
    assert!((1..n).all(|c| p.djs.iter().all(|d| d.flags(c) & failure == 0)));
    let fail_from = failed[0];

    let rows = sim_rows(&dir, &rig, &profile, last.tick + 1, DT);
    let mut compared = 0;
    for s in &p.djs {
        let row = &rows[s.tick as usize];
        for c in 0..n {
            // sim knows no run-time failure: channel 0 from the failure on
            // is checked by its flags above.
            if c == 0 && s.tick >= fail_from {
                continue;
            }
            let cell = |j: usize| row[2 + 4 * c + j].parse::<f64>().unwrap().to_bits();
            for (j, what) in ["delta", "delta_dot", "delta_ddot"].iter().enumerate() {
                assert_eq!(
                    cell(j),
                    s.get(c, j).to_bits(),
                    "tick {} channel {c} {what}",
                    s.tick
                );
            }
            assert_eq!(
                row[2 + 4 * c + 3],
                s.flags(c).to_string(),
                "tick {} channel {c} flags",
                s.tick
            );
            compared += 1;
        }
    }
    assert!(compared > 2000, "{compared} values compared");

    // The summary counts what the peer sent and what was refused.
    assert!(
        stderr.contains("ros2: 20 command, 3 named-command and 1 load-torque messages accepted, 4 rejected (wrong length 3, unknown or repeated name 1, unreadable 0); failure requests 2 applied, 1 refused"),
        "{stderr}"
    );
    assert!(stderr.contains("ros2 cmds "), "status line: {stderr}");
}

#[test]
fn a_killed_peer_is_replaced_while_the_run_keeps_its_rate() {
    if !netns::rerun_test_in_netns("ros2::a_killed_peer_is_replaced_while_the_run_keeps_its_rate") {
        return;
    }
    let (dir, rig) = rig_copy("restart", "emu");
    let (child, rx) = start(&dir, &rig, &[]);
    let (epoch, _) = wait_epoch(&rx);
    let names = NAMES.join(",");
    let mut first = Command::new(peer())
        .args(["listen", "/hil/emu", &names, "100000"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(800));
    // SIGKILL: the peer vanishes without saying goodbye.
    first.kill().unwrap();
    first.wait().unwrap();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i64;
    let t_kill = ((now - epoch) as f64 / (DT * 1e9)) as u64;
    let out = Command::new(peer())
        .args(["scenario", "/hil/emu", &names, "5", "50"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stderr = stop(child, &rx);
    let p = parse_peer(&String::from_utf8(out.stdout).unwrap(), epoch);
    let after = p.djs.iter().filter(|d| d.tick > t_kill).count();
    assert!(
        after > 300,
        "the new peer got {after} states after the kill"
    );
    // Its commands moved the actuators.
    assert!(p.djs.iter().any(|d| d.seq(1) > 0));
    assert!(
        stderr.contains("ros2: 5 command, 3 named-command"),
        "{stderr}"
    );
    // The rate held: ticks kept counting at the period (the run ends by
    // signal; its tick count matches the wall time within the overruns),
    // every state reached the port, and overruns stayed within the policy
    // (the rig halts on too many; it was not halted).
    let ticks = number_after(&stderr, "stopped by signal after ");
    assert!(stderr.contains("0 dropped by a full ring"), "{stderr}");
    assert!(!stderr.contains("HALTED"), "{stderr}");
    assert!(ticks > t_kill + 300, "{ticks} ticks, killed at {t_kill}");
}

#[test]
fn lockstep_run_publishes_clock() {
    if !netns::rerun_test_in_netns("ros2::lockstep_run_publishes_clock") {
        return;
    }
    let (dir, rig) = rig_copy("lockstep", "emu");
    let (child, rx) = start(&dir, &rig, &["--lockstep"]);
    let (epoch, _) = wait_epoch(&rx);
    assert_eq!(epoch, 0, "lockstep stamps are model time");
    let out = Command::new(peer())
        // Until 60 /clock messages arrived (a 60 s deadline): a count in a
        // wall-clock window fails on a loaded machine.
        .args(["listen", "/hil/emu", &NAMES.join(","), "60000", "60"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stderr = stop(child, &rx);
    let stdout = String::from_utf8(out.stdout).unwrap();
    let ticks = number_after(&stderr, "signal after ");
    Ros2PeerLog::parse(&stdout, NAMES.len()).assert_clock_in_model_time(ticks, 1_000_000, &stderr);
    assert!(number_after(&stderr, "diagnostics, ") > 0, "{stderr}");
}

fn python() -> Option<PathBuf> {
    actemu_testkit::python(&["cyclonedds"], "crates/actemu-ros2/tests/requirements.txt")
}

#[test]
fn cyclone_dds_python_peer_against_actemu_run() {
    if !netns::rerun_test_in_netns("ros2::cyclone_dds_python_peer_against_actemu_run") {
        return;
    }
    let Some(py) = python() else { return };
    let (dir, rig) = rig_copy("cyclone", "emu");
    let log = dir.join("run.csv");
    // The shipped rig's `[log]` (MCAP) replaced by a CSV log in this
    // directory, read back below.
    let text = std::fs::read_to_string(&rig).unwrap();
    let (i, j) = (text.find("\n[log]").unwrap(), text.find("\n[shm]").unwrap());
    let text = format!(
        "{}\n[log]\nenabled = true\nformat = \"csv\"\npath = {:?}\n{}",
        &text[..i + 1],
        log.display().to_string(),
        &text[j..]
    );
    std::fs::write(&rig, text).unwrap();
    let (child, rx) = start(&dir, &rig, &[]);
    wait_epoch(&rx);
    let script = root().join("crates/actemu-ros2/tests/cyclone_peer.py");
    let out = Command::new(py)
        .arg(script)
        .args(["hil/emu", &NAMES.join(",")])
        .env(
            "CYCLONEDDS_URI",
            "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>",
        )
        .output()
        .unwrap();
    let stderr = stop(child, &rx);
    let stdout = String::from_utf8(out.stdout.clone()).unwrap();
    assert!(out.status.success(), "{}\n{stderr}", describe(&out));
    let kv: HashMap<&str, &str> = stdout.lines().filter_map(|l| l.split_once('=')).collect();
    assert!(kv["joint_states"].parse::<u32>().unwrap() > 100, "{stdout}");
    assert!(
        kv["dynamic_joint_states"].parse::<u32>().unwrap() > 100,
        "{stdout}"
    );
    assert_eq!(kv["names"], NAMES.join(","));
    assert_eq!(kv["interfaces"], actemu_ros2::DYNAMIC_INTERFACES.join(","));
    let sent: Vec<f64> = kv["sent"].split(',').map(|s| s.parse().unwrap()).collect();
    assert_eq!(sent.len(), NAMES.len());
    let summary = stderr
        .lines()
        .find(|l| l.contains("ros2: ") && l.contains("messages accepted"))
        .unwrap_or_else(|| panic!("no ros2 summary in\n{stderr}"));
    assert!(number_after(summary, "ros2: ") >= 1, "{stderr}");
    // Cyclone's commands moved the actuators: in the run's own log every
    // actuator reaches them, and Cyclone saw them applied.
    let (_, rows) = read_csv(&std::fs::read_to_string(&log).unwrap());
    let seen_cmd: Vec<f64> = kv["last_command"]
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(seen_cmd, sent);
    for c in 0..NAMES.len() {
        let reached = rows.iter().any(|r| {
            let d: f64 = r[2 + 4 * c].parse().unwrap();
            (d - sent[c]).abs() < 0.05 * sent[c].abs().max(1e-3)
        });
        assert!(reached, "channel {c} never reached the command {}", sent[c]);
    }
}
