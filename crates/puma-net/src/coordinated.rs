//! Moves that state requirements instead of an algorithm (`"require": {...}` on a `move`): the
//! coordinator (`puma-coordinator`) chooses the controller and the speed from what the same
//! requirements taught before, the task node runs the choice as two primitive tasks
//! (`controller`, then `move` at the chosen speed fraction), and the move's evaluation teaches
//! the coordinator in turn. The reply is the move's outcome with a `coordinator` block: what was
//! chosen, every alternative's probability and the trials it rests on, the entropy, and what the
//! run taught.

use std::sync::Mutex;

use puma_coordinator::{AutomatonStore, Coordinator, Outcome, Requirements};
use puma_tasks::requests::parse_task;
use puma_tasks::wire::API_VERSION;
use puma_tasks::{TaskError, TaskExecutor};
use serde_json::{json, Value};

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
    pub fn run(&self, executor: &TaskExecutor, body: &Value) -> String {
        match self.run_inner(executor, body) {
            Ok(reply) => reply.to_string(),
            Err(e) => json!({
                "version": API_VERSION, "task_id": null, "task": "move", "ok": false,
                "error": e, "evaluation": null,
            })
            .to_string(),
        }
    }

    fn run_inner(&self, executor: &TaskExecutor, body: &Value) -> Result<Value, TaskError> {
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
        let switched = executor.run(parse_task("controller", switch.to_string().as_bytes())?);
        if !switched.ok {
            let mut reply =
                serde_json::to_value(&switched).map_err(|e| TaskError::link(e.to_string()))?;
            reply["coordinator"] = json!({ "choice": choice, "lesson": null });
            return Ok(reply);
        }
        move_body["speed_fraction"] = json!(choice.chosen.speed_fraction);
        let moved = executor.run(parse_task("move", move_body.to_string().as_bytes())?);
        let evaluation = moved.evaluation.as_ref();
        let outcome = Outcome {
            completed: moved.ok,
            final_position_error_m: evaluation.map_or(f64::INFINITY, |e| e.final_position_error_m),
            final_orientation_error_rad: evaluation
                .map_or(f64::INFINITY, |e| e.final_orientation_error_rad),
            duration_s: evaluation.map_or(f64::INFINITY, |e| e.duration_s),
            energy_j: evaluation.map_or(f64::INFINITY, |e| e.energy_j),
        };
        let lesson = self
            .coordinator
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .learn(&requirements, &choice, &outcome)
            .map_err(|e| TaskError::link(e.to_string()))?;
        let block = json!({ "choice": choice, "lesson": lesson });
        if let Some(notes) = self
            .notes
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_mut()
        {
            if let Err(e) = notes.note(moved.task_id, &block) {
                eprintln!(
                    "puma tasks: the coordinator's choice for task {} not noted: {e}",
                    moved.task_id
                );
            }
        }
        let mut reply = serde_json::to_value(&moved).map_err(|e| TaskError::link(e.to_string()))?;
        reply["coordinator"] = block;
        Ok(reply)
    }
}
