//! Offboard setpoints: resolving a SET_POSITION_TARGET_* setpoint into the paper frame at
//! receipt, refusing the out-of-range ones (with a STATUSTEXT at most once a second), the
//! stream's freshness (COM_OF_LOSS_T), the rule that takes off from a setpoint, and applying a
//! setpoint to the reference generator.
//!
//! SET_ATTITUDE_TARGET setpoints (attitude + thrust, body rates + thrust) are resolved here too
//! ([`resolve_attitude`]) and flown on the attitude law; the latest setpoint of either kind is
//! the one in force, and either keeps the stream fresh.
//!
//! The stream outlives Offboard mode: PX4 (and MAVSDK's `start()`) want setpoints flowing
//! before the switch, and a refused stream is answered in any mode. Pure: time, the measured
//! vehicle and home are passed in.

use nalgebra::Vector3;

use nalgebra::{Quaternion, UnitQuaternion};

use super::command::{
    AltitudeRef, AttitudeSetpoint, MAX_HEIGHT_ABOVE_HOME_M, MAX_RANGE_M, OffboardFrame,
    OffboardSetpoint,
};
use super::commander::VehicleView;
use super::manual::THRUST_FULL_SCALE_HOVERS;
use crate::control::AttitudeTarget;
use crate::control::reference::ReferenceGenerator;
use crate::frames::{self, Geodetic};

/// Offboard takes off from the ground only for a position setpoint at least this high (m).
pub const OFFBOARD_TAKEOFF_MIN_M: f64 = 0.5;
/// ... or for a velocity setpoint climbing faster than this (m/s).
pub const OFFBOARD_TAKEOFF_MIN_CLIMB_MPS: f64 = 0.1;
/// A setpoint stream that keeps being refused gets one STATUSTEXT per this long (µs).
pub const OFFBOARD_REFUSAL_TEXT_US: u64 = 1_000_000;

/// A setpoint resolved to the paper frame (NWU about home) at receipt. NaN components mean
/// "keep the current one" (the reference generator does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardTarget {
    /// When it arrived (µs).
    pub received_us: u64,
    /// Position (m, NWU).
    pub pos_m: Option<Vector3<f64>>,
    /// Velocity (m/s, NWU), used when no position is given.
    pub vel_mps: Option<Vector3<f64>>,
    /// Heading (rad, paper frame).
    pub yaw_rad: Option<f64>,
    /// Yaw rate (rad/s, paper frame), used when no heading is given.
    pub yaw_rate_radps: Option<f64>,
    /// A body-frame (MAV_FRAME_BODY_NED) velocity as sent (m/s, forward-right-down): re-resolved
    /// with the heading every tick ([`body_to_nwu`]).
    pub body_vel_frd_mps: Option<Vector3<f64>>,
}

/// A forward-right-down velocity at paper heading `yaw_rad`, in the paper frame (NWU).
pub fn body_to_nwu(body_frd: Vector3<f64>, yaw_rad: f64) -> Vector3<f64> {
    let (s, c) = frames::yaw_paper_to_ned(yaw_rad).sin_cos();
    frames::ned_to_nwu(Vector3::new(
        c * body_frd.x - s * body_frd.y,
        s * body_frd.x + c * body_frd.y,
        body_frd.z,
    ))
}

impl OffboardTarget {
    /// Whether this setpoint lifts a vehicle off the ground: a position at least
    /// [`OFFBOARD_TAKEOFF_MIN_M`] high, or (without a position) a climbing velocity.
    pub fn wants_takeoff(&self) -> bool {
        match (self.pos_m, self.vel_mps) {
            (Some(p), _) => p.z.is_finite() && p.z > OFFBOARD_TAKEOFF_MIN_M,
            (None, Some(v)) => v.z > OFFBOARD_TAKEOFF_MIN_CLIMB_MPS,
            (None, None) => false,
        }
    }

    /// Set the reference generator's target: the position (never below the ground) or else
    /// the velocity; the heading or else the yaw rate.
    pub fn apply(&self, refgen: &mut ReferenceGenerator) {
        if let Some(p) = self.pos_m {
            refgen.set_position_target(Vector3::new(
                p.x,
                p.y,
                if p.z.is_finite() { p.z.max(0.0) } else { p.z },
            ));
        } else if let Some(v) = self.vel_mps {
            refgen.set_velocity_target(v);
        }
        if let Some(y) = self.yaw_rad {
            refgen.set_yaw_target(y);
        } else if let Some(r) = self.yaw_rate_radps {
            refgen.set_yaw_rate(r);
        }
    }
}

