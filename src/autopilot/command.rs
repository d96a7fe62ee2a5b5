//! Typed vehicle commands and their outcomes: what the link decodes MAVLink commands, SET_MODE
//! and offboard setpoints into, and what the autopilot answers.
//!
//! Owns only plain data. Values keep MAVLink's conventions (NED, radians, AMSL metres) so the link
//! needs no frame knowledge; the autopilot converts them through `crate::frames`. `None` means
//! "not given" (a NaN on the wire): keep the current value.

use nalgebra::Vector3;

use super::manual::Sticks;
use super::mode::FlightMode;

/// Commanded targets (takeoff, reposition, offboard positions) more than this far above home
/// are denied (m): far above any test flight, and above it the paper's low-altitude turbulence
/// model (Eq. 20-22, valid below 1000 ft) would long have stopped applying.
pub const MAX_HEIGHT_ABOVE_HOME_M: f64 = 500.0;
/// Commanded targets farther than this from home horizontally are denied (m).
pub const MAX_RANGE_M: f64 = 100_000.0;

/// FAILURE_UNIT_SYSTEM_MOTOR.
pub const FAILURE_UNIT_MOTOR: u16 = 101;
/// FAILURE_TYPE_OK.
pub const FAILURE_TYPE_OK: u16 = 0;
/// FAILURE_TYPE_OFF.
pub const FAILURE_TYPE_OFF: u16 = 1;

/// Which altitude a target altitude is measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AltitudeRef {
    /// Above mean sea level (MAV_FRAME_GLOBAL 0, GLOBAL_INT 5).
    Amsl,
    /// Above home (MAV_FRAME_GLOBAL_RELATIVE_ALT 3, *_INT 6).
    Home,
}

/// A global position target; every coordinate may be absent (keep the current one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalTarget {
    /// Latitude (deg).
    pub lat_deg: Option<f64>,
    /// Longitude (deg).
    pub lon_deg: Option<f64>,
    /// Altitude (m), measured from `alt_ref`.
    pub alt_m: Option<f64>,
    /// Altitude reference.
    pub alt_ref: AltitudeRef,
}

/// The frame of an offboard setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OffboardFrame {
    /// MAV_FRAME_LOCAL_NED (1): NED about home.
    LocalNed,
    /// MAV_FRAME_LOCAL_OFFSET_NED (7): NED offset from the current position.
    LocalOffsetNed,
    /// MAV_FRAME_BODY_NED (8): offset / velocity rotated by the current heading.
    BodyNed,
    /// SET_POSITION_TARGET_GLOBAL_INT with this altitude reference.
    Global(AltitudeRef),
}

/// One offboard setpoint (SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT) after the type mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardSetpoint {
    /// Frame of `position` and `velocity`.
    pub frame: OffboardFrame,
    /// Position (m, NED; for `Global`: x = lat deg, y = lon deg, z = altitude m). Components may
    /// be NaN (keep current).
    pub position: Option<Vector3<f64>>,
    /// Velocity (m/s, NED, or body-heading-rotated for `BodyNed`), used when no position is given.
    pub velocity_ned_mps: Option<Vector3<f64>>,
    /// Yaw (rad, NED: clockwise from north).
    pub yaw_ned_rad: Option<f64>,
    /// Yaw rate (rad/s, NED), used when no yaw is given.
    pub yaw_rate_ned_radps: Option<f64>,
}

/// A FOLLOW_TARGET (#144) report as PX4 reads it: position and velocity; the rest of the
/// message (`est_capabilities`, attitude, rates, covariances) is not used, as on PX4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowTargetReport {
    /// Latitude (deg; `lat` x 1e-7). Out of -90..90 means "no position".
    pub lat_deg: f64,
    /// Longitude (deg). Out of -180..180 means "no position".
    pub lon_deg: f64,
    /// Altitude (m AMSL); NaN means "no position".
    pub alt_amsl_m: f64,
    /// Velocity (m/s, NED); a NaN component means "no velocity".
    pub vel_ned_mps: [f64; 3],
}

/// Speed kinds of MAV_CMD_DO_CHANGE_SPEED param 1.
/// A SET_ATTITUDE_TARGET in MAVLink's conventions, its `type_mask` applied: `None` is ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSetpoint {
    /// Attitude quaternion `(w, x, y, z)`, FRD body in NED (not ignored: ATTITUDE_IGNORE clear).
    pub q_ned: Option<[f64; 4]>,
    /// Body rates (rad/s, FRD), each unless its BODY_*_RATE_IGNORE bit is set.
    pub body_rates_frd_radps: [Option<f64>; 3],
    /// Normalised collective thrust 0..1 (`thrust`, or `-thrust_body[2]` with THRUST_BODY_SET),
    /// unless THROTTLE_IGNORE.
    pub thrust: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedKind {
    /// 0 airspeed (treated as ground speed: the vehicle has no airspeed sensor).
    Air,
    /// 1 ground speed.
    Ground,
    /// 2 climb speed.
    Climb,
    /// 3 descent speed.
    Descent,
}

