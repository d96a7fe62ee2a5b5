//! The control laws this vehicle can fly, in one list, and [`build`], which makes one of them.
//!
//! Everything that names a law is derived from the list in [`controller_laws!`] below: the
//! [`ControllerKind`] enum and its `CTL_TYPE` value, the command-line and scenario name
//! (`--controller`, `controller.kind`), the label of reports and plots, the `CTL_TYPE`
//! parameter's range and description, and the constructor [`build`] calls.
//!
//! Adding a law is:
//! 1. its own file in `control/`: a type implementing [`Controller`] and a `boxed` constructor
//!    with the signature of [`Constructor`];
//! 2. one line in the list below (and a field for its gains in [`ControllerConfig`], validated
//!    in [`ControllerConfig::validate`]);
//! 3. its gains in the gain table (`autopilot/gain_table.rs`), with their rows in
//!    `autopilot/params.rs`.
//!
//! A `CTL_TYPE` value is the law's position in the list: append new laws, never reorder, or a
//! saved parameter file would select another law.

use serde::{Deserialize, Serialize};

use super::Controller;
use super::att_smc::{self, AttSmcGains};
use super::chadc::{self, Gains};
use crate::plant::PlantParams;

/// What a law's file provides to [`build`]: the law `kind` (one file may serve several kinds,
/// as `chadc.rs` serves CHADC sat, CHADC sign, SMC and DOFL), configured from `cfg`, for the
/// plant model `plant`.
pub type Constructor =
    fn(ControllerKind, &ControllerConfig, &PlantParams) -> Box<dyn Controller + Send>;

/// Declares the list of laws: `Variant = CTL_TYPE, "name", "label", constructor;`.
/// The first entry is the default law. Generates [`ControllerKind`] and
/// `ctl_type_description!()` (a string literal, for the parameter table's doc attribute).
macro_rules! controller_laws {
    (
        $(#[doc = $d0:literal])* $v0:ident = $c0:literal, $n0:literal, $l0:literal, $b0:path;
        $( $(#[doc = $d:literal])* $v:ident = $c:literal, $n:literal, $l:literal, $b:path; )*
    ) => {
        /// Which control law flies the vehicle. The discriminant is its `CTL_TYPE` value.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
        #[repr(i32)]
        pub enum ControllerKind {
            $(#[doc = $d0])*
            #[default]
            $v0 = $c0,
            $( $(#[doc = $d])* $v = $c, )*
        }

        impl ControllerKind {
            /// Every kind, in `CTL_TYPE` order.
            pub const ALL: &[ControllerKind] = &[ControllerKind::$v0 $(, ControllerKind::$v)*];

            /// Every command-line / file name, in `CTL_TYPE` order.
            pub const NAMES: &[&str] = &[$n0 $(, $n)*];

            /// The command-line / file name (`chadc-sat`, ...).
            pub fn name(self) -> &'static str {
                match self {
                    ControllerKind::$v0 => $n0,
                    $( ControllerKind::$v => $n, )*
                }
            }

            /// The label of reports and plots (`CHADC sat`, ...).
            pub fn label(self) -> &'static str {
                match self {
                    ControllerKind::$v0 => $l0,
                    $( ControllerKind::$v => $l, )*
                }
            }

            fn constructor(self) -> Constructor {
                match self {
                    ControllerKind::$v0 => $b0,
                    $( ControllerKind::$v => $b, )*
                }
            }
        }

        /// The `CTL_TYPE` parameter's description, as a string literal:
        /// `"Control law, switchable in flight: 0 chadc-sat, 1 chadc-sign, ..."`.
        macro_rules! ctl_type_description {
            () => {
                concat!("Control law, switchable in flight: ", $c0, " ", $n0 $(, ", ", $c, " ", $n)*)
            };
        }
        pub(crate) use ctl_type_description;
    };
}

controller_laws! {
    /// CHADC with `sat(S / phi)` switching (Eq. 38-53, docs/design.md 2.5).
    ChadcSat = 0, "chadc-sat", "CHADC sat", chadc::Chadc::boxed;
    /// CHADC with `sign(S)` switching.
    ChadcSign = 1, "chadc-sign", "CHADC sign", chadc::Chadc::boxed;
    /// Sliding mode control without the observer (every estimate zero, `sign`; docs/design.md 2.6).
    Smc = 2, "smc", "SMC", chadc::Chadc::boxed;
    /// Disturbance-observer-based feedback linearisation, all poles at -2 (docs/design.md 2.7).
    Dofl = 3, "dofl", "DOFL", chadc::Chadc::boxed;
    /// Our attitude sliding-mode law with the observer's estimates, under a position loop with
    /// acceleration and force feed-forward (`att_smc.rs`, docs/control/attitude-smc.md).
    AttSmc = 4, "att-smc", "Att-SMC", att_smc::AttSmc::boxed;
}

impl ControllerKind {
    /// The largest `CTL_TYPE` value (the parameter's range is `0 ..= CTL_TYPE_MAX`).
    pub const CTL_TYPE_MAX: i32 = Self::ALL.len() as i32 - 1;

    /// The `CTL_TYPE` parameter value.
    pub fn ctl_type(self) -> i32 {
        self as i32
    }

    /// From a `CTL_TYPE` parameter value.
    pub fn from_ctl_type(v: i32) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.ctl_type() == v)
    }

    /// From the command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.name() == s)
    }

    /// The names as prose, for messages: `chadc-sat, chadc-sign, smc or dofl`.
    pub fn names_in_prose() -> String {
        let n = Self::NAMES.len();
        let mut s = String::new();
        for (i, name) in Self::NAMES.iter().enumerate() {
            if i > 0 {
                s.push_str(if i + 1 == n { " or " } else { ", " });
            }
            s.push_str(name);
        }
        s
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown law name, with the list of known ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller '{0}': expected {names}", names = ControllerKind::names_in_prose())]
pub struct UnknownController(pub String);

impl std::str::FromStr for ControllerKind {
    type Err = UnknownController;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| UnknownController(s.to_string()))
    }
}

impl Serialize for ControllerKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for ControllerKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::from_name(&s).ok_or_else(|| serde::de::Error::unknown_variant(&s, Self::NAMES))
    }
}

