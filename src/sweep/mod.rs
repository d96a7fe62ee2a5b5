//! `chadc-sitl sweep`: Monte Carlo and parameter sweeps on every core, resumable, shardable.
//!
//! A specification ([`spec`]) expands into numbered runs; each is a scenario with overrides,
//! flown headless on a pool of threads ([`pool`]). A finished run appends one row to
//! `journal.csv` at once, so a sweep stopped part-way resumes where it stopped (finished runs
//! are skipped). `--shard K/N` takes every N-th run; `merge` joins shard directories. Every
//! output (`runs.csv`, `runs.parquet`, `summary.md`, box plots) is written from rows read back
//! from CSV ([`table`]), bit for bit what the runs produced, so a merge of shards writes the
//! rows the unsharded sweep writes.

pub mod output;
pub mod pool;
pub mod series;
pub mod spec;
pub mod table;

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

pub use output::{Manifest, Shard};
pub use spec::{PlannedRun, Spec, SpecError};

use crate::config::sha256_hex;
use crate::runner::batch::{self, BatchOptions, BatchResult, RunError};
use crate::runner::mission_batch;
use table::{Cell, ColType, ColumnSpec, col_type_of, csv_header, csv_line, parse_csv_line};

/// Why a sweep or a merge failed.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error(transparent)]
    Run(#[from] RunError),
    /// (The cause is in the message, not a `#[source]`, so a chain printer shows it once.)
    #[error("{path}: {message}")]
    At { path: PathBuf, message: String },
    #[error("{0}")]
    Other(String),
}

