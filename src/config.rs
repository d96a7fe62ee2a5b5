//! Typed, validated configuration: a scenario file (TOML) holds everything a run needs. Every
//! section and field has a default (the paper's values for the plant and controller, calm air
//! for the disturbances), unknown fields are errors, and every error names the file, the table,
//! the line and the field. [`overrides`] sets fields from the command line (`--set`) and sweeps.

pub mod overrides;

use std::path::{Path, PathBuf};

pub use overrides::{KeyPath, Override};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::control::ControllerConfig;
use crate::disturbance::{DragConfig, FailureConfig, GustConfig, TurbulenceConfig};
use crate::plant::{GroundConfig, PlantParams, RotorConfig};

/// A configuration problem, naming where it is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    /// (Not a `#[source]`: the message carries the cause, so a chain printer shows it once.)
    #[error("{path}: cannot read: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    /// The TOML is malformed, has an unknown field or a value of the wrong type.
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    /// A value is out of range.
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// The initial state (paper frame) and the dynamic extension's thrust.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialState {
    /// Position (m, NWU).
    pub pos_m: [f64; 3],
    /// Velocity (m/s, NWU).
    pub vel_mps: [f64; 3],
    /// Euler angles `(phi, theta, psi)` (deg).
    pub euler_deg: [f64; 3],
    /// Body rates `(p, q, r)` (rad/s).
    pub rates_radps: [f64; 3],
    /// Thrust `U1` (N); absent: hover thrust `m g`.
    pub u1_n: Option<f64>,
    /// Thrust rate `U1'` (N/s).
    pub u1_dot_nps: f64,
}

impl Default for InitialState {
    fn default() -> Self {
        InitialState {
            pos_m: [0.0, 0.0, 10.0],
            vel_mps: [0.0; 3],
            euler_deg: [0.0; 3],
            rates_radps: [0.0; 3],
            u1_n: None,
            u1_dot_nps: 0.0,
        }
    }
}

/// The headless run's setpoint (paper frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceConfig {
    /// Desired position `x_1d` (m, NWU).
    pub pos_m: [f64; 3],
    /// Desired heading `psi_d` (rad).
    pub yaw_rad: f64,
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        ReferenceConfig {
            pos_m: [0.0, 0.0, 10.0],
            yaw_rad: 0.0,
        }
    }
}

/// Mean wind: an initial level and gusts (Eq. 19).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Mean wind from t = 0 (m/s, NWU).
    pub mean_mps: [f64; 3],
    /// Gusts, in time order per axis.
    pub gust: Vec<GustConfig>,
    /// Multiplies the mean wind and every gust level (a sweep axis for wind strength; the
    /// turbulence has its own, `turbulence.w20_mps`).
    pub scale: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        WindConfig {
            mean_mps: [0.0; 3],
            gust: Vec::new(),
            scale: 1.0,
        }
    }
}

impl WindConfig {
    /// The initial mean wind (m/s, NWU) and the gusts with `scale` applied.
    pub fn scaled(&self) -> (Vector3<f64>, Vec<GustConfig>) {
        let k = self.scale;
        let gusts = self
            .gust
            .iter()
            .map(|g| GustConfig {
                x_mps: g.x_mps.map(|v| v * k),
                y_mps: g.y_mps.map(|v| v * k),
                z_mps: g.z_mps.map(|v| v * k),
                ..*g
            })
            .collect();
        (Vector3::from(self.mean_mps) * k, gusts)
    }
}

/// A flight plan flown headless: the vehicle starts landed and disarmed at the plan's home, takes
/// off in Mission mode and flies the plan through the scenario's disturbances, which start at
/// takeoff (their `t = 0` is the moment the controller engages).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionConfig {
    /// QGroundControl `.plan` or `QGC WPL 110` `.waypoints` file, relative to the scenario file.
    pub file: PathBuf,
}

/// The run itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// A short name for reports.
    pub name: String,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Integration and control step (s).
    pub dt_s: f64,
    /// Seed of every random source.
    pub seed: u64,
    /// The steady-state metric is taken from this time on (s; docs/design.md 2.12).
    pub steady_state_from_s: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            name: String::from("unnamed"),
            duration_s: 100.0,
            dt_s: 0.001,
            seed: 0,
            steady_state_from_s: 10.0,
        }
    }
}

