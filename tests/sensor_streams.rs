//! The sensor, ground-truth, setpoint and output streams at the link level: the real vehicle
//! (plant, autopilot, sensor model) behind a real [`Link`], commands sent as a client sends them,
//! every reply decoded and checked against the vehicle's state.

use chadc_sitl::autopilot::{Param, VehicleCommand};
use chadc_sitl::frames;
use chadc_sitl::link::codec::{self, Body};
use chadc_sitl::link::{Link, LinkKind, Outbox, VehicleApi};
use chadc_sitl::runner::VehicleConfig;
use chadc_sitl::runner::vehicle::Vehicle;
use chadc_sitl::sensors::atmosphere;
use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message};

/// The ids this file covers, with what a client asks for each.
const NEW_STREAMS: [u32; 11] = [26, 29, 36, 83, 85, 105, 115, 230, 331, 375, 24];

fn datagram(msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    mavlink::write_v2_msg(&mut v, h, msg).expect("encode");
    v
}

fn command(cmd: MavCmd, p1: f32, p2: f32) -> Vec<u8> {
    datagram(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: cmd,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    }))
}

fn decoded(out: &Outbox) -> Vec<MavMessage> {
    let mut v = Vec::new();
    for f in out.tx_frames() {
        codec::decode_datagram(f, |fr| {
            if let Body::Message(m) = fr.body {
                v.push(*m);
            }
        });
    }
    v
}

/// A vehicle hovering at 5 m (after 12 s), and a link of `kind`.
fn hovering(kind: LinkKind) -> (Vehicle, Link) {
    let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
    assert!(v.set_param(Param::MisTakeoffAlt, 5.0).is_ok());
    v.command(VehicleCommand::ArmDisarm {
        arm: true,
        force: false,
    });
    v.command(VehicleCommand::Takeoff {
        alt_m: None,
        yaw_ned_rad: None,
    });
    for _ in 0..12_000 {
        v.tick();
    }
    assert!(
        (v.status().pos_ned_m.z + 5.0).abs() < 0.1,
        "hovering at 5 m"
    );
    (v, Link::new(kind, 1))
}

/// REQUEST_MESSAGE `id`: the ACK's result and the message that came with it.
fn request(link: &mut Link, v: &mut Vehicle, id: u32) -> (MavResult, Option<MavMessage>) {
    let mut out = Outbox::new();
    let t = v.time_us();
    link.handle_datagram(
        &command(MavCmd::MAV_CMD_REQUEST_MESSAGE, id as f32, 0.0),
        t,
        v,
        &mut out,
    );
    let msgs = decoded(&out);
    let ack = msgs.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) => Some(a.result),
        _ => None,
    });
    let msg = msgs.into_iter().find(|m| m.message_id() == id);
    (ack.expect("an ACK"), msg)
}

fn requested(link: &mut Link, v: &mut Vehicle, id: u32) -> MavMessage {
    let (ack, msg) = request(link, v, id);
    assert_eq!(ack, MavResult::MAV_RESULT_ACCEPTED, "REQUEST_MESSAGE {id}");
    msg.unwrap_or_else(|| panic!("no message {id} after an accepted REQUEST_MESSAGE"))
}

