//! PX4's failsafes for manual-control (RC) loss, data-link loss, the battery, the geofence and
//! offboard loss, as a pure
//! function of time and state ([`Failsafe::update`]): each tick the conditions in, the
//! action to take out (a mode to switch to, or back to the mode the user had), with the texts
//! PX4 sends. The commander applies the decision (`commander/safety.rs`).
//!
//! PX4's framework (`commander/failsafe/framework.cpp`, `failsafe.cpp`), in the parts that
//! apply here:
//! - every condition contributes an action; the most severe active action wins
//!   (None < Warn < Hold < Return < Land < Disarm < Terminate);
//! - Return and Land first hold for COM_FAIL_ACT_T ("Failsafe activated: entering Hold for N
//!   seconds"), then switch; Hold, Disarm and Terminate act at once;
//! - a Hold clears when its condition clears (the vehicle goes back to the user's mode: a
//!   mission resumes), Return and Land stay until the user changes mode or disarms, Terminate
//!   never clears;
//! - a user mode change during a failsafe takes over: the active conditions only warn until
//!   they clear and come back;
//! - already in Land, a Return or Land only warns; already in Return, a Return only warns;
//! - manual-control loss (NAV_RCL_ACT) needs manual control seen since arming; ignored with
//!   COM_RC_IN_MODE 4 and in the modes COM_RCL_EXCEPT names (of the user's mode); NAV_RCL_ACT 7
//!   is no failsafe at all (the commander switches to Hold as a plain mode change);
//! - data-link loss (NAV_DLL_ACT) needs a ground station seen before and COM_DL_LOSS_T without
//!   its heartbeat; ignored when disarmed, in Land, and in the modes COM_DLL_EXCEPT names;
//! - the battery acts at a level worse than at arming only (COM_LOW_BAT_ACT: 0 warn, 2 land,
//!   3 return at critical and land at emergency);
//! - a geofence breach acts per GF_ACTION (0 none, 1 warn, 2 hold, 3 return, 4 terminate,
//!   5 land);
//! - offboard loss acts per COM_OBL_RC_ACT (3 return, 4 land, 5 hold, 6 terminate, 7 disarm;
//!   0-2 are manual modes, which need sticks this vehicle does not have: hold).

use super::geofence::Breach;
use super::mode::FlightMode;
use super::params::{Param, ParamTable};
use crate::plant::battery::BatteryWarning;

/// A failsafe action, in PX4's order of severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Action {
    /// Nothing.
    None,
    /// Tell the user only.
    Warn,
    /// Hold position.
    Hold,
    /// Return.
    Return,
    /// Land here.
    Land,
    /// Disarm (in the air: the vehicle falls).
    Disarm,
    /// Flight termination (motors off).
    Terminate,
}

impl Action {
    /// PX4's NAV_DLL_ACT / NAV_RCL_ACT numbering (1 Hold, 2 Return, 3 Land, 5 Terminate,
    /// 6 Disarm; 0 and others disabled).
    pub fn from_nav_act(v: i32) -> Action {
        match v {
            1 => Action::Hold,
            2 => Action::Return,
            3 => Action::Land,
            5 => Action::Terminate,
            6 => Action::Disarm,
            _ => Action::None,
        }
    }

    /// GF_ACTION (0 none, 1 warn, 2 hold, 3 return, 4 terminate, 5 land).
    pub fn from_gf_action(v: i32) -> Action {
        match v {
            1 => Action::Warn,
            2 => Action::Hold,
            3 => Action::Return,
            4 => Action::Terminate,
            5 => Action::Land,
            _ => Action::None,
        }
    }

    /// COM_OBL_RC_ACT (3 return, 4 land, 5 hold, 6 terminate, 7 disarm; 0-2 manual modes:
    /// hold).
    pub fn from_obl_act(v: i32) -> Action {
        match v {
            3 => Action::Return,
            4 => Action::Land,
            6 => Action::Terminate,
            7 => Action::Disarm,
            _ => Action::Hold,
        }
    }

    /// The flight mode the action flies, if it is one.
    pub fn mode(self) -> Option<FlightMode> {
        match self {
            Action::Hold => Some(FlightMode::Hold),
            Action::Return => Some(FlightMode::Return),
            Action::Land => Some(FlightMode::Land),
            _ => None,
        }
    }

    fn delayed(self) -> bool {
        matches!(self, Action::Return | Action::Land)
    }

    /// Whether the action stays after its condition clears (until a mode change or disarm).
    fn sticky(self) -> bool {
        matches!(self, Action::Return | Action::Land | Action::Terminate)
    }

    fn switching_text(self) -> &'static str {
        match self {
            Action::Hold => "Failsafe activated: switching to Hold",
            Action::Return => "Failsafe activated: switching to Return",
            Action::Land => "Failsafe activated: switching to Land",
            Action::Disarm => "Failsafe activated: disarming",
            Action::Terminate => "Failsafe activated: flight termination",
            Action::None | Action::Warn => "",
        }
    }
}

