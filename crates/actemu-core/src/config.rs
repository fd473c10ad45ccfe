//! Plain configuration structs for one channel's effects chain and failures.
//! The rig runner maps TOML onto these; [`ChannelConfig::validate`] names the
//! offending field in a typed [`ConfigError`].
//!
//! Every stage is off by default ([`ChannelConfig::default`] is a bare
//! model: no limits, no delay, no noise, no failures).

use core::fmt;

/// Per-channel configuration of the effects chain (see the crate docs for
/// the order in which the stages run).
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ChannelConfig {
    /// A name for reports and errors (e.g. `"elevon_left"`).
    pub name: String,
    /// The command assumed before the first one arrives, rad; also the
    /// initial state of the hysteresis, rate limiter and delay line.
    pub initial_cmd_rad: f64,
    /// Command deadband.
    pub deadband: Option<Deadband>,
    /// Command hysteresis (backlash).
    pub hysteresis: Option<Hysteresis>,
    /// Constant command bias added after deadband and hysteresis, rad.
    pub bias_rad: f64,
    /// Command position limits (clip).
    pub position_limits: Option<PositionLimits>,
    /// Asymmetric command rate limit.
    pub rate_limit: Option<RateLimit>,
    /// Transport delay of the command, in ticks.
    pub delay: TransportDelay,
    /// Mechanical stops on δ.
    pub stops: Option<Stops>,
    /// Sensor path on the published δ, δ̇, δ̈.
    pub sensor: Sensor,
    /// What happens when no fresh command arrives in time.
    pub timeout: Option<CommandTimeout>,
    /// Failures triggered at a tick or a time.
    pub failures: Vec<ScheduledFailure>,
}

/// JSBSim-style command deadband of total width `width_rad`: inside
/// `±width/2` the output is 0, outside it the input shifted toward zero by
/// `width/2` (continuous at the edges).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Deadband {
    /// Total width, rad, ≥ 0.
    pub width_rad: f64,
}

/// JSBSim-style hysteresis (backlash) of total width `width_rad`: the output
/// only moves once the input has moved `width/2` past it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Hysteresis {
    /// Total width, rad, ≥ 0.
    pub width_rad: f64,
}

/// Command position limits, rad; `min_rad < max_rad`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PositionLimits {
    /// Lower limit, rad.
    pub min_rad: f64,
    /// Upper limit, rad.
    pub max_rad: f64,
}

/// Asymmetric command rate limit (magnitudes, both > 0).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RateLimit {
    /// Largest increase of the command per second, rad/s.
    pub up_rad_s: f64,
    /// Largest decrease of the command per second (a magnitude), rad/s.
    pub down_rad_s: f64,
}

/// Command transport delay in ticks; `max_extra_ticks` reserves room in the
/// pre-allocated delay line for a [`Failure::Delayed`] of up to that many
/// extra ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TransportDelay {
    /// Delay in ticks (0 = none).
    pub ticks: u32,
    /// Largest extra delay a `delayed` failure may add, ticks.
    pub max_extra_ticks: u32,
}

/// Mechanical stops on δ, rad; `min_rad < max_rad`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Stops {
    /// Lower stop, rad.
    pub min_rad: f64,
    /// Upper stop, rad.
    pub max_rad: f64,
}

/// Sensor path for each published output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Sensor {
    /// On δ (rad).
    pub delta: SensorStage,
    /// On δ̇ (rad/s).
    pub delta_dot: SensorStage,
    /// On δ̈ (rad/s²).
    pub delta_ddot: SensorStage,
}

/// One output's sensor model, applied in this order: bias, then seeded
/// Gaussian noise, then quantization `round(v/q)·q`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SensorStage {
    /// Added bias, output unit.
    pub bias: f64,
    /// Standard deviation of the added white Gaussian noise (0 = none).
    pub noise_std: f64,
    /// Quantization step (0 = none).
    pub quantum: f64,
}

