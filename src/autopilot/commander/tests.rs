//! The autopilot's time line, scripted: a vehicle that tracks the reference perfectly.

use nalgebra::Vector3;

use super::*;
use crate::autopilot::command::{
    AltitudeRef, CommandResult, FAILURE_TYPE_OFF, FAILURE_TYPE_OK, FAILURE_UNIT_MOTOR,
    GlobalTarget, MAX_HEIGHT_ABOVE_HOME_M, MAX_RANGE_M, OffboardFrame, OffboardSetpoint,
    VehicleCommand,
};
use crate::autopilot::manual::Sticks;
use crate::autopilot::mission_exec::MissionRunState;

const DT: f64 = 0.001;

/// A vehicle that tracks the reference perfectly and rests on the ground: enough to script
/// the autopilot's time line.
struct Script {
    ap: Autopilot,
    params: ParamTable,
    view: VehicleView,
}

impl Script {
    fn new() -> Self {
        Script {
            ap: Autopilot::new(Geodetic::default()),
            params: ParamTable::new(),
            view: super::test_support::grounded_view(),
        }
    }

    fn cmd(&mut self, c: VehicleCommand) -> CommandResult {
        self.ap.handle(c, &self.view, &self.params).result
    }

    /// Drain the autopilot's events.
    fn events(&mut self) -> Vec<AutopilotEvent> {
        std::iter::from_fn(|| self.ap.pop_event()).collect()
    }

    /// Drain the autopilot's events, keeping the texts.
    fn texts(&mut self) -> Vec<&'static str> {
        super::test_support::drain_texts(&mut self.ap)
    }

    fn run(&mut self, seconds: f64) -> DriveRequest {
        let mut last = DriveRequest::Idle;
        for _ in 0..(seconds / DT).round() as usize {
            self.view.time_us += 1000;
            last = self.ap.step(&self.view, &self.params, DT);
            if let DriveRequest::Open(u) = last {
                // A point mass on the ground: it lifts once thrust exceeds hover.
                let acc = 9.81 * (u[0] / self.view.hover_thrust_n - 1.0);
                if acc > 0.0 || !self.view.on_ground {
                    self.view.vel_mps.z += acc * DT;
                    self.view.pos_m.z = (self.view.pos_m.z + self.view.vel_mps.z * DT).max(0.0);
                    self.view.on_ground = self.view.pos_m.z <= 0.0;
                }
            }
            if let DriveRequest::Closed(r) = last {
                super::test_support::track(&mut self.view, &r);
            }
        }
        last
    }
}

#[test]
fn takeoff_while_disarmed_then_arm_spools_engages_climbs_and_holds() {
    let mut s = Script::new();
    s.params.set(Param::MisTakeoffAlt, 10.0).ok();
    assert_eq!(
        s.cmd(VehicleCommand::Takeoff {
            alt_m: None,
            yaw_ned_rad: None
        }),
        CommandResult::Accepted
    );
    assert_eq!(s.ap.mode(), FlightMode::Takeoff);
    assert_eq!(s.run(0.5), DriveRequest::Idle, "disarmed: rotors idle");
    assert_eq!(
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false
        }),
        CommandResult::Accepted
    );
    match s.run(0.5) {
        DriveRequest::Open(u) => assert!((u[0] - 5.0).abs() < 0.1, "half spooled: {u:?}"),
        other => panic!("expected spool, got {other:?}"),
    }
    assert_eq!(s.ap.landed_state(), LandedState::Takeoff);
    // Past hover thrust the vehicle lifts; still open loop until 5 cm clear of the ground.
    assert!(
        matches!(s.run(0.6), DriveRequest::Open(_)),
        "engaged before lift-off"
    );
    assert!(
        s.view.pos_m.z > 0.0 && s.view.pos_m.z < 0.05,
        "{:?}",
        s.view.pos_m
    );
    assert!(matches!(s.run(0.3), DriveRequest::Closed(_)));
    assert!(s.ap.airborne());
    s.run(15.0);
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    assert_eq!(s.ap.landed_state(), LandedState::InAir);
    assert!((s.view.pos_m.z - 10.0).abs() < 0.03, "{:?}", s.view.pos_m);
    // Disarm in flight is refused unless forced.
    assert_eq!(
        s.cmd(VehicleCommand::ArmDisarm {
            arm: false,
            force: false
        }),
        CommandResult::Denied
    );
    assert!(s.ap.armed());
}

#[test]
fn land_detects_the_ground_and_disarms_after_com_disarm_land() {
    let mut s = Script::new();
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(488.0 + 4.0),
        yaw_ned_rad: None,
    });
    s.run(12.0);
    assert!(
        (s.view.pos_m.z - 4.0).abs() < 0.03,
        "AMSL param 7 read as 4 m: {:?}",
        s.view.pos_m
    );
    assert_eq!(
        s.cmd(VehicleCommand::Land { yaw_ned_rad: None }),
        CommandResult::Accepted
    );
    s.run(1.0);
    assert_eq!(s.ap.landed_state(), LandedState::Landing);
    s.run(10.0);
    assert_eq!(s.ap.landed_state(), LandedState::OnGround);
    assert!(!s.ap.armed(), "auto-disarmed");
    let texts = s.texts();
    assert!(
        texts.contains(&"Landing detected") && texts.contains(&"Landed: disarmed"),
        "{texts:?}"
    );
}

