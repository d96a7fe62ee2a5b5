//! The attitude sliding-mode law (our own, not the paper's; derivation and stability argument in
//! `docs/control/attitude-smc.md`): the paper's heading law (Eq. 38-43) applied to each of the
//! three rotational axes, with the same disturbance observer (Eq. 30-37) feeding forward the
//! kinematic estimates `d_phi, d_theta, d_psi` in the surfaces and the moment estimates
//! `d_p, d_q, d_r` in the law.
//!
//! Two users:
//! - [`AttitudeSmc`] flies an [`AttitudeTarget`] directly (`Drive::Attitude`: Stabilized,
//!   Acro and offboard attitude/rate setpoints);
//! - [`AttSmc`], the `att-smc` entry of the list of laws, flies a position [`Reference`]: an
//!   outer position loop with the reference's acceleration and the observer's force estimate
//!   `d_1` as feed-forward turns the position error into a thrust vector, hence an attitude
//!   and thrust target, which [`AttitudeSmc`] tracks.
//!
//! Per axis `i` (roll, pitch, yaw) with Euler angle `eta_i`, body rate `w_i`, inertia `I_i`:
//! `eta_i' = w_i + d_eta_i` (Eq. 4), `w_i' = (u_i + d_w_i) / I_i` (Eq. 9, 11-12).
//! Angle tracking: `S_i = c e_i1 + e_i2 + d_hat_eta_i` with `e_i1 = eta_i - eta_di`,
//! `e_i2 = w_i - eta_di'` (as Eq. 38-39), and
//! `u_i = -I_i (c (w_i + d_hat_eta_i - eta_di') + d_hat_w_i / I_i - eta_di'' + k_s sat(S_i / phi) + k S_i)`
//! (as Eq. 43). Rate tracking: `S_i = w_i - w_di`,
//! `u_i = -I_i (d_hat_w_i / I_i - w_di' + k_s sat(S_i / phi) + k S_i)`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::attitude::{AttitudeTarget, AxisTarget};
use super::observer::{N_DIST, Observer};
use super::{
    ControlDiagnostics, ControlError, ControlInputs, Controller, ControllerConfig, ControllerKind,
    Reference,
};
use crate::plant::{EulerTrig, PlantParams, PlantState};

/// Gains of the attitude sliding-mode law and of its outer position loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttSmcGains {
    /// Roll/pitch surface slope `c` (1/s): on `S = 0` the angle error decays as `exp(-c t)`.
    pub c_rp: f64,
    /// Roll/pitch reaching gain `k` (1/s).
    pub k_rp: f64,
    /// Roll/pitch switching gain `k_s` (rad/s^2): above the bound of the estimation errors.
    pub ks_rp: f64,
    /// Yaw surface slope (1/s).
    pub c_y: f64,
    /// Yaw reaching gain (1/s).
    pub k_y: f64,
    /// Yaw switching gain (rad/s^2).
    pub ks_y: f64,
    /// Boundary layer `phi` of `sat(S / phi)` on the three surfaces (rad/s).
    pub phi: f64,
    /// Outer loop position gain (1/s^2): `e'' + k_vel e' + k_pos e = d_1 estimation error / m`.
    pub k_pos: f64,
    /// Outer loop velocity gain (1/s).
    pub k_vel: f64,
    /// Largest tilt the outer loop commands (deg).
    pub max_tilt_deg: f64,
    /// Observer gains `l_d1..l_d5` (Eq. 32).
    pub l_d: [f64; 5],
}

impl Default for AttSmcGains {
    fn default() -> Self {
        AttSmcGains {
            c_rp: 8.0,
            k_rp: 12.0,
            ks_rp: 2.0,
            c_y: 3.0,
            k_y: 6.0,
            ks_y: 1.0,
            phi: 0.2,
            k_pos: 4.0,
            k_vel: 4.0,
            max_tilt_deg: 45.0,
            l_d: [1.0, 1.0, 10.0, 1.0, 10.0],
        }
    }
}

