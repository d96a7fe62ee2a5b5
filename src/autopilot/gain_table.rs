//! The gain table: which parameter of [`super::params`] carries which gain of which law of
//! [`ControllerConfig`], declared per law.
//!
//! The vehicle reads it in both directions: at start-up every bound gain of the scenario's
//! configuration becomes its parameter's value ([`initial_values`]); a parameter write puts every
//! bound parameter back into the configuration ([`apply`]) and the simulation re-engages the law
//! in force if that changed it. A gain without a parameter keeps its configured value (DOFL has
//! no switching term, so its `k_hs` and `k_ps` stay 0).
//!
//! Adding a law's gains: one [`LawGains`] constant below with a row per parameter, and the
//! constant in [`GAIN_TABLE`].

use super::params::{Param, ParamTable};
use crate::control::{AttSmcGains, ControllerConfig, Gains};

/// One gain of a law's gain set `G`, bound to a parameter.
pub struct GainRow<G> {
    /// The parameter.
    pub param: Param,
    /// Read the gain.
    pub get: fn(&G) -> f64,
    /// Write the gain.
    pub set: fn(&mut G, f64),
}

/// The parameters of one law's gains.
pub struct LawGains<G: 'static> {
    /// Which part of the configuration this is (for messages and docs).
    pub what: &'static str,
    /// The gain set inside the controller configuration.
    pub get: fn(&ControllerConfig) -> G,
    /// Write the gain set back.
    pub put: fn(&mut ControllerConfig, G),
    /// One row per bound gain.
    pub rows: &'static [GainRow<G>],
}

/// `Variant => field` or `Variant => field[i]` rows of gain set `$g`.
macro_rules! gain_rows {
    ($g:ty { $( $p:ident => $f:ident $([$i:literal])? ),* $(,)? }) => {
        &[ $( GainRow::<$g> {
            param: Param::$p,
            get: |g: &$g| g.$f $([$i])?,
            set: |g: &mut $g, v: f64| g.$f $([$i])? = v,
        } ),* ]
    };
}

/// The gains shared by several laws: the boundary layer of CHADC sat.
pub const SHARED_GAINS: LawGains<ControllerConfig> = LawGains {
    what: "controller",
    get: |c| *c,
    put: |c, g| *c = g,
    rows: gain_rows!(ControllerConfig { CtlPhi => boundary_layer }),
};

/// CHADC sat, CHADC sign and SMC (which uses them with every estimate zero): `CTL_*`.
pub const CHADC_GAINS: LawGains<Gains> = LawGains {
    what: "controller.chadc",
    get: |c| c.chadc,
    put: |c, g| c.chadc = g,
    rows: gain_rows!(Gains {
        CtlCH => c_h,
        CtlKH => k_h,
        CtlKHs => k_hs,
        CtlC1 => c1,
        CtlC2 => c2,
        CtlC3 => c3,
        CtlKP => k_p,
        CtlKPs => k_ps,
        CtlLd1 => l_d[0],
        CtlLd2 => l_d[1],
        CtlLd3 => l_d[2],
        CtlLd4 => l_d[3],
        CtlLd5 => l_d[4],
    }),
};

/// DOFL: `DOFL_*`, no switching gains.
pub const DOFL_GAINS: LawGains<Gains> = LawGains {
    what: "controller.dofl",
    get: |c| c.dofl,
    put: |c, g| c.dofl = g,
    rows: gain_rows!(Gains {
        DoflCH => c_h,
        DoflKH => k_h,
        DoflC1 => c1,
        DoflC2 => c2,
        DoflC3 => c3,
        DoflKP => k_p,
        DoflLd1 => l_d[0],
        DoflLd2 => l_d[1],
        DoflLd3 => l_d[2],
        DoflLd4 => l_d[3],
        DoflLd5 => l_d[4],
    }),
};

/// The attitude sliding-mode law (`att-smc`, and attitude targets flown directly): `ASMC_*`.
pub const ATT_SMC_GAINS: LawGains<AttSmcGains> = LawGains {
    what: "controller.att_smc",
    get: |c| c.att_smc,
    put: |c, g| c.att_smc = g,
    rows: gain_rows!(AttSmcGains {
        AsmcCRp => c_rp,
        AsmcKRp => k_rp,
        AsmcKsRp => ks_rp,
        AsmcCY => c_y,
        AsmcKY => k_y,
        AsmcKsY => ks_y,
        AsmcPhi => phi,
        AsmcKPos => k_pos,
        AsmcKVel => k_vel,
        AsmcTiltMax => max_tilt_deg,
        AsmcLd1 => l_d[0],
        AsmcLd2 => l_d[1],
        AsmcLd3 => l_d[2],
        AsmcLd4 => l_d[3],
        AsmcLd5 => l_d[4],
    }),
};

impl<G: Copy> LawGains<G> {
    /// Every (parameter, value) pair of `g`.
    pub fn values<'a>(&'a self, g: &'a G) -> impl Iterator<Item = (Param, f64)> + 'a {
        self.rows.iter().map(move |r| (r.param, (r.get)(g)))
    }

    /// The gains in `table`, with `fixed`'s value for a gain without a parameter, and for a
    /// gain whose parameter holds what `fixed`'s value becomes as a parameter (a REAL32 holds
    /// 0.1 as 0.100000001: reading that back would change the law in force when nobody did).
    pub fn read(&self, table: &ParamTable, fixed: &G) -> G {
        let mut g = *fixed;
        for r in self.rows {
            let now = table.get(r.param);
            if table.validate(r.param, (r.get)(fixed)).ok() != Some(now) {
                (r.set)(&mut g, now.as_f64());
            }
        }
        g
    }

