//! `actemu run RIG.toml [--duration S] [--lockstep]`: the rig on the core's
//! executive, in real time (or lockstep), until Ctrl-C/SIGTERM or the
//! duration.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::Context;

use actemu_core::{Executive, InputBus, RunOutcome, Summary, apply_thread_setup, output_ring};
use actemu_runtime::lock::RigLock;
use actemu_runtime::monitor::{self, CsvLog, Tally, us};
use actemu_runtime::ports::Ports;
use actemu_runtime::rig::{LoadedRig, LogFormat};
use actemu_runtime::{Exit, FromPorts, LockstepEnd, TickSink};

use crate::cli::RunArgs;
use crate::cmd::{load_rig, ticks_for};

/// Runs `run`.
pub fn run(a: &RunArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let rig = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let max_ticks = a.duration.map(|d| ticks_for(d, rig.dt_s)).transpose()?;
    let lock = match RigLock::acquire(&rig.name) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(Exit::Failed.into());
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while stopping exits at once (exit code 130).
        signal_hook::flag::register_conditional_shutdown(sig, 130, stop.clone())
            .context("installing the signal handlers")?;
        signal_hook::flag::register(sig, stop.clone()).context("installing the signal handlers")?;
    }
    let mut rig = rig;
    if let Some(p) = &a.log {
        rig.log.set_cli_path(p);
    }
    let names = rig.names();
    let log_path = rig.log.resolve_path(&rig.name);
    let log = if rig.log.enabled && rig.log.format == LogFormat::Csv {
        Some(
            CsvLog::create(&log_path, &names)
                .with_context(|| format!("creating the log {}", log_path.display()))?,
        )
    } else {
        None
    };
    // The MCAP log, and the rig built from its record.
    #[cfg(feature = "mcap")]
    let mcap = (rig.log.enabled && rig.log.format == LogFormat::Mcap)
        .then(|| actemu_runtime::record::McapPlan::new(&rig, &log_path));
    eprintln!(
        "actemu run: rig {:?} from {}: {} actuator{} at {} Hz, {}{}",
        rig.name,
        rig.path.display(),
        names.len(),
        if names.len() == 1 { "" } else { "s" },
        rig.rate_hz,
        if a.lockstep { "lockstep" } else { "real time" },
        max_ticks.map_or(", until Ctrl-C/SIGTERM".to_string(), |n| format!(
            ", {n} ticks"
        ))
    );
    eprintln!("  lock: {}", lock.path().display());
    let mut bus = InputBus::new(names.len());
    #[cfg(feature = "mcap")]
    let built = match &mcap {
        Some(m) => m.record.build_rig()?,
        None => rig.build_rig(),
    };
    #[cfg(not(feature = "mcap"))]
    let built = rig.build_rig();
    let exec = Executive::new(built, rig.sched);
    let (exec, mut t) = match Ports::open(&rig.ports, exec, &mut bus, &rig.info(a.lockstep), &stop)
    {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(Exit::Failed.into());
        }
    };
    for line in &t.banner {
        eprintln!("  {line}");
    }
    let exec = exec.inputs(bus.into_sampler());
    let exec = match max_ticks {
        Some(n) => exec.max_ticks(n),
        None => exec,
    };
    #[cfg(feature = "mcap")]
    let (exec, mcap) = match mcap {
        Some(m) => {
            eprintln!("  log: MCAP to {}", m.path.display());
            let (exec, rx, fl) = m.attach(exec, rig.rate_hz, names.len());
            (exec, Some((m, rx, fl)))
        }
        None => (exec, None),
    };
    #[cfg(not(feature = "mcap"))]
    let mcap = None::<()>;
    let code = if a.lockstep {
        lockstep(exec, &rig, log, mcap, max_ticks, &stop, quiet, &mut t)?
    } else {
        real_time(exec, &rig, log, mcap, &stop, quiet, &mut t)?
    };
    drop(lock);
    Ok(code)
}

