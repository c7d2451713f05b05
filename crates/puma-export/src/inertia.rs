//! The smallest change that makes every link's inertia physically consistent, which MuJoCo
//! requires and URDF readers do not check.
//!
//! A rigid body's principal moments about its centre of mass satisfy the triangle inequality
//! (`A + B >= C` for every ordering), and its mass is positive. The reference set breaks this
//! twice (the Armstrong-Khatib-Burdick 1986 values as Corke converted them):
//!
//! * **link 1**: mass 0 and only `Iyy` = 0.35 kg m^2 (about joint 1's axis) given. Link 1 turns
//!   only about that fixed axis, so its moments about the two other axes, and a mass on the
//!   axis, enter no joint torque: they are set to half the axial moment each (the smallest
//!   values the inequality allows) and the mass to [`NEGLIGIBLE_MASS_KG`]. `M`, the bias forces
//!   and gravity are unchanged.
//! * **link 3**: `Ixx + Izz` = 0.0785 < `Iyy` = 0.086 kg m^2. The principal moments are moved
//!   the least distance (in their own Euclidean norm) onto the inequality's boundary: with
//!   `d = C - A - B` the largest moment `C` loses `d / 3` and the two others gain `d / 3` each
//!   (here 0.0025 kg m^2 each, 3 % of `Iyy`), the principal axes kept. This does enter the joint
//!   torques: each entry of `M` moves by at most `|dI|` (the change's largest eigenvalue, as
//!   every angular-velocity Jacobian column is a unit vector or zero) and the bias forces by
//!   at most `|dI| (|w|^2 + |w_dot|)` of the link.
//!
//! A margin of [`TRIANGLE_MARGIN`] of the moment keeps rounding in the reader's own
//! eigen-decomposition from putting a boundary case back outside.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use puma_model::params::InertiaParams;
use puma_model::{ArmParams, JointVector, Model, N_JOINTS};

use crate::ExportError;

/// The mass given to a massless link whose centre of mass is on the first joint's axis (kg):
/// it enters no joint torque there, and a reader that needs a positive mass gets one.
pub const NEGLIGIBLE_MASS_KG: f64 = 1e-6;

/// Relative margin by which a corrected tensor clears the triangle inequality.
pub const TRIANGLE_MARGIN: f64 = 1e-9;

/// What was changed in one link.
#[derive(Debug, Clone, PartialEq)]
pub struct InertiaCorrection {
    /// Link number (1-based).
    pub link: usize,
    /// Why, and what was done.
    pub note: String,
    /// The tensor about the centre of mass in the link's frame before (kg m^2).
    pub before_kg_m2: Matrix3<f64>,
    /// After (kg m^2).
    pub after_kg_m2: Matrix3<f64>,
    /// Whether the change enters the joint torques (`false`: only moments a fixed axis never
    /// turns about, or a mass on that axis).
    pub enters_joint_torques: bool,
}

impl InertiaCorrection {
    /// The change's largest eigenvalue in magnitude (kg m^2): the bound on each entry of `M`.
    pub fn change_norm_kg_m2(&self) -> f64 {
        SymmetricEigen::new(self.after_kg_m2 - self.before_kg_m2)
            .eigenvalues
            .amax()
    }
}

fn tensor(i: &InertiaParams) -> Matrix3<f64> {
    Matrix3::new(i.xx, i.xy, i.xz, i.xy, i.yy, i.yz, i.xz, i.yz, i.zz)
}

fn params_of(m: &Matrix3<f64>) -> InertiaParams {
    InertiaParams {
        xx: m[(0, 0)],
        yy: m[(1, 1)],
        zz: m[(2, 2)],
        xy: m[(0, 1)],
        yz: m[(1, 2)],
        xz: m[(0, 2)],
    }
}

