//! The navigation layer: a small estimator of our own that turns the sensor model's samples
//! (IMU, magnetometer, barometer, GPS) into the position, velocity, attitude and heading the
//! flight code uses, with the validity flags PX4's estimator reports. Equations in docs/nav.md.
//!
//! Two halves: a complementary filter on the attitude quaternion ([`attitude`]) and, per NED
//! axis, a 3-state Kalman filter on position, velocity and accelerometer bias ([`kf`]). The
//! height comes from the reference `EKF2_HGT_REF` names (barometer or GNSS), falling back to the
//! other one when it fails, without a jump. Horizontal position without GPS dead-reckons on the
//! accelerometer for `EKF2_NOAID_TOUT`, then is declared invalid.
//!
//! Pure and deterministic: time comes in with the samples, nothing is allocated per update, no
//! I/O. Whether the flight code flies on this estimate or on the true state is `SIM_NAV_SRC`
//! ([`NavSource`]); the estimator runs either way on the live vehicle, so its flags (and the
//! failsafes that read them) behave the same.

pub mod attitude;
pub mod headless;
pub mod kf;

use nalgebra::Vector3;

use crate::frames::{self, Geodetic};
use crate::sensors::failure::SensorUnit;
use crate::sensors::{GpsFix, SensorOutputs, geomag};
use attitude::{AttitudeFilter, AttitudeGains, wrap_pi};
use kf::{AxisKf, AxisNoise};

/// What the flight code flies on (`SIM_NAV_SRC`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NavSource {
    /// 0: the plant's true state (the paper's experiments).
    #[default]
    Truth,
    /// 1: this estimator's output.
    Estimated,
}

impl NavSource {
    /// From `SIM_NAV_SRC` (anything but 1 is the truth).
    pub fn from_param(v: i32) -> Self {
        if v == 1 {
            NavSource::Estimated
        } else {
            NavSource::Truth
        }
    }

    /// Its `SIM_NAV_SRC` value (0 truth, 1 estimated), as the parameter table takes it.
    pub fn to_param(self) -> f64 {
        match self {
            NavSource::Truth => 0.0,
            NavSource::Estimated => 1.0,
        }
    }

    /// From the command line / scenario name (`truth`, `estimated`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "truth" => Some(NavSource::Truth),
            "estimated" => Some(NavSource::Estimated),
            _ => None,
        }
    }

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            NavSource::Truth => "truth",
            NavSource::Estimated => "estimated",
        }
    }
}

/// The sensor a height comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeightSource {
    /// None usable (dead reckoning, then invalid).
    #[default]
    None,
    /// The barometer (`EKF2_HGT_REF` 0).
    Baro,
    /// The GPS altitude (`EKF2_HGT_REF` 1).
    Gnss,
}

impl HeightSource {
    /// The preferred source for `EKF2_HGT_REF` (0 baro, 1 GNSS; 2 range sensor and 3 vision are
    /// not simulated: the barometer, as PX4 falls back to it).
    pub fn from_hgt_ref(v: i32) -> Self {
        if v == 1 {
            HeightSource::Gnss
        } else {
            HeightSource::Baro
        }
    }
}

/// Configuration from the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavConfig {
    /// `EKF2_HGT_REF`.
    pub hgt_ref: HeightSource,
    /// `EKF2_NOAID_TOUT` (µs): dead reckoning this long without aiding, then invalid.
    pub noaid_timeout_us: u64,
    /// Gravity (m/s^2).
    pub gravity_mps2: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            hgt_ref: HeightSource::Gnss,
            noaid_timeout_us: 5_000_000,
            gravity_mps2: 9.81,
        }
    }
}

