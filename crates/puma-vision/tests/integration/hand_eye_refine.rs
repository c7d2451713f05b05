//! The hand-eye refinement against a truth it does not share: a camera whose focal length is
//! 1.2 % longer and whose principal point is 2 px off the nominal camera's, on a bracket a few
//! mm and a degree off its drawing, looking at a tag on the table from ten stations. The
//! corners are the true camera's exact projections, with and without 0.15 px of noise; the
//! starting point is what the rest of the crate gives (PnP through the nominal camera, then
//! Park and Martin). Then the sets the refinement must refuse.

use nalgebra::{Rotation3, Translation3, Unit, Vector2, Vector3};
use puma_model::rotation::angle_between;
use puma_model::Pose;
use puma_vision::{
    estimate_tag_pose, refine_eye_in_hand, solve_eye_in_hand, AprilTag, CornerStation,
    HandEyeSolution, HandEyeStation, PinholeCamera, RefineOptions, RefineStop, RefinedHandEye,
    VisionError,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const NOISE_PX: f64 = 0.15;
const STATIONS: usize = 10;
/// How far the camera's axis swings off the tag's centre, about each of its x and y axes (deg).
const SWING: f64 = 6.0;
/// The tag's black square (m).
const TAG_M: f64 = 0.15;

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn nominal_camera() -> PinholeCamera {
    PinholeCamera::nominal()
}

/// The real camera: focal lengths 1.2 % longer, the principal point (+2.1, -1.7) px off.
fn true_camera() -> PinholeCamera {
    let n = PinholeCamera::nominal();
    PinholeCamera {
        fx: n.fx * 1.012,
        fy: n.fy * 1.012,
        cx: n.cx + 2.1,
        cy: n.cy - 1.7,
        ..n
    }
}

fn tag() -> AprilTag {
    AprilTag::tag36h11(7, TAG_M).unwrap()
}

/// The bracket as drawn: the camera 70 mm ahead of and 30 mm below the flange, its axes the
/// flange's.
fn nominal_flange_from_camera() -> Pose {
    Pose::from_parts(Translation3::new(0.07, 0.0, 0.03), Rotation3::identity())
}

/// The bracket as built: (+3.5, -2.2, -3.2) mm and 1.1 deg off the drawing.
fn true_flange_from_camera() -> Pose {
    let axis = Unit::new_normalize(Vector3::new(0.3, -0.8, 0.5));
    Pose::from_parts(
        Translation3::new(0.0735, -0.0022, 0.0268),
        Rotation3::from_axis_angle(&axis, 1.1f64.to_radians()),
    )
}

/// The tag lying face up on the table (its z axis into the table), turned 20 deg about the
/// vertical.
fn true_base_from_tag() -> Pose {
    Pose::from_parts(
        Translation3::new(0.55, 0.05, 0.0),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.35),
    )
}

struct Scene {
    /// The true camera's pose at each station (base frame).
    base_from_camera: Vec<Pose>,
    /// The flange's, from the true mount.
    base_from_flange: Vec<Pose>,
}

/// Ten viewpoints around the tag: 0.35 to 0.5 m away, the line of sight tilted 10 to 25 deg
/// from the vertical towards ten directions around the tag, the camera turned about its axis by
/// up to +-30 deg and its axis swung up to +-6 deg off the tag's centre (so that the tag falls
/// on different parts of the image, as a calibration's views should).
fn scene(seed: u64) -> Scene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = true_base_from_tag();
    let x = true_flange_from_camera();
    let mut base_from_camera = Vec::new();
    for k in 0..STATIONS {
        let distance = rng.gen_range(0.35..0.50);
        let tilt = rng.gen_range(10.0f64..25.0).to_radians();
        let azimuth =
            2.0 * std::f64::consts::PI * k as f64 / STATIONS as f64 + rng.gen_range(-0.3..0.3);
        let up = Vector3::new(
            tilt.sin() * azimuth.cos(),
            tilt.sin() * azimuth.sin(),
            tilt.cos(),
        );
        let position = w.translation.vector + distance * up;
        let z = -up;
        let x_axis = (Vector3::x() - z * z.x).normalize();
        let y_axis = z.cross(&x_axis);
        let look = Rotation3::from_basis_unchecked(&[x_axis, y_axis, z]);
        let roll = rng.gen_range(-30.0f64..30.0).to_radians();
        let swing_x = rng.gen_range(-SWING..SWING).to_radians();
        let swing_y = rng.gen_range(-SWING..SWING).to_radians();
        let rotation = look
            * Rotation3::from_axis_angle(&Vector3::z_axis(), roll)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), swing_x)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), swing_y);
        base_from_camera.push(Pose::from_parts(Translation3::from(position), rotation));
    }
    let base_from_flange = base_from_camera.iter().map(|c| c * x.inverse()).collect();
    Scene {
        base_from_camera,
        base_from_flange,
    }
}

