//! Paths rebuilt from data (as received over the network): exact, and refused when malformed.

use puma_model::JointVector;
use puma_traj::cartesian::HermitePath;
use puma_traj::knots::KnotFile;
use puma_traj::plan::{plan, KnotTrajectory, PlanOptions, SegmentsError};
use puma_traj::Trajectory;

#[test]
fn hermite_samples_of_a_cubic_reproduce_it_exactly() {
    // q(t) = 0.1 + 0.3 t - 0.2 t^2 + 0.05 t^3 per joint (scaled), sampled unevenly.
    let f = |t: f64, j: usize| {
        let k = 1.0 + j as f64;
        (
            k * (0.1 + 0.3 * t - 0.2 * t * t + 0.05 * t * t * t),
            k * (0.3 - 0.4 * t + 0.15 * t * t),
            k * (-0.4 + 0.3 * t),
        )
    };
    let times = [0.0, 0.3, 1.1, 1.2, 2.5, 4.0];
    let samples: Vec<_> = times
        .iter()
        .map(|&t| {
            (
                t,
                JointVector::from_fn(|j, _| f(t, j).0),
                JointVector::from_fn(|j, _| f(t, j).1),
            )
        })
        .collect();
    let path = HermitePath::new(&samples).unwrap();
    assert_eq!(path.duration_s(), 4.0);
    for k in 0..=399 {
        let t = k as f64 * 0.01;
        let s = path.sample(t);
        for j in 0..6 {
            let (q, qd, qdd) = f(t, j);
            assert!((s.q[j] - q).abs() < 1e-12, "t {t} joint {j}");
            assert!((s.qd[j] - qd).abs() < 1e-11);
            assert!((s.qdd[j] - qdd).abs() < 1e-10);
        }
    }
    // Beyond the end: at rest at the last sample.
    let end = path.sample(9.0);
    assert_eq!(end.qd, JointVector::zeros());
    assert!((end.q[0] - f(4.0, 0).0).abs() < 1e-15);
}

#[test]
fn malformed_samples_and_segments_are_refused() {
    let z = JointVector::zeros();
    assert!(matches!(
        HermitePath::new(&[(0.0, z, z)]),
        Err(SegmentsError::Arity { .. })
    ));
    assert!(matches!(
        HermitePath::new(&[(0.0, z, z), (0.0, z, z)]),
        Err(SegmentsError::NotIncreasing { index: 1, .. })
    ));
    assert!(matches!(
        HermitePath::new(&[(0.1, z, z), (1.0, z, z)]),
        Err(SegmentsError::NotIncreasing { index: 0, .. })
    ));
    let mut nan = z;
    nan[3] = f64::NAN;
    assert!(matches!(
        HermitePath::new(&[(0.0, z, z), (1.0, nan, z)]),
        Err(SegmentsError::NotFinite { index: 1, .. })
    ));
    assert!(matches!(
        KnotTrajectory::from_segments(vec![0.0, 1.0, 2.0], vec![[[0.0; 6]; 6]]),
        Err(SegmentsError::Arity {
            times: 3,
            segments: 1
        })
    ));
    let mut bad = [[0.0; 6]; 6];
    bad[2][4] = f64::INFINITY;
    assert!(matches!(
        KnotTrajectory::from_segments(vec![0.0, 1.0], vec![bad]),
        Err(SegmentsError::NotFinite { index: 0, .. })
    ));
}

#[test]
fn a_plan_rebuilt_from_its_segments_is_the_same_trajectory() {
    let model = puma_model::Model::puma560();
    let planned = plan(&model, &KnotFile::table2(), &PlanOptions::default()).unwrap();
    let t = &planned.trajectory;
    let segments = (0..t.segment_count())
        .map(|s| *t.segment_coefficients(s).unwrap())
        .collect();
    let rebuilt = KnotTrajectory::from_segments(t.knot_times_s().to_vec(), segments).unwrap();
    for k in 0..=1100 {
        let time = k as f64 * 0.01;
        let (a, b) = (t.sample(time), rebuilt.sample(time));
        if time < t.duration_s() {
            assert_eq!(a, b, "t = {time}");
        } else {
            // The end pose: the planner keeps the knot's IK solution, the rebuilt path
            // evaluates the last polynomial at its end, equal to rounding.
            assert!((a.q - b.q).amax() < 1e-12, "t = {time}");
        }
    }
}
