//! Sustained recording benchmark: 64 channels at 10 kHz, in lockstep (the
//! writer driven between steps, as `actemu sim` does) and in real time (the
//! executive on its deadline loop, the recorder thread polling the ring),
//! for zstd (levels 3 and 1, the default), lz4 and none. Prints a table:
//! ticks, drops, overruns, writer CPU share (writer CPU time,
//! CLOCK_THREAD_CPUTIME_ID, per second of simulated time: the share of one
//! core the recorder needs at the rated load), bytes per tick per channel,
//! the recorder's switches to LZ4 chunks under backlog, wall time.
//!
//! `cargo bench -p actemu-mcap --bench record` runs 3 s per case;
//! `ACTEMU_BENCH_SECS=30` runs the full 30 s; `ACTEMU_BENCH_ONLY=rt` or
//! `=lockstep` runs one mode; `ACTEMU_BENCH_CASES=zstd-1,lz4-0` some
//! codec-level cases (`zstd-0` = level 3); `ACTEMU_BENCH_CHUNK=BYTES` another
//! chunk size (default 1 MiB); `ACTEMU_BENCH_KEEP=1` keeps the logs.
//!
//! Real time, on a machine with 2 or more CPUs: the recorder thread is
//! pinned to CPU 0 and the real-time thread to CPU 1 with SCHED_FIFO 80
//! (refused settings are printed and the run goes on), so the writer's
//! compression bursts never take the tick's core. `ACTEMU_BENCH_PIN=0`
//! runs unpinned at normal priority (the earlier runs in `runs/`).

use actemu_core::testing::random_model;
use actemu_core::{
    ActuatorDescription, ChannelConfig, ChannelInput, Executive, InputFrame, RigDescription,
    Sample, SchedConfig, TickHook, output_ring,
};
use actemu_mcap::{
    LogCompression, LogConfig, LogWriter, Recorder, ring_capacity_ticks, thread_cpu_ns,
};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

const N: usize = 64;
const RATE_HZ: f64 = 10_000.0;

fn rig(dt: f64) -> RigDescription {
    let mut r = RigDescription::new("bench", dt, 1).time_origin_ns(0);
    for i in 0..N {
        let cfg = ChannelConfig {
            name: format!("ch{i:02}"),
            ..Default::default()
        };
        r = r.actuator(ActuatorDescription::new(
            &cfg,
            &random_model(6, dt, i as u64),
        ));
    }
    r
}

/// `ACTEMU_BENCH_CHUNK`, else the default chunk size.
fn chunk_size_bytes() -> u64 {
    std::env::var("ACTEMU_BENCH_CHUNK")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(LogConfig::default().chunk_size_bytes)
}

/// The inputs of tick `k`, the same in both modes.
fn input(k: u64, i: usize) -> ChannelInput {
    let v = 0.1 * ((k as f64) * 1e-3 + i as f64).sin();
    ChannelInput {
        cmd: Sample {
            value: v,
            seq: k + 1,
            stamp_ns: k * 100_000,
        },
        load: Sample {
            value: 2.0 * v,
            seq: k + 1,
            stamp_ns: k * 100_000,
        },
    }
}

/// Feeds [`input`] inside the real-time tick (wait-free, no allocation).
struct Feed;

impl TickHook for Feed {
    fn sample(&mut self, tick: u64, inputs: &mut InputFrame) {
        for (i, x) in inputs.channels_mut().iter_mut().enumerate() {
            *x = input(tick, i);
        }
    }
}

struct Row {
    mode: &'static str,
    comp: String,
    ticks: u64,
    drops: u64,
    overruns: u64,
    cpu_share: f64,
    bytes_per_tick_ch: f64,
    /// Switches to LZ4 chunks under backlog and back (`compression` events).
    fallbacks: u64,
    wall_s: f64,
}