/// "Failsafe activated: entering Hold for N seconds", N = 0..25 (COM_FAIL_ACT_T's range).
pub(crate) const HOLD_FOR: [&str; 26] = [
    "Failsafe activated: entering Hold for 0 seconds",
    "Failsafe activated: entering Hold for 1 seconds",
    "Failsafe activated: entering Hold for 2 seconds",
    "Failsafe activated: entering Hold for 3 seconds",
    "Failsafe activated: entering Hold for 4 seconds",
    "Failsafe activated: entering Hold for 5 seconds",
    "Failsafe activated: entering Hold for 6 seconds",
    "Failsafe activated: entering Hold for 7 seconds",
    "Failsafe activated: entering Hold for 8 seconds",
    "Failsafe activated: entering Hold for 9 seconds",
    "Failsafe activated: entering Hold for 10 seconds",
    "Failsafe activated: entering Hold for 11 seconds",
    "Failsafe activated: entering Hold for 12 seconds",
    "Failsafe activated: entering Hold for 13 seconds",
    "Failsafe activated: entering Hold for 14 seconds",
    "Failsafe activated: entering Hold for 15 seconds",
    "Failsafe activated: entering Hold for 16 seconds",
    "Failsafe activated: entering Hold for 17 seconds",
    "Failsafe activated: entering Hold for 18 seconds",
    "Failsafe activated: entering Hold for 19 seconds",
    "Failsafe activated: entering Hold for 20 seconds",
    "Failsafe activated: entering Hold for 21 seconds",
    "Failsafe activated: entering Hold for 22 seconds",
    "Failsafe activated: entering Hold for 23 seconds",
    "Failsafe activated: entering Hold for 24 seconds",
    "Failsafe activated: entering Hold for 25 seconds",
];

/// The failsafe parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// NAV_RCL_ACT (7, Hold without a failsafe, is None here).
    pub rcl_action: Action,
    /// COM_RCL_EXCEPT (bit 0 Mission, 1 Hold and auto modes, 2 Offboard).
    pub rcl_except: i32,
    /// COM_RC_IN_MODE is not 4 (manual control loss is checked at all).
    pub rc_checked: bool,
    /// COM_DL_LOSS_T (s).
    pub dl_loss_t_s: f64,
    /// NAV_DLL_ACT.
    pub dll_action: Action,
    /// COM_DLL_EXCEPT (bit 0 Mission, 1 Hold and auto modes, 2 Offboard).
    pub dll_except: i32,
    /// COM_LOW_BAT_ACT.
    pub low_bat_act: i32,
    /// GF_ACTION.
    pub gf_action: Action,
    /// COM_OBL_RC_ACT.
    pub obl_action: Action,
    /// COM_FAIL_ACT_T (s).
    pub fail_act_t_s: f64,
}

impl Config {
    /// From the parameter table.
    pub fn from_params(p: &ParamTable) -> Self {
        Config {
            rcl_action: Action::from_nav_act(p.i(Param::NavRclAct)),
            rcl_except: p.i(Param::ComRclExcept),
            rc_checked: p.i(Param::ComRcInMode) != 4,
            dl_loss_t_s: p.f(Param::ComDlLossT),
            dll_action: Action::from_nav_act(p.i(Param::NavDllAct)),
            dll_except: p.i(Param::ComDllExcept),
            low_bat_act: p.i(Param::ComLowBatAct),
            gf_action: Action::from_gf_action(p.i(Param::GfAction)),
            obl_action: Action::from_obl_act(p.i(Param::ComOblRcAct)),
            fail_act_t_s: p.f(Param::ComFailActT),
        }
    }
}

/// The state the failsafe looks at, each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    /// Vehicle time (µs).
    pub now_us: u64,
    /// Armed.
    pub armed: bool,
    /// Flying (not on the ground or spooling up).
    pub in_air: bool,
    /// The current mode.
    pub mode: FlightMode,
    /// Manual control (MANUAL_CONTROL sticks) present.
    pub rc_present: bool,
    /// When the last ground station HEARTBEAT arrived, if ever.
    pub gcs_heartbeat_us: Option<u64>,
    /// The battery's warning level.
    pub battery: BatteryWarning,
    /// The geofence breach now, if any.
    pub breach: Option<Breach>,
    /// The offboard setpoint stream was lost in Offboard (COM_OF_LOSS_T).
    pub offboard_lost: bool,
}

/// The conditions, one slot each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cause {
    DataLink = 0,
    Battery = 1,
    Geofence = 2,
    Offboard = 3,
    ManualControl = 4,
}

const CAUSES: usize = 5;

