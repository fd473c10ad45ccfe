//! The message types, their names and their `ros2msg` schemas.
//!
//! Field lists are the ROS 2 Jazzy ones, checked against the upstream `.msg`
//! files (cited on each type) and, by `tests/cdr_oracle.py`, against the Jazzy
//! type store that the `rosbags` Python package ships. The definition texts
//! below carry the field and constant lines only (no comments), with every
//! non-primitive type written fully qualified (`std_msgs/Header`), which every
//! `ros2msg` reader resolves.

use serde::{Deserialize, Serialize};

/// A ROS 2 message type: its names and its `ros2msg` schema.
///
/// Implemented by every message struct of this crate. The CDR layout is the
/// serde field order, which is the `.msg` field order.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> {
    /// The ROS package, e.g. `"sensor_msgs"`.
    const PACKAGE: &'static str;
    /// The type name inside the package, e.g. `"JointState"`.
    const NAME: &'static str;
    /// The ROS type name, `<pkg>/msg/<Type>`, e.g. `"sensor_msgs/msg/JointState"`.
    /// rosbag2 and this project use it as the MCAP schema name.
    const ROS_TYPE: &'static str;
    /// The DDS type name, `<pkg>::msg::dds_::<Type>_`, e.g.
    /// `"sensor_msgs::msg::dds_::JointState_"`: what a ROS 2 node advertises
    /// in discovery and a foreign DDS peer must use to match.
    const DDS_TYPE: &'static str;
    /// This type's own `.msg` text (field and constant lines, no dependencies).
    const DEFINITION: &'static str;
    /// The complete `ros2msg` schema for MCAP: [`DEFINITION`](Self::DEFINITION)
    /// followed by the definition of every type it uses, recursively, each
    /// once, each preceded by a line of 80 `=` and a line `MSG: <pkg>/<Type>`.
    /// This is the layout rosbag2 writes (rosbag2
    /// `docs/message_definition_encoding.md`) and that the `mcap_ros2`
    /// Python decoder and Foxglove read.
    const SCHEMA: &'static str;
}

// Each definition is a macro that expands to a string literal, so that the
// schemas can be assembled with `concat!` at compile time: no allocation, and
// `SCHEMA` is a `&'static str` the MCAP writer can take as is.
macro_rules! def_time {
    () => {
        "int32 sec\nuint32 nanosec"
    };
}
macro_rules! def_header {
    () => {
        "builtin_interfaces/Time stamp\nstring frame_id"
    };
}
macro_rules! def_multi_array_dimension {
    () => {
        "string label\nuint32 size\nuint32 stride"
    };
}
macro_rules! def_multi_array_layout {
    () => {
        "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset"
    };
}
macro_rules! def_float64_multi_array {
    () => {
        "std_msgs/MultiArrayLayout layout\nfloat64[] data"
    };
}
macro_rules! def_string {
    () => {
        "string data"
    };
}
macro_rules! def_joint_state {
    () => {
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort"
    };
}
macro_rules! def_interface_value {
    () => {
        "string[] interface_names\nfloat64[] values"
    };
}
macro_rules! def_dynamic_joint_state {
    () => {
        "std_msgs/Header header\nstring[] joint_names\ncontrol_msgs/InterfaceValue[] interface_values"
    };
}
macro_rules! def_multi_dof_command {
    () => {
        "string[] dof_names\nfloat64[] values\nfloat64[] values_dot"
    };
}
macro_rules! def_key_value {
    () => {
        "string key\nstring value"
    };
}
macro_rules! def_diagnostic_status {
    () => {
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values"
    };
}
macro_rules! def_diagnostic_array {
    () => {
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status"
    };
}
macro_rules! def_clock {
    () => {
        "builtin_interfaces/Time clock"
    };
}

/// Implements [`RosMessage`] for `$ty`. `$def` names the definition macro of
/// the type, each `$dep => $dep_def` one type it uses (transitively, each
/// once, depth first in field order, as rosbag2 appends them).
macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal, $def:ident $(, $dep:literal => $dep_def:ident)* $(,)?) => {
        impl $crate::msgs::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const ROS_TYPE: &'static str = concat!($pkg, "/msg/", $name);
            const DDS_TYPE: &'static str = concat!($pkg, "::msg::dds_::", $name, "_");
            const DEFINITION: &'static str = $def!();
            const SCHEMA: &'static str = concat!(
                $def!(),
                $(
                    "\n================================================================================\nMSG: ",
                    $dep,
                    "\n",
                    $dep_def!(),
                )*
            );
        }
    };
}

