//! The active flight mode with the data only that mode needs ([`ModeState`]), and the one way to
//! change it ([`ActiveMode::change`]).
//!
//! Owns per-mode data: Takeoff's target height, Return's phase, the mission setpoint being
//! flown. A mode's data is dropped when the mode ends. The field holding the state is private
//! to this module, so nothing else can assign a mode: every change goes through
//! [`ActiveMode::change`], which records the transition in the event queue (the heartbeat's
//! change). What is shared by all modes (arming, the flight phase, the reference generator,
//! home) stays in the [`super::Autopilot`].

use super::events::{AutopilotEvent, EventQueue};
use super::mission_exec::{MissionSetpoint, SetpointKind};
use super::mode::FlightMode;

/// Return's phases (`autopilot::rtl` chooses where and how): climb to the return altitude,
/// fly to the destination along the planned path, come down to RTL_DESCEND_ALT and wait
/// RTL_LAND_DELAY, land.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReturnPhase {
    /// Climbing (or holding the height if above the return altitude).
    Climb,
    /// Flying to the destination at the return altitude.
    Cruise,
    /// Coming down to RTL_DESCEND_ALT over the destination (or its approach) and waiting
    /// RTL_LAND_DELAY there.
    Loiter,
    /// Descending at the destination and landing.
    Descend,
}

/// Takeoff's data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TakeoffState {
    /// Target height above home (m).
    pub height_m: f64,
    /// Where to go once at that height (m, NWU about home): a DO_REPOSITION received on the
    /// ground (PX4 takes off towards it), `None` for a plain takeoff (hold above the lift-off
    /// point).
    pub goal_m: Option<nalgebra::Vector3<f64>>,
}

/// Return's data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReturnState {
    /// Where in the return.
    pub phase: ReturnPhase,
}

/// Mission's data.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MissionModeState {
    /// The setpoint the mission executor gave at the last step.
    pub setpoint: Option<MissionSetpoint>,
}

/// The stick modes flown on the attitude law (their state is the commander's
/// `super::manual::AttitudeModeState`, reset on entry).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StickMode {
    /// ALTCTL.
    Altitude,
    /// STABILIZED.
    Stabilized,
    /// MANUAL (flown as Stabilized).
    Manual,
    /// ACRO.
    Acro,
}

/// A flight mode and the data it carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModeState {
    /// POSCTL: the sticks move the reference; centred, it holds.
    Position,
    /// Altitude, Stabilized, Manual, Acro: the sticks fly the attitude law.
    Stick(StickMode),
    /// AUTO.LOITER.
    Hold,
    /// AUTO.TAKEOFF.
    Takeoff(TakeoffState),
    /// AUTO.LAND.
    Land,
    /// AUTO.RTL.
    Return(ReturnState),
    /// AUTO.MISSION.
    Mission(MissionModeState),
    /// OFFBOARD (the setpoint stream itself outlives the mode: [`super::offboard`]).
    Offboard,
    /// AUTO.FOLLOW_TARGET (its state is the commander's [`super::follow::FollowMe`]).
    FollowTarget,
    /// POSCTL.ORBIT: the orbit and its phase ([`super::orbit`]).
    Orbit(super::orbit::Orbit),
}

impl ModeState {
    /// Takeoff to `height_m` above home.
    pub fn takeoff(height_m: f64) -> Self {
        ModeState::Takeoff(TakeoffState {
            height_m,
            goal_m: None,
        })
    }

    /// Takeoff to `height_m` above home, then to `goal_m` (NWU about home).
    pub fn takeoff_to(height_m: f64, goal_m: nalgebra::Vector3<f64>) -> Self {
        ModeState::Takeoff(TakeoffState {
            height_m,
            goal_m: Some(goal_m),
        })
    }

    /// Return, from its first phase.
    pub fn return_to_launch() -> Self {
        ModeState::Return(ReturnState {
            phase: ReturnPhase::Climb,
        })
    }

