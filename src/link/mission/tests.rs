//! Tests of the protocol state machine: uploads, downloads, lists, peers, set-current.

#![allow(deprecated)]

use super::testutil::*;
use super::*;
use crate::autopilot::mission_exec::MissionRunState;
use crate::plan::cmd;
use crate::testutil::mavsdk_mission as mission;
use mavlink::dialects::common::{
    MISSION_CLEAR_ALL_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA, MISSION_REQUEST_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA, MISSION_SET_CURRENT_DATA, MavCmd,
    MavFrame,
};

#[test]
fn upload_requests_every_item_then_acks_and_stores_verbatim() {
    let mut p = MissionProtocol::new(VEHICLE);
    let items = mission(4);
    let out = upload(&mut p, 0, GCS, &items, T_MISSION);
    assert_eq!(requested(&out), (0..8).collect::<Vec<u16>>());
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            T_MISSION,
            GCS.system_id
        )]
    );
    assert!(
        matches!(out.last(), Some(MavMessage::MISSION_ACK(_))),
        "ACK only after the last item"
    );
    assert!(crate::plan::items_bitwise_eq(p.mission(), &items));
    assert!(p.mission()[1].z.is_nan() && p.mission()[0].params[3].is_nan());
    assert_eq!(
        p.take_events(),
        vec![MissionEvent::Replaced {
            mission_type: MissionType::Mission,
            count: 8
        }]
    );
    assert_eq!(p.generation(), 1);
    assert_eq!(p.transfer_state(), TransferState::Idle);
    let MavMessage::MISSION_CURRENT(c) = p.mission_current() else {
        unreachable!()
    };
    assert_eq!(
        (c.seq, c.total, c.mission_state),
        (0, 8, MissionState::MISSION_STATE_NOT_STARTED)
    );
}

#[test]
fn lost_item_is_re_requested_every_250_ms() {
    let mut p = MissionProtocol::new(VEHICLE);
    let items = mission(1);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(2, T_MISSION), &mut out);
    p.handle(10_000, GCS, &item_msg(0, &items[0], T_MISSION), &mut out);
    out.clear();
    // Item 1 is lost. Nothing before the timeout, a resend after it.
    p.poll(10_000 + ITEM_TIMEOUT_US - 1, &mut out);
    assert!(out.is_empty());
    p.poll(10_000 + ITEM_TIMEOUT_US, &mut out);
    assert_eq!(requested(&out), vec![1]);
    p.poll(10_000 + 2 * ITEM_TIMEOUT_US, &mut out);
    assert_eq!(requested(&out), vec![1, 1]);
    out.clear();
    p.handle(600_000, GCS, &item_msg(1, &items[1], T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            T_MISSION,
            GCS.system_id
        )]
    );
    assert!(crate::plan::items_bitwise_eq(p.mission(), &items));
}

#[test]
fn lost_first_request_and_repeated_count_restart_cleanly() {
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(2, T_MISSION), &mut out);
    p.handle(500_000, GCS, &count_msg(2, T_MISSION), &mut out);
    assert_eq!(requested(&out), vec![0, 0]);
    assert_eq!(
        p.transfer_state(),
        TransferState::Uploading {
            peer: GCS,
            mission_type: MissionType::Mission,
            count: 2,
            next_seq: 0
        }
    );
}

#[test]
fn silent_uploader_is_abandoned_after_five_retries_and_old_plan_kept() {
    let mut p = MissionProtocol::new(VEHICLE);
    let old = mission(1);
    upload(&mut p, 0, GCS, &old, T_MISSION);
    p.take_events();
    let mut out = Vec::new();
    p.handle(1_000_000, GCS, &count_msg(3, T_MISSION), &mut out);
    out.clear();
    let mut t = 1_000_000;
    for _ in 0..40 {
        t += 50_000;
        p.poll(t, &mut out);
    }
    assert_eq!(requested(&out), vec![0; MAX_RETRIES as usize]);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
            T_MISSION,
            GCS.system_id
        )]
    );
    assert_eq!(p.transfer_state(), TransferState::Idle);
    assert!(crate::plan::items_bitwise_eq(p.mission(), &old));
    assert_eq!(
        p.take_events(),
        vec![MissionEvent::UploadFailed {
            mission_type: MissionType::Mission,
            result: MavMissionResult::MAV_MISSION_OPERATION_CANCELLED
        }]
    );
    // A late item after the abandonment is an error, not a silent success.
    out.clear();
    p.handle(t + 1, GCS, &item_msg(0, &old[0], T_MISSION), &mut out);
    assert_eq!(acks(&out)[0].0, MavMissionResult::MAV_MISSION_ERROR);
}

