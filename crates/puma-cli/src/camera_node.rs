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
    estimate_tag_pose, AprilTag, CameraFault, CameraSpec, Frame, GrayImage, JointHistory,
    SimulatedCamera, TagDetector, VisionFault, VisualScene,
};

/// How many truth samples the tap holds (4 s at 1 kHz): the node drains it every millisecond.
pub const TRUTH_TAP_CAPACITY: usize = 4096;

/// How many frames a camera may fall behind the arm's clock before the node drops frames.
const MAX_FRAMES_BEHIND: u64 = 3;

/// Where the node learns the arm's joint angles over time.
pub enum JointSource {
    /// The simulated arm's truth tap, in the arm's process: the cameras picture the true arm.
    Truth(rtrb::Consumer<TruthSample>),
    /// The arm's published state, on another machine: the measured joint angles (the
    /// encoders' quantisation and the gears' backlash away from the truth) at the state rate,
    /// interpolated.
    States(std::sync::mpsc::Receiver<(f64, [f64; 6])>),
}

impl JointSource {
    /// Moves what arrived into `history`.
    fn drain(&mut self, history: &mut JointHistory) {
        match self {
            Self::Truth(tap) => {
                while let Ok(sample) = tap.pop() {
                    history.push(sample.t_s, JointVector::from(sample.q));
                }
            }
            Self::States(rx) => {
                while let Ok((t_s, q)) = rx.try_recv() {
                    history.push(t_s, JointVector::from(q));
                }
            }
        }
    }
}

/// What a camera node did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CameraNodeSummary {
    /// Per camera: name, frames published, frames with a tag, images published, frames
    /// dropped because the node fell behind, frames that could not be exposed, frames an
    /// injected fault dropped or froze.
    pub cameras: Vec<(String, u64, u64, u64, u64, u64, u64)>,
    /// Publications that failed (each also printed once).
    pub publish_errors: u64,
    /// Viewers' images skipped because the encoder was still busy with the one before.
    pub images_skipped: u64,
}

/// The images' encoder: a thread that turns frames into PNG image messages and publishes
/// them, fed through a queue of two; returns the queue and the thread (its count of failed
/// publications when the queue's sender is dropped).
#[allow(clippy::type_complexity)]
fn image_encoder(
    session: &puma_net::zenoh::Session,
) -> anyhow::Result<(
    std::sync::mpsc::SyncSender<(String, Frame)>,
    JoinHandle<anyhow::Result<u64>>,
)> {
    use puma_net::zenoh::Wait as _;
    let (tx, rx) = std::sync::mpsc::sync_channel::<(String, Frame)>(2);
    let session = session.clone();
    let thread = std::thread::Builder::new()
        .name("puma-images".into())
        .spawn(move || -> anyhow::Result<u64> {
            let mut failed = 0;
            for (key, frame) in rx {
                let image = image_message(&frame)?;
                if let Err(e) = session.put(&key, serde_json::to_string(&image)?).wait() {
                    if failed == 0 {
                        eprintln!("puma cameras: publishing on {key}: {e}");
                    }
                    failed += 1;
                }
            }
            Ok(failed)
        })
        .context("starting the image encoder")?;
    Ok((tx, thread))
}

/// The running node.
pub struct CameraNode(NodeThread<CameraNodeSummary>);

/// A node's worker thread with its stop flag: stopped and joined on `shutdown` or drop.
struct NodeThread<T: Default> {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<anyhow::Result<T>>>,
    /// What the thread is, for the error when it panicked.
    what: &'static str,
}

