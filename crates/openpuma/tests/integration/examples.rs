//! The examples run as a user runs them, in their short variant (`OPENPUMA_EXAMPLE_SHORT=1`),
//! each within a time limit (the child is killed on overrun), and their printed figures are
//! checked. `cargo test` builds the examples before it runs the tests; run alone
//! (`cargo test -p openpuma --test integration examples::`) this test builds a missing one itself.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Longest an example may take, built in the test profile (they take a few seconds).
const LIMIT: Duration = Duration::from_secs(180);

/// The example's binary beside this test's: `target/<profile>/examples/<name>`.
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    // target/<profile>/deps/examples-<hash>
    let profile_dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("a test binary lives in target/<profile>/deps");
    let path = profile_dir.join("examples").join(name);
    if !path.exists() {
        let mut build = Command::new(env!("CARGO"));
        build.args(["build", "-p", "openpuma", "--example", name]);
        if profile_dir.file_name().is_some_and(|p| p == "release") {
            build.arg("--release");
        }
        let status = run_within(build, LIMIT).status;
        assert!(status.success(), "building the example {name}: {status}");
    }
    path
}

/// Runs `command` to its end, killing it if it takes longer than `limit`.
fn run_within(mut command: Command, limit: Duration) -> Output {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {command:?}: {e}"));
    let started = Instant::now();
    // Read the pipes on threads of their own, so a chatty child never blocks on a full pipe.
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out = std::thread::spawn(move || {
        let mut s = Vec::new();
        std::io::Read::read_to_end(&mut stdout, &mut s).ok();
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = Vec::new();
        std::io::Read::read_to_end(&mut stderr, &mut s).ok();
        s
    });
    let status = loop {
        if let Some(status) = child.try_wait().expect("waiting for the child") {
            break status;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{command:?} took longer than {} s: killed", limit.as_secs());
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    Output {
        status,
        stdout: out.join().unwrap(),
        stderr: err.join().unwrap(),
    }
}

/// Runs an example in its short variant with `args`; returns its exit code and output.
fn run_example(name: &str, args: &[&str]) -> (i32, String, String) {
    let mut command = Command::new(example(name));
    command.args(args).env("OPENPUMA_EXAMPLE_SHORT", "1");
    let o = run_within(command, LIMIT);
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The whitespace-separated fields after `label` on the line that starts with it.
fn row<'a>(out: &'a str, label: &str) -> Vec<&'a str> {
    let line = out
        .lines()
        .find(|l| l.starts_with(label))
        .unwrap_or_else(|| panic!("no line {label:?} in:\n{out}"));
    line[label.len()..].split_whitespace().collect()
}

fn number(field: &str) -> f64 {
    field
        .parse()
        .unwrap_or_else(|_| panic!("{field:?} is not a number"))
}

#[test]
fn custom_trajectory_runs_its_minimum_jerk_spline_and_the_projects_cubic_to_the_end() {
    let (code, out, err) = run_example("custom_trajectory", &[]);
    assert_eq!(code, 0, "{out}\n{err}");
    // The short variant: Table 2's first three knots, 7 s.
    assert!(out.starts_with("3 knots from"), "{out}");
    // generator, duration_s, jerk_cost, max_acc_step, acc_frac, tau_frac, rms_err_mrad,
    // max_err_mrad, energy_J, end
    let cubic = row(&out, "cubic (project)");
    let quintic = row(&out, "quintic (project)");
    let minimum_jerk = row(&out, "minimum-jerk");
    for r in [&cubic, &quintic, &minimum_jerk] {
        assert_eq!(r.len(), 9, "{r:?}");
        assert_eq!(number(r[0]), 7.0);
        assert!(
            number(r[3]) < 1.0 && number(r[4]) < 1.0,
            "within the limits: {r:?}"
        );
        let rms_mrad = number(r[5]);
        assert!(rms_mrad > 0.0 && rms_mrad < 2.0, "{r:?}");
        assert!(number(r[6]) < 20.0, "{r:?}");
        assert_eq!(r[8], "holding");
    }
    // Less jerk than the project's quintic through the same knots, and a smaller step of the
    // acceleration between two ticks than the cubic (which starts from rest with a step).
    assert!(number(minimum_jerk[1]) < number(quintic[1]), "{out}");
    assert!(number(minimum_jerk[2]) < 0.1 * number(cubic[2]), "{out}");
    assert!(row(&out, "loop:").contains(&"0"), "{out}");
}

#[test]
fn custom_task_runs_its_pick_and_place_and_a_fault_ends_it_named() {
    let (code, out, err) = run_example("custom_task", &[]);
    assert_eq!(code, 0, "{out}\n{err}");
    // step, success, duration_s, rms_err_mrad, max_err_mrad, final_pos_mm, peak_tau_Nm,
    // energy_J, reason
    let labels = [
        "approach",
        "descend to pick",
        "grip",
        "lift",
        "transfer",
        "descend to place",
        "release",
        "retreat",
    ];
    let steps: Vec<Vec<&str>> = labels.iter().map(|l| row(&out, l)).collect();
    let combined = row(&out, "combined");
    assert_eq!(combined[0], "true", "{out}");
    let sum: f64 = steps.iter().map(|s| number(s[1])).sum();
    assert!((number(combined[1]) - sum).abs() < 0.005, "{out}");
    let max_error = steps.iter().map(|s| number(s[3])).fold(0.0, f64::max);
    assert_eq!(number(combined[3]), max_error, "{out}");
    for s in &steps {
        assert_eq!(s[0], "true");
        assert!(number(s[4]) < 2.0, "final position within 2 mm: {s:?}");
    }
    // The dwells of the short variant: 0.1 s each.
    assert!((number(steps[2][1]) - 0.1).abs() < 0.01, "{out}");
    assert!(
        out.contains("all 8 steps done") && out.contains("final state: holding"),
        "{out}"
    );

    // Joint 2's amplifier fails 3.5 s after power-on, during the approach (calibration ends
    // at 2.2 s, the approach takes 2.4 s). On the wall clock, so that the time between the
    // steps is the executor's, not however far a simulation running free got meanwhile.
    let (code, out, err) = run_example(
        "custom_task",
        &["--realtime", "--inject", "amp-fault:2@3.5"],
    );
    assert_eq!(code, 1, "{out}\n{err}");
    let combined = row(&out, "combined");
    assert_eq!(combined[0], "false");
    assert_eq!(combined.last(), Some(&"amplifier-fault"), "{out}");
    assert!(out.contains("ended at step \"approach\""), "{out}");
    assert!(out.contains("final state: fault"), "{out}");

    let (code, _, err) = run_example("custom_task", &["--gripper"]);
    assert_eq!(code, 2);
    assert!(err.contains("--gripper: unknown"), "{err}");
}
