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
}

impl AsyncRuntime {
    /// The handle, starting the runtime on the first call.
    pub fn get_or_start(&mut self) -> io::Result<tokio::runtime::Handle> {
        if self.rt.is_none() {
            // One worker: the ports' tasks are light (staging, draining a
            // ring, publishing); a second worker would only compete with the
            // real-time thread for the CPU. ros2-client's upstream issue #58
            // (tokio-spawned endpoints never matching) does not occur with a
            // multi-thread runtime and entities created outside it
            // (actemu-ros2's docs).
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .thread_name("actemu-async")
                .enable_all()
                .build()?;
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
