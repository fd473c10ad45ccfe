//! Latency benchmark of the ROS 2 port (prints a table).
//!
//! `cargo build --release -p actemu-ros2 --bins --examples &&
//!  target/release/examples/ros2_latency [n_messages]`
//!
//! Re-runs itself inside a private loopback-only network namespace, then, in
//! that one namespace:
//! 1. emulator: a 3-actuator rig at 1 kHz in real time (this process) with
//!    the ROS 2 port; the `actemu-ros2-peer bench` process publishes
//!    `~/commands` at 1 kHz and measures publish → the first
//!    `~/dynamic_joint_states` whose `command` interface carries the value;
//! 2. baseline: a raw ros2-client ping-pong of the same messages
//!    (Float64MultiArray of 3 → JointState of 3) between two peer processes.
//!
//! It also reports this process's CPU per thread group during phase 1 (from
//! /proc/self/task/*/stat), i.e. the emulator's cost of the DDS threads.

use actemu_core::testing::servo_with_float;
use actemu_core::{ChannelConfig, Executive, InputBus, RigBuilder, SchedConfig, output_ring};
use actemu_ros2::{Ros2Config, SpawnOptions, netns, spawn};
use std::collections::HashMap;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const DT: f64 = 1e-3;

fn peer_exe() -> std::path::PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent()
        .unwrap()
        .parent()
        .unwrap()
        .join("actemu-ros2-peer")
}

fn thread_cpu() -> HashMap<String, u64> {
    let mut m = HashMap::new();
    for e in std::fs::read_dir("/proc/self/task").unwrap().flatten() {
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // comm is in parentheses and may hold spaces; fields follow ")".
        let (l, r) = (stat.find('(').unwrap(), stat.rfind(')').unwrap());
        let comm = stat[l + 1..r].to_string();
        let f: Vec<&str> = stat[r + 2..].split_whitespace().collect();
        let ticks: u64 = f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap();
        let group = if comm.starts_with("RustDDS") {
            "RustDDS threads".to_string()
        } else if comm.starts_with("tokio") {
            "tokio worker (port + spinner)".to_string()
        } else if comm == "actemu-rt" {
            "actemu-rt (tick)".to_string()
        } else {
            format!("other ({comm})")
        };
        *m.entry(group).or_insert(0) += ticks;
    }
    m
}

fn pct(v: &mut [u64]) -> (f64, f64, f64, usize) {
    v.sort_unstable();
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN, 0);
    }
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    (q(0.5), q(0.99), *v.last().unwrap() as f64 / 1e3, v.len())
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    if std::env::var_os(netns::NETNS_ENV).is_none() {
        let st = netns::netns_command(std::env::current_exe().unwrap())
            .arg(n.to_string())
            .status()
            .unwrap();
        std::process::exit(st.code().unwrap_or(1));
    }
    netns::check_private_netns().unwrap();
    let names: Vec<String> = ["rudder", "elevon_l", "elevon_r"]
        .map(String::from)
        .to_vec();
    let nch = names.len();

    // Phase 1: the emulator.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let mut b = RigBuilder::new(DT);
    for _ in 0..nch {
        b = b.channel(ChannelConfig::default(), servo_with_float(DT, 50.0));
    }
    let rig = b.build().unwrap();
    let mut bus = InputBus::new(nch);
    let (sink, rx) = output_ring(256, nch, 1);
    let cfg = Ros2Config {
        namespace: "/bench".into(),
        node_name: "emu".into(),
        ..Ros2Config::default()
    };
    let port = spawn(
        rt.handle(),
        &cfg,
        &names,
        DT,
        bus.writer(),
        rx,
        SpawnOptions::default(),
    )
    .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let exec = Executive::new(rig, SchedConfig::new(1_000_000))
        .inputs(bus.into_sampler())
        .output(sink)
        .spawn(stop.clone())
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let cpu0 = thread_cpu();
    let t0 = Instant::now();
    let out = Command::new(peer_exe())
        .args([
            "bench",
            "/bench/emu",
            &names.join(","),
            &n.to_string(),
            "1000",
        ])
        .stderr(Stdio::inherit())
        .output()
        .unwrap();
    let wall = t0.elapsed().as_secs_f64();
    let cpu1 = thread_cpu();
    stop.store(true, Ordering::Relaxed);
    let report = exec.join().unwrap().unwrap();
    let stats = port.shutdown();
    rt.shutdown_timeout(Duration::from_secs(1));
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let mut sent: Vec<(u128, u64)> = Vec::new(); // (t_ns, value bits)
    let mut recv: Vec<(u128, f64)> = Vec::new(); // (t_ns, joint-0 command)
    for l in stdout.lines() {
        let w: Vec<&str> = l.split_whitespace().collect();
        match w.first() {
            Some(&"SENT") if w[1] == "bench" => {
                let i: u64 = w[2].parse().unwrap();
                sent.push((w[3].parse().unwrap(), (1e-6 * (i as f64 + 1.0)).to_bits()));
            }
            Some(&"DJS") => {
                let cmd = f64::from_bits(u64::from_str_radix(w[4 + 3], 16).unwrap());
                recv.push((w[3].parse().unwrap(), cmd));
            }
            _ => {}
        }
    }
    let first: HashMap<u64, u128> = recv.iter().rev().map(|(t, c)| (c.to_bits(), *t)).collect();
    let mut emu_lat: Vec<u64> = sent
        .iter()
        .filter_map(|(t, v)| first.get(v).filter(|r| *r >= t).map(|r| (r - t) as u64))
        .collect();

    // Phase 2: raw ros2-client ping-pong, same messages, same namespace.
    let mut pong = Command::new(peer_exe())
        .args(["pong", "/raw"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let ping = Command::new(peer_exe())
        .args(["ping", "/raw", &nch.to_string(), &n.to_string(), "1000"])
        .output()
        .unwrap();
    let _ = pong.kill();
    let _ = pong.wait();
    let mut raw_lat: Vec<u64> = String::from_utf8(ping.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("LAT ").map(|v| v.parse().unwrap()))
        .collect();

    let (e50, e99, emax, en) = pct(&mut emu_lat);
    let (r50, r99, rmax, rn) = pct(&mut raw_lat);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "\n## ROS 2 port latency, 1 kHz, {n} messages, 3 actuators (loadavg {})",
        load.trim()
    );
    println!("| path | p50 µs | p99 µs | max µs | matched |");
    println!("|---|---|---|---|---|");
    println!(
        "| emulator: publish ~/commands → first ~/dynamic_joint_states carrying it | {e50:.0} | {e99:.0} | {emax:.0} | {en}/{n} |"
    );
    println!(
        "| raw ros2-client ping-pong (Float64MultiArray → JointState), round trip | {r50:.0} | {r99:.0} | {rmax:.0} | {rn}/{n} |"
    );
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    println!("\n## emulator process CPU during phase 1 ({wall:.2} s wall)");
    println!("| thread group | CPU % of one core |");
    println!("|---|---|");
    let mut keys: Vec<&String> = cpu1.keys().collect();
    keys.sort();
    for k in keys {
        let d = cpu1[k] - cpu0.get(k).copied().unwrap_or(0);
        println!("| {k} | {:.1} |", d as f64 / hz / wall * 100.0);
    }
    println!(
        "\nrun: {} ticks, {} overruns, wake latency p99 {} µs; port: {stats:?}",
        report.ticks,
        report.overruns,
        report.wake_latency.p99 / 1000
    );
}