/// Command timeout: when no fresh command has arrived for `after_s`, the
/// `action` happens and the channel is flagged [`Flags::STALE`](crate::Flags::STALE).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CommandTimeout {
    /// Time without a fresh command before the action, s (> 0). Rounded up to
    /// whole ticks.
    pub after_s: f64,
    /// What to do.
    pub action: TimeoutAction,
}

/// What a timed-out channel does.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum TimeoutAction {
    /// Keep the last valid command.
    Hold,
    /// Command `position_rad`; the channel's rate limit (required) moves it
    /// there smoothly.
    Neutral {
        /// The neutral position, rad.
        position_rad: f64,
    },
    /// Open the servo loop: the plant's float variant (required) runs.
    Float,
}

/// Which stop a hardover runs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum HardoverDir {
    /// The upper stop.
    Max,
    /// The lower stop.
    Min,
}

/// A failure mode and its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Failure {
    /// The load freezes where it is: the plant state is frozen, δ latched,
    /// δ̇ = δ̈ = 0 (JSBSim #119: stuck latches the output, it does not zero it).
    Stuck,
    /// The command is driven to a stop (the mechanical stop if configured,
    /// else the position limit) and goes there at the rate limit; like any
    /// command it then passes the position limits, so with limits inside the
    /// stops the load ends at the limit.
    Hardover(HardoverDir),
    /// Zero torque: the plant's float variant runs (servo loop open; the
    /// load moves only under TL against hinge stiffness and damping).
    Float,
    /// A command bias ramping at `rate_rad_s` from the onset.
    Drift {
        /// Ramp rate, rad/s (either sign).
        rate_rad_s: f64,
    },
    /// A sinusoid added to the command, zero at the onset.
    Oscillatory {
        /// Amplitude, rad.
        amplitude_rad: f64,
        /// Frequency, Hz (> 0).
        frequency_hz: f64,
    },
    /// Extra command latency on top of the transport delay.
    Delayed {
        /// Extra ticks, at most [`TransportDelay::max_extra_ticks`].
        extra_ticks: u32,
    },
    /// Seeded random drop-outs: each tick outside a drop-out starts one with
    /// `start_probability`; it lasts a uniform `min_ticks..=max_ticks` ticks,
    /// during which the servo keeps the last applied command.
    Intermittent {
        /// Probability per tick of a drop-out starting, in [0, 1].
        start_probability: f64,
        /// Shortest drop-out, ticks (≥ 1).
        min_ticks: u32,
        /// Longest drop-out, ticks (≥ `min_ticks`).
        max_ticks: u32,
    },
}

/// The kind of a [`Failure`], without parameters (for clearing).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum FailureKind {
    /// [`Failure::Stuck`].
    Stuck,
    /// [`Failure::Hardover`].
    Hardover,
    /// [`Failure::Float`].
    Float,
    /// [`Failure::Drift`].
    Drift,
    /// [`Failure::Oscillatory`].
    Oscillatory,
    /// [`Failure::Delayed`].
    Delayed,
    /// [`Failure::Intermittent`].
    Intermittent,
}

impl FailureKind {
    /// Every kind, in the order of the [`Failure`] variants.
    pub const ALL: [FailureKind; 7] = [
        FailureKind::Stuck,
        FailureKind::Hardover,
        FailureKind::Float,
        FailureKind::Drift,
        FailureKind::Oscillatory,
        FailureKind::Delayed,
        FailureKind::Intermittent,
    ];

