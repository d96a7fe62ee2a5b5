//! The one conversion point between the paper's frames and MAVLink's.
//!
//! The paper's inertial frame is treated as **NWU** (x north, y west, z up) with a **FLU** body
//! frame (x forward, y left, z up). MAVLink uses **NED** / **FRD**. The two differ by a rotation of
//! pi about x, so `n = x, e = -y, d = -z`; `roll = phi, pitch = -theta, yaw = -psi`;
//! `p_frd = p, q_frd = -q, r_frd = -r` (docs/design.md 1). The map is its own inverse.
//!
//! Geodetic <-> local uses a flat-earth (equirectangular) projection about the home position,
//! which is accurate to millimetres over the few kilometres a SITL flight covers.
//!
//! Nothing outside this module converts frames.

use nalgebra::Vector3;

/// Mean Earth radius used by the local flat-earth projection (m).
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// A vector in the paper's inertial frame (NWU) to NED. Also works for velocities and any
/// derivative of position.
#[inline]
pub fn nwu_to_ned(v_nwu: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_nwu.x, -v_nwu.y, -v_nwu.z)
}

/// A NED vector to the paper's inertial frame (NWU).
#[inline]
pub fn ned_to_nwu(v_ned: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v_ned.x, -v_ned.y, -v_ned.z)
}

/// Paper Euler angles `(phi, theta, psi)` (ZYX, NWU/FLU) to MAVLink `(roll, pitch, yaw)` (NED/FRD).
#[inline]
pub fn euler_paper_to_ned(euler_paper_rad: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(euler_paper_rad.x, -euler_paper_rad.y, -euler_paper_rad.z)
}

/// MAVLink `(roll, pitch, yaw)` to paper `(phi, theta, psi)`.
#[inline]
pub fn euler_ned_to_paper(euler_ned_rad: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(euler_ned_rad.x, -euler_ned_rad.y, -euler_ned_rad.z)
}

/// Paper heading `psi` (NWU, counter-clockwise from north seen from above) to a NED yaw.
#[inline]
pub fn yaw_paper_to_ned(psi_rad: f64) -> f64 {
    -psi_rad
}

/// NED yaw (clockwise from north) to the paper heading `psi`.
#[inline]
pub fn yaw_ned_to_paper(yaw_ned_rad: f64) -> f64 {
    -yaw_ned_rad
}

/// Body rates `(p, q, r)` FLU to FRD.
#[inline]
pub fn rates_flu_to_frd(rates_flu_radps: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(rates_flu_radps.x, -rates_flu_radps.y, -rates_flu_radps.z)
}

/// Body rates FRD to FLU.
#[inline]
pub fn rates_frd_to_flu(rates_frd_radps: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(rates_frd_radps.x, -rates_frd_radps.y, -rates_frd_radps.z)
}

/// Attitude quaternion `(w, x, y, z)` of the FRD body in NED from MAVLink roll, pitch, yaw (ZYX).
pub fn quaternion_from_euler_ned(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> [f64; 4] {
    let (sr, cr) = (roll_rad * 0.5).sin_cos();
    let (sp, cp) = (pitch_rad * 0.5).sin_cos();
    let (sy, cy) = (yaw_rad * 0.5).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// The rotation taking FRD body vectors to NED for MAVLink roll, pitch, yaw (ZYX:
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`); its transpose takes NED vectors into the body.
pub fn rotation_frd_to_ned(euler_ned_rad: Vector3<f64>) -> nalgebra::Rotation3<f64> {
    nalgebra::Rotation3::from_euler_angles(euler_ned_rad.x, euler_ned_rad.y, euler_ned_rad.z)
}

/// A geodetic position: latitude and longitude in degrees, altitude above mean sea level.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geodetic {
    /// Latitude (deg, WGS-84).
    pub lat_deg: f64,
    /// Longitude (deg, WGS-84).
    pub lon_deg: f64,
    /// Altitude above mean sea level (m).
    pub alt_amsl_m: f64,
}

impl Default for Geodetic {
    /// PX4 SITL's default home (Zurich), 488 m AMSL.
    fn default() -> Self {
        Geodetic {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_amsl_m: 488.0,
        }
    }
}

/// Local NED position (m) of `point` relative to `home`.
pub fn geodetic_to_ned(home: &Geodetic, point: &Geodetic) -> Vector3<f64> {
    let dlat = (point.lat_deg - home.lat_deg).to_radians();
    let dlon = (point.lon_deg - home.lon_deg).to_radians();
    let n = dlat * EARTH_RADIUS_M;
    let e = dlon * EARTH_RADIUS_M * home.lat_deg.to_radians().cos();
    Vector3::new(n, e, home.alt_amsl_m - point.alt_amsl_m)
}

/// Geodetic position of a local NED point (m) relative to `home`.
pub fn ned_to_geodetic(home: &Geodetic, pos_ned_m: Vector3<f64>) -> Geodetic {
    let lat = home.lat_deg + (pos_ned_m.x / EARTH_RADIUS_M).to_degrees();
    let coslat = home.lat_deg.to_radians().cos().max(1e-9);
    let lon = home.lon_deg + (pos_ned_m.y / (EARTH_RADIUS_M * coslat)).to_degrees();
    Geodetic {
        lat_deg: lat,
        lon_deg: lon,
        alt_amsl_m: home.alt_amsl_m - pos_ned_m.z,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_maps_are_involutions_and_flip_the_right_axes() {
        let v = Vector3::new(1.0, 2.0, 3.0);
        assert_eq!(nwu_to_ned(v), Vector3::new(1.0, -2.0, -3.0));
        assert_eq!(ned_to_nwu(nwu_to_ned(v)), v);
        assert_eq!(euler_paper_to_ned(v), Vector3::new(1.0, -2.0, -3.0));
        assert_eq!(rates_frd_to_flu(rates_flu_to_frd(v)), v);
        assert_eq!(yaw_ned_to_paper(yaw_paper_to_ned(0.3)), 0.3);
    }

    #[test]
    fn geodetic_round_trip_is_sub_millimetre() {
        let home = Geodetic::default();
        let p = Vector3::new(1234.5, -987.25, -42.0);
        let g = ned_to_geodetic(&home, p);
        let back = geodetic_to_ned(&home, &g);
        assert!((back - p).norm() < 1e-6, "{back:?}");
        assert!((g.alt_amsl_m - 530.0).abs() < 1e-9);
    }

    #[test]
    fn level_north_quaternion_is_identity() {
        let q = quaternion_from_euler_ned(0.0, 0.0, 0.0);
        assert_eq!(q, [1.0, 0.0, 0.0, 0.0]);
        let q = quaternion_from_euler_ned(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((q[0] - q[3]).abs() < 1e-12 && (q[0] - 0.5f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn body_rotation_agrees_with_the_quaternion_and_turns_the_nose() {
        let e = Vector3::new(0.2, -0.3, 2.0);
        let r = rotation_frd_to_ned(e);
        let [w, x, y, z] = quaternion_from_euler_ned(e.x, e.y, e.z);
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        assert!((r.matrix() - q.to_rotation_matrix().matrix()).norm() < 1e-12);
        // Yaw 90 deg: the nose (body x) points east.
        let east =
            rotation_frd_to_ned(Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2)) * Vector3::x();
        assert!((east - Vector3::y()).norm() < 1e-12);
    }
}
