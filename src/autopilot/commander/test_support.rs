//! What the commander's scripted tests share: the scripted vehicle's response to a drive (it
//! follows a reference perfectly and leaves the ground past hover thrust) and an estimator
//! that vouches for everything.

use nalgebra::Vector3;

use super::{Autopilot, AutopilotEvent, VehicleView};
use crate::autopilot::command::{CommandResult, VehicleCommand};
use crate::autopilot::params::{Param, ParamTable};
use crate::control::Reference;

/// Hover thrust of the scripted vehicle (N).
pub(super) const HOVER_THRUST_N: f64 = 10.0;

/// The scripted vehicle at rest on the ground at home, no estimator.
pub(super) fn grounded_view() -> VehicleView {
    VehicleView {
        hover_thrust_n: HOVER_THRUST_N,
        on_ground: true,
        ..Default::default()
    }
}

/// The texts among the autopilot's pending events (all of which are drained).
pub(super) fn drain_texts(ap: &mut Autopilot) -> Vec<&'static str> {
    std::iter::from_fn(|| ap.pop_event())
        .filter_map(|e| match e {
            AutopilotEvent::Text { text, .. } => Some(text),
            _ => None,
        })
        .collect()
}

/// MIS_TAKEOFF_ALT `alt_m`, then arm and take off (both accepted).
pub(super) fn command_takeoff(
    ap: &mut Autopilot,
    view: &VehicleView,
    params: &mut ParamTable,
    alt_m: f64,
) {
    assert!(params.set(Param::MisTakeoffAlt, alt_m).is_ok(), "{alt_m}");
    for c in VehicleCommand::ARM_AND_TAKE_OFF {
        assert_eq!(
            ap.handle(c, view, params).result,
            CommandResult::Accepted,
            "{c:?}"
        );
    }
}

/// Open loop: the scripted vehicle lifts to 0.1 m at once when the thrust passes hover.
pub(super) fn lift_past_hover(view: &mut VehicleView, u: &[f64; 4]) {
    if u[0] > view.hover_thrust_n {
        view.pos_m.z = 0.1;
        view.on_ground = false;
    }
}

/// Closed loop: the scripted vehicle is where the reference is (not below the ground), at its
/// velocity, at rest once on the ground.
pub(super) fn track(view: &mut VehicleView, r: &Reference) {
    view.pos_m = Vector3::new(r.pos_m.x, r.pos_m.y, r.pos_m.z.max(0.0));
    view.on_ground = r.pos_m.z <= 0.0;
    view.vel_mps = if view.on_ground {
        Vector3::zeros()
    } else {
        r.vel_mps
    };
}
