//! Each control law against a hand computation from the model's pieces (inertia matrix entries,
//! gravity, Coriolis, friction constants), at states away from any special pose.

#![allow(clippy::needless_range_loop)]

use puma_control::{
    AnyController, ComputedTorqueFull, ComputedTorqueIntegral, ComputedTorqueObserver,
    ComputedTorquePaper, ControlInput, Controller, ControllerKind, FrictionFeedForward,
    IntegralGains, OuterLoopGains, Pd, PdGravity,
};
use puma_model::{poses, JointVector, Model};

const LIMIT: [f64; 6] = [56.4, 97.1, 48.4, 22.8, 21.6, 23.0];

fn limit() -> JointVector {
    JointVector::from_row_slice(&LIMIT)
}

/// A moving state with errors of a few mrad on every joint.
fn input() -> ControlInput {
    ControlInput {
        t_s: 0.7,
        dt_s: 1e-3,
        q: JointVector::new(0.3, 0.9, -1.9, 0.2, 0.6, 0.1),
        qd: JointVector::new(0.4, -0.3, 0.5, -0.6, 0.2, 0.7),
        q_des: JointVector::new(0.303, 0.898, -1.896, 0.195, 0.602, 0.104),
        qd_des: JointVector::new(0.41, -0.32, 0.47, -0.58, 0.21, 0.73),
        qdd_des: JointVector::new(1.2, -0.8, 2.0, -1.5, 0.6, 0.9),
        contact: puma_control::ContactInput::NONE,
    }
}

fn close(a: &JointVector, b: &JointVector, tol: f64) {
    for i in 0..6 {
        assert!(
            (a[i] - b[i]).abs() <= tol * (1.0 + b[i].abs()),
            "joint {}: {} vs {}",
            i + 1,
            a[i],
            b[i]
        );
    }
}

#[test]
fn pd_is_table_1_times_the_errors() {
    let model = Model::puma560();
    let x = input();
    let tau = Pd::paper().compute(&model, &x, &limit());
    let kp = [700.0, 1100.0, 400.0, 40.0, 30.0, 40.0];
    let kd = [20.0, 20.0, 20.0, 5.0, 5.0, 5.0];
    for i in 0..6 {
        let hand = kp[i] * (x.q_des[i] - x.q[i]) + kd[i] * (x.qd_des[i] - x.qd[i]);
        assert!((tau[i] - hand).abs() < 1e-12, "joint {}", i + 1);
    }
    // Joint 1: 700 * 0.003 + 20 * 0.01 = 2.3 N m.
    assert!((tau[0] - 2.3).abs() < 1e-9);
    // Explicit gains.
    let pd = Pd::new(JointVector::repeat(10.0), JointVector::repeat(1.0));
    let t = Pd::new(*pd.kp(), *pd.kd()).law(&x);
    close(&t, &(x.position_error() * 10.0 + x.velocity_error()), 1e-12);
}

#[test]
fn pd_gravity_adds_the_gravity_torque() {
    let model = Model::puma560();
    let x = input();
    let pd = Pd::paper().compute(&model, &x, &limit());
    let tau = PdGravity::paper().compute(&model, &x, &limit());
    close(&tau, &(pd + model.gravity(&x.q)), 1e-12);
    // At the zero pose, at rest on target, it is exactly the torque that holds the arm (joint 2
    // carries 37.5 N m).
    let rest = ControlInput {
        q: poses::zero(),
        qd: JointVector::zeros(),
        q_des: poses::zero(),
        qd_des: JointVector::zeros(),
        qdd_des: JointVector::zeros(),
        ..x
    };
    let hold = PdGravity::paper().compute(&model, &rest, &limit());
    assert!((hold[1] - 37.484).abs() < 1e-3, "{}", hold[1]);
}

#[test]
fn paper_gains_and_natural_frequency() {
    let g = OuterLoopGains::PAPER;
    assert_eq!((g.a1, g.a2), (400.0, 20.0));
    // The paper's own numbers are wn = 20 rad/s, zeta = 0.5, not the 10 rad/s it states.
    assert!((g.natural_frequency() - 20.0).abs() < 1e-12);
    assert!((g.damping_ratio() - 0.5).abs() < 1e-12);
    let h = OuterLoopGains::from_natural_frequency(10.0, 0.5);
    assert_eq!((h.a1, h.a2), (100.0, 10.0));
    let c = ComputedTorquePaper::from_natural_frequency(20.0, 1.0);
    assert_eq!((c.gains().a1, c.gains().a2), (400.0, 40.0));
    let f = ComputedTorqueFull::from_natural_frequency(20.0, 0.5);
    assert_eq!(*f.gains(), OuterLoopGains::PAPER);
}

