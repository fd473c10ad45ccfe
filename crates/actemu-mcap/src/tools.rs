//! The log tools behind `actemu log info|csv|recover` and `actemu replay --verify`.

use crate::config::LogConfig;
use crate::meta::{MetaError, topic_prefix};
use crate::msgs::{EventMsg, TickMsg};
use crate::reader::{ChannelFacts, Item, ReadError, decode_tick, read_header, read_log, scan};
use crate::writer::{RecordOpenError, RecordSummary, Topics};
use actemu_core::RigDescription;
use actemu_core::{
    ChannelInput, ChannelStatus, Executive, FailureCommand, Sample, SchedConfig, csv_header,
    csv_row,
};
use actemu_msgs::sensor_msgs::JointState;
use mcap::records::Record;
use std::collections::BTreeMap;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One channel (topic) of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic.
    pub topic: String,
    /// Schema (ROS type) name.
    pub schema: String,
    /// Message encoding (`cdr`).
    pub encoding: String,
    /// Messages on it.
    pub messages: u64,
}

/// A failure event of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureInfo {
    /// Tick.
    pub tick: u64,
    /// Model time, s.
    pub t_s: f64,
    /// Event kind (`failure_set`, `failure_cleared`, `failure_active`, …).
    pub kind: String,
    /// Actuator.
    pub actuator: String,
    /// What exactly.
    pub detail: String,
}

/// What `actemu log info` prints.
#[derive(Debug, Clone, PartialEq)]
pub struct LogInfo {
    /// The log file.
    pub path: PathBuf,
    /// Rig name.
    pub rig: String,
    /// actemu version that wrote it.
    pub actemu_version: String,
    /// Tick period, s.
    pub dt_s: f64,
    /// Actuator names.
    pub actuators: Vec<String>,
    /// Ticks recorded.
    pub ticks: u64,
    /// First tick recorded.
    pub first_tick: Option<u64>,
    /// Last tick recorded.
    pub last_tick: Option<u64>,
    /// Model time covered, s: `(last − first + 1)·dt`.
    pub duration_s: f64,
    /// The channels.
    pub channels: Vec<ChannelInfo>,
    /// Ticks dropped by the recorder ring.
    pub dropped_ticks: u64,
    /// Overruns of the run.
    pub overruns: u64,
    /// Failure events (commands applied and failure flags raised/lowered).
    pub failures: Vec<FailureInfo>,
    /// Event counts by kind.
    pub events: BTreeMap<String, u64>,
    /// The log was finished (false after a crash: run `actemu log recover`).
    pub finished: bool,
    /// Where and why reading stopped early, if it did.
    pub cut: Option<String>,
}

impl fmt::Display for LogInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "log:        {}", self.path.display())?;
        writeln!(
            f,
            "rig:        {} (actemu {})",
            self.rig, self.actemu_version
        )?;
        writeln!(
            f,
            "rate:       {} Hz (dt = {} s)",
            1.0 / self.dt_s,
            self.dt_s
        )?;
        writeln!(f, "actuators:  {}", self.actuators.join(", "))?;
        let range = match (self.first_tick, self.last_tick) {
            (Some(a), Some(b)) => format!("ticks {a}..={b}"),
            _ => "no tick".into(),
        };
        writeln!(
            f,
            "duration:   {} s, {} ticks ({range})",
            self.duration_s, self.ticks
        )?;
        writeln!(f, "drops:      {}", self.dropped_ticks)?;
        writeln!(f, "overruns:   {}", self.overruns)?;
        writeln!(
            f,
            "state:      {}",
            match (&self.cut, self.finished) {
                (_, true) => "finished".to_string(),
                (Some(c), false) => format!("unfinished, cut: {c} (run `actemu log recover`)"),
                (None, false) => "unfinished (run `actemu log recover`)".to_string(),
            }
        )?;
        writeln!(f, "channels:")?;
        for c in &self.channels {
            writeln!(
                f,
                "  {:<40} {:<36} {:>9} msgs",
                c.topic, c.schema, c.messages
            )?;
        }
        writeln!(
            f,
            "failures:   {}",
            if self.failures.is_empty() { "none" } else { "" }
        )?;
        for x in &self.failures {
            writeln!(
                f,
                "  tick {:>9} t={:<10} {:<18} {:<16} {}",
                x.tick, x.t_s, x.kind, x.actuator, x.detail
            )?;
        }
        if !self.events.is_empty() {
            let ev: Vec<String> = self
                .events
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect();
            writeln!(f, "events:     {}", ev.join(", "))?;
        }
        Ok(())
    }
}

