//! The integration tests of `puma-servo` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-servo --test integration <module>::`.
//! Apart, as binaries of their own: realtime_hygiene (a counting global allocator) and thread_setup
//! (the process's reserved CPU).

mod collision;
#[path = "../common/mod.rs"]
mod common;
mod force_control;
mod force_supervision;
mod guarded_move;
mod log_files;
mod servo;
mod state_machine;
mod streaming_and_node;
mod supervisor;
mod user_controller;