#[test]
fn reposition_goes_to_the_global_target_keeping_nan_components() {
    let mut s = Script::new();
    assert_eq!(
        s.cmd(VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: None,
                lon_deg: None,
                alt_m: Some(5.0),
                alt_ref: AltitudeRef::Home
            }
        }),
        CommandResult::TemporarilyRejected,
        "not flying"
    );
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(5.0),
        yaw_ned_rad: None,
    });
    s.run(10.0);
    let home = Geodetic::default();
    let goal = frames::ned_to_geodetic(&home, Vector3::new(20.0, -10.0, 0.0));
    let r = s.cmd(VehicleCommand::Reposition {
        speed_mps: Some(4.0),
        yaw_ned_rad: None,
        target: GlobalTarget {
            lat_deg: Some(goal.lat_deg),
            lon_deg: Some(goal.lon_deg),
            alt_m: None,
            alt_ref: AltitudeRef::Amsl,
        },
    });
    assert_eq!(r, CommandResult::Accepted);
    s.run(15.0);
    // NED (20, -10) is NWU (20, 10); the altitude was kept.
    assert!(
        (s.view.pos_m - Vector3::new(20.0, 10.0, 5.0)).norm() < 0.05,
        "{:?}",
        s.view.pos_m
    );
}

#[test]
fn targets_over_the_ceiling_or_under_the_ground_are_denied_with_a_reason() {
    let mut s = Script::new();
    let home = Geodetic::default();
    let outcome = |s: &mut Script, c| s.ap.handle(c, &s.view, &s.params);
    let takeoff = |alt_m| VehicleCommand::Takeoff {
        alt_m: Some(alt_m),
        yaw_ned_rad: None,
    };
    // param 7 is AMSL: 1e7 m and home + 501 m are refused, home + 499 m is not.
    let o = outcome(&mut s, takeoff(1e7));
    assert_eq!(
        (o.result, o.reason),
        (
            CommandResult::Denied,
            Some("Takeoff denied: altitude over 500 m above home")
        )
    );
    assert_eq!(
        s.cmd(takeoff(home.alt_amsl_m + 501.0)),
        CommandResult::Denied
    );
    assert_eq!(
        s.cmd(takeoff(home.alt_amsl_m + 499.0)),
        CommandResult::Accepted
    );
    assert_eq!(
        s.cmd(takeoff(home.alt_amsl_m + 5.0)),
        CommandResult::Accepted
    );
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    s.run(10.0);
    let to = |alt_m| VehicleCommand::Reposition {
        speed_mps: None,
        yaw_ned_rad: None,
        target: GlobalTarget {
            lat_deg: None,
            lon_deg: None,
            alt_m: Some(alt_m),
            alt_ref: AltitudeRef::Home,
        },
    };
    let o = outcome(&mut s, to(MAX_HEIGHT_ABOVE_HOME_M + 1.0));
    assert_eq!(
        (o.result, o.reason),
        (
            CommandResult::Denied,
            Some("Reposition denied: altitude over 500 m above home")
        )
    );
    let o = outcome(&mut s, to(-1.0));
    assert_eq!(
        (o.result, o.reason),
        (
            CommandResult::Denied,
            Some("Reposition denied: altitude below home (the ground)")
        )
    );
    assert_eq!(s.cmd(to(8.0)), CommandResult::Accepted);
    s.run(10.0);
    assert!((s.view.pos_m.z - 8.0).abs() < 0.05, "{:?}", s.view.pos_m);
}

#[test]
fn an_offboard_setpoint_out_of_range_is_refused_with_a_text_once_a_second() {
    let mut s = Script::new();
    let high = OffboardSetpoint {
        frame: OffboardFrame::LocalNed,
        position: Some(Vector3::new(0.0, 0.0, -(MAX_HEIGHT_ABOVE_HOME_M + 1.0))),
        velocity_ned_mps: None,
        yaw_ned_rad: None,
        yaw_rate_ned_radps: None,
    };
    let far = OffboardSetpoint {
        position: Some(Vector3::new(MAX_RANGE_M, 1.0, -5.0)),
        ..high
    };
    let mut texts = Vec::new();
    for k in 0..40 {
        // 20 Hz for 2 s; one text per second.
        let sp = if k % 2 == 0 { high } else { far };
        assert_eq!(s.cmd(VehicleCommand::Offboard(sp)), CommandResult::Denied);
        s.run(0.05);
        texts.extend(s.texts());
    }
    assert_eq!(
        texts,
        [
            "Offboard setpoint refused: over 500 m above home",
            "Offboard setpoint refused: over 500 m above home"
        ]
    );
    // Refused setpoints are no stream: Offboard cannot engage on them.
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
        CommandResult::Denied
    );
    let ok = OffboardSetpoint {
        position: Some(Vector3::new(
            f64::NAN,
            f64::NAN,
            -(MAX_HEIGHT_ABOVE_HOME_M - 1.0),
        )),
        ..high
    };
    assert_eq!(s.cmd(VehicleCommand::Offboard(ok)), CommandResult::Accepted);
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
        CommandResult::Accepted
    );
}

