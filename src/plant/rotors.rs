//! The rotor model: mixer, per-rotor effectiveness, optional speed limits and first-order lag.
//!
//! Plus layout (docs/design.md 1): rotor 1 front (+x), 2 right, 3 rear, 4 left. With `s_i = w_i^2`:
//! `U1 = b (s1+s2+s3+s4)`, `U2 = b l (s4 - s2)`, `U3 = b l (s3 - s1)`, `U4 = d (s2 + s4 - s1 - s3)`,
//! i.e. `U = M s`. A rotor with effectiveness `lambda_i` produces `lambda_i b s_i`, so with limits
//! and lag off the actual input is `U_bar = M diag(lambda) M^-1 U` (Eq. 26; Eq. 27 for rotor 1).

use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use super::PlantParams;

/// Optional actuator realism. Both parts are off in the paper scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RotorConfig {
    /// Maximum rotor speed (rad/s); `s_i` is clamped to `[0, w_max^2]`. `None`: unlimited (and
    /// negative `s_i` allowed, as in the paper's linear model).
    pub max_speed_radps: Option<f64>,
    /// First-order lag time constant of each rotor's speed (s). `None`: instantaneous.
    pub lag_tau_s: Option<f64>,
}

impl RotorConfig {
    /// The live vehicle's defaults: thrust-to-weight about 2 for the paper's 2 kg quadrotor
    /// (4 b w_max^2 = 2 m g gives w_max = 620 rad/s) and a 20 ms motor time constant.
    pub fn live_defaults() -> Self {
        RotorConfig {
            max_speed_radps: Some(620.0),
            lag_tau_s: Some(0.02),
        }
    }

    /// Check the values; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(w) = self.max_speed_radps
            && !(w.is_finite() && w > 0.0)
        {
            return Err(format!(
                "rotors.max_speed_radps must be a finite positive number, got {w}"
            ));
        }
        if let Some(t) = self.lag_tau_s
            && !(t.is_finite() && t > 0.0)
        {
            return Err(format!(
                "rotors.lag_tau_s must be a finite positive number, got {t}"
            ));
        }
        Ok(())
    }
}

/// The mixer matrix `M` with `U = M s` (docs/design.md 1).
pub fn mixer(p: &PlantParams) -> Matrix4<f64> {
    let (b, l, d) = (p.thrust_coeff_ns2, p.arm_length_m, p.drag_coeff_nms2);
    Matrix4::new(
        b,
        b,
        b,
        b, //
        0.0,
        -b * l,
        0.0,
        b * l, //
        -b * l,
        0.0,
        b * l,
        0.0, //
        -d,
        d,
        -d,
        d,
    )
}

/// `s = M^-1 U` in closed form: the squared rotor speeds that produce `U`.
#[inline]
pub fn speeds_squared(p: &PlantParams, u: &[f64; 4]) -> [f64; 4] {
    let (b, l, d) = (p.thrust_coeff_ns2, p.arm_length_m, p.drag_coeff_nms2);
    let t = u[0] / (4.0 * b);
    let roll = u[1] / (2.0 * b * l);
    let pitch = u[2] / (2.0 * b * l);
    let yaw = u[3] / (4.0 * d);
    [
        t - pitch - yaw,
        t - roll + yaw,
        t + pitch - yaw,
        t + roll + yaw,
    ]
}

/// `U = M diag(lambda) s` in closed form.
#[inline]
pub fn inputs_from_speeds(p: &PlantParams, s: &[f64; 4], lambda: &[f64; 4]) -> [f64; 4] {
    let (b, l, d) = (p.thrust_coeff_ns2, p.arm_length_m, p.drag_coeff_nms2);
    let f = [
        lambda[0] * s[0],
        lambda[1] * s[1],
        lambda[2] * s[2],
        lambda[3] * s[3],
    ];
    [
        b * (f[0] + f[1] + f[2] + f[3]),
        b * l * (f[3] - f[1]),
        b * l * (f[2] - f[0]),
        d * (f[1] + f[3] - f[0] - f[2]),
    ]
}

