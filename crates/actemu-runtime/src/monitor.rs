//! What `actemu run` watches off the real-time thread: a tally of every
//! tick (commands, stale channels, timing) for the once-a-second status line
//! and the summary, and the CSV log. In real time it drains its own output
//! ring on its own thread; in lockstep the loop feeds it directly.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::time::{Duration, Instant};

use actemu_core::{
    ChannelInput, ChannelStatus, Flags, Histogram, OutputReceiver, TickBuf, TickTiming,
};

/// Running counts over a run, and the timing of the current status interval.
#[derive(Debug)]
pub struct Tally {
    last_cmd_seq: Vec<u64>,
    names: Vec<String>,
    /// Per channel: was [`Flags::PLANT_FAULT`] raised at the last tick.
    plant_fault: Vec<bool>,
    /// Times a channel's plant guard started holding its output (rising
    /// edges of [`Flags::PLANT_FAULT`], each logged as a warning).
    pub plant_faults: u64,
    /// Fresh commands seen (one per channel per new sequence number).
    pub commands: u64,
    /// Channels flagged stale at the last tick.
    pub stale: usize,
    /// Ticks seen.
    pub ticks: u64,
    /// Overruns so far (as the tick reported it).
    pub overruns: u64,
    wake: Histogram,
    tet: Histogram,
}

impl Tally {
    /// A tally for `n` channels (named by index in warnings).
    pub fn new(n: usize) -> Tally {
        Tally::named((0..n).map(|i| format!("channel {i}")).collect())
    }

    /// A tally for the channels `names`, in channel order.
    pub fn named(names: Vec<String>) -> Tally {
        let n = names.len();
        Tally {
            last_cmd_seq: vec![0; n],
            names,
            plant_fault: vec![false; n],
            plant_faults: 0,
            commands: 0,
            stale: 0,
            ticks: 0,
            overruns: 0,
            wake: Histogram::new(),
            tet: Histogram::new(),
        }
    }

    /// Counts one tick.
    pub fn observe(
        &mut self,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
        timing: TickTiming,
    ) {
        for (last, i) in self.last_cmd_seq.iter_mut().zip(inputs) {
            if i.cmd.seq != *last {
                *last = i.cmd.seq;
                self.commands += 1;
            }
        }
        self.stale = status
            .iter()
            .filter(|s| s.flags.contains(Flags::STALE))
            .count();
        for (i, (was, s)) in self.plant_fault.iter_mut().zip(status).enumerate() {
            let is = s.flags.contains(Flags::PLANT_FAULT);
            if is && !*was {
                self.plant_faults += 1;
                // Off the real-time thread: the tick only raises the flag.
                // The run's event layer records this in the MCAP log too.
                tracing::warn!(
                    target: "actemu_runtime",
                    "{}: plant output not finite or out of bound at tick {}: holding delta {} rad (flag PLANT_FAULT)",
                    self.names.get(i).map_or("?", String::as_str),
                    self.ticks,
                    s.delta
                );
            }
            *was = is;
        }
        self.ticks += 1;
        self.overruns = timing.overruns;
        self.wake.record(timing.wake_latency_ns.max(0) as u64);
        self.tet.record(timing.tet_ns);
    }

    /// The status line of the interval since the last call (then restarts
    /// the interval's histograms).
    pub fn status_line(&mut self, elapsed: Duration) -> String {
        let line = format!(
            "[{:7.1} s] ticks {}  overruns {}  wake p99 {}  TET p99 {}  cmds {}  stale {}/{}",
            elapsed.as_secs_f64(),
            self.ticks,
            self.overruns,
            us(self.wake.quantile(0.99)),
            us(self.tet.quantile(0.99)),
            self.commands,
            self.stale,
            self.last_cmd_seq.len(),
        );
        self.wake.clear();
        self.tet.clear();
        line
    }
}

/// Nanoseconds as `12.3 us`.
pub fn us(ns: u64) -> String {
    format!("{:.1} us", ns as f64 / 1e3)
}

