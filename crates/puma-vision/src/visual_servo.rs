//! Visual servoing: the camera twist that brings what the camera sees of the tag to where it
//! should be (Chaumette & Hutchinson, "Visual servo control, Part I: basic approaches", IEEE
//! Robotics & Automation Magazine 13(4), 2006; "C&H" below), and what the arm's stream needs of
//! it.
//!
//! Conventions: the camera frame is OpenCV's (x right, y down, z along the optical axis, see
//! [`crate::camera`]). A [`Twist`] of the camera is the velocity `(v, omega)` of the camera frame
//! expressed in the camera frame; the kinematics that integrates it is
//! `world_from_camera(t + dt) = world_from_camera(t) * exp(twist dt)`.
//!
//! * **IBVS** ([`ibvs_control`]) on the tag's four corners. The features are the corners'
//!   normalised coordinates `(x, y) = (X / Z, Y / Z)`, the detected pixels undistorted through
//!   the camera model so that lens distortion does not bias the law. Each point's interaction
//!   matrix (C&H eq. 11, [`point_interaction_matrix`]) is
//!   `[[-1/Z, 0, x/Z, x y, -(1 + x^2), y], [0, -1/Z, y/Z, 1 + y^2, -x y, -x]]`, the four stacked
//!   into an 8 x 6 matrix; the law is `v_c = -lambda L^+ e` with `e = s - s*` and `L` one of
//!   [`InteractionChoice`]'s (current, desired, or the mean of the two, C&H's
//!   `L = 1/2 (L_e + L_e*)`). `L^+ = (L^T L)^-1 L^T`, refused when `L`'s condition number is
//!   above [`MAX_INTERACTION_CONDITION`].
//! * **PBVS** ([`pbvs_control`]) on the tag's pose, C&H section "Position-based visual servo",
//!   both of its formulations ([`PbvsFormulation`]). With `c*` the desired camera frame, `c` the
//!   current one and `o` the tag's, `theta u` the rotation vector of `c*R_c`:
//!   - [`PbvsFormulation::CameraStraightLine`]: `s = (c*t_c, theta u)`, `s* = 0`,
//!     `v_c = -lambda c*R_c^T c*t_c`, `omega_c = -lambda theta u`. The camera's origin moves on
//!     the straight line to its goal, and both the distance and the angle decay as
//!     `exp(-lambda t)`; the tag may leave the image on the way.
//!   - [`PbvsFormulation::TargetStraightLine`]: `s = (c t_o, theta u)`, `s* = (c*t_o, 0)`,
//!     `v_c = -lambda ((c*t_o - c t_o) + [c t_o]_x theta u)`, `omega_c = -lambda theta u`. The
//!     tag's origin moves on a straight line in the camera frame (so in the image too) and
//!     `c t_o - c*t_o` and the angle decay as `exp(-lambda t)`; the camera's path is curved.
//! * **Latency** ([`predict_ibvs_features`], [`predict_camera_from_tag`]): a detection is of
//!   its exposure; the arm's kinematics (joint angles measured at the exposure's stamp and now)
//!   gives `camera_then_from_camera_now`, and the features are re-expressed in the camera frame
//!   of now.
//! * **The arm's twist** ([`camera_twist_to_tool_base`]): the stream takes the tool point's
//!   twist in base axes; [`saturate_twist`] scales a twist down to speed limits.
//!
//! Everything per frame works on fixed-size matrices (no heap), and every input is checked:
//! non-finite values, points behind the camera and degenerate corners give
//! [`VisionError::Invalid`] naming the field, never a panic.

use nalgebra::{Matrix3, Point3, SMatrix, SVector, Vector2, Vector3};
use puma_model::rotation::{rotation_angle, rotation_vector};
use puma_model::Pose;

use crate::camera::PinholeCamera;
use crate::VisionError;

/// The largest condition number of the interaction matrix the IBVS law inverts. Four distinct
/// corners of a tag seen from the front give a few tens to a few thousands (291 for an 80 mm
/// tag 0.4 m away; a small, far tag's translation along x and rotation about y look nearly
/// alike); beyond a million, the corners have collapsed and the pseudo-inverse amplifies noise
/// without bound. The mean matrix is exactly singular for a square a quarter turn about the
/// optical axis from its goal (each corner then sits on another's goal).
pub const MAX_INTERACTION_CONDITION: f64 = 1e6;

