//! The vision tasks: `hand-eye`, `visual-servo` and `track`.
//!
//! They run on the task side at the camera's rate, from the camera node's detections (never its
//! pixels), and move the arm only through the loop's stream, so through its dead-man, shaping
//! and supervisor. Each frame is paired with the joint angles measured at its exposure's stamp
//! (a history of the states this thread reads), so the latency is compensated with the arm's
//! own motion since (see `puma_vision::servo_controller`).

use std::time::{Duration, Instant};

use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector2, Vector3, Vector4};
use puma_model::rotation::angle_between;
use puma_model::{JointVector, Pose};
use puma_vision::{
    camera_pose_error, corner_errors, estimate_tag_pose, solve_eye_in_hand, stations_around,
    AprilTag, CameraPose, Decision, DetectionsMessage, HandEyeStation, InteractionChoice,
    JointHistory, MountKind, PbvsFormulation, VisualLaw, VisualServoController,
    VisualServoSettings,
};

use super::{TaskOutcome, Worker, POLL, SETTLE_S};
use crate::camera_feed::TaskCamera;
use crate::error::TaskError;
use crate::requests::{HandEyeTask, LawName, MountChoice, VisualGoal, VisualServoTask};
use crate::vision_report::{HandEyeReport, StationResidualReport, VisionEvaluation};
use crate::wire::{ArmState, ControlRequest};

/// Longest wait for a camera's next frame (wall clock): a silent camera node is an error.
const FRAME_WAIT: Duration = Duration::from_secs(2);
/// Frames averaged at each hand-eye station.
const FRAMES_PER_STATION: usize = 8;
/// Longest wait for the arm to come to rest after a servo ends (wall clock).
const STOP_WAIT: Duration = Duration::from_secs(5);
/// How often the servo re-sends its twist between frames: a quarter of the loop's default
/// stream dead-man (`ServoConfig::deadman_s`, 0.1 s), so that a late frame never ends the
/// stream while the commander is alive.
const STREAM_REFRESH: Duration = Duration::from_millis(25);

/// The mean of nearby poses: the mean translation and the normalised mean of the quaternions
/// (each turned to the first's hemisphere), which is the rotation mean to second order for
/// rotations this close (Markley et al. 2007).
fn mean_pose(poses: &[Pose]) -> Option<Pose> {
    let first = UnitQuaternion::from_rotation_matrix(&poses.first()?.rotation);
    let mut q_sum = Vector4::zeros();
    let mut t_sum = Vector3::zeros();
    for p in poses {
        let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
        let sign = if q.coords.dot(&first.coords) < 0.0 {
            -1.0
        } else {
            1.0
        };
        q_sum += q.coords * sign;
        t_sum += p.translation.vector;
    }
    let q = UnitQuaternion::from_quaternion(Quaternion::from(q_sum));
    Some(Pose::from_parts(
        Translation3::from(t_sum / poses.len() as f64),
        q.to_rotation_matrix(),
    ))
}

impl Worker {
    /// The camera `name`, if it is on the flange, and the tag asked for.
    fn flange_camera(
        &self,
        name: &str,
        tag_id: Option<u16>,
    ) -> Result<(TaskCamera, AprilTag), TaskError> {
        if self.cameras.is_none() {
            return Err(TaskError::rejected(
                "this task node has no camera feed: start it with cameras (puma serve, puma node task)",
            ));
        }
        let camera = self.vision.camera(name)?.clone();
        if camera.mount.kind() != MountKind::EyeInHand {
            return Err(TaskError::invalid(
                "camera",
                format!(
                    "the {name} camera is fixed in the world: the vision tasks servo and calibrate a camera on the flange (hand)"
                ),
            ));
        }
        let id = match tag_id {
            Some(id) => id,
            None => self
                .vision
                .tags
                .first()
                .map(|t| t.id)
                .ok_or_else(|| TaskError::invalid("tag_id", "the scene has no tags"))?,
        };
        let tag = self.vision.tag(id)?.clone();
        Ok((camera, tag))
    }

