//! The database: opened, migrated, written and queried.

use std::path::{Path, PathBuf};

use puma_coordinator::LearningAutomaton;
use rusqlite::{params, Connection, OptionalExtension};
use serde_json::Value;
use thiserror::Error;

use crate::record::{Filter, TaskRecord};
use crate::schema::{MIGRATIONS, SCHEMA_VERSION};

/// Why the history could not be opened, written or read: the file and what went wrong.
#[derive(Debug, Error)]
pub enum HistoryError {
    /// SQLite refused (not a database, disk full, locked, ...).
    #[error("history {path}: {source}")]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// SQLite's error.
        source: rusqlite::Error,
    },
    /// The file was written by a newer version of the schema.
    #[error(
        "history {path}: schema version {found}, newer than this program's {supported}: open it \
         with the version that wrote it"
    )]
    NewerSchema {
        /// The database file.
        path: PathBuf,
        /// Its schema version.
        found: u32,
        /// The newest this program knows.
        supported: u32,
    },
    /// A stored value is not what the schema says (JSON that does not parse, an automaton that
    /// does not add up).
    #[error("history {path}: row {row}: {what}")]
    Corrupt {
        /// The database file.
        path: PathBuf,
        /// The row (or automaton context).
        row: String,
        /// What is wrong.
        what: String,
    },
}

