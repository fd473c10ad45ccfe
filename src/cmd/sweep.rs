//! `actemu sweep RIG --profile P --vary A.PARAM=LO..HI:N … [--duration S]
//! [--out SUMMARY.csv] [--jobs N] [--runs DIR]`: the rig run offline once per case of
//! the grid (every combination of the --vary values), in parallel on a
//! rayon pool, one summary row per case in case order (so the table is the
//! same whatever the number of threads). Each case is the rig file loaded
//! afresh with its parameters set as `sim --set` sets them and run by the
//! same lockstep driver, so `actemu sim RIG --profile P <sim_args>`
//! re-runs any row bit for bit. The sweep itself (cases, draws, one run,
//! the table) is `actemu_runtime::sweep`; this is its command line, thread
//! pool and progress bar.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use rayon::prelude::*;

use actemu_runtime::Exit;
use actemu_runtime::metrics::ChannelMetrics;
use actemu_runtime::profile;
use actemu_runtime::sweep::{CaseError, Plan, Random, Sweep, Vary, write_summary};

use crate::cli::SweepArgs;
use crate::cmd::{load_rig, ticks_for};

/// Runs `sweep`.
pub fn run(a: &SweepArgs) -> anyhow::Result<ExitCode> {
    match sweep(a) {
        Ok(code) => Ok(code),
        Err(e) => {
            eprintln!("error: {}", crate::error_text(&e));
            Ok(Exit::BadInput.into())
        }
    }
}

fn sweep(a: &SweepArgs) -> anyhow::Result<ExitCode> {
    let mut base = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let names = base.names();
    let varies: Vec<Vary> = a
        .vary
        .iter()
        .map(|s| Vary::parse(s))
        .collect::<Result<_, _>>()?;
    let profile = profile::read(&a.profile, &names).map_err(|e| anyhow::anyhow!("{e}"))?;
    let dt = base.dt_s;
    let n = match a.duration {
        Some(d) => ticks_for(d, dt)?,
        None => profile.ticks_through_last_row(dt),
    };
    if n == 0 {
        bail!(
            "{}: the profile has no rows; give --duration to run anyway",
            a.profile.display()
        );
    }
    let randoms: Vec<Random> = a
        .random
        .iter()
        .map(|s| Random::parse(s))
        .collect::<Result<_, _>>()?;
    let plan = Plan::new(varies, &randoms, a.monte_carlo, a.seed)?;
    plan.check_targets(&mut base)?;
    let sweep = Sweep {
        rig_path: a.rig.clone(),
        rig_text: base.text.clone(),
        profile,
        ticks: n,
        plan,
    };
    let cases = &sweep.plan.cases;
    if let Some(d) = &a.runs {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let jobs = a.jobs.unwrap_or_else(rayon::current_num_threads).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("starting the worker threads")?;
    let bar = std::io::stderr().is_terminal().then(|| {
        let pb = indicatif::ProgressBar::new(cases.len() as u64);
        pb.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs {per_sec} eta {eta}",
            )
            .expect("a valid template"),
        );
        pb
    });
    let started = Instant::now();
    let results: Vec<Result<Vec<ChannelMetrics>, CaseError>> = pool.install(|| {
        (0..cases.len())
            .into_par_iter()
            .map(|i| {
                let csv = a.runs.as_ref().map(|d| d.join(format!("run-{i}.csv")));
                let r = sweep.run_case(i, csv.as_deref());
                if let Some(pb) = &bar {
                    pb.inc(1);
                }
                r
            })
            .collect()
    });
    let wall = started.elapsed().as_secs_f64();
    if let Some(pb) = bar {
        pb.finish_and_clear();
    }

    let out: Box<dyn Write> = match &a.out {
        Some(p) => Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(BufWriter::new(std::io::stdout().lock())),
    };
    let failed = write_summary(out, &sweep.plan, &names, base.seed, &results)
        .context("writing the summary")?;
    eprintln!(
        "sweep: {} runs of {n} ticks on {jobs} threads in {wall:.3} s ({:.1} runs/s){}; summary: {}",
        cases.len(),
        cases.len() as f64 / wall.max(1e-9),
        if failed > 0 {
            format!(", {failed} refused (see the error column)")
        } else {
            String::new()
        },
        a.out
            .as_ref()
            .map_or("stdout".to_string(), |p| p.display().to_string())
    );
    Ok(Exit::Ok.into())
}
