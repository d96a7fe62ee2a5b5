//! One live vehicle as a sans-IO station: the [`Vehicle`], its two MAVLink [`Link`]s (GCS and
//! API), where each link's replies go, and the frames every call produces.
//!
//! The station is driven from outside: [`Station::tick`] steps the vehicle one tick and polls the
//! telemetry streams, [`Station::on_datagram`] hands it a datagram that arrived on a link. Both
//! return an [`Output`]: per link, the frames to send with their destination and the frames that
//! came in (for the tlog). The caller owns sockets, pacing and files (`runner::live`); the
//! station owns everything else: peer adoption, parameter echo to the other link, STATUSTEXTs and
//! mode-change heartbeats to every link, the mission broadcast.
//!
//! Its clock is the vehicle's: vehicle time starts at 0 and advances one step per tick, and every
//! protocol timeout and stream interval runs on it (so `--speed` scales them all). No sockets,
//! no wall clock, no allocation per tick (every buffer is reused): N stations can run in one
//! process, one per vehicle.

use std::net::SocketAddr;

use super::config::VehicleConfig;
use super::vehicle::Vehicle;
use crate::link::peers::{self, Adopted, PeerSet};
use crate::link::signing::SigningKey;
use crate::link::{Link, LinkKind, MissionBroadcast, Outbox};

/// Both links, in [`Output`] order.
const KINDS: [LinkKind; 2] = [LinkKind::Gcs, LinkKind::Api];

fn slot(kind: LinkKind) -> usize {
    match kind {
        LinkKind::Gcs => 0,
        LinkKind::Api => 1,
    }
}

/// The link's name in log lines.
pub fn link_name(kind: LinkKind) -> &'static str {
    match kind {
        LinkKind::Gcs => "GCS",
        LinkKind::Api => "API",
    }
}

/// What one link sends and received during one station call.
#[derive(Debug)]
pub struct LinkOutput {
    kind: LinkKind,
    dest: SocketAddr,
    /// Every peer of the link (`dest` first).
    dests: Vec<SocketAddr>,
    frames: Outbox,
}

impl LinkOutput {
    /// Which link.
    pub fn kind(&self) -> LinkKind {
        self.kind
    }

    /// The link's primary peer: the one heard most recently (at first the configured remote).
    pub fn dest(&self) -> SocketAddr {
        self.dest
    }

    /// Where this link's frames go: every active peer (see `link::peers`), the primary first.
    /// Each frame is sent to each of them.
    pub fn dests(&self) -> &[SocketAddr] {
        &self.dests
    }

    /// The frames to send, in order, each its own datagram.
    pub fn tx_frames(&self) -> impl Iterator<Item = &[u8]> {
        self.frames.tx_frames()
    }

    /// The CRC-valid frames that came in on this link, in order (for the tlog).
    pub fn rx_frames(&self) -> impl Iterator<Item = &[u8]> {
        self.frames.rx_frames()
    }
}

/// What one station call produced, per link. Reused from call to call.
#[derive(Debug)]
pub struct Output {
    links: [LinkOutput; 2],
}

impl Output {
    /// One link's part.
    pub fn link(&self, kind: LinkKind) -> &LinkOutput {
        &self.links[slot(kind)]
    }

    /// Both links' parts (GCS, then API).
    pub fn links(&self) -> impl Iterator<Item = &LinkOutput> {
        self.links.iter()
    }
}

/// One link and where its replies go.
#[derive(Debug)]
struct Peered {
    link: Link,
    /// Who the link serves: the configured remote, then every sender of a qualifying frame.
    peers: PeerSet<SocketAddr>,
}

/// One live vehicle and its links. See the module docs.
pub struct Station {
    vehicle: Vehicle,
    links: [Peered; 2],
    mission: MissionBroadcast,
    output: Output,
    /// The first tick announces the vehicle (every stream once at vehicle time 0) without
    /// stepping it.
    started: bool,
    /// A SETUP_SIGNING changed the key since the runner last asked.
    key_changed: bool,
}

