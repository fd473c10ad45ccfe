//! Offline what-if and Monte Carlo sweeps of a rig (what `actemu sweep`
//! does, without its command line, thread pool or progress bar): the cases
//! of a grid of [`Vary`]s and Monte Carlo [`Random`] draws, one case run
//! offline in lockstep, and the summary table of every case.
//!
//! Each case is the rig file parsed afresh with its parameters set through
//! [`LoadedRig::set_param`], as `actemu sim --set` sets them, and run by the
//! same lockstep driver, so `actemu sim RIG --profile P <sim_args>` re-runs
//! any row bit for bit. A case depends only on its index (its draws come
//! from a generator seeded with the seed and that index), so the cases may
//! run in any order, on any number of threads.
//!
//! # Overview
//! - [`Vary::parse`], [`Random::parse`]: `A.PARAM=LO..HI:N` or `=V1,V2,…`;
//!   `A.PARAM=uniform:LO..HI` or `=normal:MEAN,SD[,LO..HI]`.
//! - [`Plan::new`]: every case's values, [`Plan::check_targets`] once on
//!   the loaded rig, [`Plan::sim_args`] for a row.
//! - [`Sweep::run_case`]: one case's [`ChannelMetrics`], optionally its
//!   per-tick CSV.
//! - [`write_summary`]: the table, one row per case in case order.
//!
//! # Example
//! ```
//! use actemu_runtime::sweep::{Plan, Sweep, Vary, write_summary};
//! use actemu_runtime::{profile, rig};
//! let path = std::path::Path::new("../../launch-configs/ema-rudder.toml");
//! let mut base = rig::load(path)?;
//! let plan = Plan::new(vec![Vary::parse("rudder.limits.max_deg=2,30")?], &[], None, 1)?;
//! plan.check_targets(&mut base)?;
//! let profile = profile::parse(path, "t,rudder.cmd\n0,0.1\n", &base.names())?;
//! let (rig_path, rig_text) = (path.into(), base.text.clone());
//! let sweep = Sweep { rig_path, rig_text, profile, ticks: 300, plan };
//! // A 2 deg command limit holds a 0.1 rad step short of its target.
//! assert!(sweep.run_case(0, None)?[0].peak_delta < 0.036);
//! let results: Vec<_> = (0..sweep.plan.cases.len()).map(|i| sweep.run_case(i, None)).collect();
//! let mut table = Vec::new();
//! write_summary(&mut table, &sweep.plan, &base.names(), base.seed, &results)?;
//! assert!(String::from_utf8(table)?.contains("--set rudder.limits.max_deg=30"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::num::ParseFloatError;
use std::path::{Path, PathBuf};

use actemu_core::{Rng, SinkError, SplitMix64, TickSink};

use crate::csvout::CsvSink;
use crate::metrics::{ChannelMetrics, RunMetrics};
use crate::profile::{self, Profile};
use crate::rig::{self, LoadedRig, RigErrors, SetParamError, split_param};

/// A parameter of every case: an actuator and one of its parameters as
/// [`LoadedRig::set_param`] takes them (`rudder` and `kpl`,
/// `limits.max_deg`, `failure.stuck.start_s`, …).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Target {
    /// The actuator's name.
    pub actuator: String,
    /// The parameter.
    pub param: String,
}

impl fmt::Display for Target {
    /// `actuator.param`, as the summary's header and `sim --set` write it.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}", self.actuator, self.param)
    }
}

