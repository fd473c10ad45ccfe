//! A rig: N channels of mixed models stepped together on one tick index.

use crate::batching::Lanes;
use crate::channel::{ActiveFailures, Channel, ChannelCounters, FailureError, LimitsError};
use crate::config::{ChannelConfig, ConfigError, Failure, FailureKind, PositionLimits, RateLimit};
use crate::io::{FailureAction, FailureCommand, InputFrame};
use crate::plant::{ChannelPlant, ChannelPlantSpec, PlantError};
use crate::rng::SplitMix64;
use crate::status::ChannelStatus;

/// A run-time change of one channel's limits ([`Rig::set_limits`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LimitsCommand {
    /// Channel index.
    pub channel: u32,
    /// The new command rate limit, if it changes.
    pub rate_limit: Option<RateLimit>,
    /// The new command position limits, if they change.
    pub position_limits: Option<PositionLimits>,
}

impl LimitsCommand {
    /// The change in words, for logs and answers:
    /// `limits elevon_lo rate 0.1 rad/s position -0.2..0.2 rad` (`name` is
    /// the channel's actuator; an asymmetric rate shows up and down).
    pub fn describe(&self, name: &str) -> String {
        let mut t = format!("limits {name}");
        if let Some(r) = self.rate_limit {
            if r.up_rad_s == r.down_rad_s {
                t += &format!(" rate {} rad/s", r.up_rad_s);
            } else {
                t += &format!(" rate up {} down {} rad/s", r.up_rad_s, r.down_rad_s);
            }
        }
        if let Some(p) = self.position_limits {
            t += &format!(" position {}..{} rad", p.min_rad, p.max_rad);
        }
        t
    }
}

/// Why a rig could not be built. Names the channel by index and name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RigBuildError {
    /// The rig's `dt_s` is not finite and positive.
    #[error("rig dt_s must be finite and > 0 (got {0})")]
    Dt(f64),
    /// The rig has no channel.
    #[error("rig has no channel")]
    NoChannels,
    /// The rig has more than [`MAX_CHANNELS`](crate::MAX_CHANNELS) channels.
    #[error("rig has {0} channels, at most {max} are allowed", max = crate::MAX_CHANNELS)]
    TooManyChannels(usize),
    /// A channel's configuration is invalid.
    #[error("channel {index} ({name:?}): {source}")]
    Config {
        /// Channel index.
        index: usize,
        /// Channel name.
        name: String,
        /// What is wrong (boxed: it keeps every error that carries a
        /// `RigBuildError` small).
        source: Box<ConfigError>,
    },
    /// A channel's plant cannot be stepped.
    #[error("channel {index} ({name:?}): {source}")]
    Plant {
        /// Channel index.
        index: usize,
        /// Channel name.
        name: String,
        /// What is wrong.
        source: PlantError,
    },
    /// A channel's model was discretized for another sample time.
    #[error("channel {index} ({name:?}): model dt_s is {model_dt_s}, rig dt_s is {rig_dt_s}")]
    DtMismatch {
        /// Channel index.
        index: usize,
        /// Channel name.
        name: String,
        /// The model's dt.
        model_dt_s: f64,
        /// The rig's dt.
        rig_dt_s: f64,
    },
}

/// Builds a [`Rig`]: `RigBuilder::new(dt_s).seed(s).channel(cfg, spec)….build()?`.
#[derive(Debug, Clone)]
pub struct RigBuilder {
    dt_s: f64,
    seed: u64,
    batching: bool,
    channels: Vec<(ChannelConfig, ChannelPlantSpec)>,
}

