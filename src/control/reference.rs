//! The reference generator: turns setpoint steps (takeoff, goto, offboard, mission legs, orbits,
//! a followed target) into a [`Reference`] that is continuous up to the 4th derivative and
//! respects velocity, acceleration and jerk limits.
//!
//! Owns only its own filter states; pure (time step passed in), paper frame (NWU, heading `psi`).
//!
//! # How
//!
//! A *carrot* `r` with its own velocity and acceleration states moves towards the target. Its
//! desired velocity points at the target with the speed limit of that direction (horizontal, up,
//! down), reduced near the target to the largest speed from which it can still brake to the
//! target's pass speed (0 for a stop) under the acceleration and jerk limits (PX4's
//! `computeMaxSpeedFromDistance`, with [`BRAKE_FRAC`] of the limits), and to `K_FINAL d` in the
//! last metres so that the arrival is an exponential of rate [`K_FINAL_PER_S`]. The carrot's
//! acceleration tracks the velocity error with the time-optimal jerk-limited law
//! `a = sqrt(2 j' |e|)` (linear, [`K_ACC_PER_S`] `e`, for small errors), clamped to the
//! acceleration limit, and moves towards it at most at the jerk limit: the carrot's velocity and
//! acceleration are continuous and its jerk is bounded. Two first-order lags
//! `x_k' = w (x_{k-1} - x_k)`, `x_0 = r`, then make jerk and snap continuous; every derivative of
//! the output `x_2` up to the 4th is a closed form of the lag states and the carrot's velocity and
//! acceleration. Because the lags' impulse response is positive with unit area, the output's
//! velocity, acceleration and jerk never exceed the carrot's, and with `w` = 6 rad/s the output
//! trails the carrot by only `2 / w` = 0.33 s (PX4's trajectory has no lag to speak of: a
//! takeoff climbs as soon as the motors are spooled).
//!
//! A pass-through target ([`ReferenceGenerator::set_path`]) is approached at its pass speed and
//! left for the next point once the carrot is inside its acceptance radius, so a mission flies
//! its waypoints at cruise speed and slows only as much as the corner needs. Heading works with
//! a rate-limited carrot and three lags (continuous up to its 2nd derivative, as Eq. 39/43 need).

use nalgebra::Vector3;

use super::Reference;

/// Share of the acceleration and jerk limits the braking curve plans with, so the carrot's
/// velocity loop can keep up with it.
pub const BRAKE_FRAC: f64 = 0.8;
/// Rate of the final exponential approach to a position target (1/s).
pub const K_FINAL_PER_S: f64 = 3.0;
/// The final exponential approach asks for at most this speed (m/s): below it the braking
/// curve's own tail (slope `j / 2a`) would make the arrival slow.
pub const FINAL_SPEED_CAP_MPS: f64 = 0.3;
/// Velocity error to acceleration for small errors (1/s); `4 K_FINAL` makes the final approach
/// critically damped (no overshoot).
pub const K_ACC_PER_S: f64 = 12.0;
/// Share of the jerk limit the velocity loop's square-root law plans with.
const JERK_LAW_FRAC: f64 = 0.4;
/// Bandwidth of the two output lags (rad/s).
pub const LAG_BANDWIDTH_RADPS: f64 = 6.0;
/// Bandwidth of the three heading lags (rad/s).
pub const YAW_LAG_BANDWIDTH_RADPS: f64 = 4.0;

/// Limits of the reference (paper frame; "up" is +z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceLimits {
    /// Horizontal speed (m/s).
    pub vel_xy_mps: f64,
    /// Climb speed (m/s).
    pub vel_up_mps: f64,
    /// Descent speed (m/s).
    pub vel_down_mps: f64,
    /// Horizontal acceleration (m/s^2).
    pub acc_xy_mps2: f64,
    /// Upward acceleration (m/s^2).
    pub acc_up_mps2: f64,
    /// Downward acceleration (m/s^2).
    pub acc_down_mps2: f64,
    /// Jerk (m/s^3).
    pub jerk_mps3: f64,
    /// Heading rate (rad/s).
    pub yaw_rate_radps: f64,
}

