//! The synchronous log writer: rig metadata, then per tick the event, tick,
//! joint-state, command, load and timing messages. The [`Recorder`](crate::Recorder)
//! thread runs one; `actemu sim` may drive one directly with
//! [`LogWriter::drain`] between lockstep steps.

use crate::chunked::{ChunkCodec, McapFile};
use crate::config::LogConfig;
use crate::encode::{EdgeEvents, TickEncoder};
use crate::meta::{MetaError, to_checked_metadata, topic_prefix};
use actemu_core::RigDescription;
use actemu_core::{
    Applied, ChannelInput, ChannelStatus, FailureAction, FailureLogReceiver, OutputReceiver,
    TickBuf, TickTiming,
};
use actemu_msgs::builtin_interfaces::Time;
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The log file under the MCAP writer: after the first failed write (a full
/// disk) every later write fails too, so nothing (a footer after a torn
/// chunk) is appended to a file whose tail is already broken; the file
/// stays readable up to its last whole chunk for `log recover`.
pub(crate) struct LogFile {
    f: File,
    failed: Option<std::io::ErrorKind>,
}

impl LogFile {
    pub(crate) fn new(f: File) -> LogFile {
        LogFile { f, failed: None }
    }

    fn check<T>(&mut self, r: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &r {
            self.failed.get_or_insert(e.kind());
        }
        r
    }

    fn refused(&self) -> Option<std::io::Error> {
        self.failed
            .map(|k| std::io::Error::new(k, "an earlier write to the log failed"))
    }
}

impl std::io::Write for LogFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if let Some(e) = self.refused() {
            return Err(e);
        }
        let r = self.f.write(buf);
        self.check(r)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        if let Some(e) = self.refused() {
            return Err(e);
        }
        let r = self.f.flush();
        self.check(r)
    }
}

impl std::io::Seek for LogFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        if let Some(e) = self.refused() {
            return Err(e);
        }
        let r = self.f.seek(pos);
        self.check(r)
    }
}

/// Creates a log file ([`actemu_core::create_output_file`]: never through a
/// symlink, a new file unless `overwrite`, then only a regular file).
pub(crate) fn create_log_file(path: &Path, overwrite: bool) -> std::io::Result<File> {
    actemu_core::create_output_file(path, overwrite)
}

/// An event that belongs before the messages of its tick
/// ([`LogWriter::set_event_source`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TickEvent {
    /// The tick it acted at.
    pub tick: u64,
    /// Event kind (`scenario_action`, [`LIMITS_EVENT`]).
    pub kind: String,
    /// Channel index, `None` for the whole rig.
    pub channel: Option<usize>,
    /// A count.
    pub count: u64,
    /// Human-readable text.
    pub detail: String,
    /// Machine-readable JSON.
    pub data: String,
}

/// Where a writer takes [`TickEvent`]s from (a scenario's event ring),
/// polled on the writer's thread before every tick it writes.
pub trait EventSource: Send {
    /// Appends every event available now, in tick order.
    fn poll(&mut self, out: &mut VecDeque<TickEvent>);
}

/// The event kind of a run-time limits change; `replay` re-applies it at
/// its tick.
pub const LIMITS_EVENT: &str = "limits_set";

/// The event kind of a run-time limits change the rig refused (nothing
/// changed; replay skips it).
pub const LIMITS_REFUSED_EVENT: &str = "limits_refused";

/// The log event of a limits change applied at `tick`: its data is the
/// command as JSON, which `replay` reads back.
pub fn limits_event(tick: u64, cmd: &actemu_core::LimitsCommand, detail: &str) -> TickEvent {
    TickEvent {
        tick,
        kind: LIMITS_EVENT.to_string(),
        channel: Some(cmd.channel as usize),
        count: 1,
        detail: detail.to_string(),
        data: serde_json::to_string(cmd).unwrap_or_default(),
    }
}

/// The topics of a log, for rig prefix `p` = `/<rig>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// `p/joint_states` — sensor_msgs/msg/JointState (δ, δ̇, effort = TL).
    pub joint_states: String,
    /// `p/dynamic_joint_states` — control_msgs/msg/DynamicJointState, the
    /// interfaces [`actemu_msgs::DYNAMIC_INTERFACES`] per actuator.
    pub dynamic_joint_states: String,
    /// `p/commands` — std_msgs/msg/Float64MultiArray, the sampled δc.
    pub commands: String,
    /// `p/load_torque` — std_msgs/msg/Float64MultiArray, the sampled TL.
    pub load_torque: String,
    /// `p/timing` — actemu_msgs/msg/TickTiming.
    pub timing: String,
    /// `p/events` — actemu_msgs/msg/Event.
    pub events: String,
    /// `p/actemu/tick` — actemu_msgs/msg/Tick (lossless, what replay reads).
    pub tick: String,
}

