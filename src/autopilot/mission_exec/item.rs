//! Mission items as the executor understands them. Each stored [`MissionItem`] is parsed once,
//! when the mission is loaded, into a [`MissionCommand`]: typed fields with their units in the
//! name, the frame resolved into an [`Altitude`], yaw in NED radians. A command the executor
//! does not fly stays verbatim in [`MissionCommand::Other`] and is skipped.
//!
//! Parsing never fails and never panics: items that bypassed the upload checks (a hand-made list,
//! a fuzz test) parse to values the executor tolerates, and an item whose setpoint would not be
//! finite is skipped when it becomes active. Positions stay geodetic here; they become NED from
//! home (through `crate::frames`) when the item becomes active, because home may move between
//! the load and the flight.
//!
//! Adding a command the executor performs: a variant here, its arm in [`parse`], and its
//! function in the executor (`MissionExecutor::activate` calls one function per variant).

use nalgebra::Vector3;

use crate::frames::{self, Geodetic};
use crate::plan::{MissionItem, cmd, frame};

/// An item's altitude with its frame resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Altitude {
    /// Above mean sea level (`MAV_FRAME_GLOBAL`, `MAV_FRAME_GLOBAL_INT`), m.
    AmslM(f64),
    /// Above home: the relative frames, and the terrain frames (flat terrain at home altitude).
    AboveHomeM(f64),
    /// None given (a LAND's NaN altitude): the ground at home altitude, NED z = 0.
    HomeGround,
}

/// Where an item is: latitude/longitude (deg) and its altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ItemPosition {
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude, frame resolved.
    pub alt: Altitude,
}

impl ItemPosition {
    /// The item's x/y/z in its frame. Frames other than the AMSL ones count z from home.
    fn of(item: &MissionItem) -> ItemPosition {
        let z_m = f64::from(item.z);
        ItemPosition {
            lat_deg: item.lat_deg(),
            lon_deg: item.lon_deg(),
            alt: match item.frame {
                frame::GLOBAL | frame::GLOBAL_INT => Altitude::AmslM(z_m),
                _ => Altitude::AboveHomeM(z_m),
            },
        }
    }

    /// Position relative to `home`, NED (m).
    pub fn ned_m(&self, home: &Geodetic) -> Vector3<f64> {
        let alt_amsl_m = match self.alt {
            Altitude::AmslM(a) => a,
            Altitude::AboveHomeM(a) => home.alt_amsl_m + a,
            Altitude::HomeGround => home.alt_amsl_m,
        };
        let mut ned = frames::geodetic_to_ned(
            home,
            &Geodetic {
                lat_deg: self.lat_deg,
                lon_deg: self.lon_deg,
                alt_amsl_m,
            },
        );
        if self.alt == Altitude::HomeGround {
            ned.z = 0.0;
        }
        ned
    }
}

/// CONDITION_YAW's heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YawTarget {
    /// Absolute NED heading (rad, wrapped).
    AbsoluteRad(f64),
    /// Turn by this much from the heading at activation (rad, clockwise positive).
    RelativeRad(f64),
}

/// DO_CHANGE_SPEED's param2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedChange {
    /// Fly the following legs at this horizontal speed (clamped to the maximum), m/s.
    SetMps(f64),
    /// -2: back to the default speed.
    Default,
    /// -1 (or anything else): no change.
    Keep,
}

/// A stored item's command, parsed. Yaws are NED radians, `None` = not given (NaN).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MissionCommand {
    /// NAV_WAYPOINT (16): fly there, hold `hold_s`; p2 acceptance radius, p4 yaw.
    Waypoint {
        /// Target.
        position: ItemPosition,
        /// p1, s (NaN, negative, infinite: 0).
        hold_s: f64,
        /// p2, m; `None` (<= 0, NaN) = the default radius.
        acceptance_radius_m: Option<f64>,
        /// p4; `None` = face along the leg.
        yaw_ned_rad: Option<f64>,
    },
    /// NAV_LOITER_TURNS (18), NAV_LOITER_TO_ALT (31), NAV_SPLINE_WAYPOINT (82): flown as plain
    /// waypoints (default acceptance, no hold, yaw along the leg).
    PlainWaypoint {
        /// Target.
        position: ItemPosition,
    },
    /// NAV_LOITER_TIME (19): fly there, hold p1 s.
    LoiterTime {
        /// Target.
        position: ItemPosition,
        /// p1, s (NaN, negative, infinite: 0).
        hold_s: f64,
    },
    /// NAV_LOITER_UNLIM (17): fly there and hold until the current item is changed.
    LoiterUnlimited {
        /// Target.
        position: ItemPosition,
        /// p4; `None` = face along the leg.
        yaw_ned_rad: Option<f64>,
    },
    /// NAV_TAKEOFF (22): climb vertically to the item's altitude (its lat/lon are not used).
    Takeoff {
        /// Only the altitude is used.
        position: ItemPosition,
        /// p4; `None` = keep the heading.
        yaw_ned_rad: Option<f64>,
    },
    /// NAV_LAND (21): fly over the point at the current altitude, then descend until landed.
    Land {
        /// `None` (x = y = 0): land where the vehicle is, at home altitude.
        point: Option<ItemPosition>,
        /// p4; `None` = keep the heading.
        yaw_ned_rad: Option<f64>,
    },
    /// NAV_RETURN_TO_LAUNCH (20): climb to the return altitude, fly home, land.
    ReturnToLaunch,
    /// NAV_DELAY (93) with a delay in seconds (a time of day, p1 < 0, is [`Self::Other`]).
    Delay {
        /// p1, s.
        delay_s: f64,
    },
    /// CONDITION_YAW (115): hold position and turn.
    ConditionYaw {
        /// p1 deg; p4 = 1 relative, p3 = -1 counter-clockwise.
        heading: YawTarget,
    },
    /// DO_CHANGE_SPEED (178): p2 for the following legs.
    ChangeSpeed(SpeedChange),
    /// DO_JUMP (177): jump to `target_seq` while this item's counter is below `repeat`.
    Jump {
        /// p1.
        target_seq: usize,
        /// p2 (NaN, negative: 0).
        repeat: u32,
    },
    /// DO_SET_ACTUATOR (187): actuators 1..4 in p1..p4, 5 and 6 in x / y scaled by 1e7 (as in
    /// COMMAND_INT), the set index in z.
    SetActuator(crate::autopilot::actuators::SetActuator),
    /// Anything else, verbatim: skipped with an `ExecEvent::Skipped`.
    Other(MissionItem),
}

