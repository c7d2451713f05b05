//! The evaluation history on the command line: the task node's journal into the database
//! (`HistoryJournal`, for `puma serve` and `puma node task`) and `puma history`, which reads it.

use std::path::PathBuf;

use anyhow::Context;
use puma_history::{Filter, History, TaskRecord};
pub use puma_history::{HistoryJournal, HistoryQueries};
use puma_tasks::Coordination;
use serde_json::{json, Value};

/// Where the task node keeps its history by default.
pub const DEFAULT_HISTORY: &str = "out/history.sqlite";

/// The task node's history options.
#[derive(clap::Args, Debug, Clone)]
pub struct HistoryArgs {
    /// The database every finished task is recorded in (created with its folder if absent).
    #[arg(long, value_name = "FILE", default_value = DEFAULT_HISTORY)]
    pub history: PathBuf,
    /// Record nothing.
    #[arg(long, conflicts_with = "history")]
    pub no_history: bool,
}

/// Opens (creating it and its folder) the journal of `args`, or `None` with `--no-history`;
/// `params` names the controllers' parameter set, `plant` describes the arm.
pub fn open_journal(
    args: &HistoryArgs,
    params: &str,
    plant: Value,
) -> anyhow::Result<Option<HistoryJournal>> {
    if args.no_history {
        return Ok(None);
    }
    if let Some(dir) = args.history.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("--history: creating {}", dir.display()))?;
    }
    Ok(Some(
        HistoryJournal::open(&args.history, params, plant).context("--history")?,
    ))
}

/// The coordinator of a task node that keeps a history. Its draws differ from one node's run
/// to the next; what is learned is in the file.
pub fn coordination(journal: &HistoryJournal) -> anyhow::Result<Coordination> {
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(1, |d| d.as_nanos() as u64);
    Ok(puma_history::coordination(journal, seed)?)
}

/// `puma history`'s options.
#[derive(clap::Args, Debug, Clone)]
pub struct HistoryQuery {
    /// The database.
    #[arg(long, value_name = "FILE", default_value = DEFAULT_HISTORY)]
    pub db: PathBuf,
    /// Only this task (`move`, `follow`, ...).
    #[arg(long)]
    pub task: Option<String>,
    /// Only tasks run with this controller.
    #[arg(long)]
    pub controller: Option<String>,
    /// Only tasks started at or after this time (s since the Unix epoch).
    #[arg(long, value_name = "UNIX_S")]
    pub since: Option<f64>,
    /// Only tasks started before this time (s since the Unix epoch).
    #[arg(long, value_name = "UNIX_S")]
    pub until: Option<f64>,
    /// Only tasks that succeeded (`true`) or did not (`false`).
    #[arg(long)]
    pub ok: Option<bool>,
    /// The newest N only.
    #[arg(long, value_name = "N")]
    pub limit: Option<u64>,
    /// One JSON object per line, one per task (every column).
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
    /// CSV with a header: the columns of the table.
    #[arg(long)]
    pub csv: bool,
    /// Also draw the performance figure of the motions listed into STEM.png and STEM.svg: per
    /// controller and speed, box plots of the final position error and the duration.
    #[arg(long, value_name = "STEM")]
    pub plot: Option<PathBuf>,
}

