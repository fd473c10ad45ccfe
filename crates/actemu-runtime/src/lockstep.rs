//! The one lockstep driver: a rig stepped without a wall clock, tick by
//! tick, from an [`InputSource`], every tick handed to [`TickSink`]s. `actemu
//! sim` (a profile), `actemu run --lockstep` (the ports) and an embedding
//! program (inputs it sets itself) all step through it; `actemu replay`
//! steps it with the recorded inputs.

use std::sync::atomic::{AtomicBool, Ordering};

use actemu_core::{
    ChannelInput, ChannelStatus, Executive, FailureCommand, FailureError, InputFrame,
    LockstepRunner, Rig, TimingStats,
};

use crate::profile::Stager;
use crate::rig::LoadedRig;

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

impl InputSource for Stager<'_> {
    fn inputs(&mut self, k: u64) -> Option<&[ChannelInput]> {
        Some(Stager::inputs(self, k))
    }
}

/// Takes every tick of a lockstep run.
pub trait TickSink {
    /// Tick `k` with the inputs it sampled and the statuses after its step.
    fn tick(
        &mut self,
        k: u64,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), SinkError>;
}

/// How a [`Lockstep::run`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockstepEnd {
    /// The tick limit was reached.
    TickLimit,
    /// The stop flag was raised.
    Stopped,
}

/// A rig stepped without a wall clock.
#[derive(Debug)]
pub struct Lockstep {
    runner: LockstepRunner,
    n: usize,
}

impl Lockstep {
    /// The rig of `rig`, fresh (tick 0), with no port attached.
    pub fn new(rig: &LoadedRig) -> Lockstep {
        Lockstep::from_executive(Executive::new(rig.build_rig(), rig.sched))
    }

    /// The rig of `exec`, with whatever ports, rings and hooks it carries
    /// (hooks are built on this thread).
    pub fn from_executive(exec: Executive) -> Lockstep {
        let runner = exec.into_lockstep();
        let n = runner.rig().n_channels();
        Lockstep { runner, n }
    }

    /// An input frame for this rig (all channels at their initial values).
    pub fn inputs(&self) -> InputFrame {
        InputFrame::new(self.n)
    }

    /// One tick with exactly `inputs`; returns the statuses (δ, δ̇, δ̈,
    /// flags per channel).
    pub fn step(&mut self, inputs: &InputFrame) -> &[ChannelStatus] {
        self.runner.step_with(inputs.channels())
    }

    /// One tick from `source`, handed to every sink.
    pub fn step_from(
        &mut self,
        source: &mut dyn InputSource,
        sinks: &mut [&mut dyn TickSink],
    ) -> Result<(), SinkError> {
        let k = self.runner.rig().tick();
        match source.inputs(k) {
            Some(inputs) => self.runner.step_with(inputs),
            None => self.runner.step(),
        };
        let inputs = self.runner.inputs().channels();
        let status = self.runner.rig().status();
        for s in sinks.iter_mut() {
            s.tick(k, inputs, status)?;
        }
        Ok(())
    }

    /// Steps from `source` until tick `end` (exclusive) or until `stop` is
    /// raised; `progress` is called after every tick with its index (for a
    /// status line or a progress bar: keep it cheap).
    pub fn run(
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
            let k = self.runner.rig().tick();
            if end.is_some_and(|e| k >= e) {
                return Ok(LockstepEnd::TickLimit);
            }
            self.step_from(source, sinks)?;
            progress(k);
        }
    }

    /// Applies a failure command now (it acts from the next tick on), as a
    /// failure queue drained at the start of that tick would.
    pub fn apply(&mut self, cmd: FailureCommand) -> Result<(), FailureError> {
        self.runner.rig_mut().apply(cmd)
    }

    /// The statuses of the last tick.
    pub fn status(&self) -> &[ChannelStatus] {
        self.runner.rig().status()
    }

    /// The next tick's index (= ticks stepped so far).
    pub fn tick(&self) -> u64 {
        self.runner.rig().tick()
    }

    /// The inputs sampled at the last tick.
    pub fn sampled(&self) -> &[ChannelInput] {
        self.runner.inputs().channels()
    }

    /// The rig (counters, failures).
    pub fn rig(&self) -> &Rig {
        self.runner.rig()
    }

    /// Timing statistics (only TET is meaningful in lockstep).
    pub fn stats(&self) -> &TimingStats {
        self.runner.stats()
    }
}
