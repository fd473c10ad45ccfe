//! Loop timing of the real-time executive — wake latency p50/p99/p99.9/max
//! and TET — with the full effects chain on every channel, beside
//! `cyclictest` (Debian package rt-tests) run right before and right after
//! with the same period, priority and CPU. Prints a table;
//! `cargo bench --bench loop_timing`.
//!
//! Options: `--secs S` per run (default 10), `--prio P` (default 80; 0 =
//! none), `--cpu C` (default none; the bench's command writer and ring
//! consumer then run on another CPU), `--cases R:N,…` (rate in Hz : channels;
//! default `1000:16,10000:16,10000:64,10000:256`), `--pm-qos` to also run
//! actemu holding `/dev/cpu_dma_latency` at 0 and cyclictest with
//! `--laptop` (without it), so both sides are seen with and without the PM
//! QoS request cyclictest makes by default; `--probe` to also run the
//! executive's bare sleep loop (no work) with the kernel's default 50 µs
//! timer slack and with the 1 ns the executive sets; `--alone` to also run
//! the executive with every channel's plant stepped alone
//! (`RigBuilder::batching(false)`), the baseline of the batched tick. Settings the OS
//! refuses are reported and the run goes on without them.

use actemu_core::testing::{random_model, servo_with_float};
use actemu_core::*;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[path = "common.rs"]
mod common;

fn arg(name: &str) -> Option<String> {
    let a: Vec<String> = std::env::args().collect();
    a.iter()
        .position(|x| x == name)
        .and_then(|i| a.get(i + 1).cloned())
}

/// `n` channels, every one with the full chain; models alternate between
/// the 3-state servo with a float variant and random 4- to 12-state ones.
fn rig(dt: f64, n: usize, batching: bool) -> Rig {
    let mut b = RigBuilder::new(dt).seed(3).batching(batching);
    for i in 0..n {
        let spec = if i % 2 == 0 {
            servo_with_float(dt, 50.0)
        } else {
            random_model(4 + i % 9, dt, i as u64)
        };
        b = b.channel(common::full_chain(i), spec);
    }
    b.build().unwrap()
}

/// Pins the calling helper thread away from the real-time CPU, if one is set.
fn pin_away_from(rt_cpu: Option<usize>) {
    let Some(rt) = rt_cpu else { return };
    let n = std::thread::available_parallelism().map_or(1, |n| n.get());
    if n > 1 {
        let other = if rt == 0 { 1 } else { 0 };
        let _ = apply_thread_setup(&SchedConfig {
            cpu: Some(other),
            ..SchedConfig::new(1)
        });
    }
}

struct Ours {
    report: RunReport,
}

