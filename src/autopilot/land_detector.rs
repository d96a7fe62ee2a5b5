//! The land detector: whether a flying vehicle has landed, in every flight mode.
//!
//! PX4's multicopter detector in three stages, each a condition that must hold for a third of
//! the trigger time and drops out at once when it fails:
//! 1. *ground contact*: touching the ground, no vertical or horizontal movement, and (until a
//!    later stage is reached) the setpoint wants to go down: a vehicle resting on the ground at
//!    its setpoint is not landing;
//! 2. *maybe landed*: ground contact, and the thrust below what holds the weight (the ground
//!    carries some of it);
//! 3. *landed*: maybe landed, held.
//!
//! PX4 tests low thrust against a fraction of hover throttle (0.3, then 0.1) because its position
//! controller idles the motors on ground contact; the laws here have no such branch and wind
//! thrust down slowly in contact (the observer restarts every step there), so "below what
//! holds the weight" is the test. PX4's rotation check is left out: the ground model levels the
//! vehicle and stops its rotation on contact. Ground contact comes from the simulation's ground
//! model (or a height within [`TOUCHDOWN_HEIGHT_M`] of the ground).
//!
//! Pure: time and the measured state are passed in.

use nalgebra::Vector3;

/// Total time the three stages take when their conditions hold throughout (s). PX4's
/// LNDMC_TRIG_TIME defaults to 1 s; this vehicle has always declared a landing 0.3 s after
/// touchdown, and keeps doing so.
pub const LAND_TRIGGER_S: f64 = 0.3;
/// Faster vertically than this is moving (m/s): PX4's LNDMC_Z_VEL_MAX default.
pub const LAND_Z_VEL_MAX_MPS: f64 = 0.25;
/// Faster horizontally than this is moving (m/s): PX4's LNDMC_XY_VEL_MAX default.
pub const LAND_XY_VEL_MAX_MPS: f64 = 1.5;
/// Thrust below this fraction of the hover thrust is "low": the ground carries the rest.
pub const LAND_LOW_THRUST_FRAC: f64 = 0.95;
/// A setpoint descending faster than this wants to go down (m/s); below MPC_LAND_SPEED's
/// minimum (0.2 m/s), so every landing descent counts.
pub const LAND_DESCENT_INTENT_MPS: f64 = 0.1;
/// Height below which the vehicle counts as touching down when the ground model is silent (m).
pub const TOUCHDOWN_HEIGHT_M: f64 = 0.03;

/// What the detector looks at each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandInput {
    /// Vehicle time (µs).
    pub time_us: u64,
    /// Height above the ground (m).
    pub height_m: f64,
    /// The ground model reports contact.
    pub on_ground: bool,
    /// Velocity (m/s, NWU: z up).
    pub vel_mps: Vector3<f64>,
    /// Commanded collective thrust U1 (N).
    pub thrust_n: f64,
    /// Thrust that balances the weight, m g (N).
    pub hover_thrust_n: f64,
    /// The setpoint's (reference's) vertical velocity (m/s, z up).
    pub setpoint_vel_z_mps: f64,
}

/// How far the detector has got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LandStage {
    /// None of the stages holds.
    Flying,
    /// Stage 1 holds.
    GroundContact,
    /// Stage 2 holds.
    MaybeLanded,
    /// Stage 3: landed.
    Landed,
}

/// A condition that must hold for a time before it counts; false at once when it fails.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Hysteresis {
    since_us: Option<u64>,
    on: bool,
}

impl Hysteresis {
    fn update(&mut self, condition: bool, now_us: u64, hold_us: u64) -> bool {
        if condition {
            let since = *self.since_us.get_or_insert(now_us);
            self.on = now_us.saturating_sub(since) >= hold_us;
        } else {
            *self = Hysteresis::default();
        }
        self.on
    }
}

/// The detector. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LandDetector {
    ground_contact: Hysteresis,
    maybe_landed: Hysteresis,
    landed: Hysteresis,
}

impl LandDetector {
    /// Flying, nothing held yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget everything (after a landing, a disarm, a takeoff).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The stage reached at the last update.
    pub fn stage(&self) -> LandStage {
        if self.landed.on {
            LandStage::Landed
        } else if self.maybe_landed.on {
            LandStage::MaybeLanded
        } else if self.ground_contact.on {
            LandStage::GroundContact
        } else {
            LandStage::Flying
        }
    }

