//! What the port does with one received frame, as a pure state machine:
//! [`RxDecoder::on_frame`] (no I/O, no clock, never panics), so the RX task
//! only carries out its verdicts and the whole decision can be unit-tested
//! and fuzzed.

use crate::config::{CanConfig, CanMode};
use crate::wire::{self, CounterTracker, LOAD_LEN, Mode, RejectClass, decode_command, decode_load};

/// One received CAN frame as the decoder sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxFrame<'a> {
    /// The identifier without flag bits (11 or 29 bits).
    pub id: u32,
    /// A 29-bit (extended) identifier.
    pub extended: bool,
    /// A CAN FD frame (else classic).
    pub fd: bool,
    /// The payload (0–8 bytes classic, 0–64 FD; any slice is handled).
    pub data: &'a [u8],
}

/// Which stream of an actuator a frame belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// A command frame (`command_base_id + i`).
    Command,
    /// A load-torque frame (`load_base_id + i`).
    Load,
}

/// What to do with a frame of the protocol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RxAction {
    /// Stage δc (rad, finite) with sequence number `seq`.
    Command {
        /// δc, rad.
        cmd_rad: f64,
        /// The core sequence number ([`CounterTracker`]).
        seq: u64,
    },
    /// A HOLD command: stage the last command again with `seq` (a fresh
    /// "keep the last command").
    Hold {
        /// The core sequence number.
        seq: u64,
    },
    /// Stage TL (finite) with sequence number `seq`.
    Load {
        /// TL, model torque unit.
        load: f64,
        /// The core sequence number.
        seq: u64,
    },
    /// Count it, raise REJECTED, apply nothing.
    Reject(RejectClass),
}

/// The decoder's verdict on a frame with one of the protocol's ids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RxEvent {
    /// The actuator index (config order).
    pub ch: usize,
    /// Command or load torque.
    pub kind: FrameKind,
    /// Frames of this id lost before this one ([`wire::Accepted::lost`]).
    pub lost: u64,
    /// What to do.
    pub action: RxAction,
}

/// The receive-side protocol of a rig: id → actuator and kind, then, in
/// order, the frame format (an FD frame on a classic rig:
/// [`RejectClass::Fd`]), the length ([`RejectClass::Dlc`]), reserved
/// counter bits ([`RejectClass::OutOfRange`]), the rolling counter
/// ([`CounterTracker`]: [`RejectClass::Counter`]), then the payload
/// ([`decode_command`] / [`decode_load`]: mode byte, invalid marker,
/// range). A frame rejected before its counter is read is
/// [`CounterTracker::skip`]ped, so it does not also count the next frame
/// as lost; one rejected after it keeps its counter step.
///
/// An FD rig takes both classic and FD frames (an FD controller receives
/// both); a classic rig refuses FD frames.
#[derive(Debug, Clone)]
pub struct RxDecoder {
    cfg: CanConfig,
    n: u32,
    cmd: Vec<CounterTracker>,
    load: Vec<CounterTracker>,
}

impl RxDecoder {
    /// A decoder for `n_actuators` actuators of `cfg` (validate `cfg`
    /// first; an unvalidated one only makes frames rejected or ignored).
    pub fn new(cfg: &CanConfig, n_actuators: usize) -> RxDecoder {
        RxDecoder {
            cfg: cfg.clone(),
            n: n_actuators.min(u32::MAX as usize) as u32,
            cmd: vec![CounterTracker::new(cfg.counter_bits); n_actuators],
            load: vec![CounterTracker::new(cfg.counter_bits); n_actuators],
        }
    }

    fn classify(&self, f: &RxFrame<'_>) -> Option<(FrameKind, usize)> {
        if f.extended != self.cfg.extended() {
            return None;
        }
        let in_range = |base: u32| f.id.checked_sub(base).filter(|i| *i < self.n);
        if let Some(i) = in_range(self.cfg.command_base_id) {
            Some((FrameKind::Command, i as usize))
        } else {
            in_range(self.cfg.load_base_id).map(|i| (FrameKind::Load, i as usize))
        }
    }