#[test]
fn paper_computed_torque_uses_only_the_inertia_diagonal_and_gravity() {
    let model = Model::puma560();
    let x = input();
    let tau = ComputedTorquePaper::paper().compute(&model, &x, &limit());
    let m = model.inertia(&x.q);
    let g = model.gravity(&x.q);
    for i in 0..6 {
        let v = x.qdd_des[i] + 400.0 * (x.q_des[i] - x.q[i]) + 20.0 * (x.qd_des[i] - x.qd[i]);
        let hand = m[(i, i)] * v + g[i];
        assert!((tau[i] - hand).abs() < 1e-12, "joint {}", i + 1);
    }
    // No Coriolis, no off-diagonal inertia: the velocities only enter through e_dot.
    let mut y = x;
    y.qd *= 3.0;
    y.qd_des = y.qd + x.velocity_error();
    close(
        &ComputedTorquePaper::paper().compute(&model, &y, &limit()),
        &tau,
        1e-12,
    );
}

#[test]
fn friction_feed_forward_is_viscous_plus_smoothed_coulomb_of_the_desired_velocity() {
    let model = Model::puma560();
    let ff = FrictionFeedForward::new();
    let qd_des = JointVector::new(0.5, -0.5, 0.005, -0.005, 0.0, 1.0);
    let tau = ff.torque(&model, &qd_des);
    let b = model.viscous_friction();
    let (cp, cn) = model.coulomb_friction();
    // Joint 1 at +0.5 rad/s: B G^2 * 0.5 + Tc+ |G| * tanh(50), Tc+ |G| = 0.395 * 62.6111.
    assert!((tau[0] - (b[0] * 0.5 + 0.395 * 62.6111 * 50f64.tanh())).abs() < 1e-9);
    // Joint 2 backwards: the negative Coulomb level.
    assert!((tau[1] - (-b[1] * 0.5 + cn[1] * 50f64.tanh())).abs() < 1e-9);
    // Inside the blend: tanh(0.5) = 46 % of Coulomb.
    assert!((tau[2] - (b[2] * 0.005 + cp[2] * 0.5f64.tanh())).abs() < 1e-12);
    assert!((tau[3] - (-b[3] * 0.005 + cn[3] * 0.5f64.tanh())).abs() < 1e-12);
    // At rest: nothing.
    assert_eq!(tau[4], 0.0);
    // Continuous through zero (no chatter): 1e-6 rad/s either side differs by < 0.01 N m.
    let a = ff.torque(&model, &JointVector::repeat(1e-6));
    let z = ff.torque(&model, &JointVector::repeat(-1e-6));
    assert!((a - z).amax() < 0.01, "{}", (a - z).amax());
    assert_eq!(
        FrictionFeedForward::none().torque(&model, &qd_des),
        JointVector::zeros()
    );
}

#[test]
fn full_computed_torque_is_m_v_plus_coriolis_gravity_and_friction() {
    let model = Model::puma560();
    let x = input();
    let tau = ComputedTorqueFull::paper().compute(&model, &x, &limit());
    let v = x.qdd_des + x.position_error() * 400.0 + x.velocity_error() * 20.0;
    let hand = model.inertia(&x.q) * v
        + model.coriolis(&x.q, &x.qd)
        + model.gravity(&x.q)
        + FrictionFeedForward::new().torque(&model, &x.qd_des);
    close(&tau, &hand, 1e-10);
    // Without friction feed-forward it is plain inverse dynamics of v.
    let bare = ComputedTorqueFull::paper()
        .with_friction(FrictionFeedForward::none())
        .compute(&model, &x, &limit());
    close(&bare, &model.rnea(&x.q, &x.qd, &v), 1e-12);
}

#[test]
fn integral_controller_first_tick_and_accumulation() {
    let model = Model::puma560();
    let x = input();
    let mut c = ComputedTorqueIntegral::default();
    let gains = *c.gains();
    let full = ComputedTorqueFull::paper().compute(&model, &x, &limit());
    let m = model.inertia(&x.q);
    // First tick: z = e dt; tau = ct-full + M (ki z).
    let tau = c.compute(&model, &x, &limit());
    let z = x.position_error() * x.dt_s;
    close(c.integral(), &z, 1e-12);
    close(&tau, &(full + m * (z * gains.ki)), 1e-10);
    // 100 ticks at the same error: z = 100 e dt (well inside the clamp).
    for _ in 0..99 {
        c.compute(&model, &x, &limit());
    }
    close(c.integral(), &(x.position_error() * 0.1), 1e-10);
    c.reset();
    assert_eq!(*c.integral(), JointVector::zeros());
}

