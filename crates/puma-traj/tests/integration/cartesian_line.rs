//! Cartesian straight-line mode (`puma_traj::cartesian`): the flange on the line between the
//! knot positions with slerped orientation, q and qd consistent, unreachable lines and joint
//! knots refused, and the seed paper's Table 2 in line mode.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use puma_model::{poses, IkError, JointVector, Model, Pose, N_JOINTS};
use puma_traj::cartesian::{plan_cartesian_line, CartesianLineError, SampledTrajectory};
use puma_traj::knots::{CartesianKnot, FrameChoice, JointKnot, Knot, KnotFile};
use puma_traj::oat::rotation_to_oat;
use puma_traj::plan::{plan, PlanOptions};
use puma_traj::Trajectory;

const DT: f64 = 1e-3;

fn knot(t_s: f64, pose: &Pose) -> Knot {
    Knot::Cartesian(CartesianKnot {
        t_s,
        position_m: pose.translation.vector.into(),
        oat_deg: rotation_to_oat(&pose.rotation),
        velocity: None,
    })
}

fn base_file(knots: Vec<Knot>) -> KnotFile {
    let mut f = KnotFile::table2();
    f.frame = FrameChoice::Base;
    f.knots = knots;
    f
}

fn nominal_options() -> PlanOptions {
    PlanOptions {
        start_q: Some(poses::nominal()),
        ..PlanOptions::default()
    }
}

/// The knots' base-frame poses as the planner sees them.
fn knot_poses(model: &Model, file: &KnotFile) -> Vec<Pose> {
    let frame = file.frame.resolve(model);
    file.knots
        .iter()
        .map(|k| match k {
            Knot::Cartesian(c) => frame.pose_of(c),
            Knot::Joint(_) => panic!("joint knot"),
        })
        .collect()
}

fn quintic(u: f64) -> f64 {
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

fn rotation_angle(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    // Through the quaternion: Rotation3::angle's acos gives NaN for rounding just above 1.
    UnitQuaternion::from_rotation_matrix(&(a.inverse() * b)).angle()
}

/// Two reachable poses 0.2 m apart near the nominal pose qn, the second also turned 25 deg.
fn two_knot_file(model: &Model) -> KnotFile {
    let p0 = model.fk(&poses::nominal());
    let dir = Vector3::new(-1.0, 1.0, 1.0).normalize();
    let turn = Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(Vector3::new(1.0, 2.0, -0.5)),
        25f64.to_radians(),
    );
    let p1 = Pose::from_parts(
        nalgebra::Translation3::from(p0.translation.vector + 0.2 * dir),
        turn * p0.rotation,
    );
    base_file(vec![knot(0.0, &p0), knot(2.0, &p1)])
}

fn samples_fk_on_line_and_slerp(model: &Model, file: &KnotFile, traj: &SampledTrajectory) {
    let poses = knot_poses(model, file);
    let times = traj.knot_times_s();
    for s in traj.samples() {
        let (a, b) = (&poses[s.segment], &poses[s.segment + 1]);
        let u = (s.t_s - times[s.segment]) / (times[s.segment + 1] - times[s.segment]);
        let sv = quintic(u);
        let got = model.fk(&s.q);
        let (pa, pb) = (a.translation.vector, b.translation.vector);
        // Distance from the line through the two knot positions, and from the scheduled point.
        let d = (pb - pa).normalize();
        let off = got.translation.vector - pa;
        let line_dist = (off - d * off.dot(&d)).norm();
        assert!(
            line_dist < 1e-6,
            "t = {}: {line_dist:e} m off the line",
            s.t_s
        );
        let want_p = pa + sv * (pb - pa);
        assert!(
            (got.translation.vector - want_p).norm() < 1e-6,
            "t = {}",
            s.t_s
        );
        // Orientation against nalgebra's own slerp.
        let qa = UnitQuaternion::from_rotation_matrix(&a.rotation);
        let qb = UnitQuaternion::from_rotation_matrix(&b.rotation);
        let want_r = qa.slerp(&qb, sv).to_rotation_matrix();
        let e = rotation_angle(&want_r, &got.rotation);
        assert!(
            e < 1e-6,
            "t = {}: orientation {e:e} rad from the slerp",
            s.t_s
        );
    }
}

fn pose_error(a: &Pose, b: &Pose) -> f64 {
    (a.translation.vector - b.translation.vector).norm() + rotation_angle(&a.rotation, &b.rotation)
}

