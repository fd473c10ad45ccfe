//! The SocketCAN port of actemu: the native CAN / CAN FD wire protocol
//! (pure encode/decode with rolling counters, range checks and clamping),
//! its DBC export, the worst-case bus-load budget, and the port that binds a
//! CAN interface to the core's input bus and output ring on the runner's
//! tokio runtime. It does not own the runtime, the rig, or the CLI.
//!
//! # Overview
//! - [`CanConfig`]: the rig's `[can]` section, with [`CanConfig::validate`].
//! - [`spawn`] → [`CanPortHandle`] ([`CanPortHandle::stats`] → [`CanStats`]).
//! - [`dbc`]: the protocol as a DBC file; [`bus_load`] → [`BusLoad`] and its
//!   [`BusVerdict`].
//! - The wire, pure functions over `&[u8]` that never panic (the fuzz
//!   targets): [`decode_command`], [`decode_load`], [`decode_state`],
//!   [`CounterTracker::accept`], and the whole receive decision
//!   [`RxDecoder::on_frame`]; [`encode_state`] (layout below).
//! - [`dronecan`]: the DroneCAN servo node ([`DroneCanConfig`], `[dronecan]`)
//!   for PX4 and ArduPilot rigs, with its transport and data types.
//!
//! # Frame layout (defaults: 11-bit ids, little endian, 4-bit counters)
//!
//! | frame | id | len | bytes |
//! |---|---|---|---|
//! | command | `command_base_id + i` (0x100) | 3 (4 with `mode_byte`) | 0–1 δc i16 · 2 counter · 3 mode (0 ACTIVE, 1 HOLD) |
//! | load torque | `load_base_id + i` (0x200) | 3 | 0–1 TL i16 · 2 counter |
//! | state, classic | `state_base_id + i` (0x300) | 8 | one state record |
//! | state, FD | `state_base_id + j` | 8·k → FD length | records of actuators 8j … 8j+k−1 |
//!
//! State record: 0–1 δ i16 · 2–3 δ̇ i16 · 4–5 δ̈ i16 · 6 bits 0–3 flags
//! (SATURATED, STALE, FAILURE, REJECTED), bits 4–7 state counter
//! (`tick / state_every_n_ticks mod 16`) · 7 echo (the counter of the last
//! applied command). Raw `0x8000` is "invalid": rejected in commands and
//! load torques, sent for a non-finite state value; finite state values
//! beyond ±32767 LSB are clamped and flagged SATURATED.
//!
//! Rolling counters (per id): a step of 1 is in sequence; a jump forward of
//! up to half the counter range is accepted and the frames skipped counted
//! as lost; a repeat or a step back is rejected (a second step back in
//! sequence with the first resynchronises). Mode HOLD keeps the last
//! command as a fresh one (it refreshes the command timeout). A classic rig
//! refuses CAN FD frames. See [`CounterTracker`] and [`RxDecoder`].
//!
//! # Example
//! ```
//! use actemu_can::{BusVerdict, CanConfig, bus_load, dbc};
//! let cfg: CanConfig = toml::from_str("interface = \"can0\"\nmode = \"fd\"")?;
//! cfg.validate(8)?;
//! // 16 command/load FD frames per ms dominate: 89 % of a 1/5 Mbit/s bus.
//! assert_eq!(bus_load(&cfg, 8, 1000.0).verdict(), BusVerdict::Warn);
//! let names: Vec<String> = (0..8).map(|i| format!("fin{i}")).collect();
//! assert!(dbc(&cfg, &names, 1000.0).contains("BO_ 768 STATE_0: 64 ACTEMU"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod budget;
mod config;
mod dbc;
pub mod dronecan;
pub mod link;
mod port;
mod rx;
mod section;
mod wire;

pub use crate::budget::{
    BusLoad, BusVerdict, MessageLoad, REFUSE_LOAD, WARN_LOAD, bus_load, classic_frame_bits,
    fd_frame_bits,
};
pub use crate::config::{
    ByteOrder, CanConfig, CanConfigError, CanMode, IdFormat, MAX_CMD_FULL_SCALE_RAD,
    MAX_LOAD_FULL_SCALE, Scaling,
};
pub use crate::dbc::{dbc, dbc_name};
pub use crate::dronecan::DroneCanConfig;
pub use crate::port::{
    ActuatorStats, CanOpenError, CanPortHandle, CanStats, RejectCounts, spawn, state_values,
    wire_flags,
};
pub use crate::rx::{FrameKind, RxAction, RxDecoder, RxEvent, RxFrame};
pub use crate::wire::{
    Accepted, Command, CounterTracker, DecodedState, FD_ACTUATORS_PER_FRAME, INVALID_RAW, LOAD_LEN,
    Load, Mode, RejectClass, STATE_RECORD_LEN, StateValues, WireFlags, command_len, decode_command,
    decode_load, decode_state, dequantize, encode_command, encode_load, encode_state, fd_len,
    quantize,
};