    /// Whether `p` carries one of these gains.
    pub fn contains(&self, p: Param) -> bool {
        self.rows.iter().any(|r| r.param == p)
    }
}

/// One law's gains, whatever their type: what the vehicle needs of a [`LawGains`].
pub trait GainBinding: Sync {
    /// Hand every (parameter, value) pair of `cfg`'s gains to `out`.
    fn each_value(&self, cfg: &ControllerConfig, out: &mut dyn FnMut(Param, f64));
    /// Overwrite `cfg`'s gains with the values in `table`.
    fn read_into(&self, table: &ParamTable, cfg: &mut ControllerConfig);
    /// Whether `p` carries one of these gains.
    fn binds(&self, p: Param) -> bool;
}

impl<G: Copy + Sync> GainBinding for LawGains<G> {
    fn each_value(&self, cfg: &ControllerConfig, out: &mut dyn FnMut(Param, f64)) {
        let g = (self.get)(cfg);
        for (p, v) in self.values(&g) {
            out(p, v);
        }
    }

    fn read_into(&self, table: &ParamTable, cfg: &mut ControllerConfig) {
        let g = self.read(table, &(self.get)(cfg));
        (self.put)(cfg, g);
    }

    fn binds(&self, p: Param) -> bool {
        self.contains(p)
    }
}

/// Every law's gains.
pub const GAIN_TABLE: &[&dyn GainBinding] =
    &[&SHARED_GAINS, &CHADC_GAINS, &DOFL_GAINS, &ATT_SMC_GAINS];

/// Whether `p` carries a gain of some law.
pub fn is_gain(p: Param) -> bool {
    GAIN_TABLE.iter().any(|b| b.binds(p))
}

/// Every (parameter, value) pair of `cfg`'s bound gains, for the start-up parameter table.
pub fn initial_values(cfg: &ControllerConfig) -> Vec<(Param, f64)> {
    let mut v = Vec::new();
    for b in GAIN_TABLE {
        b.each_value(cfg, &mut |p, x| v.push((p, x)));
    }
    v
}

/// `cfg` with every bound gain read from `table`.
pub fn apply(table: &ParamTable, cfg: &ControllerConfig) -> ControllerConfig {
    let mut c = *cfg;
    for b in GAIN_TABLE {
        b.read_into(table, &mut c);
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_gain_of_both_laws_is_a_parameter_with_the_paper_default() {
        let params = ParamTable::new();
        for (set, gains, n) in [
            (&CHADC_GAINS, Gains::paper_chadc(), 13),
            (&DOFL_GAINS, Gains::paper_dofl(), 11),
        ] {
            assert_eq!(set.values(&gains).count(), n);
            for (p, want) in set.values(&gains) {
                assert_eq!(params.f(p), want, "{} default", p.def().name);
            }
            assert_eq!(set.read(&params, &gains), gains);
        }
        let att = AttSmcGains::default();
        assert_eq!(ATT_SMC_GAINS.values(&att).count(), 15);
        for (p, want) in ATT_SMC_GAINS.values(&att) {
            assert_eq!(
                params.f(p),
                f64::from(want as f32),
                "{} default",
                p.def().name
            );
        }
        assert_eq!(ATT_SMC_GAINS.read(&params, &att), att);
        // DOFL has no switching term: no parameter could give it one.
        let cfg = apply(&params, &ControllerConfig::default());
        assert_eq!(cfg.dofl.k_ps, 0.0);
        assert_eq!(cfg.dofl.k_hs, 0.0);
    }

    /// CTL_PHI holds 0.1 as the REAL32 0.100000001: reading the table back must not change
    /// the configured 0.1 (that would re-engage CHADC sat on the first write of any gain).
    #[test]
    fn a_parameter_holding_the_configured_value_leaves_the_gain_exact() {
        let cfg = ControllerConfig::default();
        let mut t = ParamTable::new();
        for (p, v) in initial_values(&cfg) {
            assert!(t.set_initial(p, v).is_ok());
        }
        assert_ne!(t.f(Param::CtlPhi), cfg.boundary_layer, "REAL32 rounding");
        assert_eq!(apply(&t, &cfg), cfg);
        assert!(t.set(Param::CtlPhi, 0.25).is_ok());
        assert_eq!(apply(&t, &cfg).boundary_layer, 0.25);
    }

    #[test]
    fn a_parameter_is_bound_to_at_most_one_gain_and_every_binding_round_trips() {
        let mut seen = Vec::new();
        let cfg = ControllerConfig::default();
        for (p, _) in initial_values(&cfg) {
            assert!(!seen.contains(&p), "{} bound twice", p.def().name);
            seen.push(p);
        }
        // Write a distinct in-range value to every bound parameter and read it back.
        let mut t = ParamTable::new();
        for (i, p) in seen.iter().enumerate() {
            let d = p.def();
            let v = d.min + (d.max - d.min) * (i as f64 + 1.0) / (seen.len() as f64 + 2.0);
            assert!(t.set(*p, v).is_ok(), "{}", d.name);
        }
        let read = apply(&t, &cfg);
        for (p, v) in initial_values(&read) {
            assert_eq!(v, t.f(p), "{}", p.def().name);
            assert!(is_gain(p));
        }
        assert!(!is_gain(Param::CtlType) && !is_gain(Param::SimWindN));
    }
}
