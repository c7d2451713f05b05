//! # puma-web: the operator's web page, served by the arm
//!
//! One page a lab leaves open next to the robot: **watch** (the arm in 3D from its own URDF,
//! measured solid and desired as a ghost; the state machine, the controller, a joint table
//! with limit bars, tracking error and torque over the last 10 s, the fault in words, the last
//! task's evaluation), **command** (calibrate, home, move, stop, hold, reset, controller and
//! gains), **teach** (knots, `puma plan` TOML, plan with a preview, follow), **jog**
//! (press-and-hold per joint and per Cartesian axis through the teleoperation stream) and
//! **logs** (the recorded runs, their metrics, downloads).
//!
//! The server is a Zenoh client of the arm's nodes with its own session and credentials
//! ([`link::ArmLink`]): every command is a task request or a teleoperation message on the
//! network, checked there as any client's, so the page is never a way around the nodes, the
//! access control or the safety supervisor. It enforces the roles of the network's own users
//! itself too ([`access`]): an observer's session commands nothing, whatever it sends.
//!
//! Built on axum (HTTP/1 and WebSockets) on tokio; the page and its JavaScript libraries
//! (three.js, urdf-loader, uPlot, vendored at pinned versions with their licences) are
//! embedded in the binary ([`assets`]). No build step.

#![deny(missing_docs)]

pub mod access;
mod api;
pub mod assets;
mod feed;
pub mod knots;
pub mod link;
pub mod login;
pub mod logs;
mod server;

pub use access::{Access, AccessError, Role};
pub use server::{SceneObject, WebOptions, WebServer, WebSummary, DEFAULT_ADDRESS};