impl AttSmcGains {
    /// Check signs and ranges; the message names the field.
    pub fn validate(&self, what: &str) -> Result<(), String> {
        let positive = [
            ("c_rp", self.c_rp),
            ("k_rp", self.k_rp),
            ("c_y", self.c_y),
            ("k_y", self.k_y),
            ("phi", self.phi),
            ("k_pos", self.k_pos),
            ("k_vel", self.k_vel),
        ];
        for (n, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{what}.{n} must be finite and > 0, got {v}"));
            }
        }
        for (n, v) in [("ks_rp", self.ks_rp), ("ks_y", self.ks_y)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{what}.{n} must be finite and >= 0, got {v}"));
            }
        }
        if !(self.max_tilt_deg.is_finite() && self.max_tilt_deg > 0.0 && self.max_tilt_deg < 90.0) {
            return Err(format!(
                "{what}.max_tilt_deg must be in (0, 90), got {}",
                self.max_tilt_deg
            ));
        }
        for (i, l) in self.l_d.iter().enumerate() {
            if !(l.is_finite() && *l > 0.0) {
                return Err(format!("{what}.l_d[{i}] must be finite and > 0, got {l}"));
            }
        }
        Ok(())
    }

    /// `(c, k, k_s)` of axis `i` (0 roll, 1 pitch, 2 yaw).
    #[inline]
    fn axis(&self, i: usize) -> (f64, f64, f64) {
        if i < 2 {
            (self.c_rp, self.k_rp, self.ks_rp)
        } else {
            (self.c_y, self.k_y, self.ks_y)
        }
    }
}

/// `a` wrapped to `(-pi, pi]`.
#[inline]
fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w == -PI { PI } else { w }
}

#[inline]
fn sat(s: f64) -> f64 {
    s.clamp(-1.0, 1.0)
}

/// The attitude law on its own: tracks an [`AttitudeTarget`] with the observer's estimates.
#[derive(Debug, Clone)]
pub struct AttitudeSmc {
    gains: AttSmcGains,
    plant: PlantParams,
    observer: Observer,
    /// Feed the estimates forward (false: the same law with every estimate zero).
    use_estimates: bool,
    /// The thrust `U1` (N) last commanded.
    u1_n: f64,
    diag: ControlDiagnostics,
}

impl AttitudeSmc {
    /// The law with `gains` for plant model `plant`, at hover thrust.
    pub fn new(gains: &AttSmcGains, plant: &PlantParams) -> Self {
        AttitudeSmc {
            gains: *gains,
            plant: *plant,
            observer: Observer::new(plant, &gains.l_d),
            use_estimates: true,
            u1_n: plant.hover_thrust_n(),
            diag: ControlDiagnostics::default(),
        }
    }

    /// The same law with every estimate forced to zero (the observer's contribution removed:
    /// what the comparisons and tests measure it against).
    pub fn without_estimates(mut self) -> Self {
        self.use_estimates = false;
        self
    }

    /// The gains in use.
    pub fn gains(&self) -> &AttSmcGains {
        &self.gains
    }

    /// (Re)engage at `state` holding thrust `u1_n`: the observer restarts with `d_hat = 0`.
    pub fn reset(&mut self, state: &PlantState, u1_n: f64) {
        self.u1_n = if u1_n.is_finite() { u1_n.max(0.0) } else { 0.0 };
        self.observer.reset(state);
        self.diag = ControlDiagnostics::default();
    }

    /// The thrust `U1` (N) last commanded.
    pub fn thrust_n(&self) -> f64 {
        self.u1_n
    }

    /// Estimates and surfaces of the last tick (`s_h` is the yaw surface, `s_att` all three).
    pub fn diagnostics(&self) -> ControlDiagnostics {
        self.diag
    }

    /// The observer's estimates at `state` (zero without estimates).
    #[inline]
    pub fn estimates(&self, state: &PlantState) -> [f64; N_DIST] {
        if self.use_estimates {
            self.observer.estimate(state)
        } else {
            [0.0; N_DIST]
        }
    }

    /// One tick toward `target`: the inputs to hold over the next `dt_s`.
    pub fn update(
        &mut self,
        state: &PlantState,
        target: &AttitudeTarget,
        dt_s: f64,
    ) -> Result<ControlInputs, ControlError> {
        let u1 = target.thrust_n.unwrap_or(self.u1_n);
        self.fly(state, &target.axes(), u1, dt_s)
    }

