//! `actemu run` with its iceoryx2 port against a real client process (this
//! test process): the received δ stream equals what `actemu sim` computes
//! for the applied inputs, bit for bit; the sequence echo shows every
//! command applied once, in order; wrong clients and second emulators are
//! refused without harm.

use std::collections::HashMap;
use std::process::Child;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_shm::{ClientOpenError, ShmClient, State};
use actemu_testkit::Profile;

use crate::util::{cmd, describe, shipped_with_name, sim_rows, temp_dir, write};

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
fn the_state_stream_equals_sim_for_the_applied_inputs_bit_for_bit() {
    let (dir, rig, name) = rig_copy("e2e");
    let n = 4;
    let (child, rx) = start(&dir, &rig);
    let mut client =
        ShmClient::open_with_timeout(&name, n, Duration::from_secs(30)).expect("the rig runs");
    let mut states: Vec<State> = Vec::new();
    let drain = |client: &mut ShmClient, states: &mut Vec<State>| {
        while let Some(s) = client.receive_state().unwrap() {
            states.push(s);
        }
    };
    // Wait for the first state, so nothing is sent before the stream starts.
    let t0 = Instant::now();
    while states.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(30), "no state received");
        drain(&mut client, &mut states);
        std::thread::sleep(Duration::from_micros(200));
    }
    // A script: steps and reversals every 20 ms, load torques every 50 ms,
    // and 150 ms of silence in the middle (the 0.1 s timeout holds).
    let mut sent: HashMap<u64, ([f64; 4], u64)> = HashMap::new();
    let mut seqs = Vec::new();
    let start = Instant::now();
    let (mut next_cmd, mut next_load, mut i) = (Duration::ZERO, Duration::ZERO, 0u32);
    while start.elapsed() < Duration::from_millis(1200) {
        let e = start.elapsed();
        let silent = e > Duration::from_millis(500) && e < Duration::from_millis(650);
        if e >= next_cmd && silent {
            next_cmd += Duration::from_millis(20);
        } else if e >= next_cmd {
            let x = 0.02 * (i % 7) as f64 - 0.05;
            let v = [x, -x, 0.5 * x, 0.01 * i as f64 - 0.3];
            let s = client.send_command(&v).unwrap();
            sent.insert(s.seq, (v, s.t_ns));
            seqs.push(s.seq);
            // Never two within 5 ms, even after this thread was descheduled.
            next_cmd = (next_cmd + Duration::from_millis(20)).max(e + Duration::from_millis(5));
            i += 1;
        }
        if e >= next_load {
            let tl = 100.0 * (i % 5) as f64;
            client.send_load_torque(&[tl, -tl, 0.0, 2.0 * tl]).unwrap();
            next_load += Duration::from_millis(50);
        }
        drain(&mut client, &mut states);
        std::thread::sleep(Duration::from_micros(200));
    }
    std::thread::sleep(Duration::from_millis(50));
    drain(&mut client, &mut states);
    let stderr = stop(child, &rx);

    // Every tick from the first received one on arrived, in order.
    let k0 = states[0].tick;
    for (j, s) in states.iter().enumerate() {
        assert_eq!(s.tick, k0 + j as u64, "state stream has a gap\n{stderr}");
        assert_eq!(s.n_channels, 4);
    }
    assert!(
        states[0].channels[..n]
            .iter()
            .all(|c| c.last_seq == 0 && c.load_torque == 0.0)
    );

    // The echo: every command applied exactly once, in order, after it was sent.
    let mut applied: Vec<(u64, u64)> = Vec::new(); // (seq, tick)
    for (j, s) in states.iter().enumerate().skip(1) {
        let seq = s.channels[0].last_seq;
        if seq != states[j - 1].channels[0].last_seq {
            assert!(
                s.channels[..n].iter().all(|c| c.last_seq == seq),
                "one message sets every channel"
            );
            assert!(
                s.stamp_ns > sent[&seq].1,
                "seq {seq} published before it was sent"
            );
            applied.push((seq, s.tick));
        }
    }
    // Latest-value semantics: two commands arriving before the same tick's
    // sample apply only the second. The script spaces them 5 ms or more, so
    // that only happens when the emulator itself fell behind (overruns).
    let applied_seqs: Vec<u64> = applied.iter().map(|a| a.0).collect();
    assert!(
        applied_seqs.windows(2).all(|w| w[0] < w[1]),
        "applied in order: {applied_seqs:?}"
    );
    let overruns: u64 = stderr
        .split("\n  overruns ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .and_then(|s| s.parse().ok())
        .expect("the summary gives the overruns");
    if overruns == 0 {
        assert_eq!(
            applied_seqs, seqs,
            "every command applied once, in order\n{stderr}"
        );
    } else {
        assert!(
            applied_seqs.len() * 2 >= seqs.len(),
            "{applied_seqs:?} of {seqs:?}\n{stderr}"
        );
    }

    // The applied inputs as a profile: a row at each tick where a command
    // was first applied or the sampled load torque changed.
    let dt = 1e-3;
    let names = ["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"];
    let mut profile = Profile::new(&names);
    for (j, s) in states.iter().enumerate().skip(1) {
        let prev = &states[j - 1];
        let new_cmd = s.channels[0].last_seq != prev.channels[0].last_seq;
        let new_tl = (0..n)
            .any(|c| s.channels[c].load_torque.to_bits() != prev.channels[c].load_torque.to_bits());
        if !(new_cmd || new_tl) {
            continue;
        }
        let cmd: Vec<Option<f64>> = (0..n)
            .map(|c| new_cmd.then(|| sent[&s.channels[0].last_seq].0[c]))
            .collect();
        let tl: Vec<Option<f64>> = (0..n)
            .map(|c| new_tl.then_some(s.channels[c].load_torque))
            .collect();
        profile.row(s.tick as f64 * dt, &cmd, &tl);
    }
    let last = states.last().unwrap().tick;
    let rows = sim_rows(&dir, &rig, &profile, last + 1, dt);
    let mut stale_seen = false;
    for s in &states {
        let row = &rows[s.tick as usize];
        for c in 0..n {
            let ch = &s.channels[c];
            let cell = |j: usize| row[2 + 4 * c + j].parse::<f64>().unwrap().to_bits();
            assert_eq!(
                cell(0),
                ch.delta.to_bits(),
                "tick {} channel {c} delta",
                s.tick
            );
            assert_eq!(
                cell(1),
                ch.delta_dot.to_bits(),
                "tick {} channel {c} delta_dot",
                s.tick
            );
            assert_eq!(
                cell(2),
                ch.delta_ddot.to_bits(),
                "tick {} channel {c} delta_ddot",
                s.tick
            );
            assert_eq!(
                row[2 + 4 * c + 3],
                ch.flags.to_string(),
                "tick {} channel {c} flags",
                s.tick
            );
            stale_seen |= ch.flags & (1 << 2) != 0 && ch.last_seq != 0;
        }
    }
    assert!(stale_seen, "the silence made the channels stale");
    // The run's own count agrees with the client's.
    assert!(
        stderr.contains(&format!("iceoryx2: {} command and", seqs.len())),
        "{stderr}"
    );
}

