//! The Earth's main magnetic field at a place: the International Geomagnetic Reference Field
//! (IGRF-13, epoch 2020.0) truncated to degree and order 3, evaluated on a spherical Earth.
//!
//! No grid or lookup table: 15 Gauss coefficients (g, h in nT) and closed-form Schmidt
//! semi-normalised associated Legendre functions. Geodetic latitude is used as geocentric
//! (a 0.2 deg difference at mid latitudes) and the altitude is added to the reference radius.
//!
//! Accuracy claimed, against World Magnetic Model values at ten cities on five continents
//! (rounded): declination within 6 deg, inclination within 7 deg, intensity within 12 % outside the
//! South Atlantic Anomaly (Cape Town reads 17 % high). At PX4's SITL home, Zurich: declination
//! +3.6 deg, inclination 57.8 deg, 50.0 uT, against about +3.4 deg, 63.5 deg, 48.2 uT. Secular
//! change since 2020 (about 0.1 deg a year) is not modelled. That is a plausible field of the right
//! size and direction for a simulated compass, not a navigation-grade reference.

use nalgebra::Vector3;

/// Reference radius of the model (m).
pub const REFERENCE_RADIUS_M: f64 = 6_371_200.0;
/// Nanotesla per gauss.
pub const NT_PER_GAUSS: f64 = 1e5;

/// IGRF-13 main-field Gauss coefficients for 2020.0 (nT), `[n][m]`, n = 1..3.
const G_NT: [[f64; 4]; 3] = [
    [-29_404.8, -1_450.9, 0.0, 0.0],
    [-2_499.6, 2_982.0, 1_677.0, 0.0],
    [1_363.2, -2_381.2, 1_236.2, 525.7],
];
/// IGRF-13 `h` coefficients for 2020.0 (nT); `h[n][0]` is zero by definition.
const H_NT: [[f64; 4]; 3] = [
    [0.0, 4_652.5, 0.0, 0.0],
    [0.0, -2_991.6, -734.6, 0.0],
    [0.0, -82.1, 241.9, -543.4],
];

/// Latitudes closer to a pole than this are clamped (the east component divides by
/// `sin(colatitude)`).
const MAX_ABS_LAT_DEG: f64 = 89.99;

/// Schmidt semi-normalised `P_n^m(cos theta)` and `dP_n^m / d theta` for n = 1..3, `[n-1][m]`.
fn legendre(theta_rad: f64) -> ([[f64; 4]; 3], [[f64; 4]; 3]) {
    let (s, c) = theta_rad.sin_cos();
    let (r3, r6, r10, r15) = (3f64.sqrt(), 6f64.sqrt(), 10f64.sqrt(), 15f64.sqrt());
    let p = [
        [c, s, 0.0, 0.0],
        [1.5 * c * c - 0.5, r3 * c * s, 0.5 * r3 * s * s, 0.0],
        [
            0.5 * c * (5.0 * c * c - 3.0),
            0.25 * r6 * s * (5.0 * c * c - 1.0),
            0.5 * r15 * c * s * s,
            0.25 * r10 * s * s * s,
        ],
    ];
    let dp = [
        [-s, c, 0.0, 0.0],
        [-3.0 * c * s, r3 * (c * c - s * s), r3 * s * c, 0.0],
        [
            -s * (7.5 * c * c - 1.5),
            0.25 * r6 * c * (5.0 * c * c - 1.0 - 10.0 * s * s),
            0.5 * r15 * s * (2.0 * c * c - s * s),
            0.75 * r10 * s * s * c,
        ],
    ];
    (p, dp)
}

/// The main field (gauss, NED: north, east, down) at a geodetic position.
pub fn field_ned_gauss(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
    let lat = lat_deg.clamp(-MAX_ABS_LAT_DEG, MAX_ABS_LAT_DEG);
    let theta = (90.0 - lat).to_radians();
    let phi = lon_deg.to_radians();
    let ratio = REFERENCE_RADIUS_M / (REFERENCE_RADIUS_M + alt_m.max(-10_000.0));
    let (p, dp) = legendre(theta);
    let (mut north, mut east, mut down) = (0.0, 0.0, 0.0);
    for n in 1..=3usize {
        // (a/r)^(n+2): the potential goes as (a/r)^(n+1), its gradient one power more.
        let k = ratio.powi(n as i32 + 2);
        for m in 0..=n {
            let (g, h) = (G_NT[n - 1][m], H_NT[n - 1][m]);
            let (sm, cm) = (m as f64 * phi).sin_cos();
            let cos_term = g * cm + h * sm;
            // B = -grad V, V = a sum (a/r)^(n+1) (g cos m phi + h sin m phi) P_n^m(cos theta).
            north += k * cos_term * dp[n - 1][m];
            east += k * m as f64 * (g * sm - h * cm) * p[n - 1][m];
            down -= k * (n as f64 + 1.0) * cos_term * p[n - 1][m];
        }
    }
    east /= theta.sin();
    Vector3::new(north, east, down) / NT_PER_GAUSS
}

