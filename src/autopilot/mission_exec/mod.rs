//! Mission execution (PX4 AUTO.MISSION semantics) as a pure state machine: given the stored
//! items, home, the vehicle's NED position/yaw/landed flag and the simulation time, it yields the
//! active setpoint and reports progress (current seq, reached items, mission state, how the
//! mission ended).
//!
//! It owns the executor's progress (current seq, item phase, DO_JUMP counters, commanded speed
//! and yaw). It never touches MAVLink, sockets, the wall clock, the reference generator or the
//! controller: the autopilot feeds it [`VehicleSnapshot`]s, turns [`MissionSetpoint`]s into
//! reference-generator goals, and forwards [`ExecEvent`]s to the link (MISSION_CURRENT,
//! MISSION_ITEM_REACHED, STATUSTEXT). Geodetic item positions become NED through
//! `crate::frames` only.
//!
//! Time is simulation time in microseconds (`now_us`, the `SimTime` count). Positions are NED
//! metres relative to home; yaw is the NED yaw (clockwise from north, radians).
//!
//! Item semantics (multicopter, PX4-like; the choices are documented per item):
//! - `NAV_WAYPOINT`: fly to x/y/z; reached inside the acceptance sphere (p2, or
//!   [`ExecConfig::default_acceptance_radius_m`] when p2 <= 0 or NaN); then hold p1 s. Yaw p4
//!   (deg), NaN = face along the leg. `NAV_LOITER_TURNS`, `NAV_LOITER_TO_ALT` and
//!   `NAV_SPLINE_WAYPOINT` are flown as plain waypoints.
//! - `NAV_TAKEOFF`: climb vertically at the current horizontal position to z (its lat/lon are
//!   not used); reached within [`ExecConfig::alt_acceptance_m`]. The setpoint kind is
//!   [`SetpointKind::Takeoff`] while the vehicle is still landed.
//! - `NAV_LAND`: fly to x/y at the current altitude (x = y = 0: land here), then
//!   [`SetpointKind::Land`] until the vehicle reports landed.
//! - `NAV_RETURN_TO_LAUNCH`: climb to [`ExecConfig::rtl_return_alt_m`] (if lower), fly home,
//!   land.
//! - `NAV_LOITER_TIME`: fly to the position, hold p1 s. `NAV_LOITER_UNLIM`: hold there until the
//!   current item is changed. `NAV_DELAY`: hold where the vehicle is for p1 s (p1 < 0, a time of
//!   day, is skipped).
//! - `DO_CHANGE_SPEED`: p2 > 0 sets the horizontal speed of the following legs (clamped to
//!   [`ExecConfig::max_speed_mps`]); -2 restores the default; -1 no change.
//! - `DO_SET_ACTUATOR`: done at once, handed to the autopilot as [`ExecEvent::SetActuator`]
//!   (p1..p4, x / y scaled by 1e7, z the set: `crate::autopilot::actuators`).
//! - `DO_JUMP`: jump to seq p1 while its counter is below p2, then continue.
//! - `CONDITION_YAW`: hold position and turn to p1 deg (p4 = 1: relative; p3 = -1 turns the
//!   relative angle counter-clockwise); reached within [`ExecConfig::yaw_acceptance_rad`].
//! - Any other command is skipped with an [`ExecEvent::Skipped`] (the item stays stored).
//! - A mission started on the ground whose first navigation item is not a TAKEOFF (MAVSDK's
//!   plain waypoint missions) first climbs vertically to
//!   [`ExecConfig::implicit_takeoff_alt_m`] ([`SetpointKind::Takeoff`]), as PX4 does.
//! - An item with autocontinue 0 holds at its position after it is reached until the current
//!   item is changed.
//!
//! After the last item the mission is COMPLETE; [`MissionExecutor::end_action`] says whether the
//! vehicle landed (a final LAND/RTL) or should Hold.
//!
//! Each item is parsed once, at [`MissionExecutor::load`], into a typed [`MissionCommand`]
//! ([`item`]); starting the current item calls one function per command, and every item ends
//! through one path: reached (or skipped), then the next item.

pub mod item;

use nalgebra::Vector3;

use crate::frames::Geodetic;
use crate::plan::MissionItem;
use item::wrap_pi;
pub use item::{Altitude, ItemPosition, MissionCommand, PlannedItem, SpeedChange, YawTarget};

