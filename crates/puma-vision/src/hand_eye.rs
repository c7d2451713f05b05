//! Hand-eye calibration: where the camera is on the arm (eye-in-hand), or where the fixed
//! camera is in the arm's base frame (eye-to-hand), from stations at which the arm's forward
//! kinematics and the tag's pose seen by the camera are both recorded.
//!
//! Eye-in-hand: the camera rides on the flange, the tag is fixed in the world. At station `i`
//! with `F_i` = `base_from_flange_i` and `C_i` = `camera_from_tag_i`, the tag's pose in the base
//! frame is `F_i X C_i` whatever the station, `X` = `flange_from_camera`. Equating two stations,
//! `F_i X C_i = F_j X C_j`, gives `A X = X B` with the flange's motion
//! `A = F_i^-1 F_j` and the camera's `B = C_i C_j^-1`.
//!
//! Eye-to-hand: the camera is fixed in the world, the tag rides on the flange. The base-frame
//! pose of the camera is `Y = F_i Z C_i^-1` whatever the station, `Z` = `flange_from_tag`:
//! the same chain as above with `C_i^-1` (`tag_from_camera_i`) in place of `C_i`, so the same
//! solver gives `Z` (in place of `X`) and `Y` (in place of the tag's base-frame pose); its
//! motions are `A = F_i^-1 F_j` and `B = C_i^-1 C_j`, with `A Z = Z B`.
//!
//! The solver, for the chain `P_i X Q_i = W` (W fixed, unknown), is Park and Martin's (F. C.
//! Park, B. J. Martin, "Robot sensor calibration: solving AX = XB on the Euclidean group", IEEE
//! Transactions on Robotics and Automation 10(5), 1994, pp. 717-721):
//!
//! * rotation: `R_A = R_X R_B R_X^T`, so the log maps (rotation vectors) satisfy
//!   `alpha = R_X beta`; with `M = sum beta alpha^T` the least-squares rotation is
//!   `R_X = (M^T M)^(-1/2) M^T`. With the SVD `M^T = U S V^T` that is `U V^T`, computed here as
//!   `U diag(1, 1, det(U V^T)) V^T` (the nearest proper rotation, Kabsch's form) so that a
//!   reflection never comes out, and so that motions about only two distinct axes (rank 2 `M`,
//!   where `(M^T M)^(-1/2)` does not exist but the rotation is still determined) are solved too;
//! * translation: Park and Martin's `(R_A - I) t_X = R_X t_B - t_A` over the pairs, with two
//!   changes that leave its solution on exact data as it is. Its `t_B = t_Ci - R_B t_Cj` holds
//!   the camera's measured `R_B`, so the camera's rotation noise enters multiplied by the tag's
//!   distance (0.1 deg at 0.4 m: 0.7 mm a pair, the largest error of the calibration in the
//!   tests). `R_X R_B` is replaced by `R_A R_X` (the rotation part of `A X = X B`, with the
//!   arm's precise `R_A`), and the equation multiplied by `R_Fi` into the base frame: it then
//!   reads `d_i = d_j` with `d_i = t_Fi + R_Fi (t_X + R_X t_Ci)` the tag's position seen from
//!   station `i`, and over all pairs `sum_(i<j) |d_i - d_j|^2 = N sum_i |d_i - d_mean|^2`: the
//!   spread of the tag's position over the stations, linear in `t_X` and solved by 3 x 3 normal
//!   equations (`(R_Fi - R_F,mean) t_X = -(g_i - g_mean)`, `g_i = t_Fi + R_Fi R_X t_Ci`), `t_W`
//!   the mean of the `d_i`. Eye-to-hand, the tag's position in the base frame two ways,
//!   `t_Fi + R_Fi t_Z = t_Y + R_Y t_Ci` (`R_Y` from the rotations), likewise holds only the
//!   camera's translation noise, where `C_i^-1`'s translation would carry its rotation noise
//!   times the camera's distance;
//! * `W`'s rotation: the chordal L2 mean of `R_Pi R_X R_Qi` over the stations (the sum of the
//!   rotation matrices projected onto SO(3) by SVD).
//!
//! The motions are all station pairs `i < j`, not only consecutive ones: the result then does
//! not depend on the order the stations were visited in (exactly for the translation, to
//! rounding for the rotation: a pair taken the other way round gives `-alpha`, `-beta` and the
//! same term of `M`), and the widely separated pairs (the large rotations, whose axes the noise
//! disturbs least) take part even when neighbouring stations are close. The cost is
//! `N (N - 1) / 2` pairs: 45 for 10 stations, 4950 for 100.
//!
//! Which pairs are used, and what is refused: a pair whose flange motion turns by less than
//! [`MIN_PAIR_ROTATION_DEG`] carries an axis the noise dominates, and one beyond
//! [`MAX_PAIR_ROTATION_DEG`] a log map whose sign the noise can flip (near 180 deg, `theta k` and
//! `-theta k` are the same rotation); both are left out. The rotation is observable only if the
//! motions turn about at least two distinct axes: the spread of their axes is measured from the
//! singular values of `M` (for two equal rotations whose axes are `phi` apart they are
//! `1 + cos phi` and `1 - cos phi` times the same factor, so `phi = 2 atan(sqrt(s2 / s1))`), and
//! a spread below [`MIN_AXIS_SPREAD_DEG`] is refused; the translation along a single axis is
//! unobservable for the same reason, so the same test covers it.

