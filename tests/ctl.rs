//! `actemu ctl` (issue 16): a real `actemu run` controlled by real `actemu
//! ctl` processes over the rig's iceoryx2 control service: status, a
//! failure set and cleared at the acknowledged ticks (checked in the run's
//! MCAP log, which `replay --verify` reproduces), a refusal for another
//! user, and stop ending the run with exit 0.

use std::path::Path;
use std::process::{Command, Output};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_testkit::number_after;

use crate::util::{cmd, describe, rest, shipped_with_name, spawn_run, temp_dir, write};

/// `actemu ctl RIG ARGS…`, from `dir`.
fn ctl(dir: &Path, rig: &str, args: &[&str]) -> Output {
    cmd()
        .current_dir(dir)
        .arg("ctl")
        .arg(rig)
        .args(args)
        .output()
        .unwrap()
}

/// Waits (60 s at most) for the run's banner line naming the control service.
fn wait_for_ctl(rx: &mpsc::Receiver<String>, rig: &str) {
    let want = format!("control service actemu/{rig}/ctl");
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut seen = String::new();
    while Instant::now() < deadline {
        if let Ok(line) = rx.recv_timeout(Duration::from_millis(200)) {
            if line.contains(&want) {
                return;
            }
            seen.push_str(&line);
            seen.push('\n');
        }
    }
    panic!("no {want:?} within 60 s:\n{seen}");
}

/// Kills the run if the test fails before `stop` ends it.
struct KillOnDrop(Option<std::process::Child>);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The tick an answer on stdout was acknowledged with (`tick K: …`).
fn acked_tick(o: &Output) -> u64 {
    assert!(o.status.success(), "{}", describe(o));
    number_after(&String::from_utf8_lossy(&o.stdout), "tick ")
}

#[test]
fn ctl_sets_and_clears_a_failure_at_the_acknowledged_tick_refuses_another_user_and_stops_the_run() {
    let dir = temp_dir("ctl-run");
    let name = format!("t-ctl-{}", std::process::id());
    let rig = write(
        &dir,
        "rig.toml",
        &shipped_with_name("shuttle-elevons.toml", &name),
    );
    let (child, rx) = spawn_run(&dir, &rig, &["--duration", "120", "--log", "ctl.mcap"]);
    let mut child = KillOnDrop(Some(child));
    wait_for_ctl(&rx, &name);

    // The banner comes before the first tick: ask until one has run.
    let deadline = Instant::now() + Duration::from_secs(60);
    let (status, text) = loop {
        let status = ctl(&dir, &name, &["status"]);
        let text = String::from_utf8_lossy(&status.stdout).into_owned();
        assert!(status.status.success(), "{}", describe(&status));
        if !text.contains("no tick yet") || Instant::now() > deadline {
            break (status, text);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(acked_tick(&status) > 0, "{text}");
    assert!(
        text.contains(&format!("rig {name}")) && text.contains("elevon_lo: cmd "),
        "{text}"
    );
    assert!(text.contains("failures: none"), "{text}");

    let set = acked_tick(&ctl(&dir, &name, &["fail", "elevon_lo", "hardover", "max"]));
    let status = ctl(&dir, &name, &["status"]);
    let text = String::from_utf8_lossy(&status.stdout).into_owned();
    assert!(text.contains("failures: hardover"), "{text}");
    assert!(acked_tick(&status) >= set, "{text}");
    let clear = acked_tick(&ctl(&dir, &name, &["fail", "elevon_lo", "clear"]));
    assert!(clear > set, "{clear} after {set}");

    // A bad request is refused with the parser's reason; the run goes on.
    let bad = ctl(&dir, &name, &["fail", "elevon_lo", "drift"]);
    assert_eq!(bad.status.code(), Some(1), "{}", describe(&bad));
    assert!(
        String::from_utf8_lossy(&bad.stderr)
            .contains("drift takes 1 parameter (rate_rad_s), got 0"),
        "{}",
        describe(&bad)
    );
    let bad = ctl(&dir, &name, &["fail", "aileron", "stuck"]);
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("unknown actuator \"aileron\""),
        "{}",
        describe(&bad)
    );

    // Another user: iceoryx2's files are the rig owner's alone.
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        let other = Command::new("setpriv")
            .args(["--reuid=nobody", "--regid=nogroup", "--clear-groups"])
            .arg(env!("CARGO_BIN_EXE_actemu"))
            .args(["ctl", &name, "fail", "elevon_lo", "stuck"])
            .current_dir("/")
            .output()
            .expect("setpriv");
        assert_eq!(other.status.code(), Some(1), "{}", describe(&other));
        let err = String::from_utf8_lossy(&other.stderr);
        assert!(
            err.contains(&format!("not permitted to control rig \"{name}\""))
                && err.contains("only the user running the rig may control it"),
            "{}",
            describe(&other)
        );
    } else {
        eprintln!("not root: the other-user refusal is not checked");
    }

    let stop = ctl(&dir, &name, &["stop"]);
    assert!(
        String::from_utf8_lossy(&stop.stdout).contains("stopping rig"),
        "{}",
        describe(&stop)
    );
    let code = child.0.take().unwrap().wait().unwrap();
    let stderr = rest(&rx);
    assert!(code.success(), "{code:?}\n{stderr}");
    assert!(
        stderr.contains("2 failure commands"),
        "the stuck request of the other user never reached the tick:\n{stderr}"
    );

    // The log has both at the acknowledged ticks, and replay reproduces them.
    let info = cmd()
        .current_dir(&dir)
        .args(["log", "info", "ctl.mcap"])
        .output()
        .unwrap();
    let info = String::from_utf8_lossy(&info.stdout).into_owned();
    let tick_of = |event: &str| -> u64 {
        let line = info
            .lines()
            .find(|l| l.contains(event) && l.contains("elevon_lo"))
            .unwrap_or_else(|| panic!("no {event} in\n{info}"));
        // `  tick      2946 t=2.946      failure_set …`
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    assert_eq!(tick_of("failure_set "), set, "{info}");
    assert!(info.contains("hardover max"), "{info}");
    assert_eq!(tick_of("failure_clear_all "), clear, "{info}");
    let replay = cmd()
        .current_dir(&dir)
        .args(["replay", "--verify", "ctl.mcap"])
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", describe(&replay));
    assert!(
        String::from_utf8_lossy(&replay.stdout).contains("(2 failure commands re-applied"),
        "{}",
        describe(&replay)
    );
}

#[test]
fn ctl_of_a_rig_that_is_not_running_says_so() {
    let dir = temp_dir("ctl-none");
    let o = ctl(&dir, "no-such-rig-ctl", &["status"]);
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(
            "rig \"no-such-rig-ctl\" is not running (no service actemu/no-such-rig-ctl/ctl)"
        ),
        "{}",
        describe(&o)
    );
}
