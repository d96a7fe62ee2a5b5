//! The real binary on loopback ports chosen at run time, flown by a small MAVLink client built
//! on the `mavlink` crate: heartbeat fields, parameters (INT32 bytewise), unknown commands,
//! failure injection, and a full flight (arm, takeoff to 10 m, hold, reposition, land,
//! auto-disarm). Every wait is bounded; `--speed` keeps the flight short.

mod common;

use std::time::{Duration, Instant};

use common::vehicle::Vehicle;
use mavlink::MavlinkVersion;
use mavlink::dialects::common::*;

const HOME_LAT: f64 = 47.397742;
const HOME_LON: f64 = 8.545594;

const NAN7: [f32; 7] = [f32::NAN; 7];

#[test]
fn heartbeat_params_and_unknown_commands() {
    let mut v = Vehicle::start(1.0);
    // The vehicle sends first: a MAVLink 2 heartbeat from 1/1, disarmed, Hold, PX4 quadrotor.
    let (version, sys, hb) = v
        .until(Duration::from_secs(10), |rx| match &rx.msg {
            Some(MavMessage::HEARTBEAT(h)) => Some((rx.version, rx.system_id, h.clone())),
            _ => None,
        })
        .expect("a heartbeat within 10 s");
    assert_eq!((version, sys), (MavlinkVersion::V2, 1));
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_QUADROTOR);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(
        hb.base_mode.bits(),
        29,
        "Hold, as PX4 says it: custom mode, auto, guided, stabilize; not armed"
    );
    assert_eq!(hb.custom_mode, 0x0304_0000, "Hold");
    assert_eq!(hb.system_status, MavState::MAV_STATE_STANDBY);
    assert_eq!(hb.mavlink_version, 3);

    // An id the dialect does not know: still answered, UNSUPPORTED, with the same id.
    let mut answered = None;
    for _ in 0..5 {
        v.send_raw_command_long(31_000, [0.0; 7]);
        answered = v.until(Duration::from_secs(1), |rx| {
            (rx.msg_id == 77
                && rx.payload.len() >= 2
                && u16::from_le_bytes([rx.payload[0], rx.payload[1]]) == 31_000)
                .then(|| rx.payload.get(2).copied().unwrap_or(0))
        });
        if answered.is_some() {
            break;
        }
    }
    assert_eq!(answered, Some(3), "MAV_RESULT_UNSUPPORTED");
    let r = v.command(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [
            330.0, // OBSTACLE_DISTANCE: not sent by this vehicle
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
        ],
        Duration::from_secs(5),
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_UNSUPPORTED));
    let r = v.command(MavCmd::MAV_CMD_DO_GRIPPER, NAN7, Duration::from_secs(5));
    assert_eq!(r, Some(MavResult::MAV_RESULT_UNSUPPORTED));
    // DO_ORBIT is taken in the air only: on the ground, TEMPORARILY_REJECTED.
    let r = v.command(MavCmd::MAV_CMD_DO_ORBIT, NAN7, Duration::from_secs(5));
    assert_eq!(r, Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED));

    // INT32 bytewise: the bits of 2 in the float, echoed with the same type and bits.
    let echo = v
        .set_param(
            "CTL_TYPE",
            f32::from_bits(2),
            MavParamType::MAV_PARAM_TYPE_INT32,
        )
        .expect("echo");
    assert_eq!(
        (echo.0.to_bits(), echo.1),
        (2, MavParamType::MAV_PARAM_TYPE_INT32)
    );
    let echo = v
        .set_param(
            "CTL_TYPE",
            f32::from_bits(7),
            MavParamType::MAV_PARAM_TYPE_INT32,
        )
        .expect("echo");
    assert_eq!(echo.0.to_bits(), 2, "out of range: the old value is echoed");
    let echo = v
        .set_param("SIM_MOT1_EFF", 0.95, MavParamType::MAV_PARAM_TYPE_REAL32)
        .expect("echo");
    assert_eq!(echo, (0.95, MavParamType::MAV_PARAM_TYPE_REAL32));
    let echo = v
        .set_param(
            "SIM_TURB_SEED",
            f32::from_bits(-5i32 as u32),
            MavParamType::MAV_PARAM_TYPE_INT32,
        )
        .expect("echo");
    assert_eq!(echo.0.to_bits() as i32, -5);

    // The whole list: constant count, every index once.
    v.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 0,
    }));
    let mut seen = std::collections::BTreeSet::new();
    let mut count = 0;
    let done = v.until(Duration::from_secs(10), |rx| {
        if let Some(MavMessage::PARAM_VALUE(p)) = &rx.msg {
            count = p.param_count;
            seen.insert(p.param_index);
            if p.param_id.to_str().unwrap_or("") == "SIM_MOT1_EFF" {
                assert_eq!(p.param_value, 0.95);
            }
        }
        (count > 0 && seen.len() == usize::from(count)).then_some(())
    });
    assert!(done.is_some(), "got {} of {count}", seen.len());
    assert_eq!(seen.iter().copied().max(), Some(count - 1));

    // QGC's SET_MODE message: no ACK, the next heartbeat shows Position (a stick mode: with
    // manual control present, QGC's virtual joystick sending MANUAL_CONTROL).
    v.send(&MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        z: 500,
        target: 1,
        ..MANUAL_CONTROL_DATA::default()
    }));
    #[allow(deprecated)]
    v.send(&MavMessage::SET_MODE(SET_MODE_DATA {
        custom_mode: 0x0003_0000,
        target_system: 1,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    }));
    let pos = v.until(Duration::from_secs(5), |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h)) if h.custom_mode == 0x0003_0000 => Some(()),
        _ => None,
    });
    assert!(pos.is_some(), "heartbeat with Position mode");
}

