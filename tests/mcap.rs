//! the MCAP log end to end — `actemu sim --log` and `actemu run`
//! (real time, a real iceoryx2 client process sending commands, a scheduled
//! failure) write logs that the Python `mcap` + `mcap-ros2-support`
//! packages decode on every channel, whose δ equals the CSV (`sim --out`,
//! `log csv`), that `actemu replay --verify` reproduces bit for bit; an
//! altered sample fails at its tick; SIGTERM finishes the log; `kill -9`
//! leaves a readable file that `log recover` finishes.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_shm::ShmClient;

use actemu_testkit::sigterm;

use crate::util::{cmd, describe, read_csv, rest, root, shipped_with_name, temp_dir, write};

fn run_ok(c: &mut Command) -> Output {
    let out = c.output().unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    out
}

/// The venv's Python with `mcap` and `mcap-ros2-support`, or a loud skip
/// (a failure with `ACTEMU_REQUIRE_PYTHON=1`, as in CI).
fn python() -> Option<PathBuf> {
    actemu_testkit::python(
        &["mcap", "mcap_ros2"],
        "crates/actemu-msgs/tests/requirements.txt",
    )
}

/// Decodes every channel of `log` with Python and checks that the decoded
/// joint_states δ series equals the CSV's δ columns bit for bit.
fn python_decodes_and_matches_csv(log: &Path, csv: &str, dir: &Path) {
    let Some(py) = python() else { return };
    let out = run_ok(
        Command::new(py)
            .arg(root().join("crates/actemu-mcap/tests/decode_log.py"))
            .arg(log)
            .arg(dir),
    );
    let _ = out;
    let counts = std::fs::read_to_string(dir.join("counts.json")).unwrap();
    // Every actuator carries the one interface list of actemu-msgs, each
    // value equal to its field of the lossless tick (checked in Python;
    // json.dump writes `", "` between items).
    let quoted: Vec<String> = actemu_msgs::DYNAMIC_INTERFACES
        .iter()
        .map(|s| format!("\"{s}\""))
        .collect();
    let want = format!("\"interfaces\": [[{}]]", quoted.join(", "));
    assert!(
        counts.contains(&want),
        "want {want} (actemu_msgs::DYNAMIC_INTERFACES) in {counts}"
    );
    for topic in [
        "joint_states",
        "dynamic_joint_states",
        "commands",
        "load_torque",
        "timing",
        "events",
        "actemu/tick",
    ] {
        assert!(
            counts.contains(&format!("/{topic}\"")),
            "{topic} not decoded: {counts}"
        );
    }
    let js = std::fs::read_to_string(dir.join("joint_states.csv")).unwrap();
    let (header, rows) = read_csv(csv);
    let n = (header.len() - 2) / 4;
    let js: Vec<&str> = js.lines().filter(|l| !l.is_empty()).collect();
    assert_eq!(js.len(), rows.len(), "one joint_states message per CSV row");
    for (line, row) in js.iter().zip(&rows) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells[0], row[0], "sequence = tick");
        for i in 0..n {
            let py: f64 = cells[1 + i].parse().unwrap();
            let rs: f64 = row[2 + 4 * i].parse().unwrap();
            assert_eq!(py.to_bits(), rs.to_bits(), "tick {} actuator {i}", row[0]);
        }
    }
}

const PROFILE: &str =
    "t,elevon_lo.cmd,elevon_ri.cmd,elevon_li.tl\n0,0.1,-0.05,0\n0.3,-0.2,0.02,500\n0.6,0,0,-300\n";

