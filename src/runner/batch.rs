//! Headless batch runs: a scenario flown as fast as the machine allows, with the paper's
//! steady-state metric (docs/design.md 2.12). Every step's snapshot goes to a [`StepSink`] as it
//! is produced (a CSV or Parquet writer, figure envelopes), so memory stays bounded at any
//! duration; a [`Recording`] in memory is kept only when asked for (`record_rate_hz`).

use std::time::Instant;

use crate::config::{ConfigError, Scenario};
use crate::control::ControllerKind;
use crate::report::Recording;
use crate::sim::{Drive, Sim, Snapshot};
use crate::time::SimTime;

/// Takes every step's snapshot of a headless run, in time order, as it is produced.
pub trait StepSink {
    /// One step.
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()>;
    /// The run has ended (flush what is buffered).
    fn finish(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// No sink.
impl StepSink for () {
    fn step(&mut self, _: &Snapshot) -> std::io::Result<()> {
        Ok(())
    }
}

impl<T: StepSink + ?Sized> StepSink for &mut T {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        (**self).step(snap)
    }
    fn finish(&mut self) -> std::io::Result<()> {
        (**self).finish()
    }
}

impl<T: StepSink> StepSink for Option<T> {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        self.as_mut().map_or(Ok(()), |s| s.step(snap))
    }
    fn finish(&mut self) -> std::io::Result<()> {
        self.as_mut().map_or(Ok(()), |s| s.finish())
    }
}

impl<A: StepSink, B: StepSink> StepSink for (A, B) {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        self.0.step(snap)?;
        self.1.step(snap)
    }
    fn finish(&mut self) -> std::io::Result<()> {
        self.0.finish()?;
        self.1.finish()
    }
}

/// Why a headless run could not run to its end.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A sink could not write (the message names the file).
    #[error("{0}")]
    Sink(std::io::Error),
}

/// Options of one headless run.
#[derive(Debug, Clone)]
pub struct BatchOptions {
    /// Override the scenario's controller.
    pub controller: Option<ControllerKind>,
    /// Override the scenario's seed (the turbulence's too, unless the file fixes it).
    pub seed: Option<u64>,
    /// Rate (Hz) of the in-memory [`Recording`] in the result; 0 keeps none (a [`StepSink`]
    /// sees every step either way).
    pub record_rate_hz: f64,
}

impl Default for BatchOptions {
    fn default() -> Self {
        BatchOptions {
            controller: None,
            seed: None,
            record_rate_hz: 100.0,
        }
    }
}

/// The paper's metric and a few companions, all sampled every step.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Metrics {
    /// `max || p - p_d ||_2` over `t >= steady_state_from_s` (m).
    pub max_pos_error_norm_m: f64,
    /// Start of the steady-state window (s).
    pub steady_state_from_s: f64,
    /// RMS of `|| p - p_d ||` over the same window (m).
    pub rms_pos_error_norm_m: f64,
    /// Largest `|phi|`, `|theta|` over the whole run (rad).
    pub max_tilt_rad: f64,
    /// Largest `|psi - psi_d|` over the window (rad).
    pub max_heading_error_rad: f64,
    /// Steps on which the controller refused (singular).
    pub control_errors: u64,
    /// Whether the run stayed under control: finite, airborne (not crashed), never singular, and
    /// never tilted to 90 degrees.
    pub ok: bool,
}

/// [`Metrics`] accumulated step by step, the same way for scenario and mission runs.
#[derive(Debug, Clone)]
pub struct MetricsAcc {
    m: Metrics,
    from: SimTime,
    sum_sq: f64,
    n_window: u64,
}

impl MetricsAcc {
    /// Nothing seen yet; the window opens at `steady_state_from_s`.
    pub fn new(steady_state_from_s: f64) -> Self {
        MetricsAcc {
            m: Metrics {
                steady_state_from_s,
                ok: true,
                ..Default::default()
            },
            from: SimTime::from_secs_f64(steady_state_from_s),
            sum_sq: 0.0,
            n_window: 0,
        }
    }

    /// Take one step's snapshot; returns its position error norm (m) when the controller flew
    /// it (open-loop spool-up steps count for nothing but singular steps).
    pub fn step(&mut self, snap: &Snapshot) -> Option<f64> {
        let m = &mut self.m;
        if snap.control_error.is_some() {
            m.control_errors += 1;
        }
        if !snap.closed_loop {
            return None;
        }
        let e = (snap.state.pos_m - snap.reference.pos_m).norm();
        if snap.time >= self.from {
            m.max_pos_error_norm_m = m.max_pos_error_norm_m.max(e);
            self.sum_sq += e * e;
            self.n_window += 1;
            m.max_heading_error_rad = m
                .max_heading_error_rad
                .max((snap.state.euler_rad.z - snap.reference.yaw_rad).abs());
        }
        m.max_tilt_rad = m
            .max_tilt_rad
            .max(snap.state.euler_rad.x.abs())
            .max(snap.state.euler_rad.y.abs());
        Some(e)
    }

