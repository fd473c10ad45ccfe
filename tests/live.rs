//! The live view (`[live]`, issue 16): a real Foxglove WebSocket client
//! (Python `websockets`, crates/actemu-live/tests/foxglove_client.py)
//! against `actemu run`, its payloads checked against the run's own MCAP
//! log, byte for byte.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_testkit::{json_number, json_str, lines_of, number_after};

use crate::util::{describe, spawn_run, stop_run, temp_dir, write};

/// The stuck failure starts at this tick (4.0 s at 1 kHz), a multiple of
/// the live decimation (10): its `failure_active` event is on a tick sent.
const FAILURE_TICK: u64 = 4000;

/// A 1 kHz rig in a fresh directory, `[shm]` off, `[live]` on a free
/// loopback port at 100 Hz: one fin stepping to 5° with sensor noise, stuck
/// from [`FAILURE_TICK`] for 500 ticks. Returns the directory, the rig's
/// name and the rig file.
fn live_rig(test: &str) -> (PathBuf, String, PathBuf) {
    let dir = temp_dir(test);
    let name = format!("{}_{}", test.replace('-', "_"), std::process::id());
    let rig = write(
        &dir,
        "rig.toml",
        &format!(
            r#"[rig]
name = "{name}"
rate_hz = 1000

[[actuator]]
name = "fin1"
model = {{ file = "models/actor_models.inp", title = "Missile Actuator" }}
initial_cmd_deg = 5.0
sensor.delta = {{ noise_std = 1e-4 }}

[[actuator.failure]]
kind = "stuck"
start_tick = {FAILURE_TICK}
end_tick = {end}

[shm]
enabled = false

[live]
address = "127.0.0.1:0"
rate_hz = 100
"#,
            end = FAILURE_TICK + 500
        ),
    );
    (dir, name, rig)
}

/// The live view's URL from the run's banner (the port it bound).
fn live_url(rx: &mpsc::Receiver<String>) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen = String::new();
    let key = "live: Foxglove WebSocket on ";
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx
            .recv_timeout(left)
            .unwrap_or_else(|_| panic!("no live banner in 60 s:\n{seen}"));
        if let Some(i) = line.find(key) {
            return line[i + key.len()..].split(' ').next().unwrap().to_string();
        }
        seen.push_str(&line);
        seen.push('\n');
    }
}

fn client_script() -> PathBuf {
    actemu_testkit::workspace_root().join("crates/actemu-live/tests/foxglove_client.py")
}

