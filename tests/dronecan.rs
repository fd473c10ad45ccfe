//! `actemu run` with its DroneCAN node (`[dronecan]`) on real Linux vcan,
//! against a pydronecan node acting as the autopilot
//! (`crates/actemu-can/tests/py/autopilot.py`): GetNodeInfo, NodeStatus,
//! ArrayCommand in phases, actuator.Status back, refused commands and
//! malformed transfers, with `candump` watching the bus. The δ of every
//! tick (from the run's MCAP log) equals `actemu sim` on the inputs the run
//! applied, and every Status the autopilot received is the float16 of one
//! of those ticks. `actemu check`'s Status budget needs no vcan.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use actemu_can::dronecan::dsdl::{f16_saturated, unique_id_of};
use actemu_testkit::{Profile, json_number, json_str, number_before, serial};

use crate::conformance::summary_line;
use crate::util::{
    check_in, describe, root, shipped_with_name, sim_rows, spawn_run, stop_run, temp_dir, write,
};

const TRAVEL: f64 = 0.174_532_925_199_432_95;

/// The shipped Stage-1 TVC rig (2 actuators at 1 kHz) named `name`, without
/// its command timeouts (the autopilot sends at 50 Hz and pauses), no
/// iceoryx2, and a DroneCAN node 42: tvc_pitch is actuator 0, tvc_yaw 1
/// (with a moment arm), both with ±10° travel; plus `extra` lines.
fn dronecan_rig(name: &str, extra: &str) -> String {
    let mut text: String = shipped_with_name("stage1-ema-tvc.toml", name)
        .lines()
        .filter(|l| !l.starts_with("timeout"))
        .map(|l| format!("{l}\n"))
        .collect();
    text.push_str(&format!(
        "\n[shm]\nenabled = false\n\n[dronecan]\nnode_id = 42\n{extra}\n\
         [dronecan.actuators.tvc_pitch]\nactuator_id = 0\ntravel_rad = {TRAVEL}\n\
         [dronecan.actuators.tvc_yaw]\nactuator_id = 1\ntravel_rad = {TRAVEL}\nmoment_arm_m = 0.254\n"
    ));
    text
}

fn python() -> Option<PathBuf> {
    actemu_testkit::python(&["dronecan"], "crates/actemu-can/tests/requirements.txt")
}

