//! The rotation vector (axis times angle) and the angle of a rotation matrix, exact near the
//! identity.
//!
//! nalgebra's `Rotation3::angle` is `acos((trace - 1) / 2)` unclamped: for two orientations a
//! rounding error apart the trace comes out a hair above 3 and the angle is NaN, and with it
//! `Rotation3::scaled_axis` and `angle_to`. A controller holding an orientation exactly meets
//! that every tick; these go through the unit quaternion, whose angle is clamped and whose axis
//! is the vector part (no division by a vanishing sine).

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// The rotation vector `theta k` of `r` (rad): `k` its unit axis, `theta` in `[0, pi]`.
pub fn rotation_vector(r: &Rotation3<f64>) -> Vector3<f64> {
    UnitQuaternion::from_rotation_matrix(r).scaled_axis()
}

/// The angle of `r` (rad, in `[0, pi]`).
pub fn rotation_angle(r: &Rotation3<f64>) -> f64 {
    UnitQuaternion::from_rotation_matrix(r).angle()
}

/// The angle between two orientations (rad).
pub fn angle_between(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    rotation_angle(&(a.inverse() * b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_the_identity_the_angle_is_small_not_nan() {
        // A product of a rotation and its inverse, rounded: nalgebra's own angle can be NaN.
        let mut nalgebra_nans = 0;
        for k in 0..2000 {
            let a = k as f64 * 0.37;
            let r = Rotation3::from_euler_angles(a.sin() * 3.0, (a * 1.7).cos(), a.cos() * 3.0);
            let tiny = Rotation3::from_axis_angle(&Vector3::x_axis(), 1e-9 * (k % 7) as f64);
            let s = r * tiny;
            let d = s * r.inverse();
            if d.scaled_axis().iter().any(|c| c.is_nan()) {
                nalgebra_nans += 1;
            }
            let v = rotation_vector(&d);
            assert!(
                v.iter().all(|c| c.is_finite()) && v.norm() < 1e-8,
                "{k}: {v}"
            );
            assert!(angle_between(&r, &s) < 1e-8);
        }
        // What the module is for: nalgebra's own answer is NaN for a share of these.
        assert!(nalgebra_nans > 0, "nalgebra's scaled_axis never NaN here");
    }

    #[test]
    fn the_rotation_vector_is_axis_times_angle() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        for angle in [1e-6, 0.1, 1.0, 3.0] {
            let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let v = rotation_vector(&r);
            assert!((v - axis * angle).norm() < 1e-12, "{angle}: {v}");
            assert!((rotation_angle(&r) - angle).abs() < 1e-12);
        }
    }
}
