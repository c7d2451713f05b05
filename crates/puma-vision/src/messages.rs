//! What a camera node publishes: what it saw in one frame, on
//! `puma/<arm>/sensors/camera/<name>/detections`, and the frame itself for viewers, on
//! `.../image`.
//!
//! Both carry the frame's number and its exposure's stamp on the arm's clock, so a client can
//! pair an image with its detections, run its own detector on the image and compare, or bring a
//! detection to now with the arm's motion since the stamp (as the vision tasks do). One type
//! for every side: the camera node writes it, the task node and the clients read it.

use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector2};
use puma_model::Pose;
use serde::{Deserialize, Serialize};

use crate::servo_controller::Sighting;
use crate::VisionError;

/// The messages' version.
pub const CAMERA_API_VERSION: u32 = 1;

/// The largest detections message accepted (bytes): a few hundred tags.
pub const MAX_DETECTIONS_BYTES: usize = 256 * 1024;

/// A pose in the camera frame (OpenCV's: x right, y down, z along the optical axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation as a unit quaternion, x, y, z, w.
    pub quaternion_xyzw: [f64; 4],
}

impl CameraPose {
    /// The message form of `pose`.
    pub fn from_pose(pose: &Pose) -> Self {
        let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
        let t = pose.translation.vector;
        Self {
            position_m: [t.x, t.y, t.z],
            quaternion_xyzw: [q.i, q.j, q.k, q.w],
        }
    }

    /// The pose, if its numbers are finite and the quaternion is of unit length within 1e-3
    /// (it is normalised).
    pub fn to_pose(&self) -> Result<Pose, VisionError> {
        let [x, y, z, w] = self.quaternion_xyzw;
        let norm = (x * x + y * y + z * z + w * w).sqrt();
        if self.position_m.iter().any(|v| !v.is_finite()) || !norm.is_finite() {
            return Err(VisionError::Message(format!(
                "pose {self:?}: every number must be finite"
            )));
        }
        if (norm - 1.0).abs() > 1e-3 {
            return Err(VisionError::Message(format!(
                "quaternion_xyzw {:?} has length {norm}: expected a unit quaternion",
                self.quaternion_xyzw
            )));
        }
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let [px, py, pz] = self.position_m;
        Ok(Pose::from_parts(
            Translation3::new(px, py, pz),
            q.to_rotation_matrix(),
        ))
    }
}

/// One tag seen in a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TagSeen {
    /// Its id (tag36h11).
    pub id: u16,
    /// The black square's corners (px; pixel centres at integers), in the tag's own order:
    /// bottom-left, bottom-right, top-right, top-left as printed.
    pub corners_px: [[f64; 2]; 4],
    /// The tag's frame in the camera frame, from the corners through the camera's intrinsics.
    pub pose_camera: CameraPose,
    /// RMS distance of the corners from where that pose projects them (px).
    pub reprojection_error_px: f64,
    /// A simulated camera only: the tag's true frame in the true camera frame at the stamp
    /// (the simulator's hidden lens and mount), for evaluations against the truth. Never used
    /// to control; absent from a real camera's messages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_pose_camera: Option<CameraPose>,
}

impl TagSeen {
    /// The corners as vectors (px).
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        self.corners_px.map(|[x, y]| Vector2::new(x, y))
    }
}

/// `puma/<arm>/sensors/camera/<name>/detections`: every frame, an empty `tags` when nothing
/// is seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionsMessage {
    /// [`CAMERA_API_VERSION`].
    pub version: u32,
    /// The frame's number.
    pub frame: u64,
    /// The centre of its exposure on the arm's clock (s).
    pub stamp_s: f64,
    /// The tags found.
    pub tags: Vec<TagSeen>,
}

