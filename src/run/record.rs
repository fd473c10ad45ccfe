//! SEAM(mcap): the MCAP log of `actemu run`, kept apart from the other
//! transports. The recorder gets its own output ring (decimation 1, sized
//! with `ring_capacity_ticks_for(rate, n, log.buffer_s)`) and the
//! executive's failure log, so every on-demand failure command is logged
//! with the tick it was applied at and replay re-applies it there.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;

use actemu_core::{Executive, FailureLogReceiver, OutputReceiver, failure_log, output_ring};
use actemu_mcap::{LogWriter, RecordSummary, Recorder, RecorderHandle, RigRecord};

use crate::rig::LoadedRig;

/// Capacity of the failure log (applied failure commands waiting for the
/// recorder).
const FAILURE_LOG_CAPACITY: usize = 256;

/// A log to be recorded: the file, the `[log]` settings, the rig record.
#[derive(Debug)]
pub struct McapPlan {
    /// The file.
    pub path: PathBuf,
    cfg: actemu_mcap::LogConfig,
    /// What the log stores about the rig; the run's rig is built from it.
    pub record: RigRecord,
}

impl McapPlan {
    /// The plan for `rig` writing `path`.
    pub fn new(rig: &LoadedRig, path: &Path) -> McapPlan {
        McapPlan {
            path: path.to_path_buf(),
            cfg: rig.log.mcap.clone(),
            record: rig.record(),
        }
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

    /// Real time: starts the recorder thread.
    pub fn spawn(
        &self,
        rx: OutputReceiver,
        fl: FailureLogReceiver,
    ) -> anyhow::Result<Arc<RecorderHandle>> {
        let h = Recorder::spawn(&self.cfg, &self.path, &self.record, rx, Some(fl))
            .with_context(|| format!("creating the log {}", self.path.display()))?;
        Ok(Arc::new(h))
    }

    /// Lockstep: a writer the loop drains itself.
    pub fn writer(&self) -> anyhow::Result<LogWriter> {
        LogWriter::create(&self.path, &self.cfg, &self.record)
            .with_context(|| format!("creating the log {}", self.path.display()))
    }
}

/// Finishes the recorder once every other holder (the monitor) is gone.
pub fn finish(h: Arc<RecorderHandle>) -> anyhow::Result<RecordSummary> {
    let h =
        Arc::try_unwrap(h).map_err(|_| anyhow::anyhow!("the log's recorder is still shared"))?;
    Ok(h.finish()?)
}
