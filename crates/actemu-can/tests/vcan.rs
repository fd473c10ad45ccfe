//! The CAN port on real Linux vcan: natively where the host has vcan,
//! inside the vcan micro-VM otherwise (actemu-vcan's `run_can_test`), or
//! skipped loudly. Every test drives a real-time rig (core `Executive`)
//! through the port and talks to it from real second processes: the Rust
//! client (this binary re-executed), can-utils and Python.
#![allow(clippy::needless_range_loop)]

mod common;

use actemu_can::{CanConfig, CounterTracker, WireFlags, decode_state, encode_state, state_values};
use actemu_core::ChannelConfig;
use common::*;

/// Not a test of its own: the body of the Rust client process (see
/// `common::client_main`); a no-op unless `ACTEMU_CAN_CLIENT` is set.
#[test]
fn client_process() {
    if let Ok(spec) = std::env::var(CLIENT_ENV) {
        client_main(&spec);
    }
}

/// Every state frame the client saw must be exactly the encoding of a
/// recorded tick, in increasing tick order per actuator. Returns (frames
/// matched, ticks the client missed — its own receive queue overflowing
/// when the one-CPU guest starves it; the port's own sends are checked
/// with its counters).
fn assert_states_match(cfg: &CanConfig, f: &Finished, log: &ClientLog, n: usize) -> (usize, u64) {
    let encode = |k: usize, ch: usize| {
        let mut b = [0u8; 8];
        encode_state(
            cfg,
            &state_values(cfg, k as u64, &f.ticks[k].status[ch]),
            &mut b,
        );
        b.to_vec()
    };
    let mut next = vec![0usize; n];
    let mut missed = 0u64;
    for (i, (id, data)) in log.states.iter().enumerate() {
        let ch = (id - cfg.state_base_id) as usize;
        assert!(ch < n, "frame {i}: id {id:#x}");
        let from = next[ch];
        let k = (from..f.ticks.len())
            .find(|&k| encode(k, ch) == *data)
            .unwrap_or_else(|| {
                panic!("frame {i} (ch {ch}, {data:02X?}) is no recorded tick after {from}")
            });
        if from > 0 {
            missed += (k - from) as u64;
        }
        next[ch] = k + 1;
    }
    assert!(
        log.states.len() > 10 * n,
        "client saw {} frames",
        log.states.len()
    );
    (log.states.len(), missed / n as u64)
}

