//! `puma experiment --scenario learn`: the coordination level learning which way to run a task
//! (Lima & Saridis), against fixed choices and an oracle, on the simulated arm.
//!
//! A hundred tasks ([`DEFAULT_TRIALS`]) move the flange to seeded random reachable goals, the
//! tool pointing down, each with the same requirement ([`requirement`]: the final position
//! within 1 mm and the move done within [`REQUIRED_DURATION_S`]). The plant is not the
//! controllers' model: unless `--inertia-scale` or `--payload` say otherwise, every mass and
//! inertia is 10 % heavier and a 1 kg payload hangs at the flange, so which controller and
//! speed meet the requirement at the least cost (time, energy) is not known beforehand.
//!
//! Seventeen runs of the same tasks, each on its own simulated arm from the same power-on:
//!
//! - **the coordinator**: every task is a coordinated move (`"require"`, the task node's own
//!   [`puma_tasks::Coordination`]), its automaton kept in `DIR/history.sqlite` and starting
//!   from uniform probabilities;
//! - **each alternative** of [`AlternativeSet::standard`] (every controller at every speed)
//!   on every task: the exhaustive trials. The fixed choices (`pd@0.5`, `ct-full@1`) are two of
//!   them; the oracle is the alternative with the highest success rate on them (the least mean
//!   cost among equals), which only exhaustive trials can know.
//!
//! A task that did not end holding (a fault stopped it) is followed by a reset, a calibration
//! if the fault lost it, and a slow move to the task's goal, so that the next task starts where
//! it would have; those recovery tasks are no trials. Every task of every run is journaled in
//! the history (its `plant` column names the run), so `puma history --db DIR/history.sqlite`
//! reads them all and `--plot` draws the alternatives' performance.
//!
//! The mean cost of a choice is over every task it ran that has a cost (an evaluated move,
//! whether it met the requirement or not), as the automaton estimates it
//! ([`puma_coordinator::LearningAutomaton`]): a mean over the met tasks only would favour the
//! choices that fail the long ones.
//! The targets (over the last 30 trials: at least 95 % met and a mean cost within 10 % of the
//! oracle's on the same tasks; the entropy below a quarter of its initial value) are reported
//! in [`LearnMetrics::targets`], not asserted.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::Context as _;
use nalgebra::{Matrix3, Vector3};
use puma_control::AnyController;
use puma_coordinator::{AlternativeSet, Cost, Requirements};
use puma_history::HistoryJournal;
use puma_model::{JointVector, Model, Payload};
use puma_servo::{ServoConfig, ServoLoop};
use puma_sim::Pacing;
use puma_tasks::coordinated::outcome_of;
use puma_tasks::{Coordination, TaskOutcome};
use puma_traj::oat::oat_to_rotation;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde_json::{json, Value};

use crate::experiment::{write_metrics_json, ExperimentOptions};
use crate::plots::{write_learn_figures, LearnSeries};
use crate::session::TaskSession;
use crate::setup as arm_setup;

/// Tasks of the scenario unless `--trials` says otherwise.
pub const DEFAULT_TRIALS: usize = 100;
/// The targets are judged over the last this many trials (all of them when there are fewer).
pub const JUDGED_TRIALS: usize = 30;
/// Trials in the moving averages of the figures.
pub const MOVING_AVERAGE_TRIALS: usize = 10;
/// The plant's mismatch when neither `--inertia-scale` nor `--payload` gives one: every mass
/// and inertia 10 % heavier ...
pub const DEFAULT_INERTIA_SCALE: f64 = 1.1;
/// ... and a point mass of 1 kg at the flange's origin.
pub const DEFAULT_PAYLOAD_KG: f64 = 1.0;
/// The fixed choices the coordinator is compared with.
pub const FIXED_CHOICES: [&str; 2] = ["pd@0.5", "ct-full@1"];
/// The required final position error of the flange (m).
pub const REQUIRED_POSITION_ERROR_M: f64 = 0.001;
/// The required duration of a move (s).
pub const REQUIRED_DURATION_S: f64 = 4.0;
/// The targets: the least share of requirements met over the judged trials ...
pub const TARGET_SUCCESS_RATE: f64 = 0.95;
/// ... the largest ratio of their mean cost to the oracle's ...
pub const TARGET_COST_RATIO: f64 = 1.10;
/// ... and the largest ratio of the final entropy to the initial one.
pub const TARGET_ENTROPY_RATIO: f64 = 0.25;

/// The requirement every task of the scenario states.
pub fn requirement() -> Requirements {
    Requirements {
        final_position_error_m: Some(REQUIRED_POSITION_ERROR_M),
        duration_s: Some(REQUIRED_DURATION_S),
        ..Requirements::default()
    }
}

