//! Follow-me (PX4's AUTO.FOLLOW_TARGET): the target estimator that turns FOLLOW_TARGET reports
//! into a predicted target position and velocity, and the follow setpoint flown behind, beside or
//! in front of it (docs/follow.md).
//!
//! Owns the follow state only: the estimator, the smoothing filter on its output, the target's
//! course, the orbit angle around the target and the follow distance, height and angle as the
//! sticks adjust them. Pure: time, the vehicle's position, the sticks and the FLW_TGT_*
//! parameters are passed in; everything is in NED about home (PX4's frame: angles clockwise
//! from north, as FLW_TGT_FA counts them). The commander converts to the paper frame and flies
//! the setpoint through the reference generator.
//!
//! # How (PX4's `TargetEstimator` and `FlightTaskAutoFollowTarget`, in our own code)
//!
//! - **Estimator**: an alpha-beta-gamma filter on position, velocity and acceleration. Between
//!   reports it predicts (`p += v dt + a dt^2 / 2`, `v += a dt`). A report's position is fused at
//!   most every [`MIN_POS_FUSION_US`], its velocity at most every [`MIN_VEL_FUSION_US`] (and a
//!   repeated value only after twice that), with gains from FLW_TGT_RS (`beta = RS^(1/3)`,
//!   RS clamped to 0.1..1: position gains `G = 1 - beta^3`, `H = 1.5 (1 - beta)^2 (1 + beta)`,
//!   `K = 0.5 (1 - beta)^3`; velocity gains with `0.9 beta`: `G = 1 - beta^2`, `H = (1 - beta)^2`).
//!   It starts only from a report with a position (velocity-only reports never move the vehicle).
//!   Without a report for [`STALE_TIMEOUT_US`] the velocity and acceleration are zeroed and the
//!   position kept: the vehicle holds its follow position about the last known target.
//! - **Filter**: a second-order reference model (natural frequency [`FILTER_OMEGA_RADPS`],
//!   damping [`FILTER_DAMPING`]) driven by the estimate's position and velocity smooths the noisy
//!   target into a kinematically feasible one.
//! - **Course**: the direction of the filtered velocity, updated only while both the filtered
//!   and the estimated speed are at least [`COURSE_SPEED_DEADZONE_MPS`] (north until then).
//! - **Orbit angle**: where around the target the vehicle sits, `course + follow angle`,
//!   reached along a jerk-limited trajectory whose tangential speed is at most FLW_TGT_MAX_VEL
//!   (acceleration [`ORBIT_MAX_ACC_MPS2`], jerk [`ORBIT_MAX_JERK_MPS3`], both divided by the
//!   follow distance), so a new follow angle flies round the target instead of across it.
//! - **Setpoint**: target + distance along the orbit angle; height FLW_TGT_HT above home
//!   (FLW_TGT_ALT_M 0; 1, terrain, is the same over this simulator's flat ground) or above the
//!   target (2). Velocity feed-forward: the filtered target velocity plus the orbit's tangential
//!   velocity (plus the rate of a stick adjustment). Horizontal tracking only within
//!   [`ALT_ACCEPTANCE_M`] of the setpoint's height; below [`MIN_SAFETY_ALT_M`] a slow climb.
//!   Heading towards the target when more than [`MIN_YAW_DISTANCE_M`] from it.
//! - **Sticks** (MANUAL_CONTROL, if present): throttle changes the height at
//!   [`HEIGHT_ADJUST_MPS`], pitch the distance at [`DISTANCE_ADJUST_MPS`], roll the angle at
//!   [`ANGLE_ADJUST_RADPS`] (at most FLW_TGT_MAX_VEL / distance), each only while the vehicle is
//!   within [`ADJUST_WINDOW_S`] of that speed of its setpoint, so the setting never runs away
//!   from the vehicle. A changed FLW_TGT_HT / _DST / _FA parameter replaces the adjusted value.

use nalgebra::{Vector2, Vector3};

use crate::control::reference::{max_speed_from_distance, wrap_pi};

