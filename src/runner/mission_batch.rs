//! A flight plan flown headless: the live vehicle's autopilot and mission executor, stepped
//! without sockets as fast as the machine allows, through the scenario's disturbances. Reports
//! the tracking error `|| p - p_d ||` (position against the smooth reference the controller is
//! given) per leg, a leg ending at each MISSION_ITEM_REACHED.

use std::time::Instant;

use serde::Serialize;

use super::config::VehicleConfig;
use crate::autopilot::mission_exec::{ExecEvent, MissionRunState};
use crate::autopilot::{CommandResult, FlightMode, LandedState, VehicleCommand};
use crate::config::{ConfigError, Scenario};
use crate::link::VehicleApi;
use crate::report::Recording;
use crate::runner::batch::{
    BatchOptions, BatchResult, MetricsAcc, RunError, StepSink, prepare, record_every,
};
use crate::runner::vehicle::Vehicle;

/// Tracking along one leg of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LegMetrics {
    /// The leg ends when this item is reached.
    pub to_seq: u16,
    /// Whether it was: false for the leg still being flown when the run ended (a stalled plan).
    pub reached: bool,
    /// The leg's start and end (s since the vehicle started).
    pub t_start_s: f64,
    pub t_end_s: f64,
    /// `max || p - p_d ||` over the leg (m), closed-loop steps only.
    pub max_tracking_error_m: f64,
    /// RMS of the same (m).
    pub rms_tracking_error_m: f64,
}

/// The mission part of a headless run's result.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct MissionReport {
    /// The plan file.
    pub file: String,
    /// Items in the plan.
    pub items: usize,
    /// The executor reported the mission complete.
    pub completed: bool,
    /// Landed and disarmed at the end.
    pub landed: bool,
    /// When the mission completed (s), if it did.
    pub completed_at_s: Option<f64>,
    pub legs: Vec<LegMetrics>,
}

struct LegAcc {
    t_start_s: f64,
    max: f64,
    sum_sq: f64,
    n: u64,
}

impl LegAcc {
    fn new(t: f64) -> Self {
        LegAcc {
            t_start_s: t,
            max: 0.0,
            sum_sq: 0.0,
            n: 0,
        }
    }
    fn close(&self, to_seq: u16, reached: bool, t_end_s: f64) -> LegMetrics {
        LegMetrics {
            to_seq,
            reached,
            t_start_s: self.t_start_s,
            t_end_s,
            max_tracking_error_m: self.max,
            rms_tracking_error_m: if self.n > 0 {
                (self.sum_sq / self.n as f64).sqrt()
            } else {
                0.0
            },
        }
    }
}

fn err(scenario: &Scenario, message: String) -> ConfigError {
    ConfigError::Invalid {
        path: scenario
            .source
            .clone()
            .unwrap_or_else(|| "<scenario>".into()),
        message,
    }
}

/// Fly the scenario's mission to its end (landed and disarmed, or Hold after the last item), or
/// until `run.duration_s`.
pub fn run(
    scenario: &Scenario,
    opts: &BatchOptions,
    progress: impl FnMut(f64),
) -> Result<(BatchResult, MissionReport), ConfigError> {
    run_with(scenario, opts, &mut (), progress).map_err(|e| match e {
        RunError::Config(c) => c,
        // The empty sink never fails.
        RunError::Sink(io) => err(scenario, io.to_string()),
    })
}