/// The nearest a point may be to the camera's plane (m): the camera model's own limit
/// ([`PinholeCamera::project`] refuses points at 1 mm or less).
pub const MIN_DEPTH_M: f64 = 1e-3;

/// The smallest area (normalised coordinates squared) the four corners must span: below it
/// they lie on one point or one line and say nothing about the tag's pose.
const MIN_CORNER_AREA: f64 = 1e-10;

/// The stacked interaction matrix of the four corners (8 x 6: two rows per corner, columns
/// `v` then `omega`).
pub type InteractionMatrix = SMatrix<f64, 8, 6>;

/// The velocity of a frame: linear then angular, expressed in the axes named where it is used.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear_m_s: Vector3<f64>,
    /// Angular velocity (rad/s).
    pub angular_rad_s: Vector3<f64>,
}

impl Twist {
    /// A twist from its linear (m/s) and angular (rad/s) parts.
    pub fn new(linear_m_s: Vector3<f64>, angular_rad_s: Vector3<f64>) -> Self {
        Self {
            linear_m_s,
            angular_rad_s,
        }
    }

    /// The six components, linear first.
    pub fn to_vector(&self) -> SVector<f64, 6> {
        let (v, w) = (&self.linear_m_s, &self.angular_rad_s);
        SVector::<f64, 6>::from([v.x, v.y, v.z, w.x, w.y, w.z])
    }

    /// From six components, linear first.
    pub fn from_vector(x: &SVector<f64, 6>) -> Self {
        Self::new(
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        )
    }

    /// The six components, linear first: the arm's stream's form.
    pub fn to_array(&self) -> [f64; 6] {
        self.to_vector().into()
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.linear_m_s
            .iter()
            .chain(self.angular_rad_s.iter())
            .all(|c| c.is_finite())
    }
}

/// Which interaction matrix the IBVS law inverts (C&H section "Image-based visual servo",
/// "Choice of the estimation of the interaction matrix").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InteractionChoice {
    /// `L_e`: the current corners at their current depths (from the current pose estimate).
    /// Exponential decay of the image error, corners on near-straight lines in the image; the
    /// camera may retreat for rotations about the optical axis.
    Current,
    /// `L_e*`: the desired corners at the goal's depths, constant. The camera's motion can be
    /// poor far from the goal and corners can leave the image.
    Desired,
    /// `1/2 (L_e + L_e*)`: the mean, which behaves best for large rotations.
    Mean,
}

/// What the camera sees of the tag's four corners, in [`crate::AprilTag::corners_m`]'s order:
/// the IBVS features and their depths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IbvsFeatures {
    /// Undistorted normalised coordinates `(X / Z, Y / Z)` of each corner.
    pub normalised: [Vector2<f64>; 4],
    /// Each corner's pixel (as detected, or as the camera model projects it).
    pub pixels_px: [Vector2<f64>; 4],
    /// Each corner's depth, its `Z` in the camera frame (m).
    pub depth_m: [f64; 4],
}

impl IbvsFeatures {
    /// From detected corners: the pixels undistorted through `camera`, the depths from the
    /// current pose estimate `camera_from_tag` and the corners in the tag's frame
    /// (`tag_corners_m`, [`crate::AprilTag::corners_m`], in the same order as `corners_px`).
    pub fn from_pixels(
        camera: &PinholeCamera,
        corners_px: &[Vector2<f64>; 4],
        tag_corners_m: &[Vector2<f64>; 4],
        camera_from_tag: &Pose,
    ) -> Result<Self, VisionError> {
        check_camera(camera)?;
        check_pose("camera_from_tag", camera_from_tag)?;
        check_corners_m(tag_corners_m)?;
        if corners_px.iter().any(|c| !is_finite2(c)) {
            return Err(invalid("corners_px", f64::NAN, "four finite pixels (px)"));
        }
        let mut features = Self {
            normalised: [Vector2::zeros(); 4],
            pixels_px: *corners_px,
            depth_m: [0.0; 4],
        };
        for k in 0..4 {
            features.normalised[k] = camera.normalised(&corners_px[k]);
            let corner = Point3::new(tag_corners_m[k].x, tag_corners_m[k].y, 0.0);
            features.depth_m[k] = (camera_from_tag * corner).z;
        }
        features.validate()?;
        Ok(features)
    }