fn decode_event(path: &Path, topic: &str, seq: u32, data: &[u8]) -> Result<EventMsg, ReadError> {
    actemu_msgs::decode_cdr(data).map_err(|e| ReadError::Decode {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        tick: seq as u64,
        message: e.to_string(),
    })
}

/// `actemu log info LOG`: rig, duration, ticks, channels, drops, overruns,
/// failures. Reads finished and cut-short logs alike.
pub fn log_info(path: &Path) -> Result<LogInfo, ReadError> {
    let h = read_header(path)?;
    let topics = Topics::new(&topic_prefix(&h.rig));
    let (mut ticks, mut first, mut last, mut dropped, mut overruns) =
        (0u64, None, None, 0u64, 0u64);
    let mut failures = Vec::new();
    let mut events = BTreeMap::new();
    let mut summary = None;
    let dt = h.rig.dt_s;
    let (end, facts) = read_log(path, |item| {
        match item {
            Item::Metadata("actemu.summary", m) => summary = Some(m.clone()),
            Item::Metadata(..) => {}
            Item::Message {
                topic,
                sequence,
                data,
                ..
            } => {
                if topic == topics.tick {
                    let t = decode_tick(path, topic, sequence, data)?;
                    ticks += 1;
                    first.get_or_insert(t.tick);
                    last = Some(t.tick);
                    dropped = dropped.max(t.dropped_ticks);
                    overruns = overruns.max(t.overruns);
                } else if topic == topics.events {
                    let e = decode_event(path, topic, sequence, data)?;
                    if e.kind == "dropped_ticks" {
                        dropped = dropped.max(e.count);
                    }
                    if e.kind.starts_with("failure_") {
                        failures.push(FailureInfo {
                            tick: e.tick,
                            t_s: e.tick as f64 * dt,
                            kind: e.kind.clone(),
                            actuator: e.actuator.clone(),
                            detail: e.detail.clone(),
                        });
                    }
                    *events.entry(e.kind).or_insert(0) += 1;
                }
            }
        }
        Ok(true)
    })?;
    if let Some(s) = &summary {
        let g = |k: &str| s.get(k).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        dropped = dropped.max(g("dropped_ticks"));
        overruns = overruns.max(g("overruns"));
    }
    let duration_s = match (first, last) {
        (Some(a), Some(b)) => (b - a + 1) as f64 * dt,
        _ => 0.0,
    };
    Ok(LogInfo {
        path: path.to_path_buf(),
        rig: h.rig.rig.clone(),
        actemu_version: h.rig.actemu_version.clone(),
        dt_s: dt,
        actuators: h.rig.names(),
        ticks,
        first_tick: first,
        last_tick: last,
        duration_s,
        channels: facts
            .into_iter()
            .map(|c: ChannelFacts| ChannelInfo {
                topic: c.topic,
                schema: c.schema,
                encoding: c.encoding,
                messages: c.messages,
            })
            .collect(),
        dropped_ticks: dropped,
        overruns,
        failures,
        events,
        finished: end.finished,
        cut: end.cut,
    })
}

/// Why `log csv` failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CsvError {
    /// Reading the log failed.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// Writing the CSV failed.
    #[error("writing csv: {0}")]
    Write(std::io::Error),
}

/// `actemu log csv LOG OUT.csv`: one row per recorded tick with the columns
/// of [`actemu_core::csv_header`]; returns the number of rows.
pub fn log_csv(path: &Path, out: &mut dyn Write) -> Result<u64, CsvError> {
    let h = read_header(path)?;
    let topic = Topics::new(&topic_prefix(&h.rig)).tick;
    writeln!(out, "{}", csv_header(&h.rig.names())).map_err(CsvError::Write)?;
    let mut rows = 0;
    let mut line = String::new();
    let mut status = Vec::new();
    let mut werr = None;
    read_log(path, |item| {
        if let Item::Message {
            topic: t,
            sequence,
            data,
            ..
        } = item
            && t == topic
        {
            let m = decode_tick(path, t, sequence, data)?;
            tick_status(&m, &mut status);
            csv_row(&mut line, m.tick, m.t_s, &status);
            if let Err(e) = writeln!(out, "{line}") {
                werr = Some(e);
                return Ok(false);
            }
            rows += 1;
        }
        Ok(true)
    })?;
    match werr {
        Some(e) => Err(CsvError::Write(e)),
        None => Ok(rows),
    }
}