impl RigBuilder {
    /// A rig ticking every `dt_s` seconds (every model must be discretized
    /// for exactly this `dt_s`), seed 0.
    pub fn new(dt_s: f64) -> RigBuilder {
        RigBuilder {
            dt_s,
            seed: 0,
            batching: true,
            channels: Vec::new(),
        }
    }
    /// The seed of every random stream of the rig (sensor noise and
    /// intermittent drop-outs; each channel gets its own streams from it).
    pub fn seed(mut self, seed: u64) -> RigBuilder {
        self.seed = seed;
        self
    }
    /// Whether [`Rig::step`] steps the plants of channels that share a
    /// kernel size together (default `true`). The outputs are the same bits
    /// either way; `false` steps every channel alone, the baseline of the
    /// batching bench.
    pub fn batching(mut self, on: bool) -> RigBuilder {
        self.batching = on;
        self
    }
    /// Adds a channel (its index is the number of channels added before it):
    /// a linear [`PlantSpec`](crate::PlantSpec) or a physical-mode
    /// [`PhysicalSpec`](crate::PhysicalSpec).
    pub fn channel(
        mut self,
        config: ChannelConfig,
        plant: impl Into<ChannelPlantSpec>,
    ) -> RigBuilder {
        self.channels.push((config, plant.into()));
        self
    }
    /// Validates every channel and allocates everything the tick will need.
    pub fn build(self) -> Result<Rig, RigBuildError> {
        let dt = self.dt_s;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(RigBuildError::Dt(dt));
        }
        if self.channels.is_empty() {
            return Err(RigBuildError::NoChannels);
        }
        if self.channels.len() > crate::MAX_CHANNELS {
            return Err(RigBuildError::TooManyChannels(self.channels.len()));
        }
        let mut sm = SplitMix64(self.seed);
        let mut channels = Vec::with_capacity(self.channels.len());
        for (index, (cfg, spec)) in self.channels.into_iter().enumerate() {
            let name = cfg.name.clone();
            let plant = ChannelPlant::new(spec).map_err(|source| RigBuildError::Plant {
                index,
                name: name.clone(),
                source,
            })?;
            // Exact match: a model made for another dt is a different model.
            if plant.dt_s() != dt {
                return Err(RigBuildError::DtMismatch {
                    index,
                    name,
                    model_dt_s: plant.dt_s(),
                    rig_dt_s: dt,
                });
            }
            let ch = Channel::new(cfg, plant, dt, sm.next_u64()).map_err(|source| {
                RigBuildError::Config {
                    index,
                    name,
                    source: Box::new(source),
                }
            })?;
            channels.push(ch);
        }
        let n = channels.len();
        Ok(Rig {
            lanes: Lanes::build(&channels, self.batching),
            channels,
            tick: 0,
            dt_s: dt,
            status: vec![ChannelStatus::default(); n],
            failure_errors: 0,
            last_failure_error: None,
        })
    }
}

/// N channels of mixed models on one tick index k (t = k·dt).
///
/// # Real-time
/// [`Rig::step`] and the failure methods are allocation-free and lock-free.
#[derive(Debug, Clone)]
pub struct Rig {
    channels: Vec<Channel>,
    /// The channels whose plants are stepped together, by kernel size.
    lanes: Lanes,
    tick: u64,
    dt_s: f64,
    status: Vec<ChannelStatus>,
    failure_errors: u64,
    last_failure_error: Option<FailureError>,
}

impl Rig {
    /// Steps every channel once with the sampled `inputs` (tick k = [`Rig::tick`]
    /// before the call), then advances the tick index. Channels beyond
    /// `inputs.len()` see no new input.
    ///
    /// Channels whose plants share a fixed-size kernel (two or more of one
    /// size) have their plants stepped together, lane by lane across
    /// channels ([`PlantBatch`](crate::PlantBatch)); the outputs are bit for
    /// bit those of stepping each channel alone.
    pub fn step(&mut self, inputs: &InputFrame) -> &[ChannelStatus] {
        let k = self.tick;
        self.lanes
            .step(&mut self.channels, k, inputs, &mut self.status);
        self.tick += 1;
        &self.status
    }

    /// How many channels have their plants stepped in a batch (the rest
    /// step alone: a size no other channel shares, or no fixed-size kernel).
    pub fn batched_channels(&self) -> usize {
        self.lanes.batched()
    }

