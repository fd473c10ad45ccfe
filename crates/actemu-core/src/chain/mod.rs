//! The stages of the effects chain, one small struct each with its own state
//! and one `apply` method; [`Channel::step`](crate::channel::Channel) strings
//! them together in the order documented on the crate root.
//!
//! A stage that is configured off is either an `Option` that is `None` (the
//! command-shaping stages, through [`CommandStage`]) or checks one field
//! first and returns its input, so an unused stage costs a branch. The
//! stages never allocate after construction.

mod command;
mod delay;
mod failure;
mod plant;
mod sensor;
mod shaping;

pub(crate) use command::{CommandGuard, TimeoutWatch};
pub(crate) use delay::DelayLine;
pub(crate) use failure::{Dropout, Due, FailureOverrides, FailureSchedule};
pub(crate) use plant::{MechanicalStops, PlantStage};
pub(crate) use sensor::SensorPath;
pub(crate) use shaping::{Backlash, Bias, Deadband, PositionClip, RateLimiter};

use crate::status::Flags;

/// A stage on the command δc that maps one value to one value, raising
/// flags as it goes. `Option<S>` is a stage too: `None` passes the command
/// through untouched.
pub(crate) trait CommandStage {
    /// Shapes `cmd` for this tick.
    fn apply(&mut self, cmd: f64, flags: &mut Flags) -> f64;
}

impl<S: CommandStage> CommandStage for Option<S> {
    #[inline(always)]
    fn apply(&mut self, cmd: f64, flags: &mut Flags) -> f64 {
        match self {
            Some(s) => s.apply(cmd, flags),
            None => cmd,
        }
    }
}
