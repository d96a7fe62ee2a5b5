//! The autopilot: arming, PX4 flight modes, the takeoff spool-up, Return, failure injection; it
//! yields what drives the rotors each tick.
//!
//! Owns the state every mode shares (arming, the flight phase ground / spool-up / airborne,
//! the reference generator, speed overrides, home, the loaded mission) and orchestrates the
//! parts with their own modules: the active mode and its data ([`super::mode_state`]), the land
//! detector ([`super::land_detector`]), the offboard setpoint stream ([`super::offboard`]) and the
//! event outbox ([`super::events`]). Every mode change goes through [`Autopilot::change_mode`].
//!
//! Pure: time, the measured vehicle state and the parameters are passed in; it never sees
//! sockets, tokio, the wall clock or the simulation itself. Paper frame (NWU) inside; MAVLink
//! values (NED, AMSL) are converted through `crate::frames` on the way in.

use nalgebra::Vector3;

use super::command::{
    AltitudeRef, CommandOutcome, FAILURE_TYPE_OFF, FAILURE_TYPE_OK, FAILURE_UNIT_MOTOR,
    GlobalTarget, MAX_HEIGHT_ABOVE_HOME_M, MAX_RANGE_M, SpeedKind, VehicleCommand,
};
use super::events::{AutopilotEvent, EventQueue, Severity};
use super::land_detector::{LandDetector, LandInput, LandStage};
use super::mode::{FlightMode, LandedState};
use super::mode_state::{ActiveMode, Entry, ModeState, ReturnPhase};
use super::offboard::OffboardStream;
use super::params::{Param, ParamTable};
use crate::autopilot::mission_exec::{
    EndAction, ExecConfig, ExecEvent, MissionExecutor, MissionRunState, MissionSetpoint,
    SetpointKind, VehicleSnapshot,
};
use crate::control::Reference;
use crate::control::reference::{ReferenceGenerator, ReferenceLimits};
use crate::frames::{self, Geodetic};
use crate::plan::MissionItem;

/// Below this height a landing descends at MPC_LAND_SPEED (m), PX4's MPC_LAND_ALT2-like.
const LAND_SLOW_HEIGHT_M: f64 = 5.0;
/// The open-loop spool-up ramps thrust up to this fraction of hover thrust while waiting for
/// lift-off, and engages the controller at lift-off, or after this many spool-up times.
const LIFTOFF_THRUST_FRAC: f64 = 1.2;
const LIFTOFF_TIMEOUT_FRAC: f64 = 1.5;
/// Height at which the vehicle counts as lifted off (m): far enough that the engagement
/// transient does not set it back down.
const LIFTOFF_CLEARANCE_M: f64 = 0.05;
/// A takeoff is complete when the vehicle (not only its reference) is this close to the takeoff
/// height (m).
const TAKEOFF_DONE_TOLERANCE_M: f64 = 1.0;

/// The measured vehicle, as the autopilot sees it (paper frame, home at the origin).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleView {
    /// Vehicle time (µs since start).
    pub time_us: u64,
    /// Position (m, NWU about home).
    pub pos_m: Vector3<f64>,
    /// Velocity (m/s, NWU).
    pub vel_mps: Vector3<f64>,
    /// Heading psi (rad, paper frame).
    pub yaw_rad: f64,
    /// In ground contact.
    pub on_ground: bool,
    /// The simulation reports a crash.
    pub crashed: bool,
    /// Thrust that balances the weight, m g (N).
    pub hover_thrust_n: f64,
    /// Collective thrust U1 commanded at the last step (N; the land detector's "low thrust").
    pub thrust_n: f64,
}

/// How to drive the rotors this tick (mirrors `sim::Drive`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DriveRequest {
    /// Rotors idle.
    Idle,
    /// Open loop `U = [U1, U2, U3, U4]` (thrust spool-up).
    Open([f64; 4]),
    /// Closed loop on this reference.
    Closed(Reference),
}

/// The flight phase, shared by every mode.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Rotors idle on the ground, since `since_us` (armed, disarmed or landed then); `landed`
    /// when a landing brought it there (auto-disarm after COM_DISARM_LAND rather than
    /// COM_DISARM_PRFLT).
    Ground { since_us: u64, landed: bool },
    /// Open-loop thrust ramp before lift-off.
    Spool { start_us: u64 },
    /// Flying under closed-loop control.
    Airborne,
}

/// The autopilot. See the module docs.
#[derive(Debug, Clone)]
pub struct Autopilot {
    home: Geodetic,
    mode: ActiveMode,
    armed: bool,
    phase: Phase,
    refgen: ReferenceGenerator,
    speed_xy_override_mps: Option<f64>,
    climb_override_mps: Option<f64>,
    descent_override_mps: Option<f64>,
    land_detector: LandDetector,
    offboard: OffboardStream,
    mission: MissionExecutor,
    motor_failed: [bool; 4],
    crashed: bool,
    /// The last vehicle seen (by a step or a command); its time is "now".
    view: VehicleView,
    events: EventQueue,
}

impl Autopilot {
    /// Landed, disarmed, in Hold, at `home`.
    pub fn new(home: Geodetic) -> Self {
        Autopilot {
            home,
            mode: ActiveMode::new(ModeState::Hold),
            armed: false,
            phase: Phase::Ground {
                since_us: 0,
                landed: false,
            },
            refgen: ReferenceGenerator::new(Vector3::zeros(), 0.0, ReferenceLimits::default()),
            speed_xy_override_mps: None,
            climb_override_mps: None,
            descent_override_mps: None,
            land_detector: LandDetector::new(),
            offboard: OffboardStream::new(),
            mission: MissionExecutor::new(ExecConfig::default(), home),
            motor_failed: [false; 4],
            crashed: false,
            view: VehicleView::default(),
            events: EventQueue::new(),
        }
    }

    /// Home (the local origin).
    pub fn home(&self) -> Geodetic {
        self.home
    }

