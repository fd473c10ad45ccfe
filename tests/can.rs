//! `actemu run` with its SocketCAN port (`[can]`) on real Linux vcan, against
//! foreign peer processes: can-utils (`candump`, `cansend`) and Python (python-can + cantools with the DBC that
//! `actemu can dbc` prints). Every vcan test body runs through
//! `actemu_vcan::run_can_test`: natively where the host has vcan, inside the
//! project's User-Mode-Linux micro-VM otherwise (this machine), else skipped
//! loudly (a failure with `ACTEMU_REQUIRE_VCAN=1`). `actemu check`'s bus budget
//! and the DBC's loading in cantools need no vcan. The raw-socket Rust
//! client (this test process) is the Port conformance suite's peer
//! (`conformance::can`): the state stream equal to `sim`, the echo, every
//! reject class, freshness merge, reconnect, shutdown, a full ring.

use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_can::{CanConfig, decode_state};
use actemu_testkit::{hex_bytes, json_number, json_str, serial, sigint};

use crate::util::{cmd, describe, root, shipped_with_name, temp_dir, write};

/// The shipped Stage-1 TVC rig (2 actuators at 1 kHz) with a unique name,
/// no iceoryx2 port, and `[can]` = `can` (TOML lines); `keep_timeout =
/// false` drops the 50 ms command timeout (for peers that send one command).
fn can_rig(test: &str, can: &str, keep_timeout: bool) -> (PathBuf, PathBuf) {
    let dir = temp_dir(&format!("can-{test}"));
    let name = format!("t-can-{test}-{}", std::process::id());
    let mut text: String = shipped_with_name("stage1-ema-tvc.toml", &name)
        .lines()
        .filter(|l| keep_timeout || !l.starts_with("timeout"))
        .map(|l| format!("{l}\n"))
        .collect();
    text.push_str(&format!("\n[shm]\nenabled = false\n\n[can]\n{can}\n"));
    let path = write(&dir, "rig.toml", &text);
    (dir, path)
}

// The caller waits for the child it gets back.
#[allow(clippy::zombie_processes)]
fn start(dir: &Path, rig: &Path) -> (Child, mpsc::Receiver<String>) {
    crate::util::spawn_run(dir, rig, &[])
}

/// SIGTERM, wait, and the whole stderr; the run must have exited 0.
fn stop(child: Child, rx: &mpsc::Receiver<String>) -> String {
    crate::util::stop_run(child, rx)
}

/// The number after `key` in the run's CAN summary line.
fn summary_count(stderr: &str, key: &str) -> u64 {
    let line = stderr
        .lines()
        .find(|l| l.trim_start().starts_with("can: ") && l.contains("frames received"))
        .unwrap_or_else(|| panic!("no can summary in\n{stderr}"));
    actemu_testkit::number_before(line, key)
}

