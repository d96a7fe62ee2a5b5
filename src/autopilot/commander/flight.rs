//! What each mode does in the air: the target it sets on entry, its reference limits, whether
//! it wants to leave the ground, and its step (Takeoff's completion, Return's phases, the
//! landing descent, the offboard stream's loss, the mission's setpoints).

use nalgebra::Vector3;

use super::manual_flight::attitude_input;
use super::{
    Autopilot, DriveRequest, LAND_SLOW_HEIGHT_M, LIFTOFF_CLEARANCE_M, TAKEOFF_DONE_TOLERANCE_M,
    VehicleView,
};
use crate::autopilot::events::{AutopilotEvent, Severity};
use crate::autopilot::manual::{ManualConfig, THRUST_FULL_SCALE_HOVERS};
use crate::autopilot::mission_exec::{EndAction, ExecEvent, SetpointKind, VehicleSnapshot};
use crate::autopilot::mode_state::{Entry, ModeState};
use crate::autopilot::nav_failsafe::Fallback;
use crate::autopilot::params::{Param, ParamTable};
use crate::control::AttitudeTarget;
use crate::control::reference::{PassThrough, ReferenceLimits};
use crate::frames;

/// Descend without a vertical velocity: PX4's constant downward acceleration (m/s^2) of
/// FlightTaskDescend's "crash landing", flown as the thrust `hover (1 - a / g)` (0.97 of hover).
pub const DESCEND_BLIND_ACC_MPS2: f64 = 0.3;

/// Whether the estimator's vertical velocity is valid (always, without an estimator).
fn vertical_velocity_valid(view: &VehicleView) -> bool {
    !view.nav.known || view.nav.flags.velocity_vert
}

impl Autopilot {
    /// Set the reference target for the current mode, on entering it in the air.
    fn enter_mode_airborne(&mut self, params: &ParamTable) {
        match *self.mode.state() {
            ModeState::Hold if self.liftoff_hold_m.is_some() => {
                // Hold asked for in the spool-up: finish the takeoff, then hold.
                let h = self.liftoff_hold_m.take().unwrap_or(0.0);
                let here = self.refgen.braking_point();
                self.refgen
                    .set_position_target(Vector3::new(here.x, here.y, h.max(here.z)));
            }
            ModeState::Position | ModeState::Hold => {
                self.position_z_hold_m = None;
                self.refgen.brake()
            }
            ModeState::Stick(_) => self.stick_state.reset(self.view.yaw_rad),
            ModeState::Mission(_)
            | ModeState::Land
            | ModeState::FollowTarget
            | ModeState::Orbit(_) => {}
            ModeState::Takeoff(t) => {
                let here = self.refgen.braking_point();
                self.refgen
                    .set_position_target(Vector3::new(here.x, here.y, t.height_m));
            }
            ModeState::Return(_) => self.enter_return(params),
            ModeState::Offboard => {
                if let Some(o) = self.offboard.last() {
                    o.apply(&mut self.refgen);
                }
            }
        }
    }

