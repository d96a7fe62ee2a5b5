//! CHADC: the heading law (Eq. 38-43) and the position law (Eq. 47-53) on the paper's dynamic
//! extension (Eq. 13-14), with the observer's estimates; and, as configurations of the same
//! law, the SMC and DOFL baselines (docs/design.md 2.6-2.7).
//!
//! The controller owns the dynamic extension: it integrates `U1'' ` (the first element of `u1`)
//! into `U1, U1'` and commands `U = [U1, U2, U3, U4]`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::jacobians::JacobianPoint;
use super::observer::{N_DIST, Observer};
use super::{
    ControlDiagnostics, ControlError, ControlInputs, Controller, ControllerConfig, ControllerKind,
    Reference,
};
use crate::plant::{PlantParams, PlantState};

/// Gains of one law (paper section 4 for CHADC).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Heading surface slope `c_h` (Eq. 38).
    pub c_h: f64,
    /// Heading reaching gain `k_h` (Eq. 43).
    pub k_h: f64,
    /// Heading switching gain `k_hs` (Eq. 43).
    pub k_hs: f64,
    /// Position surface coefficients `c1, c2, c3` (Eq. 47): `s^3 + c3 s^2 + c2 s + c1` Hurwitz.
    pub c1: f64,
    pub c2: f64,
    pub c3: f64,
    /// Position reaching gain `k_p` (Eq. 53).
    pub k_p: f64,
    /// Position switching gain `k_ps` (Eq. 53).
    pub k_ps: f64,
    /// Observer gains `l_d1..l_d5` (Eq. 32).
    pub l_d: [f64; 5],
}

impl Gains {
    /// The paper's CHADC gains (section 4; docs/design.md 2.5).
    pub fn paper_chadc() -> Self {
        Gains {
            c_h: 40.0,
            k_h: 2.0,
            k_hs: 5.0,
            c1: 8.0,
            c2: 12.0,
            c3: 6.0,
            k_p: 5.0,
            k_ps: 80.0,
            l_d: [1.0, 1.0, 10.0, 1.0, 10.0],
        }
    }

    /// DOFL: all closed-loop poles at -2, no switching term, observer poles at -1 (docs/design.md 2.7).
    pub fn paper_dofl() -> Self {
        Gains {
            c_h: 2.0,
            k_h: 2.0,
            k_hs: 0.0,
            c1: 8.0,
            c2: 12.0,
            c3: 6.0,
            k_p: 2.0,
            k_ps: 0.0,
            l_d: [1.0; 5],
        }
    }

    /// Check finiteness, signs and the Hurwitz condition; the message names the field.
    pub fn validate(&self, what: &str) -> Result<(), String> {
        let named = [
            ("c_h", self.c_h),
            ("k_h", self.k_h),
            ("k_hs", self.k_hs),
            ("c1", self.c1),
            ("c2", self.c2),
            ("c3", self.c3),
            ("k_p", self.k_p),
            ("k_ps", self.k_ps),
        ];
        for (n, v) in named {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{what}.{n} must be finite and >= 0, got {v}"));
            }
        }
        for (i, l) in self.l_d.iter().enumerate() {
            if !(l.is_finite() && *l > 0.0) {
                return Err(format!("{what}.l_d[{i}] must be finite and > 0, got {l}"));
            }
        }
        // Routh-Hurwitz for s^3 + c3 s^2 + c2 s + c1.
        if !(self.c1 > 0.0 && self.c3 > 0.0 && self.c2 * self.c3 > self.c1) {
            return Err(format!(
                "{what}: s^3 + c3 s^2 + c2 s + c1 must be Hurwitz (c1, c3 > 0 and c2 c3 > c1)"
            ));
        }
        if self.c_h <= 0.0 {
            return Err(format!("{what}.c_h must be > 0 (Eq. 46)"));
        }
        Ok(())
    }
}

/// What one CHADC-family law reads of a [`ControllerConfig`]: its gains, its switching
/// function, whether it uses the observer, and the singularity limits of Eq. 55.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChadcSettings {
    pub gains: Gains,
    pub switching: Switching,
    /// SMC: every estimate forced to zero.
    pub use_observer: bool,
    pub min_thrust_n: f64,
    pub max_roll_rad: f64,
}

