//! The actemu runtime: everything between a discretized actuator model and a
//! transport — the plant stepper, the per-channel effects chain and failures,
//! the rig of N channels, the fixed-rate scheduler with timing statistics,
//! lockstep mode, the wait-free hand-off to and from transports and the
//! `Port` trait they implement. No transport or logging crate is a
//! dependency of this crate (`tokio`, behind the feature of that name, only
//! for `port_runtime`).
//!
//! # Overview
//! - [`RigBuilder`] / [`Rig`]: N channels of mixed models ([`PlantSpec`] +
//!   [`ChannelConfig`]) stepped on one tick index.
//! - [`Executive`]: a rig with an [`InputBus`] sampler, a failure queue,
//!   output rings of whole ticks ([`output_ring`], read with
//!   [`OutputReceiver::pop_tick`] into a [`TickBuf`]) and [`TickHook`]s, run
//!   on absolute deadlines ([`SchedConfig`]); [`LockstepRunner`] runs the
//!   same tick without a clock, and is the one lockstep driver
//!   ([`LockstepRunner::run_from`] an [`InputSource`] into [`TickSink`]s).
//! - [`Port`]: the transport interface every port implements, with its
//!   lifecycle ([`PortConfig`] → [`PortSpec`] → [`Port`]), the
//!   [`PortContext`] it opens with and the [`PortReport`] it gives.
//! - [`ChannelStatus`] / [`Flags`]: what every channel reports every tick.
//! - [`Failure`] / [`FailureKind`] and [`FailureRequest`]: the failure
//!   modes, their names, and the one-line request syntax that sets them at
//!   run time.
//! - [`RigDescription`] / [`ActuatorDescription`]: the canonical
//!   description of a rig (config text, dt, seed, per actuator its channel
//!   config and continuous and discrete matrices), the one a run builds its
//!   rig from ([`RigDescription::build_rig`]) and a log stores.
//!
//! # The effects chain, in order
//! Every stage is optional. Each is a small crate-private struct with its
//! own state and one `apply` method (its name is given in brackets; they
//! live in the `chain` module); a stage that is off costs one branch. At
//! tick k each channel runs:
//!
//! *Command path (on δc)*
//! 1. **Input rejection** (`CommandGuard`) — a command that is not finite
//!    or beyond the channel's reach ([`ChannelBounds`]), or a non-finite
//!    TL, is rejected, the last valid value is held, [`Flags::REJECTED`] is
//!    raised and counted, once per sample. A rejected command does not
//!    count as fresh for the timeout.
//! 2. **Command timeout** (`TimeoutWatch`) — if no fresh (new sequence
//!    number or stamp, finite) command arrived for `after_s` (rounded up to
//!    ticks), the action runs and [`Flags::STALE`] is raised: `Hold` keeps
//!    the last valid command, `Neutral` commands the neutral position (the
//!    rate limit, required, moves it there), `Float` runs the plant's float
//!    variant.
//! 3. **Failure overrides and additive failures** (`FailureOverrides`) —
//!    `hardover` replaces the command by the stop (mechanical stop if
//!    configured, else the position limit); `drift` adds
//!    `rate·(k − onset)·dt`; `oscillatory` adds `A·sin(2πf(k − onset)·dt)`
//!    (both zero at onset).
//! 4. **Deadband** (`Deadband`; JSBSim `FGActuator` form: zero inside
//!    ±w/2, shifted by w/2 outside).
//! 5. **Hysteresis / backlash** (`Backlash`; JSBSim form).
//! 6. **Bias** (`Bias`).
//! 7. **Position limits** (`PositionClip`) — clip,
//!    [`Flags::POSITION_LIMITED`].
//! 8. **Asymmetric rate limit** (`RateLimiter`) — [`Flags::RATE_LIMITED`].
//!    It runs *after* the clip, so its state never winds up beyond travel.
//!    JSBSim's order (lag → rate limit → deadband → hysteresis → bias →
//!    delay → clip) rate limits first and clips last: a command beyond
//!    travel drags the limiter's state past the limit, and on reversal the
//!    output sits at the limit until the state has slewed back — a dead
//!    time that no real servo has. Clipping first also keeps the bias
//!    inside travel.
//! 9. **Transport delay** (`DelayLine`) of `delay.ticks` (+ a `delayed`
//!    failure's extra ticks) in a pre-allocated delay line.
//! 10. **Intermittent drop-outs** (`Dropout`, seeded) — during a drop-out
//!     the servo keeps the last applied command; [`Flags::DROPOUT`].
//!
//! *Plant and load*
//! 11. **Plant** (`PlantStage`) `x ← Φx + Γu`, `u = [δc applied, TL]`,
//!     with the nominal matrices, or the float variant (`float` failure or
//!     timeout action). `stuck` freezes the state and latches δ with
//!     δ̇ = δ̈ = 0 (JSBSim #119: stuck latches the output, not zero); at its
//!     onset δ̇ is zeroed in the state too, so state and output agree.
//! 12. **Mechanical stops on δ** (`MechanicalStops`) — past a stop δ is
//!     clamped and δ̇ set to 0 *in the state* (no wind-up beyond the stop),
//!     δ̈ published as 0, [`Flags::SATURATED`].
//!
//! *Sensor path (on what is published)*
//! 13. **Sensor** (`SensorPath`) — per output δ, δ̇, δ̈: bias, then seeded
//!     Gaussian noise, then quantization.
//! 14. **Plant guard** — an output that is not finite, or a |δ| beyond
//!     [`PLANT_GUARD_PER_REACH`] × the reach, is never published: the last
//!     δ is held, the plant restarts from rest there, and
//!     [`Flags::PLANT_FAULT`] is raised and counted.
//!
//! Every size and value is bounded by [`ChannelConfig::validate`] before
//! anything is allocated (see [`ChannelBounds`], [`MAX_DELAY_TICKS`]).
//!
//! The published sample of tick k is `y = Cx[k+1] + Du[k]`: the plant's
//! output at the end of the tick's hold interval, so a command applied at
//! tick k already moves δ published at tick k.
//!
//! Scheduled failures ([`ChannelConfig::failures`], `FailureSchedule`) are
//! set and cleared at the start of their tick, before stage 1; every
//! failure's name is [`FailureKind::as_str`], and [`FailureRequest::parse`]
//! reads the one-line failure request syntax.
//!
//! Clearing a failure never touches the state: the channel resumes from
//! where it is, without a jump.
//!
//! # I/O latency contract
//! An input published by a writer (or a failure command queued) before tick
//! k's sample is applied at tick k, never later: latency is at most one tick
//! plus the transport's own. Several writers are merged per channel and
//! field by freshest arrival stamp.
//!
//! # Determinism
//! The tick index is the time base; the random streams (noise, drop-outs)
//! are xoshiro256** seeded from the rig seed; so the same sampled inputs give
//! bit-identical outputs, in real time or in lockstep, on the same build.
//!
//! # Example
//! ```
//! use actemu_core::{ChannelConfig, InputFrame, PositionLimits, RigBuilder};
//! use actemu_core::testing::servo_with_float;
//! let cfg = ChannelConfig {
//!     position_limits: Some(PositionLimits { min_rad: -0.3, max_rad: 0.3 }),
//!     ..Default::default()
//! };
//! let mut rig = RigBuilder::new(1e-3).channel(cfg, servo_with_float(1e-3, 60.0)).build()?;
//! let mut inputs = InputFrame::new(1);
//! inputs.set_cmd(0, 0.5, 1, 0);
//! let status = rig.step(&inputs);
//! assert_eq!(status[0].cmd_applied, 0.3);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod batching;
mod chain;
#[cfg(test)]
mod chain_tests;
mod channel;
pub mod clock;
mod config;
mod csv;
mod description;
mod io;
mod limits_request;
mod lockstep;
mod names;
pub mod notify;
mod outfile;
pub mod permit;
mod plant;
mod port;
mod request;
mod rig;
mod rng;
mod runner;
pub mod scenario;
mod sched;
pub mod stamp;
mod stats;
mod status;
#[cfg(any(test, feature = "testing"))]
pub mod testing;

