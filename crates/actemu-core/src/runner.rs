//! The executive: a rig plus its inputs, failure queue, output rings and
//! hooks, run either on the wall clock ([`Executive::run`]) or without one
//! ([`LockstepRunner`]). Both run the very same tick function, so the same
//! sampled inputs give bit-identical outputs.

use crate::clock;
use crate::io::{
    Applied, AppliedFailure, AppliedLimits, ChannelInput, FailureLogSink, FailureReceiver,
    InputFrame, InputSampler, OutputSink, TickCommand, TickFrame, TickHook,
};
use crate::notify::TickNotifier;
use crate::permit::TickGate;
use crate::rig::Rig;
use crate::scenario::Scenario;
use crate::sched::{
    OverrunPolicy, SchedConfig, SchedError, SetupWarning, apply_thread_setup, request_cpu_latency,
};
use crate::stats::{Histogram, Summary};
use crate::status::{ChannelStatus, TickTiming};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Builds a hook on the thread that will run it.
pub type HookFactory = Box<dyn FnOnce() -> Box<dyn TickHook> + Send>;

/// Timing statistics of a run.
#[derive(Debug, Clone, Default)]
pub struct TimingStats {
    /// Wake latency (actual wake − deadline, negative values counted as 0), ns.
    pub wake_latency: Histogram,
    /// Task execution time: wake to the end of the hooks' publish, ns.
    pub tet: Histogram,
    /// Ticks that ended after the next tick's deadline.
    pub overruns: u64,
    /// Periods not run under `Skip` / `HaltAfter`.
    pub skipped_periods: u64,
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunOutcome {
    /// The stop flag was raised.
    Stopped,
    /// The configured number of ticks ran.
    TickLimit,
    /// `HaltAfter(n)` saw its n-th overrun.
    HaltedOnOverruns,
}

/// What a real-time run reports.
#[derive(Debug)]
pub struct RunReport {
    /// How it ended.
    pub outcome: RunOutcome,
    /// Ticks run.
    pub ticks: u64,
    /// Settings that were configured but refused (each reported once).
    pub warnings: Vec<SetupWarning>,
    /// Wake latency summary, ns.
    pub wake_latency: Summary,
    /// TET summary, ns.
    pub tet: Summary,
    /// Overruns.
    pub overruns: u64,
    /// Periods skipped.
    pub skipped_periods: u64,
    /// Ticks dropped per output ring (in the order the sinks were added).
    pub dropped_ticks: Vec<u64>,
    /// The rig after the run (state, counters, failures).
    pub rig: Rig,
}

struct Engine {
    rig: Rig,
    sampler: Option<InputSampler>,
    failures: Vec<FailureReceiver>,
    failure_log: Option<FailureLogSink>,
    sinks: Vec<OutputSink>,
    notifiers: Vec<TickNotifier>,
    hooks: Vec<Box<dyn TickHook>>,
    scenario: Option<Scenario>,
    frame: InputFrame,
    stats: TimingStats,
}

impl Engine {
    /// One tick. `wake_ns` is when the tick started (CLOCK_MONOTONIC),
    /// `stamp_ns` its deadline on CLOCK_REALTIME (0 in lockstep).
    /// `replay` replaces sampling: the frame is set to exactly these inputs.
    fn tick(
        &mut self,
        wake_ns: u64,
        wake_latency_ns: i64,
        stamp_ns: u64,
        replay: Option<&[ChannelInput]>,
    ) -> TickTiming {
        // Queued commands first: one queued before tick k's sample acts at tick k.
        for rx in &mut self.failures {
            for _ in 0..rx.consumer.buffer().capacity() {
                match rx.consumer.pop() {
                    Ok(cmd) => {
                        let tick = self.rig.tick();
                        let applied = match cmd {
                            TickCommand::Failure(command) => Applied::Failure(AppliedFailure {
                                tick,
                                command,
                                result: self.rig.apply(command),
                            }),
                            TickCommand::Limits(command) => Applied::Limits(AppliedLimits {
                                tick,
                                command,
                                result: self.rig.set_limits(command),
                            }),
                        };
                        if let Some(log) = &mut self.failure_log {
                            log.push(applied);
                        }
                        if let Some(acks) = &mut rx.acks {
                            let _ = acks.push(applied);
                        }
                    }
                    Err(_) => break,
                }
            }
        }
        if let Some(s) = &mut self.scenario {
            s.start_tick(self.rig.tick(), &mut self.rig, self.failure_log.as_mut());
        }
        match replay {
            Some(inputs) => self.frame.copy_from(inputs),
            None => {
                if let Some(s) = &mut self.sampler {
                    s.sample(&mut self.frame);
                }
                let k = self.rig.tick();
                for h in &mut self.hooks {
                    h.sample(k, &mut self.frame);
                }
            }
        }
        let tick = self.rig.tick();
        if let Some(s) = &self.scenario {
            s.override_inputs(tick, &mut self.frame);
        }
        let t_s = tick as f64 * self.rig.dt_s();
        let status = self.rig.step(&self.frame);
        if let Some(s) = &mut self.scenario {
            s.end_tick(status);
        }
        let frame = TickFrame {
            tick,
            t_s,
            wake_latency_ns,
            inputs: self.frame.channels(),
            status,
        };
        for h in &mut self.hooks {
            h.publish(&frame);
        }
        let tet_ns = clock::now_ns().saturating_sub(wake_ns);
        let timing = TickTiming {
            wake_latency_ns,
            tet_ns,
            overruns: self.stats.overruns,
            stamp_ns,
        };
        for s in &mut self.sinks {
            s.push_tick(&frame, timing);
        }
        // After the push: a woken port finds the tick in its ring.
        for n in &self.notifiers {
            n.notify(tick);
        }
        self.stats
            .wake_latency
            .record(wake_latency_ns.max(0) as u64);
        self.stats.tet.record(tet_ns);
        timing
    }
}

/// Touches 256 KiB of stack once so that, under mlockall, the loop never
/// takes a page fault growing its stack.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; 256 * 1024];
    std::hint::black_box(&mut buf);
}

