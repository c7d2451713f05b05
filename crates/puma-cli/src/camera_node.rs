//! The simulated cameras as a sensor node: each frame exposed from the plant's true motion
//! (the truth tap of the simulated arm), detected by the same detector a real camera's frames
//! go through, and published on `puma/<arm>/sensors/camera/<name>/detections` (every frame)
//! and `.../image` (every `image_every`-th frame, PNG in base64).
//!
//! One thread serves every camera of the process: it drains the truth tap into a history of
//! one second, exposes each frame once the history covers its exposure, and publishes it once
//! the arm's clock has passed its delivery time (the stamp plus the camera's latency). The arm's
//! clock is the history's newest sample, so the node follows the loop whatever its pacing.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::Context as _;
use base64::Engine as _;
use puma_model::{JointVector, Model, Pose};
use puma_net::{CameraPose, DetectionsMessage, ImageMessage, Keys, TagSeen, CAMERA_API_VERSION};
use puma_sim::TruthSample;
use puma_vision::{
    estimate_tag_pose, AprilTag, CameraSpec, Frame, GrayImage, JointHistory, SimulatedCamera,
    TagDetector, VisualScene,
};

/// How many truth samples the tap holds (4 s at 1 kHz): the node drains it every millisecond.
pub const TRUTH_TAP_CAPACITY: usize = 4096;

/// How many frames a camera may fall behind the arm's clock before the node drops frames.
const MAX_FRAMES_BEHIND: u64 = 3;

/// What a camera node did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CameraNodeSummary {
    /// Per camera: name, frames published, frames with a tag, images published, frames
    /// dropped because the node fell behind, frames that could not be exposed.
    pub cameras: Vec<(String, u64, u64, u64, u64, u64)>,
    /// Publications that failed (each also printed once).
    pub publish_errors: u64,
}

/// The running node.
pub struct CameraNode {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<anyhow::Result<CameraNodeSummary>>>,
}

struct Camera {
    sim: SimulatedCamera,
    detector: TagDetector,
    next_frame: Option<u64>,
    in_flight: VecDeque<Frame>,
    detections_key: String,
    image_key: String,
    published: u64,
    detected: u64,
    images: u64,
    dropped: u64,
    capture_errors: u64,
}

