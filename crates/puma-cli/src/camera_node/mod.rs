//! The camera nodes: the sensor PC's side of the vision. `simulated` pictures the arm through
//! simulated cameras, `files` runs the detector on a folder of image files; both publish the
//! same messages, built here (detections every frame, images for viewers), from worker
//! threads stopped and joined as one (`NodeThread`).

mod arm_clock;
mod files;
mod simulated;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::Context as _;
use base64::Engine as _;
use puma_model::Pose;
use puma_net::{CameraPose, DetectionsMessage, ImageMessage, TagSeen, CAMERA_API_VERSION};
use puma_vision::{estimate_tag_pose, AprilTag, Frame, GrayImage, TagDetector};

pub use files::FileCameraNode;
pub use simulated::{CameraNode, JointSource, TRUTH_TAP_CAPACITY};

/// A node's worker thread with its stop flag: stopped and joined on `shutdown` or drop.
struct NodeThread<T: Default> {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<anyhow::Result<T>>>,
    /// What the thread is, for the error when it panicked.
    what: &'static str,
}

impl<T: Default> NodeThread<T> {
    /// The running `thread`, which ends when `stop` is set.
    fn new(
        stop: Arc<AtomicBool>,
        thread: JoinHandle<anyhow::Result<T>>,
        what: &'static str,
    ) -> Self {
        Self {
            stop,
            thread: Some(thread),
            what,
        }
    }

    /// Stops the thread and returns what it reported.
    fn shutdown(mut self) -> anyhow::Result<T> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the {} panicked", self.what))?,
            None => Ok(T::default()),
        }
    }
}

impl<T: Default> Drop for NodeThread<T> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The PNG of an 8-bit grayscale image.
fn encode_png(image: &GrayImage) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, image.width as u32, image.height as u32);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().context("PNG header")?;
        writer
            .write_image_data(&image.pixels)
            .context("PNG image data")?;
    }
    Ok(out)
}

/// The image message of one frame: PNG, base64.
fn image_message(frame: &Frame) -> anyhow::Result<ImageMessage> {
    Ok(ImageMessage {
        version: CAMERA_API_VERSION,
        frame: frame.frame,
        stamp_s: frame.stamp_s,
        width: frame.image.width,
        height: frame.image.height,
        encoding: "png".into(),
        data_base64: base64::engine::general_purpose::STANDARD.encode(encode_png(&frame.image)?),
    })
}

/// The detections message of one frame: every tag the detector found, its pose through
/// `intrinsics` when its size is known (the scene's tags), else left out; with `truth` (a
/// simulated camera), each tag's true pose in the true camera frame at the stamp beside it.
fn detections_message(
    frame: &Frame,
    detector: &mut TagDetector,
    intrinsics: &puma_vision::PinholeCamera,
    tags: &[AprilTag],
    truth: impl Fn(u16) -> Option<Pose>,
) -> anyhow::Result<DetectionsMessage> {
    let found = detector.detect(&frame.image)?;
    let mut seen = Vec::new();
    for d in found {
        let Some(tag) = tags.iter().find(|t| t.id == d.id) else {
            continue;
        };
        let Ok(pose) = estimate_tag_pose(intrinsics, tag, &d.corners_px) else {
            continue;
        };
        seen.push(TagSeen {
            id: d.id,
            corners_px: d.corners_px.map(|c| [c.x, c.y]),
            pose_camera: CameraPose::from_pose(&pose.camera_from_tag),
            reprojection_error_px: pose.reprojection_error_px,
            true_pose_camera: truth(d.id).map(|p| CameraPose::from_pose(&p)),
        });
    }
    Ok(DetectionsMessage {
        version: CAMERA_API_VERSION,
        frame: frame.frame,
        stamp_s: frame.stamp_s,
        tags: seen,
    })
}
