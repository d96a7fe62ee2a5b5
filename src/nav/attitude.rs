//! The attitude half of the estimator: a complementary filter on the unit quaternion
//! (Mahony's explicit complementary filter, docs/nav.md "Attitude and heading"). The gyroscope
//! propagates; the accelerometer (against gravity plus the vehicle's own acceleration) corrects
//! roll and pitch; the magnetometer corrects the heading only; an integral term learns the gyro
//! bias.

use nalgebra::{UnitQuaternion, Vector3};

/// Correction gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeGains {
    /// Tilt correction from the accelerometer (rad/s per unit error).
    pub kp_accel: f64,
    /// Heading correction from the magnetometer (rad/s per rad).
    pub kp_mag: f64,
    /// Gyro bias learning (rad/s^2 per unit error).
    pub ki: f64,
}

impl Default for AttitudeGains {
    fn default() -> Self {
        AttitudeGains {
            kp_accel: 0.3,
            kp_mag: 0.3,
            ki: 0.02,
        }
    }
}

/// Largest gyro bias the filter learns (rad/s per axis).
const MAX_BIAS_RADPS: f64 = 0.5;
/// The accelerometer corrects the tilt only when the specific force is within this fraction of
/// the expected one (a crash, a free fall or garbage is not gravity).
const ACCEL_TRUST_BAND: f64 = 0.3;

/// Attitude state: body FRD to NED, and the gyro bias (rad/s, FRD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeFilter {
    /// Body FRD -> NED.
    pub q: UnitQuaternion<f64>,
    /// Gyro bias (rad/s, FRD).
    pub gyro_bias: Vector3<f64>,
    gains: AttitudeGains,
}

/// Roll and pitch (rad) from a specific force at rest (FRD): `f = R^T (0, 0, -g)`.
pub fn tilt_from_accel(f: Vector3<f64>) -> (f64, f64) {
    let roll = (-f.y).atan2(-f.z);
    let pitch = f.x.atan2((f.y * f.y + f.z * f.z).sqrt());
    (roll, pitch)
}

/// Wrap to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

impl AttitudeFilter {
    /// Aligned from one accelerometer sample (roll, pitch) and a heading (rad).
    pub fn aligned(accel_frd: Vector3<f64>, yaw_rad: f64, gains: AttitudeGains) -> Self {
        let (roll, pitch) = tilt_from_accel(accel_frd);
        AttitudeFilter {
            q: UnitQuaternion::from_euler_angles(roll, pitch, yaw_rad),
            gyro_bias: Vector3::zeros(),
            gains,
        }
    }

    /// Roll, pitch, yaw (rad, ZYX, yaw wrapped).
    pub fn euler(&self) -> Vector3<f64> {
        let (r, p, y) = self.q.euler_angles();
        Vector3::new(r, p, y)
    }

    /// Heading (rad) of a body-frame magnetic field with the current tilt, in NED.
    pub fn mag_heading(&self, mag_frd: Vector3<f64>) -> f64 {
        let m = self.q * mag_frd;
        m.y.atan2(m.x)
    }

