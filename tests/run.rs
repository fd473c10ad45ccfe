//! `actemu run`: lockstep and real time with a duration, the second
//! instance refused, SIGTERM stopping a run cleanly, the log.

use std::process::Child;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_testkit::sigterm;

use crate::util::{cmd, describe, rest, shipped_with_name, temp_dir, write};

/// A copy of a shipped rig under a name unique to this test and process.
fn rig_copy(test: &str, file: &str, log: bool) -> (std::path::PathBuf, std::path::PathBuf, String) {
    let dir = temp_dir(&format!("run-{test}"));
    let name = format!("t-{test}-{}", std::process::id());
    let mut text = shipped_with_name(file, &name);
    if log {
        // Replace the shipped [log] section if there is one.
        if let Some(i) = text.find("\n[log]") {
            text.truncate(i + 1);
        }
        text.push_str("\n[log]\nenabled = true\nformat = \"csv\"\npath = \"run.csv\"\n");
    }
    let path = write(&dir, "rig.toml", &text);
    (dir, path, name)
}

/// The `sim` output of `rig` with no input for `duration` s.
fn sim_without_inputs(dir: &std::path::Path, rig: &std::path::Path, duration: &str) -> String {
    let profile = write(dir, "empty.csv", "t\n");
    let out = cmd()
        .current_dir(dir)
        .arg("sim")
        .arg(rig)
        .arg("--profile")
        .arg(&profile)
        .args(["--duration", duration])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn lockstep_run_with_a_duration_exits_0_with_a_summary_and_logs_what_sim_computes() {
    let (dir, rig, _) = rig_copy("lockstep", "shuttle-ssme-tvc.toml", true);
    let out = cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .args(["--lockstep", "--duration", "1.5"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(
            "actemu run (lockstep): duration reached after 1500 ticks (1.5 s of model time"
        ),
        "{}",
        describe(&out)
    );
    assert!(
        stderr.contains("  log: run.csv (1500 ticks)"),
        "{}",
        describe(&out)
    );
    // No transport feeds this build, so the run is the rig without inputs:
    // exactly what `sim` gives with an empty profile.
    assert_eq!(
        std::fs::read_to_string(dir.join("run.csv")).unwrap(),
        sim_without_inputs(&dir, &rig, "1.5")
    );
}

#[test]
fn real_time_run_with_a_duration_exits_0_with_a_summary() {
    let (dir, rig, _) = rig_copy("realtime", "stage1-ema-tvc.toml", true);
    let out = cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .args(["--duration", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    for expected in [
        "real time, 2000 ticks",
        "actemu run: duration reached after 2000 ticks (2 s of model time",
        "  wake latency  p50 ",
        "  TET           p50 ",
        "  commands received 0, stale channels at the end 2",
        "  log: run.csv (2000 ticks)",
    ] {
        assert!(
            stderr.contains(expected),
            "{expected:?}\n{}",
            describe(&out)
        );
    }
    // The status line (printed each wall-clock second) is not counted
    // here: how many a 2 s run prints depends on the machine's load.
    // `start_run` waits for one instead.
    // The real-time log holds every tick, equal to the offline computation
    // (the tick index is the time base; timing never enters the values).
    assert_eq!(
        std::fs::read_to_string(dir.join("run.csv")).unwrap(),
        sim_without_inputs(&dir, &rig, "2")
    );
}

/// Starts `actemu run` without a duration and waits until it runs.
// The caller waits for the child it gets back.
#[allow(clippy::zombie_processes)]
fn start_run(dir: &std::path::Path, rig: &std::path::Path) -> (Child, mpsc::Receiver<String>) {
    let (child, rx) = crate::util::spawn_run(dir, rig, &[]);
    // The first status line means the loop is running: waited for with a
    // generous deadline, saying what was seen if it passes.
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut seen = String::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line)
                if line.starts_with('[')
                    && line.contains(" ticks ")
                    && line.contains("wake p99") =>
            {
                return (child, rx);
            }
            Ok(line) => {
                seen.push_str(&line);
                seen.push('\n');
            }
            Err(e) => panic!("no status line from actemu run ({e:?}); its stderr so far:\n{seen}"),
        }
    }
}

#[test]
fn a_second_instance_of_the_same_rig_is_refused() {
    let (dir, rig, name) = rig_copy("second", "ema-rudder.toml", false);
    let (mut first, rx) = start_run(&dir, &rig);
    let out = cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .args(["--duration", "1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "error: rig \"{name}\" is already running in process {}",
            first.id()
        )),
        "{}",
        describe(&out)
    );
    // The first instance is unharmed and still stops cleanly.
    sigterm(&first);
    let status = first.wait().unwrap();
    assert!(status.success(), "{status:?}\n{}", rest(&rx));
    // And once it is gone, the rig runs again.
    let out = cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .args(["--lockstep", "--duration", "0.1"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
}

#[test]
fn sigterm_stops_a_run_cleanly_with_its_summary_and_log() {
    let (dir, rig, _) = rig_copy("sigterm", "missile-fins.toml", true);
    let (mut child, rx) = start_run(&dir, &rig);
    sigterm(&child);
    let status = child.wait().unwrap();
    let stderr = rest(&rx);
    assert!(status.success(), "{status:?}\n{stderr}");
    assert!(
        stderr.contains("actemu run: stopped by signal after "),
        "{stderr}"
    );
    let ticks: usize = stderr
        .split("stopped by signal after ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(ticks > 0);
    assert!(
        stderr.contains(&format!("  log: run.csv ({ticks} ticks)")),
        "{stderr}"
    );
    // The log was flushed whole: a header and one row per tick, the last one complete.
    let log = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    assert_eq!(log.lines().count(), 1 + ticks);
    assert_eq!(log.lines().last().unwrap().split(',').count(), 2 + 4 * 4);
}

#[test]
fn a_bad_duration_is_refused() {
    let (dir, rig, _) = rig_copy("bad-duration", "ema-rudder.toml", false);
    let out = cmd()
        .current_dir(&dir)
        .arg("run")
        .arg(&rig)
        .arg("--duration=-1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .contains("--duration must be a finite number of seconds > 0 (got -1)")
    );
}

#[test]
fn a_symlink_planted_at_the_lock_path_is_refused_and_its_target_untouched() {
    let (dir, rig, name) = rig_copy("lock-symlink", "ema-rudder.toml", false);
    // A private runtime directory of this test, as the lock directory's
    // parent (`$XDG_RUNTIME_DIR/actemu`).
    let runtime = dir.join("runtime");
    std::fs::create_dir_all(runtime.join("actemu")).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(
        runtime.join("actemu"),
        std::fs::Permissions::from_mode(0o700),
    )
    .unwrap();
    let target = dir.join("precious");
    std::fs::write(&target, "root-only data\n").unwrap();
    std::os::unix::fs::symlink(&target, runtime.join("actemu").join(format!("{name}.lock")))
        .unwrap();
    let run = || {
        cmd()
            .current_dir(&dir)
            .env("XDG_RUNTIME_DIR", &runtime)
            .arg("run")
            .arg(&rig)
            .args(["--lockstep", "--duration", "0.01"])
            .output()
            .unwrap()
    };
    let out = run();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("refusing the rig lock") && stderr.contains("it is a symbolic link"),
        "{}",
        describe(&out)
    );
    assert_eq!(
        std::fs::read_to_string(&target).unwrap(),
        "root-only data\n"
    );
    // A lock directory others may write to is refused as well.
    std::fs::remove_file(runtime.join("actemu").join(format!("{name}.lock"))).unwrap();
    std::fs::set_permissions(
        runtime.join("actemu"),
        std::fs::Permissions::from_mode(0o777),
    )
    .unwrap();
    let out = run();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("writable by group or others (mode 0777)"),
        "{}",
        describe(&out)
    );
    // Made private again, the rig runs and its lock file holds its pid.
    std::fs::set_permissions(
        runtime.join("actemu"),
        std::fs::Permissions::from_mode(0o700),
    )
    .unwrap();
    let out = run();
    assert!(out.status.success(), "{}", describe(&out));
    let lock =
        std::fs::read_to_string(runtime.join("actemu").join(format!("{name}.lock"))).unwrap();
    assert!(lock.trim().parse::<u32>().is_ok(), "{lock:?}");
}
