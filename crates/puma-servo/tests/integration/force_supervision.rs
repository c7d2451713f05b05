//! The supervisor's wrist-sensor checks with the tool in contact with the table: every new
//! fault injected mid-contact ends in a safe stop with its named reason; pressing on the table
//! is not a collision, an obstacle against a joint still is; a stop drops the force target;
//! the sensor commands are refused with their reasons.

use crate::common;
use common::{probe_down_at, tooled_model};
use puma_control::{AnyController, ForceTarget};
use puma_hw::{ArmIo, CalibrationOptions, CycleClock, IoConfig, IoError, RawInputs, RawOutputs};
use puma_model::{JointVector, Model, Tool};
use puma_servo::{
    Command, FaultReason, Rejection, ServoConfig, ServoHandle, ServoLoop, ServoState,
};
use puma_sim::{FaultKind, Scene, SimOptions, SimulatedArm};
use puma_traj::JointMove;

/// Table top (hard, 2e5 N/m) at z = 0.372 m; the pad's top (2e4 N/m) at 0.382 m, over
/// x 0.35..0.75, y -0.30..0.
const HARD_TOP_M: f64 = 0.372;
const PAD_TOP_M: f64 = 0.382;
const TIP_RADIUS_M: f64 = 0.005;
/// The calibration turns each joint up to one motor revolution to find its index pulse (joint
/// 3: 2 pi / 53.7 rad, some 50 mm at the tip): it starts well clear of the table.
const CALIBRATION_HEIGHT_M: f64 = 0.15;

/// A calibrated loop holding the probe where the arm powered on.
fn above<A: ArmIo + CycleClock>(arm: A, model: Model) -> ServoLoop<A> {
    let controller = AnyController::by_name("ct-full").unwrap();
    let mut servo = ServoLoop::new(
        arm,
        model,
        &IoConfig::puma560(),
        controller,
        ServoConfig::default(),
    )
    .unwrap();
    servo.calibrate(CalibrationOptions::default()).unwrap();
    servo.run_for(0.3);
    servo
}

fn sim_above(scene: Scene, surface_top_m: f64, faults: &[&str]) -> SimulatedArm {
    let model = tooled_model();
    let q0 = probe_down_at(
        &model,
        0.55,
        -0.15,
        surface_top_m + TIP_RADIUS_M + CALIBRATION_HEIGHT_M,
    );
    SimulatedArm::new(SimOptions {
        seed: 5,
        initial_q: Some(q0),
        tool: Some(Tool::probe()),
        scene,
        faults: faults.iter().map(|f| f.parse().unwrap()).collect(),
        ..SimOptions::default()
    })
}

/// Tares, then moves the tip's centre to `depth_m` below the surface (negative: above it) in
/// `seconds`, and returns whether the move ended holding.
fn tare_and_descend<A: ArmIo + CycleClock>(
    servo: &mut ServoLoop<A>,
    handle: &mut ServoHandle,
    surface_top_m: f64,
    depth_m: f64,
    seconds: f64,
) -> bool {
    assert!(handle.send(Command::Tare { samples: 100 }).is_ok());
    assert!(servo.run_until(1.0, |s| s.status().wrench.tared));
    let start = JointVector::from(servo.status().q_des);
    let goal = probe_down_at(
        servo.model(),
        0.55,
        -0.15,
        surface_top_m + TIP_RADIUS_M - depth_m,
    );
    assert!(handle
        .send(Command::Move(Box::new(JointMove::with_duration(
            start, goal, seconds
        ))))
        .is_ok());
    let done = servo.run_until(seconds + 1.5, |s| {
        s.state() == ServoState::Holding || s.state().is_fault()
    });
    done && servo.state() == ServoState::Holding
}

/// A tared loop holding the probe 0.5 mm into the pad (a few newtons), checked in contact.
fn pressing_the_pad() -> (ServoLoop<SimulatedArm>, ServoHandle) {
    let mut servo = above(sim_above(Scene::pad(), PAD_TOP_M, &[]), tooled_model());
    let mut handle = servo.take_handle().unwrap();
    assert!(tare_and_descend(
        &mut servo,
        &mut handle,
        PAD_TOP_M,
        0.0005,
        3.0
    ));
    assert!(servo.arm().plant().contact().in_contact(), "mid-contact");
    (servo, handle)
}

/// Sends a 1 s move of joint 6 by 0.2 rad from the loop's setpoint.
fn turn_the_wrist<A: ArmIo + CycleClock>(servo: &ServoLoop<A>, handle: &mut ServoHandle) {
    let start = JointVector::from(servo.status().q_des);
    let goal = start + JointVector::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.2);
    assert!(handle
        .send(Command::Move(Box::new(JointMove::with_duration(
            start, goal, 1.0
        ))))
        .is_ok());
}