/// Everything a simulation needs, as read from a scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    pub run: RunConfig,
    pub plant: PlantParams,
    pub rotors: RotorConfig,
    pub ground: GroundConfig,
    pub initial: InitialState,
    pub reference: ReferenceConfig,
    pub controller: ControllerConfig,
    pub wind: WindConfig,
    pub turbulence: TurbulenceConfig,
    pub drag: DragConfig,
    /// Scheduled rotor failures (`[[failure]]`).
    pub failure: Vec<FailureConfig>,
    /// Fly a flight plan instead of holding `reference` (`[mission]`).
    pub mission: Option<MissionConfig>,
    /// The navigation layer (`[nav]`: truth or the estimator; left out when default).
    #[serde(skip_serializing_if = "crate::nav::headless::NavScenario::is_default")]
    pub nav: crate::nav::headless::NavScenario,
    /// Scheduled sensor failures (`[[sensor_failure]]`; left out when none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub sensor_failure: Vec<crate::sensors::failure::SensorFailureConfig>,
    /// Where it was read from (not part of the file).
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

impl Scenario {
    /// Read, parse and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        Self::load_with(path, &[])
    }

    /// Read and parse a scenario file, apply `sets` in order, then validate.
    pub fn load_with(path: &Path, sets: &[Override]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse_with(&text, path, sets)
    }

    /// Parse and validate scenario text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        Self::parse_with(text, path, &[])
    }

    /// Parse scenario text, apply `sets` in order, then validate; `path` is used in messages.
    /// A file that sets nothing (empty, or only comments) is an error: it is almost always the
    /// wrong file, and would otherwise run the defaults under a name nobody chose.
    pub fn parse_with(text: &str, path: &Path, sets: &[Override]) -> Result<Self, ConfigError> {
        if toml::from_str::<toml::Table>(text).is_ok_and(|t| t.is_empty()) {
            return Err(ConfigError::Invalid {
                path: path.to_path_buf(),
                message: "the file sets nothing (it is empty or only comments); a scenario \
                          file sets at least one table, e.g. [run] with name = \"hover\" for the \
                          defaults (the paper's plant in calm air)"
                    .into(),
            });
        }
        let mut s: Scenario = toml::from_str(text).map_err(|e| {
            let message = e.to_string().trim_end().to_string();
            // Name the table the bad key sits in: toml reports the key, not its section.
            let section = e.span().and_then(|span| table_at(text, span.start));
            ConfigError::Parse {
                path: path.to_path_buf(),
                message: match section.as_deref() {
                    Some("") => format!("at the top level: {message}"),
                    Some(t) => format!("in [{t}]: {message}"),
                    None => message,
                },
            }
        })?;
        s.source = Some(path.to_path_buf());
        if !sets.is_empty() {
            s = s.set_fields(sets)?;
        }
        s.validate()
            .map_err(|message| s.located(Some(text), sets, message))?;
        Ok(s)
    }

    /// This scenario with `sets` applied in order and validated. A validation error names the
    /// override that caused it, or else the line of the scenario file (read again only then).
    pub fn with_overrides(&self, sets: &[Override]) -> Result<Self, ConfigError> {
        let s = self.set_fields(sets)?;
        s.validate().map_err(|message| {
            let text = s
                .source
                .as_ref()
                .and_then(|p| std::fs::read_to_string(p).ok());
            s.located(text.as_deref(), sets, message)
        })?;
        Ok(s)
    }

    /// Apply `sets` without validating: through the scenario's TOML form, so a key path names
    /// exactly what a file would.
    fn set_fields(&self, sets: &[Override]) -> Result<Self, ConfigError> {
        let invalid = |message: String| ConfigError::Invalid {
            path: self.source_path(),
            message,
        };
        let mut table = self.to_table().map_err(invalid)?;
        for o in sets {
            overrides::set(&mut table, &o.key, o.value.clone())
                .map_err(|e| invalid(format!("{}: {e}", o.origin)))?;
        }
        let mut s: Scenario = toml::Value::Table(table).try_into().map_err(|e| {
            let message = e.to_string().trim_end().replace('\n', " ");
            // Blame the override whose key the message names, else list them all.
            let named: Vec<&Override> = sets
                .iter()
                .filter(|o| {
                    o.key
                        .0
                        .last()
                        .is_some_and(|l| message.contains(&format!("`{}`", l.name)))
                })
                .collect();
            let who = if named.len() == 1 {
                named[0].origin.clone()
            } else {
                sets.iter()
                    .map(|o| o.origin.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            invalid(format!("{who}: {message}"))
        })?;
        s.source = self.source.clone();
        Ok(s)
    }

    /// The scenario as a TOML table (what a file holding exactly it would contain).
    pub fn to_table(&self) -> Result<toml::Table, String> {
        toml::Table::try_from(self).map_err(|e| format!("cannot write the scenario as TOML: {e}"))
    }

    /// The value of the field at `key`, as the scenario's TOML form has it.
    pub fn value_at(&self, key: &KeyPath) -> Option<toml::Value> {
        let t = self.to_table().ok()?;
        overrides::get(&t, key).cloned()
    }

    /// The resolved scenario: every field written out, the mission plan's path made absolute
    /// so the file can be run from anywhere, and the SHA-256 of exactly that text.
    pub fn resolved(&self) -> Result<Resolved, ConfigError> {
        let mut s = self.clone();
        if let (Some(m), Some(p)) = (s.mission.as_mut(), self.mission_path()) {
            m.file = std::path::absolute(&p).unwrap_or(p);
        }
        let text = toml::to_string(&s).map_err(|e| ConfigError::Invalid {
            path: self.source_path(),
            message: format!("cannot write the scenario as TOML: {e}"),
        })?;
        let sha256 = sha256_hex(text.as_bytes());
        Ok(Resolved { text, sha256 })
    }

    fn source_path(&self) -> PathBuf {
        self.source
            .clone()
            .unwrap_or_else(|| PathBuf::from("<scenario>"))
    }

    /// A validation message placed: the table, and the line of the file the field is written on
    /// or the override that set it.
    fn located(&self, text: Option<&str>, sets: &[Override], message: String) -> ConfigError {
        let path = self.source_path();
        let Some(key) = KeyPath::leading(&message) else {
            return ConfigError::Invalid { path, message };
        };
        let is_table = self.value_at(&key).is_some_and(|v| v.is_table());
        let table = if is_table {
            key.as_table()
        } else {
            key.parent_table()
        };
        let table = if table.is_empty() {
            "at the top level".to_string()
        } else {
            format!("in [{table}]")
        };
        let by = sets
            .iter()
            .rev()
            .find(|o| key.starts_with(&o.key) || o.key.starts_with(&key));
        let place = match (by, text.and_then(|t| overrides::line_of(t, &key))) {
            (Some(o), _) => format!("set by {}", o.origin),
            (None, Some(line)) => format!("line {line}"),
            (None, None) => "not written in the file (its default)".to_string(),
        };
        ConfigError::Invalid {
            path,
            message: format!("{table}, {place}: {message}"),
        }
    }

    /// Check every value; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let r = &self.run;
        if !(r.dt_s.is_finite() && r.dt_s > 0.0 && r.dt_s <= 0.1) {
            return Err(format!("run.dt_s must be in (0, 0.1] s, got {}", r.dt_s));
        }
        if (r.dt_s * 1e6 - (r.dt_s * 1e6).round()).abs() > 1e-6 {
            return Err(format!(
                "run.dt_s must be a whole number of microseconds, got {}",
                r.dt_s
            ));
        }
        if !(r.duration_s.is_finite() && r.duration_s > 0.0 && r.duration_s <= 1e7) {
            return Err(format!(
                "run.duration_s must be in (0, 1e7] s, got {}",
                r.duration_s
            ));
        }
        if !(r.steady_state_from_s.is_finite()
            && r.steady_state_from_s >= 0.0
            && r.steady_state_from_s < r.duration_s)
        {
            return Err(format!(
                "run.steady_state_from_s must be >= 0 and below run.duration_s ({} s), so the metric window holds steps; got {}",
                r.duration_s, r.steady_state_from_s
            ));
        }
        self.plant.validate()?;
        self.rotors.validate()?;
        self.controller.validate()?;
        self.turbulence.validate()?;
        self.drag.validate()?;
        let i = &self.initial;
        for (name, v) in [
            ("pos_m", i.pos_m),
            ("vel_mps", i.vel_mps),
            ("euler_deg", i.euler_deg),
            ("rates_radps", i.rates_radps),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(format!("initial.{name} must be finite"));
            }
        }
        if let Some(u1) = i.u1_n
            && !(u1.is_finite() && u1 > 0.0)
        {
            return Err(format!(
                "initial.u1_n must be > 0 (Eq. 55 is singular at U1 = 0), got {u1}"
            ));
        }
        if self.reference.pos_m.iter().any(|x| !x.is_finite())
            || !self.reference.yaw_rad.is_finite()
        {
            return Err("reference.pos_m and reference.yaw_rad must be finite".into());
        }
        if !(self.wind.scale.is_finite() && self.wind.scale >= 0.0) {
            return Err(format!(
                "wind.scale must be a finite number >= 0, got {}",
                self.wind.scale
            ));
        }
        if self.wind.mean_mps.iter().any(|x| !x.is_finite()) {
            return Err("wind.mean_mps must be finite".into());
        }
        let (mean, gusts) = self.wind.scaled();
        crate::disturbance::MeanWind::new(mean, &gusts)?;
        crate::disturbance::FailureSchedule::new(&self.failure)?;
        self.nav.validate()?;
        crate::sensors::failure::validate_schedule(&self.sensor_failure)?;
        if let Some(m) = &self.mission
            && m.file.as_os_str().is_empty()
        {
            return Err("mission.file must name a .plan or .waypoints file".into());
        }
        Ok(())
    }

    /// The mission plan's path, resolved against the scenario file's directory.
    pub fn mission_path(&self) -> Option<PathBuf> {
        let m = self.mission.as_ref()?;
        let base = self
            .source
            .as_ref()
            .and_then(|p| p.parent())
            .unwrap_or(Path::new("."));
        Some(if m.file.is_absolute() {
            m.file.clone()
        } else {
            base.join(&m.file)
        })
    }

    /// The seed of the turbulence: its own if given, else the run's.
    pub fn turbulence_seed(&self) -> u64 {
        self.turbulence.seed.unwrap_or(self.run.seed)
    }
}