#[test]
fn two_knot_line_follows_line_and_slerp_with_consistent_q_qd() {
    let model = Model::puma560();
    let file = two_knot_file(&model);
    let traj = plan_cartesian_line(&model, &file, &nominal_options(), DT).unwrap();
    let s = traj.samples();
    assert_eq!(s.len(), 2001);
    assert_eq!(traj.duration_s(), 2.0);
    samples_fk_on_line_and_slerp(&model, &file, &traj);

    // Endpoints are the knot poses; the first is qn itself (planned nearest qn).
    let poses = knot_poses(&model, &file);
    assert!(pose_error(&model.fk(&s[0].q), &poses[0]) < 1e-9);
    assert!(pose_error(&model.fk(&s[s.len() - 1].q), &poses[1]) < 1e-9);
    assert!((s[0].q - poses::nominal()).amax() < 1e-9);
    let p = plan(&model, &file, &nominal_options()).unwrap();
    assert_eq!(s[s.len() - 1].q, p.knots[1].q);
    // Rest to rest at the knots, and rest (final q) after the end.
    assert_eq!(s[0].qd, JointVector::zeros());
    assert_eq!(s[s.len() - 1].qd, JointVector::zeros());
    let after = traj.sample(5.0);
    assert_eq!(after.q, p.knots[1].q);
    assert_eq!(after.qd, JointVector::zeros());
    assert_eq!(after.qdd, JointVector::zeros());
    // Far from singularities: no damping, so qd is J^-1 times the twist exactly.
    assert!(s.iter().all(|x| x.damping_m == 0.0));

    // (1) Stored qd (twist through J^-1) against central differences of the stored IK q. The
    // central difference's truncation error is dt^2/6 |q'''|; |q'''| is estimated by second
    // differences of the stored qd. Measured: 1.7e-6 rad/s with |q'''| ~ 10 rad/s^3 (bound
    // 1.7e-6), so the check is the bound times 1.5 plus 1e-9 rounding.
    let mut fd_err: f64 = 0.0;
    let mut jerk: f64 = 0.0;
    for i in 1..s.len() - 1 {
        let fd = (s[i + 1].q - s[i - 1].q) / (2.0 * DT);
        fd_err = fd_err.max((fd - s[i].qd).amax());
        jerk = jerk.max(((s[i + 1].qd - 2.0 * s[i].qd + s[i - 1].qd) / (DT * DT)).amax());
    }
    let bound = DT * DT / 6.0 * jerk;
    assert!(
        fd_err <= 1.5 * bound + 1e-9,
        "{fd_err:e} vs bound {bound:e}"
    );
    assert!(fd_err < 1e-5, "{fd_err:e}");

    // (2) sample(t): finite differences of q against qd, and of qd against qdd, off the sample
    // grid. The Hermite pieces are exact cubics, so with h = 1e-6 s the central difference of q
    // is limited by rounding, eps |q| / h ~ 2e-16 * 3 / 1e-6 = 7e-10 (measured 2.5e-10): 1e-8
    // rad/s. For qdd the cubic's qd difference is exact up to rounding too, but qdd is only
    // piecewise linear and large (~1 rad/s^2), so 1e-6 rad/s^2.
    let h = 1e-6;
    for k in 0..20_000 {
        let t = 2.0 * (k as f64 + 0.37) / 20_000.0;
        let (a, m, b) = (traj.sample(t - h), traj.sample(t), traj.sample(t + h));
        let fd_v = (b.q - a.q) / (2.0 * h);
        let fd_a = (b.qd - a.qd) / (2.0 * h);
        assert!(
            (fd_v - m.qd).amax() < 1e-8,
            "t = {t}: {}",
            (fd_v - m.qd).amax()
        );
        assert!(
            (fd_a - m.qdd).amax() < 1e-6,
            "t = {t}: {}",
            (fd_a - m.qdd).amax()
        );
        // Between samples the Hermite q stays on the line too (measured 1.2e-14 m).
        let pa = poses[0].translation.vector;
        let want = pa + quintic(t / 2.0) * (poses[1].translation.vector - pa);
        assert!((model.fk(&m.q).translation.vector - want).norm() < 1e-9);
    }
    // At a sample time the interpolation returns the sample.
    let mid = &s[1000];
    let at = traj.sample(mid.t_s);
    assert!((at.q - mid.q).amax() < 1e-12 && (at.qd - mid.qd).amax() < 1e-12);
}

