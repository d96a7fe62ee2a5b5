//! The sensor model: what the vehicle's accelerometer, gyroscope, magnetometer, barometer and GPS
//! receiver would read, computed from the plant's true state once per tick.
//!
//! Pure and deterministic: no I/O, no clock (time comes in with the [`Truth`]), one seeded random
//! stream per sensor, so the same seed and the same flight give the same samples bit for bit, and
//! changing one sensor's rate leaves the other sensors' samples unchanged. A tick allocates
//! nothing: the outputs are plain `Copy` structs, sample-and-hold between each sensor's samples,
//! which the vehicle stores in its status for the telemetry streams.
//!
//! | sensor | model | rate |
//! |---|---|---|
//! | accelerometer | true specific force `a - g` in body FRD (`a` the velocity change over the tick, so ground contact is felt) + bias + white noise | every tick |
//! | gyroscope | true body rates (FRD) + bias + white noise | every tick |
//! | magnetometer | the Earth's field at home ([`geomag`]) rotated into the body + offset + white noise | `SIM_MAG_RATE` |
//! | barometer | ISA pressure at the true altitude ([`atmosphere`]) + offset + white noise; ISA temperature + offset; pressure altitude from the measured pressure | `SIM_BARO_RATE` |
//! | GPS | true position and velocity `SIM_GPS_DELAY` ago + first-order Gauss-Markov noise; 3D fix when `SIM_GPS_USED` >= 4 | `SIM_GPS_RATE` |
//!
//! Defaults follow PX4's SIH quadrotor and its simulated sensors: accelerometer noise 0.1 m/s^2
//! and gyroscope noise 0.01 rad/s per axis (`sih.cpp`), magnetometer 0.02 gauss at 50 Hz
//! (`sensor_mag_sim`), barometer 1 Pa at 20 Hz (`sensor_baro_sim`), GPS at 8 Hz with 10
//! satellites and no delay (`sensor_gps_sim`; PX4's SIH documentation has the estimator's
//! `EKF2_GPS_DELAY` set to 0 because the simulated GPS has none). GPS noise is correlated, as in
//! PX4's current GPS simulator: each position and velocity axis carries a first-order
//! Gauss-Markov process `n_k = phi n_(k-1) + sigma sqrt(1 - phi^2) w_k`, `phi = exp(-dt / tau)`,
//! whose stationary standard deviation is the configured sigma (`SIM_GPS_NOISE_H/V/S`) and whose
//! correlation time is `SIM_GPS_NOISE_TP` / `SIM_GPS_NOISE_TV` (0 gives white noise). The defaults
//! are the stationary levels and correlations of PX4's model at 8 Hz: 2.5 cm horizontal, 3.7 cm
//! vertical, 2.4 cm/s, with 0.46 s and 0.20 s correlation times (docs/nav.md). Its reported
//! accuracy follows from the configured noise (`eph` = sqrt(2) sigma_h, `epv` = sigma_v), its
//! HDOP/VDOP are PX4's fixed 0.7 / 1.1.
//!
//! The navigation estimator (`crate::nav`) turns these samples into the state the flight code
//! flies on when `SIM_NAV_SRC` = 1 (the live default); the plant itself never reads them.

pub mod atmosphere;
pub mod failure;
pub mod geomag;
pub mod params;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};

use crate::frames::{self, Geodetic};
use failure::{FailureType, SensorFailures, SensorUnit};

/// Past states kept for the GPS delay: one per tick, so at a 1 kHz tick the longest delay that
/// can be honoured is 1.023 s (the parameter allows 500 ms). A longer look-back reads the oldest.
pub const GPS_HISTORY_LEN: usize = 1024;
/// Fewer satellites than this give no fix (PX4's GPS simulator).
pub const MIN_SATELLITES_FOR_FIX: u8 = 4;
/// HDOP and VDOP with a fix (PX4's GPS simulator reports these constants).
pub const HDOP_FIX: f64 = 0.7;
/// VDOP with a fix.
pub const VDOP_FIX: f64 = 1.1;
/// Accuracies (m, m/s) and dilutions reported without a fix (PX4's GPS simulator).
pub const NO_FIX_ACCURACY: f64 = 100.0;

