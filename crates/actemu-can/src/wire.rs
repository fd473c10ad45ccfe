//! The native wire profile: pure encode/decode of command, load-torque and
//! state payloads, and the rolling-counter check. No I/O.
//!
//! # Frame layout (byte offsets; 16-bit signals in [`ByteOrder`] order)
//!
//! | frame | id | len | bytes |
//! |---|---|---|---|
//! | command | `command_base_id + i` | 3 (4 with `mode_byte`) | 0–1 δc i16 · 2 counter · 3 mode |
//! | load torque | `load_base_id + i` | 3 | 0–1 TL i16 · 2 counter |
//! | state (classic) | `state_base_id + i` | 8 | one state record |
//! | state (FD) | `state_base_id + j` | 8·k padded to an FD length | records of actuators 8j … 8j+k−1 |
//!
//! A state record (8 bytes): 0–1 δ i16 · 2–3 δ̇ i16 · 4–5 δ̈ i16 · 6 flags in
//! bits 0–3 ([`WireFlags`]) and the 4-bit state counter in bits 4–7 · 7 the
//! echo: the counter of the last command applied (0 before any).
//!
//! The counter byte of a command or load frame holds a rolling counter of
//! `counter_bits` (4: bits 0–3, bits 4–7 must be 0; or 8), checked per id
//! by [`CounterTracker`] (resynchronisation rules there). The state counter
//! is `(tick / state_every_n_ticks) mod 16`, so a lost state frame shows.
//!
//! # Reserved values, clamping
//! The raw value `-32768` (`0x8000`, [`INVALID_RAW`]) means "invalid"
//! (the wire's NaN): a command or load frame carrying it is rejected
//! ([`RejectClass::Invalid`]); a non-finite state value is sent as it. A
//! finite state value beyond ±32767 LSB is clamped to ±32767 and the
//! record's SATURATED flag is set.

use crate::config::{ByteOrder, CanConfig};

/// The raw 16-bit value reserved as "invalid" (`0x8000`).
pub const INVALID_RAW: i16 = i16::MIN;
/// Actuators per FD state frame (8 bytes each, up to 64 bytes).
pub const FD_ACTUATORS_PER_FRAME: usize = 8;
/// Bytes per state record.
pub const STATE_RECORD_LEN: usize = 8;
/// Length of a load-torque frame.
pub const LOAD_LEN: usize = 3;

/// The status flags of a state record (byte 6, bits 0–3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireFlags(pub u8);

impl WireFlags {
    /// On a mechanical stop (core `SATURATED`), or a value clamped on the wire.
    pub const SATURATED: WireFlags = WireFlags(1 << 0);
    /// No fresh command within the timeout (core `STALE`).
    pub const STALE: WireFlags = WireFlags(1 << 1);
    /// A failure is active (core `FAILURE`).
    pub const FAILURE: WireFlags = WireFlags(1 << 2);
    /// Input rejected: by the core (non-finite) or by the port (a wire
    /// reject within the last `reject_flag_frames` state frames).
    pub const REJECTED: WireFlags = WireFlags(1 << 3);

    /// Whether all bits of `other` are set.
    pub const fn contains(self, other: WireFlags) -> bool {
        self.0 & other.0 == other.0
    }
}

impl core::ops::BitOr for WireFlags {
    type Output = WireFlags;
    fn bitor(self, rhs: WireFlags) -> WireFlags {
        WireFlags(self.0 | rhs.0)
    }
}

impl core::ops::BitOrAssign for WireFlags {
    fn bitor_assign(&mut self, rhs: WireFlags) {
        self.0 |= rhs.0;
    }
}

/// Why a command or load-torque frame was rejected (never applied).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum RejectClass {
    /// The payload length is not the frame's length.
    #[error("wrong length")]
    Dlc,
    /// The rolling counter repeats the last accepted one, or steps back
    /// (see [`CounterTracker`]).
    #[error("counter repeat or step back")]
    Counter,
    /// A value beyond its configured range, an unknown mode, or reserved
    /// counter bits set.
    #[error("out of range")]
    OutOfRange,
    /// The reserved "invalid" raw value `0x8000`.
    #[error("invalid value (0x8000)")]
    Invalid,
    /// A CAN FD frame on a classic-CAN rig (`mode = "classic"`): a classic
    /// controller could not have received it.
    #[error("CAN FD frame on a classic rig")]
    Fd,
}