    /// Reference limits for the current mode.
    pub(super) fn limits(&self, params: &ParamTable) -> ReferenceLimits {
        let vmax = params.f(Param::MpcXyVelMax);
        let auto_xy = self
            .speed_xy_override_mps
            .unwrap_or(params.f(Param::MpcXyCruise))
            .min(vmax);
        let up_max = params.f(Param::MpcZVelMaxUp);
        let dn_max = params.f(Param::MpcZVelMaxDn);
        let (vel_xy, vel_up) = match self.mode.state() {
            ModeState::Offboard | ModeState::FollowTarget => (vmax, up_max),
            ModeState::Position => (params.f(Param::MpcVelManual).min(vmax), up_max),
            ModeState::Mission(m) => (
                m.setpoint
                    .map(|sp| sp.speed_mps)
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .unwrap_or(auto_xy)
                    .min(vmax),
                up_max,
            ),
            ModeState::Takeoff(_) => (auto_xy, params.f(Param::MpcTkoSpeed).min(up_max)),
            // The approach at cruise speed; circling, room for the orbit's speed and its radial
            // correction.
            ModeState::Orbit(o) => match o.phase {
                crate::autopilot::orbit::Phase::Approach { .. } => (auto_xy, up_max),
                crate::autopilot::orbit::Phase::Circling => (
                    (o.speed_mps + 1.0).max(auto_xy).min(vmax.max(o.speed_mps)),
                    up_max,
                ),
            },
            _ => (
                auto_xy,
                self.climb_override_mps.unwrap_or(up_max).min(up_max),
            ),
        };
        let position_mode = matches!(self.mode.state(), ModeState::Position);
        // Follow-me as agile as Position mode: PX4's follow task hands its setpoints to the
        // position controller unsmoothed, so the vehicle keeps up with a target reported once a
        // second; under the auto modes' MPC_ACC_HOR and MPC_JERK_AUTO it lagged its setpoint in
        // PX4's straight-line follow test by a median 10.9 m, now 3.2 m (`runner::follow_line`).
        let agile = position_mode || matches!(self.mode.state(), ModeState::FollowTarget);
        ReferenceLimits {
            vel_xy_mps: vel_xy,
            vel_up_mps: vel_up,
            vel_down_mps: self.descent_override_mps.unwrap_or(dn_max).min(dn_max),
            acc_xy_mps2: if agile {
                params.f(Param::MpcAccHorMax)
            } else {
                params.f(Param::MpcAccHor)
            },
            acc_up_mps2: params.f(Param::MpcAccUpMax),
            acc_down_mps2: params.f(Param::MpcAccDownMax),
            // Position mode: MPC_JERK_MAX, doubled because the generator's jerk bound is for a full
            // acceleration reversal and a stick released is a step of half that
            // (`commander/manual_flight.rs`).
            jerk_mps3: if agile {
                2.0 * params.f(Param::MpcJerkMax)
            } else {
                params.f(Param::MpcJerkAuto)
            },
            yaw_rate_radps: match self.mode.state() {
                _ if position_mode => params.f(Param::MpcManYMax),
                // Offboard follows a commanded yaw rate up to the rate controller's limit.
                ModeState::Offboard => params.f(Param::McYawrateMax),
                _ => params.f(Param::MpcYawrautoMax),
            }
            .to_radians(),
        }
    }

    /// Whether the mode wants to leave the ground: Takeoff, a mission takeoff item, an offboard
    /// setpoint that lifts off ([`crate::autopilot::offboard::OffboardTarget::wants_takeoff`]).
    pub(super) fn wants_takeoff(&self, params: &ParamTable) -> bool {
        match self.mode.state() {
            ModeState::Position | ModeState::Stick(_) => self.manual_wants_takeoff(params),
            ModeState::Takeoff(_) => true,
            ModeState::Hold => self.liftoff_hold_m.is_some(),
            ModeState::Mission(m) => m
                .setpoint
                .is_some_and(|sp| sp.kind == SetpointKind::Takeoff),
            ModeState::Offboard => self.offboard.wants_takeoff(),
            _ => false,
        }
    }

