//! What the commander's scripted tests share: the scripted vehicle's response to a drive (it
//! follows a reference perfectly and leaves the ground past hover thrust) and an estimator
//! that vouches for everything.

use nalgebra::Vector3;

use super::VehicleView;
use crate::control::Reference;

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
