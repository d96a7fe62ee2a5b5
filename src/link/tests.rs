//! Link protocol tests without sockets: a real autopilot and parameter table behind
//! [`VehicleApi`], datagrams built with the `mavlink` crate as a client would.

use super::*;
use crate::autopilot::FlightMode;
use crate::autopilot::{Autopilot, VehicleView};
use crate::frames::Geodetic;
use mavlink::{MavHeader, MavlinkVersion};
use mission::testutil::{request_int_msg, request_list_msg};

struct TestVehicle {
    ap: Autopilot,
    params: ParamTable,
    status: VehicleStatus,
    view: VehicleView,
    mission: MissionProtocol,
}

impl TestVehicle {
    fn new() -> Self {
        TestVehicle {
            ap: Autopilot::new(Geodetic::default()),
            params: ParamTable::new(),
            status: VehicleStatus {
                custom_mode: FlightMode::Hold.custom_mode(),
                ..Default::default()
            },
            mission: MissionProtocol::new(Peer {
                system_id: 1,
                component_id: 1,
            }),
            view: VehicleView {
                on_ground: true,
                hover_thrust_n: 20.0,
                ..Default::default()
            },
        }
    }
}

impl VehicleApi for TestVehicle {
    fn command(&mut self, cmd: VehicleCommand) -> CommandOutcome {
        let o = self.ap.handle(cmd, &self.view, &self.params);
        self.status.armed = self.ap.armed();
        self.status.custom_mode = self.ap.mode().custom_mode();
        o
    }
    fn params(&self) -> &ParamTable {
        &self.params
    }
    fn set_param(&mut self, p: Param, value: f64) -> Result<ParamValue, ParamError> {
        self.params.set(p, value)
    }
    fn status(&self) -> &VehicleStatus {
        &self.status
    }
    fn mission(&self) -> &MissionProtocol {
        &self.mission
    }
    fn mission_mut(&mut self) -> &mut MissionProtocol {
        &mut self.mission
    }
    fn mission_progress(&self) -> (u16, MissionRunState, bool) {
        self.ap.mission_progress()
    }
}

const GCS: (u8, u8) = (255, 190);

fn datagram(msg: &MavMessage, from: (u8, u8), version: MavlinkVersion) -> Vec<u8> {
    let mut v = Vec::new();
    let h = MavHeader {
        system_id: u32::from(from.0),
        component_id: from.1,
        sequence: 0,
    };
    let _ = match version {
        MavlinkVersion::V2 => mavlink::write_v2_msg(&mut v, h, msg),
        MavlinkVersion::V1 => mavlink::write_v1_msg(&mut v, h, msg),
    };
    v
}

fn replies(out: &Outbox) -> Vec<MavMessage> {
    let mut v = Vec::new();
    for f in out.tx_frames() {
        codec::decode_datagram(f, |fr| {
            assert_eq!(
                (fr.system_id, fr.component_id, fr.version),
                (1, 1, MavlinkVersion::V2)
            );
            if let Body::Message(m) = fr.body {
                v.push(*m);
            }
        });
    }
    v
}

fn command_long(command: MavCmd, params: [f32; 7], target: (u8, u8)) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
        command,
        target_system: target.0,
        target_component: target.1,
        confirmation: 0,
    })
}

fn exchange(
    link: &mut Link,
    v: &mut TestVehicle,
    msg: &MavMessage,
    version: MavlinkVersion,
) -> Vec<MavMessage> {
    let mut out = Outbox::new();
    link.handle_datagram(&datagram(msg, GCS, version), 0, v, &mut out);
    replies(&out)
}