/// `builtin_interfaces`: time stamps.
pub mod builtin_interfaces {
    use super::*;

    /// `builtin_interfaces/msg/Time`: a point in time, `sec + nanosec·1e-9`
    /// seconds, with `nanosec` in `[0, 1e9)` (so −1.7 s is `{sec: −2,
    /// nanosec: 3e8}`).
    ///
    /// Defined here rather than reusing `ros2_client::builtin_interfaces::Time`
    /// because this crate must not need ros2-client, and because that type
    /// stores nanoseconds and converts on every (de)serialization, while this
    /// one is the wire layout itself. With the `ros2` feature, `From`
    /// converts between the two.
    ///
    /// Source: ros2/rcl_interfaces (jazzy) `builtin_interfaces/msg/Time.msg`.
    #[derive(
        Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize,
    )]
    pub struct Time {
        /// Whole seconds (may be negative).
        pub sec: i32,
        /// Nanoseconds added to `sec`, in `[0, 1e9)`.
        pub nanosec: u32,
    }

    impl Time {
        /// The time `0 s`.
        pub const ZERO: Time = Time { sec: 0, nanosec: 0 };

        /// The time `ns` nanoseconds after the epoch (or before it, if
        /// negative), with `nanosec` in `[0, 1e9)` as the message requires.
        /// Saturates at the `i32` range of `sec` (about ±68 years).
        pub fn from_nanos(ns: i64) -> Time {
            let sec = ns.div_euclid(1_000_000_000);
            let nanosec = ns.rem_euclid(1_000_000_000) as u32;
            if sec > i64::from(i32::MAX) {
                Time {
                    sec: i32::MAX,
                    nanosec: 999_999_999,
                }
            } else if sec < i64::from(i32::MIN) {
                Time {
                    sec: i32::MIN,
                    nanosec: 0,
                }
            } else {
                Time {
                    sec: sec as i32,
                    nanosec,
                }
            }
        }

        /// This time in nanoseconds; exact for every value (an `i32` of
        /// seconds times 1e9 plus a `u32` fits an `i64`).
        pub fn to_nanos(self) -> i64 {
            i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
        }
    }

    ros_message!(Time, "builtin_interfaces", "Time", def_time);
}

/// `std_msgs`: header, multi-arrays, string.
pub mod std_msgs {
    use super::builtin_interfaces::Time;
    use super::*;

    /// `std_msgs/msg/Header`: time stamp and coordinate frame of a message.
    /// (ROS 2 has no `seq` field, unlike ROS 1.)
    ///
    /// Source: ros2/common_interfaces (jazzy) `std_msgs/msg/Header.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Header {
        /// When the data was taken.
        pub stamp: Time,
        /// The coordinate frame the data is in.
        pub frame_id: std::string::String,
    }

    /// `std_msgs/msg/MultiArrayDimension`: one dimension of a multi-array.
    ///
    /// Source: ros2/common_interfaces (jazzy) `std_msgs/msg/MultiArrayDimension.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct MultiArrayDimension {
        /// Label of the dimension.
        pub label: std::string::String,
        /// Number of elements along this dimension.
        pub size: u32,
        /// Stride of this dimension, in elements.
        pub stride: u32,
    }

    /// `std_msgs/msg/MultiArrayLayout`: the shape of a multi-array.
    ///
    /// Source: ros2/common_interfaces (jazzy) `std_msgs/msg/MultiArrayLayout.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct MultiArrayLayout {
        /// The dimensions, outermost first; empty for a flat vector (what
        /// ros2_control's forward_command_controller sends).
        pub dim: Vec<MultiArrayDimension>,
        /// Padding elements at the front of `data`.
        pub data_offset: u32,
    }

    /// `std_msgs/msg/Float64MultiArray`: an array of `f64` with its layout.
    /// actemu uses it for commands δc and load torques TL, one value per
    /// actuator in configuration order.
    ///
    /// Source: ros2/common_interfaces (jazzy) `std_msgs/msg/Float64MultiArray.msg`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct Float64MultiArray {
        /// The layout of `data`.
        pub layout: MultiArrayLayout,
        /// The values.
        pub data: Vec<f64>,
    }

    /// `std_msgs/msg/String`: one string (used for event text).
    ///
    /// Source: ros2/common_interfaces (jazzy) `std_msgs/msg/String.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct String {
        /// The text (UTF-8).
        pub data: std::string::String,
    }

    ros_message!(Header, "std_msgs", "Header", def_header,
        "builtin_interfaces/Time" => def_time);
    ros_message!(
        MultiArrayDimension,
        "std_msgs",
        "MultiArrayDimension",
        def_multi_array_dimension
    );
    ros_message!(MultiArrayLayout, "std_msgs", "MultiArrayLayout", def_multi_array_layout,
        "std_msgs/MultiArrayDimension" => def_multi_array_dimension);
    ros_message!(Float64MultiArray, "std_msgs", "Float64MultiArray", def_float64_multi_array,
        "std_msgs/MultiArrayLayout" => def_multi_array_layout,
        "std_msgs/MultiArrayDimension" => def_multi_array_dimension);
    ros_message!(String, "std_msgs", "String", def_string);
}