/// The corners the true camera sees at every station, with Gaussian noise of `noise_px` per
/// coordinate (seeded by `noise_seed`); every corner checked inside the image.
fn corner_stations(scene: &Scene, noise_px: f64, noise_seed: u64) -> Vec<CornerStation> {
    let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
    let camera = true_camera();
    let object = tag().corners_m();
    scene
        .base_from_camera
        .iter()
        .zip(&scene.base_from_flange)
        .enumerate()
        .map(|(i, (c, f))| {
            let camera_from_tag = c.inverse() * true_base_from_tag();
            let corners_px = object.map(|o| {
                let p = camera_from_tag * nalgebra::Point3::new(o.x, o.y, 0.0);
                let px = camera.project(&p).expect("in front of the camera");
                assert!(
                    camera.in_image(&px),
                    "station {i}: corner at {px} off the image"
                );
                px + Vector2::new(gaussian(&mut rng), gaussian(&mut rng)) * noise_px
            });
            CornerStation {
                base_from_flange: *f,
                corners_px,
            }
        })
        .collect()
}

/// What the crate gives without the refinement: each station's tag pose by PnP through the
/// NOMINAL camera, then Park and Martin.
fn park_martin_from_nominal(stations: &[CornerStation]) -> HandEyeSolution {
    let nominal = nominal_camera();
    let tag = tag();
    let pose_stations: Vec<HandEyeStation> = stations
        .iter()
        .map(|s| HandEyeStation {
            base_from_flange: s.base_from_flange,
            camera_from_tag: estimate_tag_pose(&nominal, &tag, &s.corners_px)
                .unwrap()
                .camera_from_tag,
        })
        .collect();
    solve_eye_in_hand(&pose_stations).unwrap()
}

fn refine_from(
    start: &HandEyeSolution,
    stations: &[CornerStation],
    options: RefineOptions,
) -> RefinedHandEye {
    refine_eye_in_hand(
        &nominal_camera(),
        &tag(),
        stations,
        &start.flange_from_camera,
        &start.base_from_tag,
        options,
    )
    .unwrap()
}

/// (translation error mm, rotation error deg) of `estimate` against `truth`.
fn pose_error(estimate: &Pose, truth: &Pose) -> (f64, f64) {
    (
        (estimate.translation.vector - truth.translation.vector).norm() * 1e3,
        angle_between(&estimate.rotation, &truth.rotation).to_degrees(),
    )
}

/// (relative focal errors fx, fy; principal point errors cx, cy in px).
fn intrinsics_error(estimate: &PinholeCamera) -> (f64, f64, f64, f64) {
    let t = true_camera();
    (
        estimate.fx / t.fx - 1.0,
        estimate.fy / t.fy - 1.0,
        estimate.cx - t.cx,
        estimate.cy - t.cy,
    )
}

fn report(label: &str, refined: &RefinedHandEye) {
    let (xt, xr) = pose_error(&refined.flange_from_camera, &true_flange_from_camera());
    let (wt, wr) = pose_error(&refined.base_from_tag, &true_base_from_tag());
    let (efx, efy, ecx, ecy) = intrinsics_error(&refined.camera);
    let s = &refined.std;
    println!(
        "{label}: {} iterations ({:?}); RMS {:.3} -> {:.3} px, max {:.3} -> {:.3} px, \
         sigma {:.3} px",
        refined.iterations,
        refined.stop,
        refined.initial_rms_px,
        refined.rms_px,
        refined.initial_max_px,
        refined.max_px,
        refined.sigma_px
    );
    println!(
        "  X error {xt:.3} mm {xr:.3} deg (std {:.3?} mm, {:.3?} deg); W error {wt:.3} mm \
         {wr:.3} deg (std {:.3?} mm)",
        s.flange_from_camera_translation_mm.as_slice(),
        s.flange_from_camera_rotation_deg.as_slice(),
        s.base_from_tag_translation_mm.as_slice()
    );
    println!(
        "  fx {:+.3} %, fy {:+.3} %, cx {ecx:+.3} px, cy {ecy:+.3} px (std fx {:?} fy {:?} cx \
         {:?} cy {:?} px)",
        efx * 100.0,
        efy * 100.0,
        s.fx_px,
        s.fy_px,
        s.cx_px,
        s.cy_px
    );
}

