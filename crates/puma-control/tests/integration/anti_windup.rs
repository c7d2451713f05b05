//! Anti-windup: the arm's joints 1-3 are held by their brakes (brakes left applied, or an
//! obstacle: a torque no motor can overcome) for 2.5 s while the controller asks to move them
//! 0.15 rad, so every output saturates; then the brakes release. The integral (or the
//! observer's estimate) must stay bounded, and the error must recover about as fast as full
//! computed torque's, which has nothing to wind up. A naive integral without the clamp and the
//! conditional integration, built here for contrast, overshoots by far more.

#![allow(clippy::needless_range_loop)]

use crate::common;
use common::{Quintic, Rig, DT};
use puma_control::{
    ComputedTorqueFull, ComputedTorqueIntegral, ComputedTorqueObserver, ControlInput, Controller,
    IntegralGains,
};
use puma_model::{JointVector, Model};

/// Full computed torque plus `M ki int(e)` with no anti-windup at all.
struct NaiveIntegral {
    z: JointVector,
}

impl Controller for NaiveIntegral {
    fn name(&self) -> &'static str {
        "naive"
    }
    fn compute(&mut self, model: &Model, input: &ControlInput, limit: &JointVector) -> JointVector {
        self.z += input.position_error() * input.dt_s;
        ComputedTorqueFull::paper().compute(model, input, limit)
            + model.inertia(&input.q) * (self.z * IntegralGains::DEFAULT.ki)
    }
    fn reset(&mut self) {
        self.z = JointVector::zeros();
    }
}

const T_RELEASE: f64 = 2.8;
const T_END: f64 = 5.8;

struct Outcome {
    /// Fraction of the blocked period in which joints 1-3 all asked for at least their limit.
    saturated_fraction: f64,
    /// Largest |integral torque| (or estimate) during the block as a fraction of the limit.
    state_fraction: f64,
    /// Time from the release until every arm joint is within 25 mrad and stays there (s).
    slew_s: f64,
    /// Time from the release until every arm joint is within 2 mrad and stays there (s; the
    /// whole 2 s if never).
    recovery_s: f64,
    /// Largest arm-joint error over the last 0.2 s (rad).
    final_error: f64,
    /// Largest overshoot past the target after the release (rad, arm joints).
    overshoot: f64,
}

/// Runs the blocked scenario; `state` reads the controller's internal torque (integral or
/// estimate, N m per joint) at configuration q.
fn blocked_run<C: Controller>(
    c: &mut C,
    state: impl Fn(&C, &Model, &JointVector) -> JointVector,
) -> Outcome {
    let model = Model::puma560();
    let q0 =
        JointVector::from_fn(|i, _| [-10.0f64, 80.0, -80.0, -10.0, 10.0, -10.0][i].to_radians());
    let step = JointVector::new(0.15, 0.15, 0.15, 0.0, 0.0, 0.0);
    let motion = Quintic {
        q0,
        q1: q0 + step,
        t_start: 0.3,
        duration: 0.5,
    };
    let mut rig = Rig::new(1.0, q0);
    c.reset();
    let (mut blocked_ticks, mut saturated_ticks) = (0usize, 0usize);
    let mut state_fraction: f64 = 0.0;
    let mut last_outside = T_RELEASE;
    let mut last_far = T_RELEASE;
    let mut final_error: f64 = 0.0;
    let mut overshoot: f64 = 0.0;
    let ticks = (T_END / DT).round() as usize;
    for k in 0..ticks {
        let t = k as f64 * DT;
        rig.brakes = (0.2..T_RELEASE).contains(&t);
        let input = rig.control_input(t, &motion);
        let q_des = input.q_des;
        let tau = c.compute(&model, &input, &rig.limit);
        let e = q_des - rig.link_q();
        if t > 1.0 && rig.brakes {
            blocked_ticks += 1;
            if (0..3).all(|i| tau[i].abs() >= rig.limit[i]) {
                saturated_ticks += 1;
            }
            let s = state(c, &model, &input.q);
            for i in 0..3 {
                state_fraction = state_fraction.max(s[i].abs() / rig.limit[i]);
            }
        }
        if t >= T_RELEASE {
            if (0..3).any(|i| e[i].abs() > 2e-3) {
                last_outside = t;
            }
            if (0..3).any(|i| e[i].abs() > 25e-3) {
                last_far = t;
            }
            if t >= T_END - 0.2 {
                for i in 0..3 {
                    final_error = final_error.max(e[i].abs());
                }
            }
            for i in 0..3 {
                // Past the target: the error has the opposite sign of the step.
                overshoot = overshoot.max(-e[i] * step[i].signum());
            }
        }
        rig.apply(&tau);
    }
    Outcome {
        saturated_fraction: saturated_ticks as f64 / blocked_ticks as f64,
        state_fraction,
        slew_s: last_far - T_RELEASE,
        recovery_s: last_outside + DT - T_RELEASE,
        final_error,
        overshoot,
    }
}