/// The servo rate of the scenario (Hz): the task node's (`puma serve`), whatever `--rate`.
const RATE_HZ: f64 = 1000.0;
/// Speed fraction of a recovery move to the failed task's goal.
const RECOVERY_SPEED_FRACTION: f64 = 0.25;
/// The controller of calibration and recovery.
const RECOVERY_CONTROLLER: &str = "ct-full";

/// Where the goals are drawn (base frame, m): in front of the arm, over its table.
const GOAL_X_M: (f64, f64) = (0.35, 0.65);
const GOAL_Y_M: (f64, f64) = (-0.45, 0.25);
const GOAL_Z_M: (f64, f64) = (0.30, 0.75);
/// The flange's rotation about the vertical (O of O/A/T, deg); A = -90 deg points it down.
const GOAL_O_DEG: (f64, f64) = (-90.0, 90.0);
/// Distance from one goal to the next (m).
const GOAL_STEP_M: (f64, f64) = (0.15, 0.45);
/// Least clearance of a goal's joint angles from the joint limits (rad).
const GOAL_LIMIT_MARGIN_RAD: f64 = 0.15;
/// Least |q5| of a goal (rad): away from the wrist's singularity.
const GOAL_WRIST_MARGIN_RAD: f64 = 0.25;

/// A task's goal: the flange's position and O/A/T, and the joint angles the executor's
/// inverse kinematics reaches it with from the previous goal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Goal {
    /// Position of the flange (m, base frame).
    pub position_m: [f64; 3],
    /// O, A, T (deg).
    pub oat_deg: [f64; 3],
    /// The joint angles (rad).
    pub q_rad: [f64; 6],
}

/// `count` goals from `seed`: the first is where the arm powers on, each next one reachable
/// from the one before (the in-limit solution nearest it, as the `move` task picks), clear of
/// the joint limits and of the wrist's singularity, 0.15 to 0.45 m away.
pub fn goals(model: &Model, seed: u64, count: usize) -> Vec<Goal> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // An elbow-up posture over the table.
    let mut near = JointVector::new(0.0, 0.8, 3.0, 0.0, 0.6, 0.0);
    let mut out: Vec<Goal> = Vec::with_capacity(count);
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    while out.len() < count {
        let p = [
            rng.gen_range(GOAL_X_M.0..GOAL_X_M.1),
            rng.gen_range(GOAL_Y_M.0..GOAL_Y_M.1),
            rng.gen_range(GOAL_Z_M.0..GOAL_Z_M.1),
        ];
        if let Some(last) = out.last() {
            let d = Vector3::from(p) - Vector3::from(last.position_m);
            if !(GOAL_STEP_M.0..=GOAL_STEP_M.1).contains(&d.norm()) {
                continue;
            }
        }
        let oat = [rng.gen_range(GOAL_O_DEG.0..GOAL_O_DEG.1), -90.0, 0.0];
        let pose = puma_model::Pose::from_parts(Vector3::from(p).into(), oat_to_rotation(oat));
        let Ok(solution) = model.ik_nearest(&pose, &near) else {
            continue;
        };
        let q = solution.q;
        let clear = (0..6).all(|j| {
            q[j] - lower[j] > GOAL_LIMIT_MARGIN_RAD && upper[j] - q[j] > GOAL_LIMIT_MARGIN_RAD
        });
        if !clear || q[4].abs() < GOAL_WRIST_MARGIN_RAD {
            continue;
        }
        near = q;
        out.push(Goal {
            position_m: p,
            oat_deg: oat,
            q_rad: q.into(),
        });
    }
    out
}

/// One task of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trial {
    /// The task's number, from 1.
    pub index: usize,
    /// The alternative it ran with (`ct-full@0.75`).
    pub alternative: String,
    /// It met the requirement.
    pub met: bool,
    /// Its cost (duration + energy / 50 J), when the move was evaluated.
    pub cost: Option<f64>,
    /// The flange's final position error (m), when the move was evaluated.
    pub final_position_error_m: Option<f64>,
    /// The move's duration (s), when evaluated.
    pub duration_s: Option<f64>,
    /// The energy the motors put in (J), when evaluated.
    pub energy_j: Option<f64>,
    /// Why the task failed, if it did.
    pub error: Option<String>,
    /// The coordinator's probabilities at the decision, in the order of the alternatives
    /// (coordinated runs only).
    pub probabilities: Option<Vec<f64>>,
    /// Their entropy at the decision (bits; coordinated runs only).
    pub entropy_bits: Option<f64>,
    /// The entropy after the lesson (bits; coordinated runs only).
    pub entropy_after_bits: Option<f64>,
}

