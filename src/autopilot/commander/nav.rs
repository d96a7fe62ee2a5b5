//! The commander's side of the navigation failsafe ([`crate::autopilot::nav_failsafe`]): one
//! evaluation per step, its decision applied through the one mode-change path.

use super::super::command::CommandOutcome;
use super::super::events::{AutopilotEvent, Severity};
use super::super::mode::FlightMode;
use super::super::mode_state::{Entry, ModeState};
use super::super::nav_failsafe::{self, NavFailsafeConfig, NavInput};
use super::super::params::{Param, ParamTable};
use super::{Autopilot, VehicleView};
use crate::sensors::failure::{self, FailureType, SensorUnit};

/// The STATUSTEXT of an accepted sensor failure injection.
fn injected_text(unit: SensorUnit, failure: FailureType) -> &'static str {
    use FailureType::*;
    use SensorUnit::*;
    match (unit, failure) {
        (_, Ok) => match unit {
            Gyro => "Failure cleared: gyro ok",
            Accel => "Failure cleared: accel ok",
            Mag => "Failure cleared: mag ok",
            Baro => "Failure cleared: baro ok",
            Gps => "Failure cleared: gps ok",
        },
        (Gyro, _) => "Failure injected: gyro",
        (Accel, _) => "Failure injected: accel",
        (Mag, _) => "Failure injected: mag",
        (Baro, _) => "Failure injected: baro",
        (Gps, _) => "Failure injected: gps",
    }
}

impl Autopilot {
    /// Evaluate the navigation failsafe and apply its decision (a fallback to Land / Descend,
    /// or back to the mode it replaced) and its texts.
    pub(super) fn step_nav_failsafe(&mut self, view: &VehicleView, params: &ParamTable) {
        let config = NavFailsafeConfig {
            delay_us: u64::try_from(params.i(Param::ComPosFsDelay)).unwrap_or(1) * 1_000_000,
            eph_max_m: params.f(Param::ComPosFsEph),
        };
        let input = NavInput {
            time_us: view.time_us,
            airborne: self.armed && self.airborne(),
            mode: self.mode(),
            nav: view.nav,
        };
        let (state, decision) = nav_failsafe::evaluate(self.nav_failsafe, &input, &config);
        self.nav_failsafe = state;
        for (severity, text) in decision.texts() {
            self.say(severity, text);
        }
        match decision.mode {
            Some(FlightMode::Land) if self.mode() != FlightMode::Land => {
                self.change_mode(ModeState::Land, Entry::Fresh, None);
            }
            Some(FlightMode::Land) | None => {}
            Some(mode) => {
                // Back to the mode the fallback replaced, as a mode request would enter it.
                let _ = self.request_mode(mode, params);
            }
        }
    }

    /// MAV_CMD_INJECT_FAILURE for a sensor (FAILURE_UNIT 0..4): gated by SYS_FAILURE_EN (OK
    /// always passes, so a failure can be cleared after the gate closed), instance 0 (all) or 1
    /// (there is one of each), the type checked against what the sensor model simulates
    /// ([`failure::supported`]). Accepted: the sensor model applies it from this tick.
    pub(super) fn inject_sensor_failure(
        &mut self,
        unit: SensorUnit,
        failure_type: u16,
        instance: i32,
        params: &ParamTable,
    ) -> CommandOutcome {
        let Some(kind) = FailureType::from_number(failure_type) else {
            return CommandOutcome::unsupported(
                "Failure injection: unknown failure type (0..7 are OK, OFF, STUCK, GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT)",
            );
        };
        if params.i(Param::SysFailureEn) == 0 && kind != FailureType::Ok {
            return CommandOutcome::denied("Failure injection disabled (SYS_FAILURE_EN=0)");
        }
        if !(0..=1).contains(&instance) {
            return CommandOutcome::denied(
                "Failure injection: sensor instance must be 0 (all) or 1 (one of each here)",
            );
        }
        if let Err(reason) = failure::supported(unit, kind) {
            return CommandOutcome::unsupported(reason);
        }
        if self.sensor_failures.set(unit, kind, self.now_us()) {
            self.events.push(AutopilotEvent::SensorFailure {
                unit,
                failure: kind,
            });
            self.say(Severity::Warning, injected_text(unit, kind));
        }
        CommandOutcome::ACCEPTED
    }

    /// The sensor failures injected (the sensor model's copy is the one that acts).
    pub fn sensor_failures(&self) -> &failure::SensorFailures {
        &self.sensor_failures
    }
}
