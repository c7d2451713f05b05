//! `puma experiment`: the seed paper's experiment, end to end on the simulated arm. For each
//! controller: power-on, calibration, a move to READY, the Table 2 trajectory (11 s), and a
//! 3 s hold; then figures in the paper's format, the full logs, and a metrics table.
//!
//! Metrics per controller and joint (SI units): RMS and maximum tracking error over the dynamic
//! phase (t in [0, T] with T the last knot's time), RMS error in steady state (t in
//! [T + 1, T + 3] s: the hold after the last knot, once the first second of settling is over),
//! peak and RMS torque over the dynamic phase, and the loop's deadline misses.
//!
//! Injected faults (`--inject`) apply to every controller's run: each run starts from power-on,
//! so a fault at t seconds of simulated time since power-on hits every controller at the same
//! moment of its run. With the default seed (1) at 200 Hz: calibration until 2.2 s, the move to
//! the start (and 1 s of settling) until 7.6 s, the Table 2 trajectory from 7.6 to 18.6 s, the
//! hold until 21.6 s; other seeds power on elsewhere and move to the start for longer or
//! shorter. A run that faults ends there, after one more second of the loop, logged, so that
//! the log covers what follows the fault (what the loop measures then is the supervisor's
//! business); its metrics cover what ran, its fault is named in
//! `metrics.json`, `metrics.md` and the printed table, the other controllers still run, and
//! `puma experiment` exits with status 1.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use puma_control::ControllerSet;
use puma_hw::CalibrationOptions;
use puma_model::{ArmParams, JointVector, Model, Payload};
use puma_servo::{
    Command, LogFiles, MotionStats, MotionTick, SafetyLimits, ServoConfig, ServoLoop, ServoState,
};
use puma_sim::{FaultSpec, SimOptions};
use puma_traj::knots::KnotFile;
use puma_traj::plan::PlanOptions;
use puma_traj::{plan_path, JointMove, PlannedPath, Trajectory};
use serde::{Serialize, Serializer};

use crate::arm::{Arm, IoSelection};
use crate::plots::{Run, Series};
use crate::setup as arm_setup;

impl ExperimentOptions {
    /// The command's defaults (the paper's 200 Hz, Table 2, seed 1, the reference plant with
    /// nominal masses and friction and no payload, every built-in controller of
    /// [`CONTROLLERS`], figures, no progress bar), writing into `out`.
    pub fn new(out: PathBuf) -> Self {
        Self {
            rate_hz: 200.0,
            knots: None,
            out,
            seed: 1,
            inertia_scale: 1.0,
            friction_scale: 1.0,
            payload: None,
            plant: ArmParams::puma560(),
            controllers: CONTROLLERS.iter().map(|s| s.to_string()).collect(),
            faults: Vec::new(),
            vision_faults: Vec::new(),
            figures: true,
            progress: false,
            io: IoSelection::Sim,
        }
    }

    /// The simulated arm's options of every run, whatever the scenario: the seed, the injected
    /// faults and the plant mismatch (inertia and friction scales, payload). They change the
    /// simulated arm only; the controllers' model is the one given to [`run`].
    pub fn sim_options(&self) -> SimOptions {
        SimOptions {
            seed: self.seed,
            inertia_scale: self.inertia_scale,
            friction_scale: self.friction_scale,
            faults: self.faults.clone(),
            payload: self.payload,
            ..SimOptions::default()
        }
    }
}

/// The controllers the experiment runs, the paper's two first.
pub const CONTROLLERS: [&str; 6] = [
    "pd",
    "ct",
    "pd-gravity",
    "ct-full",
    "ct-observer",
    "ct-integral",
];

/// Settings of one experiment.
#[derive(Debug, Clone)]
pub struct ExperimentOptions {
    /// Servo rate (Hz), the paper's 200 by default.
    pub rate_hz: f64,
    /// The knot file (`None`: the paper's Table 2).
    pub knots: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Power-on seed of the simulated arm (the same for every controller).
    pub seed: u64,
    /// Mass and inertia scale of the simulated arm (1.0 nominal).
    pub inertia_scale: f64,
    /// Scale of every joint friction of the simulated arm (1.0 nominal): viscous, Coulomb and
    /// static levels alike ([`SimOptions::friction_scale`]).
    pub friction_scale: f64,
    /// A payload at the flange of the simulated arm, its centre of mass in the flange frame
    /// (`None`: none), that the controllers' model does not know ([`SimOptions::payload`];
    /// `puma experiment --payload KG[@X,Y,Z]` gives a point mass).
    pub payload: Option<Payload>,
    /// The simulated arm's parameter set (`--plant-params`; the controllers' model is the
    /// `model` argument of [`run`]).
    pub plant: ArmParams,
    /// Controllers to run.
    pub controllers: Vec<String>,
    /// Simulator faults injected into every controller's run (times since power-on).
    pub faults: Vec<FaultSpec>,
    /// Vision faults injected into the `visual-servo` scenario (a camera frozen or dropped
    /// out, the target occluded), at seconds of the arm's clock since power-on.
    pub vision_faults: Vec<puma_vision::VisionFault>,
    /// Write figures.
    pub figures: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// The arm each run drives (`--io`): the simulated arm, a Mesa 7I97T, or its emulator with
    /// the simulated arm behind it. The paper's scenario only.
    pub io: IoSelection,
}

