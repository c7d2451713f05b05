//! The primitive tasks end to end on the simulated arm, through the executor and the local
//! link: calibrate, home, plan and follow Table 2 with both paper controllers, moves, cancel
//! and pre-emption, and the refusals.

#![allow(clippy::needless_range_loop)]

use puma_control::AnyController;
use puma_hw::IoConfig;
use puma_model::{JointVector, Model};
use puma_servo::{ServoConfig, ServoLoop, ServoThread, ThreadOptions};
use puma_sim::{Pacing, SimOptions, SimulatedArm};
use puma_tasks::{parse_task, LocalArm, TaskExecutor, TaskOutcome};

fn executor(pacing: Pacing) -> TaskExecutor {
    executor_with_faults(pacing, Vec::new()).0
}

/// An executor on a simulated arm with `faults` injected, and the arm's link (for its state).
fn executor_with_faults(
    pacing: Pacing,
    faults: Vec<puma_sim::FaultSpec>,
) -> (TaskExecutor, std::sync::Arc<LocalArm>) {
    let link = local_arm(pacing, faults);
    let ex = TaskExecutor::spawn(Box::new(link.clone()), Model::puma560()).unwrap();
    (ex, link)
}

/// The servo loop of the tests on a simulated arm (seed 7) with `faults`, on its own thread.
fn local_arm(pacing: Pacing, faults: Vec<puma_sim::FaultSpec>) -> std::sync::Arc<LocalArm> {
    let arm = SimulatedArm::new(SimOptions {
        seed: 7,
        pacing,
        faults,
        ..SimOptions::default()
    });
    let servo = ServoLoop::new(
        arm,
        Model::puma560(),
        &IoConfig::puma560(),
        AnyController::by_name("pd").unwrap(),
        ServoConfig::default(),
    )
    .unwrap();
    let (thread, handle, status) = ServoThread::spawn(servo, ThreadOptions::default()).unwrap();
    std::sync::Arc::new(LocalArm::new(thread, handle, status))
}

fn run(ex: &TaskExecutor, name: &str, body: &str) -> TaskOutcome {
    let request = parse_task(name, body.as_bytes()).unwrap_or_else(|e| panic!("{name}: {e}"));
    ex.run(request)
}