use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};
use serde::Serialize;

use crate::VisionError;
use puma_model::rotation::{angle_between, rotation_angle, rotation_vector};
use puma_model::Pose;

pub mod refine;
pub mod stations;

/// The fewest stations the solver takes: two give one motion, whose axis leaves the rotation
/// about it undetermined; three give three motions about (in general) distinct axes.
pub const MIN_STATIONS: usize = 3;

/// A pair of stations whose flange motion turns by less than this (deg) is not used: its axis
/// is mostly noise.
pub const MIN_PAIR_ROTATION_DEG: f64 = 2.0;

/// A pair of stations whose flange motion turns by more than this (deg) is not used: near 180
/// deg the noise can flip the sign of the motion's log map and with it the pair's contribution.
pub const MAX_PAIR_ROTATION_DEG: f64 = 170.0;

/// The motions' rotation axes must spread over at least this angle (deg), measured from `M`'s
/// singular values (see the module's documentation); below it the rotation about their common
/// axis, and the translation along it, are not observable.
pub const MIN_AXIS_SPREAD_DEG: f64 = 5.0;

/// A rotation matrix in the input further than this (Frobenius norm of `R^T R - I`) from an
/// orthonormal one is refused: an unchecked matrix that is not a rotation would corrupt the log
/// maps without any other sign.
const ORTHONORMAL_TOLERANCE: f64 = 1e-6;

/// One station: the arm at rest, its forward kinematics and the tag's pose from the camera's
/// frame recorded together.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEyeStation {
    /// The flange in the base frame (the forward kinematics at the station's joint angles).
    pub base_from_flange: Pose,
    /// The tag in the camera frame (from [`crate::estimate_tag_pose`] or another estimator).
    pub camera_from_tag: Pose,
}

/// How far one station's own value of the fixed frame (the tag's pose in the base frame for
/// eye-in-hand, the camera's for eye-to-hand) is from the stations' mean.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StationResidual {
    /// The station's index in the input (from 0).
    pub station: usize,
    /// The distance between the station's origin of the fixed frame and the mean's (mm).
    pub translation_mm: f64,
    /// The angle between the station's orientation of the fixed frame and the mean's (deg).
    pub rotation_deg: f64,
}

/// How well the solution satisfies `A X = X B` for one pair of stations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairResidual {
    /// The pair's first station (`i`).
    pub first_station: usize,
    /// The pair's second station (`j > i`).
    pub second_station: usize,
    /// The angle the flange turns by between the two stations (deg): how much the pair tells.
    pub flange_rotation_deg: f64,
    /// The distance between the origins of `A X` and `X B` (mm).
    pub translation_mm: f64,
    /// The angle between the orientations of `A X` and `X B` (deg).
    pub rotation_deg: f64,
}

