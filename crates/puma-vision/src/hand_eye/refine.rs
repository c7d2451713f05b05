//! The eye-in-hand calibration refined against the detected corners (bundle adjustment): the
//! camera's mount, the tag's pose in the base frame and the camera's intrinsics together.
//!
//! [`super::solve_eye_in_hand`] takes the tag's pose at each station as measured, and a pose
//! measured by PnP through the camera's *nominal* intrinsics carries their error: a focal
//! length 1 % short scales every estimated depth by 1 % (4 mm at 0.4 m), and a principal point
//! 2 px off turns every view by 0.2 deg; both end up in the mount. Calibration toolboxes
//! (Zhang 2000, section 3.2; Tsai and Lenz 1989's joint form; OpenCV's `calibrateCamera` with
//! the robot's poses) instead minimise the corners' pixel errors over all the unknowns at once:
//! here, at station `i` with the flange at `F_i`, corner `k` of the tag (`c_k`, in
//! [`AprilTag::corners_m`]'s order) is seen at
//!
//! `u_ik = project(K, (F_i X)^-1 W c_k)`,
//!
//! `X` = `flange_from_camera`, `W` = `base_from_tag`, `K` the intrinsics (fx, fy, cx, cy; the
//! distortion is held at the camera's). The residuals are `u_ik` minus the detected corners, 8
//! a station; the parameters are 12 (the two poses) plus 4 (fx, fy, cx, cy), 3 (one focal scale
//! for both axes, cx, cy) or none ([`RefineOptions`]).
//!
//! The parameters, as increments about the current estimate (re-centred after every step):
//!
//! * a pose's rotation by a rotation vector applied on the left, `R <- exp([d]x) R` (rad, in the
//!   parent frame's axes: the flange's for `X`, the base's for `W`), its translation by
//!   `t <- t + d` (m, the same axes);
//! * a focal length relative, `f <- f (1 + s)`, the principal point in focal lengths,
//!   `c <- c + f d`: every parameter is then of the size of an angle, and one step size serves
//!   the numeric Jacobian's central differences.
//!
//! The minimiser is Levenberg–Marquardt with Marquardt's diagonal scaling (`(J^T J + lambda
//! diag(J^T J)) d = -J^T r`), a step accepted only if it lowers the sum of squares and keeps
//! every corner in front of the camera and the camera valid; it stops on a step below
//! [`STEP_TOLERANCE`], a gradient orthogonal to the residual to [`GRADIENT_TOLERANCE`], a
//! residual at rounding level, no decrease left, or [`RefineOptions::max_iterations`].
//!
//! How well the data determine the result: the covariance `(J^T J)^-1 sigma^2` at the solution,
//! `sigma^2 = RSS / (m - n)` (`m` residuals, `n` parameters), gives the standard deviations in
//! [`RefineStd`]. The normal matrix, scaled to unit diagonal, must have no eigenvalue below
//! [`MIN_RECIPROCAL_CONDITION`] times its largest: below that a combination of parameters does
//! not change the corners (all stations alike, the flange only translated, ...) and the set is
//! refused.

use nalgebra::{
    DMatrix, DVector, Point3, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3,
};

use super::{MIN_STATIONS, ORTHONORMAL_TOLERANCE};
use crate::camera::PinholeCamera;
use crate::tag::AprilTag;
use crate::VisionError;
use puma_model::Pose;

/// The numeric Jacobian's central-difference step, in every parameter's units (rad, m, relative
/// focal length, principal point in focal lengths).
const JACOBIAN_STEP: f64 = 1e-6;

/// The minimiser stops when its step's largest component (rad, m, relative) falls below this.
pub const STEP_TOLERANCE: f64 = 1e-12;

/// The minimiser stops when the cosine between the residual vector and every column of the
/// Jacobian falls below this (MINPACK's `gtol`): no parameter can lower the residual further.
pub const GRADIENT_TOLERANCE: f64 = 1e-10;

/// The smallest eigenvalue of the normal matrix scaled to a unit diagonal, relative to its
/// largest, below which the stations are refused as not determining the parameters (a
/// reciprocal condition number of `J` of 1e-6).
pub const MIN_RECIPROCAL_CONDITION: f64 = 1e-12;

