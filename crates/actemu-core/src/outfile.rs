//! Creating an output file a user named (a log, a CSV): never through a
//! symlink, never replacing a file unless asked, and then only a regular one.

use std::fs::File;
use std::path::Path;

/// Creates `path` for writing: never through a symlink (`O_NOFOLLOW`), a new
/// file unless `overwrite` (`create_new`: an existing path is
/// `AlreadyExists`), and with `overwrite` only ever truncating a regular
/// file (a FIFO or device at the path is refused before anything is cut).
pub fn create_output_file(path: &Path, overwrite: bool) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut o = std::fs::OpenOptions::new();
    o.write(true)
        .mode(0o644)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC);
    if !overwrite {
        return o.create_new(true).open(path);
    }
    // Opened without truncation first, so a FIFO or device at the path is
    // refused before anything is cut (non-blocking: a FIFO without a
    // reader fails at once instead of waiting).
    o.custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC | libc::O_NONBLOCK);
    let f = o.create(true).open(path)?;
    let m = f.metadata()?;
    if !m.is_file() {
        return Err(std::io::Error::other("not a regular file"));
    }
    f.set_len(0)?;
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn refuses_an_existing_file_unless_asked_and_never_follows_a_symlink() {
        let dir = std::env::temp_dir().join(format!("actemu-outfile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        create_output_file(&p, false)
            .unwrap()
            .write_all(b"one")
            .unwrap();
        let e = create_output_file(&p, false).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::AlreadyExists);
        assert_eq!(std::fs::read(&p).unwrap(), b"one");
        create_output_file(&p, true).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"", "overwrite truncates");
        let target = dir.join("target");
        std::fs::write(&target, b"keep").unwrap();
        let link = dir.join("link.csv");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        assert!(create_output_file(&link, false).is_err());
        assert!(create_output_file(&link, true).is_err());
        assert_eq!(std::fs::read(&target).unwrap(), b"keep");
        assert!(create_output_file(&dir, true).is_err(), "a directory");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
