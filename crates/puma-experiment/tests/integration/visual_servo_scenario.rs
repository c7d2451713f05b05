//! The visual-servo scenario end to end on the simulated arm: hand-eye calibration against the
//! simulator's hidden mount, IBVS and PBVS from the 0.1 m / 20 deg offset, tracking a target at
//! 20 mm/s. The figures are printed (`-- --nocapture`) and checked against the targets.

use puma_experiment::experiment::ExperimentOptions;
use puma_experiment::visual;

#[test]
fn hand_eye_then_ibvs_and_pbvs_converge_and_tracking_follows() {
    let out = std::env::temp_dir().join(format!("puma-visual-{}", std::process::id()));
    let options = ExperimentOptions::new(out.clone());
    let run = visual::run(&options).unwrap();
    let m = &run.metrics;
    println!("{}", serde_json::to_string_pretty(m).unwrap());
    assert!(m.hand_eye.translation_error_mm < m.hand_eye.nominal_translation_error_mm);
    for (name, r) in [("ibvs", &m.ibvs), ("pbvs", &m.pbvs)] {
        assert!(r.converged, "{name}: {r:?}");
        assert!(r.final_corner_error_px < 1.0, "{name}: {r:?}");
        assert!(
            r.min_border_distance_px > 0.0,
            "{name}: a corner left the image"
        );
    }
    assert!(m.tracking.rms_lag_px.is_finite());
    // The files: metrics.json under scenarios.visual-servo, the table, the series, the figures.
    let files = visual::write_files(&out, &run, true).unwrap();
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    let object = &metrics["scenarios"]["visual-servo"];
    for key in ["ibvs", "pbvs"] {
        for field in [
            "converged",
            "convergence_s",
            "final_corner_error_px",
            "max_corner_error_px",
            "final_position_error_mm",
            "final_rotation_error_deg",
        ] {
            assert!(!object[key][field].is_null(), "{key}.{field}");
        }
    }
    assert!(object["tracking"]["rms_lag_px"].is_number());
    assert!(object["tracking"]["max_lag_px"].is_number());
    assert!(object["hand_eye"]["translation_error_mm"].is_number());
    assert!(object["hand_eye"]["rotation_error_deg"].is_number());
    for stem in [
        "vs_image_plane",
        "vs_feature_error",
        "vs_camera_velocity",
        "vs_hand_eye_residuals",
    ] {
        let png = out.join(format!("{stem}.png"));
        assert!(files.contains(&png), "{stem}");
        assert!(
            std::fs::metadata(&png).unwrap().len() > 10_000,
            "{stem} is drawn"
        );
    }
    let _ = std::fs::remove_dir_all(out);
}