/// The MCAP log's plan with the recorder's ring and failure log.
#[cfg(feature = "mcap")]
type Mcap = Option<(
    actemu_runtime::record::McapPlan,
    actemu_core::OutputReceiver,
    actemu_core::FailureLogReceiver,
)>;
#[cfg(not(feature = "mcap"))]
type Mcap = Option<()>;

fn real_time(
    exec: Executive,
    rig: &LoadedRig,
    log: Option<CsvLog>,
    mcap: Mcap,
    stop: &Arc<AtomicBool>,
    quiet: bool,
    t: &mut Ports,
) -> anyhow::Result<ExitCode> {
    // The settings are applied again on the real-time thread; trying them
    // here first reports a refusal once, before the run, not after it.
    let sched = rig.sched;
    let warnings = std::thread::spawn(move || apply_thread_setup(&sched))
        .join()
        .unwrap_or_default();
    for w in &warnings {
        eprintln!("  warning: {w}");
    }
    let n = rig.actuators.len();
    // Two seconds of ticks: the monitor drains every 2 ms, so only a stalled
    // monitor can fill it (and then ticks are dropped and counted, never waited on).
    let capacity = (2.0 * rig.rate_hz) as usize;
    let (sink, rx) = output_ring(capacity, n, 1);
    #[cfg(feature = "mcap")]
    let recorder = match mcap {
        Some((m, rrx, fl)) => Some(m.spawn(rrx, fl)?),
        None => None,
    };
    #[cfg(feature = "mcap")]
    if let Some(r) = &recorder {
        actemu_runtime::log_events::record_events_to(r.note_sender());
    }
    #[cfg(not(feature = "mcap"))]
    let _ = mcap;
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
    let mon = monitor::spawn(rx, n, rig.dt_s, log, quiet, extra);
    let started = Instant::now();
    let handle = exec.output(sink).spawn(stop.clone())?;
    let report = handle
        .join()
        .map_err(|_| anyhow::anyhow!("the real-time thread panicked"));
    let wall = started.elapsed();
    // The executive has stopped: the ports go (outside their runtimes).
    t.shutdown();
    let report = report??;
    let m = mon
        .join()
        .map_err(|_| anyhow::anyhow!("the monitor thread panicked"))?;
    // The executive has stopped: the recorder drains what is left and
    // finishes the file (summary, indexes, footer).
    #[cfg(feature = "mcap")]
    actemu_runtime::log_events::stop_recording_events();
    #[cfg(feature = "mcap")]
    let mcap_line = recorder
        .map(actemu_runtime::record::finish)
        .transpose()?
        .map(|s| s.to_string());
    #[cfg(not(feature = "mcap"))]
    let mcap_line: Option<String> = None;
    if let Some(e) = t.open_error() {
        eprintln!("error: {e}");
        return Ok(Exit::Failed.into());
    }
    let outcome = match report.outcome {
        RunOutcome::Stopped => "stopped by signal",
        RunOutcome::TickLimit => "duration reached",
        RunOutcome::HaltedOnOverruns => "HALTED on overruns (rig.overrun = \"halt\")",
    };
    eprintln!(
        "actemu run: {outcome} after {} ticks ({} s of model time, {:.3} s wall)",
        report.ticks,
        report.ticks as f64 * rig.dt_s,
        wall.as_secs_f64()
    );
    eprintln!(
        "  overruns {}, skipped periods {}, setup warnings {}",
        report.overruns,
        report.skipped_periods,
        report.warnings.len()
    );
    eprintln!("  wake latency  {}", summary(&report.wake_latency));
    eprintln!("  TET           {}", summary(&report.tet));
    summary_tail(
        rig,
        &m.tally,
        &report.rig,
        m.log.as_ref(),
        mcap_line,
        m.dropped_ticks,
        t,
    );
    Ok(if report.outcome == RunOutcome::HaltedOnOverruns {
        Exit::Halted.into()
    } else {
        Exit::Ok.into()
    })
}

