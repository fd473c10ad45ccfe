//! The CAN timing budget measured natively, over the frame link's
//! `SOCK_SEQPACKET` stand-in (`interface = "unix:<path>"`, see
//! `actemu_can::link`): the same port code as on SocketCAN, the same
//! per-frame syscalls, on a kernel without CAN. A peer process (this bench
//! re-executed) sends commands for every actuator at the rig rate (1 kHz)
//! and reads every frame back; the emulator (rig + port) runs in this
//! process. Printed: emulator CPU per tick, skipped periods, command →
//! echoing state frame latency (the DBC protocol's state frames echo the
//! command counter; DroneCAN's actuator.Status carries no echo, so only its
//! CPU and skipped periods are measured), beside the raw stand-in round
//! trip measured in the same run. The whole bench is pinned to CPUs 0–1.
//!
//! `cargo bench -p actemu-can --bench native_budget [-- SECONDS_PER_CASE]`;
//! with `ACTEMU_BENCH_LINK=vcan` the same bench runs on vcan0 (natively where
//! the kernel has CAN, else in the vcan micro-VM), the peer on a raw CAN
//! socket instead of the stand-in's connection.

#[path = "../tests/common/mod.rs"]
mod common;

use actemu_can::dronecan::dsdl::{self, ActuatorCommand};
use actemu_can::dronecan::transport::{CanId, Frame8, TransferKind, split_transfer};
use actemu_can::{CanConfig, CanMode};
use actemu_core::{ChannelConfig, clock};
use common::standin::{accept, link_connect, listen, read_frame, write_frame, zero};
use std::os::fd::{AsRawFd, OwnedFd, RawFd};

const PEER_ENV: &str = "ACTEMU_NATIVE_PEER";
/// `unix` (default): the stand-in; `vcan`: vcan0, natively where the
/// kernel has it, else in the vcan micro-VM.
const LINK_ENV: &str = "ACTEMU_BENCH_LINK";

fn set_receive_timeout(fd: &OwnedFd, us: i64) {
    let tv = libc::timeval {
        tv_sec: us / 1_000_000,
        tv_usec: us % 1_000_000,
    };
    // SAFETY: SO_RCVTIMEO on our own socket with a timeval.
    unsafe {
        libc::setsockopt(
            fd.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVTIMEO,
            (&tv as *const libc::timeval).cast(),
            std::mem::size_of::<libc::timeval>() as libc::socklen_t,
        );
    }
}

fn on_vcan() -> bool {
    std::env::var(LINK_ENV).is_ok_and(|v| v == "vcan")
}

/// A raw CAN socket on vcan0 (FD frames on) passing `ids` (all if empty),
/// as the peer's end of the link.
fn vcan_socket(ids: &[u32]) -> OwnedFd {
    use socketcan::{Socket, SocketOptions};
    let s = socketcan::CanFdSocket::open("vcan0").expect("vcan0");
    if !ids.is_empty() {
        let f: Vec<_> = ids
            .iter()
            .map(|&id| socketcan::CanFilter::new(id, 0x7FF))
            .collect();
        s.set_filters(&f).unwrap();
    }
    // SAFETY: into_raw_fd hands over the open descriptor.
    unsafe { std::os::fd::FromRawFd::from_raw_fd(std::os::fd::IntoRawFd::into_raw_fd(s)) }
}
const DT_NS: u64 = 1_000_000;

#[derive(Clone, Copy, PartialEq)]
enum Proto {
    Dbc,
    DbcFd,
    DroneCan,
}

impl Proto {
    fn name(self) -> &'static str {
        match self {
            Proto::Dbc => "dbc",
            Proto::DbcFd => "dbc-fd",
            Proto::DroneCan => "dronecan",
        }
    }

    fn from(s: &str) -> Proto {
        match s {
            "dbc" => Proto::Dbc,
            "dbc-fd" => Proto::DbcFd,
            "dronecan" => Proto::DroneCan,
            _ => panic!("proto {s}"),
        }
    }
}

/// Waits until `fd` is readable or `deadline_ns` passes.
fn poll_until(fd: &OwnedFd, deadline_ns: u64) -> bool {
    let now = clock::now_ns();
    if now >= deadline_ns {
        return false;
    }
    let mut p = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ms = (deadline_ns - now).div_ceil(1_000_000) as libc::c_int;
    // SAFETY: one valid pollfd.
    unsafe { libc::poll(&mut p, 1, ms) > 0 }
}