    /// The kind's name as rig files, failure requests, logs and
    /// diagnostics spell it: `"stuck"`, `"hardover"`, `"float"`, `"drift"`,
    /// `"oscillatory"`, `"delayed"`, `"intermittent"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            FailureKind::Stuck => "stuck",
            FailureKind::Hardover => "hardover",
            FailureKind::Float => "float",
            FailureKind::Drift => "drift",
            FailureKind::Oscillatory => "oscillatory",
            FailureKind::Delayed => "delayed",
            FailureKind::Intermittent => "intermittent",
        }
    }

    /// The names of the kind's parameters, in the order a failure request
    /// takes them; they are also the rig file's keys and the fields of the
    /// [`Failure`] variant. `hardover` takes `direction` (`max` or `min`).
    pub const fn parameters(self) -> &'static [&'static str] {
        match self {
            FailureKind::Stuck | FailureKind::Float => &[],
            FailureKind::Hardover => &["direction"],
            FailureKind::Drift => &["rate_rad_s"],
            FailureKind::Oscillatory => &["amplitude_rad", "frequency_hz"],
            FailureKind::Delayed => &["extra_ticks"],
            FailureKind::Intermittent => &["start_probability", "min_ticks", "max_ticks"],
        }
    }
}

impl fmt::Display for FailureKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A word that is not a [`FailureKind`] name (see [`FailureKind::as_str`]).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown failure kind {0:?} (expected {kinds})", kinds = kind_names(" or "))]
pub struct UnknownFailureKind(pub String);

/// The kinds' names joined by `", "`, the last two by `last_sep`; for error
/// messages (it allocates).
pub(crate) fn kind_names(last_sep: &str) -> String {
    let mut s = String::new();
    let n = FailureKind::ALL.len();
    for (i, k) in FailureKind::ALL.iter().enumerate() {
        if i + 1 == n {
            s.push_str(last_sep);
        } else if i > 0 {
            s.push_str(", ");
        }
        s.push_str(k.as_str());
    }
    s
}

impl core::str::FromStr for FailureKind {
    type Err = UnknownFailureKind;
    /// Parses the name [`FailureKind::as_str`] gives (exact, lower case).
    fn from_str(s: &str) -> Result<FailureKind, UnknownFailureKind> {
        FailureKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownFailureKind(s.into()))
    }
}

impl HardoverDir {
    /// `"max"` or `"min"`, as rig files and failure requests spell it.
    pub const fn as_str(self) -> &'static str {
        match self {
            HardoverDir::Max => "max",
            HardoverDir::Min => "min",
        }
    }
}

impl fmt::Display for HardoverDir {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A word that is not a [`HardoverDir`] (`max` or `min`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("hardover direction must be max or min, got {0:?}")]
pub struct UnknownHardoverDir(pub String);

impl core::str::FromStr for HardoverDir {
    type Err = UnknownHardoverDir;
    /// Parses `max` or `min`; `+` and `-` are accepted as short forms.
    fn from_str(s: &str) -> Result<HardoverDir, UnknownHardoverDir> {
        match s {
            "max" | "+" => Ok(HardoverDir::Max),
            "min" | "-" => Ok(HardoverDir::Min),
            _ => Err(UnknownHardoverDir(s.into())),
        }
    }
}

impl Failure {
    /// The kind of this failure (its name is [`FailureKind::as_str`]).
    pub fn kind(&self) -> FailureKind {
        match self {
            Failure::Stuck => FailureKind::Stuck,
            Failure::Hardover(_) => FailureKind::Hardover,
            Failure::Float => FailureKind::Float,
            Failure::Drift { .. } => FailureKind::Drift,
            Failure::Oscillatory { .. } => FailureKind::Oscillatory,
            Failure::Delayed { .. } => FailureKind::Delayed,
            Failure::Intermittent { .. } => FailureKind::Intermittent,
        }
    }

