//! Rigid-body dynamics: recursive Newton-Euler (RNEA), composite-rigid-body inertia matrix
//! (CRBA), gravity and Coriolis/centrifugal vectors, joint friction, and forward dynamics by
//! LDL^T factorisation of the inertia matrix.
//!
//! # The seed paper's equation, term by term
//!
//! The paper writes (after Armstrong, Khatib & Burdick 1986)
//!
//! ```text
//! tau = M(theta) theta_ddot + B(theta) (theta_dot theta_dot) + C(theta) (theta_dot^2)
//!       + g(theta) + S(theta_dot) + F theta_dot
//! ```
//!
//! | paper | here |
//! |---|---|
//! | `M(theta) theta_ddot` | [`Model::inertia`]` * qdd` (link inertia plus rotor armature `Jm G^2` on the diagonal) |
//! | `B(theta)(theta_dot theta_dot) + C(theta)(theta_dot^2)` | [`Model::coriolis`]: `C(q, qd) qd`, the Coriolis (cross products) and centrifugal (squares) terms together, computed by RNEA with zero gravity and zero acceleration rather than by tabulating `B` and `C` |
//! | `g(theta)` | [`Model::gravity`] |
//! | `S(theta_dot)` | the Coulomb part of [`Model::friction`] (direction dependent, `Tc |G|`); the static (breakaway) level for a joint at rest is [`Model::static_friction`], used by the simulator |
//! | `F theta_dot` | the viscous part of [`Model::friction`] (`B G^2 qd`) |
//!
//! so `rnea(q, qd, qdd) = M qdd + C(q, qd) qd + g(q)` (no friction), and the torque the motors
//! must supply against friction as well is `rnea + friction(qd)`.
//!
//! Units: q in rad, qd in rad/s, qdd in rad/s^2, torques in N m at the joint.

use nalgebra::{Matrix6, Vector3};
use thiserror::Error;

use crate::isa::fastest;
use crate::model::Model;
use crate::placement::{AxisRotation, StepRotation, Twists};
use crate::symmetric::Symmetric3;
use crate::{JointVector, Pose, N_JOINTS};

/// Failure of forward dynamics.
#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum DynamicsError {
    /// The inertia matrix is not positive definite at this configuration (massless chain).
    #[error("joint-space inertia matrix is not positive definite")]
    InertiaNotPositiveDefinite,
}

/// The chain at one configuration, as the recursions walk it: joint frame i's rotation in
/// its parent, `K_i Rz(q_i)` applied as its structure allows ([`AxisRotation`]), and its origin
/// there. Joint 1's rotation leaves out the base's placement, which enters through gravity
/// only: expressed in the placement's axes once, it is what joint 1's turn rotates.
pub(crate) struct Chain<'a, K> {
    pub(crate) rotation: [StepRotation<K>; N_JOINTS],
    placements: &'a [Pose; N_JOINTS],
}

impl<K> Chain<'_, K> {
    /// Joint frame i's origin in its parent frame (m).
    #[inline(always)]
    pub(crate) fn origin(&self, i: usize) -> &Vector3<f64> {
        &self.placements[i].translation.vector
    }
}

