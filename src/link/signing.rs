//! MAVLink 2 message signing: the key, signing what we send, verifying what comes in.
//!
//! A signed frame sets incompatibility flag 0x01 and carries 13 more bytes after its checksum:
//! the sender's link id (1 byte), a timestamp (6 bytes, little-endian, in 10 µs units since
//! 2015-01-01 00:00 UTC) and the signature: the first 6 bytes of
//! SHA-256(secret key (32 bytes) ‖ the frame from its start marker through its checksum ‖ link
//! id ‖ timestamp).
//!
//! Acceptance, as the MAVLink signing guide sets it: with a key set, an unsigned frame is
//! refused unless it is a RADIO_STATUS; a signed frame must carry the right signature; per
//! stream (sender system id, component id, link id) the timestamp must increase strictly, and a
//! stream seen for the first time must not be more than a minute behind our own timestamp. Only
//! an accepted frame moves our timestamp forward. The stream table is bounded
//! ([`MAX_STREAMS`]; the stalest stream makes room).
//!
//! Sans-IO: time comes in as vehicle time plus the Unix time at vehicle time 0 (the runner's);
//! the key file's bytes are parsed and produced here, read and written by the runner.

use sha2::{Digest, Sha256};

use super::codec::Frame;

/// RADIO_STATUS: accepted unsigned even with a key set (the spec's exception: radios inject it).
pub const MSG_RADIO_STATUS: u32 = 109;
/// SETUP_SIGNING.
pub const MSG_SETUP_SIGNING: u32 = 256;
/// 2015-01-01 00:00 UTC in Unix seconds: the signing timestamps' epoch.
pub const EPOCH_2015_UNIX_S: u64 = 1_420_070_400;
/// A new stream may lag our timestamp by at most this much (one minute in 10 µs units).
pub const NEW_STREAM_WINDOW: u64 = 6_000_000;
/// Streams remembered for replay protection.
pub const MAX_STREAMS: usize = 64;
/// Bytes a signature block adds to a frame.
pub const SIGNATURE_LEN: usize = 13;
const IFLAG_SIGNED: u8 = 0x01;

/// Why a frame failed signing checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SigReject {
    /// Unsigned while a key is set (and not a RADIO_STATUS).
    Unsigned,
    /// The signature does not match our key.
    BadSignature,
    /// A timestamp not newer than the stream's last, or a new stream more than a minute old.
    Replay,
}

/// Signing counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SigningCounts {
    /// Signed frames accepted.
    pub accepted: u64,
    /// Unsigned frames refused.
    pub unsigned: u64,
    /// Frames refused for a wrong signature.
    pub bad_signature: u64,
    /// Frames refused as replays (old timestamps).
    pub replay: u64,
}

/// A signing key and the last timestamp used with it: the key file holds the 32-byte secret
/// then the timestamp as 8 little-endian bytes (PX4's layout), or the secret alone, or the
/// secret as 64 hex digits (what `sha256sum` of a passphrase prints, as MAVProxy derives keys).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SigningKey {
    /// The shared secret.
    pub secret: [u8; 32],
    /// The last timestamp used or accepted (10 µs since 2015), 0 if unknown.
    pub timestamp: u64,
}

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never print the secret.
        f.debug_struct("SigningKey")
            .field("timestamp", &self.timestamp)
            .finish_non_exhaustive()
    }
}

/// A key file that is not one of the accepted layouts.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "a signing key file holds 32 bytes (the secret), 40 bytes (secret, then the timestamp as 8 little-endian bytes) or 64 hex digits; this one has {0} bytes"
)]
pub struct KeyFileError(pub usize);

impl SigningKey {
    /// Parse a key file's bytes.
    pub fn parse(bytes: &[u8]) -> Result<Self, KeyFileError> {
        let err = KeyFileError(bytes.len());
        match bytes.len() {
            32 | 40 => {
                let mut secret = [0u8; 32];
                secret.copy_from_slice(&bytes[..32]);
                let timestamp = if bytes.len() == 40 {
                    let mut t = [0u8; 8];
                    t.copy_from_slice(&bytes[32..40]);
                    u64::from_le_bytes(t)
                } else {
                    0
                };
                Ok(SigningKey { secret, timestamp })
            }
            _ => {
                let text = std::str::from_utf8(bytes).map_err(|_| err.clone())?.trim();
                if text.len() != 64 || !text.bytes().all(|b| b.is_ascii_hexdigit()) {
                    return Err(err);
                }
                let mut secret = [0u8; 32];
                for (i, s) in secret.iter_mut().enumerate() {
                    *s =
                        u8::from_str_radix(&text[2 * i..2 * i + 2], 16).map_err(|_| err.clone())?;
                }
                Ok(SigningKey {
                    secret,
                    timestamp: 0,
                })
            }
        }
    }

