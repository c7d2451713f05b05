//! # puma-vision: cameras and what they see
//!
//! The vision side of the seed paper's "network of dedicated personal computers" handling
//! external sensors:
//!
//! * [`camera`]: the pinhole camera with Brown–Conrady distortion ([`PinholeCamera`]);
//! * [`tag`]: the AprilTag tag36h11 target as printed ([`AprilTag`]);
//! * [`render`]: the simulated camera's frames, drawn through its own lens model with
//!   anti-aliased edges ([`Renderer`]);
//! * [`detect`]: the fiducial detector (kornia-apriltag, pure Rust), the same for simulated
//!   frames, a real camera's and image files ([`TagDetector`]);
//! * [`pose`]: the tag's pose from its corners through the full camera model
//!   ([`estimate_tag_pose`]), with its reprojection error;
//! * [`image`]: the grayscale frame ([`GrayImage`]);
//! * [`visual_servo`]: the visual-servoing laws, IBVS on the tag's corners and PBVS on its pose
//!   (Chaumette & Hutchinson 2006), latency compensation, the camera's twist as the tool
//!   point's in base axes and its saturation ([`ibvs_control`], [`pbvs_control`]).
//!
//! The detector is this crate's heavy dependency and its own feature (`detector`, on by
//! default): the task executor takes the camera model, the servo laws and the hand-eye solver
//! without it.

#![deny(missing_docs)]

pub mod camera;
#[cfg(feature = "detector")]
pub mod detect;
pub mod image;
pub mod pose;
pub mod render;
pub mod tag;
pub mod visual_servo;

pub use camera::{Distortion, PinholeCamera};
#[cfg(feature = "detector")]
pub use detect::{TagDetection, TagDetector};
pub use image::GrayImage;
pub use pose::{estimate_tag_pose, TagPose};
pub use render::{Renderer, Shading};
pub use tag::AprilTag;
pub use visual_servo::{
    camera_twist_to_tool_base, ibvs_control, pbvs_control, predict_camera_from_tag,
    predict_ibvs_features, saturate_twist, IbvsCommand, IbvsFeatures, IbvsGoal, InteractionChoice,
    PbvsCommand, PbvsFormulation, Twist,
};

/// Why a vision routine cannot do what it was asked.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum VisionError {
    /// A value out of range.
    #[error("{field} = {value}: {expected}")]
    Invalid {
        /// What.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// The detector refused.
    #[error("the tag detector: {0}")]
    Detector(String),
}
