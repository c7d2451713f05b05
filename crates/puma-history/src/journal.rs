//! The history as the task layer's journal: every finished task into the database
//! ([`HistoryJournal`]), the network's `history` query answered from it ([`HistoryQueries`]),
//! and the coordinator's automata and choices kept in it ([`coordination`]). Each holds a
//! connection of its own to the one file (WAL: readers never block the journal's writes).

use std::path::Path;
use std::sync::Mutex;

use puma_tasks::{Coordination, HistoryReader, JournalEntry, TaskError, TaskJournal};
use serde_json::Value;

use crate::{Filter, History, HistoryError, TaskRecord};

/// The journal of a task node: each finished task into the history database, with the
/// parameter set and the plant it ran on, and the gains of the last controller switch.
pub struct HistoryJournal {
    history: History,
    params: String,
    plant: Value,
    /// The last successful `controller` request: its controller and body (the gains).
    last_switch: Option<(String, Value)>,
}

impl HistoryJournal {
    /// Opens the database at `path` (creating it, not its folder); `params` names the
    /// controllers' parameter set, `plant` describes the arm the tasks run on.
    pub fn open(path: &Path, params: &str, plant: Value) -> Result<Self, HistoryError> {
        Ok(Self {
            history: History::open(path)?,
            params: params.to_string(),
            plant,
            last_switch: None,
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        self.history.path()
    }
}

impl TaskJournal for HistoryJournal {
    fn record(&mut self, e: &JournalEntry<'_>) -> Result<(), String> {
        let outcome = serde_json::to_value(e.outcome).map_err(|err| err.to_string())?;
        let evaluation = outcome.get("evaluation").filter(|v| !v.is_null()).cloned();
        let controller = evaluation
            .as_ref()
            .and_then(|v| v["controller"].as_str())
            .or(e.controller)
            .map(str::to_string);
        if e.task == "controller" && e.outcome.ok {
            if let Some(name) = e.request["name"].as_str() {
                let mut gains = e.request.clone();
                if let Some(o) = gains.as_object_mut() {
                    o.remove("version");
                    o.remove("name");
                }
                self.last_switch = Some((name.to_string(), gains));
            }
        }
        let gains = match (&self.last_switch, &controller) {
            (Some((name, gains)), Some(c)) if name == c => Some(gains.clone()),
            _ => None,
        };
        let record = TaskRecord {
            id: 0,
            task_id: e.task_id,
            task: e.task.to_string(),
            started_unix_s: e.started_unix_s,
            finished_unix_s: e.finished_unix_s,
            ok: e.outcome.ok,
            controller,
            gains,
            request: e.request.clone(),
            plan: outcome.get("plan").filter(|v| !v.is_null()).cloned(),
            evaluation,
            outcome,
            params: self.params.clone(),
            plant: self.plant.clone(),
            choice: None,
        };
        self.history
            .record(&record)
            .map(|_| ())
            .map_err(|err| err.to_string())
    }
}

/// Most tasks one network `history` query returns, and how many without a `limit`: a reply is
/// one message (a task's row is a few kB with its evaluation).
pub const QUERY_LIMIT_MAX: u64 = 1000;
/// Tasks a network `history` query returns without a `limit`: the newest.
pub const QUERY_LIMIT_DEFAULT: u64 = 100;

/// The task node's answers to the network's `history` query, from a connection of their own to
/// the journal's database (WAL: reading never blocks the journal's writes).
pub struct HistoryQueries(Mutex<History>);

impl HistoryQueries {
    /// Opens the database of `journal` again, for reading.
    pub fn open(journal: &HistoryJournal) -> Result<Self, HistoryError> {
        Ok(Self(Mutex::new(History::open(journal.path())?)))
    }
}

impl HistoryReader for HistoryQueries {
    fn query(&self, filter: &Value) -> Result<Vec<Value>, TaskError> {
        let mut filter: Filter = serde_json::from_value(filter.clone())
            .map_err(|e| TaskError::invalid("history", e.to_string()))?;
        filter
            .validate()
            .map_err(|e| TaskError::invalid("history", e))?;
        match filter.limit {
            None => filter.limit = Some(QUERY_LIMIT_DEFAULT),
            Some(n) if n > QUERY_LIMIT_MAX => {
                return Err(TaskError::invalid(
                    "limit",
                    format!(
                    "{n}: at most {QUERY_LIMIT_MAX} tasks a query (`puma history` reads them all)"
                ),
                ))
            }
            Some(_) => {}
        }
        let history = self.0.lock().unwrap_or_else(|e| e.into_inner());
        let records = history
            .query(&filter)
            .map_err(|e| TaskError::link(e.to_string()))?;
        records
            .iter()
            .map(|r| serde_json::to_value(r).map_err(|e| TaskError::link(e.to_string())))
            .collect()
    }
}

/// The coordinator of a journal's tasks: its automata and its choices in the journal's
/// database (connections of their own); `seed` starts its draws.
pub fn coordination(journal: &HistoryJournal, seed: u64) -> Result<Coordination, HistoryError> {
    let store = History::open(journal.path())?;
    let notes = ChoiceNotesIn(History::open(journal.path())?);
    Ok(Coordination::new(
        Box::new(store),
        Some(Box::new(notes)),
        seed,
    ))
}

/// The coordinator's choices noted beside their tasks.
struct ChoiceNotesIn(History);

impl puma_tasks::ChoiceNotes for ChoiceNotesIn {
    fn note(&mut self, task_id: u64, choice: &Value) -> Result<(), String> {
        match self.0.note_choice(task_id, choice) {
            Ok(true) => Ok(()),
            Ok(false) => Err(format!("no task {task_id} in the history")),
            Err(e) => Err(e.to_string()),
        }
    }
}
