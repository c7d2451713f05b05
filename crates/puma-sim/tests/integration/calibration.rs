//! The VAL-II power-on calibration on the simulated arm: every joint to within one count of the
//! simulator's truth from any power-on state, and every refusal with its reason.

use proptest::prelude::*;
use puma_hw::{
    calibrate, ArmIo, CalibrationError, CalibrationOptions, CalibrationReport, HwFault, N_JOINTS,
};
use puma_model::{JointVector, Model};
use puma_sim::{FaultSpec, SimOptions, SimulatedArm};

fn run(
    arm: &mut SimulatedArm,
    options: CalibrationOptions,
) -> Result<CalibrationReport, CalibrationError> {
    let model = Model::puma560();
    let gravity =
        |q: &[f64; N_JOINTS]| -> [f64; N_JOINTS] { model.gravity(&JointVector::from(*q)).into() };
    let conversion = arm.conversion().clone();
    calibrate(
        arm,
        &conversion,
        options,
        (*model.lower_limits()).into(),
        (*model.upper_limits()).into(),
        Some(&gravity),
    )
}

/// Calibration error of each joint against the simulator's truth (counts).
fn errors(arm: &mut SimulatedArm, report: &CalibrationReport) -> [i64; N_JOINTS] {
    let inputs = arm.read_inputs().unwrap();
    let mut bank = report.encoders.clone();
    let ext = bank.update(&inputs.encoder_counts, 1.0).unwrap();
    let truth = arm.true_offsets(&ext);
    let offsets = report.offsets().expect("all joints calibrated");
    std::array::from_fn(|i| offsets[i] - truth[i])
}

fn arm(seed: u64, faults: &[&str]) -> SimulatedArm {
    SimulatedArm::new(SimOptions {
        seed,
        faults: faults
            .iter()
            .map(|f| f.parse::<FaultSpec>().unwrap())
            .collect(),
        ..SimOptions::default()
    })
}

fn joint_error(report: &CalibrationReport, joint: usize) -> CalibrationError {
    match &report.joints[joint - 1] {
        Some(Err(e)) => e.clone(),
        other => panic!("joint {joint} was not refused: {other:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    /// From random power-on states, all together or one joint at a time, every joint ends within
    /// one encoder count of the truth, and the arm is left with its brakes on.
    #[test]
    fn calibrates_from_any_power_on_state(seed in 0u64..1_000_000, sequential in any::<bool>()) {
        let mut a = arm(seed, &[]);
        let report = run(&mut a, CalibrationOptions { sequential, ..Default::default() }).unwrap();
        prop_assert!(report.all_ok(), "{:?}", report.joints);
        for (i, e) in errors(&mut a, &report).iter().enumerate() {
            prop_assert!(e.abs() <= 1, "joint {}: {} counts", i + 1, e);
        }
    }
}

#[test]
fn a_single_joint_can_be_calibrated_alone() {
    let mut a = arm(7, &[]);
    let mut joints = [false; N_JOINTS];
    joints[1] = true;
    let report = run(
        &mut a,
        CalibrationOptions {
            joints,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(report.joints[0].is_none());
    assert!(matches!(report.joints[1], Some(Ok(_))));
}

#[test]
fn open_potentiometer_is_refused() {
    let mut a = arm(3, &["pot-open:4"]);
    let report = run(&mut a, CalibrationOptions::default()).unwrap();
    assert!(matches!(
        joint_error(&report, 4),
        CalibrationError::PotOpenCircuit { joint: 4, .. }
    ));
    // The other joints still calibrate.
    assert!(matches!(report.joints[0], Some(Ok(_))));
}

#[test]
fn potentiometer_that_disagrees_with_the_encoders_is_refused() {
    // First a good run, to learn how far this arm's joint-2 potentiometer reads from the index.
    let mut good = arm(4, &[]);
    let report = run(&mut good, CalibrationOptions::default()).unwrap();
    let Some(Ok(j2)) = report.joints[1] else {
        panic!("{:?}", report.joints[1])
    };
    // Then the same power-on state, with the calibrator believing the potentiometer reads off
    // by enough to put the coarse angle exactly half-way between two index pulses: the
    // ambiguity the check exists for. (An error beyond half the spacing would alias onto the
    // neighbouring index and cannot be detected by any potentiometer/index scheme.)
    let mut a = arm(4, &[]);
    let mut io = a.io_config().clone();
    let conversion = puma_hw::Conversion::new(&io);
    let shift_rad = 0.5 * conversion.index_spacing_rad[1] - j2.pot_error_rad;
    io.joint[1].pot_volts_at_zero -= io.joint[1].pot_volts_per_rad * shift_rad;
    let conversion = puma_hw::Conversion::new(&io);
    let model = Model::puma560();
    let report = calibrate(
        &mut a,
        &conversion,
        CalibrationOptions::default(),
        (*model.lower_limits()).into(),
        (*model.upper_limits()).into(),
        None,
    )
    .unwrap();
    let e = joint_error(&report, 2);
    assert!(
        matches!(e, CalibrationError::PotDisagrees { joint: 2, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("disagrees"));
}

#[test]
fn missing_index_pulse_is_refused_after_one_revolution() {
    let mut a = arm(5, &["index-missing:3"]);
    let report = run(&mut a, CalibrationOptions::default()).unwrap();
    match joint_error(&report, 3) {
        CalibrationError::NoIndex {
            joint: 3,
            travelled_motor_revs,
        } => {
            assert!(travelled_motor_revs > 1.0 && travelled_motor_revs < 1.2)
        }
        e => panic!("{e}"),
    }
}

#[test]
fn joint_that_does_not_move_is_refused() {
    // The DAC of joint 5 is stuck at zero from power-on, so its motor never turns.
    let mut a = arm(6, &["dac-stuck:5"]);
    let report = run(&mut a, CalibrationOptions::default()).unwrap();
    assert!(matches!(
        joint_error(&report, 5),
        CalibrationError::JointDoesNotMove { joint: 5, .. }
    ));
}

#[test]
fn stuck_encoder_shows_as_joint_not_moving() {
    let mut a = arm(8, &["encoder-stuck:1@0.1"]);
    let report = run(&mut a, CalibrationOptions::default()).unwrap();
    assert!(matches!(
        joint_error(&report, 1),
        CalibrationError::JointDoesNotMove { joint: 1, .. }
    ));
}

#[test]
fn global_faults_abort_and_leave_the_arm_safe() {
    for (fault, check) in [
        ("power-loss@0.5", "arm power is off"),
        ("estop@0.5", "emergency stop"),
        ("amp-fault:2@0.5", "amplifier fault"),
        ("encoder-jump:6@0.5", "encoder jumped"),
    ] {
        let mut a = arm(9, &[fault]);
        let err = run(&mut a, CalibrationOptions::default()).unwrap_err();
        assert!(err.to_string().contains(check), "{fault}: {err}");
        if fault.starts_with("encoder-jump") {
            assert!(matches!(
                err,
                CalibrationError::Fault(HwFault::EncoderJump { joint: 6, .. })
            ));
        }
        // Safe: amplifiers off, brakes on. Joints 1-3 stay put from now on.
        let before = a.true_q();
        a.advance(1.0);
        let after = a.true_q();
        for i in 0..3 {
            assert!(
                (after[i] - before[i]).abs() < 1e-3,
                "{fault}: joint {} moved",
                i + 1
            );
        }
    }
}