/// The GPS noise defaults: the stationary levels and correlation times of PX4's GPS simulator.
/// It runs, per 8 Hz sample, `n = 0.76 n + 0.016 w` on each horizontal position axis (1.5 times
/// that vertically) and `n = 0.54 n + 0.02 w` on velocity, `w` standard normal: stationary
/// sigma = 0.016 / sqrt(1 - 0.76^2) = 0.0246 m, correlation time -0.125 s / ln 0.76 = 0.456 s;
/// velocity 0.02 / sqrt(1 - 0.54^2) = 0.0238 m/s, -0.125 s / ln 0.54 = 0.203 s.
pub const GPS_NOISE_H_M: f64 = 0.025;
/// Vertical: 1.5 times the horizontal level (PX4).
pub const GPS_NOISE_V_M: f64 = 0.037;
/// Velocity, every axis (PX4 has 1.2 times this vertically; one level here).
pub const GPS_NOISE_VEL_MPS: f64 = 0.024;
/// Position noise correlation time (s).
pub const GPS_NOISE_TAU_POS_S: f64 = 0.46;
/// Velocity noise correlation time (s).
pub const GPS_NOISE_TAU_VEL_S: f64 = 0.2;

/// The true state at the end of a tick, in MAVLink frames (NED / FRD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Vehicle time (µs).
    pub time_us: u64,
    /// Position about home (m, NED).
    pub pos_ned_m: Vector3<f64>,
    /// Velocity (m/s, NED).
    pub vel_ned_mps: Vector3<f64>,
    /// Roll, pitch, yaw (rad, ZYX, FRD in NED).
    pub euler_ned_rad: Vector3<f64>,
    /// Body rates (rad/s, FRD).
    pub rates_frd_radps: Vector3<f64>,
    /// Home (the local frame's origin).
    pub home: Geodetic,
}

/// Noise levels, biases and rates (the `SIM_*` sensor parameters, see [`params`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// Seed of every sensor's random stream.
    pub seed: u64,
    /// Gravity the plant uses (m/s^2): the accelerometer at rest reads `-g` on body z.
    pub gravity_mps2: f64,
    /// Accelerometer white noise, 1 sigma per axis (m/s^2).
    pub accel_noise_mps2: f64,
    /// Accelerometer bias (m/s^2, FRD).
    pub accel_bias_frd_mps2: Vector3<f64>,
    /// Gyroscope white noise, 1 sigma per axis (rad/s).
    pub gyro_noise_radps: f64,
    /// Gyroscope bias (rad/s, FRD).
    pub gyro_bias_frd_radps: Vector3<f64>,
    /// Magnetometer white noise, 1 sigma per axis (gauss).
    pub mag_noise_gauss: f64,
    /// Magnetometer offset (gauss, FRD).
    pub mag_offset_frd_gauss: Vector3<f64>,
    /// Magnetometer sample rate (Hz).
    pub mag_rate_hz: f64,
    /// Barometer white noise, 1 sigma (Pa).
    pub baro_noise_pa: f64,
    /// Barometer pressure offset (Pa).
    pub baro_offset_pa: f64,
    /// Barometer temperature offset (degC).
    pub baro_temp_offset_degc: f64,
    /// Barometer sample rate (Hz).
    pub baro_rate_hz: f64,
    /// GPS sample rate (Hz).
    pub gps_rate_hz: f64,
    /// Age of the state a GPS sample reports (µs).
    pub gps_delay_us: u64,
    /// GPS horizontal position noise, stationary 1 sigma per axis (m).
    pub gps_noise_h_m: f64,
    /// GPS vertical position noise, stationary 1 sigma (m).
    pub gps_noise_v_m: f64,
    /// GPS velocity noise, stationary 1 sigma per axis (m/s).
    pub gps_noise_vel_mps: f64,
    /// Correlation time of the GPS position noise (s; 0: white).
    pub gps_noise_tau_pos_s: f64,
    /// Correlation time of the GPS velocity noise (s; 0: white).
    pub gps_noise_tau_vel_s: f64,
    /// Satellites the receiver reports.
    pub gps_satellites: u8,
}