    /// The verdict on one frame; `None` for an id the protocol does not use
    /// (or the other id format): the port ignores and counts it.
    pub fn on_frame(&mut self, f: &RxFrame<'_>) -> Option<RxEvent> {
        let (kind, ch) = self.classify(f)?;
        let event = |lost, action| {
            Some(RxEvent {
                ch,
                kind,
                lost,
                action,
            })
        };
        let cfg = &self.cfg;
        let tracker = match kind {
            FrameKind::Command => &mut self.cmd[ch],
            FrameKind::Load => &mut self.load[ch],
        };
        let len = match kind {
            FrameKind::Command => wire::command_len(cfg),
            FrameKind::Load => LOAD_LEN,
        };
        let early = if f.fd && cfg.mode == CanMode::Classic {
            Some(RejectClass::Fd)
        } else if f.data.len() != len {
            Some(RejectClass::Dlc)
        } else if f.data[2] & !counter_mask(cfg.counter_bits) != 0 {
            Some(RejectClass::OutOfRange)
        } else {
            None
        };
        if let Some(class) = early {
            tracker.skip();
            return event(0, RxAction::Reject(class));
        }
        let a = match tracker.accept(f.data[2]) {
            Ok(a) => a,
            Err(class) => return event(0, RxAction::Reject(class)),
        };
        let action = match kind {
            FrameKind::Command => match decode_command(cfg, f.data) {
                Ok(c) if c.mode == Mode::Hold => RxAction::Hold { seq: a.seq },
                Ok(c) => RxAction::Command {
                    cmd_rad: c.cmd_rad,
                    seq: a.seq,
                },
                Err(class) => RxAction::Reject(class),
            },
            FrameKind::Load => match decode_load(cfg, f.data) {
                Ok(l) => RxAction::Load {
                    load: l.load,
                    seq: a.seq,
                },
                Err(class) => RxAction::Reject(class),
            },
        };
        event(a.lost, action)
    }
}