#[test]
fn sim_logs_are_byte_identical_decode_in_python_and_equal_the_csv_and_replay() {
    let dir = temp_dir("mcap-sim");
    let rig = root().join("launch-configs/shuttle-elevons.toml");
    let profile = write(&dir, "p.csv", PROFILE);
    let sim = |log: &str, out: Option<&str>| {
        let mut c = cmd();
        c.current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "1.0", "--log", log]);
        if let Some(o) = out {
            c.args(["--out", o]);
        }
        run_ok(&mut c)
    };
    let a = sim("a.mcap", Some("a.csv"));
    // With --log and no --out, no CSV on stdout.
    let b = sim("b.mcap", None);
    assert!(b.stdout.is_empty());
    let _ = a;
    let (ba, bb) = (
        std::fs::read(dir.join("a.mcap")).unwrap(),
        std::fs::read(dir.join("b.mcap")).unwrap(),
    );
    assert!(ba.len() > 1000);
    assert!(ba == bb, "two sim runs of the same rig and profile differ");
    run_ok(
        cmd()
            .current_dir(&dir)
            .args(["log", "csv", "a.mcap", "a2.csv"]),
    );
    let csv = std::fs::read_to_string(dir.join("a.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1001);
    assert!(
        csv == std::fs::read_to_string(dir.join("a2.csv")).unwrap(),
        "sim --out and log csv differ"
    );
    let v = run_ok(
        cmd()
            .current_dir(&dir)
            .args(["replay", "a.mcap", "--verify"]),
    );
    let v = String::from_utf8_lossy(&v.stdout);
    assert!(v.contains("OK, 1000 ticks"), "{v}");
    python_decodes_and_matches_csv(&dir.join("a.mcap"), &csv, &dir);
}

fn start(dir: &Path, rig: &Path) -> (Child, mpsc::Receiver<String>) {
    crate::util::spawn_run(dir, rig, &["--log", "run.mcap"])
}

/// A copy of the elevons rig with a unique name, small chunks, and a
/// scheduled stuck failure on the last actuator from 0.3 s to 0.6 s.
fn rig_copy(test: &str) -> (PathBuf, PathBuf, String) {
    let dir = temp_dir(&format!("mcap-{test}"));
    let name = format!("t-{test}-{}", std::process::id());
    let mut text = shipped_with_name("shuttle-elevons.toml", &name);
    text = text.replace("chunk_size_bytes = 1048576", "chunk_size_bytes = 4096");
    text.push_str("\n[shm]\nstate_buffer_size = 4096\n\n[[actuator.failure]]\nkind = \"stuck\"\nstart_s = 0.3\nend_s = 0.6\n");
    let path = write(&dir, "rig.toml", &text);
    (dir, path, name)
}

/// Sends a command script for `ms` milliseconds once the rig runs.
fn drive(name: &str, ms: u64) {
    let mut client =
        ShmClient::open_with_timeout(name, 4, Duration::from_secs(30)).expect("the rig runs");
    let t0 = Instant::now();
    while client.receive_state().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(30), "no state received");
        std::thread::sleep(Duration::from_micros(500));
    }
    let start = Instant::now();
    let mut i = 0u32;
    while start.elapsed() < Duration::from_millis(ms) {
        let x = 0.02 * (i % 7) as f64 - 0.05;
        client.send_command(&[x, -x, 0.5 * x, 0.1]).unwrap();
        client
            .send_load_torque(&[100.0 * x, 0.0, 0.0, 50.0])
            .unwrap();
        while client.receive_state().unwrap().is_some() {}
        std::thread::sleep(Duration::from_millis(7));
        i += 1;
    }
}