/// Point `out` at the peers.
fn fill_dests(peers: &PeerSet<SocketAddr>, out: &mut LinkOutput) {
    if let Some(primary) = peers.primary() {
        out.dest = primary;
    }
    out.dests.clear();
    out.dests.push(out.dest);
    out.dests.extend(peers.addrs().filter(|a| *a != out.dest));
}

/// The link's peer changes, at most one line a second.
fn log_peer_changes(kind: LinkKind, peers: &mut PeerSet<SocketAddr>, now_us: u64) {
    if let Some(l) = peers.take_log(now_us) {
        let last = l
            .last_added
            .map(|a| format!(" (latest {a})"))
            .unwrap_or_default();
        tracing::info!(
            "{} link: {} new peer(s){last}, {} expired, {} refused (set full); serving {}",
            link_name(kind),
            l.added,
            l.expired,
            l.refused,
            l.peers
        );
    }
}

impl Station {
    /// A station for `vehicle`, speaking as `config.system_id`, sending to `config`'s remotes
    /// until clients speak. Its local addresses are the caller's business.
    pub fn new(vehicle: Vehicle, config: &VehicleConfig) -> Self {
        let remotes = [config.gcs_remote, config.api_remote];
        Station {
            vehicle,
            links: KINDS.map(|kind| Peered {
                link: Link::new(kind, config.system_id),
                peers: PeerSet::new(remotes[slot(kind)]),
            }),
            mission: MissionBroadcast::default(),
            output: Output {
                links: KINDS.map(|kind| LinkOutput {
                    kind,
                    dest: remotes[slot(kind)],
                    dests: Vec::with_capacity(peers::MAX_PEERS + 1),
                    frames: Outbox::new(),
                }),
            },
            started: false,
            key_changed: false,
        }
    }

    /// One tick. The first call sends every stream once, at vehicle time 0 (a ground station
    /// sees the vehicle at once); every later call steps the vehicle by one step, sends what
    /// changed (mode and arm heartbeats, STATUSTEXTs, mission progress) and the streams due.
    pub fn tick(&mut self) -> &Output {
        self.begin_output();
        if self.started {
            self.vehicle.tick();
            self.relay_vehicle_news();
        }
        self.started = true;
        let now_us = self.vehicle.time_us();
        for (p, out) in self.links.iter_mut().zip(self.output.links.iter_mut()) {
            p.peers.expire(now_us);
            log_peer_changes(out.kind, &mut p.peers, now_us);
            fill_dests(&p.peers, out);
            p.link.poll(now_us, &mut self.vehicle, &mut out.frames);
        }
        &self.output
    }

    /// `datagram` arrived on `link` from `from`: answer it, echo what it changed to the other link
    /// and send whatever it made the vehicle say.
    pub fn on_datagram(&mut self, link: LinkKind, datagram: &[u8], from: SocketAddr) -> &Output {
        self.begin_output();
        let i = slot(link);
        let now_us = self.vehicle.time_us();
        let p = &mut self.links[i];
        let out = &mut self.output.links[i];
        // A qualifying frame makes its sender a peer (before the reply goes out, so the reply
        // reaches it); any accepted frame keeps a peer alive. Garbage, MAVLink 1, foreign or
        // spoofed frames never take the telemetry.
        p.link
            .handle_datagram(datagram, now_us, &mut self.vehicle, &mut out.frames);
        let mut refused = false;
        if p.link.guard().qualified() {
            refused = p.peers.adopt(from, now_us) == Adopted::Full;
        } else if out.frames.rx_frames().next().is_some() {
            p.peers.heard(from, now_us);
        }
        log_peer_changes(link, &mut p.peers, now_us);
        fill_dests(&p.peers, out);
        // A qualifying sender the full set cannot take yet still gets the answers to what it
        // asked (PX4 answers whoever asks); only the telemetry waits for a free slot.
        if refused {
            out.dests.push(from);
        }
        if let Some(key) = p.link.take_key_change() {
            self.on_key_change(i, key);
        }
        self.echo_to_other_link(i);
        self.relay_vehicle_news();
        &self.output
    }

