//! One channel at run time: the effects chain around one plant.
//!
//! The order of the stages is documented on the crate root; [`Channel::step`]
//! is the single place that strings them together (the stages themselves are
//! in [`crate::chain`]).

use crate::chain::{
    Backlash, Bias, CommandGuard, CommandStage, Deadband, DelayLine, Dropout, Due,
    FailureOverrides, FailureSchedule, MechanicalStops, PlantStage, PositionClip, RateLimiter,
    SensorPath, TimeoutWatch,
};
use crate::config::{
    ChannelBounds, ChannelConfig, ConfigError, Failure, FailureKind, HardoverDir, PositionLimits,
    RateLimit, TimeoutAction,
};
use crate::io::ChannelInput;
use crate::plant::{ChannelPlant, Plant};
use crate::rng::Rng;
use crate::status::{ChannelStatus, Flags};

/// The plant guard's bound on |δ| as a multiple of the channel's reach
/// ([`ChannelBounds`]): commands stay within the reach, so a δ a hundred
/// times beyond it is a plant that has run away (an unstable model, or a
/// load torque beyond anything physical).
pub const PLANT_GUARD_PER_REACH: f64 = 100.0;

/// Why a failure could not be set or cleared.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FailureError {
    /// The channel index is out of range.
    #[error("failure for channel {channel}: no such channel (rig has {n_channels})")]
    NoSuchChannel {
        /// The index given.
        channel: usize,
        /// Channels in the rig.
        n_channels: usize,
    },
    /// `float` needs a float variant of the plant.
    #[error("failure float on channel {channel}: the plant has no float variant")]
    NoFloatVariant {
        /// Channel index.
        channel: usize,
    },
    /// `hardover` needs stops or position limits to know where to go.
    #[error(
        "failure hardover on channel {channel}: neither stops nor position_limits are configured"
    )]
    NoStop {
        /// Channel index.
        channel: usize,
    },
    /// `delayed` asks for more extra delay than the delay line was sized for.
    #[error(
        "failure delayed on channel {channel}: extra_ticks {extra_ticks} exceeds delay.max_extra_ticks {max}"
    )]
    DelayCapacity {
        /// Channel index.
        channel: usize,
        /// Extra ticks asked for.
        extra_ticks: u32,
        /// The configured capacity.
        max: u32,
    },
    /// A parameter is out of range, or beyond the channel's bounds
    /// ([`Failure::validate_within`]).
    #[error("failure on channel {channel}: {error}")]
    Parameter {
        /// Channel index.
        channel: usize,
        /// The parameter, what was expected and the value given.
        error: ConfigError,
    },
}

/// Counters of one channel since start (the real-time path counts, never logs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelCounters {
    /// Commands rejected as NaN/Inf.
    pub rejected_cmds: u64,
    /// Load torques rejected as NaN/Inf.
    pub rejected_loads: u64,
    /// Ticks spent timed out.
    pub stale_ticks: u64,
    /// Ticks the command was clipped by the position limits.
    pub position_limited_ticks: u64,
    /// Ticks the rate limiter was active.
    pub rate_limited_ticks: u64,
    /// Ticks the load was against a mechanical stop.
    pub saturated_ticks: u64,
    /// Drop-outs started by an intermittent failure.
    pub dropouts: u64,
    /// Ticks with any failure active.
    pub failure_ticks: u64,
    /// Ticks the plant guard held the output ([`Flags::PLANT_FAULT`]): the
    /// plant's output was not finite or beyond the guard bound.
    pub plant_fault_ticks: u64,
}

/// The set of active failures of a channel, one slot per kind.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ActiveFailures {
    /// Stuck: δ latched at this value.
    pub stuck: Option<f64>,
    /// Hardover direction.
    pub hardover: Option<HardoverDir>,
    /// Float active.
    pub float: bool,
    /// Drift: (rate rad/s, onset tick).
    pub drift: Option<(f64, u64)>,
    /// Oscillatory: (amplitude rad, frequency Hz, onset tick).
    pub oscillatory: Option<(f64, f64, u64)>,
    /// Delayed: extra ticks (0 = none).
    pub delayed_ticks: u32,
    /// Intermittent: (start probability, min ticks, max ticks).
    pub intermittent: Option<(f64, u32, u32)>,
}