#[test]
fn duplicated_items_are_dropped_and_the_next_re_requested() {
    let mut p = MissionProtocol::new(VEHICLE);
    let items = mission(2);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(4, T_MISSION), &mut out);
    p.handle(1, GCS, &item_msg(0, &items[0], T_MISSION), &mut out);
    p.handle(2, GCS, &item_msg(0, &items[0], T_MISSION), &mut out);
    p.handle(3, GCS, &item_msg(1, &items[1], T_MISSION), &mut out);
    p.handle(4, GCS, &item_msg(1, &items[1], T_MISSION), &mut out);
    p.handle(5, GCS, &item_msg(2, &items[2], T_MISSION), &mut out);
    p.handle(6, GCS, &item_msg(3, &items[3], T_MISSION), &mut out);
    assert_eq!(requested(&out), vec![0, 1, 1, 2, 2, 3]);
    assert_eq!(acks(&out).len(), 1);
    assert!(crate::plan::items_bitwise_eq(p.mission(), &items));
    // Our ACK was lost: the resent last item is ACKed again; the list is unchanged.
    out.clear();
    p.handle(1_000, GCS, &item_msg(3, &items[3], T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            T_MISSION,
            GCS.system_id
        )]
    );
    assert_eq!(p.generation(), 1);
}

#[test]
fn wrong_sequence_re_requests_and_seq_past_count_is_invalid_sequence() {
    let mut p = MissionProtocol::new(VEHICLE);
    let items = mission(2);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(4, T_MISSION), &mut out);
    p.handle(1, GCS, &item_msg(0, &items[0], T_MISSION), &mut out);
    p.handle(2, GCS, &item_msg(2, &items[2], T_MISSION), &mut out);
    assert_eq!(
        requested(&out),
        vec![0, 1, 1],
        "item 2 while expecting 1: dropped, 1 re-requested"
    );
    assert!(acks(&out).is_empty());
    out.clear();
    p.handle(3, GCS, &item_msg(9, &items[1], T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            T_MISSION,
            GCS.system_id
        )]
    );
    assert_eq!(p.transfer_state(), TransferState::Idle);
    assert!(
        p.mission().is_empty(),
        "failed upload leaves the old (empty) plan"
    );
}

#[test]
fn count_zero_clears_and_acks() {
    let mut p = MissionProtocol::new(VEHICLE);
    upload(&mut p, 0, GCS, &mission(2), T_MISSION);
    p.take_events();
    let mut out = Vec::new();
    p.handle(10, GCS, &count_msg(0, T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            T_MISSION,
            GCS.system_id
        )]
    );
    assert!(requested(&out).is_empty());
    assert!(p.mission().is_empty());
    assert_eq!(
        p.take_events(),
        vec![MissionEvent::Cleared {
            mission_type: MissionType::Mission
        }]
    );
    let MavMessage::MISSION_CURRENT(c) = p.mission_current() else {
        unreachable!()
    };
    assert_eq!(
        (c.total, c.mission_state),
        (u16::MAX, MissionState::MISSION_STATE_NO_MISSION)
    );
}

