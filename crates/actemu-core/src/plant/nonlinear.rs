//! The non-linear physical mode (first step): the model's continuous
//! equations `ẋ = Ax + B[δc, TL − Tf(δ̇)]` integrated over each rig step in
//! `n` fixed sub-steps, with the non-linear terms re-evaluated at every
//! sub-step.
//!
//! Each sub-step is the exact solution of the linear part over `h = dt/n`
//! with the non-linear input held (an exponential integrator): with every
//! non-linearity off, `n` sub-steps of `e^{Ah}` are `e^{A·dt}` and the mode
//! reproduces the exact ZOH linear model up to rounding, whatever `n` is.
//! The sub-steps exist for the non-linearities: over one sub-step the
//! fastest mode may turn by at most [`MAX_SUBSTEP_PHASE`] (`h·|λ|max ≤ 0.5`,
//! `|λ|max` the largest of the eigenvalue moduli of `A` and the linearised
//! rate of the non-linear terms), so a term held over a sub-step sees a
//! state that moved little, and the held friction (a stiff damper inside its
//! band) stays stable.
//!
//! The one non-linearity so far is Coulomb friction at the hinge,
//! `Tf = Tc·sat(δ̇/v)`: a torque opposing the load's rate, acting where the
//! load torque TL acts (every model's hinge equation has `+TL`), with the
//! sign function made linear inside a small rate band `v` so the load can
//! stop (no chatter about δ̇ = 0).

use actemu_lti::{StateSpace, ZohError};

/// The largest `h·|λ|max` a sub-step may have.
pub const MAX_SUBSTEP_PHASE: f64 = 0.5;

/// The most sub-steps per rig step a model may need; more is refused.
pub const MAX_SUBSTEPS: usize = 10_000;

/// The optional non-linearities of the physical mode; the default is all off.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Nonlinearities {
    /// Coulomb friction torque at the hinge, `Tc` (the model's torque unit,
    /// ft-lb); 0 is off.
    pub hinge_coulomb: f64,
    /// The rate band `v` (rad/s) inside which the friction is linear in δ̇,
    /// `Tc·δ̇/v`; must be > 0 when the friction is on.
    pub hinge_coulomb_band: f64,
}

/// The parameters of [`Nonlinearities`] by name, with what each is: the
/// rig file's `[actuator.physical]` keys and `sweep --vary` names are these.
const PARAMETERS: &[(&str, &str)] = &[
    (
        "hinge_coulomb",
        "Coulomb friction torque at the hinge (ft-lb); 0 is off",
    ),
    (
        "hinge_coulomb_band",
        "rate band inside which the hinge friction is linear in δ̇ (rad/s)",
    ),
];

impl Nonlinearities {
    /// Every parameter's name and a one-line description, in a fixed order.
    pub fn parameters() -> &'static [(&'static str, &'static str)] {
        PARAMETERS
    }

    /// The field a parameter name stands for.
    fn field_mut(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "hinge_coulomb" => &mut self.hinge_coulomb,
            "hinge_coulomb_band" => &mut self.hinge_coulomb_band,
            _ => return None,
        })
    }

    /// Sets the parameter `key` (a name of [`parameters`](Self::parameters));
    /// an unknown name is refused with the list of known ones. Values are
    /// range-checked when the plant is built, where the model is known.
    pub fn set(&mut self, key: &str, value: f64) -> Result<(), NonlinearError> {
        match self.field_mut(key) {
            Some(f) => {
                *f = value;
                Ok(())
            }
            None => Err(NonlinearError::UnknownParameter(key.to_string())),
        }
    }

    /// The value of the parameter `key`, or `None` for an unknown name.
    pub fn get(&self, key: &str) -> Option<f64> {
        let mut copy = *self;
        copy.field_mut(key).map(|f| *f)
    }

    /// True when every non-linearity is off.
    pub fn all_off(&self) -> bool {
        self.hinge_coulomb == 0.0
    }

    /// The hinge friction torque at rate `rate`.
    #[inline(always)]
    fn friction(&self, rate: f64) -> f64 {
        if self.hinge_coulomb == 0.0 {
            0.0
        } else {
            self.hinge_coulomb * (rate / self.hinge_coulomb_band).clamp(-1.0, 1.0)
        }
    }
}