#[test]
fn the_truth_is_in_view_and_the_tag_pose_estimate_is_biased_by_the_nominal_intrinsics() {
    let scene = scene(1);
    let stations = corner_stations(&scene, 0.0, 0);
    let nominal = nominal_camera();
    let tag = tag();
    let mut depth_ratio = Vec::new();
    for (s, c) in stations.iter().zip(&scene.base_from_camera) {
        let truth = c.inverse() * true_base_from_tag();
        let estimate = estimate_tag_pose(&nominal, &tag, &s.corners_px).unwrap();
        depth_ratio.push(estimate.camera_from_tag.translation.z / truth.translation.z);
    }
    println!("PnP depth through the nominal camera / true depth: {depth_ratio:.4?}");
    // The nominal focal length is 1.2 % short: the tag comes out about 1.2 % nearer.
    for r in &depth_ratio {
        assert!((r - 1.0 / 1.012).abs() < 0.004, "{r}");
    }
}

#[test]
fn refinement_recovers_the_mount_and_the_intrinsics_from_noisy_corners() {
    let scene = scene(1);
    let stations = corner_stations(&scene, NOISE_PX, 42);
    let start = park_martin_from_nominal(&stations);
    let (pm_t, pm_r) = pose_error(&start.flange_from_camera, &true_flange_from_camera());
    println!("Park-Martin through the nominal camera: X off by {pm_t:.3} mm, {pm_r:.3} deg");
    // (a) the problem is real.
    assert!(pm_t > 1.0, "Park-Martin is already within {pm_t} mm");

    let refined = refine_from(&start, &stations, RefineOptions::default());
    report("refined (fx, fy, cx, cy free)", &refined);
    let (xt, xr) = pose_error(&refined.flange_from_camera, &true_flange_from_camera());
    let (efx, efy, ecx, ecy) = intrinsics_error(&refined.camera);
    // (b) the mount within 1 mm and 0.5 deg, the focal length within 0.3 %, the principal
    // point within 1.5 px.
    assert!(xt < 1.0, "X translation off by {xt} mm");
    assert!(xr < 0.5, "X rotation off by {xr} deg");
    assert!(efx.abs() < 0.003 && efy.abs() < 0.003, "focal {efx} {efy}");
    assert!(
        ecx.abs() < 1.5 && ecy.abs() < 1.5,
        "principal point {ecx} {ecy}"
    );
    assert!(
        xt < pm_t / 3.0,
        "the refinement gained little: {pm_t} -> {xt} mm"
    );
    // (c) what is left is the noise (0.15 px a coordinate, 0.21 px a corner).
    assert!(
        (0.1..0.3).contains(&refined.rms_px),
        "RMS after {}",
        refined.rms_px
    );
    assert!(refined.initial_rms_px > refined.rms_px);
    assert!(
        (0.1..0.2).contains(&refined.sigma_px),
        "sigma {}",
        refined.sigma_px
    );
    assert_ne!(refined.stop, RefineStop::IterationCap);
    assert_eq!(refined.station_rms_px.len(), STATIONS);
    // The errors lie within 4 of their predicted standard deviations, axis by axis.
    let dt = (refined.flange_from_camera.translation.vector
        - true_flange_from_camera().translation.vector)
        * 1e3;
    for k in 0..3 {
        let sd = refined.std.flange_from_camera_translation_mm[k];
        assert!(
            dt[k].abs() < 4.0 * sd,
            "X translation axis {k}: {} mm, std {sd}",
            dt[k]
        );
    }
    let fx_sd = refined.std.fx_px.unwrap();
    let fx_err = refined.camera.fx - true_camera().fx;
    assert!(fx_err.abs() < 4.0 * fx_sd, "fx {fx_err} px, std {fx_sd}");
}

