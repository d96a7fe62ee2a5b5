//! `chadc-sitl paper`: every experiment of the paper's section 4 in one command, with figures
//! overlaying the controllers as the paper does and a report beside the paper's numbers.
//!
//! The scenarios are read when the command runs (`mission/paper/*.toml`, or `--scenario-dir`),
//! `--set` overrides apply to each, and every run leaves its `summary.json` and resolved
//! scenario (with its SHA-256 and the binary's version) under `runs/`, with one row per run in
//! `runs.csv`, so the report can be audited without running anything again.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::config::{ConfigError, Override, Resolved, Scenario};
use crate::control::ControllerKind;
use crate::disturbance::SpeedReference;
use crate::report::Summary;
use crate::report::figures::{self, FigureSink, Run, SpreadRun};
use crate::report::plots::PlotError;
use crate::report::sim::RESOLVED_FILE;
use crate::runner::batch::{self, BatchOptions, BatchResult, RunError, StepSink};
use crate::sim::Snapshot;
use crate::sweep::pool;
use crate::sweep::table::{Cell, ColType, ColumnSpec, csv_header, csv_line};

/// The paper scenarios as shipped, compiled in: `paper` falls back to them when there is no
/// `mission/paper/` where it runs, and `bench` flies scenario 1.
pub const SCENARIO1: (&str, &str) = (
    "mission/paper/scenario1.toml",
    include_str!("../mission/paper/scenario1.toml"),
);
pub const SCENARIO1_DET: (&str, &str) = (
    "mission/paper/scenario1-no-turbulence.toml",
    include_str!("../mission/paper/scenario1-no-turbulence.toml"),
);
pub const SCENARIO2: (&str, &str) = (
    "mission/paper/scenario2.toml",
    include_str!("../mission/paper/scenario2.toml"),
);

/// The most turbulence seeds `paper` flies (each adds 6 runs of 100 s and a row per run to the
/// report; the figures use the first [`SPREAD_SEEDS_MAX`]).
pub const MAX_SEEDS: u64 = 10_000;
/// Turbulence figures show the spread over at most this many seeds (the metrics use them all),
/// which bounds the memory their envelopes take.
pub const SPREAD_SEEDS_MAX: u64 = 20;

/// The paper's reported maximum steady-state tracking error norms (section 4).
pub const PAPER_SCENARIO1: [(ControllerKind, f64); 3] = [
    (ControllerKind::Smc, 2.0294),
    (ControllerKind::ChadcSign, 0.1892),
    (ControllerKind::ChadcSat, 0.1955),
];

/// An independent implementation of exactly docs/design.md's conventions, scenario 1 without
/// turbulence (issue 2's acceptance numbers).
pub const REFERENCE_DETERMINISTIC: [(ControllerKind, f64); 3] = [
    (ControllerKind::Smc, 1.913),
    (ControllerKind::ChadcSign, 0.148),
    (ControllerKind::ChadcSat, 0.147),
];

/// Errors of the paper command.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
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
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> PaperError + '_ {
    move |cause| PaperError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// Load a compiled-in scenario.
pub fn builtin(s: (&str, &str)) -> Result<Scenario, ConfigError> {
    Scenario::parse(s.1, Path::new(s.0))
}

/// Median, min and max.
fn stats(v: &[f64]) -> (f64, f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let med = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    (med, s[0], s[n - 1])
}

/// Scenario 2's shape after the failure (what Figs. 11-12 describe).
#[derive(Debug, Clone, Copy)]
pub struct FailureResponse {
    /// Largest `|e_x|`, `|e_y|` after the failure (m).
    pub max_abs_ex_m: f64,
    pub max_abs_ey_m: f64,
    /// Lowest `e_z` after the failure (m): the dip.
    pub min_ez_m: f64,
    /// Largest `|e_h|` after the failure (rad).
    pub max_abs_eh_rad: f64,
}

/// [`FailureResponse`] taken step by step from `t_fail_s` on.
#[derive(Debug, Clone, Copy)]
pub struct FailureAcc {
    from_us: u64,
    r: FailureResponse,
}

impl FailureAcc {
    pub fn new(t_fail_s: f64) -> Self {
        FailureAcc {
            from_us: crate::time::SimTime::from_secs_f64(t_fail_s).as_micros(),
            r: FailureResponse {
                max_abs_ex_m: 0.0,
                max_abs_ey_m: 0.0,
                min_ez_m: 0.0,
                max_abs_eh_rad: 0.0,
            },
        }
    }

