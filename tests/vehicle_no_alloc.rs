//! The live vehicle's tick path allocates nothing in steady flight: station ticks (a vehicle
//! tick, the mission broadcast, heartbeats and texts, and both links' telemetry polls, every
//! stream, research telemetry included) into the station's reused output.

use chadc_sitl::autopilot::{Param, VehicleCommand};
use chadc_sitl::link::{LinkKind, VehicleApi};
use chadc_sitl::runner::VehicleConfig;
use chadc_sitl::runner::station::Station;
use chadc_sitl::runner::vehicle::Vehicle;

mod common;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

#[test]
fn hovering_ticks_and_telemetry_do_not_allocate() {
    let config = VehicleConfig::default();
    let mut v = Vehicle::new(None, &config).expect("vehicle");
    assert!(v.set_param(Param::MisTakeoffAlt, 5.0).is_ok());
    v.command(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    v.command(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    let mut station = Station::new(v, &config);
    // Frames sent per tick, so the test knows telemetry really streams.
    let step = |station: &mut Station| {
        let out = station.tick();
        out.link(LinkKind::Gcs).tx_frames().count() + out.link(LinkKind::Api).tx_frames().count()
    };
    // Take off and settle (buffers reach their working size).
    for _ in 0..12_000 {
        step(&mut station);
    }
    let v = station.vehicle();
    assert!(
        (-v.status().pos_ned_m.z - 5.0).abs() < 0.1,
        "hovering at 5 m"
    );
    let before = common::allocations();
    let mut frames = 0;
    for _ in 0..10_000 {
        frames += step(&mut station);
    }
    let n = common::allocations() - before;
    assert_eq!(
        n, 0,
        "{n} allocations in 10 000 hovering ticks with telemetry"
    );
    assert!(
        frames > 5_000,
        "telemetry streamed: {frames} frames in 10 s"
    );
}
