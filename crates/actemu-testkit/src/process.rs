//! Second processes of end-to-end tests: spawning with stderr collected, signals, re-running
//! one test of the current binary, and the small OS knobs those tests share.

use std::io::{BufRead, BufReader, Read};
use std::os::fd::RawFd;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

/// Spawns `cmd` with stderr piped and stdout discarded; stderr's lines arrive on the
/// receiver as the child prints them (a reader thread forwards them until EOF).
///
/// Panics if the child cannot start. The caller must wait for the child it gets back
/// ([`sigterm`] then `wait`, or `wait` alone).
// The caller waits for the child it gets back.
#[allow(clippy::zombie_processes)]
pub fn spawn_with_stderr_lines(cmd: &mut Command) -> (Child, mpsc::Receiver<String>) {
    let mut child = cmd
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {cmd:?}: {e}"));
    let rx = lines_of(child.stderr.take().expect("piped stderr"));
    (child, rx)
}

/// The lines of `reader` (a child's stdout or stderr), forwarded by a thread of their own
/// until EOF or until the receiver is dropped.
pub fn lines_of(reader: impl Read + Send + 'static) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(reader).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The lines still to come on `rx`, each followed by `\n`, until the sender is gone or no
/// line came for `idle` (a hang guard for a child that never closes its stream).
pub fn drain_lines(rx: &mpsc::Receiver<String>, idle: Duration) -> String {
    let mut s = String::new();
    while let Ok(l) = rx.recv_timeout(idle) {
        s.push_str(&l);
        s.push('\n');
    }
    s
}

/// Sends `signal` (e.g. `libc::SIGTERM`) to `child`; panics if `kill(2)` fails.
pub fn send_signal(child: &Child, signal: libc::c_int) {
    let pid = libc::pid_t::try_from(child.id()).expect("pid fits pid_t");
    // SAFETY: a plain syscall on our own child's pid (not yet reaped, so not reused).
    let r = unsafe { libc::kill(pid, signal) };
    assert_eq!(
        r,
        0,
        "kill({pid}, {signal}): {}",
        std::io::Error::last_os_error()
    );
}

/// SIGTERM to `child`: `actemu run` stops cleanly with its summary.
pub fn sigterm(child: &Child) {
    send_signal(child, libc::SIGTERM);
}

/// SIGINT to `child`: `candump` flushes its output and exits.
pub fn sigint(child: &Child) {
    send_signal(child, libc::SIGINT);
}

/// This test binary as a command that runs only the test `name` (its full libtest name),
/// with output shown and one thread: the way a test starts a second process of its own
/// (a client, a child to kill) whose body is a `#[test]` that does its work only when an
/// environment variable the caller sets says so.
pub fn rerun_test(name: &str) -> Command {
    let mut c = Command::new(std::env::current_exe().expect("current_exe"));
    c.args([name, "--exact", "--nocapture", "--test-threads=1"]);
    c
}

/// A lock that serializes the tests of one test binary that share a resource (vcan0 and its
/// ids, a rig name); a test that panicked while holding it does not poison it for the rest.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Asks for a `bytes`-byte receive buffer on socket `fd`: `SO_RCVBUFFORCE` (needs
/// `CAP_NET_ADMIN`, as root in the vcan VM), else plain `SO_RCVBUF` (capped at
/// `net.core.rmem_max`). A test peer reading a full-rate CAN flood needs more than the
/// default, or its own queue overflows and it misses frames. Errors are ignored: the buffer
/// is a hint, and the test's own counters show what was missed.
pub fn set_receive_buffer(fd: RawFd, bytes: libc::c_int) {
    let p = (&bytes as *const libc::c_int).cast::<libc::c_void>();
    let l = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: an int option, pointer and length of a live local, on a caller's socket.
    unsafe {
        if libc::setsockopt(fd, libc::SOL_SOCKET, libc::SO_RCVBUFFORCE, p, l) != 0 {
            libc::setsockopt(fd, libc::SOL_SOCKET, libc::SO_RCVBUF, p, l);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stderr_lines_arrive_and_sigterm_ends_the_child() {
        let (child, rx) = spawn_with_stderr_lines(
            Command::new("sh").args(["-c", "echo one >&2; echo two >&2; exec sleep 30"]),
        );
        assert_eq!(rx.recv_timeout(Duration::from_secs(10)).unwrap(), "one");
        // Signal only once the shell has exec'd sleep, i.e. written both lines:
        // on a busy machine SIGTERM could otherwise land between the echos.
        let comm = format!("/proc/{}/comm", child.id());
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        while std::fs::read_to_string(&comm).map_or(true, |c| c.trim() != "sleep") {
            assert!(
                std::time::Instant::now() < deadline,
                "sh never exec'd sleep"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
        sigterm(&child);
        let mut child = child;
        let status = child.wait().unwrap();
        assert_eq!(
            std::os::unix::process::ExitStatusExt::signal(&status),
            Some(libc::SIGTERM)
        );
        assert_eq!(drain_lines(&rx, Duration::from_secs(10)), "two\n");
    }
}
