//! One axis of the translational filter: a 3-state Kalman filter on position, velocity and an
//! acceleration bias, driven by the measured acceleration, corrected by position and velocity
//! measurements (docs/nav.md, "Position, velocity, height").

use nalgebra::{Matrix3, RowVector3, Vector3};

/// State `[p, v, b]`: position (m), velocity (m/s), acceleration bias (m/s^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisKf {
    /// The state.
    pub x: Vector3<f64>,
    /// Its covariance.
    pub p: Matrix3<f64>,
}

/// Process noise densities of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisNoise {
    /// Acceleration white noise (m/s^2 / sqrt(Hz)): what drives v.
    pub accel: f64,
    /// Bias random walk (m/s^3 / sqrt(Hz)).
    pub bias: f64,
}

/// Outcome of one measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fused {
    /// Innovation (measurement minus prediction).
    pub innovation: f64,
    /// Innovation test ratio: innovation^2 / (gate^2 S); above 1 the measurement was refused.
    pub test_ratio: f64,
    /// The measurement was used.
    pub accepted: bool,
}

impl AxisKf {
    /// At `p0` at rest, with standard deviations `sigma` for `[p, v, b]`.
    pub fn new(p0: f64, sigma: [f64; 3]) -> Self {
        AxisKf {
            x: Vector3::new(p0, 0.0, 0.0),
            p: Matrix3::from_diagonal(&Vector3::from(sigma).map(|s| s * s)),
        }
    }

    /// Propagate over `dt` with measured acceleration `a` (m/s^2):
    /// `p += v dt + (a - b) dt^2 / 2`, `v += (a - b) dt`, `b` constant;
    /// `P = F P F^T + Q`.
    pub fn predict(&mut self, a: f64, dt: f64, noise: AxisNoise) {
        let acc = a - self.x.z;
        self.x.x += self.x.y * dt + 0.5 * acc * dt * dt;
        self.x.y += acc * dt;
        #[rustfmt::skip]
        let f = Matrix3::new(
            1.0, dt, -0.5 * dt * dt,
            0.0, 1.0, -dt,
            0.0, 0.0, 1.0,
        );
        let qa = noise.accel * noise.accel * dt;
        let qb = noise.bias * noise.bias * dt;
        let q = Matrix3::from_diagonal(&Vector3::new(0.25 * qa * dt * dt, qa, qb));
        self.p = f * self.p * f.transpose() + q;
    }

    /// Fuse a measurement `z` of state component `k` (0 position, 1 velocity) with variance `r`,
    /// refusing it when the innovation is beyond `gate` standard deviations.
    pub fn fuse(&mut self, k: usize, z: f64, r: f64, gate: f64) -> Fused {
        let mut h = RowVector3::zeros();
        h[k] = 1.0;
        let innovation = z - self.x[k];
        let s = self.p[(k, k)] + r;
        let test_ratio = innovation * innovation / (gate * gate * s);
        if test_ratio > 1.0 || test_ratio.is_nan() {
            return Fused {
                innovation,
                test_ratio,
                accepted: false,
            };
        }
        let gain = self.p * h.transpose() / s;
        self.x += gain * innovation;
        self.p = (Matrix3::identity() - gain * h) * self.p;
        // Keep P symmetric against rounding.
        self.p = 0.5 * (self.p + self.p.transpose());
        Fused {
            innovation,
            test_ratio,
            accepted: true,
        }
    }

    /// Set component `k` to `value` (a reset), with variance `r`, uncorrelated.
    pub fn reset(&mut self, k: usize, value: f64, r: f64) {
        self.x[k] = value;
        for j in 0..3 {
            self.p[(k, j)] = 0.0;
            self.p[(j, k)] = 0.0;
        }
        self.p[(k, k)] = r;
    }

    /// Standard deviation of component `k`.
    pub fn std(&self, k: usize) -> f64 {
        self.p[(k, k)].max(0.0).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOISE: AxisNoise = AxisNoise {
        accel: 0.3,
        bias: 0.01,
    };

    #[test]
    fn prediction_integrates_the_acceleration() {
        let mut kf = AxisKf::new(0.0, [0.1, 0.1, 0.1]);
        for _ in 0..1000 {
            kf.predict(2.0, 0.001, NOISE);
        }
        assert!((kf.x.y - 2.0).abs() < 1e-9);
        assert!((kf.x.x - 1.0).abs() < 1e-6);
        assert!(kf.std(0) > 0.1, "uncertainty grows without measurements");
    }

    #[test]
    fn position_fixes_pull_the_state_and_learn_the_bias() {
        // The accelerometer reads 0.2 m/s^2 too much; the vehicle stands still at 5 m.
        let mut kf = AxisKf::new(0.0, [10.0, 1.0, 0.5]);
        for k in 0..60_000 {
            kf.predict(0.2, 0.001, NOISE);
            if k % 125 == 0 {
                kf.fuse(0, 5.0, 0.25, 5.0);
                kf.fuse(1, 0.0, 0.01, 5.0);
            }
        }
        assert!((kf.x.x - 5.0).abs() < 0.05, "{}", kf.x.x);
        assert!((kf.x.z - 0.2).abs() < 0.02, "bias {}", kf.x.z);
    }

    #[test]
    fn an_outlier_is_refused_and_a_reset_takes() {
        let mut kf = AxisKf::new(0.0, [0.5, 0.1, 0.1]);
        let f = kf.fuse(0, 1000.0, 0.25, 5.0);
        assert!(!f.accepted && f.test_ratio > 1.0);
        assert_eq!(kf.x.x, 0.0);
        kf.reset(0, 1000.0, 0.25);
        assert_eq!(kf.x.x, 1000.0);
        assert_eq!(kf.p[(0, 1)], 0.0);
        let f = kf.fuse(0, f64::NAN, 0.25, 5.0);
        assert!(!f.accepted, "NaN is refused");
        assert_eq!(kf.x.x, 1000.0);
    }
}
