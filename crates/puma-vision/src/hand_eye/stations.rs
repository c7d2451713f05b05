//! Where to put an eye-in-hand camera for its hand-eye calibration: stations around the tag,
//! each looking at it from a different tilt, azimuth, turn about the optical axis and distance.
//!
//! Park and Martin's solution needs rotations about at least two distinct axes between the
//! stations, the larger the better (Tsai and Lenz's error analysis: the error falls with the
//! angles between the motions); the tag must stay in view and near the image's centre at every
//! one. So the stations are the goal view (the camera `distance_m` above the tag, looking down)
//! tilted 12-26 deg about the tag's centre towards `n` azimuths, turned 10-25 deg about the
//! optical axis, alternately one way and the other, and 5 % nearer or farther.

use nalgebra::{Rotation3, Translation3, Unit, Vector3};
use puma_model::Pose;

/// The camera's poses in the base frame for `n` stations around the tag at `base_from_tag`,
/// from `goal_camera` (the camera `distance_m` from the tag, looking at it).
pub fn stations_around(
    base_from_tag: &Pose,
    goal_camera: &Pose,
    distance_m: f64,
    n: usize,
) -> Vec<Pose> {
    let tag_centre = base_from_tag.translation.vector;
    let about_centre = |r: Rotation3<f64>| {
        Pose::from_parts(Translation3::from(tag_centre), Rotation3::identity())
            * Pose::from_parts(Translation3::identity(), r)
            * Pose::from_parts(Translation3::from(-tag_centre), Rotation3::identity())
    };
    (0..n)
        .map(|k| {
            let azimuth = k as f64 * std::f64::consts::TAU / n as f64;
            let tilt = (12.0 + 14.0 * ((k * 7) % n) as f64 / n as f64).to_radians();
            let yaw_deg =
                (if k % 2 == 0 { 1.0 } else { -1.0 }) * (10.0 + 15.0 * (k % 3) as f64 / 2.0);
            let distance_scale = 0.95 + 0.1 * ((k * 3) % 4) as f64 / 3.0;
            let axis = Unit::new_normalize(Vector3::new(azimuth.cos(), azimuth.sin(), 0.0));
            let mut camera = about_centre(Rotation3::from_axis_angle(&axis, tilt))
                * goal_camera
                * Pose::from_parts(
                    Translation3::identity(),
                    Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
                );
            let ahead = camera.rotation * Vector3::z();
            camera.translation.vector -= ahead * distance_m * (distance_scale - 1.0);
            camera
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_model::rotation::angle_between;

    #[test]
    fn every_station_looks_at_the_tag_from_about_the_distance() {
        let tag = Pose::from_parts(
            Translation3::new(0.5, 0.2, 0.37),
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        );
        let goal = tag
            * Pose::from_parts(Translation3::new(0.0, 0.0, 0.4), Rotation3::identity()).inverse();
        let stations = stations_around(&tag, &goal, 0.4, 10);
        assert_eq!(stations.len(), 10);
        for s in &stations {
            let to_tag = tag.translation.vector - s.translation.vector;
            let ahead = s.rotation * Vector3::z();
            // The optical axis passes through the tag's centre, at 0.38-0.42 m.
            assert!(ahead.cross(&to_tag.normalize()).norm() < 1e-9);
            assert!(
                (0.379..=0.421).contains(&to_tag.norm()),
                "{}",
                to_tag.norm()
            );
            let tilt = angle_between(&s.rotation, &goal.rotation).to_degrees();
            assert!((12.0..=40.0).contains(&tilt), "{tilt}");
        }
    }
}
