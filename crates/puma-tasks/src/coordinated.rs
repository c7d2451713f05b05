//! Moves that state requirements instead of an algorithm (`"require": {...}` on a `move`): the
//! coordinator (`puma-coordinator`) chooses the controller and the speed from what the same
//! requirements taught before, the executor runs the choice as two primitive tasks
//! (`controller`, then `move` at the chosen speed fraction), and the move's evaluation teaches
//! the coordinator in turn. The reply is the move's outcome with a `coordinator` block: what was
//! chosen, every alternative's probability and the trials it rests on, the entropy, and what the
//! run taught.

use std::sync::Mutex;

use puma_coordinator::{AutomatonStore, Choice, Coordinator, Lesson, Outcome, Requirements};
use serde_json::{json, Value};

use crate::requests::{parse_task, TaskRequest};
use crate::wire::API_VERSION;
use crate::{TaskError, TaskExecutor, TaskOutcome};

/// A coordinated move as it ran: what was chosen and why, the task that ended it (the move, or
/// the controller switch that failed before it), and what the move taught.
#[derive(Debug, Clone)]
pub struct CoordinatedMove {
    /// The choice: every alternative's probability and trials at the decision, the entropy.
    pub choice: Choice,
    /// The move's outcome, or the controller switch's when that failed.
    pub outcome: TaskOutcome,
    /// What the move's evaluation taught (`None` when the switch failed and nothing moved).
    pub lesson: Option<Lesson>,
}

impl CoordinatedMove {
    /// The reply as the task API gives it: the task's outcome with the `coordinator` block.
    pub fn reply(&self) -> Value {
        let mut reply = serde_json::to_value(&self.outcome).unwrap_or_else(
            |e| json!({"version": API_VERSION, "ok": false, "error": e.to_string()}),
        );
        reply["coordinator"] = self.block();
        reply
    }

    /// The `coordinator` block: `{"choice": ..., "lesson": ...}`.
    pub fn block(&self) -> Value {
        json!({ "choice": self.choice, "lesson": self.lesson })
    }
}

/// What a move's outcome tells the coordinator: whether it completed, its final errors, its
/// duration and energy (infinite where the move has no evaluation: it meets no requirement).
pub fn outcome_of(moved: &TaskOutcome) -> Outcome {
    let evaluation = moved.evaluation.as_ref();
    Outcome {
        completed: moved.ok,
        final_position_error_m: evaluation.map_or(f64::INFINITY, |e| e.final_position_error_m),
        final_orientation_error_rad: evaluation
            .map_or(f64::INFINITY, |e| e.final_orientation_error_rad),
        duration_s: evaluation.map_or(f64::INFINITY, |e| e.duration_s),
        energy_j: evaluation.map_or(f64::INFINITY, |e| e.energy_j),
    }
}

/// Whoever waits on a coordinated move: told of each of its primitive tasks when it is
/// submitted and when it is over, so that it can cancel them (a task node cancels a client's
/// tasks when the client goes away), and asked before the move starts whether it still wants it.
pub trait TaskWatch: Sync {
    /// The task `task_id` of the move has been submitted.
    fn submitted(&self, task_id: u64);
    /// The task `task_id` is over.
    fn finished(&self, task_id: u64);
    /// Whoever asked has gone: nothing more is started.
    fn abandoned(&self) -> bool;
}

/// Runs `request` on `executor` and waits for it, telling `watch`.
fn run_watched(
    executor: &TaskExecutor,
    request: TaskRequest,
    watch: Option<&dyn TaskWatch>,
) -> TaskOutcome {
    let outcome = executor.run_telling(request, |id| {
        if let Some(w) = watch {
            w.submitted(id);
        }
    });
    if let Some(w) = watch {
        w.finished(outcome.task_id);
    }
    outcome
}

/// Where a coordinated move's choice is noted beside its task in the history.
pub trait ChoiceNotes: Send {
    /// Notes `choice` (the reply's `coordinator` block) on the task `task_id` just recorded.
    fn note(&mut self, task_id: u64, choice: &Value) -> Result<(), String>;
}

/// The coordinator of a task node, its automata in `store`.
pub struct Coordination {
    coordinator: Mutex<Coordinator<Box<dyn AutomatonStore + Send>>>,
    notes: Mutex<Option<Box<dyn ChoiceNotes>>>,
    draws: Mutex<u64>,
}

/// The fields a coordinated move may not give: the coordinator chooses them.
const CHOSEN_FIELDS: [&str; 3] = ["controller", "speed_fraction", "duration_s"];