/// (1) can-utils: `candump` sees the state frames of `actemu run`, and one
/// `cansend` command moves an actuator (its echo and δ on the wire).
#[test]
fn candump_sees_states_and_cansend_moves_an_actuator() {
    actemu_vcan::run_can_test(
        "can::candump_sees_states_and_cansend_moves_an_actuator",
        || {
            let _serial = serial();
            let cfg = CanConfig::default();
            let (dir, rig) = can_rig(
                "canutils",
                "interface = \"vcan0\"\nstate_every_n_ticks = 10",
                false,
            );
            // To a file, not a pipe: a full pipe would block candump.
            let dump_path = dir.join("dump.log");
            let mut dump = std::process::Command::new("candump")
                .args(["-L", "vcan0,300:7FE"])
                .stdout(std::fs::File::create(&dump_path).unwrap())
                .spawn()
                .expect("candump (apt-get install can-utils)");
            let (child, lines) = start(&dir, &rig);
            // Wait for the run's first state frame in the dump.
            let t0 = Instant::now();
            while !std::fs::read_to_string(&dump_path).unwrap().contains("#") {
                assert!(
                    t0.elapsed() < Duration::from_secs(30),
                    "candump saw nothing"
                );
                std::thread::sleep(Duration::from_millis(20));
            }
            // tvc_yaw δc = 1000 LSB = 0.1 rad, counter 1.
            let ok = std::process::Command::new("cansend")
                .args(["vcan0", "101#E80301"])
                .status()
                .expect("cansend (apt-get install can-utils)")
                .success();
            assert!(ok, "cansend");
            // 0.1 rad at the 15°/s rate limit takes 0.38 s of model time:
            // wait until candump (block-buffered into its file) shows a yaw
            // state there, echoing counter 1.
            let t0 = Instant::now();
            let at_target = |text: &str| {
                let whole = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
                whole
                    .lines()
                    .filter_map(|l| l.split_whitespace().nth(2))
                    .filter_map(|f| f.strip_prefix("301#"))
                    .filter_map(|h| decode_state(&cfg, &hex_bytes(h)))
                    .any(|d| d.echo == 1 && d.values[0].is_some_and(|v| (v - 0.1).abs() < 2e-3))
            };
            while !at_target(&std::fs::read_to_string(&dump_path).unwrap()) {
                assert!(
                    t0.elapsed() < Duration::from_secs(60),
                    "candump saw no yaw state at 0.1 rad echoing 1 in 60 s"
                );
                std::thread::sleep(Duration::from_millis(50));
            }
            let stderr = stop(child, &lines);
            // SIGINT flushes candump.
            sigint(&dump);
            dump.wait().unwrap();
            assert_eq!(summary_count(&stderr, "commands,"), 1, "{stderr}");
            assert_eq!(summary_count(&stderr, "rejected"), 0, "{stderr}");
            let text = std::fs::read_to_string(&dump_path).unwrap();
            // `(ts) vcan0 301#DATA`
            let states = |id: &str| -> Vec<actemu_can::DecodedState> {
                text.lines()
                    .filter_map(|l| l.split_whitespace().nth(2))
                    .filter_map(|f| f.strip_prefix(&format!("{id}#")))
                    .map(|h| decode_state(&cfg, &hex_bytes(h)).unwrap())
                    .collect()
            };
            let yaw = states("301");
            let pitch = states("300");
            assert!(
                yaw.len() > 20 && pitch.len() > 20,
                "candump: {} / {} frames",
                yaw.len(),
                pitch.len()
            );
            let last = yaw.last().unwrap();
            assert_eq!(last.echo, 1, "the yaw state echoes cansend's counter");
            assert!(
                (last.values[0].unwrap() - 0.1).abs() < 2e-3,
                "yaw moved to 0.1 rad: {:?}",
                last.values
            );
            // Decimated by 10: the state counter steps by one per frame.
            assert!(
                yaw.windows(2)
                    .all(|w| w[1].counter == (w[0].counter + 1) % 16)
            );
            assert_eq!(pitch.last().unwrap().values[0], Some(0.0), "pitch holds 0");
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}

/// The venv's interpreter with python-can and cantools, or `None` after a
/// loud skip line; with `ACTEMU_REQUIRE_PYTHON=1` a missing one fails instead.
fn python() -> Option<PathBuf> {
    actemu_testkit::python(
        &["can", "cantools"],
        "crates/actemu-can/tests/requirements.txt",
    )
}

/// (2) Python: python-can + cantools with the DBC `actemu can dbc` prints
/// drive `actemu run` and decode its states (the CAN crate's peer script).
#[test]
fn python_drives_actemu_run_through_the_printed_dbc() {
    actemu_vcan::run_can_test(
        "can::python_drives_actemu_run_through_the_printed_dbc",
        || {
            let _serial = serial();
            let Some(py) = python() else {
                return;
            };
            let cfg = CanConfig::default();
            let (dir, rig) = can_rig("python", "interface = \"vcan0\"", false);
            let out = cmd().args(["can", "dbc"]).arg(&rig).output().unwrap();
            assert!(out.status.success(), "{}", describe(&out));
            let dbc_path = write(&dir, "rig.dbc", &String::from_utf8(out.stdout).unwrap());
            let (child, lines) = start(&dir, &rig);
            // The banner says the port is up before Python starts.
            let t0 = Instant::now();
            loop {
                let l = lines
                    .recv_timeout(Duration::from_secs(30))
                    .expect("run started");
                if l.contains("can: vcan0") {
                    break;
                }
                assert!(t0.elapsed() < Duration::from_secs(30));
            }
            let out = std::process::Command::new(&py)
                .arg(root().join("crates/actemu-can/tests/py/drive_rig.py"))
                .arg(&dbc_path)
                .args(["vcan0", "tvc_pitch", "0.1", "1.5"])
                .output()
                .unwrap();
            let stderr = stop(child, &lines);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let text = String::from_utf8(out.stdout).unwrap();
            let rows: Vec<&str> = text.lines().collect();
            let summary = rows.last().unwrap();
            assert!(rows.len() > 50, "python decoded {} frames", rows.len() - 1);
            let sent = json_number(summary, "sent") as u64;
            assert_eq!(summary_count(&stderr, "commands,"), sent, "{stderr}");
            assert_eq!(summary_count(&stderr, "rejected"), 0, "{stderr}");
            for row in &rows[..rows.len() - 1] {
                let raw = hex_bytes(&json_str(row, "raw")[..16]);
                let d = decode_state(&cfg, &raw).unwrap();
                assert_eq!(json_number(row, "tvc_pitch_delta"), d.values[0].unwrap());
                assert_eq!(
                    json_number(row, "tvc_pitch_delta_dot"),
                    d.values[1].unwrap()
                );
                assert_eq!(json_number(row, "tvc_pitch_cmd_echo"), d.echo as f64);
            }
            let last = rows[rows.len() - 2];
            assert!(
                (json_number(last, "tvc_pitch_delta") - 0.1).abs() < 2e-3,
                "{last}"
            );
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}

/// (3) `actemu check` prints the worst-case bus budget, warns above 70 % and
/// refuses above 100 % (naming `[can]`); `[can]` errors come in the rig
/// error format; the DBC of `actemu can dbc` loads in cantools. No vcan.
#[test]
fn check_budgets_the_bus_and_the_dbc_loads_in_cantools() {
    // The shipped example, uncommented. Worst case by hand (ISO 11898-1,
    // 11-bit data frame of s bytes: 34 + 8s stuffable bits, one stuff bit
    // per 4 after the first, 13 fixed): command and load (3 bytes)
    // 34+24+13+⌊57/4⌋ = 85 bits, state (8 bytes) 34+64+13+⌊97/4⌋ = 135 bits.
    // 2 actuators · 1000 Hz · 2 · 85 + 2 · 500 Hz · 135 = 475 000 bit/s.
    let dir = temp_dir("can-check");
    let shipped =
        std::fs::read_to_string(root().join("launch-configs/stage1-ema-tvc.toml")).unwrap();
    let mut in_can = false;
    let uncommented: String = shipped
        .lines()
        .map(|l| {
            if l == "# [can]" {
                in_can = true;
            }
            let l = if in_can {
                l.strip_prefix("# ").unwrap_or(l)
            } else {
                l
            };
            format!("{l}\n")
        })
        .collect();
    assert!(in_can, "the shipped rig has a commented [can] example");
    let rig = write(&dir, "ok.toml", &uncommented);
    let out = cmd()
        .current_dir(&dir)
        .arg("check")
        .arg(&rig)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("47.5 %"), "{stdout}");
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("warning"),
        "{}",
        describe(&out)
    );

    let with = |file: &str, extra: &str| {
        let text = format!(
            "{}\n[shm]\nenabled = false\n\n[can]\n{extra}\n",
            shipped_with_name("stage1-ema-tvc.toml", "t-can-check")
        );
        let p = write(&dir, file, &text);
        cmd()
            .current_dir(&dir)
            .arg("check")
            .arg(&p)
            .output()
            .unwrap()
    };
    // 600 kbit/s: 475 000 / 600 000 = 79.2 %: a warning, exit 0.
    let out = with(
        "warn.toml",
        "bitrate_bps = 600_000\nstate_every_n_ticks = 2",
    );
    assert!(out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning:") && err.contains("[can]") && err.contains("79.2 %"),
        "{err}"
    );
    // Every tick's states at 500 kbit/s: (340 000 + 270 000) / 500 000 = 122 %.
    let out = with("refuse.toml", "bitrate_bps = 500_000");
    assert!(!out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("error:") && err.contains("[can]") && err.contains("122.0 %"),
        "{err}"
    );
    // CAN FD with bit-rate switch carries the same rig with room to spare.
    let out = with("fd.toml", "mode = \"fd\"\nbitrate_bps = 500_000");
    assert!(out.status.success(), "{}", describe(&out));
    // Errors in the rig error format: file:line:col: key: message.
    let out = with("bad.toml", "counter_bits = 5");
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml:") && err.contains(": can.counter_bits: must be 4 or 8"),
        "{err}"
    );
    // Issue 11: a resolution that would let a wire command reach 32767 rad.
    let out = with("scale.toml", "scaling.cmd_rad_per_lsb = 1.0");
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("scale.toml:")
            && err.contains(": can.scaling.cmd_rad_per_lsb: must keep the full scale (32767 LSB) within 1e2 (got 1e0: 3.2767e4)"),
        "{err}"
    );
    let out = with("unknown.toml", "bitrate = 1");
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("bitrate"),
        "{}",
        describe(&out)
    );

    // `actemu can dbc`: --help, a rig without [can], and cantools.
    let out = cmd().args(["can", "dbc", "--help"]).output().unwrap();
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("DBC"));
    let plain = write(
        &dir,
        "plain.toml",
        &shipped_with_name("stage1-ema-tvc.toml", "t-can-plain"),
    );
    let out = cmd()
        .current_dir(&dir)
        .args(["can", "dbc"])
        .arg(&plain)
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("[can]"));
    let out = cmd()
        .current_dir(&dir)
        .args(["can", "dbc"])
        .arg(&rig)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let dbc = write(&dir, "rig.dbc", &String::from_utf8(out.stdout).unwrap());
    let Some(py) = python() else {
        return;
    };
    // A state frame the port would send, decoded by cantools.
    let cfg: CanConfig = toml::from_str("state_every_n_ticks = 2").unwrap();
    let mut b = [0u8; 8];
    actemu_can::encode_state(
        &cfg,
        &actemu_can::StateValues {
            delta: -0.0123,
            delta_dot: 0.456,
            delta_ddot: -78.9,
            flags: actemu_can::WireFlags::STALE,
            counter: 5,
            echo: 9,
        },
        &mut b,
    );
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    let script = format!(
        "import cantools\n\
         db = cantools.database.load_file({dbc:?})\n\
         for m in sorted(db.messages, key=lambda m: m.frame_id):\n\
         \x20   print(hex(m.frame_id), m.name, m.length)\n\
         s = db.get_message_by_name('tvc_yaw_STATE').decode(bytes.fromhex('{hex}'), decode_choices=False)\n\
         print(s['tvc_yaw_delta'], s['tvc_yaw_delta_dot'], s['tvc_yaw_delta_ddot'], s['tvc_yaw_state_counter'], s['tvc_yaw_cmd_echo'])\n"
    );
    let out = std::process::Command::new(&py)
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        &lines[..6],
        &[
            "0x100 tvc_pitch_CMD 3",
            "0x101 tvc_yaw_CMD 3",
            "0x200 tvc_pitch_LOAD 3",
            "0x201 tvc_yaw_LOAD 3",
            "0x300 tvc_pitch_STATE 8",
            "0x301 tvc_yaw_STATE 8",
        ],
        "{text}"
    );
    let v: Vec<f64> = lines[6]
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(
        v,
        vec![-123.0 * 1e-4, 456.0 * 1e-3, -789.0 * 0.1, 5.0, 9.0],
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// (4) A missing interface at start: exit 1 with an error naming it, before
/// any tick (here without AF_CAN, and on vcan where only the name is wrong).
#[test]
fn a_missing_interface_is_a_clear_error() {
    let check = || {
        let (dir, rig) = can_rig("missing", "interface = \"nosuchcan7\"", true);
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
            err.contains("error: can port: can interface \"nosuchcan7\""),
            "{err}"
        );
        assert!(!err.contains("ticks ("), "the run never started: {err}");
        let _ = std::fs::remove_dir_all(&dir);
    };
    check();
    actemu_vcan::run_can_test("can::a_missing_interface_is_a_clear_error", || {
        let _serial = serial();
        check()
    });
}

