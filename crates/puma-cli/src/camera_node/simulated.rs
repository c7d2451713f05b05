//! The simulated cameras as a sensor node: each frame exposed from the arm's motion, detected
//! by the same detector a real camera's frames go through, and published on
//! `puma/<arm>/sensors/camera/<name>/detections` (every frame) and `.../image` (every
//! `image_every`-th frame, PNG in base64).
//!
//! The node keeps a second of the arm's joint angles and reads the arm's clock from their
//! stamps (`ArmClock`). As soon as the history covers a frame's exposure, the camera's own
//! thread renders and detects it; its detections are held until its delivery time (the stamp
//! plus the camera's end-to-end latency) on the arm's clock and then published by the node's
//! thread, which does nothing slower than a publication: the detector's time is spent within
//! the latency, as on a sensor PC that detects while the next frame exposes, and one camera's
//! render never delays another's delivery. A frame detected after its delivery time is
//! published at once and counted `late`.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::Context as _;
use puma_model::{JointVector, Model};
use puma_net::{DetectionsMessage, Keys};
use puma_sim::TruthSample;
use puma_vision::{
    AprilTag, CameraFault, CameraSpec, Frame, JointHistory, SimulatedCamera, TagDetector,
    VisionFault, VisualScene,
};

use super::arm_clock::ArmClock;
use super::{detections_message, image_message, NodeThread};

/// How many truth samples the tap holds (4 s at 1 kHz): the node drains it every millisecond.
pub const TRUTH_TAP_CAPACITY: usize = 4096;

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
    /// Moves what arrived into `history`, each sample's stamp into `clock`.
    fn drain(&mut self, history: &mut JointHistory, clock: &mut ArmClock) {
        let mut keep = |t_s: f64, q: [f64; 6]| {
            clock.sample(t_s);
            history.push(t_s, JointVector::from(q));
        };
        match self {
            Self::Truth(tap) => {
                while let Ok(sample) = tap.pop() {
                    keep(sample.t_s, sample.q);
                }
            }
            Self::States(rx) => {
                while let Ok((t_s, q)) = rx.try_recv() {
                    keep(t_s, q);
                }
            }
        }
    }
}

/// What one camera of the node did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CameraCounts {
    /// Its name.
    pub name: String,
    /// Frames rendered and detected.
    pub exposed: u64,
    /// Detections messages published.
    pub published: u64,
    /// Of those, frames with a tag.
    pub detected: u64,
    /// Viewers' images published.
    pub images: u64,
    /// Frames skipped because the camera's thread was still busy when a later exposure ended
    /// (the newest is taken).
    pub dropped: u64,
    /// Frames detected only after their delivery time (published late).
    pub late: u64,
    /// Frames that could not be exposed (the arm's pose over the exposure unknown) or detected
    /// in, or not handed to a camera thread that ended.
    pub capture_errors: u64,
    /// Frames an injected fault dropped or froze.
    pub faulted: u64,
    /// The camera thread's time to render and detect a frame (ms, wall clock): mean and
    /// largest.
    pub expose_ms_mean: f64,
    /// See `expose_ms_mean`.
    pub expose_ms_max: f64,
    /// When a frame's detections were ready, after its stamp (ms, arm clock): mean and
    /// largest. Above the latency, the frame was published late.
    pub ready_ms_mean: f64,
    /// See `ready_ms_mean`.
    pub ready_ms_max: f64,
}

impl CameraCounts {
    /// Counts one frame detected in `expose_s` and ready `ready_s` after its stamp.
    fn frame_ready(&mut self, expose_s: f64, ready_s: f64) {
        self.exposed += 1;
        let n = self.exposed as f64;
        self.expose_ms_mean += (expose_s * 1e3 - self.expose_ms_mean) / n;
        self.ready_ms_mean += (ready_s * 1e3 - self.ready_ms_mean) / n;
        self.expose_ms_max = self.expose_ms_max.max(expose_s * 1e3);
        self.ready_ms_max = self.ready_ms_max.max(ready_s * 1e3);
    }
}

/// What a camera node did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CameraNodeSummary {
    /// Per camera.
    pub cameras: Vec<CameraCounts>,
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

/// A frame detected and waiting for its delivery time.
struct Detected {
    frame: Frame,
    message: DetectionsMessage,
    /// The camera thread's time on it (s, wall clock).
    expose_s: f64,
}

