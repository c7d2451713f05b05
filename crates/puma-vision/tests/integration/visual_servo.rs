//! The visual-servoing laws against independent references: the interaction matrix against
//! finite differences of the exact projection, the laws in an ideal kinematic simulation (the
//! camera integrated by the exponential map of the commanded twist at 1 ms), latency
//! compensation against the true features of now, the tool point's twist against finite
//! differences of poses, and bad inputs.
//!
//! The tag's frame is the world's in every simulation here: `camera_from_tag` is the inverse of
//! `world_from_camera`.

use nalgebra::{Matrix3, Point3, Rotation3, Translation3, Unit, Vector2, Vector3};
use puma_model::rotation::{rotation_angle, rotation_vector};
use puma_model::Pose;
use puma_vision::visual_servo::{interaction_matrix, point_interaction_matrix, pseudo_inverse};
use puma_vision::{
    camera_twist_to_tool_base, ibvs_control, pbvs_control, predict_camera_from_tag,
    predict_ibvs_features, saturate_twist, AprilTag, IbvsFeatures, IbvsGoal, InteractionChoice,
    PbvsFormulation, PinholeCamera, Twist, VisionError,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT_S: f64 = 1e-3;
const TAG_SIZE_M: f64 = 0.08;

/// The SE(3) exponential of a body twist over `dt_s`: the camera's displacement in its own
/// frame (Murray, Li & Sastry 1994, eq. 2.36, with the left Jacobian `V`).
fn exp_twist(twist: &Twist, dt_s: f64) -> Pose {
    let w = twist.angular_rad_s * dt_s;
    let v = twist.linear_m_s * dt_s;
    let theta = w.norm();
    let k = w.cross_matrix();
    let (a, b) = if theta < 1e-4 {
        (
            0.5 - theta * theta / 24.0,
            1.0 / 6.0 - theta * theta / 120.0,
        )
    } else {
        (
            (1.0 - theta.cos()) / (theta * theta),
            (theta - theta.sin()) / (theta * theta * theta),
        )
    };
    let jacobian = Matrix3::identity() + k * a + k * k * b;
    Pose::from_parts(Translation3::from(jacobian * v), Rotation3::new(w))
}

/// The 80 mm tag's corners in its frame.
fn tag_corners() -> [Vector2<f64>; 4] {
    AprilTag::tag36h11(0, TAG_SIZE_M).unwrap().corners_m()
}

/// The goal: the camera 0.4 m above the tag, looking straight down at it, the tag centred (the
/// tag's z points into the table, the camera's along its axis: the same axes).
fn goal_camera_from_tag() -> Pose {
    Pose::from_parts(Translation3::new(0.0, 0.0, 0.4), Rotation3::identity())
}

/// The camera displaced from `world_from_goal_camera` by `offset_m` and `angle_deg` about
/// `axis`, both in the goal camera's frame.
fn offset_camera(
    world_from_goal_camera: &Pose,
    offset_m: Vector3<f64>,
    axis: Vector3<f64>,
    angle_deg: f64,
) -> Pose {
    let offset = Pose::from_parts(
        Translation3::from(offset_m),
        Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle_deg.to_radians()),
    );
    world_from_goal_camera * offset
}

/// The IBVS start of the brief: 0.1 m and 20 deg from the goal.
fn ibvs_start() -> Pose {
    offset_camera(
        &goal_camera_from_tag().inverse(),
        Vector3::new(0.05, 0.04, 0.07).normalize() * 0.1,
        Vector3::new(0.4, 0.3, 0.87),
        20.0,
    )
}

fn corner_points(camera_from_tag: &Pose) -> [Point3<f64>; 4] {
    tag_corners().map(|c| camera_from_tag * Point3::new(c.x, c.y, 0.0))
}

fn true_pixels(camera: &PinholeCamera, camera_from_tag: &Pose) -> Option<[Vector2<f64>; 4]> {
    let points = corner_points(camera_from_tag);
    let mut px = [Vector2::zeros(); 4];
    for k in 0..4 {
        px[k] = camera.project(&points[k])?;
    }
    Some(px)
}