fn at(path: &Path, message: impl std::fmt::Display) -> SweepError {
    SweepError::At {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// How to run a sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    pub out: PathBuf,
    /// Threads; 0: every core.
    pub jobs: usize,
    pub shard: Option<Shard>,
    /// Write each run's time series (`series/run-NNNNNN.parquet`) at `series_rate_hz`.
    pub keep_series: bool,
    pub series_rate_hz: f64,
}

/// What the caller is told as the sweep goes.
#[derive(Debug, Clone, Copy)]
pub enum Progress {
    /// `pending` runs to go; `done` were finished by an earlier invocation.
    Started { pending: usize, done: usize },
    /// One more run finished; `done` of `pending` this invocation.
    Finished { done: usize, pending: usize },
}

/// What a sweep did.
#[derive(Debug)]
pub struct SweepReport {
    pub dir: PathBuf,
    pub total_runs: usize,
    /// Runs in this directory (the shard's, or all).
    pub runs_in_dir: usize,
    pub ran: usize,
    pub skipped: usize,
    pub not_ok: usize,
    pub files: Vec<PathBuf>,
}

const JOURNAL: &str = "journal.csv";
const MANIFEST: &str = "sweep.json";

/// The columns before the swept fields, and the metrics after them.
const METRIC_COLUMNS: [(&str, ColType); 9] = [
    ("max_pos_error_norm_m", ColType::Float),
    ("rms_pos_error_norm_m", ColType::Float),
    ("max_tilt_rad", ColType::Float),
    ("max_heading_error_rad", ColType::Float),
    ("control_errors", ColType::Int),
    ("ok", ColType::Bool),
    ("steps", ColType::Int),
    ("wall_s", ColType::Float),
    ("scenario_sha256", ColType::Str),
];

/// The table's columns, the group-key columns and those of them labels name, for `spec`'s
/// `plan`.
fn columns(spec: &Spec, plan: &[PlannedRun]) -> (Vec<ColumnSpec>, Vec<String>, Vec<String>) {
    let mut cols = vec![
        ColumnSpec::new("run", ColType::Int),
        ColumnSpec::new("scenario", ColType::Str),
    ];
    let mut keys = vec!["scenario".to_string()];
    if !spec.cases.is_empty() {
        cols.push(ColumnSpec::new("case", ColType::Str));
        keys.push("case".into());
    }
    cols.push(ColumnSpec::new("controller", ColType::Str));
    keys.push("controller".into());
    cols.push(ColumnSpec::new("seed", ColType::Int));
    for k in spec.swept_keys() {
        let values: Vec<Option<toml::Value>> =
            plan.iter().map(|r| r.scenario.value_at(&k)).collect();
        let ty = col_type_of(values.iter().flatten().next());
        cols.push(ColumnSpec {
            name: k.to_string(),
            ty,
            nullable: values.iter().any(Option::is_none),
        });
        keys.push(k.to_string());
    }
    cols.extend(METRIC_COLUMNS.iter().map(|(n, t)| ColumnSpec::new(n, *t)));
    let mut labels = vec!["scenario".to_string()];
    if !spec.cases.is_empty() {
        labels.push("case".into());
    }
    if !spec.cases.iter().all(|c| c.sets_controller) || spec.cases.is_empty() {
        labels.push("controller".into());
    }
    labels.extend(spec.grid.iter().map(|a| a.key.to_string()));
    (cols, keys, labels)
}

/// The row of a finished run.
fn row(spec: &Spec, run: &PlannedRun, r: &BatchResult) -> Vec<Cell> {
    let s = &run.scenario;
    let mut cells = vec![Cell::Int(run.index as i64), Cell::Str(s.run.name.clone())];
    if let Some(c) = run.case {
        cells.push(Cell::Str(spec.cases[c].name.clone()));
    }
    cells.push(Cell::Str(s.controller.kind.name().into()));
    cells.push(Cell::Int(i64::try_from(s.run.seed).unwrap_or(i64::MAX)));
    for k in spec.swept_keys() {
        cells.push(Cell::of_toml(s.value_at(&k).as_ref()));
    }
    let m = &r.metrics;
    cells.extend([
        Cell::Float(m.max_pos_error_norm_m),
        Cell::Float(m.rms_pos_error_norm_m),
        Cell::Float(m.max_tilt_rad),
        Cell::Float(m.max_heading_error_rad),
        Cell::Int(i64::try_from(m.control_errors).unwrap_or(i64::MAX)),
        Cell::Bool(m.ok),
        Cell::Int(i64::try_from(r.steps).unwrap_or(i64::MAX)),
        Cell::Float(r.wall_s),
        Cell::Str(run.sha256.clone()),
    ]);
    cells
}

/// Fly one planned run (a mission scenario through the autopilot), its series kept if asked.
fn fly(run: &PlannedRun, opts: &SweepOptions) -> Result<BatchResult, RunError> {
    let bo = BatchOptions {
        controller: None,
        seed: None,
        record_rate_hz: 0.0,
    };
    let series = if opts.keep_series {
        let path = opts
            .out
            .join("series")
            .join(format!("run-{:06}.parquet", run.index));
        let every = batch::record_every(opts.series_rate_hz, run.scenario.run.dt_s);
        Some(series::SeriesWriter::create(&path, every).map_err(RunError::Sink)?)
    } else {
        None
    };
    if run.scenario.mission.is_some() {
        Ok(mission_batch::run_with(&run.scenario, &bo, series, |_| {})?.0)
    } else {
        batch::run_with(&run.scenario, &bo, series, |_| {})
    }
}

/// The rows in a directory's journal (or, lacking one, its `runs.csv`), checked against
/// `cols`. A last line cut short by an interruption is dropped (and cut from the file).
fn read_rows(dir: &Path, cols: &[ColumnSpec]) -> Result<Vec<Vec<Cell>>, SweepError> {
    let journal = dir.join(JOURNAL);
    let path = if journal.exists() {
        journal
    } else {
        dir.join("runs.csv")
    };
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(at(&path, e)),
    };
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    if complete.len() < text.len() && path.ends_with(JOURNAL) {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(&path)
            .map_err(|e| at(&path, e))?;
        f.set_len(complete.len() as u64).map_err(|e| at(&path, e))?;
    }
    let mut lines = complete.lines();
    let header = lines.next().unwrap_or("");
    if header != csv_header(cols) {
        return Err(at(
            &path,
            "its columns are not this sweep's (a different sweep wrote it); use another --out",
        ));
    }
    lines
        .enumerate()
        .map(|(i, l)| {
            parse_csv_line(l, cols).map_err(|e| at(&path, format!("line {}: {e}", i + 2)))
        })
        .collect()
}

fn run_index(row: &[Cell]) -> usize {
    match row.first() {
        Some(Cell::Int(i)) => usize::try_from(*i).unwrap_or(usize::MAX),
        _ => usize::MAX,
    }
}