/// The refinement's default iteration cap.
pub const DEFAULT_MAX_ITERATIONS: usize = 100;

/// One station: the flange's pose and the tag's four corners detected in the camera's image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerStation {
    /// The flange in the base frame (the forward kinematics at the station's joint angles).
    pub base_from_flange: Pose,
    /// The tag's corners (px), in [`AprilTag::corners_m`]'s order.
    pub corners_px: [Vector2<f64>; 4],
}

/// What the refinement adjusts besides the two poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineOptions {
    /// Adjust the intrinsics (fx, fy, cx, cy); `false` holds the camera as given.
    pub refine_intrinsics: bool,
    /// With `refine_intrinsics`, one focal scale for fx and fy (their ratio, the pixels'
    /// aspect, held as given): one parameter fewer, for a sensor whose pixels are known square.
    pub same_focal: bool,
    /// The iteration cap (Jacobian evaluations), [`DEFAULT_MAX_ITERATIONS`] by default.
    pub max_iterations: usize,
}

impl Default for RefineOptions {
    /// Intrinsics refined, fx and fy separately, [`DEFAULT_MAX_ITERATIONS`].
    fn default() -> Self {
        Self {
            refine_intrinsics: true,
            same_focal: false,
            max_iterations: DEFAULT_MAX_ITERATIONS,
        }
    }
}

/// Why the minimiser stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefineStop {
    /// The step fell below [`STEP_TOLERANCE`].
    SmallStep,
    /// The gradient fell below [`GRADIENT_TOLERANCE`].
    SmallGradient,
    /// The residual is at rounding level (exact data).
    ZeroResidual,
    /// No damping found a step that lowers the residual: a minimum to the Jacobian's precision.
    NoDecrease,
    /// [`RefineOptions::max_iterations`] reached: the result may not be converged.
    IterationCap,
}

/// The standard deviations of the refined parameters, from the covariance
/// `(J^T J)^-1 sigma^2` at the solution. Rotations are about the parent frame's axes (the
/// flange's for the mount, the base's for the tag), as the increments are applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineStd {
    /// The mount's translation, per flange axis (mm).
    pub flange_from_camera_translation_mm: Vector3<f64>,
    /// The mount's rotation, per flange axis (deg).
    pub flange_from_camera_rotation_deg: Vector3<f64>,
    /// The tag's translation, per base axis (mm).
    pub base_from_tag_translation_mm: Vector3<f64>,
    /// The tag's rotation, per base axis (deg).
    pub base_from_tag_rotation_deg: Vector3<f64>,
    /// fx (px); `None` when the intrinsics are held.
    pub fx_px: Option<f64>,
    /// fy (px); `None` when the intrinsics are held. With `same_focal`, fx's times fy / fx
    /// (the two move together).
    pub fy_px: Option<f64>,
    /// cx (px); `None` when the intrinsics are held.
    pub cx_px: Option<f64>,
    /// cy (px); `None` when the intrinsics are held.
    pub cy_px: Option<f64>,
}

/// The refined calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedHandEye {
    /// The camera's frame in the flange frame (`X`).
    pub flange_from_camera: Pose,
    /// The tag's frame in the base frame (`W`).
    pub base_from_tag: Pose,
    /// The camera with the refined intrinsics (the input's, if they were held), its size and
    /// distortion the input's.
    pub camera: PinholeCamera,
    /// RMS over all corners of the pixel error at the initial guess (px).
    pub initial_rms_px: f64,
    /// The largest corner's pixel error at the initial guess (px).
    pub initial_max_px: f64,
    /// RMS over all corners of the pixel error after the refinement (px).
    pub rms_px: f64,
    /// The largest corner's pixel error after the refinement (px).
    pub max_px: f64,
    /// Each station's RMS corner error after the refinement (px), in the input's order: a
    /// station far above the others is an outlier (a misdetection, the arm not at rest).
    pub station_rms_px: Vec<f64>,
    /// `sqrt(RSS / (m - n))`: the noise of one pixel coordinate the residuals imply (px).
    pub sigma_px: f64,
    /// The Jacobian evaluations (accepted steps and the last, failed or converged, one).
    pub iterations: usize,
    /// Why the minimiser stopped.
    pub stop: RefineStop,
    /// The parameters' standard deviations.
    pub std: RefineStd,
}

