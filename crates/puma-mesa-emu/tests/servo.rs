//! The servo loop and its supervisor on the real driver, through the emulated card over UDP, on
//! the wall clock: the power-on calibration from the 7I73's pots and the encoders' index
//! latches, holding, then the faults only a card has: its packets lost (`io-link-lost`), its
//! watchdog biting a stalled loop (`card-watchdog`), and the reset that re-arms it.

// Per-joint loops index several parallel arrays by joint number.
#![allow(clippy::needless_range_loop)]

use puma_control::AnyController;
use puma_hw::{CalibrationOptions, IoConfig};
use puma_mesa::driver::MesaArm;
use puma_mesa::wiring::Wiring;
use puma_mesa_emu::{Emulator, LinkFaults};
use puma_model::Model;
use puma_servo::{Command, FaultReason, ServoConfig, ServoLoop, ServoState};
use puma_sim::{SimOptions, SimulatedArm};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One wall-clock loop at a time: tests run in parallel on shared cores, and a loop stalled by
/// another test's loop shows it as torque the model cannot explain (behaviour is tested here,
/// timing in the benchmarks).
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The sample wiring; a watchdog and a reply timeout that a shared test machine's stalls do not
/// reach (behaviour is tested here, timing in the benchmark).
fn wiring() -> Wiring {
    let mut w = Wiring::sample();
    w.card.watchdog_timeout_ms = 150.0;
    w.card.reply_timeout_us = 20_000;
    w
}

fn calibrated() -> (Emulator, ServoLoop<MesaArm>) {
    calibrated_with(wiring())
}

/// The arm of every test (seed 11), as the simulator builds it.
fn the_arm() -> SimulatedArm {
    SimulatedArm::new(SimOptions {
        seed: 11,
        ..SimOptions::default()
    })
}

/// The loop of every test (pd-gravity, the defaults) on `arm`, not yet calibrated.
fn pd_gravity_loop<A: puma_hw::ArmIo + puma_hw::CycleClock>(arm: A) -> ServoLoop<A> {
    ServoLoop::new(
        arm,
        Model::puma560(),
        &IoConfig::puma560(),
        AnyController::by_name("pd-gravity").unwrap(),
        ServoConfig::default(),
    )
    .unwrap()
}

/// The arm behind the emulated card wired as `cable`, the loop's driver reading its wiring as
/// `file` says (the same but for a mistake a test makes in it); not yet calibrated.
fn through_card(cable: Wiring, file: Wiring) -> (Emulator, ServoLoop<MesaArm>) {
    let emulator = Emulator::start(
        "127.0.0.1:0".parse().unwrap(),
        the_arm(),
        cable,
        LinkFaults::default(),
    )
    .unwrap();
    let driver = MesaArm::connect(emulator.address(), file, &IoConfig::puma560()).unwrap();
    (emulator, pd_gravity_loop(driver))
}

fn calibrated_with(wiring: Wiring) -> (Emulator, ServoLoop<MesaArm>) {
    let (emulator, mut servo) = through_card(wiring.clone(), wiring);
    let report = servo.calibrate(CalibrationOptions::default()).unwrap();
    assert_eq!(servo.state(), ServoState::Holding, "{report:?}");
    (emulator, servo)
}

/// The measured angles agree with the arm's truth behind the card.
fn assert_tracks_truth(servo: &ServoLoop<MesaArm>, emulator: &Emulator) {
    let q = servo.status().q;
    let truth = emulator.status().true_q_rad;
    for j in 0..6 {
        // An encoder count is under 0.1 mrad on every joint.
        assert!(
            (q[j] - truth[j]).abs() < 2e-3,
            "joint {}: measured {} rad, true {} rad",
            j + 1,
            q[j],
            truth[j]
        );
    }
}

fn fault_of(servo: &ServoLoop<MesaArm>) -> FaultReason {
    servo.last_fault().expect("a fault").reason
}

#[test]
fn the_loop_calibrates_through_the_card_and_a_lost_link_is_a_named_fault() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Lost replies are waited for 2 ms each here: three in a row are 6 ms, within the loop's
    // own 20 ms deadline watchdog, so the link's fault is the one found.
    let mut w = wiring();
    w.card.reply_timeout_us = 2_000;
    let (emulator, mut servo) = calibrated_with(w);
    servo.run_for(0.3);
    assert_eq!(servo.state(), ServoState::Holding);
    assert_tracks_truth(&servo, &emulator);
    assert!(
        emulator.status().arm_outputs.amplifiers_enabled,
        "holding: the amplifiers on through the card"
    );
    // Every packet to the card lost from now on.
    emulator.set_link_faults(LinkFaults {
        drop_request_every: Some(1),
        ..LinkFaults::default()
    });
    servo.run_for(0.3);
    assert!(servo.state().is_fault(), "{:?}", servo.state());
    assert_eq!(
        fault_of(&servo),
        FaultReason::IoLinkLost {
            consecutive: 3,
            limit: 3
        }
    );
    assert_eq!(
        fault_of(&servo).to_string(),
        "I/O link lost: 3 consecutive ticks without the card's answer (limit 3)"
    );
    // The link back: the card's watchdog has bitten meanwhile (no pets reached it), the reset
    // re-arms it; the calibration is lost with the link (the counters were not watched).
    emulator.set_link_faults(LinkFaults::default());
    std::thread::sleep(Duration::from_millis(300));
    assert!(emulator.status().pins.watchdog_bitten);
    let mut handle = servo.take_handle().unwrap();
    handle.send(Command::Reset).ok().unwrap();
    servo.run_for(0.1);
    assert_eq!(servo.state(), ServoState::PoweredOff);
    assert!(
        !emulator.status().pins.watchdog_bitten,
        "the reset re-armed the card"
    );
    servo.calibrate(CalibrationOptions::default()).unwrap();
    assert_eq!(servo.state(), ServoState::Holding);
    assert_tracks_truth(&servo, &emulator);
}