/// What a camera's thread needs to expose and detect a frame: the camera with its truth and
/// noise, the detector, and the scene with the arm's kinematics.
struct Exposer {
    sim: SimulatedCamera,
    detector: TagDetector,
    scene: VisualScene,
    tags: Vec<AprilTag>,
    model: Model,
}

impl Exposer {
    /// Exposes frame `k` from the arm's motion in `history` (which covers its exposure) and
    /// detects in it; an error names what failed.
    fn expose(&mut self, k: u64, history: &JointHistory) -> anyhow::Result<Detected> {
        let started = std::time::Instant::now();
        let model = &self.model;
        let frame = self
            .sim
            .capture(k, &self.scene, |t| history.at(t).map(|q| model.fk(&q)))
            .with_context(|| format!("frame {k} not exposed"))?;
        let nominal = self.sim.spec().camera;
        let flange = history.at(frame.stamp_s).map(|q| model.fk(&q));
        let (sim, scene, stamp_s) = (&self.sim, &self.scene, frame.stamp_s);
        let truth = |id: u16| {
            let placed = scene.tags.iter().find(|t| t.tag.id == id)?;
            let camera = sim.true_mount().base_from_camera(&flange?);
            Some(camera.inverse() * placed.base_from_tag_at(stamp_s))
        };
        let message = detections_message(&frame, &mut self.detector, &nominal, &self.tags, truth)
            .with_context(|| format!("frame {k} not detected"))?;
        Ok(Detected {
            frame,
            message,
            expose_s: started.elapsed().as_secs_f64(),
        })
    }
}

/// One camera as the node's thread sees it: its timing, its thread, what waits for delivery.
struct Camera {
    spec: CameraSpec,
    next_frame: Option<u64>,
    /// A frame is with the camera's thread.
    busy: bool,
    jobs: Option<std::sync::mpsc::SyncSender<(u64, JointHistory)>>,
    results: std::sync::mpsc::Receiver<anyhow::Result<Detected>>,
    thread: Option<JoinHandle<()>>,
    waiting: VecDeque<Detected>,
    detections_key: String,
    image_key: String,
    counts: CameraCounts,
    last_message: Option<DetectionsMessage>,
}

impl Camera {
    /// Starts the camera's thread.
    fn start(
        spec: CameraSpec,
        scene: &VisualScene,
        model: &Model,
        keys: &Keys,
    ) -> anyhow::Result<Self> {
        let name = spec.name.clone();
        let mut exposer = Exposer {
            detector: TagDetector::new(spec.camera.width, spec.camera.height)?,
            sim: SimulatedCamera::new(spec.clone())
                .with_context(|| format!("the {name} camera"))?,
            scene: scene.clone(),
            tags: scene.tags.iter().map(|t| t.tag.clone()).collect(),
            model: model.clone(),
        };
        let (jobs, job_rx) = std::sync::mpsc::sync_channel::<(u64, JointHistory)>(1);
        let (result_tx, results) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name(format!("puma-camera-{name}"))
            .spawn(move || {
                for (k, history) in job_rx {
                    if result_tx.send(exposer.expose(k, &history)).is_err() {
                        return;
                    }
                }
            })
            .with_context(|| format!("starting the {name} camera's thread"))?;
        Ok(Self {
            detections_key: keys.camera_detections(&name),
            image_key: keys.camera_image(&name),
            counts: CameraCounts {
                name,
                ..CameraCounts::default()
            },
            spec,
            next_frame: None,
            busy: false,
            jobs: Some(jobs),
            results,
            thread: Some(thread),
            waiting: VecDeque::new(),
            last_message: None,
        })
    }

    /// Takes what the camera's thread finished, `now_s` on the arm's clock.
    fn collect(&mut self, now_s: f64) {
        while let Ok(result) = self.results.try_recv() {
            self.busy = false;
            match result {
                Ok(detected) => {
                    if !detected.message.tags.is_empty() {
                        self.counts.detected += 1;
                    }
                    if now_s > self.spec.delivery_s(detected.frame.frame) {
                        self.counts.late += 1;
                    }
                    self.counts
                        .frame_ready(detected.expose_s, now_s - detected.frame.stamp_s);
                    self.waiting.push_back(detected);
                }
                Err(e) => {
                    if self.counts.capture_errors == 0 {
                        eprintln!("puma cameras: {}: {e:#}", self.counts.name);
                    }
                    self.counts.capture_errors += 1;
                }
            }
        }
    }