#[test]
fn every_new_stream_decodes_and_carries_the_vehicle_state() {
    let (mut v, mut link) = hovering(LinkKind::Api);
    let st = *v.status();
    let s = st.sensors;

    // Ground truth: the same position as GLOBAL_POSITION_INT, the true attitude and velocity.
    let MavMessage::HIL_STATE_QUATERNION(gt) = requested(&mut link, &mut v, 115) else {
        panic!()
    };
    let MavMessage::GLOBAL_POSITION_INT(gp) = requested(&mut link, &mut v, 33) else {
        panic!()
    };
    assert_eq!((gt.lat, gt.lon, gt.alt), (gp.lat, gp.lon, gp.alt));
    assert_eq!(gt.time_usec, st.time_us);
    let q = frames::quaternion_from_euler_ned(
        st.euler_ned_rad.x,
        st.euler_ned_rad.y,
        st.euler_ned_rad.z,
    );
    for (got, want) in gt.attitude_quaternion.iter().zip(q) {
        assert!((f64::from(*got) - want).abs() < 1e-6);
    }
    assert_eq!((gt.vx, gt.vy, gt.vz), (gp.vx, gp.vy, gp.vz));
    assert!((f64::from(gt.rollspeed) - st.rates_frd_radps.x).abs() < 1e-6);
    // The true acceleration in mG: near zero in a settled hover.
    let acc_mg = s.accel_ned_mps2 * (1000.0 / 9.80665);
    assert_eq!(gt.zacc, acc_mg.z.round() as i16);
    assert!(gt.xacc.abs() < 50 && gt.zacc.abs() < 50, "{gt:?}");

    // IMU: the model's sample; at hover the specific force is about -g on body z.
    let MavMessage::HIGHRES_IMU(imu) = requested(&mut link, &mut v, 105) else {
        panic!()
    };
    assert_eq!(imu.time_usec, s.imu.time_us);
    assert_eq!(imu.zacc, s.imu.accel_frd_mps2.z as f32);
    assert!((f64::from(imu.zacc) + 9.81).abs() < 0.5, "{imu:?}");
    assert_eq!(imu.xmag, s.mag.field_frd_gauss.x as f32);
    assert!(
        imu.xmag > 0.1 && imu.zmag > 0.3,
        "Zurich's field points north and down: {imu:?}"
    );
    assert_eq!(imu.abs_pressure, (s.baro.pressure_pa / 100.0) as f32);
    assert_eq!(imu.fields_updated.bits(), 0x1BFF);
    let MavMessage::SCALED_IMU(si) = requested(&mut link, &mut v, 26) else {
        panic!()
    };
    assert_eq!(si.time_boot_ms, (s.imu.time_us / 1000) as u32);
    assert_eq!(
        i32::from(si.zacc),
        (f64::from(imu.zacc) / 9.80665 * 1000.0).round() as i32
    );
    assert_eq!(
        i32::from(si.xmag),
        (f64::from(imu.xmag) * 1000.0).round() as i32
    );
    assert_eq!(
        i32::from(si.temperature),
        (s.imu.temperature_degc * 100.0).round() as i32
    );

    // Barometer: ISA at 493 m within its 1 Pa noise.
    let MavMessage::SCALED_PRESSURE(sp) = requested(&mut link, &mut v, 29) else {
        panic!()
    };
    let alt = st.home.alt_amsl_m - st.pos_ned_m.z;
    assert!(
        (f64::from(sp.press_abs) * 100.0 - atmosphere::pressure_pa(alt)).abs() < 6.0,
        "{sp:?}"
    );
    assert_eq!(sp.press_diff, 0.0);

    // GPS from the model: within its noise of the truth, with a fix and PX4's DOPs.
    let MavMessage::GPS_RAW_INT(gps) = requested(&mut link, &mut v, 24) else {
        panic!()
    };
    let truth = st.global();
    let seen = frames::geodetic_to_ned(
        &truth,
        &frames::Geodetic {
            lat_deg: f64::from(gps.lat) * 1e-7,
            lon_deg: f64::from(gps.lon) * 1e-7,
            alt_amsl_m: f64::from(gps.alt) * 1e-3,
        },
    );
    // Default noise 0.025 m per horizontal axis, 0.037 m vertical (stationary sigma): 5 sigma.
    assert!(
        seen.xy().norm() < 0.18 && seen.z.abs() < 0.19,
        "GPS {seen:?} off the truth"
    );
    assert_eq!(gps.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
    assert_eq!((gps.satellites_visible, gps.eph, gps.epv), (10, 70, 110));
    // The accuracies follow from the configured noise: sqrt(2) x 25 mm, 37 mm, 24 mm/s.
    assert_eq!((gps.h_acc, gps.v_acc, gps.vel_acc), (35, 37, 24));
    assert_eq!(gps.time_usec, s.gps.time_us);

    // Odometry: the local position, body-frame velocity, the frames PX4 uses.
    let MavMessage::ODOMETRY(od) = requested(&mut link, &mut v, 331) else {
        panic!()
    };
    assert_eq!(
        (od.x, od.y, od.z),
        (
            st.pos_ned_m.x as f32,
            st.pos_ned_m.y as f32,
            st.pos_ned_m.z as f32
        )
    );
    assert_eq!(
        (od.frame_id, od.child_frame_id),
        (MavFrame::MAV_FRAME_LOCAL_NED, MavFrame::MAV_FRAME_BODY_FRD)
    );
    let v_body = frames::rotation_frd_to_ned(st.euler_ned_rad).inverse() * st.vel_ned_mps;
    assert!(
        (f64::from(od.vx) - v_body.x).abs() < 1e-6 && (f64::from(od.vz) - v_body.z).abs() < 1e-6
    );

    // Setpoints: hovering at the 5 m reference, about half thrust, level.
    let MavMessage::POSITION_TARGET_LOCAL_NED(pt) = requested(&mut link, &mut v, 85) else {
        panic!()
    };
    assert!((pt.z + 5.0).abs() < 1e-3 && pt.vz.abs() < 1e-3, "{pt:?}");
    assert_eq!(pt.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
    let MavMessage::ATTITUDE_TARGET(at) = requested(&mut link, &mut v, 83) else {
        panic!()
    };
    assert!((at.thrust - 0.5).abs() < 0.05, "{at:?}");
    assert!(at.q[0] > 0.9999, "level, heading north: {at:?}");
    assert_eq!(at.type_mask.bits(), 7);

    // Outputs: rotor speeds as PWM, about 1500 us at hover (half of full thrust).
    let MavMessage::SERVO_OUTPUT_RAW(so) = requested(&mut link, &mut v, 36) else {
        panic!()
    };
    for pwm in [so.servo1_raw, so.servo2_raw, so.servo3_raw, so.servo4_raw] {
        assert!((1450..=1550).contains(&pwm), "{so:?}");
    }
    let w = st.rotor_speeds_radps[0] / st.rotor_max_radps;
    assert_eq!(so.servo1_raw, (1000.0 + 1000.0 * w * w).round() as u16);
    let MavMessage::ACTUATOR_OUTPUT_STATUS(ao) = requested(&mut link, &mut v, 375) else {
        panic!()
    };
    assert_eq!(ao.active, 8);
    assert_eq!(ao.actuator[0].round() as u16, so.servo1_raw);
    assert_eq!(ao.actuator[4], 0.0);

    let MavMessage::ESTIMATOR_STATUS(es) = requested(&mut link, &mut v, 230) else {
        panic!()
    };
    assert_eq!(es.flags.bits(), 0x37F);
}

#[test]
fn disarmed_outputs_read_900_us_and_the_imu_feels_gravity() {
    let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
    for _ in 0..500 {
        v.tick();
    }
    let mut link = Link::new(LinkKind::Gcs, 1);
    let MavMessage::SERVO_OUTPUT_RAW(so) = requested(&mut link, &mut v, 36) else {
        panic!()
    };
    assert_eq!([so.servo1_raw, so.servo4_raw, so.servo5_raw], [900, 900, 0]);
    let MavMessage::HIGHRES_IMU(imu) = requested(&mut link, &mut v, 105) else {
        panic!()
    };
    assert!((f64::from(imu.zacc) + 9.81).abs() < 0.5 && f64::from(imu.xacc).abs() < 0.5);
}

/// The ACK result of a raw COMMAND_LONG / COMMAND_INT datagram.
fn ack_of(link: &mut Link, v: &mut Vehicle, bytes: &[u8]) -> MavResult {
    let mut out = Outbox::new();
    let t = v.time_us();
    link.handle_datagram(bytes, t, v, &mut out);
    decoded(&out)
        .into_iter()
        .find_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
        .expect("an ACK")
}

#[test]
fn do_set_actuator_drives_the_outputs_pwm_main_func_routes_to_it() {
    let (mut v, mut link) = hovering(LinkKind::Gcs);
    assert!(v.set_param(Param::PwmMainFunc5, 305.0).is_ok());
    assert!(v.set_param(Param::PwmMainFunc6, 306.0).is_ok());
    assert!(v.set_param(Param::PwmMainFunc7, 301.0).is_ok());
    // Never set: the disarmed value.
    let MavMessage::SERVO_OUTPUT_RAW(so) = requested(&mut link, &mut v, 36) else {
        panic!()
    };
    assert_eq!(
        [so.servo5_raw, so.servo6_raw, so.servo7_raw, so.servo8_raw],
        [900, 900, 900, 0]
    );

    // COMMAND_INT: actuator 5 = 0.5 in x (scaled by 1e7), y unset: actuator 6 stays.
    let int = datagram(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: f32::NAN,
        param2: f32::NAN,
        param3: f32::NAN,
        param4: f32::NAN,
        x: 5_000_000,
        y: i32::MAX,
        z: 0.0,
        command: MavCmd::MAV_CMD_DO_SET_ACTUATOR,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_MISSION,
        current: 0,
        autocontinue: 0,
    }));
    assert_eq!(
        ack_of(&mut link, &mut v, &int),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let MavMessage::ACTUATOR_OUTPUT_STATUS(ao) = requested(&mut link, &mut v, 375) else {
        panic!()
    };
    assert_eq!(&ao.actuator[4..8], &[1750.0, 900.0, 900.0, 0.0]);

    // COMMAND_LONG: actuator 1 = -1, actuator 6 = 0.2 (floats), actuator 5 NaN: unchanged.
    let long = datagram(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: -1.0,
        param2: f32::NAN,
        param3: f32::NAN,
        param4: f32::NAN,
        param5: f32::NAN,
        param6: 0.2,
        param7: 0.0,
        command: MavCmd::MAV_CMD_DO_SET_ACTUATOR,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    }));
    assert_eq!(
        ack_of(&mut link, &mut v, &long),
        MavResult::MAV_RESULT_ACCEPTED
    );
    let MavMessage::SERVO_OUTPUT_RAW(so) = requested(&mut link, &mut v, 36) else {
        panic!()
    };
    assert_eq!(
        [so.servo5_raw, so.servo6_raw, so.servo7_raw],
        [1750, 1600, 1000]
    );
    // The motors still fly on outputs 1..4.
    assert!((1450..=1550).contains(&so.servo1_raw), "{so:?}");

    // Set index 1 does not exist.
    let bad = datagram(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0,
        param7: 1.0,
        command: MavCmd::MAV_CMD_DO_SET_ACTUATOR,
        target_system: 1,
        target_component: 1,
        ..COMMAND_LONG_DATA::default()
    }));
    assert_eq!(
        ack_of(&mut link, &mut v, &bad),
        MavResult::MAV_RESULT_DENIED
    );
}

