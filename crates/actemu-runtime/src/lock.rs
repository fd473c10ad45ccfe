//! One running instance per rig name: an exclusive `flock` on
//! `$XDG_RUNTIME_DIR/actemu-<rig>.lock` (or `/tmp/…`), held for the whole
//! run and released by the kernel when the process ends, however it ends.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::PathBuf;

/// Why the lock was not taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds it.
    #[error(
        "rig {rig:?} is already running{} (it holds {}); stop it first, or give this rig another [rig] name",
        pid.map(|p| format!(" in process {p}")).unwrap_or_default(),
        path.display()
    )]
    AlreadyRunning {
        /// The rig.
        rig: String,
        /// The lock file.
        path: PathBuf,
        /// The pid written by the holder, if readable.
        pid: Option<u32>,
    },
    /// The lock file cannot be opened or locked.
    #[error("cannot take the rig lock {}: {source}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// A held rig lock (released on drop or exit).
#[derive(Debug)]
pub struct RigLock {
    _file: File,
    path: PathBuf,
}

/// The lock file of rig `rig`.
pub fn lock_path(rig: &str) -> PathBuf {
    let dir = std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .filter(|d| d.is_dir())
        .unwrap_or_else(|| PathBuf::from("/tmp"));
    dir.join(format!("actemu-{rig}.lock"))
}

impl RigLock {
    /// Takes the lock of `rig` without waiting.
    pub fn acquire(rig: &str) -> Result<RigLock, LockError> {
        let path = lock_path(rig);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        // SAFETY: a valid open descriptor; flock has no memory effects.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut s = String::new();
                let _ = file.read_to_string(&mut s);
                return Err(LockError::AlreadyRunning {
                    rig: rig.to_string(),
                    path,
                    pid: s.trim().parse().ok(),
                });
            }
            return Err(io(e));
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        Ok(RigLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_of_the_same_rig_is_refused_until_the_first_is_dropped() {
        let rig = format!("locktest-{}", std::process::id());
        let first = RigLock::acquire(&rig).unwrap();
        // flock locks belong to the open file description: a second open in
        // the same process conflicts just like another process would.
        match RigLock::acquire(&rig) {
            Err(LockError::AlreadyRunning { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("expected AlreadyRunning, got {other:?}"),
        }
        drop(first);
        RigLock::acquire(&rig).unwrap();
    }
}
