//! `actemu run` with its iceoryx2 port against real clients: what only
//! this port has (a client with the wrong channel count refused at open, a
//! second emulator of the same rig refused by the port, the Python
//! client). The state stream equal to `sim`, the echo, rejects, freshness
//! merge, reconnect and shutdown are the Port conformance suite's
//! (`conformance::shm`).

use std::process::Child;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_shm::{ClientOpenError, ShmClient};

use crate::util::{cmd, describe, shipped_with_name, temp_dir, write};

fn rig_copy(test: &str) -> (std::path::PathBuf, std::path::PathBuf, String) {
    let dir = temp_dir(&format!("shm-{test}"));
    let name = format!("t-{test}-{}", std::process::id());
    // A deep client queue, so a test thread descheduled for a while still
    // receives every state.
    let text = format!(
        "{}\n[shm]\nstate_buffer_size = 4096\n",
        shipped_with_name("shuttle-elevons.toml", &name)
    );
    let path = write(&dir, "rig.toml", &text);
    (dir, path, name)
}

// The caller waits for the child it gets back.
#[allow(clippy::zombie_processes)]
fn start(dir: &std::path::Path, rig: &std::path::Path) -> (Child, mpsc::Receiver<String>) {
    crate::util::spawn_run(dir, rig, &[])
}

fn stop(child: Child, rx: &mpsc::Receiver<String>) -> String {
    crate::util::stop_run(child, rx)
}

#[test]
fn a_client_with_the_wrong_channel_count_is_refused_and_the_rig_runs_on() {
    let (dir, rig, name) = rig_copy("wrong-count");
    let (child, rx) = start(&dir, &rig);
    let mut good =
        ShmClient::open_with_timeout(&name, 4, Duration::from_secs(120)).expect("the rig runs");
    match ShmClient::open(&name, 3) {
        Err(ClientOpenError::ChannelCountMismatch {
            rig_channels,
            requested,
            ..
        }) => {
            assert_eq!((rig_channels, requested), (Some(4), 3));
        }
        other => panic!("expected ChannelCountMismatch, got {:?}", other.map(|_| ())),
    }
    // The rig is unharmed: it still answers the right client.
    let sent = good.send_command(&[0.01; 4]).unwrap();
    let t0 = Instant::now();
    let mut last = None;
    loop {
        // A generous hang guard, not a timing assertion.
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "command seq {} never echoed; last state seen (tick, channel 0 last_seq): {last:?}",
            sent.seq
        );
        if let Some(s) = good.receive_state().unwrap() {
            if s.channels[0].last_seq == sent.seq {
                break;
            }
            last = Some((s.tick, s.channels[0].last_seq));
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    stop(child, &rx);
}

#[test]
fn a_second_emulator_is_refused_by_the_port_even_past_the_lock() {
    let (dir, rig, name) = rig_copy("second-port");
    let (child, rx) = start(&dir, &rig);
    ShmClient::open_with_timeout(&name, 4, Duration::from_secs(120)).expect("the rig runs");
    // Another lock directory: the rig lock does not see the first instance,
    // the iceoryx2 state service (one publisher) does.
    let other = dir.join("other-runtime-dir");
    std::fs::create_dir_all(&other).unwrap();
    let out = cmd()
        .current_dir(&dir)
        .env("XDG_RUNTIME_DIR", &other)
        .arg("run")
        .arg(&rig)
        .arg("--duration=1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(&format!(
            "error: iceoryx2 port: rig \"{name}\" is already running in another emulator instance"
        )),
        "{}",
        describe(&out)
    );
    stop(child, &rx);
}

/// The venv's Python with the `iceoryx2` package, or a loud skip (a failure
/// when `ACTEMU_REQUIRE_PYTHON=1`, as in CI).
fn python() -> Option<std::path::PathBuf> {
    actemu_testkit::python(&["iceoryx2"], "python/requirements.txt")
}

