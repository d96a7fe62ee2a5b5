//! Orbit: MAV_CMD_DO_ORBIT (34) and PX4's POSCTL.ORBIT mode (nav state 21), flown through the
//! reference generator.
//!
//! A DO_ORBIT gives a signed radius (positive clockwise seen from above, negative
//! counter-clockwise), a tangential speed, an ORBIT_YAW_BEHAVIOUR, a centre and an altitude; a
//! value not given (NaN, INT32_MAX) keeps the current orbit's, or, when the vehicle is not
//! orbiting yet, takes the vehicle's position and altitude as the centre and altitude and
//! PX4's defaults (1 m, 1 m/s) for the radius and speed. As PX4's `FlightTaskOrbit`:
//! - the radius is clamped to [[`RADIUS_MIN_M`], MC_ORBIT_RAD_MAX];
//! - the speed to [`SPEED_MAX_MPS`] and to the centripetal limit `v^2 / r <=`
//!   [`ACC_CENTRIPETAL_MAX_MPS2`];
//! - a vehicle farther than [`ON_CIRCLE_TOLERANCE_M`] from the circle (or more than the vertical
//!   acceptance off its altitude) first flies to the nearest point of the circle at cruise
//!   speed (position target), then circles;
//! - circling, the reference follows a velocity field: the tangential speed plus a radial
//!   correction `K_RADIAL (r - d)` towards the circle, and a vertical one towards the altitude,
//!   evaluated where the generator's carrot is (the output's angle plus the lags' delay times
//!   the angular rate).
//!   The generator's velocity feed-forward turns the rotating velocity into the centripetal
//!   acceleration, so the reference runs on the circle at the commanded speed;
//! - the heading follows the yaw behaviour, led by the time the generator's heading lags take
//!   (three first-order lags, `3 / w`), so the heading does not trail a rotating target.
//!
//! Pure: positions in the paper frame (NWU about home, m), no time beyond what the caller
//! passes, no wire. The commander resolves the centre from latitude/longitude.

use nalgebra::{Vector2, Vector3};

use crate::control::reference::{LAG_BANDWIDTH_RADPS, YAW_LAG_BANDWIDTH_RADPS, wrap_pi};

/// Smallest radius (m), PX4's `_radius_min`.
pub const RADIUS_MIN_M: f64 = 1.0;
/// Largest tangential speed (m/s), PX4's `_velocity_max`.
pub const SPEED_MAX_MPS: f64 = 10.0;
/// Largest centripetal acceleration the speed is reduced to (m/s^2), PX4's `_acceleration_max`.
pub const ACC_CENTRIPETAL_MAX_MPS2: f64 = 2.0;
/// Radius when nothing gave one (m): PX4's default when Orbit is entered by a mode change.
pub const DEFAULT_RADIUS_M: f64 = 1.0;
/// Speed when nothing gave one (m/s).
pub const DEFAULT_SPEED_MPS: f64 = 1.0;
/// Farther than this from the circle (m), the vehicle approaches it first.
pub const ON_CIRCLE_TOLERANCE_M: f64 = 1.0;
/// The approach is done when the reference is this close to the start point (m).
pub const APPROACH_DONE_M: f64 = 0.3;
/// Radial correction gain while circling (1/s).
pub const K_RADIAL_PER_S: f64 = 1.0;
/// Vertical correction gain while circling (1/s).
pub const K_VERTICAL_PER_S: f64 = 1.0;
/// The heading lead (s): the delay of the generator's three heading lags on a ramp.
pub const YAW_LEAD_S: f64 = 3.0 / YAW_LAG_BANDWIDTH_RADPS;
/// The position lead (s): the delay of the generator's two output lags, by which its carrot
/// (which the velocity field moves) runs ahead of the output (where the field is evaluated).
pub const POS_LEAD_S: f64 = 2.0 / LAG_BANDWIDTH_RADPS;