/// Which parameters are free, and where they sit in the parameter vector: 0..6 the mount
/// (rotation, translation), 6..12 the tag, then the intrinsics.
#[derive(Debug, Clone, Copy)]
enum Intrinsics {
    /// None (12 parameters).
    Held,
    /// One focal scale, cx, cy (15).
    SameFocal,
    /// fx, fy, cx, cy (16).
    Free,
}

impl Intrinsics {
    fn count(self) -> usize {
        match self {
            Intrinsics::Held => 12,
            Intrinsics::SameFocal => 15,
            Intrinsics::Free => 16,
        }
    }
}

/// The estimate the increments are applied to.
#[derive(Debug, Clone, Copy)]
struct State {
    x: Pose,
    w: Pose,
    camera: PinholeCamera,
}

fn increment_pose(pose: &Pose, d: &[f64]) -> Pose {
    let rotation = Rotation3::new(Vector3::new(d[0], d[1], d[2])) * pose.rotation;
    let translation = pose.translation.vector + Vector3::new(d[3], d[4], d[5]);
    Pose::from_parts(Translation3::from(translation), rotation)
}

fn orthonormalised(pose: &Pose) -> Pose {
    let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
    Pose::from_parts(pose.translation, q.to_rotation_matrix())
}

impl State {
    fn apply(&self, d: &DVector<f64>, intrinsics: Intrinsics) -> State {
        let d = d.as_slice();
        let mut camera = self.camera;
        let (fx, fy) = (self.camera.fx, self.camera.fy);
        match intrinsics {
            Intrinsics::Held => {}
            Intrinsics::SameFocal => {
                camera.fx = fx * (1.0 + d[12]);
                camera.fy = fy * (1.0 + d[12]);
                camera.cx += fx * d[13];
                camera.cy += fy * d[14];
            }
            Intrinsics::Free => {
                camera.fx = fx * (1.0 + d[12]);
                camera.fy = fy * (1.0 + d[13]);
                camera.cx += fx * d[14];
                camera.cy += fy * d[15];
            }
        }
        State {
            x: increment_pose(&self.x, &d[0..6]),
            w: increment_pose(&self.w, &d[6..12]),
            camera,
        }
    }
}

/// Where the estimate projects every corner, `Err((station, corner, depth))` for the first
/// corner at or behind the camera's 1 mm limit.
fn projections(
    state: &State,
    object: &[Vector2<f64>; 4],
    stations: &[CornerStation],
) -> Result<Vec<Vector2<f64>>, (usize, usize, f64)> {
    let mut out = Vec::with_capacity(4 * stations.len());
    for (i, s) in stations.iter().enumerate() {
        let camera_from_tag = (s.base_from_flange * state.x).inverse() * state.w;
        for (k, c) in object.iter().enumerate() {
            let p = camera_from_tag * Point3::new(c.x, c.y, 0.0);
            match state.camera.project(&p) {
                Some(px) => out.push(px),
                None => return Err((i, k, p.z)),
            }
        }
    }
    Ok(out)
}

/// The residual vector (projected minus detected, x then y, station by station, corner by
/// corner), `None` if a corner is behind the camera.
fn residuals(
    state: &State,
    object: &[Vector2<f64>; 4],
    stations: &[CornerStation],
) -> Option<DVector<f64>> {
    let projected = projections(state, object, stations).ok()?;
    let mut r = DVector::zeros(2 * projected.len());
    for (n, px) in projected.iter().enumerate() {
        let detected = stations[n / 4].corners_px[n % 4];
        r[2 * n] = px.x - detected.x;
        r[2 * n + 1] = px.y - detected.y;
    }
    Some(r)
}

