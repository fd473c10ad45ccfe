//! The log's topics as bytes: one CDR encoder per topic and the flag-edge
//! events, shared by the MCAP writer and the live view (`actemu-live`), so
//! that a topic carries the same schema and the same payload in both.

use crate::msgs::{Cdr, EncodedStrings, EventMsg, TickMsg, TimingMsg, encode_strings};
use crate::writer::Topics;
use actemu_core::{ChannelInput, ChannelStatus, Flags, TickTiming};
use actemu_msgs::builtin_interfaces::Time;
use actemu_msgs::control_msgs::DynamicJointState;
use actemu_msgs::sensor_msgs::JointState;
use actemu_msgs::std_msgs::Float64MultiArray;
use actemu_msgs::{DYNAMIC_INTERFACES, JointValues, RosMessage, interface_values};

/// One topic of the log: where it goes and its `ros2msg` schema (message
/// encoding `cdr`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSchema<'a> {
    /// The topic (`/<rig>/joint_states`).
    pub topic: &'a str,
    /// The schema's name, the ROS type (`sensor_msgs/msg/JointState`).
    pub schema_name: &'static str,
    /// The `ros2msg` schema text, dependencies appended.
    pub schema: &'static str,
}

impl Topics {
    /// The topics a viewer plots, with their schemas: joint states, dynamic
    /// joint states, commands, load torque, timing, events (not the
    /// lossless tick, which is for replay).
    pub fn view_schemas(&self) -> [TopicSchema<'_>; 6] {
        let s = |topic, schema_name, schema| TopicSchema {
            topic,
            schema_name,
            schema,
        };
        [
            s(&self.events, EventMsg::ROS_TYPE, EventMsg::SCHEMA),
            s(&self.joint_states, JointState::ROS_TYPE, JointState::SCHEMA),
            s(
                &self.dynamic_joint_states,
                DynamicJointState::ROS_TYPE,
                DynamicJointState::SCHEMA,
            ),
            s(
                &self.commands,
                Float64MultiArray::ROS_TYPE,
                Float64MultiArray::SCHEMA,
            ),
            s(
                &self.load_torque,
                Float64MultiArray::ROS_TYPE,
                Float64MultiArray::SCHEMA,
            ),
            s(&self.timing, TimingMsg::ROS_TYPE, TimingMsg::SCHEMA),
        ]
    }

    /// The lossless tick topic and its schema.
    pub fn tick_schema(&self) -> TopicSchema<'_> {
        TopicSchema {
            topic: &self.tick,
            schema_name: TickMsg::ROS_TYPE,
            schema: TickMsg::SCHEMA,
        }
    }
}

/// Encodes the messages of one rig's ticks (CDR little-endian, into a
/// reused buffer: after the first tick nothing allocates). Each method
/// clears `buf` and writes one whole payload.
#[derive(Debug, Clone)]
pub struct TickEncoder {
    names: Vec<String>,
    /// `names` and [`DYNAMIC_INTERFACES`] as CDR `string[]`, encoded once.
    names_cdr: EncodedStrings,
    interfaces_cdr: EncodedStrings,
}

impl TickEncoder {
    /// An encoder for the actuators `names`, in channel order.
    pub fn new(names: &[String]) -> TickEncoder {
        TickEncoder {
            names: names.to_vec(),
            names_cdr: encode_strings(names),
            interfaces_cdr: encode_strings(&DYNAMIC_INTERFACES),
        }
    }

    /// The actuator names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// `sensor_msgs/msg/JointState`: names, δ, δ̇, effort = TL applied.
    pub fn joint_states(&self, buf: &mut Vec<u8>, stamp: Time, status: &[ChannelStatus]) {
        let n = status.len();
        let mut c = Cdr::new(buf);
        c.time(stamp);
        c.string("");
        c.encoded_strings(&self.names_cdr);
        let j = |i: usize| JointValues::of(&status[i]);
        c.f64s(n, |i| j(i).position);
        c.f64s(n, |i| j(i).velocity);
        c.f64s(n, |i| j(i).effort);
    }

    /// `control_msgs/msg/DynamicJointState`: per actuator the
    /// [`DYNAMIC_INTERFACES`].
    pub fn dynamic_joint_states(&self, buf: &mut Vec<u8>, stamp: Time, status: &[ChannelStatus]) {
        let mut c = Cdr::new(buf);
        c.time(stamp);
        c.string("");
        c.encoded_strings(&self.names_cdr);
        c.len(status.len());
        for s in status {
            c.encoded_strings(&self.interfaces_cdr);
            let v = interface_values(s);
            c.f64s(v.len(), |j| v[j]);
        }
    }

    /// `std_msgs/msg/Float64MultiArray` of the sampled δc.
    pub fn commands(&self, buf: &mut Vec<u8>, inputs: &[ChannelInput]) {
        float64_array(buf, inputs.len(), |i| inputs[i].cmd.value);
    }

    /// `std_msgs/msg/Float64MultiArray` of the sampled TL.
    pub fn load_torque(&self, buf: &mut Vec<u8>, inputs: &[ChannelInput]) {
        float64_array(buf, inputs.len(), |i| inputs[i].load.value);
    }