/// Why a [`NonlinearPlant`] cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NonlinearError {
    /// The model is not `[δc, TL]` in, `[δ, δ̇, δ̈, …]` out.
    #[error("the model has {inputs} inputs and {outputs} outputs, expected 2 ([δc, TL]) and ≥ 3")]
    Shape {
        /// Inputs found.
        inputs: usize,
        /// Outputs found.
        outputs: usize,
    },
    /// A state index is out of range.
    #[error("state index {got} is out of range (model has {n_states} states)")]
    StateIndex {
        /// The index given.
        got: usize,
        /// The number of states.
        n_states: usize,
    },
    /// The sample time is not finite and positive.
    #[error("dt_s must be finite and > 0 (got {0})")]
    Dt(f64),
    /// A non-linearity parameter is out of range.
    #[error("{field} must be {expectation} (got {value})")]
    Parameter {
        /// The parameter.
        field: &'static str,
        /// What it must be.
        expectation: &'static str,
        /// The value given.
        value: f64,
    },
    /// A parameter name that [`Nonlinearities::parameters`] does not list.
    #[error("unknown physical-mode parameter {0:?} (known: {known})", known = known_parameters())]
    UnknownParameter(String),
    /// The eigenvalues of A do not compute.
    #[error("the eigenvalues of A do not compute")]
    Eigen,
    /// Resolving the stiffest mode needs more than [`MAX_SUBSTEPS`].
    #[error(
        "resolving |λ|max = {lambda_max:.3e} rad/s at dt = {dt_s} s needs {needed} sub-steps (at most {MAX_SUBSTEPS})"
    )]
    TooStiff {
        /// The rate to resolve (rad/s).
        lambda_max: f64,
        /// The rig step.
        dt_s: f64,
        /// Sub-steps it would take.
        needed: f64,
    },
    /// The sub-step does not discretize.
    #[error("cannot discretize the sub-step: {0}")]
    Zoh(#[from] ZohError),
}

