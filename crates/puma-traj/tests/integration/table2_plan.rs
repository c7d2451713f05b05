//! The seed paper's Table 2 planned with the Table 2 task frame (TABLE2.md): every knot
//! reachable within the joint limits, Ready back to qr, the knots on TABLE2.md's "ldn" branch,
//! and the interpolation doing what the paper says (cubic per joint matching positions and
//! velocities at both ends) plus the spline and quintic options.

#![allow(clippy::needless_range_loop)]

use std::path::PathBuf;

use nalgebra::Vector6;
use puma_model::{poses, Config, JointVector, Model, N_JOINTS};
use puma_traj::knots::{
    CartesianKnot, EndVelocity, Interpolation, JointKnot, Knot, KnotAcceleration, KnotFile,
    UnspecifiedVelocity,
};
use puma_traj::plan::{plan, ConfigPolicy, PlanError, PlanOptions, VelocitySource};
use puma_traj::task_frame::TaskFrame;
use puma_traj::Trajectory;

fn example(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
}

/// TABLE2.md, "Chosen interpretation: joint values (val_task_rot90, L = 0, one branch 'ldn'
/// for t = 4, 7, 11)", q in degrees to 2 decimals.
const TABLE2_LDN_DEG: [[f64; 6]; 4] = [
    [0.00, 90.00, -90.00, 0.00, 0.00, -0.00],
    [-51.56, 198.45, -183.41, 81.45, -45.27, 66.29],
    [59.47, 167.16, -138.82, -74.24, -64.14, -1.84],
    [15.41, 116.06, -136.44, -16.38, -70.38, 5.64],
];

#[test]
fn table2_with_the_akb_set_is_the_same_motion_of_the_arm() {
    // Planned with the paper's own AKB model, Table 2 must be the same trajectory of the arm:
    // the knots, mapped to the reference convention, are TABLE2.md's ldn angles to within what
    // the AKB forearm (1.3 mm longer at 0.43-0.86 m from the joints) and shoulder offset
    // (0.05 mm) move them: 0.25 deg (0.11 deg at most on this plan).
    let model = Model::akb();
    let p = plan(&model, &KnotFile::table2(), &PlanOptions::default()).unwrap();
    assert!(p.config_changes.is_empty(), "{:?}", p.config_changes);
    assert!(
        (p.knots[0].q - model.named_pose(puma_model::NamedPose::Ready)).amax() < 1e-12,
        "{}",
        p.knots[0].q
    );
    let mut worst: f64 = 0.0;
    for (k, knot) in p.knots.iter().enumerate() {
        assert!(model.within_limits(&knot.q, 0.0), "knot {k}: {}", knot.q);
        let q_ref = model.to_reference(&knot.q);
        for j in 0..N_JOINTS {
            let d = q_ref[j].to_degrees() - TABLE2_LDN_DEG[k][j];
            worst = worst.max(d.abs());
            assert!(d.abs() <= 0.25, "knot {k} joint {}: {d} deg", j + 1);
        }
    }
    // The difference is the geometry's, not zero: the test would not see a mapping error of
    // less than that, but a wrong frame or offset moves knots by degrees to half turns.
    assert!(worst > 0.005, "{worst}");
    let ldn: Config = "ldn".parse().unwrap();
    for k in 1..4 {
        assert_eq!(p.knots[k].config, ldn, "knot {k}");
    }
}

