//! `puma export urdf|mjcf` checked by the peers' own loaders, for both parameter sets:
//! Pinocchio loads the URDF, and its forward kinematics, flange Jacobian, RNEA and CRBA agree
//! with the model without the rotor armature (URDF has none) to 1e-9 on random states; MuJoCo
//! loads the MJCF, and its flange site, `mj_inverse` and `mj_fullM` agree with the model (the
//! armature included) to 1e-9 once the inertias are the physically consistent ones the file
//! holds, whose own effect on `M` stays within the bound the correction states. The loaders'
//! view of names, limits, damping, friction and armature is checked against the model too.
//!
//! Needs Python 3 with `pin` and `mujoco` (`pip install -r clients/python/requirements.txt`).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use nalgebra::{Matrix4, Matrix6};
use puma_model::{JointVector, Model, N_JOINTS};
use rand::{Rng, SeedableRng};
use serde_json::Value;

use crate::common::Limited;

const TOLERANCE: f64 = 1e-9;
const STATES: usize = 50;
const LIMIT: Duration = Duration::from_secs(120);

fn peers_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/model_peers.py")
}

pub(crate) fn export(params: &str, format: &str, dir: &Path) -> (PathBuf, String) {
    let out = dir.join(format!("{params}.{format}"));
    let done = crate::common::run(
        Command::new(env!("CARGO_BIN_EXE_puma")).args([
            "--params",
            params,
            "export",
            format,
            "--out",
            out.to_str().unwrap(),
        ]),
        LIMIT,
        format!("puma export {format}"),
    );
    assert_eq!(done.code(), 0, "puma export {format}: {}", done.stderr);
    (out, done.stderr)
}

/// Random states within the joint limits, speeds and accelerations of a few rad/s.
fn states(model: &Model, seed: u64) -> Vec<[JointVector; 3]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..STATES)
        .map(|_| {
            let q = JointVector::from_fn(|i, _| {
                rng.gen_range(model.lower_limits()[i]..model.upper_limits()[i])
            });
            let qd = JointVector::from_fn(|_, _| rng.gen_range(-2.0..2.0));
            let qdd = JointVector::from_fn(|_, _| rng.gen_range(-5.0..5.0));
            [q, qd, qdd]
        })
        .collect()
}

/// Runs the peer on `file` with `states`; the loaded model's description and one answer per
/// state.
fn peer(which: &str, file: &Path, states: &[[JointVector; 3]], dir: &Path) -> (Value, Vec<Value>) {
    let input = dir.join(format!("{which}-states.jsonl"));
    let lines: Vec<String> = states
        .iter()
        .map(|[q, qd, qdd]| {
            serde_json::json!({"q": q.as_slice(), "qd": qd.as_slice(), "qdd": qdd.as_slice()})
                .to_string()
        })
        .collect();
    std::fs::write(&input, lines.join("\n") + "\n").unwrap();
    let mut command = Command::new("python3");
    command
        .arg(peers_script())
        .arg(which)
        .arg(file)
        .stdin(Stdio::from(std::fs::File::open(&input).unwrap()));
    let done = Limited::spawn(&mut command, format!("the {which} check")).wait(LIMIT);
    assert_eq!(
        done.code(),
        0,
        "the {which} check failed (are `pin` and `mujoco` installed? pip install -r clients/python/requirements.txt): {}",
        done.stderr
    );
    let mut out = done
        .stdout
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap());
    let description = out.next().expect("the loaded model's description");
    let answers: Vec<Value> = out.collect();
    assert_eq!(answers.len(), states.len(), "{}", done.stderr);
    (description, answers)
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(vector).collect()
}

fn max_diff_matrix(peer: &Value, ours: &[f64], cols: usize) -> f64 {
    let rows = matrix(peer);
    let mut worst: f64 = 0.0;
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), cols);
        for (c, x) in row.iter().enumerate() {
            worst = worst.max((x - ours[r * cols + c]).abs());
        }
    }
    worst
}

/// Row-major entries of a 4x4 pose.
fn pose_rows(m: &Matrix4<f64>) -> Vec<f64> {
    (0..4)
        .flat_map(|r| (0..4).map(move |c| m[(r, c)]))
        .collect()
}

fn rows6(m: &Matrix6<f64>) -> Vec<f64> {
    (0..6)
        .flat_map(|r| (0..6).map(move |c| m[(r, c)]))
        .collect()
}

fn close_vec(peer: &Value, ours: &[f64], what: &str) {
    let peer = vector(peer);
    assert_eq!(peer.len(), ours.len(), "{what}");
    for (p, o) in peer.iter().zip(ours) {
        assert!(
            (p - o).abs() < 1e-12 * o.abs().max(1.0),
            "{what}: {peer:?} vs {ours:?}"
        );
    }
}

fn model_of(params: &str) -> Model {
    match params {
        "akb" => Model::akb(),
        _ => Model::puma560(),
    }
}

