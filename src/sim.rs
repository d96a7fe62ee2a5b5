//! One tick, top to bottom: failure schedule -> controller (the position law, the attitude law,
//! or idle / open-loop drive) -> rotor model -> wind (gusts + turbulence) -> plant RK4 with drag
//! -> ground contact.
//!
//! `Sim` is pure: time is its own integer microsecond counter, nothing here sees sockets, tokio
//! or the wall clock, and a tick allocates nothing.

use nalgebra::Vector3;

use crate::config::{ConfigError, Scenario};
use crate::control::observer::N_DIST;
use crate::control::{
    self, AttitudeSmc, AttitudeTarget, ControlDiagnostics, ControlError, ControlInputs, Controller,
    ControllerConfig, ControllerKind, Reference,
};
use crate::disturbance::{DragConfig, FailureSchedule, MeanWind, TurbulenceConfig, VonKarman};
use crate::plant::{self, EulerTrig, GroundConfig, PlantParams, PlantState, Rotors};
use crate::time::SimTime;

/// How the rotors are driven this tick.
#[derive(Debug, Clone, Copy)]
pub enum Drive<'a> {
    /// Rotors idle (U = 0): on the ground, disarmed.
    Idle,
    /// Open loop: hold these commanded inputs `U = [U1, U2, U3, U4]` (e.g. thrust spool-up).
    Open(ControlInputs),
    /// Closed loop on this reference. Switching from Idle/Open to Closed (re-)engages the
    /// controller with a fresh observer and the last commanded U1 as its initial thrust; every
    /// step that starts in ground contact restarts the observer (no windup against the ground).
    Closed(&'a Reference),
    /// The attitude law on this attitude/rate/thrust target, whatever law `CTL_TYPE` selects
    /// for positions (the CHADC family has no attitude input). Engaged, and restarted in
    /// ground contact, as `Closed`.
    Attitude(&'a AttitudeTarget),
}

/// Which law flew the last step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Engaged {
    /// None: idle or open loop.
    Off,
    /// The position law (`Drive::Closed`).
    Position,
    /// The attitude law (`Drive::Attitude`).
    Attitude,
}

/// What one step did: the step that *starts* at `time` from `state`. Plain data, paper frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    /// Start of the step.
    pub time: SimTime,
    /// State at the start of the step (what the controller saw).
    pub state: PlantState,
    /// Commanded inputs `U` held over the step (before rotor effectiveness).
    pub u_cmd: ControlInputs,
    /// Inputs `U_bar` the rotors produced.
    pub u_actual: ControlInputs,
    /// Mean (gust) wind (m/s, NWU).
    pub wind_mean_mps: Vector3<f64>,
    /// Total wind, mean + turbulence (m/s, NWU).
    pub wind_mps: Vector3<f64>,
    /// Drag force at the start of the step (N, NWU).
    pub drag_n: Vector3<f64>,
    /// True lumped disturbances in Eq. 18 order: `d1` (N), `d2` (rad/s), `d3` (N m), `d4` (rad/s), `d5` (N m).
    pub d_true: [f64; N_DIST],
    /// Observer estimates and sliding surfaces (zero when not closed loop).
    pub diag: ControlDiagnostics,
    /// The reference used (the last one when not closed loop).
    pub reference: Reference,
    /// On the ground after the step.
    pub on_ground: bool,
    /// A touchdown faster than the crash speed has happened (sticky).
    pub crashed: bool,
    /// The active law.
    pub controller: ControllerKind,
    /// The position law flew this step (`Drive::Closed`).
    pub closed_loop: bool,
    /// The attitude law flew this step, toward this target (`Drive::Attitude`).
    pub attitude_target: Option<AttitudeTarget>,
    /// The controller refused this step (singular), and the inputs were held.
    pub control_error: Option<ControlError>,
    /// Rotor effectiveness `lambda_1..4`.
    pub rotor_effectiveness: [f64; 4],
}

/// The simulation: plant, rotors, disturbances and controller.
pub struct Sim {
    params: PlantParams,
    dt_s: f64,
    dt_us: u64,
    time: SimTime,
    state: PlantState,
    rotors: Rotors,
    ground: GroundConfig,
    mean_wind: MeanWind,
    turbulence_cfg: TurbulenceConfig,
    turbulence: Option<VonKarman>,
    drag: DragConfig,
    failures: FailureSchedule,
    controller_cfg: ControllerConfig,
    controller: Box<dyn Controller + Send>,
    /// The attitude law of `Drive::Attitude` (configured from `controller_cfg.att_smc`).
    attitude: AttitudeSmc,
    engaged: Engaged,
    last_u: ControlInputs,
    last_reference: Reference,
    crashed: bool,
    snapshot: Snapshot,
    /// The state the controller sees on the next tick instead of the true one (a navigation
    /// estimate), taken by that tick; `None`: the true state.
    measured: Option<PlantState>,
}