fn acks(msgs: &[MavMessage]) -> Vec<COMMAND_ACK_DATA> {
    msgs.iter()
        .filter_map(|m| {
            if let MavMessage::COMMAND_ACK(a) = m {
                Some(a.clone())
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn arm_is_acked_to_the_sender_for_every_accepted_target_and_duplicates_are_idempotent() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    for target in [(1, 1), (1, 0), (0, 0)] {
        let m = command_long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            target,
        );
        let a = acks(&exchange(&mut link, &mut v, &m, MavlinkVersion::V1));
        assert_eq!(a.len(), 1, "{target:?}");
        assert_eq!(a[0].command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
        assert_eq!(a[0].result, MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!((a[0].target_system, a[0].target_component), GCS);
        assert!(v.ap.armed());
    }
    // Another system's command gets no answer.
    let m = command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7], (2, 1));
    assert!(acks(&exchange(&mut link, &mut v, &m, MavlinkVersion::V2)).is_empty());
    assert!(v.ap.armed());
}

#[test]
fn unknown_commands_and_request_messages_are_unsupported_at_once() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    // MAV_CMD_DO_GRIPPER is known to the dialect but not implemented.
    let m = command_long(MavCmd::MAV_CMD_DO_GRIPPER, [0.0; 7], (1, 1));
    let a = acks(&exchange(&mut link, &mut v, &m, MavlinkVersion::V2));
    assert_eq!(a[0].result, MavResult::MAV_RESULT_UNSUPPORTED);
    // REQUEST_MESSAGE for OBSTACLE_DISTANCE (330): unsupported; 148: ACK + AUTOPILOT_VERSION.
    let m = command_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [
            330.0,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
        ],
        (1, 1),
    );
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!(r.len(), 1);
    let m = command_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [
            148.0,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
        ],
        (1, 1),
    );
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    let av = r.iter().find_map(|m| {
        if let MavMessage::AUTOPILOT_VERSION(a) = m {
            Some(a.clone())
        } else {
            None
        }
    });
    let av = av.unwrap_or_else(|| panic!("no AUTOPILOT_VERSION in {r:?}"));
    assert!(av.capabilities.bits() & 4 != 0, "MISSION_INT");
    assert!(av.capabilities.bits() & 32 != 0, "FTP served");
    assert!(
        av.capabilities.bits() & (16384 | 32768) == 16384 | 32768,
        "fence and rally stored"
    );
    // HOME_POSITION on request.
    let m = command_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [242.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        (1, 0),
    );
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert!(r.iter().any(|m| matches!(m, MavMessage::HOME_POSITION(_))));
}

#[test]
fn set_mode_message_changes_mode_without_an_ack_and_do_set_mode_acks() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    // Position is a stick mode: manual control first (no ACK for MANUAL_CONTROL).
    let sticks = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        z: 500,
        target: 1,
        ..MANUAL_CONTROL_DATA::default()
    });
    assert!(acks(&exchange(&mut link, &mut v, &sticks, MavlinkVersion::V2)).is_empty());
    #[allow(deprecated)]
    let m = MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: FlightMode::Position.custom_mode(),
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    });
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert!(acks(&r).is_empty());
    assert_eq!(v.ap.mode(), FlightMode::Position);
    let m = command_long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 3.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
        (1, 1),
    );
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(v.ap.mode(), FlightMode::Hold);
    // Offboard without a setpoint stream: DENIED with a STATUSTEXT saying why.
    let m = command_long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        (1, 1),
    );
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_DENIED);
    assert!(r.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));
}

/// PARAM_SET of `name` to the wire float `value` declared as `ty`, for (1, 1).
fn param_set(name: &str, value: f32, ty: MavParamType) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: CharArray::from(name),
        param_type: ty,
    })
}

fn param_values(msgs: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
    msgs.iter()
        .filter_map(|m| {
            if let MavMessage::PARAM_VALUE(p) = m {
                Some(p.clone())
            } else {
                None
            }
        })
        .collect()
}

