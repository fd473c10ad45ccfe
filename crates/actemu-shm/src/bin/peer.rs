//! `actemu-shm-peer`: the second real process of the actemu-shm tests and of
//! the ping-pong benchmark. Not an end-user tool.
//!
//! ```text
//! actemu-shm-peer <mode> key=value ...
//!   script   rig= channels= count=        scripted client, checks the echo
//!   open     rig= channels=               try to connect; exit 2 + message if refused
//!   raw-send rig= rig_channels= bad_channels=   wrong-count/mask messages, then seq 99
//!   emulate  rig= channels= [ms=]         a second emulator; exit 3 if refused
//!   hold     rig= channels=               connect, print READY, idle until killed
//!   stream   rig= channels=               connect, send commands until killed
//!   pong     rig= channels=               raw echo server (busy poll) until killed
//!   ping     rig= channels= [samples=] [warmup=]   latency table
//! ```
//! Exit codes: 0 ok, 1 check failed or other error, 2 refused, 3 rig already
//! running, 64 usage.

use std::collections::HashMap;
use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use actemu_shm::{
    ChannelStatus, ClientOpenError, Command, Input, LogLevel, PingOptions, PortOpenError,
    ServiceKind, ShmClient, ShmLimits, ShmPort, channel_mask, service_name,
};
use iceoryx2::prelude::*;

struct Args(HashMap<String, String>);

impl Args {
    fn get(&self, k: &str) -> Result<&str, String> {
        self.0
            .get(k)
            .map(String::as_str)
            .ok_or_else(|| format!("missing {k}="))
    }
    fn num(&self, k: &str) -> Result<usize, String> {
        self.get(k)?.parse().map_err(|e| format!("{k}: {e}"))
    }
    fn num_or(&self, k: &str, d: usize) -> Result<usize, String> {
        if self.0.contains_key(k) {
            self.num(k)
        } else {
            Ok(d)
        }
    }
}

fn main() -> ExitCode {
    actemu_shm::set_iceoryx2_log_level(LogLevel::Error);
    let mut it = std::env::args().skip(1);
    let Some(mode) = it.next() else {
        eprintln!("usage: actemu-shm-peer <mode> key=value ...");
        return ExitCode::from(64);
    };
    let mut map = HashMap::new();
    for a in it {
        match a.split_once('=') {
            Some((k, v)) => {
                map.insert(k.to_string(), v.to_string());
            }
            None => {
                eprintln!("argument {a:?} is not key=value");
                return ExitCode::from(64);
            }
        }
    }
    let args = Args(map);
    let r = match mode.as_str() {
        "script" => script(&args),
        "open" => open(&args),
        "raw-send" => raw_send(&args),
        "emulate" => emulate(&args),
        "hold" => hold(&args),
        "stream" => stream(&args),
        "pong" => pong(&args),
        "ping" => ping(&args),
        m => Err((64, format!("unknown mode {m:?}"))),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err((code, msg)) => {
            eprintln!("actemu-shm-peer {mode}: {msg}");
            ExitCode::from(code)
        }
    }
}

type R = Result<(), (u8, String)>;

fn usage(e: String) -> (u8, String) {
    (64, e)
}

/// How long the peer waits for the rig (to open, to echo): generous, as a
/// hang guard on a busy machine, never a timing assertion.
const PATIENCE: Duration = Duration::from_secs(60);

fn fail(e: impl std::fmt::Display) -> (u8, String) {
    (1, e.to_string())
}

fn connect(args: &Args) -> Result<ShmClient, (u8, String)> {
    let rig = args.get("rig").map_err(usage)?;
    let n = args.num("channels").map_err(usage)?;
    ShmClient::open_with_timeout(rig, n, PATIENCE).map_err(|e| (2, e.to_string()))
}

/// The expected command of message `k` (1-based) for channel `ch`.
fn cmd_value(k: u64, ch: usize) -> f64 {
    k as f64 * 0.01 + ch as f64 * 0.001
}

/// Odd messages command channels 0 and 2 only; even ones all channels.
fn cmd_mask(k: u64, n: usize) -> u64 {
    if k % 2 == 1 {
        0b0101 & channel_mask(n)
    } else {
        channel_mask(n)
    }
}