fn read_manifest(dir: &Path) -> Result<Option<Manifest>, SweepError> {
    let path = dir.join(MANIFEST);
    match std::fs::read_to_string(&path) {
        Ok(t) => serde_json::from_str(&t).map(Some).map_err(|e| at(&path, e)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(at(&path, e)),
    }
}

fn write_manifest(dir: &Path, m: &Manifest) -> Result<(), SweepError> {
    let path = dir.join(MANIFEST);
    let text = serde_json::to_string_pretty(m).map_err(|e| at(&path, e))?;
    std::fs::write(&path, text + "\n").map_err(|e| at(&path, e))
}

/// Run (or resume) `spec`'s sweep into `opts.out`.
pub fn run(
    spec: &Spec,
    opts: &SweepOptions,
    mut progress: impl FnMut(Progress),
) -> Result<SweepReport, SweepError> {
    let plan = spec.plan()?;
    let (cols, keys, labels) = columns(spec, &plan);
    let mut id_text = String::new();
    for r in &plan {
        id_text.push_str(&format!("{}:{}\n", r.index, r.sha256));
    }
    let mine: Vec<&PlannedRun> = plan
        .iter()
        .filter(|r| opts.shard.is_none_or(|s| s.contains(r.index)))
        .collect();
    let manifest = Manifest {
        format_version: 1,
        name: spec.name.clone(),
        spec_file: spec.path.display().to_string(),
        spec_sha256: sha256_hex(spec.text.as_bytes()),
        overrides: spec.cli_sets.clone(),
        sweep_id: sha256_hex(id_text.as_bytes()),
        total_runs: plan.len(),
        shard: opts.shard,
        runs_in_dir: mine.len(),
        columns: cols.clone(),
        key_columns: keys,
        label_columns: labels,
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        finished: false,
        merged_from: Vec::new(),
    };
    let out = &opts.out;
    std::fs::create_dir_all(out).map_err(|e| at(out, e))?;
    if opts.keep_series {
        let s = out.join("series");
        std::fs::create_dir_all(&s).map_err(|e| at(&s, e))?;
    }
    if let Some(old) = read_manifest(out)? {
        let same = old.sweep_id == manifest.sweep_id
            && old.shard == manifest.shard
            && old.columns == manifest.columns
            && old.crate_version == manifest.crate_version;
        if !same {
            return Err(at(
                &out.join(MANIFEST),
                format!(
                    "this directory holds another sweep ({}{}, chadc-sitl {}): its runs cannot be resumed by this one; use another --out or delete it",
                    old.name,
                    old.shard.map(|s| format!(" shard {s}")).unwrap_or_default(),
                    old.crate_version
                ),
            ));
        }
    }
    // What an earlier invocation finished.
    let planned: std::collections::HashMap<usize, &str> =
        mine.iter().map(|r| (r.index, r.sha256.as_str())).collect();
    let mut done: HashSet<usize> = HashSet::new();
    for r in read_rows(out, &cols)? {
        let i = run_index(&r);
        let sha = match r.last() {
            Some(Cell::Str(s)) => s.as_str(),
            _ => "",
        };
        if planned.get(&i) != Some(&sha) || !done.insert(i) {
            return Err(at(
                &out.join(JOURNAL),
                format!("run {i} is not one of this sweep's, or is there twice; use another --out"),
            ));
        }
    }
    write_manifest(out, &manifest)?;
    let journal_path = out.join(JOURNAL);
    let fresh = !journal_path.exists();
    let mut journal = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&journal_path)
        .map_err(|e| at(&journal_path, e))?;
    if fresh {
        writeln!(journal, "{}", csv_header(&cols)).map_err(|e| at(&journal_path, e))?;
    }
    let pending: Vec<&PlannedRun> = mine
        .iter()
        .copied()
        .filter(|r| !done.contains(&r.index))
        .collect();
    progress(Progress::Started {
        pending: pending.len(),
        done: done.len(),
    });
    let mut finished = 0;
    pool::run(
        pending.len(),
        opts.jobs,
        |i| fly(pending[i], opts).map(|r| row(spec, pending[i], &r)),
        |_, cells| {
            // One write per row: a failed one leaves at most a cut last line, which resuming
            // drops (and cuts from the file).
            let line = format!("{}\n", csv_line(&cells));
            journal
                .write_all(line.as_bytes())
                .and_then(|()| journal.flush())
                .map_err(|e| {
                    RunError::Sink(std::io::Error::new(
                        e.kind(),
                        format!(
                            "{}: writing failed: {e}; it holds {} rows of this invocation (and {} from before), whole; this run's row and the {} runs not flown yet are lost: run the sweep again with the same --out once there is room",
                            journal_path.display(),
                            finished,
                            done.len(),
                            pending.len() - finished - 1
                        ),
                    ))
                })?;
            finished += 1;
            progress(Progress::Finished {
                done: finished,
                pending: pending.len(),
            });
            Ok(())
        },
    )?;
    drop(journal);
    let mut rows = read_rows(out, &cols)?;
    if rows.len() != mine.len() {
        return Err(at(
            &journal_path,
            format!("{} rows for {} runs", rows.len(), mine.len()),
        ));
    }
    let files = output::write_outputs(out, &manifest, &mut rows).map_err(SweepError::Other)?;
    write_manifest(
        out,
        &Manifest {
            finished: true,
            ..manifest
        },
    )?;
    let ok = cols.iter().position(|c| c.name == "ok");
    Ok(SweepReport {
        dir: out.clone(),
        total_runs: plan.len(),
        runs_in_dir: mine.len(),
        ran: pending.len(),
        skipped: done.len(),
        not_ok: ok.map_or(0, |c| {
            rows.iter().filter(|r| r[c] == Cell::Bool(false)).count()
        }),
        files,
    })
}