#[test]
fn a_real_time_run_log_verifies_decodes_and_an_altered_sample_fails_at_its_tick() {
    let (dir, rig, name) = rig_copy("rt");
    let (mut child, rx) = start(&dir, &rig);
    drive(&name, 1000);
    sigterm(&child);
    let status = child.wait().unwrap();
    let stderr = rest(&rx);
    assert!(status.success(), "{status:?}\n{stderr}");
    // The status line carries the recorder's counts; the summary says where the log went.
    assert!(stderr.contains("log written to run.mcap"), "{stderr}");
    let log = dir.join("run.mcap");
    let info = run_ok(cmd().arg("log").arg("info").arg(&log));
    let info = String::from_utf8_lossy(&info.stdout).to_string();
    assert!(info.contains("state:      finished"), "{info}");
    assert!(
        info.contains("failure_active") && info.contains("elevon_ro"),
        "the scheduled failure is in the log:\n{info}"
    );
    // The ports' final counters are in the log, in the one PortReport shape.
    assert!(
        info.contains("port_report"),
        "the iceoryx2 port's report is in the log:\n{info}"
    );
    let v = run_ok(cmd().arg("replay").arg(&log).arg("--verify"));
    let v = String::from_utf8_lossy(&v.stdout).to_string();
    assert!(v.contains(": OK, "), "{v}");
    // Commands really arrived during the run.
    let csv_path = dir.join("run.csv");
    run_ok(cmd().arg("log").arg("csv").arg(&log).arg(&csv_path));
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let (_, rows) = read_csv(&csv);
    assert!(
        rows.iter().any(|r| r[2].parse::<f64>().unwrap() != 0.0),
        "δ moved"
    );
    python_decodes_and_matches_csv(&log, &csv, &dir);

    // One output sample altered: verification fails at that tick, exit 1.
    let k = rows[rows.len() / 2][0].parse::<u64>().unwrap();
    let topic = format!("/{}/actemu/tick", name.replace('-', "_"));
    let bad = dir.join("bad.mcap");
    actemu_mcap::rewrite(
        &log,
        &bad,
        &actemu_mcap::LogConfig::default(),
        |t, seq, data| {
            if t == topic && u64::from(seq) == k {
                let mut m: actemu_mcap::TickMsg = actemu_msgs::decode_cdr(data).unwrap();
                m.delta[1] = f64::from_bits(m.delta[1].to_bits() ^ 1);
                actemu_msgs::encode_cdr_le(&m, data).unwrap();
            }
        },
    )
    .unwrap();
    let out = cmd()
        .arg("replay")
        .arg(&bad)
        .arg("--verify")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains(&format!(
            "MISMATCH at tick {k} on elevon_li (channel 1) delta"
        )),
        "{s}"
    );
}

#[test]
fn kill_9_leaves_a_readable_log_that_recover_finishes_and_that_verifies() {
    let (dir, rig, name) = rig_copy("kill9");
    let (mut child, rx) = start(&dir, &rig);
    drive(&name, 1500);
    child.kill().unwrap(); // SIGKILL
    let _ = child.wait();
    let _ = rest(&rx);
    let log = dir.join("run.mcap");
    let info = cmd().arg("log").arg("info").arg(&log).output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&info.stdout),
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(text.contains("unfinished"), "{}", describe(&info));
    let fixed = dir.join("fixed.mcap");
    run_ok(cmd().args(["log", "recover"]).arg(&log).arg(&fixed));
    let info = run_ok(cmd().arg("log").arg("info").arg(&fixed));
    let info = String::from_utf8_lossy(&info.stdout).to_string();
    assert!(info.contains("finished"), "{info}");
    let v = run_ok(cmd().arg("replay").arg(&fixed).arg("--verify"));
    let v = String::from_utf8_lossy(&v.stdout).to_string();
    assert!(v.contains(": OK, "), "{v}");
    // Most of the 1.5 s run survives (4 KiB chunks).
    let ticks: u64 = v
        .split("OK, ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(ticks > 500, "{v}");
}

