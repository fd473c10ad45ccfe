//! The MCAP log of a run. In real time the recorder runs on its own thread,
//! fed by its own output ring (decimation 1, sized with
//! `ring_capacity_ticks_for(rate, n, log.buffer_s)`) and the executive's
//! failure log, so every on-demand failure command is logged with the tick
//! it was applied at and replay re-applies it there. In lockstep the driver
//! writes the log itself through a [`TickSink`].

use std::path::{Path, PathBuf};
use std::sync::Arc;

use actemu_core::{
    ChannelInput, ChannelStatus, Executive, FailureLogReceiver, OutputReceiver, RigDescription,
    TickTiming, failure_log, output_ring,
};
use actemu_mcap::{
    LogWriter, Note, RecordError, RecordOpenError, RecordSummary, Recorder, RecorderHandle,
};
use std::sync::mpsc::Receiver;

use crate::rig::LoadedRig;
use crate::scenario::LoadedScenario;
use actemu_core::scenario::ScenarioEvents;
use actemu_core::{SinkError, TickSink};

/// A scenario's events on their way to the log: every action that took
/// effect becomes a `scenario_action` event at the tick it acted at.
#[derive(Debug)]
pub struct ScenarioFeed {
    /// The tick's side.
    pub events: ScenarioEvents,
    /// The scenario (the events' descriptions).
    pub scenario: LoadedScenario,
}

impl actemu_mcap::EventSource for ScenarioFeed {
    fn poll(&mut self, out: &mut std::collections::VecDeque<actemu_mcap::TickEvent>) {
        while let Some(e) = self.events.pop() {
            let (detail, data) = self.scenario.event(e);
            // A limits change is also its own event, which replay re-applies.
            for effect in &self.scenario.actions[e.action as usize].effects {
                if let actemu_core::scenario::Effect::Limits(cmd) = effect {
                    out.push_back(actemu_mcap::limits_event(e.tick, cmd, &detail));
                }
            }
            out.push_back(actemu_mcap::TickEvent {
                tick: e.tick,
                kind: crate::scenario::EVENT_KIND.to_string(),
                channel: None,
                count: 1,
                detail,
                data,
            });
        }
    }
}

/// Capacity of the failure log (applied failure commands waiting for the
/// recorder).
const FAILURE_LOG_CAPACITY: usize = 256;

/// A log that cannot be created or finished, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The log could not be created.
    #[error("creating the log {}: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<RecordOpenError>,
    },
    /// Writing or finishing the log failed.
    #[error("writing the log {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Box<RecordError>,
    },
    /// The recorder is still shared (a status probe outlived the run).
    #[error("the log's recorder is still shared")]
    Shared,
}

/// A log to be recorded: the file, the `[log]` settings, the rig's
/// description.
#[derive(Debug)]
pub struct McapPlan {
    /// The file.
    pub path: PathBuf,
    cfg: actemu_mcap::LogConfig,
    /// What the log stores about the rig; the run's rig is built from it.
    pub record: RigDescription,
}

impl McapPlan {
    /// The plan for `rig` writing `path`. An existing file at `path` is
    /// refused when the log is created (unless [`overwrite`](Self::overwrite)).
    pub fn new(rig: &LoadedRig, path: &Path) -> McapPlan {
        McapPlan {
            path: path.to_path_buf(),
            cfg: rig.log.mcap.clone(),
            record: rig.description(),
        }
    }

    /// The plan for `rig`'s own `[log]`: its `path`, or when it has none
    /// the default `<rig>-<UTC timestamp>.mcap`, with `-2`, `-3`, … added if
    /// that name is taken (two runs in one second).
    pub fn for_rig(rig: &LoadedRig) -> McapPlan {
        let path = rig.log.resolve_path(&rig.name);
        let path = if rig.log.path.is_none() {
            free_name(&path)
        } else {
            path
        };
        McapPlan::new(rig, &path)
    }

    /// The same plan replacing an existing log file if `on` (`--overwrite`).
    pub fn overwrite(mut self, on: bool) -> McapPlan {
        self.cfg.overwrite |= on;
        self
    }

    /// The same plan with the log's time origin at `ns` (0 for `sim`, so
    /// that two runs' logs are byte-identical).
    pub fn time_origin_ns(mut self, ns: u64) -> McapPlan {
        self.record = self.record.time_origin_ns(ns);
        self
    }

    /// Gives the executive the recorder's output ring and the failure log;
    /// returns the receiving ends.
    pub fn attach(
        &self,
        exec: Executive,
        rate_hz: f64,
        n: usize,
    ) -> (Executive, OutputReceiver, FailureLogReceiver) {
        let cap = actemu_mcap::ring_capacity_ticks_for(rate_hz, n, self.cfg.buffer_s);
        let (sink, rx) = output_ring(cap, n, 1);
        let (fs, fl) = failure_log(FAILURE_LOG_CAPACITY);
        (exec.output(sink).failure_log(fs), rx, fl)
    }

    /// Real time: starts the recorder thread (taking the scenario's
    /// events, if the run has one, each before its tick).
    pub fn spawn(
        &self,
        rx: OutputReceiver,
        fl: FailureLogReceiver,
        scenario: Option<ScenarioFeed>,
    ) -> Result<Arc<RecorderHandle>, LogError> {
        let events = scenario.map(|f| Box::new(f) as Box<dyn actemu_mcap::EventSource>);
        let h =
            Recorder::spawn_with_events(&self.cfg, &self.path, &self.record, rx, Some(fl), events)
                .map_err(|source| LogError::Create {
                    path: self.path.clone(),
                    source: Box::new(source),
                })?;
        Ok(Arc::new(h))
    }

