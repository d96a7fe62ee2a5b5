//! The live vehicle with its navigation layer, driven headless tick by tick: a hover flown on the
//! estimate (SIM_NAV_SRC = 1) beside the same hover on the truth, and a GPS loss in flight that
//! ends, as in PX4, in the position failsafe's landing and an auto-disarm.

use chadc_sitl::autopilot::{FlightMode, Param, VehicleCommand};
use chadc_sitl::link::VehicleApi;
use chadc_sitl::runner::VehicleConfig;
use chadc_sitl::runner::vehicle::Vehicle;

/// A vehicle armed and climbing to `alt_m` with `SIM_NAV_SRC` = `nav_src`, `EKF2_HGT_REF` =
/// `hgt_ref`.
fn flying(nav_src: f64, hgt_ref: f64, alt_m: f64) -> Vehicle {
    let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
    assert!(v.set_param(Param::SimNavSrc, nav_src).is_ok());
    assert!(v.set_param(Param::Ekf2HgtRef, hgt_ref).is_ok());
    assert!(v.set_param(Param::MisTakeoffAlt, alt_m).is_ok());
    // Let the estimator align and converge on the ground first (PX4 waits for it too).
    for _ in 0..5_000 {
        v.tick();
    }
    v.command(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    v.command(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    v
}

/// Over 30 s of Hold at 10 m: the largest horizontal and vertical distance of the true position
/// from the hold point, and the largest horizontal and vertical estimation error.
fn hover_error(nav_src: f64, hgt_ref: f64) -> [f64; 4] {
    let mut v = flying(nav_src, hgt_ref, 10.0);
    for _ in 0..25_000 {
        v.tick();
    }
    assert_eq!(v.autopilot().mode(), FlightMode::Hold, "takeoff done");
    let target = v.autopilot().position_target().expect("a hold target");
    let mut worst = [0.0f64; 4];
    for _ in 0..30_000 {
        v.tick();
        let p = v.sim().state().pos_m;
        let e = v.status().nav.pos_ned_m - v.status().pos_ned_m;
        for (w, x) in worst.iter_mut().zip([
            (p - target).xy().norm(),
            (p.z - target.z).abs(),
            e.xy().norm(),
            e.z.abs(),
        ]) {
            *w = w.max(x);
        }
    }
    worst
}

#[test]
fn a_hover_on_the_estimate_stays_close_to_the_hover_on_the_truth() {
    let truth = hover_error(0.0, 1.0);
    for (name, hgt_ref) in [("GNSS", 1.0), ("barometer", 0.0)] {
        let est = hover_error(1.0, hgt_ref);
        println!(
            "hover 30 s at 10 m, height from the {name}: max true distance from the hold point with truth nav {:.3} m horizontal, {:.3} m vertical; with estimated nav {:.3} m horizontal, {:.3} m vertical (estimation error up to {:.3} m horizontal, {:.3} m vertical)",
            truth[0], truth[1], est[0], est[1], est[2], est[3]
        );
        assert!(est[0] < 1.0 && est[1] < 2.0, "estimate: {est:?}");
    }
    assert!(truth[0] < 0.05 && truth[1] < 0.05, "truth: {truth:?}");
}

#[test]
fn gps_lost_in_flight_lands_and_disarms_and_reports_it() {
    let mut v = flying(0.0, 1.0, 10.0);
    for _ in 0..25_000 {
        v.tick();
    }
    let _ = v.take_events();
    assert_eq!(v.autopilot().mode(), FlightMode::Hold);
    let r = v.command(VehicleCommand::InjectFailure {
        unit: 4,
        failure_type: 1,
        instance: 0,
    });
    assert!(r.reason.is_none(), "accepted: {:?}", r.reason);
    assert_eq!(v.status().sensors.gps.satellites, 0);
    let mut landed_at = None;
    let mut texts = Vec::new();
    for k in 0..120_000 {
        v.tick();
        for e in v.take_events().iter() {
            if let chadc_sitl::autopilot::AutopilotEvent::Text { text, .. } = e {
                texts.push(*text);
            }
        }
        if landed_at.is_none() && v.autopilot().mode() == FlightMode::Land {
            landed_at = Some(k);
            assert!(v.status().sensor_unhealthy[4], "GPS health bit cleared");
            assert!(!v.status().nav.flags.pos_horiz, "position invalid");
        }
        if !v.autopilot().armed() {
            break;
        }
    }
    let at = landed_at.expect("a fallback to Land");
    assert!(
        (5_000..8_000).contains(&at),
        "falls back after EKF2_NOAID_TOUT + COM_POS_FS_DELAY: {at} ms"
    );
    assert!(!v.autopilot().armed(), "landed and disarmed");
    assert!(
        texts.iter().any(|t| t.starts_with("Failsafe activated")),
        "{texts:?}"
    );
    assert!(texts.contains(&"GPS lost: dead reckoning"), "{texts:?}");
}

/// An offboard attitude of -20 deg pitch at about hover thrust, held 3 s from a hover on the
/// estimate: the vehicle holds the commanded pitch on its estimate, so the true pitch is off by
/// the estimate's tilt error, which the acceleration's onset causes (the accelerometer's tilt
/// correction is checked against the GPS velocity's derivative, which lags). The largest true
/// error over the 3 s after the first 0.5 s: 0.9 deg with the 0.05 s low-pass of that
/// derivative, 2.3 deg with the 0.3 s it had; bounded at 1.5 deg.
#[test]
fn an_offboard_pitch_is_flown_true_to_within_the_tilt_error_of_the_estimate() {
    use chadc_sitl::autopilot::command::AttitudeSetpoint;
    let mut v = flying(1.0, 1.0, 10.0);
    for _ in 0..15_000 {
        v.tick();
    }
    let level = AttitudeSetpoint {
        q_ned: Some([1.0, 0.0, 0.0, 0.0]),
        body_rates_frd_radps: [None; 3],
        thrust: Some(0.5),
    };
    let half = (-10.0f64).to_radians();
    let pitched = AttitudeSetpoint {
        q_ned: Some([half.cos(), 0.0, half.sin(), 0.0]),
        thrust: Some(0.53),
        ..level
    };
    for _ in 0..50 {
        v.command(VehicleCommand::OffboardAttitude(level));
        v.tick();
    }
    let r = v.command(VehicleCommand::SetFlightMode(FlightMode::Offboard));
    assert_eq!(r.result, chadc_sitl::autopilot::CommandResult::Accepted);
    let mut worst_deg = 0.0f64;
    for k in 0..3_500 {
        v.command(VehicleCommand::OffboardAttitude(pitched));
        v.tick();
        if k >= 500 {
            let pitch_deg = v.status().euler_ned_rad.y.to_degrees();
            worst_deg = worst_deg.max((pitch_deg + 20.0).abs());
        }
    }
    assert_eq!(v.autopilot().mode(), FlightMode::Offboard);
    assert!(
        v.status().vel_ned_mps.x > 5.0,
        "flying north: {:?}",
        v.status().vel_ned_mps
    );
    assert!(
        worst_deg < 1.5,
        "true pitch off the commanded -20 deg by {worst_deg:.2} deg"
    );
}