/// Frames of each id sent by `link` over `seconds` of vehicle time.
fn count_streams(
    link: &mut Link,
    v: &mut Vehicle,
    seconds: f64,
) -> std::collections::HashMap<u32, usize> {
    let mut counts = std::collections::HashMap::new();
    let mut out = Outbox::new();
    for _ in 0..(seconds * 1000.0) as usize {
        v.tick();
        link.poll(v.time_us(), v, &mut out);
        for m in decoded(&out) {
            *counts.entry(m.message_id()).or_insert(0) += 1;
        }
        out.clear();
    }
    counts
}

#[test]
fn defaults_follow_px4_sitl_and_set_message_interval_sets_every_rate() {
    // API link (PX4's Onboard mode): HIGHRES_IMU 50 Hz, ODOMETRY 30 Hz, ground truth and
    // SCALED_IMU off until asked for.
    let (mut v, mut api) = hovering(LinkKind::Api);
    let n = count_streams(&mut api, &mut v, 10.0);
    let rate = |id: u32| *n.get(&id).unwrap_or(&0) as f64 / 10.0;
    for (id, hz) in [
        (105, 50.0),
        (331, 30.0),
        (83, 10.0),
        (85, 10.0),
        (36, 10.0),
        (29, 1.0),
        (230, 1.0),
    ] {
        assert!((rate(id) - hz).abs() <= 0.1, "API {id}: {} Hz", rate(id));
    }
    for id in [115, 26, 375] {
        assert_eq!(rate(id), 0.0, "API {id} is off by default");
    }
    let mut gcs = Link::new(LinkKind::Gcs, 1);
    let n = count_streams(&mut gcs, &mut v, 4.0);
    let gcs_rate = |id: u32| *n.get(&id).unwrap_or(&0) as f64 / 4.0;
    for (id, hz) in [(83, 50.0), (85, 50.0), (36, 50.0), (29, 1.0), (230, 0.5)] {
        assert!(
            (gcs_rate(id) - hz).abs() <= 0.25,
            "GCS {id}: {} Hz",
            gcs_rate(id)
        );
    }
    assert_eq!(gcs_rate(105), 0.0);

    // SET_MESSAGE_INTERVAL: every one of them at 15 Hz (PX4's suite asks ground truth at 15).
    let mut out = Outbox::new();
    for id in NEW_STREAMS {
        let t = v.time_us();
        api.handle_datagram(
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id as f32, 66_667.0),
            t,
            &mut v,
            &mut out,
        );
        let acks: Vec<_> = decoded(&out)
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .collect();
        assert_eq!(
            acks,
            [MavResult::MAV_RESULT_ACCEPTED],
            "SET_MESSAGE_INTERVAL {id}"
        );
        out.clear();
    }
    let n = count_streams(&mut api, &mut v, 20.0);
    for id in NEW_STREAMS {
        let got = *n.get(&id).unwrap_or(&0);
        // 20 s at 15 Hz; the first is sent at once.
        assert!((300..=301).contains(&got), "{id}: {got} in 20 s");
    }
    // -1 stops one; 0 restores its default (off for ground truth).
    for (id, us) in [(115, 0.0), (105, -1.0)] {
        let t = v.time_us();
        api.handle_datagram(
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, id as f32, us),
            t,
            &mut v,
            &mut out,
        );
        out.clear();
    }
    let n = count_streams(&mut api, &mut v, 2.0);
    assert_eq!((n.get(&115), n.get(&105)), (None, None));
}