#[test]
fn table2_with_both_paper_controllers_returns_evaluations_that_show_the_papers_result() {
    let ex = executor(Pacing::AsFastAsPossible);
    let cal = run(&ex, "calibrate", r#"{"version":1}"#);
    assert!(cal.ok, "{cal:?}");
    let joints = cal.calibration.unwrap().joints;
    assert_eq!(joints.len(), 6);
    assert!(joints.iter().all(|j| j.is_ok()));
    let again = run(&ex, "calibrate", r#"{"version":1}"#);
    assert!(again.ok && again.calibration.unwrap().already_calibrated);

    let home = run(&ex, "home", r#"{"version":1,"pose":"ready"}"#);
    assert!(home.ok, "{home:?}");
    let e = home.evaluation.unwrap();
    assert!(e.success);
    // Ready reached: the final joint error is the stiction-limited steady state of the PD.
    assert!(e.final_error_rad.iter().all(|v| v.abs() < 0.05), "{e:?}");

    let knots = include_str!("../../../../examples/table2.json");
    let plan = run(&ex, "plan", &format!(r#"{{"version":1,"knots":{knots}}}"#));
    assert!(plan.ok, "{plan:?}");
    let report = plan.plan.unwrap();
    assert!(
        (report.duration_s - 11.0).abs() < 1e-9,
        "{}",
        report.duration_s
    );
    assert_eq!(report.knots.len(), 4);
    // The predicted peaks against an independent dense sampling of the same path.
    let path = report.path.to_path().unwrap();
    let model = Model::puma560();
    let mut peak_torque = [0.0f64; 6];
    for k in 0..=11_000 {
        let s = puma_traj::Trajectory::sample(&path, k as f64 * 1e-3);
        let tau = model.rnea(&s.q, &s.qd, &s.qdd);
        for j in 0..6 {
            peak_torque[j] = peak_torque[j].max(tau[j].abs());
        }
    }
    for j in 0..6 {
        assert!((report.peak_torque_nm[j] - peak_torque[j]).abs() < 1e-9 * (1.0 + peak_torque[j]));
        assert!(report.margins.torque_fraction[j] < 1.0);
    }

    let path_json = serde_json::to_string(&report.path).unwrap();
    let mut dynamic = Vec::new();
    for controller in ["pd", "ct"] {
        let c = run(
            &ex,
            "controller",
            &format!(r#"{{"version":1,"name":"{controller}"}}"#),
        );
        assert!(c.ok, "{c:?}");
        let f = run(
            &ex,
            "follow",
            &format!(r#"{{"version":1,"path":{path_json}}}"#),
        );
        assert!(f.ok, "{controller}: {f:?}");
        let e = f.evaluation.unwrap();
        assert_eq!(e.controller, controller);
        assert!((e.duration_s - 11.0).abs() < 0.01, "{}", e.duration_s);
        assert!(e.energy_j > 1.0);
        assert!(e.timing.ticks >= 11_000);
        assert!(
            e.final_position_error_m < 0.02,
            "{}",
            e.final_position_error_m
        );
        let rms3 = (e.rms_error_rad[..3].iter().map(|v| v * v).sum::<f64>() / 3.0).sqrt();
        dynamic.push(rms3);
        // Every follow after the first starts at the end of Table 2, its own start: the
        // approach move brings it back.
    }
    assert!(
        dynamic[0] > 1.3 * dynamic[1],
        "computed torque should track better than PD: {dynamic:?}"
    );
}

#[test]
fn a_cancelled_move_stops_within_the_limits_and_reports_why() {
    let ex = executor(Pacing::WallClock);
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let (tx, rx) = std::sync::mpsc::channel();
    let request = parse_task(
        "move",
        br#"{"version":1,"joint_rad":[1.0,0.5,-1.5,0.5,0.5,0.5],"duration_s":4.0}"#,
    )
    .unwrap();
    let id = ex.submit(request, Box::new(move |o| tx.send(o).unwrap()));
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let cancel = run(&ex, "cancel", &format!(r#"{{"version":1,"task_id":{id}}}"#));
    let moved = rx.recv().unwrap();
    assert!(
        cancel.ok && cancel.cancelled == Some(vec![id]),
        "{cancel:?} {moved:?}"
    );
    assert!(!moved.ok);
    assert_eq!(moved.error.as_ref().unwrap().code, "cancelled");
    let e = moved.evaluation.unwrap();
    assert!(!e.success);
    assert!(e.reason.unwrap().starts_with("cancelled by task"));
    assert!(e.duration_s > 1.0 && e.duration_s < 3.5, "{}", e.duration_s);
    assert!(e.margins.velocity_fraction.iter().all(|v| *v < 1.0));
    assert_eq!(moved.final_state.as_deref(), Some("holding"));
    // Cancelling what does not exist is an error that names the task.
    let none = run(&ex, "cancel", r#"{"version":1,"task_id":999}"#);
    assert!(!none.ok && none.error.unwrap().field.as_deref() == Some("task_id"));
}

#[test]
fn preemption_stops_the_running_task_and_runs_the_new_one() {
    let ex = executor(Pacing::WallClock);
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let (tx, rx) = std::sync::mpsc::channel();
    let first = parse_task(
        "move",
        br#"{"version":1,"joint_rad":[1.0,0.5,-1.5,0,0,0],"duration_s":4.0}"#,
    )
    .unwrap();
    let queued = parse_task("home", br#"{"version":1,"pose":"zero"}"#).unwrap();
    let tx2 = tx.clone();
    ex.submit(first, Box::new(move |o| tx.send(o).unwrap()));
    ex.submit(queued, Box::new(move |o| tx2.send(o).unwrap()));
    std::thread::sleep(std::time::Duration::from_millis(800));
    let home = run(
        &ex,
        "home",
        r#"{"version":1,"pose":"ready","mode":"preempt"}"#,
    );
    let a = rx.recv().unwrap();
    let b = rx.recv().unwrap();
    let (moved, zero) = if a.task == "move" { (a, b) } else { (b, a) };
    assert!(
        !moved.ok
            && moved
                .error
                .as_ref()
                .unwrap()
                .message
                .starts_with("pre-empted by task"),
        "{moved:?}"
    );
    assert!(!zero.ok && zero.error.unwrap().code == "cancelled");
    assert!(home.ok, "{home:?}");
    let e = home.evaluation.unwrap();
    let ready = puma_model::poses::ready();
    assert!(e.final_error_rad.iter().all(|v| v.abs() < 0.05));
    let _ = ready;
}

#[test]
fn impossible_moves_are_refused_before_anything_moves() {
    let ex = executor(Pacing::AsFastAsPossible);
    let before = run(&ex, "move", r#"{"version":1,"joint_rad":[0,0,0,0,0,0]}"#);
    assert!(!before.ok);
    assert_eq!(before.error.unwrap().code, "rejected", "not calibrated yet");
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let far = run(
        &ex,
        "move",
        r#"{"version":1,"position_m":[3.0,0,0],"oat_deg":[0,90,0]}"#,
    );
    let err = far.error.unwrap();
    assert_eq!(err.code, "infeasible");
    assert!(err.message.contains("cannot be reached"), "{}", err.message);
    let limit = run(&ex, "move", r#"{"version":1,"joint_rad":[3.0,0,0,0,0,0]}"#);
    let err = limit.error.unwrap();
    assert_eq!(err.code, "infeasible");
    assert!(err.message.contains("joint 1"), "{}", err.message);
    let short = run(
        &ex,
        "move",
        r#"{"version":1,"joint_rad":[1.5,0,0,0,0,0],"duration_s":0.1}"#,
    );
    assert!(short.error.unwrap().message.contains("too short"));
    // A Cartesian move in the paper's task frame to Table 2's second knot reaches it (with
    // the full computed torque: the paper's PD has no gravity term and sags by centimetres).
    assert!(run(&ex, "controller", r#"{"version":1,"name":"ct-full"}"#).ok);
    let knot = run(
        &ex,
        "move",
        r#"{"version":1,"position_m":[0.45,0.45,0.3],"oat_deg":[45,45,45],"frame":"table2"}"#,
    );
    assert!(knot.ok, "{knot:?}");
    let e = knot.evaluation.unwrap();
    assert!(e.final_position_error_m < 0.003, "{e:?}");
}

#[test]
fn malformed_requests_get_precise_errors() {
    let cases: &[(&str, &str, &str)] = &[
        ("move", "{", "payload"),
        ("move", "[1,2]", "payload"),
        ("move", r#"{"joint_rad":[0,0,0,0,0,0]}"#, "version"),
        (
            "move",
            r#"{"version":2,"joint_rad":[0,0,0,0,0,0]}"#,
            "version",
        ),
        ("move", r#"{"version":1,"joint_rad":[0,0,0]}"#, "body"),
        (
            "move",
            r#"{"version":1,"joint_rad":["a",0,0,0,0,0]}"#,
            "body",
        ),
        (
            "move",
            r#"{"version":1,"joint_rad":[0,0,0,0,0,1e400]}"#,
            "payload",
        ),
        (
            "move",
            r#"{"version":1,"joint_rad":[0,0,0,0,0,20]}"#,
            "joint_rad[5]",
        ),
        (
            "move",
            r#"{"version":1,"joint_rad":[0,0,0,0,0,0],"speed_fraction":1.5}"#,
            "speed_fraction",
        ),
        (
            "move",
            r#"{"version":1,"joint_rad":[0,0,0,0,0,0],"duration_s":-1}"#,
            "duration_s",
        ),
        (
            "move",
            r#"{"version":1,"joint_rad":[0,0,0,0,0,0],"colour":"red"}"#,
            "body",
        ),
        ("move", r#"{"version":1}"#, "target"),
        (
            "move",
            r#"{"version":1,"position_m":[0,0,0],"oat_deg":[0,0,0],"frame":"moon"}"#,
            "frame",
        ),
        ("home", r#"{"version":1,"pose":"attic"}"#, "pose"),
        (
            "controller",
            r#"{"version":1,"name":"pd","kp_nm_per_rad":[1,1,1,1,1,-1]}"#,
            "kp_nm_per_rad[5]",
        ),
        (
            "controller",
            r#"{"version":1,"name":"ct","kp_nm_per_rad":[1,1,1,1,1,1]}"#,
            "kp_nm_per_rad/kd_nm_s_per_rad",
        ),
        (
            "follow",
            r#"{"version":1,"path":{"kind":"polynomial","times_s":[0],"coefficients":[]}}"#,
            "path",
        ),
        (
            "follow",
            r#"{"version":1,"path":{"kind":"hermite","t_s":[0,1],"q_rad":[[0,0,0,0,0,0]],"qd_rad_s":[[0,0,0,0,0,0]]}}"#,
            "path",
        ),
        ("plan", r#"{"version":1,"knots":{"knots":[]}}"#, "knots"),
        ("dance", r#"{"version":1}"#, "task"),
        ("stop", r#"{"version":1,"mode":"sideways"}"#, "mode"),
        ("stop", r#"{"version":1,"wait":"yes"}"#, "wait"),
    ];
    for (name, body, field) in cases {
        let err = parse_task(name, body.as_bytes()).expect_err(body);
        assert_eq!(err.code, "invalid", "{name} {body}: {err}");
        assert_eq!(err.field.as_deref(), Some(*field), "{name} {body}: {err}");
    }
    // A name that is not one of the crate's controllers is the arm's to know (its loop's
    // controller set may add a lab's): it parses, and the arm refuses it when the task runs,
    // listing its names (`tests/integration/lab_controller.rs`).
    assert!(parse_task("controller", br#"{"version":1,"name":"pid"}"#).is_ok());
    let big = vec![b' '; puma_tasks::wire::MAX_MESSAGE_BYTES + 1];
    assert_eq!(
        parse_task("move", &big).unwrap_err().field.as_deref(),
        Some("payload")
    );
    let _ = JointVector::zeros();
}

#[test]
fn a_fault_while_a_task_waits_for_its_motion_ends_the_task_at_once_with_the_fault() {
    // Joint 2's amplifier fails at 6 s of arm time (since power-on), during a 10 s move that
    // starts right after calibration (about 2 s). The arm runs with the wall clock, as served.
    const FAULT_T_S: f64 = 6.0;
    let (ex, link) = executor_with_faults(
        Pacing::WallClock,
        vec![format!("amp-fault:2@{FAULT_T_S}").parse().unwrap()],
    );
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let started_t_s = link.state().t_s;
    assert!(
        started_t_s < FAULT_T_S - 1.0,
        "calibration ended at {started_t_s} s, too late for this test's fault"
    );
    let moved = run(
        &ex,
        "move",
        r#"{"version":1,"joint_rad":[1.0,0.5,-1.5,0.5,0.5,0.5],"duration_s":10.0}"#,
    );
    let replied_t_s = link.state().t_s;
    assert!(!moved.ok, "{moved:?}");
    let error = moved.error.as_ref().unwrap();
    assert_eq!(error.code, "fault", "{moved:?}");
    assert!(error.message.contains("amplifier-fault"), "{moved:?}");
    let e = moved.evaluation.as_ref().unwrap();
    assert_eq!(e.reason.as_deref(), Some("amplifier-fault"));
    assert_eq!(moved.final_state.as_deref(), Some("fault"));
    // The fault's record, followed until the arm was at rest: per joint how long it took and
    // how far it went.
    let record = e.fault.expect("the evaluation carries the fault's record");
    assert_eq!(record.reason.name(), "amplifier-fault");
    assert!(record.at_rest, "{record:?}");
    assert!((record.t_s - FAULT_T_S).abs() < 0.01, "{record:?}");
    assert!(
        record.stopping_distance_rad.iter().all(|d| *d < 0.5),
        "{record:?}"
    );
    // The motion's figures end at the fault, ...
    assert!(
        e.duration_s < FAULT_T_S - started_t_s + 0.1,
        "motion {} s from {started_t_s} s",
        e.duration_s
    );
    // ... and the task answered at once (the settling time after it), not when the 10 s move
    // would have ended nor at the task's own time limit: both in arm time.
    assert!(
        replied_t_s < FAULT_T_S + 2.0,
        "answered at {replied_t_s} s of arm time, the fault was at {FAULT_T_S} s"
    );
    // `reset` through the task API: the amplifier is still tripped, so the loop faults again
    // at once, and the task says so.
    let reset = run(&ex, "reset", r#"{"version":1}"#);
    assert!(!reset.ok, "{reset:?}");
    let error = reset.error.unwrap();
    assert_eq!(error.code, "fault", "{error:?}");
    assert!(
        error.message.contains("faulted again") && error.message.contains("amplifier"),
        "{error:?}"
    );
}

#[test]
fn reset_after_an_encoder_glitch_needs_a_calibration_and_is_refused_with_nothing_to_reset() {
    // One encoder jump on joint 3 (a glitch, not a lasting failure) while holding.
    let (ex, link) = executor_with_faults(
        Pacing::FollowsLoop,
        vec!["encoder-jump:3@4.0".parse().unwrap()],
    );
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    // A reset is for an arm at rest after its fault: wait until the loop has followed it
    // there.
    let started = std::time::Instant::now();
    loop {
        let s = link.state();
        if s.state == "fault" && s.last_fault.is_some_and(|r| r.at_rest) {
            break;
        }
        assert!(
            started.elapsed() < std::time::Duration::from_secs(60),
            "no fault at rest: {}",
            s.state
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // The encoder that jumped can no longer be trusted: the reset leaves the arm powered off,
    // to be calibrated again.
    let reset = run(&ex, "reset", r#"{"version":1}"#);
    assert!(reset.ok, "{reset:?}");
    assert_eq!(reset.final_state.as_deref(), Some("powered-off"));
    let calibrated = run(&ex, "calibrate", r#"{"version":1}"#);
    assert!(calibrated.ok, "{calibrated:?}");
    assert_eq!(calibrated.final_state.as_deref(), Some("holding"));
    let again = run(&ex, "reset", r#"{"version":1}"#);
    assert!(!again.ok, "{again:?}");
    let error = again.error.unwrap();
    assert_eq!(error.code, "rejected", "{error:?}");
    assert!(error.message.contains("nothing to reset"), "{error:?}");
}

#[test]
fn a_fault_during_the_approach_of_a_follow_is_a_fault_outcome() {
    // The path starts away from the arm, so `follow` first moves there; the amplifier fails
    // during that approach.
    const FAULT_T_S: f64 = 4.5;
    let (ex, link) = executor_with_faults(
        Pacing::WallClock,
        vec![format!("amp-fault:1@{FAULT_T_S}").parse().unwrap()],
    );
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    assert!(link.state().t_s < FAULT_T_S - 1.0);
    let here = link.state().q_des_rad;
    let mut start = here;
    // Joint 1 two radians away (within its limits): an approach of a few seconds.
    start[0] = if here[0] > 0.0 {
        here[0] - 2.0
    } else {
        here[0] + 2.0
    };
    // One 2 s segment at rest at its start (rad, tau in s from the segment's start).
    let coefficients: Vec<[f64; 6]> = start
        .iter()
        .map(|q| [*q, 0.0, 0.0, 0.0, 0.0, 0.0])
        .collect();
    let body = serde_json::json!({
        "version": 1,
        "approach": true,
        "path": {"kind": "polynomial", "times_s": [0.0, 2.0], "coefficients": [coefficients]},
    });
    let followed = run(&ex, "follow", &body.to_string());
    assert!(!followed.ok, "{followed:?}");
    let error = followed.error.as_ref().unwrap();
    assert_eq!(error.code, "fault", "{followed:?}");
    assert!(
        error
            .message
            .contains("the move to the path's start did not finish")
            && error.message.contains("amplifier-fault"),
        "{followed:?}"
    );
    assert!(link.state().t_s < FAULT_T_S + 2.0);
}

/// `tare` finds the wrist sensor's own bias (the simulator's truth) with the probe's weight
/// taken out at whatever pose the arm rests in, and is refused with its reason without a
/// sensor or with a bad sample count.
#[test]
fn tare_finds_the_sensors_bias_and_is_refused_without_a_sensor() {
    let arm = SimulatedArm::new(SimOptions {
        seed: 7,
        initial_q: Some(JointVector::new(0.2, -0.4, 0.3, 0.5, -0.9, 0.4)),
        tool: Some(puma_model::Tool::probe()),
        ..SimOptions::default()
    });
    let truth = arm.wrench_sensor().unwrap().bias_si();
    let mut model = Model::puma560();
    model.mount_tool(&puma_model::Tool::probe());
    let servo = ServoLoop::new(
        arm,
        model.clone(),
        &IoConfig::puma560(),
        AnyController::by_name("ct-full").unwrap(),
        ServoConfig::default(),
    )
    .unwrap();
    let (thread, handle, status) = ServoThread::spawn(servo, ThreadOptions::default()).unwrap();
    let link = std::sync::Arc::new(LocalArm::new(thread, handle, status));
    let ex = TaskExecutor::spawn(Box::new(link.clone()), model).unwrap();
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let tare = run(&ex, "tare", r#"{"version":1,"samples":500}"#);
    assert!(tare.ok, "{tare:?}");
    let found = tare.tare.unwrap();
    assert_eq!(found.samples, 500);
    // Noise 0.1 N / sqrt(500) and the bias's drift over the run; the arm's small sag and
    // the holding torques move the weight's direction by well under a milliradian.
    for k in 0..3 {
        assert!(
            (found.bias[k] - truth[k]).abs() < 0.05,
            "{k}: {found:?} vs {truth:?}"
        );
    }
    for k in 3..6 {
        assert!(
            (found.bias[k] - truth[k]).abs() < 0.005,
            "{k}: {found:?} vs {truth:?}"
        );
    }
    assert!(link.state().wrench.unwrap().tared);
    let bad = parse_task("tare", br#"{"version":1,"samples":5}"#).unwrap_err();
    assert!(bad.to_string().contains("samples"), "{bad}");

    // No sensor: refused with the reason.
    let ex = executor(Pacing::AsFastAsPossible);
    assert!(run(&ex, "calibrate", r#"{"version":1}"#).ok);
    let refused = run(&ex, "tare", r#"{"version":1}"#);
    assert!(!refused.ok);
    let text = serde_json::to_string(&refused.error).unwrap();
    assert!(text.contains("no wrist force/torque sensor"), "{text}");
}

/// A journal that keeps what it is told, for the test to read.
type Entry = (
    u64,
    String,
    serde_json::Value,
    TaskOutcome,
    f64,
    f64,
    Option<String>,
);
struct Kept(std::sync::Arc<std::sync::Mutex<Vec<Entry>>>);

impl puma_tasks::TaskJournal for Kept {
    fn record(&mut self, e: &puma_tasks::JournalEntry<'_>) -> Result<(), String> {
        self.0.lock().unwrap().push((
            e.task_id,
            e.task.to_string(),
            e.request.clone(),
            e.outcome.clone(),
            e.started_unix_s,
            e.finished_unix_s,
            e.controller.map(str::to_string),
        ));
        Ok(())
    }
}

#[test]
fn the_journal_is_told_of_every_task_run_with_its_request_and_outcome_before_the_reply() {
    let link = local_arm(Pacing::AsFastAsPossible, Vec::new());
    let kept = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let ex = TaskExecutor::spawn_with_journal(
        Box::new(link.clone()),
        Model::puma560(),
        None,
        puma_tasks::VisionSetup::simulated_default(),
        Some(Box::new(Kept(kept.clone()))),
    )
    .unwrap();
    let bodies = [
        ("calibrate", r#"{"version":1}"#),
        (
            "move",
            r#"{"version":1,"joint_rad":[0.2,0.1,-0.1,0,0,0],"duration_s":4}"#,
        ),
        // Beyond joint 1's limit: refused before it is queued, never run.
        ("move", r#"{"version":1,"joint_rad":[9,0,0,0,0,0]}"#),
    ];
    let mut replies = Vec::new();
    for (name, body) in bodies {
        let before = kept.lock().unwrap().len();
        let o = run(&ex, name, body);
        // Recorded before the reply: the entry is there when the outcome arrives.
        let after = kept.lock().unwrap().len();
        replies.push((o, after - before));
    }
    let kept = kept.lock().unwrap();
    // The third is not in the journal: it never ran.
    assert_eq!(kept.len(), 2, "{kept:?}");
    assert_eq!(replies[0].1, 1);
    assert_eq!(replies[1].1, 1);
    assert_eq!(replies[2].1, 0);
    assert!(!replies[2].0.ok);
    for (i, (task_id, task, request, outcome, started, finished, controller)) in
        kept.iter().enumerate()
    {
        let (name, body) = bodies[i];
        assert_eq!(task, name);
        assert_eq!(
            *request,
            serde_json::from_str::<serde_json::Value>(body).unwrap()
        );
        assert_eq!(*outcome, replies[i].0);
        assert_eq!(*task_id, replies[i].0.task_id);
        assert!(
            started <= finished && *started > 1.7e9,
            "{started} {finished}"
        );
        assert_eq!(controller.as_deref(), Some("pd"));
    }
    assert!(
        kept[1].3.ok && kept[1].3.evaluation.is_some(),
        "{:?}",
        kept[1].3
    );
    drop(ex);
    link.shutdown().unwrap();
}