/// One condition's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Slot {
    /// The condition holds now.
    active: bool,
    /// The action it asks for (while active, or latched for a sticky action).
    action: Option<Action>,
    /// The user took over: warn only until the condition clears.
    taken_over: bool,
}

/// What the commander does now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Decision {
    /// Enter this action's mode (or disarm / terminate) now.
    pub act: Option<Action>,
    /// Every failsafe cleared: go back to this mode (the user's).
    pub restore: Option<FlightMode>,
    /// Texts to send, in order (warnings and above).
    pub texts: [Option<&'static str>; 4],
}

impl Decision {
    fn say(&mut self, text: &'static str) {
        if let Some(slot) = self.texts.iter_mut().find(|t| t.is_none()) {
            *slot = Some(text);
        }
    }

    /// The texts.
    pub fn texts(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.texts.iter().flatten().copied()
    }
}

/// The failsafe state. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Failsafe {
    slots: [Slot; CAUSES],
    gcs_lost: bool,
    battery_at_arming: BatteryWarning,
    battery_seen: BatteryWarning,
    /// Manual control seen since arming (lost at arming is ignored until seen once).
    rc_seen_since_arming: bool,
    was_armed: bool,
    /// The action in force (the mode the failsafe put the vehicle in), if any.
    engaged: Option<Action>,
    /// The action the Hold delay leads to, and when.
    pending: Option<(Action, u64)>,
    /// The mode the user had when the failsafe engaged.
    user_mode: Option<FlightMode>,
}

/// Whether `mode` is one a COM_RCL_EXCEPT / COM_DLL_EXCEPT bitmask excepts (bit 0 Mission, bit 1
/// Hold and the other auto modes, bit 2 Offboard).
fn excepted(mode: FlightMode, bits: i32) -> bool {
    let bit = match mode {
        FlightMode::Mission => 0,
        FlightMode::Hold | FlightMode::Takeoff | FlightMode::Land | FlightMode::Return => 1,
        FlightMode::Offboard => 2,
        _ => return false,
    };
    bits & (1 << bit) != 0
}

impl Failsafe {
    /// Nothing active.
    pub fn new() -> Self {
        Self::default()
    }

    /// A failsafe action is in force (system_status CRITICAL on PX4).
    pub fn engaged(&self) -> bool {
        self.engaged.is_some_and(|a| a > Action::Warn)
    }

    /// The mode the user had when the failsafe engaged (where a cleared Hold returns to).
    pub fn user_mode(&self) -> Option<FlightMode> {
        self.user_mode
    }

    /// The ground station link is lost.
    pub fn gcs_lost(&self) -> bool {
        self.gcs_lost
    }

    /// The user changed mode (a command, not the failsafe): active conditions only warn from
    /// now until they clear; Return and Land latches are dropped.
    pub fn user_mode_change(&mut self) {
        if self.engaged.is_none() && self.pending.is_none() {
            return;
        }
        for s in &mut self.slots {
            if s.active {
                s.taken_over = true;
            } else {
                s.action = None;
            }
        }
        self.engaged = None;
        self.pending = None;
        self.user_mode = None;
    }

