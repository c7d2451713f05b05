//! The integration tests of `openpuma` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p openpuma --test integration <module>::`.
//! Apart, as a binary of its own: custom_task (it times a fault into the middle of a step on the
//! wall clock, and other tests' load beside it moves the step).

mod custom_trajectory;
mod examples;
mod stack;