/// The statuses of a tick message.
pub(crate) fn tick_status(m: &TickMsg, out: &mut Vec<ChannelStatus>) {
    out.clear();
    for i in 0..m.delta.len() {
        out.push(ChannelStatus {
            cmd_applied: m.cmd_applied[i],
            load_torque: m.load_torque[i],
            delta: m.delta[i],
            delta_dot: m.delta_dot[i],
            delta_ddot: m.delta_ddot[i],
            last_seq: m.last_seq[i],
            flags: actemu_core::Flags(m.flags[i]),
            _reserved: 0,
        });
    }
}

/// The sampled inputs of a tick message.
pub(crate) fn tick_inputs(m: &TickMsg, out: &mut Vec<ChannelInput>) {
    out.clear();
    for i in 0..m.cmd.len() {
        out.push(ChannelInput {
            cmd: Sample {
                value: m.cmd[i],
                seq: m.cmd_seq[i],
                stamp_ns: m.cmd_stamp_ns[i],
            },
            load: Sample {
                value: m.load[i],
                seq: m.load_seq[i],
                stamp_ns: m.load_stamp_ns[i],
            },
        });
    }
}

fn tick_is_consistent(m: &TickMsg, n: usize) -> bool {
    [
        m.cmd.len(),
        m.cmd_seq.len(),
        m.cmd_stamp_ns.len(),
        m.load.len(),
        m.load_seq.len(),
        m.load_stamp_ns.len(),
        m.cmd_applied.len(),
        m.load_torque.len(),
        m.delta.len(),
        m.delta_dot.len(),
        m.delta_ddot.len(),
        m.last_seq.len(),
        m.flags.len(),
    ]
    .iter()
    .all(|&l| l == n)
}

/// Copies `input` to `output` message by message through `f(topic, sequence,
/// payload)` (which may change the payload), metadata and all, and finishes
/// `output` properly. If `input` has no `actemu.summary` record (a killed
/// run), one is written from the tick and event messages, marked
/// `finished_by = "recover"`. Returns that summary.
pub fn rewrite(
    input: &Path,
    output: &Path,
    cfg: &LogConfig,
    mut f: impl FnMut(&str, u32, &mut Vec<u8>),
) -> Result<RecordSummary, ReadError> {
    let h = read_header(input)?;
    let topics = Topics::new(&topic_prefix(&h.rig));
    cfg.validate().map_err(RecordOpenError::from)?;
    let file = std::fs::File::create(output).map_err(|source| ReadError::Io {
        path: output.to_path_buf(),
        source,
    })?;
    let werr = |source| {
        ReadError::Write(crate::writer::RecordError::Mcap {
            path: output.to_path_buf(),
            source,
        })
    };
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(concat!("actemu-mcap ", env!("CARGO_PKG_VERSION")))
        .compression(cfg.compression.to_mcap())
        .compression_level(cfg.compression_level)
        .compression_threads(0)
        .chunk_size(Some(cfg.chunk_size_bytes))
        .disable_seeking(true)
        .create(file)
        .map_err(werr)?;
    let mut schema_ids: BTreeMap<u16, u16> = BTreeMap::new();
    let mut channel_ids: BTreeMap<u16, (u16, String)> = BTreeMap::new();
    let mut had_summary = false;
    let mut s = RecordSummary {
        path: output.to_path_buf(),
        ticks: 0,
        first_tick: None,
        last_tick: None,
        dropped_ticks: 0,
        dropped_failures: 0,
        overruns: 0,
        failure_commands: 0,
        events: 0,
        messages: 0,
        writer_cpu_ns: 0,
    };
    let mut buf = Vec::new();
    scan(input, |rec| {
        match rec {
            Record::Schema { header, data } => {
                let id = w
                    .add_schema(&header.name, &header.encoding, data)
                    .map_err(werr)?;
                schema_ids.insert(header.id, id);
            }
            Record::Channel(c) => {
                let sid = schema_ids.get(&c.schema_id).copied().unwrap_or(0);
                let id = w
                    .add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
                    .map_err(werr)?;
                channel_ids.insert(c.id, (id, c.topic.clone()));
            }
            Record::Metadata(m) => {
                had_summary |= m.name == "actemu.summary";
                w.write_metadata(m).map_err(werr)?;
            }
            Record::Message { header, data } => {
                let Some((id, topic)) = channel_ids.get(&header.channel_id) else {
                    return Ok(true);
                };
                buf.clear();
                buf.extend_from_slice(data);
                f(topic, header.sequence, &mut buf);
                if *topic == topics.tick {
                    if let Ok(t) = actemu_msgs::decode_cdr::<TickMsg>(&buf) {
                        s.ticks += 1;
                        s.first_tick.get_or_insert(t.tick);
                        s.last_tick = Some(t.tick);
                        s.dropped_ticks = s.dropped_ticks.max(t.dropped_ticks);
                        s.overruns = s.overruns.max(t.overruns);
                    }
                } else if *topic == topics.events {
                    s.events += 1;
                    if let Ok(e) = actemu_msgs::decode_cdr::<EventMsg>(&buf) {
                        if matches!(
                            e.kind.as_str(),
                            "failure_set"
                                | "failure_cleared"
                                | "failure_clear_all"
                                | "failure_refused"
                        ) {
                            s.failure_commands += 1;
                        }
                        if e.kind == "dropped_ticks" {
                            s.dropped_ticks = s.dropped_ticks.max(e.count);
                        }
                    }
                }
                let hdr = mcap::records::MessageHeader {
                    channel_id: *id,
                    ..*header
                };
                w.write_to_known_channel(&hdr, &buf).map_err(werr)?;
                s.messages += 1;
            }
            _ => {}
        }
        Ok(true)
    })?;
    if !had_summary {
        let metadata = s.to_metadata("recover");
        w.write_metadata(&mcap::records::Metadata {
            name: "actemu.summary".into(),
            metadata,
        })
        .map_err(werr)?;
    }
    w.finish().map_err(werr)?;
    Ok(s)
}