#[test]
fn params_list_read_and_set_bytewise_with_echo_and_refusal() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let n = v.params.len();
    // List: every index once, constant count, paced over polls.
    let m = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    });
    exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    let mut all = Vec::new();
    for t in 0..200 {
        let mut out = Outbox::new();
        link.poll(1_000_000_000 + t, &mut v, &mut out);
        all.extend(param_values(&replies(&out)));
    }
    assert_eq!(all.len(), n);
    for (i, p) in all.iter().enumerate() {
        assert_eq!((p.param_index as usize, p.param_count as usize), (i, n));
    }
    // INT32 bytewise: CTL_TYPE = 2 travels as the float with the bits of 2.
    let r = exchange(
        &mut link,
        &mut v,
        &param_set(
            "CTL_TYPE",
            f32::from_bits(2),
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
        MavlinkVersion::V2,
    );
    let pv = param_values(&r);
    assert_eq!(pv.len(), 1);
    assert_eq!(
        (pv[0].param_value.to_bits(), pv[0].param_type),
        (2, MavParamType::MAV_PARAM_TYPE_INT32)
    );
    assert_eq!(v.params.get(Param::CtlType), ParamValue::Int(2));
    // Invalid: refused, old value echoed, STATUSTEXT.
    let r = exchange(
        &mut link,
        &mut v,
        &param_set(
            "CTL_TYPE",
            f32::from_bits(9),
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
        MavlinkVersion::V2,
    );
    assert_eq!(param_values(&r)[0].param_value.to_bits(), 2);
    assert!(r.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(_))));
    // REAL32 round trip, and a read by name and by index.
    let r = exchange(
        &mut link,
        &mut v,
        &param_set("SIM_MOT1_EFF", 0.95, MavParamType::MAV_PARAM_TYPE_REAL32),
        MavlinkVersion::V2,
    );
    assert_eq!(param_values(&r)[0].param_value, 0.95);
    let read = |name: &str, index: i16| {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 0,
            param_id: CharArray::from(name),
        })
    };
    let r = exchange(
        &mut link,
        &mut v,
        &read("SYS_FAILURE_EN", -1),
        MavlinkVersion::V2,
    );
    let pv = param_values(&r);
    assert_eq!(
        (
            pv[0].param_id.to_str().unwrap_or(""),
            pv[0].param_value.to_bits()
        ),
        ("SYS_FAILURE_EN", 1)
    );
    let r = exchange(
        &mut link,
        &mut v,
        &read("", Param::SimMot1Eff.index() as i16),
        MavlinkVersion::V2,
    );
    assert_eq!(
        param_values(&r)[0].param_id.to_str().unwrap_or(""),
        "SIM_MOT1_EFF"
    );
    // Unknown name: no PARAM_VALUE.
    assert!(
        param_values(&exchange(
            &mut link,
            &mut v,
            &read("NOPE", -1),
            MavlinkVersion::V2
        ))
        .is_empty()
    );
}

