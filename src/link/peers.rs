//! Who a link talks to: every active peer, not just the last sender.
//!
//! A link serves a bounded set of peers ([`MAX_PEERS`]), as mavlink-router and multi-GCS
//! autopilots do: every frame it sends goes to each of them, so a new sender never takes the
//! telemetry away from one still speaking. A sender becomes a peer only with a frame that
//! [`qualifies`]: well formed (the framer and the signing check passed it), MAVLink 2, not
//! claiming our own system id, and addressed to us or broadcast from a ground-station-like
//! component. A peer silent for [`PEER_TIMEOUT_US`] is dropped once another peer has been heard
//! more recently (so the set is never empty: the configured remote is the first peer and stays
//! until it expires). When the set is full, a new sender waits for a slot.
//!
//! Changes are summarized for the log at most once per [`LOG_INTERVAL_US`], with a count, so
//! senders alternating at any rate cannot flood the log.
//!
//! Sans-IO: addresses are whatever the caller uses (`A`), time is vehicle time.

use mavlink::MavlinkVersion;
use mavlink::Message as _;
use mavlink::dialects::common::{MavMessage, MavType};

use super::codec::{Body, Frame};

/// Peers per link.
pub const MAX_PEERS: usize = 4;
/// A peer silent this long is dropped once another peer has been heard since (µs). A ground
/// station sends its HEARTBEAT at 1 Hz; five missed heartbeats end the peering.
pub const PEER_TIMEOUT_US: u64 = 5_000_000;
/// At most one peer-change log line per link this often (µs).
pub const LOG_INTERVAL_US: u64 = 1_000_000;

/// MAV_COMP_ID_MISSIONPLANNER (QGroundControl, MAVSDK as a ground station).
const COMP_MISSIONPLANNER: u8 = 190;
/// MAV_COMP_ID_ONBOARD_COMPUTER .. ONBOARD_COMPUTER4 (MAVSDK as a companion computer).
const COMP_ONBOARD_COMPUTERS: std::ops::RangeInclusive<u8> = 191..=194;
/// The system id ground stations use by convention.
const GCS_SYSID: u8 = 255;

/// Whether `f` may make its sender a peer of a link speaking as `our_sysid`.
pub fn qualifies(f: &Frame, our_sysid: u8) -> bool {
    if f.version != MavlinkVersion::V2 || f.system_id == our_sysid || f.system_id == 0 {
        return false;
    }
    let gcs_like = |m: Option<&MavMessage>| {
        f.system_id == GCS_SYSID
            || f.component_id == COMP_MISSIONPLANNER
            || COMP_ONBOARD_COMPUTERS.contains(&f.component_id)
            || matches!(m, Some(MavMessage::HEARTBEAT(h))
                if matches!(h.mavtype, MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER))
    };
    match &f.body {
        Body::Undecodable { .. } => false,
        Body::Command(c) => {
            c.target_system == our_sysid || (c.target_system == 0 && gcs_like(None))
        }
        Body::Message(m) => match m.target_system_id() {
            Some(t) if t == our_sysid => true,
            Some(0) | None => gcs_like(Some(m)),
            Some(_) => false,
        },
    }
}

#[derive(Debug, Clone, Copy)]
struct Peer<A> {
    addr: A,
    last_us: u64,
}

/// What happened to a qualifying sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Adopted {
    /// Already a peer (its silence timer restarted).
    Known,
    /// A new peer.
    New,
    /// Not taken: every slot is held by a peer still speaking.
    Full,
}

/// A peer-change summary for the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerLog<A> {
    /// Peers added since the last summary.
    pub added: u64,
    /// Peers dropped (silent) since the last summary.
    pub expired: u64,
    /// Senders refused for a full set since the last summary.
    pub refused: u64,
    /// The last peer added (if any was).
    pub last_added: Option<A>,
    /// Peers now.
    pub peers: usize,
}

/// The peers of one link. See the module docs.
#[derive(Debug, Clone)]
pub struct PeerSet<A> {
    peers: Vec<Peer<A>>,
    added: u64,
    expired: u64,
    refused: u64,
    last_added: Option<A>,
    last_log_us: Option<u64>,
    total_added: u64,
}

impl<A: Copy + PartialEq> PeerSet<A> {
    /// The configured remote is the first peer (heard at vehicle time 0).
    pub fn new(configured: A) -> Self {
        let mut peers = Vec::with_capacity(MAX_PEERS);
        peers.push(Peer {
            addr: configured,
            last_us: 0,
        });
        PeerSet {
            peers,
            added: 0,
            expired: 0,
            refused: 0,
            last_added: None,
            last_log_us: None,
            total_added: 0,
        }
    }

