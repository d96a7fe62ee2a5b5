//! Manual control as PX4 has it: MANUAL_CONTROL taken as an RC source, the RC present / lost
//! state (COM_RC_LOSS_T), PX4's stick shaping (deadzone and expo), what the sticks ask for in
//! Position, Altitude, Stabilized and Acro. The RC-loss failsafe (NAV_RCL_ACT, COM_RCL_EXCEPT,
//! COM_FAIL_ACT_T) is one condition of [`super::failsafe`], beside data-link loss and the rest.
//!
//! Pure: time, the parameters and the measured vehicle are passed in; nothing here changes a
//! mode. The commander asks these functions what to do and does it through its one mode-change
//! path (`commander/manual_flight.rs`). The stick semantics are PX4's (docs/mavlink.md,
//! "Manual control"):
//!
//! | MANUAL_CONTROL | stick | range here |
//! |---|---|---|
//! | `x` / 1000 | pitch, forward + | -1..1 |
//! | `y` / 1000 | roll, right + | -1..1 |
//! | `z` / 1000 | throttle | 0..1, 0.5 centre |
//! | `r` / 1000 | yaw, clockwise + | -1..1 |
//!
//! Paper frame inside (NWU, FLU, heading `psi` counter-clockwise): a right yaw stick is a
//! negative `psi` rate, a forward pitch stick a positive paper pitch (nose down).

use nalgebra::{Vector2, Vector3};

use super::params::{Param, ParamTable};
use crate::control::AttitudeTarget;

/// Full-scale collective thrust as a multiple of the hover thrust: the normalised thrust of
/// MAVLink (and of the sticks) is `U1 / (2 m g)`, so hover is 0.5 (PX4's MPC_THR_HOVER default)
/// and telemetry's throttle uses the same scale.
pub const THRUST_FULL_SCALE_HOVERS: f64 = 2.0;
/// Altitude hold: climb rate per metre of height error (1/s).
pub const ALT_HOLD_K_Z: f64 = 1.0;
/// Altitude mode's vertical velocity loop gain (1/s).
pub const ALT_VEL_K_V: f64 = 4.0;
/// Altitude mode's vertical velocity integral gain (1/s^2), for thrust that is not quite
/// the hover thrust (a weak rotor, a vertical wind).
pub const ALT_VEL_K_I: f64 = 0.5;
/// Bound of that integral's acceleration (m/s^2).
pub const ALT_VEL_I_MAX: f64 = 3.0;
/// Gravity for the vertical loop's feed-forward (m/s^2; the paper's value; the integral takes
/// up a plant with another).
pub const GRAVITY_MPS2: f64 = 9.81;

/// The sticks, as PX4's `manual_control_setpoint` has them (throttle kept 0..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sticks {
    /// Pitch stick, forward positive (-1..1).
    pub pitch: f64,
    /// Roll stick, right positive (-1..1).
    pub roll: f64,
    /// Throttle stick (0..1, 0.5 centre).
    pub throttle: f64,
    /// Yaw stick, clockwise (right) positive (-1..1).
    pub yaw: f64,
    /// MANUAL_CONTROL `buttons` (reported, not acted on, as PX4).
    pub buttons: u16,
}

impl Sticks {
    /// Every stick centred, throttle at 0.5.
    pub const CENTRED: Sticks = Sticks {
        pitch: 0.0,
        roll: 0.0,
        throttle: 0.5,
        yaw: 0.0,
        buttons: 0,
    };

    /// From MANUAL_CONTROL's `x, y, z, r` (-1000..1000, `z` 0..1000 in PX4's convention).
    /// INT16_MAX marks an unused axis (centred); values out of range are clamped.
    pub fn from_raw(x: i16, y: i16, z: i16, r: i16, buttons: u16) -> Self {
        let axis = |v: i16, centre: f64, lo: f64| {
            if v == i16::MAX {
                centre
            } else {
                (f64::from(v) / 1000.0).clamp(lo, 1.0)
            }
        };
        Sticks {
            pitch: axis(x, 0.0, -1.0),
            roll: axis(y, 0.0, -1.0),
            throttle: axis(z, 0.5, 0.0),
            yaw: axis(r, 0.0, -1.0),
            buttons,
        }
    }

    /// The throttle zero-centred, -1..1, as PX4 (`z / 500 - 1`).
    pub fn throttle_centred(&self) -> f64 {
        2.0 * self.throttle - 1.0
    }
}

