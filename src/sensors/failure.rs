//! Sensor failures: what MAV_CMD_INJECT_FAILURE (and a scenario's `[[sensor_failure]]`
//! schedule) does to the gyroscope, accelerometer, magnetometer, barometer and GPS.
//!
//! Units and types are MAVLink's `FAILURE_UNIT` 0..4 and `FAILURE_TYPE` 0..7. What each type does
//! here, and where it is refused as UNSUPPORTED (with the reason returned by [`supported`]):
//!
//! | type | gyro / accel | mag | baro | GPS |
//! |---|---|---|---|---|
//! | OK | clears | clears | clears | clears |
//! | OFF | no new samples | no new samples | no new samples | no new samples; fix 0, 0 satellites |
//! | STUCK | the reading at injection repeated | same | same | same (PX4 repeats the last sample) |
//! | GARBAGE | uniform random over the full scale (+-2000 deg/s, +-16 g) | uniform +-4 gauss | uniform 300..1100 hPa | UNSUPPORTED |
//! | WRONG | bias: 0.1 rad/s, 1 m/s^2 on every axis | field rotated 90 deg about body z | pressure of 100 m higher | PX4's: lat/lon +1 deg, alt +100 m, vel N +5, E -8, D +2 m/s |
//! | SLOW | every 10th sample | every 10th | every 10th | every 10th |
//! | DELAYED | UNSUPPORTED | UNSUPPORTED | the state 500 ms ago | the state 500 ms more ago |
//! | INTERMITTENT | samples in alternating 0.5 s windows (on, off, ...) | same | same | same |
//!
//! PX4's own simulators implement OFF and STUCK for every sensor and WRONG for the GPS (section
//! "Sensor failures" of docs/nav.md); the other types are ours, with the magnitudes above. A
//! failing sensor's driver knows it is failing when it delivers nothing, delivers the same value
//! again and again, or delivers values no real air or motion can give: OFF, STUCK, GARBAGE and
//! INTERMITTENT clear the sensor's health bit ([`SensorFailures::healthy`]); WRONG, SLOW and
//! DELAYED look healthy, and only the estimator's innovation checks can notice them.

/// A sensor that can fail (MAVLink `FAILURE_UNIT` 0..4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorUnit {
    /// 0 SENSOR_GYRO.
    Gyro,
    /// 1 SENSOR_ACCEL.
    Accel,
    /// 2 SENSOR_MAG.
    Mag,
    /// 3 SENSOR_BARO.
    Baro,
    /// 4 SENSOR_GPS.
    Gps,
}

impl SensorUnit {
    /// Every unit, in `FAILURE_UNIT` order.
    pub const ALL: [SensorUnit; 5] = [
        SensorUnit::Gyro,
        SensorUnit::Accel,
        SensorUnit::Mag,
        SensorUnit::Baro,
        SensorUnit::Gps,
    ];

    /// From MAVLink's `FAILURE_UNIT`.
    pub fn from_number(unit: u16) -> Option<Self> {
        Self::ALL.get(usize::from(unit)).copied()
    }

    /// From a scenario file's name (`gyro`, `accel`, `mag`, `baro`, `gps`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|u| u.name() == name)
    }

    /// The scenario file's name.
    pub fn name(self) -> &'static str {
        match self {
            SensorUnit::Gyro => "gyro",
            SensorUnit::Accel => "accel",
            SensorUnit::Mag => "mag",
            SensorUnit::Baro => "baro",
            SensorUnit::Gps => "gps",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// What is wrong with a sensor (MAVLink `FAILURE_TYPE` 0..7).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum FailureType {
    /// 0: no failure.
    #[default]
    Ok,
    /// 1: no data.
    Off,
    /// 2: the same value repeated.
    Stuck,
    /// 3: random data.
    Garbage,
    /// 4: plausible but wrong data.
    Wrong,
    /// 5: a lower rate.
    Slow,
    /// 6: old data.
    Delayed,
    /// 7: data now and then.
    Intermittent,
}

impl FailureType {
    /// Every type, in `FAILURE_TYPE` order.
    pub const ALL: [FailureType; 8] = [
        FailureType::Ok,
        FailureType::Off,
        FailureType::Stuck,
        FailureType::Garbage,
        FailureType::Wrong,
        FailureType::Slow,
        FailureType::Delayed,
        FailureType::Intermittent,
    ];

    /// From MAVLink's `FAILURE_TYPE`.
    pub fn from_number(t: u16) -> Option<Self> {
        Self::ALL.get(usize::from(t)).copied()
    }