/// Tunables, with PX4-like defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExecConfig {
    /// Horizontal speed of a leg until a DO_CHANGE_SPEED (PX4 MPC_XY_CRUISE, m/s).
    pub default_speed_mps: f64,
    /// Upper bound for DO_CHANGE_SPEED (PX4 MPC_XY_VEL_MAX, m/s).
    pub max_speed_mps: f64,
    /// Acceptance sphere when an item gives none (m).
    pub default_acceptance_radius_m: f64,
    /// Vertical acceptance for takeoff and RTL climb (PX4 NAV_MC_ALT_RAD, m).
    pub alt_acceptance_m: f64,
    /// RTL return altitude above home (PX4 RTL_RETURN_ALT, m).
    pub rtl_return_alt_m: f64,
    /// Heading tolerance for CONDITION_YAW (rad).
    pub yaw_acceptance_rad: f64,
    /// Climb before the first leg when a mission starts on the ground without a TAKEOFF item
    /// (PX4 MIS_TAKEOFF_ALT, m above home).
    pub implicit_takeoff_alt_m: f64,
    /// The acceleration a corner at a pass-through waypoint is planned with (PX4
    /// MPC_XY_TRAJ_P * MPC_ACC_HOR, m/s^2).
    pub corner_acc_mps2: f64,
    /// Heading on the legs (PX4 MPC_YAW_MODE): 0 and 4 towards the waypoint, 1 towards home,
    /// 2 away from home, 3 along the trajectory.
    pub yaw_mode: i32,
}

impl Default for ExecConfig {
    fn default() -> Self {
        ExecConfig {
            default_speed_mps: 5.0,
            max_speed_mps: 12.0,
            default_acceptance_radius_m: 2.0,
            alt_acceptance_m: 0.8,
            rtl_return_alt_m: 30.0,
            yaw_acceptance_rad: 5f64.to_radians(),
            implicit_takeoff_alt_m: 2.5,
            corner_acc_mps2: 0.5 * 3.0,
            yaw_mode: 0,
        }
    }
}

/// What the executor needs to know about the vehicle each update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSnapshot {
    /// Position relative to home, NED (m).
    pub pos_ned_m: Vector3<f64>,
    /// NED yaw (rad).
    pub yaw_ned_rad: f64,
    /// On the ground (landed detector).
    pub landed: bool,
}

/// How the autopilot should fly the setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointKind {
    /// Go to / hold the position.
    Position,
    /// Take off (spool up, then climb) to the position.
    Takeoff,
    /// Descend at landing speed over the position until landed.
    Land,
}

/// The active setpoint while the mission is ACTIVE.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionSetpoint {
    /// How to fly it.
    pub kind: SetpointKind,
    /// Target position relative to home, NED (m).
    pub pos_ned_m: Vector3<f64>,
    /// Target NED yaw (rad).
    pub yaw_ned_rad: f64,
    /// Horizontal speed for the leg (m/s).
    pub speed_mps: f64,
    /// Hold time at the target (s); infinite for LOITER_UNLIM / autocontinue 0.
    pub hold_s: f64,
    /// Acceptance radius of the item (m).
    pub acceptance_radius_m: f64,
    /// A waypoint without hold time is flown through: where the vehicle goes on to and the
    /// speed it passes at (PX4's corner speed from the angle of the legs).
    pub pass: Option<PassNext>,
}

/// The continuation of a pass-through waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassNext {
    /// The next waypoint, relative to home, NED (m).
    pub next_ned_m: Vector3<f64>,
    /// The speed to pass the waypoint at (m/s).
    pub speed_mps: f64,
}

/// MISSION_STATE as the executor sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionRunState {
    /// No items.
    NoMission,
    /// Loaded, never started (or reset).
    NotStarted,
    /// Being flown.
    Active,
    /// Paused (the autopilot holds).
    Paused,
    /// Past the last item.
    Complete,
}

/// How a completed mission left the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndAction {
    /// Airborne at the end: switch to Hold (PX4 behaviour).
    Hold,
    /// The last navigation item landed the vehicle (LAND or RTL).
    Landed,
}

/// Progress events, for MISSION_CURRENT / MISSION_ITEM_REACHED / STATUSTEXT.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExecEvent {
    /// The current item changed.
    CurrentChanged(u16),
    /// An item was reached / done (MISSION_ITEM_REACHED).
    Reached(u16),
    /// An item the executor does not fly was skipped (worth a STATUSTEXT).
    Skipped {
        /// Its seq.
        seq: u16,
        /// Its command.
        command: u16,
    },
    /// The mission finished.
    Completed(EndAction),
    /// A DO_SET_ACTUATOR item was done: the autopilot applies it.
    SetActuator(crate::autopilot::actuators::SetActuator),
}

/// Phase of the active navigation item.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Flying to the target; then hold `hold_s` (None = forever).
    Approach,
    /// At the target until `until_us` (None = forever).
    Holding { until_us: Option<u64> },
    /// Vertical climb (takeoff, RTL climb).
    Climb,
    /// RTL: flying home at return altitude; since when inside the acceptance radius.
    ReturnHome { near_since_us: Option<u64> },
    /// Descending until landed.
    Landing,
    /// CONDITION_YAW: turning.
    Turning,
    /// Started on the ground with a flying item first: climb here to this point, then approach.
    ImplicitTakeoff { climb_ned_m: Vector3<f64> },
}