/// Runs until the fault record closes (the arm at rest after the fault), then checks the
/// arm is safe: in a fault, no torque.
fn ends_safe<A: ArmIo + CycleClock>(servo: &mut ServoLoop<A>) -> FaultReason {
    servo.run_for(0.05);
    assert!(
        servo.run_until(6.0, |s| s.state().is_fault()),
        "{:?}",
        servo.state()
    );
    assert!(servo.run_until_settled(10.0));
    let status = servo.status();
    assert_eq!(status.tau, [0.0; 6], "amplifiers off: no torque");
    assert!(!status.force_controlled, "a fault drops the force target");
    match status.state {
        ServoState::Fault { reason } => reason,
        other => panic!("not in a fault: {other:?}"),
    }
}

#[test]
fn pressing_the_table_hard_is_not_a_collision_and_the_wrench_is_measured() {
    let mut servo = above(sim_above(Scene::table(), HARD_TOP_M, &[]), tooled_model());
    let mut handle = servo.take_handle().unwrap();
    assert!(tare_and_descend(
        &mut servo,
        &mut handle,
        HARD_TOP_M,
        0.010,
        3.0
    ));
    servo.run_for(1.0);
    let status = servo.status();
    assert_eq!(status.state, ServoState::Holding, "{:?}", status.last_fault);
    let contact = servo.arm().plant().contact();
    assert!(
        contact.in_contact() && contact.normal_n > 40.0,
        "{contact:?}"
    );
    // The loop's contact wrench (tool on the world) is the plant's contact force turned
    // round, within the sensor's noise and the tare's.
    let applied = status.wrench.applied_base;
    assert!(
        (applied[2] + contact.force_n.z).abs() < 0.5,
        "loop {applied:?} vs plant {:?}",
        contact.force_n
    );
}

#[test]
fn pressing_too_hard_is_excess_force_on_fz() {
    let mut servo = above(sim_above(Scene::table(), HARD_TOP_M, &[]), tooled_model());
    let mut handle = servo.take_handle().unwrap();
    // ct-full's stiffness at the tip is about 7 kN/m (6 mm deep commanded: 43 N): 20 mm
    // deep is beyond the 80 N limit.
    tare_and_descend(&mut servo, &mut handle, HARD_TOP_M, 0.02, 3.0);
    match ends_safe(&mut servo) {
        FaultReason::ExcessForce { axis, value, limit } => {
            assert_eq!(axis, puma_servo::safety::WrenchAxis::Fz);
            assert!(value.abs() > limit && limit == 80.0, "{value} vs {limit}");
        }
        other => panic!("expected excess-force, got {other}"),
    }
}

#[test]
fn a_stale_sensor_under_force_control_stops_the_arm() {
    for kind in [FaultKind::WrenchStale, FaultKind::WrenchError] {
        let (mut servo, mut handle) = pressing_the_pad();
        assert!(handle
            .send(Command::SetForceTarget(Some(ForceTarget::press_down(5.0))))
            .is_ok());
        servo.run_for(0.2);
        assert!(servo.status().force_controlled);
        // Position-controlled motions are not stopped by a stale sensor: only force control
        // depends on it.
        servo.arm_mut().inject_now(kind, None);
        match ends_safe(&mut servo) {
            FaultReason::WrenchStale {
                since_sample_s,
                limit_s,
            } => assert!(since_sample_s > limit_s, "{kind:?}"),
            other => panic!("{kind:?}: expected wrench-stale, got {other}"),
        }
    }
}

#[test]
fn a_stale_sensor_without_a_force_target_is_no_fault() {
    let (mut servo, _handle) = pressing_the_pad();
    servo.arm_mut().inject_now(FaultKind::WrenchStale, None);
    servo.run_for(0.5);
    let status = servo.status();
    assert_eq!(status.state, ServoState::Holding);
    assert!(status.wrench.since_sample_s > 0.4);
}

/// The simulated arm whose wrist sensor reads the end of its Fz range from `at_s` on.
struct SaturatesAt {
    arm: SimulatedArm,
    at_s: f64,
}

impl ArmIo for SaturatesAt {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        let mut inputs = self.arm.read_inputs()?;
        if inputs.timestamp_ns as f64 * 1e-9 >= self.at_s {
            if let Some(w) = inputs.wrench.as_mut() {
                w.saturated[2] = true;
                w.counts[2] = 400_000_000;
            }
        }
        Ok(inputs)
    }
    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError> {
        self.arm.write_outputs(outputs)
    }
}

