//! The integration tests of `puma-model` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-model --test integration <module>::`.
//! Apart, as binaries of their own: no_alloc (a counting global allocator).

mod akb_vs_standard;
mod properties;
mod rtb_fixtures;
