//! `puma experiment --scenario learn`: its `--json` and `metrics.json` as the contract says,
//! figures that agree with the trials they come from, and every task of every run kept in
//! `DIR/history.sqlite`, read back by `puma history`.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;
use std::time::Duration;

use serde_json::Value;

use crate::common;
use crate::contract::HISTORY_LINE_KEYS;

/// Longest the scenario may run here (17 runs of a few tasks each, debug build, loaded machine).
const LIMIT: Duration = Duration::from_secs(600);

/// The standard alternatives: every controller at every speed.
const ALTERNATIVES: usize = 16;

#[test]
fn the_learn_scenario_reports_its_contract_and_keeps_every_task_in_its_history() {
    let trials = 6;
    let dir = std::env::temp_dir().join(format!("puma-learn-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = common::run(
        Command::new(env!("CARGO_BIN_EXE_puma")).args([
            "experiment",
            "--scenario",
            "learn",
            "--trials",
            &trials.to_string(),
            "--json",
            "--no-figures",
            "--out",
            dir.to_str().unwrap(),
        ]),
        LIMIT,
        "puma experiment --scenario learn",
    );
    assert!(out.status.success(), "{}", out.stderr);
    let v: Value = serde_json::from_str(out.stdout.trim()).unwrap();

    // The contract's keys and shapes.
    assert_eq!(v["scenario"], "learn");
    assert_eq!(v["trials"], trials);
    for key in ["success_rate_last30", "entropy_initial", "entropy_final"] {
        assert!(v[key].is_number(), "{key}: {v}");
    }
    assert!(
        v["cost_ratio_to_oracle_last30"].is_number() || v["cost_ratio_to_oracle_last30"].is_null()
    );
    let fixed: BTreeSet<&str> = v["fixed"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    assert_eq!(fixed, BTreeSet::from(["ct-full@1", "pd@0.5"]));
    for f in v["fixed"]
        .as_object()
        .unwrap()
        .values()
        .chain([&v["oracle"]])
    {
        let rate = f["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate), "{f}");
        assert!(f["mean_cost"].as_f64().unwrap() > 0.0, "{f}");
    }
    // Uniform over 16 alternatives at the start: 4 bits; every trial moves them.
    let initial = v["entropy_initial"].as_f64().unwrap();
    assert!((initial - 4.0).abs() < 1e-12, "{initial}");
    assert!(v["entropy_final"].as_f64().unwrap() < initial);
    // The fixed choices are their own exhaustive runs; the oracle is the most successful.
    let alternatives = v["alternatives"].as_object().unwrap();
    assert_eq!(alternatives.len(), ALTERNATIVES);
    for name in fixed {
        assert_eq!(v["fixed"][name], alternatives[name], "{name}");
    }
    let best = alternatives
        .values()
        .map(|a| a["success_rate"].as_f64().unwrap())
        .fold(0.0, f64::max);
    let oracle = v["oracle"]["name"].as_str().unwrap();
    assert_eq!(alternatives[oracle]["success_rate"].as_f64().unwrap(), best);
    assert_eq!(v["oracle"]["success_rate"].as_f64().unwrap(), best);
    // metrics.json keeps the same object.
    let metrics: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["scenarios"]["learn"], v);

    // Every trial in the CSV, and the figures recomputed from it.
    let csv = std::fs::read_to_string(dir.join("learn_trials.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), (ALTERNATIVES + 1) * trials);
    let mut met: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for r in &rows {
        let e = met.entry(r[0]).or_default();
        e.0 += 1;
        e.1 += usize::from(r[3] == "true");
    }
    for (run, (n, m)) in &met {
        assert_eq!(*n, trials, "{run}");
        let rate = *m as f64 / *n as f64;
        let reported = if *run == "coordinator" {
            v["coordinator"]["success_rate"].as_f64().unwrap()
        } else {
            alternatives[*run]["success_rate"].as_f64().unwrap()
        };
        assert!(
            (rate - reported).abs() < 1e-12,
            "{run}: {rate} against {reported}"
        );
    }

    // The history: `puma history` reads every move of every run, the coordinator's with the
    // choice noted beside them; the first trials try a new alternative each.
    let history = common::run(
        Command::new(env!("CARGO_BIN_EXE_puma")).args([
            "history",
            "--db",
            dir.join("history.sqlite").to_str().unwrap(),
            "--task",
            "move",
            "--json",
        ]),
        Duration::from_secs(60),
        "puma history",
    );
    assert!(history.status.success(), "{}", history.stderr);
    let moves: Vec<Value> = history
        .stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut per_run: BTreeMap<String, usize> = BTreeMap::new();
    for m in &moves {
        for key in HISTORY_LINE_KEYS {
            assert!(m.get(key).is_some(), "{key}: {m}");
        }
        assert_eq!(m["plant"]["scenario"], "learn");
        // The default mismatch of the scenario's plant, described with each task.
        assert_eq!(m["plant"]["inertia_scale"], 1.1, "{m}");
        assert_eq!(m["plant"]["payload_kg"], 1.0, "{m}");
        *per_run
            .entry(m["plant"]["run"].as_str().unwrap().to_string())
            .or_default() += 1;
    }
    assert_eq!(per_run.len(), ALTERNATIVES + 1, "{per_run:?}");
    // A trial's move each, and a recovery move after each failed one.
    for (run, n) in &per_run {
        assert!(*n >= trials, "{run}: {n} moves");
    }
    let choices: Vec<&Value> = moves
        .iter()
        .filter(|m| m["plant"]["run"] == "coordinator" && !m["choice"].is_null())
        .map(|m| &m["choice"])
        .collect();
    assert_eq!(choices.len(), trials);
    let mut tried = BTreeSet::new();
    for c in &choices {
        assert_eq!(c["choice"]["exploring"], true, "{c}");
        assert!(tried.insert(
            c["choice"]["chosen"]["controller"].to_string()
                + &c["choice"]["chosen"]["speed_fraction"].to_string()
        ));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