#[test]
fn line_through_waist_axis_is_refused_naming_the_segment() {
    let model = Model::puma560();
    // The arm nearly upright puts the wrist centre just outside the 0.15 m shoulder-offset
    // cylinder; knots 1 and 2 are 2 rad apart in q1, so the chord between them cuts into the
    // cylinder (both knots reachable). Segment 0 is a short reachable line.
    let q0 = JointVector::new(-0.8, 1.3, -1.5, 0.0, 0.4, 0.0);
    let qa = JointVector::new(-0.8, 1.5, -1.5, 0.0, 0.4, 0.0);
    let qb = JointVector::new(1.2, 1.5, -1.5, 0.0, 0.4, 0.0);
    let file = base_file(vec![
        knot(0.0, &model.fk(&q0)),
        knot(1.0, &model.fk(&qa)),
        knot(3.0, &model.fk(&qb)),
    ]);
    let options = PlanOptions {
        start_q: Some(q0),
        ..PlanOptions::default()
    };
    plan(&model, &file, &options).expect("the knots themselves are reachable");
    let Err(err) = plan_cartesian_line(&model, &file, &options, DT) else {
        panic!("the line through the cylinder was accepted");
    };
    match err {
        CartesianLineError::Unreachable {
            segment,
            t_s,
            source: IkError::InsideShoulderOffset { .. },
        } => {
            assert_eq!(segment, 1, "{err}");
            assert!(t_s > 1.0 && t_s < 3.0, "{err}");
        }
        ref other => panic!("unexpected {other}"),
    }
    assert!(
        err.to_string().starts_with("segment 1 (knot 1 -> 2)"),
        "{err}"
    );
}

#[test]
fn joint_knots_and_bad_periods_are_refused() {
    let model = Model::puma560();
    let mut file = two_knot_file(&model);
    for t_s in [3.0, 4.0] {
        file.knots.push(Knot::Joint(JointKnot {
            t_s,
            q_rad: poses::nominal().into(),
            qd: None,
        }));
    }
    let err = plan_cartesian_line(&model, &file, &nominal_options(), DT).unwrap_err();
    assert_eq!(err, CartesianLineError::JointKnot { knot: 2, t_s: 3.0 });
    assert!(err.to_string().contains("knot 2"), "{err}");

    let file = two_knot_file(&model);
    for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY, 1e-12] {
        assert!(matches!(
            plan_cartesian_line(&model, &file, &nominal_options(), bad),
            Err(CartesianLineError::BadSamplePeriod { .. })
        ));
    }
}

/// Table 2 in straight-line mode. The Ready knot (qr) has the wrist centre 0.1514 m from the
/// waist axis, just outside the 0.15005 m shoulder-offset cylinder; the straight line to knot 1
/// comes within 0.092 m of the axis, so segment 0 leaves the workspace almost at once (at
/// t = 0.268 s, s(u) = 0.003 of the way). Segments 1 and 2, each started from the planned knot
/// solution, are straight-line reachable and arrive on the planned branch.
#[test]
fn table2_in_line_mode_segment0_crosses_the_shoulder_cylinder() {
    let model = Model::puma560();
    let file = KnotFile::table2();
    let poses = knot_poses(&model, &file);
    let err = plan_cartesian_line(&model, &file, &PlanOptions::default(), DT).unwrap_err();
    match err {
        CartesianLineError::Unreachable {
            segment: 0,
            t_s,
            source:
                IkError::InsideShoulderOffset {
                    horizontal_distance_m,
                    shoulder_offset_m,
                },
        } => {
            assert!((t_s - 0.268).abs() < 1e-9, "{err}");
            assert!(horizontal_distance_m < shoulder_offset_m);
            assert!((shoulder_offset_m - 0.15005).abs() < 1e-12);
        }
        ref other => panic!("unexpected {other}"),
    }
    // The geometry behind it: closest approach of the segment-0 chord to the waist axis.
    let (a, b) = (poses[0].translation.vector, poses[1].translation.vector);
    let closest = (0..=100_000)
        .map(|i| (a + (b - a) * (i as f64 / 1e5)).xy().norm())
        .fold(f64::INFINITY, f64::min);
    assert!(
        a.xy().norm() > 0.15005 && closest < 0.0918 && closest > 0.0917,
        "{closest}"
    );

    // The other segments alone, from the planned knot solutions.
    let p = plan(&model, &file, &PlanOptions::default()).unwrap();
    for seg in 1..3 {
        let mut sub = file.clone();
        sub.knots = file.knots[seg..seg + 2].to_vec();
        let t0 = sub.knots[0].t_s();
        for k in sub.knots.iter_mut() {
            if let Knot::Cartesian(c) = k {
                c.t_s -= t0;
            }
        }
        let opts = PlanOptions {
            start_q: Some(p.knots[seg].q),
            ..PlanOptions::default()
        };
        let traj = plan_cartesian_line(&model, &sub, &opts, DT)
            .unwrap_or_else(|e| panic!("segment {seg}: {e}"));
        let s = traj.samples();
        assert!((s[0].q - p.knots[seg].q).amax() < 1e-9);
        assert_eq!(s[s.len() - 1].q, p.knots[seg + 1].q);
        samples_fk_on_line_and_slerp(&model, &sub, &traj);
        for x in s {
            for j in 0..N_JOINTS {
                assert!(x.q[j] >= model.lower_limits()[j] - 1e-9);
                assert!(x.q[j] <= model.upper_limits()[j] + 1e-9);
            }
        }
    }
}
