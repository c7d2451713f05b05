//! The servo loop on the simulated arm: tracking, state machine, every injectable fault
//! mid-motion, timing statistics, logging, bumpless switching and no allocation in the tick.

use crate::common;
use common::*;
use puma_control::Either;
use puma_hw::N_JOINTS;
use puma_model::JointVector;
use puma_servo::{Command, FaultReason, LogFiles, Rejection, ServoConfig, ServoState};
use puma_traj::{JointMove, Trajectory};

/// A 2-second move of every joint by 0.4-0.7 rad from the current setpoint (peak speeds
/// 0.75-1.3 rad/s).
fn motion(from: JointVector) -> Box<dyn Trajectory> {
    Box::new(JointMove::with_duration(from, from + MOTION, 2.0))
}

const MOTION: JointVector = JointVector::new(0.7, -0.6, 0.5, 0.4, -0.4, 0.5);

#[test]
fn holds_and_tracks_a_move_then_holds_at_the_goal() {
    let mut s = calibrated(1, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    s.run_for(0.5);
    let held = s.status();
    for i in 0..N_JOINTS {
        assert!(
            (held.q_des[i] - held.q[i]).abs() < 0.02,
            "hold error joint {}",
            i + 1
        );
    }
    let start = JointVector::from(held.q_des);
    assert!(h.send(Command::Move(motion(start))).is_ok());
    let mut worst: f64 = 0.0;
    let done = s.run_until(5.0, |s| {
        let st = s.status();
        for i in 0..N_JOINTS {
            worst = worst.max((st.q_des[i] - st.q[i]).abs());
        }
        st.state == ServoState::Holding && st.ticks > 0
    });
    assert!(done);
    assert!(worst < 0.06, "worst tracking error {worst}");
    s.run_for(0.5);
    let goal = start + MOTION;
    let st = s.status();
    assert!((JointVector::from(st.q_des) - goal).amax() < 1e-12);
    // The steady-state error of a PD against stiction is at most the static friction level
    // over the proportional gain, per joint.
    let model = puma_model::Model::puma560();
    let kp = [700.0, 1100.0, 400.0, 40.0, 30.0, 40.0];
    let truth = s.arm().true_q();
    for i in 0..N_JOINTS {
        let ts = model.static_friction().0[i].max(-model.static_friction().1[i]);
        let bound = 1.1 * ts / kp[i] + 0.003;
        assert!(
            (truth[i] - goal[i]).abs() < bound,
            "joint {}: {} vs {} (bound {bound})",
            i + 1,
            truth[i],
            goal[i]
        );
    }
}

#[test]
fn uncalibrated_arm_refuses_motion_and_stays_safe() {
    let mut s = servo(sim(2, &[]), ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    h.send(Command::Move(motion(JointVector::zeros())))
        .ok()
        .unwrap();
    h.send(Command::Hold).ok().unwrap();
    s.run_for(0.2);
    assert_eq!(s.state(), ServoState::PoweredOff);
    assert_eq!(s.status().last_rejection, Some(Rejection::NotCalibrated));
    assert_eq!(s.status().rejected_commands, 2);
    assert!(s.arm().plant().state().current_a.iter().all(|i| *i == 0.0));
}

#[test]
fn trajectory_that_does_not_start_here_is_rejected() {
    let mut s = calibrated(3, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    let here = JointVector::from(s.status().q_des);
    let elsewhere = here + JointVector::new(0.0, 0.1, 0.0, 0.0, 0.0, 0.0);
    h.send(Command::Move(motion(elsewhere))).ok().unwrap();
    s.run_for(0.01);
    assert_eq!(s.state(), ServoState::Holding);
    assert!(matches!(
        s.status().last_rejection,
        Some(Rejection::TrajectoryStartMismatch { joint: 2, .. })
    ));
}

/// Injects `fault` 0.8 s into a move and runs 3 s more. Returns the loop and the largest true
/// joint speed seen after the fault (to check the arm stopped).
fn fault_mid_motion(
    fault: &str,
    seed: u64,
) -> (TestLoop, puma_servo::ServoHandle<TestController>, f64) {
    // Calibration ends near t = 2.2 s of simulated time; the move starts right after it.
    let mut s = calibrated(seed, &[fault], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    let t_cal = s.status().t_s;
    assert!(t_cal < 3.0, "calibration took {t_cal} s");
    let start = JointVector::from(s.status().q_des);
    h.send(Command::Move(motion(start))).ok().unwrap();
    let model = puma_model::Model::puma560();
    let mut worst_excess: f64 = 0.0;
    s.run_until(8.0, |s| {
        let q = s.arm().true_q();
        for i in 0..N_JOINTS {
            worst_excess = worst_excess
                .max(model.lower_limits()[i] - q[i])
                .max(q[i] - model.upper_limits()[i]);
        }
        s.status().t_s > 6.5
    });
    assert!(
        worst_excess <= 0.0,
        "{fault}: soft limit exceeded by {worst_excess} rad"
    );
    let speed = s.arm().plant().state().qd.amax();
    (s, h, speed)
}

fn assert_safe(s: &TestLoop, speed: f64, fault: &str) {
    assert!(
        matches!(
            s.state(),
            ServoState::Fault { .. } | ServoState::EmergencyStop
        ),
        "{fault}: state {:?}",
        s.state()
    );
    // Amplifiers off: no current; brakes on joints 1-3: at rest.
    let plant = s.arm().plant().state();
    assert!(
        plant.current_a.iter().all(|i| i.abs() < 1e-3),
        "{fault}: current {:?}",
        plant.current_a
    );
    for i in 0..3 {
        assert!(
            plant.qd[i].abs() < 1e-3,
            "{fault}: joint {} still moving",
            i + 1
        );
    }
    assert!(speed < 0.05, "{fault}: arm moving at {speed} rad/s");
}

/// Whether the record names the violation the injected fault should cause.
fn record_has(record: &puma_servo::FaultRecord, fault: &str) -> bool {
    let kind = fault.split([':', '@']).next().unwrap_or("");
    let expected = match kind {
        "encoder-stuck" => "encoder-stuck",
        "encoder-jump" => "encoder-jump",
        "pot-open" => "pot-open-circuit",
        "amp-fault" => "amplifier-fault",
        "power-loss" => "arm-power-lost",
        "collision" => "collision",
        _ => return false,
    };
    record.violations.contains_name(expected)
}

#[test]
fn every_injectable_fault_mid_motion_ends_safe_with_its_reason() {
    type Expect = fn(&FaultReason) -> bool;
    let cases: [(&str, Expect); 8] = [
        ("encoder-stuck:2@3.0", |r| {
            matches!(r, FaultReason::EncoderStuck { joint: 2, .. })
        }),
        ("encoder-jump:3@3.0", |r| {
            matches!(r, FaultReason::EncoderJump { joint: 3, .. })
        }),
        ("pot-open:4@3.0", |r| {
            matches!(r, FaultReason::PotOpenCircuit { joint: 4, .. })
        }),
        ("amp-fault:1@3.0", |r| {
            matches!(r, FaultReason::AmplifierFault { joint: 1 })
        }),
        // A DAC that no longer follows shows as torque the model cannot explain (the momentum
        // observer's "external" torque), or as a following error.
        ("dac-stuck:2@3.0", |r| {
            matches!(
                r,
                FaultReason::Collision { joint: 2, .. }
                    | FaultReason::FollowingError { .. }
                    | FaultReason::TorqueSaturation { .. }
            )
        }),
        ("power-loss@3.0", |r| matches!(r, FaultReason::ArmPowerLost)),
        ("estop@3.0", |_| true),
        ("collision:2@3.0", |r| {
            matches!(r, FaultReason::Collision { joint: 2, .. })
        }),
    ];
    for (fault, expected) in cases {
        let (s, _, speed) = fault_mid_motion(fault, 11);
        assert_safe(&s, speed, fault);
        let record = s.last_fault().copied().expect("a fault record");
        match s.state() {
            // The cause is the first violation found; a sensor fault can show first as its
            // consequence (a stuck encoder as torque the model cannot explain), and is then
            // recorded among the violations that followed.
            ServoState::Fault { reason } => {
                assert_eq!(reason, record.reason, "{fault}");
                assert!(
                    expected(&reason) || record_has(&record, fault),
                    "{fault}: cause {reason}, violations {:?}",
                    record.violations.names().collect::<Vec<_>>()
                );
            }
            ServoState::EmergencyStop => assert!(fault.starts_with("estop"), "{fault}"),
            other => panic!("{fault}: {other:?}"),
        }
    }
}

#[test]
fn a_fault_needs_a_reset_and_reset_resumes_holding() {
    let (mut s, mut h, _) = fault_mid_motion("collision:2@3.0", 12);
    s.run_for(1.0);
    assert!(
        matches!(s.state(), ServoState::Fault { .. }),
        "stays in fault"
    );
    h.send(Command::Move(motion(JointVector::from(s.status().q_des))))
        .ok()
        .unwrap();
    s.run_for(0.1);
    // The refusal names the state and the fault, so a client learns why at once.
    let ServoState::Fault { reason } = s.state() else {
        unreachable!("checked above")
    };
    assert_eq!(
        s.status().last_rejection,
        Some(Rejection::InFault {
            state: "fault",
            fault: Some(reason)
        })
    );
    assert_eq!(reason.name(), "collision");
    h.send(Command::Reset).ok().unwrap();
    s.run_for(0.5);
    assert_eq!(s.state(), ServoState::Holding);
    // Power lost: reset is refused until power returns.
    let (mut s, mut h, _) = fault_mid_motion("power-loss@3.0", 13);
    h.send(Command::Reset).ok().unwrap();
    s.run_for(0.1);
    assert_eq!(s.status().last_rejection, Some(Rejection::CannotReset));
    assert!(matches!(s.state(), ServoState::Fault { .. }));
}

#[test]
fn encoder_faults_lose_the_calibration() {
    let (mut s, mut h, _) = fault_mid_motion("encoder-jump:3@3.0", 14);
    h.send(Command::Reset).ok().unwrap();
    s.run_for(0.1);
    assert_eq!(s.state(), ServoState::PoweredOff);
}

#[test]
fn controlled_stop_on_request_decelerates_along_the_path() {
    let mut s = calibrated(4, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    let start = JointVector::from(s.status().q_des);
    let goal = start + JointVector::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    let m = JointMove::with_duration(start, goal, 2.0);
    h.send(Command::Move(Box::new(m))).ok().unwrap();
    s.run_for(1.0);
    h.send(Command::Stop).ok().unwrap();
    let mut worst_acc: f64 = 0.0;
    let stopped = s.run_until(3.0, |s| {
        worst_acc = worst_acc.max(s.status().q_des[0]);
        s.state() == ServoState::Holding
    });
    assert!(stopped);
    let q_stop = s.status().q_des[0];
    // Stopped on the path, between where the stop began and the goal.
    assert!(q_stop > m.sample(1.0).q[0] && q_stop < goal[0], "{q_stop}");
    let _ = worst_acc;
}

#[test]
fn timing_statistics_count_every_tick() {
    let mut s = calibrated(5, &[], ServoConfig::default());
    let before = s.timing().lateness.total();
    s.run_ticks(1000);
    let t = s.timing();
    assert_eq!(t.lateness.total() - before, 1000);
    assert_eq!(t.deadline_misses, 0, "simulated time never misses");
    // The measured period on the simulator's clock is the nominal 1 ms.
    assert!((t.period.quantile_us(0.5) - 1000.0).abs() <= 1.0);
    assert!(t.compute.quantile_us(0.99) > 0.0);
}

#[test]
fn log_has_every_tick_in_mcap_and_csv() {
    let dir = std::env::temp_dir().join(format!("puma-servo-log-{}", std::process::id()));
    let config = ServoConfig {
        log: LogFiles {
            mcap: Some(dir.join("run.mcap")),
            csv: Some(dir.join("run.csv")),
            ..Default::default()
        },
        ..ServoConfig::default()
    };
    let mut s = calibrated(6, &[], config);
    s.run_ticks(500);
    let ticks = s.status().ticks;
    let (_, summary, _) = s.finish().unwrap();
    assert_eq!(summary.dropped, 0);
    assert_eq!(summary.written, ticks);
    let rows = puma_servo::log::read_csv_rows(&dir.join("run.csv")).unwrap();
    assert_eq!(rows.len() as u64, ticks + 1);
    assert_eq!(rows[0][0], "tick");
    assert_eq!(rows[0].len(), rows[1].len(), "header and rows agree");
    let mcap = std::fs::read(dir.join("run.mcap")).unwrap();
    assert!(mcap.starts_with(b"\x89MCAP0\r\n"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_full_log_ring_counts_what_it_drops() {
    let config = ServoConfig {
        log_capacity: 4,
        ..ServoConfig::default()
    };
    let mut s = servo(sim(7, &[]), config);
    // The drain thread is slower than 2000 ticks in a burst of simulated time.
    s.run_ticks(2000);
    let (_, summary, _) = s.finish().unwrap();
    assert_eq!(summary.written + summary.dropped, 2000);
    assert!(summary.dropped > 0);
}

#[test]
fn switching_controllers_is_bumpless() {
    let mut s = calibrated(8, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    s.run_for(0.5);
    let before = JointVector::from(s.status().tau);
    // A controller whose own output differs by 5 N m on joint 2 (less than joint 2's static
    // friction, so the arm stays where it is and the torque can be compared).
    let mut other = before;
    other[1] += 5.0;
    h.send(Command::SetController(Box::new(Either::Second(Constant(
        other,
    )))))
    .ok()
    .unwrap();
    s.run_ticks(1);
    let after = JointVector::from(s.status().tau);
    let quantum = 97.1 / 2048.0;
    assert!(
        (after - before).amax() < 2.0 * quantum + 0.5,
        "{before} -> {after}"
    );
    // And it converges to the new controller's output.
    s.run_for(1.0);
    assert!((JointVector::from(s.status().tau)[1] - other[1]).abs() < 0.5);
}

#[test]
fn a_calibration_hands_the_loop_an_arm_at_rest() {
    // The last joint to find its index was still searching when the run ended: the hold then
    // stepped its torque while it slid, which the collision observer took for an obstacle on
    // a slow machine (200 Hz through the emulated card).
    for rate_hz in [1000.0, 200.0] {
        for seed in 1..=4 {
            let config = ServoConfig {
                rate_hz,
                ..ServoConfig::default()
            };
            let mut s = calibrated(seed, &[], config);
            // The run ends below 0.01 rad/s as its filtered velocity measures it; the truth
            // may differ by the filter's lag and a count (the searches ran at 0.04-0.06).
            let qd = s.arm().plant().state().qd;
            assert!(
                qd.amax() < 0.02,
                "{rate_hz} Hz, seed {seed}: the arm moves at {qd:?} rad/s at the handover"
            );
            s.run_for(1.0);
            assert_eq!(s.state(), ServoState::Holding, "{rate_hz} Hz, seed {seed}");
        }
    }
}