#[test]
fn set_message_interval_and_streams_and_mission_list() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    let m = command_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [245.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        (1, 1),
    );
    assert_eq!(
        acks(&exchange(&mut link, &mut v, &m, MavlinkVersion::V2))[0].result,
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(link.scheduler().interval_us(245), Some(100_000));
    let m = command_long(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [12345.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        (1, 1),
    );
    assert_eq!(
        acks(&exchange(&mut link, &mut v, &m, MavlinkVersion::V2))[0].result,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    let mut out = Outbox::new();
    link.poll(0, &mut v, &mut out);
    let r = replies(&out);
    let hb = r.iter().find_map(|m| {
        if let MavMessage::HEARTBEAT(h) = m {
            Some(h.clone())
        } else {
            None
        }
    });
    let hb = hb.unwrap_or_else(|| panic!("no heartbeat"));
    // Hold: PX4's AUTO | GUIDED | STABILIZE | CUSTOM_MODE flags.
    assert_eq!((hb.base_mode.bits(), hb.custom_mode), (29, 0x0304_0000));
    for want in ["D_F", "D_F_HAT", "S_P"] {
        assert!(
            r.iter().any(
                |m| matches!(m, MavMessage::DEBUG_VECT(d) if d.name.to_str().unwrap_or("") == want)
            ),
            "{want}"
        );
    }
    let m = request_list_msg(MavMissionType::MAV_MISSION_TYPE_MISSION);
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    assert!(
        matches!(&r[0], MavMessage::MISSION_COUNT(c) if c.count == 0 && c.target_system == 255)
    );
}

#[test]
fn offboard_type_masks_decode_as_pymavlink_and_mavsdk_send_them() {
    let sp = offboard_setpoint(
        OffboardFrame::LocalNed,
        2552,
        [1.0, 2.0, -3.0],
        [0.0; 3],
        0.5,
        0.0,
    );
    assert_eq!(sp.position, Some(Vector3::new(1.0, 2.0, -3.0)));
    assert_eq!(
        (sp.velocity_ned_mps, sp.yaw_ned_rad, sp.yaw_rate_ned_radps),
        (None, Some(0.5), None)
    );
    let sp = offboard_setpoint(
        OffboardFrame::LocalNed,
        3576,
        [1.0, 2.0, -3.0],
        [0.0; 3],
        0.5,
        0.0,
    );
    assert_eq!(sp.yaw_ned_rad, None);
    let sp = offboard_setpoint(
        OffboardFrame::LocalNed,
        0b1101_1100_0111,
        [9.0; 3],
        [1.0, -1.0, 0.5],
        0.0,
        0.0,
    );
    assert_eq!(
        (sp.position, sp.velocity_ned_mps),
        (None, Some(Vector3::new(1.0, -1.0, 0.5)))
    );
}

#[test]
fn hostile_datagrams_get_no_answer_and_change_nothing() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let mut out = Outbox::new();
    let mut rng = crate::testutil::Lcg(7);
    for i in 0..2000 {
        let len = (i * 37) % 700;
        let d: Vec<u8> = (0..len)
            .map(|_| {
                let r = rng.next();
                if rng.0.is_multiple_of(5) {
                    0xFD
                } else {
                    r as u8
                }
            })
            .collect();
        out.clear();
        link.handle_datagram(&d, i as u64, &mut v, &mut out);
    }
    assert!(!v.ap.armed());
    assert_eq!(v.ap.mode(), FlightMode::Hold);
    assert_eq!(link.stats().rx_datagrams, 2000);
}

#[test]
fn sixteen_character_names_travel_without_a_terminator() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let name = "MPC_Z_VEL_MAX_UP";
    assert_eq!(name.len(), 16);
    let m = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 2.5,
        target_system: 1,
        target_component: 1,
        param_id: CharArray::from(name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    let r = exchange(&mut link, &mut v, &m, MavlinkVersion::V2);
    let pv = param_values(&r);
    assert_eq!(pv.len(), 1);
    assert_eq!(pv[0].param_id.to_str().unwrap_or(""), name);
    assert_eq!(pv[0].param_value, 2.5);
    assert_eq!(v.params.f(Param::MpcZVelMaxUp), 2.5);
}

/// Fence and rally are advertised, so QGC transfers them on connect: a fence polygon uploaded
/// through the link is stored apart from the mission and comes back on download.
#[test]
fn fence_and_rally_lists_round_trip_through_the_link() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let count = mission::testutil::count_msg(1, fence);
    let r = exchange(&mut link, &mut v, &count, MavlinkVersion::V2);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_REQUEST_INT(q)] if q.seq == 0 && q.mission_type == fence),
        "{r:?}"
    );
    // MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001), 4 vertices, frame GLOBAL (0).
    let item = MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: 4.0,
        x: 473_977_420,
        y: 85_455_940,
        seq: 0,
        command: MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        mission_type: fence,
        ..MISSION_ITEM_INT_DATA::DEFAULT
    });
    let r = exchange(&mut link, &mut v, &item, MavlinkVersion::V2);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED && a.mission_type == fence),
        "{r:?}"
    );
    let list = |t| request_list_msg(t);
    let r = exchange(&mut link, &mut v, &list(fence), MavlinkVersion::V2);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_COUNT(c)] if c.count == 1 && c.mission_type == fence),
        "{r:?}"
    );
    let r = exchange(
        &mut link,
        &mut v,
        &list(MavMissionType::MAV_MISSION_TYPE_MISSION),
        MavlinkVersion::V2,
    );
    assert!(
        matches!(&r[..], [MavMessage::MISSION_COUNT(c)] if c.count == 0),
        "the mission is untouched: {r:?}"
    );
    let r = exchange(
        &mut link,
        &mut v,
        &list(MavMissionType::MAV_MISSION_TYPE_RALLY),
        MavlinkVersion::V2,
    );
    assert!(
        matches!(&r[..], [MavMessage::MISSION_COUNT(c)] if c.count == 0 && c.mission_type == MavMissionType::MAV_MISSION_TYPE_RALLY),
        "{r:?}"
    );
    let req = request_int_msg(0, fence);
    let r = exchange(&mut link, &mut v, &req, MavlinkVersion::V2);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_ITEM_INT(i)] if i.x == 473_977_420 && i.param1 == 4.0 && i.mission_type == fence),
        "{r:?}"
    );
}