/// A rig from `can_rig` (`[can]` = `can`, `keep_timeout`), `sed` applied to its lines
/// (`(from, to)` substring replacements), run against the scenario peer
/// (`crates/actemu-can/tests/py/scenario.py`: python-can, cantools with the
/// DBC `actemu can dbc` prints) playing `script`. Returns the run's stderr
/// after the banner (its summary) and the states the peer decoded, as JSON
/// rows; `None` without Python (skipped loudly).
fn play(
    test: &str,
    can: &str,
    keep_timeout: bool,
    sed: &[(&str, &str)],
    script: &str,
) -> Option<(String, Vec<String>)> {
    let py = python()?;
    let (dir, rig) = can_rig(test, can, keep_timeout);
    let mut text = std::fs::read_to_string(&rig).unwrap();
    for (from, to) in sed {
        assert!(text.contains(from), "{from:?} in the rig");
        text = text.replace(from, to);
    }
    std::fs::write(&rig, text).unwrap();
    let out = cmd().args(["can", "dbc"]).arg(&rig).output().unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let dbc_path = write(&dir, "rig.dbc", &String::from_utf8(out.stdout).unwrap());
    let script_path = write(&dir, "script.txt", script);
    let (child, lines) = start(&dir, &rig);
    let t0 = Instant::now();
    loop {
        let l = lines
            .recv_timeout(Duration::from_secs(60))
            .expect("run started");
        if l.contains("can: vcan0") {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(60));
    }
    let out = std::process::Command::new(&py)
        .arg(root().join("crates/actemu-can/tests/py/scenario.py"))
        .arg(&dbc_path)
        .arg("vcan0")
        .arg(&script_path)
        .output()
        .unwrap();
    let stderr = stop(child, &lines);
    assert!(
        out.status.success(),
        "scenario: {}\nrun: {stderr}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    assert!(rows.last().is_some_and(|l| l.contains("\"done\": true")));
    let _ = std::fs::remove_dir_all(&dir);
    Some((stderr, rows))
}

