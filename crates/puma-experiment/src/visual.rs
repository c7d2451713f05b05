//! `puma experiment --scenario visual-servo`: vision-based control end to end on the simulated
//! arm, with the `hand` camera (eye-in-hand, 30 Hz, 40 ms latency, noise, motion blur, and a
//! hidden true lens and mount a seeded few millimetres, about a degree and about 1 % of focal
//! length from the nominal ones) looking at the 80 mm tag on the table.
//!
//! From power-on: calibration; hand-eye calibration (10 stations around the tag, the tag's pose
//! from each frame by the detector and PnP, Park and Martin's AX = XB); IBVS and then PBVS from
//! the same start, 0.1 m and 20 deg from the goal (the camera 0.4 m above the tag's centre,
//! looking down); then tracking of the tag moving at 20 mm/s. Every motion goes through the
//! loop's stream (dead-man, shaping, supervisor). The figures are taken on the detector's
//! corners (what the controller saw) and against the simulator's truth (what happened).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use puma_control::AnyController;
use puma_hw::CalibrationOptions;
use puma_model::rotation::angle_between;
use puma_model::{JointVector, Model, Pose};
use puma_servo::{Command, LogFiles, ServoConfig, ServoLoop, ServoState};
use puma_sim::Pacing;
use puma_vision::{
    camera_pose_error, refine_eye_in_hand, solve_eye_in_hand, stations_around, CameraSpec,
    CornerStation, Decision, HandEyeStation, InteractionChoice, PbvsFormulation, PinholeCamera,
    RefineOptions, Sighting, SimulatedCamera, TargetMotion, VisionFault, VisualLaw, VisualScene,
    VisualServoController, VisualServoSettings,
};
use serde::Serialize;

use crate::experiment::{write_metrics_json, ExperimentOptions};
use crate::setup as arm_setup;
use crate::vision_bench::{Observation, VisionBench};

/// The goal: the camera this far above the tag's centre, looking straight down (m).
pub const GOAL_HEIGHT_M: f64 = 0.4;
/// The start's offset from the goal: 0.1 m and 20 deg.
pub const START_OFFSET_M: f64 = 0.1;
/// The start's rotation from the goal (deg).
pub const START_ROTATION_DEG: f64 = 20.0;
/// The tracked target's speed (m/s).
pub const TRACKING_SPEED_M_S: f64 = 0.02;
/// How long each servo run may take at most (s).
const SERVO_TIMEOUT_S: f64 = 10.0;
/// How long tracking runs (s).
const TRACKING_S: f64 = 8.0;
/// Hand-eye stations.
const STATIONS: usize = 10;

/// One servo run's figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ServoRunMetrics {
    /// Whether it converged (mean corner error under 1 px for 0.5 s) in time.
    pub converged: bool,
    /// From the start to the first frame of the final stretch under the threshold (s).
    pub convergence_s: Option<f64>,
    /// The mean corner error at the end (px, detected against the goal's pixels).
    pub final_corner_error_px: f64,
    /// The largest corner error at the end (px).
    pub max_corner_error_px: f64,
    /// The true camera's distance from the goal pose at the end (mm, the simulator's truth).
    pub final_position_error_mm: f64,
    /// Its rotation from it (deg).
    pub final_rotation_error_deg: f64,
    /// The camera's path length (m, truth).
    pub path_length_m: f64,
    /// The fastest joint speed (rad/s, measured).
    pub peak_joint_speed_rad_s: f64,
    /// Frames used and dropped.
    pub frames_used: u64,
    /// Frames without a usable detection.
    pub frames_dropped: u64,
    /// The detector's latency, exposure to use (s).
    pub detection_latency_s: f64,
    /// The closest any corner came to the image's border (px): positive, inside.
    pub min_border_distance_px: f64,
    /// The loop's state at the end.
    pub final_state: String,
    /// Why the run ended: `converged`, `target-lost`, `fault` or `time`.
    pub ended: String,
    /// When the target was declared lost (s from the start), if it was.
    pub lost_at_s: Option<f64>,
    /// The oldest data any streamed command was computed from (s, from its exposure).
    pub max_data_age_s: f64,
    /// How far the true camera moved from the moment the target was lost until it was at rest
    /// (m).
    pub travel_after_lost_m: Option<f64>,
}

