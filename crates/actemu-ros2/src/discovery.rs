//! Which DDS domain and which networks the port's participant uses, from
//! the rig's `[ros2]` keys and the ROS 2 environment, the way rmw does it:
//!
//! - domain: the rig's `domain_id`, else `ROS_DOMAIN_ID`, else 0;
//! - discovery range: the rig's `discovery_range`, else
//!   `ROS_AUTOMATIC_DISCOVERY_RANGE` (`LOCALHOST` | `SUBNET` | `OFF` |
//!   `SYSTEM_DEFAULT`), else `ROS_LOCALHOST_ONLY=1` (LOCALHOST), else
//!   SUBNET (the system default);
//! - `interfaces`: under SUBNET, only the IPv4 addresses of these interfaces.
//!
//! # What RustDDS 0.15 can do
//! `DomainParticipantBuilder::with_only_networks(addrs)` restricts multicast
//! joins, multicast sends and the unicast locators advertised in discovery
//! to the interfaces whose address is listed; `same_host_loopback(bool)`
//! switches the SPDP announcements to `127.0.0.1`. It cannot bind its
//! unicast sockets to an address: they stay bound to `0.0.0.0` (a host that
//! knows the port numbers can still send to them), and it has no static
//! peers (`ROS_STATIC_PEERS` is not supported).
//!
//! - LOCALHOST: only `127.0.0.1` (multicast on `lo` if it has the MULTICAST
//!   flag, SPDP to the loopback ports): peers on other hosts never learn a
//!   locator of this node.
//! - OFF: no network at all (no multicast, no locator advertised, no
//!   loopback SPDP): nothing discovers the node.
//! - SUBNET: every multicast-capable interface, or those of `interfaces`.

use std::net::{IpAddr, Ipv4Addr};

use ros2_client::dds::rustdds::DomainParticipantBuilder;
use serde::Deserialize;

/// `ROS_AUTOMATIC_DISCOVERY_RANGE`: how far the node is discoverable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscoveryRange {
    /// This host only.
    Localhost,
    /// The attached networks (ROS 2's default).
    Subnet,
    /// No discovery.
    Off,
    /// The system default (SUBNET).
    SystemDefault,
}

impl DiscoveryRange {
    /// The value as ROS 2 spells it in the environment.
    pub fn as_env(self) -> &'static str {
        match self {
            DiscoveryRange::Localhost => "LOCALHOST",
            DiscoveryRange::Subnet => "SUBNET",
            DiscoveryRange::Off => "OFF",
            DiscoveryRange::SystemDefault => "SYSTEM_DEFAULT",
        }
    }

    fn from_env(s: &str) -> Option<DiscoveryRange> {
        Some(match s {
            "LOCALHOST" => DiscoveryRange::Localhost,
            "SUBNET" => DiscoveryRange::Subnet,
            "OFF" => DiscoveryRange::Off,
            "SYSTEM_DEFAULT" => DiscoveryRange::SystemDefault,
            _ => return None,
        })
    }

    /// SYSTEM_DEFAULT resolved (to SUBNET).
    pub fn effective(self) -> DiscoveryRange {
        match self {
            DiscoveryRange::SystemDefault => DiscoveryRange::Subnet,
            r => r,
        }
    }
}

/// The domain and networks the participant uses, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NetworkChoice {
    /// The DDS domain id.
    pub domain_id: u16,
    /// Where it came from, e.g. `"the rig's ros2.domain_id"`.
    pub domain_source: String,
    /// The effective discovery range (never SYSTEM_DEFAULT).
    pub range: DiscoveryRange,
    /// Where it came from.
    pub range_source: String,
    /// Interfaces DDS is pinned to (SUBNET only; empty: all).
    pub interfaces: Vec<String>,
}

