//! A plant described by one parameter set, measured by a loop whose model is in another joint
//! convention: the VAL-II calibration with the I/O constants rewritten for the loop's
//! convention (`IoConfig::in_convention`) must find the plant's true posture in the loop's own
//! angles, to the encoder's resolution, whichever way round.

use puma_hw::{calibrate, ArmIo, CalibrationOptions, Conversion, IoConfig, N_JOINTS};
use puma_model::{ArmParams, JointVector, Model};
use puma_sim::{SimOptions, SimulatedArm};

/// Calibrates `arm` as a loop working in `model`'s convention would (gravity feed-forward from
/// `gravity`, in that convention), and returns the joint angles it then measures (rad, in
/// `model`'s convention) with the conversion it used.
fn measured_by(
    arm: &mut SimulatedArm,
    model: &Model,
    gravity: &dyn Fn(&JointVector) -> JointVector,
) -> (JointVector, Conversion) {
    let io = IoConfig::puma560()
        .in_convention(
            &(*model.reference_signs()).into(),
            &(*model.reference_offsets_rad()).into(),
        )
        .unwrap();
    let conversion = Conversion::new(&io);
    let gravity =
        |q: &[f64; N_JOINTS]| -> [f64; N_JOINTS] { gravity(&JointVector::from(*q)).into() };
    let report = calibrate(
        arm,
        &conversion,
        CalibrationOptions::default(),
        (*model.lower_limits()).into(),
        (*model.upper_limits()).into(),
        Some(&gravity),
    )
    .expect("calibration runs");
    let offsets = report.offsets().expect("every joint calibrated");
    let inputs = arm.read_inputs().unwrap();
    let mut bank = report.encoders.clone();
    let extended = bank.update(&inputs.encoder_counts, 1.0).unwrap();
    let q = JointVector::from_fn(|i, _| conversion.counts_to_rad(i, extended[i], offsets[i]));
    (q, conversion)
}

/// The plant's true motor-side joint angles (rad, in the plant's convention): what the
/// encoders measure (the wrist's links sit up to half their 0.1 deg backlash away).
fn rotor_q(arm: &SimulatedArm) -> JointVector {
    arm.plant().state().rotor_q
}

/// Largest error per joint in encoder counts of the loop's convention.
fn count_error(measured: &JointVector, truth: &JointVector, conversion: &Conversion) -> f64 {
    (0..N_JOINTS)
        .map(|i| ((measured[i] - truth[i]) * conversion.counts_per_joint_rad[i]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn an_akb_loop_measures_the_reference_plant_in_akb_angles() {
    let akb = Model::akb();
    for seed in [1, 2, 3] {
        let mut arm = SimulatedArm::new(SimOptions {
            seed,
            ..SimOptions::default()
        });
        let (q, conversion) = measured_by(&mut arm, &akb, &|q| akb.gravity(q));
        let truth = akb.from_reference(&rotor_q(&arm));
        // One count of the calibration plus the one of the reading (floor on both sides).
        let err = count_error(&q, &truth, &conversion);
        assert!(err <= 2.0, "seed {seed}: {err} counts; {q} vs {truth}");
        // Joints 2 and 3 read half a turn away from the reference angles.
        assert!((q[1] - arm.true_q()[1] + std::f64::consts::PI).abs() < 1e-3);
        assert!((q[2] - arm.true_q()[2] - std::f64::consts::PI).abs() < 1e-3);
    }
}

#[test]
fn a_reference_loop_measures_an_akb_plant_in_reference_angles() {
    let akb = Model::akb();
    let reference = Model::puma560();
    let mut arm = SimulatedArm::with_params(ArmParams::akb(), SimOptions::default()).unwrap();
    let (q, conversion) = measured_by(&mut arm, &reference, &|q| reference.gravity(q));
    let truth = akb.to_reference(&rotor_q(&arm));
    let err = count_error(&q, &truth, &conversion);
    assert!(err <= 2.0, "{err} counts; {q} vs {truth}");
}

#[test]
fn a_loop_with_joints_counting_the_other_way_measures_them_negated() {
    // A convention no shipped file has: joints 2 and 5 reversed, every zero moved, as a lab's
    // arm might be wired. Its limits are the reference limits mapped into it.
    let reference = Model::puma560();
    let sign = [1.0, -1.0, 1.0, 1.0, -1.0, 1.0];
    let offset = [0.2, 0.5, -0.4, 0.0, 0.3, -1.0];
    let mut params = ArmParams::puma560();
    for (i, j) in params.joint.iter_mut().enumerate() {
        j.to_reference = puma_model::ToReference {
            sign: sign[i] as i8,
            offset_deg: f64::to_degrees(offset[i]),
        };
        let [lo, hi] = j.limits_deg;
        let a = sign[i] * (lo - offset[i].to_degrees());
        let b = sign[i] * (hi - offset[i].to_degrees());
        j.limits_deg = [a.min(b), a.max(b)];
    }
    // The DH table is the reference one: only the measurement and the limits use the mapping
    // here; the calibration's gravity feed-forward is the reference model's, mapped
    // (tau = sign tau_ref).
    let lab = Model::from_params(params).unwrap();
    let gravity = |q: &JointVector| {
        lab.reference_signs()
            .component_mul(&reference.gravity(&lab.to_reference(q)))
    };
    let mut arm = SimulatedArm::new(SimOptions {
        seed: 4,
        ..SimOptions::default()
    });
    let (q, conversion) = measured_by(&mut arm, &lab, &gravity);
    let truth = JointVector::from_fn(|i, _| sign[i] * (rotor_q(&arm)[i] - offset[i]));
    let err = count_error(&q, &truth, &conversion);
    assert!(err <= 2.0, "{err} counts; {q} vs {truth}");
    assert!((lab.from_reference(&rotor_q(&arm)) - truth).amax() < 1e-12);
}