impl Default for SensorConfig {
    /// PX4 SIH-like levels (see the module docs); the same as the parameter defaults.
    fn default() -> Self {
        SensorConfig {
            seed: 1,
            gravity_mps2: 9.81,
            accel_noise_mps2: 0.1,
            accel_bias_frd_mps2: Vector3::zeros(),
            gyro_noise_radps: 0.01,
            gyro_bias_frd_radps: Vector3::zeros(),
            mag_noise_gauss: 0.02,
            mag_offset_frd_gauss: Vector3::zeros(),
            mag_rate_hz: 50.0,
            baro_noise_pa: 1.0,
            baro_offset_pa: 0.0,
            baro_temp_offset_degc: 0.0,
            baro_rate_hz: 20.0,
            gps_rate_hz: 8.0,
            gps_delay_us: 0,
            gps_noise_h_m: GPS_NOISE_H_M,
            gps_noise_v_m: GPS_NOISE_V_M,
            gps_noise_vel_mps: GPS_NOISE_VEL_MPS,
            gps_noise_tau_pos_s: GPS_NOISE_TAU_POS_S,
            gps_noise_tau_vel_s: GPS_NOISE_TAU_VEL_S,
            gps_satellites: 10,
        }
    }
}

impl SensorConfig {
    /// The same configuration with every noise, bias and offset zero: the samples are the truth.
    pub fn noiseless(self) -> Self {
        SensorConfig {
            accel_noise_mps2: 0.0,
            accel_bias_frd_mps2: Vector3::zeros(),
            gyro_noise_radps: 0.0,
            gyro_bias_frd_radps: Vector3::zeros(),
            mag_noise_gauss: 0.0,
            mag_offset_frd_gauss: Vector3::zeros(),
            baro_noise_pa: 0.0,
            baro_offset_pa: 0.0,
            baro_temp_offset_degc: 0.0,
            gps_noise_h_m: 0.0,
            gps_noise_v_m: 0.0,
            gps_noise_vel_mps: 0.0,
            ..self
        }
    }
}

/// Sample period (µs) of a rate; a non-positive or non-finite rate samples every tick.
fn period_us(rate_hz: f64) -> u64 {
    if rate_hz.is_finite() && rate_hz > 0.0 {
        (1e6 / rate_hz).round().max(1.0) as u64
    } else {
        1
    }
}

/// Accelerometer and gyroscope sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuSample {
    /// Sample time (µs).
    pub time_us: u64,
    /// Specific force (m/s^2, FRD): about (0, 0, -g) at rest.
    pub accel_frd_mps2: Vector3<f64>,
    /// Angular rate (rad/s, FRD).
    pub gyro_frd_radps: Vector3<f64>,
    /// Sensor temperature (degC): the ISA air temperature at the vehicle's altitude.
    pub temperature_degc: f64,
}

/// Magnetometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MagSample {
    /// Sample time (µs).
    pub time_us: u64,
    /// Magnetic field (gauss, FRD).
    pub field_frd_gauss: Vector3<f64>,
}

/// Barometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaroSample {
    /// Sample time (µs).
    pub time_us: u64,
    /// Static pressure (Pa).
    pub pressure_pa: f64,
    /// Temperature (degC).
    pub temperature_degc: f64,
    /// Pressure altitude of the measured pressure (m, standard atmosphere, 1013.25 hPa).
    pub pressure_alt_m: f64,
}

/// GPS fix type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GpsFix {
    /// Fewer than [`MIN_SATELLITES_FOR_FIX`] satellites (PX4's simulator reports fix type 0).
    #[default]
    NoFix,
    /// 3D fix.
    Fix3d,
}