#[test]
fn offboard_needs_a_fresh_setpoint_and_falls_back_to_hold() {
    let mut s = Script::new();
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
        CommandResult::Denied
    );
    let sp = OffboardSetpoint {
        frame: OffboardFrame::LocalNed,
        position: Some(Vector3::new(0.0, 0.0, -3.0)),
        velocity_ned_mps: None,
        yaw_ned_rad: None,
        yaw_rate_ned_radps: None,
    };
    s.cmd(VehicleCommand::Offboard(sp));
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
        CommandResult::Accepted
    );
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    for _ in 0..200 {
        s.cmd(VehicleCommand::Offboard(sp));
        s.run(0.05);
    }
    assert_eq!(s.ap.mode(), FlightMode::Offboard);
    assert!(
        (s.view.pos_m.z - 3.0).abs() < 0.05,
        "offboard took off to 3 m: {:?}",
        s.view.pos_m
    );
    s.run(1.2); // stream stops: COM_OF_LOSS_T = 1 s
    assert_eq!(s.ap.mode(), FlightMode::Hold);
}

#[test]
fn failure_injection_is_gated_and_limited_to_motors() {
    let mut s = Script::new();
    let inj = |t, i| VehicleCommand::InjectFailure {
        unit: FAILURE_UNIT_MOTOR,
        failure_type: t,
        instance: i,
    };
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 2)), CommandResult::Accepted);
    assert_eq!(s.ap.motor_failed(), [false, true, false, false]);
    assert!(s.events().contains(&AutopilotEvent::RotorsChanged));
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 0)), CommandResult::Accepted);
    assert_eq!(s.ap.motor_failed(), [true; 4]);
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OK, 0)), CommandResult::Accepted);
    assert_eq!(s.ap.motor_failed(), [false; 4]);
    assert_eq!(s.cmd(inj(2, 1)), CommandResult::Unsupported, "STUCK");
    // Sensors: accepted where the sensor model simulates the type (docs/nav.md).
    let sensor = |unit, failure_type, instance| VehicleCommand::InjectFailure {
        unit,
        failure_type,
        instance,
    };
    assert_eq!(s.cmd(sensor(4, 1, 0)), CommandResult::Accepted, "GPS OFF");
    assert!(s.events().contains(&AutopilotEvent::SensorFailure {
        unit: crate::sensors::failure::SensorUnit::Gps,
        failure: crate::sensors::failure::FailureType::Off,
    }));
    assert_eq!(
        s.cmd(sensor(4, 3, 0)),
        CommandResult::Unsupported,
        "GPS GARBAGE"
    );
    assert_eq!(
        s.cmd(sensor(0, 6, 1)),
        CommandResult::Unsupported,
        "gyro DELAYED"
    );
    assert_eq!(
        s.cmd(sensor(3, 2, 2)),
        CommandResult::Denied,
        "baro instance 2"
    );
    assert_eq!(s.cmd(sensor(3, 9, 0)), CommandResult::Unsupported, "type 9");
    assert_eq!(s.cmd(sensor(4, 0, 0)), CommandResult::Accepted, "GPS OK");
    assert!(!s.ap.sensor_failures().any());
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 5)), CommandResult::Denied);
    // Disabled: no new failure, but one injected before can still be cleared.
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 3)), CommandResult::Accepted);
    s.params.set(Param::SysFailureEn, 0.0).ok();
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 1)), CommandResult::Denied);
    assert_eq!(s.ap.motor_failed(), [false, false, true, false]);
    assert_eq!(s.cmd(inj(FAILURE_TYPE_OK, 3)), CommandResult::Accepted);
    assert_eq!(s.ap.motor_failed(), [false; 4]);
}

#[test]
fn armed_on_the_ground_without_takeoff_auto_disarms() {
    let mut s = Script::new();
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    assert_eq!(
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false
        }),
        CommandResult::Accepted,
        "idempotent"
    );
    s.run(9.9);
    assert!(s.ap.armed());
    s.run(0.2);
    assert!(!s.ap.armed());
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 1, sub: 0 }),
        CommandResult::TemporarilyRejected,
        "MANUAL needs manual control"
    );
    assert_eq!(
        s.cmd(VehicleCommand::ReturnToLaunch),
        CommandResult::Denied,
        "not flying"
    );
}

#[test]
fn return_climbs_flies_home_lands_and_disarms() {
    let mut s = Script::new();
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(5.0),
        yaw_ned_rad: None,
    });
    s.run(8.0);
    let home = Geodetic::default();
    let away = frames::ned_to_geodetic(&home, Vector3::new(-30.0, 20.0, 0.0));
    s.cmd(VehicleCommand::Reposition {
        speed_mps: None,
        yaw_ned_rad: None,
        target: GlobalTarget {
            lat_deg: Some(away.lat_deg),
            lon_deg: Some(away.lon_deg),
            alt_m: None,
            alt_ref: AltitudeRef::Amsl,
        },
    });
    s.run(15.0);
    assert!(
        (s.view.pos_m - Vector3::new(-30.0, -20.0, 5.0)).norm() < 0.05,
        "{:?}",
        s.view.pos_m
    );
    // QGC "pause": all NaN stops where it is.
    let none = GlobalTarget {
        lat_deg: None,
        lon_deg: None,
        alt_m: None,
        alt_ref: AltitudeRef::Amsl,
    };
    assert_eq!(
        s.cmd(VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: none
        }),
        CommandResult::Accepted
    );
    assert_eq!(
        s.cmd(VehicleCommand::ReturnToLaunch),
        CommandResult::Accepted
    );
    assert_eq!(s.ap.mode(), FlightMode::Return);
    let mut max_z: f64 = 0.0;
    for _ in 0..600 {
        s.run(0.1);
        max_z = max_z.max(s.view.pos_m.z);
    }
    assert!(
        (max_z - 30.0).abs() < 0.05,
        "climbed to RTL_RETURN_ALT: {max_z}"
    );
    assert!(
        s.view.pos_m.xy().norm() < 0.05 && s.view.pos_m.z.abs() < 1e-6,
        "{:?}",
        s.view.pos_m
    );
    assert!(!s.ap.armed());
    assert_eq!(s.ap.landed_state(), LandedState::OnGround);
}

