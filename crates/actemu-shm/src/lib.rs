//! The actemu iceoryx2 shared-memory port. A rig named `<rig>` owns three
//! publish-subscribe services: clients publish deflection commands on
//! `actemu/<rig>/command` and hinge load torques on `actemu/<rig>/load_torque`;
//! the emulator publishes every tick's state on `actemu/<rig>/state`. The
//! emulator side is polled from the real-time tick (no event wake-ups, no
//! blocking; `poll` allocation-free, `publish_state` one small allocation
//! inside iceoryx2, see [`ShmPort`]); the client side is for flight
//! software, vehicle simulations and tests. This crate knows nothing of
//! models, configs or scheduling: it moves [`ChannelStatus`]-shaped data.
//!
//! # Overview
//! - [`ShmPort`]: the emulator side, created on the real-time thread;
//!   [`ShmPort::poll`] drains inputs, [`ShmPort::publish_state`] publishes.
//! - [`ShmClient`]: connects to a running rig, sends, reads the state stream.
//! - [`ctl_request`]: the client of a running rig's control service
//!   (`actemu/<rig>/ctl`, request-response: status, failures, stop), which
//!   the `[shm]` port serves from a thread of its own.
//! - [`ShmLimits`]: every iceoryx2 QoS value, in one place.
//! - [`cleanup_dead_nodes`]: removes what killed processes left behind, from
//!   a non-real-time thread.
//! - [`ping`]: the latency measurement (publish → state with that seq).
//!
//! # Wire layout
//! All payloads are `#[repr(C)]`, 8-byte aligned, host byte order
//! (little-endian on every supported target), with no implicit padding. The
//! iceoryx2 type name is compared when a service is opened, so a client with
//! another layout version gets `IncompatibleTypes` instead of garbage.
//! Capacity is fixed at [`MAX_CHANNELS`] = 64; a rig uses the first
//! `n_channels` entries. The Python twin is `python/actemu_shm.py`.
//!
//! `Command` (type name `actemu.Command.v1`, 544 B) and `LoadTorque`
//! (`actemu.LoadTorque.v1`, 544 B, same layout):
//!
//! | offset | field | type | meaning |
//! |---|---|---|---|
//! | 0 | `seq` | u64 | sender's sequence number, from 1 (0 = "none") |
//! | 8 | `t_ns` | u64 | sender's CLOCK_MONOTONIC at publish, ns |
//! | 16 | `valid_mask` | u64 | bit i set: `values[i]` is valid for channel i |
//! | 24 | `n_channels` | u32 | the sender's idea of the rig's channel count |
//! | 28 | `_reserved` | u32 | 0 |
//! | 32 | `values` | f64 × 64 | δc in rad (`Command`) / TL in model torque unit (`LoadTorque`) |
//!
//! `State` (`actemu.State.v1`, 3616 B):
//!
//! | offset | field | type | meaning |
//! |---|---|---|---|
//! | 0 | `tick` | u64 | tick index k |
//! | 8 | `t_s` | f64 | rig time k·dt, s |
//! | 16 | `stamp_ns` | u64 | emulator's CLOCK_MONOTONIC at publish, ns |
//! | 24 | `n_channels` | u32 | valid entries in `channels` |
//! | 28 | `_reserved` | u32 | 0 |
//! | 32 + 56·i | `channels[i]` | `StateChannel` | i < 64; entries ≥ `n_channels` are 0 |
//!
//! `StateChannel` (56 B, the wire twin of [`ChannelStatus`]):
//!
//! | offset | field | type | meaning |
//! |---|---|---|---|
//! | 0 | `cmd_applied` | f64 | δc the plant was driven with this tick, rad |
//! | 8 | `load_torque` | f64 | sampled TL, model torque unit |
//! | 16 | `delta` | f64 | δ, rad |
//! | 24 | `delta_dot` | f64 | δ̇, rad/s |
//! | 32 | `delta_ddot` | f64 | δ̈, rad/s² |
//! | 40 | `last_seq` | u64 | `seq` of the last command applied to this channel (0 = none) |
//! | 48 | `flags` | u32 | [`Flags`] bits: 0 saturated, 1 rate-limited, 2 stale, 3 rejected, 4 failure, 5 position-limited |
//! | 52 | `_reserved` | u32 | 0 |
//!
//! # Validity and refusals
//! - Per channel, validity is the mask bit, not a NaN: a channel whose bit
//!   is clear keeps its last command; a NaN whose bit is set is passed to the
//!   rig, which rejects and flags it (`REJECTED`).
//! - Every service carries the attribute [`CHANNELS_ATTRIBUTE`] =
//!   the rig's channel count. [`ShmClient::open`] with another count gets
//!   [`ClientOpenError::ChannelCountMismatch`] (a Python client likewise
//!   checks it). A message that still arrives with a wrong `n_channels`, or
//!   a mask bit at or above it, is dropped whole and counted in
//!   [`PollStats`] / [`ShmCounters`]; neither side crashes.
//! - The state service allows one publisher, so a second emulator of the
//!   same rig gets [`PortOpenError::RigAlreadyRunning`].
//! - iceoryx2's signal handling is off in every node this crate creates
//!   ([`SignalHandlingMode::Disabled`](iceoryx2::prelude::SignalHandlingMode)):
//!   SIGINT/SIGTERM belong to the emulator binary.
//!
//! # Example
//! ```
//! use actemu_core::ChannelStatus;
//! use actemu_shm::{Input, ShmClient, ShmLimits, ShmPort};
//!
//! let rig = format!("doc-{}", std::process::id());
//! let mut port = ShmPort::open_or_create(&rig, 2, &ShmLimits::default())?;
//! let mut client = ShmClient::open(&rig, 2)?;
//! let sent = client.send_command_masked(0b10, &[0.0, 0.1])?;
//!
//! let mut channels = [ChannelStatus::default(); 2];
//! port.poll(|input| match input {
//!     Input::Command { channel, value, seq, .. } => {
//!         channels[channel].cmd_applied = value;
//!         channels[channel].last_seq = seq;
//!     }
//!     Input::LoadTorque { channel, value, .. } => channels[channel].load_torque = value,
//! });
//! port.publish_state(0, 0.0, &channels)?;
//!
//! let state = client.receive_state()?.expect("a state");
//! assert_eq!(state.channels[1].cmd_applied, 0.1);
//! assert_eq!(state.channels[1].last_seq, sent.seq);
//! assert_eq!(state.channels[0].last_seq, 0); // bit 0 was clear
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod cleanup;
mod client;
mod ctl;
mod latency;
mod limits;
mod names;
mod payload;
mod port;
mod section;

