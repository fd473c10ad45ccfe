//! The DroneCAN data types the node speaks, encoded and decoded by
//! hand from their DSDL definitions (`dronecan/DSDL`, as pydronecan ships
//! them). DSDL v0 packs fields in order, most significant bit first;
//! multi-byte integers and float16 are little endian; a dynamic array as
//! the last field has no length prefix (tail-array optimisation).

use super::transport::signature_crc;
use half::f16;

/// A DroneCAN data type: its default id, signature and CRC seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DataType {
    /// The full name.
    pub name: &'static str,
    /// The default data type id.
    pub id: u16,
    /// The 64-bit data type signature.
    pub signature: u64,
    /// The transfer CRC's seed ([`signature_crc`] of the signature).
    pub crc_seed: u16,
}

const fn data_type(name: &'static str, id: u16, signature: u64) -> DataType {
    DataType {
        name,
        id,
        signature,
        crc_seed: signature_crc(signature),
    }
}

/// `uavcan.protocol.NodeStatus` (message 341).
pub const NODE_STATUS: DataType =
    data_type("uavcan.protocol.NodeStatus", 341, 0x0F08_68D0_C1A7_C6F1);
/// `uavcan.protocol.GetNodeInfo` (service 1).
pub const GET_NODE_INFO: DataType =
    data_type("uavcan.protocol.GetNodeInfo", 1, 0xEE46_8A81_21C4_6A9E);
/// `uavcan.equipment.actuator.ArrayCommand` (message 1010).
pub const ARRAY_COMMAND: DataType = data_type(
    "uavcan.equipment.actuator.ArrayCommand",
    1010,
    0xD8A7_4862_38EC_3AF3,
);
/// `uavcan.equipment.actuator.Status` (message 1011).
pub const ACTUATOR_STATUS: DataType = data_type(
    "uavcan.equipment.actuator.Status",
    1011,
    0x5E9B_BA44_FAF1_EA04,
);

/// Bytes of one `actuator.Command` in an ArrayCommand.
pub const COMMAND_LEN: usize = 4;
/// Commands an ArrayCommand holds at most (`Command[<=15]`).
pub const MAX_COMMANDS: usize = 15;
/// Bytes of a NodeStatus.
pub const NODE_STATUS_LEN: usize = 7;
/// Bytes of an actuator.Status.
pub const STATUS_LEN: usize = 8;
/// Bytes of a GetNodeInfo response without the name.
pub const NODE_INFO_FIXED_LEN: usize = NODE_STATUS_LEN + 15 + 2 + 16 + 1;
/// The longest node name (`uint8[<=80] name`).
pub const MAX_NAME_LEN: usize = 80;
/// `power_rating_pct` when unknown.
pub const POWER_RATING_UNKNOWN: u8 = 127;

/// `actuator.Command.command_type`.
pub mod command_type {
    /// −1 … 1.
    pub const UNITLESS: u8 = 0;
    /// m or rad.
    pub const POSITION: u8 = 1;
    /// N or N·m.
    pub const FORCE: u8 = 2;
    /// m/s or rad/s.
    pub const SPEED: u8 = 3;
    /// PWM µs.
    pub const PWM: u8 = 4;
}

/// One command of an ArrayCommand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorCommand {
    /// The actuator id.
    pub actuator_id: u8,
    /// [`command_type`].
    pub command_type: u8,
    /// The value (from float16: NaN and ±inf are possible).
    pub value: f32,
}

/// The commands of an ArrayCommand payload; `None` when its length is not a
/// whole number of commands (at most [`MAX_COMMANDS`]).
pub fn decode_array_command(payload: &[u8]) -> Option<impl Iterator<Item = ActuatorCommand> + '_> {
    (payload.len().is_multiple_of(COMMAND_LEN) && payload.len() <= MAX_COMMANDS * COMMAND_LEN).then(
        || {
            payload.chunks_exact(COMMAND_LEN).map(|c| ActuatorCommand {
                actuator_id: c[0],
                command_type: c[1],
                value: f16::from_le_bytes([c[2], c[3]]).to_f32(),
            })
        },
    )
}