impl Trial {
    fn of(index: usize, alternative: String, moved: &TaskOutcome, req: &Requirements) -> Self {
        let outcome = outcome_of(moved);
        let met = req.met_by(&outcome);
        let e = moved.evaluation.as_ref();
        Self {
            index,
            alternative,
            met,
            cost: Some(Cost::of(&outcome).0).filter(|c| c.is_finite()),
            final_position_error_m: e.map(|e| e.final_position_error_m),
            duration_s: e.map(|e| e.duration_s),
            energy_j: e.map(|e| e.energy_j),
            error: moved.error.as_ref().map(|e| e.to_string()),
            probabilities: None,
            entropy_bits: None,
            entropy_after_bits: None,
        }
    }
}

/// A choice's figures over a set of trials.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ChoiceFigures {
    /// Share of the trials that met the requirement.
    pub success_rate: f64,
    /// Mean cost of the trials that had one (`null` if none had).
    pub mean_cost: Option<f64>,
    /// Trials.
    pub trials: usize,
}

impl ChoiceFigures {
    /// The figures of `trials`.
    pub fn of<'a>(trials: impl IntoIterator<Item = &'a Trial>) -> Self {
        let (mut n, mut met, mut costed, mut cost) = (0usize, 0usize, 0usize, 0.0);
        for t in trials {
            n += 1;
            met += usize::from(t.met);
            if let Some(c) = t.cost {
                costed += 1;
                cost += c;
            }
        }
        Self {
            success_rate: if n > 0 { met as f64 / n as f64 } else { 0.0 },
            mean_cost: (costed > 0).then(|| cost / costed as f64),
            trials: n,
        }
    }
}

/// The oracle: the alternative the exhaustive trials found best.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OracleFigures {
    /// Its name.
    pub name: String,
    /// Its success rate over every trial.
    pub success_rate: f64,
    /// Its mean cost over every trial.
    pub mean_cost: Option<f64>,
    /// The same over the judged (last) trials.
    pub success_rate_last30: f64,
    /// The same over the judged trials.
    pub mean_cost_last30: Option<f64>,
}

/// The targets and whether the run met them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Targets {
    /// Least share met over the judged trials.
    pub success_rate_last30_min: f64,
    /// Largest ratio of the mean cost to the oracle's over the judged trials.
    pub cost_ratio_to_oracle_last30_max: f64,
    /// Largest ratio of the final entropy to the initial.
    pub entropy_ratio_max: f64,
    /// Each met.
    pub success_rate_met: bool,
    /// Met.
    pub cost_ratio_met: bool,
    /// Met.
    pub entropy_met: bool,
}

/// The scenario's result (`metrics.json` under `scenarios.learn`, `--json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearnMetrics {
    /// `"learn"`.
    pub scenario: &'static str,
    /// Tasks per run.
    pub trials: usize,
    /// Share of the coordinator's judged (last 30) trials that met the requirement.
    pub success_rate_last30: f64,
    /// Their mean cost over the oracle's on the same tasks (`null` if either met none).
    pub cost_ratio_to_oracle_last30: Option<f64>,
    /// The coordinator's entropy before its first trial (bits).
    pub entropy_initial: f64,
    /// After its last (bits).
    pub entropy_final: f64,
    /// The fixed choices over every trial.
    pub fixed: BTreeMap<String, ChoiceFigures>,
    /// The oracle.
    pub oracle: OracleFigures,
    /// The coordinator over every trial.
    pub coordinator: ChoiceFigures,
    /// The coordinator over the judged trials.
    pub coordinator_last30: ChoiceFigures,
    /// Every alternative over every trial (the exhaustive trials).
    pub alternatives: BTreeMap<String, ChoiceFigures>,
    /// How often the coordinator chose each alternative in the judged trials.
    pub chosen_last30: BTreeMap<String, usize>,
    /// The coordinator's probabilities after its last trial.
    pub final_probabilities: BTreeMap<String, f64>,
    /// The requirement of every task.
    pub requirement: Requirements,
    /// The targets and whether they were met.
    pub targets: Targets,
    /// Servo rate (Hz).
    pub rate_hz: f64,
    /// Seed of the goals and the arm's power-on.
    pub seed: u64,
    /// The plant's mass and inertia scale.
    pub inertia_scale: f64,
    /// The payload at the plant's flange (kg; 0 for none).
    pub payload_kg: f64,
    /// The history the runs were journaled in.
    pub history: String,
}

/// The plant of the scenario: the options' mismatch, or the default one when they give none.
fn plant_of(options: &ExperimentOptions) -> (f64, Option<Payload>) {
    if options.inertia_scale != 1.0 || options.payload.is_some() {
        (options.inertia_scale, options.payload)
    } else {
        (
            DEFAULT_INERTIA_SCALE,
            Some(Payload {
                mass_kg: DEFAULT_PAYLOAD_KG,
                com_in_flange_m: Vector3::zeros(),
                inertia_com_kg_m2: Matrix3::zeros(),
            }),
        )
    }
}