/// `actemu log recover IN OUT`: rewrites a log cut short by a crash or
/// `kill -9` (everything up to its last complete chunk) into a finished
/// file with summary, indexes and footer. Also works on finished logs (a
/// plain copy).
pub fn recover(input: &Path, output: &Path) -> Result<RecordSummary, ReadError> {
    rewrite(input, output, &LogConfig::default(), |_, _, _| {})
}

/// Where verification found the first difference.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    /// Tick.
    pub tick: u64,
    /// Channel index.
    pub channel: usize,
    /// Actuator name.
    pub actuator: String,
    /// Which value (`delta`, `flags`, `joint_states.position`, …).
    pub field: &'static str,
    /// The recorded value (f64 shown with its bit pattern).
    pub recorded: String,
    /// The replayed value.
    pub replayed: String,
}

/// Why verification stopped before the end of the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum VerifyStop {
    /// A tick is missing (the recorder ring dropped ticks): the inputs of
    /// the missing ticks are unknown, so replay cannot go on.
    Gap {
        /// The tick replay expected.
        expected: u64,
        /// The tick the log has next.
        found: u64,
    },
    /// A tick message does not have one entry per actuator.
    Malformed {
        /// The tick.
        tick: u64,
    },
}

/// What `actemu replay --verify` reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VerifyReport {
    /// The log file.
    pub path: PathBuf,
    /// Rig name.
    pub rig: String,
    /// Ticks replayed and compared.
    pub ticks_checked: u64,
    /// Last tick compared.
    pub last_tick: Option<u64>,
    /// Failure commands re-applied.
    pub failures_applied: u64,
    /// `joint_states` messages cross-checked against the tick records.
    pub joint_states_checked: u64,
    /// The first difference, if any.
    pub mismatch: Option<Mismatch>,
    /// Why replay stopped early, if it did.
    pub stopped: Option<VerifyStop>,
    /// The log was finished (else it was cut short; verified up to the cut).
    pub finished: bool,
}

impl VerifyReport {
    /// True if every recorded tick replayed bit for bit (and at least one did).
    pub fn passed(&self) -> bool {
        self.mismatch.is_none() && self.stopped.is_none() && self.ticks_checked > 0
    }
}

