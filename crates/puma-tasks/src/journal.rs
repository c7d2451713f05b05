//! The journal of finished tasks: told of each task the executor ran, with its request as
//! received and its outcome, before the outcome is replied. A history database implements it
//! (`puma-history` through the task node), so that every task a client saw finish is kept,
//! even if the process dies right after.

use crate::executor::TaskOutcome;

/// One finished task.
#[derive(Debug, Clone, Copy)]
pub struct JournalEntry<'a> {
    /// The executor's number for it.
    pub task_id: u64,
    /// The task's name.
    pub task: &'static str,
    /// The request as received (`null` for one made in code).
    pub request: &'a serde_json::Value,
    /// Its outcome, as it is about to be replied.
    pub outcome: &'a TaskOutcome,
    /// When it started running (s since the Unix epoch).
    pub started_unix_s: f64,
    /// When it ended.
    pub finished_unix_s: f64,
    /// The loop's controller when it started, if the arm's state was known.
    pub controller: Option<&'a str>,
}

/// Where the executor records its finished tasks.
pub trait TaskJournal: Send {
    /// Records one task; an error is printed by the executor (the outcome is still replied).
    fn record(&mut self, entry: &JournalEntry<'_>) -> Result<(), String>;
}

/// Answers the network's `history` query (`puma/<arm>/task/history`): the tasks a filter
/// selects, from wherever the journal keeps them.
pub trait HistoryReader: Send + Sync {
    /// The tasks `filter` (the query's JSON object, without `version`) selects, oldest first,
    /// each as the history keeps it; a bad filter is an `invalid` error naming its field.
    fn query(&self, filter: &serde_json::Value)
        -> Result<Vec<serde_json::Value>, crate::TaskError>;
}

/// Seconds since the Unix epoch, now.
pub(crate) fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
