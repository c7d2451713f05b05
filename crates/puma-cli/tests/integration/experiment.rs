//! The seed paper's claims, checked on the metrics of `puma experiment` (not by eye), and the
//! metrics.json interface.

use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::common;
/// Longest one experiment may run (all six controllers take a few seconds).
const LIMIT: Duration = Duration::from_secs(600);

fn experiment(args: &[&str]) -> Value {
    let dir = std::env::temp_dir().join(format!(
        "puma-experiment-{}-{}",
        std::process::id(),
        args.join("_").replace(['/', ','], "-")
    ));
    let out = common::run(
        Command::new(env!("CARGO_BIN_EXE_puma"))
            .args(["experiment", "--no-figures", "--out", dir.to_str().unwrap()])
            .args(args),
        LIMIT,
        format!("puma experiment {}", args.join(" ")),
    );
    assert!(out.status.success(), "{}", out.stderr);
    let text = std::fs::read_to_string(dir.join("metrics.json")).expect("metrics.json");
    assert!(dir.join("metrics.md").exists());
    let v: Value = serde_json::from_str(&text).unwrap();
    for controller in v["controllers"].as_object().unwrap().keys() {
        assert!(
            dir.join(controller).join("run.mcap").exists(),
            "{controller} log"
        );
        assert!(
            dir.join(controller).join("run.csv").exists(),
            "{controller} log"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
    v
}

fn arr(v: &Value, controller: &str, key: &str) -> [f64; 6] {
    let a = v["controllers"][controller][key]
        .as_array()
        .unwrap_or_else(|| panic!("{controller}.{key}"));
    assert_eq!(a.len(), 6);
    std::array::from_fn(|i| a[i].as_f64().unwrap())
}

/// Root-mean of joints 1-3.
fn arm(x: &[f64; 6]) -> f64 {
    ((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]) / 3.0).sqrt()
}

#[test]
fn paper_claims_hold_on_the_nominal_arm() {
    let v = experiment(&[]);
    assert_eq!(v["rate_hz"], 200.0);
    for c in [
        "pd",
        "ct",
        "pd-gravity",
        "ct-full",
        "ct-observer",
        "ct-integral",
    ] {
        for key in [
            "rms_error_dynamic",
            "max_error_dynamic",
            "rms_error_steady",
            "peak_torque",
            "rms_torque",
        ] {
            arr(&v, c, key);
        }
        assert!(v["controllers"][c]["deadline_misses"].is_u64());
        assert_eq!(v["controllers"][c]["final_state"], "holding", "{c}");
    }
    assert_paper_claims(&v);
}

/// The paper's claims on an experiment's metrics (`metrics.json`), and ct-full's lead.
/// Returns PD's dynamic RMS error over joints 1-3 (rad).
fn assert_paper_claims(v: &serde_json::Value) -> f64 {
    let pd_dyn = arm(&arr(v, "pd", "rms_error_dynamic"));
    let ct_dyn = arm(&arr(v, "ct", "rms_error_dynamic"));
    let pd_steady = arm(&arr(v, "pd", "rms_error_steady"));
    let ct_steady = arm(&arr(v, "ct", "rms_error_steady"));
    // Steady state of the same order: stiction, backlash and motor dynamics are modelled by
    // neither controller.
    let ratio = pd_steady / ct_steady;
    assert!(
        (0.3..=3.0).contains(&ratio),
        "steady-state ratio PD/CT {ratio}"
    );
    // Computed torque tracks significantly better dynamically...
    assert!(
        pd_dyn / ct_dyn >= 1.5,
        "dynamic RMS PD {pd_dyn} vs CT {ct_dyn}"
    );
    // ... with similar torques: peaks within +-40 % of PD's on joints 1-3.
    let (pd_peak, ct_peak) = (arr(v, "pd", "peak_torque"), arr(v, "ct", "peak_torque"));
    for j in 0..3 {
        let r = ct_peak[j] / pd_peak[j];
        assert!(
            (0.6..=1.4).contains(&r),
            "joint {}: peak torque CT/PD {r}",
            j + 1
        );
    }
    // Beyond the paper: the full model with friction compensation, 10 x better than PD.
    let full = arm(&arr(v, "ct-full", "rms_error_dynamic"));
    assert!(pd_dyn / full >= 10.0, "PD {pd_dyn} vs ct-full {full}");
    pd_dyn
}

#[test]
fn paper_claims_with_the_papers_akb_model_on_the_reference_plant() {
    // The seed paper's situation: its controllers with the AKB model on an arm that is not
    // exactly AKB (here the reference plant: rotors 6-105 % lighter than the model's, link 4's
    // centre of mass 37 mm elsewhere, a 1.3 mm shorter forearm). The same metrics object, the
    // same claims.
    let v = experiment(&["--params", "akb"]);
    assert_eq!(v["rate_hz"], 200.0);
    for c in [
        "pd",
        "ct",
        "pd-gravity",
        "ct-full",
        "ct-observer",
        "ct-integral",
    ] {
        assert_eq!(v["controllers"][c]["final_state"], "holding", "{c}");
        assert!(v["controllers"][c]["fault"].is_null(), "{c}");
    }
    let pd_dyn = assert_paper_claims(&v);
    // The same trajectory of the arm as with the reference model: PD uses no model, so its
    // figures are the reference run's to the small difference of the AKB set's Table 2 (its
    // READY flange is 1.3 mm higher).
    let reference = experiment(&["--controllers", "pd"]);
    let pd_ref = arm(&arr(&reference, "pd", "rms_error_dynamic"));
    assert!(
        (pd_dyn - pd_ref).abs() < 0.02 * pd_ref,
        "PD {pd_dyn} vs {pd_ref}"
    );
}

#[test]
fn full_model_controller_stays_ahead_on_a_heavier_arm() {
    let v = experiment(&["--inertia-scale", "1.1", "--controllers", "pd,ct-full"]);
    let pd = arm(&arr(&v, "pd", "rms_error_dynamic"));
    let full = arm(&arr(&v, "ct-full", "rms_error_dynamic"));
    assert!(
        pd / full >= 5.0,
        "PD {pd} vs ct-full {full} on the +10 % arm"
    );
}

#[test]
fn straight_line_mode_runs_from_a_knot_file() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/table2_line.toml"
    );
    let v = experiment(&["--knots", file, "--controllers", "ct-full"]);
    assert_eq!(v["controllers"]["ct-full"]["final_state"], "holding");
    assert!(arm(&arr(&v, "ct-full", "rms_error_dynamic")) < 0.005);
    // Table 2 itself cannot start on a straight line out of READY: the error names the segment.
    let dir = std::env::temp_dir().join(format!("puma-line-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let table2 = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/table2.toml"
    ))
    .unwrap()
    .replace(
        "interpolation = \"cubic\"",
        "interpolation = \"cartesian-line\"",
    );
    let path = dir.join("table2_line_from_ready.toml");
    std::fs::write(&path, table2).unwrap();
    let out = common::run(
        Command::new(env!("CARGO_BIN_EXE_puma")).args([
            "plan",
            path.to_str().unwrap(),
            "--out",
            dir.to_str().unwrap(),
        ]),
        LIMIT,
        "puma plan (a line out of READY)",
    );
    assert_eq!(out.code(), 2);
    let stderr = &out.stderr;
    assert!(
        stderr.contains("segment 0") && stderr.contains("shoulder offset"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `puma experiment` with `args`, which is expected to fail: (exit code, metrics.json, metrics.md,
/// stdout, stderr).
fn failing_experiment(args: &[&str]) -> (i32, Value, String, String, String) {
    let dir = std::env::temp_dir().join(format!(
        "puma-experiment-fault-{}-{}",
        std::process::id(),
        args.join("_").replace(['/', ',', ':', '@'], "-")
    ));
    let out = common::run(
        Command::new(env!("CARGO_BIN_EXE_puma"))
            .args(["experiment", "--no-figures", "--out", dir.to_str().unwrap()])
            .args(args),
        LIMIT,
        format!("puma experiment {}", args.join(" ")),
    );
    let json = std::fs::read_to_string(dir.join("metrics.json")).expect("metrics.json");
    let md = std::fs::read_to_string(dir.join("metrics.md")).expect("metrics.md");
    let v: Value = serde_json::from_str(&json).unwrap();
    for controller in v["controllers"].as_object().unwrap().keys() {
        assert!(
            dir.join(controller).join("run.csv").exists(),
            "{controller} log"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
    (out.code(), v, md, out.stdout, out.stderr)
}

#[test]
fn an_injected_fault_is_named_in_every_run_it_hits_and_fails_the_experiment() {
    // Joint 2's amplifier fails 8 s after power-on: during the trajectory of every run (Table 2
    // runs from 7.6 s with seed 1); the second controller still runs after the first faulted.
    let (code, v, md, stdout, stderr) =
        failing_experiment(&["--controllers", "pd,ct", "--inject", "amp-fault:2@8"]);
    assert_eq!(code, 1, "{stderr}");
    for c in ["pd", "ct"] {
        let m = &v["controllers"][c];
        assert_eq!(m["final_state"], "fault", "{c}: {m}");
        let f = &m["fault"];
        assert_eq!(f["name"], "amplifier-fault", "{c}: {f}");
        assert_eq!(f["phase"], "trajectory", "{c}: {f}");
        assert!(f["message"].as_str().unwrap().contains("joint 2"), "{f}");
        let t = f["t_s"].as_f64().unwrap();
        assert!((8.0..8.05).contains(&t), "{c}: fault seen at {t} s");
        // Tracking figures of the 0.4 s that ran; no steady state was reached.
        let dynamic = arr(&v, c, "rms_error_dynamic");
        assert!(
            dynamic.iter().all(|e| e.is_finite() && *e > 0.0),
            "{dynamic:?}"
        );
        assert!(m["rms_error_steady"]
            .as_array()
            .unwrap()
            .iter()
            .all(Value::is_null));
        assert!(
            md.contains(&format!("| {c} | trajectory | 8.0"))
                && stdout.contains(&format!("| {c} | trajectory | 8.0")),
            "{md}"
        );
        assert!(
            stderr.contains(&format!("{c}: amplifier-fault in trajectory")),
            "{stderr}"
        );
    }
    assert!(
        md.contains("## Faults") && md.contains("| pd | RMS error, steady | - |"),
        "{md}"
    );
    assert!(stderr.contains("2 of 2 runs faulted: ct, pd"), "{stderr}");
}

#[test]
fn a_fault_during_calibration_or_the_move_to_the_start_is_named_with_its_phase() {
    let (code, v, _, _, stderr) =
        failing_experiment(&["--controllers", "ct", "--inject", "estop@1.0"]);
    assert_eq!(code, 1, "{stderr}");
    let f = &v["controllers"]["ct"]["fault"];
    assert_eq!(f["name"], "emergency-stop", "{f}");
    assert_eq!(f["phase"], "calibration", "{f}");
    let (code, v, _, _, stderr) =
        failing_experiment(&["--controllers", "pd", "--inject", "amp-fault:1@4"]);
    assert_eq!(code, 1, "{stderr}");
    let f = &v["controllers"]["pd"]["fault"];
    assert_eq!(f["name"], "amplifier-fault", "{f}");
    assert_eq!(f["phase"], "move to start", "{f}");
    assert!(f["message"].as_str().unwrap().contains("joint 1"), "{f}");
    // No trajectory ran: no tracking figures at all.
    assert!(v["controllers"]["pd"]["rms_error_dynamic"]
        .as_array()
        .unwrap()
        .iter()
        .all(Value::is_null));
}
