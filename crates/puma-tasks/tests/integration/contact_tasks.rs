//! The contact tasks end to end on the simulated arm with the probe over the rubber pad,
//! through the executor and the local link: identify-tool, guarded-move, press, slide and
//! retract with hybrid control; each task's figures checked against the tick log the loop
//! wrote (an independent computation over the logged wrench and angles), the physics against
//! the plant's own contact force; and the refusals.

#![allow(clippy::needless_range_loop)]

use std::path::Path;
use std::sync::Arc;

use puma_control::AnyController;
use puma_hw::IoConfig;
use puma_model::{tool_down_at, JointVector, Model, Tool};
use puma_servo::log::{read_mcap, LogTable};
use puma_servo::{
    LogFiles, ServoConfig, ServoLoop, ServoThread, ThreadOptions, CONTACT_THRESHOLD_N,
};
use puma_sim::{Pacing, Scene, SimOptions, SimulatedArm};
use puma_tasks::{parse_task, LocalArm, TaskExecutor, TaskOutcome};

const PAD_TOP_M: f64 = 0.382;
const TIP_RADIUS_M: f64 = 0.005;

fn tooled_model() -> Model {
    let mut model = Model::puma560();
    model.mount_tool(&Tool::probe());
    model
}

fn probe_down_at(model: &Model, x: f64, y: f64, z: f64) -> JointVector {
    let guess = JointVector::new(0.0, 0.8, 3.0, 0.0, 0.6, 0.0);
    model
        .ik_nearest(&tool_down_at([x, y, z]), &guess)
        .expect("reachable")
        .q
}

fn run(ex: &TaskExecutor, name: &str, body: &str) -> TaskOutcome {
    let request = parse_task(name, body.as_bytes()).unwrap_or_else(|e| panic!("{name}: {e}"));
    ex.run(request)
}

/// An executor on the simulated arm holding the probe 60 mm above the pad (after calibration),
/// logging into `dir`.
fn over_the_pad(dir: &Path) -> (TaskExecutor, Arc<LocalArm>) {
    let model = tooled_model();
    let q0 = probe_down_at(&model, 0.45, -0.15, PAD_TOP_M + TIP_RADIUS_M + 0.15);
    let arm = SimulatedArm::new(SimOptions {
        seed: 3,
        pacing: Pacing::AsFastAsPossible,
        initial_q: Some(q0),
        tool: Some(Tool::probe()),
        scene: Scene::pad(),
        ..SimOptions::default()
    });
    let config = ServoConfig {
        log: LogFiles::in_dir(dir),
        ..ServoConfig::default()
    };
    let servo = ServoLoop::new(
        arm,
        model.clone(),
        &IoConfig::puma560(),
        AnyController::by_name("hybrid").unwrap(),
        config,
    )
    .unwrap();
    let (thread, handle, status) = ServoThread::spawn(servo, ThreadOptions::default()).unwrap();
    let link = Arc::new(LocalArm::new(thread, handle, status));
    let ex = TaskExecutor::spawn(Box::new(link.clone()), model).unwrap();
    (ex, link)
}

/// The figures of the ticks in `[from_s, to_s]` recomputed from the log: RMS and largest
/// error of the applied force on base z against `-set_point_n`, time in contact.
fn logged_force_figures(
    log: &LogTable,
    from_s: f64,
    to_s: f64,
    set_point_n: f64,
) -> (f64, f64, f64, u64) {
    let t = log.column("t_s").unwrap();
    let fz = log.column("wrench_applied3").unwrap();
    let contact = log.column("in_contact").unwrap();
    let (mut n, mut sum_sq, mut max_err, mut in_contact) = (0u64, 0.0, 0.0f64, 0u64);
    for row in &log.rows {
        // Half a tick either side picks the phase's ticks whatever the rounding of their times.
        let time = row[t].as_f64().unwrap();
        if time < from_s - 4e-4 || time > to_s + 4e-4 {
            continue;
        }
        let err = (set_point_n + row[fz].as_f64().unwrap()).abs();
        n += 1;
        sum_sq += err * err;
        max_err = max_err.max(err);
        if matches!(row[contact], puma_servo::log::columns::Cell::Bool(true)) {
            in_contact += 1;
        }
    }
    (
        (sum_sq / n as f64).sqrt(),
        max_err,
        in_contact as f64 * 1e-3,
        n,
    )
}