/// How a navigation item flies, where its phases differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Nav {
    /// Waypoints and loiters: fly to the point (a mission started on the ground climbs first).
    Position,
    /// Vertical climb to an altitude.
    Takeoff,
    /// Approach at the current altitude, then descend.
    Land,
    /// Climb, fly home, descend.
    ReturnToLaunch,
    /// Hold where the vehicle is (delay, turn).
    Wait,
}

/// How long an item holds once it is reached.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Hold {
    /// This long, or forever when the item's autocontinue is 0.
    ThenContinue(f64),
    /// Until the current item is changed.
    Forever,
    /// This long whatever the autocontinue flag (delay, turn).
    Exactly(f64),
}

/// A navigation item about to be flown, as a variant's function describes it.
#[derive(Debug, Clone, Copy)]
struct Leg {
    nav: Nav,
    phase: Phase,
    target_ned_m: Vector3<f64>,
    yaw_ned_rad: f64,
    acceptance_m: f64,
    hold: Hold,
}

/// What starting the current item did.
#[derive(Debug, Clone, Copy)]
enum Start {
    /// A navigation item to fly.
    Fly(Leg),
    /// An instantaneous item, done: reached, then the next.
    Done,
    /// DO_JUMP taken: the current item moved.
    Jumped,
    /// Not flown: skipped with an event, then the next.
    Skip,
}

/// The navigation item being flown.
#[derive(Debug, Clone, Copy)]
struct ActiveItem {
    seq: u16,
    nav: Nav,
    phase: Phase,
    target_ned_m: Vector3<f64>,
    yaw_ned_rad: f64,
    acceptance_m: f64,
    /// None = hold forever after arrival.
    hold_s: Option<f64>,
    /// Where the leg started (the vehicle when the item became active), NED (m).
    from_ned_m: Vector3<f64>,
}

/// Bound on instantaneous items (DO_*, skips, jumps) processed in one update.
const MAX_INSTANT_STEPS: usize = 64;

/// RTL descends once this close to home (m): the descent holds the horizontal position it
/// starts from, so descending anywhere in the acceptance sphere landed up to its radius off home
/// (PX4 lands at home).
const RTL_LAND_RADIUS_M: f64 = 0.5;

/// ... or once it has been inside the acceptance radius this long (µs), for a vehicle that
/// cannot settle that close (strong wind, a failed rotor).
const RTL_SETTLE_TIMEOUT_US: u64 = 5_000_000;

/// The mission executor. See the module docs.
#[derive(Debug, Clone)]
pub struct MissionExecutor {
    config: ExecConfig,
    items: Vec<MissionItem>,
    /// `items`, parsed at load.
    plan: Vec<PlannedItem>,
    home: Geodetic,
    jump_counts: Vec<u32>,
    state: MissionRunState,
    current: u16,
    active: Option<ActiveItem>,
    speed_mps: f64,
    yaw_ned_rad: f64,
    hold_ned_m: Option<Vector3<f64>>,
    last_nav_landed: bool,
    end: Option<EndAction>,
    last_reached: Option<u16>,
    events: Vec<ExecEvent>,
    /// The autopilot's reference has flown through the active pass-through waypoint.
    passed: bool,
}

impl MissionExecutor {
    /// An executor with no mission.
    pub fn new(config: ExecConfig, home: Geodetic) -> MissionExecutor {
        MissionExecutor {
            config,
            items: Vec::new(),
            plan: Vec::new(),
            home,
            jump_counts: Vec::new(),
            state: MissionRunState::NoMission,
            current: 0,
            active: None,
            speed_mps: config.default_speed_mps,
            yaw_ned_rad: 0.0,
            hold_ned_m: None,
            last_nav_landed: false,
            end: None,
            last_reached: None,
            events: Vec::new(),
            passed: false,
        }
    }

    /// Replace the mission (after an upload, clear or preload). State becomes NOT_STARTED (or
    /// NO_MISSION when empty), current seq 0, counters and speed reset.
    pub fn load(&mut self, items: &[MissionItem]) {
        self.items = items.to_vec();
        self.plan = items.iter().map(item::parse).collect();
        self.jump_counts = vec![0; items.len()];
        self.state = if items.is_empty() {
            MissionRunState::NoMission
        } else {
            MissionRunState::NotStarted
        };
        self.active = None;
        self.end = None;
        self.last_reached = None;
        self.speed_mps = self.config.default_speed_mps;
        self.last_nav_landed = false;
        self.hold_ned_m = None;
        self.current = 0;
        self.events.push(ExecEvent::CurrentChanged(0));
    }

