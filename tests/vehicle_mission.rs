//! The mission protocol and Mission mode of the real binary, over loopback UDP, driven by a
//! client built on the `mavlink` crate (what `tests/vehicle_live.rs` does not already cover):
//! every item returned bitwise as uploaded (NaN params, a NaN with a payload, frames 0/2/3/5/6,
//! a command the executor does not fly), a legacy MISSION_REQUEST answered with
//! MISSION_ITEM_INT, MISSION_START flying the list with a MISSION_ITEM_REACHED for every item in
//! order (each one before the MISSION_CURRENT that moves past it, as PX4 sends them), the
//! COMPLETE state, the landing where the last item says, and MISSION_COUNT 0 clearing the list.
//! Every wait is bounded; `--speed` keeps the flight short.

// MISSION_REQUEST and MISSION_ITEM are deprecated in the dialect; sending and refusing them is
// the point here.
#![allow(deprecated)]

mod common;

use std::time::Duration;

use common::vehicle::{GCS_ID, Vehicle};
use mavlink::dialects::common::*;

const HOME_LAT: f64 = 47.397742;
const HOME_LON: f64 = 8.545594;
const HOME_AMSL_M: f32 = 488.0;
const EARTH_RADIUS_M: f64 = 6_378_137.0;
/// A quiet NaN with a payload: stored "verbatim" means these exact bits come back.
const NAN_WITH_PAYLOAD: u32 = 0x7fc0_1234;

fn latlon_e7(north_m: f64, east_m: f64) -> (i32, i32) {
    let lat = HOME_LAT + (north_m / EARTH_RADIUS_M).to_degrees();
    let lon = HOME_LON + (east_m / (EARTH_RADIUS_M * HOME_LAT.to_radians().cos())).to_degrees();
    ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32)
}

#[allow(clippy::too_many_arguments)]
fn item(
    seq: u16,
    command: MavCmd,
    frame: MavFrame,
    params: [f32; 4],
    (x, y): (i32, i32),
    z: f32,
) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        x,
        y,
        z,
        seq,
        command,
        target_system: 1,
        target_component: 1,
        frame,
        current: u8::from(seq == 0),
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

/// Every field that travels, floats by their bits.
fn wire_fields(i: &MISSION_ITEM_INT_DATA) -> impl PartialEq + std::fmt::Debug {
    (
        i.seq,
        i.frame as u8,
        i.command as u16,
        i.current,
        i.autocontinue,
        [i.param1, i.param2, i.param3, i.param4, i.z].map(f32::to_bits),
        (i.x, i.y),
        i.mission_type as u8,
    )
}

/// Take off to 6 m, 6 m/s legs, two waypoints (relative and AMSL frames) with a camera item
/// between them the executor does not fly, land 10 m east of home.
fn flight_plan() -> Vec<MISSION_ITEM_INT_DATA> {
    let nan = f32::NAN;
    let payload_nan = f32::from_bits(NAN_WITH_PAYLOAD);
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    vec![
        item(
            0,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            rel,
            [0.0, 0.0, 0.0, nan],
            latlon_e7(0.0, 0.0),
            6.0,
        ),
        item(
            1,
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            [1.0, 6.0, -1.0, 0.0],
            (0, 0),
            nan,
        ),
        item(
            2,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            [0.0, 1.5, payload_nan, nan],
            latlon_e7(15.0, 0.0),
            6.0,
        ),
        item(
            3,
            MavCmd::MAV_CMD_IMAGE_START_CAPTURE,
            MavFrame::MAV_FRAME_MISSION,
            [0.0, 2.0, 3.0, nan],
            (0, 0),
            nan,
        ),
        item(
            4,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavFrame::MAV_FRAME_GLOBAL,
            [0.5, 1.0, 0.0, 90.0],
            latlon_e7(15.0, 10.0),
            HOME_AMSL_M + 6.0,
        ),
        item(
            5,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavFrame::MAV_FRAME_GLOBAL_INT,
            [0.0, 1.0, 0.0, nan],
            latlon_e7(0.0, 10.0),
            HOME_AMSL_M + 6.0,
        ),
        item(
            6,
            MavCmd::MAV_CMD_NAV_LAND,
            rel,
            [0.0, 0.0, 0.0, nan],
            latlon_e7(0.0, 10.0),
            0.0,
        ),
    ]
}

