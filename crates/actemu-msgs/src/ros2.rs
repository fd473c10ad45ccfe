//! ros2-client integration (feature `ros2`).
//!
//! ros2-client 0.12.1 declares `pub trait Message: Serialize +
//! DeserializeOwned {}` with no blanket impl (it implements it one by one for
//! its own types, `String`, the integers and `Vec<T: Message>`; see its
//! `src/message.rs`), so every type needs an explicit impl, and by the orphan
//! rule that impl must live here, beside the types.

use ros2_client::{Message, MessageTypeName};

use crate::builtin_interfaces::Time;
use crate::msgs::RosMessage;
use crate::{control_msgs, diagnostic_msgs, rosgraph_msgs, sensor_msgs, std_msgs};

impl Message for Time {}
impl Message for std_msgs::Header {}
impl Message for std_msgs::MultiArrayDimension {}
impl Message for std_msgs::MultiArrayLayout {}
impl Message for std_msgs::Float64MultiArray {}
impl Message for std_msgs::String {}
impl Message for sensor_msgs::JointState {}
impl Message for control_msgs::InterfaceValue {}
impl Message for control_msgs::DynamicJointState {}
impl Message for control_msgs::MultiDOFCommand {}
impl Message for diagnostic_msgs::KeyValue {}
impl Message for diagnostic_msgs::DiagnosticStatus {}
impl Message for diagnostic_msgs::DiagnosticArray {}
impl Message for rosgraph_msgs::Clock {}

/// The ros2-client type name of `T`, for `Node::create_topic`; it maps to the
/// DDS type name [`RosMessage::DDS_TYPE`].
pub fn message_type_name<T: RosMessage>() -> MessageTypeName {
    MessageTypeName::new(T::PACKAGE, T::NAME)
}

impl From<ros2_client::builtin_interfaces::Time> for Time {
    /// Same instant; ros2-client stores nanoseconds since the epoch.
    fn from(t: ros2_client::builtin_interfaces::Time) -> Time {
        Time::from_nanos(t.to_nanos())
    }
}

impl From<Time> for ros2_client::builtin_interfaces::Time {
    /// Same instant (exact: every `Time` fits ros2-client's `i64` of
    /// nanoseconds).
    fn from(t: Time) -> ros2_client::builtin_interfaces::Time {
        ros2_client::builtin_interfaces::Time::from_nanos(t.to_nanos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_type_name_maps_to_the_dds_type_name() {
        let n = message_type_name::<sensor_msgs::JointState>();
        assert_eq!(n.dds_msg_type(), sensor_msgs::JointState::DDS_TYPE);
        let n = message_type_name::<control_msgs::MultiDOFCommand>();
        assert_eq!(n.dds_msg_type(), control_msgs::MultiDOFCommand::DDS_TYPE);
    }

    #[test]
    fn time_converts_both_ways_with_ros2_client_time() {
        for ns in [0i64, 1, -1, -1_700_000_000, 1_765_000_000_123_456_789] {
            let ours = Time::from_nanos(ns);
            let theirs: ros2_client::builtin_interfaces::Time = ours.into();
            assert_eq!(theirs.to_nanos(), ns);
            assert_eq!(Time::from(theirs), ours);
        }
    }

    #[test]
    fn ros2_client_time_has_our_wire_layout() {
        // ros2-client serializes its Time through {sec: i32, nanosec: u32};
        // the bytes must equal ours, so either type can go on the wire.
        let ns = -1_700_000_000;
        let theirs = ros2_client::builtin_interfaces::Time::from_nanos(ns);
        let a = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&theirs).unwrap();
        let b = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&Time::from_nanos(ns)).unwrap();
        assert_eq!(a, b);
    }
}