impl RejectClass {
    /// Every class, in the order of [`RejectClass::index`].
    pub const ALL: [RejectClass; 5] = [
        RejectClass::Dlc,
        RejectClass::Counter,
        RejectClass::OutOfRange,
        RejectClass::Invalid,
        RejectClass::Fd,
    ];

    /// A dense index 0..5 (for per-class counter arrays).
    pub const fn index(self) -> usize {
        match self {
            RejectClass::Dlc => 0,
            RejectClass::Counter => 1,
            RejectClass::OutOfRange => 2,
            RejectClass::Invalid => 3,
            RejectClass::Fd => 4,
        }
    }

    /// The snake_case name of the class's counter (`dlc`, `counter`,
    /// `out_of_range`, `invalid`, `fd`), as in `rejected_<name>`.
    pub const fn name(self) -> &'static str {
        match self {
            RejectClass::Dlc => "dlc",
            RejectClass::Counter => "counter",
            RejectClass::OutOfRange => "out_of_range",
            RejectClass::Invalid => "invalid",
            RejectClass::Fd => "fd",
        }
    }
}

/// The command frame's mode byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// 0: apply δc.
    Active,
    /// 1: frame accepted (counter advances), δc ignored: the servo keeps
    /// the last command it got on this port, as a fresh command (it
    /// refreshes the command timeout, and the state echo names the HOLD's
    /// counter).
    Hold,
}

/// A decoded command payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// δc, rad.
    pub cmd_rad: f64,
    /// The rolling counter.
    pub counter: u8,
    /// The mode (`Active` without a mode byte).
    pub mode: Mode,
}

/// A decoded load-torque payload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// TL in the model's torque unit.
    pub load: f64,
    /// The rolling counter.
    pub counter: u8,
}

/// One actuator's published values, as the port encodes them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StateValues {
    /// δ, rad.
    pub delta: f64,
    /// δ̇, rad/s.
    pub delta_dot: f64,
    /// δ̈, rad/s².
    pub delta_ddot: f64,
    /// Flags (SATURATED is added when a value is clamped).
    pub flags: WireFlags,
    /// The 4-bit state counter.
    pub counter: u8,
    /// The counter of the last applied command.
    pub echo: u8,
}

/// Length of a command frame: 3, or 4 with a mode byte.
pub fn command_len(cfg: &CanConfig) -> usize {
    3 + cfg.mode_byte as usize
}

fn put_i16(order: ByteOrder, v: i16, out: &mut [u8]) {
    let b = match order {
        ByteOrder::Little => v.to_le_bytes(),
        ByteOrder::Big => v.to_be_bytes(),
    };
    out[..2].copy_from_slice(&b);
}

fn get_i16(order: ByteOrder, b: &[u8]) -> i16 {
    let b = [b[0], b[1]];
    match order {
        ByteOrder::Little => i16::from_le_bytes(b),
        ByteOrder::Big => i16::from_be_bytes(b),
    }
}

/// Quantizes `value / lsb` to the nearest i16 LSB. Returns the raw value
/// and whether it was clamped to ±32767; non-finite gives [`INVALID_RAW`].
pub fn quantize(value: f64, lsb: f64) -> (i16, bool) {
    if !value.is_finite() {
        return (INVALID_RAW, false);
    }
    let r = (value / lsb).round();
    if r > i16::MAX as f64 {
        (i16::MAX, true)
    } else if r < -(i16::MAX as f64) {
        (-i16::MAX, true)
    } else {
        (r as i16, false)
    }
}

/// The physical value of a raw i16 (`raw · lsb`); `None` for [`INVALID_RAW`].
pub fn dequantize(raw: i16, lsb: f64) -> Option<f64> {
    (raw != INVALID_RAW).then_some(raw as f64 * lsb)
}