impl fmt::Display for VerifyReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let range = self
            .last_tick
            .map(|t| format!(" (last tick {t})"))
            .unwrap_or_default();
        match (&self.mismatch, &self.stopped) {
            (Some(m), _) => write!(
                f,
                "{}: MISMATCH at tick {} on {} (channel {}) {}: recorded {}, replayed {} ({} ticks matched before it)",
                self.path.display(),
                m.tick,
                m.actuator,
                m.channel,
                m.field,
                m.recorded,
                m.replayed,
                self.ticks_checked
            ),
            (None, Some(VerifyStop::Gap { expected, found })) => write!(
                f,
                "{}: verified {} ticks, then a gap: tick {expected} is missing (next recorded {found}); cannot replay past dropped ticks",
                self.path.display(),
                self.ticks_checked
            ),
            (None, Some(VerifyStop::Malformed { tick })) => {
                write!(
                    f,
                    "{}: tick {tick} does not have one value per actuator",
                    self.path.display()
                )
            }
            (None, None) if self.ticks_checked == 0 => {
                write!(f, "{}: no tick to verify", self.path.display())
            }
            (None, None) => write!(
                f,
                "{}: OK, {} ticks{range} replayed bit for bit ({} failure commands re-applied, {} joint_states cross-checked){}",
                self.path.display(),
                self.ticks_checked,
                self.failures_applied,
                self.joint_states_checked,
                if self.finished {
                    ""
                } else {
                    "; the log is unfinished (cut short)"
                }
            ),
        }
    }
}

/// Why verification could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VerifyError {
    /// The log could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// A recorded failure command does not decode.
    #[error("log {path}: failure event at tick {tick}: {message}")]
    FailureEvent {
        /// The log file.
        path: PathBuf,
        /// Tick.
        tick: u64,
        /// The decoder's message.
        message: String,
    },
}

fn bits(v: f64) -> String {
    format!("{v:e} (0x{:016x})", v.to_bits())
}