impl ActiveFailures {
    /// True if any failure is active.
    pub fn any(&self) -> bool {
        self.stuck.is_some()
            || self.hardover.is_some()
            || self.float
            || self.drift.is_some()
            || self.oscillatory.is_some()
            || self.delayed_ticks > 0
            || self.intermittent.is_some()
    }
}

/// Why a limits change was refused. Display names the channel and reads
/// like `channel 2: has no rate limit to change (the rig file sets none)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LimitsError {
    /// The channel index is out of range.
    #[error("channel {channel}: no such channel ({n_channels} channels)")]
    NoSuchChannel {
        /// The index given.
        channel: usize,
        /// Channels in the rig.
        n_channels: usize,
    },
    /// A rate is not finite and > 0.
    #[error("channel {channel}: rate limits must be finite and > 0")]
    BadRateLimit {
        /// Channel index.
        channel: usize,
    },
    /// The position limits are not finite with min < max.
    #[error("channel {channel}: position limits must be finite with min < max")]
    BadPositionLimits {
        /// Channel index.
        channel: usize,
    },
    /// The channel was built without a rate limit.
    #[error("channel {channel}: has no rate limit to change (the rig file sets none)")]
    NoRateLimit {
        /// Channel index.
        channel: usize,
    },
    /// The channel was built without position limits.
    #[error("channel {channel}: has no position limits to change (the rig file sets none)")]
    NoPositionLimits {
        /// Channel index.
        channel: usize,
    },
}

/// What the command path hands the plant for one tick.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlantInput {
    /// `[δc applied, TL]`.
    pub(crate) u: [f64; 2],
    /// Step with the float variant (the `float` failure or the timeout's
    /// float action).
    pub(crate) float: bool,
    /// The flags raised so far this tick.
    pub(crate) flags: Flags,
}

/// One channel: its configuration and the stages of its effects chain, each
/// holding its own state.
#[derive(Debug, Clone)]
pub(crate) struct Channel {
    pub(crate) cfg: ChannelConfig,
    schedule: FailureSchedule,
    guard: CommandGuard,
    timeout: TimeoutWatch,
    overrides: FailureOverrides,
    deadband: Option<Deadband>,
    backlash: Option<Backlash>,
    bias: Bias,
    clip: Option<PositionClip>,
    rate: Option<RateLimiter>,
    delay: DelayLine,
    dropout: Dropout,
    pub(crate) plant: PlantStage,
    stops: Option<MechanicalStops>,
    sensor: SensorPath,
    /// Any failure is active; kept up to date by every set and clear, so the
    /// tick tests one bool.
    failure_active: bool,
    failure_ticks: u64,
    bounds: ChannelBounds,
    /// The plant guard: a published |δ| beyond this (or a non-finite
    /// output) is never published.
    guard_delta_rad: f64,
    plant_fault_ticks: u64,
}

impl Channel {
    pub(crate) fn new(
        cfg: ChannelConfig,
        plant: ChannelPlant,
        dt_s: f64,
        seed: u64,
    ) -> Result<Channel, ConfigError> {
        cfg.validate(dt_s)?;
        let bounds = ChannelBounds::of(&cfg, dt_s);
        let needs_float = matches!(cfg.timeout.map(|t| t.action), Some(TimeoutAction::Float))
            || cfg
                .failures
                .iter()
                .any(|s| matches!(s.failure, Failure::Float));
        if needs_float && !plant.has_float() {
            return Err(ConfigError {
                field: "plant.float",
                index: None,
                expected: "must be given for a float timeout action or failure",
                limit: None,
                value: f64::NAN,
            });
        }
        // The stages after the clip start inside travel.
        let init = match cfg.position_limits {
            Some(l) => cfg.initial_cmd_rad.clamp(l.min_rad, l.max_rad),
            None => cfg.initial_cmd_rad,
        };
        // Independent streams so that enabling noise never changes the
        // drop-out pattern and vice versa.
        let mut sm = crate::rng::SplitMix64(seed);
        let noise_rng = Rng::seed_from(sm.next_u64());
        let dropout_rng = Rng::seed_from(sm.next_u64());
        Ok(Channel {
            schedule: FailureSchedule::new(&cfg.failures, dt_s),
            guard: CommandGuard::new(cfg.initial_cmd_rad, bounds.command_bound_rad()),
            timeout: TimeoutWatch::new(cfg.timeout, dt_s),
            overrides: FailureOverrides::new(
                cfg.stops,
                cfg.position_limits,
                dt_s,
                bounds.command_bound_rad(),
            ),
            deadband: cfg.deadband.map(Deadband::new),
            backlash: cfg.hysteresis.map(|h| Backlash::new(h, init)),
            bias: Bias::new(cfg.bias_rad),
            clip: cfg.position_limits.map(PositionClip::new),
            rate: cfg.rate_limit.map(|r| RateLimiter::new(r, dt_s, init)),
            delay: DelayLine::new(cfg.delay, init),
            dropout: Dropout::new(init, dropout_rng),
            plant: PlantStage::new(plant),
            stops: cfg.stops.map(MechanicalStops::new),
            sensor: SensorPath::new(cfg.sensor, noise_rng),
            failure_active: false,
            failure_ticks: 0,
            bounds,
            guard_delta_rad: PLANT_GUARD_PER_REACH * bounds.reach_rad,
            plant_fault_ticks: 0,
            cfg,
        })
    }

