//! A data set (title, comments, parameters, compensator), its validation, and
//! the built model.

use std::fmt;
use std::path::PathBuf;

use actemu_lti::StateSpace;
use nalgebra::Complex;

use crate::build::{self, Core, Hinge, Stiffness};
use crate::params::{ActuatorKind, ActuatorParams, Compensator, Rule};
use crate::physical::PhysicalSite;

/// Where a data set came from, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Source {
    /// The file it was read from.
    pub path: PathBuf,
    /// 1-based line of the `ACTUATOR INPUT DATA` id line.
    pub line: usize,
    /// 1-based line of each parameter row, in `kind.specs()` order.
    pub param_lines: Vec<usize>,
    /// 1-based line of the compensator row.
    pub compensator_line: usize,
}

/// One actuator data set: what a Flixan `.Inp` file holds for one title.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorData {
    /// The title (unique within a file).
    pub title: String,
    /// Comment lines, without the leading `!`.
    pub comments: Vec<String>,
    /// The parameters.
    pub params: ActuatorParams,
    /// The compensator C(s).
    pub compensator: Compensator,
    /// Where it was read from, if from a file.
    pub source: Option<Source>,
}

/// A non-physical value in a data set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{place}{title}: {what} {expectation} (got {})", show_value(*value))]
pub struct ValidationError {
    /// `path:line: ` of the offending row, or empty.
    pub place: String,
    /// The data set title.
    pub title: String,
    /// The parameter symbol (or compensator coefficient).
    pub what: String,
    /// What the value must be.
    pub expectation: &'static str,
    /// The value found.
    pub value: f64,
}

/// A value as a message shows it: `1e300`, not its 301 digits.
fn show_value(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && a.is_finite() && !(1e-6..1e16).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl ActuatorData {
    /// The actuator type.
    pub fn kind(&self) -> ActuatorKind {
        self.params.kind()
    }

    /// Rejects non-physical data: non-positive inertias, stiffnesses, arms,
    /// time constants, gear ratios and loop gains; negative dampings and
    /// springs; bad compensator coefficients. The error names the file and
    /// line of the row when the data came from a file.
    pub fn validate(&self) -> Result<(), ValidationError> {
        let place = |line: Option<usize>| match (&self.source, line) {
            (Some(s), Some(l)) => format!("{}:{}: ", s.path.display(), l),
            _ => String::new(),
        };
        let specs = self.kind().specs();
        for (i, (spec, value)) in specs.iter().zip(self.params.values()).enumerate() {
            if !spec.rule.admits(value) {
                let line = self.source.as_ref().map(|s| s.param_lines[i]);
                return Err(ValidationError {
                    place: place(line),
                    title: self.title.clone(),
                    what: spec.symbol.to_string(),
                    expectation: spec.rule.expectation(),
                    value,
                });
            }
        }
        if let Err((coef, expectation, value)) = self.compensator.check() {
            let line = self.source.as_ref().map(|s| s.compensator_line);
            return Err(ValidationError {
                place: place(line),
                title: self.title.clone(),
                what: format!("C(s) {coef}"),
                expectation,
                value,
            });
        }
        Ok(())
    }

    /// Validates the data and builds the continuous model.
    ///
    /// # Errors
    /// A [`ValidationError`] if [`validate`](Self::validate) refuses the
    /// data, or if values that are each valid but extreme (an arm of 1e300
    /// ft, an inertia of 1e-320) make a model that cannot be used: a
    /// non-finite matrix entry, an entry beyond ±[`MAX_MATRIX_ENTRY`], or
    /// eigenvalues that do not compute. The error then names the parameter
    /// (or compensator coefficient) to blame, with its row: the first, most
    /// extreme first, whose replacement by 1 makes the model build, else the
    /// most extreme one.
    pub fn build(&self) -> Result<ActuatorModel, ValidationError> {
        self.validate()?;
        match parts(&self.params, &self.compensator) {
            Ok(p) => Ok(ActuatorModel {
                data: self.clone(),
                ss: p.ss,
                float_ss: p.float_ss,
                physical: p.sites,
                delta_state: p.delta,
                delta_dot_state: p.delta_dot,
                stiffness: p.stiffness,
                hinge: p.hinge,
                eigenvalues: p.eigenvalues,
                coupled_eigenvalues: p.coupled_eigenvalues,
            }),
            Err(why) => Err(self.unbuildable(why)),
        }
    }

    /// The error for data that validates but does not build: blames the
    /// parameter whose taming (replacing it by 1) fixes the build, trying the
    /// most extreme values (largest |ln |v||) first.
    fn unbuildable(&self, why: Unbuildable) -> ValidationError {
        let specs = self.kind().specs();
        let values = self.params.values();
        let comp = comp_coefs(&self.compensator);
        // (index, |ln|v||): parameters 0..n, then compensator coefficients.
        let mut order: Vec<(usize, f64)> = values
            .iter()
            .zip(specs)
            .map(|(v, spec)| (*v, spec.rule != Rule::Flag))
            .chain(comp.iter().map(|(_, v)| (*v, true)))
            .enumerate()
            .filter(|(_, (v, tamable))| *tamable && *v != 0.0)
            .map(|(i, (v, _))| (i, v.abs().ln().abs()))
            .collect();
        order.sort_by(|a, b| b.1.total_cmp(&a.1));
        let tamed = |i: usize| {
            if i < values.len() {
                let mut v = values.clone();
                v[i] = 1.0;
                let p = ActuatorParams::from_values(self.kind(), &v).expect("one value per spec");
                parts(&p, &self.compensator).is_ok()
            } else {
                parts(
                    &self.params,
                    &comp_with(&self.compensator, i - values.len(), 1.0),
                )
                .is_ok()
            }
        };
        let blamed = order
            .iter()
            .map(|(i, _)| *i)
            .find(|&i| tamed(i))
            .or(order.first().map(|(i, _)| *i));
        let place = |line: Option<usize>| match (&self.source, line) {
            (Some(s), Some(l)) => format!("{}:{}: ", s.path.display(), l),
            _ => String::new(),
        };
        let (what, line, value) = match blamed {
            Some(i) if i < values.len() => (
                specs[i].symbol.to_string(),
                self.source.as_ref().map(|s| s.param_lines[i]),
                values[i],
            ),
            Some(i) => {
                let (coef, v) = comp[i - values.len()];
                (
                    format!("C(s) {coef}"),
                    self.source.as_ref().map(|s| s.compensator_line),
                    v,
                )
            }
            // Every value is 0 or a flag: nothing to blame but the set.
            None => (
                "the data set".to_string(),
                self.source.as_ref().map(|s| s.line),
                f64::NAN,
            ),
        };
        ValidationError {
            place: place(line),
            title: self.title.clone(),
            what,
            expectation: why.expectation(),
            value,
        }
    }
}

/// The largest magnitude an entry of a built model's A, B, C or D may have.
/// The seed's stiffest model (hydraulic, lb/ft²) reaches about 1e7; beyond
/// 1e100 products in the analysis and the ZOH (A², A·dt, LU pivots) would
/// overflow or lose all precision, so such a model is refused as
/// ill-conditioned rather than built.
pub const MAX_MATRIX_ENTRY: f64 = 1e100;

/// Why validated data did not build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Unbuildable {
    NonFinite,
    TooLarge,
    Eigenvalues,
}

