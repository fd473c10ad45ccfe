//! The log tools behind `actemu log info|csv|recover` and `actemu replay --verify`.

use crate::config::LogConfig;
use crate::meta::{MetaError, topic_prefix};
use crate::msgs::{EventMsg, TickMsg};
use crate::reader::{
    ChannelFacts, Damage, Item, ReadError, ScanEnd, decode_tick, header_from, read_header,
    read_log, read_log_source, scan,
};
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
    /// The physical-mode actuators, each as `name (key=value …)` with every
    /// non-linearity parameter the log records (the others run linear).
    pub physical: Vec<String>,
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
    /// Run-time limits changes (`limits_set`, `limits_refused`; the kind
    /// is the event's).
    pub limits: Vec<FailureInfo>,
    /// Event counts by kind.
    pub events: BTreeMap<String, u64>,
    /// The log was finished: data end, summary, footer and end magic all
    /// there (false after a crash: run `actemu log recover`).
    pub finished: bool,
    /// Where and why reading stopped early, if it did.
    pub cut: Option<String>,
    /// Damaged parts (CRC mismatches, records that do not parse), skipped.
    pub damage: Vec<DamageInfo>,
    /// Tick ranges missing between recorded ticks (`first..=last`): ticks
    /// the recorder ring dropped (see `dropped_ticks`) or lost to damage.
    pub gaps: Vec<(u64, u64)>,
}

/// A damaged part of a log as `log info` reports it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DamageInfo {
    /// Where and what.
    pub damage: Damage,
    /// The ticks the damaged chunk held, from its header's time range
    /// (`None` if that is unknown or implausible).
    pub ticks: Option<(u64, u64)>,
}

impl fmt::Display for DamageInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.damage)?;
        if let Some((a, b)) = self.ticks {
            write!(f, "; ticks {a}..={b} ({} ticks)", b - a + 1)?;
        }
        if let Some(m) = self.damage.messages {
            write!(f, "; {m} messages")?;
        }
        Ok(())
    }
}

