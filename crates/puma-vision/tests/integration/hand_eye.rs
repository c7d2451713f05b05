//! The hand-eye solver against truths it does not share: synthetic stations built from a known
//! camera mount and tag, exact and with a camera's noise; the eye-to-hand case; the sets it
//! must refuse; and its rotation against Tsai and Lenz's method (1989) written out here, and
//! `A X = X B` checked pair by pair.

use nalgebra::{Matrix3, Rotation3, Translation3, Unit, Vector3};
use puma_model::rotation::{angle_between, rotation_angle, rotation_vector};
use puma_model::{tool_down_at, Pose};
use puma_vision::{solve_eye_in_hand, solve_eye_to_hand, HandEyeStation, VisionError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller: rand's own normal distribution lives in rand_distr, not a dependency here.
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn random_axis(rng: &mut ChaCha8Rng) -> Unit<Vector3<f64>> {
    loop {
        let v = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng));
        if v.norm() > 1e-3 {
            return Unit::new_normalize(v);
        }
    }
}

fn random_rotation(rng: &mut ChaCha8Rng, min_deg: f64, max_deg: f64) -> Rotation3<f64> {
    let axis = random_axis(rng);
    let angle = rng.gen_range(min_deg..max_deg).to_radians();
    Rotation3::from_axis_angle(&axis, angle)
}

fn random_translation(rng: &mut ChaCha8Rng, half_range_m: f64) -> Translation3<f64> {
    Translation3::new(
        rng.gen_range(-half_range_m..half_range_m),
        rng.gen_range(-half_range_m..half_range_m),
        rng.gen_range(-half_range_m..half_range_m),
    )
}

/// A camera on the flange: a few cm off the flange, turned by tens of degrees.
fn true_flange_from_camera(rng: &mut ChaCha8Rng) -> Pose {
    Pose::from_parts(
        random_translation(rng, 0.06),
        random_rotation(rng, 20.0, 50.0),
    )
}

/// The flange's poses: the nominal looking-down pose orbited about `pivot` (the tag, so that it
/// stays in view) by 10 to 30 deg about random axes, and shifted by a few cm.
fn flange_stations(rng: &mut ChaCha8Rng, pivot: &Pose, count: usize) -> Vec<Pose> {
    let nominal = tool_down_at([0.5, 0.1, 0.45]);
    (0..count)
        .map(|_| {
            let orbit =
                Pose::from_parts(Translation3::identity(), random_rotation(rng, 10.0, 30.0));
            random_translation(rng, 0.04) * pivot * orbit * pivot.inverse() * nominal
        })
        .collect()
}

struct EyeInHandScene {
    flange_from_camera: Pose,
    base_from_tag: Pose,
    stations: Vec<HandEyeStation>,
}

fn eye_in_hand_scene(seed: u64, count: usize) -> EyeInHandScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = true_flange_from_camera(&mut rng);
    // The tag 0.4 m in front of the camera at the nominal pose, facing it.
    let camera_from_tag_nominal = Pose::from_parts(
        Translation3::new(0.01, -0.02, 0.40),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.4),
    );
    let w = tool_down_at([0.5, 0.1, 0.45]) * x * camera_from_tag_nominal;
    let stations = flange_stations(&mut rng, &w, count)
        .into_iter()
        .map(|f| HandEyeStation {
            base_from_flange: f,
            camera_from_tag: (f * x).inverse() * w,
        })
        .collect();
    EyeInHandScene {
        flange_from_camera: x,
        base_from_tag: w,
        stations,
    }
}

/// The camera's noise on a tag pose: `sigma_mm` per axis on the tag's position, `sigma_deg`
/// per axis of a rotation about the tag's centre (a pose estimator's error turns the tag about
/// itself, not about the camera).
fn noisy(rng: &mut ChaCha8Rng, pose: &Pose, sigma_mm: f64, sigma_deg: f64) -> Pose {
    let dt = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * sigma_mm * 1e-3;
    let dr = Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng)) * sigma_deg.to_radians();
    pose * Pose::from_parts(Translation3::from(dt), Rotation3::new(dr))
}