#[test]
fn a_foxglove_client_receives_the_log_topics_with_the_bytes_the_log_recorded() {
    let Some(py) =
        actemu_testkit::python(&["websockets"], "crates/actemu-live/tests/requirements.txt")
    else {
        return;
    };
    let (dir, name, rig) = live_rig("live-ws");
    let (child, rx) = spawn_run(&dir, &rig, &["--duration", "600", "--log", "run.mcap"]);
    let url = live_url(&rx);
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    let prefix = format!("/{name}");
    let out = Command::new(&py)
        .arg(client_script())
        .args([
            &url,
            &prefix,
            "20",
            "failure_active",
            &FAILURE_TICK.to_string(),
        ])
        .output()
        .unwrap();
    let stderr = stop_run(child, &rx);
    assert!(
        out.status.success(),
        "{}\n--- run\n{stderr}",
        describe(&out)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = stdout.lines().collect();

    // The six viewer topics of the MCAP log, with its schemas.
    let topics: Vec<(String, String)> = lines
        .iter()
        .filter(|l| l.contains("\"topic\""))
        .map(|l| {
            assert_eq!(json_str(l, "schema_encoding"), "ros2msg", "{l}");
            assert_eq!(json_str(l, "encoding"), "cdr", "{l}");
            (
                json_str(l, "topic").to_string(),
                json_str(l, "schema").to_string(),
            )
        })
        .collect();
    let want: Vec<(String, String)> = [
        ("commands", "std_msgs/msg/Float64MultiArray"),
        ("dynamic_joint_states", "control_msgs/msg/DynamicJointState"),
        ("events", "actemu_msgs/msg/Event"),
        ("joint_states", "sensor_msgs/msg/JointState"),
        ("load_torque", "std_msgs/msg/Float64MultiArray"),
        ("timing", "actemu_msgs/msg/TickTiming"),
    ]
    .iter()
    .map(|(t, s)| (format!("{prefix}/{t}"), s.to_string()))
    .collect();
    assert_eq!(topics, want);

    // Every tick received: its joint states and commands payloads are the
    // bytes the run's MCAP log holds for that tick, and δ is the logged δ.
    let log = actemu_mcap::read_log_bytes(&std::fs::read(dir.join("run.mcap")).unwrap())
        .unwrap_or_else(|e| panic!("the run's log: {e}\n{stderr}"));
    let logged = |topic: &str, k: u64| {
        let topic = format!("{prefix}/{topic}");
        log.messages
            .iter()
            .find(|m| m.topic == topic && m.sequence == k as u32)
            .unwrap_or_else(|| panic!("{topic} of tick {k} not in the log"))
            .data
            .clone()
    };
    let hex = |s: &str| actemu_testkit::hex_bytes(s);
    let ticks: Vec<&&str> = lines
        .iter()
        .filter(|l| l.starts_with("{\"tick\""))
        .collect();
    assert_eq!(ticks.len(), 20, "{stdout}");
    let mut prev = None;
    for l in ticks {
        let k = json_number(l, "tick") as u64;
        assert_eq!(k % 10, 0, "decimated to 100 Hz: {l}");
        assert!(prev.is_none_or(|p| k > p), "ticks in order: {l}");
        prev = Some(k);
        assert!(l.contains("\"names\": [\"fin1\"]"), "{l}");
        assert_eq!(json_number(l, "n_cmd"), 1.0, "{l}");
        assert_eq!(
            hex(json_str(l, "joint_states_hex")),
            logged("joint_states", k),
            "tick {k}"
        );
        assert_eq!(
            hex(json_str(l, "commands_hex")),
            logged("commands", k),
            "tick {k}"
        );
        let live = f64::from_bits(u64::from_str_radix(json_str(l, "delta_bits"), 16).unwrap());
        let t = log.ticks.iter().find(|t| t.tick == k).unwrap();
        assert_eq!(
            live.to_bits(),
            t.delta[0].to_bits(),
            "tick {k}: live {live}, log {}",
            t.delta[0]
        );
        assert!(live > 0.0, "the step to 5 deg has started: {l}");
    }

    // The failure's flag edge, if the client was connected before it.
    let first = json_number(
        lines.iter().find(|l| l.contains("first_tick")).unwrap(),
        "first_tick",
    ) as u64;
    if first < FAILURE_TICK {
        let ev = lines
            .iter()
            .find(|l| l.contains("\"event\": \"failure_active\""))
            .unwrap_or_else(|| panic!("no failure_active event:\n{stdout}"));
        assert_eq!(json_number(ev, "tick") as u64, FAILURE_TICK, "{ev}");
        assert_eq!(json_str(ev, "actuator"), "fin1", "{ev}");
    } else {
        eprintln!(
            "live: the client connected at tick {first}, after the failure; its event is not checked"
        );
    }
    assert!(stderr.contains("live view on ws://127.0.0.1:"), "{stderr}");
    assert!(stderr.contains("ticks sent"), "{stderr}");
}

/// The shipped Foxglove layout names only topics that `[live]` (and the
/// log) serve for launch-configs/missile-fins.toml, and only its actuators.
#[test]
fn the_shipped_foxglove_layout_plots_what_missile_fins_serves() {
    let root = crate::util::root();
    let rig = std::fs::read_to_string(root.join("launch-configs/missile-fins.toml")).unwrap();
    assert!(rig.contains("name = \"missile-fins\""));
    let n = rig.matches("[[actuator]]").count();
    let layout =
        std::fs::read_to_string(root.join("launch-configs/foxglove-missile-fins.json")).unwrap();
    let topics = [
        "joint_states",
        "dynamic_joint_states",
        "commands",
        "load_torque",
        "timing",
        "events",
    ];
    // Each topic's own message definition (`<type> <field>` lines), for the
    // first field of a plotted path.
    use actemu_msgs::RosMessage;
    let definition = |topic: &str| match topic {
        "joint_states" => actemu_msgs::sensor_msgs::JointState::DEFINITION,
        "dynamic_joint_states" => actemu_msgs::control_msgs::DynamicJointState::DEFINITION,
        "commands" | "load_torque" => actemu_msgs::std_msgs::Float64MultiArray::DEFINITION,
        "timing" => actemu_mcap::TimingMsg::DEFINITION,
        _ => actemu_mcap::EventMsg::DEFINITION,
    };
    let mut paths = 0;
    for p in layout.split("\"/missile_fins/").skip(1) {
        let path = p.split('"').next().unwrap();
        let topic = path.split('.').next().unwrap();
        assert!(topics.contains(&topic), "{path}: not a live topic");
        if let Some(field) = path.split('.').nth(1) {
            let field = field.split('[').next().unwrap();
            assert!(
                definition(topic)
                    .lines()
                    .any(|l| l.split_whitespace().nth(1) == Some(field)),
                "{path}: {topic} has no field {field:?}"
            );
        }
        // The flags plots read the `flags` interface of each actuator.
        if path.starts_with("dynamic_joint_states.") {
            let j: usize = path
                .rsplit('[')
                .next()
                .unwrap()
                .trim_end_matches(']')
                .parse()
                .unwrap();
            assert_eq!(actemu_msgs::DYNAMIC_INTERFACES[j], "flags", "{path}");
        }
        // The first index of a per-actuator array is an actuator.
        if let Some(i) = path.split('[').nth(1) {
            let i: usize = i.split(']').next().unwrap().parse().unwrap();
            assert!(i < n, "{path}: the rig has {n} actuators");
        }
        paths += 1;
    }
    // δc and δ per fin, TET and latency, flags per fin, events.
    assert_eq!(paths, 2 * n + 2 + n + 1, "{layout}");
}

/// A bad `[live]` key is a rig error at its place, and `check` describes
/// a good section.
#[test]
fn check_places_a_bad_live_address_and_describes_a_good_one() {
    let dir = temp_dir("live-check");
    let base = "[rig]\nname = \"live-check\"\nrate_hz = 1000\n\n[[actuator]]\nname = \"a\"\nmodel = { file = \"models/actor_models.inp\", title = \"Missile Actuator\" }\n\n[live]\n";
    write(
        &dir,
        "rig.toml",
        &format!("{base}address = \"localhost\"\n"),
    );
    let out = crate::util::check_in(&dir, "rig.toml");
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("rig.toml:10:11: live.address: must be host:port"),
        "{err}"
    );
    write(&dir, "rig.toml", &format!("{base}rate_hz = 50\n"));
    let out = crate::util::check_in(&dir, "rig.toml");
    assert!(out.status.success(), "{}", describe(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("live: Foxglove WebSocket on ws://127.0.0.1:8765, every 20 tick(s)"),
        "{text}"
    );
}

/// A viewer that subscribes to everything and then never reads: the run
/// goes on sending (the SDK drops the client's oldest queued messages, the
/// ring never waits), and SIGTERM still ends it cleanly, the viewer still
/// connected.
#[test]
fn a_stalled_viewer_neither_stops_the_run_nor_its_shutdown() {
    let Some(py) =
        actemu_testkit::python(&["websockets"], "crates/actemu-live/tests/requirements.txt")
    else {
        return;
    };
    let (dir, name, rig) = live_rig("live-stall");
    let (child, rx) = spawn_run(&dir, &rig, &["--duration", "600"]);
    let url = live_url(&rx);
    let mut viewer = Command::new(&py)
        .arg(client_script())
        .args(["--stall", &url, &format!("/{name}")])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let said = lines_of(viewer.stdout.take().unwrap());
    let line = said
        .recv_timeout(Duration::from_secs(60))
        .expect("the stalled viewer subscribes");
    assert_eq!(line, "{\"subscribed\": 6}");
    // 300 more ticks sent (3 s of run) with the viewer connected and
    // reading nothing.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut first = None;
    let mut seen = String::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let l = rx
            .recv_timeout(left)
            .unwrap_or_else(|_| panic!("the run stopped sending:\n{seen}"));
        if l.contains("live 1 viewer(s) ") {
            let sent = number_after(&l, "viewer(s) ");
            let f = *first.get_or_insert(sent);
            if sent >= f + 300 {
                break;
            }
        }
        seen.push_str(&l);
        seen.push('\n');
    }
    let stderr = stop_run(child, &rx);
    let _ = viewer.kill();
    let _ = viewer.wait();
    assert!(stderr.contains("ticks sent"), "{stderr}");
}

/// An address already taken fails the run before its first tick, naming
/// the port and the address (`run --live` on a rig without `[live]`).
#[test]
fn a_taken_live_address_fails_the_run_with_the_address() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let dir = temp_dir("live-taken");
    let rig = write(
        &dir,
        "rig.toml",
        &format!(
            "[rig]\nname = \"live_taken_{}\"\nrate_hz = 1000\n\n[[actuator]]\nname = \"a\"\nmodel = {{ file = \"models/actor_models.inp\", title = \"Missile Actuator\" }}\n\n[shm]\nenabled = false\n",
            std::process::id()
        ),
    );
    let out = crate::util::cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .args(["--lockstep", "--duration", "0.01", "--live", &addr])
        .output()
        .unwrap();
    assert!(!out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("live port: cannot listen on {addr}")),
        "{err}"
    );
}
