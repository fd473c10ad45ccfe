//! The transports of a run, attached to the executive through the core's
//! hand-off types only (TRANSPORT-CONTRACT.md): polled in-tick ports as
//! [`TickHook`](actemu_core::TickHook)s built by a factory on the real-time
//! thread (`Executive::hook`), asynchronous ports with an `InputWriter` from
//! the rig's [`InputBus`] and an `OutputReceiver` from `output_ring`.
//!
//! This build has none: `[shm]`, `[can]` and `[ros2]` are refused when the
//! rig file is loaded ("not available in this build"), so a run has no
//! input and holds every actuator at its initial command.

use actemu_core::{Executive, InputBus};

use crate::rig::LoadedRig;

/// What the attached transports report at the end of a run.
#[derive(Debug, Default)]
pub struct Transports {
    /// One line per transport for the start-up banner.
    pub banner: Vec<String>,
}

/// Attaches every transport the rig enables to `exec`.
///
/// SEAM(shm): when `crates/actemu-shm` is in the workspace, this is where
/// the iceoryx2 port plugs in, when `rig.shm.enabled`:
///
/// ```text
/// let (name, n, err_tx, stop) = (rig.name.clone(), rig.actuators.len(), …);
/// exec = exec.hook(move || match ShmPort::open_or_create(&name, n, &ShmLimits::default()) {
///     Ok(port) => Box::new(ShmHook::new(port)),      // poll() → InputFrame::offer_cmd/offer_load,
///                                                    // publish() → port.publish_state(tick, t_s, status)
///     Err(e) => { let _ = err_tx.send(e); stop.store(true, Relaxed); Box::new(NoHook) }
/// });
/// ```
///
/// (The factory runs on the real-time thread and cannot return an error, so
/// an open failure such as `RigAlreadyRunning` is sent back on a channel and
/// raises the stop flag; `run` reports it and exits non-zero.) SEAM(can),
/// SEAM(ros2): `bus.writer()` + `output_ring(..)` per port, spawned on the
/// runner's tokio runtime.
pub fn attach(exec: Executive, _bus: &mut InputBus, rig: &LoadedRig) -> (Executive, Transports) {
    debug_assert!(
        !rig.shm.enabled,
        "[shm] is refused at load time in this build"
    );
    let t = Transports {
        banner: vec!["transports: none in this build (iceoryx2, CAN and ROS 2 ports not built in); actuators hold their initial commands".into()],
    };
    (exec, t)
}
