//! The DroneCAN (UAVCAN v0) transport on classic CAN: the 29-bit identifier,
//! the tail byte, the transfer CRC, splitting a transfer into frames, and
//! reassembling received frames per source with transfer-ID tracking and
//! timeouts. Pure functions and state machines: no I/O, no clock (the
//! caller passes `now_ns`), no allocation after construction, no panic on
//! any input.
//!
//! # Identifier (29 bits)
//! | bits | message | service |
//! |---|---|---|
//! | 28–24 | priority | priority |
//! | 23–8 | data type id (16 bits) | 23–16 type id (8) · 15 request-not-response · 14–8 destination |
//! | 7 | 0 | 1 |
//! | 6–0 | source node id (0: anonymous) | source node id |
//!
//! # Tail byte (the last byte of every frame)
//! bit 7 start of transfer · bit 6 end of transfer · bit 5 toggle (0 in the
//! first frame, alternating) · bits 4–0 transfer ID. A transfer of up to 7
//! payload bytes is one frame; a longer one starts with the transfer CRC
//! (CRC-16-CCITT, poly 0x1021, initial value 0xFFFF, fed first the 8 bytes
//! of the data type signature, little endian, then the payload; little
//! endian on the wire), and every frame but the last is 8 bytes long.

/// Payload bytes of one classic frame (8 minus the tail byte).
pub const FRAME_PAYLOAD: usize = 7;

/// The tail byte of a frame.
pub const fn tail_byte(start: bool, end: bool, toggle: bool, transfer_id: u8) -> u8 {
    (start as u8) << 7 | (end as u8) << 6 | (toggle as u8) << 5 | (transfer_id & 0x1F)
}

/// CRC-16-CCITT (poly 0x1021, no reflection) of `bytes`, continuing from
/// `crc`.
pub const fn crc16_add(mut crc: u16, bytes: &[u8]) -> u16 {
    let mut i = 0;
    while i < bytes.len() {
        crc ^= (bytes[i] as u16) << 8;
        let mut b = 0;
        while b < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
            b += 1;
        }
        i += 1;
    }
    crc
}

/// The transfer CRC's seed of a data type: the CRC (from 0xFFFF) of its
/// 64-bit signature, little endian.
pub const fn signature_crc(signature: u64) -> u16 {
    crc16_add(0xFFFF, &signature.to_le_bytes())
}

/// Message, service request or service response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TransferKind {
    /// A broadcast message.
    Message,
    /// A service request (to `dest`).
    Request,
    /// A service response (to `dest`).
    Response,
}

/// A decoded 29-bit DroneCAN identifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanId {
    /// 0 (highest) … 31 (lowest).
    pub priority: u8,
    /// Message or service.
    pub kind: TransferKind,
    /// The data type id (16 bits for messages, 8 for services).
    pub data_type_id: u16,
    /// The sender's node id (1–127).
    pub source: u8,
    /// Services: the destination node id (1–127); messages: 0.
    pub dest: u8,
}

impl CanId {
    /// Decodes a 29-bit identifier; `None` for an anonymous message (source
    /// 0: only node-ID allocation uses them, and this node never needs one)
    /// or a service addressed to node 0.
    pub fn parse(raw: u32) -> Option<CanId> {
        let raw = raw & 0x1FFF_FFFF;
        let priority = (raw >> 24) as u8;
        let source = (raw & 0x7F) as u8;
        if source == 0 {
            return None;
        }
        if raw & 0x80 == 0 {
            return Some(CanId {
                priority,
                kind: TransferKind::Message,
                data_type_id: (raw >> 8) as u16,
                source,
                dest: 0,
            });
        }
        let dest = ((raw >> 8) & 0x7F) as u8;
        (dest != 0).then_some(CanId {
            priority,
            kind: if raw & 0x8000 != 0 {
                TransferKind::Request
            } else {
                TransferKind::Response
            },
            data_type_id: ((raw >> 16) & 0xFF) as u16,
            source,
            dest,
        })
    }

    /// The 29-bit identifier (without SocketCAN's flag bits).
    pub fn raw(&self) -> u32 {
        let common = (self.priority as u32 & 0x1F) << 24 | (self.source as u32 & 0x7F);
        match self.kind {
            TransferKind::Message => common | (self.data_type_id as u32) << 8,
            TransferKind::Request | TransferKind::Response => {
                common
                    | (self.data_type_id as u32 & 0xFF) << 16
                    | ((self.kind == TransferKind::Request) as u32) << 15
                    | (self.dest as u32 & 0x7F) << 8
                    | 0x80
            }
        }
    }
}

/// One classic frame's data bytes (tail included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Frame8 {
    /// The bytes; `len` of them are used.
    pub data: [u8; 8],
    /// 1–8.
    pub len: u8,
}

impl Frame8 {
    /// The used bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }
}

