//! The autopilot's commands: [`Autopilot::handle`] and one handler per command (arming,
//! takeoff, mode requests, reposition, speed changes, failure injection). Each checks the command against the vehicle's state, answers
//! with a [`CommandOutcome`] and changes modes only through `change_mode`.

use nalgebra::Vector3;

use super::{Autopilot, VehicleView};
use crate::autopilot::command::{
    AltitudeRef, CommandOutcome, FAILURE_TYPE_OFF, FAILURE_TYPE_OK, FAILURE_UNIT_MOTOR,
    GlobalTarget, MAX_HEIGHT_ABOVE_HOME_M, MAX_RANGE_M, SpeedKind, VehicleCommand,
};
use crate::autopilot::events::{AutopilotEvent, Severity};
use crate::autopilot::mode::FlightMode;
use crate::autopilot::mode_state::{Entry, ModeState, StickMode};
use crate::autopilot::params::{Param, ParamTable};
use crate::frames::{self, Geodetic};

impl Autopilot {
    /// Apply a command at time `view.time_us`.
    pub fn handle(
        &mut self,
        cmd: VehicleCommand,
        view: &VehicleView,
        params: &ParamTable,
    ) -> CommandOutcome {
        self.view = *view;
        if matches!(
            cmd,
            VehicleCommand::Land { .. }
                | VehicleCommand::Takeoff { .. }
                | VehicleCommand::ReturnToLaunch
                | VehicleCommand::SetMode { .. }
                | VehicleCommand::SetFlightMode(_)
                | VehicleCommand::Reposition { .. }
                | VehicleCommand::MissionStart { .. }
        ) {
            // A mode the user asks for (accepted or not, PX4 treats the request as a takeover).
            self.user_took_over();
        }
        match cmd {
            VehicleCommand::GcsHeartbeat => {
                self.gcs_heartbeat();
                CommandOutcome::ACCEPTED
            }
            VehicleCommand::ArmDisarm { arm, force } => self.arm_disarm(arm, force),
            VehicleCommand::Takeoff { alt_m, yaw_ned_rad } => {
                self.takeoff(alt_m, yaw_ned_rad, params)
            }
            VehicleCommand::Land { yaw_ned_rad } => {
                if let Some(y) = yaw_ned_rad {
                    self.refgen.set_yaw_target(frames::yaw_ned_to_paper(y));
                }
                self.change_mode(ModeState::Land, Entry::Fresh, None);
                CommandOutcome::ACCEPTED
            }
            VehicleCommand::ReturnToLaunch => self.request_mode(FlightMode::Return, params),
            VehicleCommand::SetMode { main, sub } => match FlightMode::from_px4(main, sub) {
                Some(m) => self.request_mode(m, params),
                None => CommandOutcome::denied(FlightMode::refusal(main, sub)),
            },
            VehicleCommand::SetFlightMode(m) => self.request_mode(m, params),
            VehicleCommand::Reposition {
                speed_mps,
                yaw_ned_rad,
                target,
            } => self.reposition(speed_mps, yaw_ned_rad, target, params),
            VehicleCommand::ChangeSpeed { kind, speed_mps } => {
                self.change_speed(kind, speed_mps, params)
            }
            VehicleCommand::InjectFailure {
                unit,
                failure_type,
                instance,
            } => self.inject_failure(unit, failure_type, instance, params),
            VehicleCommand::Offboard(sp) => {
                let now = self.now_us();
                match self.offboard.receive(&sp, &self.view, &self.home, now) {
                    Ok(target) => {
                        if self.mode() == FlightMode::Offboard && self.airborne() {
                            target.apply(&mut self.refgen);
                        }
                        CommandOutcome::ACCEPTED
                    }
                    Err(refusal) => {
                        if refusal.announce {
                            self.say(Severity::Warning, refusal.reason);
                        }
                        CommandOutcome::denied(refusal.reason)
                    }
                }
            }
            VehicleCommand::ManualControl(sticks) => self.manual_input(sticks, params),
            VehicleCommand::OffboardAttitude(sp) => self.offboard_attitude(sp),
            VehicleCommand::MissionStart { first_item } => {
                if let Some(first) = first_item
                    && !self.mission.start_at(first, &self.mission_snapshot())
                {
                    return CommandOutcome::denied("Mission start denied: no such item");
                }
                self.request_mode(FlightMode::Mission, params)
            }
        }
    }

