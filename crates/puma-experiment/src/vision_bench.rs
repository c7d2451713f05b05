//! The simulated arm and its camera on one clock: the loop runs tick by tick, the camera
//! exposes each frame from the arm's true motion over its exposure and delivers it a latency
//! later, and the detector (the same path a real camera's frames take) turns it into what the
//! vision controllers see. Deterministic: nothing depends on the wall clock.
//!
//! The bench keeps two histories of the joint angles: the plant's truth (what the camera's
//! pictures are made from, never shown to a controller) and the loop's measurement (what a
//! controller may use, e.g. to compensate the camera's latency with the arm's motion since
//! the exposure).

use std::collections::VecDeque;

use anyhow::Context as _;
use nalgebra::Vector2;
use puma_control::AnyController;
use puma_model::{JointVector, Model, Pose};
use puma_servo::{Command, ServoHandle, ServoLoop, ServoState};
use puma_sim::SimulatedArm;
use puma_traj::JointMove;
use puma_vision::{
    estimate_tag_pose, AprilTag, Frame, JointHistory, SimulatedCamera, TagDetection, TagDetector,
    TagPose, VisualScene,
};

/// One frame as the task side receives it, with the truth beside it for the evaluation.
#[derive(Debug, Clone)]
pub struct Observation {
    /// The frame's number.
    pub frame: u64,
    /// The centre of its exposure (s, arm clock).
    pub stamp_s: f64,
    /// When it arrived (s).
    pub delivered_s: f64,
    /// The tag seen (the one the scene places first), if it was.
    pub detection: Option<TagDetection>,
    /// Its pose from the corners through the intrinsics believed (nominal until calibrated).
    pub pose: Option<TagPose>,
    /// The truth: the tag's frame in the true camera frame at the stamp.
    pub true_camera_from_tag: Pose,
    /// The truth: where the tag's corners project through the true camera at the stamp
    /// (`None` when a corner is behind it).
    pub true_corners_px: Option<[Vector2<f64>; 4]>,
}

/// The arm, its camera, the scene and the detector.
pub struct VisionBench {
    /// The servo loop of the simulated arm.
    pub servo: ServoLoop<SimulatedArm, AnyController>,
    /// The loop's command handle (moves, the stream).
    pub handle: ServoHandle<AnyController>,
    /// The controllers' model (kinematics for planning and latency compensation).
    pub model: Model,
    /// The camera.
    pub camera: SimulatedCamera,
    /// What it looks at.
    pub scene: VisualScene,
    /// The first tag of the scene, the one the controllers servo on.
    pub tag: AprilTag,
    detector: TagDetector,
    /// The intrinsics the poses are estimated with: the nominal ones until a calibration.
    intrinsics: puma_vision::PinholeCamera,
    truth: JointHistory,
    measured: JointHistory,
    next_frame: u64,
    in_flight: VecDeque<Frame>,
    /// Frames exposed so far.
    pub frames_exposed: u64,
    /// Frames the detector found the tag in.
    pub frames_detected: u64,
    /// Frames when the camera was told to freeze or drop (fault injection): delivered again
    /// (freeze) or never (drop).
    pub camera_fault: Option<CameraFault>,
    last_delivered: Option<Frame>,
}

/// The camera faults the bench injects.
pub use puma_vision::CameraFault;

impl VisionBench {
    /// The bench around a loop already made (not yet calibrated).
    pub fn new(
        mut servo: ServoLoop<SimulatedArm, AnyController>,
        camera: SimulatedCamera,
        scene: VisualScene,
    ) -> anyhow::Result<Self> {
        scene.validate()?;
        let tag = scene
            .tags
            .first()
            .map(|t| t.tag.clone())
            .context("the scene has no tag")?;
        let handle = servo
            .take_handle()
            .context("the loop's command handle was taken")?;
        let model = servo.model().clone();
        let intrinsics = camera.spec().camera;
        let detector = TagDetector::new(intrinsics.width, intrinsics.height)?;
        Ok(Self {
            servo,
            handle,
            model,
            camera,
            scene,
            tag,
            detector,
            intrinsics,
            truth: JointHistory::default(),
            measured: JointHistory::default(),
            next_frame: 0,
            in_flight: VecDeque::new(),
            frames_exposed: 0,
            frames_detected: 0,
            camera_fault: None,
            last_delivered: None,
        })
    }

    /// The arm's clock (s).
    pub fn now_s(&self) -> f64 {
        self.servo.status().t_s
    }

    /// The loop's state.
    pub fn state(&self) -> ServoState {
        self.servo.state()
    }

    /// The measured joint angles at `t_s` (the loop's own, as a controller may use them).
    pub fn measured_q_at(&self, t_s: f64) -> Option<JointVector> {
        self.measured.at(t_s)
    }

    /// The measured joint angles now.
    pub fn measured_q(&self) -> JointVector {
        JointVector::from(self.servo.status().q)
    }

    /// The true flange pose at `t_s` (for the evaluation only).
    pub fn true_base_from_flange_at(&self, t_s: f64) -> Option<Pose> {
        self.truth.at(t_s).map(|q| self.model.fk(&q))
    }