impl DetectionsMessage {
    /// Parses and checks a message: its size, its version, finite numbers, unit quaternions.
    /// The error says what and where.
    pub fn parse(payload: &[u8]) -> Result<Self, VisionError> {
        if payload.len() > MAX_DETECTIONS_BYTES {
            return Err(VisionError::Message(format!(
                "{} bytes; a detections message is at most {MAX_DETECTIONS_BYTES}",
                payload.len()
            )));
        }
        let m: Self = serde_json::from_slice(payload)
            .map_err(|e| VisionError::Message(format!("not a detections message: {e}")))?;
        if m.version != CAMERA_API_VERSION {
            return Err(VisionError::Message(format!(
                "version {}: this node speaks version {CAMERA_API_VERSION}",
                m.version
            )));
        }
        if !m.stamp_s.is_finite() {
            return Err(VisionError::Message(format!("stamp_s {}", m.stamp_s)));
        }
        for (k, tag) in m.tags.iter().enumerate() {
            if tag.corners_px.iter().flatten().any(|v| !v.is_finite()) {
                return Err(VisionError::Message(format!(
                    "tags[{k}].corners_px {:?}: every number must be finite",
                    tag.corners_px
                )));
            }
            let at = |field: &str, e: VisionError| {
                VisionError::Message(match e {
                    VisionError::Message(m) => format!("tags[{k}].{field}: {m}"),
                    other => format!("tags[{k}].{field}: {other}"),
                })
            };
            tag.pose_camera
                .to_pose()
                .map_err(|e| at("pose_camera", e))?;
            if let Some(t) = &tag.true_pose_camera {
                t.to_pose().map_err(|e| at("true_pose_camera", e))?;
            }
            if !(tag.reprojection_error_px.is_finite() && tag.reprojection_error_px >= 0.0) {
                return Err(VisionError::Message(format!(
                    "tags[{k}].reprojection_error_px {}: expected a finite, non-negative number",
                    tag.reprojection_error_px
                )));
            }
        }
        Ok(m)
    }

    /// The tag `id` in this frame, if it was seen.
    pub fn tag(&self, id: u16) -> Option<&TagSeen> {
        self.tags.iter().find(|t| t.id == id)
    }

    /// What this frame showed of tag `id`, as a visual-servo controller takes it.
    pub fn sighting(&self, id: u16) -> Sighting {
        let tag = self.tag(id);
        Sighting {
            frame: self.frame,
            stamp_s: self.stamp_s,
            corners_px: tag.map(TagSeen::corners),
            camera_from_tag: tag.and_then(|t| t.pose_camera.to_pose().ok()),
        }
    }
}

/// `puma/<arm>/sensors/camera/<name>/image`: a frame for viewers, at a lower rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageMessage {
    /// [`CAMERA_API_VERSION`].
    pub version: u32,
    /// The frame's number (the same as its detections').
    pub frame: u64,
    /// The centre of its exposure on the arm's clock (s).
    pub stamp_s: f64,
    /// Width (px).
    pub width: usize,
    /// Height (px).
    pub height: usize,
    /// `png` (8-bit grayscale).
    pub encoding: String,
    /// The encoded image, base64 (standard alphabet, padded).
    pub data_base64: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn a_pose_survives_its_message_form() {
        let pose = Pose::from_parts(
            Translation3::new(0.01, -0.02, 0.4),
            Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3),
        );
        let back = CameraPose::from_pose(&pose).to_pose().unwrap();
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-15);
        assert!((back.rotation.matrix() - pose.rotation.matrix()).norm() < 1e-12);
    }

    #[test]
    fn bad_messages_are_refused_with_what_and_where() {
        let good = r#"{"version":1,"frame":3,"stamp_s":0.1,"tags":[{"id":0,
            "corners_px":[[1,2],[3,4],[5,6],[7,8]],
            "pose_camera":{"position_m":[0,0,0.4],"quaternion_xyzw":[0,0,0,1]},
            "reprojection_error_px":0.2}]}"#;
        let m = DetectionsMessage::parse(good.as_bytes()).unwrap();
        assert_eq!(m.sighting(0).corners_px.unwrap()[1], Vector2::new(3.0, 4.0));
        assert!(m.sighting(5).corners_px.is_none());
        let cases = [
            (good.replace("\"version\":1", "\"version\":2"), "version 2"),
            (
                good.replace("[0,0,0,1]", "[0,0,0,2]"),
                "tags[0].pose_camera: quaternion_xyzw",
            ),
            (
                good.replace(
                    "\"reprojection_error_px\":0.2",
                    "\"reprojection_error_px\":-1",
                ),
                "tags[0].reprojection_error_px",
            ),
            ("[]".to_string(), "not a detections message"),
        ];
        for (text, expected) in cases {
            let e = DetectionsMessage::parse(text.as_bytes())
                .unwrap_err()
                .to_string();
            assert!(e.contains(expected), "{e:?} should name {expected:?}");
        }
    }
}