/// ORBIT_YAW_BEHAVIOUR.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YawBehaviour {
    /// 0 HOLD_FRONT_TO_CIRCLE_CENTER (PX4's default).
    FrontToCentre,
    /// 1 HOLD_INITIAL_HEADING: the heading when the orbit started.
    InitialHeading,
    /// 2 UNCONTROLLED: the heading is left as it is.
    Uncontrolled,
    /// 3 HOLD_FRONT_TANGENT_TO_CIRCLE: facing the direction of travel.
    Tangent,
    /// 4 RC_CONTROLLED: flown as the initial heading (no yaw stick in Orbit here).
    RcControlled,
}

impl YawBehaviour {
    /// From param 3: 0..4 as above; 5 (UNCHANGED) keeps `current`; NaN, fractions and
    /// anything else are 0, as PX4 reads them.
    pub fn from_param(p3: Option<f64>, current: Option<YawBehaviour>) -> YawBehaviour {
        match p3 {
            Some(1.0) => YawBehaviour::InitialHeading,
            Some(2.0) => YawBehaviour::Uncontrolled,
            Some(3.0) => YawBehaviour::Tangent,
            Some(4.0) => YawBehaviour::RcControlled,
            Some(5.0) => current.unwrap_or(YawBehaviour::FrontToCentre),
            _ => YawBehaviour::FrontToCentre,
        }
    }

    /// The MAVLink value.
    pub fn mav_value(self) -> u8 {
        match self {
            YawBehaviour::FrontToCentre => 0,
            YawBehaviour::InitialHeading => 1,
            YawBehaviour::Uncontrolled => 2,
            YawBehaviour::Tangent => 3,
            YawBehaviour::RcControlled => 4,
        }
    }
}

/// A DO_ORBIT as the link decodes it (MAVLink conventions: degrees, AMSL metres). `None` = not
/// given (NaN, or INT32_MAX / an out-of-range integer in COMMAND_INT's x and y).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OrbitRequest {
    /// Param 1: radius (m), the sign the direction (positive clockwise).
    pub radius_m: Option<f64>,
    /// Param 2: tangential speed (m/s; its magnitude is used).
    pub speed_mps: Option<f64>,
    /// Param 3: ORBIT_YAW_BEHAVIOUR as sent.
    pub yaw_behaviour: Option<f64>,
    /// Param 5 / x: centre latitude (deg).
    pub lat_deg: Option<f64>,
    /// Param 6 / y: centre longitude (deg).
    pub lon_deg: Option<f64>,
    /// Param 7 / z: altitude (m AMSL, also in COMMAND_INT whatever its frame, as PX4).
    pub alt_amsl_m: Option<f64>,
}

/// A request in the local frame (what the commander resolves from an [`OrbitRequest`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OrbitGoal {
    /// Signed radius (m).
    pub radius_m: Option<f64>,
    /// Speed (m/s).
    pub speed_mps: Option<f64>,
    /// Param 3 as sent.
    pub yaw_behaviour: Option<f64>,
    /// Centre (m, NWU x / y about home).
    pub centre_m: Option<Vector2<f64>>,
    /// Height above home (m).
    pub height_m: Option<f64>,
}

/// Where the vehicle (its reference) is when an orbit is planned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Here {
    /// Position (m, NWU).
    pub pos_m: Vector3<f64>,
    /// Heading (rad, paper frame).
    pub yaw_rad: f64,
}

/// What the reference generator is asked for this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrbitSetpoint {
    /// Fly to this point and stop (the approach).
    Position(Vector3<f64>),
    /// Move with this velocity (m/s, NWU): circling.
    Velocity(Vector3<f64>),
}

/// The phase of an orbit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Flying to the start point on the circle.
    Approach {
        /// The start point (m, NWU).
        start_m: Vector3<f64>,
    },
    /// On the circle.
    Circling,
}

