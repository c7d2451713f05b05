//! The fault campaign through the command line, as a lab would run it:
//! `puma servo-stats --motion --seconds 6 --controller C --inject F --log DIR --json` for every
//! injectable fault with `pd`, `ct` and `ct-full`. Each run exits non-zero with the fault named
//! in the JSON (a dead index channel after calibration changes nothing and exits zero), and the
//! log's last row has the arm at rest. Every process has a time limit and is killed on expiry.
//!
//! The full campaign (every joint, seeded times) is `bench/fault_campaign.sh`, and at the
//! library level `crates/puma-experiment/tests/integration/fault_campaign.rs`.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::common;

/// Longest a single `puma servo-stats` run may take (debug build, loaded machine).
const RUN_LIMIT: Duration = Duration::from_secs(120);

/// The last row of a tick log, by column name.
fn last_row(csv: &Path) -> (Vec<String>, Vec<String>) {
    let text = std::fs::read_to_string(csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let last = lines
        .last()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    (header, last)
}

#[test]
fn every_fault_through_the_command_line_ends_named_with_the_arm_at_rest_in_the_log() {
    let base = std::env::temp_dir().join(format!("puma-campaign-cli-{}", std::process::id()));
    // Mid-motion: calibration ends at about 2.2 s; the test motion runs from then on.
    let faults = [
        // A stuck encoder shows first as torque the model cannot explain (the measured joint
        // stops while its torque says it moves) and is caught as a collision, or as itself.
        ("encoder-stuck:2@4.1", ""),
        ("encoder-jump:1@4.631", "encoder-jump"),
        ("pot-open:3@3.7", "pot-open-circuit"),
        ("amp-fault:5@4.4", "amplifier-fault"),
        ("dac-stuck:2@4.0", ""),
        ("power-loss@3.9", "arm-power-lost"),
        ("estop@4.2", "emergency-stop"),
        ("collision:2@4.5", "collision"),
        ("index-missing:4@3.5", "-"),
    ];
    for controller in ["pd", "ct", "ct-full"] {
        for (fault, expected) in faults {
            let dir = base.join(format!("{controller}-{}", fault.replace([':', '@'], "_")));
            let what = format!("servo-stats --controller {controller} --inject {fault}");
            // In its own process group, its output read as it comes, killed on expiry.
            let finished = common::run(
                Command::new(env!("CARGO_BIN_EXE_puma")).args([
                    "servo-stats",
                    "--motion",
                    "--seconds",
                    "6",
                    "--controller",
                    controller,
                    "--inject",
                    fault,
                    "--log",
                    dir.to_str().unwrap(),
                    "--json",
                ]),
                RUN_LIMIT,
                what.as_str(),
            );
            let (code, stdout) = (finished.code(), finished.stdout);
            let json: Value = serde_json::from_str(stdout.trim())
                .unwrap_or_else(|e| panic!("{what}: {e}: {stdout}"));
            if expected == "-" {
                assert_eq!(code, 0, "{what}: {json}");
                assert!(json["fault"].is_null(), "{what}: {json}");
            } else {
                assert_ne!(code, 0, "{what}: {json}");
                let state = json["state"].as_str().unwrap();
                let named = if state == "emergency-stop" {
                    "emergency-stop"
                } else {
                    json["fault"]["name"].as_str().unwrap_or("")
                };
                assert!(!named.is_empty(), "{what}: no fault named: {json}");
                let record = &json["last_fault"];
                assert_eq!(record["at_rest"], true, "{what}: {record}");
                // The injected fault shows among the violations (a stuck DAC shows as torque
                // the model cannot explain, a following error or a saturation).
                let violations: Vec<&str> = record["violations"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .filter_map(Value::as_str)
                    .collect();
                if !expected.is_empty() {
                    assert!(violations.contains(&expected), "{what}: {violations:?}");
                }
                for key in ["stopping_time_s", "stopping_distance_rad"] {
                    assert_eq!(record[key].as_array().unwrap().len(), 6, "{what}: {key}");
                }
            }
            let (header, last) = last_row(&dir.join("run.csv"));
            for j in 1..=6 {
                let col = header.iter().position(|h| *h == format!("qd{j}")).unwrap();
                let qd: f64 = last[col].parse().unwrap();
                if expected != "-" {
                    assert!(
                        qd.abs() < 0.01,
                        "{what}: joint {j} at {qd} rad/s in the last row"
                    );
                }
            }
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    let _ = std::fs::remove_dir_all(&base);
}