/// Without a report this long the target counts as lost: velocity and acceleration zeroed,
/// position kept (µs; PX4 `GPS_MESSAGE_STALE_TIMEOUT_MS`).
pub const STALE_TIMEOUT_US: u64 = 3_000_000;
/// Least time between two position fusions (µs).
pub const MIN_POS_FUSION_US: u64 = 500_000;
/// Least time between two velocity fusions (µs).
pub const MIN_VEL_FUSION_US: u64 = 100_000;
/// The estimated acceleration is clamped to this (m/s^2, 2 g).
pub const ACC_SATURATION_MPS2: f64 = 20.0;
/// Natural frequency of the second-order filter on the estimate (rad/s).
pub const FILTER_OMEGA_RADPS: f64 = 1.0;
/// Damping ratio of that filter (PX4: 0.7071).
pub const FILTER_DAMPING: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// The course follows the target's velocity only at or above this speed (m/s).
pub const COURSE_SPEED_DEADZONE_MPS: f64 = 1.0;
/// Jerk of the orbit-angle trajectory, as a tangential jerk (m/s^3).
pub const ORBIT_MAX_JERK_MPS3: f64 = 4.0;
/// Acceleration of the orbit-angle trajectory, as a tangential acceleration (m/s^2).
pub const ORBIT_MAX_ACC_MPS2: f64 = 2.0;
/// Follow distance change at full pitch stick (m/s).
pub const DISTANCE_ADJUST_MPS: f64 = 2.0;
/// Largest follow distance the sticks set (m).
pub const DISTANCE_MAX_M: f64 = 100.0;
/// Follow height change at full throttle stick (m/s).
pub const HEIGHT_ADJUST_MPS: f64 = 1.5;
/// Largest follow height the sticks set (m).
pub const HEIGHT_MAX_M: f64 = 100.0;
/// Follow angle change at full roll stick (rad/s), at most FLW_TGT_MAX_VEL / distance.
pub const ANGLE_ADJUST_RADPS: f64 = 1.5;
/// A stick adjusts a setting only while the vehicle is within this many seconds of the
/// adjustment speed of its setpoint (s).
pub const ADJUST_WINDOW_S: f64 = 0.5;
/// Below this height above the ground the vehicle stops following and climbs (m); also the
/// smallest height the sticks set.
pub const MIN_SAFETY_ALT_M: f64 = 1.0;
/// That climb's speed (m/s).
pub const EMERGENCY_ASCENT_MPS: f64 = 0.5;
/// Horizontal tracking only within this height of the setpoint (m).
pub const ALT_ACCEPTANCE_M: f64 = 3.0;
/// Heading towards the target only farther than this from it (m); also the smallest follow
/// distance the sticks set.
pub const MIN_YAW_DISTANCE_M: f64 = 1.0;

/// One FOLLOW_TARGET report, converted to NED about home (`None`: not given, or not usable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetReport {
    /// Reception time (µs, vehicle time).
    pub time_us: u64,
    /// Position (m, NED about home).
    pub pos_ned_m: Option<Vector3<f64>>,
    /// Velocity (m/s, NED).
    pub vel_ned_mps: Option<Vector3<f64>>,
}

/// The estimator's gains for one FLW_TGT_RS.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gains {
    g_p: f64,
    h_p: f64,
    k_p: f64,
    g_v: f64,
    h_v: f64,
}

impl Gains {
    fn from_responsiveness(rs: f64) -> Self {
        let rs = if rs.is_finite() {
            rs.clamp(0.1, 1.0)
        } else {
            0.1
        };
        let bp = rs.cbrt();
        let bv = 0.9 * bp;
        Gains {
            g_p: 1.0 - bp * bp * bp,
            h_p: 1.5 * (1.0 - bp) * (1.0 - bp) * (1.0 + bp),
            k_p: 0.5 * (1.0 - bp) * (1.0 - bp) * (1.0 - bp),
            g_v: 1.0 - bv * bv,
            h_v: (1.0 - bv) * (1.0 - bv),
        }
    }
}

/// What the estimator says about the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetEstimate {
    /// Position (m, NED).
    pub pos_ned_m: Vector3<f64>,
    /// Velocity (m/s, NED).
    pub vel_ned_mps: Vector3<f64>,
    /// Acceleration (m/s^2, NED).
    pub acc_ned_mps2: Vector3<f64>,
    /// No report for [`STALE_TIMEOUT_US`].
    pub stale: bool,
}

/// The target estimator. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TargetEstimator {
    /// Position, velocity, acceleration (`None` until a report with a position).
    state: Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)>,
    last_report_us: Option<u64>,
    last_predict_us: Option<u64>,
    last_pos_fusion_us: u64,
    last_vel_fusion_us: u64,
    pos_old: Option<Vector3<f64>>,
    vel_old: Option<Vector3<f64>>,
}

fn finite(v: &Vector3<f64>) -> bool {
    v.iter().all(|c| c.is_finite())
}

/// Whether a measurement is fused now: at least `min_us` after the last fusion of its kind, and
/// changed (or unchanged for twice that).
fn can_fuse(
    now_us: u64,
    last_us: u64,
    min_us: u64,
    m: &Vector3<f64>,
    old: Option<Vector3<f64>>,
) -> bool {
    let since = now_us.saturating_sub(last_us);
    let changed = old.is_none_or(|o| (m - o).norm() > 2.0 * f64::from(f32::EPSILON));
    since > min_us && (changed || since > 2 * min_us)
}

impl TargetEstimator {
    /// No target yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Advance the prediction to `now_us`; zero velocity and acceleration once stale.
    pub fn predict(&mut self, now_us: u64) {
        let dt = match self.last_predict_us {
            Some(t) => now_us.saturating_sub(t) as f64 * 1e-6,
            None => 0.0,
        }
        .min(2.0);
        self.last_predict_us = Some(now_us);
        let stale = self.stale(now_us);
        if let Some((p, v, a)) = self.state.as_mut() {
            *p += *v * dt + *a * (0.5 * dt * dt);
            *v += *a * dt;
            if stale {
                *v = Vector3::zeros();
                *a = Vector3::zeros();
            }
            if !(finite(p) && finite(v) && finite(a)) {
                *self = TargetEstimator::new();
            }
        }
    }

