//! The primitive tasks as requests: parsed from JSON with a precise error for every fault of
//! the input (wrong type, unknown field, NaN, out of range), before anything moves.

use puma_model::N_JOINTS;
use puma_traj::knots::KnotFile;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

mod vision;
pub use vision::{
    HandEyeTask, LawName, MountChoice, VisualGoal, VisualServoTask, DEFAULT_VIEW_DISTANCE_M,
};

use crate::error::TaskError;
use crate::wire::{
    check_version, ControllerSpec, JointPath, PathSpec, MAX_MESSAGE_BYTES, MAX_PATH_DURATION_S,
};

/// The task names, as in `puma/<arm>/task/<name>`.
pub const TASK_NAMES: [&str; 19] = [
    "calibrate",
    "home",
    "move",
    "plan",
    "follow",
    "hold",
    "stop",
    "reset",
    "controller",
    "cancel",
    "tare",
    "guarded-move",
    "press",
    "slide",
    "retract",
    "identify-tool",
    "hand-eye",
    "visual-servo",
    "track",
];

/// Where a move goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MoveTarget {
    /// Joint angles (rad).
    Joint {
        /// Joint angles (rad).
        joint_rad: [f64; N_JOINTS],
    },
    /// A tool pose: position (m) and Unimation O/A/T orientation (deg) in `frame`.
    Cartesian {
        /// Position (m).
        position_m: [f64; 3],
        /// O, A, T (deg).
        oat_deg: [f64; 3],
        /// `base` (default) or `table2` (the paper's task frame).
        #[serde(default)]
        frame: Option<String>,
    },
}

/// A primitive task.
#[derive(Debug, Clone, PartialEq)]
pub enum Task {
    /// Power-on calibration (succeeds at once if already calibrated).
    Calibrate,
    /// Point-to-point move to a named pose.
    Home {
        /// `ready` (default), `zero`, `nominal`, `stretched`.
        pose: String,
        /// Duration (s); default the shortest within the speed limits.
        duration_s: Option<f64>,
        /// Fraction (0, 1] of the velocity and acceleration limits; default 0.5.
        speed_fraction: f64,
    },
    /// Point-to-point move in joint or Cartesian space.
    Move {
        /// The goal.
        target: MoveTarget,
        /// Duration (s).
        duration_s: Option<f64>,
        /// Fraction (0, 1] of the limits.
        speed_fraction: f64,
    },
    /// Plan knots: the validated path and its predicted figures, nothing moves.
    Plan {
        /// The knots.
        knots: Box<KnotFile>,
    },
    /// Follow a path (from `plan`), moving to its start first if `approach`.
    Follow {
        /// The path as received.
        path: PathSpec,
        /// The same, built (and checked for arity and finite numbers) once.
        built: JointPath,
        /// Move to the path's start first when the arm is elsewhere (default true).
        approach: bool,
    },
    /// Controlled stop of any motion and hold where the arm is.
    Hold,
    /// Cancel everything queued and stop any motion now.
    Stop,
    /// Clear a fault once the arm has stopped (the loop refuses with its reason otherwise:
    /// still stopping, the emergency stop pressed, nothing to reset).
    Reset,
    /// Switch controller.
    Controller(ControllerSpec),
    /// Zero the wrist sensor's bias with the arm held at rest.
    Tare {
        /// Samples to average (10 to 10 000; default 200, 0.2 s at 1 kHz).
        samples: u32,
    },
    /// Move the tool point straight along `direction` until it touches something: the loop
    /// stops the arm within one sensor sample of the force reaching the threshold and holds it
    /// there; the outcome's `contact` has the contact point and the impact peak.
    GuardedMove(GuardedMove),
    /// Press along `direction` with `force_n` for `duration_s` (the tool in contact), with the
    /// controller in use (a force controller: `hybrid`, `hybrid-osc`, `impedance`); the force
    /// target stays set when the task ends, so a `slide` can follow.
    Press(Press),
    /// Move the tool point straight by `displacement_m` keeping the force target that is set
    /// (a `press` before it); the outcome's `contact` has the force error, the losses of
    /// contact and the tracking error in the motion directions.
    Slide(Slide),
    /// Drop the force target (position control where the arm is) and move the tool point
    /// straight up by `distance_m`, away from the surface.
    Retract(Retract),
    /// Find the mass and centre of mass the wrist sensor carries, and its bias, from static
    /// poses of the wrist around the present one; `apply` them to the loop's model and tare.
    IdentifyTool(IdentifyTool),
    /// Calibrate the hand-eye transform of a camera on the flange: stations around the tag,
    /// `AX = XB` (Park and Martin); the result is kept for the next visual servos.
    HandEye(HandEyeTask),
    /// Servo the camera to a goal view of a tag (IBVS or PBVS) until the corners stay within
    /// the threshold for the settle time.
    VisualServo(VisualServoTask),
    /// Keep the goal view of a moving tag until cancelled (or for `duration_s`).
    Track(VisualServoTask),
    /// Cancel one queued or running task, or all.
    Cancel {
        /// The task; `None` for all.
        task_id: Option<u64>,
    },
}

