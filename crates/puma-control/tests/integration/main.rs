//! The integration tests of `puma-control` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-control --test integration <module>::`.
//! Apart, as binaries of their own: no_alloc (a counting global allocator).

mod anti_windup;
mod closed_loop;
mod common;
mod control_laws;
mod switching;