#[test]
fn integral_is_clamped_and_frozen_in_saturation() {
    let model = Model::puma560();
    let mut x = input();
    // A large steady error: 0.05 rad on every joint, at rest.
    x.qd = JointVector::zeros();
    x.qd_des = JointVector::zeros();
    x.qdd_des = JointVector::zeros();
    x.q_des = x.q + JointVector::repeat(0.05);
    // Limits so high nothing saturates: the integral runs into its clamp. One joint at a time
    // (the others on target, inside the window), so the coupling through M does not saturate
    // another joint.
    let huge = JointVector::repeat(1e4);
    let m = model.inertia(&x.q);
    // No band, so a large error is integrated (the band is tested below).
    let gains = IntegralGains {
        band_rad: f64::INFINITY,
        ..IntegralGains::DEFAULT
    };
    for i in 0..6 {
        let mut y = x;
        y.dt_s = 0.01;
        y.q_des = y.q;
        y.q_des[i] += 0.5;
        let mut c = ComputedTorqueIntegral::new(gains);
        for _ in 0..20_000 {
            c.compute(&model, &y, &huge);
        }
        let torque = m[(i, i)] * gains.ki * c.integral()[i];
        assert!(
            (torque - gains.windup_fraction * 1e4).abs() < 1e-6,
            "joint {}: {torque}",
            i + 1
        );
        // With everything at once, no joint's integral exceeds its clamp either.
        let mut c = ComputedTorqueIntegral::new(gains);
        y.q_des = x.q_des;
        for _ in 0..20_000 {
            c.compute(&model, &y, &huge);
        }
        for j in 0..6 {
            let torque = m[(j, j)] * gains.ki * c.integral()[j];
            assert!(torque.abs() <= gains.windup_fraction * 1e4 + 1e-6);
        }
    }
    // With the real limits the PD part alone saturates every joint (M_ii 400 0.05 >= limit on
    // joints 1-2, and the test makes sure of it below): nothing is integrated.
    let mut c = ComputedTorqueIntegral::new(gains);
    let base = ComputedTorqueFull::paper().compute(&model, &x, &limit());
    for _ in 0..5_000 {
        c.compute(&model, &x, &limit());
    }
    for i in 0..6 {
        if base[i].abs() >= LIMIT[i] {
            assert_eq!(c.integral()[i], 0.0, "joint {} integrated", i + 1);
        } else {
            assert!(c.integral()[i] > 0.0, "joint {} did not integrate", i + 1);
        }
    }
    assert!(base[0].abs() >= LIMIT[0] && base[1].abs() >= LIMIT[1]);
    // Inside the window, and beyond the band, nothing is integrated.
    for error in [
        0.5 * IntegralGains::DEFAULT.window_rad,
        1.5 * IntegralGains::DEFAULT.band_rad,
    ] {
        let mut y = x;
        y.q_des = y.q + JointVector::repeat(error);
        let mut c = ComputedTorqueIntegral::default();
        c.compute(&model, &y, &JointVector::repeat(1e4));
        assert_eq!(*c.integral(), JointVector::zeros(), "error {error}");
    }
}

/// The observer on an arm that is exactly the model plus a constant unknown torque: the
/// estimate converges to that torque with the observer's first-order time constant.
#[test]
fn observer_estimates_a_constant_disturbance() {
    let model = Model::puma560();
    let disturbance = JointVector::new(-3.0, 5.0, -2.0, 0.5, -0.4, 0.3);
    let mut c = ComputedTorqueObserver::paper();
    let dt = 1e-4;
    let mut q = JointVector::new(0.3, 0.9, -1.9, 0.2, 0.6, 0.1);
    let mut qd = JointVector::zeros();
    let q_des = q;
    let mut t = 0.0;
    // First tick: no history, no estimate; the output is full computed torque.
    let x = ControlInput {
        t_s: 0.0,
        dt_s: dt,
        q,
        qd,
        q_des,
        qd_des: JointVector::repeat(1e-3),
        qdd_des: JointVector::zeros(),
        contact: puma_control::ContactInput::NONE,
    };
    let first = c.clone().compute(&model, &x, &limit());
    close(
        &first,
        &ComputedTorqueFull::paper().compute(&model, &x, &limit()),
        1e-10,
    );
    // Integrate the model with the disturbance; a small desired velocity keeps the observer
    // out of its stuck mode. 0.1 s = 5 time constants of the 50 rad/s observer.
    let mut x = x;
    while t < 0.1 {
        x.q = q;
        x.qd = qd;
        x.t_s = t;
        let tau = c.compute(&model, &x, &limit());
        let f = FrictionFeedForward::new().torque(&model, &x.qd_des);
        // The "arm": the model, the disturbance, and exactly the modelled friction.
        let qdd = model
            .forward_dynamics(&q, &qd, &(tau - f + disturbance))
            .unwrap();
        qd += qdd * dt;
        q += qd * dt;
        t += dt;
    }
    // The estimate is minus the disturbance (it is added to the output to cancel it).
    let err = c.estimate() + disturbance;
    assert!(
        err.amax() < 0.01 * disturbance.amax() + 0.02,
        "estimate {} vs {}",
        c.estimate(),
        -disturbance
    );
    c.reset();
    assert_eq!(c.estimate(), JointVector::zeros());
}