/// A rig with its inputs, failure queue, outputs, hooks and schedule.
///
/// ```
/// use actemu_core::{ChannelConfig, Executive, RigBuilder, SchedConfig};
/// use actemu_core::testing::servo_with_float;
/// let rig = RigBuilder::new(1e-3).channel(ChannelConfig::default(), servo_with_float(1e-3, 60.0)).build()?;
/// let mut lockstep = Executive::new(rig, SchedConfig::new(1_000_000)).into_lockstep();
/// lockstep.run(10);
/// assert_eq!(lockstep.rig().tick(), 10);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Executive {
    rig: Rig,
    sampler: Option<InputSampler>,
    failures: Vec<FailureReceiver>,
    failure_log: Option<FailureLogSink>,
    sinks: Vec<OutputSink>,
    notifiers: Vec<TickNotifier>,
    gates: Vec<TickGate>,
    factories: Vec<HookFactory>,
    scenario: Option<Scenario>,
    sched: SchedConfig,
    max_ticks: Option<u64>,
}

impl core::fmt::Debug for Executive {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Executive")
            .field("channels", &self.rig.n_channels())
            .field("sinks", &self.sinks.len())
            .field("hooks", &self.factories.len())
            .field("sched", &self.sched)
            .finish()
    }
}

impl Executive {
    /// An executive for `rig` scheduled by `sched`, with no input, output or hook yet.
    pub fn new(rig: Rig, sched: SchedConfig) -> Executive {
        Executive {
            rig,
            sampler: None,
            failures: Vec::new(),
            failure_log: None,
            sinks: Vec::new(),
            notifiers: Vec::new(),
            gates: Vec::new(),
            factories: Vec::new(),
            scenario: None,
            sched,
            max_ticks: None,
        }
    }
    /// Samples inputs from this bus every tick.
    pub fn inputs(mut self, sampler: InputSampler) -> Executive {
        self.sampler = Some(sampler);
        self
    }
    /// Drains this command queue (failure commands and limits changes) at
    /// the start of every tick (add one queue
    /// per sending thread; each is single-producer).
    pub fn failures(mut self, rx: FailureReceiver) -> Executive {
        self.failures.push(rx);
        self
    }
    /// Logs every command (failure or limits) drained from the command queues, with the
    /// tick it was applied at, to this log (the MCAP recorder's, so that
    /// replay re-applies it at the same tick).
    pub fn failure_log(mut self, sink: FailureLogSink) -> Executive {
        self.failure_log = Some(sink);
        self
    }
    /// Pushes every tick (as decimated) to this ring.
    pub fn output(mut self, sink: OutputSink) -> Executive {
        self.sinks.push(sink);
        self
    }
    /// Signals this notifier after every tick has been pushed to the rings
    /// ([`crate::notify`]).
    pub fn notifier(mut self, n: TickNotifier) -> Executive {
        self.notifiers.push(n);
        self
    }
    /// In lockstep, waits on this gate before each tick of
    /// [`LockstepRunner::run_from`] ([`crate::permit`]); a real-time run
    /// ignores it.
    pub fn gate(mut self, g: TickGate) -> Executive {
        self.gates.push(g);
        self
    }
    /// Adds a hook, built by `factory` on the thread that runs the loop.
    pub fn hook<F>(mut self, factory: F) -> Executive
    where
        F: FnOnce() -> Box<dyn TickHook> + Send + 'static,
    {
        self.factories.push(Box::new(factory));
        self
    }
    /// Runs this scenario in every tick ([`crate::scenario`]): due actions
    /// at the tick's start (failure commands after the failure queue's, and
    /// logged in the failure log), overrides after sampling, conditions
    /// after the step.
    pub fn scenario(mut self, s: Scenario) -> Executive {
        self.scenario = Some(s);
        self
    }
    /// Stops the run after `n` ticks.
    pub fn max_ticks(mut self, n: u64) -> Executive {
        self.max_ticks = Some(n);
        self
    }