impl Default for ReferenceLimits {
    /// PX4-like defaults (MPC_XY_CRUISE 5, MPC_Z_VEL_MAX_UP 3, _DN 1.5, MPC_ACC_HOR 3, ...).
    fn default() -> Self {
        ReferenceLimits {
            vel_xy_mps: 5.0,
            vel_up_mps: 3.0,
            vel_down_mps: 1.5,
            acc_xy_mps2: 3.0,
            acc_up_mps2: 4.0,
            acc_down_mps2: 3.0,
            jerk_mps3: 4.0,
            yaw_rate_radps: 45f64.to_radians(),
        }
    }
}

impl ReferenceLimits {
    /// Every limit made finite and at least a small positive value, so no input can stall or
    /// blow up the generator.
    fn sanitised(self) -> Self {
        let f = |v: f64, lo: f64| if v.is_finite() { v.max(lo) } else { lo };
        ReferenceLimits {
            vel_xy_mps: f(self.vel_xy_mps, 0.05),
            vel_up_mps: f(self.vel_up_mps, 0.05),
            vel_down_mps: f(self.vel_down_mps, 0.05),
            acc_xy_mps2: f(self.acc_xy_mps2, 0.1),
            acc_up_mps2: f(self.acc_up_mps2, 0.1),
            acc_down_mps2: f(self.acc_down_mps2, 0.1),
            jerk_mps3: f(self.jerk_mps3, 0.1),
            yaw_rate_radps: f(self.yaw_rate_radps, 0.01),
        }
    }

    /// The output lags' bandwidth `w` (rad/s).
    pub fn bandwidth_radps(&self) -> f64 {
        LAG_BANDWIDTH_RADPS
    }
}

/// The largest speed (m/s) from which a vehicle can still slow to `v_end` within `dist_m` with
/// acceleration `a` and jerk `j`: braking from `v` with the acceleration ramping at the jerk
/// limit takes `(v^2 - v_end^2) / 2a + (v - v_end) a / 2j` (PX4's
/// `computeMaxSpeedFromDistance` plans the same way, with a larger jerk margin).
pub fn max_speed_from_distance(dist_m: f64, a: f64, j: f64, v_end: f64) -> f64 {
    let c = a * a / (2.0 * j);
    let v_end = v_end.max(0.0);
    -c + ((c + v_end).powi(2) + 2.0 * a * dist_m.max(0.0)).sqrt()
}

/// PX4's corner speed at a pass-through waypoint (`TrajectoryConstraints`): with the legs
/// meeting at `angle_rad` (pi: straight on, 0: turning back), the acceptance radius `accept_m`
/// and `a = MPC_XY_TRAJ_P * MPC_ACC_HOR`, `v = sqrt(a d tan(angle / 2))`, at most `v_max`.
pub fn corner_speed(angle_rad: f64, accept_m: f64, a: f64, v_max: f64) -> f64 {
    let half = (angle_rad.clamp(0.0, std::f64::consts::PI)) * 0.5;
    if half >= std::f64::consts::FRAC_PI_2 - 1e-6 {
        return v_max.max(0.0);
    }
    (a.max(0.0) * accept_m.max(0.0) * half.tan())
        .sqrt()
        .min(v_max)
        .max(0.0)
}

/// What the carrot heads for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A position (m, NWU).
    Position(Vector3<f64>),
    /// A velocity (m/s, NWU), clamped to the limits.
    Velocity(Vector3<f64>),
}

/// A pass-through target's continuation: where the carrot goes once it is within `accept_m` of
/// the target, and the speed it passes at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PassThrough {
    /// The next point (m, NWU).
    pub next_m: Vector3<f64>,
    /// The speed to pass the target at (m/s).
    pub speed_mps: f64,
    /// Inside this distance of the target the carrot heads for `next_m` (m).
    pub accept_m: f64,
}

/// The generator. See the module docs.
#[derive(Debug, Clone)]
pub struct ReferenceGenerator {
    limits: ReferenceLimits,
    w_radps: f64,
    target: Target,
    pass: Option<PassThrough>,
    /// The pass-through target the carrot left last (so that setting the same path again does
    /// not send it back).
    passed_m: Option<Vector3<f64>>,
    carrot_m: Vector3<f64>,
    carrot_vel_mps: Vector3<f64>,
    carrot_acc_mps2: Vector3<f64>,
    /// The carrot's desired velocity at the last step (its change is the acceleration's
    /// feed-forward).
    last_desired_mps: Vector3<f64>,
    lags: [Vector3<f64>; 2],
    yaw_target_rad: f64,
    yaw_rate_cmd_radps: Option<f64>,
    yaw_carrot_rad: f64,
    yaw_lags: [f64; 3],
    w_yaw_radps: f64,
}

fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
    (a - b).norm() < 1e-6
}

impl ReferenceGenerator {
    /// At rest at `pos_m` with heading `yaw_rad`.
    pub fn new(pos_m: Vector3<f64>, yaw_rad: f64, limits: ReferenceLimits) -> Self {
        let limits = limits.sanitised();
        ReferenceGenerator {
            limits,
            w_radps: limits.bandwidth_radps(),
            target: Target::Position(pos_m),
            pass: None,
            passed_m: None,
            carrot_m: pos_m,
            carrot_vel_mps: Vector3::zeros(),
            carrot_acc_mps2: Vector3::zeros(),
            last_desired_mps: Vector3::zeros(),
            lags: [pos_m; 2],
            yaw_target_rad: yaw_rad,
            yaw_rate_cmd_radps: None,
            yaw_carrot_rad: yaw_rad,
            yaw_lags: [yaw_rad; 3],
            w_yaw_radps: YAW_LAG_BANDWIDTH_RADPS,
        }
    }

    /// Restart at rest at `pos_m`, heading `yaw_rad` (e.g. when the controller engages).
    pub fn reset(&mut self, pos_m: Vector3<f64>, yaw_rad: f64) {
        let limits = self.limits;
        *self = ReferenceGenerator::new(pos_m, yaw_rad, limits);
    }

    /// Restart at `pos_m` moving with `vel_mps` (no acceleration), heading `yaw_rad`: the lags
    /// are set to where a steady motion puts them, so the output starts at `pos_m` with that
    /// velocity (a vehicle lifting off under the open-loop spool-up).
    pub fn reset_moving(&mut self, pos_m: Vector3<f64>, vel_mps: Vector3<f64>, yaw_rad: f64) {
        self.reset(pos_m, yaw_rad);
        let v = clamp_velocity(
            vel_mps.map(|c| if c.is_finite() { c } else { 0.0 }),
            &self.limits,
        );
        let lead = v / self.w_radps;
        self.lags = [pos_m + lead, pos_m];
        self.carrot_m = pos_m + lead * 2.0;
        self.carrot_vel_mps = v;
        self.last_desired_mps = v;
        self.target = Target::Position(self.braking_point());
    }

    /// New limits; they act at once.
    pub fn set_limits(&mut self, limits: ReferenceLimits) {
        self.limits = limits.sanitised();
    }

    /// The limits in force.
    pub fn limits(&self) -> ReferenceLimits {
        self.limits
    }

    /// Head for a position (m, NWU) and stop there. Non-finite components keep the current
    /// target component.
    pub fn set_position_target(&mut self, pos_m: Vector3<f64>) {
        let base = self.position_target().unwrap_or(self.carrot_m);
        let p = Vector3::new(
            if pos_m.x.is_finite() { pos_m.x } else { base.x },
            if pos_m.y.is_finite() { pos_m.y } else { base.y },
            if pos_m.z.is_finite() { pos_m.z } else { base.z },
        );
        self.target = Target::Position(p);
        self.pass = None;
        self.passed_m = None;
    }

    /// Head for `wp_m` and, with `pass`, fly through it towards `pass.next_m` (a mission leg).
    /// Setting the same path again changes nothing, also after the carrot has moved on to the
    /// next point; a new `wp_m` that is the point the carrot already heads for keeps its
    /// progress and takes the new continuation.
    pub fn set_path(&mut self, wp_m: Vector3<f64>, pass: Option<PassThrough>) {
        if !wp_m.iter().all(|c| c.is_finite()) {
            return;
        }
        let pass = pass.filter(|p| {
            p.next_m.iter().all(|c| c.is_finite())
                && p.speed_mps.is_finite()
                && p.accept_m.is_finite()
        });
        if self.passed_m.is_some_and(|p| close(p, wp_m)) {
            // Already through this one, heading for its next point.
            return;
        }
        match self.target {
            Target::Position(p) if close(p, wp_m) => self.pass = pass,
            _ => {
                self.target = Target::Position(wp_m);
                self.pass = pass;
                self.passed_m = None;
            }
        }
    }

    /// The carrot has left pass-through point `wp_m` for its next point.
    pub fn passed(&self, wp_m: Vector3<f64>) -> bool {
        self.passed_m.is_some_and(|p| close(p, wp_m))
    }