    /// The index of the next tick to run (= ticks run so far).
    pub fn tick(&self) -> u64 {
        self.tick
    }
    /// The tick period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.channels.len()
    }
    /// The statuses of the last tick.
    pub fn status(&self) -> &[ChannelStatus] {
        &self.status
    }
    /// A channel's configuration.
    pub fn config(&self, channel: usize) -> Option<&ChannelConfig> {
        self.channels.get(channel).map(|c| &c.cfg)
    }
    /// A channel's plant state vector.
    pub fn state(&self, channel: usize) -> Option<&[f64]> {
        self.channels.get(channel).map(|c| c.plant().state())
    }
    /// Sets a channel's plant state (initial conditions; length must match).
    pub fn set_state(&mut self, channel: usize, x: &[f64]) -> bool {
        match self.channels.get_mut(channel) {
            Some(c) if c.plant().n_states() == x.len() => {
                c.plant_mut().state_mut().copy_from_slice(x);
                true
            }
            _ => false,
        }
    }
    /// A channel's counters.
    pub fn counters(&self, channel: usize) -> Option<ChannelCounters> {
        self.channels.get(channel).map(|c| c.counters())
    }
    /// A channel's active failures.
    pub fn failures(&self, channel: usize) -> Option<ActiveFailures> {
        self.channels.get(channel).map(|c| c.failures())
    }
    fn get(&mut self, channel: usize) -> Result<&mut Channel, FailureError> {
        let n_channels = self.channels.len();
        self.channels
            .get_mut(channel)
            .ok_or(FailureError::NoSuchChannel {
                channel,
                n_channels,
            })
    }
    /// Activates a failure now: it acts from the next [`Rig::step`] on
    /// (onset = [`Rig::tick`]).
    pub fn set_failure(&mut self, channel: usize, failure: Failure) -> Result<(), FailureError> {
        let tick = self.tick;
        self.get(channel)?.set_failure(channel, failure, tick)
    }
    /// Clears one kind of failure; the channel resumes from its current state.
    pub fn clear_failure(&mut self, channel: usize, kind: FailureKind) -> Result<(), FailureError> {
        self.get(channel)?.clear_failure(kind);
        Ok(())
    }
    /// Clears every failure of a channel.
    pub fn clear_all_failures(&mut self, channel: usize) -> Result<(), FailureError> {
        self.get(channel)?.clear_all();
        Ok(())
    }
    /// Applies a queued failure command; an error is also counted
    /// ([`Rig::failure_command_errors`]).
    pub fn apply(&mut self, cmd: FailureCommand) -> Result<(), FailureError> {
        let ch = cmd.channel as usize;
        let r = match cmd.action {
            FailureAction::Set(f) => self.set_failure(ch, f),
            FailureAction::Clear(k) => self.clear_failure(ch, k),
            FailureAction::ClearAll => self.clear_all_failures(ch),
        };
        if let Err(e) = r {
            self.failure_errors += 1;
            self.last_failure_error = Some(e);
        }
        r
    }
    /// Changes a channel's limits at run time, from the next [`Rig::step`]
    /// on: the command rate limit and/or the command position limits
    /// (`None` keeps that one). Only limits the channel was built with can
    /// change (a stage is never added at run time); the rate limiter goes on
    /// from its current output, so a change never makes the command jump.
    /// The mechanical stops and the hardover target stay as built.
    ///
    /// # Real-time
    /// Allocation-free, O(1).
    pub fn set_limits(&mut self, cmd: LimitsCommand) -> Result<(), LimitsError> {
        let n_channels = self.channels.len();
        let channel = cmd.channel as usize;
        let dt_s = self.dt_s;
        self.channels
            .get_mut(channel)
            .ok_or(LimitsError::NoSuchChannel {
                channel,
                n_channels,
            })?
            .set_limits(channel, cmd.rate_limit, cmd.position_limits, dt_s)
    }
    /// Failure commands that could not be applied, and the last such error.
    pub fn failure_command_errors(&self) -> (u64, Option<FailureError>) {
        (self.failure_errors, self.last_failure_error)
    }
}
