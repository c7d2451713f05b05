//! The camera nodes' messages: what a camera saw in one frame, and the frame itself for
//! viewers, on `puma/<arm>/sensors/camera/<name>/detections` and `.../image`.
//!
//! Both carry the frame's number and its exposure's stamp on the arm's clock, so a client can
//! pair an image with its detections, run its own detector on the image and compare, or
//! compensate the latency with the arm's motion since the stamp.

use serde::{Deserialize, Serialize};

/// The messages' version.
pub const CAMERA_API_VERSION: u32 = 1;

/// A pose in the camera frame (OpenCV's: x right, y down, z along the optical axis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation as a unit quaternion, x, y, z, w.
    pub quaternion_xyzw: [f64; 4],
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