fn counter_mask(bits: u8) -> u8 {
    if bits >= 8 { 0xFF } else { (1u8 << bits) - 1 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{encode_command, encode_load};

    fn frame(id: u32, data: &[u8]) -> RxFrame<'_> {
        RxFrame {
            id,
            extended: false,
            fd: false,
            data,
        }
    }

    fn cmd(cfg: &CanConfig, v: f64, c: u8, mode: Mode) -> Vec<u8> {
        let (b, n) = encode_command(cfg, v, c, mode);
        b[..n].to_vec()
    }

    fn action(d: &mut RxDecoder, f: RxFrame<'_>) -> (RxAction, u64) {
        let e = d.on_frame(&f).expect("a protocol id");
        (e.action, e.lost)
    }

    #[test]
    fn ids_map_to_actuators_and_other_ids_are_ignored() {
        let cfg = CanConfig::default();
        let mut d = RxDecoder::new(&cfg, 2);
        let b = cmd(&cfg, 0.1, 0, Mode::Active);
        let e = d.on_frame(&frame(0x101, &b)).unwrap();
        assert_eq!((e.ch, e.kind), (1, FrameKind::Command));
        let e = d
            .on_frame(&frame(0x200, &encode_load(&cfg, 1.0, 0)))
            .unwrap();
        assert_eq!((e.ch, e.kind), (0, FrameKind::Load));
        for id in [0x102, 0x0FF, 0x300, 0x202, u32::MAX] {
            assert_eq!(d.on_frame(&frame(id, &b)), None, "{id:#x}");
        }
        // A 29-bit frame with an 11-bit rig's id.
        let f = RxFrame {
            extended: true,
            ..frame(0x100, &b)
        };
        assert_eq!(d.on_frame(&f), None);
    }

    // Issue 11: an FD frame was accepted on a classic rig.
    #[test]
    fn an_fd_frame_is_refused_on_a_classic_rig_and_taken_on_an_fd_rig() {
        let cfg = CanConfig::default();
        let b = cmd(&cfg, 0.1, 0, Mode::Active);
        let fd = RxFrame {
            fd: true,
            ..frame(0x100, &b)
        };
        let mut d = RxDecoder::new(&cfg, 1);
        assert_eq!(action(&mut d, fd), (RxAction::Reject(RejectClass::Fd), 0));
        // Its counter was not taken: the classic frame after it is the
        // first the tracker sees.
        let b1 = cmd(&cfg, 0.1, 1, Mode::Active);
        assert_eq!(
            action(&mut d, frame(0x100, &b1)),
            (
                RxAction::Command {
                    cmd_rad: 0.1,
                    seq: 2
                },
                0
            )
        );
        let fd_cfg = CanConfig {
            mode: CanMode::Fd,
            ..CanConfig::default()
        };
        let mut d = RxDecoder::new(&fd_cfg, 1);
        assert!(matches!(action(&mut d, fd).0, RxAction::Command { .. }));
        assert!(matches!(
            action(&mut d, frame(0x100, &b1)).0,
            RxAction::Command { .. }
        ));
    }

    // Issue 11: a bad frame also cost the next good one; one lost frame
    // cost two.
    #[test]
    fn a_bad_frame_or_a_lost_one_costs_only_itself() {
        let cfg = CanConfig::default();
        let mut d = RxDecoder::new(&cfg, 1);
        let c = |v, k| cmd(&cfg, v, k, Mode::Active);
        assert!(matches!(
            action(&mut d, frame(0x100, &c(0.1, 0))),
            (RxAction::Command { seq: 1, .. }, 0)
        ));
        // Counter 1 in a frame of the wrong length, then reserved bits.
        let mut long = c(0.2, 1);
        long.push(0);
        assert_eq!(
            action(&mut d, frame(0x100, &long)),
            (RxAction::Reject(RejectClass::Dlc), 0)
        );
        let mut reserved = c(0.2, 2);
        reserved[2] |= 0x40;
        assert_eq!(
            action(&mut d, frame(0x100, &reserved)),
            (RxAction::Reject(RejectClass::OutOfRange), 0)
        );
        // The next good frame (counter 3) is taken, nothing lost.
        assert_eq!(
            action(&mut d, frame(0x100, &c(0.3, 3))),
            (
                RxAction::Command {
                    cmd_rad: 0.3,
                    seq: 4
                },
                0
            )
        );
        // Counter 4 lost on the bus: 5 is taken, one frame lost.
        assert_eq!(
            action(&mut d, frame(0x100, &c(0.5, 5))),
            (
                RxAction::Command {
                    cmd_rad: 0.5,
                    seq: 6
                },
                1
            )
        );
        // An invalid value in sequence keeps its counter step.
        let mut inv = c(0.0, 6);
        inv[..2].copy_from_slice(&wire::INVALID_RAW.to_le_bytes());
        assert_eq!(
            action(&mut d, frame(0x100, &inv)),
            (RxAction::Reject(RejectClass::Invalid), 0)
        );
        assert!(matches!(
            action(&mut d, frame(0x100, &c(0.7, 7))),
            (RxAction::Command { seq: 8, .. }, 0)
        ));
        // A repeat.
        assert_eq!(
            action(&mut d, frame(0x100, &c(0.7, 7))),
            (RxAction::Reject(RejectClass::Counter), 0)
        );
    }

    #[test]
    fn a_hold_is_a_fresh_frame_with_its_own_sequence_number() {
        let cfg = CanConfig {
            mode_byte: true,
            ..CanConfig::default()
        };
        let mut d = RxDecoder::new(&cfg, 1);
        assert!(matches!(
            action(&mut d, frame(0x100, &cmd(&cfg, 0.1, 0, Mode::Active))).0,
            RxAction::Command { seq: 1, .. }
        ));
        assert_eq!(
            action(&mut d, frame(0x100, &cmd(&cfg, 0.9, 1, Mode::Hold))),
            (RxAction::Hold { seq: 2 }, 0)
        );
        // A HOLD repeating a counter is a repeat like any other.
        assert_eq!(
            action(&mut d, frame(0x100, &cmd(&cfg, 0.9, 1, Mode::Hold))),
            (RxAction::Reject(RejectClass::Counter), 0)
        );
    }

    #[test]
    fn commands_and_loads_of_one_actuator_have_their_own_counters() {
        let cfg = CanConfig::default();
        let mut d = RxDecoder::new(&cfg, 1);
        let c0 = cmd(&cfg, 0.1, 0, Mode::Active);
        action(&mut d, frame(0x100, &c0));
        assert_eq!(
            action(&mut d, frame(0x200, &encode_load(&cfg, 2.0, 0))),
            (RxAction::Load { load: 2.0, seq: 1 }, 0)
        );
        assert_eq!(
            action(&mut d, frame(0x200, &[0, 0])),
            (RxAction::Reject(RejectClass::Dlc), 0)
        );
    }

    // Issue 11: no wire frame can panic the decoder or yield a value that
    // is not finite, whatever the resolution.
    #[test]
    fn any_payload_gives_a_verdict_and_only_finite_values() {
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for cfg in [
            CanConfig::default(),
            CanConfig {
                mode_byte: true,
                counter_bits: 8,
                mode: CanMode::Fd,
                ..CanConfig::default()
            },
        ] {
            let mut cfg = cfg;
            // Not a valid config (validate refuses it): the decoder is
            // still safe.
            cfg.scaling.cmd_rad_per_lsb = 1e305;
            cfg.scaling.load_per_lsb = f64::MAX;
            let mut d = RxDecoder::new(&cfg, 3);
            let mut buf = [0u8; 64];
            for _ in 0..50_000 {
                let r = next();
                let len = (r % 66) as usize;
                for b in buf.iter_mut().take(len.min(64)) {
                    *b = next() as u8;
                }
                let f = RxFrame {
                    id: 0xFE + (r >> 8) as u32 % 0x110,
                    extended: r & (1 << 20) != 0,
                    fd: r & (1 << 21) != 0,
                    data: &buf[..len.min(64)],
                };
                if let Some(e) = d.on_frame(&f) {
                    assert!(e.ch < 3);
                    match e.action {
                        RxAction::Command { cmd_rad: v, .. } | RxAction::Load { load: v, .. } => {
                            assert!(v.is_finite(), "{f:?} gave {v}")
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}
