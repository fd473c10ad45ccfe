//! The non-linear physical mode: the model's continuous equations
//! `ẋ = Ax + B·[δc, TL] + Σk col_k·w_k(x, u)` integrated over each rig step in
//! `n` fixed sub-steps, where each non-linearity is a [`Site`]: a scalar
//! correction `w_k` to the linear model, injected into ẋ along the column
//! `col_k` (the model's physical entry point of that term), and re-evaluated
//! at every sub-step.
//!
//! Each sub-step is the exact solution of the linear part over `h = dt/n`
//! with the inputs and the corrections held (an exponential integrator): the
//! injection columns are discretized with the sub-step exactly, as extra
//! columns of B (`Γw = ∫e^{As}ds·col`). With every correction zero, `n`
//! sub-steps of `e^{Ah}` are `e^{A·dt}` and the mode reproduces the exact ZOH
//! linear model up to rounding, whatever `n` is. The sub-steps exist for the
//! non-linearities: over one sub-step the fastest mode may turn by at most
//! [`MAX_SUBSTEP_PHASE`] (`h·|λ|max ≤ 0.5`, `|λ|max` the largest of the
//! eigenvalue moduli of `A` and the linearised loop rate of each correction,
//! `|r·col|` times its slope), so a correction held over a sub-step sees a
//! state that moved little, and a held friction stays stable.
//!
//! The laws ([`Law`]) a site can have, with `s = r·x + q·u (+ Σ p_j·w_j)` its
//! signal:
//! - a saturation `w = clamp(s, −L, L) − s` (an amplifier or valve limit);
//! - a dead zone `w = −clamp(s, −b, b)` (a backlash on a spring deflection);
//! - Coulomb friction `w = −T·clamp(s/v, −1, 1)` on a rate (the sign made
//!   linear inside a small rate band `v`, so the rate can come to rest);
//! - static friction with stiction (the seed's `Gimbal` function): stuck
//!   below a rate threshold while the driving torque is under the static
//!   torque (acceleration 0, the rate reset to 0), else `w = −T·sign(rate)`;
//! - a bound on a signal of the state (a relief valve), applied after each
//!   sub-step by moving the state along the column.
//!
//! Which sites a model has and where they enter is the model's business
//! (the models crate exposes them from its build; the runtime's
//! `physical_plant` maps them here). The hinge sites every model has (a
//! torque along the TL column) are built here, by [`hinge_sites`].

use actemu_lti::{DMatrix, StateSpace, ZohError};

/// The largest `h·|λ|max` a sub-step may have.
pub const MAX_SUBSTEP_PHASE: f64 = 0.5;

/// The most sub-steps per rig step a model may need; more is refused.
pub const MAX_SUBSTEPS: usize = 10_000;

