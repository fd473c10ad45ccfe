//! The transports of a run, attached to the executive through the core's
//! hand-off types only (TRANSPORT-CONTRACT.md): polled in-tick ports as
//! [`TickHook`](actemu_core::TickHook)s built by a factory on the real-time
//! thread (`Executive::hook`), asynchronous ports with an `InputWriter` from
//! the rig's [`InputBus`] and an `OutputReceiver` from `output_ring`.
//!
//! This build has the iceoryx2 port (feature `shm`, on by default), the
//! ROS 2 port (feature `ros2`, on by default: `[ros2]` in the rig file) and
//! the SocketCAN port (feature `can`, on by default: `[can]`), the last two
//! spawned on the run's one tokio runtime, [`super::runtime`]. The MCAP
//! recorder is attached by `src/run/record.rs`, not here.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use actemu_core::{Executive, InputBus};

use crate::rig::LoadedRig;

/// The attached transports: what to say at start and at the end.
#[derive(Debug, Default)]
pub struct Transports {
    /// One line per transport for the start-up banner.
    pub banner: Vec<String>,
    #[cfg(feature = "shm")]
    shm: Option<ShmAttached>,
    #[cfg(feature = "ros2")]
    ros2: Ros2Attached,
    #[cfg(feature = "can")]
    can: CanAttached,
    /// The run's tokio runtime for the asynchronous ports (none started
    /// unless one is enabled).
    #[cfg(any(feature = "ros2", feature = "can"))]
    runtime: super::runtime::AsyncRuntime,
}

// ---- can (feature `can`) -------------------------------------------------------

/// The CAN port of a run: the handle (shared with the status line), the
/// error that kept it from starting, the counters after shutdown.
#[cfg(feature = "can")]
#[derive(Debug, Default)]
struct CanAttached {
    port: Option<Arc<std::sync::Mutex<Option<actemu_can::CanPortHandle>>>>,
    error: Option<String>,
    last: Option<actemu_can::CanStats>,
}

/// Ticks of output ring for the CAN port: it polls the ring
/// `tx_polls_per_tick` times a tick; 250 ms (≥ 64 ticks) lets its thread be
/// descheduled on a loaded 2-core machine without a loss. A full ring drops
/// whole ticks and counts them (the summary's `dropped ticks`).
#[cfg(feature = "can")]
fn can_ring_ticks(rate_hz: f64) -> usize {
    ((0.25 * rate_hz).ceil() as usize).max(64)
}

#[cfg(feature = "can")]
fn attach_can(
    mut exec: Executive,
    bus: &mut InputBus,
    rig: &LoadedRig,
    t: &mut Transports,
) -> Executive {
    let Some(cfg) = &rig.can else {
        return exec;
    };
    let handle = match t.runtime.get_or_start() {
        Ok(h) => h,
        Err(e) => {
            t.can.error = Some(format!("can port: cannot start the tokio runtime: {e}"));
            return exec;
        }
    };
    let names = rig.names();
    let (sink, rx) = actemu_core::output_ring(
        can_ring_ticks(rig.rate_hz),
        names.len(),
        cfg.state_every_n_ticks,
    );
    match actemu_can::spawn(&handle, cfg, &names, rig.dt_s, bus.writer(), rx) {
        Ok(port) => {
            let n = names.len() as u32;
            let ids = |base: u32, count: u32| format!("{base:#x}..={:#x}", base + count - 1);
            t.banner.push(format!(
                "can: {} ({}): commands {}, load torques {}, states {} every {} tick{} (`actemu can dbc {}` for the DBC)",
                cfg.interface,
                match cfg.mode {
                    actemu_can::CanMode::Classic => "classic CAN",
                    actemu_can::CanMode::Fd => "CAN FD",
                },
                ids(cfg.command_base_id, n),
                ids(cfg.load_base_id, n),
                ids(cfg.state_base_id, cfg.n_state_frames(names.len()) as u32),
                cfg.state_every_n_ticks,
                if cfg.state_every_n_ticks == 1 { "" } else { "s" },
                rig.path.display(),
            ));
            t.can.port = Some(Arc::new(std::sync::Mutex::new(Some(port))));
            exec = exec.output(sink);
        }
        Err(e) => t.can.error = Some(format!("can port: {e}")),
    }
    exec
}

#[cfg(feature = "can")]
fn can_status(s: &actemu_can::CanStats) -> String {
    format!(
        "can rx {} rejected {} tx {} nobufs {}{}",
        s.frames_rx,
        s.rejected(),
        s.frames_tx,
        s.tx_nobufs,
        if s.iface_up {
            String::new()
        } else {
            "  IFACE DOWN".into()
        }
    )
}