/// Resolve `sp` against the vehicle `v` (for the offset and body frames) and `home` (for the
/// global frames), stamped `now_us`. A position over [`MAX_HEIGHT_ABOVE_HOME_M`] or farther
/// than [`MAX_RANGE_M`] from home is refused with the reason.
pub fn resolve(
    sp: &OffboardSetpoint,
    v: &VehicleView,
    home: &Geodetic,
    now_us: u64,
) -> Result<OffboardTarget, &'static str> {
    let heading_ned = frames::yaw_paper_to_ned(v.yaw_rad);
    let (s, c) = heading_ned.sin_cos();
    let rotate = |b: Vector3<f64>| Vector3::new(c * b.x - s * b.y, s * b.x + c * b.y, b.z);
    let cur_ned = frames::nwu_to_ned(v.pos_m);
    let pos_ned = sp.position.map(|p| match sp.frame {
        OffboardFrame::LocalNed => p,
        OffboardFrame::LocalOffsetNed => cur_ned + p,
        OffboardFrame::BodyNed => cur_ned + rotate(p),
        OffboardFrame::Global(alt_ref) => {
            let cur = frames::ned_to_geodetic(home, cur_ned);
            let alt = if p.z.is_finite() {
                match alt_ref {
                    AltitudeRef::Amsl => p.z,
                    AltitudeRef::Home => home.alt_amsl_m + p.z,
                }
            } else {
                cur.alt_amsl_m
            };
            let g = Geodetic {
                lat_deg: if p.x.is_finite() { p.x } else { cur.lat_deg },
                lon_deg: if p.y.is_finite() { p.y } else { cur.lon_deg },
                alt_amsl_m: alt,
            };
            frames::geodetic_to_ned(home, &g)
        }
    });
    let vel_ned = sp.velocity_ned_mps.map(|vv| match sp.frame {
        OffboardFrame::BodyNed => rotate(vv),
        _ => vv,
    });
    let target = OffboardTarget {
        received_us: now_us,
        // NaN components stay NaN: the generator keeps the current component.
        pos_m: pos_ned.map(frames::ned_to_nwu),
        vel_mps: vel_ned.map(frames::ned_to_nwu),
        yaw_rad: sp
            .yaw_ned_rad
            .filter(|y| y.is_finite())
            .map(frames::yaw_ned_to_paper),
        yaw_rate_radps: sp.yaw_rate_ned_radps.filter(|y| y.is_finite()).map(|r| -r),
        body_vel_frd_mps: match sp.frame {
            OffboardFrame::BodyNed if sp.position.is_none() => sp.velocity_ned_mps,
            _ => None,
        },
    };
    // NaN components (keep the current one) compare false and pass.
    if let Some(p) = target.pos_m {
        if p.z > MAX_HEIGHT_ABOVE_HOME_M {
            return Err("Offboard setpoint refused: over 500 m above home");
        }
        if p.x.hypot(p.y) > MAX_RANGE_M {
            return Err("Offboard setpoint refused: over 100 km from home");
        }
    }
    Ok(target)
}

/// An attitude-level setpoint (SET_ATTITUDE_TARGET) resolved to the paper frame at receipt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffboardAttitude {
    /// When it arrived (µs).
    pub received_us: u64,
    /// What the attitude law flies (FLU / NWU, thrust in N).
    pub target: AttitudeTarget,
    /// Its thrust is above the hover thrust: it lifts the vehicle off the ground.
    pub lifts: bool,
}

