//! The transport interface: one [`Port`] trait with a lifecycle that every
//! transport (iceoryx2, ROS 2, SocketCAN, …) implements, and the
//! [`PortContext`] a port is opened with.
//!
//! # Lifecycle
//! 1. **Configure.** A port owns a section of the rig file (`[shm]`,
//!    `[ros2]`, `[can]`). The runtime deserializes the section into the
//!    port's config type and calls [`PortSpec::validate`]; an error names the
//!    key inside the section ([`SectionError`]) and the runtime turns it into
//!    a `file:line:col: section.key: …` rig error. `actemu check` prints
//!    [`PortSpec::check`].
//! 2. **Open.** [`PortSpec::open`] gets a [`PortContext`]: input writers on
//!    the rig's input bus, output rings of whole ticks, failure queues, and
//!    in-tick hooks for ports polled on the real-time thread. It starts the
//!    port's own threads (never the real-time one) and returns the running
//!    [`Port`].
//! 3. **Run.** The executive samples the inputs, steps, pushes every tick to
//!    the rings; [`Port::report`] is read for the status line, the summary,
//!    `/diagnostics` and the MCAP log, all from one [`PortReport`] shape.
//! 4. **Shut down.** After the loop stops, [`Port::shutdown`] stops the
//!    port's threads; [`Port::report`] then gives the final counters.
//!
//! # Real-time
//! Nothing in this module runs on the real-time thread except what a port
//! registers with [`PortContext::in_tick`] ([`TickHook`]s), which must be
//! wait-free and allocation-free. A full ring is counted, never waited on.

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use crate::io::{
    FailureAcks, FailureReceiver, FailureSender, InputBus, InputWriter, OutputReceiver, OutputSink,
    TickHook, failure_queue, failure_queue_acked, output_ring,
};
use crate::runner::{Executive, HookFactory};

/// What a port knows of the rig it serves.
#[derive(Debug, Clone, PartialEq)]
pub struct RigInfo {
    /// The rig's name (`[rig] name`): service, node and topic prefixes.
    pub name: String,
    /// The actuator names, in channel order.
    pub actuators: Vec<String>,
    /// The channels' configurations as the rig file built them, in channel
    /// order (what a run-time limits request is checked against,
    /// [`crate::LimitsRequest::command`]); empty while the rig file is
    /// still being checked.
    pub channels: Vec<crate::ChannelConfig>,
    /// The tick period, s.
    pub dt_s: f64,
    /// The tick rate, Hz.
    pub rate_hz: f64,
    /// True when the rig runs in lockstep (no wall clock).
    pub lockstep: bool,
    /// The real-time loop's SCHED_FIFO priority, if the rig asks for one:
    /// a port's own threads run below it ([`fifo_below`]).
    pub rt_priority: Option<i32>,
}

impl RigInfo {
    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.actuators.len()
    }
}

/// The SCHED_FIFO priority of a port's threads when the real-time loop runs
/// at `rt_priority`: 10 below it (at least 1). Below the loop they can never
/// delay a tick; SCHED_OTHER, they starved behind a FIFO loop on a loaded
/// 2-core machine (measured with the CAN RX task).
pub fn fifo_below(rt_priority: i32) -> i32 {
    (rt_priority - 10).max(1)
}

/// A mistake in a port's rig-file section.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SectionError {
    /// The key inside the section, dotted (`states_qos.depth`); empty for
    /// the section as a whole.
    pub key: String,
    /// What is wrong and what was expected, e.g. `must be >= 1 (got 0)`.
    pub message: String,
}

impl SectionError {
    /// An error at `key` (relative to the section).
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> SectionError {
        SectionError {
            key: key.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for SectionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.key, self.message)
        }
    }
}

impl std::error::Error for SectionError {}

