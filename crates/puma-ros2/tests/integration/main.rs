//! The bridge's conversions against independent references: the model's forward kinematics,
//! the joint trajectory controller's semantics, rmw_zenoh's token strings.

mod frames;
mod trajectory;
mod wire;
