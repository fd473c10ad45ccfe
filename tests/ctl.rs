//! `actemu ctl` (issue 16): a real `actemu run` controlled by real `actemu
//! ctl` processes over the rig's iceoryx2 control service: status, a
//! failure set and cleared at the acknowledged ticks (checked in the run's
//! MCAP log, which `replay --verify` reproduces), limits changed at the
//! acknowledged tick (in the log and the outputs, replayed), a refusal for
//! another user and for another user of the rig user's group, and stop
//! ending the run with exit 0.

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

    // Another user: iceoryx2's files are the rig owner's alone, so neither
    // another user nor another user in the rig user's own group may
    // control it (the node directory is 0750: a group member cannot create
    // its node there).
    // SAFETY: geteuid and getegid have no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        let rig_group = format!("--groups={}", unsafe { libc::getegid() });
        for groups in ["--clear-groups", rig_group.as_str()] {
            let other = Command::new("setpriv")
                .args(["--reuid=nobody", "--regid=nogroup", groups])
                .arg(env!("CARGO_BIN_EXE_actemu"))
                .args(["ctl", &name, "fail", "elevon_lo", "stuck"])
                .current_dir("/")
                .output()
                .expect("setpriv");
            assert_eq!(
                other.status.code(),
                Some(1),
                "{groups}: {}",
                describe(&other)
            );
            let err = String::from_utf8_lossy(&other.stderr);
            assert!(
                err.contains(&format!("not permitted to control rig \"{name}\""))
                    && err.contains("only the user running the rig may control it")
                    && err.contains("permission denied on /tmp/iceoryx2/"),
                "{groups}: {}",
                describe(&other)
            );
        }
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
    // The summary says who ended the run.
    assert!(
        stderr.contains("actemu run: stopped by actemu ctl stop after "),
        "{stderr}"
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

/// δ of `actuator` in a `status` answer (`<actuator>: cmd X deg, delta Y deg, …`), deg.
fn status_delta_deg(text: &str, actuator: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.starts_with(&format!("{actuator}: ")))
        .unwrap_or_else(|| panic!("no {actuator} in\n{text}"));
    line.split("delta ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no delta in {line:?}"))
}

