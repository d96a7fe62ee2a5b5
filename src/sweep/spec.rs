//! A sweep specification (TOML) and its expansion into runs.
//!
//! ```toml
//! name = "gains"                                   # optional: the file's stem
//! scenarios = ["../paper/scenario1.toml"]          # relative to this file
//! controllers = ["chadc-sat", "smc"]               # optional: each scenario's own
//! seeds = { first = 1, last = 20 }                 # or a list; optional: each scenario's own
//! [set]                                            # every run (before the axes)
//! "run.duration_s" = 50.0
//! [grid]                                           # product axes
//! "controller.chadc.k_ps" = [40.0, 80.0, 160.0]
//! "failure[0].effectiveness" = [0.95, 0.9]
//! [[case]]                                         # a list axis: each case is one point
//! name = "k_ps halved"
//! controller = "chadc-sat"
//! "controller.chadc.k_ps" = 40.0
//! ```
//!
//! Runs are the product scenarios x cases x controllers x grid x seeds, numbered in that order
//! (the last grid key varies fastest, seeds innermost; grid keys in alphabetical order). A key is
//! any scenario field as a dotted path, quoted or written as nested tables.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::config::{KeyPath, Override, Scenario, overrides};
use crate::control::ControllerKind;

/// A problem with a sweep specification.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("{path}: cannot read: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(transparent)]
    Scenario(#[from] crate::config::ConfigError),
}

/// One product axis: a key and its values.
#[derive(Debug, Clone)]
pub struct Axis {
    pub key: KeyPath,
    pub values: Vec<toml::Value>,
    /// Where it is written (`spec.toml: line 9, [grid]`).
    pub origin: String,
}

/// One case of the list axis.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub sets: Vec<Override>,
    /// Whether the case fixes the controller.
    pub sets_controller: bool,
}

/// A parsed specification.
#[derive(Debug, Clone)]
pub struct Spec {
    pub path: PathBuf,
    pub text: String,
    pub name: String,
    /// The scenarios with `[set]` and the command line's `--set` applied.
    pub scenarios: Vec<Scenario>,
    pub controllers: Vec<ControllerKind>,
    pub cases: Vec<Case>,
    pub grid: Vec<Axis>,
    pub seeds: Option<Vec<u64>>,
    /// `--set` overrides from the command line (recorded in the manifest).
    pub cli_sets: Vec<String>,
}

/// One run of the sweep, resolved.
#[derive(Debug, Clone)]
pub struct PlannedRun {
    pub index: usize,
    pub case: Option<usize>,
    pub scenario: Scenario,
    pub sha256: String,
}

/// The largest sweep accepted (a typo in a range would otherwise plan billions of runs). Every
/// run is resolved and held in memory before any flies, and every row is read back for the
/// outputs: about 1.4 kB a run planned (tests/bounds.rs measures it), so a sweep at this bound
/// plans in about 130 MB.
pub const MAX_RUNS: usize = 100_000;

