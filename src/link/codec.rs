//! Framing: one UDP datagram in, the MAVLink frames it holds out; messages in, MAVLink 2 frames
//! out. The reader is our own (linear in the input, every refusal counted by reason, unknown
//! incompatibility flags refused); payloads are decoded and encoded with the `mavlink` crate's
//! common dialect. One datagram at a time, so a truncated or hostile datagram can never hold
//! back the next one.
//!
//! Owns no state but the outgoing sequence number; never sees sockets or the vehicle.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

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

/// The signature block of a signed MAVLink 2 frame (incompat flag 0x01): the last 13 bytes of
/// [`Frame::raw`]. Verified by the link (see `signing`), not here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SignatureBlock {
    /// The sender's link id.
    pub link_id: u8,
    /// 10 µs units since 2015-01-01 00:00 UTC (48 bits).
    pub timestamp: u64,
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
    /// Message id.
    pub msg_id: u32,
    /// Content.
    pub body: Body,
    /// The signature block, if the frame is signed.
    pub signature: Option<SignatureBlock>,
    /// The frame's bytes as received (for the tlog; a signed frame's include its signature).
    pub raw: Vec<u8>,
}

/// Why bytes of a datagram were not a frame. Each candidate frame start (0xFD or 0xFE) that is
/// refused counts once under its reason; the bytes between candidates count as garbage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// The checksum does not match (with the message's CRC_EXTRA).
    BadCrc,
    /// A message id the common dialect does not define.
    UnknownId,
    /// A payload longer than the message's (MAVLink 2) or different from it (MAVLink 1).
    BadLength,
    /// MAVLink 2 incompatibility flags other than 0x01 (signed): the spec defines no others,
    /// and a receiver must drop a frame with a flag it does not understand.
    IncompatFlags,
    /// The declared length runs past the end of the datagram.
    Truncated,
    /// The datagram cost more checksum work than [`SCAN_WORK_PER_BYTE`] allows; the rest was
    /// dropped.
    ScanBudget,
    /// More than [`MAX_FRAMES_PER_DATAGRAM`] frames in one datagram; the rest was dropped.
    FrameCap,
}

impl Reject {
    /// Every reason, in counter order.
    pub const ALL: [Reject; 7] = [
        Reject::BadCrc,
        Reject::UnknownId,
        Reject::BadLength,
        Reject::IncompatFlags,
        Reject::Truncated,
        Reject::ScanBudget,
        Reject::FrameCap,
    ];

    /// The reason's name in `--stats` and at exit.
    pub fn name(self) -> &'static str {
        match self {
            Reject::BadCrc => "bad_crc",
            Reject::UnknownId => "unknown_id",
            Reject::BadLength => "bad_length",
            Reject::IncompatFlags => "incompat_flags",
            Reject::Truncated => "truncated",
            Reject::ScanBudget => "scan_budget",
            Reject::FrameCap => "frame_cap",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Framing counters: refusals per [`Reject`] reason and the garbage bytes skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxCounts {
    /// Bytes skipped that did not start a candidate frame.
    pub garbage_bytes: u64,
    /// Bytes run through the checksum (the reader's real work; at most
    /// [`SCAN_WORK_PER_BYTE`] per datagram byte).
    pub checksummed_bytes: u64,
    rejects: [u64; Reject::ALL.len()],
}

impl RxCounts {
    /// How many candidates were refused for `reason`.
    pub fn rejected(&self, reason: Reject) -> u64 {
        self.rejects[reason.index()]
    }

    /// All refusals.
    pub fn rejected_total(&self) -> u64 {
        self.rejects.iter().sum()
    }

    fn count(&mut self, reason: Reject) {
        self.rejects[reason.index()] += 1;
    }

    /// `reason=count` for every nonzero reason, space separated ("none" if there are none).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        for r in Reject::ALL {
            let n = self.rejected(r);
            if n > 0 {
                if !s.is_empty() {
                    s.push(' ');
                }
                s.push_str(&format!("{}={n}", r.name()));
            }
        }
        if s.is_empty() { "none".into() } else { s }
    }
}

