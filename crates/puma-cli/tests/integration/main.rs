//! The integration tests of `puma-cli` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-cli --test integration <module>::`.
//! Apart, as binaries of their own: network (its tests start servers and run one at a time) and
//! cpu_affinity (the process's CPUs).

mod cli;
#[path = "../common/mod.rs"]
mod common;
mod contract;
mod experiment;
mod export;
mod fault_campaign_cli;
mod learn;
mod parameter_sets;
mod ros2_log;
