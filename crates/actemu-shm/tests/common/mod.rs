//! Shared helpers of the actemu-shm integration tests: unique rig names, the
//! peer process, and a stand-in tick loop that drives a real `ShmPort`.
#![allow(dead_code)] // each test binary uses a subset

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use actemu_shm::{ChannelStatus, Input, PollStats, ShmPort};

/// A rig name no other test (in this or another test binary) uses.
pub fn unique_rig(tag: &str) -> String {
    static N: AtomicUsize = AtomicUsize::new(0);
    format!(
        "t-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

pub fn peer(mode: &str, args: &[String]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_actemu-shm-peer"));
    c.arg(mode).args(args);
    c
}

pub fn kv(k: &str, v: impl std::fmt::Display) -> String {
    format!("{k}={v}")
}

/// Starts a peer with piped stdout/stderr.
pub fn spawn_peer(mode: &str, args: &[String]) -> Child {
    peer(mode, args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start actemu-shm-peer")
}

/// Runs a peer to completion.
pub fn run_peer(mode: &str, args: &[String]) -> Output {
    peer(mode, args).output().expect("run actemu-shm-peer")
}

/// Reads one stdout line of `child` and checks it is `want`.
pub fn expect_line(child: &mut Child, want: &str) -> BufReader<std::process::ChildStdout> {
    let mut r = BufReader::new(child.stdout.take().expect("piped stdout"));
    let mut line = String::new();
    r.read_line(&mut line).expect("read peer stdout");
    assert_eq!(line.trim(), want, "peer printed {line:?}");
    r
}

/// What the stand-in tick loop saw, in arrival order.
#[derive(Debug, Default)]
pub struct Seen {
    /// (channel, value, seq) per command input.
    pub commands: Vec<(usize, f64, u64)>,
    /// (channel, value, seq) per load-torque input.
    pub load_torques: Vec<(usize, f64, u64)>,
    pub totals: PollStats,
    pub ticks: u64,
}

/// A stand-in for the emulator's tick: poll, sample-and-hold, publish a
/// state with `delta = tick·1e-3 + ch` and `t_s = tick·1e-3`, sleep 100 µs.
/// Runs until `done(&seen, child_exited)` says so; panics after 60 s (a hang
/// guard, not a timing assertion).
pub fn drive(
    port: &mut ShmPort,
    child: Option<&mut Child>,
    mut done: impl FnMut(&Seen, bool) -> bool,
) -> Seen {
    let n = port.n_channels();
    let mut ch = vec![ChannelStatus::default(); n];
    let mut seen = Seen::default();
    let start = Instant::now();
    let mut child = child;
    loop {
        let st = port.poll(|input| match input {
            Input::Command {
                channel,
                value,
                seq,
                ..
            } => {
                seen.commands.push((channel, value, seq));
                ch[channel].cmd_applied = value;
                ch[channel].last_seq = seq;
            }
            Input::LoadTorque {
                channel,
                value,
                seq,
                ..
            } => {
                seen.load_torques.push((channel, value, seq));
                ch[channel].load_torque = value;
            }
        });
        let t = &mut seen.totals;
        t.commands += st.commands;
        t.load_torques += st.load_torques;
        t.rejected_channel_count += st.rejected_channel_count;
        t.rejected_mask += st.rejected_mask;
        t.receive_errors += st.receive_errors;
        let tick = seen.ticks;
        for (i, c) in ch.iter_mut().enumerate() {
            c.delta = tick as f64 * 1e-3 + i as f64;
        }
        port.publish_state(tick, tick as f64 * 1e-3, &ch)
            .expect("publish_state");
        seen.ticks += 1;
        let exited = match child.as_mut() {
            Some(c) => c.try_wait().expect("try_wait").is_some(),
            None => false,
        };
        if done(&seen, exited) {
            return seen;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "hang guard: peer still running after 60 s; seen so far: {} commands",
            seen.commands.len()
        );
        std::thread::sleep(Duration::from_micros(100));
    }
}