/// The ticks of a chunk time range, if plausible (inside the recorded range).
fn chunk_ticks(
    rig: &RigDescription,
    t: Option<(u64, u64)>,
    last: Option<u64>,
) -> Option<(u64, u64)> {
    let (a, b) = t?;
    let p = rig.period_ns().max(1);
    let o = rig.time_origin_ns;
    if a < o || b < a {
        return None;
    }
    let (ka, kb) = ((a - o) / p, (b - o) / p);
    // A damaged header can claim anything: only ranges inside what the
    // log covers (up to its last tick, plus a chunk's worth) are shown.
    let limit = last.unwrap_or(0).saturating_add(1 << 24);
    (kb <= limit).then_some((ka, kb))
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
        if !self.physical.is_empty() {
            writeln!(f, "physical:   {}", self.physical.join(", "))?;
        }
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
            match (&self.cut, self.finished, self.damage.is_empty()) {
                (None, true, true) => "finished".to_string(),
                (None, true, false) => format!(
                    "finished, DAMAGED: {} damaged part(s) (run `actemu log recover` to keep every intact chunk)",
                    self.damage.len()
                ),
                (Some(c), _, _) => format!("unfinished, cut: {c} (run `actemu log recover`)"),
                (None, false, _) => "unfinished (run `actemu log recover`)".to_string(),
            }
        )?;
        if !self.damage.is_empty() {
            writeln!(f, "damage:")?;
            for d in &self.damage {
                writeln!(f, "  {d}")?;
            }
        }
        if !self.gaps.is_empty() {
            let total: u64 = self.gaps.iter().map(|(a, b)| b - a + 1).sum();
            let shown: Vec<String> = self
                .gaps
                .iter()
                .take(8)
                .map(|(a, b)| format!("{a}..={b}"))
                .collect();
            writeln!(
                f,
                "missing:    {total} ticks in {} gap(s): {}{}",
                self.gaps.len(),
                shown.join(", "),
                if self.gaps.len() > 8 { ", …" } else { "" }
            )?;
        }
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
        if !self.limits.is_empty() {
            writeln!(f, "limits:")?;
        }
        for x in &self.limits {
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
/// failures, and whether the log is finished and intact. Reads finished,
/// cut-short and damaged logs alike: a damaged chunk is skipped and listed
/// in [`LogInfo::damage`], the ticks it held show in [`LogInfo::gaps`].
pub fn log_info(path: &Path) -> Result<LogInfo, ReadError> {
    let h = read_header(path)?;
    let topics = Topics::new(&topic_prefix(&h.rig));
    let (mut ticks, mut first, mut last, mut dropped, mut overruns) =
        (0u64, None, None, 0u64, 0u64);
    let mut failures = Vec::new();
    let mut limits = Vec::new();
    let mut events = BTreeMap::new();
    let mut summary = None;
    let mut gaps = Vec::new();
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
                    if let Some(l) = last
                        && t.tick > l + 1
                    {
                        gaps.push((l + 1, t.tick - 1));
                    }
                    first.get_or_insert(t.tick);
                    last = Some(t.tick);
                    dropped = dropped.max(t.dropped_ticks);
                    overruns = overruns.max(t.overruns);
                } else if topic == topics.events {
                    let e = decode_event(path, topic, sequence, data)?;
                    if e.kind == "dropped_ticks" {
                        dropped = dropped.max(e.count);
                    }
                    let list = if e.kind.starts_with("failure_") {
                        Some(&mut failures)
                    } else if e.kind.starts_with("limits_") {
                        Some(&mut limits)
                    } else {
                        None
                    };
                    if let Some(list) = list {
                        list.push(FailureInfo {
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
        physical: h
            .rig
            .actuators
            .iter()
            .filter_map(|a| {
                let p = a.physical.as_ref()?;
                let kv: Vec<String> = p
                    .parameters
                    .iter()
                    .map(|(k, v)| format!("{k}={v}"))
                    .collect();
                Some(format!("{} ({})", a.name, kv.join(" ")))
            })
            .collect(),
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
        limits,
        events,
        damage: end
            .damage
            .into_iter()
            .map(|d| DamageInfo {
                ticks: chunk_ticks(&h.rig, d.time_ns, last),
                damage: d,
            })
            .collect(),
        gaps,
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

/// What `log csv` wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvReport {
    /// Rows (ticks) written.
    pub rows: u64,
    /// What was left out (`--partial` on a damaged or unfinished log): one
    /// line per damaged part, cut and tick gap; empty for an intact log.
    pub left_out: Vec<String>,
}

/// `actemu log csv LOG OUT.csv`: one row per recorded tick with the columns
/// of [`actemu_core::csv_header`].
///
/// A damaged or unfinished log is refused ([`ReadError::Damaged`], before
/// anything is written) unless `partial`: then every intact tick is written
/// and [`CsvReport::left_out`] says what is missing.
pub fn log_csv(path: &Path, out: &mut dyn Write, partial: bool) -> Result<CsvReport, CsvError> {
    if !partial {
        check(path)?.require_intact(path, ", `log csv --partial` writes every intact tick")?;
    }
    let h = read_header(path)?;
    let topic = Topics::new(&topic_prefix(&h.rig)).tick;
    writeln!(out, "{}", csv_header(&h.rig.names())).map_err(CsvError::Write)?;
    let mut rows = 0;
    let mut line = String::new();
    let mut status = Vec::new();
    let mut werr = None;
    let mut last: Option<u64> = None;
    let mut gaps = Vec::new();
    let (end, _) = read_log(path, |item| {
        if let Item::Message {
            topic: t,
            sequence,
            data,
            ..
        } = item
            && t == topic
        {
            let m = decode_tick(path, t, sequence, data)?;
            if let Some(l) = last
                && m.tick > l + 1
            {
                gaps.push((l + 1, m.tick - 1));
            }
            last = Some(m.tick);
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
    if let Some(e) = werr {
        return Err(CsvError::Write(e));
    }
    if !partial {
        // The file changed between the check and the export.
        end.require_intact(path, "")?;
    }
    let mut left_out: Vec<String> = end
        .damage
        .iter()
        .map(|d| {
            let ticks = chunk_ticks(&h.rig, d.time_ns, last)
                .map(|(a, b)| format!(" (ticks {a}..={b})"))
                .unwrap_or_default();
            format!("damaged, skipped: {d}{ticks}")
        })
        .collect();
    left_out.extend(
        gaps.iter()
            .map(|(a, b)| format!("ticks {a}..={b} missing ({} ticks)", b - a + 1)),
    );
    if let Some(c) = &end.cut {
        left_out.push(format!(
            "cut: {c}; ticks after {} are not in the file",
            last.map(|l| l.to_string())
                .unwrap_or_else(|| "the start".into())
        ));
    } else if !end.finished {
        left_out.push("unfinished log".into());
    }
    Ok(CsvReport { rows, left_out })
}

/// Walks the whole log, checking every CRC, and says how it ended.
pub(crate) fn check(path: &Path) -> Result<ScanEnd, ReadError> {
    scan(path, |_| Ok(true))
}

/// A message of a log, as [`read_log_bytes`] returns it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoggedMessage {
    /// Topic.
    pub topic: String,
    /// Sequence (tick mod 2³²).
    pub sequence: u32,
    /// Log time, ns.
    pub log_time: u64,
    /// CDR payload.
    pub data: Vec<u8>,
}

/// Everything an intact log holds, as [`read_log_bytes`] reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct LogContents {
    /// The rig record.
    pub rig: RigDescription,
    /// Every metadata record, in order.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Every message, in order.
    pub messages: Vec<LoggedMessage>,
    /// Every `/<rig>/actemu/tick` message, decoded.
    pub ticks: Vec<TickMsg>,
}

/// Reads a whole log from memory, strictly: the rig record, every metadata
/// record, every message, every tick decoded; any damage, an unfinished log
/// or a tick that does not decode is an error. Never panics and allocates
/// at most about the input's size plus one chunk (bounded by
/// [`MAX_CHUNK_BYTES`](crate::MAX_CHUNK_BYTES)): the entry point of the
/// fuzz target and of the bit-flip test.
pub fn read_log_bytes(bytes: &[u8]) -> Result<LogContents, ReadError> {
    let path = Path::new("<bytes>");
    let mut cur = std::io::Cursor::new(bytes);
    let mut metadata = Vec::new();
    let mut messages = Vec::new();
    let (end, _) = read_log_source(path, &mut cur, bytes.len() as u64, |item| {
        match item {
            Item::Metadata(n, m) => metadata.push((n.to_string(), m.clone())),
            Item::Message {
                topic,
                sequence,
                log_time,
                data,
            } => messages.push(LoggedMessage {
                topic: topic.to_string(),
                sequence,
                log_time,
                data: data.to_vec(),
            }),
        }
        Ok(true)
    })?;
    end.require_intact(path, "")?;
    let h = header_from(path, &metadata)?;
    let topic = Topics::new(&topic_prefix(&h.rig)).tick;
    let mut ticks = Vec::new();
    for m in messages.iter().filter(|m| m.topic == topic) {
        ticks.push(decode_tick(path, &m.topic, m.sequence, &m.data)?);
    }
    Ok(LogContents {
        rig: h.rig,
        metadata,
        messages,
        ticks,
    })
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
/// `finished_by = "recover"`. Returns that summary. A damaged input is
/// refused (see [`recover`]).
pub fn rewrite(
    input: &Path,
    output: &Path,
    cfg: &LogConfig,
    f: impl FnMut(&str, u32, &mut Vec<u8>),
) -> Result<RecordSummary, ReadError> {
    let end = check(input)?;
    if !end.damage.is_empty() {
        end.require_intact(input, "")?;
    }
    copy_log(input, output, cfg, None, f)
}

/// The channel-id bit of a message group's mask (channels beyond 64 are
/// not tracked, and never required).
fn bit(order: &mut Vec<u16>, id: u16) -> u64 {
    let i = match order.iter().position(|&c| c == id) {
        Some(i) => i,
        None => {
            order.push(id);
            order.len() - 1
        }
    };
    if i < 64 { 1 << i } else { 0 }
}

/// The channels every whole tick has: the most common set of channels of
/// the ticks (message groups of one sequence) that have a tick message.
fn per_tick_channels(input: &Path, tick_topic: &str) -> Result<(u64, Vec<u16>), ReadError> {
    let mut order = Vec::new();
    let mut tick_ids: Vec<u16> = Vec::new();
    let mut counts: BTreeMap<u64, u64> = BTreeMap::new();
    let mut cur: Option<(u32, u64)> = None;
    scan(input, |rec| {
        match rec {
            Record::Channel(c) if c.topic == tick_topic => tick_ids.push(c.id),
            Record::Message { header, .. } => {
                let b = bit(&mut order, header.channel_id);
                match &mut cur {
                    Some((seq, mask)) if *seq == header.sequence => *mask |= b,
                    _ => {
                        if let Some((_, m)) = cur.take() {
                            *counts.entry(m).or_insert(0) += 1;
                        }
                        cur = Some((header.sequence, b));
                    }
                }
            }
            _ => {}
        }
        Ok(true)
    })?;
    if let Some((_, m)) = cur {
        *counts.entry(m).or_insert(0) += 1;
    }
    let tick_bits: u64 = tick_ids
        .iter()
        .filter_map(|id| order.iter().position(|c| c == id))
        .filter(|&i| i < 64)
        .map(|i| 1u64 << i)
        .fold(0, |a, b| a | b);
    let mode = counts
        .iter()
        .filter(|(m, _)| *m & tick_bits != 0)
        .max_by_key(|(m, c)| (**c, m.count_ones()))
        .map(|(m, _)| *m)
        .unwrap_or(0);
    Ok((mode, order))
}

/// What [`copy_log`] keeps of a damaged or cut input.
struct Salvage {
    /// The channels a whole tick has ([`per_tick_channels`]).
    mode: u64,
    /// Channel-id order of the mask bits.
    order: Vec<u16>,
    /// Drop the input's summary record (its counts no longer hold).
    drop_summary: bool,
}

/// Copies `input` to `output` (through `f`), or with `salvage` only the
/// whole ticks; writes a summary if the input has none (or it is dropped).
fn copy_log(
    input: &Path,
    output: &Path,
    cfg: &LogConfig,
    salvage: Option<Salvage>,
    mut f: impl FnMut(&str, u32, &mut Vec<u8>),
) -> Result<RecordSummary, ReadError> {
    let h = read_header(input)?;
    let topics = Topics::new(&topic_prefix(&h.rig));
    cfg.validate().map_err(RecordOpenError::from)?;
    let file = crate::writer::create_log_file(output, cfg.overwrite).map_err(|source| {
        ReadError::Open(RecordOpenError::Io {
            path: output.to_path_buf(),
            source,
        })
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
        .create(std::io::BufWriter::new(file))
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
        write_error: None,
        unrecorded_ticks: 0,
    };
    let mut buf = Vec::new();
    let mut order = salvage
        .as_ref()
        .map(|v| v.order.clone())
        .unwrap_or_default();
    // The message group (one sequence) being collected when salvaging.
    let mut group: Vec<(mcap::records::MessageHeader, Vec<u8>)> = Vec::new();
    let mut group_mask = 0u64;
    let write_msg = |w: &mut mcap::Writer<std::io::BufWriter<std::fs::File>>,
                     s: &mut RecordSummary,
                     topic: &str,
                     hdr: &mcap::records::MessageHeader,
                     data: &[u8]|
     -> Result<(), ReadError> {
        if topic == topics.tick {
            if let Ok(t) = actemu_msgs::decode_cdr::<TickMsg>(data) {
                s.ticks += 1;
                s.first_tick.get_or_insert(t.tick);
                s.last_tick = Some(t.tick);
                s.dropped_ticks = s.dropped_ticks.max(t.dropped_ticks);
                s.overruns = s.overruns.max(t.overruns);
            }
        } else if topic == topics.events {
            s.events += 1;
            if let Ok(e) = actemu_msgs::decode_cdr::<EventMsg>(data) {
                if matches!(
                    e.kind.as_str(),
                    "failure_set" | "failure_cleared" | "failure_clear_all" | "failure_refused"
                ) {
                    s.failure_commands += 1;
                }
                if e.kind == "dropped_ticks" {
                    s.dropped_ticks = s.dropped_ticks.max(e.count);
                }
            }
        }
        w.write_to_known_channel(hdr, data).map_err(werr)?;
        s.messages += 1;
        Ok(())
    };
    let flush_group = |w: &mut mcap::Writer<std::io::BufWriter<std::fs::File>>,
                       s: &mut RecordSummary,
                       group: &mut Vec<(mcap::records::MessageHeader, Vec<u8>)>,
                       mask: u64,
                       channel_ids: &BTreeMap<u16, (u16, String)>,
                       mode: u64|
     -> Result<(), ReadError> {
        if mask & mode == mode {
            for (hdr, data) in group.iter() {
                let topic = channel_ids
                    .values()
                    .find(|(id, _)| *id == hdr.channel_id)
                    .map(|(_, t)| t.as_str())
                    .unwrap_or("");
                write_msg(w, s, topic, hdr, data)?;
            }
        }
        group.clear();
        Ok(())
    };
    let end = scan(input, |rec| {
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
                let is_summary = m.name == "actemu.summary";
                if is_summary && salvage.as_ref().is_some_and(|v| v.drop_summary) {
                    return Ok(true);
                }
                // A damaged actemu record is left out (its readers would
                // refuse the whole file).
                if m.name.starts_with("actemu")
                    && crate::meta::check_seal(&m.name, &m.metadata).is_err()
                {
                    return Ok(true);
                }
                had_summary |= is_summary;
                w.write_metadata(m).map_err(werr)?;
            }
            Record::Message { header, data } => {
                let Some((id, topic)) = channel_ids.get(&header.channel_id) else {
                    return Ok(true);
                };
                let hdr = mcap::records::MessageHeader {
                    channel_id: *id,
                    ..*header
                };
                match &salvage {
                    None => {
                        buf.clear();
                        buf.extend_from_slice(data);
                        f(topic, header.sequence, &mut buf);
                        write_msg(&mut w, &mut s, topic, &hdr, &buf)?;
                    }
                    Some(v) => {
                        if group
                            .first()
                            .is_some_and(|(g, _)| g.sequence != header.sequence)
                        {
                            flush_group(
                                &mut w,
                                &mut s,
                                &mut group,
                                group_mask,
                                &channel_ids,
                                v.mode,
                            )?;
                            group_mask = 0;
                        }
                        group_mask |= bit(&mut order, header.channel_id);
                        group.push((hdr, data.to_vec()));
                    }
                }
            }
            _ => {}
        }
        Ok(true)
    })?;
    if let Some(v) = &salvage {
        flush_group(&mut w, &mut s, &mut group, group_mask, &channel_ids, v.mode)?;
    }
    let _ = end;
    if !had_summary {
        let metadata = crate::meta::seal(s.to_metadata("recover"));
        w.write_metadata(&mcap::records::Metadata {
            name: "actemu.summary".into(),
            metadata,
        })
        .map_err(werr)?;
    }
    w.finish().map_err(werr)?;
    let file = w.into_inner().into_inner().map_err(|e| ReadError::Io {
        path: output.to_path_buf(),
        source: e.into_error(),
    })?;
    file.sync_all().map_err(|source| ReadError::Io {
        path: output.to_path_buf(),
        source,
    })?;
    Ok(s)
}

/// `actemu log recover IN OUT`: rewrites a log cut short by a crash or
/// `kill -9`, or damaged, into a finished file with summary, indexes and
/// footer. Every intact chunk is kept (a damaged one is skipped, the ones
/// after it are kept), and only whole ticks: a tick whose messages on the
/// per-tick channels are not all there (cut at the end, or split by a
/// damaged chunk) is left out. The output is written to a temporary file
/// next to `output`, read back with every check of the strict readers and
/// only then renamed to `output`. An intact finished log is copied as is.
pub fn recover(input: &Path, output: &Path) -> Result<RecordSummary, ReadError> {
    let end = check(input)?;
    let h = read_header(input)?;
    let tick_topic = Topics::new(&topic_prefix(&h.rig)).tick;
    let salvage = if end.intact() {
        None
    } else {
        let (mode, order) = per_tick_channels(input, &tick_topic)?;
        Some(Salvage {
            mode,
            order,
            drop_summary: true,
        })
    };
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recovered.mcap".into());
    let tmp = output.with_file_name(format!(".{name}.recover-{}.tmp", std::process::id()));
    let cfg = LogConfig::default();
    let result = copy_log(input, &tmp, &cfg, salvage, |_, _, _| {}).and_then(|s| {
        // Read back what was written with the strict readers' checks.
        let back = read_back(&tmp, &tick_topic)?;
        if back != (s.ticks, s.messages) {
            return Err(ReadError::Damaged {
                path: tmp.clone(),
                problem: format!(
                    "read back as {} ticks and {} messages, {} and {} were written",
                    back.0, back.1, s.ticks, s.messages
                ),
                partial: "",
            });
        }
        std::fs::rename(&tmp, output).map_err(|source| ReadError::Io {
            path: output.to_path_buf(),
            source,
        })?;
        Ok(RecordSummary {
            path: output.to_path_buf(),
            ..s
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Reads `path` as the strict readers do (intact, rig record, every tick
/// decodes): its tick and message counts.
fn read_back(path: &Path, tick_topic: &str) -> Result<(u64, u64), ReadError> {
    read_header(path)?;
    let (mut ticks, mut messages) = (0u64, 0u64);
    let (end, _) = read_log(path, |item| {
        if let Item::Message {
            topic,
            sequence,
            data,
            ..
        } = item
        {
            messages += 1;
            if topic == tick_topic {
                decode_tick(path, topic, sequence, data)?;
                ticks += 1;
            }
        }
        Ok(true)
    })?;
    end.require_intact(path, "")?;
    Ok((ticks, messages))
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
    /// True if every recorded tick of a finished log replayed bit for bit
    /// (and at least one did). An unfinished log (cut short, or damaged at
    /// its end) does not pass however many of its ticks match: recover it
    /// first.
    pub fn passed(&self) -> bool {
        self.mismatch.is_none() && self.stopped.is_none() && self.ticks_checked > 0 && self.finished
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
            (None, None) if !self.finished => write!(
                f,
                "{}: NOT passed: the log is unfinished (cut short); its {} ticks{range} replay bit for bit up to the cut ({} failure commands re-applied, {} joint_states cross-checked); verify the output of `actemu log recover`",
                self.path.display(),
                self.ticks_checked,
                self.failures_applied,
                self.joint_states_checked,
            ),
            (None, None) => write!(
                f,
                "{}: OK, {} ticks{range} replayed bit for bit ({} failure commands re-applied, {} joint_states cross-checked)",
                self.path.display(),
                self.ticks_checked,
                self.failures_applied,
                self.joint_states_checked,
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
    // Every CRC first: a damaged log is refused before anything is
    // replayed; an unfinished one (every chunk checked) is verified up to
    // its cut.
    let end = check(path)?;
    if !end.damage.is_empty() {
        end.require_intact(path, "")?;
    }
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
    // Run-time limits changes (a scenario's), re-applied at their ticks.
    let mut pending_limits: Vec<(u64, actemu_core::LimitsCommand)> = Vec::new();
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
            if e.kind == crate::writer::LIMITS_EVENT {
                match serde_json::from_str::<actemu_core::LimitsCommand>(&e.data) {
                    Ok(cmd) => pending_limits.push((e.tick, cmd)),
                    Err(err) => {
                        fail = Some(VerifyError::FailureEvent {
                            path: path.to_path_buf(),
                            tick: e.tick,
                            message: format!("limits event: {err}"),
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
            pending_limits.retain(|&(k, cmd)| {
                if k <= m.tick {
                    let _ = runner.rig_mut().set_limits(cmd);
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