/// How consistent the stations are with the solution: the spread of the fixed frame over the
/// stations (what a user sees: a tag found at different places from different stations) and
/// the `A X = X B` residual of each pair used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HandEyeResiduals {
    /// Every station's distance from the mean fixed frame, in the input's order.
    pub stations: Vec<StationResidual>,
    /// Every pair used, in order of `(first_station, second_station)`.
    pub pairs: Vec<PairResidual>,
    /// The number of station pairs used.
    pub pairs_used: usize,
    /// The number of station pairs left out: their flange motion turned by less than
    /// [`MIN_PAIR_ROTATION_DEG`] or more than [`MAX_PAIR_ROTATION_DEG`].
    pub pairs_skipped: usize,
    /// The spread of the used motions' rotation axes (deg), see [`MIN_AXIS_SPREAD_DEG`].
    pub axis_spread_deg: f64,
    /// RMS over the stations of [`StationResidual::translation_mm`] (mm).
    pub rms_station_translation_mm: f64,
    /// RMS over the stations of [`StationResidual::rotation_deg`] (deg).
    pub rms_station_rotation_deg: f64,
    /// The largest [`StationResidual::translation_mm`] (mm).
    pub max_station_translation_mm: f64,
    /// The largest [`StationResidual::rotation_deg`] (deg).
    pub max_station_rotation_deg: f64,
    /// RMS over the pairs used of [`PairResidual::translation_mm`] (mm).
    pub rms_pair_translation_mm: f64,
    /// RMS over the pairs used of [`PairResidual::rotation_deg`] (deg).
    pub rms_pair_rotation_deg: f64,
    /// The largest [`PairResidual::translation_mm`] (mm).
    pub max_pair_translation_mm: f64,
    /// The largest [`PairResidual::rotation_deg`] (deg).
    pub max_pair_rotation_deg: f64,
}

/// The eye-in-hand calibration: the camera on the flange, the tag fixed in the world.
#[derive(Debug, Clone, PartialEq)]
pub struct HandEyeSolution {
    /// The camera's frame in the flange frame (`X`).
    pub flange_from_camera: Pose,
    /// The tag's frame in the base frame, the mean over the stations.
    pub base_from_tag: Pose,
    /// The consistency figures; the stations' spread is that of `base_from_tag`.
    pub residuals: HandEyeResiduals,
}

/// The eye-to-hand calibration: the camera fixed in the world, the tag on the flange.
#[derive(Debug, Clone, PartialEq)]
pub struct EyeToHandSolution {
    /// The camera's frame in the base frame, the mean over the stations.
    pub base_from_camera: Pose,
    /// The tag's frame in the flange frame.
    pub flange_from_tag: Pose,
    /// The consistency figures; the stations' spread is that of `base_from_camera`, and the
    /// pairs' residuals are those of `A Z = Z B` with `A = F_i^-1 F_j`, `B = C_i^-1 C_j`.
    pub residuals: HandEyeResiduals,
}

/// Solves the eye-in-hand calibration (Park and Martin 1994, see the module's documentation):
/// `flange_from_camera` and the tag's pose in the base frame from at least [`MIN_STATIONS`]
/// stations whose flange orientations differ about at least two distinct axes.
///
/// Refused with [`VisionError::Degenerate`], the message saying what and how many: fewer than
/// [`MIN_STATIONS`] stations; a pose that is not finite or whose rotation is not orthonormal
/// (naming the station); no pair of stations whose flange turns by between
/// [`MIN_PAIR_ROTATION_DEG`] and [`MAX_PAIR_ROTATION_DEG`]; motions whose axes spread over less
/// than [`MIN_AXIS_SPREAD_DEG`].
pub fn solve_eye_in_hand(stations: &[HandEyeStation]) -> Result<HandEyeSolution, VisionError> {
    let chain = solve_chain(stations, Setup::EyeInHand)?;
    Ok(HandEyeSolution {
        flange_from_camera: chain.x,
        base_from_tag: chain.w,
        residuals: chain.residuals,
    })
}