fn mean_pixel_error(a: &[Vector2<f64>; 4], b: &[Vector2<f64>; 4]) -> f64 {
    (0..4).map(|k| (a[k] - b[k]).norm()).sum::<f64>() / 4.0
}

fn random_pose(rng: &mut ChaCha8Rng, reach_m: f64) -> Pose {
    let t = Vector3::from_fn(|_, _| rng.gen_range(-reach_m..reach_m));
    let w = Vector3::from_fn(|_, _| rng.gen_range(-2.0..2.0));
    Pose::from_parts(Translation3::from(t), Rotation3::new(w))
}

fn random_twist(rng: &mut ChaCha8Rng) -> Twist {
    Twist::new(
        Vector3::from_fn(|_, _| rng.gen_range(-0.5..0.5)),
        Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0)),
    )
}

#[test]
fn the_interaction_matrix_is_the_derivative_of_the_projection() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let h = 1e-5;
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let z = rng.gen_range(0.2..2.0);
        let p = Point3::new(
            rng.gen_range(-0.6..0.6) * z,
            rng.gen_range(-0.6..0.6) * z,
            z,
        );
        let twist = random_twist(&mut rng);
        // The point is fixed; the camera moves by exp(twist h): in the moved camera's frame the
        // point is exp(twist h)^-1 p.
        let seen = |dt: f64| {
            let q = exp_twist(&twist, dt).inverse() * p;
            Vector2::new(q.x / q.z, q.y / q.z)
        };
        let finite_difference = (seen(h) - seen(-h)) / (2.0 * h);
        let l = point_interaction_matrix(&Vector2::new(p.x / p.z, p.y / p.z), p.z).unwrap();
        let predicted = l * twist.to_vector();
        worst = worst.max((predicted - finite_difference).amax());
    }
    println!("interaction matrix vs finite differences: worst {worst:.2e}");
    assert!(worst < 1e-6, "worst {worst:e}");
}

struct IbvsRun {
    /// The first time the mean corner error falls below 1 px (s).
    below_1px_s: Option<f64>,
    /// The mean corner error at the end (px).
    final_px: f64,
    /// The time after which the mean corner error stays below 1 px (s).
    settled_1px_s: f64,
    /// Whether every corner stayed inside the image throughout.
    stayed_in_image: bool,
    /// The smallest distance of a corner from the image's border over the run (px).
    min_margin_px: f64,
    /// The camera's largest distance from where it started (m).
    max_travel_m: f64,
    /// The least of `e(t) . e(0) / |e(0)|^2`: negative when the image error overshoots.
    min_progress: f64,
}