/// The optional non-linearities of the physical mode, by parameter; the
/// default is all off (every parameter 0). Which model types offer which
/// parameter is the model's business (see the README's table); a parameter
/// a model does not have is refused with [`NonlinearError::Unavailable`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Nonlinearities {
    /// Coulomb friction torque at the hinge, `Tc` (the model's torque unit,
    /// ft-lb); 0 is off. Every model type.
    pub hinge_coulomb: f64,
    /// The rate band `v` (rad/s) inside which the hinge friction is linear
    /// in δ̇, `Tc·δ̇/v`; must be > 0 when the friction is on.
    pub hinge_coulomb_band: f64,
    /// Static (stiction) friction torque at the gimbal/hinge (ft-lb), the
    /// seed's `Gimbal` function `Tst`; 0 is off. Every model type.
    pub gimbal_static_friction_ft_lb: f64,
    /// The rate (rad/s) below which the gimbal may stick; 0 is automatic
    /// (twice the rate change the static torque makes in one sub-step, the
    /// least that catches every zero crossing).
    pub gimbal_stiction_rate_rad_s: f64,
    /// The amplifier current limit (A); 0 is off. EMA-B: the controller
    /// output vi drives a current amplifier, `|Kamp·vi| ≤ I`. EMA-A: the
    /// motor current `(Vo − Kemf·Θ̇)/Rm`.
    pub current_limit_a: f64,
    /// The current amplifier gain Kamp (A/V) of EMA-B (the seed's Simulink
    /// `Kamp`); must be > 0 with `current_limit_a`.
    pub amp_gain_a_per_v: f64,
    /// The amplifier voltage limit (V); 0 is off. EMA-A: the amplifier output
    /// Vo. EMA-B: the controller output vi (the motor voltage command).
    pub voltage_limit_v: f64,
    /// Motor Coulomb friction `Kc` (ft-lb), `Kc·sign(μ̇)` (EMA-B eq. 4.3.5.3,
    /// the Simulink `KcImp`; EMA-A on Θ̇); 0 is off.
    pub motor_coulomb_ft_lb: f64,
    /// The rate band (rad/s) inside which the motor friction is linear;
    /// must be > 0 with `motor_coulomb_ft_lb`.
    pub motor_coulomb_band_rad_s: f64,
    /// Screw/shaft static friction torque (ft-lb) on the screw rate θ̇
    /// (EMA-B), with the `Gimbal` stiction logic; 0 is off.
    pub screw_static_friction_ft_lb: f64,
    /// The screw rate (rad/s) below which it may stick; 0 is automatic.
    pub screw_stiction_rate_rad_s: f64,
    /// Gear backlash (rad): the total play of the gear deflection
    /// `ε = μ/Ngr − θ` (EMA-B), a dead band `|ε| ≤ play/2` with no gear
    /// torque; 0 is off.
    pub gear_backlash_rad: f64,
    /// Valve maximum flow (ft³/s) of hydraulic A, `|Qv| ≤ Qmax`; 0 is off.
    pub valve_max_flow_ft3_s: f64,
    /// Relief pressure (lb/ft²) of hydraulic A, `|PL| ≤ Prelief`; 0 is off.
    pub relief_pressure_lb_ft2: f64,
    /// Maximum ram rate (ft/s) of hydraulic B, its valve flow limit (the
    /// data set has no piston area); 0 is off.
    pub ram_max_rate_ft_s: f64,
    /// Relief force (lb) of hydraulic B, `|FL| ≤ Frelief` (its pressure
    /// relief without a piston area); 0 is off.
    pub relief_force_lb: f64,
    /// Maximum piston rate (ft/s) of the simple model, `|ẋp| ≤ v`; 0 is off.
    pub piston_max_rate_ft_s: f64,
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
    (
        "gimbal_static_friction_ft_lb",
        "static friction at the gimbal with stiction (ft-lb); 0 is off",
    ),
    (
        "gimbal_stiction_rate_rad_s",
        "gimbal rate below which it may stick (rad/s); 0 is automatic",
    ),
    (
        "current_limit_a",
        "amplifier current limit (A; EMA-A, EMA-B); 0 is off",
    ),
    (
        "amp_gain_a_per_v",
        "current amplifier gain Kamp (A/V; EMA-B)",
    ),
    (
        "voltage_limit_v",
        "amplifier voltage limit (V; EMA-A Vo, EMA-B vi); 0 is off",
    ),
    (
        "motor_coulomb_ft_lb",
        "motor Coulomb friction Kc·sign(motor rate) (ft-lb; EMA-A, EMA-B); 0 is off",
    ),
    (
        "motor_coulomb_band_rad_s",
        "rate band inside which the motor friction is linear (rad/s)",
    ),
    (
        "screw_static_friction_ft_lb",
        "screw/shaft static friction with stiction (ft-lb; EMA-B); 0 is off",
    ),
    (
        "screw_stiction_rate_rad_s",
        "screw rate below which it may stick (rad/s); 0 is automatic",
    ),
    (
        "gear_backlash_rad",
        "gear backlash, total play of μ/Ngr − θ (rad; EMA-B); 0 is off",
    ),
    (
        "valve_max_flow_ft3_s",
        "valve maximum flow (ft^3/s; hydraulic A); 0 is off",
    ),
    (
        "relief_pressure_lb_ft2",
        "relief pressure on PL (lb/ft^2; hydraulic A); 0 is off",
    ),
    (
        "ram_max_rate_ft_s",
        "maximum ram rate, the valve flow limit (ft/s; hydraulic B); 0 is off",
    ),
    (
        "relief_force_lb",
        "relief force on the ram FL (lb; hydraulic B); 0 is off",
    ),
    (
        "piston_max_rate_ft_s",
        "maximum piston rate (ft/s; simple); 0 is off",
    ),
];

