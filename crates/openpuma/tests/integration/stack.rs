//! The built stack's refusals: what the loop would refuse or stop is an error that says why,
//! before or instead of a motion.

use openpuma::model::JointVector;
use openpuma::servo::Rejection;
use openpuma::traj::plan::KnotTrajectory;
use openpuma::traj::JointMove;
use openpuma::StackError;

#[test]
fn an_arm_refuses_motions_it_cannot_make_and_says_why() {
    let mut arm = openpuma::Stack::simulated().build().unwrap();
    // Not calibrated: nothing moves.
    let here = arm.setpoint();
    let e = arm
        .follow(JointMove::with_duration(here, here, 1.0))
        .unwrap_err();
    assert!(
        matches!(e, StackError::NotReady { .. })
            && e.to_string().starts_with("the arm is powered-off"),
        "{e}"
    );
    arm.calibrate().unwrap();
    let here = arm.setpoint();

    // A path that does not start at the held setpoint: the loop's own refusal, in words.
    let mut away = here;
    away[2] += 0.1;
    let e = arm
        .follow(JointMove::with_duration(away, here, 1.0))
        .unwrap_err();
    match &e {
        StackError::Rejected {
            rejection:
                Rejection::TrajectoryStartMismatch {
                    joint,
                    distance_rad,
                },
            text,
        } => {
            assert_eq!(*joint, 3);
            assert!((distance_rad - 0.1).abs() < 1e-9);
            assert!(text.contains("joint 3"), "{text}");
        }
        other => panic!("{other}"),
    }
    assert_eq!(arm.state().name(), "holding");

    // A path the supervisor would stop in its first tick (an acceleration step of 7 rad/s^2
    // from rest, beyond the 6 allowed) is refused by the check, naming the joint and the step.
    let mut c = [[0.0; 6]; 6];
    for j in 0..6 {
        c[j][0] = here[j];
    }
    c[1][2] = 3.5;
    let abrupt = KnotTrajectory::from_segments(vec![0.0, 0.2], vec![c]).unwrap();
    let e = arm.check(&abrupt, &[0.0, 0.2]).unwrap_err().to_string();
    assert!(
        e.contains("joint 2") && e.contains("acceleration-step"),
        "{e}"
    );
    // ... and run anyway, the supervisor stops it as the check said.
    let m = arm.follow(abrupt).unwrap();
    assert!(!m.succeeded());
    let cause = m.stop_cause.expect("stopped").name();
    assert_eq!(cause, "setpoint-jerk", "{m:?}");
    assert_eq!(
        m.fault.expect("the fault's record").reason.name(),
        "setpoint-jerk"
    );

    // Goals outside the joint limits and bad speed fractions are refused before anything moves.
    let e = arm
        .move_to(JointVector::repeat(10.0), 0.5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("joint 1 goal 10.0000 rad outside its limits"),
        "{e}"
    );
    let e = arm.move_to(here, 1.5).unwrap_err().to_string();
    assert!(e.starts_with("speed_fraction 1.5"), "{e}");
    arm.finish().unwrap();
}

#[test]
fn a_stack_runs_on_an_arm_opened_by_hand() {
    // The card's place: any ArmIo + CycleClock, here a simulator set up without the builder.
    let sim = openpuma::sim::SimulatedArm::new(openpuma::sim::SimOptions {
        seed: 5,
        ..Default::default()
    });
    let mut arm = openpuma::Stack::on(sim)
        .controller("pd")
        .unwrap()
        .build()
        .unwrap();
    arm.calibrate().unwrap();
    let goal = openpuma::model::poses::ready();
    let m = arm.move_to(goal, 0.5).unwrap();
    assert!(m.succeeded(), "{m:?}");
    assert_eq!(
        m.figures.ticks as f64,
        (m.figures.duration_s * 1000.0).round() + 1.0
    );
    assert!((arm.setpoint() - goal).amax() < 1e-12);
    arm.finish().unwrap();
}

/// A lab's controller: PD with gravity compensation and inertia feed-forward.
#[derive(Debug, Clone, Copy, Default)]
struct LabPd;

impl openpuma::control::Controller for LabPd {
    fn name(&self) -> &'static str {
        <Self as openpuma::control::NamedController>::NAME
    }
    fn compute(
        &mut self,
        model: &openpuma::model::Model,
        i: &openpuma::control::ControlInput,
        _limit: &JointVector,
    ) -> JointVector {
        let kp = JointVector::new(800.0, 1200.0, 500.0, 60.0, 40.0, 60.0);
        let kd = JointVector::new(25.0, 25.0, 25.0, 6.0, 6.0, 6.0);
        kp.component_mul(&i.position_error())
            + kd.component_mul(&i.velocity_error())
            + model.gravity(&i.q)
            + model.inertia(&i.q) * i.qdd_des
    }
    fn reset(&mut self) {}
}

impl openpuma::control::NamedController for LabPd {
    const NAME: &'static str = "lab-pd";
}

#[test]
fn a_stack_runs_a_labs_own_controller_chosen_by_name() {
    type Lab = openpuma::control::Extended<LabPd>;
    let stack = openpuma::Stack::simulated()
        .controller_set::<Lab>()
        .unwrap();
    // The set's names include the lab's; an unknown one is refused listing them.
    let e = openpuma::Stack::simulated()
        .controller_set::<Lab>()
        .unwrap()
        .controller("lab-pid")
        .unwrap_err();
    assert!(e.to_string().contains("lab-pd"), "{e}");
    let mut arm = stack.controller("lab-pd").unwrap().build().unwrap();
    arm.calibrate().unwrap();
    assert_eq!(arm.status().controller, "lab-pd");
    let goal = arm.setpoint() + JointVector::new(0.2, -0.15, 0.2, 0.2, -0.2, 0.2);
    let motion = arm.move_to(goal, 0.5).unwrap();
    assert!(motion.succeeded(), "{motion:?}");
    // A PD's lag against joint 1's friction (49 mrad on 2026-12-15; `pd` itself lags 65 mrad
    // on the rig's test motion), and it ran the whole move.
    assert!(motion.max_error_rad() < 0.06, "{motion:?}");
    assert!(motion.figures.ticks > 400, "{motion:?}");
    arm.finish().unwrap();
}

#[test]
fn a_stack_with_the_akb_model_calibrates_and_moves_the_reference_arm() {
    // The paper's model (modified DH, its own joint zeros) on the simulated reference arm: the
    // I/O constants are rewritten for the model's convention, so calibration finds the same
    // physical posture and READY is the arm straight up.
    let mut arm = openpuma::Stack::simulated()
        .params("akb")
        .unwrap()
        .controller("ct-full")
        .unwrap()
        .build()
        .unwrap();
    arm.calibrate().unwrap();
    let ready = arm
        .servo()
        .model()
        .named_pose(openpuma::model::NamedPose::Ready);
    let motion = arm.move_to(ready, 0.5).unwrap();
    assert!(motion.succeeded(), "{motion:?}");
    assert!(motion.max_error_rad() < 0.02, "{motion:?}");
    arm.finish().unwrap();
}