    /// The key file's bytes (secret, then timestamp).
    pub fn to_bytes(&self) -> [u8; 40] {
        let mut b = [0u8; 40];
        b[..32].copy_from_slice(&self.secret);
        b[32..].copy_from_slice(&self.timestamp.to_le_bytes());
        b
    }
}

/// Unix time (µs) as a signing timestamp.
pub fn timestamp_from_unix_us(unix_us: u64) -> u64 {
    unix_us.saturating_sub(EPOCH_2015_UNIX_S * 1_000_000) / 10
}

/// The 6-byte signature of `signed` (the frame through its checksum, then link id and
/// timestamp).
fn signature(secret: &[u8; 32], signed: &[u8]) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(secret);
    h.update(signed);
    let d = h.finalize();
    let mut s = [0u8; 6];
    s.copy_from_slice(&d[..6]);
    s
}

/// Signs what a link sends.
#[derive(Clone)]
pub struct Signer {
    secret: [u8; 32],
    link_id: u8,
    /// The last timestamp used.
    last: u64,
}

impl std::fmt::Debug for Signer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Signer")
            .field("link_id", &self.link_id)
            .field("last", &self.last)
            .finish_non_exhaustive()
    }
}

impl Signer {
    /// Sign with `key` as `link_id`, never reusing a timestamp at or below `key.timestamp`.
    pub fn new(key: &SigningKey, link_id: u8) -> Self {
        Signer {
            secret: key.secret,
            link_id,
            last: key.timestamp,
        }
    }

    /// The link id frames are signed as.
    pub fn link_id(&self) -> u8 {
        self.link_id
    }

    /// The last timestamp used.
    pub fn last_timestamp(&self) -> u64 {
        self.last
    }

    /// Make the MAVLink 2 frame that ends `buf` (starting at `start`, unsigned) a signed one at
    /// timestamp `now` (or one past the last used, if that is later): set the flag, recompute
    /// the checksum with `crc_extra`, append the signature block. Returns the frame's new
    /// length.
    pub fn sign(&mut self, buf: &mut Vec<u8>, start: usize, crc_extra: u8, now: u64) -> usize {
        let len = buf.len() - start;
        if len < 12 || buf[start] != 0xFD {
            return len;
        }
        let ts = now.max(self.last + 1) & 0xFFFF_FFFF_FFFF;
        self.last = ts;
        buf[start + 2] |= IFLAG_SIGNED;
        let crc_at = buf.len() - 2;
        let crc = mavlink::calculate_crc(&buf[start + 1..crc_at], crc_extra);
        buf[crc_at..].copy_from_slice(&crc.to_le_bytes());
        buf.push(self.link_id);
        buf.extend_from_slice(&ts.to_le_bytes()[..6]);
        let sig = signature(&self.secret, &buf[start..]);
        buf.extend_from_slice(&sig);
        buf.len() - start
    }
}

/// Verifies what comes in on a link.
#[derive(Clone, Default)]
pub struct Verifier {
    secret: Option<[u8; 32]>,
    /// Our timestamp: the latest accepted or set.
    timestamp: u64,
    /// (sysid, compid, link id, last timestamp).
    streams: Vec<(u8, u8, u8, u64)>,
    counts: SigningCounts,
}

impl std::fmt::Debug for Verifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Verifier")
            .field("enabled", &self.secret.is_some())
            .field("timestamp", &self.timestamp)
            .field("streams", &self.streams.len())
            .field("counts", &self.counts)
            .finish()
    }
}

impl Verifier {
    /// Verify with `key` (None: accept everything, signed or not, as an unsigned link does).
    pub fn new(key: Option<&SigningKey>) -> Self {
        Verifier {
            secret: key.map(|k| k.secret),
            timestamp: key.map_or(0, |k| k.timestamp),
            streams: Vec::with_capacity(MAX_STREAMS),
            counts: SigningCounts::default(),
        }
    }

    /// A key is set.
    pub fn enabled(&self) -> bool {
        self.secret.is_some()
    }

    /// Counters.
    pub fn counts(&self) -> SigningCounts {
        self.counts
    }

