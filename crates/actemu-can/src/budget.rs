//! The bus budget: worst-case bus load of a rig's protocol.
//!
//! # Frame times (worst-case bit stuffing)
//! Classic CAN (Davis, Burns, Bril, Lukkien, *Controller Area Network (CAN)
//! schedulability analysis: refuted, revisited and revised*, Real-Time
//! Systems 35, 2007, eq. 1): a frame of `s` data bytes takes
//! `g + 8s + 13 + ⌊(g + 8s − 1)/4⌋` bit times, `g` = 34 (11-bit) or 54
//! (29-bit), including the 3-bit interframe space: 135 bits for 8 bytes at
//! 11 bits, 160 at 29 bits.
//!
//! CAN FD (ISO 11898-1:2015 §10; F. Hartwich, *CAN with Flexible
//! Data-Rate*, iCC 2012), counted per phase:
//! - nominal rate: SOF … BRS = 17 bits (11-bit id) or 36 (29-bit), plus
//!   ⌊(that − 1)/4⌋ dynamic stuff bits; CRC delimiter, ACK slot and
//!   delimiter, EOF and IFS = 13 bits;
//! - data rate (nominal without BRS): ESI + DLC + data = `5 + 8n` bits, plus
//!   ⌈(5 + 8n)/4⌉ dynamic stuff bits (one every 4 bits from the first, the
//!   worst case whatever the preceding bits), the 4-bit stuff count and the
//!   CRC (17 bits up to 16 bytes, 21 above), plus the fixed stuff bits: one
//!   before the stuff count and one after every 4 bits of stuff count + CRC
//!   (6 for CRC-17, 7 for CRC-21).
//!
//! # Traffic assumed
//! Per actuator one command frame and one load-torque frame at
//! `command_rate_hz` (default: the tick rate), and the state frames at
//! `rate_hz / state_every_n_ticks`. In FD mode every frame is an FD frame
//! (with BRS if `brs`); in classic mode every frame is classic.

use crate::config::{CanConfig, CanMode};
use crate::wire::{LOAD_LEN, STATE_RECORD_LEN, command_len, fd_len};

/// Above this load, [`BusLoad::verdict`] warns.
pub const WARN_LOAD: f64 = 0.70;
/// Above this load, [`BusLoad::verdict`] refuses.
pub const REFUSE_LOAD: f64 = 1.00;

/// What `actemu check` makes of a bus load.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusVerdict {
    /// At most 70 %.
    Ok,
    /// Above 70 %, at most 100 %: works, with little margin for other traffic.
    Warn,
    /// Above 100 %: the bus cannot carry the protocol; refuse the rig.
    Refuse,
}

/// One message kind's share of the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MessageLoad {
    /// `"command"`, `"load"` or `"state"`.
    pub kind: &'static str,
    /// Payload bytes per frame.
    pub payload_bytes: usize,
    /// Frames per second (all actuators).
    pub frames_per_s: f64,
    /// Worst-case time on the bus per frame, s.
    pub frame_time_s: f64,
}

/// The worst-case load of a rig's CAN protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct BusLoad {
    /// Bus occupancy, a fraction (1.0 = 100 %).
    pub load: f64,
    /// Frames per second, all kinds.
    pub frames_per_s: f64,
    /// Per message kind.
    pub messages: Vec<MessageLoad>,
}

impl BusLoad {
    /// [`BusVerdict::Refuse`] above 100 %, [`BusVerdict::Warn`] above 70 %.
    pub fn verdict(&self) -> BusVerdict {
        if self.load.is_nan() || self.load > REFUSE_LOAD {
            BusVerdict::Refuse
        } else if self.load > WARN_LOAD {
            BusVerdict::Warn
        } else {
            BusVerdict::Ok
        }
    }

    /// The table `actemu check` prints: one line per message kind, then the
    /// total.
    pub fn table_lines(&self) -> Vec<String> {
        let mut lines: Vec<String> = self
            .messages
            .iter()
            .map(|m| {
                format!(
                    "  {:<8} {:>2} bytes  {:>9.1} frames/s  {:>7.2} us/frame  {:>6.1} %",
                    m.kind,
                    m.payload_bytes,
                    m.frames_per_s,
                    m.frame_time_s * 1e6,
                    100.0 * m.frames_per_s * m.frame_time_s
                )
            })
            .collect();
        lines.push(format!(
            "  total             {:>9.1} frames/s                {:>6.1} %",
            self.frames_per_s,
            100.0 * self.load
        ));
        lines
    }
}

/// Worst-case bit times of a classic data frame of `bytes` data bytes.
pub fn classic_frame_bits(bytes: usize, extended: bool) -> u32 {
    let g = if extended { 54 } else { 34 };
    let s = bytes as u32;
    g + 8 * s + 13 + (g + 8 * s - 1) / 4
}

/// Worst-case (nominal-phase bits, data-phase bits) of an FD frame of
/// `bytes` data bytes (rounded up to an FD length).
pub fn fd_frame_bits(bytes: usize, extended: bool) -> (u32, u32) {
    let n = fd_len(bytes).unwrap_or(64) as u32;
    let arb = if extended { 36 } else { 17 };
    let nominal = arb + (arb - 1) / 4 + 13;
    let stuffable = 5 + 8 * n;
    let (crc, fixed) = if n <= 16 { (17, 6) } else { (21, 7) };
    let data = stuffable + stuffable.div_ceil(4) + 4 + crc + fixed;
    (nominal, data)
}

fn frame_time_s(cfg: &CanConfig, bytes: usize) -> f64 {
    let nominal = cfg.bitrate_bps as f64;
    match cfg.mode {
        CanMode::Classic => classic_frame_bits(bytes, cfg.extended()) as f64 / nominal,
        CanMode::Fd => {
            let (a, d) = fd_frame_bits(bytes, cfg.extended());
            let data_rate = if cfg.brs {
                cfg.data_bitrate_bps as f64
            } else {
                nominal
            };
            a as f64 / nominal + d as f64 / data_rate
        }
    }
}