/// Make the law `kind`, configured from `cfg` (its gains and limits; `cfg.kind` is not read),
/// for plant model `plant`. Allocates once; the law's update never allocates.
pub fn build(
    kind: ControllerKind,
    cfg: &ControllerConfig,
    plant: &PlantParams,
) -> Box<dyn Controller + Send> {
    (kind.constructor())(kind, cfg, plant)
}

/// Controller configuration: the active law and the gains of each.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// The law flying the vehicle.
    pub kind: ControllerKind,
    /// Gains of CHADC (sat and sign) and of SMC (which uses them with every estimate zero).
    pub chadc: Gains,
    /// Gains of DOFL.
    pub dofl: Gains,
    /// Gains of the attitude sliding-mode law (`att-smc`, and attitude targets flown directly).
    pub att_smc: AttSmcGains,
    /// Boundary layer `phi` of `sat(S / phi)` on both surfaces (docs/design.md 2.5).
    pub boundary_layer: f64,
    /// Below this thrust (N) `J_p J_a` counts as singular (Eq. 55) and the law refuses.
    pub min_thrust_n: f64,
    /// Above this |phi| (rad) `J_p J_a` counts as singular (Eq. 55).
    pub max_roll_rad: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: ControllerKind::ChadcSat,
            chadc: Gains::paper_chadc(),
            dofl: Gains::paper_dofl(),
            att_smc: AttSmcGains::default(),
            boundary_layer: 0.1,
            min_thrust_n: 0.1,
            max_roll_rad: 80f64.to_radians(),
        }
    }
}

impl ControllerConfig {
    /// Check every field; the message names it.
    pub fn validate(&self) -> Result<(), String> {
        self.chadc.validate("controller.chadc")?;
        self.dofl.validate("controller.dofl")?;
        self.att_smc.validate("controller.att_smc")?;
        if !(self.boundary_layer.is_finite() && self.boundary_layer > 0.0) {
            return Err(format!(
                "controller.boundary_layer must be > 0, got {}",
                self.boundary_layer
            ));
        }
        if !(self.min_thrust_n.is_finite() && self.min_thrust_n > 0.0) {
            return Err(format!(
                "controller.min_thrust_n must be > 0, got {}",
                self.min_thrust_n
            ));
        }
        if !(self.max_roll_rad.is_finite()
            && self.max_roll_rad > 0.0
            && self.max_roll_rad < std::f64::consts::FRAC_PI_2)
        {
            return Err(format!(
                "controller.max_roll_rad must be in (0, pi/2), got {}",
                self.max_roll_rad
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ctl_type_values_are_the_positions_in_the_list() {
        for (i, k) in ControllerKind::ALL.iter().enumerate() {
            assert_eq!(k.ctl_type(), i as i32, "{k}");
            assert_eq!(ControllerKind::from_ctl_type(i as i32), Some(*k));
            assert_eq!(ControllerKind::from_name(k.name()), Some(*k));
            assert_eq!(ControllerKind::NAMES[i], k.name());
            assert_eq!(
                build(*k, &ControllerConfig::default(), &PlantParams::default()).kind(),
                *k
            );
        }
        assert_eq!(
            ControllerKind::CTL_TYPE_MAX as usize,
            ControllerKind::ALL.len() - 1
        );
        assert_eq!(
            ControllerKind::from_ctl_type(ControllerKind::CTL_TYPE_MAX + 1),
            None
        );
        assert_eq!(ControllerKind::default(), ControllerKind::ALL[0]);
    }

    #[test]
    fn names_round_trip_through_serde_and_from_str_and_a_bad_one_lists_them_all() {
        for k in ControllerKind::ALL {
            let json = serde_json::to_string(k).unwrap_or_default();
            assert_eq!(json, format!("\"{}\"", k.name()));
            assert_eq!(serde_json::from_str::<ControllerKind>(&json).ok(), Some(*k));
            assert_eq!(k.name().parse::<ControllerKind>(), Ok(*k));
        }
        let e = "pid".parse::<ControllerKind>().unwrap_err().to_string();
        let e_serde = serde_json::from_str::<ControllerKind>("\"pid\"")
            .unwrap_err()
            .to_string();
        for n in ControllerKind::NAMES {
            assert!(e.contains(n) && e_serde.contains(n), "{e} / {e_serde}");
        }
        assert!(e.starts_with("unknown controller 'pid'"), "{e}");
    }

    #[test]
    fn the_ctl_type_description_lists_every_law_with_its_value() {
        let d = ctl_type_description!();
        for k in ControllerKind::ALL {
            assert!(d.contains(&format!("{} {}", k.ctl_type(), k.name())), "{d}");
        }
    }

    /// `tools/inject.py` is Python: it cannot import the list, so this checks its copy.
    #[test]
    fn inject_py_names_every_law() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        let inject = std::fs::read_to_string(root.join("tools/inject.py")).unwrap_or_default();
        let dict = ControllerKind::ALL
            .iter()
            .map(|k| format!("\"{}\": {}", k.name(), k.ctl_type()))
            .collect::<Vec<_>>()
            .join(", ");
        assert!(
            inject.contains(&format!("CONTROLLERS = {{{dict}}}")),
            "tools/inject.py should define CONTROLLERS = {{{dict}}}"
        );
    }
}
