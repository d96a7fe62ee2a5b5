//! The live vehicle: one [`Sim`], one [`Autopilot`] and the parameter table, stepped together
//! one tick at a time, with live parameter changes applied to the simulation.
//!
//! Owns the glue only: no sockets, no clock (vehicle time is the simulation's), no MAVLink wire
//! format. The link reaches it through [`VehicleApi`]. What the autopilot tells the outside
//! (texts, mode and arm changes, landing, mission progress) is drained from it in one place,
//! `Vehicle::drain_autopilot`, and handed on through [`Vehicle::take_events`].

use nalgebra::Vector3;

use super::config::VehicleConfig;
use crate::autopilot::gain_table;
use crate::autopilot::mission_exec::MissionRunState;
use crate::autopilot::nav_failsafe::NavView;
use crate::autopilot::params::ParamError;
use crate::autopilot::{
    Autopilot, AutopilotEvent, CommandOutcome, DriveRequest, EventQueue, Param, ParamTable,
    ParamValue, VehicleCommand, VehicleView,
};
use crate::config::{ConfigError, InitialState, ReferenceConfig, Scenario, WindConfig};
use crate::control::ControllerKind;
use crate::disturbance::{FailureConfig, FailureSchedule};
use crate::frames;
use crate::link::logs::LogSource;
use crate::link::mission::{MissionEvent, MissionProtocol, MissionType, Peer};
use crate::link::telemetry::{RcStatus, RcSticks, TargetStatus};
use crate::link::{COMPONENT_ID, VehicleApi, VehicleStatus};
use crate::nav::{Estimator, HeightSource, NavConfig, NavSource};
use crate::plant::PlantState;
use crate::plant::RotorConfig;
use crate::plant::battery::{self, Battery, BatteryConfig};
use crate::runner::logs::TlogDir;
use crate::sensors::failure::SensorUnit;
use crate::sensors::{SensorConfig, Sensors, Truth};
use crate::sim::{Drive, Sim};

/// The battery model's settings from the parameters (BAT1_*, BAT_*_THR, SIM_BAT_*).
fn battery_config(p: &ParamTable) -> BatteryConfig {
    BatteryConfig {
        capacity_mah: p.f(Param::Bat1Capacity),
        n_cells: p.i(Param::Bat1NCells).max(1) as u32,
        v_charged: p.f(Param::Bat1VCharged),
        v_empty: p.f(Param::Bat1VEmpty),
        r_internal_ohm: p.f(Param::Bat1RInternal),
        low_thr: p.f(Param::BatLowThr),
        crit_thr: p.f(Param::BatCritThr),
        emergen_thr: p.f(Param::BatEmergenThr),
        min_remaining: p.f(Param::SimBatMinPct) / 100.0,
        drain_factor: p.f(Param::SimBatDrainF),
    }
}

/// Cross-parameter checks of the battery rows (each row's own range is the table's).
fn check_battery(p: &ParamTable) -> Result<(), String> {
    if p.f(Param::Bat1VCharged) <= p.f(Param::Bat1VEmpty) {
        return Err(format!(
            "BAT1_V_CHARGED ({}) must be above BAT1_V_EMPTY ({})",
            p.f(Param::Bat1VCharged),
            p.f(Param::Bat1VEmpty)
        ));
    }
    if !(p.f(Param::BatLowThr) > p.f(Param::BatCritThr)
        && p.f(Param::BatCritThr) > p.f(Param::BatEmergenThr))
    {
        return Err(format!(
            "BAT_LOW_THR ({}) > BAT_CRIT_THR ({}) > BAT_EMERGEN_THR ({}) must hold",
            p.f(Param::BatLowThr),
            p.f(Param::BatCritThr),
            p.f(Param::BatEmergenThr)
        ));
    }
    Ok(())
}

/// The live vehicle. See the module docs.
pub struct Vehicle {
    sim: Sim,
    autopilot: Autopilot,
    params: ParamTable,
    status: VehicleStatus,
    hover_thrust_n: f64,
    /// The scenario's disturbance schedule, applied when the controller first engages.
    pending_wind: Option<WindConfig>,
    pending_failures: Vec<FailureConfig>,
    battery: Battery,
    /// Stored plans and transfers (shared by both links).
    mission: MissionProtocol,
    /// The autopilot's events not yet taken by the station ([`Vehicle::take_events`]).
    events: EventQueue,
    /// What the sensors read.
    sensors: Sensors,
    /// The navigation estimator on those samples (always running: its flags drive the
    /// navigation failsafe; `SIM_NAV_SRC` says whether the flight code flies on it).
    nav: Estimator,
    /// The tlogs the log protocol serves.
    logs: Option<TlogDir>,
}

