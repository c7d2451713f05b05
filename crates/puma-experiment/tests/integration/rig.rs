//! A lab's controller, defined here, through the project's rigs: the fault campaign's verdict
//! on every injectable fault, as for the built-in controllers.

use puma_control::{ControlInput, Controller, Extended, NamedController};
use puma_experiment::rig::{self, CampaignCase, RigOptions};
use puma_model::{JointVector, Model};
use puma_sim::FaultKind;

/// PD with gravity compensation and the model's inertia on the desired acceleration.
#[derive(Debug, Clone, Copy, Default)]
struct LabPd;

impl Controller for LabPd {
    fn name(&self) -> &'static str {
        Self::NAME
    }
    fn compute(&mut self, model: &Model, i: &ControlInput, _limit: &JointVector) -> JointVector {
        let kp = JointVector::new(800.0, 1200.0, 500.0, 60.0, 40.0, 60.0);
        let kd = JointVector::new(25.0, 25.0, 25.0, 6.0, 6.0, 6.0);
        kp.component_mul(&i.position_error())
            + kd.component_mul(&i.velocity_error())
            + model.gravity(&i.q)
            + model.inertia(&i.q) * i.qdd_des
    }
    fn reset(&mut self) {}
}

impl NamedController for LabPd {
    const NAME: &'static str = "lab-pd";
}

#[test]
fn every_injectable_fault_stops_a_lab_controller_safely() {
    let mut failures = Vec::new();
    for kind in FaultKind::ALL {
        let text = if kind.per_joint() {
            format!("{kind}:2@3.4")
        } else {
            format!("{kind}@3.4")
        };
        let case = CampaignCase::new(text.parse().unwrap(), "lab-pd", 11);
        let outcome = rig::run_case::<Extended<LabPd>>(&case, &RigOptions::default()).unwrap();
        eprintln!(
            "{text}: {} {:?}",
            outcome.state.name(),
            outcome.record.map(|r| r.reason.to_string())
        );
        if let Some(why) = rig::verdict(&outcome) {
            failures.push(format!("{text}: {why}"));
        }
        // A dead index channel after calibration changes nothing: the lab's controller tracks
        // the whole test motion (within 60 mrad: a PD's lag on the 1 s legs, 47 mrad on joint
        // 1 on 2026-12-15; pd's own is 65 mrad).
        if kind == FaultKind::IndexMissing {
            let m = outcome.motion;
            assert!(m.ticks > 500, "{m:?}");
            assert!(m.max_error_rad.iter().all(|e| *e < 0.06), "{m:?}");
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
