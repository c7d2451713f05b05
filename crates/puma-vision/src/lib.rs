//! # puma-vision: cameras and what they see
//!
//! The vision side of the seed paper's "network of dedicated personal computers" handling
//! external sensors:
//!
//! * [`camera`]: the pinhole camera with Brown–Conrady distortion ([`PinholeCamera`]);
//! * [`camera_fault`]: the vision faults a simulation injects: a camera frozen or dropped out,
//!   the target occluded ([`VisionFault`]);
//! * [`tag`]: the AprilTag tag36h11 target as printed ([`AprilTag`]);
//! * [`render`]: the simulated camera's frames, drawn through its own lens model with
//!   anti-aliased edges ([`Renderer`]);
//! * [`detect`]: the fiducial detector (kornia-apriltag, pure Rust), the same for simulated
//!   frames, a real camera's and image files ([`TagDetector`]);
//! * [`pose`]: the tag's pose from its corners through the full camera model
//!   ([`estimate_tag_pose`]), with its reprojection error;
//! * [`image`]: the grayscale frame ([`GrayImage`]);
//! * [`messages`]: what a camera node publishes, its detections and images
//!   ([`DetectionsMessage`], [`ImageMessage`]), checked when read;
//! * [`joint_history`]: the arm's joint angles over the last second, for a frame's stamp
//!   ([`JointHistory`]);
//! * [`mount`]: where a camera is, on the flange or fixed ([`CameraMount`]);
//! * [`scene`]: the targets on the table, still or moving, and occlusions ([`VisualScene`]);
//! * [`sensor`]: the simulated camera: frame rate, exposure, latency, motion blur, noise, and
//!   a true lens and mount hidden behind the nominal ones ([`SimulatedCamera`]);
//! * [`hand_eye`]: hand-eye calibration, `AX = XB` by Park and Martin's method, for a camera on
//!   the flange ([`solve_eye_in_hand`]) or fixed in the world ([`solve_eye_to_hand`]), with the
//!   stations' consistency;
//! * [`servo_controller`]: a task's visual-servo controller: latency compensation, the law, the
//!   stream's twist, convergence and the stop on stale data ([`VisualServoController`]);
//! * [`visual_servo`]: the visual-servoing laws, IBVS on the tag's corners and PBVS on its pose
//!   (Chaumette & Hutchinson 2006), latency compensation, the camera's twist as the tool
//!   point's in base axes and its saturation ([`ibvs_control`], [`pbvs_control`]).
//!
//! The detector is this crate's heavy dependency and its own feature (`detector`, on by
//! default): the task executor takes the camera model, the servo laws and the hand-eye solver
//! without it.

#![deny(missing_docs)]

pub mod camera;
pub mod camera_fault;
#[cfg(feature = "detector")]
pub mod detect;
pub mod hand_eye;
pub mod image;
pub mod joint_history;
pub mod messages;
pub mod mount;
pub mod pose;
pub mod render;
pub mod scene;
pub mod sensor;
pub mod servo_controller;
pub mod tag;
pub mod visual_servo;

pub use camera::{Distortion, PinholeCamera};
pub use camera_fault::{parse_vision_fault, CameraFault, VisionFault};
#[cfg(feature = "detector")]
pub use detect::{TagDetection, TagDetector};
pub use hand_eye::refine::{
    refine_eye_in_hand, CornerStation, RefineOptions, RefineStd, RefineStop, RefinedHandEye,
};
pub use hand_eye::stations::stations_around;
pub use hand_eye::{
    solve_eye_in_hand, solve_eye_to_hand, EyeToHandSolution, HandEyeResiduals, HandEyeSolution,
    HandEyeStation, PairResidual, StationResidual,
};
pub use image::GrayImage;
pub use joint_history::JointHistory;
pub use messages::{CameraPose, DetectionsMessage, ImageMessage, TagSeen, CAMERA_API_VERSION};
pub use mount::{look_at, CameraMount, MountKind};
pub use pose::{estimate_tag_pose, TagPose};
pub use render::{Renderer, Shading, TagView};
pub use scene::{Interval, PlacedTag, TargetMotion, VisualScene};
pub use sensor::{CameraSpec, Frame, Perturbation, SensorNoise, SimulatedCamera};
pub use servo_controller::{
    camera_pose_error, corner_errors, Decision, FrameStep, Sighting, VisualLaw,
    VisualServoController, VisualServoSettings,
};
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
    /// A set of measurements the quantity asked for cannot be found from: too few, a
    /// non-finite one, or too little variety (motions too small or about one axis); the
    /// message says which and how many.
    #[error("degenerate input: {0}")]
    Degenerate(String),
    /// A camera message that cannot be used: the message says what and where.
    #[error("camera message: {0}")]
    Message(String),
}