/// Checks the command path: every command the client sent was received and
/// staged (none rejected), carries the exact wire value, and was applied
/// at the first tick sampled after the port received it (or superseded by
/// a fresher one before that tick). Returns (applied, superseded, late).
fn assert_commands_applied(f: &Finished, log: &ClientLog, cmd_n: usize) -> (usize, usize, usize) {
    let sent: Vec<usize> = (0..cmd_n)
        .map(|ch| log.commands.iter().filter(|c| c.0 == ch).count())
        .collect();
    for ch in 0..cmd_n {
        assert_eq!(
            f.stats.actuators[ch].commands, sent[ch] as u64,
            "ch {ch}: commands staged"
        );
        assert_eq!(
            f.stats.actuators[ch].rejected.total(),
            0,
            "ch {ch}: rejects"
        );
    }
    let (mut applied, mut superseded, mut late) = (0, 0, 0);
    let max_stamp: Vec<u64> = f
        .ticks
        .iter()
        .map(|t| {
            t.inputs
                .iter()
                .map(|i| i.cmd.stamp_ns.max(i.load.stamp_ns))
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut wall_late: Vec<u64> = Vec::new();
    for ch in 0..cmd_n {
        let mut last_seq = 0u64;
        for (k, t) in f.ticks.iter().enumerate() {
            let s = t.inputs[ch].cmd;
            if s.seq == 0 {
                continue;
            }
            // Batch j is sent with counter j mod 16: seq j + 1.
            let j = s.seq - 1;
            assert_eq!(
                s.value,
                cmd_raw(j, ch) as f64 * 1e-4,
                "tick {k} ch {ch} value"
            );
            assert_eq!(t.status[ch].last_seq, s.seq, "tick {k} ch {ch}: echo");
            assert_eq!(
                CounterTracker::echo_of(4, t.status[ch].last_seq),
                (j % 16) as u8
            );
            if s.seq != last_seq {
                assert!(s.seq > last_seq, "seq goes back at tick {k}");
                superseded += (s.seq - last_seq - 1) as usize;
                applied += 1;
                // Applied at tick k: it must not have been visible for tick
                // k-1. The RX task publishes in arrival (stamp) order, so if
                // tick k-1 already saw any sample stamped after this one, this
                // one was published before that sample: applied late. (An
                // ordering check, immune to the VM being descheduled.)
                if k > 0 && max_stamp[k - 1] > s.stamp_ns {
                    late += 1;
                    eprintln!("late: ch {ch} seq {} first applied at tick {k}", s.seq);
                }
                if k > 0 && f.times[k - 1] > s.stamp_ns {
                    wall_late.push(f.times[k - 1] - s.stamp_ns);
                }
                last_seq = s.seq;
            }
        }
        assert_eq!(
            last_seq as usize, sent[ch],
            "ch {ch}: the last command was applied"
        );
    }
    wall_late.sort_unstable();
    println!(
        "commands stamped before the previous tick's sample hook (wall clock, e.g. the guest \
         descheduled between the two): {} (max {} us)",
        wall_late.len(),
        wall_late.last().copied().unwrap_or(0) / 1000
    );
    (applied, superseded, late)
}

fn run_pingpong(
    cfg: &CanConfig,
    n: usize,
    cmd_n: usize,
    batches: u64,
    flood: Option<&str>,
    priority: Option<i32>,
) -> (Finished, ClientLog) {
    let dt = 1e-3;
    let chan = ChannelConfig::default();
    let record = 60_000;
    let run = start(cfg, n, dt, chan.clone(), record, priority);
    let cpu0 = process_cpu_s();
    let mut flooder = flood.map(|args| {
        std::process::Command::new("cangen")
            .args(args.split_whitespace())
            .spawn()
            .expect("cangen (apt-get install can-utils)")
    });
    let child = run_client(&format!("n={n};cmd_n={cmd_n};batches={batches}"));
    let out = child.wait_with_output().unwrap();
    if let Some(fl) = &mut flooder {
        let _ = fl.kill();
        let _ = fl.wait();
    }
    assert!(out.status.success(), "client failed");
    let log = parse_client(&String::from_utf8_lossy(&out.stdout));
    let f = run.finish(cpu0);
    f.assert_lockstep_equal(n, dt, &chan);
    (f, log)
}

fn print_run(what: &str, f: &Finished, log: &ClientLog) {
    let mut lat = log.latencies_ns.clone();
    lat.sort_unstable();
    let p = |q: f64| {
        lat.get(((lat.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(0) as f64
            / 1e3
    };
    println!(
        "{what}: {} ticks in {:.2} s, overruns {}, skipped {}, wake p50/p99/max {:.0}/{:.0}/{:.0} us, \
         cmd->echo p50/p99/max {:.0}/{:.0}/{:.0} us, cpu {:.3} s ({:.1} us/tick), stats {:?}",
        f.report.ticks,
        f.wall_s,
        f.report.overruns,
        f.report.skipped_periods,
        f.report.wake_latency.p50 as f64 / 1e3,
        f.report.wake_latency.p99 as f64 / 1e3,
        f.report.wake_latency.max as f64 / 1e3,
        p(0.5),
        p(0.99),
        p(1.0),
        f.cpu_s,
        f.cpu_s / f.report.ticks as f64 * 1e6,
        f.stats
    );
}

#[test]
fn rust_client_commands_states_and_echo_match_lockstep() {
    actemu_vcan::run_can_test(
        "rust_client_commands_states_and_echo_match_lockstep",
        || {
            let mut cfg = CanConfig::default();
            if let Ok(p) = std::env::var("ACTEMU_TEST_POLLS") {
                cfg.tx_polls_per_tick = p.parse().unwrap();
            }
            let n = 3;
            let batches = std::env::var("ACTEMU_TEST_BATCHES").map_or(400, |b| b.parse().unwrap());
            let (f, log) = run_pingpong(&cfg, n, n, batches, None, Some(50));
            print_run("pingpong", &f, &log);
            let (frames, missed) = assert_states_match(&cfg, &f, &log, n);
            assert_eq!(
                f.stats.frames_tx,
                f.stats.ticks_published * n as u64,
                "port sent every tick"
            );
            let (applied, superseded, late) = assert_commands_applied(&f, &log, n);
            println!(
                "{frames} state frames matched bit for bit ({missed} ticks missed by the client); {applied} commands applied, {superseded} superseded, {late} late"
            );
            assert_eq!(
                late, 0,
                "commands applied later than the first tick after arrival"
            );
            // Load torques: every 10th batch, all staged.
            assert_eq!(
                f.stats.actuators.iter().map(|a| a.loads).sum::<u64>(),
                log.loads
            );
            assert!(f.ticks.iter().any(|t| t.status[1].load_torque != 0.0));
            assert_eq!(f.stats.tx_nobufs + f.stats.tx_errors + f.stats.rx_errors, 0);
        },
    );
}

#[test]
fn state_frames_flag_values_clamped_on_the_wire() {
    // Pure check, no vcan: a status beyond the δ range shows SATURATED.
    let cfg = CanConfig::default();
    let s = actemu_core::ChannelStatus {
        delta: 4.0,
        ..Default::default()
    };
    let mut b = [0u8; 8];
    encode_state(&cfg, &state_values(&cfg, 0, &s), &mut b);
    let d = decode_state(&cfg, &b).unwrap();
    assert_eq!(d.raw[0], 32767);
    assert!(d.flags.contains(WireFlags::SATURATED));
}