/// The CSV log of a run.
#[derive(Debug)]
pub struct CsvLog {
    w: BufWriter<File>,
    line: String,
    /// Rows written.
    pub rows: u64,
    /// The first write error, if any (the run goes on, the log stops).
    pub error: Option<String>,
}

impl CsvLog {
    /// Creates the file ([`actemu_core::create_output_file`]: a new file
    /// unless `overwrite`, never through a symlink) and writes the header.
    pub fn create(
        path: &std::path::Path,
        names: &[String],
        overwrite: bool,
    ) -> std::io::Result<CsvLog> {
        let mut w = BufWriter::new(actemu_core::create_output_file(path, overwrite)?);
        writeln!(w, "{}", actemu_core::csv_header(names))?;
        Ok(CsvLog {
            w,
            line: String::new(),
            rows: 0,
            error: None,
        })
    }

    /// Writes one tick.
    pub fn row(&mut self, tick: u64, dt_s: f64, status: &[ChannelStatus]) {
        if self.error.is_some() {
            return;
        }
        actemu_core::csv_row(&mut self.line, tick, tick as f64 * dt_s, status);
        match writeln!(self.w, "{}", self.line) {
            Ok(()) => self.rows += 1,
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Flushes the file.
    pub fn finish(&mut self) {
        if let Err(e) = self.w.flush()
            && self.error.is_none()
        {
            self.error = Some(e.to_string());
        }
    }
}

/// What the monitor thread hands back when the run is over.
#[derive(Debug)]
pub struct MonitorReport {
    /// The tally of every tick received.
    pub tally: Tally,
    /// The log, finished.
    pub log: Option<CsvLog>,
    /// Ticks the real-time side dropped because this ring was full.
    pub dropped_ticks: u64,
}

/// Extra text for the status line (e.g. the MCAP recorder's ticks and
/// drops), asked for once a second.
pub type StatusExtra = Box<dyn Fn() -> String + Send>;

/// Drains `rx` until the real-time side is gone: tallies and logs every
/// tick and prints a status line on stderr once a second (unless `quiet`),
/// followed by what `extra` says (the transports' and the recorder's
/// counters), if anything.
pub fn spawn(
    mut rx: OutputReceiver,
    names: Vec<String>,
    dt_s: f64,
    mut log: Option<CsvLog>,
    quiet: bool,
    extra: StatusExtra,
) -> std::thread::JoinHandle<MonitorReport> {
    std::thread::Builder::new()
        .name("actemu-monitor".into())
        .spawn(move || {
            let start = Instant::now();
            let mut next_status = Duration::from_secs(1);
            let n = names.len();
            let mut tally = Tally::named(names);
            let mut buf = TickBuf::new(n);
            loop {
                // Read "abandoned" before draining, so nothing pushed before
                // the end is left behind.
                let abandoned = rx.is_abandoned();
                while rx.pop_tick(&mut buf) {
                    tally.observe(buf.inputs(), buf.status(), buf.timing());
                    if let Some(l) = &mut log {
                        l.row(buf.tick(), dt_s, buf.status());
                    }
                }
                let elapsed = start.elapsed();
                if !quiet && elapsed >= next_status {
                    let x = extra();
                    if x.is_empty() {
                        eprintln!("{}", tally.status_line(elapsed));
                    } else {
                        eprintln!("{}  {x}", tally.status_line(elapsed));
                    }
                    next_status += Duration::from_secs(1);
                }
                if abandoned {
                    // The status closure may hold the recorder: release it
                    // before the runner finishes the log.
                    drop(extra);
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            if let Some(l) = &mut log {
                l.finish();
            }
            MonitorReport {
                tally,
                log,
                dropped_ticks: rx.dropped_ticks(),
            }
        })
        .expect("spawning the monitor thread")
}

impl actemu_core::TickSink for Tally {
    fn tick(
        &mut self,
        _k: u64,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), actemu_core::SinkError> {
        self.observe(inputs, status, TickTiming::default());
        Ok(())
    }
}