/// Why a `--vary`, `--random` or `--monte-carlo` was refused. Display
/// names the option and the text as the command line wrote them, e.g.
/// `--vary rudder.kpl=1..2: a range needs its number of values: LO..HI:N`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SpecError {
    /// Not of the option's form.
    #[error("{option} {spec}: expected {usage}")]
    Usage {
        /// `--vary` or `--random`.
        option: &'static str,
        /// The text given.
        spec: String,
        /// The form expected.
        usage: &'static str,
    },
    /// The target has no `actuator.param` form.
    #[error(transparent)]
    Target(#[from] SetParamError),
    /// A `--vary` value that is not a number.
    #[error("--vary {spec}: {text:?} is not a number")]
    NotANumber {
        /// The text given.
        spec: String,
        /// The value's text.
        text: String,
        /// The parser's error.
        #[source]
        source: ParseFloatError,
    },
    /// A `--vary` value that is infinite or NaN.
    #[error("--vary {spec}: {text:?} is not finite")]
    NotFinite {
        /// The text given.
        spec: String,
        /// The value's text.
        text: String,
    },
    /// A `--random` number that is not a finite number.
    #[error("--random {spec}: {text:?} is not a finite number")]
    NotAFiniteNumber {
        /// The text given.
        spec: String,
        /// The number's text.
        text: String,
    },
    /// `LO..HI:N` with an N that is not a whole number >= 1.
    #[error("--vary {spec}: N must be a whole number >= 1 (got {text:?})")]
    Count {
        /// The text given.
        spec: String,
        /// N's text.
        text: String,
    },
    /// `LO..HI` without `:N`.
    #[error("--vary {spec}: a range needs its number of values: LO..HI:N")]
    NoCount {
        /// The text given.
        spec: String,
    },
    /// A `--random` range with LO > HI.
    #[error("--random {spec}: LO > HI")]
    Reversed {
        /// The text given.
        spec: String,
    },
    /// A normal distribution with SD < 0.
    #[error("--random {spec}: SD must be >= 0")]
    NegativeSd {
        /// The text given.
        spec: String,
    },
    /// `--monte-carlo 0`.
    #[error("--monte-carlo must be at least 1")]
    NoMonteCarloCases,
}

/// The target of `spec`'s `target` text.
fn target(target: &str) -> Result<Target, SpecError> {
    let (a, p) = split_param(target.trim())?;
    Ok(Target {
        actuator: a.to_string(),
        param: p.to_string(),
    })
}

/// One `--vary`: the target and its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    /// The actuator's name.
    pub actuator: String,
    /// The parameter, as [`LoadedRig::set_param`] takes it.
    pub param: String,
    /// The values, in order (never empty).
    pub values: Vec<f64>,
}

impl Vary {
    /// Parses `<actuator>.<param>=LO..HI:N` (N evenly spaced values from LO
    /// to HI, both ends exactly) or `<actuator>.<param>=V1,V2,…` (the
    /// values as given). The values must be finite.
    pub fn parse(s: &str) -> Result<Vary, SpecError> {
        let usage = |usage| SpecError::Usage {
            option: "--vary",
            spec: s.to_string(),
            usage,
        };
        let (t, spec) = s
            .split_once('=')
            .ok_or_else(|| usage("<actuator>.<param>=LO..HI:N"))?;
        let Target { actuator, param } = target(t)?;
        let num = |t: &str| -> Result<f64, SpecError> {
            let v: f64 = t.trim().parse().map_err(|source| SpecError::NotANumber {
                spec: s.to_string(),
                text: t.to_string(),
                source,
            })?;
            if !v.is_finite() {
                return Err(SpecError::NotFinite {
                    spec: s.to_string(),
                    text: t.to_string(),
                });
            }
            Ok(v)
        };
        let values = if let Some((range, n)) = spec.split_once(':') {
            let (lo, hi) = range.split_once("..").ok_or_else(|| usage("LO..HI:N"))?;
            let (lo, hi) = (num(lo)?, num(hi)?);
            let n: usize =
                n.trim()
                    .parse()
                    .ok()
                    .filter(|&n| n >= 1)
                    .ok_or_else(|| SpecError::Count {
                        spec: s.to_string(),
                        text: n.to_string(),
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
            return Err(SpecError::NoCount {
                spec: s.to_string(),
            });
        } else {
            spec.split(',').map(num).collect::<Result<Vec<f64>, _>>()?
        };
        Ok(Vary {
            actuator,
            param,
            values,
        })
    }
}

/// How a `--random` parameter is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Dist {
    /// Uniform in [lo, hi).
    Uniform {
        /// Lower end (included).
        lo: f64,
        /// Upper end (excluded).
        hi: f64,
    },
    /// Normal, clamped to `clip` if given.
    Normal {
        /// The mean.
        mean: f64,
        /// The standard deviation (>= 0).
        sd: f64,
        /// The range a draw is clamped to.
        clip: Option<(f64, f64)>,
    },
}

impl Dist {
    /// One draw from `rng`.
    pub fn draw(self, rng: &mut Rng) -> f64 {
        match self {
            Dist::Uniform { lo, hi } => lo + (hi - lo) * rng.uniform(),
            Dist::Normal { mean, sd, clip } => {
                let x = mean + sd * rng.gaussian();
                clip.map_or(x, |(lo, hi)| x.clamp(lo, hi))
            }
        }
    }

