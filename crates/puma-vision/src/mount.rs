//! Where a camera is: on the flange behind a hand-eye transform (eye-in-hand, the camera named
//! `hand`) or fixed in the world (eye-to-hand, the camera named `fixed`).

use nalgebra::{Rotation3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::VisionError;
use puma_model::Pose;

/// A camera's mount: the pose of its optical frame (OpenCV's: x right, y down, z along the
/// optical axis).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMount {
    /// On the flange: the camera frame in the flange frame (the hand-eye transform).
    EyeInHand {
        /// The camera frame in the flange frame.
        flange_from_camera: Pose,
    },
    /// Fixed in the world: the camera frame in the arm's base frame.
    EyeToHand {
        /// The camera frame in the base frame.
        base_from_camera: Pose,
    },
}

/// Which kind of mount, for messages and files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MountKind {
    /// On the flange.
    EyeInHand,
    /// Fixed in the world.
    EyeToHand,
}

impl CameraMount {
    /// The nominal eye-in-hand mount: the camera beside the tool, 70 mm off the flange's axis
    /// along its x and 30 mm forward of the flange face, its optical axis parallel to the
    /// flange's z (the tool's approach), so a tool pointing down looks down. Assumed figures of
    /// a small bracket, to be replaced by a hand-eye calibration.
    pub fn nominal_hand() -> Self {
        Self::EyeInHand {
            flange_from_camera: Pose::from_parts(
                Translation3::new(0.07, 0.0, 0.03),
                Rotation3::identity(),
            ),
        }
    }

    /// The nominal eye-to-hand mount: on a post at the far side of the table, 0.95 m out along
    /// the base's x, 0.75 m up, looking at the default tag's place (0.50, 0.20, 0.372 m) from
    /// about 0.6 m.
    pub fn nominal_fixed() -> Self {
        Self::EyeToHand {
            base_from_camera: look_at(
                &Vector3::new(0.95, 0.20, 0.75),
                &Vector3::new(0.50, 0.20, 0.372),
            )
            .expect("the nominal fixed camera looks at a point away from it, not straight down"),
        }
    }

    /// The kind of mount.
    pub fn kind(&self) -> MountKind {
        match self {
            Self::EyeInHand { .. } => MountKind::EyeInHand,
            Self::EyeToHand { .. } => MountKind::EyeToHand,
        }
    }

    /// The camera frame in the base frame with the flange at `base_from_flange`.
    pub fn base_from_camera(&self, base_from_flange: &Pose) -> Pose {
        match self {
            Self::EyeInHand { flange_from_camera } => base_from_flange * flange_from_camera,
            Self::EyeToHand { base_from_camera } => *base_from_camera,
        }
    }

    /// The mount moved by `delta` in its own frame (the camera frame): `mount * delta`.
    pub fn moved_by(&self, delta: &Pose) -> Self {
        match self {
            Self::EyeInHand { flange_from_camera } => Self::EyeInHand {
                flange_from_camera: flange_from_camera * delta,
            },
            Self::EyeToHand { base_from_camera } => Self::EyeToHand {
                base_from_camera: base_from_camera * delta,
            },
        }
    }

    /// The mount's own pose (flange-from-camera or base-from-camera).
    pub fn pose(&self) -> &Pose {
        match self {
            Self::EyeInHand { flange_from_camera } => flange_from_camera,
            Self::EyeToHand { base_from_camera } => base_from_camera,
        }
    }
}

/// The camera frame at `eye` (base frame, m) whose optical axis points at `target`, with the
/// image's "down" (y) as close to the world's down as the view allows: how a camera on a post
/// is aimed. Fails when the target is the eye itself or straight below or above it (the
/// image's roll is then undefined).
pub fn look_at(eye: &Vector3<f64>, target: &Vector3<f64>) -> Result<Pose, VisionError> {
    let ahead = target - eye;
    let distance = ahead.norm();
    if !(distance.is_finite() && distance > 1e-6) {
        return Err(VisionError::Invalid {
            field: "target",
            value: distance,
            expected: "a point away from the eye (m)",
        });
    }
    let z = ahead / distance;
    let down = Vector3::new(0.0, 0.0, -1.0);
    let y = down - z * down.dot(&z);
    if y.norm() < 1e-6 {
        return Err(VisionError::Invalid {
            field: "target",
            value: z.z,
            expected: "not straight above or below the eye",
        });
    }
    let y = y.normalize();
    let x = y.cross(&z);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Ok(Pose::from_parts(Translation3::from(*eye), r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn look_at_puts_the_target_on_the_optical_axis_with_the_image_upright() {
        let eye = Vector3::new(0.95, 0.20, 0.75);
        let target = Vector3::new(0.50, 0.20, 0.372);
        let pose = look_at(&eye, &target).unwrap();
        let in_camera = pose.inverse() * Point3::from(target);
        assert!(in_camera.x.abs() < 1e-12 && in_camera.y.abs() < 1e-12);
        assert!((in_camera.z - (target - eye).norm()).abs() < 1e-12);
        // A point above the target is up in the image (negative y).
        let above = pose.inverse() * Point3::new(0.50, 0.20, 0.45);
        assert!(above.y < 0.0);
        assert!((pose.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
        assert!(look_at(&eye, &eye).is_err());
        assert!(look_at(&eye, &(eye - Vector3::new(0.0, 0.0, 1.0))).is_err());
    }
}
