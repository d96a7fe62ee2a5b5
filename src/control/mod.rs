//! Control: the disturbance observer (Eq. 30-37), CHADC (Eq. 38-53), the SMC and DOFL baselines
//! (docs/design.md 2.6-2.7) and our attitude sliding-mode law (`att_smc.rs`, with its
//! [`AttitudeTarget`]s) behind one small [`Controller`] interface, the list of laws and
//! [`build`] (`laws.rs`), and the reference trajectory generator that turns setpoint steps into
//! smooth references.
//!
//! Controllers are pure: they see the measured plant state, the reference and `dt`, never
//! sockets, tokio or the wall clock.

pub mod att_smc;
pub use att_smc::{AttSmc, AttSmcGains, AttitudeSmc};
pub mod attitude;
pub use attitude::{AttitudeTarget, AxisTarget};
pub mod chadc;
pub use chadc::{Chadc, Gains, Switching};
pub mod jacobians;
pub mod laws;
pub(crate) use laws::ctl_type_description;
pub use laws::{ControllerConfig, ControllerKind, UnknownController, build};
pub mod observer;
pub mod reference;

use nalgebra::Vector3;

use crate::plant::PlantState;

/// The desired trajectory at one instant, paper frame (NWU): position and its derivatives up to
/// the 4th (Eq. 48, 53) and heading up to the 2nd (Eq. 39, 43).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reference {
    /// `x_1d` (m).
    pub pos_m: Vector3<f64>,
    /// `x_1d'` (m/s).
    pub vel_mps: Vector3<f64>,
    /// `x_1d''` (m/s^2).
    pub acc_mps2: Vector3<f64>,
    /// `x_1d'''` (m/s^3).
    pub jerk_mps3: Vector3<f64>,
    /// `x_1d''''` (m/s^4).
    pub snap_mps4: Vector3<f64>,
    /// `x_5d = psi_d` (rad, paper frame).
    pub yaw_rad: f64,
    /// `psi_d'` (rad/s).
    pub yaw_rate_radps: f64,
    /// `psi_d''` (rad/s^2).
    pub yaw_acc_radps2: f64,
}

impl Reference {
    /// A constant setpoint: every derivative zero.
    pub fn hold(pos_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Reference {
            pos_m,
            yaw_rad,
            ..Default::default()
        }
    }
}

/// Everything a controller exposes about its last tick, for telemetry, logs and plots.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlDiagnostics {
    /// Observer estimates `d_hat = [d1 (3, N), d2 (2, rad/s), d3 (2, N m), d4 (rad/s), d5 (N m)]`
    /// in the order of Eq. 18 (all zero for SMC).
    pub d_hat: [f64; 9],
    /// Position sliding surfaces `S_p` (Eq. 47).
    pub s_p: Vector3<f64>,
    /// Heading sliding surface `S_h` (Eq. 38; for the attitude law its yaw surface).
    pub s_h: f64,
    /// The attitude law's roll, pitch and yaw surfaces (zero for the CHADC family).
    pub s_att: Vector3<f64>,
}

/// The output of one control tick: the commanded inputs `U = [U1 (N), U2, U3, U4 (N m)]`,
/// before rotor effectiveness, held over the next step.
pub type ControlInputs = [f64; 4];

/// Why a control law could not produce an output.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ControlError {
    /// `J_p J_a` is (near) singular: `U1 ~ 0` or `|phi| ~ 90 deg` (Eq. 55).
    #[error("J_p J_a is singular (U1 = {u1_n:.3} N, phi = {phi_rad:.3} rad; Eq. 55)")]
    Singular { u1_n: f64, phi_rad: f64 },
    /// The measured state or the law's output is not finite.
    #[error("the state or the control output is not finite")]
    NonFinite,
}

/// A control law. Implementations hold their own internal states (the dynamic extension's
/// `U1, U1'` and the observer's `z`).
pub trait Controller {
    /// (Re)engage from `state` with the thrust currently produced `u1_n` and its rate
    /// `u1_dot_nps`: the observer restarts with `d_hat = 0` (docs/design.md 2.3).
    fn reset(&mut self, state: &PlantState, u1_n: f64, u1_dot_nps: f64);

    /// One control tick of length `dt_s`: read the measured state and the reference, return the
    /// inputs to hold over the next step, and advance the internal states by `dt_s`.
    fn update(
        &mut self,
        state: &PlantState,
        reference: &Reference,
        dt_s: f64,
    ) -> Result<ControlInputs, ControlError>;

    /// The dynamic extension's thrust `U1` (N) and its rate `U1'` (N/s), as they are now.
    fn thrust_state(&self) -> (f64, f64);

    /// Estimates and sliding surfaces of the last tick.
    fn diagnostics(&self) -> ControlDiagnostics;

    /// Which law this is.
    fn kind(&self) -> ControllerKind;

    /// Whether `cfg` configures this law as it is (the same gains, switching and limits), so
    /// that [`build`]ing `self.kind()` from it would make the same law. A change elsewhere in
    /// `cfg` (another law's gains) leaves it `true`.
    fn same_law(&self, cfg: &ControllerConfig) -> bool;
}