    /// Mission, no setpoint yet.
    pub fn mission() -> Self {
        ModeState::Mission(MissionModeState::default())
    }

    /// The PX4 mode.
    pub fn mode(&self) -> FlightMode {
        match self {
            ModeState::Position => FlightMode::Position,
            ModeState::Stick(StickMode::Altitude) => FlightMode::Altitude,
            ModeState::Stick(StickMode::Stabilized) => FlightMode::Stabilized,
            ModeState::Stick(StickMode::Manual) => FlightMode::Manual,
            ModeState::Stick(StickMode::Acro) => FlightMode::Acro,
            ModeState::Hold => FlightMode::Hold,
            ModeState::Takeoff(_) => FlightMode::Takeoff,
            ModeState::Land => FlightMode::Land,
            ModeState::Return(_) => FlightMode::Return,
            ModeState::Mission(_) => FlightMode::Mission,
            ModeState::Offboard => FlightMode::Offboard,
            ModeState::FollowTarget => FlightMode::FollowTarget,
            ModeState::Orbit(_) => FlightMode::Orbit,
        }
    }

    /// Whether the mode is descending to land right now (EXTENDED_SYS_STATE LANDING).
    pub fn landing(&self) -> bool {
        match self {
            ModeState::Land => true,
            ModeState::Return(r) => r.phase == ReturnPhase::Descend,
            ModeState::Mission(m) => m.setpoint.is_some_and(|sp| sp.kind == SetpointKind::Land),
            _ => false,
        }
    }
}

/// How a mode change treats the reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Entry {
    /// The new mode sets its target at the next airborne step (Hold brakes, Takeoff climbs,
    /// Return climbs, ...).
    Fresh,
    /// The reference target stays as it is (the caller set it: a reposition, a completed
    /// takeoff holding where it arrived, a stream loss that has braked).
    KeepTarget,
}

/// What a change did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// The state left (its data is dropped with this value).
    pub from: ModeState,
    /// The PX4 mode changed (a heartbeat event was queued).
    pub mode_changed: bool,
}

/// The active mode. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveMode {
    state: ModeState,
    entry_pending: bool,
}

impl ActiveMode {
    /// Start in `state` (no event: nothing changed).
    pub fn new(state: ModeState) -> Self {
        ActiveMode {
            state,
            entry_pending: false,
        }
    }

    /// The mode and its data.
    pub fn state(&self) -> &ModeState {
        &self.state
    }

    /// The PX4 mode.
    pub fn mode(&self) -> FlightMode {
        self.state.mode()
    }

    /// Enter `to`, replacing the current state and its data. Queues
    /// [`AutopilotEvent::ModeChanged`] when the PX4 mode differs (re-entering the same mode
    /// with new data, a second takeoff command, is no mode change).
    pub fn change(&mut self, to: ModeState, entry: Entry, events: &mut EventQueue) -> Transition {
        let from = std::mem::replace(&mut self.state, to);
        let mode_changed = from.mode() != to.mode();
        if mode_changed {
            events.push(AutopilotEvent::ModeChanged {
                from: from.mode(),
                to: to.mode(),
            });
        }
        self.entry_pending = entry == Entry::Fresh;
        Transition { from, mode_changed }
    }

    /// True once after a [`Entry::Fresh`] change (or [`ActiveMode::reenter`]): the mode
    /// should set its target now.
    pub fn take_entry(&mut self) -> bool {
        std::mem::take(&mut self.entry_pending)
    }

    /// Ask the mode to set its target again at the next airborne step (the controller just
    /// engaged, with the reference at the vehicle).
    pub fn reenter(&mut self) {
        self.entry_pending = true;
    }

    /// Forget a pending entry (the vehicle is on the ground: nothing to enter).
    pub fn clear_entry(&mut self) {
        self.entry_pending = false;
    }

    /// Takeoff's data, in Takeoff.
    pub fn takeoff_mut(&mut self) -> Option<&mut TakeoffState> {
        match &mut self.state {
            ModeState::Takeoff(t) => Some(t),
            _ => None,
        }
    }