impl NetworkChoice {
    /// Resolves the rig's keys against the environment `env` (a lookup such
    /// as `|k| std::env::var(k).ok()`). An unusable environment value is an
    /// error naming the variable.
    pub fn resolve(
        domain_id: Option<u16>,
        range: Option<DiscoveryRange>,
        interfaces: &[String],
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<NetworkChoice, String> {
        let (domain_id, domain_source) = match domain_id {
            Some(d) => (
                d,
                "the rig's ros2.domain_id (overrides ROS_DOMAIN_ID)".to_string(),
            ),
            None => match env("ROS_DOMAIN_ID").filter(|v| !v.trim().is_empty()) {
                Some(v) => match v.trim().parse::<u16>() {
                    Ok(d) if d <= 232 => (d, format!("ROS_DOMAIN_ID={d}")),
                    _ => return Err(format!("ROS_DOMAIN_ID={v:?}: must be 0..=232")),
                },
                None => (
                    0,
                    "the default (no ros2.domain_id, ROS_DOMAIN_ID unset)".into(),
                ),
            },
        };
        let (r, range_source) = match range {
            Some(r) => (r, "the rig's ros2.discovery_range".to_string()),
            None => match env("ROS_AUTOMATIC_DISCOVERY_RANGE").filter(|v| !v.is_empty()) {
                Some(v) => match DiscoveryRange::from_env(v.trim()) {
                    Some(r) => (r, format!("ROS_AUTOMATIC_DISCOVERY_RANGE={}", r.as_env())),
                    None => {
                        return Err(format!(
                            "ROS_AUTOMATIC_DISCOVERY_RANGE={v:?}: must be LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT"
                        ));
                    }
                },
                None if env("ROS_LOCALHOST_ONLY").is_some_and(|v| v.trim() == "1") => {
                    (DiscoveryRange::Localhost, "ROS_LOCALHOST_ONLY=1".into())
                }
                None => (DiscoveryRange::Subnet, "the default".into()),
            },
        };
        let range = r.effective();
        Ok(NetworkChoice {
            domain_id,
            domain_source,
            range,
            range_source,
            interfaces: if range == DiscoveryRange::Subnet {
                interfaces.to_vec()
            } else {
                Vec::new()
            },
        })
    }

    /// One line for `check` and the banner.
    pub fn describe(&self) -> String {
        let nets = match self.range {
            DiscoveryRange::Localhost => "this host only (127.0.0.1)".to_string(),
            DiscoveryRange::Off => "off: no network, nothing discovers the node".to_string(),
            _ if self.interfaces.is_empty() => "every multicast-capable interface".to_string(),
            _ => format!("interfaces {}", self.interfaces.join(", ")),
        };
        format!(
            "DDS domain {} (from {}); discovery {} (from {}): {nets}",
            self.domain_id,
            self.domain_source,
            self.range.as_env(),
            self.range_source
        )
    }

    /// The RustDDS participant builder for this choice; `interfaces` are
    /// looked up now (an unknown interface, or one without an IPv4
    /// address, is an error naming it).
    pub fn builder(&self) -> Result<DomainParticipantBuilder, String> {
        let b = DomainParticipantBuilder::new(self.domain_id);
        Ok(match self.range {
            DiscoveryRange::Localhost => b
                .with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)])
                .same_host_loopback(true),
            DiscoveryRange::Off => b
                .with_only_networks(Vec::<IpAddr>::new())
                .same_host_loopback(false),
            _ if self.interfaces.is_empty() => b,
            _ => b.with_only_networks(interface_addrs(&self.interfaces)?),
        })
    }
}

/// The IPv4 addresses of the named interfaces, from `getifaddrs(3)`.
pub fn interface_addrs(names: &[String]) -> Result<Vec<IpAddr>, String> {
    let all = ipv4_addrs()?;
    let mut out = Vec::new();
    for n in names {
        let mine: Vec<IpAddr> = all
            .iter()
            .filter(|(name, _)| name == n)
            .map(|(_, a)| IpAddr::V4(*a))
            .collect();
        if mine.is_empty() {
            let mut have: Vec<&str> = all.iter().map(|(n, _)| n.as_str()).collect();
            have.dedup();
            return Err(format!(
                "ros2.interfaces: no interface {n:?} with an IPv4 address here (have: {})",
                have.join(", ")
            ));
        }
        out.extend(mine);
    }
    Ok(out)
}

