//! One arm, many descriptions: how a parameter set's joint angles and frames relate to the
//! reference set's, so that a named pose, a Cartesian knot or an encoder reading means the same
//! physical thing whichever set the controllers use.
//!
//! The **reference set** is the built-in `puma560` (Robotics Toolbox `DH.Puma560`, standard
//! DH). Every parameter file declares, per joint, `to_reference = { sign, offset_deg }`:
//!
//! ```text
//! q_ref = sign * q + offset        q = sign * (q_ref - offset)        (sign = +1 or -1)
//! ```
//!
//! and in `[reference_frames]` where its base frame (DH frame 0) and flange frame are in the
//! reference set's. Velocities and accelerations map with the sign alone, torques likewise
//! (`tau_ref = sign * tau`, the same power).
//!
//! Why the mapping goes to the reference set's angles rather than to the motors' encoder angles:
//! joint angles are what every file, pose and knot speaks in, and the reference set is the one
//! the project's I/O constants (`puma560_io.toml`: potentiometer fits, index phases, gear ratio
//! signs) are written against. A set then needs only its own difference to one convention, and
//! the I/O constants of the arm follow by the same formula
//! (`puma_hw::IoConfig::in_convention`), as a real arm's calibration constants would be
//! rewritten for a new joint convention.
//!
//! The frames: with `B` this set's base frame in the reference base frame and `F` this set's
//! flange frame in the reference flange frame (a rotation, same origin), the flange pose of the
//! same posture is `T_ref(q_ref) = B * T(q) * F^-1`, exactly where the two sets agree in
//! geometry (for the AKB set, up to its 1.3 mm longer forearm: `tests/integration/akb_vs_standard.rs`).

use nalgebra::{Rotation3, Vector6};

use crate::poses::NamedPose;
use crate::{JointVector, Model, Pose};

/// `Rz(yaw) Ry(pitch) Rx(roll)` from roll, pitch, yaw in degrees, with entries within 1e-15 of
/// 0 or +-1 made exact (a half turn written as 180 deg gives exactly -1, not -1 + 1e-16 and a
/// 1.2e-16 off-diagonal, so that structure tests on the mapped frames are exact).
pub(crate) fn rotation_rpy_deg(rpy_deg: [f64; 3]) -> Rotation3<f64> {
    let r = Rotation3::from_euler_angles(
        rpy_deg[0].to_radians(),
        rpy_deg[1].to_radians(),
        rpy_deg[2].to_radians(),
    );
    let mut m = *r.matrix();
    for v in m.iter_mut() {
        for target in [-1.0, 0.0, 1.0] {
            if (*v - target).abs() < 1e-15 {
                *v = target;
            }
        }
    }
    Rotation3::from_matrix_unchecked(m)
}

impl Model {
    /// The reference set's joint angles of this set's `q` (rad): `sign * q + offset`.
    #[inline]
    pub fn to_reference(&self, q: &JointVector) -> JointVector {
        self.reference_sign.component_mul(q) + self.reference_offset_rad
    }

    /// This set's joint angles of the reference set's `q_ref` (rad): `sign * (q_ref - offset)`.
    #[inline]
    pub fn from_reference(&self, q_ref: &JointVector) -> JointVector {
        self.reference_sign
            .component_mul(&(q_ref - self.reference_offset_rad))
    }

    /// Per joint, the `sign` of [`Model::to_reference`] (+1 or -1). Velocities, accelerations
    /// and torques map with it alone.
    pub fn reference_signs(&self) -> &JointVector {
        &self.reference_sign
    }

    /// Per joint, the `offset` of [`Model::to_reference`] (rad).
    pub fn reference_offsets_rad(&self) -> &JointVector {
        &self.reference_offset_rad
    }

    /// A named pose in this set's joint angles: the same physical posture in every set (READY
    /// is the arm straight up whatever the convention), defined once in the reference
    /// convention and mapped with [`Model::from_reference`]. Within the joint limits: the
    /// parameter file is refused otherwise.
    pub fn named_pose(&self, pose: NamedPose) -> JointVector {
        self.from_reference(&pose.reference_q())
    }

    /// This set's base frame (DH frame 0) in the reference set's base frame, as the parameter
    /// file's `[reference_frames] base` says.
    pub fn base_in_reference(&self) -> &Pose {
        &self.base_in_reference
    }

    /// This set's flange frame in the reference set's flange frame (a rotation about their
    /// common origin), as `[reference_frames] flange_rpy_deg` says.
    pub fn flange_in_reference(&self) -> &Rotation3<f64> {
        &self.flange_in_reference
    }

    /// The reference set's base frame in the frame [`Model::fk`] answers in (the world, through
    /// this model's base transform): `base * B^-1`. Cartesian inputs given "in the base frame"
    /// (knot files, jog axes, task goals) mean this frame, so that they mean the same physical
    /// place with any set.
    pub fn reference_base(&self) -> Pose {
        self.base * self.base_in_reference.inverse()
    }

    /// The pose [`Model::fk`] returns (without a tool transform) when the reference set's
    /// flange is at `reference_pose` in the reference base frame: `base * B^-1 * P * F`.
    /// For the built-in sets `model.fk(&model.from_reference(&q_ref))` equals this of the
    /// reference model's `fk(&q_ref)` to the sets' difference in geometry.
    pub fn pose_from_reference(&self, reference_pose: &Pose) -> Pose {
        let flange = Pose::from_parts(nalgebra::Translation3::identity(), self.flange_in_reference);
        self.reference_base() * reference_pose * flange
    }

    /// The inverse of [`Model::pose_from_reference`]: this model's flange pose (as `fk` returns
    /// it without a tool transform) as the reference set's flange in the reference base frame.
    pub fn pose_to_reference(&self, pose: &Pose) -> Pose {
        let flange = Pose::from_parts(
            nalgebra::Translation3::identity(),
            self.flange_in_reference.inverse(),
        );
        self.reference_base().inverse() * pose * flange
    }

    /// A twist `[v; w]` (m/s, rad/s) of the flange origin in the reference base axes, in the
    /// axes [`Model::fk`] answers in. Both parts only rotate: the flange origin is the same
    /// point in both sets.
    #[inline]
    pub fn twist_from_reference(&self, twist: &Vector6<f64>) -> Vector6<f64> {
        let r = self.reference_base().rotation;
        let v = r * twist.fixed_rows::<3>(0).into_owned();
        let w = r * twist.fixed_rows::<3>(3).into_owned();
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }
}