impl Unbuildable {
    fn expectation(self) -> &'static str {
        match self {
            Unbuildable::NonFinite => {
                "is out of range: the model's matrices come out non-finite (give a physical value)"
            }
            Unbuildable::TooLarge => {
                "is out of range: a matrix entry of the model exceeds 1e100 in magnitude, ill-conditioned (give a physical value)"
            }
            Unbuildable::Eigenvalues => {
                "is out of range: the model's eigenvalues cannot be computed, ill-conditioned (give a physical value)"
            }
        }
    }
}

/// Everything [`ActuatorData::build`] computes.
struct Parts {
    ss: StateSpace,
    sites: Vec<PhysicalSite>,
    float_ss: StateSpace,
    delta: usize,
    delta_dot: usize,
    stiffness: Option<Stiffness>,
    hinge: Hinge,
    eigenvalues: Vec<Complex<f64>>,
    coupled_eigenvalues: Vec<Complex<f64>>,
}

fn parts(params: &ActuatorParams, comp: &Compensator) -> Result<Parts, Unbuildable> {
    let (core, hinge, stiffness): (Core, Hinge, Option<Stiffness>) = match params {
        ActuatorParams::Simple(p) => (
            build::simple(p),
            Hinge {
                inertia: p.jl,
                damping: p.bg,
                spring: p.kg,
            },
            Some(Stiffness::series(p.kact, p.klod, p.kbck)),
        ),
        ActuatorParams::HydraulicA(p) => (
            build::hydraulic_a(p),
            Hinge {
                inertia: p.ie,
                damping: p.fv,
                spring: p.ksp,
            },
            None,
        ),
        ActuatorParams::HydraulicB(p) => (
            build::hydraulic_b(p),
            Hinge {
                inertia: p.ie,
                damping: p.be,
                spring: p.kb,
            },
            Some(Stiffness { kt: p.kt, kl: p.kl }),
        ),
        ActuatorParams::EmaA(p) => (
            build::ema_a(p),
            Hinge {
                inertia: p.je,
                damping: p.fv,
                spring: p.ksp,
            },
            None,
        ),
        ActuatorParams::EmaB(p) => (
            build::ema_b(p),
            Hinge {
                inertia: p.je,
                damping: p.be,
                spring: p.kg,
            },
            Some(Stiffness::series(p.kact, p.klod, p.kbck)),
        ),
    };
    if let Some(k) = stiffness {
        // KT/KL is printed and enters the sensor equations.
        if !(k.kt.is_finite() && k.kl.is_finite() && (k.kt / k.kl).is_finite()) {
            return Err(Unbuildable::NonFinite);
        }
    }
    let build::Assembled {
        ss,
        delta,
        delta_dot,
        sites,
    } = build::assemble(core, comp).map_err(|_| Unbuildable::NonFinite)?;
    let float_ss =
        build::float_variant(&ss, delta, delta_dot, hinge).map_err(|_| Unbuildable::NonFinite)?;
    for sys in [&ss, &float_ss] {
        let entries = sys.a().iter().chain(sys.b().iter());
        if entries
            .chain(sys.c().iter())
            .chain(sys.d().iter())
            .any(|v| v.abs() > MAX_MATRIX_ENTRY)
        {
            return Err(Unbuildable::TooLarge);
        }
    }
    let eigenvalues = sorted_eigenvalues(&ss).ok_or(Unbuildable::Eigenvalues)?;
    let dead = decoupled(&ss);
    let coupled_eigenvalues = if dead.is_empty() {
        eigenvalues.clone()
    } else {
        sorted_eigenvalues(&without(&ss, &dead)).ok_or(Unbuildable::Eigenvalues)?
    };
    Ok(Parts {
        ss,
        sites,
        float_ss,
        delta,
        delta_dot,
        stiffness,
        hinge,
        eigenvalues,
        coupled_eigenvalues,
    })
}

