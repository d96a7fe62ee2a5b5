//! Per-step cost of the plant, the controllers, the whole scenario-1 tick and the sensor model.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;

use chadc_sitl::config::Scenario;
use chadc_sitl::control::{AttSmc, Chadc, Controller, ControllerConfig, Reference};
use chadc_sitl::plant::{EulerTrig, PlantParams, PlantState, rk4_step};
use chadc_sitl::sensors::{SensorConfig, Sensors, Truth};
use chadc_sitl::sim::{Drive, Sim};

fn benches(c: &mut Criterion) {
    let p = PlantParams::default();
    let drag = chadc_sitl::disturbance::DragConfig::default();
    let wind = Vector3::new(-6.0, -6.0, -2.0);
    let u = [p.hover_thrust_n(), 0.0, 0.0, 0.0];
    c.bench_function("plant_rk4_step_with_drag", |b| {
        let start = PlantState::at_rest(Vector3::new(0.0, 0.0, 10.0));
        let mut s = start;
        let mut n = 0u64;
        b.iter(|| {
            // Restart every 100 s of flight so the state stays in the envelope.
            n += 1;
            if n.is_multiple_of(100_000) {
                s = start;
            }
            s = rk4_step(&p, &s, &u, 0.001, |x| {
                drag.force(&EulerTrig::new(&x.euler_rad), &x.vel_mps, &wind)
            });
            std::hint::black_box(&s);
        })
    });
    c.bench_function("chadc_sat_update", |b| {
        let mut ctl = Chadc::new(&ControllerConfig::default(), &p);
        let mut s = PlantState::at_rest(Vector3::new(0.1, -0.1, 10.05));
        s.euler_rad = Vector3::new(0.02, -0.01, 0.03);
        ctl.reset(&s, p.hover_thrust_n(), 0.0);
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        // Re-engage every iteration so each update starts from the same trimmed state (reset
        // is a few stores; without it the static plant would let U1 drift to the singularity).
        b.iter(|| {
            ctl.reset(&s, p.hover_thrust_n(), 0.0);
            std::hint::black_box(ctl.update(&s, &r, 0.001).expect("trimmed state is regular"))
        })
    });
    c.bench_function("att_smc_update", |b| {
        let mut ctl = AttSmc::new(&ControllerConfig::default(), &p);
        let mut s = PlantState::at_rest(Vector3::new(0.1, -0.1, 10.05));
        s.euler_rad = Vector3::new(0.02, -0.01, 0.03);
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        b.iter(|| {
            ctl.reset(&s, p.hover_thrust_n(), 0.0);
            std::hint::black_box(ctl.update(&s, &r, 0.001).expect("finite state"))
        })
    });
    c.bench_function("scenario1_tick", |b| {
        let s = Scenario::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"),
        )
        .unwrap();
        let mut sim = Sim::new(&s).unwrap();
        let r = sim.snapshot().reference;
        let mut n = 0u64;
        b.iter(|| {
            // Restart before the scenario ends so every tick is a real one.
            n += 1;
            if n.is_multiple_of(90_000) {
                sim = Sim::new(&s).unwrap();
            }
            std::hint::black_box(sim.tick(Drive::Closed(&r)).state.pos_m.z);
        })
    });
    c.bench_function("sensors_feed", |b| {
        // Default noise levels and rates: IMU every tick, magnetometer, barometer and GPS due
        // at their rates, so the mean includes their share.
        let mut sensors = Sensors::new(SensorConfig::default());
        let mut truth = Truth {
            time_us: 0,
            pos_ned_m: Vector3::new(1.0, -2.0, -10.0),
            vel_ned_mps: Vector3::new(0.5, 0.1, -0.2),
            euler_ned_rad: Vector3::new(0.05, -0.02, 1.0),
            rates_frd_radps: Vector3::new(0.01, 0.02, -0.03),
            home: chadc_sitl::frames::Geodetic::default(),
        };
        b.iter(|| {
            truth.time_us += 1000;
            sensors.feed(&truth);
            std::hint::black_box(sensors.outputs().imu.accel_frd_mps2.z);
        })
    });
}

criterion_group!(tick, benches);
criterion_main!(tick);