impl Vehicle {
    /// A vehicle landed and disarmed at home. With a scenario, its plant, rotors, controller,
    /// drag and turbulence are used, and its gusts and failures are applied from the first
    /// takeoff (controller engagement) on; without one, calm air, drag on, rotor limits and lag
    /// on (`RotorConfig::live_defaults`).
    pub fn new(scenario: Option<&Scenario>, config: &VehicleConfig) -> Result<Self, ConfigError> {
        let mut s = match scenario {
            Some(s) => s.clone(),
            None => Scenario {
                rotors: RotorConfig::live_defaults(),
                ..Scenario::default()
            },
        };
        let (pending_wind, pending_failures) = match scenario {
            Some(_) => (
                Some(std::mem::take(&mut s.wind)),
                std::mem::take(&mut s.failure),
            ),
            None => (None, Vec::new()),
        };
        // Rotors nearly stopped (U1 must be > 0 for the scenario; the first tick idles them).
        s.initial = InitialState {
            pos_m: [0.0; 3],
            u1_n: Some(0.1),
            ..InitialState::default()
        };
        s.reference = ReferenceConfig {
            pos_m: [0.0; 3],
            yaw_rad: 0.0,
        };
        // Duration is unused live (the runner decides when to stop).
        s.run.duration_s = 1e7;
        let sim = Sim::new(&s)?;
        let mut params = ParamTable::new();
        let _ = params.set_initial(Param::MavSysId, f64::from(config.system_id));
        let c = &s.controller;
        let gains = gain_table::initial_values(c);
        let init = [
            (Param::CtlType, f64::from(c.kind.ctl_type())),
            (
                Param::SimTurbEn,
                if s.turbulence.enabled { 1.0 } else { 0.0 },
            ),
            (Param::SimTurbW20, s.turbulence.w20_mps),
            (Param::SimDragEn, if s.drag.enabled { 1.0 } else { 0.0 }),
        ];
        for (p, v) in init.into_iter().chain(gains) {
            // A scenario value outside the parameter's range keeps the parameter default.
            let _ = params.set_initial(p, v);
        }
        let hover_thrust_n = sim.params().hover_thrust_n();
        let sensors = Sensors::new(SensorConfig::from_params(
            &params,
            sim.params().gravity_mps2,
        ));
        let nav = Estimator::new(nav_config(&params, sim.params().gravity_mps2));
        let autopilot = Autopilot::new(config.home);
        let battery = Battery::new(battery_config(&params));
        let status = VehicleStatus {
            home: config.home,
            unix_start_us: config.unix_start_us,
            custom_mode: autopilot.mode().custom_mode(),
            ..VehicleStatus::default()
        };
        let mut v = Vehicle {
            sim,
            autopilot,
            params,
            status,
            hover_thrust_n,
            pending_wind,
            pending_failures,
            battery,
            mission: MissionProtocol::new(Peer {
                system_id: config.system_id,
                component_id: COMPONENT_ID,
            }),
            events: EventQueue::new(),
            sensors,
            nav,
            logs: (!config.tlogs.is_empty()).then(|| TlogDir::new(config.tlogs.clone())),
        };
        v.refresh_status();
        Ok(v)
    }

    /// Vehicle time (µs since start).
    pub fn time_us(&self) -> u64 {
        self.sim.time().as_micros()
    }

    /// Step length (s).
    pub fn dt_s(&self) -> f64 {
        self.sim.dt_s()
    }

    /// The autopilot (mode, armed, ...).
    pub fn autopilot(&self) -> &Autopilot {
        &self.autopilot
    }

    /// The events since the last call, oldest first: texts to broadcast, mode / arm changes and
    /// landings (send a HEARTBEAT now), mission progress (MISSION_ITEM_REACHED, skipped items),
    /// rotor changes. Taken by value from a bounded queue; nothing is allocated.
    pub fn take_events(&mut self) -> EventQueue {
        self.events.take()
    }

    /// True once after the log protocol asked for the tlog to be flushed (the runner flushes it
    /// before the next poll of the links).
    pub fn take_log_flush_request(&mut self) -> bool {
        self.logs.as_mut().is_some_and(TlogDir::take_flush_request)
    }

    /// The one place the autopilot's outbox is drained, after every step and command: what is
    /// the vehicle's own business is done here (a rotor failure reaches the simulation before
    /// the next step), and every event goes on to [`Vehicle::take_events`].
    fn drain_autopilot(&mut self) {
        while let Some(e) = self.autopilot.pop_event() {
            if e == AutopilotEvent::RotorsChanged {
                self.apply_rotors();
            }
            if let AutopilotEvent::SensorFailure { unit, failure } = e {
                let now = self.time_us();
                self.sensors.set_failure(unit, failure, now);
            }
            self.events.push(e);
        }
    }

    /// What the flight code flies on (`SIM_NAV_SRC`).
    pub fn nav_source(&self) -> NavSource {
        NavSource::from_param(self.params.i(Param::SimNavSrc))
    }

    /// The estimator's state in the paper frame (what the controller sees with
    /// `SIM_NAV_SRC` = 1).
    fn estimated_state(&self) -> PlantState {
        let e = self.nav.estimate();
        PlantState {
            pos_m: frames::ned_to_nwu(e.pos_ned_m),
            vel_mps: frames::ned_to_nwu(e.vel_ned_mps),
            euler_rad: frames::euler_ned_to_paper(e.euler_ned_rad),
            rates_radps: frames::rates_frd_to_flu(e.rates_frd_radps),
        }
    }

