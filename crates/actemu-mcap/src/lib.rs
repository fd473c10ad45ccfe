//! MCAP recording of every actemu tick, off the real-time thread, and the
//! tools that read the logs back: `log info`, `log csv`, `log recover` and
//! bit-exact `replay --verify`. This crate owns the `mcap` dependency; it
//! does not parse rig configs or run the CLI (the `actemu` binary wires it).
//!
//! # Overview
//! - [`Recorder::spawn`] → [`RecorderHandle`]: a thread that polls the
//!   core's wait-free [`OutputReceiver`](actemu_core::OutputReceiver) (and
//!   the executive's failure log) and writes MCAP, a whole tick at a time
//!   ([`OutputReceiver::pop_tick`](actemu_core::OutputReceiver::pop_tick));
//!   size the ring with [`ring_capacity_ticks`]. [`LogWriter`] is the same writer driven
//!   synchronously (lockstep `sim`).
//! - [`RigDescription`](actemu_core::RigDescription): what the log stores
//!   about the rig (config text, version, dt, seed, per actuator its channel
//!   config and continuous and discrete matrices), as metadata records; the
//!   description is the core's, and its
//!   [`build_rig`](actemu_core::RigDescription::build_rig) rebuilds the rig
//!   for replay.
//! - [`log_info`], [`log_csv`], [`recover`], [`verify`]: the tools;
//!   [`read_log_bytes`]: a whole log from memory, strictly (the fuzz entry
//!   point).
//!
//! # Damage
//! Every length in the file is bounded by the bytes that remain before
//! anything is allocated, every chunk's CRC is checked before any of its
//! records is used, the data-section and summary CRCs at their records, and
//! every actemu metadata record carries its own `crc32` key (metadata lies
//! outside the chunks, so an unfinished log is covered too). `log csv`,
//! `replay` and [`read_log_bytes`] refuse a damaged log
//! ([`ReadError::Damaged`]); `log csv` and [`read_log_bytes`] also refuse
//! an unfinished one (`log csv --partial` writes every intact tick and says
//! what it left out); `log info` lists the damage; `log recover` keeps every
//! intact chunk and whole ticks only, and reads its output back before
//! renaming it into place.
//! - [`LogConfig`]: the rig TOML's `[log]` section.
//! - [`TickEncoder`], [`EdgeEvents`], [`Topics::view_schemas`]: each topic's
//!   CDR payload, the flag-edge events and the schemas, shared with the live
//!   view (`actemu-live`) so that both carry the same bytes.
//!
//! # Compression
//! Chunks are written by the crate's own chunk writer (standard MCAP with
//! the `mcap` crate's record types; each chunk built in a reused buffer and
//! compressed in one call): zstd level 1 by default, and while the
//! [`Recorder`] thread's ring is more than half full, LZ4 (see
//! [`LogWriter::fall_back_on_backlog`]; `benches/record.rs` measures both).
//!
//! # Topics (all `ros2msg` schemas with dependencies appended, `cdr` encoding)
//! | topic | type | content |
//! |---|---|---|
//! | `/<rig>/joint_states` | `sensor_msgs/msg/JointState` | names, δ, δ̇, effort = TL applied |
//! | `/<rig>/dynamic_joint_states` | `control_msgs/msg/DynamicJointState` | per actuator [`DYNAMIC_INTERFACES`](actemu_msgs::DYNAMIC_INTERFACES): `position, velocity, acceleration, command, load_torque, flags, last_seq` |
//! | `/<rig>/commands` | `std_msgs/msg/Float64MultiArray` | the sampled δc of the tick |
//! | `/<rig>/load_torque` | `std_msgs/msg/Float64MultiArray` | the sampled TL of the tick |
//! | `/<rig>/timing` | `actemu_msgs/msg/TickTiming` | wake latency, TET, overruns, drops |
//! | `/<rig>/events` | `actemu_msgs/msg/Event` | failures set/cleared/active, timeouts, rejected input, overruns, drops, notes |
//! | `/<rig>/actemu/tick` | `actemu_msgs/msg/Tick` | lossless: sampled inputs (value, seq, stamp) and full status of every channel |
//!
//! The `actemu_msgs` schemas are ordinary `ros2msg` text (see [`TickMsg`],
//! [`TimingMsg`], [`EventMsg`]), so Foxglove and the `mcap-ros2-support`
//! Python decoder read every topic. Message log time and publish time are
//! `time_origin_ns + k·round(dt·1e9)`; the sequence is the tick index mod 2³².
//!
//! # Metadata records
//! - `actemu`: `format` (`actemu-mcap/1`), `actemu_version`, `rig`, `dt_s`,
//!   `period_ns`, `rate_hz`, `seed`, `time_origin_ns`, `n_actuators`,
//!   `actuators` (JSON list), `topic_prefix`.
//! - `actemu.rig_config`: `path`, `text` (the rig TOML as given).
//! - `actemu.actuator.<i>`: `index`, `name`, `model`, `channel_config`
//!   (JSON of [`actemu_core::ChannelConfig`]), `delta_state`,
//!   `delta_dot_state`, `nominal` and `float` (JSON
//!   [`actemu_core::DiscreteDescription`]: Φ, Γ, C, D row-major, dt),
//!   `continuous` and `continuous_float` (JSON
//!   [`actemu_core::ContinuousDescription`]: A, B, C, D, state names),
//!   `initial_state`, `mode` (`"linear"` or `"physical"`) and `physical`
//!   (JSON of [`actemu_core::PhysicalDescription`]: every non-linearity
//!   parameter by name, or `null`; replay rebuilds a physical channel from
//!   `continuous` with them; a log without the key is linear).
//! - `actemu.summary` (at finish, or written by [`recover`]): `ticks`,
//!   `first_tick`, `last_tick`, `dropped_ticks`, `dropped_failures`,
//!   `overruns`, `failure_commands`, `events`, `messages`, `finished_by`.
//!
//! Every actemu metadata record also carries `crc32`: the CRC-32 of its
//! other keys and values (each length-prefixed), checked on read.
//!
//! JSON numbers are shortest round-trip, so every `f64` reads back bit for bit.
//!
//! # Example
//! ```
//! use actemu_core::{
//!     ActuatorDescription, ChannelConfig, Executive, RigDescription, SchedConfig, failure_log,
//!     output_ring,
//! };
//! use actemu_core::testing::servo_with_float;
//! use actemu_mcap::{LogConfig, LogWriter, verify};
//! let dir = std::env::temp_dir().join(format!("actemu-mcap-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let path = dir.join("doc.mcap");
//! let cfg = ChannelConfig { name: "elevon".into(), ..Default::default() };
//! let plant = servo_with_float(1e-3, 60.0);
//! let record = RigDescription::new("doc", 1e-3, 1).actuator(ActuatorDescription::new(&cfg, &plant));
//! let (sink, mut rx) = output_ring(64, 1, 1);
//! let (fsink, mut frx) = failure_log(16);
//! let mut sim = Executive::new(record.build_rig()?, SchedConfig::new(1_000_000))
//!     .output(sink).failure_log(fsink).into_lockstep();
//! let mut log = LogWriter::create(&path, &LogConfig::default(), &record)?;
//! let mut inputs = [actemu_core::ChannelInput::default()];
//! for k in 0..100u64 {
//!     inputs[0].cmd = actemu_core::Sample { value: 0.1, seq: k + 1, stamp_ns: k };
//!     sim.step_with(&inputs);
//!     log.drain(&mut rx, Some(&mut frx))?;
//! }
//! log.finish()?;
//! assert!(verify(&path)?.passed());
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod chunked;
mod config;
mod encode;
mod meta;
mod msgs;
mod reader;
mod recorder;
mod tools;
mod writer;