/// Checksum work allowed per datagram byte (plus one maximal frame): an honest datagram of
/// back-to-back frames costs exactly one pass; hostile bytes that pass every cheap header check
/// at every offset stop being scanned once this is spent, so framing is linear in the input.
pub const SCAN_WORK_PER_BYTE: usize = 2;

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
const V1_HEADER: usize = 6;
const V2_HEADER: usize = 10;
const SIGNATURE_LEN: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;
/// Message ids above this are unknown to the common dialect (its largest is 12920).
const ID_TABLE_LEN: usize = 1 << 14;

/// Per message id: CRC_EXTRA, the MAVLink 1 payload length (the base fields) and the longest
/// MAVLink 2 payload (with extensions); zeros if unknown.
#[derive(Debug, Clone, Copy, Default)]
struct MsgInfo {
    extra: u8,
    v1_len: u8,
    v2_len: u8,
}

fn id_table() -> &'static [MsgInfo] {
    static TABLE: std::sync::OnceLock<Vec<MsgInfo>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = vec![MsgInfo::default(); ID_TABLE_LEN];
        let mut buf = [0u8; 255];
        for (id, slot) in t.iter_mut().enumerate() {
            let id32 = id as u32;
            let Some(m) = MavMessage::default_message_from_id(id32) else {
                continue;
            };
            // MAVLink 1 serialization writes the base fields and cuts nothing.
            let v1_len = m.ser(MavlinkVersion::V1, &mut buf).min(255);
            // The longest MAVLink 2 payload: a message whose every byte is nonzero is not cut.
            // Payloads of 0x01 bytes decode for nearly every message (enum value 1 exists);
            // where none does, any length up to 255 passes this cheap check (the checksum and
            // the work cap still apply).
            let v2_len = [0x01u8, 0x02, 0x03]
                .iter()
                .find_map(|&fill| {
                    MavMessage::parse(MavlinkVersion::V2, id32, &[fill; 255])
                        .ok()
                        .map(|full| full.ser(MavlinkVersion::V2, &mut buf))
                })
                .unwrap_or(255)
                .max(v1_len);
            *slot = MsgInfo {
                extra: MavMessage::extra_crc(id32),
                v1_len: v1_len as u8,
                v2_len: v2_len.min(255) as u8,
            };
        }
        t
    })
}

/// MAVLink 1 payload length per message id (0..=255), 0 if unknown.
fn v1_lengths() -> &'static [u8; 256] {
    static TABLE: std::sync::OnceLock<[u8; 256]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0u8; 256];
        for (id, len) in t.iter_mut().enumerate() {
            *len = id_table()[id].v1_len;
        }
        t
    })
}

/// The table entry of a known message id.
fn msg_info(id: u32) -> Option<MsgInfo> {
    let info = *id_table().get(id as usize)?;
    (info.v1_len > 0 || info.v2_len > 0).then_some(info)
}

/// Every well-formed frame in `datagram`, in order (see [`decode_datagram_counted`]).
pub fn decode_datagram(datagram: &[u8], each: impl FnMut(Frame)) {
    let mut counts = RxCounts::default();
    decode_datagram_counted(datagram, &mut counts, each);
}