#[test]
fn download_round_trip_equals_upload_by_int_and_by_legacy_request() {
    let mut p = MissionProtocol::new(VEHICLE);
    let items = mission(4);
    upload(&mut p, 0, GCS, &items, T_MISSION);
    assert!(crate::plan::items_bitwise_eq(
        &download(&mut p, GCS, T_MISSION, false),
        &items
    ));
    assert!(
        crate::plan::items_bitwise_eq(&download(&mut p, QGC, T_MISSION, true), &items),
        "legacy MISSION_REQUEST answered with ITEM_INT"
    );
    // Past the end.
    let mut out = Vec::new();
    p.handle(0, GCS, &request_int_msg(8, T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_INVALID_SEQUENCE,
            T_MISSION,
            GCS.system_id
        )]
    );
    // Empty list: count 0.
    assert!(download(&mut p, GCS, MavMissionType::MAV_MISSION_TYPE_RALLY, false).is_empty());
}

#[test]
fn fence_and_rally_are_separate_lists_and_mission_type_is_echoed() {
    let mut p = MissionProtocol::new(VEHICLE);
    let fence_t = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let rally_t = MavMissionType::MAV_MISSION_TYPE_RALLY;
    let vertex = |lat: i32, lon: i32| MissionItem {
        command: cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        frame: 0,
        params: [3.0, 0.0, 0.0, 0.0],
        x: lat,
        y: lon,
        z: 0.0,
        autocontinue: 1,
        current: 0,
    };
    let fence = vec![
        vertex(473_970_000, 85_450_000),
        vertex(473_990_000, 85_450_000),
        vertex(473_990_000, 85_470_000),
    ];
    let rally = vec![MissionItem {
        command: cmd::NAV_RALLY_POINT,
        frame: 3,
        params: [0.0; 4],
        x: 473_980_000,
        y: 85_460_000,
        z: 20.0,
        autocontinue: 1,
        current: 0,
    }];
    let mission_items = mission(1);
    upload(&mut p, 0, GCS, &mission_items, T_MISSION);
    let out = upload(&mut p, 100_000, GCS, &fence, fence_t);
    assert!(out.iter().all(|m| match m {
        MavMessage::MISSION_REQUEST_INT(r) => r.mission_type == fence_t,
        MavMessage::MISSION_ACK(a) => a.mission_type == fence_t,
        _ => false,
    }));
    let out = upload(&mut p, 200_000, GCS, &rally, rally_t);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            rally_t,
            GCS.system_id
        )]
    );
    assert_eq!(download(&mut p, GCS, fence_t, false), fence);
    assert_eq!(download(&mut p, GCS, rally_t, false), rally);
    assert!(crate::plan::items_bitwise_eq(
        &download(&mut p, GCS, T_MISSION, false),
        &mission_items
    ));
    // Clear only the fence; then clear all (type 255 echoed).
    let mut out = Vec::new();
    p.handle(0, GCS, &clear_msg(fence_t), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            fence_t,
            GCS.system_id
        )]
    );
    assert!(
        p.items(MissionType::Fence).is_empty()
            && p.items(MissionType::Rally).len() == 1
            && p.mission().len() == 2
    );
    out.clear();
    let all = MavMissionType::MAV_MISSION_TYPE_ALL;
    p.handle(0, GCS, &clear_msg(all), &mut out);
    assert_eq!(
        acks(&out),
        vec![(MavMissionResult::MAV_MISSION_ACCEPTED, all, GCS.system_id)]
    );
    assert!(p.items(MissionType::Rally).is_empty() && p.mission().is_empty());
    // ALL is not a list to upload or download.
    out.clear();
    p.handle(0, GCS, &count_msg(2, all), &mut out);
    assert_eq!(
        acks(&out),
        vec![(MavMissionResult::MAV_MISSION_ERROR, all, GCS.system_id)]
    );
}

#[test]
fn second_peer_is_denied_while_an_upload_runs() {
    let mut p = MissionProtocol::new(VEHICLE);
    let items = mission(1);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(2, T_MISSION), &mut out);
    out.clear();
    p.handle(1, QGC, &count_msg(5, T_MISSION), &mut out);
    p.handle(2, QGC, &clear_msg(T_MISSION), &mut out);
    p.handle(3, QGC, &item_msg(0, &items[0], T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![
            (
                MavMissionResult::MAV_MISSION_DENIED,
                T_MISSION,
                QGC.system_id
            );
            3
        ]
    );
    out.clear();
    p.handle(4, GCS, &item_msg(0, &items[0], T_MISSION), &mut out);
    p.handle(5, GCS, &item_msg(1, &items[1], T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(
            MavMissionResult::MAV_MISSION_ACCEPTED,
            T_MISSION,
            GCS.system_id
        )]
    );
    // A GCS cancel ends its own upload.
    out.clear();
    p.handle(6, GCS, &count_msg(3, T_MISSION), &mut out);
    p.handle(
        7,
        GCS,
        &ack_msg(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, T_MISSION),
        &mut out,
    );
    assert_eq!(p.transfer_state(), TransferState::Idle);
    assert_eq!(p.mission().len(), 2);
}