/// IBVS in the ideal kinematic simulation from `start` for `duration_s`, the features
/// `delay_steps` ms old, compensated or not.
fn run_ibvs(
    start: &Pose,
    choice: InteractionChoice,
    gain_per_s: f64,
    duration_s: f64,
    delay_steps: usize,
    compensate: bool,
) -> IbvsRun {
    let camera = PinholeCamera::nominal();
    let corners = tag_corners();
    let goal = IbvsGoal::from_pose(&camera, &corners, &goal_camera_from_tag()).unwrap();
    let mut world_from_camera = *start;
    // Before the start the camera was at rest there.
    let mut history = vec![world_from_camera; delay_steps + 1];
    let e0 = IbvsFeatures::from_pose(&camera, &corners, &start.inverse())
        .map(|f| error_vector(&f, &goal))
        .unwrap();
    let mut run = IbvsRun {
        below_1px_s: None,
        settled_1px_s: 0.0,
        final_px: f64::INFINITY,
        stayed_in_image: true,
        min_margin_px: f64::INFINITY,
        min_progress: 1.0,
        max_travel_m: 0.0,
    };
    let steps = (duration_s / DT_S).round() as usize;
    for step in 0..=steps {
        let t = step as f64 * DT_S;
        let camera_from_tag = world_from_camera.inverse();
        let Some(px) = true_pixels(&camera, &camera_from_tag) else {
            run.stayed_in_image = false;
            break;
        };
        for p in &px {
            run.stayed_in_image &= camera.in_image(p);
            let margin =
                p.x.min(p.y)
                    .min(camera.width as f64 - 1.0 - p.x)
                    .min(camera.height as f64 - 1.0 - p.y);
            run.min_margin_px = run.min_margin_px.min(margin);
        }
        run.max_travel_m = run
            .max_travel_m
            .max((world_from_camera.translation.vector - start.translation.vector).norm());
        let now_px = mean_pixel_error(&px, &goal.features.pixels_px);
        run.final_px = now_px;
        if run.below_1px_s.is_none() && now_px < 1.0 {
            run.below_1px_s = Some(t);
        }
        if now_px >= 1.0 {
            run.settled_1px_s = t + DT_S;
        }
        let truth = IbvsFeatures::from_pose(&camera, &corners, &camera_from_tag).unwrap();
        run.min_progress = run
            .min_progress
            .min(error_vector(&truth, &goal).dot(&e0) / e0.norm_squared());
        // The detection of the exposure `delay_steps` ago: its pixels and its pose estimate
        // (exact here).
        let world_from_camera_then = history[0];
        let camera_then_from_tag = world_from_camera_then.inverse();
        let features = if delay_steps == 0 {
            let px = true_pixels(&camera, &camera_then_from_tag).unwrap();
            IbvsFeatures::from_pixels(&camera, &px, &corners, &camera_then_from_tag).unwrap()
        } else if compensate {
            let then_from_now = world_from_camera_then.inverse() * world_from_camera;
            predict_ibvs_features(&camera, &corners, &camera_then_from_tag, &then_from_now).unwrap()
        } else {
            let px = true_pixels(&camera, &camera_then_from_tag).unwrap();
            IbvsFeatures::from_pixels(&camera, &px, &corners, &camera_then_from_tag).unwrap()
        };
        let command = ibvs_control(&goal, &features, choice, gain_per_s).unwrap();
        world_from_camera *= exp_twist(&command.twist, DT_S);
        history.rotate_left(1);
        *history.last_mut().unwrap() = world_from_camera;
    }
    run
}

fn error_vector(features: &IbvsFeatures, goal: &IbvsGoal) -> nalgebra::SVector<f64, 8> {
    let mut e = nalgebra::SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let d = features.normalised[k] - goal.features.normalised[k];
        e[2 * k] = d.x;
        e[2 * k + 1] = d.y;
    }
    e
}

#[test]
fn ibvs_brings_the_corners_home_within_5_s_without_leaving_the_image() {
    let gain_per_s = 1.5;
    let start = ibvs_start();
    let camera = PinholeCamera::nominal();
    let px0 = true_pixels(&camera, &start.inverse()).unwrap();
    let goal = true_pixels(&camera, &goal_camera_from_tag()).unwrap();
    println!(
        "start: mean corner error {:.1} px",
        mean_pixel_error(&px0, &goal)
    );
    for choice in [
        InteractionChoice::Mean,
        InteractionChoice::Current,
        InteractionChoice::Desired,
    ] {
        let run = run_ibvs(&start, choice, gain_per_s, 5.0, 0, false);
        println!(
            "{choice:?}: below 1 px at {:.3} s and for good at {:.3} s, {:.4} px at 5 s, in \
             image {}, least margin {:.1} px",
            run.below_1px_s.unwrap_or(f64::NAN),
            run.settled_1px_s,
            run.final_px,
            run.stayed_in_image,
            run.min_margin_px
        );
        assert!(run.stayed_in_image, "{choice:?}");
        assert!(
            run.settled_1px_s < 5.0,
            "{choice:?}: {} s",
            run.settled_1px_s
        );
    }
}

