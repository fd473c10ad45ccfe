//! The rig's `[can]` section: [`CanConfig`] and its validation.

use serde::Deserialize;

/// Classic CAN 2.0 or CAN FD, per rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CanMode {
    /// Classic CAN: one 8-byte state frame per actuator (the default).
    #[default]
    Classic,
    /// CAN FD: the states of up to 8 actuators packed in one FD frame
    /// (8 bytes each, padded to the next FD length), bit-rate switch per
    /// [`CanConfig::brs`].
    Fd,
}

/// 11-bit (standard) or 29-bit (extended) identifiers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IdFormat {
    /// 11-bit identifiers, 0..=0x7FF (the default).
    #[default]
    Standard,
    /// 29-bit identifiers, 0..=0x1FFF_FFFF.
    Extended,
}

/// Byte order of the 16-bit signals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ByteOrder {
    /// Little endian ("Intel", DBC `@1`), the default.
    #[default]
    Little,
    /// Big endian ("Motorola", DBC `@0`).
    Big,
}

/// The largest full scale (32767 LSB) of a command resolution,
/// `scaling.cmd_rad_per_lsb`: 100 rad (16 turns), far beyond any servo's
/// travel, so only a mistaken resolution is refused.
pub const MAX_CMD_FULL_SCALE_RAD: f64 = 100.0;
/// The largest full scale of a load-torque resolution,
/// `scaling.load_per_lsb`: 1e9 model torque units.
pub const MAX_LOAD_FULL_SCALE: f64 = 1e9;

/// Resolution (one LSB of the signed 16-bit wire integer) and accepted
/// range of every signal. The raw value `-32768` (`0x8000`) is reserved as
/// "invalid" in both directions, so a signal spans ±32767 LSB.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scaling {
    /// δc, rad per LSB. Default `1e-4` (±3.2767 rad).
    pub cmd_rad_per_lsb: f64,
    /// Commands with |δc| above this are rejected as out of range. Default
    /// `None`: the whole wire range (±32767 LSB) is accepted.
    pub cmd_max_abs_rad: Option<f64>,
    /// TL, model torque unit per LSB. Default `0.01` (±327.67).
    pub load_per_lsb: f64,
    /// Load torques with |TL| above this are rejected. Default `None`.
    pub load_max_abs: Option<f64>,
    /// δ, rad per LSB. Default `1e-4` (±3.2767 rad).
    pub delta_rad_per_lsb: f64,
    /// δ̇, rad/s per LSB. Default `1e-3` (±32.767 rad/s).
    pub delta_dot_rad_s_per_lsb: f64,
    /// δ̈, rad/s² per LSB. Default `0.1` (±3276.7 rad/s²).
    pub delta_ddot_rad_s2_per_lsb: f64,
}

impl Default for Scaling {
    fn default() -> Scaling {
        Scaling {
            cmd_rad_per_lsb: 1e-4,
            cmd_max_abs_rad: None,
            load_per_lsb: 0.01,
            load_max_abs: None,
            delta_rad_per_lsb: 1e-4,
            delta_dot_rad_s_per_lsb: 1e-3,
            delta_ddot_rad_s2_per_lsb: 0.1,
        }
    }
}

