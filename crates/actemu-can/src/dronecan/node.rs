//! What the node does with one received frame, as a pure state machine
//! ([`NodeDecoder::on_frame`]: no I/O, no clock, never panics), so the RX
//! task only carries out its verdicts.

use super::config::MappedActuator;
use super::dsdl::{self, command_type};
use super::transport::{CanId, Malformed, Reassembled, Reassembler, TransferKind};

/// Why one command of an ArrayCommand was refused (counted per actuator,
/// never applied).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum CommandReject {
    /// FORCE, SPEED, PWM or an unknown type; or UNITLESS for an actuator
    /// without `travel_rad`.
    #[error("command type not taken")]
    CommandType,
    /// NaN or ±inf.
    #[error("not finite")]
    NonFinite,
    /// UNITLESS beyond ±1.
    #[error("out of range")]
    OutOfRange,
}

impl CommandReject {
    /// Every class, in the order of [`CommandReject::index`].
    pub const ALL: [CommandReject; 3] = [
        CommandReject::CommandType,
        CommandReject::NonFinite,
        CommandReject::OutOfRange,
    ];

    /// A dense index 0..3.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The snake_case counter name (`rejected_<name>`).
    pub const fn name(self) -> &'static str {
        match self {
            CommandReject::CommandType => "command_type",
            CommandReject::NonFinite => "non_finite",
            CommandReject::OutOfRange => "out_of_range",
        }
    }
}

/// One consequence of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeEvent {
    /// Stage δc on channel `ch`.
    Command {
        /// The channel.
        ch: usize,
        /// δc, rad (finite).
        cmd_rad: f64,
    },
    /// A command for channel `ch` refused.
    Rejected {
        /// The channel.
        ch: usize,
        /// Why.
        class: CommandReject,
    },
    /// A command for an actuator id this node does not have: ignored.
    Unmapped {
        /// The id.
        actuator_id: u8,
    },
    /// A param.GetSet request to this node: answer it.
    ParamRequest {
        /// The requester.
        source: u8,
        /// Its transfer ID.
        transfer_id: u8,
        /// Its priority.
        priority: u8,
        /// The index (when `name_len` is 0).
        index: u16,
        /// The name, `name_len` bytes.
        name: [u8; dsdl::MAX_PARAM_NAME],
        /// Bytes of `name`.
        name_len: u8,
        /// A set (it carries a value): refused, the parameters are read-only.
        set: bool,
    },
    /// A GetNodeInfo request to this node: answer it.
    NodeInfoRequest {
        /// The requester.
        source: u8,
        /// Its transfer ID (the response repeats it).
        transfer_id: u8,
        /// Its priority (the response uses it).
        priority: u8,
    },
    /// A frame refused; its transfer is dropped.
    Malformed(Malformed),
    /// A repeated transfer, dropped.
    Duplicate,
    /// A frame of an incomplete transfer.
    Pending,
    /// Not for this node (another data type, a standard id, anonymous, a
    /// service to another node, or this node's own id as source).
    Ignored,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    ch: usize,
    travel_rad: Option<f64>,
}

/// The receive side of the node: ArrayCommand messages from any source and
/// GetNodeInfo requests to `node_id`, each reassembled per source.
#[derive(Debug, Clone)]
pub struct NodeDecoder {
    node_id: u8,
    by_id: [Option<Slot>; 256],
    commands: Reassembler,
    node_info: Reassembler,
    params: Reassembler,
}

impl NodeDecoder {
    /// A decoder for node `node_id` with these actuators.
    pub fn new(node_id: u8, actuators: &[MappedActuator], transfer_timeout_ns: u64) -> NodeDecoder {
        let mut by_id = [None; 256];
        for a in actuators {
            by_id[a.actuator_id as usize] = Some(Slot {
                ch: a.ch,
                travel_rad: a.travel_rad,
            });
        }
        NodeDecoder {
            node_id,
            by_id,
            commands: Reassembler::new(
                dsdl::ARRAY_COMMAND.crc_seed,
                dsdl::MAX_COMMANDS * dsdl::COMMAND_LEN,
                transfer_timeout_ns,
            ),
            // The request is empty; a little room so a padded one is a
            // payload error rather than a length one.
            node_info: Reassembler::new(dsdl::GET_NODE_INFO.crc_seed, 64, transfer_timeout_ns),
            params: Reassembler::new(
                dsdl::PARAM_GETSET.crc_seed,
                dsdl::MAX_PARAM_REQUEST,
                transfer_timeout_ns,
            ),
        }
    }

    /// Incomplete transfers dropped so far (both data types).
    pub fn dropped(&self) -> super::transport::DroppedTransfers {
        let all = [
            self.commands.dropped(),
            self.node_info.dropped(),
            self.params.dropped(),
        ];
        super::transport::DroppedTransfers {
            timed_out: all.iter().map(|d| d.timed_out).sum(),
            interrupted: all.iter().map(|d| d.interrupted).sum(),
        }
    }

