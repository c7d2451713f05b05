//! Property-level consistency of the model: every identity is checked against an independent
//! computation (finite differences, a different algorithm, energy), on random states.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use proptest::prelude::*;
use puma_model::{JointVector, Model, Pose, N_JOINTS};

fn both_models() -> [Model; 2] {
    [Model::puma560(), Model::akb()]
}

/// Random joint vector within the limits of `model`, from unit-interval samples.
fn within_limits(model: &Model, unit: &[f64; 6]) -> JointVector {
    JointVector::from_fn(|i, _| {
        let lo = model.lower_limits()[i];
        let hi = model.upper_limits()[i];
        lo + (hi - lo) * unit[i]
    })
}

fn unit6() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(0.0..1.0f64)
}

fn vec6(range: f64) -> impl Strategy<Value = JointVector> {
    prop::array::uniform6(-range..range).prop_map(JointVector::from)
}

/// Rotation vector of a small rotation matrix: vee((R - R^T) / 2), exact to O(angle^3), which
/// keeps full precision for the 1e-6 rad steps used here (an acos-based log would not).
fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5
}

fn pose_error(a: &Pose, b: &Pose) -> f64 {
    (a.to_homogeneous() - b.to_homogeneous()).abs().max()
}

fn angle_distance(a: &JointVector, b: &JointVector) -> f64 {
    (0..N_JOINTS)
        .map(|i| puma_model::ik::wrap_angle(a[i] - b[i]).abs())
        .fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// FK of every IK branch reproduces the target, every branch's letters agree with the
    /// classification of its joint vector, and the original q is among the solutions.
    #[test]
    fn fk_of_every_ik_branch_is_the_target(u in unit6()) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let target = model.fk(&q);
            let sols = model.ik(&target).unwrap();
            prop_assert!(!sols.is_empty());
            for s in &sols {
                prop_assert!(pose_error(&model.fk(&s.q), &target) < 1e-9,
                    "{} branch {} misses by {}", model.params().name, s.config,
                    pose_error(&model.fk(&s.q), &target));
                prop_assert!(model.within_limits(&s.q, 0.0));
                if q[4].sin().abs() > 1e-6 {
                    prop_assert_eq!(model.configuration(&s.q), s.config);
                }
            }
            if q[4].sin().abs() > 1e-6 {
                let own = model.configuration(&q);
                let same = sols.get(own).expect("own configuration is among the solutions");
                prop_assert!(angle_distance(&same.q, &q) < 1e-7, "{} vs {}", same.q, q);
                let nearest = model.ik_nearest(&target, &q).unwrap();
                prop_assert!((nearest.q - q).norm() < 1e-7);
            }
        }
    }

    /// The base-frame Jacobian equals central finite differences of FK.
    #[test]
    fn jacobian_matches_finite_differences(u in unit6()) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let j = model.jacobian(&q);
            let h = 1e-6;
            for i in 0..N_JOINTS {
                let mut qp = q;
                let mut qm = q;
                qp[i] += h;
                qm[i] -= h;
                let tp = model.fk(&qp);
                let tm = model.fk(&qm);
                let dp = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                let dr = rotation_vector(&(tp.rotation.matrix() * tm.rotation.matrix().transpose()))
                    / (2.0 * h);
                for k in 0..3 {
                    prop_assert!((j[(k, i)] - dp[k]).abs() < 1e-7, "J[{k},{i}]");
                    prop_assert!((j[(k + 3, i)] - dr[k]).abs() < 1e-7, "J[{},{i}]", k + 3);
                }
            }
            // Flange-frame Jacobian: the same twist seen in flange axes.
            let je = model.jacobian_flange(&q);
            let r = *model.fk(&q).rotation.matrix();
            let qd = JointVector::from_fn(|i, _| 0.1 * (i as f64 + 1.0));
            let tw0 = j * qd;
            let twe = je * qd;
            let lin = r * twe.fixed_rows::<3>(0);
            let ang = r * twe.fixed_rows::<3>(3);
            prop_assert!((lin - tw0.fixed_rows::<3>(0)).norm() < 1e-12);
            prop_assert!((ang - tw0.fixed_rows::<3>(3)).norm() < 1e-12);
        }
    }

    /// J_dot q_dot equals the finite difference of J along q_dot.
    #[test]
    fn jdot_qdot_matches_finite_differences(u in unit6(), qd in vec6(2.0)) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let h = 1e-6;
            let fd = (model.jacobian(&(q + qd * h)) - model.jacobian(&(q - qd * h))) / (2.0 * h) * qd;
            let analytic = model.jdot_qdot(&q, &qd);
            prop_assert!((fd - analytic).abs().max() < 1e-6, "{fd} vs {analytic}");
        }
    }

    /// RNEA(q, qd, qdd) = M qdd + C qd + g, with M from CRBA and C qd, g from RNEA variants.
    #[test]
    fn rnea_splits_into_inertia_coriolis_gravity(u in unit6(), qd in vec6(2.0), qdd in vec6(5.0)) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let lhs = model.rnea(&q, &qd, &qdd);
            let rhs = model.inertia(&q) * qdd + model.coriolis(&q, &qd) + model.gravity(&q);
            prop_assert!((lhs - rhs).abs().max() < 1e-10, "{lhs} vs {rhs}");
        }
    }

    /// CRBA's M is symmetric positive definite and its columns equal RNEA with unit
    /// accelerations (an independent algorithm).
    #[test]
    fn inertia_is_spd_and_matches_rnea_columns(u in unit6()) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let m = model.inertia(&q);
            prop_assert!((m - m.transpose()).abs().max() < 1e-14);
            prop_assert!(m.cholesky().is_some());
            let eig = m.symmetric_eigen().eigenvalues;
            prop_assert!(eig.min() > 0.0);
            let g = model.gravity(&q);
            for i in 0..N_JOINTS {
                let mut e = JointVector::zeros();
                e[i] = 1.0;
                let col = model.rnea(&q, &JointVector::zeros(), &e) - g;
                for k in 0..N_JOINTS {
                    prop_assert!((col[k] - m[(k, i)]).abs() < 1e-12);
                }
            }
        }
    }

    /// Forward dynamics inverts inverse dynamics.
    #[test]
    fn forward_dynamics_inverts_rnea(u in unit6(), qd in vec6(2.0), qdd in vec6(5.0)) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let tau = model.rnea(&q, &qd, &qdd);
            let back = model.forward_dynamics(&q, &qd, &tau).unwrap();
            prop_assert!((back - qdd).abs().max() < 1e-9, "{back} vs {qdd}");
        }
    }

    /// Gravity torque is the gradient of the potential energy.
    #[test]
    fn gravity_is_gradient_of_potential_energy(u in unit6()) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let g = model.gravity(&q);
            let h = 1e-6;
            for i in 0..N_JOINTS {
                let mut qp = q;
                let mut qm = q;
                qp[i] += h;
                qm[i] -= h;
                let grad = (model.potential_energy(&qp) - model.potential_energy(&qm)) / (2.0 * h);
                prop_assert!((grad - g[i]).abs() < 1e-6, "joint {i}: {grad} vs {}", g[i]);
            }
        }
    }

    /// Coriolis/centrifugal torque from Christoffel symbols of finite-differenced M:
    /// c = M_dot qd - 1/2 d/dq (qd^T M qd).
    #[test]
    fn coriolis_matches_christoffel_of_inertia(u in unit6(), qd in vec6(2.0)) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let h = 1e-6;
            let m_dot = (model.inertia(&(q + qd * h)) - model.inertia(&(q - qd * h))) / (2.0 * h);
            let mut c = m_dot * qd;
            for i in 0..N_JOINTS {
                let mut qp = q;
                let mut qm = q;
                qp[i] += h;
                qm[i] -= h;
                let dm: Matrix6<f64> = (model.inertia(&qp) - model.inertia(&qm)) / (2.0 * h);
                c[i] -= 0.5 * qd.dot(&(dm * qd));
            }
            let analytic = model.coriolis(&q, &qd);
            prop_assert!((c - analytic).abs().max() < 1e-6, "{c} vs {analytic}");
        }
    }

    /// Power balance of forward dynamics: d/dt (T + V) = tau . qd along the motion.
    #[test]
    fn forward_dynamics_power_balance(u in unit6(), qd in vec6(1.5), tau in vec6(10.0)) {
        for model in both_models() {
            let q = within_limits(&model, &u);
            let qdd = model.forward_dynamics(&q, &qd, &tau).unwrap();
            let h = 1e-5;
            let energy = |s: f64| {
                let qs = q + qd * s + qdd * (0.5 * s * s);
                let qds = qd + qdd * s;
                model.kinetic_energy(&qs, &qds) + model.potential_energy(&qs)
            };
            let de_dt = (energy(h) - energy(-h)) / (2.0 * h);
            let power = tau.dot(&qd);
            prop_assert!((de_dt - power).abs() < 1e-5 * (1.0 + power.abs()), "{de_dt} vs {power}");
        }
    }
}

