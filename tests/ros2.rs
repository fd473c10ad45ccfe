//! `actemu run` with its ROS 2 port against real DDS peers in other
//! processes: the ros2-client test peer (`actemu-ros2-peer`, built with the
//! workspace: `cargo build -p actemu-ros2 --bins`) and the Eclipse Cyclone DDS
//! Python peer. What only this port has: named commands, failures set over
//! `~/set_failure`, `/diagnostics`, `/clock` in lockstep, a killed peer
//! (gone without a goodbye) replaced, the network-namespace guard, Cyclone
//! interop. What every port must do (the state stream equal to `sim`, the
//! echo, rejects counted, freshness merge, reconnect, shutdown, a full
//! ring) is the Port conformance suite's (`conformance::ros2`).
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
use actemu_testkit::{Ros2PeerLog, number_after};

use crate::util::{cmd, describe, read_csv, root, shipped_with_name, temp_dir, write};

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
/// and `[ros2]` at `/hil/<node>`, with tick-indexed stamps (the tests read
/// each state's tick from its stamp).
fn rig_copy(test: &str, node: &str) -> (PathBuf, PathBuf) {
    rig_copy_with(test, node, "")
}

/// [`rig_copy`] with more `[ros2]` keys.
fn rig_copy_with(test: &str, node: &str, ros2_keys: &str) -> (PathBuf, PathBuf) {
    let dir = temp_dir(&format!("ros2-{test}"));
    let name = format!("t-ros2-{test}-{}", std::process::id());
    let text = format!(
        "{}\n[shm]\nenabled = false\n\n[ros2]\nnamespace = \"/hil\"\nnode_name = \"{node}\"\ndiagnostics_period_s = 0.25\nstamps = \"tick\"\n{ros2_keys}",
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
    fn seq(&self, ch: usize) -> u64 {
        self.v[7 * ch + 6] as u64
    }
}

/// The dynamic joint states the peer printed, in tick order.
fn parse_peer(stdout: &str, epoch: i64) -> Vec<Djs> {
    let tick = |stamp: i64| ((stamp - epoch) as f64 / (DT * 1e9)).round() as u64;
    let log = Ros2PeerLog::parse(stdout, NAMES.len());
    let mut djs: Vec<Djs> = log
        .dynamic_joint_states
        .into_iter()
        .map(|(st, _, v)| Djs { tick: tick(st), v })
        .collect();
    djs.sort_by_key(|d| d.tick);
    djs.dedup_by_key(|d| d.tick);
    djs
}

#[test]
fn actemu_run_refuses_ros2_in_the_host_network_namespace_under_the_test_interlock() {
    // In the host namespace on purpose, only where the independent check
    // agrees this is PID 1's namespace: with ACTEMU_DDS_REQUIRE_PRIVATE_NETNS=1
    // the port's guard must refuse before any DDS entity exists, and the run
    // must not start. (Without it the product runs in any namespace; that is
    // shown inside a private namespace with a veth pair, never here.)
    if netns::refuse_host_netns().is_ok() {
        return;
    }
    let (dir, rig) = rig_copy("host", "emu_host");
    let out = cmd()
        .current_dir(&dir)
        .env(netns::REQUIRE_ENV, "1")
        .arg("run")
        .arg(&rig)
        .arg("--duration=1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        err.contains("error: ros2 port: refusing to start a DDS participant: this is the host's network namespace"),
        "{}",
        describe(&out)
    );
    assert!(
        !err.contains("actemu run: duration reached"),
        "{}",
        describe(&out)
    );
}

/// The shipped rig's commented `[ros2]` example, uncommented, is a valid
/// section; `check` says which domain and discovery range apply and why:
/// the rig's keys over the ROS 2 environment. (No DDS: check opens
/// nothing.)
#[test]
fn check_says_which_domain_and_discovery_range_apply_and_why() {
    let dir = temp_dir("ros2-check");
    let shipped = shipped_with_name("shuttle-elevons.toml", "t-ros2-check");
    let mut in_ros2 = false;
    let uncommented: String = shipped
        .lines()
        .map(|l| {
            if l == "# [ros2]" {
                in_ros2 = true;
            } else if in_ros2 && !l.starts_with("# ") {
                in_ros2 = false;
            }
            let l = if in_ros2 {
                l.strip_prefix("# ").unwrap_or(l)
            } else {
                l
            };
            format!("{l}\n")
        })
        .collect();
    assert!(
        uncommented.contains("\n[ros2]\n"),
        "the shipped rig has a commented [ros2] example"
    );
    write(&dir, "rig.toml", &uncommented);
    let check = |env: &[(&str, &str)]| {
        let mut c = cmd();
        c.current_dir(&dir).args(["check", "rig.toml"]);
        c.env_remove("ROS_DOMAIN_ID")
            .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .env_remove("ROS_LOCALHOST_ONLY");
        for (k, v) in env {
            c.env(k, v);
        }
        c.output().unwrap()
    };
    let out = check(&[
        ("ROS_DOMAIN_ID", "9"),
        ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        all.contains("DDS domain 0 (from the rig's ros2.domain_id (overrides ROS_DOMAIN_ID)); discovery SUBNET (from the rig's ros2.discovery_range): interfaces eth1"),
        "{all}"
    );
    // What a lockstep run of it would do.
    assert!(
        all.contains("ros2: with `run --lockstep`: actemu keeps the time and publishes /clock (ros2.clock = \"publish\"); tick 0 waits for 1 state subscriber(s) (up to 30 s)"),
        "{all}"
    );
    let follow = uncommented.replace("\nclock = \"publish\"", "\nclock = \"follow\" #");
    assert_ne!(follow, uncommented);
    write(&dir, "rig.toml", &follow);
    let out = check(&[]);
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{all}");
    assert!(
        all.contains("tick k runs once the external /clock reaches k·dt (ros2.clock = \"follow\")")
            && all.contains("this rig runs only with `actemu run --lockstep`"),
        "{all}"
    );
    // Without the rig's keys, the environment decides.
    let bare = uncommented
        .replace("\ndomain_id = 0", "\n")
        .replace("\ndiscovery_range = \"subnet\"", "\n");
    write(&dir, "rig.toml", &bare);
    let out = check(&[("ROS_DOMAIN_ID", "9"), ("ROS_LOCALHOST_ONLY", "1")]);
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{all}");
    assert!(
        all.contains(
            "DDS domain 9 (from ROS_DOMAIN_ID=9); discovery LOCALHOST (from ROS_LOCALHOST_ONLY=1)"
        ),
        "{all}"
    );
    // A bad value names the variable, and check fails.
    let out = check(&[("ROS_DOMAIN_ID", "lots")]);
    assert!(!out.status.success(), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("ROS_DOMAIN_ID=\"lots\": must be 0..=232"),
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

/// What only the ROS 2 port has: named commands (`~/commands_named`) reach
/// the channels they name with their values, a failure set and cleared
/// over `~/set_failure` shows in that channel's flags only, and
/// `~/joint_states`, `/diagnostics` and the status line are published.
/// The peer is the Port conformance suite's (this process); the state
/// stream against `sim`, the echo and the reject counts are the suite's
/// (`conformance::ros2`).
#[test]
fn named_commands_and_failure_requests_apply_and_diagnostics_are_published() {
    use crate::conformance::{Peer, Run, recv_until, ros2::Ros2Peer, wait_echo};
    if !netns::rerun_test_in_netns(
        "ros2::named_commands_and_failure_requests_apply_and_diagnostics_are_published",
    ) {
        return;
    }
    let n = NAMES.len();
    // With the iceoryx2 port too: its report shows on /diagnostics.
    let rig = Ros2Peer::rig("named", true);
    let mut peer = Ros2Peer::open(&rig);
    let mut run = Run::start(&rig, &[]);
    peer.connect(&mut run);
    let mut states = Vec::new();
    let all = peer.send_command(&[0.01; 4]);
    wait_echo(&mut peer, &mut states, &all);
    // Named: every channel but the first, in reverse order.
    let sel: Vec<usize> = (1..n).rev().collect();
    let values: Vec<f64> = sel.iter().map(|&c| 0.05 + c as f64 * 1e-3).collect();
    let names: Vec<&str> = sel.iter().map(|&c| NAMES[c]).collect();
    let seq = peer.send_named(&names, &values);
    let from = states.len();
    recv_until(
        &mut peer,
        &mut states,
        "with the named command reached",
        |s| {
            sel.iter()
                .zip(&values)
                .all(|(&c, &v)| s.channels[c].echo == seq && s.channels[c].command == Some(v))
        },
    );
    for s in &states[from..] {
        assert_eq!(s.channels[0].echo, all.seq[0], "channel 0 is not named");
    }
    // A failure on the first channel, set then cleared.
    let failure = 1 << 4;
    peer.send_failure(&format!("{} stuck", NAMES[0]));
    let from = states.len();
    recv_until(&mut peer, &mut states, "with the failure", |s| {
        s.channels[0].flags & failure != 0
    });
    peer.send_failure(&format!("{} clear", NAMES[0]));
    recv_until(&mut peer, &mut states, "with the failure cleared", |s| {
        s.channels[0].flags & failure == 0
    });
    assert!(
        states[from..]
            .iter()
            .all(|s| (1..n).all(|c| s.channels[c].flags & failure == 0)),
        "the failure showed on another channel"
    );
    assert_eq!(
        peer.wait_joint_state(),
        NAMES,
        "joint names in config order"
    );
    let diag = peer.wait_diagnostics();
    assert!(
        diag.iter().any(|d| d == "emu: ros2 port")
            && diag.iter().any(|d| d == "emu: shm port")
            && diag.iter().any(|d| d == &format!("emu/{}", NAMES[0])),
        "the ports' reports on /diagnostics: {diag:?}"
    );
    run.wait_line("with the port's status", |l| l.contains("ros2 cmds "));
    let stderr = run.stop();
    assert!(
        stderr.contains("ros2: 1 command, 1 named-command and 0 load-torque messages accepted"),
        "{stderr}"
    );
    assert!(
        stderr.contains("failure requests 2 applied, 0 refused"),
        "{stderr}"
    );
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
        // Until 400 joint states arrived (besides the scenario's events).
        .args(["scenario", "/hil/emu", &names, "5", "50", "400"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stderr = stop(child, &rx);
    let djs = parse_peer(&String::from_utf8(out.stdout).unwrap(), epoch);
    let after = djs.iter().filter(|d| d.tick > t_kill).count();
    assert!(
        after > 300,
        "the new peer got {after} states after the kill"
    );
    // Its commands moved the actuators.
    assert!(djs.iter().any(|d| d.seq(1) > 0));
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

/// Rejected messages and a refused `~/set_failure` request are logged
/// (the tracing subscriber) and so recorded as `log_warn` events in the
/// run's MCAP log, with what was wrong.
#[test]
fn rejects_and_refused_failure_requests_are_mcap_events() {
    if !netns::rerun_test_in_netns("ros2::rejects_and_refused_failure_requests_are_mcap_events") {
        return;
    }
    let (dir, rig) = rig_copy("events", "emu");
    let log = dir.join("run.mcap");
    let (child, rx) = start(&dir, &rig, &["--log", log.to_str().unwrap()]);
    wait_epoch(&rx);
    // The scenario sends 4 malformed messages and 1 failure request for an
    // unknown actuator (besides good ones).
    let out = Command::new(peer())
        .args(["scenario", "/hil/emu", &NAMES.join(","), "5", "50"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stderr = stop(child, &rx);
    let mut warns: Vec<String> = Vec::new();
    let scratch = dir.join("scratch.mcap");
    actemu_mcap::rewrite(
        &log,
        &scratch,
        &actemu_mcap::LogConfig::default(),
        |topic, _, data| {
            if topic.ends_with("/events")
                && let Ok(e) = actemu_msgs::decode_cdr::<actemu_mcap::EventMsg>(data)
                && e.kind == "log_warn"
            {
                warns.push(e.detail);
            }
        },
    )
    .unwrap();
    let has = |what: &str| warns.iter().filter(|d| d.contains(what)).count();
    assert!(
        has("~/commands with 5 values rejected") >= 1,
        "{warns:#?}\n{stderr}"
    );
    assert!(
        has("~/load_torque with 3 values rejected") >= 1,
        "{warns:#?}"
    );
    assert!(has("~/commands_named rejected") >= 2, "{warns:#?}");
    assert!(
        has("~/set_failure") >= 1 && has("no_such_actuator") >= 1,
        "{warns:#?}"
    );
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
    assert_eq!(
        kv["done"], "True",
        "the states never carried the command: {stdout}"
    );
    assert!(
        kv["joint_states"].parse::<u32>().unwrap() >= 150,
        "{stdout}"
    );
    assert!(
        kv["dynamic_joint_states"].parse::<u32>().unwrap() >= 150,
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

/// `CYCLONEDDS_URI` for the Python peers: loopback with multicast.
const CYCLONE_LO: &str = "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\" multicast=\"true\"/></Interfaces></General></Domain></CycloneDDS>";

/// Waits (60 s deadline) for a run that ends by itself; its exit status and
/// the rest of its stderr.
fn wait_exit(mut child: Child, rx: &mpsc::Receiver<String>) -> (std::process::ExitStatus, String) {
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return (st, crate::util::rest(rx));
        }
        if t0.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            panic!("the run did not end:\n{}", crate::util::rest(rx));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `[ros2] clock = "follow"`: a Cyclone DDS simulator publishes `/clock`
/// step by step, sends commands and load torques at given steps, and reads
/// the state of each step before the next. Every tick is released by the
/// clock, none runs ahead of it, none is dropped, and the δ stream is
/// `actemu sim` of those inputs, bit for bit.
#[test]
fn a_cyclone_simulator_steps_the_rig_on_its_clock_and_the_states_equal_sim() {
    if !netns::rerun_test_in_netns(
        "ros2::a_cyclone_simulator_steps_the_rig_on_its_clock_and_the_states_equal_sim",
    ) {
        return;
    }
    let Some(py) = python() else { return };
    const STEPS: u64 = 300;
    let (dir, rig) = rig_copy_with("follow", "emu", "clock = \"follow\"\n");
    let duration = format!("{}", STEPS as f64 * DT);
    let (child, rx) = start(&dir, &rig, &["--lockstep", "--duration", &duration]);
    let (epoch, banner) = wait_epoch(&rx);
    assert_eq!(epoch, 0, "lockstep stamps are model time");
    let schedule: [(u64, [f64; 4], [f64; 4]); 3] = [
        (0, [0.05, -0.03, 0.02, 0.0], [100.0, -50.0, 0.0, 20.0]),
        (120, [-0.04, 0.01, 0.03, 0.05], [0.0, 0.0, 300.0, -100.0]),
        (201, [0.0, 0.02, -0.01, 0.04], [-200.0, 10.0, 0.0, 0.0]),
    ];
    let arg: Vec<String> = schedule
        .iter()
        .map(|(k, c, l)| {
            let j = |v: &[f64; 4]| v.map(|x| format!("{x:?}")).join("/");
            format!("{k}:{}:{}", j(c), j(l))
        })
        .collect();
    let out = Command::new(py)
        .arg(root().join("crates/actemu-ros2/tests/cyclone_sim.py"))
        .args([
            "hil/emu",
            &NAMES.join(","),
            &format!("{}", (DT * 1e9) as u64),
            &STEPS.to_string(),
            &arg.join(";"),
        ])
        .env("CYCLONEDDS_URI", CYCLONE_LO)
        .output()
        .unwrap();
    let (status, stderr) = wait_exit(child, &rx);
    assert!(out.status.success(), "{}\n{banner}{stderr}", describe(&out));
    assert!(status.success(), "{status:?}\n{stderr}");
    assert!(
        stderr.contains(&format!("duration reached after {STEPS} ticks")),
        "{stderr}"
    );
    assert!(stderr.contains("0 dropped by a full ring"), "{stderr}");
    // What the simulator read back, step by step.
    let stdout = String::from_utf8(out.stdout).unwrap();
    let got: Vec<Vec<f64>> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("state="))
        .map(|l| {
            let (k, v) = l.split_once(':').unwrap();
            let _: u64 = k.parse().unwrap();
            v.split(',').map(|x| x.parse().unwrap()).collect()
        })
        .collect();
    assert_eq!(got.len() as u64, STEPS, "{stdout}");
    // The same inputs offline.
    let mut p = actemu_testkit::Profile::new(&NAMES);
    for (k, c, l) in &schedule {
        p.row(*k as f64 * DT, &c.map(Some), &l.map(Some));
    }
    let rows = crate::util::sim_rows(&dir, &rig, &p, STEPS, DT);
    for (k, (row, g)) in rows.iter().zip(&got).enumerate() {
        for c in 0..NAMES.len() {
            let want: f64 = row[2 + 4 * c].parse().unwrap();
            assert_eq!(
                g[c].to_bits(),
                want.to_bits(),
                "tick {k}, {}: ROS 2 {} vs sim {want}",
                NAMES[c],
                g[c]
            );
        }
    }
    // The inputs moved the actuators (the comparison is not of zeros).
    assert!(got[STEPS as usize - 1].iter().any(|d| d.abs() > 1e-3));
}

/// The free-running lockstep (`clock = "publish"`, the default) waits for
/// its state subscriber before tick 0 and then paces itself by the
/// subscriber's acknowledgments: a Cyclone reader with room for only 16
/// unread samples, started a second after the emulator and reading slowly,
/// gets every tick from 0 on, once each, and `/clock`.
#[test]
fn a_free_running_lockstep_waits_for_its_subscriber_and_paces_by_back_pressure() {
    if !netns::rerun_test_in_netns(
        "ros2::a_free_running_lockstep_waits_for_its_subscriber_and_paces_by_back_pressure",
    ) {
        return;
    }
    let Some(py) = python() else { return };
    const TICKS: u64 = 1500;
    let (dir, rig) = rig_copy("paced", "emu");
    let duration = format!("{}", TICKS as f64 * DT);
    let (child, rx) = start(&dir, &rig, &["--lockstep", "--duration", &duration]);
    let (_, banner) = wait_epoch(&rx);
    // The emulator waits for its subscriber: nothing may run meanwhile.
    std::thread::sleep(Duration::from_secs(1));
    let out = Command::new(py)
        .arg(root().join("crates/actemu-ros2/tests/cyclone_collect.py"))
        .args([
            "hil/emu",
            &format!("{}", (DT * 1e9) as u64),
            &TICKS.to_string(),
        ])
        .env("CYCLONEDDS_URI", CYCLONE_LO)
        .output()
        .unwrap();
    let (status, stderr) = wait_exit(child, &rx);
    assert!(out.status.success(), "{}\n{banner}{stderr}", describe(&out));
    assert!(status.success(), "{status:?}\n{stderr}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let kv: HashMap<&str, &str> = stdout.lines().filter_map(|l| l.split_once('=')).collect();
    assert_eq!(
        kv["first"], "0",
        "tick 0 ran before the subscriber: {stdout}"
    );
    assert_eq!(kv["last"], (TICKS - 1).to_string(), "{stdout}\n{stderr}");
    assert_eq!(kv["distinct"], TICKS.to_string(), "{stdout}");
    assert_eq!(kv["missing"], "0", "{stdout}");
    assert_eq!(kv["duplicates"], "0", "{stdout}");
    assert!(kv["clocks"].parse::<u64>().unwrap() > 0, "{stdout}");
    assert!(stderr.contains("0 dropped by a full ring"), "{stderr}");
    assert!(stderr.contains("0 publish errors"), "{stderr}");
}

/// A lockstep run whose state subscribers never come stops after
/// `subscriber_timeout_s` with an error that says what it waited for.
#[test]
fn a_lockstep_run_without_its_subscribers_stops_after_the_timeout() {
    if !netns::rerun_test_in_netns(
        "ros2::a_lockstep_run_without_its_subscribers_stops_after_the_timeout",
    ) {
        return;
    }
    let (dir, rig) = rig_copy_with(
        "nosub",
        "emu",
        "min_subscribers = 2\nsubscriber_timeout_s = 1.5\n",
    );
    let (child, rx) = start(&dir, &rig, &["--lockstep", "--duration", "1"]);
    let (status, stderr) = wait_exit(child, &rx);
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("0 of 2 state subscribers matched within 1.5 s"),
        "{stderr}"
    );
    assert!(stderr.contains("after 0 ticks"), "{stderr}");
}
