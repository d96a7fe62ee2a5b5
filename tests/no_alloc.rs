//! A closed-loop tick of scenario 1 (RK4 + CHADC + turbulence + drag + failure) allocates
//! nothing, nor does one flown by the attitude sliding-mode law.

use std::path::Path;

use chadc_sitl::config::Scenario;
use chadc_sitl::sim::{Drive, Sim};

mod common;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

#[test]
fn scenario1_ticks_do_not_allocate() {
    let s =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"))
            .unwrap();
    let mut sim = Sim::new(&s).unwrap();
    let reference = sim.snapshot().reference;
    // Cross the failure at 50 s and a gust: run 60 s of ticks.
    let before = common::allocations();
    let mut acc = 0.0;
    for _ in 0..60_000 {
        acc += sim.tick(Drive::Closed(&reference)).state.pos_m.z;
    }
    let after = common::allocations();
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 60 000 ticks",
        after - before
    );
    att_smc_and_attitude_target_ticks_do_not_allocate();
}

/// The attitude sliding-mode law allocates nothing either: as the position law of scenario 1
/// (`att-smc`), and flying attitude and rate targets directly (`Drive::Attitude`).
/// (Called from the one test of this file: the allocation counter is process-wide, and
/// another test running beside it would count its own set-up.)
fn att_smc_and_attitude_target_ticks_do_not_allocate() {
    use chadc_sitl::control::{AttitudeTarget, ControllerKind};
    use nalgebra::Vector3;
    let mut s =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"))
            .unwrap();
    s.controller.kind = ControllerKind::AttSmc;
    let mut sim = Sim::new(&s).unwrap();
    let reference = sim.snapshot().reference;
    let hover = sim.params().hover_thrust_n();
    let level = AttitudeTarget::euler(0.0, 0.0, 0.0, hover);
    let rates = AttitudeTarget::body_rates(Vector3::new(0.1, 0.0, 0.2), hover);
    let before = common::allocations();
    let mut acc = 0.0;
    for k in 0..60_000 {
        let drive = match (k / 1000) % 6 {
            4 => Drive::Attitude(&level),
            5 => Drive::Attitude(&rates),
            _ => Drive::Closed(&reference),
        };
        acc += sim.tick(drive).state.pos_m.z;
    }
    let after = common::allocations();
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 60 000 ticks",
        after - before
    );
}