    /// One step; true when the vehicle has landed.
    pub fn update(&mut self, input: &LandInput) -> bool {
        let hold_us = (LAND_TRIGGER_S / 3.0 * 1e6).round() as u64;
        let now = input.time_us;
        let touching = input.on_ground || input.height_m < TOUCHDOWN_HEIGHT_M;
        let still = input.vel_mps.z.abs() <= LAND_Z_VEL_MAX_MPS
            && input.vel_mps.xy().norm() <= LAND_XY_VEL_MAX_MPS;
        // PX4: "ground contact requires commanded descent until landed".
        let wants_down = input.setpoint_vel_z_mps < -LAND_DESCENT_INTENT_MPS
            || self.maybe_landed.on
            || self.landed.on;
        let contact = self
            .ground_contact
            .update(touching && still && wants_down, now, hold_us);
        let low_thrust = input.thrust_n < LAND_LOW_THRUST_FRAC * input.hover_thrust_n;
        let maybe = self
            .maybe_landed
            .update(contact && low_thrust, now, hold_us);
        self.landed.update(maybe, now, hold_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOVER_N: f64 = 10.0;

    /// A scripted descent: time advances 1 ms per step; the closure sets the step's input.
    struct Run {
        det: LandDetector,
        input: LandInput,
    }

    impl Run {
        fn new() -> Self {
            Run {
                det: LandDetector::new(),
                input: LandInput {
                    time_us: 0,
                    height_m: 2.0,
                    on_ground: false,
                    vel_mps: Vector3::new(0.0, 0.0, -0.7),
                    thrust_n: HOVER_N,
                    hover_thrust_n: HOVER_N,
                    setpoint_vel_z_mps: -0.7,
                },
            }
        }

        /// Step for `ms` milliseconds; the time of the first step that says landed.
        fn steps(&mut self, ms: u64, mut each: impl FnMut(&mut LandInput)) -> Option<u64> {
            let mut landed_at = None;
            for _ in 0..ms {
                self.input.time_us += 1000;
                each(&mut self.input);
                if self.det.update(&self.input) && landed_at.is_none() {
                    landed_at = Some(self.input.time_us);
                }
            }
            landed_at
        }

        fn touch_down(i: &mut LandInput) {
            i.height_m = 0.0;
            i.on_ground = true;
            i.vel_mps = Vector3::zeros();
        }
    }

    #[test]
    fn a_descent_onto_the_ground_with_falling_thrust_lands_after_the_trigger_time() {
        let mut r = Run::new();
        assert_eq!(r.steps(500, |_| {}), None, "in the air");
        assert_eq!(r.det.stage(), LandStage::Flying);
        let t0 = r.input.time_us + 1000; // the first step in contact
        // Touchdown; thrust already below the weight (the controller pushes down).
        let landed = r.steps(400, |i| {
            Run::touch_down(i);
            i.thrust_n = 0.9 * HOVER_N;
        });
        assert_eq!(landed, Some(t0 + 300_000), "three stages of 0.1 s");
        assert_eq!(r.det.stage(), LandStage::Landed);
    }

    #[test]
    fn each_stage_waits_for_its_own_condition() {
        let mut r = Run::new();
        let t0 = r.input.time_us + 1000;
        // In contact but the thrust still holds the weight: stage 1 only.
        assert_eq!(r.steps(250, Run::touch_down), None);
        assert_eq!(r.det.stage(), LandStage::GroundContact);
        // Thrust falls below the weight at t0 + 250 ms: stage 2 at +350, landed at +450.
        let landed = r.steps(300, |i| {
            Run::touch_down(i);
            i.thrust_n = 0.5 * HOVER_N;
        });
        assert_eq!(landed, Some(t0 + 450_000));
    }

    #[test]
    fn any_condition_failing_drops_out_at_once_and_starts_over() {
        let mut r = Run::new();
        let low = |i: &mut LandInput| {
            Run::touch_down(i);
            i.thrust_n = 0.0;
        };
        assert_eq!(r.steps(250, low), None);
        assert_eq!(r.det.stage(), LandStage::MaybeLanded);
        // A bounce (vertical speed) for one step resets every stage.
        r.steps(1, |i| i.vel_mps.z = 0.5);
        assert_eq!(r.det.stage(), LandStage::Flying);
        let t1 = r.input.time_us + 1000;
        assert_eq!(r.steps(400, low), Some(t1 + 300_000));
        // Sliding sideways is movement too.
        let mut r = Run::new();
        assert_eq!(
            r.steps(1000, |i| {
                low(i);
                i.vel_mps.x = 2.0;
            }),
            None
        );
        // Off the ground (above the touchdown height, no contact) is flying.
        let mut r = Run::new();
        assert_eq!(
            r.steps(1000, |i| {
                low(i);
                i.on_ground = false;
                i.height_m = 0.5;
            }),
            None
        );
        // Within 3 cm of the ground counts as contact when the ground model is silent.
        let mut r = Run::new();
        assert!(
            r.steps(1000, |i| {
                low(i);
                i.on_ground = false;
                i.height_m = 0.01;
            })
            .is_some()
        );
    }

    /// Position / Hold / Offboard at a setpoint on the ground: resting there is not landing,
    /// whatever the thrust; the same vehicle told to go down (a descending setpoint) lands.
    #[test]
    fn resting_on_the_ground_at_the_setpoint_is_not_landing_but_a_descending_setpoint_is() {
        let mut r = Run::new();
        let at_setpoint = |i: &mut LandInput| {
            Run::touch_down(i);
            i.thrust_n = 0.2 * HOVER_N;
            i.setpoint_vel_z_mps = 0.0;
        };
        assert_eq!(r.steps(5000, at_setpoint), None);
        assert_eq!(r.det.stage(), LandStage::Flying);
        let t1 = r.input.time_us + 1000;
        let descending = |i: &mut LandInput| {
            at_setpoint(i);
            i.setpoint_vel_z_mps = -0.5;
        };
        assert_eq!(r.steps(1000, descending), Some(t1 + 300_000));
        // Once maybe landed, the setpoint may stop descending (a mode change, a new setpoint).
        let mut r = Run::new();
        r.steps(250, descending);
        assert_eq!(r.det.stage(), LandStage::MaybeLanded);
        // Stage 2 since the step at +100 ms, stage 3 due at +300 ms; 250 steps are done.
        let t2 = r.input.time_us;
        assert_eq!(r.steps(200, at_setpoint), Some(t2 + 51_000));
    }

    #[test]
    fn reset_forgets_the_stages() {
        let mut r = Run::new();
        r.steps(250, |i| {
            Run::touch_down(i);
            i.thrust_n = 0.0;
        });
        assert_eq!(r.det.stage(), LandStage::MaybeLanded);
        r.det.reset();
        assert_eq!(r.det.stage(), LandStage::Flying);
        assert_eq!(r.det, LandDetector::new());
    }
}
