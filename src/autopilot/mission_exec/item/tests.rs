//! Parsing stored items into typed commands.

use super::*;
use crate::testutil::{NAN, item_at, item_misc};

#[test]
fn items_parse_into_typed_commands_with_the_frame_resolved() {
    let home = Geodetic {
        lat_deg: 47.0,
        lon_deg: 8.0,
        alt_amsl_m: 500.0,
    };
    let wp = item_at(cmd::NAV_WAYPOINT, 10.0, 0.0, 20.0, [2.5, 0.0, 0.0, 270.0]);
    let MissionCommand::Waypoint {
        position,
        hold_s,
        acceptance_radius_m,
        yaw_ned_rad,
    } = parse(&wp).command
    else {
        panic!("{:?}", parse(&wp))
    };
    assert_eq!(position.alt, Altitude::AboveHomeM(20.0));
    assert!(
        (position.ned_m(&home).z + 20.0).abs() < 1e-9,
        "relative frame"
    );
    assert_eq!((hold_s, acceptance_radius_m), (2.5, None));
    assert!((yaw_ned_rad.unwrap_or(0.0) + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    // The same numbers in the AMSL frame: 20 m AMSL is 480 m below a home at 500 m.
    let amsl = MissionItem {
        frame: frame::GLOBAL_INT,
        ..wp
    };
    let MissionCommand::Waypoint { position, .. } = parse(&amsl).command else {
        panic!()
    };
    assert_eq!(position.alt, Altitude::AmslM(20.0));
    assert!((position.ned_m(&home).z - 480.0).abs() < 1e-9);

    // LAND: x = y = 0 is "here"; a NaN altitude is the ground at home altitude.
    let here = parse(&item_misc(cmd::NAV_LAND, [0.0, 0.0, 0.0, NAN]));
    assert_eq!(
        here.command,
        MissionCommand::Land {
            point: None,
            yaw_ned_rad: None
        }
    );
    let there = MissionItem {
        z: NAN,
        ..item_at(cmd::NAV_LAND, 30.0, 0.0, 0.0, [0.0; 4])
    };
    let MissionCommand::Land {
        point: Some(p),
        yaw_ned_rad: Some(_),
    } = parse(&there).command
    else {
        panic!("{:?}", parse(&there))
    };
    let ned = p.ned_m(&Geodetic::default());
    assert!(ned.z == 0.0 && (ned.x - 30.0).abs() < 0.05, "{ned:?}");

    assert_eq!(
        parse(&item_misc(cmd::DO_CHANGE_SPEED, [1.0, -2.0, -1.0, 0.0])).command,
        MissionCommand::ChangeSpeed(SpeedChange::Default)
    );
    assert_eq!(
        parse(&item_misc(cmd::DO_JUMP, [3.0, NAN, 0.0, 0.0])).command,
        MissionCommand::Jump {
            target_seq: 3,
            repeat: 0
        }
    );
    assert_eq!(
        parse(&item_misc(cmd::CONDITION_YAW, [90.0, 0.0, -1.0, 1.0])).command,
        MissionCommand::ConditionYaw {
            heading: YawTarget::RelativeRad(-std::f64::consts::FRAC_PI_2)
        }
    );
}

#[test]
fn commands_the_executor_does_not_fly_are_kept_verbatim() {
    let mut trig = item_misc(cmd::DO_SET_CAM_TRIGG_DIST, [25.0, NAN, 1.0, 0.0]);
    trig.autocontinue = 0;
    let p = parse(&trig);
    let MissionCommand::Other(raw) = p.command else {
        panic!("{p:?}")
    };
    assert!(raw.bitwise_eq(&trig));
    assert_eq!(
        (p.command_id, p.autocontinue),
        (cmd::DO_SET_CAM_TRIGG_DIST, false)
    );
    // A delay until a time of day (p1 < 0) is not flown either.
    let tod = item_misc(cmd::NAV_DELAY, [-1.0, 12.0, 0.0, 0.0]);
    assert!(matches!(parse(&tod).command, MissionCommand::Other(_)));
    assert_eq!(
        parse(&item_misc(cmd::NAV_DELAY, [3.0, 0.0, 0.0, 0.0])).command,
        MissionCommand::Delay { delay_s: 3.0 }
    );
}