fn translation_error_m(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Tsai and Lenz's rotation (R. Y. Tsai, R. K. Lenz, "A new technique for fully autonomous and
/// efficient 3D robotics hand/eye calibration", IEEE Trans. Robotics and Automation 5(3), 1989):
/// with the modified Rodrigues vectors `P = 2 sin(theta / 2) k` of each pair's motions,
/// `skew(P_A + P_B) w = P_B - P_A` for `w = tan(phi / 2) n` (the unknown rotation's axis `n` and
/// angle `phi`), by least squares over all pairs; the rotation is `w`'s Cayley transform.
fn tsai_lenz_rotation(stations: &[HandEyeStation]) -> Rotation3<f64> {
    let rodrigues = |r: &Rotation3<f64>| {
        let v = rotation_vector(r);
        let theta = v.norm();
        if theta > 0.0 {
            v * (2.0 * (theta / 2.0).sin() / theta)
        } else {
            v
        }
    };
    let mut normal = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for i in 0..stations.len() {
        for j in i + 1..stations.len() {
            let a = stations[i].base_from_flange.inverse() * stations[j].base_from_flange;
            let b = stations[i].camera_from_tag * stations[j].camera_from_tag.inverse();
            let (pa, pb) = (rodrigues(&a.rotation), rodrigues(&b.rotation));
            let s = skew(&(pa + pb));
            normal += s.transpose() * s;
            rhs += s.transpose() * (pb - pa);
        }
    }
    let w = normal.lu().solve(&rhs).expect("Tsai-Lenz normal equations");
    let k = skew(&w);
    let r = (Matrix3::identity() - k).try_inverse().unwrap() * (Matrix3::identity() + k);
    Rotation3::from_matrix_unchecked(r)
}

/// Park and Martin's translation as the paper writes it, `(R_A - I) t_X = R_X t_B - t_A` over
/// all pairs with the camera's own `t_B`: what the solver improves on.
fn park_martin_pair_translation(stations: &[HandEyeStation], r_x: &Rotation3<f64>) -> Vector3<f64> {
    let mut normal = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for i in 0..stations.len() {
        for j in i + 1..stations.len() {
            let a = stations[i].base_from_flange.inverse() * stations[j].base_from_flange;
            let b = stations[i].camera_from_tag * stations[j].camera_from_tag.inverse();
            let c = a.rotation.matrix() - Matrix3::identity();
            normal += c.transpose() * c;
            rhs += c.transpose() * (r_x * b.translation.vector - a.translation.vector);
        }
    }
    normal
        .lu()
        .solve(&rhs)
        .expect("Park-Martin normal equations")
}

#[test]
fn exact_stations_give_the_camera_mount_and_the_tag_exactly() {
    for seed in 0..5 {
        let scene = eye_in_hand_scene(seed, 8);
        let solution = solve_eye_in_hand(&scene.stations).unwrap();
        let x = &solution.flange_from_camera;
        let dx = translation_error_m(x, &scene.flange_from_camera);
        let rx = angle_between(&x.rotation, &scene.flange_from_camera.rotation);
        let dw = translation_error_m(&solution.base_from_tag, &scene.base_from_tag);
        let rw = angle_between(
            &solution.base_from_tag.rotation,
            &scene.base_from_tag.rotation,
        );
        let r = &solution.residuals;
        println!(
            "seed {seed}: X {dx:.1e} m {rx:.1e} rad, tag {dw:.1e} m {rw:.1e} rad, spread {:.1e} \
             mm {:.1e} deg, pairs {:.1e} mm {:.1e} deg, axis spread {:.1} deg",
            r.rms_station_translation_mm,
            r.rms_station_rotation_deg,
            r.max_pair_translation_mm,
            r.max_pair_rotation_deg,
            r.axis_spread_deg
        );
        assert!(
            dx < 1e-9 && rx < 1e-9,
            "seed {seed}: X off by {dx} m, {rx} rad"
        );
        assert!(
            dw < 1e-9 && rw < 1e-9,
            "seed {seed}: tag off by {dw} m, {rw} rad"
        );
        assert_eq!(r.pairs_used, 28);
        assert_eq!(r.pairs_skipped, 0);
        assert_eq!(r.stations.len(), 8);
        assert!(r.max_station_translation_mm < 1e-6 && r.max_station_rotation_deg < 1e-7);
        assert!(r.max_pair_translation_mm < 1e-6 && r.max_pair_rotation_deg < 1e-7);
        // Orbits about random axes: the motions' axes are well spread.
        assert!(r.axis_spread_deg > 20.0, "{}", r.axis_spread_deg);
    }
}

#[test]
fn the_solution_satisfies_ax_xb_for_every_pair_and_agrees_with_tsai_lenz() {
    for seed in 10..15 {
        let scene = eye_in_hand_scene(seed, 8);
        let solution = solve_eye_in_hand(&scene.stations).unwrap();
        let x = solution.flange_from_camera;
        let s = &scene.stations;
        let mut worst_m = 0.0f64;
        let mut worst_rad = 0.0f64;
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                let a = s[i].base_from_flange.inverse() * s[j].base_from_flange;
                let b = s[i].camera_from_tag * s[j].camera_from_tag.inverse();
                let (ax, xb) = (a * x, x * b);
                worst_m = worst_m.max(translation_error_m(&ax, &xb));
                worst_rad = worst_rad.max(angle_between(&ax.rotation, &xb.rotation));
            }
        }
        let tsai = tsai_lenz_rotation(s);
        let apart = angle_between(&tsai, &x.rotation);
        println!(
            "seed {seed}: AX - XB {worst_m:.1e} m {worst_rad:.1e} rad, Tsai-Lenz {apart:.1e} rad"
        );
        assert!(worst_m < 1e-9 && worst_rad < 1e-9);
        assert!(apart < 1e-9, "seed {seed}: Tsai-Lenz {apart} rad away");
    }
}

