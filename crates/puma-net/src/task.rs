//! The task node and the planning node.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};

use puma_model::{JointVector, Model};
use puma_tasks::executor::TaskOutcome;
use puma_tasks::planning::plan_knots;
use puma_tasks::requests::{parse_task, Task, TaskRequest};
use puma_tasks::wire::{ArmState, API_VERSION};
use puma_tasks::{HistoryReader, TaskError, TaskExecutor};
use zenoh::sample::SampleKind;
use zenoh::Wait;

use crate::keys::Keys;
use puma_tasks::coordinated::{Coordination, TaskWatch};

fn reply(query: &zenoh::query::Query, text: String) {
    let key = query.key_expr().clone();
    if let Err(e) = query.reply(key, text).wait() {
        eprintln!("task node: reply failed: {e}");
    }
}

fn task_name(query: &zenoh::query::Query) -> String {
    query
        .key_expr()
        .as_str()
        .rsplit('/')
        .next()
        .unwrap_or_default()
        .to_string()
}

fn payload(query: &zenoh::query::Query) -> Vec<u8> {
    query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default()
}

fn failure(name: &str, e: TaskError) -> String {
    serde_json::json!({
        "version": API_VERSION, "task_id": null, "task": name, "ok": false, "error": e,
        "evaluation": null,
    })
    .to_string()
}

/// The body of a move that states requirements (`"require"`), if this is one.
fn coordinated_body(payload: &[u8]) -> Option<serde_json::Value> {
    let value: serde_json::Value = serde_json::from_slice(payload).ok()?;
    value.get("require")?;
    Some(value)
}

/// The answer to a `history` query: `{"version", "task": "history", "ok": true, "tasks": [...]}`
/// or a failure naming what was wrong.
fn history_reply(history: Option<&dyn HistoryReader>, payload: &[u8]) -> String {
    let Some(history) = history else {
        return failure(
            "history",
            TaskError::rejected("this task node keeps no history (started with --no-history)"),
        );
    };
    let filter = match parse_history_query(payload) {
        Ok(f) => f,
        Err(e) => return failure("history", e),
    };
    match history.query(&filter) {
        Ok(tasks) => serde_json::json!({
            "version": API_VERSION, "task": "history", "ok": true, "tasks": tasks,
        })
        .to_string(),
        Err(e) => failure("history", e),
    }
}

/// The query's JSON object without its `version` (checked), `{}` for an empty payload.
fn parse_history_query(payload: &[u8]) -> Result<serde_json::Value, TaskError> {
    let text = std::str::from_utf8(payload)
        .map_err(|e| TaskError::invalid("payload", format!("not UTF-8: {e}")))?;
    let text = if text.trim().is_empty() { "{}" } else { text };
    let mut value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| TaskError::invalid("payload", format!("not JSON: {e}")))?;
    let Some(object) = value.as_object_mut() else {
        return Err(TaskError::invalid("payload", "expected a JSON object"));
    };
    match object.remove("version") {
        None => {}
        Some(v) if v.as_u64() == Some(API_VERSION as u64) => {}
        Some(v) => {
            return Err(TaskError::invalid(
                "version",
                format!("{v}: this node speaks version {API_VERSION}"),
            ))
        }
    }
    Ok(value)
}

fn outcome_text(o: &TaskOutcome) -> String {
    serde_json::to_string(o).unwrap_or_else(|e| failure(&o.task, TaskError::link(e.to_string())))
}

/// Serves the primitive tasks on `puma/<arm>/task/<name>`.
pub struct TaskNode {
    _queryable: zenoh::query::Queryable<()>,
    _clients: zenoh::pubsub::Subscriber<()>,
    executor: Arc<TaskExecutor>,
}

impl TaskNode {
    /// Serves `executor`'s tasks; `serve_plan` also answers `task/plan` (leave it to a
    /// [`PlannerNode`] otherwise).
    pub fn start(
        session: &zenoh::Session,
        keys: &Keys,
        executor: TaskExecutor,
        serve_plan: bool,
    ) -> anyhow::Result<Self> {
        Self::start_with_history(session, keys, executor, serve_plan, None, None)
    }

