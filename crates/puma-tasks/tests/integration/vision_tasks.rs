//! The vision tasks end to end on the simulated arm in real time, through the executor, the
//! local link and the loop's stream: `hand-eye` recovers the camera's hidden mount, `visual-servo`
//! (IBVS and PBVS) converges from an offset start, `track` follows a moving tag, and a target
//! that vanishes (occluded, or the camera gone) stops the arm.
//!
//! The camera here is a stand-in for the camera node that skips the pixels: each frame's
//! corners are the tag's true corners projected through the simulator's hidden lens and mount
//! at the exposure's stamp, with 0.15 px of noise, delivered 40 ms later at 30 Hz, and the pose
//! is estimated from them through the nominal intrinsics, as the node does from the detector's
//! corners. The real renderer and detector run in the network test of `puma serve`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use nalgebra::{Rotation3, Translation3, Unit, Vector2, Vector3};
use puma_control::AnyController;
use puma_hw::IoConfig;
use puma_model::rotation::angle_between;
use puma_model::{JointVector, Model, Pose};
use puma_servo::{ServoConfig, ServoLoop, ServoThread, ThreadOptions};
use puma_sim::{Pacing, SimOptions, SimulatedArm, TruthSample};
use puma_tasks::{parse_task, LatestDetections, LocalArm, TaskExecutor, TaskOutcome, VisionSetup};
use puma_vision::{
    estimate_tag_pose, CameraPose, CameraSpec, DetectionsMessage, JointHistory, SimulatedCamera,
    TagSeen, TargetMotion, VisualScene, CAMERA_API_VERSION,
};
use rand::{Rng, SeedableRng};

const SEED: u64 = 1;

/// Switches of the stand-in camera node.
#[derive(Clone, Default)]
struct Switches {
    stop: Arc<AtomicBool>,
    /// Frames still come, without the tag (occluded).
    blind: Arc<AtomicBool>,
    /// Nothing comes (the camera node gone).
    silent: Arc<AtomicBool>,
    /// Only every n-th frame comes (a slow camera); 0 and 1 mean every frame.
    stride: Arc<AtomicU64>,
}

/// The stand-in camera node.
struct Camera {
    switches: Switches,
    scene: Arc<Mutex<VisualScene>>,
    /// The simulator's hidden mount.
    true_mount: Pose,
    join: Option<JoinHandle<()>>,
}