#[test]
fn partial_list_transfers_are_answered_unsupported() {
    use mavlink::dialects::common::{
        MISSION_REQUEST_PARTIAL_LIST_DATA, MISSION_WRITE_PARTIAL_LIST_DATA,
    };
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    p.handle(
        0,
        GCS,
        &MavMessage::MISSION_WRITE_PARTIAL_LIST(MISSION_WRITE_PARTIAL_LIST_DATA {
            start_index: 0,
            end_index: 2,
            target_system: 1,
            target_component: 1,
            mission_type: fence,
        }),
        &mut out,
    );
    p.handle(
        0,
        GCS,
        &MavMessage::MISSION_REQUEST_PARTIAL_LIST(MISSION_REQUEST_PARTIAL_LIST_DATA {
            start_index: 0,
            end_index: -1,
            target_system: 1,
            target_component: 1,
            mission_type: T_MISSION,
        }),
        &mut out,
    );
    assert_eq!(
        acks(&out),
        vec![
            (
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                fence,
                GCS.system_id
            ),
            (
                MavMissionResult::MAV_MISSION_UNSUPPORTED,
                T_MISSION,
                GCS.system_id
            )
        ]
    );
    assert_eq!(p.transfer_state(), TransferState::Idle);
}

#[test]
fn messages_for_other_vehicles_are_ignored() {
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    let other = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 2,
        target_component: 1,
        mission_type: T_MISSION,
        opaque_id: 0,
    });
    assert!(p.handle(0, GCS, &other, &mut out));
    assert!(out.is_empty());
    let broadcast = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 1,
        target_component: 0,
        mission_type: T_MISSION,
        opaque_id: 0,
    });
    p.handle(0, GCS, &broadcast, &mut out);
    assert_eq!(requested(&out), vec![0]);
    assert!(
        !p.handle(0, GCS, &MissionProtocol::item_reached(0), &mut out),
        "not a message it consumes"
    );
}

#[test]
fn set_current_by_message_and_by_command() {
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    assert_eq!(
        p.command_set_current(0.0, 0.0, &mut out),
        MavResult::MAV_RESULT_FAILED,
        "no mission"
    );
    upload(&mut p, 0, GCS, &mission(3), T_MISSION);
    p.take_events();
    p.handle(0, GCS, &set_current_msg(4), &mut out);
    let MavMessage::MISSION_CURRENT(c) = &out[0] else {
        panic!("{out:?}")
    };
    assert_eq!((c.seq, c.total), (4, 6));
    assert_eq!(
        p.take_events(),
        vec![MissionEvent::SetCurrent {
            seq: 4,
            reset_jumps: false
        }]
    );
    out.clear();
    p.handle(0, GCS, &set_current_msg(6), &mut out);
    assert!(
        matches!(&out[0], MavMessage::STATUSTEXT(s) if s.severity == MavSeverity::MAV_SEVERITY_WARNING)
    );
    assert_eq!(p.current_seq(), 4);
    out.clear();
    assert_eq!(
        p.command_set_current(2.0, 0.0, &mut out),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        p.command_set_current(-1.0, 1.0, &mut out),
        MavResult::MAV_RESULT_ACCEPTED
    );
    assert_eq!(
        p.take_events(),
        vec![
            MissionEvent::SetCurrent {
                seq: 2,
                reset_jumps: false
            },
            MissionEvent::SetCurrent {
                seq: 2,
                reset_jumps: true
            }
        ]
    );
    assert_eq!(
        out.len(),
        2,
        "MISSION_CURRENT emitted whether or not seq changed"
    );
    assert_eq!(
        p.command_set_current(6.0, 0.0, &mut out),
        MavResult::MAV_RESULT_FAILED
    );
    assert_eq!(
        p.command_set_current(1.5, 0.0, &mut out),
        MavResult::MAV_RESULT_DENIED
    );
    assert_eq!(
        p.command_set_current(1.0, 2.0, &mut out),
        MavResult::MAV_RESULT_DENIED
    );
}