#[test]
fn a_stalled_loop_is_caught_by_the_card_watchdog_and_the_reset_re_arms_it() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (emulator, mut servo) = calibrated();
    servo.run_for(0.2);
    assert!(emulator.status().arm_outputs.amplifiers_enabled);
    // The loop's thread stops for twice the card's timeout: the card drops the enables alone.
    let stalled = Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    let s = emulator.status();
    assert!(
        s.pins.watchdog_bitten
            && !s.arm_outputs.amplifiers_enabled
            && !s.arm_outputs.brakes_released,
        "{s:?}"
    );
    assert!(stalled.elapsed() >= Duration::from_millis(300));
    servo.run_for(0.05);
    assert!(servo.state().is_fault());
    assert_eq!(fault_of(&servo), FaultReason::CardWatchdog);
    // Commands other than a reset do not move it.
    let mut handle = servo.take_handle().unwrap();
    handle.send(Command::Reset).ok().unwrap();
    servo.run_for(0.1);
    assert_eq!(
        servo.state(),
        ServoState::PoweredOff,
        "calibration lost with the watchdog"
    );
    assert!(!emulator.status().pins.watchdog_bitten);
    assert_eq!(emulator.status().bites, 1);
}

/// The same move on a loop: from the calibrated hold, every joint out by `step`, 2 s, then
/// 0.5 s of hold; returns the final angles and the worst tracking error per joint.
fn move_and_settle<A: puma_hw::ArmIo + puma_hw::CycleClock>(
    servo: &mut ServoLoop<A>,
) -> ([f64; 6], [f64; 6]) {
    let mut handle = servo.take_handle().unwrap();
    let from = puma_model::JointVector::from(servo.status().q_des);
    let to = from + puma_model::JointVector::new(0.5, -0.3, 0.3, 0.4, -0.4, 0.4);
    handle
        .send(Command::Move(Box::new(
            puma_traj::JointMove::with_duration(from, to, 2.0),
        )))
        .ok()
        .unwrap();
    let mut worst = [0.0f64; 6];
    for _ in 0..50 {
        servo.run_for(0.05);
        let s = servo.status();
        for j in 0..6 {
            worst[j] = worst[j].max((s.q_des[j] - s.q[j]).abs());
        }
        assert!(
            !servo.state().is_fault(),
            "{:?} worst errors {worst:?}",
            servo.last_fault()
        );
    }
    servo.run_for(0.5);
    assert_eq!(servo.state(), ServoState::Holding);
    (servo.status().q, worst)
}

#[test]
fn a_move_through_the_card_ends_where_the_simulated_arm_ends() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // The direct simulated arm, the loop in lock step with it.
    let mut direct = pd_gravity_loop(the_arm());
    direct.calibrate(CalibrationOptions::default()).unwrap();
    let (q_direct, worst_direct) = move_and_settle(&mut direct);
    // The same arm behind the card, the loop on the wall clock.
    let (emulator, mut servo) = calibrated();
    let (q_card, worst_card) = move_and_settle(&mut servo);
    assert_tracks_truth(&servo, &emulator);
    for j in 0..6 {
        // Where friction leaves each joint: the same within 0.2 deg; the tracking error within
        // 0.5 deg of the direct path's (the card adds a network hop and the wall clock's jitter).
        assert!(
            (q_card[j] - q_direct[j]).abs() < 0.2f64.to_radians(),
            "joint {}: through the card {} rad, direct {} rad",
            j + 1,
            q_card[j],
            q_direct[j]
        );
        assert!(
            (worst_card[j] - worst_direct[j]).abs() < 0.5f64.to_radians(),
            "joint {}: worst error through the card {} rad, direct {} rad",
            j + 1,
            worst_card[j],
            worst_direct[j]
        );
    }
}

#[test]
fn a_reversed_amplifier_input_is_stopped_during_calibration_naming_its_joint() {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // The cable as the sample says; the driver's file wrongly says joint 2's input is reversed
    // (docs/hardware.md, commissioning step 5).
    let mut wrong = wiring();
    wrong.joint[1].analog_out_invert = true;
    let (emulator, mut servo) = through_card(wiring(), wrong);
    let _ = servo.calibrate(CalibrationOptions::default());
    assert!(servo.state().is_fault(), "{:?}", servo.state());
    let reason = fault_of(&servo);
    assert_eq!(reason.joint(), Some(2), "{reason}");
    // The card's enables off with the fault.
    std::thread::sleep(Duration::from_millis(20));
    assert!(!emulator.status().arm_outputs.amplifiers_enabled);
}
