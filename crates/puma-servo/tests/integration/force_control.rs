//! Force control closed through the whole stack on the simulated arm: the probe pressed on the
//! rubber pad at a 10 N set-point, by hybrid position/force control (both motion laws) and by
//! impedance control with the set-point pushed open loop. Hybrid control regulates the force
//! the plant's contact model produces (the truth, not the loop's estimate); impedance control,
//! without force feedback, misses it (the joints' friction is outside its loop).

use crate::common;
use common::{probe_down_at, tooled_model};
use puma_control::{AnyController, ForceTarget};
use puma_hw::{CalibrationOptions, IoConfig};
use puma_model::{JointVector, Tool};
use puma_servo::{Command, ServoConfig, ServoLoop, ServoState};
use puma_sim::{Scene, SimOptions, SimulatedArm};
use puma_traj::JointMove;

const PAD_TOP_M: f64 = 0.382;
const TIP_RADIUS_M: f64 = 0.005;

/// Calibrates 150 mm above the pad, tares, descends to 1 mm above it, switches to
/// `controller`, sets the 10 N force target and presses for `seconds`: returns the plant's
/// normal force (mean over the last second) and the loop's state.
fn press(controller: &str, seconds: f64) -> (f64, ServoState) {
    let model = tooled_model();
    let q0 = probe_down_at(&model, 0.55, -0.15, PAD_TOP_M + TIP_RADIUS_M + 0.15);
    let arm = SimulatedArm::new(SimOptions {
        seed: 9,
        initial_q: Some(q0),
        tool: Some(Tool::probe()),
        scene: Scene::pad(),
        ..SimOptions::default()
    });
    let ct = AnyController::by_name("ct-full").unwrap();
    let mut servo =
        ServoLoop::new(arm, model, &IoConfig::puma560(), ct, ServoConfig::default()).unwrap();
    let mut handle = servo.take_handle().unwrap();
    servo.calibrate(CalibrationOptions::default()).unwrap();
    servo.run_for(0.3);
    assert!(handle.send(Command::Tare { samples: 200 }).is_ok());
    assert!(servo.run_until(1.0, |s| s.status().wrench.tared));
    let start = JointVector::from(servo.status().q_des);
    let goal = probe_down_at(servo.model(), 0.55, -0.15, PAD_TOP_M + TIP_RADIUS_M + 0.001);
    assert!(handle
        .send(Command::Move(Box::new(JointMove::with_duration(
            start, goal, 3.0
        ))))
        .is_ok());
    assert!(servo.run_until(4.5, |s| s.state() == ServoState::Holding));
    servo.run_for(0.3);
    let chosen = AnyController::by_name(controller).unwrap();
    assert!(handle
        .send(Command::SetController(Box::new(chosen)))
        .is_ok());
    servo.run_for(0.3);
    assert!(handle
        .send(Command::SetForceTarget(Some(ForceTarget::press_down(10.0))))
        .is_ok());
    servo.run_for(seconds - 1.0);
    let mut sum = 0.0;
    let n = 1000;
    for _ in 0..n {
        servo.run_ticks(1);
        sum += servo.arm().plant().contact().normal_n;
    }
    (sum / n as f64, servo.state())
}

#[test]
fn hybrid_control_regulates_the_pads_force_and_impedance_misses_it() {
    let mut errors = Vec::new();
    for controller in ["hybrid", "hybrid-osc", "impedance"] {
        let (force, state) = press(
            controller,
            if controller == "hybrid-osc" { 6.0 } else { 3.0 },
        );
        eprintln!("{controller}: mean normal force {force:.3} N, {state:?}");
        assert_eq!(state, ServoState::Holding, "{controller}");
        errors.push((force - 10.0).abs());
    }
    assert!(errors[0] < 1.0, "hybrid: {:?}", errors);
    assert!(errors[1] < 1.0, "hybrid-osc: {:?}", errors);
    assert!(
        errors[2] > 2.0 * errors[0],
        "impedance no better than hybrid: {errors:?}"
    );
}