#[test]
fn a_client_with_the_wrong_channel_count_is_refused_and_the_rig_runs_on() {
    let (dir, rig, name) = rig_copy("wrong-count");
    let (child, rx) = start(&dir, &rig);
    let mut good =
        ShmClient::open_with_timeout(&name, 4, Duration::from_secs(30)).expect("the rig runs");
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
    loop {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "command never applied"
        );
        if let Some(s) = good.receive_state().unwrap()
            && s.channels[0].last_seq == sent.seq
        {
            break;
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    stop(child, &rx);
}

#[test]
fn a_second_emulator_is_refused_by_the_port_even_past_the_lock() {
    let (dir, rig, name) = rig_copy("second-port");
    let (child, rx) = start(&dir, &rig);
    ShmClient::open_with_timeout(&name, 4, Duration::from_secs(30)).expect("the rig runs");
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
            "--duration",
            "0.3",
            "--every",
            "50",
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
    assert!(deltas.len() >= 3, "{stdout}");
    assert!(
        deltas.windows(2).all(|w| w[1] >= w[0]),
        "δ must rise monotonically at first: {deltas:?}"
    );
    assert!(
        deltas.last().unwrap() > &0.0 && deltas.last().unwrap() < &0.125,
        "{deltas:?}"
    );
}
