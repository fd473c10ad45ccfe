//! actemu's own message types for the log (`actemu_msgs/msg/*`), with their
//! `ros2msg` schemas, and a hand-written CDR (XCDR1, little endian) encoder
//! for the per-tick hot path. The encoder produces exactly the bytes that
//! [`actemu_msgs::encode_cdr_le`] produces (checked by the tests below) but
//! writes straight into a reused buffer from slices, without building the
//! message structs.

use actemu_msgs::RosMessage;
use actemu_msgs::builtin_interfaces::Time;
use serde::{Deserialize, Serialize};

/// `actemu_msgs/msg/Tick`: one tick of the rig, losslessly — the sampled
/// inputs (value, sequence number and arrival stamp of δc and TL) and the
/// complete status of every channel, one array element per actuator in
/// configuration order. CDR stores every `float64` as its 8 IEEE-754 bytes,
/// so bit patterns (NaN payloads included) survive; replay reads this topic.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TickMsg {
    /// Tick index k.
    pub tick: u64,
    /// Model time k·dt, s.
    pub t_s: f64,
    /// Wake latency of the tick, ns (0 in lockstep).
    pub wake_latency_ns: i64,
    /// Task execution time of the tick, ns.
    pub tet_ns: u64,
    /// Overruns counted so far in the run.
    pub overruns: u64,
    /// Ticks the recorder's ring dropped so far in the run.
    pub dropped_ticks: u64,
    /// Sampled command δc, rad.
    pub cmd: Vec<f64>,
    /// Sequence number of the sampled command (0 = never written).
    pub cmd_seq: Vec<u64>,
    /// Arrival stamp of the sampled command, ns.
    pub cmd_stamp_ns: Vec<u64>,
    /// Sampled load torque TL.
    pub load: Vec<f64>,
    /// Sequence number of the sampled load torque.
    pub load_seq: Vec<u64>,
    /// Arrival stamp of the sampled load torque, ns.
    pub load_stamp_ns: Vec<u64>,
    /// Command the plant was driven with (after the command path), rad.
    pub cmd_applied: Vec<f64>,
    /// Load torque the plant was driven with.
    pub load_torque: Vec<f64>,
    /// δ as published, rad.
    pub delta: Vec<f64>,
    /// δ̇ as published, rad/s.
    pub delta_dot: Vec<f64>,
    /// δ̈ as published, rad/s².
    pub delta_ddot: Vec<f64>,
    /// Sequence number of the last command sampled.
    pub last_seq: Vec<u64>,
    /// Status flags ([`actemu_core::Flags`] bits).
    pub flags: Vec<u32>,
}

/// `actemu_msgs/msg/TickTiming`: the timing of one tick.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TimingMsg {
    /// Stamp (time origin + k·dt).
    pub stamp: Time,
    /// Tick index k.
    pub tick: u64,
    /// Wake latency, ns (0 in lockstep).
    pub wake_latency_ns: i64,
    /// Task execution time, ns.
    pub tet_ns: u64,
    /// Overruns so far in the run.
    pub overruns: u64,
    /// Ticks dropped by the recorder's ring so far in the run.
    pub dropped_ticks: u64,
}

/// `actemu_msgs/msg/Event`: something that happened at a tick: a failure
/// command applied (`failure_set`, `failure_cleared`, `failure_clear_all`,
/// `failure_refused`), a failure flag raised or lowered (`failure_active`,
/// `failure_inactive`, which covers scheduled failures), a command timeout
/// (`timeout`, `timeout_cleared`), rejected input (`rejected_input`), the
/// plant guard holding a channel (`plant_fault`, `plant_fault_cleared`), an
/// overrun (`overrun`), ticks dropped by the recorder (`dropped_ticks`), or a
/// note from a port (`note`, or the port's own kind).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct EventMsg {
    /// Stamp (time origin + k·dt).
    pub stamp: Time,
    /// Tick index k the event belongs to.
    pub tick: u64,
    /// What happened (see the type's docs).
    pub kind: String,
    /// Channel index, −1 for the whole rig.
    pub channel: i32,
    /// Actuator name ("" for the whole rig).
    pub actuator: String,
    /// A count (totals for `overrun` and `dropped_ticks`, else 1).
    pub count: u64,
    /// Human-readable text.
    pub detail: String,
    /// Machine-readable payload, JSON: for failure commands the
    /// `actemu_core::FailureCommand` (replay re-applies it); else "".
    pub data: String,
}

macro_rules! def_time {
    () => {
        "int32 sec\nuint32 nanosec"
    };
}
macro_rules! sep {
    () => {
        "\n================================================================================\nMSG: "
    };
}