    /// Return's data, in Return.
    pub fn return_mut(&mut self) -> Option<&mut ReturnState> {
        match &mut self.state {
            ModeState::Return(r) => Some(r),
            _ => None,
        }
    }

    /// Orbit's data, in Orbit.
    pub fn orbit_mut(&mut self) -> Option<&mut super::orbit::Orbit> {
        match &mut self.state {
            ModeState::Orbit(o) => Some(o),
            _ => None,
        }
    }

    /// Mission's data, in Mission.
    pub fn mission_mut(&mut self) -> Option<&mut MissionModeState> {
        match &mut self.state {
            ModeState::Mission(m) => Some(m),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heartbeats(q: &EventQueue) -> usize {
        q.iter().filter(|e| e.wants_heartbeat()).count()
    }

    #[test]
    fn each_mode_change_queues_exactly_one_mode_changed_event() {
        let mut m = ActiveMode::new(ModeState::Hold);
        let mut q = EventQueue::new();
        let path = [
            ModeState::takeoff(5.0),
            ModeState::Hold,
            ModeState::Position,
            ModeState::Offboard,
            ModeState::mission(),
            ModeState::return_to_launch(),
            ModeState::Land,
        ];
        let mut prev = FlightMode::Hold;
        for to in path {
            let t = m.change(to, Entry::Fresh, &mut q);
            assert!(t.mode_changed);
            assert_eq!(t.from.mode(), prev);
            assert_eq!(heartbeats(&q), 1, "{prev:?} -> {:?}", to.mode());
            assert_eq!(
                q.pop(),
                Some(AutopilotEvent::ModeChanged {
                    from: prev,
                    to: to.mode()
                })
            );
            assert!(m.take_entry() && !m.take_entry(), "entry once");
            prev = to.mode();
        }
    }

    /// The type keeps the state private to this module; this keeps the autopilot from
    /// replacing the whole [`ActiveMode`] behind [`ActiveMode::change`]'s back.
    #[test]
    fn the_autopilot_changes_modes_only_through_change() {
        let sources = [
            include_str!("commander/mod.rs"),
            include_str!("commander/commands.rs"),
            include_str!("commander/flight.rs"),
        ];
        let count =
            |needle: &str| -> usize { sources.iter().map(|s| s.matches(needle).count()).sum() };
        assert_eq!(count("self.mode ="), 0, "assign through ActiveMode::change");
        assert_eq!(count("ActiveMode::new("), 1, "only at construction");
        assert_eq!(count("self.mode.change("), 1, "only in change_mode");
    }

    #[test]
    fn re_entering_a_mode_with_new_data_is_no_mode_change_and_drops_the_old_data() {
        let mut m = ActiveMode::new(ModeState::takeoff(2.5));
        let mut q = EventQueue::new();
        let t = m.change(ModeState::takeoff(10.0), Entry::Fresh, &mut q);
        assert!(!t.mode_changed && q.is_empty());
        assert_eq!(t.from, ModeState::takeoff(2.5));
        assert_eq!(m.takeoff_mut().map(|t| t.height_m), Some(10.0));
        assert!(m.return_mut().is_none() && m.mission_mut().is_none());
        // Leaving Return and coming back starts it from its first phase.
        m.change(ModeState::return_to_launch(), Entry::Fresh, &mut q);
        if let Some(r) = m.return_mut() {
            r.phase = ReturnPhase::Descend;
        }
        assert!(m.state().landing());
        m.change(ModeState::Hold, Entry::KeepTarget, &mut q);
        assert!(!m.take_entry(), "KeepTarget sets no entry");
        m.change(ModeState::return_to_launch(), Entry::Fresh, &mut q);
        assert_eq!(m.return_mut().map(|r| r.phase), Some(ReturnPhase::Climb));
        assert_eq!(heartbeats(&q), 3);
    }
}
