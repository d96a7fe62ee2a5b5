//! The International Standard Atmosphere (ISA, ICAO Doc 7488 / US Standard Atmosphere 1976) up
//! to 20 km: temperature and static pressure from altitude, and the inverse (pressure altitude).
//!
//! The altitude is taken as geopotential (the difference from geometric altitude is 0.03 % at
//! 2 km, 19 m at 11 km), which is what a barometric altimeter assumes too. Outside
//! [`MIN_ALT_M`, `MAX_ALT_M`] the altitude is clamped.

/// Sea-level standard pressure (Pa).
pub const P0_PA: f64 = 101_325.0;
/// Sea-level standard temperature (K).
pub const T0_K: f64 = 288.15;
/// Troposphere lapse rate (K/m).
pub const LAPSE_KPM: f64 = 0.0065;
/// Tropopause altitude (m); isothermal above it.
pub const TROPOPAUSE_M: f64 = 11_000.0;
/// Standard gravity (m/s^2).
pub const G0_MPS2: f64 = 9.806_65;
/// Molar mass of dry air (kg/mol).
pub const AIR_MOLAR_MASS_KGPMOL: f64 = 0.028_964_4;
/// Universal gas constant as the US Standard Atmosphere 1976 defines it (J/(mol K)).
pub const GAS_CONSTANT_JPMOLK: f64 = 8.314_32;
/// Kelvin at 0 degC.
pub const ZERO_CELSIUS_K: f64 = 273.15;
/// Lowest altitude the model is evaluated at (m).
pub const MIN_ALT_M: f64 = -1_000.0;
/// Highest altitude the model is evaluated at (m): the top of the ISA's second layer.
pub const MAX_ALT_M: f64 = 20_000.0;

/// `g0 M / (R L)`: the troposphere's pressure exponent (5.2559).
fn troposphere_exponent() -> f64 {
    G0_MPS2 * AIR_MOLAR_MASS_KGPMOL / (GAS_CONSTANT_JPMOLK * LAPSE_KPM)
}

/// Temperature at the tropopause (K).
fn tropopause_temperature_k() -> f64 {
    T0_K - LAPSE_KPM * TROPOPAUSE_M
}

/// Pressure at the tropopause (Pa).
fn tropopause_pressure_pa() -> f64 {
    P0_PA * (tropopause_temperature_k() / T0_K).powf(troposphere_exponent())
}

/// `g0 M / (R T11)`: the isothermal layer's pressure scale (1/m).
fn stratosphere_scale_per_m() -> f64 {
    G0_MPS2 * AIR_MOLAR_MASS_KGPMOL / (GAS_CONSTANT_JPMOLK * tropopause_temperature_k())
}

/// Standard temperature (K) at `alt_m` above mean sea level.
pub fn temperature_k(alt_m: f64) -> f64 {
    let h = alt_m.clamp(MIN_ALT_M, MAX_ALT_M);
    if h <= TROPOPAUSE_M {
        T0_K - LAPSE_KPM * h
    } else {
        tropopause_temperature_k()
    }
}

/// Standard static pressure (Pa) at `alt_m` above mean sea level.
pub fn pressure_pa(alt_m: f64) -> f64 {
    let h = alt_m.clamp(MIN_ALT_M, MAX_ALT_M);
    if h <= TROPOPAUSE_M {
        P0_PA * (temperature_k(h) / T0_K).powf(troposphere_exponent())
    } else {
        tropopause_pressure_pa() * (-(h - TROPOPAUSE_M) * stratosphere_scale_per_m()).exp()
    }
}

/// Pressure altitude (m): the standard altitude at which the pressure is `pressure_pa` (a
/// barometric altimeter set to 1013.25 hPa). A non-positive pressure gives [`MAX_ALT_M`].
pub fn pressure_altitude_m(pressure_pa: f64) -> f64 {
    if pressure_pa.is_nan() || pressure_pa <= 0.0 {
        return MAX_ALT_M;
    }
    let h = if pressure_pa >= tropopause_pressure_pa() {
        T0_K / LAPSE_KPM * (1.0 - (pressure_pa / P0_PA).powf(1.0 / troposphere_exponent()))
    } else {
        TROPOPAUSE_M - (pressure_pa / tropopause_pressure_pa()).ln() / stratosphere_scale_per_m()
    };
    h.clamp(MIN_ALT_M, MAX_ALT_M)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// US Standard Atmosphere 1976, geopotential altitudes: (H m, T K, p Pa) as tabulated.
    /// Tolerance 0.01 % of p: the table's own rounding (5-6 significant figures).
    const TABLE: [(f64, f64, f64); 7] = [
        (0.0, 288.15, 101_325.0),
        (500.0, 284.9, 95_460.8),
        (1_000.0, 281.65, 89_874.6),
        (5_000.0, 255.65, 54_019.9),
        (11_000.0, 216.65, 22_632.1),
        (15_000.0, 216.65, 12_044.6),
        (20_000.0, 216.65, 5_474.89),
    ];

    #[test]
    fn isa_matches_the_standard_atmosphere_table() {
        for (h, t, p) in TABLE {
            assert!(
                (temperature_k(h) - t).abs() < 1e-9,
                "T({h}) = {}",
                temperature_k(h)
            );
            let rel = (pressure_pa(h) - p).abs() / p;
            assert!(rel < 1e-4, "p({h}) = {} vs {p}", pressure_pa(h));
        }
        // The troposphere exponent the standard quotes.
        assert!((troposphere_exponent() - 5.2559).abs() < 1e-4);
    }

    #[test]
    fn pressure_altitude_inverts_the_model_in_both_layers() {
        for h in [-500.0, 0.0, 488.0, 3_000.0, 10_999.0, 11_001.0, 18_000.0] {
            let back = pressure_altitude_m(pressure_pa(h));
            assert!((back - h).abs() < 1e-6, "{h} -> {back}");
        }
        // Near the ground 1 hPa is about 8.3 m (the altimeter rule of thumb).
        let dh = pressure_altitude_m(P0_PA - 100.0) - pressure_altitude_m(P0_PA);
        assert!((dh - 8.3).abs() < 0.1, "{dh}");
        assert_eq!(pressure_altitude_m(0.0), MAX_ALT_M);
        assert_eq!(pressure_altitude_m(f64::NAN), MAX_ALT_M);
    }
}