/// Free motion with RK4: total energy stays constant (no friction, no torque).
#[test]
fn free_motion_conserves_energy() {
    let model = Model::puma560();
    let mut q = JointVector::new(0.3, 0.4, -2.0, 0.5, 0.6, 0.2);
    let mut qd = JointVector::new(0.5, -0.3, 0.4, 1.0, -0.8, 0.6);
    let energy =
        |q: &JointVector, qd: &JointVector| model.kinetic_energy(q, qd) + model.potential_energy(q);
    let e0 = energy(&q, &qd);
    let zero = JointVector::zeros();
    let accel = |q: &JointVector, qd: &JointVector| model.forward_dynamics(q, qd, &zero).unwrap();
    let dt = 1e-3;
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let k1v = accel(&q, &qd);
        let k1x = qd;
        let k2v = accel(&(q + k1x * (dt / 2.0)), &(qd + k1v * (dt / 2.0)));
        let k2x = qd + k1v * (dt / 2.0);
        let k3v = accel(&(q + k2x * (dt / 2.0)), &(qd + k2v * (dt / 2.0)));
        let k3x = qd + k2v * (dt / 2.0);
        let k4v = accel(&(q + k3x * dt), &(qd + k3v * dt));
        let k4x = qd + k3v * dt;
        q += (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (dt / 6.0);
        qd += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
        worst = worst.max((energy(&q, &qd) - e0).abs());
    }
    // The arm falls about half a metre in a second: |E| changes by tens of joules between
    // kinetic and potential, and RK4 at 1 ms keeps the sum within a microjoule.
    assert!(worst < 1e-6, "energy drift {worst} J");
    assert!(model.kinetic_energy(&q, &qd) > 1.0, "the arm did move");
}

