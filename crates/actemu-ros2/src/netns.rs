//! Network safety for tests: DDS participants of this project's tests only
//! in private network namespaces.
//!
//! The product runs in any network namespace (a rig on a robot network must
//! reach the flight computer and `ros2 topic echo`). The test interlock
//! [`dds_interlock`] is what [`spawn`](crate::spawn) runs before creating a
//! `ros2_client::Context`: when [`REQUIRE_ENV`]`=1` (set by
//! `tools/test-all.sh`, which CI runs) it refuses the host's own network
//! namespace, the one PID 1 is in, so a test that forgot its namespace fails
//! instead of sending DDS traffic off the machine; namespaces a test made
//! (only `lo`, or joined to others by veth pairs) pass. The test peers
//! ([`refuse_host_netns`]) refuse the host namespace always.
//!
//! [`check_private_netns`] is the stricter check of the test harness (only
//! `lo`). [`netns_command`] wraps a command so it runs in a fresh namespace
//! (`unshare -n`, then `lo` up with multicast and the 224.0.0.0/4 route, as
//! these test machines require), and [`rerun_test_in_netns`] re-executes the
//! current test in one.

use std::process::Command;

/// The environment variable set (to `1`) inside a namespace made by
/// [`netns_command`].
pub const NETNS_ENV: &str = "ACTEMU_IN_NETNS";

/// The test interlock's switch: `1` makes [`dds_interlock`] refuse the
/// host's network namespace.
pub const REQUIRE_ENV: &str = "ACTEMU_DDS_REQUIRE_PRIVATE_NETNS";

/// Why the process may not start a DDS participant here.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NetnsError {
    /// [`REQUIRE_ENV`]`=1` and this is the network namespace of PID 1.
    #[error(
        "refusing to start a DDS participant: this is the host's network namespace (the one PID 1 is in, {0}) and ACTEMU_DDS_REQUIRE_PRIVATE_NETNS=1 (the test interlock); run inside a private namespace (unshare -n, see actemu_ros2::netns)"
    )]
    HostNamespace(String),
    /// The namespaces could not be compared (`/proc/<pid>/ns/net`).
    #[error("refusing to start a DDS participant: cannot compare network namespaces: {0}")]
    Unknown(String),
    /// Interfaces other than `lo` exist: this is (probably) the host's
    /// namespace.
    #[error(
        "refusing to start a DDS participant: network interfaces {0:?} besides lo are visible; run inside a private loopback-only namespace (unshare -n, see actemu_ros2::netns)"
    )]
    NotPrivate(Vec<String>),
    /// `lo` is missing or down, or the interface list is unreadable.
    #[error("refusing to start a DDS participant: {0}")]
    NoLoopback(String),
}

/// The test interlock, run before any DDS entity exists: with
/// [`REQUIRE_ENV`]`=1` it is [`refuse_host_netns`]; otherwise every
/// namespace is allowed (the product's normal case).
pub fn dds_interlock() -> Result<(), NetnsError> {
    interlock(std::env::var_os(REQUIRE_ENV).is_some_and(|v| v == "1"))
}

fn interlock(required: bool) -> Result<(), NetnsError> {
    if required {
        refuse_host_netns()
    } else {
        Ok(())
    }
}

/// Refuses the host's network namespace: the one PID 1 is in
/// (`/proc/self/ns/net` and `/proc/1/ns/net` name the same namespace). Any
/// other namespace passes, whatever its interfaces: one made by a test with
/// only `lo`, or joined to another by a veth pair.
///
/// Where `/proc/1/ns/net` cannot be read (from inside a private namespace
/// some kernels deny it even to root), the per-namespace procfs entries
/// decide: `/proc/1/net/dev` and `/proc/self/net/dev` are one inode exactly
/// when the two processes share a network namespace.
pub fn refuse_host_netns() -> Result<(), NetnsError> {
    let same = match (
        std::fs::read_link("/proc/self/ns/net"),
        std::fs::read_link("/proc/1/ns/net"),
    ) {
        (Ok(own), Ok(host)) => (own == host).then(|| host.display().to_string()),
        _ => {
            let ino = |p: &str| {
                std::fs::metadata(p)
                    .map(|m| std::os::unix::fs::MetadataExt::ino(&m))
                    .map_err(|e| NetnsError::Unknown(format!("{p}: {e}")))
            };
            let (own, host) = (ino("/proc/self/net/dev")?, ino("/proc/1/net/dev")?);
            (own == host).then(|| format!("/proc/1/net/dev inode {host}"))
        }
    };
    match same {
        Some(host) => Err(NetnsError::HostNamespace(host)),
        None => Ok(()),
    }
}