#[test]
fn a_cameras_noise_gives_the_mount_within_a_millimetre_and_residuals_of_its_size() {
    // The noise's size per station (RMS of the error's length over the three axes), on the
    // tag's position and its orientation about its own centre.
    let (noise_mm, noise_deg) = (0.3, 0.1);
    let (sigma_mm, sigma_deg) = (noise_mm / 3f64.sqrt(), noise_deg / 3f64.sqrt());
    let trials = 20;
    // Per trial: the mount's translation (mm) and rotation (deg) errors, the tag's, the pair
    // translation's (mm), Tsai-Lenz's distance (deg), the stations' spread (mm, deg).
    let mut rows = Vec::new();
    for seed in 0..trials {
        let mut scene = eye_in_hand_scene(100 + seed, 10);
        let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
        for s in &mut scene.stations {
            s.camera_from_tag = noisy(&mut rng, &s.camera_from_tag, sigma_mm, sigma_deg);
        }
        let solution = solve_eye_in_hand(&scene.stations).unwrap();
        let truth = &scene.flange_from_camera;
        let x = &solution.flange_from_camera;
        let dx_mm = translation_error_m(x, truth) * 1e3;
        let rx_deg = angle_between(&x.rotation, &truth.rotation).to_degrees();
        let dw_mm = translation_error_m(&solution.base_from_tag, &scene.base_from_tag) * 1e3;
        let rw_deg = angle_between(
            &solution.base_from_tag.rotation,
            &scene.base_from_tag.rotation,
        )
        .to_degrees();
        let pairs_mm = (park_martin_pair_translation(&scene.stations, &x.rotation)
            - truth.translation.vector)
            .norm()
            * 1e3;
        let tsai_deg =
            angle_between(&tsai_lenz_rotation(&scene.stations), &x.rotation).to_degrees();
        let r = &solution.residuals;
        println!(
            "seed {seed}: X {dx_mm:.3} mm {rx_deg:.3} deg (pair translation {pairs_mm:.3} mm), \
             tag {dw_mm:.3} mm {rw_deg:.3} deg, Tsai-Lenz {tsai_deg:.4} deg; spread rms {:.3} mm \
             {:.3} deg (max {:.3} mm {:.3} deg), pairs rms {:.3} mm {:.3} deg",
            r.rms_station_translation_mm,
            r.rms_station_rotation_deg,
            r.max_station_translation_mm,
            r.max_station_rotation_deg,
            r.rms_pair_translation_mm,
            r.rms_pair_rotation_deg
        );
        assert_eq!(r.pairs_used + r.pairs_skipped, 45);
        assert!(r.pairs_used >= 40, "{}", r.pairs_used);
        rows.push([
            dx_mm,
            rx_deg,
            dw_mm,
            rw_deg,
            pairs_mm,
            tsai_deg,
            r.rms_station_translation_mm,
            r.rms_station_rotation_deg,
        ]);
    }
    let column = |k: usize| rows.iter().map(move |row| row[k]);
    let rms = |k: usize| (column(k).map(|v| v * v).sum::<f64>() / rows.len() as f64).sqrt();
    let max = |k: usize| column(k).fold(0.0, f64::max);
    let min = |k: usize| column(k).fold(f64::INFINITY, f64::min);
    println!(
        "over {trials} trials, rms (max): X {:.3} ({:.3}) mm {:.3} ({:.3}) deg, tag {:.3} ({:.3}) \
         mm {:.3} ({:.3}) deg, pair translation {:.3} ({:.3}) mm, Tsai-Lenz ({:.4}) deg, spread \
         {:.3}..{:.3} mm {:.3}..{:.3} deg",
        rms(0),
        max(0),
        rms(1),
        max(1),
        rms(2),
        max(2),
        rms(3),
        max(3),
        rms(4),
        max(4),
        max(5),
        min(6),
        max(6),
        min(7),
        max(7)
    );
    // The mount and the tag: within 1 mm and 0.5 deg over the trials (RMS); no trial beyond
    // 1.5 mm. No estimator keeps every trial within 1 mm here: the tag stays near one spot
    // 0.4 m in front of the camera, so the translation inherits the rotation's error (about
    // 0.1 deg, the information 10 stations turned by 10-30 deg give) times 0.4 m.
    assert!(rms(0) < 1.0 && max(0) < 1.5 && max(1) < 0.5, "mount");
    assert!(rms(2) < 1.0 && max(2) < 1.5 && max(3) < 0.5, "tag");
    // The translation from the stations beats the paper's pair equation with the camera's own
    // t_B (which carries the camera's rotation noise times the tag's distance).
    assert!(
        rms(0) < 0.75 * rms(4),
        "stations {} vs pairs {}",
        rms(0),
        rms(4)
    );
    // Two methods on the same noisy data: apart by a fraction of the noise.
    assert!(max(5) < 0.05, "Tsai-Lenz");
    // The reported spread is the noise's size: neither hidden nor inflated.
    assert!(
        min(6) > 0.5 * noise_mm && max(6) < 2.0 * noise_mm,
        "spread (mm)"
    );
    assert!(
        min(7) > 0.5 * noise_deg && max(7) < 2.0 * noise_deg,
        "spread (deg)"
    );
}