    /// One step.
    pub fn add(&mut self, s: &Snapshot) {
        if s.time.as_micros() < self.from_us {
            return;
        }
        let e = s.state.pos_m - s.reference.pos_m;
        let r = &mut self.r;
        r.max_abs_ex_m = r.max_abs_ex_m.max(e.x.abs());
        r.max_abs_ey_m = r.max_abs_ey_m.max(e.y.abs());
        r.min_ez_m = r.min_ez_m.min(e.z);
        r.max_abs_eh_rad = r
            .max_abs_eh_rad
            .max((s.state.euler_rad.z - s.reference.yaw_rad).abs());
    }

    pub fn response(&self) -> FailureResponse {
        self.r
    }
}

impl StepSink for FailureAcc {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        self.add(snap);
        Ok(())
    }
}

/// Measure the failure response of a scenario-2 recording from `t_fail_s` on.
pub fn failure_response(r: &BatchResult, t_fail_s: f64) -> FailureResponse {
    let mut acc = FailureAcc::new(t_fail_s);
    r.recording.rows.iter().for_each(|s| acc.add(s));
    acc.response()
}

/// Where the scenarios came from, and what ran: recorded in `report.md`.
#[derive(Debug, Clone, Default)]
pub struct Provenance {
    /// `mission/paper` (read now), another directory, or the compiled-in copies.
    pub source: String,
    /// Each scenario file with the SHA-256 of its resolved form (overrides applied; before the
    /// controller and seed of each run).
    pub scenarios: Vec<(String, String)>,
    pub overrides: Vec<String>,
}

/// Everything the paper command computed.
pub struct PaperResults {
    pub deterministic: Vec<BatchResult>,
    pub turbulent: Vec<(ControllerKind, Vec<f64>)>,
    pub ground_speed: Vec<(ControllerKind, Vec<f64>)>,
    pub scenario2: Vec<(BatchResult, FailureResponse)>,
    pub files: Vec<PathBuf>,
    pub provenance: Provenance,
}

/// What `paper` runs and from where.
#[derive(Debug, Clone)]
pub struct PaperOptions {
    pub out: PathBuf,
    /// Turbulence seeds per controller in scenario 1.
    pub seeds: u64,
    /// The directory holding `scenario1.toml`, `scenario1-no-turbulence.toml` and
    /// `scenario2.toml`; `None`: `mission/paper` if it is here, else the compiled-in copies.
    pub scenario_dir: Option<PathBuf>,
    /// `--set` overrides, applied to every scenario.
    pub sets: Vec<Override>,
    /// Threads (0: every core).
    pub jobs: usize,
}

/// The three scenario files of the paper, read from `opts`' directory (or compiled in).
fn load_scenarios(opts: &PaperOptions) -> Result<([Scenario; 3], String), PaperError> {
    let files = [SCENARIO1, SCENARIO1_DET, SCENARIO2];
    let dir = opts.scenario_dir.clone().or_else(|| {
        let d = PathBuf::from("mission/paper");
        d.join("scenario1.toml").is_file().then_some(d)
    });
    let load = |(name, text): (&str, &str)| -> Result<Scenario, ConfigError> {
        match &dir {
            Some(d) => {
                let file = Path::new(name).file_name().unwrap_or_default();
                Scenario::load_with(&d.join(file), &opts.sets)
            }
            None => Scenario::parse_with(text, Path::new(name), &opts.sets),
        }
    };
    let [a, b, c] = files;
    let source = match &dir {
        Some(d) => format!("{} (read when the command ran)", d.display()),
        None => "the copies compiled into the binary (no mission/paper/ in the working directory)"
            .into(),
    };
    Ok(([load(a)?, load(b)?, load(c)?], source))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Experiment {
    S1NoTurbulence,
    S1Turbulence,
    S1GroundSpeed,
    S2Failure,
}

impl Experiment {
    fn id(self) -> &'static str {
        match self {
            Experiment::S1NoTurbulence => "s1-no-turbulence",
            Experiment::S1Turbulence => "s1-turbulence",
            Experiment::S1GroundSpeed => "s1-turbulence-ground-speed",
            Experiment::S2Failure => "s2-failure",
        }
    }
}

struct Job {
    exp: Experiment,
    scenario: Scenario,
    figures: bool,
    failure_from_s: Option<f64>,
}