#[cfg(feature = "can")]
fn can_summary(s: &actemu_can::CanStats) -> String {
    let sum = |f: fn(&actemu_can::ActuatorStats) -> u64| s.actuators.iter().map(f).sum::<u64>();
    format!(
        "can: {} frames received ({} commands, {} load torques, {} unknown ids ignored), {} rejected (dlc {}, counter {}, out of range {}, invalid {}), {} receive errors; {} frames sent ({} ticks), {} dropped on a full tx queue (ENOBUFS), {} send errors, interface down {} time{}{}, {} ticks dropped by a full ring",
        s.frames_rx,
        sum(|a| a.commands),
        sum(|a| a.loads),
        s.ignored,
        s.rejected(),
        sum(|a| a.rejected.dlc),
        sum(|a| a.rejected.counter),
        sum(|a| a.rejected.out_of_range),
        sum(|a| a.rejected.invalid),
        s.rx_errors,
        s.frames_tx,
        s.ticks_published,
        s.tx_nobufs,
        s.tx_errors,
        s.iface_down,
        if s.iface_down == 1 { "" } else { "s" },
        if s.iface_up { "" } else { " (DOWN at the end)" },
        s.dropped_ticks,
    )
}

// ---- end can -----------------------------------------------------------------

// ---- ros2 (feature `ros2`) -------------------------------------------------

/// The ROS 2 port of a run: the handle (shared with the status line), the
/// error that kept it from starting, the counters after shutdown.
#[cfg(feature = "ros2")]
#[derive(Debug, Default)]
struct Ros2Attached {
    port: Option<Arc<std::sync::Mutex<Option<actemu_ros2::PortHandle>>>>,
    error: Option<String>,
    last: Option<actemu_ros2::PortStats>,
}

/// Ticks of output ring for the ROS 2 port: the port drains it every
/// `max(dt · state_decimation, 1 ms)` and needs ≥ 50 ms (actemu-ros2 docs);
/// 250 ms (and ≥ 64 ticks) so that its task, descheduled on a loaded machine,
/// still loses nothing. A full ring drops whole ticks and counts them
/// (`ros2 ... ticks dropped` in the summary), the real-time thread never waits.
#[cfg(feature = "ros2")]
fn ros2_ring_ticks(rate_hz: f64) -> usize {
    ((0.25 * rate_hz).ceil() as usize).max(64)
}

#[cfg(feature = "ros2")]
fn attach_ros2(
    mut exec: Executive,
    bus: &mut InputBus,
    rig: &LoadedRig,
    lockstep: bool,
    t: &mut Transports,
) -> Executive {
    let Some(cfg) = &rig.ros2 else {
        return exec;
    };
    let handle = match t.runtime.get_or_start() {
        Ok(h) => h,
        Err(e) => {
            t.ros2.error = Some(format!("ros2 port: cannot start the tokio runtime: {e}"));
            return exec;
        }
    };
    let names = rig.names();
    let (sink, rx) = actemu_core::output_ring(ros2_ring_ticks(rig.rate_hz), names.len(), 1);
    let (ftx, frx) = actemu_core::failure_queue(64);
    // The network-safety guard inside `spawn` refuses before any DDS entity
    // exists unless this is a private loopback-only network namespace.
    match actemu_ros2::spawn(
        &handle,
        cfg,
        &names,
        rig.dt_s,
        bus.writer(),
        rx,
        actemu_ros2::SpawnOptions {
            failures: Some(ftx),
            publish_clock: lockstep,
        },
    ) {
        Ok(port) => {
            let p = port.topic_prefix().to_string();
            t.banner.push(format!(
                "ros2: header stamps are {} ns + model time ({})",
                port.stamp_epoch_ns(),
                if lockstep {
                    "model time, as on /clock"
                } else {
                    "the wall clock at start"
                }
            ));
            t.banner.insert(t.banner.len() - 1, format!(
                "ros2: node {p} on DDS domain {}: subscribes {p}/commands, {p}/commands_named, {p}/load_torque, {p}/set_failure; publishes {p}/joint_states, {p}/dynamic_joint_states (every {} tick{}), /diagnostics{}",
                cfg.domain_id,
                cfg.state_decimation,
                if cfg.state_decimation == 1 { "" } else { "s" },
                if lockstep { ", /clock (model time)" } else { "" },
            ));
            t.ros2.port = Some(Arc::new(std::sync::Mutex::new(Some(port))));
            exec = exec.output(sink).failures(frx);
        }
        Err(e) => t.ros2.error = Some(format!("ros2 port: {e}")),
    }
    exec
}