#[test]
fn noise_free_corners_give_the_truth_to_rounding() {
    let scene = scene(1);
    let stations = corner_stations(&scene, 0.0, 0);
    let start = park_martin_from_nominal(&stations);
    let (pm_t, pm_r) = pose_error(&start.flange_from_camera, &true_flange_from_camera());
    println!("noise-free Park-Martin through the nominal camera: {pm_t:.3} mm, {pm_r:.3} deg");
    assert!(pm_t > 1.0, "{pm_t}");
    let refined = refine_from(&start, &stations, RefineOptions::default());
    report("noise-free", &refined);
    let (xt, xr) = pose_error(&refined.flange_from_camera, &true_flange_from_camera());
    let (wt, wr) = pose_error(&refined.base_from_tag, &true_base_from_tag());
    let (efx, efy, ecx, ecy) = intrinsics_error(&refined.camera);
    let t = true_camera();
    println!(
        "  noise-free errors: X {:.1e} m {:.1e} rad, W {:.1e} m {:.1e} rad, fx {:.1e} fy {:.1e} \
         cx {ecx:.1e} cy {ecy:.1e} px, RMS {:.1e} px",
        xt * 1e-3,
        xr.to_radians(),
        wt * 1e-3,
        wr.to_radians(),
        efx * t.fx,
        efy * t.fy,
        refined.rms_px
    );
    assert!(
        xt * 1e-3 < 1e-6 && xr.to_radians() < 1e-6,
        "X {xt} mm {xr} deg"
    );
    assert!(
        wt * 1e-3 < 1e-6 && wr.to_radians() < 1e-6,
        "W {wt} mm {wr} deg"
    );
    assert!(
        (efx * t.fx).abs() < 1e-6 && (efy * t.fy).abs() < 1e-6,
        "focal {} {} px",
        efx * t.fx,
        efy * t.fy
    );
    assert!(ecx.abs() < 1e-6 && ecy.abs() < 1e-6, "{ecx} {ecy}");
    assert!(refined.rms_px < 1e-6, "{}", refined.rms_px);
}

#[test]
fn one_focal_scale_serves_square_pixels() {
    let scene = scene(1);
    let stations = corner_stations(&scene, NOISE_PX, 42);
    let start = park_martin_from_nominal(&stations);
    let options = RefineOptions {
        same_focal: true,
        ..RefineOptions::default()
    };
    let refined = refine_from(&start, &stations, options);
    report("refined (one focal scale)", &refined);
    let (xt, xr) = pose_error(&refined.flange_from_camera, &true_flange_from_camera());
    let (efx, efy, ecx, ecy) = intrinsics_error(&refined.camera);
    assert!(xt < 1.0 && xr < 0.5, "{xt} mm {xr} deg");
    assert!((efx - efy).abs() < 1e-12, "the aspect moved: {efx} {efy}");
    assert!(efx.abs() < 0.003, "{efx}");
    assert!(ecx.abs() < 1.5 && ecy.abs() < 1.5, "{ecx} {ecy}");
    assert!((0.1..0.3).contains(&refined.rms_px), "{}", refined.rms_px);
}

#[test]
fn holding_the_nominal_intrinsics_leaves_the_mount_biased() {
    let scene = scene(1);
    let stations = corner_stations(&scene, NOISE_PX, 42);
    let start = park_martin_from_nominal(&stations);
    let options = RefineOptions {
        refine_intrinsics: false,
        ..RefineOptions::default()
    };
    let held = refine_from(&start, &stations, options);
    report("refined, intrinsics held at the nominal", &held);
    let free = refine_from(&start, &stations, RefineOptions::default());
    let (xt, _) = pose_error(&held.flange_from_camera, &true_flange_from_camera());
    assert_eq!(held.camera, nominal_camera());
    assert!(held.std.fx_px.is_none());
    // The poses absorb most of the lens's error in the pixels, not in the mount: the residual
    // is only somewhat above the full refinement's, while the mount stays millimetres off
    // (and its standard deviations, which know nothing of the wrong lens, claim a fraction of
    // a millimetre).
    assert!(
        held.rms_px > 1.2 * free.rms_px,
        "{} {}",
        held.rms_px,
        free.rms_px
    );
    assert!(xt > 1.0, "{xt}");
    let claimed = held.std.flange_from_camera_translation_mm.norm();
    assert!(xt > 4.0 * claimed, "{xt} mm against a claimed {claimed} mm");
}