/// GPS receiver sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsSample {
    /// Time the sample came out of the receiver (µs).
    pub time_us: u64,
    /// Time of the state it reports (µs): `time_us` minus the delay.
    pub measured_at_us: u64,
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Altitude above mean sea level (m; also given as the ellipsoid altitude).
    pub alt_amsl_m: f64,
    /// Velocity (m/s, NED).
    pub vel_ned_mps: Vector3<f64>,
    /// Fix type.
    pub fix: GpsFix,
    /// Satellites used.
    pub satellites: u8,
    /// Horizontal position accuracy (m).
    pub eph_m: f64,
    /// Vertical position accuracy (m).
    pub epv_m: f64,
    /// Horizontal dilution of precision.
    pub hdop: f64,
    /// Vertical dilution of precision.
    pub vdop: f64,
    /// Speed accuracy (m/s).
    pub speed_accuracy_mps: f64,
}

/// Every sensor's latest sample, and the true acceleration they were made from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorOutputs {
    /// Accelerometer and gyroscope.
    pub imu: ImuSample,
    /// Magnetometer.
    pub mag: MagSample,
    /// Barometer.
    pub baro: BaroSample,
    /// GPS.
    pub gps: GpsSample,
    /// True kinematic acceleration over the last tick (m/s^2, NED; ground truth).
    pub accel_ned_mps2: Vector3<f64>,
    /// The injected failures in force ([`failure`]); their health bits are
    /// [`SensorFailures::healthy`].
    pub failures: SensorFailures,
}

#[derive(Debug, Clone, Copy, Default)]
struct Past {
    time_us: u64,
    pos_ned_m: Vector3<f64>,
    vel_ned_mps: Vector3<f64>,
}

/// One random stream per sensor, and one for GARBAGE failures (so a failure leaves the
/// sensors' own noise unchanged).
#[derive(Debug)]
struct Streams {
    imu: StdRng,
    mag: StdRng,
    baro: StdRng,
    gps: StdRng,
    garbage: StdRng,
}

impl Streams {
    fn new(seed: u64) -> Self {
        let stream =
            |i: u64| StdRng::seed_from_u64(seed ^ 0xA076_1D64_78BD_642Fu64.wrapping_mul(i + 1));
        Streams {
            imu: stream(0),
            mag: stream(1),
            baro: stream(2),
            gps: stream(3),
            garbage: stream(4),
        }
    }
}

/// White noise: `sigma` times a standard normal per component.
fn noise3(rng: &mut StdRng, sigma: f64) -> Vector3<f64> {
    let mut n = || -> f64 { StandardNormal.sample(rng) };
    Vector3::new(n(), n(), n()) * sigma
}

fn noise1(rng: &mut StdRng, sigma: f64) -> f64 {
    let n: f64 = StandardNormal.sample(rng);
    n * sigma
}

/// The next due time after a sample at `now_us` that was due at `due_us`: keeps the average rate
/// exact, and skips ahead instead of bursting after a gap.
fn next_due(due_us: u64, period_us: u64, now_us: u64) -> u64 {
    let next = due_us + period_us;
    if next <= now_us {
        now_us + period_us
    } else {
        next
    }
}

/// The sensor model. See the module docs.
#[derive(Debug)]
pub struct Sensors {
    config: SensorConfig,
    rng: Streams,
    out: SensorOutputs,
    /// The last state fed (none before the first feed).
    last: Option<(u64, Vector3<f64>)>,
    next_mag_us: u64,
    next_baro_us: u64,
    next_gps_us: u64,
    /// The field at home (gauss, NED) and the home it was computed for.
    field_home: Option<(Geodetic, Vector3<f64>)>,
    history: Box<[Past]>,
    /// Index of the newest entry of `history`, and how many are filled.
    history_head: usize,
    history_len: usize,
    /// Samples due so far per sensor (`FAILURE_UNIT` order; SLOW keeps every 10th).
    due_count: [u64; 5],
    /// The readings at the moment each STUCK failure started.
    stuck: SensorOutputs,
    /// The GPS noise processes (position m, velocity m/s, NED) and the time of their last
    /// step; none before the first GPS sample.
    gps_noise: Option<GpsNoise>,
}

