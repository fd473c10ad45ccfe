//! Tick permits: how a port paces a lockstep run.
//!
//! A free-running lockstep run steps as fast as the CPU allows; a port that
//! publishes every tick to slower peers (ROS 2 subscribers, a simulator
//! stepping its own clock) would drop ticks from a full ring. A port that
//! must see every tick takes a [`TickPermit`] from
//! [`crate::PortContext::tick_permit`] and grants ticks as it can take them
//! (ring space, matched subscribers, an external clock). The lockstep driver
//! ([`crate::LockstepRunner::run_from`]) waits on the matching [`TickGate`]s
//! before each tick. A real-time run never looks at them: its ticks come
//! from the wall clock, and a full ring there is counted, never waited on.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

#[derive(Debug, Default)]
struct Shared {
    /// Ticks k < granted may run.
    granted: AtomicU64,
    /// The port gave up (its reason); the run stops.
    failed: Mutex<Option<String>>,
    /// The port dropped its permit (it shut down).
    closed: AtomicBool,
    lock: Mutex<()>,
    cv: Condvar,
}

impl Shared {
    fn wake(&self) {
        // Taken so a driver between its check and its wait cannot miss it.
        let _g = self.lock.lock().unwrap_or_else(|p| p.into_inner());
        self.cv.notify_all();
    }
}

/// The port's side: grants ticks to the lockstep driver.
#[derive(Debug)]
pub struct TickPermit {
    shared: Arc<Shared>,
}

/// The driver's side of a [`TickPermit`].
#[derive(Debug)]
pub struct TickGate {
    shared: Arc<Shared>,
    port: &'static str,
}

/// A permit and its gate; `port` names the port in the driver's errors.
pub fn tick_permit(port: &'static str) -> (TickPermit, TickGate) {
    let shared = Arc::new(Shared::default());
    (
        TickPermit {
            shared: shared.clone(),
        },
        TickGate { shared, port },
    )
}

impl TickPermit {
    /// Lets every tick k < `end` run (a smaller `end` than granted before
    /// changes nothing: a grant is never taken back).
    pub fn grant_until(&self, end: u64) {
        if self.shared.granted.fetch_max(end, Ordering::AcqRel) < end {
            self.shared.wake();
        }
    }

    /// The ticks granted so far (ticks k < this may run).
    pub fn granted(&self) -> u64 {
        self.shared.granted.load(Ordering::Acquire)
    }

    /// The run cannot go on (e.g. no subscriber matched in time): the driver
    /// stops with `why`.
    pub fn fail(&self, why: impl Into<String>) {
        let mut f = self.shared.failed.lock().unwrap_or_else(|p| p.into_inner());
        f.get_or_insert_with(|| why.into());
        drop(f);
        self.shared.wake();
    }
}

impl Drop for TickPermit {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::Release);
        self.shared.wake();
    }
}

/// Why a lockstep run stopped waiting for a port's permit.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{port} port: {reason}")]
pub struct GateError {
    /// The port's section name.
    pub port: &'static str,
    /// What the port said.
    pub reason: String,
}

/// What [`TickGate::wait`] saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GateWait {
    /// The tick may run.
    Granted,
    /// The stop flag was raised while waiting.
    Stopped,
}

impl TickGate {
    /// Waits until tick `k` is granted, the port fails or closes its permit,
    /// or `stop` is raised (checked every 20 ms while waiting).
    pub fn wait(&self, k: u64, stop: Option<&AtomicBool>) -> Result<GateWait, GateError> {
        let s = &*self.shared;
        // The common case, without the lock.
        if s.granted.load(Ordering::Acquire) > k {
            return Ok(GateWait::Granted);
        }
        let mut g = s.lock.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if s.granted.load(Ordering::Acquire) > k {
                return Ok(GateWait::Granted);
            }
            if let Some(why) = s.failed.lock().unwrap_or_else(|p| p.into_inner()).clone() {
                return Err(GateError {
                    port: self.port,
                    reason: why,
                });
            }
            if s.closed.load(Ordering::Acquire) {
                return Err(GateError {
                    port: self.port,
                    reason: format!("closed before granting tick {k}"),
                });
            }
            if stop.is_some_and(|f| f.load(Ordering::Relaxed)) {
                return Ok(GateWait::Stopped);
            }
            g =
                s.cv.wait_timeout(g, Duration::from_millis(20))
                    .unwrap_or_else(|p| p.into_inner())
                    .0;
        }
    }

    /// The port's section name.
    pub fn port(&self) -> &'static str {
        self.port
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    #[test]
    fn a_granted_tick_passes_and_a_grant_from_another_thread_wakes_the_waiter() {
        let (p, g) = tick_permit("test");
        p.grant_until(3);
        assert_eq!(g.wait(2, None), Ok(GateWait::Granted));
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            p.grant_until(5);
            p.grant_until(4); // never taken back
            assert_eq!(p.granted(), 5);
            p
        });
        assert_eq!(g.wait(4, None), Ok(GateWait::Granted));
        let _p = t.join().unwrap();
    }

    #[test]
    fn a_failed_or_dropped_permit_ends_the_wait_and_so_does_stop() {
        let (p, g) = tick_permit("ros2");
        p.fail("no subscriber matched within 1 s");
        p.fail("a second reason is not kept");
        let e = g.wait(0, None).unwrap_err();
        assert_eq!(e.to_string(), "ros2 port: no subscriber matched within 1 s");

        let (p, g) = tick_permit("ros2");
        drop(p);
        assert!(g.wait(0, None).unwrap_err().reason.contains("closed"));

        let (_p, g) = tick_permit("ros2");
        let stop = AtomicBool::new(true);
        let t0 = Instant::now();
        assert_eq!(g.wait(0, Some(&stop)), Ok(GateWait::Stopped));
        assert!(t0.elapsed() < Duration::from_secs(5));
    }
}