    /// Checks the parameters that need no channel: finite, in their own
    /// range (`frequency_hz > 0`, a probability in [0, 1], …); the error
    /// names the parameter (e.g. `frequency_hz`). A failure request is
    /// parsed with this; [`Failure::validate_within`] adds the channel's
    /// bounds when it is applied.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match *self {
            Failure::Drift { rate_rad_s } => finite("rate_rad_s", rate_rad_s),
            Failure::Oscillatory {
                amplitude_rad,
                frequency_hz,
            } => {
                finite("amplitude_rad", amplitude_rad)?;
                positive("frequency_hz", frequency_hz)
            }
            Failure::Intermittent {
                start_probability,
                min_ticks,
                max_ticks,
            } => {
                if !(0.0..=1.0).contains(&start_probability) {
                    Err(err(
                        "start_probability",
                        "must be in [0, 1]",
                        start_probability,
                    ))
                } else if min_ticks == 0 {
                    Err(err("min_ticks", "must be >= 1", 0.0))
                } else if max_ticks < min_ticks {
                    Err(err("max_ticks", "must be >= min_ticks", max_ticks as f64))
                } else {
                    Ok(())
                }
            }
            _ => Ok(()),
        }
    }

    /// [`Failure::validate`], then the bounds of the channel it is for
    /// (see [`ChannelBounds`]): an oscillation below the Nyquist frequency
    /// `1/(2·dt)` with an amplitude within the reach, a drift of at most
    /// the reach per second. Every rig-file failure and every failure
    /// applied at run time passes here, so nothing a failure adds can
    /// overflow the command path.
    pub fn validate_within(&self, b: &ChannelBounds) -> Result<(), ConfigError> {
        self.validate()?;
        match *self {
            Failure::Drift { rate_rad_s } => within(
                "rate_rad_s",
                "must be within ± the reach per second (rad/s) =",
                rate_rad_s,
                b.reach_rad,
            ),
            Failure::Oscillatory {
                amplitude_rad,
                frequency_hz,
            } => {
                within("amplitude_rad", REACH_EXPECTED, amplitude_rad, b.reach_rad)?;
                let nyquist = b.nyquist_hz();
                if frequency_hz < nyquist {
                    Ok(())
                } else {
                    Err(err_limit(
                        "frequency_hz",
                        "must be below the Nyquist frequency 1/(2·dt) =",
                        frequency_hz,
                        nyquist,
                    ))
                }
            }
            _ => Ok(()),
        }
    }
}

/// Most ticks a channel's delay line holds: `delay.ticks +
/// delay.max_extra_ticks` must not exceed it (65 536 ticks, 512 KiB per
/// channel; 65 s at 1 kHz, 0.65 s at 100 kHz). The line is allocated, and
/// under `mlockall` locked, at start-up, so a size read from a file is
/// bounded before anything is allocated.
pub const MAX_DELAY_TICKS: u32 = 1 << 16;

/// The reach of a channel without travel: a full turn, 2π rad. No
/// deflection actuator moves further; stops and position limits must lie
/// within ± this.
pub const FULL_TURN_RAD: f64 = core::f64::consts::TAU;

/// The reach of a channel with travel is this many times its travel (if
/// that is more than [`FULL_TURN_RAD`]).
pub const REACH_PER_TRAVEL: f64 = 10.0;

/// The smallest sensor quantum, in the output's unit: 1e-9 (and at least
/// [`MIN_QUANTUM_PER_REACH`] of the output's reach), far above the float
/// spacing of anything published, so `round(v/q)·q` stays exact and finite.
pub const MIN_QUANTUM: f64 = 1e-9;

/// The smallest sensor quantum as a fraction of the output's reach.
pub const MIN_QUANTUM_PER_REACH: f64 = 1e-12;

const REACH_EXPECTED: &str = "must be within ± the reach max(2π rad, 10 × travel) =";

