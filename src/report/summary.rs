//! `summary.json`: the stable output contract of a headless run (documented in the README).

use serde::Serialize;

use crate::config::Resolved;
use crate::runner::batch::{BatchResult, Metrics};
use crate::runner::mission_batch::MissionReport;

/// The summary of one run.
#[derive(Debug, Serialize)]
pub struct Summary {
    /// Version of this contract; bumped on incompatible changes.
    pub format_version: u32,
    pub scenario: String,
    pub scenario_file: Option<String>,
    /// The resolved scenario written beside this summary (every field, overrides applied), and
    /// the SHA-256 of that file.
    pub scenario_resolved: Option<String>,
    pub scenario_sha256: String,
    /// The `--set` overrides applied to the scenario file, in order.
    pub overrides: Vec<String>,
    pub controller: String,
    pub seed: u64,
    pub turbulence_seed: Option<u64>,
    pub dt_s: f64,
    pub duration_s: f64,
    pub steps: u64,
    /// Wall time of the simulation loop only (s).
    pub wall_s: f64,
    pub realtime_factor: f64,
    pub metrics: Metrics,
    /// A flight plan's per-leg tracking, when the scenario flies one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionReport>,
    /// With `[nav]` or sensor failures: the metric on the estimate beside `metrics` (on the
    /// truth), and the estimation error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav: Option<crate::runner::batch::NavReport>,
    pub crate_version: &'static str,
}

impl Summary {
    /// Summarise a batch result run from the `resolved` scenario (written to the file named
    /// `resolved_file`, if any) with `overrides`.
    pub fn of(
        r: &BatchResult,
        resolved: &Resolved,
        resolved_file: Option<&str>,
        overrides: &[String],
    ) -> Self {
        Summary {
            format_version: 1,
            scenario: r.scenario.run.name.clone(),
            scenario_file: r.scenario.source.as_ref().map(|p| p.display().to_string()),
            scenario_resolved: resolved_file.map(String::from),
            scenario_sha256: resolved.sha256.clone(),
            overrides: overrides.to_vec(),
            controller: r.controller.name().to_string(),
            seed: r.seed,
            turbulence_seed: r
                .scenario
                .turbulence
                .enabled
                .then(|| r.scenario.turbulence_seed()),
            dt_s: r.scenario.run.dt_s,
            duration_s: r.scenario.run.duration_s,
            steps: r.steps,
            wall_s: r.wall_s,
            realtime_factor: r.realtime_factor(),
            metrics: r.metrics,
            mission: None,
            nav: r.nav,
            crate_version: env!("CARGO_PKG_VERSION"),
        }
    }
}
