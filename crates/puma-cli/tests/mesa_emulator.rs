//! The whole stack through the real Mesa 7I97T driver over UDP, against the emulated card with
//! the simulated arm behind it (`--io mesa-emulator`): the paper's experiment gives the
//! `metrics.json` of the simulated arm's run, within what the card's resolution and the wall
//! clock make; injected faults come through the card named as on the simulated arm. Every
//! process has a time limit and is killed on expiry.
//!
//! A test binary of its own, its runs one at a time: the loop runs on the wall clock here, and
//! a machine shared with other tests' processes stalls it (the collision observer reads a
//! stalled tick's timing as torque the model cannot explain). Behaviour is tested here, timing
//! in `puma servo-stats` and the benchmarks.

mod common;

use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

/// One wall-clock run at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

use serde_json::Value;

/// Longest one run may take (debug build, loaded machine, wall-clock time).
const RUN_LIMIT: Duration = Duration::from_secs(180);

fn run(args: &[&str], what: &str) -> (i32, Value, String) {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let done = common::run(
        Command::new(env!("CARGO_BIN_EXE_puma")).args(args),
        RUN_LIMIT,
        what,
    );
    let json = serde_json::from_str(done.stdout.trim())
        .unwrap_or_else(|e| panic!("{what}: {e}: {} {}", done.stdout, done.stderr));
    (done.code(), json, done.stderr)
}

fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    k
}