    /// The estimator as the autopilot's failsafe sees it.
    fn nav_view(&self) -> NavView {
        let e = self.nav.estimate();
        let now = self.time_us();
        let f = self.sensors.failures();
        let ok = |u: SensorUnit| f.healthy(u) && self.nav.sensor_fresh(u, now);
        NavView {
            known: true,
            flags: e.flags,
            eph_m: e.eph_m,
            height_source: e.height_source,
            gps_ok: ok(SensorUnit::Gps)
                && self.sensors.outputs().gps.fix == crate::sensors::GpsFix::Fix3d,
            mag_ok: ok(SensorUnit::Mag),
        }
    }

    fn view(&self) -> VehicleView {
        let truth = *self.sim.state();
        let st = match self.nav_source() {
            NavSource::Truth => truth,
            NavSource::Estimated => self.estimated_state(),
        };
        let snap = self.sim.snapshot();
        VehicleView {
            time_us: self.time_us(),
            pos_m: st.pos_m,
            vel_mps: st.vel_mps,
            yaw_rad: st.euler_rad.z,
            on_ground: snap.on_ground,
            crashed: snap.crashed,
            hover_thrust_n: self.hover_thrust_n,
            thrust_n: snap.u_cmd[0],
            nav: self.nav_view(),
            battery_warning: self.battery.state().warning,
            flight_time_left_s: self.battery.state().time_remaining_s,
        }
    }

    /// Store a plan file's mission, fence and rally items as if uploaded (`--mission`). Home
    /// stays the vehicle's (`--home-*`), not the plan's planned home.
    pub fn preload_plan(
        &mut self,
        plan: crate::plan::Plan,
    ) -> Result<(), crate::link::mission::PreloadError> {
        self.mission.preload(MissionType::Mission, plan.items)?;
        self.mission.preload(MissionType::Fence, plan.fence)?;
        self.mission.preload(MissionType::Rally, plan.rally)?;
        self.sync_mission();
        Ok(())
    }

    /// Hand the mission protocol's events (upload done, cleared, set current) to the autopilot.
    fn sync_mission(&mut self) {
        for e in self.mission.take_events() {
            match e {
                MissionEvent::Replaced {
                    mission_type: MissionType::Mission,
                    ..
                }
                | MissionEvent::Cleared {
                    mission_type: MissionType::Mission,
                } => {
                    self.autopilot
                        .load_mission(self.mission.mission(), &self.params);
                }
                MissionEvent::Replaced {
                    mission_type: MissionType::Fence,
                    ..
                }
                | MissionEvent::Cleared {
                    mission_type: MissionType::Fence,
                } => {
                    let _ = self
                        .autopilot
                        .load_fence(self.mission.items(MissionType::Fence));
                }
                MissionEvent::Replaced {
                    mission_type: MissionType::Rally,
                    ..
                }
                | MissionEvent::Cleared {
                    mission_type: MissionType::Rally,
                } => {
                    self.autopilot
                        .load_rally(self.mission.items(MissionType::Rally));
                }
                MissionEvent::SetCurrent { seq, reset_jumps } => {
                    self.autopilot.mission_set_current(seq, reset_jumps)
                }
                _ => {}
            }
        }
    }

    /// One tick: autopilot -> drive -> simulation step -> status.
    pub fn tick(&mut self) {
        self.sync_mission();
        let view = self.view();
        let dt = self.sim.dt_s();
        let request = self.autopilot.step(&view, &self.params, dt);
        self.drain_autopilot();
        if self.nav_source() == NavSource::Estimated {
            let measured = self.estimated_state();
            self.sim.set_measured_state(measured);
        }
        match request {
            DriveRequest::Idle => {
                self.sim.tick(Drive::Idle);
            }
            DriveRequest::Open(u) => {
                self.sim.tick(Drive::Open(u));
            }
            DriveRequest::Closed(r) => {
                self.start_schedule();
                self.sim.tick(Drive::Closed(&r));
            }
            DriveRequest::Attitude(t) => {
                self.start_schedule();
                self.sim.tick(Drive::Attitude(&t));
            }
        }
        let power_w = battery::electrical_power_w(
            &self.sim.rotor_speeds_radps(),
            self.sim.params().drag_coeff_nms2,
        );
        self.battery.step(power_w, dt);
        self.refresh_status();
    }

    /// The scenario's gusts and failures, from now.
    fn start_schedule(&mut self) {
        if let Some(w) = self.pending_wind.take() {
            let (wind0, gusts) = w.scaled();
            let _ = self.sim.schedule_wind(wind0, &gusts);
            if let Ok(f) = FailureSchedule::new(&self.pending_failures) {
                self.sim.schedule_failures(f);
            }
            self.pending_failures.clear();
        }
    }

