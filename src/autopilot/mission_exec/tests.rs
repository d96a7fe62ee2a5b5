//! The executor's unit tests, flown by the kinematic vehicle of [`crate::testutil`].

use super::*;
use crate::plan::cmd;
use crate::testutil::{KinematicVehicle as Sim, Lcg, NAN, item_at as at, item_misc as misc};

fn home() -> Geodetic {
    Geodetic::default()
}

/// An executor with `items` loaded (default config, default home).
fn loaded(items: &[MissionItem]) -> MissionExecutor {
    let mut ex = MissionExecutor::new(ExecConfig::default(), home());
    ex.load(items);
    ex
}

/// Airborne at `pos_ned_m`, facing north.
fn airborne(pos_ned_m: Vector3<f64>) -> VehicleSnapshot {
    VehicleSnapshot {
        pos_ned_m,
        yaw_ned_rad: 0.0,
        landed: false,
    }
}

fn square() -> Vec<MissionItem> {
    vec![
        at(cmd::NAV_TAKEOFF, 0.0, 0.0, 10.0, [0.0, 0.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 40.0, 0.0, 10.0, [0.0, 1.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 40.0, 40.0, 10.0, [0.0, 1.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 0.0, 40.0, 10.0, [0.0, 1.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 0.0, 0.0, 10.0, [0.0, 1.0, 0.0, NAN]),
        misc(cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4]),
    ]
}

#[test]
fn rtl_inside_the_acceptance_radius_flies_home_before_descending() {
    // Airborne at the return altitude, 1.5 m east of home: inside the 2 m acceptance radius.
    let at_m = |e: f64| airborne(Vector3::new(0.0, e, -30.0));
    let rtl = [misc(cmd::NAV_RETURN_TO_LAUNCH, [0.0; 4])];
    let mut ex = loaded(&rtl);
    assert!(ex.start(&at_m(1.5)));
    // Still 1.5 m off for 4 s: it keeps flying to home at altitude, no descent.
    for k in 0..200u64 {
        let sp = ex.update(k * 20_000, &at_m(1.5)).unwrap();
        assert_eq!(sp.kind, SetpointKind::Position, "update {k}");
        assert!(sp.pos_ned_m.xy().norm() < 1e-9 && (sp.pos_ned_m.z + 30.0).abs() < 1e-9);
    }
    // Within 0.5 m of home: descend.
    let sp = ex.update(4_100_000, &at_m(0.4)).unwrap();
    assert_eq!(sp.kind, SetpointKind::Land);
    assert!(sp.pos_ned_m.norm() < 1e-9, "lands at home");

    // A vehicle that cannot get closer than 1.5 m descends after 5 s inside the radius.
    let mut ex = loaded(&rtl);
    assert!(ex.start(&at_m(1.5)));
    let kinds: Vec<SetpointKind> = (0..=300u64)
        .map(|k| ex.update(k * 20_000, &at_m(1.5)).unwrap().kind)
        .collect();
    let first_land = kinds.iter().position(|k| *k == SetpointKind::Land);
    assert!(
        matches!(first_land, Some(k) if (250..=252).contains(&k)),
        "descends after 5 s: {first_land:?}"
    );
}

#[test]
fn square_with_rtl_reaches_every_item_in_order_and_ends_landed() {
    let mut ex = loaded(&square());
    assert_eq!(ex.state(), MissionRunState::NotStarted);
    let mut sim = Sim::new();
    // Before start: nothing to fly.
    assert!(ex.update(0, &sim.v).is_none());
    assert!(ex.start(&sim.v));
    // First setpoint: take off straight up to 10 m.
    let sp = ex.update(0, &sim.v).unwrap();
    assert_eq!(sp.kind, SetpointKind::Takeoff);
    assert!(
        (sp.pos_ned_m - Vector3::new(0.0, 0.0, -10.0)).norm() < 1e-6,
        "{sp:?}"
    );
    sim.run(&mut ex, 300.0);
    assert_eq!(sim.reached(), vec![0, 1, 2, 3, 4, 5]);
    assert_eq!(ex.state(), MissionRunState::Complete);
    assert_eq!(ex.end_action(), Some(EndAction::Landed));
    assert!(
        sim.v.landed && sim.v.pos_ned_m.xy().norm() < 1.0,
        "{:?}",
        sim.v
    );
    for corner in [(40.0, 0.0), (40.0, 40.0), (0.0, 40.0), (0.0, 0.0)] {
        let c = Vector3::new(corner.0, corner.1, -10.0);
        let closest = sim
            .track
            .iter()
            .map(|p| (p - c).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            closest <= 1.0,
            "passed within the 1 m acceptance radius of {corner:?}: {closest}"
        );
    }
    assert!(sim.log.contains(&ExecEvent::Completed(EndAction::Landed)));
}

#[test]
fn waypoint_targets_are_ned_from_home_and_yaw_follows_the_leg() {
    let mut ex = MissionExecutor::new(ExecConfig::default(), home());
    let items = vec![
        at(cmd::NAV_WAYPOINT, 40.0, 40.0, 10.0, [0.0, 0.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 0.0, 0.0, 20.0, [0.0, 3.0, 0.0, 270.0]),
    ];
    ex.load(&items);
    let v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    let sp = ex.update(0, &v).unwrap();
    assert!(
        (sp.pos_ned_m - Vector3::new(40.0, 40.0, -10.0)).norm() < 0.05,
        "{sp:?}"
    );
    assert!(
        (sp.yaw_ned_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-3,
        "north-east leg"
    );
    assert_eq!(
        (sp.acceptance_radius_m, sp.speed_mps, sp.kind),
        (2.0, 5.0, SetpointKind::Position)
    );
    let v = VehicleSnapshot {
        pos_ned_m: Vector3::new(39.0, 40.0, -10.0),
        ..v
    };
    let sp = ex.update(1, &v).unwrap();
    assert_eq!(ex.current_seq(), 1);
    assert!((sp.pos_ned_m.z + 20.0).abs() < 1e-3);
    assert!(
        (sp.yaw_ned_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-6,
        "p4 = 270 deg is -90 deg"
    );
    assert_eq!(sp.acceptance_radius_m, 3.0);
}

#[test]
fn hold_time_keeps_the_item_current_until_it_expires() {
    let mut ex = MissionExecutor::new(ExecConfig::default(), home());
    ex.load(&[
        at(cmd::NAV_WAYPOINT, 0.0, 0.0, 10.0, [2.0, 1.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 10.0, 0.0, 10.0, [0.0; 4]),
    ]);
    let v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    ex.update(1_000_000, &v);
    assert_eq!(
        ex.take_events(),
        vec![ExecEvent::CurrentChanged(0), ExecEvent::Reached(0)]
    );
    ex.update(2_999_999, &v);
    assert_eq!(ex.current_seq(), 0, "still holding");
    let sp = ex.update(3_000_000, &v).unwrap();
    assert_eq!(ex.current_seq(), 1);
    assert!((sp.pos_ned_m.x - 10.0).abs() < 0.01);
}

#[test]
fn do_jump_repeats_the_loop_then_continues() {
    // 0 takeoff, 1 A, 2 B, 3 jump to 1 twice, 4 C.
    let items = vec![
        at(cmd::NAV_TAKEOFF, 0.0, 0.0, 10.0, [0.0, 0.0, 0.0, NAN]),
        at(cmd::NAV_WAYPOINT, 20.0, 0.0, 10.0, [0.0; 4]),
        at(cmd::NAV_WAYPOINT, 20.0, 20.0, 10.0, [0.0; 4]),
        misc(cmd::DO_JUMP, [1.0, 2.0, 0.0, 0.0]),
        at(cmd::NAV_WAYPOINT, 0.0, 20.0, 10.0, [0.0; 4]),
    ];
    let mut ex = loaded(&items);
    let mut sim = Sim::new();
    ex.start(&sim.v);
    sim.run(&mut ex, 300.0);
    assert_eq!(sim.reached(), vec![0, 1, 2, 1, 2, 1, 2, 3, 4]);
    assert_eq!(
        ex.end_action(),
        Some(EndAction::Hold),
        "ends airborne: Hold"
    );
    // Set current with reset: counters fresh, COMPLETE -> PAUSED, resumable.
    ex.set_current(1, true);
    assert_eq!(ex.state(), MissionRunState::Paused);
    sim.log.clear();
    ex.start(&sim.v);
    sim.run(&mut ex, 300.0);
    assert_eq!(sim.reached(), vec![1, 2, 1, 2, 1, 2, 3, 4]);
}

#[test]
fn speed_change_applies_to_later_legs_and_minus_two_restores_default() {
    let items = vec![
        misc(cmd::DO_CHANGE_SPEED, [1.0, 3.0, -1.0, 0.0]),
        at(cmd::NAV_WAYPOINT, 10.0, 0.0, 10.0, [0.0; 4]),
        misc(cmd::DO_CHANGE_SPEED, [1.0, 50.0, -1.0, 0.0]),
        at(cmd::NAV_WAYPOINT, 20.0, 0.0, 10.0, [0.0; 4]),
        misc(cmd::DO_CHANGE_SPEED, [1.0, -2.0, -1.0, 0.0]),
        at(cmd::NAV_WAYPOINT, 30.0, 0.0, 10.0, [0.0; 4]),
    ];
    let mut ex = loaded(&items);
    let mut v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    let mut speeds = Vec::new();
    for (i, n) in [0.0, 10.0, 20.0].iter().enumerate() {
        v.pos_ned_m.x = *n;
        let sp = ex.update(i as u64, &v).unwrap();
        speeds.push(sp.speed_mps);
    }
    assert_eq!(
        speeds,
        vec![3.0, 12.0, 5.0],
        "3, then 50 clamped to 12, then default"
    );
}

#[test]
fn unknown_items_are_skipped_with_an_event() {
    let items = vec![
        misc(cmd::DO_SET_CAM_TRIGG_DIST, [25.0, 0.0, 1.0, 0.0]),
        at(cmd::NAV_WAYPOINT, 5.0, 0.0, 10.0, [0.0; 4]),
        misc(cmd::NAV_DELAY, [-1.0, 12.0, 0.0, 0.0]),
    ];
    let mut ex = loaded(&items);
    let v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    ex.update(0, &v).unwrap();
    assert_eq!(ex.current_seq(), 1);
    assert!(ex.take_events().contains(&ExecEvent::Skipped {
        seq: 0,
        command: cmd::DO_SET_CAM_TRIGG_DIST
    }));
    let v = VehicleSnapshot {
        pos_ned_m: Vector3::new(5.0, 0.0, -10.0),
        ..v
    };
    assert!(
        ex.update(1, &v).is_none(),
        "time-of-day delay skipped, mission complete"
    );
    assert!(ex.take_events().contains(&ExecEvent::Skipped {
        seq: 2,
        command: cmd::NAV_DELAY
    }));
    assert_eq!(ex.state(), MissionRunState::Complete);
    assert_eq!(ex.last_reached(), Some(2));
}

#[test]
fn pause_and_resume_fly_the_same_item() {
    let mut ex = loaded(&square());
    let mut sim = Sim::new();
    ex.start(&sim.v);
    sim.run(&mut ex, 8.0);
    let seq = ex.current_seq();
    assert!(seq >= 1, "past takeoff after 8 s");
    ex.pause();
    assert_eq!(ex.state(), MissionRunState::Paused);
    assert!(ex.update(sim.t_us, &sim.v).is_none());
    assert!(ex.start(&sim.v));
    assert_eq!(ex.state(), MissionRunState::Active);
    let sp = ex.update(sim.t_us, &sim.v).unwrap();
    assert_eq!(ex.current_seq(), seq);
    assert!(
        sp.pos_ned_m.x > 39.0,
        "still heading to the first corner: {sp:?}"
    );
    sim.run(&mut ex, 300.0);
    assert_eq!(ex.state(), MissionRunState::Complete);
}

#[test]
fn delay_and_loiter_time_wait_and_loiter_unlim_waits_forever() {
    let items = vec![
        misc(cmd::NAV_DELAY, [3.0, 0.0, 0.0, 0.0]),
        at(cmd::NAV_LOITER_TIME, 0.0, 0.0, 10.0, [2.0, 0.0, 0.0, 0.0]),
        at(cmd::NAV_LOITER_UNLIM, 0.0, 0.0, 10.0, [0.0; 4]),
        at(cmd::NAV_WAYPOINT, 5.0, 0.0, 10.0, [0.0; 4]),
    ];
    let mut ex = loaded(&items);
    let v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    ex.update(0, &v);
    ex.update(2_900_000, &v);
    assert_eq!(ex.current_seq(), 0);
    ex.update(3_000_000, &v);
    assert_eq!(ex.current_seq(), 1, "delay of 3 s done");
    ex.update(4_999_999, &v);
    assert_eq!(ex.current_seq(), 1, "arrived at 3 s, loitering");
    ex.update(5_000_000, &v);
    assert_eq!(ex.current_seq(), 2, "loiter 2 s after arrival at 3 s");
    let sp = ex.update(1_000_000_000, &v).unwrap();
    assert_eq!(
        (ex.current_seq(), sp.hold_s),
        (2, f64::INFINITY),
        "loiter unlimited"
    );
    ex.set_current(3, false);
    ex.update(1_000_000_001, &v);
    assert_eq!(ex.current_seq(), 3);
}

#[test]
fn condition_yaw_turns_before_continuing() {
    let items = vec![
        misc(cmd::CONDITION_YAW, [90.0, 30.0, 0.0, 0.0]),
        misc(cmd::CONDITION_YAW, [45.0, 30.0, -1.0, 1.0]),
        at(cmd::NAV_WAYPOINT, 0.0, 0.0, 10.0, [0.0; 4]),
    ];
    let mut ex = loaded(&items);
    let mut v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    let sp = ex.update(0, &v).unwrap();
    assert!((sp.yaw_ned_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert!(
        (sp.pos_ned_m - v.pos_ned_m).norm() < 1e-9,
        "holds position while turning"
    );
    v.yaw_ned_rad = 1.0;
    ex.update(1, &v);
    assert_eq!(ex.current_seq(), 0, "not within 5 deg yet");
    v.yaw_ned_rad = std::f64::consts::FRAC_PI_2 - 0.05;
    let sp = ex.update(2, &v).unwrap();
    assert_eq!(ex.current_seq(), 1);
    assert!(
        (sp.yaw_ned_rad - (v.yaw_ned_rad - std::f64::consts::FRAC_PI_4)).abs() < 1e-9,
        "relative 45 deg counter-clockwise"
    );
}

#[test]
fn autocontinue_zero_holds_after_arrival() {
    let mut first = at(cmd::NAV_WAYPOINT, 0.0, 0.0, 10.0, [0.0; 4]);
    first.autocontinue = 0;
    let mut ex = MissionExecutor::new(ExecConfig::default(), home());
    ex.load(&[first, at(cmd::NAV_WAYPOINT, 5.0, 0.0, 10.0, [0.0; 4])]);
    let v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    ex.update(0, &v);
    ex.update(600_000_000, &v);
    assert_eq!(ex.current_seq(), 0);
    assert_eq!(ex.last_reached(), Some(0));
}

#[test]
fn land_item_flies_over_the_point_then_descends() {
    let items = vec![at(cmd::NAV_LAND, 10.0, 0.0, 0.0, [0.0, 0.0, 0.0, NAN])];
    let mut ex = loaded(&items);
    let mut sim = Sim::new();
    sim.v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&sim.v);
    let sp = ex.update(0, &sim.v).unwrap();
    assert_eq!(sp.kind, SetpointKind::Position);
    assert!(
        (sp.pos_ned_m - Vector3::new(10.0, 0.0, -10.0)).norm() < 0.05,
        "approach at altitude: {sp:?}"
    );
    sim.run(&mut ex, 60.0);
    assert_eq!(ex.end_action(), Some(EndAction::Landed));
    assert!(
        (sim.v.pos_ned_m - Vector3::new(10.0, 0.0, 0.0)).norm() < 2.0,
        "{:?}",
        sim.v
    );
}

#[test]
fn shipped_plans_fly_to_completion() {
    for (name, reached_len, end) in [
        ("square.plan", 6, EndAction::Landed),
        ("do_jump.plan", 8 + 2 * 2, EndAction::Landed),
        ("survey.plan", 12, EndAction::Landed),
    ] {
        let plan = crate::plan::tests::shipped(name);
        let mut ex = MissionExecutor::new(ExecConfig::default(), plan.home.unwrap_or_default());
        ex.load(&plan.items);
        let mut sim = Sim::new();
        ex.start(&sim.v);
        sim.run(&mut ex, 900.0);
        assert_eq!(ex.state(), MissionRunState::Complete, "{name}");
        assert_eq!(ex.end_action(), Some(end), "{name}");
        // DO_JUMP loops revisit items (2 extra passes over A and B).
        assert_eq!(
            sim.reached().len(),
            reached_len,
            "{name}: {:?}",
            sim.reached()
        );
    }
}

#[test]
fn random_items_and_positions_never_yield_a_non_finite_setpoint() {
    let mut rng = Lcg(7);
    let commands = [
        16, 17, 18, 19, 20, 21, 22, 31, 82, 93, 115, 177, 178, 206, 5001, 12345,
    ];
    for _ in 0..200 {
        let n = 1 + (rng.next() % 12) as usize;
        let items: Vec<MissionItem> = (0..n)
            .map(|_| MissionItem {
                command: rng.pick(&commands),
                frame: rng.pick(&[0, 2, 3, 5, 6, 10, 1, 8]),
                params: [rng.float(), rng.float(), rng.float(), rng.float()],
                x: rng.pick(&[0, 473_977_420, i32::MAX, i32::MIN, -1]),
                y: rng.pick(&[0, 85_455_940, i32::MAX, i32::MIN]),
                z: rng.float(),
                autocontinue: rng.pick(&[0, 1, 7]),
                current: 0,
            })
            .collect();
        let mut ex = loaded(&items);
        let mut v = VehicleSnapshot {
            pos_ned_m: Vector3::zeros(),
            yaw_ned_rad: 0.0,
            landed: true,
        };
        ex.start(&v);
        let mut t = 0u64;
        for _ in 0..300 {
            t = t.saturating_add(rng.next() % 3_000_000);
            if rng.one_in(4) {
                v.pos_ned_m = Vector3::new(
                    (rng.next() % 200) as f64 - 100.0,
                    (rng.next() % 200) as f64 - 100.0,
                    -((rng.next() % 40) as f64),
                );
                v.landed = rng.one_in(3);
                v.yaw_ned_rad = (rng.next() % 628) as f64 * 0.01 - std::f64::consts::PI;
            }
            if rng.one_in(50) {
                ex.set_current((rng.next() % (n as u64 + 2)) as u16, rng.one_in(2));
                ex.start(&v);
            }
            if let Some(sp) = ex.update(t, &v) {
                assert!(
                    sp.pos_ned_m.iter().all(|c| c.is_finite())
                        && sp.yaw_ned_rad.is_finite()
                        && sp.speed_mps.is_finite(),
                    "{sp:?} from {items:?}"
                );
                assert!(usize::from(ex.current_seq()) < n);
            }
            ex.take_events();
        }
    }
    // Near the end of time nothing overflows.
    let mut ex = loaded(&[at(
        cmd::NAV_WAYPOINT,
        0.0,
        0.0,
        0.0,
        [f32::MAX, 0.0, 0.0, NAN],
    )]);
    let v = VehicleSnapshot {
        pos_ned_m: Vector3::zeros(),
        yaw_ned_rad: 0.0,
        landed: false,
    };
    ex.start(&v);
    assert!(ex.update(u64::MAX - 1, &v).is_some());
}

#[test]
fn waypoint_mission_started_on_the_ground_takes_off_first() {
    // MAVSDK-style: four waypoints with speeds, no takeoff item.
    let mut items = Vec::new();
    for (n, e) in [(20.0, 0.0), (20.0, 20.0), (0.0, 20.0), (0.0, 0.0)] {
        items.push(at(cmd::NAV_WAYPOINT, n, e, 10.0, [0.0, 1.0, 0.0, NAN]));
        items.push(misc(cmd::DO_CHANGE_SPEED, [1.0, 4.0, -1.0, 0.0]));
    }
    let mut ex = loaded(&items);
    let mut sim = Sim::new();
    ex.start(&sim.v);
    let sp = ex.update(0, &sim.v).unwrap();
    assert_eq!(sp.kind, SetpointKind::Takeoff);
    assert!(
        (sp.pos_ned_m - Vector3::new(0.0, 0.0, -2.5)).norm() < 1e-9,
        "{sp:?}"
    );
    assert_eq!(ex.current_seq(), 0);
    sim.run(&mut ex, 300.0);
    assert_eq!(sim.reached(), (0..8).collect::<Vec<u16>>());
    assert_eq!(ex.end_action(), Some(EndAction::Hold));
    // The climb was vertical: nothing moved sideways below 2 m.
    assert!(
        sim.track
            .iter()
            .filter(|p| p.z > -1.7)
            .all(|p| p.xy().norm() < 1e-9)
    );
}

#[test]
fn empty_mission_cannot_start() {
    let mut ex = loaded(&[]);
    assert_eq!(ex.state(), MissionRunState::NoMission);
    assert!(!ex.start(&VehicleSnapshot {
        pos_ned_m: Vector3::zeros(),
        yaw_ned_rad: 0.0,
        landed: true
    }));
}

#[test]
fn set_actuator_items_are_handed_on_when_reached_with_x_scaled_by_1e7() {
    use crate::autopilot::actuators::{INT_UNSET, SetActuator};
    let set = MissionItem {
        x: 5_000_000,
        y: INT_UNSET,
        ..misc(cmd::DO_SET_ACTUATOR, [NAN; 4])
    };
    let items = vec![
        at(cmd::NAV_WAYPOINT, 5.0, 0.0, 10.0, [0.0; 4]),
        set,
        at(cmd::NAV_WAYPOINT, 0.0, 0.0, 10.0, [0.0; 4]),
    ];
    let mut ex = loaded(&items);
    let v = airborne(Vector3::new(0.0, 0.0, -10.0));
    ex.start(&v);
    ex.update(0, &v).unwrap();
    let is_set = |e: &ExecEvent| matches!(e, ExecEvent::SetActuator(_));
    assert!(
        !ex.take_events().iter().any(is_set),
        "not before the waypoint"
    );
    let there = airborne(Vector3::new(5.0, 0.0, -10.0));
    for k in 1..50u64 {
        ex.update(k * 20_000, &there);
    }
    assert_eq!(ex.current_seq(), 2);
    let events = ex.take_events();
    let got: Vec<SetActuator> = events
        .iter()
        .filter_map(|e| match e {
            ExecEvent::SetActuator(c) => Some(*c),
            _ => None,
        })
        .collect();
    assert_eq!(
        got,
        vec![SetActuator {
            values_e7: [None, None, None, None, Some(5_000_000), None],
            index: 0
        }]
    );
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, ExecEvent::Skipped { .. }))
    );
}