/// Tracking's figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrackingMetrics {
    /// RMS of the mean corner error after the first second (px).
    pub rms_lag_px: f64,
    /// Its largest (px).
    pub max_lag_px: f64,
    /// The target's speed (m/s).
    pub target_speed_m_s: f64,
    /// The target's estimated speed at the end (m/s).
    pub estimated_speed_m_s: f64,
}

/// The hand-eye calibration's figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct HandEyeMetrics {
    /// The found transform's (Park and Martin's closed form, the one the controllers use)
    /// distance from the simulator's hidden one (mm).
    pub translation_error_mm: f64,
    /// Its rotation from it (deg).
    pub rotation_error_deg: f64,
    /// The bundle adjustment's (mount, tag and intrinsics refined against the corners)
    /// distance from the hidden one (mm).
    pub refined_translation_error_mm: f64,
    /// Its rotation (deg).
    pub refined_rotation_error_deg: f64,
    /// The refined focal length's error against the true one (%, the bundle adjustment's).
    pub focal_error_percent: f64,
    /// The nominal focal length's (%).
    pub nominal_focal_error_percent: f64,
    /// The refined principal point's distance from the true one (px).
    pub principal_point_error_px: f64,
    /// The corners' RMS reprojection error after the refinement (px).
    pub reprojection_rms_px: f64,
    /// Before it, with the closed form and the nominal intrinsics (px).
    pub nominal_reprojection_rms_px: f64,
    /// The nominal transform's distance from the hidden one (mm): what calibration removed.
    pub nominal_translation_error_mm: f64,
    /// The nominal's rotation from it (deg).
    pub nominal_rotation_error_deg: f64,
    /// Stations used.
    pub stations: usize,
    /// RMS spread of the tag's position over the stations (mm).
    pub rms_station_translation_mm: f64,
    /// RMS spread of its rotation (deg).
    pub rms_station_rotation_deg: f64,
}

/// The scenario's figures (the `metrics.json` object under `scenarios.visual-servo`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct VisualServoMetrics {
    /// `visual-servo`.
    pub scenario: String,
    /// IBVS from the offset start.
    pub ibvs: ServoRunMetrics,
    /// PBVS from the same start.
    pub pbvs: ServoRunMetrics,
    /// Tracking the moving target.
    pub tracking: TrackingMetrics,
    /// The hand-eye calibration.
    pub hand_eye: HandEyeMetrics,
}

/// One frame of a servo run, for the figures.
#[derive(Debug, Clone, Serialize)]
pub struct ServoSample {
    /// Time from the run's start (s).
    pub t_s: f64,
    /// The detected corners (px).
    pub corners_px: Option<[[f64; 2]; 4]>,
    /// Mean corner error (px).
    pub mean_error_px: f64,
    /// The camera twist commanded (camera frame; m/s then rad/s).
    pub camera_twist: [f64; 6],
}

/// A run's series.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServoSeries {
    /// The run's name.
    pub name: String,
    /// The goal's corners (px).
    pub goal_px: [[f64; 2]; 4],
    /// The frames.
    pub samples: Vec<ServoSample>,
}

/// Everything the scenario produced.
pub struct VisualServoRun {
    /// The figures.
    pub metrics: VisualServoMetrics,
    /// The series of IBVS, PBVS and tracking.
    pub series: Vec<ServoSeries>,
    /// The hand-eye stations' residuals: per station, translation (mm) and rotation (deg).
    pub hand_eye_residuals: Vec<(f64, f64)>,
    /// The camera's image width (px).
    pub image_width_px: usize,
    /// Its height (px).
    pub image_height_px: usize,
}