/// Resolve a SET_ATTITUDE_TARGET as PX4 does: with an attitude, the quaternion (FRD in NED
/// becomes FLU in NWU: `(w, x, y, z) -> (w, x, -y, -z)`) with the yaw rate as feed-forward
/// when given (PX4 takes only the yaw rate with an attitude); without one, the body rates, which
/// need at least the roll and pitch rates; the thrust `0..1` scaled by
/// [`THRUST_FULL_SCALE_HOVERS`] times the hover thrust (ignored: the last thrust is held).
pub fn resolve_attitude(
    sp: &AttitudeSetpoint,
    v: &VehicleView,
    now_us: u64,
) -> Result<OffboardAttitude, &'static str> {
    let [p, q, r] = sp.body_rates_frd_radps.map(|x| x.filter(|x| x.is_finite()));
    let target = match sp.q_ned {
        Some([w, x, y, z]) => {
            let quat = Quaternion::new(w, x, -y, -z);
            let n = quat.norm();
            if !(n.is_finite() && n > 1e-6) {
                return Err("Offboard attitude refused: the quaternion is zero or not finite");
            }
            AttitudeTarget {
                attitude: Some(UnitQuaternion::from_quaternion(quat)),
                body_rates_radps: [None, None, r.map(|r| -r)],
                thrust_n: None,
            }
        }
        None => {
            if p.is_none() || q.is_none() {
                return Err("Offboard attitude refused: no attitude and no roll and pitch rates");
            }
            AttitudeTarget {
                attitude: None,
                body_rates_radps: [p, q.map(|q| -q), r.map(|r| -r)],
                thrust_n: None,
            }
        }
    };
    let thrust_n = match sp.thrust {
        Some(t) if t.is_finite() => {
            Some(t.clamp(0.0, 1.0) * THRUST_FULL_SCALE_HOVERS * v.hover_thrust_n)
        }
        Some(_) => return Err("Offboard attitude refused: the thrust is not finite"),
        None => None,
    };
    Ok(OffboardAttitude {
        received_us: now_us,
        target: AttitudeTarget { thrust_n, ..target },
        lifts: thrust_n.is_some_and(|t| t > v.hover_thrust_n),
    })
}

/// A refused setpoint: why, and whether to say so now (at most once per
/// [`OFFBOARD_REFUSAL_TEXT_US`]: setpoints stream at 10-50 Hz).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refusal {
    /// The reason (the command's answer and the STATUSTEXT).
    pub reason: &'static str,
    /// Send the STATUSTEXT.
    pub announce: bool,
}

/// The offboard setpoint stream: the last accepted setpoint and the refusal text throttle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffboardStream {
    last: Option<OffboardTarget>,
    attitude: Option<OffboardAttitude>,
    /// The latest accepted setpoint is an attitude-level one.
    attitude_latest: bool,
    refusal_quiet_until_us: u64,
}

impl OffboardStream {
    /// No setpoint yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take a setpoint ([`resolve`]); a refused one does not count as a fresh setpoint.
    pub fn receive(
        &mut self,
        sp: &OffboardSetpoint,
        v: &VehicleView,
        home: &Geodetic,
        now_us: u64,
    ) -> Result<OffboardTarget, Refusal> {
        match resolve(sp, v, home, now_us) {
            Ok(t) => {
                self.last = Some(t);
                self.attitude_latest = false;
                Ok(t)
            }
            Err(reason) => Err(self.refusal(reason, now_us)),
        }
    }

    fn refusal(&mut self, reason: &'static str, now_us: u64) -> Refusal {
        let announce = now_us >= self.refusal_quiet_until_us;
        if announce {
            self.refusal_quiet_until_us = now_us + OFFBOARD_REFUSAL_TEXT_US;
        }
        Refusal { reason, announce }
    }

    /// Take an attitude-level setpoint ([`resolve_attitude`]).
    pub fn receive_attitude(
        &mut self,
        sp: &AttitudeSetpoint,
        v: &VehicleView,
        now_us: u64,
    ) -> Result<OffboardAttitude, Refusal> {
        match resolve_attitude(sp, v, now_us) {
            Ok(a) => {
                // A held thrust keeps the previous setpoint's (or, without one, hover).
                let mut a = a;
                if a.target.thrust_n.is_none() {
                    a.target.thrust_n = Some(
                        self.attitude
                            .and_then(|p| p.target.thrust_n)
                            .unwrap_or(v.hover_thrust_n),
                    );
                    a.lifts = self.attitude.is_some_and(|p| p.lifts);
                }
                self.attitude = Some(a);
                self.attitude_latest = true;
                Ok(a)
            }
            Err(reason) => Err(self.refusal(reason, now_us)),
        }
    }

    /// The last accepted position / velocity setpoint, while it is the one in force (no attitude
    /// setpoint came after it).
    pub fn last(&self) -> Option<OffboardTarget> {
        self.last.filter(|_| !self.attitude_latest)
    }

    /// The attitude-level setpoint in force, if the latest setpoint is one.
    pub fn attitude_target(&self) -> Option<AttitudeTarget> {
        self.attitude
            .filter(|_| self.attitude_latest)
            .map(|a| a.target)
    }

