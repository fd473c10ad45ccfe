//! CDR payloads with their encapsulation header, as MCAP's `cdr` message
//! encoding and rosbag2 store them.
//!
//! A payload is a 4-byte encapsulation header, a big-endian `u16`
//! representation identifier (`0x0001` CDR_LE, `0x0000` CDR_BE) and a `u16` of
//! options, followed by the plain (XCDR1) CDR body. Alignment in the body is
//! counted from the end of the header (OMG DDS-XTypes 1.3 §7.4.3.4 and
//! §10.2.2; the `mcap_ros2` and `rosbags` encoders do the same).
//! `cdr-encoding` counts from the first byte it writes, so writing the header
//! first and the body after it gives exactly that.

use byteorder::{BigEndian, LittleEndian};

use crate::msgs::RosMessage;

/// The encapsulation header of a little-endian plain CDR payload (`CDR_LE`,
/// options 0): what [`encode_cdr_le`] writes.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The encapsulation header of a big-endian plain CDR payload (`CDR_BE`,
/// options 0): [`decode_cdr`] reads such payloads too.
pub const CDR_BE_HEADER: [u8; 4] = [0x00, 0x00, 0x00, 0x00];

/// Why [`encode_cdr_le`] failed.
#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    /// The CDR serializer refused the value. With this crate's types this
    /// does not happen; it is kept so that encoding never panics.
    #[error("cdr encoding of {ros_type} failed: {source}")]
    Cdr {
        /// The ROS type being encoded.
        ros_type: &'static str,
        /// What the serializer reported.
        source: cdr_encoding::Error,
    },
}

/// Why [`decode_cdr`] failed.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The payload is shorter than the 4-byte encapsulation header.
    #[error(
        "cdr payload for {ros_type} is {len} bytes, shorter than the 4-byte encapsulation header"
    )]
    Truncated {
        /// The ROS type being decoded.
        ros_type: &'static str,
        /// The payload length in bytes.
        len: usize,
    },
    /// The representation identifier is not plain CDR (e.g. XCDR2 or a
    /// parameter list).
    #[error(
        "cdr payload for {ros_type} has representation identifier {id:#06x}, expected 0x0001 (CDR_LE) or 0x0000 (CDR_BE)"
    )]
    UnsupportedEncapsulation {
        /// The ROS type being decoded.
        ros_type: &'static str,
        /// The big-endian `u16` found in bytes 0..2.
        id: u16,
    },
    /// The body does not decode as this type (too short, bad UTF-8, bad
    /// boolean, ...).
    #[error("cdr body does not decode as {ros_type}: {source}")]
    Cdr {
        /// The ROS type being decoded.
        ros_type: &'static str,
        /// What the deserializer reported.
        source: cdr_encoding::Error,
    },
    /// More bytes follow the message than the at most 3 bytes of padding a
    /// writer may add to reach a 4-byte boundary.
    #[error(
        "cdr payload for {ros_type} has {count} bytes after the message (at most 3 bytes of padding allowed)"
    )]
    TrailingBytes {
        /// The ROS type being decoded.
        ros_type: &'static str,
        /// How many bytes are left over.
        count: usize,
    },
}

/// Encodes `msg` as `CDR_LE` payload into `buf`: first clears `buf`, then
/// writes [`CDR_LE_HEADER`] and the little-endian CDR body. These are the
/// bytes of an MCAP message on a channel with message encoding `cdr`, and
/// the serialized payload a ROS 2 DDS writer sends.
///
/// The buffer is reused: once it has grown to the largest message, encoding
/// allocates nothing. Strings and sequences longer than `u32::MAX` are beyond
/// what CDR can express and are not checked for.
///
/// # Errors
/// [`EncodeError::Cdr`] if the serializer refuses the value (not seen with
/// this crate's types); `buf` then holds a partial payload.
pub fn encode_cdr_le<T: RosMessage>(msg: &T, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
    buf.clear();
    buf.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut *buf, msg).map_err(|source| {
        EncodeError::Cdr {
            ros_type: T::ROS_TYPE,
            source,
        }
    })
}

