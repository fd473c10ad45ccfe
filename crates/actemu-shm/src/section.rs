//! The iceoryx2 port as an [`actemu_core::Port`]: the `[shm]` section of a
//! rig file, and the in-tick [`TickHook`] that drains the rig's `command`
//! and `load_torque` services into the tick's input frame and publishes its
//! state.
//!
//! iceoryx2 ports are not `Send`, so the port is opened by the hook factory
//! on the real-time thread. An open failure is sent back and raises the
//! run's stop flag: the loop ends before its first tick and
//! [`Port::open_error`] says why.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;

use actemu_core::{
    CheckReport, Counter, Health, InputFrame, Port, PortConfig, PortContext, PortOpenError,
    PortReport, PortSpec, RigInfo, Sample, SectionError, TickFrame, TickHook,
};

use crate::ctl::{CtlServer, ctl_service_name};
use crate::port::{Input, ShmPort};
use crate::{LogLevel, MAX_CHANNELS, ShmLimits, cleanup_dead_nodes, set_iceoryx2_log_level};

/// `[shm]` as written: on/off and the service limits (`None` = the
/// [`ShmLimits::default`] value). Without the section the port opens with
/// the defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShmSection {
    /// Open the iceoryx2 port (default true).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Publishers allowed on `command`.
    pub max_command_publishers: Option<usize>,
    /// Publishers allowed on `load_torque`.
    pub max_load_torque_publishers: Option<usize>,
    /// Subscribers allowed on `state`.
    pub max_state_subscribers: Option<usize>,
    /// Nodes allowed per service.
    pub max_nodes: Option<usize>,
    /// Queue depth per publisher of the emulator's input subscribers.
    pub input_buffer_size: Option<usize>,
    /// Queue depth of each client's `state` subscriber.
    pub state_buffer_size: Option<usize>,
    /// States kept for a late-joining subscriber.
    pub state_history_size: Option<usize>,
}

fn yes() -> bool {
    true
}

impl ShmSection {
    /// The limits this section asks for.
    pub fn limits(&self) -> ShmLimits {
        let d = ShmLimits::default();
        ShmLimits {
            max_command_publishers: self
                .max_command_publishers
                .unwrap_or(d.max_command_publishers),
            max_load_torque_publishers: self
                .max_load_torque_publishers
                .unwrap_or(d.max_load_torque_publishers),
            max_state_subscribers: self
                .max_state_subscribers
                .unwrap_or(d.max_state_subscribers),
            max_nodes: self.max_nodes.unwrap_or(d.max_nodes),
            input_buffer_size: self.input_buffer_size.unwrap_or(d.input_buffer_size),
            state_buffer_size: self.state_buffer_size.unwrap_or(d.state_buffer_size),
            state_history_size: self.state_history_size.unwrap_or(d.state_history_size),
        }
    }
}

impl PortConfig for ShmSection {
    const SECTION: &'static str = "shm";

    /// Without `[shm]` the port opens with the default limits, if the rig
    /// fits the payload ([`MAX_CHANNELS`] channels).
    fn absent(rig: &RigInfo) -> Option<Box<dyn PortSpec>> {
        (rig.n_channels() <= MAX_CHANNELS).then(|| {
            Box::new(ShmSpec {
                limits: ShmLimits::default(),
            }) as Box<dyn PortSpec>
        })
    }