impl Model {
    #[inline(always)]
    pub(crate) fn chain<K: AxisRotation>(
        &self,
        twists: &[K; N_JOINTS],
        q: &JointVector,
    ) -> Chain<'_, K> {
        let trig = self.joint_trig(q);
        Chain {
            rotation: std::array::from_fn(|i| {
                StepRotation::new(twists[i], trig.sin[i], trig.cos[i])
            }),
            placements: &self.placements,
        }
    }

    /// A world vector (gravity) in the axes joint 1 turns in: the base placement's.
    #[inline(always)]
    pub(crate) fn in_first_placement(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.placements[0].rotation.inverse_transform_vector(v)
    }

    /// Core RNEA: joint torques for `(q, qd, qdd)` under base acceleration `-gravity`, plus the
    /// armature term `armature * qdd`.
    #[inline]
    fn rnea_with_gravity(
        &self,
        q: &JointVector,
        qd: &JointVector,
        qdd: &JointVector,
        gravity: &Vector3<f64>,
    ) -> JointVector {
        fastest!(match &self.twists {
            Twists::Axes(k) => self.rnea_on(&self.chain(k, q), qd, qdd, gravity),
            Twists::General(k) => self.rnea_on(&self.chain(k, q), qd, qdd, gravity),
        })
    }

    #[inline(always)]
    fn rnea_on<K: AxisRotation>(
        &self,
        chain: &Chain<'_, K>,
        qd: &JointVector,
        qdd: &JointVector,
        gravity: &Vector3<f64>,
    ) -> JointVector {
        let mut force = [Vector3::zeros(); N_JOINTS];
        let mut moment = [Vector3::zeros(); N_JOINTS];

        // Forward pass: velocities and accelerations of each body in its joint frame. Every
        // joint turns about its own z axis, so its rates add to z alone: written out, because
        // the compiler may not drop the products with an axis's zeros (0 x is not 0 for every
        // float x). Joint 1 turns about the fixed base, so its body's rates lie along z.
        let mut omega = Vector3::new(0.0, 0.0, qd[0]);
        let mut omega_dot = Vector3::new(0.0, 0.0, qdd[0]);
        let mut accel = chain.rotation[0].rotate_back(&-self.in_first_placement(gravity));
        for i in 0..N_JOINTS {
            if i > 0 {
                let step = &chain.rotation[i];
                let p = chain.origin(i);
                // Origin acceleration, in the parent frame and then in this one.
                let a_parent = accel + omega_dot.cross(p) + omega.cross(&omega.cross(p));
                let omega_parent = step.rotate_back(&omega);
                omega = omega_parent;
                omega.z += qd[i];
                // d/dt of the joint's turn seen from the moving parent: omega_parent x z qd.
                omega_dot = step.rotate_back(&omega_dot)
                    + Vector3::new(omega_parent.y * qd[i], -omega_parent.x * qd[i], 0.0);
                omega_dot.z += qdd[i];
                accel = step.rotate_back(&a_parent);
            }

            let body = &self.bodies[i];
            let c = &body.com_m;
            let a_com = accel + omega_dot.cross(c) + omega.cross(&omega.cross(c));
            force[i] = a_com * body.mass_kg;
            let ic = &body.inertia_com_kg_m2;
            moment[i] = ic * omega_dot + omega.cross(&(ic * omega)) + c.cross(&force[i]);
        }

        // Backward pass: accumulate child wrenches (about each joint-frame origin).
        let mut tau = JointVector::zeros();
        let mut f_child = Vector3::zeros();
        let mut n_child = Vector3::zeros();
        for i in (0..N_JOINTS).rev() {
            let f = force[i] + f_child;
            let n = moment[i] + n_child;
            tau[i] = n.z + self.armature[i] * qdd[i];
            if i > 0 {
                // Express in the parent frame (about the parent's origin).
                let step = &chain.rotation[i];
                f_child = step.rotate(&f);
                n_child = step.rotate(&n) + chain.origin(i).cross(&f_child);
            }
        }
        tau
    }

    /// Inverse dynamics `tau = M(q) qdd + C(q, qd) qd + g(q)` by recursive Newton-Euler, with
    /// the rotor armature if enabled and no friction (N m).
    #[inline]
    pub fn rnea(&self, q: &JointVector, qd: &JointVector, qdd: &JointVector) -> JointVector {
        self.rnea_with_gravity(q, qd, qdd, &self.gravity)
    }

    /// Gravity torque `g(q)`: the torque that holds the arm still at q (N m).
    #[inline]
    pub fn gravity(&self, q: &JointVector) -> JointVector {
        fastest!(match &self.twists {
            Twists::Axes(k) => self.gravity_on(&self.chain(k, q)),
            Twists::General(k) => self.gravity_on(&self.chain(k, q)),
        })
    }

    #[inline(always)]
    fn gravity_on<K: AxisRotation>(&self, chain: &Chain<'_, K>) -> JointVector {
        // With qd = qdd = 0 each body only feels the base acceleration -g, rotated down the
        // chain; the wrench of body i about its joint-frame origin is (m a, c x m a).
        let mut accel = -self.in_first_placement(&self.gravity);
        let mut tau = JointVector::zeros();
        let mut force = [Vector3::zeros(); N_JOINTS];
        for i in 0..N_JOINTS {
            accel = chain.rotation[i].rotate_back(&accel);
            force[i] = accel * self.bodies[i].mass_kg;
        }
        let mut f_child = Vector3::zeros();
        let mut n_child = Vector3::zeros();
        for i in (0..N_JOINTS).rev() {
            let f = force[i] + f_child;
            let n = self.bodies[i].com_m.cross(&force[i]) + n_child;
            tau[i] = n.z;
            if i > 0 {
                let step = &chain.rotation[i];
                f_child = step.rotate(&f);
                n_child = step.rotate(&n) + chain.origin(i).cross(&f_child);
            }
        }
        tau
    }

    /// Coriolis and centrifugal torque `C(q, qd) qd` (N m).
    #[inline]
    pub fn coriolis(&self, q: &JointVector, qd: &JointVector) -> JointVector {
        self.rnea_with_gravity(q, qd, &JointVector::zeros(), &Vector3::zeros())
    }

    /// Joint-space inertia matrix `M(q)` by the composite-rigid-body algorithm, rotor armature
    /// on the diagonal if enabled (kg m^2). Symmetric positive definite.
    #[inline]
    pub fn inertia(&self, q: &JointVector) -> Matrix6<f64> {
        fastest!(match &self.twists {
            Twists::Axes(k) => self.inertia_on(&self.chain(k, q)),
            Twists::General(k) => self.inertia_on(&self.chain(k, q)),
        })
    }

    #[inline(always)]
    fn inertia_on<K: AxisRotation>(&self, chain: &Chain<'_, K>) -> Matrix6<f64> {
        // Composite bodies: mass, first moment h = m c and inertia about the joint-frame origin,
        // each in its own joint frame.
        let mut mass: [f64; N_JOINTS] = self.bodies.map(|b| b.mass_kg);
        let mut first = self.first_moments;
        let mut rot = self.inertias_about_origin;
        for i in (1..N_JOINTS).rev() {
            // Move composite i into joint frame i-1: with r = R h its first moment in the
            // parent's axes, h' = r + m p, and
            // I' = R I R^T + m(|p|^2 1 - p p^T) + 2 (p . r) 1 - p r^T - r p^T.
            let step = &chain.rotation[i];
            let p = chain.origin(i);
            let m = mass[i];
            let r = step.rotate(&first[i]);
            let moved = r + p * m;
            let shifted = step.rotate_inertia(&rot[i]) + Symmetric3::origin_shift(p, &moved, &r);
            mass[i - 1] += m;
            first[i - 1] += moved;
            rot[i - 1] += shifted;
        }
        let mut out = Matrix6::zeros();
        for i in 0..N_JOINTS {
            // Wrench needed to give composite i unit rotation about its joint axis.
            let mut n = rot[i].column_z();
            // z x h, written out (see the forward pass of `rnea_on`).
            let h = &first[i];
            let mut f = Vector3::new(-h.y, h.x, 0.0);
            out[(i, i)] = n.z + self.armature[i];
            for j in (0..i).rev() {
                let step = &chain.rotation[j + 1];
                f = step.rotate(&f);
                n = step.rotate(&n) + chain.origin(j + 1).cross(&f);
                out[(i, j)] = n.z;
                out[(j, i)] = n.z;
            }
        }
        out
    }

    /// Torque the motors must supply against friction at joint velocity `qd` (N m, positive for
    /// positive qd): viscous `B G^2 qd` plus Coulomb `Tc |G|` of the direction of motion, zero
    /// Coulomb at exactly zero velocity (as Robotics Toolbox). Static friction at rest is not
    /// included; see [`Model::static_friction`].
    #[inline]
    pub fn friction(&self, qd: &JointVector) -> JointVector {
        let mut tau = self.viscous_joint.component_mul(qd);
        for i in 0..N_JOINTS {
            if qd[i] > 0.0 {
                tau[i] += self.coulomb_positive_joint[i];
            } else if qd[i] < 0.0 {
                tau[i] += self.coulomb_negative_joint[i];
            }
        }
        tau
    }

    /// Forward dynamics `qdd = M^-1 (tau - C(q, qd) qd - g(q))`, rotor armature included if
    /// enabled, no friction (rad/s^2): the inertia matrix and the bias torques from one walk
    /// of the chain's rotations, solved by an LDL^T factorisation unrolled for six joints.
    /// Measured faster here than the articulated-body algorithm
    /// ([`Model::forward_dynamics_aba`], 0.41 against 0.64 us in `puma bench`).
    #[inline]
    pub fn forward_dynamics(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
    ) -> Result<JointVector, DynamicsError> {
        fastest!(match &self.twists {
            Twists::Axes(k) => self.forward_dynamics_on(&self.chain(k, q), qd, tau),
            Twists::General(k) => self.forward_dynamics_on(&self.chain(k, q), qd, tau),
        })
    }

    #[inline(always)]
    fn forward_dynamics_on<K: AxisRotation>(
        &self,
        chain: &Chain<'_, K>,
        qd: &JointVector,
        tau: &JointVector,
    ) -> Result<JointVector, DynamicsError> {
        let inertia = self.inertia_on(chain);
        let bias = self.rnea_on(chain, qd, &JointVector::zeros(), &self.gravity);
        crate::ldlt::solve(&inertia, &(tau - bias)).ok_or(DynamicsError::InertiaNotPositiveDefinite)
    }

    /// Kinetic energy `1/2 qd^T M qd` including the rotors if enabled (J).
    pub fn kinetic_energy(&self, q: &JointVector, qd: &JointVector) -> f64 {
        0.5 * qd.dot(&(self.inertia(q) * qd))
    }

    /// Potential energy `-sum m_i g . c_i` relative to the world origin (J).
    pub fn potential_energy(&self, q: &JointVector) -> f64 {
        let frames = self.joint_frames(q);
        let mut energy = 0.0;
        for i in 0..N_JOINTS {
            let com = frames.joints[i] * nalgebra::Point3::from(self.bodies[i].com_m);
            energy -= self.bodies[i].mass_kg * self.gravity.dot(&com.coords);
        }
        energy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn gravity_matches_rnea_at_rest() {
        let m = Model::puma560();
        let q = JointVector::new(0.3, -0.2, 0.5, 1.0, -0.7, 0.2);
        let z = JointVector::zeros();
        let a = m.gravity(&q);
        let b = m.rnea(&q, &z, &z);
        assert!((a - b).abs().max() < 1e-12, "{a} {b}");
        // Joint 1 turns about the vertical: gravity exerts no torque on it.
        assert!(a[0].abs() < 1e-12);
    }

    /// The PUMA's twists are quarter turns, so its dynamics run on axis swaps; the same
    /// placements as rotation matrices (the path of any other twist) give the same numbers.
    #[test]
    fn the_axis_swaps_and_the_rotation_matrices_give_the_same_dynamics() {
        for m in [Model::puma560(), Model::akb()] {
            let Twists::Axes(swaps) = m.twists else {
                panic!("the built-in sets' twists are quarter turns");
            };
            let matrices: [Matrix3<f64>; N_JOINTS] = std::array::from_fn(|i| {
                if i == 0 {
                    Matrix3::identity()
                } else {
                    *m.placements[i].rotation.matrix()
                }
            });
            let q = JointVector::new(0.3, -0.2, 0.5, 1.0, -0.7, 0.2);
            let qd = JointVector::new(-0.4, 0.9, 0.1, -1.3, 0.6, 2.0);
            let qdd = JointVector::new(1.1, -0.3, 2.2, 0.5, -1.7, 0.8);
            let g = m.gravity;
            let (by_swaps, by_matrices) = (m.chain(&swaps, &q), m.chain(&matrices, &q));
            let (a, b) = (
                m.rnea_on(&by_swaps, &qd, &qdd, &g),
                m.rnea_on(&by_matrices, &qd, &qdd, &g),
            );
            assert!((a - b).amax() < 1e-12, "{a} {b}");
            let (a, b) = (m.inertia_on(&by_swaps), m.inertia_on(&by_matrices));
            assert!((a - b).amax() < 1e-12, "{a} {b}");
            let (a, b) = (m.gravity_on(&by_swaps), m.gravity_on(&by_matrices));
            assert!((a - b).amax() < 1e-12, "{a} {b}");
            let (a, b) = (
                m.forward_dynamics_on(&by_swaps, &qd, &qdd).unwrap(),
                m.forward_dynamics_on(&by_matrices, &qd, &qdd).unwrap(),
            );
            assert!((a - b).amax() < 1e-10, "{a} {b}");
        }
    }

    /// The routines as called (compiled for AVX2 where this processor has it, see
    /// `crate::isa`) give the same bits as compiled for the x86-64 baseline: a simulation
    /// replays identically on any machine. (Without AVX2 both are the baseline.)
    #[test]
    fn every_processor_gets_the_same_bits() {
        let mut loaded = Model::puma560();
        loaded.set_payload(Some(crate::Payload {
            mass_kg: 1.5,
            com_in_flange_m: Vector3::new(0.02, -0.01, 0.08),
            inertia_com_kg_m2: Matrix3::from_diagonal(&Vector3::new(2e-3, 3e-3, 1e-3)),
        }));
        for m in [Model::puma560(), Model::akb(), loaded] {
            let Twists::Axes(k) = m.twists else {
                panic!("the built-in sets' twists are quarter turns");
            };
            for t in 0..20 {
                let t = t as f64;
                let q = JointVector::from_fn(|i, _| (0.7 * t + 1.3 * i as f64).sin() * 2.5);
                let qd = JointVector::from_fn(|i, _| (0.3 * t - 0.9 * i as f64).cos() * 1.5);
                let u = JointVector::from_fn(|i, _| (1.1 * t + 0.4 * i as f64).sin() * 30.0);
                let baseline = crate::isa::run_baseline(|| {
                    let c = m.chain(&k, &q);
                    (
                        m.rnea_on(&c, &qd, &u, &m.gravity),
                        m.inertia_on(&c),
                        m.gravity_on(&c),
                        m.forward_dynamics_on(&c, &qd, &u).unwrap(),
                    )
                });
                assert_eq!(baseline.0, m.rnea(&q, &qd, &u));
                assert_eq!(baseline.1, m.inertia(&q));
                assert_eq!(baseline.2, m.gravity(&q));
                assert_eq!(baseline.3, m.forward_dynamics(&q, &qd, &u).unwrap());
            }
        }
    }

    #[test]
    fn friction_sign_and_levels() {
        let m = Model::puma560();
        let qd = JointVector::new(1.0, -1.0, 0.0, 1.0, -1.0, 0.0);
        let f = m.friction(&qd);
        // Joint 1: B G^2 + Tc+ |G| = 1.48e-3 * 62.6111^2 + 0.395 * 62.6111.
        let g1: f64 = 62.6111;
        assert!((f[0] - (1.48e-3 * g1 * g1 + 0.395 * g1)).abs() < 1e-9);
        // Joint 2 moving backwards: -(B G^2) + Tc- |G| (Tc- is negative).
        let g2: f64 = 107.815;
        assert!((f[1] - (-0.817e-3 * g2 * g2 - 0.071 * g2)).abs() < 1e-9);
        assert_eq!(f[2], 0.0);
    }
}
