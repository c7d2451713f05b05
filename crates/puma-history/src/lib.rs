//! The evaluation history: what every task asked for, how it was run, what its evaluation
//! said, and what the coordinator has learned from them, in an embedded SQLite database.
//!
//! The seed paper's task primitives "return performance evaluations to be used for overall
//! system performance and task planning"; this crate keeps them. One [`History`] is one database
//! file (`out/history.sqlite` by default where the task node keeps it), opened in WAL mode with
//! `synchronous = FULL`: a task's row is on disk when [`History::record`] returns, and a process
//! killed at any instant leaves a file that opens cleanly with every committed row in it. The
//! schema is versioned (SQLite's `user_version`) and brought up to date when a file is opened,
//! migration by migration ([`SCHEMA_VERSION`]); a file written by a newer version is refused
//! rather than guessed at.
//!
//! The rows keep the task's request, outcome, evaluation and plan as the JSON the task API
//! speaks, with the columns a query filters by (task, controller, time, success) beside them,
//! so the history reads back exactly what a client saw. The coordinator's automata
//! ([`puma_coordinator::LearningAutomaton`]) are kept per requirement key.
//!
//! SQLite is compiled into the crate (rusqlite's `bundled` feature): nothing to install.

#![deny(missing_docs)]

mod journal;
mod record;
mod schema;
mod store;

pub use journal::{
    coordination, HistoryJournal, HistoryQueries, QUERY_LIMIT_DEFAULT, QUERY_LIMIT_MAX,
};
pub use record::{Filter, TaskRecord};
pub use schema::SCHEMA_VERSION;
pub use store::{History, HistoryError};
