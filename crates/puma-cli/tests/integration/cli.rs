//! The `puma` binary's contract, exercised as a user's script would.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;

use crate::common;
use crate::contract::HISTORY_LINE_KEYS;
/// Longest any one command of these tests may run (the longest runs a few seconds).
const LIMIT: Duration = Duration::from_secs(300);

fn puma_raw(args: &[&str], stdin: &str) -> common::Finished {
    let mut p = common::Limited::spawn(
        Command::new(env!("CARGO_BIN_EXE_puma"))
            .args(args)
            .stdin(Stdio::piped()),
        format!("puma {}", args.join(" ")),
    );
    let mut input = p.child().stdin.take().unwrap();
    input.write_all(stdin.as_bytes()).unwrap();
    drop(input);
    p.wait(LIMIT)
}

fn puma(args: &[&str], stdin: &str) -> (i32, Vec<Value>, String) {
    let out = puma_raw(args, stdin);
    let lines = out
        .stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect();
    (out.code(), lines, out.stderr)
}

#[test]
fn fk_of_ready_pose_matches_reference_sheet() {
    let (code, lines, _) = puma(
        &["model", "fk"],
        "{\"q\":[0,1.5707963267948966,-1.5707963267948966,0,0,0]}\n",
    );
    assert_eq!(code, 0);
    let t = &lines[0]["T"];
    assert!((t[0][3].as_f64().unwrap() - 0.0203).abs() < 1e-12);
    assert!((t[1][3].as_f64().unwrap() + 0.15005).abs() < 1e-12);
    assert!((t[2][3].as_f64().unwrap() - 1.53543).abs() < 1e-12);
}

#[test]
fn bad_lines_get_numbered_errors_and_nonzero_exit() {
    let (code, lines, stderr) = puma(
        &["model", "gravity"],
        "{\"q\":[0,0,0,0,0,0]}\n{\"q\":[0,0,0,0,0]}\n{\"q\":[0,0,0,0,0,1e999]}\n",
    );
    assert_eq!(code, 1);
    assert_eq!(lines.len(), 3);
    assert!(lines[0]["g"].is_array());
    assert!(lines[1]["error"].as_str().unwrap().starts_with("line 2:"));
    assert!(lines[2]["error"].as_str().unwrap().starts_with("line 3:"));
    assert!(stderr.contains("2 line(s) failed"));
}

#[test]
fn unreachable_pose_is_not_a_failure() {
    let (code, lines, _) = puma(
        &["model", "ik"],
        "{\"T\":[[1,0,0,5],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}\n",
    );
    assert_eq!(code, 0);
    assert_eq!(lines[0]["solutions"].as_array().unwrap().len(), 0);
    assert!(lines[0]["reason"].is_string());
}

#[test]
fn motor_inertia_flag_and_akb_set() {
    let q = "{\"q\":[0,0,0,0,0,0]}\n";
    let (_, with, _) = puma(&["model", "inertia"], q);
    let (_, without, _) = puma(&["model", "inertia", "--no-motor-inertia"], q);
    let diff = with[0]["M"][1][1].as_f64().unwrap() - without[0]["M"][1][1].as_f64().unwrap();
    assert!((diff - 2.324814845).abs() < 1e-9, "{diff}");
    let (code, akb, _) = puma(&["--params", "akb", "model", "gravity"], q);
    assert_eq!(code, 0);
    assert!((akb[0]["g"][1].as_f64().unwrap() + 36.98580915).abs() < 1e-6);
}

#[test]
fn missing_params_file_is_a_clear_error() {
    let (code, _, stderr) = puma(&["--params", "/no/such/file.toml", "model", "fk"], "");
    assert_eq!(code, 2);
    assert!(stderr.contains("/no/such/file.toml"), "{stderr}");
}

#[test]
fn bench_json_has_every_key() {
    let (code, lines, _) = puma(&["bench", "--json", "--quick"], "");
    assert_eq!(code, 0);
    for key in [
        "fk_ns",
        "jacobian_ns",
        "ik_ns",
        "rnea_ns",
        "inertia_ns",
        "gravity_ns",
        "coriolis_ns",
        "fdyn_ns",
        "fdyn_aba_ns",
        "pd_tick_ns",
        "ct_tick_ns",
        "ct_full_tick_ns",
        "sim_step_ns",
    ] {
        assert!(lines[0][key].as_f64().unwrap() > 0.0, "{key}");
    }
}

