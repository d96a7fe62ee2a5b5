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
    frames: Outbox,
}

impl LinkOutput {
    /// Which link.
    pub fn kind(&self) -> LinkKind {
        self.kind
    }

    /// Where this link's frames go: its peer (the last sender of a valid frame, else the
    /// configured remote).
    pub fn dest(&self) -> SocketAddr {
        self.dest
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
    /// The configured remote until a client sends a valid frame; then that client.
    peer: SocketAddr,
    /// The peer has been logged (the first valid frame is logged even from the configured remote).
    announced: bool,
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
                peer: remotes[slot(kind)],
                announced: false,
            }),
            mission: MissionBroadcast::default(),
            output: Output {
                links: KINDS.map(|kind| LinkOutput {
                    kind,
                    dest: remotes[slot(kind)],
                    frames: Outbox::new(),
                }),
            },
            started: false,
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
        p.link
            .handle_datagram(datagram, now_us, &mut self.vehicle, &mut out.frames);
        // Only a datagram with a CRC-valid MAVLink frame makes its sender the peer: garbage
        // cannot hijack the telemetry.
        if out.frames.rx_frames().next().is_some() && (p.peer != from || !p.announced) {
            tracing::info!(
                "{} link: peer {} spoke; replies go there",
                link_name(link),
                from
            );
            p.peer = from;
            p.announced = true;
            out.dest = from;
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

    /// Where `kind`'s frames go now.
    pub fn peer(&self, kind: LinkKind) -> SocketAddr {
        self.links[slot(kind)].peer
    }

    /// Empty the output (keeping its buffers) and point each link at its peer.
    fn begin_output(&mut self) {
        for (p, out) in self.links.iter().zip(self.output.links.iter_mut()) {
            out.frames.clear();
            out.dest = p.peer;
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
    use mavlink::{MavHeader, Message as _};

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