/// Validity of each part of the solution (PX4's `estimator_status` / ESTIMATOR_STATUS flags).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NavFlags {
    /// Attitude good (the IMU delivers and the filter is aligned).
    pub attitude: bool,
    /// Heading good (the magnetometer fused lately, or the GPS keeps it observable).
    pub heading: bool,
    /// Horizontal velocity good (aided within `EKF2_NOAID_TOUT`).
    pub velocity_horiz: bool,
    /// Vertical velocity good.
    pub velocity_vert: bool,
    /// Horizontal position good (aided within `EKF2_NOAID_TOUT`).
    pub pos_horiz: bool,
    /// Height good (a height source fused within `EKF2_NOAID_TOUT`).
    pub pos_vert: bool,
    /// Global position good (horizontal position good and the GPS origin known).
    pub global: bool,
    /// Horizontal position without aiding, on the accelerometer alone, still within the timeout.
    pub dead_reckoning: bool,
    /// The last GPS sample was refused by the innovation check.
    pub gps_glitch: bool,
}

/// Innovation test ratios of the last fusions (1 = at the gate).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TestRatios {
    /// GPS velocity.
    pub vel: f64,
    /// GPS horizontal position.
    pub pos_horiz: f64,
    /// Height.
    pub pos_vert: f64,
    /// Magnetometer heading.
    pub mag: f64,
}

/// The estimate, in MAVLink frames (NED / FRD), about home.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavEstimate {
    /// Time of the estimate (µs).
    pub time_us: u64,
    /// Position (m, NED about home).
    pub pos_ned_m: Vector3<f64>,
    /// Velocity (m/s, NED).
    pub vel_ned_mps: Vector3<f64>,
    /// Roll, pitch, yaw (rad, ZYX); yaw continuous (not wrapped).
    pub euler_ned_rad: Vector3<f64>,
    /// Body rates, gyro minus the learned bias (rad/s, FRD).
    pub rates_frd_radps: Vector3<f64>,
    /// Horizontal position accuracy, 1 sigma (m).
    pub eph_m: f64,
    /// Vertical position accuracy (m).
    pub epv_m: f64,
    /// Validity.
    pub flags: NavFlags,
    /// The height source in use.
    pub height_source: HeightSource,
    /// Test ratios.
    pub ratios: TestRatios,
}

/// Sensor timeouts (µs): longer than a SLOW failure's period, so a slow sensor still counts.
const IMU_TIMEOUT_US: u64 = 50_000;
const MAG_TIMEOUT_US: u64 = 1_000_000;
const BARO_TIMEOUT_US: u64 = 1_500_000;
const GPS_TIMEOUT_US: u64 = 2_500_000;
/// A height source refused this long is given up (fallback to the other one).
const HEIGHT_REJECT_US: u64 = 2_000_000;
/// GPS positions refused this long reset the horizontal position to the GPS (as PX4's EKF).
const GPS_RESET_US: u64 = 5_000_000;
/// The heading stays valid this long after the last magnetometer fusion without GPS.
const HEADING_HOLD_US: u64 = 5_000_000;
/// Innovation gate (standard deviations), PX4's EKF2_*_GATE order of magnitude.
const GATE: f64 = 5.0;
/// For this long after alignment the heading follows the magnetometer [`MAG_ALIGN_BOOST`] times
/// faster: the first sample's noise (about 5 degrees at the default levels) is averaged out in a
/// second instead of in the filter's own 3 s, so a vehicle armed at once holds the heading it
/// had (PX4 refuses to arm until its heading has aligned).
const MAG_ALIGN_US: u64 = 1_000_000;
const MAG_ALIGN_BOOST: f64 = 10.0;
/// The magnetometer's heading is refused beyond this error (rad).
const MAG_GATE_RAD: f64 = 0.6;
/// Measurement noise floors (m, m/s, rad).
const GPS_POS_SIGMA_MIN_M: f64 = 0.03;
const GPS_VEL_SIGMA_MIN_MPS: f64 = 0.05;
const BARO_SIGMA_M: f64 = 0.15;
const GPS_ALT_SIGMA_MIN_M: f64 = 0.2;
/// Low-pass time constant of the acceleration derived from GPS velocity (s).
const ACCEL_LP_TAU_S: f64 = 0.05;
/// Process noise of the translational filter.
const AXIS_NOISE: AxisNoise = AxisNoise {
    accel: 0.35,
    bias: 0.003,
    sensor_bias: 0.0,
};
/// Random walk of the barometer's offset while another source is the height reference
/// (m / sqrt(Hz)): its offset is learned slowly against that reference.
const BARO_BIAS_NSD: f64 = 0.005;
/// Initial standard deviations `[p, v, b]`.
const AXIS_SIGMA0: [f64; 3] = [0.5, 0.3, 0.2];