#[test]
fn the_same_seed_gives_the_same_sensor_telemetry() {
    let record = |seed: f64| {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).expect("vehicle");
        assert!(v.set_param(Param::SimSensSeed, seed).is_ok());
        let mut link = Link::new(LinkKind::Api, 1);
        let mut frames = Vec::new();
        let mut out = Outbox::new();
        for _ in 0..2000 {
            v.tick();
            link.poll(v.time_us(), &mut v, &mut out);
            for m in decoded(&out) {
                if matches!(m, MavMessage::HIGHRES_IMU(_) | MavMessage::GPS_RAW_INT(_)) {
                    frames.push(m);
                }
            }
            out.clear();
        }
        frames
    };
    let a = record(7.0);
    assert!(a.len() > 100);
    assert_eq!(a, record(7.0));
    assert_ne!(a, record(8.0));
}

#[test]
fn zero_noise_parameters_make_the_sensors_read_the_truth() {
    let (mut v, mut link) = hovering(LinkKind::Api);
    for p in [
        Param::SimAccNoise,
        Param::SimGyroNoise,
        Param::SimMagNoise,
        Param::SimBaroNoise,
        Param::SimGpsNoiseH,
        Param::SimGpsNoiseV,
        Param::SimGpsNoiseS,
    ] {
        assert!(v.set_param(p, 0.0).is_ok());
    }
    for _ in 0..1000 {
        v.tick();
    }
    let st = *v.status();
    let MavMessage::GPS_RAW_INT(gps) = requested(&mut link, &mut v, 24) else {
        panic!()
    };
    // The GPS sample is up to 125 ms old: compare with where the vehicle was then (hovering).
    let truth = st.global();
    assert!((f64::from(gps.lat) * 1e-7 - truth.lat_deg).abs() < 1e-7);
    assert!((f64::from(gps.alt) * 1e-3 - truth.alt_amsl_m).abs() < 0.01);
    let MavMessage::HIGHRES_IMU(imu) = requested(&mut link, &mut v, 105) else {
        panic!()
    };
    assert_eq!(imu.xgyro, st.rates_frd_radps.x as f32);
    let MavMessage::SCALED_PRESSURE(sp) = requested(&mut link, &mut v, 29) else {
        panic!()
    };
    let true_alt = st.home.alt_amsl_m - st.pos_ned_m.z;
    assert!((st.sensors.baro.pressure_alt_m - true_alt).abs() < 0.02);
    assert!((f64::from(sp.press_abs) * 100.0 - atmosphere::pressure_pa(true_alt)).abs() < 0.2);
}