/// STATUSTEXT frames joined as a receiver joins them: by `id`, in `chunk_seq` order, up to the
/// chunk that ends in a NUL; a frame with `id` 0 stands alone.
fn statustexts(msgs: &[MavMessage]) -> Vec<String> {
    let mut done = Vec::new();
    let mut open: Option<(u16, u8, Vec<u8>)> = None;
    for m in msgs {
        let MavMessage::STATUSTEXT(s) = m else {
            continue;
        };
        let bytes: Vec<u8> = s.text.iter().copied().take_while(|b| *b != 0).collect();
        let last = bytes.len() < STATUSTEXT_LEN;
        if s.id == 0 {
            done.push(String::from_utf8(bytes).unwrap_or_default());
            continue;
        }
        let (id, next, mut acc) = open.take().unwrap_or((s.id, 0, Vec::new()));
        assert_eq!(
            (s.id, s.chunk_seq),
            (id, next),
            "chunks in order under one id"
        );
        acc.extend(bytes);
        if last {
            done.push(String::from_utf8(acc).unwrap_or_default());
        } else {
            open = Some((id, next + 1, acc));
        }
    }
    assert!(open.is_none(), "an unfinished chunked text");
    done
}

#[test]
fn every_autopilot_severity_keeps_its_number_on_the_wire() {
    use Severity::*;
    for s in [
        Emergency, Alert, Critical, Error, Warning, Notice, Info, Debug,
    ] {
        assert_eq!(mav_severity(s) as u8, s.level(), "{s:?}");
    }
}

#[test]
fn long_statustexts_go_as_chunks_that_join_to_the_whole_text() {
    let mut link = Link::new(LinkKind::Gcs, 1);
    let short = "Takeoff denied: vehicle crashed";
    let long = "PARAM_SET refused: CTL_TYPE: 7 is out of range [0, 3], and this sentence runs past one frame";
    let exact: String = "0123456789".repeat(10);
    let mut out = Outbox::new();
    for t in [short, long, exact.as_str(), long] {
        link.send_statustext(Severity::Warning, t, &mut out);
    }
    let msgs = replies(&out);
    let frames: Vec<_> = msgs
        .iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(s) => Some((s.id, s.chunk_seq)),
            _ => None,
        })
        .collect();
    // One frame with id 0; 2 chunks; 3 (the last empty, to end a text of exactly 100 bytes); 2
    // under a new id.
    assert_eq!(frames.len(), 1 + 2 + 3 + 2);
    assert_eq!(frames[0], (0, 0));
    let ids = [frames[1].0, frames[3].0, frames[6].0];
    assert!(ids.iter().all(|id| *id != 0), "{frames:?}");
    assert!(
        ids[0] != ids[1] && ids[1] != ids[2],
        "a new id per text: {frames:?}"
    );
    assert_eq!(
        statustexts(&msgs),
        vec![short.to_string(), long.to_string(), exact, long.to_string()]
    );
}

#[test]
fn a_param_set_with_the_other_type_is_read_by_the_declared_type_and_a_refusal_says_so() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    // An INT32 parameter sent as REAL32 2.0 (pymavlink's default type): read as the float 2.
    let r = exchange(
        &mut link,
        &mut v,
        &param_set("CTL_TYPE", 2.0, MavParamType::MAV_PARAM_TYPE_REAL32),
        MavlinkVersion::V2,
    );
    assert_eq!(v.params.get(Param::CtlType), ParamValue::Int(2));
    assert_eq!(
        param_values(&r)[0].param_value.to_bits(),
        2,
        "echo bytewise"
    );
    // A REAL32 parameter sent as INT32 with the float 4.0: its bits read as an integer, far out
    // of range: refused, old value echoed, and the STATUSTEXT says why in full.
    let before = v.params.get(Param::MpcXyCruise);
    let r = exchange(
        &mut link,
        &mut v,
        &param_set("MPC_XY_CRUISE", 4.0, MavParamType::MAV_PARAM_TYPE_INT32),
        MavlinkVersion::V2,
    );
    assert_eq!(v.params.get(Param::MpcXyCruise), before);
    assert_eq!(
        f64::from(param_values(&r)[0].param_value),
        before.as_f64(),
        "old value echoed"
    );
    let texts = statustexts(&r);
    assert_eq!(texts.len(), 1, "{texts:?}");
    assert!(
        texts[0].contains("1082130432 is out of range [0.5, 20]")
            && texts[0].contains("MPC_XY_CRUISE is REAL32"),
        "{texts:?}"
    );
}