/// The state of the GPS's Gauss-Markov noise.
#[derive(Debug, Clone, Copy)]
struct GpsNoise {
    time_us: u64,
    pos_ned_m: Vector3<f64>,
    vel_ned_mps: Vector3<f64>,
}

/// One step of a first-order Gauss-Markov process with stationary standard deviation `sigma`
/// and correlation time `tau_s`, `dt_s` after its last value `n`; `None` (no last value) or a
/// non-positive `tau_s` draws from the stationary distribution (white noise).
fn gauss_markov(rng: &mut StdRng, n: Option<f64>, sigma: f64, tau_s: f64, dt_s: f64) -> f64 {
    let phi = match n {
        Some(_) if tau_s > 0.0 && dt_s.is_finite() && dt_s >= 0.0 => (-dt_s / tau_s).exp(),
        _ => 0.0,
    };
    phi * n.unwrap_or(0.0) + noise1(rng, sigma * (1.0 - phi * phi).sqrt())
}

/// Uniform random in `[-scale, scale]` per component.
fn garbage3(rng: &mut StdRng, scale: f64) -> Vector3<f64> {
    use rand::RngExt;
    Vector3::new(
        rng.random_range(-scale..=scale),
        rng.random_range(-scale..=scale),
        rng.random_range(-scale..=scale),
    )
}

impl Sensors {
    /// A model with `config`; every sensor samples on the first feed.
    pub fn new(config: SensorConfig) -> Self {
        Sensors {
            config,
            rng: Streams::new(config.seed),
            out: SensorOutputs::default(),
            last: None,
            next_mag_us: 0,
            next_baro_us: 0,
            next_gps_us: 0,
            field_home: None,
            history: vec![Past::default(); GPS_HISTORY_LEN].into_boxed_slice(),
            history_head: 0,
            history_len: 0,
            due_count: [0; 5],
            stuck: SensorOutputs::default(),
            gps_noise: None,
        }
    }

    /// Inject `failure` into `unit` from `now_us` (OK clears it); see [`failure`]. True when
    /// it changed. STUCK freezes the readings of now; GPS OFF reports no fix at once.
    pub fn set_failure(&mut self, unit: SensorUnit, failure: FailureType, now_us: u64) -> bool {
        if !self.out.failures.set(unit, failure, now_us) {
            return false;
        }
        if failure == FailureType::Stuck {
            match unit {
                SensorUnit::Gyro => {
                    self.stuck.imu.gyro_frd_radps = self.out.imu.gyro_frd_radps;
                }
                SensorUnit::Accel => {
                    self.stuck.imu.accel_frd_mps2 = self.out.imu.accel_frd_mps2;
                }
                SensorUnit::Mag => self.stuck.mag = self.out.mag,
                SensorUnit::Baro => self.stuck.baro = self.out.baro,
                SensorUnit::Gps => self.stuck.gps = self.out.gps,
            }
        }
        if unit == SensorUnit::Gps && failure == FailureType::Off {
            self.out.gps.fix = GpsFix::NoFix;
            self.out.gps.satellites = 0;
            self.out.gps.eph_m = NO_FIX_ACCURACY;
            self.out.gps.epv_m = NO_FIX_ACCURACY;
            self.out.gps.hdop = NO_FIX_ACCURACY;
            self.out.gps.vdop = NO_FIX_ACCURACY;
            self.out.gps.speed_accuracy_mps = NO_FIX_ACCURACY;
        }
        true
    }

    /// The failures in force.
    pub fn failures(&self) -> &SensorFailures {
        &self.out.failures
    }

    /// Count a due sample of `unit` and say whether its failure lets it through.
    fn deliver(&mut self, unit: SensorUnit, now_us: u64) -> bool {
        let i = unit as usize;
        let count = self.due_count[i];
        self.due_count[i] += 1;
        self.out.failures.delivers(unit, count, now_us)
    }