#[test]
fn execution_report_emits_mission_current_only_on_change() {
    let mut p = MissionProtocol::new(VEHICLE);
    upload(&mut p, 0, GCS, &mission(2), T_MISSION);
    // The vehicle hands the new plan to the executor before the executor reports.
    p.take_events();
    let mut out = Vec::new();
    assert!(p.set_execution(1, MissionState::MISSION_STATE_ACTIVE, 1, &mut out));
    assert!(!p.set_execution(1, MissionState::MISSION_STATE_ACTIVE, 1, &mut out));
    assert!(p.set_execution(3, MissionState::MISSION_STATE_COMPLETE, 1, &mut out));
    assert_eq!(out.len(), 2);
    let MavMessage::MISSION_CURRENT(c) = &out[1] else {
        unreachable!()
    };
    assert_eq!(
        (c.seq, c.total, c.mission_state, c.mission_mode),
        (3, 4, MissionState::MISSION_STATE_COMPLETE, 1)
    );
}

#[test]
fn every_shipped_plan_preloads_and_downloads_verbatim() {
    for name in [
        "square.plan",
        "square.waypoints",
        "do_jump.plan",
        "survey.plan",
    ] {
        let plan = crate::plan::tests::shipped(name);
        let mut p = MissionProtocol::new(VEHICLE);
        p.preload(MissionType::Mission, plan.items.clone())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        p.preload(MissionType::Fence, plan.fence.clone())
            .unwrap_or_else(|e| panic!("{name} fence: {e}"));
        p.preload(MissionType::Rally, plan.rally.clone())
            .unwrap_or_else(|e| panic!("{name} rally: {e}"));
        assert!(
            crate::plan::items_bitwise_eq(&download(&mut p, GCS, T_MISSION, false), &plan.items),
            "{name}"
        );
        assert_eq!(
            download(&mut p, GCS, MavMissionType::MAV_MISSION_TYPE_FENCE, false),
            plan.fence,
            "{name}"
        );
    }
}

/// Integration sketch: upload MAVSDK-style, hand the plan to the executor on the event,
/// fly it, and report progress back; MISSION_CURRENT ends COMPLETE with REACHED for all.
#[test]
fn uploaded_mission_flies_and_reports_progress_until_complete() {
    use crate::autopilot::mission_exec::{ExecConfig, ExecEvent, MissionExecutor};
    use crate::testutil::KinematicVehicle as Sim;
    let mut p = MissionProtocol::new(VEHICLE);
    let mut items = vec![MissionItem {
        command: cmd::NAV_TAKEOFF,
        frame: 6,
        params: [0.0, 0.0, 0.0, f32::NAN],
        x: 473_977_420,
        y: 85_455_940,
        z: 10.0,
        autocontinue: 1,
        current: 1,
    }];
    items.extend(
        mission(4)
            .into_iter()
            .map(|i| MissionItem { current: 0, ..i }),
    );
    upload(&mut p, 0, GCS, &items, T_MISSION);
    let mut ex = MissionExecutor::new(ExecConfig::default(), crate::frames::Geodetic::default());
    for e in p.take_events() {
        if let MissionEvent::Replaced {
            mission_type: MissionType::Mission,
            ..
        } = e
        {
            ex.load(p.mission());
        }
    }
    let mut sim = Sim::new();
    assert!(ex.start(&sim.v));
    let mut out = Vec::new();
    let mut reached = Vec::new();
    for _ in 0..200 {
        sim.run(&mut ex, 1.0);
        for e in std::mem::take(&mut sim.log) {
            if let ExecEvent::Reached(seq) = e {
                out.push(MissionProtocol::item_reached(seq));
                reached.push(seq);
            }
        }
        p.set_execution(
            ex.current_seq(),
            mission_state_to_wire(ex.state()),
            1,
            &mut out,
        );
        if ex.state() == MissionRunState::Complete {
            break;
        }
    }
    assert_eq!(reached, (0..9).collect::<Vec<u16>>());
    let MavMessage::MISSION_CURRENT(last) = out
        .iter()
        .rev()
        .find(|m| matches!(m, MavMessage::MISSION_CURRENT(_)))
        .unwrap()
    else {
        unreachable!()
    };
    assert_eq!(
        (last.mission_state, last.total, last.seq),
        (MissionState::MISSION_STATE_COMPLETE, 9, 8)
    );
    assert!(
        matches!(skipped_statustext(3, 206), MavMessage::STATUSTEXT(s) if s.text.to_str().is_ok_and(|t| t.contains("206")))
    );
    // The longest numbers still fit one frame, uncut.
    let MavMessage::STATUSTEXT(s) = skipped_statustext(u16::MAX, u16::MAX) else {
        unreachable!()
    };
    assert_eq!(
        s.text.to_str(),
        Ok("Mission item 65535: cmd 65535 unsupported, skipped")
    );
}