#[test]
fn the_stations_order_does_not_matter() {
    let scene = eye_in_hand_scene(7, 9);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut stations = scene.stations.clone();
    for s in &mut stations {
        s.camera_from_tag = noisy(&mut rng, &s.camera_from_tag, 0.3, 0.1);
    }
    let forward = solve_eye_in_hand(&stations).unwrap();
    stations.reverse();
    stations.swap(0, 4);
    let shuffled = solve_eye_in_hand(&stations).unwrap();
    let (a, b) = (forward.flange_from_camera, shuffled.flange_from_camera);
    assert!(translation_error_m(&a, &b) < 1e-12);
    assert!(angle_between(&a.rotation, &b.rotation) < 1e-12);
}

#[test]
fn eye_to_hand_gives_the_fixed_camera_and_the_tag_on_the_flange() {
    for seed in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(200 + seed);
        // The tag on the flange a few cm off, turned; the camera 1 m away looking at the arm.
        let z = true_flange_from_camera(&mut rng);
        let nominal_tag = tool_down_at([0.5, 0.1, 0.45]) * z;
        let y = Pose::from_parts(
            Translation3::new(1.4, 0.3, 0.6),
            Rotation3::face_towards(
                &(nominal_tag.translation.vector - Vector3::new(1.4, 0.3, 0.6)),
                &Vector3::z(),
            ) * random_rotation(&mut rng, 1.0, 10.0),
        );
        let stations: Vec<HandEyeStation> = flange_stations(&mut rng, &nominal_tag, 8)
            .into_iter()
            .map(|f| HandEyeStation {
                base_from_flange: f,
                camera_from_tag: y.inverse() * f * z,
            })
            .collect();
        let solution = solve_eye_to_hand(&stations).unwrap();
        let dy = translation_error_m(&solution.base_from_camera, &y);
        let ry = angle_between(&solution.base_from_camera.rotation, &y.rotation);
        let dz = translation_error_m(&solution.flange_from_tag, &z);
        let rz = angle_between(&solution.flange_from_tag.rotation, &z.rotation);
        println!("seed {seed}: camera {dy:.1e} m {ry:.1e} rad, tag {dz:.1e} m {rz:.1e} rad");
        assert!(
            dy < 1e-9 && ry < 1e-9,
            "seed {seed}: camera off by {dy} m, {ry} rad"
        );
        assert!(
            dz < 1e-9 && rz < 1e-9,
            "seed {seed}: tag off by {dz} m, {rz} rad"
        );
        let r = &solution.residuals;
        assert_eq!(r.pairs_used, 28);
        assert!(r.max_station_translation_mm < 1e-6 && r.max_pair_translation_mm < 1e-6);
        // The eye-in-hand solver on the same data finds no consistent mount: the two are
        // different problems, and the residuals say so.
        if let Ok(wrong) = solve_eye_in_hand(&stations) {
            assert!(wrong.residuals.rms_station_translation_mm > 1.0);
        }

        // With the camera's noise (as in the eye-in-hand test), 10 stations.
        let (sigma_mm, sigma_deg) = (0.3 / 3f64.sqrt(), 0.1 / 3f64.sqrt());
        let noisy_stations: Vec<HandEyeStation> = flange_stations(&mut rng, &nominal_tag, 10)
            .into_iter()
            .map(|f| HandEyeStation {
                base_from_flange: f,
                camera_from_tag: noisy(&mut rng, &(y.inverse() * f * z), sigma_mm, sigma_deg),
            })
            .collect();
        let solution = solve_eye_to_hand(&noisy_stations).unwrap();
        let dy_mm = translation_error_m(&solution.base_from_camera, &y) * 1e3;
        let ry_deg = angle_between(&solution.base_from_camera.rotation, &y.rotation).to_degrees();
        let dz_mm = translation_error_m(&solution.flange_from_tag, &z) * 1e3;
        let rz_deg = angle_between(&solution.flange_from_tag.rotation, &z.rotation).to_degrees();
        let r = &solution.residuals;
        println!(
            "  noisy: camera {dy_mm:.3} mm {ry_deg:.3} deg, tag {dz_mm:.3} mm {rz_deg:.3} deg, \
             spread rms {:.3} mm {:.3} deg",
            r.rms_station_translation_mm, r.rms_station_rotation_deg
        );
        // The tag on the flange as well as the eye-in-hand mount; the camera, 1.1 m from the
        // tag, inherits its orientation's error (about 0.1 deg) times that distance.
        assert!(
            dz_mm < 1.0 && rz_deg < 0.5,
            "seed {seed}: tag {dz_mm} mm {rz_deg} deg"
        );
        assert!(
            dy_mm < 3.0 && ry_deg < 0.5,
            "seed {seed}: camera {dy_mm} mm {ry_deg} deg"
        );
    }
}

