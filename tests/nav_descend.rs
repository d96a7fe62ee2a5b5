//! The navigation failsafe's Descend on the live vehicle flown on its estimate (SIM_NAV_SRC = 1),
//! headless with scripted time: GPS OFF injected in a 10 m hover; the horizontal position
//! dead-reckons for EKF2_NOAID_TOUT, is then invalid, and the fallback is Descend. Descend flies
//! on attitude alone, level at the heading it had (PX4's FlightTaskDescend): the vehicle lands
//! and disarms, and its true horizontal drift from the failure to the touchdown is bounded by
//! what a level vehicle drifts, not by the dead-reckoned estimate's drift (docs/nav.md,
//! "Failsafes").

use chadc_sitl::autopilot::{AutopilotEvent, FlightMode, Param, VehicleCommand};
use chadc_sitl::link::VehicleApi;
use chadc_sitl::runner::VehicleConfig;
use chadc_sitl::runner::vehicle::Vehicle;

/// Longest flight after the failure (ticks of 1 ms): the descent from 10 m at MPC_LAND_SPEED
/// takes about 15 s, the fallback 6 s, the auto-disarm COM_DISARM_LAND 2 s.
const BOUND_TICKS: u64 = 120_000;

/// What the flight after the failure did.
#[derive(Debug)]
struct Outcome {
    /// Ticks from the injection to the fallback to Land (AUTO.LAND: Land or Descend).
    fallback_ms: u64,
    /// Ticks from the injection to the disarm (None: not within the bound).
    disarm_ms: Option<u64>,
    /// True horizontal distance from the position at the injection, at the disarm (m).
    drift_m: f64,
    /// The largest true horizontal distance from there while airborne (m).
    drift_max_m: f64,
    /// True horizontal distance from the position at the fallback to the touchdown (m).
    descent_drift_m: f64,
    /// Seconds from the fallback to the disarm.
    descent_s: f64,
    /// True horizontal speed at the fallback (m/s).
    fallback_speed_mps: f64,
    /// The texts said after the injection.
    texts: Vec<&'static str>,
}

/// A vehicle on the estimate with these sensor noise and height reference, converged 5 s on the
/// ground.
fn on_the_estimate(seed: i32, hgt_ref: i32) -> Vehicle {
    let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
    for (p, x) in [
        (Param::SimNavSrc, 1.0),
        (Param::SimSensSeed, f64::from(seed)),
        (Param::Ekf2HgtRef, f64::from(hgt_ref)),
        (Param::MisTakeoffAlt, 10.0),
    ] {
        assert!(v.set_param(p, x).is_ok(), "{}", p.def().name);
    }
    for _ in 0..5_000 {
        v.tick();
    }
    v
}

fn gps_off_in_a_hover(seed: i32, hgt_ref: i32) -> Outcome {
    let mut v = on_the_estimate(seed, hgt_ref);
    for cmd in VehicleCommand::ARM_AND_TAKE_OFF {
        assert!(v.command(cmd).reason.is_none());
    }
    for _ in 0..25_000 {
        v.tick();
    }
    assert_eq!(v.autopilot().mode(), FlightMode::Hold, "took off and holds");
    gps_off(v)
}

/// `mission/plans/square.plan` (take off to 10 m, 40 m legs at MPC_XY_CRUISE, RTL), the GPS
/// switched off 4 s into the first leg, at speed.
fn gps_off_in_a_mission(seed: i32, hgt_ref: i32) -> Outcome {
    let mut v = on_the_estimate(seed, hgt_ref);
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/plans/square.plan");
    v.preload_plan(chadc_sitl::plan::load(&path).expect("plan"))
        .expect("preloaded");
    for cmd in [
        VehicleCommand::SetFlightMode(FlightMode::Mission),
        VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        },
    ] {
        assert!(v.command(cmd).reason.is_none(), "{cmd:?}");
    }
    let mut on_leg = None;
    for k in 0..60_000u64 {
        v.tick();
        if on_leg.is_none() && v.autopilot().mission_progress().0 >= 1 {
            on_leg = Some(k);
        }
        if on_leg.is_some_and(|t| k >= t + 4_000) {
            break;
        }
    }
    assert!(on_leg.is_some(), "on the first leg");
    assert!(v.sim().state().vel_mps.xy().norm() > 2.0, "at speed");
    gps_off(v)
}

