//! Return, the geofence and the failsafes through the commander, scripted: a vehicle that
//! tracks the reference perfectly, time passed in.

use nalgebra::Vector3;

use super::*;
use crate::autopilot::command::{AltitudeRef, CommandResult, GlobalTarget, VehicleCommand};
use crate::autopilot::command::{OffboardFrame, OffboardSetpoint};
use crate::autopilot::mode_state::ReturnPhase;
use crate::plan::cmd;
use crate::testutil::item_at;

const DT: f64 = 0.002;

struct Script {
    ap: Autopilot,
    params: ParamTable,
    view: VehicleView,
    track: Vec<Vector3<f64>>,
}

impl Script {
    fn new() -> Self {
        Script {
            ap: Autopilot::new(Geodetic::default()),
            params: ParamTable::new(),
            view: super::test_support::grounded_view(),
            track: Vec::new(),
        }
    }

    fn cmd(&mut self, c: VehicleCommand) -> CommandResult {
        self.ap.handle(c, &self.view, &self.params).result
    }

    fn texts(&mut self) -> Vec<&'static str> {
        super::test_support::drain_texts(&mut self.ap)
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            self.view.time_us += (DT * 1e6) as u64;
            match self.ap.step(&self.view, &self.params, DT) {
                DriveRequest::Open(u) => super::test_support::lift_past_hover(&mut self.view, &u),
                DriveRequest::Closed(r) => super::test_support::track(&mut self.view, &r),
                // No stick or attitude mode in these scripts.
                DriveRequest::Idle | DriveRequest::Attitude(_) => {}
            }
            self.track.push(self.view.pos_m);
        }
    }

    fn fly_to(&mut self, north_m: f64, east_m: f64, alt_m: f64) {
        let g =
            frames::ned_to_geodetic(&Geodetic::default(), Vector3::new(north_m, east_m, -alt_m));
        let r = self.cmd(VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: Some(g.lat_deg),
                lon_deg: Some(g.lon_deg),
                alt_m: Some(alt_m),
                alt_ref: AltitudeRef::Home,
            },
        });
        assert_eq!(r, CommandResult::Accepted);
        self.run(60.0);
    }

    fn take_off(&mut self, alt_m: f64) {
        super::test_support::command_takeoff(&mut self.ap, &self.view, &mut self.params, alt_m);
        self.run(20.0);
        assert!(
            (self.view.pos_m.z - alt_m).abs() < 0.1,
            "{:?}",
            self.view.pos_m
        );
    }
}

/// NED north/east to the autopilot's NWU.
fn nwu(north_m: f64, east_m: f64) -> Vector3<f64> {
    Vector3::new(north_m, -east_m, 0.0)
}

#[test]
fn return_to_the_closest_rally_point_waits_at_rtl_descend_alt_for_rtl_land_delay_and_lands() {
    let mut s = Script::new();
    s.params.set(Param::RtlReturnAlt, 20.0).ok();
    s.params.set(Param::RtlDescendAlt, 6.0).ok();
    s.params.set(Param::RtlLandDelay, 4.0).ok();
    s.ap.load_rally(&[
        item_at(cmd::NAV_RALLY_POINT, 60.0, 0.0, 0.0, [0.0; 4]),
        item_at(cmd::NAV_RALLY_POINT, -200.0, 0.0, 0.0, [0.0; 4]),
    ]);
    assert_eq!(s.ap.rally_points().len(), 2);
    s.take_off(8.0);
    s.fly_to(90.0, 0.0, 8.0);
    s.texts();
    s.track.clear();
    assert_eq!(
        s.cmd(VehicleCommand::ReturnToLaunch),
        CommandResult::Accepted
    );
    let mut at_loiter_s = 0.0;
    for _ in 0..1200 {
        s.run(0.1);
        if matches!(s.ap.mode_state(), ModeState::Return(r) if r.phase == ReturnPhase::Loiter)
            && (s.view.pos_m.z - 6.0).abs() < 0.05
        {
            at_loiter_s += 0.1;
        }
        if !s.ap.armed() {
            break;
        }
    }
    assert!(!s.ap.armed(), "landed and disarmed");
    let top = s.track.iter().map(|p| p.z).fold(0.0, f64::max);
    assert!((top - 20.0).abs() < 0.05, "return altitude {top}");
    assert!(
        (s.view.pos_m - nwu(60.0, 0.0)).norm() < 0.5,
        "{:?}",
        s.view.pos_m
    );
    assert!(
        (3.9..6.0).contains(&at_loiter_s),
        "waited {at_loiter_s} s at RTL_DESCEND_ALT"
    );
    let texts = s.texts();
    assert!(
        texts.contains(&"RTL: start return to a rally point"),
        "{texts:?}"
    );
    assert!(texts.contains(&"RTL: land at destination"), "{texts:?}");
}