fn degenerate_message(result: Result<impl std::fmt::Debug, VisionError>) -> String {
    match result {
        Err(VisionError::Degenerate(message)) => message,
        other => panic!("expected a Degenerate error, got {other:?}"),
    }
}

#[test]
fn two_stations_are_refused() {
    let scene = eye_in_hand_scene(3, 2);
    let message = degenerate_message(solve_eye_in_hand(&scene.stations));
    assert!(
        message.contains("at least 3") && message.contains("got 2"),
        "{message}"
    );
    let message = degenerate_message(solve_eye_to_hand(&scene.stations[..1]));
    assert!(message.contains("got 1"), "{message}");
    let message = degenerate_message(solve_eye_in_hand(&[]));
    assert!(message.contains("got 0"), "{message}");
}

#[test]
fn rotations_about_one_axis_are_refused() {
    let scene = eye_in_hand_scene(4, 3);
    let x = scene.flange_from_camera;
    let w = scene.base_from_tag;
    let axis = Unit::new_normalize(Vector3::new(0.2, -0.3, 0.9));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for noise_deg in [0.0, 0.1] {
        // Turns of 0 to 60 deg about one axis (in the flange frame), the flange shifted too.
        let stations: Vec<HandEyeStation> = (0..8)
            .map(|k| {
                let f = random_translation(&mut rng, 0.05)
                    * tool_down_at([0.5, 0.1, 0.45])
                    * Rotation3::from_axis_angle(&axis, (k as f64 * 8.0).to_radians());
                let c = (f * x).inverse() * w;
                HandEyeStation {
                    base_from_flange: f,
                    camera_from_tag: noisy(&mut rng, &c, 0.3, noise_deg),
                }
            })
            .collect();
        let message = degenerate_message(solve_eye_in_hand(&stations));
        println!("noise {noise_deg} deg: {message}");
        assert!(message.contains("parallel axes"), "{message}");
        assert!(message.contains("28 usable motions"), "{message}");
    }
}