/// The Jacobian of [`residuals`] with respect to the increments at zero, by central
/// differences; `None` if a perturbed estimate puts a corner behind the camera.
fn jacobian(
    state: &State,
    object: &[Vector2<f64>; 4],
    stations: &[CornerStation],
    intrinsics: Intrinsics,
) -> Option<DMatrix<f64>> {
    let n = intrinsics.count();
    let m = 8 * stations.len();
    let mut j = DMatrix::zeros(m, n);
    let mut d = DVector::zeros(n);
    for k in 0..n {
        d[k] = JACOBIAN_STEP;
        let plus = residuals(&state.apply(&d, intrinsics), object, stations)?;
        d[k] = -JACOBIAN_STEP;
        let minus = residuals(&state.apply(&d, intrinsics), object, stations)?;
        d[k] = 0.0;
        j.set_column(k, &((plus - minus) / (2.0 * JACOBIAN_STEP)));
    }
    Some(j)
}

/// The normal matrix's inverse, `None` if it is singular by [`MIN_RECIPROCAL_CONDITION`] after
/// scaling to a unit diagonal; with the reciprocal condition found.
fn normal_inverse(jtj: &DMatrix<f64>) -> Result<DMatrix<f64>, f64> {
    let n = jtj.nrows();
    let diag = jtj.diagonal();
    if diag.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(0.0);
    }
    let scale = DVector::from_iterator(n, diag.iter().map(|v| 1.0 / v.sqrt()));
    let scaled = DMatrix::from_fn(n, n, |r, c| jtj[(r, c)] * scale[r] * scale[c]);
    let eigen = scaled.clone().symmetric_eigen();
    let largest = eigen.eigenvalues.max();
    let smallest = eigen.eigenvalues.min();
    let reciprocal = smallest / largest;
    if !(reciprocal.is_finite() && reciprocal >= MIN_RECIPROCAL_CONDITION) {
        return Err(reciprocal.max(0.0));
    }
    let inverse = eigen.eigenvectors.clone()
        * DMatrix::from_diagonal(&eigen.eigenvalues.map(|v| 1.0 / v))
        * eigen.eigenvectors.transpose();
    Ok(DMatrix::from_fn(n, n, |r, c| {
        inverse[(r, c)] * scale[r] * scale[c]
    }))
}

fn singular(reciprocal: f64, when: &str) -> VisionError {
    VisionError::Degenerate(format!(
        "the stations do not determine the mount, the tag's pose and the intrinsics {when}: \
         the scaled normal matrix's reciprocal condition is {reciprocal:.1e}, below \
         {MIN_RECIPROCAL_CONDITION:.0e} (stations alike, or flange motions without rotation)"
    ))
}

fn corner_errors(r: &DVector<f64>) -> impl Iterator<Item = f64> + '_ {
    (0..r.len() / 2).map(move |n| (r[2 * n].powi(2) + r[2 * n + 1].powi(2)).sqrt())
}

fn rms_and_max(r: &DVector<f64>) -> (f64, f64) {
    let corners = r.len() / 2;
    let rms = (r.norm_squared() / corners as f64).sqrt();
    (rms, corner_errors(r).fold(0.0, f64::max))
}

fn check_pose(name: &'static str, pose: &Pose) -> Result<(), VisionError> {
    let r = pose.rotation.matrix();
    let t = &pose.translation.vector;
    if let Some(v) = r.iter().chain(t.iter()).find(|v| !v.is_finite()) {
        return Err(VisionError::Invalid {
            field: name,
            value: *v,
            expected: "a finite rigid transform",
        });
    }
    let off = (r.transpose() * r - nalgebra::Matrix3::identity()).norm();
    if off > ORTHONORMAL_TOLERANCE || r.determinant() <= 0.0 {
        return Err(VisionError::Invalid {
            field: name,
            value: off,
            expected: "a rotation (|R^T R - I| within 1e-6, det > 0)",
        });
    }
    Ok(())
}