    /// One tick: moments for the axis targets `axes`, thrust `u1_n`; advance the observer.
    pub fn fly(
        &mut self,
        x: &PlantState,
        axes: &[AxisTarget; 3],
        u1_n: f64,
        dt_s: f64,
    ) -> Result<ControlInputs, ControlError> {
        if !x.is_finite() {
            return Err(ControlError::NonFinite);
        }
        let d = self.estimates(x);
        let thrust_axis = EulerTrig::new(&x.euler_rad).thrust_axis();
        self.fly_with(x, axes, u1_n, &d, &thrust_axis, dt_s)
    }

    /// [`Self::fly`] with this tick's estimates `d` and thrust axis already computed.
    fn fly_with(
        &mut self,
        x: &PlantState,
        axes: &[AxisTarget; 3],
        u1_n: f64,
        d: &[f64; N_DIST],
        thrust_axis: &Vector3<f64>,
        dt_s: f64,
    ) -> Result<ControlInputs, ControlError> {
        let u1 = if u1_n.is_finite() {
            u1_n.max(0.0)
        } else {
            self.u1_n
        };
        let pp = &self.plant;
        let inertia = [pp.ix_kgm2, pp.iy_kgm2, pp.iz_kgm2];
        // Kinematic (mismatched, Eq. 4) and moment (matched, Eq. 11) estimates per axis.
        let d_eta = [d[3], d[4], d[7]];
        let d_w = [d[5], d[6], d[8]];
        let mut u = [0.0; 3];
        let mut s = [0.0; 3];
        for i in 0..3 {
            let (c, k, k_s) = self.gains.axis(i);
            let (ii, w, eta) = (inertia[i], x.rates_radps[i], x.euler_rad[i]);
            let phi = self.gains.phi;
            (s[i], u[i]) = match axes[i] {
                AxisTarget::Angle {
                    angle_rad,
                    rate_radps,
                    acc_radps2,
                } => {
                    // As Eq. 38-39: S = c e1 + e2 + d_hat_eta, e2 = w - eta_d'.
                    let e1 = wrap_pi(eta - angle_rad);
                    let eta_dot = w + d_eta[i]; // estimated eta' (Eq. 4)
                    let si = c * e1 + (eta_dot - rate_radps);
                    // As Eq. 43.
                    let ui = -ii
                        * (c * (eta_dot - rate_radps) + d_w[i] / ii - acc_radps2
                            + k_s * sat(si / phi)
                            + k * si);
                    (si, ui)
                }
                AxisTarget::Rate {
                    rate_radps,
                    acc_radps2,
                } => {
                    let si = w - rate_radps;
                    let ui = -ii * (d_w[i] / ii - acc_radps2 + k_s * sat(si / phi) + k * si);
                    (si, ui)
                }
            };
        }
        if !u.iter().all(|v| v.is_finite()) {
            return Err(ControlError::NonFinite);
        }
        let out = [u1, u[0], u[1], u[2]];
        // Advance the observer on the model f(x, u) (Eq. 16), as CHADC does.
        let f1 = thrust_axis * (u1 / pp.mass_kg) - Vector3::new(0.0, 0.0, pp.gravity_mps2);
        let r = &x.rates_radps;
        let f_y = [
            f1.x,
            f1.y,
            f1.z,
            r.x,
            r.y,
            u[0] / inertia[0],
            u[1] / inertia[1],
            r.z,
            u[2] / inertia[2],
        ];
        self.observer.step(x, &f_y, dt_s);
        self.u1_n = u1;
        self.diag = ControlDiagnostics {
            d_hat: *d,
            s_h: s[2],
            s_att: Vector3::from(s),
            ..ControlDiagnostics::default()
        };
        Ok(out)
    }
}

/// What `att-smc` reads of a [`ControllerConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct AttSmcSettings {
    gains: AttSmcGains,
    min_thrust_n: f64,
}

impl AttSmcSettings {
    fn of(cfg: &ControllerConfig) -> Self {
        AttSmcSettings {
            gains: cfg.att_smc,
            min_thrust_n: cfg.min_thrust_n,
        }
    }
}