    /// A setpoint of either kind arrived within `timeout_s` (COM_OF_LOSS_T) of `now_us`.
    pub fn fresh(&self, now_us: u64, timeout_s: f64) -> bool {
        let timeout_us = (timeout_s * 1e6) as u64;
        let latest = if self.attitude_latest {
            self.attitude.map(|a| a.received_us)
        } else {
            self.last.map(|o| o.received_us)
        };
        latest.is_some_and(|t| now_us.saturating_sub(t) <= timeout_us)
    }

    /// The setpoint in force lifts the vehicle off ([`OffboardTarget::wants_takeoff`], or an
    /// attitude setpoint's thrust above hover).
    pub fn wants_takeoff(&self) -> bool {
        if self.attitude_latest {
            self.attitude.is_some_and(|a| a.lifts)
        } else {
            self.last.is_some_and(|o| o.wants_takeoff())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn sp(frame: OffboardFrame) -> OffboardSetpoint {
        OffboardSetpoint {
            frame,
            position: None,
            velocity_ned_mps: None,
            yaw_ned_rad: None,
            yaw_rate_ned_radps: None,
        }
    }

    fn view_at(pos_m: Vector3<f64>, yaw_rad: f64) -> VehicleView {
        VehicleView {
            pos_m,
            yaw_rad,
            ..VehicleView::default()
        }
    }

    #[test]
    fn local_offset_and_body_frames_resolve_to_nwu_about_home() {
        let home = Geodetic::default();
        // At NWU (10, 0, 5) heading east: paper yaw -pi/2 (NED yaw +pi/2).
        let v = view_at(Vector3::new(10.0, 0.0, 5.0), -FRAC_PI_2);
        let local = OffboardSetpoint {
            position: Some(Vector3::new(1.0, 2.0, -3.0)),
            yaw_ned_rad: Some(FRAC_PI_2),
            ..sp(OffboardFrame::LocalNed)
        };
        let t = resolve(&local, &v, &home, 7).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.received_us, 7);
        assert!((t.pos_m.unwrap_or_default() - Vector3::new(1.0, -2.0, 3.0)).norm() < 1e-12);
        assert!((t.yaw_rad.unwrap_or_default() + FRAC_PI_2).abs() < 1e-12);
        let offset = OffboardSetpoint {
            frame: OffboardFrame::LocalOffsetNed,
            ..local
        };
        let t = resolve(&offset, &v, &home, 0).unwrap_or_else(|e| panic!("{e}"));
        assert!((t.pos_m.unwrap_or_default() - Vector3::new(11.0, -2.0, 8.0)).norm() < 1e-9);
        // Body frame: 1 m forward while heading east is 1 m east (NWU y = -1); velocity likewise.
        let body = OffboardSetpoint {
            position: None,
            velocity_ned_mps: Some(Vector3::new(2.0, 0.0, 0.5)),
            yaw_rate_ned_radps: Some(0.3),
            ..sp(OffboardFrame::BodyNed)
        };
        let t = resolve(&body, &v, &home, 0).unwrap_or_else(|e| panic!("{e}"));
        assert!((t.vel_mps.unwrap_or_default() - Vector3::new(0.0, -2.0, -0.5)).norm() < 1e-9);
        assert_eq!(
            t.yaw_rate_radps,
            Some(-0.3),
            "NED yaw rate is the paper's negated"
        );
    }

    #[test]
    fn global_setpoints_keep_nan_coordinates_at_the_current_position() {
        let home = Geodetic::default();
        let v = view_at(Vector3::new(20.0, 10.0, 4.0), 0.0);
        let north = frames::ned_to_geodetic(&home, Vector3::new(50.0, 0.0, 0.0));
        let g = OffboardSetpoint {
            position: Some(Vector3::new(north.lat_deg, f64::NAN, 6.0)),
            ..sp(OffboardFrame::Global(AltitudeRef::Home))
        };
        let t = resolve(&g, &v, &home, 0).unwrap_or_else(|e| panic!("{e}"));
        let p = t.pos_m.unwrap_or_default();
        assert!((p - Vector3::new(50.0, 10.0, 6.0)).norm() < 0.01, "{p:?}");
    }

    #[test]
    fn out_of_range_setpoints_are_refused_and_said_once_a_second() {
        let home = Geodetic::default();
        let v = VehicleView::default();
        let high = OffboardSetpoint {
            position: Some(Vector3::new(0.0, 0.0, -(MAX_HEIGHT_ABOVE_HOME_M + 1.0))),
            ..sp(OffboardFrame::LocalNed)
        };
        let mut s = OffboardStream::new();
        let mut said = 0;
        for k in 0..40u64 {
            // 20 Hz for 2 s.
            match s.receive(&high, &v, &home, k * 50_000) {
                Err(r) => {
                    assert_eq!(r.reason, "Offboard setpoint refused: over 500 m above home");
                    said += usize::from(r.announce);
                }
                Ok(t) => panic!("accepted {t:?}"),
            }
        }
        assert_eq!(said, 2);
        assert_eq!(s.last(), None, "a refused setpoint is no stream");
        assert!(!s.fresh(2_000_000, 1.0));
        let far = OffboardSetpoint {
            position: Some(Vector3::new(MAX_RANGE_M, 1.0, -5.0)),
            ..high
        };
        let r = s.receive(&far, &v, &home, 5_000_000);
        assert_eq!(
            r.map_err(|r| r.reason),
            Err("Offboard setpoint refused: over 100 km from home")
        );
    }

    #[test]
    fn freshness_follows_the_loss_timeout() {
        let home = Geodetic::default();
        let v = VehicleView::default();
        let mut s = OffboardStream::new();
        let hold = OffboardSetpoint {
            position: Some(Vector3::new(0.0, 0.0, -3.0)),
            ..sp(OffboardFrame::LocalNed)
        };
        assert!(s.receive(&hold, &v, &home, 1_000_000).is_ok());
        assert!(s.fresh(1_000_000, 1.0));
        assert!(s.fresh(2_000_000, 1.0));
        assert!(!s.fresh(2_000_001, 1.0));
        assert!(s.fresh(2_400_000, 1.5));
    }

    fn att(q: Option<[f64; 4]>, rates: [Option<f64>; 3], thrust: Option<f64>) -> AttitudeSetpoint {
        AttitudeSetpoint {
            q_ned: q,
            body_rates_frd_radps: rates,
            thrust,
        }
    }

    fn hover_view() -> VehicleView {
        VehicleView {
            hover_thrust_n: 10.0,
            ..VehicleView::default()
        }
    }

    #[test]
    fn attitude_setpoints_resolve_to_flu_nwu_and_newtons() {
        let v = hover_view();
        // MAVSDK set_attitude(roll 10, pitch -20, yaw 30 deg, thrust 0.8): type_mask 7.
        let (r, p, y) = (10f64.to_radians(), -20f64.to_radians(), 30f64.to_radians());
        let q = frames::quaternion_from_euler_ned(r, p, y);
        let a = resolve_attitude(&att(Some(q), [None; 3], Some(0.8)), &v, 5)
            .unwrap_or_else(|e| panic!("{e}"));
        let (phi, theta, psi) = a
            .target
            .attitude
            .map(|q| q.euler_angles())
            .unwrap_or_default();
        let want = frames::euler_ned_to_paper(Vector3::new(r, p, y));
        assert!((Vector3::new(phi, theta, psi) - want).norm() < 1e-9);
        assert_eq!(a.target.thrust_n, Some(16.0));
        assert!(a.lifts && a.received_us == 5);
        assert_eq!(a.target.body_rates_radps, [None; 3]);
        // With the yaw rate not ignored, it is the feed-forward (FLU: negated); roll and pitch
        // rates are not taken with an attitude (PX4).
        let a = resolve_attitude(
            &att(Some(q), [Some(1.0), Some(1.0), Some(0.5)], Some(0.4)),
            &v,
            0,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.target.body_rates_radps, [None, None, Some(-0.5)]);
        assert!(!a.lifts);
        // set_attitude_rate: type_mask 128, FRD rates to FLU.
        let a = resolve_attitude(
            &att(None, [Some(0.1), Some(0.2), Some(0.3)], Some(0.5)),
            &v,
            0,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!(a.target.attitude.is_none());
        assert_eq!(
            a.target.body_rates_radps,
            [Some(0.1), Some(-0.2), Some(-0.3)]
        );
        // Thrust clamps to 0..1; a zero quaternion, no rates, a NaN thrust are refused.
        let a = resolve_attitude(
            &att(Some([1.0, 0.0, 0.0, 0.0]), [None; 3], Some(1.5)),
            &v,
            0,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.target.thrust_n, Some(20.0));
        assert!(resolve_attitude(&att(Some([0.0; 4]), [None; 3], Some(0.5)), &v, 0).is_err());
        assert!(resolve_attitude(&att(None, [Some(0.1), None, None], Some(0.5)), &v, 0).is_err());
        assert!(
            resolve_attitude(
                &att(Some([1.0, 0.0, 0.0, 0.0]), [None; 3], Some(f64::NAN)),
                &v,
                0
            )
            .is_err()
        );
    }

    #[test]
    fn the_latest_setpoint_kind_is_in_force_and_either_keeps_the_stream_fresh() {
        let home = Geodetic::default();
        let v = hover_view();
        let mut s = OffboardStream::new();
        let level = att(Some([1.0, 0.0, 0.0, 0.0]), [None; 3], Some(0.0));
        assert!(s.receive_attitude(&level, &v, 1_000_000).is_ok());
        assert!(s.fresh(2_000_000, 1.0) && !s.fresh(2_000_001, 1.0));
        assert!(s.attitude_target().is_some() && s.last().is_none());
        assert!(!s.wants_takeoff(), "thrust 0 stays on the ground");
        let climb = att(Some([1.0, 0.0, 0.0, 0.0]), [None; 3], Some(0.8));
        assert!(s.receive_attitude(&climb, &v, 1_100_000).is_ok());
        assert!(s.wants_takeoff());
        // THROTTLE_IGNORE holds the last thrust.
        let held = att(Some([1.0, 0.0, 0.0, 0.0]), [None; 3], None);
        let a = s
            .receive_attitude(&held, &v, 1_200_000)
            .unwrap_or_else(|r| panic!("{r:?}"));
        assert_eq!(a.target.thrust_n, Some(16.0));
        // A position setpoint after it is in force from then on.
        let hold = OffboardSetpoint {
            position: Some(Vector3::new(0.0, 0.0, -3.0)),
            ..sp(OffboardFrame::LocalNed)
        };
        assert!(s.receive(&hold, &v, &home, 1_300_000).is_ok());
        assert!(s.attitude_target().is_none() && s.last().is_some());
        assert!(s.fresh(2_300_000, 1.0));
        // A refused attitude setpoint changes nothing.
        let bad = att(None, [None; 3], Some(0.5));
        assert!(s.receive_attitude(&bad, &v, 1_400_000).is_err());
        assert!(s.last().is_some() && !s.fresh(2_300_001, 1.0));
    }

    #[test]
    fn a_setpoint_takes_off_when_it_is_high_enough_or_climbs() {
        let t = |pos: Option<[f64; 3]>, vel: Option<[f64; 3]>| OffboardTarget {
            received_us: 0,
            pos_m: pos.map(Vector3::from),
            vel_mps: vel.map(Vector3::from),
            yaw_rad: None,
            yaw_rate_radps: None,
            body_vel_frd_mps: None,
        };
        assert!(t(Some([0.0, 0.0, 3.0]), None).wants_takeoff());
        assert!(!t(Some([0.0, 0.0, 0.4]), None).wants_takeoff(), "too low");
        assert!(
            !t(Some([5.0, 0.0, f64::NAN]), None).wants_takeoff(),
            "keeps height"
        );
        assert!(t(None, Some([0.0, 0.0, 0.5])).wants_takeoff());
        assert!(
            !t(None, Some([1.0, 0.0, -0.5])).wants_takeoff(),
            "descending"
        );
        // A position wins over the velocity, as when applying it.
        assert!(!t(Some([0.0, 0.0, 0.2]), Some([0.0, 0.0, 1.0])).wants_takeoff());
        assert!(!t(None, None).wants_takeoff());
        assert!(!OffboardStream::new().wants_takeoff());
    }

    #[test]
    fn a_body_velocity_is_kept_in_the_body_frame_and_resolved_with_any_heading() {
        let body = OffboardSetpoint {
            velocity_ned_mps: Some(Vector3::new(2.0, 0.0, 0.5)),
            ..sp(OffboardFrame::BodyNed)
        };
        let v = view_at(Vector3::zeros(), -FRAC_PI_2);
        let t = resolve(&body, &v, &Geodetic::default(), 0).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.body_vel_frd_mps, Some(Vector3::new(2.0, 0.0, 0.5)));
        // Heading east (paper -pi/2): forward is NWU -y; heading north: NWU +x.
        let east = body_to_nwu(Vector3::new(2.0, 0.0, 0.5), -FRAC_PI_2);
        assert!((east - t.vel_mps.unwrap_or_default()).norm() < 1e-9);
        let north = body_to_nwu(Vector3::new(2.0, 1.0, 0.5), 0.0);
        assert!(
            (north - Vector3::new(2.0, -1.0, -0.5)).norm() < 1e-9,
            "{north:?}"
        );
    }
}
