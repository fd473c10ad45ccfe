//! The one lockstep driver: [`LockstepRunner`] stepped tick by tick from an
//! [`InputSource`], every tick handed to [`TickSink`]s. `actemu sim` (a
//! profile), `actemu run --lockstep` (the ports, [`FromPorts`]), `actemu
//! replay` (the recorded inputs and failure commands) and an embedding
//! program (inputs it sets itself) all step through it.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::channel::FailureError;
use crate::io::{ChannelInput, FailureCommand};
use crate::permit::GateWait;
use crate::runner::LockstepRunner;
use crate::status::ChannelStatus;

/// Why a sink could not take a tick (the run stops there).
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// Where the inputs of each tick come from.
pub trait InputSource {
    /// The sampled inputs of tick `k` (called with k = 0, 1, 2, …):
    /// `Some` to step with exactly these, `None` to sample the rig's ports
    /// (the input bus and the in-tick hooks) as a real-time tick does.
    fn inputs(&mut self, k: u64) -> Option<&[ChannelInput]>;
}

/// The ports are the source: each tick samples the input bus and hooks.
#[derive(Debug, Clone, Copy, Default)]
pub struct FromPorts;

impl InputSource for FromPorts {
    fn inputs(&mut self, _k: u64) -> Option<&[ChannelInput]> {
        None
    }
}

/// Takes every tick of a lockstep run (a CSV or MCAP writer, a tally).
pub trait TickSink {
    /// Tick `k` with the inputs it sampled and the statuses after its step.
    fn tick(
        &mut self,
        k: u64,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), SinkError>;
}

/// How a [`LockstepRunner::run_from`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockstepEnd {
    /// The tick limit was reached.
    TickLimit,
    /// The stop flag was raised.
    Stopped,
}

impl LockstepRunner {
    /// One tick from `source`, handed to every sink.
    pub fn step_from(
        &mut self,
        source: &mut dyn InputSource,
        sinks: &mut [&mut dyn TickSink],
    ) -> Result<(), SinkError> {
        let k = self.rig().tick();
        match source.inputs(k) {
            Some(inputs) => self.step_with(inputs),
            None => self.step(),
        };
        let inputs = self.inputs().channels();
        let status = self.rig().status();
        for s in sinks.iter_mut() {
            s.tick(k, inputs, status)?;
        }
        Ok(())
    }

    /// Steps from `source` until tick `end` (exclusive) or until `stop` is
    /// raised; `progress` is called after every tick with its index (for a
    /// status line or a progress bar: keep it cheap).
    ///
    /// Before each tick it waits until every port's gate grants it
    /// ([`crate::permit`]: the pacing of a port that must see every tick);
    /// a port that gives up ends the run with a [`crate::GateError`].
    pub fn run_from(
        &mut self,
        source: &mut dyn InputSource,
        sinks: &mut [&mut dyn TickSink],
        end: Option<u64>,
        stop: Option<&AtomicBool>,
        progress: &mut dyn FnMut(u64),
    ) -> Result<LockstepEnd, SinkError> {
        loop {
            if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return Ok(LockstepEnd::Stopped);
            }
            let k = self.rig().tick();
            if end.is_some_and(|e| k >= e) {
                return Ok(LockstepEnd::TickLimit);
            }
            for g in self.gates() {
                if g.wait(k, stop)? == GateWait::Stopped {
                    return Ok(LockstepEnd::Stopped);
                }
            }
            self.step_from(source, sinks)?;
            progress(k);
        }
    }

    /// Applies a failure command before the next tick, as the failure queue
    /// drained at that tick's start would (replay re-applies recorded
    /// commands with it).
    pub fn apply(&mut self, cmd: FailureCommand) -> Result<(), FailureError> {
        self.rig_mut().apply(cmd)
    }

    /// The statuses of the last tick (δ, δ̇, δ̈, flags per channel).
    pub fn status(&self) -> &[ChannelStatus] {
        self.rig().status()
    }
}