#[test]
fn failure_injection_changes_the_rotor() {
    let mut v = Vehicle::start(1.0);
    v.heartbeat(Duration::from_secs(10)).expect("heartbeat");
    let rot1 = |v: &mut Vehicle| {
        v.until(Duration::from_secs(5), |rx| match &rx.msg {
            Some(MavMessage::NAMED_VALUE_FLOAT(n))
                if n.name.to_str().unwrap_or("") == "ROT1_EFF" =>
            {
                Some(n.value)
            }
            _ => None,
        })
    };
    assert_eq!(rot1(&mut v), Some(1.0));
    let inject = |v: &mut Vehicle, unit: f32, ty: f32, inst: f32| {
        v.command(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            [unit, ty, inst, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
            Duration::from_secs(5),
        )
    };
    assert_eq!(
        inject(&mut v, 101.0, 1.0, 1.0),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let off = v.until(Duration::from_secs(5), |rx| match &rx.msg {
        Some(MavMessage::NAMED_VALUE_FLOAT(n))
            if n.name.to_str().unwrap_or("") == "ROT1_EFF" && n.value == 0.0 =>
        {
            Some(())
        }
        _ => None,
    });
    assert!(off.is_some(), "rotor 1 off");
    assert_eq!(
        inject(&mut v, 101.0, 0.0, 0.0),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let on = v.until(Duration::from_secs(5), |rx| match &rx.msg {
        Some(MavMessage::NAMED_VALUE_FLOAT(n))
            if n.name.to_str().unwrap_or("") == "ROT1_EFF" && n.value == 1.0 =>
        {
            Some(())
        }
        _ => None,
    });
    assert!(on.is_some(), "rotor 1 restored");
    assert_eq!(
        inject(&mut v, 4.0, 3.0, 0.0),
        Some(MavResult::MAV_RESULT_UNSUPPORTED),
        "GPS GARBAGE is not simulated"
    );
    let echo = v
        .set_param(
            "SYS_FAILURE_EN",
            f32::from_bits(0),
            MavParamType::MAV_PARAM_TYPE_INT32,
        )
        .expect("echo");
    assert_eq!(echo.0.to_bits(), 0);
    assert_eq!(
        inject(&mut v, 101.0, 1.0, 1.0),
        Some(MavResult::MAV_RESULT_DENIED)
    );
}

fn relative_alt_m(v: &mut Vehicle) -> Option<f64> {
    v.until(Duration::from_secs(5), |rx| match &rx.msg {
        Some(MavMessage::GLOBAL_POSITION_INT(g)) => Some(f64::from(g.relative_alt) / 1000.0),
        _ => None,
    })
}

#[test]
fn arm_takeoff_hold_reposition_land_and_auto_disarm() {
    let mut v = Vehicle::start(4.0);
    v.heartbeat(Duration::from_secs(10)).expect("heartbeat");
    let echo = v
        .set_param("MIS_TAKEOFF_ALT", 10.0, MavParamType::MAV_PARAM_TYPE_REAL32)
        .expect("echo");
    assert_eq!(echo.0, 10.0);
    let wait = Duration::from_secs(10);
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [
                1.0,
                f32::NAN,
                f32::NAN,
                f32::NAN,
                f32::NAN,
                f32::NAN,
                f32::NAN
            ],
            wait
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let armed = v.until(wait, |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h)) if h.base_mode.bits() & 128 != 0 => Some(()),
        _ => None,
    });
    assert!(armed.is_some(), "heartbeat shows armed");
    assert_eq!(
        v.command(MavCmd::MAV_CMD_NAV_TAKEOFF, NAN7, wait),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );

    // Climb to 10 m; takeoff completes into Hold.
    let held = v.until(Duration::from_secs(90), |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h)) if h.custom_mode == 0x0304_0000 => Some(()),
        _ => None,
    });
    assert!(held.is_some(), "takeoff finished into Hold");
    let alt = relative_alt_m(&mut v).expect("position");
    assert!((alt - 10.0).abs() < 0.3, "altitude {alt}");
    // Hold: still there a little later.
    let _ = v.until(Duration::from_millis(1500), |_| None::<()>);
    let alt = relative_alt_m(&mut v).expect("position");
    assert!((alt - 10.0).abs() < 0.3, "holding at {alt}");

    // Reposition 15 m north, 10 m above home (COMMAND_INT, frame 6 GLOBAL_RELATIVE_ALT_INT).
    let lat = HOME_LAT + (15.0 / 6_371_000.0f64).to_degrees();
    // Frame 6 is deprecated in common.xml but still what older clients send.
    #[allow(deprecated)]
    let reposition = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: -1.0,
        param2: 1.0,
        param3: 0.0,
        param4: f32::NAN,
        x: (lat * 1e7).round() as i32,
        y: (HOME_LON * 1e7).round() as i32,
        z: 10.0,
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        current: 0,
        autocontinue: 0,
    });
    v.send(&reposition);
    let ack = v.until(wait, |rx| match &rx.msg {
        Some(MavMessage::COMMAND_ACK(a)) if a.command == MavCmd::MAV_CMD_DO_REPOSITION => {
            Some(a.result)
        }
        _ => None,
    });
    assert_eq!(ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    let arrived = v.until(Duration::from_secs(90), |rx| match &rx.msg {
        Some(MavMessage::LOCAL_POSITION_NED(p))
            if (p.x - 15.0).abs() < 0.3
                && p.y.abs() < 0.3
                && (p.z + 10.0).abs() < 0.3
                && p.vx.abs() < 0.1 =>
        {
            Some(())
        }
        _ => None,
    });
    assert!(arrived.is_some(), "arrived 15 m north");

    // Land: LANDING, then ON_GROUND and disarmed by itself.
    assert_eq!(
        v.command(MavCmd::MAV_CMD_NAV_LAND, NAN7, wait),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let landed = v.until(Duration::from_secs(120), |rx| match &rx.msg {
        Some(MavMessage::EXTENDED_SYS_STATE(e))
            if e.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND =>
        {
            Some(())
        }
        _ => None,
    });
    assert!(landed.is_some(), "landed");
    let disarmed = v.until(Duration::from_secs(30), |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h)) if h.base_mode.bits() & 128 == 0 => Some(()),
        _ => None,
    });
    assert!(disarmed.is_some(), "auto-disarmed");
    let alt = relative_alt_m(&mut v).expect("position");
    assert!(alt.abs() < 0.05, "on the ground: {alt}");
}

