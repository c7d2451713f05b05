//! Every command that needs no server, run with `--params akb` and with a lab's own parameter
//! file (a copy written to a temporary folder, and a variant whose elbow counts the other way),
//! checked on the values it prints: the same physical arm whatever the set describes it.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::common;
/// Longest any one command of these tests may run (the CLI tests' limit).
const LIMIT: Duration = Duration::from_secs(300);

/// TABLE2.md's ldn plan of Table 2 in the reference convention (deg, 2 decimals).
const TABLE2_LDN_DEG: [[f64; 6]; 4] = [
    [0.00, 90.00, -90.00, 0.00, 0.00, -0.00],
    [-51.56, 198.45, -183.41, 81.45, -45.27, 66.29],
    [59.47, 167.16, -138.82, -74.24, -64.14, -1.84],
    [15.41, 116.06, -136.44, -16.38, -70.38, 5.64],
];

/// The AKB set's offsets to the reference convention (deg): `q_ref = q_akb + offset`.
const AKB_OFFSET_DEG: [f64; 6] = [0.0, 180.0, -180.0, 0.0, 0.0, 0.0];

fn akb_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../puma-model/params/akb.toml")
}

fn example(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
        .display()
        .to_string()
}

/// A fresh temporary folder for one test.
fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("puma-params-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The AKB file with joint 3 counting the other way, as a lab's arm wired so might be
/// described (derivation in puma-model's tests/integration/akb_vs_standard.rs): `alpha_2` and `alpha_3`
/// turned half a turn, `d_3` negated, link 3's centre of mass `(x, -y, -z)`, limits mirrored,
/// `to_reference` sign -1.
fn elbow_reversed(text: &str) -> String {
    let mut blocks: Vec<String> = text.split("[[joint]]").map(str::to_string).collect();
    let swap = |block: &mut String, from: &str, to: &str| {
        assert!(block.contains(from), "{from}");
        *block = block.replacen(from, to, 1);
    };
    let elbow = &mut blocks[3];
    swap(elbow, "d_m = -0.0934", "d_m = 0.0934");
    swap(elbow, "alpha_deg = 0.0", "alpha_deg = 180.0");
    swap(
        elbow,
        "limits_deg = [-45.0, 225.0]",
        "limits_deg = [-225.0, 45.0]",
    );
    swap(
        elbow,
        "com_m = [0.0, -0.070, 0.014]",
        "com_m = [0.0, 0.070, -0.014]",
    );
    swap(
        elbow,
        "to_reference = { sign = 1, offset_deg = -180.0 }",
        "to_reference = { sign = -1, offset_deg = -180.0 }",
    );
    swap(&mut blocks[4], "alpha_deg = 90.0", "alpha_deg = 270.0");
    blocks.join("[[joint]]")
}

/// Writes the two lab files into `dir`: (a copy of akb.toml, the elbow-reversed variant).
fn lab_files(dir: &Path) -> (String, String) {
    let text = std::fs::read_to_string(akb_file()).unwrap();
    let copy = dir.join("our_arm.toml");
    std::fs::write(&copy, &text).unwrap();
    let reversed = dir.join("our_arm_elbow_reversed.toml");
    std::fs::write(&reversed, elbow_reversed(&text)).unwrap();
    (copy.display().to_string(), reversed.display().to_string())
}

/// Runs `puma args`, expects success and one JSON object on stdout.
fn puma_json(args: &[&str], stdin: Option<&str>) -> Value {
    let what = format!("puma {}", args.join(" "));
    let out = match stdin {
        None => common::run(
            Command::new(env!("CARGO_BIN_EXE_puma")).args(args),
            LIMIT,
            what.clone(),
        ),
        Some(input) => {
            use std::io::Write;
            let mut p = common::Limited::spawn(
                Command::new(env!("CARGO_BIN_EXE_puma"))
                    .args(args)
                    .stdin(std::process::Stdio::piped()),
                what.clone(),
            );
            let mut pipe = p.child().stdin.take().unwrap();
            pipe.write_all(input.as_bytes()).unwrap();
            drop(pipe);
            p.wait(LIMIT)
        }
    };
    assert_eq!(out.code(), 0, "{what}: {}", out.stderr);
    serde_json::from_str(out.stdout.trim())
        .unwrap_or_else(|e| panic!("{what}: {e}: {}", out.stdout))
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn poses_are_one_posture_in_every_set_and_solved_by_ik() {
    let dir = temp_dir("poses");
    let (copy, reversed) = lab_files(&dir);
    let reference = puma_json(&["poses", "--json"], None);
    let akb = puma_json(&["--params", "akb", "poses", "--json"], None);
    assert_eq!(akb["params"], "akb");
    for (k, pose) in akb["poses"].as_array().unwrap().iter().enumerate() {
        let name = pose["name"].as_str().unwrap();
        let ref_pose = &reference["poses"][k];
        assert_eq!(ref_pose["name"], name);
        // The AKB angles are the reference ones moved by the file's half turns.
        let q = f64s(&pose["q_deg"]);
        let want: Vec<f64> = f64s(&ref_pose["q_deg"])
            .iter()
            .zip(AKB_OFFSET_DEG)
            .map(|(q_ref, o)| q_ref - o)
            .collect();
        assert!(max_diff(&q, &want) < 1e-9, "{name}: {q:?} vs {want:?}");
        // The same place of the flange in the reference base, to the 1.3 mm longer AKB forearm.
        let here = f64s(&pose["flange_position_in_reference_m"]);
        let there = f64s(&ref_pose["flange_position_m"]);
        assert!(
            max_diff(&here, &there) < 1.31e-3,
            "{name}: {here:?} vs {there:?}"
        );
        // Solved by the inverse kinematics, exactly.
        assert!(
            pose["ik_solutions_within_limits"].as_u64().unwrap() >= 3,
            "{name}"
        );
        assert!(
            pose["ik_worst_pose_error"].as_f64().unwrap() < 1e-9,
            "{name}"
        );
    }
    // READY is the arm straight up: the AKB flange above the reference READY flange.
    let ready = f64s(&akb["poses"][0]["flange_position_in_reference_m"]);
    assert!(
        max_diff(&ready, &[0.0203, -0.15010, 1.53673]) < 1e-9,
        "{ready:?}"
    );
    assert_eq!(akb["poses"][0]["config"], "ruf");
    // A copy of the file in a folder of the lab's: the same numbers.
    let lab = puma_json(&["--params", &copy, "poses", "--json"], None);
    assert_eq!(lab, akb);
    // The lab's elbow counting the other way: joint 3 negated, the arm where it was.
    let rev = puma_json(&["--params", &reversed, "poses", "--json"], None);
    for (k, pose) in rev["poses"].as_array().unwrap().iter().enumerate() {
        let (q, q_akb) = (f64s(&pose["q_deg"]), f64s(&akb["poses"][k]["q_deg"]));
        assert!((q[2] + q_akb[2]).abs() < 1e-9, "{q:?} vs {q_akb:?}");
        let (p, p_akb) = (
            f64s(&pose["flange_position_m"]),
            f64s(&akb["poses"][k]["flange_position_m"]),
        );
        assert!(max_diff(&p, &p_akb) < 1e-12, "{p:?} vs {p_akb:?}");
        let g = f64s(&pose["gravity_torque_nm"]);
        let g_akb = f64s(&akb["poses"][k]["gravity_torque_nm"]);
        assert!((g[2] + g_akb[2]).abs() < 1e-9 && (g[1] - g_akb[1]).abs() < 1e-9);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn model_queries_answer_in_the_sets_own_angles_and_frames() {
    // READY in the AKB convention: the MATLAB toolbox's mdl_puma560akb qr and its flange
    // (a2 + d4 = 0.4318 + 0.4331 m above the shoulder, d2 + d3 = 0.1501 m aside, x = -a3).
    let line = "{\"q\":[0,-1.5707963267948966,1.5707963267948966,0,0,0]}\n";
    let fk = puma_json(&["--params", "akb", "model", "fk"], Some(line));
    let t = &fk["T"];
    let xyz = [
        t[0][3].as_f64().unwrap(),
        t[1][3].as_f64().unwrap(),
        t[2][3].as_f64().unwrap(),
    ];
    assert!(
        max_diff(&xyz, &[-0.0203, 0.1501, 0.8649]) < 1e-12,
        "{xyz:?}"
    );
    let g = puma_json(&["--params", "akb", "model", "gravity"], Some(line));
    // The vertical arm's gravity torques equal the reference set's at its READY (poses test).
    let g_ref = puma_json(
        &["model", "gravity"],
        Some("{\"q\":[0,1.5707963267948966,-1.5707963267948966,0,0,0]}\n"),
    );
    assert!(max_diff(&f64s(&g["g"]), &f64s(&g_ref["g"])) < 1e-12);
    let params = puma_json(&["--params", "akb", "model", "params"], Some(""));
    let joints = params["params"]["joint"].as_array().unwrap();
    assert_eq!(joints[1]["to_reference"]["offset_deg"], 180.0);
    assert_eq!(joints[2]["to_reference"]["offset_deg"], -180.0);
    assert_eq!(
        params["params"]["reference_frames"]["base"]["xyz_m"][2],
        0.67183
    );
}

#[test]
fn table2_plans_to_the_same_motion_with_every_set() {
    let dir = temp_dir("plan");
    let (_, reversed) = lab_files(&dir);
    let out = dir.display().to_string();
    let table2 = example("table2.toml");
    let akb = puma_json(
        &["--params", "akb", "plan", &table2, "--out", &out, "--json"],
        None,
    );
    assert_eq!(akb["ok"], true, "{akb}");
    let knots = akb["knots"].as_array().unwrap();
    assert_eq!(knots.len(), 4);
    for (k, knot) in knots.iter().enumerate() {
        let q_ref: Vec<f64> = f64s(&knot["q"])
            .iter()
            .zip(AKB_OFFSET_DEG)
            .map(|(q, o)| q.to_degrees() + o)
            .collect();
        // The AKB geometry moves the knots by 0.11 deg at most (puma-traj's table2 test).
        assert!(
            max_diff(&q_ref, &TABLE2_LDN_DEG[k]) < 0.25,
            "knot {k}: {q_ref:?}"
        );
    }
    let rev = puma_json(
        &[
            "--params", &reversed, "plan", &table2, "--out", &out, "--json",
        ],
        None,
    );
    for (k, knot) in rev["knots"].as_array().unwrap().iter().enumerate() {
        let (q, q_akb) = (f64s(&knot["q"]), f64s(&knots[k]["q"]));
        assert!((q[2] + q_akb[2]).abs() < 1e-9, "knot {k}");
        assert!(max_diff(&q[..2], &q_akb[..2]) < 1e-9 && max_diff(&q[3..], &q_akb[3..]) < 1e-9);
    }
    // Straight lines in the Table 2 frame plan too.
    let line = puma_json(
        &[
            "--params",
            "akb",
            "plan",
            &example("table2_line.toml"),
            "--out",
            &out,
            "--json",
        ],
        None,
    );
    assert_eq!(line["ok"], true, "{line}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_loop_measures_the_plant_in_the_models_angles() {
    let dir = temp_dir("loop");
    let (copy, reversed) = lab_files(&dir);
    // Calibration of the AKB loop on the reference plant, and of the lab's loops: every joint
    // within a count of the truth at the loop's own zeros.
    for params in ["akb", copy.as_str(), reversed.as_str()] {
        let c = puma_json(&["--params", params, "calibrate", "--json"], None);
        assert_eq!(c["ok"], true, "{params}: {c}");
        for j in c["joints"].as_array().unwrap() {
            let e = j["error_counts"].as_i64().unwrap();
            assert!(e.abs() <= 1, "{params}: {j}");
        }
    }
    // Holding after calibration from the same power-on state (seed 1): the AKB loop reads the
    // same physical posture as the reference loop, in its own angles.
    let reference = puma_json(&["hold", "--seconds", "0.5", "--json"], None);
    let akb = puma_json(
        &["--params", "akb", "hold", "--seconds", "0.5", "--json"],
        None,
    );
    let rev = puma_json(
        &["--params", &reversed, "hold", "--seconds", "0.5", "--json"],
        None,
    );
    assert_eq!(akb["state"], "holding", "{akb}");
    let q_ref = f64s(&reference["q"]);
    let q_akb: Vec<f64> = f64s(&akb["q"])
        .iter()
        .zip(AKB_OFFSET_DEG)
        .map(|(q, o)| q + o.to_radians())
        .collect();
    // The same arm held by two loops: the calibration pose to a few encoder counts.
    assert!(max_diff(&q_ref, &q_akb) < 2e-3, "{q_ref:?} vs {q_akb:?}");
    let q_rev = f64s(&rev["q"]);
    assert!((q_rev[2] + f64s(&akb["q"])[2]).abs() < 2e-3, "{q_rev:?}");
    // The plant described by the AKB set, the loop by the reference one: the same again.
    let plant_akb = puma_json(
        &[
            "--plant-params",
            "akb",
            "hold",
            "--seconds",
            "0.5",
            "--json",
        ],
        None,
    );
    assert!(max_diff(&q_ref, &f64s(&plant_akb["q"])) < 2e-3);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn jogs_and_test_motions_run_with_the_akb_model() {
    // A 20 mm step up along the reference base z: the AKB goal is the reference goal in AKB
    // angles, to what the 1.3 mm longer forearm changes (1e-3 rad).
    let reference = puma_json(&["jog", "--axis", "z", "--step", "20", "--json"], None);
    let akb = puma_json(
        &[
            "--params", "akb", "jog", "--axis", "z", "--step", "20", "--json",
        ],
        None,
    );
    assert_eq!(akb["state"], "holding", "{akb}");
    let goal: Vec<f64> = f64s(&akb["goal"])
        .iter()
        .zip(AKB_OFFSET_DEG)
        .map(|(q, o)| q + o.to_radians())
        .collect();
    assert!(
        max_diff(&goal, &f64s(&reference["goal"])) < 1e-3,
        "{goal:?}"
    );
    // A joint step is in the model's angles.
    let joint = puma_json(
        &[
            "--params", "akb", "jog", "--joint", "2", "--step", "10", "--json",
        ],
        None,
    );
    let (g, q) = (f64s(&joint["goal"]), f64s(&joint["q"]));
    assert!((g[1] - q[1]).abs() < 5e-3, "{g:?} {q:?}");
    let stats = puma_json(
        &[
            "--params",
            "akb",
            "servo-stats",
            "--seconds",
            "2",
            "--motion",
            "--controller",
            "ct",
            "--json",
        ],
        None,
    );
    assert_eq!(stats["state"], "holding", "{stats}");
    assert!(stats["fault"].is_null(), "{stats}");
    assert_eq!(stats["ticks"], 2000);
    let bench = puma_json(&["--params", "akb", "bench", "--quick", "--json"], None);
    for key in ["fk_ns", "ik_ns", "ct_tick_ns", "sim_step_ns"] {
        assert!(bench[key].as_f64().unwrap() > 0.0, "{key}");
    }
}

#[test]
fn a_wrong_lab_file_is_refused_with_the_joint_and_field() {
    let dir = temp_dir("wrong");
    let text = std::fs::read_to_string(akb_file()).unwrap();
    // Joint 2's offset a whole turn off: READY would read 270 deg, outside the limits.
    let wrong = dir.join("wrong_offset.toml");
    std::fs::write(
        &wrong,
        text.replacen("offset_deg = 180.0 }", "offset_deg = -180.0 }", 1),
    )
    .unwrap();
    for flag in ["--params", "--plant-params"] {
        let out = common::run(
            Command::new(env!("CARGO_BIN_EXE_puma")).args([flag, wrong.to_str().unwrap(), "poses"]),
            LIMIT,
            format!("puma {flag} wrong_offset.toml poses"),
        );
        assert_eq!(out.code(), 2, "{}", out.stderr);
        for part in [flag, "joint 2", "ready", "to_reference.offset_deg"] {
            assert!(out.stderr.contains(part), "{part}: {}", out.stderr);
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
