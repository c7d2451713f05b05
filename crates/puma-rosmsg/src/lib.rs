//! # puma-rosmsg: the ROS 2 messages openpuma speaks, without a middleware
//!
//! `sensor_msgs/msg/JointState`, `std_msgs/msg/String`, `tf2_msgs/msg/TFMessage` and
//! `trajectory_msgs/msg/JointTrajectory` (with the types they contain) as Rust structs
//! ([`messages`]); for each its `.msg` definition, from which its REP-2016 type hash and its
//! `ros2msg` schema are derived ([`description`]); CDR payloads with the encapsulation header
//! ([`cdr`]). The ROS 2 bridge (`puma-ros2`) sends them over rmw_zenoh's wire format, and the
//! servo log writes `/joint_states` into its MCAP files with them, so both speak one type.

#![deny(missing_docs)]

pub mod cdr;
pub mod description;
pub mod messages;

pub use description::MessageType;
pub use messages::*;

/// What went wrong with a message or a definition.
#[derive(Debug, thiserror::Error)]
pub enum RosMsgError {
    /// A definition this crate carries does not parse (a bug here, caught by the tests).
    #[error("{type_name} line {line}: {what}")]
    Definition {
        /// The type.
        type_name: &'static str,
        /// The definition's line (from 1).
        line: usize,
        /// What is wrong.
        what: String,
    },
    /// A message could not be encoded.
    #[error("encoding a {type_name}: {what}")]
    Encode {
        /// The type.
        type_name: &'static str,
        /// What failed.
        what: String,
    },
    /// A payload is not a valid message of the type.
    #[error("decoding a {type_name}: {what}")]
    Decode {
        /// The type.
        type_name: &'static str,
        /// What is wrong.
        what: String,
    },
}