struct JobResult {
    result: BatchResult,
    resolved: Resolved,
    figures: Option<FigureSink>,
    failure: Option<FailureResponse>,
}

fn fly(job: &Job) -> Result<JobResult, PaperError> {
    let resolved = job.scenario.resolved()?;
    let dt_us = (job.scenario.run.dt_s * 1e6).round() as u64;
    let mut sinks = (
        job.figures.then(|| FigureSink::new(dt_us)),
        job.failure_from_s.map(FailureAcc::new),
    );
    let opts = BatchOptions {
        controller: None,
        seed: None,
        record_rate_hz: 0.0,
    };
    let result = batch::run_with(&job.scenario, &opts, &mut sinks, |_| {})?;
    let (mut figures, failure) = sinks;
    if job.exp == Experiment::S1Turbulence
        && let Some(f) = figures.as_mut()
    {
        // Kept until every seed is done: at most 1024 bins, enough for a 1000 px figure.
        f.compact(1024);
    }
    Ok(JobResult {
        result,
        resolved,
        figures,
        failure: failure.map(|f| f.response()),
    })
}

/// `runs.csv`'s columns.
fn run_columns() -> Vec<ColumnSpec> {
    let c = ColumnSpec::new;
    vec![
        c("experiment", ColType::Str),
        c("scenario", ColType::Str),
        c("scenario_file", ColType::Str),
        c("controller", ColType::Str),
        c("seed", ColType::Int),
        c("max_pos_error_norm_m", ColType::Float),
        c("rms_pos_error_norm_m", ColType::Float),
        c("max_tilt_rad", ColType::Float),
        c("max_heading_error_rad", ColType::Float),
        c("control_errors", ColType::Int),
        c("ok", ColType::Bool),
        c("steps", ColType::Int),
        c("wall_s", ColType::Float),
        c("scenario_sha256", ColType::Str),
        c("summary", ColType::Str),
    ]
}