/// Metrics of one controller, per joint arrays in SI units.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ControllerMetrics {
    /// RMS tracking error over the dynamic phase (rad).
    pub rms_error_dynamic: [f64; 6],
    /// Largest tracking error over the dynamic phase (rad).
    pub max_error_dynamic: [f64; 6],
    /// RMS tracking error in steady state (rad).
    pub rms_error_steady: [f64; 6],
    /// Peak |torque| over the dynamic phase (N m).
    pub peak_torque: [f64; 6],
    /// RMS torque over the dynamic phase (N m).
    pub rms_torque: [f64; 6],
    /// Deadline misses of the loop during the run.
    pub deadline_misses: u64,
    /// Timing of the loop over the whole run (calibration included).
    pub timing: puma_servo::TimingSummary,
    /// Final servo state of the run ("holding" unless a fault stopped it).
    pub final_state: String,
    /// The fault that ended the run early (`null` if none did).
    pub fault: Option<RunFault>,
}

/// Why a controller's run ended early.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunFault {
    /// Stable name, as the loop logs it (`amplifier-fault`, `emergency-stop`, ...), or
    /// `calibration-failed` / `calibration-refused` when calibration ended without one.
    pub name: String,
    /// What and where, with the value and the limit.
    pub message: String,
    /// Where the run was: `calibration`, `move to start` or `trajectory`.
    pub phase: String,
    /// Simulated time since power-on when the run saw it (s).
    pub t_s: f64,
}

/// Loop time after a fault, so that the log covers what follows it (s).
const AFTER_FAULT_S: f64 = 1.0;
/// Longest a controlled stop (a fault's, at the end of the move to the start) is waited for (s).
const STOP_WAIT_S: f64 = 10.0;

fn is_faulted(state: ServoState) -> bool {
    matches!(state, ServoState::Fault { .. } | ServoState::EmergencyStop)
}

/// The fault of a faulted state: (name, message).
fn state_fault(state: ServoState) -> Option<(String, String)> {
    match state {
        ServoState::Fault { reason } => Some((reason.name().to_string(), reason.to_string())),
        ServoState::EmergencyStop => Some((
            "emergency-stop".to_string(),
            "the emergency stop was pressed".to_string(),
        )),
        _ => None,
    }
}

/// The whole result (`metrics.json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Metrics {
    /// Servo rate (Hz).
    pub rate_hz: f64,
    /// Duration of the trajectory (s).
    pub trajectory_s: f64,
    /// Mass and inertia scale of the simulated arm.
    pub inertia_scale: f64,
    /// Friction scale of the simulated arm.
    pub friction_scale: f64,
    /// The payload at the simulated arm's flange: `{"mass_kg", "com_in_flange_m": [x, y, z],
    /// "inertia_com_kg_m2": [[...], [...], [...]]}` (SI units, flange frame), `null` for none.
    #[serde(serialize_with = "serialize_payload")]
    pub payload: Option<Payload>,
    /// Per controller.
    pub controllers: BTreeMap<String, ControllerMetrics>,
}

/// A payload as `metrics.json` records it (the fields of [`Payload`], matrices by rows).
pub(crate) fn serialize_payload<S: Serializer>(
    payload: &Option<Payload>,
    s: S,
) -> Result<S::Ok, S::Error> {
    #[derive(Serialize)]
    struct Record {
        mass_kg: f64,
        com_in_flange_m: [f64; 3],
        inertia_com_kg_m2: [[f64; 3]; 3],
    }
    payload
        .map(|p| Record {
            mass_kg: p.mass_kg,
            com_in_flange_m: p.com_in_flange_m.into(),
            inertia_com_kg_m2: std::array::from_fn(|r| {
                std::array::from_fn(|c| p.inertia_com_kg_m2[(r, c)])
            }),
        })
        .serialize(s)
}

