//! # puma-experiment: the seed paper's experiment, as a library
//!
//! The experiment of Moreira, Alvito and Lima (Table 2, Figs 5-9) end to end on the simulated
//! arm: for each controller, power-on, calibration through the servo loop, a move to the
//! start, the knot file's trajectory and a hold; then metrics per controller and joint, checked
//! against the paper's claims, and figures in the paper's format. `puma experiment` is a thin
//! command over [`experiment::run`]; an application with controllers of its own runs the same
//! experiment with its controller set ([`puma_control::ControllerSet`]), its controllers next
//! to the built-in ones:
//!
//! ```
//! use puma_control::AnyController;
//! use puma_experiment::experiment::{self, ExperimentOptions};
//!
//! let options = ExperimentOptions {
//!     controllers: vec!["pd".into(), "ct".into()],
//!     figures: false,
//!     ..ExperimentOptions::new(std::env::temp_dir().join("table2"))
//! };
//! let (metrics, _files) = experiment::run::<AnyController>(&puma_model::Model::puma560(), &options)?;
//! assert!(metrics.controllers["ct"].rms_error_dynamic[1] < metrics.controllers["pd"].rms_error_dynamic[1]);
//! # Ok::<(), anyhow::Error>(())
//! ```
//!
//! * [`experiment`]: the runner, its options and its metrics (`metrics.json`);
//! * [`force`]: the force scenario (`--scenario force`): tare, tool identification, guarded
//!   approach, press, slide and retract on the pad and the hard table, with impedance and
//!   hybrid control, through the task layer;
//! * [`learn`]: the learn scenario (`--scenario learn`): the coordinator's learning automaton
//!   choosing controller and speed for a hundred moves with a requirement, against fixed
//!   choices and an oracle from exhaustive trials, every task kept in the history;
//! * [`plots`]: the figures (PNG and SVG, a bundled font, no system library);
//! * [`arm`]: which arm a command drives (`--io sim|mesa:ADDRESS|mesa-emulator`): the simulated
//!   arm, a Mesa 7I97T card, or its emulator with the simulated arm behind it, as one type;
//! * [`setup`]: the parameter sets by name or file, the loop's I/O constants in a model's
//!   joint convention, and the simulated arm a parameter set describes;
//! * [`rig`]: the project's test rigs for any controller: the test motion and the fault
//!   campaign with the supervisor's verdict;
//! * [`vision_bench`]: the simulated arm and its camera on one clock, frames through the
//!   detector;
//! * [`visual`]: the visual-servo scenario (`--scenario visual-servo`): hand-eye calibration,
//!   IBVS and PBVS from an offset start, tracking a moving tag.

#![deny(missing_docs)]

pub mod arm;
pub mod experiment;
pub mod force;
pub mod learn;
pub mod plots;
pub mod rig;
pub mod session;
pub mod setup;
pub mod vision_bench;
pub mod visual;
