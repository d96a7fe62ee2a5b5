//! The autopilot: arming, PX4 flight modes, the takeoff spool-up, Return, failure injection; it
//! yields what drives the rotors each tick.
//!
//! Owns the state every mode shares (arming, the flight phase ground / spool-up / airborne,
//! the reference generator, speed overrides, home, the loaded mission) and orchestrates the
//! parts with their own modules: the active mode and its data ([`super::mode_state`]), the land
//! detector ([`super::land_detector`]), the offboard setpoint stream ([`super::offboard`]) and the
//! event outbox ([`super::events`]). Every mode change goes through `Autopilot::change_mode`.
//! Commands are handled in `commands.rs`, what each mode does in flight in `flight.rs`.
//!
//! Pure: time, the measured vehicle state and the parameters are passed in; it never sees
//! sockets, tokio, the wall clock or the simulation itself. Paper frame (NWU) inside; MAVLink
//! values (NED, AMSL) are converted through `crate::frames` on the way in.

use nalgebra::Vector3;

use super::events::{AutopilotEvent, EventQueue, Severity};
use super::land_detector::{LandDetector, LandInput, LandStage};
use super::manual::{AttitudeModeState, ManualControl};
use super::mode::{FlightMode, LandedState};
use super::mode_state::{ActiveMode, Entry, ModeState};
use super::offboard::OffboardStream;
use super::params::{Param, ParamTable};
use crate::autopilot::mission_exec::{
    ExecConfig, MissionExecutor, MissionRunState, MissionSetpoint, VehicleSnapshot,
};
use crate::control::reference::{ReferenceGenerator, ReferenceLimits};
use crate::control::{AttitudeTarget, Reference};
use crate::frames::{self, Geodetic};
use crate::plan::MissionItem;

mod commands;
#[cfg(test)]
mod descend_tests;
mod flight;
mod follow_flight;
mod manual_flight;
mod nav;
#[cfg(test)]
mod orbit_tests;
mod return_flight;
mod safety;
#[cfg(test)]
mod safety_tests;
#[cfg(test)]
mod test_support;
#[cfg(test)]
mod tests;