    /// Move with a velocity (m/s, NWU); non-finite components are taken as 0.
    pub fn set_velocity_target(&mut self, vel_mps: Vector3<f64>) {
        let v = vel_mps.map(|c| if c.is_finite() { c } else { 0.0 });
        self.target = Target::Velocity(v);
        self.pass = None;
        self.passed_m = None;
    }

    /// Stop as soon as the acceleration and jerk limits allow and hold there.
    pub fn brake(&mut self) {
        let p = self.braking_point();
        self.set_position_target(p);
    }

    /// About where the carrot would come to rest if it braked now.
    pub fn braking_point(&self) -> Vector3<f64> {
        let v = self.carrot_vel_mps;
        let speed = v.norm();
        if speed < 1e-9 {
            return self.carrot_m;
        }
        let u = v / speed;
        let a = directional(
            -u,
            self.limits.acc_xy_mps2,
            self.limits.acc_up_mps2,
            self.limits.acc_down_mps2,
        ) * BRAKE_FRAC;
        let j = self.limits.jerk_mps3 * BRAKE_FRAC;
        self.carrot_m + u * (speed * speed / (2.0 * a) + speed * a / (2.0 * j))
    }

    /// Turn to heading `yaw_rad` (paper `psi`; unwrapped to the nearest equivalent).
    pub fn set_yaw_target(&mut self, yaw_rad: f64) {
        if yaw_rad.is_finite() {
            let d = wrap_pi(yaw_rad - self.yaw_carrot_rad);
            self.yaw_target_rad = self.yaw_carrot_rad + d;
            self.yaw_rate_cmd_radps = None;
        }
    }

    /// Turn at a constant rate (rad/s, paper frame) until a heading target is set.
    pub fn set_yaw_rate(&mut self, rate_radps: f64) {
        if rate_radps.is_finite() {
            self.yaw_rate_cmd_radps =
                Some(rate_radps.clamp(-self.limits.yaw_rate_radps, self.limits.yaw_rate_radps));
        }
    }

    /// The current target.
    pub fn target(&self) -> Target {
        self.target
    }

    /// The position target, if the target is a position.
    pub fn position_target(&self) -> Option<Vector3<f64>> {
        match self.target {
            Target::Position(p) => Some(p),
            Target::Velocity(_) => None,
        }
    }

