//! The wire payloads of the three services. Their layout is a contract with
//! C, C++ and Python clients (see the table in the crate docs): `#[repr(C)]`,
//! no implicit padding, little-endian as the host, fixed size.

use actemu_core::{ChannelStatus, Flags};
use iceoryx2::prelude::ZeroCopySend;

/// The fixed channel capacity of every payload. A rig uses the first
/// `n_channels` entries; the rest are zero.
///
/// A fixed capacity (rather than an iceoryx2 dynamic slice) keeps every
/// payload a plain C struct that a ctypes `Structure`, a C `struct` or a C++
/// POD maps one to one, with one type name per service. 64 also makes the
/// per-channel validity mask one `u64`. The cost is a 3.6 KB state sample in
/// shared memory whatever the channel count.
pub const MAX_CHANNELS: usize = 64;

/// Type name of [`Command`] on the wire (iceoryx2 compares it on open).
pub const COMMAND_TYPE_NAME: &str = "actemu.Command.v1";
/// Type name of [`LoadTorque`] on the wire.
pub const LOAD_TORQUE_TYPE_NAME: &str = "actemu.LoadTorque.v1";
/// Type name of [`State`] on the wire.
pub const STATE_TYPE_NAME: &str = "actemu.State.v1";

/// The mask with the low `n` bits set (`n` ≤ 64).
pub const fn channel_mask(n: usize) -> u64 {
    if n >= 64 { u64::MAX } else { (1u64 << n) - 1 }
}

/// A deflection command δc for some or all channels of a rig, published by
/// a client on `actemu/<rig>/command`.
///
/// Bit `i` of `valid_mask` says that `values[i]` carries a command for
/// channel `i`; a channel whose bit is clear keeps its previous command (no
/// NaN convention: a NaN with its bit set is a value, and the rig rejects and
/// flags it). A message whose `n_channels` differs from the rig's, or whose
/// mask has a bit at or above `n_channels`, is rejected whole and counted.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("actemu.Command.v1")]
#[repr(C)]
pub struct Command {
    /// Sequence number chosen by the sender, echoed per channel in
    /// [`StateChannel::last_seq`]. Start at 1: 0 means "no command yet".
    pub seq: u64,
    /// The sender's CLOCK_MONOTONIC at publish, ns (for latency statistics).
    pub t_ns: u64,
    /// Bit `i` set: `values[i]` is a command for channel `i`.
    pub valid_mask: u64,
    /// The channel count the sender believes the rig has.
    pub n_channels: u32,
    /// Zero; keeps `values` 8-byte aligned without implicit padding.
    pub _reserved: u32,
    /// Commanded deflection δc per channel, rad.
    pub values: [f64; MAX_CHANNELS],
}

/// A hinge load torque TL for some or all channels of a rig, published by a
/// client (usually the vehicle simulation) on `actemu/<rig>/load_torque`.
///
/// Same layout and rules as [`Command`]; the values are in the model's own
/// torque unit.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("actemu.LoadTorque.v1")]
#[repr(C)]
pub struct LoadTorque {
    /// Sequence number chosen by the sender.
    pub seq: u64,
    /// The sender's CLOCK_MONOTONIC at publish, ns.
    pub t_ns: u64,
    /// Bit `i` set: `values[i]` is a load torque for channel `i`.
    pub valid_mask: u64,
    /// The channel count the sender believes the rig has.
    pub n_channels: u32,
    /// Zero.
    pub _reserved: u32,
    /// Hinge load torque TL per channel, model torque unit.
    pub values: [f64; MAX_CHANNELS],
}

/// One channel of a [`State`]: the wire twin of
/// [`actemu_core::ChannelStatus`] (same fields, same order, `flags` as its
/// raw bits).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("actemu.StateChannel.v1")]
#[repr(C)]
pub struct StateChannel {
    /// The command δc the plant was driven with this tick, rad.
    pub cmd_applied: f64,
    /// The sampled hinge load torque TL, model torque unit.
    pub load_torque: f64,
    /// Deflection δ, rad.
    pub delta: f64,
    /// Rate δ̇, rad/s.
    pub delta_dot: f64,
    /// Acceleration δ̈, rad/s².
    pub delta_ddot: f64,
    /// The sequence number of the last command applied to this channel
    /// (0 = none yet).
    pub last_seq: u64,
    /// [`actemu_core::Flags`] bits.
    pub flags: u32,
    /// Zero.
    pub _reserved: u32,
}

/// The state of every channel after one tick, published by the emulator on
/// `actemu/<rig>/state` every tick.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("actemu.State.v1")]
#[repr(C)]
pub struct State {
    /// Tick index k.
    pub tick: u64,
    /// Rig time k·dt, s.
    pub t_s: f64,
    /// The emulator's CLOCK_MONOTONIC when the sample was published, ns.
    pub stamp_ns: u64,
    /// Number of valid entries in `channels`.
    pub n_channels: u32,
    /// Zero.
    pub _reserved: u32,
    /// Per-channel state; entries at and above `n_channels` are zero.
    pub channels: [StateChannel; MAX_CHANNELS],
}

