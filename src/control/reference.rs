//! The reference generator: turns setpoint steps (takeoff, goto, offboard, ...) into a
//! [`Reference`] that is continuous up to the 4th derivative and respects velocity and
//! acceleration limits, with jerk bounded through the smoothing bandwidth.
//!
//! Owns only its own filter states; pure (time step passed in), paper frame (NWU, heading `psi`).
//!
//! # How
//!
//! A *carrot* `r` moves towards the target with a speed limit (per axis group: horizontal,
//! up, down) and an acceleration limit; near the target it brakes with `v = sqrt(2 a d)`.
//! Its velocity is therefore continuous and its acceleration bounded. The carrot then drives
//! five cascaded first-order lags `x_k' = w (x_{k-1} - x_k)`, `x_0 = r`; the output is `x_5`.
//! Each lag adds one order of smoothness, so `x_5` is C^5 in position and every derivative up
//! to the 4th is a closed form of the states: `x_5^(k) = w^k sum_j (-1)^j C(k, j) x_{5-k+j}`.
//! Because the cascade's impulse response is positive with unit area, the output velocity and
//! acceleration never exceed the carrot's; the output jerk is at most `0.39 w a`, so
//! `w = j_max / (0.39 a_max)`. Heading works the same way with a rate-limited carrot and three
//! lags (heading continuous up to its 2nd derivative, as Eq. 39/43 need).

use nalgebra::Vector3;

use super::Reference;

/// Peak of the 5-lag cascade's impulse response per unit `w` (`4^4 e^-4 / 4!`), doubled: a
/// carrot acceleration reversal is a step of `2 a`.
const JERK_PER_W_A: f64 = 2.0 * 0.195_366;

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
    /// Jerk (m/s^3): sets the smoothing bandwidth.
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

    /// The smoothing bandwidth `w` (rad/s) that keeps jerk within the limit.
    pub fn bandwidth_radps(&self) -> f64 {
        let l = self.sanitised();
        let a = l.acc_xy_mps2.max(l.acc_up_mps2).max(l.acc_down_mps2);
        (l.jerk_mps3 / (JERK_PER_W_A * a)).clamp(0.5, 8.0)
    }
}

/// What the carrot heads for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// A position (m, NWU).
    Position(Vector3<f64>),
    /// A velocity (m/s, NWU), clamped to the limits.
    Velocity(Vector3<f64>),
}

/// The generator. See the module docs.
#[derive(Debug, Clone)]
pub struct ReferenceGenerator {
    limits: ReferenceLimits,
    /// Cascade bandwidth (rad/s); changed only when settled, so no derivative jumps.
    w_radps: f64,
    pending_w_radps: Option<f64>,
    target: Target,
    carrot_m: Vector3<f64>,
    carrot_vel_mps: Vector3<f64>,
    lags: [Vector3<f64>; 5],
    yaw_target_rad: f64,
    yaw_rate_cmd_radps: Option<f64>,
    yaw_carrot_rad: f64,
    yaw_lags: [f64; 3],
    w_yaw_radps: f64,
}

impl ReferenceGenerator {
    /// At rest at `pos_m` with heading `yaw_rad`.
    pub fn new(pos_m: Vector3<f64>, yaw_rad: f64, limits: ReferenceLimits) -> Self {
        let limits = limits.sanitised();
        let w = limits.bandwidth_radps();
        ReferenceGenerator {
            limits,
            w_radps: w,
            pending_w_radps: None,
            target: Target::Position(pos_m),
            carrot_m: pos_m,
            carrot_vel_mps: Vector3::zeros(),
            lags: [pos_m; 5],
            yaw_target_rad: yaw_rad,
            yaw_rate_cmd_radps: None,
            yaw_carrot_rad: yaw_rad,
            yaw_lags: [yaw_rad; 3],
            w_yaw_radps: 2.0,
        }
    }

    /// Restart at rest at `pos_m`, heading `yaw_rad` (e.g. when the controller engages).
    pub fn reset(&mut self, pos_m: Vector3<f64>, yaw_rad: f64) {
        let limits = self.limits;
        *self = ReferenceGenerator::new(pos_m, yaw_rad, limits);
    }

    /// Restart at `pos_m` moving at `vel_mps` (zero acceleration and above), heading `yaw_rad`,
    /// still heading that way (e.g. when a position mode takes over from an attitude-level one
    /// in flight): in a steady ramp each lag trails its input by `v / w`, so the lags sit at
    /// `pos + k v / w` and the carrot at `pos + 5 v / w`, moving at `v`.
    pub fn reset_moving(&mut self, pos_m: Vector3<f64>, vel_mps: Vector3<f64>, yaw_rad: f64) {
        self.reset(pos_m, yaw_rad);
        if !vel_mps.iter().all(|c| c.is_finite()) {
            return;
        }
        let step = vel_mps / self.w_radps;
        for (k, lag) in self.lags.iter_mut().enumerate() {
            *lag = pos_m + step * (4 - k) as f64;
        }
        self.carrot_m = pos_m + step * 5.0;
        self.carrot_vel_mps = vel_mps;
        self.target = Target::Velocity(vel_mps);
    }

    /// New limits. Speed and acceleration limits act at once; a bandwidth change waits until
    /// the reference is at rest.
    pub fn set_limits(&mut self, limits: ReferenceLimits) {
        self.limits = limits.sanitised();
        let w = self.limits.bandwidth_radps();
        if (w - self.w_radps).abs() > 1e-12 {
            self.pending_w_radps = Some(w);
        }
    }

    /// The limits in force.
    pub fn limits(&self) -> ReferenceLimits {
        self.limits
    }

