//! `actemu sweep RIG --profile P --vary A.PARAM=LO..HI:N … [--duration S]
//! [--out SUMMARY.csv] [--jobs N] [--runs DIR]`: the rig run offline once per case of
//! the grid (every combination of the --vary values), in parallel on a
//! rayon pool, one summary row per case in case order (so the table is the
//! same whatever the number of threads). Each case is the rig file loaded
//! afresh with its parameters set as `sim --set` sets them and run by the
//! same lockstep driver, so `actemu sim RIG --profile P <sim_args>`
//! re-runs any row bit for bit.

use std::fs::File;
use std::io::{BufWriter, IsTerminal, Write};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, bail};
use rayon::prelude::*;

use actemu_core::{Rng, SplitMix64};
use actemu_runtime::csvout::CsvSink;
use actemu_runtime::metrics::{ChannelMetrics, RunMetrics};
use actemu_runtime::profile::{self, Profile};
use actemu_runtime::rig::{self, SetParamError, split_param};
use actemu_runtime::{Exit, TickSink};

use crate::cli::SweepArgs;
use crate::cmd::{load_rig, ticks_for};

/// One `--vary`: the target and its values.
#[derive(Debug, Clone, PartialEq)]
struct Vary {
    actuator: String,
    param: String,
    values: Vec<f64>,
}

/// Parses `<actuator>.<param>=LO..HI:N` or `<actuator>.<param>=V1,V2,…`.
fn parse_vary(s: &str) -> anyhow::Result<Vary> {
    let (target, spec) = s
        .split_once('=')
        .with_context(|| format!("--vary {s}: expected <actuator>.<param>=LO..HI:N"))?;
    let (a, p) = split_param(target.trim())?;
    let num = |t: &str| -> anyhow::Result<f64> {
        let v: f64 = t
            .trim()
            .parse()
            .with_context(|| format!("--vary {s}: {t:?} is not a number"))?;
        if !v.is_finite() {
            bail!("--vary {s}: {t:?} is not finite");
        }
        Ok(v)
    };
    let values = if let Some((range, n)) = spec.split_once(':') {
        let (lo, hi) = range
            .split_once("..")
            .with_context(|| format!("--vary {s}: expected LO..HI:N"))?;
        let (lo, hi) = (num(lo)?, num(hi)?);
        let n: usize =
            n.trim().parse().ok().filter(|&n| n >= 1).with_context(|| {
                format!("--vary {s}: N must be a whole number >= 1 (got {n:?})")
            })?;
        // Both ends exactly: lo + (hi − lo)·i/(n − 1).
        (0..n)
            .map(|i| {
                if n == 1 {
                    lo
                } else if i + 1 == n {
                    hi
                } else {
                    lo + (hi - lo) * i as f64 / (n - 1) as f64
                }
            })
            .collect()
    } else if spec.contains("..") {
        bail!("--vary {s}: a range needs its number of values: LO..HI:N");
    } else {
        spec.split(',')
            .map(num)
            .collect::<anyhow::Result<Vec<f64>>>()?
    };
    Ok(Vary {
        actuator: a.to_string(),
        param: p.to_string(),
        values,
    })
}

/// How a `--random` parameter is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Dist {
    /// Uniform in [lo, hi).
    Uniform { lo: f64, hi: f64 },
    /// Normal, clamped to `clip` if given.
    Normal {
        mean: f64,
        sd: f64,
        clip: Option<(f64, f64)>,
    },
}

impl Dist {
    fn draw(self, rng: &mut Rng) -> f64 {
        match self {
            Dist::Uniform { lo, hi } => lo + (hi - lo) * rng.uniform(),
            Dist::Normal { mean, sd, clip } => {
                let x = mean + sd * rng.gaussian();
                clip.map_or(x, |(lo, hi)| x.clamp(lo, hi))
            }
        }
    }
}