/// C&H's case against the current and the desired matrices: a pure rotation about the optical
/// axis. The camera need not translate at all; with `L_e` it retreats, with `L_e*` it advances
/// towards the tag, with the mean it stays nearer. At exactly 90 deg the square's corners sit
/// on each other's goals and the mean matrix is singular: refused, not inverted.
#[test]
fn about_the_optical_axis_the_mean_matrix_translates_least() {
    let about_axis = |angle_deg| {
        offset_camera(
            &goal_camera_from_tag().inverse(),
            Vector3::zeros(),
            Vector3::z(),
            angle_deg,
        )
    };
    let camera = PinholeCamera::nominal();
    let corners = tag_corners();
    let goal = IbvsGoal::from_pose(&camera, &corners, &goal_camera_from_tag()).unwrap();
    let quarter = IbvsFeatures::from_pose(&camera, &corners, &about_axis(90.0).inverse()).unwrap();
    let refused = ibvs_control(&goal, &quarter, InteractionChoice::Mean, 1.5).unwrap_err();
    println!("90 deg about the axis, Mean: {refused}");
    assert_eq!(field(refused), "interaction_matrix");
    let start = about_axis(60.0);
    let mut travel = Vec::new();
    for choice in [
        InteractionChoice::Mean,
        InteractionChoice::Current,
        InteractionChoice::Desired,
    ] {
        let run = run_ibvs(&start, choice, 1.5, 8.0, 0, false);
        println!(
            "60 deg about the axis, {choice:?}: settled below 1 px at {:.3} s, the camera \
             travelled up to {:.4} m, in image {}",
            run.settled_1px_s, run.max_travel_m, run.stayed_in_image
        );
        travel.push(run.max_travel_m);
    }
    // The mean's camera only turns (C&H's "L = 1/2 (L_e + L_e*)" case); the others translate
    // by centimetres.
    assert!(travel[0] < 1e-6, "{travel:?}");
    assert!(travel[1] > 0.01 && travel[2] > 0.01, "{travel:?}");
}

#[test]
fn the_conditioning_of_the_goal_is_modest() {
    let camera = PinholeCamera::nominal();
    let goal = IbvsGoal::from_pose(&camera, &tag_corners(), &goal_camera_from_tag()).unwrap();
    let (_, condition) = pseudo_inverse(&interaction_matrix(&goal.features).unwrap()).unwrap();
    println!("condition number of L* at the goal: {condition:.1}");
    assert!(condition < 1e3, "{condition}");
}

struct PbvsRun {
    /// The largest relative deviation of `|e_t(t)| / |e_t(0)|` and `theta(t) / theta(0)` from
    /// `exp(-lambda t)`, at the check times.
    worst_decay_deviation: f64,
    /// The camera's origin's largest distance from its start-goal chord (m).
    camera_path_deviation_m: f64,
    /// The tag's origin's largest distance, in the camera frame, from its start-goal chord (m).
    tag_path_deviation_m: f64,
    final_translation_m: f64,
    final_rotation_rad: f64,
}

fn distance_from_chord(p: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let d = (b - a).normalize();
    let r = p - a;
    (r - d * r.dot(&d)).norm()
}

fn run_pbvs(start: &Pose, formulation: PbvsFormulation, gain_per_s: f64) -> PbvsRun {
    let desired = goal_camera_from_tag();
    let world_from_goal = desired.inverse();
    let mut world_from_camera = *start;
    let first = pbvs_control(&start.inverse(), &desired, formulation, gain_per_s).unwrap();
    let (t0, theta0) = (
        first.error.fixed_rows::<3>(0).norm(),
        first.rotation_error_rad,
    );
    let camera_start = start.translation.vector;
    let camera_goal = world_from_goal.translation.vector;
    let tag_start = start.inverse().translation.vector;
    let tag_goal = desired.translation.vector;
    let checks_s = [0.5, 1.0, 2.0, 3.0, 5.0];
    let mut run = PbvsRun {
        worst_decay_deviation: 0.0,
        camera_path_deviation_m: 0.0,
        tag_path_deviation_m: 0.0,
        final_translation_m: f64::NAN,
        final_rotation_rad: f64::NAN,
    };
    let steps = (20.0 / gain_per_s / DT_S).round() as usize;
    for step in 0..=steps {
        let t = step as f64 * DT_S;
        let camera_from_tag = world_from_camera.inverse();
        let command = pbvs_control(&camera_from_tag, &desired, formulation, gain_per_s).unwrap();
        if checks_s.iter().any(|c| (c - t).abs() < DT_S / 2.0) {
            let expected = (-gain_per_s * t).exp();
            let translation = command.error.fixed_rows::<3>(0).norm() / t0 / expected - 1.0;
            let rotation = command.rotation_error_rad / theta0 / expected - 1.0;
            run.worst_decay_deviation = run
                .worst_decay_deviation
                .max(translation.abs())
                .max(rotation.abs());
        }
        run.camera_path_deviation_m = run.camera_path_deviation_m.max(distance_from_chord(
            &world_from_camera.translation.vector,
            &camera_start,
            &camera_goal,
        ));
        run.tag_path_deviation_m = run.tag_path_deviation_m.max(distance_from_chord(
            &camera_from_tag.translation.vector,
            &tag_start,
            &tag_goal,
        ));
        run.final_translation_m = command.translation_error_m;
        run.final_rotation_rad = command.rotation_error_rad;
        world_from_camera *= exp_twist(&command.twist, DT_S);
    }
    run
}