/// What one run does with each task.
#[derive(Debug, Clone)]
enum RunKind {
    /// Coordinated moves.
    Coordinator,
    /// The alternative of that index, on every task.
    Fixed(usize),
}

/// A simulated arm from power-on with its loop, its task executor journaled into the
/// history, calibrated.
struct Session {
    tasks: TaskSession,
    journal_path: PathBuf,
}

impl Session {
    fn start(
        model: &Model,
        options: &ExperimentOptions,
        power_on: &Goal,
        history: &Path,
        label: &str,
    ) -> anyhow::Result<Self> {
        let (inertia_scale, payload) = plant_of(options);
        let arm = arm_setup::simulated_arm(
            &options.plant,
            puma_sim::SimOptions {
                pacing: Pacing::AsFastAsPossible,
                initial_q: Some(JointVector::from(power_on.q_rad)),
                inertia_scale,
                payload,
                ..options.sim_options()
            },
        )?;
        let config = ServoConfig {
            rate_hz: RATE_HZ,
            ..ServoConfig::default()
        };
        let start_with =
            AnyController::by_name(RECOVERY_CONTROLLER).map_err(|e| anyhow::anyhow!("{e}"))?;
        let servo = ServoLoop::new(
            arm,
            model.clone(),
            &arm_setup::loop_io(model)?,
            start_with,
            config,
        )
        .with_context(|| format!("{label}: starting the loop"))?;
        let plant = json!({
            "io": "Sim",
            "plant_params": options.plant.name,
            "seed": options.seed,
            "inertia_scale": inertia_scale,
            "payload_kg": payload.map_or(0.0, |p| p.mass_kg),
            "scenario": "learn",
            "run": label,
        });
        let journal = HistoryJournal::open(history, &model.params().name, plant)
            .with_context(|| format!("{label}: opening {}", history.display()))?;
        let journal_path = journal.path().to_path_buf();
        let tasks = TaskSession::spawn(servo, model, Some(Box::new(journal)))
            .with_context(|| label.to_string())?;
        let session = Self {
            tasks,
            journal_path,
        };
        session
            .tasks
            .must("calibrate", json!({"version": 1}))
            .with_context(|| format!("{label}: calibrating"))?;
        Ok(session)
    }

    /// After a task that did not end holding: a reset, a calibration if the fault lost it,
    /// and a slow move to `goal`.
    fn recover(&self, goal: &Goal) -> anyhow::Result<()> {
        if self.tasks.state() != "holding" {
            self.tasks.must("reset", json!({"version": 1}))?;
        }
        if self.tasks.state() != "holding" {
            self.tasks.must("calibrate", json!({"version": 1}))?;
        }
        self.tasks.must(
            "controller",
            json!({"version": 1, "name": RECOVERY_CONTROLLER}),
        )?;
        self.tasks.must(
            "move",
            json!({"version": 1, "joint_rad": goal.q_rad,
                   "speed_fraction": RECOVERY_SPEED_FRACTION}),
        )?;
        Ok(())
    }

    fn shutdown(self) -> anyhow::Result<()> {
        self.tasks.shutdown()
    }
}

