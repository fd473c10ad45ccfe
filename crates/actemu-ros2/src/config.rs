//! The rig's `[ros2]` section.

use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};
use serde::Deserialize;

use crate::discovery::{DiscoveryRange, NetworkChoice};

/// What `header.stamp` of the state messages is in real time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StampMode {
    /// The CLOCK_REALTIME time of the tick's deadline (default): the sample
    /// of tick k is the output at the end of its hold interval, stamped
    /// with the wall-clock time that interval started.
    #[default]
    Deadline,
    /// The wall clock when the port started plus k·dt
    /// ([`crate::PortHandle::stamp_epoch_ns`]): the tick index can be read
    /// back from the stamp, but stamps lag the wall clock by every skipped
    /// period. For tools that index samples by tick.
    Tick,
}

/// Who keeps the time of a lockstep run (`actemu run --lockstep`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockSource {
    /// actemu is the clock (default): it steps as fast as its subscribers
    /// take the states (back-pressure) and publishes `/clock` with the model
    /// time of each tick, for nodes running with `use_sim_time`.
    #[default]
    Publish,
    /// A simulator is the clock: the rig steps as an external `/clock`
    /// (rosgraph_msgs/Clock) advances, every tick k with k·dt ≤ the clock's
    /// time, and publishes no `/clock` of its own. Inputs that arrived
    /// before a `/clock` message are applied at the ticks it releases.
    Follow,
}

/// The message type of `~/commands`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
pub enum CommandsType {
    /// std_msgs/Float64MultiArray, one value per actuator in config order
    /// (forward_command_controller).
    #[default]
    #[serde(rename = "std_msgs/Float64MultiArray")]
    Float64MultiArray,
    /// sensor_msgs/JointState, `position` by joint `name` (any subset, any
    /// order; velocity and effort ignored), as topic_based_ros2_control's
    /// hardware interface publishes its commands.
    #[serde(rename = "sensor_msgs/JointState")]
    JointState,
}

/// Per-topic names (`[ros2.topics]`): absolute (`"/joint_states"`) or
/// relative to the node (`"cmd"` = `~/cmd`); unset keeps the default.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopicNames {
    /// `~/commands`.
    pub commands: Option<String>,
    /// `~/commands_named`.
    pub commands_named: Option<String>,
    /// `~/load_torque`.
    pub load_torque: Option<String>,
    /// `~/set_failure`.
    pub set_failure: Option<String>,
    /// `~/joint_states`.
    pub joint_states: Option<String>,
    /// `~/dynamic_joint_states`.
    pub dynamic_joint_states: Option<String>,
    /// `/diagnostics`.
    pub diagnostics: Option<String>,
    /// `/clock`.
    pub clock: Option<String>,
}

/// DDS reliability of one group of topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Reliable; a full send window fails the publish (counted), it never
    /// waits (`WhenFull::Fail`).
    Reliable,
    /// Best-effort ("sensor data").
    BestEffort,
}

/// QoS of one group of topics: reliability and keep-last depth (always
/// volatile).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QosConfig {
    /// Reliability.
    pub reliability: Reliability,
    /// Keep-last history depth (≥ 1).
    pub depth: usize,
}

impl QosConfig {
    /// The ros2-client profile: volatile, keep-last `depth`; reliable uses
    /// `WhenFull::Fail`, never `Block` nor the default `Wait(100 ms)`, so a
    /// publish on the data path can never stall the port's task.
    pub fn profile(&self) -> QosProfile {
        let p = QosProfile::subscription_default()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: self.depth });
        match self.reliability {
            Reliability::Reliable => p.reliability_reliable(WhenFull::Fail),
            Reliability::BestEffort => p.reliability_best_effort(),
        }
    }

    /// The profile of paced lockstep states: reliable, keep-last `depth`
    /// (the send window), and a publish waits up to `wait` for room.
    pub fn paced_profile(&self, wait: std::time::Duration) -> QosProfile {
        QosProfile::subscription_default()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: self.depth })
            .reliability_reliable(WhenFull::Wait(wait))
    }
}

