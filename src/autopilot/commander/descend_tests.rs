//! The navigation failsafe's Descend through the commander, scripted: with no horizontal
//! position it is flown on attitude (level, the heading of its entry, MPC_LAND_SPEED down on the
//! vertical loop, PX4's fixed descent thrust without a vertical velocity) and lands and disarms;
//! a Land on a dead-reckoned position stays a position drive. The script's vehicle tracks a
//! reference perfectly and, on an attitude target, moves vertically under the commanded thrust
//! (level: no horizontal motion); time is passed in.

use super::test_support::HOVER_THRUST_N as HOVER_N;
use super::*;
use crate::autopilot::manual::{GRAVITY_MPS2, THRUST_FULL_SCALE_HOVERS};
use crate::autopilot::nav_failsafe::{Fallback, NavView};
use crate::nav::HeightSource;

const DT: f64 = 0.002;

struct Script {
    ap: Autopilot,
    params: ParamTable,
    view: VehicleView,
    /// The drive of the last step.
    last: DriveRequest,
}

impl Script {
    /// Flying at `alt_m` in Hold on a good estimate.
    fn hovering(alt_m: f64) -> Self {
        let mut s = Script {
            ap: Autopilot::new(Geodetic::default()),
            params: ParamTable::new(),
            view: VehicleView {
                nav: NavView::all_valid(),
                ..super::test_support::grounded_view()
            },
            last: DriveRequest::Idle,
        };
        super::test_support::command_takeoff(&mut s.ap, &s.view, &mut s.params, alt_m);
        s.run(20.0);
        assert_eq!(s.ap.mode(), FlightMode::Hold);
        assert!((s.view.pos_m.z - alt_m).abs() < 0.1, "{:?}", s.view.pos_m);
        s
    }

    fn step(&mut self) {
        self.view.time_us += (DT * 1e6) as u64;
        self.last = self.ap.step(&self.view, &self.params, DT);
        match self.last {
            DriveRequest::Open(u) => super::test_support::lift_past_hover(&mut self.view, &u),
            DriveRequest::Closed(r) => {
                super::test_support::track(&mut self.view, &r);
                self.view.thrust_n = 0.0;
            }
            DriveRequest::Attitude(t) => {
                // Level, as commanded: the thrust moves the vehicle vertically only.
                let u1 = t.thrust_n.unwrap_or(self.view.thrust_n);
                self.view.thrust_n = u1;
                let m = self.view.hover_thrust_n / GRAVITY_MPS2;
                if !(self.view.on_ground && u1 <= self.view.hover_thrust_n) {
                    self.view.vel_mps.z += (u1 / m - GRAVITY_MPS2) * DT;
                    self.view.pos_m.z += self.view.vel_mps.z * DT;
                }
                if self.view.pos_m.z <= 0.0 {
                    self.view.pos_m.z = 0.0;
                    self.view.vel_mps.z = 0.0;
                    self.view.on_ground = true;
                }
            }
            DriveRequest::Idle => self.view.thrust_n = 0.0,
        }
    }

    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            self.step();
        }
    }

    /// Step until `until` holds (at most `bound_s`); the seconds it took.
    fn run_until(&mut self, bound_s: f64, until: impl Fn(&Script) -> bool) -> Option<f64> {
        let n = (bound_s / DT).round() as usize;
        (0..n).find_map(|k| {
            self.step();
            until(self).then_some(k as f64 * DT)
        })
    }

    fn attitude(&self) -> Option<AttitudeTarget> {
        match self.last {
            DriveRequest::Attitude(t) => Some(t),
            _ => None,
        }
    }
}

/// Roll, pitch, yaw of an attitude target (rad).
fn euler(t: &AttitudeTarget) -> (f64, f64, f64) {
    t.attitude
        .map(|q| q.euler_angles())
        .unwrap_or((f64::NAN, f64::NAN, f64::NAN))
}