#[test]
fn upload_download_bitwise_fly_every_item_in_order_then_clear() {
    let mut v = Vehicle::start(6.0);
    assert!(v.heartbeat(Duration::from_secs(10)).is_some(), "heartbeat");
    let plan = flight_plan();

    // Upload: accepted after every item was asked for once, in order.
    let (result, asked) = v.upload(&plan);
    assert_eq!(result, Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert_eq!(asked, (0..plan.len() as u16).collect::<Vec<_>>());

    // Download (seq 3 by the legacy MISSION_REQUEST): the same items, bit for bit.
    let got = v.download(&[3]).expect("download");
    assert_eq!(got.len(), plan.len());
    for (g, p) in got.iter().zip(&plan) {
        assert_eq!(wire_fields(g), wire_fields(p), "item {} differs", p.seq);
        assert_eq!(
            (g.target_system, g.target_component),
            GCS_ID,
            "addressed to the downloader"
        );
    }

    // Fly it: arm, MISSION_START from item 0 to the last.
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            Duration::from_secs(10),
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let last = plan.len() as f32 - 1.0;
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_MISSION_START,
            [0.0, last, 0.0, 0.0, 0.0, 0.0, 0.0],
            Duration::from_secs(10),
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let mut reached: Vec<u16> = Vec::new();
    let mut currents: Vec<(u16, MissionState)> = Vec::new();
    let mut skipped_text = false;
    let complete = v.until_msg(Duration::from_secs(120), |m| {
        match m {
            MavMessage::MISSION_ITEM_REACHED(r) if reached.last() != Some(&r.seq) => {
                reached.push(r.seq)
            }
            MavMessage::MISSION_CURRENT(c) => {
                assert_eq!(c.total, plan.len() as u16, "MISSION_CURRENT.total");
                if currents.last() != Some(&(c.seq, c.mission_state)) {
                    // Moving on to seq s: everything before it was reported reached already.
                    if c.mission_state == MissionState::MISSION_STATE_ACTIVE && c.seq > 0 {
                        assert_eq!(
                            reached.last(),
                            Some(&(c.seq - 1)),
                            "MISSION_CURRENT {} before MISSION_ITEM_REACHED {}",
                            c.seq,
                            c.seq - 1
                        );
                    }
                    currents.push((c.seq, c.mission_state));
                }
                if c.mission_state == MissionState::MISSION_STATE_COMPLETE {
                    return Some(());
                }
            }
            MavMessage::STATUSTEXT(t) => {
                let text = String::from_utf8_lossy(&t.text.to_vec()).to_string();
                skipped_text |= text.contains("item 3") && text.contains("2000");
            }
            _ => {}
        }
        None
    });
    assert!(
        complete.is_some(),
        "COMPLETE; reached {reached:?}, current {currents:?}"
    );
    assert_eq!(
        reached,
        (0..plan.len() as u16).collect::<Vec<_>>(),
        "every item reached in order"
    );
    let seqs: Vec<u16> = currents.iter().map(|c| c.0).collect();
    assert!(
        seqs.windows(2).all(|w| w[0] <= w[1]),
        "current seq only advances: {currents:?}"
    );
    assert!(
        skipped_text,
        "a STATUSTEXT names the skipped IMAGE_START_CAPTURE item"
    );

    // The last item lands 10 m east of home; then the vehicle disarms itself.
    let disarmed = v.until_msg(Duration::from_secs(30), |m| match m {
        MavMessage::HEARTBEAT(h) if h.base_mode.bits() & 128 == 0 => Some(()),
        _ => None,
    });
    assert!(disarmed.is_some(), "landed and disarmed");
    let (x, y, z) = v
        .until_msg(Duration::from_secs(5), |m| match m {
            MavMessage::LOCAL_POSITION_NED(p) => Some((p.x, p.y, p.z)),
            _ => None,
        })
        .expect("position");
    assert!(
        x.abs() < 0.5 && (y - 10.0).abs() < 0.5 && z.abs() < 0.05,
        "landed at {x} {y} {z}"
    );

    // The list survives the flight; MISSION_COUNT 0 clears it.
    assert_eq!(v.download(&[]).map(|d| d.len()), Some(plan.len()));
    let (result, asked) = v.upload(&[]);
    assert_eq!(result, Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert!(asked.is_empty(), "nothing requested for count 0");
    assert_eq!(v.download(&[]).map(|d| d.len()), Some(0));
    let no_mission = v.until_msg(Duration::from_secs(5), |m| match m {
        MavMessage::MISSION_CURRENT(c) => Some(c.mission_state),
        _ => None,
    });
    assert_eq!(no_mission, Some(MissionState::MISSION_STATE_NO_MISSION));
}

/// Every MISSION_CURRENT (seq, total, state) the vehicle sends within `window`.
fn mission_currents(v: &mut Vehicle, window: Duration) -> Vec<(u16, u16, MissionState)> {
    let mut seen = Vec::new();
    let _ = v.until_msg(window, |m| {
        if let MavMessage::MISSION_CURRENT(c) = m {
            seen.push((c.seq, c.total, c.mission_state));
        }
        None::<()>
    });
    seen
}

/// A set-current (by DO_SET_MISSION_CURRENT and by MISSION_SET_CURRENT) is announced once and
/// stays: no MISSION_CURRENT after it goes back to the old seq before the executor has heard of
/// it (it used to send 0, 6, 0, 6 within a few ms). An upload likewise never reports the old
/// plan's state with the new plan's total.
#[test]
fn mission_current_never_steps_back_after_a_set_current_or_an_upload() {
    let mut v = Vehicle::start(1.0);
    assert!(v.heartbeat(Duration::from_secs(10)).is_some(), "heartbeat");
    let plan = flight_plan();
    let total = plan.len() as u16;
    let (result, _) = v.upload(&plan);
    assert_eq!(result, Some(MavMissionResult::MAV_MISSION_ACCEPTED));
    // From the ACK on: the new plan, not started, at seq 0 (the 1 Hz stream shows it too).
    let after_upload = mission_currents(&mut v, Duration::from_millis(1_500));
    assert!(!after_upload.is_empty(), "MISSION_CURRENT streams at 1 Hz");
    assert!(
        after_upload
            .iter()
            .all(|c| *c == (0, total, MissionState::MISSION_STATE_NOT_STARTED)),
        "{after_upload:?}"
    );

    let target = total - 2;
    assert_eq!(
        v.command(
            MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
            [f32::from(target), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            Duration::from_secs(5)
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    // The reply follows the ACK; the mission is not started, so nothing moves it after that.
    let seqs: Vec<u16> = mission_currents(&mut v, Duration::from_millis(2_500))
        .iter()
        .map(|c| c.0)
        .collect();
    assert!(seqs.len() >= 2, "the reply and the 1 Hz stream: {seqs:?}");
    assert!(seqs.iter().all(|s| *s == target), "{seqs:?}");

    // MISSION_SET_CURRENT (QGC, MAVSDK): the stream may still show the old seq before the
    // message is handled, never after the new one appeared.
    v.send(&MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 1,
        target_system: 1,
        target_component: 1,
    }));
    let seqs: Vec<u16> = mission_currents(&mut v, Duration::from_millis(2_500))
        .iter()
        .map(|c| c.0)
        .collect();
    let first = seqs.iter().position(|s| *s == 1);
    assert!(
        first.is_some_and(
            |k| seqs[k..].iter().all(|s| *s == 1) && seqs[..k].iter().all(|s| *s == target)
        ),
        "{seqs:?}"
    );
}