    /// From the corners' points in the camera frame (m): exact projections, as a perfect
    /// detector would report them.
    pub fn from_points(
        camera: &PinholeCamera,
        points_m: &[Point3<f64>; 4],
    ) -> Result<Self, VisionError> {
        check_camera(camera)?;
        let mut features = Self {
            normalised: [Vector2::zeros(); 4],
            pixels_px: [Vector2::zeros(); 4],
            depth_m: [0.0; 4],
        };
        for (k, p) in points_m.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
                return Err(invalid("points_m", f64::NAN, "finite points (m)"));
            }
            if p.z <= MIN_DEPTH_M {
                return Err(invalid(
                    "depth_m",
                    p.z,
                    "a point in front of the camera (depth above 1 mm)",
                ));
            }
            features.normalised[k] = Vector2::new(p.x / p.z, p.y / p.z);
            // `project` only refuses depths at or below 1 mm, checked above.
            features.pixels_px[k] = camera.project(p).unwrap_or_else(Vector2::zeros);
            features.depth_m[k] = p.z;
        }
        features.validate()?;
        Ok(features)
    }

    /// The features of the tag's corners seen with the tag at `camera_from_tag`.
    pub fn from_pose(
        camera: &PinholeCamera,
        tag_corners_m: &[Vector2<f64>; 4],
        camera_from_tag: &Pose,
    ) -> Result<Self, VisionError> {
        check_pose("camera_from_tag", camera_from_tag)?;
        check_corners_m(tag_corners_m)?;
        let points = tag_corners_m.map(|c| camera_from_tag * Point3::new(c.x, c.y, 0.0));
        Self::from_points(camera, &points)
    }

    /// Checks what the IBVS law relies on: finite values, every depth in front of the camera,
    /// and four corners that span an area.
    pub fn validate(&self) -> Result<(), VisionError> {
        if self.normalised.iter().any(|c| !is_finite2(c)) {
            return Err(invalid(
                "normalised",
                f64::NAN,
                "finite normalised coordinates",
            ));
        }
        if self.pixels_px.iter().any(|c| !is_finite2(c)) {
            return Err(invalid("pixels_px", f64::NAN, "finite pixels (px)"));
        }
        for &z in &self.depth_m {
            if !(z.is_finite() && z > MIN_DEPTH_M) {
                return Err(invalid(
                    "depth_m",
                    z,
                    "a point in front of the camera (depth above 1 mm)",
                ));
            }
        }
        let area = quad_area(&self.normalised);
        if area <= MIN_CORNER_AREA {
            return Err(invalid(
                "corners",
                area,
                "four corners spanning an area (not on one point or one line)",
            ));
        }
        Ok(())
    }
}

/// The IBVS goal: the features the camera should see, at the desired pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IbvsGoal {
    /// The desired features (`s*`) and their depths (for `L_e*`).
    pub features: IbvsFeatures,
}

impl IbvsGoal {
    /// The goal of seeing the tag at `desired_camera_from_tag`.
    pub fn from_pose(
        camera: &PinholeCamera,
        tag_corners_m: &[Vector2<f64>; 4],
        desired_camera_from_tag: &Pose,
    ) -> Result<Self, VisionError> {
        let features = IbvsFeatures::from_pose(camera, tag_corners_m, desired_camera_from_tag)?;
        Ok(Self { features })
    }
}

/// One IBVS step's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IbvsCommand {
    /// The camera's twist, in the camera frame.
    pub twist: Twist,
    /// `e = s - s*`, normalised coordinates, corner by corner (x then y).
    pub error: SVector<f64, 8>,
    /// The mean of the corners' pixel distances to their desired pixels (px).
    pub mean_error_px: f64,
    /// The largest of them (px).
    pub max_error_px: f64,
    /// The condition number of the interaction matrix inverted.
    pub condition: f64,
}

/// The interaction matrix of one normalised image point `(x, y)` at depth `depth_m` (C&H eq.
/// 11): `s_dot = L (v, omega)` for the camera's twist in its own frame.
pub fn point_interaction_matrix(
    point: &Vector2<f64>,
    depth_m: f64,
) -> Result<SMatrix<f64, 2, 6>, VisionError> {
    if !is_finite2(point) {
        return Err(invalid(
            "normalised",
            f64::NAN,
            "finite normalised coordinates",
        ));
    }
    if !(depth_m.is_finite() && depth_m > MIN_DEPTH_M) {
        return Err(invalid(
            "depth_m",
            depth_m,
            "a point in front of the camera (depth above 1 mm)",
        ));
    }
    let (x, y, inv_z) = (point.x, point.y, 1.0 / depth_m);
    #[rustfmt::skip]
    let l = SMatrix::<f64, 2, 6>::new(
        -inv_z, 0.0, x * inv_z, x * y, -(1.0 + x * x), y,
        0.0, -inv_z, y * inv_z, 1.0 + y * y, -x * y, -x,
    );
    Ok(l)
}