/// Run every experiment, write figures, `report.md`, `runs.csv` and each run's files into
/// `opts.out`. `progress(message)` is told what is running.
pub fn run_all(
    opts: &PaperOptions,
    mut progress: impl FnMut(&str),
) -> Result<PaperResults, PaperError> {
    let out = opts.out.as_path();
    let seeds = opts.seeds;
    std::fs::create_dir_all(out).map_err(io(out))?;
    let ([s1, s1_det, s2], source) = load_scenarios(opts)?;
    let mut s1_gs = s1.clone();
    s1_gs.turbulence.speed_reference = SpeedReference::GroundSpeed;
    let provenance = Provenance {
        source,
        scenarios: [&s1, &s1_det, &s2]
            .iter()
            .map(|s| {
                Ok((
                    s.source
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default(),
                    s.resolved()?.sha256,
                ))
            })
            .collect::<Result<_, ConfigError>>()?,
        overrides: opts.sets.iter().map(|o| o.origin.clone()).collect(),
    };
    let trio = [
        ControllerKind::Smc,
        ControllerKind::ChadcSign,
        ControllerKind::ChadcSat,
    ];
    let t_fail = s2.failure.first().map(|f| f.t_s).unwrap_or(50.0);
    let with = |s: &Scenario, k: ControllerKind, seed: Option<u64>| {
        batch::prepare(
            s,
            &BatchOptions {
                controller: Some(k),
                seed,
                record_rate_hz: 0.0,
            },
        )
    };
    let mut jobs = Vec::new();
    for k in trio {
        jobs.push(Job {
            exp: Experiment::S1NoTurbulence,
            scenario: with(&s1_det, k, None),
            figures: true,
            failure_from_s: None,
        });
    }
    for k in trio {
        for seed in 1..=seeds {
            jobs.push(Job {
                exp: Experiment::S1Turbulence,
                scenario: with(&s1, k, Some(seed)),
                figures: seed <= SPREAD_SEEDS_MAX,
                failure_from_s: None,
            });
        }
    }
    for k in trio {
        for seed in 1..=seeds {
            jobs.push(Job {
                exp: Experiment::S1GroundSpeed,
                scenario: with(&s1_gs, k, Some(seed)),
                figures: false,
                failure_from_s: None,
            });
        }
    }
    for k in [ControllerKind::ChadcSat, ControllerKind::Dofl] {
        jobs.push(Job {
            exp: Experiment::S2Failure,
            scenario: with(&s2, k, None),
            figures: true,
            failure_from_s: Some(t_fail),
        });
    }
    let n = jobs.len();
    let mut results: Vec<Option<JobResult>> = (0..n).map(|_| None).collect();
    let mut finished = 0;
    pool::run(
        n,
        opts.jobs,
        |i| fly(&jobs[i]),
        |i, r| {
            finished += 1;
            progress(&format!(
                "{finished}/{n} runs: {} {} seed {} done",
                jobs[i].exp.id(),
                r.result.controller.label(),
                r.result.seed
            ));
            results[i] = Some(r);
            Ok(())
        },
    )?;
    let results: Vec<JobResult> = results.into_iter().flatten().collect();

    // Each run's summary and resolved scenario, and runs.csv.
    let mut csv = csv_header(&run_columns());
    csv.push('\n');
    for (job, jr) in jobs.iter().zip(&results) {
        let r = &jr.result;
        let rel = PathBuf::from("runs").join(job.exp.id()).join(format!(
            "{}-seed{}",
            r.controller.name(),
            r.seed
        ));
        let dir = out.join(&rel);
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let scn = dir.join(RESOLVED_FILE);
        std::fs::write(&scn, &jr.resolved.text).map_err(io(&scn))?;
        let summary = Summary::of(r, &jr.resolved, Some(RESOLVED_FILE), &provenance.overrides);
        let json = dir.join("summary.json");
        let text = serde_json::to_string_pretty(&summary).map_err(|e| PaperError::Io {
            path: json.clone(),
            cause: std::io::Error::other(e),
        })?;
        std::fs::write(&json, text + "\n").map_err(io(&json))?;
        let m = &r.metrics;
        csv.push_str(&csv_line(&[
            Cell::Str(job.exp.id().into()),
            Cell::Str(r.scenario.run.name.clone()),
            Cell::Str(
                r.scenario
                    .source
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
            ),
            Cell::Str(r.controller.name().into()),
            Cell::Int(i64::try_from(r.seed).unwrap_or(i64::MAX)),
            Cell::Float(m.max_pos_error_norm_m),
            Cell::Float(m.rms_pos_error_norm_m),
            Cell::Float(m.max_tilt_rad),
            Cell::Float(m.max_heading_error_rad),
            Cell::Int(i64::try_from(m.control_errors).unwrap_or(i64::MAX)),
            Cell::Bool(m.ok),
            Cell::Int(i64::try_from(r.steps).unwrap_or(i64::MAX)),
            Cell::Float(r.wall_s),
            Cell::Str(jr.resolved.sha256.clone()),
            Cell::Str(rel.join("summary.json").display().to_string()),
        ]));
        csv.push('\n');
    }
    let csv_path = out.join("runs.csv");
    std::fs::write(&csv_path, csv).map_err(io(&csv_path))?;
    let mut files = vec![csv_path];

    // Figures.
    let of = |exp: Experiment| {
        jobs.iter()
            .zip(&results)
            .filter(move |(j, _)| j.exp == exp)
            .map(|(_, r)| r)
    };
    let runs = |exp: Experiment| -> Vec<Run<'_>> {
        of(exp)
            .filter_map(|r| {
                r.figures.as_ref().map(|f| Run {
                    label: r.result.controller.label().into(),
                    kind: r.result.controller,
                    figures: f,
                })
            })
            .collect()
    };
    files.extend(figures::draw_all(
        out,
        "s1_no_turbulence_",
        "scenario 1, no turbulence",
        &runs(Experiment::S1NoTurbulence),
        s1_det.run.steady_state_from_s,
    )?);
    let spread: Vec<SpreadRun<'_>> = trio
        .iter()
        .map(|&k| SpreadRun {
            label: k.label().into(),
            kind: k,
            runs: of(Experiment::S1Turbulence)
                .filter(|r| r.result.controller == k)
                .filter_map(|r| r.figures.as_ref())
                .collect(),
        })
        .collect();
    let shown = seeds.min(SPREAD_SEEDS_MAX);
    files.extend(figures::draw_spread(
        out,
        "s1_turbulence_",
        &format!("scenario 1, turbulence: median and 10-90 % band over seeds 1-{shown}"),
        &spread,
        s1.run.steady_state_from_s,
    )?);
    files.extend(figures::draw_all(
        out,
        "s2_",
        &format!("scenario 2, 10 % front rotor failure at {t_fail} s"),
        &runs(Experiment::S2Failure),
        s2.run.steady_state_from_s,
    )?);

    let metrics_of = |exp: Experiment| -> Vec<(ControllerKind, Vec<f64>)> {
        trio.iter()
            .map(|&k| {
                (
                    k,
                    of(exp)
                        .filter(|r| r.result.controller == k)
                        .map(|r| r.result.metrics.max_pos_error_norm_m)
                        .collect(),
                )
            })
            .collect()
    };
    let turbulent = metrics_of(Experiment::S1Turbulence);
    let ground_speed = metrics_of(Experiment::S1GroundSpeed);
    let mut deterministic = Vec::new();
    let mut scenario2 = Vec::new();
    for (job, jr) in jobs.into_iter().zip(results) {
        match job.exp {
            Experiment::S1NoTurbulence => deterministic.push(jr.result),
            Experiment::S2Failure => scenario2.push((
                jr.result,
                jr.failure.unwrap_or(FailureAcc::new(t_fail).response()),
            )),
            _ => {}
        }
    }
    let mut results = PaperResults {
        deterministic,
        turbulent,
        ground_speed,
        scenario2,
        files,
        provenance,
    };
    let report = render_report(&results, seeds, t_fail);
    let path = out.join("report.md");
    std::fs::write(&path, report).map_err(io(&path))?;
    results.files.push(path);
    Ok(results)
}