#[test]
fn the_predicted_standard_deviations_match_the_scatter_over_noise_draws() {
    let scene = scene(1);
    let draws = 40;
    let mut errors: Vec<[f64; 4]> = Vec::new();
    let mut predicted = [0.0; 4];
    let mut within = 0;
    for seed in 0..draws {
        let stations = corner_stations(&scene, NOISE_PX, 1000 + seed);
        let start = park_martin_from_nominal(&stations);
        let refined = refine_from(&start, &stations, RefineOptions::default());
        let d = (refined.flange_from_camera.translation.vector
            - true_flange_from_camera().translation.vector)
            * 1e3;
        errors.push([d.x, d.y, d.z, refined.camera.fx - true_camera().fx]);
        let (xt, xr) = pose_error(&refined.flange_from_camera, &true_flange_from_camera());
        let (efx, efy, ecx, ecy) = intrinsics_error(&refined.camera);
        if xt < 1.0
            && xr < 0.5
            && efx.abs().max(efy.abs()) < 0.003
            && ecx.abs().max(ecy.abs()) < 1.5
        {
            within += 1;
        }
        let s = &refined.std;
        for (k, v) in [
            s.flange_from_camera_translation_mm.x,
            s.flange_from_camera_translation_mm.y,
            s.flange_from_camera_translation_mm.z,
            s.fx_px.unwrap(),
        ]
        .iter()
        .enumerate()
        {
            predicted[k] += v / draws as f64;
        }
    }
    println!("{within} of {draws} draws meet 1 mm, 0.5 deg, 0.3 % and 1.5 px");
    for (k, name) in ["X t_x (mm)", "X t_y (mm)", "X t_z (mm)", "fx (px)"]
        .iter()
        .enumerate()
    {
        let mean = errors.iter().map(|e| e[k]).sum::<f64>() / draws as f64;
        let scatter =
            (errors.iter().map(|e| (e[k] - mean).powi(2)).sum::<f64>() / (draws - 1) as f64).sqrt();
        let ratio = scatter / predicted[k];
        println!(
            "{name}: mean error {mean:+.3}, scatter {scatter:.3}, predicted std {:.3}, \
             ratio {ratio:.2}",
            predicted[k]
        );
        // 40 draws: the sample's std is within about 25 % of the true one (2 sigma).
        assert!((0.7..1.4).contains(&ratio), "{name}: ratio {ratio}");
        // No bias left beyond the mean's own scatter.
        assert!(
            mean.abs() < 4.0 * scatter / (draws as f64).sqrt(),
            "{name}: mean {mean}"
        );
    }
}

fn noisy_setup() -> (Vec<CornerStation>, HandEyeSolution) {
    let scene = scene(1);
    let stations = corner_stations(&scene, NOISE_PX, 42);
    let start = park_martin_from_nominal(&stations);
    (stations, start)
}

fn refuse(stations: &[CornerStation], x: &Pose, w: &Pose, camera: &PinholeCamera) -> VisionError {
    let err = refine_eye_in_hand(camera, &tag(), stations, x, w, RefineOptions::default())
        .expect_err("must be refused");
    println!("refused: {err}");
    err
}

#[test]
fn fewer_than_three_stations_are_refused() {
    let (stations, start) = noisy_setup();
    let err = refuse(
        &stations[..2],
        &start.flange_from_camera,
        &start.base_from_tag,
        &nominal_camera(),
    );
    assert!(
        matches!(&err, VisionError::Degenerate(m) if m.contains("got 2")),
        "{err}"
    );
}

