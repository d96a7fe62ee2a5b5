//! The flight battery: a LiPo pack of `n` cells with a capacity and an internal resistance,
//! drained by the electrical power the rotors draw (from the rotor model's shaft power), with
//! the voltage sagging under that current. Pure: the power and `dt` are passed in.
//!
//! Model (ours; docs/design.md, "Battery"):
//! - shaft power of a rotor is its drag moment times its speed, `P = d w^3` (the paper's rotor
//!   drag coefficient `d`); the electrical power is the sum over the rotors divided by the
//!   drive efficiency, plus the avionics' constant draw;
//! - the open-circuit cell voltage falls linearly with the state of charge from V_CHARGED to
//!   V_EMPTY (the curve PX4's voltage-based estimate inverts, so the two agree);
//! - the terminal voltage is `V = V_oc - I R` with `I = P / V` (solved exactly), so the sag
//!   grows with the load;
//! - the charge used is the integral of the current (times a drain factor, for tests); the
//!   remaining fraction stops at a floor (PX4 SITL's SIM_BAT_MIN_PCT) so long sessions fly on.

/// Drive (motor + ESC) efficiency: electrical power = shaft power / this.
pub const DRIVE_EFFICIENCY: f64 = 0.75;
/// Avionics draw (W).
pub const AVIONICS_W: f64 = 5.0;
/// Time constant of the averaged current used for the time-remaining estimate (s).
const CURRENT_FILTER_TAU_S: f64 = 5.0;

/// PX4's battery warning levels (`battery_status.warning`; BATTERY_STATUS charge_state is this
/// plus 2 for OK..EMERGENCY).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum BatteryWarning {
    /// Above BAT_LOW_THR.
    #[default]
    None,
    /// At or below BAT_LOW_THR.
    Low,
    /// At or below BAT_CRIT_THR.
    Critical,
    /// At or below BAT_EMERGEN_THR.
    Emergency,
}

impl BatteryWarning {
    /// MAV_BATTERY_CHARGE_STATE: 1 OK, 2 LOW, 3 CRITICAL, 4 EMERGENCY.
    pub fn charge_state(self) -> u8 {
        match self {
            BatteryWarning::None => 1,
            BatteryWarning::Low => 2,
            BatteryWarning::Critical => 3,
            BatteryWarning::Emergency => 4,
        }
    }
}

/// The pack and the simulation's drain settings (BAT1_*, BAT_*_THR, SIM_BAT_*).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryConfig {
    /// BAT1_CAPACITY (mAh).
    pub capacity_mah: f64,
    /// BAT1_N_CELLS.
    pub n_cells: u32,
    /// BAT1_V_CHARGED (V per cell).
    pub v_charged: f64,
    /// BAT1_V_EMPTY (V per cell).
    pub v_empty: f64,
    /// BAT1_R_INTERNAL (ohm, the whole pack).
    pub r_internal_ohm: f64,
    /// BAT_LOW_THR (0..1).
    pub low_thr: f64,
    /// BAT_CRIT_THR.
    pub crit_thr: f64,
    /// BAT_EMERGEN_THR.
    pub emergen_thr: f64,
    /// SIM_BAT_MIN_PCT / 100: the remaining fraction never drops below this.
    pub min_remaining: f64,
    /// SIM_BAT_DRAIN_F: charge is used this many times faster than the current says.
    pub drain_factor: f64,
}

impl Default for BatteryConfig {
    /// A 4S 5 Ah pack (the parameter defaults).
    fn default() -> Self {
        BatteryConfig {
            capacity_mah: 5000.0,
            n_cells: 4,
            v_charged: 4.05,
            v_empty: 3.6,
            r_internal_ohm: 0.005,
            low_thr: 0.15,
            crit_thr: 0.07,
            emergen_thr: 0.05,
            min_remaining: 0.5,
            drain_factor: 1.0,
        }
    }
}