/// Payload: adding a point mass at the flange adds exactly its weight times the lever arm to the
/// gravity torques, and the flange-frame placement is respected.
#[test]
fn payload_adds_its_weight() {
    let mut model = Model::puma560();
    let q = puma_model::poses::zero();
    let g0 = model.gravity(&q);
    let mass = 2.0;
    model.set_payload(Some(puma_model::Payload {
        mass_kg: mass,
        com_in_flange_m: Vector3::new(0.0, 0.0, 0.1),
        inertia_com_kg_m2: Matrix3::zeros(),
    }));
    let g1 = model.gravity(&q);
    // Independent: the extra torque is J_p(q)^T * (m * (-g)) for the linear Jacobian of the
    // payload point.
    let flange = model.fk(&q);
    let point = flange * nalgebra::Point3::new(0.0, 0.0, 0.1);
    let frames = model.joint_frames(&q);
    let weight = -model.gravity_acceleration() * mass;
    for i in 0..N_JOINTS {
        let z = frames.joints[i].rotation.matrix().column(2).into_owned();
        let lever = point.coords - frames.joints[i].translation.vector;
        let expected = z.cross(&lever).dot(&weight);
        assert!((g1[i] - g0[i] - expected).abs() < 1e-12, "joint {i}");
    }
    model.set_payload(None);
    assert!((model.gravity(&q) - g0).norm() == 0.0);
}