    /// Runs one tick; returns the frame delivered during it, if one was.
    pub fn tick(&mut self) -> anyhow::Result<Option<Observation>> {
        self.servo.run_ticks(1);
        self.handle.collect_garbage();
        let t = self.now_s();
        self.truth.push(t, self.servo.arm().true_q());
        self.measured.push(t, self.measured_q());
        // A frame whose exposure has ended is exposed now (from the history) and set on its
        // way.
        let half = self.camera.spec().exposure_s / 2.0;
        if self.next_frame == 0 && self.truth.len() == 1 {
            self.next_frame = self.camera.first_frame_after(t);
        }
        while self.camera.stamp_s(self.next_frame) + half <= t {
            let k = self.next_frame;
            self.next_frame += 1;
            let model = &self.model;
            let truth = &self.truth;
            let frame = self
                .camera
                .capture(k, &self.scene, |time| truth.at(time).map(|q| model.fk(&q)))
                .with_context(|| format!("exposing frame {k}"))?;
            self.frames_exposed += 1;
            self.in_flight.push_back(frame);
        }
        let due = self
            .in_flight
            .front()
            .is_some_and(|f| self.camera.delivery_s(f.frame) <= t + 1e-9);
        if !due {
            return Ok(None);
        }
        let frame = self.in_flight.pop_front().expect("checked");
        let frame = match self.camera_fault {
            Some(CameraFault::Drop { from_s }) if t >= from_s => return Ok(None),
            Some(CameraFault::Freeze { from_s }) if t >= from_s => match &self.last_delivered {
                Some(last) => last.clone(),
                None => frame,
            },
            _ => frame,
        };
        let observation = self.observe(&frame, t)?;
        self.last_delivered = Some(frame);
        Ok(Some(observation))
    }

    /// From now on, estimate the tag's pose with `camera` (a calibration's result).
    pub fn set_intrinsics(&mut self, camera: puma_vision::PinholeCamera) {
        self.intrinsics = camera;
    }

    /// Detects the tag in `frame` and estimates its pose with the intrinsics believed.
    fn observe(&mut self, frame: &Frame, delivered_s: f64) -> anyhow::Result<Observation> {
        let found = self.detector.detect(&frame.image)?;
        let detection = found.into_iter().find(|d| d.id == self.tag.id);
        let pose = detection
            .as_ref()
            .and_then(|d| estimate_tag_pose(&self.intrinsics, &self.tag, &d.corners_px).ok());
        if detection.is_some() {
            self.frames_detected += 1;
        }
        let flange = self
            .true_base_from_flange_at(frame.stamp_s)
            .context("the frame's stamp is outside the history")?;
        let base_from_camera = self.camera.true_mount().base_from_camera(&flange);
        let true_camera_from_tag =
            base_from_camera.inverse() * self.scene.tags[0].base_from_tag_at(frame.stamp_s);
        let true_corners_px = self
            .tag
            .corner_pixels(self.camera.true_camera(), &true_camera_from_tag);
        Ok(Observation {
            frame: frame.frame,
            stamp_s: frame.stamp_s,
            delivered_s,
            detection,
            pose,
            true_camera_from_tag,
            true_corners_px,
        })
    }

    /// Runs until the loop holds again after a command, at most `max_s`; observations that
    /// arrive meanwhile are dropped (the arm is not servoing).
    pub fn run_until_holding(&mut self, max_s: f64) -> anyhow::Result<()> {
        let until = self.now_s() + max_s;
        while self.now_s() < until {
            self.tick()?;
            if self.state() == ServoState::Holding {
                return Ok(());
            }
            if self.state().is_fault() {
                anyhow::bail!("the loop faulted: {:?}", self.servo.last_fault());
            }
        }
        anyhow::bail!("the loop did not come to hold within {max_s} s")
    }

    /// Runs for `seconds`, dropping observations.
    pub fn idle(&mut self, seconds: f64) -> anyhow::Result<()> {
        let until = self.now_s() + seconds;
        while self.now_s() < until {
            self.tick()?;
        }
        Ok(())
    }

    /// A joint move to `goal` over `duration_s`, then hold.
    pub fn move_to(&mut self, goal: JointVector, duration_s: f64) -> anyhow::Result<()> {
        let from = JointVector::from(self.servo.status().q_des);
        self.handle
            .send(Command::Move(Box::new(JointMove::with_duration(
                from, goal, duration_s,
            ))))
            .map_err(|_| anyhow::anyhow!("the loop's command queue is full"))?;
        // The command is taken on the next tick.
        self.tick()?;
        self.run_until_holding(duration_s + 5.0)
    }

    /// Stops the loop and closes its tick log.
    pub fn finish(self) -> std::io::Result<puma_servo::LogSummary> {
        self.servo.finish().map(|(_, summary, _)| summary)
    }

    /// The next frame whose exposure starts at or after now, delivered.
    pub fn next_observation(&mut self, max_s: f64) -> anyhow::Result<Observation> {
        let first = self.camera.first_frame_after(self.now_s());
        let until = self.now_s() + max_s;
        while self.now_s() < until {
            if let Some(o) = self.tick()? {
                if o.frame >= first {
                    return Ok(o);
                }
            }
        }
        anyhow::bail!("no frame within {max_s} s")
    }
}