    fn resolve(self, rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError> {
        if self.enabled && rig.n_channels() > MAX_CHANNELS {
            return Err(SectionError::new(
                "enabled",
                format!(
                    "the iceoryx2 payload holds at most {MAX_CHANNELS} channels and this rig has {}; set enabled = false or split the rig",
                    rig.n_channels()
                ),
            ));
        }
        let limits = self.limits();
        if let Err((field, value)) = limits.validate() {
            return Err(if field == "state_history_size" {
                SectionError::new(
                    field,
                    format!(
                        "must be <= state_buffer_size ({}), got {value}",
                        limits.state_buffer_size
                    ),
                )
            } else {
                SectionError::new(field, format!("must be >= 1 (got {value})"))
            });
        }
        check_upper_bounds(&limits)?;
        Ok(self
            .enabled
            .then(|| Box::new(ShmSpec { limits }) as Box<dyn PortSpec>))
    }
}

/// Most publishers, subscribers and nodes per service, and the deepest
/// queue, a rig file may ask for. iceoryx2 sizes its shared memory by
/// them when the service is created at `run`: beyond these it filled
/// `/dev/shm` or never started, after `check` had said ok.
pub const MAX_PORTS: usize = 64;
/// Most nodes per service.
pub const MAX_NODES: usize = 256;
/// Deepest queue or history.
pub const MAX_BUFFER: usize = 4096;
/// Most shared memory the `state` service's samples may take, bytes
/// (subscribers × (buffer + history) × one state sample): 512 MiB.
pub const MAX_STATE_BYTES: usize = 512 << 20;

/// The upper bounds of the limits, checked where the section is read so
/// that `actemu check` refuses what `run` could not open.
fn check_upper_bounds(l: &ShmLimits) -> Result<(), SectionError> {
    for (field, value, max) in [
        (
            "max_command_publishers",
            l.max_command_publishers,
            MAX_PORTS,
        ),
        (
            "max_load_torque_publishers",
            l.max_load_torque_publishers,
            MAX_PORTS,
        ),
        ("max_state_subscribers", l.max_state_subscribers, MAX_PORTS),
        ("max_nodes", l.max_nodes, MAX_NODES),
        ("input_buffer_size", l.input_buffer_size, MAX_BUFFER),
        ("state_buffer_size", l.state_buffer_size, MAX_BUFFER),
        ("state_history_size", l.state_history_size, MAX_BUFFER),
    ] {
        if value > max {
            return Err(SectionError::new(
                field,
                format!("must be <= {max} (got {value})"),
            ));
        }
    }
    let state_bytes = l.max_state_subscribers
        * (l.state_buffer_size + l.state_history_size)
        * core::mem::size_of::<crate::State>();
    if state_bytes > MAX_STATE_BYTES {
        return Err(SectionError::new(
            "state_buffer_size",
            format!(
                "max_state_subscribers × (state_buffer_size + state_history_size) state samples take {} MiB of shared memory, at most {} MiB are allowed",
                state_bytes >> 20,
                MAX_STATE_BYTES >> 20
            ),
        ));
    }
    Ok(())
}

/// The iceoryx2 port of a rig, validated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShmSpec {
    /// The service limits.
    pub limits: ShmLimits,
}

impl PortSpec for ShmSpec {
    fn section(&self) -> &'static str {
        ShmSection::SECTION
    }

    fn check(&self, rig: &RigInfo) -> CheckReport {
        CheckReport {
            lines: vec![format!(
                "shm: iceoryx2 services actemu/{0}/{{command,load_torque,state}}, control service actemu/{0}/ctl",
                rig.name
            )],
            ..Default::default()
        }
    }

    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError> {
        set_iceoryx2_log_level(LogLevel::Error);
        // Resources of killed emulators and clients, removed here, off the
        // real-time thread (opening the port does it too).
        if let Ok(r) = cleanup_dead_nodes()
            && r.removed > 0
        {
            ctx.banner(format!(
                "iceoryx2: removed the resources of {} dead node(s)",
                r.removed
            ));
        }
        let rig = ctx.rig().clone();
        let stats = Arc::new(ShmStats::default());
        let (tx, errors) = mpsc::channel();
        let (name, n, limits, st, stop) = (
            rig.name.clone(),
            rig.n_channels(),
            self.limits,
            stats.clone(),
            ctx.stop_flag(),
        );
        ctx.in_tick(move || -> Box<dyn TickHook> {
            match ShmPort::open_or_create(&name, n, &limits) {
                Ok(port) => Box::new(ShmHook { port, stats: st }),
                Err(e) => {
                    let _ = tx.send(e);
                    stop.store(true, Ordering::SeqCst);
                    Box::new(Failed)
                }
            }
        });
        ctx.banner(format!(
            "iceoryx2: services actemu/{0}/command, actemu/{0}/load_torque, actemu/{0}/state ({1} channels: {2})",
            rig.name,
            rig.n_channels(),
            rig.actuators.join(", ")
        ));
        // The control service, on a thread of its own.
        let (failures, acks) = ctx.failure_queue_acked(CTL_QUEUE);
        let shutdown = Arc::new(AtomicBool::new(false));
        let ctl = CtlServer {
            rig: rig.name.clone(),
            actuators: rig.actuators.clone(),
            channels: rig.channels.clone(),
            dt_s: rig.dt_s,
            failures,
            acks,
            ticks: ctx.output_ring(CTL_RING_TICKS, 1),
            stop: ctx.stop_requester("actemu ctl stop"),
            shutdown: shutdown.clone(),
        }
        .spawn()?;
        ctx.banner(format!(
            "iceoryx2: control service {} (actemu ctl {} status|fail|limits|stop)",
            ctl_service_name(&rig.name),
            rig.name
        ));
        Ok(Box::new(ShmRunning {
            stats,
            errors,
            ctl: Some((shutdown, ctl)),
        }))
    }
}