/// The parameters that switch a non-linearity on (the others qualify one).
const SWITCHES: &[&str] = &[
    "hinge_coulomb",
    "gimbal_static_friction_ft_lb",
    "current_limit_a",
    "voltage_limit_v",
    "motor_coulomb_ft_lb",
    "screw_static_friction_ft_lb",
    "gear_backlash_rad",
    "valve_max_flow_ft3_s",
    "relief_pressure_lb_ft2",
    "ram_max_rate_ft_s",
    "relief_force_lb",
    "piston_max_rate_ft_s",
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
            "gimbal_static_friction_ft_lb" => &mut self.gimbal_static_friction_ft_lb,
            "gimbal_stiction_rate_rad_s" => &mut self.gimbal_stiction_rate_rad_s,
            "current_limit_a" => &mut self.current_limit_a,
            "amp_gain_a_per_v" => &mut self.amp_gain_a_per_v,
            "voltage_limit_v" => &mut self.voltage_limit_v,
            "motor_coulomb_ft_lb" => &mut self.motor_coulomb_ft_lb,
            "motor_coulomb_band_rad_s" => &mut self.motor_coulomb_band_rad_s,
            "screw_static_friction_ft_lb" => &mut self.screw_static_friction_ft_lb,
            "screw_stiction_rate_rad_s" => &mut self.screw_stiction_rate_rad_s,
            "gear_backlash_rad" => &mut self.gear_backlash_rad,
            "valve_max_flow_ft3_s" => &mut self.valve_max_flow_ft3_s,
            "relief_pressure_lb_ft2" => &mut self.relief_pressure_lb_ft2,
            "ram_max_rate_ft_s" => &mut self.ram_max_rate_ft_s,
            "relief_force_lb" => &mut self.relief_force_lb,
            "piston_max_rate_ft_s" => &mut self.piston_max_rate_ft_s,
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

    /// All off but the parameters named in `pairs`, set in order by
    /// [`set`](Self::set).
    pub fn from_pairs(pairs: &[(&str, f64)]) -> Result<Nonlinearities, NonlinearError> {
        let mut nl = Nonlinearities::default();
        for (k, v) in pairs {
            nl.set(k, *v)?;
        }
        Ok(nl)
    }

    /// The value of the parameter `key`, or `None` for an unknown name.
    pub fn get(&self, key: &str) -> Option<f64> {
        let mut copy = *self;
        copy.field_mut(key).map(|f| *f)
    }

    /// True when every non-linearity is off.
    pub fn all_off(&self) -> bool {
        self.switched_on().next().is_none()
    }

    /// The parameters that switch a non-linearity on and are not 0, with
    /// their values, in [`parameters`](Self::parameters) order.
    pub fn switched_on(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        SWITCHES
            .iter()
            .map(|k| (*k, self.get(k).unwrap_or(0.0)))
            .filter(|(_, v)| *v != 0.0)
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
    /// A site's signal or column does not have one entry per state, or it
    /// refers to a later site.
    #[error("site {site}: {what} has the wrong length or order for a {n_states}-state model")]
    SiteShape {
        /// The site's parameter name.
        site: &'static str,
        /// What is wrong.
        what: &'static str,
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
    /// A parameter the model type does not have (its equations have no such
    /// element).
    #[error("physical-mode parameter {parameter} is not available for the {model_type} model type")]
    Unavailable {
        /// The parameter.
        parameter: &'static str,
        /// The model type (`ema-b`, `hydraulic-a`, …).
        model_type: &'static str,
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

/// What a [`Site`] does with its signal `s`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Law {
    /// `w = clamp(s, −limit, limit) − s`.
    Saturation {
        /// The limit, > 0.
        limit: f64,
    },
    /// `w = −clamp(s, −half_width, half_width)`: no spring inside the band.
    DeadZone {
        /// Half the dead band, > 0.
        half_width: f64,
    },
    /// `w = −torque·clamp(s/band, −1, 1)` on a rate signal.
    Coulomb {
        /// The friction torque, > 0.
        torque: f64,
        /// The rate band where the friction is linear, > 0.
        band: f64,
    },
    /// Static friction with stiction on the rate state `rate_state` (the
    /// seed's `Gimbal` function): below `rate_threshold`, stuck while the
    /// driving torque `Tin` is at most `torque` (`w = −Tin`, so the
    /// acceleration is 0, and the rate is reset to 0), else breaking away
    /// with `w = −torque·sign(Tin)`; above the threshold
    /// `w = −torque·sign(rate)`. The column must have a non-zero entry on
    /// the rate state (the torque-to-acceleration factor 1/J). The driving
    /// torque is the rate row of `A·x + B·u` plus the earlier sites'
    /// corrections, divided by that entry.
    Stiction {
        /// The static torque, > 0.
        torque: f64,
        /// The stick threshold (rad/s), ≥ 0; raised to the automatic
        /// least (twice the rate change of `torque` over one sub-step).
        rate_threshold: f64,
        /// The rate state.
        rate_state: usize,
    },
    /// After each sub-step, `|s| ≤ limit` is enforced by moving the state
    /// along the column (`x += col·(clamp(s) − s)/(r·col)`); the signal must
    /// have no input or site terms and `r·col ≠ 0`.
    Bound {
        /// The bound, > 0.
        limit: f64,
    },
}

/// One non-linearity: a signal `s = r·x + q·u + Σ p_j·w_j` (over the
/// earlier sites `j`), a [`Law`] and the column along which its correction
/// `w` enters ẋ.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    /// The parameter that switches it on (errors and diagnostics name it).
    pub name: &'static str,
    /// What it does.
    pub law: Law,
    /// `r`, one entry per state.
    pub signal_state: Vec<f64>,
    /// `q`, on `[δc, TL]`.
    pub signal_input: [f64; 2],
    /// `(j, p_j)`: earlier sites' corrections in the signal.
    pub signal_sites: Vec<(usize, f64)>,
    /// The column of ẋ per unit of `w`, one entry per state.
    pub column: Vec<f64>,
}

/// The hinge sites every model has, from the parameters in `nl`: Coulomb
/// friction and static friction (stiction) acting where the load torque TL
/// acts (every model's hinge equation has `+TL`: the column is B's TL
/// column) on the rate δ̇ at `delta_dot_state`.
pub fn hinge_sites(
    sys: &StateSpace,
    delta_dot_state: usize,
    nl: &Nonlinearities,
) -> Result<Vec<Site>, NonlinearError> {
    let n = sys.n_states();
    if sys.n_inputs() != 2 {
        return Err(NonlinearError::Shape {
            inputs: sys.n_inputs(),
            outputs: sys.n_outputs(),
        });
    }
    if delta_dot_state >= n {
        return Err(NonlinearError::StateIndex {
            got: delta_dot_state,
            n_states: n,
        });
    }
    let column: Vec<f64> = (0..n).map(|i| sys.b()[(i, 1)]).collect();
    let mut rate = vec![0.0; n];
    rate[delta_dot_state] = 1.0;
    let mut sites = Vec::new();
    if nl.hinge_coulomb != 0.0 {
        sites.push(Site {
            name: "hinge_coulomb",
            law: Law::Coulomb {
                torque: positive_parameter("hinge_coulomb", nl.hinge_coulomb)?,
                band: positive_with(
                    "hinge_coulomb_band",
                    nl.hinge_coulomb_band,
                    "finite and > 0 when hinge_coulomb is on",
                )?,
            },
            signal_state: rate.clone(),
            signal_input: [0.0; 2],
            signal_sites: vec![],
            column: column.clone(),
        });
    }
    if nl.gimbal_static_friction_ft_lb != 0.0 {
        sites.push(Site {
            name: "gimbal_static_friction_ft_lb",
            law: Law::Stiction {
                torque: positive_parameter(
                    "gimbal_static_friction_ft_lb",
                    nl.gimbal_static_friction_ft_lb,
                )?,
                rate_threshold: non_negative(
                    "gimbal_stiction_rate_rad_s",
                    nl.gimbal_stiction_rate_rad_s,
                )?,
                rate_state: delta_dot_state,
            },
            signal_state: rate,
            signal_input: [0.0; 2],
            signal_sites: vec![],
            column,
        });
    }
    Ok(sites)
}

/// `value` if it is finite and > 0, else the [`NonlinearError::Parameter`]
/// naming `field`.
pub fn positive_parameter(field: &'static str, value: f64) -> Result<f64, NonlinearError> {
    positive_with(field, value, "finite and > 0 (0 is off)")
}

fn positive_with(
    field: &'static str,
    value: f64,
    expectation: &'static str,
) -> Result<f64, NonlinearError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(NonlinearError::Parameter {
            field,
            expectation,
            value,
        })
    }
}

