//! # puma-servo: the servo loop and the safety supervisor
//!
//! The heart of the seed paper's Figure 2: a fixed-rate loop that reads the arm, samples the
//! trajectory, runs a controller and writes torques, every tick, on absolute deadlines, behind
//! a safety supervisor that stops the arm before any limit is passed.
//!
//! * [`servo`]: [`ServoLoop`] over any [`puma_hw::ArmIo`] + [`puma_hw::CycleClock`] (the
//!   simulated arm or a real card), its state machine, commands through a lock-free queue;
//! * [`safety`]: [`FaultReason`] (every fault named, with joint, value and limit), its
//!   [`Reaction`], and [`SafetyLimits`];
//! * [`stats`]: lateness, compute-time and period histograms, deadline misses;
//! * [`log`]: every tick into a bounded lock-free ring drained by a non-real-time thread to MCAP
//!   (Foxglove) and CSV, drops counted;
//! * [`node`]: the loop on a thread of its own ([`ServoThread`]), its status published
//!   through a triple buffer ([`StatusReader`]);
//! * [`rt`]: best-effort memory locking and SCHED_FIFO.
//!
//! Inside a tick nothing allocates, locks or blocks on anything but the arm's own I/O.

#![allow(clippy::needless_range_loop)]

pub mod log;
pub mod node;
pub mod rt;
pub mod safety;
pub mod servo;
pub mod stats;

pub use log::{LogFiles, LogSummary, TickRecord};
pub use node::{ServoRunSummary, ServoThread, StatusReader, ThreadOptions};
pub use safety::{FaultReason, Reaction, SafetyLimits};
pub use servo::{
    Command, Heartbeat, MotionStats, Rejection, ServoConfig, ServoHandle, ServoLoop, ServoState,
    Status, StopCause, StreamTarget,
};
pub use stats::{Histogram, TimingStats, TimingSummary};