/// The camera's goal pose in the base frame: `GOAL_HEIGHT_M` above the tag, looking down,
/// the image's x along the tag's x.
fn goal_camera_pose(scene: &VisualScene) -> Pose {
    let base_from_tag = scene.tags[0].base_from_tag;
    base_from_tag * desired_camera_from_tag().inverse()
}

/// The tag seen from the goal: centred, `GOAL_HEIGHT_M` ahead, square to the camera.
pub fn desired_camera_from_tag() -> Pose {
    Pose::from_parts(
        Translation3::new(0.0, 0.0, GOAL_HEIGHT_M),
        Rotation3::identity(),
    )
}

/// The start: the goal moved 0.1 m and turned 20 deg (mostly about the optical axis, some
/// tilt), in the goal camera's frame.
pub fn start_camera_pose(goal: &Pose) -> Pose {
    let offset = Vector3::new(0.06, -0.05, -0.06).normalize() * START_OFFSET_M;
    let axis = Unit::new_normalize(Vector3::new(0.3, -0.25, 1.0));
    goal * Pose::from_parts(
        Translation3::from(offset),
        Rotation3::from_axis_angle(&axis, START_ROTATION_DEG.to_radians()),
    )
}

/// Joint angles putting the camera at `base_from_camera` through `flange_from_camera`.
fn joints_for_camera(
    model: &Model,
    base_from_camera: &Pose,
    flange_from_camera: &Pose,
    near: &JointVector,
) -> anyhow::Result<JointVector> {
    let flange = base_from_camera * flange_from_camera.inverse();
    model
        .ik_nearest(&flange, near)
        .map(|s| s.q)
        .map_err(|e| anyhow::anyhow!("the camera cannot reach {flange:?}: {e}"))
}

/// An elbow-up posture over the table, for the IK's branch.
fn over_the_table() -> JointVector {
    JointVector::new(0.4, 0.8, 3.0, 0.0, 0.6, 0.0)
}

fn sighting(o: &Observation) -> Sighting {
    Sighting {
        frame: o.frame,
        stamp_s: o.stamp_s,
        corners_px: o.detection.map(|d| d.corners_px),
        camera_from_tag: o.pose.map(|p| p.camera_from_tag),
    }
}

/// What the hand-eye calibration gives the servo runs: the mount and intrinsics to use, the
/// figures, and each station's residual (mm, deg).
struct HandEyeOutcome {
    flange_from_camera: Pose,
    camera: PinholeCamera,
    metrics: HandEyeMetrics,
    residuals: Vec<(f64, f64)>,
}