    /// The flange's pose at `q` (the model's forward kinematics end at the tool).
    fn flange_at(&self, q: &JointVector) -> Pose {
        self.model.fk(q) * self.model.tool().inverse()
    }

    /// Reads the state and keeps its measured joints in `history`.
    fn poll_into(&mut self, history: &mut JointHistory) -> Result<ArmState, TaskError> {
        let s = self.link.state()?;
        history.push(s.t_s, JointVector::from(s.q_rad));
        Ok(s)
    }

    /// The newest detections of `camera`.
    fn latest_detections(&mut self, camera: &str) -> Option<DetectionsMessage> {
        self.cameras.as_mut().and_then(|f| f.latest(camera))
    }

    /// Waits for a frame of `camera` exposed after `after_s` (arm clock) whose stamp the
    /// history covers; a cancel ends the wait.
    fn next_frame(
        &mut self,
        camera: &str,
        after_s: f64,
        history: &mut JointHistory,
    ) -> Result<DetectionsMessage, TaskError> {
        let started = Instant::now();
        loop {
            self.drain();
            if let Some(why) = &self.cancel_current {
                return Err(TaskError::cancelled(why.clone()));
            }
            self.poll_into(history)?;
            if let Some(m) = self.latest_detections(camera) {
                if m.stamp_s > after_s && history.at(m.stamp_s).is_some() {
                    return Ok(m);
                }
            }
            if started.elapsed() > FRAME_WAIT {
                return Err(TaskError::link(format!(
                    "no frame from the {camera} camera within {} s: is its camera node running?",
                    FRAME_WAIT.as_secs()
                )));
            }
            std::thread::sleep(POLL);
        }
    }

    /// The hand-eye calibration of a camera on the flange.
    pub(super) fn hand_eye(
        &mut self,
        id: u64,
        name: &str,
        task: &HandEyeTask,
    ) -> Result<TaskOutcome, TaskError> {
        let (camera, tag) = self.flange_camera(&task.camera, task.tag_id)?;
        self.release_force()?;
        self.settle()?;
        let nominal = *camera.mount.pose();
        let mut history = JointHistory::default();
        let here = self.poll_into(&mut history)?;
        let home = JointVector::from(here.q_des_rad);
        // Where the tag is, from the view at hand through the nominal mount: the stations are
        // planned around it (no knowledge of the scene beyond the tag's id and size).
        let first = self.next_frame(&camera.name, here.t_s, &mut history)?;
        let seen = first.tag(tag.id).ok_or_else(|| {
            TaskError::rejected(format!(
                "the {} camera does not see tag {} from here: bring the tag into view first",
                camera.name, tag.id
            ))
        })?;
        let camera_from_tag = seen
            .pose_camera
            .to_pose()
            .map_err(|e| TaskError::link(e.to_string()))?;
        let q_then = history.at(first.stamp_s).expect("checked by next_frame");
        let base_from_tag = self.flange_at(&q_then) * nominal * camera_from_tag;
        let ahead = Pose::translation(0.0, 0.0, task.distance_m);
        let goal_camera = base_from_tag * ahead.inverse();
        let mut stations = Vec::new();
        let mut near = home;
        for base_from_camera in
            stations_around(&base_from_tag, &goal_camera, task.distance_m, task.stations)
        {
            let flange = base_from_camera * nominal.inverse();
            let tool = flange * self.model.tool();
            let Ok(solution) = self.model.ik_nearest(&tool, &near) else {
                continue;
            };
            let q = solution.q;
            let moved = self.move_to(id, name, q, None, task.speed_fraction)?;
            if !moved.ok {
                return Ok(moved);
            }
            self.settle()?;
            // A few frames at rest, their poses averaged: the detector's noise shrinks by the
            // root of their number.
            let mut after_s = self.poll_into(&mut history)?.t_s;
            let mut seen_from = Vec::new();
            let mut flange = None;
            for _ in 0..FRAMES_PER_STATION {
                let frame = self.next_frame(&camera.name, after_s, &mut history)?;
                after_s = frame.stamp_s;
                if let Some(pose) = frame.tag(tag.id).and_then(|t| t.pose_camera.to_pose().ok()) {
                    seen_from.push(pose);
                    let q_then = history.at(frame.stamp_s).expect("checked by next_frame");
                    flange.get_or_insert(self.flange_at(&q_then));
                }
            }
            if let (Some(camera_from_tag), Some(base_from_flange)) = (mean_pose(&seen_from), flange)
            {
                stations.push(HandEyeStation {
                    base_from_flange,
                    camera_from_tag,
                });
            }
            near = q;
        }
        let solution = solve_eye_in_hand(&stations)
            .map_err(|e| TaskError::infeasible(format!("hand-eye calibration: {e}")))?;

        // Back to where it started, then keep the result for the servos.
        let back = self.move_to(id, name, home, None, task.speed_fraction)?;
        if !back.ok {
            return Ok(back);
        }
        self.mounts
            .insert(camera.name.clone(), solution.flange_from_camera);
        let mut o = TaskOutcome::new(id, name);
        o.hand_eye = Some(HandEyeReport {
            camera: camera.name.clone(),
            tag_id: tag.id,
            flange_from_camera: CameraPose::from_pose(&solution.flange_from_camera),
            base_from_tag: CameraPose::from_pose(&solution.base_from_tag),
            stations_planned: task.stations,
            stations_used: stations.len(),
            residuals: solution
                .residuals
                .stations
                .iter()
                .map(|s| StationResidualReport {
                    translation_mm: s.translation_mm,
                    rotation_deg: s.rotation_deg,
                })
                .collect(),
            rms_station_translation_mm: solution.residuals.rms_station_translation_mm,
            rms_station_rotation_deg: solution.residuals.rms_station_rotation_deg,
            change_from_nominal_mm: (solution.flange_from_camera.translation.vector
                - nominal.translation.vector)
                .norm()
                * 1e3,
            change_from_nominal_deg: angle_between(
                &solution.flange_from_camera.rotation,
                &nominal.rotation,
            )
            .to_degrees(),
        });
        Ok(o)
    }

