use proptest::prelude::*;
use puma_ros2::trajectory::{follow_path, TrajectoryError, MAX_START_DELAY_S};
use puma_rosmsg::{Duration, Header, JointTrajectory, JointTrajectoryPoint, Time};
use puma_tasks::wire::PathSpec;
use puma_traj::Trajectory as _;

const NAMES: [&str; 6] = ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"];
const NOW_NS: u128 = 1_700_000_000_000_000_000;
const PRESENT: [f64; 6] = [0.0, -0.5, 0.5, 0.0, 0.2, 0.0];

fn point(t_s: f64, q: [f64; 6], qd: Option<[f64; 6]>) -> JointTrajectoryPoint {
    JointTrajectoryPoint {
        positions: q.to_vec(),
        velocities: qd.map(|v| v.to_vec()).unwrap_or_default(),
        accelerations: vec![],
        effort: vec![],
        time_from_start: Duration::from_seconds(t_s),
    }
}

fn message(names: &[&str], points: Vec<JointTrajectoryPoint>) -> JointTrajectory {
    JointTrajectory {
        header: Header::default(),
        joint_names: names.iter().map(|n| n.to_string()).collect(),
        points,
    }
}

fn hermite(path: &PathSpec) -> (&[f64], &[[f64; 6]], &[[f64; 6]]) {
    match path {
        PathSpec::Hermite {
            t_s,
            q_rad,
            qd_rad_s,
        } => (t_s, q_rad, qd_rad_s),
        other => panic!("expected a Hermite path, got {other:?}"),
    }
}

#[test]
fn a_trajectory_starts_from_the_present_position_and_passes_every_point_at_its_time() {
    let a = [0.1, -0.4, 0.6, 0.2, 0.1, -0.3];
    let b = [0.3, -0.2, 0.4, 0.5, 0.0, -0.6];
    let m = message(&NAMES, vec![point(1.0, a, None), point(2.5, b, None)]);
    let path = follow_path(&m, PRESENT, NOW_NS).unwrap();
    let (t, q, qd) = hermite(&path);
    assert_eq!(t, [0.0, 1.0, 2.5]);
    assert_eq!(q, [PRESENT, a, b]);
    // Ends at rest; inside, the chords' mean where they agree in sign, else zero.
    assert_eq!(qd[0], [0.0; 6]);
    assert_eq!(qd[2], [0.0; 6]);
    let before = (a[0] - PRESENT[0]) / 1.0;
    let after = (b[0] - a[0]) / 1.5;
    assert!((qd[1][0] - 0.5 * (before + after)).abs() < 1e-15);
    // joint 3: up then down.
    assert_eq!(qd[1][2], 0.0);
    let built = path.to_path().unwrap();
    assert!((built.duration_s() - 2.5).abs() < 1e-12);
    let mid = built.sample(1.0);
    for (j, a_j) in a.iter().enumerate() {
        assert!((mid.q[j] - a_j).abs() < 1e-12);
    }
}