/// What `actemu check` says of a port.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckReport {
    /// Lines describing what the port will do (printed indented).
    pub lines: Vec<String>,
    /// Warnings (the rig still runs).
    pub warnings: Vec<String>,
    /// Errors found only by the check's deeper analysis (e.g. a CAN bus
    /// over 100 % load): `check` exits with the bad-rig code.
    pub errors: Vec<String>,
}

/// Why a port could not open.
pub type PortOpenError = Box<dyn std::error::Error + Send + Sync>;

/// A validated port section, ready to open.
pub trait PortSpec: std::any::Any + fmt::Debug + Send {
    /// The rig-file section this port owns (`"can"`).
    fn section(&self) -> &'static str;
    /// What `actemu check` prints for this port.
    fn check(&self, rig: &RigInfo) -> CheckReport;
    /// Opens the port: takes what it needs from `ctx`, starts its threads.
    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError>;
}

/// A port's health, as `diagnostic_msgs/DiagnosticStatus` levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum Health {
    /// Working.
    #[default]
    Ok,
    /// Working, with rejects, drops or a link down.
    Warn,
    /// Not working.
    Error,
}

impl Health {
    /// `OK`, `WARN`, `ERROR`.
    pub fn as_str(self) -> &'static str {
        match self {
            Health::Ok => "OK",
            Health::Warn => "WARN",
            Health::Error => "ERROR",
        }
    }
}

/// One named counter of a port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counter {
    /// A snake_case name (`commands`, `rejected_dlc`).
    pub name: &'static str,
    /// Its value since the port opened.
    pub value: u64,
}

/// A port's counters and state in one shape: the status line, the
/// end-of-run summary, `/diagnostics` and the MCAP log all read it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PortReport {
    /// The port's section name (`"can"`).
    pub port: &'static str,
    /// Its health now.
    pub health: Health,
    /// A short form for the once-a-second status line
    /// (`can rx 120 rejected 0 tx 480 nobufs 0`).
    pub status: String,
    /// One line for the end-of-run summary.
    pub summary: String,
    /// Every counter, named.
    pub counters: Vec<Counter>,
}

impl PortReport {
    /// The counter `name`, if the port has it.
    pub fn counter(&self, name: &str) -> Option<u64> {
        self.counters
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.value)
    }
}

/// A running transport.
pub trait Port: Send {
    /// The counters now (after [`Port::shutdown`]: the final ones). Called
    /// from the monitor thread about once a second; must not block for long.
    fn report(&self) -> PortReport;
    /// Why the port failed after it was opened and before the first tick
    /// (an in-tick port opens on the real-time thread and reports here).
    fn open_error(&mut self) -> Option<String> {
        None
    }
    /// Stops the port's threads (the loop has stopped). Called once.
    fn shutdown(&mut self) {}
}

/// The tokio runtime of an asynchronous port (feature `tokio`): multi-thread
/// with one worker named `actemu-<section>` (a port's tasks are light, and a
/// second worker would only compete with the real-time thread), timers and
/// I/O enabled, and SCHED_FIFO [`fifo_below`] the loop when the rig asks for
/// a real-time priority (a refusal leaves the thread SCHED_OTHER, as the
/// loop's own setup would). One worker of a multi-thread runtime, not a
/// current-thread runtime: ros2-client endpoints spawned from a
/// current-thread runtime never matched (its upstream issue #58).
#[cfg(feature = "tokio")]
pub fn port_runtime(
    section: &str,
    rig: &RigInfo,
) -> Result<tokio::runtime::Runtime, PortOpenError> {
    let mut b = tokio::runtime::Builder::new_multi_thread();
    b.worker_threads(1)
        .thread_name(format!("actemu-{section}"))
        .enable_all();
    if let Some(p) = rig.rt_priority.map(fifo_below) {
        b.on_thread_start(move || {
            let _ = crate::sched::set_current_thread_fifo(p);
        });
    }
    b.build()
        .map_err(|e| format!("{section} port: cannot start its tokio runtime: {e}").into())
}