/// Every well-formed frame in `datagram`, in order: MAVLink 1 and 2, signed frames with their
/// signature block (not verified here), each refusal counted in `counts` by reason. A candidate
/// frame is checked cheaply first (incompatibility flags, known message id, payload length,
/// room in the datagram) and only then checksummed; refused, the scan resumes one byte after its
/// start marker, found by a plain search for the next 0xFD/0xFE. Total checksum work is capped
/// at [`SCAN_WORK_PER_BYTE`] per byte, so the cost is linear in the datagram's length whatever
/// it holds. Never panics; nothing carries over to the next datagram.
pub fn decode_datagram_counted(
    datagram: &[u8],
    counts: &mut RxCounts,
    mut each: impl FnMut(Frame),
) {
    let mut work_left = datagram.len() * SCAN_WORK_PER_BYTE + 300;
    let mut frames = 0usize;
    let mut i = 0usize;
    let v1_lens = v1_lengths();
    while i < datagram.len() {
        let Some(off) = datagram[i..]
            .iter()
            .position(|&b| b == STX_V1 || b == STX_V2)
        else {
            counts.garbage_bytes += (datagram.len() - i) as u64;
            break;
        };
        counts.garbage_bytes += off as u64;
        i += off;
        let rest = &datagram[i..];
        // The cheapest refusals first, inline: runs of start bytes cost a few nanoseconds each.
        if rest.len() >= V2_HEADER {
            if rest[0] == STX_V2 && rest[2] & !IFLAG_SIGNED != 0 {
                counts.count(Reject::IncompatFlags);
                i += 1;
                continue;
            }
            if rest[0] == STX_V1 && rest[1] != v1_lens[usize::from(rest[5])] {
                counts.count(if v1_lens[usize::from(rest[5])] == 0 {
                    Reject::UnknownId
                } else {
                    Reject::BadLength
                });
                i += 1;
                continue;
            }
        }
        match check_candidate(rest) {
            Err(reason) => {
                counts.count(reason);
                i += 1;
            }
            Ok(c) => {
                if c.crc_span > work_left {
                    counts.count(Reject::ScanBudget);
                    break;
                }
                work_left -= c.crc_span;
                counts.checksummed_bytes += c.crc_span as u64;
                let crc = mavlink::calculate_crc(&rest[1..c.crc_span], c.extra);
                let wire = u16::from_le_bytes([rest[c.crc_span], rest[c.crc_span + 1]]);
                if crc != wire {
                    counts.count(Reject::BadCrc);
                    i += 1;
                    continue;
                }
                if frames == MAX_FRAMES_PER_DATAGRAM {
                    counts.count(Reject::FrameCap);
                    break;
                }
                frames += 1;
                let raw = &rest[..c.total];
                each(frame_from(raw, &c));
                i += c.total;
            }
        }
    }
}

/// A candidate that passed the cheap checks.
struct Candidate {
    version: MavlinkVersion,
    msg_id: u32,
    extra: u8,
    header: usize,
    payload_len: usize,
    /// STX..payload end: the checksum covers `[1..crc_span]`, the CRC sits at `crc_span`.
    crc_span: usize,
    total: usize,
    signed: bool,
}

fn check_candidate(b: &[u8]) -> Result<Candidate, Reject> {
    let v2 = b[0] == STX_V2;
    let header = if v2 { V2_HEADER } else { V1_HEADER };
    if b.len() < header + 2 {
        return Err(Reject::Truncated);
    }
    let payload_len = usize::from(b[1]);
    let (msg_id, signed) = if v2 {
        let flags = b[2];
        if flags & !IFLAG_SIGNED != 0 {
            return Err(Reject::IncompatFlags);
        }
        (
            u32::from_le_bytes([b[7], b[8], b[9], 0]),
            flags & IFLAG_SIGNED != 0,
        )
    } else {
        (u32::from(b[5]), false)
    };
    let Some(info) = msg_info(msg_id) else {
        return Err(Reject::UnknownId);
    };
    let extra = info.extra;
    // MAVLink 2 cuts trailing zeros (at least one byte stays); MAVLink 1 always sends the
    // base fields whole.
    let len_ok = if v2 {
        payload_len >= 1 && payload_len <= usize::from(info.v2_len)
    } else {
        payload_len == usize::from(info.v1_len)
    };
    if !len_ok {
        return Err(Reject::BadLength);
    }
    let crc_span = header + payload_len;
    let total = crc_span + 2 + if signed { SIGNATURE_LEN } else { 0 };
    if b.len() < total {
        return Err(Reject::Truncated);
    }
    Ok(Candidate {
        version: if v2 {
            MavlinkVersion::V2
        } else {
            MavlinkVersion::V1
        },
        msg_id,
        extra,
        header,
        payload_len,
        crc_span,
        total,
        signed,
    })
}

