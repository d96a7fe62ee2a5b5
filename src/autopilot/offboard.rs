//! Offboard setpoints: resolving a SET_POSITION_TARGET_* setpoint into the paper frame at
//! receipt, refusing the out-of-range ones (with a STATUSTEXT at most once a second), the
//! stream's freshness (COM_OF_LOSS_T), the rule that takes off from a setpoint, and applying a
//! setpoint to the reference generator.
//!
//! The stream outlives Offboard mode: PX4 (and MAVSDK's `start()`) want setpoints flowing
//! before the switch, and a refused stream is answered in any mode. Pure: time, the measured
//! vehicle and home are passed in.

use nalgebra::Vector3;

use super::command::{
    AltitudeRef, MAX_HEIGHT_ABOVE_HOME_M, MAX_RANGE_M, OffboardFrame, OffboardSetpoint,
};
use super::commander::VehicleView;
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
                Ok(t)
            }
            Err(reason) => {
                let announce = now_us >= self.refusal_quiet_until_us;
                if announce {
                    self.refusal_quiet_until_us = now_us + OFFBOARD_REFUSAL_TEXT_US;
                }
                Err(Refusal { reason, announce })
            }
        }
    }

    /// The last accepted setpoint.
    pub fn last(&self) -> Option<OffboardTarget> {
        self.last
    }

    /// A setpoint arrived within `timeout_s` (COM_OF_LOSS_T) of `now_us`.
    pub fn fresh(&self, now_us: u64, timeout_s: f64) -> bool {
        let timeout_us = (timeout_s * 1e6) as u64;
        self.last
            .is_some_and(|o| now_us.saturating_sub(o.received_us) <= timeout_us)
    }

    /// The last setpoint lifts the vehicle off ([`OffboardTarget::wants_takeoff`]).
    pub fn wants_takeoff(&self) -> bool {
        self.last.is_some_and(|o| o.wants_takeoff())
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
