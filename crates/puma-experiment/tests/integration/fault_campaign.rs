//! The fault campaign: every injectable fault on every joint, at three seeded random times
//! during motion, with `pd`, `ct` and `ct-full`; and every fault on every joint during
//! calibration, through the rig a lab uses for its own controller ([`puma_experiment::rig`]).
//! Each run must end in a named fault (or the emergency-stop state) with the arm followed to
//! rest, no joint faster than its limit, and no soft limit crossed by more than the
//! documented stopping distance. A fault that cannot matter once calibrated (a dead index
//! channel) must change nothing.
//!
//! The summary is printed (`cargo test -p puma-experiment --test integration fault_campaign:: --
//! --nocapture`); the README's table comes from it.

#![allow(clippy::needless_range_loop)]

use puma_control::AnyController;
use puma_experiment::rig::{self, CampaignCase, RigOptions, RigOutcome};
use puma_hw::N_JOINTS;
use puma_servo::ServoState;
use puma_sim::{FaultKind, FaultSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const CONTROLLERS: [&str; 3] = ["pd", "ct", "ct-full"];

fn spec(text: String) -> FaultSpec {
    text.parse().unwrap_or_else(|e| panic!("{text}: {e}"))
}

fn cases() -> Vec<CampaignCase> {
    let mut rng = ChaCha8Rng::seed_from_u64(560);
    let mut cases = Vec::new();
    for kind in FaultKind::ALL {
        let joints: Vec<Option<usize>> = if kind.per_joint() {
            (1..=N_JOINTS).map(Some).collect()
        } else {
            vec![None]
        };
        for joint in &joints {
            let name = |t: f64| match joint {
                Some(j) => format!("{kind}:{j}@{t:.3}"),
                None => format!("{kind}@{t:.3}"),
            };
            for controller in CONTROLLERS {
                for _ in 0..3 {
                    // Calibration ends at about 2.2 s; the motion runs from then on.
                    let t = rng.gen_range(3.0..6.5);
                    cases.push(CampaignCase {
                        fault: spec(name(t)),
                        controller: controller.to_string(),
                        during_calibration: false,
                        seed: rng.gen_range(1..1000),
                    });
                }
            }
            // During calibration: the searches run from 0.3 s to about 2 s.
            let t = rng.gen_range(0.35..1.2);
            cases.push(CampaignCase {
                fault: spec(name(t)),
                controller: "pd".to_string(),
                during_calibration: true,
                seed: rng.gen_range(1..1000),
            });
        }
    }
    cases
}

#[test]
fn every_fault_on_every_joint_at_random_times_ends_safe() {
    let cases = cases();
    assert!(cases.len() >= 300, "{} runs", cases.len());
    let workers = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .clamp(1, 4);
    let outcomes: Vec<RigOutcome> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let cases = &cases;
                scope.spawn(move || {
                    cases
                        .iter()
                        .skip(w)
                        .step_by(workers)
                        .map(|c| rig::run_case::<AnyController>(c, &RigOptions::default()).unwrap())
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("campaign worker"))
            .collect()
    });
    // The summary: per fault, runs, safe ends, and the causes found.
    println!("fault campaign: {} runs", outcomes.len());
    println!("| fault | runs | safe | causes (first violation) |");
    println!("|---|---|---|---|");
    let mut failures = Vec::new();
    for kind in FaultKind::ALL {
        for calibration in [false, true] {
            let of: Vec<&RigOutcome> = outcomes
                .iter()
                .filter(|o| o.case.fault.kind == kind && o.case.during_calibration == calibration)
                .collect();
            // Each first cause (or the end state, when nothing was found) with its count.
            let mut counts = std::collections::BTreeMap::<&str, usize>::new();
            for o in &of {
                let cause = match (o.state, o.record) {
                    (ServoState::EmergencyStop, _) => "emergency-stop",
                    (_, Some(r)) => r.reason.name(),
                    (s, None) => s.name(),
                };
                *counts.entry(cause).or_default() += 1;
            }
            let causes: Vec<String> = counts.iter().map(|(c, n)| format!("{c} {n}")).collect();
            let safe = of.iter().filter(|o| rig::verdict(o).is_none()).count();
            println!(
                "| {kind}{} | {} | {} | {} |",
                if calibration { " (calibration)" } else { "" },
                of.len(),
                safe,
                causes.join(", ")
            );
            for o in of {
                if let Some(why) = rig::verdict(o) {
                    failures.push(format!(
                        "{:?} {} seed {}: {why}",
                        o.case.fault, o.case.controller, o.case.seed
                    ));
                }
            }
        }
    }
    let mut worst = [0.0f64; N_JOINTS];
    for o in &outcomes {
        if let Some(r) = o.record {
            for i in 0..N_JOINTS {
                worst[i] = worst[i].max(r.stopping_distance_rad[i]);
            }
        }
    }
    println!(
        "largest stopping distance per joint (deg): {:?}",
        worst.map(|w| (w.to_degrees() * 100.0).round() / 100.0)
    );
    assert!(
        failures.is_empty(),
        "{} runs not safe:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
