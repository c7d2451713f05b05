//! # puma-hw: the PUMA 560 at the I/O level
//!
//! In the seed paper a PC reads encoder counters, index pulses and potentiometers and writes DAC
//! torque commands through two interface cards. This crate is that layer, for any arm behind
//! the [`ArmIo`] trait (the simulated arm of `puma-sim` today, a real card's driver tomorrow):
//!
//! * [`io`]: the raw inputs and outputs, one read and one write per servo tick, and the
//!   [`CycleClock`] a loop is paced by;
//! * [`config`]: the per-arm constants file with sources (`config/puma560_io.toml`);
//! * [`convert`]: raw units <-> SI (counts <-> rad, DAC code <-> A <-> N m, ADC code <-> V <->
//!   rad), separate from the trait;
//! * [`encoder`]: 16-bit counters extended to 64 bits every tick, impossible jumps rejected;
//! * [`state`]: joint positions and filtered velocities from the counters;
//! * [`checks`]: the VAL-II joint position overflow test and maximum joint velocity test;
//! * [`calibration`]: the VAL-II power-on calibration from potentiometers and index pulses, as
//!   a tick-driven state machine and a blocking driver;
//! * [`wrench`]: the wrist force/torque sensor as a device ([`WrenchSensor`]: one raw sample
//!   per tick) and its datasheet figures (`config/ati_gamma_si130_10.toml`), counts <-> SI;
//! * [`rig`]: an arm's card and a wrist sensor read as one device ([`WithWrenchSensor`]).
//!
//! Nothing here depends on the arm's dynamic model; routines that want gravity compensation
//! take it as a function.

#![deny(missing_docs)]
// Per-joint loops index several parallel arrays by joint number, as the math is written.
#![allow(clippy::needless_range_loop)]

pub mod calibration;
pub mod checks;
pub mod config;
pub mod convert;
pub mod encoder;
pub mod io;
pub mod rig;
pub mod state;
pub mod wrench;

pub use rig::WithWrenchSensor;

pub use calibration::{
    calibrate, CalibrationError, CalibrationOptions, CalibrationReport, CalibrationStep,
    Calibrator, Feedforward, JointCalibration,
};
pub use checks::{PositionOverflowTest, VelocityTest};
pub use config::{ConfigError, IoConfig, JointIoConfig};
pub use convert::{Conversion, DacCommand};
pub use encoder::{CounterExtender, EncoderBank};
pub use io::{sleep_until, ArmIo, CycleClock, IoError, RawInputs, RawOutputs, WallClock, N_JOINTS};
pub use state::{JointState, VelocityFilter};
pub use wrench::{
    RawWrench, WrenchConfigError, WrenchSensor, WrenchSensorConfig, WRENCH_AXES, WRENCH_AXIS_NAMES,
};

use thiserror::Error;

/// A sensor or limit fault detected at the I/O level, with the joint (1-based) and the values
/// that tripped it.
#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum HwFault {
    /// An encoder changed by more than the joint can physically move in one tick.
    #[error(
        "joint {joint}: encoder jumped {delta_counts} counts in one tick (limit {limit_counts})"
    )]
    EncoderJump {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Observed change (counts).
        delta_counts: i64,
        /// Plausible maximum (counts).
        limit_counts: i64,
    },
    /// Joint position outside the soft limits (position overflow test).
    #[error(
        "joint {joint}: position {:.2} deg outside soft limits [{:.1}, {:.1}] deg",
        position_rad.to_degrees(), lower_rad.to_degrees(), upper_rad.to_degrees()
    )]
    SoftLimit {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Position (rad).
        position_rad: f64,
        /// Lower limit (rad).
        lower_rad: f64,
        /// Upper limit (rad).
        upper_rad: f64,
    },
    /// Encoder position and potentiometer disagree: counts lost or counter overflow mishandled.
    #[error(
        "joint {joint}: encoder says {:.2} deg, potentiometer {:.2} deg (tolerance {:.2} deg)",
        encoder_rad.to_degrees(), pot_rad.to_degrees(), tolerance_rad.to_degrees()
    )]
    EncoderPotMismatch {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Encoder angle (rad).
        encoder_rad: f64,
        /// Potentiometer angle (rad).
        pot_rad: f64,
        /// Allowed difference (rad).
        tolerance_rad: f64,
    },
    /// Joint speed beyond its limit (maximum joint velocity test).
    #[error("joint {joint}: speed {velocity_rad_s:.3} rad/s beyond limit {limit_rad_s:.3} rad/s")]
    Overspeed {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Speed (rad/s).
        velocity_rad_s: f64,
        /// Limit (rad/s).
        limit_rad_s: f64,
    },
    /// Potentiometer reads a rail: open circuit.
    #[error("joint {joint}: potentiometer open circuit (ADC code {code} on a rail)")]
    PotOpenCircuit {
        /// Joint number, 1 to 6.
        joint: usize,
        /// The potentiometer's ADC code, at one of the converter's rails.
        code: u16,
    },
    /// The amplifier reports a fault.
    #[error("joint {joint}: amplifier fault")]
    AmplifierFault {
        /// Joint number, 1 to 6.
        joint: usize,
    },
}