#[test]
fn qgc_style_takeoff_then_offboard_stream_and_loss_to_hold() {
    let mut v = Vehicle::start(4.0);
    v.heartbeat(Duration::from_secs(10)).expect("heartbeat");
    let wait = Duration::from_secs(10);
    // QGC: takeoff first (disarmed, p7 = AMSL: home 488 m + 6 m), then arm.
    let takeoff = [-1.0, 0.0, 0.0, f32::NAN, f32::NAN, f32::NAN, 494.0];
    assert_eq!(
        v.command(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff, wait),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            wait
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let held = v.until(Duration::from_secs(90), |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h))
            if h.custom_mode == 0x0304_0000 && h.base_mode.bits() & 128 != 0 =>
        {
            Some(())
        }
        _ => None,
    });
    assert!(held.is_some(), "takeoff into Hold");
    let alt = relative_alt_m(&mut v).expect("position");
    assert!((alt - 6.0).abs() < 0.3, "altitude {alt}");

    // Offboard: no stream -> DENIED; with a 20 Hz stream (MAVSDK's mask 2552) -> ACCEPTED.
    let r = v.command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 6.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
        wait,
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_DENIED));
    let setpoint = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: 0,
        x: 5.0,
        y: -3.0,
        z: -8.0,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: 0.0,
        yaw_rate: 0.0,
        type_mask: PositionTargetTypemask::from_bits_retain(2552),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    });
    v.send(&setpoint);
    let r = v.command(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [129.0, 6.0, 0.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
        wait,
    );
    assert_eq!(r, Some(MavResult::MAV_RESULT_ACCEPTED));
    let end = Instant::now() + Duration::from_secs(60);
    let mut arrived = false;
    let mut next_send = Instant::now();
    while Instant::now() < end && !arrived {
        if Instant::now() >= next_send {
            v.send(&setpoint);
            next_send += Duration::from_millis(50);
        }
        arrived = v
            .until(Duration::from_millis(50), |rx| match &rx.msg {
                Some(MavMessage::LOCAL_POSITION_NED(p))
                    if (p.x - 5.0).abs() < 0.3
                        && (p.y + 3.0).abs() < 0.3
                        && (p.z + 8.0).abs() < 0.3 =>
                {
                    Some(())
                }
                _ => None,
            })
            .is_some();
    }
    assert!(arrived, "offboard setpoint reached");
    // Stream stops: after COM_OF_LOSS_T (1 s vehicle time) the vehicle holds.
    let hold = v.until(Duration::from_secs(10), |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h)) if h.custom_mode == 0x0304_0000 => Some(()),
        _ => None,
    });
    assert!(hold.is_some(), "stream loss falls back to Hold");
}