#[allow(clippy::too_many_arguments)]
fn lockstep(
    exec: Executive,
    rig: &LoadedRig,
    log: Option<CsvLog>,
    mcap: Mcap,
    max_ticks: Option<u64>,
    stop: &AtomicBool,
    quiet: bool,
    t: &mut Ports,
) -> anyhow::Result<ExitCode> {
    let n = rig.actuators.len();
    let mut driver = exec.into_lockstep();
    if let Some(e) = t.open_error() {
        eprintln!("error: {e}");
        t.shutdown();
        return Ok(Exit::Failed.into());
    }
    let status_extra = t.status_probe();
    #[cfg(feature = "mcap")]
    let mut mcap = match mcap {
        Some((m, rx, failures)) => {
            let (tx, notes) = std::sync::mpsc::channel();
            actemu_runtime::log_events::record_events_to(tx);
            Some(actemu_runtime::record::RingLog {
                writer: m.writer()?,
                rx,
                failures,
                notes,
            })
        }
        None => None,
    };
    #[cfg(not(feature = "mcap"))]
    let _ = mcap;
    let mut csv = log.map(|l| CsvTick(l, rig.dt_s));
    let mut tally = Tally::new(n);
    let started = Instant::now();
    let mut next_status = Duration::from_secs(1);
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
                    eprintln!("[{:7.1} s] tick {k}  {extra}", e.as_secs_f64());
                    next_status += Duration::from_secs(1);
                }
            }
        };
        driver
            .run_from(
                &mut FromPorts,
                &mut sinks,
                max_ticks,
                Some(stop),
                &mut progress,
            )
            .map_err(|e| anyhow::anyhow!(e))?
    };
    let mut log = csv.map(|c| c.0);
    if let Some(l) = &mut log {
        l.finish();
    }
    t.shutdown();
    #[cfg(feature = "mcap")]
    actemu_runtime::log_events::stop_recording_events();
    #[cfg(feature = "mcap")]
    let mcap_line = match mcap {
        Some(m) => Some(m.finish()?.to_string()),
        None => None,
    };
    #[cfg(not(feature = "mcap"))]
    let mcap_line: Option<String> = None;
    let ticks = driver.rig().tick();
    let wall = started.elapsed().as_secs_f64();
    eprintln!(
        "actemu run (lockstep): {} after {ticks} ticks ({} s of model time, {wall:.3} s wall)",
        if end == LockstepEnd::Stopped {
            "stopped by signal"
        } else {
            "duration reached"
        },
        ticks as f64 * rig.dt_s,
    );
    eprintln!("  TET           {}", summary(&driver.stats().tet.summary()));
    summary_tail(rig, &tally, driver.rig(), log.as_ref(), mcap_line, 0, t);
    Ok(Exit::Ok.into())
}

/// The run's CSV log as a lockstep sink.
struct CsvTick(CsvLog, f64);

impl TickSink for CsvTick {
    fn tick(
        &mut self,
        k: u64,
        _: &[actemu_core::ChannelInput],
        status: &[actemu_core::ChannelStatus],
    ) -> Result<(), actemu_runtime::SinkError> {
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

fn summary_tail(
    rig: &LoadedRig,
    tally: &Tally,
    r: &actemu_core::Rig,
    log: Option<&CsvLog>,
    mcap_line: Option<String>,
    dropped: u64,
    t: &Ports,
) {
    for r in t.reports() {
        eprintln!("  {}", r.summary);
    }
    eprintln!(
        "  commands received {}, stale channels at the end {}",
        tally.commands, tally.stale
    );
    for (i, a) in rig.actuators.iter().enumerate() {
        if let Some(c) = r.counters(i) {
            eprintln!(
                "  {:<16} delta {:+.6} rad  rejected cmds {}  stale ticks {}  position-limited {}  rate-limited {}  saturated {}  failure ticks {}",
                a.name,
                r.status()[i].delta,
                c.rejected_cmds,
                c.stale_ticks,
                c.position_limited_ticks,
                c.rate_limited_ticks,
                c.saturated_ticks,
                c.failure_ticks
            );
        }
    }
    if let Some(line) = mcap_line {
        eprintln!("  {line}");
        return;
    }
    match log {
        Some(l) => {
            eprintln!(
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
            );
        }
        None => eprintln!("  log: none (no [log] section, or enabled = false)"),
    }
}