    pub(super) fn arm_disarm(&mut self, arm: bool, force: bool) -> CommandOutcome {
        if arm {
            if self.armed {
                return CommandOutcome::ACCEPTED;
            }
            if self.crashed && !force {
                return CommandOutcome::denied("Arming denied: vehicle crashed");
            }
            // Return cannot start on the ground; Mission can (QGC's Start Mission sets the mode,
            // then arms).
            if self.mode() == FlightMode::Return && !force {
                return CommandOutcome::denied("Arming denied: switch to Hold first");
            }
            self.set_armed(true);
            self.say(Severity::Info, "Armed");
            CommandOutcome::ACCEPTED
        } else {
            if !self.armed {
                return CommandOutcome::ACCEPTED;
            }
            if self.airborne() && !force {
                return CommandOutcome::denied("Disarming denied: in flight (use force)");
            }
            self.disarm("Disarmed");
            CommandOutcome::ACCEPTED
        }
    }

    /// Height above home for a takeoff altitude `alt_m` (param 7). PX4 reads param 7 as AMSL; a
    /// value not above home is read as a height above home (what pymavlink scripts written for
    /// ArduPilot send); NaN or <= 0.5 m means MIS_TAKEOFF_ALT. More than
    /// [`MAX_HEIGHT_ABOVE_HOME_M`] above home is refused.
    fn takeoff_height(&self, alt_m: Option<f64>, params: &ParamTable) -> Option<f64> {
        let h = match alt_m {
            Some(a) if a.is_finite() && a > self.home.alt_amsl_m + 0.5 => a - self.home.alt_amsl_m,
            Some(a) if a.is_finite() && a > 0.5 => a,
            _ => params.f(Param::MisTakeoffAlt),
        };
        (h <= MAX_HEIGHT_ABOVE_HOME_M).then_some(h.max(0.5))
    }

    pub(super) fn takeoff(
        &mut self,
        alt_m: Option<f64>,
        yaw_ned_rad: Option<f64>,
        params: &ParamTable,
    ) -> CommandOutcome {
        if self.crashed {
            return CommandOutcome::denied("Takeoff denied: vehicle crashed");
        }
        let Some(height_m) = self.takeoff_height(alt_m, params) else {
            return CommandOutcome::denied("Takeoff denied: altitude over 500 m above home");
        };
        if let Some(y) = yaw_ned_rad {
            self.refgen.set_yaw_target(frames::yaw_ned_to_paper(y));
        }
        self.change_mode(ModeState::takeoff(height_m), Entry::Fresh, None);
        CommandOutcome::ACCEPTED
    }