impl Drop for Camera {
    fn drop(&mut self) {
        self.switches.stop.store(true, Ordering::Relaxed);
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

/// One frame of the stand-in: the tag's true corners at the stamp, with noise, if in view.
fn frame_message(
    sim: &SimulatedCamera,
    scene: &VisualScene,
    q: &JointVector,
    frame: u64,
    stamp_s: f64,
    blind: bool,
    noise: &mut impl FnMut() -> f64,
) -> DetectionsMessage {
    let spec = sim.spec();
    let placed = &scene.tags[0];
    let base_from_camera = sim.true_mount().base_from_camera(&Model::puma560().fk(q));
    let truth = base_from_camera.inverse() * placed.base_from_tag_at(stamp_s);
    let in_image = |c: &Vector2<f64>| {
        c.x >= 0.0
            && c.y >= 0.0
            && c.x < spec.camera.width as f64
            && c.y < spec.camera.height as f64
    };
    let mut tags = Vec::new();
    if let Some(corners) = placed.tag.corner_pixels(sim.true_camera(), &truth) {
        let noisy = corners.map(|c| c + Vector2::new(0.15 * noise(), 0.15 * noise()));
        if !blind && noisy.iter().all(in_image) {
            if let Ok(pose) = estimate_tag_pose(&spec.camera, &placed.tag, &noisy) {
                tags.push(TagSeen {
                    id: placed.tag.id,
                    corners_px: noisy.map(|c| [c.x, c.y]),
                    pose_camera: CameraPose::from_pose(&pose.camera_from_tag),
                    reprojection_error_px: pose.reprojection_error_px,
                    true_pose_camera: Some(CameraPose::from_pose(&truth)),
                });
            }
        }
    }
    DetectionsMessage {
        version: CAMERA_API_VERSION,
        frame,
        stamp_s,
        tags,
    }
}

impl Camera {
    fn spawn(mut truth: rtrb::Consumer<TruthSample>, feed: LatestDetections) -> Self {
        let switches = Switches::default();
        let scene = Arc::new(Mutex::new(VisualScene::default_table()));
        let sim = SimulatedCamera::new(CameraSpec::hand(SEED)).unwrap();
        let true_mount = *sim.true_mount().pose();
        let (sw, sc) = (switches.clone(), scene.clone());
        let join = std::thread::spawn(move || {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(SEED);
            let mut noise = move || {
                let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
                let u2: f64 = rng.gen();
                (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
            };
            let mut history = JointHistory::default();
            let mut next = None;
            while !sw.stop.load(Ordering::Relaxed) {
                while let Ok(t) = truth.pop() {
                    history.push(t.t_s, JointVector::from(t.q));
                }
                if let (Some(first), Some(latest)) = (history.earliest_s(), history.latest_s()) {
                    let k = next.get_or_insert_with(|| sim.first_frame_after(first));
                    while sim.delivery_s(*k) <= latest {
                        let (frame, stamp_s) = (*k, sim.stamp_s(*k));
                        *k += 1;
                        let Some(q) = history.at(stamp_s) else {
                            continue;
                        };
                        let scene = sc.lock().unwrap().clone();
                        let blind = sw.blind.load(Ordering::Relaxed);
                        let m = frame_message(&sim, &scene, &q, frame, stamp_s, blind, &mut noise);
                        let stride = sw.stride.load(Ordering::Relaxed).max(1);
                        if !sw.silent.load(Ordering::Relaxed) && frame % stride == 0 {
                            feed.put("hand", m);
                        }
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        Self {
            switches,
            scene,
            true_mount,
            join: Some(join),
        }
    }
}

/// An executor on a simulated arm paced by the wall clock, with the stand-in camera.
fn rig() -> (TaskExecutor, Arc<LocalArm>, Camera) {
    let mut arm = SimulatedArm::new(SimOptions {
        seed: 7,
        pacing: Pacing::FollowsLoop,
        ..SimOptions::default()
    });
    let truth = arm.tap_truth(4096);
    let servo = ServoLoop::new(
        arm,
        Model::puma560(),
        &IoConfig::puma560(),
        AnyController::by_name("ct-full").unwrap(),
        ServoConfig::default(),
    )
    .unwrap();
    let (thread, handle, status) = ServoThread::spawn(servo, ThreadOptions::default()).unwrap();
    let link = Arc::new(LocalArm::new(thread, handle, status));
    let feed = LatestDetections::default();
    let camera = Camera::spawn(truth, feed.clone());
    let ex = TaskExecutor::spawn_with_cameras(
        Box::new(link.clone()),
        Model::puma560(),
        Some(Box::new(feed)),
        VisionSetup::simulated_default(),
    )
    .unwrap();
    (ex, link, camera)
}

/// `body` with the API version added.
fn versioned(body: &str) -> String {
    let rest = body.trim().trim_start_matches('{').trim_start();
    if rest.starts_with('}') {
        r#"{"version": 1}"#.to_string()
    } else {
        format!(r#"{{"version": 1, {rest}"#)
    }
}

fn run(ex: &TaskExecutor, name: &str, body: &str) -> TaskOutcome {
    let request =
        parse_task(name, versioned(body).as_bytes()).unwrap_or_else(|e| panic!("{name}: {e}"));
    ex.run(request)
}

/// Joint angles putting the nominal camera at `base_from_camera`.
fn joints_for_camera(base_from_camera: &Pose) -> JointVector {
    let model = Model::puma560();
    let flange = base_from_camera * CameraSpec::hand(0).mount.pose().inverse();
    model
        .ik_nearest(&flange, &JointVector::new(0.4, 0.8, 3.0, 0.0, 0.6, 0.0))
        .unwrap()
        .q
}

fn move_joints(ex: &TaskExecutor, q: &JointVector) {
    let body = format!(
        r#"{{"joint_rad": [{}], "speed_fraction": 0.4}}"#,
        q.iter()
            .map(|v| v.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let o = run(ex, "move", &body);
    assert!(o.ok, "{o:?}");
}

#[test]
fn hand_eye_then_ibvs_pbvs_and_tracking_then_a_lost_target_stops_the_arm() {
    let (ex, link, camera) = rig();
    assert!(run(&ex, "calibrate", "{}").ok);
    let tag = VisualScene::default_table().tags[0].base_from_tag;
    let goal = tag * Pose::translation(0.0, 0.0, 0.4).inverse();
    move_joints(&ex, &joints_for_camera(&goal));

    // The hand-eye calibration recovers the hidden mount (4.25 mm and 1 deg from the drawing)
    // to within 2 mm and 0.6 deg: with the nominal intrinsics (1 % focal and 2 px of principal
    // point off) and the gears' backlash between the encoders and the links, this stand-in's
    // figures are 1.4 mm and 0.35-0.41 deg over runs (the scenario's, through the renderer and
    // the detector, are in the README).
    let he = run(
        &ex,
        "hand-eye",
        r#"{"stations": 10, "speed_fraction": 0.5}"#,
    );
    assert!(he.ok, "{he:?}");
    let report = he.hand_eye.unwrap();
    assert!(report.stations_used >= 8, "{report:?}");
    assert_eq!(report.residuals.len(), report.stations_used);
    let found = report.flange_from_camera.to_pose().unwrap();
    let mm = (found.translation.vector - camera.true_mount.translation.vector).norm() * 1e3;
    let deg = angle_between(&found.rotation, &camera.true_mount.rotation).to_degrees();
    let nominal = *CameraSpec::hand(0).mount.pose();
    let nominal_mm =
        (nominal.translation.vector - camera.true_mount.translation.vector).norm() * 1e3;
    eprintln!("hand-eye: {mm:.2} mm, {deg:.3} deg (nominal {nominal_mm:.2} mm); {report:?}");
    assert!(mm < 2.0 && deg < 0.6, "{mm} mm, {deg} deg");
    assert!(
        nominal_mm > 2.0 * mm,
        "the nominal mount was already as good"
    );

    // IBVS and PBVS from 0.1 m and 20 deg off the goal.
    let offset = Pose::from_parts(
        Translation3::from(Vector3::new(0.06, -0.05, -0.06).normalize() * 0.1),
        Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::new(0.3, -0.25, 1.0)),
            20f64.to_radians(),
        ),
    );
    let start = joints_for_camera(&(goal * offset));
    for law in ["ibvs", "pbvs"] {
        move_joints(&ex, &start);
        let o = run(&ex, "visual-servo", &format!(r#"{{"law": "{law}"}}"#));
        assert!(o.ok, "{law}: {o:?}");
        let v = o.vision.unwrap();
        eprintln!("{law}: {v:?}");
        assert!(v.converged && v.ended == "converged" && v.mount == "calibrated");
        assert!(v.convergence_s.unwrap() < 8.0, "{v:?}");
        assert!(v.final_corner_error_px.unwrap() < 1.0, "{v:?}");
        assert!(v.rest_corner_error_px.unwrap() < 3.0, "{v:?}");
        assert!(v.final_position_error_mm.unwrap() < 10.0, "{v:?}");
        assert!(v.final_rotation_error_deg.unwrap() < 1.0, "{v:?}");
        assert!(v.frames_used > 30 && v.max_data_age_s <= 0.1, "{v:?}");
        assert!(v.path_length_m > 0.05, "{v:?}");
        assert_eq!(o.final_state.as_deref(), Some("holding"));
    }

    // A camera slower than the stream's dead-man (every 5th frame: 167 ms apart, the loop's
    // dead-man is 100 ms), its data within the task's age limit (0.3 s): the servo re-sends
    // its twist between frames, so the arm keeps streaming and the servo converges.
    move_joints(&ex, &start);
    camera.switches.stride.store(5, Ordering::Relaxed);
    let o = run(&ex, "visual-servo", r#"{"max_data_age_s": 0.3}"#);
    camera.switches.stride.store(1, Ordering::Relaxed);
    assert!(o.ok, "{o:?}");
    let v = o.vision.unwrap();
    eprintln!("slow camera: {v:?}");
    assert_eq!(v.ended, "converged", "{v:?}");
    assert!(v.max_data_age_s > 0.1 && v.max_data_age_s <= 0.3, "{v:?}");

    // Tracking the tag moving at 20 mm/s along y for 5 s.
    {
        let t_now = link.state().t_s;
        let mut scene = camera.scene.lock().unwrap();
        scene.tags[0].motion = TargetMotion::Line {
            direction: [0.0, 1.0, 0.0],
            speed_m_s: 0.02,
            length_m: 0.5,
        };
        scene.tags[0].motion_from_s = t_now + 1.0;
    }
    let o = run(&ex, "track", r#"{"duration_s": 5}"#);
    assert!(o.ok, "{o:?}");
    let v = o.vision.unwrap();
    eprintln!("track: {v:?}");
    assert_eq!(v.ended, "time");
    assert!(v.rms_lag_px.unwrap() < 5.0, "{v:?}");
    assert!((0.01..0.03).contains(&v.target_speed_m_s), "{v:?}");
    camera.scene.lock().unwrap().tags[0].motion = TargetMotion::Still;
    camera.scene.lock().unwrap().tags[0].base_from_tag = tag;

    // The tag occluded, then the camera gone, mid-servo: the arm stops on data at most 0.1 s
    // old and holds.
    for switch in [&camera.switches.blind, &camera.switches.silent] {
        move_joints(&ex, &start);
        let (tx, rx) = std::sync::mpsc::channel();
        ex.submit(
            parse_task("visual-servo", versioned("{}").as_bytes()).unwrap(),
            Box::new(move |o| {
                let _ = tx.send(o);
            }),
        );
        std::thread::sleep(Duration::from_millis(800));
        switch.store(true, Ordering::Relaxed);
        let o = rx.recv_timeout(Duration::from_secs(30)).unwrap();
        switch.store(false, Ordering::Relaxed);
        assert!(!o.ok, "{o:?}");
        let error = o.error.as_ref().unwrap();
        assert_eq!(error.code, "fault", "{error:?}");
        assert!(error.message.starts_with("target lost"), "{error:?}");
        let v = o.vision.unwrap();
        eprintln!("lost: {v:?}");
        assert_eq!(v.ended, "target-lost");
        assert!(v.data_age_at_loss_s.unwrap() <= 0.1 + 0.02, "{v:?}");
        assert!(v.travel_after_lost_m.unwrap() < 0.02, "{v:?}");
        assert_eq!(o.final_state.as_deref(), Some("holding"));
    }
}

#[test]
fn the_vision_tasks_refuse_what_they_cannot_do() {
    let (ex, _link, _camera) = rig();
    assert!(run(&ex, "calibrate", "{}").ok);
    // The fixed camera is not on the flange.
    let o = run(&ex, "visual-servo", r#"{"camera": "fixed"}"#);
    assert_eq!(o.error.as_ref().unwrap().code, "invalid", "{o:?}");
    // No such camera, no such tag.
    let o = run(&ex, "hand-eye", r#"{"camera": "wrist"}"#);
    assert!(o.error.unwrap().message.contains("no camera \"wrist\""));
    let o = run(&ex, "visual-servo", r#"{"tag_id": 7}"#);
    assert!(o.error.unwrap().message.contains("no tag 7"));
    // A goal whose corners leave the image.
    let o = run(
        &ex,
        "visual-servo",
        r#"{"goal": {"pose_camera": {"position_m": [0.5, 0, 0.4], "quaternion_xyzw": [0, 0, 0, 1]}}}"#,
    );
    assert_eq!(o.error.as_ref().unwrap().code, "infeasible", "{o:?}");
    // From the ready pose the camera looks away from the tag: the hand-eye says so.
    assert!(run(&ex, "home", "{}").ok);
    let o = run(&ex, "hand-eye", "{}");
    let e = o.error.unwrap();
    assert!(e.message.contains("does not see tag 0"), "{e:?}");
    // A task executor without cameras refuses the vision tasks.
    let bare = TaskExecutor::spawn(Box::new(_link.clone()), Model::puma560()).unwrap();
    let o = run(&bare, "track", "{}");
    assert!(o.error.unwrap().message.contains("no camera feed"));
}