    /// Current flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode.mode()
    }

    /// Current flight mode with its data.
    pub fn mode_state(&self) -> &ModeState {
        self.mode.state()
    }

    /// Armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// Flying under closed-loop control.
    pub fn airborne(&self) -> bool {
        self.phase == Phase::Airborne
    }

    /// The crash latch.
    pub fn crashed(&self) -> bool {
        self.crashed
    }

    /// EXTENDED_SYS_STATE landed state.
    pub fn landed_state(&self) -> LandedState {
        match self.phase {
            Phase::Ground { .. } => LandedState::OnGround,
            Phase::Spool { .. } => LandedState::Takeoff,
            Phase::Airborne => match self.mode.state() {
                ModeState::Takeoff(_) => LandedState::Takeoff,
                s if s.landing() => LandedState::Landing,
                _ => LandedState::InAir,
            },
        }
    }

    /// How far the land detector has got (for tests and diagnostics).
    pub fn land_stage(&self) -> LandStage {
        self.land_detector.stage()
    }

    /// Rotors marked failed by MAV_CMD_INJECT_FAILURE (index 0 = rotor 1).
    pub fn motor_failed(&self) -> [bool; 4] {
        self.motor_failed
    }

    /// The reference generator's current output (for telemetry).
    pub fn reference(&self) -> Reference {
        self.refgen.current()
    }

    /// The position target (m, NWU), if any.
    pub fn position_target(&self) -> Option<Vector3<f64>> {
        self.refgen.position_target()
    }

    /// The oldest event not yet taken (texts, mode and arm changes, landing, mission progress,
    /// rotor changes). The runner's vehicle drains these after every step and command.
    pub fn pop_event(&mut self) -> Option<AutopilotEvent> {
        self.events.pop()
    }

    fn now_us(&self) -> u64 {
        self.view.time_us
    }

    fn say(&mut self, severity: Severity, text: &'static str) {
        self.events.push(AutopilotEvent::Text { severity, text });
    }

    /// The one mode-change path. Enters `to` (the old mode's data is dropped), queues the
    /// heartbeat change when the PX4 mode differs ([`ActiveMode::change`]: nothing else can
    /// assign the mode), pauses a mission being left, and says `announce` (the autopilot's own
    /// decisions: takeoff done, stream lost, mission replaced; a commanded change is silent, as
    /// on PX4).
    fn change_mode(
        &mut self,
        to: ModeState,
        entry: Entry,
        announce: Option<(Severity, &'static str)>,
    ) {
        let t = self.mode.change(to, entry, &mut self.events);
        if t.from.mode() == FlightMode::Mission && to.mode() != FlightMode::Mission {
            self.mission.pause();
        }
        if let Some((severity, text)) = announce {
            self.say(severity, text);
        }
    }

    fn set_armed(&mut self, armed: bool) {
        if armed != self.armed {
            self.armed = armed;
            self.events.push(AutopilotEvent::ArmedChanged { armed });
            if let Phase::Ground { .. } = self.phase {
                self.phase = Phase::Ground {
                    since_us: self.now_us(),
                    landed: false,
                };
            }
        }
    }

    /// Apply a command at time `view.time_us`.
    pub fn handle(
        &mut self,
        cmd: VehicleCommand,
        view: &VehicleView,
        params: &ParamTable,
    ) -> CommandOutcome {
        self.view = *view;
        match cmd {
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
            } => self.reposition(speed_mps, yaw_ned_rad, target),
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

    fn mission_snapshot(&self) -> VehicleSnapshot {
        VehicleSnapshot {
            pos_ned_m: frames::nwu_to_ned(self.view.pos_m),
            yaw_ned_rad: frames::yaw_paper_to_ned(self.view.yaw_rad),
            landed: !self.airborne(),
        }
    }

    /// Replace the mission (after an upload, a clear or a preload). A mission being flown is
    /// paused and the vehicle holds.
    pub fn load_mission(&mut self, items: &[MissionItem], params: &ParamTable) {
        let config = ExecConfig {
            default_speed_mps: params.f(Param::MpcXyCruise),
            max_speed_mps: params.f(Param::MpcXyVelMax),
            rtl_return_alt_m: params.f(Param::RtlReturnAlt),
            implicit_takeoff_alt_m: params.f(Param::MisTakeoffAlt),
            ..ExecConfig::default()
        };
        self.mission = MissionExecutor::new(config, self.home);
        self.mission.load(items);
        if let Some(m) = self.mode.mission_mut() {
            m.setpoint = None;
            self.change_mode(
                ModeState::Hold,
                Entry::Fresh,
                Some((Severity::Warning, "Mission replaced: holding")),
            );
        }
    }

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT (range-checked by the protocol).
    pub fn mission_set_current(&mut self, seq: u16, reset_jumps: bool) {
        self.mission.set_current(seq, reset_jumps);
        if let Some(m) = self.mode.mission_mut() {
            m.setpoint = None;
        }
    }

    /// Mission progress: current seq, run state, and whether Mission mode is active.
    pub fn mission_progress(&self) -> (u16, MissionRunState, bool) {
        (
            self.mission.current_seq(),
            self.mission.state(),
            self.mode() == FlightMode::Mission,
        )
    }

    /// The mission setpoint being flown (Mission mode), if any.
    pub fn mission_setpoint(&self) -> Option<MissionSetpoint> {
        match self.mode.state() {
            ModeState::Mission(m) => m.setpoint,
            _ => None,
        }
    }

    fn arm_disarm(&mut self, arm: bool, force: bool) -> CommandOutcome {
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

    fn disarm(&mut self, why: &'static str) {
        self.set_armed(false);
        self.phase = Phase::Ground {
            since_us: self.now_us(),
            landed: false,
        };
        self.land_detector.reset();
        self.say(Severity::Info, why);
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

    fn takeoff(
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
    fn request_mode(&mut self, mode: FlightMode, params: &ParamTable) -> CommandOutcome {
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
            FlightMode::Hold => ModeState::Hold,
            FlightMode::Land => ModeState::Land,
        };
        if mode == self.mode() && mode != FlightMode::Return {
            // Idempotent: a repeated request (MAVSDK resend, QGC retry) changes nothing.
            return CommandOutcome::ACCEPTED;
        }
        self.change_mode(state, Entry::Fresh, None);
        CommandOutcome::ACCEPTED
    }

    fn reposition(
        &mut self,
        speed_mps: Option<f64>,
        yaw_ned_rad: Option<f64>,
        target: GlobalTarget,
    ) -> CommandOutcome {
        if !self.airborne() {
            return CommandOutcome::rejected("Reposition rejected: not flying");
        }
        // NaN coordinates keep the current position (where the vehicle can stop), as PX4 does;
        // all NaN is QGC's "pause": stop here.
        let base_nwu = self.refgen.braking_point();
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
        if let Some(s) = speed_mps
            && s > 0.0
        {
            self.speed_xy_override_mps = Some(s);
        }
        // Hold at the target set here (not at a braking point).
        self.change_mode(ModeState::Hold, Entry::KeepTarget, None);
        self.refgen
            .set_position_target(Vector3::new(goal_nwu.x, goal_nwu.y, goal_nwu.z.max(0.0)));
        if let Some(y) = yaw_ned_rad {
            self.refgen.set_yaw_target(frames::yaw_ned_to_paper(y));
        }
        CommandOutcome::ACCEPTED
    }

    fn change_speed(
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

    fn inject_failure(
        &mut self,
        unit: u16,
        failure_type: u16,
        instance: i32,
        params: &ParamTable,
    ) -> CommandOutcome {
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

    /// Set the reference target for the current mode, on entering it in the air.
    fn enter_mode_airborne(&mut self, params: &ParamTable) {
        match *self.mode.state() {
            ModeState::Position | ModeState::Hold => self.refgen.brake(),
            ModeState::Mission(_) | ModeState::Land => {}
            ModeState::Takeoff(t) => {
                let here = self.refgen.braking_point();
                self.refgen
                    .set_position_target(Vector3::new(here.x, here.y, t.height_m));
            }
            ModeState::Return(_) => {
                if let Some(r) = self.mode.return_mut() {
                    r.phase = ReturnPhase::Climb;
                }
                let here = self.refgen.braking_point();
                let z = here.z.max(params.f(Param::RtlReturnAlt));
                self.refgen
                    .set_position_target(Vector3::new(here.x, here.y, z));
            }
            ModeState::Offboard => {
                if let Some(o) = self.offboard.last() {
                    o.apply(&mut self.refgen);
                }
            }
        }
    }

    /// Reference limits for the current mode.
    fn limits(&self, params: &ParamTable) -> ReferenceLimits {
        let vmax = params.f(Param::MpcXyVelMax);
        let auto_xy = self
            .speed_xy_override_mps
            .unwrap_or(params.f(Param::MpcXyCruise))
            .min(vmax);
        let up_max = params.f(Param::MpcZVelMaxUp);
        let dn_max = params.f(Param::MpcZVelMaxDn);
        let (vel_xy, vel_up) = match self.mode.state() {
            ModeState::Offboard => (vmax, up_max),
            ModeState::Mission(m) => (
                m.setpoint
                    .map(|sp| sp.speed_mps)
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .unwrap_or(auto_xy)
                    .min(vmax),
                up_max,
            ),
            ModeState::Takeoff(_) => (auto_xy, params.f(Param::MpcTkoSpeed).min(up_max)),
            _ => (
                auto_xy,
                self.climb_override_mps.unwrap_or(up_max).min(up_max),
            ),
        };
        ReferenceLimits {
            vel_xy_mps: vel_xy,
            vel_up_mps: vel_up,
            vel_down_mps: self.descent_override_mps.unwrap_or(dn_max).min(dn_max),
            acc_xy_mps2: params.f(Param::MpcAccHor),
            acc_up_mps2: params.f(Param::MpcAccUpMax),
            acc_down_mps2: params.f(Param::MpcAccDownMax),
            jerk_mps3: params.f(Param::MpcJerkAuto),
            yaw_rate_radps: params.f(Param::MpcYawrautoMax).to_radians(),
        }
    }

    /// Whether the mode wants to leave the ground: Takeoff, a mission takeoff item, an offboard
    /// setpoint that lifts off ([`super::offboard::OffboardTarget::wants_takeoff`]).
    fn wants_takeoff(&self) -> bool {
        match self.mode.state() {
            ModeState::Takeoff(_) => true,
            ModeState::Mission(m) => m
                .setpoint
                .is_some_and(|sp| sp.kind == SetpointKind::Takeoff),
            ModeState::Offboard => self.offboard.wants_takeoff(),
            _ => false,
        }
    }

    /// One tick of length `dt_s` ending at `view.time_us`: returns how to drive the rotors.
    pub fn step(&mut self, view: &VehicleView, params: &ParamTable, dt_s: f64) -> DriveRequest {
        self.view = *view;
        if view.crashed && !self.crashed {
            self.crashed = true;
            self.say(Severity::Critical, "Crash detected: motors stopped");
            if self.armed {
                self.disarm("Disarmed after crash");
            }
        }
        if self.mode() == FlightMode::Mission {
            self.step_mission(view);
        }
        self.refgen.set_limits(self.limits(params));
        match self.phase {
            Phase::Ground { since_us, landed } => self.step_ground(view, params, since_us, landed),
            Phase::Spool { start_us } => {
                if !self.armed {
                    self.phase = Phase::Ground {
                        since_us: view.time_us,
                        landed: false,
                    };
                    return DriveRequest::Idle;
                }
                let spool_s = params.f(Param::ComSpoolupTime);
                let elapsed_s = view.time_us.saturating_sub(start_us) as f64 * 1e-6;
                let frac = elapsed_s / spool_s;
                // Ramp open loop through hover thrust until the vehicle is clear of the ground: a
                // law engaged in ground contact winds up (the ground holds the attitude the
                // commanded moments try to change, and the observer integrates the difference),
                // as a real autopilot's integrators would.
                let lifted = !view.on_ground && view.pos_m.z >= LIFTOFF_CLEARANCE_M;
                if !lifted && frac < LIFTOFF_TIMEOUT_FRAC && self.wants_takeoff() {
                    let u1 = view.hover_thrust_n * frac.clamp(0.0, LIFTOFF_THRUST_FRAC);
                    return DriveRequest::Open([u1, 0.0, 0.0, 0.0]);
                }
                if !self.wants_takeoff() {
                    self.phase = Phase::Ground {
                        since_us: view.time_us,
                        landed: false,
                    };
                    return DriveRequest::Idle;
                }
                // Engage: the reference starts where the vehicle is, at rest.
                self.phase = Phase::Airborne;
                self.refgen.reset(view.pos_m, view.yaw_rad);
                self.refgen.set_limits(self.limits(params));
                self.mode.reenter();
                self.land_detector.reset();
                if lifted {
                    self.say(Severity::Info, "Takeoff: controller engaged");
                } else {
                    self.say(
                        Severity::Warning,
                        "Takeoff: no lift-off in the spool-up, controller engaged on the ground",
                    );
                }
                self.step_airborne(view, params, dt_s)
            }
            Phase::Airborne => {
                if !self.armed {
                    self.phase = Phase::Ground {
                        since_us: view.time_us,
                        landed: false,
                    };
                    return DriveRequest::Idle;
                }
                self.step_airborne(view, params, dt_s)
            }
        }
    }

    fn step_ground(
        &mut self,
        view: &VehicleView,
        params: &ParamTable,
        since_us: u64,
        landed: bool,
    ) -> DriveRequest {
        self.mode.clear_entry();
        if !self.armed {
            self.phase = Phase::Ground {
                since_us,
                landed: false,
            };
            return DriveRequest::Idle;
        }
        if self.wants_takeoff() && !self.crashed {
            self.phase = Phase::Spool {
                start_us: view.time_us,
            };
            return DriveRequest::Open([0.0; 4]);
        }
        let since_s = view.time_us.saturating_sub(since_us) as f64 * 1e-6;
        if landed {
            if since_s >= params.f(Param::ComDisarmLand) {
                self.disarm("Landed: disarmed");
            }
        } else {
            let prflt = params.f(Param::ComDisarmPrflt);
            if prflt > 0.0 && since_s >= prflt {
                self.disarm("Auto-disarmed: no takeoff");
            }
        }
        DriveRequest::Idle
    }

    fn step_airborne(
        &mut self,
        view: &VehicleView,
        params: &ParamTable,
        dt_s: f64,
    ) -> DriveRequest {
        if self.mode.take_entry() {
            self.enter_mode_airborne(params);
        }
        match *self.mode.state() {
            ModeState::Takeoff(_) => {
                if self.refgen.settled() {
                    // The reference is there; say what the vehicle did.
                    let short_m = self.refgen.current().pos_m.z - view.pos_m.z;
                    if short_m.abs() <= TAKEOFF_DONE_TOLERANCE_M {
                        self.change_mode(
                            ModeState::Hold,
                            Entry::KeepTarget,
                            Some((Severity::Info, "Takeoff complete: holding")),
                        );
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
            ModeState::Land => self.descend(view, params),
            ModeState::Return(r) => match r.phase {
                ReturnPhase::Climb => {
                    if self.refgen.settled() {
                        if let Some(r) = self.mode.return_mut() {
                            r.phase = ReturnPhase::Cruise;
                        }
                        let z = self.refgen.current().pos_m.z;
                        self.refgen.set_position_target(Vector3::new(0.0, 0.0, z));
                    }
                }
                ReturnPhase::Cruise => {
                    if self.refgen.settled() {
                        if let Some(r) = self.mode.return_mut() {
                            r.phase = ReturnPhase::Descend;
                        }
                        self.say(Severity::Info, "Return: landing at home");
                    }
                }
                ReturnPhase::Descend => self.descend(view, params),
            },
            ModeState::Offboard => {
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
                }
            }
            ModeState::Mission(m) => {
                if let Some(sp) = m.setpoint {
                    let target = frames::ned_to_nwu(sp.pos_ned_m);
                    if sp.kind == SetpointKind::Land {
                        self.descend(view, params);
                    } else {
                        self.refgen.set_position_target(Vector3::new(
                            target.x,
                            target.y,
                            target.z.max(0.0),
                        ));
                    }
                    if sp.yaw_ned_rad.is_finite() {
                        self.refgen
                            .set_yaw_target(frames::yaw_ned_to_paper(sp.yaw_ned_rad));
                    }
                }
            }
            ModeState::Position | ModeState::Hold => {}
        }
        // One land detector for every mode.
        if self.detect_landing(view) {
            return DriveRequest::Idle;
        }
        DriveRequest::Closed(self.refgen.step(dt_s))
    }

    /// Advance the mission executor and act on its events.
    fn step_mission(&mut self, view: &VehicleView) {
        let snapshot = VehicleSnapshot {
            pos_ned_m: frames::nwu_to_ned(view.pos_m),
            yaw_ned_rad: frames::yaw_paper_to_ned(view.yaw_rad),
            landed: !self.airborne(),
        };
        let setpoint = self.mission.update(view.time_us, &snapshot);
        if let Some(m) = self.mode.mission_mut() {
            m.setpoint = setpoint;
        }
        for e in self.mission.take_events() {
            if let ExecEvent::Completed(end) = e {
                self.say(Severity::Info, "Mission complete");
                if end == EndAction::Hold {
                    self.change_mode(ModeState::Hold, Entry::Fresh, None);
                }
            }
            self.events.push(AutopilotEvent::Mission(e));
        }
    }

    /// The landing descent (Land, Return, a mission's land item): MPC_Z_VEL_MAX_DN high up,
    /// MPC_LAND_SPEED for the last [`LAND_SLOW_HEIGHT_M`]; the land detector ends it.
    fn descend(&mut self, view: &VehicleView, params: &ParamTable) {
        let v = if view.pos_m.z > LAND_SLOW_HEIGHT_M {
            params.f(Param::MpcZVelMaxDn)
        } else {
            params.f(Param::MpcLandSpeed)
        };
        self.refgen.set_velocity_target(Vector3::new(0.0, 0.0, -v));
    }

    /// Run the land detector; on a landing the rotors idle (and COM_DISARM_LAND starts). True
    /// when the vehicle landed this step.
    fn detect_landing(&mut self, view: &VehicleView) -> bool {
        let input = LandInput {
            time_us: view.time_us,
            height_m: view.pos_m.z,
            on_ground: view.on_ground,
            vel_mps: view.vel_mps,
            thrust_n: view.thrust_n,
            hover_thrust_n: view.hover_thrust_n,
            setpoint_vel_z_mps: self.refgen.current().vel_mps.z,
        };
        if !self.land_detector.update(&input) {
            return false;
        }
        self.land_detector.reset();
        self.phase = Phase::Ground {
            since_us: view.time_us,
            landed: true,
        };
        self.events.push(AutopilotEvent::Landed);
        self.say(Severity::Info, "Landing detected");
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::command::{CommandResult, OffboardFrame, OffboardSetpoint};
    use crate::autopilot::mission_exec::MissionRunState;

    const DT: f64 = 0.001;

    /// A vehicle that tracks the reference perfectly and rests on the ground: enough to script
    /// the autopilot's time line.
    struct Script {
        ap: Autopilot,
        params: ParamTable,
        view: VehicleView,
    }

    impl Script {
        fn new() -> Self {
            Script {
                ap: Autopilot::new(Geodetic::default()),
                params: ParamTable::new(),
                view: VehicleView {
                    hover_thrust_n: 10.0,
                    on_ground: true,
                    ..Default::default()
                },
            }
        }

        fn cmd(&mut self, c: VehicleCommand) -> CommandResult {
            self.ap.handle(c, &self.view, &self.params).result
        }

        /// Drain the autopilot's events.
        fn events(&mut self) -> Vec<AutopilotEvent> {
            std::iter::from_fn(|| self.ap.pop_event()).collect()
        }

        /// Drain the autopilot's events, keeping the texts.
        fn texts(&mut self) -> Vec<&'static str> {
            self.events()
                .into_iter()
                .filter_map(|e| match e {
                    AutopilotEvent::Text { text, .. } => Some(text),
                    _ => None,
                })
                .collect()
        }

        fn run(&mut self, seconds: f64) -> DriveRequest {
            let mut last = DriveRequest::Idle;
            for _ in 0..(seconds / DT).round() as usize {
                self.view.time_us += 1000;
                last = self.ap.step(&self.view, &self.params, DT);
                if let DriveRequest::Open(u) = last {
                    // A point mass on the ground: it lifts once thrust exceeds hover.
                    let acc = 9.81 * (u[0] / self.view.hover_thrust_n - 1.0);
                    if acc > 0.0 || !self.view.on_ground {
                        self.view.vel_mps.z += acc * DT;
                        self.view.pos_m.z = (self.view.pos_m.z + self.view.vel_mps.z * DT).max(0.0);
                        self.view.on_ground = self.view.pos_m.z <= 0.0;
                    }
                }
                if let DriveRequest::Closed(r) = last {
                    self.view.pos_m = Vector3::new(r.pos_m.x, r.pos_m.y, r.pos_m.z.max(0.0));
                    self.view.vel_mps = if r.pos_m.z <= 0.0 {
                        Vector3::zeros()
                    } else {
                        r.vel_mps
                    };
                    self.view.on_ground = r.pos_m.z <= 0.0;
                }
            }
            last
        }
    }

    #[test]
    fn takeoff_while_disarmed_then_arm_spools_engages_climbs_and_holds() {
        let mut s = Script::new();
        s.params.set(Param::MisTakeoffAlt, 10.0).ok();
        assert_eq!(
            s.cmd(VehicleCommand::Takeoff {
                alt_m: None,
                yaw_ned_rad: None
            }),
            CommandResult::Accepted
        );
        assert_eq!(s.ap.mode(), FlightMode::Takeoff);
        assert_eq!(s.run(0.5), DriveRequest::Idle, "disarmed: rotors idle");
        assert_eq!(
            s.cmd(VehicleCommand::ArmDisarm {
                arm: true,
                force: false
            }),
            CommandResult::Accepted
        );
        match s.run(0.5) {
            DriveRequest::Open(u) => assert!((u[0] - 5.0).abs() < 0.1, "half spooled: {u:?}"),
            other => panic!("expected spool, got {other:?}"),
        }
        assert_eq!(s.ap.landed_state(), LandedState::Takeoff);
        // Past hover thrust the vehicle lifts; still open loop until 5 cm clear of the ground.
        assert!(
            matches!(s.run(0.6), DriveRequest::Open(_)),
            "engaged before lift-off"
        );
        assert!(
            s.view.pos_m.z > 0.0 && s.view.pos_m.z < 0.05,
            "{:?}",
            s.view.pos_m
        );
        assert!(matches!(s.run(0.3), DriveRequest::Closed(_)));
        assert!(s.ap.airborne());
        s.run(15.0);
        assert_eq!(s.ap.mode(), FlightMode::Hold);
        assert_eq!(s.ap.landed_state(), LandedState::InAir);
        assert!((s.view.pos_m.z - 10.0).abs() < 0.03, "{:?}", s.view.pos_m);
        // Disarm in flight is refused unless forced.
        assert_eq!(
            s.cmd(VehicleCommand::ArmDisarm {
                arm: false,
                force: false
            }),
            CommandResult::Denied
        );
        assert!(s.ap.armed());
    }

    #[test]
    fn land_detects_the_ground_and_disarms_after_com_disarm_land() {
        let mut s = Script::new();
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(488.0 + 4.0),
            yaw_ned_rad: None,
        });
        s.run(12.0);
        assert!(
            (s.view.pos_m.z - 4.0).abs() < 0.03,
            "AMSL param 7 read as 4 m: {:?}",
            s.view.pos_m
        );
        assert_eq!(
            s.cmd(VehicleCommand::Land { yaw_ned_rad: None }),
            CommandResult::Accepted
        );
        s.run(1.0);
        assert_eq!(s.ap.landed_state(), LandedState::Landing);
        s.run(10.0);
        assert_eq!(s.ap.landed_state(), LandedState::OnGround);
        assert!(!s.ap.armed(), "auto-disarmed");
        let texts = s.texts();
        assert!(
            texts.contains(&"Landing detected") && texts.contains(&"Landed: disarmed"),
            "{texts:?}"
        );
    }

    #[test]
    fn reposition_goes_to_the_global_target_keeping_nan_components() {
        let mut s = Script::new();
        assert_eq!(
            s.cmd(VehicleCommand::Reposition {
                speed_mps: None,
                yaw_ned_rad: None,
                target: GlobalTarget {
                    lat_deg: None,
                    lon_deg: None,
                    alt_m: Some(5.0),
                    alt_ref: AltitudeRef::Home
                }
            }),
            CommandResult::TemporarilyRejected,
            "not flying"
        );
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(5.0),
            yaw_ned_rad: None,
        });
        s.run(10.0);
        let home = Geodetic::default();
        let goal = frames::ned_to_geodetic(&home, Vector3::new(20.0, -10.0, 0.0));
        let r = s.cmd(VehicleCommand::Reposition {
            speed_mps: Some(4.0),
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: Some(goal.lat_deg),
                lon_deg: Some(goal.lon_deg),
                alt_m: None,
                alt_ref: AltitudeRef::Amsl,
            },
        });
        assert_eq!(r, CommandResult::Accepted);
        s.run(15.0);
        // NED (20, -10) is NWU (20, 10); the altitude was kept.
        assert!(
            (s.view.pos_m - Vector3::new(20.0, 10.0, 5.0)).norm() < 0.05,
            "{:?}",
            s.view.pos_m
        );
    }

    #[test]
    fn targets_over_the_ceiling_or_under_the_ground_are_denied_with_a_reason() {
        let mut s = Script::new();
        let home = Geodetic::default();
        let outcome = |s: &mut Script, c| s.ap.handle(c, &s.view, &s.params);
        let takeoff = |alt_m| VehicleCommand::Takeoff {
            alt_m: Some(alt_m),
            yaw_ned_rad: None,
        };
        // param 7 is AMSL: 1e7 m and home + 501 m are refused, home + 499 m is not.
        let o = outcome(&mut s, takeoff(1e7));
        assert_eq!(
            (o.result, o.reason),
            (
                CommandResult::Denied,
                Some("Takeoff denied: altitude over 500 m above home")
            )
        );
        assert_eq!(
            s.cmd(takeoff(home.alt_amsl_m + 501.0)),
            CommandResult::Denied
        );
        assert_eq!(
            s.cmd(takeoff(home.alt_amsl_m + 499.0)),
            CommandResult::Accepted
        );
        assert_eq!(
            s.cmd(takeoff(home.alt_amsl_m + 5.0)),
            CommandResult::Accepted
        );
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        s.run(10.0);
        let to = |alt_m| VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: None,
                lon_deg: None,
                alt_m: Some(alt_m),
                alt_ref: AltitudeRef::Home,
            },
        };
        let o = outcome(&mut s, to(MAX_HEIGHT_ABOVE_HOME_M + 1.0));
        assert_eq!(
            (o.result, o.reason),
            (
                CommandResult::Denied,
                Some("Reposition denied: altitude over 500 m above home")
            )
        );
        let o = outcome(&mut s, to(-1.0));
        assert_eq!(
            (o.result, o.reason),
            (
                CommandResult::Denied,
                Some("Reposition denied: altitude below home (the ground)")
            )
        );
        assert_eq!(s.cmd(to(8.0)), CommandResult::Accepted);
        s.run(10.0);
        assert!((s.view.pos_m.z - 8.0).abs() < 0.05, "{:?}", s.view.pos_m);
    }

    #[test]
    fn an_offboard_setpoint_out_of_range_is_refused_with_a_text_once_a_second() {
        let mut s = Script::new();
        let high = OffboardSetpoint {
            frame: OffboardFrame::LocalNed,
            position: Some(Vector3::new(0.0, 0.0, -(MAX_HEIGHT_ABOVE_HOME_M + 1.0))),
            velocity_ned_mps: None,
            yaw_ned_rad: None,
            yaw_rate_ned_radps: None,
        };
        let far = OffboardSetpoint {
            position: Some(Vector3::new(MAX_RANGE_M, 1.0, -5.0)),
            ..high
        };
        let mut texts = Vec::new();
        for k in 0..40 {
            // 20 Hz for 2 s; one text per second.
            let sp = if k % 2 == 0 { high } else { far };
            assert_eq!(s.cmd(VehicleCommand::Offboard(sp)), CommandResult::Denied);
            s.run(0.05);
            texts.extend(s.texts());
        }
        assert_eq!(
            texts,
            [
                "Offboard setpoint refused: over 500 m above home",
                "Offboard setpoint refused: over 500 m above home"
            ]
        );
        // Refused setpoints are no stream: Offboard cannot engage on them.
        assert_eq!(
            s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
            CommandResult::Denied
        );
        let ok = OffboardSetpoint {
            position: Some(Vector3::new(
                f64::NAN,
                f64::NAN,
                -(MAX_HEIGHT_ABOVE_HOME_M - 1.0),
            )),
            ..high
        };
        assert_eq!(s.cmd(VehicleCommand::Offboard(ok)), CommandResult::Accepted);
        assert_eq!(
            s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
            CommandResult::Accepted
        );
    }

    #[test]
    fn offboard_needs_a_fresh_setpoint_and_falls_back_to_hold() {
        let mut s = Script::new();
        assert_eq!(
            s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
            CommandResult::Denied
        );
        let sp = OffboardSetpoint {
            frame: OffboardFrame::LocalNed,
            position: Some(Vector3::new(0.0, 0.0, -3.0)),
            velocity_ned_mps: None,
            yaw_ned_rad: None,
            yaw_rate_ned_radps: None,
        };
        s.cmd(VehicleCommand::Offboard(sp));
        assert_eq!(
            s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
            CommandResult::Accepted
        );
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        for _ in 0..200 {
            s.cmd(VehicleCommand::Offboard(sp));
            s.run(0.05);
        }
        assert_eq!(s.ap.mode(), FlightMode::Offboard);
        assert!(
            (s.view.pos_m.z - 3.0).abs() < 0.05,
            "offboard took off to 3 m: {:?}",
            s.view.pos_m
        );
        s.run(1.2); // stream stops: COM_OF_LOSS_T = 1 s
        assert_eq!(s.ap.mode(), FlightMode::Hold);
    }

    #[test]
    fn failure_injection_is_gated_and_limited_to_motors() {
        let mut s = Script::new();
        let inj = |t, i| VehicleCommand::InjectFailure {
            unit: FAILURE_UNIT_MOTOR,
            failure_type: t,
            instance: i,
        };
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 2)), CommandResult::Accepted);
        assert_eq!(s.ap.motor_failed(), [false, true, false, false]);
        assert!(s.events().contains(&AutopilotEvent::RotorsChanged));
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 0)), CommandResult::Accepted);
        assert_eq!(s.ap.motor_failed(), [true; 4]);
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OK, 0)), CommandResult::Accepted);
        assert_eq!(s.ap.motor_failed(), [false; 4]);
        assert_eq!(s.cmd(inj(2, 1)), CommandResult::Unsupported, "STUCK");
        assert_eq!(
            s.cmd(VehicleCommand::InjectFailure {
                unit: 4,
                failure_type: 1,
                instance: 0
            }),
            CommandResult::Unsupported,
            "GPS"
        );
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 5)), CommandResult::Denied);
        // Disabled: no new failure, but one injected before can still be cleared.
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 3)), CommandResult::Accepted);
        s.params.set(Param::SysFailureEn, 0.0).ok();
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OFF, 1)), CommandResult::Denied);
        assert_eq!(s.ap.motor_failed(), [false, false, true, false]);
        assert_eq!(s.cmd(inj(FAILURE_TYPE_OK, 3)), CommandResult::Accepted);
        assert_eq!(s.ap.motor_failed(), [false; 4]);
    }

    #[test]
    fn armed_on_the_ground_without_takeoff_auto_disarms() {
        let mut s = Script::new();
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        assert_eq!(
            s.cmd(VehicleCommand::ArmDisarm {
                arm: true,
                force: false
            }),
            CommandResult::Accepted,
            "idempotent"
        );
        s.run(9.9);
        assert!(s.ap.armed());
        s.run(0.2);
        assert!(!s.ap.armed());
        assert_eq!(
            s.cmd(VehicleCommand::SetMode { main: 1, sub: 0 }),
            CommandResult::Denied,
            "MANUAL needs RC"
        );
        assert_eq!(
            s.cmd(VehicleCommand::ReturnToLaunch),
            CommandResult::Denied,
            "not flying"
        );
    }

    #[test]
    fn return_climbs_flies_home_lands_and_disarms() {
        let mut s = Script::new();
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(5.0),
            yaw_ned_rad: None,
        });
        s.run(8.0);
        let home = Geodetic::default();
        let away = frames::ned_to_geodetic(&home, Vector3::new(-30.0, 20.0, 0.0));
        s.cmd(VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: Some(away.lat_deg),
                lon_deg: Some(away.lon_deg),
                alt_m: None,
                alt_ref: AltitudeRef::Amsl,
            },
        });
        s.run(15.0);
        assert!(
            (s.view.pos_m - Vector3::new(-30.0, -20.0, 5.0)).norm() < 0.05,
            "{:?}",
            s.view.pos_m
        );
        // QGC "pause": all NaN stops where it is.
        let none = GlobalTarget {
            lat_deg: None,
            lon_deg: None,
            alt_m: None,
            alt_ref: AltitudeRef::Amsl,
        };
        assert_eq!(
            s.cmd(VehicleCommand::Reposition {
                speed_mps: None,
                yaw_ned_rad: None,
                target: none
            }),
            CommandResult::Accepted
        );
        assert_eq!(
            s.cmd(VehicleCommand::ReturnToLaunch),
            CommandResult::Accepted
        );
        assert_eq!(s.ap.mode(), FlightMode::Return);
        let mut max_z: f64 = 0.0;
        for _ in 0..600 {
            s.run(0.1);
            max_z = max_z.max(s.view.pos_m.z);
        }
        assert!(
            (max_z - 30.0).abs() < 0.05,
            "climbed to RTL_RETURN_ALT: {max_z}"
        );
        assert!(
            s.view.pos_m.xy().norm() < 0.05 && s.view.pos_m.z.abs() < 1e-6,
            "{:?}",
            s.view.pos_m
        );
        assert!(!s.ap.armed());
        assert_eq!(s.ap.landed_state(), LandedState::OnGround);
    }

    fn arm(s: &mut Script) {
        s.cmd(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
    }

    fn mode_changes(events: &[AutopilotEvent]) -> Vec<(FlightMode, FlightMode)> {
        events
            .iter()
            .filter_map(|e| match *e {
                AutopilotEvent::ModeChanged { from, to } => Some((from, to)),
                _ => None,
            })
            .collect()
    }

    fn velocity_setpoint(down_mps: f64) -> OffboardSetpoint {
        OffboardSetpoint {
            frame: OffboardFrame::LocalNed,
            position: None,
            velocity_ned_mps: Some(Vector3::new(0.0, 0.0, down_mps)),
            yaw_ned_rad: None,
            yaw_rate_ned_radps: None,
        }
    }

    /// Every path that changes the mode (commands, the autopilot's own decisions) yields exactly
    /// one ModeChanged event, and a request that changes nothing yields none.
    #[test]
    fn every_mode_change_yields_exactly_one_heartbeat_event() {
        use FlightMode::*;
        let mut s = Script::new();
        arm(&mut s);
        assert_eq!(
            s.events(),
            [
                AutopilotEvent::ArmedChanged { armed: true },
                AutopilotEvent::Text {
                    severity: Severity::Info,
                    text: "Armed"
                }
            ]
        );
        let expect = |s: &mut Script, what: &str, want: &[(FlightMode, FlightMode)]| {
            let got = mode_changes(&s.events());
            assert_eq!(got, want, "{what}");
        };
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(5.0),
            yaw_ned_rad: None,
        });
        expect(&mut s, "takeoff", &[(Hold, Takeoff)]);
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(6.0),
            yaw_ned_rad: None,
        });
        expect(&mut s, "a second takeoff: new height, same mode", &[]);
        s.run(10.0);
        expect(&mut s, "takeoff complete", &[(Takeoff, Hold)]);
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
        expect(&mut s, "SET_MODE Position", &[(Hold, Position)]);
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
        expect(&mut s, "a resend", &[]);
        let here = Geodetic::default();
        s.cmd(VehicleCommand::Reposition {
            speed_mps: None,
            yaw_ned_rad: None,
            target: GlobalTarget {
                lat_deg: Some(here.lat_deg),
                lon_deg: Some(here.lon_deg),
                alt_m: None,
                alt_ref: AltitudeRef::Amsl,
            },
        });
        expect(&mut s, "reposition", &[(Position, Hold)]);
        s.cmd(VehicleCommand::Offboard(velocity_setpoint(0.0)));
        s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 });
        expect(&mut s, "offboard", &[(Hold, Offboard)]);
        s.run(1.2);
        expect(&mut s, "stream lost", &[(Offboard, Hold)]);
        s.cmd(VehicleCommand::ReturnToLaunch);
        expect(&mut s, "RTL", &[(Hold, Return)]);
        s.cmd(VehicleCommand::ReturnToLaunch);
        expect(&mut s, "RTL again restarts the climb, same mode", &[]);
        s.cmd(VehicleCommand::Land { yaw_ned_rad: None });
        expect(&mut s, "land", &[(Return, Land)]);
        s.run(15.0);
        let events = s.events();
        assert!(
            mode_changes(&events).is_empty(),
            "landing is no mode change"
        );
        assert_eq!(
            events.iter().filter(|e| e.wants_heartbeat()).count(),
            2,
            "landed, disarmed: {events:?}"
        );
        assert!(!s.ap.armed());
    }

    /// A mission being flown and replaced: the autopilot's own change to Hold, said once.
    #[test]
    fn a_mission_replaced_in_flight_holds_with_one_change_and_one_text() {
        let mut s = Script::new();
        let home = Geodetic::default();
        let wp = |north_m: f64| {
            let g = frames::ned_to_geodetic(&home, Vector3::new(north_m, 0.0, 0.0));
            MissionItem {
                command: 16,
                frame: 3,
                params: [0.0, 0.0, 0.0, f32::NAN],
                x: (g.lat_deg * 1e7).round() as i32,
                y: (g.lon_deg * 1e7).round() as i32,
                z: 5.0,
                autocontinue: 1,
                current: 0,
            }
        };
        s.ap.load_mission(&[wp(10.0), wp(20.0)], &s.params);
        arm(&mut s);
        assert_eq!(
            s.cmd(VehicleCommand::SetFlightMode(FlightMode::Mission)),
            CommandResult::Accepted
        );
        s.run(3.0);
        assert!(s.ap.mission_setpoint().is_some());
        s.events();
        s.ap.load_mission(&[wp(5.0)], &s.params);
        let events = s.events();
        assert_eq!(
            mode_changes(&events),
            [(FlightMode::Mission, FlightMode::Hold)]
        );
        assert!(events.contains(&AutopilotEvent::Text {
            severity: Severity::Warning,
            text: "Mission replaced: holding"
        }));
        assert_eq!(s.ap.mission_setpoint(), None, "Mission's data went with it");
        let (seq, state, in_mission) = s.ap.mission_progress();
        assert_eq!(
            (seq, state, in_mission),
            (0, MissionRunState::NotStarted, false)
        );
    }

    /// Offboard velocity setpoints bring the vehicle down: the land detector (not only Land
    /// mode's) sees the landing, and COM_DISARM_LAND disarms.
    #[test]
    fn offboard_descending_onto_the_ground_lands_and_disarms() {
        let mut s = Script::new();
        arm(&mut s);
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(3.0),
            yaw_ned_rad: None,
        });
        s.run(8.0);
        assert!((s.view.pos_m.z - 3.0).abs() < 0.05, "{:?}", s.view.pos_m);
        s.cmd(VehicleCommand::Offboard(velocity_setpoint(0.5)));
        assert_eq!(
            s.cmd(VehicleCommand::SetMode { main: 6, sub: 0 }),
            CommandResult::Accepted
        );
        s.events();
        let mut landed_at = None;
        for k in 0..240 {
            // 20 Hz for 12 s.
            s.cmd(VehicleCommand::Offboard(velocity_setpoint(0.5)));
            s.run(0.05);
            if landed_at.is_none() && s.ap.landed_state() == LandedState::OnGround {
                landed_at = Some(k);
            }
        }
        let texts = s.texts();
        assert!(
            texts.contains(&"Landing detected") && texts.contains(&"Landed: disarmed"),
            "{texts:?}"
        );
        assert!(!s.ap.armed());
        assert_eq!(s.ap.mode(), FlightMode::Offboard, "PX4 stays in Offboard");
        // 3 m at 0.5 m/s: 6 s, plus about 2 s of the reference's jerk-limited start, then 0.3 s
        // to detect.
        let t = landed_at.map(|k| k as f64 * 0.05);
        assert!(t.is_some_and(|t| (7.0..9.5).contains(&t)), "{t:?}");
    }

    /// Position / Hold at a setpoint on the ground rests there: no descending setpoint, no
    /// landing (as PX4). Asked to descend from there (Land), it lands at once.
    #[test]
    fn resting_on_the_ground_at_the_setpoint_is_no_landing_until_a_setpoint_descends() {
        let mut s = Script::new();
        arm(&mut s);
        s.cmd(VehicleCommand::Takeoff {
            alt_m: Some(3.0),
            yaw_ned_rad: None,
        });
        s.run(8.0);
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
        let ground = GlobalTarget {
            lat_deg: None,
            lon_deg: None,
            alt_m: Some(0.0),
            alt_ref: AltitudeRef::Home,
        };
        assert_eq!(
            s.cmd(VehicleCommand::Reposition {
                speed_mps: None,
                yaw_ned_rad: None,
                target: ground
            }),
            CommandResult::Accepted
        );
        s.run(15.0);
        assert!(s.view.pos_m.z < 0.01, "{:?}", s.view.pos_m);
        assert!(s.ap.armed() && s.ap.airborne(), "resting, not landed");
        assert_eq!(s.ap.land_stage(), LandStage::Flying);
        s.cmd(VehicleCommand::SetMode { main: 3, sub: 0 });
        s.run(5.0);
        assert!(s.ap.armed() && s.ap.airborne(), "Position too");
        s.events();
        s.cmd(VehicleCommand::Land { yaw_ned_rad: None });
        // The descent's jerk-limited start takes about 1.3 s to pass 0.1 m/s, then 0.3 s.
        s.run(2.5);
        assert_eq!(s.ap.landed_state(), LandedState::OnGround);
        assert!(s.texts().contains(&"Landing detected"));
    }
}
