//! The ROS 2 messages actemu speaks, in one place: serde structs whose fields
//! follow the ROS 2 Jazzy `.msg` order, each with its ROS type name, its DDS
//! type name and its `ros2msg` schema text, plus CDR (XCDR1) encoding with the
//! 4-byte encapsulation header for MCAP. The MCAP recorder and the ROS 2 port
//! both use these definitions, so a log and a live topic carry the same bytes.
//! It also holds the one mapping of a channel's status onto
//! `sensor_msgs/JointState` and `control_msgs/DynamicJointState`.
//! This crate does no I/O and, by default, does not depend on ros2-client; the
//! `ros2` feature adds `impl ros2_client::Message` for every type.
//!
//! # Overview
//!
//! - [`RosMessage`]: the names and the schema of a message type.
//! - [`encode_cdr_le`] / [`decode_cdr`]: a message to and from a CDR payload
//!   with its encapsulation header, as MCAP's `cdr` message encoding and
//!   rosbag2 store it.
//! - The message types, one module per ROS package: [`builtin_interfaces`],
//!   [`std_msgs`], [`sensor_msgs`], [`control_msgs`], [`diagnostic_msgs`],
//!   [`rosgraph_msgs`].
//! - The joint-state mapping, said once for the ROS 2 port and the MCAP log:
//!   [`DYNAMIC_INTERFACES`] with [`interface_values`], [`JointValues`], and
//!   [`fill_joint_state`] / [`fill_dynamic_joint_state`] from
//!   [`actemu_core::ChannelStatus`].
//!
//! # Example
//!
//! ```
//! use actemu_msgs::{RosMessage, decode_cdr, encode_cdr_le, sensor_msgs::JointState};
//!
//! let js = JointState {
//!     name: vec!["elevon_l".into()],
//!     position: vec![0.01],
//!     velocity: vec![0.2],
//!     effort: vec![-3.5],
//!     ..JointState::default()
//! };
//! assert_eq!(JointState::ROS_TYPE, "sensor_msgs/msg/JointState");
//! assert_eq!(JointState::DDS_TYPE, "sensor_msgs::msg::dds_::JointState_");
//! assert!(JointState::SCHEMA.contains("MSG: std_msgs/Header"));
//!
//! let mut buf = Vec::new();
//! encode_cdr_le(&js, &mut buf)?;
//! assert_eq!(buf[..4], [0x00, 0x01, 0x00, 0x00]);
//! let back: JointState = decode_cdr(&buf)?;
//! assert_eq!(back, js);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod cdr;
mod joint;
mod msgs;
#[cfg(feature = "ros2")]
mod ros2;

pub use crate::cdr::{
    CDR_BE_HEADER, CDR_LE_HEADER, DecodeError, EncodeError, decode_cdr, encode_cdr_le,
};
pub use crate::joint::{
    DYNAMIC_INTERFACES, JointValues, fill_dynamic_joint_state, fill_joint_state, interface_values,
};
pub use crate::msgs::{
    RosMessage, builtin_interfaces, control_msgs, diagnostic_msgs, rosgraph_msgs, sensor_msgs,
    std_msgs,
};
#[cfg(feature = "ros2")]
pub use crate::ros2::message_type_name;