    /// Run both links' transfer timers (mission upload, FTP) on `us` (a monotonic clock the
    /// caller keeps: the wall clock when faster than real time) instead of vehicle time.
    pub fn set_transfer_clock(&mut self, us: u64) {
        for p in self.links.iter_mut() {
            p.link.set_transfer_clock(us);
        }
    }

    /// Send a STATUSTEXT on every link, to every peer (the runner's own news: a tlog that
    /// stopped).
    pub fn announce(&mut self, severity: crate::autopilot::Severity, text: &str) -> &Output {
        self.begin_output();
        for (p, out) in self.links.iter_mut().zip(self.output.links.iter_mut()) {
            p.link.send_statustext(severity, text, &mut out.frames);
        }
        &self.output
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// True once after the log protocol asked for the tlogs to be flushed: the runner flushes
    /// them before the next [`Station::tick`], whose polls answer the list from the files.
    pub fn take_log_flush_request(&mut self) -> bool {
        self.vehicle.take_log_flush_request()
    }

    /// One link (counters, stream intervals).
    pub fn link(&self, kind: LinkKind) -> &Link {
        &self.links[slot(kind)].link
    }

    /// `kind`'s primary peer now (the one heard most recently).
    pub fn peer(&self, kind: LinkKind) -> SocketAddr {
        let p = &self.links[slot(kind)];
        p.peers
            .primary()
            .unwrap_or(self.output.links[slot(kind)].dest)
    }

    /// Every peer `kind`'s frames go to now.
    pub fn peers(&self, kind: LinkKind) -> impl Iterator<Item = SocketAddr> + '_ {
        self.links[slot(kind)].peers.addrs()
    }

    /// Sign and verify on both links with `key` (None: no signing); `clock_base` is the signing
    /// timestamp (10 µs since 2015) at vehicle time 0, from the runner's clock. The GCS link
    /// signs as link id 0, the API link as 1.
    pub fn set_signing(&mut self, key: Option<&SigningKey>, clock_base: u64) {
        for (i, p) in self.links.iter_mut().enumerate() {
            p.link.set_signing(key, i as u8, clock_base);
        }
    }

    /// The signing key with the latest timestamp either link used or accepted (to persist).
    pub fn signing_key(&self) -> Option<SigningKey> {
        let keys = self.links.iter().filter_map(|p| p.link.signing_key());
        keys.reduce(|a, b| if b.timestamp > a.timestamp { b } else { a })
    }

    /// True once after a SETUP_SIGNING changed the key: the runner persists
    /// [`Station::signing_key`].
    pub fn take_key_change(&mut self) -> bool {
        std::mem::take(&mut self.key_changed)
    }

    /// A SETUP_SIGNING on link `from` set `key`: the other link takes it too.
    fn on_key_change(&mut self, from: usize, key: Option<SigningKey>) {
        let other = 1 - from;
        let base = self.links[from].link.guard().clock_base();
        self.links[other]
            .link
            .set_signing(key.as_ref(), other as u8, base);
        self.key_changed = true;
        tracing::warn!(
            "{} link: SETUP_SIGNING {}",
            link_name(KINDS[from]),
            if key.is_some() {
                "set a new signing key; unsigned frames are refused from now on"
            } else {
                "turned signing off"
            }
        );
    }

    /// Empty the output (keeping its buffers) and point each link at its peers.
    fn begin_output(&mut self) {
        for (p, out) in self.links.iter().zip(self.output.links.iter_mut()) {
            out.frames.clear();
            fill_dests(&p.peers, out);
        }
    }

