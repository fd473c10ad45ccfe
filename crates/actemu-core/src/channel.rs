//! One channel at run time: the effects chain around one plant.
//!
//! The order of the stages is documented on the crate root; this file is the
//! single place that implements it ([`Channel::step`]).

use crate::config::{
    ChannelConfig, ConfigError, Failure, FailureKind, HardoverDir, SensorStage, TimeoutAction,
};
use crate::io::ChannelInput;
use crate::plant::Plant;
use crate::rng::Rng;
use crate::status::{ChannelStatus, Flags};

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
    /// A parameter is out of range.
    #[error("failure on channel {channel}: {field} {expected} (got {value})")]
    Parameter {
        /// Channel index.
        channel: usize,
        /// The parameter.
        field: &'static str,
        /// What was expected.
        expected: &'static str,
        /// The value given.
        value: f64,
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

#[derive(Debug, Clone, Copy)]
struct Scheduled {
    failure: Failure,
    start_tick: u64,
    end_tick: Option<u64>,
}

/// One channel: configuration, plant, and the state of every stage.
#[derive(Debug, Clone)]
pub(crate) struct Channel {
    pub(crate) cfg: ChannelConfig,
    pub(crate) plant: Plant,
    timeout_ticks: Option<u64>,
    schedule: Vec<Scheduled>,
    pub(crate) failures: ActiveFailures,
    pub(crate) counters: ChannelCounters,
    // Command path state.
    last_cmd: f64,
    last_load: f64,
    last_seq: u64,
    last_stamp: u64,
    last_fresh_tick: u64,
    hyst_prev: f64,
    rate_prev: f64,
    delay_line: Vec<f64>,
    delay_head: usize,
    applied_prev: f64,
    dropout_left: u32,
    noise_rng: Rng,
    dropout_rng: Rng,
}

#[inline]
fn sensor(st: &SensorStage, v: f64, rng: &mut Rng) -> f64 {
    let mut v = v + st.bias;
    if st.noise_std > 0.0 {
        v += st.noise_std * rng.gaussian();
    }
    if st.quantum > 0.0 {
        v = (v / st.quantum).round() * st.quantum;
    }
    v
}

impl Channel {
    pub(crate) fn new(
        cfg: ChannelConfig,
        plant: Plant,
        dt_s: f64,
        seed: u64,
    ) -> Result<Channel, ConfigError> {
        cfg.validate()?;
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
                value: f64::NAN,
            });
        }
        let init = match cfg.position_limits {
            Some(l) => cfg.initial_cmd_rad.clamp(l.min_rad, l.max_rad),
            None => cfg.initial_cmd_rad,
        };
        let len = (cfg.delay.ticks + cfg.delay.max_extra_ticks) as usize + 1;
        let schedule = cfg
            .failures
            .iter()
            .map(|s| Scheduled {
                failure: s.failure,
                start_tick: s.start.tick(dt_s),
                end_tick: s.end.map(|e| e.tick(dt_s)),
            })
            .collect();
        let timeout_ticks = cfg.timeout.map(|t| {
            let k = t.after_s / dt_s;
            let r = k.round();
            if (k - r).abs() <= 1e-9 * r.max(1.0) {
                (r as u64).max(1)
            } else {
                (k.ceil() as u64).max(1)
            }
        });
        // Independent streams so that enabling noise never changes the
        // drop-out pattern and vice versa.
        let mut sm = crate::rng::SplitMix64(seed);
        let noise_rng = Rng::seed_from(sm.next_u64());
        let dropout_rng = Rng::seed_from(sm.next_u64());
        Ok(Channel {
            timeout_ticks,
            schedule,
            failures: ActiveFailures::default(),
            counters: ChannelCounters::default(),
            last_cmd: cfg.initial_cmd_rad,
            last_load: 0.0,
            last_seq: 0,
            last_stamp: 0,
            last_fresh_tick: 0,
            hyst_prev: init,
            rate_prev: init,
            delay_line: vec![init; len],
            delay_head: 0,
            applied_prev: init,
            dropout_left: 0,
            noise_rng,
            dropout_rng,
            cfg,
            plant,
        })
    }

    /// The value a hardover drives the command to.
    fn hardover_target(&self, dir: HardoverDir) -> Option<f64> {
        let (lo, hi) = match (self.cfg.stops, self.cfg.position_limits) {
            (Some(s), _) => (s.min_rad, s.max_rad),
            (None, Some(l)) => (l.min_rad, l.max_rad),
            (None, None) => return None,
        };
        Some(match dir {
            HardoverDir::Max => hi,
            HardoverDir::Min => lo,
        })
    }

    pub(crate) fn set_failure(
        &mut self,
        index: usize,
        f: Failure,
        tick: u64,
    ) -> Result<(), FailureError> {
        f.validate().map_err(|e| FailureError::Parameter {
            channel: index,
            field: e.field,
            expected: e.expected,
            value: e.value,
        })?;
        match f {
            Failure::Stuck => {
                if self.failures.stuck.is_none() {
                    // Latch δ and bring δ̇ to rest in the state itself, so the
                    // state matches what is published and clearing resumes
                    // from it without a jump (JSBSim #119).
                    let d = self.plant.delta();
                    self.plant.set_delta(d, 0.0);
                    self.failures.stuck = Some(d);
                }
            }
            Failure::Hardover(dir) => {
                self.hardover_target(dir)
                    .ok_or(FailureError::NoStop { channel: index })?;
                self.failures.hardover = Some(dir);
            }
            Failure::Float => {
                if !self.plant.has_float() {
                    return Err(FailureError::NoFloatVariant { channel: index });
                }
                self.failures.float = true;
            }
            Failure::Drift { rate_rad_s } => self.failures.drift = Some((rate_rad_s, tick)),
            Failure::Oscillatory {
                amplitude_rad,
                frequency_hz,
            } => self.failures.oscillatory = Some((amplitude_rad, frequency_hz, tick)),
            Failure::Delayed { extra_ticks } => {
                let max = self.cfg.delay.max_extra_ticks;
                if extra_ticks > max {
                    return Err(FailureError::DelayCapacity {
                        channel: index,
                        extra_ticks,
                        max,
                    });
                }
                self.failures.delayed_ticks = extra_ticks;
            }
            Failure::Intermittent {
                start_probability,
                min_ticks,
                max_ticks,
            } => self.failures.intermittent = Some((start_probability, min_ticks, max_ticks)),
        }
        Ok(())
    }

    pub(crate) fn clear_failure(&mut self, kind: FailureKind) {
        let f = &mut self.failures;
        match kind {
            FailureKind::Stuck => f.stuck = None,
            FailureKind::Hardover => f.hardover = None,
            FailureKind::Float => f.float = false,
            FailureKind::Drift => f.drift = None,
            FailureKind::Oscillatory => f.oscillatory = None,
            FailureKind::Delayed => f.delayed_ticks = 0,
            FailureKind::Intermittent => {
                f.intermittent = None;
                self.dropout_left = 0;
            }
        }
    }

    pub(crate) fn clear_all(&mut self) {
        self.failures = ActiveFailures::default();
        self.dropout_left = 0;
    }

    /// One tick of the effects chain and the plant; the status goes to `out`.
    ///
    /// # Real-time
    /// Allocation-free; O(n²) in the plant's states plus O(1) per stage.
    pub(crate) fn step(
        &mut self,
        index: usize,
        k: u64,
        dt: f64,
        input: &ChannelInput,
        out: &mut ChannelStatus,
    ) {
        let mut flags = Flags::NONE;

        // Scheduled failure triggers for this tick. Validated at build, so
        // `set_failure` cannot fail here; a failure is ignored if it somehow did.
        for i in 0..self.schedule.len() {
            let s = self.schedule[i];
            if s.end_tick == Some(k) {
                self.clear_failure(s.failure.kind());
            } else if s.start_tick == k {
                let _ = self.set_failure(index, s.failure, k);
            }
        }

        // 1. NaN/Inf rejection, sample & hold, freshness.
        let c = input.cmd;
        if c.seq != 0 && (c.seq != self.last_seq || c.stamp_ns != self.last_stamp) {
            self.last_seq = c.seq;
            self.last_stamp = c.stamp_ns;
            if c.value.is_finite() {
                self.last_cmd = c.value;
                self.last_fresh_tick = k;
            } else {
                // A rejected command is not fresh: it does not hold off the timeout.
                flags.insert(Flags::REJECTED);
                self.counters.rejected_cmds += 1;
            }
        }
        let l = input.load;
        if l.seq != 0 {
            if l.value.is_finite() {
                self.last_load = l.value;
            } else {
                flags.insert(Flags::REJECTED);
                self.counters.rejected_loads += 1;
            }
        }
        let mut cmd = self.last_cmd;
        let load = self.last_load;

        // 2. Command timeout.
        let mut float = self.failures.float;
        if let (Some(t), Some(timeout)) = (self.timeout_ticks, self.cfg.timeout)
            && k.saturating_sub(self.last_fresh_tick) >= t
        {
            flags.insert(Flags::STALE);
            self.counters.stale_ticks += 1;
            match timeout.action {
                TimeoutAction::Hold => {}
                TimeoutAction::Neutral { position_rad } => cmd = position_rad,
                TimeoutAction::Float => float = true,
            }
        }

        // 3. Failure overrides and additive failures.
        if let Some(dir) = self.failures.hardover
            && let Some(target) = self.hardover_target(dir)
        {
            cmd = target;
        }
        if let Some((rate, onset)) = self.failures.drift {
            cmd += rate * (k - onset) as f64 * dt;
        }
        if let Some((amp, freq, onset)) = self.failures.oscillatory {
            cmd += amp * (core::f64::consts::TAU * freq * (k - onset) as f64 * dt).sin();
        }

        // 4. Deadband (JSBSim FGActuator::Deadband).
        if let Some(db) = self.cfg.deadband {
            let half = 0.5 * db.width_rad;
            cmd = if cmd < -half {
                cmd + half
            } else if cmd > half {
                cmd - half
            } else {
                0.0
            };
        }
        // 5. Hysteresis / backlash (JSBSim FGActuator::Hysteresis).
        if let Some(h) = self.cfg.hysteresis {
            let half = 0.5 * h.width_rad;
            if cmd > self.hyst_prev {
                cmd = self.hyst_prev.max(cmd - half);
            } else if cmd < self.hyst_prev {
                cmd = self.hyst_prev.min(cmd + half);
            }
            self.hyst_prev = cmd;
        }
        // 6. Bias.
        cmd += self.cfg.bias_rad;
        // 7. Position limits.
        if let Some(lim) = self.cfg.position_limits {
            let clipped = cmd.clamp(lim.min_rad, lim.max_rad);
            if clipped != cmd {
                flags.insert(Flags::POSITION_LIMITED);
                self.counters.position_limited_ticks += 1;
            }
            cmd = clipped;
        }
        // 8. Asymmetric rate limit, after the clip: its state never leaves travel.
        if let Some(r) = self.cfg.rate_limit {
            let lo = self.rate_prev - r.down_rad_s * dt;
            let hi = self.rate_prev + r.up_rad_s * dt;
            if cmd > hi || cmd < lo {
                flags.insert(Flags::RATE_LIMITED);
                self.counters.rate_limited_ticks += 1;
                cmd = cmd.clamp(lo, hi);
            }
            self.rate_prev = cmd;
        }
        // 9. Transport delay (+ the delayed failure's extra latency).
        // Wrap by compare, not `%`: a division per tick per channel is measurable.
        let len = self.delay_line.len();
        self.delay_head += 1;
        if self.delay_head == len {
            self.delay_head = 0;
        }
        self.delay_line[self.delay_head] = cmd;
        let delay = (self.cfg.delay.ticks + self.failures.delayed_ticks) as usize;
        let read = if self.delay_head >= delay {
            self.delay_head - delay
        } else {
            self.delay_head + len - delay
        };
        let mut applied = self.delay_line[read];
        // 10. Intermittent drop-outs: the servo keeps the last applied command.
        if let Some((p, lo, hi)) = self.failures.intermittent {
            if self.dropout_left == 0 && self.dropout_rng.uniform() < p {
                self.dropout_left = self.dropout_rng.range_u32(lo, hi);
                self.counters.dropouts += 1;
            }
            if self.dropout_left > 0 {
                self.dropout_left -= 1;
                flags.insert(Flags::DROPOUT);
                applied = self.applied_prev;
            }
        }
        self.applied_prev = applied;

        // 11. Plant. 12. Mechanical stops.
        let u = [applied, load];
        let y = if let Some(latched) = self.failures.stuck {
            [latched, 0.0, 0.0]
        } else {
            // Advance and output in one dispatch; a stop overrides the output.
            let y = self.plant.step(float, u);
            let mut sat = None;
            if let Some(s) = self.cfg.stops {
                let d = self.plant.delta();
                if d > s.max_rad {
                    sat = Some(s.max_rad);
                } else if d < s.min_rad {
                    sat = Some(s.min_rad);
                }
            }
            match sat {
                Some(stop) => {
                    // Clamp in the state itself (δ at the stop, δ̇ = 0) so the
                    // model never winds up beyond the stop.
                    self.plant.set_delta(stop, 0.0);
                    flags.insert(Flags::SATURATED);
                    self.counters.saturated_ticks += 1;
                    [stop, 0.0, 0.0]
                }
                None => y,
            }
        };
        if self.failures.any() {
            flags.insert(Flags::FAILURE);
            self.counters.failure_ticks += 1;
        }

        // 13. Sensor path.
        // Written field by field into the rig's status slot: returning the
        // 64-byte struct by value made the caller copy it back with wider
        // loads than the callee's stores, a store-forwarding stall that
        // perf showed as the hottest instruction of `Rig::step`.
        let s = &self.cfg.sensor;
        let rng = &mut self.noise_rng;
        out.cmd_applied = applied;
        out.load_torque = load;
        out.delta = sensor(&s.delta, y[0], rng);
        out.delta_dot = sensor(&s.delta_dot, y[1], rng);
        out.delta_ddot = sensor(&s.delta_ddot, y[2], rng);
        out.last_seq = self.last_seq;
        out.flags = flags;
        out._reserved = 0;
    }
}