#[cfg(feature = "ros2")]
fn ros2_status(s: &actemu_ros2::PortStats) -> String {
    format!(
        "ros2 cmds {} rejected {}",
        s.commands + s.commands_named,
        s.rejected_length + s.rejected_name + s.read_errors
    )
}

#[cfg(feature = "ros2")]
fn ros2_summary(s: &actemu_ros2::PortStats) -> String {
    format!(
        "ros2: {} command, {} named-command and {} load-torque messages accepted, {} rejected (wrong length {}, unknown or repeated name {}, unreadable {}); failure requests {} applied, {} refused; {} states published ({} ticks received, {} dropped by a full ring), {} publish errors, {} diagnostics, {} clocks",
        s.commands,
        s.commands_named,
        s.load_torques,
        s.rejected_length + s.rejected_name + s.read_errors,
        s.rejected_length,
        s.rejected_name,
        s.read_errors,
        s.failure_requests,
        s.failure_rejected,
        s.states_published,
        s.ticks,
        s.ticks_dropped,
        s.publish_errors,
        s.diagnostics,
        s.clocks,
    )
}

// ---- end ros2 ----------------------------------------------------------------

#[cfg(feature = "shm")]
#[derive(Debug)]
struct ShmAttached {
    stats: Arc<super::shm::ShmStats>,
    errors: std::sync::mpsc::Receiver<actemu_shm::PortOpenError>,
}

/// Attaches every transport the rig enables to `exec`. A port that fails to
/// open on the real-time thread raises `stop`; [`Transports::open_error`]
/// then says why.
pub fn attach(
    exec: Executive,
    bus: &mut InputBus,
    rig: &LoadedRig,
    stop: &Arc<AtomicBool>,
    lockstep: bool,
) -> (Executive, Transports) {
    let _ = (&bus, stop, rig, lockstep);
    let mut t = Transports::default();
    #[allow(unused_mut)]
    let mut exec = exec;
    #[cfg(feature = "shm")]
    if rig.shm.enabled {
        let s = &rig.shm;
        let d = actemu_shm::ShmLimits::default();
        let limits = actemu_shm::ShmLimits {
            max_command_publishers: s.max_command_publishers.unwrap_or(d.max_command_publishers),
            max_load_torque_publishers: s
                .max_load_torque_publishers
                .unwrap_or(d.max_load_torque_publishers),
            max_state_subscribers: s.max_state_subscribers.unwrap_or(d.max_state_subscribers),
            max_nodes: s.max_nodes.unwrap_or(d.max_nodes),
            input_buffer_size: s.input_buffer_size.unwrap_or(d.input_buffer_size),
            state_buffer_size: s.state_buffer_size.unwrap_or(d.state_buffer_size),
            state_history_size: s.state_history_size.unwrap_or(d.state_history_size),
        };
        actemu_shm::set_iceoryx2_log_level(actemu_shm::LogLevel::Error);
        // Resources of killed emulators and clients, removed here, off the
        // real-time thread (opening the port does it too).
        if let Ok(r) = actemu_shm::cleanup_dead_nodes()
            && r.removed > 0
        {
            t.banner.push(format!(
                "iceoryx2: removed the resources of {} dead node(s)",
                r.removed
            ));
        }
        let stats = Arc::new(super::shm::ShmStats::default());
        let (tx, rx) = std::sync::mpsc::channel();
        exec = exec.hook(super::shm::factory(
            rig.name.clone(),
            rig.actuators.len(),
            limits,
            stats.clone(),
            tx,
            stop.clone(),
        ));
        t.banner.push(format!(
            "iceoryx2: services actemu/{0}/command, actemu/{0}/load_torque, actemu/{0}/state ({1} channels: {2})",
            rig.name,
            rig.actuators.len(),
            rig.names().join(", ")
        ));
        t.shm = Some(ShmAttached { stats, errors: rx });
    }
    // A rig with a SCHED_FIFO loop gets its async ports' threads FIFO
    // 10 below it (set before the runtime starts; see runtime::fifo_below).
    #[cfg(any(feature = "ros2", feature = "can"))]
    if let Some(p) = rig.sched.priority {
        t.runtime.set_fifo_priority(super::runtime::fifo_below(p));
    }
    #[cfg(feature = "ros2")]
    {
        exec = attach_ros2(exec, bus, rig, lockstep, &mut t);
    }
    #[cfg(feature = "can")]
    {
        exec = attach_can(exec, bus, rig, &mut t);
    }
    if t.banner.is_empty() {
        t.banner
            .push("transports: none enabled; actuators hold their initial commands".into());
    }
    (exec, t)
}