/// The hand-eye calibration: stations around the goal, each held still for a frame.
fn hand_eye(
    bench: &mut VisionBench,
    goal: &Pose,
    nominal_mount: &Pose,
) -> anyhow::Result<HandEyeOutcome> {
    let base_from_tag = bench.scene.tags[0].base_from_tag;
    let mut stations = Vec::new();
    let mut corner_stations = Vec::new();
    let mut near = bench.measured_q();
    for camera in stations_around(&base_from_tag, goal, GOAL_HEIGHT_M, STATIONS) {
        let q = joints_for_camera(&bench.model, &camera, nominal_mount, &near)?;
        bench.move_to(q, 2.0)?;
        bench.idle(0.3)?;
        let o = bench.next_observation(1.0)?;
        let (Some(pose), Some(detection)) = (o.pose, o.detection) else {
            continue;
        };
        let q_then = bench
            .measured_q_at(o.stamp_s)
            .context("the station's stamp is outside the history")?;
        stations.push(HandEyeStation {
            base_from_flange: bench.model.fk(&q_then),
            camera_from_tag: pose.camera_from_tag,
        });
        corner_stations.push(CornerStation {
            base_from_flange: bench.model.fk(&q_then),
            corners_px: detection.corners_px,
        });
        near = q;
    }
    // Park and Martin's closed form from the PnP poses (through the nominal intrinsics), then
    // everything refined against the corners themselves: the mount, the tag's place and the
    // intrinsics (a 1 % focal error is a 1 % depth error in every PnP pose).
    let solution = solve_eye_in_hand(&stations)?;
    let nominal_camera = bench.camera.spec().camera;
    let refined = refine_eye_in_hand(
        &nominal_camera,
        &bench.tag,
        &corner_stations,
        &solution.flange_from_camera,
        &solution.base_from_tag,
        RefineOptions::default(),
    )?;
    let truth = *bench.camera.true_mount().pose();
    let error = |p: &Pose| {
        (
            (p.translation.vector - truth.translation.vector).norm() * 1e3,
            angle_between(&p.rotation, &truth.rotation).to_degrees(),
        )
    };
    let (translation_error_mm, rotation_error_deg) = error(&solution.flange_from_camera);
    let (refined_translation_error_mm, refined_rotation_error_deg) =
        error(&refined.flange_from_camera);
    let (nominal_translation_error_mm, nominal_rotation_error_deg) = error(nominal_mount);
    let true_camera = bench.camera.true_camera();
    let residuals = solution
        .residuals
        .stations
        .iter()
        .map(|s| (s.translation_mm, s.rotation_deg))
        .collect();
    // What the controllers use: the closed form and the nominal intrinsics. The refinement's
    // figures are reported beside them: with one 80 mm tag and these ten stations it does not
    // yet determine the intrinsics better than the data sheet (see the README).
    Ok(HandEyeOutcome {
        flange_from_camera: solution.flange_from_camera,
        camera: nominal_camera,
        metrics: HandEyeMetrics {
            translation_error_mm,
            rotation_error_deg,
            refined_translation_error_mm,
            refined_rotation_error_deg,
            nominal_translation_error_mm,
            nominal_rotation_error_deg,
            focal_error_percent: (refined.camera.fx / true_camera.fx - 1.0) * 100.0,
            nominal_focal_error_percent: (nominal_camera.fx / true_camera.fx - 1.0) * 100.0,
            principal_point_error_px: (refined.camera.cx - true_camera.cx)
                .hypot(refined.camera.cy - true_camera.cy),
            stations: stations.len(),
            rms_station_translation_mm: solution.residuals.rms_station_translation_mm,
            rms_station_rotation_deg: solution.residuals.rms_station_rotation_deg,
            reprojection_rms_px: refined.rms_px,
            nominal_reprojection_rms_px: refined.initial_rms_px,
        },
        residuals,
    })
}

/// What one servo run returns.
pub struct RunOutcome {
    /// Its figures.
    pub metrics: ServoRunMetrics,
    /// Its frames.
    pub series: ServoSeries,
    /// The mean corner errors after its first second (px).
    pub lag_after_1s: Vec<f64>,
    /// The target's estimated speed at the end (m/s).
    pub estimated_speed_m_s: f64,
}