fn arm(s: &mut Script) {
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
}

fn mode_changes(events: &[AutopilotEvent]) -> Vec<(FlightMode, FlightMode)> {
    events
        .iter()
        .filter_map(|e| match *e {
            AutopilotEvent::ModeChanged { from, to } => Some((from, to)),
            _ => None,
        })
        .collect()
}

fn velocity_setpoint(down_mps: f64) -> OffboardSetpoint {
    OffboardSetpoint {
        frame: OffboardFrame::LocalNed,
        position: None,
        velocity_ned_mps: Some(Vector3::new(0.0, 0.0, down_mps)),
        yaw_ned_rad: None,
        yaw_rate_ned_radps: None,
    }
}

/// Every path that changes the mode (commands, the autopilot's own decisions) yields exactly
/// one ModeChanged event, and a request that changes nothing yields none.
#[test]
fn every_mode_change_yields_exactly_one_heartbeat_event() {
    use FlightMode::*;
    let mut s = Script::new();
    arm(&mut s);
    assert_eq!(
        s.events(),
        [
            AutopilotEvent::ArmedChanged { armed: true },
            AutopilotEvent::Text {
                severity: Severity::Info,
                text: "Armed"
            }
        ]
    );
    let expect = |s: &mut Script, what: &str, want: &[(FlightMode, FlightMode)]| {
        let got = mode_changes(&s.events());
        assert_eq!(got, want, "{what}");
    };
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(5.0),
        yaw_ned_rad: None,
    });
    expect(&mut s, "takeoff", &[(Hold, Takeoff)]);
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(6.0),
        yaw_ned_rad: None,
    });
    expect(&mut s, "a second takeoff: new height, same mode", &[]);
    s.run(10.0);
    expect(&mut s, "takeoff complete", &[(Takeoff, Hold)]);
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 }),
        CommandResult::TemporarilyRejected,
        "Position needs manual control"
    );
    assert_eq!(
        s.cmd(VehicleCommand::ManualControl(Sticks::CENTRED)),
        CommandResult::Accepted
    );
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 }),
        CommandResult::Accepted,
        "{:?}",
        s.texts()
    );
    expect(&mut s, "SET_MODE Position", &[(Hold, Position)]);
    s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
    expect(&mut s, "a resend", &[]);
    let here = Geodetic::default();
    s.cmd(VehicleCommand::Reposition {
        speed_mps: None,
        yaw_ned_rad: None,
        target: GlobalTarget {
            lat_deg: Some(here.lat_deg),
            lon_deg: Some(here.lon_deg),
            alt_m: None,
            alt_ref: AltitudeRef::Amsl,
        },
    });
    expect(&mut s, "reposition", &[(Position, Hold)]);
    s.cmd(VehicleCommand::Offboard(velocity_setpoint(0.0)));
    s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 });
    expect(&mut s, "offboard", &[(Hold, Offboard)]);
    s.run(1.2);
    expect(&mut s, "stream lost", &[(Offboard, Hold)]);
    s.cmd(VehicleCommand::ReturnToLaunch);
    expect(&mut s, "RTL", &[(Hold, Return)]);
    s.cmd(VehicleCommand::ReturnToLaunch);
    expect(&mut s, "RTL again restarts the climb, same mode", &[]);
    s.cmd(VehicleCommand::Land { yaw_ned_rad: None });
    expect(&mut s, "land", &[(Return, Land)]);
    s.run(15.0);
    let events = s.events();
    assert!(
        mode_changes(&events).is_empty(),
        "landing is no mode change"
    );
    assert_eq!(
        events.iter().filter(|e| e.wants_heartbeat()).count(),
        2,
        "landed, disarmed: {events:?}"
    );
    assert!(!s.ap.armed());
}