/// The bounds every value of one channel is checked against, from its
/// configuration and the rig's tick period.
///
/// The **reach** `R` of a channel is `max(2π rad, 10 × travel)`, the travel
/// being the span of its mechanical stops, else of its position limits
/// (none: `R = 2π`). Every angle a channel is given or commanded stays
/// within ±R: the initial command, the command bias, the neutral position,
/// sensor bias and noise on δ, a failure's amplitude, and every command
/// that arrives (a command beyond ±R is rejected like a NaN,
/// [`Flags::REJECTED`](crate::Flags::REJECTED)). Rates and accelerations
/// scale it by the tick: δ̇ values within `R/dt`, δ̈ within `R/dt²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelBounds {
    /// The rig's tick period, s.
    pub dt_s: f64,
    /// The reach `R`, rad.
    pub reach_rad: f64,
}

impl ChannelBounds {
    /// The bounds of `cfg` at tick period `dt_s` (stops and limits as
    /// given; [`ChannelConfig::validate`] checks them first).
    pub fn of(cfg: &ChannelConfig, dt_s: f64) -> ChannelBounds {
        let travel = match (cfg.stops, cfg.position_limits) {
            (Some(s), _) => s.max_rad - s.min_rad,
            (None, Some(l)) => l.max_rad - l.min_rad,
            (None, None) => 0.0,
        };
        ChannelBounds {
            dt_s,
            reach_rad: FULL_TURN_RAD.max(REACH_PER_TRAVEL * travel),
        }
    }

    /// The Nyquist frequency `1/(2·dt)`, Hz.
    pub fn nyquist_hz(&self) -> f64 {
        0.5 / self.dt_s
    }

    /// The reach of sensor output `order` (0 = δ in rad, 1 = δ̇ in rad/s,
    /// 2 = δ̈ in rad/s²): `R / dt^order`.
    pub fn output_reach(&self, order: i32) -> f64 {
        self.reach_rad / self.dt_s.powi(order)
    }

    /// The largest command (and held δ) magnitude a channel accepts, rad:
    /// the reach.
    pub fn command_bound_rad(&self) -> f64 {
        self.reach_rad
    }
}

/// When a scheduled failure starts or ends.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Trigger {
    /// At this tick index.
    Tick(u64),
    /// At the first tick `k` with `k·dt ≥ t` (t in seconds, ≥ 0).
    TimeS(f64),
}

impl Trigger {
    /// The tick this trigger fires at for sample time `dt_s`.
    pub fn tick(&self, dt_s: f64) -> u64 {
        match *self {
            Trigger::Tick(k) => k,
            Trigger::TimeS(t) => {
                let k = t / dt_s;
                // A time that is a whole number of ticks up to rounding fires at that tick.
                let r = k.round();
                if (k - r).abs() <= 1e-9 * r.max(1.0) {
                    r as u64
                } else {
                    k.ceil() as u64
                }
            }
        }
    }
}

/// A failure that starts at `start` and, if `end` is given, clears itself
/// there. On-demand failures need no schedule: use
/// [`Rig::set_failure`](crate::Rig::set_failure) or a
/// [`FailureSender`](crate::FailureSender).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ScheduledFailure {
    /// The failure.
    pub failure: Failure,
    /// When it starts.
    pub start: Trigger,
    /// When it clears (never if `None`).
    pub end: Option<Trigger>,
}

/// A configuration field that is out of range. Display reads like
/// `rate_limit.up_rad_s must be finite and > 0 (got -3)`, or with a bound
/// `delay.ticks plus delay.max_extra_ticks must be <= 65536 (got 4294967295)`.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub struct ConfigError {
    /// The field's path inside [`ChannelConfig`], e.g. `"rate_limit.up_rad_s"`.
    pub field: &'static str,
    /// The index for list fields (`failures[i]`).
    pub index: Option<usize>,
    /// What was expected, e.g. `"must be finite and > 0"`; with a `limit`,
    /// the text the limit completes (`"must be <="`).
    pub expected: &'static str,
    /// The bound that was exceeded, for a rule whose bound depends on the
    /// configuration (the Nyquist frequency, the channel's reach, …).
    pub limit: Option<f64>,
    /// The value found (NaN where there is no numeric value).
    pub value: f64,
}