impl Coordination {
    /// A coordination over the standard alternatives, its automata in `store`, its choices
    /// noted in `notes`; `seed` starts its draws.
    pub fn new(
        store: Box<dyn AutomatonStore + Send>,
        notes: Option<Box<dyn ChoiceNotes>>,
        seed: u64,
    ) -> Self {
        Self {
            coordinator: Mutex::new(Coordinator::new(
                puma_coordinator::AlternativeSet::standard(),
                puma_coordinator::DEFAULT_STEP,
                store,
            )),
            notes: Mutex::new(notes),
            draws: Mutex::new(seed.max(1)),
        }
    }

    /// The next draw, uniform in [0, 1) (xorshift64*: the choice needs no more).
    fn draw(&self) -> f64 {
        let mut x = self.draws.lock().unwrap_or_else(|e| e.into_inner());
        *x ^= *x >> 12;
        *x ^= *x << 25;
        *x ^= *x >> 27;
        let r = x.wrapping_mul(0x2545_F491_4F6C_DD1D);
        (r >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Runs the coordinated move `body` (its JSON object, `require` in it) on `executor`;
    /// returns the reply's text.
    pub fn run(
        &self,
        executor: &TaskExecutor,
        body: &Value,
        watch: Option<&dyn TaskWatch>,
    ) -> String {
        match self.run_move(executor, body, watch) {
            Ok(run) => run.reply().to_string(),
            Err(e) => json!({
                "version": API_VERSION, "task_id": null, "task": "move", "ok": false,
                "error": e, "evaluation": null,
            })
            .to_string(),
        }
    }

    /// Runs the coordinated move `body` (its JSON object, `require` in it) on `executor`: the
    /// request checked, the alternative drawn, the controller switched, the move run at the
    /// chosen speed, the automaton taught and the choice noted. `watch` is told of each task
    /// and may abandon the move before it starts; a move that was cancelled teaches nothing
    /// (its outcome says nothing of the alternative) and its lesson is `None`. An `Err` is a
    /// request refused before anything was chosen.
    pub fn run_move(
        &self,
        executor: &TaskExecutor,
        body: &Value,
        watch: Option<&dyn TaskWatch>,
    ) -> Result<CoordinatedMove, TaskError> {
        let mut move_body = body.clone();
        let object = move_body
            .as_object_mut()
            .ok_or_else(|| TaskError::invalid("payload", "expected a JSON object"))?;
        let require = object.remove("require").unwrap_or(Value::Null);
        let requirements: Requirements = serde_json::from_value(require)
            .map_err(|e| TaskError::invalid("require", e.to_string()))?;
        requirements
            .validate()
            .map_err(|e| TaskError::invalid("require", e.to_string()))?;
        for field in CHOSEN_FIELDS {
            if object.contains_key(field) {
                return Err(TaskError::invalid(
                    field,
                    "a move with require leaves the controller and the speed to the coordinator",
                ));
            }
        }
        if object.get("wait") == Some(&Value::Bool(false)) {
            return Err(TaskError::invalid(
                "wait",
                "a move with require is answered when it is done",
            ));
        }
        // The move as it will run, checked before anything is chosen or switched.
        object.insert("speed_fraction".into(), json!(1.0));
        parse_task("move", move_body.to_string().as_bytes())?;

        let u = self.draw();
        let choice = self
            .coordinator
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .choose(&requirements, u)
            .map_err(|e| TaskError::rejected(e.to_string()))?;
        let switch = json!({"version": API_VERSION, "name": choice.chosen.controller});
        let switched = run_watched(
            executor,
            parse_task("controller", switch.to_string().as_bytes())?,
            watch,
        );
        if !switched.ok {
            return Ok(CoordinatedMove {
                choice,
                outcome: switched,
                lesson: None,
            });
        }
        move_body["speed_fraction"] = json!(choice.chosen.speed_fraction);
        if watch.is_some_and(|w| w.abandoned()) {
            return Ok(CoordinatedMove {
                choice,
                outcome: TaskOutcome::failed(
                    0,
                    "move",
                    TaskError::cancelled("whoever asked for the move has gone"),
                ),
                lesson: None,
            });
        }
        let moved = run_watched(
            executor,
            parse_task("move", move_body.to_string().as_bytes())?,
            watch,
        );
        // A cancelled move says nothing of how the alternative does.
        let cancelled = moved.error.as_ref().is_some_and(|e| e.code == "cancelled");
        let lesson = if cancelled {
            None
        } else {
            let outcome = outcome_of(&moved);
            Some(
                self.coordinator
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .learn(&requirements, &choice, &outcome)
                    .map_err(|e| TaskError::link(e.to_string()))?,
            )
        };
        let run = CoordinatedMove {
            choice,
            outcome: moved,
            lesson,
        };
        let block = run.block();
        if let Some(notes) = self
            .notes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_mut()
        {
            if let Err(e) = notes.note(run.outcome.task_id, &block) {
                eprintln!(
                    "puma tasks: the coordinator's choice for task {} not noted: {e}",
                    run.outcome.task_id
                );
            }
        }
        Ok(run)
    }
}