/// Frames a transfer of `payload_len` bytes takes on classic CAN.
pub const fn frames_for(payload_len: usize) -> usize {
    if payload_len <= FRAME_PAYLOAD {
        1
    } else {
        (payload_len + 2).div_ceil(FRAME_PAYLOAD)
    }
}

/// Splits a transfer into classic frames in `out`, returning how many;
/// `None` when `out` is too short ([`frames_for`]).
pub fn split_transfer(
    payload: &[u8],
    transfer_id: u8,
    crc_seed: u16,
    out: &mut [Frame8],
) -> Option<usize> {
    let n = frames_for(payload.len());
    let out = out.get_mut(..n)?;
    if n == 1 {
        let f = &mut out[0];
        f.data[..payload.len()].copy_from_slice(payload);
        f.data[payload.len()] = tail_byte(true, true, false, transfer_id);
        f.len = payload.len() as u8 + 1;
        return Some(1);
    }
    let crc = crc16_add(crc_seed, payload).to_le_bytes();
    let mut rest = payload;
    for (i, f) in out.iter_mut().enumerate() {
        let head: &[u8] = if i == 0 { &crc } else { &[] };
        let take = (FRAME_PAYLOAD - head.len()).min(rest.len());
        f.data[..head.len()].copy_from_slice(head);
        f.data[head.len()..head.len() + take].copy_from_slice(&rest[..take]);
        rest = &rest[take..];
        let len = head.len() + take;
        f.data[len] = tail_byte(i == 0, i == n - 1, i % 2 == 1, transfer_id);
        f.len = len as u8 + 1;
    }
    Some(n)
}

/// Why a received frame was refused (counted, never applied).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum Malformed {
    /// An empty frame: no tail byte.
    #[error("no tail byte (empty frame)")]
    NoTail,
    /// A frame not of its transfer's length: a frame before the last one
    /// shorter than 8 bytes, or a CAN FD frame (this node is classic).
    #[error("wrong frame length")]
    Length,
    /// The toggle bit out of sequence (or set in a first frame).
    #[error("toggle bit out of sequence")]
    Toggle,
    /// A continuation frame with another transfer ID than its transfer's.
    #[error("transfer ID changed inside a transfer")]
    TransferId,
    /// A continuation frame with no transfer started (its start was lost,
    /// refused, or timed out).
    #[error("continuation without a start of transfer")]
    NoStart,
    /// The transfer CRC does not match.
    #[error("transfer CRC mismatch")]
    Crc,
    /// More payload than the data type can hold.
    #[error("transfer longer than its data type allows")]
    TooLong,
    /// A complete transfer whose payload does not decode as its data type.
    #[error("payload does not decode")]
    Payload,
}

impl Malformed {
    /// Every class, in the order of [`Malformed::index`].
    pub const ALL: [Malformed; 8] = [
        Malformed::NoTail,
        Malformed::Length,
        Malformed::Toggle,
        Malformed::TransferId,
        Malformed::NoStart,
        Malformed::Crc,
        Malformed::TooLong,
        Malformed::Payload,
    ];

    /// A dense index 0..8.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The snake_case counter name (`malformed_<name>`).
    pub const fn name(self) -> &'static str {
        match self {
            Malformed::NoTail => "no_tail",
            Malformed::Length => "length",
            Malformed::Toggle => "toggle",
            Malformed::TransferId => "transfer_id",
            Malformed::NoStart => "no_start",
            Malformed::Crc => "crc",
            Malformed::TooLong => "too_long",
            Malformed::Payload => "payload",
        }
    }
}

/// The verdict on one received frame.
#[derive(Debug, PartialEq, Eq)]
pub enum Reassembled<'a> {
    /// A transfer completed with this frame: its payload (CRC removed).
    Transfer {
        /// Its transfer ID.
        transfer_id: u8,
        /// The payload.
        payload: &'a [u8],
    },
    /// A frame of a transfer still incomplete.
    Pending,
    /// A repeat of the transfer last completed from this source (same
    /// transfer ID within the timeout): dropped.
    Duplicate,
    /// Refused; the transfer it belonged to, if any, is dropped.
    Malformed(Malformed),
}

#[derive(Debug, Clone)]
struct Slot {
    active: bool,
    transfer_id: u8,
    next_toggle: bool,
    started_ns: u64,
    crc: u16,
    len: usize,
    buf: Box<[u8]>,
    /// The transfer ID and time of the last completed transfer.
    done: Option<(u8, u64)>,
}

/// Incomplete transfers dropped, besides the malformed frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DroppedTransfers {
    /// Incomplete for longer than the transfer timeout.
    pub timed_out: u64,
    /// Interrupted by a new start of transfer from the same source.
    pub interrupted: u64,
}

