//! The host side: is there a SocketCAN stack, and make `vcanN` exist and be up.

use std::{ffi::CString, io, path::Path, process::Command, sync::Mutex};

/// Why [`ensure_vcan`] could not make an interface exist and be up.
#[derive(Debug, thiserror::Error)]
pub enum VcanSetupError {
    /// The interface name is not a valid Linux interface name.
    #[error("{iface:?} is not a valid interface name (1-15 bytes, no '/', ':', NUL or space)")]
    BadName {
        /// The name given.
        iface: String,
    },
    /// `ip` (iproute2) could not be started.
    #[error("cannot run `ip` to set up {iface}: {source} (apt-get install iproute2)")]
    Ip {
        /// The interface being set up.
        iface: String,
        /// Why `ip` did not start.
        source: io::Error,
    },
    /// `ip link ...` ran and failed, e.g. "Unknown device type" on a kernel without vcan.
    #[error("`ip {args}` failed: {stderr}")]
    IpFailed {
        /// The arguments given to `ip`.
        args: String,
        /// What `ip` printed on stderr (trimmed).
        stderr: String,
    },
}

/// Whether this kernel has SocketCAN raw sockets: `socket(AF_CAN, SOCK_RAW, CAN_RAW)` succeeds.
///
/// Returns the OS error otherwise (errno 97, `EAFNOSUPPORT`, on a kernel without CAN). The
/// probe socket is closed at once.
pub fn af_can_available() -> io::Result<()> {
    // SAFETY: plain socket(2) call; the fd is closed below and not used otherwise.
    let fd = unsafe {
        libc::socket(
            libc::PF_CAN,
            libc::SOCK_RAW | libc::SOCK_CLOEXEC,
            libc::CAN_RAW,
        )
    };
    if fd < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: fd is a valid descriptor we own.
    unsafe { libc::close(fd) };
    Ok(())
}

/// Whether a network interface of this name exists (in this network namespace).
pub(crate) fn iface_exists(iface: &str) -> bool {
    Path::new("/sys/class/net").join(iface).exists() || ifindex(iface) != 0
}

fn ifindex(iface: &str) -> u32 {
    match CString::new(iface) {
        // SAFETY: name is a valid NUL-terminated string.
        Ok(name) => unsafe { libc::if_nametoindex(name.as_ptr()) },
        Err(_) => 0,
    }
}

/// Whether the interface is administratively up (`IFF_UP` in `/sys/class/net/<iface>/flags`).
fn iface_up(iface: &str) -> bool {
    std::fs::read_to_string(Path::new("/sys/class/net").join(iface).join("flags"))
        .ok()
        .and_then(|s| u32::from_str_radix(s.trim().trim_start_matches("0x"), 16).ok())
        .is_some_and(|flags| flags & libc::IFF_UP as u32 != 0)
}

fn valid_name(iface: &str) -> bool {
    // Linux IFNAMSIZ is 16 including the NUL; dev_valid_name() rejects '/', ':' and spaces.
    !iface.is_empty()
        && iface.len() < 16
        && iface != "."
        && iface != ".."
        && !iface
            .bytes()
            .any(|b| b == b'/' || b == b':' || b == 0 || b.is_ascii_whitespace())
}

fn ip(iface: &str, args: &[&str]) -> Result<(), VcanSetupError> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|source| VcanSetupError::Ip {
            iface: iface.to_owned(),
            source,
        })?;
    if out.status.success() {
        return Ok(());
    }
    Err(VcanSetupError::IpFailed {
        args: args.join(" "),
        stderr: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
    })
}

/// Serialises interface creation between the test threads of one process.
static SETUP: Mutex<()> = Mutex::new(());

/// Makes each named vcan interface exist and be up: `ip link add dev <iface> type vcan` if it
/// is missing, `ip link set dev <iface> up` if it is down; an interface that is already up is
/// left alone (whatever its type).
///
/// Needs `CAP_NET_ADMIN` (root) for any change and a kernel with the `vcan` driver. Another
/// process creating the same interface at the same moment is not an error. Safe to call from
/// parallel test threads.
pub fn ensure_vcan(ifaces: &[&str]) -> Result<(), VcanSetupError> {
    let _guard = SETUP
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    for &iface in ifaces {
        if !valid_name(iface) {
            return Err(VcanSetupError::BadName {
                iface: iface.to_owned(),
            });
        }
        if !iface_exists(iface)
            && let Err(e) = ip(iface, &["link", "add", "dev", iface, "type", "vcan"])
            // Lost a race against another process: fine, it exists now.
            && !iface_exists(iface)
        {
            return Err(e);
        }
        if !iface_up(iface) {
            ip(iface, &["link", "set", "dev", iface, "up"])?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interface_names_follow_the_kernels_rules() {
        assert!(valid_name("vcan0"));
        assert!(valid_name("actemu-vcan-123"));
        assert!(!valid_name(""));
        assert!(!valid_name("a-name-of-16-byt"));
        assert!(!valid_name("vcan/0"));
        assert!(!valid_name("vcan 0"));
        assert!(!valid_name(".."));
    }

    #[test]
    fn a_bad_name_is_refused_before_running_ip() {
        let err = ensure_vcan(&["no/slash"]).unwrap_err();
        assert!(matches!(err, VcanSetupError::BadName { .. }), "{err}");
        assert_eq!(
            err.to_string(),
            "\"no/slash\" is not a valid interface name (1-15 bytes, no '/', ':', NUL or space)"
        );
    }

    #[test]
    fn loopback_exists_and_a_made_up_name_does_not() {
        // Every Linux network namespace has lo; it is the one interface we can rely on.
        assert!(iface_exists("lo"));
        assert!(!iface_exists("actemu-nonexist"));
        assert!(!iface_up("actemu-nonexist"));
    }
}
