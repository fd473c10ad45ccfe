//! Latency benchmark of the ROS 2 port (prints a table).
//!
//! `cargo build --release -p actemu-ros2 --bins --examples &&
//!  target/release/examples/ros2_latency [n_messages]`
//!
//! `cargo build --release -p actemu -p actemu-ros2 --bins --examples &&
//!  target/release/examples/ros2_latency [n_messages] --actemu target/release/actemu [--rates 1000,10000]`
//! measures a real `actemu run` process instead of the in-process rig: the
//! shipped 4-actuator `shuttle-elevons.toml` at each of the rates (default
//! 1 kHz), one `actemu run` after the other in the same invocation, with
//! `[shm]` off and `[ros2]` at `/bench/emu`, CPU per thread group from
//! /proc/<pid>/task. The goal column compares with the raw one-way latency
//! (half the raw round trip): p50 ≤ ½ tick + 1.1 × raw, p99 ≤ 1 tick + 1.1 × raw.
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
//!
//! `--stamps SECS` (with `--actemu`) adds a stamp run: the 1 kHz rig for
//! SECS s with its default stamps (each state's tick deadline on the wall
//! clock), a listener recording each `~/joint_states`' stamp and its
//! wall-clock arrival; the table gives arrival − stamp per 10 s window
//! (one tick, the sample's hold interval, plus the transport), to show it
//! within a tick + transport and flat over the run.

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

fn thread_cpu(task_dir: &str) -> HashMap<String, u64> {
    let mut m = HashMap::new();
    let Ok(dir) = std::fs::read_dir(task_dir) else {
        return m;
    };
    for e in dir.flatten() {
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
        } else if comm.starts_with("tokio") || comm == "actemu-async" {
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
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(2000);
    if std::env::var_os(netns::NETNS_ENV).is_none() {
        let st = netns::netns_command(std::env::current_exe().unwrap())
            .args(&args)
            .status()
            .unwrap();
        std::process::exit(st.code().unwrap_or(1));
    }
    netns::check_private_netns().unwrap();
    let actemu = args
        .iter()
        .position(|a| a == "--actemu")
        .map(|i| args[i + 1].clone());
    let rates: Vec<f64> = args
        .iter()
        .position(|a| a == "--rates")
        .map_or(vec![1000.0], |i| {
            args[i + 1].split(',').map(|r| r.parse().unwrap()).collect()
        });
    let mut rows = Vec::new();
    let mut cpu_tables = Vec::new();
    let mut nch = 0;
    for &rate in &rates {
        let (names, out, wall, cpu0, cpu1, run_line) = match &actemu {
            None => in_process(n),
            Some(exe) => actemu_run(exe, rate, |names| bench_peer(names, n)),
        };
        nch = names.len();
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
        rows.push((rate, pct(&mut emu_lat)));
        cpu_tables.push((rate, wall, cpu0, cpu1, run_line));
        if actemu.is_none() {
            break;
        }
    }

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

    let (r50, r99, rmax, rn) = pct(&mut raw_lat);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "\n## ROS 2 port latency, {n} messages at 1 kHz, {nch} actuators, {} (loadavg {})",
        if actemu.is_some() {
            "`actemu run` process"
        } else {
            "in-process rig"
        },
        load.trim()
    );
    println!("| path | p50 µs | p99 µs | max µs | matched | goal p50 / p99 µs |");
    println!("|---|---|---|---|---|---|");
    for (rate, (e50, e99, emax, en)) in &rows {
        let tick_us = 1e6 / rate;
        let (g50, g99) = (0.5 * tick_us + 1.1 * r50 / 2.0, tick_us + 1.1 * r99 / 2.0);
        let ok = |v: f64, g: f64| if v <= g { "met" } else { "missed" };
        println!(
            "| {:.0} kHz rig: publish ~/commands → first ~/dynamic_joint_states carrying it | {e50:.0} | {e99:.0} | {emax:.0} | {en}/{n} | {g50:.0} ({}) / {g99:.0} ({}) |",
            rate / 1e3,
            ok(*e50, g50),
            ok(*e99, g99)
        );
    }
    println!(
        "| raw ros2-client ping-pong (Float64MultiArray → JointState), round trip | {r50:.0} | {r99:.0} | {rmax:.0} | {rn}/{n} | |"
    );
    println!(
        "| raw one-way (half the round trip) | {:.0} | {:.0} | | | |",
        r50 / 2.0,
        r99 / 2.0
    );
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    for (rate, wall, cpu0, cpu1, run_line) in cpu_tables {
        println!(
            "\n## emulator process CPU, {:.0} kHz rig ({wall:.2} s wall)",
            rate / 1e3
        );
        println!("| thread group | CPU % of one core |");
        println!("|---|---|");
        let mut keys: Vec<&String> = cpu1.keys().collect();
        keys.sort();
        for k in keys {
            let d = cpu1[k] - cpu0.get(k).copied().unwrap_or(0);
            println!("| {k} | {:.1} |", d as f64 / hz / wall * 100.0);
        }
        println!("\n{run_line}");
    }
    let stamps_secs: Option<u64> = args
        .iter()
        .position(|a| a == "--stamps")
        .map(|i| args[i + 1].parse().unwrap());
    if let (Some(secs), Some(exe)) = (stamps_secs, &actemu) {
        stamp_run(exe, secs);
    }
}