impl Sim {
    /// A simulation of `scenario` at its initial state.
    pub fn new(scenario: &Scenario) -> Result<Sim, ConfigError> {
        let path = scenario
            .source
            .clone()
            .unwrap_or_else(|| "<scenario>".into());
        let invalid = |message: String| ConfigError::Invalid {
            path: path.clone(),
            message,
        };
        scenario.validate().map_err(invalid)?;
        let params = scenario.plant;
        let init = &scenario.initial;
        let state = PlantState {
            pos_m: Vector3::from(init.pos_m),
            vel_mps: Vector3::from(init.vel_mps),
            euler_rad: Vector3::from(init.euler_deg).map(f64::to_radians),
            rates_radps: Vector3::from(init.rates_radps),
        };
        let u1 = init.u1_n.unwrap_or_else(|| params.hover_thrust_n());
        let mut rotors = Rotors::new(scenario.rotors);
        rotors.settle_at(&params, &[u1, 0.0, 0.0, 0.0]);
        let (wind0, gusts) = scenario.wind.scaled();
        let mean_wind = MeanWind::new(wind0, &gusts).map_err(invalid)?;
        let failures = FailureSchedule::new(&scenario.failure).map_err(invalid)?;
        let turbulence = scenario
            .turbulence
            .enabled
            .then(|| VonKarman::new(&scenario.turbulence, scenario.turbulence_seed()));
        let mut controller =
            control::build(scenario.controller.kind, &scenario.controller, &params);
        controller.reset(&state, u1, init.u1_dot_nps);
        let mut attitude = AttitudeSmc::new(&scenario.controller.att_smc, &params);
        attitude.reset(&state, u1);
        let reference = Reference::hold(
            Vector3::from(scenario.reference.pos_m),
            scenario.reference.yaw_rad,
        );
        let dt_us = (scenario.run.dt_s * 1e6).round() as u64;
        let snapshot = Snapshot {
            state,
            reference,
            controller: scenario.controller.kind,
            rotor_effectiveness: rotors.effectiveness(),
            ..Default::default()
        };
        Ok(Sim {
            params,
            dt_s: dt_us as f64 * 1e-6,
            dt_us,
            time: SimTime::ZERO,
            state,
            rotors,
            ground: scenario.ground,
            mean_wind,
            turbulence_cfg: scenario.turbulence,
            turbulence,
            drag: scenario.drag,
            failures,
            controller_cfg: scenario.controller,
            controller,
            attitude,
            // The scenario starts engaged: its initial U1 is the dynamic extension's state.
            engaged: Engaged::Position,
            last_u: [u1, 0.0, 0.0, 0.0],
            last_reference: reference,
            crashed: false,
            snapshot,
            measured: None,
        })
    }

    /// Let the controller see `state` (paper frame) instead of the true state on the next tick
    /// only (a navigation estimate). The plant, the disturbances and the snapshot stay true.
    pub fn set_measured_state(&mut self, state: PlantState) {
        self.measured = Some(state);
    }