/// [`run`], giving every step's snapshot to `sink` as it is produced.
pub fn run_with(
    scenario: &Scenario,
    opts: &BatchOptions,
    mut sink: impl StepSink,
    mut progress: impl FnMut(f64),
) -> Result<(BatchResult, MissionReport), RunError> {
    let s = prepare(scenario, opts);
    super::batch::check_bounds(&s, opts).map_err(|m| err(&s, m))?;
    let path = s
        .mission_path()
        .ok_or_else(|| err(&s, "the scenario has no [mission]".into()))?;
    let plan = crate::plan::load(&path).map_err(|e| err(&s, e.to_string()))?;
    let config = VehicleConfig {
        home: plan.home.unwrap_or_default(),
        ..VehicleConfig::default()
    };
    let mut v = Vehicle::new(Some(&s), &config)?;
    // `[nav]`: what the flight code flies on (the live vehicle's default is the estimate; a
    // headless run flies on the truth unless its scenario says `estimated`), with the height
    // reference (both range-checked by the scenario's validation).
    let nav_src = s.nav.source.to_param();
    let _ = v.set_param(crate::autopilot::Param::SimNavSrc, nav_src);
    let _ = v.set_param(
        crate::autopilot::Param::Ekf2HgtRef,
        f64::from(s.nav.hgt_ref),
    );
    let n_items = plan.items.len();
    v.preload_plan(plan)
        .map_err(|e| err(&s, format!("{}: {e}", path.display())))?;
    for cmd in [
        VehicleCommand::SetFlightMode(FlightMode::Mission),
        VehicleCommand::ArmDisarm {
            arm: true,
            force: false,
        },
    ] {
        let o = v.command(cmd);
        if o.result != CommandResult::Accepted {
            return Err(err(&s, format!("{cmd:?} refused: {:?}", o.reason)).into());
        }
    }
    let dt = s.run.dt_s;
    let steps = super::batch::steps_of(&s);
    let record_every = record_every(opts.record_rate_hz, dt);
    let mut recording = Recording::with_capacity(
        steps
            .checked_div(record_every)
            .map_or(0, |n| n as usize + 1)
            // Bounded by check_bounds; grown as rows come (a run may stop early).
            .min(4096),
    );
    let mut report = MissionReport {
        file: path.display().to_string(),
        items: n_items,
        ..Default::default()
    };
    let mut metrics = MetricsAcc::new(s.run.steady_state_from_s);
    let mut leg = LegAcc::new(0.0);
    let progress_every = (steps / 100).max(1);
    let start = Instant::now();
    let mut taken = 0u64;
    for k in 0..steps {
        v.tick();
        taken += 1;
        let snap = *v.sim().snapshot();
        let t = snap.time.as_secs_f64();
        if let Some(e) = metrics.step(&snap) {
            leg.max = leg.max.max(e);
            leg.sum_sq += e * e;
            leg.n += 1;
        }
        for e in v.take_events().mission() {
            match e {
                ExecEvent::Reached(seq) => {
                    report.legs.push(leg.close(seq, true, t));
                    leg = LegAcc::new(t);
                }
                ExecEvent::Completed(_) => {
                    report.completed = true;
                    report.completed_at_s = Some(t);
                }
                _ => {}
            }
        }
        sink.step(&snap).map_err(RunError::Sink)?;
        if record_every > 0 && k % record_every == 0 {
            recording.push(&snap);
        }
        if k % progress_every == 0 {
            progress(k as f64 / steps as f64);
        }
        if !snap.state.is_finite() || snap.crashed {
            metrics.fail();
            break;
        }
        let st = v.status();
        let done_landed = report.completed && !st.armed && st.landed_state == LandedState::OnGround;
        let done_hold = report.completed
            && v.autopilot().mode() == FlightMode::Hold
            && v.autopilot().mission_progress().1 == MissionRunState::Complete;
        if done_landed || (done_hold && t > report.completed_at_s.unwrap_or(t) + 5.0) {
            report.landed = done_landed;
            break;
        }
    }
    sink.finish().map_err(RunError::Sink)?;
    let wall_s = start.elapsed().as_secs_f64();
    progress(1.0);
    if !report.completed && leg.n > 0 {
        // The plan stalled (or ran out of time) on this leg: report it too.
        let seq = v.autopilot().mission_progress().0;
        report.legs.push(leg.close(seq, false, taken as f64 * dt));
    }
    let mut m = metrics.finish();
    m.ok &= report.completed;
    let mut s_out = s.clone();
    s_out.run.duration_s = taken as f64 * dt;
    let result = BatchResult {
        controller: s.controller.kind,
        seed: s.run.seed,
        steps: taken,
        wall_s,
        metrics: m,
        recording,
        nav: None,
        scenario: s_out,
    };
    Ok((result, report))
}
