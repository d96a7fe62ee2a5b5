//! Return, flown: on entry the destination, path and altitudes from [`crate::autopilot::rtl`];
//! then climb, cruise along the path, come down to RTL_DESCEND_ALT (over the approach first
//! if the rally point has one), wait RTL_LAND_DELAY, land.

use nalgebra::{Vector2, Vector3};

use super::{Autopilot, VehicleView};
use crate::autopilot::events::Severity;
use crate::autopilot::mode_state::ReturnPhase;
use crate::autopilot::params::{Param, ParamTable};
use crate::autopilot::rtl::{
    self, AltitudeRule, Choice, DestinationKind, ReturnPath, ReturnPlan, mission_path,
};

/// Close enough to the loiter point for the land delay to run (m, and m/s).
const RETURN_ARRIVED_M: f64 = 0.05;

impl Autopilot {
    fn set_return_phase(&mut self, phase: ReturnPhase) {
        if let Some(r) = self.mode.return_mut() {
            r.phase = phase;
        }
    }

    /// How far the battery still carries the vehicle (m), for RTL_TYPE 6.
    fn battery_reach_m(&self, params: &ParamTable) -> Option<f64> {
        let t = self.view.flight_time_left_s?;
        let usable_s = t / params.f(Param::RtlTimeFactor) - params.f(Param::RtlTimeMargin);
        Some(usable_s.max(0.0) * params.f(Param::MpcXyCruise))
    }

    /// Plan the return from where the vehicle can stop, and start the climb.
    pub(super) fn enter_return(&mut self, params: &ParamTable) {
        self.set_return_phase(ReturnPhase::Climb);
        let here = self.refgen.braking_point();
        let rtl_type = params.i(Param::RtlType);
        let destination = rtl::destination(&Choice {
            rtl_type,
            approach_forced: params.i(Param::RtlApprForce) != 0,
            pos_m: here,
            rally: &self.safety.rally,
            mission_landing: self.safety.route.landing,
            reach_m: self.battery_reach_m(params),
        });
        let target: Vector2<f64> = destination
            .approach
            .map(|a| a.xy())
            .unwrap_or(destination.pos_m.xy());
        let path = if matches!(rtl_type, 2 | 4) && !self.safety.route.waypoints.is_empty() {
            mission_path(&self.safety.route, self.mission.current_seq(), target)
        } else {
            ReturnPath::around_fence(&mut self.safety.fence, here.xy(), target)
        };
        let rule = AltitudeRule {
            return_alt_m: params.f(Param::RtlReturnAlt),
            min_dist_m: params.f(Param::RtlMinDist),
            cone_deg: params.f(Param::RtlConeAng),
        };
        let dist = (destination.pos_m.xy() - here.xy()).norm();
        let mut return_alt_m = rtl::return_altitude(dist, 0.0, here.z, rule);
        // Under the fence's ceiling.
        let ceiling = params.f(Param::GfMaxVerDist);
        if ceiling > 0.0 {
            return_alt_m = return_alt_m.min((ceiling - 1.0).max(here.z.min(ceiling)));
        }
        let loiter_alt_m = destination
            .approach
            .map(|a| a.z)
            .unwrap_or(params.f(Param::RtlDescendAlt))
            .min(return_alt_m);
        self.safety.rtl = Some(ReturnPlan {
            destination,
            path,
            return_alt_m,
            loiter_alt_m,
            over_destination: destination.approach.is_none(),
            loiter_since_us: None,
        });
        self.refgen
            .set_position_target(Vector3::new(here.x, here.y, return_alt_m));
        self.say(
            Severity::Info,
            match destination.kind {
                DestinationKind::Home => "RTL: start return to home",
                DestinationKind::Rally(_) => "RTL: start return to a rally point",
                DestinationKind::MissionLanding => "RTL: start return to the mission landing",
            },
        );
    }

    /// One step of the return.
    pub(super) fn step_return(
        &mut self,
        view: &VehicleView,
        params: &ParamTable,
        phase: ReturnPhase,
    ) {
        let Some(mut plan) = self.safety.rtl else {
            // Entered without a plan (cannot happen: entry plans); land here.
            self.set_return_phase(ReturnPhase::Descend);
            self.descend(view, params);
            return;
        };
        match phase {
            ReturnPhase::Climb => {
                if self.refgen.settled() {
                    self.set_return_phase(ReturnPhase::Cruise);
                    if let Some(p) = plan.path.current() {
                        self.refgen
                            .set_position_target(Vector3::new(p.x, p.y, plan.return_alt_m));
                    }
                }
            }
            ReturnPhase::Cruise => {
                if self.refgen.settled() {
                    plan.path.advance();
                    if let Some(p) = plan.path.current() {
                        self.refgen
                            .set_position_target(Vector3::new(p.x, p.y, plan.return_alt_m));
                    } else {
                        self.set_return_phase(ReturnPhase::Loiter);
                        let here = self.refgen.current().pos_m;
                        let z = plan.loiter_alt_m.min(here.z);
                        self.refgen
                            .set_position_target(Vector3::new(here.x, here.y, z));
                    }
                }
            }
            ReturnPhase::Loiter => {
                // RTL_LAND_DELAY counts from arriving at RTL_DESCEND_ALT, not from the end of
                // the reference's tail.
                if self.refgen.arrived(RETURN_ARRIVED_M) {
                    if !plan.over_destination {
                        // Down on the approach: now over the destination itself.
                        plan.over_destination = true;
                        let d = plan.destination.pos_m;
                        let z = self.refgen.current().pos_m.z;
                        self.refgen.set_position_target(Vector3::new(d.x, d.y, z));
                    } else {
                        let since = *plan.loiter_since_us.get_or_insert(view.time_us);
                        let delay_s = params.f(Param::RtlLandDelay);
                        let waited_s = view.time_us.saturating_sub(since) as f64 * 1e-6;
                        if delay_s >= 0.0 && waited_s >= delay_s {
                            self.set_return_phase(ReturnPhase::Descend);
                            self.say(Severity::Info, "RTL: land at destination");
                        }
                    }
                }
            }
            ReturnPhase::Descend => self.descend(view, params),
        }
        self.safety.rtl = Some(plan);
    }
}
