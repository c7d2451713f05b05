//! Validation before motion: the Table 2 plan against the arm's limits, and one test per error
//! kind (angle between knots, velocity, acceleration, torque, bad limit parameters).

use puma_model::{poses, JointVector, Model, N_JOINTS};
use puma_traj::knots::{JointKnot, Knot, KnotFile};
use puma_traj::plan::{plan, PlanOptions};
use puma_traj::validate::{validate, Limits, Quantity, ValidationError};

/// Joint-side limits of the PUMA 560 as `crates/puma-hw/config/puma560_io.toml` states them:
/// speed = `max_velocity_rad_s`; torque = torque constant x current limit (3.95 A) x |gear
/// ratio| (0.228 N m/A for joints 1-3, 0.076 for the wrist). No acceleration limit is stated
/// there; 10 rad/s^2 is a placeholder well above what Table 2 needs.
fn puma_limits() -> Limits {
    let g = [62.6111, 107.815, 53.7063, 76.0364, 71.923, 76.686];
    let kt = [0.228, 0.228, 0.228, 0.076, 0.076, 0.076];
    let torque = JointVector::from_fn(|j, _| kt[j] * 3.95 * g[j]);
    Limits::new(
        JointVector::from([2.635, 1.530, 3.072, 3.29, 3.48, 3.26]),
        JointVector::repeat(10.0),
        torque,
    )
}

fn table2_plan(model: &Model) -> puma_traj::plan::Plan {
    plan(model, &KnotFile::table2(), &PlanOptions::default()).unwrap()
}

#[test]
fn table2_is_within_the_arms_limits_and_peaks_are_reported() {
    let model = Model::puma560();
    let p = table2_plan(&model);
    let peaks = validate(&model, &p.trajectory, &puma_limits()).unwrap();
    assert!(peaks.samples >= 11_000);
    println!("joint  peak qd [deg/s] at t   peak qdd [deg/s^2] at t   peak |tau| [N m] at t   q range [deg]");
    for j in 0..N_JOINTS {
        println!(
            "{}  {:8.2} {:6.3}  {:8.2} {:6.3}  {:8.2} {:6.3}  [{:.2}, {:.2}]",
            j + 1,
            peaks.velocity[j].signed.to_degrees(),
            peaks.velocity[j].t_s,
            peaks.acceleration[j].signed.to_degrees(),
            peaks.acceleration[j].t_s,
            peaks.torque[j].signed,
            peaks.torque[j].t_s,
            peaks.min_q[j].to_degrees(),
            peaks.max_q[j].to_degrees()
        );
    }
    // The trajectory starts at rest in qr: gravity alone there (joint 2: -0.775 N m, README).
    let t0 = model.rnea(
        &poses::ready(),
        &JointVector::zeros(),
        &JointVector::zeros(),
    );
    assert!(peaks.torque[1].value >= t0[1].abs());
}

fn err(
    model: &Model,
    traj: &puma_traj::plan::KnotTrajectory,
    limits: &Limits,
) -> Vec<puma_traj::validate::Violation> {
    match validate(model, traj, limits) {
        Err(ValidationError::Exceeded { violations, .. }) => violations,
        other => panic!("expected violations, got {other:?}"),
    }
}

