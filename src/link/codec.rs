//! Framing: one UDP datagram in, the MAVLink frames it holds out; messages in, MAVLink 2 frames
//! out. Uses the `mavlink` crate's reader and writer (common dialect) one datagram at a time, so
//! a truncated or hostile datagram can never hold back the next one.
//!
//! Owns no state but the outgoing sequence number; never sees sockets or the vehicle.

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader, MavlinkVersion, Message};

/// COMMAND_LONG message id.
pub const MSG_COMMAND_LONG: u32 = 76;
/// COMMAND_INT message id.
pub const MSG_COMMAND_INT: u32 = 75;
/// COMMAND_ACK message id.
pub const MSG_COMMAND_ACK: u32 = 77;
/// CRC_EXTRA of COMMAND_ACK (common.xml).
const COMMAND_ACK_CRC_EXTRA: u8 = 143;
/// At most this many frames are taken from one datagram (a UDP datagram holds at most ~230
/// minimal frames; this bounds the work per datagram).
pub const MAX_FRAMES_PER_DATAGRAM: usize = 64;

/// A command's fields read straight from a COMMAND_LONG / COMMAND_INT payload, so a command id
/// (or frame) the dialect does not know is still answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawCommand {
    /// MAV_CMD id.
    pub command: u16,
    /// Params 1..7 (COMMAND_INT: 1..4, then 5 and 6 unused (NaN), 7 = z).
    pub params: [f32; 7],
    /// COMMAND_INT x (lat 1e7), 0 for COMMAND_LONG.
    pub x: i32,
    /// COMMAND_INT y (lon 1e7), 0 for COMMAND_LONG.
    pub y: i32,
    /// COMMAND_INT frame, 0 for COMMAND_LONG.
    pub frame: u8,
    /// Came as COMMAND_INT.
    pub is_int: bool,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
    /// COMMAND_LONG confirmation (resend counter).
    pub confirmation: u8,
}

impl RawCommand {
    /// Read COMMAND_LONG (`is_int = false`) or COMMAND_INT from a (possibly truncated) payload.
    pub fn from_payload(payload: &[u8], is_int: bool) -> Self {
        let mut b = [0u8; 40];
        let n = payload.len().min(b.len());
        b[..n].copy_from_slice(&payload[..n]);
        let f = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let i = |o: usize| i32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let command = u16::from_le_bytes([b[28], b[29]]);
        if is_int {
            RawCommand {
                command,
                params: [f(0), f(4), f(8), f(12), f32::NAN, f32::NAN, f(24)],
                x: i(16),
                y: i(20),
                frame: b[32],
                is_int,
                target_system: b[30],
                target_component: b[31],
                confirmation: 0,
            }
        } else {
            RawCommand {
                command,
                params: [f(0), f(4), f(8), f(12), f(16), f(20), f(24)],
                x: 0,
                y: 0,
                frame: 0,
                is_int,
                target_system: b[30],
                target_component: b[31],
                confirmation: b[32],
            }
        }
    }
}

/// What one frame held.
#[derive(Debug, Clone, PartialEq)]
pub enum Body {
    /// A command (COMMAND_LONG or COMMAND_INT), decoded by us from the raw payload when the
    /// dialect refused it (unknown MAV_CMD or frame).
    Command(RawCommand),
    /// Any other message the dialect decoded.
    Message(Box<MavMessage>),
    /// A CRC-valid frame the dialect could not decode (e.g. an undefined enum value).
    Undecodable {
        /// Message id.
        msg_id: u32,
    },
}

/// One frame of a datagram.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// Wire version.
    pub version: MavlinkVersion,
    /// Content.
    pub body: Body,
    /// The frame's bytes as received (for the tlog).
    pub raw: Vec<u8>,
}

/// Every CRC-valid frame in `datagram`, in order (v1 and v2, signed frames accepted without
/// verifying the signature, unknown incompatibility flags refused by the reader). Garbage, bad
/// CRCs and truncated tails are skipped; a sender with a 32-bit system id above 255 is dropped.
/// Never panics; the work is bounded by the datagram's length.
pub fn decode_datagram(datagram: &[u8], mut each: impl FnMut(Frame)) {
    let mut reader = MavlinkReader::with_capacity(0, datagram);
    for _ in 0..MAX_FRAMES_PER_DATAGRAM {
        let Ok(raw) = reader.read_any_raw_message::<MavMessage>() else {
            break;
        };
        let Ok(system_id) = u8::try_from(raw.system_id()) else {
            continue;
        };
        let msg_id = raw.message_id();
        let version = raw.version();
        let body = match MavMessage::parse(version, msg_id, raw.payload()) {
            Ok(MavMessage::COMMAND_LONG(_)) | Err(_) if msg_id == MSG_COMMAND_LONG => {
                Body::Command(RawCommand::from_payload(raw.payload(), false))
            }
            Ok(MavMessage::COMMAND_INT(_)) | Err(_) if msg_id == MSG_COMMAND_INT => {
                Body::Command(RawCommand::from_payload(raw.payload(), true))
            }
            Ok(m) => Body::Message(Box::new(m)),
            Err(_) => Body::Undecodable { msg_id },
        };
        let bytes = match &raw {
            MAVLinkMessageRaw::V1(r) => r.raw_bytes().to_vec(),
            MAVLinkMessageRaw::V2(r) => r.raw_bytes().to_vec(),
        };
        each(Frame {
            system_id,
            component_id: raw.component_id(),
            version,
            body,
            raw: bytes,
        });
    }
}

