//! The upload checks, each answered with its precise result.

#![allow(deprecated)]

use super::super::testutil::*;
use super::super::*;
use crate::plan::cmd;
use crate::testutil::{mavsdk_mission as mission, waypoint_e7 as wp};

fn upload_one_bad(item: MissionItem) -> MavMissionResult {
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    let good = mission(1);
    p.handle(0, GCS, &count_msg(2, T_MISSION), &mut out);
    p.handle(1, GCS, &item_msg(0, &good[0], T_MISSION), &mut out);
    out.clear();
    p.handle(2, GCS, &item_msg(1, &item, T_MISSION), &mut out);
    assert_eq!(p.transfer_state(), TransferState::Idle);
    assert!(p.mission().is_empty());
    let a = acks(&out);
    assert_eq!(a.len(), 1, "{out:?}");
    assert_eq!(a[0].1, T_MISSION);
    a[0].0
}

#[test]
fn hostile_values_get_the_precise_result() {
    use MavMissionResult as R;
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(65535, T_MISSION), &mut out);
    assert_eq!(
        acks(&out),
        vec![(R::MAV_MISSION_NO_SPACE, T_MISSION, GCS.system_id)]
    );
    assert_eq!(p.transfer_state(), TransferState::Idle);

    let base = wp(473_977_420, 85_455_940, 10.0);
    assert_eq!(
        upload_one_bad(MissionItem { frame: 8, ..base }),
        R::MAV_MISSION_UNSUPPORTED_FRAME,
        "BODY_NED"
    );
    assert_eq!(
        upload_one_bad(MissionItem { frame: 1, ..base }),
        R::MAV_MISSION_UNSUPPORTED_FRAME,
        "LOCAL_NED"
    );
    assert_eq!(
        upload_one_bad(MissionItem { frame: 2, ..base }),
        R::MAV_MISSION_UNSUPPORTED_FRAME,
        "waypoint in MISSION frame"
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            x: 910_000_000,
            ..base
        }),
        R::MAV_MISSION_INVALID_PARAM5_X
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            y: i32::MIN,
            ..base
        }),
        R::MAV_MISSION_INVALID_PARAM6_Y
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            z: f32::NAN,
            ..base
        }),
        R::MAV_MISSION_INVALID_PARAM7
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            z: f32::INFINITY,
            ..base
        }),
        R::MAV_MISSION_INVALID_PARAM7
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [-1.0, 1.0, 0.0, 0.0],
            ..base
        }),
        R::MAV_MISSION_INVALID_PARAM1
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [0.0, -2.0, 0.0, 0.0],
            ..base
        }),
        R::MAV_MISSION_INVALID_PARAM2
    );
    let jump = MissionItem {
        command: cmd::DO_JUMP,
        frame: 2,
        params: [0.0, 2.0, 0.0, 0.0],
        x: 0,
        y: 0,
        z: 0.0,
        autocontinue: 1,
        current: 0,
    };
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [5.0, 2.0, 0.0, 0.0],
            ..jump
        }),
        R::MAV_MISSION_INVALID_PARAM1,
        "target past the end"
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [1.0, 2.0, 0.0, 0.0],
            ..jump
        }),
        R::MAV_MISSION_INVALID_PARAM1,
        "jump to itself"
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [f32::NAN, 2.0, 0.0, 0.0],
            ..jump
        }),
        R::MAV_MISSION_INVALID_PARAM1
    );
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [0.0, -3.0, 0.0, 0.0],
            ..jump
        }),
        R::MAV_MISSION_INVALID_PARAM2
    );
    let speed = mission(1)[1];
    assert_eq!(
        upload_one_bad(MissionItem {
            params: [1.0, f32::NAN, -1.0, 0.0],
            ..speed
        }),
        R::MAV_MISSION_INVALID_PARAM2
    );

    // NaN where NaN means "default" is stored verbatim; NaN landing altitude is allowed;
    // an item the executor does not know (camera trigger) is stored verbatim too.
    let land = MissionItem {
        command: cmd::NAV_LAND,
        z: f32::NAN,
        params: [f32::NAN; 4],
        ..base
    };
    let trig = MissionItem {
        command: cmd::DO_SET_CAM_TRIGG_DIST,
        frame: 2,
        params: [25.0, 0.0, 1.0, f32::NAN],
        x: 7,
        y: -7,
        z: f32::NAN,
        autocontinue: 1,
        current: 0,
    };
    let items = vec![MissionItem { current: 1, ..base }, jump, trig, land];
    let mut p = MissionProtocol::new(VEHICLE);
    let out = upload(&mut p, 0, GCS, &items, T_MISSION);
    assert_eq!(
        acks(&out),
        vec![(R::MAV_MISSION_ACCEPTED, T_MISSION, GCS.system_id)]
    );
    assert!(crate::plan::items_bitwise_eq(
        &download(&mut p, GCS, T_MISSION, false),
        &items
    ));
}