/// Solves the eye-to-hand calibration: `base_from_camera` and `flange_from_tag` from at least
/// [`MIN_STATIONS`] stations, the camera fixed and the tag rigidly on the flange.
///
/// `F_i Z C_i^-1 = Y` at every station (`F_i` = `base_from_flange_i`, `C_i` =
/// `camera_from_tag_i`, `Z` = `flange_from_tag`, `Y` = `base_from_camera`): the eye-in-hand
/// chain with `C_i^-1` for `C_i`: `R_Z` from `A Z = Z B` with `A = F_i^-1 F_j`,
/// `B = C_i^-1 C_j`, `R_Y` the chordal mean of `R_Fi R_Z R_Ci^T`, and the translations by
/// least squares on the tag's position in the base frame reached both ways,
/// `t_Fi + R_Fi t_Z = t_Y + R_Y t_Ci` (which keeps the camera's rotation noise, times its
/// distance, out of them). Refused as [`solve_eye_in_hand`] is.
pub fn solve_eye_to_hand(stations: &[HandEyeStation]) -> Result<EyeToHandSolution, VisionError> {
    let chain = solve_chain(stations, Setup::EyeToHand)?;
    Ok(EyeToHandSolution {
        base_from_camera: chain.w,
        flange_from_tag: chain.x,
        residuals: chain.residuals,
    })
}

/// The solution of `P_i X Q_i = W`.
struct Chain {
    x: Pose,
    w: Pose,
    residuals: HandEyeResiduals,
}

fn degenerate(message: String) -> VisionError {
    VisionError::Degenerate(message)
}

/// Enough stations, each pose finite and a rotation.
fn check_stations(stations: &[HandEyeStation]) -> Result<(), VisionError> {
    if stations.len() < MIN_STATIONS {
        return Err(degenerate(format!(
            "hand-eye calibration needs at least {MIN_STATIONS} stations, got {}",
            stations.len()
        )));
    }
    for (k, s) in stations.iter().enumerate() {
        for (name, pose) in [
            ("base_from_flange", &s.base_from_flange),
            ("camera_from_tag", &s.camera_from_tag),
        ] {
            let r = pose.rotation.matrix();
            let t = &pose.translation.vector;
            if r.iter().chain(t.iter()).any(|v| !v.is_finite()) {
                return Err(degenerate(format!("station {k}: {name} is not finite")));
            }
            let off = (r.transpose() * r - Matrix3::identity()).norm();
            if off > ORTHONORMAL_TOLERANCE || r.determinant() <= 0.0 {
                return Err(degenerate(format!(
                    "station {k}: {name}'s rotation is not a rotation (|R^T R - I| = {off:.1e}, \
                     det = {:.6})",
                    r.determinant()
                )));
            }
        }
    }
    Ok(())
}

/// The proper rotation nearest `m` in the Frobenius norm (`U diag(1, 1, det(U V^T)) V^T` of
/// `m = U S V^T`), and `m`'s singular values in decreasing order. `None` if the SVD does not
/// converge (not seen for finite input) or the result is not a rotation to 1e-9.
fn nearest_rotation(m: &Matrix3<f64>) -> Option<(Rotation3<f64>, [f64; 3])> {
    let svd = m.try_svd(true, true, f64::EPSILON, 1000)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    let s = svd.singular_values;
    // The smallest singular value's direction is the one flipped if U V^T is a reflection: the
    // flip costs the least there.
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| s[b].total_cmp(&s[a]));
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(order[2], order[2])] = -1.0;
    }
    let r = u * d * v_t;
    let off = (r.transpose() * r - Matrix3::identity()).norm();
    if off.is_nan() || off >= 1e-9 || r.determinant() <= 0.0 {
        return None;
    }
    Some((
        Rotation3::from_matrix_unchecked(r),
        [s[order[0]], s[order[1]], s[order[2]]],
    ))
}