/// The scripted client of `tests/round_trip.rs`. It sends one load torque,
/// then `count` commands, each after the previous one was echoed, and
/// checks every state it receives against what the test publishes:
/// `delta = tick·1e-3 + ch`, `t_s = tick·1e-3`, the seq echo per channel and
/// zeroed unused capacity.
fn script(args: &Args) -> R {
    let count = args.num("count").map_err(usage)? as u64;
    let mut c = connect(args)?;
    let n = c.n_channels();
    let lt: Vec<f64> = (0..n).map(|ch| 100.0 + ch as f64).collect();
    c.send_load_torque(&lt).map_err(fail)?;
    let mut expect_seq = vec![0u64; n];
    let mut expect_cmd = vec![0.0f64; n];
    let mut states = 0u64;
    let mut last_tick = None;
    for k in 1..=count {
        let mask = cmd_mask(k, n);
        // Channels outside the mask get NaN: the rig must ignore them.
        let values: Vec<f64> = (0..n)
            .map(|ch| {
                if mask >> ch & 1 == 1 {
                    cmd_value(k, ch)
                } else {
                    f64::NAN
                }
            })
            .collect();
        let sent = c.send_command_masked(mask, &values).map_err(fail)?;
        if sent.seq != k {
            return Err(fail(format!("sent seq {} for message {k}", sent.seq)));
        }
        for ch in 0..n {
            if mask >> ch & 1 == 1 {
                expect_seq[ch] = k;
                expect_cmd[ch] = values[ch];
            }
        }
        let start = Instant::now();
        loop {
            let Some(s) = c.receive_state().map_err(fail)? else {
                if start.elapsed() > PATIENCE {
                    return Err(fail(format!(
                        "no echo of command {k} within {} s (seen {states} states; last tick {last_tick:?})",
                        PATIENCE.as_secs()
                    )));
                }
                std::thread::sleep(Duration::from_micros(50));
                continue;
            };
            states += 1;
            if s.n_channels as usize != n {
                return Err(fail(format!("state n_channels {}", s.n_channels)));
            }
            if let Some(t) = last_tick
                && s.tick <= t
            {
                return Err(fail(format!("tick went from {t} to {}", s.tick)));
            }
            last_tick = Some(s.tick);
            if s.t_s != s.tick as f64 * 1e-3 {
                return Err(fail(format!("tick {} has t_s {}", s.tick, s.t_s)));
            }
            for (ch, sc) in s.valid_channels().iter().enumerate() {
                if sc.delta != s.tick as f64 * 1e-3 + ch as f64 {
                    return Err(fail(format!("tick {} ch {ch} delta {}", s.tick, sc.delta)));
                }
                if sc.last_seq > expect_seq[ch] {
                    return Err(fail(format!("ch {ch} echoes seq {} > sent", sc.last_seq)));
                }
            }
            if s.channels[n..].iter().any(|e| *e != Default::default()) {
                return Err(fail("unused state capacity is not zero"));
            }
            let echoed = (0..n).all(|ch| s.channels[ch].last_seq == expect_seq[ch]);
            if echoed {
                for ch in 0..n {
                    let sc = &s.channels[ch];
                    if expect_seq[ch] > 0 && sc.cmd_applied != expect_cmd[ch] {
                        return Err(fail(format!(
                            "ch {ch} applied {} for seq {}, sent {}",
                            sc.cmd_applied, expect_seq[ch], expect_cmd[ch]
                        )));
                    }
                    if sc.load_torque != lt[ch] {
                        return Err(fail(format!("ch {ch} load torque {}", sc.load_torque)));
                    }
                }
                break;
            }
        }
    }
    println!("OK states={states} commands={count}");
    Ok(())
}

fn open(args: &Args) -> R {
    let rig = args.get("rig").map_err(usage)?;
    let n = args.num("channels").map_err(usage)?;
    match ShmClient::open_with_timeout(rig, n, PATIENCE) {
        Ok(_) => {
            println!("OPENED");
            Ok(())
        }
        Err(e @ ClientOpenError::ChannelCountMismatch { .. }) => Err((2, e.to_string())),
        Err(e) => Err((1, e.to_string())),
    }
}

/// Bypasses the client's channel-count check (as a hand-written C client
/// could) and publishes: `bad_channels`-sized messages, one with a mask bit
/// beyond the rig, then a valid message with seq 99.
fn raw_send(args: &Args) -> R {
    let rig = args.get("rig").map_err(usage)?;
    let rig_n = args.num("rig_channels").map_err(usage)?;
    let bad_n = args.num("bad_channels").map_err(usage)?;
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(fail)?;
    let name = ServiceName::new(&service_name(rig, ServiceKind::Command)).map_err(fail)?;
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<Command>()
        .open()
        .map_err(fail)?;
    let publisher = svc.publisher_builder().create().map_err(fail)?;
    let mut m = Command::new(bad_n);
    m.valid_mask = channel_mask(bad_n);
    for seq in 1..=3 {
        m.seq = seq;
        publisher.send_copy(m).map_err(fail)?;
    }
    let mut m = Command::new(rig_n);
    m.seq = 4;
    m.valid_mask = 1 << rig_n; // one past the last channel
    publisher.send_copy(m).map_err(fail)?;
    m.seq = 99;
    m.valid_mask = 1;
    m.values[0] = 0.5;
    publisher.send_copy(m).map_err(fail)?;
    println!("SENT");
    // Stay until the test has drained (it kills us); the bound only keeps
    // an orphan of a crashed test from lingering for ever.
    std::thread::sleep(Duration::from_secs(600));
    Ok(())
}