/// What the battery reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryState {
    /// Terminal voltage (V).
    pub voltage_v: f64,
    /// Per-cell terminal voltage (V).
    pub cell_v: f64,
    /// Current (A).
    pub current_a: f64,
    /// Charge used (mAh, including the drain factor).
    pub used_mah: f64,
    /// Remaining fraction (0..1).
    pub remaining: f64,
    /// Warning level.
    pub warning: BatteryWarning,
    /// Time until empty at the averaged current (s), if drawing any.
    pub time_remaining_s: Option<f64>,
}

/// The battery. See the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    config: BatteryConfig,
    used_mah: f64,
    current_avg_a: f64,
    state: BatteryState,
}

/// Electrical power (W) for rotor speeds `speeds_radps` with drag coefficient `d` (N m s^2).
pub fn electrical_power_w(speeds_radps: &[f64; 4], drag_coeff_nms2: f64) -> f64 {
    let shaft: f64 = speeds_radps
        .iter()
        .map(|w| drag_coeff_nms2 * w.abs().powi(3))
        .sum();
    shaft / DRIVE_EFFICIENCY + AVIONICS_W
}

impl Battery {
    /// Full, at rest.
    pub fn new(config: BatteryConfig) -> Self {
        let mut b = Battery {
            config,
            used_mah: 0.0,
            current_avg_a: 0.0,
            state: BatteryState {
                voltage_v: 0.0,
                cell_v: 0.0,
                current_a: 0.0,
                used_mah: 0.0,
                remaining: 1.0,
                warning: BatteryWarning::None,
                time_remaining_s: None,
            },
        };
        b.step(0.0, 0.0);
        b
    }

    /// The configuration.
    pub fn config(&self) -> &BatteryConfig {
        &self.config
    }

    /// New settings; the charge used is kept.
    pub fn set_config(&mut self, config: BatteryConfig) {
        self.config = config;
        self.step(self.state.current_a * self.state.voltage_v, 0.0);
    }

    /// The last state.
    pub fn state(&self) -> &BatteryState {
        &self.state
    }

    fn open_circuit_cell_v(&self, remaining: f64) -> f64 {
        let c = &self.config;
        c.v_empty + (c.v_charged - c.v_empty) * remaining.clamp(0.0, 1.0)
    }