    /// Changes the rate and/or position limits from the next tick on
    /// ([`crate::Rig::set_limits`]); `cfg` follows, so
    /// [`crate::Rig::config`] shows the limits in force.
    pub(crate) fn set_limits(
        &mut self,
        channel: usize,
        rate: Option<RateLimit>,
        position: Option<PositionLimits>,
        dt_s: f64,
    ) -> Result<(), LimitsError> {
        if let Some(r) = rate {
            let positive = |v: f64| v.is_finite() && v > 0.0;
            if !(positive(r.up_rad_s) && positive(r.down_rad_s)) {
                return Err(LimitsError::BadRateLimit { channel });
            }
            if self.rate.is_none() {
                return Err(LimitsError::NoRateLimit { channel });
            }
        }
        if let Some(l) = position {
            if !(l.min_rad.is_finite() && l.max_rad.is_finite() && l.min_rad < l.max_rad) {
                return Err(LimitsError::BadPositionLimits { channel });
            }
            if self.clip.is_none() {
                return Err(LimitsError::NoPositionLimits { channel });
            }
        }
        if let (Some(r), Some(stage)) = (rate, &mut self.rate) {
            stage.set(r, dt_s);
            self.cfg.rate_limit = Some(r);
        }
        if let (Some(l), Some(stage)) = (position, &mut self.clip) {
            stage.set(l);
            self.cfg.position_limits = Some(l);
        }
        Ok(())
    }

    /// The plant being stepped.
    pub(crate) fn plant(&self) -> &ChannelPlant {
        &self.plant.plant
    }

    /// The plant, to set its state.
    pub(crate) fn plant_mut(&mut self) -> &mut ChannelPlant {
        &mut self.plant.plant
    }

    /// The plant if the rig may step it in a [`crate::PlantBatch`] (a
    /// fixed-size kernel); `None` steps it alone, in [`Channel::step`].
    pub(crate) fn batchable_plant(&self) -> Option<&Plant> {
        self.plant.plant.linear().filter(|p| p.is_fixed_size())
    }

    /// The counters of every stage.
    pub(crate) fn counters(&self) -> ChannelCounters {
        ChannelCounters {
            rejected_cmds: self.guard.rejected_cmds,
            rejected_loads: self.guard.rejected_loads,
            stale_ticks: self.timeout.stale_ticks,
            position_limited_ticks: self.clip.as_ref().map_or(0, |c| c.limited_ticks),
            rate_limited_ticks: self.rate.as_ref().map_or(0, |r| r.limited_ticks),
            saturated_ticks: self.stops.as_ref().map_or(0, |s| s.saturated_ticks),
            dropouts: self.dropout.dropouts,
            failure_ticks: self.failure_ticks,
            plant_fault_ticks: self.plant_fault_ticks,
        }
    }

    /// The failures active in the stages.
    pub(crate) fn failures(&self) -> ActiveFailures {
        ActiveFailures {
            stuck: self.plant.stuck,
            hardover: self.overrides.hardover(),
            float: self.plant.float,
            drift: self.overrides.drift,
            oscillatory: self.overrides.oscillatory,
            delayed_ticks: self.delay.extra,
            intermittent: self.dropout.params,
        }
    }

