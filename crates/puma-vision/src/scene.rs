//! What the cameras look at: fiducial targets on the table, still or moving on a line or a
//! circle, and intervals when something hides them.
//!
//! Positions are in the arm's base frame (the reference parameter set's, as the contact
//! scenes': z up, the table top at z = 0.372 m). A tag lying face up has its z axis (into the
//! tag) pointing down.

use nalgebra::{Rotation3, Translation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::tag::AprilTag;
use crate::VisionError;
use puma_model::Pose;

/// The table top's height in the base frame (m): `puma-sim`'s `table` scene.
pub const TABLE_TOP_Z_M: f64 = 0.372;

/// How a target moves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TargetMotion {
    /// It stays where it was placed.
    Still,
    /// Back and forth on a segment from where it was placed, at constant speed (the direction
    /// reverses at the ends, as a conveyor's shuttle does).
    Line {
        /// Direction in the base frame (normalised on use).
        direction: [f64; 3],
        /// Speed (m/s).
        speed_m_s: f64,
        /// Length of the segment (m).
        length_m: f64,
    },
    /// Around a horizontal circle through where it was placed, at constant speed, keeping its
    /// orientation (a turntable would turn it too; a gantry does not).
    Circle {
        /// Radius (m); the centre is this far along the base's -x from the starting place.
        radius_m: f64,
        /// Speed along the circle (m/s).
        speed_m_s: f64,
    },
}

/// One tag and where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedTag {
    /// The tag.
    pub tag: AprilTag,
    /// Its frame in the base frame at time 0.
    pub base_from_tag: Pose,
    /// How it moves from there ...
    pub motion: TargetMotion,
    /// ... from this time on (s, arm clock); still before.
    pub motion_from_s: f64,
}

/// A time interval (s, on the arm's clock).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Start (s).
    pub from_s: f64,
    /// End (s).
    pub until_s: f64,
}

impl Interval {
    /// Whether `t_s` is inside.
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.from_s && t_s < self.until_s
    }
}

/// The cameras' world.
#[derive(Debug, Clone, PartialEq)]
pub struct VisualScene {
    /// The targets.
    pub tags: Vec<PlacedTag>,
    /// When every target is hidden from every camera (a hand, a box in the way).
    pub occlusions: Vec<Interval>,
}

impl PlacedTag {
    /// Tag `id` (80 mm) lying face up on the table at `(x, y)` (base frame, m), its printed x
    /// axis along the base's x.
    pub fn on_table(id: u16, x_m: f64, y_m: f64) -> Result<Self, VisionError> {
        Ok(Self {
            tag: AprilTag::tag36h11(id, 0.08)?,
            base_from_tag: face_up_at(x_m, y_m),
            motion: TargetMotion::Still,
            motion_from_s: 0.0,
        })
    }

    /// Its frame in the base frame at `t_s`.
    pub fn base_from_tag_at(&self, t_s: f64) -> Pose {
        let t_s = t_s - self.motion_from_s;
        let offset = match self.motion {
            TargetMotion::Still => Vector3::zeros(),
            TargetMotion::Line {
                direction,
                speed_m_s,
                length_m,
            } => {
                let d = Vector3::from(direction);
                let norm = d.norm();
                if !(norm > 0.0 && length_m > 0.0) {
                    Vector3::zeros()
                } else {
                    // A triangle wave: out along the segment, then back.
                    let travelled = (speed_m_s * t_s.max(0.0)).rem_euclid(2.0 * length_m);
                    let along = if travelled <= length_m {
                        travelled
                    } else {
                        2.0 * length_m - travelled
                    };
                    d / norm * along
                }
            }
            TargetMotion::Circle {
                radius_m,
                speed_m_s,
            } => {
                if radius_m <= 0.0 {
                    Vector3::zeros()
                } else {
                    let angle = speed_m_s * t_s.max(0.0) / radius_m;
                    Vector3::new(radius_m * (angle.cos() - 1.0), radius_m * angle.sin(), 0.0)
                }
            }
        };
        Pose::from_parts(
            Translation3::from(self.base_from_tag.translation.vector + offset),
            self.base_from_tag.rotation,
        )
    }

