//! A lab's own controller, defined in this test crate, selected by name through the task API
//! like the built-in ones, and running the task layer's motions.

use puma_control::{ControlInput, Controller, ControllerSet, Extended, NamedController};
use puma_hw::IoConfig;
use puma_model::{JointVector, Model};
use puma_servo::{ServoConfig, ServoLoop, ServoThread, ThreadOptions};
use puma_sim::{Pacing, SimOptions, SimulatedArm};
use puma_tasks::{parse_task, LocalArm, TaskExecutor, TaskOutcome};

/// PD with gravity compensation and a velocity feed-forward: a law the project does not ship.
#[derive(Debug, Clone, Copy, Default)]
struct LabPd;

impl LabPd {
    /// Proportional gains (N m/rad).
    const KP: [f64; 6] = [800.0, 1200.0, 500.0, 60.0, 40.0, 60.0];
}

impl Controller for LabPd {
    fn name(&self) -> &'static str {
        Self::NAME
    }
    fn compute(&mut self, model: &Model, i: &ControlInput, _limit: &JointVector) -> JointVector {
        let kp = JointVector::from(Self::KP);
        let kd = JointVector::new(25.0, 25.0, 25.0, 6.0, 6.0, 6.0);
        kp.component_mul(&i.position_error())
            + kd.component_mul(&i.velocity_error())
            + model.gravity(&i.q)
            + model.viscous_friction().component_mul(&i.qd_des)
    }
    fn reset(&mut self) {}
}

impl NamedController for LabPd {
    const NAME: &'static str = "lab-pd";
}

type Lab = Extended<LabPd>;

fn run(ex: &TaskExecutor, name: &str, body: &str) -> TaskOutcome {
    let request = parse_task(name, body.as_bytes()).unwrap_or_else(|e| panic!("{name}: {e}"));
    ex.run(request)
}

#[test]
fn the_task_api_selects_a_lab_controller_by_name_and_moves_the_arm_with_it() {
    let arm = SimulatedArm::new(SimOptions {
        seed: 9,
        pacing: Pacing::AsFastAsPossible,
        ..SimOptions::default()
    });
    let servo = ServoLoop::new(
        arm,
        Model::puma560(),
        &IoConfig::puma560(),
        Lab::by_name("pd").unwrap(),
        ServoConfig::default(),
    )
    .unwrap();
    let (thread, handle, status) = ServoThread::spawn(servo, ThreadOptions::default()).unwrap();
    let link = std::sync::Arc::new(LocalArm::new(thread, handle, status));
    let ex = TaskExecutor::spawn(Box::new(link.clone()), Model::puma560()).unwrap();
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);

    let switched = run(&ex, "controller", r#"{"version":1,"name":"lab-pd"}"#);
    assert!(switched.ok, "{switched:?}");
    assert_eq!(link.state().controller, "lab-pd");
    assert!(run(&ex, "home", r#"{"version":1,"pose":"ready"}"#).ok);
    // From READY (0, 90, -90, 0, 0, 0 deg), every joint by 0.2-0.3 rad.
    let moved = run(
        &ex,
        "move",
        r#"{"version":1,"joint_rad":[0.3,1.37,-1.3,0.3,0.3,0.3],"duration_s":4.0}"#,
    );
    assert!(moved.ok, "{moved:?}");
    let evaluation = moved.evaluation.unwrap();
    assert!(
        evaluation.success && evaluation.controller == "lab-pd",
        "{evaluation:?}"
    );
    // A PD without an integral settles where static friction holds it: within breakaway / Kp
    // of the goal (joint 1's breakaway is about half its torque range).
    let model = Model::puma560();
    let (up, down) = model.static_friction();
    for j in 0..6 {
        let band = up[j].abs().max(down[j].abs()) / LabPd::KP[j] + 2e-3;
        let e = evaluation.final_error_rad[j];
        assert!(e.abs() <= band, "joint {}: {e} rad against {band}", j + 1);
    }

    // The lab's controller takes no gains through the API; an unknown name lists the set.
    let with_gains = run(
        &ex,
        "controller",
        r#"{"version":1,"name":"lab-pd","a1_per_s2":100.0}"#,
    );
    assert!(!with_gains.ok);
    let error = with_gains.error.unwrap();
    assert_eq!(error.field.as_deref(), Some("gains"), "{error:?}");
    let unknown = run(&ex, "controller", r#"{"version":1,"name":"lab-pid"}"#);
    let message = unknown.error.unwrap().message;
    assert!(
        message.contains("lab-pd") && message.contains("ct-full"),
        "{message}"
    );
    // And back to a built-in one with its gains.
    assert!(
        run(
            &ex,
            "controller",
            r#"{"version":1,"name":"ct","a1_per_s2":400.0}"#
        )
        .ok
    );
    assert_eq!(link.state().controller, "ct");
}
