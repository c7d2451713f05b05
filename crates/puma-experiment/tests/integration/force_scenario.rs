//! `puma experiment --scenario force` as a library call: four runs from power-on (impedance and
//! hybrid control on the rubber pad and the hard table), their JSON in the shape the issue
//! fixes, the physics of each against its reference (the impact against the spring-mass
//! estimate, hybrid against the targets, impedance worse than hybrid), and the figures and
//! metrics written.

use puma_experiment::experiment::ExperimentOptions;
use puma_experiment::force;
use puma_model::Model;

#[test]
fn the_force_scenario_runs_and_hybrid_control_meets_its_targets() {
    let out = std::env::temp_dir().join(format!("openpuma-force-scenario-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let options = ExperimentOptions::new(out.clone());
    let (metrics, files) = force::run(&Model::puma560(), &options).unwrap();
    eprintln!("{}", force::markdown(&metrics));

    // The contract: {"scenario": "force", "runs": [{controller, surface, ...}]}.
    let json = serde_json::to_value(&metrics).unwrap();
    assert_eq!(json["scenario"], "force");
    let runs = json["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for key in [
        "controller",
        "surface",
        "stiffness_n_per_m",
        "impact_peak_n",
        "force_rms_error_n",
        "force_max_error_n",
        "contact_lost_s",
        "position_rms_error_mm",
        "final_state",
    ] {
        assert!(runs.iter().all(|r| r.get(key).is_some()), "{key}");
    }
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let kept = &written["scenarios"]["force"];
    assert_eq!(kept["scenario"], "force");
    for (k, r) in runs.iter().enumerate() {
        let w = &kept["runs"][k];
        assert_eq!(w["controller"], r["controller"]);
        assert_eq!(w["surface"], r["surface"]);
        let (a, b) = (
            w["force_rms_error_n"].as_f64(),
            r["force_rms_error_n"].as_f64(),
        );
        assert!((a.unwrap() - b.unwrap()).abs() < 1e-12, "{a:?} vs {b:?}");
    }

    let run = |c: &str, s: &str| {
        metrics
            .runs
            .iter()
            .find(|r| r.controller == c && r.surface == s)
            .unwrap()
    };
    for r in &metrics.runs {
        assert_eq!(r.final_state, "holding", "{r:?}");
        assert!(r.failed_task.is_none(), "{r:?}");
        // The tool's load found within 20 g of the probe's file (0.5 kg).
        assert!((r.identified_mass_kg.unwrap() - 0.5).abs() < 0.02, "{r:?}");
        // The impact at 20 mm/s: the spring-mass estimate v sqrt(k m) with the arm's effective
        // mass at the tip, some 6 kg (FORCE_TARGETS.md): 6.9 N on the pad, 22 N on the table.
        let estimate = 0.02 * (r.stiffness_n_per_m * 6.0f64).sqrt();
        let impact = r.impact_peak_n.unwrap();
        assert!(
            impact > 0.5 * estimate && impact < 1.5 * estimate,
            "{r:?}: {impact} vs {estimate}"
        );
    }
    // Hybrid control against the targets (the RMS ones with a quarter's margin for
    // the runs' scatter: the arm's stiction at the slide's start sets them).
    let pad = run("hybrid", "pad");
    let hard = run("hybrid", "hard");
    assert!(pad.force_rms_error_n.unwrap() <= 1.25, "{pad:?}");
    assert!(hard.force_rms_error_n.unwrap() <= 2.0, "{hard:?}");
    assert!(pad.force_max_error_n.unwrap() <= 7.0, "{pad:?}");
    assert!(hard.force_max_error_n.unwrap() <= 15.0, "{hard:?}");
    assert_eq!(pad.contact_lost_s, Some(0.0), "{pad:?}");
    assert!(hard.contact_lost_s.unwrap() <= 0.1, "{hard:?}");
    assert!(pad.impact_peak_n.unwrap() <= 10.0 && hard.impact_peak_n.unwrap() <= 30.0);
    for r in [pad, hard] {
        assert!(r.position_rms_error_mm.unwrap() <= 1.0, "{r:?}");
        assert!((r.hold_force_n.unwrap() - 10.0).abs() < 2.0, "{r:?}");
    }
    // Impedance control, without force feedback, does worse on both surfaces.
    for surface in ["pad", "hard"] {
        let i = run("impedance", surface).force_rms_error_n.unwrap();
        let h = run("hybrid", surface).force_rms_error_n.unwrap();
        assert!(i > 1.3 * h, "{surface}: impedance {i} vs hybrid {h}");
    }
    for stem in [
        "force_normal",
        "force_tangential_error",
        "force_torque_hybrid_pad",
    ] {
        assert!(
            files.iter().any(|f| f.ends_with(format!("{stem}.png"))),
            "{stem}"
        );
        assert!(out.join(format!("{stem}.svg")).exists(), "{stem}");
    }
    assert!(out.join("hybrid-pad").join("run.mcap").exists());
    let _ = std::fs::remove_dir_all(&out);
}