/// One `--random`: the target and its distribution.
#[derive(Debug, Clone, PartialEq)]
struct Random {
    actuator: String,
    param: String,
    dist: Dist,
}

/// Parses `<a>.<p>=uniform:LO..HI` or `<a>.<p>=normal:MEAN,SD[,LO..HI]`.
fn parse_random(s: &str) -> anyhow::Result<Random> {
    let usage = || {
        format!(
            "--random {s}: expected <actuator>.<param>=uniform:LO..HI or =normal:MEAN,SD[,LO..HI]"
        )
    };
    let (target, spec) = s.split_once('=').with_context(usage)?;
    let (a, p) = split_param(target.trim())?;
    let num = |t: &str| -> anyhow::Result<f64> {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("--random {s}: {t:?} is not a finite number"))
    };
    let range = |t: &str| -> anyhow::Result<(f64, f64)> {
        let (lo, hi) = t.split_once("..").with_context(usage)?;
        let (lo, hi) = (num(lo)?, num(hi)?);
        if lo > hi {
            bail!("--random {s}: LO > HI");
        }
        Ok((lo, hi))
    };
    let (kind, args) = spec.split_once(':').with_context(usage)?;
    let dist = match kind.trim() {
        "uniform" => {
            let (lo, hi) = range(args)?;
            Dist::Uniform { lo, hi }
        }
        "normal" => {
            let parts: Vec<&str> = args.splitn(3, ',').collect();
            let (mean, sd) = match parts[..] {
                [m, sd, ..] => (num(m)?, num(sd)?),
                _ => bail!(usage()),
            };
            if sd < 0.0 {
                bail!("--random {s}: SD must be >= 0");
            }
            let clip = parts.get(2).map(|r| range(r)).transpose()?;
            Dist::Normal { mean, sd, clip }
        }
        _ => bail!(usage()),
    };
    Ok(Random {
        actuator: a.to_string(),
        param: p.to_string(),
        dist,
    })
}