fn default_namespace() -> String {
    "/".into()
}
fn default_node_name() -> String {
    "actemu".into()
}
fn default_one() -> u32 {
    1
}
fn default_commands_qos() -> QosConfig {
    QosConfig {
        reliability: Reliability::Reliable,
        depth: 10,
    }
}
fn default_states_qos() -> QosConfig {
    QosConfig {
        reliability: Reliability::BestEffort,
        depth: 5,
    }
}
fn default_diag_period() -> f64 {
    1.0
}
fn default_subscriber_timeout() -> f64 {
    30.0
}

/// The `[ros2]` section of a rig config.
///
/// ```
/// let cfg: actemu_ros2::Ros2Config = toml::from_str(r#"
///     namespace = "/hil"
///     node_name = "servo_bench"
///     domain_id = 3
///     state_decimation = 2
///     commands_qos = { reliability = "reliable", depth = 10 }
/// "#)?;
/// cfg.validate()?;
/// assert_eq!(cfg.topic_prefix(), "/hil/servo_bench");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Config {
    /// Node namespace, absolute (default `"/"`).
    #[serde(default = "default_namespace")]
    pub namespace: String,
    /// Node name (default `"actemu"`); the node's private topics (`~/x`)
    /// are `<namespace>/<node_name>/x`.
    #[serde(default = "default_node_name")]
    pub node_name: String,
    /// DDS domain id, 0..=232; overrides `ROS_DOMAIN_ID` (unset: that
    /// variable, else 0).
    #[serde(default)]
    pub domain_id: Option<u16>,
    /// How far the node is discoverable: `localhost`, `subnet`, `off` or
    /// `system_default`; overrides `ROS_AUTOMATIC_DISCOVERY_RANGE` and
    /// `ROS_LOCALHOST_ONLY` (unset: those, else SUBNET). See
    /// [`crate::discovery`].
    #[serde(default)]
    pub discovery_range: Option<DiscoveryRange>,
    /// Under SUBNET, pin DDS to these interfaces (their IPv4 addresses are
    /// the only ones joined, sent from and advertised; RustDDS still binds
    /// its unicast sockets to 0.0.0.0). Empty (default): every
    /// multicast-capable interface.
    #[serde(default)]
    pub interfaces: Vec<String>,
    /// What `header.stamp` is in real time (default `deadline`; in
    /// lockstep it is always model time).
    #[serde(default)]
    pub stamps: StampMode,
    /// The type of `~/commands` (default std_msgs/Float64MultiArray).
    #[serde(default)]
    pub commands_type: CommandsType,
    /// Topic names, per topic.
    #[serde(default)]
    pub topics: TopicNames,
    /// Publish `~/joint_states` and `~/dynamic_joint_states` every n-th tick
    /// (default 1: every tick).
    #[serde(default = "default_one")]
    pub state_decimation: u32,
    /// QoS of the command inputs (default reliable, keep-last 10, like
    /// rclcpp's default and `ros2 topic pub`).
    #[serde(default = "default_commands_qos")]
    pub commands_qos: QosConfig,
    /// QoS of the state outputs (default best-effort, keep-last 5, the
    /// "sensor data" profile).
    #[serde(default = "default_states_qos")]
    pub states_qos: QosConfig,
    /// Period of `/diagnostics`, s (default 1.0).
    #[serde(default = "default_diag_period")]
    pub diagnostics_period_s: f64,
    /// In lockstep: who keeps the time (default `publish`: actemu does).
    /// `follow` needs `actemu run --lockstep`.
    #[serde(default)]
    pub clock: ClockSource,
    /// In lockstep: tick 0 waits until a state topic (`~/joint_states` or
    /// `~/dynamic_joint_states`) has this many matched subscribers (default
    /// 1; 0 starts at once).
    #[serde(default = "default_one")]
    pub min_subscribers: u32,
    /// In lockstep: how long tick 0 waits for them, s (default 30); then
    /// the run stops with an error.
    #[serde(default = "default_subscriber_timeout")]
    pub subscriber_timeout_s: f64,
}

impl Default for Ros2Config {
    fn default() -> Ros2Config {
        Ros2Config {
            namespace: default_namespace(),
            node_name: default_node_name(),
            domain_id: None,
            discovery_range: None,
            interfaces: Vec::new(),
            stamps: StampMode::Deadline,
            commands_type: CommandsType::Float64MultiArray,
            topics: TopicNames::default(),
            state_decimation: 1,
            commands_qos: default_commands_qos(),
            states_qos: default_states_qos(),
            diagnostics_period_s: default_diag_period(),
            clock: ClockSource::Publish,
            min_subscribers: 1,
            subscriber_timeout_s: default_subscriber_timeout(),
        }
    }
}