/// Measured (the test prints it): all four saturate for the whole block. Full CT (nothing to
/// wind up) is back within 25 mrad 0.175 s after the release with 5 mrad overshoot, then sticks
/// at 19.7 mrad on joint 1 (inside its static-friction band, 29.7 N m against 1460 N m/rad).
/// `ct-integral` holds 6.7 % of the limit through the block, is within 25 mrad after 0.164 s,
/// overshoots 13.4 mrad and is within 2 mrad after 1.28 s, 0.19 mrad at the end. `ct-observer`
/// sits at its 50 % clamp (it learned the brake as a disturbance before the output
/// saturated), within 25 mrad after 0.241 s, overshoots 34 mrad, within 2 mrad after 0.89 s,
/// 0.62 mrad at the end. The naive integral reaches 36 times the torque limit, overshoots by
/// 1.17 rad and needs 2.6 s to come back within 25 mrad.
#[test]
fn integrators_stay_bounded_while_blocked_and_recover_quickly() {
    let full = blocked_run(&mut ComputedTorqueFull::paper(), |_, _, _| {
        JointVector::zeros()
    });
    let int = blocked_run(&mut ComputedTorqueIntegral::default(), |c, model, q| {
        c.integral_torque(model, q)
    });
    let observer = ComputedTorqueObserver::paper();
    let fraction = observer.estimate_fraction;
    let obs = blocked_run(&mut observer.clone(), |c, _, _| c.estimate());
    let naive = blocked_run(
        &mut NaiveIntegral {
            z: JointVector::zeros(),
        },
        |c, model, q| model.inertia(q).diagonal().component_mul(&c.z) * IntegralGains::DEFAULT.ki,
    );

    for (name, o) in [
        ("ct-full", &full),
        ("ct-integral", &int),
        ("ct-observer", &obs),
        ("naive integral", &naive),
    ] {
        eprintln!(
            "{name:15}: saturated {:.0} % of the block, state {:.3} of limit; after release: within 25 mrad in {:.3} s, within 2 mrad in {:.3} s, overshoot {:.2} mrad, final error {:.2} mrad",
            100.0 * o.saturated_fraction,
            o.state_fraction,
            o.slew_s,
            o.recovery_s,
            o.overshoot * 1e3,
            o.final_error * 1e3
        );
    }
    for o in [&full, &int, &obs, &naive] {
        assert!(o.saturated_fraction > 0.99);
    }
    // Bounded while blocked.
    assert!(int.state_fraction <= 1.6 * 0.067);
    assert!(int.state_fraction <= IntegralGains::DEFAULT.windup_fraction);
    assert!(obs.state_fraction <= fraction + 1e-12);
    assert!(naive.state_fraction > 10.0);
    // Recovery once released: as fast as full CT to within 25 mrad, then all the way.
    assert!(int.slew_s <= 1.6 * 0.164 && int.slew_s <= 1.2 * full.slew_s);
    assert!(obs.slew_s <= 1.6 * 0.241);
    assert!(int.overshoot <= 1.6 * 13.4e-3);
    assert!(obs.overshoot <= 1.6 * 34.3e-3);
    assert!(int.recovery_s <= 1.6 * 1.28);
    assert!(obs.recovery_s <= 1.6 * 0.889);
    assert!(int.final_error < 1e-3 && obs.final_error < 1.5e-3);
    // Full CT stays stuck in its stiction band; the naive integral never recovers.
    assert!(full.final_error > 10e-3);
    assert!(naive.overshoot > 0.5 && naive.slew_s > 2.0);
}