/// The four corners' interaction matrices stacked (two rows per corner, in order).
pub fn interaction_matrix(features: &IbvsFeatures) -> Result<InteractionMatrix, VisionError> {
    let mut l = InteractionMatrix::zeros();
    for k in 0..4 {
        let lk = point_interaction_matrix(&features.normalised[k], features.depth_m[k])?;
        l.fixed_view_mut::<2, 6>(2 * k, 0).copy_from(&lk);
    }
    Ok(l)
}

/// `L^+ = (L^T L)^-1 L^T` and `L`'s condition number (the square root of the ratio of `L^T L`'s
/// extreme eigenvalues), refused above [`MAX_INTERACTION_CONDITION`].
pub fn pseudo_inverse(l: &InteractionMatrix) -> Result<(SMatrix<f64, 6, 8>, f64), VisionError> {
    let singular = |condition| {
        invalid(
            "interaction_matrix",
            condition,
            "a condition number below 1e6: distinct corners seen from the front (and, for \
             the mean matrix, not a quarter turn about the axis from the goal)",
        )
    };
    if l.iter().any(|c| !c.is_finite()) {
        return Err(singular(f64::NAN));
    }
    let ltl = l.transpose() * l;
    let eigen = ltl.symmetric_eigenvalues();
    let (min, max) = (eigen.min(), eigen.max());
    let condition = if min > 0.0 {
        (max / min).sqrt()
    } else {
        f64::INFINITY
    };
    if !(condition.is_finite() && condition <= MAX_INTERACTION_CONDITION) {
        return Err(singular(condition));
    }
    let cholesky = ltl.cholesky().ok_or_else(|| singular(condition))?;
    Ok((cholesky.solve(&l.transpose()), condition))
}

/// One IBVS step: `v_c = -gain L^+ (s - s*)` with the interaction matrix of `choice`.
/// `gain_per_s` is the law's `lambda` (1/s, the image error's exponential decay rate where `L`
/// is exact).
pub fn ibvs_control(
    goal: &IbvsGoal,
    current: &IbvsFeatures,
    choice: InteractionChoice,
    gain_per_s: f64,
) -> Result<IbvsCommand, VisionError> {
    check_gain(gain_per_s)?;
    current.validate()?;
    goal.features.validate()?;
    let mut error = SVector::<f64, 8>::zeros();
    let (mut sum_px, mut max_px) = (0.0f64, 0.0f64);
    for k in 0..4 {
        let e = current.normalised[k] - goal.features.normalised[k];
        error[2 * k] = e.x;
        error[2 * k + 1] = e.y;
        let d = (current.pixels_px[k] - goal.features.pixels_px[k]).norm();
        sum_px += d;
        max_px = max_px.max(d);
    }
    let l = match choice {
        InteractionChoice::Current => interaction_matrix(current)?,
        InteractionChoice::Desired => interaction_matrix(&goal.features)?,
        InteractionChoice::Mean => {
            (interaction_matrix(current)? + interaction_matrix(&goal.features)?) * 0.5
        }
    };
    let (l_plus, condition) = pseudo_inverse(&l)?;
    let twist = Twist::from_vector(&(l_plus * error * -gain_per_s));
    Ok(IbvsCommand {
        twist,
        error,
        mean_error_px: sum_px / 4.0,
        max_error_px: max_px,
        condition,
    })
}

/// Which of C&H's two PBVS error definitions ([module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PbvsFormulation {
    /// `s = (c*t_c, theta u)`: the camera's origin moves on a straight line.
    CameraStraightLine,
    /// `s = (c t_o, theta u)`: the tag's origin moves on a straight line in the camera frame,
    /// so it stays in the image if its start and goal are.
    TargetStraightLine,
}

/// One PBVS step's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PbvsCommand {
    /// The camera's twist, in the camera frame.
    pub twist: Twist,
    /// The formulation's error `e = s - s*`: translation (m) then `theta u` (rad).
    pub error: SVector<f64, 6>,
    /// The distance of the camera from its goal, `|c*t_c|` (m).
    pub translation_error_m: f64,
    /// The angle between the camera's orientation and its goal's (rad).
    pub rotation_error_rad: f64,
}