    /// From a scenario file's name (`ok`, `off`, `stuck`, `garbage`, `wrong`, `slow`,
    /// `delayed`, `intermittent`).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The scenario file's name.
    pub fn name(self) -> &'static str {
        match self {
            FailureType::Ok => "ok",
            FailureType::Off => "off",
            FailureType::Stuck => "stuck",
            FailureType::Garbage => "garbage",
            FailureType::Wrong => "wrong",
            FailureType::Slow => "slow",
            FailureType::Delayed => "delayed",
            FailureType::Intermittent => "intermittent",
        }
    }
}

/// One scheduled sensor failure of a scenario (`[[sensor_failure]]`): from `t_s` on, `sensor`
/// has `failure` (`ok` clears it).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFailureConfig {
    /// When (s, >= 0).
    pub t_s: f64,
    /// Which sensor: `gyro`, `accel`, `mag`, `baro`, `gps`.
    pub sensor: SensorUnit,
    /// What: `ok`, `off`, `stuck`, `garbage`, `wrong`, `slow`, `delayed`, `intermittent`.
    pub failure: FailureType,
}

/// Check a schedule: times finite and >= 0, every combination simulated. The message names the
/// entry (`sensor_failure[i]`).
pub fn validate_schedule(schedule: &[SensorFailureConfig]) -> Result<(), String> {
    for (i, e) in schedule.iter().enumerate() {
        if !(e.t_s.is_finite() && e.t_s >= 0.0) {
            return Err(format!(
                "sensor_failure[{i}].t_s must be a finite time >= 0 s, got {}",
                e.t_s
            ));
        }
        if let Err(reason) = supported(e.sensor, e.failure) {
            return Err(format!("sensor_failure[{i}]: {reason}"));
        }
    }
    Ok(())
}

/// Why `(unit, failure)` is not simulated, or `Ok` when it is (the table in the module docs).
pub fn supported(unit: SensorUnit, failure: FailureType) -> Result<(), &'static str> {
    use FailureType::*;
    use SensorUnit::*;
    match (unit, failure) {
        (Gps, Garbage) => Err(
            "Failure injection: GPS GARBAGE unsupported (a receiver's checksums drop garbage; use WRONG)",
        ),
        (Gyro | Accel, Delayed) => {
            Err("Failure injection: IMU DELAYED unsupported (the IMU is the estimator's clock)")
        }
        (Mag, Delayed) => {
            Err("Failure injection: MAG DELAYED unsupported (no attitude history is kept)")
        }
        _ => Result::Ok(()),
    }
}

/// SLOW keeps one sample in this many.
pub const SLOW_DIVISOR: u64 = 10;
/// INTERMITTENT alternates delivering and dropping windows this long (µs).
pub const INTERMITTENT_WINDOW_US: u64 = 500_000;
/// DELAYED reports the state this much older (µs) (GPS: on top of `SIM_GPS_DELAY`).
pub const DELAYED_US: u64 = 500_000;
/// WRONG: gyroscope bias (rad/s, every axis).
pub const WRONG_GYRO_BIAS_RADPS: f64 = 0.1;
/// WRONG: accelerometer bias (m/s^2, every axis).
pub const WRONG_ACCEL_BIAS_MPS2: f64 = 1.0;
/// WRONG: barometer altitude error (m): the pressure of this much higher.
pub const WRONG_BARO_ALT_M: f64 = 100.0;
/// WRONG: GPS latitude and longitude error (deg), PX4's.
pub const WRONG_GPS_DEG: f64 = 1.0;
/// WRONG: GPS altitude error (m), PX4's.
pub const WRONG_GPS_ALT_M: f64 = 100.0;
/// WRONG: GPS velocity error (m/s, NED), PX4's.
pub const WRONG_GPS_VEL_NED_MPS: [f64; 3] = [5.0, -8.0, 2.0];
/// GARBAGE: full scales (gyro rad/s = 2000 deg/s, accel m/s^2 = 16 g, mag gauss).
pub const GARBAGE_GYRO_RADPS: f64 = 34.906_585;
/// GARBAGE accelerometer full scale (m/s^2).
pub const GARBAGE_ACCEL_MPS2: f64 = 156.906_5;
/// GARBAGE magnetometer full scale (gauss).
pub const GARBAGE_MAG_GAUSS: f64 = 4.0;
/// GARBAGE barometer range (Pa).
pub const GARBAGE_BARO_PA: (f64, f64) = (30_000.0, 110_000.0);

/// Which failure each sensor has, and since when (µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorFailures {
    kinds: [FailureType; 5],
    since_us: [u64; 5],
}

impl SensorFailures {
    /// None failed.
    pub const NONE: SensorFailures = SensorFailures {
        kinds: [FailureType::Ok; 5],
        since_us: [0; 5],
    };

    /// `unit`'s failure.
    pub fn get(&self, unit: SensorUnit) -> FailureType {
        self.kinds[unit.index()]
    }

