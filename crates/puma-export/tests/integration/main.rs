//! The export's ROS 2 messages against the model (the formats themselves are checked by the
//! peers' loaders in `puma-cli`'s tests).

mod ros_frames;