/// `Lambda = M diag(lambda) M^-1` (Eq. 26), the map from commanded to actual inputs.
pub fn rotor_effectiveness(p: &PlantParams, lambda: &[f64; 4]) -> Matrix4<f64> {
    let m = mixer(p);
    let m_inv = m.try_inverse().unwrap_or_else(Matrix4::zeros);
    m * Matrix4::from_diagonal(&Vector4::from_column_slice(lambda)) * m_inv
}

/// Rotor state: effectiveness and, with lag on, the actual squared speeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotors {
    config: RotorConfig,
    /// Effectiveness `lambda_i` of rotors 1..4 (0 = failed, 1 = healthy).
    effectiveness: [f64; 4],
    /// Actual squared speeds `s_i` (rad^2/s^2), the lag filter's state.
    s_actual: [f64; 4],
}

impl Rotors {
    /// Healthy rotors at rest.
    pub fn new(config: RotorConfig) -> Self {
        Rotors {
            config,
            effectiveness: [1.0; 4],
            s_actual: [0.0; 4],
        }
    }

    /// Effectiveness of rotors 1..4.
    pub fn effectiveness(&self) -> [f64; 4] {
        self.effectiveness
    }

    /// Set rotor `index` (0-based) to effectiveness `lambda`, clamped to `[0, 1]`.
    pub fn set_effectiveness(&mut self, index: usize, lambda: f64) {
        if let Some(e) = self.effectiveness.get_mut(index) {
            *e = if lambda.is_finite() {
                lambda.clamp(0.0, 1.0)
            } else {
                1.0
            };
        }
    }

    /// Start the lag filter at the speeds that produce `u` (so a scenario starts in trim).
    pub fn settle_at(&mut self, p: &PlantParams, u: &[f64; 4]) {
        self.s_actual = self.commanded_speeds(p, u);
    }

    /// The speed limit (rad/s), `None` when unlimited.
    pub fn max_speed_radps(&self) -> Option<f64> {
        self.config.max_speed_radps
    }

    /// Actual squared rotor speeds (rad^2/s^2), the last step's.
    pub fn speeds_squared(&self) -> [f64; 4] {
        self.s_actual
    }

    fn commanded_speeds(&self, p: &PlantParams, u: &[f64; 4]) -> [f64; 4] {
        let mut s = speeds_squared(p, u);
        if let Some(w_max) = self.config.max_speed_radps {
            let s_max = w_max * w_max;
            for si in &mut s {
                *si = si.clamp(0.0, s_max);
            }
        }
        s
    }

