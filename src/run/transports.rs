//! The transports of a run, attached to the executive through the core's
//! hand-off types only (TRANSPORT-CONTRACT.md): polled in-tick ports as
//! [`TickHook`](actemu_core::TickHook)s built by a factory on the real-time
//! thread (`Executive::hook`), asynchronous ports with an `InputWriter` from
//! the rig's [`InputBus`] and an `OutputReceiver` from `output_ring`.
//!
//! This build has the iceoryx2 port (feature `shm`, on by default). SEAM(can),
//! SEAM(ros2), SEAM(mcap): `[can]`, `[ros2]` and `[log] format = "mcap"` are
//! refused when the rig file is loaded ("not available in this build"); each
//! plugs in here with `bus.writer()` and/or `output_ring(..)`, spawned on the
//! runner's tokio runtime, and adds its counters to [`Transports::summary`].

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
}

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
) -> (Executive, Transports) {
    let _ = (&bus, stop, rig);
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
    if t.banner.is_empty() {
        t.banner
            .push("transports: none enabled; actuators hold their initial commands".into());
    }
    (exec, t)
}

impl Transports {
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
        lines
    }
}
