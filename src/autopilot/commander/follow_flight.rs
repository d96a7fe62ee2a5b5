//! The commander's side of follow-me (AUTO.FOLLOW_TARGET): FOLLOW_TARGET reports into the
//! target estimator, the mode's entry, and each step's follow setpoint flown through the
//! reference generator. The logic is in [`crate::autopilot::follow`]; this file converts frames
//! (NED about home there, the paper's NWU here) and applies it.

use nalgebra::Vector3;

use super::{Autopilot, VehicleView};
use crate::autopilot::command::{CommandOutcome, FollowTargetReport};
use crate::autopilot::follow::{
    EMERGENCY_ASCENT_MPS, FollowConfig, FollowInput, FollowMe, FollowSetpoint, FollowSticks,
    TargetReport,
};
use crate::autopilot::manual::{ManualConfig, expo_deadzone};
use crate::autopilot::mode::FlightMode;
use crate::autopilot::params::{Param, ParamTable};
use crate::control::reference::{BRAKE_FRAC, ReferenceLimits, max_speed_from_distance};
use crate::frames::{self, Geodetic};

/// The follow position's error to velocity (1/s): the reference generator is asked for the
/// setpoint's own velocity plus this times the distance to it (PX4's MPC_XY_P is 0.95), at most
/// the speed from which the generator can still brake to it ([`braking_speed`]).
pub const FOLLOW_POS_GAIN_PER_S: f64 = 1.0;

/// The velocity (m/s, NWU) that closes `error` (m): [`FOLLOW_POS_GAIN_PER_S`] times it, at most
/// the largest speed from which the reference can stop within it under its acceleration and jerk
/// limits (the generator's own braking curve): a plain proportional law would ask for more
/// deceleration near the setpoint than the jerk limit lets the reference build up, and overshoot.
fn braking_speed(error: Vector3<f64>, limits: &ReferenceLimits) -> Vector3<f64> {
    let d = error.norm();
    if d.is_nan() || d <= 1e-9 {
        return Vector3::zeros();
    }
    let a = limits
        .acc_xy_mps2
        .min(limits.acc_up_mps2)
        .min(limits.acc_down_mps2);
    let v = max_speed_from_distance(d, BRAKE_FRAC * a, BRAKE_FRAC * limits.jerk_mps3, 0.0);
    error * (FOLLOW_POS_GAIN_PER_S.min(v / d))
}

/// The FLW_TGT_* parameters.
pub(super) fn follow_config(params: &ParamTable) -> FollowConfig {
    FollowConfig {
        height_m: params.f(Param::FlwTgtHt),
        distance_m: params.f(Param::FlwTgtDst),
        angle_deg: params.f(Param::FlwTgtFa),
        responsiveness: params.f(Param::FlwTgtRs),
        alt_mode: params.i(Param::FlwTgtAltM),
        max_vel_mps: params.f(Param::FlwTgtMaxVel),
    }
}

/// A report's position, if it has one: latitude and longitude in range, a finite altitude (PX4
/// counts a position with a NaN altitude as none; MAVSDK sends an unset latitude as INT32_MIN).
fn report_position(home: &Geodetic, r: &FollowTargetReport) -> Option<Vector3<f64>> {
    let ok = r.lat_deg.is_finite()
        && r.lat_deg.abs() <= 90.0
        && r.lon_deg.is_finite()
        && r.lon_deg.abs() <= 180.0
        && r.alt_amsl_m.is_finite();
    ok.then(|| {
        frames::geodetic_to_ned(
            home,
            &Geodetic {
                lat_deg: r.lat_deg,
                lon_deg: r.lon_deg,
                alt_amsl_m: r.alt_amsl_m,
            },
        )
    })
}

impl Autopilot {
    /// FOLLOW_TARGET. Only the mode's estimator uses it (as on PX4, where the estimator runs
    /// with the flight task), so a report outside AUTO.FOLLOW_TARGET changes nothing.
    pub(super) fn follow_target_report(&mut self, r: FollowTargetReport) -> CommandOutcome {
        if self.mode() == FlightMode::FollowTarget {
            let vel = Vector3::from(r.vel_ned_mps);
            let report = TargetReport {
                time_us: self.now_us(),
                pos_ned_m: report_position(&self.home, &r),
                vel_ned_mps: vel.iter().all(|c| c.is_finite()).then_some(vel),
            };
            self.follow.report(&report);
        }
        CommandOutcome::ACCEPTED
    }

    /// Entering AUTO.FOLLOW_TARGET: a fresh follow state (no target yet: the vehicle holds).
    pub(super) fn reset_follow(&mut self, params: &ParamTable) {
        self.follow = FollowMe::new(&follow_config(params));
    }

    /// The follow-me state (for telemetry and tests).
    pub fn follow_state(&self) -> &FollowMe {
        &self.follow
    }

    /// One airborne step in AUTO.FOLLOW_TARGET: the follow setpoint as a velocity target of the
    /// reference generator (the setpoint's velocity plus [`braking_speed`] towards it from the
    /// generator's carrot), the heading towards the target.
    pub(super) fn step_follow(&mut self, view: &VehicleView, params: &ParamTable, dt_s: f64) {
        let cfg = follow_config(params);
        let sticks = self.manual.present().then(|| {
            let m = ManualConfig::from_params(params);
            let s = self.manual.sticks();
            FollowSticks {
                pitch: expo_deadzone(s.pitch, m.xy_expo, m.hold_dz),
                roll: expo_deadzone(s.roll, m.xy_expo, m.hold_dz),
                throttle: expo_deadzone(s.throttle_centred(), m.z_expo, m.hold_dz),
            }
        });
        let input = FollowInput {
            now_us: view.time_us,
            dt_s,
            pos_ned_m: frames::nwu_to_ned(view.pos_m),
            height_above_ground_m: view.pos_m.z,
            sticks,
        };
        let out = self.follow.step(&input, &cfg);
        let (c, _) = self.refgen.carrot();
        let l = self.refgen.limits();
        let v = match out.setpoint {
            FollowSetpoint::Hold => Vector3::zeros(),
            FollowSetpoint::Vertical { z_ned_m } => {
                braking_speed(Vector3::new(0.0, 0.0, -z_ned_m - c.z), &l)
            }
            FollowSetpoint::Track {
                pos_ned_m,
                vel_ned_mps,
            } => {
                frames::ned_to_nwu(vel_ned_mps)
                    + braking_speed(frames::ned_to_nwu(pos_ned_m) - c, &l)
            }
            FollowSetpoint::EmergencyAscent => Vector3::new(0.0, 0.0, EMERGENCY_ASCENT_MPS),
        };
        self.refgen.set_velocity_target(v);
        if let Some(y) = out.yaw_ned_rad {
            self.refgen.set_yaw_target(frames::yaw_ned_to_paper(y));
        }
    }
}
