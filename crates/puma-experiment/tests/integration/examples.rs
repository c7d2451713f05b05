//! The crate's examples run as a lab would run them, and say what they should. `cargo test`
//! builds the examples next to the tests (`target/<profile>/examples/`); this test runs them
//! from there, each within an overall limit, in a folder of its own.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Longest an example may run before it is killed and the test fails.
const LIMIT: Duration = Duration::from_secs(300);

fn example(name: &str) -> PathBuf {
    // target/<profile>/deps/examples-<hash> -> target/<profile>/examples/<name>
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(|deps| deps.parent()).unwrap();
    profile_dir.join("examples").join(name)
}

/// Runs an example with `args` in `dir` to its end within [`LIMIT`]: its exit code and output.
fn run(name: &str, args: &[&str], dir: &std::path::Path) -> (Option<i32>, String, String) {
    let path = example(name);
    assert!(path.exists(), "{} not built", path.display());
    let mut child = Command::new(&path)
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        if started.elapsed() > LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{name} still running after {} s: killed", LIMIT.as_secs());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_custom_controller_runs_table2_next_to_the_built_in_ones() {
    let dir = std::env::temp_dir().join(format!("puma-example-cc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (code, stdout, stderr) = run("custom_controller", &["--json"], &dir);
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    let metrics: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    // The same object as `puma experiment --json`.
    for key in ["rate_hz", "trajectory_s", "inertia_scale", "controllers"] {
        assert!(metrics.get(key).is_some(), "no {key} in {metrics}");
    }
    let rms_1_3 = |name: &str| -> f64 {
        let e = &metrics["controllers"][name]["rms_error_dynamic"];
        let v: Vec<f64> = (0..3).map(|j| e[j].as_f64().unwrap()).collect();
        (v.iter().map(|x| x * x).sum::<f64>() / 3.0).sqrt()
    };
    for name in ["pd", "ct", "ct-full", "sliding-mode"] {
        assert!(
            metrics["controllers"][name]["fault"].is_null(),
            "{name}: {}",
            metrics["controllers"][name]
        );
    }
    // The model-based laws track Table 2 far better than PD, the paper's result, and the
    // example's sliding mode is among them (its boundary layer leaves it behind ct-full).
    let (pd, ct_full, sliding) = (rms_1_3("pd"), rms_1_3("ct-full"), rms_1_3("sliding-mode"));
    assert!(
        sliding < pd / 5.0,
        "sliding-mode {sliding} rad against pd {pd}"
    );
    assert!(
        ct_full < sliding,
        "ct-full {ct_full} against sliding-mode {sliding}"
    );
    // Its figures are written under its own name.
    let figures = dir.join("out/custom_controller");
    assert!(
        figures.join("fig_sliding-mode_error.png").exists(),
        "{:?}",
        std::fs::read_dir(&figures).map(|d| d.count())
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_custom_controller_selects_by_name_and_refuses_an_unknown_one() {
    let dir = std::env::temp_dir().join(format!("puma-example-cc-names-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (code, stdout, stderr) = run(
        "custom_controller",
        &["--json", "--controller", "sliding-mode"],
        &dir,
    );
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    let metrics: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let names: Vec<&String> = metrics["controllers"].as_object().unwrap().keys().collect();
    assert_eq!(names, ["sliding-mode"]);
    let (code, _, stderr) = run("custom_controller", &["--controller", "sliding"], &dir);
    assert_ne!(code, Some(0));
    assert!(
        stderr.contains("\"sliding\"")
            && stderr.contains("sliding-mode")
            && stderr.contains("ct-full"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