/// An ArrayCommand payload of `cmds` (tests and peers); `None` above 15.
pub fn encode_array_command(cmds: &[ActuatorCommand], out: &mut [u8; 60]) -> Option<usize> {
    if cmds.len() > MAX_COMMANDS {
        return None;
    }
    for (c, o) in cmds.iter().zip(out.chunks_exact_mut(COMMAND_LEN)) {
        o[0] = c.actuator_id;
        o[1] = c.command_type;
        o[2..4].copy_from_slice(&f16::from_f32(c.value).to_le_bytes());
    }
    Some(cmds.len() * COMMAND_LEN)
}

/// `NodeStatus.health`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NodeHealth {
    /// Functioning properly.
    Ok = 0,
    /// A minor failure (here: rejected input, overruns).
    Warning = 1,
    /// A major failure (here: an injected actuator failure).
    Error = 2,
    /// A fatal malfunction.
    Critical = 3,
}

/// `NodeStatus.mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NodeMode {
    /// Normal operation.
    Operational = 0,
    /// Starting up.
    Initialization = 1,
    /// Maintenance.
    Maintenance = 2,
    /// Software update.
    SoftwareUpdate = 3,
    /// Going offline.
    Offline = 7,
}

/// A `uavcan.protocol.NodeStatus`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeStatus {
    /// Seconds since the node started.
    pub uptime_sec: u32,
    /// Health.
    pub health: NodeHealth,
    /// Mode.
    pub mode: NodeMode,
    /// Sub-mode (3 bits).
    pub sub_mode: u8,
    /// Vendor-specific status code.
    pub vendor_specific_status_code: u16,
}

impl NodeStatus {
    /// Its 7 payload bytes.
    pub fn encode(&self) -> [u8; NODE_STATUS_LEN] {
        let mut b = [0; NODE_STATUS_LEN];
        b[..4].copy_from_slice(&self.uptime_sec.to_le_bytes());
        b[4] = (self.health as u8) << 6 | (self.mode as u8 & 7) << 3 | (self.sub_mode & 7);
        b[5..].copy_from_slice(&self.vendor_specific_status_code.to_le_bytes());
        b
    }
}

/// A `uavcan.equipment.actuator.Status`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorStatus {
    /// The actuator id.
    pub actuator_id: u8,
    /// m or rad.
    pub position: f32,
    /// N or N·m.
    pub force: f32,
    /// m/s or rad/s.
    pub speed: f32,
    /// 0–100, or [`POWER_RATING_UNKNOWN`].
    pub power_rating_pct: u8,
}

/// float16 with DSDL's default (saturated) cast: a finite value beyond the
/// float16 range is clamped to ±65504; NaN and ±inf stay.
pub fn f16_saturated(v: f32) -> f16 {
    if v.is_finite() {
        f16::from_f32(v.clamp(f16::MIN.to_f32(), f16::MAX.to_f32()))
    } else {
        f16::from_f32(v)
    }
}

impl ActuatorStatus {
    /// Its 8 payload bytes.
    pub fn encode(&self) -> [u8; STATUS_LEN] {
        let mut b = [0; STATUS_LEN];
        b[0] = self.actuator_id;
        for (i, v) in [self.position, self.force, self.speed]
            .into_iter()
            .enumerate()
        {
            b[1 + 2 * i..3 + 2 * i].copy_from_slice(&f16_saturated(v).to_le_bytes());
        }
        b[7] = self.power_rating_pct & 0x7F;
        b
    }