#[test]
fn table2_knots_are_reachable_ready_is_qr_and_branch_is_ldn() {
    let model = Model::puma560();
    let file = KnotFile::from_path(&example("table2.toml")).unwrap();
    let p = plan(&model, &file, &PlanOptions::default()).unwrap();
    assert_eq!(p.knots.len(), 4);
    assert!(p.config_changes.is_empty(), "{:?}", p.config_changes);
    // Ready maps back to qr exactly (to rounding).
    assert!(
        (p.knots[0].q - poses::ready()).amax() < 1e-12,
        "{}",
        p.knots[0].q
    );
    // Ready is singular (shoulder, elbow, wrist): sigma_min ~ 0.
    assert!(p.knots[0].sigma_min_m < 1e-9);
    let frame = TaskFrame::table2(&model);
    for (k, knot) in p.knots.iter().enumerate() {
        assert!(
            model.within_limits(&knot.q, 0.0),
            "knot {k} outside limits: {}",
            knot.q
        );
        // FK of the planned joint angles is the knot's pose.
        let Knot::Cartesian(c) = file.knots[k] else {
            panic!()
        };
        let err = (model.fk(&knot.q).to_homogeneous() - frame.pose_of(&c).to_homogeneous())
            .abs()
            .max();
        assert!(err < 1e-12, "knot {k}: pose error {err}");
        // TABLE2.md's ldn table, within 0.01 deg (the table has 2 decimals: rounding <= 0.005).
        for j in 0..N_JOINTS {
            let d = knot.q[j].to_degrees() - TABLE2_LDN_DEG[k][j];
            assert!(d.abs() <= 0.01, "knot {k} joint {}: {d} deg", j + 1);
        }
    }
    let ldn: Config = "ldn".parse().unwrap();
    for k in 1..4 {
        assert_eq!(p.knots[k].config, ldn, "knot {k}");
    }
    // Ends at rest, interior by the spline.
    assert_eq!(p.knots[0].velocity_source, VelocitySource::Rest);
    assert_eq!(p.knots[1].velocity_source, VelocitySource::Spline);
    assert_eq!(p.knots[3].qd, JointVector::zeros());
}

#[test]
fn cubic_matches_positions_and_velocities_at_both_ends_and_acceleration_is_continuous() {
    let model = Model::puma560();
    let p = plan(&model, &KnotFile::table2(), &PlanOptions::default()).unwrap();
    let tr = &p.trajectory;
    assert_eq!(tr.duration_s(), 11.0);
    let eps = 1e-9;
    for (k, knot) in p.knots.iter().enumerate() {
        for t in [knot.t_s - eps, knot.t_s + eps] {
            if !(0.0..=11.0).contains(&t) {
                continue;
            }
            let s = tr.sample(t);
            assert!((s.q - knot.q).amax() < 1e-7, "knot {k} q");
            assert!((s.qd - knot.qd).amax() < 1e-7, "knot {k} qd");
        }
        // Spline: acceleration continuous at the interior knots.
        if k > 0 && k < 3 {
            let l = tr.sample(knot.t_s - eps).qdd;
            let r = tr.sample(knot.t_s + eps).qdd;
            assert!((l - r).amax() < 1e-6, "knot {k}: {l} vs {r}");
        }
    }
    // Cubic: the second derivative is linear in each segment, the third constant.
    let h = 1e-4;
    for t in [0.5, 2.0, 5.0, 9.0] {
        let j1 = (tr.sample(t + h).qdd - tr.sample(t - h).qdd) / (2.0 * h);
        let j2 = (tr.sample(t + 2.0 * h).qdd - tr.sample(t).qdd) / (2.0 * h);
        assert!((j1 - j2).amax() < 1e-6);
        // Derivatives agree with finite differences.
        let fd = (tr.sample(t + h).q - tr.sample(t - h).q) / (2.0 * h);
        assert!((fd - tr.sample(t).qd).amax() < 1e-6);
    }
    // Beyond the end: final knot at rest; before the start: the start.
    let end = tr.sample(20.0);
    assert_eq!(end.q, p.knots[3].q);
    assert_eq!(end.qd, JointVector::zeros());
    assert!((tr.sample(-1.0).q - poses::ready()).amax() < 1e-12);
    assert!((tr.sample(f64::NAN).q - poses::ready()).amax() < 1e-12);
}