    /// `actemu_msgs/msg/TickTiming`; `dropped`: ticks the ring has dropped.
    pub fn timing(
        &self,
        buf: &mut Vec<u8>,
        stamp: Time,
        tick: u64,
        timing: TickTiming,
        dropped: u64,
    ) {
        let mut c = Cdr::new(buf);
        c.time(stamp);
        c.u64(tick);
        c.i64(timing.wake_latency_ns);
        c.u64(timing.tet_ns);
        c.u64(timing.overruns);
        c.u64(dropped);
    }

    /// `actemu_msgs/msg/Tick`: the lossless tick (replay reads it).
    #[allow(clippy::too_many_arguments)]
    pub fn tick(
        &self,
        buf: &mut Vec<u8>,
        tick: u64,
        t_s: f64,
        timing: TickTiming,
        dropped: u64,
        inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) {
        let n = status.len();
        let mut c = Cdr::new(buf);
        c.u64(tick);
        c.f64(t_s);
        c.i64(timing.wake_latency_ns);
        c.u64(timing.tet_ns);
        c.u64(timing.overruns);
        c.u64(dropped);
        c.f64s(n, |i| inputs[i].cmd.value);
        c.u64s(n, |i| inputs[i].cmd.seq);
        c.u64s(n, |i| inputs[i].cmd.stamp_ns);
        c.f64s(n, |i| inputs[i].load.value);
        c.u64s(n, |i| inputs[i].load.seq);
        c.u64s(n, |i| inputs[i].load.stamp_ns);
        c.f64s(n, |i| status[i].cmd_applied);
        c.f64s(n, |i| status[i].load_torque);
        c.f64s(n, |i| status[i].delta);
        c.f64s(n, |i| status[i].delta_dot);
        c.f64s(n, |i| status[i].delta_ddot);
        c.u64s(n, |i| status[i].last_seq);
        c.u32s(n, |i| status[i].flags.0);
    }

    /// `actemu_msgs/msg/Event` at `tick`; `channel` is `None` for the
    /// whole rig.
    #[allow(clippy::too_many_arguments)]
    pub fn event(
        &self,
        buf: &mut Vec<u8>,
        stamp: Time,
        tick: u64,
        kind: &str,
        channel: Option<usize>,
        count: u64,
        detail: &str,
        data: &str,
    ) {
        let actuator = channel
            .and_then(|c| self.names.get(c))
            .map(String::as_str)
            .unwrap_or("");
        let mut c = Cdr::new(buf);
        c.time(stamp);
        c.u64(tick);
        c.string(kind);
        c.i32(channel.map(|c| c as i32).unwrap_or(-1));
        c.string(actuator);
        c.u64(count);
        c.string(detail);
        c.string(data);
    }
}

fn float64_array(buf: &mut Vec<u8>, n: usize, f: impl Fn(usize) -> f64) {
    let mut c = Cdr::new(buf);
    c.len(0);
    c.u32(0);
    c.f64s(n, f);
}

/// One event found by [`EdgeEvents::scan`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EdgeEvent {
    /// Event kind (`failure_active`, `timeout`, `overrun`, …).
    pub kind: &'static str,
    /// Channel index, `None` for the whole rig.
    pub channel: Option<usize>,
    /// A count.
    pub count: u64,
    /// Human-readable text.
    pub detail: String,
}

/// The events that a tick's flags and timing imply: flag edges (failure,
/// timeout, rejected input, plant fault) and new overruns, against the
/// ticks scanned before.
#[derive(Debug, Clone)]
pub struct EdgeEvents {
    prev_flags: Vec<Flags>,
    last_overruns: u64,
}

impl EdgeEvents {
    /// For `n` channels, all flags clear and no overrun seen.
    pub fn new(n: usize) -> EdgeEvents {
        EdgeEvents {
            prev_flags: vec![Flags::NONE; n],
            last_overruns: 0,
        }
    }

    /// Calls `emit` for each event of this tick, in order.
    pub fn scan<E>(
        &mut self,
        timing: TickTiming,
        status: &[ChannelStatus],
        mut emit: impl FnMut(EdgeEvent) -> Result<(), E>,
    ) -> Result<(), E> {
        for (i, st) in status.iter().enumerate() {
            let Some(prev) = self.prev_flags.get_mut(i) else {
                break;
            };
            let was_flags = *prev;
            let now = st.flags;
            *prev = now;
            for (flag, on, off) in [
                (Flags::FAILURE, "failure_active", "failure_inactive"),
                (Flags::STALE, "timeout", "timeout_cleared"),
                (Flags::REJECTED, "rejected_input", ""),
                (Flags::PLANT_FAULT, "plant_fault", "plant_fault_cleared"),
            ] {
                let (was, is) = (was_flags.contains(flag), now.contains(flag));
                let kind = if is && !was {
                    on
                } else if was && !is && !off.is_empty() {
                    off
                } else {
                    continue;
                };
                emit(EdgeEvent {
                    kind,
                    channel: Some(i),
                    count: 1,
                    detail: format!("flags {:#x}", now.0),
                })?;
            }
        }
        if timing.overruns > self.last_overruns {
            let new = timing.overruns - self.last_overruns;
            self.last_overruns = timing.overruns;
            emit(EdgeEvent {
                kind: "overrun",
                channel: None,
                count: timing.overruns,
                detail: format!("{new} new overrun(s), {} in total", timing.overruns),
            })?;
        }
        Ok(())
    }
}
