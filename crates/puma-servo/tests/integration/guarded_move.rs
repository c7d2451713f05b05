//! Guarded moves and contact phases on the simulated arm: a 20 mm/s approach to the rubber pad
//! stops at 2 N where the plant's contact begins, its impact peak as the plant's contact force
//! has it; an approach that meets nothing ends at its goal; a sensor gone stale mid-approach
//! stops the arm; a force-controlled phase's figures are those of its ticks.

use crate::common;
use common::{probe_down_at, tooled_model};
use nalgebra::Vector3;
use puma_control::{AnyController, ForceTarget};
use puma_hw::{CalibrationOptions, IoConfig};
use puma_model::{JointVector, Tool};
use puma_servo::{
    Command, ContactGuard, ContactPhaseKind, FaultReason, Rejection, ServoConfig, ServoHandle,
    ServoLoop, ServoState, CONTACT_FILTER_S, CONTACT_THRESHOLD_N,
};
use puma_sim::{FaultKind, Scene, SimOptions, SimulatedArm};
use puma_traj::line::straight_line;
use puma_traj::JointMove;

const PAD_TOP_M: f64 = 0.382;
const TIP_RADIUS_M: f64 = 0.005;
const X_M: f64 = 0.55;
const Y_M: f64 = -0.15;

/// A calibrated, tared loop holding the probe's tip `gap_m` above the pad.
fn above_the_pad(gap_m: f64, controller: &str) -> (ServoLoop<SimulatedArm>, ServoHandle) {
    let model = tooled_model();
    let q0 = probe_down_at(&model, X_M, Y_M, PAD_TOP_M + TIP_RADIUS_M + 0.15);
    let arm = SimulatedArm::new(SimOptions {
        seed: 11,
        initial_q: Some(q0),
        tool: Some(Tool::probe()),
        scene: Scene::pad(),
        ..SimOptions::default()
    });
    let chosen = AnyController::by_name(controller).unwrap();
    let mut servo = ServoLoop::new(
        arm,
        model,
        &IoConfig::puma560(),
        chosen,
        ServoConfig::default(),
    )
    .unwrap();
    let mut handle = servo.take_handle().unwrap();
    servo.calibrate(CalibrationOptions::default()).unwrap();
    servo.run_for(0.3);
    assert!(handle.send(Command::Tare { samples: 200 }).is_ok());
    assert!(servo.run_until(1.0, |s| s.status().wrench.tared));
    let start = JointVector::from(servo.status().q_des);
    let goal = probe_down_at(servo.model(), X_M, Y_M, PAD_TOP_M + TIP_RADIUS_M + gap_m);
    assert!(handle
        .send(Command::Move(Box::new(JointMove::with_duration(
            start, goal, 3.0
        ))))
        .is_ok());
    assert!(servo.run_until(4.0, |s| s.state() == ServoState::Holding));
    servo.run_for(0.5);
    (servo, handle)
}

/// Sends a guarded move straight down by `depth_m` at 20 mm/s, stopping at 2 N.
fn approach(servo: &ServoLoop<SimulatedArm>, handle: &mut ServoHandle, depth_m: f64) -> f64 {
    let start = JointVector::from(servo.status().q_des);
    let (path, profile) = straight_line(
        servo.model(),
        &start,
        &Vector3::new(0.0, 0.0, -depth_m),
        0.02,
        0.2,
        0.01,
    )
    .unwrap();
    assert!(handle
        .send(Command::MoveUntilContact {
            trajectory: Box::new(path),
            guard: ContactGuard::new([0.0, 0.0, -1.0], 2.0).unwrap(),
        })
        .is_ok());
    profile.duration_s()
}

#[test]
fn a_guarded_approach_stops_at_the_pad_with_a_small_impact() {
    let (mut servo, mut handle) = above_the_pad(0.01, "ct-full");
    let duration = approach(&servo, &mut handle, 0.03);
    let mut plant_peak_n = 0.0f64;
    let mut speed_at_contact_m_s = None;
    let tripped = servo.run_until(duration + 1.0, |s| {
        let c = s.arm().plant().contact();
        plant_peak_n = plant_peak_n.max(c.normal_n);
        if c.in_contact() && speed_at_contact_m_s.is_none() {
            let qd = s.arm().plant().state().qd;
            let v = s.model().jacobian(&s.arm().true_q()) * qd;
            speed_at_contact_m_s = Some(Vector3::new(v[0], v[1], v[2]).norm());
        }
        s.state() == ServoState::Holding
    });
    assert!(tripped, "{:?}", servo.state());
    let status = servo.status();
    assert_eq!(status.motion.stop_cause.unwrap(), "contact");
    // Watch the impact ring down, held where contact was made.
    for _ in 0..500 {
        servo.run_ticks(1);
        plant_peak_n = plant_peak_n.max(servo.arm().plant().contact().normal_n);
    }
    let status = servo.status();
    assert_eq!(status.state, ServoState::Holding, "{:?}", status.last_fault);
    let c = status.contact;
    eprintln!("guarded approach: {c:?}; plant peak {plant_peak_n:.3} N");
    assert_eq!(c.kind, ContactPhaseKind::Guarded);
    assert!(c.active);
    // Contact (1 N on the sensor) within a millimetre of the pad's surface: the tip's centre
    // one radius above it, less 1 N / 2e4 N/m of compression.
    let z = c.contact_point_m.unwrap()[2];
    assert!(
        (z - (PAD_TOP_M + TIP_RADIUS_M)).abs() < 1e-3,
        "contact at z = {z:.5} m"
    );
    // At 20 mm/s the approach touched at its cruise speed.
    let v = speed_at_contact_m_s.unwrap();
    assert!((v - 0.02).abs() < 0.004, "speed at contact {v} m/s");
    // The impact peak the loop measured is the plant's, within the sensor's noise and its
    // 1 kHz sampling; at 20 mm/s on the pad it stays under the 10 N target.
    assert!(
        (c.peak_force_n - plant_peak_n).abs() < 0.1 * plant_peak_n + 0.5,
        "loop {} N vs plant {plant_peak_n} N",
        c.peak_force_n
    );
    assert!(c.peak_force_n > 2.0 && c.peak_force_n < 10.0, "{c:?}");
    assert!(c.contact_t_s.unwrap() >= c.start_t_s);
}

