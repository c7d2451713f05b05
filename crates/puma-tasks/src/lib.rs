//! # puma-tasks: primitive tasks with performance evaluations
//!
//! The building blocks the seed paper's future work names ("move, plan trajectory, follow
//! trajectory ... returning performance evaluations"), on top of the servo loop:
//! `calibrate`, `home`, `move`, `plan`, `follow`, `hold`, `stop`, `controller`, `cancel`, and
//! with a wrist force/torque sensor `tare`, `guarded-move`, `press`, `slide`, `retract` and
//! `identify-tool`, and with a camera on the flange `hand-eye`, `visual-servo` and `track`.
//!
//! * [`requests`]: the tasks as JSON requests, parsed with a precise error for each bad input;
//! * [`planning`]: knots to a validated path with predicted peaks and limit margins;
//! * [`executor`]: one thread running tasks in order from a queue, cancelling and pre-empting
//!   them with a controlled stop, keeping the control node's heartbeat while it commands;
//! * [`evaluation`]: what every motion task returns (tracking errors, final errors in joint
//!   and Cartesian space, torques, energy, margins, loop timing); contact tasks add the loop's
//!   contact figures (`puma_servo::ContactStats`);
//! * [`camera_feed`]: the cameras' detections as the vision tasks read them, and what the task
//!   side knows of the cameras and targets;
//! * [`vision_report`]: what the vision tasks return (a servo's evaluation, a hand-eye
//!   calibration's result and residuals);
//! * [`identification`]: a wrist sensor's carried load and bias from readings at rest;
//! * [`sequence`]: a lab's own composite task, made of the primitives and returning one
//!   evaluation of the whole;
//! * [`coordinated`]: a move that states requirements instead of an algorithm, its controller
//!   and speed chosen by the coordination level's learning automaton (`puma-coordinator`),
//!   which learns from the move's evaluation;
//! * [`link`]: the [`link::ArmLink`] to the control node, in this process ([`link::LocalArm`])
//!   or across the network (the `puma-net` crate);
//! * [`wire`]: the versioned JSON messages between nodes.
//!
//! Nothing here touches I/O: tasks reach the arm only through the servo loop's commands, so
//! every motion passes the safety supervisor.

#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

pub mod camera_feed;
pub mod coordinated;
pub mod error;
pub mod evaluation;
pub mod executor;
pub mod identification;
pub mod journal;
pub mod link;
pub mod planning;
pub mod requests;
pub mod sequence;
pub mod vision_report;
pub mod wire;

pub use camera_feed::{CameraFeed, LatestDetections, TaskCamera, VisionSetup};
pub use coordinated::{outcome_of, ChoiceNotes, CoordinatedMove, Coordination, TaskWatch};
pub use error::TaskError;
pub use evaluation::Evaluation;
pub use executor::{TaskExecutor, TaskOutcome};
pub use journal::{HistoryReader, JournalEntry, TaskJournal};
pub use link::{ArmLink, LocalArm};
pub use requests::{parse_task, QueueMode, Task, TaskRequest};
pub use sequence::{SequenceOutcome, Step, StepOutcome, TaskSequence};