    /// One step: the conditions in `inp`, the parameters in `cfg`.
    pub fn update(&mut self, inp: &Input, cfg: &Config) -> Decision {
        let mut d = Decision::default();
        if inp.armed && !self.was_armed {
            self.battery_at_arming = inp.battery;
            self.rc_seen_since_arming = false;
        }
        if !inp.armed {
            // Disarm clears everything.
            if self.was_armed {
                *self = Failsafe {
                    gcs_lost: self.gcs_lost,
                    battery_seen: self.battery_seen,
                    ..Failsafe::default()
                };
            }
            self.was_armed = false;
            self.track_link(inp, cfg, &mut d);
            self.track_battery_texts(inp, &mut d);
            return d;
        }
        self.was_armed = true;
        self.track_link(inp, cfg, &mut d);
        self.track_battery_texts(inp, &mut d);
        let user_mode = self.user_mode.unwrap_or(inp.mode);

        // Manual control.
        self.rc_seen_since_arming |= inp.rc_present;
        let rc = !inp.rc_present
            && self.rc_seen_since_arming
            && cfg.rc_checked
            && cfg.rcl_action != Action::None
            && !excepted(user_mode, cfg.rcl_except);
        self.set(Cause::ManualControl, rc, cfg.rcl_action);

        // Data link.
        let dl = self.gcs_lost
            && inp.in_air
            && cfg.dll_action != Action::None
            && inp.mode != FlightMode::Land
            && !excepted(user_mode, cfg.dll_except);
        self.set(Cause::DataLink, dl, cfg.dll_action);

        // Battery: the configured action only below the level at arming.
        let worse = inp.battery > self.battery_at_arming;
        let bat_action = match (inp.battery, cfg.low_bat_act) {
            (BatteryWarning::None, _) => Action::None,
            (_, _) if !worse => Action::Warn,
            (BatteryWarning::Low, _) => Action::Warn,
            (BatteryWarning::Critical, 2) => Action::Land,
            (BatteryWarning::Critical, 3) => Action::Return,
            (BatteryWarning::Emergency, 2 | 3) => Action::Land,
            _ => Action::Warn,
        };
        self.set(
            Cause::Battery,
            inp.in_air && bat_action > Action::Warn,
            bat_action,
        );

        // Geofence.
        let breach = inp.in_air && inp.breach.is_some() && cfg.gf_action > Action::Warn;
        self.set(Cause::Geofence, breach, cfg.gf_action);

        // Offboard.
        self.set(
            Cause::Offboard,
            inp.in_air && inp.offboard_lost,
            cfg.obl_action,
        );

        // The action: the most severe of the conditions not taken over.
        let mut want = self
            .slots
            .iter()
            .filter(|s| !s.taken_over)
            .filter_map(|s| s.action)
            .max()
            .unwrap_or(Action::None);
        // The user's mode already does it: warn only.
        let redundant = match inp.mode {
            FlightMode::Land => matches!(want, Action::Return | Action::Land),
            FlightMode::Return => want == Action::Return,
            _ => false,
        };
        if redundant && self.engaged.is_none() && self.pending.is_none() {
            want = Action::Warn;
        }

        if want <= Action::Warn {
            if self.engaged.is_some() || self.pending.is_some() {
                // Every condition cleared (a Hold ends; sticky ones are latched above).
                d.restore = self.user_mode.take();
                self.engaged = None;
                self.pending = None;
            }
            return d;
        }
        if self.engaged.is_none() && self.pending.is_none() {
            self.user_mode = Some(inp.mode);
        }
        let current = self.pending.map(|(a, _)| a).or(self.engaged);
        if current.is_none_or(|c| want > c) {
            // A new or more severe action.
            let already_hold = self.engaged == Some(Action::Hold);
            // No delay when already in a failsafe worse than Hold.
            let worse_than_hold = self.engaged.is_some_and(|e| e > Action::Hold);
            if want.delayed() && cfg.fail_act_t_s > 0.1 && !already_hold && !worse_than_hold {
                let secs = (cfg.fail_act_t_s.round() as usize).min(HOLD_FOR.len() - 1);
                d.say(HOLD_FOR[secs]);
                d.act = Some(Action::Hold);
                self.engaged = Some(Action::Hold);
                self.pending = Some((want, inp.now_us + (cfg.fail_act_t_s * 1e6).round() as u64));
            } else if want.delayed() && already_hold && self.pending.is_none() {
                // Holding for a lesser cause: the delay starts from the hold.
                let secs = (cfg.fail_act_t_s.round() as usize).min(HOLD_FOR.len() - 1);
                if cfg.fail_act_t_s > 0.1 {
                    d.say(HOLD_FOR[secs]);
                    self.pending =
                        Some((want, inp.now_us + (cfg.fail_act_t_s * 1e6).round() as u64));
                } else {
                    d.say(want.switching_text());
                    d.act = Some(want);
                    self.engaged = Some(want);
                }
            } else {
                d.say(want.switching_text());
                d.act = Some(want);
                self.engaged = Some(want);
                self.pending = None;
            }
        } else if want < current.unwrap_or(Action::None) && self.pending.is_some() {
            // The cause behind the delayed action went away; a lesser one stays.
            self.pending = None;
            if want.delayed() {
                self.pending = Some((want, inp.now_us));
            }
        }
        if let Some((action, at_us)) = self.pending
            && inp.now_us >= at_us
        {
            self.pending = None;
            self.engaged = Some(action);
            d.say(action.switching_text());
            d.act = Some(action);
        }
        d
    }

    fn set(&mut self, cause: Cause, active: bool, action: Action) {
        let s = &mut self.slots[cause as usize];
        if active {
            s.active = true;
            if !s.taken_over {
                s.action = Some(action);
            }
        } else {
            s.active = false;
            s.taken_over = false;
            // Return, Land and Terminate stay, once in force, until a mode change or disarm.
            let in_force = s
                .action
                .is_some_and(|a| a.sticky() && self.engaged.is_some_and(|e| e >= a));
            if !in_force {
                s.action = None;
            }
        }
    }

    fn track_link(&mut self, inp: &Input, cfg: &Config, d: &mut Decision) {
        let Some(last) = inp.gcs_heartbeat_us else {
            return;
        };
        let silent_s = inp.now_us.saturating_sub(last) as f64 * 1e-6;
        if !self.gcs_lost && silent_s > cfg.dl_loss_t_s {
            self.gcs_lost = true;
            d.say("Connection to ground station lost");
        } else if self.gcs_lost && silent_s <= cfg.dl_loss_t_s {
            self.gcs_lost = false;
            d.say("Data link regained");
        }
    }

