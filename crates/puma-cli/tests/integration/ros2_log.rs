//! A servo log's ROS 2 topics (`/robot_description`, `/joint_states`, `/tf`) read back by
//! tools that share no code with the writer: Foxglove's `mcap` reader, rosbags' schema parser
//! and CDR, Pinocchio's kinematics of the URDF (`tests/peers/mcap_ros2_peer.py`).
//!
//! Needs Python 3 with `mcap`, `rosbags` and `pin` (`pip install -r
//! clients/python/requirements.txt`).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::export::{export, tempdir};

#[test]
fn the_logs_ros2_topics_are_read_by_rosbags_and_agree_with_the_ticks_and_pinocchio() {
    let dir = tempdir("ros2-log");
    let (urdf, _) = export("puma560", "urdf", &dir);
    let log = dir.join("log");
    let run = crate::common::run(
        Command::new(env!("CARGO_BIN_EXE_puma")).args([
            "servo-stats",
            "--seconds",
            "1",
            "--motion",
            "--log",
            log.to_str().unwrap(),
        ]),
        Duration::from_secs(120),
        "puma servo-stats --log",
    );
    assert_eq!(run.code(), 0, "{}", run.stderr);
    let mcap = log.join("run-000001.mcap");
    let peer = crate::common::run(
        Command::new("python3")
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/mcap_ros2_peer.py"))
            .args([
                "--mcap",
                mcap.to_str().unwrap(),
                "--urdf",
                urdf.to_str().unwrap(),
            ]),
        Duration::from_secs(120),
        "mcap_ros2_peer.py (pip install -r clients/python/requirements.txt)",
    );
    assert_eq!(peer.code(), 0, "{}\n{}", peer.stdout, peer.stderr);
    let figures: Value = serde_json::from_str(peer.stdout.lines().last().unwrap()).unwrap();
    println!("{figures}");
    // Calibration and the second of motion: about 3 s of log at 100 Hz.
    assert!(figures["joint_states"].as_u64().unwrap() > 200, "{figures}");
    assert!(
        figures["tf_max_error"].as_f64().unwrap() < 1e-9,
        "{figures}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