/// `sim` on a rig whose `[log]` is enabled records it: a log whose ticks
/// (`log csv`) equal the sim CSV. An existing log is not overwritten
/// without `--overwrite`, and a symlink at the path is never followed.
#[test]
fn sim_records_the_rigs_log_refuses_to_overwrite_and_never_follows_a_symlink() {
    let dir = temp_dir("mcap-sim-rig-log");
    let mut text = shipped_with_name("shuttle-elevons.toml", "sim-log");
    text = text.replace("[log]\n", "[log]\npath = \"rig.mcap\"\n");
    let rig = write(&dir, "rig.toml", &text);
    let profile = write(&dir, "p.csv", PROFILE);
    let sim = |extra: &[&str]| {
        cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "0.5", "--out", "sim.csv"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = sim(&[]);
    assert!(out.status.success(), "{}", describe(&out));
    let log = dir.join("rig.mcap");
    assert!(log.exists(), "the rig's [log] recorded: {}", describe(&out));
    run_ok(
        cmd()
            .current_dir(&dir)
            .args(["log", "csv", "rig.mcap", "log.csv"]),
    );
    let (a, b) = (
        std::fs::read_to_string(dir.join("sim.csv")).unwrap(),
        std::fs::read_to_string(dir.join("log.csv")).unwrap(),
    );
    assert_eq!(a.lines().count(), 501);
    assert!(a == b, "the log's ticks differ from the sim CSV");
    // A second run does not overwrite it …
    let before = std::fs::read(&log).unwrap();
    let out = sim(&[]);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("exists (give --overwrite"),
        "{}",
        describe(&out)
    );
    assert!(
        std::fs::read(&log).unwrap() == before,
        "the log was touched"
    );
    // … unless asked.
    let out = sim(&["--overwrite"]);
    assert!(out.status.success(), "{}", describe(&out));
    // A symlink at the log path: refused, even with --overwrite, and its
    // target is untouched.
    let target = write(&dir, "precious.txt", "keep me\n");
    std::fs::remove_file(&log).unwrap();
    std::os::unix::fs::symlink(&target, &log).unwrap();
    for extra in [&[][..], &["--overwrite"][..]] {
        let out = sim(extra);
        assert!(!out.status.success(), "{extra:?}: {}", describe(&out));
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep me\n");
    }
}

/// The offset of a byte in the middle of the records of the middle chunk
/// (MCAP: 8-byte magic, then records of opcode u8, length u64 LE, body;
/// a chunk, opcode 0x06, ends with its u64 records length and the records).
fn middle_of_middle_chunk(b: &[u8]) -> usize {
    let mut chunks = Vec::new();
    let mut at = 8;
    while at + 9 <= b.len() {
        let op = b[at];
        let len = u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap()) as usize;
        let body = at + 9;
        if op == 0x06 {
            chunks.push((body, len));
        }
        if op == 0x02 || body + len > b.len() {
            break; // the footer, or the end
        }
        at = body + len;
    }
    assert!(
        chunks.len() >= 3,
        "want several chunks, found {}",
        chunks.len()
    );
    let (body, len) = chunks[chunks.len() / 2];
    // The records are the body's tail; their middle is well inside them.
    body + len - len / 4
}

/// A log with one damaged chunk: `log csv` refuses it (exit 2) and writes
/// no CSV; `--partial` writes the rest and says on stderr what it left
/// out; `log info` names the damage; `replay` refuses (exit 2); `log
/// recover` keeps the other chunks.
#[test]
fn a_damaged_log_is_refused_by_csv_and_replay_and_reported_by_info() {
    let dir = temp_dir("mcap-damaged");
    let mut text = shipped_with_name("shuttle-elevons.toml", "dmg");
    text = text.replace("chunk_size_bytes = 1048576", "chunk_size_bytes = 4096");
    let rig = write(&dir, "rig.toml", &text);
    let profile = write(&dir, "p.csv", PROFILE);
    run_ok(
        cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "0.5", "--log", "a.mcap"]),
    );
    let mut b = std::fs::read(dir.join("a.mcap")).unwrap();
    // A byte in the middle of the middle chunk's compressed records.
    let mid = middle_of_middle_chunk(&b);
    b[mid] ^= 0x04;
    std::fs::write(dir.join("bad.mcap"), &b).unwrap();
    let c = |args: &[&str]| cmd().current_dir(&dir).args(args).output().unwrap();
    let out = c(&["log", "csv", "bad.mcap", "bad.csv"]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("damaged at chunk"),
        "{}",
        describe(&out)
    );
    assert!(!dir.join("bad.csv").exists(), "no CSV from a refused log");
    let out = c(&["log", "csv", "--partial", "bad.mcap", "bad.csv"]);
    assert!(out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("left out: damaged, skipped: chunk"), "{err}");
    let rows = std::fs::read_to_string(dir.join("bad.csv"))
        .unwrap()
        .lines()
        .count();
    assert!(rows > 400 && rows < 501, "{rows} rows");
    let out = c(&["log", "info", "bad.mcap"]);
    assert!(out.status.success(), "{}", describe(&out));
    let info = String::from_utf8_lossy(&out.stdout);
    assert!(
        info.contains("DAMAGED") && info.contains("missing:"),
        "{info}"
    );
    let out = c(&["replay", "bad.mcap", "--verify"]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    run_ok(
        cmd()
            .current_dir(&dir)
            .args(["log", "recover", "bad.mcap", "fixed.mcap"]),
    );
    run_ok(
        cmd()
            .current_dir(&dir)
            .args(["log", "csv", "fixed.mcap", "fixed.csv"]),
    );
    let fixed = std::fs::read_to_string(dir.join("fixed.csv"))
        .unwrap()
        .lines()
        .count();
    assert!(
        fixed + 1 >= rows,
        "recover kept {fixed} rows, --partial {rows}"
    );
}

