//! The hover check of the navigation layer (docs/nav.md, "Hover on the estimate"): the live
//! vehicle (the same [`Vehicle`] `chadc-sitl run` steps, with its default parameters and sensor
//! noise, no scenario) driven tick by tick with scripted time, armed, taken off to
//! `MIS_TAKEOFF_ALT` and held; over a window after it settled, how far the true position strays
//! from the hold setpoint, flying on `truth` or on `estimated` (`SIM_NAV_SRC`).
//!
//! A pure, deterministic function of its [`HoverSpec`]: no sockets, no clock; the same spec gives
//! the same numbers bit for bit (`cargo run --release --example nav_hover` prints them,
//! tests/nav_hover.rs holds them as golden numbers).

use nalgebra::Vector3;

use crate::autopilot::{CommandResult, FlightMode, Param, VehicleCommand};
use crate::link::VehicleApi;
use crate::nav::NavSource;
use crate::runner::VehicleConfig;
use crate::runner::vehicle::Vehicle;

/// What to fly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverSpec {
    /// `SIM_NAV_SRC`.
    pub nav: NavSource,
    /// `EKF2_HGT_REF` (0 barometer, 1 GNSS).
    pub hgt_ref: i32,
    /// `SIM_SENS_SEED`: the sensor noise.
    pub sensor_seed: i32,
    /// `MIS_TAKEOFF_ALT` (m).
    pub alt_m: f64,
    /// On the ground before arming (s): the estimator aligns and converges (PX4 waits too).
    pub ground_s: f64,
    /// After the takeoff has ended in Hold, before the window opens (s).
    pub settle_s: f64,
    /// The window the deviations are taken over (s).
    pub window_s: f64,
    /// GPS noise other than the default: `SIM_GPS_NOISE_H`, `SIM_GPS_NOISE_V` (m),
    /// `SIM_GPS_NOISE_S` (m/s), `SIM_GPS_NOISE_TP`, `SIM_GPS_NOISE_TV` (s; 0 white).
    pub gps_noise: Option<[f64; 5]>,
}

impl HoverSpec {
    /// The standard check: 5 s on the ground, takeoff to 10 m, 10 s to settle in Hold, 30 s.
    pub fn standard(nav: NavSource, hgt_ref: i32, sensor_seed: i32) -> Self {
        HoverSpec {
            nav,
            hgt_ref,
            sensor_seed,
            alt_m: 10.0,
            ground_s: 5.0,
            settle_s: 10.0,
            window_s: 30.0,
            gps_noise: None,
        }
    }
}

/// Deviations over the window (m). "True" is the plant's position; the setpoint is the hold
/// target the autopilot flies to (in its own frame: the estimate's when flying on it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HoverDeviation {
    /// Largest horizontal distance of the true position from the setpoint.
    pub horiz_max_m: f64,
    /// RMS of that distance.
    pub horiz_rms_m: f64,
    /// Largest vertical distance.
    pub vert_max_m: f64,
    /// RMS of the vertical distance.
    pub vert_rms_m: f64,
    /// Largest horizontal estimation error (estimate minus truth).
    pub est_horiz_max_m: f64,
    /// RMS horizontal estimation error.
    pub est_horiz_rms_m: f64,
    /// Largest vertical estimation error.
    pub est_vert_max_m: f64,
    /// RMS vertical estimation error.
    pub est_vert_rms_m: f64,
    /// Time from the takeoff command to Hold (s).
    pub takeoff_s: f64,
}

/// Why a check could not be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HoverError {
    /// The vehicle could not be built or a parameter was refused.
    #[error("setup: {0}")]
    Setup(String),
    /// Arming or the takeoff was refused.
    #[error("command refused: {0}")]
    Refused(String),
    /// No Hold within the bound after the takeoff command.
    #[error("no Hold {0} s after the takeoff command")]
    NoHold(f64),
    /// The mode left Hold during the window (a failsafe).
    #[error("left Hold at {0} s into the window ({1:?})")]
    LeftHold(f64, FlightMode),
}

/// Longest takeoff waited for (s).
const TAKEOFF_BOUND_S: f64 = 60.0;

