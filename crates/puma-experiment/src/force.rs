//! `puma experiment --scenario force`: force control end to end on the simulated arm, with the
//! probe on its wrist sensor, through the task layer as a lab would script it.
//!
//! For each controller ([`FORCE_CONTROLLERS`]: impedance only, and hybrid position/force) and
//! each surface ([`Surface::ALL`]: the rubber pad, k = 2e4 N/m, and the bare table, 2e5 N/m),
//! from power-on: `calibrate` (the probe 150 mm above the slide's start), `tare`,
//! `identify-tool` (its load applied and tared again), a move to 30 mm above the start, the
//! run's controller, `guarded-move` at 20 mm/s until 2 N, `press` at 10 N for 1 s, `slide`
//! 0.20 m along x at 50 mm/s (the tip from x = 0.45 to 0.65 m at y = -0.15 m) keeping 10 N
//! with the orientation held, `press` for 1 s more (the hold), `retract` 30 mm. Each run logs
//! every tick (`<controller>-<surface>/run.mcap`, `run.csv`; the wrench is in the tick log),
//! and the figures are drawn from those logs.
//!
//! The figures of a run ([`ForceRun`]) are the loop's own per-tick contact figures, as the
//! tasks return them: the impact peak of the approach, and over the slide the RMS and largest
//! force error, the time out of contact after contact was made, the tool point's RMS error in
//! the motion directions. The loop runs at 1 kHz (the wrist sensor's rate), whatever the paper
//! scenario's `--rate`. The plant is the reference sheet's (friction with stiction, current
//! lag, wrist backlash, sensor noise and drift), changed only by `--friction-scale` and
//! `--payload`, never the controllers' model; the targets of the issue this scenario answers
//! (hybrid: RMS <= 1 N on the pad, <= 2 N hard; max <= 7 / 15 N; impact <= 10 / 30 N;
//! tangential <= 1 mm RMS) are reported next to what was measured in the README.

use std::path::PathBuf;

use anyhow::Context as _;
use puma_control::AnyController;
use puma_model::{tool_down_at, JointVector, Model, Tool};
use puma_servo::log::{read_mcap, LogTable};
use puma_servo::{ContactStats, LogFiles, ServoConfig, ServoLoop};
use puma_sim::{Pacing, Scene};
use serde::Serialize;

use crate::experiment::{declare_friction_mismatch, write_metrics_json, ExperimentOptions};
use crate::plots::{write_force_figures, ForceSeries};
use crate::session::{TaskFailure, TaskSession};
use crate::setup as arm_setup;

/// The controllers the force scenario compares.
pub const FORCE_CONTROLLERS: [&str; 2] = ["impedance", "hybrid"];

/// The slide: from x = 0.45 to 0.65 m at y = -0.15 m (base frame).
const SLIDE_START_XY_M: [f64; 2] = [0.45, -0.15];
const SLIDE_LENGTH_M: f64 = 0.20;
const SLIDE_SPEED_M_S: f64 = 0.05;
const APPROACH_SPEED_M_S: f64 = 0.02;
const CONTACT_THRESHOLD_N: f64 = 2.0;
const SET_POINT_N: f64 = 10.0;
/// The calibration turns each joint up to a motor revolution to find its index pulse (joint 3:
/// some 50 mm at the tip): it runs 150 mm clear of the surface.
const CALIBRATION_HEIGHT_M: f64 = 0.15;
/// Where the approach starts, above the surface (m).
const APPROACH_HEIGHT_M: f64 = 0.03;
/// The loop's rate (Hz): the wrist sensor's.
const RATE_HZ: f64 = 1000.0;

/// A surface of the force scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Surface {
    /// `pad` or `hard`.
    pub name: &'static str,
    /// Height of its top in the base frame (m).
    pub top_m: f64,
    /// Its contact stiffness (N/m).
    pub stiffness_n_per_m: f64,
}

impl Surface {
    /// The rubber pad on the table, and the bare table.
    pub const ALL: [Surface; 2] = [
        Surface {
            name: "pad",
            top_m: 0.382,
            stiffness_n_per_m: 2e4,
        },
        Surface {
            name: "hard",
            top_m: 0.372,
            stiffness_n_per_m: 2e5,
        },
    ];

    /// The scene with this surface (the built-in table, with the pad on it for `pad`).
    pub fn scene(&self) -> Scene {
        match self.name {
            "pad" => Scene::pad(),
            _ => Scene::table(),
        }
    }
}