/// An invalid `[ros2]` key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Ros2ConfigError {
    /// A key is outside its range.
    #[error("ros2.{key}: {expected} (got {got})")]
    Invalid {
        /// The key, e.g. `states_qos.depth`.
        key: &'static str,
        /// What is expected.
        expected: &'static str,
        /// The value given.
        got: String,
    },
}

fn valid_token(s: &str) -> bool {
    // ROS 2 name rules (REP/design "Topic and Service name mapping"):
    // alphanumerics and underscores, not starting with a digit, no "__".
    !s.is_empty()
        && !s.starts_with(|c: char| c.is_ascii_digit())
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !s.contains("__")
}

impl Ros2Config {
    /// Checks every key; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Ros2ConfigError> {
        let bad = |key, expected, got: String| Err(Ros2ConfigError::Invalid { key, expected, got });
        let ns_ok = self.namespace == "/"
            || (self.namespace.starts_with('/')
                && !self.namespace.ends_with('/')
                && self.namespace[1..].split('/').all(valid_token));
        if !ns_ok {
            return bad(
                "namespace",
                "an absolute ROS 2 namespace like \"/\" or \"/hil/rig1\"",
                format!("{:?}", self.namespace),
            );
        }
        if !valid_token(&self.node_name) {
            return bad(
                "node_name",
                "a ROS 2 name (letters, digits, single underscores, not starting with a digit)",
                format!("{:?}", self.node_name),
            );
        }
        // RTPS port mapping: 7400 + 250·domain must fit in u16 (ROS 2 docs: 0..=232).
        if let Some(d) = self.domain_id.filter(|d| *d > 232) {
            return bad("domain_id", "0..=232", d.to_string());
        }
        if let Some(i) = self
            .interfaces
            .iter()
            .find(|i| i.is_empty() || i.len() > 15)
        {
            return bad(
                "interfaces",
                "interface names (1 to 15 characters)",
                format!("{i:?}"),
            );
        }
        let t = &self.topics;
        for (key, v) in [
            ("topics.commands", &t.commands),
            ("topics.commands_named", &t.commands_named),
            ("topics.load_torque", &t.load_torque),
            ("topics.set_failure", &t.set_failure),
            ("topics.joint_states", &t.joint_states),
            ("topics.dynamic_joint_states", &t.dynamic_joint_states),
            ("topics.diagnostics", &t.diagnostics),
            ("topics.clock", &t.clock),
        ] {
            if let Some(name) = v {
                let rel = name.strip_prefix('/').unwrap_or(name);
                if !rel.split('/').all(valid_token) {
                    return bad(
                        key,
                        "a ROS 2 topic name, absolute (\"/joint_states\") or relative to the node (\"cmd\")",
                        format!("{name:?}"),
                    );
                }
            }
        }
        if self.state_decimation == 0 {
            return bad("state_decimation", "≥ 1", "0".into());
        }
        if self.commands_qos.depth < 1 {
            return bad(
                "commands_qos.depth",
                "≥ 1",
                self.commands_qos.depth.to_string(),
            );
        }
        if self.states_qos.depth < 1 {
            return bad("states_qos.depth", "≥ 1", self.states_qos.depth.to_string());
        }
        if !(self.diagnostics_period_s.is_finite() && self.diagnostics_period_s >= 0.01) {
            return bad(
                "diagnostics_period_s",
                "a finite period ≥ 0.01 s",
                self.diagnostics_period_s.to_string(),
            );
        }
        if !(self.subscriber_timeout_s.is_finite() && self.subscriber_timeout_s > 0.0) {
            return bad(
                "subscriber_timeout_s",
                "a finite time > 0 s",
                self.subscriber_timeout_s.to_string(),
            );
        }
        Ok(())
    }

    /// The domain and networks with the process environment applied.
    pub fn network(&self) -> Result<NetworkChoice, String> {
        self.network_with(|k| std::env::var(k).ok())
    }

    /// [`network`](Self::network) against the environment `env`.
    pub fn network_with(
        &self,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<NetworkChoice, String> {
        NetworkChoice::resolve(self.domain_id, self.discovery_range, &self.interfaces, env)
    }

    /// The (namespace, base name) of a topic: `remap` if set (absolute, or
    /// relative to the node's private namespace), else `default_ns` /
    /// `base`.
    pub fn topic_name(
        &self,
        remap: &Option<String>,
        default_ns: &str,
        base: &str,
    ) -> (String, String) {
        let full = match remap {
            None => return (default_ns.to_string(), base.to_string()),
            Some(r) if r.starts_with('/') => r.clone(),
            Some(r) => format!("{}/{r}", self.topic_prefix()),
        };
        match full.rsplit_once('/') {
            Some(("", b)) => ("/".into(), b.into()),
            Some((ns, b)) => (ns.into(), b.into()),
            None => ("/".into(), full),
        }
    }

    /// The namespace of the node's private topics, `<namespace>/<node_name>`
    /// (ros2-client 0.12 does not expand `~`, so the port spells it out).
    pub fn topic_prefix(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.node_name)
        } else {
            format!("{}/{}", self.namespace, self.node_name)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_section_gives_the_documented_defaults() {
        let c: Ros2Config = toml::from_str("").unwrap();
        assert_eq!(c, Ros2Config::default());
        assert_eq!(c.commands_qos.reliability, Reliability::Reliable);
        assert_eq!(c.states_qos.reliability, Reliability::BestEffort);
        assert_eq!(c.topic_prefix(), "/actemu");
        c.validate().unwrap();
    }

    #[test]
    fn unknown_keys_are_errors() {
        let e = toml::from_str::<Ros2Config>("domian_id = 3").unwrap_err();
        assert!(e.to_string().contains("domian_id"), "{e}");
        let e = toml::from_str::<Ros2Config>(
            "states_qos = { reliability = \"best_effort\", depth = 1, x = 2 }",
        )
        .unwrap_err();
        assert!(e.to_string().contains('x'), "{e}");
    }

    #[test]
    fn validate_names_the_bad_key() {
        let cases: [(&str, &str); 6] = [
            ("namespace = \"hil\"", "ros2.namespace"),
            ("namespace = \"/hil/\"", "ros2.namespace"),
            ("node_name = \"9lives\"", "ros2.node_name"),
            ("domain_id = 233", "ros2.domain_id"),
            (
                "states_qos = { reliability = \"best_effort\", depth = 0 }",
                "ros2.states_qos.depth",
            ),
            ("diagnostics_period_s = 0.0", "ros2.diagnostics_period_s"),
        ];
        for (toml_src, key) in cases {
            let c: Ros2Config = toml::from_str(toml_src).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.starts_with(key), "{toml_src}: {e}");
        }
    }

    #[test]
    fn topics_are_remapped_per_topic() {
        let c: Ros2Config = toml::from_str(
            "namespace = \"/hil\"\nnode_name = \"emu\"\ncommands_type = \"sensor_msgs/JointState\"\n[topics]\njoint_states = \"/joint_states\"\ncommands = \"hw/joint_commands\"\n",
        )
        .unwrap();
        c.validate().unwrap();
        assert_eq!(c.commands_type, CommandsType::JointState);
        let t = &c.topics;
        assert_eq!(
            c.topic_name(&t.joint_states, "/x", "joint_states"),
            ("/".into(), "joint_states".into())
        );
        assert_eq!(
            c.topic_name(&t.commands, "/hil/emu", "commands"),
            ("/hil/emu/hw".into(), "joint_commands".into())
        );
        assert_eq!(
            c.topic_name(&t.clock, "/", "clock"),
            ("/".into(), "clock".into())
        );
        let bad: Ros2Config = toml::from_str("[topics]\nclock = \"/a//b\"").unwrap();
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .starts_with("ros2.topics.clock")
        );
        assert!(toml::from_str::<Ros2Config>("[topics]\nstates = \"x\"").is_err());
        assert!(toml::from_str::<Ros2Config>("commands_type = \"JointState\"").is_err());
    }

    #[test]
    fn reliable_qos_never_waits() {
        use ros2_client::qos::Reliability as R;
        let p = default_commands_qos().profile();
        assert_eq!(
            p.reliability,
            R::Reliable {
                when_full: WhenFull::Fail
            }
        );
        assert_eq!(p.history, History::KeepLast { depth: 10 });
        assert_eq!(default_states_qos().profile().reliability, R::BestEffort);
    }
}
