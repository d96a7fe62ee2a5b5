//! `chadc-sitl sim`: one scenario flown headless, its outputs streamed to disk as the run goes
//! (`timeseries.csv`, the figures' envelopes), then `summary.json`, the resolved scenario and
//! the figures; and the text the command prints.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::figures::{self, FigureSink};
use super::plots::PlotError;
use super::recording::{CsvWriter, Decimation};
use super::summary::Summary;
use crate::config::{ConfigError, Scenario};
use crate::control::ControllerKind;
use crate::runner::batch::{self, BatchOptions, BatchResult, RunError};
use crate::runner::mission_batch::{self, MissionReport};

/// The resolved scenario's file name in an output directory.
pub const RESOLVED_FILE: &str = "scenario.resolved.toml";

/// What to fly and what to write.
#[derive(Debug, Clone)]
pub struct SimRequest<'a> {
    /// The scenario, `--set` overrides already applied.
    pub scenario: &'a Scenario,
    /// The overrides as given (recorded in `summary.json`).
    pub overrides: Vec<String>,
    pub controller: Option<ControllerKind>,
    pub seed: Option<u64>,
    pub out: &'a Path,
    /// CSV rows per simulated second.
    pub rate_hz: f64,
    pub decimation: Decimation,
    pub plots: bool,
}

/// What a sim run produced.
pub struct SimOutcome {
    pub result: BatchResult,
    pub mission: Option<MissionReport>,
    pub summary: Summary,
    /// Every file written.
    pub files: Vec<PathBuf>,
}

/// Why `sim` failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// (The cause is in the message, not a `#[source]`, so a chain printer shows it once.)
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("--rate must be a positive number of rows per second, got {0}")]
    Rate(f64),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> SimError + '_ {
    move |cause| SimError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// A note when `rate_hz` is not a whole number of `dt_s` steps (the rate used is said).
pub fn rate_note(rate_hz: f64, dt_s: f64) -> Option<String> {
    let every = batch::record_every(rate_hz, dt_s);
    let used = 1.0 / (every as f64 * dt_s);
    ((used - rate_hz).abs() > 1e-9 * rate_hz).then(|| {
        format!(
            "--rate {rate_hz} Hz is not a whole number of {dt_s} s steps: recording every {every} step(s), {used:.6} Hz"
        )
    })
}

/// Fly the scenario and write every output into `req.out`. A run that does not stay under
/// control still writes its outputs (see [`SimOutcome::not_ok_reason`]).
pub fn run(req: &SimRequest<'_>, progress: impl FnMut(f64)) -> Result<SimOutcome, SimError> {
    if !(req.rate_hz.is_finite() && req.rate_hz > 0.0) {
        return Err(SimError::Rate(req.rate_hz));
    }
    let out = req.out;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let opts = BatchOptions {
        controller: req.controller,
        seed: req.seed,
        record_rate_hz: 0.0,
    };
    let prepared = batch::prepare(req.scenario, &opts);
    let resolved = prepared.resolved()?;
    let resolved_path = out.join(RESOLVED_FILE);
    std::fs::write(&resolved_path, &resolved.text).map_err(io(&resolved_path))?;

    let csv_path = out.join("timeseries.csv");
    let file = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
    let every = batch::record_every(req.rate_hz, prepared.run.dt_s);
    // CsvWriter buffers whole rows itself (and cuts a failed write back to the last one).
    let csv = CsvWriter::new(file, &csv_path.display().to_string(), every, req.decimation)
        .map_err(io(&csv_path))?;
    let dt_us = (prepared.run.dt_s * 1e6).round() as u64;
    let mut sinks = (csv, req.plots.then(|| FigureSink::new(dt_us)));
    let (result, mission) = if prepared.mission.is_some() {
        let (r, m) = mission_batch::run_with(req.scenario, &opts, &mut sinks, progress)?;
        (r, Some(m))
    } else {
        (
            batch::run_with(req.scenario, &opts, &mut sinks, progress)?,
            None,
        )
    };
    let (csv, figure_sink) = sinks;
    drop(csv.into_inner().map_err(io(&csv_path))?);

    let mut summary = Summary::of(&result, &resolved, Some(RESOLVED_FILE), &req.overrides);
    summary.mission = mission.clone();
    let json_path = out.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).map_err(|e| SimError::Io {
        path: json_path.clone(),
        cause: std::io::Error::other(e),
    })?;
    std::fs::write(&json_path, json + "\n").map_err(io(&json_path))?;
    let mut files = vec![resolved_path, csv_path, json_path];
    if let Some(fig) = &figure_sink {
        let runs = [figures::Run {
            label: result.controller.label().to_string(),
            kind: result.controller,
            figures: fig,
        }];
        files.extend(figures::draw_all(
            out,
            "",
            &format!(
                "{} ({})",
                result.scenario.run.name,
                result.controller.label()
            ),
            &runs,
            result.scenario.run.steady_state_from_s,
        )?);
    }
    Ok(SimOutcome {
        result,
        mission,
        summary,
        files,
    })
}

impl SimOutcome {
    /// The lines `sim` prints: the metric and speed, and a mission's legs.
    pub fn render(&self, out: &Path) -> String {
        let r = &self.result;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "{} with {}: max steady-state error norm {:.4} m (t >= {} s), {} steps in {:.3} s ({:.0}x real time) -> {}",
            r.scenario.run.name,
            r.controller,
            r.metrics.max_pos_error_norm_m,
            r.metrics.steady_state_from_s,
            r.steps,
            r.wall_s,
            r.realtime_factor(),
            out.display()
        );
        if let Some(n) = &r.nav {
            let _ = writeln!(
                s,
                "navigation: controller on the {} state; max steady-state error norm on the truth {:.4} m, on the estimate {:.4} m; estimation error max {:.4} m, rms {:.4} m",
                n.source.name(),
                r.metrics.max_pos_error_norm_m,
                n.metrics_on_estimate.max_pos_error_norm_m,
                n.max_estimation_error_m,
                n.rms_estimation_error_m
            );
        }
        if let Some(m) = &self.mission {
            let _ = writeln!(
                s,
                "mission {}: {} items, {}",
                m.file,
                m.items,
                if m.completed {
                    "completed"
                } else {
                    "NOT completed"
                }
            );
            let _ = writeln!(
                s,
                "  leg  to item  t start (s)  t end (s)  max |p - p_d| (m)  rms (m)  reached"
            );
            for (i, l) in m.legs.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  {:>3}  {:>7}  {:>11.1}  {:>9.1}  {:>17.3}  {:>7.3}  {}",
                    i + 1,
                    l.to_seq,
                    l.t_start_s,
                    l.t_end_s,
                    l.max_tracking_error_m,
                    l.rms_tracking_error_m,
                    if l.reached { "yes" } else { "no (stalled)" }
                );
            }
        }
        s
    }

    /// Why the run did not stay under control, if it did not.
    pub fn not_ok_reason(&self) -> Option<String> {
        let r = &self.result;
        let m = &r.metrics;
        if m.ok {
            return None;
        }
        let mut why = Vec::new();
        if m.control_errors > 0 {
            why.push(format!(
                "the control law was singular on {} of {} steps",
                m.control_errors, r.steps
            ));
        }
        if m.max_tilt_rad >= std::f64::consts::FRAC_PI_2 {
            why.push(format!("it tilted to {:.2} rad", m.max_tilt_rad));
        }
        if self.mission.as_ref().is_some_and(|m| !m.completed) {
            why.push("the mission did not complete".into());
        }
        if why.is_empty() {
            why.push("it diverged or crashed".into());
        }
        Some(why.join(", "))
    }
}