fn pct(v: &mut [u64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    v.sort_unstable();
    let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize] as f64 / 1e3;
    (q(0.5), q(0.99), q(1.0))
}

fn kv<'a>(spec: &'a str, key: &str) -> &'a str {
    spec.split(' ')
        .find_map(|p| p.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("{key} in {spec}"))
}

/// The peer process: accepts the emulator's connection on the inherited
/// listener and plays the flight computer for `ticks` periods.
fn peer_main(spec: &str) {
    common::set_fifo(45);
    let listener: RawFd = kv(spec, "fd").parse().unwrap();
    let n: usize = kv(spec, "n").parse().unwrap();
    let ticks: u64 = kv(spec, "ticks").parse().unwrap();
    let raw = kv(spec, "mode") == "raw";
    let conn = match (on_vcan(), raw) {
        (false, _) => accept(listener),
        (true, true) => {
            // No accept to wait for on a bus: a frame sent before the echo
            // thread listens is lost, and costs one sample.
            let fd = vcan_socket(&[0x7A1]);
            set_receive_timeout(&fd, 100_000);
            fd
        }
        (true, false) => vcan_socket(&[]),
    };
    if raw {
        // Round trips of one classic frame, echoed by the parent.
        let mut lat = Vec::with_capacity(ticks as usize);
        let mut f = zero();
        f.can_id = 0x7A0;
        f.len = 3;
        let mut next = clock::now_ns();
        for k in 0..ticks + 50 {
            next += DT_NS;
            clock::sleep_until_ns(next);
            let t = clock::now_ns();
            f.can_id = 0x7A0;
            assert!(write_frame(&conn, &f, libc::CAN_MTU));
            if read_frame(&conn, &mut f, 0) > 0 && k >= 50 {
                lat.push(clock::now_ns() - t);
            }
        }
        let (a, b, c) = pct(&mut lat);
        println!("p50={a} p99={b} max={c} samples={}", lat.len());
        return;
    }
    let proto = Proto::from(kv(spec, "mode"));
    // SAFETY: fcntl on our own descriptor.
    unsafe { libc::fcntl(conn.as_raw_fd(), libc::F_SETFL, libc::O_NONBLOCK) };
    let mut frames: Vec<libc::canfd_frame> = Vec::with_capacity(64);
    let mut sent_at = [0u64; 16];
    // Per counter value: a command sent and not echoed yet.
    let mut open = [false; 16];
    let (mut lat, mut frames_rx, mut send_fail, mut unanswered) = (Vec::new(), 0u64, 0u64, 0u64);
    let mut tid = 0u8;
    let mut next = clock::now_ns() + 20 * DT_NS;
    let mut buf = zero();
    for k in 0..ticks {
        clock::sleep_until_ns(next);
        next += DT_NS;
        frames.clear();
        let c = (k % 16) as u8;
        match proto {
            Proto::Dbc | Proto::DbcFd => {
                for i in 0..n {
                    let mut f = zero();
                    f.can_id = 0x100 + i as u32;
                    f.len = 3;
                    let raw = (((k / 100) % 10) as i16 * 100 + i as i16).to_le_bytes();
                    f.data[..3].copy_from_slice(&[raw[0], raw[1], c]);
                    frames.push(f);
                }
            }
            Proto::DroneCan => {
                let id = CanId {
                    priority: 16,
                    kind: TransferKind::Message,
                    data_type_id: 1010,
                    source: 10,
                    dest: 0,
                };
                for chunk in (0..n).collect::<Vec<_>>().chunks(dsdl::MAX_COMMANDS) {
                    let cmds: Vec<ActuatorCommand> = chunk
                        .iter()
                        .map(|&i| ActuatorCommand {
                            actuator_id: i as u8,
                            command_type: dsdl::command_type::POSITION,
                            value: ((k / 100) % 10) as f32 * 0.01,
                        })
                        .collect();
                    let mut p = [0; 60];
                    let len = dsdl::encode_array_command(&cmds, &mut p).unwrap();
                    let mut split = [Frame8::default(); 9];
                    let m =
                        split_transfer(&p[..len], tid, dsdl::ARRAY_COMMAND.crc_seed, &mut split)
                            .unwrap();
                    tid = (tid + 1) & 0x1F;
                    for s in &split[..m] {
                        let mut f = zero();
                        f.can_id = id.raw() | libc::CAN_EFF_FLAG;
                        f.len = s.len;
                        f.data[..8].copy_from_slice(&s.data);
                        frames.push(f);
                    }
                }
            }
        }
        // A counter reused before its echo came: that command was
        // superseded in its tick (or lost).
        if open[c as usize] {
            unanswered += 1;
        }
        let t = clock::now_ns();
        for f in &frames {
            if !write_frame(&conn, f, libc::CAN_MTU) {
                send_fail += 1;
            }
        }
        sent_at[c as usize] = t;
        open[c as usize] = proto != Proto::DroneCan;
        // Read everything until the next period; the state of actuator 0
        // (id 0x300, record 0) echoes the counter of the last command
        // applied in byte 7: the first echo of each counter is its latency
        // (up to 16 periods).
        loop {
            while read_frame(&conn, &mut buf, libc::MSG_DONTWAIT) > 0 {
                frames_rx += 1;
                let echo = (buf.data[7] & 0x0F) as usize;
                if buf.can_id == 0x300 && open[echo] {
                    lat.push(clock::now_ns() - sent_at[echo]);
                    open[echo] = false;
                }
            }
            if !poll_until(&conn, next) {
                break;
            }
        }
    }
    let (a, b, c) = pct(&mut lat);
    println!(
        "p50={a} p99={b} max={c} samples={} frames_rx={frames_rx} send_fail={send_fail} unanswered={unanswered}",
        lat.len()
    );
}