/// The Monte Carlo draws of case `j`: a generator seeded from (seed, j),
/// one draw per `--random` in order.
fn draws(randoms: &[Random], seed: u64, j: u64) -> Vec<f64> {
    let mut mix = SplitMix64(seed ^ j.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut rng = Rng::seed_from(mix.next_u64());
    randoms.iter().map(|r| r.dist.draw(&mut rng)).collect()
}

/// Every combination of the values, the last --vary varying fastest.
fn grid(varies: &[Vary]) -> Vec<Vec<f64>> {
    let mut cases = vec![Vec::new()];
    for v in varies {
        cases = cases
            .into_iter()
            .flat_map(|c| {
                v.values.iter().map(move |&x| {
                    let mut c = c.clone();
                    c.push(x);
                    c
                })
            })
            .collect();
    }
    cases
}

/// The `sim` arguments that re-run a case.
fn sim_args(varies: &[Vary], case: &[f64]) -> String {
    varies
        .iter()
        .zip(case)
        .map(|(v, x)| format!("--set {}.{}={x}", v.actuator, v.param))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs one case: the rig text loaded afresh, the parameters set, `n`
/// ticks from the profile; with `csv`, every tick also written there.
fn run_case(
    path: &std::path::Path,
    text: &str,
    profile: &Profile,
    varies: &[Vary],
    case: &[f64],
    n: u64,
    csv: Option<&std::path::Path>,
) -> Result<Vec<ChannelMetrics>, String> {
    let mut rig = rig::parse(path, text).map_err(|e| e.to_string())?;
    for (v, &x) in varies.iter().zip(case) {
        rig.set_model_param(&v.actuator, &v.param, x)
            .map_err(|e| e.to_string())?;
    }
    let mut sim = rig.lockstep();
    let mut stager = profile::Stager::new(profile, rig.actuators.len(), rig.dt_s);
    let mut metrics = RunMetrics::new(rig.actuators.len(), rig.dt_s);
    let mut log = match csv {
        Some(p) => {
            let f = File::create(p).map_err(|e| format!("creating {}: {e}", p.display()))?;
            Some(
                CsvSink::new(BufWriter::new(f), &rig.names(), rig.dt_s)
                    .map_err(|e| e.to_string())?,
            )
        }
        None => None,
    };
    let mut sinks: Vec<&mut dyn TickSink> = vec![&mut metrics];
    if let Some(l) = &mut log {
        sinks.push(l);
    }
    sim.run_from(&mut stager, &mut sinks, Some(n), None, &mut |_| {})
        .map_err(|e| e.to_string())?;
    drop(sinks);
    if let Some(l) = log {
        l.finish().map_err(|e| e.to_string())?;
    }
    Ok(metrics.finish())
}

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
    let text = base.text.clone();
    let names = base.names();
    let varies: Vec<Vary> = a
        .vary
        .iter()
        .map(|s| parse_vary(s))
        .collect::<anyhow::Result<_>>()?;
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
        .map(|s| parse_random(s))
        .collect::<anyhow::Result<_>>()?;
    let mut cases = grid(&varies);
    if let Some(n) = a.monte_carlo {
        if n == 0 {
            bail!("--monte-carlo must be at least 1");
        }
        cases = cases
            .into_iter()
            .flat_map(|c| {
                let randoms = &randoms;
                (0..n as u64).map(move |j| {
                    let mut c = c.clone();
                    c.extend(draws(randoms, a.seed, j));
                    c
                })
            })
            .collect();
    }
    // The targets of a case's values: the --vary ones, then the --random.
    let varies: Vec<Vary> = varies
        .into_iter()
        .chain(randoms.iter().map(|r| Vary {
            actuator: r.actuator.clone(),
            param: r.param.clone(),
            values: vec![match r.dist {
                Dist::Uniform { lo, .. } => lo,
                Dist::Normal { mean, .. } => mean,
            }],
        }))
        .collect();
    // A misspelt actuator or parameter fails here, not in every case (a
    // value the model refuses is that case's error).
    for v in &varies {
        match base.set_model_param(&v.actuator, &v.param, v.values[0]) {
            Ok(()) | Err(SetParamError::Model { .. } | SetParamError::Physical { .. }) => {}
            Err(e) => return Err(e).context(format!("{}.{}", v.actuator, v.param)),
        }
    }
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
    let results: Vec<Result<Vec<ChannelMetrics>, String>> = pool.install(|| {
        cases
            .par_iter()
            .enumerate()
            .map(|(i, c)| {
                let csv = a.runs.as_ref().map(|d| d.join(format!("run-{i}.csv")));
                let r = run_case(&a.rig, &text, &profile, &varies, c, n, csv.as_deref());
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
    let failed = write_summary(out, &varies, &names, base.seed, &cases, &results)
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

/// The summary CSV: `run`, the varied parameters, `seed`, the metrics of
/// every actuator, `sim_args`, `error`. Returns how many cases failed.
fn write_summary(
    mut out: Box<dyn Write>,
    varies: &[Vary],
    names: &[String],
    seed: u64,
    cases: &[Vec<f64>],
    results: &[Result<Vec<ChannelMetrics>, String>],
) -> std::io::Result<usize> {
    let mut h = vec!["run".to_string()];
    h.extend(varies.iter().map(|v| format!("{}.{}", v.actuator, v.param)));
    h.push("seed".into());
    for n in names {
        h.extend(ChannelMetrics::COLUMNS.iter().map(|c| format!("{n}.{c}")));
    }
    h.push("sim_args".into());
    h.push("error".into());
    writeln!(out, "{}", h.join(","))?;
    let mut failed = 0;
    for (i, (case, r)) in cases.iter().zip(results).enumerate() {
        let mut row = vec![i.to_string()];
        row.extend(case.iter().map(|x| x.to_string()));
        row.push(seed.to_string());
        match r {
            Ok(m) => {
                for c in m {
                    row.extend(c.values().iter().map(|v| v.to_string()));
                }
                row.push(sim_args(varies, case));
                row.push(String::new());
            }
            Err(e) => {
                failed += 1;
                row.extend(std::iter::repeat_n(
                    String::new(),
                    names.len() * ChannelMetrics::COLUMNS.len(),
                ));
                row.push(sim_args(varies, case));
                // The one free-text cell: quoted, as RFC 4180 says.
                row.push(format!("\"{}\"", e.replace('"', "\"\"").replace('\n', " ")));
            }
        }
        writeln!(out, "{}", row.join(","))?;
    }
    out.flush()?;
    Ok(failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_range_includes_both_ends_and_a_list_is_taken_as_given() {
        let v = parse_vary("rudder.kfb=1..2:5").unwrap();
        assert_eq!((v.actuator.as_str(), v.param.as_str()), ("rudder", "kfb"));
        assert_eq!(v.values, [1.0, 1.25, 1.5, 1.75, 2.0]);
        assert_eq!(parse_vary("a.b=0.1..0.3:3").unwrap().values[2], 0.3);
        assert_eq!(parse_vary("a.b=3..4:1").unwrap().values, [3.0]);
        assert_eq!(parse_vary("a.b=1,2.5,-3").unwrap().values, [1.0, 2.5, -3.0]);
        for bad in [
            "a.b",
            "ab=1..2:3",
            "a.b=1..2",
            "a.b=1..2:0",
            "a.b=1..x:2",
            "a.b=1:2",
            "a.b=inf..1:2",
        ] {
            assert!(parse_vary(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn random_specs_parse_and_draws_are_a_function_of_seed_and_case() {
        let r = parse_random("rudder.je=normal:52,5,45..60").unwrap();
        assert_eq!(
            r.dist,
            Dist::Normal {
                mean: 52.0,
                sd: 5.0,
                clip: Some((45.0, 60.0))
            }
        );
        let u = parse_random("rudder.kpl=uniform:20..60").unwrap();
        assert_eq!(u.dist, Dist::Uniform { lo: 20.0, hi: 60.0 });
        for bad in [
            "a.b=uniform:2..1",
            "a.b=normal:1",
            "a.b=normal:1,-1",
            "a.b=beta:1,2",
            "a.b=uniform",
        ] {
            assert!(parse_random(bad).is_err(), "{bad}");
        }
        let rs = [r, u];
        assert_eq!(draws(&rs, 7, 3), draws(&rs, 7, 3));
        assert_ne!(draws(&rs, 7, 3), draws(&rs, 7, 4));
        assert_ne!(draws(&rs, 7, 3), draws(&rs, 8, 3));
        for j in 0..500 {
            let d = draws(&rs, 1, j);
            assert!(
                (45.0..=60.0).contains(&d[0]) && (20.0..60.0).contains(&d[1]),
                "{d:?}"
            );
        }
        // The clip is reached: a normal of SD 5 leaves [45, 60] now and then.
        assert!((0..500).any(|j| draws(&rs, 1, j)[0] == 45.0));
    }

    #[test]
    fn the_grid_is_every_combination_last_fastest() {
        let v = |x: &[f64]| Vary {
            actuator: "a".into(),
            param: "p".into(),
            values: x.to_vec(),
        };
        let g = grid(&[v(&[1.0, 2.0]), v(&[10.0, 20.0, 30.0])]);
        assert_eq!(g.len(), 6);
        assert_eq!(g[0], [1.0, 10.0]);
        assert_eq!(g[1], [1.0, 20.0]);
        assert_eq!(g[5], [2.0, 30.0]);
        assert_eq!(
            sim_args(&[v(&[0.0])], &[0.1 + 0.2]),
            "--set a.p=0.30000000000000004"
        );
    }
}
