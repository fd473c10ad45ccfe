//! One running instance per rig name: an exclusive `flock` on
//! `<lock dir>/<rig>.lock`, held for the whole run and released by the
//! kernel when the process ends, however it ends.
//!
//! The lock directory is private to the user: `$XDG_RUNTIME_DIR/actemu`,
//! else `/run/actemu` for root, else `/tmp/actemu-<uid>`. It is created
//! mode 0700 and refused if it is a symlink, is not owned by the effective
//! user, or is group- or world-writable. The lock file is opened relative
//! to the opened directory with `O_NOFOLLOW`, so a symlink planted at its
//! path is refused, never followed; it is never truncated: the pid is
//! written in a fixed-width field at offset 0 of a file that is ours (a
//! regular file with one link, owned by us). A file in `/tmp` that another
//! local user could aim at any file (the old `/tmp/actemu-<rig>.lock`) is
//! no longer used.

use std::ffi::CString;
use std::fs::File;
use std::io::Read;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{DirBuilderExt, MetadataExt};
use std::path::{Path, PathBuf};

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
    /// The lock directory or file is not private to this user.
    #[error("refusing the rig lock {}: {reason}", path.display())]
    Unsafe {
        /// The directory or file refused.
        path: PathBuf,
        /// What is wrong with it and what to do.
        reason: String,
    },
    /// The lock file cannot be opened or locked.
    #[error("cannot take the rig lock {}: {error}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
}

/// A held rig lock (released on drop or exit).
#[derive(Debug)]
pub struct RigLock {
    _file: File,
    path: PathBuf,
}

/// The directory of the rig locks: `$XDG_RUNTIME_DIR/actemu` when that is
/// set to a directory, else `/run/actemu` when running as root, else
/// `/tmp/actemu-<uid>`.
pub fn lock_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR")
        .map(PathBuf::from)
        .filter(|d| d.is_absolute() && d.is_dir())
    {
        return d.join("actemu");
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    if uid == 0 {
        PathBuf::from("/run/actemu")
    } else {
        PathBuf::from(format!("/tmp/actemu-{uid}"))
    }
}

/// The lock file of rig `rig`.
pub fn lock_path(rig: &str) -> PathBuf {
    lock_dir().join(format!("{rig}.lock"))
}

/// The width of the pid field (u32 max has 10 digits) plus its newline.
const PID_FIELD: usize = 11;

fn cstr(p: &Path) -> Result<CString, std::io::Error> {
    CString::new(p.as_os_str().as_bytes())
        .map_err(|_| std::io::Error::from_raw_os_error(libc::EINVAL))
}

/// Opens `dir` (creating it mode 0700), refusing a symlink, a directory
/// owned by another user, or one that others may write to.
fn open_private_dir(dir: &Path) -> Result<OwnedFd, LockError> {
    let unsafe_dir = |reason: String| LockError::Unsafe {
        path: dir.to_path_buf(),
        reason,
    };
    let io = |error| LockError::Io {
        path: dir.to_path_buf(),
        error,
    };
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(e)),
    }
    let c = cstr(dir).map_err(io)?;
    // SAFETY: a valid NUL-terminated path; the result is checked.
    let fd = unsafe {
        libc::open(
            c.as_ptr(),
            libc::O_RDONLY | libc::O_DIRECTORY | libc::O_NOFOLLOW | libc::O_CLOEXEC,
        )
    };
    if fd < 0 {
        let e = std::io::Error::last_os_error();
        // O_DIRECTORY|O_NOFOLLOW on a symlink gives ELOOP or ENOTDIR.
        let symlink = std::fs::symlink_metadata(dir).is_ok_and(|m| m.file_type().is_symlink());
        return Err(match e.raw_os_error() {
            Some(libc::ELOOP | libc::ENOTDIR) if symlink => unsafe_dir(
                "it is a symbolic link; remove it (actemu creates a private directory there)"
                    .into(),
            ),
            Some(libc::ENOTDIR) => unsafe_dir("it is not a directory; remove it".into()),
            _ => io(e),
        });
    }
    // SAFETY: fd is a fresh descriptor we own.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    let meta = File::from(fd.try_clone().map_err(io)?)
        .metadata()
        .map_err(io)?;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    if meta.uid() != me {
        return Err(unsafe_dir(format!(
            "it is owned by uid {}, not by this user (uid {me}); remove it or set XDG_RUNTIME_DIR to a private directory",
            meta.uid()
        )));
    }
    if meta.mode() & 0o022 != 0 {
        return Err(unsafe_dir(format!(
            "it is writable by group or others (mode {:04o}); chmod 700 it",
            meta.mode() & 0o7777
        )));
    }
    Ok(fd)
}

