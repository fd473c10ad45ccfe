//! `actemu sim RIG.toml --profile P.csv [--duration S] [--out OUT.csv]
//! [--set A.PARAM=V …] [--states] [--log OUT.mcap] [--overwrite] [--scenario FILE]`: offline lockstep, as fast as possible,
//! every tick written as CSV and/or MCAP. Without `--log`, a rig whose
//! `[log]` is enabled with format MCAP records to its `[log] path` (default
//! `<rig>-<UTC timestamp>.mcap`); a CSV-format `[log]` is not used by `sim`
//! (its CSV is `--out`).
//!
//! The MCAP log of `sim` is deterministic: its time origin is 0 and its
//! timing fields (wake latency, TET) are 0, so the same rig file and
//! profile give byte-identical logs. A scenario (`--scenario`,
//! `actemu_runtime::scenario`) runs in the tick as in `run`; its failure
//! commands and `scenario_action` events are written before their tick.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use actemu_runtime::csvout::CsvSink;
use actemu_runtime::{Exit, TickSink, profile};

use crate::cli::SimArgs;
use crate::cmd::{apply_sets, load_rig, load_scenario, ticks_for};

/// Runs `sim`.
pub fn run(a: &SimArgs) -> anyhow::Result<ExitCode> {
    let mut rig = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    if let Err(e) = apply_sets(&mut rig, &a.set) {
        eprintln!("error: {}", crate::error_text(&e));
        return Ok(Exit::BadInput.into());
    }
    let scenario = match load_scenario(a.scenario.as_deref(), &rig) {
        Ok(s) => s,
        Err(code) => return Ok(code),
    };
    let names = rig.names();
    // The scenario runs in the tick; its failure commands go to a failure
    // log and every action to the MCAP log as events.
    let mut exec = actemu_core::Executive::new(rig.build_rig(), rig.sched);
    #[allow(unused_mut)]
    let mut feed = None;
    if let Some(s) = &scenario {
        let mut compiled = s.compile(names.len());
        let events = compiled.events();
        let (fs, fl) = actemu_core::failure_log(s.actions.iter().map(|a| a.effects.len()).sum());
        exec = exec.scenario(compiled).failure_log(fs);
        feed = Some((fl, events, s.clone()));
    }
    // Without the `mcap` feature nothing records the scenario's actions.
    #[cfg(not(feature = "mcap"))]
    drop(feed);
    let profile = match profile::read(&a.profile, &names) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(Exit::BadInput.into());
        }
    };
    let dt = rig.dt_s;
    let n = match a.duration {
        Some(d) => ticks_for(d, dt)?,
        None => profile.ticks_through_last_row(dt),
    };
    if n == 0 {
        anyhow::bail!(
            "{}: the profile has no rows; give --duration to run anyway",
            a.profile.display()
        );
    }
    #[cfg(feature = "mcap")]
    let plan = {
        use actemu_runtime::record::McapPlan;
        match &a.log {
            Some(p) => Some(McapPlan::new(&rig, p)),
            None => (rig.log.enabled && rig.log.format == actemu_runtime::rig::LogFormat::Mcap)
                .then(|| McapPlan::for_rig(&rig)),
        }
    };
    #[cfg(feature = "mcap")]
    let mut mcap = match plan {
        Some(p) => {
            let log = actemu_runtime::record::DirectLog::new(
                p.time_origin_ns(0).overwrite(a.overwrite).writer()?,
                dt,
            );
            Some(match feed.take() {
                Some((fl, events, scenario)) => log.scenario(
                    fl,
                    actemu_runtime::record::ScenarioFeed { events, scenario },
                ),
                None => log,
            })
        }
        None => None,
    };
    // CSV to --out, else to stdout unless an MCAP log is the output.
    let out: Option<Box<dyn Write>> = match &a.out {
        Some(p) => Some(Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("creating {}", p.display()))?,
        ))),
        None if a.log.is_some() => None,
        None => Some(Box::new(BufWriter::new(std::io::stdout().lock()))),
    };
    let mut csv = match out {
        Some(o) if a.states => {
            let states: Vec<Vec<String>> = rig
                .actuators
                .iter()
                .map(|x| x.model.ss.state_names().to_vec())
                .collect();
            Some(CsvSink::with_states(o, &names, &states, dt)?)
        }
        Some(o) => Some(CsvSink::new(o, &names, dt)?),
        None => None,
    };
    if a.states && csv.is_none() {
        anyhow::bail!(
            "--states adds columns to the CSV: give --out (with --log no CSV is written)"
        );
    }
    #[cfg(not(feature = "mcap"))]
    if a.log.is_some() {
        anyhow::bail!("--log needs the `mcap` feature, not in this build");
    }
    let bar = std::io::stderr().is_terminal().then(|| {
        let pb = indicatif::ProgressBar::new(n);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} ticks {per_sec} eta {eta}",
            )
            .expect("a valid template"),
        );
        pb
    });
    let started = Instant::now();
    let mut sim = exec.into_lockstep();
    let mut stager = profile::Stager::new(&profile, names.len(), dt);
    let mut sinks: Vec<&mut dyn TickSink> = Vec::new();
    #[cfg(feature = "mcap")]
    if let Some(m) = &mut mcap {
        sinks.push(m);
    }
    // The CSV is written here rather than as a sink: its --states cells
    // are the plant's state, which a sink does not see.
    for k in 0..n {
        sim.step_from(&mut stager, &mut sinks)
            .map_err(|e| anyhow::anyhow!(e))?;
        if let Some(c) = &mut csv {
            c.tick_with_states(k, sim.status(), sim.rig())?;
        }
        if let Some(pb) = &bar
            && k.is_multiple_of(4096)
        {
            pb.set_position(k);
        }
    }
    drop(sinks);
    if let Some(c) = csv {
        c.finish()?;
    }
    #[cfg(feature = "mcap")]
    let (log_line, log_failed) = match mcap {
        Some(log) => {
            let s = log.writer.finish()?;
            (format!("; {s}"), s.write_error.is_some())
        }
        None => (String::new(), false),
    };
    #[cfg(not(feature = "mcap"))]
    let (log_line, log_failed) = (String::new(), false);
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }
    let mcap_out = a.log.is_some();
    let wall = started.elapsed().as_secs_f64();
    let model = n as f64 * dt;
    eprintln!(
        "sim: {n} ticks ({model} s of model time) in {wall:.3} s ({:.0}x real time); output: {}{log_line}",
        model / wall.max(1e-9),
        match (&a.out, mcap_out) {
            (Some(p), _) => p.display().to_string(),
            (None, true) => "no CSV".to_string(),
            (None, false) => "stdout".to_string(),
        }
    );
    Ok(if log_failed {
        Exit::LogFailed.into()
    } else {
        Exit::Ok.into()
    })
}
