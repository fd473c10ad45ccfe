//! Tick notifications for a port's thread: the real-time thread writes a
//! non-blocking eventfd after every (decimated) tick has been pushed to the
//! output rings, so a port waits for ticks instead of polling its ring.
//!
//! [`tick_notifier`] gives the two ends. The real-time end,
//! [`TickNotifier::notify`], is one `write(2)` of 8 bytes to an eventfd made
//! with `EFD_NONBLOCK`: it never blocks (the counter only saturates after
//! 2⁶⁴ − 2 unread ticks, and then the write fails with EAGAIN, which is
//! ignored) and never allocates. The waiting end, [`TickWaiter`], is a file
//! descriptor that is readable while ticks are pending: register it with an
//! event loop (tokio's `AsyncFd`, mio, poll(2)) and [`TickWaiter::drain`] it
//! when woken.

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::sync::Arc;

/// The real-time end: signals every `every`-th tick.
#[derive(Debug)]
pub struct TickNotifier {
    fd: Arc<OwnedFd>,
    every: u64,
}

/// The waiting end: readable while ticks are pending.
#[derive(Debug, Clone)]
pub struct TickWaiter {
    fd: Arc<OwnedFd>,
}

/// A notifier for every `every`-th tick (0 is taken as 1) and its waiter;
/// Err if the kernel refuses an eventfd.
pub fn tick_notifier(every: u32) -> std::io::Result<(TickNotifier, TickWaiter)> {
    // SAFETY: eventfd has no memory preconditions; a valid fd is owned below.
    let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` is a fresh descriptor nothing else owns.
    let fd = Arc::new(unsafe { OwnedFd::from_raw_fd(fd) });
    Ok((
        TickNotifier {
            fd: fd.clone(),
            every: every.max(1) as u64,
        },
        TickWaiter { fd },
    ))
}

impl TickNotifier {
    /// Signals tick `tick` if it is due under the decimation.
    ///
    /// # Real-time
    /// One non-blocking `write(2)`; never waits, never allocates.
    #[inline]
    pub fn notify(&self, tick: u64) {
        if !tick.is_multiple_of(self.every) {
            return;
        }
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a valid u64 to an eventfd we own; the
        // result (EAGAIN only at counter saturation) is deliberately ignored.
        unsafe {
            libc::write(
                self.fd.as_raw_fd(),
                (&one as *const u64).cast(),
                std::mem::size_of::<u64>(),
            )
        };
    }
}

impl TickWaiter {
    /// Takes the pending notifications: how many ticks were signalled since
    /// the last drain (0 if none). Never blocks.
    pub fn drain(&self) -> u64 {
        let mut n: u64 = 0;
        // SAFETY: reads 8 bytes into a valid u64 from a non-blocking eventfd.
        let r = unsafe {
            libc::read(
                self.fd.as_raw_fd(),
                (&mut n as *mut u64).cast(),
                std::mem::size_of::<u64>(),
            )
        };
        if r == 8 { n } else { 0 }
    }
}

impl AsRawFd for TickWaiter {
    fn as_raw_fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notifies_due_ticks_and_never_blocks() {
        let (tx, rx) = tick_notifier(2).unwrap();
        assert_eq!(rx.drain(), 0, "nothing pending: drain returns at once");
        for k in 0..5 {
            tx.notify(k);
        }
        assert_eq!(rx.drain(), 3, "ticks 0, 2, 4");
        assert_eq!(rx.drain(), 0);
    }

    #[test]
    fn a_real_time_loop_wakes_its_waiter_after_each_tick() {
        use crate::testing::servo_with_float;
        use crate::{ChannelConfig, Executive, RigBuilder, SchedConfig, TickBuf};
        let rig = RigBuilder::new(1e-3)
            .channel(ChannelConfig::default(), servo_with_float(1e-3, 60.0))
            .build()
            .unwrap();
        let (sink, mut ring) = crate::output_ring(64, 1, 1);
        let (tx, rx) = tick_notifier(1).unwrap();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let h = Executive::new(rig, SchedConfig::new(1_000_000))
            .output(sink)
            .notifier(tx)
            .max_ticks(20)
            .spawn(stop)
            .unwrap();
        // Every wake-up finds its tick already in the ring.
        let mut buf = TickBuf::new(1);
        let (mut woken, mut got) = (0u64, 0u64);
        while got < 20 {
            let mut p = libc::pollfd {
                fd: rx.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd; 60 s: a generous deadline.
            let r = unsafe { libc::poll(&mut p, 1, 60_000) };
            assert_eq!(r, 1, "no tick notification within 60 s ({got} ticks)");
            let n = rx.drain();
            woken += n;
            for _ in 0..n {
                assert!(
                    ring.pop_tick(&mut buf),
                    "woken before the tick was in the ring"
                );
                got += 1;
            }
        }
        assert_eq!(woken, 20);
        h.join().unwrap().unwrap();
    }
}
