//! `actemu sim RIG.toml --profile P.csv [--duration S] [--out OUT.csv]
//! [--log OUT.mcap]`: offline lockstep, as fast as possible, every tick
//! written as CSV and/or MCAP.
//!
//! The MCAP log of `sim` is deterministic: its time origin is 0 and its
//! timing fields (wake latency, TET) are 0, so the same rig file and
//! profile give byte-identical logs.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use actemu_core::Executive;

use crate::cli::SimArgs;
use crate::cmd::{load_rig, ticks_for};
use crate::{csvout, profile};

/// Runs `sim`.
pub fn run(a: &SimArgs) -> anyhow::Result<ExitCode> {
    let rig = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let names = rig.names();
    let profile = match profile::read(&a.profile, &names) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(crate::cmd::EXIT_BAD_RIG));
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
    // CSV to --out, else to stdout unless an MCAP log is the output.
    let mut out: Option<Box<dyn Write>> = match &a.out {
        Some(p) => Some(Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("creating {}", p.display()))?,
        ))),
        None if a.log.is_some() => None,
        None => Some(Box::new(BufWriter::new(std::io::stdout().lock()))),
    };
    // SEAM(mcap): the rig is built from the record the log stores.
    #[cfg(feature = "mcap")]
    let record = rig.record().time_origin_ns(0);
    #[cfg(feature = "mcap")]
    let mut mcap = match &a.log {
        Some(p) => Some(
            actemu_mcap::LogWriter::create(p, &rig.log.mcap, &record)
                .with_context(|| format!("creating the log {}", p.display()))?,
        ),
        None => None,
    };
    #[cfg(not(feature = "mcap"))]
    if a.log.is_some() {
        anyhow::bail!("--log needs the `mcap` feature, not in this build");
    }
    #[cfg(feature = "mcap")]
    let built = record.build_rig()?;
    #[cfg(not(feature = "mcap"))]
    let built = rig.build_rig();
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
    if let Some(out) = &mut out {
        writeln!(out, "{}", csvout::header(&names))?;
    }
    let mut runner = Executive::new(built, rig.sched).into_lockstep();
    let mut stager = profile::Stager::new(&profile, names.len(), dt);
    let mut line = String::new();
    for k in 0..n {
        let inputs = stager.inputs(k);
        let status = runner.step_with(inputs);
        if let Some(out) = &mut out {
            csvout::row(&mut line, k, dt, status);
            writeln!(out, "{line}")?;
        }
        #[cfg(feature = "mcap")]
        if let Some(log) = &mut mcap {
            // Timing 0: lockstep has no deadlines, and a measured TET would
            // make two runs' logs differ.
            log.write_tick(
                k,
                k as f64 * dt,
                actemu_core::TickTiming::default(),
                runner.inputs().channels(),
                runner.rig().status(),
            )?;
        }
        if let Some(pb) = &bar
            && k.is_multiple_of(4096)
        {
            pb.set_position(k);
        }
    }
    if let Some(out) = &mut out {
        out.flush()?;
    }
    drop(out);
    #[cfg(feature = "mcap")]
    let log_line = match mcap {
        Some(log) => format!("; {}", log.finish()?),
        None => String::new(),
    };
    #[cfg(not(feature = "mcap"))]
    let log_line = String::new();
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    let model = n as f64 * dt;
    eprintln!(
        "sim: {n} ticks ({model} s of model time) in {wall:.3} s ({:.0}x real time); output: {}{log_line}",
        model / wall.max(1e-9),
        match (&a.out, &a.log) {
            (Some(p), _) => p.display().to_string(),
            (None, Some(_)) => "no CSV".to_string(),
            (None, None) => "stdout".to_string(),
        }
    );
    Ok(ExitCode::SUCCESS)
}