impl ChadcSettings {
    /// The settings of law `kind` in `cfg` (the other laws' gains are no part of them).
    pub fn of(kind: ControllerKind, cfg: &ControllerConfig) -> Self {
        let (gains, switching, use_observer) = match kind {
            ControllerKind::ChadcSign => (cfg.chadc, Switching::Sign, true),
            ControllerKind::Smc => (cfg.chadc, Switching::Sign, false),
            // No switching term (k_ps = k_hs = 0); the function is irrelevant.
            ControllerKind::Dofl => (cfg.dofl, Switching::Sign, true),
            // CHADC sat, and the law this file would make of any other kind.
            _ => (
                cfg.chadc,
                Switching::Sat {
                    phi: cfg.boundary_layer,
                },
                true,
            ),
        };
        ChadcSettings {
            gains,
            switching,
            use_observer,
            min_thrust_n: cfg.min_thrust_n,
            max_roll_rad: cfg.max_roll_rad,
        }
    }
}

/// The switching function applied to a sliding surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Switching {
    /// `sign(S)`.
    Sign,
    /// `sat(S / phi)` with boundary layer `phi`.
    Sat { phi: f64 },
}

impl Switching {
    #[inline]
    fn apply(self, s: f64) -> f64 {
        match self {
            // sign(0) = 0, as MATLAB's sign.
            Switching::Sign => {
                if s > 0.0 {
                    1.0
                } else if s < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            Switching::Sat { phi } => (s / phi).clamp(-1.0, 1.0),
        }
    }
}

/// The CHADC law and its baselines.
#[derive(Debug, Clone)]
pub struct Chadc {
    kind: ControllerKind,
    settings: ChadcSettings,
    plant: PlantParams,
    observer: Observer,
    /// Dynamic extension states `U1` (N) and `U1'` (N/s).
    u1_n: f64,
    u1_dot_nps: f64,
    diag: ControlDiagnostics,
}

impl Chadc {
    /// The law `cfg.kind` with its gains from `cfg`, for plant model `plant`.
    pub fn new(cfg: &ControllerConfig, plant: &PlantParams) -> Self {
        Self::of_kind(cfg.kind, cfg, plant)
    }

    /// The law `kind` with its gains from `cfg`, for plant model `plant`.
    pub fn of_kind(kind: ControllerKind, cfg: &ControllerConfig, plant: &PlantParams) -> Self {
        let settings = ChadcSettings::of(kind, cfg);
        Chadc {
            kind,
            settings,
            plant: *plant,
            observer: Observer::new(plant, &settings.gains.l_d),
            u1_n: plant.hover_thrust_n(),
            u1_dot_nps: 0.0,
            diag: ControlDiagnostics::default(),
        }
    }

    /// [`Self::of_kind`], boxed: the constructor of CHADC sat, CHADC sign, SMC and DOFL in
    /// the list of laws.
    pub fn boxed(
        kind: ControllerKind,
        cfg: &ControllerConfig,
        plant: &PlantParams,
    ) -> Box<dyn Controller + Send> {
        Box::new(Self::of_kind(kind, cfg, plant))
    }
}

impl Controller for Chadc {
    fn reset(&mut self, state: &PlantState, u1_n: f64, u1_dot_nps: f64) {
        self.u1_n = u1_n;
        self.u1_dot_nps = u1_dot_nps;
        self.observer.reset(state);
        self.diag = ControlDiagnostics::default();
    }