/// Runs the tasks to `goals[1..]` one way; returns the trials.
fn run_one(
    model: &Model,
    options: &ExperimentOptions,
    goals: &[Goal],
    kind: &RunKind,
    history: &Path,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<Trial>> {
    let set = AlternativeSet::standard();
    let label = match kind {
        RunKind::Coordinator => "coordinator".to_string(),
        RunKind::Fixed(i) => set.alternatives[*i].name(),
    };
    let session = Session::start(model, options, &goals[0], history, &label)?;
    let coordination = match kind {
        RunKind::Coordinator => {
            let journal = HistoryJournal::open(&session.journal_path, "", Value::Null)?;
            Some(puma_history::coordination(&journal, options.seed)?)
        }
        RunKind::Fixed(_) => None,
    };
    let req = requirement();
    let mut trials = Vec::with_capacity(goals.len() - 1);
    for (index, goal) in goals.iter().enumerate().skip(1) {
        let target = json!({"version": 1, "position_m": goal.position_m, "oat_deg": goal.oat_deg});
        let trial = match (kind, &coordination) {
            (RunKind::Coordinator, Some(c)) => coordinated_trial(c, &session, index, target)?,
            (RunKind::Fixed(i), _) => {
                let alternative = &set.alternatives[*i];
                let switched = session.tasks.run(
                    "controller",
                    json!({"version": 1, "name": alternative.controller}),
                )?;
                anyhow::ensure!(
                    switched.ok,
                    "{label}: switching to {}: {:?}",
                    alternative.controller,
                    switched.error
                );
                let mut body = target;
                body["speed_fraction"] = json!(alternative.speed_fraction);
                let moved = session.tasks.run("move", body)?;
                Trial::of(index, label.clone(), &moved, &req)
            }
            (RunKind::Coordinator, None) => unreachable!("a coordinator run has a coordination"),
        };
        let held = session.tasks.state() == "holding";
        if !held || trial.error.is_some() {
            session
                .recover(goal)
                .with_context(|| format!("{label}: recovering after task {index}"))?;
        }
        trials.push(trial);
        progress();
    }
    session.shutdown()?;
    Ok(trials)
}

fn coordinated_trial(
    coordination: &Coordination,
    session: &Session,
    index: usize,
    target: Value,
) -> anyhow::Result<Trial> {
    let mut body = target;
    body["require"] = serde_json::to_value(requirement())?;
    let run = coordination
        .run_move(&session.tasks.executor, &body, None)
        .map_err(|e| anyhow::anyhow!("task {index}: the coordinated move was refused: {e}"))?;
    let mut trial = Trial::of(
        index,
        run.choice.chosen.name(),
        &run.outcome,
        &requirement(),
    );
    trial.probabilities = Some(
        run.choice
            .alternatives
            .iter()
            .map(|a| a.probability)
            .collect(),
    );
    trial.entropy_bits = Some(run.choice.entropy_bits);
    trial.entropy_after_bits = Some(
        run.lesson
            .as_ref()
            .map_or(run.choice.entropy_bits, |l| l.entropy_bits_after),
    );
    Ok(trial)
}

/// What the scenario ran: every run's trials, in the order of the alternatives, and the
/// coordinator's.
pub struct LearnRuns {
    /// The coordinator's trials.
    pub coordinator: Vec<Trial>,
    /// Each alternative's trials (exhaustive), by name.
    pub alternatives: Vec<(String, Vec<Trial>)>,
    /// The goals (the first is the power-on posture).
    pub goals: Vec<Goal>,
}

/// The runs of the scenario with `trials` tasks each, two at a time (the machine's cores), the
/// history at `history` (created afresh).
pub fn run_all(
    model: &Model,
    options: &ExperimentOptions,
    trials: usize,
    history: &Path,
) -> anyhow::Result<LearnRuns> {
    anyhow::ensure!(trials > 0, "--trials must be at least 1");
    for suffix in ["", "-wal", "-shm"] {
        let file = PathBuf::from(format!("{}{suffix}", history.display()));
        match std::fs::remove_file(&file) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e).with_context(|| format!("removing {}", file.display())),
        }
    }
    let goals = goals(model, options.seed, trials + 1);
    let set = AlternativeSet::standard();
    let mut kinds = vec![RunKind::Coordinator];
    kinds.extend((0..set.alternatives.len()).map(RunKind::Fixed));
    let bar = options.progress.then(|| {
        let bar = indicatif::ProgressBar::new((kinds.len() * trials) as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("learn {bar:40} {pos}/{len} tasks {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar
    });
    let tick = || {
        if let Some(b) = &bar {
            b.inc(1)
        }
    };
    let queue = Mutex::new(kinds.iter().enumerate().collect::<Vec<_>>());
    let results: Mutex<Vec<(usize, anyhow::Result<Vec<Trial>>)>> = Mutex::new(Vec::new());
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, 2);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let Some((i, kind)) = queue.lock().unwrap_or_else(|e| e.into_inner()).pop() else {
                    break;
                };
                let trials = run_one(model, options, &goals, kind, history, &tick);
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((i, trials));
            });
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    results.sort_by_key(|(i, _)| *i);
    let mut coordinator = Vec::new();
    let mut alternatives = Vec::new();
    for (i, trials) in results {
        match &kinds[i] {
            RunKind::Coordinator => coordinator = trials.context("the coordinator's run")?,
            RunKind::Fixed(a) => {
                let name = set.alternatives[*a].name();
                let trials = trials.with_context(|| format!("the run of {name}"))?;
                alternatives.push((name, trials));
            }
        }
    }
    Ok(LearnRuns {
        coordinator,
        alternatives,
        goals,
    })
}

/// The judged (last) trials of `trials`.
fn judged(trials: &[Trial]) -> &[Trial] {
    &trials[trials.len().saturating_sub(JUDGED_TRIALS)..]
}