    /// Decodes 8 payload bytes.
    pub fn decode(b: &[u8]) -> Option<ActuatorStatus> {
        let b: &[u8; STATUS_LEN] = b.try_into().ok()?;
        let f = |i: usize| f16::from_le_bytes([b[i], b[i + 1]]).to_f32();
        Some(ActuatorStatus {
            actuator_id: b[0],
            position: f(1),
            force: f(3),
            speed: f(5),
            power_rating_pct: b[7] & 0x7F,
        })
    }
}

/// What a GetNodeInfo response says besides the status.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// Software version, major.minor.
    pub software_version: (u8, u8),
    /// Hardware version, major.minor.
    pub hardware_version: (u8, u8),
    /// The 128-bit unique id.
    pub unique_id: [u8; 16],
    /// The node name (at most [`MAX_NAME_LEN`] bytes; longer is cut).
    pub name: String,
}

impl NodeInfo {
    /// The response payload with `status` into `out`, returning its length
    /// (at most [`NODE_INFO_FIXED_LEN`] + [`MAX_NAME_LEN`]).
    pub fn encode(
        &self,
        status: &NodeStatus,
        out: &mut [u8; NODE_INFO_FIXED_LEN + MAX_NAME_LEN],
    ) -> usize {
        out[..NODE_STATUS_LEN].copy_from_slice(&status.encode());
        let sw = NODE_STATUS_LEN;
        // major, minor, optional_field_flags 0, vcs_commit, image_crc.
        out[sw..sw + 15].fill(0);
        out[sw] = self.software_version.0;
        out[sw + 1] = self.software_version.1;
        let hw = sw + 15;
        out[hw] = self.hardware_version.0;
        out[hw + 1] = self.hardware_version.1;
        out[hw + 2..hw + 18].copy_from_slice(&self.unique_id);
        // certificate_of_authenticity: uint8[<=255], empty (8-bit length).
        out[hw + 18] = 0;
        let name = &self.name.as_bytes()[..self.name.len().min(MAX_NAME_LEN)];
        out[NODE_INFO_FIXED_LEN..NODE_INFO_FIXED_LEN + name.len()].copy_from_slice(name);
        NODE_INFO_FIXED_LEN + name.len()
    }
}

/// A 128-bit unique id from `text` (FNV-1a, 128-bit): the same rig name
/// gives the same id on every run and host.
pub fn unique_id_of(text: &str) -> [u8; 16] {
    const OFFSET: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
    const PRIME: u128 = 0x0000_0000_0100_0000_0000_0000_0000_013B;
    let mut h = OFFSET;
    for b in text.bytes() {
        h ^= b as u128;
        h = h.wrapping_mul(PRIME);
    }
    h.to_be_bytes()
}

/// `uavcan.protocol.param.GetSet` (service 11).
pub const PARAM_GETSET: DataType =
    data_type("uavcan.protocol.param.GetSet", 11, 0xA7B6_22F9_39D1_A4D5);
/// The longest parameter name (`uint8[<=92] name`).
pub const MAX_PARAM_NAME: usize = 92;
/// The longest GetSet request: index and tag, a string value, a name.
pub const MAX_PARAM_REQUEST: usize = 2 + 1 + 128 + MAX_PARAM_NAME;
/// The longest GetSet response this node sends (no string values).
pub const MAX_PARAM_RESPONSE: usize = 4 * 9 + MAX_PARAM_NAME;

/// A `uavcan.protocol.param.Value` (or, for min/max, a `NumericValue`:
/// Empty, Integer or Real only). Strings are read (a set request may carry
/// one) but this node has no string parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// No value (a get, or an undefined default/limit).
    Empty,
    /// `integer_value`.
    Integer(i64),
    /// `real_value`.
    Real(f32),
    /// `boolean_value`.
    Bool(bool),
    /// `string_value` (its bytes are not kept).
    Str,
}

impl ParamValue {
    fn tag(self) -> u8 {
        match self {
            ParamValue::Empty => 0,
            ParamValue::Integer(_) => 1,
            ParamValue::Real(_) => 2,
            ParamValue::Bool(_) => 3,
            ParamValue::Str => 4,
        }
    }

