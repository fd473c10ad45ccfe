//! A rig served to its transports, in real time or in lockstep, until the
//! stop flag, the tick limit or the overrun policy ends it: what `actemu
//! run` does, for any program that wants to run a rig. It takes the
//! instance lock, opens the ports through the registry, records the log,
//! runs the monitor (status line, tally) and gives the summary; the lines
//! it has to say go to the caller's `say`, which `actemu run` prints on
//! stderr.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use actemu_core::{
    Executive, FromPorts, InputBus, LockstepEnd, RunOutcome, SchedError, Summary, TickSink,
    apply_thread_setup, output_ring, request_cpu_latency,
};

use crate::exit::Exit;
use crate::lock::{LockError, RigLock};
use crate::monitor::{self, CsvLog, Tally, us};
use crate::ports::{OpenError, Ports};
use crate::rig::{LoadedRig, LogFormat};
use crate::scenario::LoadedScenario;

/// How to run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunOptions {
    /// Stop after this many ticks (`None`: until the stop flag).
    pub max_ticks: Option<u64>,
    /// No wall clock: as fast as possible, the ports still feeding inputs.
    pub lockstep: bool,
    /// No status line each second.
    pub quiet: bool,
}

/// Why a run could not start or finish.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Another instance of the rig holds the lock.
    #[error(transparent)]
    Lock(#[from] LockError),
    /// A port did not open.
    #[error(transparent)]
    Port(#[from] OpenError),
    /// A port failed on the real-time thread before the first tick.
    #[error("{0}")]
    PortFailed(String),
    /// The log could not be created or written.
    #[error("{0}")]
    Log(String),
    /// The real-time thread could not be started.
    #[error(transparent)]
    Sched(#[from] SchedError),
    /// A thread of the run panicked.
    #[error("the {0} thread panicked")]
    Panicked(&'static str),
}

/// Runs `rig` as `opts` say until `stop` is raised (a signal handler's
/// flag) or the run ends by itself; every line for the operator goes to
/// `say`. Returns the exit status: [`Exit::Halted`] after `overrun =
/// "halt"`, [`Exit::LogFailed`] if the MCAP log could not be written whole
/// (a full disk: the run went on, the summary was printed), else
/// [`Exit::Ok`].
pub fn run(
    rig: &LoadedRig,
    opts: RunOptions,
    stop: &Arc<AtomicBool>,
    say: &mut dyn FnMut(&str),
) -> Result<Exit, RunError> {
    run_scenario(rig, None, opts, stop, say)
}

/// [`run`] with a scenario ([`crate::scenario`]) run by the tick; its
/// actions that take effect are recorded in the MCAP log (failure commands
/// as `failure_*` events that replay re-applies, every action as a
/// `scenario_action` event).
pub fn run_scenario(
    rig: &LoadedRig,
    scenario: Option<&LoadedScenario>,
    opts: RunOptions,
    stop: &Arc<AtomicBool>,
    say: &mut dyn FnMut(&str),
) -> Result<Exit, RunError> {
    let max_ticks = opts.max_ticks;
    let quiet = opts.quiet;
    let lock = RigLock::acquire(&rig.name)?;
    let names = rig.names();
    let log_path = rig.log.resolve_path(&rig.name);
    let log = if rig.log.enabled && rig.log.format == LogFormat::Csv {
        Some(
            CsvLog::create(&log_path, &names, rig.log.overwrite).map_err(|e| {
                RunError::Log(format!("creating the log {}: {e}", log_path.display()))
            })?,
        )
    } else {
        None
    };
    // The MCAP log, and the rig built from its record.
    #[cfg(feature = "mcap")]
    let mcap = (rig.log.enabled && rig.log.format == LogFormat::Mcap)
        .then(|| crate::record::McapPlan::for_rig(rig));
    say(&format!(
        "actemu run: rig {:?} from {}: {} actuator{} at {} Hz, {}{}",
        rig.name,
        rig.path.display(),
        names.len(),
        if names.len() == 1 { "" } else { "s" },
        rig.rate_hz,
        if opts.lockstep {
            "lockstep"
        } else {
            "real time"
        },
        max_ticks.map_or(", until Ctrl-C/SIGTERM".to_string(), |n| format!(
            ", {n} ticks"
        ))
    ));
    say(&format!("  lock: {}", lock.path().display()));
    let mut bus = InputBus::new(names.len());
    // Built from the rig's description: the very record the log stores.
    let built = rig.build_rig();
    let exec = Executive::new(built, rig.sched);
    let (exec, mut t) = Ports::open(&rig.ports, exec, &mut bus, &rig.info(opts.lockstep), stop)?;
    for line in &t.banner {
        say(&format!("  {line}"));
    }
    let exec = exec.inputs(bus.into_sampler());
    let (exec, feed) = match scenario {
        Some(s) => {
            say(&format!(
                "  scenario: {} ({} action{})",
                s.path.display(),
                s.actions.len(),
                if s.actions.len() == 1 { "" } else { "s" }
            ));
            for d in &s.descriptions {
                say(&format!("    {d}"));
            }
            let mut compiled = s.compile(names.len());
            let events = compiled.events();
            (exec.scenario(compiled), Some((events, s.clone())))
        }
        None => (exec, None),
    };
    let exec = match max_ticks {
        Some(n) => exec.max_ticks(n),
        None => exec,
    };
    #[cfg(feature = "mcap")]
    let (exec, mcap) = match mcap {
        Some(m) => {
            say(&format!("  log: MCAP to {}", m.path.display()));
            let (exec, rx, fl) = m.attach(exec, rig.rate_hz, names.len());
            (exec, Some((m, rx, fl)))
        }
        None => (exec, None),
    };
    #[cfg(not(feature = "mcap"))]
    let mcap = None::<()>;
    let code = if opts.lockstep {
        lockstep(
            exec, rig, log, mcap, feed, max_ticks, stop, quiet, &mut t, say,
        )?
    } else {
        real_time(exec, rig, log, mcap, feed, stop, quiet, &mut t, say)?
    };
    drop(lock);
    Ok(code)
}

/// The MCAP log's plan with the recorder's ring and failure log.
#[cfg(feature = "mcap")]
type Mcap = Option<(
    crate::record::McapPlan,
    actemu_core::OutputReceiver,
    actemu_core::FailureLogReceiver,
)>;
#[cfg(not(feature = "mcap"))]
type Mcap = Option<()>;

/// The scenario's event ring and the scenario, if the run has one.
type Feed = Option<(actemu_core::scenario::ScenarioEvents, LoadedScenario)>;

#[allow(clippy::too_many_arguments)]
fn real_time(
    exec: Executive,
    rig: &LoadedRig,
    log: Option<CsvLog>,
    mcap: Mcap,
    feed: Feed,
    stop: &Arc<AtomicBool>,
    quiet: bool,
    t: &mut Ports,
    say: &mut dyn FnMut(&str),
) -> Result<Exit, RunError> {
    // The settings are applied again on the real-time thread; trying them
    // here first reports a refusal once, before the run, not after it.
    let sched = rig.sched;
    let warnings = std::thread::spawn(move || {
        let mut w = apply_thread_setup(&sched);
        // Made and dropped at once: only whether it is permitted matters here.
        drop(request_cpu_latency(&sched, &mut w));
        w
    })
    .join()
    .unwrap_or_default();
    for w in &warnings {
        say(&format!("  warning: {w}"));
    }
    let n = rig.actuators.len();
    // Two seconds of ticks: the monitor drains every 2 ms, so only a stalled
    // monitor can fill it (and then ticks are dropped and counted, never waited on).
    let capacity = (2.0 * rig.rate_hz) as usize;
    let (sink, rx) = output_ring(capacity, n, 1);
    #[cfg(feature = "mcap")]
    let recorder = match mcap {
        Some((m, rrx, fl)) => {
            let feed =
                feed.map(|(events, scenario)| crate::record::ScenarioFeed { events, scenario });
            Some(
                m.spawn(rrx, fl, feed)
                    .map_err(|e| RunError::Log(e.to_string()))?,
            )
        }
        None => None,
    };
    #[cfg(feature = "mcap")]
    if let Some(r) = &recorder {
        crate::log_events::record_events_to(r.note_sender());
    }
    #[cfg(not(feature = "mcap"))]
    let _ = (mcap, feed);
    // The status line's tail: the transports' counters, then the recorder's.
    let transports_status = t.status_probe();
    #[cfg(feature = "mcap")]
    let recorder_status = recorder.clone();
    let extra = Box::new(move || {
        #[allow(unused_mut)]
        let mut parts = vec![transports_status()];
        #[cfg(feature = "mcap")]
        if let Some(r) = &recorder_status {
            parts.push(r.stats().to_string());
        }
        parts.retain(|p| !p.is_empty());
        parts.join("  ")
    });
    let mon = monitor::spawn(rx, rig.names(), rig.dt_s, log, quiet, extra);
    let started = Instant::now();
    let handle = exec.output(sink).spawn(stop.clone())?;
    let report = handle.join().map_err(|_| RunError::Panicked("real-time"));
    let wall = started.elapsed();
    // The executive has stopped: the ports go (outside their runtimes).
    t.shutdown();
    let report = report??;
    let m = mon.join().map_err(|_| RunError::Panicked("monitor"))?;
    // The executive has stopped: the recorder drains what is left and
    // finishes the file (summary, indexes, footer).
    #[cfg(feature = "mcap")]
    crate::log_events::stop_recording_events();
    // The ports' final counters go into the log too, in their one shape.
    #[cfg(feature = "mcap")]
    if let Some(r) = &recorder {
        for p in t.reports() {
            r.note(crate::record::port_report_note(&p));
        }
    }
    #[cfg(feature = "mcap")]
    let mcap_summary = recorder
        .map(crate::record::finish)
        .transpose()
        .map_err(|e| RunError::Log(e.to_string()))?;
    // A write error (a full disk) stopped the recording, not the run: the
    // summary is printed and the exit code says so.
    #[cfg(feature = "mcap")]
    let (mcap_line, log_failed) = mcap_outcome(mcap_summary);
    #[cfg(not(feature = "mcap"))]
    let (mcap_line, log_failed): (Option<String>, bool) = (None, false);
    if let Some(e) = t.open_error() {
        return Err(RunError::PortFailed(e));
    }
    let stopped_by = stopped_by(t);
    let outcome = match report.outcome {
        RunOutcome::Stopped => stopped_by.as_str(),
        RunOutcome::TickLimit => "duration reached",
        RunOutcome::HaltedOnOverruns => "HALTED on overruns (rig.overrun = \"halt\")",
    };
    say(&format!(
        "actemu run: {outcome} after {} ticks ({} s of model time, {:.3} s wall)",
        report.ticks,
        report.ticks as f64 * rig.dt_s,
        wall.as_secs_f64()
    ));
    say(&format!(
        "  overruns {}, skipped periods {}, setup warnings {}",
        report.overruns,
        report.skipped_periods,
        report.warnings.len()
    ));
    say(&format!(
        "  wake latency  {}",
        summary(&report.wake_latency)
    ));
    say(&format!("  TET           {}", summary(&report.tet)));
    summary_tail(
        rig,
        &m.tally,
        &report.rig,
        m.log.as_ref(),
        mcap_line,
        m.dropped_ticks,
        t,
        say,
    );
    Ok(if report.outcome == RunOutcome::HaltedOnOverruns {
        Exit::Halted
    } else if log_failed {
        Exit::LogFailed
    } else {
        Exit::Ok
    })
}

#[allow(clippy::too_many_arguments)]
fn lockstep(
    exec: Executive,
    rig: &LoadedRig,
    log: Option<CsvLog>,
    mcap: Mcap,
    feed: Feed,
    max_ticks: Option<u64>,
    stop: &AtomicBool,
    quiet: bool,
    t: &mut Ports,
    say: &mut dyn FnMut(&str),
) -> Result<Exit, RunError> {
    let mut driver = exec.into_lockstep();
    if let Some(e) = t.open_error() {
        t.shutdown();
        return Err(RunError::PortFailed(e));
    }
    let status_extra = t.status_probe();
    #[cfg(feature = "mcap")]
    let mut mcap = match mcap {
        Some((m, rx, failures)) => {
            let (tx, notes) = std::sync::mpsc::channel();
            crate::log_events::record_events_to(tx);
            let mut writer = m.writer().map_err(|e| RunError::Log(e.to_string()))?;
            if let Some((events, scenario)) = feed {
                writer.set_event_source(Box::new(crate::record::ScenarioFeed { events, scenario }));
            }
            Some(crate::record::RingLog {
                writer,
                rx,
                failures,
                notes,
            })
        }
        None => None,
    };
    #[cfg(not(feature = "mcap"))]
    let _ = (mcap, feed);
    let mut csv = log.map(|l| CsvTick(l, rig.dt_s));
    let mut tally = Tally::named(rig.names());
    let started = Instant::now();
    let mut next_status = Duration::from_secs(1);
    let mut gave_up = None;
    let end = {
        let mut sinks: Vec<&mut dyn TickSink> = vec![&mut tally];
        if let Some(c) = &mut csv {
            sinks.push(c);
        }
        #[cfg(feature = "mcap")]
        if let Some(m) = &mut mcap {
            sinks.push(m);
        }
        let mut progress = |k: u64| {
            if !quiet && k.is_multiple_of(1024) {
                let e = started.elapsed();
                if e >= next_status {
                    let extra = status_extra();
                    say(&format!("[{:7.1} s] tick {k}  {extra}", e.as_secs_f64()));
                    next_status += Duration::from_secs(1);
                }
            }
        };
        match driver.run_from(
            &mut FromPorts,
            &mut sinks,
            max_ticks,
            Some(stop),
            &mut progress,
        ) {
            Ok(end) => end,
            // A port that gave up pacing (no subscriber in time, closed):
            // the run ends here, and what was recorded is still finished.
            Err(e) => match e.downcast::<actemu_core::GateError>() {
                Ok(g) => {
                    gave_up = Some(g.to_string());
                    LockstepEnd::Stopped
                }
                Err(e) => return Err(RunError::Log(e.to_string())),
            },
        }
    };
    let mut log = csv.map(|c| c.0);
    if let Some(l) = &mut log {
        l.finish();
    }
    t.shutdown();
    #[cfg(feature = "mcap")]
    crate::log_events::stop_recording_events();
    #[cfg(feature = "mcap")]
    let mcap_summary = match mcap {
        Some(m) => Some(
            m.finish(
                &t.reports()
                    .iter()
                    .map(crate::record::port_report_note)
                    .collect::<Vec<_>>(),
            )
            .map_err(|e| RunError::Log(e.to_string()))?,
        ),
        None => None,
    };
    #[cfg(feature = "mcap")]
    let (mcap_line, log_failed) = mcap_outcome(mcap_summary);
    #[cfg(not(feature = "mcap"))]
    let (mcap_line, log_failed): (Option<String>, bool) = (None, false);
    let stopped_by = stopped_by(t);
    let ticks = driver.rig().tick();
    let wall = started.elapsed().as_secs_f64();
    say(&format!(
        "actemu run (lockstep): {} after {ticks} ticks ({} s of model time, {wall:.3} s wall)",
        match (&gave_up, end) {
            (Some(why), _) => why.as_str(),
            (None, LockstepEnd::Stopped) => stopped_by.as_str(),
            (None, LockstepEnd::TickLimit) => "duration reached",
        },
        ticks as f64 * rig.dt_s,
    ));
    say(&format!(
        "  TET           {}",
        summary(&driver.stats().tet.summary())
    ));
    summary_tail(
        rig,
        &tally,
        driver.rig(),
        log.as_ref(),
        mcap_line,
        0,
        t,
        say,
    );
    if let Some(why) = gave_up {
        return Err(RunError::PortFailed(why));
    }
    Ok(if log_failed {
        Exit::LogFailed
    } else {
        Exit::Ok
    })
}

/// The run's CSV log as a lockstep sink.
struct CsvTick(CsvLog, f64);

impl TickSink for CsvTick {
    fn tick(
        &mut self,
        k: u64,
        _: &[actemu_core::ChannelInput],
        status: &[actemu_core::ChannelStatus],
    ) -> Result<(), actemu_core::SinkError> {
        self.0.row(k, self.1, status);
        Ok(())
    }
}

fn summary(s: &Summary) -> String {
    format!(
        "p50 {}  p99 {}  p99.9 {}  max {}  ({} ticks)",
        us(s.p50),
        us(s.p99),
        us(s.p999),
        us(s.max),
        s.count
    )
}

/// The ports' counters of one actuator, for its summary line: a port
/// names them `<actuator>.<counter>` (the CAN port's wire counts per
/// actuator and reject class), shown as `  <port>: <counter> <value> …`.
fn port_counters_of(reports: &[actemu_core::PortReport], actuator: &str) -> String {
    let prefix = format!("{actuator}.");
    let mut out = String::new();
    for r in reports {
        let mine: Vec<String> = r
            .counters
            .iter()
            .filter_map(|c| {
                let name = c.name.strip_prefix(&prefix)?;
                Some(format!("{name} {}", c.value))
            })
            .collect();
        if !mine.is_empty() {
            out += &format!("  {}: {}", r.port, mine.join(" "));
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn summary_tail(
    rig: &LoadedRig,
    tally: &Tally,
    r: &actemu_core::Rig,
    log: Option<&CsvLog>,
    mcap_line: Option<String>,
    dropped: u64,
    t: &Ports,
    say: &mut dyn FnMut(&str),
) {
    let reports = t.reports();
    for r in &reports {
        say(&format!("  {}", r.summary));
    }
    say(&format!(
        "  commands received {}, stale channels at the end {}",
        tally.commands, tally.stale
    ));
    for (i, a) in rig.actuators.iter().enumerate() {
        if let Some(c) = r.counters(i) {
            say(&format!(
                "  {:<16} delta {:+.6} rad  rejected cmds {}  rejected loads {}  stale ticks {}  position-limited {}  rate-limited {}  saturated {}  failure ticks {}  plant-fault ticks {}{}",
                a.name,
                r.status()[i].delta,
                c.rejected_cmds,
                c.rejected_loads,
                c.stale_ticks,
                c.position_limited_ticks,
                c.rate_limited_ticks,
                c.saturated_ticks,
                c.failure_ticks,
                c.plant_fault_ticks,
                port_counters_of(&reports, &a.name)
            ));
        }
    }
    if let (n @ 1.., last) = r.failure_command_errors() {
        let last = last.map(|e| format!(" (last: {e})")).unwrap_or_default();
        say(&format!("  failure commands refused by the rig {n}{last}"));
    }
    if let Some(line) = mcap_line {
        say(&format!("  {line}"));
        return;
    }
    match log {
        Some(l) => {
            say(&format!(
                "  log: {} ({} ticks{}{})",
                rig.log.resolve_path(&rig.name).display(),
                l.rows,
                if dropped > 0 {
                    format!(", {dropped} ticks dropped by a full ring")
                } else {
                    String::new()
                },
                l.error
                    .as_ref()
                    .map(|e| format!(", write error: {e}"))
                    .unwrap_or_default()
            ));
        }
        None => say("  log: none (no [log] section, or enabled = false)"),
    }
}

/// The MCAP recorder's summary line, and whether a write error (a full
/// disk) stopped the recording (the run went on; the exit code says so).
#[cfg(feature = "mcap")]
fn mcap_outcome(summary: Option<actemu_mcap::RecordSummary>) -> (Option<String>, bool) {
    let failed = summary.as_ref().is_some_and(|s| s.write_error.is_some());
    (summary.map(|s| s.to_string()), failed)
}

/// The summary's words for a run whose stop flag was raised: by a port's
/// stop request (`actemu ctl … stop`) when one asked, else by a signal.
fn stopped_by(t: &Ports) -> String {
    match t.stop_cause() {
        Some(who) => format!("stopped by {who}"),
        None => "stopped by signal".to_string(),
    }
}