impl Topics {
    /// The topics under `prefix` (e.g. `"/hil"`).
    pub fn new(prefix: &str) -> Topics {
        Topics {
            joint_states: format!("{prefix}/joint_states"),
            dynamic_joint_states: format!("{prefix}/dynamic_joint_states"),
            commands: format!("{prefix}/commands"),
            load_torque: format!("{prefix}/load_torque"),
            timing: format!("{prefix}/timing"),
            events: format!("{prefix}/events"),
            tick: format!("{prefix}/actemu/tick"),
        }
    }
}

/// Why a log could not be created.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordOpenError {
    /// The `[log]` section is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::LogConfigError),
    /// The file could not be created.
    #[error("creating log {path}: {source}")]
    Io {
        /// The log file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file exists at the log path and overwriting was not asked for.
    #[error(
        "creating log {path}: the file exists (give --overwrite, or set `overwrite = true` in [log], to replace it)"
    )]
    Exists {
        /// The log file.
        path: PathBuf,
    },
    /// The MCAP header, schemas or metadata could not be written.
    #[error("writing log {path}: {source}")]
    Mcap {
        /// The log file.
        path: PathBuf,
        /// The MCAP error.
        source: mcap::McapError,
    },
    /// The rig record cannot be stored reproducibly.
    #[error("log {path}: {source}")]
    Meta {
        /// The log file.
        path: PathBuf,
        /// What is wrong.
        source: MetaError,
    },
    /// The recorder thread could not be started.
    #[error("starting the recorder thread: {0}")]
    Spawn(std::io::Error),
    /// The output ring's channel count differs from the rig record's.
    #[error("recorded rig has {rig} actuators, the tick has {got} channels")]
    Channels {
        /// Actuators in the rig record.
        rig: usize,
        /// Channels in the tick.
        got: usize,
    },
}

/// Why recording failed mid-run (the file up to the last chunk stays readable).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// Writing failed.
    #[error("writing log {path}: {source}")]
    Mcap {
        /// The log file.
        path: PathBuf,
        /// The MCAP error.
        source: mcap::McapError,
    },
    /// A tick has a different number of channels than the rig record.
    #[error("log {path}: tick {tick} has {got} channels, the rig {rig}")]
    Channels {
        /// The log file.
        path: PathBuf,
        /// Tick index.
        tick: u64,
        /// Channels in the tick.
        got: usize,
        /// Actuators in the rig record.
        rig: usize,
    },
    /// The recorder thread panicked.
    #[error("the recorder thread panicked")]
    Panicked,
}

/// Live counters of a recorder, for the status line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecorderStats {
    /// Ticks written.
    pub ticks_written: u64,
    /// Ticks the real-time side dropped because the ring was full.
    pub dropped_ticks: u64,
    /// Failure-log entries dropped because the failure log was full.
    pub dropped_failures: u64,
    /// Events written.
    pub events: u64,
    /// Overruns reported by the last tick written.
    pub overruns: u64,
    /// The last tick written (0 before the first).
    pub last_tick: u64,
    /// A write failed (a full disk): recording has stopped.
    pub write_failed: bool,
    /// Ticks not recorded since.
    pub unrecorded_ticks: u64,
}

impl core::fmt::Display for RecorderStats {
    /// For the status line: `log 12345 ticks, 0 dropped`, or after a
    /// write error `log FAILED after 12345 ticks, 678 not recorded`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.write_failed {
            return write!(
                f,
                "log FAILED after {} ticks, {} not recorded",
                self.ticks_written, self.unrecorded_ticks
            );
        }
        write!(
            f,
            "log {} ticks, {} dropped",
            self.ticks_written, self.dropped_ticks
        )
    }
}

impl core::fmt::Display for RecordSummary {
    /// What a run prints at its end.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let range = match (self.first_tick, self.last_tick) {
            (Some(a), Some(b)) => format!(" (ticks {a}..={b})"),
            _ => String::new(),
        };
        if let Some(e) = &self.write_error {
            return write!(
                f,
                "log {} FAILED: {e}; {} ticks recorded{range} before it, {} ticks not recorded after it; the file is unfinished (run `actemu log recover` on it)",
                self.path.display(),
                self.ticks,
                self.unrecorded_ticks
            );
        }
        write!(
            f,
            "log written to {}: {} ticks{range}, {} dropped, {} overruns, {} failure commands, {} events, {} messages",
            self.path.display(),
            self.ticks,
            self.dropped_ticks,
            self.overruns,
            self.failure_commands,
            self.events,
            self.messages
        )
    }
}

#[derive(Debug, Default)]
pub(crate) struct SharedStats {
    ticks_written: AtomicU64,
    dropped_ticks: AtomicU64,
    dropped_failures: AtomicU64,
    events: AtomicU64,
    overruns: AtomicU64,
    last_tick: AtomicU64,
    write_failed: std::sync::atomic::AtomicBool,
    unrecorded_ticks: AtomicU64,
}

