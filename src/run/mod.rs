//! Running a rig: the instance lock, the monitor (status line, tally, log),
//! and the transports attached to the executive.

pub mod lock;
pub mod monitor;
#[cfg(feature = "mcap")]
pub mod record;
#[cfg(any(feature = "ros2", feature = "can"))]
pub mod runtime;
#[cfg(feature = "shm")]
pub mod shm;
pub mod transports;
