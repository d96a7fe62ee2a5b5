//! A finished sweep's outputs, from its rows alone (so a merge of shards writes what the
//! unsharded run writes): `runs.csv`, `runs.parquet`, `summary.md` (median, IQR and worst per
//! group) and one box plot per metric.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::table::{Cell, ColumnSpec, csv_header, csv_line, write_parquet};
use crate::control::ControllerKind;
use crate::report::envelope::quantile;
use crate::report::number;
use crate::report::plots::{BoxSpec, controller_color, draw_boxes};

/// The metrics summarised and plotted, with what each is.
pub const METRICS: [(&str, &str); 2] = [
    (
        "max_pos_error_norm_m",
        "the paper's metric: the largest ||p - p_d|| (m) from run.steady_state_from_s on, every step",
    ),
    (
        "rms_pos_error_norm_m",
        "the RMS of ||p - p_d|| (m) over the same window",
    ),
];

/// A slice of the runs: shard `index` of `count` (1-based) takes the runs whose number is
/// `index - 1` modulo `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// From `K/N`, `1 <= K <= N`.
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || format!("--shard '{s}': expected K/N with 1 <= K <= N, e.g. 2/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether run `i` is in this shard.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// `sweep.json`: what a sweep directory holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format_version: u32,
    pub name: String,
    pub spec_file: String,
    /// SHA-256 of the specification file's text.
    pub spec_sha256: String,
    /// `--set` overrides given on the command line.
    pub overrides: Vec<String>,
    /// SHA-256 over every run's number and resolved scenario's SHA-256: equal ids, equal runs.
    pub sweep_id: String,
    pub total_runs: usize,
    /// The slice this directory holds (none: every run).
    pub shard: Option<Shard>,
    pub runs_in_dir: usize,
    pub columns: Vec<ColumnSpec>,
    /// The columns that tell groups apart (every run of a group differs only in its seed).
    pub key_columns: Vec<String>,
    /// Those of them a group's label names when they vary (a case's own fields are said by its
    /// name).
    pub label_columns: Vec<String>,
    pub crate_version: String,
    pub finished: bool,
    /// The shard directories a merge read.
    #[serde(default)]
    pub merged_from: Vec<String>,
}

/// One group's runs.
struct Group {
    label: String,
    controller: Option<ControllerKind>,
    rows: Vec<usize>,
}

fn col(m: &Manifest, name: &str) -> Option<usize> {
    m.columns.iter().position(|c| c.name == name)
}

/// Groups in order of their first run, labelled by the key columns that differ between groups
/// (`chadc-sat, k_ps=40`).
fn groups(m: &Manifest, rows: &[Vec<Cell>]) -> Vec<Group> {
    let keys: Vec<usize> = m.key_columns.iter().filter_map(|k| col(m, k)).collect();
    let varying: Vec<usize> = keys
        .iter()
        .copied()
        .filter(|&k| m.label_columns.contains(&m.columns[k].name))
        .filter(|&k| rows.iter().any(|r| r[k] != rows[0][k]))
        .collect();
    let ctl = col(m, "controller");
    let mut out: Vec<(Vec<String>, Group)> = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let key: Vec<String> = keys.iter().map(|&k| r[k].text()).collect();
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, g)) => g.rows.push(i),
            None => {
                let parts: Vec<String> = varying
                    .iter()
                    .map(|&k| {
                        let name = &m.columns[k].name;
                        let v = r[k].text();
                        if ["scenario", "case", "controller"].contains(&name.as_str()) {
                            v
                        } else {
                            // The key without its top table when it is deep:
                            // chadc.k_ps=40, wind.scale=0.5.
                            let short = match name.split_once('.') {
                                Some((_, rest)) if rest.contains('.') => rest,
                                _ => name.as_str(),
                            };
                            format!("{short}={v}")
                        }
                    })
                    .collect();
                let label = if parts.is_empty() {
                    "all runs".to_string()
                } else {
                    parts.join(", ")
                };
                let controller = ctl.and_then(|c| ControllerKind::from_name(&r[c].text()));
                out.push((
                    key,
                    Group {
                        label,
                        controller,
                        rows: vec![i],
                    },
                ));
            }
        }
    }
    out.into_iter().map(|(_, g)| g).collect()
}