impl RosMessage for TickMsg {
    const PACKAGE: &'static str = "actemu_msgs";
    const NAME: &'static str = "Tick";
    const ROS_TYPE: &'static str = "actemu_msgs/msg/Tick";
    const DDS_TYPE: &'static str = "actemu_msgs::msg::dds_::Tick_";
    const DEFINITION: &'static str = TICK_DEF;
    const SCHEMA: &'static str = TICK_DEF;
}
const TICK_DEF: &str = "uint64 tick\nfloat64 t_s\nint64 wake_latency_ns\nuint64 tet_ns\nuint64 overruns\nuint64 dropped_ticks\nfloat64[] cmd\nuint64[] cmd_seq\nuint64[] cmd_stamp_ns\nfloat64[] load\nuint64[] load_seq\nuint64[] load_stamp_ns\nfloat64[] cmd_applied\nfloat64[] load_torque\nfloat64[] delta\nfloat64[] delta_dot\nfloat64[] delta_ddot\nuint64[] last_seq\nuint32[] flags";

macro_rules! def_timing {
    () => {
        "builtin_interfaces/Time stamp\nuint64 tick\nint64 wake_latency_ns\nuint64 tet_ns\nuint64 overruns\nuint64 dropped_ticks"
    };
}
impl RosMessage for TimingMsg {
    const PACKAGE: &'static str = "actemu_msgs";
    const NAME: &'static str = "TickTiming";
    const ROS_TYPE: &'static str = "actemu_msgs/msg/TickTiming";
    const DDS_TYPE: &'static str = "actemu_msgs::msg::dds_::TickTiming_";
    const DEFINITION: &'static str = def_timing!();
    const SCHEMA: &'static str = concat!(
        def_timing!(),
        sep!(),
        "builtin_interfaces/Time\n",
        def_time!()
    );
}

macro_rules! def_event {
    () => {
        "builtin_interfaces/Time stamp\nuint64 tick\nstring kind\nint32 channel\nstring actuator\nuint64 count\nstring detail\nstring data"
    };
}
impl RosMessage for EventMsg {
    const PACKAGE: &'static str = "actemu_msgs";
    const NAME: &'static str = "Event";
    const ROS_TYPE: &'static str = "actemu_msgs/msg/Event";
    const DDS_TYPE: &'static str = "actemu_msgs::msg::dds_::Event_";
    const DEFINITION: &'static str = def_event!();
    const SCHEMA: &'static str = concat!(
        def_event!(),
        sep!(),
        "builtin_interfaces/Time\n",
        def_time!()
    );
}

/// A CDR little-endian writer into a reused buffer; alignment counts from
/// the end of the 4-byte encapsulation header (XCDR1: 8-byte primitives are
/// 8-aligned), as `cdr-encoding` does.
pub(crate) struct Cdr<'a> {
    buf: &'a mut Vec<u8>,
}

impl<'a> Cdr<'a> {
    /// Clears `buf` and writes the CDR_LE encapsulation header.
    pub(crate) fn new(buf: &'a mut Vec<u8>) -> Cdr<'a> {
        buf.clear();
        buf.extend_from_slice(&actemu_msgs::CDR_LE_HEADER);
        Cdr { buf }
    }
    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }
    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn i64(&mut self, v: i64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    pub(crate) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    pub(crate) fn time(&mut self, t: Time) {
        self.i32(t.sec);
        self.u32(t.nanosec);
    }
    pub(crate) fn len(&mut self, n: usize) {
        self.u32(n as u32);
    }
    pub(crate) fn strings<S: AsRef<str>>(&mut self, v: &[S]) {
        self.len(v.len());
        for s in v {
            self.string(s.as_ref());
        }
    }
    /// A `string[]` encoded once by [`encode_strings`], appended whole:
    /// a string sequence holds only 4-aligned lengths and bytes, so its
    /// encoding is the same at every 4-aligned position.
    pub(crate) fn encoded_strings(&mut self, block: &EncodedStrings) {
        self.align(4);
        self.buf.extend_from_slice(&block.0);
    }
    /// A `float64[]` of `n` values produced by `f`.
    pub(crate) fn f64s(&mut self, n: usize, f: impl Fn(usize) -> f64) {
        self.u64s(n, |i| f(i).to_bits());
    }
    /// A `uint64[]` of `n` values produced by `f`.
    pub(crate) fn u64s(&mut self, n: usize, f: impl Fn(usize) -> u64) {
        self.len(n);
        // After the first element every one is aligned: align once.
        if n > 0 {
            self.align(8);
        }
        self.buf.reserve(8 * n);
        for i in 0..n {
            self.buf.extend_from_slice(&f(i).to_le_bytes());
        }
    }
    /// A `uint32[]` of `n` values produced by `f`.
    pub(crate) fn u32s(&mut self, n: usize, f: impl Fn(usize) -> u32) {
        self.len(n);
        self.buf.reserve(4 * n);
        for i in 0..n {
            self.buf.extend_from_slice(&f(i).to_le_bytes());
        }
    }
}

/// A `string[]` in CDR, encoded once for [`Cdr::encoded_strings`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct EncodedStrings(Vec<u8>);

/// Encodes `v` as a CDR `string[]` starting at a 4-aligned position.
pub(crate) fn encode_strings<S: AsRef<str>>(v: &[S]) -> EncodedStrings {
    let mut buf = Vec::new();
    let mut c = Cdr::new(&mut buf);
    c.strings(v);
    buf.drain(..actemu_msgs::CDR_LE_HEADER.len());
    EncodedStrings(buf)
}

#[cfg(test)]
mod tests {
    use super::*;
    use actemu_msgs::{decode_cdr, encode_cdr_le};