fn counter_mask(cfg: &CanConfig) -> u8 {
    if cfg.counter_bits == 8 { 0xFF } else { 0x0F }
}

/// Encodes a command payload (for clients and tests): δc is quantized and
/// clamped like a state value (a NaN gives the invalid marker).
pub fn encode_command(cfg: &CanConfig, cmd_rad: f64, counter: u8, mode: Mode) -> ([u8; 4], usize) {
    let mut out = [0u8; 4];
    put_i16(
        cfg.byte_order,
        quantize(cmd_rad, cfg.scaling.cmd_rad_per_lsb).0,
        &mut out,
    );
    out[2] = counter & counter_mask(cfg);
    out[3] = match mode {
        Mode::Active => 0,
        Mode::Hold => 1,
    };
    (out, command_len(cfg))
}

/// Encodes a load-torque payload (for clients and tests).
pub fn encode_load(cfg: &CanConfig, load: f64, counter: u8) -> [u8; LOAD_LEN] {
    let mut out = [0u8; LOAD_LEN];
    put_i16(
        cfg.byte_order,
        quantize(load, cfg.scaling.load_per_lsb).0,
        &mut out,
    );
    out[2] = counter & counter_mask(cfg);
    out
}

fn check_counter_byte(cfg: &CanConfig, b: u8) -> Result<u8, RejectClass> {
    if b & !counter_mask(cfg) != 0 {
        return Err(RejectClass::OutOfRange);
    }
    Ok(b)
}

/// Decodes a command payload; the counter is returned but not checked here
/// (see [`CounterTracker`]). Checks, in order: length, reserved counter
/// bits and mode byte, the invalid marker, the range (a value that is not
/// finite is out of range). A pure function of any `data`: it never
/// panics, and an `Ok` value is always finite.
pub fn decode_command(cfg: &CanConfig, data: &[u8]) -> Result<Command, RejectClass> {
    if data.len() != command_len(cfg) {
        return Err(RejectClass::Dlc);
    }
    let counter = check_counter_byte(cfg, data[2])?;
    let mode = if cfg.mode_byte {
        match data[3] {
            0 => Mode::Active,
            1 => Mode::Hold,
            _ => return Err(RejectClass::OutOfRange),
        }
    } else {
        Mode::Active
    };
    let cmd_rad = dequantize(get_i16(cfg.byte_order, data), cfg.scaling.cmd_rad_per_lsb)
        .ok_or(RejectClass::Invalid)?;
    // Not finite only with a resolution that `validate` refuses; checked
    // anyway, so no config makes this decoder emit a non-finite value.
    if !cmd_rad.is_finite()
        || cfg
            .scaling
            .cmd_max_abs_rad
            .is_some_and(|m| cmd_rad.abs() > m)
    {
        return Err(RejectClass::OutOfRange);
    }
    Ok(Command {
        cmd_rad,
        counter,
        mode,
    })
}

/// Decodes a load-torque payload (same checks as [`decode_command`]).
pub fn decode_load(cfg: &CanConfig, data: &[u8]) -> Result<Load, RejectClass> {
    if data.len() != LOAD_LEN {
        return Err(RejectClass::Dlc);
    }
    let counter = check_counter_byte(cfg, data[2])?;
    let load = dequantize(get_i16(cfg.byte_order, data), cfg.scaling.load_per_lsb)
        .ok_or(RejectClass::Invalid)?;
    if !load.is_finite() || cfg.scaling.load_max_abs.is_some_and(|m| load.abs() > m) {
        return Err(RejectClass::OutOfRange);
    }
    Ok(Load { load, counter })
}