/// The rig's `[can]` section. Every key has a default (see each field), so
/// `[can]` with only `interface` is a complete classic-CAN rig.
///
/// Identifiers: actuator `i` (config order, from 0) commands on
/// `command_base_id + i`, load torques on `load_base_id + i`, and answers on
/// `state_base_id + i` (classic) or `state_base_id + i / 8` (FD, 8
/// actuators per frame).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanConfig {
    /// SocketCAN interface, or `unix:<path>`: the `SOCK_SEQPACKET`
    /// stand-in ([`crate::link`]). Default `"vcan0"`.
    pub interface: String,
    /// Classic or FD. Default `classic`.
    pub mode: CanMode,
    /// FD only: set the bit-rate-switch flag on state frames. Default `true`.
    pub brs: bool,
    /// 11- or 29-bit identifiers. Default `standard`.
    pub id_format: IdFormat,
    /// First command identifier. Default `0x100`.
    pub command_base_id: u32,
    /// First load-torque identifier. Default `0x200`.
    pub load_base_id: u32,
    /// First state identifier. Default `0x300`.
    pub state_base_id: u32,
    /// Byte order of the 16-bit signals. Default `little`.
    pub byte_order: ByteOrder,
    /// Signal resolutions and accepted ranges.
    pub scaling: Scaling,
    /// Nominal (arbitration) bit rate, bit/s. Default `1_000_000`.
    pub bitrate_bps: u32,
    /// FD data-phase bit rate, bit/s (used when `brs`). Default `5_000_000`.
    pub data_bitrate_bps: u32,
    /// Send states every N ticks. Default `1`.
    pub state_every_n_ticks: u32,
    /// Width of the rolling counters: `4` or `8` bits. Default `4`.
    pub counter_bits: u8,
    /// Command frames carry a mode byte (0 = ACTIVE, 1 = HOLD). Default
    /// `false`.
    pub mode_byte: bool,
    /// After a rejected wire frame, the actuator's state frames carry the
    /// REJECTED flag for this many state frames. Default `10`.
    pub reject_flag_frames: u32,
    /// Rate at which the peers send commands and load torques, Hz, for the
    /// bus budget and the DBC cycle times. Default `None`: the tick rate.
    pub command_rate_hz: Option<f64>,
    /// How often per tick the TX task polls the output ring (the added
    /// command→state latency is at most a tick / this). Default `2`.
    pub tx_polls_per_tick: u32,
    /// Unit of TL written into the DBC (set it to the model's torque unit;
    /// nothing else uses it). Default `"Nm"`.
    pub load_unit: String,
}

impl Default for CanConfig {
    fn default() -> CanConfig {
        CanConfig {
            interface: "vcan0".into(),
            mode: CanMode::Classic,
            brs: true,
            id_format: IdFormat::Standard,
            command_base_id: 0x100,
            load_base_id: 0x200,
            state_base_id: 0x300,
            byte_order: ByteOrder::Little,
            scaling: Scaling::default(),
            bitrate_bps: 1_000_000,
            data_bitrate_bps: 5_000_000,
            state_every_n_ticks: 1,
            counter_bits: 4,
            mode_byte: false,
            reject_flag_frames: 10,
            command_rate_hz: None,
            load_unit: "Nm".into(),
            tx_polls_per_tick: 2,
        }
    }
}

/// A `[can]` section that cannot work, naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CanConfigError {
    /// `can.interface` is empty or longer than IFNAMSIZ-1 (15) bytes (or
    /// `unix:` with no path or one longer than 107 bytes).
    #[error("can.interface must be 1..=15 bytes, or unix:<path of 1..=107 bytes> (got {0:?})")]
    Interface(String),
    /// A resolution is not finite and > 0.
    #[error("can.scaling.{key} must be finite and > 0 (got {value})")]
    Resolution {
        /// The key.
        key: &'static str,
        /// The value.
        value: f64,
    },
    /// A receive resolution whose full scale (32767 LSB) is beyond
    /// [`MAX_CMD_FULL_SCALE_RAD`] or [`MAX_LOAD_FULL_SCALE`]: a command or
    /// load torque from the wire could be absurdly large (or not finite).
    #[error(
        "can.scaling.{key} must keep the full scale (32767 LSB) within {max:e} (got {value:e}: {full_scale:e})"
    )]
    FullScale {
        /// The key.
        key: &'static str,
        /// The resolution.
        value: f64,
        /// 32767 · the resolution.
        full_scale: f64,
        /// The bound.
        max: f64,
    },
    /// A range limit is not finite and > 0.
    #[error("can.scaling.{key} must be finite and > 0 (got {value})")]
    Range {
        /// The key.
        key: &'static str,
        /// The value.
        value: f64,
    },
    /// A bit rate is zero.
    #[error("can.{key} must be > 0")]
    Bitrate {
        /// The key.
        key: &'static str,
    },
    /// `can.state_every_n_ticks` is zero.
    #[error("can.state_every_n_ticks must be >= 1 (got 0)")]
    Decimation,
    /// `can.counter_bits` is not 4 or 8.
    #[error("can.counter_bits must be 4 or 8 (got {0})")]
    CounterBits(u8),
    /// An identifier range does not fit the identifier format.
    #[error("can.{key} = {base:#x}: ids up to {last:#x} exceed the {format} maximum {max:#x}")]
    IdRange {
        /// The key.
        key: &'static str,
        /// The base identifier.
        base: u32,
        /// The last identifier used.
        last: u32,
        /// `11-bit` or `29-bit`.
        format: &'static str,
        /// The format's maximum.
        max: u32,
    },
    /// Two identifier ranges overlap.
    #[error("can.{a} and can.{b} ranges overlap (id {id:#x})")]
    IdOverlap {
        /// One key.
        a: &'static str,
        /// The other key.
        b: &'static str,
        /// An identifier in both.
        id: u32,
    },
    /// No actuators.
    #[error("a CAN rig needs at least one actuator")]
    NoActuators,
    /// `can.command_rate_hz` not finite and > 0.
    #[error("can.command_rate_hz must be finite and > 0 (got {0})")]
    CommandRate(f64),
}