/// Reply's mission_type (for messages that carry one).
fn reply_type(m: &MavMessage) -> Option<MavMissionType> {
    match m {
        MavMessage::MISSION_ACK(a) => Some(a.mission_type),
        MavMessage::MISSION_COUNT(c) => Some(c.mission_type),
        MavMessage::MISSION_ITEM_INT(i) => Some(i.mission_type),
        MavMessage::MISSION_REQUEST_INT(r) => Some(r.mission_type),
        _ => None,
    }
}

#[test]
fn random_hostile_traffic_never_panics_and_replies_echo_the_type() {
    use crate::testutil::Lcg;
    let mut rng = Lcg(42);
    let types = [
        T_MISSION,
        MavMissionType::MAV_MISSION_TYPE_FENCE,
        MavMissionType::MAV_MISSION_TYPE_RALLY,
        MavMissionType::MAV_MISSION_TYPE_ALL,
    ];
    let commands: Vec<(MavCmd, MavFrame)> = [
        16u16, 19, 20, 21, 22, 93, 115, 177, 178, 206, 5001, 5003, 5100,
    ]
    .iter()
    .flat_map(|c| [0u8, 1, 2, 3, 5, 6, 8, 10, 11].map(|f| wire_enums(*c, f)))
    .flatten()
    .collect();
    let peers = [
        GCS,
        QGC,
        Peer {
            system_id: 1,
            component_id: 0,
        },
    ];
    let mut p = MissionProtocol::new(VEHICLE);
    let mut t = 0u64;
    for _ in 0..20_000 {
        t = t.saturating_add(rng.next() % 400_000);
        let from = rng.pick(&peers);
        let ty = rng.pick(&types);
        let seq = rng.pick(&[0u16, 1, 2, 3, 5, 999, 1000, u16::MAX]);
        let tgt = rng.pick(&[1u8, 1, 1, 0, 2]);
        let (command, frame) = rng.pick(&commands);
        let msg = match rng.next() % 9 {
            0 => MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: rng.pick(&[0u16, 1, 3, 6, 1000, 1001, u16::MAX]),
                target_system: tgt,
                target_component: 1,
                mission_type: ty,
                opaque_id: rng.next() as u32,
            }),
            1 | 2 => MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
                param1: rng.float(),
                param2: rng.float(),
                param3: rng.float(),
                param4: rng.float(),
                x: rng.pick(&[0, 473_977_420, i32::MAX, i32::MIN]),
                y: rng.pick(&[0, 85_455_940, i32::MIN]),
                z: rng.float(),
                seq,
                command,
                target_system: tgt,
                target_component: 1,
                frame,
                current: rng.pick(&[0, 1, 200]),
                autocontinue: rng.pick(&[0, 1]),
                mission_type: ty,
            }),
            3 => MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
                x: rng.float(),
                y: rng.float(),
                z: rng.float(),
                seq,
                command,
                frame,
                target_system: tgt,
                target_component: 1,
                mission_type: ty,
                ..MISSION_ITEM_DATA::DEFAULT
            }),
            4 => MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: tgt,
                target_component: 1,
                mission_type: ty,
            }),
            5 => MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: tgt,
                target_component: 1,
                mission_type: ty,
            }),
            6 => MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: tgt,
                target_component: 1,
                mission_type: ty,
            }),
            7 => MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
                target_system: tgt,
                target_component: 1,
                mission_type: ty,
            }),
            _ => MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
                seq,
                target_system: tgt,
                target_component: 1,
            }),
        };
        let mut out = Vec::new();
        p.handle(t, from, &msg, &mut out);
        for reply in &out {
            if let Some(rt) = reply_type(reply) {
                assert_eq!(rt, ty, "reply {reply:?} to {msg:?}");
            }
        }
        if rng.one_in(3) {
            p.poll(t, &mut out);
        }
        if rng.one_in(7) {
            p.command_set_current(rng.float(), rng.float(), &mut out);
        }
        for t in MissionType::ALL {
            let list = p.items(t);
            assert!(list.len() <= MAX_ITEMS);
            for (i, item) in list.iter().enumerate() {
                assert_eq!(
                    validate_item(item, i as u16, list.len() as u16, t),
                    Ok(()),
                    "stored item {i} of {t:?} passes the checks"
                );
            }
        }
        p.take_events();
    }
    assert!(p.generation() > 0, "some uploads or clears happened");
}