/// One run's figures, as `--json` prints them and `metrics.json` keeps them under
/// `scenarios.force.runs`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceRun {
    /// `impedance` or `hybrid`.
    pub controller: String,
    /// `pad` or `hard`.
    pub surface: String,
    /// The surface's contact stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Largest normal force of the guarded approach at 20 mm/s, the impact (N).
    pub impact_peak_n: Option<f64>,
    /// RMS force error over the slide (N).
    pub force_rms_error_n: Option<f64>,
    /// Largest force error over the slide (N).
    pub force_max_error_n: Option<f64>,
    /// Time out of contact during the slide after contact was made (s).
    pub contact_lost_s: Option<f64>,
    /// RMS error of the tool point in the motion directions over the slide (mm).
    pub position_rms_error_mm: Option<f64>,
    /// The servo state when the run ended (`holding` unless something stopped it).
    pub final_state: String,
    /// Losses of contact during the slide.
    pub contact_losses: Option<u64>,
    /// The mean normal force over the hold after the slide (the set-point is 10 N).
    pub hold_force_n: Option<f64>,
    /// Where the approach touched (base frame, m).
    pub contact_point_m: Option<[f64; 3]>,
    /// The largest joint torques over the slide (N m).
    pub slide_peak_torque_nm: Option<[f64; 6]>,
    /// What `identify-tool` found: the carried mass (kg) and its centre of mass in the
    /// sensor's frame (m).
    pub identified_mass_kg: Option<f64>,
    /// See `identified_mass_kg`.
    pub identified_com_m: Option<[f64; 3]>,
    /// The first task that failed, and why (`null` when every task succeeded).
    pub failed_task: Option<String>,
    /// Its error.
    pub error: Option<String>,
}

/// The force scenario's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceMetrics {
    /// `force`.
    pub scenario: &'static str,
    /// The loop's rate (Hz).
    pub rate_hz: f64,
    /// Friction scale of the simulated arm.
    pub friction_scale: f64,
    /// The payload at the simulated arm's flange, beyond the probe.
    #[serde(serialize_with = "crate::experiment::serialize_payload")]
    pub payload: Option<puma_model::Payload>,
    /// Every run, impedance then hybrid, pad then hard.
    pub runs: Vec<ForceRun>,
}

impl ForceMetrics {
    /// The runs that did not end holding, or whose tasks failed.
    pub fn failed(&self) -> Vec<String> {
        self.runs
            .iter()
            .filter(|r| r.final_state != "holding" || r.failed_task.is_some())
            .map(|r| format!("{}-{}", r.controller, r.surface))
            .collect()
    }
}

/// The probe pointing down with its tip's centre at `(x, y, z)`: the in-limit solution nearest
/// `near`.
fn probe_down_at(
    model: &Model,
    x: f64,
    y: f64,
    z: f64,
    near: &JointVector,
) -> anyhow::Result<JointVector> {
    model
        .ik_nearest(&tool_down_at([x, y, z]), near)
        .map(|s| s.q)
        .map_err(|e| anyhow::anyhow!("the probe cannot point down at ({x}, {y}, {z}): {e}"))
}

/// What the task sequence of one run returned.
#[derive(Default)]
struct Outcomes {
    identified: Option<puma_tasks::identification::ToolIdentification>,
    approach: Option<ContactStats>,
    slide: Option<ContactStats>,
    hold: Option<ContactStats>,
}

