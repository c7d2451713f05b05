//! # puma-net: the network of PCs, over Eclipse Zenoh
//!
//! The seed paper's "network of PCs (control, trajectory planning, task planning, sensors)"
//! as Zenoh nodes that can run in one process or on separate machines:
//!
//! * the **control node** ([`ControlNode`]): the servo loop, its safety supervisor and the arm;
//!   publishes `puma/<arm>/state` and `puma/<arm>/events`, answers `puma/<arm>/control`
//!   (the nodes' low-level requests), follows `puma/<arm>/teleop`, and watches
//!   `puma/<arm>/heartbeat` of the node commanding it;
//! * the **planning node** ([`PlannerNode`]): answers `puma/<arm>/task/plan`;
//! * the **task node** ([`TaskNode`]): answers `puma/<arm>/task/<name>` for the other primitive
//!   tasks, executing them through a link to the control node ([`RemoteArm`] across the
//!   network, or the servo thread itself when in the same process);
//! * the **camera nodes**' messages ([`DetectionsMessage`], [`ImageMessage`]) on
//!   `puma/<arm>/sensors/camera/<name>/detections` and `.../image`, which the task node hears
//!   through a [`CameraSubscriber`] for its vision tasks.
//!
//! Messages are JSON with a `"version"` field ([`puma_tasks::wire::API_VERSION`]); the README
//! documents every field. Who may command is decided by Zenoh's own user/password
//! authentication and access-control lists (see `config/zenoh-acl.json5`), not by the nodes.

#![deny(missing_docs)]

mod cameras;
mod control;
mod keys;
mod remote;
mod session;
mod task;

pub use cameras::CameraSubscriber;
pub use control::{
    ControlNode, TeleopCommand, MAX_TELEOP_ANGULAR_RAD_S, MAX_TELEOP_JOINT_RAD_S,
    MAX_TELEOP_LINEAR_M_S,
};
pub use keys::Keys;
/// Moves that state requirements (the coordination level), run by the task node.
pub use puma_tasks::coordinated::{ChoiceNotes, Coordination};
/// The camera nodes' messages (defined beside the camera model, read here and by the tasks).
pub use puma_vision::messages::{
    CameraPose, DetectionsMessage, ImageMessage, TagSeen, CAMERA_API_VERSION,
};
pub use remote::RemoteArm;
pub use session::{close_session, open_session, NetOptions, DEFAULT_ENDPOINT};
pub use task::{PlannerNode, TaskNode};
/// The Zenoh crate the nodes use, for programs and tests that talk to them in Rust.
pub use zenoh;