/// The `compression` events of the log at `path` (the recorder's switches
/// to LZ4 chunks and back), then removes the log unless `ACTEMU_BENCH_KEEP`.
fn fallbacks_and_remove(path: &std::path::Path) -> u64 {
    let n = actemu_mcap::log_info(path)
        .map(|i| i.events.get("compression").copied().unwrap_or(0))
        .unwrap_or(0);
    if std::env::var_os("ACTEMU_BENCH_KEEP").is_none() {
        let _ = std::fs::remove_file(path);
    }
    n
}

fn lockstep(comp: LogCompression, level: u32, secs: f64, dir: &std::path::Path) -> Row {
    let dt = 1.0 / RATE_HZ;
    let rec = rig(dt);
    let path = dir.join(format!("lockstep-{}-{level}.mcap", comp.as_str()));
    let cfg = LogConfig {
        compression: comp,
        compression_level: level,
        chunk_size_bytes: chunk_size_bytes(),
        ..Default::default()
    };
    let (sink, mut rx) = output_ring(1024, N, 1);
    let mut sim = Executive::new(rec.build_rig().unwrap(), SchedConfig::new(rec.period_ns()))
        .output(sink)
        .into_lockstep();
    let mut log = LogWriter::create(&path, &cfg, &rec).unwrap();
    let ticks = (secs * RATE_HZ) as u64;
    let mut inputs = vec![ChannelInput::default(); N];
    let mut cpu = 0u64;
    let t0 = Instant::now();
    for k in 0..ticks {
        for (i, x) in inputs.iter_mut().enumerate() {
            let v = 0.1 * ((k as f64) * 1e-3 + i as f64).sin();
            x.cmd = Sample {
                value: v,
                seq: k + 1,
                stamp_ns: k * 100_000,
            };
            x.load = Sample {
                value: 2.0 * v,
                seq: k + 1,
                stamp_ns: k * 100_000,
            };
        }
        sim.step_with(&inputs);
        if k % 256 == 255 {
            let c0 = thread_cpu_ns();
            log.drain(&mut rx, None).unwrap();
            cpu += thread_cpu_ns() - c0;
        }
    }
    let c0 = thread_cpu_ns();
    log.drain(&mut rx, None).unwrap();
    let s = log.finish().unwrap();
    cpu += thread_cpu_ns() - c0;
    let wall_s = t0.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).unwrap().len();
    let fallbacks = fallbacks_and_remove(&path);
    Row {
        mode: "lockstep",
        comp: label(comp, level),
        ticks: s.ticks,
        drops: rx.dropped_ticks(),
        overruns: 0,
        // Writer CPU needed per second of simulated time at 10 kHz.
        cpu_share: cpu as f64 / 1e9 / (s.ticks as f64 * dt),
        bytes_per_tick_ch: bytes as f64 / s.ticks as f64 / N as f64,
        fallbacks,
        wall_s,
    }
}

fn real_time(comp: LogCompression, level: u32, secs: f64, dir: &std::path::Path) -> Row {
    let dt = 1.0 / RATE_HZ;
    let rec = rig(dt);
    let path = dir.join(format!("rt-{}-{level}.mcap", comp.as_str()));
    let cfg = LogConfig {
        compression: comp,
        compression_level: level,
        chunk_size_bytes: chunk_size_bytes(),
        ..Default::default()
    };
    let (sink, rx) = output_ring(ring_capacity_ticks(RATE_HZ, N), N, 1);
    let pin = std::env::var("ACTEMU_BENCH_PIN").as_deref() != Ok("0")
        && std::thread::available_parallelism().is_ok_and(|n| n.get() >= 2);
    // The recorder thread inherits this thread's affinity when spawned.
    let all = if pin {
        Some(set_affinity(Some(0)))
    } else {
        None
    };
    let recorder = Recorder::spawn(&cfg, &path, &rec, rx, None).unwrap();
    if let Some(all) = all {
        restore_affinity(&all);
    }
    let ticks = (secs * RATE_HZ) as u64;
    let stop = Arc::new(AtomicBool::new(false));
    let mut sched = SchedConfig::new(rec.period_ns());
    if pin {
        sched.cpu = Some(1);
        sched.priority = Some(80);
    }
    let t0 = Instant::now();
    let report = Executive::new(rec.build_rig().unwrap(), sched)
        .output(sink)
        .hook(|| Box::new(Feed) as Box<dyn TickHook>)
        .max_ticks(ticks)
        .spawn(stop)
        .unwrap()
        .join()
        .unwrap()
        .unwrap();
    for w in &report.warnings {
        eprintln!("setup warning: {w}");
    }
    let overruns = report.overruns;
    drop(report);
    let s = recorder.finish().unwrap();
    let wall_s = t0.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path).unwrap().len();
    let fallbacks = fallbacks_and_remove(&path);
    Row {
        mode: "real time",
        comp: label(comp, level),
        ticks: s.ticks + s.dropped_ticks,
        drops: s.dropped_ticks,
        overruns,
        // Writer CPU per second of simulated time (= share of one core at
        // the rated load; the same measure as in lockstep).
        cpu_share: s.writer_cpu_ns as f64 / 1e9 / (s.ticks as f64 * dt),
        bytes_per_tick_ch: bytes as f64 / s.ticks.max(1) as f64 / N as f64,
        fallbacks,
        wall_s,
    }
}