    /// Advance one step of `dt`.
    pub fn tick(&mut self, drive: Drive<'_>) -> &Snapshot {
        let t0 = self.time;
        let t0_s = t0.as_secs_f64();
        let x = self.state;
        // What the controller sees: the true state unless a measured one was set for this tick.
        let x_ctl = self.measured.take().unwrap_or(x);

        // 1. Scheduled failures switch at step boundaries.
        let rotors = &mut self.rotors;
        self.failures
            .due(t0_s, |i, lambda| rotors.set_effectiveness(i, lambda));

        // 2. Commanded inputs.
        let mut control_error = None;
        let on_ground = self.snapshot.on_ground;
        let engage_u1 = self.last_u[0].max(self.controller_cfg.min_thrust_n);
        let (u_cmd, engaged, attitude_target) = match drive {
            Drive::Idle => ([0.0; 4], Engaged::Off, None),
            Drive::Open(u) => (u, Engaged::Off, None),
            Drive::Closed(reference) => {
                if self.engaged != Engaged::Position {
                    self.controller.reset(&x_ctl, engage_u1, 0.0);
                } else if on_ground {
                    // In ground contact the observer restarts every step, as an autopilot resets
                    // its integrators while landed: the ground holds the attitude the commanded
                    // moments would change, and the observer would integrate that difference
                    // without bound. The thrust states go on, so the law can still lift off.
                    let (u1, u1_dot) = self.controller.thrust_state();
                    self.controller.reset(&x_ctl, u1, u1_dot);
                }
                self.last_reference = *reference;
                let u = match self.controller.update(&x_ctl, reference, self.dt_s) {
                    Ok(u) => u,
                    Err(e) => {
                        control_error = Some(e);
                        [self.last_u[0], 0.0, 0.0, 0.0]
                    }
                };
                (u, Engaged::Position, None)
            }
            Drive::Attitude(target) => {
                if self.engaged != Engaged::Attitude {
                    self.attitude.reset(&x_ctl, engage_u1);
                } else if on_ground {
                    // As for the position law.
                    let u1 = self.attitude.thrust_n();
                    self.attitude.reset(&x_ctl, u1);
                }
                let u = match self.attitude.update(&x_ctl, target, self.dt_s) {
                    Ok(u) => u,
                    Err(e) => {
                        control_error = Some(e);
                        [self.last_u[0], 0.0, 0.0, 0.0]
                    }
                };
                (u, Engaged::Attitude, Some(*target))
            }
        };
        self.engaged = engaged;
        let diag = match engaged {
            Engaged::Off => ControlDiagnostics::default(),
            Engaged::Position => self.controller.diagnostics(),
            Engaged::Attitude => self.attitude.diagnostics(),
        };

        // 3. Rotors.
        let u_bar = self.rotors.actual_inputs(&self.params, &u_cmd, self.dt_s);

        // 4. Wind, held over the step.
        let wind_mean = self.mean_wind.value(t0_s);
        let wind = match self.turbulence.as_mut() {
            Some(vk) => {
                let speed = match vk.config().speed_reference {
                    crate::disturbance::SpeedReference::Airspeed => (x.vel_mps - wind_mean).norm(),
                    crate::disturbance::SpeedReference::GroundSpeed => x.vel_mps.norm(),
                };
                wind_mean + Vector3::from(vk.step(t0.as_micros(), self.dt_s, x.pos_m.z, speed))
            }
            None => wind_mean,
        };

        // 5. True lumped disturbances at the start of the step (Eq. 10-12, 18, 28-29).
        let trig = EulerTrig::new(&x.euler_rad);
        let drag = self.drag.force(&trig, &x.vel_mps, &wind);
        let d1 = drag + trig.thrust_axis() * (u_bar[0] - u_cmd[0]);
        let euler_rates = trig.euler_rates(&x.rates_radps);
        let (p, q, r) = (x.rates_radps.x, x.rates_radps.y, x.rates_radps.z);
        let pp = &self.params;
        let d_true = [
            d1.x,
            d1.y,
            d1.z,
            euler_rates.x - p,
            euler_rates.y - q,
            (pp.iy_kgm2 - pp.iz_kgm2) * q * r + (u_bar[1] - u_cmd[1]),
            (pp.iz_kgm2 - pp.ix_kgm2) * p * r + (u_bar[2] - u_cmd[2]),
            euler_rates.z - r,
            (pp.ix_kgm2 - pp.iy_kgm2) * p * q + (u_bar[3] - u_cmd[3]),
        ];

        // 6. Plant: RK4 with drag evaluated per stage, then ground contact.
        let drag_cfg = self.drag;
        let mut next = plant::rk4_step(&self.params, &x, &u_bar, self.dt_s, |s| {
            drag_cfg.force(&EulerTrig::new(&s.euler_rad), &s.vel_mps, &wind)
        });
        let contact = plant::apply_contact(&self.ground, &mut next);
        self.crashed |= contact.crashed;
        self.state = next;
        self.time = t0.plus_micros(self.dt_us);
        self.last_u = u_cmd;

        self.snapshot = Snapshot {
            time: t0,
            state: x,
            u_cmd,
            u_actual: u_bar,
            wind_mean_mps: wind_mean,
            wind_mps: wind,
            drag_n: drag,
            d_true,
            diag,
            reference: self.last_reference,
            on_ground: contact.on_ground,
            crashed: self.crashed,
            controller: self.controller.kind(),
            closed_loop: engaged == Engaged::Position,
            attitude_target,
            control_error,
            rotor_effectiveness: self.rotors.effectiveness(),
        };
        &self.snapshot
    }

