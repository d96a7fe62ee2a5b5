//! Follow-me along a straight line, headless (docs/follow.md, "Straight-line check"): the live
//! vehicle (the [`Vehicle`] `chadc-sitl run` steps, default parameters) taken off to 10 m and
//! put in AUTO.FOLLOW_TARGET behind a target that PX4's own straight-line follow test describes:
//! it stands still for 5 s, then goes north at 2 m/s, reported once a second with 1 m of position
//! noise per axis, the follow angle changed to 180, 0, 45 and -45 deg at reports 5, 20, 35 and
//! 55 (8 m distance, 10 m height, FLW_TGT_MAX_VEL 15 m/s). From 10 reports after each change the
//! vehicle's offset to the true target is compared with the one the angle asks for, as that test
//! does (its tolerance: 11 m per axis).
//!
//! A pure, deterministic function of its [`FollowLineSpec`]: no sockets, no clock
//! (`cargo run --release --example follow_straight` prints it; tests/follow_line.rs checks it).

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::autopilot::command::FollowTargetReport;
use crate::autopilot::{CommandResult, FlightMode, Param, VehicleCommand};
use crate::frames;
use crate::link::VehicleApi;
use crate::nav::NavSource;
use crate::runner::VehicleConfig;
use crate::runner::vehicle::Vehicle;

/// Ticks of the vehicle (1 ms) per second.
const TICKS_PER_S: usize = 1000;
/// Reports sent.
pub const REPORTS: usize = 75;
/// The target starts moving after this report.
pub const START_REPORT: usize = 5;
/// `(report, follow angle in degrees)`: where the angle changes.
pub const ANGLE_CHANGES: [(usize, f64); 4] = [(5, 180.0), (20, 0.0), (35, 45.0), (55, -45.0)];
/// Checks start this many reports after a change.
pub const SETTLE_REPORTS: usize = 10;
/// Follow distance (m) and height (m).
pub const DISTANCE_M: f64 = 8.0;
pub const HEIGHT_M: f64 = 10.0;
/// The target's speed north (m/s).
pub const TARGET_SPEED_MPS: f64 = 2.0;

/// What to fly.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowLineSpec {
    /// `SIM_NAV_SRC`.
    pub nav: NavSource,
    /// Seeds the report noise and `SIM_SENS_SEED`.
    pub seed: u64,
    /// Report the target's velocity too (0.1 m/s noise per axis).
    pub with_velocity: bool,
    /// Position noise (m) of the target's k-th move from row k (instead of drawn from the seed),
    /// rows repeating the last one past its end.
    pub noise_table: Option<Vec<[f64; 3]>>,
    /// Each report up to this much later than the last plus a second, drawn from the seed (ms):
    /// a client's loop that sleeps a second and then does its work.
    pub jitter_ms: u64,
}

impl FollowLineSpec {
    /// Noise drawn from `seed`, reports exactly once a second.
    pub fn new(nav: NavSource, seed: u64) -> Self {
        FollowLineSpec {
            nav,
            seed,
            with_velocity: false,
            noise_table: None,
            jitter_ms: 0,
        }
    }
}

/// One follow angle's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleResult {
    /// The follow angle (deg).
    pub angle_deg: f64,
    /// The largest |offset - expected offset| north and east over its checks (m).
    pub worst_north_m: f64,
    pub worst_east_m: f64,
}

/// What the flight did.
#[derive(Debug, Clone, PartialEq)]
pub struct FollowLineResult {
    /// Per follow angle, in the order flown.
    pub angles: Vec<AngleResult>,
    /// The largest horizontal distance of the follow setpoint from where the angle asks for,
    /// over the checks (m): the target estimate's and the course's error.
    pub setpoint_err_m: f64,
    /// The largest horizontal distance of the vehicle from its follow setpoint, over the checks
    /// (m): how well it keeps up.
    pub tracking_err_m: f64,
}

impl FollowLineResult {
    /// The largest per-axis offset error of any angle (m).
    pub fn worst_m(&self) -> f64 {
        self.angles
            .iter()
            .map(|a| a.worst_north_m.max(a.worst_east_m))
            .fold(0.0, f64::max)
    }
}

/// Why a flight could not be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FollowLineError {
    #[error("setting up the vehicle: {0}")]
    Setup(String),
    #[error("refused: {0}")]
    Refused(String),
}

fn expected_offset(angle_deg: f64) -> Vector3<f64> {
    let a = angle_deg.to_radians();
    Vector3::new(DISTANCE_M * a.cos(), DISTANCE_M * a.sin(), 0.0)
}