fn line_at(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Every key of the document flattened to a dotted path (`grid.controller.chadc.k_ps`,
/// `case[1].name`), with the line it is written on.
fn key_lines(text: &str) -> HashMap<String, usize> {
    fn walk(text: &str, prefix: &str, t: &toml::de::DeTable<'_>, out: &mut HashMap<String, usize>) {
        for (k, v) in t.iter() {
            let path = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            out.insert(path.clone(), line_at(text, k.span().start));
            match v.get_ref() {
                toml::de::DeValue::Table(t) => walk(text, &path, t, out),
                toml::de::DeValue::Array(a) => {
                    for (i, e) in a.iter().enumerate() {
                        let p = format!("{path}[{i}]");
                        out.insert(p.clone(), line_at(text, e.span().start));
                        if let toml::de::DeValue::Table(t) = e.get_ref() {
                            walk(text, &p, t, out);
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let mut out = HashMap::new();
    if let Ok(doc) = toml::de::DeTable::parse(text) {
        walk(text, "", doc.get_ref(), &mut out);
    }
    out
}

/// `table` flattened to (dotted key, leaf value); a table value is walked into, anything else
/// (an array too) is a leaf.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in table {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten(&path, t, out),
            other => out.push((path, other.clone())),
        }
    }
}

impl Spec {
    /// Read and check a specification; `cli_sets` (from `--set`) apply to every scenario after
    /// its `[set]`.
    pub fn load(path: &Path, cli_sets: &[Override]) -> Result<Spec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|cause| SpecError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse(&text, path, cli_sets)
    }

    /// Parse and check specification text; `path` locates the scenario files and is used in
    /// messages.
    pub fn parse(text: &str, path: &Path, cli_sets: &[Override]) -> Result<Spec, SpecError> {
        let invalid = |message: String| SpecError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let lines = key_lines(text);
        let at = |key: &str, table: &str| match lines.get(key) {
            Some(l) => format!("{}: line {l}, [{table}]", path.display()),
            None => format!("{}: [{table}]", path.display()),
        };
        let mut doc: toml::Table =
            toml::from_str(text).map_err(|e| invalid(e.to_string().trim_end().to_string()))?;
        const KNOWN: [&str; 7] = [
            "name",
            "scenarios",
            "controllers",
            "seeds",
            "set",
            "grid",
            "case",
        ];
        if let Some(k) = doc.keys().find(|k| !KNOWN.contains(&k.as_str())) {
            let line = lines
                .get(k.as_str())
                .map(|l| format!("line {l}: "))
                .unwrap_or_default();
            return Err(invalid(format!(
                "{line}unknown key '{k}', expected one of {}",
                KNOWN.join(", ")
            )));
        }
        let type_err = |key: &str, want: &str| {
            let line = lines
                .get(key)
                .map(|l| format!("line {l}: "))
                .unwrap_or_default();
            invalid(format!("{line}'{key}' must be {want}"))
        };
        let name = match doc.remove("name") {
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into()),
            Some(toml::Value::String(s)) => s,
            Some(_) => return Err(type_err("name", "a string")),
        };
        let base = path.parent().unwrap_or(Path::new("."));
        let scenario_files: Vec<PathBuf> = match doc.remove("scenarios") {
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .into_iter()
                .map(|v| match v {
                    toml::Value::String(s) => Ok(base.join(s)),
                    _ => Err(type_err("scenarios", "a list of file names")),
                })
                .collect::<Result<_, _>>()?,
            _ => return Err(type_err("scenarios", "a non-empty list of scenario files")),
        };
        let controllers: Vec<ControllerKind> = match doc.remove("controllers") {
            None => Vec::new(),
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .iter()
                .map(|v| {
                    v.as_str()
                        .and_then(ControllerKind::from_name)
                        .ok_or_else(|| {
                            type_err(
                                "controllers",
                                &format!("a list of controller names ({})", controller_names()),
                            )
                        })
                })
                .collect::<Result<_, _>>()?,
            Some(_) => return Err(type_err("controllers", "a non-empty list")),
        };
        let seeds = match doc.remove("seeds") {
            None => None,
            Some(toml::Value::Array(a)) if !a.is_empty() => Some(
                a.iter()
                    .map(|v| {
                        v.as_integer()
                            .and_then(|i| u64::try_from(i).ok())
                            .ok_or_else(|| type_err("seeds", "a list of integers >= 0"))
                    })
                    .collect::<Result<Vec<u64>, _>>()?,
            ),
            Some(toml::Value::Table(t)) => {
                let get = |k: &str| {
                    t.get(k)
                        .and_then(|v| v.as_integer())
                        .and_then(|i| u64::try_from(i).ok())
                };
                match (get("first"), get("last"), t.len()) {
                    (Some(a), Some(b), 2) if a <= b && b - a < MAX_RUNS as u64 => {
                        Some((a..=b).collect())
                    }
                    _ => {
                        return Err(type_err(
                            "seeds",
                            "a list or { first = A, last = B } with 0 <= A <= B",
                        ));
                    }
                }
            }
            Some(_) => return Err(type_err("seeds", "a list or { first = A, last = B }")),
        };
        // [set] and --set, on every scenario.
        let mut sets = Vec::new();
        match doc.remove("set") {
            None => {}
            Some(toml::Value::Table(t)) => {
                let mut flat = Vec::new();
                flatten("", &t, &mut flat);
                for (k, v) in flat {
                    sets.push(Override {
                        key: KeyPath::parse(&k).map_err(|e| invalid(format!("[set]: {e}")))?,
                        value: v,
                        origin: at(&format!("set.{k}"), "set"),
                    });
                }
            }
            Some(_) => return Err(type_err("set", "a table")),
        }
        sets.extend(cli_sets.iter().cloned());
        let scenarios: Vec<Scenario> = scenario_files
            .iter()
            .map(|f| Scenario::load_with(f, &sets))
            .collect::<Result<_, _>>()?;
        for (i, s) in scenarios.iter().enumerate() {
            if let Some(j) = scenarios[..i].iter().position(|o| o.run.name == s.run.name) {
                return Err(invalid(format!(
                    "scenarios {} and {} are both named '{}': give each its own [run] name, the runs table tells them apart by it",
                    scenario_files[j].display(),
                    scenario_files[i].display(),
                    s.run.name
                )));
            }
        }
        let mut grid = Vec::new();
        match doc.remove("grid") {
            None => {}
            Some(toml::Value::Table(t)) => {
                let mut flat = Vec::new();
                flatten("", &t, &mut flat);
                for (k, v) in flat {
                    let origin = at(&format!("grid.{k}"), "grid");
                    let values = match v {
                        toml::Value::Array(a) if !a.is_empty() => a,
                        _ => {
                            return Err(invalid(format!(
                                "{origin}: '{k}' must list its values, e.g. [40.0, 80.0]"
                            )));
                        }
                    };
                    grid.push(Axis {
                        key: KeyPath::parse(&k).map_err(|e| invalid(format!("{origin}: {e}")))?,
                        values,
                        origin,
                    });
                }
            }
            Some(_) => return Err(type_err("grid", "a table")),
        }
        let mut cases = Vec::new();
        match doc.remove("case") {
            None => {}
            Some(toml::Value::Array(a)) => {
                for (i, v) in a.into_iter().enumerate() {
                    let toml::Value::Table(mut t) = v else {
                        return Err(type_err("case", "an array of tables ([[case]])"));
                    };
                    let origin = at(&format!("case[{i}]"), &format!("[case] #{}", i + 1));
                    let given_name = match t.remove("name") {
                        None => None,
                        Some(toml::Value::String(s)) => Some(s),
                        Some(_) => return Err(invalid(format!("{origin}: name must be a string"))),
                    };
                    let mut case_sets = Vec::new();
                    let mut sets_controller = false;
                    if let Some(c) = t.remove("controller") {
                        if let toml::Value::Table(inner) = c {
                            // `controller.chadc.k_ps = ...` written as a dotted key: a field.
                            t.insert("controller".into(), toml::Value::Table(inner));
                        } else {
                            let kind = c.as_str().and_then(ControllerKind::from_name).ok_or_else(
                                || {
                                    invalid(format!(
                                        "{origin}: controller must be one of {}",
                                        controller_names()
                                    ))
                                },
                            )?;
                            sets_controller = true;
                            case_sets.push(Override {
                                key: KeyPath::parse("controller.kind").map_err(invalid)?,
                                value: toml::Value::String(kind.name().into()),
                                origin: origin.clone(),
                            });
                        }
                    }
                    let mut flat = Vec::new();
                    flatten("", &t, &mut flat);
                    for (k, v) in flat {
                        let key =
                            KeyPath::parse(&k).map_err(|e| invalid(format!("{origin}: {e}")))?;
                        sets_controller |= key.to_string() == "controller.kind";
                        let line = lines
                            .get(&format!("case[{i}].{k}"))
                            .map(|l| format!("{}: line {l}, [[case]] #{}", path.display(), i + 1))
                            .unwrap_or_else(|| origin.clone());
                        case_sets.push(Override {
                            key,
                            value: v,
                            origin: line,
                        });
                    }
                    let name = given_name.unwrap_or_else(|| case_name(&case_sets));
                    cases.push(Case {
                        name,
                        sets: case_sets,
                        sets_controller,
                    });
                }
            }
            Some(_) => return Err(type_err("case", "an array of tables ([[case]])")),
        }
        // One meaning per key: an axis must not also be fixed elsewhere.
        for a in &grid {
            let k = a.key.to_string();
            if let Some(s) = sets.iter().find(|s| s.key == a.key) {
                return Err(invalid(format!(
                    "{}: '{k}' is a grid axis and also set by {}; it can be only one",
                    a.origin, s.origin
                )));
            }
            if let Some(c) = cases.iter().find(|c| c.sets.iter().any(|s| s.key == a.key)) {
                return Err(invalid(format!(
                    "{}: '{k}' is a grid axis and also set by case '{}'; it can be only one",
                    a.origin, c.name
                )));
            }
            if (k == "controller.kind" && !controllers.is_empty())
                || (k == "run.seed" && seeds.is_some())
            {
                return Err(invalid(format!(
                    "{}: '{k}' is given by `controllers` / `seeds` already",
                    a.origin
                )));
            }
        }
        for o in &sets {
            let k = o.key.to_string();
            let by_axis = (k == "run.seed" && seeds.is_some())
                || (k == "controller.kind"
                    && (!controllers.is_empty() || cases.iter().any(|c| c.sets_controller)));
            let by_case = cases.iter().find(|c| c.sets.iter().any(|s| s.key == o.key));
            if by_axis || by_case.is_some() {
                return Err(invalid(format!(
                    "{}: '{k}' is also varied by the sweep ({}); it can be only one",
                    o.origin,
                    by_case.map_or("`seeds` / `controllers`".to_string(), |c| format!(
                        "case '{}'",
                        c.name
                    ))
                )));
            }
        }
        if !controllers.is_empty() && cases.iter().any(|c| c.sets_controller) {
            return Err(invalid(
                "cases fix the controller and `controllers` lists them too: use one of the two"
                    .into(),
            ));
        }
        let mut names = std::collections::HashSet::new();
        if let Some(c) = cases.iter().find(|c| !names.insert(c.name.clone())) {
            return Err(invalid(format!("two cases are named '{}'", c.name)));
        }
        Ok(Spec {
            path: path.to_path_buf(),
            text: text.to_string(),
            name,
            scenarios,
            controllers,
            cases,
            grid,
            seeds,
            cli_sets: cli_sets.iter().map(|o| o.origin.clone()).collect(),
        })
    }

    /// Runs in the sweep.
    pub fn len(&self) -> usize {
        self.axis_sizes()
            .iter()
            .fold(1usize, |n, (_, k)| n.saturating_mul(*k))
    }

    /// Each axis of the product and its length (for the message refusing a sweep too large).
    fn axis_sizes(&self) -> Vec<(String, usize)> {
        let mut out = vec![("scenarios".to_string(), self.scenarios.len())];
        if !self.cases.is_empty() {
            out.push(("case".into(), self.cases.len()));
        }
        if !self.controllers.is_empty() {
            out.push(("controllers".into(), self.controllers.len()));
        }
        for a in &self.grid {
            out.push((format!("grid.\"{}\"", a.key), a.values.len()));
        }
        if let Some(s) = &self.seeds {
            out.push(("seeds".into(), s.len()));
        }
        out
    }

    /// Whether the sweep has no runs (never, for a parsed spec).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The overrides of run `index` (after the scenario's `[set]` and `--set`), and its case.
    fn run_sets(&self, index: usize) -> (usize, Option<usize>, Vec<Override>) {
        let mut rest = index;
        let n_seeds = self.seeds.as_ref().map_or(1, Vec::len);
        let seed = rest % n_seeds;
        rest /= n_seeds;
        let mut grid_ix = vec![0; self.grid.len()];
        for (a, slot) in self.grid.iter().zip(grid_ix.iter_mut()).rev() {
            *slot = rest % a.values.len();
            rest /= a.values.len();
        }
        let n_ctl = self.controllers.len().max(1);
        let ctl = rest % n_ctl;
        rest /= n_ctl;
        let n_cases = self.cases.len().max(1);
        let case = rest % n_cases;
        rest /= n_cases;
        let scenario = rest;
        let mut sets = Vec::new();
        let case = (!self.cases.is_empty()).then_some(case);
        if let Some(c) = case {
            sets.extend(self.cases[c].sets.iter().cloned());
        }
        if let Some(k) = self.controllers.get(ctl) {
            sets.push(Override {
                key: KeyPath(vec![
                    overrides::Segment {
                        name: "controller".into(),
                        index: None,
                    },
                    overrides::Segment {
                        name: "kind".into(),
                        index: None,
                    },
                ]),
                value: toml::Value::String(k.name().into()),
                origin: format!("{}: controllers", self.path.display()),
            });
        }
        for (a, &i) in self.grid.iter().zip(&grid_ix) {
            sets.push(Override {
                key: a.key.clone(),
                value: a.values[i].clone(),
                origin: format!("{} = {}", a.origin, a.values[i]),
            });
        }
        if let Some(s) = self.seeds.as_ref().and_then(|v| v.get(seed)) {
            sets.push(Override {
                key: KeyPath(vec![
                    overrides::Segment {
                        name: "run".into(),
                        index: None,
                    },
                    overrides::Segment {
                        name: "seed".into(),
                        index: None,
                    },
                ]),
                value: toml::Value::Integer(i64::try_from(*s).unwrap_or(i64::MAX)),
                origin: format!("{}: seeds", self.path.display()),
            });
        }
        (scenario, case, sets)
    }

    /// Resolve every run (each scenario with its overrides, validated), in run order.
    pub fn plan(&self) -> Result<Vec<PlannedRun>, SpecError> {
        let n = self.len();
        if n > MAX_RUNS {
            let axes: Vec<String> = self
                .axis_sizes()
                .iter()
                .map(|(name, k)| format!("{name} ({k})"))
                .collect();
            let n = if n == usize::MAX {
                "more than 2^64".to_string()
            } else {
                n.to_string()
            };
            return Err(SpecError::Invalid {
                path: self.path.clone(),
                message: format!(
                    "{n} runs ({}) is more than the {MAX_RUNS} a sweep may have: fewer seeds or grid values, or split it into several sweeps",
                    axes.join(" x ")
                ),
            });
        }
        (0..n)
            .map(|index| {
                let (s, case, sets) = self.run_sets(index);
                let scenario = self.scenarios[s].with_overrides(&sets)?;
                let opts = crate::runner::batch::BatchOptions {
                    record_rate_hz: 0.0,
                    ..Default::default()
                };
                crate::runner::batch::check_bounds(&scenario, &opts).map_err(|m| {
                    SpecError::Invalid {
                        path: self.path.clone(),
                        message: format!("run {index}: {m}"),
                    }
                })?;
                let sha256 = scenario.resolved()?.sha256;
                Ok(PlannedRun {
                    index,
                    case,
                    scenario,
                    sha256,
                })
            })
            .collect()
    }

    /// The scenario fields the sweep varies besides the controller and the seed: grid keys, then
    /// case keys, each once.
    pub fn swept_keys(&self) -> Vec<KeyPath> {
        let mut keys: Vec<KeyPath> = Vec::new();
        let skip = ["controller.kind", "run.seed"];
        for k in self.grid.iter().map(|a| &a.key).chain(
            self.cases
                .iter()
                .flat_map(|c| c.sets.iter().map(|s| &s.key)),
        ) {
            if !skip.contains(&k.to_string().as_str()) && !keys.contains(k) {
                keys.push(k.clone());
            }
        }
        keys
    }
}

/// Every controller's name, for messages.
pub fn controller_names() -> String {
    ControllerKind::names_in_prose()
}

/// A case's name from what it sets: `chadc-sat k_ps=40`.
fn case_name(sets: &[Override]) -> String {
    let parts: Vec<String> = sets
        .iter()
        .map(|o| {
            let leaf = o.key.0.last().map(|s| s.name.as_str()).unwrap_or("");
            if leaf == "kind" {
                overrides::value_text(&o.value, true)
            } else {
                format!("{leaf}={}", overrides::value_text(&o.value, true))
            }
        })
        .collect();
    if parts.is_empty() {
        "default".into()
    } else {
        parts.join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/sweeps")
    }

    fn parse(text: &str) -> Result<Spec, SpecError> {
        Spec::parse(text, &dir().join("t.toml"), &[])
    }

    #[test]
    fn the_product_is_numbered_scenario_case_controller_grid_seed() {
        let s = parse(
            "scenarios = [\"../paper/scenario1-no-turbulence.toml\"]\n\
             controllers = [\"chadc-sat\", \"smc\"]\n\
             seeds = { first = 1, last = 3 }\n\
             [set]\nrun.duration_s = 20.0\n\
             [grid]\n\"controller.chadc.k_ps\" = [40.0, 80.0]\nwind.scale = [0.5, 1.0]\n",
        )
        .unwrap();
        assert_eq!(s.len(), 2 * 2 * 2 * 3);
        let plan = s.plan().unwrap();
        let r = |i: usize| &plan[i].scenario;
        assert_eq!(r(0).run.seed, 1);
        assert_eq!(r(2).run.seed, 3);
        assert_eq!(r(0).run.duration_s, 20.0);
        // Grid keys alphabetical, the last fastest: k_ps then wind.scale.
        assert_eq!((r(0).controller.chadc.k_ps, r(0).wind.scale), (40.0, 0.5));
        assert_eq!((r(3).controller.chadc.k_ps, r(3).wind.scale), (40.0, 1.0));
        assert_eq!((r(6).controller.chadc.k_ps, r(6).wind.scale), (80.0, 0.5));
        assert_eq!(r(11).controller.kind, ControllerKind::ChadcSat);
        assert_eq!(r(12).controller.kind, ControllerKind::Smc);
        assert_eq!(
            s.swept_keys()
                .iter()
                .map(|k| k.to_string())
                .collect::<Vec<_>>(),
            ["controller.chadc.k_ps", "wind.scale"]
        );
        assert_ne!(plan[0].sha256, plan[1].sha256);
    }

    #[test]
    fn cases_are_a_list_named_by_what_they_set() {
        let s = parse(
            "scenarios = [\"../paper/scenario1-no-turbulence.toml\"]\n\
             [[case]]\ncontroller = \"smc\"\n\
             [[case]]\nname = \"half\"\ncontroller = \"chadc-sat\"\n\"controller.chadc.k_ps\" = 40.0\n\
             [[case]]\ncontroller.chadc.k_ps = 20.0\n",
        )
        .unwrap();
        assert_eq!(s.len(), 3);
        let names: Vec<&str> = s.cases.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["smc", "half", "k_ps=20"]);
        let plan = s.plan().unwrap();
        assert_eq!(plan[1].scenario.controller.chadc.k_ps, 40.0);
        assert_eq!(
            plan[2].scenario.controller.kind,
            ControllerKind::ChadcSat,
            "the file's"
        );
    }

    #[test]
    fn errors_name_the_file_line_and_key() {
        // Structure is checked when parsed, every run's values when planned.
        let e = |t: &str| match parse(t) {
            Err(e) => e.to_string(),
            Ok(s) => s.plan().map(|_| ()).unwrap_err().to_string(),
        };
        let base = "scenarios = [\"../paper/scenario1-no-turbulence.toml\"]\n";
        let m = e(&format!(
            "{base}[grid]\n\"controller.chadc.k_ps\" = [40.0, -1.0]\n"
        ));
        assert!(
            m.contains("t.toml: line 3, [grid]") && m.contains("controller.chadc.k_ps"),
            "{m}"
        );
        let m = e(&format!(
            "{base}[grid]\n\"controller.chadc.k_pss\" = [40.0]\n"
        ));
        assert!(m.contains("k_pss") && m.contains("line 3"), "{m}");
        let m = e(&format!("{base}seed = [1]\n"));
        assert!(
            m.contains("line 2") && m.contains("unknown key 'seed'"),
            "{m}"
        );
        let m = e(&format!("{base}controllers = [\"pid\"]\n"));
        assert!(m.contains("chadc-sat") && m.contains("line 2"), "{m}");
        let m = e(&format!(
            "{base}[set]\nrun.seed = 2\n[grid]\nrun.seed = [1, 2]\n"
        ));
        assert!(m.contains("only one"), "{m}");
        let m = e(&format!("{base}seeds = [1, 2]\n[set]\nrun.seed = 2\n"));
        assert!(m.contains("line 4, [set]") && m.contains("only one"), "{m}");
        let m = e(&format!(
            "{base}[set]\n\"controller.chadc.k_p\" = 2.0\n[[case]]\n\"controller.chadc.k_p\" = 3.0\n"
        ));
        assert!(m.contains("case 'k_p=3'"), "{m}");
        let m = e("scenarios = []\n");
        assert!(m.contains("non-empty list"), "{m}");
        let m = e(&format!("{base}[grid]\nwind.scale = 2.0\n"));
        assert!(m.contains("must list its values"), "{m}");
    }

    #[test]
    fn the_shipped_paper_monte_carlo_is_1000_runs_of_five_controller_sets() {
        let s = Spec::load(&dir().join("paper-mc.toml"), &[]).unwrap();
        assert_eq!(s.len(), 1000);
        let plan = s.plan().unwrap();
        let kinds: Vec<(ControllerKind, f64)> = (0..5)
            .map(|c| {
                let r = &plan[c * 200].scenario;
                (r.controller.kind, r.controller.chadc.k_ps)
            })
            .collect();
        assert_eq!(
            kinds,
            [
                (ControllerKind::ChadcSat, 80.0),
                (ControllerKind::ChadcSign, 80.0),
                (ControllerKind::Smc, 80.0),
                (ControllerKind::Dofl, 80.0),
                (ControllerKind::ChadcSat, 40.0),
            ]
        );
        assert!(plan.iter().all(|r| r.scenario.turbulence.enabled));
        assert_eq!(
            (plan[0].scenario.run.seed, plan[199].scenario.run.seed),
            (1, 200)
        );
    }
}