    /// Hands the next frame to the camera's thread once the history (`history`) covers its
    /// exposure and the thread is free. When the thread was still busy as later exposures
    /// ended, the frames in between are dropped (and counted) and the newest ended exposure is
    /// taken, as a camera driver read by a slow reader keeps only its newest frame: a servo
    /// wants the freshest frame, and a backlog of old ones would only age every later one.
    fn dispatch(&mut self, history: &JointHistory) {
        let (Some(earliest_s), Some(latest_s)) = (history.earliest_s(), history.latest_s()) else {
            return;
        };
        if self.busy {
            return;
        }
        let next = *self
            .next_frame
            .get_or_insert_with(|| self.spec.first_frame_after(earliest_s));
        let newest = self.spec.newest_ended_by(latest_s);
        let next = if newest > next {
            self.counts.dropped += newest - next;
            newest
        } else {
            next
        };
        let (stamp_s, half) = (self.spec.stamp_s(next), self.spec.exposure_s / 2.0);
        if stamp_s + half > latest_s {
            self.next_frame = Some(next);
            return;
        }
        let span = history.span(stamp_s - half, stamp_s + half);
        match self.jobs.as_ref().map(|jobs| jobs.send((next, span))) {
            Some(Ok(())) => self.busy = true,
            // The camera's thread is gone (it panicked): every frame is an error from now on.
            _ => {
                if self.counts.capture_errors == 0 {
                    eprintln!(
                        "puma cameras: {}: the camera's thread ended",
                        self.counts.name
                    );
                }
                self.counts.capture_errors += 1;
            }
        }
        self.next_frame = Some(next + 1);
    }

    /// Stops the camera's thread.
    fn stop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The running node.
pub struct CameraNode(NodeThread<CameraNodeSummary>);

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
        let mut cameras = specs
            .into_iter()
            .map(|spec| Camera::start(spec, &scene, &model, keys))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let session = session.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let image_every = image_every.max(1);
        let (images, encoder) = image_encoder(&session)?;
        let thread = std::thread::Builder::new()
            .name("puma-cameras".into())
            .spawn(move || -> anyhow::Result<CameraNodeSummary> {
                let mut history = JointHistory::default();
                let mut clock = ArmClock::default();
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
                    joints.drain(&mut history, &mut clock);
                    let Some(now_s) = clock.now_s() else {
                        std::thread::sleep(Duration::from_millis(1));
                        continue;
                    };
                    for cam in &mut cameras {
                        cam.collect(now_s);
                        while cam
                            .waiting
                            .front()
                            .is_some_and(|d| cam.spec.delivery_s(d.frame.frame) <= now_s)
                        {
                            let Detected { frame, message, .. } =
                                cam.waiting.pop_front().expect("checked");
                            // An injected fault: a frozen camera repeats its last message, a
                            // dropped one says nothing more.
                            let message = match camera_fault {
                                Some(CameraFault::Drop { from_s }) if frame.stamp_s >= from_s => {
                                    cam.counts.faulted += 1;
                                    continue;
                                }
                                Some(CameraFault::Freeze { from_s }) if frame.stamp_s >= from_s => {
                                    cam.counts.faulted += 1;
                                    cam.last_message.clone().unwrap_or(message)
                                }
                                _ => message,
                            };
                            put(&cam.detections_key, serde_json::to_string(&message)?);
                            cam.last_message = Some(message);
                            cam.counts.published += 1;
                            // The image for viewers is encoded on its own thread. A viewer's
                            // image the encoder is still busy for is skipped (and counted).
                            if frame.frame % image_every == 0 {
                                match images.try_send((cam.image_key.clone(), frame)) {
                                    Ok(()) => cam.counts.images += 1,
                                    Err(_) => summary.images_skipped += 1,
                                }
                            }
                        }
                        cam.dispatch(&history);
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                for cam in &mut cameras {
                    cam.stop();
                }
                summary.cameras = cameras.into_iter().map(|c| c.counts).collect();
                drop(images);
                summary.publish_errors += encoder
                    .join()
                    .map_err(|_| anyhow::anyhow!("the image encoder panicked"))??;
                Ok(summary)
            })
            .context("starting the camera thread")?;
        Ok(Self(NodeThread::new(stop, thread, "camera thread")))
    }

    /// Stops the node and reports.
    pub fn shutdown(self) -> anyhow::Result<CameraNodeSummary> {
        self.0.shutdown()
    }
}