    /// A visual servo (`tracking` false: until converged) or a tracking (until cancelled or
    /// its duration).
    pub(super) fn visual_servo(
        &mut self,
        id: u64,
        name: &str,
        task: &VisualServoTask,
        tracking: bool,
    ) -> Result<TaskOutcome, TaskError> {
        let (camera, tag) = self.flange_camera(&task.camera, task.tag_id)?;
        let (flange_from_camera, mount) = match (task.mount, self.mounts.get(&camera.name)) {
            (MountChoice::Calibrated, Some(m)) => (*m, "calibrated"),
            _ => (*camera.mount.pose(), "nominal"),
        };
        let intrinsics = camera.camera;
        let desired = match task.goal {
            VisualGoal::PoseCamera(p) => p
                .to_pose()
                .map_err(|e| TaskError::invalid("goal.pose_camera", e.to_string()))?,
            VisualGoal::CornersPx(c) => {
                let corners = c.map(|[x, y]| Vector2::new(x, y));
                estimate_tag_pose(&intrinsics, &tag, &corners)
                    .map_err(|e| TaskError::infeasible(format!("goal.corners_px: {e}")))?
                    .camera_from_tag
            }
        };
        let goal_px = tag
            .corner_pixels(&intrinsics, &desired)
            .filter(|c| {
                c.iter().all(|p| {
                    p.x >= 0.0
                        && p.y >= 0.0
                        && p.x <= intrinsics.width as f64 - 1.0
                        && p.y <= intrinsics.height as f64 - 1.0
                })
            })
            .ok_or_else(|| {
                TaskError::infeasible(format!(
                    "the goal puts the tag's corners outside the {}x{} image",
                    intrinsics.width, intrinsics.height
                ))
            })?;
        let law = match task.law {
            LawName::Ibvs => VisualLaw::Ibvs(InteractionChoice::Mean),
            LawName::Pbvs => VisualLaw::Pbvs(PbvsFormulation::CameraStraightLine),
        };
        let settings = VisualServoSettings {
            gain_per_s: task.gain_per_s,
            max_linear_m_s: task.max_linear_m_s,
            max_angular_rad_s: task.max_angular_rad_s,
            threshold_px: task.threshold_px,
            settle_s: task.settle_s,
            tool_in_flange_m: self.model.tool().translation.vector,
            stop_when_converged: !tracking,
            follow_target_motion: tracking,
            max_data_age_s: task.max_data_age_s,
            ..VisualServoSettings::default()
        };
        let mut controller = VisualServoController::new(
            intrinsics,
            &tag,
            desired,
            law,
            flange_from_camera,
            settings,
        )
        .map_err(|e| TaskError::invalid("visual-servo", e.to_string()))?;
        self.release_force()?;
        self.settle()?;
        let mut history = JointHistory::default();
        // The servo starts with a frame in hand whose exposure the history covers: the joints
        // at its stamp are known (a frame exposed before the history began is of no use).
        let watching_from = self.poll_into(&mut history)?.t_s;
        self.next_frame(&camera.name, watching_from, &mut history)?;
        let start = self.poll_into(&mut history)?;
        let start_s = start.t_s;
        controller.start(start_s);
        let camera_in_base =
            |w: &Self, q: &JointVector| (w.flange_at(q) * flange_from_camera).translation.vector;
        let mut last_camera = camera_in_base(self, &JointVector::from(start.q_rad));
        let mut path_length_m = 0.0;
        let mut peak_speed: f64 = 0.0;
        let mut last_frame = None;
        let mut latency = (0.0, 0u64);
        let mut max_data_age_s: f64 = 0.0;
        let mut streamed = false;
        // The last twist streamed, when it was sent, and the stamp of the frame it came from.
        let mut last_twist: Option<([f64; 6], Instant, f64)> = None;
        let mut seen_streaming = false;
        let mut under_since_s: Option<f64> = None;
        let mut lags = Vec::new();
        let mut last_errors = None;
        let mut lost: Option<(f64, f64, JointVector)> = None;
        let ended = 'servo: loop {
            std::thread::sleep(POLL);
            self.link.beat();
            self.drain();
            if self.cancel_current.is_some() || self.shutdown {
                break "cancelled";
            }
            let s = self.poll_into(&mut history)?;
            let q_now = JointVector::from(s.q_rad);
            if matches!(s.state.as_str(), "fault" | "emergency-stop") {
                break "fault";
            }
            // Over the network the stream starts a state or two after the first command: it
            // has ended only once it was seen running.
            seen_streaming |= s.state == "streaming";
            if seen_streaming && s.state != "streaming" {
                break "stream-ended";
            }
            for v in s.qd_rad_s {
                peak_speed = peak_speed.max(v.abs());
            }
            let p = camera_in_base(self, &q_now);
            path_length_m += (p - last_camera).norm();
            last_camera = p;
            if task
                .time_limit_s
                .is_some_and(|limit| s.t_s - start_s > limit)
            {
                break "time";
            }
            let fresh = self
                .latest_detections(&camera.name)
                .filter(|m| last_frame.is_none_or(|f| m.frame > f));
            let decision = match fresh {
                // A frame newer than the newest state (the state lags over the network): its
                // stamp's joints come with the next states.
                Some(m) if history.latest_s().is_some_and(|l| m.stamp_s > l) => {
                    controller.check_age(s.t_s)
                }
                Some(m) => {
                    last_frame = Some(m.frame);
                    let mut sighting = m.sighting(tag.id);
                    let then = history.at(m.stamp_s);
                    if then.is_none() {
                        // Older than the history: unusable, as the controller would judge it.
                        sighting.corners_px = None;
                    }
                    let flange_now = self.flange_at(&q_now);
                    let flange_then = then.map(|q| self.flange_at(&q)).unwrap_or(flange_now);
                    let step = controller
                        .on_frame(&sighting, &flange_then, &flange_now, s.t_s)
                        .map_err(|e| TaskError::fault(format!("the visual servo: {e}")))?;
                    if step.mean_error_px.is_finite() {
                        last_errors = Some((step.mean_error_px, step.max_error_px));
                        latency.0 += s.t_s - m.stamp_s;
                        latency.1 += 1;
                        if step.mean_error_px < task.threshold_px {
                            under_since_s.get_or_insert(m.stamp_s - start_s);
                        } else {
                            under_since_s = None;
                        }
                        if tracking && m.stamp_s - start_s >= 1.0 {
                            lags.push(step.mean_error_px);
                        }
                    }
                    if let Decision::Stream(twist) = step.decision {
                        max_data_age_s = max_data_age_s.max(s.t_s - m.stamp_s);
                        self.link.stream(twist.to_array())?;
                        last_twist = Some((twist.to_array(), Instant::now(), m.stamp_s));
                        streamed = true;
                    }
                    step.decision
                }
                None => controller.check_age(s.t_s),
            };
            // Between frames the arm runs the last twist, the data it came from still within
            // its age limit (`Keep`). The stream's dead-man watches this commander, not the
            // camera: re-sent, the twist keeps it alive while frames are merely late, and the
            // age limit alone decides when the camera's data is too old to act on.
            if let (Decision::Keep, Some((twist, sent, stamp_s))) = (&decision, &mut last_twist) {
                if sent.elapsed() >= STREAM_REFRESH {
                    max_data_age_s = max_data_age_s.max(s.t_s - *stamp_s);
                    self.link.stream(*twist)?;
                    *sent = Instant::now();
                }
            }
            match decision {
                Decision::Converged => break 'servo "converged",
                Decision::Lost { age_s } => {
                    lost = Some((s.t_s - start_s, age_s, q_now));
                    break 'servo "target-lost";
                }
                Decision::Stream(_) | Decision::Keep => {}
            }
        };
        // The controlled stop: the stream ends, the loop decelerates and holds.
        let end_s = history.latest_s().unwrap_or(start_s);
        if streamed {
            self.link.stream([0.0; 6])?;
            // Refused only when the arm already left the stream (its dead-man, a fault).
            let _ = self.link.request(&ControlRequest::Stop);
        }
        let waited = Instant::now();
        let mut rest = self.link.state()?;
        while !matches!(
            rest.state.as_str(),
            "holding" | "fault" | "emergency-stop" | "powered-off"
        ) && waited.elapsed() < STOP_WAIT
        {
            std::thread::sleep(POLL);
            rest = self.poll_into(&mut history)?;
        }
        let rest_s = rest.t_s;
        while rest.t_s - rest_s < SETTLE_S && waited.elapsed() < STOP_WAIT {
            std::thread::sleep(POLL);
            rest = self.poll_into(&mut history)?;
        }
        let travel_after_lost_m = lost.map(|(_, _, q)| {
            (camera_in_base(self, &JointVector::from(rest.q_rad)) - camera_in_base(self, &q)).norm()
        });
        // The final figures from a frame exposed at rest (a cancelled task's too: what it
        // left). A camera that is gone leaves them empty.
        let final_frame = if ended == "fault" {
            None
        } else {
            let why = self.cancel_current.take();
            let frame = self.next_frame(&camera.name, rest.t_s, &mut history).ok();
            self.cancel_current = why;
            frame
        };
        let final_tag = final_frame.as_ref().and_then(|m| m.tag(tag.id));
        let final_errors = final_tag.map(|t| corner_errors(&t.corners(), &goal_px));
        let truth_errors = final_tag
            .and_then(|t| t.true_pose_camera)
            .and_then(|p| p.to_pose().ok())
            .map(|p| camera_pose_error(&p, &desired));
        let rms = |v: &[f64]| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt();
        let evaluation = VisionEvaluation {
            camera: camera.name.clone(),
            tag_id: tag.id,
            law: task.law,
            controller: start.controller.clone(),
            mount: mount.into(),
            ended: ended.into(),
            converged: ended == "converged",
            convergence_s: under_since_s.filter(|_| ended == "converged"),
            duration_s: end_s - start_s,
            final_corner_error_px: last_errors.map(|e: (f64, f64)| e.0),
            max_corner_error_px: last_errors.map(|e| e.1),
            rest_corner_error_px: final_errors.map(|e| e.0),
            goal_corners_px: goal_px.map(|p| [p.x, p.y]),
            final_position_error_mm: truth_errors.map(|e| e.0),
            final_rotation_error_deg: truth_errors.map(|e| e.1),
            path_length_m,
            peak_joint_speed_rad_s: peak_speed,
            frames_used: controller.frames_used,
            frames_dropped: controller.frames_dropped,
            detection_latency_s: (latency.1 > 0).then(|| latency.0 / latency.1 as f64),
            max_data_age_s,
            lost_at_s: lost.map(|l| l.0),
            data_age_at_loss_s: lost.map(|l| l.1),
            travel_after_lost_m,
            rms_lag_px: (!lags.is_empty()).then(|| rms(&lags)),
            max_lag_px: lags.iter().copied().reduce(f64::max),
            target_speed_m_s: controller.target_velocity_m_s().norm(),
        };
        let mut o = TaskOutcome::new(id, name);
        let error = match ended {
            "converged" => None,
            "time" | "cancelled" if tracking => None,
            "time" => Some(TaskError::infeasible(format!(
                "not converged within {} s (mean corner error at rest {} px)",
                task.time_limit_s.unwrap_or_default(),
                final_errors.map_or("unknown".into(), |e| format!("{:.2}", e.0))
            ))),
            "cancelled" => Some(TaskError::cancelled(
                self.cancel_current
                    .clone()
                    .unwrap_or_else(|| "the task executor is shutting down".into()),
            )),
            "target-lost" => Some(TaskError::fault(format!(
                "target lost: tag {} not seen for {:.3} s (the limit is {} s); the arm was stopped",
                tag.id,
                lost.map_or(0.0, |l| l.1),
                controller.settings().max_data_age_s
            ))),
            "stream-ended" => Some(TaskError::fault(format!(
                "the arm left the stream by itself ({}): its dead-man or a limit",
                rest.state
            ))),
            _ => Some(TaskError::fault(format!(
                "the arm faulted during the servo: {}",
                rest.fault_detail
                    .clone()
                    .unwrap_or_else(|| rest.state.clone())
            ))),
        };
        if let Some(e) = error {
            o.ok = false;
            o.error = Some(e);
        }
        o.vision = Some(evaluation);
        Ok(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn the_mean_of_poses_is_their_middle() {
        let a = Pose::from_parts(
            Translation3::new(0.0, 0.0, 0.4),
            Rotation3::from_axis_angle(&Vector3::x_axis(), 0.01),
        );
        let b = Pose::from_parts(
            Translation3::new(0.002, 0.0, 0.4),
            Rotation3::from_axis_angle(&Vector3::x_axis(), 0.03),
        );
        let m = mean_pose(&[a, b]).unwrap();
        assert!((m.translation.vector - Vector3::new(0.001, 0.0, 0.4)).norm() < 1e-12);
        let expected = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.02);
        assert!(angle_between(&m.rotation, &expected) < 1e-9);
        assert!(mean_pose(&[]).is_none());
    }