impl RigLock {
    /// Takes the lock of `rig` in [`lock_dir`] without waiting.
    pub fn acquire(rig: &str) -> Result<RigLock, LockError> {
        RigLock::acquire_in(&lock_dir(), rig)
    }

    /// Takes the lock of `rig` in the directory `dir` (created mode 0700 if
    /// missing) without waiting.
    ///
    /// # Errors
    /// [`LockError::AlreadyRunning`] if another process holds it;
    /// [`LockError::Unsafe`] if `dir` is a symlink, not ours or writable by
    /// others, if the rig name is not a plain file name, or if the lock path
    /// is a symlink or anything but a regular file with one link owned by
    /// us; [`LockError::Io`] for other OS errors.
    pub fn acquire_in(dir: &Path, rig: &str) -> Result<RigLock, LockError> {
        let name = format!("{rig}.lock");
        let path = dir.join(&name);
        // `<rig>.lock` is then one path component (never `.` or `..`).
        if rig.is_empty() || rig.contains('/') || rig.contains('\0') {
            return Err(LockError::Unsafe {
                path,
                reason: "the rig name must be a plain file name (no `/`)".into(),
            });
        }
        let unsafe_file = |reason: &str| LockError::Unsafe {
            path: path.clone(),
            reason: format!("{reason}; remove it (actemu creates its own lock file)"),
        };
        let io = |error| LockError::Io {
            path: path.clone(),
            error,
        };
        let dirfd = open_private_dir(dir)?;
        let cname =
            CString::new(name).map_err(|_| io(std::io::Error::from_raw_os_error(libc::EINVAL)))?;
        let flags =
            libc::O_RDWR | libc::O_NOFOLLOW | libc::O_CLOEXEC | libc::O_NOCTTY | libc::O_NONBLOCK;
        // Create it ourselves if we can (O_EXCL never follows a symlink);
        // else open what is there, without following a symlink.
        // SAFETY: a valid directory descriptor and NUL-terminated name.
        let mut fd = unsafe {
            libc::openat(
                dirfd.as_raw_fd(),
                cname.as_ptr(),
                flags | libc::O_CREAT | libc::O_EXCL,
                0o600 as libc::c_uint,
            )
        };
        if fd < 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EEXIST) {
            // SAFETY: as above.
            fd = unsafe { libc::openat(dirfd.as_raw_fd(), cname.as_ptr(), flags) };
        }
        if fd < 0 {
            let e = std::io::Error::last_os_error();
            return Err(match e.raw_os_error() {
                Some(libc::ELOOP) => unsafe_file("it is a symbolic link"),
                _ => io(e),
            });
        }
        // SAFETY: fd is a fresh descriptor we own.
        let mut file = unsafe { File::from_raw_fd(fd) };
        let meta = file.metadata().map_err(io)?;
        // SAFETY: geteuid has no preconditions and cannot fail.
        let me = unsafe { libc::geteuid() };
        if !meta.file_type().is_file() {
            return Err(unsafe_file("it is not a regular file"));
        }
        if meta.uid() != me || meta.nlink() != 1 {
            return Err(unsafe_file(
                "it is not a file this user created (other owner or a hard link)",
            ));
        }
        // SAFETY: a valid open descriptor; flock has no memory effects.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut s = [0u8; 64];
                let n = file.read(&mut s).unwrap_or(0);
                let pid = std::str::from_utf8(&s[..n])
                    .ok()
                    .and_then(|t| t.lines().next())
                    .and_then(|l| l.trim().parse().ok());
                return Err(LockError::AlreadyRunning {
                    rig: rig.to_string(),
                    path,
                    pid,
                });
            }
            return Err(io(e));
        }
        // Fixed width, written over the previous holder's field: no
        // truncation, and a shorter pid leaves no stale digits.
        let field = format!("{:>w$}\n", std::process::id(), w = PID_FIELD - 1);
        // SAFETY: a valid descriptor and a buffer of field.len() bytes.
        let n = unsafe { libc::pwrite(file.as_raw_fd(), field.as_ptr().cast(), field.len(), 0) };
        if n != field.len() as isize {
            return Err(io(std::io::Error::last_os_error()));
        }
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
    use std::os::unix::fs::PermissionsExt;

    fn scratch(test: &str) -> PathBuf {
        let d = std::env::temp_dir()
            .join(format!("actemu-lock-tests-{}", std::process::id()))
            .join(test);
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_second_lock_of_the_same_rig_is_refused_until_the_first_is_dropped() {
        let dir = scratch("second").join("locks");
        let rig = "locktest";
        let first = RigLock::acquire_in(&dir, rig).unwrap();
        assert_eq!(first.path(), dir.join("locktest.lock"));
        // flock locks belong to the open file description: a second open in
        // the same process conflicts just like another process would.
        match RigLock::acquire_in(&dir, rig) {
            Err(LockError::AlreadyRunning { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("expected AlreadyRunning, got {other:?}"),
        }
        drop(first);
        RigLock::acquire_in(&dir, rig).unwrap();
        // The directory was created private.
        let mode = std::fs::metadata(&dir).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
    }

    #[test]
    fn the_default_lock_dir_is_private_to_the_user() {
        let d = lock_dir();
        // SAFETY: no preconditions.
        let uid = unsafe { libc::geteuid() };
        let ok = d.ends_with("actemu")
            || d == Path::new("/run/actemu") && uid == 0
            || d == Path::new(&format!("/tmp/actemu-{uid}"));
        assert!(ok, "{}", d.display());
        assert_ne!(d, Path::new("/tmp"));
    }

    #[test]
    fn a_symlink_planted_at_the_lock_path_is_refused_and_its_target_untouched() {
        let base = scratch("symlink");
        let dir = base.join("locks");
        std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
        let target = base.join("precious");
        std::fs::write(&target, "do not touch\n").unwrap();
        std::os::unix::fs::symlink(&target, dir.join("rig.lock")).unwrap();
        let e = RigLock::acquire_in(&dir, "rig").unwrap_err();
        assert!(
            matches!(&e, LockError::Unsafe { reason, .. } if reason.contains("symbolic link")),
            "{e}"
        );
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "do not touch\n");
        // A dangling symlink is not created through either.
        let dangling = base.join("would-be-created");
        std::fs::remove_file(dir.join("rig.lock")).unwrap();
        std::os::unix::fs::symlink(&dangling, dir.join("rig.lock")).unwrap();
        assert!(RigLock::acquire_in(&dir, "rig").is_err());
        assert!(!dangling.exists());
    }

    #[test]
    fn a_symlinked_lock_directory_is_refused() {
        let base = scratch("symdir");
        let real = base.join("elsewhere");
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&real)
            .unwrap();
        std::os::unix::fs::symlink(&real, base.join("locks")).unwrap();
        let e = RigLock::acquire_in(&base.join("locks"), "rig").unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(!real.join("rig.lock").exists());
    }

    #[test]
    fn a_lock_directory_writable_by_others_is_refused() {
        let dir = scratch("mode").join("locks");
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = RigLock::acquire_in(&dir, "rig").unwrap_err();
        assert!(
            e.to_string()
                .contains("writable by group or others (mode 0777)"),
            "{e}"
        );
        assert!(!dir.join("rig.lock").exists());
    }

    #[test]
    fn a_lock_directory_of_another_user_is_refused() {
        // SAFETY: no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            // Only root can give a directory away; as a user the check is
            // the same code path as the mode test's.
            eprintln!("skipped: needs root to chown a directory to another uid");
            return;
        }
        let dir = scratch("owner").join("locks");
        std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
        std::os::unix::fs::chown(&dir, Some(4242), Some(4242)).unwrap();
        let e = RigLock::acquire_in(&dir, "rig").unwrap_err();
        assert!(e.to_string().contains("owned by uid 4242"), "{e}");
        assert!(!dir.join("rig.lock").exists());
    }

    #[test]
    fn an_existing_lock_file_is_reused_without_truncation_and_odd_files_are_refused() {
        let dir = scratch("reuse").join("locks");
        drop(RigLock::acquire_in(&dir, "rig").unwrap());
        let p = dir.join("rig.lock");
        // A longer pid of a previous holder: overwritten, field for field.
        std::fs::write(&p, "4294967295\n").unwrap();
        drop(RigLock::acquire_in(&dir, "rig").unwrap());
        let text = std::fs::read_to_string(&p).unwrap();
        assert_eq!(text.len(), PID_FIELD);
        assert_eq!(text.trim().parse::<u32>().unwrap(), std::process::id());
        // A hard link to another file is not ours to write.
        std::fs::remove_file(&p).unwrap();
        let other = dir.join("other");
        std::fs::write(&other, "x").unwrap();
        std::fs::hard_link(&other, &p).unwrap();
        let e = RigLock::acquire_in(&dir, "rig").unwrap_err();
        assert!(e.to_string().contains("hard link"), "{e}");
        assert_eq!(std::fs::read_to_string(&other).unwrap(), "x");
        // A directory at the lock path.
        std::fs::remove_file(&p).unwrap();
        std::fs::create_dir(&p).unwrap();
        assert!(RigLock::acquire_in(&dir, "rig").is_err());
        // A rig name that would leave the directory.
        let e = RigLock::acquire_in(&dir, "../escape").unwrap_err();
        assert!(e.to_string().contains("plain file name"), "{e}");
    }
}
