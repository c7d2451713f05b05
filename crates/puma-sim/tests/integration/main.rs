//! The integration tests of `puma-sim` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-sim --test integration <module>::`.
//! Apart, as binaries of their own: wrench_sensor (a counting global allocator).

mod calibration;
mod common;
mod contact;
mod conventions;
mod physics;
mod plant_mismatch;
mod startup_checks;
