//! Raw iceoryx2 ping-pong of the actemu payloads between two processes:
//! this process publishes a `Command` and busy-polls for the `State` that
//! echoes its seq; `actemu-shm-peer pong` (a `ShmPort` in a busy loop)
//! answers at once. Both processes are confined to CPUs 0 and 1 (the
//! affinity is set here and inherited by the child, as `taskset -c 0,1`).
//!
//! `cargo bench -p actemu-shm --bench pingpong`
//!
//! Environment: `ACTEMU_BENCH_SAMPLES` (default 10000),
//! `ACTEMU_BENCH_WARMUP` (1000), `ACTEMU_BENCH_CPUS` (`0,1`). With
//! `ACTEMU_BENCH_RIG=<rig>` and `ACTEMU_BENCH_CHANNELS=<n>` no pong is
//! started and the running rig of that name is measured instead (the
//! emulator's end-to-end latency, same function, same table).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use actemu_shm::{LatencyStats, LogLevel, PingOptions, ShmClient, ping};

fn env_num(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn pin(cpus: &str) {
    // SAFETY: a zeroed cpu_set_t is valid; CPU_SET writes inside it; the
    // call only reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in cpus
            .split(',')
            .filter_map(|c| c.trim().parse::<usize>().ok())
        {
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            eprintln!("warning: sched_setaffinity({cpus}) failed; running unpinned");
        }
    }
}

fn row(name: &str, s: Option<LatencyStats>) {
    match s {
        Some(s) => println!(
            "| {name} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
            s.samples,
            s.min_ns as f64 / 1e3,
            s.p50_ns as f64 / 1e3,
            s.p99_ns as f64 / 1e3,
            s.max_ns as f64 / 1e3
        ),
        None => println!("| {name} | 0 | - | - | - | - |"),
    }
}

fn main() {
    actemu_shm::set_iceoryx2_log_level(LogLevel::Error);
    let cpus = std::env::var("ACTEMU_BENCH_CPUS").unwrap_or_else(|_| "0,1".into());
    pin(&cpus);
    let opts = PingOptions {
        samples: env_num("ACTEMU_BENCH_SAMPLES", 10_000),
        warmup: env_num("ACTEMU_BENCH_WARMUP", 1_000),
        ..PingOptions::default()
    };

    let (rig, n, mut pong, label) = match std::env::var("ACTEMU_BENCH_RIG") {
        Ok(rig) => {
            let n = env_num("ACTEMU_BENCH_CHANNELS", 4);
            (
                rig.clone(),
                n,
                None,
                format!("rig {rig} (running emulator)"),
            )
        }
        Err(_) => {
            let rig = format!("bench-pingpong-{}", std::process::id());
            let n = 4;
            let mut child = Command::new(env!("CARGO_BIN_EXE_actemu-shm-peer"))
                .args(["pong", &format!("rig={rig}"), &format!("channels={n}")])
                .stdout(Stdio::piped())
                .spawn()
                .expect("start actemu-shm-peer pong");
            let mut line = String::new();
            BufReader::new(child.stdout.take().expect("pong stdout"))
                .read_line(&mut line)
                .expect("read pong READY");
            assert_eq!(line.trim(), "READY", "pong did not start");
            (
                rig,
                n,
                Some(child),
                "raw iceoryx2 pong (ShmPort busy poll)".to_string(),
            )
        }
    };

    let result = ShmClient::open_with_timeout(&rig, n, Duration::from_secs(10))
        .map_err(|e| e.to_string())
        .and_then(|mut c| ping(&mut c, &opts).map_err(|e| e.to_string()));
    if let Some(p) = pong.as_mut() {
        let _ = p.kill();
        let _ = p.wait();
    }
    let report = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("pingpong: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "\nactemu-shm ping-pong: {label}, {n} channels, Command 544 B → State 3616 B, \
         busy poll, CPUs {cpus}, {} samples after {} warm-up\n",
        opts.samples, opts.warmup
    );
    println!("| path | samples | min µs | p50 µs | p99 µs | max µs |");
    println!("|---|---|---|---|---|---|");
    row("publish → state received (round trip)", report.round_trip);
    row(
        "publish → state stamped (one way + echo)",
        report.to_state_publish,
    );
    println!("\ntimeouts: {}", report.timeouts);
}