fn paper_value(k: ControllerKind) -> f64 {
    PAPER_SCENARIO1
        .iter()
        .find(|(c, _)| *c == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

fn reference_value(k: ControllerKind) -> f64 {
    REFERENCE_DETERMINISTIC
        .iter()
        .find(|(c, _)| *c == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

/// The Markdown report.
pub fn render_report(r: &PaperResults, seeds: u64, t_fail_s: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# chadc-sitl: reproduction of the paper's section 4\n");
    let _ = writeln!(
        md,
        "Generated by `chadc-sitl paper --seeds {seeds}` (chadc-sitl {}). All numbers are the paper's metric, the maximum \
         position tracking error norm at steady state, `max_(t >= 10 s) ||p - p_d||_2`, sampled every 1 ms step \
         (docs/design.md 2.12).\n",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        md,
        "## Scenario 1: gusts, drag, 5 % loss of rotor 1 at 50 s\n"
    );
    let _ = writeln!(
        md,
        "| controller | paper | no turbulence (ours) | independent implementation, no turbulence | with turbulence, median [min, max] over {seeds} seeds | turbulence driven by ground speed, median [min, max] |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for det in &r.deterministic {
        let k = det.controller;
        let turb = r
            .turbulent
            .iter()
            .find(|(c, _)| *c == k)
            .map(|(_, v)| stats(v))
            .unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        let gs = r
            .ground_speed
            .iter()
            .find(|(c, _)| *c == k)
            .map(|(_, v)| stats(v))
            .unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.4} | {:.3} | {:.4} [{:.4}, {:.4}] | {:.4} [{:.4}, {:.4}] |",
            k.label(),
            paper_value(k),
            det.metrics.max_pos_error_norm_m,
            reference_value(k),
            turb.0,
            turb.1,
            turb.2,
            gs.0,
            gs.1,
            gs.2
        );
    }
    let smc = r
        .deterministic
        .iter()
        .find(|d| d.controller == ControllerKind::Smc)
        .map(|d| d.metrics.max_pos_error_norm_m);
    let sat = r
        .deterministic
        .iter()
        .find(|d| d.controller == ControllerKind::ChadcSat)
        .map(|d| d.metrics.max_pos_error_norm_m);
    if let (Some(smc), Some(sat)) = (smc, sat) {
        let _ = writeln!(
            md,
            "\nSMC / CHADC sat error ratio without turbulence: **{:.1}x** (paper, with its turbulence: {:.1}x).",
            smc / sat,
            2.0294 / 0.1955
        );
    }
    let _ = writeln!(
        md,
        "\nFigures (SMC, CHADC sign and CHADC sat overlaid, as the paper's Figs. 3-10), drawn from every \
         1 ms step: per pixel column a band from the least to the largest value and a line through the mean, \
         so a sign law's chattering shows as a band:"
    );
    let _ = writeln!(
        md,
        "`s1_no_turbulence_*.png` (deterministic) and `s1_turbulence_*.png` (per controller the median over \
         seeds 1-{} and a band from the 10 % to the 90 % quantile).\n",
        seeds.min(SPREAD_SEEDS_MAX)
    );

    let _ = writeln!(
        md,
        "## Scenario 2: CHADC against DOFL, 10 % loss of rotor 1 at {t_fail_s} s\n"
    );
    let _ = writeln!(
        md,
        "Measured from the failure on (figures `s2_*.png`, the paper's Figs. 11-13):\n"
    );
    let _ = writeln!(
        md,
        "| controller | peak abs e_x (m) | peak abs e_y (m) | lowest e_z (m) | peak abs e_h (rad) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|");
    for (res, f) in &r.scenario2 {
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.2e} | {:.4} | {:.2e} |",
            res.controller.label(),
            f.max_abs_ex_m,
            f.max_abs_ey_m,
            f.min_ez_m,
            f.max_abs_eh_rad
        );
    }
    let _ = writeln!(
        md,
        "\nThe paper (Figs. 11-12): after the failure DOFL overshoots in x and in heading (the peaks above) and CHADC \
         does not, because the failure's moments are matched disturbances that CHADC cancels; both dip in z (the \
         failure's force is mismatched); y is essentially unaffected (`d_up = 0`).\n"
    );
    md.push_str(&why_text(r));
    md.push_str(&provenance_text(&r.provenance));
    md
}

