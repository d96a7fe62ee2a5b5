//! The nonlinear disturbance observer, Eq. 30-32:
//! `z' = -L B_d z - L (f(x, u) + B_d L x)`, `d_hat = z + L x`, with `L = L_d pinv(B_d)`.
//!
//! `B_d` (Eq. 16) has exactly one non-zero entry per column, in distinct rows, so `pinv(B_d)`
//! picks for each disturbance `d_j` the one state `y_j` it drives, scaled by `beta_j`
//! (`y_j' = f_y,j + d_j / beta_j`). The observer is therefore nine decoupled first-order
//! filters, `d_hat_j' = l_j (d_j - d_hat_j)` (Eq. 33, 37), computed without forming the 9x14
//! matrices (the unit test checks the equivalence with the matrix form).
//!
//! Disturbance order (Eq. 18): `d1 = (d_x, d_y, d_z)` [N], `d2 = (d_phi, d_theta)` [rad/s],
//! `d3 = (d_p, d_q)` [N m], `d4 = d_psi` [rad/s], `d5 = d_r` [N m].

use crate::plant::{PlantParams, PlantState};

/// Number of lumped disturbances (Eq. 18).
pub const N_DIST: usize = 9;

/// Names of the nine disturbances, in order (used in CSV headers and telemetry).
pub const DIST_NAMES: [&str; N_DIST] = ["x", "y", "z", "phi", "theta", "p", "q", "psi", "r"];

/// Expand the five paper gains `l_d1..l_d5` to the nine channels.
pub fn channel_gains(l_d: &[f64; 5]) -> [f64; N_DIST] {
    [
        l_d[0], l_d[0], l_d[0], l_d[1], l_d[1], l_d[2], l_d[2], l_d[3], l_d[4],
    ]
}

/// The measured states `y_j` each disturbance drives: `(x2, phi, theta, p, q, psi, r)`.
#[inline]
pub fn measured(x: &PlantState) -> [f64; N_DIST] {
    [
        x.vel_mps.x,
        x.vel_mps.y,
        x.vel_mps.z,
        x.euler_rad.x,
        x.euler_rad.y,
        x.rates_radps.x,
        x.rates_radps.y,
        x.euler_rad.z,
        x.rates_radps.z,
    ]
}

/// `beta_j`: the reciprocal of `B_d`'s non-zero entry in column `j` (`m`, 1, `I_x`, ...).
pub fn betas(p: &PlantParams) -> [f64; N_DIST] {
    let m = p.mass_kg;
    [m, m, m, 1.0, 1.0, p.ix_kgm2, p.iy_kgm2, 1.0, p.iz_kgm2]
}

/// The observer's internal state `z` and its gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observer {
    z: [f64; N_DIST],
    l: [f64; N_DIST],
    beta: [f64; N_DIST],
}

impl Observer {
    /// An observer with paper gains `l_d = (l_d1, ..., l_d5)` for plant `p`.
    pub fn new(p: &PlantParams, l_d: &[f64; 5]) -> Self {
        Observer {
            z: [0.0; N_DIST],
            l: channel_gains(l_d),
            beta: betas(p),
        }
    }

    /// Restart at `x` with `d_hat = 0`: `z(0) = -L x(0)` (after Eq. 35).
    pub fn reset(&mut self, x: &PlantState) {
        let y = measured(x);
        for j in 0..N_DIST {
            self.z[j] = -self.l[j] * self.beta[j] * y[j];
        }
    }

    /// `d_hat = z + L x` at state `x`.
    #[inline]
    pub fn estimate(&self, x: &PlantState) -> [f64; N_DIST] {
        let y = measured(x);
        let mut d = [0.0; N_DIST];
        for j in 0..N_DIST {
            d[j] = self.z[j] + self.l[j] * self.beta[j] * y[j];
        }
        d
    }

    /// The internal state `z` (for linearising a closed loop that includes the observer).
    pub fn z_mut(&mut self) -> &mut [f64; N_DIST] {
        &mut self.z
    }