/// MAV_CMD_INJECT_FAILURE GPS (4) OFF (1), the events so far dropped.
fn inject_gps_off(v: &mut Vehicle) {
    let _ = v.take_events();
    let r = v.command(VehicleCommand::InjectFailure {
        unit: 4,
        failure_type: 1,
        instance: 0,
    });
    assert!(r.reason.is_none(), "GPS OFF accepted: {:?}", r.reason);
}

/// GPS OFF now; fly to the disarm (or the bound) and measure.
fn gps_off(mut v: Vehicle) -> Outcome {
    inject_gps_off(&mut v);
    let start = v.sim().state().pos_m.xy();
    let mut fallback = None;
    let mut drift_max = 0.0f64;
    let mut texts = Vec::new();
    for k in 0..BOUND_TICKS {
        v.tick();
        for e in v.take_events().iter() {
            if let AutopilotEvent::Text { text, .. } = e {
                texts.push(*text);
            }
        }
        let p = v.sim().state().pos_m.xy();
        if fallback.is_none() && v.autopilot().mode() == FlightMode::Land {
            fallback = Some((k, p, v.sim().state().vel_mps.xy().norm()));
        }
        if v.autopilot().airborne() {
            drift_max = drift_max.max((p - start).norm());
        }
        let disarmed = !v.autopilot().armed();
        if disarmed || k + 1 == BOUND_TICKS {
            let (at, from, speed) = fallback.expect("a fallback before the disarm");
            return Outcome {
                fallback_ms: at,
                disarm_ms: disarmed.then_some(k),
                drift_m: (p - start).norm(),
                drift_max_m: drift_max,
                descent_drift_m: (p - from).norm(),
                descent_s: (k - at) as f64 * 1e-3,
                fallback_speed_mps: speed,
                texts,
            };
        }
    }
    unreachable!("the loop returns on its last tick")
}

