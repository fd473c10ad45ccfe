//! `actemu run RIG.toml [--duration S] [--lockstep]`: the rig on the core's
//! executive, in real time (or lockstep), until Ctrl-C/SIGTERM or the
//! duration.

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;

use actemu_core::{Executive, InputBus, RunOutcome, Summary, apply_thread_setup, output_ring};

use crate::cli::RunArgs;
use crate::cmd::{load_rig, ticks_for};
use crate::rig::LoadedRig;
use crate::run::lock::RigLock;
use crate::run::monitor::{self, CsvLog, Tally, us};
use crate::run::transports::{self, Transports};

/// Exit code of a run halted by `overrun = "halt"`.
const EXIT_HALTED: u8 = 3;

/// Runs `run`.
pub fn run(a: &RunArgs) -> anyhow::Result<ExitCode> {
    let rig = match load_rig(&a.rig) {
        Ok(r) => r,
        Err(code) => return Ok(code),
    };
    let max_ticks = a.duration.map(|d| ticks_for(d, rig.dt_s)).transpose()?;
    let lock = match RigLock::acquire(&rig.name) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::FAILURE);
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        // A second signal while stopping exits at once (exit code 130).
        signal_hook::flag::register_conditional_shutdown(sig, 130, stop.clone())
            .context("installing the signal handlers")?;
        signal_hook::flag::register(sig, stop.clone()).context("installing the signal handlers")?;
    }
    let names = rig.names();
    let log = if rig.log.enabled {
        Some(
            CsvLog::create(&rig.log.path, &names)
                .with_context(|| format!("creating the log {}", rig.log.path.display()))?,
        )
    } else {
        None
    };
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
    let exec = Executive::new(rig.build_rig(), rig.sched);
    let (exec, mut t) = transports::attach(exec, &mut bus, &rig, &stop, a.lockstep);
    if let Some(e) = t.startup_error() {
        eprintln!("error: {e}");
        t.finish();
        return Ok(ExitCode::FAILURE);
    }
    for line in &t.banner {
        eprintln!("  {line}");
    }
    let exec = exec.inputs(bus.into_sampler());
    let exec = match max_ticks {
        Some(n) => exec.max_ticks(n),
        None => exec,
    };
    let code = if a.lockstep {
        lockstep(exec, &rig, log, max_ticks, &stop, a.quiet, &mut t)
    } else {
        real_time(exec, &rig, log, &stop, a.quiet, &mut t)?
    };
    drop(lock);
    Ok(code)
}

fn real_time(
    exec: Executive,
    rig: &LoadedRig,
    log: Option<CsvLog>,
    stop: &Arc<AtomicBool>,
    quiet: bool,
    t: &mut Transports,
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
    let mon = monitor::spawn(rx, n, rig.dt_s, log, quiet, Box::new(t.status()));
    let started = Instant::now();
    let handle = exec.output(sink).spawn(stop.clone())?;
    let report = handle
        .join()
        .map_err(|_| anyhow::anyhow!("the real-time thread panicked"));
    let wall = started.elapsed();
    // The executive has stopped: the asynchronous ports go (outside their runtime).
    t.finish();
    let report = report??;
    let m = mon
        .join()
        .map_err(|_| anyhow::anyhow!("the monitor thread panicked"))?;
    if let Some(e) = t.open_error() {
        eprintln!("error: {e}");
        return Ok(ExitCode::FAILURE);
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
        m.dropped_ticks,
        t,
    );
    Ok(if report.outcome == RunOutcome::HaltedOnOverruns {
        ExitCode::from(EXIT_HALTED)
    } else {
        ExitCode::SUCCESS
    })
}

fn lockstep(
    exec: Executive,
    rig: &LoadedRig,
    mut log: Option<CsvLog>,
    max_ticks: Option<u64>,
    stop: &AtomicBool,
    quiet: bool,
    t: &mut Transports,
) -> ExitCode {
    let n = rig.actuators.len();
    let mut runner = exec.into_lockstep();
    if let Some(e) = t.open_error() {
        eprintln!("error: {e}");
        t.finish();
        return ExitCode::FAILURE;
    }
    let status_extra = t.status();
    let mut tally = Tally::new(n);
    let started = Instant::now();
    let mut next_status = Duration::from_secs(1);
    let mut stopped = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            stopped = true;
            break;
        }
        let k = runner.rig().tick();
        if max_ticks.is_some_and(|m| k >= m) {
            break;
        }
        let status = runner.step();
        let timing = actemu_core::TickTiming::default();
        if let Some(l) = &mut log {
            l.row(k, rig.dt_s, status);
        }
        let inputs = runner.inputs().channels();
        tally.observe(inputs, runner.rig().status(), timing);
        if !quiet && k.is_multiple_of(1024) {
            let e = started.elapsed();
            if e >= next_status {
                let extra = status_extra();
                if extra.is_empty() {
                    eprintln!("{}", tally.status_line(e));
                } else {
                    eprintln!("{}  {extra}", tally.status_line(e));
                }
                next_status += Duration::from_secs(1);
            }
        }
    }
    if let Some(l) = &mut log {
        l.finish();
    }
    t.finish();
    let ticks = runner.rig().tick();
    let wall = started.elapsed().as_secs_f64();
    eprintln!(
        "actemu run (lockstep): {} after {ticks} ticks ({} s of model time, {wall:.3} s wall)",
        if stopped {
            "stopped by signal"
        } else {
            "duration reached"
        },
        ticks as f64 * rig.dt_s,
    );
    eprintln!("  TET           {}", summary(&runner.stats().tet.summary()));
    summary_tail(rig, &tally, runner.rig(), log.as_ref(), 0, t);
    ExitCode::SUCCESS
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
    dropped: u64,
    t: &Transports,
) {
    for line in t.summary() {
        eprintln!("  {line}");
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
    match log {
        Some(l) => {
            eprintln!(
                "  log: {} ({} ticks{}{})",
                rig.log.path.display(),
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