/// Ticks of output ring a port gets by default: 250 ms of ticks and at
/// least 64, so a port thread descheduled on a loaded 2-core machine still
/// loses nothing. The byte cap of [`crate::output_ring`] applies on top.
pub fn default_ring_ticks(rate_hz: f64) -> usize {
    ((0.25 * rate_hz).ceil() as usize).max(64)
}

/// Every open port's report now, callable from a port's own thread (for a
/// port that publishes the others' health, e.g. on ROS 2 `/diagnostics`). A
/// port whose report is being taken elsewhere at that moment is left out,
/// so the call never waits.
pub type ReportsProbe = Arc<dyn Fn() -> Vec<PortReport> + Send + Sync>;

/// What a port is opened with: the rig's hand-off points.
pub struct PortContext<'a> {
    rig: &'a RigInfo,
    bus: &'a mut InputBus,
    stop: Arc<AtomicBool>,
    stop_cause: StopCause,
    reports: ReportsProbe,
    sinks: Vec<OutputSink>,
    notifiers: Vec<crate::notify::TickNotifier>,
    gates: Vec<crate::permit::TickGate>,
    failures: Vec<FailureReceiver>,
    hooks: Vec<HookFactory>,
    banner: Vec<String>,
}

impl fmt::Debug for PortContext<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PortContext")
            .field("rig", &self.rig.name)
            .field("sinks", &self.sinks.len())
            .field("hooks", &self.hooks.len())
            .finish()
    }
}

impl<'a> PortContext<'a> {
    /// A context on `bus` for `rig`; `stop` is the run's stop flag and
    /// `reports` gives every open port's report (see [`ReportsProbe`]).
    pub fn new(
        rig: &'a RigInfo,
        bus: &'a mut InputBus,
        stop: Arc<AtomicBool>,
        reports: ReportsProbe,
    ) -> Self {
        PortContext {
            rig,
            bus,
            stop,
            stop_cause: StopCause::default(),
            reports,
            sinks: Vec::new(),
            notifiers: Vec::new(),
            gates: Vec::new(),
            failures: Vec::new(),
            hooks: Vec::new(),
            banner: Vec::new(),
        }
    }

    /// The rig.
    pub fn rig(&self) -> &RigInfo {
        self.rig
    }

    /// A writer on the rig's input bus (one per sending thread).
    pub fn input_writer(&mut self) -> InputWriter {
        self.bus.writer()
    }

    /// An output ring of `capacity_ticks` whole ticks, every `every`-th tick.
    pub fn output_ring(&mut self, capacity_ticks: usize, every: u32) -> OutputReceiver {
        let (sink, rx) = output_ring(capacity_ticks, self.rig.n_channels(), every);
        self.sinks.push(sink);
        rx
    }

    /// A waiter woken after every `every`-th tick has been pushed to the
    /// output rings ([`crate::notify`]), so a port's thread waits for ticks
    /// instead of polling its ring.
    pub fn tick_waiter(&mut self, every: u32) -> std::io::Result<crate::notify::TickWaiter> {
        let (tx, rx) = crate::notify::tick_notifier(every)?;
        self.notifiers.push(tx);
        Ok(rx)
    }

    /// A permit the lockstep driver waits on before each tick
    /// ([`crate::permit`]): for a port that must see every tick of a
    /// lockstep run (`section` names it in the driver's errors). Only
    /// [`RigInfo::lockstep`] runs wait on it; until the port grants, no tick
    /// runs.
    pub fn tick_permit(&mut self, section: &'static str) -> crate::permit::TickPermit {
        let (permit, gate) = crate::permit::tick_permit(section);
        self.gates.push(gate);
        permit
    }

    /// A command queue of `capacity` commands into the tick: failure
    /// commands and limits changes ([`crate::TickCommand`]).
    pub fn failure_queue(&mut self, capacity: usize) -> FailureSender {
        let (tx, rx) = failure_queue(capacity);
        self.failures.push(rx);
        tx
    }