    fn update(
        &mut self,
        x: &PlantState,
        r: &Reference,
        dt_s: f64,
    ) -> Result<ControlInputs, ControlError> {
        let pp = &self.plant;
        let ChadcSettings {
            gains: ref g,
            switching,
            use_observer,
            min_thrust_n,
            max_roll_rad,
        } = self.settings;
        let (m, ix, iy, iz) = (pp.mass_kg, pp.ix_kgm2, pp.iy_kgm2, pp.iz_kgm2);
        let (u1, u1_dot) = (self.u1_n, self.u1_dot_nps);
        let (phi, psi) = (x.euler_rad.x, x.euler_rad.z);
        let (p, q, rr) = (x.rates_radps.x, x.rates_radps.y, x.rates_radps.z);

        if u1.abs() < min_thrust_n || phi.abs() > max_roll_rad || !u1.is_finite() {
            return Err(ControlError::Singular {
                u1_n: u1,
                phi_rad: phi,
            });
        }

        let d_hat = if use_observer {
            self.observer.estimate(x)
        } else {
            [0.0; N_DIST]
        };
        let d1 = Vector3::new(d_hat[0], d_hat[1], d_hat[2]);
        let (d_phi, d_theta, d_p, d_q, d_psi, d_r) =
            (d_hat[3], d_hat[4], d_hat[5], d_hat[6], d_hat[7], d_hat[8]);

        // Heading subsystem. Eq. 38-39: S_h = c_h e_h1 + e_h2 + d_hat4.
        let e_h1 = psi - r.yaw_rad;
        let e_h2 = rr - r.yaw_rate_radps;
        let s_h = g.c_h * e_h1 + e_h2 + d_psi;
        // Eq. 43 with J_b = 1 / I_z.
        let u2 = -iz
            * (g.c_h * (rr + d_psi - r.yaw_rate_radps) + d_r / iz - r.yaw_acc_radps2
                + g.k_hs * switching.apply(s_h)
                + g.k_h * s_h);

        // Position subsystem.
        let jp = JacobianPoint::new(&x.euler_rad, u1, m);
        let f1 = jp.f1(pp.gravity_mps2);
        let j_p = jp.j_p();
        let j_h = jp.j_h();
        // Estimated angle rates w = (p + d_phi, q + d_theta, r + d_psi) = x_e (Eq. 56).
        let w = Vector3::new(p + d_phi, q + d_theta, rr + d_psi);
        let v_p = Vector3::new(w.x, w.y, u1_dot); // x4 + B_d2 d_hat2
        // Eq. 48.
        let e_p1 = x.pos_m - r.pos_m;
        let e_p2 = x.vel_mps - r.vel_mps;
        let e_p3 = f1 + d1 / m - r.acc_mps2;
        let e_p4 = j_h * w.z + j_p * v_p - r.jerk_mps3;
        // Eq. 47.
        let s_p = e_p1 * g.c1 + e_p2 * g.c2 + e_p3 * g.c3 + e_p4;
        // Eq. 53: everything inside -(J_p J_a)^-1 ( ... ).
        let sw = Vector3::new(
            switching.apply(s_p.x),
            switching.apply(s_p.y),
            switching.apply(s_p.z),
        );
        let inner = e_p2 * g.c1
            + e_p3 * g.c2
            + e_p4 * g.c3
            + j_h * (u2 / iz + d_r / iz)
            + j_p * Vector3::new(d_p / ix, d_q / iy, 0.0)
            + jp.j_dot_term(&w, u1_dot)
            - r.snap_mps4
            + sw * g.k_ps
            + s_p * g.k_p;
        let j_a = Matrix3::new(0.0, 1.0 / ix, 0.0, 0.0, 0.0, 1.0 / iy, 1.0, 0.0, 0.0);
        let Some(inv) = (j_p * j_a).try_inverse() else {
            return Err(ControlError::Singular {
                u1_n: u1,
                phi_rad: phi,
            });
        };
        let u1_vec = -(inv * inner); // u1 = [U1'', U2, U3] (Eq. 14)
        let (u1_ddot, u_roll, u_pitch) = (u1_vec.x, u1_vec.y, u1_vec.z);
        if !(u1_ddot.is_finite() && u_roll.is_finite() && u_pitch.is_finite() && u2.is_finite()) {
            return Err(ControlError::Singular {
                u1_n: u1,
                phi_rad: phi,
            });
        }
        let out = [u1, u_roll, u_pitch, u2];

        // Advance the observer on the model f(x, u) (Eq. 16) and the dynamic extension.
        if use_observer {
            let f_y = [
                f1.x,
                f1.y,
                f1.z,
                p,
                q,
                u_roll / ix,
                u_pitch / iy,
                rr,
                u2 / iz,
            ];
            self.observer.step(x, &f_y, dt_s);
        }
        self.u1_n = u1 + u1_dot * dt_s + 0.5 * u1_ddot * dt_s * dt_s;
        self.u1_dot_nps = u1_dot + u1_ddot * dt_s;
        self.diag = ControlDiagnostics {
            d_hat,
            s_p,
            s_h,
            ..ControlDiagnostics::default()
        };
        Ok(out)
    }

    fn thrust_state(&self) -> (f64, f64) {
        (self.u1_n, self.u1_dot_nps)
    }

    fn diagnostics(&self) -> ControlDiagnostics {
        self.diag
    }

    fn kind(&self) -> ControllerKind {
        self.kind
    }

    fn same_law(&self, cfg: &ControllerConfig) -> bool {
        ChadcSettings::of(self.kind, cfg) == self.settings
    }
}