/// A planned orbit and its progress (Copy: it is Orbit mode's data).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Centre (m, NWU x / y).
    pub centre_m: Vector2<f64>,
    /// Height above home (m).
    pub height_m: f64,
    /// Radius (m, > 0).
    pub radius_m: f64,
    /// Clockwise seen from above (a positive commanded radius).
    pub clockwise: bool,
    /// Tangential speed (m/s, > 0).
    pub speed_mps: f64,
    /// The heading behaviour.
    pub yaw: YawBehaviour,
    /// The heading when the orbit started (HOLD_INITIAL_HEADING).
    pub initial_yaw_rad: f64,
    /// Approach or circling.
    pub phase: Phase,
}

/// An orbit as ORBIT_EXECUTION_STATUS reports it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OrbitStatus {
    /// Radius (m), positive clockwise.
    pub radius_m: f64,
    /// Centre latitude (deg).
    pub lat_deg: f64,
    /// Centre longitude (deg).
    pub lon_deg: f64,
    /// Altitude (m AMSL).
    pub alt_amsl_m: f64,
}

/// The limits an orbit plans with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitLimits {
    /// MC_ORBIT_RAD_MAX (m).
    pub radius_max_m: f64,
    /// Vertical acceptance (NAV_MC_ALT_RAD, m): off the altitude by more, approach first.
    pub alt_tolerance_m: f64,
}

/// The speed for radius `r`: at most [`SPEED_MAX_MPS`] and `sqrt(a_max r)`.
pub fn limit_speed(speed_mps: f64, radius_m: f64) -> f64 {
    speed_mps
        .abs()
        .min(SPEED_MAX_MPS)
        .min((ACC_CENTRIPETAL_MAX_MPS2 * radius_m).sqrt())
}

impl Orbit {
    /// Plan an orbit from `goal`: given values win, then `current`'s (a DO_ORBIT while
    /// orbiting), then the vehicle's position and altitude and the defaults.
    pub fn plan(
        current: Option<&Orbit>,
        goal: &OrbitGoal,
        here: &Here,
        limits: &OrbitLimits,
    ) -> Orbit {
        let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
        let (radius_signed, clockwise_now) = match (finite(goal.radius_m), current) {
            (Some(r), _) => (r.abs(), r >= 0.0),
            (None, Some(c)) => (c.radius_m, c.clockwise),
            (None, None) => (DEFAULT_RADIUS_M, true),
        };
        let radius_m = radius_signed.clamp(RADIUS_MIN_M, limits.radius_max_m.max(RADIUS_MIN_M));
        let speed = match (finite(goal.speed_mps), current) {
            (Some(v), _) => v.abs(),
            (None, Some(c)) => c.speed_mps,
            (None, None) => DEFAULT_SPEED_MPS,
        };
        let centre_m = goal
            .centre_m
            .filter(|c| c.iter().all(|x| x.is_finite()))
            .or(current.map(|c| c.centre_m))
            .unwrap_or(here.pos_m.xy());
        let height_m = finite(goal.height_m)
            .or(current.map(|c| c.height_m))
            .unwrap_or(here.pos_m.z);
        let yaw = YawBehaviour::from_param(finite(goal.yaw_behaviour), current.map(|c| c.yaw));
        let mut o = Orbit {
            centre_m,
            height_m,
            radius_m,
            clockwise: clockwise_now,
            speed_mps: limit_speed(speed, radius_m).max(0.0),
            yaw,
            initial_yaw_rad: current.map_or(here.yaw_rad, |c| c.initial_yaw_rad),
            phase: Phase::Circling,
        };
        o.phase = o.phase_from(here, limits);
        o
    }

