//! # puma-servo: the servo loop and the safety supervisor
//!
//! The heart of the seed paper's Figure 2: a fixed-rate loop that reads the arm, samples the
//! trajectory, runs a controller and writes torques, every tick, on absolute deadlines, behind
//! a safety supervisor that stops the arm before any limit is passed.
//!
//! * [`servo`]: [`ServoLoop`] over any [`puma_hw::ArmIo`] + [`puma_hw::CycleClock`] (the
//!   simulated arm or a real card): one tick in order, and the state machine;
//! * [`supervisor`]: every check and every reaction, in one place (the reflex list);
//! * [`safety`]: [`FaultReason`] (every fault named, with joint, value and limit), its
//!   [`Reaction`], [`ViolationSet`] and [`SafetyLimits`];
//! * [`aftermath`]: what the arm did after a fault, until it was at rest ([`FaultRecord`]);
//! * [`state`]: the states, command rejections and stop causes; [`command`]: the commands and
//!   the lock-free queues ([`ServoHandle`]); [`config`]: [`ServoConfig`];
//! * `setpoint`, `measure`, `actuation`, `clock`: the setpoint of each state, the measurement,
//!   the controller with its bumpless transfer, the deadlines (internal);
//! * [`figures`]: per-motion figures ([`MotionStats`]);
//! * [`contact`]: the guard of a guarded move ([`ContactGuard`]) and the figures of a contact
//!   phase ([`ContactStats`]: impact peak, force error, losses of contact);
//! * [`stats`]: lateness, compute-time and period histograms, deadline misses;
//! * [`log`]: every tick into a bounded lock-free ring drained by a non-real-time thread to MCAP
//!   (Foxglove) and CSV, drops counted;
//! * [`node`]: the loop on a thread of its own ([`ServoThread`]), its status published
//!   through a triple buffer ([`StatusReader`]);
//! * [`rt`]: best-effort memory locking and SCHED_FIFO;
//! * [`wrench`]: the wrist sensor's reading as the loop uses it: tared, the tool's weight
//!   removed, at the tool centre point ([`WrenchStatus`]).
//!
//! Inside a tick nothing allocates, locks or blocks on anything but the arm's own I/O.
//!
//! A loop on the simulated arm (as fast as the computer goes, 1 kHz of arm time) with the
//! full computed torque chosen by name: the power-on calibration, a 0.3 rad move of the waist,
//! and one second of hold at its goal, through which the true arm (the simulator's, not the
//! loop's measurement) stays within 2 mrad of the goal on every joint (the paper's `ct`, which
//! has no friction term, stops 12.5 mrad short on the waist and fails the same check).
//!
//! ```
//! use puma_control::AnyController;
//! use puma_hw::{CalibrationOptions, IoConfig};
//! use puma_model::{JointVector, Model};
//! use puma_servo::{Command, ServoConfig, ServoLoop, ServoState};
//! use puma_sim::{SimOptions, SimulatedArm};
//! use puma_traj::JointMove;
//!
//! let arm = SimulatedArm::new(SimOptions::default());
//! let controller = AnyController::by_name("ct-full").unwrap();
//! let io = IoConfig::puma560();
//! let mut servo =
//!     ServoLoop::new(arm, Model::puma560(), &io, controller, ServoConfig::default()).unwrap();
//! let mut handle = servo.take_handle().unwrap();
//! servo.calibrate(CalibrationOptions::default()).unwrap();
//! assert_eq!(servo.state(), ServoState::Holding);
//!
//! let start = JointVector::from(servo.status().q_des);
//! let goal = start + JointVector::new(0.3, 0.0, 0.0, 0.0, 0.0, 0.0);
//! let motion = JointMove::with_duration(start, goal, 1.0);
//! assert!(handle.send(Command::Move(Box::new(motion))).is_ok());
//! servo.run_for(0.1);
//! assert_eq!(servo.state(), ServoState::Moving);
//! assert!(servo.run_until(2.0, |s| s.state() == ServoState::Holding));
//!
//! for _ in 0..4 {
//!     servo.run_for(0.25);
//!     let error = servo.arm().true_q() - goal;
//!     assert!(error.amax() < 2e-3, "{error}");
//! }
//! let status = servo.status();
//! assert_eq!(status.state, ServoState::Holding);
//! assert_eq!(JointVector::from(status.q_des), goal);
//! ```

#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

mod actuation;
pub mod aftermath;
mod clock;
pub mod command;
pub mod config;
pub mod contact;
pub mod figures;
pub mod log;
mod measure;
pub mod node;
pub mod rt;
pub mod safety;
pub mod servo;
mod setpoint;
pub mod state;
pub mod stats;
pub mod supervisor;
pub mod wrench;

pub use aftermath::FaultRecord;
pub use command::{Command, Heartbeat, ServoHandle, StreamTarget, StreamVelocity};
pub use config::ServoConfig;
pub use contact::{
    ContactGuard, ContactPhaseKind, ContactStats, CONTACT_FILTER_S, CONTACT_THRESHOLD_N,
    GUARD_TICKS,
};
pub use figures::{MotionStats, MotionTick};
pub use log::{LogFiles, LogSummary, TickRecord};
pub use node::{ServoRunSummary, ServoThread, StatusReader, ThreadOptions};
pub use safety::{FaultReason, Reaction, SafetyLimits, ViolationSet};
pub use servo::{ServoLoop, Status};
pub use state::{Rejection, ServoState, StopCause, StopCauseName};
pub use stats::{Histogram, TimingStats, TimingSummary};
pub use wrench::WrenchStatus;
