//! The live vehicle's tick path allocates nothing in steady flight: a vehicle tick plus both
//! links' telemetry polls (every stream, research telemetry included) into a reused outbox.

use chadc_sitl::autopilot::{Param, VehicleCommand, VehicleConfig};
use chadc_sitl::link::{Link, LinkKind, MissionBroadcast, Outbox, VehicleApi};
use chadc_sitl::runner::vehicle::Vehicle;

mod common;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

#[test]
fn hovering_ticks_and_telemetry_do_not_allocate() {
    let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
    let mut links = [Link::new(LinkKind::Gcs, 1), Link::new(LinkKind::Api, 1)];
    let mut out = Outbox::new();
    let mut mission = MissionBroadcast::default();
    assert!(v.set_param(Param::MisTakeoffAlt, 5.0).is_ok());
    v.command(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    v.command(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    let mut step = |v: &mut Vehicle, out: &mut Outbox| {
        v.tick();
        let events = v.take_events();
        let changed = mission.collect(v, events.mission());
        for l in links.iter_mut() {
            if changed {
                mission.send(l, out);
            }
            l.poll(v.time_us(), v, out);
        }
        out.clear();
    };
    // Take off and settle (buffers reach their working size).
    for _ in 0..12_000 {
        step(&mut v, &mut out);
    }
    assert!(
        (-v.status().pos_ned_m.z - 5.0).abs() < 0.1,
        "hovering at 5 m"
    );
    let before = common::allocations();
    for _ in 0..10_000 {
        step(&mut v, &mut out);
    }
    let n = common::allocations() - before;
    assert_eq!(
        n, 0,
        "{n} allocations in 10 000 hovering ticks with telemetry"
    );
}