/// One PBVS step from the current tag pose `camera_from_tag` (`c T_o`) to the desired one
/// `desired_camera_from_tag` (`c* T_o`), with `gain_per_s` the law's `lambda` (1/s).
pub fn pbvs_control(
    camera_from_tag: &Pose,
    desired_camera_from_tag: &Pose,
    formulation: PbvsFormulation,
    gain_per_s: f64,
) -> Result<PbvsCommand, VisionError> {
    check_gain(gain_per_s)?;
    check_pose("camera_from_tag", camera_from_tag)?;
    check_pose("desired_camera_from_tag", desired_camera_from_tag)?;
    // c*T_c = c*T_o o T_c.
    let goal_from_camera = desired_camera_from_tag * camera_from_tag.inverse();
    let rotation = goal_from_camera.rotation;
    let translation = goal_from_camera.translation.vector;
    let theta_u = rotation_vector(&rotation);
    let omega = theta_u * -gain_per_s;
    let (linear, error_t) = match formulation {
        PbvsFormulation::CameraStraightLine => {
            (rotation.inverse() * translation * -gain_per_s, translation)
        }
        PbvsFormulation::TargetStraightLine => {
            let tag_now = camera_from_tag.translation.vector;
            let tag_goal = desired_camera_from_tag.translation.vector;
            let e = tag_now - tag_goal;
            // The tag's origin, fixed in the world, moves in the camera frame as
            // -v + c t_o x omega; this v cancels the rotation's share and leaves -lambda e.
            (((-e) + tag_now.cross(&theta_u)) * -gain_per_s, e)
        }
    };
    let mut error = SVector::<f64, 6>::zeros();
    error.fixed_rows_mut::<3>(0).copy_from(&error_t);
    error.fixed_rows_mut::<3>(3).copy_from(&theta_u);
    Ok(PbvsCommand {
        twist: Twist::new(linear, omega),
        error,
        translation_error_m: translation.norm(),
        rotation_error_rad: rotation_angle(&rotation),
    })
}

/// The tag's pose in the camera frame of now from a detection of an earlier exposure:
/// `camera_now_from_tag = camera_then_from_camera_now^-1 camera_then_from_tag`, with
/// `camera_then_from_camera_now` from the arm's kinematics (the joint angles measured at the
/// exposure's stamp and now).
pub fn predict_camera_from_tag(
    camera_then_from_tag: &Pose,
    camera_then_from_camera_now: &Pose,
) -> Result<Pose, VisionError> {
    check_pose("camera_then_from_tag", camera_then_from_tag)?;
    check_pose("camera_then_from_camera_now", camera_then_from_camera_now)?;
    Ok(camera_then_from_camera_now.inverse() * camera_then_from_tag)
}

/// The IBVS features of now from a detection of an earlier exposure: the corners' points in
/// the camera frame of the exposure (from its pose estimate `camera_then_from_tag`),
/// re-expressed in the camera frame of now and projected. The features' pixels are the camera
/// model's projections.
pub fn predict_ibvs_features(
    camera: &PinholeCamera,
    tag_corners_m: &[Vector2<f64>; 4],
    camera_then_from_tag: &Pose,
    camera_then_from_camera_now: &Pose,
) -> Result<IbvsFeatures, VisionError> {
    let camera_now_from_tag =
        predict_camera_from_tag(camera_then_from_tag, camera_then_from_camera_now)?;
    IbvsFeatures::from_pose(camera, tag_corners_m, &camera_now_from_tag)
}