    /// A value the distribution can draw (`lo`, or the mean), with which
    /// [`Plan::check_targets`] checks the target.
    pub fn nominal(self) -> f64 {
        match self {
            Dist::Uniform { lo, .. } => lo,
            Dist::Normal { mean, .. } => mean,
        }
    }
}

/// One `--random`: the target and its distribution.
#[derive(Debug, Clone, PartialEq)]
pub struct Random {
    /// The actuator's name.
    pub actuator: String,
    /// The parameter, as [`LoadedRig::set_param`] takes it.
    pub param: String,
    /// How it is drawn.
    pub dist: Dist,
}

impl Random {
    /// Parses `<a>.<p>=uniform:LO..HI` or `<a>.<p>=normal:MEAN,SD[,LO..HI]`
    /// (the normal clamped to LO..HI if given); numbers finite, LO <= HI,
    /// SD >= 0.
    pub fn parse(s: &str) -> Result<Random, SpecError> {
        let usage = || SpecError::Usage {
            option: "--random",
            spec: s.to_string(),
            usage: "<actuator>.<param>=uniform:LO..HI or =normal:MEAN,SD[,LO..HI]",
        };
        let (t, spec) = s.split_once('=').ok_or_else(usage)?;
        let Target { actuator, param } = target(t)?;
        let num = |t: &str| -> Result<f64, SpecError> {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| SpecError::NotAFiniteNumber {
                    spec: s.to_string(),
                    text: t.to_string(),
                })
        };
        let range = |t: &str| -> Result<(f64, f64), SpecError> {
            let (lo, hi) = t.split_once("..").ok_or_else(usage)?;
            let (lo, hi) = (num(lo)?, num(hi)?);
            if lo > hi {
                return Err(SpecError::Reversed {
                    spec: s.to_string(),
                });
            }
            Ok((lo, hi))
        };
        let (kind, args) = spec.split_once(':').ok_or_else(usage)?;
        let dist = match kind.trim() {
            "uniform" => {
                let (lo, hi) = range(args)?;
                Dist::Uniform { lo, hi }
            }
            "normal" => {
                let parts: Vec<&str> = args.splitn(3, ',').collect();
                let (mean, sd) = match parts[..] {
                    [m, sd, ..] => (num(m)?, num(sd)?),
                    _ => return Err(usage()),
                };
                if sd < 0.0 {
                    return Err(SpecError::NegativeSd {
                        spec: s.to_string(),
                    });
                }
                let clip = parts.get(2).map(|r| range(r)).transpose()?;
                Dist::Normal { mean, sd, clip }
            }
            _ => return Err(usage()),
        };
        Ok(Random {
            actuator,
            param,
            dist,
        })
    }
}

