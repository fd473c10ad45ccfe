//! The DroneCAN node's worst-case bus load, with the frame times of
//! [`crate::budget`] (29-bit identifiers, worst-case bit stuffing).

use super::dsdl::{COMMAND_LEN, MAX_COMMANDS, NODE_STATUS_LEN, STATUS_LEN};
use super::transport::{FRAME_PAYLOAD, frames_for};
use crate::budget::{BusLoad, MessageLoad, classic_frame_bits};

/// The data bytes (tail included) of each frame of a transfer of
/// `payload_len` bytes.
fn frame_lengths(payload_len: usize) -> impl Iterator<Item = usize> {
    let n = frames_for(payload_len);
    let total = if n == 1 { payload_len } else { payload_len + 2 };
    (0..n).map(move |i| (total - i * FRAME_PAYLOAD).min(FRAME_PAYLOAD) + 1)
}

fn add(
    messages: &mut Vec<MessageLoad>,
    kind: &'static str,
    payload_len: usize,
    per_s: f64,
    bitrate: f64,
) {
    for bytes in frame_lengths(payload_len) {
        match messages
            .iter_mut()
            .find(|m| m.kind == kind && m.payload_bytes == bytes)
        {
            Some(m) => m.frames_per_s += per_s,
            None => messages.push(MessageLoad {
                kind,
                payload_bytes: bytes,
                frames_per_s: per_s,
                frame_time_s: classic_frame_bits(bytes, true) as f64 / bitrate,
            }),
        }
    }
}

/// The load of `n_actuators` on the bus: the autopilot's ArrayCommand at
/// `command_hz` (all actuators, 15 per transfer), one actuator.Status per
/// actuator at `status_hz` (2 frames each), and this node's NodeStatus at
/// 1 Hz, at `bitrate_bps`. One entry per message kind and frame length.
pub fn dronecan_bus_load(
    n_actuators: usize,
    command_hz: f64,
    status_hz: f64,
    bitrate_bps: u32,
) -> BusLoad {
    let bitrate = bitrate_bps.max(1) as f64;
    let mut messages = Vec::new();
    let mut left = n_actuators;
    while left > 0 {
        let k = left.min(MAX_COMMANDS);
        add(
            &mut messages,
            "command",
            k * COMMAND_LEN,
            command_hz,
            bitrate,
        );
        left -= k;
    }
    add(
        &mut messages,
        "status",
        STATUS_LEN,
        n_actuators as f64 * status_hz,
        bitrate,
    );
    add(&mut messages, "node", NODE_STATUS_LEN, 1.0, bitrate);
    BusLoad {
        load: messages
            .iter()
            .map(|m| m.frames_per_s * m.frame_time_s)
            .sum(),
        frames_per_s: messages.iter().map(|m| m.frames_per_s).sum(),
        messages,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BusVerdict;

    #[test]
    fn frame_lengths_follow_the_split() {
        assert_eq!(frame_lengths(7).collect::<Vec<_>>(), [8]);
        // Status: 8 bytes + CRC = 10 → 7 + 3.
        assert_eq!(frame_lengths(8).collect::<Vec<_>>(), [8, 4]);
        // 15 commands: 60 + 2 = 62 → 8 frames of 7 and one of 6.
        let l: Vec<_> = frame_lengths(60).collect();
        assert_eq!((l.len(), l[8]), (9, 7));
    }

    #[test]
    fn status_for_many_servos_at_1khz_overloads_a_1mbit_bus() {
        // 8 servos, Status at 50 Hz, commands at 50 Hz: a few percent.
        let b = dronecan_bus_load(8, 50.0, 50.0, 1_000_000);
        assert_eq!(b.verdict(), BusVerdict::Ok, "{}", b.load);
        // Status frames: 160 bits (8 bytes) + 96 bits (4 bytes, 29-bit id:
        // 54 + 32 + 13 + 21 = 120). 8 × 1 kHz × 280 bits = 2.24 Mbit/s.
        assert_eq!(classic_frame_bits(4, true), 120);
        let b = dronecan_bus_load(8, 50.0, 1000.0, 1_000_000);
        assert_eq!(b.verdict(), BusVerdict::Refuse, "{}", b.load);
        let status: f64 = b
            .messages
            .iter()
            .filter(|m| m.kind == "status")
            .map(|m| m.frames_per_s * m.frame_time_s)
            .sum();
        assert!((status - 8000.0 * 280e-6).abs() < 1e-9, "{status}");
    }
}
