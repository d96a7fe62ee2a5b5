//! The `SIM_*` sensor parameters and the [`SensorConfig`] they make.
//!
//! Names follow PX4 where PX4 has the parameter (`SIM_MAG_OFFSET_X/Y/Z`, `SIM_BARO_OFF_P`,
//! `SIM_BARO_OFF_T`, `SIM_GPS_USED`); PX4's simulated sensors hard-code their noise levels and
//! rates, so those parameters are ours (`SIM_SENS_SEED`, `SIM_ACC_*`, `SIM_GYRO_*`,
//! `SIM_MAG_NOISE`, `SIM_MAG_RATE`, `SIM_BARO_NOISE`, `SIM_BARO_RATE`, `SIM_GPS_RATE`,
//! `SIM_GPS_DELAY`, `SIM_GPS_NOISE_H/V/S`), with PX4's hard-coded values as defaults. The table
//! itself (types, ranges, defaults) is the vehicle's parameter table.

use nalgebra::Vector3;

use super::SensorConfig;
use crate::autopilot::{Param, ParamTable};

/// Every parameter the sensor model reads.
pub const SENSOR_PARAMS: &[Param] = &[
    Param::SimSensSeed,
    Param::SimAccNoise,
    Param::SimAccBiasX,
    Param::SimAccBiasY,
    Param::SimAccBiasZ,
    Param::SimGyroNoise,
    Param::SimGyroBiasX,
    Param::SimGyroBiasY,
    Param::SimGyroBiasZ,
    Param::SimMagNoise,
    Param::SimMagOffsetX,
    Param::SimMagOffsetY,
    Param::SimMagOffsetZ,
    Param::SimMagRate,
    Param::SimBaroNoise,
    Param::SimBaroOffP,
    Param::SimBaroOffT,
    Param::SimBaroRate,
    Param::SimGpsUsed,
    Param::SimGpsRate,
    Param::SimGpsDelay,
    Param::SimGpsNoiseH,
    Param::SimGpsNoiseV,
    Param::SimGpsNoiseS,
    Param::SimGpsNoiseTp,
    Param::SimGpsNoiseTv,
];

/// True for a parameter of the sensor model.
pub fn is_sensor_param(p: Param) -> bool {
    SENSOR_PARAMS.contains(&p)
}

impl SensorConfig {
    /// The configuration the parameters in `t` describe, for a plant with `gravity_mps2`.
    pub fn from_params(t: &ParamTable, gravity_mps2: f64) -> Self {
        let v = |x: Param, y: Param, z: Param| Vector3::new(t.f(x), t.f(y), t.f(z));
        SensorConfig {
            // The INT32's bits as the seed (negative seeds are distinct seeds).
            seed: u64::from(t.i(Param::SimSensSeed) as u32),
            gravity_mps2,
            accel_noise_mps2: t.f(Param::SimAccNoise),
            accel_bias_frd_mps2: v(Param::SimAccBiasX, Param::SimAccBiasY, Param::SimAccBiasZ),
            gyro_noise_radps: t.f(Param::SimGyroNoise),
            gyro_bias_frd_radps: v(
                Param::SimGyroBiasX,
                Param::SimGyroBiasY,
                Param::SimGyroBiasZ,
            ),
            mag_noise_gauss: t.f(Param::SimMagNoise),
            mag_offset_frd_gauss: v(
                Param::SimMagOffsetX,
                Param::SimMagOffsetY,
                Param::SimMagOffsetZ,
            ),
            mag_rate_hz: t.f(Param::SimMagRate),
            baro_noise_pa: t.f(Param::SimBaroNoise),
            baro_offset_pa: t.f(Param::SimBaroOffP),
            baro_temp_offset_degc: t.f(Param::SimBaroOffT),
            baro_rate_hz: t.f(Param::SimBaroRate),
            gps_rate_hz: t.f(Param::SimGpsRate),
            gps_delay_us: (t.f(Param::SimGpsDelay).max(0.0) * 1000.0).round() as u64,
            gps_noise_h_m: t.f(Param::SimGpsNoiseH),
            gps_noise_v_m: t.f(Param::SimGpsNoiseV),
            gps_noise_vel_mps: t.f(Param::SimGpsNoiseS),
            gps_noise_tau_pos_s: t.f(Param::SimGpsNoiseTp),
            gps_noise_tau_vel_s: t.f(Param::SimGpsNoiseTv),
            gps_satellites: t.i(Param::SimGpsUsed).clamp(0, i32::from(u8::MAX)) as u8,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_parameter_defaults_are_the_model_defaults() {
        let t = ParamTable::new();
        let from_table = SensorConfig::from_params(&t, 9.81);
        // f32 storage: compare at f32 precision.
        let d = SensorConfig::default();
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1.0);
        assert_eq!(from_table.seed, d.seed);
        assert_eq!(from_table.gps_satellites, d.gps_satellites);
        assert_eq!(from_table.gps_delay_us, d.gps_delay_us);
        for (a, b) in [
            (from_table.accel_noise_mps2, d.accel_noise_mps2),
            (from_table.gyro_noise_radps, d.gyro_noise_radps),
            (from_table.mag_noise_gauss, d.mag_noise_gauss),
            (from_table.mag_rate_hz, d.mag_rate_hz),
            (from_table.baro_noise_pa, d.baro_noise_pa),
            (from_table.baro_rate_hz, d.baro_rate_hz),
            (from_table.gps_rate_hz, d.gps_rate_hz),
            (from_table.gps_noise_h_m, d.gps_noise_h_m),
            (from_table.gps_noise_v_m, d.gps_noise_v_m),
            (from_table.gps_noise_vel_mps, d.gps_noise_vel_mps),
            (from_table.gps_noise_tau_pos_s, d.gps_noise_tau_pos_s),
            (from_table.gps_noise_tau_vel_s, d.gps_noise_tau_vel_s),
        ] {
            assert!(close(a, b), "{a} vs {b}");
        }
        for p in SENSOR_PARAMS {
            assert!(p.def().name.starts_with("SIM_"), "{}", p.def().name);
        }
    }

    #[test]
    fn parameters_reach_the_config() {
        let mut t = ParamTable::new();
        for (p, v) in [
            (Param::SimSensSeed, -3.0),
            (Param::SimAccBiasY, 0.25),
            (Param::SimGyroBiasZ, -0.5),
            (Param::SimMagOffsetX, 0.125),
            (Param::SimBaroOffP, 120.0),
            (Param::SimGpsUsed, 3.0),
            (Param::SimGpsDelay, 110.0),
        ] {
            assert!(t.set(p, v).is_ok(), "{}", p.def().name);
        }
        let c = SensorConfig::from_params(&t, 9.8);
        assert_eq!(c.seed, u64::from(-3i32 as u32));
        assert_eq!(c.accel_bias_frd_mps2, Vector3::new(0.0, 0.25, 0.0));
        assert_eq!(c.gyro_bias_frd_radps, Vector3::new(0.0, 0.0, -0.5));
        assert_eq!(c.mag_offset_frd_gauss, Vector3::new(0.125, 0.0, 0.0));
        assert_eq!(c.baro_offset_pa, 120.0);
        assert_eq!(c.gps_satellites, 3);
        assert_eq!(c.gps_delay_us, 110_000);
        assert_eq!(c.gravity_mps2, 9.8);
    }
}