/// One servo run through the stream, until converged, the target lost, a fault, or
/// `duration_s` (tracking runs that long).
pub fn servo_run(
    bench: &mut VisionBench,
    name: &str,
    mut controller: VisualServoController,
    duration_s: f64,
) -> anyhow::Result<RunOutcome> {
    let start = bench.now_s();
    controller.start(start);
    bench
        .handle
        .send(Command::StartStream)
        .map_err(|_| anyhow::anyhow!("the loop's command queue is full"))?;
    let goal_px = controller.goal_pixels();
    let mut series = ServoSeries {
        name: name.to_string(),
        goal_px: goal_px.map(|p| [p.x, p.y]),
        samples: Vec::new(),
    };
    let camera = bench.camera.spec().camera;
    let mut converged_at = None;
    let mut last_error = (f64::NAN, f64::NAN);
    let mut path_length_m = 0.0;
    let mut last_camera: Option<Vector3<f64>> = None;
    let mut peak_speed: f64 = 0.0;
    let mut latency_sum = 0.0;
    let mut latency_n = 0u32;
    let mut min_border: f64 = f64::INFINITY;
    let mut lag_after_1s = Vec::new();
    let mut stopped = false;
    let mut ended = "time";
    let mut lost_at: Option<f64> = None;
    let mut max_data_age_s: f64 = 0.0;
    while bench.now_s() - start < duration_s {
        let observation = bench.tick()?;
        let now = bench.now_s();
        let status = bench.servo.status();
        for v in status.qd {
            peak_speed = peak_speed.max(v.abs());
        }
        if let Some(flange) = bench.true_base_from_flange_at(now) {
            let p = bench
                .camera
                .true_mount()
                .base_from_camera(&flange)
                .translation
                .vector;
            if let Some(last) = last_camera {
                path_length_m += (p - last).norm();
            }
            last_camera = Some(p);
        }
        if bench.state().is_fault() {
            ended = "fault";
            break;
        }
        let Some(o) = observation else {
            if let Decision::Lost { .. } = controller.check_age(now) {
                let _ = bench.handle.send(Command::Stop);
                stopped = true;
                ended = "target-lost";
                lost_at = Some(now);
                break;
            }
            continue;
        };
        let q_then = bench
            .measured_q_at(o.stamp_s)
            .context("the frame's stamp is outside the history")?;
        let flange_then = bench.model.fk(&q_then);
        let flange_now = bench.model.fk(&bench.measured_q());
        let step = controller.on_frame(&sighting(&o), &flange_then, &flange_now, now)?;
        latency_sum += now - o.stamp_s;
        latency_n += 1;
        if let Some(d) = &o.detection {
            for c in &d.corners_px {
                let border =
                    c.x.min(c.y)
                        .min(camera.width as f64 - 1.0 - c.x)
                        .min(camera.height as f64 - 1.0 - c.y);
                min_border = min_border.min(border);
            }
        }
        series.samples.push(ServoSample {
            t_s: o.stamp_s - start,
            corners_px: o.detection.map(|d| d.corners_px.map(|p| [p.x, p.y])),
            mean_error_px: step.mean_error_px,
            camera_twist: step.camera_twist.to_array(),
        });
        if step.mean_error_px.is_finite() {
            last_error = (step.mean_error_px, step.max_error_px);
            if o.stamp_s - start >= 1.0 {
                lag_after_1s.push(step.mean_error_px);
            }
        }
        match step.decision {
            Decision::Stream(twist) => {
                max_data_age_s = max_data_age_s.max(now - o.stamp_s);
                bench.handle.stream(twist.to_array());
            }
            Decision::Keep => {}
            Decision::Converged => {
                converged_at = Some(now);
                bench.handle.stream([0.0; 6]);
                let _ = bench.handle.send(Command::Stop);
                stopped = true;
                ended = "converged";
                break;
            }
            Decision::Lost { .. } => {
                let _ = bench.handle.send(Command::Stop);
                stopped = true;
                ended = "target-lost";
                lost_at = Some(now);
                break;
            }
        }
    }
    if !stopped {
        let _ = bench.handle.send(Command::Stop);
    }
    // Let the stop finish and the arm settle before the truth is read.
    let camera_at = |bench: &VisionBench, t: f64| {
        bench.true_base_from_flange_at(t).map(|f| {
            bench
                .camera
                .true_mount()
                .base_from_camera(&f)
                .translation
                .vector
        })
    };
    let lost_from = lost_at.and_then(|t| camera_at(bench, t));
    let _ = bench.run_until_holding(3.0);
    bench.idle(0.2)?;
    let end = bench.now_s();
    let travel_after_lost_m = lost_from
        .zip(camera_at(bench, end))
        .map(|(a, b)| (b - a).norm());
    let flange = bench
        .true_base_from_flange_at(end)
        .context("the end is outside the history")?;
    let camera_true = bench.camera.true_mount().base_from_camera(&flange);
    let tag = bench.scene.tags[0].base_from_tag_at(end);
    let camera_from_tag = camera_true.inverse() * tag;
    let (final_position_error_mm, final_rotation_error_deg) =
        camera_pose_error(&camera_from_tag, &desired_camera_from_tag());
    // The convergence time: the start of the last stretch under the threshold.
    let threshold = controller.settings().threshold_px;
    let mut convergence_s = None;
    if converged_at.is_some() {
        for s in series.samples.iter().rev() {
            if s.mean_error_px.is_finite() && s.mean_error_px < threshold {
                convergence_s = Some(s.t_s);
            } else {
                break;
            }
        }
    }
    Ok(RunOutcome {
        metrics: ServoRunMetrics {
            converged: converged_at.is_some(),
            convergence_s,
            final_corner_error_px: last_error.0,
            max_corner_error_px: last_error.1,
            final_position_error_mm,
            final_rotation_error_deg,
            path_length_m,
            peak_joint_speed_rad_s: peak_speed,
            frames_used: controller.frames_used,
            frames_dropped: controller.frames_dropped,
            detection_latency_s: if latency_n > 0 {
                latency_sum / latency_n as f64
            } else {
                f64::NAN
            },
            min_border_distance_px: min_border,
            final_state: bench.state().name().to_string(),
            ended: ended.to_string(),
            lost_at_s: lost_at.map(|t| t - start),
            max_data_age_s,
            travel_after_lost_m,
        },
        series,
        lag_after_1s,
        estimated_speed_m_s: controller.target_velocity_m_s().norm(),
    })
}