/// `att-smc`: the outer position loop on [`AttitudeSmc`].
///
/// `a = x_1d'' - k_pos e_p1 - k_vel e_p2 - d_hat_1 / m` (Eq. 48's `e_p1, e_p2`; `d_1` of Eq. 18),
/// thrust vector `F = m (a + g0 z)`, tilt limited to `max_tilt_deg` (vertical first), attitude
/// `(phi_d, theta_d)` that points the thrust axis along `F` at heading `psi_d`, thrust
/// `U1 = F . thrust axis`. Roll and pitch rate feed-forward from `a'` (the reference's jerk and
/// the loop's own derivative, small-angle about hover), acceleration feed-forward from the
/// reference's snap.
#[derive(Debug, Clone)]
pub struct AttSmc {
    settings: AttSmcSettings,
    inner: AttitudeSmc,
    plant: PlantParams,
    /// `tan(max_tilt_deg)`.
    tan_max_tilt: f64,
}

impl AttSmc {
    /// The law configured from `cfg.att_smc`, for plant model `plant`.
    pub fn new(cfg: &ControllerConfig, plant: &PlantParams) -> Self {
        let settings = AttSmcSettings::of(cfg);
        AttSmc {
            settings,
            inner: AttitudeSmc::new(&settings.gains, plant),
            plant: *plant,
            tan_max_tilt: settings.gains.max_tilt_deg.to_radians().tan(),
        }
    }

    /// [`Self::new`], boxed: the constructor in the list of laws.
    pub fn boxed(
        _kind: ControllerKind,
        cfg: &ControllerConfig,
        plant: &PlantParams,
    ) -> Box<dyn Controller + Send> {
        Box::new(Self::new(cfg, plant))
    }

    /// The same law with every estimate forced to zero.
    pub fn without_estimates(mut self) -> Self {
        self.inner = self.inner.without_estimates();
        self
    }

    /// The observer's internal state `z` (for linearising the closed loop).
    pub fn observer_z_mut(&mut self) -> &mut [f64; N_DIST] {
        self.inner.observer.z_mut()
    }

    /// The attitude and thrust the outer loop asks of the inner one: axis targets and `U1`.
    fn attitude_target(
        &self,
        x: &PlantState,
        r: &Reference,
        d1_n: Vector3<f64>,
        thrust_axis: &Vector3<f64>,
    ) -> ([AxisTarget; 3], f64) {
        let g = &self.settings.gains;
        let (m, g0) = (self.plant.mass_kg, self.plant.gravity_mps2);
        let min_f = self.settings.min_thrust_n;
        let a = r.acc_mps2
            - (x.pos_m - r.pos_m) * g.k_pos
            - (x.vel_mps - r.vel_mps) * g.k_vel
            - d1_n / m;
        let mut f = (a + Vector3::new(0.0, 0.0, g0)) * m;
        // Vertical first: never point the thrust down or sideways past the tilt limit.
        f.z = f.z.max(min_f);
        let max_xy = f.z * self.tan_max_tilt;
        let xy = f.xy().norm();
        let tilt_limited = xy > max_xy;
        if tilt_limited {
            let k = max_xy / xy;
            f.x *= k;
            f.y *= k;
        }
        let psi_d = r.yaw_rad;
        let (s_psi, c_psi) = psi_d.sin_cos();
        // F in the heading frame: thrust axis (c_phi s_theta, -s_phi, c_phi c_theta) |F|.
        let fx = c_psi * f.x + s_psi * f.y;
        let fy = -s_psi * f.x + c_psi * f.y;
        let theta_d = fx.atan2(f.z);
        let phi_d = (-fy).atan2(fx.hypot(f.z));
        let u1 = f.dot(thrust_axis).max(min_f);
        // Rate feed-forward: about hover theta_d ~ a_x / g, phi_d ~ -a_y / g in the heading
        // frame, so their rates follow from a' = x_1d^(3) - k_pos e_p2 - k_vel e_p3, with the
        // estimated acceleration error e_p3 = f1 + d_hat_1 / m - x_1d'' of Eq. 48. Their
        // accelerations take the reference's snap only (the rest needs U1', which this law
        // does not have). Without the loop's own term the cascade's poles move from about
        // (-2, -2) to -2.4 +- 4j and -1.4 (docs/control/attitude-smc.md).
        let f1 = thrust_axis * (u1 / m) - Vector3::new(0.0, 0.0, g0);
        let e_p3 = f1 + d1_n / m - r.acc_mps2;
        let mut a_dot = r.jerk_mps3;
        if !tilt_limited {
            a_dot -= (x.vel_mps - r.vel_mps) * g.k_pos + e_p3 * g.k_vel;
        }
        let g_eff = (g0 + r.acc_mps2.z).max(0.1 * g0);
        let heading = |v: Vector3<f64>| (c_psi * v.x + s_psi * v.y, -s_psi * v.x + c_psi * v.y);
        let (jx, jy) = heading(a_dot);
        let (sx, sy) = heading(r.snap_mps4);
        let axes = [
            AxisTarget::Angle {
                angle_rad: phi_d,
                rate_radps: -jy / g_eff,
                acc_radps2: -sy / g_eff,
            },
            AxisTarget::Angle {
                angle_rad: theta_d,
                rate_radps: jx / g_eff,
                acc_radps2: sx / g_eff,
            },
            AxisTarget::Angle {
                angle_rad: psi_d,
                rate_radps: r.yaw_rate_radps,
                acc_radps2: r.yaw_acc_radps2,
            },
        ];
        (axes, u1)
    }
}

