//! Connects to a running actemu rig over iceoryx2, sends a load torque and a
//! step command, and prints the state stream for a while.
//!
//! ```text
//! cargo run -p actemu-shm --example shm_client -- RIG CHANNELS \
//!     [--channel N] [--step RAD] [--load-torque TL] [--duration S] [--every K]
//! ```
//! e.g. `cargo run -p actemu-shm --example shm_client -- shuttle_elevons 4 --step 0.1`.

use std::time::{Duration, Instant};

use actemu_shm::{Flags, LogLevel, ShmClient};

struct Opts {
    rig: String,
    channels: usize,
    channel: usize,
    step: f64,
    load_torque: f64,
    duration: Duration,
    every: u64,
}

fn parse() -> Result<Opts, String> {
    let mut args = std::env::args().skip(1);
    let rig = args
        .next()
        .ok_or("usage: shm_client RIG CHANNELS [options]")?;
    let channels = args
        .next()
        .ok_or("missing CHANNELS")?
        .parse()
        .map_err(|e| format!("CHANNELS: {e}"))?;
    let mut o = Opts {
        rig,
        channels,
        channel: 0,
        step: 0.1,
        load_torque: 0.0,
        duration: Duration::from_millis(500),
        every: 10,
    };
    while let Some(flag) = args.next() {
        let v = args.next().ok_or(format!("{flag} needs a value"))?;
        let num = |v: &str| v.parse::<f64>().map_err(|e| format!("{flag}: {e}"));
        match flag.as_str() {
            "--channel" => o.channel = num(&v)? as usize,
            "--step" => o.step = num(&v)?,
            "--load-torque" => o.load_torque = num(&v)?,
            "--duration" => o.duration = Duration::from_secs_f64(num(&v)?),
            "--every" => o.every = num(&v)?.max(1.0) as u64,
            _ => return Err(format!("unknown option {flag}")),
        }
    }
    if o.channel >= o.channels {
        return Err(format!(
            "--channel {} is not below {}",
            o.channel, o.channels
        ));
    }
    Ok(o)
}

fn flag_names(f: u32) -> String {
    let names = [
        (Flags::SATURATED, "SATURATED"),
        (Flags::RATE_LIMITED, "RATE_LIMITED"),
        (Flags::STALE, "STALE"),
        (Flags::REJECTED, "REJECTED"),
        (Flags::FAILURE, "FAILURE"),
        (Flags::POSITION_LIMITED, "POSITION_LIMITED"),
    ];
    let v: Vec<&str> = names
        .iter()
        .filter(|(b, _)| Flags(f).contains(*b))
        .map(|(_, n)| *n)
        .collect();
    if v.is_empty() {
        "-".into()
    } else {
        v.join(",")
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    actemu_shm::set_iceoryx2_log_level(LogLevel::Error);
    let o = parse()?;
    let mut client = ShmClient::open_with_timeout(&o.rig, o.channels, Duration::from_secs(10))?;
    let tl = client.send_load_torque(&vec![o.load_torque; o.channels])?;
    let mut values = vec![0.0; o.channels];
    values[o.channel] = o.step;
    let step = client.send_command_masked(1 << o.channel, &values)?;
    println!(
        "sent load torque seq {} ({} on all channels), step seq {} ({} rad on channel {})",
        tl.seq, o.load_torque, step.seq, o.step, o.channel
    );
    println!(
        "{:>8} {:>9} {:>12} {:>12} {:>12} {:>4} flags",
        "tick", "t_s", "delta", "delta_dot", "delta_ddot", "seq"
    );
    let end = Instant::now() + o.duration;
    let mut echoed = None;
    while Instant::now() < end {
        let Some(s) = client.receive_state()? else {
            std::thread::sleep(Duration::from_micros(200));
            continue;
        };
        let c = &s.channels[o.channel];
        if echoed.is_none() && c.last_seq >= step.seq {
            echoed = Some(s.tick);
            println!(
                "-- tick {} applies step seq {} (cmd_applied {})",
                s.tick, c.last_seq, c.cmd_applied
            );
        }
        if s.tick % o.every == 0 {
            println!(
                "{:>8} {:>9.4} {:>12.6} {:>12.6} {:>12.6} {:>4} {}",
                s.tick,
                s.t_s,
                c.delta,
                c.delta_dot,
                c.delta_ddot,
                c.last_seq,
                flag_names(c.flags)
            );
        }
    }
    if echoed.is_none() {
        eprintln!(
            "no state echoed the step (seq {}) within {:?}",
            step.seq, o.duration
        );
        std::process::exit(1);
    }
    Ok(())
}
