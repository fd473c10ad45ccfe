//! What a program embedding actemu needs between a rig file and a running
//! emulator: the rig-file loader with its spanned errors, the input profile
//! reader, the CSV writer, the port registry, the run monitor, the instance
//! lock, and the run session of `actemu run`. It parses no command line;
//! what a run has to say goes to a callback, and only the monitor's status
//! line is written to stderr directly.
//!
//! # Overview
//! - [`rig::load`] → [`LoadedRig`]: a rig file read, validated (every
//!   mistake as `file:line:col: key: message`) and resolved into the core's
//!   types, with its ports' validated sections.
//! - [`ports::Ports`]: the ports of a rig opened on an
//!   [`Executive`](actemu_core::Executive), through the [`ports::REGISTRY`].
//! - [`session::run`]: what `actemu run` does (lock, ports, log, monitor,
//!   real time or lockstep, summary), for any program that runs a rig.
//! - [`LoadedRig::lockstep`] → [`LockstepRunner`], the one lockstep
//!   driver (in `actemu-core`): the rig stepped without a wall clock from
//!   an [`InputSource`] (a [`profile::Stager`], the ports, a recorded log),
//!   every tick handed to [`TickSink`]s (CSV, MCAP, the monitor's tally,
//!   [`metrics::RunMetrics`]).
//! - [`LoadedRig::set_param`]: one parameter changed (`sim --set`, `sweep
//!   --vary`): a model parameter, a physical-mode non-linearity, a limit
//!   or a scheduled failure, checked and rebuilt as loading does.
//! - [`sweep`]: the cases of a grid or Monte Carlo sweep, one case run,
//!   the summary table (what `actemu sweep` does, without its threads).
//!
//! # Example
//! Load a shipped rig, step it in lockstep with inputs, read δ, δ̇, δ̈:
//! ```
//! use actemu_runtime::{InputFrame, rig};
//! let rig = rig::load("../../launch-configs/shuttle-elevons.toml".as_ref())?;
//! let mut sim = rig.lockstep();
//! let mut inputs = InputFrame::new(rig.actuators.len());
//! for k in 0..100u64 {
//!     inputs.set_cmd(0, 0.05, k + 1, 0); // 0.05 rad on channel 0, new seq each tick
//!     inputs.set_load(0, 1000.0, k + 1, 0); // hinge load torque, the model's unit
//!     sim.step_with(inputs.channels());
//! }
//! let s = &sim.status()[0];
//! println!("delta {} rad, rate {} rad/s, accel {} rad/s^2", s.delta, s.delta_dot, s.delta_ddot);
//! assert!(s.delta > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

pub mod csvout;
mod exit;
pub mod lock;
#[cfg(feature = "mcap")]
pub mod log_events;
pub mod metrics;
pub mod monitor;
pub mod ports;
pub mod profile;
#[cfg(feature = "mcap")]
pub mod record;
pub mod rig;
pub mod scenario;
pub mod session;
pub mod sweep;

pub use crate::exit::Exit;
pub use crate::rig::{LoadedRig, RigError, RigErrors};
pub use actemu_core::{
    ChannelStatus, FromPorts, InputFrame, InputSource, LockstepEnd, LockstepRunner, SinkError,
    TickSink,
};