#[test]
fn pbvs_decays_exponentially_on_the_formulations_straight_line() {
    let gain_per_s = 1.0;
    // Farther than the IBVS start, so that a curved path shows.
    let start = offset_camera(
        &goal_camera_from_tag().inverse(),
        Vector3::new(0.15, -0.1, -0.12),
        Vector3::new(0.5, 0.3, 0.8),
        60.0,
    );
    let camera_line = run_pbvs(&start, PbvsFormulation::CameraStraightLine, gain_per_s);
    let tag_line = run_pbvs(&start, PbvsFormulation::TargetStraightLine, gain_per_s);
    for (name, run) in [("camera line", &camera_line), ("tag line", &tag_line)] {
        println!(
            "{name}: decay deviation from exp(-lambda t) {:.2e}, camera path off its chord \
             {:.2e} m, tag path off its chord {:.2e} m, final {:.1e} m {:.1e} rad",
            run.worst_decay_deviation,
            run.camera_path_deviation_m,
            run.tag_path_deviation_m,
            run.final_translation_m,
            run.final_rotation_rad
        );
        assert!(run.worst_decay_deviation < 0.02, "{name}");
        assert!(run.final_translation_m < 1e-6, "{name}");
        assert!(run.final_rotation_rad < 1e-6, "{name}");
    }
    // Each formulation's own straight line, and the other's curve (so the measure can fail).
    assert!(camera_line.camera_path_deviation_m < 1e-4);
    assert!(tag_line.tag_path_deviation_m < 1e-4);
    assert!(camera_line.tag_path_deviation_m > 1e-2);
    assert!(tag_line.camera_path_deviation_m > 1e-2);
}

#[test]
fn compensated_features_are_the_features_of_now() {
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let camera = PinholeCamera::nominal();
    let corners = tag_corners();
    let mut worst_features = 0.0f64;
    let mut worst_pose = 0.0f64;
    let mut worst_stale_px = 0.0f64;
    for _ in 0..50 {
        let world_from_then = offset_camera(
            &goal_camera_from_tag().inverse(),
            Vector3::from_fn(|_, _| rng.gen_range(-0.05..0.05)),
            Vector3::from_fn(|_, _| rng.gen_range(-1.0..1.0)),
            rng.gen_range(-15.0..15.0),
        );
        // 40 ms of a camera moving at up to 0.5 m/s and 1 rad/s.
        let world_from_now = world_from_then * exp_twist(&random_twist(&mut rng), 0.04);
        let then_from_now = world_from_then.inverse() * world_from_now;
        let then_from_tag = world_from_then.inverse();
        let predicted =
            predict_ibvs_features(&camera, &corners, &then_from_tag, &then_from_now).unwrap();
        let truth = IbvsFeatures::from_pose(&camera, &corners, &world_from_now.inverse()).unwrap();
        for k in 0..4 {
            worst_features = worst_features
                .max((predicted.normalised[k] - truth.normalised[k]).amax())
                .max((predicted.depth_m[k] - truth.depth_m[k]).abs());
        }
        let pose = predict_camera_from_tag(&then_from_tag, &then_from_now).unwrap();
        let now_from_tag = world_from_now.inverse();
        worst_pose = worst_pose
            .max((pose.translation.vector - now_from_tag.translation.vector).amax())
            .max(rotation_angle(
                &(pose.rotation.inverse() * now_from_tag.rotation),
            ));
        // What the stale features miss: what compensation is for.
        let stale = IbvsFeatures::from_pose(&camera, &corners, &then_from_tag).unwrap();
        for k in 0..4 {
            worst_stale_px = worst_stale_px.max((stale.pixels_px[k] - truth.pixels_px[k]).norm());
        }
    }
    println!(
        "compensation: features {worst_features:.1e}, pose {worst_pose:.1e}; the stale corners \
         were up to {worst_stale_px:.1} px off"
    );
    assert!(worst_features < 1e-9, "{worst_features:e}");
    assert!(worst_pose < 1e-9, "{worst_pose:e}");
}

