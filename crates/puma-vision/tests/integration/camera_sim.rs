//! The simulated camera against what a camera's frames must show: its hidden truth drawn from
//! the seed within the stated tolerances, its noise of the stated size, its motion blur as long
//! as the image moves during the exposure and centred on the frame's stamp, occlusions hiding
//! the tag, its timing, and its settings checked.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Point3, Rotation3, Translation3, Vector2, Vector3};
use puma_model::rotation::rotation_angle;
use puma_model::Pose;
use puma_vision::{
    CameraMount, CameraSpec, Interval, Perturbation, PlacedTag, SensorNoise, SimulatedCamera,
    VisualScene,
};

/// The flange pose that puts the camera `height_m` straight above `point` (base frame),
/// looking down, through `mount`.
fn flange_over(mount: &CameraMount, point: Vector3<f64>, height_m: f64) -> Pose {
    let CameraMount::EyeInHand { flange_from_camera } = mount else {
        panic!("an eye-in-hand mount");
    };
    let base_from_camera = Pose::from_parts(
        Translation3::from(point + Vector3::new(0.0, 0.0, height_m)),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    base_from_camera * flange_from_camera.inverse()
}

fn quiet(spec: &mut CameraSpec) {
    spec.noise = SensorNoise {
        read_levels: 0.0,
        shot_gain: 0.0,
        gain_jitter: 0.0,
    };
    spec.shading.vignetting = 0.0;
}

#[test]
fn the_hidden_truth_is_seeded_and_within_the_stated_tolerances() {
    let nominal = CameraSpec::hand(7);
    let a = SimulatedCamera::new(nominal.clone()).unwrap();
    let b = SimulatedCamera::new(nominal.clone()).unwrap();
    assert_eq!(
        a.true_camera(),
        b.true_camera(),
        "the same seed, the same camera"
    );
    assert_eq!(a.true_mount(), b.true_mount());
    let mut shift_max: f64 = 0.0;
    let mut angle_max: f64 = 0.0;
    let mut focal_max: f64 = 0.0;
    let mut differ = 0;
    for seed in 0..40 {
        let cam = SimulatedCamera::new(CameraSpec::hand(seed)).unwrap();
        let delta = nominal.mount.pose().inverse() * cam.true_mount().pose();
        let shift = delta.translation.vector.norm();
        let angle = rotation_angle(&delta.rotation).to_degrees();
        let focal = (cam.true_camera().fx / nominal.camera.fx - 1.0).abs();
        shift_max = shift_max.max(shift);
        angle_max = angle_max.max(angle);
        focal_max = focal_max.max(focal);
        if shift > 1e-4 && angle > 0.05 {
            differ += 1;
        }
        // fx and fy scale together: the pixels stay square.
        assert!((cam.true_camera().fx / cam.true_camera().fy - 1.0).abs() < 1e-12);
    }
    assert_eq!(differ, 40, "every seed hides a different truth");
    // "a few mm, ~1 deg, ~1 % focal length": 3 standard deviations at most.
    assert!(shift_max > 0.002 && shift_max < 0.012, "{shift_max} m");
    assert!(angle_max > 0.8 && angle_max < 3.5, "{angle_max} deg");
    assert!(focal_max > 0.005 && focal_max < 0.035, "{focal_max}");
    let mut exact = CameraSpec::hand(7);
    exact.perturbation = Perturbation::none();
    let cam = SimulatedCamera::new(exact.clone()).unwrap();
    assert_eq!(cam.true_camera(), &exact.camera);
    assert_eq!(cam.true_mount(), &exact.mount);
}

#[test]
fn the_noise_has_the_stated_size() {
    let mut spec = CameraSpec::hand(3);
    spec.shading.vignetting = 0.0;
    spec.noise.gain_jitter = 0.0;
    let mut cam = SimulatedCamera::new(spec.clone()).unwrap();
    // Looking at the bare table: the tag far out of view.
    let scene = VisualScene::default_table();
    let flange = flange_over(&spec.mount, Vector3::new(0.0, -0.4, 0.372), 0.4);
    let frame = cam.capture(0, &scene, |_| Some(flange)).unwrap();
    let pixels: Vec<f64> = frame.image.pixels.iter().map(|&p| p as f64).collect();
    let n = pixels.len() as f64;
    let mean = pixels.iter().sum::<f64>() / n;
    let std = (pixels.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n).sqrt();
    let level = spec.shading.background;
    let expected = (spec.noise.read_levels.powi(2) + spec.noise.shot_gain * level).sqrt();
    assert!((mean - level).abs() < 0.05, "mean {mean} vs {level}");
    // Rounding to integers adds 1/12 of a level squared.
    let expected = (expected * expected + 1.0 / 12.0).sqrt();
    assert!(
        (std / expected - 1.0).abs() < 0.03,
        "std {std} vs {expected}"
    );
    // Vignetting darkens the corners by cos^4 of their angle off the axis.
    let mut spec = CameraSpec::hand(3);
    quiet(&mut spec);
    spec.shading.vignetting = 1.0;
    let mut cam = SimulatedCamera::new(spec).unwrap();
    let frame = cam.capture(0, &scene, |_| Some(flange)).unwrap();
    let centre = frame.image.at(320, 240) as f64;
    let corner = frame.image.at(0, 0) as f64;
    let n = cam.true_camera().normalised(&Vector2::new(0.0, 0.0));
    let cos4 = (1.0 / (1.0 + n.norm_squared())).powi(2);
    assert!((centre - level).abs() <= 1.0);
    assert!(
        (corner - level * cos4).abs() <= 1.0,
        "{corner} vs {}",
        level * cos4
    );
}

/// The columns where a row crosses from the quiet zone's white into the black border going
/// right, as the fraction of the way from white to black: the 50 % crossing and how many
/// pixels lie between 10 % and 90 %.
fn edge(row: &[u8], white: f64, black: f64, from: usize) -> (f64, usize) {
    let frac = |p: u8| (white - p as f64) / (white - black);
    let mut between = 0;
    let mut crossing = f64::NAN;
    for i in from..row.len() - 1 {
        let (a, b) = (frac(row[i]), frac(row[i + 1]));
        if (0.1..0.9).contains(&a) {
            between += 1;
        }
        if crossing.is_nan() && a < 0.5 && b >= 0.5 {
            crossing = i as f64 + (0.5 - a) / (b - a);
        }
        if a > 0.95 && !crossing.is_nan() {
            break;
        }
    }
    (crossing, between)
}

#[test]
fn motion_blur_is_as_long_as_the_motion_and_centred_on_the_stamp() {
    let mut spec = CameraSpec::hand(5);
    quiet(&mut spec);
    spec.perturbation = Perturbation::none();
    spec.exposure_s = 0.016;
    let mut cam = SimulatedCamera::new(spec.clone()).unwrap();
    let scene = VisualScene::default_table();
    let tag_at = scene.tags[0].base_from_tag.translation.vector;
    let height = 0.4;
    // The flange moves along the base's x at 0.25 m/s: the image moves along its columns.
    let speed = 0.25;
    let frame_index = 3;
    let stamp = cam.stamp_s(frame_index);
    let over = flange_over(&spec.mount, tag_at, height);
    let moving = |t: f64| {
        Some(
            Pose::from_parts(
                Translation3::new(speed * (t - stamp), 0.0, 0.0),
                Rotation3::identity(),
            ) * over,
        )
    };
    let blurred = cam.capture(frame_index, &scene, moving).unwrap();
    let still = cam.capture(frame_index, &scene, |_| Some(over)).unwrap();
    // The camera above the tag's centre sees its centre on the optical axis; the row through
    // the principal point crosses the left quiet zone into the black border.
    let row = cam.true_camera().cy.round() as usize;
    let w = cam.true_camera().width;
    let row_of = |f: &puma_vision::Frame| f.image.pixels[row * w..(row + 1) * w].to_vec();
    let (white, black) = (spec.shading.white, spec.shading.black);
    // The middle of the left quiet zone (its outer edge near column 250, the black border's
    // near 264 at 0.4 m): only the white-to-black edge lies to the right of it.
    let start = 257;
    let (still_at, still_between) = edge(&row_of(&still), white, black, start);
    let (blur_at, blur_between) = edge(&row_of(&blurred), white, black, start);
    let length_px = speed * spec.exposure_s * cam.true_camera().fx / height;
    assert!(still_between <= 2, "a sharp edge: {still_between} px");
    // A box blur of L px spreads 10 %-90 % over 0.8 L.
    let expected = 0.8 * length_px;
    assert!(
        (blur_between as f64 - expected).abs() <= 1.5,
        "{blur_between} px between 10 and 90 %, expected {expected:.1} (blur {length_px:.1} px)"
    );
    // Centred on the stamp: the blurred edge's middle is where the still one is.
    assert!((blur_at - still_at).abs() < 0.3, "{blur_at} vs {still_at}");
}

#[test]
fn occlusions_hide_the_tag_and_frames_keep_their_schedule() {
    let mut spec = CameraSpec::hand(9);
    quiet(&mut spec);
    let mut cam = SimulatedCamera::new(spec.clone()).unwrap();
    let mut scene = VisualScene::default_table();
    scene.occlusions.push(Interval {
        from_s: 1.0,
        until_s: 2.0,
    });
    let tag_at = scene.tags[0].base_from_tag.translation.vector;
    let over = flange_over(&spec.mount, tag_at, 0.4);
    let seen = cam.capture(15, &scene, |_| Some(over)).unwrap();
    let hidden = cam.capture(45, &scene, |_| Some(over)).unwrap();
    let dark = |f: &puma_vision::Frame| f.image.pixels.iter().filter(|&&p| p < 60).count();
    assert!(
        dark(&seen) > 2000,
        "the tag's black in view: {}",
        dark(&seen)
    );
    assert_eq!(dark(&hidden), 0, "nothing of the tag while occluded");
    assert!((hidden.stamp_s - 1.5).abs() < 1e-12);
    assert!((cam.delivery_s(45) - 1.54).abs() < 1e-12);
    assert_eq!(
        cam.first_frame_after(1.0),
        31,
        "frame 30's exposure starts before 1 s"
    );
    // Unknown arm poses are an error, not a guess.
    assert!(cam.capture(3, &scene, |_| None).is_err());
}

#[test]
fn bad_settings_are_refused_by_name() {
    let check = |f: &dyn Fn(&mut CameraSpec), field: &str| {
        let mut spec = CameraSpec::fixed(1);
        f(&mut spec);
        match SimulatedCamera::new(spec) {
            Err(puma_vision::VisionError::Invalid { field: got, .. }) => {
                assert_eq!(got, field)
            }
            Err(e) => panic!("{field}: {e}"),
            Ok(_) => panic!("{field} accepted"),
        }
    };
    check(&|s| s.rate_hz = 10.0, "rate_hz");
    check(&|s| s.rate_hz = f64::NAN, "rate_hz");
    check(&|s| s.exposure_s = 0.05, "exposure_s");
    check(&|s| s.latency_s = -0.01, "latency_s");
    check(&|s| s.noise.read_levels = f64::INFINITY, "read_levels");
    check(
        &|s| s.perturbation.rotation_deg = 45.0,
        "perturbation.rotation_deg",
    );
    check(&|s| s.camera.fx = 0.0, "fx");
    check(&|s| s.shading.white = 300.0, "shading.white");
    let mut placed = PlacedTag::on_table(1, 0.5, 0.2).unwrap();
    placed.motion = puma_vision::TargetMotion::Circle {
        radius_m: -1.0,
        speed_m_s: 0.02,
    };
    assert!(placed.validate().is_err());
    // The fixed camera sees the tag's place from its post.
    let fixed = CameraSpec::fixed(1);
    let base_from_camera = fixed.mount.base_from_camera(&Pose::identity());
    let tag = Point3::from(
        VisualScene::default_table().tags[0]
            .base_from_tag
            .translation
            .vector,
    );
    let px = fixed
        .camera
        .project(&(base_from_camera.inverse() * tag))
        .unwrap();
    assert!((px - Vector2::new(319.5, 239.5)).norm() < 1e-6);
}