    /// The run ended badly (diverged, crashed).
    pub fn fail(&mut self) {
        self.m.ok = false;
    }

    /// The metrics, with `ok` judged over the whole run.
    pub fn finish(self) -> Metrics {
        let mut m = self.m;
        m.rms_pos_error_norm_m = if self.n_window > 0 {
            (self.sum_sq / self.n_window as f64).sqrt()
        } else {
            f64::NAN
        };
        m.ok &= self.n_window > 0
            && m.max_pos_error_norm_m.is_finite()
            && m.control_errors == 0
            && m.max_tilt_rad < std::f64::consts::FRAC_PI_2;
        m
    }
}

/// The navigation layer's part of a headless run with `[nav]` or `[[sensor_failure]]`: the
/// metric on what the controller believed beside the metric on the truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NavReport {
    /// What the controller flew on.
    pub source: crate::nav::NavSource,
    /// The same metrics with the estimated state in place of the true one (`|| p_hat - p_d ||`).
    pub metrics_on_estimate: Metrics,
    /// Largest and RMS `|| p_hat - p ||` over the steady-state window (m).
    pub max_estimation_error_m: f64,
    /// RMS estimation error over the window (m).
    pub rms_estimation_error_m: f64,
}

/// [`NavReport`] accumulated step by step.
struct NavAcc {
    rig: crate::nav::headless::NavRig,
    metrics: MetricsAcc,
    from: SimTime,
    max_err: f64,
    sum_sq: f64,
    n: u64,
}

impl NavAcc {
    fn new(s: &Scenario, sim: &Sim) -> Option<Self> {
        if s.nav.is_default() && s.sensor_failure.is_empty() {
            return None;
        }
        Some(NavAcc {
            rig: crate::nav::headless::NavRig::new(&s.nav, &s.sensor_failure, s.run.seed, sim),
            metrics: MetricsAcc::new(s.run.steady_state_from_s),
            from: SimTime::from_secs_f64(s.run.steady_state_from_s),
            max_err: 0.0,
            sum_sq: 0.0,
            n: 0,
        })
    }

    /// The estimate the next tick starts from, handed to the controller when it flies on it.
    fn before(&mut self, sim: &mut Sim) -> crate::plant::PlantState {
        self.rig.before_tick(sim);
        self.rig.estimate_paper()
    }

    fn after(&mut self, sim: &Sim, snap: &Snapshot, estimate: crate::plant::PlantState) {
        self.metrics.step(&Snapshot {
            state: estimate,
            ..*snap
        });
        let e = (estimate.pos_m - snap.state.pos_m).norm();
        if snap.time >= self.from {
            self.max_err = self.max_err.max(e);
            self.sum_sq += e * e;
            self.n += 1;
        }
        self.rig.after_tick(sim);
    }

    fn finish(self) -> NavReport {
        NavReport {
            source: self.rig.source(),
            metrics_on_estimate: self.metrics.finish(),
            max_estimation_error_m: self.max_err,
            rms_estimation_error_m: if self.n > 0 {
                (self.sum_sq / self.n as f64).sqrt()
            } else {
                f64::NAN
            },
        }
    }
}

/// The result of a headless run.
pub struct BatchResult {
    pub scenario: Scenario,
    pub controller: ControllerKind,
    pub seed: u64,
    pub steps: u64,
    /// Wall time of the simulation loop only (s).
    pub wall_s: f64,
    pub metrics: Metrics,
    /// The rows kept in memory at `BatchOptions::record_rate_hz` (empty when it is 0).
    pub recording: Recording,
    /// The navigation layer's report, when the scenario has `[nav]` or sensor failures.
    pub nav: Option<NavReport>,
}

impl BatchResult {
    /// Simulated seconds per wall second.
    pub fn realtime_factor(&self) -> f64 {
        self.scenario.run.duration_s / self.wall_s.max(1e-12)
    }
}

/// Steps between recorded rows for a recording rate (Hz) at step `dt_s`: the nearest whole
/// number, at least 1 (so a rate that is not a whole number of steps is rounded); 0 records
/// nothing.
pub fn record_every(record_rate_hz: f64, dt_s: f64) -> u64 {
    if record_rate_hz > 0.0 {
        ((1.0 / record_rate_hz) / dt_s).round().max(1.0) as u64
    } else {
        0
    }
}

/// The most steps a headless run takes: `run.duration_s`'s upper end (1e7 s) at the default 1 ms
/// step. Finer steps over the full duration would run for months; they are refused.
pub const MAX_STEPS: u64 = 10_000_000_000;
/// The most rows a [`Recording`] in memory may hold (a [`crate::sim::Snapshot`] is about 600
/// bytes: about 120 MB). Longer recordings are refused; a [`StepSink`] streams any length.
pub const MAX_RECORDED_ROWS: u64 = 200_000;

