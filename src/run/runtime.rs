//! The one tokio runtime of a run, shared by every asynchronous port (ROS 2
//! now, SocketCAN later; TRANSPORT-CONTRACT.md): multi-thread with a single
//! worker on a named thread (`actemu-async`), so the ports' tasks never run
//! on, or wait for, the real-time thread. Created only when an asynchronous
//! port is enabled ([`AsyncRuntime::get_or_start`]).

use std::io;

/// The run's runtime, made on first use.
#[derive(Debug, Default)]
pub struct AsyncRuntime {
    rt: Option<tokio::runtime::Runtime>,
    fifo: Option<i32>,
}

/// The SCHED_FIFO priority of the runtime's threads when the real-time loop
/// runs at `rt_priority`: 10 below it (at least 1). The CAN port's author
/// measured its RX task starving behind a FIFO loop on a 2-core machine when
/// the runtime stayed SCHED_OTHER; below the loop it can never delay a tick.
pub fn fifo_below(rt_priority: i32) -> i32 {
    (rt_priority - 10).max(1)
}

impl AsyncRuntime {
    /// Gives every thread the runtime starts (worker and blocking pool)
    /// SCHED_FIFO at `priority`; call before the first
    /// [`AsyncRuntime::get_or_start`]. A refusal (no CAP_SYS_NICE / rtprio
    /// limit) leaves the thread SCHED_OTHER, as the loop's own setup would.
    pub fn set_fifo_priority(&mut self, priority: i32) {
        self.fifo = Some(priority);
    }

    /// The handle, starting the runtime on the first call.
    pub fn get_or_start(&mut self) -> io::Result<tokio::runtime::Handle> {
        if self.rt.is_none() {
            // One worker: the ports' tasks are light (staging, draining a
            // ring, publishing); a second worker would only compete with the
            // real-time thread for the CPU. ros2-client's upstream issue #58
            // (tokio-spawned endpoints never matching) does not occur with a
            // multi-thread runtime and entities created outside it
            // (actemu-ros2's docs).
            let mut b = tokio::runtime::Builder::new_multi_thread();
            b.worker_threads(1).thread_name("actemu-async").enable_all();
            if let Some(p) = self.fifo {
                b.on_thread_start(move || set_fifo(p));
            }
            let rt = b.build()?;
            self.rt = Some(rt);
        }
        Ok(self.rt.as_ref().expect("just made").handle().clone())
    }

    /// Stops the runtime (after the ports shut down), waiting at most 1 s
    /// for its tasks; a no-op if it never started.
    pub fn shutdown(&mut self) {
        if let Some(rt) = self.rt.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}

/// SCHED_FIFO at `priority` for the calling thread; failure is ignored (the
/// loop's own setup reports a refused real-time priority once).
fn set_fifo(priority: i32) {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: plain syscall on the calling thread with a valid parameter.
    unsafe {
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param);
    }
}