/// A pure delay in this kinematic loop is `e_dot(t) = -lambda e(t - tau)`, whose dominant root
/// `s = -lambda exp(-s tau)` is real and faster than `-lambda` up to `lambda tau = 1/e` (9.2 /s
/// for 40 ms) and a damped oscillation beyond: at a low gain the stale loop reaches 1 px sooner
/// than the undelayed one, at a high gain it overshoots and rings. Compensated, the loop is the
/// undelayed one at either gain (the delay and the prediction cancel exactly here).
#[test]
fn with_a_40_ms_delay_compensation_restores_the_undelayed_loop() {
    let start = ibvs_start();
    let delay_steps = 40;
    let mut runs = Vec::new();
    for gain_per_s in [1.5, 20.0] {
        let run = |delay, compensate| {
            run_ibvs(
                &start,
                InteractionChoice::Mean,
                gain_per_s,
                5.0,
                delay,
                compensate,
            )
        };
        let (undelayed, stale, compensated) = (
            run(0, false),
            run(delay_steps, false),
            run(delay_steps, true),
        );
        println!(
            "lambda {gain_per_s}: settled below 1 px at {:.3} s undelayed, {:.3} s delayed, \
             {:.3} s compensated; overshoot (least e(t).e(0)/|e(0)|^2) {:.4} / {:.4} / {:.4}",
            undelayed.settled_1px_s,
            stale.settled_1px_s,
            compensated.settled_1px_s,
            undelayed.min_progress,
            stale.min_progress,
            compensated.min_progress
        );
        assert!((compensated.settled_1px_s - undelayed.settled_1px_s).abs() <= 1.5 * DT_S);
        assert!(
            compensated.min_progress > -1e-3,
            "{}",
            compensated.min_progress
        );
        assert!(compensated.stayed_in_image && stale.stayed_in_image);
        runs.push((stale, compensated, undelayed));
    }
    let (low_stale, _, low_undelayed) = &runs[0];
    let (high_stale, high_compensated, _) = &runs[1];
    // At lambda tau = 0.06 the delay only acts as a little more gain.
    assert!(low_stale.settled_1px_s < low_undelayed.settled_1px_s);
    assert!(low_stale.min_progress > -1e-3);
    // At lambda tau = 0.8 the stale loop overshoots by a tenth or more and settles later.
    assert!(
        high_stale.min_progress < -0.1,
        "{}",
        high_stale.min_progress
    );
    assert!(high_stale.settled_1px_s > 1.5 * high_compensated.settled_1px_s);
}