#[test]
fn identify_approach_press_slide_and_retract_on_the_pad() {
    let dir = std::env::temp_dir().join(format!("openpuma-contact-tasks-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (ex, link) = over_the_pad(&dir);
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let tare = run(&ex, "tare", r#"{"version":1}"#);
    assert!(tare.ok, "{tare:?}");

    // The tool's load from six wrist poses against the probe's file: 0.5 kg rod, its centre
    // of mass on the sensor's axis.
    let id = run(&ex, "identify-tool", r#"{"version":1}"#);
    assert!(id.ok, "{id:?}");
    let tool = id.tool.unwrap();
    let file_mass = tool.file_mass_kg.unwrap();
    let file_com = tool.file_com_in_sensor_m.unwrap();
    eprintln!("identify-tool: {:?}", tool);
    assert!((tool.found.mass_kg - file_mass).abs() < 0.02, "{tool:?}");
    for k in 0..3 {
        assert!(
            (tool.found.com_in_sensor_m[k] - file_com[k]).abs() < 0.005,
            "{tool:?}"
        );
    }
    assert!(tool.applied && tool.tare.is_some());
    assert!(tool.found.residual_force_rms_n < 0.3, "{tool:?}");

    // Down to the pad at 20 mm/s, 2 N.
    let approach = run(
        &ex,
        "guarded-move",
        r#"{"version":1,"speed_m_s":0.02,"force_threshold_n":2,"max_distance_m":0.2}"#,
    );
    assert!(approach.ok, "{approach:?}");
    let touch = approach.contact.unwrap();
    eprintln!("guarded-move: {touch:?}");
    let z = touch.contact_point_m.unwrap()[2];
    assert!(
        (z - (PAD_TOP_M + TIP_RADIUS_M)).abs() < 1e-3,
        "contact at {z}"
    );
    assert!(
        touch.peak_force_n > 2.0 && touch.peak_force_n <= 10.0,
        "{touch:?}"
    );

    let press = run(
        &ex,
        "press",
        r#"{"version":1,"force_n":10,"duration_s":1.5}"#,
    );
    assert!(press.ok, "{press:?}");
    let pressed = press.contact.unwrap();
    eprintln!("press: {pressed:?}");
    assert!((pressed.normal_force_n - 10.0).abs() < 1.5, "{pressed:?}");
    assert!(
        link.state().force_controlled,
        "the target stays for the slide"
    );

    let slide = run(
        &ex,
        "slide",
        r#"{"version":1,"displacement_m":[0.1,0,0],"speed_m_s":0.05}"#,
    );
    assert!(slide.ok, "{slide:?}");
    let slid = slide.contact.unwrap();
    eprintln!("slide: {slid:?}");
    // Regulated through the slide, the joints' stiction at its start the largest error (the
    // 0.1 m slide here is half the experiment's, its start weighs twice as much in the RMS):
    // no contact loss, tangential tracking within 1 mm RMS.
    assert!(slid.force_rms_error_n <= 2.0, "{slid:?}");
    assert!(slid.force_max_error_n <= 10.0, "{slid:?}");
    assert_eq!(slid.contact_losses, 0, "{slid:?}");
    assert!(slid.position_rms_error_m <= 1e-3, "{slid:?}");
    let moved = slide.evaluation.unwrap();
    assert!(
        moved.success && moved.final_position_error_m < 2e-3,
        "{moved:?}"
    );

    let retract = run(&ex, "retract", r#"{"version":1,"distance_m":0.03}"#);
    assert!(retract.ok, "{retract:?}");
    let s = link.state();
    assert!(!s.force_controlled);
    assert!(
        -s.wrench.unwrap().applied_base[2] < CONTACT_THRESHOLD_N,
        "lifted off"
    );

    // Each figure against the tick log (its wrench columns are rounded to f32: 1e-7 relative).
    ex.shutdown();
    link.shutdown().unwrap();
    let log = read_mcap(&dir.join("run.mcap")).unwrap();
    let (rms, max, in_contact_s, ticks) =
        logged_force_figures(&log, slid.start_t_s, slid.start_t_s + slid.duration_s, 10.0);
    assert_eq!(ticks, slid.ticks, "the slide's ticks");
    assert!(
        (rms - slid.force_rms_error_n).abs() < 1e-5,
        "{rms} vs {slid:?}"
    );
    assert!(
        (max - slid.force_max_error_n).abs() < 1e-5,
        "{max} vs {slid:?}"
    );
    assert!((in_contact_s - slid.in_contact_s).abs() < 1e-6);
    // The press's figures too.
    let (rms, max, _, ticks) = logged_force_figures(
        &log,
        pressed.start_t_s,
        pressed.start_t_s + pressed.duration_s,
        10.0,
    );
    assert_eq!(ticks, pressed.ticks, "the press's ticks");
    assert!(
        (rms - pressed.force_rms_error_n).abs() < 1e-5,
        "{rms} vs {pressed:?}"
    );
    assert!(
        (max - pressed.force_max_error_n).abs() < 1e-5,
        "{max} vs {pressed:?}"
    );
    // The approach's impact peak is the largest logged force over its phase.
    let (_, peak_err, _, _) = logged_force_figures(
        &log,
        touch.start_t_s,
        touch.start_t_s + touch.duration_s,
        0.0,
    );
    assert!(
        (peak_err - touch.peak_force_n).abs() < 1e-5,
        "{peak_err} vs {touch:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn contact_tasks_refuse_what_they_cannot_do() {
    let dir =
        std::env::temp_dir().join(format!("openpuma-contact-refusals-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (ex, link) = over_the_pad(&dir);
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    // Untared: the loop refuses the guard.
    let g = run(
        &ex,
        "guarded-move",
        r#"{"version":1,"max_distance_m":0.01}"#,
    );
    assert!(
        !g.ok && g.error.as_ref().unwrap().message.contains("tare"),
        "{g:?}"
    );
    assert!(run(&ex, "tare", r#"{"version":1}"#).ok);
    // In the air: nothing to press, nothing to slide with.
    let p = run(&ex, "press", r#"{"version":1}"#);
    assert!(!p.ok && p.error.unwrap().message.contains("not in contact"));
    let s = run(&ex, "slide", r#"{"version":1,"displacement_m":[0.05,0,0]}"#);
    assert!(!s.ok && s.error.unwrap().message.contains("press"));
    // A short approach that meets nothing says so, and the arm holds.
    let g = run(
        &ex,
        "guarded-move",
        r#"{"version":1,"max_distance_m":0.01}"#,
    );
    let e = g.error.unwrap();
    assert!(!g.ok && e.message.contains("no contact"), "{e:?}");
    assert_eq!(link.state().state, "holding");
    // Bad input is named.
    for (task, body, field) in [
        (
            "guarded-move",
            r#"{"version":1,"direction":[0,0,0]}"#,
            "direction",
        ),
        (
            "guarded-move",
            r#"{"version":1,"speed_m_s":0.5}"#,
            "speed_m_s",
        ),
        ("press", r#"{"version":1,"force_n":100}"#, "force_n"),
        ("slide", r#"{"version":1}"#, "body"),
        (
            "slide",
            r#"{"version":1,"displacement_m":[0,0,0]}"#,
            "displacement_m",
        ),
        ("retract", r#"{"version":1,"distance_m":2}"#, "distance_m"),
        ("identify-tool", r#"{"version":1,"tilt_rad":3}"#, "tilt_rad"),
        ("identify-tool", r#"{"version":1,"samples":1}"#, "samples"),
    ] {
        let e = parse_task(task, body.as_bytes()).unwrap_err();
        assert_eq!(e.field.as_deref(), Some(field), "{task} {body}: {e:?}");
    }
    ex.shutdown();
    link.shutdown().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