#[test]
fn pinocchio_loads_the_urdf_and_computes_what_puma_model_does_without_the_armature() {
    let dir = tempdir("urdf");
    for params in ["puma560", "akb"] {
        let (file, _) = export(params, "urdf", &dir);
        let mut model = model_of(params);
        model.set_motor_inertia(false);
        let states = states(&model, 7);
        let (described, answers) = peer("pinocchio", &file, &states, &dir);
        let names: Vec<String> = (1..=N_JOINTS).map(|i| format!("joint{i}")).collect();
        assert_eq!(described["joints"], serde_json::json!(names), "{params}");
        let limits = puma_cli_limits();
        for (key, ours, what) in [
            (
                "velocity_limit",
                limits.velocity_rad_s.as_slice(),
                "velocity limits",
            ),
            ("effort_limit", limits.effort_nm.as_slice(), "effort limits"),
            ("lower", model.lower_limits().as_slice(), "lower limits"),
            ("upper", model.upper_limits().as_slice(), "upper limits"),
            ("damping", model.viscous_friction().as_slice(), "damping"),
            (
                "gravity",
                model.gravity_acceleration().as_slice(),
                "gravity",
            ),
        ] {
            close_vec(&described[key], ours, what);
        }
        let (mut fk, mut jac, mut tau, mut mass) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for ([q, qd, qdd], a) in states.iter().zip(&answers) {
            fk = fk.max(max_diff_matrix(
                &a["T"],
                &pose_rows(&model.fk(q).to_homogeneous()),
                4,
            ));
            jac = jac.max(max_diff_matrix(&a["J"], &rows6(&model.jacobian(q)), 6));
            let ours = model.rnea(q, qd, qdd);
            let theirs = vector(&a["tau"]);
            tau = tau.max(
                (0..N_JOINTS)
                    .map(|i| (theirs[i] - ours[i]).abs())
                    .fold(0.0, f64::max),
            );
            mass = mass.max(max_diff_matrix(&a["M"], &rows6(&model.inertia(q)), 6));
        }
        eprintln!(
            "{params} URDF through {}: largest differences fk {fk:.1e}, J {jac:.1e}, rnea {tau:.1e} N m, crba {mass:.1e} kg m^2 over {STATES} states",
            described["loader"]
        );
        for (what, d) in [("fk", fk), ("jacobian", jac), ("rnea", tau), ("crba", mass)] {
            assert!(d < TOLERANCE, "{params}: {what} differs by {d:e}");
        }
    }
}

#[test]
fn mujoco_loads_the_mjcf_and_computes_what_puma_model_does_with_the_armature() {
    let dir = tempdir("mjcf");
    for params in ["puma560", "akb"] {
        let (file, stderr) = export(params, "mjcf", &dir);
        let original = model_of(params);
        let (model, changes) = puma_export::mjcf::consistent_model(&original).unwrap();
        // The changes are said on stderr and in the file.
        for c in &changes {
            assert!(
                stderr.contains(&format!("link {} inertia changed", c.link)),
                "{stderr}"
            );
        }
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(changes
            .iter()
            .all(|c| text.contains(&format!("Link {}: ", c.link))));
        let states = states(&model, 11);
        let (described, answers) = peer("mujoco", &file, &states, &dir);
        let names: Vec<String> = (1..=N_JOINTS).map(|i| format!("joint{i}")).collect();
        assert_eq!(described["joints"], serde_json::json!(names), "{params}");
        for (key, ours, what) in [
            ("armature", model.rotor_armature().as_slice(), "armature"),
            ("damping", model.viscous_friction().as_slice(), "damping"),
        ] {
            close_vec(&described[key], ours, what);
        }
        close_vec(
            &described["frictionloss"],
            puma_export::mean_coulomb_nm(&model).as_slice(),
            "friction loss",
        );
        let limits = puma_cli_limits();
        // MuJoCo's XML reader keeps about 15 digits.
        for (i, range) in described["ctrlrange"]
            .as_array()
            .unwrap()
            .iter()
            .enumerate()
        {
            close_vec(
                range,
                &[-limits.effort_nm[i], limits.effort_nm[i]],
                "torque range",
            );
        }
        for (i, range) in described["range"].as_array().unwrap().iter().enumerate() {
            close_vec(
                range,
                &[model.lower_limits()[i], model.upper_limits()[i]],
                "joint range",
            );
        }
        let (mut fk, mut tau, mut mass, mut mass_vs_original) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let mut tau_vs_original: f64 = 0.0;
        for ([q, qd, qdd], a) in states.iter().zip(&answers) {
            fk = fk.max(max_diff_matrix(
                &a["T"],
                &pose_rows(&model.fk(q).to_homogeneous()),
                4,
            ));
            let ours = model.rnea(q, qd, qdd);
            let theirs = vector(&a["tau"]);
            tau = tau.max(
                (0..N_JOINTS)
                    .map(|i| (theirs[i] - ours[i]).abs())
                    .fold(0.0, f64::max),
            );
            mass = mass.max(max_diff_matrix(&a["M"], &rows6(&model.inertia(q)), 6));
            mass_vs_original =
                mass_vs_original.max((model.inertia(q) - original.inertia(q)).amax());
            tau_vs_original =
                tau_vs_original.max((model.rnea(q, qd, qdd) - original.rnea(q, qd, qdd)).amax());
        }
        let bound: f64 = changes
            .iter()
            .filter(|c| c.enters_joint_torques)
            .map(|c| c.change_norm_kg_m2())
            .fold(0.0, |a, b| a + b);
        eprintln!(
            "{params} MJCF through {}: largest differences site {fk:.1e}, mj_inverse {tau:.1e} N m, mj_fullM {mass:.1e} kg m^2; the inertia correction moves M by {mass_vs_original:.2e} kg m^2 (bound {bound:.2e}) and rnea by {tau_vs_original:.2e} N m",
            described["loader"]
        );
        for (what, d) in [("site pose", fk), ("mj_inverse", tau), ("mj_fullM", mass)] {
            assert!(d < TOLERANCE, "{params}: {what} differs by {d:e}");
        }
        // What the correction changed against the parameter set stays within what it states;
        // the link-1 part (across a fixed axis, a mass on it) changes nothing at all.
        assert!(
            mass_vs_original <= bound + 1e-9,
            "{mass_vs_original} > {bound}"
        );
    }
}

fn puma_cli_limits() -> puma_export::ExportLimits {
    puma_export::ExportLimits::supervisor(&puma_hw::IoConfig::puma560())
}

pub(crate) fn tempdir(what: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("puma-export-{what}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