/// Runs the scenario; writes its logs into `options.out/visual-servo/`.
/// The arm powered on and calibrated with its hand camera and the default scene, on one clock.
pub struct VisionSetup {
    /// The bench.
    pub bench: VisionBench,
    /// The camera's goal pose in the base frame.
    pub goal: Pose,
    /// Joint angles reaching it through the nominal mount.
    pub q_goal: JointVector,
    /// The nominal mount (flange from camera).
    pub nominal_mount: Pose,
}

/// Powers the simulated arm on with the camera some 0.15 m above its goal, calibrates it, and
/// makes the bench; the tick log goes into `log_dir` when given.
pub fn set_up(options: &ExperimentOptions, log_dir: Option<&Path>) -> anyhow::Result<VisionSetup> {
    let model = Model::puma560();
    let scene = VisualScene::default_table();
    let spec = CameraSpec::hand(options.seed);
    let nominal_mount = *spec.mount.pose();
    let goal = goal_camera_pose(&scene);
    let q_goal = joints_for_camera(&model, &goal, &nominal_mount, &over_the_table())?;
    // The calibration's search turns the joints by up to a motor revolution each: it runs
    // clear of the table.
    let power_on_camera =
        Pose::from_parts(Translation3::new(0.0, 0.0, 0.15), Rotation3::identity()) * goal;
    let power_on = joints_for_camera(&model, &power_on_camera, &nominal_mount, &q_goal)?;
    let arm = arm_setup::simulated_arm(
        &options.plant,
        puma_sim::SimOptions {
            pacing: Pacing::AsFastAsPossible,
            initial_q: Some(power_on),
            ..options.sim_options()
        },
    )?;
    let config = ServoConfig {
        rate_hz: 1000.0,
        log: log_dir.map(LogFiles::in_dir).unwrap_or_default(),
        ..ServoConfig::default()
    };
    let controller = AnyController::by_name("ct-full").map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut servo = ServoLoop::new(
        arm,
        model.clone(),
        &arm_setup::loop_io(&model)?,
        controller,
        config,
    )
    .context("starting the loop")?;
    servo
        .calibrate(CalibrationOptions::default())
        .map_err(|e| anyhow::anyhow!("calibration: {e}"))?;
    anyhow::ensure!(
        servo.state() == ServoState::Holding,
        "calibration left the loop {}",
        servo.state().name()
    );
    let camera = SimulatedCamera::new(spec)?;
    let mut bench = VisionBench::new(servo, camera, scene)?;
    for fault in &options.vision_faults {
        match fault {
            VisionFault::Camera(f) => {
                anyhow::ensure!(
                    bench.camera_fault.is_none(),
                    "one camera fault at a time: {f:?} after {:?}",
                    bench.camera_fault
                );
                bench.camera_fault = Some(*f);
            }
            VisionFault::Occlusion(interval) => bench.scene.occlusions.push(*interval),
        }
    }
    bench.scene.validate()?;
    bench.idle(0.1)?;
    Ok(VisionSetup {
        bench,
        goal,
        q_goal,
        nominal_mount,
    })
}

