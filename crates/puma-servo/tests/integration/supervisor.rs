//! The supervisor at the level of the card's outputs: an immediate fault switches the arm off in
//! the very tick it is found; every check goes on during a stop, so a stop the arm does not
//! follow ends in the brakes; calibration runs under the supervisor; after a fault the loop
//! follows the arm to rest and the log goes on until then.

use crate::common;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use common::*;
use puma_control::{ControlInput, Controller};
use puma_hw::{
    ArmIo, CalibrationError, CalibrationOptions, CycleClock, IoConfig, IoError, RawInputs,
    RawOutputs, N_JOINTS,
};
use puma_model::{JointVector, Model};
use puma_servo::{Command, FaultReason, LogFiles, ServoConfig, ServoLoop, ServoState};
use puma_sim::{FaultKind, SimulatedArm};
use puma_traj::JointMove;

/// What the tap does to the inputs from the tick it is set on.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Corruption {
    EstopLine,
    PowerLine,
    AmplifierLine(usize),
    EncoderJump(usize),
    /// The potentiometer reads this many ADC codes off (an encoder that no longer agrees).
    PotShift(usize, i32),
    ReadFails,
}

/// The simulated arm behind a tap that can corrupt what the card reports and remembers what
/// the loop wrote last.
struct Tap {
    arm: SimulatedArm,
    corruption: Option<Corruption>,
    last_outputs: Option<RawOutputs>,
}

impl ArmIo for Tap {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        let mut i = self.arm.read_inputs()?;
        match self.corruption {
            None => {}
            Some(Corruption::EstopLine) => i.estop_pressed = true,
            Some(Corruption::PowerLine) => i.arm_power_on = false,
            Some(Corruption::AmplifierLine(j)) => i.amplifier_fault[j] = true,
            Some(Corruption::EncoderJump(j)) => {
                i.encoder_counts[j] = (i.encoder_counts[j] + 5000) & 0xffff
            }
            Some(Corruption::PotShift(j, codes)) => {
                i.pot_adc[j] = (i.pot_adc[j] as i32 + codes).clamp(1, 4094) as u16
            }
            Some(Corruption::ReadFails) => return Err(IoError::Device("tap: no answer".into())),
        }
        Ok(i)
    }

    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError> {
        self.last_outputs = Some(*outputs);
        self.arm.write_outputs(outputs)
    }
}

impl CycleClock for Tap {
    fn now_ns(&self) -> u64 {
        self.arm.now_ns()
    }
    fn wait_until(&mut self, deadline_ns: u64) {
        self.arm.wait_until(deadline_ns)
    }
}

/// The test PD, or NaN once the flag is set.
struct NanWhenAsked(Arc<AtomicBool>);

impl Controller for NanWhenAsked {
    fn name(&self) -> &'static str {
        "nan-when-asked"
    }
    fn compute(&mut self, model: &Model, i: &ControlInput, limit: &JointVector) -> JointVector {
        if self.0.load(Ordering::Relaxed) {
            let mut t = TestPd.compute(model, i, limit);
            t[4] = f64::NAN;
            t
        } else {
            TestPd.compute(model, i, limit)
        }
    }
    fn reset(&mut self) {}
}

/// A calibrated loop on the simulated arm (seed, injected faults) behind a tap.
fn tapped<C: Controller>(seed: u64, faults: &[&str], controller: C) -> ServoLoop<Tap, C> {
    let tap = Tap {
        arm: sim(seed, faults),
        corruption: None,
        last_outputs: None,
    };
    let mut s = ServoLoop::new(
        tap,
        Model::puma560(),
        &IoConfig::puma560(),
        controller,
        ServoConfig::default(),
    )
    .unwrap();
    s.calibrate(CalibrationOptions::default()).unwrap();
    s
}

fn is_safe(o: &RawOutputs) -> bool {
    !o.amplifiers_enabled && !o.brakes_released && o.dac_codes.iter().all(|c| *c == 0)
}

