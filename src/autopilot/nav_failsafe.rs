//! Failsafes on navigation, as PX4's commander does them for a multicopter: position loss
//! (mode fallback to Land while the position dead-reckons, Descend when it is gone), height
//! loss (Descend), and the messages for a height-source fallback (EKF2_HGT_REF), a lost or
//! regained GPS and a lost or regained compass (heading continues, no mode change).
//!
//! A pure function of time and state ([`evaluate`]): the previous [`NavFailsafeState`], what the
//! estimator says now ([`NavView`]) and the vehicle's mode give the next state and a
//! [`NavDecision`] (a mode to enter, texts to say). The commander applies the decision with one
//! call per step. PX4's rules (docs/nav.md "Failsafes"):
//!
//! - A mode that needs a position (Mission, Hold, Return, Takeoff, Position, Offboard) cannot
//!   run when the local position is invalid: the estimator's horizontal position flag is off, or
//!   its accuracy `eph` is worse than `COM_POS_FS_EPH` (with PX4's 2.5x hysteresis on recovery).
//!   After the condition has held `COM_POS_FS_DELAY` seconds, the mode falls back to Land, which
//!   needs only the relaxed position (flag on, any accuracy), else to Descend (no position at all,
//!   shown as AUTO.LAND as PX4 does). Land itself, entered so or chosen by the user, falls back
//!   to Descend when the relaxed position goes. Without a height (the height flag off), every
//!   mode but Descend falls back to Descend.
//! - When the position is good again, a fallback that the user has not overridden returns to the
//!   mode it replaced (PX4's mode fallback clears with its condition).
//! - Texts: CRITICAL "Failsafe activated: ..." for each fallback; WARNING for the GPS, the
//!   compass and the height source.

use super::events::Severity;
use super::mode::FlightMode;
use crate::nav::{HeightSource, NavFlags};

/// Hysteresis factor on COM_POS_FS_EPH when the position recovers (PX4's estimator check).
pub const EPH_RECOVERY_FACTOR: f64 = 2.5;

/// What the estimator says, as the commander sees it. `Default` is "no estimator": every
/// check passes (the autopilot's own unit tests, the paper's scenarios).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavView {
    /// An estimator runs and the rest of this is meaningful.
    pub known: bool,
    /// Its validity flags.
    pub flags: NavFlags,
    /// Horizontal accuracy (m).
    pub eph_m: f64,
    /// Height source in use.
    pub height_source: HeightSource,
    /// The GPS delivers good fixes (health bit and freshness).
    pub gps_ok: bool,
    /// The magnetometer delivers good samples.
    pub mag_ok: bool,
}

/// The parameters (COM_POS_FS_DELAY, COM_POS_FS_EPH).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavFailsafeConfig {
    /// COM_POS_FS_DELAY (µs).
    pub delay_us: u64,
    /// COM_POS_FS_EPH (m; negative: accuracy never invalidates).
    pub eph_max_m: f64,
}

/// Why a fallback was entered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fallback {
    /// Land: the position only dead-reckons (relaxed position valid).
    Land,
    /// Descend: no position (or no height) at all; AUTO.LAND on the wire.
    Descend,
}

/// The state carried from one evaluation to the next.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavFailsafeState {
    /// Since when the local position has been invalid (µs).
    pos_invalid_since_us: Option<u64>,
    /// The position counted invalid last time (for the eph hysteresis).
    pos_invalid: bool,
    /// The fallback in force, and the mode it replaced.
    active: Option<(Fallback, FlightMode)>,
    /// What was last reported.
    height_source: Option<HeightSource>,
    gps_ok: Option<bool>,
    mag_ok: Option<bool>,
}

impl NavFailsafeState {
    /// The fallback in force, if any.
    pub fn active(&self) -> Option<Fallback> {
        self.active.map(|(f, _)| f)
    }
}

/// The vehicle, as this check needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavInput {
    /// Now (µs).
    pub time_us: u64,
    /// Armed and flying under closed-loop control.
    pub airborne: bool,
    /// The mode now.
    pub mode: FlightMode,
    /// The estimator.
    pub nav: NavView,
}

/// Most texts one evaluation says.
pub const MAX_TEXTS: usize = 4;