    fn refresh_status(&mut self) {
        let st = *self.sim.state();
        let snap = self.sim.snapshot();
        let s = &mut self.status;
        s.time_us = self.sim.time().as_micros();
        s.armed = self.autopilot.armed();
        s.custom_mode = self.autopilot.mode().custom_mode();
        s.landed_state = self.autopilot.landed_state();
        s.crashed = snap.crashed;
        s.pos_ned_m = frames::nwu_to_ned(st.pos_m);
        s.vel_ned_mps = frames::nwu_to_ned(st.vel_mps);
        s.euler_ned_rad = frames::euler_paper_to_ned(st.euler_rad);
        s.rates_frd_radps = frames::rates_flu_to_frd(st.rates_radps);
        s.throttle = (snap.u_actual[0] / (2.0 * self.hover_thrust_n)).clamp(0.0, 1.0);
        s.wind_ned_mps = frames::nwu_to_ned(snap.wind_mps);
        s.wind_mean_ned_mps = frames::nwu_to_ned(snap.wind_mean_mps);
        s.d_true = snap.d_true;
        s.d_hat = snap.diag.d_hat;
        s.s_p = snap.diag.s_p;
        s.s_h = snap.diag.s_h;
        s.rotor_effectiveness = self.sim.rotor_effectiveness();
        s.ctl_type = snap.controller.ctl_type();
        let b = self.battery.state();
        s.battery_v = b.voltage_v;
        s.battery_a = b.current_a;
        s.battery_remaining = b.remaining;
        s.battery_used_mah = b.used_mah;
        s.battery_cells = self.battery.config().n_cells.min(14) as u8;
        s.battery_charge_state = b.warning.charge_state();
        s.battery_time_remaining_s = b.time_remaining_s.map_or(0, |t| t.min(1e6) as i32);
        let fence = self.autopilot.fence_status();
        s.fence = fence;
        s.failsafe = fence.failsafe_engaged;
        // Sensors (a feed at an unchanged time is a no-op), rotor outputs, the setpoint.
        self.sensors.feed(&Truth {
            time_us: s.time_us,
            pos_ned_m: s.pos_ned_m,
            vel_ned_mps: s.vel_ned_mps,
            euler_ned_rad: s.euler_ned_rad,
            rates_frd_radps: s.rates_frd_radps,
            home: s.home,
        });
        s.sensors = *self.sensors.outputs();
        s.nav = *self.nav.update(s.time_us, &s.sensors, &s.home);
        s.nav_known = true;
        for unit in SensorUnit::ALL {
            s.sensor_unhealthy[unit as usize] =
                !(s.sensors.failures.healthy(unit) && self.nav.sensor_fresh(unit, s.time_us));
        }
        s.rotor_speeds_radps = self.sim.rotor_speeds_radps();
        s.output_functions =
            crate::autopilot::actuators::OUTPUT_FUNCTION_PARAMS.map(|p| self.params.i(p));
        s.actuator_set = *self.autopilot.actuator_set();
        s.orbit = self.autopilot.orbit_status();
        s.rc = RcStatus {
            present: self.autopilot.manual_control_present(),
            sticks: self.autopilot.manual_sticks().map(|(k, _)| RcSticks {
                roll: k.roll,
                pitch: k.pitch,
                throttle: k.throttle,
                yaw: k.yaw,
                buttons: k.buttons,
            }),
        };
        let pp = self.sim.params();
        s.rotor_max_radps = self
            .sim
            .rotor_max_speed_radps()
            .unwrap_or_else(|| (2.0 * self.hover_thrust_n / (4.0 * pp.thrust_coeff_ns2)).sqrt());
        let r = &snap.reference;
        s.target = TargetStatus {
            pos_ned_m: frames::nwu_to_ned(r.pos_m),
            vel_ned_mps: frames::nwu_to_ned(r.vel_mps),
            acc_ned_mps2: frames::nwu_to_ned(r.acc_mps2),
            yaw_ned_rad: frames::yaw_paper_to_ned(r.yaw_rad),
            yaw_rate_ned_radps: frames::yaw_paper_to_ned(r.yaw_rate_radps),
            thrust: (snap.u_cmd[0] / (2.0 * self.hover_thrust_n)).clamp(0.0, 1.0),
            gravity_mps2: pp.gravity_mps2,
            attitude_level: snap.attitude_target.is_some(),
            attitude_q_ned: snap.attitude_target.and_then(|a| a.attitude).map(|q| {
                let (roll, pitch, yaw) = q.euler_angles();
                let e = frames::euler_paper_to_ned(Vector3::new(roll, pitch, yaw));
                frames::quaternion_from_euler_ned(e.x, e.y, e.z)
            }),
            body_rates_frd_radps: snap.attitude_target.map_or([None; 3], |a| {
                let [p, q, r] = a.body_rates_radps;
                let frd = frames::rates_flu_to_frd(Vector3::new(
                    p.unwrap_or(0.0),
                    q.unwrap_or(0.0),
                    r.unwrap_or(0.0),
                ));
                [p.map(|_| frd.x), q.map(|_| frd.y), r.map(|_| frd.z)]
            }),
        };
    }

