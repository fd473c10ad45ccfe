//! `actemu check RIG.toml [--scenario FILE]`: load and validate, print what
//! would run (and the scenario's actions as compiled).

use std::process::ExitCode;

use actemu_runtime::Exit;

use crate::cli::CheckArgs;
use crate::cmd::{load_rig, load_scenario};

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
        extras.push(mode_line(act, rig.dt_s));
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
    let info = rig.info(false);
    let mut refused = false;
    for spec in &rig.ports {
        let r = spec.check(&info);
        for l in &r.lines {
            println!("  {l}");
        }
        for w in &r.warnings {
            eprintln!("warning: {}: {w}", a.rig.display());
        }
        for e in &r.errors {
            eprintln!("error: {}: {e}", a.rig.display());
            refused = true;
        }
    }
    for (section, _) in actemu_runtime::ports::KNOWN_SECTIONS {
        if rig.port(section).is_none() {
            println!("  {section}: off");
        }
    }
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
    match load_scenario(a.scenario.as_deref(), &rig) {
        Ok(Some(s)) => {
            println!(
                "  scenario: {} ({} action{})",
                s.path.display(),
                s.actions.len(),
                if s.actions.len() == 1 { "" } else { "s" }
            );
            for d in &s.descriptions {
                println!("    {d}");
            }
        }
        Ok(None) => {}
        Err(code) => return Ok(code),
    }
    Ok(if refused {
        Exit::BadInput.into()
    } else {
        Exit::Ok.into()
    })
}

/// The channel's mode: a physical channel's sub-step count and its
/// non-linearities that are on; for a linear one, the sub-steps the
/// physical mode would take at this dt (with everything off).
fn mode_line(act: &actemu_runtime::rig::LoadedActuator, dt_s: f64) -> String {
    let nl = act.physical.unwrap_or_default();
    let plant = actemu_runtime::rig::physical_plant(&act.model, false, dt_s, &nl);
    let substeps = |p: &actemu_core::NonlinearPlant| {
        format!(
            "{} sub-step{} at |λ|max {:.0} rad/s",
            p.substeps(),
            if p.substeps() == 1 { "" } else { "s" },
            p.lambda_max()
        )
    };
    match (&act.physical, plant) {
        (Some(nl), Ok(p)) => {
            let on: Vec<String> = actemu_core::Nonlinearities::parameters()
                .iter()
                .filter_map(|(k, _)| nl.get(k).filter(|v| *v != 0.0).map(|v| format!("{k}={v}")))
                .collect();
            format!(
                "mode physical: {}, {}",
                substeps(&p),
                if on.is_empty() {
                    "every non-linearity off".to_string()
                } else {
                    on.join(" ")
                }
            )
        }
        (None, Ok(p)) => format!("mode linear (physical: {})", substeps(&p)),
        // Loading built the physical plant, so only a linear channel lands here.
        (_, Err(e)) => format!("mode {} (physical mode unavailable: {e})", act.mode()),
    }
}