/// `sensor_msgs`: joint states.
pub mod sensor_msgs {
    use super::std_msgs::Header;
    use super::*;

    /// `sensor_msgs/msg/JointState`: name, position, velocity and effort per
    /// joint (the arrays are either empty or as long as `name`). actemu
    /// publishes δ as position, δ̇ as velocity and the load torque TL as
    /// effort.
    ///
    /// Source: ros2/common_interfaces (jazzy) `sensor_msgs/msg/JointState.msg`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct JointState {
        /// Stamp and frame.
        pub header: Header,
        /// Joint names.
        pub name: Vec<String>,
        /// Positions (rad or m).
        pub position: Vec<f64>,
        /// Velocities (rad/s or m/s).
        pub velocity: Vec<f64>,
        /// Efforts (N·m or N; actemu: the model's torque unit).
        pub effort: Vec<f64>,
    }

    ros_message!(JointState, "sensor_msgs", "JointState", def_joint_state,
        "std_msgs/Header" => def_header,
        "builtin_interfaces/Time" => def_time);
}

/// `control_msgs`: ros2_control's dynamic joint states and multi-DOF commands.
pub mod control_msgs {
    use super::std_msgs::Header;
    use super::*;

    /// `control_msgs/msg/InterfaceValue`: named interface values of one joint,
    /// e.g. `["position", "velocity"]` → `[0.1, 0.0]`.
    ///
    /// Source: ros-controls/control_msgs (Jazzy release, 5.x)
    /// `control_msgs/msg/InterfaceValue.msg`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct InterfaceValue {
        /// Interface names.
        pub interface_names: Vec<String>,
        /// One value per interface name.
        pub values: Vec<f64>,
    }

    /// `control_msgs/msg/DynamicJointState`: every interface of every joint,
    /// as ros2_control's joint_state_broadcaster publishes it. actemu sends
    /// the interfaces [`DYNAMIC_INTERFACES`](crate::DYNAMIC_INTERFACES) per
    /// actuator.
    ///
    /// Source: ros-controls/control_msgs (Jazzy release, 5.x)
    /// `control_msgs/msg/DynamicJointState.msg`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct DynamicJointState {
        /// Stamp and frame.
        pub header: Header,
        /// Joint names.
        pub joint_names: Vec<String>,
        /// One entry per joint name.
        pub interface_values: Vec<InterfaceValue>,
    }

    /// `control_msgs/msg/MultiDOFCommand`: values (and their derivatives) for
    /// named degrees of freedom, e.g. commands addressed by actuator name.
    ///
    /// Source: ros-controls/control_msgs (Jazzy release, 5.x)
    /// `control_msgs/msg/MultiDOFCommand.msg`.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct MultiDOFCommand {
        /// Names of the degrees of freedom.
        pub dof_names: Vec<String>,
        /// One value per name.
        pub values: Vec<f64>,
        /// The first derivative of each value (may be empty).
        pub values_dot: Vec<f64>,
    }

    ros_message!(
        InterfaceValue,
        "control_msgs",
        "InterfaceValue",
        def_interface_value
    );
    ros_message!(DynamicJointState, "control_msgs", "DynamicJointState", def_dynamic_joint_state,
        "std_msgs/Header" => def_header,
        "builtin_interfaces/Time" => def_time,
        "control_msgs/InterfaceValue" => def_interface_value);
    ros_message!(
        MultiDOFCommand,
        "control_msgs",
        "MultiDOFCommand",
        def_multi_dof_command
    );
}

