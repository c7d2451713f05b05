//! Forward dynamics by the articulated-body algorithm (Featherstone, *Rigid Body Dynamics
//! Algorithms*, 2008, ch. 7, table 7.1): `qdd` from `(q, qd, tau)` in three passes over the
//! chain, O(n), without forming or factorising the inertia matrix.
//!
//! Spatial vectors are kept as their two 3-vectors in each joint frame, motion as (angular,
//! linear velocity of the frame's origin) and force as (moment about the origin, force); an
//! articulated inertia as its three blocks `[[A, B], [B^T, C]]` (A and C symmetric). Joint i
//! turns about its frame's z axis, so its motion subspace `S` is `(e_z, 0)`: `I S` is a column
//! of the blocks and `S^T f` a component, with no multiplication. The rotor armature `Jm G^2`
//! adds to the joint's own `D = S^T I^A S`, as a rotor spinning with the joint does.

use nalgebra::{Matrix3, Vector3};

use crate::dynamics::Chain;
use crate::isa::fastest;
use crate::model::Model;
use crate::placement::{AxisRotation, Twists};
use crate::{JointVector, N_JOINTS};

/// `v^` such that `v^ w = v x w`.
#[inline(always)]
fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `v^ M`: every column of `M` crossed with `v` (six multiplications a column, where a
/// product with the skew matrix `v^` would spend nine).
#[inline(always)]
fn cross_columns(v: &Vector3<f64>, m: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_columns(&[
        v.cross(&m.column(0).into_owned()),
        v.cross(&m.column(1).into_owned()),
        v.cross(&m.column(2).into_owned()),
    ])
}

/// An articulated (or rigid) body's spatial inertia about its frame's origin.
#[derive(Clone, Copy)]
struct Articulated {
    /// Angular-angular block (symmetric).
    a: Matrix3<f64>,
    /// Angular-linear block.
    b: Matrix3<f64>,
    /// Linear-linear block (symmetric).
    c: Matrix3<f64>,
}

impl Model {
    /// Forward dynamics `qdd = M^-1 (tau - C(q, qd) qd - g(q))` by the articulated-body
    /// algorithm, rotor armature included if enabled, no friction (rad/s^2).
    #[inline]
    pub fn forward_dynamics_aba(
        &self,
        q: &JointVector,
        qd: &JointVector,
        tau: &JointVector,
    ) -> JointVector {
        fastest!(match &self.twists {
            Twists::Axes(k) => self.aba_on(&self.chain(k, q), qd, tau),
            Twists::General(k) => self.aba_on(&self.chain(k, q), qd, tau),
        })
    }

    #[inline(always)]
    fn aba_on<K: AxisRotation>(
        &self,
        chain: &Chain<'_, K>,
        qd: &JointVector,
        tau: &JointVector,
    ) -> JointVector {
        let step = &chain.rotation;
        let ez = Vector3::z();

        // Pass 1, outward: each body's velocity, its velocity-product acceleration c and its
        // bias force p = v x* (I v); the articulated inertias start as the rigid bodies'.
        let mut inertia = [Articulated {
            a: Matrix3::zeros(),
            b: Matrix3::zeros(),
            c: Matrix3::zeros(),
        }; N_JOINTS];
        let mut bias_n = [Vector3::zeros(); N_JOINTS];
        let mut bias_f = [Vector3::zeros(); N_JOINTS];
        let mut c_angular = [Vector3::zeros(); N_JOINTS];
        let mut c_linear = [Vector3::zeros(); N_JOINTS];
        let mut omega = Vector3::zeros();
        let mut velocity = Vector3::zeros();
        for i in 0..N_JOINTS {
            // The base does not move: joint 1's origin has no velocity to carry.
            let carried = if i == 0 {
                Vector3::zeros()
            } else {
                velocity + omega.cross(chain.origin(i))
            };
            velocity = step[i].rotate_back(&carried);
            omega = step[i].rotate_back(&omega) + ez * qd[i];
            let turn = ez * qd[i];
            c_angular[i] = omega.cross(&turn);
            c_linear[i] = velocity.cross(&turn);

            let body = &self.bodies[i];
            let m = body.mass_kg;
            let h = &self.first_moments[i];
            let rigid = Articulated {
                a: self.inertias_about_origin[i].matrix(),
                b: hat(h),
                c: Matrix3::identity() * m,
            };
            // I v: the moment about the origin and the force of the body's momentum.
            let momentum_n = rigid.a * omega + h.cross(&velocity);
            let momentum_f = velocity * m - h.cross(&omega);
            bias_n[i] = omega.cross(&momentum_n) + velocity.cross(&momentum_f);
            bias_f[i] = omega.cross(&momentum_f);
            inertia[i] = rigid;
        }

        // Pass 2, inward: each joint's articulated inertia and bias, what the joint cannot
        // take passed to its parent.
        let mut u_angular = [Vector3::zeros(); N_JOINTS];
        let mut u_linear = [Vector3::zeros(); N_JOINTS];
        let mut d = [0.0; N_JOINTS];
        let mut u = [0.0; N_JOINTS];
        for i in (0..N_JOINTS).rev() {
            let ia = inertia[i];
            // U = I^A S, D = S^T U + armature, u = tau - S^T p^A.
            let ua = ia.a.column(2).into_owned();
            let ul = ia.b.row(2).transpose();
            d[i] = ua.z + self.armature[i];
            u[i] = tau[i] - bias_n[i].z;
            u_angular[i] = ua;
            u_linear[i] = ul;
            if i == 0 {
                break;
            }
            let inv_d = 1.0 / d[i];
            let (ua_d, ul_d) = (ua * inv_d, ul * inv_d);
            let a = ia.a - ua_d * ua.transpose();
            let b = ia.b - ua_d * ul.transpose();
            let c = ia.c - ul_d * ul.transpose();
            let gain = u[i] * inv_d;
            let pn = bias_n[i] + a * c_angular[i] + b * c_linear[i] + ua * gain;
            let pf = bias_f[i] + b.tr_mul(&c_angular[i]) + c * c_linear[i] + ul * gain;
            // Into the parent's frame: rotate every block, then move the origin by p,
            // A += p^ B^T - B p^ - p^ C p^, B += p^ C (with B p^ = -(p^ B^T)^T and
            // (p^ C) p^ = -(p^ (p^ C)^T)^T: crosses, no skew-matrix products).
            let s = &step[i];
            let p = *chain.origin(i);
            let ar = s.rotate_symmetric(&a);
            let br = s.rotate_matrix(&b);
            let cr = s.rotate_symmetric(&c);
            let pbt = cross_columns(&p, &br.transpose());
            let pc = cross_columns(&p, &cr);
            let pcp = -cross_columns(&p, &pc.transpose()).transpose();
            let parent = &mut inertia[i - 1];
            parent.a += ar + pbt + pbt.transpose() - pcp;
            parent.b += br + pc;
            parent.c += cr;
            let f = s.rotate(&pf);
            bias_f[i - 1] += f;
            bias_n[i - 1] += s.rotate(&pn) + p.cross(&f);
        }

        // Pass 3, outward: accelerations from the base's (gravity as an upward acceleration of
        // the base, in the axes joint 1 turns in), each joint's from what its body takes.
        let mut qdd = JointVector::zeros();
        let mut alpha = Vector3::zeros();
        let mut accel = -self.in_first_placement(&self.gravity);
        for i in 0..N_JOINTS {
            let carried = if i == 0 {
                accel
            } else {
                accel + alpha.cross(chain.origin(i))
            };
            accel = step[i].rotate_back(&carried) + c_linear[i];
            alpha = step[i].rotate_back(&alpha) + c_angular[i];
            qdd[i] = (u[i] - u_angular[i].dot(&alpha) - u_linear[i].dot(&accel)) / d[i];
            alpha.z += qdd[i];
        }
        qdd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Payload;

    fn states() -> Vec<(JointVector, JointVector, JointVector)> {
        // A small deterministic spread of postures, speeds and torques.
        (0..40)
            .map(|k| {
                let t = k as f64;
                (
                    JointVector::from_fn(|i, _| (0.7 * t + 1.3 * i as f64).sin() * 2.0),
                    JointVector::from_fn(|i, _| (0.3 * t - 0.9 * i as f64).cos() * 1.5),
                    JointVector::from_fn(|i, _| (1.1 * t + 0.4 * i as f64).sin() * 40.0),
                )
            })
            .collect()
    }

    /// Both forward dynamics, the articulated-body algorithm and the inertia matrix's LDL^T
    /// solve, against the reference: the inertia matrix and the bias torques each computed on
    /// their own and solved by nalgebra's Cholesky; and against inverse dynamics,
    /// `rnea(q, qd, qdd(q, qd, tau)) = tau`.
    #[test]
    fn both_forward_dynamics_agree_with_the_inertia_matrix_and_inverse_dynamics() {
        let mut loaded = Model::puma560();
        loaded.set_payload(Some(Payload {
            mass_kg: 1.5,
            com_in_flange_m: Vector3::new(0.02, -0.01, 0.08),
            inertia_com_kg_m2: Matrix3::from_diagonal(&Vector3::new(2e-3, 3e-3, 1e-3)),
        }));
        let mut no_rotors = Model::akb();
        no_rotors.set_motor_inertia(false);
        for model in [Model::puma560(), Model::akb(), loaded, no_rotors] {
            for (q, qd, tau) in states() {
                let bias = model.rnea(&q, &qd, &JointVector::zeros());
                let reference = model.inertia(&q).cholesky().unwrap().solve(&(tau - bias));
                let scale = reference.amax().max(1.0);
                let aba = model.forward_dynamics_aba(&q, &qd, &tau);
                // The same bits as compiled for the baseline (see `crate::isa`).
                let Twists::Axes(k) = model.twists else {
                    panic!("the built-in sets' twists are quarter turns");
                };
                let baseline =
                    crate::isa::run_baseline(|| model.aba_on(&model.chain(&k, &q), &qd, &tau));
                assert_eq!(aba, baseline);
                let ldlt = model.forward_dynamics(&q, &qd, &tau).unwrap();
                for qdd in [aba, ldlt] {
                    assert!(
                        (qdd - reference).amax() < 1e-9 * scale,
                        "{}: {qdd} against {reference}",
                        model.params().name
                    );
                    let back = model.rnea(&q, &qd, &qdd);
                    assert!(
                        (back - tau).amax() < 1e-9 * tau.amax().max(1.0),
                        "{back} {tau}"
                    );
                }
            }
        }
    }
}