fn non_negative(field: &'static str, value: f64) -> Result<f64, NonlinearError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(NonlinearError::Parameter {
            field,
            expectation: "finite and ≥ 0 (0 is automatic)",
            value,
        })
    }
}

/// A [`Site`] with an injected correction, ready to evaluate.
#[derive(Debug, Clone)]
struct Injected {
    law: Law,
    r: Vec<f64>,
    q: [f64; 2],
    p: Vec<(usize, f64)>,
    /// The column's entry on δ̇: what the correction adds to the δ̈ output.
    out: f64,
    /// Stiction: the driving torque `Tin` as `drive_x·x + drive_u·u +
    /// Σ drive_w[j]·w[j]` (with the rate's own term left out, see `eval`),
    /// and the stick threshold.
    drive_x: Vec<f64>,
    drive_u: [f64; 2],
    drive_w: Vec<f64>,
    threshold: f64,
}

impl Injected {
    /// The torque that would accelerate a stiction site's rate state at
    /// rest: the rate row of `A·x + B·u` and the earlier corrections, the
    /// rate's own (damping) term left out.
    #[inline(always)]
    fn driving_torque(&self, x: &[f64], u: [f64; 2], w: &[f64], rate_state: usize) -> f64 {
        let mut tin = dot(&self.drive_x, x) - self.drive_x[rate_state] * x[rate_state]
            + self.drive_u[0] * u[0]
            + self.drive_u[1] * u[1];
        for (j, dw) in self.drive_w.iter().enumerate() {
            tin += dw * w[j];
        }
        tin
    }
}

/// A [`Law::Bound`] site.
#[derive(Debug, Clone)]
struct Bounded {
    r: Vec<f64>,
    limit: f64,
    /// `col/(r·col)`.
    shift: Vec<f64>,
}