/// PX4's deadzone: 0 inside `|v| <= dz`, rescaled to reach +-1 at full stick outside.
pub fn deadzone(v: f64, dz: f64) -> f64 {
    let v = v.clamp(-1.0, 1.0);
    let dz = dz.clamp(0.0, 0.99);
    if v.abs() <= dz {
        0.0
    } else {
        (v - v.signum() * dz) / (1.0 - dz)
    }
}

/// PX4's expo: `(1 - e) v + e v^3`, `e` in 0..1 (0 linear).
pub fn expo(v: f64, e: f64) -> f64 {
    let v = v.clamp(-1.0, 1.0);
    let e = e.clamp(0.0, 1.0);
    (1.0 - e) * v + e * v * v * v
}

/// PX4's `expo_deadzone`: the expo of the deadzoned value.
pub fn expo_deadzone(v: f64, e: f64, dz: f64) -> f64 {
    expo(deadzone(v, dz), e)
}

/// The manual-control parameters, read once per use (PX4 names; README "Manual control").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualConfig {
    /// COM_RC_LOSS_T (µs).
    pub rc_loss_timeout_us: u64,
    /// COM_RC_IN_MODE.
    pub rc_in_mode: i32,
    /// NAV_RCL_ACT (the failsafe reads it too; 7 is the commander's plain switch to Hold).
    pub rcl_act: i32,
    /// MPC_HOLD_DZ.
    pub hold_dz: f64,
    /// MPC_XY_MAN_EXPO.
    pub xy_expo: f64,
    /// MPC_Z_MAN_EXPO.
    pub z_expo: f64,
    /// MPC_YAW_EXPO.
    pub yaw_expo: f64,
    /// MPC_MAN_TILT_MAX (rad).
    pub tilt_max_rad: f64,
    /// MPC_MAN_Y_MAX (rad/s).
    pub yaw_max_radps: f64,
    /// MC_YAWRATE_MAX (rad/s): the attitude-level modes' heading rate limit.
    pub att_yaw_max_radps: f64,
    /// MPC_VEL_MANUAL (m/s).
    pub vel_manual_mps: f64,
    /// MPC_Z_VEL_MAX_UP (m/s).
    pub climb_max_mps: f64,
    /// MPC_Z_VEL_MAX_DN (m/s).
    pub descent_max_mps: f64,
    /// MPC_ACC_UP_MAX (m/s^2).
    pub acc_up_mps2: f64,
    /// MPC_ACC_DOWN_MAX (m/s^2).
    pub acc_down_mps2: f64,
    /// MPC_MANTHR_MIN.
    pub manthr_min: f64,
    /// MPC_THR_HOVER.
    pub thr_hover: f64,
    /// MPC_THR_MIN.
    pub thr_min: f64,
    /// MPC_THR_MAX.
    pub thr_max: f64,
    /// MPC_THR_CURVE.
    pub thr_curve: i32,
    /// MC_ACRO_R_MAX, MC_ACRO_P_MAX, MC_ACRO_Y_MAX (rad/s).
    pub acro_max_radps: Vector3<f64>,
    /// MC_ACRO_EXPO (roll, pitch).
    pub acro_expo: f64,
    /// MC_ACRO_EXPO_Y.
    pub acro_expo_y: f64,
}

impl ManualConfig {
    /// From the parameter table.
    pub fn from_params(p: &ParamTable) -> Self {
        ManualConfig {
            rc_loss_timeout_us: (p.f(Param::ComRcLossT).max(0.0) * 1e6) as u64,
            rc_in_mode: p.i(Param::ComRcInMode),
            rcl_act: p.i(Param::NavRclAct),
            hold_dz: p.f(Param::MpcHoldDz),
            xy_expo: p.f(Param::MpcXyManExpo),
            z_expo: p.f(Param::MpcZManExpo),
            yaw_expo: p.f(Param::MpcYawExpo),
            tilt_max_rad: p.f(Param::MpcManTiltMax).to_radians(),
            yaw_max_radps: p.f(Param::MpcManYMax).to_radians(),
            att_yaw_max_radps: p.f(Param::McYawrateMax).to_radians(),
            vel_manual_mps: p.f(Param::MpcVelManual),
            climb_max_mps: p.f(Param::MpcZVelMaxUp),
            descent_max_mps: p.f(Param::MpcZVelMaxDn),
            acc_up_mps2: p.f(Param::MpcAccUpMax),
            acc_down_mps2: p.f(Param::MpcAccDownMax),
            manthr_min: p.f(Param::MpcManthrMin),
            thr_hover: p.f(Param::MpcThrHover),
            thr_min: p.f(Param::MpcThrMin),
            thr_max: p.f(Param::MpcThrMax),
            thr_curve: p.i(Param::MpcThrCurve),
            acro_max_radps: Vector3::new(
                p.f(Param::McAcroRMax),
                p.f(Param::McAcroPMax),
                p.f(Param::McAcroYMax),
            )
            .map(f64::to_radians),
            acro_expo: p.f(Param::McAcroExpo),
            acro_expo_y: p.f(Param::McAcroExpoY),
        }
    }