    /// When `unit`'s failure started (µs).
    pub fn since_us(&self, unit: SensorUnit) -> u64 {
        self.since_us[unit.index()]
    }

    /// Set `unit`'s failure from `now_us` (OK clears it). True when it changed.
    pub fn set(&mut self, unit: SensorUnit, failure: FailureType, now_us: u64) -> bool {
        let i = unit.index();
        if self.kinds[i] == failure {
            return false;
        }
        self.kinds[i] = failure;
        self.since_us[i] = now_us;
        true
    }

    /// True when some sensor has a failure.
    pub fn any(&self) -> bool {
        self.kinds.iter().any(|k| *k != FailureType::Ok)
    }

    /// The sensor's own health: false while it delivers nothing, the same value, random values
    /// or drops out (OFF, STUCK, GARBAGE, INTERMITTENT).
    pub fn healthy(&self, unit: SensorUnit) -> bool {
        !matches!(
            self.get(unit),
            FailureType::Off
                | FailureType::Stuck
                | FailureType::Garbage
                | FailureType::Intermittent
        )
    }

    /// Whether a sample that is due (the `count`-th of this sensor since start) at `now_us` is
    /// delivered: OFF delivers none, SLOW one in [`SLOW_DIVISOR`], INTERMITTENT only in the
    /// even windows since the injection.
    pub fn delivers(&self, unit: SensorUnit, count: u64, now_us: u64) -> bool {
        match self.get(unit) {
            FailureType::Off => false,
            FailureType::Slow => count.is_multiple_of(SLOW_DIVISOR),
            FailureType::Intermittent => {
                let elapsed = now_us.saturating_sub(self.since_us(unit));
                (elapsed / INTERMITTENT_WINDOW_US).is_multiple_of(2)
            }
            _ => true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_and_types_follow_the_protocol_numbers() {
        assert_eq!(SensorUnit::from_number(0), Some(SensorUnit::Gyro));
        assert_eq!(SensorUnit::from_number(4), Some(SensorUnit::Gps));
        assert_eq!(SensorUnit::from_number(5), None);
        assert_eq!(FailureType::from_number(1), Some(FailureType::Off));
        assert_eq!(FailureType::from_number(7), Some(FailureType::Intermittent));
        assert_eq!(FailureType::from_number(8), None);
        for u in SensorUnit::ALL {
            assert_eq!(SensorUnit::from_name(u.name()), Some(u));
        }
        for t in FailureType::ALL {
            assert_eq!(FailureType::from_name(t.name()), Some(t));
        }
        assert_eq!(FailureType::from_name("Off"), None);
    }

    #[test]
    fn unsupported_combinations_give_a_reason() {
        assert!(supported(SensorUnit::Gps, FailureType::Garbage).is_err());
        assert!(supported(SensorUnit::Gyro, FailureType::Delayed).is_err());
        assert!(supported(SensorUnit::Mag, FailureType::Delayed).is_err());
        assert!(supported(SensorUnit::Baro, FailureType::Delayed).is_ok());
        assert!(supported(SensorUnit::Gps, FailureType::Delayed).is_ok());
        for u in SensorUnit::ALL {
            for t in [FailureType::Ok, FailureType::Off, FailureType::Stuck] {
                assert!(supported(u, t).is_ok(), "{u:?} {t:?}");
            }
        }
    }

    #[test]
    fn delivery_follows_the_type() {
        let mut f = SensorFailures::NONE;
        assert!(f.delivers(SensorUnit::Baro, 3, 10));
        assert!(f.set(SensorUnit::Baro, FailureType::Off, 1_000_000));
        assert!(!f.set(SensorUnit::Baro, FailureType::Off, 2_000_000));
        assert_eq!(f.since_us(SensorUnit::Baro), 1_000_000);
        assert!(!f.delivers(SensorUnit::Baro, 0, 1_000_000));
        assert!(!f.healthy(SensorUnit::Baro));
        assert!(f.healthy(SensorUnit::Gps));
        f.set(SensorUnit::Baro, FailureType::Slow, 0);
        assert!(f.healthy(SensorUnit::Baro));
        let delivered = (0..100)
            .filter(|&k| f.delivers(SensorUnit::Baro, k, 0))
            .count();
        assert_eq!(delivered, 10);
        f.set(SensorUnit::Gps, FailureType::Intermittent, 1_000_000);
        assert!(f.delivers(SensorUnit::Gps, 0, 1_200_000));
        assert!(!f.delivers(SensorUnit::Gps, 0, 1_700_000));
        assert!(f.delivers(SensorUnit::Gps, 0, 2_100_000));
        assert!(f.any());
        f.set(SensorUnit::Gps, FailureType::Ok, 3_000_000);
        f.set(SensorUnit::Baro, FailureType::Ok, 3_000_000);
        assert!(!f.any());
    }
}