    fn apply_rotors(&mut self) {
        let failed = self.autopilot.motor_failed();
        for rotor in 1..=4 {
            let lambda = match Param::motor_eff(rotor) {
                Some(p) if !failed[rotor - 1] => self.params.f(p),
                _ => 0.0,
            };
            self.sim.set_rotor_effectiveness(rotor, lambda);
        }
    }

    fn apply_gains(&mut self) -> Result<(), String> {
        let cfg = gain_table::apply(&self.params, self.sim.controller_config());
        self.sim.set_controller_config(cfg)
    }

    /// Apply the parameter `p` (already written) to the simulation.
    fn apply_param(&mut self, p: Param) -> Result<(), String> {
        use Param::*;
        match p {
            CtlType => {
                if let Some(kind) = ControllerKind::from_ctl_type(self.params.i(CtlType)) {
                    self.sim.set_controller(kind);
                }
            }
            _ if gain_table::is_gain(p) => {
                self.apply_gains()?;
            }
            SimWindN | SimWindE | SimWindD => {
                let ned = Vector3::new(
                    self.params.f(SimWindN),
                    self.params.f(SimWindE),
                    self.params.f(SimWindD),
                );
                self.sim
                    .set_mean_wind_target(frames::ned_to_nwu(ned), self.params.f(SimWindRamp));
            }
            SimTurbEn | SimTurbW20 | SimTurbSeed => {
                let seed = self.params.i(SimTurbSeed) as u32 as u64;
                self.sim.set_turbulence(
                    self.params.i(SimTurbEn) != 0,
                    self.params.f(SimTurbW20),
                    seed,
                );
            }
            SimDragEn => self.sim.set_drag(self.params.i(SimDragEn) != 0),
            Bat1Capacity | Bat1NCells | Bat1VCharged | Bat1VEmpty | Bat1RInternal | BatLowThr
            | BatCritThr | BatEmergenThr | SimBatMinPct | SimBatDrainF => {
                check_battery(&self.params)?;
                self.battery.set_config(battery_config(&self.params));
            }
            SimMot1Eff | SimMot2Eff | SimMot3Eff | SimMot4Eff => self.apply_rotors(),
            Ekf2HgtRef | Ekf2NoaidTout => {
                let g = self.sim.params().gravity_mps2;
                self.nav.configure(nav_config(&self.params, g));
            }
            _ if crate::sensors::params::is_sensor_param(p) => {
                let g = self.sim.params().gravity_mps2;
                self.sensors
                    .configure(SensorConfig::from_params(&self.params, g));
            }
            _ => {}
        }
        Ok(())
    }

    /// The status telemetry shows.
    pub fn status(&self) -> &VehicleStatus {
        &self.status
    }

    /// The parameter table.
    pub fn params(&self) -> &ParamTable {
        &self.params
    }

    /// The simulation (read-only): its last snapshot is the step just flown.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }
}

/// The estimator's configuration from the parameters.
fn nav_config(params: &ParamTable, gravity_mps2: f64) -> NavConfig {
    NavConfig {
        hgt_ref: HeightSource::from_hgt_ref(params.i(Param::Ekf2HgtRef)),
        noaid_timeout_us: u64::try_from(params.i(Param::Ekf2NoaidTout)).unwrap_or(5_000_000),
        gravity_mps2,
    }
}

impl VehicleApi for Vehicle {
    fn command(&mut self, cmd: VehicleCommand) -> CommandOutcome {
        self.sync_mission();
        let view = self.view();
        let outcome = self.autopilot.handle(cmd, &view, &self.params);
        self.drain_autopilot();
        self.refresh_status();
        outcome
    }

    fn params(&self) -> &ParamTable {
        &self.params
    }

    fn set_param(&mut self, p: Param, value: f64) -> Result<ParamValue, ParamError> {
        let old = self.params.get(p);
        let new = self.params.set(p, value)?;
        if let Err(reason) = self.apply_param(p) {
            let _ = self.params.set_initial(p, old.as_f64());
            let _ = self.apply_param(p);
            return Err(ParamError::Rejected {
                name: p.def().name,
                reason,
            });
        }
        self.refresh_status();
        Ok(new)
    }

    fn status(&self) -> &VehicleStatus {
        &self.status
    }

    fn mission(&self) -> &MissionProtocol {
        &self.mission
    }

    fn mission_mut(&mut self) -> &mut MissionProtocol {
        &mut self.mission
    }

    fn mission_progress(&self) -> (u16, MissionRunState, bool) {
        self.autopilot.mission_progress()
    }

    fn logs(&mut self) -> Option<&mut dyn LogSource> {
        self.logs.as_mut().map(|l| l as &mut dyn LogSource)
    }
}