/// A refused MISSION_COUNT (another sender while an upload runs, or a COUNT for another
/// vehicle) must not take the upload's polling away from its uploader: the stalled upload is
/// still re-requested and then cancelled, and the protocol is free again.
#[test]
fn a_refused_mission_count_does_not_wedge_the_upload_in_progress() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let uploader = (200, 190);
    let count = |target_system: u8| {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 2,
            target_system,
            target_component: 1,
            ..MISSION_COUNT_DATA::DEFAULT
        })
    };
    let send = |link: &mut Link, v: &mut TestVehicle, m: &MavMessage, from, now_us| {
        let mut out = Outbox::new();
        link.handle_datagram(&datagram(m, from, MavlinkVersion::V2), now_us, v, &mut out);
        replies(&out)
    };
    let r = send(&mut link, &mut v, &count(1), uploader, 0);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_REQUEST_INT(q)] if q.seq == 0 && q.target_system == 200),
        "{r:?}"
    );
    let r = send(&mut link, &mut v, &count(1), GCS, 1_000);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_DENIED && a.target_system == 255),
        "{r:?}"
    );
    send(&mut link, &mut v, &count(2), GCS, 2_000);
    // The uploader goes silent: re-requests to it, then OPERATION_CANCELLED, within 3 s.
    let mut to_uploader = Vec::new();
    for k in 1..=60u64 {
        let mut out = Outbox::new();
        link.poll(k * 50_000, &mut v, &mut out);
        to_uploader.extend(replies(&out).into_iter().filter(|m| match m {
            MavMessage::MISSION_REQUEST_INT(q) => q.target_system == 200,
            MavMessage::MISSION_ACK(a) => a.target_system == 200,
            _ => false,
        }));
    }
    let requests = to_uploader
        .iter()
        .filter(|m| matches!(m, MavMessage::MISSION_REQUEST_INT(q) if q.seq == 0))
        .count();
    assert!(requests >= 2, "{to_uploader:?}");
    assert!(
        matches!(to_uploader.last(), Some(MavMessage::MISSION_ACK(a)) if a.mavtype == MavMissionResult::MAV_MISSION_OPERATION_CANCELLED),
        "{to_uploader:?}"
    );
    // Free again: the other sender's upload starts.
    let r = send(&mut link, &mut v, &count(1), GCS, 3_100_000);
    assert!(
        matches!(&r[..], [MavMessage::MISSION_REQUEST_INT(q)] if q.seq == 0 && q.target_system == 255),
        "{r:?}"
    );
}

mod protocol;

/// Issue 13, item 6: SET_MESSAGE_INTERVAL at its lower bound (1 ms, one per tick) for every
/// stream cannot flood the link: 10 s of vehicle time stay within the transmit budget, and the
/// HEARTBEAT still goes out at 1 Hz.
#[test]
fn every_stream_at_1_khz_stays_within_the_link_s_transmit_budget() {
    use crate::link::guard::{TX_BURST_BYTES, TX_BYTES_PER_S};
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Gcs, 1);
    let ids = (0..400u32).filter(|id| *id != telemetry::id::HEARTBEAT);
    for id in ids {
        let set = command_long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, 1000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            (1, 1),
        );
        exchange(&mut link, &mut v, &set, MavlinkVersion::V2);
    }
    let mut bytes = 0usize;
    let mut heartbeats = 0;
    let mut out = Outbox::new();
    for k in 0..10_000u64 {
        out.clear();
        link.poll(k * 1_000, &mut v, &mut out);
        for f in out.tx_frames() {
            bytes += f.len();
            heartbeats += usize::from(f[7] == 0 && f[8] == 0 && f[9] == 0);
        }
    }
    let cap = (TX_BYTES_PER_S * 10 + TX_BURST_BYTES) as usize + 300;
    assert!(bytes <= cap, "{bytes} B in 10 s > {cap}");
    assert!(
        bytes >= (TX_BYTES_PER_S * 9) as usize,
        "{bytes}: the streams use the budget"
    );
    assert!((10..=11).contains(&heartbeats), "{heartbeats} heartbeats");
    assert!(link.guard().stats().tx_throttled > 100_000);
}