    /// What a datagram on link `from` changed that the other link must hear too: parameter
    /// values (PX4 broadcasts PARAM_VALUE) and the STATUSTEXTs the link answered with.
    fn echo_to_other_link(&mut self, from: usize) {
        let [gcs_out, api_out] = &mut self.output.links;
        let [gcs, api] = &mut self.links;
        let (src, dst, dst_link) = if from == 0 {
            (&*gcs_out, api_out, &mut api.link)
        } else {
            (&*api_out, gcs_out, &mut gcs.link)
        };
        for &p in &src.frames.params_changed {
            dst_link.send_param(p, self.vehicle.params(), &mut dst.frames);
        }
        for (severity, text) in src.frames.shared_texts() {
            dst_link.send_statustext(severity, text, &mut dst.frames);
        }
    }

    /// The vehicle's news to every link: mission progress, a HEARTBEAT when the mode or arm state
    /// changed or it landed, its STATUSTEXTs (also logged). The one place that takes the
    /// vehicle's events.
    fn relay_vehicle_news(&mut self) {
        let Station {
            vehicle,
            links,
            mission,
            output,
            ..
        } = self;
        let events = vehicle.take_events();
        if mission.collect(vehicle, events.mission()) {
            for (p, out) in links.iter_mut().zip(output.links.iter_mut()) {
                mission.send(&mut p.link, &mut out.frames);
            }
        }
        if events.heartbeat_due() {
            for (p, out) in links.iter_mut().zip(output.links.iter_mut()) {
                p.link.send_heartbeat(vehicle.status(), &mut out.frames);
            }
        }
        for (severity, text) in events.texts() {
            for (p, out) in links.iter_mut().zip(output.links.iter_mut()) {
                p.link.send_statustext(severity, text, &mut out.frames);
            }
            tracing::info!("vehicle: {text}");
        }
    }
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::common::*;
    use mavlink::types::CharArray;
    use mavlink::{MavHeader, Message as _, MessageData as _};

    use super::*;
    use crate::link::codec::{self, Body};

    const GCS_REMOTE: ([u8; 4], u16) = ([127, 0, 0, 1], 47_001);
    const API_REMOTE: ([u8; 4], u16) = ([127, 0, 0, 1], 47_002);
    /// A client's address and MAVLink identity (QGC's).
    const CLIENT: ([u8; 4], u16) = ([127, 0, 0, 1], 47_100);
    const CLIENT_ID: (u8, u8) = (255, 190);

    fn station() -> Station {
        let config = VehicleConfig {
            gcs_remote: SocketAddr::from(GCS_REMOTE),
            api_remote: SocketAddr::from(API_REMOTE),
            ..VehicleConfig::default()
        };
        let vehicle = Vehicle::new(None, &config).unwrap_or_else(|e| panic!("{e}"));
        Station::new(vehicle, &config)
    }

    /// `msg` as one MAVLink 2 datagram from the client.
    fn datagram(msg: &MavMessage) -> Vec<u8> {
        let mut v = Vec::new();
        let header = MavHeader {
            system_id: CLIENT_ID.0.into(),
            component_id: CLIENT_ID.1,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut v, header, msg).unwrap_or_else(|e| panic!("{e}"));
        v
    }