    /// A mode asked for by SET_MODE / DO_SET_MODE, RTL or MISSION_START: checked, then entered
    /// (a repeated request changes nothing, except Return, which restarts its climb).
    pub(super) fn request_mode(&mut self, mode: FlightMode, params: &ParamTable) -> CommandOutcome {
        if let Some(refusal) = self.manual_mode_refusal(mode, params) {
            return refusal;
        }
        let state = match mode {
            FlightMode::Offboard => {
                if !self
                    .offboard
                    .fresh(self.now_us(), params.f(Param::ComOfLossT))
                {
                    return CommandOutcome::denied("Offboard denied: no setpoint stream");
                }
                ModeState::Offboard
            }
            FlightMode::Return => {
                if !self.airborne() {
                    return CommandOutcome::denied("Return denied: not flying");
                }
                ModeState::return_to_launch()
            }
            FlightMode::Mission => {
                if self.crashed {
                    return CommandOutcome::denied("Mission denied: vehicle crashed");
                }
                if !self.mission.start(&self.mission_snapshot()) {
                    return CommandOutcome::denied("Mission denied: no mission loaded");
                }
                if let Some(m) = self.mode.mission_mut() {
                    m.setpoint = None;
                }
                ModeState::mission()
            }
            FlightMode::Takeoff => {
                if self.crashed {
                    return CommandOutcome::denied("Takeoff denied: vehicle crashed");
                }
                let mut height_m = params.f(Param::MisTakeoffAlt);
                if self.airborne() {
                    height_m = height_m.max(self.view.pos_m.z);
                }
                ModeState::takeoff(height_m)
            }
            FlightMode::Position => ModeState::Position,
            FlightMode::Altitude => ModeState::Stick(StickMode::Altitude),
            FlightMode::Stabilized => ModeState::Stick(StickMode::Stabilized),
            FlightMode::Manual => ModeState::Stick(StickMode::Manual),
            FlightMode::Acro => ModeState::Stick(StickMode::Acro),
            FlightMode::Hold => {
                if let (super::Phase::Spool { .. }, ModeState::Takeoff(t)) =
                    (self.phase, *self.mode.state())
                {
                    // Hold in the spool-up does not cancel the takeoff (PX4 is off the ground
                    // by then): it lifts off, climbs to the takeoff height and holds there.
                    self.change_mode(ModeState::Hold, Entry::Fresh, None);
                    self.liftoff_hold_m = Some(t.height_m);
                    return CommandOutcome::ACCEPTED;
                }
                ModeState::Hold
            }
            FlightMode::Land => ModeState::Land,
        };
        if mode == self.mode() && mode != FlightMode::Return {
            // Idempotent: a repeated request (MAVSDK resend, QGC retry) changes nothing.
            return CommandOutcome::ACCEPTED;
        }
        self.change_mode(state, Entry::Fresh, None);
        CommandOutcome::ACCEPTED
    }

    pub(super) fn reposition(
        &mut self,
        speed_mps: Option<f64>,
        yaw_ned_rad: Option<f64>,
        target: GlobalTarget,
        params: &ParamTable,
    ) -> CommandOutcome {
        let on_ground = !self.airborne();
        if on_ground && !self.armed {
            return CommandOutcome::rejected("Reposition rejected: disarmed");
        }
        if on_ground && self.crashed {
            return CommandOutcome::denied("Reposition denied: vehicle crashed");
        }
        // NaN coordinates keep the current position (where the vehicle can stop), as PX4 does;
        // all NaN is QGC's "pause": stop here.
        let base_nwu = if on_ground {
            self.view.pos_m
        } else {
            self.refgen.braking_point()
        };
        let base = frames::ned_to_geodetic(&self.home, frames::nwu_to_ned(base_nwu));
        let alt_amsl = match (target.alt_m, target.alt_ref) {
            (Some(a), AltitudeRef::Amsl) => a,
            (Some(a), AltitudeRef::Home) => self.home.alt_amsl_m + a,
            (None, _) => base.alt_amsl_m,
        };
        let goal = Geodetic {
            lat_deg: target.lat_deg.unwrap_or(base.lat_deg),
            lon_deg: target.lon_deg.unwrap_or(base.lon_deg),
            alt_amsl_m: alt_amsl,
        };
        let goal_nwu = frames::ned_to_nwu(frames::geodetic_to_ned(&self.home, &goal));
        if !goal_nwu.iter().all(|c| c.is_finite()) || goal_nwu.xy().norm() > MAX_RANGE_M {
            return CommandOutcome::denied("Reposition denied: target out of range");
        }
        if goal_nwu.z > MAX_HEIGHT_ABOVE_HOME_M {
            return CommandOutcome::denied("Reposition denied: altitude over 500 m above home");
        }
        if goal_nwu.z < 0.0 {
            return CommandOutcome::denied("Reposition denied: altitude below home (the ground)");
        }
        if !self.fence_allows(goal_nwu, params) {
            // PX4's navigator ignores it with this text; refused here so the client knows.
            return CommandOutcome::denied("Reposition is outside geofence");
        }
        if let Some(s) = speed_mps
            && s > 0.0
        {
            self.speed_xy_override_mps = Some(s);
        }
        if on_ground {
            // PX4 takes a reposition armed on the ground: it takes off, climbs to the target's
            // height (MIS_TAKEOFF_ALT for a target on the ground) and flies there.
            let climb_m = if goal_nwu.z >= 1.0 {
                goal_nwu.z
            } else {
                params.f(Param::MisTakeoffAlt)
            };
            if let Some(y) = yaw_ned_rad {
                self.refgen.set_yaw_target(frames::yaw_ned_to_paper(y));
            }
            let goal = Vector3::new(goal_nwu.x, goal_nwu.y, climb_m);
            self.change_mode(ModeState::takeoff_to(climb_m, goal), Entry::Fresh, None);
            return CommandOutcome::ACCEPTED;
        }
        // Hold at the target set here (not at a braking point); during a takeoff the target
        // wins.
        self.change_mode(ModeState::Hold, Entry::KeepTarget, None);
        self.refgen
            .set_position_target(Vector3::new(goal_nwu.x, goal_nwu.y, goal_nwu.z.max(0.0)));
        if let Some(y) = yaw_ned_rad {
            self.refgen.set_yaw_target(frames::yaw_ned_to_paper(y));
        }
        CommandOutcome::ACCEPTED
    }

