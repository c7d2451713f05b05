//! The example's minimum-jerk generator against its analytic properties, and run through the
//! servo loop and its supervisor on the simulated arm.

#![allow(clippy::needless_range_loop)]

#[path = "../../examples/custom_trajectory/min_jerk.rs"]
mod min_jerk;

use min_jerk::{MinimumJerkSpline, SplineError};
use openpuma::model::{JointVector, Model};
use openpuma::traj::knots::{Interpolation, KnotFile};
use openpuma::traj::plan::{plan, PlanOptions};
use openpuma::traj::{JointMove, Trajectory};

fn table2() -> KnotFile {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .unwrap()
        .to_path_buf();
    KnotFile::from_path(&root.join("examples/table2.toml")).unwrap()
}

/// Table 2's joint knots, as the project's planner solves them.
fn table2_joint_knots() -> (Vec<f64>, Vec<JointVector>) {
    let planned = plan(&Model::puma560(), &table2(), &PlanOptions::default()).unwrap();
    (
        planned.knots.iter().map(|k| k.t_s).collect(),
        planned.knots.iter().map(|k| k.q).collect(),
    )
}

#[test]
fn one_segment_is_the_classical_rest_to_rest_quintic() {
    let a = JointVector::new(0.1, -0.4, 0.7, 1.0, -1.2, 0.3);
    let b = JointVector::new(-0.5, 0.2, 0.1, -0.6, 0.4, 1.1);
    let spline = MinimumJerkSpline::through(&[0.0, 2.5], &[a, b]).unwrap();
    // The project's JointMove: s(u) = 10u^3 - 15u^4 + 6u^5, an independent formula.
    let reference = JointMove::with_duration(a, b, 2.5);
    for k in 0..=250 {
        let t = 0.01 * k as f64;
        let (s, r) = (spline.sample(t), reference.sample(t));
        assert!((s.q - r.q).amax() < 1e-12, "t {t}");
        assert!((s.qd - r.qd).amax() < 1e-12, "t {t}");
        assert!((s.qdd - r.qdd).amax() < 1e-11, "t {t}");
    }
}

#[test]
fn the_spline_passes_its_knots_and_starts_and_ends_at_rest_exactly() {
    let (times, q) = table2_joint_knots();
    let spline = MinimumJerkSpline::through(&times, &q).unwrap();
    assert_eq!(spline.duration_s(), 11.0);
    for (k, t) in times.iter().enumerate() {
        assert!((spline.sample(*t).q - q[k]).amax() < 1e-12, "knot {k}");
    }
    let start = spline.sample(0.0);
    assert_eq!(start.q, q[0]);
    assert_eq!(start.qd, JointVector::zeros());
    assert_eq!(start.qdd, JointVector::zeros());
    let end = spline.sample(11.0);
    assert_eq!(end.q, q[3]);
    assert_eq!(
        (end.qd, end.qdd),
        (JointVector::zeros(), JointVector::zeros())
    );
    // Approaching the end: velocity and acceleration go to zero (the polynomial's own values).
    let before = spline.sample(11.0 - 1e-6);
    assert!(
        before.qd.amax() < 1e-9 && before.qdd.amax() < 1e-4,
        "{before:?}"
    );
    assert!((before.q - q[3]).amax() < 1e-12);
}

#[test]
fn velocity_and_acceleration_are_the_derivatives_and_jerk_and_snap_are_continuous_at_the_knots() {
    let (times, q) = table2_joint_knots();
    let spline = MinimumJerkSpline::through(&times, &q).unwrap();
    let h = 1e-5;
    for k in 1..1100 {
        let t = k as f64 * 0.01 + 0.003;
        let (m, p, s) = (spline.sample(t - h), spline.sample(t + h), spline.sample(t));
        let qd_fd = (p.q - m.q) / (2.0 * h);
        let qdd_fd = (p.qd - m.qd) / (2.0 * h);
        assert!(
            (qd_fd - s.qd).amax() < 1e-8,
            "t {t}: {}",
            (qd_fd - s.qd).amax()
        );
        assert!(
            (qdd_fd - s.qdd).amax() < 1e-7,
            "t {t}: {}",
            (qdd_fd - s.qdd).amax()
        );
        let (jerk, _) = spline.jerk_snap(t);
        let (jm, _) = spline.jerk_snap(t - h);
        let (jp, _) = spline.jerk_snap(t + h);
        let jerk_fd = (p.qdd - m.qdd) / (2.0 * h);
        assert!((jerk_fd - jerk).amax() < 1e-6, "t {t}");
        let snap_fd = (jp - jm) / (2.0 * h);
        assert!((snap_fd - spline.jerk_snap(t).1).amax() < 1e-5, "t {t}");
    }
    // At an interior knot, both sides agree on everything up to the snap (C4), which is what
    // makes it the minimum of the integrated squared jerk.
    for t in &times[1..times.len() - 1] {
        let e = 1e-9;
        let (l, r) = (spline.sample(t - e), spline.sample(t + e));
        assert!((l.qd - r.qd).amax() < 1e-7);
        assert!((l.qdd - r.qdd).amax() < 1e-7);
        let ((jl, sl), (jr, sr)) = (spline.jerk_snap(t - e), spline.jerk_snap(t + e));
        assert!((jl - jr).amax() < 1e-6, "knot at {t}: jerk {jl} vs {jr}");
        assert!((sl - sr).amax() < 1e-6, "knot at {t}: snap {sl} vs {sr}");
        // Not trivially: the snap is not zero there.
        assert!(sl.amax() > 1e-3);
    }
}

