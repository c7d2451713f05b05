//! # puma-sim: the simulated PUMA 560
//!
//! A realistic arm behind the same [`puma_hw::ArmIo`] trait as a real interface card, so every
//! later stage (servo loop, controllers, tasks, network) runs unchanged on it:
//!
//! * [`plant`]: rigid-body dynamics of the reference parameters (optionally perturbed: inertia
//!   and friction scales, payload) plus what the seed paper blames for its steady-state error: stiction
//!   (Karnopp stick/slip), Coulomb and viscous friction, gear backlash on the wrist, and the
//!   motors' current servos (first-order lag, current and voltage limits, back-EMF); brakes and
//!   hard stops. Fixed semi-implicit Euler sub-steps (10 kHz), deterministic;
//! * [`arm`]: the sensors and actuators at the I/O level: wrapping 16-bit quadrature counters,
//!   index pulses latched by the card, potentiometers with noise and nonlinearity through a
//!   12-bit ADC, a 12-bit DAC; random (seeded) power-on pose, so the encoder offsets are unknown
//!   as on the real arm; paced to the wall clock or as fast as possible;
//! * [`faults`]: `encoder-stuck`, `encoder-jump`, `pot-open`, `amp-fault`, `dac-stuck`,
//!   `power-loss`, `estop`, `collision` (and `index-missing`), injected at a given simulated
//!   time;
//! * [`scene`] and [`contact`]: the world the tool can touch (boxes and half-spaces with
//!   stiffness, damping and friction; a table by default) and the contact of the tool's
//!   spherical tip with it: penalty normal force, regularised Coulomb friction, applied to the
//!   arm through the tool's Jacobian in every sub-step;
//! * [`config`]: simulator-only constants (`config/plant.toml`), each marked with its source or
//!   as an assumption;
//! * [`wrench_sensor`]: the wrist force/torque sensor behind [`puma_hw::WrenchSensor`]: bias,
//!   drift, noise, resolution and range on the ATI Gamma SI-130-10's figures, with faults.

#![deny(missing_docs)]
// Per-joint loops index several parallel arrays by joint number, as the math is written.
#![allow(clippy::needless_range_loop)]

pub mod arm;
pub mod config;
pub mod contact;
pub mod faults;
pub mod plant;
pub mod scene;
pub mod wrench_sensor;

pub use arm::{Pacing, SimBuildError, SimOptions, SimulatedArm, TruthSample};
pub use config::{PlantConfig, PlantConfigError};
pub use faults::{FaultKind, FaultParseError, FaultSpec};
pub use plant::{Drive, Plant, PlantState};
pub use scene::{Scene, SceneError};
pub use wrench_sensor::{SimulatedWrenchSensor, WrenchSensorSimConfig, WrenchSimError};