/// A mission being flown and replaced: the autopilot's own change to Hold, said once.
#[test]
fn a_mission_replaced_in_flight_holds_with_one_change_and_one_text() {
    let mut s = Script::new();
    let home = Geodetic::default();
    let wp = |north_m: f64| {
        let g = frames::ned_to_geodetic(&home, Vector3::new(north_m, 0.0, 0.0));
        MissionItem {
            command: 16,
            frame: 3,
            params: [0.0, 0.0, 0.0, f32::NAN],
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z: 5.0,
            autocontinue: 1,
            current: 0,
        }
    };
    s.ap.load_mission(&[wp(10.0), wp(20.0)], &s.params);
    arm(&mut s);
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Mission)),
        CommandResult::Accepted
    );
    s.run(3.0);
    assert!(s.ap.mission_setpoint().is_some());
    s.events();
    s.ap.load_mission(&[wp(5.0)], &s.params);
    let events = s.events();
    assert_eq!(
        mode_changes(&events),
        [(FlightMode::Mission, FlightMode::Hold)]
    );
    assert!(events.contains(&AutopilotEvent::Text {
        severity: Severity::Warning,
        text: "Mission replaced: holding"
    }));
    assert_eq!(s.ap.mission_setpoint(), None, "Mission's data went with it");
    let (seq, state, in_mission) = s.ap.mission_progress();
    assert_eq!(
        (seq, state, in_mission),
        (0, MissionRunState::NotStarted, false)
    );
}

/// Offboard velocity setpoints bring the vehicle down: the land detector (not only Land
/// mode's) sees the landing, and COM_DISARM_LAND disarms.
#[test]
fn offboard_descending_onto_the_ground_lands_and_disarms() {
    let mut s = Script::new();
    arm(&mut s);
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(3.0),
        yaw_ned_rad: None,
    });
    s.run(8.0);
    assert!((s.view.pos_m.z - 3.0).abs() < 0.05, "{:?}", s.view.pos_m);
    s.cmd(VehicleCommand::Offboard(velocity_setpoint(0.5)));
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
        CommandResult::Accepted
    );
    s.events();
    let mut landed_at = None;
    for k in 0..240 {
        // 20 Hz for 12 s.
        s.cmd(VehicleCommand::Offboard(velocity_setpoint(0.5)));
        s.run(0.05);
        if landed_at.is_none() && s.ap.landed_state() == LandedState::OnGround {
            landed_at = Some(k);
        }
    }
    let texts = s.texts();
    assert!(
        texts.contains(&"Landing detected") && texts.contains(&"Landed: disarmed"),
        "{texts:?}"
    );
    assert!(!s.ap.armed());
    assert_eq!(s.ap.mode(), FlightMode::Offboard, "PX4 stays in Offboard");
    // 3 m at 0.5 m/s: 6 s, plus about 2 s of the reference's jerk-limited start, then 0.3 s
    // to detect.
    let t = landed_at.map(|k| k as f64 * 0.05);
    assert!(t.is_some_and(|t| (7.0..9.5).contains(&t)), "{t:?}");
}

/// Position / Hold at a setpoint on the ground rests there: no descending setpoint, no
/// landing (as PX4). Asked to descend from there (Land), it lands at once.
#[test]
fn resting_on_the_ground_at_the_setpoint_is_no_landing_until_a_setpoint_descends() {
    let mut s = Script::new();
    arm(&mut s);
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(3.0),
        yaw_ned_rad: None,
    });
    s.run(8.0);
    s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
    let ground = GlobalTarget {
        lat_deg: None,
        lon_deg: None,
        alt_m: Some(0.0),
        alt_ref: AltitudeRef::Home,
    };
    assert_eq!(
        s.cmd(VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: ground
        }),
        CommandResult::Accepted
    );
    s.run(15.0);
    assert!(s.view.pos_m.z < 0.01, "{:?}", s.view.pos_m);
    assert!(s.ap.armed() && s.ap.airborne(), "resting, not landed");
    assert_eq!(s.ap.land_stage(), LandStage::Flying);
    s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
    s.run(5.0);
    assert!(s.ap.armed() && s.ap.airborne(), "Position too");
    s.events();
    s.cmd(VehicleCommand::Land { yaw_ned_rad: None });
    // The descent's jerk-limited start takes about 1.3 s to pass 0.1 m/s, then 0.3 s.
    s.run(2.5);
    assert_eq!(s.ap.landed_state(), LandedState::OnGround);
    assert!(s.texts().contains(&"Landing detected"));
}

fn goto_north(north_m: f64, height_m: f64) -> VehicleCommand {
    let goal = frames::ned_to_geodetic(&Geodetic::default(), Vector3::new(north_m, 0.0, -height_m));
    VehicleCommand::Reposition {
        speed_mps: None,
        yaw_ned_rad: None,
        target: GlobalTarget {
            lat_deg: Some(goal.lat_deg),
            lon_deg: Some(goal.lon_deg),
            alt_m: Some(goal.alt_amsl_m),
            alt_ref: AltitudeRef::Amsl,
        },
    }
}

/// The time (s, from now) until the vehicle first reaches `height_m`, running at most `max_s`.
fn time_to_height(s: &mut Script, height_m: f64, max_s: f64) -> Option<f64> {
    for k in 0..(max_s / 0.01) as usize {
        s.run(0.01);
        if s.view.pos_m.z >= height_m {
            return Some((k + 1) as f64 * 0.01);
        }
    }
    None
}

