//! The task executor: one thread that runs tasks one at a time from a queue.
//!
//! `cancel` and `stop` act at once, whatever is running: the running motion decelerates to a
//! stop along its path within the supervisor's limits (the servo loop's controlled stop), and
//! queued tasks are answered as cancelled. A task submitted with [`QueueMode::Preempt`] does
//! the same to everything before it, then runs. While a trajectory it sent runs, the executor
//! beats the control node's heartbeat; if this thread or its process dies, the heartbeat
//! stops and the control node stops the arm by itself.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use puma_model::{JointVector, Model, NamedPose, N_JOINTS};
use puma_traj::task_frame::TaskFrame;
use puma_traj::{JointMove, Trajectory};
use serde::{Deserialize, Serialize};

use crate::camera_feed::{CameraFeed, VisionSetup};
use crate::error::TaskError;
use crate::evaluation::Evaluation;
use crate::journal::{unix_now_s, JournalEntry, TaskJournal};
use crate::link::ArmLink;
use crate::planning::{plan_knots, plan_limits, validate_path, PlanReport};
use crate::requests::{MoveTarget, QueueMode, Task, TaskRequest};
use crate::wire::{ArmState, CalibrationSummary, ControlRequest, JointPath, PathSpec, API_VERSION};

mod contact;
mod vision;

/// What a task returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskOutcome {
    /// [`API_VERSION`].
    pub version: u32,
    /// The task's number (from 1, per executor).
    pub task_id: u64,
    /// The task's name.
    pub task: String,
    /// Whether it did what was asked.
    pub ok: bool,
    /// Why not.
    pub error: Option<TaskError>,
    /// How the motion went (motion tasks, also when they failed mid-way).
    pub evaluation: Option<Evaluation>,
    /// The plan (`plan`).
    pub plan: Option<PlanReport>,
    /// What calibration found (`calibrate`).
    pub calibration: Option<CalibrationSummary>,
    /// What the tare found (`tare`): the wrist sensor's bias.
    #[serde(default)]
    pub tare: Option<crate::wire::TareSummary>,
    /// The evaluation of the move to the path's start (`follow` with `approach`).
    pub approach: Option<Evaluation>,
    /// The contact phase's figures (`guarded-move`: contact point and impact peak; `press`,
    /// `slide`: force error, time in and out of contact, losses, position error in the motion
    /// directions, peak torques).
    #[serde(default)]
    pub contact: Option<puma_servo::ContactStats>,
    /// What `identify-tool` found.
    #[serde(default)]
    pub tool: Option<crate::identification::ToolIdentification>,
    /// How a visual servo or a tracking went (`visual-servo`, `track`).
    #[serde(default)]
    pub vision: Option<crate::vision_report::VisionEvaluation>,
    /// What the hand-eye calibration found (`hand-eye`).
    #[serde(default)]
    pub hand_eye: Option<crate::vision_report::HandEyeReport>,
    /// Tasks cancelled (`cancel`, `stop`).
    pub cancelled: Option<Vec<u64>>,
    /// The servo state when the task ended.
    pub final_state: Option<String>,
}

impl TaskOutcome {
    fn new(task_id: u64, task: &str) -> Self {
        Self {
            version: API_VERSION,
            task_id,
            task: task.to_string(),
            ok: true,
            error: None,
            evaluation: None,
            plan: None,
            calibration: None,
            tare: None,
            approach: None,
            contact: None,
            tool: None,
            vision: None,
            hand_eye: None,
            cancelled: None,
            final_state: None,
        }
    }

    pub(crate) fn failed(task_id: u64, task: &str, error: TaskError) -> Self {
        Self {
            ok: false,
            error: Some(error),
            ..Self::new(task_id, task)
        }
    }
}

/// Where a task's outcome goes.
pub type Reply = Box<dyn FnOnce(TaskOutcome) + Send>;

enum Message {
    Submit {
        id: u64,
        request: Box<TaskRequest>,
        reply: Reply,
    },
    Shutdown,
}

