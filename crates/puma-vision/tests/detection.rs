//! The detector on rendered frames: the tag's id, and its corners within 0.5 px of where the
//! camera model projects the black square's corners, in the tag's own order whatever its
//! orientation, over poses across the image, tilted and turned through all four quadrants,
//! through the nominal camera's distortion (largest error 0.33 px when written).

#![allow(clippy::needless_range_loop)]

use nalgebra::{Rotation3, Translation3};
use puma_model::Pose;
use puma_vision::{
    estimate_tag_pose, AprilTag, GrayImage, PinholeCamera, Renderer, Shading, TagDetector,
};

fn pose(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Pose {
    Pose::from_parts(
        Translation3::new(x, y, z),
        Rotation3::from_euler_angles(roll, pitch, yaw),
    )
}

#[test]
fn rendered_tags_are_found_where_the_camera_projects_their_corners() {
    let camera = PinholeCamera::nominal();
    let renderer = Renderer::new(camera).unwrap();
    let mut detector = TagDetector::new(camera.width, camera.height).unwrap();
    let tag = AprilTag::tag36h11(7, 0.08).unwrap();
    let mut frame = GrayImage::filled(1, 1, 0);
    let mut worst = 0.0f64;
    for (k, p) in [
        pose(0.0, 0.0, 0.40, 0.0, 0.0, 0.0),
        pose(0.05, -0.03, 0.35, 0.25, -0.15, 0.6),
        pose(-0.10, 0.06, 0.50, -0.35, 0.2, -1.2),
        pose(0.12, 0.08, 0.45, 0.1, 0.4, 2.5),
        pose(-0.02, -0.09, 0.30, 0.45, 0.0, 3.0),
    ]
    .iter()
    .enumerate()
    {
        renderer.render(&tag, p, &Shading::default(), &mut frame);
        let truth = renderer.corner_pixels(&tag, p).unwrap();
        let found = detector.detect(&frame).unwrap();
        assert_eq!(found.len(), 1, "pose {k}: {found:?}");
        let d = &found[0];
        assert_eq!(d.id, 7, "pose {k}");
        for c in 0..4 {
            let e = (d.corners_px[c] - truth[c]).norm();
            worst = worst.max(e);
            assert!(
                e < 0.5,
                "pose {k} corner {c}: {} vs {} ({e} px)",
                d.corners_px[c],
                truth[c]
            );
        }
        // The pose from the true corners is the pose; from the detected ones, within what
        // a third of a pixel allows at this range.
        let exact = estimate_tag_pose(&camera, &tag, &truth).unwrap();
        assert!((exact.camera_from_tag.translation.vector - p.translation.vector).norm() < 1e-9);
        assert!(
            puma_model::rotation::angle_between(&exact.camera_from_tag.rotation, &p.rotation)
                < 1e-9
        );
        assert!(exact.reprojection_error_px < 1e-6, "{exact:?}");
        let measured = estimate_tag_pose(&camera, &tag, &d.corners_px).unwrap();
        let dp = (measured.camera_from_tag.translation.vector - p.translation.vector).norm();
        let da = measured
            .camera_from_tag
            .rotation
            .angle_to(&p.rotation)
            .to_degrees();
        eprintln!(
            "pose {k}: {:.2} mm, {da:.2} deg, reprojection {:.3} px",
            dp * 1e3,
            measured.reprojection_error_px
        );
        assert!(dp < 5e-3 && da < 3.0, "pose {k}: {dp} m, {da} deg");
        assert!(measured.reprojection_error_px < 0.5);
    }
    eprintln!("largest corner error {worst:.3} px");
    // A frame without the tag has no detection.
    renderer.render(
        &tag,
        &pose(0.0, 0.0, -0.4, 0.0, 0.0, 0.0),
        &Shading::default(),
        &mut frame,
    );
    assert!(detector.detect(&frame).unwrap().is_empty());
}
