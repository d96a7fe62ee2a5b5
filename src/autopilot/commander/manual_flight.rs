//! The commander's side of manual control and offboard attitude: taking MANUAL_CONTROL and
//! SET_ATTITUDE_TARGET, the RC state's texts each step,
//! the stick modes' entry rule and takeoff, Position mode's reference from the sticks and the
//! attitude targets of Altitude, Stabilized, Manual, Acro and offboard attitude. The logic is in
//! [`crate::autopilot::manual`] and [`crate::autopilot::offboard`]; this file applies it.

use nalgebra::{UnitQuaternion, Vector3};

use super::{Autopilot, VehicleView};
use crate::autopilot::command::{AttitudeSetpoint, CommandOutcome};
use crate::autopilot::events::Severity;
use crate::autopilot::manual::{
    AttitudeInput, AttitudeMode, ManualConfig, RcTransition, Sticks, position_demand,
};
use crate::autopilot::mode::FlightMode;
use crate::autopilot::mode_state::{Entry, ModeState, StickMode};
use crate::autopilot::params::{Param, ParamTable};
use crate::control::AttitudeTarget;
use crate::control::reference::wrap_pi;

/// Position mode holds the altitude with this climb rate per metre of error (1/s) while the
/// horizontal sticks move it.
const POS_ALT_HOLD_K: f64 = 1.0;

impl Autopilot {
    /// Whether manual control is present now.
    pub fn manual_control_present(&self) -> bool {
        self.manual.present()
    }

    /// The last sticks received and their time (µs), for RC_CHANNELS.
    pub fn manual_sticks(&self) -> Option<(Sticks, u64)> {
        self.manual.last()
    }

    /// MANUAL_CONTROL. Its presence counts from now (a mode switch right after it is taken).
    pub(super) fn manual_input(&mut self, sticks: Sticks, params: &ParamTable) -> CommandOutcome {
        let cfg = ManualConfig::from_params(params);
        if !self.manual.receive(sticks, self.now_us(), &cfg) {
            return CommandOutcome::denied(
                "Manual control ignored: COM_RC_IN_MODE takes no MAVLink",
            );
        }
        self.rc_transition(self.now_us(), &cfg);
        CommandOutcome::ACCEPTED
    }

    /// SET_ATTITUDE_TARGET.
    pub(super) fn offboard_attitude(&mut self, sp: AttitudeSetpoint) -> CommandOutcome {
        let now = self.now_us();
        match self.offboard.receive_attitude(&sp, &self.view, now) {
            Ok(_) => CommandOutcome::ACCEPTED,
            Err(refusal) => {
                if refusal.announce {
                    self.say(Severity::Warning, refusal.reason);
                }
                CommandOutcome::denied(refusal.reason)
            }
        }
    }

    fn rc_transition(&mut self, now_us: u64, cfg: &ManualConfig) -> Option<RcTransition> {
        let t = self.manual.update(now_us, cfg);
        match t {
            Some(RcTransition::Lost) => self.say(Severity::Critical, "Manual control lost"),
            Some(RcTransition::Regained) => self.say(Severity::Info, "Manual control regained"),
            None => {}
        }
        t
    }

    /// A stick mode needs manual control (PX4's mode requirement).
    pub(super) fn manual_mode_refusal(
        &self,
        mode: FlightMode,
        params: &ParamTable,
    ) -> Option<CommandOutcome> {
        let cfg = ManualConfig::from_params(params);
        (mode.needs_manual_control() && !self.manual.present_at(self.now_us(), &cfg)).then(|| {
            CommandOutcome::rejected(
                "Mode rejected: no manual control (stream MANUAL_CONTROL first; COM_RC_IN_MODE)",
            )
        })
    }

    /// Every step: the RC present / lost state. The RC-loss failsafe itself is one condition of
    /// [`crate::autopilot::failsafe`] (applied in `step_safety`); NAV_RCL_ACT 7 is no failsafe:
    /// the loss switches to Hold as a plain mode change, as PX4 does.
    pub(super) fn step_manual(&mut self, view: &VehicleView, params: &ParamTable) {
        let cfg = ManualConfig::from_params(params);
        let lost = self.rc_transition(view.time_us, &cfg) == Some(RcTransition::Lost);
        if lost
            && self.armed
            && cfg.rcl_act == 7
            && cfg.rc_in_mode != 4
            && self.mode() != FlightMode::Hold
        {
            self.change_mode(ModeState::Hold, Entry::Fresh, None);
        }
    }

    /// Whether a stick mode wants to leave the ground: a climb stick in Position and Altitude,
    /// at least hover thrust in Stabilized, Manual and Acro.
    pub(super) fn manual_wants_takeoff(&self, params: &ParamTable) -> bool {
        if !self.manual.present() {
            return false;
        }
        let cfg = ManualConfig::from_params(params);
        let s = self.manual.sticks();
        match self.mode.state() {
            ModeState::Position | ModeState::Stick(StickMode::Altitude) => cfg.climb_rate(&s) > 0.0,
            ModeState::Stick(StickMode::Acro) => s.throttle >= cfg.thr_hover,
            ModeState::Stick(_) => cfg.stabilized_thrust(&s) >= cfg.thr_hover,
            _ => false,
        }
    }