    /// The last tick's snapshot.
    pub fn snapshot(&self) -> &Snapshot {
        &self.snapshot
    }

    /// Current time (after the last step).
    pub fn time(&self) -> SimTime {
        self.time
    }

    /// Step length (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Current state (after the last step).
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// Plant parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The controller configuration in force.
    pub fn controller_config(&self) -> &ControllerConfig {
        &self.controller_cfg
    }

    /// Replace the controller configuration (kind and gains). If that changes the law in force
    /// (its kind, gains, switching or limits), the new law takes over at once, engaged from the
    /// current thrust with a fresh observer; a change to the other laws' gains only is stored.
    pub fn set_controller_config(&mut self, cfg: ControllerConfig) -> Result<(), String> {
        cfg.validate()?;
        self.controller_cfg = cfg;
        let u1 = self.last_u[0].max(cfg.min_thrust_n);
        if *self.attitude.gains() != cfg.att_smc {
            self.attitude = AttitudeSmc::new(&cfg.att_smc, &self.params);
            self.attitude.reset(&self.state, u1);
        }
        if cfg.kind == self.controller.kind() && self.controller.same_law(&cfg) {
            return Ok(());
        }
        let mut c = control::build(cfg.kind, &cfg, &self.params);
        c.reset(&self.state, u1, 0.0);
        self.controller = c;
        Ok(())
    }

    /// Switch the law live (CTL_TYPE), keeping the gains.
    pub fn set_controller(&mut self, kind: ControllerKind) {
        let cfg = ControllerConfig {
            kind,
            ..self.controller_cfg
        };
        // Kind alone cannot make a valid configuration invalid.
        let _ = self.set_controller_config(cfg);
    }

    /// Start an Eq. 19 gust now from the current mean wind to `target_nwu_mps` over `ramp_s`.
    pub fn set_mean_wind_target(&mut self, target_nwu_mps: Vector3<f64>, ramp_s: f64) {
        self.mean_wind
            .retarget(self.time.as_secs_f64(), target_nwu_mps, ramp_s);
    }

    /// The mean wind now (m/s, NWU).
    pub fn mean_wind(&self) -> Vector3<f64> {
        self.mean_wind.value(self.time.as_secs_f64())
    }

    /// Turn turbulence on or off, or change its intensity or seed (restarts the filters).
    pub fn set_turbulence(&mut self, enabled: bool, w20_mps: f64, seed: u64) {
        self.turbulence_cfg.enabled = enabled;
        if w20_mps.is_finite() && w20_mps >= 0.0 {
            self.turbulence_cfg.w20_mps = w20_mps;
        }
        self.turbulence_cfg.seed = Some(seed);
        self.turbulence = enabled.then(|| VonKarman::new(&self.turbulence_cfg, seed));
    }

    /// Turn drag on or off.
    pub fn set_drag(&mut self, enabled: bool) {
        self.drag.enabled = enabled;
    }

    /// Set rotor `rotor` (1..=4) to effectiveness `lambda` (clamped to [0, 1]).
    pub fn set_rotor_effectiveness(&mut self, rotor: usize, lambda: f64) {
        if (1..=4).contains(&rotor) {
            self.rotors.set_effectiveness(rotor - 1, lambda);
        }
    }

    /// Rotor effectiveness `lambda_1..4`.
    pub fn rotor_effectiveness(&self) -> [f64; 4] {
        self.rotors.effectiveness()
    }

    /// Actual rotor speeds `w_1..4` (rad/s) after the last step (with lag, the lagged speeds).
    pub fn rotor_speeds_radps(&self) -> [f64; 4] {
        self.rotors.speeds_squared().map(|s| s.max(0.0).sqrt())
    }

    /// The rotor speed limit (rad/s), `None` when unlimited.
    pub fn rotor_max_speed_radps(&self) -> Option<f64> {
        self.rotors.max_speed_radps()
    }

    /// Replace the failure schedule, with its t = 0 at the current time (a scenario flown live).
    pub fn schedule_failures(&mut self, mut schedule: FailureSchedule) {
        schedule.shift(self.time.as_secs_f64());
        self.failures = schedule;
    }