/// Per-sensor bookkeeping: the last sample time seen and when (vehicle time) it was new.
#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    /// The last sample's time (None before the first: a first sample at time 0 is new).
    sample_us: Option<u64>,
    fresh_at_us: Option<u64>,
    new: bool,
}

impl Seen {
    fn see(&mut self, sample_us: u64, now_us: u64) {
        self.new = self.sample_us != Some(sample_us);
        if self.new {
            self.sample_us = Some(sample_us);
            self.fresh_at_us = Some(now_us);
        }
    }

    fn fresh(&self, now_us: u64, timeout_us: u64) -> bool {
        self.fresh_at_us
            .is_some_and(|t| now_us.saturating_sub(t) <= timeout_us)
    }
}

/// The estimator. See the module docs.
#[derive(Debug, Clone)]
pub struct Estimator {
    config: NavConfig,
    att: Option<AttitudeFilter>,
    axes: [AxisKf; 3],
    last_us: Option<u64>,
    imu: Seen,
    mag: Seen,
    baro: Seen,
    gps: Seen,
    /// Field at home (gauss, NED) and its declination (rad).
    field: Option<(Geodetic, f64)>,
    /// The barometer's offset is a state of the down axis (`c`: minus the pressure altitude is
    /// `p + c`), started at the first sample; GNSS: AMSL minus home AMSL minus height.
    baro_bias_known: bool,
    gnss_offset_m: f64,
    height_source: HeightSource,
    last_xy_aid_us: Option<u64>,
    last_z_aid_us: Option<u64>,
    last_mag_us: Option<u64>,
    gps_reject_since_us: Option<u64>,
    baro_reject_since_us: Option<u64>,
    gnss_reject_since_us: Option<u64>,
    /// Acceleration (NED) from the GPS velocity, low-passed, and the last GPS velocity.
    accel_lp: Vector3<f64>,
    last_gps_vel: Option<(u64, Vector3<f64>)>,
    yaw_unwrapped: f64,
    /// When the attitude was aligned (the fast heading alignment runs from here).
    aligned_at_us: Option<u64>,
    out: NavEstimate,
}

impl Estimator {
    /// Not yet aligned: the first IMU sample aligns it.
    pub fn new(config: NavConfig) -> Self {
        let axis = AxisKf::new(0.0, AXIS_SIGMA0);
        Estimator {
            config,
            att: None,
            axes: [axis; 3],
            last_us: None,
            imu: Seen::default(),
            mag: Seen::default(),
            baro: Seen::default(),
            gps: Seen::default(),
            field: None,
            baro_bias_known: false,
            gnss_offset_m: 0.0,
            height_source: HeightSource::None,
            last_xy_aid_us: None,
            last_z_aid_us: None,
            last_mag_us: None,
            gps_reject_since_us: None,
            baro_reject_since_us: None,
            gnss_reject_since_us: None,
            accel_lp: Vector3::zeros(),
            last_gps_vel: None,
            yaw_unwrapped: 0.0,
            aligned_at_us: None,
            out: NavEstimate::default(),
        }
    }

