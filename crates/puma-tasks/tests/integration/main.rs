//! The integration tests of `puma-tasks` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-tasks --test integration <module>::`.

mod contact_tasks;
mod lab_controller;
mod tasks;
mod vision_tasks;