fn known_parameters() -> String {
    PARAMETERS
        .iter()
        .map(|(k, _)| *k)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The sub-step count for a rig step `dt_s` and a fastest rate
/// `lambda_max` (rad/s): the least `n ≥ 1` with
/// `(dt/n)·λmax ≤` [`MAX_SUBSTEP_PHASE`].
pub fn substep_count(dt_s: f64, lambda_max: f64) -> Result<usize, NonlinearError> {
    let needed = (dt_s * lambda_max / MAX_SUBSTEP_PHASE).ceil().max(1.0);
    if needed.is_nan() || needed > MAX_SUBSTEPS as f64 {
        return Err(NonlinearError::TooStiff {
            lambda_max,
            dt_s,
            needed,
        });
    }
    Ok(needed as usize)
}

/// One actuator in the non-linear physical mode, ready to step; the state
/// starts at zero.
///
/// # Real-time
/// [`step`](Self::step) is allocation-free and lock-free, O(n·n²) for `n`
/// sub-steps, and deterministic (a fixed sequence of floating-point
/// operations).
#[derive(Debug, Clone)]
pub struct NonlinearPlant {
    n: usize,
    substeps: usize,
    dt_s: f64,
    lambda_max: f64,
    delta_state: usize,
    delta_dot_state: usize,
    nl: Nonlinearities,
    /// Row-major `e^{Ah}` (n·n), then `∫e^{As}ds·B` (n·2).
    phi: Vec<f64>,
    gamma: Vec<f64>,
    /// Row-major C (3·n) and D (3·2) of the outputs `[δ, δ̇, δ̈]`.
    c: Vec<f64>,
    d: Vec<f64>,
    x: Vec<f64>,
    next: Vec<f64>,
}

impl NonlinearPlant {
    /// Builds the stepper for the continuous model `sys` (inputs `[δc, TL]`,
    /// outputs `[δ, δ̇, δ̈, …]`; only the first three outputs are stepped) at
    /// rig step `dt_s`, with δ̇ at state `delta_dot_state`.
    ///
    /// The sub-step count is [`substep_count`] of the largest eigenvalue
    /// modulus of A and, with the hinge friction on, its linearised rate
    /// `Tc·|B[δ̇, TL]|/v` (the damping rate of the friction inside its band).
    pub fn new(
        sys: &StateSpace,
        dt_s: f64,
        delta_state: usize,
        delta_dot_state: usize,
        nl: Nonlinearities,
    ) -> Result<NonlinearPlant, NonlinearError> {
        let n = sys.n_states();
        if sys.n_inputs() != 2 || sys.n_outputs() < 3 {
            return Err(NonlinearError::Shape {
                inputs: sys.n_inputs(),
                outputs: sys.n_outputs(),
            });
        }
        for got in [delta_state, delta_dot_state] {
            if got >= n {
                return Err(NonlinearError::StateIndex { got, n_states: n });
            }
        }
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(NonlinearError::Dt(dt_s));
        }
        if !(nl.hinge_coulomb.is_finite() && nl.hinge_coulomb >= 0.0) {
            return Err(NonlinearError::Parameter {
                field: "hinge_coulomb",
                expectation: "finite and ≥ 0",
                value: nl.hinge_coulomb,
            });
        }
        if nl.hinge_coulomb > 0.0
            && !(nl.hinge_coulomb_band.is_finite() && nl.hinge_coulomb_band > 0.0)
        {
            return Err(NonlinearError::Parameter {
                field: "hinge_coulomb_band",
                expectation: "finite and > 0 when hinge_coulomb is on",
                value: nl.hinge_coulomb_band,
            });
        }
        let rho = sys
            .eigenvalues()
            .map_err(|_| NonlinearError::Eigen)?
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max);
        let friction_rate = if nl.hinge_coulomb > 0.0 {
            nl.hinge_coulomb * sys.b()[(delta_dot_state, 1)].abs() / nl.hinge_coulomb_band
        } else {
            0.0
        };
        let lambda_max = rho.max(friction_rate);
        let substeps = substep_count(dt_s, lambda_max)?;
        let sub = sys.discretize(dt_s / substeps as f64)?;
        let row_major = |m: &actemu_lti::DMatrix<f64>, rows: usize| -> Vec<f64> {
            (0..rows)
                .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
                .collect()
        };
        Ok(NonlinearPlant {
            n,
            substeps,
            dt_s,
            lambda_max,
            delta_state,
            delta_dot_state,
            nl,
            phi: row_major(sub.phi(), n),
            gamma: row_major(sub.gamma(), n),
            c: row_major(sys.c(), 3),
            d: row_major(sys.d(), 3),
            x: vec![0.0; n],
            next: vec![0.0; n],
        })
    }

    /// Advances one rig step with the input `u = [δc, TL]` held, and returns
    /// `[δ, δ̇, δ̈]` at its end (δ̈ with the friction torque of the end state).
    pub fn step(&mut self, u: [f64; 2]) -> [f64; 3] {
        let n = self.n;
        for _ in 0..self.substeps {
            let tl = u[1] - self.nl.friction(self.x[self.delta_dot_state]);
            for i in 0..n {
                let mut acc = self.gamma[2 * i] * u[0] + self.gamma[2 * i + 1] * tl;
                for (p, x) in self.phi[i * n..(i + 1) * n].iter().zip(&self.x) {
                    acc += p * x;
                }
                self.next[i] = acc;
            }
            std::mem::swap(&mut self.x, &mut self.next);
        }
        let tl = u[1] - self.nl.friction(self.x[self.delta_dot_state]);
        let mut y = [0.0; 3];
        for (r, yr) in y.iter_mut().enumerate() {
            let mut acc = self.d[2 * r] * u[0] + self.d[2 * r + 1] * tl;
            for (cj, x) in self.c[r * n..(r + 1) * n].iter().zip(&self.x) {
                acc += cj * x;
            }
            *yr = acc;
        }
        y
    }

    /// Sub-steps per rig step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// The rate the sub-step count resolves (rad/s): the largest eigenvalue
    /// modulus of A or the friction's linearised rate.
    pub fn lambda_max(&self) -> f64 {
        self.lambda_max
    }

    /// The rig step (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The non-linearities in force.
    pub fn nonlinearities(&self) -> Nonlinearities {
        self.nl
    }

    /// The state vector.
    pub fn state(&self) -> &[f64] {
        &self.x
    }

    /// δ (rad).
    pub fn delta(&self) -> f64 {
        self.x[self.delta_state]
    }

    /// δ̇ (rad/s).
    pub fn delta_dot(&self) -> f64 {
        self.x[self.delta_dot_state]
    }

    /// The state vector, to set it: a rig's initial conditions, the plant
    /// guard's restart, or the state carried between the nominal and the
    /// float plant when a `float` failure starts or ends.
    pub fn state_mut(&mut self) -> &mut [f64] {
        &mut self.x
    }

    /// Sets δ and δ̇ in the state (a `stuck` latch or a mechanical stop).
    pub fn set_delta(&mut self, delta: f64, delta_dot: f64) {
        self.x[self.delta_state] = delta;
        self.x[self.delta_dot_state] = delta_dot;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use actemu_lti::DMatrix;

    /// A bare load `J·δ̈ = TL − Tf(δ̇)`: states [δ, δ̇].
    fn inertia(j: f64) -> StateSpace {
        StateSpace::new(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.0 / j]),
            DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]),
            DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0 / j]),
        )
        .unwrap()
    }

    #[test]
    fn substep_count_resolves_the_fastest_rate() {
        assert_eq!(substep_count(1e-3, 0.0).unwrap(), 1);
        assert_eq!(substep_count(1e-3, 500.0).unwrap(), 1);
        assert_eq!(substep_count(1e-3, 501.0).unwrap(), 2);
        assert_eq!(substep_count(1e-3, 12_000.0).unwrap(), 24);
        assert!(matches!(
            substep_count(1e-3, 1e12),
            Err(NonlinearError::TooStiff { .. })
        ));
    }

    #[test]
    fn coulomb_friction_holds_a_load_below_it_and_subtracts_above_it() {
        let (j, tc, band, dt) = (2.0, 10.0, 1e-3, 1e-3);
        let nl = Nonlinearities {
            hinge_coulomb: tc,
            hinge_coulomb_band: band,
        };
        // Below the friction torque the load only creeps, at the band's
        // equilibrium rate band·TL/Tc.
        let mut p = NonlinearPlant::new(&inertia(j), dt, 0, 1, nl).unwrap();
        assert_eq!(p.substeps(), 10); // Tc/(J·v) = 5000 rad/s
        for _ in 0..1000 {
            p.step([0.0, 5.0]);
        }
        assert!(
            (p.delta_dot() - band * 0.5).abs() < 1e-9,
            "{}",
            p.delta_dot()
        );
        // Above it the load accelerates at (TL − Tc)/J, exactly once past
        // the band.
        let mut p = NonlinearPlant::new(&inertia(j), dt, 0, 1, nl).unwrap();
        let mut y = [0.0; 3];
        for _ in 0..1000 {
            y = p.step([0.0, 30.0]);
        }
        assert!((y[2] - 10.0).abs() < 1e-12, "δ̈ = {}", y[2]);
        let mut lin =
            NonlinearPlant::new(&inertia(j), dt, 0, 1, Nonlinearities::default()).unwrap();
        let mut yl = [0.0; 3];
        for _ in 0..1000 {
            yl = lin.step([0.0, 30.0]);
        }
        assert!((yl[1] - 15.0).abs() < 1e-9);
        assert!((y[1] - 10.0).abs() < 1e-3, "δ̇ = {}", y[1]);
    }

    #[test]
    fn parameters_set_and_get_by_name() {
        let mut nl = Nonlinearities::default();
        for (k, _) in Nonlinearities::parameters() {
            nl.set(k, 0.25).unwrap();
            assert_eq!(nl.get(k), Some(0.25), "{k}");
        }
        let e = nl.set("hinge_colomb", 1.0).unwrap_err();
        assert!(e.to_string().contains("hinge_coulomb_band"), "{e}");
        assert_eq!(nl.get("nope"), None);
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let nl = Nonlinearities {
            hinge_coulomb: 1.0,
            hinge_coulomb_band: 0.0,
        };
        let e = NonlinearPlant::new(&inertia(1.0), 1e-3, 0, 1, nl).unwrap_err();
        assert!(e.to_string().contains("hinge_coulomb_band"), "{e}");
        let e =
            NonlinearPlant::new(&inertia(1.0), 1e-3, 0, 2, Nonlinearities::default()).unwrap_err();
        assert!(matches!(e, NonlinearError::StateIndex { got: 2, .. }));
    }
}