/// Starts a motion of every joint and runs `seconds` into it.
fn moving<A: ArmIo + CycleClock, C: Controller>(
    s: &mut ServoLoop<A, C>,
    h: &mut puma_servo::ServoHandle<C>,
    seconds: f64,
) {
    let from = JointVector::from(s.status().q_des);
    let to = from + JointVector::new(0.5, -0.4, 0.4, 0.4, -0.4, 0.4);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        from, to, 2.0,
    ))))
    .ok()
    .unwrap();
    s.run_for(seconds);
    assert_eq!(s.state(), ServoState::Moving);
}

#[test]
fn every_immediate_fault_switches_the_arm_off_in_the_tick_it_is_found() {
    type Expect = fn(&FaultReason) -> bool;
    let cases: [(&str, Option<Corruption>, Expect); 7] = [
        ("e-stop line", Some(Corruption::EstopLine), |_| true),
        ("power line", Some(Corruption::PowerLine), |r| {
            *r == FaultReason::ArmPowerLost
        }),
        ("amplifier line", Some(Corruption::AmplifierLine(2)), |r| {
            *r == FaultReason::AmplifierFault { joint: 3 }
        }),
        ("encoder jump", Some(Corruption::EncoderJump(1)), |r| {
            matches!(r, FaultReason::EncoderJump { joint: 2, .. })
        }),
        // 5 deg of potentiometer at about 0.1 deg a code.
        (
            "potentiometer disagrees",
            Some(Corruption::PotShift(0, 60)),
            |r| {
                matches!(
                    r,
                    FaultReason::EncoderPotMismatch { joint: 1, .. }
                        | FaultReason::EncoderStuck { joint: 1, .. }
                )
            },
        ),
        ("card does not answer", Some(Corruption::ReadFails), |r| {
            *r == FaultReason::IoFailure
        }),
        ("controller NaN", None, |r| {
            *r == FaultReason::NonFiniteTorque { joint: 5 }
        }),
    ];
    for (what, corruption, expected) in cases {
        let nan = Arc::new(AtomicBool::new(false));
        let mut s = tapped(21, &[], NanWhenAsked(nan.clone()));
        let mut h = s.take_handle().unwrap();
        moving(&mut s, &mut h, 0.6);
        assert!(
            !is_safe(&s.arm().last_outputs.unwrap()),
            "{what}: driven before"
        );
        s.arm_mut().corruption = corruption;
        nan.store(corruption.is_none(), Ordering::Relaxed);
        s.run_ticks(1);
        let outputs = s.arm().last_outputs.unwrap();
        assert!(
            is_safe(&outputs),
            "{what}: outputs of the fault's tick {outputs:?}"
        );
        match s.state() {
            ServoState::Fault { reason } => assert!(expected(&reason), "{what}: {reason}"),
            ServoState::EmergencyStop => assert_eq!(what, "e-stop line"),
            other => panic!("{what}: {other:?}"),
        }
        // And they stay safe.
        s.run_for(0.2);
        assert!(is_safe(&s.arm().last_outputs.unwrap()), "{what}: after");
    }
}

#[test]
fn in_every_tick_that_does_not_drive_the_arm_the_outputs_are_safe() {
    // Faults of every reaction kind, mid-motion; the invariant checked tick by tick.
    for fault in [
        "collision:2@3.0",
        "encoder-jump:1@3.0",
        "pot-open:3@3.0",
        "dac-stuck:2@3.0",
        "power-loss@3.0",
    ] {
        let mut s = tapped(22, &[fault], TestPd);
        let mut h = s.take_handle().unwrap();
        moving(&mut s, &mut h, 0.1);
        for _ in 0..4000 {
            s.run_ticks(1);
            let o = s.arm().last_outputs.unwrap();
            assert_eq!(
                s.state().drives_arm(),
                o.amplifiers_enabled,
                "{fault}: state {:?} with outputs {o:?}",
                s.state()
            );
            if !s.state().drives_arm() {
                assert!(is_safe(&o), "{fault}: {o:?}");
            }
        }
        assert!(s.state().is_fault(), "{fault}: {:?}", s.state());
    }
}

