//! Knot files: the Table 2 examples parse to the paper's knots, and every kind of bad input is
//! an error naming the knot, field, value and expectation.

use std::path::PathBuf;

use puma_traj::knots::{
    EndVelocity, FrameChoice, Interpolation, Knot, KnotError, KnotFile, UnspecifiedVelocity,
};

fn example(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
}

#[test]
fn table2_toml_and_json_are_the_papers_table() {
    let toml = KnotFile::from_path(&example("table2.toml")).unwrap();
    let json = KnotFile::from_path(&example("table2.json")).unwrap();
    assert_eq!(toml, json);
    assert_eq!(toml, KnotFile::table2());
    assert_eq!(toml.frame, FrameChoice::Table2);
    assert_eq!(toml.interpolation, Interpolation::Cubic);
    let times: Vec<f64> = toml.knots.iter().map(Knot::t_s).collect();
    assert_eq!(times, [0.0, 4.0, 7.0, 11.0]);
}

#[test]
fn defaults_apply_when_fields_are_omitted() {
    let f = KnotFile::from_toml_str(
        "[[knots]]\nt_s = 0\nq_rad = [0,1,-1,0,0,0]\n[[knots]]\nt_s = 1\nq_rad = [0,1,-1,0,0.5,0]\nqd = [0,0,0,0,0,0]\n",
    )
    .unwrap();
    assert_eq!(f.frame, FrameChoice::Table2);
    assert_eq!(f.interpolation, Interpolation::Cubic);
    assert_eq!(f.unspecified_velocity, UnspecifiedVelocity::Spline);
    assert_eq!(f.end_velocity, EndVelocity::Rest);
    assert!(matches!(f.knots[1], Knot::Joint(j) if j.qd.is_some()));
}

fn err_toml(text: &str) -> KnotError {
    KnotFile::from_toml_str(text).unwrap_err()
}

fn assert_invalid(e: &KnotError, knot: Option<usize>, field: &str, value_has: &str) {
    match e {
        KnotError::Invalid {
            knot: k,
            field: f,
            value,
            expected,
        } => {
            assert_eq!(*k, knot, "{e}");
            assert_eq!(f, field, "{e}");
            assert!(value.contains(value_has), "{e}");
            assert!(!expected.is_empty());
        }
        other => panic!("expected Invalid, got {other}"),
    }
}

const K0: &str = "[[knots]]\nt_s = 0\nposition_m = [0,0,0.878]\noat_deg = [0,90,0]\n";

#[test]
fn nan_and_infinity_are_named() {
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, nan, 0.5]\noat_deg = [0,0,0]\n"
    ));
    assert_invalid(&e, Some(1), "position_m[1]", "NaN");
    assert!(e.to_string().contains("knot 1"), "{e}");
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = inf\nposition_m = [0.1, 0, 0.5]\noat_deg = [0,0,0]\n"
    ));
    assert_invalid(&e, Some(1), "t_s", "inf");
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0, 0.5]\noat_deg = [0,0,0]\nvelocity = [0,0,0,0,-inf,0]\n"
    ));
    assert_invalid(&e, Some(1), "velocity[4]", "inf");
}

#[test]
fn times_must_start_at_zero_and_increase_strictly() {
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 0\nposition_m = [0.1, 0, 0.5]\noat_deg = [0,0,0]\n"
    ));
    assert_invalid(&e, Some(1), "t_s", "0 s");
    assert!(e.to_string().contains("strictly increasing"), "{e}");
    let e = err_toml(
        "[[knots]]\nt_s = 1\nposition_m = [0,0,0.878]\noat_deg = [0,90,0]\n[[knots]]\nt_s = 2\nposition_m = [0,0,0.8]\noat_deg = [0,0,0]\n",
    );
    assert_invalid(&e, Some(0), "t_s", "1 s");
}

#[test]
fn wrong_arity_is_named() {
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0.5]\noat_deg = [0,0,0]\n"
    ));
    assert_invalid(&e, Some(1), "position_m", "2 number");
    let e = err_toml(&format!("{K0}[[knots]]\nt_s = 1\nq_rad = [0,1,2]\n"));
    assert_invalid(&e, Some(1), "q_rad", "3 number");
    let e = KnotFile::from_json_str(
        r#"{"knots":[{"t_s":0,"position_m":[0,0,0.878],"oat_deg":[0,90,0],"velocity":[0,0,0]},{"t_s":1,"q_rad":[0,1,-1,0,0,0]}]}"#,
    )
    .unwrap_err();
    assert_invalid(&e, Some(0), "velocity", "3 number");
}

#[test]
fn angles_out_of_range_are_named() {
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0, 0.5]\noat_deg = [0,95,0]\n"
    ));
    assert_invalid(&e, Some(1), "oat_deg[1]", "95 deg");
    assert!(e.to_string().contains("[-90, 90]"), "{e}");
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0, 0.5]\noat_deg = [400,0,0]\n"
    ));
    assert_invalid(&e, Some(1), "oat_deg[0]", "400");
}

#[test]
fn structural_errors() {
    // One knot only.
    assert_invalid(&err_toml(K0), None, "knots", "1 knot");
    // Mixed kinds in one knot.
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0, 0.5]\noat_deg = [0,0,0]\nq_rad=[0,0,0,0,0,0]\n"
    ));
    assert_invalid(&e, Some(1), "q_rad", "together");
    // Missing orientation.
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0, 0.5]\n"
    ));
    assert_invalid(&e, Some(1), "oat_deg", "missing");
    // Unknown preset.
    let e = err_toml(&format!("frame = {{ preset = \"world\" }}\n{K0}{K0}"));
    assert_invalid(&e, None, "frame.preset", "world");
    // Unknown field and unknown enum value come from the parser with their names.
    let e = err_toml(&format!(
        "{K0}[[knots]]\nt_s = 1\nq_rad = [0,0,0,0,0,0]\nspeed = 3\n"
    ));
    assert!(
        matches!(e, KnotError::Parse { .. }) && e.to_string().contains("speed"),
        "{e}"
    );
    let e = err_toml(&format!("interpolation = \"linear\"\n{K0}"));
    assert!(
        e.to_string().contains("linear") && e.to_string().contains("cubic"),
        "{e}"
    );
    // Bad JSON.
    assert!(matches!(
        KnotFile::from_json_str("{"),
        Err(KnotError::Parse { format: "JSON", .. })
    ));
    // Missing file.
    assert!(matches!(
        KnotFile::from_path(&example("no-such-file.toml")),
        Err(KnotError::Io { .. })
    ));
}

#[test]
fn explicit_frame_parses() {
    let f = KnotFile::from_toml_str(&format!(
        "frame = {{ origin_m = [0.1, 0.2, 0.3], rz_deg = 45 }}\n{K0}[[knots]]\nt_s = 1\nposition_m = [0.1, 0, 0.5]\noat_deg = [0,0,0]\n"
    ))
    .unwrap();
    assert_eq!(
        f.frame,
        FrameChoice::Explicit {
            origin_m: [0.1, 0.2, 0.3],
            rz_deg: 45.0
        }
    );
}
