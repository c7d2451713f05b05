//! The visual-servo controller of a task: what to stream to the arm on each frame, when the
//! goal is reached, and when to stop because the target is no longer seen.
//!
//! It runs on the task side at the camera's rate. Each frame's detection is of its exposure,
//! a latency ago; the arm's measured joint angles at the exposure's stamp and now give the
//! camera's motion since (`camera_then_from_camera_now`), and the features are brought to now
//! before the law ([`crate::visual_servo`]) computes the camera's twist. That twist becomes the
//! tool point's twist in base axes, saturated, which the arm's stream takes (with its own
//! dead-man, speed and acceleration shaping, singularity robustness and joint-limit braking;
//! every motion still passes the safety supervisor).
//!
//! The goal is the corners' desired pixels (IBVS) or the tag's desired pose in the camera
//! frame (PBVS; its corners' pixels are the goal's pixels too). It is reached when the mean
//! distance of the detected corners from their goal pixels stays under the threshold for the
//! settle time. Data older than [`VisualServoSettings::max_data_age_s`] never moves the arm:
//! the controller answers [`Decision::Lost`], and the caller stops.

use nalgebra::{Vector2, Vector3};
use puma_model::Pose;

use crate::camera::PinholeCamera;
use crate::tag::AprilTag;
use crate::visual_servo::{
    camera_twist_to_tool_base, ibvs_control, pbvs_control, saturate_twist, IbvsFeatures, IbvsGoal,
    InteractionChoice, PbvsFormulation, Twist,
};
use crate::VisionError;

/// The law a controller runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VisualLaw {
    /// Image-based, on the four corners.
    Ibvs(InteractionChoice),
    /// Position-based, on the tag's pose.
    Pbvs(PbvsFormulation),
}

/// A visual-servo controller's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisualServoSettings {
    /// The law's gain, lambda (1/s).
    pub gain_per_s: f64,
    /// The largest linear speed of the camera's twist (m/s).
    pub max_linear_m_s: f64,
    /// The largest angular speed (rad/s).
    pub max_angular_rad_s: f64,
    /// Converged when the mean corner error is under this (px) ...
    pub threshold_px: f64,
    /// ... for this long (s).
    pub settle_s: f64,
    /// The oldest data that may move the arm (s, from the exposure's stamp).
    pub max_data_age_s: f64,
    /// Bring each detection to now with the arm's motion since its exposure.
    pub compensate_latency: bool,
    /// The tool point the arm's stream moves, in the flange frame (m).
    pub tool_in_flange_m: Vector3<f64>,
    /// Stop (answer [`Decision::Converged`]) once converged; off for tracking, which follows
    /// the target until cancelled.
    pub stop_when_converged: bool,
    /// Estimate the target's velocity in the base frame from successive sightings and move
    /// with it (C&H's `- L^+ de/dt` term for a moving target), predicting it over the latency
    /// too; without it a proportional law lags a target moving at `v` by about `v / lambda`.
    pub follow_target_motion: bool,
    /// Time constant of the target velocity's low-pass estimate (s).
    pub target_velocity_filter_s: f64,
}

impl Default for VisualServoSettings {
    /// Gain 2 /s (C&H's examples use 0.1-2 at video rate), at most 0.15 m/s and 0.6 rad/s,
    /// converged under 1 px for 0.5 s, data at most 100 ms old, latency compensated, the tool
    /// point at the flange.
    fn default() -> Self {
        Self {
            gain_per_s: 2.0,
            max_linear_m_s: 0.15,
            max_angular_rad_s: 0.6,
            threshold_px: 1.0,
            settle_s: 0.5,
            max_data_age_s: 0.1,
            compensate_latency: true,
            tool_in_flange_m: Vector3::zeros(),
            stop_when_converged: true,
            follow_target_motion: false,
            target_velocity_filter_s: 0.3,
        }
    }
}

/// What one frame showed of the tag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// The frame's number.
    pub frame: u64,
    /// The centre of its exposure (s, arm clock).
    pub stamp_s: f64,
    /// The detected corners (px), if the tag was found.
    pub corners_px: Option<[Vector2<f64>; 4]>,
    /// The tag's pose from them, if it could be estimated.
    pub camera_from_tag: Option<Pose>,
}

/// What the caller does now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Stream this twist of the tool point in base axes (m/s, rad/s).
    Stream(Twist),
    /// Keep streaming what was streamed last (nothing new to act on, the data still fresh).
    Keep,
    /// The goal is reached and held: stop streaming (stream zero and let the arm hold).
    Converged,
    /// The newest usable data is too old (the target lost, occluded, out of view, or the
    /// camera silent): stop the arm.
    Lost {
        /// Its age (s).
        age_s: f64,
    },
}

/// One frame's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameStep {
    /// What to do.
    pub decision: Decision,
    /// Mean distance of the detected corners from their goal pixels (px); NaN without them.
    pub mean_error_px: f64,
    /// The largest (px).
    pub max_error_px: f64,
    /// The camera's twist the law asked for, in the camera frame, before saturation.
    pub camera_twist: Twist,
}

