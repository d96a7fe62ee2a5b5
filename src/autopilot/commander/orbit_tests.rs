//! Orbit through the commander, scripted: DO_ORBIT accepted only in the air, the approach and
//! the circle flown by a vehicle that tracks the reference perfectly, a second DO_ORBIT keeping
//! what it does not give, leaving Orbit by a mode change, and a failsafe leaving it for Hold.

use nalgebra::{Vector2, Vector3};

use super::*;
use crate::autopilot::command::{CommandResult, VehicleCommand};
use crate::autopilot::orbit::{OrbitRequest, Phase};
use crate::control::reference::wrap_pi;

const DT: f64 = 0.002;

struct Script {
    ap: Autopilot,
    params: ParamTable,
    view: VehicleView,
    /// The reference after each step (time s, reference).
    log: Vec<(f64, crate::control::Reference)>,
}

impl Script {
    fn new() -> Self {
        Script {
            ap: Autopilot::new(Geodetic::default()),
            params: ParamTable::new(),
            view: super::test_support::grounded_view(),
            log: Vec::new(),
        }
    }

    fn cmd(&mut self, c: VehicleCommand) -> CommandResult {
        self.ap.handle(c, &self.view, &self.params).result
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            self.view.time_us += (DT * 1e6) as u64;
            match self.ap.step(&self.view, &self.params, DT) {
                DriveRequest::Open(u) => super::test_support::lift_past_hover(&mut self.view, &u),
                DriveRequest::Closed(r) => {
                    self.view.pos_m = Vector3::new(r.pos_m.x, r.pos_m.y, r.pos_m.z.max(0.0));
                    self.view.vel_mps = r.vel_mps;
                    self.view.yaw_rad = r.yaw_rad;
                    self.view.on_ground = r.pos_m.z <= 0.0;
                    self.log.push((self.view.time_us as f64 * 1e-6, r));
                }
                DriveRequest::Idle | DriveRequest::Attitude(_) => {}
            }
        }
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

/// Home is `Geodetic::default()`: the point `north_m` north of it (deg).
fn north_of_home(north_m: f64) -> (f64, f64) {
    let g = frames::ned_to_geodetic(&Geodetic::default(), Vector3::new(north_m, 0.0, 0.0));
    (g.lat_deg, g.lon_deg)
}

fn orbit(radius_m: f64, speed_mps: f64, centre_north_m: Option<f64>) -> VehicleCommand {
    let c = centre_north_m.map(north_of_home);
    VehicleCommand::Orbit(OrbitRequest {
        radius_m: Some(radius_m),
        speed_mps: Some(speed_mps),
        yaw_behaviour: Some(0.0),
        lat_deg: c.map(|c| c.0),
        lon_deg: c.map(|c| c.1),
        alt_amsl_m: None,
    })
}

#[test]
fn orbit_is_rejected_on_the_ground_and_the_mode_id_is_px4s() {
    let mut s = Script::new();
    assert_eq!(
        s.cmd(orbit(10.0, 2.0, None)),
        CommandResult::TemporarilyRejected
    );
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 1 }),
        CommandResult::TemporarilyRejected
    );
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    assert_eq!(FlightMode::Orbit.custom_mode(), 0x0103_0000);
}

