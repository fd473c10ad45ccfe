//! `actemu check RIG.toml`: load and validate, print what would run.

use std::process::ExitCode;

use crate::cli::CheckArgs;
use crate::cmd::load_rig;

/// Runs `check`.
pub fn run(a: &CheckArgs) -> anyhow::Result<ExitCode> {
    let rig = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    println!(
        "ok: {}: rig {:?}, {} actuator{} at {} Hz (dt {} s)",
        a.rig.display(),
        rig.name,
        rig.actuators.len(),
        if rig.actuators.len() == 1 { "" } else { "s" },
        rig.rate_hz,
        rig.dt_s
    );
    for act in &rig.actuators {
        let c = &act.config;
        let mut extras = Vec::new();
        if let Some(l) = c.position_limits {
            extras.push(format!("limits [{:.4}, {:.4}] rad", l.min_rad, l.max_rad));
        }
        if let Some(s) = c.stops {
            extras.push(format!("stops [{:.4}, {:.4}] rad", s.min_rad, s.max_rad));
        }
        if let Some(r) = c.rate_limit {
            extras.push(format!(
                "rate +{:.4}/-{:.4} rad/s",
                r.up_rad_s, r.down_rad_s
            ));
        }
        if c.timeout.is_some() {
            extras.push("timeout".into());
        }
        if !c.failures.is_empty() {
            extras.push(format!("{} scheduled failure(s)", c.failures.len()));
        }
        println!(
            "  {:<16} {:<11} {:?}: {} states, {}{}{}",
            act.name,
            act.model.kind().id(),
            act.model.title(),
            act.model.ss.n_states(),
            if act.stable {
                "stable"
            } else {
                "UNSTABLE (allow_unstable)"
            },
            if extras.is_empty() { "" } else { "; " },
            extras.join(", ")
        );
    }
    println!(
        "  shm: {}",
        if rig.shm.enabled {
            format!(
                "iceoryx2 services actemu/{}/{{command,load_torque,state}}",
                rig.name
            )
        } else {
            "off".into()
        }
    );
    #[cfg(feature = "ros2")]
    println!(
        "  ros2: {}",
        match &rig.ros2 {
            Some(c) => format!(
                "node {} on DDS domain {} (starts only in a private loopback-only network namespace)",
                c.topic_prefix(),
                c.domain_id
            ),
            None => "off".into(),
        }
    );
    println!(
        "  log: {}",
        if rig.log.enabled {
            format!(
                "{} ({:?})",
                rig.log.resolve_path(&rig.name).display(),
                rig.log.format
            )
        } else {
            "none".into()
        }
    );
    #[cfg(feature = "can")]
    if let Some(cfg) = &rig.can
        && !can_budget(a, &rig, cfg)
    {
        return Ok(ExitCode::from(crate::cmd::EXIT_BAD_RIG));
    }
    Ok(ExitCode::SUCCESS)
}

// ---- can (feature `can`) -----------------------------------------------------

/// Prints the `[can]` port and its worst-case bus load (per message kind
/// and total, bit stuffing at its worst); false (with an error naming
/// `[can]`) above 100 %, a warning above 70 %.
#[cfg(feature = "can")]
fn can_budget(a: &CheckArgs, rig: &crate::rig::LoadedRig, cfg: &actemu_can::CanConfig) -> bool {
    use actemu_can::{BusVerdict, CanMode, bus_load};
    let n = rig.actuators.len();
    let load = bus_load(cfg, n, rig.rate_hz);
    let bus = match cfg.mode {
        CanMode::Classic => format!("classic CAN at {} kbit/s", cfg.bitrate_bps / 1000),
        CanMode::Fd if cfg.brs => format!(
            "CAN FD at {}/{} kbit/s (bit-rate switch)",
            cfg.bitrate_bps / 1000,
            cfg.data_bitrate_bps / 1000
        ),
        CanMode::Fd => format!(
            "CAN FD at {} kbit/s (no bit-rate switch)",
            cfg.bitrate_bps / 1000
        ),
    };
    println!(
        "  can: {} on {}, {}-bit ids, states every {} tick{}",
        cfg.interface,
        bus,
        if cfg.extended() { 29 } else { 11 },
        cfg.state_every_n_ticks,
        if cfg.state_every_n_ticks == 1 {
            ""
        } else {
            "s"
        },
    );
    println!("  can bus load (worst-case bit stuffing):");
    for m in &load.messages {
        println!(
            "    {:<8} {:>2} bytes  {:>9.1} frames/s  {:>7.2} us/frame  {:>6.1} %",
            m.kind,
            m.payload_bytes,
            m.frames_per_s,
            m.frame_time_s * 1e6,
            100.0 * m.frames_per_s * m.frame_time_s
        );
    }
    println!(
        "    total             {:>9.1} frames/s                {:>6.1} %",
        load.frames_per_s,
        100.0 * load.load
    );
    match load.verdict() {
        BusVerdict::Ok => true,
        BusVerdict::Warn => {
            eprintln!(
                "warning: {}: [can]: bus load {:.1} % is above {:.0} %: little margin for other traffic (decimate the states with can.state_every_n_ticks, or use CAN FD)",
                a.rig.display(),
                100.0 * load.load,
                100.0 * actemu_can::WARN_LOAD
            );
            true
        }
        BusVerdict::Refuse => {
            eprintln!(
                "error: {}: [can]: bus load {:.1} % exceeds 100 %: the bus cannot carry this rig (decimate the states with can.state_every_n_ticks, lower can.command_rate_hz, raise the bit rate, or use CAN FD)",
                a.rig.display(),
                100.0 * load.load
            );
            false
        }
    }
}

// ---- end can -------------------------------------------------------------------