/// Writes MAVLink 2 frames from one identity with a running sequence number.
#[derive(Debug, Clone)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl Encoder {
    /// Frames from `system_id` / `component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Encoder {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    /// The sender system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    fn next_header(&mut self) -> MavHeader {
        let h = MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        h
    }

    /// Append one MAVLink 2 frame of `msg` to `out`; returns its length.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut Vec<u8>) -> usize {
        let header = self.next_header();
        let start = out.len();
        // Writing into a Vec cannot fail.
        let _ = mavlink::write_v2_msg(out, header, msg);
        out.len() - start
    }

    /// Append a COMMAND_ACK built byte by byte, for command ids the dialect has no enum value for.
    pub fn encode_raw_ack(
        &mut self,
        command: u16,
        result: u8,
        target_system: u8,
        target_component: u8,
        out: &mut Vec<u8>,
    ) -> usize {
        let mut payload = [0u8; 10];
        payload[0..2].copy_from_slice(&command.to_le_bytes());
        payload[2] = result;
        payload[8] = target_system;
        payload[9] = target_component;
        // MAVLink 2 truncates trailing zero bytes (at least one byte stays).
        let mut len = payload.len();
        while len > 1 && payload[len - 1] == 0 {
            len -= 1;
        }
        let h = self.next_header();
        let start = out.len();
        out.extend_from_slice(&[
            0xFD,
            len as u8,
            0,
            0,
            h.sequence,
            self.system_id,
            self.component_id,
        ]);
        out.extend_from_slice(&MSG_COMMAND_ACK.to_le_bytes()[..3]);
        out.extend_from_slice(&payload[..len]);
        let crc = mavlink::calculate_crc(&out[start + 1..], COMMAND_ACK_CRC_EXTRA);
        out.extend_from_slice(&crc.to_le_bytes());
        out.len() - start
    }
}