impl CanConfig {
    /// Checks every key for `n_actuators` actuators; the error names the
    /// first bad key.
    pub fn validate(&self, n_actuators: usize) -> Result<(), CanConfigError> {
        if !crate::link::valid_interface(&self.interface) {
            return Err(CanConfigError::Interface(self.interface.clone()));
        }
        let s = &self.scaling;
        for (key, value) in [
            ("cmd_rad_per_lsb", s.cmd_rad_per_lsb),
            ("load_per_lsb", s.load_per_lsb),
            ("delta_rad_per_lsb", s.delta_rad_per_lsb),
            ("delta_dot_rad_s_per_lsb", s.delta_dot_rad_s_per_lsb),
            ("delta_ddot_rad_s2_per_lsb", s.delta_ddot_rad_s2_per_lsb),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CanConfigError::Resolution { key, value });
            }
        }
        for (key, value, max) in [
            ("cmd_rad_per_lsb", s.cmd_rad_per_lsb, MAX_CMD_FULL_SCALE_RAD),
            ("load_per_lsb", s.load_per_lsb, MAX_LOAD_FULL_SCALE),
        ] {
            let full_scale = value * i16::MAX as f64;
            if full_scale > max {
                return Err(CanConfigError::FullScale {
                    key,
                    value,
                    full_scale,
                    max,
                });
            }
        }
        for (key, value) in [
            ("cmd_max_abs_rad", s.cmd_max_abs_rad),
            ("load_max_abs", s.load_max_abs),
        ] {
            if let Some(value) = value
                && !(value.is_finite() && value > 0.0)
            {
                return Err(CanConfigError::Range { key, value });
            }
        }
        if self.bitrate_bps == 0 {
            return Err(CanConfigError::Bitrate { key: "bitrate_bps" });
        }
        if self.data_bitrate_bps == 0 {
            return Err(CanConfigError::Bitrate {
                key: "data_bitrate_bps",
            });
        }
        if self.state_every_n_ticks == 0 {
            return Err(CanConfigError::Decimation);
        }
        if !matches!(self.counter_bits, 4 | 8) {
            return Err(CanConfigError::CounterBits(self.counter_bits));
        }
        if let Some(r) = self.command_rate_hz
            && !(r.is_finite() && r > 0.0)
        {
            return Err(CanConfigError::CommandRate(r));
        }
        if n_actuators == 0 {
            return Err(CanConfigError::NoActuators);
        }
        let (max, format) = match self.id_format {
            IdFormat::Standard => (0x7FF, "11-bit"),
            IdFormat::Extended => (0x1FFF_FFFF, "29-bit"),
        };
        let n = n_actuators as u32;
        let ranges = [
            ("command_base_id", self.command_base_id, n),
            ("load_base_id", self.load_base_id, n),
            (
                "state_base_id",
                self.state_base_id,
                self.n_state_frames(n_actuators) as u32,
            ),
        ];
        for (key, base, count) in ranges {
            let last = base as u64 + count as u64 - 1;
            if last > max as u64 {
                return Err(CanConfigError::IdRange {
                    key,
                    base,
                    last: last.min(u32::MAX as u64) as u32,
                    format,
                    max,
                });
            }
        }
        for i in 0..ranges.len() {
            for j in i + 1..ranges.len() {
                let (a, ab, an) = ranges[i];
                let (b, bb, bn) = ranges[j];
                let lo = ab.max(bb);
                if lo < (ab + an).min(bb + bn) {
                    return Err(CanConfigError::IdOverlap { a, b, id: lo });
                }
            }
        }
        Ok(())
    }

    /// Number of state frames per publication: `n` (classic) or `⌈n/8⌉` (FD).
    pub fn n_state_frames(&self, n_actuators: usize) -> usize {
        match self.mode {
            CanMode::Classic => n_actuators,
            CanMode::Fd => n_actuators.div_ceil(crate::wire::FD_ACTUATORS_PER_FRAME),
        }
    }

    /// Whether identifiers are 29-bit.
    pub fn extended(&self) -> bool {
        self.id_format == IdFormat::Extended
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_interface_alone_is_a_complete_section() {
        let cfg: CanConfig = toml::from_str("interface = \"can0\"").unwrap();
        assert_eq!(cfg.interface, "can0");
        assert_eq!(cfg.scaling, Scaling::default());
        cfg.validate(8).unwrap();
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = toml::from_str::<CanConfig>("interfac = \"can0\"").unwrap_err();
        assert!(e.to_string().contains("interfac"), "{e}");
        let e = toml::from_str::<CanConfig>("[scaling]\ndelta = 1.0").unwrap_err();
        assert!(e.to_string().contains("delta"), "{e}");
    }

    #[test]
    fn overlapping_id_ranges_name_both_keys() {
        let cfg = CanConfig {
            load_base_id: 0x104,
            ..Default::default()
        };
        cfg.validate(4).unwrap();
        let e = cfg.validate(5).unwrap_err();
        assert_eq!(
            e.to_string(),
            "can.command_base_id and can.load_base_id ranges overlap (id 0x104)"
        );
    }

    #[test]
    fn ids_beyond_11_bits_are_refused_but_fit_29_bits() {
        let mut cfg = CanConfig {
            state_base_id: 0x7FE,
            ..Default::default()
        };
        let e = cfg.validate(4).unwrap_err();
        assert!(
            matches!(
                e,
                CanConfigError::IdRange {
                    key: "state_base_id",
                    last: 0x801,
                    ..
                }
            ),
            "{e}"
        );
        cfg.id_format = IdFormat::Extended;
        cfg.validate(4).unwrap();
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut cfg = CanConfig::default();
        cfg.scaling.delta_dot_rad_s_per_lsb = 0.0;
        assert_eq!(
            cfg.validate(1).unwrap_err().to_string(),
            "can.scaling.delta_dot_rad_s_per_lsb must be finite and > 0 (got 0)"
        );
        // Issue 11: a resolution that makes wire commands huge or infinite.
        let mut cfg = CanConfig::default();
        cfg.scaling.cmd_rad_per_lsb = 1e300;
        assert_eq!(
            cfg.validate(1).unwrap_err().to_string(),
            "can.scaling.cmd_rad_per_lsb must keep the full scale (32767 LSB) within 1e2 (got 1e300: 3.2767e304)"
        );
        // 32767 · 1e305 is not finite.
        cfg.scaling.cmd_rad_per_lsb = 1e305;
        assert!(matches!(
            cfg.validate(1).unwrap_err(),
            CanConfigError::FullScale { .. }
        ));
        cfg.scaling.cmd_rad_per_lsb = 3e-3;
        cfg.validate(1).unwrap();
        cfg.scaling.load_per_lsb = 1e6;
        assert!(matches!(
            cfg.validate(1).unwrap_err(),
            CanConfigError::FullScale {
                key: "load_per_lsb",
                ..
            }
        ));
        let cfg = CanConfig {
            counter_bits: 6,
            ..Default::default()
        };
        assert_eq!(cfg.validate(1).unwrap_err(), CanConfigError::CounterBits(6));
        let cfg = CanConfig {
            state_every_n_ticks: 0,
            ..Default::default()
        };
        assert_eq!(cfg.validate(1).unwrap_err(), CanConfigError::Decimation);
    }
}