/// The sequence of one run, up to the first failure.
fn sequence(
    session: &TaskSession,
    model: &Model,
    controller: &str,
    surface: &Surface,
    out: &mut Outcomes,
) -> Result<(), TaskFailure> {
    let v = |body: &str| -> serde_json::Value { serde_json::from_str(body).expect("literal JSON") };
    session.must("calibrate", v(r#"{"version":1}"#))?;
    session.must("tare", v(r#"{"version":1}"#))?;
    let id = session.must("identify-tool", v(r#"{"version":1}"#))?;
    out.identified = id.tool;
    let here = JointVector::from(session.link.state().q_des_rad);
    let [x, y] = SLIDE_START_XY_M;
    let tip_radius_m = model.mounted_tool().map_or(0.0, |t| t.tip_radius_m);
    let start = probe_down_at(
        model,
        x,
        y,
        surface.top_m + tip_radius_m + APPROACH_HEIGHT_M,
        &here,
    )
    .map_err(|e| TaskFailure {
        task: "move".to_string(),
        why: e.to_string(),
    })?;
    let q: [f64; 6] = start.into();
    session.must(
        "move",
        serde_json::json!({"version": 1, "joint_rad": q, "speed_fraction": 0.3}),
    )?;
    session.must(
        "controller",
        serde_json::json!({"version": 1, "name": controller}),
    )?;
    let approach = session.must(
        "guarded-move",
        serde_json::json!({
            "version": 1,
            "speed_m_s": APPROACH_SPEED_M_S,
            "force_threshold_n": CONTACT_THRESHOLD_N,
            "max_distance_m": 2.0 * APPROACH_HEIGHT_M,
        }),
    )?;
    out.approach = approach.contact;
    session.must(
        "press",
        serde_json::json!({"version": 1, "force_n": SET_POINT_N, "duration_s": 1.0}),
    )?;
    let slide = session.must(
        "slide",
        serde_json::json!({
            "version": 1,
            "displacement_m": [SLIDE_LENGTH_M, 0.0, 0.0],
            "speed_m_s": SLIDE_SPEED_M_S,
        }),
    );
    // A slide that lost the surface still has its figures: keep them before its failure.
    if let Ok(o) = &slide {
        out.slide = o.contact;
    }
    slide?;
    let hold = session.must(
        "press",
        serde_json::json!({"version": 1, "force_n": SET_POINT_N, "duration_s": 1.0}),
    )?;
    out.hold = hold.contact;
    session.must("retract", v(r#"{"version":1,"distance_m":0.03}"#))?;
    Ok(())
}

/// One run from power-on; its figures and the path of its tick log.
fn run_one(
    model: &Model,
    options: &ExperimentOptions,
    controller: &str,
    surface: &Surface,
) -> anyhow::Result<(ForceRun, PathBuf)> {
    let dir = options.out.join(format!("{controller}-{}", surface.name));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let [x, y] = SLIDE_START_XY_M;
    let tip_radius_m = model.mounted_tool().map_or(0.0, |t| t.tip_radius_m);
    let power_on = probe_down_at(
        model,
        x,
        y,
        surface.top_m + tip_radius_m + CALIBRATION_HEIGHT_M,
        // An elbow-up posture over the table.
        &JointVector::new(0.0, 0.8, 3.0, 0.0, 0.6, 0.0),
    )?;
    let arm = arm_setup::simulated_arm(
        &options.plant,
        puma_sim::SimOptions {
            pacing: Pacing::AsFastAsPossible,
            initial_q: Some(power_on),
            tool: Some(Tool::probe()),
            scene: surface.scene(),
            ..options.sim_options()
        },
    )?;
    let config = ServoConfig {
        rate_hz: RATE_HZ,
        log: LogFiles::in_dir(&dir),
        ..ServoConfig::default()
    };
    // Calibration and the tool's identification under the full computed torque; the run's
    // controller from the approach on.
    let start_with = AnyController::by_name("ct-full").map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut servo = ServoLoop::new(
        arm,
        model.clone(),
        &arm_setup::loop_io(model)?,
        start_with,
        config,
    )
    .with_context(|| format!("{controller} on the {}: starting the loop", surface.name))?;
    declare_friction_mismatch(&mut servo, options.friction_scale);
    let session = TaskSession::spawn(servo, model, None)
        .with_context(|| format!("{controller} on the {}", surface.name))?;
    let mut outcomes = Outcomes::default();
    let result = sequence(&session, model, controller, surface, &mut outcomes);
    let final_state = session.state();
    session
        .shutdown()
        .with_context(|| format!("{controller} on the {}", surface.name))?;
    let (failed_task, error) = match result {
        Ok(()) => (None, None),
        Err(failure) => (Some(failure.task), Some(failure.why)),
    };
    let slide = outcomes.slide;
    let run = ForceRun {
        controller: controller.to_string(),
        surface: surface.name.to_string(),
        stiffness_n_per_m: surface.stiffness_n_per_m,
        impact_peak_n: outcomes.approach.map(|c| c.peak_force_n),
        force_rms_error_n: slide.map(|c| c.force_rms_error_n),
        force_max_error_n: slide.map(|c| c.force_max_error_n),
        contact_lost_s: slide.map(|c| c.contact_lost_s),
        position_rms_error_mm: slide.map(|c| c.position_rms_error_m * 1e3),
        final_state,
        contact_losses: slide.map(|c| c.contact_losses),
        hold_force_n: outcomes.hold.map(|c| c.normal_force_filtered_n),
        contact_point_m: outcomes.approach.and_then(|c| c.contact_point_m),
        slide_peak_torque_nm: slide.map(|c| c.peak_torque_nm),
        identified_mass_kg: outcomes.identified.map(|t| t.found.mass_kg),
        identified_com_m: outcomes.identified.map(|t| t.found.com_in_sensor_m),
        failed_task,
        error,
    };
    Ok((run, dir.join("run.mcap")))
}

/// The figures' series of one run from its tick log: from the approach's start (the first
/// tick of the run's controller), the normal force, the set-point while force-controlled, the
/// tool point's horizontal error while sliding, the joint torques.
fn series_of(
    model: &Model,
    log: &LogTable,
    label: &str,
    controller: &str,
) -> anyhow::Result<ForceSeries> {
    let col = |name: &str| log.column(name);
    let (t, c, fz, fc, state) = (
        col("t_s")?,
        col("controller")?,
        col("wrench_applied3")?,
        col("force_controlled")?,
        col("state")?,
    );
    let q_des: Vec<usize> = (1..=6)
        .map(|j| col(&format!("q_des{j}")))
        .collect::<Result<_, _>>()?;
    let q: Vec<usize> = (1..=6)
        .map(|j| col(&format!("q{j}")))
        .collect::<Result<_, _>>()?;
    let tau: Vec<usize> = (1..=6)
        .map(|j| col(&format!("tau{j}")))
        .collect::<Result<_, _>>()?;
    let number = |cell: &puma_servo::log::columns::Cell| cell.as_f64().unwrap_or(f64::NAN);
    let text = |cell: &puma_servo::log::columns::Cell| cell.to_string();
    let mut s = ForceSeries {
        label: label.to_string(),
        ..ForceSeries::default()
    };
    let mut t0 = None;
    for row in &log.rows {
        if t0.is_none() {
            if text(&row[c]) != controller {
                continue;
            }
            t0 = Some(number(&row[t]));
        }
        let time = number(&row[t]) - t0.unwrap_or(0.0);
        let force_controlled = matches!(row[fc], puma_servo::log::columns::Cell::Bool(true));
        s.t_s.push(time);
        s.normal_n.push(-number(&row[fz]));
        s.set_point_n.push(if force_controlled {
            SET_POINT_N
        } else {
            f64::NAN
        });
        let sliding = force_controlled && text(&row[state]) == "moving";
        s.tangential_error_mm.push(if sliding {
            let qd: [f64; 6] = std::array::from_fn(|j| number(&row[q_des[j]]));
            let qm: [f64; 6] = std::array::from_fn(|j| number(&row[q[j]]));
            let e = model.fk(&JointVector::from(qd)).translation.vector
                - model.fk(&JointVector::from(qm)).translation.vector;
            1e3 * (e.x * e.x + e.y * e.y).sqrt()
        } else {
            f64::NAN
        });
        s.tau.push(std::array::from_fn(|j| number(&row[tau[j]])));
    }
    Ok(s)
}

/// Runs the force scenario; writes `metrics.json` (`scenarios.force`, merged with what the
/// paper scenario left there), `force.md` and the figures into `options.out`; returns the
/// metrics and the files written. A run whose task fails is reported with its failure, the
/// others still run.
pub fn run(
    model: &Model,
    options: &ExperimentOptions,
) -> anyhow::Result<(ForceMetrics, Vec<PathBuf>)> {
    let mut tooled = model.clone();
    tooled.mount_tool(&Tool::probe());
    let mut runs = Vec::new();
    let mut logs = Vec::new();
    for controller in FORCE_CONTROLLERS {
        for surface in &Surface::ALL {
            let (run, log) = run_one(&tooled, options, controller, surface)?;
            logs.push((format!("{controller}, {}", surface.name), controller, log));
            runs.push(run);
        }
    }
    let metrics = ForceMetrics {
        scenario: "force",
        rate_hz: RATE_HZ,
        friction_scale: options.friction_scale,
        payload: options.payload,
        runs,
    };
    let mut files = Vec::new();
    let value = serde_json::to_value(&metrics)?;
    files.push(write_metrics_json(
        &options.out,
        &serde_json::json!({ "scenarios": { "force": value } }),
    )?);
    let md = options.out.join("force.md");
    std::fs::write(&md, markdown(&metrics))?;
    files.push(md);
    if options.figures {
        let mut series = Vec::new();
        for (label, controller, log) in &logs {
            let table = read_mcap(log).with_context(|| format!("reading {}", log.display()))?;
            series.push(series_of(&tooled, &table, label, controller)?);
        }
        files.extend(write_force_figures(&options.out, &series, SET_POINT_N)?);
    }
    Ok((metrics, files))
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The runs as a Markdown table.
pub fn markdown(m: &ForceMetrics) -> String {
    let mut s = format!(
        "Force scenario at {} Hz, friction x{}, payload {}\n\n\
         | controller | surface | impact (N) | force RMS error (N) | max error (N) | contact lost (s) | tangential RMS (mm) | hold force (N) | final state |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        m.rate_hz,
        m.friction_scale,
        m.payload.map_or("none".into(), |p| format!("{} kg", p.mass_kg)),
    );
    for r in &m.runs {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {}{} |\n",
            r.controller,
            r.surface,
            cell(r.impact_peak_n, 1),
            cell(r.force_rms_error_n, 2),
            cell(r.force_max_error_n, 1),
            cell(r.contact_lost_s, 3),
            cell(r.position_rms_error_mm, 2),
            cell(r.hold_force_n, 1),
            r.final_state,
            r.failed_task.as_ref().map_or(String::new(), |t| format!(
                " ({t} failed: {})",
                r.error.as_deref().unwrap_or("")
            )),
        ));
    }
    s
}
