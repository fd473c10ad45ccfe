//! The actemu runtime: everything between a discretized actuator model and a
//! transport. No transport or logging crate is a dependency of this crate.
#![deny(missing_docs)]

mod status;

pub use crate::status::{ChannelStatus, Flags, TickTiming};