/// The worst-case bus load of `n_actuators` at `rate_hz` ticks per second.
/// `cfg` should have passed [`CanConfig::validate`].
pub fn bus_load(cfg: &CanConfig, n_actuators: usize, rate_hz: f64) -> BusLoad {
    let cmd_hz = cfg.command_rate_hz.unwrap_or(rate_hz);
    let state_hz = rate_hz / cfg.state_every_n_ticks.max(1) as f64;
    let n = n_actuators as f64;
    let mut messages = vec![
        MessageLoad {
            kind: "command",
            payload_bytes: command_len(cfg),
            frames_per_s: n * cmd_hz,
            frame_time_s: frame_time_s(cfg, command_len(cfg)),
        },
        MessageLoad {
            kind: "load",
            payload_bytes: LOAD_LEN,
            frames_per_s: n * cmd_hz,
            frame_time_s: frame_time_s(cfg, LOAD_LEN),
        },
    ];
    match cfg.mode {
        CanMode::Classic => messages.push(MessageLoad {
            kind: "state",
            payload_bytes: STATE_RECORD_LEN,
            frames_per_s: n * state_hz,
            frame_time_s: frame_time_s(cfg, STATE_RECORD_LEN),
        }),
        CanMode::Fd => {
            let per = crate::wire::FD_ACTUATORS_PER_FRAME;
            let full = n_actuators / per;
            let rest = n_actuators % per;
            for (count, k) in [(full, per), (usize::from(rest > 0), rest)] {
                if count > 0 {
                    let bytes = fd_len(k * STATE_RECORD_LEN).unwrap_or(64);
                    messages.push(MessageLoad {
                        kind: "state",
                        payload_bytes: bytes,
                        frames_per_s: count as f64 * state_hz,
                        frame_time_s: frame_time_s(cfg, bytes),
                    });
                }
            }
        }
    }
    let load = messages
        .iter()
        .map(|m| m.frames_per_s * m.frame_time_s)
        .sum();
    let frames_per_s = messages.iter().map(|m| m.frames_per_s).sum();
    BusLoad {
        load,
        frames_per_s,
        messages,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::IdFormat;

    #[test]
    fn classic_worst_cases_match_davis_2007() {
        assert_eq!(classic_frame_bits(8, false), 135);
        assert_eq!(classic_frame_bits(8, true), 160);
        // 0 bytes, 11-bit: 34 + 13 + 8 = 55 (ibid.).
        assert_eq!(classic_frame_bits(0, false), 55);
    }

    #[test]
    fn fd_frame_of_64_bytes_counts_crc21_and_fixed_stuff_bits() {
        let (a, d) = fd_frame_bits(64, false);
        // 17 + 4 + 13 nominal; 517 + 130 + 4 + 21 + 7 data.
        assert_eq!((a, d), (34, 679));
        let (a, d) = fd_frame_bits(8, true);
        assert_eq!((a, d), (36 + 8 + 13, 69 + 18 + 4 + 17 + 6));
    }

    #[test]
    fn eight_actuators_at_1khz_classic_1mbit_is_refused() {
        // 8 × 1 kHz × (cmd 3 B: 34+24+13+14=85 bits, load 85, state 135)
        // = 8000 × 305 bits = 2.44 Mbit/s on a 1 Mbit/s bus.
        let cfg = CanConfig::default();
        let b = bus_load(&cfg, 8, 1000.0);
        assert_eq!(classic_frame_bits(3, false), 85);
        assert!((b.load - 2.44).abs() < 1e-12, "{}", b.load);
        assert_eq!(b.verdict(), BusVerdict::Refuse);
        assert_eq!(b.frames_per_s, 24_000.0);
    }

    #[test]
    fn two_actuators_at_1khz_warn_and_one_is_ok() {
        let cfg = CanConfig::default();
        assert_eq!(bus_load(&cfg, 2, 1000.0).verdict(), BusVerdict::Ok); // 61 %
        let cfg = CanConfig {
            mode_byte: true,
            ..Default::default()
        };
        // cmd 4 B = 95 bits; 2 × (95 + 85 + 135) = 630 → 63 %.
        assert!((bus_load(&cfg, 2, 1000.0).load - 0.63).abs() < 1e-12);
        let cfg = CanConfig {
            id_format: IdFormat::Extended,
            ..Default::default()
        };
        // 29-bit: cmd/load 54+24+13+19 = 110, state 160: 2 × 380 = 76 %.
        let b = bus_load(&cfg, 2, 1000.0);
        assert!((b.load - 0.76).abs() < 1e-12, "{}", b.load);
        assert_eq!(b.verdict(), BusVerdict::Warn);
    }

    #[test]
    fn decimation_and_fd_packing_reduce_the_state_share() {
        let fd = CanConfig {
            mode: CanMode::Fd,
            ..Default::default()
        };
        let b = bus_load(&fd, 9, 1000.0);
        let states: Vec<_> = b.messages.iter().filter(|m| m.kind == "state").collect();
        assert_eq!(states.len(), 2);
        assert_eq!((states[0].payload_bytes, states[1].payload_bytes), (64, 8));
        assert_eq!(states[0].frames_per_s + states[1].frames_per_s, 2000.0);
        let dec = CanConfig {
            state_every_n_ticks: 4,
            ..Default::default()
        };
        let full = bus_load(&CanConfig::default(), 1, 1000.0).load;
        let less = bus_load(&dec, 1, 1000.0).load;
        assert!((full - less - 0.75 * 0.135).abs() < 1e-12);
    }
}