/// How far a tensor's principal moments are from the triangle inequality: the largest
/// `C - A - B` (positive when broken), with the moments.
fn triangle_deficit(m: &Matrix3<f64>) -> (f64, Vector3<f64>) {
    let moments = SymmetricEigen::new(*m).eigenvalues;
    let sum: f64 = moments.iter().sum();
    let deficit = moments
        .iter()
        .map(|&c| c - (sum - c))
        .fold(f64::MIN, f64::max);
    (deficit, moments)
}

/// The first joint's axis in link frame 1 (a unit vector): the z axis of the joint's frame,
/// seen from the link frame the inertia is given in, as the model built from `params` places
/// them (any convention).
fn first_axis_in_link(params: &ArmParams) -> Result<Vector3<f64>, ExportError> {
    let model = Model::from_params(params.clone())?;
    let q = JointVector::zeros();
    let joint = model.joint_frames(&q).joints[0].rotation;
    let link = model.link_frames(&q)[0].rotation;
    Ok((link.inverse() * joint) * Vector3::z())
}

/// `params` with every link's inertia physically consistent, and what was changed (nothing for
/// a consistent set).
pub fn consistent_params(
    params: &ArmParams,
) -> Result<(ArmParams, Vec<InertiaCorrection>), ExportError> {
    let mut out = params.clone();
    let mut changes = Vec::new();
    // No change makes a tensor with a negative principal moment a body's: refused first, by
    // link, before anything is built from the set.
    for (i, joint) in params.joint.iter().enumerate() {
        let moments = SymmetricEigen::new(tensor(&joint.inertia_kg_m2)).eigenvalues;
        if moments.min() < -1e-12 * moments.amax().max(f64::MIN_POSITIVE) {
            return Err(ExportError::Inertia {
                link: i + 1,
                why: format!(
                    "a negative principal moment ({:.3e} kg m^2): not a rigid body's inertia",
                    moments.min()
                ),
            });
        }
    }
    for i in 0..N_JOINTS {
        let joint = &mut out.joint[i];
        let before = tensor(&joint.inertia_kg_m2);
        let (deficit, moments) = triangle_deficit(&before);
        let scale = moments.amax().max(f64::MIN_POSITIVE);
        let mass_needed = joint.mass_kg <= 0.0;
        if deficit <= 0.0 && !mass_needed {
            continue;
        }
        if i == 0 {
            // Turning only about a fixed axis: the moments about the axes across it are free.
            let a = first_axis_in_link(params)?;
            let com = Vector3::from(joint.com_m);
            let com_off_axis = (com - a * a.dot(&com)).norm();
            let across = Matrix3::identity() - a * a.transpose();
            let mut after = before;
            if deficit > 0.0 {
                // Adding c across the axis raises both transverse moments by c: the axial
                // moment C needs A + B >= C, so c = (C - A - B) / 2 when C is the axial one.
                let axial = a.dot(&(before * a));
                let transverse = before.trace() - axial;
                let c = ((axial - transverse) / 2.0).max(0.0) * (1.0 + TRIANGLE_MARGIN)
                    + TRIANGLE_MARGIN * scale;
                after = before + across * c;
            }
            let mut note = String::new();
            if triangle_deficit(&after).0 > 0.0 {
                return Err(ExportError::Inertia {
                    link: 1,
                    why: "its moments across the first axis cannot make it consistent without changing the moment about the axis".into(),
                });
            }
            if after != before {
                note.push_str("moments across joint 1's axis raised to half the axial moment each (they enter no joint torque)");
            }
            if mass_needed {
                if com_off_axis > 1e-12 {
                    return Err(ExportError::Inertia {
                        link: 1,
                        why: format!(
                            "mass {} kg with its centre {com_off_axis:.3e} m off joint 1's axis: a positive mass there would enter the torques",
                            joint.mass_kg
                        ),
                    });
                }
                if !note.is_empty() {
                    note.push_str("; ");
                }
                note.push_str(&format!(
                    "mass {} kg given {NEGLIGIBLE_MASS_KG} kg on joint 1's axis (enters no joint torque)",
                    joint.mass_kg
                ));
                joint.mass_kg = NEGLIGIBLE_MASS_KG;
            }
            joint.inertia_kg_m2 = params_of(&after);
            changes.push(InertiaCorrection {
                link: 1,
                note,
                before_kg_m2: before,
                after_kg_m2: after,
                enters_joint_torques: false,
            });
            continue;
        }
        if mass_needed {
            return Err(ExportError::Inertia {
                link: i + 1,
                why: format!(
                    "mass {} kg: a moving link beyond the first needs a positive mass",
                    joint.mass_kg
                ),
            });
        }
        // The principal moments moved the least distance onto the boundary, the axes kept.
        let eigen = SymmetricEigen::new(before);
        let largest = eigen.eigenvalues.imax();
        let step = deficit / 3.0 * (1.0 + TRIANGLE_MARGIN) + TRIANGLE_MARGIN * scale;
        let mut moments = eigen.eigenvalues;
        for k in 0..3 {
            moments[k] += if k == largest { -step } else { step };
        }
        let after =
            eigen.eigenvectors * Matrix3::from_diagonal(&moments) * eigen.eigenvectors.transpose();
        let after = (after + after.transpose()) / 2.0;
        joint.inertia_kg_m2 = params_of(&after);
        changes.push(InertiaCorrection {
            link: i + 1,
            note: format!(
                "principal moments broke A + B >= C by {deficit:.4e} kg m^2: the largest lowered and the two others raised by {step:.4e} kg m^2 each"
            ),
            before_kg_m2: before,
            after_kg_m2: after,
            enters_joint_torques: true,
        });
    }
    Ok((out, changes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_set_needs_links_1_and_3_changed_and_nothing_else() {
        let (fixed, changes) = consistent_params(&ArmParams::puma560()).unwrap();
        let links: Vec<usize> = changes.iter().map(|c| c.link).collect();
        assert_eq!(links, vec![1, 3]);
        for j in &fixed.joint {
            assert!(triangle_deficit(&tensor(&j.inertia_kg_m2)).0 <= 0.0);
            assert!(j.mass_kg > 0.0);
        }
        // Link 1: the axial moment (link-frame y, the joint axis after alpha = 90 deg) kept,
        // the two across it half of it each.
        let l1 = &fixed.joint[0].inertia_kg_m2;
        assert_eq!(l1.yy, 0.35);
        assert!((l1.xx - 0.175).abs() < 1e-9 && (l1.zz - 0.175).abs() < 1e-9);
        assert!(!changes[0].enters_joint_torques);
        // Link 3: d = 0.086 - 0.066 - 0.0125 = 0.0075; each moment moved by d / 3.
        let l3 = &fixed.joint[2].inertia_kg_m2;
        assert!((l3.yy - (0.086 - 0.0025)).abs() < 1e-9, "{}", l3.yy);
        assert!((l3.xx - (0.066 + 0.0025)).abs() < 1e-9);
        assert!((l3.zz - (0.0125 + 0.0025)).abs() < 1e-9);
        assert!((changes[1].change_norm_kg_m2() - 0.0025).abs() < 1e-9);
        // A consistent set is left alone.
        let (again, none) = consistent_params(&fixed).unwrap();
        assert!(none.is_empty());
        assert_eq!(
            again.joint[2].inertia_kg_m2.yy,
            fixed.joint[2].inertia_kg_m2.yy
        );
    }

    #[test]
    fn an_impossible_tensor_is_refused_by_link() {
        let mut p = ArmParams::puma560();
        p.joint[4].inertia_kg_m2.xx = -1.0;
        let e = consistent_params(&p).unwrap_err().to_string();
        assert!(e.contains("link 5") && e.contains("negative"), "{e}");
        let mut p = ArmParams::puma560();
        p.joint[3].mass_kg = 0.0;
        let e = consistent_params(&p).unwrap_err().to_string();
        assert!(e.contains("link 4") && e.contains("mass"), "{e}");
    }
}