impl Task {
    /// The task's name.
    pub fn name(&self) -> &'static str {
        match self {
            Task::Calibrate => "calibrate",
            Task::Home { .. } => "home",
            Task::Move { .. } => "move",
            Task::Plan { .. } => "plan",
            Task::Follow { .. } => "follow",
            Task::Hold => "hold",
            Task::Stop => "stop",
            Task::Reset => "reset",
            Task::Controller(_) => "controller",
            Task::Cancel { .. } => "cancel",
            Task::Tare { .. } => "tare",
            Task::GuardedMove(_) => "guarded-move",
            Task::Press(_) => "press",
            Task::Slide(_) => "slide",
            Task::Retract(_) => "retract",
            Task::IdentifyTool(_) => "identify-tool",
            Task::HandEye(_) => "hand-eye",
            Task::VisualServo(_) => "visual-servo",
            Task::Track(_) => "track",
        }
    }
}

/// A guarded move's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GuardedMove {
    /// Unit direction of the approach, base axes (default straight down, `[0, 0, -1]`).
    pub direction: [f64; 3],
    /// Approach speed (m/s, up to 0.1; default 0.02).
    pub speed_m_s: f64,
    /// Force along the direction that ends the move (N, 0.5 to 50; default 2).
    pub force_threshold_n: f64,
    /// Longest approach (m, up to 0.3; default 0.1): no contact by then is a failure.
    pub max_distance_m: f64,
    /// Time held after contact before the impact is measured (s, up to 5; default 0.3).
    pub settle_s: f64,
}

/// A press's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Press {
    /// The normal force (N, 0.5 to 60; default 10).
    pub force_n: f64,
    /// How long (s of arm time, up to 600; default 1).
    pub duration_s: f64,
    /// Unit direction the tool pushes in, base axes (default down, `[0, 0, -1]`).
    pub direction: [f64; 3],
}

/// A slide's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Slide {
    /// Displacement of the tool point (m, base axes, 1 mm to 1 m); its component along the
    /// pressing direction is the force controller's, not the path's.
    pub displacement_m: [f64; 3],
    /// Speed along it (m/s, up to 0.2; default 0.05).
    pub speed_m_s: f64,
}

/// A retract's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Retract {
    /// Distance straight up, base `+z` (m, 1 mm to 0.3 m; default 0.03).
    pub distance_m: f64,
    /// Speed (m/s, up to 0.1; default 0.02).
    pub speed_m_s: f64,
}

/// A tool identification's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IdentifyTool {
    /// Tilt of the wrist (joint 5) and turn of the flange (joint 6) between the poses (rad,
    /// 0.2 to 1.2; default 0.5).
    pub tilt_rad: f64,
    /// Readings averaged at each pose (10 to 5000; default 200).
    pub samples: u32,
    /// Give the loop's model the mass and centre of mass found, then tare (default true).
    pub apply: bool,
}

/// How a task joins the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum QueueMode {
    /// After the tasks already queued (default).
    #[default]
    Queue,
    /// Cancel the running task (controlled stop) and everything queued, then run this.
    Preempt,
}

/// A parsed request: the task and its envelope.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRequest {
    /// The task.
    pub task: Task,
    /// Queue or pre-empt.
    pub mode: QueueMode,
    /// Reply when the task is done (default) or as soon as it is queued.
    pub wait: bool,
    /// The client's liveliness token name: if the client vanishes, its tasks are cancelled.
    pub client_id: Option<String>,
    /// The request as received (the JSON object; `null` for a request made in code): what a
    /// journal of the tasks keeps.
    pub body: serde_json::Value,
}