impl Metrics {
    /// The metrics of an experiment with `options` and a trajectory of `trajectory_s`, before
    /// any controller ran: the settings, the plant's mismatch among them.
    fn for_run(options: &ExperimentOptions, trajectory_s: f64) -> Self {
        Self {
            rate_hz: options.rate_hz,
            trajectory_s,
            inertia_scale: options.inertia_scale,
            friction_scale: options.friction_scale,
            payload: options.payload,
            controllers: BTreeMap::new(),
        }
    }

    /// The controllers whose run faulted.
    pub fn faulted(&self) -> Vec<&str> {
        self.controllers
            .iter()
            .filter(|(_, c)| c.fault.is_some())
            .map(|(n, _)| n.as_str())
            .collect()
    }
}

/// Root-mean of the per-joint values over joints 1-3 (the arm).
pub fn arm_mean(values: &[f64; 6]) -> f64 {
    ((values[0].powi(2) + values[1].powi(2) + values[2].powi(2)) / 3.0).sqrt()
}

/// The figures of the experiment's two windows, accumulated tick by tick as the servo loop
/// accumulates a motion's ([`MotionStats`]): the dynamic phase (t in [0, T]) and the steady
/// state (t in [T + 1, T + 3]), t from the trajectory's start. `None` until the window's first
/// tick.
#[derive(Debug, Clone, Default)]
struct Phases {
    dynamic: Option<MotionStats>,
    steady: Option<MotionStats>,
}

impl Phases {
    /// Adds the loop's last tick, `t_s` after the trajectory's start, to its window (if any).
    fn add(&mut self, t_s: f64, duration_s: f64, tick: &MotionTick, limits: &SafetyLimits) {
        let window = if (0.0..=duration_s).contains(&t_s) {
            &mut self.dynamic
        } else if (duration_s + 1.0..=duration_s + 3.0).contains(&t_s) {
            &mut self.steady
        } else {
            return;
        };
        window
            .get_or_insert_with(|| MotionStats::start(0, tick.t_s))
            .accumulate(tick, limits);
    }
}

fn metrics_of(
    phases: &Phases,
    misses: u64,
    state: ServoState,
    timing: puma_servo::TimingSummary,
    fault: Option<RunFault>,
) -> ControllerMetrics {
    // A window without samples (a run that faulted before or during it) has no figures: NaN,
    // written as null in metrics.json and "-" in metrics.md, never a 0 that reads as perfect.
    let figure = |window: &Option<MotionStats>, f: fn(&MotionStats) -> [f64; 6]| {
        window.as_ref().map_or([f64::NAN; 6], f)
    };
    ControllerMetrics {
        rms_error_dynamic: figure(&phases.dynamic, |m| m.rms_error_rad),
        max_error_dynamic: figure(&phases.dynamic, |m| m.max_error_rad),
        rms_error_steady: figure(&phases.steady, |m| m.rms_error_rad),
        peak_torque: figure(&phases.dynamic, |m| m.peak_torque_nm),
        rms_torque: figure(&phases.dynamic, |m| m.rms_torque_nm),
        deadline_misses: misses,
        timing,
        final_state: state.name().to_string(),
        fault,
    }
}

