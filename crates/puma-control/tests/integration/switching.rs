//! Run-time switching between the controllers in a [`ControllerSlot`] (the servo loop's):
//! bumpless transfer on the simulated arm for every ordered pair, the transfer's exponential
//! decay, integrator resets, and names.

#![allow(clippy::needless_range_loop)]

use crate::common;
use common::{actuators, test_motion, Rig, DT};
use puma_control::{
    AnyController, BumplessTransfer, ComputedTorqueFull, ControlInput, Controller, ControllerKind,
    ControllerSlot,
};
use puma_model::{JointVector, Model};

struct SwitchRun {
    /// |tau(switch tick) - tau(previous tick)| per joint (N m).
    jump: JointVector,
    /// Largest tick-to-tick change after the switch, as a fraction of the joint's limit.
    worst_after: f64,
    /// Largest |error| over the 0.55 s after the switch (rad).
    error_after: f64,
}

/// Runs the test motion with `from` active, switches to `to` in the middle of the motion
/// (t = 1.05 s, near peak velocity), and carries on for 0.55 s.
fn switch_mid_motion(from: ControllerKind, to: ControllerKind, time_constant_s: f64) -> SwitchRun {
    let model = Model::puma560();
    let motion = test_motion();
    let mut rig = Rig::new(1.0, motion.q0);
    let mut sw = ControllerSlot::new(AnyController::from_kind(from), time_constant_s);
    let k_switch = 1050;
    let mut prev = JointVector::zeros();
    let mut out = SwitchRun {
        jump: JointVector::zeros(),
        worst_after: 0.0,
        error_after: 0.0,
    };
    for k in 0..1600 {
        let t = k as f64 * DT;
        let input = rig.control_input(t, &motion);
        let q_des = input.q_des;
        if k == k_switch {
            let old = sw.replace(AnyController::from_kind(to));
            assert_eq!(old.kind(), from);
        }
        let tau = sw.request(&model, &input, &rig.limit);
        if k == k_switch {
            assert_eq!(sw.controller().kind(), to);
            assert_eq!(sw.name(), to.name());
            out.jump = (tau - prev).abs();
        } else if k > k_switch {
            let change = (tau - prev).abs().component_div(&rig.limit).max();
            out.worst_after = out.worst_after.max(change);
            out.error_after = out.error_after.max((q_des - rig.link_q()).amax());
        }
        prev = tau;
        rig.apply(&tau);
    }
    out
}

/// At the switch tick the commanded torque is the one of the tick before (no change but
/// rounding);
/// without the transfer it jumps by up to 55 N m
/// (pd-gravity -> ct-full on joint 1, 97 % of its limit). After the switch no tick changes the
/// torque by more than 3.2 % of a joint's limit (pd -> ct-observer: the observer takes up the
/// decaying transfer torque as a disturbance, 20 ms instead of 100 ms).
#[test]
fn every_pair_switches_without_a_torque_jump() {
    for from in ControllerKind::ALL {
        for to in ControllerKind::ALL {
            if from == to {
                continue;
            }
            let smooth = switch_mid_motion(from, to, BumplessTransfer::DEFAULT_TIME_CONSTANT_S);
            let abrupt = switch_mid_motion(from, to, 0.0);
            let pair = format!("{} -> {}", from.name(), to.name());
            eprintln!(
                "{pair:26}: jump {:.4} N m with transfer, {:.3} N m without; worst later tick {:.4} of limit; max error after {:.2} mrad",
                smooth.jump.max(),
                abrupt.jump.max(),
                smooth.worst_after,
                smooth.error_after * 1e3
            );
            // (up to rounding: new + (last - new))
            assert!(smooth.jump.max() < 1e-9, "{pair}: {}", smooth.jump);
            for i in 0..6 {
                // Where the two laws differ by more than 2 N m, the transfer removes at least
                // 95 % of the jump (98.9 % in the worst case measured, ct -> pd-gravity joint 2).
                if abrupt.jump[i] > 2.0 {
                    assert!(
                        smooth.jump[i] < 0.05 * abrupt.jump[i],
                        "{pair} joint {}: {} vs {}",
                        i + 1,
                        smooth.jump[i],
                        abrupt.jump[i]
                    );
                }
            }
            // The Cartesian laws act through J^T (impedance, hybrid) or with stiff task-space
            // gains (hybrid-osc): they pull an error the other law left (up to 57 mrad, some
            // 30 mm at the tool) back at their own bandwidth, up to 7.6 % of a limit per tick
            // (pd -> hybrid-osc, measured), and they lag this fast joint motion (impedance up
            // to 107 mrad on joint 3, the closed-loop test's figure): still no jump at the switch.
            let cartesian = |k: ControllerKind| {
                matches!(
                    k,
                    ControllerKind::Impedance
                        | ControllerKind::Hybrid
                        | ControllerKind::HybridOperationalSpace
                )
            };
            let either = cartesian(from) || cartesian(to);
            let bound = if either { 0.1 } else { 0.05 };
            assert!(smooth.worst_after < bound, "{pair}: {}", smooth.worst_after);
            let error_bound = if either { 0.2 } else { 0.09 };
            assert!(
                smooth.error_after < error_bound,
                "{pair}: {}",
                smooth.error_after
            );
        }
    }
    // The laws do differ a lot mid-motion: PD-with-gravity vs full CT by over 50 N m.
    let abrupt = switch_mid_motion(
        ControllerKind::PdGravity,
        ControllerKind::ComputedTorqueFull,
        0.0,
    );
    assert!(abrupt.jump.max() > 50.0);
}