fn body<T: DeserializeOwned>(value: serde_json::Value) -> Result<T, TaskError> {
    serde_json::from_value(value).map_err(|e| TaskError::invalid("body", e.to_string()))
}

fn finite_in(field: &str, v: f64, low: f64, high: f64, low_open: bool) -> Result<f64, TaskError> {
    let low_ok = if low_open { v > low } else { v >= low };
    if !v.is_finite() || !low_ok || v > high {
        let bracket = if low_open { "(" } else { "[" };
        return Err(TaskError::invalid(
            field,
            format!("{v} outside {bracket}{low}, {high}]"),
        ));
    }
    Ok(v)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Empty {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TareBody {
    #[serde(default)]
    samples: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HomeBody {
    #[serde(default)]
    pose: Option<String>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    speed_fraction: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MoveBody {
    #[serde(default)]
    joint_rad: Option<[f64; N_JOINTS]>,
    #[serde(default)]
    position_m: Option<[f64; 3]>,
    #[serde(default)]
    oat_deg: Option<[f64; 3]>,
    #[serde(default)]
    frame: Option<String>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    speed_fraction: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanBody {
    knots: serde_json::Value,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FollowBody {
    path: PathSpec,
    #[serde(default)]
    approach: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GuardedMoveBody {
    #[serde(default)]
    direction: Option<[f64; 3]>,
    #[serde(default)]
    speed_m_s: Option<f64>,
    #[serde(default)]
    force_threshold_n: Option<f64>,
    #[serde(default)]
    max_distance_m: Option<f64>,
    #[serde(default)]
    settle_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PressBody {
    #[serde(default)]
    force_n: Option<f64>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    direction: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SlideBody {
    displacement_m: [f64; 3],
    #[serde(default)]
    speed_m_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RetractBody {
    #[serde(default)]
    distance_m: Option<f64>,
    #[serde(default)]
    speed_m_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IdentifyToolBody {
    #[serde(default)]
    tilt_rad: Option<f64>,
    #[serde(default)]
    samples: Option<u32>,
    #[serde(default)]
    apply: Option<bool>,
}

/// A unit direction from `field`'s three finite numbers (normalised; not zero).
fn direction(field: &str, v: Option<[f64; 3]>) -> Result<[f64; 3], TaskError> {
    let d = v.unwrap_or([0.0, 0.0, -1.0]);
    let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if !norm.is_finite() || norm < 1e-6 {
        return Err(TaskError::invalid(
            field,
            format!("{d:?}: expected a non-zero direction of finite numbers"),
        ));
    }
    Ok(d.map(|c| c / norm))
}

fn in_range(
    field: &str,
    v: Option<f64>,
    default: f64,
    low: f64,
    high: f64,
) -> Result<f64, TaskError> {
    finite_in(field, v.unwrap_or(default), low, high, true)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CancelBody {
    #[serde(default)]
    task_id: Option<u64>,
}

fn duration(d: Option<f64>) -> Result<Option<f64>, TaskError> {
    d.map(|v| finite_in("duration_s", v, 0.0, MAX_PATH_DURATION_S, true))
        .transpose()
}

fn speed(f: Option<f64>) -> Result<f64, TaskError> {
    finite_in("speed_fraction", f.unwrap_or(0.5), 0.0, 1.0, true)
}

/// Parses the body of `puma/<arm>/task/<name>`.
pub fn parse_task(name: &str, payload: &[u8]) -> Result<TaskRequest, TaskError> {
    if payload.len() > MAX_MESSAGE_BYTES {
        return Err(TaskError::invalid(
            "payload",
            format!("{} bytes; at most {MAX_MESSAGE_BYTES}", payload.len()),
        ));
    }
    if !TASK_NAMES.contains(&name) {
        return Err(TaskError::invalid(
            "task",
            format!("unknown task {name:?}; tasks: {}", TASK_NAMES.join(", ")),
        ));
    }
    let text = std::str::from_utf8(payload)
        .map_err(|e| TaskError::invalid("payload", format!("not UTF-8: {e}")))?;
    let text = if text.trim().is_empty() { "{}" } else { text };
    let value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| TaskError::invalid("payload", format!("not JSON: {e}")))?;
    let received = value.clone();
    let serde_json::Value::Object(mut object) = value else {
        return Err(TaskError::invalid("payload", "expected a JSON object"));
    };
    let version = match object.remove("version") {
        None => None,
        Some(v) => Some(
            v.as_u64()
                .and_then(|v| u32::try_from(v).ok())
                .ok_or_else(|| {
                    TaskError::invalid("version", format!("{v} is not a version number"))
                })?,
        ),
    };
    check_version(version)?;
    let mode = match object.remove("mode") {
        None => QueueMode::default(),
        Some(v) => serde_json::from_value(v.clone()).map_err(|_| {
            TaskError::invalid("mode", format!("{v}: expected \"queue\" or \"preempt\""))
        })?,
    };
    let wait = match object.remove("wait") {
        None => true,
        Some(serde_json::Value::Bool(b)) => b,
        Some(v) => {
            return Err(TaskError::invalid(
                "wait",
                format!("{v}: expected true or false"),
            ))
        }
    };
    let client_id = match object.remove("client_id") {
        None => None,
        Some(serde_json::Value::String(id))
            if !id.is_empty()
                && id.len() <= 64
                && id
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') =>
        {
            Some(id)
        }
        Some(v) => {
            return Err(TaskError::invalid(
                "client_id",
                format!("{v}: expected 1 to 64 letters, digits, - or _"),
            ))
        }
    };
    let rest = serde_json::Value::Object(object);
    let task = match name {
        "calibrate" => body::<Empty>(rest).map(|_| Task::Calibrate)?,
        "hold" => body::<Empty>(rest).map(|_| Task::Hold)?,
        "reset" => body::<Empty>(rest).map(|_| Task::Reset)?,
        "tare" => {
            let b: TareBody = body(rest)?;
            let samples = b.samples.unwrap_or(200);
            if !(10..=10_000).contains(&samples) {
                return Err(TaskError::invalid(
                    "samples",
                    format!("{samples}: expected 10 to 10000"),
                ));
            }
            Task::Tare { samples }
        }
        "stop" => body::<Empty>(rest).map(|_| Task::Stop)?,
        "home" => {
            let b: HomeBody = body(rest)?;
            let pose = b.pose.unwrap_or_else(|| "ready".into());
            if puma_model::NamedPose::by_name(&pose).is_none() {
                return Err(TaskError::invalid(
                    "pose",
                    format!("unknown pose {pose:?}; poses: ready, zero, nominal, stretched"),
                ));
            }
            Task::Home {
                pose,
                duration_s: duration(b.duration_s)?,
                speed_fraction: speed(b.speed_fraction)?,
            }
        }
        "move" => {
            let b: MoveBody = body(rest)?;
            let target = match (b.joint_rad, b.position_m, b.oat_deg) {
                (Some(q), None, None) => {
                    if b.frame.is_some() {
                        return Err(TaskError::invalid("frame", "a joint target has no frame"));
                    }
                    for (j, v) in q.iter().enumerate() {
                        finite_in(&format!("joint_rad[{j}]"), *v, -10.0, 10.0, false)?;
                    }
                    MoveTarget::Joint { joint_rad: q }
                }
                (None, Some(p), Some(oat)) => {
                    for (i, v) in p.iter().enumerate() {
                        finite_in(&format!("position_m[{i}]"), *v, -5.0, 5.0, false)?;
                    }
                    for (i, v) in oat.iter().enumerate() {
                        finite_in(&format!("oat_deg[{i}]"), *v, -720.0, 720.0, false)?;
                    }
                    if let Some(f) = &b.frame {
                        if f != "base" && f != "table2" {
                            return Err(TaskError::invalid(
                                "frame",
                                format!("unknown frame {f:?}; frames: base, table2"),
                            ));
                        }
                    }
                    MoveTarget::Cartesian {
                        position_m: p,
                        oat_deg: oat,
                        frame: b.frame,
                    }
                }
                _ => {
                    return Err(TaskError::invalid(
                        "target",
                        "give either joint_rad, or position_m with oat_deg",
                    ))
                }
            };
            Task::Move {
                target,
                duration_s: duration(b.duration_s)?,
                speed_fraction: speed(b.speed_fraction)?,
            }
        }
        "plan" => {
            let b: PlanBody = body(rest)?;
            let knots = KnotFile::from_json_str(&b.knots.to_string())
                .map_err(|e| TaskError::invalid("knots", e.to_string()))?;
            Task::Plan {
                knots: Box::new(knots),
            }
        }
        "follow" => {
            let b: FollowBody = body(rest)?;
            // Numbers and arity now; the limits when it is submitted.
            let built = b.path.to_path()?;
            Task::Follow {
                path: b.path,
                built,
                approach: b.approach.unwrap_or(true),
            }
        }
        "controller" => {
            let spec: ControllerSpec = body(rest)?;
            // A built-in controller is checked with its gains now; another name is the arm's
            // to know (its loop's controller set), checked when the task runs.
            if puma_control::ControllerKind::from_name(&spec.name).is_ok() {
                spec.build()?;
            }
            Task::Controller(spec)
        }
        "guarded-move" => {
            let b: GuardedMoveBody = body(rest)?;
            Task::GuardedMove(GuardedMove {
                direction: direction("direction", b.direction)?,
                speed_m_s: in_range("speed_m_s", b.speed_m_s, 0.02, 0.0, 0.1)?,
                force_threshold_n: in_range(
                    "force_threshold_n",
                    b.force_threshold_n,
                    2.0,
                    0.4,
                    50.0,
                )?,
                max_distance_m: in_range("max_distance_m", b.max_distance_m, 0.1, 0.0, 0.3)?,
                settle_s: finite_in("settle_s", b.settle_s.unwrap_or(0.3), 0.0, 5.0, false)?,
            })
        }
        "press" => {
            let b: PressBody = body(rest)?;
            Task::Press(Press {
                force_n: in_range("force_n", b.force_n, 10.0, 0.4, 60.0)?,
                duration_s: in_range("duration_s", b.duration_s, 1.0, 0.0, MAX_PATH_DURATION_S)?,
                direction: direction("direction", b.direction)?,
            })
        }
        "slide" => {
            let b: SlideBody = body(rest)?;
            let d = b.displacement_m;
            for (i, v) in d.iter().enumerate() {
                finite_in(&format!("displacement_m[{i}]"), *v, -1.0, 1.0, false)?;
            }
            let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if !(1e-3..=1.0).contains(&length) {
                return Err(TaskError::invalid(
                    "displacement_m",
                    format!("{length} m long: expected 1 mm to 1 m"),
                ));
            }
            Task::Slide(Slide {
                displacement_m: d,
                speed_m_s: in_range("speed_m_s", b.speed_m_s, 0.05, 0.0, 0.2)?,
            })
        }
        "retract" => {
            let b: RetractBody = body(rest)?;
            let distance_m =
                finite_in("distance_m", b.distance_m.unwrap_or(0.03), 1e-3, 0.3, false)?;
            Task::Retract(Retract {
                distance_m,
                speed_m_s: in_range("speed_m_s", b.speed_m_s, 0.02, 0.0, 0.1)?,
            })
        }
        "identify-tool" => {
            let b: IdentifyToolBody = body(rest)?;
            let samples = b.samples.unwrap_or(200);
            if !(10..=5000).contains(&samples) {
                return Err(TaskError::invalid(
                    "samples",
                    format!("{samples}: expected 10 to 5000"),
                ));
            }
            Task::IdentifyTool(IdentifyTool {
                tilt_rad: finite_in("tilt_rad", b.tilt_rad.unwrap_or(0.5), 0.2, 1.2, false)?,
                samples,
                apply: b.apply.unwrap_or(true),
            })
        }
        "hand-eye" => Task::HandEye(vision::parse_hand_eye(rest)?),
        "visual-servo" => Task::VisualServo(vision::parse_visual_servo(rest, false)?),
        "track" => Task::Track(vision::parse_visual_servo(rest, true)?),
        "cancel" => {
            let b: CancelBody = body(rest)?;
            Task::Cancel { task_id: b.task_id }
        }
        _ => unreachable!("checked against TASK_NAMES"),
    };
    Ok(TaskRequest {
        task,
        mode,
        wait,
        client_id,
        body: received,
    })
}