    /// Advance `z` by `dt_s` (forward Euler) given the model's `f_y = f(x, u)` at the measured
    /// states: `z' = -l z - l beta (f_y + l y)`.
    #[inline]
    pub fn step(&mut self, x: &PlantState, f_y: &[f64; N_DIST], dt_s: f64) {
        let y = measured(x);
        for j in 0..N_DIST {
            let (l, b) = (self.l[j], self.beta[j]);
            let z_dot = -l * self.z[j] - l * b * (f_y[j] + l * y[j]);
            self.z[j] += z_dot * dt_s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, SMatrix};

    /// `B_d` of Eq. 16 (14 states x 9 disturbances), state order `x1, x2, x3, x4, x5, x6`.
    fn b_d(p: &PlantParams) -> SMatrix<f64, 14, 9> {
        let mut b = SMatrix::<f64, 14, 9>::zeros();
        for i in 0..3 {
            b[(3 + i, i)] = 1.0 / p.mass_kg;
        }
        b[(6, 3)] = 1.0; // phi
        b[(7, 4)] = 1.0; // theta
        b[(9, 5)] = 1.0 / p.ix_kgm2; // p
        b[(10, 6)] = 1.0 / p.iy_kgm2; // q
        b[(12, 7)] = 1.0; // psi
        b[(13, 8)] = 1.0 / p.iz_kgm2; // r
        b
    }

    #[test]
    fn decoupled_form_equals_l_d_times_pinv_b_d() {
        let p = PlantParams::default();
        let l_d = [1.0, 2.0, 10.0, 3.0, 7.0];
        let bd = b_d(&p);
        let pinv = DMatrix::from_column_slice(14, 9, bd.as_slice())
            .pseudo_inverse(1e-15)
            .expect("svd");
        let l =
            DMatrix::from_diagonal(&nalgebra::DVector::from_row_slice(&channel_gains(&l_d))) * pinv;
        // L B_d = L_d (Eq. 32-33).
        let lbd = &l * DMatrix::from_column_slice(14, 9, bd.as_slice());
        let gains = channel_gains(&l_d);
        for i in 0..9 {
            for j in 0..9 {
                let want = if i == j { gains[i] } else { 0.0 };
                assert!((lbd[(i, j)] - want).abs() < 1e-9, "({i},{j})");
            }
        }
        // Row j of L is l_j beta_j at the state y_j drives.
        let beta = betas(&p);
        let rows = [3, 4, 5, 6, 7, 9, 10, 12, 13];
        for j in 0..9 {
            for c in 0..14 {
                let want = if c == rows[j] {
                    gains[j] * beta[j]
                } else {
                    0.0
                };
                assert!(
                    (l[(j, c)] - want).abs() < 1e-9 * want.abs().max(1.0),
                    "L({j},{c}) = {} want {want}",
                    l[(j, c)]
                );
            }
        }
    }

    /// Eq. 33: with a constant disturbance the estimation error decays as exp(-l_d t).
    #[test]
    fn error_on_a_constant_disturbance_decays_at_l_d() {
        let p = PlantParams::default();
        let l_d = [1.0, 1.0, 10.0, 1.0, 10.0];
        let mut obs = Observer::new(&p, &l_d);
        // A point mass / rigid body driven only by constant disturbances (all model terms zero):
        // y' = d / beta, so f_y = 0.
        let d = [0.7, -1.3, 2.0, 0.01, -0.02, 0.003, -0.004, 0.05, 0.002];
        let beta = betas(&p);
        let mut x = PlantState::default();
        obs.reset(&x);
        let dt = 1e-3;
        let gains = channel_gains(&l_d);
        for k in 1..=3000 {
            obs.step(&x, &[0.0; N_DIST], dt);
            x.vel_mps +=
                nalgebra::Vector3::new(d[0] / beta[0], d[1] / beta[1], d[2] / beta[2]) * dt;
            x.euler_rad.x += d[3] * dt;
            x.euler_rad.y += d[4] * dt;
            x.rates_radps.x += d[5] / beta[5] * dt;
            x.rates_radps.y += d[6] / beta[6] * dt;
            x.euler_rad.z += d[7] * dt;
            x.rates_radps.z += d[8] / beta[8] * dt;
            let t = k as f64 * dt;
            let est = obs.estimate(&x);
            for j in 0..N_DIST {
                let expected = d[j] * (-gains[j] * t).exp();
                let err = d[j] - est[j];
                // Within 1 % of the initial error at every instant.
                assert!(
                    (err - expected).abs() <= 0.01 * d[j].abs(),
                    "channel {j} t {t}: {err} vs {expected}"
                );
            }
        }
    }
}