    /// As [`TaskNode::start`], also answering `task/history` from `history` (refused, saying
    /// so, without one) and running the moves that state requirements through `coordination`
    /// (refused without one).
    pub fn start_with_history(
        session: &zenoh::Session,
        keys: &Keys,
        executor: TaskExecutor,
        serve_plan: bool,
        history: Option<Arc<dyn HistoryReader>>,
        coordination: Option<Arc<Coordination>>,
    ) -> anyhow::Result<Self> {
        let executor = Arc::new(executor);
        let events = Arc::new(
            session
                .declare_publisher(keys.events())
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.events()))?,
        );
        // Tasks of clients that asked to be watched, by client id, and the clients whose
        // liveliness token went away.
        let by_client: ClientTasks = Arc::default();
        let departed: Arc<Mutex<HashSet<String>>> = Arc::default();
        let queryable = {
            let executor = executor.clone();
            let by_client = by_client.clone();
            let departed = departed.clone();
            session
                .declare_queryable(keys.task("*"))
                .callback(move |query| {
                    let name = task_name(&query);
                    if name == "plan" && !serve_plan {
                        return;
                    }
                    if name == "history" {
                        return reply(&query, history_reply(history.as_deref(), &payload(&query)));
                    }
                    if name == "move" {
                        if let Some(body) = coordinated_body(&payload(&query)) {
                            let Some(coordination) = coordination.clone() else {
                                let e = TaskError::rejected(
                                    "this task node has no coordinator (it keeps no history)",
                                );
                                return reply(&query, failure("move", e));
                            };
                            // Two primitive tasks one after the other: on a thread of its own,
                            // cancelled as the client's own tasks are when it goes away.
                            let watch = body["client_id"].as_str().map(|client| ClientWatch {
                                client: client.to_string(),
                                by_client: by_client.clone(),
                                departed: departed.clone(),
                                executor: executor.clone(),
                            });
                            let executor = executor.clone();
                            let spawned = std::thread::Builder::new()
                                .name("puma-coordinated".into())
                                .spawn(move || {
                                    let watch = watch.as_ref().map(|w| w as &dyn TaskWatch);
                                    reply(&query, coordination.run(&executor, &body, watch));
                                });
                            if let Err(e) = spawned {
                                eprintln!("task node: a coordinated move could not start: {e}");
                            }
                            return;
                        }
                    }
                    let request = match parse_task(&name, &payload(&query)) {
                        Ok(r) => r,
                        Err(e) => return reply(&query, failure(&name, e)),
                    };
                    submit(&executor, &by_client, &events, request, query);
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.task("*")))?
        };
        let clients = {
            let executor = executor.clone();
            let by_client = by_client.clone();
            session
                .liveliness()
                .declare_subscriber(keys.client("*"))
                .callback(move |sample| {
                    let id = sample
                        .key_expr()
                        .as_str()
                        .rsplit('/')
                        .next()
                        .unwrap_or_default();
                    {
                        let mut gone = departed.lock().unwrap_or_else(|e| e.into_inner());
                        if sample.kind() != SampleKind::Delete {
                            gone.remove(id);
                            return;
                        }
                        gone.insert(id.to_string());
                    }
                    let tasks = by_client
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .remove(id);
                    for task_id in tasks.unwrap_or_default() {
                        cancel(&executor, task_id);
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring liveliness {}: {e}", keys.client("*")))?
        };
        Ok(Self {
            _queryable: queryable,
            _clients: clients,
            executor,
        })
    }

    /// The executor (for in-process use).
    pub fn executor(&self) -> &Arc<TaskExecutor> {
        &self.executor
    }
}

/// The tasks running for each watched client, by client id.
type ClientTasks = Arc<Mutex<HashMap<String, Vec<u64>>>>;

/// Registers the task `task_id` as `client`'s, to be cancelled if the client goes away.
fn register(by_client: &ClientTasks, client: &str, task_id: u64) {
    by_client
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .entry(client.to_string())
        .or_default()
        .push(task_id);
}

/// The task `task_id` of `client` is over.
fn forget(by_client: &ClientTasks, client: &str, task_id: u64) {
    let mut map = by_client.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(v) = map.get_mut(client) {
        v.retain(|t| *t != task_id);
    }
}

/// Cancels the task `task_id` (nothing if it is over).
fn cancel(executor: &TaskExecutor, task_id: u64) {
    executor.submit(
        TaskRequest {
            task: Task::Cancel {
                task_id: Some(task_id),
            },
            mode: Default::default(),
            wait: true,
            client_id: None,
            body: serde_json::Value::Null,
        },
        Box::new(|_| {}),
    );
}

/// A client's coordinated move, watched as its other tasks are: each task registered under the
/// client while it runs, cancelled when the client goes away (at once if it went before the
/// registration), and no move started for a client that has gone.
struct ClientWatch {
    client: String,
    by_client: ClientTasks,
    departed: Arc<Mutex<HashSet<String>>>,
    executor: Arc<TaskExecutor>,
}

impl TaskWatch for ClientWatch {
    fn submitted(&self, task_id: u64) {
        register(&self.by_client, &self.client, task_id);
        if self.abandoned() {
            cancel(&self.executor, task_id);
        }
    }

    fn finished(&self, task_id: u64) {
        forget(&self.by_client, &self.client, task_id);
    }

    fn abandoned(&self) -> bool {
        self.departed
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains(&self.client)
    }
}

fn submit(
    executor: &TaskExecutor,
    by_client: &ClientTasks,
    events: &Arc<zenoh::pubsub::Publisher<'static>>,
    request: TaskRequest,
    query: zenoh::query::Query,
) {
    let client = request.client_id.clone();
    let wait = request.wait;
    let name = request.task.name();
    let forget = {
        let by_client = by_client.clone();
        let client = client.clone();
        move |task_id: u64| {
            if let Some(c) = &client {
                forget(&by_client, c, task_id);
            }
        }
    };
    let id = if wait {
        executor.submit(
            request,
            Box::new(move |o| {
                forget(o.task_id);
                reply(&query, outcome_text(&o));
            }),
        )
    } else {
        let events = events.clone();
        let id = executor.submit(
            request,
            Box::new(move |o| {
                forget(o.task_id);
                let e = serde_json::json!({
                    "version": API_VERSION, "event": "task-finished", "outcome": o,
                });
                let _ = events.put(e.to_string()).wait();
            }),
        );
        reply(
            &query,
            serde_json::json!({
                "version": API_VERSION, "task_id": id, "task": name, "ok": true, "queued": true,
            })
            .to_string(),
        );
        id
    };
    if let Some(c) = client {
        register(by_client, &c, id);
    }
}

/// Serves `puma/<arm>/task/plan`: plans from the arm's current pose (its latest state).
pub struct PlannerNode {
    _queryable: zenoh::query::Queryable<()>,
    _state: zenoh::pubsub::Subscriber<()>,
}

impl PlannerNode {
    /// Starts answering plan requests with `model`.
    pub fn start(session: &zenoh::Session, keys: &Keys, model: Model) -> anyhow::Result<Self> {
        // The newest setpoint, with its publication stamp (a late, older sample is ignored).
        let here: Arc<Mutex<Option<(JointVector, u128)>>> = Arc::default();
        let state = {
            let here = here.clone();
            session
                .declare_subscriber(keys.state())
                .callback(move |sample| {
                    if let Ok(s) = serde_json::from_slice::<ArmState>(&sample.payload().to_bytes())
                    {
                        let mut here = here.lock().unwrap_or_else(|e| e.into_inner());
                        if here.is_none_or(|(_, stamp)| s.published_unix_ns >= stamp) {
                            *here = Some((JointVector::from(s.q_des_rad), s.published_unix_ns));
                        }
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.state()))?
        };
        let queryable = session
            .declare_queryable(keys.task("plan"))
            .callback(move |query| {
                let text = match parse_task("plan", &payload(&query)) {
                    Ok(TaskRequest {
                        task: Task::Plan { knots },
                        ..
                    }) => {
                        let start = here
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .map(|(q, _)| q)
                            .unwrap_or_else(|| model.named_pose(puma_model::NamedPose::Ready));
                        match plan_knots(&model, &knots, start) {
                            Ok(plan) => serde_json::json!({
                                "version": API_VERSION, "task_id": null, "task": "plan",
                                "ok": true, "error": null, "plan": plan,
                            })
                            .to_string(),
                            Err(e) => failure("plan", e),
                        }
                    }
                    Ok(_) => failure("plan", TaskError::invalid("task", "expected a plan")),
                    Err(e) => failure("plan", e),
                };
                reply(&query, text);
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.task("plan")))?;
        Ok(Self {
            _queryable: queryable,
            _state: state,
        })
    }
}