    /// One step of `dt` (s):
    /// `q <- q exp((w - b + kp e) dt)`, `b <- b - ki e dt`, with the correction
    /// `e = kp_a (f_meas x f_pred) + kp_m R^T (0, 0, yaw_err)`, where `f_pred = R^T (a - g)` is
    /// the specific force the vehicle's acceleration `a` (NED) and gravity predict. `accel` or
    /// `mag_yaw_err` absent: no correction from that sensor.
    pub fn step(
        &mut self,
        gyro_frd: Vector3<f64>,
        accel: Option<(Vector3<f64>, Vector3<f64>)>,
        mag_yaw_err: Option<f64>,
        gravity: f64,
        dt: f64,
    ) {
        let mut e = Vector3::zeros();
        let mut e_i = Vector3::zeros();
        if let Some((f_meas, a_ned)) = accel {
            let f_pred_ned = a_ned - Vector3::new(0.0, 0.0, gravity);
            let n_meas = f_meas.norm();
            let n_pred = f_pred_ned.norm();
            if n_meas.is_finite()
                && n_pred > 1e-3
                && (n_meas - n_pred).abs() <= ACCEL_TRUST_BAND * n_pred
            {
                let f_pred = self.q.inverse() * f_pred_ned;
                let c = (f_meas / n_meas).cross(&(f_pred / n_pred));
                e += self.gains.kp_accel * c;
                e_i += c;
            }
        }
        if let Some(yaw_err) = mag_yaw_err.filter(|y| y.is_finite()) {
            let c = self.q.inverse() * Vector3::new(0.0, 0.0, wrap_pi(yaw_err));
            e += self.gains.kp_mag * c;
            e_i += c;
        }
        self.gyro_bias -= self.gains.ki * e_i * dt;
        self.gyro_bias = self
            .gyro_bias
            .map(|b| b.clamp(-MAX_BIAS_RADPS, MAX_BIAS_RADPS));
        let w = gyro_frd - self.gyro_bias + e;
        if w.iter().all(|c| c.is_finite()) {
            self.q *= UnitQuaternion::from_scaled_axis(w * dt);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.81;

    fn gravity_in_body(q: &UnitQuaternion<f64>) -> Vector3<f64> {
        q.inverse() * Vector3::new(0.0, 0.0, -G)
    }

    #[test]
    fn alignment_reads_tilt_from_gravity() {
        let truth = UnitQuaternion::from_euler_angles(0.2, -0.1, 1.0);
        let f = gravity_in_body(&truth);
        let (r, p) = tilt_from_accel(f);
        assert!((r - 0.2).abs() < 1e-12 && (p + 0.1).abs() < 1e-12);
        let a = AttitudeFilter::aligned(f, 1.0, AttitudeGains::default());
        assert!(a.q.angle_to(&truth) < 1e-9);
    }

    #[test]
    fn the_accelerometer_levels_a_wrong_tilt_and_the_bias_is_learned() {
        // Truly level, at rest; the filter starts 0.1 rad rolled and the gyro has a bias.
        let mut a = AttitudeFilter {
            q: UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0),
            gyro_bias: Vector3::zeros(),
            gains: AttitudeGains::default(),
        };
        let bias = Vector3::new(0.01, -0.02, 0.0);
        let f = Vector3::new(0.0, 0.0, -G);
        for _ in 0..60_000 {
            a.step(bias, Some((f, Vector3::zeros())), Some(0.0), G, 0.001);
        }
        let e = a.euler();
        assert!(e.x.abs() < 1e-3 && e.y.abs() < 1e-3, "{e:?}");
        assert!((a.gyro_bias - bias).norm() < 1e-3, "{:?}", a.gyro_bias);
    }

    #[test]
    fn the_magnetometer_turns_the_heading_and_only_the_heading() {
        let mut a = AttitudeFilter::aligned(Vector3::new(0.0, 0.0, -G), 0.0, Default::default());
        let f = Vector3::new(0.0, 0.0, -G);
        // The magnetometer says the heading is 0.5 rad more than estimated, for 60 s (the bias
        // integrator makes the slow mode of the loop a 10 s one).
        for _ in 0..60_000 {
            let yaw = a.euler().z;
            a.step(
                Vector3::zeros(),
                Some((f, Vector3::zeros())),
                Some(0.5 - yaw),
                G,
                0.001,
            );
        }
        let e = a.euler();
        assert!((e.z - 0.5).abs() < 1e-2, "{e:?}");
        assert!(e.x.abs() < 1e-6 && e.y.abs() < 1e-6);
    }

    #[test]
    fn acceleration_is_not_mistaken_for_tilt() {
        // Pitched forward 0.3 rad, accelerating north at g tan(0.3) at constant height.
        let truth = UnitQuaternion::from_euler_angles(0.0, -0.3, 0.0);
        let a_ned = Vector3::new(G * 0.3f64.tan(), 0.0, 0.0);
        let f = truth.inverse() * (a_ned - Vector3::new(0.0, 0.0, G));
        let mut a = AttitudeFilter::aligned(Vector3::new(0.0, 0.0, -G), 0.0, Default::default());
        a.q = truth;
        for _ in 0..10_000 {
            a.step(Vector3::zeros(), Some((f, a_ned)), Some(0.0), G, 0.001);
        }
        assert!(a.q.angle_to(&truth) < 1e-3);
        // Without the acceleration, the filter would level (the quasi-static assumption).
        for _ in 0..20_000 {
            a.step(
                Vector3::zeros(),
                Some((f, Vector3::zeros())),
                Some(0.0),
                G,
                0.001,
            );
        }
        assert!(a.q.angle_to(&truth) > 0.1);
    }

    #[test]
    fn garbage_is_ignored() {
        let mut a = AttitudeFilter::aligned(Vector3::new(0.0, 0.0, -G), 0.0, Default::default());
        let q0 = a.q;
        a.step(
            Vector3::zeros(),
            Some((Vector3::new(150.0, -90.0, 3.0), Vector3::zeros())),
            Some(f64::NAN),
            G,
            0.001,
        );
        assert!(a.q.angle_to(&q0) < 1e-12);
        assert!(
            wrap_pi(3.5) < 0.0
                && (wrap_pi(-std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12
        );
    }
}