/// A scenario written out in full, and the SHA-256 of that text (hex), which is what
/// `sha256sum` prints for the file holding it.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    pub text: String,
    pub sha256: String,
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// The table a TOML error at byte `offset` sits in: the `[table]` or `[[array]]` header in
/// force there, or, when the offset is inside a header itself (a misspelt or repeated table
/// name), the table that header's last name belongs to ("" for the top level).
fn table_at(text: &str, offset: usize) -> Option<String> {
    let before = text.get(..offset.min(text.len()))?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let partial = before[line_start..].trim_start();
    if let Some(inside) = partial.strip_prefix('[') {
        // In a header: the names before the one at `offset` are its parent table.
        let inside = inside.strip_prefix('[').unwrap_or(inside);
        return Some(inside.trim().trim_end_matches('.').trim().to_string());
    }
    before[..line_start].lines().rev().find_map(|l| {
        let l = l.trim();
        let inner = l.strip_prefix("[[").and_then(|r| r.strip_suffix("]]"));
        let inner = inner.or_else(|| l.strip_prefix('[').and_then(|r| r.split(']').next()));
        inner
            .map(|t| t.trim().to_string())
            .filter(|t| !t.is_empty())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_refused_and_one_table_gives_the_paper_plant_in_calm_air() {
        for text in ["", "  \n", "# only a comment\n\n# and another\n"] {
            let e = Scenario::parse(text, Path::new("x.toml"))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("x.toml: the file sets nothing"), "{e}");
        }
        let s = Scenario::parse("[run]\nname = \"calm\"\n", Path::new("x.toml")).unwrap();
        assert_eq!(s.plant, PlantParams::default());
        assert!(!s.turbulence.enabled && s.wind.gust.is_empty() && s.failure.is_empty());
        assert_eq!(s.controller.chadc.k_ps, 80.0);
    }

    #[test]
    fn misspelt_field_names_file_field_and_expected() {
        let err = Scenario::parse("[run]\ndurration_s = 5.0\n", Path::new("mission/bad.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("mission/bad.toml: in [run]:"), "{err}");
        assert!(err.contains("durration_s"), "{err}");
        assert!(err.contains("duration_s"), "expected names listed: {err}");
        assert!(err.contains("line 2"), "{err}");
        let text = "[drag]   # comment\nenabled = true\n\n[[failure]]\nt_s = 1.0\nrotors = [1]\neffectivenes = 0.5\n";
        let err = Scenario::parse(text, Path::new("f.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("f.toml: in [failure]:") && err.contains("effectiveness"),
            "{err}"
        );
    }

    #[test]
    fn a_misspelt_or_repeated_table_name_is_placed_where_that_name_sits() {
        let err = |text: &str| {
            Scenario::parse(text, Path::new("t.toml"))
                .unwrap_err()
                .to_string()
        };
        let e = err("[run]\nduration_s = 5.0\n\n[plnat]\nmass_kg = 1.0\n");
        assert!(
            e.starts_with("t.toml: at the top level:")
                && e.contains("plnat")
                && e.contains("plant"),
            "{e}"
        );
        let e = err("[run]\nduration_s = 5.0\n[controller.dolf]\nk_p = 1.0\n");
        assert!(
            e.starts_with("t.toml: in [controller]:") && e.contains("dolf") && e.contains("dofl"),
            "{e}"
        );
        let e = err("[run]\nduration_s = 5.0\n[plant]\nmass_kg = 1.0\n[run]\nseed = 2\n");
        assert!(e.starts_with("t.toml: at the top level:"), "{e}");
        let e = err(
            "[run]\nduration_s = 5.0\n[[  failure ]]\nt_s = 1.0\nrotors = [1]\neffectiveness = 0.5\n[[failure]]\nbad = 1\n",
        );
        assert!(
            e.starts_with("t.toml: in [failure]:") && e.contains("bad"),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_and_bad_values_are_named() {
        let err = Scenario::parse("[plant]\nmass_kg = \"heavy\"\n", Path::new("a.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("mass_kg") && err.contains("a.toml"), "{err}");
        let err = Scenario::parse("[plant]\nmass_kg = -1.0\n", Path::new("a.toml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("plant.mass_kg"), "{err}");
        let err = Scenario::parse(
            "[[failure]]\nt_s = 5.0\nrotors = [7]\neffectiveness = 0.5\n",
            Path::new("a.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("failure[0].rotors"), "{err}");
        let err = Scenario::parse("[controller.chadc]\nc_h = 1.0\n", Path::new("a.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("missing field"),
            "partial gain tables are refused: {err}"
        );
    }

    /// The resolved form is the scenario: read back, it is equal field for field, and its hash
    /// is the hash of the text.
    #[test]
    fn a_resolved_scenario_reads_back_as_the_same_scenario() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission");
        for f in [
            "paper/scenario1.toml",
            "paper/scenario1-no-turbulence.toml",
            "paper/scenario2.toml",
            "square-gusts.toml",
        ] {
            let s = Scenario::load(&root.join(f)).unwrap_or_else(|e| panic!("{e}"));
            let r = s.resolved().unwrap();
            assert_eq!(r.sha256, sha256_hex(r.text.as_bytes()));
            let mut back = Scenario::parse(&r.text, Path::new("resolved.toml")).unwrap();
            back.source = s.source.clone();
            if let (Some(m), Some(p)) = (back.mission.as_mut(), s.mission_path()) {
                assert!(m.file.is_absolute(), "{f}: {:?}", m.file);
                assert_eq!(
                    std::fs::canonicalize(&m.file).unwrap(),
                    std::fs::canonicalize(p).unwrap()
                );
                m.file = s.mission.as_ref().unwrap().file.clone();
            }
            assert_eq!(back, s, "{f}");
        }
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn overrides_set_fields_and_are_blamed_for_what_they_break() {
        let base = Scenario::parse("[run]\nname = \"x\"\n", Path::new("b.toml")).unwrap();
        let o = |a: &str| Override::parse_cli(a).unwrap();
        let s = base
            .with_overrides(&[
                o("controller.kind=smc"),
                o("wind.gust[0].t1_s=1"),
                o("wind.gust[0].t2_s=2"),
                o("wind.gust[0].x_mps=-3"),
                o("wind.scale=2"),
            ])
            .unwrap();
        assert_eq!(s.controller.kind, crate::control::ControllerKind::Smc);
        assert_eq!(s.wind.gust[0].x_mps, Some(-3.0));
        assert_eq!(s.wind.scaled().1[0].x_mps, Some(-6.0));
        let e = base
            .with_overrides(&[o("run.duration_s=5"), o("run.steady_state_from_s=9")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("in [run], set by --set run.steady_state_from_s=9"),
            "{e}"
        );
        let e = base
            .with_overrides(&[o("drag.enabled=maybe")])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--set drag.enabled=maybe") && e.contains("bool"),
            "{e}"
        );
    }

    #[test]
    fn shipped_paper_scenarios_parse() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper");
        for f in [
            "scenario1.toml",
            "scenario1-no-turbulence.toml",
            "scenario2.toml",
        ] {
            let s = Scenario::load(&root.join(f)).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.run.dt_s, 0.001, "{f}");
        }
    }
}