/// Below this height a landing descends at MPC_LAND_SPEED (m), PX4's MPC_LAND_ALT2-like.
const LAND_SLOW_HEIGHT_M: f64 = 5.0;
/// The open-loop spool-up ramps thrust to hover thrust over COM_SPOOLUP_TIME, then within
/// [`LIFTOFF_RAMP_S`] up to this fraction of it while waiting for lift-off, and engages the
/// controller at lift-off, or after this many spool-up times.
const LIFTOFF_THRUST_FRAC: f64 = 1.2;
/// Past hover thrust the spool-up steps up to [`LIFTOFF_THRUST_FRAC`] this fast (s): the
/// vehicle is 5 cm clear about 0.25 s after the spool-up (PX4 climbs right after it).
const LIFTOFF_RAMP_S: f64 = 0.1;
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
    /// What the navigation estimator says (default: no estimator, every check passes).
    pub nav: super::nav_failsafe::NavView,
    /// The battery's warning level (BAT_*_THR).
    pub battery_warning: crate::plant::battery::BatteryWarning,
    /// Flight time the battery has left at the present draw (s), if known.
    pub flight_time_left_s: Option<f64>,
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
    /// The attitude law on this target (the stick modes, offboard attitude).
    Attitude(AttitudeTarget),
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
    /// Sensor failures injected by MAV_CMD_INJECT_FAILURE (the sensor model applies them).
    sensor_failures: crate::sensors::failure::SensorFailures,
    /// The navigation failsafe's state ([`super::nav_failsafe`]).
    nav_failsafe: super::nav_failsafe::NavFailsafeState,
    crashed: bool,
    /// A Hold asked for while a takeoff was spooling up: the takeoff goes on to this height
    /// (m above home), then the vehicle holds there (MAVSDK's goto_location switches to Hold
    /// right after takeoff(); on PX4 that does not cancel the takeoff).
    liftoff_hold_m: Option<f64>,
    /// The last vehicle seen (by a step or a command); its time is "now".
    view: VehicleView,
    events: EventQueue,
    /// Geofence, rally points, the return's plan and the failsafes (`safety.rs`).
    safety: safety::Safety,
    /// Manual control (MANUAL_CONTROL as RC): the sticks and the present / lost state.
    manual: ManualControl,
    /// The RC-loss failsafe.
    /// The attitude-level stick modes' state (heading setpoint, altitude held).
    stick_state: AttitudeModeState,
    /// Offboard attitude: the heading slewed toward the setpoint's.
    offboard_yaw_sp_rad: Option<f64>,
    /// Position mode: the altitude held while the horizontal sticks move the vehicle.
    position_z_hold_m: Option<f64>,
    /// Follow-me's target estimator and follow state (reset on entering AUTO.FOLLOW_TARGET).
    follow: super::follow::FollowMe,
    /// The last airborne step drove the attitude law (the reference generator is stale).
    attitude_level: bool,
    /// The climb rate an attitude-level drive asks for (the land detector's descent intent).
    attitude_climb_sp_mps: Option<f64>,
    /// The last airborne step flew the navigation failsafe's Descend on attitude.
    descend_on_attitude: bool,
    /// DO_SET_ACTUATOR's actuator set (commands and mission items).
    actuators: super::actuators::ActuatorSet,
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
            sensor_failures: crate::sensors::failure::SensorFailures::NONE,
            nav_failsafe: super::nav_failsafe::NavFailsafeState::default(),
            crashed: false,
            liftoff_hold_m: None,
            view: VehicleView::default(),
            events: EventQueue::new(),
            safety: safety::Safety::default(),
            manual: ManualControl::new(),
            stick_state: AttitudeModeState::default(),
            position_z_hold_m: None,
            follow: super::follow::FollowMe::new(&super::follow::FollowConfig::default()),
            offboard_yaw_sp_rad: None,
            attitude_level: false,
            attitude_climb_sp_mps: None,
            descend_on_attitude: false,
            actuators: super::actuators::ActuatorSet::default(),
        }
    }

    /// The orbit flown, in Orbit, as ORBIT_EXECUTION_STATUS reports it (centre geodetic).
    pub fn orbit_status(&self) -> Option<super::orbit::OrbitStatus> {
        let ModeState::Orbit(o) = self.mode.state() else {
            return None;
        };
        let centre = frames::ned_to_geodetic(
            &self.home,
            frames::nwu_to_ned(Vector3::new(o.centre_m.x, o.centre_m.y, o.height_m)),
        );
        Some(super::orbit::OrbitStatus {
            radius_m: o.signed_radius_m(),
            lat_deg: centre.lat_deg,
            lon_deg: centre.lon_deg,
            alt_amsl_m: centre.alt_amsl_m,
        })
    }

    /// The actuator set DO_SET_ACTUATOR drives (the outputs routed to it by PWM_MAIN_FUNCn).
    pub fn actuator_set(&self) -> &super::actuators::ActuatorSet {
        &self.actuators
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
        self.liftoff_hold_m = None;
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
            default_acceptance_radius_m: params.f(Param::NavAccRad),
            alt_acceptance_m: params.f(Param::NavMcAltRad),
            corner_acc_mps2: params.f(Param::MpcXyTrajP) * params.f(Param::MpcAccHor),
            yaw_mode: params.i(Param::MpcYawMode),
            ..ExecConfig::default()
        };
        self.mission = MissionExecutor::new(config, self.home);
        self.mission.load(items);
        self.safety.route = crate::autopilot::rtl::MissionRoute::from_items(items, &self.home);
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

    fn disarm(&mut self, why: &'static str) {
        self.liftoff_hold_m = None;
        self.set_armed(false);
        self.phase = Phase::Ground {
            since_us: self.now_us(),
            landed: false,
        };
        self.land_detector.reset();
        self.say(Severity::Info, why);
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
        self.step_nav_failsafe(view, params);
        self.step_manual(view, params);
        self.step_safety(view, params);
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
                if !lifted && frac < LIFTOFF_TIMEOUT_FRAC && self.wants_takeoff(params) {
                    let past_s = (elapsed_s - spool_s).max(0.0);
                    let extra = (LIFTOFF_THRUST_FRAC - 1.0) * (past_s / LIFTOFF_RAMP_S).min(1.0);
                    let u1 = view.hover_thrust_n * (frac.clamp(0.0, 1.0) + extra);
                    return DriveRequest::Open([u1, 0.0, 0.0, 0.0]);
                }
                if !self.wants_takeoff(params) {
                    self.phase = Phase::Ground {
                        since_us: view.time_us,
                        landed: false,
                    };
                    return DriveRequest::Idle;
                }
                // Engage: the reference starts where the vehicle is, moving as it moves (the
                // spool-up has it climbing already: no dip at engagement).
                self.phase = Phase::Airborne;
                self.refgen.set_limits(self.limits(params));
                let climb = Vector3::new(0.0, 0.0, view.vel_mps.z.max(0.0));
                self.refgen.reset_moving(view.pos_m, climb, view.yaw_rad);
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
        if self.wants_takeoff(params) && !self.crashed {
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

    /// Run the land detector; on a landing the rotors idle (and COM_DISARM_LAND starts). True
    /// when the vehicle landed this step.
    fn detect_landing(&mut self, view: &VehicleView) -> bool {
        // A velocity the estimator does not vouch for is no movement: PX4's land detector
        // counts a horizontal movement "not known" as none (a dead-reckoned velocity running
        // away on the ground kept the vehicle armed). Vertically PX4 instead waits for 8 s of
        // minimum thrust; here Descend without a vertical velocity cuts the thrust in ground
        // contact (`flight.rs`, `descend_target`) and the trigger time ends it.
        let flags = view.nav.flags;
        let known = |valid: bool, v: f64| if !view.nav.known || valid { v } else { 0.0 };
        let vel_mps = Vector3::new(
            known(flags.velocity_horiz, view.vel_mps.x),
            known(flags.velocity_horiz, view.vel_mps.y),
            known(flags.velocity_vert, view.vel_mps.z),
        );
        let input = LandInput {
            time_us: view.time_us,
            height_m: view.pos_m.z,
            on_ground: view.on_ground,
            vel_mps,
            thrust_n: view.thrust_n,
            hover_thrust_n: view.hover_thrust_n,
            setpoint_vel_z_mps: self
                .attitude_climb_sp_mps
                .unwrap_or(self.refgen.current().vel_mps.z),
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
