//! CAN latency and CPU bench (a harness printing a table, not criterion):
//! command frame → state frame latency through the port at 1 kHz, beside a
//! raw SocketCAN ping-pong measured in the same run, and the emulator's CPU
//! per tick for 8, 16 and 32 actuators. Runs on vcan natively, or re-runs
//! itself inside the vcan micro-VM (tools/vcan-vm), or says why it cannot.
//!
//! `cargo bench -p actemu-can --bench can_latency [-- SAMPLES]`

#[path = "../tests/common/mod.rs"]
mod common;

use actemu_core::{ChannelConfig, clock};
use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdSocket, EmbeddedFrame, Socket, SocketOptions, StandardId,
};
use std::time::Duration;

fn pct(v: &mut [u64]) -> (f64, f64, f64) {
    v.sort_unstable();
    let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize] as f64 / 1e3;
    (q(0.5), q(0.99), q(1.0))
}

fn raw_ping_pong(samples: usize) -> Vec<u64> {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s2 = stop.clone();
    let echo = std::thread::spawn(move || {
        let s = CanFdSocket::open("vcan0").unwrap();
        s.set_filters(&[socketcan::CanFilter::new(0x7A0, 0x7FF)])
            .unwrap();
        s.set_read_timeout(Duration::from_millis(100)).unwrap();
        common::set_fifo(40);
        while !s2.load(std::sync::atomic::Ordering::Relaxed) {
            if let Ok(CanAnyFrame::Normal(f)) = s.read_frame() {
                let r = CanDataFrame::new(StandardId::new(0x7A1).unwrap(), f.data()).unwrap();
                let _ = s.write_frame(&r);
            }
        }
    });
    let s = CanFdSocket::open("vcan0").unwrap();
    s.set_filters(&[socketcan::CanFilter::new(0x7A1, 0x7FF)])
        .unwrap();
    s.set_read_timeout(Duration::from_millis(500)).unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let mut out = Vec::with_capacity(samples);
    let mut next = clock::now_ns();
    for i in 0..samples + 50 {
        next += 1_000_000;
        clock::sleep_until_ns(next);
        let f = CanDataFrame::new(StandardId::new(0x7A0).unwrap(), &[i as u8; 3]).unwrap();
        let t = clock::now_ns();
        s.write_frame(&f).unwrap();
        if s.read_frame().is_ok() && i >= 50 {
            out.push(clock::now_ns() - t);
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    echo.join().unwrap();
    out
}

fn port_latency(samples: usize) -> Vec<u64> {
    let cfg = actemu_can::CanConfig::default();
    let run = common::start(
        &cfg,
        1,
        1e-3,
        ChannelConfig::default(),
        samples * 3 + 5000,
        Some(50),
    );
    let s = CanFdSocket::open("vcan0").unwrap();
    s.set_filters(&[socketcan::CanFilter::new(0x300, 0x7FF)])
        .unwrap();
    s.set_read_timeout(Duration::from_millis(500)).unwrap();
    let mut out = Vec::with_capacity(samples);
    let mut next = clock::now_ns();
    for j in 0..samples + 50 {
        next += 1_000_000;
        clock::sleep_until_ns(next);
        let c = (j % 16) as u8;
        let raw = ((j % 100) as i16 * 10).to_le_bytes();
        let f = CanDataFrame::new(StandardId::new(0x100).unwrap(), &[raw[0], raw[1], c]).unwrap();
        let t = clock::now_ns();
        s.write_frame(&f).unwrap();
        // The first state frame that echoes this command.
        loop {
            match s.read_frame() {
                Ok(CanAnyFrame::Normal(st)) if st.data()[7] == c => {
                    if j >= 50 {
                        out.push(clock::now_ns() - t);
                    }
                    break;
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    let _ = run.finish(0.0);
    out
}

fn cpu_per_tick(n: usize, seconds: f64) -> (f64, u64, u64) {
    let cfg = actemu_can::CanConfig::default();
    let ticks = (seconds * 1000.0) as usize;
    let run = common::start(
        &cfg,
        n,
        1e-3,
        ChannelConfig::default(),
        ticks + 2000,
        Some(50),
    );
    let cpu0 = common::process_cpu_s();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let f = run.finish(cpu0);
    (
        f.cpu_s / f.report.ticks as f64 * 1e6,
        f.report.ticks,
        f.report.skipped_periods,
    )
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let samples: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(1000);
    match actemu_vcan::VcanEnv::current() {
        actemu_vcan::VcanEnv::Native | actemu_vcan::VcanEnv::InVm => {}
        actemu_vcan::VcanEnv::Vm { runner } => {
            let st = std::process::Command::new(runner)
                .arg(std::env::current_exe().unwrap())
                .arg(samples.to_string())
                .status()
                .unwrap();
            std::process::exit(st.code().unwrap_or(1));
        }
        actemu_vcan::VcanEnv::Unavailable { reason } => {
            eprintln!("SKIPPED (no vcan): can_latency bench: {reason}");
            return;
        }
    }
    actemu_vcan::ensure_vcan(&actemu_vcan::VCAN_IFACES).unwrap();
    let place =
        std::env::var("VCAN_VM_GUEST").map_or("native".to_string(), |g| format!("vcan VM ({g})"));
    println!("can_latency bench on {place}, {samples} samples at 1 kHz\n");
    println!("| path | p50 us | p99 us | max us |\n|---|---|---|---|");
    common::set_fifo(45);
    let (a, b, c) = pct(&mut raw_ping_pong(samples));
    println!("| raw SocketCAN ping-pong (round trip, 2 threads) | {a:.0} | {b:.0} | {c:.0} |");
    let (a, b, c) = pct(&mut port_latency(samples));
    println!("| command frame → echoing state frame through actemu | {a:.0} | {b:.0} | {c:.0} |");
    println!(
        "\n| actuators | emulator CPU per tick us | % of one core | ticks | skipped periods |\n|---|---|---|---|---|"
    );
    for n in [8, 16, 32] {
        let (us, ticks, skipped) = cpu_per_tick(n, 2.0);
        println!("| {n} | {us:.0} | {:.1} | {ticks} | {skipped} |", us / 10.0);
    }
}