    fn command(command: MavCmd, params: [f32; 7]) -> MavMessage {
        let [param1, param2, param3, param4, param5, param6, param7] = params;
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1,
            param2,
            param3,
            param4,
            param5,
            param6,
            param7,
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        })
    }

    /// The (sequence number, message) of every frame `out` sends; each frame is checked to be
    /// ours (sysid 1, compid 1).
    fn sent(out: &LinkOutput) -> Vec<(u8, MavMessage)> {
        let mut v = Vec::new();
        for f in out.tx_frames() {
            codec::decode_datagram(f, |fr| {
                assert_eq!((fr.system_id, fr.component_id), (1, 1));
                if let Body::Message(m) = fr.body {
                    v.push((fr.raw[4], *m));
                }
            });
        }
        v
    }

    fn names(out: &LinkOutput) -> Vec<&'static str> {
        sent(out).iter().map(|(_, m)| m.message_name()).collect()
    }

    fn texts(out: &LinkOutput) -> Vec<String> {
        sent(out)
            .into_iter()
            .filter_map(|(_, m)| match m {
                MavMessage::STATUSTEXT(s) => s.text.to_str().ok().map(str::to_owned),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_first_tick_announces_the_vehicle_on_both_links_to_the_configured_remotes() {
        let mut st = station();
        let out = st.tick();
        for (kind, remote) in [(LinkKind::Gcs, GCS_REMOTE), (LinkKind::Api, API_REMOTE)] {
            let o = out.link(kind);
            assert_eq!(o.dest(), SocketAddr::from(remote));
            let frames = sent(o);
            assert!(
                matches!(&frames[0], (0, MavMessage::HEARTBEAT(_))),
                "{kind:?}: the first frame is a HEARTBEAT with sequence 0: {:?}",
                frames.first()
            );
            let got = names(o);
            for want in [
                "SYS_STATUS",
                "HOME_POSITION",
                "GPS_RAW_INT",
                "ATTITUDE",
                "GLOBAL_POSITION_INT",
                "EXTENDED_SYS_STATE",
            ] {
                assert!(got.contains(&want), "{kind:?}: {want} missing from {got:?}");
            }
            // Sequence numbers 0, 1, 2, ...: one counter per link.
            let seqs: Vec<u8> = frames.iter().map(|(s, _)| *s).collect();
            assert!(seqs.iter().enumerate().all(|(i, s)| usize::from(*s) == i));
            assert_eq!(o.rx_frames().count(), 0);
        }
        assert_eq!(st.vehicle().time_us(), 0, "announced without stepping");
        let out = st.tick();
        assert!(!names(out.link(LinkKind::Gcs)).contains(&"HEARTBEAT"));
        assert_eq!(st.vehicle().time_us(), 1_000, "then one step per tick");
    }

    #[test]
    fn a_parameter_set_on_the_api_link_is_answered_there_and_echoed_on_the_gcs_link() {
        let mut st = station();
        st.tick();
        let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: 7.5,
            target_system: 1,
            target_component: 1,
            param_id: CharArray::from("MIS_TAKEOFF_ALT"),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        let out = st.on_datagram(LinkKind::Api, &datagram(&set), SocketAddr::from(CLIENT));
        for kind in [LinkKind::Api, LinkKind::Gcs] {
            let values: Vec<_> = sent(out.link(kind))
                .into_iter()
                .filter_map(|(_, m)| match m {
                    MavMessage::PARAM_VALUE(p) => Some(p),
                    _ => None,
                })
                .collect();
            assert_eq!(values.len(), 1, "{kind:?}: {values:?}");
            assert_eq!(values[0].param_id.to_str().ok(), Some("MIS_TAKEOFF_ALT"));
            assert_eq!(values[0].param_value, 7.5);
        }
        assert_eq!(out.link(LinkKind::Api).dest(), SocketAddr::from(CLIENT));
        assert_eq!(out.link(LinkKind::Gcs).dest(), SocketAddr::from(GCS_REMOTE));
        assert_eq!(out.link(LinkKind::Api).rx_frames().count(), 1, "logged");
        assert_eq!(out.link(LinkKind::Gcs).rx_frames().count(), 0);
        assert_eq!(
            st.vehicle()
                .params()
                .f(crate::autopilot::Param::MisTakeoffAlt),
            7.5
        );
    }

    #[test]
    fn a_valid_frame_from_a_new_address_moves_the_replies_there_and_garbage_does_not() {
        let mut st = station();
        st.tick();
        let stranger = SocketAddr::from(([127, 0, 0, 1], 47_200));
        let out = st.on_datagram(LinkKind::Gcs, b"\xfd\x09 not a frame at all", stranger);
        assert_eq!(out.link(LinkKind::Gcs).dest(), SocketAddr::from(GCS_REMOTE));
        assert_eq!(out.link(LinkKind::Gcs).rx_frames().count(), 0);
        assert_eq!(
            st.tick().link(LinkKind::Gcs).dest(),
            SocketAddr::from(GCS_REMOTE)
        );
        // A frame with a bad CRC is garbage too.
        let sync = MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            ..TIMESYNC_DATA::DEFAULT
        });
        let mut bad = datagram(&sync);
        let n = bad.len();
        bad[n - 1] ^= 0xff;
        st.on_datagram(LinkKind::Gcs, &bad, stranger);
        assert_eq!(st.peer(LinkKind::Gcs), SocketAddr::from(GCS_REMOTE));
        // A CRC-valid frame: its sender is the peer, the reply goes there, and so do the streams.
        let out = st.on_datagram(LinkKind::Gcs, &datagram(&sync), stranger);
        assert_eq!(out.link(LinkKind::Gcs).dest(), stranger);
        assert_eq!(names(out.link(LinkKind::Gcs)), ["TIMESYNC"]);
        for _ in 0..1_000 {
            let out = st.tick();
            assert_eq!(out.link(LinkKind::Gcs).dest(), stranger);
            assert_eq!(out.link(LinkKind::Api).dest(), SocketAddr::from(API_REMOTE));
        }
    }

    /// `msg` from `sysid`/`compid` as one datagram, MAVLink 2 or 1.
    fn datagram_from(sysid: u8, compid: u8, msg: &MavMessage, v1: bool) -> Vec<u8> {
        let mut v = Vec::new();
        let header = MavHeader {
            system_id: sysid.into(),
            component_id: compid,
            sequence: 0,
        };
        let r = if v1 {
            mavlink::write_v1_msg(&mut v, header, msg)
        } else {
            mavlink::write_v2_msg(&mut v, header, msg)
        };
        r.unwrap_or_else(|e| panic!("{e}"));
        v
    }

    fn gcs_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    /// Issue 13, item 1: no single frame from a new source takes the telemetry away from a
    /// ground station still speaking; junk never becomes a peer; a stranger that does qualify is
    /// served beside the ground station and expires when it falls silent.
    #[test]
    fn a_stray_sender_cannot_take_the_telemetry_from_a_ground_station_still_speaking() {
        let mut st = station();
        st.tick();
        let gcs = SocketAddr::from(CLIENT);
        st.on_datagram(LinkKind::Gcs, &datagram(&gcs_heartbeat()), gcs);
        let attacker = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
        let quad = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            ..match gcs_heartbeat() {
                MavMessage::HEARTBEAT(h) => h,
                _ => unreachable!(),
            }
        });
        let to_other = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 42,
            target_component: 1,
        });
        let junk: Vec<(u16, Vec<u8>)> = vec![
            // MAVLink 1, even a GCS heartbeat.
            (50_001, datagram_from(255, 190, &gcs_heartbeat(), true)),
            // Spoofing our own system id.
            (50_002, datagram_from(1, 190, &gcs_heartbeat(), false)),
            // A broadcast from a non-GCS component.
            (50_003, datagram_from(42, 1, &quad, false)),
            // Addressed to another system.
            (50_004, datagram_from(255, 190, &to_other, false)),
            // Unknown incompatibility flag.
            (50_005, {
                let mut d = datagram(&gcs_heartbeat());
                d[2] = 0x02;
                d
            }),
            // A garbage signature (no key here, so it cannot be checked: handled, no peer).
            (50_006, {
                let mut d = datagram(&gcs_heartbeat());
                d[2] = 0x01;
                let n = d.len() - 2;
                let crc = mavlink::calculate_crc(&d[1..n], HEARTBEAT_DATA::EXTRA_CRC);
                d[n..].copy_from_slice(&crc.to_le_bytes());
                d.extend_from_slice(&[0xA5; 13]);
                d
            }),
        ];
        for (port, d) in &junk {
            st.on_datagram(LinkKind::Gcs, d, attacker(*port));
            for _ in 0..10 {
                let out = st.tick();
                assert_eq!(
                    out.link(LinkKind::Gcs).dest(),
                    gcs,
                    "after the frame from {port}"
                );
            }
        }
        assert!(
            st.peers(LinkKind::Gcs).all(|a| a.port() < 50_000),
            "{:?}",
            st.peers(LinkKind::Gcs).collect::<Vec<_>>()
        );
        // A qualifying stranger is served too, but the ground station keeps its telemetry.
        let stranger = attacker(50_100);
        st.on_datagram(LinkKind::Gcs, &datagram(&gcs_heartbeat()), stranger);
        let out = st.tick();
        let dests = out.link(LinkKind::Gcs).dests().to_vec();
        assert!(
            dests.contains(&gcs) && dests.contains(&stranger),
            "{dests:?}"
        );
        // The ground station keeps speaking at 1 Hz; the stranger falls silent and expires,
        // and so does the configured remote that never spoke.
        for k in 0..8_000 {
            if k % 1_000 == 0 {
                st.on_datagram(LinkKind::Gcs, &datagram(&gcs_heartbeat()), gcs);
            }
            st.tick();
        }
        assert_eq!(st.peers(LinkKind::Gcs).collect::<Vec<_>>(), [gcs]);
        assert_eq!(
            st.peers(LinkKind::Api).collect::<Vec<_>>(),
            [SocketAddr::from(API_REMOTE)],
            "the configured remote stays while nobody else speaks"
        );
    }

    #[test]
    fn a_sender_the_full_peer_set_refuses_still_gets_its_answers_but_no_telemetry() {
        let attacker = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
        let mut st = station();
        st.tick();
        // The configured remote plus three clients still speaking fill the set.
        for port in 50_001..=50_003 {
            st.on_datagram(LinkKind::Api, &datagram(&gcs_heartbeat()), attacker(port));
        }
        assert_eq!(st.peers(LinkKind::Api).count(), peers::MAX_PEERS);
        let late = attacker(50_010);
        let ask = command(
            MavCmd::MAV_CMD_REQUEST_MESSAGE,
            [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let out = st.on_datagram(LinkKind::Api, &datagram(&ask), late);
        let api = out.link(LinkKind::Api);
        assert!(api.dests().contains(&late), "{:?}", api.dests());
        assert!(
            sent(api)
                .iter()
                .any(|(_, m)| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE)),
            "the answer is in the output"
        );
        assert!(!st.peers(LinkKind::Api).any(|a| a == late));
        let out = st.tick();
        assert!(!out.link(LinkKind::Api).dests().contains(&late));
    }

    #[test]
    fn arming_sends_the_new_heartbeat_and_the_statustext_on_both_links() {
        let mut st = station();
        st.tick();
        let arm = command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let out = st.on_datagram(LinkKind::Gcs, &datagram(&arm), SocketAddr::from(CLIENT));
        let acks: Vec<_> = sent(out.link(LinkKind::Gcs))
            .into_iter()
            .filter_map(|(_, m)| match m {
                MavMessage::COMMAND_ACK(a) => Some(a),
                _ => None,
            })
            .collect();
        assert_eq!(acks.len(), 1);
        assert_eq!(acks[0].result, MavResult::MAV_RESULT_ACCEPTED);
        for kind in [LinkKind::Gcs, LinkKind::Api] {
            let armed_heartbeat = sent(out.link(kind)).into_iter().any(|(_, m)| {
                matches!(m, MavMessage::HEARTBEAT(h)
                    if h.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED))
            });
            assert!(armed_heartbeat, "{kind:?}: {:?}", names(out.link(kind)));
            assert_eq!(texts(out.link(kind)), ["Armed"], "{kind:?}");
        }
        assert!(
            names(out.link(LinkKind::Api))
                .iter()
                .all(|n| *n != "COMMAND_ACK")
        );
    }

    /// PX4 sends every STATUSTEXT on every link: a ground station watching learns why an API
    /// client's command was refused.
    #[test]
    fn a_refused_command_s_reason_reaches_both_links() {
        let mut st = station();
        st.tick();
        // Offboard without a setpoint stream: DENIED, with the reason.
        let offboard = command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        let out = st.on_datagram(
            LinkKind::Api,
            &datagram(&offboard),
            SocketAddr::from(CLIENT),
        );
        let api = texts(out.link(LinkKind::Api));
        assert_eq!(api.len(), 1, "{api:?}");
        assert_eq!(texts(out.link(LinkKind::Gcs)), api);
        let ack = sent(out.link(LinkKind::Api))
            .into_iter()
            .find_map(|(_, m)| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            });
        assert_eq!(ack, Some(MavResult::MAV_RESULT_DENIED));
    }

    #[test]
    fn arm_and_takeoff_over_frames_reach_the_takeoff_altitude() {
        let mut st = station();
        st.tick();
        let nan = f32::NAN;
        for msg in [
            command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            command(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [-1.0, 0.0, 0.0, nan, nan, nan, nan],
            ),
        ] {
            st.on_datagram(LinkKind::Api, &datagram(&msg), SocketAddr::from(CLIENT));
        }
        let mut alt_m = 0.0;
        for _ in 0..12_000 {
            for (_, m) in sent(st.tick().link(LinkKind::Gcs)) {
                if let MavMessage::GLOBAL_POSITION_INT(p) = m {
                    alt_m = f64::from(p.relative_alt) * 1e-3;
                }
            }
        }
        let want = st
            .vehicle()
            .params()
            .f(crate::autopilot::Param::MisTakeoffAlt);
        assert!(
            (alt_m - want).abs() < 0.1,
            "GCS sees {alt_m} m, want {want} m"
        );
    }

    /// TIMESYNC and SYSTEM_TIME answer in vehicle time (as PX4 in lockstep does): a client's
    /// clock sync follows the vehicle at any `--speed`.
    #[test]
    fn timesync_and_system_time_are_on_vehicle_time() {
        const START_US: u64 = 1_700_000_000_000_000;
        let config = VehicleConfig {
            gcs_remote: SocketAddr::from(GCS_REMOTE),
            api_remote: SocketAddr::from(API_REMOTE),
            unix_start_us: START_US,
            ..VehicleConfig::default()
        };
        let vehicle = Vehicle::new(None, &config).unwrap_or_else(|e| panic!("{e}"));
        let mut st = Station::new(vehicle, &config);
        let mut unix = Vec::new();
        for _ in 0..3_001 {
            for (_, m) in sent(st.tick().link(LinkKind::Gcs)) {
                if let MavMessage::SYSTEM_TIME(t) = m {
                    unix.push((t.time_unix_usec, t.time_boot_ms));
                }
            }
        }
        assert_eq!(
            unix,
            [
                (START_US, 0),
                (START_US + 1_000_000, 1_000),
                (START_US + 2_000_000, 2_000),
                (START_US + 3_000_000, 3_000)
            ],
            "1 Hz, Unix time = start + vehicle time"
        );
        let sync = MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            ..TIMESYNC_DATA::DEFAULT
        });
        let out = st.on_datagram(LinkKind::Gcs, &datagram(&sync), SocketAddr::from(CLIENT));
        let tc1: Vec<i64> = sent(out.link(LinkKind::Gcs))
            .into_iter()
            .filter_map(|(_, m)| match m {
                MavMessage::TIMESYNC(t) => Some(t.tc1),
                _ => None,
            })
            .collect();
        assert_eq!(tc1, [3_000_000_000], "vehicle time in ns");
    }

    #[test]
    fn a_station_can_move_to_another_thread() {
        fn send<T: Send>() {}
        send::<Station>();
    }

    /// The station is sans-IO: its code (tests aside) names no socket, runtime or clock.
    #[test]
    fn the_station_names_no_socket_runtime_or_clock() {
        let src = include_str!("station.rs");
        let code = &src[..src.find("#[cfg(test)]").unwrap_or(src.len())];
        for word in ["tokio", "UdpSocket", "Instant", "SystemTime", "mavlink::"] {
            let hits: Vec<&str> = code
                .lines()
                .filter(|l| !l.trim_start().starts_with("//") && l.contains(word))
                .collect();
            assert!(hits.is_empty(), "`{word}` in the station: {hits:?}");
        }
    }
}