/// Issue 11: faster than real time the default streams fit the client's wall-clock budget. At
/// speed 200 (a 1 ms tick every 5 us of wall time) 10 s of vehicle time (50 ms of wall time)
/// send at most WALL_STREAM_BYTES_PER_S * 50 ms plus a burst, every heartbeat still goes out at
/// 1 Hz of vehicle time, and the skipped messages are counted; at speed 4 nothing is skipped.
#[test]
fn faster_than_real_time_the_streams_fit_the_wall_clock_budget() {
    use crate::link::WALL_STREAM_BYTES_PER_S;
    let run = |wall_per_tick_us: u64| {
        let mut v = TestVehicle::new();
        let mut link = Link::new(LinkKind::Api, 1);
        let (mut bytes, mut heartbeats, mut homes) = (0usize, 0, 0);
        let mut out = Outbox::new();
        for k in 0..10_000u64 {
            out.clear();
            link.set_transfer_clock(k * wall_per_tick_us);
            link.poll(k * 1_000, &mut v, &mut out);
            for f in out.tx_frames() {
                bytes += f.len();
                heartbeats += usize::from(f[7] == 0 && f[8] == 0 && f[9] == 0);
                homes += usize::from(f[7] == 242 && f[8] == 0 && f[9] == 0);
            }
        }
        assert_eq!(homes, 5, "HOME_POSITION at 0.5 Hz for 10 s, never thinned");
        (bytes, heartbeats, link.wall_throttled())
    };
    let (bytes, heartbeats, skipped) = run(5);
    let cap = (WALL_STREAM_BYTES_PER_S / 20) as usize + 2_048 + 300;
    assert!(bytes <= cap, "{bytes} B in 50 ms of wall time > {cap}");
    assert!(bytes >= cap / 2, "{bytes} B: the streams use the budget");
    assert!((10..=11).contains(&heartbeats), "{heartbeats} heartbeats");
    assert!(skipped > 1_000, "{skipped} skipped");
    let (bytes4, heartbeats4, skipped4) = run(250);
    assert_eq!(skipped4, 0, "speed 4: nothing skipped ({bytes4} B)");
    assert!((10..=11).contains(&heartbeats4));
}

fn attitude_target_msg(mask: u8, q: [f32; 4], rates: [f32; 3], thrust: f32) -> MavMessage {
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        time_boot_ms: 0,
        q,
        body_roll_rate: rates[0],
        body_pitch_rate: rates[1],
        body_yaw_rate: rates[2],
        thrust,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::from_bits_truncate(mask),
        thrust_body: [0.0, 0.0, -0.25],
    })
}

#[test]
fn set_attitude_target_type_masks_decode_as_px4_reads_them() {
    let decode = |m: &MavMessage| match m {
        MavMessage::SET_ATTITUDE_TARGET(d) => super::attitude_setpoint(d),
        _ => unreachable!(),
    };
    let q = [0.9, 0.1, -0.2, 0.3];
    // MAVSDK set_attitude: rates ignored.
    let a = decode(&attitude_target_msg(7, q, [1.0, 2.0, 3.0], 0.6));
    assert_eq!(a.q_ned.map(|q| q.map(|c| c as f32)), Some(q));
    assert_eq!(a.body_rates_frd_radps, [None; 3]);
    assert!((a.thrust.unwrap_or_default() - 0.6).abs() < 1e-6);
    // MAVSDK set_attitude_rate: attitude ignored; THROTTLE_IGNORE.
    let a = decode(&attitude_target_msg(128 | 64, q, [1.0, 2.0, 3.0], 0.6));
    assert_eq!(a.q_ned, None);
    assert_eq!(a.body_rates_frd_radps, [Some(1.0), Some(2.0), Some(3.0)]);
    assert_eq!(a.thrust, None);
    // THRUST_BODY_SET: the thrust is -thrust_body[2]; a yaw rate kept as feed-forward.
    let a = decode(&attitude_target_msg(32 | 3, q, [1.0, 2.0, 3.0], 0.9));
    assert_eq!(a.body_rates_frd_radps, [None, None, Some(3.0)]);
    assert!((a.thrust.unwrap_or_default() - 0.25).abs() < 1e-6);
    // A NaN quaternion is no attitude.
    let a = decode(&attitude_target_msg(7, [f32::NAN; 4], [0.0; 3], 0.5));
    assert_eq!(a.q_ned, None);
}