fn spawn_peer(listener: &OwnedFd, mode: &str, n: usize, ticks: u64) -> std::process::Child {
    std::process::Command::new(std::env::current_exe().unwrap())
        .env(
            PEER_ENV,
            format!(
                "mode={mode} n={n} ticks={ticks} fd={}",
                listener.as_raw_fd()
            ),
        )
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

fn peer_output(child: std::process::Child) -> String {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "peer failed");
    String::from_utf8(out.stdout).unwrap()
}

fn num(out: &str, key: &str) -> f64 {
    kv(out.trim(), key).parse().unwrap()
}

fn dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("actemu-native-budget-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The raw round trip on the link: the peer sends a classic frame every
/// period and waits for this process's echo thread to send it back.
fn raw_round_trip(samples: u64) -> (f64, f64, f64) {
    let path = dir().join("raw");
    let listener = listen(&path);
    let child = spawn_peer(&listener, "raw", 1, samples);
    let path2 = path.clone();
    let echo = std::thread::spawn(move || {
        common::set_fifo(40);
        let fd = if on_vcan() {
            // A receive timeout: the thread ends when the peer has.
            let fd = vcan_socket(&[0x7A0]);
            set_receive_timeout(&fd, 1_000_000);
            fd
        } else {
            link_connect(&path2)
        };
        let mut f = zero();
        while read_frame(&fd, &mut f, 0) > 0 {
            f.can_id = 0x7A1;
            write_frame(&fd, &f, libc::CAN_MTU);
        }
    });
    let out = peer_output(child);
    echo.join().unwrap();
    (num(&out, "p50"), num(&out, "p99"), num(&out, "max"))
}

struct Row {
    proto: Proto,
    n: usize,
    cpu_us: f64,
    ticks: u64,
    skipped: u64,
    lat: (f64, f64, f64),
    samples: f64,
    unanswered: f64,
    frames_rx: f64,
    refused: u64,
}

fn run_case(proto: Proto, n: usize, seconds: f64) -> Row {
    let path = dir().join(format!("{}-{n}", proto.name()));
    let listener = listen(&path);
    let ticks = (seconds * 1000.0) as u64;
    let child = spawn_peer(&listener, proto.name(), n, ticks);
    let interface = if on_vcan() {
        "vcan0".to_string()
    } else {
        format!("unix:{}", path.display())
    };
    let record = ticks as usize + 4000;
    let chan = ChannelConfig::default();
    let run = match proto {
        Proto::Dbc | Proto::DbcFd => {
            let cfg = CanConfig {
                interface,
                mode: if proto == Proto::DbcFd {
                    CanMode::Fd
                } else {
                    CanMode::Classic
                },
                ..CanConfig::default()
            };
            common::start(&cfg, n, 1e-3, chan, record, Some(50))
        }
        Proto::DroneCan => {
            let cfg = actemu_can::DroneCanConfig {
                interface,
                status_rate_hz: 1000.0,
                ..Default::default()
            };
            let names = common::names(n);
            let setup = actemu_can::dronecan::NodeSetup {
                actuators: cfg.map_channels(&names, 1000.0).unwrap(),
                name: "bench".into(),
                unique_id: dsdl::unique_id_of("bench"),
                status_every_n_ticks: 1,
                cfg,
            };
            common::start_dronecan(&setup, n, 1e-3, chan, record, Some(50))
        }
    };
    let cpu0 = common::process_cpu_s();
    let out = peer_output(child);
    let f = run.finish(cpu0);
    let refused = match &f.dronecan_stats {
        Some(d) => d.rejected_total() + d.malformed_total(),
        None => f.stats.rejected(),
    };
    Row {
        proto,
        n,
        cpu_us: f.cpu_s / f.report.ticks as f64 * 1e6,
        ticks: f.report.ticks,
        skipped: f.report.skipped_periods,
        lat: (num(&out, "p50"), num(&out, "p99"), num(&out, "max")),
        samples: num(&out, "samples"),
        unanswered: num(&out, "unanswered"),
        frames_rx: num(&out, "frames_rx"),
        refused,
    }
}

/// Pins this process (and so the peers it starts) to CPUs 0 and 1.
fn pin_two_cores() -> usize {
    // SAFETY: cpu_set_t is plain data; CPU_SET on our own set.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(0, &mut set);
        libc::CPU_SET(1, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        let mut got: libc::cpu_set_t = std::mem::zeroed();
        libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut got);
        libc::CPU_COUNT(&got) as usize
    }
}