/// The tool point's twist in base axes (what the arm's stream takes) from the camera's twist
/// in the camera frame, for a camera on the flange (`flange_from_camera`, from the hand-eye
/// calibration) and the tool point at `tool_in_flange_m` in the flange frame. The camera and
/// the tool point are one rigid body:
///
/// `omega_base = R_base_camera omega_c`,
/// `v_tool_base = R_base_camera v_c + omega_base x (p_tool - p_camera)` (positions in base).
pub fn camera_twist_to_tool_base(
    camera_twist: &Twist,
    base_from_flange: &Pose,
    flange_from_camera: &Pose,
    tool_in_flange_m: &Vector3<f64>,
) -> Result<Twist, VisionError> {
    if !camera_twist.is_finite() {
        return Err(invalid("camera_twist", f64::NAN, "a finite twist"));
    }
    check_pose("base_from_flange", base_from_flange)?;
    check_pose("flange_from_camera", flange_from_camera)?;
    if tool_in_flange_m.iter().any(|c| !c.is_finite()) {
        return Err(invalid("tool_in_flange_m", f64::NAN, "a finite point (m)"));
    }
    let base_from_camera = base_from_flange * flange_from_camera;
    let rotation = base_from_camera.rotation;
    let omega_base = rotation * camera_twist.angular_rad_s;
    let p_tool = base_from_flange * Point3::from(*tool_in_flange_m);
    let p_camera = Point3::from(base_from_camera.translation.vector);
    let v_tool = rotation * camera_twist.linear_m_s + omega_base.cross(&(p_tool - p_camera));
    Ok(Twist::new(v_tool, omega_base))
}

/// `twist` scaled down, as a whole so that its direction is kept, until its linear part is
/// within `max_linear_m_s` and its angular part within `max_angular_rad_s`; unchanged if it
/// already is.
pub fn saturate_twist(
    twist: &Twist,
    max_linear_m_s: f64,
    max_angular_rad_s: f64,
) -> Result<Twist, VisionError> {
    if !twist.is_finite() {
        return Err(invalid("twist", f64::NAN, "a finite twist"));
    }
    for (field, limit) in [
        ("max_linear_m_s", max_linear_m_s),
        ("max_angular_rad_s", max_angular_rad_s),
    ] {
        if !(limit.is_finite() && limit >= 0.0) {
            return Err(invalid(field, limit, "a finite speed, 0 or more"));
        }
    }
    let (linear, angular) = (twist.linear_m_s.norm(), twist.angular_rad_s.norm());
    let mut scale = 1.0f64;
    if linear > max_linear_m_s {
        scale = scale.min(max_linear_m_s / linear);
    }
    if angular > max_angular_rad_s {
        scale = scale.min(max_angular_rad_s / angular);
    }
    Ok(Twist::new(
        twist.linear_m_s * scale,
        twist.angular_rad_s * scale,
    ))
}

fn invalid(field: &'static str, value: f64, expected: &'static str) -> VisionError {
    VisionError::Invalid {
        field,
        value,
        expected,
    }
}

fn is_finite2(v: &Vector2<f64>) -> bool {
    v.x.is_finite() && v.y.is_finite()
}

fn check_gain(gain_per_s: f64) -> Result<(), VisionError> {
    if gain_per_s.is_finite() && gain_per_s >= 0.0 {
        Ok(())
    } else {
        Err(invalid(
            "gain_per_s",
            gain_per_s,
            "a finite gain, 0 or more (1/s)",
        ))
    }
}

fn check_camera(camera: &PinholeCamera) -> Result<(), VisionError> {
    camera.validate().map_err(|e| VisionError::Invalid {
        field: e.field,
        value: e.value,
        expected: e.expected,
    })
}

fn check_corners_m(corners: &[Vector2<f64>; 4]) -> Result<(), VisionError> {
    if corners.iter().any(|c| !is_finite2(c)) {
        return Err(invalid(
            "tag_corners_m",
            f64::NAN,
            "four finite corners (m)",
        ));
    }
    Ok(())
}

/// A pose whose translation and rotation are finite and whose rotation is one (orthonormal,
/// determinant 1, to 1e-6): the laws' formulas assume it.
fn check_pose(field: &'static str, pose: &Pose) -> Result<(), VisionError> {
    let r: &Matrix3<f64> = pose.rotation.matrix();
    if pose
        .translation
        .vector
        .iter()
        .chain(r.iter())
        .any(|c| !c.is_finite())
    {
        return Err(invalid(field, f64::NAN, "a finite pose"));
    }
    let off = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if off > 1e-6 || (det - 1.0).abs() > 1e-6 {
        return Err(invalid(
            field,
            off.max((det - 1.0).abs()),
            "a rotation (orthonormal)",
        ));
    }
    Ok(())
}

/// The area of the quadrilateral through the corners in order (shoelace), its absolute value:
/// the image's orientation of the tag does not matter.
fn quad_area(c: &[Vector2<f64>; 4]) -> f64 {
    let mut twice = 0.0;
    for k in 0..4 {
        let (a, b) = (c[k], c[(k + 1) % 4]);
        twice += a.x * b.y - b.x * a.y;
    }
    (twice / 2.0).abs()
}