    /// The carrot's position (m) and velocity (m/s): the point the output trails by about
    /// `2 / w`, for a caller that closes its own loop round the generator with velocity targets
    /// (follow-me), so that its loop sees no lag from the output's smoothing.
    pub fn carrot(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.carrot_m, self.carrot_vel_mps)
    }

    /// The heading target (rad, paper frame, unwrapped).
    pub fn yaw_target(&self) -> f64 {
        self.yaw_target_rad
    }

    /// Within `tol_m` of its position target and slower than `tol_m` per second: arrived, for a
    /// mode's timers (a hold time, a land delay), while `settled`'s exponential tail may still run.
    pub fn arrived(&self, tol_m: f64) -> bool {
        let Target::Position(p) = self.target else {
            return false;
        };
        let r = self.current();
        self.pass.is_none() && (r.pos_m - p).norm() < tol_m && r.vel_mps.norm() < tol_m
    }

    /// True when the carrot and the output are at rest on a position target.
    pub fn settled(&self) -> bool {
        let Target::Position(p) = self.target else {
            return false;
        };
        let r = self.current();
        self.pass.is_none()
            && (self.carrot_m - p).norm() < 1e-6
            && self.carrot_vel_mps.norm() < 1e-6
            && self.carrot_acc_mps2.norm() < 1e-6
            && (r.pos_m - p).norm() < 0.02
            && r.vel_mps.norm() < 0.02
            && (self.yaw_carrot_rad - self.yaw_target_rad).abs() < 1e-6
            && self.yaw_rate_cmd_radps.is_none()
    }

    /// The reference now (without stepping).
    pub fn current(&self) -> Reference {
        let w = self.w_radps;
        let [x1, x2] = self.lags;
        let (x0, v0, a0) = (self.carrot_m, self.carrot_vel_mps, self.carrot_acc_mps2);
        let d1 = (x0 - x1) * w;
        let d2 = (x1 - x2) * w;
        let dd1 = (v0 - d1) * w;
        let dd2 = (d1 - d2) * w;
        let ddd1 = (a0 - dd1) * w;
        let ddd2 = (dd1 - dd2) * w;
        let [y1, y2, y3] = self.yaw_lags;
        let wy = self.w_yaw_radps;
        Reference {
            pos_m: x2,
            vel_mps: d2,
            acc_mps2: dd2,
            jerk_mps3: ddd2,
            snap_mps4: (ddd1 - ddd2) * w,
            yaw_rad: y3,
            yaw_rate_radps: (y2 - y3) * wy,
            yaw_acc_radps2: (y1 - y2 * 2.0 + y3) * (wy * wy),
        }
    }

    /// Advance by `dt_s` and return the reference at the end of the step.
    pub fn step(&mut self, dt_s: f64) -> Reference {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return self.current();
        }
        // Lags first, on the carrot as it was (explicit Euler throughout, so the closed-form
        // derivatives are exactly the forward differences of the output).
        let w = self.w_radps;
        let [x1, x2] = self.lags;
        self.lags = [
            x1 + (self.carrot_m - x1) * (w * dt_s),
            x2 + (x1 - x2) * (w * dt_s),
        ];
        self.step_carrot(dt_s);
        let wy = self.w_yaw_radps;
        let mut prev = self.yaw_carrot_rad;
        for lag in self.yaw_lags.iter_mut() {
            let next = *lag + (prev - *lag) * (wy * dt_s);
            prev = *lag;
            *lag = next;
        }
        self.step_yaw_carrot(dt_s);
        self.current()
    }

    fn step_carrot(&mut self, dt_s: f64) {
        let l = self.limits;
        if let (Target::Position(p), Some(pass)) = (self.target, self.pass)
            && (p - self.carrot_m).norm() <= pass.accept_m.max(0.0) + 1e-3
        {
            // Inside the acceptance radius: on to the next point.
            self.target = Target::Position(pass.next_m);
            self.pass = None;
            self.passed_m = Some(p);
        }
        let desired = match self.target {
            Target::Velocity(v) => clamp_velocity(v, &l),
            Target::Position(p) => {
                let e = p - self.carrot_m;
                let d = e.norm();
                if d < 1e-12 {
                    Vector3::zeros()
                } else {
                    let u = e / d;
                    let v_max = directional(u, l.vel_xy_mps, l.vel_up_mps, l.vel_down_mps);
                    // Braking towards the target accelerates away from it.
                    let a_max = directional(-u, l.acc_xy_mps2, l.acc_up_mps2, l.acc_down_mps2);
                    let (v_end, brake_d) = match self.pass {
                        Some(pass) => (
                            pass.speed_mps.clamp(0.0, v_max),
                            (d - pass.accept_m.max(0.0)).max(0.0),
                        ),
                        None => (0.0, d),
                    };
                    let v_brake = max_speed_from_distance(
                        brake_d,
                        BRAKE_FRAC * a_max,
                        BRAKE_FRAC * l.jerk_mps3,
                        v_end,
                    );
                    let v_final = if self.pass.is_some() {
                        0.0
                    } else {
                        (K_FINAL_PER_S * d).min(FINAL_SPEED_CAP_MPS)
                    };
                    u * v_max.min(v_brake.max(v_final))
                }
            }
        };
        // Velocity loop: the desired velocity's rate of change (a step in it, a new target,
        // is left to the feedback) plus the time-optimal jerk-limited law on the error, linear
        // near zero; within the acceleration limit.
        let change = (desired - self.last_desired_mps) / dt_s;
        self.last_desired_mps = desired;
        let a_lim = |v: Vector3<f64>| {
            let n = v.norm();
            if n < 1e-15 {
                f64::INFINITY
            } else {
                directional(v / n, l.acc_xy_mps2, l.acc_up_mps2, l.acc_down_mps2)
            }
        };
        let a_ff = if change.norm() <= 2.0 * a_lim(change) {
            change
        } else {
            Vector3::zeros()
        };
        let ev = desired - self.carrot_vel_mps;
        let n = ev.norm();
        let a_fb = if n < 1e-15 {
            Vector3::zeros()
        } else {
            let mag = (2.0 * JERK_LAW_FRAC * l.jerk_mps3 * n)
                .sqrt()
                .min(K_ACC_PER_S * n);
            ev * (mag / n)
        };
        let a_sum = a_ff + a_fb;
        let lim = a_lim(a_sum);
        let a_des = if a_sum.norm() > lim {
            a_sum * (lim / a_sum.norm())
        } else {
            a_sum
        };
        let da = a_des - self.carrot_acc_mps2;
        let m = da.norm();
        let j_step = l.jerk_mps3 * dt_s;
        let a_next = if m <= j_step {
            a_des
        } else {
            self.carrot_acc_mps2 + da * (j_step / m)
        };
        self.carrot_m += self.carrot_vel_mps * dt_s;
        self.carrot_vel_mps += self.carrot_acc_mps2 * dt_s;
        self.carrot_acc_mps2 = a_next;
        if let Target::Position(p) = self.target
            && self.pass.is_none()
        {
            // Arrive exactly (the residual is far below a millimetre, at rest).
            if (p - self.carrot_m).norm() < 1e-5
                && self.carrot_vel_mps.norm() < 1e-4
                && self.carrot_acc_mps2.norm() < 1e-3
            {
                self.carrot_m = p;
                self.carrot_vel_mps = Vector3::zeros();
                self.carrot_acc_mps2 = Vector3::zeros();
            }
        }
        let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
        if !(finite(&self.carrot_m)
            && finite(&self.carrot_vel_mps)
            && finite(&self.carrot_acc_mps2))
        {
            // Never propagate a non-finite value: restart at the output position.
            let p = self.lags[1];
            self.carrot_m = p;
            self.carrot_vel_mps = Vector3::zeros();
            self.carrot_acc_mps2 = Vector3::zeros();
            self.target = Target::Position(p);
            self.pass = None;
        }
    }

    fn step_yaw_carrot(&mut self, dt_s: f64) {
        let max = self.limits.yaw_rate_radps * dt_s;
        match self.yaw_rate_cmd_radps {
            Some(rate) => {
                self.yaw_carrot_rad += rate * dt_s;
                self.yaw_target_rad = self.yaw_carrot_rad;
            }
            None => {
                let e = self.yaw_target_rad - self.yaw_carrot_rad;
                self.yaw_carrot_rad += e.clamp(-max, max);
            }
        }
    }
}