fn main() {
    if let Ok(spec) = std::env::var(PEER_ENV) {
        peer_main(&spec);
        return;
    }
    let seconds: f64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(5.0);
    let link = if on_vcan() {
        match actemu_vcan::VcanEnv::current() {
            actemu_vcan::VcanEnv::Native | actemu_vcan::VcanEnv::InVm => {}
            actemu_vcan::VcanEnv::Vm { runner } => {
                let st = std::process::Command::new(runner)
                    .arg(std::env::current_exe().unwrap())
                    .arg(seconds.to_string())
                    .status()
                    .unwrap();
                std::process::exit(st.code().unwrap_or(1));
            }
            actemu_vcan::VcanEnv::Unavailable { reason } => {
                eprintln!("SKIPPED (no vcan): native_budget bench on vcan: {reason}");
                return;
            }
        }
        actemu_vcan::ensure_vcan(&actemu_vcan::VCAN_IFACES).unwrap();
        std::env::var("VCAN_VM_GUEST").map_or("vcan0 (native)".to_string(), |g| {
            format!("vcan0 in the vcan VM ({g})")
        })
    } else {
        "the SOCK_SEQPACKET stand-in".to_string()
    };
    let cpus = pin_two_cores();
    println!(
        "native_budget: {link}, 1 kHz, {seconds} s per case, pinned to {cpus} CPUs, loop SCHED_FIFO 50, port 40, peer 45\n"
    );
    let raw = raw_round_trip((seconds * 1000.0) as u64);
    println!("| path | p50 us | p99 us | max us |\n|---|---|---|---|");
    println!(
        "| raw round trip on the link (peer → echo thread → peer) | {:.0} | {:.0} | {:.0} |\n",
        raw.0, raw.1, raw.2
    );
    println!(
        "| protocol | actuators | emulator CPU per tick us | % of one core | ticks | skipped periods | command → echo p50 / p99 / max us | echoed / never echoed | frames to the peer | refused |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let cases = [
        (Proto::Dbc, 8),
        (Proto::Dbc, 16),
        (Proto::Dbc, 32),
        (Proto::DbcFd, 32),
        (Proto::DroneCan, 8),
        (Proto::DroneCan, 16),
        (Proto::DroneCan, 32),
    ];
    for (proto, n) in cases {
        let r = run_case(proto, n, seconds);
        let lat = if r.proto == Proto::DroneCan {
            "n/a (Status has no echo)".to_string()
        } else {
            format!("{:.0} / {:.0} / {:.0}", r.lat.0, r.lat.1, r.lat.2)
        };
        println!(
            "| {} | {} | {:.1} | {:.1} | {} | {} ({:.2} %) | {lat} | {} / {} | {} | {} |",
            r.proto.name(),
            r.n,
            r.cpu_us,
            r.cpu_us / 10.0,
            r.ticks,
            r.skipped,
            100.0 * r.skipped as f64 / r.ticks.max(1) as f64,
            r.samples,
            r.unanswered,
            r.frames_rx,
            r.refused,
        );
    }
    let _ = std::fs::remove_dir_all(dir());
}