pub use crate::config::{LogCompression, LogConfig, LogConfigError, default_log_path};
pub use crate::encode::{EdgeEvent, EdgeEvents, TickEncoder, TopicSchema};
pub use crate::meta::MAX_MODEL_STATES;
pub use crate::meta::{FORMAT, MetaError};
pub use crate::msgs::{EventMsg, TickMsg, TimingMsg};
pub use crate::reader::{Damage, MAX_CHUNK_BYTES, MAX_CHUNK_RATIO, MAX_RECORD_BYTES, ReadError};
pub use crate::recorder::{
    Note, RING_RECORD_BYTES, Recorder, RecorderHandle, ring_capacity_ticks,
    ring_capacity_ticks_for, thread_cpu_ns,
};
pub use crate::tools::{
    ChannelInfo, CsvError, CsvReport, DamageInfo, FailureInfo, LogContents, LogInfo, LoggedMessage,
    Mismatch, VerifyError, VerifyReport, VerifyStop, log_csv, log_info, read_log_bytes,
    recorded_rig, recover, rewrite, verify,
};
pub use crate::writer::{
    EventSource, LIMITS_EVENT, LIMITS_REFUSED_EVENT, LogWriter, TickEvent, limits_event,
};
pub use crate::writer::{RecordError, RecordOpenError, RecordSummary, RecorderStats, Topics};