fn compare(
    rec: &[ChannelStatus],
    rep: &[ChannelStatus],
    tick: u64,
    names: &[String],
) -> Option<Mismatch> {
    for (i, (a, b)) in rec.iter().zip(rep).enumerate() {
        let fields: [(&'static str, f64, f64); 5] = [
            ("cmd_applied", a.cmd_applied, b.cmd_applied),
            ("load_torque", a.load_torque, b.load_torque),
            ("delta", a.delta, b.delta),
            ("delta_dot", a.delta_dot, b.delta_dot),
            ("delta_ddot", a.delta_ddot, b.delta_ddot),
        ];
        let mk = |field, recorded, replayed| Mismatch {
            tick,
            channel: i,
            actuator: names.get(i).cloned().unwrap_or_default(),
            field,
            recorded,
            replayed,
        };
        for (field, x, y) in fields {
            if x.to_bits() != y.to_bits() {
                return Some(mk(field, bits(x), bits(y)));
            }
        }
        if a.last_seq != b.last_seq {
            return Some(mk(
                "last_seq",
                a.last_seq.to_string(),
                b.last_seq.to_string(),
            ));
        }
        if a.flags != b.flags {
            return Some(mk(
                "flags",
                format!("{:#x}", a.flags.0),
                format!("{:#x}", b.flags.0),
            ));
        }
    }
    None
}

/// `actemu replay LOG --verify`: rebuilds the rig from the log's recorded
/// discrete models and channel configs, re-runs the recorded sampled inputs
/// in lockstep (re-applying recorded failure commands at their ticks) and
/// compares every output of every tick bit for bit; also checks that the
/// `joint_states` topic carries the same δ, δ̇ and TL as the tick records.
/// Stops at the first difference.
pub fn verify(path: &Path) -> Result<VerifyReport, VerifyError> {
    let h = read_header(path)?;
    let rig_rec: &RigDescription = &h.rig;
    let names = rig_rec.names();
    let n = names.len();
    let topics = Topics::new(&topic_prefix(rig_rec));
    let rig = rig_rec.build_rig().map_err(|e| ReadError::Meta {
        path: path.to_path_buf(),
        source: MetaError::Rig(e),
    })?;
    let mut runner = Executive::new(rig, SchedConfig::new(rig_rec.period_ns())).into_lockstep();
    let mut report = VerifyReport {
        path: path.to_path_buf(),
        rig: rig_rec.rig.clone(),
        ticks_checked: 0,
        last_tick: None,
        failures_applied: 0,
        joint_states_checked: 0,
        mismatch: None,
        stopped: None,
        finished: false,
    };
    let mut pending: Vec<(u64, FailureCommand)> = Vec::new();
    let mut inputs = Vec::with_capacity(n);
    let mut recorded = Vec::with_capacity(n);
    let mut fail: Option<VerifyError> = None;
    let (end, _) = read_log(path, |item| {
        let Item::Message {
            topic,
            sequence,
            data,
            ..
        } = item
        else {
            return Ok(true);
        };
        if topic == topics.events {
            let e = decode_event(path, topic, sequence, data)?;
            if matches!(
                e.kind.as_str(),
                "failure_set" | "failure_cleared" | "failure_clear_all" | "failure_refused"
            ) {
                match serde_json::from_str::<FailureCommand>(&e.data) {
                    Ok(cmd) => pending.push((e.tick, cmd)),
                    Err(err) => {
                        fail = Some(VerifyError::FailureEvent {
                            path: path.to_path_buf(),
                            tick: e.tick,
                            message: err.to_string(),
                        });
                        return Ok(false);
                    }
                }
            }
        } else if topic == topics.tick {
            let m = decode_tick(path, topic, sequence, data)?;
            if !tick_is_consistent(&m, n) {
                report.stopped = Some(VerifyStop::Malformed { tick: m.tick });
                return Ok(false);
            }
            let expected = runner.rig().tick();
            if m.tick != expected {
                report.stopped = Some(VerifyStop::Gap {
                    expected,
                    found: m.tick,
                });
                return Ok(false);
            }
            // Recorded failure commands act at the start of their tick, as
            // the executive's failure queue does.
            pending.retain(|&(k, cmd)| {
                if k <= m.tick {
                    let _ = runner.apply(cmd);
                    report.failures_applied += 1;
                    false
                } else {
                    true
                }
            });
            tick_inputs(&m, &mut inputs);
            tick_status(&m, &mut recorded);
            let replayed = runner.step_with(&inputs);
            if let Some(mm) = compare(&recorded, replayed, m.tick, &names) {
                report.mismatch = Some(mm);
                return Ok(false);
            }
            report.ticks_checked += 1;
            report.last_tick = Some(m.tick);
        } else if topic == topics.joint_states {
            let js: JointState = actemu_msgs::decode_cdr(data).map_err(|e| ReadError::Decode {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                tick: sequence as u64,
                message: e.to_string(),
            })?;
            // joint_states of tick k directly follows the tick record of k.
            if let Some(k) = report.last_tick
                && k as u32 == sequence
            {
                type Col<'a> = (&'static str, &'a [f64], fn(&ChannelStatus) -> f64);
                let cols: [Col<'_>; 3] = [
                    ("joint_states.position", &js.position, |s| s.delta),
                    ("joint_states.velocity", &js.velocity, |s| s.delta_dot),
                    ("joint_states.effort", &js.effort, |s| s.load_torque),
                ];
                for (field, got, want) in cols {
                    for i in 0..n {
                        let w = want(&recorded[i]);
                        match got.get(i) {
                            Some(g) if g.to_bits() == w.to_bits() => {}
                            g => {
                                report.mismatch = Some(Mismatch {
                                    tick: k,
                                    channel: i,
                                    actuator: names[i].clone(),
                                    field,
                                    recorded: g
                                        .map(|g| bits(*g))
                                        .unwrap_or_else(|| "missing".into()),
                                    replayed: bits(w),
                                });
                                return Ok(false);
                            }
                        }
                    }
                }
                report.joint_states_checked += 1;
            }
        }
        Ok(true)
    })?;
    if let Some(e) = fail {
        return Err(e);
    }
    report.finished = end.finished;
    Ok(report)
}

/// The rig description of a log (config text, version, dt, seed, per actuator
/// its channel config and matrices), e.g. for `actemu replay` to show the
/// rig or rebuild it with [`RigDescription::build_rig`].
pub fn recorded_rig(path: &Path) -> Result<RigDescription, ReadError> {
    Ok(read_header(path)?.rig)
}