#[test]
fn joint_limit_between_knots_is_found() {
    let model = Model::puma560();
    // Both knots inside joint 5's +100 deg limit, but leaving the first at +2 rad/s makes the
    // cubic overshoot it in between.
    let mut q = poses::nominal();
    q[4] = 95f64.to_radians();
    let mut qd0 = [0.0; 6];
    qd0[4] = 2.0;
    let file = KnotFile {
        knots: vec![
            Knot::Joint(JointKnot {
                t_s: 0.0,
                q_rad: q.into(),
                qd: Some(qd0),
            }),
            Knot::Joint(JointKnot {
                t_s: 1.0,
                q_rad: q.into(),
                qd: None,
            }),
        ],
        ..KnotFile::table2()
    };
    let p = plan(
        &model,
        &file,
        &PlanOptions {
            start_q: Some(q),
            ..PlanOptions::default()
        },
    )
    .unwrap();
    let v = err(&model, &p.trajectory, &puma_limits());
    let pos: Vec<_> = v
        .iter()
        .filter(|v| v.quantity == Quantity::Position)
        .collect();
    assert_eq!(pos.len(), 1, "{v:?}");
    let x = pos[0];
    assert_eq!((x.segment, x.joint, x.at_knot), (0, 5, None));
    assert!(x.t_s > 0.0 && x.t_s < 1.0);
    assert!(x.value > 100f64.to_radians() && x.limit == 100f64.to_radians());
    let text = x.to_string();
    assert!(
        text.contains("segment 0") && text.contains("joint 5") && text.contains("100.00 deg"),
        "{text}"
    );
}

#[test]
fn velocity_acceleration_and_torque_limits_are_named() {
    let model = Model::puma560();
    let p = table2_plan(&model);
    let ok = validate(&model, &p.trajectory, &puma_limits()).unwrap();

    // Velocity: joint 1 limited to half its Table 2 peak.
    let mut l = puma_limits();
    l.max_velocity_rad_s[0] = 0.5 * ok.velocity[0].value;
    let v = err(&model, &p.trajectory, &l);
    assert!(
        v.iter()
            .all(|v| v.quantity == Quantity::Velocity && v.joint == 1),
        "{v:?}"
    );
    let worst = v.iter().map(|v| v.value.abs()).fold(0.0, f64::max);
    assert!((worst - ok.velocity[0].value).abs() < 1e-12);
    assert!(v[0].to_string().contains("joint 1: velocity"), "{}", v[0]);

    // Acceleration: joint 3 (the cubic's largest acceleration is at a knot).
    let mut l = puma_limits();
    l.max_acceleration_rad_s2[2] = 0.5 * ok.acceleration[2].value;
    let v = err(&model, &p.trajectory, &l);
    assert!(
        v.iter()
            .all(|v| v.quantity == Quantity::Acceleration && v.joint == 3),
        "{v:?}"
    );
    assert!(v.iter().any(|v| v.at_knot.is_some()), "{v:?}");
    assert!(v
        .iter()
        .find(|v| v.at_knot.is_some())
        .unwrap()
        .to_string()
        .starts_with("knot "));

    // Torque: joint 2 below the gravity torque it needs.
    let mut l = puma_limits();
    l.max_torque_nm[1] = 0.5 * ok.torque[1].value;
    let v = err(&model, &p.trajectory, &l);
    assert!(
        v.iter()
            .all(|v| v.quantity == Quantity::Torque && v.joint == 2),
        "{v:?}"
    );
    let w = v
        .iter()
        .max_by(|a, b| a.value.abs().total_cmp(&b.value.abs()))
        .unwrap();
    assert!((w.value.abs() - ok.torque[1].value).abs() < 1e-9);
    assert!(w.limit.abs() == l.max_torque_nm[1] && w.to_string().contains("N m"));
    // Errors come in time order.
    assert!(v.windows(2).all(|w| w[0].t_s <= w[1].t_s));
}

#[test]
fn bad_limit_parameters_are_errors() {
    let model = Model::puma560();
    let p = table2_plan(&model);
    let mut l = puma_limits();
    l.max_torque_nm[3] = f64::NAN;
    assert!(matches!(
        validate(&model, &p.trajectory, &l),
        Err(ValidationError::BadLimit {
            joint: 4,
            what: "torque",
            ..
        })
    ));
    let mut l = puma_limits();
    l.sample_period_s = 0.0;
    assert!(matches!(
        validate(&model, &p.trajectory, &l),
        Err(ValidationError::BadLimit { joint: 0, .. })
    ));
    let mut l = puma_limits();
    l.max_velocity_rad_s[0] = -1.0;
    let e = validate(&model, &p.trajectory, &l).unwrap_err();
    assert!(e.to_string().contains("joint 1: velocity limit -1"), "{e}");
}