/// The per-actuator summary line of `actuator` (`  <name>  delta … can: …`).
fn actuator_line<'a>(stderr: &'a str, actuator: &str) -> &'a str {
    stderr
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{actuator} ")) && l.contains(" delta "))
        .unwrap_or_else(|| panic!("no summary line of {actuator} in\n{stderr}"))
}

/// The decoded states of `actuator`: (δ, stale flag, echo).
fn states_of(rows: &[String], actuator: &str) -> Vec<(f64, bool, u64)> {
    rows.iter()
        .filter(|r| r.contains(&format!("\"name\": \"{actuator}\"")))
        .map(|r| {
            (
                json_number(r, &format!("{actuator}_delta")),
                json_number(r, &format!("{actuator}_stale")) != 0.0,
                json_number(r, &format!("{actuator}_cmd_echo")) as u64,
            )
        })
        .collect()
}

/// Issue 11 (wire input): a python-can peer sends, between good commands
/// that step its counter by one per frame sent, a CAN FD frame on this
/// classic rig, frames of the wrong length and with reserved counter bits
/// (which used to cost the next good frame as well), a lost frame (which
/// used to cost two), an unknown mode, 0x8000, an out-of-range value, a
/// repeat, a step back and a HOLD. Each is counted in its class, per
/// actuator, in the summary and on the actuator's own line; none is
/// applied (δ never goes where a rejected frame pointed); every good frame
/// after a bad or lost one is applied (its echo shows).
#[test]
fn wire_rejects_are_counted_per_actuator_and_class_and_cost_only_themselves() {
    actemu_vcan::run_can_test(
        "can::wire_rejects_are_counted_per_actuator_and_class_and_cost_only_themselves",
        || {
            let _serial = serial();
            // Rejected frames point at -0.1 rad or 0.2 rad; good ones at
            // 0.05 … 0.1. tvc_pitch commands on 0x100 (bytes: δc LE, counter,
            // mode), tvc_yaw's load on 0x201. Counters from 1: the echo is 0
            // before any command. Frame by frame: 2 FD (fd); 4 3 bytes (dlc);
            // 6 with bit 4 set (out of range); 8 lost; 10 mode 2 (out of
            // range); 11 0x8000 (invalid); 12 0.2 rad (out of range); 12
            // again (counter); 9 (a step back: counter); 13 HOLD.
            let script = "\
cmd tvc_pitch 0.05 1
echo tvc_pitch 1
raw 100 18FC0200 fd
cmd tvc_pitch 0.06 3
echo tvc_pitch 3
raw 100 18FC04
cmd tvc_pitch 0.07 5
echo tvc_pitch 5
raw 100 18FC1600
cmd tvc_pitch 0.08 7
echo tvc_pitch 7
cmd tvc_pitch 0.09 9
echo tvc_pitch 9
raw 100 18FC0A02
raw 100 00800B00
raw 100 D0070C00
raw 100 18FC0C00
raw 100 18FC0900
cmd tvc_pitch -0.1 13 hold
echo tvc_pitch 13
raw 201 F40100
raw 201 18FC01 fd
cmd tvc_pitch 0.1 14
echo tvc_pitch 14
states tvc_pitch 60
";
            let Some((stderr, rows)) = play(
                "rejects",
                "interface = \"vcan0\"\nstate_every_n_ticks = 10\nmode_byte = true\nscaling.cmd_max_abs_rad = 0.15",
                false,
                &[],
                script,
            ) else {
                return;
            };
            println!("{stderr}");
            // Totals.
            for (key, want) in [
                ("commands,", 6),
                ("holds,", 1),
                ("load torques,", 1),
                ("lost,", 1),
                ("rejected (", 9),
            ] {
                assert_eq!(summary_count(&stderr, key), want, "{key}\n{stderr}");
            }
            let line = stderr
                .lines()
                .find(|l| l.contains("frames received"))
                .unwrap();
            assert!(
                line.contains("(dlc 1, counter 2, out of range 3, invalid 1, fd 2)"),
                "{line}"
            );
            // Per actuator, HOLD included.
            let pitch = actuator_line(&stderr, "tvc_pitch");
            assert!(
                pitch.ends_with(
                    "can: commands 6 holds 1 loads 0 lost 1 rejected 8 rejected_dlc 1 rejected_counter 2 rejected_out_of_range 3 rejected_invalid 1 rejected_fd 1"
                ),
                "{pitch}"
            );
            let yaw = actuator_line(&stderr, "tvc_yaw");
            assert!(
                yaw.ends_with(
                    "can: commands 0 holds 0 loads 1 lost 0 rejected 1 rejected_dlc 0 rejected_counter 0 rejected_out_of_range 0 rejected_invalid 0 rejected_fd 1"
                ),
                "{yaw}"
            );
            // δ: never toward a rejected frame's -0.1 or 0.2 rad, and at the
            // last command in the end (the HOLD's -0.1 is not a command).
            let s = states_of(&rows, "tvc_pitch");
            let lo = s.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
            let hi = s.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max);
            println!(
                "{} tvc_pitch states, δ in [{lo}, {hi}], last {:?}",
                s.len(),
                s.last()
            );
            assert!(lo > -1e-3 && hi < 0.1 + 5e-3, "δ in [{lo}, {hi}]");
            let last = s.last().unwrap();
            assert!((last.0 - 0.1).abs() < 2e-3 && last.2 == 14, "{last:?}");
            // The echoes the peer waited for, in order: each good frame after
            // a bad or lost one was applied.
            // (Echo 0, before the first command, shows only if a state came
            // before the peer sent it.)
            let mut echoes: Vec<u64> = s.iter().map(|x| x.2).skip_while(|e| *e == 0).collect();
            echoes.dedup();
            assert_eq!(echoes, [1, 3, 5, 7, 9, 13, 14], "{echoes:?}");
        },
    );
}