/// `diagnostic_msgs`: the `/diagnostics` topic.
pub mod diagnostic_msgs {
    use super::std_msgs::Header;
    use super::*;

    /// `diagnostic_msgs/msg/KeyValue`: one named value of a status.
    ///
    /// Source: ros2/common_interfaces (jazzy) `diagnostic_msgs/msg/KeyValue.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct KeyValue {
        /// What is measured.
        pub key: String,
        /// The measured value, as text.
        pub value: String,
    }

    /// `diagnostic_msgs/msg/DiagnosticStatus`: the state of one component.
    ///
    /// Source: ros2/common_interfaces (jazzy) `diagnostic_msgs/msg/DiagnosticStatus.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct DiagnosticStatus {
        /// One of [`OK`](Self::OK), [`WARN`](Self::WARN),
        /// [`ERROR`](Self::ERROR), [`STALE`](Self::STALE) (a `byte`, one
        /// octet on the wire).
        pub level: u8,
        /// The component's name.
        pub name: String,
        /// A human-readable summary of the status.
        pub message: String,
        /// Identifies the hardware.
        pub hardware_id: String,
        /// Named values.
        pub values: Vec<KeyValue>,
    }

    impl DiagnosticStatus {
        /// Level: everything is fine.
        pub const OK: u8 = 0;
        /// Level: a warning.
        pub const WARN: u8 = 1;
        /// Level: an error.
        pub const ERROR: u8 = 2;
        /// Level: no recent data.
        pub const STALE: u8 = 3;
    }

    /// `diagnostic_msgs/msg/DiagnosticArray`: the statuses of several
    /// components, as published on `/diagnostics`.
    ///
    /// Source: ros2/common_interfaces (jazzy) `diagnostic_msgs/msg/DiagnosticArray.msg`.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct DiagnosticArray {
        /// Stamp and frame.
        pub header: Header,
        /// The statuses.
        pub status: Vec<DiagnosticStatus>,
    }

    ros_message!(KeyValue, "diagnostic_msgs", "KeyValue", def_key_value);
    ros_message!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus", def_diagnostic_status,
        "diagnostic_msgs/KeyValue" => def_key_value);
    ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray", def_diagnostic_array,
        "std_msgs/Header" => def_header,
        "builtin_interfaces/Time" => def_time,
        "diagnostic_msgs/DiagnosticStatus" => def_diagnostic_status,
        "diagnostic_msgs/KeyValue" => def_key_value);
}

/// `rosgraph_msgs`: the simulated clock.
pub mod rosgraph_msgs {
    use super::builtin_interfaces::Time;
    use super::*;

    /// `rosgraph_msgs/msg/Clock`: the time on `/clock`, which nodes with
    /// `use_sim_time` follow (actemu publishes it in lockstep mode).
    ///
    /// Source: ros2/rcl_interfaces (jazzy) `rosgraph_msgs/msg/Clock.msg`.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct Clock {
        /// The current simulated time.
        pub clock: Time,
    }

    ros_message!(Clock, "rosgraph_msgs", "Clock", def_clock,
        "builtin_interfaces/Time" => def_time);
}

#[cfg(test)]
mod tests {
    use super::builtin_interfaces::Time;
    use super::control_msgs::*;
    use super::diagnostic_msgs::*;
    use super::rosgraph_msgs::Clock;
    use super::sensor_msgs::JointState;
    use super::std_msgs::{self, *};
    use super::*;
    use std::collections::{BTreeMap, BTreeSet};

    /// (short name `pkg/Type`, DEFINITION, SCHEMA) of every type.
    fn all() -> Vec<(std::string::String, &'static str, &'static str)> {
        fn one<T: RosMessage>() -> (std::string::String, &'static str, &'static str) {
            (
                format!("{}/{}", T::PACKAGE, T::NAME),
                T::DEFINITION,
                T::SCHEMA,
            )
        }
        vec![
            one::<Time>(),
            one::<Header>(),
            one::<MultiArrayDimension>(),
            one::<MultiArrayLayout>(),
            one::<Float64MultiArray>(),
            one::<std_msgs::String>(),
            one::<JointState>(),
            one::<InterfaceValue>(),
            one::<DynamicJointState>(),
            one::<MultiDOFCommand>(),
            one::<KeyValue>(),
            one::<DiagnosticStatus>(),
            one::<DiagnosticArray>(),
            one::<Clock>(),
        ]
    }