/// Mean and largest distance of `corners` from `goal` (px): what convergence is judged on.
pub fn corner_errors(corners: &[Vector2<f64>; 4], goal: &[Vector2<f64>; 4]) -> (f64, f64) {
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    for k in 0..4 {
        let e = (corners[k] - goal[k]).norm();
        sum += e;
        max = max.max(e);
    }
    (sum / 4.0, max)
}

/// A camera's pose error against its goal relative to the tag: the camera's position in the
/// tag's frame against the goal's (mm), and the rotation between them (deg).
pub fn camera_pose_error(camera_from_tag: &Pose, desired_camera_from_tag: &Pose) -> (f64, f64) {
    let actual = camera_from_tag.inverse().translation.vector;
    let desired = desired_camera_from_tag.inverse().translation.vector;
    (
        (actual - desired).norm() * 1e3,
        puma_model::rotation::angle_between(
            &camera_from_tag.rotation,
            &desired_camera_from_tag.rotation,
        )
        .to_degrees(),
    )
}

/// The controller.
pub struct VisualServoController {
    camera: PinholeCamera,
    tag_corners_m: [Vector2<f64>; 4],
    law: VisualLaw,
    desired_camera_from_tag: Pose,
    goal: IbvsGoal,
    flange_from_camera: Pose,
    settings: VisualServoSettings,
    last_frame: Option<u64>,
    /// When the run started (s, arm clock): before any usable frame, data is as old as this.
    started_s: Option<f64>,
    last_fresh_stamp_s: Option<f64>,
    under_threshold_since_s: Option<f64>,
    /// The last sighting's tag position in the base frame and its stamp.
    last_tag_in_base: Option<(f64, Vector3<f64>)>,
    /// The target's estimated velocity in the base frame (m/s).
    target_velocity_m_s: Vector3<f64>,
    /// Frames whose detection moved the arm.
    pub frames_used: u64,
    /// Frames without a usable detection: the tag not found, or the frame already older than
    /// the data age limit (a frame repeated is not counted again).
    pub frames_dropped: u64,
}