/// One actuator in the non-linear physical mode, ready to step; the state
/// starts at zero.
///
/// # Real-time
/// [`step`](Self::step) is allocation-free and lock-free, O(n·(n² + m·n))
/// for `n` sub-steps and `m` sites, and deterministic (a fixed sequence of
/// floating-point operations).
#[derive(Debug, Clone)]
pub struct NonlinearPlant {
    n: usize,
    substeps: usize,
    dt_s: f64,
    lambda_max: f64,
    delta_state: usize,
    delta_dot_state: usize,
    nl: Nonlinearities,
    names: Vec<&'static str>,
    sites: Vec<Injected>,
    bounds: Vec<Bounded>,
    /// Row-major `e^{Ah}` (n·n), `∫e^{As}ds·B` (n·2) and `∫e^{As}ds·col`
    /// (n·m, one column per injected site).
    phi: Vec<f64>,
    gamma: Vec<f64>,
    gamma_w: Vec<f64>,
    /// Row-major C (3·n) and D (3·2) of the outputs `[δ, δ̇, δ̈]`.
    c: Vec<f64>,
    d: Vec<f64>,
    x: Vec<f64>,
    next: Vec<f64>,
    w: Vec<f64>,
    stuck: Vec<bool>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| p * q).sum()
}

/// Evaluates every injected site's correction into `w` at the state `x`.
/// With `settle`, a stuck stiction site resets its rate state to 0 (the
/// seed's `Rvel`) and says so in `stuck`, which is how the sub-steps use
/// it; the outputs evaluate without touching the state.
#[inline(always)]
fn eval(
    sites: &[Injected],
    x: &mut [f64],
    u: [f64; 2],
    w: &mut [f64],
    stuck: &mut [bool],
    settle: bool,
) {
    for k in 0..sites.len() {
        stuck[k] = false;
        let s = &sites[k];
        let sig = || {
            let mut acc = dot(&s.r, x) + s.q[0] * u[0] + s.q[1] * u[1];
            for &(j, p) in &s.p {
                acc += p * w[j];
            }
            acc
        };
        w[k] = match s.law {
            Law::Saturation { limit } => {
                let v = sig();
                v.clamp(-limit, limit) - v
            }
            Law::DeadZone { half_width } => -sig().clamp(-half_width, half_width),
            Law::Coulomb { torque, band } => -torque * (sig() / band).clamp(-1.0, 1.0),
            Law::Stiction {
                torque, rate_state, ..
            } => {
                let rate = x[rate_state];
                if rate.abs() < s.threshold {
                    // Not moving much: the torque that would accelerate the
                    // load at rest (the rate's own damping term left out).
                    let tin = s.driving_torque(x, u, w, rate_state);
                    if tin.abs() <= torque {
                        // Stop the motion: no acceleration, rate reset to 0.
                        if settle {
                            x[rate_state] = 0.0;
                            stuck[k] = true;
                        }
                        -tin
                    } else {
                        // Exceeds stiction, start moving against it.
                        -torque * tin.signum()
                    }
                } else {
                    // Fast enough: friction torque resists the motion.
                    -torque * rate.signum()
                }
            }
            Law::Bound { .. } => 0.0,
        };
    }
}

impl NonlinearPlant {
    /// Builds the stepper for the continuous model `sys` (inputs `[δc, TL]`,
    /// outputs `[δ, δ̇, δ̈, …]`; only the first three outputs are stepped) at
    /// rig step `dt_s`, with δ at `delta_state`, δ̇ at `delta_dot_state`, and
    /// only the hinge non-linearities of `nl` ([`hinge_sites`]); any other
    /// parameter switched on is [`NonlinearError::Unavailable`] (it needs the
    /// model's physical sites: see [`with_sites`](Self::with_sites)).
    pub fn new(
        sys: &StateSpace,
        dt_s: f64,
        delta_state: usize,
        delta_dot_state: usize,
        nl: Nonlinearities,
    ) -> Result<NonlinearPlant, NonlinearError> {
        if let Some((parameter, _)) = nl
            .switched_on()
            .find(|(k, _)| !matches!(*k, "hinge_coulomb" | "gimbal_static_friction_ft_lb"))
        {
            return Err(NonlinearError::Unavailable {
                parameter,
                model_type: "bare state-space",
            });
        }
        let sites = hinge_sites(sys, delta_dot_state, &nl)?;
        Self::with_sites(sys, dt_s, delta_state, delta_dot_state, nl, sites)
    }

