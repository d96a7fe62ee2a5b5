use std::f64::consts::FRAC_PI_2;

use super::*;

const DT_US: u64 = 1000;

fn at_rest(time_us: u64) -> Truth {
    Truth {
        time_us,
        pos_ned_m: Vector3::zeros(),
        vel_ned_mps: Vector3::zeros(),
        euler_ned_rad: Vector3::zeros(),
        rates_frd_radps: Vector3::zeros(),
        home: Geodetic::default(),
    }
}

/// Feed `n` ticks of `truth(k)`, calling `each` after every feed.
fn run(s: &mut Sensors, n: u64, truth: impl Fn(u64) -> Truth, mut each: impl FnMut(&Sensors)) {
    for k in 0..n {
        s.feed(&truth(k));
        each(s);
    }
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn without_noise_every_sensor_reads_the_truth_at_rest() {
    let mut s = Sensors::new(SensorConfig::default().noiseless());
    run(&mut s, 100, |k| at_rest(k * DT_US), |_| {});
    let o = s.outputs();
    assert_eq!(o.imu.accel_frd_mps2, Vector3::new(0.0, 0.0, -9.81));
    assert_eq!(o.imu.gyro_frd_radps, Vector3::zeros());
    let home = Geodetic::default();
    let field = geomag::field_ned_gauss(home.lat_deg, home.lon_deg, home.alt_amsl_m);
    assert!(
        (o.mag.field_frd_gauss - field).norm() < 1e-12,
        "level, north: FRD = NED"
    );
    assert_eq!(o.baro.pressure_pa, atmosphere::pressure_pa(488.0));
    assert!((o.baro.pressure_alt_m - 488.0).abs() < 1e-6);
    assert!((o.baro.temperature_degc - (288.15 - 0.0065 * 488.0 - 273.15)).abs() < 1e-9);
    assert_eq!(
        (o.gps.lat_deg, o.gps.lon_deg, o.gps.alt_amsl_m),
        (home.lat_deg, home.lon_deg, home.alt_amsl_m)
    );
    assert_eq!(o.gps.vel_ned_mps, Vector3::zeros());
    assert_eq!((o.gps.fix, o.gps.satellites), (GpsFix::Fix3d, 10));
    assert_eq!(o.gps.eph_m, 0.0, "no noise: exact");
}

#[test]
fn without_noise_the_body_sees_gravity_and_the_field_rotated_and_feels_acceleration() {
    let mut s = Sensors::new(SensorConfig::default().noiseless());
    // Yawed 90 deg (nose east), rolled 30 deg right, rotating, accelerating (1, 2, -3) m/s^2.
    let euler = Vector3::new(30f64.to_radians(), 0.0, FRAC_PI_2);
    let rates = Vector3::new(0.1, -0.2, 0.3);
    let acc = Vector3::new(1.0, 2.0, -3.0);
    let truth = |k: u64| Truth {
        time_us: k * DT_US,
        vel_ned_mps: acc * (k as f64 * 1e-3),
        euler_ned_rad: euler,
        rates_frd_radps: rates,
        ..at_rest(k * DT_US)
    };
    run(&mut s, 10, truth, |_| {});
    let o = s.outputs();
    let to_body = frames::rotation_frd_to_ned(euler).inverse();
    let expect = to_body * (acc - Vector3::new(0.0, 0.0, 9.81));
    assert!((o.imu.accel_frd_mps2 - expect).norm() < 1e-9, "{:?}", o.imu);
    assert!((o.accel_ned_mps2 - acc).norm() < 1e-9);
    assert_eq!(o.imu.gyro_frd_radps, rates);
    let home = Geodetic::default();
    let field = geomag::field_ned_gauss(home.lat_deg, home.lon_deg, home.alt_amsl_m);
    assert!((o.mag.field_frd_gauss - to_body * field).norm() < 1e-12);
    // Nose east: the field's east component is along body x.
    let level_east = frames::rotation_frd_to_ned(Vector3::new(0.0, 0.0, FRAC_PI_2)).inverse();
    assert!(((level_east * field).x - field.y).abs() < 1e-12);
}

#[test]
fn noise_and_bias_have_the_configured_statistics() {
    let cfg = SensorConfig {
        accel_bias_frd_mps2: Vector3::new(0.2, -0.1, 0.05),
        gyro_bias_frd_radps: Vector3::new(0.01, 0.0, -0.02),
        mag_offset_frd_gauss: Vector3::new(0.0, 0.05, 0.0),
        baro_offset_pa: 50.0,
        // White GPS noise here, so every sample is independent (the correlated default has its
        // own test below).
        gps_noise_tau_pos_s: 0.0,
        gps_noise_tau_vel_s: 0.0,
        ..SensorConfig::default()
    };
    let mut s = Sensors::new(cfg);
    let (mut ax, mut gz, mut my, mut baro, mut north, mut down, mut ve) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let home = Geodetic::default();
    let (mut last_baro, mut last_mag, mut last_gps) = (u64::MAX, u64::MAX, u64::MAX);
    run(
        &mut s,
        200_000,
        |k| at_rest(k * DT_US),
        |s| {
            let o = s.outputs();
            ax.push(o.imu.accel_frd_mps2.x);
            gz.push(o.imu.gyro_frd_radps.z);
            if o.mag.time_us != last_mag {
                last_mag = o.mag.time_us;
                my.push(o.mag.field_frd_gauss.y);
            }
            if o.baro.time_us != last_baro {
                last_baro = o.baro.time_us;
                baro.push(o.baro.pressure_pa);
            }
            if o.gps.time_us != last_gps {
                last_gps = o.gps.time_us;
                let p = frames::geodetic_to_ned(
                    &home,
                    &Geodetic {
                        lat_deg: o.gps.lat_deg,
                        lon_deg: o.gps.lon_deg,
                        alt_amsl_m: o.gps.alt_amsl_m,
                    },
                );
                north.push(p.x);
                down.push(p.z);
                ve.push(o.gps.vel_ned_mps.y);
            }
        },
    );
    let field = geomag::field_ned_gauss(home.lat_deg, home.lon_deg, home.alt_amsl_m);
    // (samples, truth + bias, sigma): the mean is within 4 standard errors, the standard
    // deviation within 4 of its own standard errors (sigma / sqrt(2 N)).
    let cases: [(&str, &[f64], f64, f64); 7] = [
        ("accel x", &ax, 0.2, 0.1),
        ("gyro z", &gz, -0.02, 0.01),
        ("mag y", &my, field.y + 0.05, 0.02),
        ("baro", &baro, atmosphere::pressure_pa(488.0) + 50.0, 1.0),
        ("gps north", &north, 0.0, cfg.gps_noise_h_m),
        ("gps down", &down, 0.0, cfg.gps_noise_v_m),
        ("gps vel east", &ve, 0.0, cfg.gps_noise_vel_mps),
    ];
    for (name, xs, want_mean, sigma) in cases {
        let n = xs.len() as f64;
        let (m, sd) = mean_std(xs);
        assert!(
            (m - want_mean).abs() < 4.0 * sigma / n.sqrt(),
            "{name}: mean {m} vs {want_mean} over {n}"
        );
        assert!(
            (sd - sigma).abs() < 4.0 * sigma / (2.0 * n).sqrt(),
            "{name}: std {sd} vs {sigma} over {n}"
        );
    }
    // The sample counts are the rates: 200 s at 50, 20 and 8 Hz.
    assert_eq!((my.len(), baro.len(), north.len()), (10_000, 4_000, 1_600));
}

/// The GPS noise per axis over `seconds` at rest: (north position, east velocity) per sample.
fn gps_noise_series(cfg: SensorConfig, seconds: u64) -> (Vec<f64>, Vec<f64>) {
    let mut s = Sensors::new(cfg);
    let home = Geodetic::default();
    let (mut north, mut ve, mut last) = (vec![], vec![], u64::MAX);
    run(
        &mut s,
        seconds * 1000,
        |k| at_rest(k * DT_US),
        |s| {
            let g = s.outputs().gps;
            if g.time_us != last {
                last = g.time_us;
                let p = frames::geodetic_to_ned(
                    &home,
                    &Geodetic {
                        lat_deg: g.lat_deg,
                        lon_deg: g.lon_deg,
                        alt_amsl_m: g.alt_amsl_m,
                    },
                );
                north.push(p.x);
                ve.push(g.vel_ned_mps.y);
            }
        },
    );
    (north, ve)
}

/// Lag-1 autocorrelation.
fn lag1(xs: &[f64]) -> f64 {
    let (m, sd) = mean_std(xs);
    let n = xs.len() - 1;
    let c: f64 = (0..n).map(|i| (xs[i] - m) * (xs[i + 1] - m)).sum::<f64>() / n as f64;
    c / (sd * sd)
}

#[test]
fn gps_noise_is_gauss_markov_with_the_configured_level_and_correlation() {
    // 2000 s at 8 Hz: 16 000 samples, about 2 000 correlation times of the position noise.
    let cfg = SensorConfig::default();
    let (north, ve) = gps_noise_series(cfg, 2000);
    let dt_s = 1.0 / cfg.gps_rate_hz;
    for (name, xs, sigma, tau_s) in [
        ("north", &north, cfg.gps_noise_h_m, cfg.gps_noise_tau_pos_s),
        (
            "vel east",
            &ve,
            cfg.gps_noise_vel_mps,
            cfg.gps_noise_tau_vel_s,
        ),
    ] {
        let (m, sd) = mean_std(xs);
        let phi = (-dt_s / tau_s).exp();
        // Correlated samples: the effective count is N (1 - phi) / (1 + phi); the bounds are 5
        // of those standard errors.
        let n_eff = xs.len() as f64 * (1.0 - phi) / (1.0 + phi);
        assert!(m.abs() < 5.0 * sigma / n_eff.sqrt(), "{name}: mean {m}");
        assert!(
            (sd - sigma).abs() < 5.0 * sigma / (2.0 * n_eff).sqrt(),
            "{name}: std {sd} vs {sigma}"
        );
        let r = lag1(xs);
        assert!(
            (r - phi).abs() < 0.03,
            "{name}: lag-1 correlation {r} vs {phi}"
        );
    }
    // PX4's per-sample coefficients at 8 Hz (0.76 position, 0.54 velocity) are what the
    // default correlation times give.
    assert!(((-dt_s / cfg.gps_noise_tau_pos_s).exp() - 0.76).abs() < 0.005);
    assert!(((-dt_s / cfg.gps_noise_tau_vel_s).exp() - 0.54).abs() < 0.005);
    // A zero correlation time is white noise.
    let (white, _) = gps_noise_series(
        SensorConfig {
            gps_noise_tau_pos_s: 0.0,
            ..cfg
        },
        2000,
    );
    let r = lag1(&white);
    assert!(r.abs() < 0.05, "white: lag-1 correlation {r}");
}

#[test]
fn gps_samples_at_its_rate_and_reports_the_state_of_delay_ago() {
    let cfg = SensorConfig {
        gps_delay_us: 110_000,
        ..SensorConfig::default().noiseless()
    };
    let mut s = Sensors::new(cfg);
    // Flying north at 2 m/s: the position is 2 t.
    let truth = |k: u64| Truth {
        pos_ned_m: Vector3::new(2.0 * k as f64 * 1e-3, 0.0, -10.0),
        vel_ned_mps: Vector3::new(2.0, 0.0, 0.0),
        ..at_rest(k * DT_US)
    };
    let home = Geodetic::default();
    let mut times = vec![];
    run(&mut s, 10_000, truth, |s| {
        let g = s.outputs().gps;
        if times.last() != Some(&g.time_us) {
            times.push(g.time_us);
            let north = frames::geodetic_to_ned(
                &home,
                &Geodetic {
                    lat_deg: g.lat_deg,
                    lon_deg: g.lon_deg,
                    alt_amsl_m: g.alt_amsl_m,
                },
            )
            .x;
            let age_us = g.time_us.min(110_000);
            assert_eq!(g.measured_at_us, g.time_us - age_us);
            let want = 2.0 * (g.time_us - age_us) as f64 * 1e-6;
            assert!(
                (north - want).abs() < 1e-6,
                "at {} us: {north} vs {want}",
                g.time_us
            );
            assert!((g.alt_amsl_m - 498.0).abs() < 1e-9);
        }
    });
    // 8 Hz: every 125 ms from t = 0, 80 samples in 10 s.
    assert_eq!(times.len(), 80);
    assert!(times.windows(2).all(|w| w[1] - w[0] == 125_000));
    // A new rate takes effect from the last sample.
    s.configure(SensorConfig {
        gps_rate_hz: 5.0,
        ..*s.config()
    });
    let last = *times.last().unwrap_or(&0);
    run(
        &mut s,
        1_000,
        |k| truth(10_000 + k),
        |s| {
            let g = s.outputs().gps;
            if times.last() != Some(&g.time_us) {
                times.push(g.time_us);
            }
        },
    );
    let want: Vec<u64> = (1..=5).map(|i| last + i * 200_000).collect();
    assert_eq!(&times[80..], &want[..]);
}

#[test]
fn fewer_than_four_satellites_is_no_fix() {
    let mut s = Sensors::new(SensorConfig {
        gps_satellites: 3,
        ..SensorConfig::default()
    });
    s.feed(&at_rest(0));
    let g = s.outputs().gps;
    assert_eq!((g.fix, g.satellites), (GpsFix::NoFix, 3));
    assert_eq!((g.eph_m, g.hdop), (NO_FIX_ACCURACY, NO_FIX_ACCURACY));
}

#[test]
fn the_same_seed_gives_the_same_samples_and_another_seed_others() {
    let moving = |k: u64| Truth {
        pos_ned_m: Vector3::new((k as f64 * 1e-3).sin(), 0.5, -3.0),
        vel_ned_mps: Vector3::new((k as f64 * 1e-3).cos(), 0.0, 0.0),
        euler_ned_rad: Vector3::new(0.1, -0.05, k as f64 * 1e-4),
        ..at_rest(k * DT_US)
    };
    let record = |cfg: SensorConfig| {
        let mut s = Sensors::new(cfg);
        let mut out = Vec::with_capacity(3000);
        run(&mut s, 3000, moving, |s| out.push(*s.outputs()));
        out
    };
    let a = record(SensorConfig::default());
    assert_eq!(a, record(SensorConfig::default()), "bit for bit");
    let other = record(SensorConfig {
        seed: 2,
        ..SensorConfig::default()
    });
    assert!(a.iter().zip(&other).all(|(x, y)| x.imu != y.imu));
    // One sensor's rate does not disturb another's noise stream.
    let faster_gps = record(SensorConfig {
        gps_rate_hz: 10.0,
        ..SensorConfig::default()
    });
    assert!(
        a.iter()
            .zip(&faster_gps)
            .all(|(x, y)| x.imu == y.imu && x.baro == y.baro)
    );
    assert!(a.iter().zip(&faster_gps).any(|(x, y)| x.gps != y.gps));
    // A new seed restarts the streams: the same as a model started with it.
    let mut s = Sensors::new(SensorConfig::default());
    s.configure(SensorConfig {
        seed: 2,
        ..SensorConfig::default()
    });
    let mut reseeded = Vec::new();
    run(&mut s, 3000, moving, |s| reseeded.push(*s.outputs()));
    assert_eq!(reseeded, other);
}

#[test]
fn a_feed_at_the_same_time_changes_nothing() {
    let mut s = Sensors::new(SensorConfig::default());
    s.feed(&at_rest(0));
    s.feed(&at_rest(1000));
    let before = *s.outputs();
    s.feed(&at_rest(1000));
    s.feed(&at_rest(500));
    assert_eq!(*s.outputs(), before);
}

mod failures {
    use super::*;
    use crate::sensors::failure::{FailureType, SensorUnit};

    fn hover(time_us: u64) -> Truth {
        Truth {
            pos_ned_m: Vector3::new(1.0, 2.0, -10.0),
            ..at_rest(time_us)
        }
    }

    #[test]
    fn gps_off_stops_samples_and_reports_no_fix_then_ok_restores() {
        let mut s = Sensors::new(SensorConfig::default());
        run(&mut s, 1000, |k| hover(k * DT_US), |_| {});
        let t_fail = s.outputs().gps.time_us;
        assert!(s.set_failure(SensorUnit::Gps, FailureType::Off, 1_000_000));
        assert_eq!(s.outputs().gps.fix, GpsFix::NoFix);
        assert_eq!(s.outputs().gps.satellites, 0);
        run(&mut s, 2000, |k| hover(1_000_000 + k * DT_US), |_| {});
        assert_eq!(s.outputs().gps.time_us, t_fail, "no new GPS samples");
        assert!(!s.failures().healthy(SensorUnit::Gps));
        assert!(s.outputs().baro.time_us > t_fail, "the other sensors go on");
        s.set_failure(SensorUnit::Gps, FailureType::Ok, 3_000_000);
        run(&mut s, 500, |k| hover(3_000_000 + k * DT_US), |_| {});
        assert_eq!(s.outputs().gps.fix, GpsFix::Fix3d);
        assert!(s.outputs().gps.time_us > 3_000_000);
        assert!(s.failures().healthy(SensorUnit::Gps));
    }

    #[test]
    fn stuck_repeats_the_reading_of_the_injection() {
        let mut s = Sensors::new(SensorConfig::default());
        run(&mut s, 500, |k| hover(k * DT_US), |_| {});
        let before = *s.outputs();
        s.set_failure(SensorUnit::Baro, FailureType::Stuck, 500_000);
        s.set_failure(SensorUnit::Gyro, FailureType::Stuck, 500_000);
        run(&mut s, 500, |k| hover(500_000 + k * DT_US), |_| {});
        let o = s.outputs();
        assert_eq!(o.baro.pressure_pa, before.baro.pressure_pa);
        assert!(o.baro.time_us > before.baro.time_us, "it still arrives");
        assert_eq!(o.imu.gyro_frd_radps, before.imu.gyro_frd_radps);
        assert_ne!(
            o.imu.accel_frd_mps2, before.imu.accel_frd_mps2,
            "accel not stuck"
        );
    }

    #[test]
    fn garbage_is_far_beyond_the_noise_and_wrong_is_a_plausible_offset() {
        let mut s = Sensors::new(SensorConfig::default());
        run(&mut s, 200, |k| hover(k * DT_US), |_| {});
        s.set_failure(SensorUnit::Accel, FailureType::Garbage, 200_000);
        let mut xs = Vec::new();
        run(
            &mut s,
            1000,
            |k| hover(200_000 + k * DT_US),
            |s| {
                xs.push(s.outputs().imu.accel_frd_mps2.x);
            },
        );
        let (_, std) = mean_std(&xs);
        assert!(std > 50.0, "garbage std {std}");
        s.set_failure(SensorUnit::Accel, FailureType::Ok, 1_200_000);
        let home = Geodetic::default();
        let clean = *s.outputs();
        s.set_failure(SensorUnit::Gps, FailureType::Wrong, 1_200_000);
        run(&mut s, 1000, |k| hover(1_200_000 + k * DT_US), |_| {});
        let g = s.outputs().gps;
        assert!((g.lat_deg - home.lat_deg - 1.0).abs() < 1e-3);
        assert!((g.lon_deg - home.lon_deg - 1.0).abs() < 1e-3);
        assert!((g.alt_amsl_m - clean.gps.alt_amsl_m - 100.0).abs() < 5.0);
        assert!((g.vel_ned_mps - Vector3::new(5.0, -8.0, 2.0)).norm() < 0.5);
        assert!(s.failures().healthy(SensorUnit::Gps), "WRONG looks healthy");
    }

    #[test]
    fn slow_and_intermittent_thin_the_samples_and_delayed_baro_reads_the_past() {
        let mut s = Sensors::new(SensorConfig::default());
        s.set_failure(SensorUnit::Mag, FailureType::Slow, 0);
        s.set_failure(SensorUnit::Gps, FailureType::Intermittent, 0);
        let (mut mags, mut gpss) = (0, 0);
        let (mut last_mag, mut last_gps) = (u64::MAX, u64::MAX);
        run(
            &mut s,
            10_000,
            |k| at_rest(k * DT_US),
            |s| {
                let o = s.outputs();
                if o.mag.time_us != last_mag {
                    mags += 1;
                    last_mag = o.mag.time_us;
                }
                if o.gps.time_us != last_gps {
                    gpss += 1;
                    last_gps = o.gps.time_us;
                }
            },
        );
        assert_eq!(mags, 50, "50 Hz / 10 for 10 s");
        assert!((38..=42).contains(&gpss), "8 Hz half the time: {gpss}");
        // Climbing at 1 m/s: a delayed barometer reads 0.5 m lower.
        let climb = |k: u64| Truth {
            pos_ned_m: Vector3::new(0.0, 0.0, -(k as f64) * 1e-3),
            vel_ned_mps: Vector3::new(0.0, 0.0, -1.0),
            ..at_rest(k * DT_US)
        };
        let cfg = SensorConfig::default().noiseless();
        let mut a = Sensors::new(cfg);
        let mut b = Sensors::new(cfg);
        b.set_failure(SensorUnit::Baro, FailureType::Delayed, 0);
        run(&mut a, 3000, climb, |_| {});
        run(&mut b, 3000, climb, |_| {});
        let dh = a.outputs().baro.pressure_alt_m - b.outputs().baro.pressure_alt_m;
        assert!((dh - 0.5).abs() < 0.01, "{dh}");
    }

    #[test]
    fn a_failure_leaves_the_other_sensors_samples_unchanged() {
        let mut a = Sensors::new(SensorConfig::default());
        let mut b = Sensors::new(SensorConfig::default());
        b.set_failure(SensorUnit::Mag, FailureType::Garbage, 0);
        b.set_failure(SensorUnit::Gps, FailureType::Off, 0);
        run(&mut a, 3000, |k| hover(k * DT_US), |_| {});
        run(&mut b, 3000, |k| hover(k * DT_US), |_| {});
        assert_eq!(a.outputs().imu, b.outputs().imu);
        assert_eq!(a.outputs().baro, b.outputs().baro);
        assert_ne!(a.outputs().mag, b.outputs().mag);
    }
}