    /// Approach if `here` is off the circle, else circle.
    fn phase_from(&self, here: &Here, limits: &OrbitLimits) -> Phase {
        let rel = here.pos_m.xy() - self.centre_m;
        let d = rel.norm();
        let off_radius = (d - self.radius_m).abs() > ON_CIRCLE_TOLERANCE_M;
        let off_height = (here.pos_m.z - self.height_m).abs() > limits.alt_tolerance_m;
        if !(off_radius || off_height) {
            return Phase::Circling;
        }
        // The nearest point of the circle; from the centre itself, the one ahead.
        let dir = if d > 1e-3 {
            rel / d
        } else {
            Vector2::new(here.yaw_rad.cos(), here.yaw_rad.sin())
        };
        let p = self.centre_m + dir * self.radius_m;
        Phase::Approach {
            start_m: Vector3::new(p.x, p.y, self.height_m),
        }
    }

    /// The angular rate about the vertical (rad/s, NWU: counter-clockwise positive).
    pub fn angular_rate_radps(&self) -> f64 {
        let w = self.speed_mps / self.radius_m;
        if self.clockwise { -w } else { w }
    }

    /// The signed radius (positive clockwise), as ORBIT_EXECUTION_STATUS reports it.
    pub fn signed_radius_m(&self) -> f64 {
        if self.clockwise {
            self.radius_m
        } else {
            -self.radius_m
        }
    }

    /// One tick: from the reference's position `ref_pos_m` (NWU) and its heading target
    /// `yaw_target_rad`, the setpoint and the heading to ask for (`None`: leave it).
    pub fn step(
        &mut self,
        ref_pos_m: Vector3<f64>,
        yaw_target_rad: f64,
    ) -> (OrbitSetpoint, Option<f64>) {
        if let Phase::Approach { start_m } = self.phase {
            if (ref_pos_m - start_m).norm() > APPROACH_DONE_M {
                // On the way, the heading already turns to what it will be at the start point.
                let yaw = self.heading_at(start_m.xy(), yaw_target_rad, false);
                return (OrbitSetpoint::Position(start_m), yaw);
            }
            self.phase = Phase::Circling;
        }
        let rel = ref_pos_m.xy() - self.centre_m;
        let d = rel.norm();
        let out_here = if d > 1e-6 {
            rel / d
        } else {
            Vector2::new(1.0, 0.0)
        };
        // The field at the carrot: `POS_LEAD_S` further round the circle than the output (else
        // its tangent points outwards there by the lead angle, and the radius settles
        // `v sin(lead) / K_RADIAL` wide).
        let (sin, cos) = (self.angular_rate_radps() * POS_LEAD_S).sin_cos();
        let out = Vector2::new(
            cos * out_here.x - sin * out_here.y,
            sin * out_here.x + cos * out_here.y,
        );
        // Counter-clockwise tangent in NWU is z x out; clockwise the opposite.
        let ccw = Vector2::new(-out.y, out.x);
        let tangent = if self.clockwise { -ccw } else { ccw };
        let v_xy = tangent * self.speed_mps + out * (K_RADIAL_PER_S * (self.radius_m - d));
        let v_z = K_VERTICAL_PER_S * (self.height_m - ref_pos_m.z);
        let yaw = self.heading_at(ref_pos_m.xy(), yaw_target_rad, true);
        (
            OrbitSetpoint::Velocity(Vector3::new(v_xy.x, v_xy.y, v_z)),
            yaw,
        )
    }

