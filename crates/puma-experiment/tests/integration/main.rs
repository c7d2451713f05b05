//! The integration tests of `puma-experiment` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-experiment --test integration <module>::`.

mod collision_false_positives;
mod examples;
mod fault_campaign;
mod force_scenario;
mod rig;
mod vision_faults;
mod visual_servo_scenario;