    /// Whether COM_RC_IN_MODE takes MANUAL_CONTROL (1, 2, 3 and the priority modes 5-8; not
    /// 0 "RC only", which this vehicle has no receiver for, nor 4 "disabled").
    pub fn mavlink_allowed(&self) -> bool {
        !matches!(self.rc_in_mode, 0 | 4)
    }

    /// The yaw stick as a heading rate (rad/s, paper frame: a right stick turns clockwise).
    pub fn yaw_rate(&self, s: &Sticks) -> f64 {
        -expo_deadzone(s.yaw, self.yaw_expo, self.hold_dz) * self.yaw_max_radps
    }

    /// The throttle stick as a climb rate (m/s, up positive): MPC_Z_VEL_MAX_UP above the centre,
    /// MPC_Z_VEL_MAX_DN below; 0 inside the deadzone.
    pub fn climb_rate(&self, s: &Sticks) -> f64 {
        let t = expo_deadzone(s.throttle_centred(), self.z_expo, self.hold_dz);
        if t >= 0.0 {
            t * self.climb_max_mps
        } else {
            t * self.descent_max_mps
        }
    }

    /// Stabilized's throttle curve (normalised thrust): MPC_THR_CURVE 0 puts the centre at
    /// MPC_THR_HOVER, linear from MPC_MANTHR_MIN below and up to MPC_THR_MAX above; 1 is
    /// linear from MPC_MANTHR_MIN to MPC_THR_MAX.
    pub fn stabilized_thrust(&self, s: &Sticks) -> f64 {
        let z = s.throttle.clamp(0.0, 1.0);
        let lo = self.manthr_min.min(self.thr_max);
        if self.thr_curve == 1 {
            lo + (self.thr_max - lo) * z
        } else {
            let hover = self.thr_hover.clamp(lo, self.thr_max);
            if z <= 0.5 {
                lo + (hover - lo) * 2.0 * z
            } else {
                hover + (self.thr_max - hover) * (2.0 * z - 1.0)
            }
        }
    }
}

/// The RC present / lost state from the MANUAL_CONTROL stream.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ManualControl {
    last: Option<(Sticks, u64)>,
    present: bool,
}

/// A change of the RC state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RcTransition {
    /// The stream started or came back.
    Regained,
    /// No MANUAL_CONTROL for COM_RC_LOSS_T.
    Lost,
}

impl ManualControl {
    /// Never seen.
    pub fn new() -> Self {
        Self::default()
    }

    /// Take the sticks of a MANUAL_CONTROL at `now_us`; false (ignored) when COM_RC_IN_MODE
    /// does not take MAVLink.
    pub fn receive(&mut self, sticks: Sticks, now_us: u64, cfg: &ManualConfig) -> bool {
        if !cfg.mavlink_allowed() {
            return false;
        }
        self.last = Some((sticks, now_us));
        true
    }

    /// Whether manual control is present at `now_us`: a MANUAL_CONTROL within COM_RC_LOSS_T
    /// and a COM_RC_IN_MODE that takes it.
    pub fn present_at(&self, now_us: u64, cfg: &ManualConfig) -> bool {
        cfg.mavlink_allowed()
            && self
                .last
                .is_some_and(|(_, t)| now_us.saturating_sub(t) <= cfg.rc_loss_timeout_us)
    }

    /// Advance the present / lost state to `now_us`; the transition, if any.
    pub fn update(&mut self, now_us: u64, cfg: &ManualConfig) -> Option<RcTransition> {
        let now = self.present_at(now_us, cfg);
        let was = std::mem::replace(&mut self.present, now);
        match (was, now) {
            (false, true) => Some(RcTransition::Regained),
            (true, false) => Some(RcTransition::Lost),
            _ => None,
        }
    }

    /// Present at the last [`ManualControl::update`].
    pub fn present(&self) -> bool {
        self.present
    }

    /// The last sticks received, and when (µs), whether or not they are fresh.
    pub fn last(&self) -> Option<(Sticks, u64)> {
        self.last
    }

    /// The sticks to fly on: the last ones while present, centred otherwise.
    pub fn sticks(&self) -> Sticks {
        match self.last {
            Some((s, _)) if self.present => s,
            _ => Sticks::CENTRED,
        }
    }
}