/// A number as errors print it: plain (`0.001`, `-3`), or with an exponent
/// when plain would be a wall of digits (`1e308`, `5e-324`).
pub fn display_number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-5..1e16).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl ConfigError {
    /// What was expected, with the limit if there is one:
    /// `must be <= 65536`.
    pub fn expectation(&self) -> String {
        match self.limit {
            Some(l) => format!("{} {}", self.expected, display_number(l)),
            None => self.expected.to_string(),
        }
    }

    /// The message without the field: `must be <= 65536 (got 4294967295)`.
    pub fn detail(&self) -> String {
        format!(
            "{} (got {})",
            self.expectation(),
            display_number(self.value)
        )
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(i) = self.index {
            write!(f, "failures[{i}].")?;
        }
        write!(f, "{} {}", self.field, self.detail())
    }
}

fn err(field: &'static str, expected: &'static str, value: f64) -> ConfigError {
    ConfigError {
        field,
        index: None,
        expected,
        limit: None,
        value,
    }
}

fn err_limit(field: &'static str, expected: &'static str, value: f64, limit: f64) -> ConfigError {
    ConfigError {
        limit: Some(limit),
        ..err(field, expected, value)
    }
}

/// `|v| <= bound` (so also finite).
fn within(
    field: &'static str,
    expected: &'static str,
    v: f64,
    bound: f64,
) -> Result<(), ConfigError> {
    if v.abs() <= bound {
        Ok(())
    } else {
        Err(err_limit(field, expected, v, bound))
    }
}

fn finite(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(err(field, "must be finite", v))
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(err(field, "must be finite and >= 0", v))
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(field, "must be finite and > 0", v))
    }
}