    /// Position mode in the air: the sticks move the reference ([`position_demand`]); centred,
    /// it brakes and holds the position, altitude and heading.
    pub(super) fn step_position_sticks(&mut self, params: &ParamTable) {
        let cfg = ManualConfig::from_params(params);
        let s = self.manual.sticks();
        let r = self.refgen.current();
        let d = position_demand(&s, &cfg, r.yaw_rad);
        if d.vel_xy_mps.is_none() && d.climb_mps.is_none() {
            if self.refgen.position_target().is_none() {
                // Stop where the reference itself (not its carrot, which runs ahead of it by the
                // smoothing lag) can stop.
                let l = self.refgen.limits();
                let a = l.acc_xy_mps2.min(l.acc_up_mps2).min(l.acc_down_mps2);
                let v = r.vel_mps;
                self.refgen
                    .set_position_target(r.pos_m + v * (v.norm() / (2.0 * a)));
            }
        } else {
            let climb = d.climb_mps.unwrap_or_else(|| {
                let z = *self.position_z_hold_m.get_or_insert(r.pos_m.z);
                (POS_ALT_HOLD_K * (z - r.pos_m.z)).clamp(-cfg.descent_max_mps, cfg.climb_max_mps)
            });
            if d.climb_mps.is_some() {
                self.position_z_hold_m = None;
            }
            let v = d.vel_xy_mps.unwrap_or_default();
            self.refgen
                .set_velocity_target(Vector3::new(v.x, v.y, climb));
        }
        if d.vel_xy_mps.is_none() && d.climb_mps.is_none() {
            self.position_z_hold_m = None;
        }
        match d.yaw_rate_radps {
            Some(rate) => self.refgen.set_yaw_rate(rate),
            None => {
                let y = self.refgen.yaw_target();
                self.refgen.set_yaw_target(y);
            }
        }
    }

    /// The attitude target of a stick mode this tick.
    pub(super) fn stick_target(
        &mut self,
        mode: StickMode,
        view: &VehicleView,
        params: &ParamTable,
        dt_s: f64,
    ) -> AttitudeTarget {
        let cfg = ManualConfig::from_params(params);
        let s = self.manual.sticks();
        let kind = match mode {
            StickMode::Altitude => AttitudeMode::Altitude,
            StickMode::Stabilized | StickMode::Manual => AttitudeMode::Stabilized,
            StickMode::Acro => AttitudeMode::Acro,
        };
        let input = attitude_input(view);
        let t = self.stick_state.target(kind, &s, &cfg, &input, dt_s);
        self.attitude_climb_sp_mps = Some(self.stick_state.climb_setpoint_mps());
        t
    }

    /// Offboard with an attitude-level setpoint in force: its target, the heading slewed to it at
    /// no more than MC_YAWRATE_MAX (a heading step flown at once asks for more yaw moment than
    /// the rotors have next to the tilt, as PX4 limits the yaw rate of its attitude loop).
    pub(super) fn offboard_attitude_target(
        &mut self,
        view: &VehicleView,
        params: &ParamTable,
        dt_s: f64,
    ) -> Option<AttitudeTarget> {
        let mut t = self.offboard.attitude_target()?;
        match t.attitude {
            Some(q) => {
                let (phi, theta, psi) = q.euler_angles();
                let max = params.f(Param::McYawrateMax).to_radians() * dt_s.max(0.0);
                let cur = self.offboard_yaw_sp_rad.unwrap_or(view.yaw_rad);
                let e = wrap_pi(psi - cur);
                let step = e.clamp(-max, max);
                let yaw = wrap_pi(cur + step);
                self.offboard_yaw_sp_rad = Some(yaw);
                t.attitude = Some(UnitQuaternion::from_euler_angles(phi, theta, yaw));
                if e.abs() > max && dt_s > 0.0 {
                    t.body_rates_radps[2] = Some(step / dt_s);
                }
            }
            None => self.offboard_yaw_sp_rad = None,
        }
        // Descent intent for the land detector: thrust below hover.
        let below = t.thrust_n.is_some_and(|u| u < 0.9 * view.hover_thrust_n);
        self.attitude_climb_sp_mps = Some(if below { -1.0 } else { 0.0 });
        Some(t)
    }

    /// After an airborne step: when the attitude law flew the last step and the reference
    /// generator flies this one, the generator restarts at the vehicle and the mode enters again
    /// (its target from where the vehicle is, not from the stale reference).
    pub(super) fn sync_reference(&mut self, attitude_now: bool, view: &VehicleView) {
        if self.attitude_level && !attitude_now {
            // At the vehicle's velocity: a reference at rest under a moving vehicle asks the
            // position law for a full stop at once.
            self.refgen
                .reset_moving(view.pos_m, view.vel_mps, view.yaw_rad);
            self.mode.reenter();
        }
        if !attitude_now {
            self.attitude_climb_sp_mps = None;
            self.offboard_yaw_sp_rad = None;
        }
        self.attitude_level = attitude_now;
    }
}

/// What the attitude law's vertical loop reads of the vehicle.
pub(super) fn attitude_input(view: &VehicleView) -> AttitudeInput {
    AttitudeInput {
        height_m: view.pos_m.z,
        climb_mps: view.vel_mps.z,
        yaw_rad: view.yaw_rad,
        hover_thrust_n: view.hover_thrust_n,
        on_ground: view.on_ground,
    }
}