/// What Position mode's sticks ask for (paper frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionDemand {
    /// Horizontal velocity (m/s, NWU); `None` when both sticks are in the deadzone (hold).
    pub vel_xy_mps: Option<Vector2<f64>>,
    /// Climb rate (m/s, up); `None` inside the deadzone (hold the altitude).
    pub climb_mps: Option<f64>,
    /// Heading rate (rad/s, paper); `None` inside the deadzone (hold the heading).
    pub yaw_rate_radps: Option<f64>,
}

/// Position mode (PX4 MPC_POS_MODE 0, direct velocity): the pitch and roll sticks, shaped
/// by MPC_HOLD_DZ and MPC_XY_MAN_EXPO, times MPC_VEL_MANUAL, in the heading frame
/// (`yaw_rad`, paper); throttle and yaw as [`ManualConfig::climb_rate`] and
/// [`ManualConfig::yaw_rate`].
pub fn position_demand(s: &Sticks, c: &ManualConfig, yaw_rad: f64) -> PositionDemand {
    let fwd = expo_deadzone(s.pitch, c.xy_expo, c.hold_dz);
    let right = expo_deadzone(s.roll, c.xy_expo, c.hold_dz);
    let mut stick = Vector2::new(fwd, right);
    if stick.norm() > 1.0 {
        stick /= stick.norm();
    }
    let (sn, cs) = yaw_rad.sin_cos();
    // Forward is (cos psi, sin psi) in NWU, right is (sin psi, -cos psi).
    let v =
        Vector2::new(cs * stick.x + sn * stick.y, sn * stick.x - cs * stick.y) * c.vel_manual_mps;
    let climb = c.climb_rate(s);
    let yaw_rate = c.yaw_rate(s);
    PositionDemand {
        vel_xy_mps: (stick.norm() > 0.0).then_some(v),
        climb_mps: (climb != 0.0).then_some(climb),
        yaw_rate_radps: (yaw_rate != 0.0).then_some(yaw_rate),
    }
}

/// The manual modes flown on the attitude law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttitudeMode {
    /// ALTCTL: tilt from the sticks, climb rate from the throttle, altitude held at centre.
    Altitude,
    /// STABILIZED (and MANUAL): tilt from the sticks, thrust from the throttle curve.
    Stabilized,
    /// ACRO: body rates from the sticks, thrust from the throttle.
    Acro,
}

/// The measured vehicle, as the attitude modes need it (paper frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeInput {
    /// Height above home (m, up).
    pub height_m: f64,
    /// Vertical speed (m/s, up).
    pub climb_mps: f64,
    /// Heading `psi` (rad).
    pub yaw_rad: f64,
    /// The thrust that balances the weight (N).
    pub hover_thrust_n: f64,
    /// In ground contact (the vertical integral does not wind up).
    pub on_ground: bool,
}

/// State of the attitude-level manual modes: the heading setpoint the yaw stick moves, the
/// altitude held in Altitude mode and its velocity integral.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeModeState {
    yaw_sp_rad: f64,
    z_hold_m: Option<f64>,
    vz_integral_mps2: f64,
    climb_sp_mps: f64,
}

impl AttitudeModeState {
    /// Start at the vehicle's heading, with no altitude held yet.
    pub fn reset(&mut self, yaw_rad: f64) {
        *self = AttitudeModeState {
            yaw_sp_rad: yaw_rad,
            ..AttitudeModeState::default()
        };
    }

    /// The climb rate the mode asks for (m/s, up; the land detector's "descent intent"):
    /// Altitude's setpoint, in Stabilized and Acro a descent when the thrust is below hover.
    pub fn climb_setpoint_mps(&self) -> f64 {
        self.climb_sp_mps
    }

