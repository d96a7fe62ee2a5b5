use super::*;
use crate::sensors::failure::FailureType;
use crate::sensors::{SensorConfig, Sensors, Truth};

const DT_US: u64 = 1000;

/// A flight: position and velocity (NED), yaw `yaw(t)` turning at `yaw_rate`; level, or pitched
/// by `pitch_rad` and accelerating north as a thrust-aligned airframe at that pitch does
/// (`g tan(-pitch)`, height kept; used without a turn).
struct Flight {
    pos0: Vector3<f64>,
    vel: Vector3<f64>,
    yaw0: f64,
    yaw_rate: f64,
    pitch_rad: f64,
}

impl Flight {
    fn hover(down_m: f64, yaw: f64) -> Self {
        Flight {
            pos0: Vector3::new(0.0, 0.0, down_m),
            vel: Vector3::zeros(),
            yaw0: yaw,
            yaw_rate: 0.0,
            pitch_rad: 0.0,
        }
    }

    /// The acceleration (NED) the pitch gives.
    fn acc(&self) -> Vector3<f64> {
        Vector3::new(-9.81 * self.pitch_rad.tan(), 0.0, 0.0)
    }

    fn truth(&self, time_us: u64) -> Truth {
        let t = time_us as f64 * 1e-6;
        let a = self.acc();
        Truth {
            time_us,
            pos_ned_m: self.pos0 + self.vel * t + 0.5 * a * t * t,
            vel_ned_mps: self.vel + a * t,
            euler_ned_rad: Vector3::new(0.0, self.pitch_rad, self.yaw0 + self.yaw_rate * t),
            rates_frd_radps: Vector3::new(0.0, 0.0, self.yaw_rate),
            home: Geodetic::default(),
        }
    }
}

struct Rig {
    sensors: Sensors,
    nav: Estimator,
    flight: Flight,
    t_us: u64,
}

impl Rig {
    /// Starting from the truth (as a headless run does).
    fn new(flight: Flight, config: NavConfig) -> Self {
        let mut nav = Estimator::new(config);
        let t0 = flight.truth(0);
        nav.reset_to(0, t0.pos_ned_m, t0.vel_ned_mps, t0.euler_ned_rad);
        Rig {
            sensors: Sensors::new(SensorConfig::default()),
            nav,
            flight,
            t_us: 0,
        }
    }

    /// Aligning itself from the first samples (as the live vehicle does).
    fn cold(flight: Flight, config: NavConfig) -> Self {
        Rig {
            nav: Estimator::new(config),
            ..Rig::new(flight, config)
        }
    }

    /// Run for `s` seconds; `each` sees every estimate with its truth.
    fn run(&mut self, s: f64, mut each: impl FnMut(&NavEstimate, &Truth)) {
        let n = (s * 1e6 / DT_US as f64) as u64;
        for _ in 0..n {
            self.t_us += DT_US;
            let truth = self.flight.truth(self.t_us);
            self.sensors.feed(&truth);
            let e = *self
                .nav
                .update(self.t_us, self.sensors.outputs(), &truth.home);
            each(&e, &truth);
        }
    }

    fn fail(&mut self, unit: SensorUnit, f: FailureType) {
        self.sensors.set_failure(unit, f, self.t_us);
    }

    fn est(&self) -> NavEstimate {
        *self.nav.estimate()
    }

    fn truth(&self) -> Truth {
        self.flight.truth(self.t_us)
    }
}

fn gnss() -> NavConfig {
    NavConfig::default()
}

fn baro() -> NavConfig {
    NavConfig {
        hgt_ref: HeightSource::Baro,
        ..NavConfig::default()
    }
}

#[test]
fn hover_estimate_converges_to_the_truth_with_every_flag_good() {
    let mut rig = Rig::cold(Flight::hover(0.0, 0.7), gnss());
    rig.run(20.0, |_, _| {});
    let mut worst_pos = 0.0f64;
    let mut worst_att = 0.0f64;
    rig.run(20.0, |e, t| {
        worst_pos = worst_pos.max((e.pos_ned_m - t.pos_ned_m).xy().norm());
        worst_att = worst_att.max((e.euler_ned_rad - t.euler_ned_rad).abs().max());
    });
    let e = rig.est();
    assert!(worst_pos < 0.5, "horizontal error up to {worst_pos}");
    assert!(worst_att < 0.02, "attitude error up to {worst_att}");
    let f = e.flags;
    assert!(f.attitude && f.heading && f.pos_horiz && f.pos_vert && f.global);
    assert!(!f.dead_reckoning && !f.gps_glitch);
    assert_eq!(e.height_source, HeightSource::Gnss);
    assert!(e.eph_m > 0.0 && e.eph_m < 1.0, "eph {}", e.eph_m);
}

