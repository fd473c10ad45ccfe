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
    fn every_type_is_a_ros2_client_message() {
        // Compile-time: ros2-client's create_publisher/create_subscription
        // require `M: Message`.
        fn is_message<M: Message>() {}
        is_message::<Time>();
        is_message::<std_msgs::Header>();
        is_message::<std_msgs::MultiArrayDimension>();
        is_message::<std_msgs::MultiArrayLayout>();
        is_message::<std_msgs::Float64MultiArray>();
        is_message::<std_msgs::String>();
        is_message::<sensor_msgs::JointState>();
        is_message::<control_msgs::InterfaceValue>();
        is_message::<control_msgs::DynamicJointState>();
        is_message::<control_msgs::MultiDOFCommand>();
        is_message::<diagnostic_msgs::KeyValue>();
        is_message::<diagnostic_msgs::DiagnosticStatus>();
        is_message::<diagnostic_msgs::DiagnosticArray>();
        is_message::<rosgraph_msgs::Clock>();
    }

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

    /// The payload a ros2-client `Publisher` sends (its `DataWriterCdr`
    /// serializes with RustDDS's `CDRSerializerAdapter<M, LittleEndian>` and
    /// prefixes the adapter's representation identifier) equals the MCAP
    /// payload of `encode_cdr_le`: a log and a live topic carry the same bytes.
    fn dds_payload<T: RosMessage>(msg: &T) -> Vec<u8> {
        use ros2_client::dds::rustdds::{CDRSerializerAdapter, no_key::SerializerAdapter};
        type Sa<T> = CDRSerializerAdapter<T, byteorder::LittleEndian>;
        let mut p = <Sa<T> as SerializerAdapter<T>>::output_encoding()
            .to_bytes()
            .to_vec();
        p.extend_from_slice(&[0, 0]); // options
        p.extend_from_slice(&<Sa<T> as SerializerAdapter<T>>::to_bytes(msg).unwrap());
        p
    }

    fn same_as_dds<T: RosMessage>(msg: &T) {
        let mut ours = Vec::new();
        crate::encode_cdr_le(msg, &mut ours).unwrap();
        assert_eq!(ours, dds_payload(msg), "{}", T::ROS_TYPE);
    }

    #[test]
    fn ros2_client_publishes_the_same_bytes_as_encode_cdr_le() {
        let header = std_msgs::Header {
            stamp: Time::from_nanos(-1_700_000_000),
            frame_id: "abc".into(),
        };
        same_as_dds(&sensor_msgs::JointState {
            header: header.clone(),
            name: vec!["δ1".into(), "e".into()],
            position: vec![0.5, -0.25],
            velocity: vec![],
            effort: vec![1.0, 2.0],
        });
        same_as_dds(&std_msgs::Float64MultiArray {
            layout: std_msgs::MultiArrayLayout {
                dim: vec![std_msgs::MultiArrayDimension {
                    label: "x".into(),
                    size: 2,
                    stride: 2,
                }],
                data_offset: 0,
            },
            data: vec![1.5, -2.5],
        });
        same_as_dds(&control_msgs::DynamicJointState {
            header: header.clone(),
            joint_names: vec!["a".into()],
            interface_values: vec![control_msgs::InterfaceValue {
                interface_names: vec!["position".into()],
                values: vec![0.125],
            }],
        });
        same_as_dds(&control_msgs::MultiDOFCommand {
            dof_names: vec!["a".into()],
            values: vec![0.1],
            values_dot: vec![0.2],
        });
        same_as_dds(&diagnostic_msgs::DiagnosticArray {
            header,
            status: vec![diagnostic_msgs::DiagnosticStatus {
                level: diagnostic_msgs::DiagnosticStatus::WARN,
                name: "n".into(),
                message: "m".into(),
                hardware_id: String::new(),
                values: vec![diagnostic_msgs::KeyValue {
                    key: "k".into(),
                    value: "v".into(),
                }],
            }],
        });
        same_as_dds(&rosgraph_msgs::Clock {
            clock: Time { sec: 7, nanosec: 8 },
        });
        same_as_dds(&std_msgs::String { data: "ev".into() });
    }
}