/// Pins the calling thread to `cpu`; returns the previous mask.
fn set_affinity(cpu: Option<usize>) -> libc::cpu_set_t {
    // SAFETY: plain syscalls on the calling thread with a zeroed, valid set.
    unsafe {
        let mut old: libc::cpu_set_t = core::mem::zeroed();
        libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut old);
        if let Some(c) = cpu {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            libc::CPU_SET(c, &mut set);
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set);
        }
        old
    }
}

fn restore_affinity(set: &libc::cpu_set_t) {
    // SAFETY: as above.
    unsafe {
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), set);
    }
}

fn label(comp: LogCompression, level: u32) -> String {
    let d = LogConfig::default();
    let mut s = match (comp, level) {
        (LogCompression::Zstd, 0) => "zstd level 3".to_string(),
        (c, 0) => c.as_str().into(),
        (c, l) => format!("{} level {l}", c.as_str()),
    };
    if (comp, level) == (d.compression, d.compression_level) {
        s.push_str(" (default)");
    }
    s
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let secs: f64 = std::env::var("ACTEMU_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0);
    let dir = std::env::temp_dir().join(format!("actemu-mcap-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rows = Vec::new();
    for (comp, level) in [
        (LogCompression::Zstd, 0),
        (LogCompression::Zstd, 1),
        (LogCompression::Lz4, 0),
        (LogCompression::None, 0),
    ] {
        let only = std::env::var("ACTEMU_BENCH_ONLY").unwrap_or_default();
        if let Ok(c) = std::env::var("ACTEMU_BENCH_CASES")
            && !c
                .split(',')
                .any(|c| c == format!("{}-{level}", comp.as_str()))
        {
            continue;
        }
        if only != "rt" {
            rows.push(lockstep(comp, level, secs, &dir));
        }
        if only != "lockstep" {
            rows.push(real_time(comp, level, secs, &dir));
        }
    }
    if std::env::var_os("ACTEMU_BENCH_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    } else {
        eprintln!("logs kept in {}", dir.display());
    }
    println!(
        "{N} channels at {RATE_HZ} Hz, {secs} s per case (ring {} ticks of {} records of {} B)",
        ring_capacity_ticks(RATE_HZ, N),
        N + 1,
        actemu_mcap::RING_RECORD_BYTES
    );
    println!(
        "| mode | compression | ticks | drops | overruns | writer CPU share | bytes/tick/channel | lz4 switches | wall s |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        println!(
            "| {} | {} | {} | {} | {} | {:.1} % | {:.1} | {} | {:.2} |",
            r.mode,
            r.comp,
            r.ticks,
            r.drops,
            r.overruns,
            100.0 * r.cpu_share,
            r.bytes_per_tick_ch,
            r.fallbacks,
            r.wall_s
        );
    }
}