pub use actemu_core::{ChannelStatus, Flags};

pub use crate::{
    cleanup::{CleanupError, CleanupReport, NodeSummary, cleanup_dead_nodes, list_nodes},
    client::{ClientOpenError, ClientSendError, Sent, ShmClient},
    ctl::{
        CtlError, CtlReply, CtlRequest, CtlResponse, MAX_ANSWER, MAX_REQUEST, ctl_request,
        ctl_service_name,
    },
    latency::{LatencyStats, PingError, PingOptions, PingReport, ping},
    limits::ShmLimits,
    names::{
        CHANNELS_ATTRIBUTE, ServiceKind, is_valid_channel_count, is_valid_rig_name, monotonic_ns,
        service_name,
    },
    payload::{
        COMMAND_TYPE_NAME, Command, LOAD_TORQUE_TYPE_NAME, LoadTorque, MAX_CHANNELS,
        STATE_TYPE_NAME, State, StateChannel, channel_mask,
    },
    port::{
        ConnectedClients, Input, InputReject, PollStats, PortOpenError, PublishError, ShmCounters,
        ShmPort, decode_command, decode_load_torque,
    },
    section::{ShmSection, ShmSpec},
};

/// Sets iceoryx2's log level for this process (its default prints warnings
/// such as "No config file was loaded" on stderr). Call it once at start-up,
/// before opening a port or client.
pub fn set_iceoryx2_log_level(level: iceoryx2::prelude::LogLevel) {
    iceoryx2::prelude::set_log_level(level);
}

pub use iceoryx2::prelude::LogLevel;