/// Checks that the only interface in this network namespace is `lo`, and that
/// it is up with multicast (RustDDS skips interfaces without the MULTICAST
/// flag; Cyclone DDS needs it).
///
/// Asks the kernel (`getifaddrs(3)`, netlink in the caller's own network
/// namespace). Not `/sys/class/net`: sysfs shows the namespace of whoever
/// mounted it, so after a bare `unshare -n` it still lists the host's
/// interfaces.
pub fn check_private_netns() -> Result<(), NetnsError> {
    check_interfaces(&interfaces()?)
}

/// (name, flags) of every interface, from `getifaddrs(3)`.
fn interfaces() -> Result<Vec<(String, u32)>, NetnsError> {
    let mut head: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `head` with a list we free below; we only read
    // the name (a NUL-terminated C string) and the flags of each entry.
    unsafe {
        if libc::getifaddrs(&mut head) != 0 {
            return Err(NetnsError::NoLoopback(format!(
                "getifaddrs failed: {}",
                std::io::Error::last_os_error()
            )));
        }
        let mut out: Vec<(String, u32)> = Vec::new();
        let mut p = head;
        while !p.is_null() {
            let name = std::ffi::CStr::from_ptr((*p).ifa_name)
                .to_string_lossy()
                .into_owned();
            let flags = (*p).ifa_flags;
            if !out.iter().any(|(n, _)| *n == name) {
                out.push((name, flags));
            }
            p = (*p).ifa_next;
        }
        libc::freeifaddrs(head);
        out.sort();
        Ok(out)
    }
}

fn check_interfaces(ifaces: &[(String, u32)]) -> Result<(), NetnsError> {
    let others: Vec<String> = ifaces
        .iter()
        .filter(|(n, _)| n != "lo")
        .map(|(n, _)| n.clone())
        .collect();
    if !others.is_empty() {
        return Err(NetnsError::NotPrivate(others));
    }
    let Some((_, flags)) = ifaces.first() else {
        return Err(NetnsError::NoLoopback("no lo interface".into()));
    };
    let (up, multicast) = (libc::IFF_UP as u32, libc::IFF_MULTICAST as u32);
    if flags & up == 0 || flags & multicast == 0 {
        return Err(NetnsError::NoLoopback(format!(
            "lo is not up with multicast (flags {flags:#x}); run `ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo`"
        )));
    }
    Ok(())
}

/// The shell prologue that prepares `lo` in a fresh namespace.
pub const LO_SETUP: &str =
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";

/// `program args…` wrapped to run in a fresh private network namespace with
/// only `lo` (up, multicast, 224.0.0.0/4 routed to it) and
/// [`NETNS_ENV`]`=1`: `unshare -n -- sh -c '<LO_SETUP> && exec "$0" "$@"'`.
/// As root it uses `unshare -n`; otherwise `unshare -rn` (a user namespace
/// mapping the caller to root, where unprivileged user namespaces are
/// allowed). Needs util-linux `unshare` and iproute2 `ip`.
pub fn netns_command(program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut c = Command::new("unshare");
    // SAFETY: geteuid has no preconditions and cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    c.arg(if root { "-n" } else { "-rn" })
        .arg("--")
        .arg("sh")
        .arg("-c")
        .arg(format!("{LO_SETUP} && exec \"$0\" \"$@\""))
        .arg(program)
        .env(NETNS_ENV, "1");
    c
}

/// True inside a namespace made by [`netns_command`] that passes
/// [`check_private_netns`].
pub fn in_private_netns() -> bool {
    std::env::var_os(NETNS_ENV).is_some() && check_private_netns().is_ok()
}

