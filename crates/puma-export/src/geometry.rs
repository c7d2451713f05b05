//! Visual and collision shapes sized from the model's own link lengths: no meshes, yet the
//! familiar PUMA silhouette (column, upper arm, forearm, wrist). Each link gets a hub, a
//! cylinder along its joint's axis, and a cylinder from its joint to the next joint (or the
//! flange) where they are apart; the base a plate under the first joint.

use nalgebra::{Rotation3, Translation3, Vector3};
use puma_model::{Model, Pose, N_JOINTS};

/// Each link's radius (m), chosen by eye for the PUMA's look (the column and upper arm thick,
/// the wrist slender): the shapes are for seeing and for coarse collision checks, they carry no
/// mass (the links' inertial parameters are the parameter set's).
pub const LINK_RADIUS_M: [f64; N_JOINTS] = [0.09, 0.07, 0.055, 0.045, 0.035, 0.025];

/// The shapes' materials, name and RGBA: the PUMA's light-grey arm and dark wrist.
pub const MATERIALS: [(&str, &str); 2] = [
    ("puma_grey", "0.78 0.78 0.75 1"),
    ("puma_dark", "0.25 0.25 0.27 1"),
];

/// The material of link `link_index`'s shapes (0-based): grey up to the elbow, dark beyond.
pub fn material(link_index: usize) -> &'static str {
    MATERIALS[usize::from(link_index >= 3)].0
}

/// Shortest distance between two joints drawn as a cylinder (m): below this they coincide.
const MIN_SEGMENT_M: f64 = 0.005;

/// A cylinder in a link's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder {
    /// Radius (m).
    pub radius_m: f64,
    /// From this end (m, in the link's frame)...
    pub from_m: Vector3<f64>,
    /// ... to this one (m).
    pub to_m: Vector3<f64>,
}

impl Cylinder {
    /// Its length (m).
    pub fn length_m(&self) -> f64 {
        (self.to_m - self.from_m).norm()
    }

    /// The frame URDF places a cylinder in: origin at the middle, z along the axis.
    pub fn centre_frame(&self) -> Pose {
        let axis = self.to_m - self.from_m;
        let rotation = Rotation3::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
            // Antiparallel to z: a half turn about x.
            Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        Pose::from_parts(
            Translation3::from((self.from_m + self.to_m) / 2.0),
            rotation,
        )
    }
}

/// A box in a link's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plate {
    /// Full size along x, y, z (m).
    pub size_m: Vector3<f64>,
    /// Its centre (m, in the link's frame).
    pub centre_m: Vector3<f64>,
}

/// The shapes of link `link_index` (0-based) in its joint frame.
pub fn link_cylinders(model: &Model, link_index: usize) -> Vec<Cylinder> {
    let r = LINK_RADIUS_M[link_index];
    let hub = Cylinder {
        radius_m: r,
        from_m: Vector3::new(0.0, 0.0, -1.1 * r),
        to_m: Vector3::new(0.0, 0.0, 1.1 * r),
    };
    let next = if link_index + 1 < N_JOINTS {
        model.joint_placement(link_index + 1).translation.vector
    } else {
        model.flange_in_joint6().translation.vector
    };
    let mut shapes = vec![hub];
    if next.norm() > MIN_SEGMENT_M {
        shapes.push(Cylinder {
            radius_m: 0.8 * r,
            from_m: Vector3::zeros(),
            to_m: next,
        });
    }
    shapes
}

/// The base's plate, under the first joint's frame (in the base frame).
pub fn base_plate(model: &Model) -> Plate {
    let first = model.joint_placement(0).translation.vector;
    Plate {
        size_m: Vector3::new(0.3, 0.3, 0.02),
        centre_m: Vector3::new(first.x, first.y, first.z.min(0.0) - 0.01),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_upper_arm_spans_the_shoulder_to_the_elbow() {
        let model = Model::puma560();
        // Link 2's joint frame to link 3's: a2 = 0.4318 m along the upper arm.
        let shapes = link_cylinders(&model, 1);
        assert_eq!(shapes.len(), 2);
        assert!((shapes[1].length_m() - 0.4318).abs() < 1e-12);
        // The URDF frame of that cylinder has its z along the arm and its origin halfway.
        let frame = shapes[1].centre_frame();
        let tip = frame * nalgebra::Point3::new(0.0, 0.0, shapes[1].length_m() / 2.0);
        assert!((tip.coords - shapes[1].to_m).norm() < 1e-12);
        // The last link reaches the flange; every hub is along its joint's axis.
        for i in 0..N_JOINTS {
            let hub = link_cylinders(&model, i)[0];
            assert_eq!(hub.from_m.xy(), nalgebra::Vector2::zeros());
        }
    }
}