#[test]
fn a_moving_turning_vehicle_is_tracked() {
    let flight = Flight {
        pos0: Vector3::new(0.0, 0.0, -10.0),
        vel: Vector3::new(3.0, -1.0, -0.5),
        yaw0: 0.0,
        yaw_rate: 0.3,
        pitch_rad: 0.0,
    };
    let mut rig = Rig::new(flight, baro());
    rig.run(30.0, |_, _| {});
    let (e, t) = (rig.est(), rig.truth());
    assert!(
        (e.vel_ned_mps - t.vel_ned_mps).norm() < 0.2,
        "{:?}",
        e.vel_ned_mps
    );
    assert!((e.pos_ned_m - t.pos_ned_m).norm() < 1.0);
    // Yaw is continuous: 9 rad turned.
    assert!(
        (e.euler_ned_rad.z - t.euler_ned_rad.z).abs() < 0.05,
        "{}",
        e.euler_ned_rad.z
    );
    assert_eq!(e.height_source, HeightSource::Baro);
}

#[test]
fn gps_off_dead_reckons_then_loses_the_position_and_falls_back_to_baro_height() {
    let mut rig = Rig::new(Flight::hover(-10.0, 0.0), gnss());
    rig.run(20.0, |_, _| {});
    rig.fail(SensorUnit::Gps, FailureType::Off);
    rig.run(1.0, |_, _| {});
    assert!(rig.est().flags.pos_horiz, "still dead reckoning");
    rig.run(2.0, |_, _| {});
    let e = rig.est();
    assert!(e.flags.dead_reckoning && e.flags.pos_horiz);
    assert_eq!(
        e.height_source,
        HeightSource::Baro,
        "fallback to the barometer"
    );
    rig.run(4.0, |_, _| {});
    let e = rig.est();
    assert!(!e.flags.pos_horiz && !e.flags.global && !e.flags.velocity_horiz);
    assert!(e.flags.pos_vert, "the barometer keeps the height");
    assert!((e.pos_ned_m.z - rig.truth().pos_ned_m.z).abs() < 0.5);
    assert!(e.flags.heading, "the magnetometer keeps the heading");
    // GPS back: position valid again, the preferred height source again.
    rig.fail(SensorUnit::Gps, FailureType::Ok);
    rig.run(3.0, |_, _| {});
    let e = rig.est();
    assert!(e.flags.pos_horiz && e.flags.global);
    assert_eq!(e.height_source, HeightSource::Gnss);
}

/// A vehicle pitched 10 deg nose down, accelerating north at g tan 10 deg, loses its GPS: the
/// accelerometer (thrust-aligned, it reads the body axis whatever the tilt) can no longer be
/// checked against a known acceleration, and the tilt is held on the gyroscope: after 10 s
/// unaided the pitch estimate is still within 0.5 deg of the truth (the accelerometer pulling it
/// towards level against an assumed zero acceleration took it 11 deg off in that time).
/// With the GPS back, the tilt is corrected again.
#[test]
fn an_accelerating_vehicle_keeps_its_tilt_estimate_without_gps() {
    let flight = Flight {
        pitch_rad: (-10.0f64).to_radians(),
        ..Flight::hover(-10.0, 0.0)
    };
    let mut rig = Rig::new(flight, gnss());
    rig.run(5.0, |_, _| {});
    let pitch_err_deg =
        |e: &NavEstimate, t: &Truth| (e.euler_ned_rad.y - t.euler_ned_rad.y).abs().to_degrees();
    let aided = pitch_err_deg(&rig.est(), &rig.truth());
    assert!(aided < 0.5, "aided pitch error {aided} deg");
    rig.fail(SensorUnit::Gps, FailureType::Off);
    let mut worst = 0.0f64;
    rig.run(10.0, |e, t| worst = worst.max(pitch_err_deg(e, t)));
    assert!(worst < 0.5, "unaided pitch error up to {worst} deg");
    rig.fail(SensorUnit::Gps, FailureType::Ok);
    rig.run(5.0, |_, _| {});
    let again = pitch_err_deg(&rig.est(), &rig.truth());
    assert!(again < 0.5, "aided again: pitch error {again} deg");
}

#[test]
fn baro_off_or_stuck_falls_back_to_gnss_without_a_jump() {
    for failure in [FailureType::Off, FailureType::Stuck, FailureType::Garbage] {
        let mut rig = Rig::new(Flight::hover(-5.0, 0.0), baro());
        rig.run(15.0, |_, _| {});
        assert_eq!(rig.est().height_source, HeightSource::Baro);
        let z0 = rig.est().pos_ned_m.z;
        rig.fail(SensorUnit::Baro, failure);
        let mut worst = 0.0f64;
        rig.run(10.0, |e, _| worst = worst.max((e.pos_ned_m.z - z0).abs()));
        let e = rig.est();
        assert_eq!(e.height_source, HeightSource::Gnss, "{failure:?}");
        assert!(e.flags.pos_vert && e.flags.pos_horiz);
        assert!(worst < 0.5, "{failure:?}: height moved {worst}");
    }
}