pub use crate::channel::{
    ActiveFailures, ChannelCounters, FailureError, LimitsError, PLANT_GUARD_PER_REACH,
};
pub use crate::config::{
    ChannelBounds, ChannelConfig, CommandTimeout, ConfigError, Deadband, FULL_TURN_RAD, Failure,
    FailureKind, HardoverDir, Hysteresis, MAX_DELAY_TICKS, MIN_QUANTUM, MIN_QUANTUM_PER_REACH,
    PositionLimits, REACH_PER_TRAVEL, RateLimit, ScheduledFailure, Sensor, SensorStage, Stops,
    TimeoutAction, TransportDelay, Trigger, UnknownFailureKind, UnknownHardoverDir, display_number,
};
pub use crate::csv::{csv_cells, csv_header, csv_row, csv_state_cells, csv_state_columns};
pub use crate::description::{
    ActuatorDescription, ContinuousDescription, DescriptionError, DiscreteDescription,
    PhysicalDescription, RigDescription, RowMajorMatrix, SiteDescription,
};
pub use crate::io::{
    Applied, AppliedFailure, AppliedLimits, ChannelInput, FailureAcks, FailureAction,
    FailureCommand, FailureLogReceiver, FailureLogSink, FailureReceiver, FailureSender, InputBus,
    InputFrame, InputSampler, InputWriter, OUTPUT_RECORD_BYTES, OUTPUT_RING_MAX_BYTES,
    OutputReceiver, OutputRecord, OutputSink, Sample, TickBuf, TickCommand, TickFrame, TickHook,
    WriteError, failure_log, failure_queue, failure_queue_acked, output_ring, output_ring_capacity,
};
pub use crate::limits_request::{
    LimitKey, LimitValue, LimitsChange, LimitsRequest, LimitsRequestError,
};
pub use crate::lockstep::{FromPorts, InputSource, LockstepEnd, SinkError, TickSink};
pub use crate::names::{MAX_CHANNELS, is_valid_actuator_name, is_valid_rig_name};
pub use crate::names::{RIG_NAME_RULE, ros_namespace, ros_token};
pub use crate::outfile::create_output_file;
pub use crate::permit::{GateError, TickGate, TickPermit};
pub use crate::plant::{
    ChannelPlantSpec, Law, MAX_SUBSTEP_PHASE, MAX_SUBSTEPS, NonlinearError, NonlinearPlant,
    Nonlinearities, PhysicalSpec, Plant, PlantBatch, PlantBatchError, PlantError, PlantSpec, Site,
    hinge_sites, positive_parameter, substep_count,
};
#[cfg(feature = "tokio")]
pub use crate::port::port_runtime;
pub use crate::port::{
    CheckReport, Counter, Health, Port, PortConfig, PortContext, PortOpenError, PortReport,
    PortSpec, ReportsProbe, RigInfo, SectionError, StopCause, StopRequester, default_ring_ticks,
    fifo_below,
};
pub use crate::request::{FailureParseError, FailureRequest, FailureTarget};
pub use crate::rig::{LimitsCommand, Rig, RigBuildError, RigBuilder};
pub use crate::rng::{Rng, SplitMix64};
pub use crate::runner::{
    Executive, HookFactory, LockstepRunner, RunOutcome, RunReport, TimingStats,
};
pub use crate::sched::{
    CpuLatencyRequest, OverrunPolicy, SchedConfig, SchedError, SetupWarning, apply_thread_setup,
    request_cpu_latency, set_current_thread_fifo,
};
pub use crate::stats::{Histogram, Summary};
pub use crate::status::{ChannelStatus, Flags, TickTiming};