/// The PNG of an 8-bit grayscale image.
pub fn encode_png(image: &GrayImage) -> anyhow::Result<Vec<u8>> {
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

/// The detections message of one frame: every tag the detector found, its pose through
/// `intrinsics` when its size is known (the scene's tags), else left out; with `truth` (a
/// simulated camera), each tag's true pose in the true camera frame at the stamp beside it.
pub fn detections_message(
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

impl CameraNode {
    /// Starts the node for `specs` looking at `scene`, the arm's truth from `truth` (the
    /// simulated arm's tap) through `model`'s kinematics.
    pub fn spawn_simulated(
        session: &puma_net::zenoh::Session,
        keys: &Keys,
        specs: Vec<CameraSpec>,
        scene: VisualScene,
        model: Model,
        mut truth: rtrb::Consumer<TruthSample>,
        image_every: u64,
    ) -> anyhow::Result<Self> {
        use puma_net::zenoh::Wait as _;
        scene.validate()?;
        let mut cameras = Vec::new();
        for spec in specs {
            let detector = TagDetector::new(spec.camera.width, spec.camera.height)?;
            let name = spec.name.clone();
            cameras.push(Camera {
                sim: SimulatedCamera::new(spec).with_context(|| format!("the {name} camera"))?,
                detector,
                next_frame: None,
                in_flight: VecDeque::new(),
                detections_key: keys.camera_detections(&name),
                image_key: keys.camera_image(&name),
                published: 0,
                detected: 0,
                images: 0,
                dropped: 0,
                capture_errors: 0,
            });
        }
        let session = session.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let tags: Vec<AprilTag> = scene.tags.iter().map(|t| t.tag.clone()).collect();
        let image_every = image_every.max(1);
        let thread = std::thread::Builder::new()
            .name("puma-cameras".into())
            .spawn(move || -> anyhow::Result<CameraNodeSummary> {
                let mut history = JointHistory::default();
                let mut summary = CameraNodeSummary::default();
                let mut put = |key: &str, text: String| {
                    if let Err(e) = session.put(key, text).wait() {
                        if summary.publish_errors == 0 {
                            eprintln!("puma cameras: publishing on {key}: {e}");
                        }
                        summary.publish_errors += 1;
                    }
                };
                while !stop_flag.load(Ordering::Relaxed) {
                    while let Ok(sample) = truth.pop() {
                        history.push(sample.t_s, JointVector::from(sample.q));
                    }
                    let (Some(earliest), Some(latest)) = (history.earliest_s(), history.latest_s())
                    else {
                        std::thread::sleep(Duration::from_millis(1));
                        continue;
                    };
                    for cam in &mut cameras {
                        let half = cam.sim.spec().exposure_s / 2.0;
                        let next = cam
                            .next_frame
                            .get_or_insert_with(|| cam.sim.first_frame_after(earliest));
                        // A node more than a few frames behind (a slow machine, a debug
                        // build) drops what it cannot expose in time, as a camera whose
                        // reader is slow does: it goes on from the newest ended exposure
                        // (never older than the history).
                        let newest =
                            ((latest - half) * cam.sim.spec().rate_hz).floor().max(0.0) as u64;
                        if newest > *next + MAX_FRAMES_BEHIND {
                            cam.dropped += newest - *next;
                            *next = newest;
                        }
                        while cam.sim.stamp_s(*next) + half <= latest {
                            let k = *next;
                            *next += 1;
                            match cam
                                .sim
                                .capture(k, &scene, |t| history.at(t).map(|q| model.fk(&q)))
                            {
                                Ok(frame) => cam.in_flight.push_back(frame),
                                Err(e) => {
                                    if cam.capture_errors == 0 {
                                        eprintln!(
                                            "puma cameras: {}: frame {k} not exposed: {e}",
                                            cam.sim.spec().name
                                        );
                                    }
                                    cam.capture_errors += 1;
                                }
                            }
                        }
                        while cam
                            .in_flight
                            .front()
                            .is_some_and(|f| cam.sim.delivery_s(f.frame) <= latest)
                        {
                            let frame = cam.in_flight.pop_front().expect("checked");
                            let nominal = cam.sim.spec().camera;
                            let flange = history.at(frame.stamp_s).map(|q| model.fk(&q));
                            let (sim, stamp_s) = (&cam.sim, frame.stamp_s);
                            let truth = |id: u16| {
                                let placed = scene.tags.iter().find(|t| t.tag.id == id)?;
                                let camera = sim.true_mount().base_from_camera(&flange?);
                                Some(camera.inverse() * placed.base_from_tag_at(stamp_s))
                            };
                            let message = detections_message(
                                &frame,
                                &mut cam.detector,
                                &nominal,
                                &tags,
                                truth,
                            )?;
                            if !message.tags.is_empty() {
                                cam.detected += 1;
                            }
                            put(&cam.detections_key, serde_json::to_string(&message)?);
                            cam.published += 1;
                            if frame.frame % image_every == 0 {
                                let png = encode_png(&frame.image)?;
                                let image = ImageMessage {
                                    version: CAMERA_API_VERSION,
                                    frame: frame.frame,
                                    stamp_s: frame.stamp_s,
                                    width: frame.image.width,
                                    height: frame.image.height,
                                    encoding: "png".into(),
                                    data_base64: base64::engine::general_purpose::STANDARD
                                        .encode(png),
                                };
                                put(&cam.image_key, serde_json::to_string(&image)?);
                                cam.images += 1;
                            }
                        }
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                for cam in &cameras {
                    summary.cameras.push((
                        cam.sim.spec().name.clone(),
                        cam.published,
                        cam.detected,
                        cam.images,
                        cam.dropped,
                        cam.capture_errors,
                    ));
                }
                Ok(summary)
            })
            .context("starting the camera thread")?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Stops the node and reports.
    pub fn shutdown(mut self) -> anyhow::Result<CameraNodeSummary> {
        self.stop.store(true, Ordering::Relaxed);
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| anyhow::anyhow!("the camera thread panicked"))?,
            None => Ok(CameraNodeSummary::default()),
        }
    }
}

impl Drop for CameraNode {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