fn ours(
    period_ns: u64,
    n: usize,
    secs: f64,
    prio: Option<i32>,
    cpu: Option<usize>,
    pm_qos: bool,
    batching: bool,
) -> Ours {
    let dt = period_ns as f64 * 1e-9;
    let mut bus = InputBus::new(n);
    let mut w = bus.writer();
    let (sink, mut rx) = output_ring(4096, n, 1);
    let stop = Arc::new(AtomicBool::new(false));
    let ws = stop.clone();
    // A transport-like writer and a consumer draining the ring, as in a rig.
    let writer = std::thread::spawn(move || {
        pin_away_from(cpu);
        let mut k = 0u64;
        while !ws.load(Ordering::Relaxed) {
            for ch in 0..n {
                let _ = w.stage_cmd(ch, 0.2 * ((k as f64) * 0.01 + ch as f64).sin());
            }
            w.publish();
            k += 1;
            std::thread::sleep(std::time::Duration::from_micros(500));
        }
    });
    let cs = stop.clone();
    let consumer = std::thread::spawn(move || {
        pin_away_from(cpu);
        let mut got = 0u64;
        while !cs.load(Ordering::Relaxed) || rx.pop().is_some() {
            while rx.pop().is_some() {
                got += 1;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        got
    });
    let sched = SchedConfig {
        priority: prio,
        cpu,
        mlockall: true,
        cpu_latency_us: pm_qos.then_some(0),
        ..SchedConfig::new(period_ns)
    };
    let ticks = (secs / dt).round() as u64;
    let report = Executive::new(rig(dt, n, batching), sched)
        .inputs(bus.into_sampler())
        .output(sink)
        .max_ticks(ticks)
        .spawn(Arc::new(AtomicBool::new(false)))
        .unwrap()
        .join()
        .unwrap()
        .unwrap();
    stop.store(true, Ordering::Relaxed);
    writer.join().unwrap();
    consumer.join().unwrap();
    Ours { report }
}

/// The executive's sleep and timestamp with no work between wake-ups:
/// separates what the tick's work does to the next wake-up (caches, TLB)
/// from what the platform does. `slack_ns` overrides the 1 ns timer slack
/// the executive sets (the kernel's default is 50 µs; SCHED_FIFO threads
/// ignore it).
fn bare_loop(
    period_ns: u64,
    secs: f64,
    prio: Option<i32>,
    cpu: Option<usize>,
    slack_ns: Option<u64>,
    pm_qos: bool,
) -> Summary {
    let ticks = (secs * 1e9 / period_ns as f64) as u64;
    std::thread::spawn(move || {
        let cfg = SchedConfig {
            priority: prio,
            cpu,
            mlockall: true,
            cpu_latency_us: pm_qos.then_some(0),
            ..SchedConfig::new(period_ns)
        };
        let mut warnings = apply_thread_setup(&cfg);
        let _qos = request_cpu_latency(&cfg, &mut warnings);
        if let Some(ns) = slack_ns {
            // SAFETY: plain prctl on the calling thread.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong) };
        }
        let mut h = Histogram::new();
        let mut deadline = clock::now_ns() + period_ns;
        for _ in 0..ticks {
            clock::sleep_until_ns(deadline);
            let wake = clock::now_ns();
            h.record(wake.saturating_sub(deadline));
            // Missed periods are skipped, as the executive's default
            // overrun policy and cyclictest do: a catch-up loop would
            // count one stall once per period it spans.
            deadline += period_ns;
            while deadline <= wake {
                deadline += period_ns;
            }
        }
        h.summary()
    })
    .join()
    .unwrap()
}

struct Ct {
    p50: u64,
    p99: u64,
    p999: u64,
    max: u64,
}

/// Runs cyclictest for `secs` with one thread at `period_ns`; percentiles
/// from its 1 µs histogram.
fn cyclictest(
    period_ns: u64,
    secs: f64,
    prio: Option<i32>,
    cpu: Option<usize>,
    laptop: bool,
) -> Option<Ct> {
    let interval_us = (period_ns / 1000).max(1);
    let loops = (secs * 1e9 / period_ns as f64) as u64;
    let mut cmd = Command::new("cyclictest");
    cmd.args(["-q", "-m", "-t", "1", "-h", "10000"])
        .arg(format!("-i{interval_us}"))
        .arg(format!("-l{loops}"))
        .arg(format!("-p{}", prio.unwrap_or(0)));
    if let Some(c) = cpu {
        cmd.arg(format!("-a{c}"));
    }
    if laptop {
        // No /dev/cpu_dma_latency request: idle CPUs may sleep as usual.
        cmd.arg("--laptop");
    }
    let out = cmd.output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut hist: Vec<(u64, u64)> = Vec::new();
    let mut max = None;
    let mut overflows = 0u64;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = rest
                .split_whitespace()
                .next()
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
        } else if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max = rest
                .split_whitespace()
                .next()
                .and_then(|v| v.parse::<u64>().ok());
        } else if !line.starts_with('#') {
            let mut it = line.split_whitespace();
            if let (Some(a), Some(b)) = (it.next(), it.next())
                && let (Ok(us), Ok(n)) = (a.parse::<u64>(), b.parse::<u64>())
            {
                hist.push((us, n));
            }
        }
    }
    // Samples beyond the histogram count toward the total (they are above every bucket).
    let total: u64 = hist.iter().map(|h| h.1).sum::<u64>() + overflows;
    if total == 0 {
        eprintln!(
            "cyclictest gave no histogram: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    let q = |p: f64| {
        let rank = (p * total as f64).ceil() as u64;
        let mut seen = 0;
        for &(us, n) in &hist {
            seen += n;
            if seen >= rank {
                return us * 1000;
            }
        }
        hist.last().unwrap().0 * 1000
    };
    Some(Ct {
        p50: q(0.5),
        p99: q(0.99),
        p999: q(0.999),
        max: max.unwrap_or(hist.last().unwrap().0) * 1000,
    })
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

fn main() {
    let secs: f64 = arg("--secs").and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let prio = arg("--prio")
        .and_then(|s| s.parse::<i32>().ok())
        .or(Some(80))
        .filter(|&p| p > 0);
    let cpu = arg("--cpu").and_then(|s| s.parse::<usize>().ok());
    let pm_qos = std::env::args().any(|a| a == "--pm-qos");
    let probe = std::env::args().any(|a| a == "--probe");
    let alone = std::env::args().any(|a| a == "--alone");
    let cases: Vec<(u64, usize)> = arg("--cases")
        .unwrap_or_else(|| "1000:16,10000:16,10000:64,10000:256".into())
        .split(',')
        .filter_map(|c| {
            let (r, n) = c.split_once(':')?;
            Some((r.parse().ok()?, n.parse().ok()?))
        })
        .collect();
    println!(
        "## Loop timing, full effects chain, {secs} s per run, priority {prio:?}, cpu {cpu:?} (µs)\n"
    );
    println!(
        "| run | channels | wake p50 | wake p99 | wake p99.9 | wake max | TET p50 | TET p99 | TET max | TET p99 / period | overruns |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (rate_hz, n) in cases {
        let period = 1_000_000_000 / rate_hz.max(1);
        let rate = if rate_hz >= 1000 {
            format!("{} kHz", rate_hz / 1000)
        } else {
            format!("{rate_hz} Hz")
        };
        let row_ct = |label: &str, c: Option<Ct>| match c {
            Some(c) => println!(
                "| cyclictest {rate} {label} | — | {} | {} | {} | {} | — | — | — | — | — |",
                us(c.p50),
                us(c.p99),
                us(c.p999),
                us(c.max)
            ),
            None => println!("| cyclictest {rate} {label} | not available | | | | | | | | | |"),
        };
        let row_ours = |label: &str, o: Ours| {
            let r = &o.report;
            println!(
                "| actemu {rate}{label} | {n} | {} | {} | {} | {} | {} | {} | {} | {:.1} % | {} |",
                us(r.wake_latency.p50),
                us(r.wake_latency.p99),
                us(r.wake_latency.p999),
                us(r.wake_latency.max),
                us(r.tet.p50),
                us(r.tet.p99),
                us(r.tet.max),
                100.0 * r.tet.p99 as f64 / period as f64,
                r.overruns
            );
            for w in &r.warnings {
                println!("|  warning: {w} | | | | | | | | | | |");
            }
        };
        let row_bare = |label: &str, b: Summary| {
            println!(
                "| bare loop {rate}, {label} | — | {} | {} | {} | {} | — | — | — | — | — |",
                us(b.p50),
                us(b.p99),
                us(b.p999),
                us(b.max)
            )
        };
        row_ct("before", cyclictest(period, secs, prio, cpu, false));
        if probe {
            row_bare(
                "timer slack 50 µs",
                bare_loop(period, secs, prio, cpu, Some(50_000), false),
            );
            row_bare(
                "timer slack 1 ns",
                bare_loop(period, secs, prio, cpu, None, false),
            );
            if pm_qos {
                row_bare(
                    "cpu_latency_us = 0",
                    bare_loop(period, secs, prio, cpu, None, true),
                );
            }
        }
        row_ours("", ours(period, n, secs, prio, cpu, false, true));
        if alone {
            row_ours(
                ", every channel alone",
                ours(period, n, secs, prio, cpu, false, false),
            );
        }
        if pm_qos {
            row_ours(
                ", cpu_latency_us = 0",
                ours(period, n, secs, prio, cpu, true, true),
            );
            row_ct(
                "--laptop (no PM QoS)",
                cyclictest(period, secs, prio, cpu, true),
            );
        }
        row_ct("after", cyclictest(period, secs, prio, cpu, false));
    }
}