    fn into_engine(self) -> (Engine, SchedConfig, Option<u64>) {
        let n = self.rig.n_channels();
        let hooks = self.factories.into_iter().map(|f| f()).collect();
        (
            Engine {
                rig: self.rig,
                sampler: self.sampler,
                failures: self.failures,
                failure_log: self.failure_log,
                sinks: self.sinks,
                notifiers: self.notifiers,
                hooks,
                scenario: self.scenario,
                frame: InputFrame::new(n),
                stats: TimingStats::default(),
            },
            self.sched,
            self.max_ticks,
        )
    }

    /// The same rig without a wall clock (hooks are built on this thread).
    pub fn into_lockstep(mut self) -> LockstepRunner {
        let gates = std::mem::take(&mut self.gates);
        let (engine, _, _) = self.into_engine();
        LockstepRunner { engine, gates }
    }

    /// Runs the loop on the calling thread until `stop` is raised, the tick
    /// limit is reached or `HaltAfter` halts.
    ///
    /// Set-up (hooks, priority, affinity, mlockall) happens first; a refused
    /// setting becomes a [`SetupWarning`] in the report and the run goes on.
    /// The first deadline is one period after set-up.
    pub fn run(self, stop: &AtomicBool) -> Result<RunReport, SchedError> {
        self.sched.validate()?;
        let rig_dt_ns = (self.rig.dt_s() * 1e9).round() as u64;
        if rig_dt_ns != self.sched.period_ns {
            return Err(SchedError::PeriodMismatch {
                period_ns: self.sched.period_ns,
                rig_dt_ns,
            });
        }
        let mut warnings = apply_thread_setup(&self.sched);
        let _cpu_latency = request_cpu_latency(&self.sched, &mut warnings);
        if self.sched.mlockall {
            prefault_stack();
        }
        let (mut e, sched, max_ticks) = self.into_engine();
        let period = sched.period_ns;
        // One offset for the whole run: stamps are deadlines, never drift.
        let wall = crate::stamp::RealtimeMap::measure();
        let mut deadline = clock::now_ns() + period;
        let mut outcome = RunOutcome::TickLimit;
        let mut ticks = 0u64;
        loop {
            if stop.load(Ordering::Relaxed) {
                outcome = RunOutcome::Stopped;
                break;
            }
            if max_ticks.is_some_and(|m| ticks >= m) {
                break;
            }
            clock::sleep_until_ns(deadline);
            let wake = clock::now_ns();
            e.tick(
                wake,
                wake as i64 - deadline as i64,
                wall.realtime_ns(deadline),
                None,
            );
            ticks += 1;
            deadline += period;
            let end = clock::now_ns();
            if end > deadline {
                e.stats.overruns += 1;
                match sched.overrun {
                    OverrunPolicy::CatchUp => {}
                    OverrunPolicy::Skip | OverrunPolicy::HaltAfter(_) => {
                        let missed = (end - deadline) / period + 1;
                        deadline += missed * period;
                        e.stats.skipped_periods += missed;
                    }
                }
                if let OverrunPolicy::HaltAfter(n) = sched.overrun
                    && e.stats.overruns >= n
                {
                    outcome = RunOutcome::HaltedOnOverruns;
                    break;
                }
            }
        }
        Ok(RunReport {
            outcome,
            ticks,
            warnings,
            wake_latency: e.stats.wake_latency.summary(),
            tet: e.stats.tet.summary(),
            overruns: e.stats.overruns,
            skipped_periods: e.stats.skipped_periods,
            dropped_ticks: e.sinks.iter().map(|s| s.dropped_ticks()).collect(),
            rig: e.rig,
        })
    }