    const PRIMITIVES: &[&str] = &[
        "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
        "uint64", "float32", "float64", "string", "wstring",
    ];

    /// The non-primitive field types a definition uses.
    fn used_types(def: &str) -> BTreeSet<std::string::String> {
        def.lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(|t| t.split('[').next().unwrap_or(t).to_owned())
            .filter(|t| !PRIMITIVES.contains(&t.as_str()))
            .collect()
    }

    #[test]
    fn names_follow_the_ros_and_dds_conventions() {
        assert_eq!(JointState::ROS_TYPE, "sensor_msgs/msg/JointState");
        assert_eq!(JointState::DDS_TYPE, "sensor_msgs::msg::dds_::JointState_");
        assert_eq!(
            Float64MultiArray::DDS_TYPE,
            "std_msgs::msg::dds_::Float64MultiArray_"
        );
        assert_eq!(Time::DDS_TYPE, "builtin_interfaces::msg::dds_::Time_");
        assert_eq!(Clock::ROS_TYPE, "rosgraph_msgs/msg/Clock");
        assert_eq!(
            DynamicJointState::DDS_TYPE,
            "control_msgs::msg::dds_::DynamicJointState_"
        );
    }

    #[test]
    fn every_schema_is_its_definition_followed_by_exactly_its_dependency_closure() {
        let defs: BTreeMap<_, _> = all().into_iter().map(|(n, d, _)| (n, d)).collect();
        let sep = format!("\n{}\nMSG: ", "=".repeat(80));
        for (name, def, schema) in all() {
            let mut parts = schema.split(sep.as_str());
            assert_eq!(
                parts.next(),
                Some(def),
                "{name}: schema must start with its definition"
            );
            let mut sections = BTreeMap::new();
            for part in parts {
                let (dep, body) = part.split_once('\n').expect("MSG: line then body");
                assert_eq!(Some(&body), defs.get(dep), "{name}: section {dep}");
                assert!(
                    sections.insert(dep.to_owned(), body).is_none(),
                    "{name}: {dep} twice"
                );
            }
            // The closure of the root's used types, computed from the
            // definitions themselves, must be exactly the appended sections.
            let mut want = BTreeSet::new();
            let mut todo: Vec<_> = used_types(def).into_iter().collect();
            while let Some(t) = todo.pop() {
                if want.insert(t.clone()) {
                    let d = defs
                        .get(&t)
                        .unwrap_or_else(|| panic!("{name}: unknown type {t}"));
                    todo.extend(used_types(d));
                }
            }
            let got: BTreeSet<_> = sections.keys().cloned().collect();
            assert_eq!(got, want, "{name}: dependency sections");
        }
    }

    #[test]
    fn diagnostic_level_constants_match_the_schema() {
        for (c, v) in [
            ("OK", DiagnosticStatus::OK),
            ("WARN", DiagnosticStatus::WARN),
            ("ERROR", DiagnosticStatus::ERROR),
            ("STALE", DiagnosticStatus::STALE),
        ] {
            assert!(
                DiagnosticStatus::DEFINITION.contains(&format!("byte {c}={v}\n")),
                "{c}"
            );
        }
    }

    #[test]
    fn time_from_nanos_keeps_nanosec_in_range_for_negative_times() {
        assert_eq!(
            Time::from_nanos(-1_700_000_000),
            Time {
                sec: -2,
                nanosec: 300_000_000
            }
        );
        assert_eq!(
            Time::from_nanos(1_700_000_000),
            Time {
                sec: 1,
                nanosec: 700_000_000
            }
        );
        assert_eq!(
            Time::from_nanos(-1),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        for ns in [0, 1, -1, 999_999_999, -1_000_000_000, 1_234_567_890_123] {
            assert_eq!(Time::from_nanos(ns).to_nanos(), ns);
        }
        assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
        assert_eq!(
            Time::from_nanos(i64::MIN),
            Time {
                sec: i32::MIN,
                nanosec: 0
            }
        );
    }
}