fn emulate(args: &Args) -> R {
    let rig = args.get("rig").map_err(usage)?;
    let n = args.num("channels").map_err(usage)?;
    let ms = args.num_or("ms", 200).map_err(usage)?;
    match ShmPort::open_or_create(rig, n, &ShmLimits::default()) {
        Ok(mut port) => {
            println!("EMULATING");
            let ch = vec![ChannelStatus::default(); n];
            let end = Instant::now() + Duration::from_millis(ms as u64);
            let mut tick = 0;
            while Instant::now() < end {
                port.poll(|_| {});
                let _ = port.publish_state(tick, tick as f64 * 1e-3, &ch);
                tick += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
            Ok(())
        }
        Err(e @ PortOpenError::RigAlreadyRunning { .. }) => Err((3, e.to_string())),
        Err(e) => Err((2, e.to_string())),
    }
}

fn ready() {
    println!("READY");
    let _ = std::io::stdout().flush();
}

fn hold(args: &Args) -> R {
    let mut c = connect(args)?;
    ready();
    loop {
        while c.receive_state().map_err(fail)?.is_some() {}
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn stream(args: &Args) -> R {
    let mut c = connect(args)?;
    let n = c.n_channels();
    let mut announced = false;
    let mut k = 0u64;
    loop {
        k += 1;
        let v: Vec<f64> = (0..n).map(|ch| cmd_value(k, ch)).collect();
        c.send_command(&v).map_err(fail)?;
        if k.is_multiple_of(4) {
            c.send_load_torque(&v).map_err(fail)?;
        }
        while c.receive_state().map_err(fail)?.is_some() {
            if !announced {
                ready();
                announced = true;
            }
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// The raw echo: busy-polls the port and publishes a state as soon as a
/// command arrived, with the command's seq in `last_seq`. This is the
/// transport-only baseline the emulator's end-to-end latency is compared to.
fn pong(args: &Args) -> R {
    let rig = args.get("rig").map_err(usage)?;
    let n = args.num("channels").map_err(usage)?;
    let mut port = ShmPort::open_or_create(rig, n, &ShmLimits::default()).map_err(fail)?;
    let mut ch = vec![ChannelStatus::default(); n];
    ready();
    let mut tick = 0u64;
    loop {
        let st = port.poll(|input| match input {
            Input::Command {
                channel,
                value,
                seq,
                ..
            } => {
                ch[channel].cmd_applied = value;
                ch[channel].last_seq = seq;
            }
            Input::LoadTorque { channel, value, .. } => ch[channel].load_torque = value,
        });
        if st.commands > 0 {
            let _ = port.publish_state(tick, tick as f64 * 1e-3, &ch);
            tick += 1;
        }
        std::hint::spin_loop();
    }
}

fn ping(args: &Args) -> R {
    let samples = args.num_or("samples", 10_000).map_err(usage)?;
    let warmup = args.num_or("warmup", 1_000).map_err(usage)?;
    let mut c = connect(args)?;
    let opts = PingOptions {
        samples,
        warmup,
        ..PingOptions::default()
    };
    let r = actemu_shm::ping(&mut c, &opts).map_err(fail)?;
    let row = |name: &str, s: Option<actemu_shm::LatencyStats>| match s {
        Some(s) => println!(
            "| {name} | {} | {:.2} | {:.2} | {:.2} | {:.2} |",
            s.samples,
            s.min_ns as f64 / 1e3,
            s.p50_ns as f64 / 1e3,
            s.p99_ns as f64 / 1e3,
            s.max_ns as f64 / 1e3
        ),
        None => println!("| {name} | 0 | - | - | - | - |"),
    };
    println!("| path | samples | min µs | p50 µs | p99 µs | max µs |");
    println!("|---|---|---|---|---|---|");
    row("publish → state received", r.round_trip);
    row("publish → state stamped", r.to_state_publish);
    println!("timeouts: {}", r.timeouts);
    Ok(())
}