/// Write `runs.csv`, `runs.parquet`, `summary.md` and the box plots into `dir` from `rows`
/// (sorted here by run number). Returns the files written.
pub fn write_outputs(
    dir: &Path,
    m: &Manifest,
    rows: &mut [Vec<Cell>],
) -> Result<Vec<PathBuf>, String> {
    let run_col = col(m, "run").ok_or("no run column")?;
    rows.sort_by_key(|r| match r[run_col] {
        Cell::Int(i) => i,
        _ => i64::MAX,
    });
    let mut files = Vec::new();
    let csv_path = dir.join("runs.csv");
    let mut csv = csv_header(&m.columns);
    csv.push('\n');
    for r in rows.iter() {
        csv.push_str(&csv_line(r));
        csv.push('\n');
    }
    std::fs::write(&csv_path, csv).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    files.push(csv_path);
    let pq = dir.join("runs.parquet");
    write_parquet(&pq, &m.columns, rows)?;
    files.push(pq);

    let groups = groups(m, rows);
    let ok_col = col(m, "ok");
    let seed_col = col(m, "seed");
    let wall_col = col(m, "wall_s");
    let mut md = String::new();
    let _ = writeln!(md, "# Sweep `{}`: {} runs\n", m.name, rows.len());
    let where_from = if !m.merged_from.is_empty() {
        format!("merged from {} shard directories", m.merged_from.len())
    } else if let Some(s) = m.shard {
        format!("shard {s} of the sweep's {} runs", m.total_runs)
    } else {
        "every run".to_string()
    };
    let wall: f64 = wall_col
        .map(|c| rows.iter().filter_map(|r| r[c].as_f64()).sum())
        .unwrap_or(0.0);
    let _ = writeln!(
        md,
        "Specification `{}` (SHA-256 `{}`){}, run by chadc-sitl {}; {where_from}. Sweep id `{}`. \
         Simulation wall time summed over the runs: {:.1} s. One row per run in `runs.csv` and \
         `runs.parquet`; each row's `scenario_sha256` is the SHA-256 of its resolved scenario.\n",
        m.spec_file,
        m.spec_sha256,
        if m.overrides.is_empty() {
            String::new()
        } else {
            format!(" with {}", m.overrides.join(" "))
        },
        m.crate_version,
        m.sweep_id,
        wall
    );
    for (metric, what) in METRICS {
        let Some(mc) = col(m, metric) else { continue };
        let _ = writeln!(md, "## `{metric}`\n\n{what}.\n");
        let _ = writeln!(
            md,
            "| group | runs | not ok | median | IQR (25 % .. 75 %) | worst (seed) |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        let mut boxes = Vec::new();
        for g in &groups {
            let vals: Vec<f64> = g
                .rows
                .iter()
                .map(|&i| rows[i][mc].as_f64().unwrap_or(f64::NAN))
                .collect();
            let not_ok = ok_col.map_or(0, |c| {
                g.rows
                    .iter()
                    .filter(|&&i| rows[i][c] == Cell::Bool(false))
                    .count()
            });
            let mut finite: Vec<f64> = vals.iter().copied().filter(|v| v.is_finite()).collect();
            let (q1, med, q3) = (
                quantile(&mut finite, 0.25),
                quantile(&mut finite, 0.5),
                quantile(&mut finite, 0.75),
            );
            // The worst run: the largest value, a non-finite one counting as the largest.
            let worst = g.rows.iter().copied().max_by(|&a, &b| {
                let va = rows[a][mc].as_f64().unwrap_or(f64::NAN);
                let vb = rows[b][mc].as_f64().unwrap_or(f64::NAN);
                let key = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
                key(va).total_cmp(&key(vb))
            });
            let worst_text = worst.map_or(String::from("-"), |w| {
                let v = rows[w][mc].as_f64().unwrap_or(f64::NAN);
                let seed = seed_col.map(|c| rows[w][c].text()).unwrap_or_default();
                format!("{} (seed {seed})", sig(v))
            });
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} .. {} | {} |",
                g.label,
                g.rows.len(),
                not_ok,
                sig(med),
                sig(q1),
                sig(q3),
                worst_text
            );
            boxes.push(BoxSpec {
                label: g.label.clone(),
                color: controller_color(g.controller.unwrap_or_default()),
                values: vals,
            });
        }
        let _ = writeln!(md);
        let png = dir.join(format!("box_{metric}.png"));
        draw_boxes(
            &png,
            &format!("{} - {} ({} runs)", metric, m.name, rows.len()),
            metric,
            &boxes,
        )
        .map_err(|e| e.to_string())?;
        let _ = writeln!(
            md,
            "![{metric}]({})\n",
            png.file_name()
                .map(|f| f.to_string_lossy())
                .unwrap_or_default()
        );
        files.push(png);
    }
    let _ = writeln!(
        md,
        "Box plots: the box spans the quartiles with the median as a thick line, whiskers reach \
         the furthest runs within 1.5 IQR of the box, circles are the runs beyond them; one colour \
         per controller. \"not ok\": runs that did not stay under control (see `ok` in the README)."
    );
    let md_path = dir.join("summary.md");
    std::fs::write(&md_path, md).map_err(|e| format!("{}: {e}", md_path.display()))?;
    files.push(md_path);
    Ok(files)
}

/// Four significant digits, plain.
fn sig(v: f64) -> String {
    if !v.is_finite() {
        return number(v);
    }
    let digits = if v == 0.0 {
        3
    } else {
        (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize
    };
    format!("{v:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_partition_the_runs() {
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
        for bad in ["0/4", "5/4", "4", "a/b", "1/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let shards: Vec<Shard> = (1..=4).map(|k| Shard { index: k, count: 4 }).collect();
        for i in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.contains(i)).count(), 1);
        }
        assert_eq!(sig(1.04321), "1.043");
        assert_eq!(sig(0.000123456), "0.0001235");
        assert_eq!(sig(1234.4), "1234");
    }
}