/// Encodes one state record into `out[..8]`. A value beyond ±32767 LSB is
/// clamped and SATURATED is set. Returns whether anything was clamped.
pub fn encode_state(cfg: &CanConfig, v: &StateValues, out: &mut [u8]) -> bool {
    let s = &cfg.scaling;
    let (d, c0) = quantize(v.delta, s.delta_rad_per_lsb);
    let (dd, c1) = quantize(v.delta_dot, s.delta_dot_rad_s_per_lsb);
    let (ddd, c2) = quantize(v.delta_ddot, s.delta_ddot_rad_s2_per_lsb);
    let clamped = c0 || c1 || c2;
    put_i16(cfg.byte_order, d, &mut out[0..]);
    put_i16(cfg.byte_order, dd, &mut out[2..]);
    put_i16(cfg.byte_order, ddd, &mut out[4..]);
    let mut flags = v.flags;
    if clamped {
        flags |= WireFlags::SATURATED;
    }
    out[6] = (flags.0 & 0x0F) | ((v.counter & 0x0F) << 4);
    out[7] = v.echo;
    clamped
}

/// A decoded state record: raw integers and physical values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecodedState {
    /// Raw δ, δ̇, δ̈.
    pub raw: [i16; 3],
    /// δ, δ̇, δ̈ in rad, rad/s, rad/s² (`None` for the invalid marker).
    pub values: [Option<f64>; 3],
    /// Flags.
    pub flags: WireFlags,
    /// The 4-bit state counter.
    pub counter: u8,
    /// The command echo.
    pub echo: u8,
}

/// Decodes one 8-byte state record (for clients and tests); `None` if
/// `data` is shorter than 8 bytes.
pub fn decode_state(cfg: &CanConfig, data: &[u8]) -> Option<DecodedState> {
    if data.len() < STATE_RECORD_LEN {
        return None;
    }
    let s = &cfg.scaling;
    let raw = [
        get_i16(cfg.byte_order, &data[0..]),
        get_i16(cfg.byte_order, &data[2..]),
        get_i16(cfg.byte_order, &data[4..]),
    ];
    Some(DecodedState {
        raw,
        values: [
            dequantize(raw[0], s.delta_rad_per_lsb),
            dequantize(raw[1], s.delta_dot_rad_s_per_lsb),
            dequantize(raw[2], s.delta_ddot_rad_s2_per_lsb),
        ],
        flags: WireFlags(data[6] & 0x0F),
        counter: data[6] >> 4,
        echo: data[7],
    })
}

/// The FD frame length that holds `n` payload bytes (8, 12, 16, 20, 24,
/// 32, 48, 64); `None` above 64.
pub fn fd_len(n: usize) -> Option<usize> {
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]
        .into_iter()
        .find(|&l| l >= n)
}

/// A counter the tracker accepted: the core's sequence number for the
/// frame and the frames of this id missing before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Accepted {
    /// The sequence number (≥ 1; `(seq − 1) mod 2^bits` is the counter).
    pub seq: u64,
    /// Frames lost before this one: counter steps skipped, less the frames
    /// of this id rejected since the last accepted one (those arrived).
    pub lost: u64,
}

/// Checks the rolling counter of one frame id and turns it into the core's
/// sequence numbers, resynchronising after a loss.
///
/// With `M = 2^bits` and `d = (counter − last accepted counter) mod M`:
///
/// | d | verdict |
/// |---|---|
/// | the first frame | accepted |
/// | 0 (a repeat) | rejected ([`RejectClass::Counter`]) |
/// | 1 … M/2 (a step or a jump forward) | accepted; `d − 1` steps skipped |
/// | M/2+1 … M−1 (a step back) | rejected ([`RejectClass::Counter`]), unless it is the successor of the previous step back: then accepted (the peer restarted its counter) |
///
/// So a lost frame costs only itself (the next frame is accepted and the
/// jump counted in [`Accepted::lost`]); a frame rejected before its counter
/// is read ([`CounterTracker::skip`]: wrong length, reserved bits, an FD
/// frame on a classic rig) costs only itself too, as the jump after it is
/// not counted as lost; a stray old frame is rejected without moving the
/// tracker; a peer that restarts its counter loses one frame at most. A
/// jump of more than M/2 frames (8 with 4-bit counters) reads as a step
/// back and costs one more frame. The sequence number counts every
/// counter step seen (`counter + 1 + M · wraps`, never 0), so `(seq − 1)
/// mod M` is the frame's counter: the state frame's echo.
///
/// Pure state, no I/O: [`CounterTracker::accept`] never panics.
#[derive(Debug, Clone, Copy)]
pub struct CounterTracker {
    modulus: u16,
    last: Option<u8>,
    seq: u64,
    /// The counter of the last frame rejected as a step back.
    behind: Option<u8>,
    /// Frames rejected before their counter was read since the last
    /// accepted frame.
    skipped: u64,
}