    pub(super) fn change_speed(
        &mut self,
        kind: SpeedKind,
        speed_mps: Option<f64>,
        params: &ParamTable,
    ) -> CommandOutcome {
        let Some(s) = speed_mps else {
            return CommandOutcome::ACCEPTED;
        };
        let value = if s > 0.0 {
            Some(s)
        } else if (s + 1.0).abs() < 1e-6 {
            return CommandOutcome::ACCEPTED;
        } else {
            None
        };
        match kind {
            SpeedKind::Air | SpeedKind::Ground => {
                self.speed_xy_override_mps = value.map(|v| v.min(params.f(Param::MpcXyVelMax)));
            }
            SpeedKind::Climb => self.climb_override_mps = value,
            SpeedKind::Descent => self.descent_override_mps = value,
        }
        CommandOutcome::ACCEPTED
    }

    pub(super) fn inject_failure(
        &mut self,
        unit: u16,
        failure_type: u16,
        instance: i32,
        params: &ParamTable,
    ) -> CommandOutcome {
        if let Some(sensor) = crate::sensors::failure::SensorUnit::from_number(unit) {
            return self.inject_sensor_failure(sensor, failure_type, instance, params);
        }
        if unit != FAILURE_UNIT_MOTOR
            || !(failure_type == FAILURE_TYPE_OK || failure_type == FAILURE_TYPE_OFF)
        {
            return CommandOutcome::unsupported(
                "Failure injection: only MOTOR OFF/OK is simulated",
            );
        }
        // The gate stops new failures; clearing one (OK) is always allowed, so a failure
        // injected before SYS_FAILURE_EN was turned off can still be undone.
        if params.i(Param::SysFailureEn) == 0 && failure_type == FAILURE_TYPE_OFF {
            return CommandOutcome::denied("Failure injection disabled (SYS_FAILURE_EN=0)");
        }
        if !(0..=4).contains(&instance) {
            return CommandOutcome::denied(
                "Failure injection: motor instance must be 0 (all) or 1..4",
            );
        }
        let failed = failure_type == FAILURE_TYPE_OFF;
        for (i, slot) in self.motor_failed.iter_mut().enumerate() {
            if instance == 0 || instance as usize == i + 1 {
                *slot = failed;
            }
        }
        self.events.push(AutopilotEvent::RotorsChanged);
        self.say(
            Severity::Warning,
            if failed {
                "Failure injected: motor off"
            } else {
                "Failure cleared: motor ok"
            },
        );
        CommandOutcome::ACCEPTED
    }
}