/// The joints of the offset start (0.1 m, 20 deg from the goal) through `flange_from_camera`.
pub fn start_joints(setup: &VisionSetup, flange_from_camera: &Pose) -> anyhow::Result<JointVector> {
    let start = start_camera_pose(&setup.goal);
    joints_for_camera(
        &setup.bench.model,
        &start,
        flange_from_camera,
        &setup.q_goal,
    )
}

/// Runs the scenario; writes its logs into `options.out/visual-servo/`.
pub fn run(options: &ExperimentOptions) -> anyhow::Result<VisualServoRun> {
    let dir = options.out.join("visual-servo");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let setup = set_up(options, Some(&dir))?;
    let VisionSetup {
        mut bench,
        goal,
        q_goal,
        nominal_mount,
    } = setup;

    let HandEyeOutcome {
        flange_from_camera,
        camera: calibrated_camera,
        metrics: hand_eye_metrics,
        residuals: hand_eye_residuals,
    } = hand_eye(&mut bench, &goal, &nominal_mount)?;
    bench.set_intrinsics(calibrated_camera);
    let start = start_camera_pose(&goal);
    let q_start = joints_for_camera(&bench.model, &start, &flange_from_camera, &q_goal)?;
    let mut runs = Vec::new();
    for (name, law) in [
        ("ibvs", VisualLaw::Ibvs(InteractionChoice::Mean)),
        ("pbvs", VisualLaw::Pbvs(PbvsFormulation::CameraStraightLine)),
    ] {
        bench.move_to(q_start, 2.5)?;
        bench.idle(0.3)?;
        let controller = VisualServoController::new(
            calibrated_camera,
            &bench.tag,
            desired_camera_from_tag(),
            law,
            flange_from_camera,
            VisualServoSettings::default(),
        )?;
        runs.push(servo_run(&mut bench, name, controller, SERVO_TIMEOUT_S)?);
    }
    // Tracking: from the goal, the tag moving along the base's y at 20 mm/s.
    let q_track = joints_for_camera(&bench.model, &goal, &flange_from_camera, &q_goal)?;
    bench.move_to(q_track, 2.0)?;
    bench.idle(0.3)?;
    let now = bench.now_s();
    bench.scene.tags[0].motion = TargetMotion::Line {
        direction: [0.0, -1.0, 0.0],
        speed_m_s: TRACKING_SPEED_M_S,
        length_m: 0.3,
    };
    bench.scene.tags[0].motion_from_s = now;
    let controller = VisualServoController::new(
        calibrated_camera,
        &bench.tag,
        desired_camera_from_tag(),
        VisualLaw::Ibvs(InteractionChoice::Mean),
        flange_from_camera,
        VisualServoSettings {
            stop_when_converged: false,
            follow_target_motion: true,
            ..VisualServoSettings::default()
        },
    )?;
    let tracking = servo_run(&mut bench, "tracking", controller, TRACKING_S)?;
    let lag = &tracking.lag_after_1s;
    let rms_lag_px = if lag.is_empty() {
        f64::NAN
    } else {
        (lag.iter().map(|e| e * e).sum::<f64>() / lag.len() as f64).sqrt()
    };
    let max_lag_px = lag.iter().copied().fold(f64::NAN, f64::max);
    bench.finish().context("closing the tick log")?;
    let pbvs = runs.pop().expect("two runs");
    let ibvs = runs.pop().expect("two runs");
    Ok(VisualServoRun {
        metrics: VisualServoMetrics {
            scenario: "visual-servo".into(),
            ibvs: ibvs.metrics,
            pbvs: pbvs.metrics,
            tracking: TrackingMetrics {
                rms_lag_px,
                max_lag_px,
                target_speed_m_s: TRACKING_SPEED_M_S,
                estimated_speed_m_s: tracking.estimated_speed_m_s,
            },
            hand_eye: hand_eye_metrics,
        },
        series: vec![ibvs.series, pbvs.series, tracking.series],
        hand_eye_residuals,
        image_width_px: calibrated_camera.width,
        image_height_px: calibrated_camera.height,
    })
}