#[test]
fn gps_off_in_a_hover_on_the_estimate_descends_level_and_disarms_close_by() {
    let mut worst = 0.0f64;
    for (seed, hgt_ref) in [(1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (1, 0), (2, 0)] {
        let o = gps_off_in_a_hover(seed, hgt_ref);
        println!(
            "seed {seed}, EKF2_HGT_REF {hgt_ref}: fallback {:.1} s after GPS OFF, disarmed after {:?} ms; true drift {:.2} m at the disarm (largest {:.2} m), {:.2} m in the {:.1} s from the fallback ({:.2} m/s, a uniform {:.3} m/s^2)",
            o.fallback_ms as f64 * 1e-3,
            o.disarm_ms,
            o.drift_m,
            o.drift_max_m,
            o.descent_drift_m,
            o.descent_s,
            o.descent_drift_m / o.descent_s.max(1e-3),
            2.0 * o.drift_m / (o.disarm_ms.unwrap_or(BOUND_TICKS) as f64 * 1e-3).powi(2)
        );
        assert!(
            o.texts
                .contains(&"Failsafe activated: Autopilot disengaged, switching to Descend"),
            "{:?}",
            o.texts
        );
        assert!(
            (5_000..8_000).contains(&o.fallback_ms),
            "EKF2_NOAID_TOUT + COM_POS_FS_DELAY: {o:?}"
        );
        let disarm_ms = o.disarm_ms.expect("landed and disarmed");
        assert!(disarm_ms < 40_000, "{o:?}");
        // The bound: a vehicle held level on its estimate drifts at g times the tilt error the
        // estimate has once nothing aids it (the accelerometer of a thrust-aligned airframe
        // cannot show it, so the estimator holds the tilt on the gyroscope; 0.014-0.038 m/s^2
        // averaged from the failure to the disarm here), over the 6 s of dead reckoning and
        // the 17 s descent at MPC_LAND_SPEED: 3.5 to 9.8 m measured on these seeds (2.7 to
        // 14.8 m when the accelerometer kept pulling the unaided tilt towards level).
        assert!(o.drift_max_m < DRIFT_BOUND_M, "{o:?}");
        worst = worst.max(o.drift_max_m);
    }
    println!("worst true drift {worst:.2} m (bound {DRIFT_BOUND_M} m)");
}

/// The largest true horizontal drift from the fallback to the disarm in the mission (m).
const MISSION_DRIFT_BOUND_M: f64 = 35.0;

/// The largest true horizontal drift from the failure to the disarm (m); see the test.
const DRIFT_BOUND_M: f64 = 15.0;

#[test]
fn gps_off_in_a_mission_on_the_estimate_descends_level_coasting_and_disarms() {
    for seed in [1, 2, 3] {
        let o = gps_off_in_a_mission(seed, 1);
        println!(
            "mission, seed {seed}: fallback {:.1} s after GPS OFF at {:.2} m/s, disarmed after {:?} ms; true drift {:.2} m at the disarm (largest {:.2} m), {:.2} m in the {:.1} s from the fallback",
            o.fallback_ms as f64 * 1e-3,
            o.fallback_speed_mps,
            o.disarm_ms,
            o.drift_m,
            o.drift_max_m,
            o.descent_drift_m,
            o.descent_s,
        );
        assert!(o.disarm_ms.is_some(), "landed and disarmed: {o:?}");
        // Level on the estimate with no horizontal control, coasting at the speed the dead
        // reckoning left (about 1 m/s at the fallback): 9.4-23.5 m from the fallback to the
        // touchdown on these seeds. Before the estimator held the unaided tilt on the
        // gyroscope, the accelerometer pulled the estimate "level" while the vehicle kept up to
        // 8 deg of the corner's braking pitch (a thrust-aligned airframe's accelerometer
        // cannot tell): 90-94 m; Descend flown on the dead-reckoned position went 109-117 m.
        assert!(o.descent_drift_m < MISSION_DRIFT_BOUND_M, "{o:?}");
    }
}

/// A Land the user chose loses its position the same way: PX4's Land needs a local position, so
/// at EKF2_NOAID_TOUT + COM_POS_FS_DELAY it goes on as Descend (on attitude, level) and the
/// vehicle lands and disarms; before, the user's Land kept descending on the dead-reckoned
/// position with no failsafe at all.
#[test]
fn gps_off_in_a_user_land_goes_on_as_descend_and_disarms() {
    let mut v = on_the_estimate(1, 1);
    // Land from 20 m, so the descent outlasts the 6 s until the position is given up.
    assert!(v.set_param(Param::MisTakeoffAlt, 20.0).is_ok());
    for cmd in VehicleCommand::ARM_AND_TAKE_OFF {
        assert!(v.command(cmd).reason.is_none());
    }
    for _ in 0..30_000 {
        v.tick();
    }
    assert!(
        v.sim().state().pos_m.z > 19.0,
        "at 20 m: {:?}",
        v.sim().state().pos_m
    );
    let r = v.command(VehicleCommand::SetFlightMode(FlightMode::Land));
    assert!(r.reason.is_none(), "{r:?}");
    inject_gps_off(&mut v);
    let mut descend_at = None;
    for k in 0..BOUND_TICKS {
        v.tick();
        for e in v.take_events().iter() {
            if let AutopilotEvent::Text { text, .. } = e
                && text.contains("switching to Descend")
            {
                descend_at.get_or_insert(k);
            }
        }
        if !v.autopilot().armed() {
            break;
        }
    }
    let at = descend_at.expect("Descend after the position was given up");
    assert!((5_000..8_000).contains(&at), "Descend at {at} ms");
    assert!(!v.autopilot().armed(), "landed and disarmed");
    assert_eq!(v.autopilot().mode(), FlightMode::Land, "shown as AUTO.LAND");
}