/// Tasks waiting beyond this many are refused (`busy`).
pub const MAX_QUEUE: usize = 64;
/// Time the arm is left to settle after a motion before the final error is measured (s).
pub const SETTLE_S: f64 = 0.2;

/// The executor: submit tasks from any thread.
pub struct TaskExecutor {
    tx: mpsc::Sender<Message>,
    next_id: AtomicU64,
    join: Option<JoinHandle<()>>,
    model: Model,
}

/// What can be checked of a task before it is queued, whatever the arm's state then: joint
/// goals within the limits, Cartesian goals reachable, paths within every limit. A task that
/// fails here is answered at once and never queued.
pub fn precheck(model: &Model, task: &Task) -> Result<(), TaskError> {
    match task {
        Task::Move {
            target: MoveTarget::Joint { joint_rad },
            ..
        } => joint_goal_within_limits(model, &JointVector::from(*joint_rad)),
        Task::Move {
            target: target @ MoveTarget::Cartesian { .. },
            ..
        } => cartesian_goal(model, target, &model.named_pose(NamedPose::Ready)).map(|_| ()),
        Task::Follow { path, built, .. } => {
            validate_path(model, built, &knot_times(path, built)).map(|_| ())
        }
        _ => Ok(()),
    }
}

fn joint_goal_within_limits(model: &Model, goal: &JointVector) -> Result<(), TaskError> {
    let (lo, hi) = (model.lower_limits(), model.upper_limits());
    for j in 0..N_JOINTS {
        if goal[j] < lo[j] || goal[j] > hi[j] {
            return Err(TaskError::infeasible(format!(
                "joint {} goal {:.4} rad is outside its limits [{:.4}, {:.4}] rad",
                j + 1,
                goal[j],
                lo[j],
                hi[j]
            )));
        }
    }
    Ok(())
}

/// The joint goal of a Cartesian target: the in-limit inverse-kinematics solution nearest
/// `reference`.
fn cartesian_goal(
    model: &Model,
    target: &MoveTarget,
    reference: &JointVector,
) -> Result<JointVector, TaskError> {
    match target {
        MoveTarget::Joint { joint_rad } => Ok(JointVector::from(*joint_rad)),
        MoveTarget::Cartesian {
            position_m,
            oat_deg,
            frame,
        } => {
            let frame = match frame.as_deref() {
                Some("table2") => TaskFrame::table2(model),
                _ => TaskFrame::base(model),
            };
            let pose = frame.pose(*position_m, *oat_deg);
            model
                .ik_nearest(&pose, reference)
                .map(|s| s.q)
                .map_err(|e| TaskError::infeasible(format!("the pose cannot be reached: {e}")))
        }
    }
}

fn knot_times(spec: &PathSpec, path: &dyn Trajectory) -> Vec<f64> {
    match spec {
        PathSpec::Polynomial { times_s, .. } => times_s.clone(),
        PathSpec::Hermite { .. } => vec![0.0, path.duration_s()],
    }
}

impl TaskExecutor {
    /// Starts the executor over `link`; `model` is used for planning and evaluations. Without
    /// cameras: the vision tasks are refused.
    pub fn spawn(link: Box<dyn ArmLink>, model: Model) -> std::io::Result<Self> {
        Self::spawn_with_cameras(link, model, None, VisionSetup::simulated_default())
    }

    /// Starts the executor with a camera feed for the vision tasks (`hand-eye`,
    /// `visual-servo`, `track`), which know the cameras and targets from `vision`.
    pub fn spawn_with_cameras(
        link: Box<dyn ArmLink>,
        model: Model,
        cameras: Option<Box<dyn CameraFeed>>,
        vision: VisionSetup,
    ) -> std::io::Result<Self> {
        Self::spawn_with_journal(link, model, cameras, vision, None)
    }