    pub(crate) fn set_failure(
        &mut self,
        index: usize,
        f: Failure,
        tick: u64,
    ) -> Result<(), FailureError> {
        f.validate_within(&self.bounds)
            .map_err(|error| FailureError::Parameter {
                channel: index,
                error,
            })?;
        match f {
            Failure::Stuck => self.plant.latch(),
            Failure::Hardover(dir) => {
                if !self.overrides.set_hardover(dir) {
                    return Err(FailureError::NoStop { channel: index });
                }
            }
            Failure::Float => {
                if !self.plant.plant.has_float() {
                    return Err(FailureError::NoFloatVariant { channel: index });
                }
                self.plant.float = true;
            }
            Failure::Drift { rate_rad_s } => self.overrides.set_drift(Some((rate_rad_s, tick))),
            Failure::Oscillatory {
                amplitude_rad,
                frequency_hz,
            } => self
                .overrides
                .set_oscillatory(Some((amplitude_rad, frequency_hz, tick))),
            Failure::Delayed { extra_ticks } => {
                let max = self.delay.max_extra();
                if extra_ticks > max {
                    return Err(FailureError::DelayCapacity {
                        channel: index,
                        extra_ticks,
                        max,
                    });
                }
                self.delay.extra = extra_ticks;
            }
            Failure::Intermittent {
                start_probability,
                min_ticks,
                max_ticks,
            } => self
                .dropout
                .set(Some((start_probability, min_ticks, max_ticks))),
        }
        self.failure_active = self.failures().any();
        Ok(())
    }

    pub(crate) fn clear_failure(&mut self, kind: FailureKind) {
        match kind {
            FailureKind::Stuck => self.plant.stuck = None,
            FailureKind::Hardover => self.overrides.clear_hardover(),
            FailureKind::Float => self.plant.float = false,
            FailureKind::Drift => self.overrides.set_drift(None),
            FailureKind::Oscillatory => self.overrides.set_oscillatory(None),
            FailureKind::Delayed => self.delay.extra = 0,
            FailureKind::Intermittent => self.dropout.set(None),
        }
        self.failure_active = self.failures().any();
    }

    pub(crate) fn clear_all(&mut self) {
        for kind in FailureKind::ALL {
            self.clear_failure(kind);
        }
    }

    /// Applies the scheduled failure events of tick `k`. Validated at build,
    /// so `set_failure` cannot fail here; a failure is ignored if it somehow did.
    #[cold]
    fn fire_schedule(&mut self, index: usize, k: u64) {
        for i in 0..self.schedule.len() {
            match self.schedule.event(i, k) {
                Some(Due::Clear(kind)) => self.clear_failure(kind),
                Some(Due::Set(f)) => {
                    let _ = self.set_failure(index, f, k);
                }
                None => {}
            }
        }
        self.schedule.advance(k);
    }

    /// The plant guard acted: the output was not finite, or |δ| beyond
    /// the guard bound. Holds δ at `held` (the last published δ, still in
    /// the status slot), with δ̇ = δ̈ = 0 like `stuck`, and restarts the
    /// plant from rest there, so a poisoned state never carries on.
    #[cold]
    fn plant_fault(&mut self, held: f64) -> [f64; 3] {
        self.plant_fault_ticks += 1;
        let plant = &mut self.plant.plant;
        plant.state_mut().fill(0.0);
        // The state holds δ before the sensor's bias.
        plant.set_delta(held - self.cfg.sensor.delta.bias, 0.0);
        if self.plant.stuck.is_some() {
            self.plant.stuck = Some(plant.delta());
        }
        [held, 0.0, 0.0]
    }

    /// One tick of the effects chain and the plant; the status goes to `out`.
    ///
    /// # Real-time
    /// Allocation-free; O(n²) in the plant's states plus O(1) per stage.
    #[inline]
    pub(crate) fn step(
        &mut self,
        index: usize,
        k: u64,
        input: &ChannelInput,
        out: &mut ChannelStatus,
    ) {
        let PlantInput {
            u,
            float,
            mut flags,
        } = self.command_path(index, k, input);
        // 11. Plant, 12. mechanical stops.
        let y = self.plant.apply(u, float, &mut self.stops, &mut flags);
        self.publish(u, y, flags, out);
    }