impl Transports {
    /// Why an asynchronous port (started in [`attach`]) could not start, if
    /// one could not: the run must not begin.
    pub fn startup_error(&self) -> Option<String> {
        #[cfg(feature = "ros2")]
        if let Some(e) = &self.ros2.error {
            return Some(e.clone());
        }
        #[cfg(feature = "can")]
        if let Some(e) = &self.can.error {
            return Some(e.clone());
        }
        None
    }

    /// A probe for the status line: the asynchronous ports' counters now
    /// (e.g. `ros2 cmds 12 rejected 0`), empty without such a port.
    pub fn status(&self) -> impl Fn() -> String + Send + 'static {
        #[cfg(feature = "ros2")]
        let ros2 = self.ros2.port.clone();
        #[cfg(feature = "can")]
        let can = self.can.port.clone();
        move || {
            #[allow(unused_mut)]
            let mut parts: Vec<String> = Vec::new();
            #[cfg(feature = "ros2")]
            if let Some(p) = &ros2
                && let Ok(g) = p.lock()
                && let Some(h) = g.as_ref()
            {
                parts.push(ros2_status(&h.stats()));
            }
            #[cfg(feature = "can")]
            if let Some(p) = &can
                && let Ok(g) = p.lock()
                && let Some(h) = g.as_ref()
            {
                parts.push(can_status(&h.stats()));
            }
            parts.join("  ")
        }
    }

    /// Stops the asynchronous ports (the executive has stopped), then their
    /// runtime; keeps their final counters for [`Transports::summary`]. Call
    /// it from outside the runtime (the ROS 2 port waits up to 2 s).
    pub fn finish(&mut self) {
        #[cfg(feature = "ros2")]
        if let Some(p) = self.ros2.port.take()
            && let Some(h) = p.lock().ok().and_then(|mut g| g.take())
        {
            self.ros2.last = Some(h.shutdown());
        }
        #[cfg(feature = "can")]
        if let Some(p) = self.can.port.take()
            && let Some(h) = p.lock().ok().and_then(|mut g| g.take())
        {
            self.can.last = Some(h.shutdown());
        }
        #[cfg(any(feature = "ros2", feature = "can"))]
        self.runtime.shutdown();
    }

    /// Why a port failed to open on the real-time thread, if one did.
    pub fn open_error(&self) -> Option<String> {
        #[cfg(feature = "shm")]
        if let Some(s) = &self.shm
            && let Ok(e) = s.errors.try_recv()
        {
            return Some(format!("iceoryx2 port: {e}"));
        }
        None
    }

    /// One line per transport for the end-of-run summary.
    pub fn summary(&self) -> Vec<String> {
        #[allow(unused_mut)]
        let mut lines = Vec::new();
        #[cfg(feature = "shm")]
        if let Some(s) = &self.shm {
            use std::sync::atomic::Ordering::Relaxed;
            let st = &s.stats;
            lines.push(format!(
                "iceoryx2: {} command and {} load-torque messages accepted, {} rejected (wrong channel count {}, mask {}), {} receive errors; {} states published, {} failed",
                st.commands.load(Relaxed),
                st.load_torques.load(Relaxed),
                st.rejected_channel_count.load(Relaxed) + st.rejected_mask.load(Relaxed),
                st.rejected_channel_count.load(Relaxed),
                st.rejected_mask.load(Relaxed),
                st.receive_errors.load(Relaxed),
                st.states_published.load(Relaxed),
                st.state_publish_failures.load(Relaxed),
            ));
        }
        #[cfg(feature = "ros2")]
        {
            let now = self.ros2.last.or_else(|| {
                let p = self.ros2.port.as_ref()?;
                let g = p.lock().ok()?;
                g.as_ref().map(|h| h.stats())
            });
            if let Some(s) = now {
                lines.push(ros2_summary(&s));
            }
        }
        #[cfg(feature = "can")]
        {
            let now = self.can.last.clone().or_else(|| {
                let p = self.can.port.as_ref()?;
                let g = p.lock().ok()?;
                g.as_ref().map(|h| h.stats())
            });
            if let Some(s) = now {
                lines.push(can_summary(&s));
            }
        }
        lines
    }
}