/// The stamp run of `--stamps SECS` (see the module docs).
fn stamp_run(exe: &str, secs: u64) {
    let (_, out, wall, _, _, run_line) = actemu_run(exe, 1000.0, |names| {
        Command::new(peer_exe())
            .args([
                "listen",
                "/bench/emu",
                &names.join(","),
                &((secs + 60) * 1000).to_string(),
                "0",
                &(secs * 1000).to_string(),
            ])
            .output()
            .unwrap()
    });
    assert!(out.status.success());
    // RECV <stamp_ns> <wall-clock arrival ns>
    let recv: Vec<(i64, i64)> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("RECV "))
        .map(|l| {
            let (a, b) = l.split_once(' ').unwrap();
            (a.parse().unwrap(), b.parse().unwrap())
        })
        .collect();
    let Some(&(first, _)) = recv.first() else {
        println!("\n(no state arrived in the stamp run)");
        return;
    };
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "\n## Stamps: arrival − header.stamp of ~/joint_states, 1 kHz rig, {} states over {wall:.1} s (loadavg {})",
        recv.len(),
        load.trim()
    );
    println!("| window (s of stamps) | states | p50 µs | p99 µs | max µs |");
    println!("|---|---:|---:|---:|---:|");
    let window_ns = 10_000_000_000i64;
    let n_windows = (recv.last().unwrap().0 - first) / window_ns + 1;
    for w in 0..n_windows {
        let mut d: Vec<u64> = recv
            .iter()
            .filter(|(st, _)| (st - first) / window_ns == w)
            .map(|(st, at)| (at - st).max(0) as u64)
            .collect();
        if d.is_empty() {
            continue;
        }
        let (p50, p99, max, k) = pct(&mut d);
        println!(
            "| {}–{} | {k} | {p50:.0} | {p99:.0} | {max:.0} |",
            w * 10,
            (w + 1) * 10
        );
    }
    println!("\n{run_line}");
}

type Phase1 = (
    Vec<String>,
    std::process::Output,
    f64,
    HashMap<String, u64>,
    HashMap<String, u64>,
    String,
);

fn bench_peer(names: &[String], n: usize) -> std::process::Output {
    Command::new(peer_exe())
        .args([
            "bench",
            "/bench/emu",
            &names.join(","),
            &n.to_string(),
            "1000",
        ])
        .stderr(Stdio::inherit())
        .output()
        .unwrap()
}