#[test]
fn the_return_flies_around_an_exclusion_polygon_and_repositions_outside_the_fence_are_refused() {
    let mut s = Script::new();
    let v = |n: f64, e: f64, k: u16| item_at(k, n, e, 0.0, [4.0, 0.0, 0.0, 0.0]);
    let ex = cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION;
    let mut fence = vec![
        v(-100.0, -100.0, cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION),
        v(100.0, -100.0, cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION),
        v(100.0, 100.0, cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION),
        v(-100.0, 100.0, cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION),
    ];
    fence.extend([
        v(20.0, -10.0, ex),
        v(40.0, -10.0, ex),
        v(40.0, 10.0, ex),
        v(20.0, 10.0, ex),
    ]);
    assert!(s.ap.load_fence(&fence).is_ok());
    s.take_off(8.0);
    // Outside the inclusion square: refused, the vehicle stays.
    let g = frames::ned_to_geodetic(&Geodetic::default(), Vector3::new(150.0, 0.0, -8.0));
    let r = s.ap.handle(
        VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: Some(g.lat_deg),
                lon_deg: Some(g.lon_deg),
                alt_m: Some(8.0),
                alt_ref: AltitudeRef::Home,
            },
        },
        &s.view,
        &s.params,
    );
    assert_eq!(r.result, CommandResult::Denied);
    assert_eq!(r.reason, Some("Reposition is outside geofence"));
    s.fly_to(0.0, 30.0, 8.0);
    s.fly_to(70.0, 30.0, 8.0);
    s.fly_to(70.0, 0.0, 8.0);
    s.track.clear();
    s.cmd(VehicleCommand::ReturnToLaunch);
    s.run(0.01); // the return plans on its first step
    let plan =
        s.ap.return_plan()
            .copied()
            .unwrap_or_else(|| panic!("no plan"));
    assert!(plan.path.points().len() >= 3, "{:?}", plan.path.points());
    s.run(120.0);
    assert!(!s.ap.armed());
    assert!(s.view.pos_m.xy().norm() < 0.5, "{:?}", s.view.pos_m);
    let inside = s
        .track
        .iter()
        .filter(|p| (20.0..40.0).contains(&p.x) && (-10.0..10.0).contains(&p.y))
        .count();
    assert_eq!(inside, 0, "entered the exclusion zone");
}

#[test]
fn a_height_breach_returns_after_com_fail_act_t_and_status_reports_it() {
    let mut s = Script::new();
    s.params.set(Param::GfAction, 3.0).ok();
    s.params.set(Param::GfMaxVerDist, 15.0).ok();
    s.params.set(Param::RtlReturnAlt, 30.0).ok();
    s.take_off(10.0);
    assert!(s.ap.fence_status().enabled && !s.ap.fence_status().breached);
    s.texts();
    // Offboard up to 20 m (an offboard target is not fence-checked, as on PX4).
    let sp = VehicleCommand::Offboard(OffboardSetpoint {
        frame: OffboardFrame::LocalNed,
        position: Some(Vector3::new(0.0, 0.0, -20.0)),
        velocity_ned_mps: None,
        yaw_ned_rad: None,
        yaw_rate_ned_radps: None,
    });
    s.cmd(sp);
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    let mut hold_at = None;
    let mut rtl_at = None;
    for k in 0..400 {
        if s.ap.mode() == FlightMode::Offboard {
            s.cmd(sp);
        }
        s.run(0.05);
        let t = k as f64 * 0.05;
        if hold_at.is_none() && s.ap.mode() == FlightMode::Hold {
            hold_at = Some(t);
        }
        if rtl_at.is_none() && s.ap.mode() == FlightMode::Return {
            rtl_at = Some(t);
        }
    }
    let (h, r) = (hold_at.unwrap_or(-1.0), rtl_at.unwrap_or(-1.0));
    assert!(
        h > 0.0 && (r - h - 5.0).abs() < 0.2,
        "Hold at {h}, Return at {r}"
    );
    let st = s.ap.fence_status();
    assert_eq!((st.breach_count, st.breach_type), (1, 2));
    let texts = s.texts();
    assert!(
        texts.contains(&"Geofence: maximum altitude exceeded"),
        "{texts:?}"
    );
    // The return stays under the fence's ceiling.
    let plan =
        s.ap.return_plan()
            .copied()
            .unwrap_or_else(|| panic!("no plan"));
    assert!(plan.return_alt_m <= 15.0, "{}", plan.return_alt_m);
}

#[test]
fn offboard_loss_follows_com_obl_rc_act_and_a_link_loss_needs_a_ground_station_first() {
    let mut s = Script::new();
    s.params.set(Param::ComOblRcAct, 4.0).ok();
    s.params.set(Param::NavDllAct, 2.0).ok();
    s.take_off(5.0);
    let sp = VehicleCommand::Offboard(OffboardSetpoint {
        frame: OffboardFrame::LocalNed,
        position: Some(Vector3::new(5.0, 0.0, -5.0)),
        velocity_ned_mps: None,
        yaw_ned_rad: None,
        yaw_rate_ned_radps: None,
    });
    s.cmd(sp);
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Offboard)),
        CommandResult::Accepted
    );
    for _ in 0..40 {
        s.cmd(sp);
        s.run(0.05);
    }
    // No ground station ever spoke: 30 s of silence is no link loss.
    s.run(1.5);
    assert_eq!(s.ap.mode(), FlightMode::Hold, "COM_OF_LOSS_T: Hold first");
    s.run(5.0);
    assert_eq!(
        s.ap.mode(),
        FlightMode::Land,
        "then Land (COM_OBL_RC_ACT 4)"
    );
    s.run(30.0);
    assert!(!s.ap.armed());
    let texts = s.texts();
    assert!(
        !texts.contains(&"Connection to ground station lost"),
        "{texts:?}"
    );
    // Now with a ground station that goes quiet: Return (NAV_DLL_ACT 2) after the hold.
    s.take_off(5.0);
    s.cmd(VehicleCommand::GcsHeartbeat);
    s.run(10.5);
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    assert!(s.ap.failsafe_engaged());
    s.run(5.0);
    assert_eq!(s.ap.mode(), FlightMode::Return);
    let texts = s.texts();
    assert!(
        texts.contains(&"Connection to ground station lost")
            && texts.contains(&"Failsafe activated: switching to Return"),
        "{texts:?}"
    );
}