/// Asks `status` until `done` holds for its answer (60 s at most).
fn status_until(dir: &Path, rig: &str, what: &str, done: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let o = ctl(dir, rig, &["status"]);
        assert!(o.status.success(), "{}", describe(&o));
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        if !text.contains("no tick yet") && done(&text) {
            return text;
        }
        assert!(Instant::now() < deadline, "no {what} within 60 s:\n{text}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn ctl_limits_act_at_the_acknowledged_tick_clip_the_slew_are_logged_and_replayed_and_bad_ones_are_refused()
 {
    let dir = temp_dir("ctl-limits");
    let name = format!("t-ctl-limits-{}", std::process::id());
    // elevon_ro without a rate limit: a rate change of it is refused.
    let text = shipped_with_name("shuttle-elevons.toml", &name);
    let cut = text.rfind("rate_limit = { deg_s = 20.0 }\n").unwrap();
    let text = format!(
        "{}{}",
        &text[..cut],
        &text[cut + "rate_limit = { deg_s = 20.0 }\n".len()..]
    );
    let rig = write(&dir, "rig.toml", &text);
    // elevon_lo driven to 10 deg from tick 0 (it settles at 10 deg).
    let scenario = write(
        &dir,
        "hold.toml",
        "[[action]]\ntick = 0\noverride = { actuator = \"elevon_lo\", cmd_deg = 10.0 }\n",
    );
    let scenario = scenario.to_str().unwrap();
    let (child, rx) = spawn_run(
        &dir,
        &rig,
        &[
            "--scenario",
            scenario,
            "--duration",
            "120",
            "--log",
            "limits.mcap",
        ],
    );
    let mut child = KillOnDrop(Some(child));
    wait_for_ctl(&rx, &name);
    // Settled (the step overshoots before it settles).
    status_until(&dir, &name, "elevon_lo settled at 10 deg", |t| {
        number_after(t, " tick ") >= 3000 && (status_delta_deg(t, "elevon_lo") - 10.0).abs() < 0.01
    });

    // Rate 2 deg/s and travel ±5 deg: the clipped command slews down from
    // 10 deg at 2 deg/s instead of the rig file's 20 deg/s.
    let o = ctl(
        &dir,
        &name,
        &[
            "limits",
            "elevon_lo",
            "--rate-deg-s",
            "2",
            "--min-deg",
            "-5",
            "--max-deg",
            "5",
        ],
    );
    let k = acked_tick(&o);
    let answer = String::from_utf8_lossy(&o.stdout);
    assert!(
        answer.contains(&format!(
            "limits elevon_lo rate {} rad/s position {}..{} rad at tick {k}",
            2f64.to_radians(),
            (-5f64).to_radians(),
            5f64.to_radians()
        )),
        "{answer}"
    );

    // Refused, with the reason, exit 1; nothing reaches the tick.
    for (args, reason) in [
        (
            &["elevon_ro", "--rate-deg-s", "5"][..],
            "the actuator has no rate limit to change (set one in the rig file)",
        ),
        (
            &["elevon_lo", "--rate-deg-s", "-5"][..],
            "the actuator's rate_limit.up_rad_s must be finite and > 0",
        ),
        (
            &["elevon_lo", "--min-deg", "-5"][..],
            "position limits change together: give both `min_*` and `max_*`",
        ),
        (
            &["elevon_lo", "--rate-deg-s", "ten"][..],
            "--rate-deg-s: expected a number, got \"ten\"",
        ),
        (
            &["elevon_lo", "--min-deg", "5", "--max-deg", "-5"][..],
            "the actuator's position_limits",
        ),
        (&["rudder", "reset"][..], "unknown actuator \"rudder\""),
    ] {
        let mut a = vec!["limits"];
        a.extend_from_slice(args);
        let o = ctl(&dir, &name, &a);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {}", describe(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&format!("limits request \"{}\": ", args.join(" ")))
                && err.contains(reason),
            "{args:?}: {}",
            describe(&o)
        );
    }

    // 1.5 s after the change, then stop.
    status_until(&dir, &name, "tick k + 1500", |t| {
        number_after(t, " tick ") >= k + 1500
    });
    let stop = ctl(&dir, &name, &["stop"]);
    assert!(stop.status.success(), "{}", describe(&stop));
    let code = child.0.take().unwrap().wait().unwrap();
    let stderr = rest(&rx);
    assert!(code.success(), "{code:?}\n{stderr}");

    // In the log at the acknowledged tick, once.
    let info = cmd()
        .current_dir(&dir)
        .args(["log", "info", "limits.mcap"])
        .output()
        .unwrap();
    let info = String::from_utf8_lossy(&info.stdout).into_owned();
    let sets: Vec<&str> = info.lines().filter(|l| l.contains("limits_set")).collect();
    assert!(info.contains("limits_set 1"), "{info}");
    assert_eq!(
        sets[0]
            .split_whitespace()
            .nth(1)
            .unwrap()
            .parse::<u64>()
            .unwrap(),
        k,
        "{info}"
    );
    assert!(
        sets[0].contains("elevon_lo") && sets[0].contains("limits elevon_lo rate"),
        "{info}"
    );
    assert!(!info.contains("limits_refused"), "{info}");

    // In the outputs: at 10 deg before k; 1 s after, down by 2 deg (not at
    // 5 deg, where 20 deg/s would have taken it in 0.25 s), moving at
    // -2 deg/s.
    let csv = cmd()
        .current_dir(&dir)
        .args(["log", "csv", "limits.mcap", "-"])
        .output()
        .unwrap();
    assert!(csv.status.success(), "{}", describe(&csv));
    let (header, rows) = actemu_testkit::read_csv(&String::from_utf8_lossy(&csv.stdout));
    let col = |c: &str| header.iter().position(|h| h == c).unwrap();
    let (d, dd) = (col("elevon_lo.delta"), col("elevon_lo.delta_dot"));
    let row = |tick: u64| -> &Vec<String> {
        rows.iter()
            .find(|r| r[0] == tick.to_string())
            .unwrap_or_else(|| panic!("no tick {tick} in the log"))
    };
    let deg = |r: &Vec<String>, c: usize| r[c].parse::<f64>().unwrap().to_degrees();
    assert!((deg(row(k - 1), d) - 10.0).abs() < 0.02, "{:?}", row(k - 1));
    let after = row(k + 1000);
    assert!((7.7..8.3).contains(&deg(after, d)), "{after:?}");
    assert!((deg(after, dd) + 2.0).abs() < 0.05, "{after:?}");

    // replay --verify re-applies the change at its tick.
    let replay = cmd()
        .current_dir(&dir)
        .args(["replay", "--verify", "limits.mcap"])
        .output()
        .unwrap();
    assert!(replay.status.success(), "{}", describe(&replay));
}