    /// Fuse a report with the gains of FLW_TGT_RS `responsiveness`. Reports older than the last
    /// position fusion, or a repeat of the last report's time, are dropped.
    pub fn update(&mut self, r: &TargetReport, responsiveness: f64) {
        if self.last_report_us == Some(r.time_us)
            || (self.state.is_some() && r.time_us <= self.last_pos_fusion_us)
        {
            return;
        }
        let pos = r.pos_ned_m.filter(finite);
        let vel = r.vel_ned_mps.filter(finite);
        if self.state.is_none() {
            // Start from a position; a velocity alone has nothing to integrate from.
            let Some(p) = pos else {
                return;
            };
            // The first report is the first fusion of what it carries.
            self.state = Some((p, vel.unwrap_or_default(), Vector3::zeros()));
            self.pos_old = Some(p);
            self.vel_old = vel;
            self.last_pos_fusion_us = r.time_us;
            self.last_vel_fusion_us = if vel.is_some() { r.time_us } else { 0 };
            self.last_report_us = Some(r.time_us);
            return;
        }
        self.last_report_us = Some(r.time_us);
        let g = Gains::from_responsiveness(responsiveness);
        let t = r.time_us;
        let Some((p, v, a)) = self.state.as_mut() else {
            return;
        };
        if let Some(m) = pos
            && can_fuse(
                t,
                self.last_pos_fusion_us,
                MIN_POS_FUSION_US,
                &m,
                self.pos_old,
            )
        {
            let dt = (t.saturating_sub(self.last_pos_fusion_us) as f64 * 1e-6).clamp(1e-3, 20.0);
            self.last_pos_fusion_us = t;
            let e = m - *p;
            *p += e * g.g_p;
            *v += e * (g.h_p / dt);
            *a += e * (2.0 * g.k_p / (dt * dt));
            self.pos_old = Some(m);
        }
        if let Some(m) = vel
            && can_fuse(
                t,
                self.last_vel_fusion_us,
                MIN_VEL_FUSION_US,
                &m,
                self.vel_old,
            )
        {
            let dt = (t.saturating_sub(self.last_vel_fusion_us) as f64 * 1e-6).clamp(1e-3, 20.0);
            self.last_vel_fusion_us = t;
            let e = m - *v;
            *v += e * g.g_v;
            *a += e * (g.h_v / dt);
            self.vel_old = Some(m);
        }
        let n = a.norm();
        if n > ACC_SATURATION_MPS2 {
            *a *= ACC_SATURATION_MPS2 / n;
        }
    }

    /// No report for [`STALE_TIMEOUT_US`] (or none at all).
    pub fn stale(&self, now_us: u64) -> bool {
        self.last_report_us
            .is_none_or(|t| now_us.saturating_sub(t) >= STALE_TIMEOUT_US)
    }

    /// The estimate, once a position has been received.
    pub fn estimate(&self, now_us: u64) -> Option<TargetEstimate> {
        self.state.map(|(p, v, a)| TargetEstimate {
            pos_ned_m: p,
            vel_ned_mps: v,
            acc_ned_mps2: a,
            stale: self.stale(now_us),
        })
    }
}

/// A second-order reference model with rate feed-forward: `x'' = w^2 (x_s - x) + 2 z w (v_s - x')`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TargetFilter {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
}

impl TargetFilter {
    fn update(&mut self, dt: f64, pos_s: Vector3<f64>, vel_s: Vector3<f64>) {
        let w = FILTER_OMEGA_RADPS;
        let acc = (pos_s - self.pos) * (w * w) + (vel_s - self.vel) * (2.0 * FILTER_DAMPING * w);
        // Semi-implicit Euler (stable at any tick length well below 1 / w).
        self.vel += acc * dt;
        self.pos += self.vel * dt;
    }
}

/// A jerk-limited 1-D trajectory for the orbit angle (rad, rad/s, rad/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AngleTrajectory {
    /// Angle (rad, unwrapped).
    pub angle: f64,
    /// Rate (rad/s).
    pub rate: f64,
    /// Acceleration (rad/s^2).
    pub acc: f64,
    /// The desired rate at the last step (its change is the acceleration's feed-forward).
    v_des: f64,
}

impl AngleTrajectory {
    /// Move towards `goal` (unwrapped, rad) for `dt` s with at most rate `v`, acceleration `a`
    /// and jerk `j`, braking so as to stop at it.
    pub fn step(&mut self, goal: f64, v: f64, a: f64, j: f64, dt: f64) {
        if !(goal.is_finite() && dt.is_finite() && dt > 0.0) {
            return;
        }
        let (v, a, j) = (v.max(0.0), a.max(1e-6), j.max(1e-6));
        let rem = goal - self.angle;
        let v_des = rem.signum() * v.min(max_speed_from_distance(rem.abs(), 0.8 * a, 0.8 * j, 0.0));
        // The desired rate's change fed forward (a step in it is left to the feedback), plus the
        // time-optimal jerk-limited law on the rate error (the reference generator's loop).
        let change = (v_des - self.v_des) / dt;
        self.v_des = v_des;
        let a_ff = if change.abs() <= 2.0 * a { change } else { 0.0 };
        let e = v_des - self.rate;
        let mag = (2.0 * 0.4 * j * e.abs()).sqrt().min(12.0 * e.abs());
        let a_des = (a_ff + e.signum() * mag).clamp(-a, a);
        let da = (a_des - self.acc).clamp(-j * dt, j * dt);
        self.angle += self.rate * dt;
        self.rate += self.acc * dt;
        self.acc += da;
        if rem.abs() < 1e-5 && self.rate.abs() < 1e-4 && self.acc.abs() < 1e-3 {
            *self = AngleTrajectory {
                angle: goal,
                ..AngleTrajectory::default()
            };
        }
    }
}

