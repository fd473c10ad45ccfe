//! The recorder thread: polls the core's wait-free output ring (the tick
//! never waits on it, never wakes it) and writes every tick to MCAP.

use crate::config::LogConfig;
use crate::writer::{
    LogWriter, RecordError, RecordOpenError, RecordSummary, RecorderStats, SharedStats,
};
use actemu_core::RigDescription;
use actemu_core::{FailureLogReceiver, OutputReceiver};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Size in bytes of one record of the core's output ring (a tick header or
/// one channel), for memory estimates: [`actemu_core::OUTPUT_RECORD_BYTES`].
pub const RING_RECORD_BYTES: usize = actemu_core::OUTPUT_RECORD_BYTES;

/// The output-ring capacity, in ticks, that lets the recorder stall for
/// `buffer_s` seconds at `rate_hz` without a drop: `ceil(rate·buffer_s)`,
/// at least 1024 ticks, then clamped by the rule every output ring follows,
/// [`actemu_core::output_ring_capacity`] (at most
/// [`actemu_core::OUTPUT_RING_MAX_BYTES`], 64 MiB, per ring).
pub fn ring_capacity_ticks_for(rate_hz: f64, n_channels: usize, buffer_s: f64) -> usize {
    let want = (rate_hz.max(1.0) * buffer_s.max(0.0)).ceil() as usize;
    actemu_core::output_ring_capacity(want.max(1024), n_channels)
}

/// [`ring_capacity_ticks_for`] with the default buffer of 1 s: at 1 kHz and
/// 8 channels 1000 → 1024 ticks (≈ 1.1 MB); at 10 kHz and 64 channels the
/// memory cap gives 8 603 ticks (64 MiB, 0.86 s). A 0.5 s ring dropped
/// ticks on a 2-core machine shared with parallel builds (the recorder
/// thread starved), see `benches/record.rs`.
pub fn ring_capacity_ticks(rate_hz: f64, n_channels: usize) -> usize {
    ring_capacity_ticks_for(rate_hz, n_channels, LogConfig::default().buffer_s)
}

/// A note from outside the tick (a port's rejected input, a CLI action),
/// written as an event at the tick last written when it is received.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Note {
    /// Event kind (e.g. `"rejected_input"`).
    pub kind: String,
    /// Channel index, `None` for the whole rig.
    pub channel: Option<usize>,
    /// A count.
    pub count: u64,
    /// Human-readable text.
    pub detail: String,
    /// Machine-readable JSON (may be empty).
    pub data: String,
}

/// Starts recorders.
#[derive(Debug)]
pub struct Recorder;

impl Recorder {
    /// Creates the log at `path` (metadata written at once) and starts the
    /// `actemu-mcap` thread draining `outputs` (and, if given, the
    /// executive's failure log) every `poll` period.
    ///
    /// `outputs` must come from an [`output_ring`](actemu_core::output_ring)
    /// with decimation 1 (the log decimates its ROS topics itself; replay
    /// needs every tick) sized with [`ring_capacity_ticks`].
    pub fn spawn(
        cfg: &LogConfig,
        path: &Path,
        rig: &RigDescription,
        outputs: OutputReceiver,
        failures: Option<FailureLogReceiver>,
    ) -> Result<RecorderHandle, RecordOpenError> {
        Recorder::spawn_with_events(cfg, path, rig, outputs, failures, None)
    }

    /// [`Recorder::spawn`], the writer also taking events from `events`
    /// ([`LogWriter::set_event_source`]: a scenario's actions, each before
    /// its tick).
    pub fn spawn_with_events(
        cfg: &LogConfig,
        path: &Path,
        rig: &RigDescription,
        outputs: OutputReceiver,
        failures: Option<FailureLogReceiver>,
        events: Option<Box<dyn crate::EventSource>>,
    ) -> Result<RecorderHandle, RecordOpenError> {
        let mut writer = LogWriter::create(path, cfg, rig)?;
        writer.fall_back_on_backlog(outputs.capacity_ticks());
        if let Some(e) = events {
            writer.set_event_source(e);
        }
        let shared = writer.shared();
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, notes) = mpsc::channel::<Note>();
        // Poll at a quarter of the buffer, at most every 2 ms: the ring
        // never gets near full, and the thread sleeps most of the time.
        let poll = Duration::from_secs_f64((cfg.buffer_s / 4.0).min(0.002));
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name("actemu-mcap".into())
            .spawn(move || run(writer, outputs, failures, notes, stop2, poll))
            .map_err(RecordOpenError::Spawn)?;
        Ok(RecorderHandle {
            path: path.to_path_buf(),
            shared,
            stop,
            notes: tx,
            thread: Some(thread),
        })
    }
}

fn run(
    mut w: LogWriter,
    mut rx: OutputReceiver,
    mut failures: Option<FailureLogReceiver>,
    notes: mpsc::Receiver<Note>,
    stop: Arc<AtomicBool>,
    poll: Duration,
) -> Result<RecordSummary, RecordError> {
    let cpu0 = thread_cpu_ns();
    loop {
        // Read the flag before draining: whatever was pushed before it was
        // raised is drained below. Only `finish` (or drop) raises it, not the
        // end of the executive: notes sent between the two (the ports' final
        // reports) must still be written.
        let stopping = stop.load(Ordering::Acquire);
        w.drain(&mut rx, failures.as_mut())?;
        while let Ok(n) = notes.try_recv() {
            let tick = w.stats().last_tick;
            w.write_event(tick, &n.kind, n.channel, n.count, &n.detail, &n.data)?;
        }
        if stopping {
            break;
        }
        std::thread::sleep(poll);
    }
    if let Some(f) = failures.as_mut() {
        while let Some(a) = f.pop() {
            w.write_failure(a);
        }
    }
    // Drops after the last tick written are counted too.
    let last = w.stats().last_tick;
    w.note_dropped(last, rx.dropped_ticks())?;
    w.finish_with_cpu(thread_cpu_ns().saturating_sub(cpu0))
}

/// CPU time of the calling thread, ns (CLOCK_THREAD_CPUTIME_ID).
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if r != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A running recorder.
#[derive(Debug)]
pub struct RecorderHandle {
    path: PathBuf,
    shared: Arc<SharedStats>,
    stop: Arc<AtomicBool>,
    notes: mpsc::Sender<Note>,
    thread: Option<JoinHandle<Result<RecordSummary, RecordError>>>,
}

impl RecorderHandle {
    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }
    /// Live counters (ticks written, drops, events) for the status line.
    pub fn stats(&self) -> RecorderStats {
        self.shared.snapshot()
    }
    /// Queues a note to be written as an event (non-blocking; dropped if the
    /// recorder has ended).
    pub fn note(&self, note: Note) {
        let _ = self.notes.send(note);
    }
    /// A sender for notes, for other threads.
    pub fn note_sender(&self) -> mpsc::Sender<Note> {
        self.notes.clone()
    }
    /// Drains what the ring holds, finishes the log and joins the thread.
    /// Call it after the executive has stopped (its ring is then abandoned
    /// and nothing is lost); called earlier, ticks pushed afterwards are not
    /// recorded.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) | None => Err(RecordError::Panicked),
        }
    }
}

impl Drop for RecorderHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
