//! The bridge's conversions against independent references: the joint trajectory controller's
//! semantics, rmw_zenoh's token strings.

mod trajectory;
mod wire;