/// One item as the executor runs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedItem {
    /// What to do.
    pub command: MissionCommand,
    /// The stored `MAV_CMD` id (for the skip event).
    pub command_id: u16,
    /// The stored autocontinue flag is not 0: go on after the item (else hold there).
    pub autocontinue: bool,
}

/// Wrap an angle to (-pi, pi].
pub(crate) fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// A yaw param in degrees: `None` when not finite (NaN = "keep" or "along the leg").
fn yaw_deg(p: f32) -> Option<f64> {
    p.is_finite().then(|| wrap_pi(f64::from(p).to_radians()))
}

/// A hold time param: negative, NaN and infinite are 0.
fn hold_s(p: f32) -> f64 {
    let h = f64::from(p).max(0.0);
    if h.is_finite() { h } else { 0.0 }
}

/// Parse one stored item (see the module docs).
pub fn parse(item: &MissionItem) -> PlannedItem {
    let [p1, p2, p3, p4] = item.params;
    let position = ItemPosition::of(item);
    let command = match item.command {
        cmd::NAV_WAYPOINT => MissionCommand::Waypoint {
            position,
            hold_s: hold_s(p1),
            acceptance_radius_m: {
                let r = f64::from(p2);
                (r > 0.0 && r.is_finite()).then_some(r)
            },
            yaw_ned_rad: yaw_deg(p4),
        },
        cmd::NAV_LOITER_TURNS | cmd::NAV_LOITER_TO_ALT | cmd::NAV_SPLINE_WAYPOINT => {
            MissionCommand::PlainWaypoint { position }
        }
        cmd::NAV_LOITER_TIME => MissionCommand::LoiterTime {
            position,
            hold_s: hold_s(p1),
        },
        cmd::NAV_LOITER_UNLIM => MissionCommand::LoiterUnlimited {
            position,
            yaw_ned_rad: yaw_deg(p4),
        },
        cmd::NAV_TAKEOFF => MissionCommand::Takeoff {
            position,
            yaw_ned_rad: yaw_deg(p4),
        },
        cmd::NAV_LAND => MissionCommand::Land {
            point: (item.x != 0 || item.y != 0).then_some(ItemPosition {
                alt: if item.z.is_finite() {
                    position.alt
                } else {
                    Altitude::HomeGround
                },
                ..position
            }),
            yaw_ned_rad: yaw_deg(p4),
        },
        cmd::NAV_RETURN_TO_LAUNCH => MissionCommand::ReturnToLaunch,
        cmd::NAV_DELAY if p1 >= 0.0 && p1.is_finite() => MissionCommand::Delay {
            delay_s: f64::from(p1),
        },
        cmd::CONDITION_YAW => {
            let angle_rad = f64::from(p1).to_radians();
            MissionCommand::ConditionYaw {
                heading: if p4 == 1.0 {
                    let dir = if p3 == -1.0 { -1.0 } else { 1.0 };
                    YawTarget::RelativeRad(dir * angle_rad)
                } else {
                    YawTarget::AbsoluteRad(wrap_pi(angle_rad))
                },
            }
        }
        cmd::DO_CHANGE_SPEED => {
            let speed = f64::from(p2);
            MissionCommand::ChangeSpeed(if speed > 0.0 && speed.is_finite() {
                SpeedChange::SetMps(speed)
            } else if speed == -2.0 {
                SpeedChange::Default
            } else {
                SpeedChange::Keep
            })
        }
        cmd::DO_JUMP => MissionCommand::Jump {
            target_seq: p1 as usize,
            repeat: if p2.is_finite() && p2 > 0.0 {
                p2 as u32
            } else {
                0
            },
        },
        cmd::DO_SET_ACTUATOR => MissionCommand::SetActuator(
            crate::autopilot::actuators::SetActuator::from_int(item.params, item.x, item.y, item.z),
        ),
        _ => MissionCommand::Other(*item),
    };
    PlannedItem {
        command,
        command_id: item.command,
        autocontinue: item.autocontinue != 0,
    }
}

#[cfg(test)]
mod tests;
