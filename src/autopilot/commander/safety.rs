//! The commander's side of the geofence and the failsafes: each step, the fence check
//! ([`crate::autopilot::geofence`]) and the failsafe decision
//! ([`crate::autopilot::failsafe::Failsafe::update`]) from the vehicle's state, and the
//! decision applied through the one mode-change path. Also the fence and rally points loaded
//! from the mission protocol's stored lists, and the ground station heartbeat time.

use nalgebra::Vector3;

use super::{Autopilot, VehicleView};
use crate::autopilot::events::Severity;
use crate::autopilot::failsafe::{self, Action, Failsafe};
use crate::autopilot::geofence::{Breach, FenceError, FenceStatus, Geofence, Limits};
use crate::autopilot::mode::FlightMode;
use crate::autopilot::mode_state::{Entry, ModeState};
use crate::autopilot::params::{Param, ParamTable};
use crate::autopilot::rtl::{MissionRoute, RallyPoint, ReturnPlan};
use crate::plan::MissionItem;

/// What the commander keeps for the fence, the return and the failsafes.
#[derive(Debug, Clone, Default)]
pub(crate) struct Safety {
    pub fence: Geofence,
    pub rally: Vec<RallyPoint>,
    pub route: MissionRoute,
    pub failsafe: Failsafe,
    pub gcs_heartbeat_us: Option<u64>,
    pub breach: Option<Breach>,
    pub status: FenceStatus,
    pub rtl: Option<ReturnPlan>,
}

fn limits(params: &ParamTable) -> Limits {
    Limits {
        max_hor_m: params.f(Param::GfMaxHorDist),
        max_ver_m: params.f(Param::GfMaxVerDist),
    }
}

impl Autopilot {
    /// Replace the geofence with the stored fence items (an upload, a clear, a preload).
    pub fn load_fence(&mut self, items: &[MissionItem]) -> Result<(), FenceError> {
        match Geofence::from_items(items, &self.home) {
            Ok(f) => {
                self.safety.fence = f;
                Ok(())
            }
            Err(e) => {
                self.safety.fence = Geofence::new();
                self.say(Severity::Warning, "Geofence: invalid fence items ignored");
                Err(e)
            }
        }
    }

    /// Replace the rally points with the stored rally items.
    pub fn load_rally(&mut self, items: &[MissionItem]) {
        self.safety.rally = crate::autopilot::rtl::rally_points(items, &self.home);
    }

    /// The rally points (m, NWU about home).
    pub fn rally_points(&self) -> &[RallyPoint] {
        &self.safety.rally
    }

    /// The geofence.
    pub fn geofence(&self) -> &Geofence {
        &self.safety.fence
    }

    /// The geofence's report (FENCE_STATUS) and whether a failsafe is in force.
    pub fn fence_status(&self) -> FenceStatus {
        self.safety.status
    }

    /// A failsafe action is in force (HEARTBEAT system_status CRITICAL, as PX4).
    pub fn failsafe_engaged(&self) -> bool {
        self.safety.failsafe.engaged()
    }

    /// The return being flown: destination and path.
    pub fn return_plan(&self) -> Option<&ReturnPlan> {
        self.safety.rtl.as_ref()
    }

    /// A ground station HEARTBEAT arrived now (data-link loss: COM_DL_LOSS_T).
    pub(super) fn gcs_heartbeat(&mut self) {
        self.safety.gcs_heartbeat_us = Some(self.now_us());
    }

    /// Whether a goto target (m, NWU) is inside the geofence (PX4 ignores repositions outside).
    pub(super) fn fence_allows(&self, target_m: Vector3<f64>, params: &ParamTable) -> bool {
        self.safety.fence.target_allowed(target_m, limits(params))
    }

    /// A mode the user asked for: a failsafe in force gives way (PX4's user takeover).
    pub(super) fn user_took_over(&mut self) {
        self.safety.failsafe.user_mode_change();
    }

    /// The fence check and the failsafe decision, applied.
    pub(super) fn step_safety(&mut self, view: &VehicleView, params: &ParamTable) {
        let lim = limits(params);
        let enabled = !self.safety.fence.is_empty() || lim.max_hor_m > 0.0 || lim.max_ver_m > 0.0;
        let breach = if self.armed && self.airborne() && enabled {
            self.safety.fence.check(view.pos_m, lim)
        } else {
            None
        };
        let st = &mut self.safety.status;
        st.enabled = enabled;
        st.breached = breach.is_some();
        if let Some(b) = breach
            && self.safety.breach.is_none()
        {
            st.breach_count = st.breach_count.saturating_add(1);
            st.breach_type = b.fence_breach();
            st.breach_time_ms = (view.time_us / 1000) as u32;
            if params.i(Param::GfAction) != 0 {
                self.say(Severity::Critical, b.text());
            }
        }
        self.safety.breach = breach;

        let fresh = self
            .offboard
            .fresh(view.time_us, params.f(Param::ComOfLossT));
        let wants_offboard = self.mode() == FlightMode::Offboard
            || self.safety.failsafe.user_mode() == Some(FlightMode::Offboard);
        let input = failsafe::Input {
            now_us: view.time_us,
            armed: self.armed,
            in_air: self.airborne(),
            mode: self.mode(),
            rc_present: self.manual_control_present(),
            gcs_heartbeat_us: self.safety.gcs_heartbeat_us,
            battery: view.battery_warning,
            breach,
            offboard_lost: wants_offboard && !fresh && self.airborne(),
        };
        let d = self
            .safety
            .failsafe
            .update(&input, &failsafe::Config::from_params(params));
        for t in d.texts() {
            let severity = if t.starts_with("Failsafe") || t.starts_with("Emergency") {
                Severity::Critical
            } else if t.starts_with("Data link regained") {
                Severity::Info
            } else {
                Severity::Warning
            };
            self.say(severity, t);
        }
        if let Some(a) = d.act {
            self.apply_failsafe(a, params);
        }
        if let Some(m) = d.restore {
            self.restore_mode(m, params);
        }
        self.safety.status.failsafe_engaged = self.safety.failsafe.engaged();
    }

    fn apply_failsafe(&mut self, action: Action, params: &ParamTable) {
        match action {
            Action::None | Action::Warn => {}
            Action::Hold => {
                self.refgen.brake();
                self.change_mode(ModeState::Hold, Entry::KeepTarget, None);
            }
            Action::Return => {
                if self.airborne() {
                    self.change_mode(ModeState::return_to_launch(), Entry::Fresh, None);
                } else {
                    self.change_mode(ModeState::Land, Entry::Fresh, None);
                }
            }
            Action::Land => self.change_mode(ModeState::Land, Entry::Fresh, None),
            Action::Disarm => self.disarm("Failsafe: disarmed"),
            Action::Terminate => {
                self.disarm("Failsafe: flight termination, motors off");
            }
        }
        let _ = params;
    }

    /// Every failsafe cleared: back to the mode the user had (a mission resumes where it was).
    fn restore_mode(&mut self, mode: FlightMode, params: &ParamTable) {
        if !self.airborne() || self.mode() == mode {
            return;
        }
        let o = self.request_mode(mode, params);
        if o.result == crate::autopilot::CommandResult::Accepted {
            self.say(
                Severity::Info,
                "Failsafe cleared: back to the mode before it",
            );
        }
    }
}