    /// A command queue of `capacity` commands (failures and limits changes)
    /// whose tick acknowledges each command with the tick it acted at and
    /// the rig's verdict ([`crate::failure_queue_acked`]).
    pub fn failure_queue_acked(&mut self, capacity: usize) -> (FailureSender, FailureAcks) {
        let (tx, rx, acks) = failure_queue_acked(capacity);
        self.failures.push(rx);
        (tx, acks)
    }

    /// A hook polled inside every tick, built by `factory` on the real-time
    /// thread (for transports whose handles are not `Send`).
    pub fn in_tick<F>(&mut self, factory: F)
    where
        F: FnOnce() -> Box<dyn TickHook> + Send + 'static,
    {
        self.hooks.push(Box::new(factory));
    }

    /// The run's stop flag: an in-tick port that fails to open raises it
    /// so the loop ends before its first tick.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// A handle that ends the run on request and says who asked (a
    /// control service's `stop`), so the run's summary names it rather
    /// than a signal.
    pub fn stop_requester(&self, who: &'static str) -> StopRequester {
        StopRequester {
            flag: self.stop.clone(),
            cause: self.stop_cause.clone(),
            who,
        }
    }

    /// Who asked the run to stop through a [`StopRequester`], once one has
    /// (the first to ask); shared, so it can be read after the run.
    pub fn stop_cause(&self) -> StopCause {
        self.stop_cause.clone()
    }

    /// Every open port's report, for a port that publishes them.
    pub fn reports_probe(&self) -> ReportsProbe {
        self.reports.clone()
    }

    /// A line for the start-up banner.
    pub fn banner(&mut self, line: impl Into<String>) {
        self.banner.push(line.into());
    }

    /// Gives what the ports took to `exec`; returns it with the banner lines.
    pub fn attach(self, mut exec: Executive) -> (Executive, Vec<String>) {
        for s in self.sinks {
            exec = exec.output(s);
        }
        for n in self.notifiers {
            exec = exec.notifier(n);
        }
        for g in self.gates {
            exec = exec.gate(g);
        }
        for f in self.failures {
            exec = exec.failures(f);
        }
        for h in self.hooks {
            exec = exec.hook(h);
        }
        (exec, self.banner)
    }
}

/// A port's rig-file section as written, deserialized by the runtime (with
/// unknown keys refused and every error placed at its key), then resolved
/// here into the port to open.
///
/// The runtime's registry lists one `PortConfig` type per transport; that
/// line is all a new transport adds outside its own crate.
pub trait PortConfig: fmt::Debug + Sized + Send + 'static {
    /// The section's name (`"can"` for `[can]`).
    const SECTION: &'static str;
    /// The port of a rig without this section (`None`: it stays closed).
    fn absent(rig: &RigInfo) -> Option<Box<dyn PortSpec>> {
        let _ = rig;
        None
    }
    /// Validates the section for `rig` (at load `rig.lockstep` is false):
    /// `Ok(None)` if it disables the port.
    fn resolve(self, rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError>;
}

/// Who asked a run to stop through a [`StopRequester`] (unset: nobody did,
/// so a raised stop flag was a signal or a failed port).
#[derive(Debug, Clone, Default)]
pub struct StopCause(Arc<std::sync::OnceLock<&'static str>>);

impl StopCause {
    /// The first requester's name, if one asked.
    pub fn get(&self) -> Option<&'static str> {
        self.0.get().copied()
    }
}

/// Ends a run on request, recording who asked ([`PortContext::stop_requester`]).
#[derive(Debug, Clone)]
pub struct StopRequester {
    flag: Arc<AtomicBool>,
    cause: StopCause,
    who: &'static str,
}

impl StopRequester {
    /// Raises the run's stop flag, naming this requester as the cause
    /// unless another one asked first.
    pub fn request(&self) {
        let _ = self.cause.0.set(self.who);
        self.flag.store(true, std::sync::atomic::Ordering::SeqCst);
    }
}