    /// Lockstep: a writer the driver feeds itself.
    pub fn writer(&self) -> Result<LogWriter, LogError> {
        LogWriter::create(&self.path, &self.cfg, &self.record).map_err(|source| LogError::Create {
            path: self.path.clone(),
            source: Box::new(source),
        })
    }
}

/// `path`, or the first of `<stem>-2.<ext>`, `<stem>-3.<ext>`, … that does
/// not exist (the log is then created with `create_new`, so a race is an
/// error, never an overwrite).
fn free_name(path: &Path) -> PathBuf {
    if std::fs::symlink_metadata(path).is_err() {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    (2..1000)
        .map(|i| path.with_file_name(format!("{stem}-{i}{ext}")))
        .find(|p| std::fs::symlink_metadata(p).is_err())
        .unwrap_or_else(|| path.to_path_buf())
}

/// Finishes the recorder once every other holder (the monitor) is gone.
pub fn finish(h: Arc<RecorderHandle>) -> Result<RecordSummary, LogError> {
    let h = Arc::try_unwrap(h).map_err(|_| LogError::Shared)?;
    h.finish().map_err(|source| LogError::Write {
        path: PathBuf::new(),
        source: Box::new(source),
    })
}

/// Lockstep with ports: the driver drains the recorder's ring itself every
/// 256 ticks (the ring holds at least 1024), so nothing drops, and the
/// failure log keeps on-demand failures at their ticks.
#[derive(Debug)]
pub struct RingLog {
    /// The writer.
    pub writer: LogWriter,
    /// The recorder's ring.
    pub rx: OutputReceiver,
    /// The executive's failure log.
    pub failures: FailureLogReceiver,
    /// Notes from other threads (the ports' logged warnings,
    /// [`crate::log_events`]), written as events at the last tick written.
    pub notes: Receiver<Note>,
}

impl RingLog {
    fn drain(&mut self) -> Result<(), RecordError> {
        self.writer.drain(&mut self.rx, Some(&mut self.failures))?;
        while let Ok(n) = self.notes.try_recv() {
            let tick = self.writer.stats().last_tick;
            self.writer
                .write_event(tick, &n.kind, n.channel, n.count, &n.detail, &n.data)?;
        }
        Ok(())
    }

    /// Drains what is left, writes `last` (e.g. the ports' final reports)
    /// as events at the last tick, and finishes the file.
    pub fn finish(mut self, last: &[Note]) -> Result<RecordSummary, RecordError> {
        self.drain()?;
        let tick = self.writer.stats().last_tick;
        for n in last {
            self.writer
                .write_event(tick, &n.kind, n.channel, n.count, &n.detail, &n.data)?;
        }
        self.writer.finish()
    }
}

impl TickSink for RingLog {
    fn tick(&mut self, k: u64, _: &[ChannelInput], _: &[ChannelStatus]) -> Result<(), SinkError> {
        if k % 256 == 255 {
            self.drain()?;
        }
        Ok(())
    }
}

/// Offline (`sim`): every tick written as it is stepped, with timing 0, so
/// that the same rig and inputs give byte-identical logs.
#[derive(Debug)]
pub struct DirectLog {
    /// The writer.
    pub writer: LogWriter,
    dt_s: f64,
    failures: Option<FailureLogReceiver>,
}

impl DirectLog {
    /// Writes ticks of period `dt_s` to `writer`.
    pub fn new(writer: LogWriter, dt_s: f64) -> DirectLog {
        DirectLog {
            writer,
            dt_s,
            failures: None,
        }
    }

    /// Also writes the executive's applied failure commands (from its
    /// failure log) and the scenario's events, each before its tick.
    pub fn scenario(mut self, failures: FailureLogReceiver, feed: ScenarioFeed) -> DirectLog {
        self.failures = Some(failures);
        self.writer.set_event_source(Box::new(feed));
        self
    }
}

impl TickSink for DirectLog {
    fn tick(
        &mut self,
        k: u64,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), SinkError> {
        if let Some(f) = &mut self.failures {
            while let Some(a) = f.pop() {
                self.writer.write_failure(a);
            }
        }
        // Timing 0: lockstep has no deadlines, and a measured TET would make
        // two runs' logs differ.
        self.writer.write_tick(
            k,
            k as f64 * self.dt_s,
            TickTiming::default(),
            inputs,
            status,
        )?;
        Ok(())
    }
}

/// A port's final report as a log note: an `/<rig>/events` event
/// `port_report` whose detail is the summary line and whose data is
/// `{"port": …, "health": …, "counters": {name: value, …}}`.
pub fn port_report_note(r: &actemu_core::PortReport) -> Note {
    let counters: Vec<String> = r
        .counters
        .iter()
        .map(|c| format!("\"{}\":{}", c.name, c.value))
        .collect();
    Note {
        kind: "port_report".to_string(),
        channel: None,
        count: 0,
        detail: r.summary.clone(),
        data: format!(
            "{{\"port\":\"{}\",\"health\":\"{}\",\"counters\":{{{}}}}}",
            r.port,
            r.health.as_str(),
            counters.join(",")
        ),
    }
}