#[test]
fn poses_json_lists_the_four_named_poses() {
    let (code, lines, _) = puma(&["poses", "--json"], "");
    assert_eq!(code, 0);
    let names: Vec<&str> = lines[0]["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["qr", "qz", "qn", "qs"]);
}

#[test]
fn calibrate_json_reports_every_joint_within_one_count() {
    let (code, lines, _) = puma(&["calibrate", "--seed", "42", "--json"], "");
    assert_eq!(code, 0);
    let r = &lines[0];
    assert_eq!(r["ok"], true);
    let joints = r["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 6);
    for (i, j) in joints.iter().enumerate() {
        assert_eq!(j["joint"], i + 1);
        assert!(j["error"].is_null());
        assert!(j["error_counts"].as_i64().unwrap().abs() <= 1);
        for key in ["pot_estimate_rad", "index", "offset_counts", "time_s"] {
            assert!(j[key].is_number(), "{key}");
        }
    }
}

#[test]
fn calibrate_reports_refusals_and_fails() {
    let (code, lines, _) = puma(&["calibrate", "--json", "--inject", "pot-open:3"], "");
    assert_eq!(code, 1);
    assert_eq!(lines[0]["ok"], false);
    let j3 = &lines[0]["joints"][2];
    assert!(j3["error"].as_str().unwrap().contains("open circuit"));
    let (code, _, stderr) = puma(&["calibrate", "--inject", "pot-open:9"], "");
    assert_eq!(code, 2);
    assert!(stderr.contains("not in 1..6"), "{stderr}");
}

#[test]
fn hold_jog_and_servo_stats_run_on_the_simulated_arm() {
    let (code, lines, _) = puma(&["hold", "--seconds", "0.5", "--json"], "");
    assert_eq!(code, 0);
    assert_eq!(lines[0]["state"], "holding");
    let (code, lines, _) = puma(&["jog", "--joint", "2", "--step", "-5", "--json"], "");
    assert_eq!(code, 0);
    let goal = lines[0]["goal"][1].as_f64().unwrap();
    let q = lines[0]["q"][1].as_f64().unwrap();
    assert!((goal - q).abs() < 0.02, "{goal} vs {q}");
    let (code, lines, _) = puma(
        &[
            "servo-stats",
            "--seconds",
            "1",
            "--motion",
            "--controller",
            "ct",
            "--json",
        ],
        "",
    );
    assert_eq!(code, 0);
    let s = &lines[0];
    for key in [
        "rate_hz",
        "ticks",
        "deadline_misses",
        "lateness_p50_us",
        "lateness_p99_us",
        "lateness_max_us",
        "compute_p99_us",
    ] {
        assert!(s[key].is_number(), "{key}");
    }
    assert_eq!(s["ticks"], 1000);
}

#[test]
fn a_fault_during_motion_names_its_reason_and_fails() {
    let (code, lines, _) = puma(
        &[
            "jog",
            "--joint",
            "1",
            "--step",
            "40",
            "--inject",
            "amp-fault:1@2.6",
            "--json",
        ],
        "",
    );
    assert_eq!(code, 1);
    assert_eq!(lines[0]["fault"]["name"], "amplifier-fault");
    assert!(lines[0]["fault"]["message"]
        .as_str()
        .unwrap()
        .contains("joint 1"));
    let (code, _, stderr) = puma(&["jog", "--joint", "2", "--step", "400"], "");
    assert_eq!(code, 2);
    assert!(stderr.contains("outside its limits"), "{stderr}");
    let (code, _, stderr) = puma(&["hold", "--controller", "magic"], "");
    assert_eq!(code, 2);
    assert!(stderr.contains("ct-full"), "{stderr}");
}

#[test]
fn help_gives_every_command_its_own_sentence() {
    let out = puma_raw(&["--help"], "");
    assert_eq!(out.code(), 0, "{}", out.stderr);
    // The "Commands:" block: "  name  sentence" per line.
    let commands: Vec<(String, String)> = out
        .stdout
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .map(|l| {
            let l = l.trim();
            let (name, rest) = l.split_once(' ').unwrap_or((l, ""));
            (name.to_string(), rest.trim().to_string())
        })
        .collect();
    let sentence = |name: &str| {
        commands
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, s)| s.clone())
            .unwrap_or_else(|| panic!("{name} missing from:\n{}", out.stdout))
    };
    assert!(
        sentence("serve").starts_with("Serve the arm on the network"),
        "{}",
        out.stdout
    );
    assert!(
        sentence("bench").starts_with("Time the model routines"),
        "{}",
        out.stdout
    );
    for (name, s) in &commands {
        assert!(!s.is_empty(), "{name} has no sentence:\n{}", out.stdout);
        let same: Vec<&String> = commands
            .iter()
            .filter(|(_, t)| t == s)
            .map(|(n, _)| n)
            .collect();
        assert_eq!(same.len(), 1, "{same:?} share a sentence");
    }
    assert!(commands.len() >= 11, "{commands:?}");
}