/// The compensator's coefficients, named as in [`Compensator::check`].
fn comp_coefs(c: &Compensator) -> Vec<(&'static str, f64)> {
    match *c {
        Compensator::None => vec![],
        Compensator::FirstOrder { tau_n_s, tau_d_s } => {
            vec![("tau_n", tau_n_s), ("tau_d", tau_d_s)]
        }
        Compensator::SecondOrder {
            zeta_n,
            wn_rad_s,
            zeta_d,
            wd_rad_s,
        } => vec![
            ("zeta_n", zeta_n),
            ("wn", wn_rad_s),
            ("zeta_d", zeta_d),
            ("wd", wd_rad_s),
        ],
    }
}

/// `c` with its coefficient `i` (in [`comp_coefs`] order) set to `v`.
fn comp_with(c: &Compensator, i: usize, v: f64) -> Compensator {
    let mut c = *c;
    match &mut c {
        Compensator::None => {}
        Compensator::FirstOrder { tau_n_s, tau_d_s } => *[tau_n_s, tau_d_s][i] = v,
        Compensator::SecondOrder {
            zeta_n,
            wn_rad_s,
            zeta_d,
            wd_rad_s,
        } => *[zeta_n, wn_rad_s, zeta_d, wd_rad_s][i] = v,
    }
    c
}

/// A built actuator model: the continuous state space with inputs
/// `[δc (rad), TL]` and outputs `[δ (rad), δ̇ (rad/s), δ̈ (rad/s²)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorModel {
    /// The data set it was built from.
    pub data: ActuatorData,
    /// The nominal continuous system.
    pub ss: StateSpace,
    /// The float (zero actuator torque) variant on the same state vector:
    /// the load moves only under TL against the hinge spring and damping.
    pub float_ss: StateSpace,
    /// Where the physical mode's non-linearities act in this model's
    /// equations (the hinge's aside: every model has them along TL).
    pub physical: Vec<PhysicalSite>,
    /// Index of δ in the state vector.
    pub delta_state: usize,
    /// Index of δ̇ in the state vector.
    pub delta_dot_state: usize,
    /// The derived stiffnesses KT, KL (simple, hydraulic B and EMA B models).
    pub stiffness: Option<Stiffness>,
    /// The hinge (load) inertia, damping and spring.
    pub hinge: Hinge,
    /// The eigenvalues of A, computed (and checked) once by the build.
    eigenvalues: Vec<Complex<f64>>,
    /// The eigenvalues of the coupled part of A.
    coupled_eigenvalues: Vec<Complex<f64>>,
}