fn mission_item(seq: u16, command: MavCmd, north_m: f64, alt_m: f32) -> MISSION_ITEM_INT_DATA {
    let lat = HOME_LAT + (north_m / 6_371_000.0).to_degrees();
    MISSION_ITEM_INT_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: f32::NAN,
        x: (lat * 1e7).round() as i32,
        y: (HOME_LON * 1e7).round() as i32,
        z: alt_m,
        seq,
        command,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: u8::from(seq == 0),
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

#[test]
fn uploaded_mission_flies_takeoff_waypoint_land_and_completes() {
    let mut v = Vehicle::start(4.0);
    v.heartbeat(Duration::from_secs(10)).expect("heartbeat");
    let items = [
        mission_item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 8.0),
        mission_item(1, MavCmd::MAV_CMD_NAV_WAYPOINT, 12.0, 8.0),
        mission_item(2, MavCmd::MAV_CMD_NAV_LAND, 12.0, 0.0),
    ];
    // Upload: COUNT, then answer each MISSION_REQUEST_INT until the ACK.
    let (acked, _asked) = v.upload(&items);
    assert_eq!(
        acked,
        Some(MavMissionResult::MAV_MISSION_ACCEPTED),
        "upload accepted"
    );

    // Download it back: same count.
    v.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    let n = v.until(Duration::from_secs(5), |rx| match &rx.msg {
        Some(MavMessage::MISSION_COUNT(c)) => Some(c.count),
        _ => None,
    });
    assert_eq!(n, Some(3));

    // Arm and start in Mission mode (MAVSDK's DO_SET_MODE 1/4/4).
    let wait = Duration::from_secs(10);
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            wait
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [129.0, 4.0, 4.0, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
            wait
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let mut reached = std::collections::BTreeSet::new();
    let complete = v.until(Duration::from_secs(120), |rx| match &rx.msg {
        Some(MavMessage::MISSION_ITEM_REACHED(r)) => {
            reached.insert(r.seq);
            None
        }
        Some(MavMessage::MISSION_CURRENT(c))
            if c.mission_state == MissionState::MISSION_STATE_COMPLETE =>
        {
            Some(())
        }
        _ => None,
    });
    assert!(complete.is_some(), "mission complete; reached {reached:?}");
    assert!(reached.contains(&1), "waypoint 1 reached: {reached:?}");
    let disarmed = v.until(Duration::from_secs(30), |rx| match &rx.msg {
        Some(MavMessage::HEARTBEAT(h)) if h.base_mode.bits() & 128 == 0 => Some(()),
        _ => None,
    });
    assert!(disarmed.is_some(), "landed and disarmed");
    let pos = v.until(Duration::from_secs(5), |rx| match &rx.msg {
        Some(MavMessage::LOCAL_POSITION_NED(p)) => Some((p.x, p.y, p.z)),
        _ => None,
    });
    let (x, y, z) = pos.expect("position");
    assert!(
        (x - 12.0).abs() < 0.5 && y.abs() < 0.5 && z.abs() < 0.05,
        "landed at the last item: {x} {y} {z}"
    );
}
