//! The VAL-II joint position overflow test and maximum joint velocity test, run every tick on
//! the simulated arm's I/O: a counter wrap handled wrongly, a joint past its soft limit and a
//! joint too fast are each detected; correct extension across wraps raises nothing.

use puma_hw::{
    ArmIo, CycleClock, HwFault, PositionOverflowTest, RawOutputs, VelocityFilter, VelocityTest,
    N_JOINTS,
};
use puma_model::{JointVector, Model};
use puma_sim::{SimOptions, SimulatedArm};

fn overflow_test(model: &Model) -> PositionOverflowTest {
    PositionOverflowTest {
        lower_rad: (*model.lower_limits()).into(),
        upper_rad: (*model.upper_limits()).into(),
        pot_tolerance_rad: [3f64.to_radians(); N_JOINTS],
    }
}

/// Joint 2 swings through 90 degrees (about 27 000 counts, so the 16-bit counter wraps for
/// this start). The extended counts track it with no fault at any tick; reading the raw counter
/// as if it did not wrap is caught by the potentiometer cross-check at the first wrap.
#[test]
fn counter_wrap_is_tracked_and_mishandling_is_detected() {
    let model = Model::puma560();
    // Start where joint 2's counter is near its wrap: the counter reads zero at power-on, so a
    // negative motion wraps at once.
    let q0 = JointVector::new(0.0, 1.2, -1.5, 0.0, 0.3, 0.0);
    let mut arm = SimulatedArm::new(SimOptions {
        initial_q: Some(q0),
        ..SimOptions::default()
    });
    let conv = arm.conversion().clone();
    let (mut bank, offsets) = arm.ideal_calibration(1e-3);
    let naive_offset = offsets[1];
    let mut last_raw = arm.read_inputs().unwrap().encoder_counts[1];
    let test = overflow_test(&model);
    let mut naive_fault = None;
    let mut deadline = arm.now_ns();
    let mut wraps_seen = 0;
    for tick in 0..3000 {
        let inputs = arm.read_inputs().unwrap();
        let ext = bank.update(&inputs.encoder_counts, 1.0).expect("no jump");
        let q: [f64; N_JOINTS] = std::array::from_fn(|i| conv.counts_to_rad(i, ext[i], offsets[i]));
        let pot: [f64; N_JOINTS] = std::array::from_fn(|i| conv.pot_to_rad(i, inputs.pot_adc[i]));
        test.check(&q, Some(&pot))
            .expect("extended counts stay consistent");
        // The mistake the test exists for: the 16-bit reading used as an unsigned absolute
        // count, which jumps by 65 536 counts (3.8 rad) when the counter wraps below zero.
        let raw = inputs.encoder_counts[1];
        if (raw as i64 - last_raw as i64).abs() > 32768 {
            wraps_seen += 1;
        }
        last_raw = raw;
        let mut naive = q;
        naive[1] = conv.counts_to_rad(1, raw as i64, naive_offset);
        if naive_fault.is_none() {
            if let Err(e) = test.check(&naive, Some(&pot)) {
                naive_fault = Some((tick, e));
            }
        }
        // Swing joint 2 down by 90 deg in 2 s with a PD on the true angle.
        let t = tick as f64 * 1e-3;
        let target = 1.2 - (std::f64::consts::FRAC_PI_2 * (t / 2.0).min(1.0));
        let g = model.gravity(&JointVector::from(q));
        let mut tau = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let goal = if i == 1 { target } else { q0[i] };
            tau[i] = 400.0 * (goal - q[i]) + g[i];
        }
        arm.write_outputs(&RawOutputs {
            dac_codes: conv.torque_to_dac(&tau).codes,
            amplifiers_enabled: true,
            brakes_released: true,
            clear_index_latch: [false; N_JOINTS],
        })
        .unwrap();
        deadline += 1_000_000;
        arm.wait_until(deadline);
    }
    assert!(wraps_seen >= 1, "the counter wrapped");
    assert!((arm.true_q()[1] - (1.2 - std::f64::consts::FRAC_PI_2)).abs() < 0.05);
    let (_, fault) = naive_fault.expect("mishandled wrap detected");
    // The 3.8 rad jump lands outside the soft limits or away from the potentiometer.
    assert!(
        matches!(
            fault,
            HwFault::EncoderPotMismatch { joint: 2, .. } | HwFault::SoftLimit { joint: 2, .. }
        ),
        "{fault}"
    );
}

/// A joint driven hard (full torque on joint 4, no controller) passes its speed limit; the
/// velocity estimate from the counters trips the maximum-velocity test, and a joint pushed past
/// its soft limit trips the position test.
#[test]
fn overspeed_and_soft_limit_are_detected() {
    let model = Model::puma560();
    let q0 = JointVector::new(0.0, 1.57, -1.57, 0.0, 0.3, 0.0);
    let mut arm = SimulatedArm::new(SimOptions {
        initial_q: Some(q0),
        ..SimOptions::default()
    });
    let conv = arm.conversion().clone();
    let (mut bank, offsets) = arm.ideal_calibration(1e-3);
    let velocity_test = VelocityTest {
        limit_rad_s: conv.max_velocity_rad_s,
    };
    let position_test = overflow_test(&model);
    let mut filter = VelocityFilter::new(100.0);
    let (mut overspeed, mut over_limit) = (None, None);
    let mut deadline = arm.now_ns();
    for tick in 0..3000 {
        let inputs = arm.read_inputs().unwrap();
        let ext = bank.update(&inputs.encoder_counts, 1.0).unwrap();
        let q: [f64; N_JOINTS] = std::array::from_fn(|i| conv.counts_to_rad(i, ext[i], offsets[i]));
        let qd = filter.update(&q, 1e-3);
        if overspeed.is_none() {
            if let Err(e) = velocity_test.check(&qd) {
                overspeed = Some((tick, e));
            }
        }
        if over_limit.is_none() {
            if let Err(e) = position_test.check(&q, None) {
                over_limit = Some((tick, e));
            }
        }
        // Full torque on joint 4; the others held where they started.
        let g = model.gravity(&JointVector::from(q));
        let mut tau = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            tau[i] = 400.0 * (q0[i] - q[i]) - 10.0 * qd[i] + g[i];
        }
        tau[3] = conv.max_joint_torque_nm[3];
        arm.write_outputs(&RawOutputs {
            dac_codes: conv.torque_to_dac(&tau).codes,
            amplifiers_enabled: true,
            brakes_released: true,
            clear_index_latch: [false; N_JOINTS],
        })
        .unwrap();
        deadline += 1_000_000;
        arm.wait_until(deadline);
    }
    let (_, e) = overspeed.expect("overspeed detected");
    assert!(matches!(e, HwFault::Overspeed { joint: 4, .. }), "{e}");
    let (_, e) = over_limit.expect("soft limit detected");
    assert!(matches!(e, HwFault::SoftLimit { joint: 4, .. }), "{e}");
}