#[test]
fn descend_without_a_horizontal_position_is_level_at_the_entry_heading_and_lands() {
    let mut s = Script::hovering(10.0);
    s.view.yaw_rad = 0.4;
    s.run(0.5);
    let mut lost = NavView::all_valid();
    lost.flags.pos_horiz = false;
    lost.flags.velocity_horiz = false;
    lost.flags.global = false;
    lost.gps_ok = false;
    s.view.nav = lost;
    let t = s
        .run_until(3.0, |s| s.ap.mode() == FlightMode::Land)
        .expect("the fallback");
    assert!((0.9..1.1).contains(&t), "after COM_POS_FS_DELAY: {t} s");
    assert_eq!(s.ap.nav_failsafe.active(), Some(Fallback::Descend));
    // The estimate now dead-reckons away (and the heading estimate wanders): no horizontal
    // position or velocity control answers it, the heading of the entry is held.
    s.view.pos_m.x += 30.0;
    s.view.vel_mps.x = 2.0;
    s.view.vel_mps.y = -1.5;
    let mut worst_tilt = 0.0f64;
    let mut sink = 0.0f64;
    for _ in 0..2500 {
        s.view.yaw_rad = 0.4 + 0.2 * (s.view.time_us as f64 * 1e-6).sin();
        s.step();
        let a = s.attitude().expect("an attitude-level drive in Descend");
        let (phi, theta, psi) = euler(&a);
        worst_tilt = worst_tilt.max(phi.abs()).max(theta.abs());
        assert!((psi - 0.4).abs() < 1e-9, "the heading of the entry: {psi}");
        sink = sink.min(s.view.vel_mps.z);
    }
    assert!(worst_tilt < 1e-12, "level: {worst_tilt} rad");
    // MPC_LAND_SPEED down (0.7 m/s), the land detector's descent intent the same.
    let land = s.params.f(Param::MpcLandSpeed);
    assert!(
        (s.view.vel_mps.z + land).abs() < 0.05,
        "{}",
        s.view.vel_mps.z
    );
    assert!(sink > -land - 0.2, "no faster than the land speed: {sink}");
    assert_eq!(s.ap.attitude_climb_sp_mps, Some(-land));
    assert_eq!(s.ap.landed_state(), LandedState::Landing);
    // Down, detected landed, idle, disarmed after COM_DISARM_LAND.
    let down = s
        .run_until(30.0, |s| !s.ap.armed())
        .expect("landed and disarmed");
    assert!(s.view.on_ground && s.view.pos_m.z == 0.0);
    let fall_s = 10.0 / land;
    assert!(down > fall_s - 6.0 && down < fall_s + 4.0, "{down} s");
    assert!(matches!(s.last, DriveRequest::Idle));
}

#[test]
fn land_on_a_dead_reckoned_position_stays_a_position_drive() {
    let mut s = Script::hovering(10.0);
    // The position only dead-reckons and its accuracy is past COM_POS_FS_EPH: Land, which runs
    // on the relaxed position.
    let mut dr = NavView::all_valid();
    dr.gps_ok = false;
    dr.flags.dead_reckoning = true;
    dr.eph_m = 8.0;
    s.view.nav = dr;
    s.run_until(3.0, |s| s.ap.mode() == FlightMode::Land)
        .expect("the fallback");
    assert_eq!(s.ap.nav_failsafe.active(), Some(Fallback::Land));
    let hold = s.view.pos_m;
    let mut climb = 0.0;
    for _ in 0..1000 {
        s.step();
        let DriveRequest::Closed(r) = s.last else {
            panic!("a position / velocity drive: {:?}", s.last);
        };
        assert!(
            (r.pos_m.xy() - hold.xy()).norm() < 1e-6,
            "holds the position"
        );
        climb = r.vel_mps.z;
    }
    assert!(climb < -0.5, "descending: {climb}");
    s.run_until(60.0, |s| !s.ap.armed())
        .expect("landed and disarmed");
}

#[test]
fn descend_without_a_vertical_velocity_thrusts_px4_s_fixed_fraction_and_idles_on_contact() {
    let mut s = Script::hovering(3.0);
    let mut blind = NavView::all_valid();
    blind.flags.pos_horiz = false;
    blind.flags.velocity_horiz = false;
    blind.flags.pos_vert = false;
    blind.flags.velocity_vert = false;
    blind.gps_ok = false;
    blind.height_source = HeightSource::None;
    s.view.nav = blind;
    s.run_until(3.0, |s| s.ap.mode() == FlightMode::Land)
        .expect("the fallback");
    assert_eq!(s.ap.nav_failsafe.active(), Some(Fallback::Descend));
    s.step();
    let a = s.attitude().expect("an attitude-level drive");
    let (phi, theta, _) = euler(&a);
    assert!(phi.abs() < 1e-12 && theta.abs() < 1e-12);
    // hover (1 - 0.3 / g): PX4's constant 0.3 m/s^2 down, whatever the (unknown) climb rate.
    let want = HOVER_N * (1.0 - 0.3 / GRAVITY_MPS2);
    assert!(
        (a.thrust_n.unwrap_or_default() - want).abs() < 1e-9,
        "{a:?}"
    );
    s.view.vel_mps.z = 5.0;
    s.step();
    let a = s.attitude().expect("an attitude-level drive");
    assert!(
        (a.thrust_n.unwrap_or_default() - want).abs() < 1e-9,
        "open loop"
    );
    s.view.vel_mps.z = 0.0;
    let t = s
        .run_until(20.0, |s| s.view.on_ground)
        .expect("touches down");
    assert!(t > 3.0, "a slow descent: {t} s");
    s.step();
    if let Some(a) = s.attitude() {
        let thr_min = s.params.f(Param::MpcThrMin) * THRUST_FULL_SCALE_HOVERS * HOVER_N;
        assert!(
            (a.thrust_n.unwrap_or_default() - thr_min).abs() < 1e-9,
            "MPC_THR_MIN"
        );
    }
    s.run_until(10.0, |s| !s.ap.armed())
        .expect("landed and disarmed");
}