#[test]
fn zero_rule_stops_at_every_knot_and_quintic_matches_accelerations() {
    let model = Model::puma560();
    let mut file = KnotFile::table2();
    file.unspecified_velocity = UnspecifiedVelocity::Zero;
    let p = plan(&model, &file, &PlanOptions::default()).unwrap();
    for k in &p.knots {
        assert_eq!(k.qd, JointVector::zeros());
    }

    for acc in [KnotAcceleration::Zero, KnotAcceleration::Spline] {
        let mut file = KnotFile::table2();
        file.interpolation = Interpolation::Quintic;
        file.knot_acceleration = acc;
        let p = plan(&model, &file, &PlanOptions::default()).unwrap();
        let tr = &p.trajectory;
        let eps = 1e-9;
        for (k, knot) in p.knots.iter().enumerate() {
            for t in [knot.t_s - eps, knot.t_s + eps] {
                if !(0.0..11.0).contains(&t) {
                    continue;
                }
                let s = tr.sample(t);
                assert!((s.q - knot.q).amax() < 1e-7, "{acc:?} knot {k}");
                assert!((s.qd - knot.qd).amax() < 1e-7, "{acc:?} knot {k}");
                assert!((s.qdd - knot.qdd).amax() < 1e-6, "{acc:?} knot {k}");
            }
            if acc == KnotAcceleration::Zero || k == 0 || k == 3 {
                assert_eq!(knot.qdd, JointVector::zeros(), "{acc:?} knot {k}");
            }
        }
        // Starts and ends with zero acceleration (no step from the hold).
        assert!(tr.sample(0.0).qdd.amax() < 1e-12);
    }
}

#[test]
fn natural_ends_have_zero_acceleration() {
    let model = Model::puma560();
    let mut file = KnotFile::table2();
    file.end_velocity = EndVelocity::Natural;
    let p = plan(&model, &file, &PlanOptions::default()).unwrap();
    assert_eq!(p.knots[0].velocity_source, VelocitySource::Natural);
    assert!(p.trajectory.sample(0.0).qdd.amax() < 1e-9);
    assert!(p.trajectory.sample(11.0 - 1e-12).qdd.amax() < 1e-6);
    assert!(p.knots[0].qd.amax() > 1e-3);
}

#[test]
fn cartesian_knot_velocity_goes_through_the_inverse_jacobian() {
    let model = Model::puma560();
    let mut file = KnotFile::table2();
    // Knot at t = 4 s: 0.1 m/s along task x, 0.2 rad/s about task z.
    let twist_task = [0.1, 0.0, 0.0, 0.0, 0.0, 0.2];
    if let Knot::Cartesian(c) = &mut file.knots[1] {
        c.velocity = Some(twist_task);
    }
    // Ready (wrist-singular): a velocity there is damped, finite.
    if let Knot::Cartesian(c) = &mut file.knots[0] {
        c.velocity = Some([0.0, 0.0, -0.05, 0.0, 0.0, 0.1]);
    }
    let p = plan(&model, &file, &PlanOptions::default()).unwrap();
    let k1 = &p.knots[1];
    assert_eq!(k1.velocity_source, VelocitySource::Given);
    let sol = k1.diffik.unwrap();
    assert_eq!(sol.damping, 0.0, "knot 1 is well conditioned");
    let frame = TaskFrame::table2(&model);
    let twist_base = frame.twist_to_base(&Vector6::from(twist_task));
    assert!((model.jacobian(&k1.q) * k1.qd - twist_base).norm() < 1e-12);
    let k0 = &p.knots[0];
    let sol0 = k0.diffik.unwrap();
    assert!(sol0.damping > 0.0 && k0.qd.iter().all(|v| v.is_finite()));
    assert!(k0.qd.amax() < 10.0, "damped: {}", k0.qd);
    // The trajectory starts with that joint velocity.
    assert!((p.trajectory.sample(0.0).qd - k0.qd).amax() < 1e-12);
}

fn two_joint_knots(q0: [f64; 6], q1: [f64; 6]) -> KnotFile {
    KnotFile {
        knots: vec![
            Knot::Joint(JointKnot {
                t_s: 0.0,
                q_rad: q0,
                qd: None,
            }),
            Knot::Joint(JointKnot {
                t_s: 2.0,
                q_rad: q1,
                qd: None,
            }),
        ],
        ..KnotFile::table2()
    }
}

