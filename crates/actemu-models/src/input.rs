//! Reading a text file a user named: an `.Inp` or `.Qdr` file, a rig file,
//! a profile CSV. One function so that every reader refuses the same things
//! the same way: a path naming `/dev/zero`, a FIFO, a socket or a directory
//! would otherwise block a `read`, never end, or fail with an OS message
//! that says nothing about the cause.

use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// The largest input file read: 16 MiB. The largest shipped `.Inp` file is
/// a few kB and a long profile a few MB; a bigger file is a mistake (or an
/// allocation bomb), refused before it is read.
pub const MAX_INPUT_FILE_BYTES: u64 = 16 * 1024 * 1024;

/// The UTF-8 byte order mark some editors put at the start of a file.
const BOM: &[u8] = b"\xEF\xBB\xBF";

/// Why [`read_input_file`] refused a file. The display does not repeat the
/// path: callers put it (and a line, 0 here) in front.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InputFileError {
    /// The file could not be opened or read (the OS message).
    #[error("{message}")]
    Io {
        /// The kind of the OS error.
        kind: std::io::ErrorKind,
        /// The OS error's text, e.g. `No such file or directory (os error 2)`.
        message: String,
    },
    /// The path names something other than a regular file.
    #[error("not a regular file (it is {what}); give the path of a text file")]
    NotRegular {
        /// What it is: `a directory`, `a character device`, `a FIFO`, ….
        what: &'static str,
    },
    /// The file is larger than [`MAX_INPUT_FILE_BYTES`].
    #[error(
        "the file is larger than the 16 MiB an input file may have ({bytes} bytes or more; the bound is {MAX_INPUT_FILE_BYTES} bytes)"
    )]
    TooLarge {
        /// Its size (at least; a growing file is cut at the bound + 1).
        bytes: u64,
    },
    /// The file is not UTF-8 text.
    #[error("line {line}: not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 {
        /// 1-based line of the first invalid byte.
        line: usize,
        /// Byte offset of the first invalid byte in the file.
        offset: usize,
    },
}

impl InputFileError {
    fn io(e: &std::io::Error) -> InputFileError {
        InputFileError::Io {
            kind: e.kind(),
            message: e.to_string(),
        }
    }
}

fn what(t: std::fs::FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

/// Reads the text file at `path` (symlinks followed): it must be a regular
/// file of at most [`MAX_INPUT_FILE_BYTES`] holding UTF-8 text. A UTF-8 byte
/// order mark at its start is dropped, so parsers see the first real
/// character.
///
/// # Errors
/// [`InputFileError`]: the OS error of the open or read, a path that is not
/// a regular file (checked on the opened descriptor, so a path swapped for a
/// FIFO between a check and the open cannot block: the open does not wait
/// for a writer), a file over the bound (checked before and while reading),
/// or bytes that are not UTF-8 (with the line of the first bad byte).
pub fn read_input_file(path: impl AsRef<Path>) -> Result<String, InputFileError> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC | libc::O_NOCTTY)
        .open(path.as_ref())
        .map_err(|e| InputFileError::io(&e))?;
    let meta = file.metadata().map_err(|e| InputFileError::io(&e))?;
    if !meta.file_type().is_file() {
        return Err(InputFileError::NotRegular {
            what: what(meta.file_type()),
        });
    }
    if meta.len() > MAX_INPUT_FILE_BYTES {
        return Err(InputFileError::TooLarge { bytes: meta.len() });
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // The file may grow after the fstat: read one byte past the bound at most.
    file.take(MAX_INPUT_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| InputFileError::io(&e))?;
    if bytes.len() as u64 > MAX_INPUT_FILE_BYTES {
        return Err(InputFileError::TooLarge {
            bytes: bytes.len() as u64,
        });
    }
    let skip = if bytes.starts_with(BOM) { BOM.len() } else { 0 };
    bytes.drain(..skip);
    String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let line = 1 + e.as_bytes()[..valid]
            .iter()
            .filter(|b| **b == b'\n')
            .count();
        InputFileError::NotUtf8 {
            line,
            offset: skip + valid,
        }
    })
}

/// `text` without a leading UTF-8 byte order mark, for parsers given text
/// that did not come through [`read_input_file`].
pub fn strip_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(test: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir()
            .join(format!("actemu-models-input-{}", std::process::id()))
            .join(test);
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_regular_file_is_read_and_its_bom_dropped() {
        let d = dir("bom");
        let p = d.join("a.txt");
        std::fs::write(&p, b"\xEF\xBB\xBFt,x\n1,2\n").unwrap();
        assert_eq!(read_input_file(&p).unwrap(), "t,x\n1,2\n");
        std::fs::write(&p, "no bom").unwrap();
        assert_eq!(read_input_file(&p).unwrap(), "no bom");
        assert_eq!(strip_bom("\u{feff}x"), "x");
        assert_eq!(strip_bom("x\u{feff}"), "x\u{feff}");
    }

    #[test]
    fn a_directory_a_device_and_a_fifo_are_refused_without_blocking() {
        let d = dir("special");
        assert_eq!(
            read_input_file(&d),
            Err(InputFileError::NotRegular {
                what: "a directory"
            })
        );
        assert_eq!(
            read_input_file("/dev/zero"),
            Err(InputFileError::NotRegular {
                what: "a character device"
            })
        );
        let fifo = d.join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // No writer ever opens it: a blocking open would hang the test.
        let e = read_input_file(&fifo).unwrap_err();
        assert_eq!(e, InputFileError::NotRegular { what: "a FIFO" });
        assert_eq!(
            e.to_string(),
            "not a regular file (it is a FIFO); give the path of a text file"
        );
    }

    #[test]
    fn a_file_over_16_mib_is_refused_before_it_is_read() {
        let d = dir("big");
        let p = d.join("big.inp");
        let f = std::fs::File::create(&p).unwrap();
        // Sparse: costs no disk.
        f.set_len(MAX_INPUT_FILE_BYTES + 1).unwrap();
        let e = read_input_file(&p).unwrap_err();
        assert_eq!(
            e,
            InputFileError::TooLarge {
                bytes: MAX_INPUT_FILE_BYTES + 1
            }
        );
        assert!(e.to_string().contains("16 MiB"), "{e}");
        f.set_len(MAX_INPUT_FILE_BYTES).unwrap();
        assert_eq!(
            read_input_file(&p).unwrap().len() as u64,
            MAX_INPUT_FILE_BYTES
        );
    }

    #[test]
    fn bytes_that_are_not_utf8_are_refused_with_their_line() {
        let d = dir("utf8");
        let p = d.join("x.inp");
        std::fs::write(&p, b"\xEF\xBB\xBFone\ntwo\nth\xFFree\n").unwrap();
        assert_eq!(
            read_input_file(&p),
            Err(InputFileError::NotUtf8 {
                line: 3,
                offset: 3 + 10
            })
        );
    }

    #[test]
    fn a_missing_file_gives_the_os_message_once() {
        let e = read_input_file("/nonexistent/actemu.inp").unwrap_err();
        assert_eq!(e.to_string(), "No such file or directory (os error 2)");
    }
}