/// `int |jerk|^2 dt` summed over the joints, by the midpoint rule on finite differences of the
/// sampled acceleration (the same for any trajectory).
fn jerk_cost(path: &dyn Trajectory) -> f64 {
    let h = 1e-4;
    let n = (path.duration_s() / h).round() as usize;
    (0..n)
        .map(|k| {
            let t = k as f64 * h;
            let d = (path.sample(t + h).qdd - path.sample(t).qdd) / h;
            d.norm_squared() * h
        })
        .sum()
}

#[test]
fn it_has_less_jerk_than_any_other_path_through_the_knots_tried() {
    let (times, q) = table2_joint_knots();
    let spline = MinimumJerkSpline::through(&times, &q).unwrap();
    let best = jerk_cost(&spline);
    // The project's quintic through the same knots, at rest at both ends and C2 as well.
    let mut file = table2();
    file.interpolation = Interpolation::Quintic;
    let quintic = plan(&Model::puma560(), &file, &PlanOptions::default())
        .unwrap()
        .trajectory;
    let other = jerk_cost(&quintic);
    assert!(best < other, "minimum-jerk {best} vs quintic {other}");
    // Moving a knot's velocity or acceleration away from the optimum, keeping the spline's
    // other knot values, raises the cost (a stationary point that is a minimum).
    for (knot, dv, da) in [
        (1, 0.02, 0.0),
        (2, -0.02, 0.0),
        (1, 0.0, 0.05),
        (2, 0.0, -0.05),
    ] {
        let perturbed = perturbed_quintics(&spline, &times, &q, knot, dv, da);
        let cost = jerk_cost(&perturbed);
        assert!(cost > best, "knot {knot} dv {dv} da {da}: {cost} <= {best}");
    }
}

/// The spline's knot values as the project's quintic segments, with knot `knot`'s velocity and
/// acceleration moved by `dv`, `da` on every joint.
fn perturbed_quintics(
    spline: &MinimumJerkSpline,
    times: &[f64],
    q: &[JointVector],
    knot: usize,
    dv: f64,
    da: f64,
) -> openpuma::traj::plan::KnotTrajectory {
    let at = |k: usize| {
        let s = spline.sample(times[k]);
        let (mut v, mut a) = (s.qd, s.qdd);
        if k == knot {
            v.add_scalar_mut(dv);
            a.add_scalar_mut(da);
        }
        (v, a)
    };
    let segments = (0..times.len() - 1)
        .map(|s| {
            let ((v0, a0), (v1, a1)) = (at(s), at(s + 1));
            std::array::from_fn(|j| {
                openpuma::traj::plan::quintic_coefficients(
                    q[s][j],
                    v0[j],
                    a0[j],
                    q[s + 1][j],
                    v1[j],
                    a1[j],
                    times[s + 1] - times[s],
                )
            })
        })
        .collect();
    openpuma::traj::plan::KnotTrajectory::from_segments(times.to_vec(), segments).unwrap()
}

#[test]
fn bad_knots_are_errors_that_name_the_knot() {
    let z = JointVector::zeros();
    assert_eq!(
        MinimumJerkSpline::through(&[0.0], &[z]).unwrap_err(),
        SplineError::Arity {
            times: 1,
            positions: 1
        }
    );
    assert_eq!(
        MinimumJerkSpline::through(&[0.0, 1.0, 1.0], &[z, z, z]).unwrap_err(),
        SplineError::BadTime { knot: 2, t_s: 1.0 }
    );
    let mut bad = z;
    bad[4] = f64::NAN;
    let e = MinimumJerkSpline::through(&[0.0, 1.0], &[z, bad]).unwrap_err();
    assert_eq!(e, SplineError::BadPosition { knot: 1, joint: 5 });
    assert_eq!(e.to_string(), "knot 1: joint 5: position is not finite");
}

#[test]
fn it_runs_through_the_loop_and_its_supervisor_to_the_end_and_holds_without_a_fault() {
    let (times, q) = table2_joint_knots();
    let spline = MinimumJerkSpline::through(&times, &q).unwrap();
    let mut arm = openpuma::Stack::simulated()
        .controller("ct-full")
        .unwrap()
        .build()
        .unwrap();
    arm.calibrate().unwrap();
    // Before the move to its start the loop would refuse it: it does not start where the arm is.
    let refused = arm.check(&spline, &times).unwrap_err().to_string();
    assert!(
        refused.contains("starts") && refused.contains("held pose"),
        "{refused}"
    );
    assert!(arm.move_to(q[0], 0.5).unwrap().succeeded());
    let (peaks, continuity) = arm.check(&spline, &times).unwrap();
    // The supervisor's jerk check allows 6 rad/s^2 per tick on joints 1-3; a minimum-jerk path
    // changes its acceleration by about a thousandth of that.
    assert!(continuity
        .max_acceleration_step_rad_s2
        .iter()
        .all(|s| *s < 0.01));
    assert!(peaks.samples > 11_000);
    let motion = arm.follow(spline).unwrap();
    assert!(motion.succeeded(), "{motion:?}");
    assert_eq!(motion.state.name(), "holding");
    assert!(motion.fault.is_none());
    assert!(
        (motion.figures.duration_s - 11.0).abs() < 0.01,
        "{}",
        motion.figures.duration_s
    );
    // Full computed torque tracks it within a few mrad (the README's Table 2 figures for the
    // cubic: 0.32 mrad RMS, 2.6 mrad at most on joints 1-3).
    assert!(
        motion.arm_rms_error_rad() < 2e-3,
        "{}",
        motion.arm_rms_error_rad()
    );
    assert!(motion.max_error_rad() < 0.02, "{}", motion.max_error_rad());
    let q_end = JointVector::from(arm.status().q);
    assert!((q_end - q[3]).amax() < 0.01, "{q_end}");
    let run = arm.finish().unwrap();
    assert_eq!(run.timing.deadline_misses, 0);
}