#[test]
fn a_pydronecan_autopilot_drives_actemu_run_and_the_states_equal_sim() {
    actemu_vcan::run_can_test(
        "dronecan::a_pydronecan_autopilot_drives_actemu_run_and_the_states_equal_sim",
        || {
            let _serial = serial();
            let Some(py) = python() else {
                return;
            };
            let dir = temp_dir("dronecan-autopilot");
            let name = format!("t-dronecan-{}", std::process::id());
            let rig = write(
                &dir,
                "rig.toml",
                &dronecan_rig(&name, "status_rate_hz = 100"),
            );
            let log = dir.join("run.mcap");
            // To a file, not a pipe: a full pipe would block candump.
            let dump_path = dir.join("dump.log");
            let mut dump = std::process::Command::new("candump")
                .args(["-L", "vcan0"])
                .stdout(std::fs::File::create(&dump_path).unwrap())
                .spawn()
                .expect("candump (apt-get install can-utils)");
            let (child, lines) = spawn_run(&dir, &rig, &["--log", log.to_str().unwrap()]);
            let t0 = Instant::now();
            loop {
                let l = lines
                    .recv_timeout(Duration::from_secs(60))
                    .expect("run started");
                if l.contains("dronecan: node 42 on vcan0") {
                    break;
                }
                assert!(t0.elapsed() < Duration::from_secs(60), "no dronecan banner");
            }
            let out = std::process::Command::new(&py)
                .arg(root().join("crates/actemu-can/tests/py/autopilot.py"))
                .args(["vcan0", "42"])
                .output()
                .unwrap();
            let stderr = stop_run(child, &lines);
            actemu_testkit::sigint(&dump);
            dump.wait().unwrap();
            assert!(out.status.success(), "autopilot: {}", describe(&out));
            let text = String::from_utf8(out.stdout).unwrap();
            let rows: Vec<&str> = text.lines().collect();
            let kind = |k: &str| -> Vec<&str> {
                rows.iter()
                    .copied()
                    .filter(|r| json_str(r, "kind") == k)
                    .collect()
            };

            // GetNodeInfo: the name and unique id come from the rig name.
            let info = kind("node_info");
            assert_eq!(info.len(), 1, "{text}");
            assert_eq!(json_str(info[0], "name"), format!("org.actemu.{name}"));
            let uid: String = unique_id_of(&name)
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect();
            assert_eq!(json_str(info[0], "unique_id"), uid);

            // param.GetSet: the read-only table, by index then by name; a
            // set is answered with the value unchanged.
            let params: Vec<(String, String)> = kind("param")
                .iter()
                .map(|r| {
                    let v = r
                        .split("\"value\": ")
                        .nth(1)
                        .unwrap()
                        .split(',')
                        .next()
                        .unwrap();
                    (json_str(r, "name").to_string(), v.trim().to_string())
                })
                .collect();
            let f32s = |v: f64| format!("{}", v as f32 as f64);
            let want = [
                ("node_id", "42".to_string()),
                ("status_rate_hz", "100.0".to_string()),
                ("tvc_pitch.actuator_id", "0".to_string()),
                ("tvc_pitch.travel_rad", f32s(TRAVEL)),
                ("tvc_pitch.moment_arm_m", "null".to_string()),
                ("tvc_yaw.actuator_id", "1".to_string()),
                ("tvc_yaw.travel_rad", f32s(TRAVEL)),
                ("tvc_yaw.moment_arm_m", f32s(0.254)),
                ("", "null".to_string()),
            ];
            let want: Vec<(String, String)> = want
                .iter()
                .map(|(n, v)| (n.to_string(), v.clone()))
                .collect();
            assert_eq!(params, want, "{text}");
            let by_name = kind("param_by_name")[0];
            assert_eq!(
                json_number(by_name, "value"),
                TRAVEL as f32 as f64,
                "{by_name}"
            );
            let set = kind("param_set")[0];
            assert_eq!(json_number(set, "value"), 42.0, "{set}");

            // NodeStatus at 1 Hz, operational, uptime counting; the
            // refused input shows in the vendor code and as WARNING.
            let ns = kind("node_status");
            assert!(ns.len() >= 5, "{} NodeStatus", ns.len());
            let uptimes: Vec<f64> = ns.iter().map(|r| json_number(r, "uptime")).collect();
            assert!(uptimes.windows(2).all(|w| w[1] > w[0]), "{uptimes:?}");
            let before: Vec<&&str> = ns
                .iter()
                .filter(|r| ["start", "p1"].contains(&json_str(r, "phase")))
                .collect();
            assert!(
                before.iter().all(|r| json_number(r, "vssc") == 0.0),
                "{before:?}"
            );
            // Refused input since the last NodeStatus (its count, in the
            // vendor code, grew) makes it WARNING.
            for w in ns.windows(2) {
                if json_number(w[1], "vssc") > json_number(w[0], "vssc") {
                    assert_eq!(json_number(w[1], "health"), 1.0, "{w:?}");
                }
            }
            let after = ns.last().unwrap();
            assert_eq!(json_number(after, "vssc"), 6.0, "{after}");
            assert_eq!(json_number(after, "mode"), 0.0, "OPERATIONAL: {after}");

            // The run's counters: every good command applied, each bad one
            // counted in its class.
            let summary = kind("summary")[0];
            let transfers = json_number(summary, "transfers") as u64;
            let line = summary_line(&stderr, "dronecan: ", "frames received");
            assert_eq!(
                number_before(line, "commands applied"),
                2 * transfers,
                "{line}"
            );
            assert_eq!(number_before(line, "refused ("), 3, "{line}");
            for (key, n) in [
                ("command type", 1),
                ("not finite", 1),
                ("out of range", 1),
                ("commands for unmapped ids", 1),
                ("malformed frames", 3),
                ("incomplete transfers timed out", 1),
                (
                    "GetNodeInfo answered",
                    json_number(summary, "node_info_requests") as u64,
                ),
                // 9 by index (the last one past the end), 1 by name, 1 set,
                // and any retries of a loaded guest.
                (
                    "param.GetSet answered",
                    json_number(summary, "param_requests") as u64,
                ),
                ("dropped on a full tx queue", 0),
            ] {
                let v = line
                    .split(key)
                    .nth(1)
                    .and_then(|r| r.split([',', ')']).next())
                    .map(str::trim);
                let got = if key == "command type" || key == "not finite" || key == "out of range" {
                    v.unwrap().parse::<u64>().unwrap()
                } else {
                    number_before(line, key)
                };
                assert_eq!(got, n, "{key}: {line}");
            }
            assert!(
                line.contains("malformed frames (toggle 1, no_start 1, crc 1)"),
                "{line}"
            );

            // The log: δ follows the commands, and equals `actemu sim` on
            // the applied inputs bit for bit.
            let bytes = std::fs::read(&log).unwrap();
            let logged = actemu_mcap::read_log_bytes(&bytes).expect("a finished log");
            let ticks = &logged.ticks;
            let dt = 1e-3;
            let mut profile = Profile::new(&["tvc_pitch", "tvc_yaw"]);
            let mut seq = [0u64; 2];
            for t in ticks {
                let changed: Vec<Option<f64>> = (0..2)
                    .map(|c| (t.cmd_seq[c] != seq[c]).then_some(t.cmd[c]))
                    .collect();
                if changed.iter().any(Option::is_some) {
                    profile.row(t.tick as f64 * dt, &changed, &[None, None]);
                }
                seq = [t.cmd_seq[0], t.cmd_seq[1]];
                // No poison value (0.15 rad from the malformed transfers,
                // or the refused ones) ever applied.
                for c in 0..2 {
                    assert!(
                        t.cmd[c] != 0.15 && t.cmd[c].abs() <= TRAVEL,
                        "tick {}: {:?}",
                        t.tick,
                        t.cmd
                    );
                }
            }
            let sim = sim_rows(&dir, &rig, &profile, ticks.len() as u64, dt);
            for (t, row) in ticks.iter().zip(&sim) {
                for c in 0..2 {
                    let want: f64 = row[2 + 4 * c].parse().unwrap();
                    assert_eq!(
                        t.delta[c].to_bits(),
                        want.to_bits(),
                        "tick {} ch {c}: run {} sim {want}",
                        t.tick,
                        t.delta[c]
                    );
                }
            }
            let last = ticks.last().unwrap();
            assert!(
                (last.delta[0] - 0.25 * TRAVEL).abs() < 2e-3,
                "pitch at UNITLESS 0.25: {:?}",
                last.delta
            );
            assert!(
                (last.delta[1] - 0.02).abs() < 2e-3,
                "yaw at 0.02 rad: {:?}",
                last.delta
            );
            // p1's commands: POSITION 0.05 and UNITLESS −0.5, as float16.
            assert!(
                ticks
                    .iter()
                    .any(|t| t.cmd[0] == f16_saturated(0.05).to_f64())
            );
            assert!(ticks.iter().any(|t| t.cmd[1] == -0.5 * TRAVEL));

            // Every Status is the float16 of a tick on the 100 Hz grid, in
            // tick order per actuator.
            let status = kind("status");
            assert!(status.len() > 300, "{} Status", status.len());
            let mut at = [0usize; 2];
            let grid: Vec<_> = ticks.iter().filter(|t| t.tick % 10 == 0).collect();
            for r in &status {
                let id = json_number(r, "id") as usize;
                let (pos, force, speed) = (
                    json_number(r, "position"),
                    json_number(r, "force"),
                    json_number(r, "speed"),
                );
                let f = |v: f64| f16_saturated(v as f32).to_f64();
                let found = grid[at[id]..].iter().position(|t| {
                    let tl = if id == 1 {
                        t.load_torque[1] / 0.254
                    } else {
                        t.load_torque[0]
                    };
                    f(t.delta[id]) == pos && f(t.delta_dot[id]) == speed && f(tl) == force
                });
                let k = found.unwrap_or_else(|| {
                    panic!("Status {r} is no tick at or after grid index {}", at[id])
                });
                at[id] += k;
            }

            // candump saw Status (priority 20, type 1011, node 42) and
            // NodeStatus (priority 24, type 341) frames.
            let dump = std::fs::read_to_string(&dump_path).unwrap();
            let count = |id: &str| {
                dump.lines()
                    .filter(|l| l.contains(&format!(" {id}#")))
                    .count()
            };
            assert!(
                count("1403F32A") > 600,
                "{} Status frames in candump",
                count("1403F32A")
            );
            assert!(
                count("1801552A") >= 5,
                "{} NodeStatus frames in candump",
                count("1801552A")
            );
            println!(
                "dronecan: {} ticks equal to sim, {} Status matched to ticks, {} NodeStatus, {} ArrayCommand transfers ({} commands applied), candump {} Status frames",
                ticks.len(),
                status.len(),
                ns.len(),
                transfers,
                2 * transfers,
                count("1403F32A")
            );
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}

/// `check` prints the DroneCAN bus budget and refuses a rig whose Status
/// rate overloads the bus. No vcan.
#[test]
fn check_refuses_a_dronecan_status_rate_the_bus_cannot_carry() {
    let dir = temp_dir("dronecan-check");
    let ok = write(&dir, "ok.toml", &dronecan_rig("t-dronecan-check", ""));
    let out = check_in(&dir, ok.to_str().unwrap());
    assert!(out.status.success(), "{}", describe(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("dronecan: node 42"), "{}", describe(&out));
    assert!(
        stdout.contains("Status at 50 Hz (every 20 ticks)"),
        "{}",
        describe(&out)
    );
    // 2 × 1 kHz × 280 bits = 56 % at 1 Mbit/s; at 500 kbit/s 112 %.
    let bad = write(
        &dir,
        "bad.toml",
        &dronecan_rig(
            "t-dronecan-check",
            "status_rate_hz = 1000\nbitrate_bps = 500000",
        ),
    );
    let out = check_in(&dir, bad.to_str().unwrap());
    assert!(!out.status.success(), "{}", describe(&out));
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        all.contains("[dronecan]: bus load") && all.contains("exceeds 100 %"),
        "{}",
        describe(&out)
    );
    // A key error names the file, line and key.
    let typo = write(
        &dir,
        "typo.toml",
        &dronecan_rig("t-dronecan-check", "").replace("node_id = 42", "node_id = 200"),
    );
    let out = check_in(&dir, typo.to_str().unwrap());
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("dronecan.node_id"), "{}", describe(&out));
    let _ = std::fs::remove_dir_all(&dir);
}