    /// Carry counters over from a previous verifier (a key change keeps the link's totals).
    pub fn restore_counts(&mut self, counts: SigningCounts) {
        self.counts = counts;
    }

    /// Our timestamp.
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Move our timestamp forward to `now` (the clock); never back.
    pub fn advance(&mut self, now: u64) {
        self.timestamp = self.timestamp.max(now);
    }

    /// Accept or refuse `frame` (and count a refusal).
    pub fn check(&mut self, frame: &Frame) -> Result<(), SigReject> {
        let r = self.verdict(frame);
        match r {
            Ok(()) if frame.signature.is_some() && self.enabled() => self.counts.accepted += 1,
            Ok(()) => {}
            Err(SigReject::Unsigned) => self.counts.unsigned += 1,
            Err(SigReject::BadSignature) => self.counts.bad_signature += 1,
            Err(SigReject::Replay) => self.counts.replay += 1,
        }
        r
    }

    fn verdict(&mut self, frame: &Frame) -> Result<(), SigReject> {
        let Some(secret) = &self.secret else {
            return Ok(());
        };
        let Some(block) = frame.signature else {
            return if frame.msg_id == MSG_RADIO_STATUS {
                Ok(())
            } else {
                Err(SigReject::Unsigned)
            };
        };
        let raw = &frame.raw;
        if raw.len() < SIGNATURE_LEN + 12 {
            return Err(SigReject::BadSignature);
        }
        let (signed, sig) = raw.split_at(raw.len() - 6);
        if signature(secret, signed) != sig {
            return Err(SigReject::BadSignature);
        }
        let key = (frame.system_id, frame.component_id, block.link_id);
        let ts = block.timestamp;
        match self.streams.iter_mut().find(|s| (s.0, s.1, s.2) == key) {
            Some(s) => {
                if ts <= s.3 {
                    return Err(SigReject::Replay);
                }
                s.3 = ts;
            }
            None => {
                if ts + NEW_STREAM_WINDOW < self.timestamp {
                    return Err(SigReject::Replay);
                }
                if self.streams.len() == MAX_STREAMS {
                    // The stalest stream makes room.
                    if let Some(i) = (0..self.streams.len()).min_by_key(|&i| self.streams[i].3) {
                        self.streams.swap_remove(i);
                    }
                }
                self.streams.push((key.0, key.1, key.2, ts));
            }
        }
        self.timestamp = self.timestamp.max(ts);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::codec::{self, Encoder};
    use mavlink::dialects::common::*;

    const KEY: SigningKey = SigningKey {
        secret: [7u8; 32],
        timestamp: 1_000,
    };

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

    fn one(bytes: &[u8]) -> Option<Frame> {
        let mut f = None;
        codec::decode_datagram(bytes, |x| f = Some(x));
        f
    }

    fn signed_frame(sysid: u8, key: &SigningKey, link_id: u8, ts: u64) -> Frame {
        let mut enc = Encoder::new(sysid, 190);
        enc.set_signer(Some(Signer::new(key, link_id)));
        enc.set_timestamp(ts);
        let mut v = Vec::new();
        enc.encode(&heartbeat(), &mut v);
        one(&v).unwrap_or_else(|| panic!("our signed frame does not decode"))
    }

    #[test]
    fn a_signed_frame_verifies_and_carries_its_link_id_and_timestamp() {
        let f = signed_frame(255, &KEY, 3, 5_000);
        let block = f.signature.unwrap_or_else(|| panic!("unsigned"));
        assert_eq!((block.link_id, block.timestamp), (3, 5_000));
        let mut v = Verifier::new(Some(&KEY));
        assert_eq!(v.check(&f), Ok(()));
        assert_eq!(
            v.timestamp(),
            5_000,
            "an accepted frame moves our timestamp"
        );
        assert_eq!(v.counts().accepted, 1);
    }

    #[test]
    fn wrong_key_unsigned_and_replays_are_refused_and_counted() {
        let mut v = Verifier::new(Some(&KEY));
        let other = SigningKey {
            secret: [8u8; 32],
            timestamp: 0,
        };
        assert_eq!(
            v.check(&signed_frame(255, &other, 0, 9_000)),
            Err(SigReject::BadSignature)
        );
        assert_eq!(
            v.timestamp(),
            1_000,
            "a bad frame never moves our timestamp"
        );
        let mut plain = Vec::new();
        Encoder::new(255, 190).encode(&heartbeat(), &mut plain);
        let unsigned = one(&plain).unwrap_or_else(|| panic!("no frame"));
        assert_eq!(v.check(&unsigned), Err(SigReject::Unsigned));
        // A corrupted signature byte (the checksum does not cover it).
        let mut f = signed_frame(255, &KEY, 0, 9_000);
        let n = f.raw.len();
        f.raw[n - 1] ^= 1;
        assert_eq!(v.check(&f), Err(SigReject::BadSignature));
        // The same stream: strictly increasing.
        assert_eq!(v.check(&signed_frame(255, &KEY, 0, 9_000)), Ok(()));
        assert_eq!(
            v.check(&signed_frame(255, &KEY, 0, 9_000)),
            Err(SigReject::Replay)
        );
        assert_eq!(
            v.check(&signed_frame(255, &KEY, 0, 8_999)),
            Err(SigReject::Replay)
        );
        assert_eq!(v.check(&signed_frame(255, &KEY, 0, 9_001)), Ok(()));
        // Another link id is another stream, and may be older (within a minute).
        assert_eq!(v.check(&signed_frame(255, &KEY, 1, 5_000)), Ok(()));
        // A new stream more than a minute behind our timestamp is refused.
        v.advance(10_000_000);
        assert_eq!(
            v.check(&signed_frame(
                254,
                &KEY,
                0,
                10_000_000 - NEW_STREAM_WINDOW - 1
            )),
            Err(SigReject::Replay)
        );
        assert_eq!(
            v.check(&signed_frame(253, &KEY, 0, 10_000_000 - NEW_STREAM_WINDOW)),
            Ok(())
        );
        let c = v.counts();
        assert_eq!(
            (c.unsigned, c.bad_signature, c.replay, c.accepted),
            (1, 2, 3, 4)
        );
    }

    #[test]
    fn radio_status_passes_unsigned_and_without_a_key_everything_passes() {
        let mut v = Verifier::new(Some(&KEY));
        let radio = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::DEFAULT);
        let mut b = Vec::new();
        Encoder::new(51, 68).encode(&radio, &mut b);
        let f = one(&b).unwrap_or_else(|| panic!("no frame"));
        assert_eq!(v.check(&f), Ok(()));
        let mut open = Verifier::new(None);
        assert_eq!(open.check(&signed_frame(255, &KEY, 0, 1)), Ok(()));
        let mut plain = Vec::new();
        Encoder::new(255, 190).encode(&heartbeat(), &mut plain);
        assert_eq!(open.check(&one(&plain).unwrap_or_else(|| panic!())), Ok(()));
    }