#[test]
fn plan_prints_its_peaks_as_a_table_with_the_json_values() {
    let dir = std::env::temp_dir().join(format!("puma-plan-table-{}", std::process::id()));
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/table2.toml");
    let out_dir = dir.to_str().unwrap();
    let human = puma_raw(&["plan", file, "--out", out_dir], "");
    assert_eq!(human.code(), 0, "{}", human.stderr);
    assert!(
        !human.stdout.contains('{'),
        "a JSON blob in the human output:\n{}",
        human.stdout
    );
    let (code, json, _) = puma(&["plan", file, "--out", out_dir, "--json"], "");
    assert_eq!(code, 0);
    let v = &json[0]["validation"];
    let header = human
        .stdout
        .lines()
        .find(|l| l.starts_with("joint "))
        .unwrap_or_else(|| panic!("no table header in:\n{}", human.stdout));
    let columns: Vec<&str> = header.split_whitespace().skip(1).collect();
    assert_eq!(columns, ["j1", "j2", "j3", "j4", "j5", "j6"]);
    for (row, key) in [
        ("peak velocity (rad/s)", "velocity_rad_s"),
        ("peak acceleration (rad/s^2)", "acceleration_rad_s2"),
        ("peak torque (N m)", "torque_nm"),
    ] {
        let line = human
            .stdout
            .lines()
            .find(|l| l.starts_with(row))
            .unwrap_or_else(|| panic!("no row {row:?} in:\n{}", human.stdout));
        let values: Vec<f64> = line[row.len()..]
            .split_whitespace()
            .map(|x| x.parse().unwrap_or_else(|e| panic!("{row}: {x}: {e}")))
            .collect();
        assert_eq!(values.len(), 6, "{line}");
        for j in 0..6 {
            let expected = v[key][j].as_f64().unwrap();
            assert!(
                (values[j] - expected).abs() <= 0.0005 + 1e-12,
                "{row} joint {}: table {} vs json {expected}",
                j + 1,
                values[j]
            );
        }
    }
    // Joint 2's torque peak is the largest of Table 2 (it holds the arm against gravity).
    let torque: Vec<f64> = (0..6)
        .map(|j| v["torque_nm"][j].as_f64().unwrap())
        .collect();
    assert!(torque.iter().all(|t| *t <= torque[1]), "{torque:?}");
    assert!(human.stdout.contains("  % of limit") && human.stdout.contains("  at t (s)"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_command_that_moves_the_arm_takes_inject() {
    for command in [
        &["calibrate"][..],
        &["hold"],
        &["jog"],
        &["servo-stats"],
        &["experiment"],
        &["serve"],
        &["node", "control"],
    ] {
        let mut args = command.to_vec();
        args.push("--help");
        let out = puma_raw(&args, "");
        assert_eq!(out.code(), 0, "{}", out.stderr);
        assert!(
            out.stdout.contains("--inject <FAULT>"),
            "puma {} has no --inject:\n{}",
            command.join(" "),
            out.stdout
        );
    }
}

#[test]
fn vision_faults_are_refused_where_no_camera_runs_and_bad_ones_are_named() {
    // The paper's scenario has no camera.
    let out = puma_raw(
        &["experiment", "--inject", "camera-drop@1", "--no-figures"],
        "",
    );
    assert_eq!(out.code(), 2, "{}", out.stderr);
    assert!(
        out.stderr
            .contains("only --scenario visual-servo has cameras"),
        "{}",
        out.stderr
    );
    // A vision fault with a bad time, named with the flag's text.
    let out = puma_raw(&["serve", "--inject", "target-occluded@1:-2"], "");
    assert_eq!(out.code(), 2, "{}", out.stderr);
    assert!(
        out.stderr.contains("target-occluded@1:-2") && out.stderr.contains("duration"),
        "{}",
        out.stderr
    );
    // An arm fault belongs to the control node, not to a camera node.
    let out = puma_raw(&["node", "camera", "--inject", "estop@1"], "");
    assert_eq!(out.code(), 2, "{}", out.stderr);
    assert!(out.stderr.contains("an arm fault"), "{}", out.stderr);
    // A camera node's intrinsics must be four finite numbers.
    let out = puma_raw(
        &["node", "camera", "--images", ".", "--intrinsics", "1,2,3"],
        "",
    );
    assert_eq!(out.code(), 2, "{}", out.stderr);
    assert!(
        out.stderr.contains("expected four numbers"),
        "{}",
        out.stderr
    );
}

/// The web page is never a way around the network's access control: a web server with
/// credentials must know the network's users, before anything starts.
#[test]
fn the_web_server_refuses_to_lend_its_credentials_to_every_visitor() {
    let config = |name: &str| format!("{}/../../config/{name}", env!("CARGO_MANIFEST_DIR"));
    // `puma serve` with a user dictionary but no credentials of the web server's own.
    let acl = config("zenoh-acl.json5");
    let out = puma_raw(&["serve", "--zenoh-config", &acl], "");
    assert_ne!(out.code(), 0, "{}", out.stderr);
    assert!(
        out.stderr.contains("--web-zenoh-config") && out.stderr.contains("--no-http"),
        "{}",
        out.stderr
    );
    // `puma node web` with the web server's credentials but no --web-access.
    let out = puma_raw(
        &[
            "node",
            "web",
            "--zenoh-config",
            &config("zenoh-web.json5"),
            "--connect",
            "tcp/127.0.0.1:9",
        ],
        "",
    );
    assert_ne!(out.code(), 0, "{}", out.stderr);
    assert!(
        out.stderr.contains("no --web-access") && out.stderr.contains("every visitor"),
        "{}",
        out.stderr
    );
}

/// `puma history` reads the task node's database: filtered, as JSON lines, CSV or a table;
/// a missing file and a bad time refused saying why.
#[test]
fn puma_history_lists_filters_and_refuses_saying_why() {
    let dir = std::env::temp_dir().join(format!("puma-history-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("history.sqlite");
    {
        let mut h = puma_history::History::open(&db).unwrap();
        for (task_id, task, controller, error_m) in [
            (1, "calibrate", "pd", None),
            (2, "move", "ct", Some(0.000_25)),
        ] {
            h.record(&puma_history::TaskRecord {
                id: 0,
                task_id,
                task: task.into(),
                started_unix_s: 1.8e9 + task_id as f64,
                finished_unix_s: 1.8e9 + task_id as f64 + 3.0,
                ok: true,
                controller: Some(controller.into()),
                gains: None,
                request: serde_json::json!({"version": 1}),
                outcome: serde_json::json!({"version": 1, "task_id": task_id, "ok": true}),
                evaluation: error_m.map(|e| {
                    serde_json::json!({"final_position_error_m": e, "duration_s": 3.0, "energy_j": 41.5})
                }),
                plan: None,
                params: "puma560".into(),
                plant: serde_json::json!({"seed": 1}),
                choice: None,
            })
            .unwrap();
        }
    }
    let db_arg = db.to_str().unwrap();
    let (code, lines, err) = puma(&["history", "--db", db_arg, "--task", "move", "--json"], "");
    assert_eq!(code, 0, "{err}");
    assert_eq!(lines.len(), 1);
    for key in HISTORY_LINE_KEYS {
        assert!(lines[0].get(key).is_some(), "{key} in {}", lines[0]);
    }
    assert_eq!(lines[0]["evaluation"]["final_position_error_m"], 0.000_25);
    let out = puma_raw(&["history", "--db", db_arg, "--csv"], "");
    assert_eq!(out.code(), 0, "{}", out.stderr);
    let csv: Vec<&str> = out.stdout.lines().collect();
    assert_eq!(
        csv[0],
        "task_id,task,started_unix_s,ok,controller,duration_s,final_position_error_m,energy_j"
    );
    assert_eq!(csv[1], "1,calibrate,1800000001.000,true,pd,,,");
    assert_eq!(csv[2], "2,move,1800000002.000,true,ct,3,0.00025,41.5");
    let stem = dir.join("figures").join("performance");
    let plotted = puma_raw(
        &["history", "--db", db_arg, "--plot", stem.to_str().unwrap()],
        "",
    );
    assert_eq!(plotted.code(), 0, "{}", plotted.stderr);
    let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
    // The one motion with an evaluation, under its controller.
    assert!(svg.contains("ct (1)"), "the move's group is labelled");
    assert!(stem.with_extension("png").exists());
    let table = puma_raw(&["history", "--db", db_arg, "--controller", "pd"], "");
    assert_eq!(table.code(), 0);
    assert_eq!(table.stdout.lines().count(), 2, "{}", table.stdout);
    assert!(table.stderr.contains("1 tasks in"), "{}", table.stderr);

    let missing = dir.join("absent.sqlite");
    let out = puma_raw(&["history", "--db", missing.to_str().unwrap()], "");
    assert_ne!(out.code(), 0);
    assert!(
        out.stderr.contains("absent.sqlite: no such file"),
        "{}",
        out.stderr
    );
    assert!(!missing.exists(), "a query creates no database");
    let out = puma_raw(&["history", "--db", db_arg, "--since", "NaN"], "");
    assert_ne!(out.code(), 0);
    assert!(out.stderr.contains("--since"), "{}", out.stderr);
    let _ = std::fs::remove_dir_all(&dir);
}