    /// Head for a position (m, NWU). Non-finite components keep the current target component.
    pub fn set_position_target(&mut self, pos_m: Vector3<f64>) {
        let base = self.position_target().unwrap_or(self.carrot_m);
        let p = Vector3::new(
            if pos_m.x.is_finite() { pos_m.x } else { base.x },
            if pos_m.y.is_finite() { pos_m.y } else { base.y },
            if pos_m.z.is_finite() { pos_m.z } else { base.z },
        );
        self.target = Target::Position(p);
    }

    /// Move with a velocity (m/s, NWU); non-finite components are taken as 0.
    pub fn set_velocity_target(&mut self, vel_mps: Vector3<f64>) {
        let v = vel_mps.map(|c| if c.is_finite() { c } else { 0.0 });
        self.target = Target::Velocity(v);
    }

    /// Stop as soon as the acceleration limit allows and hold there.
    pub fn brake(&mut self) {
        let p = self.braking_point();
        self.target = Target::Position(p);
    }

    /// Where the carrot would come to rest if it braked now.
    pub fn braking_point(&self) -> Vector3<f64> {
        let v = self.carrot_vel_mps;
        let a = self
            .limits
            .acc_xy_mps2
            .min(self.limits.acc_up_mps2)
            .min(self.limits.acc_down_mps2);
        let speed = v.norm();
        if speed < 1e-9 {
            self.carrot_m
        } else {
            self.carrot_m + v * (speed / (2.0 * a))
        }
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

    /// The heading target (rad, paper frame, unwrapped).
    pub fn yaw_target(&self) -> f64 {
        self.yaw_target_rad
    }

    /// True when the carrot and the output are at rest on a position target.
    pub fn settled(&self) -> bool {
        let Target::Position(p) = self.target else {
            return false;
        };
        let r = self.current();
        (self.carrot_m - p).norm() < 1e-6
            && self.carrot_vel_mps.norm() < 1e-6
            && (r.pos_m - p).norm() < 0.02
            && r.vel_mps.norm() < 0.02
            && (self.yaw_carrot_rad - self.yaw_target_rad).abs() < 1e-6
            && self.yaw_rate_cmd_radps.is_none()
    }

    /// The reference now (without stepping).
    pub fn current(&self) -> Reference {
        let w = self.w_radps;
        let [x1, x2, x3, x4, x5] = self.lags;
        let [y1, y2, y3] = self.yaw_lags;
        let wy = self.w_yaw_radps;
        Reference {
            pos_m: x5,
            vel_mps: (x4 - x5) * w,
            acc_mps2: (x3 - x4 * 2.0 + x5) * (w * w),
            jerk_mps3: (x2 - x3 * 3.0 + x4 * 3.0 - x5) * (w * w * w),
            snap_mps4: (x1 - x2 * 4.0 + x3 * 6.0 - x4 * 4.0 + x5) * (w * w * w * w),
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
        self.step_carrot(dt_s);
        self.step_yaw_carrot(dt_s);
        // Cascade (explicit Euler; w dt <= 0.008 at 1 kHz).
        let w = self.w_radps;
        let mut prev = self.carrot_m;
        for lag in self.lags.iter_mut() {
            let next = *lag + (prev - *lag) * (w * dt_s);
            prev = *lag;
            *lag = next;
        }
        let wy = self.w_yaw_radps;
        let mut prev = self.yaw_carrot_rad;
        for lag in self.yaw_lags.iter_mut() {
            let next = *lag + (prev - *lag) * (wy * dt_s);
            prev = *lag;
            *lag = next;
        }
        if let Some(w_new) = self.pending_w_radps
            && self.settled()
        {
            self.w_radps = w_new;
            self.pending_w_radps = None;
        }
        self.current()
    }

    fn step_carrot(&mut self, dt_s: f64) {
        let l = self.limits;
        let desired = match self.target {
            Target::Velocity(v) => clamp_velocity(v, &l),
            Target::Position(p) => {
                let e = p - self.carrot_m;
                let d = e.norm();
                if d < 1e-9 {
                    Vector3::zeros()
                } else {
                    let u = e / d;
                    let v_max = directional(u, l.vel_xy_mps, l.vel_up_mps, l.vel_down_mps);
                    let a_max = directional(u, l.acc_xy_mps2, l.acc_up_mps2, l.acc_down_mps2);
                    // Brake with 80 % of the available deceleration so tracking keeps up.
                    u * v_max.min((2.0 * 0.8 * a_max * d).sqrt())
                }
            }
        };
        let dv = desired - self.carrot_vel_mps;
        let n = dv.norm();
        let a_step = if n < 1e-12 {
            0.0
        } else {
            directional(dv / n, l.acc_xy_mps2, l.acc_up_mps2, l.acc_down_mps2) * dt_s
        };
        self.carrot_vel_mps += if n <= a_step { dv } else { dv * (a_step / n) };
        self.carrot_m += self.carrot_vel_mps * dt_s;
        if let Target::Position(p) = self.target {
            // Arrive exactly (the residual is below one step of motion at the braking speed).
            let d = (p - self.carrot_m).norm();
            if d < 1e-4 && self.carrot_vel_mps.norm() < 0.02 {
                self.carrot_m = p;
                self.carrot_vel_mps = Vector3::zeros();
            }
        }
        if !self.carrot_m.iter().all(|c| c.is_finite()) {
            // Never propagate a non-finite value: restart at the output position.
            let p = self.lags[4];
            self.carrot_m = p;
            self.carrot_vel_mps = Vector3::zeros();
            self.target = Target::Position(p);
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
        // Snap moves by at most a few 0.01 m/s^4 per millisecond: continuous.
        assert!(max_snap_jump < 0.1, "snap jump {max_snap_jump}");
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