    /// [`new`](Self::new) with the sites given (in evaluation order: a
    /// site's signal may use the corrections of earlier sites, and a
    /// stiction site's driving torque includes them). `nl` is only recorded
    /// ([`nonlinearities`](Self::nonlinearities)).
    ///
    /// The sub-step count is [`substep_count`] of the largest eigenvalue
    /// modulus of A and each site's linearised loop rate: `|r·col|` for a
    /// saturation or dead zone, `|r·col|·T/v` for Coulomb friction (the
    /// damping rate of the friction inside its band).
    pub fn with_sites(
        sys: &StateSpace,
        dt_s: f64,
        delta_state: usize,
        delta_dot_state: usize,
        nl: Nonlinearities,
        sites: Vec<Site>,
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
        // Which injected site each given site is (bounds are not injected).
        let mut injected_index: Vec<Option<usize>> = Vec::with_capacity(sites.len());
        let mut n_inj = 0;
        let mut lambda_max = sys
            .eigenvalues()
            .map_err(|_| NonlinearError::Eigen)?
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max);
        for (k, s) in sites.iter().enumerate() {
            let shape = |what| NonlinearError::SiteShape {
                site: s.name,
                what,
                n_states: n,
            };
            if s.signal_state.len() != n {
                return Err(shape("the signal"));
            }
            if s.column.len() != n {
                return Err(shape("the column"));
            }
            if s.signal_sites
                .iter()
                .any(|&(j, _)| j >= k || injected_index[j].is_none())
            {
                return Err(shape("the signal's site terms"));
            }
            check_law(s, n)?;
            let loop_gain = dot(&s.signal_state, &s.column).abs();
            lambda_max = lambda_max.max(match s.law {
                Law::Saturation { .. } | Law::DeadZone { .. } => loop_gain,
                Law::Coulomb { torque, band } => loop_gain * torque / band,
                Law::Stiction { .. } | Law::Bound { .. } => 0.0,
            });
            if matches!(s.law, Law::Bound { .. }) {
                injected_index.push(None);
            } else {
                injected_index.push(Some(n_inj));
                n_inj += 1;
            }
        }
        let substeps = substep_count(dt_s, lambda_max)?;
        let h = dt_s / substeps as f64;
        let sub = sys.discretize(h)?;
        let row_major = |m: &DMatrix<f64>, rows: usize| -> Vec<f64> {
            (0..rows)
                .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
                .collect()
        };
        let mut injected = Vec::with_capacity(n_inj);
        let mut bounds = Vec::new();
        let mut columns = DMatrix::zeros(n, n_inj.max(1));
        for s in &sites {
            let remap = |terms: &[(usize, f64)]| -> Vec<(usize, f64)> {
                terms
                    .iter()
                    .map(|&(j, p)| (injected_index[j].unwrap_or(0), p))
                    .collect()
            };
            if let Law::Bound { limit } = s.law {
                let rc = dot(&s.signal_state, &s.column);
                bounds.push(Bounded {
                    r: s.signal_state.clone(),
                    limit,
                    shift: s.column.iter().map(|c| c / rc).collect(),
                });
                continue;
            }
            let k = injected.len();
            for i in 0..n {
                columns[(i, k)] = s.column[i];
            }
            let (drive_x, drive_u, drive_w, threshold) = match s.law {
                Law::Stiction {
                    torque,
                    rate_threshold,
                    rate_state,
                } => {
                    let per = s.column[rate_state];
                    let drive_w = sites
                        .iter()
                        .zip(&injected_index)
                        .filter(|(_, ix)| ix.is_some_and(|ix| ix < k))
                        .map(|(o, _)| o.column[rate_state] / per)
                        .collect();
                    (
                        (0..n).map(|j| sys.a()[(rate_state, j)] / per).collect(),
                        [
                            sys.b()[(rate_state, 0)] / per,
                            sys.b()[(rate_state, 1)] / per,
                        ],
                        drive_w,
                        rate_threshold.max(2.0 * torque * per.abs() * h),
                    )
                }
                _ => (vec![], [0.0; 2], vec![], 0.0),
            };
            injected.push(Injected {
                law: s.law,
                r: s.signal_state.clone(),
                q: s.signal_input,
                p: remap(&s.signal_sites),
                out: s.column[delta_dot_state],
                drive_x,
                drive_u,
                drive_w,
                threshold,
            });
        }
        let gamma_w = if n_inj == 0 {
            vec![]
        } else {
            // The injection columns discretized with the sub-step exactly:
            // the B of this system is the columns alone.
            let inj = StateSpace::new(
                sys.a().clone(),
                columns.clone(),
                DMatrix::zeros(1, n),
                DMatrix::zeros(1, n_inj),
            )
            .map_err(|_| NonlinearError::SiteShape {
                site: sites[0].name,
                what: "a column (non-finite)",
                n_states: n,
            })?;
            row_major(inj.discretize(h)?.gamma(), n)
        };
        Ok(NonlinearPlant {
            n,
            substeps,
            dt_s,
            lambda_max,
            delta_state,
            delta_dot_state,
            nl,
            names: sites.iter().map(|s| s.name).collect(),
            sites: injected,
            bounds,
            phi: row_major(sub.phi(), n),
            gamma: row_major(sub.gamma(), n),
            gamma_w,
            c: row_major(sys.c(), 3),
            d: row_major(sys.d(), 3),
            x: vec![0.0; n],
            next: vec![0.0; n],
            w: vec![0.0; n_inj],
            stuck: vec![false; n_inj],
        })
    }

    /// Advances one rig step with the input `u = [δc, TL]` held, and returns
    /// `[δ, δ̇, δ̈]` at its end (δ̈ with the corrections of the end state).
    pub fn step(&mut self, u: [f64; 2]) -> [f64; 3] {
        let n = self.n;
        let m = self.sites.len();
        for _ in 0..self.substeps {
            eval(
                &self.sites,
                &mut self.x,
                u,
                &mut self.w,
                &mut self.stuck,
                true,
            );
            for i in 0..n {
                let mut acc = self.gamma[2 * i] * u[0] + self.gamma[2 * i + 1] * u[1];
                acc += dot(&self.gamma_w[i * m..(i + 1) * m], &self.w);
                acc += dot(&self.phi[i * n..(i + 1) * n], &self.x);
                self.next[i] = acc;
            }
            std::mem::swap(&mut self.x, &mut self.next);
            // A rate stuck at the start stays exactly 0 if the driving
            // torque at the end is still under the static torque (the held
            // `w = −Tin` cancels its acceleration only at the start).
            for (s, stuck) in self.sites.iter().zip(&self.stuck) {
                if let (
                    true,
                    Law::Stiction {
                        torque, rate_state, ..
                    },
                ) = (*stuck, s.law)
                    && s.driving_torque(&self.x, u, &self.w, rate_state).abs() <= torque
                {
                    self.x[rate_state] = 0.0;
                }
            }
            for b in &self.bounds {
                let s = dot(&b.r, &self.x);
                let excess = s.clamp(-b.limit, b.limit) - s;
                if excess != 0.0 {
                    for (x, sh) in self.x.iter_mut().zip(&b.shift) {
                        *x += sh * excess;
                    }
                }
            }
        }
        eval(
            &self.sites,
            &mut self.x,
            u,
            &mut self.w,
            &mut self.stuck,
            false,
        );
        let mut y = [0.0; 3];
        for (r, yr) in y.iter_mut().enumerate() {
            *yr = self.d[2 * r] * u[0]
                + self.d[2 * r + 1] * u[1]
                + dot(&self.c[r * n..(r + 1) * n], &self.x);
        }
        // δ̈ is ẋ at δ̇ (the model's third output row is A's δ̇ row).
        for (s, w) in self.sites.iter().zip(&self.w) {
            y[2] += s.out * w;
        }
        y
    }

    /// Sub-steps per rig step.
    pub fn substeps(&self) -> usize {
        self.substeps
    }

    /// The rate the sub-step count resolves (rad/s): the largest eigenvalue
    /// modulus of A or of a site's linearised loop rate.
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

    /// The sites in force, by the parameter that switched each on.
    pub fn site_names(&self) -> &[&'static str] {
        &self.names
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

/// Refuses a site whose law's parameters are out of range, naming the
/// site's parameter.
fn check_law(s: &Site, n: usize) -> Result<(), NonlinearError> {
    match s.law {
        Law::Saturation { limit } | Law::Bound { limit } => {
            positive_parameter(s.name, limit)?;
        }
        Law::DeadZone { half_width } => {
            positive_parameter(s.name, half_width)?;
        }
        Law::Coulomb { torque, band } => {
            positive_parameter(s.name, torque)?;
            positive_with(s.name, band, "used with a rate band that is finite and > 0")?;
        }
        Law::Stiction {
            torque,
            rate_threshold,
            rate_state,
        } => {
            positive_parameter(s.name, torque)?;
            non_negative(s.name, rate_threshold)?;
            if rate_state >= n || s.column[rate_state] == 0.0 {
                return Err(NonlinearError::SiteShape {
                    site: s.name,
                    what: "the column (no entry on the rate state)",
                    n_states: n,
                });
            }
        }
    }
    if let Law::Bound { .. } = s.law {
        let rc = dot(&s.signal_state, &s.column);
        if !(rc.is_finite() && rc != 0.0)
            || s.signal_input != [0.0; 2]
            || !s.signal_sites.is_empty()
        {
            return Err(NonlinearError::SiteShape {
                site: s.name,
                what: "the bound (a state signal with r·col ≠ 0)",
                n_states: n,
            });
        }
    }
    Ok(())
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
            ..Default::default()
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
            ..Default::default()
        };
        let e = NonlinearPlant::new(&inertia(1.0), 1e-3, 0, 1, nl).unwrap_err();
        assert!(e.to_string().contains("hinge_coulomb_band"), "{e}");
        let e =
            NonlinearPlant::new(&inertia(1.0), 1e-3, 0, 2, Nonlinearities::default()).unwrap_err();
        assert!(matches!(e, NonlinearError::StateIndex { got: 2, .. }));
    }

    /// A site on the bare inertia: the given law on the signal, along
    /// the TL column.
    fn site(name: &'static str, law: Law, r: [f64; 2], q: [f64; 2], j: f64) -> Site {
        Site {
            name,
            law,
            signal_state: r.to_vec(),
            signal_input: q,
            signal_sites: vec![],
            column: vec![0.0, 1.0 / j],
        }
    }

    fn plant_with(j: f64, sites: Vec<Site>) -> NonlinearPlant {
        NonlinearPlant::with_sites(&inertia(j), 1e-3, 0, 1, Nonlinearities::default(), sites)
            .unwrap()
    }

    #[test]
    fn a_saturation_site_limits_its_signal_exactly() {
        // The load torque saturated at 3: δ̈ = 3/J whatever TL beyond it.
        let law = Law::Saturation { limit: 3.0 };
        let mut p = plant_with(2.0, vec![site("sat", law, [0.0; 2], [0.0, 1.0], 2.0)]);
        let mut y = [0.0; 3];
        for _ in 0..100 {
            y = p.step([0.0, 50.0]);
        }
        assert!((y[2] - 1.5).abs() < 1e-12, "δ̈ = {}", y[2]);
        assert!((y[1] - 0.15).abs() < 1e-12, "δ̇ = {}", y[1]);
    }

    #[test]
    fn a_dead_zone_site_removes_the_spring_inside_its_band() {
        // A spring −k·δ as a site's signal: the dead zone cancels it for
        // |δ| ≤ b, so a torque below k·b·... moves the load freely there.
        let (j, k, b) = (1.0, 100.0, 0.01);
        let mut sys_a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k / j, 0.0]);
        sys_a[(1, 1)] = -20.0; // damping, so it settles
        let sys = StateSpace::new(
            sys_a,
            DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 1.0 / j]),
            DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, -k / j, -20.0]),
            DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0 / j]),
        )
        .unwrap();
        // w enters as a spring deflection: column −k/J on δ̇.
        let dz = Site {
            name: "dz",
            law: Law::DeadZone { half_width: b },
            signal_state: vec![1.0, 0.0],
            signal_input: [0.0; 2],
            signal_sites: vec![],
            column: vec![0.0, -k / j],
        };
        let mut p =
            NonlinearPlant::with_sites(&sys, 1e-3, 0, 1, Nonlinearities::default(), vec![dz])
                .unwrap();
        for _ in 0..5000 {
            p.step([0.0, 0.5]);
        }
        // Equilibrium k·(δ − b) = 0.5 beyond the band: δ = b + 0.005.
        assert!((p.delta() - (b + 0.005)).abs() < 1e-9, "δ = {}", p.delta());
    }

    #[test]
    fn stiction_holds_below_the_static_torque_breaks_away_above_and_sticks_again() {
        // The seed's Gimbal function on a bare inertia.
        let (j, tst) = (2.0, 10.0);
        let law = Law::Stiction {
            torque: tst,
            rate_threshold: 0.0,
            rate_state: 1,
        };
        let mut p = plant_with(j, vec![site("st", law, [0.0, 1.0], [0.0; 2], j)]);
        for _ in 0..200 {
            let y = p.step([0.0, 9.0]);
            assert_eq!((y[0], y[1], y[2]), (0.0, 0.0, 0.0));
        }
        // Above it: δ̈ = (TL − Tst)/J.
        let mut y = [0.0; 3];
        for _ in 0..200 {
            y = p.step([0.0, 16.0]);
        }
        assert!((y[2] - 3.0).abs() < 1e-12, "δ̈ = {}", y[2]);
        let rate = y[1];
        assert!((rate - 0.6).abs() < 1e-3, "δ̇ = {rate}");
        // Released: decelerates at Tst/J and sticks, the rate exactly 0.
        let mut stopped_at = None;
        for k in 0..1000 {
            y = p.step([0.0, 0.0]);
            if y[1] == 0.0 && stopped_at.is_none() {
                stopped_at = Some(k);
            }
        }
        let k = (stopped_at.expect("never stuck") + 1) as f64 * 1e-3;
        assert!((k - rate / (tst / j)).abs() < 2e-3, "stuck after {k} s");
        assert_eq!((y[1], y[2]), (0.0, 0.0));
    }

    #[test]
    fn a_bound_site_keeps_the_state_within_its_limit() {
        let law = Law::Bound { limit: 0.01 };
        let mut bound = site("bound", law, [1.0, 0.0], [0.0; 2], 1.0);
        bound.column = vec![1.0, 0.0];
        let mut p = plant_with(1.0, vec![bound]);
        for _ in 0..1000 {
            p.step([0.0, 1.0]);
            assert!(p.delta() <= 0.01 + 1e-15, "δ = {}", p.delta());
        }
        assert_eq!(p.delta(), 0.01);
    }

    #[test]
    fn new_refuses_a_parameter_that_needs_the_models_sites() {
        let nl = Nonlinearities {
            current_limit_a: 2.0,
            ..Default::default()
        };
        let e = NonlinearPlant::new(&inertia(1.0), 1e-3, 0, 1, nl).unwrap_err();
        assert!(e.to_string().contains("current_limit_a"), "{e}");
    }
}