#[test]
fn non_finite_input_is_refused_by_name() {
    let (stations, start) = noisy_setup();
    let (x, w, cam) = (
        start.flange_from_camera,
        start.base_from_tag,
        nominal_camera(),
    );

    let mut bad = stations.clone();
    bad[4].corners_px[2].y = f64::NAN;
    let err = refuse(&bad, &x, &w, &cam);
    assert!(
        matches!(&err, VisionError::Degenerate(m) if m.contains("station 4") && m.contains("corner 2")),
        "{err}"
    );

    let mut bad = stations.clone();
    bad[6].base_from_flange.translation.vector.x = f64::INFINITY;
    let err = refuse(&bad, &x, &w, &cam);
    assert!(
        matches!(&err, VisionError::Degenerate(m) if m.contains("station 6")),
        "{err}"
    );

    let mut bad_x = x;
    bad_x.translation.vector.z = f64::NAN;
    let err = refuse(&stations, &bad_x, &w, &cam);
    assert!(
        matches!(
            err,
            VisionError::Invalid {
                field: "flange_from_camera",
                ..
            }
        ),
        "{err}"
    );

    let mut bad_cam = cam;
    bad_cam.fy = f64::NAN;
    let err = refuse(&stations, &x, &w, &bad_cam);
    assert!(
        matches!(err, VisionError::Invalid { field: "fy", .. }),
        "{err}"
    );
}

#[test]
fn a_guess_that_puts_the_tag_behind_the_camera_is_refused() {
    let (stations, start) = noisy_setup();
    // The camera turned to look up, away from the table.
    let flipped = start.flange_from_camera
        * Pose::from_parts(
            Translation3::identity(),
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
    let err = refuse(&stations, &flipped, &start.base_from_tag, &nominal_camera());
    assert!(
        matches!(&err, VisionError::Degenerate(m) if m.contains("behind the camera")),
        "{err}"
    );
}

#[test]
fn identical_stations_are_refused_as_singular() {
    let (stations, start) = noisy_setup();
    let same = vec![stations[3]; 6];
    let err = refuse(
        &same,
        &start.flange_from_camera,
        &start.base_from_tag,
        &nominal_camera(),
    );
    assert!(
        matches!(&err, VisionError::Degenerate(m) if m.contains("reciprocal condition")),
        "{err}"
    );
}

#[test]
fn flange_motions_without_rotation_are_refused_as_singular() {
    // The flange only translated: the mount's offset and the tag's position trade off.
    let x = true_flange_from_camera();
    let w = true_base_from_tag();
    let camera = true_camera();
    let first = scene(1).base_from_flange[0];
    let stations: Vec<CornerStation> = [
        [0.0, 0.0, 0.0],
        [0.03, 0.0, 0.0],
        [0.0, 0.03, 0.0],
        [0.0, 0.0, 0.04],
        [-0.02, 0.02, -0.03],
    ]
    .iter()
    .map(|d| {
        let f = Translation3::new(d[0], d[1], d[2]) * first;
        let camera_from_tag = (f * x).inverse() * w;
        CornerStation {
            base_from_flange: f,
            corners_px: tag().corners_m().map(|o| {
                camera
                    .project(&(camera_from_tag * nalgebra::Point3::new(o.x, o.y, 0.0)))
                    .unwrap()
            }),
        }
    })
    .collect();
    let err = refine_eye_in_hand(&camera, &tag(), &stations, &x, &w, RefineOptions::default())
        .expect_err("must be refused");
    println!("refused: {err}");
    assert!(
        matches!(&err, VisionError::Degenerate(m) if m.contains("reciprocal condition")),
        "{err}"
    );
}

#[test]
fn the_nominal_bracket_is_a_good_enough_start_too() {
    // No Park-Martin at all: the drawing's mount and the tag where the first station's PnP
    // puts it.
    let (stations, _) = noisy_setup();
    let x0 = nominal_flange_from_camera();
    let c0 = estimate_tag_pose(&nominal_camera(), &tag(), &stations[0].corners_px)
        .unwrap()
        .camera_from_tag;
    let w0 = stations[0].base_from_flange * x0 * c0;
    let refined = refine_eye_in_hand(
        &nominal_camera(),
        &tag(),
        &stations,
        &x0,
        &w0,
        RefineOptions::default(),
    )
    .unwrap();
    report("from the nominal bracket", &refined);
    let (xt, xr) = pose_error(&refined.flange_from_camera, &true_flange_from_camera());
    assert!(xt < 1.0 && xr < 0.5, "{xt} mm {xr} deg");
    assert!((0.1..0.3).contains(&refined.rms_px), "{}", refined.rms_px);
}