    /// Replace the mean wind (gust schedule), with its t = 0 at the current time. Implemented by
    /// rebuilding the gust list shifted by now.
    pub fn schedule_wind(
        &mut self,
        initial_mps: Vector3<f64>,
        gusts: &[crate::disturbance::GustConfig],
    ) -> Result<(), String> {
        let now = self.time.as_secs_f64();
        let shifted: Vec<_> = gusts
            .iter()
            .map(|g| crate::disturbance::GustConfig {
                t1_s: g.t1_s + now,
                t2_s: g.t2_s + now,
                ..*g
            })
            .collect();
        self.mean_wind = MeanWind::new(initial_mps, &shifted)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn undisturbed_hover_stays_put() {
        let s = Scenario::parse("[drag]\nenabled = false\n", Path::new("hover.toml")).unwrap();
        let mut sim = Sim::new(&s).unwrap();
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        let mut max_err: f64 = 0.0;
        for _ in 0..10_000 {
            let snap = sim.tick(Drive::Closed(&r));
            max_err = max_err.max((snap.state.pos_m - r.pos_m).norm());
        }
        assert!(max_err < 1e-9, "max error {max_err}");
        assert!((sim.state().pos_m - r.pos_m).norm() < 1e-9);
    }

    /// In a steady wind the observer has converged; a change to DOFL's gains while CHADC flies is
    /// stored without touching the law in force (the estimates carry on), while a change to
    /// CHADC's own gains re-engages it with a fresh observer (estimates back to zero).
    #[test]
    fn only_a_change_to_the_law_in_force_re_engages_it() {
        let s = Scenario::parse(
            "[wind]\nmean_mps = [-6.0, -6.0, -2.0]\n",
            Path::new("w.toml"),
        )
        .unwrap();
        let mut sim = Sim::new(&s).unwrap();
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        for _ in 0..20_000 {
            sim.tick(Drive::Closed(&r));
        }
        let dhat_force = |sim: &mut Sim| sim.tick(Drive::Closed(&r)).diag.d_hat[0];
        let before = dhat_force(&mut sim);
        assert!(
            before.abs() > 0.1,
            "observer estimates the wind force: {before}"
        );

        let mut cfg = *sim.controller_config();
        cfg.dofl.k_p = 3.0;
        sim.set_controller_config(cfg).unwrap();
        assert_eq!(sim.controller_config().dofl.k_p, 3.0, "stored");
        let after_dofl = dhat_force(&mut sim);
        assert!(
            (after_dofl - before).abs() < 1e-3 * before.abs(),
            "{before} -> {after_dofl}"
        );

        cfg.chadc.k_p = 4.0;
        sim.set_controller_config(cfg).unwrap();
        let after_chadc = dhat_force(&mut sim);
        assert!(
            after_chadc.abs() < 0.01 * before.abs(),
            "fresh observer: {after_chadc}"
        );
    }

    /// Engaged on the ground in the wind with the reference at ground level (as a takeoff
    /// reference starts), neither CHADC variant winds its moments up against the ground (with
    /// the live rotor limits and lag); CHADC-sat then lifts off when the reference rises.
    /// (Sign switching chatters the lagged rotors below the commanded thrust, which is why the
    /// autopilot lifts off open loop before it engages a law.)
    #[test]
    fn closed_loop_in_ground_contact_does_not_wind_up() {
        for kind in ["chadc-sat", "chadc-sign"] {
            let text = format!(
                "[wind]\nmean_mps = [-6.0, -6.0, -2.0]\n[initial]\npos_m = [0.0, 0.0, 0.0]\n\
                 [rotors]\nmax_speed_radps = 620.0\nlag_tau_s = 0.02\n[controller]\nkind = \"{kind}\"\n"
            );
            let s = Scenario::parse(&text, Path::new("g.toml")).unwrap();
            let mut sim = Sim::new(&s).unwrap();
            let on_ground = Reference::hold(Vector3::zeros(), 0.0);
            let mut max_moment: f64 = 0.0;
            for _ in 0..3000 {
                let snap = sim.tick(Drive::Closed(&on_ground));
                max_moment = max_moment.max(snap.u_cmd[1].abs()).max(snap.u_cmd[2].abs());
            }
            assert!(
                max_moment < 0.5,
                "{kind}: roll/pitch moments wound up to {max_moment} N m"
            );
            if kind == "chadc-sat" {
                let up = Reference::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
                for _ in 0..5000 {
                    sim.tick(Drive::Closed(&up));
                }
                assert!(
                    (sim.state().pos_m.z - 1.0).abs() < 0.2,
                    "lifted off: {:?}",
                    sim.state().pos_m
                );
            }
        }
    }

    #[test]
    fn att_smc_holds_an_undisturbed_hover_exactly() {
        let s = Scenario::parse(
            "[drag]\nenabled = false\n[controller]\nkind = \"att-smc\"\n",
            Path::new("hover.toml"),
        )
        .unwrap();
        let mut sim = Sim::new(&s).unwrap();
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        for _ in 0..10_000 {
            let snap = sim.tick(Drive::Closed(&r));
            assert_eq!(snap.controller, ControllerKind::AttSmc);
            assert!((snap.state.pos_m - r.pos_m).norm() < 1e-9);
        }
    }

    /// From a hover flown by CHADC sat, attitude targets engage the attitude law (a fresh
    /// observer, the thrust in force), fly, and hand back: the position law re-engages and
    /// returns to the reference.
    #[test]
    fn attitude_targets_engage_the_attitude_law_and_hand_back() {
        let s = Scenario::parse("[drag]\nenabled = false\n", Path::new("a.toml")).unwrap();
        let mut sim = Sim::new(&s).unwrap();
        let r = Reference::hold(Vector3::new(0.0, 0.0, 10.0), 0.0);
        for _ in 0..1000 {
            sim.tick(Drive::Closed(&r));
        }
        let hover = sim.params().hover_thrust_n();
        // Pitch 5 deg nose down (theta > 0 tilts the thrust towards +x, Eq. 8) for 1 s.
        let tilt = AttitudeTarget::euler(0.0, 5f64.to_radians(), 0.0, hover);
        for k in 0..1000 {
            let snap = sim.tick(Drive::Attitude(&tilt));
            assert!(!snap.closed_loop && snap.attitude_target == Some(tilt));
            assert_eq!(snap.u_cmd[0], hover, "{k}");
        }
        let x = *sim.state();
        assert!(
            (x.euler_rad.y - 5f64.to_radians()).abs() < 0.2f64.to_radians(),
            "{x:?}"
        );
        assert!(x.vel_mps.x > 0.3, "accelerates north: {x:?}");
        // Body rates only, thrust held (THROTTLE_IGNORE): yaw at 0.5 rad/s.
        let spin = AttitudeTarget {
            thrust_n: None,
            ..AttitudeTarget::body_rates(Vector3::new(0.0, 0.0, 0.5), 0.0)
        };
        for _ in 0..1000 {
            assert_eq!(sim.tick(Drive::Attitude(&spin)).u_cmd[0], hover);
        }
        assert!((sim.state().rates_radps.z - 0.5).abs() < 0.01);
        for _ in 0..20_000 {
            let snap = sim.tick(Drive::Closed(&r));
            assert!(snap.closed_loop && snap.attitude_target.is_none());
        }
        assert!(
            (sim.state().pos_m - r.pos_m).norm() < 0.05,
            "{:?}",
            sim.state()
        );
    }

    /// An attitude gain change re-makes the attitude law; other gains leave it alone.
    #[test]
    fn an_attitude_gain_change_reaches_the_attitude_law() {
        // The defaults (an empty scenario file is refused, so not parsed from "").
        let s = Scenario::default();
        let mut sim = Sim::new(&s).unwrap();
        let mut cfg = *sim.controller_config();
        cfg.dofl.k_p = 3.0;
        sim.set_controller_config(cfg).unwrap();
        assert_eq!(*sim.attitude.gains(), cfg.att_smc);
        cfg.att_smc.c_rp = 5.0;
        sim.set_controller_config(cfg).unwrap();
        assert_eq!(sim.attitude.gains().c_rp, 5.0);
        cfg.att_smc.phi = -1.0;
        assert!(sim.set_controller_config(cfg).is_err());
    }

    #[test]
    fn idle_on_the_ground_stays_on_the_ground() {
        let s =
            Scenario::parse("[initial]\npos_m = [0.0, 0.0, 0.0]\n", Path::new("g.toml")).unwrap();
        let mut sim = Sim::new(&s).unwrap();
        for _ in 0..1000 {
            let snap = sim.tick(Drive::Idle);
            assert!(!snap.crashed);
        }
        assert_eq!(sim.state().pos_m.z, 0.0);
        assert!(sim.snapshot().on_ground);
    }
}