    /// Start from a known state (a headless run's initial state, as if converged): position,
    /// velocity (NED) and attitude (rad, ZYX) at `time_us`, with small uncertainties. The
    /// barometer's offset is taken at its next sample against this height.
    pub fn reset_to(
        &mut self,
        time_us: u64,
        pos_ned_m: Vector3<f64>,
        vel_ned_mps: Vector3<f64>,
        euler_ned_rad: Vector3<f64>,
    ) {
        let mut a = AttitudeFilter::aligned(
            Vector3::new(0.0, 0.0, -self.config.gravity_mps2),
            euler_ned_rad.z,
            AttitudeGains::default(),
        );
        a.q = nalgebra::UnitQuaternion::from_euler_angles(
            euler_ned_rad.x,
            euler_ned_rad.y,
            euler_ned_rad.z,
        );
        self.att = Some(a);
        self.yaw_unwrapped = euler_ned_rad.z;
        for k in 0..3 {
            let mut axis = AxisKf::new(pos_ned_m[k], [0.1, 0.05, 0.05]);
            axis.x.y = vel_ned_mps[k];
            self.axes[k] = axis;
        }
        self.baro_bias_known = false;
        self.last_us = Some(time_us);
        self.last_xy_aid_us = Some(time_us);
        self.last_z_aid_us = Some(time_us);
        self.last_mag_us = Some(time_us);
    }

    /// Change the configuration (EKF2_HGT_REF, EKF2_NOAID_TOUT) from the next update.
    pub fn configure(&mut self, config: NavConfig) {
        self.config = config;
    }