/// How long a connection waits for another's lock on the file.
const BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Runs `op` again while SQLite reports the file busy or locked, until `deadline`.
fn retry_while_busy<T>(
    deadline: std::time::Instant,
    mut op: impl FnMut() -> rusqlite::Result<T>,
) -> rusqlite::Result<T> {
    loop {
        match op() {
            Err(rusqlite::Error::SqliteFailure(e, m))
                if matches!(
                    e.code,
                    rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked
                ) =>
            {
                if std::time::Instant::now() >= deadline {
                    return Err(rusqlite::Error::SqliteFailure(e, m));
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            other => return other,
        }
    }
}

/// An open history database.
pub struct History {
    conn: Connection,
    path: PathBuf,
}

impl History {
    /// Opens (creating it if need be) the database at `path` and brings its schema up to date.
    pub fn open(path: &Path) -> Result<Self, HistoryError> {
        let wrap = |source| HistoryError::Sqlite {
            path: path.to_path_buf(),
            source,
        };
        let conn = Connection::open(path).map_err(wrap)?;
        // Several processes or connections at once (the task node's journal, its coordinator,
        // `puma history`): wait for the other's lock rather than fail.
        conn.busy_timeout(BUSY_TIMEOUT).map_err(wrap)?;
        // Switching a new file to WAL, and starting the schema's transaction while another
        // connection switches it, can report the file locked without SQLite's busy handler
        // waiting: those are retried, for as long as the busy timeout.
        let deadline = std::time::Instant::now() + BUSY_TIMEOUT;
        // WAL: readers (`puma history`) do not block the task node's writes. FULL: a commit
        // is on disk when it returns, so a task recorded before a crash is in the file after.
        retry_while_busy(deadline, || conn.pragma_update(None, "journal_mode", "WAL"))
            .map_err(wrap)?;
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(wrap)?;
        // The version is read and the migrations run under one write lock: two connections
        // opening a new file at once must not both create its tables.
        retry_while_busy(deadline, || conn.execute_batch("BEGIN IMMEDIATE")).map_err(wrap)?;
        let migrated = (|| -> Result<(), HistoryError> {
            let found: u32 = conn
                .pragma_query_value(None, "user_version", |r| r.get(0))
                .map_err(wrap)?;
            if found > SCHEMA_VERSION {
                return Err(HistoryError::NewerSchema {
                    path: path.to_path_buf(),
                    found,
                    supported: SCHEMA_VERSION,
                });
            }
            for (i, migration) in MIGRATIONS.iter().enumerate().skip(found as usize) {
                conn.execute_batch(migration).map_err(wrap)?;
                conn.pragma_update(None, "user_version", i as u32 + 1)
                    .map_err(wrap)?;
            }
            conn.execute_batch("COMMIT").map_err(wrap)
        })();
        if let Err(e) = migrated {
            let _ = conn.execute_batch("ROLLBACK");
            return Err(e);
        }
        Ok(Self {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The schema version of the open file (always [`SCHEMA_VERSION`] once opened).
    pub fn schema_version(&self) -> Result<u32, HistoryError> {
        self.conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .map_err(|e| self.sqlite(e))
    }

    fn sqlite(&self, source: rusqlite::Error) -> HistoryError {
        HistoryError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    /// Records one task; returns its row number. On disk when it returns.
    pub fn record(&mut self, r: &TaskRecord) -> Result<i64, HistoryError> {
        let json = |v: &Option<Value>| v.as_ref().map(Value::to_string);
        self.conn
            .execute(
                "INSERT INTO tasks (task_id, task, started_unix_s, finished_unix_s, ok, controller,
                    gains, request, outcome, evaluation, plan, params, plant, choice)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
                params![
                    r.task_id as i64,
                    r.task,
                    r.started_unix_s,
                    r.finished_unix_s,
                    r.ok,
                    r.controller,
                    json(&r.gains),
                    r.request.to_string(),
                    r.outcome.to_string(),
                    json(&r.evaluation),
                    json(&r.plan),
                    r.params,
                    r.plant.to_string(),
                    json(&r.choice),
                ],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(self.conn.last_insert_rowid())
    }

    /// The tasks `filter` selects, oldest first.
    pub fn query(&self, filter: &Filter) -> Result<Vec<TaskRecord>, HistoryError> {
        let mut sql = String::from(
            "SELECT id, task_id, task, started_unix_s, finished_unix_s, ok, controller, gains,
                request, outcome, evaluation, plan, params, plant, choice FROM tasks WHERE 1",
        );
        let mut values: Vec<rusqlite::types::Value> = Vec::new();
        if let Some(task) = &filter.task {
            sql.push_str(" AND task = ?");
            values.push(task.clone().into());
        }
        if let Some(controller) = &filter.controller {
            sql.push_str(" AND controller = ?");
            values.push(controller.clone().into());
        }
        if let Some(t) = filter.since_unix_s {
            sql.push_str(" AND started_unix_s >= ?");
            values.push(t.into());
        }
        if let Some(t) = filter.until_unix_s {
            sql.push_str(" AND started_unix_s < ?");
            values.push(t.into());
        }
        if let Some(ok) = filter.ok {
            sql.push_str(" AND ok = ?");
            values.push(i64::from(ok).into());
        }
        // The newest `limit`, returned oldest first.
        sql.push_str(" ORDER BY id DESC");
        if let Some(limit) = filter.limit {
            sql.push_str(" LIMIT ?");
            values.push((limit.min(i64::MAX as u64) as i64).into());
        }
        let mut statement = self.conn.prepare(&sql).map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map(rusqlite::params_from_iter(values), |row| {
                Ok(RawRow {
                    id: row.get(0)?,
                    task_id: row.get(1)?,
                    task: row.get(2)?,
                    started_unix_s: row.get(3)?,
                    finished_unix_s: row.get(4)?,
                    ok: row.get(5)?,
                    controller: row.get(6)?,
                    gains: row.get(7)?,
                    request: row.get(8)?,
                    outcome: row.get(9)?,
                    evaluation: row.get(10)?,
                    plan: row.get(11)?,
                    params: row.get(12)?,
                    plant: row.get(13)?,
                    choice: row.get(14)?,
                })
            })
            .map_err(|e| self.sqlite(e))?;
        let mut records = Vec::new();
        for row in rows {
            let raw = row.map_err(|e| self.sqlite(e))?;
            records.push(raw.parse(&self.path)?);
        }
        records.reverse();
        Ok(records)
    }

    /// The coordinator's automaton for requirement key `context`, if one was stored.
    pub fn automaton(&self, context: &str) -> Result<Option<LearningAutomaton>, HistoryError> {
        let state: Option<String> = self
            .conn
            .query_row(
                "SELECT state FROM automata WHERE context = ?1",
                [context],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.sqlite(e))?;
        let corrupt = |what: String| HistoryError::Corrupt {
            path: self.path.clone(),
            row: format!("automaton {context:?}"),
            what,
        };
        state
            .map(|s| {
                serde_json::from_str::<LearningAutomaton>(&s)
                    .map_err(|e| corrupt(e.to_string()))?
                    .validated()
                    .map_err(|e| corrupt(e.to_string()))
            })
            .transpose()
    }

    /// Stores the automaton for `context` (replacing the last), stamped `now_unix_s`.
    pub fn store_automaton(
        &mut self,
        context: &str,
        automaton: &LearningAutomaton,
        now_unix_s: f64,
    ) -> Result<(), HistoryError> {
        let state = serde_json::to_string(automaton).map_err(|e| HistoryError::Corrupt {
            path: self.path.clone(),
            row: format!("automaton {context:?}"),
            what: e.to_string(),
        })?;
        self.conn
            .execute(
                "INSERT INTO automata (context, state, updated_unix_s) VALUES (?1, ?2, ?3)
                 ON CONFLICT (context) DO UPDATE SET state = ?2, updated_unix_s = ?3",
                params![context, state, now_unix_s],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(())
    }

    /// Notes the coordinator's `choice` on the newest task numbered `task_id` (task numbers
    /// start again with each task node); returns whether there was one.
    pub fn note_choice(&mut self, task_id: u64, choice: &Value) -> Result<bool, HistoryError> {
        let changed = self
            .conn
            .execute(
                "UPDATE tasks SET choice = ?1
                 WHERE id = (SELECT max(id) FROM tasks WHERE task_id = ?2)",
                params![choice.to_string(), task_id as i64],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(changed == 1)
    }

    /// SQLite's own check of the file (`PRAGMA integrity_check`): `ok`, or what is wrong.
    pub fn integrity_check(&self) -> Result<String, HistoryError> {
        self.conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .map_err(|e| self.sqlite(e))
    }
}

/// A row as read, its JSON columns still text.
struct RawRow {
    id: i64,
    task_id: i64,
    task: String,
    started_unix_s: f64,
    finished_unix_s: f64,
    ok: bool,
    controller: Option<String>,
    gains: Option<String>,
    request: String,
    outcome: String,
    evaluation: Option<String>,
    plan: Option<String>,
    params: String,
    plant: String,
    choice: Option<String>,
}

impl RawRow {
    fn parse(self, path: &Path) -> Result<TaskRecord, HistoryError> {
        let id = self.id;
        let json = |column: &str, text: &str| -> Result<Value, HistoryError> {
            serde_json::from_str(text).map_err(|e| HistoryError::Corrupt {
                path: path.to_path_buf(),
                row: id.to_string(),
                what: format!("{column}: {e}"),
            })
        };
        let optional =
            |column: &str, text: &Option<String>| -> Result<Option<Value>, HistoryError> {
                text.as_deref().map(|t| json(column, t)).transpose()
            };
        Ok(TaskRecord {
            id,
            task_id: self.task_id.max(0) as u64,
            task: self.task,
            started_unix_s: self.started_unix_s,
            finished_unix_s: self.finished_unix_s,
            ok: self.ok,
            controller: self.controller,
            gains: optional("gains", &self.gains)?,
            request: json("request", &self.request)?,
            outcome: json("outcome", &self.outcome)?,
            evaluation: optional("evaluation", &self.evaluation)?,
            plan: optional("plan", &self.plan)?,
            params: self.params,
            plant: json("plant", &self.plant)?,
            choice: optional("choice", &self.choice)?,
        })
    }
}

/// The coordinator's automata kept in the history, stamped with the time they were stored.
impl puma_coordinator::AutomatonStore for History {
    fn load(&mut self, key: &str) -> Result<Option<LearningAutomaton>, String> {
        self.automaton(key).map_err(|e| e.to_string())
    }

    fn save(&mut self, key: &str, automaton: &LearningAutomaton) -> Result<(), String> {
        let now_unix_s = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        self.store_automaton(key, automaton, now_unix_s)
            .map_err(|e| e.to_string())
    }
}