/// The port's counters, mirrored by the tick (relaxed atomics: the tick
/// stores, other threads read).
#[derive(Debug, Default)]
struct ShmStats {
    commands: AtomicU64,
    load_torques: AtomicU64,
    rejected_channel_count: AtomicU64,
    rejected_mask: AtomicU64,
    receive_errors: AtomicU64,
    states_published: AtomicU64,
    state_publish_failures: AtomicU64,
}

/// The running port, seen from outside the real-time thread.
struct ShmRunning {
    stats: Arc<ShmStats>,
    errors: mpsc::Receiver<crate::PortOpenError>,
    /// The control thread's shutdown flag and handle.
    ctl: Option<(Arc<AtomicBool>, std::thread::JoinHandle<()>)>,
}

/// Failure commands the control service may have in flight (one request
/// for every channel of a full rig).
const CTL_QUEUE: usize = crate::MAX_CHANNELS;
/// Ticks the control service's ring holds (it drains every 2 ms; a full
/// ring only makes `status` older, and is counted).
const CTL_RING_TICKS: usize = 256;

impl Port for ShmRunning {
    fn report(&self) -> PortReport {
        let s = &self.stats;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let c = |name, a: &AtomicU64| Counter {
            name,
            value: get(a),
        };
        let counters = vec![
            c("commands", &s.commands),
            c("load_torques", &s.load_torques),
            c("rejected_channel_count", &s.rejected_channel_count),
            c("rejected_mask", &s.rejected_mask),
            c("receive_errors", &s.receive_errors),
            c("states_published", &s.states_published),
            c("state_publish_failures", &s.state_publish_failures),
        ];
        let rejected = get(&s.rejected_channel_count) + get(&s.rejected_mask);
        PortReport {
            port: ShmSection::SECTION,
            health: if rejected + get(&s.receive_errors) + get(&s.state_publish_failures) > 0 {
                Health::Warn
            } else {
                Health::Ok
            },
            status: String::new(),
            summary: format!(
                "iceoryx2: {} command and {} load-torque messages accepted, {} rejected (wrong channel count {}, mask {}), {} receive errors; {} states published, {} failed",
                get(&s.commands),
                get(&s.load_torques),
                rejected,
                get(&s.rejected_channel_count),
                get(&s.rejected_mask),
                get(&s.receive_errors),
                get(&s.states_published),
                get(&s.state_publish_failures),
            ),
            counters,
        }
    }

    fn shutdown(&mut self) {
        if let Some((flag, handle)) = self.ctl.take() {
            flag.store(true, Ordering::Relaxed);
            let _ = handle.join();
        }
    }

    fn open_error(&mut self) -> Option<String> {
        self.errors
            .try_recv()
            .ok()
            .map(|e| format!("iceoryx2 port: {e}"))
    }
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