#[test]
fn a_guarded_approach_that_meets_nothing_ends_at_its_goal() {
    let (mut servo, mut handle) = above_the_pad(0.03, "ct-full");
    let duration = approach(&servo, &mut handle, 0.01);
    assert!(servo.run_until(duration + 1.0, |s| s.state() == ServoState::Holding));
    let status = servo.status();
    assert_eq!(status.motion.stop_cause, None);
    assert_eq!(status.contact.contact_t_s, None);
    assert!(status.contact.peak_force_n < CONTACT_THRESHOLD_N);
    assert!(!servo.arm().plant().contact().in_contact());
}

#[test]
fn a_sensor_gone_stale_mid_approach_stops_the_arm() {
    for kind in [FaultKind::WrenchStale, FaultKind::WrenchError] {
        let (mut servo, mut handle) = above_the_pad(0.02, "ct-full");
        approach(&servo, &mut handle, 0.03);
        servo.run_for(0.3);
        assert_eq!(servo.state(), ServoState::Moving);
        servo.arm_mut().inject_now(kind, None);
        assert!(servo.run_until(3.0, |s| s.state().is_fault()));
        assert!(servo.run_until_settled(10.0));
        match servo.state() {
            ServoState::Fault {
                reason: FaultReason::WrenchStale { .. },
            } => {}
            other => panic!("{kind:?}: expected wrench-stale, got {other:?}"),
        }
        // Blind, it never reached the pad.
        assert!(!servo.arm().plant().contact().in_contact());
    }
}

#[test]
fn a_guard_needs_a_valid_direction() {
    let (mut servo, mut handle) = above_the_pad(0.02, "ct-full");
    let start = JointVector::from(servo.status().q_des);
    let bad = ContactGuard {
        direction: [0.0, 0.0, -3.0],
        threshold_n: 2.0,
    };
    let path = JointMove::with_duration(start, start, 0.5);
    assert!(handle
        .send(Command::MoveUntilContact {
            trajectory: Box::new(path),
            guard: bad,
        })
        .is_ok());
    servo.run_for(0.01);
    assert_eq!(
        servo.status().last_rejection,
        Some(Rejection::InvalidContactGuard)
    );
    assert_eq!(servo.state(), ServoState::Holding);
}

/// A press at 10 N with hybrid control: the phase's figures against the same figures computed
/// here from every tick's status (the tool's applied force on base z, the loop's in-contact
/// flag), and the release holds where the arm is.
#[test]
fn a_force_phase_figures_are_those_of_its_ticks_and_the_release_does_not_jump() {
    let (mut servo, mut handle) = above_the_pad(0.01, "hybrid");
    let duration = approach(&servo, &mut handle, 0.03);
    assert!(servo.run_until(duration + 1.0, |s| s.state() == ServoState::Holding));
    servo.run_for(0.2);
    assert!(handle
        .send(Command::SetForceTarget(Some(ForceTarget::press_down(10.0))))
        .is_ok());
    let (mut n, mut sum_sq, mut max_err, mut in_contact_ticks) = (0u64, 0.0, 0.0f64, 0u64);
    let mut filtered_n = 0.0;
    for _ in 0..2000 {
        servo.run_ticks(1);
        let s = servo.status();
        assert!(s.force_controlled);
        let err = (10.0 + s.wrench.applied_base[2]).abs();
        n += 1;
        sum_sq += err * err;
        max_err = max_err.max(err);
        // The 5 ms low-pass that decides contact, from the first tick's value.
        let alpha = if n == 1 {
            1.0
        } else {
            0.001 / (CONTACT_FILTER_S + 0.001)
        };
        filtered_n += alpha * (-s.wrench.applied_base[2] - filtered_n);
        if filtered_n >= CONTACT_THRESHOLD_N {
            in_contact_ticks += 1;
        }
    }
    let c = servo.status().contact;
    eprintln!("press: {c:?}");
    assert_eq!(c.kind, ContactPhaseKind::ForceControlled);
    assert_eq!(c.ticks, n);
    assert!((c.set_point_n - 10.0).abs() < 1e-12);
    let rms = (sum_sq / n as f64).sqrt();
    assert!(
        (c.force_rms_error_n - rms).abs() < 1e-6,
        "{} vs {rms}",
        c.force_rms_error_n
    );
    assert!((c.force_max_error_n - max_err).abs() < 1e-9);
    assert!((c.in_contact_s - in_contact_ticks as f64 * 1e-3).abs() < 1e-6);
    assert_eq!(c.contact_losses, 0, "{c:?}");
    // Regulated: the plant's force at the set-point.
    let plant_n = servo.arm().plant().contact().normal_n;
    assert!((plant_n - 10.0).abs() < 1.5, "plant {plant_n} N");

    assert!(handle.send(Command::SetForceTarget(None)).is_ok());
    servo.run_ticks(1);
    let s = servo.status();
    assert!(!s.force_controlled && !s.contact.active);
    // Position control takes over where the arm is: the setpoint is the measurement.
    let jump = (JointVector::from(s.q_des) - JointVector::from(s.q)).amax();
    assert!(jump < 1e-3, "{jump}");
    servo.run_for(0.5);
    assert_eq!(servo.state(), ServoState::Holding);
}