    /// The configuration in force.
    pub fn config(&self) -> &NavConfig {
        &self.config
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &NavEstimate {
        &self.out
    }

    /// Whether `unit` delivered within its timeout (the SYS_STATUS health bit also needs the
    /// sensor's own health, [`crate::sensors::failure::SensorFailures::healthy`]).
    pub fn sensor_fresh(&self, unit: SensorUnit, now_us: u64) -> bool {
        match unit {
            SensorUnit::Gyro | SensorUnit::Accel => self.imu.fresh(now_us, IMU_TIMEOUT_US),
            SensorUnit::Mag => self.mag.fresh(now_us, MAG_TIMEOUT_US),
            SensorUnit::Baro => self.baro.fresh(now_us, BARO_TIMEOUT_US),
            SensorUnit::Gps => self.gps.fresh(now_us, GPS_TIMEOUT_US),
        }
    }

    fn declination(&mut self, home: &Geodetic) -> f64 {
        match self.field {
            Some((h, d)) if h == *home => d,
            _ => {
                let f = geomag::field_ned_gauss(home.lat_deg, home.lon_deg, home.alt_amsl_m);
                let d = f.y.atan2(f.x);
                self.field = Some((*home, d));
                d
            }
        }
    }

    /// One update at `now_us` from the sensors' latest samples (call once per tick, after the
    /// sensor model's feed). A call at a time not after the last one changes nothing.
    pub fn update(&mut self, now_us: u64, s: &SensorOutputs, home: &Geodetic) -> &NavEstimate {
        let dt = match self.last_us {
            Some(t0) if now_us <= t0 => return &self.out,
            Some(t0) => (now_us - t0) as f64 * 1e-6,
            None => 0.0,
        };
        self.last_us = Some(now_us);
        let f = s.failures;
        self.imu.see(s.imu.time_us, now_us);
        self.mag.see(s.mag.time_us, now_us);
        self.baro.see(s.baro.time_us, now_us);
        self.gps.see(s.gps.time_us, now_us);
        let g = self.config.gravity_mps2;
        let decl = self.declination(home);
        let imu_ok = self.imu.fresh(now_us, IMU_TIMEOUT_US)
            && f.healthy(SensorUnit::Gyro)
            && f.healthy(SensorUnit::Accel);
        let mag_ok = self.mag.fresh(now_us, MAG_TIMEOUT_US)
            && f.healthy(SensorUnit::Mag)
            && s.mag.field_frd_gauss.norm() > 1e-6;
        let accel = s.imu.accel_frd_mps2;

        // Alignment: the first usable IMU sample (and the magnetometer's heading if there is one).
        if self.att.is_none() {
            if !imu_ok {
                return &self.out;
            }
            let mut a = AttitudeFilter::aligned(accel, 0.0, AttitudeGains::default());
            if mag_ok {
                let yaw = wrap_pi(decl - a.mag_heading(s.mag.field_frd_gauss));
                a = AttitudeFilter::aligned(accel, yaw, AttitudeGains::default());
                self.last_mag_us = Some(now_us);
            }
            self.yaw_unwrapped = a.euler().z;
            self.att = Some(a);
            self.aligned_at_us = Some(now_us);
            // The position from the first fix (the height too when GNSS is the reference; with
            // the barometer, height 0 is where the estimator started, as PX4's origin).
            if f.healthy(SensorUnit::Gps) && s.gps.fix == GpsFix::Fix3d {
                let gp = Geodetic {
                    lat_deg: s.gps.lat_deg,
                    lon_deg: s.gps.lon_deg,
                    alt_amsl_m: s.gps.alt_amsl_m,
                };
                let pos = frames::geodetic_to_ned(home, &gp);
                let axes = if self.config.hgt_ref == HeightSource::Gnss {
                    3
                } else {
                    2
                };
                for (k, axis) in self.axes.iter_mut().enumerate().take(axes) {
                    if pos[k].is_finite() {
                        axis.x.x = pos[k];
                    }
                }
            }
        }
        let Some(mut att) = self.att else {
            return &self.out;
        };

        // Attitude.
        let mut mag_ratio = self.out.ratios.mag;
        if imu_ok && dt > 0.0 {
            let mag_err = if mag_ok {
                let e = wrap_pi(decl - att.mag_heading(s.mag.field_frd_gauss));
                mag_ratio = (e / MAG_GATE_RAD).powi(2);
                let aligning = self
                    .aligned_at_us
                    .is_some_and(|t| now_us.saturating_sub(t) < MAG_ALIGN_US);
                (e.abs() <= MAG_GATE_RAD).then(|| {
                    self.last_mag_us = Some(now_us);
                    if aligning { MAG_ALIGN_BOOST * e } else { e }
                })
            } else {
                None
            };
            // The accelerometer tells the tilt only against a known acceleration. Once the GPS
            // that gave it is gone, a thrust-aligned airframe's specific force points along its
            // own body axis whatever its tilt, and "no acceleration" would pull the estimate
            // level while the vehicle is not: the tilt is held on the gyroscope (its bias learnt
            // while aided) until the GPS is back. Before the first fix the vehicle is at rest
            // and the accelerometer alone aligns it.
            let tilt_hold = self.last_gps_vel.is_none() && self.last_xy_aid_us.is_some();
            att.step(
                s.imu.gyro_frd_radps,
                (!tilt_hold).then_some((accel, self.accel_lp)),
                mag_err,
                g,
                dt,
            );
            // Translational prediction: a = R f + g.
            let a_ned = att.q * accel + Vector3::new(0.0, 0.0, g);
            if a_ned.iter().all(|c| c.is_finite()) {
                // The barometer's offset wanders only while another source is the reference.
                let down = AxisNoise {
                    sensor_bias: if self.height_source == HeightSource::Gnss {
                        BARO_BIAS_NSD
                    } else {
                        0.0
                    },
                    ..AXIS_NOISE
                };
                for (k, axis) in self.axes.iter_mut().enumerate() {
                    axis.predict(a_ned[k], dt, if k == 2 { down } else { AXIS_NOISE });
                }
            }
        }
        self.att = Some(att);

        // GPS.
        let gps_ok = self.gps.fresh(now_us, GPS_TIMEOUT_US)
            && f.healthy(SensorUnit::Gps)
            && s.gps.fix == GpsFix::Fix3d;
        let mut ratios = TestRatios {
            mag: mag_ratio,
            ..self.out.ratios
        };
        let mut glitch = self.out.flags.gps_glitch;
        if gps_ok && self.gps.new {
            let gp = Geodetic {
                lat_deg: s.gps.lat_deg,
                lon_deg: s.gps.lon_deg,
                alt_amsl_m: s.gps.alt_amsl_m,
            };
            let pos = frames::geodetic_to_ned(home, &gp);
            let r_pos = (0.5 * s.gps.eph_m * s.gps.eph_m).max(GPS_POS_SIGMA_MIN_M.powi(2));
            let r_vel = (s.gps.speed_accuracy_mps.powi(2)).max(GPS_VEL_SIGMA_MIN_MPS.powi(2));
            let v = s.gps.vel_ned_mps;
            let mut pos_ok = true;
            let mut worst_pos = 0.0f64;
            let mut worst_vel = 0.0f64;
            for k in 0..2 {
                let fp = self.axes[k].fuse(0, pos[k], r_pos, GATE);
                worst_pos = worst_pos.max(fp.test_ratio);
                pos_ok &= fp.accepted;
            }
            for k in 0..3 {
                let fv = self.axes[k].fuse(1, v[k], r_vel, GATE);
                worst_vel = worst_vel.max(fv.test_ratio);
            }
            ratios.pos_horiz = worst_pos;
            ratios.vel = worst_vel;
            glitch = !pos_ok;
            if pos_ok {
                self.gps_reject_since_us = None;
                self.last_xy_aid_us = Some(now_us);
            } else {
                let since = *self.gps_reject_since_us.get_or_insert(now_us);
                if now_us - since >= GPS_RESET_US {
                    // Refused for too long: the GPS is believed, as PX4's EKF resets to it.
                    for (k, axis) in self.axes.iter_mut().enumerate() {
                        if k < 2 {
                            axis.reset(0, pos[k], r_pos);
                        }
                        axis.reset(1, v[k], r_vel);
                    }
                    self.gps_reject_since_us = None;
                    self.last_xy_aid_us = Some(now_us);
                    glitch = false;
                }
            }
            // Acceleration from the GPS velocity (for the tilt correction).
            if let Some((t0, v0)) = self.last_gps_vel {
                let dtg = s.gps.time_us.saturating_sub(t0) as f64 * 1e-6;
                if dtg > 0.0 {
                    let a_raw = (v - v0) / dtg;
                    let alpha = dtg / (ACCEL_LP_TAU_S + dtg);
                    if a_raw.iter().all(|c| c.is_finite()) && pos_ok {
                        self.accel_lp += alpha * (a_raw - self.accel_lp);
                    }
                }
            }
            self.last_gps_vel = Some((s.gps.time_us, v));
        }
        if !gps_ok {
            self.accel_lp = Vector3::zeros();
            self.last_gps_vel = None;
            glitch = false;
        }

        // Height: the preferred source, else the other one, else none.
        let h_est = -self.axes[2].x.x;
        let baro_ok = self.baro.fresh(now_us, BARO_TIMEOUT_US)
            && f.healthy(SensorUnit::Baro)
            && s.baro.pressure_alt_m.is_finite();
        let baro_r = BARO_SIGMA_M.powi(2);
        if baro_ok && !self.baro_bias_known {
            self.axes[2].init_sensor_bias(-s.baro.pressure_alt_m, baro_r);
            self.baro_bias_known = true;
        }
        let rejected = |since: Option<u64>| since.is_some_and(|t| now_us - t >= HEIGHT_REJECT_US);
        let baro_usable = baro_ok && !rejected(self.baro_reject_since_us);
        let gnss_usable = gps_ok && !rejected(self.gnss_reject_since_us);
        let usable = |h: HeightSource| match h {
            HeightSource::Baro => baro_usable,
            HeightSource::Gnss => gnss_usable,
            HeightSource::None => false,
        };
        let preferred = self.config.hgt_ref;
        let other = match preferred {
            HeightSource::Gnss => HeightSource::Baro,
            _ => HeightSource::Gnss,
        };
        let source = if usable(preferred) {
            preferred
        } else if usable(other) {
            other
        } else {
            HeightSource::None
        };
        if source != self.height_source {
            // Switch without a jump: the new source's offset makes it read the estimate now.
            match source {
                HeightSource::Baro => {
                    // The offset learned against the other source stays, unless the barometer
                    // was being refused: then it is started again at the estimate.
                    if self.baro_reject_since_us.is_some() {
                        self.axes[2].init_sensor_bias(-s.baro.pressure_alt_m, baro_r);
                    }
                    self.baro_reject_since_us = None;
                }
                HeightSource::Gnss => {
                    self.gnss_offset_m = s.gps.alt_amsl_m - home.alt_amsl_m - h_est;
                    self.gnss_reject_since_us = None;
                }
                HeightSource::None => {}
            }
            // Going back to the preferred GNSS after a fallback: its own offset is true zero.
            if source == HeightSource::Gnss
                && preferred == HeightSource::Gnss
                && self.height_source == HeightSource::None
            {
                self.gnss_offset_m = 0.0;
            }
            self.height_source = source;
        }
        // The GNSS height when it is the source; the barometer (through its offset state) when
        // it is the source, and beside the GNSS height as PX4 fuses every height sensor.
        if source == HeightSource::Gnss && self.gps.new {
            let h = s.gps.alt_amsl_m - home.alt_amsl_m - self.gnss_offset_m;
            let r = s.gps.epv_m.max(GPS_ALT_SIGMA_MIN_M).powi(2);
            let fz = self.axes[2].fuse(0, -h, r, GATE);
            ratios.pos_vert = fz.test_ratio;
            if fz.accepted {
                self.gnss_reject_since_us = None;
                self.last_z_aid_us = Some(now_us);
            } else {
                self.gnss_reject_since_us.get_or_insert(now_us);
            }
        }
        if source == HeightSource::Baro {
            // The reference: its offset is the one it has, not a quantity to learn.
            self.axes[2].freeze_sensor_bias();
        }
        if baro_ok && self.baro.new && source != HeightSource::None {
            let fz = self.axes[2].fuse_biased(-s.baro.pressure_alt_m, baro_r, GATE);
            if source == HeightSource::Baro {
                ratios.pos_vert = fz.test_ratio;
            }
            if fz.accepted {
                self.baro_reject_since_us = None;
                self.last_z_aid_us = Some(now_us);
            } else {
                self.baro_reject_since_us.get_or_insert(now_us);
            }
        }

        // Output.
        let within = |t: Option<u64>, timeout: u64| t.is_some_and(|t| now_us - t < timeout);
        let xy_aided = within(self.last_xy_aid_us, self.config.noaid_timeout_us);
        let z_aided = within(self.last_z_aid_us, self.config.noaid_timeout_us);
        let attitude_ok = self.imu.fresh(now_us, IMU_TIMEOUT_US) && imu_ok;
        let e = att.euler();
        self.yaw_unwrapped += wrap_pi(e.z - self.yaw_unwrapped);
        let gps_recent = within(self.last_xy_aid_us, 1_000_000);
        self.out = NavEstimate {
            time_us: now_us,
            pos_ned_m: Vector3::new(self.axes[0].x.x, self.axes[1].x.x, self.axes[2].x.x),
            vel_ned_mps: Vector3::new(self.axes[0].x.y, self.axes[1].x.y, self.axes[2].x.y),
            euler_ned_rad: Vector3::new(e.x, e.y, self.yaw_unwrapped),
            rates_frd_radps: s.imu.gyro_frd_radps - att.gyro_bias,
            eph_m: (self.axes[0].p[(0, 0)] + self.axes[1].p[(0, 0)])
                .max(0.0)
                .sqrt(),
            epv_m: self.axes[2].std(0),
            flags: NavFlags {
                attitude: attitude_ok,
                heading: attitude_ok && (within(self.last_mag_us, HEADING_HOLD_US) || xy_aided),
                velocity_horiz: xy_aided,
                velocity_vert: xy_aided || z_aided,
                pos_horiz: xy_aided,
                pos_vert: z_aided,
                global: xy_aided && self.last_xy_aid_us.is_some(),
                dead_reckoning: xy_aided && !gps_recent,
                gps_glitch: glitch,
            },
            height_source: source,
            ratios,
        };
        &self.out
    }
}

#[cfg(test)]
mod tests;