#[test]
fn the_python_client_steps_a_running_rig_and_reads_the_echo() {
    let Some(py) = python() else { return };
    let (dir, rig, name) = rig_copy("py");
    let (child, rx) = start(&dir, &rig);
    let out = std::process::Command::new(&py)
        .arg(crate::util::root().join("python/examples/step.py"))
        .args([
            "--rig",
            &name,
            "--channels",
            "4",
            "--channel",
            "2",
            "--step",
            "0.125",
        ])
        .args([
            "--load-torque",
            "500",
            // The first 300 states after the echo (0.3 s of model time at
            // 1 kHz), waited for: not a wall-clock window.
            "--states",
            "300",
            "--every",
            "50",
            "--timeout",
            "60",
            "--expect-echo",
        ])
        .output()
        .unwrap();
    let log = stop(child, &rx);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "step.py failed\n{}\n{stdout}\n--- actemu\n{log}",
        describe(&out)
    );
    assert!(
        stdout.contains("ECHO seq=1 ") && stdout.contains("load_torque=500.0"),
        "{stdout}"
    );
    // The state stream printed after the echo: δ of the stepped channel
    // moves towards the step and stays below it at first (20 deg/s rate
    // limit, second-order servo).
    let deltas: Vec<f64> = stdout
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("tick"))
        .skip(1)
        .filter_map(|l| l.split_whitespace().nth(2)?.parse().ok())
        .collect();
    assert_eq!(deltas.len(), 6, "{stdout}");
    assert!(
        deltas.windows(2).all(|w| w[1] >= w[0]),
        "δ must rise monotonically at first: {deltas:?}"
    );
    assert!(
        deltas.last().unwrap() > &0.0 && deltas.last().unwrap() < &0.125,
        "{deltas:?}"
    );
}

/// Non-finite and out-of-reach inputs arriving over shared memory at run
/// time (the robustness issue: "a finite command of 1e308 on a rig without
/// limits, also over shared memory"): each is rejected and counted per
/// channel in the summary, and no state ever carries a non-finite value.
/// Each poison sample is followed by a good command only once a state shows
/// it judged (REJECTED), so every one is seen by a tick.
#[test]
fn poison_inputs_over_shm_are_rejected_counted_and_never_published() {
    let (dir, rig, name) = rig_copy("poison");
    let (child, rx) = start(&dir, &rig);
    let mut c =
        ShmClient::open_with_timeout(&name, 4, Duration::from_secs(120)).expect("the rig runs");
    let mut seen = 0u64;
    // Reads states until `done` says so; every state must be finite.
    let mut wait = |c: &mut ShmClient, what: &str, done: &dyn Fn(&actemu_shm::State) -> bool| {
        let t0 = Instant::now();
        loop {
            assert!(
                t0.elapsed() < Duration::from_secs(120),
                "{what}: not seen in 120 s ({seen} states read)"
            );
            match c.receive_state().unwrap() {
                Some(s) => {
                    seen += 1;
                    for ch in &s.channels[..4] {
                        assert!(
                            ch.delta.is_finite()
                                && ch.delta_dot.is_finite()
                                && ch.delta_ddot.is_finite(),
                            "tick {}: a non-finite output was published: {ch:?}",
                            s.tick
                        );
                    }
                    if done(&s) {
                        return;
                    }
                }
                None => std::thread::sleep(Duration::from_micros(200)),
            }
        }
    };
    let rejected = |s: &actemu_shm::State| {
        s.channels[..4]
            .iter()
            .all(|ch| actemu_shm::Flags(ch.flags).contains(actemu_shm::Flags::REJECTED))
    };
    let good_seq = |c: &mut ShmClient, v: f64| c.send_command(&[v; 4]).unwrap().seq;
    let seq = good_seq(&mut c, 0.01);
    wait(&mut c, "the first command", &|s| {
        s.channels[..4].iter().all(|ch| ch.last_seq == seq)
    });
    for v in [1e308, -1e308, f64::NAN, f64::INFINITY] {
        c.send_command(&[v; 4]).unwrap();
        wait(&mut c, &format!("command {v} rejected"), &rejected);
        let seq = good_seq(&mut c, 0.01);
        wait(&mut c, "the good command after it", &|s| {
            s.channels[..4].iter().all(|ch| ch.last_seq == seq) && !rejected(s)
        });
    }
    c.send_load_torque(&[f64::NAN; 4]).unwrap();
    wait(&mut c, "the NaN load torque rejected", &rejected);
    c.send_load_torque(&[0.0; 4]).unwrap();
    let seq = good_seq(&mut c, -0.01);
    wait(&mut c, "the last command", &|s| {
        s.channels[..4].iter().all(|ch| ch.last_seq == seq) && !rejected(s)
    });
    let out = stop(child, &rx);
    let lines: Vec<&str> = out
        .lines()
        .filter(|l| l.contains("rejected cmds"))
        .collect();
    assert_eq!(lines.len(), 4, "{out}");
    for l in lines {
        assert!(
            l.contains("rejected cmds 4 "),
            "4 poison commands per channel: {l}\n{out}"
        );
        assert!(
            l.contains("rejected loads 1 "),
            "1 NaN load torque per channel: {l}\n{out}"
        );
        assert!(l.contains("plant-fault ticks 0"), "{l}\n{out}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