#[test]
fn configuration_changes_are_reported_or_refused() {
    let model = Model::puma560();
    // A joint knot in 'ruf' (qn) then one with the wrist flipped (q5 < 0 -> 'run').
    let qn = poses::nominal();
    let mut q1 = qn;
    q1[4] = -0.6;
    let file = two_joint_knots(qn.into(), q1.into());
    let p = plan(&model, &file, &PlanOptions::default()).unwrap();
    assert_eq!(p.config_changes.len(), 1);
    assert_eq!(p.config_changes[0].knot, 1);
    assert_eq!(p.config_changes[0].from.to_string(), "ruf");
    assert_eq!(p.config_changes[0].to.to_string(), "run");
    let strict = PlanOptions {
        config_policy: ConfigPolicy::Forbid,
        ..PlanOptions::default()
    };
    let e = plan(&model, &file, &strict).unwrap_err();
    assert!(
        matches!(e, PlanError::ConfigChangeForbidden { knot: 1, .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("knot 1") && e.to_string().contains("ruf"),
        "{e}"
    );

    // Cartesian: from qn ('ruf'), a knot whose 'ruf' solution would need q4 = 180 deg (beyond
    // its 170 deg limit) keeps arm and elbow and flips the wrist only, and says so.
    let pose_n = model.fk(&qn);
    let mut q_far = qn;
    q_far[3] = 0.0;
    q_far[4] = -1.2; // 'run'; the 'ruf' twin is q4 = 180, q5 = 1.2, q6 = 180 deg
    let pose_far = model.fk(&q_far);
    let knot = |t_s: f64, pose: &puma_model::Pose| {
        let r = pose.rotation;
        Knot::Cartesian(CartesianKnot {
            t_s,
            position_m: pose.translation.vector.into(),
            oat_deg: puma_traj::oat::rotation_to_oat(&r),
            velocity: None,
        })
    };
    let file = KnotFile {
        frame: puma_traj::knots::FrameChoice::Base,
        knots: vec![knot(0.0, &pose_n), knot(2.0, &pose_far)],
        ..KnotFile::table2()
    };
    let opts = PlanOptions {
        start_q: Some(qn),
        ..PlanOptions::default()
    };
    let p = plan(&model, &file, &opts).unwrap();
    assert_eq!(p.knots[0].config.to_string(), "ruf");
    assert_eq!(p.knots[1].config.to_string(), "run", "{:?}", p.knots[1]);
    assert!((p.knots[1].q - q_far).amax() < 1e-9);
    assert_eq!(p.config_changes.len(), 1);
    assert_eq!(p.config_changes[0].knot, 1);
    assert_eq!(p.config_changes[0].to.to_string(), "run");
}

#[test]
fn unreachable_and_out_of_limit_knots_are_named() {
    let model = Model::puma560();
    let mut file = KnotFile::table2();
    if let Knot::Cartesian(c) = &mut file.knots[2] {
        c.position_m = [2.0, 0.0, 0.5];
    }
    let e = plan(&model, &file, &PlanOptions::default()).unwrap_err();
    assert!(matches!(e, PlanError::Unreachable { knot: 2, .. }), "{e}");
    assert!(
        e.to_string().contains("knot 2") && e.to_string().contains("reach"),
        "{e}"
    );

    let mut q1 = poses::nominal();
    q1[1] = 4.0; // > 225 deg
    let file = two_joint_knots(poses::nominal().into(), q1.into());
    let e = plan(&model, &file, &PlanOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            PlanError::JointKnotOutsideLimits {
                knot: 1,
                joint: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("225"), "{e}");

    let bad = PlanOptions {
        start_q: Some(JointVector::repeat(f64::NAN)),
        ..PlanOptions::default()
    };
    assert!(matches!(
        plan(&model, &KnotFile::table2(), &bad),
        Err(PlanError::BadStart { index: 0, .. })
    ));
    // An invalid file built in code is refused by plan too.
    let mut file = KnotFile::table2();
    file.knots.truncate(1);
    assert!(matches!(
        plan(&model, &file, &PlanOptions::default()),
        Err(PlanError::Knots(_))
    ));
}