    #[test]
    fn the_stream_table_is_bounded() {
        let mut v = Verifier::new(Some(&KEY));
        for sys in 0..200u8 {
            assert_eq!(
                v.check(&signed_frame(sys, &KEY, 0, 2_000 + u64::from(sys))),
                Ok(())
            );
        }
        assert!(v.streams.len() <= MAX_STREAMS);
    }

    #[test]
    fn outgoing_timestamps_strictly_increase_even_when_the_clock_stands_still() {
        let mut s = Signer::new(&KEY, 0);
        let mut buf = Vec::new();
        let mut last = 0;
        for _ in 0..5 {
            buf.clear();
            Encoder::new(1, 1).encode(&heartbeat(), &mut buf);
            s.sign(&mut buf, 0, HEARTBEAT_DATA_EXTRA_CRC, 500);
            let f = one(&buf).unwrap_or_else(|| panic!("signed frame does not decode"));
            let ts = f.signature.map_or(0, |b| b.timestamp);
            assert!(ts > last && ts > KEY.timestamp);
            last = ts;
        }
    }

    #[test]
    fn key_files_parse_in_every_layout_and_round_trip() {
        let k = SigningKey {
            secret: [0xAB; 32],
            timestamp: 123_456_789,
        };
        assert_eq!(SigningKey::parse(&k.to_bytes()), Ok(k));
        assert_eq!(
            SigningKey::parse(&[0xAB; 32]).map(|k| k.secret),
            Ok([0xAB; 32])
        );
        let hex = format!("{}\n", "ab".repeat(32));
        assert_eq!(
            SigningKey::parse(hex.as_bytes()).map(|k| k.secret),
            Ok([0xAB; 32])
        );
        assert_eq!(SigningKey::parse(b"short"), Err(KeyFileError(5)));
        assert!(SigningKey::parse(&[0u8; 39]).is_err());
        assert!(
            !format!("{k:?}").contains("171"),
            "the secret is never printed"
        );
    }

    const HEARTBEAT_DATA_EXTRA_CRC: u8 = 50;
}