/// Runs one controller from power-on; returns its series and metrics. A fault (injected or
/// not) ends the run early with the fault in the metrics, not an error.
fn run_controller<C: ControllerSet>(
    model: &Model,
    name: &str,
    trajectory: &PlannedPath,
    options: &ExperimentOptions,
) -> anyhow::Result<(Series, ControllerMetrics)> {
    let controller = C::by_name(name).map_err(|e| anyhow::anyhow!("{e}"))?;
    let loop_io = arm_setup::loop_io(model)?;
    let arm = Arm::open(&options.io, &options.plant, options.sim_options(), &loop_io)
        .with_context(|| format!("controller {name}: the arm"))?;
    let dir = options.out.join(name);
    let config = ServoConfig {
        rate_hz: options.rate_hz,
        log: LogFiles::in_dir(&dir),
        ..ServoConfig::default()
    };
    let mut servo = ServoLoop::new(arm, model.clone(), &loop_io, controller, config)
        .with_context(|| format!("controller {name}: starting the servo loop"))?;
    declare_friction_mismatch(&mut servo, options.friction_scale);
    let duration = trajectory.duration_s();
    let ticks = ((duration + 3.0) * options.rate_hz).round() as usize;
    let mut series = Series {
        t_s: Vec::with_capacity(ticks),
        q_des: Vec::with_capacity(ticks),
        q: Vec::with_capacity(ticks),
        tau: Vec::with_capacity(ticks),
    };

    // Power-on calibration.
    let calibration = servo.calibrate(CalibrationOptions::default());
    let calibrated = servo.state() == ServoState::Holding;
    if calibration.is_err() || !calibrated {
        let (fault_name, message) = match (&calibration, state_fault(servo.state())) {
            (Err(e), Some((n, _))) => (n, e.to_string()),
            (Err(e), None) => ("calibration-failed".to_string(), e.to_string()),
            (Ok(_), Some(f)) => f,
            (Ok(report), None) => (
                "calibration-refused".to_string(),
                report
                    .joints
                    .iter()
                    .enumerate()
                    .filter_map(|(i, j)| match j {
                        // The calibration errors name their joint; others get it here.
                        Some(Err(e)) if e.to_string().starts_with("joint ") => Some(e.to_string()),
                        Some(Err(e)) => Some(format!("joint {}: {e}", i + 1)),
                        _ => None,
                    })
                    .collect::<Vec<_>>()
                    .join("; "),
            ),
        };
        let fault = RunFault {
            name: fault_name,
            message,
            phase: "calibration".into(),
            t_s: servo.status().t_s,
        };
        return finish_run(name, servo, series, Phases::default(), 0, options, fault);
    }
    let mut handle = servo.take_handle().expect("handle");

    // Move to the trajectory's start (READY for Table 2) within half the speed and a quarter of
    // the acceleration limits, and settle.
    let here = JointVector::from(servo.status().q_des);
    let limits = *servo.limits();
    let to_ready = JointMove::within_limits(
        here,
        trajectory.sample(0.0).q,
        &(JointVector::from(limits.max_velocity_rad_s) * 0.5),
        &(JointVector::from(limits.max_acceleration_rad_s2) * 0.25),
        0.5,
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    let settle = to_ready.duration_s() + 1.0;
    send(&mut handle, Command::Move(Box::new(to_ready)))?;
    servo.run_until(settle, |s| is_faulted(s.state()));
    if servo.state() == ServoState::Stopping {
        // A fault's controlled stop: it ends in the fault.
        servo.run_until(STOP_WAIT_S, |s| s.state() != ServoState::Stopping);
    }
    if let Some((fault_name, message)) = state_fault(servo.state()) {
        let fault = RunFault {
            name: fault_name,
            message,
            phase: "move to start".into(),
            t_s: servo.status().t_s,
        };
        handle.collect_garbage();
        return finish_run(name, servo, series, Phases::default(), 0, options, fault);
    }
    if servo.state() != ServoState::Holding {
        bail!("{name}: the move to the start ended in {:?}", servo.state());
    }

    // The trajectory, then the hold; record every tick.
    send(&mut handle, Command::Move(Box::new(trajectory.clone())))?;
    let misses_before = servo.timing().deadline_misses;
    let t0 = servo.status().t_s;
    let mut fault = None;
    let mut phases = Phases::default();
    for _ in 0..ticks {
        servo.run_ticks(1);
        let s = servo.status();
        // The tick after the command starts the trajectory at t = 0.
        let t = s.t_s - t0 - 1.0 / options.rate_hz;
        series.t_s.push(t);
        series.q_des.push(s.q_des);
        series.q.push(s.q);
        series.tau.push(s.tau);
        phases.add(t, duration, &servo.last_tick(), &limits);
        if let Some((fault_name, message)) = state_fault(s.state) {
            fault = Some(RunFault {
                name: fault_name,
                message,
                phase: "trajectory".into(),
                t_s: s.t_s,
            });
            break;
        }
    }
    handle.collect_garbage();
    let misses = servo.timing().deadline_misses - misses_before;
    match fault {
        Some(f) => finish_run(name, servo, series, phases, misses, options, f),
        None => {
            let state = servo.state();
            let (_, log, timing) = servo.finish()?;
            report_dropped(name, &log);
            let timing = timing.summary(options.rate_hz);
            let metrics = metrics_of(&phases, misses, state, timing, None);
            Ok((series, metrics))
        }
    }
}

/// Ends a faulted run: one more second of loop for the log, then the metrics of what ran.
fn finish_run<C: ControllerSet>(
    name: &str,
    mut servo: ServoLoop<Arm, C>,
    series: Series,
    phases: Phases,
    misses: u64,
    options: &ExperimentOptions,
    fault: RunFault,
) -> anyhow::Result<(Series, ControllerMetrics)> {
    servo.run_for(AFTER_FAULT_S);
    let state = servo.state();
    let (_, log, timing) = servo.finish()?;
    report_dropped(name, &log);
    let timing = timing.summary(options.rate_hz);
    let metrics = metrics_of(&phases, misses, state, timing, Some(fault));
    Ok((series, metrics))
}

fn report_dropped(name: &str, log: &puma_servo::LogSummary) {
    if log.dropped > 0 {
        eprintln!(
            "puma experiment: {name}: {} log records dropped",
            log.dropped
        );
    }
}

fn send<C>(handle: &mut puma_servo::ServoHandle<C>, command: Command<C>) -> anyhow::Result<()> {
    handle
        .send(command)
        .map_err(|_| anyhow::anyhow!("servo command queue full"))
}

/// Runs the experiment with every controller of `options.controllers`, each built by name
/// from the set `C` (the crate's controllers: [`puma_control::AnyController`]; with a lab's
/// own: [`puma_control::Extended`]), and writes everything into `options.out`.
pub fn run<C: ControllerSet>(
    model: &Model,
    options: &ExperimentOptions,
) -> anyhow::Result<(Metrics, Vec<PathBuf>)> {
    if !(options.rate_hz.is_finite() && (50.0..=20_000.0).contains(&options.rate_hz)) {
        bail!(
            "--rate {}: must be between 50 and 20000 Hz",
            options.rate_hz
        );
    }
    for name in &options.controllers {
        C::by_name(name).map_err(|e| anyhow::anyhow!("--controllers: {e}"))?;
    }
    let knots = match &options.knots {
        Some(path) => {
            KnotFile::from_path(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => KnotFile::table2(),
    };
    let (planned, trajectory) = plan_path(
        model,
        &knots,
        &PlanOptions::default(),
        1.0 / options.rate_hz,
    )
    .map_err(|e| anyhow::anyhow!("planning: {e}"))?;
    // Validation before any motion.
    let limits = plan_limits(model);
    match &trajectory {
        PlannedPath::Knots(t) => {
            puma_traj::validate::validate(model, t, &limits)
                .map_err(|e| anyhow::anyhow!("validation: {e}"))?;
        }
        PlannedPath::Line(_) => check_sampled(model, &trajectory, &limits).context("validation")?,
    }
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;

    let bar = if options.progress {
        let b = indicatif::ProgressBar::new(options.controllers.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} controllers  {msg}")
                .expect("valid template"),
        );
        Some(b)
    } else {
        None
    };
    let mut runs = Vec::new();
    let mut metrics = Metrics::for_run(options, trajectory.duration_s());
    for name in &options.controllers {
        if let Some(b) = &bar {
            b.set_message(name.clone());
        }
        let (series, m) = run_controller::<C>(model, name, &trajectory, options)?;
        if let Some(f) = &m.fault {
            let line = format!(
                "puma experiment: {name}: {} in {} at {:.3} s: {}",
                f.name, f.phase, f.t_s, f.message
            );
            match &bar {
                Some(b) => b.println(line),
                None => eprintln!("{line}"),
            }
        }
        metrics.controllers.insert(name.clone(), m);
        runs.push(Run {
            controller: name.clone(),
            series,
        });
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let mut files = Vec::new();
    files.push(write_metrics_json(
        &options.out,
        &serde_json::to_value(&metrics)?,
    )?);
    let md_path = options.out.join("metrics.md");
    std::fs::write(&md_path, markdown(&metrics))?;
    files.push(md_path);
    if options.figures {
        let knot_times: Vec<f64> = planned.knots.iter().map(|k| k.t_s).collect();
        files.extend(crate::plots::write_figures(
            &options.out,
            &runs,
            &knot_times,
            knots.interpolation,
        )?);
    }
    Ok((metrics, files))
}

/// The metrics as a Markdown table (errors in mrad, torques in N m).
pub fn markdown(m: &Metrics) -> String {
    let payload = match &m.payload {
        Some(p) => {
            let c = p.com_in_flange_m;
            format!(
                "payload {} kg at ({}, {}, {}) m in the flange frame",
                p.mass_kg, c.x, c.y, c.z
            )
        }
        None => "no payload".to_string(),
    };
    let mut s = format!(
        "# Experiment metrics\n\nServo rate {} Hz; trajectory {:.1} s; simulated arm inertia scale {}, friction scale {}, {payload}.\nErrors in mrad (RMS over joints 1-3 in the last column), torques in N m.\n\n",
        m.rate_hz, m.trajectory_s, m.inertia_scale, m.friction_scale
    );
    s.push_str("| controller | metric | j1 | j2 | j3 | j4 | j5 | j6 | joints 1-3 |\n|---|---|---|---|---|---|---|---|---|\n");
    for (name, c) in &m.controllers {
        let rows: [(&str, &[f64; 6], f64); 5] = [
            ("RMS error, dynamic", &c.rms_error_dynamic, 1e3),
            ("max error, dynamic", &c.max_error_dynamic, 1e3),
            ("RMS error, steady", &c.rms_error_steady, 1e3),
            ("peak torque", &c.peak_torque, 1.0),
            ("RMS torque", &c.rms_torque, 1.0),
        ];
        for (label, v, scale) in rows {
            s.push_str(&format!("| {name} | {label} |"));
            let cell = |x: f64| {
                if x.is_finite() {
                    format!(" {:.3} |", x * scale)
                } else {
                    " - |".to_string()
                }
            };
            for x in v.iter() {
                s.push_str(&cell(*x));
            }
            s.push_str(&cell(arm_mean(v)));
            s.push('\n');
        }
    }
    let faulted: Vec<_> = m
        .controllers
        .iter()
        .filter_map(|(n, c)| c.fault.as_ref().map(|f| (n, f)))
        .collect();
    if !faulted.is_empty() {
        s.push_str("\n## Faults\n\nThese runs ended early; their figures cover what ran.\n\n| controller | phase | t since power-on (s) | fault | message |\n|---|---|---|---|---|\n");
        for (n, f) in faulted {
            s.push_str(&format!(
                "| {n} | {} | {:.3} | {} | {} |\n",
                f.phase, f.t_s, f.name, f.message
            ));
        }
    }
    s.push_str(&format!(
        "\nDeadline misses: {}\n",
        m.controllers
            .iter()
            .map(|(n, c)| format!("{n} {}", c.deadline_misses))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    s
}

/// Tells the supervisor how far the plant's friction is from the model's when the experiment
/// scales it (`--friction-scale S`: `|S - 1|`), as a lab configures it with what its friction
/// identification is worth ([`SafetyLimits::collision_friction_uncertainty`]); the controllers'
/// model is not touched.
pub fn declare_friction_mismatch<
    A: puma_hw::ArmIo + puma_hw::CycleClock,
    C: puma_control::Controller,
>(
    servo: &mut ServoLoop<A, C>,
    friction_scale: f64,
) {
    let mut limits = *servo.limits();
    limits.collision_friction_uncertainty = (friction_scale - 1.0).abs();
    servo.set_limits(limits);
}

/// Writes `metrics` as `metrics.json` in `out`, keeping what another scenario left under
/// `scenarios` there (`puma experiment --scenario force` writes `scenarios.force`).
pub fn write_metrics_json(out: &Path, metrics: &serde_json::Value) -> anyhow::Result<PathBuf> {
    let path = out.join("metrics.json");
    let mut value = metrics.clone();
    if let (Ok(text), Some(object)) = (std::fs::read_to_string(&path), value.as_object_mut()) {
        if let Ok(serde_json::Value::Object(old)) = serde_json::from_str(&text) {
            if let Some(old_scenarios) = old.get("scenarios").and_then(|s| s.as_object()) {
                let scenarios = object
                    .entry("scenarios")
                    .or_insert_with(|| serde_json::Value::Object(Default::default()));
                if let Some(new) = scenarios.as_object_mut() {
                    for (k, v) in old_scenarios {
                        new.entry(k.clone()).or_insert_with(|| v.clone());
                    }
                }
            }
            // The other scenario's own top-level figures stay too.
            for (k, v) in old {
                object.entry(k).or_insert(v);
            }
        }
    }
    std::fs::create_dir_all(out)?;
    std::fs::write(&path, serde_json::to_string_pretty(&value)?)?;
    Ok(path)
}

/// Where the output goes unless `--out` says otherwise.
pub fn default_out() -> PathBuf {
    Path::new("out").join("experiment")
}

/// Validates a sampled (straight-line) path densely: joint limits, speed, acceleration and the
/// model's torque at every millisecond.
fn check_sampled(
    model: &Model,
    path: &PlannedPath,
    limits: &puma_traj::validate::Limits,
) -> anyhow::Result<()> {
    let knot_times: Vec<f64> = match path {
        PlannedPath::Line(t) => t.knot_times_s().to_vec(),
        PlannedPath::Knots(t) => t.knot_times_s().to_vec(),
    };
    puma_traj::validate::validate_trajectory(model, path, &knot_times, limits)
        .map(|_| ())
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The limits a plan must respect: the servo loop supervisor's.
fn plan_limits(model: &Model) -> puma_traj::validate::Limits {
    puma_tasks::planning::plan_limits(model)
}

/// `puma plan`: plans and validates a knot file, prints the knots in joint space and the peaks
/// the model predicts, and writes the desired-trajectory figure into `out`.
pub fn plan_only(model: &Model, file: &Path, out: &Path, json: bool) -> anyhow::Result<bool> {
    let knots =
        KnotFile::from_path(file).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let (planned, path) = plan_path(model, &knots, &PlanOptions::default(), 1e-3)
        .map_err(|e| anyhow::anyhow!("planning: {e}"))?;
    let limits = plan_limits(model);
    // Polynomial plans are validated densely segment by segment; straight lines were checked
    // sample by sample (reach, joint limits, jumps) while planning.
    let validation = match &path {
        PlannedPath::Knots(t) => puma_traj::validate::validate(model, t, &limits)
            .map(Some)
            .map_err(|e| e.to_string()),
        PlannedPath::Line(_) => check_sampled(model, &path, &limits)
            .map(|()| None)
            .map_err(|e| e.to_string()),
    };
    let duration = path.duration_s();
    let n = (duration * 200.0).ceil() as usize + 1;
    let mut series = Series {
        t_s: Vec::with_capacity(n),
        q_des: Vec::with_capacity(n),
        q: Vec::with_capacity(n),
        tau: Vec::with_capacity(n),
    };
    for k in 0..n {
        let t = (k as f64 / 200.0).min(duration);
        let s = path.sample(t);
        series.t_s.push(t);
        series.q_des.push(s.q.into());
        series.q.push(s.q.into());
        series.tau.push(model.rnea(&s.q, &s.qd, &s.qdd).into());
    }
    let knot_times: Vec<f64> = planned.knots.iter().map(|k| k.t_s).collect();
    let files = crate::plots::write_desired_figure(out, &series, &knot_times, knots.interpolation)?;
    let ok = validation.is_ok();
    if json {
        println!(
            "{}",
            serde_json::json!({
                "ok": ok,
                "duration_s": duration,
                "knots": planned.knots.iter().map(|k| serde_json::json!({
                    "t_s": k.t_s,
                    "q": <[f64; 6]>::from(k.q),
                    "qd": <[f64; 6]>::from(k.qd),
                    "config": k.config.to_string(),
                })).collect::<Vec<_>>(),
                "validation": match &validation {
                    Ok(Some(peaks)) => peaks_json(peaks),
                    Ok(None) => serde_json::json!({"checked_while_planning": true}),
                    Err(e) => serde_json::json!({"error": e.to_string()}),
                },
                "figures": files,
            })
        );
    } else {
        println!("{} knots, {:.2} s", planned.knots.len(), duration);
        for k in &planned.knots {
            println!(
                "t = {:6.2} s  {}  q [deg] = {}",
                k.t_s,
                k.config,
                k.q.iter()
                    .map(|v| format!("{:8.3}", v.to_degrees()))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        match &validation {
            Ok(Some(peaks)) => {
                println!("valid within the supervisor's limits; peaks:");
                print!("{}", peaks_table(peaks, &limits));
            }
            Ok(None) => {
                println!("straight lines within the joint, speed, acceleration and torque limits at every millisecond")
            }
            Err(e) => println!("invalid: {e}"),
        }
        for f in &files {
            println!("figure: {}", f.display());
        }
    }
    Ok(ok)
}

fn peaks_json(p: &puma_traj::validate::Peaks) -> serde_json::Value {
    let of = |a: &[puma_traj::validate::Peak; 6]| a.iter().map(|x| x.value).collect::<Vec<_>>();
    serde_json::json!({
        "velocity_rad_s": of(&p.velocity),
        "acceleration_rad_s2": of(&p.acceleration),
        "torque_nm": of(&p.torque),
    })
}

/// The plan's peaks per joint as a table: each quantity's peak, its share of the limit and when.
pub fn peaks_table(p: &puma_traj::validate::Peaks, limits: &puma_traj::validate::Limits) -> String {
    let mut s = format!("{:<28}", "joint");
    for j in 1..=6 {
        s.push_str(&format!("{:>10}", format!("j{j}")));
    }
    s.push('\n');
    let rows: [(&str, &[puma_traj::validate::Peak; 6], &JointVector); 3] = [
        ("velocity (rad/s)", &p.velocity, &limits.max_velocity_rad_s),
        (
            "acceleration (rad/s^2)",
            &p.acceleration,
            &limits.max_acceleration_rad_s2,
        ),
        ("torque (N m)", &p.torque, &limits.max_torque_nm),
    ];
    for (label, peaks, limit) in rows {
        let line = |name: String, cell: &dyn Fn(usize) -> String| {
            let mut l = format!("{name:<28}");
            for j in 0..6 {
                l.push_str(&format!("{:>10}", cell(j)));
            }
            l.push('\n');
            l
        };
        s.push_str(&line(format!("peak {label}"), &|j| {
            format!("{:.3}", peaks[j].value)
        }));
        s.push_str(&line("  % of limit".into(), &|j| {
            format!("{:.1}", 100.0 * peaks[j].value / limit[j])
        }));
        s.push_str(&line("  at t (s)".into(), &|j| {
            format!("{:.3}", peaks[j].t_s)
        }));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn mismatched() -> ExperimentOptions {
        ExperimentOptions {
            inertia_scale: 1.1,
            friction_scale: 1.3,
            payload: Some(Payload {
                mass_kg: 2.0,
                com_in_flange_m: Vector3::new(0.01, -0.02, 0.1),
                inertia_com_kg_m2: Matrix3::zeros(),
            }),
            ..ExperimentOptions::new(std::env::temp_dir().join("puma-experiment-unused"))
        }
    }

    /// The plant mismatch of the options reaches the simulated arm of every run, and only it:
    /// its friction is 1.3 times the reference sheet's and its gravity that of the reference
    /// arm (masses 1.1 times) carrying the payload at its centre of mass.
    #[test]
    fn the_options_reach_the_simulated_arm() {
        let options = mismatched();
        let sim = options.sim_options();
        assert_eq!(sim.friction_scale, 1.3);
        assert_eq!(sim.inertia_scale, 1.1);
        assert_eq!(sim.payload, options.payload);
        assert_eq!(sim.seed, options.seed);
        let arm = arm_setup::simulated_arm(&options.plant, sim).expect("valid options");
        let plant = arm.plant().model();
        let reference = Model::puma560();
        assert!((plant.viscous_friction() - reference.viscous_friction() * 1.3).amax() < 1e-12);
        let (cp, cn) = plant.coulomb_friction();
        let (rp, rn) = reference.coulomb_friction();
        assert!((cp - rp * 1.3).amax() < 1e-12 && (cn - rn * 1.3).amax() < 1e-12);
        let (sp, sn) = plant.static_friction();
        let (rp, rn) = reference.static_friction();
        assert!((sp - rp * 1.3).amax() < 1e-12 && (sn - rn * 1.3).amax() < 1e-12);
        let mut heavy = ArmParams::puma560();
        for j in heavy.joint.iter_mut() {
            j.mass_kg *= 1.1;
            for v in [
                &mut j.inertia_kg_m2.xx,
                &mut j.inertia_kg_m2.yy,
                &mut j.inertia_kg_m2.zz,
                &mut j.inertia_kg_m2.xy,
                &mut j.inertia_kg_m2.yz,
                &mut j.inertia_kg_m2.xz,
            ] {
                *v *= 1.1;
            }
        }
        let mut expected = Model::from_params(heavy).expect("valid");
        expected.set_payload(options.payload);
        let q = puma_model::poses::nominal();
        assert!((plant.gravity(&q) - expected.gravity(&q)).amax() < 1e-9);
        // The nominal options leave the plant nominal.
        let nominal = ExperimentOptions::new(options.out.clone()).sim_options();
        assert_eq!((nominal.friction_scale, nominal.payload), (1.0, None));
    }

    /// `metrics.json` and `metrics.md` record the plant's mismatch next to the inertia scale.
    #[test]
    fn the_metrics_record_the_plant() {
        let metrics = Metrics::for_run(&mismatched(), 11.0);
        let json: serde_json::Value =
            serde_json::from_str(&serde_json::to_string(&metrics).unwrap()).unwrap();
        assert_eq!(json["inertia_scale"], 1.1);
        assert_eq!(json["friction_scale"], 1.3);
        assert_eq!(json["payload"]["mass_kg"], 2.0);
        assert_eq!(
            json["payload"]["com_in_flange_m"],
            serde_json::json!([0.01, -0.02, 0.1])
        );
        assert_eq!(json["payload"]["inertia_com_kg_m2"][2][2], 0.0);
        let md = markdown(&metrics);
        assert!(
            md.contains("friction scale 1.3, payload 2 kg at (0.01, -0.02, 0.1) m"),
            "{md}"
        );
        let nominal = Metrics::for_run(&ExperimentOptions::new(PathBuf::from("out")), 11.0);
        let json = serde_json::to_value(&nominal).unwrap();
        assert_eq!(json["friction_scale"], 1.0);
        assert!(json["payload"].is_null());
        assert!(markdown(&nominal).contains("friction scale 1, no payload"));
    }
}