/// What to do now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavDecision {
    /// Enter this mode (a fallback, or back from one).
    pub mode: Option<FlightMode>,
    /// Enter it as this fallback (None: a return to the replaced mode).
    pub fallback: Option<Fallback>,
    /// Say these, in order.
    pub texts: [Option<(Severity, &'static str)>; MAX_TEXTS],
}

impl NavDecision {
    fn say(&mut self, severity: Severity, text: &'static str) {
        if let Some(slot) = self.texts.iter_mut().find(|t| t.is_none()) {
            *slot = Some((severity, text));
        }
    }

    /// The texts, in order.
    pub fn texts(&self) -> impl Iterator<Item = (Severity, &'static str)> + '_ {
        self.texts.iter().flatten().copied()
    }
}

/// Whether `mode` needs a (strict) local position (PX4's mode requirements).
pub fn needs_position(mode: FlightMode) -> bool {
    !matches!(mode, FlightMode::Land)
}

/// The next state and the decision. See the module docs.
pub fn evaluate(
    prev: NavFailsafeState,
    input: &NavInput,
    config: &NavFailsafeConfig,
) -> (NavFailsafeState, NavDecision) {
    let mut s = prev;
    let mut d = NavDecision::default();
    let nav = input.nav;
    if !nav.known {
        return (NavFailsafeState::default(), d);
    }

    // Messages on sensor and height-source changes (once per change, first state silent).
    if s.gps_ok.is_some_and(|was| was != nav.gps_ok) {
        if nav.gps_ok {
            d.say(Severity::Warning, "GPS regained");
        } else {
            d.say(Severity::Warning, "GPS lost: dead reckoning");
        }
    }
    s.gps_ok = Some(nav.gps_ok);
    if s.mag_ok.is_some_and(|was| was != nav.mag_ok) {
        if nav.mag_ok {
            d.say(Severity::Warning, "Compass regained");
        } else {
            d.say(
                Severity::Warning,
                "Compass lost: heading continues on the gyroscope",
            );
        }
    }
    s.mag_ok = Some(nav.mag_ok);
    if s.height_source.is_some_and(|was| was != nav.height_source) {
        d.say(
            Severity::Warning,
            match nav.height_source {
                HeightSource::Baro => "Height source: barometer",
                HeightSource::Gnss => "Height source: GNSS",
                HeightSource::None => "Height source: none, dead reckoning",
            },
        );
    }
    s.height_source = Some(nav.height_source);

    // Position validity with the accuracy limit and its recovery hysteresis.
    let eph_limit = if s.pos_invalid {
        config.eph_max_m / EPH_RECOVERY_FACTOR
    } else {
        config.eph_max_m
    };
    let eph_bad = config.eph_max_m >= 0.0 && (nav.eph_m > eph_limit || nav.eph_m.is_nan());
    let relaxed_ok = nav.flags.pos_horiz;
    let strict_ok = relaxed_ok && !eph_bad;
    let height_ok = nav.flags.pos_vert;
    s.pos_invalid = !strict_ok;
    let t = input.time_us;
    if strict_ok && height_ok {
        s.pos_invalid_since_us = None;
    } else {
        s.pos_invalid_since_us.get_or_insert(t);
    }
    let held = s
        .pos_invalid_since_us
        .is_some_and(|since| t - since >= config.delay_us);

    if !input.airborne {
        s.active = None;
        return (s, d);
    }
    // A user mode change out of the fallback's Land ends it (PX4: takeover).
    if s.active.is_some() && input.mode != FlightMode::Land {
        s.active = None;
    }
    match s.active {
        None => {
            if held && needs_position(input.mode) {
                let f = if relaxed_ok && height_ok {
                    Fallback::Land
                } else {
                    Fallback::Descend
                };
                s.active = Some((f, input.mode));
                enter(&mut d, f);
            } else if held && !(relaxed_ok && height_ok) && input.mode == FlightMode::Land {
                // Land itself needs the relaxed position and a height (PX4's mode
                // requirements): a Land the user chose descends without them.
                s.active = Some((Fallback::Descend, FlightMode::Land));
                enter(&mut d, Fallback::Descend);
            }
        }
        Some((Fallback::Land, replaced)) => {
            if strict_ok && height_ok {
                s.active = None;
                d.mode = Some(replaced);
                d.say(Severity::Warning, "Position regained: failsafe cleared");
            } else if !(relaxed_ok && height_ok) {
                s.active = Some((Fallback::Descend, replaced));
                enter(&mut d, Fallback::Descend);
            }
        }
        Some((Fallback::Descend, replaced)) => {
            if strict_ok && height_ok {
                s.active = None;
                if replaced != FlightMode::Land {
                    d.mode = Some(replaced);
                }
                d.say(Severity::Warning, "Position regained: failsafe cleared");
            }
        }
    }
    (s, d)
}

fn enter(d: &mut NavDecision, f: Fallback) {
    d.mode = Some(FlightMode::Land);
    d.fallback = Some(f);
    d.say(
        Severity::Critical,
        match f {
            Fallback::Land => "Failsafe activated: position lost, switching to Land",
            Fallback::Descend => "Failsafe activated: Autopilot disengaged, switching to Descend",
        },
    );
}

#[cfg(test)]
impl NavView {
    /// An estimator that vouches for everything (0.5 m accuracy, GNSS height): the scripted
    /// tests' starting point.
    pub(crate) fn all_valid() -> Self {
        NavView {
            known: true,
            flags: NavFlags {
                attitude: true,
                heading: true,
                velocity_horiz: true,
                velocity_vert: true,
                pos_horiz: true,
                pos_vert: true,
                global: true,
                dead_reckoning: false,
                gps_glitch: false,
            },
            eph_m: 0.5,
            height_source: HeightSource::Gnss,
            gps_ok: true,
            mag_ok: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CFG: NavFailsafeConfig = NavFailsafeConfig {
        delay_us: 1_000_000,
        eph_max_m: 5.0,
    };

    fn good() -> NavView {
        NavView::all_valid()
    }

    /// Evaluate a script: `(time_s, mode, nav)` rows, the mode following the decisions.
    struct Run {
        s: NavFailsafeState,
        mode: FlightMode,
        texts: Vec<&'static str>,
        modes: Vec<(f64, FlightMode)>,
    }

    impl Run {
        fn new(mode: FlightMode) -> Self {
            Run {
                s: NavFailsafeState::default(),
                mode,
                texts: Vec::new(),
                modes: Vec::new(),
            }
        }

        fn at(&mut self, t_s: f64, nav: NavView) -> NavDecision {
            let input = NavInput {
                time_us: (t_s * 1e6) as u64,
                airborne: true,
                mode: self.mode,
                nav,
            };
            let (s, d) = evaluate(self.s, &input, &CFG);
            self.s = s;
            if let Some(m) = d.mode {
                self.mode = m;
                self.modes.push((t_s, m));
            }
            self.texts.extend(d.texts().map(|(_, t)| t));
            d
        }
    }

    #[test]
    fn no_estimator_means_no_failsafe() {
        let mut r = Run::new(FlightMode::Mission);
        for k in 0..100 {
            r.at(f64::from(k), NavView::default());
        }
        assert!(r.modes.is_empty() && r.texts.is_empty());
    }

    #[test]
    fn gps_loss_in_a_mission_lands_then_descends_and_recovers() {
        let mut r = Run::new(FlightMode::Mission);
        r.at(0.0, good());
        // GPS lost at 1 s: still dead reckoning, accuracy fine.
        let mut dr = good();
        dr.gps_ok = false;
        dr.height_source = HeightSource::Baro;
        dr.flags.dead_reckoning = true;
        r.at(1.0, dr);
        assert_eq!(r.mode, FlightMode::Mission);
        assert!(r.texts.contains(&"GPS lost: dead reckoning"));
        assert!(r.texts.contains(&"Height source: barometer"));
        // Accuracy worse than COM_POS_FS_EPH at 3 s: held for COM_POS_FS_DELAY, then Land.
        dr.eph_m = 6.0;
        r.at(3.0, dr);
        r.at(3.5, dr);
        assert_eq!(r.mode, FlightMode::Mission, "not before COM_POS_FS_DELAY");
        r.at(4.0, dr);
        assert_eq!(r.mode, FlightMode::Land);
        assert_eq!(r.s.active(), Some(Fallback::Land));
        // The estimator gives the position up at 6 s: Descend (same wire mode, a new text).
        let mut lost = dr;
        lost.flags.pos_horiz = false;
        lost.flags.global = false;
        let d = r.at(6.0, lost);
        assert_eq!(d.fallback, Some(Fallback::Descend));
        assert_eq!(r.s.active(), Some(Fallback::Descend));
        assert!(
            r.texts
                .contains(&"Failsafe activated: Autopilot disengaged, switching to Descend")
        );
        // GPS back, accuracy must recover below COM_POS_FS_EPH / 2.5 = 2 m.
        let mut back = good();
        back.eph_m = 3.0;
        r.at(20.0, back);
        assert_eq!(r.mode, FlightMode::Land, "hysteresis: 3 m is not yet good");
        back.eph_m = 1.5;
        r.at(21.0, back);
        assert_eq!(r.mode, FlightMode::Mission, "back to the mode it replaced");
        assert!(r.texts.contains(&"GPS regained"));
        assert!(r.texts.contains(&"Position regained: failsafe cleared"));
        assert_eq!(r.s.active(), None);
    }

    #[test]
    fn a_sudden_loss_descends_at_once_after_the_delay() {
        let mut r = Run::new(FlightMode::Hold);
        r.at(0.0, good());
        let mut lost = good();
        lost.flags.pos_horiz = false;
        r.at(0.5, lost);
        r.at(1.49, lost);
        assert_eq!(r.mode, FlightMode::Hold);
        let d = r.at(1.5, lost);
        assert_eq!(d.fallback, Some(Fallback::Descend));
        assert_eq!(r.mode, FlightMode::Land);
    }

    #[test]
    fn land_itself_needs_the_relaxed_position_and_a_height() {
        let mut r = Run::new(FlightMode::Land);
        let mut poor = good();
        poor.eph_m = 20.0;
        for k in 0..50 {
            r.at(f64::from(k) * 0.1, poor);
        }
        assert!(
            r.modes.is_empty() && r.s.active().is_none(),
            "Land runs on the relaxed position: any accuracy"
        );
        // The position goes (held invalid since 0 s): Descend at once, shown as Land.
        let mut lost = poor;
        lost.flags.pos_horiz = false;
        let d = r.at(5.0, lost);
        assert_eq!(d.fallback, Some(Fallback::Descend));
        assert_eq!(r.s.active(), Some(Fallback::Descend));
        assert!(
            r.texts
                .contains(&"Failsafe activated: Autopilot disengaged, switching to Descend")
        );
        // Back: the Descend ends and the user's Land goes on (no mode change on the wire).
        let d = r.at(6.0, good());
        assert_eq!(d.mode, None);
        assert_eq!(r.s.active(), None);
        assert_eq!(r.mode, FlightMode::Land);
        // A user Land without a height: Descend too, after COM_POS_FS_DELAY.
        let mut r = Run::new(FlightMode::Land);
        let mut no_height = good();
        no_height.flags.pos_vert = false;
        r.at(0.0, no_height);
        assert_eq!(r.s.active(), None, "not before COM_POS_FS_DELAY");
        let d = r.at(1.0, no_height);
        assert_eq!(d.fallback, Some(Fallback::Descend));
    }

    #[test]
    fn mag_loss_and_baro_fallback_only_talk() {
        let mut r = Run::new(FlightMode::Mission);
        r.at(0.0, good());
        let mut v = good();
        v.mag_ok = false;
        r.at(1.0, v);
        v.height_source = HeightSource::Gnss;
        r.at(2.0, v);
        v.mag_ok = true;
        r.at(3.0, v);
        assert!(r.modes.is_empty());
        assert_eq!(
            r.texts,
            vec![
                "Compass lost: heading continues on the gyroscope",
                "Compass regained"
            ]
        );
    }

    #[test]
    fn a_user_mode_change_ends_the_fallback_and_the_ground_clears_it() {
        let mut r = Run::new(FlightMode::Mission);
        let mut lost = good();
        lost.flags.pos_horiz = false;
        r.at(0.0, lost);
        r.at(1.0, lost);
        assert_eq!(r.mode, FlightMode::Land);
        // The user picks Hold: that ends the fallback, but Hold cannot run without a position
        // and the condition has held for longer than the delay: straight back to Land.
        r.mode = FlightMode::Hold;
        r.at(1.5, lost);
        assert_eq!(r.mode, FlightMode::Land, "the condition still holds");
        assert_eq!(r.modes.len(), 2);
        // On the ground nothing is active.
        let (s, d) = evaluate(
            r.s,
            &NavInput {
                time_us: 3_000_000,
                airborne: false,
                mode: FlightMode::Land,
                nav: lost,
            },
            &CFG,
        );
        assert_eq!(s.active(), None);
        assert_eq!(d.mode, None);
    }

    #[test]
    fn eph_limit_off_with_a_negative_value() {
        let cfg = NavFailsafeConfig {
            eph_max_m: -1.0,
            ..CFG
        };
        let mut v = good();
        v.eph_m = 300.0;
        let input = NavInput {
            time_us: 10_000_000,
            airborne: true,
            mode: FlightMode::Mission,
            nav: v,
        };
        let (s, _) = evaluate(NavFailsafeState::default(), &input, &cfg);
        let (_, d) = evaluate(
            s,
            &NavInput {
                time_us: 20_000_000,
                ..input
            },
            &cfg,
        );
        assert_eq!(d.mode, None);
    }
}
