//! The integration tests of `puma-vision` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-vision --test integration <module>::`.
//! Apart, as binaries of their own: detection (needs the detector feature).

mod camera_sim;
mod hand_eye;
mod hand_eye_refine;
mod visual_servo;