impl<T: Default> NodeThread<T> {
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
    /// Frames an injected fault dropped or froze.
    faulted: u64,
    last_message: Option<DetectionsMessage>,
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

/// The image message of one frame: PNG, base64.
pub fn image_message(frame: &Frame) -> anyhow::Result<ImageMessage> {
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
    /// Starts the node for `specs` looking at `scene`, the arm's joint angles from `joints`
    /// through `model`'s kinematics, with `faults` injected (occlusions into the scene, a
    /// camera fault into every camera).
    #[allow(clippy::too_many_arguments)]
    pub fn spawn_simulated(
        session: &puma_net::zenoh::Session,
        keys: &Keys,
        specs: Vec<CameraSpec>,
        mut scene: VisualScene,
        model: Model,
        mut joints: JointSource,
        image_every: u64,
        faults: &[VisionFault],
    ) -> anyhow::Result<Self> {
        use puma_net::zenoh::Wait as _;
        let mut camera_fault = None;
        for fault in faults {
            match fault {
                VisionFault::Occlusion(interval) => scene.occlusions.push(*interval),
                VisionFault::Camera(f) => {
                    anyhow::ensure!(
                        camera_fault.is_none(),
                        "one camera fault at a time: {f:?} after {camera_fault:?}"
                    );
                    camera_fault = Some(*f);
                }
            }
        }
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
                faulted: 0,
                last_message: None,
            });
        }
        let session = session.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let tags: Vec<AprilTag> = scene.tags.iter().map(|t| t.tag.clone()).collect();
        let image_every = image_every.max(1);
        let (images, encoder) = image_encoder(&session)?;
        let thread = std::thread::Builder::new()
            .name("puma-cameras".into())
            .spawn(move || -> anyhow::Result<CameraNodeSummary> {
                let mut history = JointHistory::default();
                let mut summary = CameraNodeSummary::default();
                let mut put = |key: &str, text: String| {
                    if let Err(e) = session.put(key, text).express(true).wait() {
                        if summary.publish_errors == 0 {
                            eprintln!("puma cameras: publishing on {key}: {e}");
                        }
                        summary.publish_errors += 1;
                    }
                };
                while !stop_flag.load(Ordering::Relaxed) {
                    joints.drain(&mut history);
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
                            // An injected fault: a frozen camera repeats its last message, a
                            // dropped one says nothing more.
                            let message = match camera_fault {
                                Some(CameraFault::Drop { from_s }) if stamp_s >= from_s => {
                                    cam.faulted += 1;
                                    continue;
                                }
                                Some(CameraFault::Freeze { from_s }) if stamp_s >= from_s => {
                                    cam.faulted += 1;
                                    cam.last_message.clone().unwrap_or(message)
                                }
                                _ => message,
                            };
                            put(&cam.detections_key, serde_json::to_string(&message)?);
                            cam.last_message = Some(message);
                            cam.published += 1;
                            // The image for viewers is encoded on its own thread: the next
                            // frame's delivery never waits for a PNG. A viewer's image the
                            // encoder is still busy for is skipped (and counted).
                            if frame.frame % image_every == 0 {
                                match images.try_send((cam.image_key.clone(), frame)) {
                                    Ok(()) => cam.images += 1,
                                    Err(_) => summary.images_skipped += 1,
                                }
                            }
                        }
                        // Then one frame whose exposure has ended: a render never stands
                        // between a due frame and its delivery for longer than itself.
                        if cam.sim.stamp_s(*next) + half <= latest {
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
                        cam.faulted,
                    ));
                }
                drop(images);
                summary.publish_errors += encoder
                    .join()
                    .map_err(|_| anyhow::anyhow!("the image encoder panicked"))??;
                Ok(summary)
            })
            .context("starting the camera thread")?;
        Ok(Self(NodeThread {
            stop,
            thread: Some(thread),
            what: "camera thread",
        }))
    }

    /// Stops the node and reports.
    pub fn shutdown(self) -> anyhow::Result<CameraNodeSummary> {
        self.0.shutdown()
    }
}

/// Reads a PNG file as an 8-bit grey image (colour is turned to grey by its luma, Rec. 601;
/// 16-bit samples keep their high byte; an alpha channel is dropped).
pub fn read_png_gray(path: &std::path::Path) -> anyhow::Result<GrayImage> {
    let file = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .with_context(|| format!("{}: not a PNG image", path.display()))?;
    let mut buffer = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buffer)
        .with_context(|| format!("{}: unreadable PNG data", path.display()))?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = info.color_type.samples();
    let data = &buffer[..info.buffer_size()];
    let pixels = match info.color_type {
        png::ColorType::Grayscale | png::ColorType::GrayscaleAlpha => {
            data.chunks_exact(channels).map(|p| p[0]).collect()
        }
        png::ColorType::Rgb | png::ColorType::Rgba => data
            .chunks_exact(channels)
            .map(|p| {
                (0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).round() as u8
            })
            .collect(),
        other => anyhow::bail!(
            "{}: PNG colour type {other:?} left after expansion",
            path.display()
        ),
    };
    Ok(GrayImage {
        width,
        height,
        pixels,
    })
}

/// The PNG files of `dir`, sorted by name.
pub fn png_files(dir: &std::path::Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("--images {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    files.sort();
    anyhow::ensure!(
        !files.is_empty(),
        "--images {}: no .png files there",
        dir.display()
    );
    Ok(files)
}

/// What an image-file camera node did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct FileNodeSummary {
    /// Frames published.
    pub published: u64,
    /// Frames with a tag.
    pub detected: u64,
    /// Files that could not be read or detected in (each printed).
    pub unreadable: u64,
}

