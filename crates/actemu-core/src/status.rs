//! What every channel reports at every tick. These types cross thread and
//! process boundaries (rings, shared memory, CAN, ROS 2, MCAP), so they are
//! `Copy`, fixed-size and `#[repr(C)]`.

/// Status flags of one channel at one tick, a bit set.
///
/// The bit positions are part of the wire contract (iceoryx2 payloads, CAN
/// frames, MCAP logs): never renumber them, only add.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
#[repr(transparent)]
pub struct Flags(pub u32);

impl Flags {
    /// No flag set.
    pub const NONE: Flags = Flags(0);
    /// The load is against a mechanical stop (δ clamped, δ̇ = 0).
    pub const SATURATED: Flags = Flags(1 << 0);
    /// The command rate limiter is active this tick.
    pub const RATE_LIMITED: Flags = Flags(1 << 1);
    /// The command is older than the configured timeout.
    pub const STALE: Flags = Flags(1 << 2);
    /// An input was rejected this tick (NaN/Inf, out of range, bad frame);
    /// the last valid value is held.
    pub const REJECTED: Flags = Flags(1 << 3);
    /// A failure mode is active.
    pub const FAILURE: Flags = Flags(1 << 4);
    /// The command was clipped by the position limits.
    pub const POSITION_LIMITED: Flags = Flags(1 << 5);
    /// An intermittent failure's drop-out is in progress: the servo keeps
    /// the last applied command.
    pub const DROPOUT: Flags = Flags(1 << 6);
    /// The plant guard acted this tick: the plant's output was not finite
    /// (or |δ| ran beyond 100 × the channel's reach), so the last finite δ
    /// is held (δ̇ = δ̈ = 0) and the plant restarts from rest there. A
    /// poisoned state is never published; counted in
    /// [`ChannelCounters::plant_fault_ticks`](crate::ChannelCounters::plant_fault_ticks).
    pub const PLANT_FAULT: Flags = Flags(1 << 7);

    /// Every flag with its name (snake case, as a legend or a column says
    /// it), in bit order.
    pub const NAMED: [(Flags, &'static str); 8] = [
        (Flags::SATURATED, "saturated"),
        (Flags::RATE_LIMITED, "rate_limited"),
        (Flags::STALE, "stale"),
        (Flags::REJECTED, "rejected"),
        (Flags::FAILURE, "failure"),
        (Flags::POSITION_LIMITED, "position_limited"),
        (Flags::DROPOUT, "dropout"),
        (Flags::PLANT_FAULT, "plant_fault"),
    ];

    /// True if every bit of `other` is set in `self`.
    pub const fn contains(self, other: Flags) -> bool {
        self.0 & other.0 == other.0
    }
    /// Sets the bits of `other`.
    pub fn insert(&mut self, other: Flags) {
        self.0 |= other.0;
    }
    /// Clears the bits of `other`.
    pub fn remove(&mut self, other: Flags) {
        self.0 &= !other.0;
    }
    /// Sets or clears the bits of `other`.
    pub fn set(&mut self, other: Flags, on: bool) {
        if on {
            self.insert(other)
        } else {
            self.remove(other)
        }
    }
}

impl core::ops::BitOr for Flags {
    type Output = Flags;
    fn bitor(self, rhs: Flags) -> Flags {
        Flags(self.0 | rhs.0)
    }
}

/// The state of one channel after one tick, in SI-ish model units: radians,
/// rad/s, rad/s², and the model's own torque unit for the load torque.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct ChannelStatus {
    /// The command δc the plant was driven with this tick (after the command
    /// path of the effects chain), rad.
    pub cmd_applied: f64,
    /// The sampled hinge load torque TL, model torque unit.
    pub load_torque: f64,
    /// Deflection δ as published (after the sensor path), rad.
    pub delta: f64,
    /// Rate δ̇ as published, rad/s.
    pub delta_dot: f64,
    /// Acceleration δ̈ as published, rad/s².
    pub delta_ddot: f64,
    /// The sequence number of the last command sampled for this channel
    /// (0 = none yet).
    pub last_seq: u64,
    /// Status flags.
    pub flags: Flags,
    /// Reserved, keeps the struct 8-byte aligned without implicit padding.
    pub _reserved: u32,
}

/// Timing of one tick, measured on the real-time thread.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(C)]
pub struct TickTiming {
    /// Actual wake-up minus deadline, ns (0 in lockstep).
    pub wake_latency_ns: i64,
    /// Task execution time of the tick, ns.
    pub tet_ns: u64,
    /// Overruns counted so far in the run.
    pub overruns: u64,
    /// The CLOCK_REALTIME time of this tick's deadline, ns since the Unix
    /// epoch ([`crate::stamp::RealtimeMap`], one offset per run); 0 in
    /// lockstep, which has no deadline.
    pub stamp_ns: u64,
}