fn frame_from(raw: &[u8], c: &Candidate) -> Frame {
    let (system_id, component_id) = if c.header == V2_HEADER {
        (raw[5], raw[6])
    } else {
        (raw[3], raw[4])
    };
    let payload = &raw[c.header..c.header + c.payload_len];
    let msg_id = c.msg_id;
    let body = match MavMessage::parse(c.version, msg_id, payload) {
        Ok(MavMessage::COMMAND_LONG(_)) | Err(_) if msg_id == MSG_COMMAND_LONG => {
            Body::Command(RawCommand::from_payload(payload, false))
        }
        Ok(MavMessage::COMMAND_INT(_)) | Err(_) if msg_id == MSG_COMMAND_INT => {
            Body::Command(RawCommand::from_payload(payload, true))
        }
        Ok(m) => Body::Message(Box::new(m)),
        Err(_) => Body::Undecodable { msg_id },
    };
    let signature = c.signed.then(|| {
        let s = &raw[c.crc_span + 2..];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&s[1..7]);
        SignatureBlock {
            link_id: s[0],
            timestamp: u64::from_le_bytes(ts),
        }
    });
    Frame {
        system_id,
        component_id,
        version: c.version,
        msg_id,
        body,
        signature,
        raw: raw.to_vec(),
    }
}

/// Writes MAVLink 2 frames from one identity with a running sequence number.
#[derive(Debug, Clone)]
pub struct Encoder {
    system_id: u8,
    component_id: u8,
    sequence: u8,
    /// Signs every frame when set.
    signer: Option<super::signing::Signer>,
    /// The signing timestamp "now" (10 µs since 2015), set by the link before it sends.
    timestamp: u64,
}