    #[test]
    fn the_pose_error_is_the_camera_against_its_goal_in_the_tag_frame() {
        let desired = Pose::translation(0.0, 0.0, 0.4);
        // The camera 3 mm to the side and 4 mm nearer: 5 mm; turned 2 deg about its axis.
        let actual = Pose::from_parts(
            Translation3::new(-0.003, 0.0, 0.396),
            Rotation3::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()),
        );
        let (mm, deg) = camera_pose_error(&actual, &desired);
        assert!((deg - 2.0).abs() < 1e-9, "{deg}");
        // The tag-frame position of the camera is rotated by the 2 deg too.
        let camera_in_tag = actual.inverse().translation.vector;
        let expected = (camera_in_tag - Vector3::new(0.0, 0.0, -0.4)).norm() * 1e3;
        assert!(
            (mm - expected).abs() < 1e-9 && (4.9..5.1).contains(&mm),
            "{mm}"
        );
        let goal = [Vector2::new(0.0, 0.0); 4];
        let corners = [
            Vector2::new(3.0, 4.0),
            Vector2::new(0.0, 1.0),
            Vector2::new(0.0, 0.0),
            Vector2::new(0.0, 0.0),
        ];
        assert_eq!(corner_errors(&corners, &goal), (1.5, 5.0));
    }
}