impl VisualServoController {
    /// A controller for `tag`, seen through `camera` (the intrinsics the system believes: the
    /// nominal or calibrated ones) on the flange at `flange_from_camera` (the hand-eye
    /// calibration's result), bringing the tag to `desired_camera_from_tag` with `law`.
    pub fn new(
        camera: PinholeCamera,
        tag: &AprilTag,
        desired_camera_from_tag: Pose,
        law: VisualLaw,
        flange_from_camera: Pose,
        settings: VisualServoSettings,
    ) -> Result<Self, VisionError> {
        let tag_corners_m = tag.corners_m();
        let goal = IbvsGoal::from_pose(&camera, &tag_corners_m, &desired_camera_from_tag)?;
        for (field, v) in [
            ("gain_per_s", settings.gain_per_s),
            ("max_linear_m_s", settings.max_linear_m_s),
            ("max_angular_rad_s", settings.max_angular_rad_s),
            ("threshold_px", settings.threshold_px),
            ("settle_s", settings.settle_s),
            ("max_data_age_s", settings.max_data_age_s),
            (
                "target_velocity_filter_s",
                settings.target_velocity_filter_s,
            ),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(VisionError::Invalid {
                    field,
                    value: v,
                    expected: "a finite positive number",
                });
            }
        }
        Ok(Self {
            camera,
            tag_corners_m,
            law,
            desired_camera_from_tag,
            goal,
            flange_from_camera,
            settings,
            last_frame: None,
            started_s: None,
            last_fresh_stamp_s: None,
            under_threshold_since_s: None,
            last_tag_in_base: None,
            target_velocity_m_s: Vector3::zeros(),
            frames_used: 0,
            frames_dropped: 0,
        })
    }

    /// The goal's corner pixels.
    pub fn goal_pixels(&self) -> [Vector2<f64>; 4] {
        self.goal.features.pixels_px
    }

    /// The target's estimated velocity in the base frame (m/s).
    pub fn target_velocity_m_s(&self) -> Vector3<f64> {
        self.target_velocity_m_s
    }

    /// The settings.
    pub fn settings(&self) -> &VisualServoSettings {
        &self.settings
    }

    /// Marks the run's start (s, arm clock): no usable frame within the data age limit of it is
    /// a lost target. Without it the first call to [`Self::check_age`] or [`Self::on_frame`]
    /// marks it.
    pub fn start(&mut self, now_s: f64) {
        self.started_s = Some(now_s);
    }

    /// Between frames, at every tick: [`Decision::Lost`] once the newest usable data is older
    /// than the limit (or none ever came within that long of the start), else
    /// [`Decision::Keep`].
    pub fn check_age(&mut self, now_s: f64) -> Decision {
        let started = *self.started_s.get_or_insert(now_s);
        let since = self.last_fresh_stamp_s.unwrap_or(started);
        let age_s = now_s - since;
        if age_s > self.settings.max_data_age_s {
            Decision::Lost { age_s }
        } else {
            Decision::Keep
        }
    }

    /// One frame: `base_from_flange_then` and `_now` are the forward kinematics of the joint
    /// angles measured at the frame's stamp and now.
    pub fn on_frame(
        &mut self,
        sighting: &Sighting,
        base_from_flange_then: &Pose,
        base_from_flange_now: &Pose,
        now_s: f64,
    ) -> Result<FrameStep, VisionError> {
        self.started_s.get_or_insert(now_s);
        let repeated = self.last_frame.is_some_and(|f| sighting.frame <= f);
        // A frame that arrives already older than the limit (a node that fell behind, a network
        // that held it) never moves the arm.
        let stale = now_s - sighting.stamp_s > self.settings.max_data_age_s;
        let usable = match (sighting.corners_px, sighting.camera_from_tag) {
            (Some(c), Some(p)) if !repeated && !stale => Some((c, p)),
            _ => None,
        };
        let Some((corners_px, camera_then_from_tag)) = usable else {
            if !repeated {
                self.frames_dropped += 1;
            }
            self.under_threshold_since_s = None;
            return Ok(FrameStep {
                decision: self.check_age(now_s),
                mean_error_px: f64::NAN,
                max_error_px: f64::NAN,
                camera_twist: Twist::default(),
            });
        };
        self.last_frame = Some(sighting.frame);
        self.last_fresh_stamp_s = Some(sighting.stamp_s);
        // The measured corners against the goal's: what convergence is judged on.
        let (mean_error_px, max) = corner_errors(&corners_px, &self.goal.features.pixels_px);
        if mean_error_px < self.settings.threshold_px && self.settings.stop_when_converged {
            let since = *self.under_threshold_since_s.get_or_insert(sighting.stamp_s);
            if sighting.stamp_s - since >= self.settings.settle_s {
                self.frames_used += 1;
                return Ok(FrameStep {
                    decision: Decision::Converged,
                    mean_error_px,
                    max_error_px: max,
                    camera_twist: Twist::default(),
                });
            }
        } else {
            self.under_threshold_since_s = None;
        }
        // Where the tag is now, in the camera frame of now: through the base frame, with the
        // arm's motion since the exposure and, when following, the target's own.
        let base_from_camera_then = base_from_flange_then * self.flange_from_camera;
        let base_from_camera_now = base_from_flange_now * self.flange_from_camera;
        let base_from_tag_then = base_from_camera_then * camera_then_from_tag;
        let tag_in_base = base_from_tag_then.translation.vector;
        if let Some((t0, p0)) = self.last_tag_in_base {
            let dt = sighting.stamp_s - t0;
            if dt > 1e-6 {
                let measured = (tag_in_base - p0) / dt;
                let a = dt / (self.settings.target_velocity_filter_s + dt);
                self.target_velocity_m_s += (measured - self.target_velocity_m_s) * a;
            }
        }
        self.last_tag_in_base = Some((sighting.stamp_s, tag_in_base));
        let follow = self.settings.follow_target_motion;
        let camera_now_from_tag = if self.settings.compensate_latency {
            let mut base_from_tag_now = base_from_tag_then;
            if follow {
                base_from_tag_now.translation.vector +=
                    self.target_velocity_m_s * (now_s - sighting.stamp_s).max(0.0);
            }
            base_from_camera_now.inverse() * base_from_tag_now
        } else {
            camera_then_from_tag
        };
        let mut camera_twist = match self.law {
            VisualLaw::Ibvs(choice) => {
                let current = if self.settings.compensate_latency {
                    IbvsFeatures::from_pose(
                        &self.camera,
                        &self.tag_corners_m,
                        &camera_now_from_tag,
                    )?
                } else {
                    IbvsFeatures::from_pixels(
                        &self.camera,
                        &corners_px,
                        &self.tag_corners_m,
                        &camera_then_from_tag,
                    )?
                };
                // The mean matrix is singular for a square a quarter turn from its goal:
                // the current one takes over there.
                match ibvs_control(&self.goal, &current, choice, self.settings.gain_per_s) {
                    Ok(c) => c.twist,
                    Err(_) if choice != InteractionChoice::Current => {
                        ibvs_control(
                            &self.goal,
                            &current,
                            InteractionChoice::Current,
                            self.settings.gain_per_s,
                        )?
                        .twist
                    }
                    Err(e) => return Err(e),
                }
            }
            VisualLaw::Pbvs(formulation) => {
                pbvs_control(
                    &camera_now_from_tag,
                    &self.desired_camera_from_tag,
                    formulation,
                    self.settings.gain_per_s,
                )?
                .twist
            }
        };
        if follow {
            // Moving with the target: its velocity in the camera's axes.
            camera_twist.linear_m_s +=
                base_from_camera_now.rotation.inverse() * self.target_velocity_m_s;
        }
        let limited = saturate_twist(
            &camera_twist,
            self.settings.max_linear_m_s,
            self.settings.max_angular_rad_s,
        )?;
        let tool = camera_twist_to_tool_base(
            &limited,
            base_from_flange_now,
            &self.flange_from_camera,
            &self.settings.tool_in_flange_m,
        )?;
        self.frames_used += 1;
        Ok(FrameStep {
            decision: Decision::Stream(tool),
            mean_error_px,
            max_error_px: max,
            camera_twist,
        })
    }
}