/// The oracle of the exhaustive trials: the highest success rate, the least mean cost among
/// equals.
pub fn oracle(alternatives: &[(String, Vec<Trial>)]) -> Option<(String, &[Trial])> {
    let better = |a: &ChoiceFigures, b: &ChoiceFigures| {
        a.success_rate > b.success_rate
            || (a.success_rate == b.success_rate
                && a.mean_cost.unwrap_or(f64::INFINITY) < b.mean_cost.unwrap_or(f64::INFINITY))
    };
    let mut best: Option<(&String, &Vec<Trial>, ChoiceFigures)> = None;
    for (name, trials) in alternatives {
        let f = ChoiceFigures::of(trials);
        if best.as_ref().is_none_or(|(_, _, b)| better(&f, b)) {
            best = Some((name, trials, f));
        }
    }
    best.map(|(n, t, _)| (n.clone(), t.as_slice()))
}

/// The metrics of the runs.
pub fn metrics(
    runs: &LearnRuns,
    options: &ExperimentOptions,
    history: &Path,
) -> anyhow::Result<LearnMetrics> {
    let set = AlternativeSet::standard();
    let names: Vec<String> = set.alternatives.iter().map(|a| a.name()).collect();
    let coordinator = &runs.coordinator;
    anyhow::ensure!(!coordinator.is_empty(), "the coordinator ran no trial");
    let (oracle_name, oracle_trials) =
        oracle(&runs.alternatives).context("no exhaustive trials")?;
    let last = judged(coordinator);
    let oracle_last = judged(oracle_trials);
    let coordinator_last30 = ChoiceFigures::of(last);
    let oracle_last30 = ChoiceFigures::of(oracle_last);
    let oracle_all = ChoiceFigures::of(oracle_trials);
    let by_name = |name: &str| {
        runs.alternatives
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| ChoiceFigures::of(t))
    };
    let mut fixed = BTreeMap::new();
    for name in FIXED_CHOICES {
        fixed.insert(
            name.to_string(),
            by_name(name).with_context(|| format!("no run of {name}"))?,
        );
    }
    let entropy_initial = coordinator[0].entropy_bits.unwrap_or(f64::NAN);
    let entropy_final = coordinator[coordinator.len() - 1]
        .entropy_after_bits
        .unwrap_or(f64::NAN);
    let cost_ratio = match (coordinator_last30.mean_cost, oracle_last30.mean_cost) {
        (Some(c), Some(o)) if o > 0.0 => Some(c / o),
        _ => None,
    };
    let mut chosen_last30 = BTreeMap::new();
    for t in last {
        *chosen_last30.entry(t.alternative.clone()).or_insert(0) += 1;
    }
    let final_probabilities = coordinator[coordinator.len() - 1]
        .probabilities
        .as_ref()
        .map(|p| names.iter().cloned().zip(p.iter().copied()).collect())
        .unwrap_or_default();
    let (inertia_scale, payload) = plant_of(options);
    let targets = Targets {
        success_rate_last30_min: TARGET_SUCCESS_RATE,
        cost_ratio_to_oracle_last30_max: TARGET_COST_RATIO,
        entropy_ratio_max: TARGET_ENTROPY_RATIO,
        success_rate_met: coordinator_last30.success_rate >= TARGET_SUCCESS_RATE,
        cost_ratio_met: cost_ratio.is_some_and(|r| r <= TARGET_COST_RATIO),
        entropy_met: entropy_final < TARGET_ENTROPY_RATIO * entropy_initial,
    };
    Ok(LearnMetrics {
        scenario: "learn",
        trials: coordinator.len(),
        success_rate_last30: coordinator_last30.success_rate,
        cost_ratio_to_oracle_last30: cost_ratio,
        entropy_initial,
        entropy_final,
        fixed,
        oracle: OracleFigures {
            name: oracle_name,
            success_rate: oracle_all.success_rate,
            mean_cost: oracle_all.mean_cost,
            success_rate_last30: oracle_last30.success_rate,
            mean_cost_last30: oracle_last30.mean_cost,
        },
        coordinator: ChoiceFigures::of(coordinator),
        coordinator_last30,
        alternatives: runs
            .alternatives
            .iter()
            .map(|(n, t)| (n.clone(), ChoiceFigures::of(t)))
            .collect(),
        chosen_last30,
        final_probabilities,
        requirement: requirement(),
        targets,
        rate_hz: RATE_HZ,
        seed: options.seed,
        inertia_scale,
        payload_kg: payload.map_or(0.0, |p| p.mass_kg),
        history: history.display().to_string(),
    })
}