    /// The attitude target for `mode` this tick of `dt_s`.
    pub fn target(
        &mut self,
        mode: AttitudeMode,
        s: &Sticks,
        c: &ManualConfig,
        v: &AttitudeInput,
        dt_s: f64,
    ) -> AttitudeTarget {
        let full_n = THRUST_FULL_SCALE_HOVERS * v.hover_thrust_n;
        match mode {
            AttitudeMode::Acro => {
                let rates = Vector3::new(
                    expo(s.roll, c.acro_expo) * c.acro_max_radps.x,
                    // A forward stick is nose down: a positive FLU pitch rate.
                    expo(s.pitch, c.acro_expo) * c.acro_max_radps.y,
                    -expo(s.yaw, c.acro_expo_y) * c.acro_max_radps.z,
                );
                let thrust = s.throttle.clamp(0.0, c.thr_max);
                self.climb_sp_mps = descent_intent(thrust, c.thr_hover);
                self.yaw_sp_rad = v.yaw_rad;
                AttitudeTarget::body_rates(rates, thrust * full_n)
            }
            AttitudeMode::Stabilized => {
                let yaw_rate = (-s.yaw.clamp(-1.0, 1.0) * c.yaw_max_radps)
                    .clamp(-c.att_yaw_max_radps, c.att_yaw_max_radps);
                let (phi, theta) = self.tilt(s.roll, s.pitch, c.tilt_max_rad);
                let thrust = c.stabilized_thrust(s);
                self.climb_sp_mps = descent_intent(thrust, c.thr_hover);
                self.heading_target(phi, theta, yaw_rate, thrust * full_n, dt_s)
            }
            AttitudeMode::Altitude => {
                let roll = expo_deadzone(s.roll, c.xy_expo, c.hold_dz);
                let pitch = expo_deadzone(s.pitch, c.xy_expo, c.hold_dz);
                let (phi, theta) = self.tilt(roll, pitch, c.tilt_max_rad);
                let climb = c.climb_rate(s);
                let climb_sp = if climb != 0.0 {
                    self.z_hold_m = None;
                    climb
                } else {
                    let z = *self.z_hold_m.get_or_insert(v.height_m);
                    (ALT_HOLD_K_Z * (z - v.height_m)).clamp(-c.descent_max_mps, c.climb_max_mps)
                };
                let thrust_n = self.climb_thrust(climb_sp, phi, theta, c, v, dt_s);
                let yaw_rate = c
                    .yaw_rate(s)
                    .clamp(-c.att_yaw_max_radps, c.att_yaw_max_radps);
                self.heading_target(phi, theta, yaw_rate, thrust_n, dt_s)
            }
        }
    }

    /// Level at the heading setpoint, climbing at `climb_sp_mps` (m/s, up) on Altitude mode's
    /// vertical loop ([`Self::climb_thrust`]): PX4's Descend with a vertical velocity.
    pub fn level_climb_target(
        &mut self,
        climb_sp_mps: f64,
        c: &ManualConfig,
        v: &AttitudeInput,
        dt_s: f64,
    ) -> AttitudeTarget {
        let thrust_n = self.climb_thrust(climb_sp_mps, 0.0, 0.0, c, v, dt_s);
        self.heading_target(0.0, 0.0, 0.0, thrust_n, dt_s)
    }

    /// Level at the heading setpoint with a fixed collective thrust (N); `climb_intent_mps` is
    /// what [`Self::climb_setpoint_mps`] says (the land detector's descent intent).
    pub fn level_thrust_target(
        &mut self,
        thrust_n: f64,
        climb_intent_mps: f64,
        dt_s: f64,
    ) -> AttitudeTarget {
        self.climb_sp_mps = climb_intent_mps;
        self.heading_target(0.0, 0.0, 0.0, thrust_n, dt_s)
    }

    /// The vertical velocity loop (Altitude mode, Descend): the collective thrust (N) that flies
    /// the climb setpoint `climb_sp_mps` (m/s, up) at the tilt `(phi, theta)`, hover thrust fed
    /// forward, its integral advanced by `dt_s` (not wound up in ground contact).
    fn climb_thrust(
        &mut self,
        climb_sp_mps: f64,
        phi: f64,
        theta: f64,
        c: &ManualConfig,
        v: &AttitudeInput,
        dt_s: f64,
    ) -> f64 {
        self.climb_sp_mps = climb_sp_mps;
        let e = climb_sp_mps - v.climb_mps;
        if !v.on_ground {
            self.vz_integral_mps2 = (self.vz_integral_mps2 + ALT_VEL_K_I * e * dt_s)
                .clamp(-ALT_VEL_I_MAX, ALT_VEL_I_MAX);
        } else {
            self.vz_integral_mps2 = self.vz_integral_mps2.min(0.0);
        }
        let a = (ALT_VEL_K_V * e + self.vz_integral_mps2).clamp(-c.acc_down_mps2, c.acc_up_mps2);
        let full_n = THRUST_FULL_SCALE_HOVERS * v.hover_thrust_n;
        let tilt_cos = (phi.cos() * theta.cos()).max(0.3);
        (v.hover_thrust_n * (1.0 + a / GRAVITY_MPS2) / tilt_cos).clamp(0.0, c.thr_max * full_n)
    }