impl SharedStats {
    pub(crate) fn snapshot(&self) -> RecorderStats {
        RecorderStats {
            ticks_written: self.ticks_written.load(Ordering::Relaxed),
            dropped_ticks: self.dropped_ticks.load(Ordering::Relaxed),
            dropped_failures: self.dropped_failures.load(Ordering::Relaxed),
            events: self.events.load(Ordering::Relaxed),
            overruns: self.overruns.load(Ordering::Relaxed),
            last_tick: self.last_tick.load(Ordering::Relaxed),
            write_failed: self.write_failed.load(Ordering::Relaxed),
            unrecorded_ticks: self.unrecorded_ticks.load(Ordering::Relaxed),
        }
    }
}

/// What a finished log holds (also written as the `actemu.summary`
/// metadata record).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// The log file.
    pub path: PathBuf,
    /// Ticks written.
    pub ticks: u64,
    /// First tick written.
    pub first_tick: Option<u64>,
    /// Last tick written.
    pub last_tick: Option<u64>,
    /// Ticks dropped by the ring.
    pub dropped_ticks: u64,
    /// Failure-log entries dropped.
    pub dropped_failures: u64,
    /// Overruns of the run (as of the last tick).
    pub overruns: u64,
    /// Failure commands applied.
    pub failure_commands: u64,
    /// Events written.
    pub events: u64,
    /// Messages written.
    pub messages: u64,
    /// CPU time of the recorder thread, ns (0 for a [`LogWriter`] driven
    /// by the caller).
    pub writer_cpu_ns: u64,
    /// The write error that stopped recording (a full disk), if one did:
    /// the file is then unfinished, readable up to its last whole chunk
    /// (`actemu log recover`).
    pub write_error: Option<String>,
    /// Ticks not recorded after that error.
    pub unrecorded_ticks: u64,
}

impl RecordSummary {
    pub(crate) fn to_metadata(&self, finished_by: &str) -> BTreeMap<String, String> {
        let opt = |v: Option<u64>| v.map(|v| v.to_string()).unwrap_or_default();
        BTreeMap::from([
            ("ticks".to_string(), self.ticks.to_string()),
            ("first_tick".to_string(), opt(self.first_tick)),
            ("last_tick".to_string(), opt(self.last_tick)),
            ("dropped_ticks".to_string(), self.dropped_ticks.to_string()),
            (
                "dropped_failures".to_string(),
                self.dropped_failures.to_string(),
            ),
            ("overruns".to_string(), self.overruns.to_string()),
            (
                "failure_commands".to_string(),
                self.failure_commands.to_string(),
            ),
            ("events".to_string(), self.events.to_string()),
            ("messages".to_string(), self.messages.to_string()),
            ("finished_by".to_string(), finished_by.to_string()),
        ])
    }
}

/// While the recorder's ring holds more than `high` ticks, a zstd log's
/// chunks are written with LZ4 (at 64 channels × 10 kHz 0.6–0.7× the
/// writer CPU of zstd 3 and 0.9× that of zstd 1, `benches/record.rs`), until
/// it holds fewer than `low` again: the writer catches up instead of the
/// ring dropping ticks (MCAP gives each chunk its own compression).
#[derive(Debug, Clone, Copy)]
struct Fallback {
    high: usize,
    low: usize,
    capacity: usize,
    active: bool,
}

struct Ids {
    joint_states: u16,
    dynamic: u16,
    commands: u16,
    load: u16,
    timing: u16,
    events: u16,
    tick: u16,
}

/// Writes one MCAP log: `LogWriter::create(..)?`, then [`write_tick`](LogWriter::write_tick)
/// (or [`drain`](LogWriter::drain) a ring), then [`finish`](LogWriter::finish).
///
/// Chunks are built and compressed in memory and written whole straight to
/// the file (the crate's own chunk writer, see the crate docs), so after a
/// `kill -9` the file holds every complete chunk and
/// [`recover`](crate::recover) restores it.
pub struct LogWriter {
    w: McapFile<LogFile>,
    /// The first write error (a full disk): recording has stopped.
    failed: Option<String>,
    path: PathBuf,
    ids: Ids,
    names: Vec<String>,
    /// The configured codec, and the LZ4 fallback under backlog if enabled.
    codec: ChunkCodec,
    fallback: Option<Fallback>,
    /// The payloads, encoded as the live view encodes them.
    enc: TickEncoder,
    period_ns: u64,
    origin_ns: u64,
    every: [u64; 5],
    buf: Vec<u8>,
    tick_buf: TickBuf,
    edges: EdgeEvents,
    last_dropped: u64,
    pending_failures: VecDeque<Applied>,
    events: Option<Box<dyn EventSource>>,
    pending_events: VecDeque<TickEvent>,
    summary: RecordSummary,
    shared: Arc<SharedStats>,
}

impl core::fmt::Debug for LogWriter {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("LogWriter")
            .field("path", &self.path)
            .finish()
    }
}