#[test]
fn a_reposition_armed_on_the_ground_takes_off_climbs_to_its_height_and_flies_there() {
    let mut s = Script::new();
    arm(&mut s);
    assert_eq!(s.cmd(goto_north(20.0, 10.0)), CommandResult::Accepted);
    assert_eq!(s.ap.mode(), FlightMode::Takeoff);
    // Vertical first: level until the target height.
    let mut max_north_below_9 = 0.0f64;
    for _ in 0..2000 {
        s.run(0.01);
        if s.view.pos_m.z < 9.0 {
            max_north_below_9 = max_north_below_9.max(s.view.pos_m.x.abs());
        }
    }
    assert!(max_north_below_9 < 0.05, "{max_north_below_9}");
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    assert!(
        (s.view.pos_m - Vector3::new(20.0, 0.0, 10.0)).norm() < 0.05,
        "{:?}",
        s.view.pos_m
    );
    // Disarmed on the ground it is still refused.
    let mut s = Script::new();
    assert_eq!(
        s.cmd(goto_north(20.0, 10.0)),
        CommandResult::TemporarilyRejected
    );
}

#[test]
fn hold_in_the_spool_up_does_not_cancel_the_takeoff_and_a_goto_after_it_flies_there() {
    // MAVSDK's goto.py: takeoff(), Hold about 1 s later, then goto_location.
    let mut s = Script::new();
    arm(&mut s);
    s.cmd(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    s.run(0.5);
    assert!(!s.ap.airborne(), "still spooling");
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Hold)),
        CommandResult::Accepted
    );
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    s.run(10.0);
    assert!(s.ap.armed() && s.ap.airborne(), "the takeoff went on");
    assert!(
        (s.view.pos_m.z - 2.5).abs() < 0.05,
        "holds at MIS_TAKEOFF_ALT: {:?}",
        s.view.pos_m
    );
    assert_eq!(s.cmd(goto_north(20.0, 10.0)), CommandResult::Accepted);
    s.run(15.0);
    assert!((s.view.pos_m - Vector3::new(20.0, 0.0, 10.0)).norm() < 0.05);
    assert_eq!(s.ap.mode(), FlightMode::Hold);
}

#[test]
fn a_reposition_during_the_takeoff_climb_wins_over_the_takeoff() {
    let mut s = Script::new();
    arm(&mut s);
    s.params.set(Param::MisTakeoffAlt, 10.0).ok();
    s.cmd(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    assert!(time_to_height(&mut s, 4.4, 10.0).is_some());
    assert_eq!(s.ap.mode(), FlightMode::Takeoff);
    assert_eq!(s.cmd(goto_north(20.0, 10.0)), CommandResult::Accepted);
    // Also on the ground, during the spool-up: the target comes with the takeoff.
    s.run(20.0);
    assert!(
        (s.view.pos_m - Vector3::new(20.0, 0.0, 10.0)).norm() < 0.05,
        "{:?}",
        s.view.pos_m
    );
    let mut s = Script::new();
    arm(&mut s);
    s.cmd(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    s.run(0.3);
    assert_eq!(s.cmd(goto_north(15.0, 6.0)), CommandResult::Accepted);
    s.run(20.0);
    assert!((s.view.pos_m - Vector3::new(15.0, 0.0, 6.0)).norm() < 0.05);
}

#[test]
fn takeoff_reaches_2_5_m_within_3_7_s_of_the_command_on_a_perfect_tracker() {
    let mut s = Script::new();
    arm(&mut s);
    s.params.set(Param::MisTakeoffAlt, 10.0).ok();
    s.cmd(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    let t25 = time_to_height(&mut s, 2.5, 10.0).unwrap_or(f64::NAN);
    let t10 = t25 + time_to_height(&mut s, 9.9, 20.0).unwrap_or(f64::NAN);
    // Spool-up (COM_SPOOLUP_TIME 1 s) and lift-off, then MPC_TKO_SPEED 1.5 m/s.
    assert!(t25 < 3.7, "2.5 m after {t25} s");
    assert!(t10 < 9.0, "9.9 m after {t10} s");
}

/// A MAVSDK-style waypoint: NAV_WAYPOINT at (north, east) 10 m up, hold `hold_s`; MAVSDK's
/// acceptance radius: 3 m fly-through, 1 m otherwise.
fn mavsdk_wp(north_m: f64, east_m: f64, hold_s: f32) -> MissionItem {
    let g = frames::ned_to_geodetic(&Geodetic::default(), Vector3::new(north_m, east_m, 0.0));
    MissionItem {
        command: 16,
        frame: 3,
        params: [hold_s, if hold_s > 0.0 { 1.0 } else { 3.0 }, 0.0, f32::NAN],
        x: (g.lat_deg * 1e7).round() as i32,
        y: (g.lon_deg * 1e7).round() as i32,
        z: 10.0,
        autocontinue: 1,
        current: 0,
    }
}

/// Fly the loaded mission from the ground; per step (mission seq, horizontal speed).
fn fly_mission(s: &mut Script, seconds: f64) -> Vec<(u16, f64)> {
    arm(s);
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Mission)),
        CommandResult::Accepted
    );
    (0..(seconds / 0.01) as usize)
        .map(|_| {
            s.run(0.01);
            (s.ap.mission_progress().0, s.view.vel_mps.xy().norm())
        })
        .collect()
}

