//! One module per command.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;

use actemu_runtime::{Exit, LoadedRig, rig};

use crate::cli::{Cli, Command};

#[cfg(feature = "can")]
mod can;
mod check;
#[cfg(feature = "shm")]
mod ctl;
#[cfg(feature = "mcap")]
mod log;
mod model;
#[cfg(feature = "plot")]
mod plot;
mod run;
mod sim;
mod sweep;

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let quiet = cli.quiet;
    match cli.command {
        Command::Model(m) => model::run(m),
        Command::Check(a) => check::run(&a),
        Command::Run(a) => run::run(&a, quiet),
        Command::Sim(a) => sim::run(&a),
        Command::Sweep(a) => sweep::run(&a),
        #[cfg(feature = "mcap")]
        Command::Log(c) => log::run(c),
        #[cfg(feature = "mcap")]
        Command::Replay(a) => log::replay(&a),
        #[cfg(feature = "can")]
        Command::Can(c) => can::run(c),
        #[cfg(feature = "plot")]
        Command::Plot(a) => plot::run(a),
        #[cfg(feature = "shm")]
        Command::Ctl(a) => ctl::run(&a),
    }
}

/// Loads a rig file, or prints every error on stderr and gives the exit code.
pub fn load_rig(path: &Path) -> Result<LoadedRig, ExitCode> {
    rig::load(path).map_err(|errors| {
        for e in &errors.0 {
            eprintln!("error: {e}");
        }
        let n = errors.0.len();
        eprintln!(
            "error: {} has {n} error{}",
            path.display(),
            if n == 1 { "" } else { "s" }
        );
        Exit::BadInput.into()
    })
}

/// Applies `sim --set` assignments (`<actuator>.<param>=<value>`) to `rig`.
pub fn apply_sets(rig: &mut LoadedRig, sets: &[String]) -> anyhow::Result<()> {
    for s in sets {
        let (target, value) = s
            .split_once('=')
            .with_context(|| format!("--set {s}: expected <actuator>.<param>=<value>"))?;
        let value: f64 = value
            .trim()
            .parse()
            .with_context(|| format!("--set {s}: {value:?} is not a number"))?;
        let (a, p) = rig::split_param(target.trim())?;
        rig.set_param(a, p, value)
            .with_context(|| format!("--set {s}"))?;
    }
    Ok(())
}

/// Loads `path` as a scenario of `rig`, or prints every error on stderr
/// and gives the exit code.
pub fn load_scenario(
    path: Option<&Path>,
    rig: &LoadedRig,
) -> Result<Option<actemu_runtime::scenario::LoadedScenario>, ExitCode> {
    let Some(path) = path else { return Ok(None) };
    actemu_runtime::scenario::load(path, rig)
        .map(Some)
        .map_err(|errors| {
            for e in &errors.0 {
                eprintln!("error: {e}");
            }
            let n = errors.0.len();
            eprintln!(
                "error: {} has {n} error{}",
                path.display(),
                if n == 1 { "" } else { "s" }
            );
            Exit::BadInput.into()
        })
}

/// The number of ticks k with k·dt < `duration_s` (at least 1), or a message.
pub fn ticks_for(duration_s: f64, dt_s: f64) -> anyhow::Result<u64> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        anyhow::bail!("--duration must be a finite number of seconds > 0 (got {duration_s})");
    }
    Ok(actemu_core::Trigger::TimeS(duration_s).tick(dt_s).max(1))
}
