//! The checks an uploaded (or preloaded) item must pass before it is stored: frames the
//! vehicle flies, coordinates in range, and the params each command needs. A failure is the
//! precise `MAV_MISSION_RESULT` the uploader gets.

use mavlink::dialects::common::MavMissionResult;

use super::{MissionItem, MissionType};
use crate::plan::{cmd, frame};

#[cfg(test)]
mod tests;

/// Commands whose x/y/z are a position (they may not use `MAV_FRAME_MISSION`).
fn is_positional(command: u16, mission_type: MissionType) -> bool {
    mission_type != MissionType::Mission
        || matches!(
            command,
            cmd::NAV_WAYPOINT
                | cmd::NAV_LOITER_UNLIM
                | cmd::NAV_LOITER_TURNS
                | cmd::NAV_LOITER_TIME
                | cmd::NAV_LAND
                | cmd::NAV_TAKEOFF
                | cmd::NAV_LOITER_TO_ALT
                | cmd::NAV_SPLINE_WAYPOINT
                | cmd::NAV_VTOL_TAKEOFF
                | cmd::NAV_VTOL_LAND
        )
}

/// The checks an upload (and a preload) applies to item `seq` of `count`. Frames: global
/// 0/3/5/6 for everything; 2 (MISSION) only for items without a position. NaN params are
/// legal (they mean "default") except where a number is required.
pub fn validate_item(
    item: &MissionItem,
    seq: u16,
    count: u16,
    mission_type: MissionType,
) -> Result<(), MavMissionResult> {
    use MavMissionResult as R;
    let positional = is_positional(item.command, mission_type);
    let global = matches!(
        item.frame,
        frame::GLOBAL
            | frame::GLOBAL_RELATIVE_ALT
            | frame::GLOBAL_INT
            | frame::GLOBAL_RELATIVE_ALT_INT
    );
    if !(global || (item.frame == frame::MISSION && !positional)) {
        return Err(R::MAV_MISSION_UNSUPPORTED_FRAME);
    }
    let [p1, p2, p3, p4] = item.params.map(f64::from);
    let z = f64::from(item.z);
    if positional {
        if item.x.unsigned_abs() > 900_000_000 {
            return Err(R::MAV_MISSION_INVALID_PARAM5_X);
        }
        if item.y.unsigned_abs() > 1_800_000_000 {
            return Err(R::MAV_MISSION_INVALID_PARAM6_Y);
        }
        // A landing altitude may be NaN ("ground"); everything else needs one.
        let z_ok = z.is_finite() || (item.command == cmd::NAV_LAND && z.is_nan());
        if !z_ok {
            return Err(R::MAV_MISSION_INVALID_PARAM7);
        }
    }
    let integer = |v: f64| v.is_finite() && v.fract() == 0.0;
    match item.command {
        cmd::NAV_WAYPOINT | cmd::NAV_LOITER_TIME if p1 < 0.0 || p1.is_infinite() => {
            return Err(R::MAV_MISSION_INVALID_PARAM1);
        }
        cmd::NAV_WAYPOINT if p2 < 0.0 || p2.is_infinite() => {
            return Err(R::MAV_MISSION_INVALID_PARAM2);
        }
        cmd::NAV_DELAY if p1 < -1.0 || p1.is_infinite() => {
            return Err(R::MAV_MISSION_INVALID_PARAM1);
        }
        cmd::DO_JUMP => {
            if !integer(p1) || p1 < 0.0 || p1 >= f64::from(count) || p1 == f64::from(seq) {
                return Err(R::MAV_MISSION_INVALID_PARAM1);
            }
            if !integer(p2) || p2 < 0.0 {
                return Err(R::MAV_MISSION_INVALID_PARAM2);
            }
        }
        cmd::DO_CHANGE_SPEED if !(p2 >= -2.0 && p2.is_finite()) => {
            return Err(R::MAV_MISSION_INVALID_PARAM2);
        }
        cmd::CONDITION_YAW => {
            if !p1.is_finite() {
                return Err(R::MAV_MISSION_INVALID_PARAM1);
            }
            if !(p3.is_nan() || p3 == -1.0 || p3 == 0.0 || p3 == 1.0) {
                return Err(R::MAV_MISSION_INVALID_PARAM3);
            }
            if !(p4.is_nan() || p4 == 0.0 || p4 == 1.0) {
                return Err(R::MAV_MISSION_INVALID_PARAM4);
            }
        }
        cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            if !(integer(p1) && p1 >= 3.0) =>
        {
            return Err(R::MAV_MISSION_INVALID_PARAM1);
        }
        cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION
            if !(p1.is_finite() && p1 > 0.0) =>
        {
            return Err(R::MAV_MISSION_INVALID_PARAM1);
        }
        _ => {}
    }
    Ok(())
}
