//! Calls one dynamics routine a given number of times on varied states, for counting its
//! instructions (`bench/instruction_counts.sh` runs it under valgrind's cachegrind). An
//! instruction count does not change with the machine's load as a time does, so it shows what
//! a change to a routine did even on a busy shared machine.
//!
//! ```sh
//! cargo run --release -p puma-model --example dynamics_calls -- rnea 20000
//! ```

use std::hint::black_box;
use std::process::ExitCode;

use puma_model::{JointVector, Model};

const ROUTINES: [&str; 5] = ["rnea", "inertia", "gravity", "fdyn", "fdyn_aba"];

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(routine), Some(calls)) = (args.first(), args.get(1)) else {
        eprintln!("usage: dynamics_calls {} CALLS", ROUTINES.join("|"));
        return ExitCode::FAILURE;
    };
    if !ROUTINES.contains(&routine.as_str()) {
        eprintln!(
            "unknown routine '{routine}': one of {}",
            ROUTINES.join(", ")
        );
        return ExitCode::FAILURE;
    }
    let Ok(calls) = calls.parse::<usize>() else {
        eprintln!("CALLS must be a whole number, not '{calls}'");
        return ExitCode::FAILURE;
    };
    let model = Model::puma560();
    let states: Vec<JointVector> = (0..256)
        .map(|k| JointVector::from_fn(|i, _| ((k * 7 + i * 3) as f64).sin() * 2.0))
        .collect();
    let mut sink = 0.0;
    for k in 0..calls {
        let q = black_box(&states[k % 256]);
        let (qd, u) = (&states[(k + 1) % 256], &states[(k + 2) % 256]);
        sink += match routine.as_str() {
            "rnea" => model.rnea(q, qd, u)[3],
            "inertia" => model.inertia(q)[(3, 2)],
            "gravity" => model.gravity(q)[1],
            "fdyn" => model.forward_dynamics(q, qd, u).map_or(0.0, |a| a[2]),
            _ => model.forward_dynamics_aba(q, qd, u)[2],
        };
    }
    println!("{sink}");
    ExitCode::SUCCESS
}