impl Encoder {
    /// Frames from `system_id` / `component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Encoder {
            system_id,
            component_id,
            sequence: 0,
            signer: None,
            timestamp: 0,
        }
    }

    /// Sign every frame from now on (None: stop signing).
    pub fn set_signer(&mut self, signer: Option<super::signing::Signer>) {
        self.signer = signer;
    }

    /// The signer, if frames are signed.
    pub fn signer(&self) -> Option<&super::signing::Signer> {
        self.signer.as_ref()
    }

    /// The signing clock: frames signed from now on carry at least `timestamp`.
    pub fn set_timestamp(&mut self, timestamp: u64) {
        self.timestamp = timestamp;
    }

    fn finish(&mut self, out: &mut Vec<u8>, start: usize, crc_extra: u8) -> usize {
        match self.signer.as_mut() {
            Some(s) => s.sign(out, start, crc_extra, self.timestamp),
            None => out.len() - start,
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
        self.finish(out, start, MavMessage::extra_crc(msg.message_id()))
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
        self.finish(out, start, COMMAND_ACK_CRC_EXTRA)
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

    fn counts_of(d: &[u8]) -> (usize, RxCounts) {
        let mut c = RxCounts::default();
        let mut n = 0;
        decode_datagram_counted(d, &mut c, |_| n += 1);
        (n, c)
    }

    #[test]
    fn every_refusal_is_counted_under_its_reason() {
        let mut good = Vec::new();
        Encoder::new(255, 190).encode(&heartbeat(), &mut good);
        let crc_end = good.len() - 2;
        let with_flags = |flags: u8| {
            let mut d = good.clone();
            d[2] = flags;
            let crc = mavlink::calculate_crc(&d[1..crc_end], HEARTBEAT_DATA::EXTRA_CRC);
            d[crc_end..].copy_from_slice(&crc.to_le_bytes());
            d
        };
        // Incompat flag 0x02 (the crate's 32-bit system id extension, not in the spec).
        let (n, c) = counts_of(&with_flags(0x02));
        assert_eq!((n, c.rejected(Reject::IncompatFlags)), (0, 1));
        let mut bad_crc = good.clone();
        let last = bad_crc.len() - 1;
        bad_crc[last] ^= 1;
        assert_eq!(counts_of(&bad_crc).1.rejected(Reject::BadCrc), 1);
        let mut unknown = good.clone();
        unknown[7] = 0xFF;
        unknown[8] = 0xFF; // id 0xFFFF: not in the dialect
        assert_eq!(counts_of(&unknown).1.rejected(Reject::UnknownId), 1);
        let mut long = good.clone();
        long[1] = 200; // a 200-byte HEARTBEAT
        long.resize(300, 0);
        assert_eq!(counts_of(&long).1.rejected(Reject::BadLength), 1);
        assert_eq!(
            counts_of(&good[..good.len() - 1])
                .1
                .rejected(Reject::Truncated),
            1
        );
        let (n, c) = counts_of(&[b"junk".as_slice(), &good].concat());
        assert_eq!((n, c.garbage_bytes, c.rejected_total()), (1, 4, 0));
        // More frames than the cap in one datagram.
        let many: Vec<u8> = (0..MAX_FRAMES_PER_DATAGRAM + 3)
            .flat_map(|_| good.clone())
            .collect();
        let (n, c) = counts_of(&many);
        assert_eq!(
            (n, c.rejected(Reject::FrameCap)),
            (MAX_FRAMES_PER_DATAGRAM, 1)
        );
        assert!(c.summary().contains("frame_cap=1"), "{}", c.summary());
    }

    /// Checksum work per datagram, measured by counting: the reader never checksums more
    /// than SCAN_WORK_PER_BYTE bytes per input byte (plus one frame), whatever the input.
    #[test]
    fn framing_is_linear_in_the_input_whatever_it_holds() {
        // The worst input for a naive reader: a valid-looking maximal header at every offset.
        // A GPS_RAW_INT-sized header (id 24 is known; its v2 payload is 52 bytes) repeated:
        // every offset is a candidate that passes the cheap checks and fails the checksum.
        let mut evil = Vec::new();
        while evil.len() < 65_000 {
            evil.extend_from_slice(&[0xFD, 52, 0, 0, 0xFD, 52, 0, 0, 24, 0]);
        }
        let mut good = Vec::new();
        Encoder::new(255, 190).encode(&heartbeat(), &mut good);
        let mut rng = crate::testutil::Lcg(99);
        let random: Vec<u8> = (0..65_000).map(|_| rng.next() as u8).collect();
        for input in [vec![0xFE; 65_000], vec![0xFD; 65_000], evil, random] {
            let (n, c) = counts_of(&input);
            assert_eq!(n, 0);
            let len = input.len() as u64;
            assert!(
                c.checksummed_bytes <= len * SCAN_WORK_PER_BYTE as u64 + 300,
                "{} bytes checksummed for {len}: {}",
                c.checksummed_bytes,
                c.summary()
            );
            // Every byte is either garbage or one candidate start.
            assert!(c.garbage_bytes + c.rejected_total() - c.rejected(Reject::ScanBudget) <= len);
            // A real frame after the junk is still found when the budget allows it...
            let mut short = input[..1_000].to_vec();
            short.extend_from_slice(&good);
            assert_eq!(counts_of(&short).0, 1, "{}", counts_of(&short).1.summary());
        }
        // 0xFE junk (MAVLink 1 headers with length 254 for id 254, DEBUG, 9 bytes) is refused
        // by the length check alone: no checksum at all.
        let (_, c) = counts_of(&[0xFE; 65_000]);
        assert_eq!(c.rejected(Reject::BadLength), 65_000 - 8 + 1);
        assert_eq!(c.rejected(Reject::BadCrc), 0);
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