    /// The heading at point `p_xy` on (or heading for) the circle; `lead` adds the generator's
    /// heading delay times the angular rate (while circling).
    fn heading_at(&self, p_xy: Vector2<f64>, yaw_target_rad: f64, lead: bool) -> Option<f64> {
        let rel = p_xy - self.centre_m;
        let lead_rad = if lead {
            self.angular_rate_radps() * YAW_LEAD_S
        } else {
            0.0
        };
        let along = |bearing: f64| Some(wrap_pi(bearing + lead_rad));
        match self.yaw {
            YawBehaviour::FrontToCentre if rel.norm() > 1e-3 => along((-rel.y).atan2(-rel.x)),
            YawBehaviour::FrontToCentre => Some(yaw_target_rad),
            YawBehaviour::Tangent if rel.norm() > 1e-3 => {
                let to_centre = (-rel.y).atan2(-rel.x);
                let quarter = std::f64::consts::FRAC_PI_2;
                // Clockwise (seen from above) the centre is on the right: travel is the bearing
                // to the centre turned a quarter counter-clockwise (+ in NWU).
                along(to_centre + if self.clockwise { quarter } else { -quarter })
            }
            YawBehaviour::Tangent => Some(yaw_target_rad),
            YawBehaviour::InitialHeading | YawBehaviour::RcControlled => Some(self.initial_yaw_rad),
            YawBehaviour::Uncontrolled => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::reference::{ReferenceGenerator, ReferenceLimits};

    const LIMITS: OrbitLimits = OrbitLimits {
        radius_max_m: 1000.0,
        alt_tolerance_m: 0.8,
    };

    fn here(x: f64, y: f64, z: f64) -> Here {
        Here {
            pos_m: Vector3::new(x, y, z),
            yaw_rad: 0.0,
        }
    }

    fn goal(r: f64, v: f64, yaw: f64, c: (f64, f64), h: f64) -> OrbitGoal {
        OrbitGoal {
            radius_m: Some(r),
            speed_mps: Some(v),
            yaw_behaviour: Some(yaw),
            centre_m: Some(Vector2::new(c.0, c.1)),
            height_m: Some(h),
        }
    }

    /// Fly `o` through a reference generator with PX4-like limits for `seconds` (1 kHz), the
    /// generator's output standing in for the vehicle; returns the reference after each step.
    fn fly(
        o: &mut Orbit,
        start: Vector3<f64>,
        seconds: f64,
    ) -> Vec<(f64, crate::control::Reference)> {
        let limits = ReferenceLimits {
            vel_xy_mps: 12.0,
            ..ReferenceLimits::default()
        };
        let mut g = ReferenceGenerator::new(start, 0.0, limits);
        let dt = 0.001;
        let mut out = Vec::new();
        for k in 0..(seconds / dt) as usize {
            let r = g.current();
            let (sp, yaw) = o.step(r.pos_m, g.yaw_target());
            match sp {
                OrbitSetpoint::Position(p) => g.set_position_target(p),
                OrbitSetpoint::Velocity(v) => g.set_velocity_target(v),
            }
            if let Some(y) = yaw {
                g.set_yaw_target(y);
            }
            out.push(((k + 1) as f64 * dt, g.step(dt)));
        }
        out
    }

    #[test]
    fn radius_and_speed_are_clamped_as_px4_does() {
        let h = here(0.0, 0.0, 10.0);
        let o = Orbit::plan(None, &goal(0.2, 3.0, 0.0, (0.0, 0.0), 10.0), &h, &LIMITS);
        assert_eq!(o.radius_m, RADIUS_MIN_M);
        // v^2 / r <= 2: at 1 m at most sqrt(2).
        assert!((o.speed_mps - 2f64.sqrt()).abs() < 1e-12);
        let lim = OrbitLimits {
            radius_max_m: 50.0,
            ..LIMITS
        };
        let o = Orbit::plan(None, &goal(-500.0, 30.0, 0.0, (0.0, 0.0), 10.0), &h, &lim);
        assert_eq!((o.radius_m, o.clockwise), (50.0, false));
        assert_eq!(o.speed_mps, SPEED_MAX_MPS);
        assert_eq!(o.signed_radius_m(), -50.0);
        // Negative speed: its magnitude.
        let o = Orbit::plan(None, &goal(20.0, -3.0, 0.0, (0.0, 0.0), 10.0), &h, &LIMITS);
        assert_eq!((o.speed_mps, o.clockwise), (3.0, true));
    }

    #[test]
    fn missing_values_come_from_the_current_orbit_then_the_vehicle() {
        let h = here(3.0, 4.0, 12.0);
        let fresh = Orbit::plan(None, &OrbitGoal::default(), &h, &LIMITS);
        assert_eq!(fresh.centre_m, Vector2::new(3.0, 4.0));
        assert_eq!(fresh.height_m, 12.0);
        assert_eq!(
            (fresh.radius_m, fresh.speed_mps),
            (DEFAULT_RADIUS_M, DEFAULT_SPEED_MPS)
        );
        assert_eq!(fresh.yaw, YawBehaviour::FrontToCentre);
        // At the centre: off the circle by its radius (1 m) is not more than the tolerance.
        assert_eq!(fresh.phase, Phase::Circling);

        let first = Orbit::plan(None, &goal(-15.0, 2.0, 3.0, (10.0, 0.0), 20.0), &h, &LIMITS);
        let again = OrbitGoal {
            speed_mps: Some(4.0),
            yaw_behaviour: Some(5.0),
            ..OrbitGoal::default()
        };
        let second = Orbit::plan(Some(&first), &again, &h, &LIMITS);
        assert_eq!(second.centre_m, Vector2::new(10.0, 0.0));
        assert_eq!((second.radius_m, second.clockwise), (15.0, false));
        assert_eq!(second.height_m, 20.0);
        assert_eq!(second.speed_mps, 4.0);
        assert_eq!(second.yaw, YawBehaviour::Tangent, "5 = unchanged");
        for (p3, want) in [
            (None, YawBehaviour::FrontToCentre),
            (Some(7.0), YawBehaviour::FrontToCentre),
            (Some(1.5), YawBehaviour::FrontToCentre),
            (Some(1.0), YawBehaviour::InitialHeading),
            (Some(2.0), YawBehaviour::Uncontrolled),
            (Some(4.0), YawBehaviour::RcControlled),
        ] {
            assert_eq!(
                YawBehaviour::from_param(p3, Some(YawBehaviour::Tangent)),
                want
            );
        }
    }

    #[test]
    fn off_the_circle_it_approaches_the_nearest_point_then_circles() {
        // 30 m north of the centre, 5 m low: start point 10 m north of the centre at 15 m.
        let h = here(30.0, 0.0, 10.0);
        let mut o = Orbit::plan(None, &goal(10.0, 2.0, 0.0, (0.0, 0.0), 15.0), &h, &LIMITS);
        assert_eq!(
            o.phase,
            Phase::Approach {
                start_m: Vector3::new(10.0, 0.0, 15.0)
            }
        );
        let log = fly(&mut o, h.pos_m, 40.0);
        let first_circling = log
            .iter()
            .position(|(_, r)| (r.pos_m - Vector3::new(10.0, 0.0, 15.0)).norm() <= APPROACH_DONE_M)
            .expect("reached the start point");
        // 20 m at cruise (5 m/s) with the braking: about 6-9 s.
        let t = log[first_circling].0;
        assert!((4.0..12.0).contains(&t), "start point at {t:.1} s");
        assert_eq!(o.phase, Phase::Circling);
        // Heading towards the centre on the way in (south, psi = pi).
        let (_, r) = log[first_circling];
        assert!(
            wrap_pi(r.yaw_rad - std::f64::consts::PI).abs() < 0.05,
            "{}",
            r.yaw_rad
        );
    }

    #[test]
    fn circling_holds_the_radius_speed_direction_and_faces_the_centre() {
        for (r_cmd, v) in [(10.0f64, 2.0f64), (-5.0, 3.0), (30.0, 5.0)] {
            let radius = r_cmd.abs();
            let start = Vector3::new(radius, 0.0, 10.0);
            let mut o = Orbit::plan(
                None,
                &goal(r_cmd, v, 0.0, (0.0, 0.0), 10.0),
                &here(start.x, start.y, start.z),
                &LIMITS,
            );
            assert_eq!(o.phase, Phase::Circling);
            let log = fly(&mut o, start, 60.0);
            // After 15 s of spin-up, for the rest: radius, speed, height, heading.
            let settled: Vec<_> = log.iter().filter(|(t, _)| *t > 15.0).collect();
            let mut max_radius_err: f64 = 0.0;
            let mut max_speed_err: f64 = 0.0;
            let mut max_yaw_err: f64 = 0.0;
            let mut max_height_err: f64 = 0.0;
            let mut omega_sum = 0.0;
            for (_, r) in &settled {
                let d = r.pos_m.xy().norm();
                max_radius_err = max_radius_err.max((d - radius).abs());
                max_speed_err = max_speed_err.max((r.vel_mps.xy().norm() - v).abs());
                max_height_err = max_height_err.max((r.pos_m.z - 10.0).abs());
                let to_centre = (-r.pos_m.y).atan2(-r.pos_m.x);
                max_yaw_err = max_yaw_err.max(wrap_pi(r.yaw_rad - to_centre).abs());
                // Angular rate about +z (NWU): (p x v).z / d^2.
                omega_sum += (r.pos_m.x * r.vel_mps.y - r.pos_m.y * r.vel_mps.x) / (d * d);
            }
            let omega = omega_sum / settled.len() as f64;
            let want = if r_cmd > 0.0 { -v / radius } else { v / radius };
            assert!(
                max_radius_err < 0.05,
                "r {r_cmd}: radius error {max_radius_err:.3} m"
            );
            assert!(
                max_speed_err < 0.05,
                "r {r_cmd}: speed error {max_speed_err:.3} m/s"
            );
            assert!(
                max_height_err < 0.01,
                "r {r_cmd}: height error {max_height_err:.3} m"
            );
            assert!(
                (omega - want).abs() < 0.01 * want.abs(),
                "r {r_cmd}: angular rate {omega:.4} rad/s, want {want:.4}"
            );
            assert!(
                max_yaw_err < 2f64.to_radians(),
                "r {r_cmd}: heading off the centre by {:.2} deg",
                max_yaw_err.to_degrees()
            );
        }
    }

    #[test]
    fn tangent_and_initial_heading_behaviours() {
        let start = Vector3::new(10.0, 0.0, 10.0);
        let h = Here {
            pos_m: start,
            yaw_rad: 0.7,
        };
        let mut o = Orbit::plan(None, &goal(10.0, 2.0, 3.0, (0.0, 0.0), 10.0), &h, &LIMITS);
        let log = fly(&mut o, start, 40.0);
        for (_, r) in log.iter().filter(|(t, _)| *t > 15.0) {
            let travel = r.vel_mps.y.atan2(r.vel_mps.x);
            assert!(wrap_pi(r.yaw_rad - travel).abs() < 3f64.to_radians());
        }
        let mut o = Orbit::plan(None, &goal(10.0, 2.0, 1.0, (0.0, 0.0), 10.0), &h, &LIMITS);
        let (_, yaw) = o.step(start, 0.0);
        assert_eq!(yaw, Some(0.7));
        let mut o = Orbit::plan(None, &goal(10.0, 2.0, 2.0, (0.0, 0.0), 10.0), &h, &LIMITS);
        assert_eq!(o.step(start, 0.0).1, None, "uncontrolled");
    }

    #[test]
    fn clockwise_seen_from_above_goes_from_north_to_east() {
        // NWU: east is -y. From north of the centre, clockwise moves east first.
        let h = here(10.0, 0.0, 10.0);
        let mut o = Orbit::plan(None, &goal(10.0, 2.0, 0.0, (0.0, 0.0), 10.0), &h, &LIMITS);
        let (sp, _) = o.step(h.pos_m, 0.0);
        let OrbitSetpoint::Velocity(v) = sp else {
            panic!("{sp:?}")
        };
        // East, turned a little further round (the carrot's lead): towards the south.
        assert!(v.y < -1.9 && v.x < 0.0 && v.x > -0.3, "{v:?}");
        assert!(o.angular_rate_radps() < 0.0);
    }
}