/// Issue 11: a HOLD did not refresh the command timeout, so with `action =
/// "neutral"` a held command drifted to neutral. A python-can peer sends
/// one command (0.1 rad), then only HOLD frames (carrying δc = 0, which
/// must not be applied), one per 5 state frames (50 ticks) for 40 holds:
/// 2 s, four times the 0.5 s timeout. From the command on, the actuator
/// never goes stale and, once there, stays at 0.1 rad; the HOLDs' counters
/// are echoed; the summary counts 40 holds on the actuator's line.
#[test]
fn a_hold_refreshes_the_command_timeout() {
    actemu_vcan::run_can_test("can::a_hold_refreshes_the_command_timeout", || {
        let _serial = serial();
        // Counters from 1: the echo is 0 before any command.
        let mut script = String::from("cmd tvc_pitch 0.1 1\necho tvc_pitch 1\n");
        for k in 2..=41 {
            script += &format!("states tvc_pitch 5\ncmd tvc_pitch 0 {} hold\n", k % 16);
        }
        script += &format!("echo tvc_pitch {}\nstates tvc_pitch 5\n", 41 % 16);
        let Some((stderr, rows)) = play(
            "hold",
            "interface = \"vcan0\"\nstate_every_n_ticks = 10\nmode_byte = true",
            true,
            &[("after_s = 0.05", "after_s = 0.5")],
            &script,
        ) else {
            return;
        };
        println!("{stderr}");
        let s = states_of(&rows, "tvc_pitch");
        let first = s.iter().position(|x| x.2 == 1).unwrap();
        let stale = s[first..].iter().filter(|x| x.1).count();
        // Once at 0.1 rad (within 2 mrad), it stays there (within 5 mrad:
        // the loop's overshoot; a drift to neutral leaves by 0.1 rad).
        let settled = first
            + s[first..]
                .iter()
                .position(|x| (x.0 - 0.1).abs() < 2e-3)
                .expect("δ reached 0.1 rad");
        let off = s[settled..]
            .iter()
            .map(|x| (x.0 - 0.1).abs())
            .fold(0.0, f64::max);
        println!(
            "{} tvc_pitch states after the command: {stale} stale; {} after reaching 0.1 rad, at most {off:.4} rad off; last {:?}",
            s.len() - first,
            s.len() - settled,
            s.last()
        );
        assert_eq!(stale, 0, "the held command went stale");
        assert!(off < 5e-3, "δ left 0.1 rad while held: {off} off");
        assert!(
            s.len() - settled > 100,
            "held for {} states",
            s.len() - settled
        );
        let last = s.last().unwrap();
        assert!((last.0 - 0.1).abs() < 2e-3 && last.2 == 41 % 16, "{last:?}");
        // The HOLDs' counters show in the echo (each for about 5 states).
        let mut echoes: Vec<u64> = s[first..].iter().map(|x| x.2).collect();
        echoes.dedup();
        assert!(echoes.len() > 30, "echoes {echoes:?}");
        assert_eq!(summary_count(&stderr, "holds,"), 40, "{stderr}");
        assert_eq!(summary_count(&stderr, "commands,"), 1, "{stderr}");
        let pitch = actuator_line(&stderr, "tvc_pitch");
        assert!(pitch.contains("can: commands 1 holds 40 "), "{pitch}");
    });
}