    /// The inputs `U_bar` actually produced over a step of `dt_s` when `u` is commanded.
    pub fn actual_inputs(&mut self, p: &PlantParams, u: &[f64; 4], dt_s: f64) -> [f64; 4] {
        let s_cmd = self.commanded_speeds(p, u);
        match self.config.lag_tau_s {
            Some(tau) => {
                // First-order lag on rotor speed w (not w^2), exact for a held command.
                let alpha = 1.0 - (-dt_s / tau).exp();
                for (sa, sc) in self.s_actual.iter_mut().zip(s_cmd) {
                    let w_a = sa.max(0.0).sqrt();
                    let w_c = sc.max(0.0).sqrt();
                    let w = w_a + alpha * (w_c - w_a);
                    *sa = w * w;
                }
            }
            None => self.s_actual = s_cmd,
        }
        inputs_from_speeds(p, &self.s_actual, &self.effectiveness)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 27 exactly as printed, for rotor 1 with effectiveness `lambda`.
    fn eq27(p: &PlantParams, lambda: f64) -> Matrix4<f64> {
        let (b, l, d) = (p.thrust_coeff_ns2, p.arm_length_m, p.drag_coeff_nms2);
        Matrix4::new(
            (3.0 + lambda) / 4.0,
            0.0,
            (1.0 - lambda) / (2.0 * l),
            (b - b * lambda) / (4.0 * d),
            0.0,
            1.0,
            0.0,
            0.0,
            (l - l * lambda) / 4.0,
            0.0,
            (1.0 + lambda) / 2.0,
            b * l * (-1.0 + lambda) / (4.0 * d),
            (d - d * lambda) / (4.0 * b),
            0.0,
            d * (-1.0 + lambda) / (2.0 * b * l),
            (3.0 + lambda) / 4.0,
        )
    }

    #[test]
    fn general_mixer_reproduces_eq27_for_rotor_1() {
        let p = PlantParams::default();
        for lambda in [0.0, 0.5, 0.9, 0.95, 1.0] {
            let general = rotor_effectiveness(&p, &[lambda, 1.0, 1.0, 1.0]);
            let paper = eq27(&p, lambda);
            for i in 0..4 {
                for j in 0..4 {
                    let scale = paper[(i, j)].abs().max(1.0);
                    assert!(
                        (general[(i, j)] - paper[(i, j)]).abs() <= 1e-12 * scale,
                        "lambda {lambda} entry ({i},{j}): {} vs {}",
                        general[(i, j)],
                        paper[(i, j)]
                    );
                }
            }
        }
    }

    #[test]
    fn closed_form_inverse_matches_mixer() {
        let p = PlantParams::default();
        let u = [19.62, 0.3, -0.2, 0.05];
        let s = speeds_squared(&p, &u);
        let back = inputs_from_speeds(&p, &s, &[1.0; 4]);
        for k in 0..4 {
            assert!((back[k] - u[k]).abs() < 1e-12 * u[k].abs().max(1.0));
        }
        let m = mixer(&p);
        let sv = m * Vector4::from_column_slice(&s);
        for k in 0..4 {
            assert!((sv[k] - u[k]).abs() < 1e-12 * u[k].abs().max(1.0));
        }
    }

    /// docs/design.md 1: rotor 4 (left) rolls positive, rotor 2 (right) negative; rotor 3 (rear)
    /// pitches positive, rotor 1 (front) negative; rotors 2, 4 yaw positive, 1, 3 negative.
    #[test]
    fn each_rotor_moves_u2_to_u4_with_the_documented_sign() {
        let p = PlantParams::default();
        let expected_sign: [[f64; 3]; 4] = [
            [0.0, -1.0, -1.0],
            [-1.0, 0.0, 1.0],
            [0.0, 1.0, -1.0],
            [1.0, 0.0, 1.0],
        ];
        for (i, signs) in expected_sign.iter().enumerate() {
            let mut s = [0.0; 4];
            s[i] = 1000.0;
            let u = inputs_from_speeds(&p, &s, &[1.0; 4]);
            assert!(u[0] > 0.0);
            for k in 0..3 {
                assert_eq!(
                    u[k + 1].signum() * signs[k].abs(),
                    signs[k],
                    "rotor {} U{}",
                    i + 1,
                    k + 2
                );
                if signs[k] == 0.0 {
                    assert_eq!(u[k + 1], 0.0);
                }
            }
        }
    }

    #[test]
    fn failed_rotor_loses_its_share_and_limits_clamp() {
        let p = PlantParams::default();
        let mut r = Rotors::new(RotorConfig::default());
        r.set_effectiveness(0, 0.0);
        let hover = [p.hover_thrust_n(), 0.0, 0.0, 0.0];
        let ub = r.actual_inputs(&p, &hover, 0.001);
        assert!((ub[0] - 0.75 * hover[0]).abs() < 1e-9);
        let mut lim = Rotors::new(RotorConfig {
            max_speed_radps: Some(620.0),
            lag_tau_s: None,
        });
        let ub = lim.actual_inputs(&p, &[100.0, 0.0, 0.0, 0.0], 0.001);
        assert!((ub[0] - 4.0 * p.thrust_coeff_ns2 * 620.0 * 620.0).abs() < 1e-9);
    }

    #[test]
    fn lag_reaches_63_percent_after_one_time_constant() {
        let p = PlantParams::default();
        let mut r = Rotors::new(RotorConfig {
            max_speed_radps: None,
            lag_tau_s: Some(0.02),
        });
        let hover = [p.hover_thrust_n(), 0.0, 0.0, 0.0];
        let w_target = speeds_squared(&p, &hover)[0].sqrt();
        for _ in 0..20 {
            r.actual_inputs(&p, &hover, 0.001);
        }
        let w = r.speeds_squared()[0].sqrt();
        assert!(
            (w / w_target - (1.0 - (-1.0f64).exp())).abs() < 1e-9,
            "{}",
            w / w_target
        );
    }
}