/// Declination (deg, east positive), inclination (deg, down positive) and intensity (gauss) of a
/// NED field.
pub fn elements(field_ned: &Vector3<f64>) -> (f64, f64, f64) {
    let horizontal = field_ned.xy().norm();
    (
        field_ned.y.atan2(field_ned.x).to_degrees(),
        field_ned.z.atan2(horizontal).to_degrees(),
        field_ned.norm(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The scalar potential V / a (nT), to check the analytic gradient against.
    fn potential(r_over_a: f64, theta: f64, phi: f64) -> f64 {
        let (p, _) = legendre(theta);
        let mut v = 0.0;
        for n in 1..=3usize {
            for m in 0..=n {
                let (sm, cm) = (m as f64 * phi).sin_cos();
                v += r_over_a.powi(-(n as i32 + 1))
                    * (G_NT[n - 1][m] * cm + H_NT[n - 1][m] * sm)
                    * p[n - 1][m];
            }
        }
        v
    }

    #[test]
    fn the_field_is_minus_the_gradient_of_the_potential() {
        let h = 1e-6;
        for (lat, lon) in [(47.4, 8.5), (-33.9, 151.2), (1.3, 103.8), (64.1, -21.9)] {
            let theta = (90.0f64 - lat).to_radians();
            let phi = f64::to_radians(lon);
            // B_r = -dV/dr, B_theta = -(1/r) dV/dtheta, B_phi = -(1/(r sin theta)) dV/dphi, r = a.
            let b_r =
                -(potential(1.0 + h, theta, phi) - potential(1.0 - h, theta, phi)) / (2.0 * h);
            let b_t =
                -(potential(1.0, theta + h, phi) - potential(1.0, theta - h, phi)) / (2.0 * h);
            let b_p = -(potential(1.0, theta, phi + h) - potential(1.0, theta, phi - h))
                / (2.0 * h * theta.sin());
            let numeric = Vector3::new(-b_t, b_p, -b_r) / NT_PER_GAUSS;
            let analytic = field_ned_gauss(lat, lon, 0.0);
            assert!(
                (numeric - analytic).norm() < 1e-6,
                "{lat},{lon}: {numeric:?} vs {analytic:?}"
            );
        }
    }

    /// Golden: Zurich (PX4's SITL home). Reference about D +3.4 deg, I 63.5 deg, F 48.2 uT
    /// (World Magnetic Model, 2025); tolerances are the accuracy the module claims.
    #[test]
    fn zurich_is_within_the_claimed_accuracy() {
        let b = field_ned_gauss(47.397742, 8.545594, 488.0);
        let (d, i, f) = elements(&b);
        assert!((d - 3.4).abs() < 6.0, "declination {d}");
        assert!((i - 63.5).abs() < 7.0, "inclination {i}");
        assert!((f - 0.482).abs() / 0.482 < 0.12, "intensity {f}");
        // And the degree-3 model's own values, so a coefficient typo cannot hide in the
        // tolerance: computed separately by numerical differentiation of the potential
        // (0.1 deg / 0.5 % rounding).
        assert!((d - 3.6).abs() < 0.1 && (i - 57.8).abs() < 0.1, "{d} {i}");
        assert!((f - 0.4997).abs() < 0.0025, "{f}");
    }

    #[test]
    fn the_field_weakens_with_altitude_and_survives_the_poles() {
        let low = field_ned_gauss(47.4, 8.5, 0.0).norm();
        let high = field_ned_gauss(47.4, 8.5, 10_000.0).norm();
        // About (a / (a + h))^3.
        assert!(high < low && (high / low - (6_371.2f64 / 6_381.2).powi(3)).abs() < 0.002);
        for lat in [90.0, -90.0] {
            assert!(field_ned_gauss(lat, 0.0, 0.0).iter().all(|v| v.is_finite()));
        }
    }
}
