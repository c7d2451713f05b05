//! The integration tests of `puma-traj` as one test binary: one link instead of one per file
//! (each links the whole dependency graph). Each module is one subject; run one with
//! `cargo test -p puma-traj --test integration <module>::`.

mod cartesian_line;
mod knot_files;
mod paths_from_data;
mod table2_plan;
mod validate;