impl CounterTracker {
    /// A tracker for `bits`-wide counters (4 or 8).
    pub fn new(bits: u8) -> CounterTracker {
        CounterTracker {
            modulus: 1u16 << bits.clamp(1, 8),
            last: None,
            seq: 0,
            behind: None,
            skipped: 0,
        }
    }

    /// Notes a frame of this id rejected before its counter was read: it
    /// arrived, so the counter step it took is not counted as lost.
    pub fn skip(&mut self) {
        self.skipped = self.skipped.saturating_add(1);
    }

    /// Offers a counter (bits above the width are ignored): `Ok` if the
    /// frame is to be taken (see the table above).
    pub fn accept(&mut self, counter: u8) -> Result<Accepted, RejectClass> {
        let m = self.modulus;
        let c = counter as u16 % m;
        let Some(last) = self.last else {
            self.last = Some(c as u8);
            self.seq = c as u64 + 1;
            self.skipped = 0;
            return Ok(Accepted {
                seq: self.seq,
                lost: 0,
            });
        };
        let d = (c + m - last as u16) % m;
        if d == 0 {
            return Err(RejectClass::Counter);
        }
        let lost = if d <= m / 2 {
            (d as u64 - 1).saturating_sub(self.skipped)
        } else if self.behind.is_some_and(|b| (b as u16 + 1) % m == c) {
            // Two frames in sequence behind the last one: a new sequence
            // (the peer restarted), not a stray old frame. How many frames
            // were lost is unknowable.
            0
        } else {
            self.behind = Some(c as u8);
            return Err(RejectClass::Counter);
        };
        self.last = Some(c as u8);
        self.seq += d as u64;
        self.behind = None;
        self.skipped = 0;
        Ok(Accepted {
            seq: self.seq,
            lost,
        })
    }

