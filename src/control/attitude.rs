//! Attitude-level setpoints: what an attitude law tracks, in the forms MAVLink's
//! SET_ATTITUDE_TARGET can express (its `type_mask` says which fields are active).
//!
//! | SET_ATTITUDE_TARGET `type_mask` | [`AttitudeTarget`] |
//! |---|---|
//! | attitude + thrust (rates ignored, bits 0-2 set: MAVSDK `set_attitude`) | `attitude: Some`, every rate `None`, `thrust_n: Some` |
//! | attitude + yaw-rate feed-forward (bits 0-1 set, bit 2 clear) | `attitude: Some`, `body_rates_radps[2]: Some` |
//! | body rates + thrust (ATTITUDE_IGNORE, bit 7: MAVSDK `set_attitude_rate`) | `attitude: None`, rates `Some` |
//! | a rate ignored while the attitude is too | that axis holds rate 0 |
//! | THROTTLE_IGNORE (bit 6) | `thrust_n: None`: the thrust last commanded is held |
//!
//! Paper frame: the quaternion rotates FLU body axes into the NWU inertial frame (ZYX Euler
//! `(phi, theta, psi)` as Eq. 1), body rates are `(p, q, r)` FLU, the thrust is `U1` in newtons.
//! MAVLink's NED/FRD quaternion and its normalised thrust are converted by the caller.

use nalgebra::{UnitQuaternion, Vector3};

use crate::plant::EulerTrig;

/// An attitude-level setpoint; `None` marks a field as inactive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeTarget {
    /// Desired attitude (FLU body to NWU), or `None` when only rates are commanded.
    pub attitude: Option<UnitQuaternion<f64>>,
    /// Desired body rates `(p, q, r)` (rad/s, FLU). With an attitude, an active rate is a
    /// feed-forward of that attitude; without one, the rate to track (an inactive one is 0).
    pub body_rates_radps: [Option<f64>; 3],
    /// Collective thrust `U1` (N), or `None` to hold the thrust last commanded.
    pub thrust_n: Option<f64>,
}

/// What one rotational axis tracks this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisTarget {
    /// An Euler angle (rad), its rate (rad/s) and acceleration (rad/s^2) as feed-forward.
    Angle {
        angle_rad: f64,
        rate_radps: f64,
        acc_radps2: f64,
    },
    /// A body rate (rad/s) and its derivative (rad/s^2).
    Rate { rate_radps: f64, acc_radps2: f64 },
}

impl AttitudeTarget {
    /// Attitude and thrust, no rate feed-forward (MAVSDK `set_attitude`).
    pub fn attitude(attitude: UnitQuaternion<f64>, thrust_n: f64) -> Self {
        AttitudeTarget {
            attitude: Some(attitude),
            body_rates_radps: [None; 3],
            thrust_n: Some(thrust_n),
        }
    }

    /// Attitude from ZYX Euler angles `(phi, theta, psi)` (rad, Eq. 1), and thrust.
    pub fn euler(phi_rad: f64, theta_rad: f64, psi_rad: f64, thrust_n: f64) -> Self {
        Self::attitude(
            UnitQuaternion::from_euler_angles(phi_rad, theta_rad, psi_rad),
            thrust_n,
        )
    }

    /// Body rates `(p, q, r)` (rad/s, FLU) and thrust (MAVSDK `set_attitude_rate`).
    pub fn body_rates(rates_radps: Vector3<f64>, thrust_n: f64) -> Self {
        AttitudeTarget {
            attitude: None,
            body_rates_radps: [
                Some(rates_radps.x),
                Some(rates_radps.y),
                Some(rates_radps.z),
            ],
            thrust_n: Some(thrust_n),
        }
    }

    /// What each axis `(roll, pitch, yaw)` tracks. With an attitude, the active body rates are
    /// its feed-forward, turned into Euler rates by Eq. 2 at the desired attitude; without
    /// one, each axis tracks its body rate (0 when inactive).
    pub fn axes(&self) -> [AxisTarget; 3] {
        let rate = |i: usize| {
            self.body_rates_radps[i]
                .filter(|v| v.is_finite())
                .unwrap_or(0.0)
        };
        let rates = Vector3::new(rate(0), rate(1), rate(2));
        match self.attitude {
            Some(q) => {
                let (phi, theta, psi) = q.euler_angles();
                let euler = Vector3::new(phi, theta, psi);
                let euler_rates = EulerTrig::new(&euler).euler_rates(&rates);
                std::array::from_fn(|i| AxisTarget::Angle {
                    angle_rad: euler[i],
                    rate_radps: euler_rates[i],
                    acc_radps2: 0.0,
                })
            }
            None => std::array::from_fn(|i| AxisTarget::Rate {
                rate_radps: rates[i],
                acc_radps2: 0.0,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn angle(a: AxisTarget) -> (f64, f64) {
        match a {
            AxisTarget::Angle {
                angle_rad,
                rate_radps,
                ..
            } => (angle_rad, rate_radps),
            AxisTarget::Rate { .. } => panic!("expected an angle target, got {a:?}"),
        }
    }

    #[test]
    fn an_attitude_target_is_three_angles_in_the_paper_s_zyx_order() {
        let t = AttitudeTarget::euler(0.2, -0.3, 2.5, 15.0);
        let [r, p, y] = t.axes();
        assert!((angle(r).0 - 0.2).abs() < 1e-12);
        assert!((angle(p).0 + 0.3).abs() < 1e-12);
        assert!((angle(y).0 - 2.5).abs() < 1e-12);
        // The quaternion is the rotation of Eq. 1.
        let q = t.attitude.unwrap_or_else(UnitQuaternion::identity);
        let eq1 = EulerTrig::new(&Vector3::new(0.2, -0.3, 2.5)).rotation();
        assert!((q.to_rotation_matrix().matrix() - eq1).norm() < 1e-12);
        assert!([r, p, y].iter().all(|a| angle(*a).1 == 0.0));
    }

    #[test]
    fn a_yaw_rate_with_an_attitude_is_its_feed_forward_through_eq2() {
        let mut t = AttitudeTarget::euler(0.3, 0.0, 0.0, 15.0);
        t.body_rates_radps[2] = Some(1.0);
        let [r, p, y] = t.axes();
        // Eq. 2 at phi = 0.3, theta = 0: psi' = cos(phi) r, theta' = -sin(phi) r, phi' = 0.
        assert!(angle(r).1.abs() < 1e-12);
        assert!((angle(p).1 + 0.3f64.sin()).abs() < 1e-12);
        assert!((angle(y).1 - 0.3f64.cos()).abs() < 1e-12);
    }

    #[test]
    fn without_an_attitude_each_axis_tracks_its_rate_and_an_inactive_or_nan_one_is_zero() {
        let mut t = AttitudeTarget::body_rates(Vector3::new(0.5, -0.25, 1.0), 12.0);
        t.body_rates_radps[1] = None;
        t.body_rates_radps[2] = Some(f64::NAN);
        let want = [0.5, 0.0, 0.0];
        for (a, w) in t.axes().into_iter().zip(want) {
            assert_eq!(
                a,
                AxisTarget::Rate {
                    rate_radps: w,
                    acc_radps2: 0.0
                }
            );
        }
    }
}