    /// Appends the union's payload (after its tag) to `out` at `at`.
    fn put(self, out: &mut [u8], at: &mut usize) {
        let mut w = |b: &[u8]| {
            out[*at..*at + b.len()].copy_from_slice(b);
            *at += b.len();
        };
        match self {
            ParamValue::Empty => {}
            ParamValue::Integer(v) => w(&v.to_le_bytes()),
            ParamValue::Real(v) => w(&v.to_le_bytes()),
            ParamValue::Bool(v) => w(&[v as u8]),
            // An empty string (this node never sends one).
            ParamValue::Str => w(&[0]),
        }
    }
}

/// A decoded GetSet request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamRequest<'a> {
    /// The parameter index (used when `name` is empty).
    pub index: u16,
    /// The value to set; [`ParamValue::Empty`] for a get.
    pub value: ParamValue,
    /// The parameter name (empty: by index).
    pub name: &'a [u8],
}

/// Decodes a GetSet request payload; `None` when it is malformed (a tag
/// beyond the union, a value cut short, a name longer than 92 bytes).
pub fn decode_param_request(p: &[u8]) -> Option<ParamRequest<'_>> {
    let (&b0, rest) = p.split_first()?;
    let (&b1, mut rest) = rest.split_first()?;
    // uint13 index: the low 8 bits, then the high 5 bits left-aligned,
    // followed by the union's 3-bit tag (DSDL v0 bit order).
    let index = b0 as u16 | ((b1 >> 3) as u16) << 8;
    let mut take = |n: usize| -> Option<&[u8]> {
        let (a, b) = (rest.get(..n)?, rest.get(n..)?);
        rest = b;
        Some(a)
    };
    let value = match b1 & 7 {
        0 => ParamValue::Empty,
        1 => ParamValue::Integer(i64::from_le_bytes(take(8)?.try_into().ok()?)),
        2 => ParamValue::Real(f32::from_le_bytes(take(4)?.try_into().ok()?)),
        3 => ParamValue::Bool(take(1)?[0] != 0),
        4 => {
            let n = take(1)?[0] as usize;
            if n > 128 {
                return None;
            }
            take(n)?;
            ParamValue::Str
        }
        _ => return None,
    };
    (rest.len() <= MAX_PARAM_NAME).then_some(ParamRequest {
        index,
        value,
        name: rest,
    })
}

/// One parameter as a GetSet response describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamInfo {
    /// The name (at most 92 bytes; longer is cut).
    pub name: String,
    /// The value (and its default: this node's parameters are read-only).
    pub value: ParamValue,
    /// The largest value ([`ParamValue::Empty`], `Integer` or `Real`).
    pub max: ParamValue,
    /// The smallest value.
    pub min: ParamValue,
}

/// The response payload for `p` into `out` (`None`: the empty response
/// that says "no such parameter"), returning its length.
pub fn encode_param_response(p: Option<&ParamInfo>, out: &mut [u8; MAX_PARAM_RESPONSE]) -> usize {
    let mut at = 0;
    let (value, max, min, name) = match p {
        Some(p) => (p.value, p.max, p.min, p.name.as_bytes()),
        None => (
            ParamValue::Empty,
            ParamValue::Empty,
            ParamValue::Empty,
            &[][..],
        ),
    };
    let numeric = |v: ParamValue| match v {
        ParamValue::Integer(_) | ParamValue::Real(_) => v,
        _ => ParamValue::Empty,
    };
    // void5 + 3-bit tag, value; void5 + tag, default; void6 + 2-bit tag,
    // max; void6 + tag, min; the name (tail array, no length).
    for v in [value, value, numeric(max), numeric(min)] {
        out[at] = v.tag();
        at += 1;
        v.put(out, &mut at);
    }
    let name = &name[..name.len().min(MAX_PARAM_NAME)];
    out[at..at + name.len()].copy_from_slice(name);
    at + name.len()
}