/// `x` unwrapped to within pi of `reference`.
pub fn unwrap_near(reference: f64, x: f64) -> f64 {
    reference + wrap_pi(x - reference)
}

/// The FLW_TGT_* parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowConfig {
    /// FLW_TGT_HT (m).
    pub height_m: f64,
    /// FLW_TGT_DST (m).
    pub distance_m: f64,
    /// FLW_TGT_FA (deg).
    pub angle_deg: f64,
    /// FLW_TGT_RS.
    pub responsiveness: f64,
    /// FLW_TGT_ALT_M: 0 above home, 1 above the terrain, 2 above the target.
    pub alt_mode: i32,
    /// FLW_TGT_MAX_VEL (m/s).
    pub max_vel_mps: f64,
}

impl Default for FollowConfig {
    /// PX4's defaults.
    fn default() -> Self {
        FollowConfig {
            height_m: 8.0,
            distance_m: 8.0,
            angle_deg: 180.0,
            responsiveness: 0.1,
            alt_mode: 0,
            max_vel_mps: 5.0,
        }
    }
}

/// The sticks as follow-me reads them, shaped (deadzone and expo), each -1..1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FollowSticks {
    /// Pitch, forward positive: farther.
    pub pitch: f64,
    /// Roll, right positive: the follow angle grows (clockwise).
    pub roll: f64,
    /// Throttle, zero-centred, up positive: higher.
    pub throttle: f64,
}

/// The vehicle, as follow-me needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowInput {
    /// Now (µs).
    pub now_us: u64,
    /// This tick (s).
    pub dt_s: f64,
    /// Vehicle position (m, NED about home).
    pub pos_ned_m: Vector3<f64>,
    /// Height above the ground (m).
    pub height_above_ground_m: f64,
    /// The sticks, if manual control is present.
    pub sticks: Option<FollowSticks>,
}

/// What to fly this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FollowSetpoint {
    /// No target estimate: stop and hold where the vehicle is.
    Hold,
    /// Too far from the follow height: hold horizontally, go to this height first.
    Vertical {
        /// Down position to reach (m, NED).
        z_ned_m: f64,
    },
    /// Fly to `pos_ned_m` moving with `vel_ned_mps`.
    Track {
        /// Follow position (m, NED).
        pos_ned_m: Vector3<f64>,
        /// Its velocity (feed-forward, m/s, NED).
        vel_ned_mps: Vector3<f64>,
    },
    /// Too close to the ground: climb at [`EMERGENCY_ASCENT_MPS`], no horizontal motion.
    EmergencyAscent,
}

/// One tick's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowOutput {
    /// What to fly.
    pub setpoint: FollowSetpoint,
    /// Heading towards the target (rad, NED), when far enough from it.
    pub yaw_ned_rad: Option<f64>,
}

/// The follow-me state of one flight in AUTO.FOLLOW_TARGET. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowMe {
    estimator: TargetEstimator,
    filter: Option<TargetFilter>,
    /// The configuration last seen (a change replaces the stick-adjusted values).
    config: FollowConfig,
    distance_m: f64,
    height_m: f64,
    angle_rad: f64,
    course_rad: f64,
    orbit: AngleTrajectory,
    /// The last setpoint's down position (the height adjustment's window).
    last_z_sp_ned_m: Option<f64>,
}

impl FollowMe {
    /// Entering the mode: no target, settings from `config`, course and orbit angle north.
    pub fn new(config: &FollowConfig) -> Self {
        FollowMe {
            estimator: TargetEstimator::new(),
            filter: None,
            config: *config,
            distance_m: config.distance_m,
            height_m: config.height_m,
            angle_rad: wrap_pi(config.angle_deg.to_radians()),
            course_rad: 0.0,
            orbit: AngleTrajectory::default(),
            last_z_sp_ned_m: None,
        }
    }

    /// A FOLLOW_TARGET report.
    pub fn report(&mut self, r: &TargetReport) {
        self.estimator.update(r, self.config.responsiveness);
    }

    /// The estimator's output now.
    pub fn estimate(&self, now_us: u64) -> Option<TargetEstimate> {
        self.estimator.estimate(now_us)
    }

    /// The follow distance (m), height (m) and angle (rad) in force (the sticks adjust them).
    pub fn settings(&self) -> (f64, f64, f64) {
        (self.distance_m, self.height_m, self.angle_rad)
    }

    /// The orbit angle setpoint (rad, NED, unwrapped) and its rate.
    pub fn orbit(&self) -> AngleTrajectory {
        self.orbit
    }

    /// The smoothed target position (m, NED), once there is a target.
    pub fn target_filtered(&self) -> Option<Vector3<f64>> {
        self.filter.map(|f| f.pos)
    }