#[test]
fn a_wrong_baro_is_refused_then_given_up() {
    let mut rig = Rig::new(Flight::hover(-5.0, 0.0), baro());
    rig.run(15.0, |_, _| {});
    rig.fail(SensorUnit::Baro, FailureType::Wrong);
    rig.run(1.0, |_, _| {});
    assert!(
        rig.est().ratios.pos_vert > 1.0,
        "100 m off is beyond the gate"
    );
    rig.run(5.0, |_, _| {});
    let e = rig.est();
    assert_eq!(e.height_source, HeightSource::Gnss);
    assert!((e.pos_ned_m.z + 5.0).abs() < 0.5, "{}", e.pos_ned_m.z);
}

#[test]
fn mag_off_keeps_the_heading_with_gps_and_loses_it_without() {
    let mut rig = Rig::new(Flight::hover(-5.0, 1.0), gnss());
    rig.run(15.0, |_, _| {});
    rig.fail(SensorUnit::Mag, FailureType::Off);
    rig.run(10.0, |_, _| {});
    let e = rig.est();
    assert!(e.flags.heading, "GPS keeps the heading observable");
    assert!((e.euler_ned_rad.z - 1.0).abs() < 0.05);
    rig.fail(SensorUnit::Gps, FailureType::Off);
    rig.run(8.0, |_, _| {});
    assert!(!rig.est().flags.heading);
}

#[test]
fn a_wrong_gps_is_a_glitch_then_a_reset() {
    let mut rig = Rig::new(Flight::hover(-5.0, 0.0), baro());
    rig.run(15.0, |_, _| {});
    rig.fail(SensorUnit::Gps, FailureType::Wrong);
    rig.run(1.0, |_, _| {});
    let e = rig.est();
    assert!(e.flags.gps_glitch && e.flags.pos_horiz);
    assert!(e.pos_ned_m.xy().norm() < 1.0, "the jump is refused");
    rig.run(6.0, |_, _| {});
    let e = rig.est();
    assert!(
        e.pos_ned_m.x > 100_000.0,
        "reset to the (wrong) GPS after 5 s: {}",
        e.pos_ned_m.x
    );
}

#[test]
fn imu_off_invalidates_the_attitude() {
    let mut rig = Rig::new(Flight::hover(0.0, 0.0), gnss());
    rig.run(5.0, |_, _| {});
    assert!(rig.est().flags.attitude);
    rig.fail(SensorUnit::Gyro, FailureType::Off);
    rig.fail(SensorUnit::Accel, FailureType::Off);
    rig.run(0.2, |_, _| {});
    assert!(!rig.est().flags.attitude);
    assert!(!rig.nav.sensor_fresh(SensorUnit::Gyro, rig.t_us));
    assert!(rig.nav.sensor_fresh(SensorUnit::Mag, rig.t_us));
}

#[test]
fn a_cold_start_in_the_air_takes_the_gnss_height() {
    let mut rig = Rig::cold(Flight::hover(-10.0, -2.0), gnss());
    rig.run(10.0, |_, _| {});
    let (e, t) = (rig.est(), rig.truth());
    assert!(
        (e.pos_ned_m - t.pos_ned_m).norm() < 1.0,
        "{:?}",
        e.pos_ned_m
    );
    assert!((e.euler_ned_rad.z + 2.0).abs() < 0.05);
    assert!(e.flags.pos_horiz && e.flags.pos_vert);
}

#[test]
fn the_same_samples_give_the_same_estimate() {
    let run = || {
        let mut rig = Rig::new(Flight::hover(-2.0, 0.3), gnss());
        rig.run(3.0, |_, _| {});
        rig.est()
    };
    assert_eq!(run(), run());
}

#[test]
fn with_the_gnss_as_reference_the_barometer_learns_its_offset_and_keeps_the_height_without_gnss() {
    let mut rig = Rig::new(Flight::hover(-5.0, 0.0), gnss());
    // A pressure offset of 30 Pa (about 2.5 m of pressure altitude) to be learned.
    rig.sensors.configure(SensorConfig {
        baro_offset_pa: 30.0,
        ..SensorConfig::default()
    });
    rig.run(40.0, |_, _| {});
    let mut sum = 0.0;
    let mut n = 0.0;
    rig.run(20.0, |e, t| {
        sum += (e.pos_ned_m.z - t.pos_ned_m.z).powi(2);
        n += 1.0;
    });
    let rms = (sum / n).sqrt();
    println!("height error rms on GNSS + barometer {rms:.3} m");
    assert!(rms < 0.15, "height error rms {rms}");
    // The GNSS gone: the barometer is the source with the offset it learned; the height holds.
    let before = rig.est().pos_ned_m.z;
    rig.fail(SensorUnit::Gps, FailureType::Off);
    let mut worst = 0.0f64;
    rig.run(10.0, |e, t| {
        worst = worst.max((e.pos_ned_m.z - t.pos_ned_m.z).abs());
    });
    assert_eq!(rig.est().height_source, HeightSource::Baro);
    assert!(rig.est().flags.pos_vert);
    println!("after the GNSS loss: {before:.3} m, error up to {worst:.3} m");
    assert!(
        worst < 0.3,
        "height error after the GNSS loss up to {worst}"
    );
}