/// Reassembles the transfers of one data type and kind, one slot per source
/// node id (so transfers from different sources never mix).
///
/// Rules, per source: a start frame with toggle 0 begins a transfer (one
/// incomplete from the same source is dropped and counted as
/// [`DroppedTransfers::interrupted`]), unless it repeats the transfer ID of
/// the transfer completed last within `timeout_ns` ([`Reassembled::Duplicate`]);
/// each continuation must carry the same transfer ID and the alternate
/// toggle, and every frame but the last must be 8 bytes; the last one
/// checks the CRC. An incomplete transfer older than `timeout_ns` is
/// dropped ([`DroppedTransfers::timed_out`]) when the source's next frame
/// arrives or at [`Reassembler::expire`]. A refused frame drops its
/// transfer: nothing of it is ever delivered.
#[derive(Debug, Clone)]
pub struct Reassembler {
    crc_seed: u16,
    max_payload: usize,
    timeout_ns: u64,
    slots: Vec<Slot>,
    dropped: DroppedTransfers,
}

impl Reassembler {
    /// A reassembler for a data type with CRC seed `crc_seed`
    /// ([`signature_crc`]) and at most `max_payload` bytes.
    pub fn new(crc_seed: u16, max_payload: usize, timeout_ns: u64) -> Reassembler {
        let slot = Slot {
            active: false,
            transfer_id: 0,
            next_toggle: false,
            started_ns: 0,
            crc: 0,
            len: 0,
            buf: vec![0; max_payload].into_boxed_slice(),
            done: None,
        };
        Reassembler {
            crc_seed,
            max_payload,
            timeout_ns,
            slots: vec![slot; 128],
            dropped: DroppedTransfers::default(),
        }
    }

    /// The incomplete transfers dropped so far.
    pub fn dropped(&self) -> DroppedTransfers {
        self.dropped
    }

    /// Drops the incomplete transfers older than the timeout.
    pub fn expire(&mut self, now_ns: u64) {
        for s in &mut self.slots {
            if s.active && now_ns.saturating_sub(s.started_ns) > self.timeout_ns {
                s.active = false;
                self.dropped.timed_out += 1;
            }
        }
    }

    /// The verdict on one classic frame (`data`, tail included) from node
    /// `source` (1–127; others are taken modulo 128).
    pub fn on_frame<'a>(&'a mut self, source: u8, data: &'a [u8], now_ns: u64) -> Reassembled<'a> {
        let timeout = self.timeout_ns;
        let s = &mut self.slots[(source & 0x7F) as usize];
        let Some((&tail, body)) = data.split_last() else {
            return Reassembled::Malformed(Malformed::NoTail);
        };
        if data.len() > 8 {
            s.active = false;
            return Reassembled::Malformed(Malformed::Length);
        }
        let (start, end, toggle, tid) = (
            tail & 0x80 != 0,
            tail & 0x40 != 0,
            tail & 0x20 != 0,
            tail & 0x1F,
        );
        if s.active && now_ns.saturating_sub(s.started_ns) > timeout {
            s.active = false;
            self.dropped.timed_out += 1;
        }
        if start {
            if let Some((last, at)) = s.done
                && last == tid
                && now_ns.saturating_sub(at) <= timeout
                && !s.active
            {
                return Reassembled::Duplicate;
            }
            if s.active {
                s.active = false;
                self.dropped.interrupted += 1;
            }
            if toggle {
                return Reassembled::Malformed(Malformed::Toggle);
            }
            if end {
                if body.len() > self.max_payload {
                    return Reassembled::Malformed(Malformed::TooLong);
                }
                s.done = Some((tid, now_ns));
                return Reassembled::Transfer {
                    transfer_id: tid,
                    payload: body,
                };
            }
            if data.len() != 8 {
                return Reassembled::Malformed(Malformed::Length);
            }
            s.crc = u16::from_le_bytes([body[0], body[1]]);
            let part = &body[2..];
            if part.len() > self.max_payload {
                return Reassembled::Malformed(Malformed::TooLong);
            }
            s.buf[..part.len()].copy_from_slice(part);
            s.len = part.len();
            s.active = true;
            s.transfer_id = tid;
            s.next_toggle = true;
            s.started_ns = now_ns;
            return Reassembled::Pending;
        }
        if !s.active {
            return Reassembled::Malformed(Malformed::NoStart);
        }
        let refuse = if tid != s.transfer_id {
            Some(Malformed::TransferId)
        } else if toggle != s.next_toggle {
            Some(Malformed::Toggle)
        } else if !end && data.len() != 8 {
            Some(Malformed::Length)
        } else if s.len + body.len() > self.max_payload {
            Some(Malformed::TooLong)
        } else {
            None
        };
        if let Some(m) = refuse {
            s.active = false;
            return Reassembled::Malformed(m);
        }
        s.buf[s.len..s.len + body.len()].copy_from_slice(body);
        s.len += body.len();
        s.next_toggle = !toggle;
        if !end {
            return Reassembled::Pending;
        }
        s.active = false;
        if crc16_add(self.crc_seed, &s.buf[..s.len]) != s.crc {
            return Reassembled::Malformed(Malformed::Crc);
        }
        s.done = Some((tid, now_ns));
        Reassembled::Transfer {
            transfer_id: tid,
            payload: &s.buf[..s.len],
        }
    }
}