#[test]
fn the_tool_points_twist_is_the_derivative_of_its_pose() {
    let mut rng = ChaCha8Rng::seed_from_u64(560);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for _ in 0..100 {
        let base_from_flange = random_pose(&mut rng, 0.8);
        let flange_from_camera = random_pose(&mut rng, 0.1);
        let tool_in_flange = Vector3::from_fn(|_, _| rng.gen_range(-0.2..0.2));
        let twist = random_twist(&mut rng);
        let mapped = camera_twist_to_tool_base(
            &twist,
            &base_from_flange,
            &flange_from_camera,
            &tool_in_flange,
        )
        .unwrap();
        // The flange moves with the camera: base_from_flange(t) = base_from_camera(t)
        // camera_from_flange.
        let flange_at = |dt: f64| {
            base_from_flange
                * flange_from_camera
                * exp_twist(&twist, dt)
                * flange_from_camera.inverse()
        };
        let (plus, minus) = (flange_at(h), flange_at(-h));
        let tool = Point3::from(tool_in_flange);
        let v = ((plus * tool) - (minus * tool)) / (2.0 * h);
        let w = rotation_vector(&(plus.rotation * minus.rotation.inverse())) / (2.0 * h);
        worst = worst
            .max((v - mapped.linear_m_s).amax())
            .max((w - mapped.angular_rad_s).amax());
    }
    println!("tool twist vs finite differences: worst {worst:.2e}");
    assert!(worst < 1e-6, "{worst:e}");
}

#[test]
fn saturation_scales_the_whole_twist() {
    let twist = Twist::new(Vector3::new(0.3, -0.4, 0.0), Vector3::new(0.0, 0.2, 0.0));
    // Linear 0.5 m/s over a 0.1 limit: a fifth, the angular part with it.
    let s = saturate_twist(&twist, 0.1, 1.0).unwrap();
    assert!((s.linear_m_s.norm() - 0.1).abs() < 1e-12);
    assert!((s.angular_rad_s - twist.angular_rad_s * 0.2).norm() < 1e-12);
    // Angular over its limit: the tighter of the two wins.
    let s = saturate_twist(&twist, 0.4, 0.05).unwrap();
    assert!((s.angular_rad_s.norm() - 0.05).abs() < 1e-12);
    assert!((s.linear_m_s - twist.linear_m_s * 0.25).norm() < 1e-12);
    // Within both: unchanged.
    assert_eq!(saturate_twist(&twist, 1.0, 1.0).unwrap(), twist);
    assert_eq!(twist.to_array(), [0.3, -0.4, 0.0, 0.0, 0.2, 0.0]);
}

fn field(e: VisionError) -> &'static str {
    match e {
        VisionError::Invalid { field, .. } => field,
        other => panic!("not Invalid: {other:?}"),
    }
}