#[test]
fn observer_estimate_is_clamped_frozen_in_saturation_and_held_while_stuck() {
    let model = Model::puma560();
    // An arm that does not move at all (blocked) while the controller asks it to.
    let blocked = ControlInput {
        t_s: 0.0,
        dt_s: 1e-3,
        q: poses::nominal(),
        qd: JointVector::zeros(),
        q_des: poses::nominal() + JointVector::repeat(0.004),
        qd_des: JointVector::repeat(0.5),
        qdd_des: JointVector::zeros(),
        contact: puma_control::ContactInput::NONE,
    };
    // Limits out of reach: the estimate charges up to its clamp.
    let huge = JointVector::repeat(200.0);
    let mut c = ComputedTorqueObserver::paper();
    for _ in 0..3000 {
        c.compute(&model, &blocked, &huge);
    }
    for i in 0..6 {
        let bound = c.estimate_fraction * 200.0;
        assert!(
            (c.estimate()[i].abs() - bound).abs() < 1e-9,
            "joint {}: {}",
            i + 1,
            c.estimate()[i]
        );
    }
    // Real limits, a large error: the output saturates at once and the estimate stays where the
    // first (unsaturated) tick left it, far from its clamp.
    let mut far = blocked;
    far.q_des = blocked.q + JointVector::repeat(0.3);
    let mut c = ComputedTorqueObserver::paper();
    c.compute(&model, &far, &limit());
    c.compute(&model, &far, &limit());
    let after_two = c.estimate();
    for _ in 0..2000 {
        c.compute(&model, &far, &limit());
    }
    assert!((c.estimate() - after_two).amax() < 1e-9, "{}", c.estimate());
    // Stuck near the target (zero desired velocity, no motion, error below 1 mrad): held.
    let mut c = ComputedTorqueObserver::paper();
    for _ in 0..200 {
        c.compute(&model, &blocked, &limit());
    }
    let held = c.estimate();
    assert!(held.amax() > 1.0);
    let mut near = blocked;
    near.qd_des = JointVector::zeros();
    near.q_des = near.q + JointVector::repeat(0.5e-3);
    for _ in 0..100 {
        c.compute(&model, &near, &limit());
    }
    assert_eq!(c.estimate(), held);
    // Stuck far from it (4 mrad): the estimate keeps working to break the joint free.
    let mut stuck_far = near;
    stuck_far.q_des = near.q + JointVector::repeat(0.004);
    c.compute(&model, &stuck_far, &limit());
    assert_ne!(c.estimate(), held);
}

#[test]
fn every_controller_by_name() {
    let model = Model::puma560();
    let x = input();
    for kind in ControllerKind::ALL {
        let mut c = AnyController::by_name(kind.name()).unwrap();
        assert_eq!(c.name(), kind.name());
        assert_eq!(c.kind(), kind);
        assert_eq!(kind.name().parse::<ControllerKind>().unwrap(), kind);
        let tau = c.compute(&model, &x, &limit());
        assert!(tau.iter().all(|t| t.is_finite()));
    }
    // The enum dispatches to the same law as the concrete type.
    let mut ct = AnyController::by_name("ct").unwrap();
    close(
        &ct.compute(&model, &x, &limit()),
        &ComputedTorquePaper::paper().compute(&model, &x, &limit()),
        0.0,
    );
    let err = AnyController::by_name("computed-torque").unwrap_err();
    let text = err.to_string();
    assert!(text.contains("\"computed-torque\""), "{text}");
    for name in ControllerKind::NAMES {
        assert!(text.contains(name), "{text}");
    }
    assert_eq!(
        text,
        "unknown controller \"computed-torque\"; valid names: pd, pd-gravity, ct, ct-full, ct-observer, ct-integral, impedance, hybrid, hybrid-osc"
    );
}