#[test]
fn do_orbit_approaches_then_circles_the_centre_facing_it() {
    let mut s = Script::new();
    s.take_off(10.0);
    // Centre 25 m north of home, radius 10 m clockwise, 2 m/s, altitude kept (10 m).
    assert_eq!(s.cmd(orbit(10.0, 2.0, Some(25.0))), CommandResult::Accepted);
    assert_eq!(s.ap.mode(), FlightMode::Orbit);
    let st = s.ap.orbit_status().expect("orbit status");
    assert_eq!(st.radius_m, 10.0);
    assert!((st.alt_amsl_m - (Geodetic::default().alt_amsl_m + 10.0)).abs() < 1e-6);
    assert!(matches!(
        s.ap.mode_state(),
        ModeState::Orbit(o) if matches!(o.phase, Phase::Approach { .. })
    ));
    s.log.clear();
    s.run(60.0);
    assert!(matches!(
        s.ap.mode_state(),
        ModeState::Orbit(o) if o.phase == Phase::Circling
    ));
    // The last 30 s: on the circle, at 2 m/s clockwise (NWU: negative rate), facing the centre.
    let centre = Vector3::new(25.0, 0.0, 10.0);
    let mut worst_r: f64 = 0.0;
    let mut worst_yaw: f64 = 0.0;
    let mut rate = 0.0;
    let tail: Vec<_> = s
        .log
        .iter()
        .filter(|(t, _)| *t > s.log[0].0 + 30.0)
        .collect();
    for (_, r) in &tail {
        let rel = r.pos_m - centre;
        let d = rel.xy().norm();
        worst_r = worst_r.max((d - 10.0).abs());
        worst_yaw = worst_yaw.max(wrap_pi(r.yaw_rad - (-rel.y).atan2(-rel.x)).abs());
        rate += (rel.x * r.vel_mps.y - rel.y * r.vel_mps.x) / (d * d);
        assert!((r.pos_m.z - 10.0).abs() < 0.05);
    }
    rate /= tail.len() as f64;
    assert!(worst_r < 0.1, "radius off by {worst_r:.3} m");
    assert!((rate + 0.2).abs() < 0.01, "angular rate {rate:.4} rad/s");
    assert!(
        worst_yaw < 3f64.to_radians(),
        "heading off {:.1} deg",
        worst_yaw.to_degrees()
    );

    // A second DO_ORBIT with only the speed: same centre and radius, faster.
    let only_speed = VehicleCommand::Orbit(OrbitRequest {
        speed_mps: Some(3.0),
        ..OrbitRequest::default()
    });
    assert_eq!(s.cmd(only_speed), CommandResult::Accepted);
    let ModeState::Orbit(o) = *s.ap.mode_state() else {
        panic!()
    };
    assert_eq!((o.radius_m, o.speed_mps, o.clockwise), (10.0, 3.0, true));
    assert!((o.centre_m - Vector2::new(25.0, 0.0)).norm() < 1e-6);
    assert_eq!(o.phase, Phase::Circling, "already on the circle");

    // Hold: out of Orbit, the vehicle stops close by.
    assert_eq!(
        s.cmd(VehicleCommand::SetFlightMode(FlightMode::Hold)),
        CommandResult::Accepted
    );
    assert!(s.ap.orbit_status().is_none());
    let at = s.view.pos_m;
    s.run(10.0);
    assert!((s.view.pos_m - at).norm() < 5.0 && s.view.vel_mps.norm() < 0.05);
}

#[test]
fn a_failsafe_in_orbit_holds_and_comes_back_to_hold_not_orbit() {
    let mut s = Script::new();
    // Data-link loss: Hold (NAV_DLL_ACT 1) while the link is down.
    s.params.set(Param::NavDllAct, 1.0).ok();
    s.take_off(8.0);
    s.cmd(VehicleCommand::GcsHeartbeat);
    assert_eq!(
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 1 }),
        CommandResult::Accepted
    );
    // By a mode change alone: PX4's 1 m / 1 m/s about here.
    let ModeState::Orbit(o) = *s.ap.mode_state() else {
        panic!()
    };
    assert_eq!((o.radius_m, o.speed_mps), (1.0, 1.0));
    for _ in 0..3 {
        s.run(2.0);
        s.cmd(VehicleCommand::GcsHeartbeat);
    }
    assert_eq!(s.ap.mode(), FlightMode::Orbit);
    s.run(params_dl_loss_s(&s) + 1.0);
    assert_eq!(s.ap.mode(), FlightMode::Hold, "link lost: Hold");
    let held = s.view.pos_m;
    // The link comes back: the failsafe clears to the user's mode, Orbit downgraded to Hold.
    s.cmd(VehicleCommand::GcsHeartbeat);
    for _ in 0..5 {
        s.run(1.0);
        s.cmd(VehicleCommand::GcsHeartbeat);
    }
    assert_eq!(s.ap.mode(), FlightMode::Hold);
    assert!((s.view.pos_m - held).norm() < 2.0);
}

fn params_dl_loss_s(s: &Script) -> f64 {
    s.params.f(Param::ComDlLossT)
}