impl CycleClock for SaturatesAt {
    fn now_ns(&self) -> u64 {
        self.arm.now_ns()
    }
    fn wait_until(&mut self, deadline_ns: u64) {
        self.arm.wait_until(deadline_ns)
    }
}

#[test]
fn a_saturated_sensor_stops_the_arm_with_its_axis() {
    let arm = SaturatesAt {
        arm: sim_above(Scene::pad(), PAD_TOP_M, &[]),
        at_s: f64::INFINITY,
    };
    let mut servo = above(arm, tooled_model());
    let mut handle = servo.take_handle().unwrap();
    assert!(tare_and_descend(
        &mut servo,
        &mut handle,
        PAD_TOP_M,
        0.0005,
        3.0
    ));
    assert!(
        servo.arm().arm.plant().contact().in_contact(),
        "mid-contact"
    );
    let now = servo.status().t_s;
    servo.arm_mut().at_s = now + 0.1;
    match ends_safe(&mut servo) {
        FaultReason::WrenchSaturated { axis, value } => {
            assert_eq!(axis, puma_servo::safety::WrenchAxis::Fz);
            assert_eq!(value, 400.0);
        }
        other => panic!("expected wrench-saturated, got {other}"),
    }
}

#[test]
fn an_obstacle_on_a_joint_during_contact_is_still_a_collision() {
    let (mut servo, mut handle) = pressing_the_pad();
    // Slide along x on the pad, and an obstacle stops joint 1 on the way.
    let start = JointVector::from(servo.status().q_des);
    let goal = probe_down_at(
        servo.model(),
        0.65,
        -0.15,
        PAD_TOP_M + TIP_RADIUS_M - 0.0005,
    );
    assert!(handle
        .send(Command::Move(Box::new(JointMove::with_duration(
            start, goal, 2.0
        ))))
        .is_ok());
    servo.run_for(0.8);
    servo.arm_mut().inject_now(FaultKind::Collision, Some(1));
    match ends_safe(&mut servo) {
        FaultReason::Collision { joint, .. } => assert_eq!(joint, 1),
        other => panic!("expected collision, got {other}"),
    }
}

#[test]
fn sensor_commands_are_refused_with_their_reasons() {
    // No sensor: tare and force targets refused.
    let arm = SimulatedArm::new(SimOptions {
        initial_q: Some(JointVector::new(0.1, 1.2, -1.9, 0.2, 0.5, 0.1)),
        ..SimOptions::default()
    });
    let mut servo = above(arm, Model::puma560());
    let mut handle = servo.take_handle().unwrap();
    assert!(handle.send(Command::Tare { samples: 10 }).is_ok());
    servo.run_for(0.01);
    assert_eq!(
        servo.status().last_rejection,
        Some(Rejection::NoWrenchSensor)
    );

    // A sensor, not tared: a force target is refused; tare while moving is refused.
    let mut servo = above(sim_above(Scene::pad(), PAD_TOP_M, &[]), tooled_model());
    let mut handle = servo.take_handle().unwrap();
    assert!(handle
        .send(Command::SetForceTarget(Some(ForceTarget::press_down(5.0))))
        .is_ok());
    servo.run_for(0.01);
    assert_eq!(servo.status().last_rejection, Some(Rejection::NotTared));
    turn_the_wrist(&servo, &mut handle);
    servo.run_for(0.3);
    assert!(handle.send(Command::Tare { samples: 10 }).is_ok());
    servo.run_for(0.01);
    assert!(matches!(
        servo.status().last_rejection,
        Some(Rejection::Busy { state: "moving" })
    ));
    assert!(servo.run_until(2.0, |s| s.state() == ServoState::Holding));
    assert!(handle.send(Command::Tare { samples: 50 }).is_ok());
    assert!(servo.run_until(1.0, |s| s.status().wrench.tared));
    // A bad target.
    let mut bad = ForceTarget::press_down(5.0);
    bad.wrench.force_n.z = f64::NAN;
    assert!(handle.send(Command::SetForceTarget(Some(bad))).is_ok());
    servo.run_for(0.01);
    assert_eq!(
        servo.status().last_rejection,
        Some(Rejection::InvalidForceTarget)
    );
    // A stop drops the force target.
    assert!(handle
        .send(Command::SetForceTarget(Some(ForceTarget::press_down(5.0))))
        .is_ok());
    servo.run_for(0.01);
    assert!(servo.status().force_controlled);
    turn_the_wrist(&servo, &mut handle);
    servo.run_for(0.2);
    assert!(servo.status().force_controlled, "kept across a move");
    assert!(handle.send(Command::Stop).is_ok());
    servo.run_for(0.01);
    assert!(!servo.status().force_controlled, "dropped by the stop");
}
