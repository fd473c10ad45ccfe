//! The iceoryx2 port as an in-tick [`TickHook`]: `sample` drains the rig's
//! `command` and `load_torque` services into the tick's input frame,
//! `publish` publishes the tick's state. The port is opened by the hook
//! factory on the real-time thread (iceoryx2 ports are not `Send`); an open
//! failure is sent back to `run` and raises the stop flag, so the loop ends
//! before its first tick and `run` reports the error.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;

use actemu_core::{InputFrame, Sample, TickFrame, TickHook};
use actemu_shm::{Input, PortOpenError, ShmLimits, ShmPort};

/// The port's counters, mirrored by the tick for the summary (relaxed
/// atomics: the tick stores, the main thread reads at the end).
#[derive(Debug, Default)]
pub struct ShmStats {
    /// Command messages accepted.
    pub commands: AtomicU64,
    /// Load-torque messages accepted.
    pub load_torques: AtomicU64,
    /// Messages rejected for a wrong channel count.
    pub rejected_channel_count: AtomicU64,
    /// Messages rejected for a mask bit beyond the channel count.
    pub rejected_mask: AtomicU64,
    /// `receive()` errors.
    pub receive_errors: AtomicU64,
    /// States published.
    pub states_published: AtomicU64,
    /// States that could not be published.
    pub state_publish_failures: AtomicU64,
}

struct ShmHook {
    port: ShmPort,
    stats: Arc<ShmStats>,
}

impl TickHook for ShmHook {
    fn sample(&mut self, _tick: u64, inputs: &mut InputFrame) {
        // The sender's sequence number and CLOCK_MONOTONIC stamp go in as
        // they are: the frame merges by freshest stamp, the status echoes seq.
        self.port.poll(|input| match input {
            Input::Command {
                channel,
                value,
                seq,
                t_ns,
            } => {
                inputs.offer_cmd(
                    channel,
                    Sample {
                        value,
                        seq,
                        stamp_ns: t_ns,
                    },
                );
            }
            Input::LoadTorque {
                channel,
                value,
                seq,
                t_ns,
            } => {
                inputs.offer_load(
                    channel,
                    Sample {
                        value,
                        seq,
                        stamp_ns: t_ns,
                    },
                );
            }
        });
    }

    fn publish(&mut self, frame: &TickFrame<'_>) {
        // A failure is counted by the port; the next tick tries again.
        let _ = self.port.publish_state(frame.tick, frame.t_s, frame.status);
        let c = self.port.counters();
        let s = &self.stats;
        s.commands.store(c.commands, Ordering::Relaxed);
        s.load_torques.store(c.load_torques, Ordering::Relaxed);
        s.rejected_channel_count
            .store(c.rejected_channel_count, Ordering::Relaxed);
        s.rejected_mask.store(c.rejected_mask, Ordering::Relaxed);
        s.receive_errors.store(c.receive_errors, Ordering::Relaxed);
        s.states_published
            .store(c.states_published, Ordering::Relaxed);
        s.state_publish_failures
            .store(c.state_publish_failures, Ordering::Relaxed);
    }
}

/// Stands in for the port when it could not be opened (the loop stops
/// before its first tick).
struct Failed;
impl TickHook for Failed {}

/// The hook factory for rig `rig` of `n` channels: opens the port on the
/// thread that runs the loop; on failure sends the error on `errors` and
/// raises `stop`.
pub fn factory(
    rig: String,
    n: usize,
    limits: ShmLimits,
    stats: Arc<ShmStats>,
    errors: mpsc::Sender<PortOpenError>,
    stop: Arc<AtomicBool>,
) -> impl FnOnce() -> Box<dyn TickHook> + Send + 'static {
    move || match ShmPort::open_or_create(&rig, n, &limits) {
        Ok(port) => Box::new(ShmHook { port, stats }),
        Err(e) => {
            let _ = errors.send(e);
            stop.store(true, Ordering::SeqCst);
            Box::new(Failed)
        }
    }
}