/// A limit along direction `u` (unit): the largest speed whose horizontal and vertical parts stay
/// within `xy` and `up` / `down`.
fn directional(u: Vector3<f64>, xy: f64, up: f64, down: f64) -> f64 {
    let h = (u.x * u.x + u.y * u.y).sqrt();
    let vz = if u.z >= 0.0 { up } else { down };
    let by_h = if h > 1e-9 { xy / h } else { f64::INFINITY };
    let by_z = if u.z.abs() > 1e-9 {
        vz / u.z.abs()
    } else {
        f64::INFINITY
    };
    by_h.min(by_z)
}

fn clamp_velocity(v: Vector3<f64>, l: &ReferenceLimits) -> Vector3<f64> {
    let h = (v.x * v.x + v.y * v.y).sqrt();
    let s = if h > l.vel_xy_mps {
        l.vel_xy_mps / h
    } else {
        1.0
    };
    let z = v.z.clamp(-l.vel_down_mps, l.vel_up_mps);
    Vector3::new(v.x * s, v.y * s, z)
}

/// Wrap to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return 0.0;
    }
    let two_pi = std::f64::consts::TAU;
    let mut x = a.rem_euclid(two_pi);
    if x > std::f64::consts::PI {
        x -= two_pi;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.001;

    fn run(g: &mut ReferenceGenerator, seconds: f64) -> Vec<Reference> {
        (0..(seconds / DT) as usize).map(|_| g.step(DT)).collect()
    }

    #[test]
    fn a_10_m_climb_arrives_within_the_limits() {
        let lim = ReferenceLimits::default();
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, lim);
        g.set_position_target(Vector3::new(0.0, 0.0, 10.0));
        let refs = run(&mut g, 15.0);
        let last = refs.last().copied().unwrap_or_default();
        assert!((last.pos_m.z - 10.0).abs() < 1e-3, "{:?}", last.pos_m);
        assert!(g.settled());
        let w = lim.bandwidth_radps();
        for r in &refs {
            assert!(
                r.vel_mps.z <= lim.vel_up_mps + 1e-9 && r.vel_mps.z >= -1e-6,
                "{:?}",
                r.vel_mps
            );
            assert!(r.acc_mps2.z.abs() <= lim.acc_up_mps2 + 1e-6);
            assert!(
                r.jerk_mps3.norm() <= lim.jerk_mps3 * 1.05,
                "{}",
                r.jerk_mps3.norm()
            );
            assert!(r.pos_m.z <= 10.0 + 1e-6, "overshoot {}", r.pos_m.z);
            assert!(r.pos_m.x.abs() < 1e-12 && r.pos_m.y.abs() < 1e-12);
        }
        assert!(w > 1.0 && w < 8.0);
    }

    #[test]
    fn derivatives_are_consistent_and_continuous() {
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, ReferenceLimits::default());
        g.set_position_target(Vector3::new(20.0, -5.0, 3.0));
        let refs = run(&mut g, 4.0);
        // Retarget mid-flight: everything must stay continuous.
        g.set_position_target(Vector3::new(-10.0, 8.0, 6.0));
        let more = run(&mut g, 4.0);
        let all: Vec<_> = refs.into_iter().chain(more).collect();
        let mut max_snap_jump: f64 = 0.0;
        for pair in all.windows(2) {
            let (a, b) = (pair[0], pair[1]);
            // Forward differences equal the closed-form derivatives (exact for the Euler cascade).
            let v_fd = (b.pos_m - a.pos_m) / DT;
            assert!((v_fd - a.vel_mps).norm() < 1e-6, "{v_fd:?} {:?}", a.vel_mps);
            let a_fd = (b.vel_mps - a.vel_mps) / DT;
            assert!((a_fd - a.acc_mps2).norm() < 1e-5);
            let j_fd = (b.acc_mps2 - a.acc_mps2) / DT;
            assert!((j_fd - a.jerk_mps3).norm() < 1e-4);
            let s_fd = (b.jerk_mps3 - a.jerk_mps3) / DT;
            assert!((s_fd - a.snap_mps4).norm() < 1e-3);
            max_snap_jump = max_snap_jump.max((b.snap_mps4 - a.snap_mps4).norm());
        }
        // Snap moves by at most w^2 j dt (the carrot's jerk steps through the two lags) plus
        // the smooth part per millisecond: continuous (the bound shrinks with dt).
        let bound = LAG_BANDWIDTH_RADPS.powi(2) * ReferenceLimits::default().jerk_mps3 * DT;
        assert!(
            max_snap_jump < 1.1 * bound,
            "snap jump {max_snap_jump} > {bound}"
        );
    }

    #[test]
    fn horizontal_speed_respects_the_limit_and_velocity_targets_hold_speed() {
        let lim = ReferenceLimits {
            vel_xy_mps: 4.0,
            ..ReferenceLimits::default()
        };
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, lim);
        g.set_position_target(Vector3::new(100.0, 100.0, 0.0));
        let refs = run(&mut g, 20.0);
        let vmax = refs
            .iter()
            .map(|r| r.vel_mps.xy().norm())
            .fold(0.0, f64::max);
        assert!(vmax <= 4.0 + 1e-9 && vmax > 3.99, "{vmax}");
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, lim);
        g.set_velocity_target(Vector3::new(10.0, 0.0, -9.0));
        let refs = run(&mut g, 10.0);
        let last = refs.last().copied().unwrap_or_default();
        assert!(
            (last.vel_mps.x - 4.0).abs() < 1e-3 && (last.vel_mps.z + lim.vel_down_mps).abs() < 1e-3,
            "{:?}",
            last.vel_mps
        );
    }

    #[test]
    fn yaw_turns_the_short_way_with_continuous_rate() {
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 3.0, ReferenceLimits::default());
        g.set_yaw_target(-3.0); // 0.28 rad the short way, across +-pi
        let refs = run(&mut g, 10.0);
        let last = refs.last().copied().unwrap_or_default();
        assert!(
            (wrap_pi(last.yaw_rad - (-3.0))).abs() < 1e-3,
            "{}",
            last.yaw_rad
        );
        assert!(last.yaw_rad > 3.0, "went the long way: {}", last.yaw_rad);
        for pair in refs.windows(2) {
            assert!((pair[1].yaw_rate_radps - pair[0].yaw_rate_radps).abs() < 1e-3);
        }
    }

    #[test]
    fn braking_stops_near_the_braking_point_and_nan_is_ignored() {
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, ReferenceLimits::default());
        g.set_position_target(Vector3::new(50.0, 0.0, 0.0));
        run(&mut g, 5.0);
        g.brake();
        let stop = g.position_target().unwrap_or_default();
        run(&mut g, 15.0);
        assert!((g.current().pos_m - stop).norm() < 1e-3);
        g.set_position_target(Vector3::new(f64::NAN, 3.0, f64::INFINITY));
        let t = g.position_target().unwrap_or_default();
        assert_eq!(t, Vector3::new(stop.x, 3.0, stop.z));
        assert_eq!(g.step(f64::NAN), g.current());
    }

    #[test]
    fn a_straight_pass_through_keeps_cruise_speed_and_a_corner_slows_to_its_corner_speed() {
        let lim = ReferenceLimits::default();
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, lim);
        let wp1 = Vector3::new(20.0, 0.0, 0.0);
        let wp2 = Vector3::new(40.0, 0.0, 0.0);
        let pass = |next_m, speed_mps| {
            Some(PassThrough {
                next_m,
                speed_mps,
                accept_m: 3.0,
            })
        };
        g.set_path(wp1, pass(wp2, 5.0));
        let mut min_after_cruise = f64::INFINITY;
        let mut cruising = false;
        for _ in 0..14000 {
            // The mission sets its leg every tick: that must not send the carrot back.
            g.set_path(wp1, pass(wp2, 5.0));
            let r = g.step(DT);
            cruising |= r.vel_mps.x > 4.99;
            if cruising && r.pos_m.x < 30.0 {
                min_after_cruise = min_after_cruise.min(r.vel_mps.x);
            }
        }
        assert!(g.passed(wp1));
        assert!(min_after_cruise > 4.99, "slowed to {min_after_cruise}");
        assert!(
            (g.current().pos_m - wp2).norm() < 1e-2,
            "{:?}",
            g.current().pos_m
        );
        // A right angle at 3 m acceptance: PX4's corner speed sqrt(0.5 * 3 * 3 * tan 45) = 2.1.
        let v_corner = corner_speed(std::f64::consts::FRAC_PI_2, 3.0, 0.5 * 3.0, 5.0);
        assert!((v_corner - 4.5f64.sqrt()).abs() < 1e-9);
        assert_eq!(corner_speed(std::f64::consts::PI, 3.0, 1.5, 5.0), 5.0);
        assert!(
            corner_speed(0.0, 3.0, 1.5, 5.0) < 1e-9,
            "turning back stops"
        );
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, lim);
        let corner = Vector3::new(30.0, 0.0, 0.0);
        let next = Vector3::new(30.0, 30.0, 0.0);
        let mut at_accept = None;
        for _ in 0..20000 {
            g.set_path(corner, pass(next, v_corner));
            g.step(DT);
            if at_accept.is_none() && g.passed(corner) {
                at_accept = Some(g.carrot_vel_mps.norm());
            }
        }
        let v = at_accept.unwrap_or(f64::NAN);
        assert!(
            (v - v_corner).abs() < 0.3,
            "{v} at the corner, planned {v_corner}"
        );
        assert!((g.current().pos_m - next).norm() < 1e-2);
    }

    #[test]
    fn max_speed_from_distance_is_the_braking_profile_inverted() {
        let (a, j) = (3.0, 4.0);
        for &(v, v_end) in &[(5.0, 0.0), (2.0, 0.0), (5.0, 2.0), (0.5, 0.1)] {
            let d = (v * v - v_end * v_end) / (2.0 * a) + (v - v_end) * a / (2.0 * j);
            assert!((max_speed_from_distance(d, a, j, v_end) - v).abs() < 1e-9);
        }
        assert_eq!(max_speed_from_distance(0.0, a, j, 1.5), 1.5);
    }

    #[test]
    fn a_moving_restart_continues_at_the_velocity_without_a_jump() {
        let mut g = ReferenceGenerator::new(Vector3::zeros(), 0.0, ReferenceLimits::default());
        let v = Vector3::new(4.0, -2.0, 1.0);
        g.reset_moving(Vector3::new(10.0, 5.0, 3.0), v, 0.3);
        let r = g.current();
        assert!((r.pos_m - Vector3::new(10.0, 5.0, 3.0)).norm() < 1e-12);
        assert!((r.vel_mps - v).norm() < 1e-9, "{:?}", r.vel_mps);
        assert!(r.acc_mps2.norm() < 1e-9 && r.jerk_mps3.norm() < 1e-6);
        let r = g.step(0.001);
        assert!((r.vel_mps - v).norm() < 1e-6, "{:?}", r.vel_mps);
    }
}
