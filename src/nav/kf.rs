//! One axis of the translational filter: a Kalman filter on position, velocity, an
//! acceleration bias and the bias of a secondary position sensor (the barometer on the down
//! axis), driven by the measured acceleration, corrected by position and velocity measurements
//! (docs/nav.md, "Position, velocity, height").

use nalgebra::{Matrix4, RowVector4, Vector4};

/// State `[p, v, b, c]`: position (m), velocity (m/s), acceleration bias (m/s^2) and the bias
/// `c` (m) of a position sensor that reads `p + c` (the barometer's offset on the down axis;
/// zero with zero variance on an axis without one, where it never changes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisKf {
    /// The state.
    pub x: Vector4<f64>,
    /// Its covariance.
    pub p: Matrix4<f64>,
}

/// Process noise densities of one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisNoise {
    /// Acceleration white noise (m/s^2 / sqrt(Hz)): what drives v.
    pub accel: f64,
    /// Bias random walk (m/s^3 / sqrt(Hz)).
    pub bias: f64,
    /// Random walk of the secondary sensor's bias `c` (m / sqrt(Hz)); 0 freezes it.
    pub sensor_bias: f64,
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
    /// At `p0` at rest, with standard deviations `sigma` for `[p, v, b]` (no secondary sensor
    /// yet: `c` = 0, known).
    pub fn new(p0: f64, sigma: [f64; 3]) -> Self {
        AxisKf {
            x: Vector4::new(p0, 0.0, 0.0, 0.0),
            p: Matrix4::from_diagonal(
                &Vector4::new(sigma[0], sigma[1], sigma[2], 0.0).map(|s| s * s),
            ),
        }
    }

    /// Propagate over `dt` with measured acceleration `a` (m/s^2):
    /// `p += v dt + (a - b) dt^2 / 2`, `v += (a - b) dt`, `b` and `c` constant;
    /// `P = F P F^T + Q`.
    pub fn predict(&mut self, a: f64, dt: f64, noise: AxisNoise) {
        let acc = a - self.x.z;
        self.x.x += self.x.y * dt + 0.5 * acc * dt * dt;
        self.x.y += acc * dt;
        #[rustfmt::skip]
        let f = Matrix4::new(
            1.0, dt, -0.5 * dt * dt, 0.0,
            0.0, 1.0, -dt, 0.0,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        let qa = noise.accel * noise.accel * dt;
        let qb = noise.bias * noise.bias * dt;
        let qc = noise.sensor_bias * noise.sensor_bias * dt;
        let q = Matrix4::from_diagonal(&Vector4::new(0.25 * qa * dt * dt, qa, qb, qc));
        self.p = f * self.p * f.transpose() + q;
    }

    /// Fuse a measurement `z` of state component `k` (0 position, 1 velocity) with variance `r`,
    /// refusing it when the innovation is beyond `gate` standard deviations.
    pub fn fuse(&mut self, k: usize, z: f64, r: f64, gate: f64) -> Fused {
        let mut h = RowVector4::zeros();
        h[k] = 1.0;
        self.fuse_row(h, z, r, gate)
    }

    /// Fuse a reading `z = p + c` of the secondary position sensor (variance `r`).
    pub fn fuse_biased(&mut self, z: f64, r: f64, gate: f64) -> Fused {
        self.fuse_row(RowVector4::new(1.0, 0.0, 0.0, 1.0), z, r, gate)
    }

    /// Start the secondary sensor's bias from its reading `z` (variance `r`): `c = z - p`, with
    /// the covariance that follows (`c`'s error is the reading's noise minus `p`'s error), so
    /// the first reading moves nothing and the later ones are weighed right.
    pub fn init_sensor_bias(&mut self, z: f64, r: f64) {
        self.x.w = z - self.x.x;
        for j in 0..3 {
            let c = -self.p[(0, j)];
            self.p[(3, j)] = c;
            self.p[(j, 3)] = c;
        }
        self.p[(3, 3)] = self.p[(0, 0)] + r;
    }

    /// Take the secondary sensor's bias as known from now (its sensor becomes the reference):
    /// its variance and correlations are dropped, so no reading moves it.
    pub fn freeze_sensor_bias(&mut self) {
        for j in 0..4 {
            self.p[(3, j)] = 0.0;
            self.p[(j, 3)] = 0.0;
        }
    }

    /// Fuse `z = h x` (variance `r`), refused beyond `gate` standard deviations.
    pub fn fuse_row(&mut self, h: RowVector4<f64>, z: f64, r: f64, gate: f64) -> Fused {
        let innovation = z - (h * self.x)[0];
        let s = (h * self.p * h.transpose())[0] + r;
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
        self.p = (Matrix4::identity() - gain * h) * self.p;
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
        for j in 0..4 {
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
        sensor_bias: 0.0,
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
    fn a_biased_sensor_is_learned_against_an_absolute_one_and_then_carries_the_position() {
        // At rest at 2 m; the absolute sensor (noisy, 1 m^2) and the biased one (reads p + 40,
        // 0.01 m^2) both from the start. A noiseless stand-in: the readings are exact, the
        // weights are what is tested.
        let mut kf = AxisKf::new(0.0, [1.0, 0.1, 0.01]);
        kf.init_sensor_bias(42.0, 0.01);
        assert_eq!(kf.x.x, 0.0, "the first reading moves nothing");
        assert!((kf.x.w - 42.0).abs() < 1e-12);
        let noise = AxisNoise {
            sensor_bias: 0.001,
            ..NOISE
        };
        for k in 0..60_000 {
            kf.predict(0.0, 0.001, noise);
            if k % 125 == 0 {
                kf.fuse(0, 2.0, 1.0, 5.0);
            }
            if k % 50 == 0 {
                assert!(kf.fuse_biased(42.0, 0.01, 5.0).accepted);
            }
        }
        assert!((kf.x.x - 2.0).abs() < 0.02, "{}", kf.x.x);
        assert!((kf.x.w - 40.0).abs() < 0.02, "bias {}", kf.x.w);
        // The absolute sensor gone, the biased one alone holds the position through a climb.
        let frozen = AxisNoise {
            sensor_bias: 0.0,
            ..NOISE
        };
        for k in 0..10_000 {
            kf.predict(0.0, 0.001, frozen);
            if k % 50 == 0 {
                kf.fuse_biased(40.0 + 2.0 + k as f64 * 1e-4, 0.01, 5.0);
            }
        }
        assert!((kf.x.x - 3.0).abs() < 0.05, "{}", kf.x.x);
        assert!((kf.x.w - 40.0).abs() < 0.03, "the bias stays {}", kf.x.w);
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
