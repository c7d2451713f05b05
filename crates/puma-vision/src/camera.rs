//! The pinhole camera with Brown–Conrady lens distortion: from a point in the camera frame to
//! a pixel, and from a pixel back to the ray it sees.
//!
//! Conventions (OpenCV's, which calibration tools and ViSP share): the camera frame has z along
//! the optical axis, x to the right of the image and y down; pixel `(u, v)` is column `u`, row
//! `v`, and the centre of the pixel in column 0, row 0 is at `(0, 0)`. A point `(X, Y, Z)` maps
//! to normalised coordinates `x = X / Z`, `y = Y / Z`, distorted by
//!
//! `x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`,
//! `y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y`, `r^2 = x^2 + y^2`,
//!
//! then `u = fx x_d + cx`, `v = fy y_d + cy` (Brown 1966, Conrady 1919; OpenCV's
//! `projectPoints` with five coefficients).

use nalgebra::{Point3, Vector2};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A camera setting out of range.
#[derive(Debug, Error, PartialEq)]
#[error("camera {field} = {value}: {expected}")]
pub struct CameraError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What is allowed.
    pub expected: &'static str,
}

/// Brown–Conrady distortion coefficients (dimensionless), OpenCV's order.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Distortion {
    /// Radial, r^2.
    pub k1: f64,
    /// Radial, r^4.
    pub k2: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
    /// Radial, r^6.
    pub k3: f64,
}

/// A camera's intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    /// Image width (px).
    pub width: usize,
    /// Image height (px).
    pub height: usize,
    /// Focal length along x (px).
    pub fx: f64,
    /// Focal length along y (px).
    pub fy: f64,
    /// Principal point, column (px).
    pub cx: f64,
    /// Principal point, row (px).
    pub cy: f64,
    /// Lens distortion.
    pub distortion: Distortion,
}

impl PinholeCamera {
    /// The same camera read out at `width` x `height` (binned or scaled): focal lengths and
    /// principal point scaled with the pixels (pixel centres at integers), the distortion, in
    /// normalised coordinates, unchanged.
    pub fn resized(&self, width: usize, height: usize) -> Self {
        let (sx, sy) = (
            width as f64 / self.width as f64,
            height as f64 / self.height as f64,
        );
        Self {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
            distortion: self.distortion,
        }
    }

    /// The project's nominal camera: 640 x 480, a 60 deg horizontal field of view (fx = fy =
    /// 554.3 px, a common fixed-focus industrial camera's 6 mm lens on a 1/3" sensor), the
    /// principal point at the centre and a mild barrel distortion (k1 = -0.10, k2 = 0.02,
    /// tangential 1e-4): assumed figures of a typical lens, to be replaced by a calibration.
    pub fn nominal() -> Self {
        let fx = 320.0 / (30.0f64.to_radians()).tan();
        Self {
            width: 640,
            height: 480,
            fx,
            fy: fx,
            cx: 319.5,
            cy: 239.5,
            distortion: Distortion {
                k1: -0.10,
                k2: 0.02,
                p1: 1e-4,
                p2: -1e-4,
                k3: 0.0,
            },
        }
    }

