//! Typed, validated configuration: a scenario file (TOML) holds everything a run needs. Every
//! section and field has a default (the paper's values for the plant and controller, calm air
//! for the disturbances), unknown fields are errors, and every error names the file and field.

use std::path::{Path, PathBuf};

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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Mean wind from t = 0 (m/s, NWU).
    pub mean_mps: [f64; 3],
    /// Gusts, in time order per axis.
    pub gust: Vec<GustConfig>,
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
    /// Where it was read from (not part of the file).
    #[serde(skip)]
    pub source: Option<PathBuf>,
}

impl Scenario {
    /// Read, parse and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse(&text, path)
    }

    /// Parse and validate scenario text; `path` is used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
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
        s.validate().map_err(|message| ConfigError::Invalid {
            path: path.to_path_buf(),
            message,
        })?;
        Ok(s)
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
        crate::disturbance::MeanWind::new(Vector3::from(self.wind.mean_mps), &self.wind.gust)?;
        crate::disturbance::FailureSchedule::new(&self.failure)?;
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
    fn empty_file_is_the_paper_plant_in_calm_air() {
        let s = Scenario::parse("", Path::new("x.toml")).unwrap();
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