    pub(super) fn step_airborne(
        &mut self,
        view: &VehicleView,
        params: &ParamTable,
        dt_s: f64,
    ) -> DriveRequest {
        if self.mode.take_entry() {
            self.enter_mode_airborne(params);
        }
        let mut attitude = None;
        // The navigation failsafe's Descend (no horizontal position): flown on attitude alone.
        let descend_on_attitude = matches!(self.mode.state(), ModeState::Land)
            && self.nav_failsafe.active() == Some(Fallback::Descend);
        if descend_on_attitude && !self.descend_on_attitude {
            self.stick_state.reset(view.yaw_rad);
        }
        self.descend_on_attitude = descend_on_attitude;
        match *self.mode.state() {
            ModeState::Takeoff(t) => {
                if self.refgen.settled() {
                    // The reference is there; say what the vehicle did.
                    let short_m = self.refgen.current().pos_m.z - view.pos_m.z;
                    if short_m.abs() <= TAKEOFF_DONE_TOLERANCE_M {
                        self.change_mode(
                            ModeState::Hold,
                            Entry::KeepTarget,
                            Some((Severity::Info, "Takeoff complete: holding")),
                        );
                        if let Some(goal) = t.goal_m {
                            // A reposition taken on the ground: on to its target.
                            self.refgen.set_position_target(goal);
                        }
                    } else if view.on_ground || view.pos_m.z < LIFTOFF_CLEARANCE_M {
                        self.change_mode(
                            ModeState::Land,
                            Entry::Fresh,
                            Some((
                                Severity::Warning,
                                "Takeoff failed: the vehicle did not lift off (a rotor failed?); landing",
                            )),
                        );
                    } else {
                        self.change_mode(
                            ModeState::Hold,
                            Entry::KeepTarget,
                            Some((
                                Severity::Warning,
                                "Takeoff: the vehicle is short of the takeoff height; holding",
                            )),
                        );
                    }
                }
            }
            ModeState::Land if descend_on_attitude => {
                attitude = Some(self.descend_target(view, params, dt_s));
            }
            ModeState::Land => self.descend(view, params),
            ModeState::Return(r) => self.step_return(view, params, r.phase),
            ModeState::Offboard => {
                if let Some(body) = self.offboard.last().and_then(|o| o.body_vel_frd_mps) {
                    // A body-frame velocity turns with the vehicle: resolved with the heading
                    // of every tick, not only of its arrival (PX4 rotates it by the current yaw).
                    self.refgen
                        .set_velocity_target(crate::autopilot::offboard::body_to_nwu(
                            body,
                            view.yaw_rad,
                        ));
                }
                if !self
                    .offboard
                    .fresh(view.time_us, params.f(Param::ComOfLossT))
                {
                    self.refgen.brake();
                    self.change_mode(
                        ModeState::Hold,
                        Entry::KeepTarget,
                        Some((Severity::Warning, "Offboard setpoints lost: Hold")),
                    );
                } else {
                    attitude = self.offboard_attitude_target(view, params, dt_s);
                }
            }
            ModeState::Mission(m) => {
                if let Some(sp) = m.setpoint {
                    let above_ground = |ned: Vector3<f64>| {
                        let p = frames::ned_to_nwu(ned);
                        Vector3::new(p.x, p.y, p.z.max(0.0))
                    };
                    let target = above_ground(sp.pos_ned_m);
                    if sp.kind == SetpointKind::Land {
                        self.descend(view, params);
                    } else if let Some(pass) = sp.pass {
                        // Fly through: on to the next waypoint at the corner speed.
                        self.refgen.set_path(
                            target,
                            Some(PassThrough {
                                next_m: above_ground(pass.next_ned_m),
                                speed_mps: pass.speed_mps,
                                accept_m: sp.acceptance_radius_m,
                            }),
                        );
                    } else {
                        self.refgen.set_position_target(target);
                    }
                    if sp.yaw_ned_rad.is_finite() {
                        self.refgen
                            .set_yaw_target(frames::yaw_ned_to_paper(sp.yaw_ned_rad));
                    }
                }
            }
            ModeState::Position => self.step_position_sticks(params),
            ModeState::FollowTarget => self.step_follow(view, params, dt_s),
            ModeState::Stick(m) => attitude = Some(self.stick_target(m, view, params, dt_s)),
            ModeState::Orbit(_) => self.step_orbit(),
            ModeState::Hold => {}
        }
        // One land detector for every mode.
        let landed = self.detect_landing(view);
        self.sync_reference(attitude.is_some() && !landed, view);
        if landed {
            return DriveRequest::Idle;
        }
        match attitude {
            Some(t) => DriveRequest::Attitude(t),
            None => DriveRequest::Closed(self.refgen.step(dt_s)),
        }
    }