#[test]
fn every_check_runs_during_a_stop_and_a_stop_the_arm_does_not_follow_brakes() {
    // A soft limit 0.1 rad above joint 1: the motion crosses it, the stop for it runs beyond
    // it (the limit stays violated all along), and during that stop joint 1's DAC sticks.
    let mut s = calibrated(23, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    let q0 = JointVector::from(s.status().q_des);
    let mut limits = *s.limits();
    limits.upper_rad[0] = q0[0] + 0.1;
    s.set_limits(limits);
    let goal = q0 + JointVector::new(0.4, 0.0, 0.0, 0.0, 0.0, 0.0);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        q0, goal, 1.5,
    ))))
    .ok()
    .unwrap();
    assert!(s.run_until(2.0, |s| s.state() == ServoState::Stopping));
    let t_stop = s.status().t_s;
    s.arm_mut().inject_now(FaultKind::DacStuck, Some(1));
    assert!(s.run_until(3.0, |s| s.state().is_fault()));
    let record = s.last_fault().copied().unwrap();
    // The cause stays the first violation; the escalation came from a check that the old
    // first-violation-only supervisor skipped while the limit was violated.
    assert!(
        matches!(record.reason, FaultReason::SoftLimit { joint: 1, .. }),
        "{:?}",
        record.reason
    );
    assert!(matches!(
        s.state(),
        ServoState::Fault {
            reason: FaultReason::SoftLimit { .. }
        }
    ));
    let names: Vec<_> = record.violations.names().collect();
    assert!(
        record.violations.contains_name("following-error")
            || record.violations.contains_name("torque-saturation"),
        "{names:?}"
    );
    // Braked long before the stop's own timeout would have (1 s beyond its planned end).
    let t_fault = s.status().t_s;
    assert!(
        t_fault - t_stop < 0.9,
        "braked {} s into the stop",
        t_fault - t_stop
    );
    assert!(s.run_until_settled(5.0));
    let plant = s.arm().plant().state();
    assert!(plant.current_a.iter().all(|i| i.abs() < 1e-9));
}

#[test]
fn calibration_runs_under_the_supervisor_for_every_injectable_fault() {
    // Searches start 0.3 s after power-on; 0.4 s is during every joint's search.
    for (fault, joint) in [
        ("encoder-stuck", 2),
        ("encoder-jump", 3),
        ("pot-open", 4),
        ("amp-fault", 1),
        ("dac-stuck", 2),
        ("power-loss", 0),
        ("estop", 0),
        ("collision", 1),
        ("index-missing", 5),
    ] {
        let spec = if joint > 0 {
            format!("{fault}:{joint}@0.4")
        } else {
            format!("{fault}@0.4")
        };
        let mut s = servo(sim(24, &[spec.as_str()]), ServoConfig::default());
        let outcome = s.calibrate(CalibrationOptions::default());
        s.run_until_settled(10.0);
        let state = s.state();
        let record = s.last_fault().copied();
        eprintln!(
            "{spec}: {} ({}), violations {:?}",
            state.name(),
            match &outcome {
                Ok(r) => format!("report, all ok: {}", r.all_ok()),
                Err(e) => e.to_string(),
            },
            record.map(|r| r.violations.names().collect::<Vec<_>>())
        );
        match (&outcome, state) {
            // Refused joints leave the arm powered off, with the reason per joint.
            (Ok(report), ServoState::PoweredOff) => {
                let refused = report.joints[joint.max(1) - 1].as_ref().unwrap();
                assert!(refused.is_err(), "{spec}: {refused:?}");
            }
            // A calibration that ended well despite the fault must be exact.
            (Ok(report), ServoState::Holding) => {
                assert!(report.all_ok(), "{spec}");
                let bank = report.encoders.clone();
                let truth = s.arm().true_offsets(&bank.extended());
                let offsets = report.offsets().unwrap();
                for i in 0..N_JOINTS {
                    assert!(
                        (offsets[i] - truth[i]).abs() <= 1,
                        "{spec}: joint {}",
                        i + 1
                    );
                }
                assert_eq!(fault, "collision", "{spec}: went unnoticed");
            }
            (Err(e), ServoState::Fault { reason }) => {
                let record = record.expect("a fault record");
                assert_eq!(record.reason, reason);
                assert!(record.at_rest, "{spec}: not followed to rest");
                let expected = match fault {
                    "encoder-stuck" => &["encoder-stuck", "encoder-pot-mismatch"][..],
                    "encoder-jump" => &["encoder-jump"],
                    "pot-open" => &["pot-open-circuit"],
                    "amp-fault" => &["amplifier-fault"],
                    "dac-stuck" => &["following-error", "torque-saturation", "collision"],
                    "power-loss" => &["arm-power-lost"],
                    "collision" => &["collision", "following-error"],
                    _ => &[],
                };
                assert!(
                    expected.iter().any(|n| record.violations.contains_name(n)),
                    "{spec}: {reason} ({e}); violations {:?}",
                    record.violations.names().collect::<Vec<_>>()
                );
            }
            (Err(CalibrationError::EmergencyStop), ServoState::EmergencyStop) => {
                assert_eq!(fault, "estop")
            }
            other => panic!("{spec}: {other:?}"),
        }
        if s.state() == ServoState::Holding {
            continue;
        }
        // The current servos' lag (2 ms) after the amplifiers went off.
        s.run_for(0.02);
        let plant = s.arm().plant().state();
        assert!(
            plant.current_a.iter().all(|i| i.abs() < 1e-6),
            "{spec}: current {:?}",
            plant.current_a
        );
        for i in 0..3 {
            assert!(
                plant.qd[i].abs() < 1e-3,
                "{spec}: joint {} moving at {} rad/s",
                i + 1,
                plant.qd[i]
            );
        }
    }
}