/// `puma history`.
pub fn run(q: &HistoryQuery) -> anyhow::Result<()> {
    if !q.db.exists() {
        anyhow::bail!(
            "--db {}: no such file (the task node writes {DEFAULT_HISTORY} by default)",
            q.db.display()
        );
    }
    for (name, t) in [("--since", q.since), ("--until", q.until)] {
        if t.is_some_and(|t| !t.is_finite()) {
            anyhow::bail!("{name}: must be a number of seconds since the Unix epoch");
        }
    }
    let history = History::open(&q.db)?;
    let records = history.query(&Filter {
        task: q.task.clone(),
        controller: q.controller.clone(),
        since_unix_s: q.since,
        until_unix_s: q.until,
        ok: q.ok,
        limit: q.limit,
    })?;
    if let Some(stem) = &q.plot {
        let groups = performance_groups(&records);
        let written = puma_experiment::plots::write_history_figure(
            stem,
            &format!("{}: the motions of {} tasks", q.db.display(), records.len()),
            &groups,
        )
        .context("--plot")?;
        for f in written {
            eprintln!("wrote {}", f.display());
        }
    }
    if q.json {
        for r in &records {
            println!("{}", serde_json::to_string(r)?);
        }
        return Ok(());
    }
    let rows: Vec<[String; 8]> = records.iter().map(row).collect();
    let header = [
        "task_id",
        "task",
        "started_unix_s",
        "ok",
        "controller",
        "duration_s",
        "final_position_error_m",
        "energy_j",
    ];
    if q.csv {
        println!("{}", header.join(","));
        for r in &rows {
            println!("{}", r.join(","));
        }
        return Ok(());
    }
    println!(
        "{:>7} {:<14} {:>17} {:<5} {:<12} {:>10} {:>22} {:>9}",
        header[0], header[1], header[2], header[3], header[4], header[5], header[6], header[7]
    );
    // The table rounds what the CSV and the JSON give in full.
    let rounded = |text: &str, decimals: usize| {
        text.parse::<f64>()
            .map_or(text.to_string(), |v| format!("{v:.decimals$}"))
    };
    for r in &rows {
        println!(
            "{:>7} {:<14} {:>17} {:<5} {:<12} {:>10} {:>22} {:>9}",
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            rounded(&r[5], 3),
            rounded(&r[6], 6),
            rounded(&r[7], 1)
        );
    }
    eprintln!("{} tasks in {}", rows.len(), q.db.display());
    Ok(())
}

/// The motions among `records` (the tasks with an evaluation; the failed ones counted apart),
/// grouped by how they ran:
/// `controller@speed_fraction` where the request gave a speed, the controller alone otherwise;
/// groups in the order they first ran.
fn performance_groups(records: &[TaskRecord]) -> Vec<puma_experiment::plots::PerformanceGroup> {
    let mut groups: Vec<puma_experiment::plots::PerformanceGroup> = Vec::new();
    for r in records {
        let Some(e) = r.evaluation.as_ref() else {
            continue;
        };
        let (Some(error_m), Some(duration_s)) = (
            e["final_position_error_m"].as_f64(),
            e["duration_s"].as_f64(),
        ) else {
            continue;
        };
        let controller = r.controller.as_deref().unwrap_or("?");
        let label = match r.request["speed_fraction"].as_f64() {
            Some(s) => format!("{controller}@{s}"),
            None => controller.to_string(),
        };
        let index = match groups.iter().position(|g| g.label == label) {
            Some(i) => i,
            None => {
                groups.push(puma_experiment::plots::PerformanceGroup {
                    label,
                    ..Default::default()
                });
                groups.len() - 1
            }
        };
        if r.ok {
            groups[index].final_position_error_mm.push(error_m * 1e3);
            groups[index].duration_s.push(duration_s);
        } else {
            groups[index].failed += 1;
        }
    }
    groups
}

/// A task's row of the table and CSV (empty where it has no evaluation).
fn row(r: &TaskRecord) -> [String; 8] {
    let figure = |key: &str| {
        r.evaluation
            .as_ref()
            .and_then(|e| e[key].as_f64())
            .map_or(String::new(), |v| format!("{v}"))
    };
    [
        r.task_id.to_string(),
        r.task.clone(),
        format!("{:.3}", r.started_unix_s),
        r.ok.to_string(),
        r.controller.clone().unwrap_or_default(),
        figure("duration_s"),
        figure("final_position_error_m"),
        figure("energy_j"),
    ]
}

/// The plant a served arm runs on, for the history: which arm and what was done to it.
pub fn plant_of(
    io: &puma_experiment::arm::IoSelection,
    plant_params: &str,
    seed: u64,
    scene: &str,
    tool: Option<&str>,
    injected: &[String],
) -> Value {
    // A served simulated arm is the parameter set's own (no inertia scale, no payload: those
    // are the experiments'); a card's arm is whatever is wired to it.
    let simulated = matches!(io, puma_experiment::arm::IoSelection::Sim);
    json!({
        "io": format!("{io:?}"),
        "plant_params": plant_params,
        "seed": seed,
        "scene": scene,
        "tool": tool,
        "injected": injected,
        "inertia_scale": simulated.then_some(1.0),
        "payload_kg": simulated.then_some(0.0),
    })
}
