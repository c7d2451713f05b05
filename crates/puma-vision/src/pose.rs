//! The tag's pose from its four corners (PnP for a square): a homography seed refined by
//! Gauss-Newton on the reprojection error through the camera's full model, distortion included.
//!
//! The seed: the corners undistorted to normalised coordinates, the homography `H` from the
//! tag's plane to them (direct linear transform, four points), `H = lambda [r1 r2 t]`, `r3 = r1 x
//! r2`, the rotation made orthonormal by SVD (Zhang 2000, section 3.1). The refinement: six
//! parameters (a rotation vector applied on the left, the translation), eight residuals (the
//! corners' pixel errors), a numeric Jacobian by central differences, damped Gauss-Newton
//! (Levenberg-Marquardt) to 1e-12 px^2. The residual's RMS is the reprojection error reported.

use nalgebra::{
    Matrix3, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector2, Vector3,
};

use crate::camera::PinholeCamera;
use crate::tag::AprilTag;
use crate::VisionError;
use puma_model::Pose;

/// A tag's pose in the camera frame, and how well it explains the corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagPose {
    /// The tag's frame in the camera frame.
    pub camera_from_tag: Pose,
    /// RMS distance of the corners from where the pose projects them (px).
    pub reprojection_error_px: f64,
}

fn residuals(
    camera: &PinholeCamera,
    object: &[Vector2<f64>; 4],
    corners_px: &[Vector2<f64>; 4],
    pose: &Pose,
) -> Option<SVector<f64, 8>> {
    let mut r = SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let p = pose * Point3::new(object[k].x, object[k].y, 0.0);
        let px = camera.project(&p)?;
        r[2 * k] = px.x - corners_px[k].x;
        r[2 * k + 1] = px.y - corners_px[k].y;
    }
    Some(r)
}

fn perturbed(pose: &Pose, delta: &SVector<f64, 6>) -> Pose {
    let rotation = Rotation3::new(Vector3::new(delta[0], delta[1], delta[2])) * pose.rotation;
    let translation = pose.translation.vector + Vector3::new(delta[3], delta[4], delta[5]);
    Pose::from_parts(Translation3::from(translation), rotation)
}

/// The homography seed: the pose whose plane maps the tag's corners onto the normalised
/// corners.
fn seed(object: &[Vector2<f64>; 4], normalised: &[Vector2<f64>; 4]) -> Option<Pose> {
    let mut a = SMatrix::<f64, 9, 9>::zeros();
    for k in 0..4 {
        let (x, y) = (object[k].x, object[k].y);
        let (u, v) = (normalised[k].x, normalised[k].y);
        let rows = [
            [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u],
            [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v],
        ];
        for (i, row) in rows.iter().enumerate() {
            for (j, value) in row.iter().enumerate() {
                a[(2 * k + i, j)] = *value;
            }
        }
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    // The singular vector of the smallest singular value.
    let (index, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let h = v_t.row(index);
    let hm = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let (h1, h2, h3) = (hm.column(0), hm.column(1), hm.column(2));
    let mut lambda = 1.0 / h1.norm();
    // The tag is in front of the camera.
    if h3[2] * lambda < 0.0 {
        lambda = -lambda;
    }
    let r1 = h1 * lambda;
    let r2 = h2 * lambda;
    let r3 = r1.cross(&r2);
    let m = Matrix3::from_columns(&[r1.into_owned(), r2.into_owned(), r3]);
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut r = u * v_t;
    if r.determinant() < 0.0 {
        r = -r;
    }
    let t = h3 * lambda;
    Some(Pose::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        Rotation3::from_matrix_unchecked(r),
    ))
}

/// The pose of `tag` in the camera frame from its detected corners (in
/// [`AprilTag::corners_m`]'s order).
pub fn estimate_tag_pose(
    camera: &PinholeCamera,
    tag: &AprilTag,
    corners_px: &[Vector2<f64>; 4],
) -> Result<TagPose, VisionError> {
    let degenerate = VisionError::Invalid {
        field: "corners_px",
        value: f64::NAN,
        expected: "four finite corners of a square seen from the front",
    };
    if corners_px
        .iter()
        .any(|c| !c.x.is_finite() || !c.y.is_finite())
    {
        return Err(degenerate);
    }
    let object = tag.corners_m();
    let normalised = corners_px.map(|c| camera.normalised(&c));
    let mut pose = seed(&object, &normalised).ok_or(degenerate)?;
    let cost = |p: &Pose| residuals(camera, &object, corners_px, p).map(|r| r.norm_squared());
    let mut current = cost(&pose).ok_or(VisionError::Invalid {
        field: "corners_px",
        value: f64::NAN,
        expected: "a tag in front of the camera",
    })?;
    let mut damping = 1e-3;
    for _ in 0..100 {
        let Some(r) = residuals(camera, &object, corners_px, &pose) else {
            break;
        };
        let mut j = SMatrix::<f64, 8, 6>::zeros();
        for k in 0..6 {
            let step = if k < 3 { 1e-7 } else { 1e-8 };
            let mut d = SVector::<f64, 6>::zeros();
            d[k] = step;
            let plus = residuals(camera, &object, corners_px, &perturbed(&pose, &d));
            d[k] = -step;
            let minus = residuals(camera, &object, corners_px, &perturbed(&pose, &d));
            let (Some(plus), Some(minus)) = (plus, minus) else {
                break;
            };
            j.set_column(k, &((plus - minus) / (2.0 * step)));
        }
        let jtj = j.transpose() * j;
        let jtr = j.transpose() * r;
        let mut improved = false;
        for _ in 0..10 {
            let a = jtj + SMatrix::<f64, 6, 6>::identity() * (damping * jtj.diagonal().max());
            let Some(delta) = a.lu().solve(&(-jtr)) else {
                break;
            };
            let candidate = perturbed(&pose, &delta);
            match cost(&candidate) {
                Some(c) if c < current => {
                    pose = candidate;
                    current = c;
                    damping = (damping * 0.3).max(1e-12);
                    improved = true;
                    break;
                }
                _ => damping *= 10.0,
            }
        }
        if !improved || current < 1e-20 {
            break;
        }
    }
    // Keep the rotation exactly orthonormal after the updates.
    let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
    let pose = Pose::from_parts(pose.translation, q.to_rotation_matrix());
    let rms = (cost(&pose).unwrap_or(f64::INFINITY) / 4.0).sqrt();
    Ok(TagPose {
        camera_from_tag: pose,
        reprojection_error_px: rms,
    })
}