/// The detector on a folder of image files, published as a camera: frame `k` is the `k`-th
/// file by name, stamped `k / rate_hz` on the node's own clock (the files carry no arm time),
/// its tags' poses through `intrinsics` (fx, fy, cx, cy in px, no distortion; default the
/// nominal camera scaled to the files' size) for tags of `tag_size_m`. Runs through the files
/// once.
pub struct FileCameraNode {
    worker: NodeThread<FileNodeSummary>,
    frames: usize,
}

impl FileCameraNode {
    /// Starts the node; the folder must hold PNG files.
    #[allow(clippy::too_many_arguments)]
    pub fn spawn(
        session: &puma_net::zenoh::Session,
        keys: &Keys,
        name: &str,
        dir: &std::path::Path,
        rate_hz: f64,
        image_every: u64,
        intrinsics: Option<[f64; 4]>,
        tag_size_m: f64,
    ) -> anyhow::Result<Self> {
        use puma_net::zenoh::Wait as _;
        anyhow::ensure!(
            rate_hz.is_finite() && (0.1..=120.0).contains(&rate_hz),
            "--rate {rate_hz}: must be between 0.1 and 120 Hz"
        );
        let files = png_files(dir)?;
        let tags: Vec<AprilTag> = (0..587u16)
            .map(|id| AprilTag::tag36h11(id, tag_size_m))
            .collect::<Result<_, _>>()
            .with_context(|| format!("--tag-size {tag_size_m}"))?;
        let (detections_key, image_key) = (keys.camera_detections(name), keys.camera_image(name));
        let session = session.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let frames = files.len();
        let thread = std::thread::Builder::new()
            .name("puma-file-camera".into())
            .spawn(move || -> anyhow::Result<FileNodeSummary> {
                let mut summary = FileNodeSummary::default();
                let mut detector: Option<TagDetector> = None;
                let started = std::time::Instant::now();
                for (k, path) in files.iter().enumerate() {
                    let due = Duration::from_secs_f64(k as f64 / rate_hz);
                    while started.elapsed() < due {
                        if stop_flag.load(Ordering::Relaxed) {
                            return Ok(summary);
                        }
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    let image = match read_png_gray(path) {
                        Ok(i) => i,
                        Err(e) => {
                            eprintln!("puma node camera: skipped: {e:#}");
                            summary.unreadable += 1;
                            continue;
                        }
                    };
                    // The detector and the intrinsics follow the frame's size.
                    if detector
                        .as_ref()
                        .is_none_or(|d| d.size() != (image.width, image.height))
                    {
                        detector = Some(TagDetector::new(image.width, image.height)?);
                    }
                    // The lab's intrinsics (no distortion), or the nominal camera's at this
                    // size.
                    let camera = match intrinsics {
                        Some([fx, fy, cx, cy]) => puma_vision::PinholeCamera {
                            width: image.width,
                            height: image.height,
                            fx,
                            fy,
                            cx,
                            cy,
                            distortion: Default::default(),
                        },
                        None => {
                            puma_vision::PinholeCamera::nominal().resized(image.width, image.height)
                        }
                    };
                    let frame = Frame {
                        frame: k as u64,
                        stamp_s: k as f64 / rate_hz,
                        image,
                    };
                    let detector = detector.as_mut().expect("made above");
                    let message =
                        match detections_message(&frame, detector, &camera, &tags, |_| None) {
                            Ok(m) => m,
                            Err(e) => {
                                eprintln!("puma node camera: {}: {e:#}", path.display());
                                summary.unreadable += 1;
                                continue;
                            }
                        };
                    if !message.tags.is_empty() {
                        summary.detected += 1;
                    }
                    session
                        .put(&detections_key, serde_json::to_string(&message)?)
                        .wait()
                        .map_err(|e| anyhow::anyhow!("publishing on {detections_key}: {e}"))?;
                    summary.published += 1;
                    if frame.frame.is_multiple_of(image_every) {
                        let image = image_message(&frame)?;
                        session
                            .put(&image_key, serde_json::to_string(&image)?)
                            .wait()
                            .map_err(|e| anyhow::anyhow!("publishing on {image_key}: {e}"))?;
                    }
                }
                eprintln!("puma node camera: all {} files published", files.len());
                Ok(summary)
            })
            .context("starting the file camera's thread")?;
        Ok(Self {
            worker: NodeThread {
                stop,
                thread: Some(thread),
                what: "file camera's thread",
            },
            frames,
        })
    }

    /// The files it publishes.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Stops it (if still publishing) and reports.
    pub fn shutdown(self) -> anyhow::Result<FileNodeSummary> {
        self.worker.shutdown()
    }
}
