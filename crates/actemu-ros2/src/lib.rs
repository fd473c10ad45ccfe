//! The actemu ROS 2 port on ros2-client (pure Rust over RustDDS; no ROS
//! install needed): a node that takes actuator commands and load torques the
//! way ros2_control's forward_command_controller publishes them, publishes
//! joint states, dynamic joint states, `/diagnostics` and (in lockstep)
//! `/clock`, and accepts run-time failure requests. It binds to actemu-core
//! only through the hand-off types (`InputWriter`, `OutputReceiver`,
//! `FailureSender`), on the runner's tokio runtime; the real-time thread never
//! waits on DDS. It does not build rigs or run the tick.
//!
//! # Overview
//! - [`Ros2Config`]: the rig's `[ros2]` section; [`Ros2Config::validate`].
//! - [`spawn`] → [`PortHandle`] ([`PortHandle::stats`] → [`PortStats`],
//!   [`PortHandle::shutdown`]); [`SpawnOptions`] for the failure queue and
//!   `/clock`.
//! - [`discovery`]: the DDS domain and networks from the rig and the ROS 2
//!   environment (`ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE`,
//!   `ROS_LOCALHOST_ONLY`), and what RustDDS can do with them.
//! - [`netns`]: the test interlock (`ACTEMU_DDS_REQUIRE_PRIVATE_NETNS=1`
//!   refuses the host's namespace) and the test harness that re-runs a test
//!   inside a private namespace.
//! - `~/set_failure` takes actemu-core's failure request syntax, one
//!   request per message ([`actemu_core::FailureRequest`]).
//!
//! # Topics (`~` = `<namespace>/<node_name>`)
//! | topic | type | direction | QoS |
//! |---|---|---|---|
//! | `~/commands` | std_msgs/Float64MultiArray, one value per actuator in config order, rad | in | `commands_qos` (reliable, keep-last 10) |
//! | `~/commands_named` | control_msgs/MultiDOFCommand (`dof_names`, `values`; `values_dot` ignored) | in | `commands_qos` |
//! | `~/load_torque` | std_msgs/Float64MultiArray, one per actuator, model torque unit | in | `commands_qos` |
//! | `~/set_failure` | std_msgs/String, one [`actemu_core::FailureRequest`] (e.g. `rudder stuck`, `* clear`) | in | `commands_qos` |
//! | `~/joint_states` | sensor_msgs/JointState: position δ, velocity δ̇, effort TL | out | `states_qos` (best-effort, keep-last 5) |
//! | `~/dynamic_joint_states` | control_msgs/DynamicJointState, interfaces [`DYNAMIC_INTERFACES`] | out | `states_qos` |
//! | `/diagnostics` | diagnostic_msgs/DiagnosticArray, every `diagnostics_period_s`: `<node>: timing`, `<node>: ros2 port`, `<node>: <section> port`, `<node>/<actuator>`, `hardware_id` = the rig's name | out | reliable (never waits), keep-last 10 |
//! | `/clock` | rosgraph_msgs/Clock, lockstep with `clock = "publish"` | out | best-effort, keep-last 1 |
//! | `/clock` | rosgraph_msgs/Clock, lockstep with `clock = "follow"`: releases the ticks | in | best-effort, keep-last 10 |
//!
//! A message of the wrong length, or a named command with an unknown or
//! repeated name, is rejected whole, logged and counted; nothing of it is
//! staged. Every accepted input message gets the next port sequence number
//! (1, 2, …), which the state echoes as `last_seq`.
//!
//! # Runtime
//! [`spawn`] creates the DDS participant, the node and every endpoint
//! synchronously (so errors come back at start-up), then spawns two tasks on
//! the runner's tokio runtime: ros2-client's spinner, and the port task that
//! `select!`s over the four input streams, the tick waiter (an eventfd the
//! real-time thread writes after each tick is in the ring,
//! [`actemu_core::notify`]; without one, a poll every
//! `max(dt · state_decimation, 1 ms)`) and the diagnostics interval. RustDDS adds its own two threads per participant (event loop,
//! discovery). Upstream Atostek/ros2-client#58 reports tokio-spawned
//! endpoints that never match; with this layout (entities created outside
//! the runtime, streams polled by one task, a multi-thread runtime with one
//! worker, as the runner uses) matching works in both directions against
//! ros2-client and Cyclone DDS peers (tests/dds.rs), so no separate executor
//! thread is needed.
//!
//! Publishing never blocks in real time: states are best-effort by default
//! and every reliable writer uses `WhenFull::Fail` (a full window is counted
//! in [`PortStats::publish_errors`]). In a paced lockstep run
//! ([`SpawnOptions::permit`]) the states are reliable with a send window of
//! `states_qos.depth` samples and a publish waits for room: the run goes at
//! its subscribers' pace and drops nothing.
//!
//! # Example
//! ```
//! use actemu_ros2::{Ros2Config, netns};
//! let cfg: Ros2Config = toml::from_str("node_name = \"bench\"")?;
//! cfg.validate()?;
//! // Under the test interlock, spawn(...) refuses the host's namespace:
//! if netns::dds_interlock().is_err() {
//!     println!("ACTEMU_DDS_REQUIRE_PRIVATE_NETNS=1 in the host namespace: DDS is refused");
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod config;
pub mod discovery;
pub mod netns;
mod port;
mod section;

pub use crate::config::{
    ClockSource, CommandsType, QosConfig, Reliability, Ros2Config, Ros2ConfigError, StampMode,
    TopicNames,
};
pub use crate::discovery::{DiscoveryRange, NetworkChoice};
pub use crate::port::{PortHandle, PortOpenError, PortStats, SpawnOptions, spawn};
/// The interface names of `~/dynamic_joint_states`, per actuator: the one
/// list of [`actemu_msgs::DYNAMIC_INTERFACES`] (also what the MCAP log
/// records), re-exported here for the port's users.
pub use actemu_msgs::DYNAMIC_INTERFACES;