fn fixed_input(t: f64) -> ControlInput {
    ControlInput {
        t_s: t,
        dt_s: 1e-3,
        q: JointVector::new(0.3, 0.9, -1.9, 0.2, 0.6, 0.1),
        qd: JointVector::new(0.4, -0.3, 0.5, -0.6, 0.2, 0.7),
        // Errors of 8-20 mrad: inside the integral's band.
        q_des: JointVector::new(0.31, 0.892, -1.888, 0.19, 0.62, 0.115),
        qd_des: JointVector::new(0.41, -0.32, 0.47, -0.58, 0.21, 0.73),
        qdd_des: JointVector::new(1.2, -0.8, 2.0, -1.5, 0.6, 0.9),
        contact: puma_control::ContactInput::NONE,
    }
}

#[test]
fn transfer_decays_exponentially_with_the_time_constant() {
    let model = Model::puma560();
    let limit = actuators().1;
    for tc in [0.1, 0.25] {
        let mut sw = ControllerSlot::new(AnyController::by_name("pd").unwrap(), tc);
        assert_eq!(sw.time_constant(), tc);
        let x = fixed_input(0.0);
        let pd = sw.request(&model, &x, &limit);
        sw.replace(AnyController::by_name("ct-full").unwrap());
        let at_switch = sw.request(&model, &x, &limit);
        let full = ComputedTorqueFull::paper().compute(&model, &x, &limit);
        // At the switch tick the output is the old law's, and the transfer is the difference.
        assert!((at_switch - pd).amax() < 1e-9);
        let d0 = pd - full;
        assert!((sw.transfer_torque() - d0).amax() < 1e-9);
        assert!(d0.amax() > 10.0);
        for n in 1..=300 {
            let tau = sw.request(&model, &fixed_input(n as f64 * 1e-3), &limit);
            let expected = d0 * (-(n as f64) * 1e-3 / tc).exp();
            assert!((sw.transfer_torque() - expected).amax() < 1e-9, "tick {n}");
            assert!((tau - (full + expected)).amax() < 1e-9, "tick {n}");
        }
    }
    // Time constant 0: no transfer, the output jumps to the new law.
    let mut sw = ControllerSlot::new(AnyController::from_kind(ControllerKind::Pd), 0.0);
    let x = fixed_input(0.0);
    sw.request(&model, &x, &limit);
    sw.replace(AnyController::from_kind(ControllerKind::ComputedTorqueFull));
    let tau = sw.request(&model, &x, &limit);
    let full = ComputedTorqueFull::paper().compute(&model, &x, &limit);
    assert!((tau - full).amax() < 1e-12);
    assert_eq!(*sw.transfer_torque(), JointVector::zeros());
}

#[test]
fn the_controller_switched_to_starts_with_empty_integrators() {
    let model = Model::puma560();
    // Limits out of reach, so conditional integration does not hold anything back.
    let limit = JointVector::repeat(1e4);
    let x = fixed_input(0.0);
    let integral = |c: &AnyController| match c {
        AnyController::ComputedTorqueIntegral(c) => *c.integral(),
        _ => unreachable!(),
    };
    let estimate = |c: &AnyController| match c {
        AnyController::ComputedTorqueObserver(c) => c.estimate(),
        _ => unreachable!(),
    };
    let mut sw = ControllerSlot::new(
        AnyController::from_kind(ControllerKind::ComputedTorqueIntegral),
        0.1,
    );
    for _ in 0..500 {
        sw.request(&model, &x, &limit);
    }
    assert!(integral(sw.controller()).amax() > 1e-3);
    // Away to the observer, charge it, and back to the very controller that was charged: each
    // starts from nothing when it is switched to.
    let charged_integral = sw.replace(AnyController::from_kind(
        ControllerKind::ComputedTorqueObserver,
    ));
    assert!(
        integral(&charged_integral).amax() > 1e-3,
        "the old one comes back as it was"
    );
    let mut moving = x;
    for k in 0..200 {
        moving.qd = x.qd * (1.0 + 0.01 * k as f64);
        sw.request(&model, &moving, &limit);
    }
    assert!(estimate(sw.controller()).amax() > 0.1);
    let charged_observer = sw.replace(charged_integral);
    sw.request(&model, &x, &limit);
    let e = x.position_error() * x.dt_s;
    assert!(
        (integral(sw.controller()) - e).amax() < 1e-15,
        "{}",
        integral(sw.controller())
    );
    sw.replace(charged_observer);
    sw.request(&model, &x, &limit);
    assert_eq!(
        estimate(sw.controller()),
        JointVector::zeros(),
        "first tick after a reset: no history"
    );
    // reset(): the arm is driven from rest, so the controller and any transfer start empty.
    assert!(sw.transfer_torque().amax() > 0.0);
    sw.reset();
    assert_eq!(*sw.transfer_torque(), JointVector::zeros());
}

#[test]
fn names_and_unknown_names() {
    let sw = ControllerSlot::new(AnyController::by_name("ct").unwrap(), 0.1);
    assert_eq!(sw.name(), "ct");
    assert_eq!(sw.controller().kind(), ControllerKind::ComputedTorque);
    let err = AnyController::by_name("computed_torque").unwrap_err();
    assert_eq!(
        err.to_string(),
        "unknown controller \"computed_torque\"; valid names: pd, pd-gravity, ct, ct-full, ct-observer, ct-integral, impedance, hybrid, hybrid-osc"
    );
    assert_eq!(AnyController::by_name("PD").unwrap_err().name, "PD");
    for (kind, name) in ControllerKind::ALL.iter().zip(ControllerKind::NAMES) {
        assert_eq!(kind.name(), name);
        assert_eq!(AnyController::by_name(name).unwrap().kind(), *kind);
        assert_eq!(format!("{kind}"), name);
    }
}
