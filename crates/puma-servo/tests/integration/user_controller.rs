//! A controller defined outside the project's crates (here, in this test crate) runs in the
//! loop by value, switches bumplessly with the built-in ones, and is stopped by the supervisor
//! exactly as they are when it returns NaN, saturates or drives the arm into a soft limit.

use crate::common;
use common::sim;
use puma_control::{
    AnyController, ControlInput, Controller, ControllerSet, Extended, NamedController,
};
use puma_hw::{CalibrationOptions, IoConfig, N_JOINTS};
use puma_model::{JointVector, Model};
use puma_servo::{Command, FaultReason, ServoConfig, ServoLoop, ServoState};
use puma_sim::SimulatedArm;

/// What the lab's controller does.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
enum Behaviour {
    /// PD with gravity compensation, stiffer than the paper's on the wrist.
    #[default]
    Nominal,
    /// NaN on joint 3.
    NotANumber,
    /// Ten times joint 1's torque limit, always the same way.
    Saturating,
    /// PD towards a point 0.3 rad beyond joint 1's upper soft limit.
    PastTheLimit,
}

/// A lab's own law.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct LabPd {
    behaviour: Behaviour,
}

impl Controller for LabPd {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn compute(&mut self, model: &Model, i: &ControlInput, limit: &JointVector) -> JointVector {
        let kp = JointVector::new(800.0, 1200.0, 500.0, 60.0, 40.0, 60.0);
        let kd = JointVector::new(25.0, 25.0, 25.0, 6.0, 6.0, 6.0);
        let mut target = i.q_des;
        if self.behaviour == Behaviour::PastTheLimit {
            target[0] = model.upper_limits()[0] + 0.3;
        }
        let mut tau = kp.component_mul(&(target - i.q))
            + kd.component_mul(&(i.qd_des - i.qd))
            + model.gravity(&i.q);
        match self.behaviour {
            Behaviour::NotANumber => tau[2] = f64::NAN,
            Behaviour::Saturating => tau[0] = 10.0 * limit[0],
            _ => {}
        }
        tau
    }

    fn reset(&mut self) {}
}

impl NamedController for LabPd {
    const NAME: &'static str = "lab-pd";
}

type Lab = Extended<LabPd>;

/// A calibrated loop running the built-in `pd-gravity`, holding.
fn holding() -> ServoLoop<SimulatedArm, Lab> {
    let mut s = ServoLoop::new(
        sim(31, &[]),
        Model::puma560(),
        &IoConfig::puma560(),
        Lab::by_name("pd-gravity").unwrap(),
        ServoConfig::default(),
    )
    .unwrap();
    s.calibrate(CalibrationOptions::default()).unwrap();
    assert_eq!(s.state(), ServoState::Holding);
    s.run_for(0.5);
    s
}

/// Switches the holding loop to the lab's controller with `behaviour` and runs until a fault
/// and the arm at rest (at most 10 s). Returns the fault and the farthest any joint went past
/// its soft limits (rad, true angle).
fn switched_to(behaviour: Behaviour) -> (ServoLoop<SimulatedArm, Lab>, Option<FaultReason>, f64) {
    let mut s = holding();
    let mut h = s.take_handle().unwrap();
    h.send(Command::SetController(Box::new(Lab::Lab(LabPd {
        behaviour,
    }))))
    .ok()
    .unwrap();
    let limits = *s.limits();
    let (lower, upper) = (limits.lower_rad, limits.upper_rad);
    let mut beyond: f64 = 0.0;
    s.run_until(10.0, |s| {
        let q = s.arm().true_q();
        for j in 0..N_JOINTS {
            beyond = beyond.max(lower[j] - q[j]).max(q[j] - upper[j]);
        }
        s.state().is_fault() && s.last_fault().is_some_and(|r| r.at_rest)
    });
    let fault = match s.state() {
        ServoState::Fault { reason } => Some(reason),
        _ => None,
    };
    (s, fault, beyond)
}