#[test]
fn the_papers_experiment_through_the_emulated_card_gives_the_simulated_arms_metrics() {
    let base = std::env::temp_dir().join(format!("puma-mesa-experiment-{}", std::process::id()));
    let args = |io: &'static str, out: &str| {
        vec![
            "experiment",
            "--io",
            io,
            "--controllers",
            "ct",
            "--no-figures",
            "--json",
            "--out",
            out,
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>()
    };
    let sim_out = base.join("sim").display().to_string();
    let card_out = base.join("card").display().to_string();
    let (code_sim, sim, _) = run(
        &args("sim", &sim_out)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
        "experiment --io sim",
    );
    let (code_card, card, stderr) = run(
        &args("mesa-emulator", &card_out)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
        "experiment --io mesa-emulator",
    );
    assert_eq!((code_sim, code_card), (0, 0), "{card} {stderr}");
    // The same object, key for key.
    assert_eq!(keys(&sim), keys(&card));
    let (s, c) = (&sim["controllers"]["ct"], &card["controllers"]["ct"]);
    assert_eq!(keys(s), keys(c));
    assert!(c["fault"].is_null(), "{c}");
    // The tracking errors: the card's 12-bit PWM is the DAC's step and the pots are read at
    // start only, so what differs is the wall clock's jitter: within 0.5 mrad RMS and 1 mrad
    // peak per joint (the errors themselves are 7 to 34 mrad).
    for j in 0..6 {
        let (rs, rc) = (
            s["rms_error_dynamic"][j].as_f64().unwrap(),
            c["rms_error_dynamic"][j].as_f64().unwrap(),
        );
        let (ms, mc) = (
            s["max_error_dynamic"][j].as_f64().unwrap(),
            c["max_error_dynamic"][j].as_f64().unwrap(),
        );
        assert!(
            (rs - rc).abs() < 5e-4,
            "joint {}: RMS error {rc} rad through the card, {rs} rad direct",
            j + 1
        );
        assert!(
            (ms - mc).abs() < 1e-3,
            "joint {}: peak error {mc} rad through the card, {ms} rad direct",
            j + 1
        );
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn injected_faults_come_through_the_card_named_and_the_arm_ends_at_rest() {
    let base = std::env::temp_dir().join(format!("puma-mesa-faults-{}", std::process::id()));
    // Calibration through the card ends at about 3 s of the arm's time; the motion follows. A
    // counter fault and an input line's: the card's two paths (power loss and e-stop are input
    // lines as the amplifier fault is).
    let faults = [
        ("encoder-jump:1@5.2", "encoder-jump"),
        ("amp-fault:5@5.0", "amplifier-fault"),
    ];
    for (fault, expected) in faults {
        let dir = base.join(fault.replace([':', '@'], "_"));
        let dir_text = dir.display().to_string();
        let what = format!("servo-stats --io mesa-emulator --inject {fault}");
        let args = [
            "servo-stats",
            "--io",
            "mesa-emulator",
            "--motion",
            "--seconds",
            "3",
            "--controller",
            "ct",
            "--inject",
            fault,
            "--log",
            &dir_text,
            "--json",
        ];
        let (code, json, stderr) = run(&args, &what);
        assert_ne!(code, 0, "{what}: {json} {stderr}");
        let record = &json["last_fault"];
        let violations: Vec<&str> = record["violations"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(Value::as_str)
            .collect();
        assert!(
            violations.contains(&expected),
            "{what}: {violations:?} {json}"
        );
        assert_eq!(record["at_rest"], true, "{what}: {record}");
        // Through the card, and the card's link said what it lost.
        assert_eq!(json["io"]["emulated"], true, "{what}: {json}");
        assert!(
            json["io"]["link"]["reads"].as_u64().unwrap() > 1000,
            "{what}: {json}"
        );
        assert!(dir.join("run.csv").exists(), "{what}: no log");
    }
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn a_bad_io_selection_is_refused_saying_why() {
    for (io, says) in [
        ("mesa:card.local", "not an IP address"),
        ("mesa-emulator,speed=3", "unknown option"),
        ("real", "expected sim, mesa:ADDRESS"),
        (
            "mesa-emulator,wiring=/nonexistent/w.toml",
            "/nonexistent/w.toml",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_puma"))
            .args(["hold", "--io", io, "--seconds", "1"])
            .output()
            .unwrap();
        assert_ne!(out.status.code(), Some(0), "--io {io}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(says), "--io {io}: {stderr}");
    }
    // A card that is not there: the driver says so (a free port on loopback).
    let free = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_puma"))
        .args(["hold", "--io", &format!("mesa:{free}"), "--seconds", "1"])
        .output()
        .unwrap();
    assert_ne!(out.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("did not answer"), "{stderr}");
}

#[test]
fn puma_inputs_reads_the_card_with_the_outputs_safe() {
    // The same arm read directly and through the card: the pots agree, the counters are still,
    // an amplifier fault behind the card shows on its joint.
    let (code, sim, _) = run(&["inputs", "--seconds", "1", "--json"], "inputs --io sim");
    assert_eq!(code, 0, "{sim}");
    let (code, card, stderr) = run(
        &[
            "inputs",
            "--io",
            "mesa-emulator",
            "--seconds",
            "1.5",
            "--inject",
            "amp-fault:3@0.5",
            "--json",
        ],
        "inputs --io mesa-emulator",
    );
    assert_eq!(code, 0, "{card} {stderr}");
    let (s, c) = (&sim["samples"][0], &card["samples"][0]);
    for j in 0..6 {
        let (ds, dc) = (
            s["pot_deg"][j].as_f64().unwrap(),
            c["pot_deg"][j].as_f64().unwrap(),
        );
        // The pots' noise and two converters: within 1 deg of each other.
        assert!(
            (ds - dc).abs() < 1.0,
            "joint {}: pot {dc} deg through the card, {ds} deg direct",
            j + 1
        );
        assert_eq!(
            card["travel_counts"][j],
            0.0,
            "joint {} moved with its brakes on",
            j + 1
        );
    }
    let last = card["samples"].as_array().unwrap().last().unwrap();
    assert_eq!(
        last["amplifier_fault"],
        serde_json::json!([false, false, true, false, false, false])
    );
    assert_eq!(last["arm_power_on"], true);
    assert_eq!(card["io"]["emulated"], true);
    assert!(card["errors"].as_array().unwrap().is_empty(), "{card}");
}

/// `puma calibrate` through the card finds the simulated arm's offsets count for count: the
/// pots through the 7I73 (12 bits against the I/O file's 4096 codes) only pick the index pulse,
/// and the index latches' counts are the arm's own.
#[test]
fn the_calibration_through_the_card_finds_the_simulated_arms_offsets() {
    let (code, card, _) = run(
        &["calibrate", "--io", "mesa-emulator", "--json"],
        "puma calibrate --io mesa-emulator",
    );
    assert_eq!(code, 0, "{card}");
    let (code, direct, _) = run(&["calibrate", "--json"], "puma calibrate");
    assert_eq!(code, 0, "{direct}");
    assert_eq!(card["ok"], true);
    for j in 0..6 {
        let (c, d) = (&card["joints"][j], &direct["joints"][j]);
        assert_eq!(c["joint"], j + 1);
        assert_eq!(c["offset_counts"], d["offset_counts"], "joint {}", j + 1);
        assert_eq!(c["index"], d["index"], "joint {}", j + 1);
        // Against the emulated arm's truth, as the direct run against the simulated arm's.
        let error = c["error_counts"]
            .as_i64()
            .expect("error_counts through the emulator");
        assert!(error.abs() <= 1, "joint {}: {c}", j + 1);
        let pot = c["pot_estimate_rad"].as_f64().unwrap();
        let pot_direct = d["pot_estimate_rad"].as_f64().unwrap();
        // Within a few of the 7I73's 2.5 mV codes at the pot (under 0.05 deg at the joint).
        assert!(
            (pot - pot_direct).abs() < 1e-3,
            "joint {}: {pot} vs {pot_direct}",
            j + 1
        );
    }
}