/// For `#[test]` functions that start DDS participants: outside a private
/// namespace, re-runs exactly this test (`name` as given by the harness,
/// e.g. `module::test_name`) of the current test binary inside a fresh one
/// and panics if it failed; returns `false`, and the caller returns. Inside
/// the namespace it returns `true` and the caller runs the test body.
///
/// ```no_run
/// #[test]
/// fn talks_dds() {
///     if !actemu_ros2::netns::rerun_test_in_netns("talks_dds") {
///         return;
///     }
///     // … DDS participants are safe here …
/// }
/// ```
pub fn rerun_test_in_netns(name: &str) -> bool {
    if std::env::var_os(NETNS_ENV).is_some() {
        if let Err(e) = check_private_netns() {
            panic!("{NETNS_ENV} is set but {e}");
        }
        return true;
    }
    let exe = std::env::current_exe().expect("current test binary");
    let status = netns_command(exe)
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
        .status()
        .expect("running unshare (util-linux) to make a private network namespace");
    assert!(
        status.success(),
        "{name} failed inside its network namespace: {status}"
    );
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn list(x: &[(&str, u32)]) -> Vec<(String, u32)> {
        x.iter().map(|(n, f)| (n.to_string(), *f)).collect()
    }

    #[test]
    fn guard_refuses_any_interface_besides_lo() {
        assert_eq!(
            check_interfaces(&list(&[("eth0", 0x1003), ("lo", 0x1009)])),
            Err(NetnsError::NotPrivate(vec!["eth0".into()]))
        );
    }

    #[test]
    fn guard_needs_lo_up_with_multicast() {
        assert!(matches!(
            check_interfaces(&list(&[("lo", 0x8)])),
            Err(NetnsError::NoLoopback(_))
        ));
        assert_eq!(check_interfaces(&list(&[("lo", 0x1009)])), Ok(()));
        assert!(matches!(
            check_interfaces(&[]),
            Err(NetnsError::NoLoopback(_))
        ));
    }

    #[test]
    fn guard_refuses_the_host_namespace_of_this_machine() {
        // This machine's host namespace has more than lo; a machine whose
        // host has only lo would pass, which is safe (nothing to leak to).
        let ifs = interfaces().unwrap();
        if ifs.iter().any(|(n, _)| n != "lo") {
            assert!(matches!(
                check_private_netns(),
                Err(NetnsError::NotPrivate(_))
            ));
        }
    }

    #[test]
    fn interlock_is_off_unless_required() {
        assert_eq!(interlock(false), Ok(()));
    }

    #[test]
    fn interlock_refuses_the_host_namespace() {
        // The test process itself, where cargo runs it: in the host's
        // namespace (PID 1's) it must refuse. The independent check: the
        // two namespace links are readable there and equal.
        let own = std::fs::read_link("/proc/self/ns/net").unwrap();
        if std::fs::read_link("/proc/1/ns/net").is_ok_and(|host| host == own) {
            assert!(
                matches!(interlock(true), Err(NetnsError::HostNamespace(_))),
                "{own:?}"
            );
        }
    }

    #[test]
    fn interlock_passes_in_a_private_namespace_joined_by_a_veth_pair() {
        if !rerun_test_in_netns(
            "netns::tests::interlock_passes_in_a_private_namespace_joined_by_a_veth_pair",
        ) {
            return;
        }
        // A veth pair in this private namespace: no longer loopback-only,
        // still not the host's namespace.
        let st = Command::new("ip")
            .args([
                "link", "add", "ilk0", "type", "veth", "peer", "name", "ilk1",
            ])
            .status()
            .unwrap();
        assert!(st.success());
        assert!(matches!(
            check_private_netns(),
            Err(NetnsError::NotPrivate(_))
        ));
        assert_eq!(interlock(true), Ok(()));
        assert_eq!(refuse_host_netns(), Ok(()));
    }

    #[test]
    fn netns_command_runs_with_only_lo() {
        // A real namespace: the child sees only lo, up with multicast, and
        // the guard passes there.
        let out = netns_command("sh")
            .args(["-c", "ls /proc/self/net/dev >/dev/null; tail -n +3 /proc/self/net/dev | cut -d: -f1 | tr -d ' '; echo $ACTEMU_IN_NETNS; ip -o link show lo"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        let s = String::from_utf8(out.stdout).unwrap();
        let lines: Vec<&str> = s.lines().collect();
        // /proc/self/net/dev is per network namespace: only lo.
        assert_eq!(lines[0], "lo", "{s}");
        assert_eq!(lines[1], "1");
        assert!(
            lines[2].contains("MULTICAST") && lines[2].contains(",UP"),
            "{s}"
        );
    }
}