impl ChannelConfig {
    /// Checks every field for a rig ticking every `dt_s` seconds, before
    /// anything is allocated for it: each field on its own, the sizes
    /// ([`MAX_DELAY_TICKS`]), the bounds of [`ChannelBounds`] (stops and
    /// limits within ±2π rad, every angle within the reach, sensor
    /// quanta of at least [`MIN_QUANTUM`], oscillations below the Nyquist
    /// frequency), and the cross-field rules that need no plant: limits
    /// ordered, a rate limit for the `neutral` timeout action, a stop or
    /// position limit for a scheduled hardover. (Rules that need the
    /// plant — a float variant for `float` — are checked by
    /// [`RigBuilder::build`](crate::RigBuilder::build), which calls this
    /// first.)
    ///
    /// The one check of a channel's configuration: a rig file's and a
    /// log's recorded one (replay) both pass here.
    pub fn validate(&self, dt_s: f64) -> Result<(), ConfigError> {
        positive("dt_s", dt_s)?;
        let delay = u64::from(self.delay.ticks) + u64::from(self.delay.max_extra_ticks);
        if delay > u64::from(MAX_DELAY_TICKS) {
            return Err(err_limit(
                "delay.ticks",
                "plus delay.max_extra_ticks must be <=",
                delay as f64,
                f64::from(MAX_DELAY_TICKS),
            ));
        }
        for (name_min, name_max, r) in [
            (
                "stops.min_rad",
                "stops.max_rad",
                self.stops.map(|s| (s.min_rad, s.max_rad)),
            ),
            (
                "position_limits.min_rad",
                "position_limits.max_rad",
                self.position_limits.map(|l| (l.min_rad, l.max_rad)),
            ),
        ] {
            let Some((lo, hi)) = r else { continue };
            const TURN: &str = "must be within ± a full turn (rad) =";
            within(name_min, TURN, lo, FULL_TURN_RAD)?;
            within(name_max, TURN, hi, FULL_TURN_RAD)?;
            if hi <= lo {
                return Err(err(
                    name_max,
                    if name_max == "stops.max_rad" {
                        "must be > stops.min_rad"
                    } else {
                        "must be > position_limits.min_rad"
                    },
                    hi,
                ));
            }
        }
        let b = ChannelBounds::of(self, dt_s);
        let reach = b.reach_rad;
        within(
            "initial_cmd_rad",
            REACH_EXPECTED,
            self.initial_cmd_rad,
            reach,
        )?;
        if let Some(d) = self.deadband {
            non_negative("deadband.width_rad", d.width_rad)?;
            within("deadband.width_rad", REACH_EXPECTED, d.width_rad, reach)?;
        }
        if let Some(h) = self.hysteresis {
            non_negative("hysteresis.width_rad", h.width_rad)?;
            within("hysteresis.width_rad", REACH_EXPECTED, h.width_rad, reach)?;
        }
        within("bias_rad", REACH_EXPECTED, self.bias_rad, reach)?;
        if let Some(r) = self.rate_limit {
            positive("rate_limit.up_rad_s", r.up_rad_s)?;
            positive("rate_limit.down_rad_s", r.down_rad_s)?;
        }
        for (order, st, bias, noise, quantum) in [
            (
                0,
                &self.sensor.delta,
                "sensor.delta.bias",
                "sensor.delta.noise_std",
                "sensor.delta.quantum",
            ),
            (
                1,
                &self.sensor.delta_dot,
                "sensor.delta_dot.bias",
                "sensor.delta_dot.noise_std",
                "sensor.delta_dot.quantum",
            ),
            (
                2,
                &self.sensor.delta_ddot,
                "sensor.delta_ddot.bias",
                "sensor.delta_ddot.noise_std",
                "sensor.delta_ddot.quantum",
            ),
        ] {
            let reach = b.output_reach(order);
            const OUT: &str = "must be within ± the output's reach R/dt^k =";
            within(bias, OUT, st.bias, reach)?;
            non_negative(noise, st.noise_std)?;
            within(noise, OUT, st.noise_std, reach)?;
            non_negative(quantum, st.quantum)?;
            within(quantum, OUT, st.quantum, reach)?;
            let min_q = MIN_QUANTUM.max(MIN_QUANTUM_PER_REACH * reach);
            if st.quantum != 0.0 && st.quantum < min_q {
                return Err(err_limit(
                    quantum,
                    "must be 0 (off) or >= max(1e-9, 1e-12 × the output's reach) =",
                    st.quantum,
                    min_q,
                ));
            }
        }
        if let Some(t) = self.timeout {
            positive("timeout.after_s", t.after_s)?;
            if let TimeoutAction::Neutral { position_rad } = t.action {
                within(
                    "timeout.action.position_rad",
                    REACH_EXPECTED,
                    position_rad,
                    reach,
                )?;
                if self.rate_limit.is_none() {
                    return Err(err(
                        "timeout.action",
                        "neutral needs rate_limit to be set (it moves to neutral at the rate limit)",
                        f64::NAN,
                    ));
                }
            }
        }
        for (i, s) in self.failures.iter().enumerate() {
            let with_index = |mut e: ConfigError| {
                e.index = Some(i);
                e
            };
            s.failure.validate_within(&b).map_err(with_index)?;
            if matches!(s.failure, Failure::Hardover(_))
                && self.stops.is_none()
                && self.position_limits.is_none()
            {
                return Err(with_index(err(
                    "failure",
                    "hardover needs stops or position_limits",
                    f64::NAN,
                )));
            }
            if let Failure::Delayed { extra_ticks } = s.failure
                && extra_ticks > self.delay.max_extra_ticks
            {
                return Err(with_index(err(
                    "failure.extra_ticks",
                    "must be <= delay.max_extra_ticks",
                    extra_ticks as f64,
                )));
            }
            for (field, t) in [("start", Some(s.start)), ("end", s.end)] {
                if let Some(Trigger::TimeS(v)) = t {
                    non_negative(field, v).map_err(with_index)?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_names_the_offending_field() {
        let cfg = ChannelConfig {
            rate_limit: Some(RateLimit {
                up_rad_s: -3.0,
                down_rad_s: 1.0,
            }),
            ..Default::default()
        };
        let e = cfg.validate(1e-3).unwrap_err();
        assert_eq!(e.field, "rate_limit.up_rad_s");
        assert_eq!(
            e.to_string(),
            "rate_limit.up_rad_s must be finite and > 0 (got -3)"
        );
    }

    #[test]
    fn neutral_timeout_without_rate_limit_is_refused() {
        let cfg = ChannelConfig {
            timeout: Some(CommandTimeout {
                after_s: 0.1,
                action: TimeoutAction::Neutral { position_rad: 0.0 },
            }),
            ..Default::default()
        };
        assert_eq!(cfg.validate(1e-3).unwrap_err().field, "timeout.action");
    }

    #[test]
    fn scheduled_failure_errors_carry_their_index() {
        let cfg = ChannelConfig {
            failures: vec![
                ScheduledFailure {
                    failure: Failure::Stuck,
                    start: Trigger::Tick(3),
                    end: None,
                },
                ScheduledFailure {
                    failure: Failure::Oscillatory {
                        amplitude_rad: 0.1,
                        frequency_hz: 0.0,
                    },
                    start: Trigger::Tick(3),
                    end: None,
                },
            ],
            ..Default::default()
        };
        let e = cfg.validate(1e-3).unwrap_err();
        assert_eq!(e.index, Some(1));
        assert_eq!(
            e.to_string(),
            "failures[1].frequency_hz must be finite and > 0 (got 0)"
        );
    }

    #[test]
    fn limits_must_be_ordered() {
        let cfg = ChannelConfig {
            stops: Some(Stops {
                min_rad: 0.2,
                max_rad: 0.1,
            }),
            ..Default::default()
        };
        assert_eq!(cfg.validate(1e-3).unwrap_err().field, "stops.max_rad");
    }

    #[test]
    fn failure_kind_names_round_trip_and_match_the_variants() {
        for k in FailureKind::ALL {
            assert_eq!(k.as_str().parse::<FailureKind>(), Ok(k));
            assert_eq!(k.to_string(), k.as_str());
        }
        let every = [
            Failure::Stuck,
            Failure::Hardover(HardoverDir::Max),
            Failure::Float,
            Failure::Drift { rate_rad_s: 0.0 },
            Failure::Oscillatory {
                amplitude_rad: 0.0,
                frequency_hz: 1.0,
            },
            Failure::Delayed { extra_ticks: 0 },
            Failure::Intermittent {
                start_probability: 0.0,
                min_ticks: 1,
                max_ticks: 1,
            },
        ];
        assert_eq!(every.map(|f| f.kind()), FailureKind::ALL);
        assert_eq!(
            "melt".parse::<FailureKind>().unwrap_err().to_string(),
            "unknown failure kind \"melt\" (expected stuck, hardover, float, drift, oscillatory, delayed or intermittent)"
        );
        assert_eq!(
            "Stuck".parse::<FailureKind>(),
            Err(UnknownFailureKind("Stuck".into()))
        );
        assert_eq!(FailureKind::Intermittent.parameters().len(), 3);
    }

    #[test]
    fn hardover_directions_parse_with_their_short_forms() {
        assert_eq!("max".parse(), Ok(HardoverDir::Max));
        assert_eq!("-".parse(), Ok(HardoverDir::Min));
        assert_eq!(HardoverDir::Min.to_string(), "min");
        assert!("up".parse::<HardoverDir>().is_err());
    }

    #[test]
    fn time_triggers_round_to_the_first_tick_at_or_after_the_time() {
        assert_eq!(Trigger::TimeS(0.003).tick(1e-3), 3);
        assert_eq!(Trigger::TimeS(0.0031).tick(1e-3), 4);
        assert_eq!(Trigger::Tick(7).tick(1e-3), 7);
    }
}