    /// Draw `power_w` for `dt_s`.
    pub fn step(&mut self, power_w: f64, dt_s: f64) {
        let c = self.config;
        let cells = f64::from(c.n_cells.max(1));
        let capacity = c.capacity_mah.max(1.0);
        let remaining = (1.0 - self.used_mah / capacity).max(c.min_remaining.clamp(0.0, 1.0));
        let v_oc = cells * self.open_circuit_cell_v(remaining);
        let p = power_w.max(0.0);
        let r = c.r_internal_ohm.max(0.0);
        // V^2 - V_oc V + P R = 0; past the pack's largest power the voltage halves.
        let disc = v_oc * v_oc - 4.0 * p * r;
        let v = if disc > 0.0 {
            0.5 * (v_oc + disc.sqrt())
        } else {
            0.5 * v_oc
        };
        let current = if v > 0.0 { p / v } else { 0.0 };
        if dt_s > 0.0 {
            let floor_mah = capacity * (1.0 - c.min_remaining.clamp(0.0, 1.0));
            self.used_mah = (self.used_mah + current * dt_s / 3.6 * c.drain_factor.max(0.0))
                .min(floor_mah.max(self.used_mah));
            let k = (dt_s / CURRENT_FILTER_TAU_S).min(1.0);
            self.current_avg_a += k * (current - self.current_avg_a);
        }
        let remaining = (1.0 - self.used_mah / capacity).max(c.min_remaining.clamp(0.0, 1.0));
        let warning = if remaining <= c.emergen_thr {
            BatteryWarning::Emergency
        } else if remaining <= c.crit_thr {
            BatteryWarning::Critical
        } else if remaining <= c.low_thr {
            BatteryWarning::Low
        } else {
            BatteryWarning::None
        };
        // Time to empty at the averaged current, sped up by the drain factor.
        let drain_a = self.current_avg_a * c.drain_factor.max(0.0);
        let time_remaining_s = (drain_a > 0.1).then(|| remaining * capacity * 3.6 / drain_a);
        self.state = BatteryState {
            voltage_v: v,
            cell_v: v / cells,
            current_a: current,
            used_mah: self.used_mah,
            remaining,
            warning,
            time_remaining_s,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hover of the paper's 2 kg quadrotor: four rotors at sqrt(m g / 4 b).
    fn hover_power() -> f64 {
        let w = (2.0_f64 * 9.81 / (4.0 * 2.551e-5)).sqrt();
        electrical_power_w(&[w; 4], 0.64e-6)
    }

    #[test]
    fn hover_draws_about_18_a_from_a_full_4s_pack_and_the_voltage_sags_with_load() {
        let p = hover_power();
        assert!((250.0..330.0).contains(&p), "{p} W");
        let mut b = Battery::new(BatteryConfig::default());
        assert!(
            (b.state().voltage_v - 16.2).abs() < 1e-9,
            "at rest: 4 x 4.05 V"
        );
        b.step(p, 0.001);
        let s = *b.state();
        assert!((15.0..21.0).contains(&s.current_a), "{} A", s.current_a);
        let sag = 16.2 - s.voltage_v;
        assert!((sag - s.current_a * 0.005).abs() < 1e-3, "sag {sag} = I R");
        // Double the resistance, double the sag.
        let mut b2 = Battery::new(BatteryConfig {
            r_internal_ohm: 0.05,
            ..BatteryConfig::default()
        });
        b2.step(p, 0.001);
        assert!(16.2 - b2.state().voltage_v > 9.0 * sag);
    }

    #[test]
    fn the_charge_drains_with_the_current_to_the_floor_and_the_levels_follow() {
        let cfg = BatteryConfig {
            capacity_mah: 100.0,
            min_remaining: 0.0,
            ..BatteryConfig::default()
        };
        let mut b = Battery::new(cfg);
        let p = hover_power();
        let mut levels = vec![];
        let mut t = 0.0;
        while t < 60.0 {
            b.step(p, 0.01);
            t += 0.01;
            if levels.last() != Some(&b.state().warning) {
                levels.push(b.state().warning);
            }
        }
        assert_eq!(
            levels,
            [
                BatteryWarning::None,
                BatteryWarning::Low,
                BatteryWarning::Critical,
                BatteryWarning::Emergency
            ]
        );
        // 100 mAh at ~18 A is ~20 s: empty after 60 s, and the voltage fell to ~4 x 3.6 V.
        assert_eq!(b.state().remaining, 0.0);
        assert!(b.state().voltage_v < 14.5, "{}", b.state().voltage_v);
        // With a floor, it stops there; a drain factor speeds it up.
        let mut b = Battery::new(BatteryConfig {
            drain_factor: 10.0,
            ..BatteryConfig::default()
        });
        for _ in 0..600_000 {
            b.step(p, 0.001);
        }
        // 5 Ah at 10 x 18 A: half gone in ~50 s; the floor holds it at 50 %.
        assert_eq!(b.state().remaining, 0.5);
        assert_eq!(b.state().warning, BatteryWarning::None);
    }

    #[test]
    fn time_remaining_is_the_remaining_charge_at_the_averaged_current() {
        let mut b = Battery::new(BatteryConfig {
            min_remaining: 0.0,
            ..BatteryConfig::default()
        });
        assert_eq!(b.state().time_remaining_s, None);
        let p = hover_power();
        for _ in 0..60_000 {
            b.step(p, 0.001);
        }
        let s = *b.state();
        let expect = s.remaining * 5000.0 * 3.6 / s.current_a;
        let got = s.time_remaining_s.unwrap_or(0.0);
        assert!((got - expect).abs() / expect < 0.02, "{got} vs {expect}");
        assert!(
            (800.0..1100.0).contains(&got),
            "{got} s: a 5 Ah pack hovers ~16 min"
        );
    }
}