    /// A qualifying frame from `addr` at `now_us`.
    pub fn adopt(&mut self, addr: A, now_us: u64) -> Adopted {
        if self.heard(addr, now_us) {
            return Adopted::Known;
        }
        self.expire(now_us);
        if self.peers.len() == MAX_PEERS {
            self.refused += 1;
            return Adopted::Full;
        }
        self.peers.push(Peer {
            addr,
            last_us: now_us,
        });
        self.added += 1;
        self.total_added += 1;
        self.last_added = Some(addr);
        Adopted::New
    }

    /// Any accepted frame from `addr`: restarts its silence timer if it is a peer; true if it is.
    pub fn heard(&mut self, addr: A, now_us: u64) -> bool {
        match self.peers.iter_mut().find(|p| p.addr == addr) {
            Some(p) => {
                p.last_us = p.last_us.max(now_us);
                true
            }
            None => false,
        }
    }

    /// Drop the peers silent for [`PEER_TIMEOUT_US`] that another peer has been heard after.
    pub fn expire(&mut self, now_us: u64) {
        let newest = self.peers.iter().map(|p| p.last_us).max().unwrap_or(0);
        let before = self.peers.len();
        self.peers
            .retain(|p| p.last_us == newest || now_us.saturating_sub(p.last_us) <= PEER_TIMEOUT_US);
        // Two peers heard at the same instant both stay; the set is never empty.
        self.expired += (before - self.peers.len()) as u64;
    }

