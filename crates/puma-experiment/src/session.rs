//! A simulated arm's servo loop on its own thread with a task executor over it: how the
//! scenarios made of primitive tasks (force, learn) drive the arm, through the task API as the
//! task node does, so that every motion goes through the same checks and the supervisor.

use std::sync::Arc;

use anyhow::Context as _;
use puma_hw::{ArmIo, CycleClock};
use puma_model::Model;
use puma_servo::{ServoLoop, ServoThread, ThreadOptions};
use puma_tasks::{parse_task, LocalArm, TaskExecutor, TaskJournal, TaskOutcome, VisionSetup};
use serde_json::Value;

/// A task that did not succeed (or that the parser refused): its name and why.
#[derive(Debug, thiserror::Error)]
#[error("{task}: {why}")]
pub struct TaskFailure {
    /// The task's name, e.g. `press`.
    pub task: String,
    /// Its error in words.
    pub why: String,
}

/// The loop's thread and the task executor over it.
pub struct TaskSession {
    /// The loop, for its state.
    pub link: Arc<LocalArm>,
    /// The executor the tasks run on.
    pub executor: TaskExecutor,
}

impl TaskSession {
    /// Starts `servo` on its thread and an executor over it, every task recorded in `journal`
    /// when there is one.
    pub fn spawn<A: ArmIo + CycleClock + Send + 'static>(
        servo: ServoLoop<A>,
        model: &Model,
        journal: Option<Box<dyn TaskJournal>>,
    ) -> anyhow::Result<Self> {
        let (thread, handle, status) = ServoThread::spawn(servo, ThreadOptions::default())
            .context("starting the loop's thread")?;
        let link = Arc::new(LocalArm::new(thread, handle, status));
        match TaskExecutor::spawn_with_journal(
            Box::new(link.clone()),
            model.clone(),
            None,
            VisionSetup::simulated_default(),
            journal,
        ) {
            Ok(executor) => Ok(Self { link, executor }),
            Err(e) => {
                // Nothing will command the loop: stop it rather than leave its thread running.
                let stopped = link.shutdown();
                Err(anyhow::Error::new(e).context(match stopped {
                    Ok(_) => "starting the task executor (the loop is stopped)".to_string(),
                    Err(s) => format!("starting the task executor (stopping the loop: {s})"),
                }))
            }
        }
    }

    /// Runs a task of the scenario's own making and returns its outcome, whatever it is; only
    /// a request the parser refuses is a failure (the scenario's own error).
    pub fn run(&self, name: &str, body: Value) -> Result<TaskOutcome, TaskFailure> {
        let request = parse_task(name, body.to_string().as_bytes()).map_err(|e| TaskFailure {
            task: name.to_string(),
            why: format!("refused {body}: {e}"),
        })?;
        Ok(self.executor.run(request))
    }

    /// Runs a task that must succeed: its outcome, or its name and error.
    pub fn must(&self, name: &str, body: Value) -> Result<TaskOutcome, TaskFailure> {
        let outcome = self.run(name, body)?;
        if outcome.ok {
            Ok(outcome)
        } else {
            Err(TaskFailure {
                task: name.to_string(),
                why: outcome
                    .error
                    .as_ref()
                    .map_or_else(|| "failed".to_string(), |e| e.to_string()),
            })
        }
    }

    /// The loop's state machine state now (`holding`, `fault`, ...).
    pub fn state(&self) -> String {
        self.link.state().state
    }

    /// Stops the executor, then the loop.
    pub fn shutdown(self) -> anyhow::Result<()> {
        self.executor.shutdown();
        self.link.shutdown().context("stopping the loop")?;
        Ok(())
    }
}