    /// The wire echo of a core sequence number: `(seq − 1) mod 2^bits`, 0
    /// for seq 0 (nothing applied yet).
    pub fn echo_of(bits: u8, seq: u64) -> u8 {
        if seq == 0 {
            0
        } else {
            ((seq - 1) % (1u64 << bits.clamp(1, 8))) as u8
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scaling;

    fn cfg() -> CanConfig {
        CanConfig::default()
    }

    #[test]
    fn command_round_trips_in_both_byte_orders() {
        for order in [ByteOrder::Little, ByteOrder::Big] {
            let cfg = CanConfig {
                byte_order: order,
                mode_byte: true,
                ..cfg()
            };
            let (b, n) = encode_command(&cfg, -0.1234, 7, Mode::Hold);
            assert_eq!(n, 4);
            let raw: i16 = -1234;
            let expect = match order {
                ByteOrder::Little => raw.to_le_bytes(),
                ByteOrder::Big => raw.to_be_bytes(),
            };
            assert_eq!(&b[..2], &expect);
            let c = decode_command(&cfg, &b[..n]).unwrap();
            assert_eq!(c.cmd_rad, -1234.0 * 1e-4);
            assert_eq!((c.counter, c.mode), (7, Mode::Hold));
        }
    }

    #[test]
    fn every_reject_class_is_detected() {
        let mut cfg = cfg();
        cfg.scaling.cmd_max_abs_rad = Some(0.5);
        let (b, n) = encode_command(&cfg, 0.1, 1, Mode::Active);
        assert_eq!(decode_command(&cfg, &b[..n + 1]), Err(RejectClass::Dlc));
        assert_eq!(decode_command(&cfg, &b[..n - 1]), Err(RejectClass::Dlc));
        let (b, _) = encode_command(&cfg, 0.6, 1, Mode::Active);
        assert_eq!(decode_command(&cfg, &b[..3]), Err(RejectClass::OutOfRange));
        let (b, _) = encode_command(&cfg, 0.5, 1, Mode::Active);
        assert!(decode_command(&cfg, &b[..3]).is_ok());
        assert_eq!(
            decode_command(&cfg, &[0x00, 0x80, 1]),
            Err(RejectClass::Invalid)
        );
        // Bits 4-7 of a 4-bit counter byte are reserved.
        assert_eq!(
            decode_command(&cfg, &[0, 0, 0x11]),
            Err(RejectClass::OutOfRange)
        );
        let mb = CanConfig {
            mode_byte: true,
            ..cfg.clone()
        };
        assert_eq!(
            decode_command(&mb, &[0, 0, 1, 2]),
            Err(RejectClass::OutOfRange)
        );
        assert_eq!(
            decode_load(&cfg, &[0x00, 0x80, 0]),
            Err(RejectClass::Invalid)
        );
        assert_eq!(decode_load(&cfg, &[0, 0]), Err(RejectClass::Dlc));
    }

    #[test]
    fn out_of_range_state_values_are_clamped_and_flagged() {
        let cfg = cfg();
        let mut out = [0u8; 8];
        let v = StateValues {
            delta: 3.5,
            delta_dot: -40.0,
            delta_ddot: 12.34,
            flags: WireFlags::STALE,
            counter: 0x1B,
            echo: 9,
        };
        assert!(encode_state(&cfg, &v, &mut out));
        let d = decode_state(&cfg, &out).unwrap();
        assert_eq!(d.raw, [32767, -32767, 123]);
        assert_eq!(d.flags, WireFlags::STALE | WireFlags::SATURATED);
        assert_eq!((d.counter, d.echo), (0xB, 9));
        let v = StateValues { delta: 3.2767, ..v };
        let mut out2 = [0u8; 8];
        encode_state(
            &cfg,
            &StateValues {
                delta_dot: 0.0,
                ..v
            },
            &mut out2,
        );
        let d = decode_state(&cfg, &out2).unwrap();
        assert_eq!(d.raw[0], 32767);
        assert!(!d.flags.contains(WireFlags::SATURATED));
    }

    #[test]
    fn a_nan_state_is_sent_as_the_invalid_marker() {
        let mut out = [0u8; 8];
        let v = StateValues {
            delta: f64::NAN,
            ..Default::default()
        };
        encode_state(&cfg(), &v, &mut out);
        let d = decode_state(&cfg(), &out).unwrap();
        assert_eq!(d.raw[0], INVALID_RAW);
        assert_eq!(d.values[0], None);
    }

    #[test]
    fn quantization_rounds_to_nearest_lsb() {
        let s = Scaling::default();
        assert_eq!(quantize(0.00016, s.delta_rad_per_lsb).0, 2);
        assert_eq!(quantize(-0.00014, s.delta_rad_per_lsb).0, -1);
        assert_eq!(quantize(-3.3, s.delta_rad_per_lsb), (-32767, true));
        assert_eq!(quantize(-3.27671, s.delta_rad_per_lsb), (-32767, false));
    }

    fn ok(seq: u64, lost: u64) -> Result<Accepted, RejectClass> {
        Ok(Accepted { seq, lost })
    }

    #[test]
    fn counters_accept_steps_and_reject_repeats() {
        let mut t = CounterTracker::new(4);
        assert_eq!(t.accept(14), ok(15, 0));
        assert_eq!(t.accept(15), ok(16, 0));
        assert_eq!(t.accept(0), ok(17, 0));
        assert_eq!(CounterTracker::echo_of(4, 17), 0);
        assert_eq!(t.accept(0), Err(RejectClass::Counter));
        assert_eq!(t.accept(1), ok(18, 0));
        let mut t = CounterTracker::new(8);
        assert_eq!(t.accept(255), ok(256, 0));
        assert_eq!(t.accept(0), ok(257, 0));
        assert_eq!(CounterTracker::echo_of(8, 257), 0);
    }

    // Issue 11: one lost frame cost two (the next one was rejected).
    #[test]
    fn a_lost_frame_costs_only_itself_and_is_counted() {
        let mut t = CounterTracker::new(4);
        assert_eq!(t.accept(0), ok(1, 0));
        // 1 lost: 2 is accepted, one frame counted lost.
        assert_eq!(t.accept(2), ok(3, 1));
        assert_eq!(t.accept(3), ok(4, 0));
        // A jump of 8 (half the 4-bit range, 7 lost) is still forward.
        assert_eq!(t.accept(11), ok(12, 7));
        assert_eq!(CounterTracker::echo_of(4, 12), 11);
        // Wrapping forward.
        assert_eq!(t.accept(2), ok(19, 6));
        assert_eq!(CounterTracker::echo_of(4, 19), 2);
    }

    // Issue 11: a bad frame also cost the next good one.
    #[test]
    fn a_frame_rejected_before_its_counter_costs_only_itself() {
        let mut t = CounterTracker::new(4);
        assert_eq!(t.accept(5), ok(6, 0));
        // Counter 6 came in a frame of the wrong length.
        t.skip();
        assert_eq!(t.accept(7), ok(8, 0));
        // Two bad frames and one lost: 1 lost.
        t.skip();
        t.skip();
        assert_eq!(t.accept(11), ok(12, 1));
        // Skips are forgotten at each accepted frame.
        assert_eq!(t.accept(13), ok(14, 1));
    }

    #[test]
    fn a_stray_old_frame_is_rejected_and_does_not_move_the_tracker() {
        let mut t = CounterTracker::new(4);
        assert_eq!(t.accept(10), ok(11, 0));
        assert_eq!(t.accept(5), Err(RejectClass::Counter));
        assert_eq!(t.accept(11), ok(12, 0));
        // A step back of one.
        assert_eq!(t.accept(10), Err(RejectClass::Counter));
        assert_eq!(t.accept(12), ok(13, 0));
    }

    #[test]
    fn a_peer_restarting_its_counter_costs_one_frame() {
        // 8 bits: from 100 back to 0 is a step back of 100.
        let mut t = CounterTracker::new(8);
        assert_eq!(t.accept(100), ok(101, 0));
        assert_eq!(t.accept(0), Err(RejectClass::Counter));
        let a = t.accept(1).unwrap();
        assert_eq!(a.lost, 0);
        assert_eq!(CounterTracker::echo_of(8, a.seq), 1);
        assert!(a.seq > 101, "sequence numbers only grow: {}", a.seq);
        // From 200 to 0 is a jump forward of 56 (55 lost).
        let mut t = CounterTracker::new(8);
        assert_eq!(t.accept(200), ok(201, 0));
        assert_eq!(t.accept(0), ok(257, 55));
        assert_eq!(t.accept(2).unwrap().seq, a.seq + 1);
        // 4 bits: from 3 back to 0 is a step back of 3.
        let mut t = CounterTracker::new(4);
        assert_eq!(t.accept(3), ok(4, 0));
        assert_eq!(t.accept(0), Err(RejectClass::Counter));
        assert_eq!(t.accept(1), ok(18, 0));
    }

    #[test]
    fn sequence_numbers_always_name_the_counter_and_grow() {
        // Every counter sequence: accepted frames get growing seqs whose
        // echo is their counter, and nothing panics.
        for bits in [4u8, 8] {
            let mut t = CounterTracker::new(bits);
            let mut last_seq = 0;
            let mut x: u32 = 12345;
            for _ in 0..20_000 {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let c = (x >> 16) as u8;
                if x & 0x100 != 0 {
                    t.skip();
                }
                if let Ok(a) = t.accept(c) {
                    assert!(a.seq > last_seq);
                    assert_eq!(
                        CounterTracker::echo_of(bits, a.seq) as u16,
                        c as u16 % (1u16 << bits)
                    );
                    last_seq = a.seq;
                }
            }
        }
    }

    #[test]
    fn fd_lengths_round_up_to_the_fd_dlc_table() {
        assert_eq!(fd_len(8), Some(8));
        assert_eq!(fd_len(40), Some(48));
        assert_eq!(fd_len(56), Some(64));
        assert_eq!(fd_len(65), None);
    }
}