/// Decodes a CDR payload (encapsulation header and body, `CDR_LE` or
/// `CDR_BE`) as a `T`, e.g. an MCAP message for replay or a test's check.
///
/// Up to 3 bytes after the message are accepted as padding: DDS writers may
/// pad the payload to a multiple of 4 and note the count in the options
/// (DDS-XTypes 1.3 §7.6.3.1.2); the options are otherwise ignored.
///
/// # Errors
/// [`DecodeError`] names the type and what is wrong: a payload shorter than
/// the header, a representation other than plain CDR, a body that does not
/// decode, or more than 3 bytes left over.
pub fn decode_cdr<T: RosMessage>(payload: &[u8]) -> Result<T, DecodeError> {
    let ros_type = T::ROS_TYPE;
    if payload.len() < 4 {
        return Err(DecodeError::Truncated {
            ros_type,
            len: payload.len(),
        });
    }
    let body = &payload[4..];
    let decoded = match [payload[0], payload[1]] {
        [0x00, 0x01] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0x00, 0x00] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        [a, b] => {
            return Err(DecodeError::UnsupportedEncapsulation {
                ros_type,
                id: u16::from_be_bytes([a, b]),
            });
        }
    };
    let (msg, used) = decoded.map_err(|source| DecodeError::Cdr { ros_type, source })?;
    let count = body.len().saturating_sub(used);
    if count > 3 {
        return Err(DecodeError::TrailingBytes { ros_type, count });
    }
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin_interfaces::Time;
    use crate::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
    use crate::sensor_msgs::JointState;
    use crate::std_msgs::{Float64MultiArray, Header, MultiArrayLayout};

    fn joint_state() -> JointState {
        JointState {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "a".into(),
            },
            name: vec!["j".into()],
            position: vec![0.5],
            velocity: vec![],
            effort: vec![-1.0],
        }
    }

    #[test]
    fn f64_alignment_is_counted_from_the_end_of_the_header() {
        // Body: u32 count 0 (dim) at 0, u32 data_offset at 4, u32 count 1
        // (data) at 8; the f64 would start at body offset 12 and is padded to
        // 16. Counted from the payload start it would sit at 16, already
        // 8-aligned, with no padding: the two rules give different bytes.
        let m = Float64MultiArray {
            layout: MultiArrayLayout::default(),
            data: vec![1.0],
        };
        let mut buf = Vec::new();
        encode_cdr_le(&m, &mut buf).unwrap();
        let mut want = CDR_LE_HEADER.to_vec();
        want.extend_from_slice(&0u32.to_le_bytes()); // dim: empty
        want.extend_from_slice(&0u32.to_le_bytes()); // data_offset
        want.extend_from_slice(&1u32.to_le_bytes()); // data: 1 element
        want.extend_from_slice(&[0; 4]); // pad body offset 12 → 16
        want.extend_from_slice(&1.0f64.to_le_bytes());
        assert_eq!(buf, want);
    }

    #[test]
    fn encode_clears_and_reuses_the_buffer() {
        let mut buf = vec![0xAA; 3];
        encode_cdr_le(&joint_state(), &mut buf).unwrap();
        let first = buf.clone();
        let cap = buf.capacity();
        let ptr = buf.as_ptr();
        encode_cdr_le(&joint_state(), &mut buf).unwrap();
        assert_eq!(buf, first);
        assert_eq!(buf[..4], CDR_LE_HEADER);
        assert_eq!(
            (buf.capacity(), buf.as_ptr()),
            (cap, ptr),
            "no reallocation"
        );
    }

    #[test]
    fn decode_reads_big_endian_payloads() {
        let mut be = CDR_BE_HEADER.to_vec();
        be.extend(cdr_encoding::to_vec::<_, BigEndian>(&joint_state()).unwrap());
        assert_eq!(decode_cdr::<JointState>(&be).unwrap(), joint_state());
    }

    #[test]
    fn decode_accepts_up_to_three_padding_bytes_and_no_more() {
        let mut buf = Vec::new();
        encode_cdr_le(&joint_state(), &mut buf).unwrap();
        for pad in 0..=3 {
            let mut p = buf.clone();
            p.extend(std::iter::repeat_n(0, pad));
            assert_eq!(
                decode_cdr::<JointState>(&p).unwrap(),
                joint_state(),
                "pad {pad}"
            );
        }
        buf.extend([0; 4]);
        let e = decode_cdr::<JointState>(&buf).unwrap_err();
        assert!(
            matches!(e, DecodeError::TrailingBytes { count: 4, .. }),
            "{e}"
        );
    }

    #[test]
    fn decode_rejects_short_truncated_and_foreign_payloads_with_typed_errors() {
        let e = decode_cdr::<JointState>(&[0, 1]).unwrap_err();
        assert!(matches!(e, DecodeError::Truncated { len: 2, .. }), "{e}");
        assert_eq!(
            e.to_string(),
            "cdr payload for sensor_msgs/msg/JointState is 2 bytes, shorter than the 4-byte encapsulation header"
        );

        let mut buf = Vec::new();
        encode_cdr_le(&joint_state(), &mut buf).unwrap();
        let e = decode_cdr::<JointState>(&buf[..buf.len() - 5]).unwrap_err();
        assert!(matches!(e, DecodeError::Cdr { .. }), "{e}");

        // XCDR2 little endian (0x0007) is not plain CDR.
        buf[1] = 0x07;
        let e = decode_cdr::<JointState>(&buf).unwrap_err();
        assert!(
            matches!(e, DecodeError::UnsupportedEncapsulation { id: 0x0007, .. }),
            "{e}"
        );
    }

    #[test]
    fn non_finite_floats_and_non_ascii_text_round_trip_bit_exactly() {
        let mut js = joint_state();
        js.name = vec!["δ_left".into(), String::new()];
        js.position = vec![f64::NAN, f64::INFINITY];
        js.velocity = vec![-0.0, f64::MIN_POSITIVE];
        let mut buf = Vec::new();
        encode_cdr_le(&js, &mut buf).unwrap();
        let back: JointState = decode_cdr(&buf).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back.position), bits(&js.position));
        assert_eq!(bits(&back.velocity), bits(&js.velocity));
        assert_eq!(back.name, js.name);
    }

    #[test]
    fn diagnostic_level_is_one_octet_on_the_wire() {
        let d = DiagnosticArray {
            header: Header::default(),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::STALE,
                name: "n".into(),
                message: String::new(),
                hardware_id: String::new(),
                values: vec![KeyValue {
                    key: "k".into(),
                    value: "v".into(),
                }],
            }],
        };
        let mut buf = Vec::new();
        encode_cdr_le(&d, &mut buf).unwrap();
        // header: sec, nanosec, frame_id "" (len 1 + NUL) = 4+4+4+1 → 13,
        // then 3 bytes padding → 16, status count → 20, level at body 20.
        assert_eq!(buf[4 + 20], 3);
        assert_eq!(
            &buf[4 + 21..4 + 24],
            &[0, 0, 0],
            "padding before name's length"
        );
        assert_eq!(decode_cdr::<DiagnosticArray>(&buf).unwrap(), d);
    }
}