    /// Advance the mission executor and act on its events.
    pub(super) fn step_mission(&mut self, view: &VehicleView) {
        let snapshot = VehicleSnapshot {
            pos_ned_m: frames::nwu_to_ned(view.pos_m),
            yaw_ned_rad: frames::yaw_paper_to_ned(view.yaw_rad),
            landed: !self.airborne(),
        };
        if let Some(sp) = self.mission_setpoint()
            && sp.pass.is_some()
        {
            let p = frames::ned_to_nwu(sp.pos_ned_m);
            if self.refgen.passed(Vector3::new(p.x, p.y, p.z.max(0.0))) {
                self.mission.reference_passed();
            }
        }
        let setpoint = self.mission.update(view.time_us, &snapshot);
        if let Some(m) = self.mode.mission_mut() {
            m.setpoint = setpoint;
        }
        for e in self.mission.take_events() {
            if let ExecEvent::SetActuator(c) = e
                && let Err(why) = self.actuators.apply(&c)
            {
                self.say(Severity::Warning, why);
            }
            if let ExecEvent::Completed(end) = e {
                self.say(Severity::Info, "Mission complete");
                if end == EndAction::Hold {
                    self.change_mode(ModeState::Hold, Entry::Fresh, None);
                }
            }
            self.events.push(AutopilotEvent::Mission(e));
        }
    }

    /// Orbit: the orbit's setpoint for the reference generator, from the reference's position.
    fn step_orbit(&mut self) {
        let pos = self.refgen.current().pos_m;
        let yaw_target = self.refgen.yaw_target();
        let Some(o) = self.mode.orbit_mut() else {
            return;
        };
        let (sp, yaw) = o.step(pos, yaw_target);
        match sp {
            crate::autopilot::orbit::OrbitSetpoint::Position(p) => {
                self.refgen.set_position_target(p)
            }
            crate::autopilot::orbit::OrbitSetpoint::Velocity(v) => {
                self.refgen.set_velocity_target(v)
            }
        }
        if let Some(y) = yaw {
            self.refgen.set_yaw_target(y);
        }
    }

    /// PX4's Descend, the navigation failsafe's fallback when the horizontal position is gone
    /// (FlightTaskDescend): no horizontal position or velocity control, level (zero horizontal
    /// acceleration), the heading it had on entry held. While the vertical velocity is valid it
    /// descends at MPC_LAND_SPEED on Altitude mode's vertical loop; without one, at the thrust
    /// of PX4's constant [`DESCEND_BLIND_ACC_MPS2`] downward, and in ground contact at
    /// MPC_THR_MIN (PX4's position controller commands no thrust on ground contact). Either way
    /// the climb intent the land detector reads is the descent at MPC_LAND_SPEED.
    fn descend_target(
        &mut self,
        view: &VehicleView,
        params: &ParamTable,
        dt_s: f64,
    ) -> AttitudeTarget {
        let cfg = ManualConfig::from_params(params);
        let land_speed = params.f(Param::MpcLandSpeed);
        let t = if vertical_velocity_valid(view) {
            let input = attitude_input(view);
            self.stick_state
                .level_climb_target(-land_speed, &cfg, &input, dt_s)
        } else {
            let thrust_n = if view.on_ground {
                cfg.thr_min * THRUST_FULL_SCALE_HOVERS * view.hover_thrust_n
            } else {
                view.hover_thrust_n
                    * (1.0 - DESCEND_BLIND_ACC_MPS2 / crate::autopilot::manual::GRAVITY_MPS2)
            };
            self.stick_state
                .level_thrust_target(thrust_n, -land_speed, dt_s)
        };
        self.attitude_climb_sp_mps = Some(self.stick_state.climb_setpoint_mps());
        t
    }

    /// The landing descent (Land, Return, a mission's land item): MPC_Z_VEL_MAX_DN high up,
    /// MPC_LAND_SPEED for the last [`LAND_SLOW_HEIGHT_M`]; the land detector ends it.
    pub(super) fn descend(&mut self, view: &VehicleView, params: &ParamTable) {
        let v = if view.pos_m.z > LAND_SLOW_HEIGHT_M {
            params.f(Param::MpcZVelMaxDn)
        } else {
            params.f(Param::MpcLandSpeed)
        };
        self.refgen.set_velocity_target(Vector3::new(0.0, 0.0, -v));
    }
}