    /// The first half of [`Channel::step`] when the rig steps this
    /// channel's plant in a batch: stages 1–10. The applied command, the
    /// load and the flags so far go to `out` (δ and the rest of `out` still
    /// hold the last tick's status until [`Channel::step_after_batch`]).
    #[inline]
    pub(crate) fn step_before_batch(
        &mut self,
        index: usize,
        k: u64,
        input: &ChannelInput,
        out: &mut ChannelStatus,
    ) -> PlantInput {
        let p = self.command_path(index, k, input);
        out.cmd_applied = p.u[0];
        out.load_torque = p.u[1];
        out.flags = p.flags;
        p
    }

    /// True if the plant is stepped this tick (false while `stuck` holds
    /// it): a batch lane that is not stepped keeps its plant's state.
    #[inline]
    pub(crate) fn steps_plant(&self) -> bool {
        self.plant.stuck.is_none()
    }

    /// The second half of [`Channel::step`] after the rig's batch stepped
    /// the plant with the input [`Channel::step_before_batch`] returned:
    /// `y` is what [`Plant::step`] would have returned (unused while
    /// `stuck`). Stages 11 (the latch), 12 and 13, and the status.
    #[inline]
    pub(crate) fn step_after_batch(&mut self, y: [f64; 3], out: &mut ChannelStatus) {
        let mut flags = out.flags;
        let u = [out.cmd_applied, out.load_torque];
        let y = self.plant.apply_stepped(y, &mut self.stops, &mut flags);
        self.publish(u, y, flags, out);
    }

    /// The scheduled failures due, then stages 1–10 of the command path.
    #[inline(always)]
    fn command_path(&mut self, index: usize, k: u64, input: &ChannelInput) -> PlantInput {
        if self.schedule.is_due(k) {
            self.fire_schedule(index, k);
        }
        let mut flags = Flags::NONE;
        let f = &mut flags;
        let (cmd, load) = self.guard.apply(input, k, f);
        let (cmd, stale_float) = self.timeout.apply(cmd, k, self.guard.fresh_tick, f);
        let cmd = self.overrides.apply(cmd, k);
        let cmd = self.deadband.apply(cmd, f);
        let cmd = self.backlash.apply(cmd, f);
        let cmd = self.bias.apply(cmd, f);
        let cmd = self.clip.apply(cmd, f);
        let cmd = self.rate.apply(cmd, f);
        let cmd = self.delay.apply(cmd);
        let applied = self.dropout.apply(cmd, f);
        PlantInput {
            u: [applied, load],
            float: self.plant.variant(stale_float),
            flags,
        }
    }

    /// After the plant: the failure flag, stage 13 (the sensor path), the
    /// plant guard, and the status of the tick into `out`.
    #[inline(always)]
    fn publish(&mut self, u: [f64; 2], y: [f64; 3], mut flags: Flags, out: &mut ChannelStatus) {
        if self.failure_active {
            flags.insert(Flags::FAILURE);
            self.failure_ticks += 1;
        }
        // 13. Sensor path.
        let [mut delta, mut delta_dot, mut delta_ddot] = self.sensor.apply(y);
        // The plant guard: NaN compares false, so one test per output
        // catches NaN, ±inf and a runaway δ alike.
        if !(delta.abs() <= self.guard_delta_rad
            && delta_dot.abs() < f64::INFINITY
            && delta_ddot.abs() < f64::INFINITY)
        {
            [delta, delta_dot, delta_ddot] = self.plant_fault(out.delta);
            flags.insert(Flags::PLANT_FAULT);
        }
        // Written field by field into the rig's status slot: returning the
        // 64-byte struct by value made the caller copy it back with wider
        // loads than the callee's stores, a store-forwarding stall that
        // perf showed as the hottest instruction of `Rig::step`.
        out.cmd_applied = u[0];
        out.load_torque = u[1];
        out.delta = delta;
        out.delta_dot = delta_dot;
        out.delta_ddot = delta_ddot;
        out.last_seq = self.guard.last_seq;
        out.flags = flags;
        out._reserved = 0;
    }
}