    /// Where frames go: every peer.
    pub fn addrs(&self) -> impl Iterator<Item = A> + '_ {
        self.peers.iter().map(|p| p.addr)
    }

    /// The peer heard most recently (of equals, the one added last).
    pub fn primary(&self) -> Option<A> {
        let mut best: Option<&Peer<A>> = None;
        for p in &self.peers {
            if best.is_none_or(|b| p.last_us >= b.last_us) {
                best = Some(p);
            }
        }
        best.map(|p| p.addr)
    }

    /// Peers now.
    pub fn len(&self) -> usize {
        self.peers.len()
    }

    /// Never true (the set always holds a peer); for clippy's sake.
    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }

    /// Peers ever added.
    pub fn total_added(&self) -> u64 {
        self.total_added
    }

    /// A summary of the changes since the last one, at most once per [`LOG_INTERVAL_US`]
    /// (None when nothing changed or the last summary is too recent).
    pub fn take_log(&mut self, now_us: u64) -> Option<PeerLog<A>> {
        if self.added + self.expired + self.refused == 0 {
            return None;
        }
        if self
            .last_log_us
            .is_some_and(|t| now_us.saturating_sub(t) < LOG_INTERVAL_US)
        {
            return None;
        }
        self.last_log_us = Some(now_us);
        let log = PeerLog {
            added: self.added,
            expired: self.expired,
            refused: self.refused,
            last_added: self.last_added,
            peers: self.peers.len(),
        };
        self.added = 0;
        self.expired = 0;
        self.refused = 0;
        self.last_added = None;
        Some(log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::codec::{self, Encoder};
    use mavlink::dialects::common::*;
    use mavlink::{MavHeader, MavlinkVersion};

    const US: u8 = 1;

    fn frame_of(sysid: u8, compid: u8, msg: &MavMessage, version: MavlinkVersion) -> Frame {
        let mut v = Vec::new();
        let h = MavHeader {
            system_id: sysid.into(),
            component_id: compid,
            sequence: 0,
        };
        match version {
            MavlinkVersion::V2 => Encoder::new(sysid, compid).encode(msg, &mut v),
            MavlinkVersion::V1 => mavlink::write_v1_msg(&mut v, h, msg).unwrap_or(0),
        };
        let mut f = None;
        codec::decode_datagram(&v, |x| f = Some(x));
        f.unwrap_or_else(|| panic!("no frame"))
    }

    fn heartbeat(mavtype: MavType) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn param_request(target: u8) -> MavMessage {
        MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: target,
            target_component: 0,
        })
    }

    #[test]
    fn only_frames_addressed_to_us_or_broadcast_by_a_ground_station_qualify() {
        let v2 = MavlinkVersion::V2;
        // A ground station's heartbeat (QGC: 255/190), and MAVSDK's (245/190 or 1/191).
        assert!(qualifies(
            &frame_of(255, 190, &heartbeat(MavType::MAV_TYPE_GCS), v2),
            US
        ));
        assert!(qualifies(
            &frame_of(245, 190, &heartbeat(MavType::MAV_TYPE_GCS), v2),
            US
        ));
        assert!(qualifies(
            &frame_of(7, 42, &heartbeat(MavType::MAV_TYPE_GCS), v2),
            US
        ));
        // Anything addressed to us, from anyone but us.
        assert!(qualifies(&frame_of(42, 7, &param_request(US), v2), US));
        // A broadcast from a non-GCS component (another vehicle's heartbeat, a camera).
        assert!(!qualifies(
            &frame_of(42, 1, &heartbeat(MavType::MAV_TYPE_QUADROTOR), v2),
            US
        ));
        assert!(!qualifies(&frame_of(42, 100, &param_request(0), v2), US));
        // Addressed to another system.
        assert!(!qualifies(&frame_of(255, 190, &param_request(9), v2), US));
        // MAVLink 1, even a ground station's heartbeat.
        assert!(!qualifies(
            &frame_of(
                255,
                190,
                &heartbeat(MavType::MAV_TYPE_GCS),
                MavlinkVersion::V1
            ),
            US
        ));
        // Spoofing our own system id (any component), or system id 0.
        assert!(!qualifies(&frame_of(US, 190, &param_request(US), v2), US));
        assert!(!qualifies(
            &frame_of(0, 190, &heartbeat(MavType::MAV_TYPE_GCS), v2),
            US
        ));
        // An undecodable frame (a command's payload is always decodable; an enum out of range
        // in a heartbeat is not).
        let mut f = frame_of(255, 190, &heartbeat(MavType::MAV_TYPE_GCS), v2);
        f.body = Body::Undecodable { msg_id: 0 };
        assert!(!qualifies(&f, US));
    }

    #[test]
    fn a_new_sender_is_added_beside_the_configured_remote_which_stays_until_it_expires() {
        let mut p = PeerSet::new(14550u16);
        assert_eq!(p.addrs().collect::<Vec<_>>(), [14550]);
        assert_eq!(p.adopt(5000, 1_000_000), Adopted::New);
        assert_eq!(p.addrs().collect::<Vec<_>>(), [14550, 5000]);
        assert_eq!(p.primary(), Some(5000));
        p.expire(PEER_TIMEOUT_US);
        assert_eq!(
            p.len(),
            2,
            "the configured remote is silent for exactly the timeout: kept"
        );
        p.expire(PEER_TIMEOUT_US + 1);
        assert_eq!(p.addrs().collect::<Vec<_>>(), [5000]);
        // The last peer never expires, however long it is silent.
        p.expire(1_000_000_000);
        assert_eq!(p.addrs().collect::<Vec<_>>(), [5000]);
    }

    #[test]
    fn a_peer_still_speaking_is_never_displaced_and_the_set_is_bounded() {
        let mut p = PeerSet::new(1u16);
        let mut t = 0;
        for attacker in 100..200u16 {
            t += 1_000;
            p.heard(1, t); // the ground station keeps speaking
            let r = p.adopt(attacker, t);
            assert!(p.len() <= MAX_PEERS);
            assert!(
                p.addrs().any(|a| a == 1),
                "the ground station is still served"
            );
            if attacker >= 100 + MAX_PEERS as u16 - 1 {
                assert_eq!(r, Adopted::Full, "{attacker}");
            }
        }
        // Once the attackers fall silent they expire and the ground station is alone again.
        t += PEER_TIMEOUT_US + 1;
        p.heard(1, t);
        p.expire(t);
        assert_eq!(p.addrs().collect::<Vec<_>>(), [1]);
    }

    #[test]
    fn changes_are_logged_at_most_once_a_second_with_a_count() {
        let mut p = PeerSet::new(0u32);
        let mut lines = Vec::new();
        // 20 000 alternating senders in 2 s (every one a new peer once a slot frees).
        for k in 0..20_000u64 {
            let now = k * 100;
            p.adopt(1 + (k % 2) as u32, now);
            if let Some(l) = p.take_log(now) {
                lines.push((now, l));
            }
        }
        assert!(lines.len() <= 3, "{lines:?}");
        assert_eq!(lines[0].1.added, 1);
        assert!(lines.windows(2).all(|w| w[1].0 - w[0].0 >= LOG_INTERVAL_US));
        // Nothing new: nothing to log.
        assert_eq!(p.take_log(10_000_000), None);
        // Many new senders within a second: one line counting them all.
        let mut q = PeerSet::new(0u32);
        q.adopt(1, 0);
        assert!(q.take_log(0).is_some());
        for a in 2..=3u32 {
            q.adopt(a, 10);
        }
        q.adopt(99, 20);
        assert_eq!(
            q.take_log(500_000),
            None,
            "within a second of the last line"
        );
        let l = q
            .take_log(1_000_000)
            .unwrap_or_else(|| panic!("no summary"));
        assert_eq!((l.added, l.refused, l.peers), (2, 1, 4));
    }
}
