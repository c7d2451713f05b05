//! One task as the history keeps it, and the filters a query takes.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// One task: what was asked, how it ran, what came of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskRecord {
    /// The database's own row number (0 before it is recorded).
    #[serde(default)]
    pub id: i64,
    /// The task node's number for it.
    pub task_id: u64,
    /// The task's name (`move`, `follow`, ...).
    pub task: String,
    /// When it started (s since the Unix epoch).
    pub started_unix_s: f64,
    /// When it ended (s since the Unix epoch).
    pub finished_unix_s: f64,
    /// Whether it succeeded.
    pub ok: bool,
    /// The controller it ran with, where it moved the arm.
    pub controller: Option<String>,
    /// The controller's gains (JSON, as the task API gives them).
    pub gains: Option<Value>,
    /// The request as received (JSON).
    pub request: Value,
    /// The outcome as replied (JSON).
    pub outcome: Value,
    /// The performance evaluation (JSON), where there is one.
    pub evaluation: Option<Value>,
    /// The plan's report (JSON), where the task planned a path.
    pub plan: Option<Value>,
    /// The controllers' parameter set (its name).
    pub params: String,
    /// The plant: the simulated arm's seed, inertia scale, payload and scene, or the real arm.
    pub plant: Value,
    /// The coordinator's choice and why (JSON), for a task that stated requirements.
    pub choice: Option<Value>,
}

/// Which tasks a query returns: every condition given must hold. As JSON (the network's
/// `history` query) its fields by these names, each optional; an unknown one is refused.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Filter {
    /// This task name.
    pub task: Option<String>,
    /// This controller.
    pub controller: Option<String>,
    /// Started at or after this (s since the Unix epoch).
    pub since_unix_s: Option<f64>,
    /// Started before this.
    pub until_unix_s: Option<f64>,
    /// Succeeded (true) or not (false).
    pub ok: Option<bool>,
    /// At most this many, the newest (all when `None`); returned oldest first.
    pub limit: Option<u64>,
}

impl Filter {
    /// Checks the times are numbers: an error names the field.
    pub fn validate(&self) -> Result<(), String> {
        for (field, t) in [
            ("since_unix_s", self.since_unix_s),
            ("until_unix_s", self.until_unix_s),
        ] {
            if t.is_some_and(|t| !t.is_finite()) {
                return Err(format!(
                    "{field}: must be a number of seconds since the Unix epoch"
                ));
            }
        }
        Ok(())
    }
}