    #[test]
    fn pre_encoded_strings_equal_strings_encoded_in_place_at_every_alignment() {
        let names = ["a", "elevon_left", "", "xyz"];
        let block = encode_strings(&names);
        for lead in 0..8 {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let mut ca = Cdr::new(&mut a);
            let mut cb = Cdr::new(&mut b);
            for _ in 0..lead {
                ca.buf.push(7);
                cb.buf.push(7);
            }
            ca.strings(&names);
            ca.f64(1.5);
            cb.encoded_strings(&block);
            cb.f64(1.5);
            assert_eq!(a, b, "{lead} leading bytes");
        }
    }

    #[test]
    fn hand_encoder_matches_serde_encoder_for_tick() {
        let m = TickMsg {
            tick: 7,
            t_s: 0.007,
            wake_latency_ns: -3,
            tet_ns: 1234,
            overruns: 1,
            dropped_ticks: 0,
            cmd: vec![0.1, f64::from_bits(0x7ff8_0000_0000_0001)],
            cmd_seq: vec![1, 2],
            cmd_stamp_ns: vec![10, 20],
            load: vec![-1.0, 2.0],
            load_seq: vec![3, 4],
            load_stamp_ns: vec![30, 40],
            cmd_applied: vec![0.1, 0.0],
            load_torque: vec![-1.0, 2.0],
            delta: vec![0.01, 0.02],
            delta_dot: vec![0.5, -0.5],
            delta_ddot: vec![10.0, -10.0],
            last_seq: vec![1, 2],
            flags: vec![0, 8],
        };
        let mut want = Vec::new();
        encode_cdr_le(&m, &mut want).unwrap();
        let mut got = Vec::new();
        let mut c = Cdr::new(&mut got);
        c.u64(m.tick);
        c.f64(m.t_s);
        c.i64(m.wake_latency_ns);
        c.u64(m.tet_ns);
        c.u64(m.overruns);
        c.u64(m.dropped_ticks);
        c.f64s(2, |i| m.cmd[i]);
        c.u64s(2, |i| m.cmd_seq[i]);
        c.u64s(2, |i| m.cmd_stamp_ns[i]);
        c.f64s(2, |i| m.load[i]);
        c.u64s(2, |i| m.load_seq[i]);
        c.u64s(2, |i| m.load_stamp_ns[i]);
        c.f64s(2, |i| m.cmd_applied[i]);
        c.f64s(2, |i| m.load_torque[i]);
        c.f64s(2, |i| m.delta[i]);
        c.f64s(2, |i| m.delta_dot[i]);
        c.f64s(2, |i| m.delta_ddot[i]);
        c.u64s(2, |i| m.last_seq[i]);
        c.u32s(2, |i| m.flags[i]);
        assert_eq!(got, want);
        let back: TickMsg = decode_cdr(&got).unwrap();
        // Empty arrays keep their (unaligned) place too.
        let mut a = Vec::new();
        let mut c = Cdr::new(&mut a);
        c.u32(1);
        c.u64s(0, |_| 0);
        c.f64s(1, |_| 2.0);
        // header, u32, empty u64[] length, f64[] length, pad to 8, the f64
        assert_eq!(a.len(), 4 + 4 + 4 + 4 + 4 + 8);
        assert_eq!(back.cmd[1].to_bits(), 0x7ff8_0000_0000_0001);
    }
}
