//! Why a task or request failed: a stable code, where (the field), and what, in words.

use serde::{Deserialize, Serialize};

/// A task's failure, as every reply carries it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
#[error("{code}{}: {message}", field.as_ref().map(|f| format!(" ({f})")).unwrap_or_default())]
pub struct TaskError {
    /// `invalid` (the request is malformed or out of range), `infeasible` (well-formed but
    /// cannot be done: unreachable pose, limits), `rejected` (not in this state), `cancelled`,
    /// `fault` (the arm faulted during the task), `link` (the control node did not answer),
    /// `busy` (queue full).
    pub code: String,
    /// The field at fault (JSON path), if one is.
    pub field: Option<String>,
    /// What, in words.
    pub message: String,
}

impl TaskError {
    fn new(code: &str, field: Option<&str>, message: impl Into<String>) -> Self {
        Self {
            code: code.into(),
            field: field.map(str::to_string),
            message: message.into(),
        }
    }

    /// Malformed or out-of-range input in `field`.
    pub fn invalid(field: &str, message: impl Into<String>) -> Self {
        Self::new("invalid", Some(field), message)
    }

    /// Well-formed but impossible.
    pub fn infeasible(message: impl Into<String>) -> Self {
        Self::new("infeasible", None, message)
    }

    /// Refused in the arm's current state.
    pub fn rejected(message: impl Into<String>) -> Self {
        Self::new("rejected", None, message)
    }

    /// Cancelled or pre-empted.
    pub fn cancelled(message: impl Into<String>) -> Self {
        Self::new("cancelled", None, message)
    }

    /// The arm faulted.
    pub fn fault(message: impl Into<String>) -> Self {
        Self::new("fault", None, message)
    }

    /// The control node did not answer.
    pub fn link(message: impl Into<String>) -> Self {
        Self::new("link", None, message)
    }

    /// The queue is full.
    pub fn busy(message: impl Into<String>) -> Self {
        Self::new("busy", None, message)
    }
}