    /// The configuration in force.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// Change the configuration from the next feed on. A new seed restarts every random stream;
    /// a new rate takes effect from each sensor's last sample.
    pub fn configure(&mut self, config: SensorConfig) {
        if config.seed != self.config.seed {
            self.rng = Streams::new(config.seed);
        }
        let rescheduled = |next: u64, last_sample: u64, old: f64, new: f64| {
            if period_us(old) == period_us(new) || next == 0 {
                next
            } else {
                last_sample + period_us(new)
            }
        };
        self.next_mag_us = rescheduled(
            self.next_mag_us,
            self.out.mag.time_us,
            self.config.mag_rate_hz,
            config.mag_rate_hz,
        );
        self.next_baro_us = rescheduled(
            self.next_baro_us,
            self.out.baro.time_us,
            self.config.baro_rate_hz,
            config.baro_rate_hz,
        );
        self.next_gps_us = rescheduled(
            self.next_gps_us,
            self.out.gps.time_us,
            self.config.gps_rate_hz,
            config.gps_rate_hz,
        );
        self.config = config;
    }

    /// The latest samples.
    pub fn outputs(&self) -> &SensorOutputs {
        &self.out
    }

    /// Sample the sensors that are due at `truth.time_us`. A feed at a time not after the last
    /// one changes nothing (the vehicle refreshes its status between ticks too).
    pub fn feed(&mut self, truth: &Truth) {
        let t = truth.time_us;
        let accel_ned = match self.last {
            Some((t0, _)) if t <= t0 => return,
            Some((t0, v0)) => (truth.vel_ned_mps - v0) / ((t - t0) as f64 * 1e-6),
            None => Vector3::zeros(),
        };
        self.last = Some((t, truth.vel_ned_mps));
        self.remember(truth);
        let cfg = self.config;
        let to_ned = frames::rotation_frd_to_ned(truth.euler_ned_rad);
        let alt_amsl_m = truth.home.alt_amsl_m - truth.pos_ned_m.z;
        let air_temp_degc = atmosphere::temperature_k(alt_amsl_m) - atmosphere::ZERO_CELSIUS_K;

        // Accelerometer: specific force = acceleration minus gravity (NED down is +z), in body.
        let specific_force_ned = accel_ned - Vector3::new(0.0, 0.0, cfg.gravity_mps2);
        let specific_force_frd = to_ned.inverse() * specific_force_ned;
        self.out.accel_ned_mps2 = accel_ned;
        let accel = specific_force_frd
            + cfg.accel_bias_frd_mps2
            + noise3(&mut self.rng.imu, cfg.accel_noise_mps2);
        let gyro = truth.rates_frd_radps
            + cfg.gyro_bias_frd_radps
            + noise3(&mut self.rng.imu, cfg.gyro_noise_radps);
        let f = self.out.failures;
        if !f.any() {
            self.out.imu = ImuSample {
                time_us: t,
                accel_frd_mps2: accel,
                gyro_frd_radps: gyro,
                temperature_degc: air_temp_degc,
            };
        } else {
            let deliver_accel = self.deliver(SensorUnit::Accel, t);
            let deliver_gyro = self.deliver(SensorUnit::Gyro, t);
            if deliver_accel {
                self.out.imu.accel_frd_mps2 = match f.get(SensorUnit::Accel) {
                    FailureType::Stuck => self.stuck.imu.accel_frd_mps2,
                    FailureType::Garbage => {
                        garbage3(&mut self.rng.garbage, failure::GARBAGE_ACCEL_MPS2)
                    }
                    FailureType::Wrong => accel + Vector3::repeat(failure::WRONG_ACCEL_BIAS_MPS2),
                    _ => accel,
                };
            }
            if deliver_gyro {
                self.out.imu.gyro_frd_radps = match f.get(SensorUnit::Gyro) {
                    FailureType::Stuck => self.stuck.imu.gyro_frd_radps,
                    FailureType::Garbage => {
                        garbage3(&mut self.rng.garbage, failure::GARBAGE_GYRO_RADPS)
                    }
                    FailureType::Wrong => gyro + Vector3::repeat(failure::WRONG_GYRO_BIAS_RADPS),
                    _ => gyro,
                };
            }
            if deliver_accel || deliver_gyro {
                self.out.imu.time_us = t;
                self.out.imu.temperature_degc = air_temp_degc;
            }
        }

        if t >= self.next_mag_us {
            let field_ned = self.field_at(&truth.home);
            let field = to_ned.inverse() * field_ned
                + cfg.mag_offset_frd_gauss
                + noise3(&mut self.rng.mag, cfg.mag_noise_gauss);
            if self.deliver(SensorUnit::Mag, t) {
                let field_frd_gauss = match self.out.failures.get(SensorUnit::Mag) {
                    FailureType::Stuck => self.stuck.mag.field_frd_gauss,
                    FailureType::Garbage => {
                        garbage3(&mut self.rng.garbage, failure::GARBAGE_MAG_GAUSS)
                    }
                    // 90 degrees about body z: x' = -y, y' = x.
                    FailureType::Wrong => Vector3::new(-field.y, field.x, field.z),
                    _ => field,
                };
                self.out.mag = MagSample {
                    time_us: t,
                    field_frd_gauss,
                };
            }
            self.next_mag_us = next_due(self.next_mag_us, period_us(cfg.mag_rate_hz), t);
        }

        if t >= self.next_baro_us {
            let kind = self.out.failures.get(SensorUnit::Baro);
            let baro_alt_m = match kind {
                FailureType::Wrong => alt_amsl_m + failure::WRONG_BARO_ALT_M,
                FailureType::Delayed => {
                    truth.home.alt_amsl_m
                        - self
                            .state_at(t.saturating_sub(failure::DELAYED_US))
                            .pos_ned_m
                            .z
                }
                _ => alt_amsl_m,
            };
            let pressure_pa = atmosphere::pressure_pa(baro_alt_m)
                + cfg.baro_offset_pa
                + noise1(&mut self.rng.baro, cfg.baro_noise_pa);
            if self.deliver(SensorUnit::Baro, t) {
                self.out.baro = match kind {
                    FailureType::Stuck => BaroSample {
                        time_us: t,
                        ..self.stuck.baro
                    },
                    FailureType::Garbage => {
                        use rand::RngExt;
                        let (lo, hi) = failure::GARBAGE_BARO_PA;
                        let p = self.rng.garbage.random_range(lo..=hi);
                        BaroSample {
                            time_us: t,
                            pressure_pa: p,
                            temperature_degc: self.rng.garbage.random_range(-40.0..=85.0),
                            pressure_alt_m: atmosphere::pressure_altitude_m(p),
                        }
                    }
                    _ => BaroSample {
                        time_us: t,
                        pressure_pa,
                        temperature_degc: air_temp_degc + cfg.baro_temp_offset_degc,
                        pressure_alt_m: atmosphere::pressure_altitude_m(pressure_pa),
                    },
                };
            }
            self.next_baro_us = next_due(self.next_baro_us, period_us(cfg.baro_rate_hz), t);
        }

        if t >= self.next_gps_us {
            let sample = self.gps_sample(t, &truth.home);
            if self.deliver(SensorUnit::Gps, t) {
                self.out.gps = match self.out.failures.get(SensorUnit::Gps) {
                    FailureType::Stuck => self.stuck.gps,
                    FailureType::Wrong => GpsSample {
                        lat_deg: sample.lat_deg + failure::WRONG_GPS_DEG,
                        lon_deg: sample.lon_deg + failure::WRONG_GPS_DEG,
                        alt_amsl_m: sample.alt_amsl_m + failure::WRONG_GPS_ALT_M,
                        vel_ned_mps: sample.vel_ned_mps
                            + Vector3::from(failure::WRONG_GPS_VEL_NED_MPS),
                        ..sample
                    },
                    _ => sample,
                };
            }
            self.next_gps_us = next_due(self.next_gps_us, period_us(cfg.gps_rate_hz), t);
        }
    }