/// Where the inputs came from: the scenario files with their SHA-256, the overrides, the binary.
fn provenance_text(p: &Provenance) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "\n## What ran\n");
    let _ = writeln!(
        md,
        "chadc-sitl {}; scenarios from {}{}. The SHA-256 of each scenario as resolved (every field \
         written out, overrides applied):\n",
        env!("CARGO_PKG_VERSION"),
        p.source,
        if p.overrides.is_empty() {
            String::new()
        } else {
            format!(", with {}", p.overrides.join(" "))
        }
    );
    for (file, sha) in &p.scenarios {
        let _ = writeln!(md, "- `{file}`: `{sha}`");
    }
    let _ = writeln!(
        md,
        "\nEvery run (controller and seed set on top of these) has its `summary.json` and its resolved \
         scenario `{RESOLVED_FILE}` under `runs/EXPERIMENT/CONTROLLER-seedN/`; `runs.csv` has one row per \
         run with its metrics and the SHA-256 of its resolved scenario (`sha256sum` of that file). \
         `chadc-sitl sim runs/.../{RESOLVED_FILE}` runs one again."
    );
    md
}

/// The conventions and the discussion, with the numbers it quotes taken from this run.
fn why_text(r: &PaperResults) -> String {
    let dev = r
        .deterministic
        .iter()
        .map(|d| (d.metrics.max_pos_error_norm_m / reference_value(d.controller) - 1.0).abs())
        .fold(0.0, f64::max);
    let refs: Vec<String> = REFERENCE_DETERMINISTIC
        .iter()
        .map(|(k, v)| format!("{} {v}", k.label()))
        .collect();
    let gs: Vec<String> = r
        .ground_speed
        .iter()
        .map(|(k, v)| {
            let (med, lo, hi) = stats(v);
            format!(
                "{} median {med:.3} m [{lo:.3}, {hi:.3}] against the paper's {:.3} m",
                k.label(),
                paper_value(*k)
            )
        })
        .collect();
    CONVENTIONS
        .replace("{reference_values}", &refs.join(", "))
        .replace("{reference_deviation}", &format!("{:.2} %", 100.0 * dev))
        .replace("{ground_speed_result}", &gs.join("; "))
}

const CONVENTIONS: &str = r#"## Conventions used

- Frames: the paper's inertial frame is NWU (x north, y west, z up) with a FLU body frame; Eq. 1 is the
  ZYX rotation (its printed bottom row has `+s_theta` where the ZYX product has `-s_theta`; only R's third
  column and |R| enter the model, so this typo has no effect).