/// Writes the scenario's files into `out`: `metrics.json` (under `scenarios.visual-servo`,
/// merged with the other scenarios'), `visual-servo.md` and `visual-servo/series.json` (every
/// frame's corners, error and commanded twist of the three runs, and the hand-eye stations'
/// residuals), and with `figures` the figures (`vs_image_plane`, `vs_feature_error`,
/// `vs_camera_velocity`, `vs_hand_eye_residuals`, PNG and SVG). Returns the paths.
pub fn write_files(
    out: &Path,
    run: &VisualServoRun,
    figures: bool,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    let value = serde_json::to_value(&run.metrics)?;
    files.push(write_metrics_json(
        out,
        &serde_json::json!({ "scenarios": { "visual-servo": value } }),
    )?);
    let md = out.join("visual-servo.md");
    std::fs::write(&md, markdown(&run.metrics))
        .with_context(|| format!("writing {}", md.display()))?;
    files.push(md);
    let path = out.join("visual-servo").join("series.json");
    let series = serde_json::json!({
        "runs": run.series,
        "hand_eye_station_residuals": run
            .hand_eye_residuals
            .iter()
            .map(|(t, r)| serde_json::json!({"translation_mm": t, "rotation_deg": r}))
            .collect::<Vec<_>>(),
    });
    std::fs::write(&path, serde_json::to_string(&series)?)
        .with_context(|| format!("writing {}", path.display()))?;
    files.push(path);
    if figures {
        files.extend(crate::plots::write_visual_servo_figures(
            out,
            &run.series,
            (run.image_width_px, run.image_height_px),
            VisualServoSettings::default().threshold_px,
            &run.hand_eye_residuals,
        )?);
    }
    Ok(files)
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The scenario's figures as a Markdown table, next to the targets.
pub fn markdown(m: &VisualServoMetrics) -> String {
    let mut s = String::from(
        "| run | converged | convergence (s) | final / max corner error (px) | pose error vs truth (mm, deg) | frames used / dropped |\n|---|---|---|---|---|---|\n",
    );
    for (name, r) in [("IBVS", &m.ibvs), ("PBVS", &m.pbvs)] {
        s += &format!(
            "| {name} | {} | {} | {:.2} / {:.2} | {:.2}, {:.3} | {} / {} |\n",
            r.converged,
            cell(r.convergence_s, 2),
            r.final_corner_error_px,
            r.max_corner_error_px,
            r.final_position_error_mm,
            r.final_rotation_error_deg,
            r.frames_used,
            r.frames_dropped
        );
    }
    s += &format!(
        "\nTracking at {:.0} mm/s: RMS corner lag {:.2} px, max {:.2} px (target: RMS < 5 px after the first second).\n",
        m.tracking.target_speed_m_s * 1e3,
        m.tracking.rms_lag_px,
        m.tracking.max_lag_px
    );
    let h = &m.hand_eye;
    s += &format!(
        "Hand-eye ({} stations): {:.2} mm, {:.3} deg from the hidden mount (nominal: {:.2} mm, {:.3} deg; target <= 1 mm, 0.5 deg); refined with the intrinsics: {:.2} mm, {:.3} deg.\n",
        h.stations,
        h.translation_error_mm,
        h.rotation_error_deg,
        h.nominal_translation_error_mm,
        h.nominal_rotation_error_deg,
        h.refined_translation_error_mm,
        h.refined_rotation_error_deg
    );
    s
}