/// One pair's motions, `A = P_i^-1 P_j` and `B = Q_i Q_j^-1`.
struct Motion {
    i: usize,
    j: usize,
    a: Pose,
    b: Pose,
    a_rotation_deg: f64,
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

fn max(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(0.0, f64::max)
}

/// Which of the two calibrations.
#[derive(Clone, Copy)]
enum Setup {
    /// `F_i X C_i = W`: the camera on the flange, the tag fixed.
    EyeInHand,
    /// `F_i Z C_i^-1 = Y`: the camera fixed, the tag on the flange.
    EyeToHand,
}

/// The solution of the chain `P_i X Q_i = W` for `X` and `W` (`P_i = F_i`, `Q_i = C_i` or
/// `C_i^-1` by `setup`); the stations checked, at least [`MIN_STATIONS`] of them.
fn solve_chain(stations: &[HandEyeStation], setup: Setup) -> Result<Chain, VisionError> {
    check_stations(stations)?;
    let p: Vec<Pose> = stations.iter().map(|s| s.base_from_flange).collect();
    let q: Vec<Pose> = stations
        .iter()
        .map(|s| match setup {
            Setup::EyeInHand => s.camera_from_tag,
            Setup::EyeToHand => s.camera_from_tag.inverse(),
        })
        .collect();
    let n = p.len();
    let band = MIN_PAIR_ROTATION_DEG..=MAX_PAIR_ROTATION_DEG;
    let mut motions = Vec::new();
    let mut skipped = 0usize;
    let mut largest_deg = 0.0f64;
    for i in 0..n {
        for j in i + 1..n {
            let a = p[i].inverse() * p[j];
            let b = q[i] * q[j].inverse();
            let a_deg = rotation_angle(&a.rotation).to_degrees();
            let b_deg = rotation_angle(&b.rotation).to_degrees();
            largest_deg = largest_deg.max(a_deg);
            // Both sides' angles in the band: A's is the arm's (the precise one), B's the
            // camera's, and a log map near 180 deg is as ambiguous on either side.
            if band.contains(&a_deg) && band.contains(&b_deg) {
                motions.push(Motion {
                    i,
                    j,
                    a,
                    b,
                    a_rotation_deg: a_deg,
                });
            } else {
                skipped += 1;
            }
        }
    }
    if motions.is_empty() {
        return Err(degenerate(format!(
            "none of the {skipped} pairs of the {n} stations turns the flange by between \
             {MIN_PAIR_ROTATION_DEG} and {MAX_PAIR_ROTATION_DEG} deg (largest {largest_deg:.2} \
             deg): turn the wrist more between stations"
        )));
    }

    // The rotation: M^T = sum alpha beta^T, R_X its nearest rotation.
    let mut m_t = Matrix3::zeros();
    for motion in &motions {
        let alpha = rotation_vector(&motion.a.rotation);
        let beta = rotation_vector(&motion.b.rotation);
        m_t += alpha * beta.transpose();
    }
    let not_a_rotation = || {
        degenerate(format!(
            "the {} motions give no rotation (the SVD of M failed or is not a rotation)",
            motions.len()
        ))
    };
    let (r_x, s) = nearest_rotation(&m_t).ok_or_else(not_a_rotation)?;
    let axis_spread_deg = if s[0] > 0.0 {
        (2.0 * (s[1] / s[0]).max(0.0).sqrt().atan()).to_degrees()
    } else {
        0.0
    };
    if axis_spread_deg.is_nan() || axis_spread_deg < MIN_AXIS_SPREAD_DEG {
        return Err(degenerate(format!(
            "the {} usable motions of the {n} stations turn about nearly parallel axes (spread \
             {axis_spread_deg:.2} deg, at least {MIN_AXIS_SPREAD_DEG} deg needed): the rotation \
             about that axis and the translation along it are not observable; turn the wrist \
             about different axes between stations",
            motions.len()
        )));
    }

    // The fixed frame's orientation: the chordal L2 mean of the stations' own, R_P R_X R_Q.
    let sum_r: Matrix3<f64> = p
        .iter()
        .zip(&q)
        .map(|(p, q)| (p.rotation * r_x * q.rotation).into_inner())
        .sum();
    let (r_w, _) = nearest_rotation(&sum_r).ok_or_else(|| {
        degenerate(format!(
            "the {n} stations' orientations of the fixed frame have no mean (they cancel out)"
        ))
    })?;

    // The translations, from the stations (see the module's documentation): R_F t_U - t_V = r
    // at each, t_U the flange-side unknown, t_V the fixed frame's; centring eliminates t_V and
    // leaves 3 x 3 normal equations, well conditioned once the axis spread above is enough.
    let rows: Vec<(Matrix3<f64>, Vector3<f64>)> = stations
        .iter()
        .map(|s| {
            let r_f = *s.base_from_flange.rotation.matrix();
            let t_f = s.base_from_flange.translation.vector;
            let t_c = s.camera_from_tag.translation.vector;
            let r = match setup {
                Setup::EyeInHand => -(t_f + r_f * (r_x * t_c)),
                Setup::EyeToHand => r_w * t_c - t_f,
            };
            (r_f, r)
        })
        .collect();
    let mean_r_f = rows.iter().map(|(r_f, _)| r_f).sum::<Matrix3<f64>>() / n as f64;
    let mean_r = rows.iter().map(|(_, r)| r).sum::<Vector3<f64>>() / n as f64;
    let mut normal = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (r_f, r) in &rows {
        let c = r_f - mean_r_f;
        normal += c.transpose() * c;
        rhs += c.transpose() * (r - mean_r);
    }
    let t_u = normal
        .cholesky()
        .map(|c| c.solve(&rhs))
        .filter(|t| t.iter().all(|v| v.is_finite()))
        .ok_or_else(|| {
            degenerate(format!(
                "the {n} stations leave the translation undetermined (singular normal equations)"
            ))
        })?;
    let t_v = mean_r_f * t_u - mean_r;
    let x = Pose::from_parts(Translation3::from(t_u), r_x);
    let w = Pose::from_parts(Translation3::from(t_v), r_w);
    let w_each: Vec<Pose> = p.iter().zip(&q).map(|(p, q)| p * x * q).collect();

    let stations: Vec<StationResidual> = w_each
        .iter()
        .enumerate()
        .map(|(k, wk)| StationResidual {
            station: k,
            translation_mm: (wk.translation.vector - t_v).norm() * 1e3,
            rotation_deg: angle_between(&wk.rotation, &r_w).to_degrees(),
        })
        .collect();
    let pairs: Vec<PairResidual> = motions
        .iter()
        .map(|m| {
            let ax = m.a * x;
            let xb = x * m.b;
            PairResidual {
                first_station: m.i,
                second_station: m.j,
                flange_rotation_deg: m.a_rotation_deg,
                translation_mm: (ax.translation.vector - xb.translation.vector).norm() * 1e3,
                rotation_deg: angle_between(&ax.rotation, &xb.rotation).to_degrees(),
            }
        })
        .collect();
    let residuals = HandEyeResiduals {
        rms_station_translation_mm: rms(stations.iter().map(|s| s.translation_mm)),
        rms_station_rotation_deg: rms(stations.iter().map(|s| s.rotation_deg)),
        max_station_translation_mm: max(stations.iter().map(|s| s.translation_mm)),
        max_station_rotation_deg: max(stations.iter().map(|s| s.rotation_deg)),
        rms_pair_translation_mm: rms(pairs.iter().map(|p| p.translation_mm)),
        rms_pair_rotation_deg: rms(pairs.iter().map(|p| p.rotation_deg)),
        max_pair_translation_mm: max(pairs.iter().map(|p| p.translation_mm)),
        max_pair_rotation_deg: max(pairs.iter().map(|p| p.rotation_deg)),
        pairs_used: pairs.len(),
        pairs_skipped: skipped,
        axis_spread_deg,
        stations,
        pairs,
    };
    Ok(Chain { x, w, residuals })
}
