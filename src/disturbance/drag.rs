//! Drag from the wind, Eq. 23-25: `d_wj = -1/2 rho C_dj A_j (v_j - v_wj) |v_j - v_wj|` with the
//! projected areas `A_i = |R| A_b`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::plant::EulerTrig;

/// Drag parameters (paper section 4; docs/design.md 2.10).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DragConfig {
    /// Whether wind drag acts at all.
    pub enabled: bool,
    /// Air density `rho` (kg/m^3).
    pub rho_kgpm3: f64,
    /// Drag coefficients `C_dx, C_dy, C_dz` along the inertial axes.
    pub cd: [f64; 3],
    /// Projected areas `A_u, A_v, A_w` perpendicular to the body axes (m^2).
    pub area_body_m2: [f64; 3],
}

impl Default for DragConfig {
    fn default() -> Self {
        DragConfig {
            enabled: true,
            rho_kgpm3: 1.2,
            cd: [0.3, 0.3, 0.5],
            area_body_m2: [0.1, 0.1, 0.2],
        }
    }
}

impl DragConfig {
    /// Check the values; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rho_kgpm3.is_finite() && self.rho_kgpm3 >= 0.0) {
            return Err(format!(
                "drag.rho_kgpm3 must be >= 0, got {}",
                self.rho_kgpm3
            ));
        }
        for (i, v) in self.cd.iter().chain(self.area_body_m2.iter()).enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                let field = if i < 3 {
                    format!("drag.cd[{i}]")
                } else {
                    format!("drag.area_body_m2[{}]", i - 3)
                };
                return Err(format!("{field} must be >= 0, got {v}"));
            }
        }
        Ok(())
    }

    /// The drag force (N, inertial) on a vehicle at attitude `trig` moving at `vel_mps` in wind
    /// `wind_mps`. Zero when disabled.
    #[inline]
    pub fn force(
        &self,
        trig: &EulerTrig,
        vel_mps: &Vector3<f64>,
        wind_mps: &Vector3<f64>,
    ) -> Vector3<f64> {
        if !self.enabled {
            return Vector3::zeros();
        }
        // Eq. 24-25: A_i = |R| A_b.
        let r_abs = trig.rotation().abs();
        let a_i = r_abs * Vector3::from(self.area_body_m2);
        let rel = vel_mps - wind_mps;
        let mut f = Vector3::zeros();
        for j in 0..3 {
            f[j] = -0.5 * self.rho_kgpm3 * self.cd[j] * a_i[j] * rel[j] * rel[j].abs();
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_hover_in_wind_gets_eq23_force() {
        let d = DragConfig::default();
        let trig = EulerTrig::new(&Vector3::zeros());
        let f = d.force(&trig, &Vector3::zeros(), &Vector3::new(-6.0, -6.0, -2.0));
        // Level: A_i = A_b. Force pushes along the wind: -1/2 rho Cd A (0 - w)|0 - w|.
        assert!((f.x - (-0.5 * 1.2 * 0.3 * 0.1 * 6.0 * 6.0)).abs() < 1e-12);
        assert!((f.z - (-0.5 * 1.2 * 0.5 * 0.2 * 2.0 * 2.0)).abs() < 1e-12);
        assert!(f.x < 0.0 && f.y < 0.0 && f.z < 0.0);
        let off = DragConfig {
            enabled: false,
            ..d
        };
        assert_eq!(
            off.force(&trig, &Vector3::zeros(), &Vector3::new(5.0, 0.0, 0.0)),
            Vector3::zeros()
        );
    }

    #[test]
    fn rolled_ninety_degrees_swaps_y_and_z_areas() {
        let d = DragConfig::default();
        let trig = EulerTrig::new(&Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0));
        let f = d.force(&trig, &Vector3::new(0.0, 1.0, 1.0), &Vector3::zeros());
        assert!((f.y - (-0.5 * 1.2 * 0.3 * 0.2)).abs() < 1e-12);
        assert!((f.z - (-0.5 * 1.2 * 0.5 * 0.1)).abs() < 1e-12);
    }
}