#[test]
fn bad_inputs_are_named_errors() {
    let camera = PinholeCamera::nominal();
    let corners = tag_corners();
    let goal_pose = goal_camera_from_tag();
    let goal = IbvsGoal::from_pose(&camera, &corners, &goal_pose).unwrap();
    let good = IbvsFeatures::from_pose(&camera, &corners, &goal_pose).unwrap();

    // A point behind the camera, and depths at or below zero.
    let mut behind = corner_points(&goal_pose);
    behind[2].z = -0.3;
    assert_eq!(
        field(IbvsFeatures::from_points(&camera, &behind).unwrap_err()),
        "depth_m"
    );
    let tag_behind = Pose::from_parts(Translation3::new(0.0, 0.0, -0.4), Rotation3::identity());
    let px = true_pixels(&camera, &goal_pose).unwrap();
    assert_eq!(
        field(IbvsFeatures::from_pixels(&camera, &px, &corners, &tag_behind).unwrap_err()),
        "depth_m"
    );
    assert_eq!(
        field(
            predict_ibvs_features(&camera, &corners, &tag_behind, &Pose::identity()).unwrap_err()
        ),
        "depth_m"
    );
    for z in [0.0, -1.0, f64::NAN] {
        let e = point_interaction_matrix(&Vector2::new(0.1, 0.1), z).unwrap_err();
        assert_eq!(field(e), "depth_m");
    }
    let mut zero_depth = good;
    zero_depth.depth_m[1] = 0.0;
    for choice in [
        InteractionChoice::Current,
        InteractionChoice::Desired,
        InteractionChoice::Mean,
    ] {
        assert_eq!(
            field(ibvs_control(&goal, &zero_depth, choice, 1.0).unwrap_err()),
            "depth_m"
        );
    }

    // NaN anywhere.
    let mut nan_px = px;
    nan_px[0].x = f64::NAN;
    assert_eq!(
        field(IbvsFeatures::from_pixels(&camera, &nan_px, &corners, &goal_pose).unwrap_err()),
        "corners_px"
    );
    let mut nan_features = good;
    nan_features.normalised[3].y = f64::NAN;
    assert_eq!(
        field(ibvs_control(&goal, &nan_features, InteractionChoice::Mean, 1.0).unwrap_err()),
        "normalised"
    );
    assert_eq!(
        field(ibvs_control(&goal, &good, InteractionChoice::Mean, f64::NAN).unwrap_err()),
        "gain_per_s"
    );
    let nan_pose = Pose::from_parts(Translation3::new(f64::NAN, 0.0, 0.4), Rotation3::identity());
    for formulation in [
        PbvsFormulation::CameraStraightLine,
        PbvsFormulation::TargetStraightLine,
    ] {
        assert_eq!(
            field(pbvs_control(&nan_pose, &goal_pose, formulation, 1.0).unwrap_err()),
            "camera_from_tag"
        );
        assert_eq!(
            field(pbvs_control(&goal_pose, &nan_pose, formulation, 1.0).unwrap_err()),
            "desired_camera_from_tag"
        );
    }
    assert_eq!(
        field(predict_camera_from_tag(&goal_pose, &nan_pose).unwrap_err()),
        "camera_then_from_camera_now"
    );
    let nan_twist = Twist::new(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros());
    assert_eq!(
        field(saturate_twist(&nan_twist, 1.0, 1.0).unwrap_err()),
        "twist"
    );
    assert_eq!(
        field(saturate_twist(&Twist::default(), f64::NAN, 1.0).unwrap_err()),
        "max_linear_m_s"
    );
    assert_eq!(
        field(
            camera_twist_to_tool_base(&nan_twist, &goal_pose, &goal_pose, &Vector3::zeros())
                .unwrap_err()
        ),
        "camera_twist"
    );
    assert_eq!(
        field(
            camera_twist_to_tool_base(
                &Twist::default(),
                &goal_pose,
                &goal_pose,
                &Vector3::new(0.0, f64::INFINITY, 0.0)
            )
            .unwrap_err()
        ),
        "tool_in_flange_m"
    );
    let mut bad_camera = camera;
    bad_camera.fx = f64::NAN;
    assert_eq!(
        field(IbvsGoal::from_pose(&bad_camera, &corners, &goal_pose).unwrap_err()),
        "fx"
    );

    // Degenerate corners: all four at one point, as pixels and as features; and a stacked
    // interaction matrix of four equal points.
    let one_point = [Vector2::new(320.0, 240.0); 4];
    assert_eq!(
        field(IbvsFeatures::from_pixels(&camera, &one_point, &corners, &goal_pose).unwrap_err()),
        "corners"
    );
    let mut collapsed = good;
    collapsed.normalised = [Vector2::new(0.01, -0.02); 4];
    for choice in [
        InteractionChoice::Current,
        InteractionChoice::Desired,
        InteractionChoice::Mean,
    ] {
        assert_eq!(
            field(ibvs_control(&goal, &collapsed, choice, 1.0).unwrap_err()),
            "corners"
        );
    }
    let single = point_interaction_matrix(&Vector2::new(0.01, -0.02), 0.4).unwrap();
    let mut stacked = nalgebra::SMatrix::<f64, 8, 6>::zeros();
    for k in 0..4 {
        stacked.fixed_view_mut::<2, 6>(2 * k, 0).copy_from(&single);
    }
    assert_eq!(
        field(pseudo_inverse(&stacked).unwrap_err()),
        "interaction_matrix"
    );
    let mut nan_l = stacked;
    nan_l[(0, 0)] = f64::NAN;
    assert_eq!(
        field(pseudo_inverse(&nan_l).unwrap_err()),
        "interaction_matrix"
    );
    // A rotation that is not one.
    let skewed = Pose::from_parts(
        Translation3::new(0.0, 0.0, 0.4),
        Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)),
    );
    assert_eq!(
        field(
            pbvs_control(
                &skewed,
                &goal_pose,
                PbvsFormulation::CameraStraightLine,
                1.0
            )
            .unwrap_err()
        ),
        "camera_from_tag"
    );
}