    /// Roll and pitch (paper) from stick values, each scaled to MPC_MAN_TILT_MAX, the tilt
    /// vector's length limited to it.
    fn tilt(&self, roll: f64, pitch: f64, tilt_max_rad: f64) -> (f64, f64) {
        let mut t = Vector2::new(roll.clamp(-1.0, 1.0), pitch.clamp(-1.0, 1.0));
        if t.norm() > 1.0 {
            t /= t.norm();
        }
        (t.x * tilt_max_rad, t.y * tilt_max_rad)
    }

    /// An attitude at the heading setpoint, the yaw rate moving the setpoint and fed forward.
    fn heading_target(
        &mut self,
        phi: f64,
        theta: f64,
        yaw_rate: f64,
        thrust_n: f64,
        dt_s: f64,
    ) -> AttitudeTarget {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.yaw_sp_rad = crate::control::reference::wrap_pi(self.yaw_sp_rad + yaw_rate * dt_s);
        }
        let mut t = AttitudeTarget::euler(phi, theta, self.yaw_sp_rad, thrust_n);
        if yaw_rate != 0.0 {
            t.body_rates_radps[2] = Some(yaw_rate);
        }
        t
    }
}

/// A climb setpoint that says "descending" when the thrust is below hover (m/s), for the land
/// detector in the manual-thrust modes.
fn descent_intent(thrust: f64, hover: f64) -> f64 {
    if thrust < 0.9 * hover { -1.0 } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ManualConfig {
        ManualConfig::from_params(&ParamTable::new())
    }

    #[test]
    fn raw_manual_control_maps_to_px4_sticks() {
        let s = Sticks::from_raw(500, -250, 1000, -1000, 3);
        assert_eq!(
            (s.pitch, s.roll, s.throttle, s.yaw),
            (0.5, -0.25, 1.0, -1.0)
        );
        assert_eq!(s.buttons, 3);
        assert_eq!(s.throttle_centred(), 1.0);
        // Out of range clamps; a negative z (the -1000..1000 convention) is throttle 0.
        let s = Sticks::from_raw(2000, 0, -500, 0, 0);
        assert_eq!((s.pitch, s.throttle), (1.0, 0.0));
        // INT16_MAX: the axis is unused, centred.
        let s = Sticks::from_raw(i16::MAX, i16::MAX, i16::MAX, i16::MAX, 0);
        assert_eq!(s, Sticks::CENTRED);
    }

    #[test]
    fn deadzone_and_expo_are_px4_s() {
        assert_eq!(deadzone(0.1, 0.1), 0.0);
        assert!((deadzone(0.55, 0.1) - 0.5).abs() < 1e-12);
        assert!((deadzone(-1.0, 0.1) + 1.0).abs() < 1e-12);
        assert!((expo(0.5, 0.6) - (0.4 * 0.5 + 0.6 * 0.125)).abs() < 1e-12);
        assert_eq!(expo(1.0, 0.6), 1.0);
        assert_eq!(expo(0.3, 0.0), 0.3);
        assert!((expo_deadzone(-0.55, 0.6, 0.1) + (0.4 * 0.5 + 0.6 * 0.125)).abs() < 1e-12);
    }

    #[test]
    fn the_parameters_have_px4_s_defaults() {
        let c = cfg();
        assert_eq!(c.rc_loss_timeout_us, 500_000);
        assert!((c.hold_dz - 0.1).abs() < 1e-6);
        assert!((c.xy_expo - 0.6).abs() < 1e-6 && (c.z_expo - 0.6).abs() < 1e-6);
        assert!((c.yaw_expo - 0.6).abs() < 1e-6);
        assert!((c.tilt_max_rad - 35f64.to_radians()).abs() < 1e-6);
        assert!((c.yaw_max_radps - 150f64.to_radians()).abs() < 1e-5);
        assert_eq!(
            (c.vel_manual_mps, c.climb_max_mps, c.descent_max_mps),
            (10.0, 3.0, 1.5)
        );
        assert_eq!((c.rcl_act, c.rc_in_mode), (2, 1));
    }

    #[test]
    fn position_sticks_are_velocity_in_the_heading_frame_and_centre_holds() {
        let c = cfg();
        let d = position_demand(&Sticks::CENTRED, &c, 0.3);
        assert_eq!(d.vel_xy_mps, None);
        assert_eq!(d.climb_mps, None);
        assert_eq!(d.yaw_rate_radps, None);
        // Full forward heading north: 10 m/s north.
        let fwd = Sticks {
            pitch: 1.0,
            ..Sticks::CENTRED
        };
        let v = position_demand(&fwd, &c, 0.0)
            .vel_xy_mps
            .unwrap_or_default();
        assert!((v - Vector2::new(10.0, 0.0)).norm() < 1e-9);
        // Heading west (psi = +90 deg in NWU), full right stick is north.
        let right = Sticks {
            roll: 1.0,
            ..Sticks::CENTRED
        };
        let v = position_demand(&right, &c, std::f64::consts::FRAC_PI_2)
            .vel_xy_mps
            .unwrap_or_default();
        assert!((v - Vector2::new(10.0, 0.0)).norm() < 1e-9, "{v:?}");
        // Half stick: deadzone then expo (0.6): 0.4 * 0.444 + 0.6 * 0.444^3 of 10 m/s.
        let half = Sticks {
            pitch: 0.5,
            ..Sticks::CENTRED
        };
        let v = position_demand(&half, &c, 0.0)
            .vel_xy_mps
            .unwrap_or_default();
        let u = 0.4 / 0.9;
        assert!((v.x - 10.0 * (0.4 * u + 0.6 * u * u * u)).abs() < 1e-5);
        // Throttle full: MPC_Z_VEL_MAX_UP; zero: MPC_Z_VEL_MAX_DN down; inside the deadzone: hold.
        let up = Sticks {
            throttle: 1.0,
            ..Sticks::CENTRED
        };
        assert_eq!(position_demand(&up, &c, 0.0).climb_mps, Some(3.0));
        let down = Sticks {
            throttle: 0.0,
            ..Sticks::CENTRED
        };
        assert_eq!(position_demand(&down, &c, 0.0).climb_mps, Some(-1.5));
        let near = Sticks {
            throttle: 0.54,
            ..Sticks::CENTRED
        };
        assert_eq!(position_demand(&near, &c, 0.0).climb_mps, None);
        // A right yaw stick turns clockwise: a negative paper heading rate, MPC_MAN_Y_MAX at full.
        let yaw = Sticks {
            yaw: 1.0,
            ..Sticks::CENTRED
        };
        let r = position_demand(&yaw, &c, 0.0)
            .yaw_rate_radps
            .unwrap_or_default();
        assert!((r + 150f64.to_radians()).abs() < 1e-9);
    }

    #[test]
    fn stabilized_thrust_curve_puts_hover_at_the_centre() {
        let c = cfg();
        let t = |z: f64| {
            c.stabilized_thrust(&Sticks {
                throttle: z,
                ..Sticks::CENTRED
            })
        };
        assert!((t(0.0) - 0.08).abs() < 1e-6);
        assert!((t(0.5) - 0.5).abs() < 1e-6);
        assert!((t(1.0) - 1.0).abs() < 1e-6);
        assert!((t(0.25) - 0.29).abs() < 1e-6);
        let linear = ManualConfig { thr_curve: 1, ..c };
        let z = Sticks {
            throttle: 0.5,
            ..Sticks::CENTRED
        };
        assert!((linear.stabilized_thrust(&z) - 0.54).abs() < 1e-6);
    }

    fn input(height_m: f64, climb_mps: f64) -> AttitudeInput {
        AttitudeInput {
            height_m,
            climb_mps,
            yaw_rad: 0.0,
            hover_thrust_n: 10.0,
            on_ground: false,
        }
    }

    #[test]
    fn stabilized_and_acro_sticks_are_tilt_and_rates() {
        let c = cfg();
        let mut st = AttitudeModeState::default();
        st.reset(0.0);
        let s = Sticks {
            pitch: 1.0,
            roll: -0.5,
            ..Sticks::CENTRED
        };
        let t = st.target(AttitudeMode::Stabilized, &s, &c, &input(5.0, 0.0), 0.001);
        let (phi, theta, psi) = t
            .attitude
            .map(|q| q.euler_angles())
            .unwrap_or((9.0, 9.0, 9.0));
        // The tilt vector (-0.5, 1) is limited to length 1 of MPC_MAN_TILT_MAX.
        let n = (1.25f64).sqrt();
        assert!((phi + 0.5 / n * c.tilt_max_rad).abs() < 1e-9, "{phi}");
        assert!((theta - 1.0 / n * c.tilt_max_rad).abs() < 1e-9, "{theta}");
        assert!(psi.abs() < 1e-9);
        assert_eq!(t.thrust_n, Some(10.0), "centre throttle: hover");
        // The yaw stick moves the heading setpoint at MPC_MAN_Y_MAX, clockwise ...
        let yaw = Sticks {
            yaw: 1.0,
            ..Sticks::CENTRED
        };
        let mut t = st.target(AttitudeMode::Stabilized, &yaw, &c, &input(5.0, 0.0), 0.001);
        for _ in 0..99 {
            t = st.target(AttitudeMode::Stabilized, &yaw, &c, &input(5.0, 0.0), 0.001);
        }
        // ... limited to MC_YAWRATE_MAX.
        let psi = t.attitude.map(|q| q.euler_angles().2).unwrap_or(9.0);
        assert!((psi + 0.1 * c.att_yaw_max_radps).abs() < 1e-9, "{psi}");
        assert_eq!(t.body_rates_radps[2], Some(-c.att_yaw_max_radps));
        // Acro: full sticks are MC_ACRO_*_MAX; FLU signs.
        let a = Sticks {
            pitch: 1.0,
            roll: 1.0,
            yaw: 1.0,
            throttle: 0.7,
            buttons: 0,
        };
        let t = st.target(AttitudeMode::Acro, &a, &c, &input(5.0, 0.0), 0.001);
        assert!(t.attitude.is_none());
        let r = t.body_rates_radps.map(|v| v.unwrap_or(f64::NAN));
        let m = 100f64.to_radians();
        assert!((r[0] - m).abs() < 1e-9 && (r[1] - m).abs() < 1e-9 && (r[2] + m).abs() < 1e-9);
        assert!((t.thrust_n.unwrap_or_default() - 0.7 * 20.0).abs() < 1e-9);
    }

    #[test]
    fn altitude_mode_holds_the_height_at_centre_and_climbs_on_the_stick() {
        let c = cfg();
        let mut st = AttitudeModeState::default();
        st.reset(0.0);
        // Centre at 5 m, at rest: hover thrust, and the held height is 5 m.
        let t = st.target(
            AttitudeMode::Altitude,
            &Sticks::CENTRED,
            &c,
            &input(5.0, 0.0),
            0.001,
        );
        assert!((t.thrust_n.unwrap_or_default() - 10.0).abs() < 1e-6);
        // Sunk to 4 m: climbs back (climb setpoint 1 m/s, more thrust).
        let t = st.target(
            AttitudeMode::Altitude,
            &Sticks::CENTRED,
            &c,
            &input(4.0, 0.0),
            0.001,
        );
        assert!((st.climb_setpoint_mps() - 1.0).abs() < 1e-9);
        assert!(t.thrust_n.unwrap_or_default() > 10.0);
        // Full throttle: climb at MPC_Z_VEL_MAX_UP, the held height forgotten.
        let up = Sticks {
            throttle: 1.0,
            ..Sticks::CENTRED
        };
        st.target(AttitudeMode::Altitude, &up, &c, &input(4.0, 0.0), 0.001);
        assert_eq!(st.climb_setpoint_mps(), 3.0);
        st.target(
            AttitudeMode::Altitude,
            &Sticks::CENTRED,
            &c,
            &input(8.0, 0.0),
            0.001,
        );
        assert!(st.climb_setpoint_mps().abs() < 1e-9, "holds the new height");
        // Tilted, the thrust is raised so its vertical part still balances the weight.
        let fwd = Sticks {
            pitch: 1.0,
            ..Sticks::CENTRED
        };
        let mut st = AttitudeModeState::default();
        let t = st.target(AttitudeMode::Altitude, &fwd, &c, &input(5.0, 0.0), 0.001);
        let want = 10.0 / c.tilt_max_rad.cos();
        assert!((t.thrust_n.unwrap_or_default() - want).abs() < 1e-6);
    }

    #[test]
    fn rc_state_follows_the_loss_timeout_and_com_rc_in_mode() {
        let c = cfg();
        let mut m = ManualControl::new();
        assert_eq!(m.update(0, &c), None);
        assert!(!m.present());
        assert_eq!(m.sticks(), Sticks::CENTRED);
        let fwd = Sticks {
            pitch: 0.5,
            ..Sticks::CENTRED
        };
        assert!(m.receive(fwd, 1_000_000, &c));
        assert_eq!(m.update(1_000_000, &c), Some(RcTransition::Regained));
        assert_eq!(m.sticks(), fwd);
        assert_eq!(m.update(1_500_000, &c), None, "0.5 s: still present");
        assert_eq!(m.update(1_500_001, &c), Some(RcTransition::Lost));
        assert_eq!(m.sticks(), Sticks::CENTRED, "lost: centred");
        // COM_RC_IN_MODE 4 (disabled) and 0 (RC only) ignore MANUAL_CONTROL.
        for mode in [0, 4] {
            let off = ManualConfig {
                rc_in_mode: mode,
                ..c
            };
            let mut m = ManualControl::new();
            assert!(!m.receive(fwd, 0, &off));
            assert!(!m.present_at(0, &off));
        }
    }
}