macro_rules! values_payload_impl {
    ($t:ident) => {
        impl $t {
            /// An all-zero message for `n_channels` channels with no valid
            /// channel (`n_channels` is clamped to [`MAX_CHANNELS`]).
            pub const fn new(n_channels: usize) -> Self {
                let n = if n_channels > MAX_CHANNELS {
                    MAX_CHANNELS
                } else {
                    n_channels
                };
                Self {
                    seq: 0,
                    t_ns: 0,
                    valid_mask: 0,
                    n_channels: n as u32,
                    _reserved: 0,
                    values: [0.0; MAX_CHANNELS],
                }
            }

            /// True if bit `channel` of the mask is set.
            pub const fn is_valid(&self, channel: usize) -> bool {
                channel < 64 && self.valid_mask & (1u64 << channel) != 0
            }
        }
    };
}
values_payload_impl!(Command);
values_payload_impl!(LoadTorque);

impl State {
    /// An all-zero state for `n_channels` channels (clamped to
    /// [`MAX_CHANNELS`]).
    pub const fn new(n_channels: usize) -> Self {
        let n = if n_channels > MAX_CHANNELS {
            MAX_CHANNELS
        } else {
            n_channels
        };
        Self {
            tick: 0,
            t_s: 0.0,
            stamp_ns: 0,
            n_channels: n as u32,
            _reserved: 0,
            channels: [StateChannel {
                cmd_applied: 0.0,
                load_torque: 0.0,
                delta: 0.0,
                delta_dot: 0.0,
                delta_ddot: 0.0,
                last_seq: 0,
                flags: 0,
                _reserved: 0,
            }; MAX_CHANNELS],
        }
    }

    /// The valid channels, `&channels[..n_channels]` (clamped to the
    /// capacity, so a corrupt count cannot index out of bounds).
    pub fn valid_channels(&self) -> &[StateChannel] {
        let n = (self.n_channels as usize).min(MAX_CHANNELS);
        &self.channels[..n]
    }
}

impl From<&ChannelStatus> for StateChannel {
    fn from(s: &ChannelStatus) -> Self {
        StateChannel {
            cmd_applied: s.cmd_applied,
            load_torque: s.load_torque,
            delta: s.delta,
            delta_dot: s.delta_dot,
            delta_ddot: s.delta_ddot,
            last_seq: s.last_seq,
            flags: s.flags.0,
            _reserved: 0,
        }
    }
}

impl From<&StateChannel> for ChannelStatus {
    fn from(s: &StateChannel) -> Self {
        ChannelStatus {
            cmd_applied: s.cmd_applied,
            load_torque: s.load_torque,
            delta: s.delta,
            delta_dot: s.delta_dot,
            delta_ddot: s.delta_ddot,
            last_seq: s.last_seq,
            flags: Flags(s.flags),
            _reserved: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};
    use iceoryx2::prelude::ZeroCopySend;

    #[test]
    fn layouts_match_the_documented_table() {
        assert_eq!(size_of::<Command>(), 544);
        assert_eq!(align_of::<Command>(), 8);
        assert_eq!(offset_of!(Command, seq), 0);
        assert_eq!(offset_of!(Command, t_ns), 8);
        assert_eq!(offset_of!(Command, valid_mask), 16);
        assert_eq!(offset_of!(Command, n_channels), 24);
        assert_eq!(offset_of!(Command, _reserved), 28);
        assert_eq!(offset_of!(Command, values), 32);
        assert_eq!(size_of::<LoadTorque>(), 544);
        assert_eq!(offset_of!(LoadTorque, values), 32);
        assert_eq!(size_of::<StateChannel>(), 56);
        assert_eq!(offset_of!(StateChannel, last_seq), 40);
        assert_eq!(offset_of!(StateChannel, flags), 48);
        assert_eq!(size_of::<State>(), 32 + 56 * 64);
        assert_eq!(offset_of!(State, tick), 0);
        assert_eq!(offset_of!(State, t_s), 8);
        assert_eq!(offset_of!(State, stamp_ns), 16);
        assert_eq!(offset_of!(State, n_channels), 24);
        assert_eq!(offset_of!(State, channels), 32);
    }

    #[test]
    fn state_channel_mirrors_core_channel_status() {
        // The wire struct is a field-for-field copy of the core struct; if
        // the core one grows, this test tells the wire to get a new version.
        assert_eq!(size_of::<StateChannel>(), size_of::<ChannelStatus>());
        assert_eq!(
            offset_of!(StateChannel, flags),
            offset_of!(ChannelStatus, flags)
        );
        let s = ChannelStatus {
            cmd_applied: 1.0,
            load_torque: 2.0,
            delta: 3.0,
            delta_dot: 4.0,
            delta_ddot: 5.0,
            last_seq: 6,
            flags: Flags::SATURATED | Flags::STALE,
            _reserved: 0,
        };
        assert_eq!(ChannelStatus::from(&StateChannel::from(&s)), s);
    }

    #[test]
    fn type_names_are_the_documented_constants() {
        unsafe {
            assert_eq!(Command::type_name(), COMMAND_TYPE_NAME);
            assert_eq!(LoadTorque::type_name(), LOAD_TORQUE_TYPE_NAME);
            assert_eq!(State::type_name(), STATE_TYPE_NAME);
        }
    }

    #[test]
    fn channel_mask_covers_edge_counts() {
        assert_eq!(channel_mask(0), 0);
        assert_eq!(channel_mask(1), 1);
        assert_eq!(channel_mask(4), 0b1111);
        assert_eq!(channel_mask(63), u64::MAX >> 1);
        assert_eq!(channel_mask(64), u64::MAX);
    }
}
