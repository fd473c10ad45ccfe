//! Loop timing of the real-time executive with 16 channels at 1 kHz and
//! 10 kHz — wake latency p50/p99/p99.9/max and TET — beside `cyclictest`
//! (Debian package rt-tests) run right before and right after with the same
//! period and priority. Prints a table; `cargo bench --bench loop_timing`.
//!
//! Options: `--secs S` (default 10), `--prio P` (default 80; 0 = none),
//! `--cpu C` (default none). Settings the OS refuses are reported and the
//! run goes on without them.

use actemu_core::testing::{random_model, servo_with_float};
use actemu_core::*;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

const N: usize = 16;

fn arg(name: &str) -> Option<String> {
    let a: Vec<String> = std::env::args().collect();
    a.iter()
        .position(|x| x == name)
        .and_then(|i| a.get(i + 1).cloned())
}

fn rig(dt: f64) -> Rig {
    let mut b = RigBuilder::new(dt).seed(3);
    for i in 0..N {
        let cfg = ChannelConfig {
            rate_limit: Some(RateLimit {
                up_rad_s: 2.0,
                down_rad_s: 2.0,
            }),
            position_limits: Some(PositionLimits {
                min_rad: -0.3,
                max_rad: 0.3,
            }),
            stops: Some(Stops {
                min_rad: -0.35,
                max_rad: 0.35,
            }),
            delay: TransportDelay {
                ticks: 1,
                max_extra_ticks: 0,
            },
            sensor: Sensor {
                delta: SensorStage {
                    bias: 0.0,
                    noise_std: 1e-4,
                    quantum: 1e-5,
                },
                ..Default::default()
            },
            ..Default::default()
        };
        let spec = if i % 2 == 0 {
            servo_with_float(dt, 50.0)
        } else {
            random_model(4 + i % 9, dt, i as u64)
        };
        b = b.channel(cfg, spec);
    }
    b.build().unwrap()
}

struct Ours {
    report: RunReport,
}

fn ours(period_ns: u64, secs: f64, prio: Option<i32>, cpu: Option<usize>) -> Ours {
    let dt = period_ns as f64 * 1e-9;
    let mut bus = InputBus::new(N);
    let mut w = bus.writer();
    let (sink, mut rx) = output_ring(4096, N, 1);
    let stop = Arc::new(AtomicBool::new(false));
    let ws = stop.clone();
    // A transport-like writer and a consumer draining the ring, as in a rig.
    let writer = std::thread::spawn(move || {
        let mut k = 0u64;
        while !ws.load(Ordering::Relaxed) {
            for ch in 0..N {
                let _ = w.stage_cmd(ch, 0.2 * ((k as f64) * 0.01 + ch as f64).sin());
            }
            w.publish();
            k += 1;
            std::thread::sleep(std::time::Duration::from_micros(500));
        }
    });
    let cs = stop.clone();
    let consumer = std::thread::spawn(move || {
        let mut n = 0u64;
        while !cs.load(Ordering::Relaxed) || rx.pop().is_some() {
            while rx.pop().is_some() {
                n += 1;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        n
    });
    let sched = SchedConfig {
        priority: prio,
        cpu,
        mlockall: true,
        ..SchedConfig::new(period_ns)
    };
    let ticks = (secs / dt).round() as u64;
    let report = Executive::new(rig(dt), sched)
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

struct Ct {
    p50: u64,
    p99: u64,
    p999: u64,
    max: u64,
}

/// Runs cyclictest for `secs` with one thread at `period_ns`; percentiles
/// from its 1 µs histogram.
fn cyclictest(period_ns: u64, secs: f64, prio: Option<i32>, cpu: Option<usize>) -> Option<Ct> {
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
    println!(
        "## Loop timing, {N} channels, {secs} s per run, priority {prio:?}, cpu {cpu:?} (µs)\n"
    );
    println!(
        "| run | wake p50 | wake p99 | wake p99.9 | wake max | TET p50 | TET p99 | TET max | overruns |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (rate, period) in [("1 kHz", 1_000_000u64), ("10 kHz", 100_000)] {
        let row_ct = |label: &str, c: Option<Ct>| match c {
            Some(c) => println!(
                "| cyclictest {rate} {label} | {} | {} | {} | {} | — | — | — | — |",
                us(c.p50),
                us(c.p99),
                us(c.p999),
                us(c.max)
            ),
            None => println!("| cyclictest {rate} {label} | not available | | | | | | | |"),
        };
        row_ct("before", cyclictest(period, secs, prio, cpu));
        let o = ours(period, secs, prio, cpu);
        let r = &o.report;
        println!(
            "| actemu {rate} | {} | {} | {} | {} | {} | {} | {} | {} |",
            us(r.wake_latency.p50),
            us(r.wake_latency.p99),
            us(r.wake_latency.p999),
            us(r.wake_latency.max),
            us(r.tet.p50),
            us(r.tet.p99),
            us(r.tet.max),
            r.overruns
        );
        for w in &r.warnings {
            println!("|  warning: {w} | | | | | | | | |");
        }
        row_ct("after", cyclictest(period, secs, prio, cpu));
    }
}