/// Fly the straight line. See the module docs.
pub fn measure(spec: &FollowLineSpec) -> Result<FollowLineResult, FollowLineError> {
    let mut v = Vehicle::new(None, &VehicleConfig::default())
        .map_err(|e| FollowLineError::Setup(e.to_string()))?;
    let nav = spec.nav.to_param();
    for (p, x) in [
        (Param::SimNavSrc, nav),
        (Param::SimSensSeed, (spec.seed % 1_000_000) as f64),
        (Param::MisTakeoffAlt, HEIGHT_M),
        (Param::FlwTgtHt, HEIGHT_M),
        (Param::FlwTgtDst, DISTANCE_M),
        (Param::FlwTgtFa, 0.0),
        (Param::FlwTgtRs, 0.1),
        (Param::FlwTgtAltM, 0.0),
        (Param::FlwTgtMaxVel, 15.0),
    ] {
        v.set_param(p, x)
            .map_err(|e| FollowLineError::Setup(format!("{}: {e}", p.def().name)))?;
    }
    for _ in 0..5 * TICKS_PER_S {
        v.tick();
    }
    let command = |v: &mut Vehicle, cmd: VehicleCommand| {
        let r = v.command(cmd);
        if r.result == CommandResult::Accepted {
            Ok(())
        } else {
            Err(FollowLineError::Refused(format!("{cmd:?}: {:?}", r.reason)))
        }
    };
    for cmd in VehicleCommand::ARM_AND_TAKE_OFF {
        command(&mut v, cmd)?;
    }
    for _ in 0..20 * TICKS_PER_S {
        v.tick();
    }
    command(
        &mut v,
        VehicleCommand::SetFlightMode(FlightMode::FollowTarget),
    )?;
    let home = v.status().home;
    let mut target = v.status().pos_ned_m;
    let mut rng = rand::rngs::StdRng::seed_from_u64(spec.seed);
    let pos_noise = Normal::new(0.0, 1.0).map_err(|e| FollowLineError::Setup(e.to_string()))?;
    let vel_noise = Normal::new(0.0, 0.1).map_err(|e| FollowLineError::Setup(e.to_string()))?;
    let mut angle_deg = 0.0f64;
    let mut check_from = START_REPORT + SETTLE_REPORTS;
    let mut out = FollowLineResult {
        angles: Vec::new(),
        setpoint_err_m: 0.0,
        tracking_err_m: 0.0,
    };
    for i in 0..REPORTS {
        // Where both are now: the checks compare these (the test reads both before it moves
        // the target and sends the moved target).
        let drone = v.status().pos_ned_m;
        let target_now = target;
        if let Some(&(_, a)) = ANGLE_CHANGES.iter().find(|(k, _)| *k == i) {
            angle_deg = a;
            v.set_param(Param::FlwTgtFa, a)
                .map_err(|e| FollowLineError::Setup(format!("FLW_TGT_FA: {e}")))?;
            check_from = i + SETTLE_REPORTS;
            out.angles.push(AngleResult {
                angle_deg: a,
                worst_north_m: 0.0,
                worst_east_m: 0.0,
            });
        }
        if i > START_REPORT {
            target.x += TARGET_SPEED_MPS;
        }
        if i >= check_from {
            let want = expected_offset(angle_deg);
            let off = drone - target_now;
            if let Some(w) = out.angles.last_mut() {
                w.worst_north_m = w.worst_north_m.max((off.x - want.x).abs());
                w.worst_east_m = w.worst_east_m.max((off.y - want.y).abs());
            }
            let f = v.autopilot().follow_state();
            if let Some(t) = f.target_filtered() {
                let th = f.orbit().angle;
                let sp = t + Vector3::new(DISTANCE_M * th.cos(), DISTANCE_M * th.sin(), 0.0);
                out.setpoint_err_m = out
                    .setpoint_err_m
                    .max((sp - (target_now + want)).xy().norm());
                out.tracking_err_m = out.tracking_err_m.max((drone - sp).xy().norm());
            }
        }
        let noise = match &spec.noise_table {
            Some(t) if !t.is_empty() => {
                Vector3::from(t[i.saturating_sub(START_REPORT).min(t.len() - 1)])
            }
            _ => Vector3::from_fn(|_, _| pos_noise.sample(&mut rng)),
        };
        let g = frames::ned_to_geodetic(&home, target + noise);
        let vel = if !spec.with_velocity {
            [f64::NAN; 3]
        } else {
            let moving = if i > START_REPORT {
                TARGET_SPEED_MPS
            } else {
                0.0
            };
            [
                moving + vel_noise.sample(&mut rng),
                vel_noise.sample(&mut rng),
                vel_noise.sample(&mut rng),
            ]
        };
        command(
            &mut v,
            VehicleCommand::FollowTarget(FollowTargetReport {
                lat_deg: g.lat_deg,
                lon_deg: g.lon_deg,
                alt_amsl_m: g.alt_amsl_m,
                vel_ned_mps: vel,
            }),
        )?;
        let jitter = if spec.jitter_ms > 0 {
            rand::RngExt::random_range(&mut rng, 0..spec.jitter_ms) as usize
        } else {
            0
        };
        for _ in 0..TICKS_PER_S + jitter {
            v.tick();
        }
    }
    Ok(out)
}