/// Phase 1 against a rig in this process.
fn in_process(n: usize) -> Phase1 {
    let names: Vec<String> = ["rudder", "elevon_l", "elevon_r"]
        .map(String::from)
        .to_vec();
    let nch = names.len();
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
    let (notifier, waiter) = actemu_core::notify::tick_notifier(1).unwrap();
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
        SpawnOptions {
            tick_waiter: Some(waiter),
            ..SpawnOptions::default()
        },
    )
    .unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let exec = Executive::new(rig, SchedConfig::new(1_000_000))
        .inputs(bus.into_sampler())
        .output(sink)
        .notifier(notifier)
        .spawn(stop.clone())
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let cpu0 = thread_cpu("/proc/self/task");
    let t0 = Instant::now();
    let out = bench_peer(&names, n);
    let wall = t0.elapsed().as_secs_f64();
    let cpu1 = thread_cpu("/proc/self/task");
    stop.store(true, Ordering::Relaxed);
    let report = exec.join().unwrap().unwrap();
    let stats = port.shutdown();
    rt.shutdown_timeout(Duration::from_secs(1));
    let line = format!(
        "run: {} ticks, {} overruns, wake latency p99 {} µs; port: {stats:?}",
        report.ticks,
        report.overruns,
        report.wake_latency.p99 / 1000
    );
    (names, out, wall, cpu0, cpu1, line)
}

/// Phase 1 against a real `actemu run` process (`exe`).
fn actemu_run(
    exe: &str,
    rate_hz: f64,
    peer: impl FnOnce(&[String]) -> std::process::Output,
) -> Phase1 {
    use std::io::BufRead;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = std::env::temp_dir().join(format!("actemu-ros2-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::os::unix::fs::symlink(root.join("launch-configs/models"), dir.join("models")).unwrap();
    let text = std::fs::read_to_string(root.join("launch-configs/shuttle-elevons.toml")).unwrap();
    assert!(
        text.contains("rate_hz = 1000\n"),
        "the shipped rig's rate line"
    );
    let text = text
        .replacen("name = \"shuttle-elevons\"", "name = \"bench-ros2\"", 1)
        .replacen("rate_hz = 1000\n", &format!("rate_hz = {rate_hz}\n"), 1)
        + "\n[shm]\nenabled = false\n\n[ros2]\nnamespace = \"/bench\"\nnode_name = \"emu\"\n";
    std::fs::write(dir.join("rig.toml"), text).unwrap();
    let names: Vec<String> = ["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"]
        .map(String::from)
        .to_vec();
    // The run's working directory is the rig's, so the path must not be relative.
    let exe = std::fs::canonicalize(exe).expect("the --actemu binary exists");
    let mut child = Command::new(exe)
        .current_dir(&dir)
        .args(["run", "rig.toml", "--quiet"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let err = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    let mut log = Vec::new();
    loop {
        let l = rx
            .recv_timeout(Duration::from_secs(30))
            .unwrap_or_else(|_| panic!("actemu run did not start: {log:?}"));
        let up = l.contains("ros2: header stamps");
        log.push(l);
        if up {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    let task = format!("/proc/{}/task", child.id());
    let cpu0 = thread_cpu(&task);
    let t0 = Instant::now();
    let out = peer(&names);
    let wall = t0.elapsed().as_secs_f64();
    let cpu1 = thread_cpu(&task);
    // SAFETY: plain syscall on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    child.wait().unwrap();
    while let Ok(l) = rx.recv_timeout(Duration::from_secs(5)) {
        log.push(l);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let keep = |l: &&String| {
        l.contains("actemu run:")
            || l.contains("overruns")
            || l.contains("wake latency")
            || l.contains("ros2: ") && l.contains("accepted")
    };
    let line = log
        .iter()
        .filter(keep)
        .cloned()
        .collect::<Vec<_>>()
        .join("\n");
    (names, out, wall, cpu0, cpu1, line)
}