#[test]
fn after_a_fault_the_log_goes_on_until_the_arm_is_at_rest() {
    let dir = std::env::temp_dir().join(format!("puma-aftermath-{}", std::process::id()));
    let config = ServoConfig {
        log: LogFiles {
            mcap: None,
            csv: Some(dir.join("run.csv")),
            ..Default::default()
        },
        ..ServoConfig::default()
    };
    // Joint 1's encoder jumps mid-motion: an immediate fault with joint 1 moving.
    let mut s = calibrated(25, &["encoder-jump:1@3.2"], config);
    let mut h = s.take_handle().unwrap();
    moving(&mut s, &mut h, 0.5);
    assert!(s.run_until(2.0, |s| s.state().is_fault()));
    let record = s.last_fault().copied().unwrap();
    assert!(matches!(
        record.reason,
        FaultReason::EncoderJump { joint: 1, .. }
    ));
    assert!(
        record.qd_at_fault_rad_s[0].abs() > 0.1,
        "joint 1 was moving"
    );
    assert!(s.run_until_settled(10.0));
    let record = s.last_fault().copied().unwrap();
    assert!(record.at_rest && !record.timed_out);
    // Joint 1 (braked) came to rest after the fault, having moved on a little.
    assert!(record.stopping_time_s[0] > 0.0 && record.stopping_time_s[0] < 1.0);
    assert!(record.stopping_distance_rad[0] > 1e-4 && record.stopping_distance_rad[0] < 0.1);
    let (_, summary, _) = s.finish().unwrap();
    assert_eq!(summary.dropped, 0);
    let rows = puma_servo::log::read_csv_rows(&dir.join("run.csv")).unwrap();
    let header = &rows[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (t, state) = (col("t_s"), col("state"));
    let first_fault = rows[1..]
        .iter()
        .find(|r| r[state] == "fault")
        .expect("the fault is logged");
    let last = rows.last().unwrap();
    // The tick that found it logs the violation's kind.
    let bits: u32 = first_fault[col("violations")].parse().unwrap();
    let jump = FaultReason::NAMES
        .iter()
        .position(|n| *n == "encoder-jump")
        .unwrap();
    assert_ne!(bits & (1 << jump), 0, "violations {bits:#b}");
    let t_fault: f64 = first_fault[t].parse().unwrap();
    let t_last: f64 = last[t].parse().unwrap();
    // Logged for at least the rest time after the last motion.
    assert!(t_last - t_fault >= record.stopping_time_s[0] + 0.5 - 2e-3);
    for j in 1..=N_JOINTS {
        let qd: f64 = last[col(&format!("qd{j}"))].parse().unwrap();
        assert!(qd.abs() < 0.01, "joint {j} at {qd} rad/s in the last row");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