    fn track_battery_texts(&mut self, inp: &Input, d: &mut Decision) {
        if inp.battery > self.battery_seen {
            d.say(match inp.battery {
                BatteryWarning::Low => "Low battery level, return advised",
                BatteryWarning::Critical => "Critical battery level, land now",
                BatteryWarning::Emergency => "Emergency battery level, land immediately",
                BatteryWarning::None => "",
            });
        }
        self.battery_seen = inp.battery;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000;

    fn cfg() -> Config {
        Config::from_params(&ParamTable::new())
    }

    fn input(t_s: f64, mode: FlightMode) -> Input {
        Input {
            now_us: (t_s * 1e6) as u64,
            armed: true,
            in_air: true,
            mode,
            rc_present: false,
            gcs_heartbeat_us: Some((t_s * 1e6) as u64),
            battery: BatteryWarning::None,
            breach: None,
            offboard_lost: false,
        }
    }

    /// Step at 10 Hz from `from_s` to `to_s` with `f` shaping the input; the decisions that did
    /// something, with their times.
    fn run(
        fs: &mut Failsafe,
        cfg: &Config,
        from_s: f64,
        to_s: f64,
        mode: &mut FlightMode,
        f: impl Fn(&mut Input),
    ) -> Vec<(f64, Decision)> {
        let mut out = Vec::new();
        let mut t = from_s;
        while t < to_s {
            let mut i = input(t, *mode);
            f(&mut i);
            let d = fs.update(&i, cfg);
            if let Some(m) = d.act.and_then(Action::mode) {
                *mode = m;
            }
            if let Some(m) = d.restore {
                *mode = m;
            }
            if d != Decision::default() {
                out.push((t, d));
            }
            t += 0.1;
        }
        out
    }

    /// Manual control present until `until_s` (and from `back_s` on, if given).
    fn rc_until(until_s: f64, back_s: Option<f64>) -> impl Fn(&mut Input) {
        move |i: &mut Input| {
            let t = i.now_us as f64 * 1e-6;
            i.rc_present = t < until_s || back_s.is_some_and(|b| t >= b);
        }
    }

    /// The acting decisions of a log: (time, action).
    fn acts(log: &[(f64, Decision)]) -> Vec<(f64, Action)> {
        log.iter()
            .filter_map(|(t, d)| d.act.map(|a| (*t, a)))
            .collect()
    }

    #[test]
    fn rc_loss_holds_for_com_fail_act_t_then_returns_and_stays_after_the_sticks_return() {
        let c = cfg();
        assert_eq!(c.rcl_action, Action::Return, "NAV_RCL_ACT default 2");
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        let log = run(&mut fs, &c, 0.0, 12.0, &mut mode, rc_until(2.0, Some(9.0)));
        let a = acts(&log);
        assert_eq!(a.len(), 2, "{log:?}");
        assert_eq!(a[0].1, Action::Hold);
        assert!((a[0].0 - 2.0).abs() < 0.15, "{a:?}");
        assert_eq!(a[1].1, Action::Return);
        assert!((a[1].0 - 7.0).abs() < 0.15, "COM_FAIL_ACT_T 5 s: {a:?}");
        let texts: Vec<&str> = log.iter().flat_map(|(_, d)| d.texts()).collect();
        assert_eq!(
            texts,
            [
                "Failsafe activated: entering Hold for 5 seconds",
                "Failsafe activated: switching to Return"
            ]
        );
        // The sticks came back at 9 s: Return stays until the pilot switches.
        assert_eq!(mode, FlightMode::Return);
        assert!(fs.engaged());
    }

    #[test]
    fn rc_loss_actions_without_delay_and_a_regain_in_the_delay_restores_the_mode() {
        for (nav_rcl_act, want) in [
            (1, Action::Hold),
            (3, Action::Hold),
            (5, Action::Terminate),
            (6, Action::Disarm),
        ] {
            let c = Config {
                rcl_action: Action::from_nav_act(nav_rcl_act),
                ..cfg()
            };
            let mut fs = Failsafe::new();
            let mut mode = FlightMode::Position;
            let a = acts(&run(&mut fs, &c, 0.0, 1.0, &mut mode, rc_until(0.5, None)));
            // Land (3) is delayed: Hold first.
            assert_eq!(
                a.first().map(|x| x.1),
                Some(want),
                "NAV_RCL_ACT {nav_rcl_act}"
            );
        }
        // NAV_RCL_ACT 7 is no failsafe here (the commander's plain Hold).
        let c = Config {
            rcl_action: Action::from_nav_act(7),
            ..cfg()
        };
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        assert!(run(&mut fs, &c, 0.0, 3.0, &mut mode, rc_until(0.5, None)).is_empty());
        // COM_FAIL_ACT_T 0: Return at once.
        let c = Config {
            fail_act_t_s: 0.0,
            ..cfg()
        };
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        let a = acts(&run(&mut fs, &c, 0.0, 1.0, &mut mode, rc_until(0.5, None)));
        assert_eq!(a.iter().map(|x| x.1).collect::<Vec<_>>(), [Action::Return]);
        // Lost at 1 s, back at 3 s (inside the 5 s delay): Hold ends, Position again.
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        let log = run(
            &mut fs,
            &cfg(),
            0.0,
            10.0,
            &mut mode,
            rc_until(1.0, Some(3.0)),
        );
        assert_eq!(
            acts(&log).iter().map(|x| x.1).collect::<Vec<_>>(),
            [Action::Hold]
        );
        let restore = log
            .iter()
            .find(|(_, d)| d.restore.is_some())
            .expect("restored");
        assert!((restore.0 - 3.0).abs() < 0.15);
        assert_eq!(mode, FlightMode::Position);
        assert!(!fs.engaged());
    }

    #[test]
    fn rc_loss_is_ignored_when_excepted_never_seen_disabled_redundant_or_taken_over() {
        let c = cfg();
        // COM_RCL_EXCEPT bits: 0 Mission, 1 Hold and the auto modes, 2 Offboard.
        for (bit, m) in [
            (0, FlightMode::Mission),
            (1, FlightMode::Hold),
            (1, FlightMode::Takeoff),
            (2, FlightMode::Offboard),
        ] {
            let ex = Config {
                rcl_except: 1 << bit,
                ..c
            };
            let mut fs = Failsafe::new();
            let mut mode = m;
            assert!(run(&mut fs, &ex, 0.0, 10.0, &mut mode, rc_until(1.0, None)).is_empty());
            let mut fs = Failsafe::new();
            let mut mode = m;
            let a = acts(&run(&mut fs, &c, 0.0, 10.0, &mut mode, rc_until(1.0, None)));
            assert_eq!(a.len(), 2, "{m:?} without its bit fails safe: {a:?}");
        }
        // Never seen since arming (offboard without sticks): ignored.
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Offboard;
        assert!(run(&mut fs, &c, 0.0, 10.0, &mut mode, |_| {}).is_empty());
        // COM_RC_IN_MODE 4.
        let off = Config {
            rc_checked: false,
            ..c
        };
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        assert!(run(&mut fs, &off, 0.0, 10.0, &mut mode, rc_until(1.0, None)).is_empty());
        // Already returning, or landing: a Return only warns.
        for m in [FlightMode::Return, FlightMode::Land] {
            let mut fs = Failsafe::new();
            let mut mode = m;
            assert!(acts(&run(&mut fs, &c, 0.0, 10.0, &mut mode, rc_until(1.0, None))).is_empty());
            assert_eq!(mode, m);
        }
        // The pilot changes mode during the delay: no Return follows.
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        run(&mut fs, &c, 0.0, 2.0, &mut mode, rc_until(1.0, None));
        assert_eq!(mode, FlightMode::Hold);
        fs.user_mode_change();
        let mut mode = FlightMode::Altitude;
        assert!(acts(&run(&mut fs, &c, 2.0, 12.0, &mut mode, rc_until(1.0, None))).is_empty());
    }

    #[test]
    fn rc_loss_and_a_worse_condition_together_take_the_more_severe_action() {
        // RC loss asks for Hold, the emergency battery for Land: Land wins (after the Hold).
        let c = Config {
            rcl_action: Action::Hold,
            low_bat_act: 2,
            ..cfg()
        };
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Position;
        let log = run(&mut fs, &c, 0.0, 10.0, &mut mode, |i: &mut Input| {
            let t = i.now_us as f64 * 1e-6;
            i.rc_present = t < 1.0;
            if t >= 3.0 {
                i.battery = BatteryWarning::Emergency;
            }
        });
        let a = acts(&log);
        assert_eq!(a.first().map(|x| x.1), Some(Action::Hold), "{a:?}");
        assert_eq!(a.last().map(|x| x.1), Some(Action::Land), "{a:?}");
        assert_eq!(mode, FlightMode::Land);
    }

    #[test]
    fn a_30_s_link_loss_in_a_mission_holds_at_com_dl_loss_t_and_the_mission_resumes() {
        let mut c = cfg();
        c.dll_action = Action::Hold;
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Mission;
        // Heartbeats at 1 Hz until t = 20 s, then silence for 30 s, then heartbeats again.
        let hb = |i: &mut Input| {
            let t = i.now_us as f64 * 1e-6;
            let last = if t < 20.0 {
                t.floor()
            } else if t < 50.0 {
                19.0
            } else {
                t.floor()
            };
            i.gcs_heartbeat_us = Some((last * 1e6) as u64);
        };
        let log = run(&mut fs, &c, 0.0, 60.0, &mut mode, hb);
        let texts: Vec<(f64, &str)> = log
            .iter()
            .flat_map(|(t, d)| d.texts().map(move |s| (*t, s)))
            .collect();
        // Lost 10 s after the last heartbeat (19 s), regained at 50 s.
        let lost = texts
            .iter()
            .find(|(_, s)| *s == "Connection to ground station lost")
            .unwrap_or_else(|| panic!("{texts:?}"));
        assert!((lost.0 - 29.0).abs() < 0.15, "{texts:?}");
        assert!(texts.iter().any(
            |(t, s)| *s == "Failsafe activated: switching to Hold" && (*t - 29.0).abs() < 0.15
        ));
        let regained = texts
            .iter()
            .find(|(_, s)| *s == "Data link regained")
            .unwrap_or_else(|| panic!("{texts:?}"));
        assert!((regained.0 - 50.0).abs() < 0.15, "{texts:?}");
        let restore = log
            .iter()
            .find(|(_, d)| d.restore.is_some())
            .unwrap_or_else(|| panic!("{log:?}"));
        assert_eq!(restore.1.restore, Some(FlightMode::Mission));
        assert!((restore.0 - 50.0).abs() < 0.15);
        assert_eq!(mode, FlightMode::Mission);
        assert!(!fs.engaged());
    }

    #[test]
    fn return_on_link_loss_holds_com_fail_act_t_first_and_stays_after_the_link_returns() {
        let mut c = cfg();
        c.dll_action = Action::Return;
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Mission;
        let hb = |i: &mut Input| {
            let t = i.now_us as f64 * 1e-6;
            i.gcs_heartbeat_us = Some(if t < 40.0 { 0 } else { i.now_us });
        };
        let log = run(&mut fs, &c, 0.0, 60.0, &mut mode, hb);
        let acts: Vec<(f64, Action)> = log
            .iter()
            .filter_map(|(t, d)| d.act.map(|a| (*t, a)))
            .collect();
        assert_eq!(acts.len(), 2, "{log:?}");
        assert_eq!(acts[0].1, Action::Hold);
        assert!((acts[0].0 - 10.0).abs() < 0.15, "{acts:?}");
        assert_eq!(acts[1].1, Action::Return);
        assert!((acts[1].0 - 15.0).abs() < 0.15, "{acts:?}");
        assert!(log.iter().any(|(_, d)| {
            d.texts()
                .any(|s| s == "Failsafe activated: entering Hold for 5 seconds")
        }));
        // The link came back at 40 s: Return stays (until a mode change).
        assert_eq!(mode, FlightMode::Return);
        assert!(log.iter().all(|(_, d)| d.restore.is_none()));
        assert!(fs.engaged());
        fs.user_mode_change();
        assert!(!fs.engaged());
    }

    #[test]
    fn a_link_that_comes_back_within_the_hold_delay_resumes_the_mission() {
        let mut c = cfg();
        c.dll_action = Action::Return;
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Mission;
        let hb = |i: &mut Input| {
            let t = i.now_us as f64 * 1e-6;
            i.gcs_heartbeat_us = Some(if t < 12.0 { 0 } else { i.now_us });
        };
        let log = run(&mut fs, &c, 0.0, 30.0, &mut mode, hb);
        assert_eq!(mode, FlightMode::Mission, "{log:?}");
        assert!(log.iter().all(|(_, d)| d.act != Some(Action::Return)));
    }

    #[test]
    fn link_loss_is_ignored_disarmed_in_land_never_seen_or_excepted() {
        let mut c = cfg();
        c.dll_action = Action::Return;
        for (mode, armed, seen, except) in [
            (FlightMode::Mission, false, true, 0),
            (FlightMode::Land, true, true, 0),
            (FlightMode::Mission, true, false, 0),
            (FlightMode::Mission, true, true, 1),
            (FlightMode::Hold, true, true, 2),
            (FlightMode::Offboard, true, true, 4),
        ] {
            c.dll_except = except;
            let mut fs = Failsafe::new();
            let mut m = mode;
            let log = run(&mut fs, &c, 0.0, 30.0, &mut m, |i| {
                i.armed = armed;
                i.in_air = armed;
                i.gcs_heartbeat_us = seen.then_some(0);
            });
            assert!(
                log.iter().all(|(_, d)| d.act.is_none()),
                "{mode:?} {armed} {seen} {except}: {log:?}"
            );
        }
        // NAV_DLL_ACT 0: the loss is reported, nothing else.
        let mut fs = Failsafe::new();
        let mut m = FlightMode::Mission;
        let log = run(&mut fs, &cfg(), 0.0, 30.0, &mut m, |i| {
            i.gcs_heartbeat_us = Some(0)
        });
        assert!(log.iter().all(|(_, d)| d.act.is_none()));
        assert!(fs.gcs_lost());
    }

    #[test]
    fn battery_levels_warn_then_return_then_land_per_com_low_bat_act() {
        let mut c = cfg();
        c.low_bat_act = 3;
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Hold;
        let level = |i: &mut Input| {
            let t = i.now_us as f64 * 1e-6;
            i.battery = if t < 5.0 {
                BatteryWarning::None
            } else if t < 10.0 {
                BatteryWarning::Low
            } else if t < 30.0 {
                BatteryWarning::Critical
            } else {
                BatteryWarning::Emergency
            };
        };
        let log = run(&mut fs, &c, 0.0, 40.0, &mut mode, level);
        let texts: Vec<&str> = log.iter().flat_map(|(_, d)| d.texts()).collect();
        assert_eq!(
            texts,
            [
                "Low battery level, return advised",
                "Critical battery level, land now",
                "Failsafe activated: entering Hold for 5 seconds",
                "Failsafe activated: switching to Return",
                "Emergency battery level, land immediately",
                "Failsafe activated: switching to Land",
            ]
        );
        assert_eq!(mode, FlightMode::Land);
        // COM_LOW_BAT_ACT 0: warnings only. And a level already reached at arming only warns.
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Hold;
        let log = run(&mut fs, &cfg_with_bat(0), 0.0, 40.0, &mut mode, level);
        assert!(log.iter().all(|(_, d)| d.act.is_none()));
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Hold;
        let log = run(&mut fs, &c, 0.0, 20.0, &mut mode, |i| {
            i.battery = BatteryWarning::Critical;
        });
        assert!(log.iter().all(|(_, d)| d.act.is_none()), "{log:?}");
    }

    fn cfg_with_bat(v: i32) -> Config {
        Config {
            low_bat_act: v,
            ..cfg()
        }
    }

    #[test]
    fn a_fence_breach_acts_per_gf_action_and_a_user_mode_change_takes_over() {
        for (gf, want) in [
            (0, None),
            (1, None),
            (2, Some(Action::Hold)),
            (4, Some(Action::Terminate)),
        ] {
            let c = Config {
                gf_action: Action::from_gf_action(gf),
                ..cfg()
            };
            let mut fs = Failsafe::new();
            let mut mode = FlightMode::Mission;
            let log = run(&mut fs, &c, 0.0, 3.0, &mut mode, |i| {
                i.breach = (i.now_us >= S).then_some(Breach::Boundary);
            });
            let acts: Vec<Action> = log.iter().filter_map(|(_, d)| d.act).collect();
            assert_eq!(acts.first().copied(), want, "GF_ACTION {gf}: {log:?}");
        }
        // Return (delayed), then the user takes over while still breached: no new action.
        let c = Config {
            gf_action: Action::Return,
            ..cfg()
        };
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Mission;
        let log = run(&mut fs, &c, 0.0, 8.0, &mut mode, |i| {
            i.breach = Some(Breach::Boundary)
        });
        assert_eq!(mode, FlightMode::Return, "{log:?}");
        fs.user_mode_change();
        let mut mode = FlightMode::Position;
        let log = run(&mut fs, &c, 8.0, 12.0, &mut mode, |i| {
            i.breach = Some(Breach::Boundary)
        });
        assert!(log.iter().all(|(_, d)| d.act.is_none()), "{log:?}");
        // The breach clears and comes back: it acts again.
        let log = run(&mut fs, &c, 12.0, 20.0, &mut mode, |i| {
            i.breach = (i.now_us >= 14 * S).then_some(Breach::Boundary);
        });
        assert!(
            log.iter().any(|(_, d)| d.act == Some(Action::Hold)),
            "{log:?}"
        );
    }

    #[test]
    fn offboard_loss_acts_per_com_obl_rc_act() {
        for (v, want) in [
            (0, Action::Hold),
            (3, Action::Hold),
            (4, Action::Hold),
            (5, Action::Hold),
            (7, Action::Disarm),
        ] {
            let c = Config {
                obl_action: Action::from_obl_act(v),
                ..cfg()
            };
            let mut fs = Failsafe::new();
            let mut mode = FlightMode::Offboard;
            let log = run(&mut fs, &c, 0.0, 1.0, &mut mode, |i| i.offboard_lost = true);
            // Return and Land hold first (COM_FAIL_ACT_T).
            assert_eq!(log.first().and_then(|(_, d)| d.act), Some(want), "{v}");
        }
        let c = Config {
            obl_action: Action::Land,
            fail_act_t_s: 0.0,
            ..cfg()
        };
        let mut fs = Failsafe::new();
        let mut mode = FlightMode::Offboard;
        let log = run(&mut fs, &c, 0.0, 1.0, &mut mode, |i| i.offboard_lost = true);
        assert_eq!(log.first().and_then(|(_, d)| d.act), Some(Action::Land));
    }
}
