//! The rig's `[dronecan]` section and its resolution against the rig.

use serde::Deserialize;
use std::collections::BTreeMap;

/// One channel's place on the DroneCAN bus (`[dronecan.actuators.<channel>]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorMap {
    /// The `actuator_id` of ArrayCommand and Status (0–255).
    pub actuator_id: u8,
    /// The deflection a UNITLESS command of ±1 means, rad. Without it,
    /// UNITLESS commands for this channel are refused (class
    /// `command_type`).
    pub travel_rad: Option<f64>,
    /// Moment arm, m: Status `force` is the load torque / this (N). Without
    /// it, `force` is the load torque itself (N·m, as the DSDL allows for a
    /// rotary actuator).
    pub moment_arm_m: Option<f64>,
}

/// The rig's `[dronecan]` section: a DroneCAN servo node on a classic CAN
/// bus. Every key has a default.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DroneCanConfig {
    /// SocketCAN interface, or `unix:<path>` (the stand-in of
    /// [`crate::link`]). Default `"vcan0"`.
    pub interface: String,
    /// This node's id, 1–127. Default `42`.
    pub node_id: u8,
    /// The node name in GetNodeInfo. Default `"org.actemu.<rig name>"`.
    pub name: Option<String>,
    /// Nominal bit rate, bit/s, for the bus budget. Default `1_000_000`.
    pub bitrate_bps: u32,
    /// actuator.Status per actuator, Hz (rounded to a whole number of
    /// ticks). Default `50` (UDRAL advises at most 50 Hz).
    pub status_rate_hz: f64,
    /// The autopilot's ArrayCommand rate, Hz, for the bus budget. Default
    /// `50` (ArduPilot's `CAN_D1_UC_SRV_RT` default).
    pub command_rate_hz: f64,
    /// An incomplete multi-frame transfer is dropped after this, and a
    /// transfer repeating the last transfer ID within it is a duplicate,
    /// ms. Default `1000`.
    pub transfer_timeout_ms: u32,
    /// Output-ring polls per tick (extra latency ≤ tick / this). Default `2`.
    pub tx_polls_per_tick: u32,
    /// Channel name → actuator id, travel and moment arm. Default: channel
    /// `i` (config order) is actuator id `i`, with no travel and no arm.
    pub actuators: BTreeMap<String, ActuatorMap>,
}

impl Default for DroneCanConfig {
    fn default() -> DroneCanConfig {
        DroneCanConfig {
            interface: "vcan0".into(),
            node_id: 42,
            name: None,
            bitrate_bps: 1_000_000,
            status_rate_hz: 50.0,
            command_rate_hz: 50.0,
            transfer_timeout_ms: 1000,
            tx_polls_per_tick: 2,
            actuators: BTreeMap::new(),
        }
    }
}

/// A channel on the bus, resolved against the rig.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedActuator {
    /// The channel index (config order).
    pub ch: usize,
    /// The channel's name.
    pub name: String,
    /// The actuator id.
    pub actuator_id: u8,
    /// UNITLESS ±1 → ±this, rad.
    pub travel_rad: Option<f64>,
    /// Status force = TL / this.
    pub moment_arm_m: Option<f64>,
}