    /// Checks the motion's figures (finite, speeds within 1 m/s, sizes within 2 m).
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |field, value: f64, expected| {
            Err(VisionError::Invalid {
                field,
                value,
                expected,
            })
        };
        match self.motion {
            TargetMotion::Still => Ok(()),
            TargetMotion::Line {
                direction,
                speed_m_s,
                length_m,
            } => {
                let norm = Vector3::from(direction).norm();
                if !(norm.is_finite() && norm > 1e-9) {
                    return bad("direction", norm, "a finite non-zero vector");
                }
                if !(speed_m_s.is_finite() && (0.0..=1.0).contains(&speed_m_s)) {
                    return bad("speed_m_s", speed_m_s, "0 to 1 m/s");
                }
                if !(length_m.is_finite() && length_m > 0.0 && length_m <= 2.0) {
                    return bad("length_m", length_m, "above 0, at most 2 m");
                }
                Ok(())
            }
            TargetMotion::Circle {
                radius_m,
                speed_m_s,
            } => {
                if !(radius_m.is_finite() && radius_m > 0.0 && radius_m <= 2.0) {
                    return bad("radius_m", radius_m, "above 0, at most 2 m");
                }
                if !(speed_m_s.is_finite() && (0.0..=1.0).contains(&speed_m_s)) {
                    return bad("speed_m_s", speed_m_s, "0 to 1 m/s");
                }
                Ok(())
            }
        }
    }
}

/// A tag's frame lying face up on the table at `(x, y)`: its x along the base's x, y along
/// the base's -y, z (into the tag) down.
pub fn face_up_at(x_m: f64, y_m: f64) -> Pose {
    Pose::from_parts(
        Translation3::new(x_m, y_m, TABLE_TOP_Z_M),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

impl VisualScene {
    /// The default scene: tag 0 (80 mm) on the table at (0.50, 0.20) m, in view of the fixed
    /// camera from power-on and under the hand camera when the arm looks down at it.
    pub fn default_table() -> Self {
        Self {
            tags: vec![PlacedTag::on_table(0, 0.50, 0.20)
                .expect("tag 0 of 80 mm is a valid tag36h11 target")],
            occlusions: Vec::new(),
        }
    }

    /// Whether the targets are hidden at `t_s`.
    pub fn occluded_at(&self, t_s: f64) -> bool {
        self.occlusions.iter().any(|o| o.contains(t_s))
    }

    /// Checks every target's motion and every interval.
    pub fn validate(&self) -> Result<(), VisionError> {
        for tag in &self.tags {
            tag.validate()?;
        }
        for o in &self.occlusions {
            if !(o.from_s.is_finite() && o.until_s.is_finite() && o.until_s > o.from_s) {
                return Err(VisionError::Invalid {
                    field: "occlusion",
                    value: o.until_s - o.from_s,
                    expected: "a finite interval with until_s after from_s",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_move_as_described() {
        let mut tag = PlacedTag::on_table(0, 0.5, 0.2).unwrap();
        let start = tag.base_from_tag_at(0.0).translation.vector;
        // Face up: the tag's z points down.
        let z = tag.base_from_tag.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        tag.motion = TargetMotion::Line {
            direction: [0.0, 2.0, 0.0],
            speed_m_s: 0.02,
            length_m: 0.1,
        };
        tag.validate().unwrap();
        let at = |tag: &PlacedTag, t: f64| tag.base_from_tag_at(t).translation.vector - start;
        assert!((at(&tag, 2.5) - Vector3::new(0.0, 0.05, 0.0)).norm() < 1e-12);
        assert!((at(&tag, 5.0) - Vector3::new(0.0, 0.1, 0.0)).norm() < 1e-12);
        assert!((at(&tag, 7.5) - Vector3::new(0.0, 0.05, 0.0)).norm() < 1e-12);
        assert!(at(&tag, 10.0).norm() < 1e-12);
        tag.motion = TargetMotion::Circle {
            radius_m: 0.1,
            speed_m_s: 0.02,
        };
        // A quarter turn takes (pi / 2) r / v.
        let quarter = std::f64::consts::FRAC_PI_2 * 0.1 / 0.02;
        assert!((at(&tag, quarter) - Vector3::new(-0.1, 0.1, 0.0)).norm() < 1e-12);
        assert!(at(&tag, 4.0 * quarter).norm() < 1e-12);
        tag.motion = TargetMotion::Line {
            direction: [0.0, 0.0, 0.0],
            speed_m_s: 0.02,
            length_m: 0.1,
        };
        assert!(tag.validate().is_err());
        let scene = VisualScene {
            tags: vec![],
            occlusions: vec![Interval {
                from_s: 2.0,
                until_s: 1.0,
            }],
        };
        assert!(scene.validate().is_err());
    }
}