/// Steps a run of `s` takes.
pub fn steps_of(s: &Scenario) -> u64 {
    (s.run.duration_s / s.run.dt_s).round() as u64
}

/// Refuse a run whose time or memory would not be bounded: more than [`MAX_STEPS`] steps, no
/// step at all, or an in-memory recording of more than [`MAX_RECORDED_ROWS`] rows. The message
/// names the fields (the scenario's, or `record_rate_hz`). Memory otherwise does not depend on
/// the duration: every step streams through the sinks.
pub fn check_bounds(s: &Scenario, opts: &BatchOptions) -> Result<(), String> {
    let steps = steps_of(s);
    if steps == 0 {
        return Err(format!(
            "run.duration_s ({} s) is shorter than one step of run.dt_s ({} s)",
            s.run.duration_s, s.run.dt_s
        ));
    }
    if steps > MAX_STEPS {
        return Err(format!(
            "run.duration_s / run.dt_s is {steps} steps ({} s at {} s), more than the {MAX_STEPS} a run may take: a shorter run.duration_s or a longer run.dt_s",
            s.run.duration_s, s.run.dt_s
        ));
    }
    let every = record_every(opts.record_rate_hz, s.run.dt_s);
    let rows = steps.checked_div(every).map_or(0, |n| n + 1);
    if rows > MAX_RECORDED_ROWS {
        return Err(format!(
            "record_rate_hz {} Hz over run.duration_s {} s would keep {rows} rows in memory, more than {MAX_RECORDED_ROWS}: lower record_rate_hz (0 keeps none) and stream the steps to a StepSink (a CSV) instead",
            opts.record_rate_hz, s.run.duration_s
        ));
    }
    Ok(())
}

/// Apply the options to a scenario.
pub fn prepare(scenario: &Scenario, opts: &BatchOptions) -> Scenario {
    let mut s = scenario.clone();
    if let Some(k) = opts.controller {
        s.controller.kind = k;
    }
    if let Some(seed) = opts.seed {
        s.run.seed = seed;
    }
    s
}

/// Fly `scenario` headless to its end. `progress` is called about 100 times with the fraction done.
pub fn run(
    scenario: &Scenario,
    opts: &BatchOptions,
    progress: impl FnMut(f64),
) -> Result<BatchResult, ConfigError> {
    run_with(scenario, opts, &mut (), progress).map_err(|e| match e {
        RunError::Config(c) => c,
        // The empty sink never fails.
        RunError::Sink(io) => ConfigError::Invalid {
            path: scenario.source.clone().unwrap_or_default(),
            message: io.to_string(),
        },
    })
}

/// [`run`], giving every step's snapshot to `sink` as it is produced.
pub fn run_with(
    scenario: &Scenario,
    opts: &BatchOptions,
    mut sink: impl StepSink,
    mut progress: impl FnMut(f64),
) -> Result<BatchResult, RunError> {
    let s = prepare(scenario, opts);
    check_bounds(&s, opts).map_err(|message| ConfigError::Invalid {
        path: s.source.clone().unwrap_or_default(),
        message,
    })?;
    let mut sim = Sim::new(&s)?;
    let reference = *sim.snapshot();
    let reference = reference.reference;
    let steps = steps_of(&s);
    let record_every = record_every(opts.record_rate_hz, s.run.dt_s);
    let mut recording = Recording::with_capacity(
        steps
            .checked_div(record_every)
            .map_or(0, |n| n as usize + 1)
            // Bounded by check_bounds; grown as rows come (a run may stop early).
            .min(4096),
    );
    let mut metrics = MetricsAcc::new(s.run.steady_state_from_s);
    let progress_every = (steps / 100).max(1);
    let start = Instant::now();
    let mut nav = NavAcc::new(&s, &sim);
    for k in 0..steps {
        let estimate = nav.as_mut().map(|n| n.before(&mut sim));
        let snap = sim.tick(Drive::Closed(&reference));
        metrics.step(snap);
        if let (Some(n), Some(e)) = (nav.as_mut(), estimate) {
            let snap = *snap;
            n.after(&sim, &snap, e);
        }
        let snap = sim.snapshot();
        sink.step(snap).map_err(RunError::Sink)?;
        if record_every > 0 && k % record_every == 0 {
            recording.push(snap);
        }
        if k % progress_every == 0 {
            progress(k as f64 / steps as f64);
        }
        if !snap.state.is_finite() || snap.on_ground {
            metrics.fail();
            break;
        }
    }
    sink.finish().map_err(RunError::Sink)?;
    let wall_s = start.elapsed().as_secs_f64();
    progress(1.0);
    let m = metrics.finish();
    Ok(BatchResult {
        controller: s.controller.kind,
        seed: s.run.seed,
        steps,
        wall_s,
        metrics: m,
        recording,
        nav: nav.map(NavAcc::finish),
        scenario: s,
    })
}