    /// Drops incomplete transfers older than the timeout.
    pub fn expire(&mut self, now_ns: u64) {
        self.commands.expire(now_ns);
        self.node_info.expire(now_ns);
        self.params.expire(now_ns);
    }

    /// Feeds one frame (`raw_id` without flag bits); `emit` gets each
    /// consequence (an ArrayCommand gives one per command).
    pub fn on_frame(
        &mut self,
        raw_id: u32,
        extended: bool,
        fd: bool,
        data: &[u8],
        now_ns: u64,
        mut emit: impl FnMut(NodeEvent),
    ) {
        let Some(id) = CanId::parse(raw_id).filter(|id| extended && id.source != self.node_id)
        else {
            return emit(NodeEvent::Ignored);
        };
        let is_command =
            id.kind == TransferKind::Message && id.data_type_id == dsdl::ARRAY_COMMAND.id;
        let to_me = |t: &dsdl::DataType| {
            id.kind == TransferKind::Request && id.data_type_id == t.id && id.dest == self.node_id
        };
        let (is_info, is_param) = (to_me(&dsdl::GET_NODE_INFO), to_me(&dsdl::PARAM_GETSET));
        if !is_command && !is_info && !is_param {
            return emit(NodeEvent::Ignored);
        }
        if fd {
            return emit(NodeEvent::Malformed(Malformed::Length));
        }
        let r = if is_command {
            &mut self.commands
        } else if is_info {
            &mut self.node_info
        } else {
            &mut self.params
        };
        let (transfer_id, payload) = match r.on_frame(id.source, data, now_ns) {
            Reassembled::Transfer {
                transfer_id,
                payload,
            } => (transfer_id, payload),
            Reassembled::Pending => return emit(NodeEvent::Pending),
            Reassembled::Duplicate => return emit(NodeEvent::Duplicate),
            Reassembled::Malformed(m) => return emit(NodeEvent::Malformed(m)),
        };
        if is_info {
            return emit(if payload.is_empty() {
                NodeEvent::NodeInfoRequest {
                    source: id.source,
                    transfer_id,
                    priority: id.priority,
                }
            } else {
                NodeEvent::Malformed(Malformed::Payload)
            });
        }
        if is_param {
            let Some(req) = dsdl::decode_param_request(payload) else {
                return emit(NodeEvent::Malformed(Malformed::Payload));
            };
            let mut name = [0; dsdl::MAX_PARAM_NAME];
            name[..req.name.len()].copy_from_slice(req.name);
            return emit(NodeEvent::ParamRequest {
                source: id.source,
                transfer_id,
                priority: id.priority,
                index: req.index,
                name,
                name_len: req.name.len() as u8,
                set: req.value != dsdl::ParamValue::Empty,
            });
        }
        let Some(cmds) = dsdl::decode_array_command(payload) else {
            return emit(NodeEvent::Malformed(Malformed::Payload));
        };
        for c in cmds {
            let Some(slot) = self.by_id[c.actuator_id as usize] else {
                emit(NodeEvent::Unmapped {
                    actuator_id: c.actuator_id,
                });
                continue;
            };
            let ch = slot.ch;
            let v = c.value as f64;
            let verdict = if !v.is_finite() {
                Err(CommandReject::NonFinite)
            } else {
                match (c.command_type, slot.travel_rad) {
                    (command_type::POSITION, _) => Ok(v),
                    (command_type::UNITLESS, Some(t)) if v.abs() <= 1.0 => Ok(v * t),
                    (command_type::UNITLESS, Some(_)) => Err(CommandReject::OutOfRange),
                    _ => Err(CommandReject::CommandType),
                }
            };
            emit(match verdict {
                Ok(cmd_rad) => NodeEvent::Command { ch, cmd_rad },
                Err(class) => NodeEvent::Rejected { ch, class },
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dronecan::dsdl::ActuatorCommand;
    use crate::dronecan::transport::{Frame8, split_transfer};

    fn decoder() -> NodeDecoder {
        let map = [
            MappedActuator {
                ch: 0,
                name: "a".into(),
                actuator_id: 3,
                travel_rad: Some(0.2),
                moment_arm_m: None,
            },
            MappedActuator {
                ch: 1,
                name: "b".into(),
                actuator_id: 5,
                travel_rad: None,
                moment_arm_m: None,
            },
        ];
        NodeDecoder::new(42, &map, 1_000_000_000)
    }

    fn send(d: &mut NodeDecoder, src: u8, tid: u8, cmds: &[ActuatorCommand]) -> Vec<NodeEvent> {
        let mut p = [0; 60];
        let n = dsdl::encode_array_command(cmds, &mut p).unwrap();
        let id = CanId {
            priority: 16,
            kind: TransferKind::Message,
            data_type_id: 1010,
            source: src,
            dest: 0,
        };
        let mut f = [Frame8::default(); 9];
        let k = split_transfer(&p[..n], tid, dsdl::ARRAY_COMMAND.crc_seed, &mut f).unwrap();
        let mut ev = Vec::new();
        for fr in &f[..k] {
            d.on_frame(id.raw(), true, false, fr.bytes(), 0, |e| ev.push(e));
        }
        ev
    }

    fn c(actuator_id: u8, command_type: u8, value: f32) -> ActuatorCommand {
        ActuatorCommand {
            actuator_id,
            command_type,
            value,
        }
    }

    #[test]
    fn commands_map_to_channels_and_bad_ones_are_refused() {
        let mut d = decoder();
        let ev = send(
            &mut d,
            10,
            0,
            &[
                c(3, command_type::POSITION, 0.125),
                c(3, command_type::UNITLESS, -0.5),
                c(5, command_type::UNITLESS, 0.5),
                c(5, command_type::SPEED, 1.0),
                c(3, command_type::UNITLESS, 1.5),
                c(3, command_type::POSITION, f32::INFINITY),
                c(5, command_type::POSITION, f32::NAN),
                c(9, command_type::POSITION, 0.0),
            ],
        );
        let ev: Vec<_> = ev
            .into_iter()
            .filter(|e| *e != NodeEvent::Pending)
            .collect();
        use CommandReject::*;
        assert_eq!(
            ev,
            [
                NodeEvent::Command {
                    ch: 0,
                    cmd_rad: 0.125
                },
                NodeEvent::Command {
                    ch: 0,
                    cmd_rad: -0.5 * 0.2
                },
                NodeEvent::Rejected {
                    ch: 1,
                    class: CommandType
                },
                NodeEvent::Rejected {
                    ch: 1,
                    class: CommandType
                },
                NodeEvent::Rejected {
                    ch: 0,
                    class: OutOfRange
                },
                NodeEvent::Rejected {
                    ch: 0,
                    class: NonFinite
                },
                NodeEvent::Rejected {
                    ch: 1,
                    class: NonFinite
                },
                NodeEvent::Unmapped { actuator_id: 9 },
            ]
        );
    }

    #[test]
    fn other_traffic_is_ignored_and_node_info_requests_answered() {
        let mut d = decoder();
        let mut ev = Vec::new();
        // GetNodeInfo request 10 → 42, tid 7 (pydronecan's vector).
        d.on_frame(0x1e01aa8a, true, false, &[0xc7], 0, |e| ev.push(e));
        // To another node; a standard id; our own source; NodeStatus.
        d.on_frame(0x1e01ab8a, true, false, &[0xc7], 0, |e| ev.push(e));
        d.on_frame(0x100, false, false, &[0xc0], 0, |e| ev.push(e));
        d.on_frame(0x1003f22a, true, false, &[0xc0], 0, |e| ev.push(e));
        d.on_frame(0x1401550a, true, false, &[0; 8], 0, |e| ev.push(e));
        // A CAN FD ArrayCommand frame.
        d.on_frame(0x1003f20a, true, true, &[0xc1], 0, |e| ev.push(e));
        // A GetNodeInfo request with a payload.
        d.on_frame(0x1e01aa8a, true, false, &[1, 0xc8], 0, |e| ev.push(e));
        assert_eq!(
            ev,
            [
                NodeEvent::NodeInfoRequest {
                    source: 10,
                    transfer_id: 7,
                    priority: 30
                },
                NodeEvent::Ignored,
                NodeEvent::Ignored,
                NodeEvent::Ignored,
                NodeEvent::Ignored,
                NodeEvent::Malformed(Malformed::Length),
                NodeEvent::Malformed(Malformed::Payload),
            ]
        );
        // A GetSet request by name, pydronecan's frames (10 → 42, tid 4).
        let mut ev = Vec::new();
        for f in [
            "c42e000074766384",
            "5f70697463682e24",
            "74726176656c5f04",
            "72616464",
        ] {
            let b: Vec<u8> = (0..f.len() / 2)
                .map(|i| u8::from_str_radix(&f[2 * i..2 * i + 2], 16).unwrap())
                .collect();
            d.on_frame(0x1e0baa8a, true, false, &b, 0, |e| ev.push(e));
        }
        match ev.last() {
            Some(NodeEvent::ParamRequest {
                source: 10,
                transfer_id: 4,
                priority: 30,
                name,
                name_len,
                set: false,
                ..
            }) => {
                assert_eq!(&name[..*name_len as usize], b"tvc_pitch.travel_rad")
            }
            other => panic!("{other:?}"),
        }
        // A short ArrayCommand payload (not whole commands).
        let mut ev = Vec::new();
        d.on_frame(0x1003f20a, true, false, &[3, 1, 0, 0xc2], 0, |e| ev.push(e));
        assert_eq!(ev, [NodeEvent::Malformed(Malformed::Payload)]);
    }
}