/// Until the vehicle has taken the set-current (or the new plan) to the executor, the
/// executor's reports are the old plan's progress: they must not undo the announced seq.
#[test]
fn reports_before_the_executor_heard_of_a_change_are_ignored() {
    let mut p = MissionProtocol::new(VEHICLE);
    upload(&mut p, 0, GCS, &mission(4), T_MISSION);
    let mut out = Vec::new();
    let not_started = MissionState::MISSION_STATE_NOT_STARTED;
    // The executor still runs the empty plan: NO_MISSION at 0.
    assert!(!p.set_execution(0, MissionState::MISSION_STATE_NO_MISSION, 2, &mut out));
    assert!(out.is_empty(), "{out:?}");
    p.take_events();
    assert!(
        p.set_execution(0, not_started, 2, &mut out),
        "taken: mission_mode becomes known"
    );
    out.clear();

    assert_eq!(
        p.command_set_current(6.0, 0.0, &mut out),
        MavResult::MAV_RESULT_ACCEPTED
    );
    p.handle(0, GCS, &set_current_msg(5), &mut out);
    // Not yet delivered: the executor's 0 is stale.
    assert!(!p.set_execution(0, not_started, 2, &mut out));
    let seqs = |out: &[MavMessage]| -> Vec<u16> {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_CURRENT(c) => Some(c.seq),
                _ => None,
            })
            .collect()
    };
    assert_eq!(seqs(&out), vec![6, 5]);
    assert_eq!(p.current_seq(), 5);
    assert_eq!(p.mission_current(), out[1]);
    // Delivered (in order: 6 then 5); the executor's report confirms 5 and later progress counts.
    assert_eq!(p.take_events().len(), 2);
    out.clear();
    assert!(!p.set_execution(5, not_started, 2, &mut out));
    assert!(p.set_execution(6, MissionState::MISSION_STATE_ACTIVE, 1, &mut out));
    assert_eq!(seqs(&out), vec![6]);
    // A failed upload is not a change the executor must apply.
    p.handle(0, GCS, &count_msg(3, T_MISSION), &mut out);
    p.handle(
        0,
        GCS,
        &count_msg(3, MavMissionType::MAV_MISSION_TYPE_ALL),
        &mut out,
    );
    p.handle(
        1,
        GCS,
        &ack_msg(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED, T_MISSION),
        &mut out,
    );
    assert!(matches!(
        p.take_events()[..],
        [MissionEvent::UploadFailed { .. }]
    ));
    out.clear();
    assert!(p.set_execution(7, MissionState::MISSION_STATE_ACTIVE, 1, &mut out));
}
