//! State-machine properties: no sequence of commands drives an uncalibrated arm or leaves a
//! fault without a reset; and the watchdog trips on consecutive late ticks.

use crate::common;
use common::*;
use proptest::prelude::*;
use puma_hw::{ArmIo, CycleClock, IoError, RawInputs, RawOutputs};
use puma_model::JointVector;
use puma_servo::{Command, FaultReason, ServoConfig, ServoState};
use puma_sim::SimulatedArm;
use puma_traj::JointMove;

#[derive(Debug, Clone)]
enum Op {
    Move(f64),
    Hold,
    Stop,
    Reset,
    Run(u8),
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (-0.2f64..0.2).prop_map(Op::Move),
        Just(Op::Hold),
        Just(Op::Stop),
        Just(Op::Reset),
        (1u8..50).prop_map(Op::Run),
    ]
}

fn apply(s: &mut TestLoop, h: &mut puma_servo::ServoHandle<TestController>, o: &Op) {
    match o {
        Op::Move(d) => {
            let here = JointVector::from(s.status().q_des);
            let goal = here + JointVector::repeat(*d);
            h.send(Command::Move(Box::new(JointMove::with_duration(
                here, goal, 0.5,
            ))))
            .ok();
        }
        Op::Hold => {
            h.send(Command::Hold).ok();
        }
        Op::Stop => {
            h.send(Command::Stop).ok();
        }
        Op::Reset => {
            h.send(Command::Reset).ok();
        }
        Op::Run(n) => s.run_ticks(*n as u64),
    }
    s.run_ticks(1);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Without calibration no command enables the amplifiers or moves the arm.
    #[test]
    fn uncalibrated_arm_never_moves(ops in prop::collection::vec(op(), 1..30)) {
        let mut s = servo(sim(31, &[]), ServoConfig::default());
        let mut h = s.take_handle().unwrap();
        let q0 = s.arm().true_q();
        for o in &ops {
            apply(&mut s, &mut h, o);
            prop_assert_eq!(s.state(), ServoState::PoweredOff);
            prop_assert!(s.arm().plant().state().current_a.iter().all(|i| *i == 0.0));
        }
        // Braked joints 1-3 stay put.
        for i in 0..3 {
            prop_assert!((s.arm().true_q()[i] - q0[i]).abs() < 1e-6);
        }
    }

    /// Once in a fault, the loop stays in it (arm safe) whatever is commanded, until a reset.
    #[test]
    fn a_fault_stays_until_reset(ops in prop::collection::vec(op(), 1..20)) {
        let mut s = calibrated(32, &["power-loss@2.5"], ServoConfig::default());
        let mut h = s.take_handle().unwrap();
        s.run_for(1.0);
        let power_lost = matches!(s.state(), ServoState::Fault { reason: FaultReason::ArmPowerLost });
        prop_assert!(power_lost, "{:?}", s.state());
        for o in &ops {
            if matches!(o, Op::Reset) {
                continue;
            }
            apply(&mut s, &mut h, o);
            let in_fault = matches!(s.state(), ServoState::Fault { .. });
            prop_assert!(in_fault, "{:?}", s.state());
            prop_assert!(s.arm().plant().state().current_a.iter().all(|i| i.abs() < 1e-3));
        }
    }
}

/// The simulated arm behind host stalls: 3 ms after every tick (`every_tick`: every tick is
/// late), or one 40 ms stall at a deadline. With `sim_clock` the loop sees the simulator's own
/// wall-clock schedule (and whether it waits for the loop); without, a clock like a real card's.
struct HostStalls {
    arm: SimulatedArm,
    every_tick: bool,
    once_at_ns: Option<u64>,
    sim_clock: bool,
}

impl HostStalls {
    fn new(arm: SimulatedArm, every_tick: bool, sim_clock: bool) -> Self {
        Self {
            arm,
            every_tick,
            once_at_ns: None,
            sim_clock,
        }
    }
}

impl ArmIo for HostStalls {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        self.arm.read_inputs()
    }
    fn write_outputs(&mut self, o: &RawOutputs) -> Result<(), IoError> {
        self.arm.write_outputs(o)
    }
}

impl CycleClock for HostStalls {
    fn now_ns(&self) -> u64 {
        self.arm.now_ns()
    }
    fn wait_until(&mut self, deadline_ns: u64) {
        if self.once_at_ns.is_some_and(|at| deadline_ns >= at) {
            self.once_at_ns = None;
            std::thread::sleep(std::time::Duration::from_millis(40));
        }
        self.arm.wait_until(deadline_ns);
        if self.every_tick {
            std::thread::sleep(std::time::Duration::from_millis(3));
        }
    }
    fn wall_instant(&self, deadline_ns: u64) -> Option<std::time::Instant> {
        self.sim_clock.then(|| self.arm.wall_instant(deadline_ns))?
    }
    fn plant_waits_for_loop(&self) -> bool {
        self.sim_clock && self.arm.plant_waits_for_loop()
    }
}

/// A loop paced to the wall clock over `arm`, not yet calibrated.
fn realtime_loop(arm: HostStalls) -> puma_servo::ServoLoop<HostStalls, TestPd> {
    puma_servo::ServoLoop::new(
        arm,
        puma_model::Model::puma560(),
        &puma_hw::IoConfig::puma560(),
        TestPd,
        ServoConfig {
            realtime: true,
            ..ServoConfig::default()
        },
    )
    .unwrap()
}

#[test]
fn consecutive_late_ticks_trip_the_watchdog() {
    let mut s = realtime_loop(HostStalls::new(sim(33, &[]), true, false));
    // The watchdog runs during calibration too: relaxed for it here, as the arm is late from
    // the first tick.
    let limits = *s.limits();
    s.set_limits(puma_servo::SafetyLimits {
        watchdog_s: 100.0,
        ..limits
    });
    s.calibrate(Default::default()).unwrap();
    s.set_limits(limits);
    s.run_ticks(40);
    assert!(s.timing().deadline_misses >= 20);
    match s.state() {
        ServoState::Fault {
            reason: FaultReason::Watchdog { misses, limit },
        } => {
            assert!(misses > limit && limit == 20)
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_host_stall_delays_a_simulated_arm_that_waits_for_the_loop_and_trips_the_watchdog_otherwise() {
    for pacing in [puma_sim::Pacing::FollowsLoop, puma_sim::Pacing::WallClock] {
        let mut s = realtime_loop(HostStalls::new(sim(34, &[]), false, true));
        // Calibrated as fast as possible; then paced, with a stall 0.1 s in.
        s.calibrate(Default::default()).unwrap();
        let t0 = s.arm().now_ns();
        s.arm_mut().arm.set_pacing(pacing);
        s.arm_mut().once_at_ns = Some(t0 + 100_000_000);
        s.run_ticks(300);
        let elapsed_ns = s.arm().now_ns() - t0;
        match pacing {
            puma_sim::Pacing::FollowsLoop => {
                assert_eq!(s.state(), ServoState::Holding);
                // Every tick one period of the plant, the stall included.
                assert_eq!(elapsed_ns, 300 * 1_000_000);
                assert!(s.arm().arm.stalls_absorbed().0 >= 1);
                assert_eq!(s.timing().skipped_deadlines, 0);
            }
            _ => {
                assert!(
                    matches!(
                        s.state(),
                        ServoState::Stopping
                            | ServoState::Fault {
                                reason: FaultReason::Watchdog { .. }
                            }
                    ),
                    "{:?}",
                    s.state()
                );
                assert!(s.timing().skipped_deadlines >= 20);
                assert!(elapsed_ns >= 320 * 1_000_000);
            }
        }
    }
}