#[test]
fn a_straight_fly_through_mission_keeps_cruise_speed_between_items() {
    // PX4's test_straight_mission: five fly-through waypoints 20 m apart, > 4 m/s to item 2.
    let mut s = Script::new();
    let items: Vec<_> = (0..5)
        .map(|i| mavsdk_wp(20.0 * f64::from(i), 0.0, 0.0))
        .collect();
    s.ap.load_mission(&items, &s.params);
    let track = fly_mission(&mut s, 60.0);
    let to_2: Vec<f64> = track
        .iter()
        .filter(|(seq, _)| *seq == 2)
        .map(|t| t.1)
        .collect();
    assert!(!to_2.is_empty());
    let slowest = to_2.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(slowest > 4.5, "slowest {slowest} m/s on the way to item 2");
    assert_eq!(s.ap.mode(), FlightMode::Hold, "mission complete");
    assert!(
        (s.view.pos_m - Vector3::new(80.0, 0.0, 10.0)).norm() < 0.5,
        "{:?}",
        s.view.pos_m
    );
}

#[test]
fn a_right_angle_slows_to_the_corner_speed_and_a_hold_time_stops() {
    let mut s = Script::new();
    let items = [
        mavsdk_wp(0.0, 0.0, 0.0),
        mavsdk_wp(40.0, 0.0, 0.0),
        mavsdk_wp(40.0, 40.0, 0.0),
    ];
    s.ap.load_mission(&items, &s.params);
    let track = fly_mission(&mut s, 60.0);
    // Around the corner (item 1 reached, item 2 current) the speed dips to about PX4's corner
    // speed sqrt(0.5 * 3 * 3 * tan 45) = 2.1 m/s, not to a stop.
    let corner_min = track
        .iter()
        .filter(|(seq, _)| *seq == 2)
        .map(|t| t.1)
        .take(300)
        .fold(f64::INFINITY, f64::min);
    assert!(corner_min > 1.2 && corner_min < 3.0, "{corner_min}");
    // With a hold time (MAVSDK's not-fly-through 0.5 s) the vehicle stops at the waypoint.
    let mut s = Script::new();
    let items = [
        mavsdk_wp(0.0, 0.0, 0.0),
        mavsdk_wp(40.0, 0.0, 0.5),
        mavsdk_wp(40.0, 40.0, 0.5),
    ];
    s.ap.load_mission(&items, &s.params);
    let track = fly_mission(&mut s, 60.0);
    let stop_min = track
        .iter()
        .filter(|(seq, _)| *seq == 2)
        .map(|t| t.1)
        .take(100)
        .fold(f64::INFINITY, f64::min);
    // Reached 1 m short, then held 0.5 s: nearly stopped (2.1 m/s through the same corner).
    assert!(stop_min < 0.5, "{stop_min}");
}

#[test]
fn body_velocity_offboard_turns_at_the_commanded_60_deg_s_and_moves_along_the_heading() {
    // offboard_velocity_body.py: 2 m/s forward while yawing at 60 deg/s.
    let mut s = Script::new();
    arm(&mut s);
    s.cmd(VehicleCommand::Takeoff {
        alt_m: Some(5.0),
        yaw_ned_rad: None,
    });
    s.run(10.0);
    let body = OffboardSetpoint {
        frame: OffboardFrame::BodyNed,
        position: None,
        velocity_ned_mps: Some(Vector3::new(2.0, 0.0, 0.0)),
        yaw_ned_rad: None,
        yaw_rate_ned_radps: Some(60f64.to_radians()),
    };
    assert_eq!(
        s.cmd(VehicleCommand::Offboard(body)),
        CommandResult::Accepted
    );
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    let mut worst_dir = 0.0f64;
    let mut rates = Vec::new();
    for k in 0..300 {
        // 20 Hz setpoints, as MAVSDK streams them.
        if k % 5 == 0 {
            s.cmd(VehicleCommand::Offboard(body));
        }
        s.view.yaw_rad = s.ap.reference().yaw_rad;
        s.run(0.01);
        if k > 100 {
            let r = s.ap.reference();
            rates.push(-r.yaw_rate_radps.to_degrees());
            // The velocity points along the heading (paper frame: forward = (cos, sin)).
            let dir = r.vel_mps.y.atan2(r.vel_mps.x);
            worst_dir = worst_dir.max(crate::control::reference::wrap_pi(dir - r.yaw_rad).abs());
        }
    }
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    assert!((mean - 60.0).abs() < 6.0, "turns at {mean} deg/s");
    // The velocity trails the heading by the reference's lag at 60 deg/s (about 48 deg here;
    // PX4's is smaller: still to do).
    assert!(
        worst_dir.to_degrees() < 55.0,
        "velocity {} deg off the heading",
        worst_dir.to_degrees()
    );
}

/// A gamepad session in Position mode, scripted: MANUAL_CONTROL every 20 ms.
fn fly_sticks(s: &mut Script, seconds: f64, sticks: Sticks) {
    for _ in 0..(seconds / 0.02).round() as usize {
        assert_eq!(
            s.cmd(VehicleCommand::ManualControl(sticks)),
            CommandResult::Accepted
        );
        s.run(0.02);
    }
}