impl Controller for AttSmc {
    fn reset(&mut self, state: &PlantState, u1_n: f64, _u1_dot_nps: f64) {
        self.inner.reset(state, u1_n);
    }

    fn update(
        &mut self,
        x: &PlantState,
        r: &Reference,
        dt_s: f64,
    ) -> Result<ControlInputs, ControlError> {
        if !x.is_finite() {
            return Err(ControlError::NonFinite);
        }
        let d = self.inner.estimates(x);
        let thrust_axis = EulerTrig::new(&x.euler_rad).thrust_axis();
        let (axes, u1) = self.attitude_target(x, r, Vector3::new(d[0], d[1], d[2]), &thrust_axis);
        self.inner.fly_with(x, &axes, u1, &d, &thrust_axis, dt_s)
    }

    fn thrust_state(&self) -> (f64, f64) {
        (self.inner.thrust_n(), 0.0)
    }

    fn diagnostics(&self) -> ControlDiagnostics {
        self.inner.diagnostics()
    }

    fn kind(&self) -> ControllerKind {
        ControllerKind::AttSmc
    }

    fn same_law(&self, cfg: &ControllerConfig) -> bool {
        AttSmcSettings::of(cfg) == self.settings
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::rk4_step;

    const DT: f64 = 1e-3;

    /// Fly `law` on the rigid body (no drag, no gravity compensation needed: attitude only)
    /// toward `target(t)` for `seconds`, with a constant body moment `moment_nm` added to the
    /// inputs (a matched disturbance, Eq. 7). Returns the state every step.
    fn fly(
        law: &mut AttitudeSmc,
        x0: PlantState,
        target: impl Fn(f64) -> AttitudeTarget,
        moment_nm: Vector3<f64>,
        seconds: f64,
    ) -> Vec<(f64, PlantState)> {
        let p = PlantParams::default();
        let mut x = x0;
        law.reset(&x, p.hover_thrust_n());
        let mut out = Vec::new();
        for k in 0..(seconds / DT).round() as usize {
            let t = k as f64 * DT;
            let u = law
                .update(&x, &target(t), DT)
                .unwrap_or_else(|e| panic!("t {t}: {e}"));
            let u_bar = [
                u[0],
                u[1] + moment_nm.x,
                u[2] + moment_nm.y,
                u[3] + moment_nm.z,
            ];
            x = rk4_step(&p, &x, &u_bar, DT, |_| Vector3::zeros());
            out.push((t + DT, x));
        }
        out
    }

    /// 10-90 % rise time, 2 % settling time and overshoot (fraction) of `y(t)` stepping from 0
    /// to `target`.
    fn step_numbers(y: &[(f64, f64)], target: f64) -> (f64, f64, f64) {
        let t_at = |f: f64| {
            y.iter()
                .find(|(_, v)| v / target >= f)
                .map_or(f64::INFINITY, |(t, _)| *t)
        };
        let rise = t_at(0.9) - t_at(0.1);
        let settle = y
            .iter()
            .rev()
            .find(|(_, v)| (v / target - 1.0).abs() > 0.02)
            .map_or(0.0, |(t, _)| *t);
        let peak = y.iter().map(|(_, v)| v / target).fold(f64::MIN, f64::max);
        (rise, settle, (peak - 1.0).max(0.0))
    }

    /// The design model of one angle axis (docs/control/attitude-smc.md): `e' = -c e + S`,
    /// `S' = -k S - k_s sat(S / phi)`, from `e = -a`, `e' = 0`: the response the law should
    /// give the rigid body when the estimates are right (here: no disturbance).
    fn design_model(g: &AttSmcGains, a: f64, seconds: f64) -> Vec<(f64, f64)> {
        let (c, k, ks) = (g.c_rp, g.k_rp, g.ks_rp);
        let h = 1e-5;
        let (mut e, mut s) = (-a, -c * a);
        let mut out = Vec::new();
        for i in 0..(seconds / h).round() as usize {
            e += (-c * e + s) * h;
            s += (-k * s - ks * sat(s / g.phi)) * h;
            if (i + 1) % 100 == 0 {
                out.push(((i + 1) as f64 * h, a + e));
            }
        }
        out
    }

    #[test]
    fn a_roll_step_rises_and_settles_as_the_design_model_says() {
        let g = AttSmcGains::default();
        let step = 10f64.to_radians();
        let mut law = AttitudeSmc::new(&g, &PlantParams::default());
        let hover = PlantParams::default().hover_thrust_n();
        let run = fly(
            &mut law,
            PlantState::at_rest(Vector3::new(0.0, 0.0, 10.0)),
            |_| AttitudeTarget::euler(step, 0.0, 0.0, hover),
            Vector3::zeros(),
            2.0,
        );
        let roll: Vec<_> = run.iter().map(|(t, x)| (*t, x.euler_rad.x)).collect();
        let (rise, settle, overshoot) = step_numbers(&roll, step);
        let (m_rise, m_settle, _) = step_numbers(&design_model(&g, step, 2.0), step);
        eprintln!(
            "roll step 10 deg: rise {rise:.3} s settle {settle:.3} s overshoot {:.2} % \
             (design model: rise {m_rise:.3} s settle {m_settle:.3} s)",
            overshoot * 100.0
        );
        // The rigid body follows the design model to within 10 % (the observer starts at
        // d_hat = 0 and Eq. 2's coupling is what it estimates).
        assert!((rise / m_rise - 1.0).abs() < 0.1, "rise {rise} vs {m_rise}");
        assert!(
            (settle / m_settle - 1.0).abs() < 0.1,
            "settle {settle} vs {m_settle}"
        );
        assert!(overshoot < 0.02, "overshoot {overshoot}");
        // Pitch and yaw stay put.
        let off = run
            .iter()
            .map(|(_, x)| x.euler_rad.y.abs().max(x.euler_rad.z.abs()))
            .fold(0.0, f64::max);
        assert!(off < 1e-3, "pitch/yaw moved {off} rad");
    }

    #[test]
    fn body_rates_are_tracked() {
        let g = AttSmcGains::default();
        let mut law = AttitudeSmc::new(&g, &PlantParams::default());
        let hover = PlantParams::default().hover_thrust_n();
        let want = Vector3::new(0.5, -0.3, 0.8);
        let run = fly(
            &mut law,
            PlantState::at_rest(Vector3::new(0.0, 0.0, 10.0)),
            |_| AttitudeTarget::body_rates(want, hover),
            Vector3::zeros(),
            1.0,
        );
        // Rate loop bandwidths k + k_s / phi: 22 1/s roll/pitch, 11 1/s yaw. Within 2 % after
        // five of the slower time constants, and stays there while the angles grow (the
        // gyroscopic coupling is estimated).
        let settle = 5.0 / (g.k_y + g.ks_y / g.phi);
        for (t, x) in &run {
            if *t >= settle {
                let err = (x.rates_radps - want).abs().max();
                assert!(
                    err < 0.02 * want.abs().max(),
                    "t {t}: rates {:?}",
                    x.rates_radps
                );
            }
        }
    }

    #[test]
    fn the_observer_feedforward_removes_the_steady_error_of_a_constant_moment() {
        let g = AttSmcGains::default();
        let p = PlantParams::default();
        let hover = p.hover_thrust_n();
        // About a 5 % loss of the front rotor's pitch share at hover (Eq. 29).
        let moment = Vector3::new(0.02, 0.05, -0.01);
        let steady = |law: AttitudeSmc| {
            let mut law = law;
            let run = fly(
                &mut law,
                PlantState::at_rest(Vector3::new(0.0, 0.0, 10.0)),
                |_| AttitudeTarget::euler(0.0, 0.0, 0.0, hover),
                moment,
                5.0,
            );
            run.iter()
                .filter(|(t, _)| *t > 3.0)
                .map(|(_, x)| x.euler_rad.abs().max())
                .fold(0.0, f64::max)
        };
        let with = steady(AttitudeSmc::new(&g, &p));
        let without = steady(AttitudeSmc::new(&g, &p).without_estimates());
        eprintln!(
            "steady attitude error under a constant moment: with estimates {with:.2e} rad, zeroed {without:.2e} rad"
        );
        // Zeroed: inside the layer S = (d / I) / (k + k_s / phi), e = S / c (about 0.4 deg).
        let predicted = (moment.y / p.iy_kgm2) / (g.k_rp + g.ks_rp / g.phi) / g.c_rp;
        assert!(
            (without / predicted - 1.0).abs() < 0.1,
            "{without} vs {predicted}"
        );
        assert!(with < 0.01 * without, "with estimates {with}");
    }

    /// The stability argument of docs/control/attitude-smc.md, checked on the real closed loop:
    /// `att-smc` with its observer on the full nonlinear plant, linearised about hover by
    /// central differences over one 1 ms step (12 plant states + 9 observer states). Every
    /// mode decays at the rate the document's linearised analysis gives.
    #[test]
    fn the_closed_loop_linearised_about_hover_is_stable() {
        use nalgebra::SMatrix;
        const N: usize = 21;
        let p = PlantParams::default();
        let cfg = ControllerConfig::default();
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        let hover = PlantState::at_rest(r.pos_m);
        let mut base = AttSmc::new(&cfg, &p);
        base.reset(&hover, p.hover_thrust_n(), 0.0);
        let z0 = *base.observer_z_mut();
        let pack = |x: &PlantState, z: &[f64; N_DIST]| {
            let mut v = [0.0; N];
            for i in 0..3 {
                v[i] = x.pos_m[i];
                v[3 + i] = x.vel_mps[i];
                v[6 + i] = x.euler_rad[i];
                v[9 + i] = x.rates_radps[i];
            }
            v[12..].copy_from_slice(z);
            v
        };
        let step = |v: &[f64; N]| {
            let x = PlantState {
                pos_m: Vector3::new(v[0], v[1], v[2]),
                vel_mps: Vector3::new(v[3], v[4], v[5]),
                euler_rad: Vector3::new(v[6], v[7], v[8]),
                rates_radps: Vector3::new(v[9], v[10], v[11]),
            };
            let mut law = base.clone();
            law.observer_z_mut().copy_from_slice(&v[12..]);
            let u = law.update(&x, &r, DT).unwrap_or_else(|e| panic!("{e}"));
            let next = rk4_step(&p, &x, &u, DT, |_| Vector3::zeros());
            pack(&next, law.observer_z_mut())
        };
        let v0 = pack(&hover, &z0);
        let f0 = step(&v0);
        assert!(
            (0..N).all(|i| (f0[i] - v0[i]).abs() < 1e-12),
            "hover is an equilibrium"
        );
        let mut jac = SMatrix::<f64, N, N>::zeros();
        for j in 0..N {
            let h = 1e-6 * v0[j].abs().max(1.0);
            let (mut a, mut b) = (v0, v0);
            a[j] += h;
            b[j] -= h;
            let (fa, fb) = (step(&a), step(&b));
            for i in 0..N {
                jac[(i, j)] = (fa[i] - fb[i]) / (2.0 * h);
            }
        }
        // Continuous-time decay rates of the modes: ln|mu| / dt.
        let mut rates: Vec<f64> = jac
            .complex_eigenvalues()
            .iter()
            .map(|mu| mu.norm().ln() / DT)
            .collect();
        rates.sort_by(f64::total_cmp);
        // The spectrum the document derives: per horizontal axis the cascade's quartic
        // s^2 (s + c)(s + lambda) + ((c + lambda) s + c lambda)(k_vel s + k_pos), lambda = k +
        // k_s / phi; vertically s^2 + k_vel s + k_pos; yaw (s + c_y)(s + lambda_y); the
        // observer -l_d (Eq. 33). Compared by real part (the decay rate of each mode).
        let g = cfg.att_smc;
        let (c, lam) = (g.c_rp, g.k_rp + g.ks_rp / g.phi);
        let quartic = SMatrix::<f64, 4, 4>::new(
            -(c + lam),
            -(c * lam + (c + lam) * g.k_vel),
            -((c + lam) * g.k_pos + c * lam * g.k_vel),
            -(c * lam * g.k_pos),
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            0.0,
        );
        let mut want: Vec<f64> = quartic.complex_eigenvalues().iter().map(|z| z.re).collect();
        want.extend(want.clone());
        let disc = (g.k_vel * g.k_vel - 4.0 * g.k_pos).max(0.0).sqrt();
        want.extend([-0.5 * (g.k_vel + disc), -0.5 * (g.k_vel - disc)]);
        want.extend([-g.c_y, -(g.k_y + g.ks_y / g.phi)]);
        let l = g.l_d;
        want.extend([l[0], l[0], l[0], l[1], l[1], l[2], l[2], l[3], l[4]].map(|v| -v));
        want.sort_by(f64::total_cmp);
        eprintln!(
            "closed-loop decay rates (1/s): {rates:.2?}\nderived:                       {want:.2?}"
        );
        assert!(rates.iter().all(|r| *r < 0.0), "every mode decays");
        for (got, w) in rates.iter().zip(&want) {
            // 5 %: the 1 ms step (held inputs, the observer's Euler step) moves the fastest
            // modes by about 1 %, and a double root splits by a few percent.
            assert!((got / w - 1.0).abs() < 0.05, "{got:.3} vs {w:.3}");
        }
    }

    #[test]
    fn no_nan_at_zero_thrust_large_tilt_or_a_free_fall_reference() {
        let p = PlantParams::default();
        let g = AttSmcGains::default();
        let mut law = AttitudeSmc::new(&g, &p);
        for (phi, theta) in [
            (0.0, 0.0),
            (89f64.to_radians(), 0.0),
            (0.0, 89.9f64.to_radians()),
            (1.5, std::f64::consts::FRAC_PI_2),
        ] {
            let mut x = PlantState::at_rest(Vector3::new(0.0, 0.0, 10.0));
            x.euler_rad = Vector3::new(phi, theta, 3.0);
            x.rates_radps = Vector3::new(2.0, -3.0, 1.0);
            law.reset(&x, 0.0);
            for t in [
                AttitudeTarget::euler(0.0, 0.0, 0.0, 0.0),
                AttitudeTarget::body_rates(Vector3::zeros(), 0.0),
                AttitudeTarget {
                    thrust_n: None,
                    ..AttitudeTarget::euler(0.5, -0.5, -3.0, 0.0)
                },
            ] {
                let u = law.update(&x, &t, DT).unwrap_or_else(|e| panic!("{e}"));
                assert!(u.iter().all(|v| v.is_finite()), "{u:?} at {phi}, {theta}");
                assert!(u[0] == 0.0, "thrust {}", u[0]);
            }
            // The position law: a reference that asks for free fall (a = -g) or more.
            let mut pos = AttSmc::new(&ControllerConfig::default(), &p);
            pos.reset(&x, 0.0, 0.0);
            let mut r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
            r.acc_mps2 = Vector3::new(30.0, 0.0, -2.0 * p.gravity_mps2);
            let u = pos.update(&x, &r, DT).unwrap_or_else(|e| panic!("{e}"));
            assert!(u.iter().all(|v| v.is_finite()) && u[0] > 0.0, "{u:?}");
        }
        let mut bad = PlantState::at_rest(Vector3::zeros());
        bad.rates_radps.x = f64::NAN;
        assert_eq!(
            law.update(&bad, &AttitudeTarget::euler(0.0, 0.0, 0.0, 1.0), DT),
            Err(ControlError::NonFinite)
        );
    }
}