/// The model is unstable: the eigenvalues with a non-negative real part.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct UnstableError {
    /// The data set title.
    pub title: String,
    /// The unstable eigenvalues (Re ≥ 0).
    pub eigenvalues: Vec<Complex<f64>>,
}

impl fmt::Display for UnstableError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "model \"{}\" is unstable: eigenvalues", self.title)?;
        for (i, e) in self.eigenvalues.iter().enumerate() {
            let sep = if i == 0 { " " } else { ", " };
            write!(f, "{sep}{:.4}{:+.4}j", e.re, e.im)?;
        }
        write!(f, " have a non-negative real part")
    }
}

impl ActuatorModel {
    /// The data set title.
    pub fn title(&self) -> &str {
        &self.data.title
    }

    /// The actuator type.
    pub fn kind(&self) -> ActuatorKind {
        self.data.kind()
    }

    /// The eigenvalues of A, sorted by real part then imaginary part
    /// (computed by [`ActuatorData::build`], which refuses a model whose
    /// eigenvalues do not compute).
    pub fn eigenvalues(&self) -> Vec<Complex<f64>> {
        self.eigenvalues.clone()
    }

    /// States nothing depends on: their columns of A and C are zero, so they
    /// integrate without ever reaching an output (for example the position
    /// error integral of an EMA B set whose integral gain Ki is 0). Each
    /// contributes an eigenvalue at 0 that is not an instability of the
    /// actuator.
    pub fn decoupled_states(&self) -> Vec<usize> {
        decoupled(&self.ss)
    }

    /// The eigenvalues of the coupled part of A (A without its
    /// [decoupled states](Self::decoupled_states)), which decide stability.
    pub fn coupled_eigenvalues(&self) -> Vec<Complex<f64>> {
        self.coupled_eigenvalues.clone()
    }

    /// The model without its [decoupled states](Self::decoupled_states):
    /// the same input/output behaviour, with a regular A where the full one
    /// is singular only because of them. Analysis (DC gain, bandwidth, step
    /// response) uses this.
    pub fn coupled_system(&self) -> StateSpace {
        without(&self.ss, &self.decoupled_states())
    }

    /// True if every eigenvalue of A has a negative real part.
    pub fn is_stable(&self) -> bool {
        self.require_stable().is_ok()
    }

    /// Errors with the unstable eigenvalues if the model is not
    /// asymptotically stable (judged on the [coupled
    /// eigenvalues](Self::coupled_eigenvalues)). The seed's own "TVC Engine Actuator Example" is
    /// unstable (about +11 ± 170j rad/s).
    pub fn require_stable(&self) -> Result<(), UnstableError> {
        let unstable: Vec<_> = self
            .coupled_eigenvalues()
            .into_iter()
            .filter(|e| e.re >= 0.0)
            .collect();
        if unstable.is_empty() {
            Ok(())
        } else {
            Err(UnstableError {
                title: self.data.title.clone(),
                eigenvalues: unstable,
            })
        }
    }
}

/// The eigenvalues of `ss`'s A by the bounded, balanced real Schur
/// iteration of `actemu-lti`, sorted by real part then imaginary part;
/// `None` if it does not converge.
fn sorted_eigenvalues(ss: &StateSpace) -> Option<Vec<Complex<f64>>> {
    let mut e = ss.eigenvalues().ok()?;
    e.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    Some(e)
}

/// The states whose columns of A and C are zero.
fn decoupled(ss: &StateSpace) -> Vec<usize> {
    let (a, c) = (ss.a(), ss.c());
    (0..a.ncols())
        .filter(|&j| {
            a.column(j)
                .iter()
                .chain(c.column(j).iter())
                .all(|v| *v == 0.0)
        })
        .collect()
}

/// `ss` without the states `dead`.
fn without(ss: &StateSpace, dead: &[usize]) -> StateSpace {
    if dead.is_empty() {
        return ss.clone();
    }
    let keep: Vec<usize> = (0..ss.n_states()).filter(|j| !dead.contains(j)).collect();
    StateSpace::new(
        ss.a().select_rows(&keep).select_columns(&keep),
        ss.b().select_rows(&keep),
        ss.c().select_columns(&keep),
        ss.d().clone(),
    )
    .and_then(|r| {
        r.with_names(
            keep.iter().map(|&j| ss.state_names()[j].clone()).collect(),
            ss.input_names().to_vec(),
            ss.output_names().to_vec(),
        )
    })
    // A sub-system of a valid system: finite entries, matching names.
    .unwrap_or_else(|_| ss.clone())
}
