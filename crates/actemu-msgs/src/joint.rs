//! What actemu publishes about its actuators, said once: how a channel's
//! status ([`ChannelStatus`]) maps onto `sensor_msgs/JointState` and
//! `control_msgs/DynamicJointState`. The ROS 2 port and the MCAP log both
//! fill their joint-state messages from here, so a live topic and a logged
//! one carry the same interfaces in the same order.

use crate::control_msgs::{DynamicJointState, InterfaceValue};
use crate::sensor_msgs::JointState;
use crate::std_msgs::Header;
use actemu_core::ChannelStatus;

/// The interface names of every actuator in `dynamic_joint_states`, in the
/// order of [`interface_values`]:
///
/// | name | value | unit |
/// |---|---|---|
/// | `position` | deflection δ as published (after the sensor path) | rad |
/// | `velocity` | rate δ̇ | rad/s |
/// | `acceleration` | acceleration δ̈ | rad/s² |
/// | `command` | the command δc the plant was driven with (after the command path: limits, rate limit, failures) | rad |
/// | `load_torque` | the sampled hinge load torque TL | the model's torque unit (ft-lb in the seed's data sets) |
/// | `flags` | the [`Flags`](actemu_core::Flags) bits as a number | — |
/// | `last_seq` | the sequence number of the last command sampled (0 = none yet); exact below 2⁵³ | — |
///
/// Only append to this list: subscribers may index the values by position.
pub const DYNAMIC_INTERFACES: [&str; 7] = [
    "position",
    "velocity",
    "acceleration",
    "command",
    "load_torque",
    "flags",
    "last_seq",
];

/// One channel's values in `dynamic_joint_states`, in the order of
/// [`DYNAMIC_INTERFACES`].
pub fn interface_values(s: &ChannelStatus) -> [f64; DYNAMIC_INTERFACES.len()] {
    [
        s.delta,
        s.delta_dot,
        s.delta_ddot,
        s.cmd_applied,
        s.load_torque,
        s.flags.0 as f64,
        s.last_seq as f64,
    ]
}

/// One channel's entry of a `sensor_msgs/JointState`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointValues {
    /// Deflection δ as published, rad.
    pub position: f64,
    /// Rate δ̇, rad/s.
    pub velocity: f64,
    /// The sampled hinge load torque TL, the model's torque unit (the
    /// effort the actuator works against).
    pub effort: f64,
}

impl JointValues {
    /// The entry of channel status `s`.
    pub fn of(s: &ChannelStatus) -> JointValues {
        JointValues {
            position: s.delta,
            velocity: s.delta_dot,
            effort: s.load_torque,
        }
    }
}

/// Fills `msg` with the joint state of `status` (one entry per channel,
/// named by `names`), reusing its storage: after the first fill of a given
/// size, refilling allocates nothing.
///
/// `names` and `status` should have the same length (JointState's arrays
/// are empty or as long as `name`).
pub fn fill_joint_state(
    msg: &mut JointState,
    header: &Header,
    names: &[String],
    status: &[ChannelStatus],
) {
    msg.header.clone_from(header);
    clone_names(&mut msg.name, names);
    let v = || status.iter().map(JointValues::of);
    refill(&mut msg.position, v().map(|j| j.position));
    refill(&mut msg.velocity, v().map(|j| j.velocity));
    refill(&mut msg.effort, v().map(|j| j.effort));
}

/// Fills `msg` with the dynamic joint state of `status`: per channel,
/// named by `names`, the interfaces [`DYNAMIC_INTERFACES`] with
/// [`interface_values`]. Reuses its storage like [`fill_joint_state`].
pub fn fill_dynamic_joint_state(
    msg: &mut DynamicJointState,
    header: &Header,
    names: &[String],
    status: &[ChannelStatus],
) {
    msg.header.clone_from(header);
    clone_names(&mut msg.joint_names, names);
    msg.interface_values
        .resize_with(status.len(), InterfaceValue::default);
    for (iv, s) in msg.interface_values.iter_mut().zip(status) {
        if iv.interface_names != DYNAMIC_INTERFACES {
            iv.interface_names = DYNAMIC_INTERFACES.iter().map(|n| n.to_string()).collect();
        }
        refill(&mut iv.values, interface_values(s));
    }
}

fn refill(v: &mut Vec<f64>, values: impl IntoIterator<Item = f64>) {
    v.clear();
    v.extend(values);
}

/// `dst = src.to_vec()` that reuses `dst`'s strings (`clone_from` each).
fn clone_names(dst: &mut Vec<String>, src: &[String]) {
    dst.truncate(src.len());
    let n = dst.len();
    for (d, s) in dst.iter_mut().zip(src) {
        d.clone_from(s);
    }
    dst.extend_from_slice(&src[n..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin_interfaces::Time;
    use actemu_core::Flags;

    fn status(k: u64) -> ChannelStatus {
        let x = k as f64;
        ChannelStatus {
            cmd_applied: x + 0.1,
            load_torque: x + 0.2,
            delta: x + 0.3,
            delta_dot: x + 0.4,
            delta_ddot: x + 0.5,
            last_seq: k + 7,
            flags: Flags(0x21),
            _reserved: 0,
        }
    }

    #[test]
    fn every_interface_maps_its_own_status_field() {
        let s = status(1);
        let v = interface_values(&s);
        let by_name = |n: &str| v[DYNAMIC_INTERFACES.iter().position(|x| *x == n).unwrap()];
        assert_eq!(by_name("position"), s.delta);
        assert_eq!(by_name("velocity"), s.delta_dot);
        assert_eq!(by_name("acceleration"), s.delta_ddot);
        assert_eq!(by_name("command"), s.cmd_applied);
        assert_eq!(by_name("load_torque"), s.load_torque);
        assert_eq!(by_name("flags"), 33.0);
        assert_eq!(by_name("last_seq"), 8.0);
    }

    #[test]
    fn fills_are_idempotent_and_follow_a_change_in_size() {
        let header = Header {
            stamp: Time::from_nanos(1_500_000_000),
            frame_id: String::new(),
        };
        let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let st: Vec<ChannelStatus> = (0..3).map(status).collect();
        let mut js = JointState::default();
        let mut djs = DynamicJointState::default();
        for _ in 0..2 {
            fill_joint_state(&mut js, &header, &names, &st);
            fill_dynamic_joint_state(&mut djs, &header, &names, &st);
        }
        assert_eq!(js.header, header);
        assert_eq!(js.name, names);
        assert_eq!(js.position, [0.3, 1.3, 2.3]);
        assert_eq!(js.velocity, [0.4, 1.4, 2.4]);
        assert_eq!(js.effort, [0.2, 1.2, 2.2]);
        assert_eq!(djs.joint_names, names);
        assert_eq!(djs.interface_values.len(), 3);
        for (iv, s) in djs.interface_values.iter().zip(&st) {
            assert_eq!(iv.interface_names, DYNAMIC_INTERFACES);
            assert_eq!(iv.values, interface_values(s));
        }
        fill_joint_state(&mut js, &header, &names[..1], &st[..1]);
        fill_dynamic_joint_state(&mut djs, &header, &names[..1], &st[..1]);
        assert_eq!((js.name.len(), js.position.len()), (1, 1));
        assert_eq!((djs.joint_names.len(), djs.interface_values.len()), (1, 1));
    }
}
