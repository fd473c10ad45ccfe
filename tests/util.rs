//! Running the `actemu` binary from tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::sync::mpsc;
use std::time::Duration;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The shipped model file.
pub fn models_inp() -> PathBuf {
    root().join("launch-configs/models/actor_models.inp")
}

/// `actemu <args>`, run from the repository root.
pub fn actemu(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_actemu"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("actemu runs")
}

/// Stdout of a run that must succeed; shows stderr otherwise.
pub fn ok(args: &[&str]) -> String {
    let out = actemu(args);
    assert!(
        out.status.success(),
        "actemu {args:?} failed ({}):\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 stdout")
}

/// Stderr of a run that must fail.
pub fn fails(args: &[&str]) -> String {
    let out = actemu(args);
    assert!(
        !out.status.success(),
        "actemu {args:?} should fail but exited 0"
    );
    String::from_utf8(out.stderr).expect("utf-8 stderr")
}

/// The `actemu` binary under test, as a command to configure.
pub fn cmd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_actemu"))
}

/// The shipped rig files.
pub fn shipped_rigs() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("launch-configs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

/// A fresh directory for one test, with `models/` pointing at the shipped
/// model files (so rigs written there use `file = "models/…"` as shipped).
pub fn temp_dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir()
        .join(format!("actemu-tests-{}", std::process::id()))
        .join(test);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    std::os::unix::fs::symlink(root().join("launch-configs/models"), d.join("models")).unwrap();
    d
}

/// Writes `text` to `dir/name`.
pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// A shipped rig's text with its `[rig] name` replaced (so tests running in
/// parallel never share a rig lock).
pub fn shipped_with_name(file: &str, name: &str) -> String {
    let text = std::fs::read_to_string(root().join("launch-configs").join(file)).unwrap();
    let mut out = String::new();
    let mut replaced = false;
    for line in text.lines() {
        if !replaced && line.starts_with("name = ") {
            out.push_str(&format!("name = \"{name}\"\n"));
            replaced = true;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(replaced);
    out
}

/// stdout and stderr as text, with the exit status, for assertion messages.
pub fn describe(o: &Output) -> String {
    format!(
        "status: {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Stdout of `actemu <args>` run from `dir`, which must succeed.
pub fn ok_in(dir: &Path, args: &[&str]) -> String {
    let o = cmd().current_dir(dir).args(args).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", describe(&o));
    String::from_utf8(o.stdout).unwrap()
}

/// Runs `actemu check` on `rig` from `dir`.
pub fn check_in(dir: &Path, rig: &str) -> Output {
    cmd()
        .current_dir(dir)
        .args(["check", rig])
        .output()
        .unwrap()
}

/// Parses a per-tick CSV: header and rows of cells.
pub use actemu_testkit::read_csv;

/// `actemu sim <rig>` on the applied inputs `profile` (written to
/// `dir/applied.csv`) for `ticks` ticks of `dt` s: the per-tick CSV rows, one
/// per tick (`tick, t_s`, then `delta, delta_dot, delta_ddot, flags` per
/// actuator), for a bit-for-bit comparison with what a transport delivered.
pub fn sim_rows(
    dir: &Path,
    rig: &Path,
    profile: &actemu_testkit::Profile,
    ticks: u64,
    dt: f64,
) -> Vec<Vec<String>> {
    let p = write(dir, "applied.csv", profile.text());
    let out = cmd()
        .current_dir(dir)
        .arg("sim")
        .arg(rig)
        .arg("--profile")
        .arg(&p)
        .arg(format!("--duration={}", ticks as f64 * dt))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let (_, rows) = read_csv(&String::from_utf8(out.stdout).unwrap());
    assert_eq!(rows.len() as u64, ticks);
    rows
}

/// `actemu run <rig> <args>` started from `dir`; its stderr lines arrive on
/// the receiver (stdout is discarded).
pub fn spawn_run(dir: &Path, rig: &Path, args: &[&str]) -> (Child, mpsc::Receiver<String>) {
    actemu_testkit::spawn_with_stderr_lines(cmd().current_dir(dir).arg("run").arg(rig).args(args))
}

/// The rest of a run's stderr (until it closes, or 60 s pass with no line: a
/// hang guard, generous on a busy machine).
pub fn rest(rx: &mpsc::Receiver<String>) -> String {
    actemu_testkit::drain_lines(rx, Duration::from_secs(60))
}

/// SIGTERM to a run from [`spawn_run`], then the rest of its stderr; the
/// run must exit 0.
pub fn stop_run(mut child: Child, rx: &mpsc::Receiver<String>) -> String {
    actemu_testkit::sigterm(&child);
    let status = child.wait().unwrap();
    let s = rest(rx);
    assert!(status.success(), "{status:?}\n{s}");
    s
}