/// The message id of `msg`.
pub fn message_id(msg: &MavMessage) -> u32 {
    msg.message_id()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::*;

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn frames(d: &[u8]) -> Vec<Frame> {
        let mut v = Vec::new();
        decode_datagram(d, |f| v.push(f));
        v
    }

    fn command_long_bytes(cmd: u16, version: MavlinkVersion) -> Vec<u8> {
        // A COMMAND_LONG with an arbitrary command id, built with the crate's raw serializer
        // from a known command and patched (the dialect cannot express unknown ids).
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.5,
            param7: 7.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            confirmation: 2,
            ..COMMAND_LONG_DATA::DEFAULT
        });
        let mut payload = [0u8; 33];
        let n = msg.ser(MavlinkVersion::V2, &mut payload);
        let mut p = payload;
        p[28..30].copy_from_slice(&cmd.to_le_bytes());
        let p = &p[..n.max(30)];
        let mut out = Vec::new();
        match version {
            MavlinkVersion::V2 => {
                out.extend_from_slice(&[0xFD, p.len() as u8, 0, 0, 9, 255, 190, 76, 0, 0]);
                out.extend_from_slice(p);
                let crc = mavlink::calculate_crc(&out[1..], COMMAND_LONG_DATA::EXTRA_CRC);
                out.extend_from_slice(&crc.to_le_bytes());
            }
            MavlinkVersion::V1 => {
                let mut full = [0u8; 33];
                full[..p.len()].copy_from_slice(p);
                out.extend_from_slice(&[0xFE, 33, 9, 255, 190, 76]);
                out.extend_from_slice(&full);
                let crc = mavlink::calculate_crc(&out[1..], COMMAND_LONG_DATA::EXTRA_CRC);
                out.extend_from_slice(&crc.to_le_bytes());
            }
        }
        out
    }

    use mavlink::MessageData;

    #[test]
    fn v1_and_v2_and_several_frames_per_datagram_decode() {
        let mut d = Vec::new();
        let mut enc = Encoder::new(255, 190);
        enc.encode(&heartbeat(), &mut d);
        let _ = mavlink::write_v1_msg(
            &mut d,
            MavHeader {
                system_id: 42,
                component_id: 7,
                sequence: 3,
            },
            &heartbeat(),
        );
        let f = frames(&d);
        assert_eq!(f.len(), 2);
        assert_eq!(
            (f[0].system_id, f[0].component_id, f[0].version),
            (255, 190, MavlinkVersion::V2)
        );
        assert_eq!((f[1].system_id, f[1].version), (42, MavlinkVersion::V1));
        assert!(matches!(&f[1].body, Body::Message(m) if matches!(**m, MavMessage::HEARTBEAT(_))));
        assert_eq!(f[0].raw.len() + f[1].raw.len(), d.len());
    }

    #[test]
    fn unknown_command_ids_are_still_decoded_from_the_raw_payload() {
        for v in [MavlinkVersion::V2, MavlinkVersion::V1] {
            let f = frames(&command_long_bytes(31_999, v));
            assert_eq!(f.len(), 1, "{v:?}");
            match &f[0].body {
                Body::Command(c) => {
                    assert_eq!(c.command, 31_999);
                    assert_eq!(c.params[0], 1.5);
                    assert_eq!(c.params[6], 7.0);
                    assert_eq!(
                        (c.target_system, c.target_component, c.confirmation),
                        (1, 1, 2)
                    );
                }
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn signed_frames_are_parsed_and_unknown_incompat_flags_refused() {
        let mut d = Vec::new();
        Encoder::new(255, 190).encode(&heartbeat(), &mut d);
        // Mark signed and append a 13-byte signature (not verified; the CRC does not cover it).
        let mut signed = d.clone();
        signed[2] |= 0x01;
        let crc_end = signed.len() - 2;
        let crc = mavlink::calculate_crc(&signed[1..crc_end], HEARTBEAT_DATA::EXTRA_CRC);
        signed[crc_end..].copy_from_slice(&crc.to_le_bytes());
        signed.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13]);
        assert_eq!(frames(&signed).len(), 1);
        let mut bad = d.clone();
        bad[2] = 0x80;
        let crc = mavlink::calculate_crc(&bad[1..crc_end], HEARTBEAT_DATA::EXTRA_CRC);
        bad[crc_end..].copy_from_slice(&crc.to_le_bytes());
        assert!(frames(&bad).is_empty());
    }

    #[test]
    fn hostile_datagrams_never_panic_and_never_hide_the_next_frame() {
        let mut good = Vec::new();
        Encoder::new(255, 190).encode(&heartbeat(), &mut good);
        let mut cases: Vec<Vec<u8>> = vec![
            vec![],
            vec![0xFD],
            vec![0xFD, 0xFF, 0, 0, 0, 1, 1, 0x6E, 0, 0], // length 255, truncated
            vec![0xFE; 300],
            vec![0xFD; 2000],
            good[..good.len() - 1].to_vec(),
        ];
        let mut bad_crc = good.clone();
        let last = bad_crc.len() - 1;
        bad_crc[last] ^= 0xFF;
        cases.push(bad_crc);
        let mut unknown = good.clone();
        unknown[7] = 0x55; // message id 0x55 with a CRC for HEARTBEAT: refused
        cases.push(unknown);
        let mut rng = crate::testutil::Lcg(12345);
        for _ in 0..200 {
            let len = (rng.next() % 600) as usize;
            let mut v = Vec::with_capacity(len);
            for _ in 0..len {
                let r = rng.next();
                v.push(if r.is_multiple_of(7) { 0xFD } else { r as u8 });
            }
            cases.push(v);
        }
        for c in &cases {
            // Whatever the datagram holds, decoding returns, and only CRC-valid frames come out.
            for f in frames(c) {
                assert!(f.raw.len() <= c.len());
            }
            // A good frame after pure garbage (no frame marker) in the same datagram is found...
            let mut with_good: Vec<u8> = c
                .iter()
                .map(|b| if *b == 0xFD || *b == 0xFE { 0 } else { *b })
                .collect();
            with_good.extend_from_slice(&good);
            assert_eq!(frames(&with_good).len(), 1);
            // ...and the next datagram always decodes on its own: nothing carries over.
            assert_eq!(frames(&good).len(), 1);
        }
    }

    #[test]
    fn raw_acks_decode_as_command_acks() {
        let mut out = Vec::new();
        Encoder::new(1, 1).encode_raw_ack(400, 3, 255, 190, &mut out);
        let f = frames(&out);
        assert_eq!(f.len(), 1);
        match &f[0].body {
            Body::Message(m) => match &**m {
                MavMessage::COMMAND_ACK(a) => {
                    assert_eq!(a.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
                    assert_eq!(a.result, MavResult::MAV_RESULT_UNSUPPORTED);
                    assert_eq!((a.target_system, a.target_component), (255, 190));
                }
                other => panic!("{other:?}"),
            },
            other => panic!("{other:?}"),
        }
    }
}