    fn apply_config(&mut self, c: &FollowConfig) {
        let old = self.config;
        if c.distance_m != old.distance_m {
            self.distance_m = c.distance_m;
        }
        if c.height_m != old.height_m {
            self.height_m = c.height_m;
        }
        if c.angle_deg != old.angle_deg {
            self.angle_rad = wrap_pi(c.angle_deg.to_radians());
        }
        self.config = *c;
    }

    /// One tick.
    pub fn step(&mut self, input: &FollowInput, config: &FollowConfig) -> FollowOutput {
        self.apply_config(config);
        let now = input.now_us;
        let dt = if input.dt_s.is_finite() {
            input.dt_s.max(0.0)
        } else {
            0.0
        };
        self.estimator.predict(now);
        let Some(est) = self.estimator.estimate(now) else {
            self.filter = None;
            self.last_z_sp_ned_m = None;
            return FollowOutput {
                setpoint: FollowSetpoint::Hold,
                yaw_ned_rad: None,
            };
        };
        let f = self.filter.get_or_insert(TargetFilter {
            pos: est.pos_ned_m,
            vel: est.vel_ned_mps,
        });
        f.update(dt, est.pos_ned_m, est.vel_ned_mps);
        let (t_pos, t_vel) = (f.pos, f.vel);
        let drone = input.pos_ned_m;
        let to_target = Vector2::new(t_pos.x - drone.x, t_pos.y - drone.y);
        let heading = to_target.y.atan2(to_target.x);
        let measured_orbit = wrap_pi(heading + std::f64::consts::PI);

        // Stick adjustments, each only while the vehicle keeps up with its setting.
        let (mut dist_rate, mut height_rate, mut angle_rate) = (0.0, 0.0, 0.0);
        if let Some(s) = input.sticks {
            let z_err = self.last_z_sp_ned_m.map_or(0.0, |z| (z - drone.z).abs());
            if z_err < HEIGHT_ADJUST_MPS * ADJUST_WINDOW_S {
                height_rate = HEIGHT_ADJUST_MPS * s.throttle.clamp(-1.0, 1.0);
                self.height_m =
                    (self.height_m + height_rate * dt).clamp(MIN_SAFETY_ALT_M, HEIGHT_MAX_M);
            }
            if (to_target.norm() - self.distance_m).abs() < DISTANCE_ADJUST_MPS * ADJUST_WINDOW_S {
                dist_rate = DISTANCE_ADJUST_MPS * s.pitch.clamp(-1.0, 1.0);
                self.distance_m =
                    (self.distance_m + dist_rate * dt).clamp(MIN_YAW_DISTANCE_M, DISTANCE_MAX_M);
            }
            if wrap_pi(measured_orbit - self.orbit.angle).abs()
                < ANGLE_ADJUST_RADPS * ADJUST_WINDOW_S
            {
                let max = ANGLE_ADJUST_RADPS.min(config.max_vel_mps / self.distance_m);
                angle_rate = max * s.roll.clamp(-1.0, 1.0);
                self.angle_rad = wrap_pi(self.angle_rad + angle_rate * dt);
            }
        }
        let _ = angle_rate;

        // Course: only from a target that clearly moves.
        let speed_f = t_vel.xy().norm();
        let speed_e = est.vel_ned_mps.xy().norm();
        if speed_f >= COURSE_SPEED_DEADZONE_MPS && speed_e >= COURSE_SPEED_DEADZONE_MPS {
            self.course_rad = t_vel.y.atan2(t_vel.x);
        }

        // Orbit angle towards course + follow angle, the short way, tangential speed limited.
        let d = self.distance_m.max(MIN_YAW_DISTANCE_M);
        let goal = unwrap_near(self.orbit.angle, self.course_rad + self.angle_rad);
        self.orbit.step(
            goal,
            config.max_vel_mps.max(0.0) / d,
            ORBIT_MAX_ACC_MPS2 / d,
            ORBIT_MAX_JERK_MPS3 / d,
            dt,
        );
        if self.orbit.angle.abs() > 4.0 * std::f64::consts::PI {
            // Keep the unwrapped angle bounded (whole turns only).
            self.orbit.angle = wrap_pi(self.orbit.angle);
        }
        let th = self.orbit.angle;
        let radial = Vector2::new(th.cos(), th.sin());
        let tangential = Vector2::new(-th.sin(), th.cos());
        let xy = t_pos.xy() + radial * self.distance_m;
        let z = match config.alt_mode {
            2 => t_pos.z - self.height_m,
            // 0 above home; 1 above the terrain, which is the ground at home height here.
            _ => -self.height_m,
        };
        self.last_z_sp_ned_m = Some(z);
        let v_xy =
            t_vel.xy() + tangential * (self.orbit.rate * self.distance_m) + radial * dist_rate;
        let v_z = -height_rate + if config.alt_mode == 2 { t_vel.z } else { 0.0 };

        let yaw = (to_target.norm() > MIN_YAW_DISTANCE_M).then_some(heading);
        let setpoint = if input.height_above_ground_m < MIN_SAFETY_ALT_M {
            FollowSetpoint::EmergencyAscent
        } else if (z - drone.z).abs() < ALT_ACCEPTANCE_M {
            FollowSetpoint::Track {
                pos_ned_m: Vector3::new(xy.x, xy.y, z),
                vel_ned_mps: Vector3::new(v_xy.x, v_xy.y, v_z),
            }
        } else {
            FollowSetpoint::Vertical { z_ned_m: z }
        };
        FollowOutput {
            setpoint,
            yaw_ned_rad: yaw,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.001;
    const TICK_US: u64 = 1000;

    fn report(t_us: u64, p: Option<[f64; 3]>, v: Option<[f64; 3]>) -> TargetReport {
        TargetReport {
            time_us: t_us,
            pos_ned_m: p.map(Vector3::from),
            vel_ned_mps: v.map(Vector3::from),
        }
    }

    /// A target moving north at `speed` from the origin, reported at 1 Hz (position, and
    /// velocity if `with_vel`), estimated every millisecond for `seconds`.
    fn run_estimator(speed: f64, with_vel: bool, seconds: u64) -> TargetEstimator {
        let mut e = TargetEstimator::new();
        for ms in 0..seconds * 1000 {
            let t = 1_000_000 + ms * TICK_US;
            e.predict(t);
            if ms.is_multiple_of(1000) {
                let x = speed * ms as f64 * 1e-3;
                e.update(
                    &report(
                        t,
                        Some([x, 0.0, -2.0]),
                        with_vel.then_some([speed, 0.0, 0.0]),
                    ),
                    0.1,
                );
            }
        }
        e
    }

    #[test]
    fn gains_follow_the_responsiveness_as_px4_computes_them() {
        let g = Gains::from_responsiveness(0.1);
        let b = 0.1f64.cbrt();
        assert!((g.g_p - 0.9).abs() < 1e-12);
        assert!((g.h_p - 1.5 * (1.0 - b).powi(2) * (1.0 + b)).abs() < 1e-12);
        assert!((g.k_p - 0.5 * (1.0 - b).powi(3)).abs() < 1e-12);
        assert!((g.g_v - (1.0 - (0.9 * b).powi(2))).abs() < 1e-12);
        // Below 0.1 it is clamped; 1 never updates.
        assert_eq!(Gains::from_responsiveness(0.0), g);
        assert!(Gains::from_responsiveness(1.0).g_p.abs() < 1e-12);
    }

    #[test]
    fn position_reports_alone_give_the_targets_velocity_and_predict_between_them() {
        let e = run_estimator(2.0, false, 20);
        let now = 1_000_000 + 20_000 * TICK_US - TICK_US;
        let est = e.estimate(now).expect("a target");
        assert!(!est.stale);
        assert!(
            (est.vel_ned_mps.x - 2.0).abs() < 0.1,
            "{:?}",
            est.vel_ned_mps
        );
        // 0.999 s after the last report the prediction is about 2 m on from it (39.998 m true).
        assert!(
            (est.pos_ned_m.x - 39.998).abs() < 0.5,
            "{:?}",
            est.pos_ned_m
        );
        assert!((est.pos_ned_m.z + 2.0).abs() < 1e-6);
        let with_vel = run_estimator(2.0, true, 20)
            .estimate(now)
            .expect("a target");
        assert!((with_vel.vel_ned_mps.x - 2.0).abs() < 0.05);
    }

    #[test]
    fn velocity_only_reports_never_start_the_estimator() {
        let mut e = TargetEstimator::new();
        for s in 0..15u64 {
            let t = 1_000_000 + s * 1_000_000;
            e.predict(t);
            e.update(&report(t, None, Some([2.0, 1.0, 0.5])), 0.1);
        }
        assert!(e.estimate(16_000_000).is_none());
    }

    #[test]
    fn a_lost_target_stops_where_it_was_last_estimated() {
        let mut e = run_estimator(2.0, true, 10);
        let last = 1_000_000 + 9_000 * TICK_US;
        for ms in 0..4000u64 {
            e.predict(last + 1000 * TICK_US + ms * TICK_US);
        }
        let now = last + 5_000 * TICK_US;
        let est = e.estimate(now).expect("kept");
        assert!(est.stale);
        assert_eq!(est.vel_ned_mps, Vector3::zeros());
        let p = est.pos_ned_m.x;
        e.predict(now + 1_000_000);
        assert_eq!(e.estimate(now + 1_000_000).map(|x| x.pos_ned_m.x), Some(p));
        // Predicted on for the 3 s before it went stale: about 18 m + 6 m.
        assert!((p - 24.0).abs() < 1.0, "{p}");
    }

    #[test]
    fn fusion_is_throttled_and_repeats_and_old_reports_are_dropped() {
        let mut e = TargetEstimator::new();
        e.update(&report(1_000_000, Some([0.0, 0.0, 0.0]), None), 0.1);
        // 100 ms later a new position: too soon to fuse.
        e.predict(1_100_000);
        e.update(&report(1_100_000, Some([5.0, 0.0, 0.0]), None), 0.1);
        assert_eq!(e.estimate(1_100_000).map(|x| x.pos_ned_m.x), Some(0.0));
        // 600 ms after the first: fused.
        e.predict(1_600_000);
        e.update(&report(1_600_000, Some([5.0, 0.0, 0.0]), None), 0.1);
        let x = e.estimate(1_600_000).map(|x| x.pos_ned_m.x).unwrap_or(0.0);
        assert!((x - 4.5).abs() < 1e-9, "{x}");
        // A report older than that fusion is dropped.
        let before = e;
        e.update(&report(1_500_000, Some([50.0, 0.0, 0.0]), None), 0.1);
        assert_eq!(e, before);
    }

    fn input(t_us: u64, pos: Vector3<f64>, sticks: Option<FollowSticks>) -> FollowInput {
        FollowInput {
            now_us: t_us,
            dt_s: DT,
            pos_ned_m: pos,
            height_above_ground_m: -pos.z,
            sticks,
        }
    }

    fn config(angle_deg: f64, distance_m: f64, max_vel: f64) -> FollowConfig {
        FollowConfig {
            height_m: 10.0,
            distance_m,
            angle_deg,
            max_vel_mps: max_vel,
            ..FollowConfig::default()
        }
    }

    /// Follow a target moving north at `speed` with the vehicle placed exactly on the setpoint
    /// each tick (a perfect tracker), for `seconds`; returns the follow state, the target's true
    /// position and the last output.
    fn fly(
        fm: &mut FollowMe,
        cfg: &FollowConfig,
        speed: f64,
        seconds: u64,
        start_us: u64,
        pos: &mut Vector3<f64>,
    ) -> (Vector3<f64>, FollowOutput) {
        let mut out = None;
        let mut target = Vector3::zeros();
        for ms in 0..seconds * 1000 {
            let t = start_us + ms * TICK_US;
            target = Vector3::new(speed * (t - 1_000_000) as f64 * 1e-6, 0.0, 0.0);
            if ms.is_multiple_of(1000) {
                fm.report(&TargetReport {
                    time_us: t,
                    pos_ned_m: Some(target),
                    vel_ned_mps: Some(Vector3::new(speed, 0.0, 0.0)),
                });
            }
            let o = fm.step(&input(t, *pos, None), cfg);
            if let FollowSetpoint::Track { pos_ned_m, .. } = o.setpoint {
                *pos = pos_ned_m;
            }
            out = Some(o);
        }
        (
            target,
            out.unwrap_or(FollowOutput {
                setpoint: FollowSetpoint::Hold,
                yaw_ned_rad: None,
            }),
        )
    }

    #[test]
    fn the_setpoint_sits_at_the_follow_angle_about_the_targets_course_and_faces_it() {
        for (angle, north, east) in [
            (180.0, -8.0, 0.0),
            (0.0, 8.0, 0.0),
            (90.0, 0.0, 8.0),
            (-45.0, 5.657, -5.657),
        ] {
            let cfg = config(angle, 8.0, 5.0);
            let mut fm = FollowMe::new(&cfg);
            let mut pos = Vector3::new(0.0, 0.0, -10.0);
            let (target, out) = fly(&mut fm, &cfg, 2.0, 40, 1_000_000, &mut pos);
            let FollowSetpoint::Track {
                pos_ned_m,
                vel_ned_mps,
            } = out.setpoint
            else {
                panic!("{out:?}");
            };
            let off = pos_ned_m - target;
            assert!(
                (off.x - north).abs() < 0.3 && (off.y - east).abs() < 0.3,
                "{angle}: {off:?}"
            );
            assert!((pos_ned_m.z + 10.0).abs() < 1e-9);
            assert!(
                (vel_ned_mps.x - 2.0).abs() < 0.05 && vel_ned_mps.y.abs() < 0.05,
                "{vel_ned_mps:?}"
            );
            let yaw = out.yaw_ned_rad.expect("far enough to face the target");
            let want = (-off.y).atan2(-off.x);
            assert!(
                wrap_pi(yaw - want).abs() < 0.05,
                "{angle}: yaw {yaw} want {want}"
            );
        }
    }

    #[test]
    fn a_new_follow_angle_is_flown_round_the_target_at_the_orbital_speed_limit() {
        let mut cfg = config(0.0, 8.0, 3.0);
        let mut fm = FollowMe::new(&cfg);
        let mut pos = Vector3::new(0.0, 0.0, -10.0);
        // A stationary target at the origin.
        let mut max_rate: f64 = 0.0;
        let mut t = 1_000_000;
        for ms in 0..60_000u64 {
            t = 1_000_000 + ms * TICK_US;
            if ms == 10_000 {
                cfg.angle_deg = 180.0;
            }
            if ms.is_multiple_of(1000) {
                fm.report(&report(t, Some([0.0, 0.0, 0.0]), Some([0.0, 0.0, 0.0])));
            }
            let o = fm.step(&input(t, pos, None), &cfg);
            if let FollowSetpoint::Track { pos_ned_m, .. } = o.setpoint {
                // Always on the circle: round the target, never across it.
                assert!((pos_ned_m.xy().norm() - 8.0).abs() < 1e-6);
                pos = pos_ned_m;
            }
            max_rate = max_rate.max(fm.orbit().rate.abs());
        }
        assert!(
            max_rate * 8.0 <= 3.0 + 1e-6 && max_rate * 8.0 > 2.9,
            "{}",
            max_rate * 8.0
        );
        assert!(
            (pos.x + 8.0).abs() < 1e-3 && pos.y.abs() < 1e-3,
            "{pos:?} at {t}"
        );
    }

    #[test]
    fn sticks_adjust_height_distance_and_angle_only_while_the_vehicle_keeps_up() {
        let cfg = config(0.0, 10.0, 8.0);
        let mut fm = FollowMe::new(&cfg);
        let mut pos = Vector3::new(10.0, 0.0, -10.0);
        let sticks = FollowSticks {
            pitch: 1.0,
            roll: 1.0,
            throttle: 1.0,
        };
        let step = |fm: &mut FollowMe, t: u64, pos: Vector3<f64>, s| {
            if (t / 1000).is_multiple_of(1000) {
                fm.report(&report(t, Some([0.0, 0.0, 0.0]), None));
            }
            fm.step(&input(t, pos, Some(s)), &cfg)
        };
        // A vehicle that stays on its setpoint: each setting moves at its full rate.
        for ms in 0..2000u64 {
            let o = step(&mut fm, 1_000_000 + ms * TICK_US, pos, sticks);
            if let FollowSetpoint::Track { pos_ned_m, .. } = o.setpoint {
                pos = pos_ned_m;
            }
        }
        let (d, h, a) = fm.settings();
        assert!((d - 14.0).abs() < 0.01, "distance {d}");
        assert!((h - 13.0).abs() < 0.01, "height {h}");
        // The angle rate is limited to FLW_TGT_MAX_VEL / distance (8 / 10..14 < 1.5 rad/s).
        assert!(a > 1.0 && a < 1.6, "angle {a}");
        // A vehicle that stays behind: the settings stop where it is.
        let stuck = pos + Vector3::new(0.0, 0.0, 2.0);
        let before = fm.settings();
        for ms in 2000..3000u64 {
            step(
                &mut fm,
                1_000_000 + ms * TICK_US,
                stuck,
                FollowSticks {
                    pitch: 0.0,
                    roll: 0.0,
                    throttle: 1.0,
                },
            );
        }
        assert_eq!(fm.settings().1, before.1, "height held while 2 m off");
        // A parameter change replaces the adjusted value.
        let changed = FollowConfig {
            height_m: 20.0,
            ..cfg
        };
        fm.step(&input(4_000_000, pos, None), &changed);
        assert_eq!(fm.settings().1, 20.0);
    }

    #[test]
    fn without_a_target_it_holds_and_far_below_the_height_it_climbs_first() {
        let cfg = config(180.0, 8.0, 5.0);
        let mut fm = FollowMe::new(&cfg);
        let o = fm.step(&input(1_000_000, Vector3::new(0.0, 0.0, -10.0), None), &cfg);
        assert_eq!(o.setpoint, FollowSetpoint::Hold);
        fm.report(&report(1_000_000, None, Some([2.0, 1.0, 0.5])));
        let o = fm.step(&input(1_001_000, Vector3::new(0.0, 0.0, -10.0), None), &cfg);
        assert_eq!(
            o.setpoint,
            FollowSetpoint::Hold,
            "velocity alone is no target"
        );
        fm.report(&report(1_002_000, Some([0.0, 0.0, 0.0]), None));
        let o = fm.step(&input(1_003_000, Vector3::new(0.0, 0.0, -4.0), None), &cfg);
        assert_eq!(o.setpoint, FollowSetpoint::Vertical { z_ned_m: -10.0 });
        let o = fm.step(&input(1_004_000, Vector3::new(0.0, 0.0, -0.5), None), &cfg);
        assert_eq!(o.setpoint, FollowSetpoint::EmergencyAscent);
        // 3D tracking: the height is over the target's.
        let cfg3 = FollowConfig { alt_mode: 2, ..cfg };
        let mut fm = FollowMe::new(&cfg3);
        fm.report(&report(1_000_000, Some([0.0, 0.0, -3.0]), None));
        let o = fm.step(
            &input(1_001_000, Vector3::new(-8.0, 0.0, -13.0), None),
            &cfg3,
        );
        match o.setpoint {
            FollowSetpoint::Track { pos_ned_m, .. } => assert!((pos_ned_m.z + 13.0).abs() < 1e-6),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_angle_trajectory_stops_at_its_goal_within_its_limits() {
        let mut tr = AngleTrajectory::default();
        let (v, a, j) = (0.5, 0.25, 0.5);
        let mut max_acc: f64 = 0.0;
        for _ in 0..40_000 {
            let before = tr.acc;
            tr.step(3.0, v, a, j, DT);
            assert!(tr.rate <= v + 1e-6 && tr.rate >= -1e-3, "{tr:?}");
            assert!((tr.acc - before).abs() <= j * DT + 1e-12);
            max_acc = max_acc.max(tr.acc.abs());
        }
        assert!(max_acc <= a + 1e-9);
        assert!(
            (tr.angle - 3.0).abs() < 1e-3 && tr.rate.abs() < 1e-3,
            "{tr:?}"
        );
        assert!((unwrap_near(6.0, -0.2) - (std::f64::consts::TAU - 0.2)).abs() < 1e-12);
    }
}
