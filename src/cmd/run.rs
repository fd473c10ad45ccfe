//! `actemu run RIG.toml [--duration S] [--lockstep] [--scenario FILE]`: the rig served to its
//! transports in real time (or lockstep) until Ctrl-C/SIGTERM or the
//! duration (`actemu_runtime::session`), every line on stderr.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use actemu_runtime::Exit;
use actemu_runtime::session::{self, RunOptions};

use crate::cli::RunArgs;
use crate::cmd::{load_rig, load_scenario, ticks_for};

/// Runs `run`.
pub fn run(a: &RunArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let mut rig = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let scenario = match load_scenario(a.scenario.as_deref(), &rig) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    if let Some(p) = &a.log {
        rig.log.set_cli_path(p);
    }
    if a.overwrite {
        rig.log.overwrite = true;
        #[cfg(feature = "mcap")]
        {
            rig.log.mcap.overwrite = true;
        }
    }
    #[cfg(feature = "live")]
    if let Some(addr) = a.live {
        set_live(&mut rig.ports, addr);
    }
    let opts = RunOptions {
        max_ticks: a.duration.map(|d| ticks_for(d, rig.dt_s)).transpose()?,
        lockstep: a.lockstep,
        quiet,
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while stopping exits at once (exit code 130).
        signal_hook::flag::register_conditional_shutdown(
            sig,
            Exit::Interrupted.code().into(),
            stop.clone(),
        )
        .context("installing the signal handlers")?;
        signal_hook::flag::register(sig, stop.clone()).context("installing the signal handlers")?;
    }
    match session::run_scenario(&rig, scenario.as_ref(), opts, &stop, &mut |line| {
        eprintln!("{line}")
    }) {
        Ok(exit) => Ok(exit.into()),
        Err(e) => {
            eprintln!("error: {e}");
            Ok(Exit::Failed.into())
        }
    }
}

/// `--live ADDR`: the rig's live view moved to `addr` (its rate kept), or
/// one added at the default rate.
#[cfg(feature = "live")]
fn set_live(ports: &mut Vec<Box<dyn actemu_core::PortSpec>>, addr: std::net::SocketAddr) {
    use actemu_live::{DEFAULT_RATE_HZ, LiveSpec};
    let rate = ports
        .iter()
        .find_map(|p| (p.as_ref() as &dyn std::any::Any).downcast_ref::<LiveSpec>())
        .map_or(DEFAULT_RATE_HZ, LiveSpec::rate_hz);
    ports.retain(|p| p.section() != "live");
    ports.push(Box::new(LiveSpec::new(addr, rate)));
}