/// Rig names that cannot make a valid ROS 2 name are refused at load with
/// their place; the MCAP topics of a valid one are `/<name with - and .
/// made _>/…`.
#[test]
fn rig_names_that_make_no_ros_name_are_refused_and_topics_follow_the_rule() {
    let dir = temp_dir("mcap-rig-names");
    for bad in ["9.rig-x", "a-_b"] {
        let text = shipped_with_name("shuttle-elevons.toml", bad);
        let rig = write(&dir, "bad.toml", &text);
        let out = cmd().arg("check").arg(&rig).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad}: {}", describe(&out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("bad.toml:") && err.contains("rig.name"),
            "{err}"
        );
        assert!(err.contains("not starting with . or a digit"), "{err}");
    }
    let text = shipped_with_name("shuttle-elevons.toml", "r-1.b");
    let rig = write(&dir, "ok.toml", &text);
    let profile = write(&dir, "p.csv", PROFILE);
    run_ok(
        cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "0.01", "--log", "n.mcap"]),
    );
    let info = run_ok(cmd().current_dir(&dir).args(["log", "info", "n.mcap"]));
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("/r_1_b/actemu/tick"), "{info}");
}

/// A full disk mid-run: the write error shows at once (stderr and status
/// line), the loop runs to its end, the summary says how many ticks were
/// not recorded, exit 4; the file reads back up to its last whole chunk and
/// `log recover` finishes it. A 64 KiB tmpfs in a private mount namespace.
#[test]
fn a_full_disk_stops_the_recording_not_the_run() {
    if !nix_root() {
        panic!("this test mounts a tmpfs: run it as root (CI does)");
    }
    let (dir, rig, _name) = rig_copy("fulldisk");
    let mnt = dir.join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let script = format!(
        "mount -t tmpfs -o size=64k tmpfs {m} || exit 97; {bin} run {rig} --duration 3 --log {m}/run.mcap; rc=$?; cp {m}/run.mcap {d}/kept.mcap; exit $rc",
        m = mnt.display(),
        bin = env!("CARGO_BIN_EXE_actemu"),
        rig = rig.display(),
        d = dir.display()
    );
    let out = Command::new("unshare")
        .args(["-m", "--propagation", "private", "sh", "-c", &script])
        .current_dir(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_ne!(out.status.code(), Some(97), "mount failed: {err}");
    assert_eq!(out.status.code(), Some(4), "{}", describe(&out));
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("recording stops"), "{err}");
    assert!(
        err.contains("log FAILED after"),
        "the status line shows it: {err}"
    );
    assert!(
        err.contains("actemu run: duration reached after 3000 ticks"),
        "{err}"
    );
    assert!(err.contains("ticks not recorded after it"), "{err}");
    let kept = dir.join("kept.mcap");
    let info = run_ok(cmd().arg("log").arg("info").arg(&kept));
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("unfinished"), "{info}");
    run_ok(
        cmd()
            .args(["log", "recover"])
            .arg(&kept)
            .arg(dir.join("fixed.mcap")),
    );
    run_ok(
        cmd()
            .arg("log")
            .arg("csv")
            .arg(dir.join("fixed.mcap"))
            .arg(dir.join("f.csv")),
    );
}

fn nix_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}
