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
    Ok(ExitCode::SUCCESS)
}