- Plant: the full nonlinear model (Eq. 2 Euler-rate kinematics, Eq. 8, Eq. 9 with the gyroscopic cross
  terms), RK4 at 1 ms; the controller runs once per step and its output is held over the step. The dynamic
  extension (U1, U1' as states, u1 = [U1'', U2, U3]) lives in the controller.
- Rotors: plus layout, rotor 1 front; `U_bar = M diag(lambda) M^-1 U` (Eq. 26-27); no speed limits or lag.
- Observer: Eq. 30-32 with `L = L_d pinv(B_d)`, `d_hat(0) = 0`, forward Euler at 1 ms.
- CHADC: Eq. 43 and Eq. 53 with `sat(S/0.1)` or `sign(S)` on both surfaces; the J-dot term of Eq. 50 is
  evaluated with the estimates (`p + d_hat_phi`, ...), and `[x4 + B_d2 d_hat2; x6 + d_hat4]` is a stacked
  4-vector; Eq. 44's `J_2` is `J_b`.
- SMC: the same laws with every estimate zero and `sign`. DOFL (the paper's ref. [16] is not given):
  the CHADC law with c = (8, 12, 6), k_p = 2, c_h = 2, k_h = 2, no switching term, observer poles at -1.
- Wind: mean (-6, -6, -2) m/s from t = 0, 1-cos gusts to (-12, -12, -4) over 20-40 s and back over 60-80 s
  (Eq. 19). Turbulence: Eq. 20-22 with z in metres (clamped >= 1 m), W20 = 15 m/s, each filter driven by
  its own zero-order-held white noise (Ts = 0.1 s, variance pi/Ts, so the output RMS is sigma);
  V = airspeed relative to the mean wind, floored at 1 m/s. Drag: Eq. 23-25, rho = 1.2, Cd = (0.3, 0.3, 0.5),
  A_b = (0.1, 0.1, 0.2) m^2.
- Scenario 2: the vehicle starts at rest at 10 m with U1 = m g (all-zero initial states are singular, Eq. 55);
  drag and turbulence off; observer gains all 1 in both controllers.

## Where and why the results differ from the paper

- **Without turbulence the numbers agree with an independent implementation of these conventions**
  ({reference_values} m: values given with the project's acceptance criteria, not computed here) to within
  {reference_deviation}; the ordering and the roughly tenfold gap between SMC and CHADC are the paper's.
- **With turbulence our CHADC errors are several times the paper's 0.19 m.** The paper's turbulence cannot
  be pinned down from its text: the sentence giving W20 is garbled, it does not state the noise power or
  sample time of its band-limited white noise, and its V is "the quadrotor speed". With the standard
  W20 = 15 m/s and V = airspeed (about 9-17 m/s in this wind), sigma_u = 2.9 m/s turbulence with
  a bandwidth of about V/L_u = 0.1-0.2 rad/s at 10 m reaches the vehicle, and the observer (l_d1 = 1 rad/s)
  only partly follows it. Reading V literally as the ground speed of a hovering vehicle (floored at 0.1 m/s)
  makes the turbulence almost frozen (time constant L/V of minutes), which the observer cancels: the last
  column of the table shows what this reading gives: {ground_speed_result}. We keep
  the airspeed reading as the default because it is the physical one (docs/design.md 2.9); `speed_reference =
  "ground_speed"` in a scenario file selects the other.
- The paper's numbers are from single runs of one unstated noise realisation; ours are medians over seeds.
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::Recording;
    use crate::runner::batch::{BatchResult, Metrics};

    fn det(k: ControllerKind, max_m: f64) -> BatchResult {
        BatchResult {
            scenario: Scenario::default(),
            controller: k,
            seed: 1,
            steps: 1,
            wall_s: 1.0,
            metrics: Metrics {
                max_pos_error_norm_m: max_m,
                ok: true,
                ..Metrics::default()
            },
            recording: Recording::default(),
            nav: None,
        }
    }

    /// The discussion quotes this run's numbers, not fixed prose: a worse run says so.
    #[test]
    fn the_discussion_quotes_the_run_s_own_deviation_and_ground_speed_medians() {
        let r = PaperResults {
            deterministic: vec![
                det(ControllerKind::Smc, 1.913),
                det(ControllerKind::ChadcSign, 0.148),
                det(ControllerKind::ChadcSat, 0.147 * 1.1),
            ],
            turbulent: vec![],
            ground_speed: vec![(ControllerKind::ChadcSat, vec![0.3, 0.1, 0.2])],
            scenario2: vec![],
            files: vec![],
            provenance: Provenance::default(),
        };
        let t = why_text(&r);
        assert!(
            t.contains("to within\n  10.00 %") || t.contains("to within 10.00 %"),
            "{t}"
        );
        assert!(
            t.contains("CHADC sat median 0.200 m [0.100, 0.300] against the paper's 0.196 m"),
            "{t}"
        );
        assert!(!t.contains('{'), "every placeholder filled: {t}");
    }
}
