//! A data set (title, comments, parameters, compensator), its validation, and
//! the built model.

use std::fmt;
use std::path::PathBuf;

use actemu_lti::StateSpace;
use nalgebra::Complex;

use crate::build::{self, Assembled, Core, Hinge, Stiffness};
use crate::params::{ActuatorKind, ActuatorParams, Compensator};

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
#[error("{place}{title}: {what} {expectation} (got {value})")]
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
    pub fn build(&self) -> Result<ActuatorModel, ValidationError> {
        self.validate()?;
        let (core, hinge, stiffness): (Core, Hinge, Option<Stiffness>) = match &self.params {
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
        let Assembled {
            ss,
            delta,
            delta_dot,
        } = build::assemble(core, &self.compensator);
        let float_ss = build::float_variant(&ss, delta, delta_dot, hinge);
        Ok(ActuatorModel {
            data: self.clone(),
            ss,
            float_ss,
            delta_state: delta,
            delta_dot_state: delta_dot,
            stiffness,
            hinge,
        })
    }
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
    /// Index of δ in the state vector.
    pub delta_state: usize,
    /// Index of δ̇ in the state vector.
    pub delta_dot_state: usize,
    /// The derived stiffnesses KT, KL (simple, hydraulic B and EMA B models).
    pub stiffness: Option<Stiffness>,
    /// The hinge (load) inertia, damping and spring.
    pub hinge: Hinge,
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

    /// The eigenvalues of A, sorted by real part then imaginary part.
    pub fn eigenvalues(&self) -> Vec<Complex<f64>> {
        sorted_eigenvalues(self.ss.a())
    }

    /// States nothing depends on: their columns of A and C are zero, so they
    /// integrate without ever reaching an output (for example the position
    /// error integral of an EMA B set whose integral gain Ki is 0). Each
    /// contributes an eigenvalue at 0 that is not an instability of the
    /// actuator.
    pub fn decoupled_states(&self) -> Vec<usize> {
        let (a, c) = (self.ss.a(), self.ss.c());
        (0..a.ncols())
            .filter(|&j| {
                a.column(j)
                    .iter()
                    .chain(c.column(j).iter())
                    .all(|v| *v == 0.0)
            })
            .collect()
    }

    /// The eigenvalues of the coupled part of A (A without its
    /// [decoupled states](Self::decoupled_states)), which decide stability.
    pub fn coupled_eigenvalues(&self) -> Vec<Complex<f64>> {
        let dead = self.decoupled_states();
        if dead.is_empty() {
            return self.eigenvalues();
        }
        let keep: Vec<usize> = (0..self.ss.n_states())
            .filter(|j| !dead.contains(j))
            .collect();
        let a = self.ss.a().select_rows(&keep).select_columns(&keep);
        sorted_eigenvalues(&a)
    }

    /// The model without its [decoupled states](Self::decoupled_states):
    /// the same input/output behaviour, with a regular A where the full one
    /// is singular only because of them. Analysis (DC gain, bandwidth, step
    /// response) uses this.
    pub fn coupled_system(&self) -> StateSpace {
        let dead = self.decoupled_states();
        if dead.is_empty() {
            return self.ss.clone();
        }
        let keep: Vec<usize> = (0..self.ss.n_states())
            .filter(|j| !dead.contains(j))
            .collect();
        let ss = &self.ss;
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
        .expect("a sub-system of a valid system")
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

fn sorted_eigenvalues(a: &actemu_lti::DMatrix<f64>) -> Vec<Complex<f64>> {
    let mut e: Vec<Complex<f64>> = a.complex_eigenvalues().iter().copied().collect();
    e.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
    e
}