/// A `[dronecan]` section that cannot work: the key (inside the section)
/// and what is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("dronecan.{key}: {message}")]
pub struct DroneCanConfigError {
    /// The key, dotted.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

fn err(key: impl Into<String>, message: impl Into<String>) -> DroneCanConfigError {
    DroneCanConfigError {
        key: key.into(),
        message: message.into(),
    }
}

impl DroneCanConfig {
    /// The node's channels for a rig with these `channels` (names, config
    /// order) at `rate_hz`, in channel order; the error names the first bad
    /// key.
    pub fn map_channels(
        &self,
        channels: &[String],
        rate_hz: f64,
    ) -> Result<Vec<MappedActuator>, DroneCanConfigError> {
        if !crate::link::valid_interface(&self.interface) {
            return Err(err(
                "interface",
                format!(
                    "must be 1..=15 bytes, or unix:<path of 1..=107 bytes> (got {:?})",
                    self.interface
                ),
            ));
        }
        if !(1..=127).contains(&self.node_id) {
            return Err(err(
                "node_id",
                format!("must be 1..=127 (got {})", self.node_id),
            ));
        }
        if let Some(n) = &self.name
            && (n.is_empty() || n.len() > super::dsdl::MAX_NAME_LEN)
        {
            return Err(err(
                "name",
                format!("must be 1..=80 bytes (got {})", n.len()),
            ));
        }
        if self.bitrate_bps == 0 {
            return Err(err("bitrate_bps", "must be > 0"));
        }
        if !(self.status_rate_hz.is_finite()
            && self.status_rate_hz > 0.0
            && self.status_rate_hz <= rate_hz)
        {
            return Err(err(
                "status_rate_hz",
                format!(
                    "must be > 0 and at most the tick rate {rate_hz} Hz (got {})",
                    self.status_rate_hz
                ),
            ));
        }
        if !(self.command_rate_hz.is_finite() && self.command_rate_hz > 0.0) {
            return Err(err(
                "command_rate_hz",
                format!("must be finite and > 0 (got {})", self.command_rate_hz),
            ));
        }
        if self.transfer_timeout_ms == 0 {
            return Err(err("transfer_timeout_ms", "must be >= 1 (got 0)"));
        }
        if self.tx_polls_per_tick == 0 {
            return Err(err("tx_polls_per_tick", "must be >= 1 (got 0)"));
        }
        if channels.is_empty() {
            return Err(err("", "a DroneCAN rig needs at least one actuator"));
        }
        if self.actuators.is_empty() {
            if channels.len() > 256 {
                return Err(err(
                    "actuators",
                    "more than 256 channels: map them explicitly",
                ));
            }
            return Ok((0..channels.len())
                .map(|ch| MappedActuator {
                    ch,
                    name: channels[ch].clone(),
                    actuator_id: ch as u8,
                    travel_rad: None,
                    moment_arm_m: None,
                })
                .collect());
        }
        let mut out = Vec::with_capacity(self.actuators.len());
        for (name, a) in &self.actuators {
            let key = format!("actuators.{name}");
            let Some(ch) = channels.iter().position(|c| c == name) else {
                return Err(err(
                    key,
                    format!(
                        "no actuator of that name in the rig (it has {})",
                        channels.join(", ")
                    ),
                ));
            };
            for (k, v) in [
                ("travel_rad", a.travel_rad),
                ("moment_arm_m", a.moment_arm_m),
            ] {
                if let Some(v) = v
                    && !(v.is_finite() && v > 0.0)
                {
                    return Err(err(
                        format!("{key}.{k}"),
                        format!("must be finite and > 0 (got {v})"),
                    ));
                }
            }
            if let Some(o) = out
                .iter()
                .find(|o: &&MappedActuator| o.actuator_id == a.actuator_id)
            {
                return Err(err(
                    format!("{key}.actuator_id"),
                    format!("{} is also the id of {}", a.actuator_id, channels[o.ch]),
                ));
            }
            out.push(MappedActuator {
                ch,
                name: name.clone(),
                actuator_id: a.actuator_id,
                travel_rad: a.travel_rad,
                moment_arm_m: a.moment_arm_m,
            });
        }
        out.sort_by_key(|m| m.ch);
        Ok(out)
    }

    /// Ticks between two Status publications at `rate_hz`.
    pub fn status_every_n_ticks(&self, rate_hz: f64) -> u32 {
        (rate_hz / self.status_rate_hz)
            .round()
            .clamp(1.0, u32::MAX as f64) as u32
    }

    /// The node name for a rig named `rig`.
    pub fn node_name(&self, rig: &str) -> String {
        let mut n = self
            .name
            .clone()
            .unwrap_or_else(|| format!("org.actemu.{rig}"));
        let mut cut = n.len().min(super::dsdl::MAX_NAME_LEN);
        while !n.is_char_boundary(cut) {
            cut -= 1;
        }
        n.truncate(cut);
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chans() -> Vec<String> {
        vec!["pitch".into(), "yaw".into()]
    }

    #[test]
    fn without_a_table_channels_are_ids_in_order() {
        let cfg: DroneCanConfig = toml::from_str("node_id = 7").unwrap();
        let m = cfg.map_channels(&chans(), 1000.0).unwrap();
        assert_eq!((m[0].actuator_id, m[1].actuator_id, m[1].ch), (0, 1, 1));
        assert_eq!(cfg.status_every_n_ticks(1000.0), 20);
        assert_eq!(cfg.node_name("stage1"), "org.actemu.stage1");
    }

    #[test]
    fn the_table_maps_names_and_bad_entries_name_their_key() {
        let cfg: DroneCanConfig = toml::from_str(
            "[actuators.yaw]\nactuator_id = 3\ntravel_rad = 0.2\n[actuators.pitch]\nactuator_id = 9",
        )
        .unwrap();
        let m = cfg.map_channels(&chans(), 1000.0).unwrap();
        assert_eq!((m[0].ch, m[0].actuator_id, m[1].actuator_id), (0, 9, 3));
        assert_eq!(m[1].travel_rad, Some(0.2));
        let e = |t: &str| {
            toml::from_str::<DroneCanConfig>(t)
                .unwrap()
                .map_channels(&chans(), 1000.0)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            e("[actuators.roll]\nactuator_id = 1"),
            "dronecan.actuators.roll: no actuator of that name in the rig (it has pitch, yaw)"
        );
        assert_eq!(
            e("[actuators.yaw]\nactuator_id = 1\n[actuators.pitch]\nactuator_id = 1"),
            "dronecan.actuators.yaw.actuator_id: 1 is also the id of pitch"
        );
        assert_eq!(
            e("[actuators.yaw]\nactuator_id = 1\ntravel_rad = -1.0"),
            "dronecan.actuators.yaw.travel_rad: must be finite and > 0 (got -1)"
        );
        assert_eq!(
            e("node_id = 0"),
            "dronecan.node_id: must be 1..=127 (got 0)"
        );
        assert_eq!(
            e("status_rate_hz = 2000.0"),
            "dronecan.status_rate_hz: must be > 0 and at most the tick rate 1000 Hz (got 2000)"
        );
        assert!(toml::from_str::<DroneCanConfig>("nodeid = 3").is_err());
    }
}