#[test]
fn tiny_rotations_are_refused() {
    let scene = eye_in_hand_scene(5, 3);
    let (x, w) = (scene.flange_from_camera, scene.base_from_tag);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // Within 0.9 deg of the nominal orientation: no two stations 2 deg apart.
    let stations: Vec<HandEyeStation> = (0..6)
        .map(|_| {
            let f = random_translation(&mut rng, 0.05)
                * tool_down_at([0.5, 0.1, 0.45])
                * random_rotation(&mut rng, 0.3, 0.9);
            HandEyeStation {
                base_from_flange: f,
                camera_from_tag: (f * x).inverse() * w,
            }
        })
        .collect();
    let message = degenerate_message(solve_eye_in_hand(&stations));
    println!("{message}");
    assert!(
        message.contains("none of the 15 pairs of the 6 stations"),
        "{message}"
    );
    let message = degenerate_message(solve_eye_to_hand(&stations));
    assert!(message.contains("none of the 15 pairs"), "{message}");
}

#[test]
fn a_non_finite_or_non_rotation_input_is_refused_naming_the_station() {
    let scene = eye_in_hand_scene(6, 8);
    let mut stations = scene.stations.clone();
    stations[4].camera_from_tag.translation.vector.x = f64::NAN;
    let message = degenerate_message(solve_eye_in_hand(&stations));
    assert!(
        message.contains("station 4") && message.contains("camera_from_tag"),
        "{message}"
    );
    let message = degenerate_message(solve_eye_to_hand(&stations));
    assert!(message.contains("station 4"), "{message}");

    let mut stations = scene.stations.clone();
    let mut m = *stations[2].base_from_flange.rotation.matrix();
    m[(1, 2)] = f64::INFINITY;
    stations[2].base_from_flange.rotation = Rotation3::from_matrix_unchecked(m);
    let message = degenerate_message(solve_eye_in_hand(&stations));
    assert!(
        message.contains("station 2") && message.contains("base_from_flange"),
        "{message}"
    );

    // A matrix that is not a rotation (scaled by 1 %) would corrupt the log maps silently.
    let mut stations = scene.stations.clone();
    let m = stations[6].camera_from_tag.rotation.matrix() * 1.01;
    stations[6].camera_from_tag.rotation = Rotation3::from_matrix_unchecked(m);
    let message = degenerate_message(solve_eye_in_hand(&stations));
    assert!(
        message.contains("station 6") && message.contains("not a rotation"),
        "{message}"
    );
    // The untouched stations are solved.
    assert!(solve_eye_in_hand(&scene.stations).is_ok());
    // The motions' angle is that of the flange: sanity of the scene itself.
    let a = scene.stations[0].base_from_flange.inverse() * scene.stations[1].base_from_flange;
    assert!(rotation_angle(&a.rotation).to_degrees() > 2.0);
}