/// Motor inertia adds exactly Jm G^2 to the diagonal of M and nothing elsewhere.
#[test]
fn motor_inertia_is_diagonal_armature() {
    let mut model = Model::puma560();
    let q = JointVector::new(0.1, 0.2, -1.0, 0.3, 0.4, 0.5);
    let with = model.inertia(&q);
    model.set_motor_inertia(false);
    let without = model.inertia(&q);
    let diff = with - without;
    let expected = [
        0.784029968642,
        2.324814845,
        0.576873331938,
        0.19079062612368,
        0.170706291657,
        0.194064505668,
    ];
    for i in 0..6 {
        for k in 0..6 {
            let e = if i == k { expected[i] } else { 0.0 };
            assert!((diff[(i, k)] - e).abs() < 1e-12);
        }
    }
}

/// Damped least squares never exceeds the exact solution's norm and reaches it away from
/// singularities.
#[test]
fn twist_to_joint_velocity_round_trip() {
    let model = Model::puma560();
    let q = puma_model::poses::nominal();
    let twist = Vector6::new(0.1, -0.05, 0.02, 0.1, 0.2, -0.1);
    let sol = model.joint_velocities(&q, &twist, puma_model::TwistFrame::Base, Default::default());
    assert!((model.jacobian(&q) * sol.qd - twist).norm() < 1e-12);
    let sol_e = model.joint_velocities(
        &q,
        &(model.jacobian_flange(&q) * sol.qd),
        puma_model::TwistFrame::Flange,
        Default::default(),
    );
    assert!((sol_e.qd - sol.qd).norm() < 1e-10);
}

/// Base and tool transforms: FK becomes `base * T * tool`, the Jacobian refers to the tool
/// point in world axes, and IK inverts the composed chain.
#[test]
fn base_and_tool_transforms_compose() {
    use nalgebra::{Rotation3, Translation3};
    let plain = Model::puma560();
    let mut model = Model::puma560();
    let base = Pose::from_parts(
        Translation3::new(0.5, -0.2, 0.1),
        Rotation3::from_euler_angles(0.1, -0.2, 0.7),
    );
    let tool = Pose::from_parts(
        Translation3::new(0.0, 0.02, 0.15),
        Rotation3::from_euler_angles(0.0, 0.3, 0.0),
    );
    model.set_base(base);
    model.set_tool(tool);
    let q = JointVector::new(0.4, 0.9, -2.1, 0.5, 0.7, -0.3);
    let expected = base * plain.fk(&q) * tool;
    assert!(pose_error(&model.fk(&q), &expected) < 1e-14);
    // Jacobian = finite differences of the composed FK (tool point, world axes).
    let j = model.jacobian(&q);
    let h = 1e-6;
    for i in 0..N_JOINTS {
        let mut qp = q;
        let mut qm = q;
        qp[i] += h;
        qm[i] -= h;
        let dp = (model.fk(&qp).translation.vector - model.fk(&qm).translation.vector) / (2.0 * h);
        for k in 0..3 {
            assert!((j[(k, i)] - dp[k]).abs() < 1e-7);
        }
    }
    let sols = model.ik(&expected).unwrap();
    assert!(!sols.is_empty());
    for s in &sols {
        assert!(
            pose_error(&model.fk(&s.q), &expected) < 1e-9,
            "{}",
            s.config
        );
    }
    assert!(angle_distance(&model.ik_nearest(&expected, &q).unwrap().q, &q) < 1e-9);
    // Gravity is given in the world: tilting the base changes joint 1's gravity torque from 0.
    assert!(plain.gravity(&q)[0].abs() < 1e-12);
    assert!(model.gravity(&q)[0].abs() > 1e-3);
}