#[test]
fn position_mode_takes_off_on_the_climb_stick_holds_at_centre_and_flies_forward() {
    let mut s = Script::new();
    let centred = Sticks::CENTRED;
    fly_sticks(&mut s, 0.1, centred);
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Position)),
        CommandResult::Accepted
    );
    arm(&mut s);
    fly_sticks(&mut s, 1.0, centred);
    assert!(!s.ap.airborne(), "centred throttle stays on the ground");
    let up = Sticks {
        throttle: 1.0,
        ..centred
    };
    fly_sticks(&mut s, 4.0, up);
    assert!(s.ap.airborne());
    let z_up = s.view.pos_m.z;
    assert!(z_up > 3.0, "climbed to {z_up}");
    fly_sticks(&mut s, 6.0, centred);
    let z0 = s.view.pos_m.z;
    assert!(z0 - z_up < 2.5, "braked: {z_up} -> {z0}");
    fly_sticks(&mut s, 2.0, centred);
    assert!(
        (s.view.pos_m.z - z0).abs() < 0.05,
        "{z0} -> {}",
        s.view.pos_m.z
    );
    let fwd = Sticks {
        pitch: 1.0,
        ..centred
    };
    fly_sticks(&mut s, 5.0, fwd);
    assert!(
        (s.view.vel_mps.x - 10.0).abs() < 0.1,
        "{:?}",
        s.view.vel_mps
    );
    assert!(
        (s.view.pos_m.z - z0).abs() < 0.1,
        "altitude held while moving"
    );
    fly_sticks(&mut s, 6.0, centred);
    assert!(s.view.vel_mps.norm() < 0.01);
}

/// A FOLLOW_TARGET report for a target `north_m` north of home at 0 m, moving north.
fn follow_report(s: &Script, north_m: f64, speed_mps: f64) -> VehicleCommand {
    let g = crate::frames::ned_to_geodetic(&s.ap.home(), Vector3::new(north_m, 0.0, 0.0));
    VehicleCommand::FollowTarget(crate::autopilot::command::FollowTargetReport {
        lat_deg: g.lat_deg,
        lon_deg: g.lon_deg,
        alt_amsl_m: g.alt_amsl_m,
        vel_ned_mps: [speed_mps, 0.0, 0.0],
    })
}

#[test]
fn follow_me_flies_behind_a_target_moving_north_and_holds_when_it_is_lost() {
    let mut s = Script::new();
    // Selectable on the ground, but no mode to arm in.
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 4, sub: 8 }),
        CommandResult::Accepted
    );
    assert_eq!(s.ap.mode(), FlightMode::FollowTarget);
    assert_eq!(
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false
        }),
        CommandResult::Denied
    );
    s.params.set(Param::MisTakeoffAlt, 10.0).ok();
    s.cmd(VehicleCommand::SetFlightMode(FlightMode::Hold));
    s.cmd(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    s.cmd(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    s.run(15.0);
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    // A report outside the mode is ignored.
    let r = follow_report(&s, 50.0, 0.0);
    s.cmd(r);
    s.params.set(Param::FlwTgtHt, 12.0).ok();
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 4, sub: 8 }),
        CommandResult::Accepted
    );
    assert!(s.ap.follow_state().estimate(s.view.time_us).is_none());
    // Nothing to follow yet: it holds.
    let here = s.view.pos_m;
    s.run(3.0);
    assert!((s.view.pos_m - here).norm() < 0.05, "{:?}", s.view.pos_m);
    // The target walks north at 2 m/s from under the vehicle, reported at 1 Hz.
    let start = s.view.pos_m.x;
    let mut north = start;
    for _ in 0..40 {
        let r = follow_report(&s, north, 2.0);
        s.cmd(r);
        s.run(1.0);
        north += 2.0;
    }
    // The last report was at `north - 2`, a second ago.
    let target_now = north;
    let behind = target_now - s.view.pos_m.x;
    assert!((behind - 8.0).abs() < 1.0, "{behind:.2} m behind");
    assert!(
        s.view.pos_m.y.abs() < 0.5 && (s.view.pos_m.z - 12.0).abs() < 0.2,
        "{:?}",
        s.view.pos_m
    );
    assert!((s.view.vel_mps.x - 2.0).abs() < 0.2, "{:?}", s.view.vel_mps);
    // Facing the target (north).
    assert!(
        s.ap.reference().yaw_rad.abs() < 0.05,
        "{}",
        s.ap.reference().yaw_rad
    );
    // The reports stop: 3 s of prediction, then it holds, still in the mode.
    s.run(8.0);
    let stop = s.view.pos_m;
    s.run(5.0);
    assert!((s.view.pos_m - stop).norm() < 0.05 && s.view.vel_mps.norm() < 0.05);
    // Predicted on for 3 s after the last report (6 m), then held, 8 m behind that.
    let last_seen = north - 2.0 + 6.0;
    assert!((stop.x - (last_seen - 8.0)).abs() < 2.0, "{:?}", stop);
    assert_eq!(s.ap.mode(), FlightMode::FollowTarget);
}

#[test]
fn mission_selected_on_the_ground_before_arming_takes_off_at_arming() {
    // QGC's order: Mission mode chosen on the ground, then arm (PX4 starts the mission).
    let mut s = Script::new();
    let items: Vec<_> = (0..3)
        .map(|i| mavsdk_wp(10.0 * f64::from(i), 0.0, 0.0))
        .collect();
    s.ap.load_mission(&items, &s.params);
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Mission)),
        CommandResult::Accepted
    );
    s.run(2.0);
    arm(&mut s);
    s.run(8.0);
    assert!(s.ap.armed(), "still armed");
    assert!(s.view.pos_m.z > 5.0, "climbing: {:?}", s.view.pos_m);
}
