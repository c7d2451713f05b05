//! No false collision in any run of the paper's experiment: every controller, on the nominal
//! plant, with every link 10 % heavier, and with a 1 kg payload the model does not know. The
//! largest external-torque estimate of each run is read from its own tick log and printed
//! against the threshold's constant part (the README's figures come from
//! `cargo test -p puma-experiment --test integration collision_false_positives:: -- --nocapture`).

use puma_control::AnyController;
use puma_experiment::experiment::{self, ExperimentOptions, CONTROLLERS};
use puma_experiment::rig;
use puma_hw::N_JOINTS;
use puma_model::Model;

/// The largest |external_nm{j}| per joint over a run's CSV log.
fn peak_external_torque(csv: &std::path::Path) -> [f64; N_JOINTS] {
    let text = std::fs::read_to_string(csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let columns: Vec<usize> = (1..=N_JOINTS)
        .map(|j| {
            let name = format!("external_nm{j}");
            header.iter().position(|h| *h == name).unwrap()
        })
        .collect();
    let mut peak = [0.0f64; N_JOINTS];
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        for (j, &c) in columns.iter().enumerate() {
            let v: f64 = fields[c].parse().unwrap();
            peak[j] = peak[j].max(v.abs());
        }
    }
    peak
}

#[test]
fn no_collision_is_found_in_any_experiment_run() {
    let limits = rig::reference_limits();
    let plants = [
        ("nominal", 1.0, 0.0),
        ("+10 % inertia", 1.1, 0.0),
        ("1 kg payload", 1.0, 1.0),
    ];
    let base = std::env::temp_dir().join(format!("puma-false-collisions-{}", std::process::id()));
    // One thread per plant: the experiments are independent.
    let results: Vec<experiment::Metrics> = std::thread::scope(|scope| {
        let runs: Vec<_> = plants
            .iter()
            .enumerate()
            .map(|(k, &(_, inertia_scale, payload_kg))| {
                let out = base.join(k.to_string());
                scope.spawn(move || {
                    let options = ExperimentOptions {
                        inertia_scale,
                        payload: (payload_kg > 0.0).then(|| puma_model::Payload {
                            mass_kg: payload_kg,
                            com_in_flange_m: nalgebra::Vector3::zeros(),
                            inertia_com_kg_m2: nalgebra::Matrix3::zeros(),
                        }),
                        figures: false,
                        ..ExperimentOptions::new(out)
                    };
                    experiment::run::<AnyController>(&Model::puma560(), &options)
                        .unwrap()
                        .0
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    let mut faults = Vec::new();
    eprintln!(
        "| plant | controller | largest |r| per joint (N m) / constant part of the threshold |"
    );
    for (k, ((plant, _, _), metrics)) in plants.iter().zip(&results).enumerate() {
        for controller in CONTROLLERS {
            let m = &metrics.controllers[controller];
            if let Some(f) = &m.fault {
                faults.push(format!("{plant} {controller}: {} ({})", f.name, f.message));
            }
            let peak =
                peak_external_torque(&base.join(k.to_string()).join(controller).join("run.csv"));
            let ratio: Vec<String> = (0..N_JOINTS)
                .map(|i| format!("{:.2} / {:.2}", peak[i], limits.collision_threshold_nm[i]))
                .collect();
            eprintln!("| {plant} | {controller} | {} |", ratio.join(" | "));
        }
    }
    let _ = std::fs::remove_dir_all(&base);
    assert!(faults.is_empty(), "{faults:#?}");
}
