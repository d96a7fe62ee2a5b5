//! Items on the wire: the legacy float item, the dialect's enums.

#![allow(deprecated)]

use super::super::testutil::*;
use super::super::*;
use crate::plan::cmd;
use crate::testutil::{mavsdk_mission as mission, waypoint_e7 as wp};
use mavlink::dialects::common::{MISSION_ITEM_DATA, MavCmd, MavFrame};

#[test]
fn legacy_float_mission_item_is_accepted_in_degrees() {
    let mut p = MissionProtocol::new(VEHICLE);
    let mut out = Vec::new();
    p.handle(0, GCS, &count_msg(1, T_MISSION), &mut out);
    let legacy = MISSION_ITEM_DATA {
        param2: 1.0,
        x: 47.39774,
        y: 8.545594,
        z: 10.0,
        seq: 0,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: 1,
        autocontinue: 1,
        ..MISSION_ITEM_DATA::DEFAULT
    };
    p.handle(1, GCS, &MavMessage::MISSION_ITEM(legacy), &mut out);
    assert_eq!(acks(&out)[0].0, MavMissionResult::MAV_MISSION_ACCEPTED);
    assert!(
        (p.mission()[0].x - 473_977_400).abs() <= 40,
        "an f32 near 47 deg resolves ~4e-6 deg"
    );
    assert_eq!(
        (
            p.mission()[0].command,
            p.mission()[0].frame,
            p.mission()[0].z
        ),
        (cmd::NAV_WAYPOINT, 3, 10.0)
    );
}

#[test]
fn wire_enums_round_trip_and_reject_values_outside_the_dialect() {
    for f in [0u8, 1, 2, 3, 5, 6, 8, 10, 11, 21] {
        let (c, fr) = wire_enums(16, f).unwrap();
        assert_eq!((c as u16, fr as u8), (16, f));
    }
    for c in [16u16, 20, 21, 22, 93, 115, 177, 178, 206, 5001, 5100, 31010] {
        assert_eq!(wire_enums(c, 2).map(|(c, _)| c as u16), Some(c));
    }
    assert!(wire_enums(12345, 3).is_none());
    assert!(wire_enums(16, 200).is_none());
    let mut p = MissionProtocol::new(VEHICLE);
    let odd = MissionItem {
        command: 12345,
        frame: 2,
        params: [0.0; 4],
        x: 0,
        y: 0,
        z: 0.0,
        autocontinue: 1,
        current: 1,
    };
    assert!(matches!(
        p.preload(MissionType::Mission, vec![odd]),
        Err(PreloadError::NotInDialect { index: 0, .. })
    ));
    assert!(matches!(
        p.preload(
            MissionType::Mission,
            vec![MissionItem {
                frame: 9,
                ..wp(0, 0, 5.0)
            }]
        ),
        Err(PreloadError::Invalid {
            index: 0,
            result: MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            ..
        })
    ));
    assert!(p.preload(MissionType::Mission, mission(2)).is_ok());
    assert_eq!(p.mission().len(), 4);
    assert_eq!(
        p.take_events(),
        vec![MissionEvent::Replaced {
            mission_type: MissionType::Mission,
            count: 4
        }]
    );
}
