//! `actemu sim RIG.toml --profile P.csv [--duration S] [--out OUT.csv]`:
//! offline lockstep, as fast as possible, every tick written as CSV.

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
    let mut out: Box<dyn Write> = match &a.out {
        Some(p) => Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(BufWriter::new(std::io::stdout().lock())),
    };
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
    writeln!(out, "{}", csvout::header(&names))?;
    let mut runner = Executive::new(rig.build_rig(), rig.sched).into_lockstep();
    let mut stager = profile::Stager::new(&profile, names.len(), dt);
    for k in 0..n {
        let status = runner.step_with(stager.inputs(k));
        csvout::write_row(&mut out, k, dt, status)?;
        if let Some(pb) = &bar
            && k.is_multiple_of(4096)
        {
            pb.set_position(k);
        }
    }
    out.flush()?;
    drop(out);
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }
    let wall = started.elapsed().as_secs_f64();
    let model = n as f64 * dt;
    eprintln!(
        "sim: {n} ticks ({model} s of model time) in {wall:.3} s ({:.0}x real time); output: {}",
        model / wall.max(1e-9),
        a.out
            .as_ref()
            .map_or("stdout".to_string(), |p| p.display().to_string())
    );
    Ok(ExitCode::SUCCESS)
}