/// A command to the vehicle, decoded from COMMAND_LONG / COMMAND_INT, SET_MODE or an offboard
/// setpoint message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VehicleCommand {
    /// MAV_CMD_COMPONENT_ARM_DISARM (400); `force` = magic 21196 (or QGC's 2989).
    ArmDisarm {
        /// Arm (true) or disarm.
        arm: bool,
        /// Skip the checks (arm) or disarm in flight (kill).
        force: bool,
    },
    /// MAV_CMD_NAV_TAKEOFF (22): param 7 altitude (AMSL, see the autopilot for how a small
    /// value is read), param 4 yaw (deg per the spec; NaN keeps).
    Takeoff {
        /// Param 7.
        alt_m: Option<f64>,
        /// Param 4 (rad, NED).
        yaw_ned_rad: Option<f64>,
    },
    /// MAV_CMD_NAV_LAND (21) at the current position.
    Land {
        /// Param 4 (rad, NED).
        yaw_ned_rad: Option<f64>,
    },
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH (20).
    ReturnToLaunch,
    /// MAV_CMD_DO_SET_MODE (176), or the SET_MODE message (no ACK), as PX4 `(main, sub)`.
    SetMode {
        /// PX4 main mode.
        main: u8,
        /// PX4 sub mode.
        sub: u8,
    },
    /// A mode request already decoded (internal use, tests).
    SetFlightMode(FlightMode),
    /// MAV_CMD_DO_REPOSITION (192).
    Reposition {
        /// Param 1 ground speed (m/s); `None` or negative keeps.
        speed_mps: Option<f64>,
        /// Param 4 yaw (rad, NED).
        yaw_ned_rad: Option<f64>,
        /// Target.
        target: GlobalTarget,
    },
    /// MAV_CMD_DO_CHANGE_SPEED (178): `None` = no change (-1), `Some(x < 0)` other than -1 restores
    /// the default (-2).
    ChangeSpeed {
        /// Param 1.
        kind: SpeedKind,
        /// Param 2 (m/s).
        speed_mps: Option<f64>,
    },
    /// MAV_CMD_INJECT_FAILURE (420), raw unit / type / instance.
    InjectFailure {
        /// FAILURE_UNIT.
        unit: u16,
        /// FAILURE_TYPE.
        failure_type: u16,
        /// Instance (0 = all).
        instance: i32,
    },
    /// An offboard setpoint (SET_POSITION_TARGET_*): no ACK.
    Offboard(OffboardSetpoint),
    /// MAV_CMD_MISSION_START (300): start (or resume) the mission, from `first_item` if given.
    /// MANUAL_CONTROL: the sticks (RC over MAVLink).
    ManualControl(Sticks),
    /// SET_ATTITUDE_TARGET: an offboard attitude or body-rate setpoint.
    OffboardAttitude(AttitudeSetpoint),
    /// FOLLOW_TARGET: where the target of follow-me is (no ACK).
    FollowTarget(FollowTargetReport),
    MissionStart {
        /// Param 1.
        first_item: Option<u16>,
    },
    /// A HEARTBEAT from a ground station (MAV_TYPE_GCS): the data link is alive (COM_DL_LOSS_T).
    /// No ACK.
    GcsHeartbeat,
    /// MAV_CMD_DO_ORBIT (34) (`super::orbit`).
    Orbit(super::orbit::OrbitRequest),
    /// MAV_CMD_DO_SET_ACTUATOR (187): actuator set values (`super::actuators`).
    SetActuator(super::actuators::SetActuator),
}

impl VehicleCommand {
    /// Arm, then take off to MIS_TAKEOFF_ALT at the current heading: what a ground station's
    /// "take off" button sends, in that order.
    pub const ARM_AND_TAKE_OFF: [VehicleCommand; 2] = [
        VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        },
        VehicleCommand::Takeoff {
            alt_m: None,
            yaw_ned_rad: None,
        },
    ];
}

/// The result of a command, mapped 1:1 onto MAV_RESULT by the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    /// MAV_RESULT_ACCEPTED (0).
    Accepted,
    /// MAV_RESULT_TEMPORARILY_REJECTED (1).
    TemporarilyRejected,
    /// MAV_RESULT_DENIED (2).
    Denied,
    /// MAV_RESULT_UNSUPPORTED (3).
    Unsupported,
    /// MAV_RESULT_FAILED (4).
    Failed,
}

impl CommandResult {
    /// The MAV_RESULT value.
    pub fn mav_result(self) -> u8 {
        match self {
            CommandResult::Accepted => 0,
            CommandResult::TemporarilyRejected => 1,
            CommandResult::Denied => 2,
            CommandResult::Unsupported => 3,
            CommandResult::Failed => 4,
        }
    }
}

/// What the autopilot answers: a result and, when not accepted, why (sent as STATUSTEXT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandOutcome {
    /// The result.
    pub result: CommandResult,
    /// Why, for a STATUSTEXT (static: no allocation).
    pub reason: Option<&'static str>,
}

impl CommandOutcome {
    /// ACCEPTED.
    pub const ACCEPTED: CommandOutcome = CommandOutcome {
        result: CommandResult::Accepted,
        reason: None,
    };

    /// UNSUPPORTED without a message.
    pub const UNSUPPORTED: CommandOutcome = CommandOutcome {
        result: CommandResult::Unsupported,
        reason: None,
    };

    /// DENIED with a reason.
    pub fn denied(reason: &'static str) -> Self {
        CommandOutcome {
            result: CommandResult::Denied,
            reason: Some(reason),
        }
    }

    /// TEMPORARILY_REJECTED with a reason.
    pub fn rejected(reason: &'static str) -> Self {
        CommandOutcome {
            result: CommandResult::TemporarilyRejected,
            reason: Some(reason),
        }
    }

    /// UNSUPPORTED with a reason.
    pub fn unsupported(reason: &'static str) -> Self {
        CommandOutcome {
            result: CommandResult::Unsupported,
            reason: Some(reason),
        }
    }
}