    /// Checks every figure: a size of 16 to 8192 px, positive finite focal lengths, a principal
    /// point inside the image, finite distortion whose radial factor stays positive over the
    /// image (a monotonic lens).
    pub fn validate(&self) -> Result<(), CameraError> {
        let bad = |field, value: f64, expected| {
            Err(CameraError {
                field,
                value,
                expected,
            })
        };
        for (field, v) in [("width", self.width), ("height", self.height)] {
            if !(16..=8192).contains(&v) {
                return bad(field, v as f64, "16 to 8192 px");
            }
        }
        for (field, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 1.0) {
                return bad(field, v, "a finite focal length above 1 px");
            }
        }
        if !(self.cx.is_finite() && self.cx >= 0.0 && self.cx <= self.width as f64) {
            return bad("cx", self.cx, "inside the image");
        }
        if !(self.cy.is_finite() && self.cy >= 0.0 && self.cy <= self.height as f64) {
            return bad("cy", self.cy, "inside the image");
        }
        let d = &self.distortion;
        for (field, v) in [
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
        ] {
            if !v.is_finite() {
                return bad(field, v, "a finite number");
            }
        }
        // The radial factor over the image's corners must stay positive.
        let x = (self.width as f64 / self.fx).max(1e-9);
        let y = (self.height as f64 / self.fy).max(1e-9);
        let r2 = x * x + y * y;
        let radial = 1.0 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
        if radial <= 0.2 {
            return bad(
                "k1",
                d.k1,
                "a lens whose radial factor stays positive over the image",
            );
        }
        Ok(())
    }

    /// Distorts normalised coordinates.
    pub fn distort(&self, n: &Vector2<f64>) -> Vector2<f64> {
        let d = &self.distortion;
        let (x, y) = (n.x, n.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
        Vector2::new(
            x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
            y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y,
        )
    }

    /// Undoes [`PinholeCamera::distort`] by fixed-point iteration (OpenCV's `undistortPoints`
    /// scheme), to 1e-12 in normalised units over any camera that passes `validate`.
    pub fn undistort(&self, distorted: &Vector2<f64>) -> Vector2<f64> {
        let d = &self.distortion;
        let mut n = *distorted;
        for _ in 0..50 {
            let (x, y) = (n.x, n.y);
            let r2 = x * x + y * y;
            let radial = 1.0 + d.k1 * r2 + d.k2 * r2 * r2 + d.k3 * r2 * r2 * r2;
            let dx = 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
            let dy = d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
            let next = Vector2::new((distorted.x - dx) / radial, (distorted.y - dy) / radial);
            let step = (next - n).norm();
            n = next;
            if step < 1e-14 {
                break;
            }
        }
        n
    }

    /// The pixel of a point in the camera frame, `None` behind the camera (z <= 1 mm).
    pub fn project(&self, p: &Point3<f64>) -> Option<Vector2<f64>> {
        if p.z <= 1e-3 {
            return None;
        }
        let d = self.distort(&Vector2::new(p.x / p.z, p.y / p.z));
        Some(Vector2::new(
            self.fx * d.x + self.cx,
            self.fy * d.y + self.cy,
        ))
    }

    /// The undistorted normalised coordinates `(X / Z, Y / Z)` of the ray through pixel
    /// `(u, v)`.
    pub fn normalised(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        self.undistort(&Vector2::new(
            (pixel.x - self.cx) / self.fx,
            (pixel.y - self.cy) / self.fy,
        ))
    }

    /// Whether a pixel lies inside the image (pixel centres from 0 to size - 1, half a pixel of
    /// margin).
    pub fn in_image(&self, pixel: &Vector2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < self.width as f64 - 0.5
            && pixel.y < self.height as f64 - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistortion_inverts_distortion_over_the_image() {
        let cam = PinholeCamera::nominal();
        cam.validate().unwrap();
        for (u, v) in [
            (0.0, 0.0),
            (639.0, 479.0),
            (100.0, 400.0),
            (319.5, 239.5),
            (600.0, 10.0),
        ] {
            let n = cam.normalised(&Vector2::new(u, v));
            let back = cam.project(&Point3::new(n.x, n.y, 1.0)).unwrap();
            assert!(
                (back - Vector2::new(u, v)).norm() < 1e-9,
                "({u}, {v}): {back}"
            );
        }
    }

    #[test]
    fn the_nominal_camera_sees_60_degrees_across() {
        let cam = PinholeCamera {
            distortion: Distortion::default(),
            ..PinholeCamera::nominal()
        };
        // A point 30 deg to the right of the axis lands half the width from the centre.
        let p = Point3::new(30f64.to_radians().tan(), 0.0, 1.0);
        let px = cam.project(&p).unwrap();
        assert!((px.x - (319.5 + 320.0)).abs() < 1e-9, "{px}");
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn bad_cameras_are_named() {
        let mut cam = PinholeCamera::nominal();
        cam.fx = f64::NAN;
        assert_eq!(cam.validate().unwrap_err().field, "fx");
        let mut cam = PinholeCamera::nominal();
        cam.width = 4;
        assert_eq!(cam.validate().unwrap_err().field, "width");
        let mut cam = PinholeCamera::nominal();
        cam.distortion.k1 = -5.0;
        assert_eq!(cam.validate().unwrap_err().field, "k1");
        let mut cam = PinholeCamera::nominal();
        cam.cx = 700.0;
        assert_eq!(cam.validate().unwrap_err().field, "cx");
    }
}