#[test]
fn a_lab_controller_is_found_by_name_beside_the_built_in_ones() {
    assert_eq!(Lab::by_name("lab-pd").unwrap().name(), "lab-pd");
    assert_eq!(
        Lab::by_name("ct").unwrap(),
        Lab::BuiltIn(AnyController::by_name("ct").unwrap())
    );
    assert!(Lab::names().contains(&"lab-pd") && Lab::names().contains(&"ct-observer"));
    let e = Lab::by_name("lab-pid").unwrap_err();
    assert!(e.to_string().contains("lab-pd"), "{e}");
}

#[test]
fn switching_to_a_lab_controller_and_back_is_bumpless() {
    let mut s = holding();
    let mut h = s.take_handle().unwrap();
    // One DAC step of joint 2 (97.1 N m over 2048 codes) and what the arm does in a tick.
    let quantum = 97.1 / 2048.0;
    for next in [
        Lab::Lab(LabPd::default()),
        Lab::by_name("pd-gravity").unwrap(),
    ] {
        let name = next.name();
        let before = JointVector::from(s.status().tau);
        h.send(Command::SetController(Box::new(next))).ok().unwrap();
        s.run_ticks(1);
        let after = JointVector::from(s.status().tau);
        assert_eq!(s.status().controller, name);
        assert!(
            (after - before).amax() < 2.0 * quantum + 0.5,
            "to {name}: {before} -> {after}"
        );
        s.run_for(1.0);
        assert_eq!(s.state(), ServoState::Holding, "{name}");
        h.collect_garbage();
    }
}

#[test]
fn a_lab_controller_returning_nan_is_stopped_at_once() {
    let (s, fault, _) = switched_to(Behaviour::NotANumber);
    assert_eq!(fault, Some(FaultReason::NonFiniteTorque { joint: 3 }));
    let record = s.last_fault().unwrap();
    assert!(record.at_rest, "{record:?}");
    // Immediate: the amplifiers went off at the fault, the arm never moved far.
    assert!(
        record.stopping_distance_rad.iter().all(|d| d.abs() < 0.05),
        "{record:?}"
    );
}

#[test]
fn a_saturating_lab_controller_is_stopped_by_the_supervisor() {
    let (s, fault, beyond) = switched_to(Behaviour::Saturating);
    let reason = fault.expect("a fault");
    eprintln!("stopped by: {reason}");
    // The request is clipped to the limit, and the arm then runs away on joint 1 under the
    // full torque: whichever check sees it first stops it (the same checks as for any
    // controller).
    assert!(
        matches!(
            reason,
            FaultReason::TorqueSaturation { joint: 1, .. }
                | FaultReason::FollowingError { joint: 1, .. }
                | FaultReason::Collision { joint: 1, .. }
                | FaultReason::Overspeed { joint: 1, .. }
        ),
        "{reason}"
    );
    assert!(s.last_fault().unwrap().at_rest);
    assert!(beyond <= 0.0, "past a soft limit by {beyond} rad");
}

#[test]
fn a_lab_controller_driving_into_a_soft_limit_is_stopped_like_any_other() {
    let (s, fault, beyond) = switched_to(Behaviour::PastTheLimit);
    let reason = fault.expect("a fault");
    eprintln!("stopped by: {reason}");
    // Pushed 1.7 rad off its setpoint, joint 1 meets the following-error bound or the
    // collision check long before its limit; whichever comes first, the arm stops.
    assert!(
        matches!(
            reason,
            FaultReason::SoftLimit { joint: 1, .. }
                | FaultReason::FollowingError { joint: 1, .. }
                | FaultReason::Collision { joint: 1, .. }
                | FaultReason::Overspeed { joint: 1, .. }
                | FaultReason::TorqueSaturation { joint: 1, .. }
        ),
        "{reason}"
    );
    assert!(s.last_fault().unwrap().at_rest);
    assert!(beyond <= 0.0, "past a soft limit by {beyond} rad");
}