#[test]
fn joint_names_in_any_order_are_put_in_the_arms_order() {
    let q = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let reversed: Vec<&str> = NAMES.iter().rev().copied().collect();
    let mut rq = q;
    rq.reverse();
    let mut rqd = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
    rqd.reverse();
    let path = follow_path(
        &message(
            &reversed,
            vec![point(0.0, rq, Some(rqd)), point(1.0, rq, Some([0.0; 6]))],
        ),
        PRESENT,
        NOW_NS,
    )
    .unwrap();
    let (t, q_out, qd) = hermite(&path);
    // A first point at time 0 is the start: nothing is put before it.
    assert_eq!(t, [0.0, 1.0]);
    assert_eq!(q_out[0], q);
    assert_eq!(qd[0], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
}

#[test]
fn a_stamp_in_the_future_holds_the_present_position_until_then() {
    let mut m = message(&NAMES, vec![point(1.0, [0.2; 6], None)]);
    m.header.stamp = Time::from_unix_ns(NOW_NS + 2_000_000_000);
    let held = follow_path(&m, PRESENT, NOW_NS).unwrap();
    let (t, q, _) = hermite(&held);
    assert_eq!(t.len(), 3);
    assert!(
        (t[1] - 2.0).abs() < 1e-9 && (t[2] - 3.0).abs() < 1e-9,
        "{t:?}"
    );
    assert_eq!(q[0], PRESENT);
    assert_eq!(q[1], PRESENT);
    // A past stamp is now.
    m.header.stamp = Time::from_unix_ns(NOW_NS - 5_000_000_000);
    let path = follow_path(&m, PRESENT, NOW_NS).unwrap();
    assert_eq!(hermite(&path).0, [0.0, 1.0]);
    m.header.stamp = Time::from_unix_ns(NOW_NS + (MAX_START_DELAY_S as u128 + 1) * 1_000_000_000);
    assert!(matches!(
        follow_path(&m, PRESENT, NOW_NS),
        Err(TrajectoryError::StartTooLate { .. })
    ));
}

#[test]
fn bad_trajectories_are_refused_with_the_reason() {
    let ok = || vec![point(1.0, [0.1; 6], None)];
    let cases: Vec<(JointTrajectory, &str)> = vec![
        (message(&NAMES[..5], ok()), "joint_names"),
        (
            message(
                &["joint1", "joint1", "joint3", "joint4", "joint5", "joint6"],
                ok(),
            ),
            "each of",
        ),
        (
            message(
                &["j1", "joint2", "joint3", "joint4", "joint5", "joint6"],
                ok(),
            ),
            "joint_names",
        ),
        (message(&NAMES, vec![]), "points: empty"),
        (
            message(
                &NAMES,
                vec![JointTrajectoryPoint {
                    positions: vec![0.0; 5],
                    ..point(1.0, [0.0; 6], None)
                }],
            ),
            "points[0].positions: 5 values",
        ),
        (
            message(
                &NAMES,
                vec![point(1.0, [0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0], None)],
            ),
            "points[0].positions[2] (joint3): NaN is not finite",
        ),
        (
            message(
                &NAMES,
                vec![
                    point(1.0, [0.0; 6], Some([0.0; 6])),
                    point(2.0, [0.0; 6], None),
                ],
            ),
            "points[1].velocities: 0 values",
        ),
        (
            message(
                &NAMES,
                vec![point(2.0, [0.0; 6], None), point(2.0, [0.1; 6], None)],
            ),
            "points[1].time_from_start 2 s: must be later than 2 s",
        ),
        (
            message(&NAMES, vec![point(-1.0, [0.0; 6], None)]),
            "points[0].time_from_start -1 s",
        ),
    ];
    for (m, expected) in cases {
        let e = follow_path(&m, PRESENT, NOW_NS).unwrap_err().to_string();
        assert!(e.contains(expected), "{e:?} lacks {expected:?}");
    }
}

proptest! {
    /// Positions-only paths never pass beyond a point between its neighbours (no overshoot).
    #[test]
    fn positions_only_paths_stay_between_their_points(
        qs in prop::collection::vec(-2.0f64..2.0, 3..8),
        gaps in prop::collection::vec(0.2f64..3.0, 8),
    ) {
        let mut t = 0.0;
        let points: Vec<_> = qs.iter().zip(&gaps).map(|(q, g)| {
            t += g;
            point(t, [*q; 6], None)
        }).collect();
        let path = follow_path(&message(&NAMES, points), [0.0; 6], NOW_NS).unwrap();
        let (t_s, q_rad, _) = hermite(&path);
        let built = path.to_path().unwrap();
        for k in 0..t_s.len() - 1 {
            let (lo, hi) = (q_rad[k][0].min(q_rad[k + 1][0]), q_rad[k][0].max(q_rad[k + 1][0]));
            for i in 0..=20 {
                let s = t_s[k] + (t_s[k + 1] - t_s[k]) * i as f64 / 20.0;
                let q = built.sample(s).q[0];
                prop_assert!(q >= lo - 1e-9 && q <= hi + 1e-9, "segment {k} at {s}: {q} outside [{lo}, {hi}]");
            }
        }
    }
}