/// The moving average of `values` over the last `window` trials up to each (`None` entries,
/// trials without a value, are left out; `NaN` where a window has none).
pub fn moving_average(values: &[Option<f64>], window: usize) -> Vec<f64> {
    (0..values.len())
        .map(|i| {
            let from = (i + 1).saturating_sub(window.max(1));
            let (sum, n) = values[from..=i]
                .iter()
                .flatten()
                .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
            if n > 0 {
                sum / n as f64
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// The series the figures draw of one run's trials: the moving averages of meeting the
/// requirement and of the cost.
fn series(label: &str, trials: &[Trial]) -> LearnSeries {
    let met: Vec<Option<f64>> = trials
        .iter()
        .map(|t| Some(if t.met { 1.0 } else { 0.0 }))
        .collect();
    let cost: Vec<Option<f64>> = trials.iter().map(|t| t.cost).collect();
    LearnSeries {
        label: label.to_string(),
        success_rate: moving_average(&met, MOVING_AVERAGE_TRIALS),
        cost: moving_average(&cost, MOVING_AVERAGE_TRIALS),
    }
}

/// Runs the scenario with `trials` tasks per run; writes `history.sqlite`, `metrics.json`
/// (`scenarios.learn`, merged with what other scenarios left), `learn.md`, `learn_trials.csv`
/// and the figures into `options.out`; returns the metrics and the files written.
pub fn run(
    model: &Model,
    options: &ExperimentOptions,
    trials: usize,
) -> anyhow::Result<(LearnMetrics, Vec<PathBuf>)> {
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let history = options.out.join("history.sqlite");
    let runs = run_all(model, options, trials, &history)?;
    let metrics = metrics(&runs, options, &history)?;
    let mut files = vec![history.clone()];
    let value = serde_json::to_value(&metrics)?;
    files.push(write_metrics_json(
        &options.out,
        &json!({ "scenarios": { "learn": value } }),
    )?);
    let md = options.out.join("learn.md");
    std::fs::write(&md, markdown(&metrics)).with_context(|| format!("writing {}", md.display()))?;
    files.push(md);
    let csv = options.out.join("learn_trials.csv");
    std::fs::write(&csv, trials_csv(&runs))
        .with_context(|| format!("writing {}", csv.display()))?;
    files.push(csv);
    if options.figures {
        let mut lines = vec![series("coordinator", &runs.coordinator)];
        if let Some((name, trials)) = oracle(&runs.alternatives) {
            lines.push(series(&format!("oracle ({name})"), trials));
        }
        for name in FIXED_CHOICES {
            if let Some((_, trials)) = runs.alternatives.iter().find(|(n, _)| n == name) {
                lines.push(series(&format!("always {name}"), trials));
            }
        }
        let entropy: Vec<f64> = runs
            .coordinator
            .iter()
            .map(|t| t.entropy_after_bits.unwrap_or(f64::NAN))
            .collect();
        let names: Vec<String> = AlternativeSet::standard()
            .alternatives
            .iter()
            .map(|a| a.name())
            .collect();
        let probabilities: Vec<Vec<f64>> = runs
            .coordinator
            .iter()
            .map(|t| t.probabilities.clone().unwrap_or_default())
            .collect();
        files.extend(write_learn_figures(
            &options.out,
            &lines,
            &entropy,
            metrics.entropy_initial,
            &names,
            &probabilities,
        )?);
    }
    Ok((metrics, files))
}

/// Every trial of every run, one line each.
fn trials_csv(runs: &LearnRuns) -> String {
    let mut out = String::from(
        "run,task,alternative,met,cost,final_position_error_m,duration_s,energy_j,entropy_bits,error\n",
    );
    let cell = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    let mut write = |run: &str, t: &Trial| {
        out.push_str(&format!(
            "{run},{},{},{},{},{},{},{},{},\"{}\"\n",
            t.index,
            t.alternative,
            t.met,
            cell(t.cost),
            cell(t.final_position_error_m),
            cell(t.duration_s),
            cell(t.energy_j),
            cell(t.entropy_after_bits),
            t.error.as_deref().unwrap_or("").replace('"', "'"),
        ));
    };
    for t in &runs.coordinator {
        write("coordinator", t);
    }
    for (name, trials) in &runs.alternatives {
        for t in trials {
            write(name, t);
        }
    }
    out
}

fn figure(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.digits$}"))
}

/// The metrics as a Markdown report.
pub fn markdown(m: &LearnMetrics) -> String {
    let mut s = format!(
        "Learn scenario: {} tasks, requirement {}, plant inertia x{} with a {} kg payload, {} Hz\n\n\
         | | success rate | mean cost |\n|---|---|---|\n",
        m.trials,
        m.requirement.key(),
        m.inertia_scale,
        m.payload_kg,
        m.rate_hz
    );
    let mut row = |name: &str, f: &ChoiceFigures| {
        s.push_str(&format!(
            "| {name} | {:.2} | {} |\n",
            f.success_rate,
            figure(f.mean_cost, 3)
        ));
    };
    row("coordinator, every trial", &m.coordinator);
    row(
        &format!("coordinator, last {JUDGED_TRIALS}"),
        &m.coordinator_last30,
    );
    for (name, f) in &m.fixed {
        row(&format!("always {name}"), f);
    }
    s.push_str(&format!(
        "| oracle ({}) | {:.2} | {} |\n| oracle, last {JUDGED_TRIALS} | {:.2} | {} |\n\n",
        m.oracle.name,
        m.oracle.success_rate,
        figure(m.oracle.mean_cost, 3),
        m.oracle.success_rate_last30,
        figure(m.oracle.mean_cost_last30, 3)
    ));
    let mark = |ok: bool| if ok { "met" } else { "NOT met" };
    s.push_str(&format!(
        "Targets over the last {JUDGED_TRIALS}: success {:.2} >= {} ({}); cost / oracle {} <= {} ({}); \
         entropy {:.3} -> {:.3} bits, < {} of the initial ({}).\n\n",
        m.success_rate_last30,
        m.targets.success_rate_last30_min,
        mark(m.targets.success_rate_met),
        figure(m.cost_ratio_to_oracle_last30, 3),
        m.targets.cost_ratio_to_oracle_last30_max,
        mark(m.targets.cost_ratio_met),
        m.entropy_initial,
        m.entropy_final,
        m.targets.entropy_ratio_max,
        mark(m.targets.entropy_met),
    ));
    s.push_str("Every alternative (exhaustive trials):\n\n| alternative | success rate | mean cost |\n|---|---|---|\n");
    for (name, f) in &m.alternatives {
        s.push_str(&format!(
            "| {name} | {:.2} | {} |\n",
            f.success_rate,
            figure(f.mean_cost, 3)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(index: usize, met: bool, cost: f64) -> Trial {
        Trial {
            index,
            alternative: "x".into(),
            met,
            cost: Some(cost),
            final_position_error_m: None,
            duration_s: None,
            energy_j: None,
            error: None,
            probabilities: None,
            entropy_bits: None,
            entropy_after_bits: None,
        }
    }

    #[test]
    fn a_choice_s_mean_cost_is_over_every_trial_with_a_cost_met_or_not() {
        let mut unevaluated = trial(4, false, 0.0);
        unevaluated.cost = None;
        let trials = [
            trial(1, true, 4.0),
            trial(2, false, 11.0),
            trial(3, true, 6.0),
            unevaluated,
        ];
        let f = ChoiceFigures::of(&trials);
        assert_eq!(f.trials, 4);
        assert!((f.success_rate - 0.5).abs() < 1e-15);
        assert_eq!(f.mean_cost, Some(7.0));
        let mut none = trial(1, false, 0.0);
        none.cost = None;
        assert_eq!(ChoiceFigures::of(&[none]).mean_cost, None);
    }

    #[test]
    fn the_oracle_is_the_most_successful_alternative_and_the_cheapest_among_equals() {
        let runs = vec![
            (
                "slow".to_string(),
                vec![trial(1, true, 9.0), trial(2, true, 9.0)],
            ),
            (
                "fast".to_string(),
                vec![trial(1, true, 3.0), trial(2, false, 0.0)],
            ),
            (
                "mid".to_string(),
                vec![trial(1, true, 5.0), trial(2, true, 5.0)],
            ),
        ];
        assert_eq!(oracle(&runs).unwrap().0, "mid");
    }

    #[test]
    fn the_moving_average_leaves_out_missing_values() {
        let v = [Some(1.0), None, Some(3.0), Some(5.0)];
        let m = moving_average(&v, 2);
        assert_eq!(m[0], 1.0);
        assert_eq!(m[1], 1.0);
        assert_eq!(m[2], 3.0);
        assert_eq!(m[3], 4.0);
        assert!(moving_average(&[None], 3)[0].is_nan());
    }

    #[test]
    fn the_goals_are_reachable_from_one_another_as_the_move_task_reaches_them() {
        let model = Model::puma560();
        let goals = goals(&model, 7, 20);
        assert_eq!(goals.len(), 20);
        for pair in goals.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            let step = (Vector3::from(b.position_m) - Vector3::from(a.position_m)).norm();
            assert!((GOAL_STEP_M.0..=GOAL_STEP_M.1).contains(&step), "{step}");
            // The move task's own choice from the previous goal: the same joint angles.
            let pose = puma_model::Pose::from_parts(
                Vector3::from(b.position_m).into(),
                oat_to_rotation(b.oat_deg),
            );
            let q = model
                .ik_nearest(&pose, &JointVector::from(a.q_rad))
                .unwrap()
                .q;
            assert!((q - JointVector::from(b.q_rad)).amax() < 1e-9);
            // And the flange there, pointing down.
            let reached = model.fk(&q);
            assert!((reached.translation.vector - Vector3::from(b.position_m)).norm() < 1e-9);
            assert!((reached.rotation * Vector3::z() + Vector3::z()).norm() < 1e-9);
        }
        // The same seed, the same goals.
        assert_eq!(goals, super::goals(&model, 7, 20));
    }
}
