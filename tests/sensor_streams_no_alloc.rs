//! The sensor model and every sensor, ground-truth, setpoint and output stream, all switched on
//! at the tick rate on both links, allocate nothing in steady flight.

use chadc_sitl::autopilot::{Param, VehicleCommand};
use chadc_sitl::link::{Link, LinkKind, Outbox, VehicleApi};
use chadc_sitl::runner::VehicleConfig;
use chadc_sitl::runner::vehicle::Vehicle;
use mavlink::MavHeader;
use mavlink::dialects::common::*;

mod common;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

const STREAMS: [u32; 11] = [24, 26, 29, 36, 83, 85, 105, 115, 230, 331, 375];

fn set_interval(id: u32, us: f32) -> Vec<u8> {
    let mut v = Vec::new();
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: id as f32,
        param2: us,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    });
    mavlink::write_v2_msg(&mut v, h, &msg).expect("encode");
    v
}

#[test]
fn sensor_streams_at_the_tick_rate_do_not_allocate() {
    let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
    let mut links = [Link::new(LinkKind::Gcs, 1), Link::new(LinkKind::Api, 1)];
    let mut out = Outbox::new();
    assert!(v.set_param(Param::MisTakeoffAlt, 5.0).is_ok());
    assert!(v.set_param(Param::SimGpsDelay, 200.0).is_ok());
    for l in links.iter_mut() {
        for id in STREAMS {
            l.handle_datagram(&set_interval(id, 1000.0), 0, &mut v, &mut out);
        }
    }
    out.clear();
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
        let _ = v.take_events();
        for l in links.iter_mut() {
            l.poll(v.time_us(), v, out);
        }
        out.clear();
    };
    for _ in 0..12_000 {
        step(&mut v, &mut out);
    }
    assert!(
        (-v.status().pos_ned_m.z - 5.0).abs() < 0.1,
        "hovering at 5 m"
    );
    let before = common::allocations();
    for _ in 0..5_000 {
        step(&mut v, &mut out);
    }
    let n = common::allocations() - before;
    assert_eq!(
        n, 0,
        "{n} allocations in 5 000 ticks with every sensor stream at 1 kHz"
    );
}