    /// Runs the loop on a new thread named `actemu-rt` (see [`Executive::run`]).
    pub fn spawn(
        self,
        stop: Arc<AtomicBool>,
    ) -> Result<std::thread::JoinHandle<Result<RunReport, SchedError>>, SchedError> {
        std::thread::Builder::new()
            .name("actemu-rt".into())
            .spawn(move || self.run(&stop))
            .map_err(|e| SchedError::Spawn(e.raw_os_error().unwrap_or(0)))
    }
}

/// The rig stepped without a wall clock: as fast as possible ([`run`](LockstepRunner::run))
/// or one tick per call ([`step`](LockstepRunner::step)), for software-in-the-loop
/// runs, replay and tests. Inputs, failure queue, hooks and rings work as in
/// real time; wake latency is 0.
pub struct LockstepRunner {
    engine: Engine,
    gates: Vec<TickGate>,
}

impl core::fmt::Debug for LockstepRunner {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("LockstepRunner")
            .field("tick", &self.engine.rig.tick())
            .finish()
    }
}

impl LockstepRunner {
    /// One tick: sample the bus and hooks, step, publish.
    pub fn step(&mut self) -> &[ChannelStatus] {
        self.engine.tick(clock::now_ns(), 0, 0, None);
        self.engine.rig.status()
    }
    /// One tick with exactly these sampled inputs (replay): the bus and the
    /// hooks' `sample` are bypassed; failure queue, hooks' `publish` and
    /// rings run as usual.
    pub fn step_with(&mut self, inputs: &[ChannelInput]) -> &[ChannelStatus] {
        self.engine.tick(clock::now_ns(), 0, 0, Some(inputs));
        self.engine.rig.status()
    }
    /// `n` ticks as fast as possible.
    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.engine.tick(clock::now_ns(), 0, 0, None);
        }
    }
    /// The rig.
    pub fn rig(&self) -> &Rig {
        &self.engine.rig
    }
    /// The rig, writable (failures, initial state).
    pub fn rig_mut(&mut self) -> &mut Rig {
        &mut self.engine.rig
    }
    /// The inputs sampled at the last tick.
    pub fn inputs(&self) -> &InputFrame {
        &self.engine.frame
    }
    /// Timing statistics (TET only is meaningful in lockstep).
    pub fn stats(&self) -> &TimingStats {
        &self.engine.stats
    }
    /// The ports' gates ([`crate::permit`]): [`LockstepRunner::run_from`]
    /// waits on each before every tick; [`LockstepRunner::step`] does not.
    pub fn gates(&self) -> &[TickGate] {
        &self.gates
    }
}