fn check_input(
    camera: &PinholeCamera,
    tag: &AprilTag,
    stations: &[CornerStation],
    flange_from_camera: &Pose,
    base_from_tag: &Pose,
) -> Result<(), VisionError> {
    camera.validate().map_err(|e| VisionError::Invalid {
        field: e.field,
        value: e.value,
        expected: e.expected,
    })?;
    if !(tag.size_m.is_finite() && tag.size_m > 0.0) {
        return Err(VisionError::Invalid {
            field: "size_m",
            value: tag.size_m,
            expected: "a positive finite tag size",
        });
    }
    check_pose("flange_from_camera", flange_from_camera)?;
    check_pose("base_from_tag", base_from_tag)?;
    if stations.len() < MIN_STATIONS {
        return Err(VisionError::Degenerate(format!(
            "the hand-eye refinement needs at least {MIN_STATIONS} stations, got {}",
            stations.len()
        )));
    }
    for (i, s) in stations.iter().enumerate() {
        let r = s.base_from_flange.rotation.matrix();
        let t = &s.base_from_flange.translation.vector;
        if r.iter().chain(t.iter()).any(|v| !v.is_finite()) {
            return Err(VisionError::Degenerate(format!(
                "station {i}: base_from_flange is not finite"
            )));
        }
        let off = (r.transpose() * r - nalgebra::Matrix3::identity()).norm();
        if off > ORTHONORMAL_TOLERANCE || r.determinant() <= 0.0 {
            return Err(VisionError::Degenerate(format!(
                "station {i}: base_from_flange's rotation is not a rotation \
                 (|R^T R - I| = {off:.1e})"
            )));
        }
        if let Some(k) = s
            .corners_px
            .iter()
            .position(|c| !(c.x.is_finite() && c.y.is_finite()))
        {
            return Err(VisionError::Degenerate(format!(
                "station {i}: corner {k} is not finite"
            )));
        }
    }
    Ok(())
}