    /// Change home (positions are converted when an item becomes active).
    pub fn set_home(&mut self, home: Geodetic) {
        self.home = home;
    }

    /// The items being executed.
    pub fn items(&self) -> &[MissionItem] {
        &self.items
    }

    /// Current seq (for MISSION_CURRENT).
    pub fn current_seq(&self) -> u16 {
        self.current
    }

    /// Mission state (for MISSION_CURRENT.mission_state).
    pub fn state(&self) -> MissionRunState {
        self.state
    }

    /// How the mission ended, once COMPLETE.
    pub fn end_action(&self) -> Option<EndAction> {
        self.end
    }

    /// The last item reached, if any.
    pub fn last_reached(&self) -> Option<u16> {
        self.last_reached
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<ExecEvent> {
        std::mem::take(&mut self.events)
    }

    /// Start or resume (mode change to Mission, MISSION_START, MAVSDK start). A COMPLETE mission
    /// restarts from seq 0 with fresh jump counters. Returns false when there is no mission.
    pub fn start(&mut self, vehicle: &VehicleSnapshot) -> bool {
        match self.state {
            MissionRunState::NoMission => return false,
            MissionRunState::Complete => {
                self.jump_counts.iter_mut().for_each(|c| *c = 0);
                self.end = None;
                self.set_current_seq(0);
            }
            MissionRunState::Active => return true,
            MissionRunState::NotStarted | MissionRunState::Paused => {}
        }
        self.state = MissionRunState::Active;
        self.active = None;
        self.yaw_ned_rad = vehicle.yaw_ned_rad;
        self.hold_ned_m.get_or_insert(vehicle.pos_ned_m);
        true
    }

    /// MISSION_START with a first item (`MAV_CMD_MISSION_START` param1). Returns false when
    /// `first` is out of range.
    pub fn start_at(&mut self, first: u16, vehicle: &VehicleSnapshot) -> bool {
        if usize::from(first) >= self.items.len() {
            return false;
        }
        if self.state == MissionRunState::Complete {
            self.jump_counts.iter_mut().for_each(|c| *c = 0);
            self.end = None;
        }
        self.set_current_seq(first);
        self.state = MissionRunState::Paused;
        self.start(vehicle)
    }

    /// Pause (the autopilot switches to Hold). The current item is flown again on resume.
    pub fn pause(&mut self) {
        if self.state == MissionRunState::Active {
            self.state = MissionRunState::Paused;
            self.active = None;
        }
    }

    /// MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT (already range-checked by the protocol).
    /// `reset_jumps` resets DO_JUMP counters and makes a COMPLETE mission PAUSED (resumable).
    pub fn set_current(&mut self, seq: u16, reset_jumps: bool) {
        if usize::from(seq) >= self.items.len() {
            return;
        }
        if reset_jumps {
            self.jump_counts.iter_mut().for_each(|c| *c = 0);
            if self.state == MissionRunState::Complete {
                self.state = MissionRunState::Paused;
                self.end = None;
            }
        }
        self.active = None;
        self.set_current_seq(seq);
    }

    /// Advance the mission and return the setpoint to fly, or `None` unless ACTIVE.
    pub fn update(&mut self, now_us: u64, vehicle: &VehicleSnapshot) -> Option<MissionSetpoint> {
        if self.state != MissionRunState::Active {
            return None;
        }
        for _ in 0..MAX_INSTANT_STEPS {
            if self.state != MissionRunState::Active {
                return None;
            }
            if self.active.is_none() && !self.activate(now_us, vehicle) {
                // An instantaneous item was done (or the mission completed): go on.
                if self.state != MissionRunState::Active {
                    return None;
                }
                continue;
            }
            let Some(active) = self.active else { continue };
            if self.step(active, now_us, vehicle) {
                return self.active.map(|a| self.setpoint(&a, vehicle));
            }
            // The nav item finished this update: next.
        }
        // Too many instantaneous items in a row (e.g. jump loops): hold and continue next update.
        self.active
            .map(|a| self.setpoint(&a, vehicle))
            .or_else(|| Some(self.hold_setpoint(vehicle)))
    }

    fn set_current_seq(&mut self, seq: u16) {
        if seq != self.current {
            self.events.push(ExecEvent::CurrentChanged(seq));
        }
        self.current = seq;
    }

    fn reached(&mut self, seq: u16) {
        self.last_reached = Some(seq);
        self.events.push(ExecEvent::Reached(seq));
    }

    /// Move past the current item (or complete).
    fn advance(&mut self) {
        self.active = None;
        let next = usize::from(self.current) + 1;
        if next >= self.items.len() {
            self.state = MissionRunState::Complete;
            let end = if self.last_nav_landed {
                EndAction::Landed
            } else {
                EndAction::Hold
            };
            self.end = Some(end);
            self.events.push(ExecEvent::Completed(end));
        } else {
            self.set_current_seq(next as u16);
        }
    }

    fn advance_to_end(&mut self) {
        self.current = self.items.len().saturating_sub(1) as u16;
        self.advance();
    }

    /// An item that is over: reached, then the next one.
    fn finish(&mut self, seq: u16) {
        self.reached(seq);
        self.advance();
    }

    /// The one skip path: an item the executor does not fly (unknown, a time-of-day delay, a
    /// position that is not finite) is reported and passed over.
    fn skip(&mut self, seq: u16, command: u16) {
        self.events.push(ExecEvent::Skipped { seq, command });
        self.finish(seq);
    }

    /// The active item reached its point `at_ned_m` (landed or not): report it and hold there
    /// for its hold time (the update ends the item when the hold has expired).
    fn arrive(&mut self, a: &mut ActiveItem, at_ned_m: Vector3<f64>, landed: bool, now_us: u64) {
        self.hold_ned_m = Some(at_ned_m);
        self.last_nav_landed = landed;
        self.reached(a.seq);
        a.phase = Phase::Holding {
            until_us: a.hold_s.map(|h| now_us.saturating_add(secs_to_us(h))),
        };
    }

    fn hold_point(&self, vehicle: &VehicleSnapshot) -> Vector3<f64> {
        self.hold_ned_m.unwrap_or(vehicle.pos_ned_m)
    }

    fn hold_setpoint(&self, vehicle: &VehicleSnapshot) -> MissionSetpoint {
        MissionSetpoint {
            kind: SetpointKind::Position,
            pos_ned_m: self.hold_point(vehicle),
            yaw_ned_rad: self.yaw_ned_rad,
            speed_mps: self.speed_mps,
            hold_s: f64::INFINITY,
            acceptance_radius_m: self.config.default_acceptance_radius_m,
            pass: None,
        }
    }

    /// Yaw for a leg: the item's yaw if given, else along the leg from the vehicle.
    fn leg_yaw(
        &self,
        yaw_ned_rad: Option<f64>,
        target: Vector3<f64>,
        vehicle: &VehicleSnapshot,
    ) -> f64 {
        if let Some(yaw) = yaw_ned_rad {
            return yaw;
        }
        let d = match self.config.yaw_mode {
            // Towards home / away from home (home is the origin).
            1 => -vehicle.pos_ned_m,
            2 => vehicle.pos_ned_m,
            // Towards the waypoint; along the trajectory is the same on a straight leg.
            _ => target - vehicle.pos_ned_m,
        };
        if d.x.hypot(d.y) > 1.0 {
            d.y.atan2(d.x)
        } else {
            self.yaw_ned_rad
        }
    }

    /// Start the current item: one function per command. Returns true if it is a navigation
    /// item now active; false if it was instantaneous (done, skipped, jumped) or the mission
    /// completed.
    fn activate(&mut self, now_us: u64, vehicle: &VehicleSnapshot) -> bool {
        use MissionCommand as C;
        let seq = self.current;
        let Some(item) = self.plan.get(usize::from(seq)).copied() else {
            self.advance_to_end();
            return false;
        };
        let start = match item.command {
            C::Waypoint {
                position,
                hold_s,
                acceptance_radius_m,
                yaw_ned_rad,
            } => self.fly_to(
                position,
                acceptance_radius_m,
                yaw_ned_rad,
                Hold::ThenContinue(hold_s),
                vehicle,
            ),
            C::PlainWaypoint { position } => {
                self.fly_to(position, None, None, Hold::ThenContinue(0.0), vehicle)
            }
            C::LoiterTime { position, hold_s } => {
                self.fly_to(position, None, None, Hold::ThenContinue(hold_s), vehicle)
            }
            C::LoiterUnlimited {
                position,
                yaw_ned_rad,
            } => self.fly_to(position, None, yaw_ned_rad, Hold::Forever, vehicle),
            C::Takeoff {
                position,
                yaw_ned_rad,
            } => self.takeoff(position, yaw_ned_rad, vehicle),
            C::Land { point, yaw_ned_rad } => self.land(point, yaw_ned_rad, vehicle),
            C::ReturnToLaunch => self.return_to_launch(vehicle),
            C::Delay { delay_s } => self.delay(delay_s, now_us, vehicle),
            C::ConditionYaw { heading } => self.condition_yaw(heading, vehicle),
            C::ChangeSpeed(change) => self.change_speed(change),
            C::SetActuator(c) => {
                self.events.push(ExecEvent::SetActuator(c));
                Start::Done
            }
            C::Jump { target_seq, repeat } => self.jump(seq, target_seq, repeat),
            C::Other(_) => Start::Skip,
        };
        match start {
            Start::Fly(leg) => return self.fly(seq, &item, leg, vehicle),
            Start::Done => self.finish(seq),
            Start::Skip => self.skip(seq, item.command_id),
            Start::Jumped => {}
        }
        false
    }

    /// NAV_WAYPOINT, the loiters and the items flown as a waypoint: fly to the point (default
    /// acceptance radius and yaw along the leg unless the item gives them), then hold.
    fn fly_to(
        &self,
        position: ItemPosition,
        acceptance_radius_m: Option<f64>,
        yaw_ned_rad: Option<f64>,
        hold: Hold,
        vehicle: &VehicleSnapshot,
    ) -> Start {
        let target = position.ned_m(&self.home);
        Start::Fly(Leg {
            nav: Nav::Position,
            phase: Phase::Approach,
            target_ned_m: target,
            yaw_ned_rad: self.leg_yaw(yaw_ned_rad, target, vehicle),
            acceptance_m: acceptance_radius_m.unwrap_or(self.config.default_acceptance_radius_m),
            hold,
        })
    }

    /// NAV_TAKEOFF: climb at the current horizontal position.
    fn takeoff(
        &self,
        position: ItemPosition,
        yaw_ned_rad: Option<f64>,
        vehicle: &VehicleSnapshot,
    ) -> Start {
        let z = position.ned_m(&self.home).z;
        Start::Fly(Leg {
            nav: Nav::Takeoff,
            phase: Phase::Climb,
            target_ned_m: Vector3::new(vehicle.pos_ned_m.x, vehicle.pos_ned_m.y, z),
            yaw_ned_rad: yaw_ned_rad.unwrap_or(self.yaw_ned_rad),
            acceptance_m: self.config.alt_acceptance_m,
            hold: Hold::ThenContinue(0.0),
        })
    }

    /// NAV_LAND: over the point (or here), at the item's altitude or home's.
    fn land(
        &self,
        point: Option<ItemPosition>,
        yaw_ned_rad: Option<f64>,
        vehicle: &VehicleSnapshot,
    ) -> Start {
        let target = match point {
            Some(p) => p.ned_m(&self.home),
            None => Vector3::new(vehicle.pos_ned_m.x, vehicle.pos_ned_m.y, 0.0),
        };
        Start::Fly(Leg {
            nav: Nav::Land,
            phase: Phase::Approach,
            target_ned_m: target,
            yaw_ned_rad: yaw_ned_rad.unwrap_or(self.yaw_ned_rad),
            acceptance_m: self.config.default_acceptance_radius_m,
            hold: Hold::ThenContinue(0.0),
        })
    }

    /// NAV_RETURN_TO_LAUNCH: climb to the return altitude (if lower), fly home, land; a vehicle
    /// already on the ground at home just "lands".
    fn return_to_launch(&self, vehicle: &VehicleSnapshot) -> Start {
        let pos = vehicle.pos_ned_m;
        let z_rtl = pos.z.min(-self.config.rtl_return_alt_m);
        let at_home = pos.x.hypot(pos.y) <= self.config.default_acceptance_radius_m;
        Start::Fly(Leg {
            nav: Nav::ReturnToLaunch,
            phase: if vehicle.landed && at_home {
                Phase::Landing
            } else {
                Phase::Climb
            },
            target_ned_m: Vector3::new(pos.x, pos.y, z_rtl),
            yaw_ned_rad: self.yaw_ned_rad,
            acceptance_m: self.config.default_acceptance_radius_m,
            hold: Hold::ThenContinue(0.0),
        })
    }

    /// NAV_DELAY: hold where the vehicle is.
    fn delay(&self, delay_s: f64, now_us: u64, vehicle: &VehicleSnapshot) -> Start {
        Start::Fly(Leg {
            nav: Nav::Wait,
            phase: Phase::Holding {
                until_us: Some(now_us.saturating_add(secs_to_us(delay_s))),
            },
            target_ned_m: self.hold_point(vehicle),
            yaw_ned_rad: self.yaw_ned_rad,
            acceptance_m: self.config.default_acceptance_radius_m,
            hold: Hold::Exactly(delay_s),
        })
    }

    /// CONDITION_YAW: hold position and turn.
    fn condition_yaw(&self, heading: YawTarget, vehicle: &VehicleSnapshot) -> Start {
        let yaw = match heading {
            YawTarget::AbsoluteRad(yaw) => yaw,
            YawTarget::RelativeRad(turn) => wrap_pi(vehicle.yaw_ned_rad + turn),
        };
        Start::Fly(Leg {
            nav: Nav::Wait,
            phase: Phase::Turning,
            target_ned_m: self.hold_point(vehicle),
            yaw_ned_rad: yaw,
            acceptance_m: self.config.default_acceptance_radius_m,
            hold: Hold::Exactly(0.0),
        })
    }

    /// DO_CHANGE_SPEED: the speed of the following legs.
    fn change_speed(&mut self, change: SpeedChange) -> Start {
        match change {
            SpeedChange::SetMps(v) => self.speed_mps = v.min(self.config.max_speed_mps),
            SpeedChange::Default => self.speed_mps = self.config.default_speed_mps,
            SpeedChange::Keep => {}
        }
        Start::Done
    }

    /// DO_JUMP at `seq`: jump while its counter is below `repeat`, then continue.
    fn jump(&mut self, seq: u16, target_seq: usize, repeat: u32) -> Start {
        let count = self.jump_counts.get(usize::from(seq)).copied().unwrap_or(0);
        if target_seq >= self.items.len() || count >= repeat {
            return Start::Done;
        }
        if let Some(c) = self.jump_counts.get_mut(usize::from(seq)) {
            *c += 1;
        }
        self.active = None;
        self.set_current_seq(target_seq as u16);
        Start::Jumped
    }

    /// Make `leg` the active item (a flying item started on the ground climbs first), or skip
    /// it when its setpoint would not be finite.
    fn fly(&mut self, seq: u16, item: &PlannedItem, leg: Leg, vehicle: &VehicleSnapshot) -> bool {
        let mut active = ActiveItem {
            seq,
            nav: leg.nav,
            phase: leg.phase,
            target_ned_m: leg.target_ned_m,
            yaw_ned_rad: leg.yaw_ned_rad,
            acceptance_m: leg.acceptance_m,
            hold_s: match leg.hold {
                Hold::ThenContinue(h) => item.autocontinue.then_some(h),
                Hold::Forever => None,
                Hold::Exactly(h) => Some(h),
            },
            from_ned_m: vehicle.pos_ned_m,
        };
        self.passed = false;
        if leg.nav == Nav::Position && vehicle.landed {
            // PX4: a mission started on the ground without a TAKEOFF first climbs vertically
            // to MIS_TAKEOFF_ALT, then flies the leg.
            let climb_ned_m = Vector3::new(
                vehicle.pos_ned_m.x,
                vehicle.pos_ned_m.y,
                -self.config.implicit_takeoff_alt_m,
            );
            active.phase = Phase::ImplicitTakeoff { climb_ned_m };
        }
        // Items that bypassed the upload checks (a hand-made list) can carry NaN/inf positions:
        // never fly a non-finite setpoint.
        if !(active.target_ned_m.iter().all(|c| c.is_finite()) && active.yaw_ned_rad.is_finite()) {
            self.skip(seq, item.command_id);
            return false;
        }
        self.yaw_ned_rad = active.yaw_ned_rad;
        self.active = Some(active);
        true
    }

    /// Progress the active item. Returns true while it is still being flown.
    fn step(&mut self, mut a: ActiveItem, now_us: u64, vehicle: &VehicleSnapshot) -> bool {
        let pos = vehicle.pos_ned_m;
        let turned = match a.phase {
            Phase::Approach => {
                let arrived = match a.nav {
                    // LAND approaches horizontally at the current altitude.
                    Nav::Land => (a.target_ned_m.xy() - pos.xy()).norm() <= a.acceptance_m,
                    // A pass-through waypoint is also done once the reference turned for the
                    // next one inside its acceptance radius (the vehicle trails it).
                    _ => {
                        (a.target_ned_m - pos).norm() <= a.acceptance_m
                            || (std::mem::take(&mut self.passed) && self.pass_next(&a).is_some())
                    }
                };
                if arrived {
                    if a.nav == Nav::Land {
                        a.phase = Phase::Landing;
                    } else {
                        let at = a.target_ned_m;
                        self.arrive(&mut a, at, false, now_us);
                    }
                }
                false
            }
            Phase::Holding { .. } => false,
            Phase::Climb => {
                let at_alt = (pos.z - a.target_ned_m.z).abs() <= self.config.alt_acceptance_m
                    || (a.nav == Nav::Takeoff && pos.z < a.target_ned_m.z);
                if at_alt && a.nav == Nav::ReturnToLaunch {
                    a.target_ned_m = Vector3::new(0.0, 0.0, a.target_ned_m.z);
                    a.phase = Phase::ReturnHome {
                        near_since_us: None,
                    };
                } else if at_alt {
                    let at = a.target_ned_m;
                    self.arrive(&mut a, at, false, now_us);
                }
                false
            }
            Phase::ImplicitTakeoff { climb_ned_m } => {
                if pos.z <= climb_ned_m.z + self.config.alt_acceptance_m {
                    self.last_nav_landed = false;
                    a.phase = Phase::Approach;
                }
                false
            }
            Phase::ReturnHome { near_since_us } => {
                let off_m = pos.xy().norm();
                let near_since_us =
                    (off_m <= a.acceptance_m).then(|| near_since_us.unwrap_or(now_us));
                let settled = near_since_us
                    .is_some_and(|t| now_us.saturating_sub(t) >= RTL_SETTLE_TIMEOUT_US);
                if off_m <= RTL_LAND_RADIUS_M.min(a.acceptance_m) || settled {
                    a.target_ned_m = Vector3::new(0.0, 0.0, 0.0);
                    a.phase = Phase::Landing;
                } else {
                    a.phase = Phase::ReturnHome { near_since_us };
                }
                false
            }
            Phase::Landing => {
                if vehicle.landed {
                    self.arrive(&mut a, pos, true, now_us);
                }
                false
            }
            Phase::Turning => {
                let done = wrap_pi(vehicle.yaw_ned_rad - a.yaw_ned_rad).abs()
                    <= self.config.yaw_acceptance_rad;
                if done {
                    self.reached(a.seq);
                }
                done
            }
        };
        // A hold that has expired (including a zero hold just begun) ends the item now.
        let done = turned || matches!(a.phase, Phase::Holding { until_us: Some(t) } if now_us >= t);
        if done {
            self.advance();
            false
        } else {
            self.active = Some(a);
            true
        }
    }

    fn setpoint(&self, a: &ActiveItem, vehicle: &VehicleSnapshot) -> MissionSetpoint {
        let kind = match a.phase {
            Phase::Landing => SetpointKind::Land,
            Phase::Climb if a.nav == Nav::Takeoff && vehicle.landed => SetpointKind::Takeoff,
            Phase::ImplicitTakeoff { .. } if vehicle.landed => SetpointKind::Takeoff,
            _ => SetpointKind::Position,
        };
        let pos_ned_m = match (a.nav, a.phase) {
            // Approach the landing point at the current altitude.
            (Nav::Land, Phase::Approach) => {
                Vector3::new(a.target_ned_m.x, a.target_ned_m.y, vehicle.pos_ned_m.z)
            }
            (_, Phase::ImplicitTakeoff { climb_ned_m }) => climb_ned_m,
            // Landed and waiting (autocontinue 0): stay on the ground.
            (_, Phase::Holding { .. }) if self.last_nav_landed => vehicle.pos_ned_m,
            _ => a.target_ned_m,
        };
        MissionSetpoint {
            kind,
            pos_ned_m,
            yaw_ned_rad: a.yaw_ned_rad,
            speed_mps: self.speed_mps,
            hold_s: a.hold_s.unwrap_or(f64::INFINITY),
            acceptance_radius_m: a.acceptance_m,
            pass: if a.phase == Phase::Approach {
                self.pass_next(a)
            } else {
                None
            },
        }
    }
}

impl MissionExecutor {
    /// The autopilot's reference flew through the active pass-through waypoint: it counts as
    /// reached at the next update.
    pub fn reference_passed(&mut self) {
        self.passed = true;
    }