impl LogWriter {
    /// Creates `path` and writes the header, the schemas, the channels and
    /// the rig's metadata records.
    pub fn create(
        path: &Path,
        cfg: &LogConfig,
        rig: &RigDescription,
    ) -> Result<LogWriter, RecordOpenError> {
        cfg.validate()?;
        let pb = path.to_path_buf();
        let meta = to_checked_metadata(rig).map_err(|source| RecordOpenError::Meta {
            path: pb.clone(),
            source,
        })?;
        let file = create_log_file(path, cfg.overwrite).map_err(|source| {
            if source.kind() == std::io::ErrorKind::AlreadyExists {
                RecordOpenError::Exists { path: pb.clone() }
            } else {
                RecordOpenError::Io {
                    path: pb.clone(),
                    source,
                }
            }
        })?;
        let mcap_err = |source| RecordOpenError::Mcap {
            path: pb.clone(),
            source,
        };
        // Chunks are built in memory and written whole: the file never
        // holds a half-written chunk, so a killed run stays readable up to
        // its last chunk.
        let mut w = McapFile::create(
            LogFile::new(file),
            "ros2",
            concat!("actemu-mcap ", env!("CARGO_PKG_VERSION")),
            cfg.chunk_codec(),
            cfg.chunk_size_bytes,
        )
        .map_err(|e| mcap_err(e.into()))?;
        for (name, metadata) in meta {
            w.metadata(&mcap::records::Metadata { name, metadata })
                .map_err(|e| mcap_err(e.into()))?;
        }
        let topics = Topics::new(&topic_prefix(rig));
        let mut chan = |topic: &str, name: &str, schema: &str| -> Result<u16, RecordOpenError> {
            let s = w
                .add_schema(name, "ros2msg", schema.as_bytes())
                .map_err(|e| mcap_err(e.into()))?;
            w.add_channel(s, topic, "cdr")
                .map_err(|e| mcap_err(e.into()))
        };
        let [events, joint_states, dynamic, commands, load, timing] = topics.view_schemas();
        let mut add = |t: crate::encode::TopicSchema<'_>| chan(t.topic, t.schema_name, t.schema);
        let ids = Ids {
            events: add(events)?,
            tick: add(topics.tick_schema())?,
            joint_states: add(joint_states)?,
            dynamic: add(dynamic)?,
            commands: add(commands)?,
            load: add(load)?,
            timing: add(timing)?,
        };
        // Header and metadata reach the disk now, before the first chunk.
        w.flush().map_err(|e| mcap_err(e.into()))?;
        let n = rig.actuators.len();
        Ok(LogWriter {
            w,
            failed: None,
            path: pb.clone(),
            ids,
            names: rig.names(),
            codec: cfg.chunk_codec(),
            fallback: None,
            enc: TickEncoder::new(&rig.names()),
            period_ns: rig.period_ns(),
            origin_ns: rig.time_origin_ns,
            every: [
                cfg.joint_states_every as u64,
                cfg.dynamic_joint_states_every as u64,
                cfg.commands_every as u64,
                cfg.load_torque_every as u64,
                cfg.timing_every as u64,
            ],
            buf: Vec::with_capacity(4096 + n * 512),
            tick_buf: TickBuf::new(n),
            edges: EdgeEvents::new(n),
            last_dropped: 0,
            pending_failures: VecDeque::new(),
            events: None,
            pending_events: VecDeque::new(),
            summary: RecordSummary {
                path: pb,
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
            },
            shared: Arc::new(SharedStats::default()),
        })
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Makes [`drain`](Self::drain) write a zstd log's chunks with LZ4
    /// while the ring holds more than half of `capacity_ticks`, and go back
    /// to zstd once it holds less than an eighth; each switch is an event
    /// of kind `compression`. Does nothing for LZ4 or uncompressed logs.
    /// The [`Recorder`](crate::Recorder) thread turns it on; a lockstep
    /// `sim` does not (its chunks then depend only on its inputs).
    pub fn fall_back_on_backlog(&mut self, capacity_ticks: usize) {
        if matches!(self.codec, ChunkCodec::Zstd(_)) {
            self.fallback = Some(Fallback {
                high: capacity_ticks / 2,
                low: capacity_ticks / 8,
                capacity: capacity_ticks,
                active: false,
            });
        }
    }

    fn adapt_codec(&mut self, tick: u64, backlog: usize) -> Result<(), RecordError> {
        let Some(f) = &mut self.fallback else {
            return Ok(());
        };
        let detail = if !f.active && backlog > f.high {
            f.active = true;
            self.w.set_codec(ChunkCodec::Lz4(0));
            format!(
                "recorder ring {backlog} of {} ticks full: chunks are lz4 until it is below {}",
                f.capacity, f.low
            )
        } else if f.active && backlog < f.low {
            f.active = false;
            self.w.set_codec(self.codec);
            format!("recorder ring down to {backlog} ticks: chunks are zstd again")
        } else {
            return Ok(());
        };
        self.write_event(tick, "compression", None, backlog as u64, &detail, "")
    }

    /// Live counters.
    pub fn stats(&self) -> RecorderStats {
        self.shared.snapshot()
    }

    pub(crate) fn shared(&self) -> Arc<SharedStats> {
        self.shared.clone()
    }

    fn err(&self, source: mcap::McapError) -> RecordError {
        RecordError::Mcap {
            path: self.path.clone(),
            source,
        }
    }

    fn log_time(&self, tick: u64) -> u64 {
        self.origin_ns
            .wrapping_add(tick.wrapping_mul(self.period_ns))
    }

    fn put(&mut self, channel_id: u16, tick: u64) -> Result<(), RecordError> {
        let t = self.log_time(tick);
        self.w
            .message(channel_id, tick as u32, t, t, &self.buf)
            .map_err(|e| self.err(e.into()))?;
        self.summary.messages += 1;
        Ok(())
    }

    /// The first write error (a full disk) that stopped recording, if any.
    pub fn write_error(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    /// Turns a write error into the stopped state: said on stderr at once,
    /// kept for the summary; the caller's run goes on. Other errors pass.
    fn absorb(&mut self, r: Result<(), RecordError>) -> Result<(), RecordError> {
        match r {
            Err(RecordError::Mcap { .. }) if self.failed.is_some() => Ok(()),
            Err(RecordError::Mcap { path, source }) => {
                // The MCAP error's text alone does not name the OS error.
                let mut msg = format!("writing log {}: {source}", path.display());
                let mut cause = std::error::Error::source(&source);
                while let Some(c) = cause {
                    msg.push_str(&format!(": {c}"));
                    cause = c.source();
                }
                eprintln!(
                    "error: {msg}; recording stops (the run goes on; ticks from here on are counted as not recorded)"
                );
                self.failed = Some(msg);
                self.shared.write_failed.store(true, Ordering::Relaxed);
                Ok(())
            }
            r => r,
        }
    }

    fn unrecorded(&mut self, n: u64) {
        self.summary.unrecorded_ticks += n;
        self.shared
            .unrecorded_ticks
            .store(self.summary.unrecorded_ticks, Ordering::Relaxed);
    }

    /// Writes one event message at `tick`. `channel` is `None` for the whole
    /// rig. After a write error (see [`write_tick`](LogWriter::write_tick))
    /// nothing is written.
    pub fn write_event(
        &mut self,
        tick: u64,
        kind: &str,
        channel: Option<usize>,
        count: u64,
        detail: &str,
        data: &str,
    ) -> Result<(), RecordError> {
        if self.failed.is_some() {
            return Ok(());
        }
        let r = self.write_event_inner(tick, kind, channel, count, detail, data);
        self.absorb(r)
    }

    fn write_event_inner(
        &mut self,
        tick: u64,
        kind: &str,
        channel: Option<usize>,
        count: u64,
        detail: &str,
        data: &str,
    ) -> Result<(), RecordError> {
        let stamp = Time::from_nanos(self.log_time(tick) as i64);
        self.enc.event(
            &mut self.buf,
            stamp,
            tick,
            kind,
            channel,
            count,
            detail,
            data,
        );
        self.put(self.ids.events, tick)?;
        self.summary.events += 1;
        self.shared
            .events
            .store(self.summary.events, Ordering::Relaxed);
        Ok(())
    }

    /// Queues a command the tick applied (a failure command, or a limits
    /// change from the command queue); it is written as an event just
    /// before the messages of its tick (or at [`finish`](LogWriter::finish)).
    pub fn write_failure(&mut self, f: impl Into<Applied>) {
        self.pending_failures.push_back(f.into());
    }

    /// Takes events from `source` (a scenario's actions) from now on: each
    /// is written just before the messages of its tick, like a failure
    /// command, so a replay meets it before the tick it acts at.
    pub fn set_event_source(&mut self, source: Box<dyn EventSource>) {
        self.events = Some(source);
    }

    fn flush_events(&mut self, up_to_tick: Option<u64>) -> Result<(), RecordError> {
        if let Some(src) = &mut self.events {
            src.poll(&mut self.pending_events);
        }
        while let Some(e) = self.pending_events.front() {
            if up_to_tick.is_some_and(|k| e.tick > k) {
                break;
            }
            let e = self.pending_events.pop_front().expect("front exists");
            self.write_event_inner(e.tick, &e.kind, e.channel, e.count, &e.detail, &e.data)?;
        }
        Ok(())
    }

    fn flush_failures(&mut self, up_to_tick: Option<u64>) -> Result<(), RecordError> {
        while let Some(a) = self.pending_failures.front().copied() {
            if up_to_tick.is_some_and(|k| a.tick() > k) {
                break;
            }
            self.pending_failures.pop_front();
            let f = match a {
                Applied::Failure(f) => f,
                Applied::Limits(l) => {
                    // A change the rig made is `limits_set`, which replay
                    // re-applies; a refused one changed nothing.
                    let ch = l.command.channel as usize;
                    let name = self.names.get(ch).map_or("?", |n| n.as_str());
                    let e = match l.result {
                        Ok(()) => {
                            crate::limits_event(l.tick, &l.command, &l.command.describe(name))
                        }
                        Err(e) => TickEvent {
                            kind: LIMITS_REFUSED_EVENT.to_string(),
                            detail: format!("{}: {e}", l.command.describe(name)),
                            ..crate::limits_event(l.tick, &l.command, "")
                        },
                    };
                    self.write_event_inner(
                        e.tick, &e.kind, e.channel, e.count, &e.detail, &e.data,
                    )?;
                    continue;
                }
            };
            let kind = match (f.result, f.command.action) {
                (Err(_), _) => "failure_refused",
                (Ok(()), FailureAction::Set(_)) => "failure_set",
                (Ok(()), FailureAction::Clear(_)) => "failure_cleared",
                (Ok(()), FailureAction::ClearAll) => "failure_clear_all",
            };
            // In core's failure request syntax (`stuck`, `drift 0.05`,
            // `clear stuck`), the words a person would type to do it again.
            let detail = match f.result {
                Ok(()) => f.command.action.to_string(),
                Err(e) => format!("{}: {e}", f.command.action),
            };
            let data = serde_json::to_string(&f.command).unwrap_or_default();
            self.write_event_inner(
                f.tick,
                kind,
                Some(f.command.channel as usize),
                1,
                &detail,
                &data,
            )?;
            self.summary.failure_commands += 1;
        }
        Ok(())
    }

    /// Writes one tick: pending failure events of ticks ≤ `tick`, events
    /// for flag edges and overruns, then the tick, joint-state, command,
    /// load and timing messages (each as decimated).
    ///
    /// A write error (a full disk) is said on stderr at once and stops the
    /// recording, not the caller: this and every later write returns `Ok`
    /// and counts the tick as not recorded ([`RecorderStats::write_failed`],
    /// [`RecordSummary::write_error`]).
    pub fn write_tick(
        &mut self,
        tick: u64,
        t_s: f64,
        timing: TickTiming,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), RecordError> {
        if self.failed.is_some() {
            self.unrecorded(1);
            return Ok(());
        }
        let r = self.write_tick_inner(tick, t_s, timing, inputs, status);
        let r = self.absorb(r);
        if self.failed.is_some() {
            self.unrecorded(1);
        }
        r
    }

    fn write_tick_inner(
        &mut self,
        tick: u64,
        t_s: f64,
        timing: TickTiming,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), RecordError> {
        let n = self.names.len();
        if inputs.len() != n || status.len() != n {
            return Err(RecordError::Channels {
                path: self.path.clone(),
                tick,
                got: status.len().min(inputs.len()),
                rig: n,
            });
        }
        self.flush_failures(Some(tick))?;
        self.flush_events(Some(tick))?;
        self.edge_events(tick, timing, status)?;
        // The tick's deadline on the wall clock, as on ROS 2; lockstep ticks
        // (no deadline) keep origin + k·dt.
        let stamp_ns = match timing.stamp_ns {
            0 => self.log_time(tick),
            s => s,
        };
        let stamp = Time::from_nanos(stamp_ns as i64);
        let dropped = self.summary.dropped_ticks;

        self.enc
            .tick(&mut self.buf, tick, t_s, timing, dropped, inputs, status);
        self.put(self.ids.tick, tick)?;

        let due = |every: u64| tick.is_multiple_of(every);
        if due(self.every[0]) {
            self.enc.joint_states(&mut self.buf, stamp, status);
            self.put(self.ids.joint_states, tick)?;
        }
        if due(self.every[1]) {
            self.enc.dynamic_joint_states(&mut self.buf, stamp, status);
            self.put(self.ids.dynamic, tick)?;
        }
        if due(self.every[2]) {
            self.enc.commands(&mut self.buf, inputs);
            self.put(self.ids.commands, tick)?;
        }
        if due(self.every[3]) {
            self.enc.load_torque(&mut self.buf, inputs);
            self.put(self.ids.load, tick)?;
        }
        if due(self.every[4]) {
            self.enc.timing(&mut self.buf, stamp, tick, timing, dropped);
            self.put(self.ids.timing, tick)?;
        }
        let s = &mut self.summary;
        s.ticks += 1;
        s.first_tick.get_or_insert(tick);
        s.last_tick = Some(tick);
        s.overruns = timing.overruns;
        self.shared.ticks_written.store(s.ticks, Ordering::Relaxed);
        self.shared.last_tick.store(tick, Ordering::Relaxed);
        self.shared
            .overruns
            .store(timing.overruns, Ordering::Relaxed);
        Ok(())
    }

    fn edge_events(
        &mut self,
        tick: u64,
        timing: TickTiming,
        status: &[ChannelStatus],
    ) -> Result<(), RecordError> {
        let mut edges = std::mem::replace(&mut self.edges, EdgeEvents::new(0));
        let r = edges.scan(timing, status, |e| {
            self.write_event_inner(tick, e.kind, e.channel, e.count, &e.detail, "")
        });
        self.edges = edges;
        r
    }

    /// Records that the ring has dropped `total` ticks so far (an event at
    /// `tick` if the count grew).
    pub fn note_dropped(&mut self, tick: u64, total: u64) -> Result<(), RecordError> {
        if total > self.last_dropped {
            let new = total - self.last_dropped;
            self.last_dropped = total;
            self.summary.dropped_ticks = total;
            self.shared.dropped_ticks.store(total, Ordering::Relaxed);
            self.write_event(
                tick,
                "dropped_ticks",
                None,
                total,
                &format!(
                    "the recorder ring dropped {new} tick(s) before this one, {total} in total"
                ),
                "",
            )?;
        }
        Ok(())
    }

    /// Drains everything available from `rx` (and `failures`) into the log;
    /// returns the number of complete ticks written. Never blocks.
    pub fn drain(
        &mut self,
        rx: &mut OutputReceiver,
        failures: Option<&mut FailureLogReceiver>,
    ) -> Result<u64, RecordError> {
        // `write_tick` borrows the writer whole, so the tick being written
        // lives outside it meanwhile (an empty TickBuf allocates nothing).
        let mut t = std::mem::replace(&mut self.tick_buf, TickBuf::new(0));
        if self.failed.is_some() {
            // Recording has stopped: the ring is still emptied (the
            // real-time side never sees it full), its ticks counted.
            let mut n = 0;
            while rx.pop_tick(&mut t) {
                n += 1;
            }
            self.tick_buf = t;
            self.unrecorded(n);
            if let Some(f) = failures {
                while f.pop().is_some() {}
            }
            return Ok(0);
        }
        let r = self.drain_into(&mut t, rx, failures);
        self.tick_buf = t;
        let written = r?;
        // Drops since the last tick (the ring was full until now).
        if let Some(k) = self.summary.last_tick {
            self.note_dropped(k, rx.dropped_ticks())?;
        }
        Ok(written)
    }

    fn drain_into(
        &mut self,
        t: &mut TickBuf,
        rx: &mut OutputReceiver,
        mut failures: Option<&mut FailureLogReceiver>,
    ) -> Result<u64, RecordError> {
        let mut written = 0;
        while rx.pop_tick(t) {
            if t.n_channels() != self.names.len() {
                return Err(RecordError::Channels {
                    path: self.path.clone(),
                    tick: t.tick(),
                    got: t.n_channels(),
                    rig: self.names.len(),
                });
            }
            // Failures applied at this tick were pushed before the tick, so
            // they are visible now.
            if let Some(f) = failures.as_deref_mut() {
                while let Some(a) = f.pop() {
                    self.pending_failures.push_back(a);
                }
                let d = f.dropped();
                self.summary.dropped_failures = d;
                self.shared.dropped_failures.store(d, Ordering::Relaxed);
            }
            self.note_dropped(t.tick(), rx.dropped_ticks())?;
            self.adapt_codec(t.tick(), rx.backlog_ticks())?;
            self.write_tick(t.tick(), t.t_s(), t.timing(), t.inputs(), t.status())?;
            written += 1;
        }
        Ok(written)
    }

    /// Finishes the current chunk and pushes it to the OS (readable after
    /// a crash from here on).
    pub fn flush(&mut self) -> Result<(), RecordError> {
        if self.failed.is_some() {
            return Ok(());
        }
        let r = self.w.flush().map_err(|e| self.err(e.into()));
        self.absorb(r)
    }

    /// Writes the remaining failure events and the `actemu.summary`
    /// metadata record, then the MCAP summary section and footer.
    pub fn finish(self) -> Result<RecordSummary, RecordError> {
        self.finish_with_cpu(0)
    }

    pub(crate) fn finish_with_cpu(
        mut self,
        writer_cpu_ns: u64,
    ) -> Result<RecordSummary, RecordError> {
        self.summary.writer_cpu_ns = writer_cpu_ns;
        if self.failed.is_none() {
            let r = self.finish_file();
            self.absorb(r)?;
        }
        if let Some(e) = &self.failed {
            // The file is left as the failed write left it (the MCAP
            // writer's own finish on drop is refused by `LogFile`).
            self.summary.write_error = Some(e.clone());
        }
        Ok(self.summary.clone())
    }

    fn finish_file(&mut self) -> Result<(), RecordError> {
        self.flush_failures(None)?;
        self.flush_events(None)?;
        let metadata = crate::meta::seal(self.summary.to_metadata("recorder"));
        self.w
            .metadata(&mcap::records::Metadata {
                name: "actemu.summary".into(),
                metadata,
            })
            .map_err(|e| self.err(e.into()))?;
        self.w.finish().map_err(|e| self.err(e.into()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{EventMsg, TickMsg, TimingMsg};
    use crate::reader::{Item, read_log};
    use actemu_core::ActuatorDescription;
    use actemu_core::testing::servo_with_float;
    use actemu_core::{ChannelConfig, Flags, Sample};
    use actemu_msgs::control_msgs::DynamicJointState;
    use actemu_msgs::sensor_msgs::JointState;
    use actemu_msgs::std_msgs::Float64MultiArray;
    use actemu_msgs::std_msgs::{Header, MultiArrayLayout};
    use actemu_msgs::{encode_cdr_le, fill_dynamic_joint_state, fill_joint_state};

    /// Every hand-encoded payload equals the serde encoder's bytes for the
    /// same message (the serde structs are checked against Python's
    /// decoders in actemu-msgs).
    #[test]
    fn hand_encoded_payloads_equal_the_serde_encoding_of_the_same_messages() {
        let dir = std::env::temp_dir().join(format!("actemu-mcap-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bytes.mcap");
        let names = ["left", "right_elevon"];
        let mut rec =
            RigDescription::new("unit", 1e-3, 3).time_origin_ns(1_700_000_000_123_456_789);
        for n in names {
            let cfg = ChannelConfig {
                name: n.into(),
                ..Default::default()
            };
            rec = rec.actuator(ActuatorDescription::new(
                &cfg,
                &servo_with_float(1e-3, 60.0),
            ));
        }
        let mut w = LogWriter::create(&path, &LogConfig::default(), &rec).unwrap();
        let inputs = [
            ChannelInput {
                cmd: Sample {
                    value: 0.25,
                    seq: 9,
                    stamp_ns: 99,
                },
                load: Sample {
                    value: -4.5,
                    seq: 8,
                    stamp_ns: 98,
                },
            },
            ChannelInput::default(),
        ];
        let status = [
            ChannelStatus {
                cmd_applied: 0.2,
                load_torque: -4.5,
                delta: 0.125,
                delta_dot: 1.5,
                delta_ddot: -30.0,
                last_seq: 9,
                flags: Flags(0x22),
                _reserved: 0,
            },
            ChannelStatus {
                delta: f64::from_bits(0x7ff8_dead_beef_0001),
                ..Default::default()
            },
        ];
        let timing = TickTiming {
            wake_latency_ns: 1234,
            tet_ns: 5678,
            overruns: 2,
            stamp_ns: 0,
        };
        w.write_tick(7, 0.007, timing, &inputs, &status).unwrap();
        w.finish().unwrap();

        let stamp = Time::from_nanos(1_700_000_000_123_456_789 + 7_000_000);
        let header = Header {
            stamp,
            frame_id: String::new(),
        };
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let mut want: BTreeMap<String, Vec<u8>> = BTreeMap::new();
        let mut enc = |topic: &str, f: &dyn Fn(&mut Vec<u8>)| {
            let mut b = Vec::new();
            f(&mut b);
            want.insert(format!("/unit/{topic}"), b);
        };
        // The joint-state messages as actemu-msgs fills them for ROS 2.
        enc("joint_states", &|b| {
            let mut m = JointState::default();
            fill_joint_state(&mut m, &header, &names, &status);
            encode_cdr_le(&m, b).unwrap()
        });
        enc("dynamic_joint_states", &|b| {
            let mut m = DynamicJointState::default();
            fill_dynamic_joint_state(&mut m, &header, &names, &status);
            assert_eq!(m.interface_values[0].values[6], 9.0, "last_seq");
            encode_cdr_le(&m, b).unwrap()
        });
        for (topic, get) in [("commands", 0usize), ("load_torque", 1)] {
            enc(topic, &|b| {
                let data = inputs
                    .iter()
                    .map(|i| if get == 0 { i.cmd.value } else { i.load.value })
                    .collect();
                encode_cdr_le(
                    &Float64MultiArray {
                        layout: MultiArrayLayout::default(),
                        data,
                    },
                    b,
                )
                .unwrap()
            });
        }
        enc("timing", &|b| {
            encode_cdr_le(
                &TimingMsg {
                    stamp,
                    tick: 7,
                    wake_latency_ns: 1234,
                    tet_ns: 5678,
                    overruns: 2,
                    dropped_ticks: 0,
                },
                b,
            )
            .unwrap()
        });
        enc("events", &|b| {
            encode_cdr_le(
                &EventMsg {
                    stamp,
                    tick: 7,
                    kind: "overrun".into(),
                    channel: -1,
                    actuator: String::new(),
                    count: 2,
                    detail: "2 new overrun(s), 2 in total".into(),
                    data: String::new(),
                },
                b,
            )
            .unwrap()
        });
        let mut got: BTreeMap<String, Vec<u8>> = BTreeMap::new();
        let mut tick_bytes = Vec::new();
        read_log(&path, |item| {
            if let Item::Message { topic, data, .. } = item {
                if topic == "/unit/actemu/tick" {
                    tick_bytes = data.to_vec();
                } else {
                    assert!(
                        got.insert(topic.to_string(), data.to_vec()).is_none(),
                        "one message per topic"
                    );
                }
            }
            Ok(true)
        })
        .unwrap();
        assert_eq!(got, want);
        let t: TickMsg = actemu_msgs::decode_cdr(&tick_bytes).unwrap();
        assert_eq!(
            t.delta[1].to_bits(),
            0x7ff8_dead_beef_0001,
            "NaN payload survives"
        );
        assert_eq!(
            (t.cmd_seq[0], t.load_stamp_ns[0], t.flags[0]),
            (9, 98, 0x22)
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