/// Fly `spec` and measure (see the module docs).
pub fn measure(spec: &HoverSpec) -> Result<HoverDeviation, HoverError> {
    let mut v = Vehicle::new(None, &VehicleConfig::default())
        .map_err(|e| HoverError::Setup(e.to_string()))?;
    let nav_src = spec.nav.to_param();
    for (p, x) in [
        (Param::SimSensSeed, f64::from(spec.sensor_seed)),
        (Param::SimNavSrc, nav_src),
        (Param::Ekf2HgtRef, f64::from(spec.hgt_ref)),
        (Param::MisTakeoffAlt, spec.alt_m),
    ] {
        v.set_param(p, x)
            .map_err(|e| HoverError::Setup(format!("{}: {e}", p.def().name)))?;
    }
    if let Some([h, vert, speed, tau_pos, tau_vel]) = spec.gps_noise {
        for (p, x) in [
            (Param::SimGpsNoiseH, h),
            (Param::SimGpsNoiseV, vert),
            (Param::SimGpsNoiseS, speed),
            (Param::SimGpsNoiseTp, tau_pos),
            (Param::SimGpsNoiseTv, tau_vel),
        ] {
            v.set_param(p, x)
                .map_err(|e| HoverError::Setup(format!("{}: {e}", p.def().name)))?;
        }
    }
    let dt = v.sim().dt_s();
    let ticks = |s: f64| (s / dt).round().max(0.0) as u64;
    for _ in 0..ticks(spec.ground_s) {
        v.tick();
    }
    for cmd in VehicleCommand::ARM_AND_TAKE_OFF {
        let r = v.command(cmd);
        if r.result != CommandResult::Accepted {
            return Err(HoverError::Refused(format!(
                "{:?}: {}",
                r.result,
                r.reason.unwrap_or("")
            )));
        }
    }
    let mut takeoff_ticks = 0u64;
    // The takeoff is over when the mode is Hold (PX4's takeoff ends in Loiter).
    while v.autopilot().mode() != FlightMode::Hold {
        if takeoff_ticks >= ticks(TAKEOFF_BOUND_S) {
            return Err(HoverError::NoHold(TAKEOFF_BOUND_S));
        }
        v.tick();
        takeoff_ticks += 1;
    }
    for _ in 0..ticks(spec.settle_s) {
        v.tick();
    }
    let n = ticks(spec.window_s);
    let mut out = HoverDeviation {
        takeoff_s: takeoff_ticks as f64 * dt,
        ..HoverDeviation::default()
    };
    let mut sums = [0.0f64; 4];
    for k in 0..n {
        v.tick();
        let mode = v.autopilot().mode();
        let Some(target) = v
            .autopilot()
            .position_target()
            .filter(|_| mode == FlightMode::Hold)
        else {
            return Err(HoverError::LeftHold(k as f64 * dt, mode));
        };
        let p = v.sim().state().pos_m;
        let d: Vector3<f64> = p - target;
        let e = v.status().nav.pos_ned_m - v.status().pos_ned_m;
        let xs = [d.xy().norm(), d.z.abs(), e.xy().norm(), e.z.abs()];
        let maxes = [
            &mut out.horiz_max_m,
            &mut out.vert_max_m,
            &mut out.est_horiz_max_m,
            &mut out.est_vert_max_m,
        ];
        for ((m, s), x) in maxes.into_iter().zip(sums.iter_mut()).zip(xs) {
            *m = m.max(x);
            *s += x * x;
        }
    }
    let rms = |s: f64| (s / n.max(1) as f64).sqrt();
    out.horiz_rms_m = rms(sums[0]);
    out.vert_rms_m = rms(sums[1]);
    out.est_horiz_rms_m = rms(sums[2]);
    out.est_vert_rms_m = rms(sums[3]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_check_on_the_truth_holds_still_and_is_repeatable() {
        let spec = HoverSpec {
            settle_s: 2.0,
            window_s: 2.0,
            ..HoverSpec::standard(NavSource::Truth, 1, 1)
        };
        let a = measure(&spec).expect("flown");
        assert!(a.horiz_max_m < 0.01 && a.vert_max_m < 0.05, "{a:?}");
        assert!(a.takeoff_s > 1.0 && a.takeoff_s < TAKEOFF_BOUND_S, "{a:?}");
        assert!(
            a.est_horiz_max_m > 0.0,
            "the estimator runs beside the truth"
        );
        assert_eq!(a, measure(&spec).expect("flown"), "deterministic");
    }
}