    fn field_at(&mut self, home: &Geodetic) -> Vector3<f64> {
        match self.field_home {
            Some((h, f)) if h == *home => f,
            _ => {
                let f = geomag::field_ned_gauss(home.lat_deg, home.lon_deg, home.alt_amsl_m);
                self.field_home = Some((*home, f));
                f
            }
        }
    }

    fn remember(&mut self, truth: &Truth) {
        self.history_head = (self.history_head + 1) % GPS_HISTORY_LEN;
        self.history[self.history_head] = Past {
            time_us: truth.time_us,
            pos_ned_m: truth.pos_ned_m,
            vel_ned_mps: truth.vel_ned_mps,
        };
        self.history_len = (self.history_len + 1).min(GPS_HISTORY_LEN);
    }

    /// The newest remembered state at or before `time_us` (the oldest if all are later).
    fn state_at(&self, time_us: u64) -> Past {
        let mut found = self.history[self.history_head];
        for k in 0..self.history_len {
            let p = self.history[(self.history_head + GPS_HISTORY_LEN - k) % GPS_HISTORY_LEN];
            found = p;
            if p.time_us <= time_us {
                break;
            }
        }
        found
    }

    fn gps_sample(&mut self, now_us: u64, home: &Geodetic) -> GpsSample {
        let cfg = self.config;
        let delay_us = if self.out.failures.get(SensorUnit::Gps) == FailureType::Delayed {
            cfg.gps_delay_us + failure::DELAYED_US
        } else {
            cfg.gps_delay_us
        };
        let past = self.state_at(now_us.saturating_sub(delay_us));
        let rng = &mut self.rng.gps;
        let last = self.gps_noise;
        let dt_s = last.map_or(0.0, |l| now_us.saturating_sub(l.time_us) as f64 * 1e-6);
        let mut step = |k: usize, sigma: f64, vel: bool| {
            let (n, tau) = if vel {
                (last.map(|l| l.vel_ned_mps[k]), cfg.gps_noise_tau_vel_s)
            } else {
                (last.map(|l| l.pos_ned_m[k]), cfg.gps_noise_tau_pos_s)
            };
            gauss_markov(rng, n, sigma, tau, dt_s)
        };
        let (h, v, s) = (cfg.gps_noise_h_m, cfg.gps_noise_v_m, cfg.gps_noise_vel_mps);
        // Drawn in this order (position n, e, d, then velocity) so a seed gives one sequence.
        let pos_noise = Vector3::new(step(0, h, false), step(1, h, false), step(2, v, false));
        let vel_noise = Vector3::new(step(0, s, true), step(1, s, true), step(2, s, true));
        self.gps_noise = Some(GpsNoise {
            time_us: now_us,
            pos_ned_m: pos_noise,
            vel_ned_mps: vel_noise,
        });
        let g = frames::ned_to_geodetic(home, past.pos_ned_m + pos_noise);
        let fix = cfg.gps_satellites >= MIN_SATELLITES_FOR_FIX;
        let (eph, epv, hdop, vdop, speed_acc) = if fix {
            (
                std::f64::consts::SQRT_2 * cfg.gps_noise_h_m,
                cfg.gps_noise_v_m,
                HDOP_FIX,
                VDOP_FIX,
                cfg.gps_noise_vel_mps,
            )
        } else {
            (
                NO_FIX_ACCURACY,
                NO_FIX_ACCURACY,
                NO_FIX_ACCURACY,
                NO_FIX_ACCURACY,
                NO_FIX_ACCURACY,
            )
        };
        GpsSample {
            time_us: now_us,
            measured_at_us: past.time_us,
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_amsl_m: g.alt_amsl_m,
            vel_ned_mps: past.vel_ned_mps + vel_noise,
            fix: if fix { GpsFix::Fix3d } else { GpsFix::NoFix },
            satellites: cfg.gps_satellites,
            eph_m: eph,
            epv_m: epv,
            hdop,
            vdop,
            speed_accuracy_mps: speed_acc,
        }
    }
}

#[cfg(test)]
mod tests;