/// The Monte Carlo draws of case `j`: a generator seeded from (seed, j),
/// one draw per [`Random`] in order.
pub fn draws(randoms: &[Random], seed: u64, j: u64) -> Vec<f64> {
    let mut mix = SplitMix64(seed ^ j.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut rng = Rng::seed_from(mix.next_u64());
    randoms.iter().map(|r| r.dist.draw(&mut rng)).collect()
}

/// Every combination of the values, the last [`Vary`] varying fastest.
pub fn grid(varies: &[Vary]) -> Vec<Vec<f64>> {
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

/// The cases of a sweep: which parameters each sets, and to what.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The parameters, in the order they are set: the [`Vary`]s, then the
    /// [`Random`]s.
    pub targets: Vec<Target>,
    /// A value for each target, one row per case: the grid, each grid case
    /// repeated for the Monte Carlo cases with their draws appended.
    pub cases: Vec<Vec<f64>>,
    /// A value the distribution of each target can take, with which
    /// [`Plan::check_targets`] checks it: the first value of a [`Vary`],
    /// [`Dist::nominal`] of a [`Random`].
    pub nominal: Vec<f64>,
}

/// A target [`Plan::check_targets`] refused. Display is the target; the
/// source says why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{target}")]
pub struct TargetError {
    /// The target.
    pub target: Target,
    /// Why it was refused (boxed: a target's error is rare, the
    /// `Result` common).
    #[source]
    pub error: Box<SetParamError>,
}

impl Plan {
    /// The grid of `varies` (every combination, the last fastest); with
    /// `monte_carlo = Some(n)`, each grid case is repeated for the Monte
    /// Carlo cases `j = 0..n`, with [`draws`]`(randoms, seed, j)` appended
    /// (the same draws for every grid case: common random numbers).
    ///
    /// # Errors
    /// [`SpecError::NoMonteCarloCases`] for `Some(0)`.
    pub fn new(
        varies: Vec<Vary>,
        randoms: &[Random],
        monte_carlo: Option<usize>,
        seed: u64,
    ) -> Result<Plan, SpecError> {
        let mut cases = grid(&varies);
        if let Some(n) = monte_carlo {
            if n == 0 {
                return Err(SpecError::NoMonteCarloCases);
            }
            cases = cases
                .into_iter()
                .flat_map(|c| {
                    (0..n as u64).map(move |j| {
                        let mut c = c.clone();
                        c.extend(draws(randoms, seed, j));
                        c
                    })
                })
                .collect();
        }
        let (mut targets, mut nominal) = (Vec::new(), Vec::new());
        for v in varies {
            nominal.push(v.values[0]);
            targets.push(Target {
                actuator: v.actuator,
                param: v.param,
            });
        }
        for r in randoms {
            nominal.push(r.dist.nominal());
            targets.push(Target {
                actuator: r.actuator.clone(),
                param: r.param.clone(),
            });
        }
        Ok(Plan {
            targets,
            cases,
            nominal,
        })
    }

    /// Sets every target to its nominal value on `rig`, in order, so that
    /// a misspelt actuator or parameter, or a limit or failure the rig file
    /// lacks, fails once here rather than in every case. A value the
    /// target refuses ([`SetParamError::is_value_error`]) is not an error
    /// here: it is that case's. `rig` is left with the values that were
    /// accepted; give it a rig you do not run.
    pub fn check_targets(&self, rig: &mut LoadedRig) -> Result<(), TargetError> {
        for (t, &x) in self.targets.iter().zip(&self.nominal) {
            match rig.set_param(&t.actuator, &t.param, x) {
                Ok(()) => {}
                Err(e) if e.is_value_error() => {}
                Err(error) => {
                    return Err(TargetError {
                        target: t.clone(),
                        error: Box::new(error),
                    });
                }
            }
        }
        Ok(())
    }

    /// The `sim` arguments that re-run case `i`: `--set A.P=V` for each
    /// target, the value as Rust prints an `f64` (shortest text that reads
    /// back to the same bits).
    pub fn sim_args(&self, i: usize) -> String {
        self.targets
            .iter()
            .zip(&self.cases[i])
            .map(|(t, x)| format!("--set {t}={x}"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// Why one case did not run (its row's `error` cell).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaseError {
    /// The rig text did not load.
    #[error("{0}")]
    Rig(RigErrors),
    /// A parameter refused the case's value.
    #[error("{0}")]
    Set(SetParamError),
    /// The per-run CSV could not be created.
    #[error("creating {}: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The per-run CSV could not be written.
    #[error("{0}")]
    Write(std::io::Error),
    /// A sink of the run failed.
    #[error("{0}")]
    Sink(SinkError),
}

/// A sweep ready to run: the rig file's text, the profile, the run length
/// and the cases.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The rig file (names it in errors; model files are found relative to
    /// it).
    pub rig_path: PathBuf,
    /// The rig file's text, parsed afresh for every case.
    pub rig_text: String,
    /// The input profile of every case.
    pub profile: Profile,
    /// Ticks per run.
    pub ticks: u64,
    /// The cases.
    pub plan: Plan,
}

impl Sweep {
    /// Runs case `i`: the rig text parsed afresh, the case's parameters set
    /// in target order, [`Sweep::ticks`] ticks from the profile in
    /// lockstep; with `csv`, every tick also written there (the columns of
    /// `sim --out`). Safe to call from many threads at once.
    ///
    /// # Errors
    /// The case's [`CaseError`]; the other cases are not affected.
    pub fn run_case(&self, i: usize, csv: Option<&Path>) -> Result<Vec<ChannelMetrics>, CaseError> {
        let mut rig = rig::parse(&self.rig_path, &self.rig_text).map_err(CaseError::Rig)?;
        for (t, &x) in self.plan.targets.iter().zip(&self.plan.cases[i]) {
            rig.set_param(&t.actuator, &t.param, x)
                .map_err(CaseError::Set)?;
        }
        let mut sim = rig.lockstep();
        let mut stager = profile::Stager::new(&self.profile, rig.actuators.len(), rig.dt_s);
        let mut metrics = RunMetrics::new(rig.actuators.len(), rig.dt_s);
        let mut log = match csv {
            Some(p) => {
                let f = File::create(p).map_err(|source| CaseError::Create {
                    path: p.to_path_buf(),
                    source,
                })?;
                Some(
                    CsvSink::new(BufWriter::new(f), &rig.names(), rig.dt_s)
                        .map_err(CaseError::Write)?,
                )
            }
            None => None,
        };
        let mut sinks: Vec<&mut dyn TickSink> = vec![&mut metrics];
        if let Some(l) = &mut log {
            sinks.push(l);
        }
        sim.run_from(&mut stager, &mut sinks, Some(self.ticks), None, &mut |_| {})
            .map_err(CaseError::Sink)?;
        drop(sinks);
        if let Some(l) = log {
            l.finish().map_err(CaseError::Write)?;
        }
        Ok(metrics.finish())
    }
}

/// Writes the summary CSV of `plan`'s cases and their `results` (in case
/// order): `run`, the targets, `seed` (the rig's), the
/// [`ChannelMetrics::COLUMNS`] of every actuator of `names`, `sim_args`,
/// `error` (empty, or the case's error quoted as RFC 4180 quotes). Returns
/// how many cases failed.
pub fn write_summary<E: fmt::Display>(
    mut out: impl Write,
    plan: &Plan,
    names: &[String],
    seed: u64,
    results: &[Result<Vec<ChannelMetrics>, E>],
) -> std::io::Result<usize> {
    let mut h = vec!["run".to_string()];
    h.extend(plan.targets.iter().map(|t| t.to_string()));
    h.push("seed".into());
    for n in names {
        h.extend(ChannelMetrics::COLUMNS.iter().map(|c| format!("{n}.{c}")));
    }
    h.push("sim_args".into());
    h.push("error".into());
    writeln!(out, "{}", h.join(","))?;
    let mut failed = 0;
    for (i, (case, r)) in plan.cases.iter().zip(results).enumerate() {
        let mut row = vec![i.to_string()];
        row.extend(case.iter().map(|x| x.to_string()));
        row.push(seed.to_string());
        match r {
            Ok(m) => {
                for c in m {
                    row.extend(c.values().iter().map(|v| v.to_string()));
                }
                row.push(plan.sim_args(i));
                row.push(String::new());
            }
            Err(e) => {
                failed += 1;
                row.extend(std::iter::repeat_n(
                    String::new(),
                    names.len() * ChannelMetrics::COLUMNS.len(),
                ));
                row.push(plan.sim_args(i));
                // The one free-text cell: quoted, as RFC 4180 says.
                let e = e.to_string();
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
        let v = Vary::parse("rudder.kfb=1..2:5").unwrap();
        assert_eq!((v.actuator.as_str(), v.param.as_str()), ("rudder", "kfb"));
        assert_eq!(v.values, [1.0, 1.25, 1.5, 1.75, 2.0]);
        assert_eq!(Vary::parse("a.b=0.1..0.3:3").unwrap().values[2], 0.3);
        assert_eq!(Vary::parse("a.b=3..4:1").unwrap().values, [3.0]);
        assert_eq!(
            Vary::parse("a.b=1,2.5,-3").unwrap().values,
            [1.0, 2.5, -3.0]
        );
        let v = Vary::parse("rudder.failure.stuck.start_s=0.1,0.2").unwrap();
        assert_eq!(v.param, "failure.stuck.start_s");
        for bad in [
            "a.b",
            "ab=1..2:3",
            "a.b=1..2",
            "a.b=1..2:0",
            "a.b=1..x:2",
            "a.b=1:2",
            "a.b=inf..1:2",
        ] {
            assert!(Vary::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(
            Vary::parse("rudder.kpl=1..2").unwrap_err().to_string(),
            "--vary rudder.kpl=1..2: a range needs its number of values: LO..HI:N"
        );
    }

    #[test]
    fn random_specs_parse_and_draws_are_a_function_of_seed_and_case() {
        let r = Random::parse("rudder.je=normal:52,5,45..60").unwrap();
        assert_eq!(
            r.dist,
            Dist::Normal {
                mean: 52.0,
                sd: 5.0,
                clip: Some((45.0, 60.0))
            }
        );
        let u = Random::parse("rudder.kpl=uniform:20..60").unwrap();
        assert_eq!(u.dist, Dist::Uniform { lo: 20.0, hi: 60.0 });
        for bad in [
            "a.b=uniform:2..1",
            "a.b=normal:1",
            "a.b=normal:1,-1",
            "a.b=beta:1,2",
            "a.b=uniform",
        ] {
            assert!(Random::parse(bad).is_err(), "{bad}");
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
        let plan = Plan::new(vec![v(&[0.1 + 0.2])], &[], None, 1).unwrap();
        assert_eq!(plan.sim_args(0), "--set a.p=0.30000000000000004");
    }

    #[test]
    fn monte_carlo_cases_repeat_each_grid_case_with_the_same_draws() {
        let v = Vary::parse("rudder.limits.max_deg=20,30").unwrap();
        let r = Random::parse("rudder.failure.stuck.start_s=uniform:0.05..0.15").unwrap();
        let plan = Plan::new(vec![v], std::slice::from_ref(&r), Some(3), 9).unwrap();
        assert_eq!(plan.cases.len(), 6);
        assert_eq!(plan.nominal, [20.0, 0.05]);
        assert_eq!(plan.cases[1][1], draws(std::slice::from_ref(&r), 9, 1)[0]);
        assert_eq!(plan.cases[1][1], plan.cases[4][1]);
        assert_eq!(plan.cases[4][0], 30.0);
        assert_eq!(
            Plan::new(vec![], &[r], Some(0), 1).unwrap_err(),
            SpecError::NoMonteCarloCases
        );
    }

    #[test]
    fn check_targets_refuses_a_target_not_a_value() {
        let path = Path::new("../../launch-configs/ema-rudder.toml");
        let mut rig = rig::load(path).unwrap();
        let plan = |s: &str| Plan::new(vec![Vary::parse(s).unwrap()], &[], None, 1).unwrap();
        // A value out of range is the case's error, not the sweep's.
        plan("rudder.limits.max_deg=400,20")
            .check_targets(&mut rig)
            .unwrap();
        let e = plan("rudder.failure.drift.rate_rad_s=0.1")
            .check_targets(&mut rig)
            .unwrap_err();
        assert_eq!(e.target.to_string(), "rudder.failure.drift.rate_rad_s");
        assert!(
            matches!(*e.error, SetParamError::Unavailable { .. }),
            "{e:?}"
        );
        let e = plan("rudder.limits.top_deg=1")
            .check_targets(&mut rig)
            .unwrap_err();
        assert!(e.error.to_string().contains("limits.min_rad"), "{e:?}");
    }
}