/// Refines an eye-in-hand calibration against the tag's detected corners: the camera's mount
/// `flange_from_camera`, the tag's `base_from_tag` and (by `options`) the camera's fx, fy, cx,
/// cy together, by Levenberg–Marquardt on the corners' pixel errors (see the module's
/// documentation), from an initial guess such as [`super::solve_eye_in_hand`]'s on PnP poses
/// through the nominal camera. `camera`'s size and distortion are kept.
///
/// Refused: a camera that does not validate, a tag of non-finite or non-positive size, or an
/// initial pose that is not a finite rotation and translation ([`VisionError::Invalid`] naming
/// it); fewer than [`MIN_STATIONS`] stations, a station's flange pose or corner that is not
/// finite, a corner at or behind the camera at the initial guess (naming the station and
/// corner), and stations that do not determine the parameters (a normal matrix singular by
/// [`MIN_RECIPROCAL_CONDITION`], at the initial guess or the solution) ([`VisionError::Degenerate`]).
pub fn refine_eye_in_hand(
    camera: &PinholeCamera,
    tag: &AprilTag,
    stations: &[CornerStation],
    flange_from_camera: &Pose,
    base_from_tag: &Pose,
    options: RefineOptions,
) -> Result<RefinedHandEye, VisionError> {
    check_input(camera, tag, stations, flange_from_camera, base_from_tag)?;
    let intrinsics = match (options.refine_intrinsics, options.same_focal) {
        (false, _) => Intrinsics::Held,
        (true, true) => Intrinsics::SameFocal,
        (true, false) => Intrinsics::Free,
    };
    let object = tag.corners_m();
    let mut state = State {
        x: *flange_from_camera,
        w: *base_from_tag,
        camera: *camera,
    };
    if let Err((i, k, z)) = projections(&state, &object, stations) {
        return Err(VisionError::Degenerate(format!(
            "station {i}: corner {k} is behind the camera at the initial guess \
             (depth {:.1} mm)",
            z * 1e3
        )));
    }
    let mut r = residuals(&state, &object, stations).ok_or_else(|| {
        VisionError::Degenerate("a corner is behind the camera at the initial guess".into())
    })?;
    let (initial_rms_px, initial_max_px) = rms_and_max(&r);
    let mut cost = r.norm_squared();
    let n = intrinsics.count();
    let mut damping = 1e-3;
    let mut iterations = 0;
    let mut stop = RefineStop::IterationCap;
    let behind = || {
        VisionError::Degenerate(
            "a corner is behind the camera within the Jacobian's step of the estimate".into(),
        )
    };
    while iterations < options.max_iterations {
        iterations += 1;
        let j = jacobian(&state, &object, stations, intrinsics).ok_or_else(behind)?;
        let jtj = j.transpose() * &j;
        if iterations == 1 {
            if let Err(reciprocal) = normal_inverse(&jtj) {
                return Err(singular(reciprocal, "at the initial guess"));
            }
        }
        if cost < 1e-24 * r.len() as f64 {
            stop = RefineStop::ZeroResidual;
            break;
        }
        let gradient = j.transpose() * &r;
        let r_norm = r.norm();
        let cosine = (0..n)
            .map(|k| gradient[k].abs() / (j.column(k).norm() * r_norm))
            .fold(0.0, f64::max);
        if cosine < GRADIENT_TOLERANCE {
            stop = RefineStop::SmallGradient;
            break;
        }
        let mut accepted = None;
        for _ in 0..16 {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += damping * jtj[(k, k)];
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-&gradient))) else {
                damping *= 10.0;
                continue;
            };
            let candidate = state.apply(&step, intrinsics);
            let lower = candidate.camera.validate().is_ok().then(|| {
                residuals(&candidate, &object, stations).filter(|rc| rc.norm_squared() < cost)
            });
            match lower.flatten() {
                Some(rc) => {
                    accepted = Some((candidate, rc, step.amax()));
                    damping = (damping / 3.0).max(1e-12);
                    break;
                }
                None => damping *= 10.0,
            }
        }
        let Some((candidate, rc, step)) = accepted else {
            stop = RefineStop::NoDecrease;
            break;
        };
        state = State {
            x: orthonormalised(&candidate.x),
            w: orthonormalised(&candidate.w),
            camera: candidate.camera,
        };
        r = residuals(&state, &object, stations).unwrap_or(rc);
        cost = r.norm_squared();
        if step < STEP_TOLERANCE {
            stop = RefineStop::SmallStep;
            break;
        }
    }
    let j = jacobian(&state, &object, stations, intrinsics).ok_or_else(behind)?;
    let inverse =
        normal_inverse(&(j.transpose() * &j)).map_err(|rc| singular(rc, "at the solution"))?;
    let m = r.len();
    let sigma2 = cost / (m - n) as f64;
    let sd = |k: usize| (inverse[(k, k)] * sigma2).max(0.0).sqrt();
    let block =
        |first: usize, factor: f64| Vector3::new(sd(first), sd(first + 1), sd(first + 2)) * factor;
    let (fx, fy) = (state.camera.fx, state.camera.fy);
    let (fx_px, fy_px, cx_px, cy_px) = match intrinsics {
        Intrinsics::Held => (None, None, None, None),
        Intrinsics::SameFocal => (
            Some(fx * sd(12)),
            Some(fy * sd(12)),
            Some(fx * sd(13)),
            Some(fy * sd(14)),
        ),
        Intrinsics::Free => (
            Some(fx * sd(12)),
            Some(fy * sd(13)),
            Some(fx * sd(14)),
            Some(fy * sd(15)),
        ),
    };
    let std = RefineStd {
        flange_from_camera_rotation_deg: block(0, 180.0 / std::f64::consts::PI),
        flange_from_camera_translation_mm: block(3, 1e3),
        base_from_tag_rotation_deg: block(6, 180.0 / std::f64::consts::PI),
        base_from_tag_translation_mm: block(9, 1e3),
        fx_px,
        fy_px,
        cx_px,
        cy_px,
    };
    let (rms_px, max_px) = rms_and_max(&r);
    let station_rms_px = (0..stations.len())
        .map(|i| (r.rows(8 * i, 8).norm_squared() / 4.0).sqrt())
        .collect();
    Ok(RefinedHandEye {
        flange_from_camera: state.x,
        base_from_tag: state.w,
        camera: state.camera,
        initial_rms_px,
        initial_max_px,
        rms_px,
        max_px,
        station_rms_px,
        sigma_px: sigma2.sqrt(),
        iterations,
        stop,
        std,
    })
}