/// Join finished shard directories of one sweep into `out`: the same outputs as one unsharded
/// run of it.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<SweepReport, SweepError> {
    if dirs.is_empty() {
        return Err(SweepError::Other(
            "merge: name at least one shard directory".into(),
        ));
    }
    let mut first: Option<Manifest> = None;
    let mut rows = Vec::new();
    let mut seen: HashSet<usize> = HashSet::new();
    let mut shards = HashSet::new();
    for d in dirs {
        let m = read_manifest(d)?.ok_or_else(|| at(d, "no sweep.json: not a sweep directory"))?;
        if !m.finished {
            return Err(at(
                d,
                format!(
                    "{} is not finished; run it again (it resumes) before merging",
                    m.shard
                        .map_or("the sweep".to_string(), |s| format!("shard {s}"))
                ),
            ));
        }
        if let Some(f) = &first
            && (f.sweep_id != m.sweep_id
                || f.columns != m.columns
                || f.crate_version != m.crate_version)
        {
            return Err(at(
                d,
                format!(
                    "holds another sweep than {} ({} with chadc-sitl {}, against {} with {})",
                    dirs[0].display(),
                    m.name,
                    m.crate_version,
                    f.name,
                    f.crate_version
                ),
            ));
        }
        if let Some(s) = m.shard
            && !shards.insert(s)
        {
            return Err(at(d, format!("shard {s} is given twice")));
        }
        for r in read_rows(d, &m.columns)? {
            if !seen.insert(run_index(&r)) {
                return Err(at(
                    d,
                    format!("run {} is in two directories", run_index(&r)),
                ));
            }
            rows.push(r);
        }
        first.get_or_insert(m);
    }
    let Some(m) = first else {
        return Err(SweepError::Other("merge: no directories".into()));
    };
    if rows.len() != m.total_runs {
        let missing: Vec<String> = (0..m.total_runs)
            .filter(|i| !seen.contains(i))
            .take(10)
            .map(|i| i.to_string())
            .collect();
        let count = m.shard.map_or(1, |s| s.count);
        let absent: Vec<String> = (1..=count)
            .filter(|k| !shards.contains(&Shard { index: *k, count }))
            .map(|k| format!("{k}/{count}"))
            .collect();
        return Err(SweepError::Other(format!(
            "merge: {} of the sweep's {} runs are missing (runs {}{}){}",
            m.total_runs - rows.len(),
            m.total_runs,
            missing.join(", "),
            if m.total_runs - rows.len() > 10 {
                ", ..."
            } else {
                ""
            },
            if absent.is_empty() {
                String::new()
            } else {
                format!("; shards not given: {}", absent.join(", "))
            }
        )));
    }
    std::fs::create_dir_all(out).map_err(|e| at(out, e))?;
    let merged = Manifest {
        shard: None,
        runs_in_dir: rows.len(),
        finished: true,
        merged_from: dirs.iter().map(|d| d.display().to_string()).collect(),
        ..m
    };
    let files = output::write_outputs(out, &merged, &mut rows).map_err(SweepError::Other)?;
    // The merged directory resumes like a finished sweep: its journal is its rows.
    let journal = out.join(JOURNAL);
    std::fs::copy(out.join("runs.csv"), &journal).map_err(|e| at(&journal, e))?;
    write_manifest(out, &merged)?;
    let ok = merged.columns.iter().position(|c| c.name == "ok");
    Ok(SweepReport {
        dir: out.to_path_buf(),
        total_runs: merged.total_runs,
        runs_in_dir: rows.len(),
        ran: 0,
        skipped: rows.len(),
        not_ok: ok.map_or(0, |c| {
            rows.iter().filter(|r| r[c] == Cell::Bool(false)).count()
        }),
        files,
    })
}