    /// As [`TaskExecutor::spawn_with_cameras`], every task it runs recorded in `journal`
    /// before its outcome is replied.
    pub fn spawn_with_journal(
        link: Box<dyn ArmLink>,
        model: Model,
        cameras: Option<Box<dyn CameraFeed>>,
        vision: VisionSetup,
        journal: Option<Box<dyn TaskJournal>>,
    ) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::channel();
        let checks_model = model.clone();
        let join = std::thread::Builder::new()
            .name("puma-tasks".into())
            .spawn(move || {
                Worker {
                    link,
                    model,
                    rx,
                    queue: VecDeque::new(),
                    current: None,
                    cancel_current: None,
                    shutdown: false,
                    cameras,
                    vision,
                    mounts: HashMap::new(),
                    journal,
                }
                .run()
            })?;
        Ok(Self {
            tx,
            next_id: AtomicU64::new(1),
            join: Some(join),
            model: checks_model,
        })
    }

    /// Submits a task; `reply` gets its outcome (for `cancel` and `stop` at once, for the
    /// others when they end). Returns the task's number.
    pub fn submit(&self, request: TaskRequest, reply: Reply) -> u64 {
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let name = request.task.name();
        if let Err(e) = precheck(&self.model, &request.task) {
            reply(TaskOutcome::failed(id, name, e));
            return id;
        }
        if let Err(mpsc::SendError(Message::Submit { reply, .. })) = self.tx.send(Message::Submit {
            id,
            request: Box::new(request),
            reply,
        }) {
            reply(TaskOutcome::failed(
                id,
                name,
                TaskError::link("the task executor has stopped"),
            ));
        }
        id
    }

    /// Runs a task and waits for its outcome.
    pub fn run(&self, request: TaskRequest) -> TaskOutcome {
        self.run_telling(request, |_| {})
    }

    /// Runs a task and waits for its outcome, telling `submitted` the task's id as soon as it
    /// has one (so that the task can be cancelled while it runs).
    pub fn run_telling(&self, request: TaskRequest, submitted: impl FnOnce(u64)) -> TaskOutcome {
        let (tx, rx) = mpsc::channel();
        let name = request.task.name();
        let id = self.submit(
            request,
            Box::new(move |o| {
                let _ = tx.send(o);
            }),
        );
        submitted(id);
        rx.recv().unwrap_or_else(|_| {
            TaskOutcome::failed(id, name, TaskError::link("the task executor has stopped"))
        })
    }

    /// Stops the executor after the running task (queued tasks are answered as cancelled).
    pub fn shutdown(mut self) {
        let _ = self.tx.send(Message::Shutdown);
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

impl Drop for TaskExecutor {
    fn drop(&mut self) {
        let _ = self.tx.send(Message::Shutdown);
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

struct Pending {
    id: u64,
    task: Task,
    /// The request as received, for the journal.
    body: serde_json::Value,
    reply: Reply,
}

struct Worker {
    link: Box<dyn ArmLink>,
    model: Model,
    rx: mpsc::Receiver<Message>,
    queue: VecDeque<Pending>,
    current: Option<(u64, &'static str)>,
    cancel_current: Option<String>,
    shutdown: bool,
    /// The cameras' detections, for the vision tasks.
    cameras: Option<Box<dyn CameraFeed>>,
    /// What the vision tasks know of the cameras and targets.
    vision: VisionSetup,
    /// The hand-eye transforms calibrated so far, by camera.
    mounts: HashMap<String, puma_model::Pose>,
    /// Where every task run is recorded before its outcome is replied.
    journal: Option<Box<dyn TaskJournal>>,
}

/// Poll period of a running motion (the heartbeat beats at this rate).
const POLL: Duration = Duration::from_millis(2);

impl Worker {
    fn run(mut self) {
        while !self.shutdown {
            if self.queue.is_empty() {
                match self.rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(m) => self.take(m),
                    Err(mpsc::RecvTimeoutError::Timeout) => continue,
                    Err(mpsc::RecvTimeoutError::Disconnected) => break,
                }
            }
            self.drain();
            if self.shutdown {
                break;
            }
            if let Some(p) = self.queue.pop_front() {
                self.current = Some((p.id, p.task.name()));
                self.cancel_current = None;
                let started_unix_s = unix_now_s();
                let controller = self.link.state().ok().map(|s| s.controller);
                let outcome = self.execute(p.id, &p.task);
                self.current = None;
                if let Some(journal) = self.journal.as_mut() {
                    let entry = JournalEntry {
                        task_id: p.id,
                        task: p.task.name(),
                        request: &p.body,
                        outcome: &outcome,
                        started_unix_s,
                        finished_unix_s: unix_now_s(),
                        controller: controller.as_deref(),
                    };
                    if let Err(e) = journal.record(&entry) {
                        eprintln!("puma tasks: task {} not recorded in the journal: {e}", p.id);
                    }
                }
                (p.reply)(outcome);
            }
        }
        for p in self.queue.drain(..) {
            (p.reply)(TaskOutcome::failed(
                p.id,
                p.task.name(),
                TaskError::cancelled("the task executor is shutting down"),
            ));
        }
    }

    fn drain(&mut self) {
        while let Ok(m) = self.rx.try_recv() {
            self.take(m);
        }
    }

    /// Cancels `task_id` (running or queued) or, with `None`, everything; returns the tasks
    /// cancelled.
    fn cancel(&mut self, task_id: Option<u64>, why: &str) -> Vec<u64> {
        let mut cancelled = Vec::new();
        if let Some((id, _)) = self.current {
            if task_id.is_none_or(|t| t == id) && self.cancel_current.is_none() {
                self.cancel_current = Some(why.to_string());
                cancelled.push(id);
            }
        }
        let mut kept = VecDeque::new();
        for p in self.queue.drain(..) {
            if task_id.is_none_or(|t| t == p.id) {
                cancelled.push(p.id);
                (p.reply)(TaskOutcome::failed(
                    p.id,
                    p.task.name(),
                    TaskError::cancelled(why.to_string()),
                ));
            } else {
                kept.push_back(p);
            }
        }
        self.queue = kept;
        cancelled
    }

    fn take(&mut self, message: Message) {
        let Message::Submit { id, request, reply } = message else {
            self.shutdown = true;
            self.cancel(None, "the task executor is shutting down");
            return;
        };
        let TaskRequest {
            task, mode, body, ..
        } = *request;
        match task {
            Task::Cancel { task_id } => {
                let cancelled = self.cancel(task_id, &format!("cancelled by task {id}"));
                let mut o = TaskOutcome::new(id, "cancel");
                if cancelled.is_empty() {
                    if let Some(t) = task_id {
                        o = TaskOutcome::failed(
                            id,
                            "cancel",
                            TaskError::invalid(
                                "task_id",
                                format!("no task {t} is queued or running"),
                            ),
                        );
                    }
                }
                o.cancelled = Some(cancelled);
                reply(o)
            }
            Task::Stop => {
                let cancelled = self.cancel(None, &format!("stopped by task {id}"));
                let mut o = TaskOutcome::new(id, "stop");
                if let Err(e) = self.link.request(&ControlRequest::Stop) {
                    o = TaskOutcome::failed(id, "stop", e);
                }
                o.cancelled = Some(cancelled);
                o.final_state = self.link.state().ok().map(|s| s.state);
                reply(o)
            }
            task => {
                if mode == QueueMode::Preempt {
                    self.cancel(None, &format!("pre-empted by task {id}"));
                    self.queue.push_front(Pending {
                        id,
                        task,
                        body,
                        reply,
                    });
                } else if self.queue.len() >= MAX_QUEUE {
                    reply(TaskOutcome::failed(
                        id,
                        task.name(),
                        TaskError::busy(format!("{MAX_QUEUE} tasks are already queued")),
                    ));
                } else {
                    self.queue.push_back(Pending {
                        id,
                        task,
                        body,
                        reply,
                    });
                }
            }
        }
    }

    fn execute(&mut self, id: u64, task: &Task) -> TaskOutcome {
        let name = task.name();
        let result = match task {
            Task::Calibrate => self.link.request(&ControlRequest::Calibrate).map(|ack| {
                let mut o = TaskOutcome::new(id, name);
                o.calibration = ack.calibration;
                o
            }),
            Task::Hold => self
                .link
                .request(&ControlRequest::Hold)
                .map(|_| TaskOutcome::new(id, name)),
            Task::Reset => self.reset(id, name),
            Task::Tare { samples } => self.settle().and_then(|_| {
                self.link
                    .request(&ControlRequest::Tare { samples: *samples })
                    .map(|ack| {
                        let mut o = TaskOutcome::new(id, name);
                        o.tare = ack.tare;
                        o
                    })
            }),
            Task::Controller(spec) => self
                .link
                .request(&ControlRequest::Controller {
                    controller: spec.clone(),
                })
                .map(|_| TaskOutcome::new(id, name)),
            Task::Plan { knots } => self.link.state().and_then(|s| {
                let plan = plan_knots(&self.model, knots, JointVector::from(s.q_des_rad))?;
                let mut o = TaskOutcome::new(id, name);
                o.plan = Some(plan);
                Ok(o)
            }),
            Task::Home {
                pose,
                duration_s,
                speed_fraction,
            } => match NamedPose::by_name(pose) {
                Some(pose) => {
                    let goal = self.model.named_pose(pose);
                    self.move_to(id, name, goal, *duration_s, *speed_fraction)
                }
                None => Err(TaskError::invalid("pose", format!("unknown pose {pose:?}"))),
            },
            Task::Move {
                target,
                duration_s,
                speed_fraction,
            } => self
                .goal_of(target)
                .and_then(|goal| self.move_to(id, name, goal, *duration_s, *speed_fraction)),
            Task::Follow {
                path,
                built,
                approach,
            } => self.follow(id, name, path, built, *approach),
            Task::GuardedMove(g) => self.guarded_move(id, name, g),
            Task::Press(p) => self.press(id, name, p),
            Task::Slide(sl) => self.slide(id, name, sl),
            Task::Retract(r) => self.retract(id, name, r),
            Task::IdentifyTool(t) => self.identify_tool(id, name, t),
            Task::HandEye(h) => self.hand_eye(id, name, h),
            Task::VisualServo(v) => self.visual_servo(id, name, v, false),
            Task::Track(v) => self.visual_servo(id, name, v, true),
            Task::Cancel { .. } | Task::Stop => unreachable!("handled on arrival"),
        };
        let mut outcome = result.unwrap_or_else(|e| TaskOutcome::failed(id, name, e));
        outcome.final_state = self.link.state().ok().map(|s| s.state);
        outcome
    }

    /// Clears a fault; a fault that is still there (an amplifier still tripped, arm power
    /// still off) trips the loop again at once, and the task says so instead of success.
    fn reset(&mut self, id: u64, name: &'static str) -> Result<TaskOutcome, TaskError> {
        /// How long the arm must stay out of a fault after the reset.
        const WATCH: Duration = Duration::from_millis(200);
        self.link.request(&ControlRequest::Reset)?;
        let started = Instant::now();
        while started.elapsed() < WATCH {
            std::thread::sleep(POLL);
            let s = self.link.state()?;
            if matches!(s.state.as_str(), "fault" | "emergency-stop") {
                return Err(TaskError::fault(format!(
                    "reset, but the arm faulted again at once: {}",
                    s.fault_detail.unwrap_or(s.state)
                )));
            }
        }
        Ok(TaskOutcome::new(id, name))
    }

    /// Waits until every joint has been slower than the loop's rest speed for 0.1 s (at most
    /// 5 s): a tare needs the arm at rest, and an arm that has just stopped still settles.
    fn settle(&mut self) -> Result<(), TaskError> {
        // The servo loop's default `ServoConfig::rest_speed_rad_s`.
        const REST_SPEED_RAD_S: f64 = 0.01;
        const QUIET: Duration = Duration::from_millis(100);
        const LIMIT: Duration = Duration::from_secs(5);
        let started = Instant::now();
        let mut quiet_since = None;
        loop {
            let state = self.link.state()?;
            if state.state != "holding" {
                return Err(TaskError::rejected(format!(
                    "the arm is {}: this task needs it holding at rest",
                    state.state
                )));
            }
            let speed = state.qd_rad_s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if speed < REST_SPEED_RAD_S {
                let since = *quiet_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= QUIET {
                    return Ok(());
                }
            } else {
                quiet_since = None;
            }
            if started.elapsed() > LIMIT {
                return Err(TaskError::rejected(format!(
                    "the arm did not come to rest in {} s (a joint at {speed:.4} rad/s)",
                    LIMIT.as_secs()
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn goal_of(&mut self, target: &MoveTarget) -> Result<JointVector, TaskError> {
        let here = JointVector::from(self.link.state()?.q_des_rad);
        cartesian_goal(&self.model, target, &here)
    }

    /// A rest-to-rest quintic from the current setpoint to `goal` as a one-segment polynomial.
    fn joint_move_path(
        &mut self,
        goal: JointVector,
        duration_s: Option<f64>,
        speed_fraction: f64,
    ) -> Result<(PathSpec, f64), TaskError> {
        joint_goal_within_limits(&self.model, &goal)?;
        let start = JointVector::from(self.link.state()?.q_des_rad);
        let limits = plan_limits(&self.model);
        let shortest = JointMove::within_limits(
            start,
            goal,
            &(limits.max_velocity_rad_s * speed_fraction),
            &(limits.max_acceleration_rad_s2 * speed_fraction),
            0.0,
        )
        .map_err(|e| TaskError::invalid("move", e.to_string()))?;
        let t = match duration_s {
            Some(d) if d + 1e-9 < shortest.duration_s() => {
                return Err(TaskError::infeasible(format!(
                    "{d} s is too short: at speed_fraction {speed_fraction} the move needs {:.3} s",
                    shortest.duration_s()
                )))
            }
            Some(d) => d,
            None => shortest.duration_s().max(0.05),
        };
        let delta = goal - start;
        let mut c = [[0.0; 6]; N_JOINTS];
        for j in 0..N_JOINTS {
            let d = delta[j];
            c[j] = [
                start[j],
                0.0,
                0.0,
                10.0 * d / t.powi(3),
                -15.0 * d / t.powi(4),
                6.0 * d / t.powi(5),
            ];
        }
        Ok((
            PathSpec::Polynomial {
                times_s: vec![0.0, t],
                coefficients: vec![c],
            },
            t,
        ))
    }

    fn move_to(
        &mut self,
        id: u64,
        name: &str,
        goal: JointVector,
        duration_s: Option<f64>,
        speed_fraction: f64,
    ) -> Result<TaskOutcome, TaskError> {
        self.release_force()?;
        let (spec, duration) = self.joint_move_path(goal, duration_s, speed_fraction)?;
        validate_path(&self.model, &spec.to_path()?, &[0.0, duration])?;
        let evaluation = self.execute_path(spec, duration, &goal)?;
        Ok(self.motion_outcome(id, name, evaluation))
    }

    fn follow(
        &mut self,
        id: u64,
        name: &str,
        spec: &PathSpec,
        path: &JointPath,
        approach: bool,
    ) -> Result<TaskOutcome, TaskError> {
        // The path's limits were checked when it was submitted (`precheck`).
        self.release_force()?;
        let start = path.sample(0.0).q;
        let goal = path.sample(path.duration_s()).q;
        let here = JointVector::from(self.link.state()?.q_des_rad);
        let mut approach_eval = None;
        if (start - here).amax() > 1e-3 {
            if !approach {
                return Err(TaskError::rejected(format!(
                    "the path starts {:.4} rad from the arm (largest joint difference) and approach is off",
                    (start - here).amax()
                )));
            }
            let (move_spec, move_duration) = self.joint_move_path(start, None, 0.5)?;
            let eval = self.execute_path(move_spec, move_duration, &start)?;
            if !eval.success {
                // Keep the code of why the approach ended (a fault stays a `fault`, a cancel a
                // `cancelled`), and say it was the approach.
                let mut o = self.motion_outcome(id, name, eval);
                o.error = o.error.map(|e| TaskError {
                    message: format!("the move to the path's start did not finish: {}", e.message),
                    ..e
                });
                return Ok(o);
            }
            approach_eval = Some(eval);
        }
        let evaluation = self.execute_path(spec.clone(), path.duration_s(), &goal)?;
        let mut o = self.motion_outcome(id, name, evaluation);
        o.approach = approach_eval;
        Ok(o)
    }

    fn motion_outcome(&self, id: u64, name: &str, evaluation: Evaluation) -> TaskOutcome {
        let mut o = TaskOutcome::new(id, name);
        if !evaluation.success {
            let reason = evaluation.reason.clone().unwrap_or_default();
            o.ok = false;
            o.error = Some(
                if reason.starts_with("cancelled")
                    || reason.starts_with("stopped")
                    || reason.starts_with("pre-empted")
                    || reason.contains("shutting down")
                {
                    TaskError::cancelled(reason)
                } else {
                    TaskError::fault(format!("the motion ended early: {reason}"))
                },
            );
        }
        o.evaluation = Some(evaluation);
        o
    }

    /// Sends the path, watches it to its end (stopping it on cancel), lets the arm settle,
    /// and evaluates it.
    /// `duration_s` is the path's duration (s).
    fn execute_path(
        &mut self,
        spec: PathSpec,
        duration: f64,
        goal: &JointVector,
    ) -> Result<Evaluation, TaskError> {
        self.execute_request(ControlRequest::Follow { path: spec }, duration, Some(goal))
            .map(|(evaluation, _)| evaluation)
    }

    /// Sends a motion request (`follow` or `follow-until-contact`) of `duration` s, watches it
    /// to its end (stopping it on cancel), lets the arm settle, and evaluates it against `goal`
    /// (`None`: where the loop holds the arm at the end, e.g. where a guarded move touched).
    /// Also returns the state as the motion ended.
    fn execute_request(
        &mut self,
        request: ControlRequest,
        duration: f64,
        goal: Option<&JointVector>,
    ) -> Result<(Evaluation, ArmState), TaskError> {
        if let Some(why) = &self.cancel_current {
            return Err(TaskError::cancelled(why.clone()));
        }
        self.link.beat();
        let ack = self.link.request(&request)?;
        let motion_id = ack.motion_id;
        let started = Instant::now();
        let limit = Duration::from_secs_f64(duration * 4.0 + 30.0);
        let mut stop_sent = false;
        let ended = loop {
            std::thread::sleep(POLL);
            self.link.beat();
            self.drain();
            if self.cancel_current.is_some() && !stop_sent {
                // Refused only if the arm already stopped by itself.
                let _ = self.link.request(&ControlRequest::Stop);
                stop_sent = true;
            }
            let s = self.link.state()?;
            if s.motion.motion_id != motion_id || !s.motion.active {
                break s;
            }
            if started.elapsed() > limit && !stop_sent {
                let _ = self.link.request(&ControlRequest::Stop);
                stop_sent = true;
                self.cancel_current = Some(format!(
                    "cancelled: the motion ran past {} s",
                    limit.as_secs()
                ));
            }
        };
        let motion = ended.motion;
        // Settle, in arm time, then measure where the arm came to rest.
        let settle_started = Instant::now();
        let mut settled = ended.clone();
        let ended_at_s = ended.t_s;
        // After a fault, until the loop has followed the arm to rest (its record closed), so the
        // evaluation carries the stopping times and distances.
        let watching = |s: &ArmState| {
            matches!(s.state.as_str(), "fault" | "emergency-stop" | "stopping")
                && s.last_fault.is_some_and(|f| !f.closed())
        };
        while (settled.t_s - ended_at_s < SETTLE_S || watching(&settled))
            && settle_started.elapsed() < Duration::from_secs(15)
            && !self.shutdown
        {
            std::thread::sleep(POLL);
            self.drain();
            settled = self.link.state()?;
        }
        let goal = goal
            .copied()
            .unwrap_or(JointVector::from(settled.q_des_rad));
        Ok((
            Evaluation::new(
                &self.model,
                &motion,
                &settled,
                &goal,
                self.cancel_current.as_deref(),
            ),
            ended,
        ))
    }
}