fn ipv4_addrs() -> Result<Vec<(String, Ipv4Addr)>, String> {
    let mut head: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `head` with a list freed below; each entry's
    // name is a NUL-terminated C string and its address, when non-null and
    // of family AF_INET, a sockaddr_in.
    unsafe {
        if libc::getifaddrs(&mut head) != 0 {
            return Err(format!(
                "getifaddrs failed: {}",
                std::io::Error::last_os_error()
            ));
        }
        let mut out = Vec::new();
        let mut p = head;
        while !p.is_null() {
            let a = (*p).ifa_addr;
            if !a.is_null() && (*a).sa_family as i32 == libc::AF_INET {
                let sin = &*(a as *const libc::sockaddr_in);
                let name = std::ffi::CStr::from_ptr((*p).ifa_name)
                    .to_string_lossy()
                    .into_owned();
                out.push((name, Ipv4Addr::from(u32::from_be(sin.sin_addr.s_addr))));
            }
            p = (*p).ifa_next;
        }
        libc::freeifaddrs(head);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(kv: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| kv.iter().find(|(a, _)| *a == k).map(|(_, v)| v.to_string())
    }

    #[test]
    fn domain_from_rig_then_env_then_zero() {
        let e = env(&[("ROS_DOMAIN_ID", "7")]);
        let c = NetworkChoice::resolve(Some(3), None, &[], &e).unwrap();
        assert_eq!(c.domain_id, 3);
        assert!(c.domain_source.contains("rig"), "{c:?}");
        let c = NetworkChoice::resolve(None, None, &[], &e).unwrap();
        assert_eq!(
            (c.domain_id, c.domain_source.as_str()),
            (7, "ROS_DOMAIN_ID=7")
        );
        let c = NetworkChoice::resolve(None, None, &[], env(&[])).unwrap();
        assert_eq!(c.domain_id, 0);
        for bad in ["233", "x", "-1"] {
            let e = NetworkChoice::resolve(None, None, &[], env(&[("ROS_DOMAIN_ID", bad)]))
                .unwrap_err();
            assert!(e.starts_with("ROS_DOMAIN_ID="), "{e}");
        }
    }

    #[test]
    fn range_from_rig_then_env_then_localhost_only_then_subnet() {
        let r = |rig, kv: &[(&str, &str)]| NetworkChoice::resolve(None, rig, &[], env(kv));
        assert_eq!(r(None, &[]).unwrap().range, DiscoveryRange::Subnet);
        assert_eq!(
            r(None, &[("ROS_LOCALHOST_ONLY", "1")]).unwrap().range,
            DiscoveryRange::Localhost
        );
        assert_eq!(
            r(None, &[("ROS_LOCALHOST_ONLY", "0")]).unwrap().range,
            DiscoveryRange::Subnet
        );
        // The newer variable wins over the deprecated one.
        let c = r(
            None,
            &[
                ("ROS_LOCALHOST_ONLY", "1"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF"),
            ],
        )
        .unwrap();
        assert_eq!(c.range, DiscoveryRange::Off);
        assert_eq!(c.range_source, "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF");
        assert_eq!(
            r(None, &[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SYSTEM_DEFAULT")])
                .unwrap()
                .range,
            DiscoveryRange::Subnet
        );
        // The rig wins over both.
        let c = r(
            Some(DiscoveryRange::Subnet),
            &[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")],
        )
        .unwrap();
        assert_eq!(c.range, DiscoveryRange::Subnet);
        let e = r(None, &[("ROS_AUTOMATIC_DISCOVERY_RANGE", "lan")]).unwrap_err();
        assert!(
            e.contains("LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT"),
            "{e}"
        );
    }

    #[test]
    fn interfaces_apply_under_subnet_only() {
        let ifs = vec!["lo".to_string()];
        let c = NetworkChoice::resolve(None, None, &ifs, env(&[])).unwrap();
        assert_eq!(c.interfaces, ifs);
        assert!(c.describe().contains("interfaces lo"), "{}", c.describe());
        let c =
            NetworkChoice::resolve(None, Some(DiscoveryRange::Localhost), &ifs, env(&[])).unwrap();
        assert!(c.interfaces.is_empty());
    }

    #[test]
    fn interface_addrs_name_an_unknown_interface() {
        assert!(
            interface_addrs(&["lo".into()])
                .unwrap()
                .contains(&IpAddr::V4(Ipv4Addr::LOCALHOST))
        );
        let e = interface_addrs(&["nosuch0".into()]).unwrap_err();
        assert!(e.contains("\"nosuch0\""), "{e}");
    }
}