#[test]
fn manual_control_and_attitude_streams_open_their_modes() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    let set_mode = |main: f32| {
        command_long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, main, 0.0, 0.0, 0.0, 0.0, 0.0],
            (1, 1),
        )
    };
    let r = exchange(&mut link, &mut v, &set_mode(2.0), MavlinkVersion::V2);
    assert_eq!(
        acks(&r)[0].result,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED
    );
    let sticks = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        z: 500,
        target: 1,
        ..MANUAL_CONTROL_DATA::default()
    });
    // Another vehicle's sticks are not ours.
    let other = MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        z: 500,
        target: 2,
        ..MANUAL_CONTROL_DATA::default()
    });
    exchange(&mut link, &mut v, &other, MavlinkVersion::V2);
    assert!(!v.ap.manual_control_present());
    assert!(acks(&exchange(&mut link, &mut v, &sticks, MavlinkVersion::V2)).is_empty());
    let r = exchange(&mut link, &mut v, &set_mode(7.0), MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(v.ap.mode(), FlightMode::Stabilized);
    // Offboard: refused without a stream, taken with an attitude stream.
    let r = exchange(&mut link, &mut v, &set_mode(6.0), MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_DENIED);
    let level = attitude_target_msg(7, [1.0, 0.0, 0.0, 0.0], [0.0; 3], 0.0);
    assert!(acks(&exchange(&mut link, &mut v, &level, MavlinkVersion::V2)).is_empty());
    // (Another command first: the same one again at once is a resend, answered as before.)
    let arm = command_long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        (1, 1),
    );
    let r = exchange(&mut link, &mut v, &arm, MavlinkVersion::V2);
    assert_eq!(
        acks(&r)[0].result,
        MavResult::MAV_RESULT_ACCEPTED,
        "armed in Stabilized"
    );
    let r = exchange(&mut link, &mut v, &set_mode(6.0), MavlinkVersion::V2);
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(v.ap.mode(), FlightMode::Offboard);
}

#[test]
fn follow_target_reports_reach_the_follow_me_estimator_in_its_mode() {
    let mut v = TestVehicle::new();
    let mut link = Link::new(LinkKind::Api, 1);
    // 20 m north of home at home altitude, moving north at 2 m/s.
    let home = v.ap.home();
    let lon = (home.lon_deg * 1e7).round() as i32;
    let report = |lat: i32, alt: f32| {
        MavMessage::FOLLOW_TARGET(FOLLOW_TARGET_DATA {
            timestamp: 1000,
            est_capabilities: 1,
            lat,
            lon,
            alt,
            vel: [2.0, 0.0, 0.0],
            attitude_q: [1.0, f32::NAN, f32::NAN, f32::NAN],
            ..FOLLOW_TARGET_DATA::default()
        })
    };
    let north_20m =
        ((home.lat_deg + (20.0f64 / crate::frames::EARTH_RADIUS_M).to_degrees()) * 1e7).round();
    let home_alt = home.alt_amsl_m as f32;
    // Outside the mode: no ACK, not used.
    assert!(
        acks(&exchange(
            &mut link,
            &mut v,
            &report(north_20m as i32, home_alt),
            MavlinkVersion::V2
        ))
        .is_empty()
    );
    let r = exchange(
        &mut link,
        &mut v,
        &command_long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, 8.0, 0.0, 0.0, 0.0, 0.0],
            (1, 1),
        ),
        MavlinkVersion::V2,
    );
    assert_eq!(acks(&r)[0].result, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(v.ap.mode(), FlightMode::FollowTarget);
    assert!(v.ap.follow_state().estimate(0).is_none());
    // MAVSDK's unset latitude (INT32_MIN) with a NaN altitude: velocity only, no target.
    exchange(
        &mut link,
        &mut v,
        &report(i32::MIN, f32::NAN),
        MavlinkVersion::V2,
    );
    assert!(v.ap.follow_state().estimate(0).is_none());
    v.view.time_us = 1_000_000;
    assert!(
        acks(&exchange(
            &mut link,
            &mut v,
            &report(north_20m as i32, home_alt),
            MavlinkVersion::V2
        ))
        .is_empty()
    );
    let est = v.ap.follow_state().estimate(1_000_000).expect("a target");
    assert!(
        (est.pos_ned_m - nalgebra::Vector3::new(20.0, 0.0, 0.0)).norm() < 0.05,
        "{est:?}"
    );
    assert_eq!(est.vel_ned_mps, nalgebra::Vector3::new(2.0, 0.0, 0.0));
}