#[cfg(test)]
impl Vehicle {
    /// Arm and take off to MIS_TAKEOFF_ALT, as the tests' flights start.
    fn arm_and_take_off(&mut self) {
        self.command(VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        });
        self.command(VehicleCommand::Takeoff {
            alt_m: None,
            yaw_ned_rad: None,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::{FlightMode, LandedState};

    fn fly(v: &mut Vehicle, seconds: f64) {
        for _ in 0..(seconds / v.dt_s()).round() as usize {
            v.tick();
        }
    }

    #[test]
    fn takes_off_to_10_m_holds_and_lands_in_the_real_simulation() {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        fly(&mut v, 0.5);
        assert_eq!(v.status().landed_state, LandedState::OnGround);
        assert!(v.status().pos_ned_m.norm() < 1e-6);
        assert!(v.set_param(Param::MisTakeoffAlt, 10.0).is_ok());
        assert_eq!(
            v.command(VehicleCommand::ArmDisarm {
                arm: true,
                force: false
            })
            .result,
            crate::autopilot::CommandResult::Accepted
        );
        v.command(VehicleCommand::Takeoff {
            alt_m: None,
            yaw_ned_rad: None,
        });
        fly(&mut v, 16.0);
        let z = -v.status().pos_ned_m.z;
        assert!((z - 10.0).abs() < 0.1, "altitude {z}");
        assert_eq!(v.autopilot().mode(), FlightMode::Hold);
        assert!(v.status().pos_ned_m.xy().norm() < 0.1);
        v.command(VehicleCommand::Land { yaw_ned_rad: None });
        fly(&mut v, 25.0);
        assert_eq!(v.status().landed_state, LandedState::OnGround);
        assert!(!v.status().armed);
        assert!(!v.status().crashed);
    }

    /// The attitude sliding-mode law flies the whole flight when CTL_TYPE selects it before
    /// arming: spool-up, lift-off, climb, hold, landing, with the live rotor limits and lag.
    #[test]
    fn att_smc_takes_off_holds_and_lands() {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(v.set_param(Param::CtlType, 4.0).is_ok());
        assert!(v.set_param(Param::MisTakeoffAlt, 10.0).is_ok());
        v.arm_and_take_off();
        fly(&mut v, 16.0);
        assert_eq!(v.status().ctl_type, 4);
        let z = -v.status().pos_ned_m.z;
        assert!((z - 10.0).abs() < 0.1, "altitude {z}");
        assert_eq!(v.autopilot().mode(), FlightMode::Hold);
        assert!(v.status().pos_ned_m.xy().norm() < 0.1);
        v.command(VehicleCommand::Land { yaw_ned_rad: None });
        fly(&mut v, 25.0);
        assert_eq!(v.status().landed_state, LandedState::OnGround);
        assert!(!v.status().armed);
        assert!(!v.status().crashed);
    }

    /// With a rotor off the vehicle cannot lift: the takeoff says so and lands (disarms) instead
    /// of reporting "engaged" and "complete" while sitting on the ground.
    #[test]
    fn a_takeoff_that_cannot_lift_off_says_so_and_lands() {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        v.command(VehicleCommand::InjectFailure {
            unit: 101,
            failure_type: 1,
            instance: 1,
        });
        v.arm_and_take_off();
        let mut texts = Vec::new();
        for _ in 0..30 {
            fly(&mut v, 1.0);
            texts.extend(v.take_events().texts().map(|(_, t)| t));
        }
        assert!(v.status().pos_ned_m.z > -0.2, "{:?}", v.status().pos_ned_m);
        assert!(
            texts
                .iter()
                .any(|t| t.contains("no lift-off in the spool-up"))
                && texts.iter().any(|t| t.starts_with("Takeoff failed")),
            "{texts:?}"
        );
        assert!(
            !texts.iter().any(|t| t.starts_with("Takeoff complete")),
            "{texts:?}"
        );
        assert!(!v.status().armed, "landed and disarmed: {texts:?}");
    }

    /// Brought down in Offboard by a velocity setpoint (how offboard programs often end a
    /// flight): the land detector sees the landing in the real simulation, as in every mode, and
    /// COM_DISARM_LAND disarms, as on PX4. Before it, the vehicle sat on the ground armed.
    #[test]
    fn an_offboard_velocity_descent_lands_and_disarms_in_the_real_simulation() {
        use crate::autopilot::CommandResult;
        use crate::autopilot::command::{OffboardFrame, OffboardSetpoint};
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(v.set_param(Param::MisTakeoffAlt, 3.0).is_ok());
        v.arm_and_take_off();
        fly(&mut v, 10.0);
        assert!(
            (-v.status().pos_ned_m.z - 3.0).abs() < 0.1,
            "{:?}",
            v.status().pos_ned_m
        );
        let down = VehicleCommand::Offboard(OffboardSetpoint {
            frame: OffboardFrame::LocalNed,
            position: None,
            velocity_ned_mps: Some(Vector3::new(0.0, 0.0, 0.7)),
            yaw_ned_rad: None,
            yaw_rate_ned_radps: None,
        });
        v.command(down);
        let o = v.command(VehicleCommand::SetMode { main: 6, sub: 0 });
        assert_eq!(o.result, CommandResult::Accepted, "{o:?}");
        let _ = v.take_events();
        let mut texts = Vec::new();
        let mut landed_at_s = None;
        for k in 0..300 {
            // The setpoint stream at 20 Hz, for 15 s.
            v.command(down);
            fly(&mut v, 0.05);
            texts.extend(v.take_events().texts().map(|(_, t)| t));
            if landed_at_s.is_none() && v.status().landed_state == LandedState::OnGround {
                landed_at_s = Some(k as f64 * 0.05);
            }
        }
        assert!(
            texts.contains(&"Landing detected") && texts.contains(&"Landed: disarmed"),
            "{texts:?}"
        );
        assert!(!v.status().armed && !v.status().crashed);
        assert_eq!(v.autopilot().mode(), FlightMode::Offboard);
        assert!(
            v.status().pos_ned_m.z.abs() < 1e-6,
            "{:?}",
            v.status().pos_ned_m
        );
        // 3 m at 0.7 m/s after the reference's jerk-limited start: landed within 10 s.
        assert!(landed_at_s.is_some_and(|t| t < 10.0), "{landed_at_s:?}");
    }

    #[test]
    fn sim_parameters_reach_the_simulation() {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(v.set_param(Param::SimMot2Eff, 0.5).is_ok());
        assert_eq!(v.sim.rotor_effectiveness(), [1.0, 0.5, 1.0, 1.0]);
        v.command(VehicleCommand::InjectFailure {
            unit: 101,
            failure_type: 1,
            instance: 1,
        });
        assert_eq!(v.sim.rotor_effectiveness(), [0.0, 0.5, 1.0, 1.0]);
        v.command(VehicleCommand::InjectFailure {
            unit: 101,
            failure_type: 0,
            instance: 0,
        });
        assert_eq!(v.sim.rotor_effectiveness(), [1.0, 0.5, 1.0, 1.0]);
        assert!(v.set_param(Param::SimWindRamp, 0.0).is_ok());
        assert!(v.set_param(Param::SimWindE, 12.0).is_ok());
        fly(&mut v, 0.01);
        assert!(
            (v.status().wind_mean_ned_mps - Vector3::new(0.0, 12.0, 0.0)).norm() < 1e-9,
            "{:?}",
            v.status().wind_mean_ned_mps
        );
        assert!(v.set_param(Param::CtlType, 2.0).is_ok());
        fly(&mut v, 0.01);
        assert_eq!(v.status().ctl_type, 2);
        // Gains that make the sliding surface non-Hurwitz are refused and rolled back.
        let r = v.set_param(Param::CtlC3, 0.0);
        assert!(matches!(r, Err(ParamError::Rejected { .. })), "{r:?}");
        assert_eq!(v.params().f(Param::CtlC3), 6.0);
    }
}

/// The gain table's binding through the live vehicle (the table's own tests are in
/// `autopilot/gain_table.rs`).
#[cfg(test)]
mod gain_params {
    use super::*;
    use crate::control::Gains;

    fn vehicle(scenario: Option<&str>) -> Vehicle {
        let scn = scenario.map(|text| {
            Scenario::parse(text, std::path::Path::new("inline.toml"))
                .unwrap_or_else(|e| panic!("{e}"))
        });
        Vehicle::new(scn.as_ref(), &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_dofl_gain_set_live_reaches_the_dofl_law_only_and_a_bad_one_is_rolled_back() {
        let mut v = vehicle(None);
        assert_eq!(v.set_param(Param::DoflKP, 3.0), Ok(ParamValue::Real(3.0)));
        let cfg = *v.sim.controller_config();
        assert_eq!(cfg.dofl.k_p, 3.0);
        assert_eq!(cfg.chadc, Gains::paper_chadc(), "CHADC gains untouched");
        // c2 c3 > c1 fails: refused with the reason, the old value kept.
        let r = v.set_param(Param::DoflC1, 100.0);
        assert!(matches!(r, Err(ParamError::Rejected { .. })), "{r:?}");
        assert_eq!(v.params().f(Param::DoflC1), 8.0);
        assert_eq!(v.sim.controller_config().dofl.c1, 8.0);
    }

    #[test]
    fn a_scenario_s_dofl_gains_become_the_parameters() {
        let v = vehicle(Some(
            "[controller.dofl]\nc_h = 2.0\nk_h = 2.0\nk_hs = 0.0\nc1 = 8.0\nc2 = 12.0\nc3 = 6.0\nk_p = 4.5\nk_ps = 0.0\nl_d = [2.0, 1.0, 1.0, 1.0, 3.0]\n",
        ));
        assert_eq!(v.params().f(Param::DoflKP), 4.5);
        assert_eq!(v.params().f(Param::DoflLd1), 2.0);
        assert_eq!(v.params().f(Param::DoflLd5), 3.0);
        assert_eq!(
            v.params().f(Param::CtlKP),
            5.0,
            "CHADC's k_p keeps the paper's"
        );
    }
}

#[cfg(test)]
mod acceptance {
    use super::*;

    /// Hover at 10 m, then the paper's strongest mean wind (-12, -12, -4) m/s paper frame =
    /// NED (-12, 12, 4) over a 20 s ramp, plus rotor 1 at 95 %. Returns the max position error
    /// over the last `window_s` seconds.
    fn gust_error(ctl_type: f64, settle_s: f64, window_s: f64) -> f64 {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(v.set_param(Param::MisTakeoffAlt, 10.0).is_ok());
        v.arm_and_take_off();
        let steps = |s: f64| (s / 0.001).round() as usize;
        for _ in 0..steps(15.0) {
            v.tick();
        }
        assert!(v.set_param(Param::CtlType, ctl_type).is_ok());
        for (p, x) in [
            (Param::SimWindRamp, 20.0),
            (Param::SimWindN, -12.0),
            (Param::SimWindE, 12.0),
            (Param::SimWindD, 4.0),
            (Param::SimMot1Eff, 0.95),
        ] {
            assert!(v.set_param(p, x).is_ok());
        }
        for _ in 0..steps(20.0 + settle_s) {
            v.tick();
        }
        let target = Vector3::new(0.0, 0.0, -10.0);
        let mut worst: f64 = 0.0;
        for _ in 0..steps(window_s) {
            v.tick();
            worst = worst.max((v.status().pos_ned_m - target).norm());
        }
        worst
    }

    #[test]
    fn chadc_sat_holds_the_strongest_gust_within_0_3_m_and_smc_does_not() {
        let chadc = gust_error(0.0, 10.0, 20.0);
        eprintln!("max error after the gust: CHADC-sat {chadc:.3} m");
        assert!(chadc < 0.3, "CHADC-sat error {chadc} m");
        let smc = gust_error(2.0, 10.0, 20.0);
        eprintln!("max error after the gust: SMC {smc:.3} m");
        assert!(smc > 1.0, "SMC error {smc} m");
    }

    /// CTL_TYPE selects the attitude sliding-mode law live, with the live rotor limits and lag:
    /// it takes over the hover and holds the same gust and failure as CHADC sat does.
    #[test]
    fn att_smc_selected_live_holds_the_strongest_gust_within_0_3_m() {
        let att = gust_error(4.0, 10.0, 20.0);
        eprintln!("max error after the gust: Att-SMC {att:.3} m");
        assert!(att < 0.3, "Att-SMC error {att} m");
    }
}

#[cfg(test)]
mod scenario_schedule {
    use super::*;

    #[test]
    fn a_scenario_gust_schedule_starts_at_the_first_takeoff() {
        let text = "[wind]\nmean_mps = [-6.0, -6.0, -2.0]\n";
        let scn = Scenario::parse(text, std::path::Path::new("inline.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
        let mut v =
            Vehicle::new(Some(&scn), &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        for _ in 0..2000 {
            v.tick();
        }
        assert_eq!(
            v.status().wind_mean_ned_mps,
            Vector3::zeros(),
            "calm until takeoff"
        );
        v.arm_and_take_off();
        // Spool-up (1 s) and lift-off to 5 cm, then the controller engages.
        for _ in 0..1600 {
            v.tick();
        }
        // Paper (-6, -6, -2) NWU is NED (-6, 6, 2).
        assert!(
            (v.status().wind_mean_ned_mps - Vector3::new(-6.0, 6.0, 2.0)).norm() < 1e-9,
            "{:?}",
            v.status().wind_mean_ned_mps
        );
    }
}

#[cfg(test)]
mod mission_flight {
    use super::*;
    use crate::autopilot::{CommandResult, FlightMode};
    use crate::plan::MissionItem;

    fn item(command: u16, north_m: f64, alt: f32) -> MissionItem {
        crate::testutil::item_at(command, north_m, 0.0, alt, [0.0, 0.0, 0.0, f32::NAN])
    }

    #[test]
    fn a_preloaded_mission_takes_off_flies_and_lands() {
        let mut v = Vehicle::new(None, &VehicleConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let items = vec![item(22, 0.0, 8.0), item(16, 12.0, 8.0), item(21, 12.0, 0.0)];
        v.mission
            .preload(MissionType::Mission, items)
            .unwrap_or_else(|e| panic!("{e}"));
        // QGC's Start Mission: the mode first (disarmed), then arm.
        let o = v.command(VehicleCommand::SetFlightMode(FlightMode::Mission));
        assert_eq!(o.result, CommandResult::Accepted, "{o:?}");
        for _ in 0..500 {
            v.tick();
        }
        assert_eq!(
            -v.status().pos_ned_m.z,
            0.0,
            "disarmed: still on the ground"
        );
        assert_eq!(
            v.command(VehicleCommand::ArmDisarm {
                arm: true,
                force: false
            })
            .result,
            CommandResult::Accepted
        );
        let mut max_alt: f64 = 0.0;
        for _ in 0..60_000 {
            v.tick();
            max_alt = max_alt.max(-v.status().pos_ned_m.z);
        }
        assert!((max_alt - 8.0).abs() < 0.3, "{max_alt}");
        let p = v.status().pos_ned_m;
        assert!((p - Vector3::new(12.0, 0.0, 0.0)).norm() < 0.3, "{p:?}");
        assert!(!v.status().armed);
        assert_eq!(
            v.autopilot().mission_progress().1,
            MissionRunState::Complete
        );
    }
}