    /// The continuation of `a` if it is flown through: a waypoint without hold time whose next
    /// navigation item (past speed changes and skipped items) is a point to fly to. The pass
    /// speed is PX4's corner speed for the angle between the legs.
    fn pass_next(&self, a: &ActiveItem) -> Option<PassNext> {
        use MissionCommand as C;
        if a.nav != Nav::Position || a.hold_s != Some(0.0) {
            return None;
        }
        let next = self
            .plan
            .iter()
            .skip(usize::from(a.seq) + 1)
            .take(MAX_INSTANT_STEPS)
            .find_map(|item| match item.command {
                C::ChangeSpeed(_) | C::SetActuator(_) | C::Other(_) => None,
                C::Waypoint { position, .. }
                | C::PlainWaypoint { position }
                | C::LoiterTime { position, .. }
                | C::LoiterUnlimited { position, .. } => Some(Some(position)),
                _ => Some(None),
            })
            .flatten()?;
        let next_ned_m = next.ned_m(&self.home);
        if !next_ned_m.iter().all(|c| c.is_finite()) {
            return None;
        }
        let inbound = a.target_ned_m - a.from_ned_m;
        let outbound = next_ned_m - a.target_ned_m;
        let angle = if inbound.norm() < 1e-6 || outbound.norm() < 1e-6 {
            std::f64::consts::PI
        } else {
            let c = (inbound.dot(&outbound) / (inbound.norm() * outbound.norm())).clamp(-1.0, 1.0);
            std::f64::consts::PI - c.acos()
        };
        Some(PassNext {
            next_ned_m,
            speed_mps: crate::control::reference::corner_speed(
                angle,
                a.acceptance_m,
                self.config.corner_acc_mps2,
                self.speed_mps,
            ),
        })
    }
}

fn secs_to_us(s: f64) -> u64 {
    (s.max(0.0) * 1e6).min(u64::MAX as f64 / 2.0) as u64
}

#[cfg(test)]
mod tests;
