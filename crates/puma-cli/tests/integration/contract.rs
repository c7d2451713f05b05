//! The keys that commands' JSON output promises, written out once for the tests of every
//! command that prints them: a test checks the promise, not the implementation's own list.

/// Every line of `puma history --json` (a task's record in the history).
pub const HISTORY_LINE_KEYS: [&str; 6] = [
    "task_id",
    "task",
    "ok",
    "controller",
    "evaluation",
    "started_unix_s",
];
