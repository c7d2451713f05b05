//! The JSON messages between the nodes (and from any client): joint paths, controller choices,
//! the control node's requests and state. Every message carries `"version"`
//! ([`API_VERSION`]); a message of another major version is refused, never guessed at.
//! Field names carry their units (`_rad`, `_rad_s`, `_nm`, `_m`, `_s`, `_deg`).

use puma_control::{
    AnyController, ComputedTorqueFull, ComputedTorquePaper, ControllerKind, ControllerSet,
    ForceTarget, OuterLoopGains, Pd, PdGravity, TaskAxis,
};
use puma_model::{JointVector, N_JOINTS};
use puma_servo::{
    ContactGuard, ContactStats, FaultRecord, MotionStats, Rejection, ServoState, Status,
    WrenchStatus,
};
use puma_traj::cartesian::HermitePath;
use puma_traj::plan::KnotTrajectory;
use puma_traj::{PlannedPath, Trajectory};
use serde::{Deserialize, Serialize};

use crate::error::TaskError;

/// Schema version of every message. A change that breaks readers raises it.
pub const API_VERSION: u32 = 1;

/// Largest message accepted (bytes): a Table 2 plan is about 20 kB, a straight-line plan of
/// 30 s sampled every 1 ms about 6 MB.
pub const MAX_MESSAGE_BYTES: usize = 8 << 20;

/// Checks the `version` field of a message.
pub fn check_version(version: Option<u32>) -> Result<(), TaskError> {
    match version {
        Some(API_VERSION) => Ok(()),
        Some(v) => Err(TaskError::invalid(
            "version",
            format!("schema version {v} is not supported; this node speaks version {API_VERSION}"),
        )),
        None => Err(TaskError::invalid(
            "version",
            format!("missing; expected \"version\": {API_VERSION}"),
        )),
    }
}

/// A joint path as sent between nodes: exact polynomials through knots, or Hermite samples
/// (the straight-line plans).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PathSpec {
    /// Per segment and joint the coefficients `c0..c5` of `q(tau) = sum c_k tau^k` (rad,
    /// tau in s from the segment's start), between knot times `times_s`.
    Polynomial {
        /// Knot times from 0 (s).
        times_s: Vec<f64>,
        /// `[segment][joint][k]`.
        coefficients: Vec<[[f64; 6]; N_JOINTS]>,
    },
    /// Samples of position and velocity, cubic Hermite between them.
    Hermite {
        /// Sample times from 0 (s).
        t_s: Vec<f64>,
        /// Joint angles per sample (rad).
        q_rad: Vec<[f64; N_JOINTS]>,
        /// Joint velocities per sample (rad/s).
        qd_rad_s: Vec<[f64; N_JOINTS]>,
    },
}

/// A validated path, ready to follow.
#[derive(Debug, Clone, PartialEq)]
pub enum JointPath {
    /// Per segment and joint a polynomial in time from the segment start (the cubic and
    /// quintic plans, exact).
    Polynomial(KnotTrajectory),
    /// Samples of position and velocity with cubic Hermite interpolation between them (the
    /// straight-line plans).
    Hermite(HermitePath),
}

impl Trajectory for JointPath {
    fn duration_s(&self) -> f64 {
        match self {
            JointPath::Polynomial(t) => t.duration_s(),
            JointPath::Hermite(t) => t.duration_s(),
        }
    }
    fn sample(&self, t_s: f64) -> puma_traj::Setpoint {
        match self {
            JointPath::Polynomial(t) => t.sample(t_s),
            JointPath::Hermite(t) => t.sample(t_s),
        }
    }
}

/// Longest path accepted (s).
pub const MAX_PATH_DURATION_S: f64 = 600.0;

impl PathSpec {
    /// Checks the numbers and builds the path (the limits are checked separately).
    pub fn to_path(&self) -> Result<JointPath, TaskError> {
        let path = match self {
            PathSpec::Polynomial {
                times_s,
                coefficients,
            } => KnotTrajectory::from_segments(times_s.clone(), coefficients.clone())
                .map(JointPath::Polynomial)
                .map_err(|e| TaskError::invalid("path", e.to_string()))?,
            PathSpec::Hermite {
                t_s,
                q_rad,
                qd_rad_s,
            } => {
                if t_s.len() != q_rad.len() || t_s.len() != qd_rad_s.len() {
                    return Err(TaskError::invalid(
                        "path",
                        format!(
                            "{} times, {} q_rad and {} qd_rad_s samples: expected the same number",
                            t_s.len(),
                            q_rad.len(),
                            qd_rad_s.len()
                        ),
                    ));
                }
                let samples: Vec<_> = (0..t_s.len())
                    .map(|i| {
                        (
                            t_s[i],
                            JointVector::from(q_rad[i]),
                            JointVector::from(qd_rad_s[i]),
                        )
                    })
                    .collect();
                HermitePath::new(&samples)
                    .map(JointPath::Hermite)
                    .map_err(|e| TaskError::invalid("path", e.to_string()))?
            }
        };
        let d = path.duration_s();
        if d > MAX_PATH_DURATION_S {
            return Err(TaskError::invalid(
                "path",
                format!("lasts {d:.1} s; at most {MAX_PATH_DURATION_S} s"),
            ));
        }
        Ok(path)
    }

    /// The path's duration as sent: its last knot or sample time (s; 0 for an empty one).
    pub fn duration_s(&self) -> f64 {
        match self {
            PathSpec::Polynomial { times_s, .. } => times_s.last().copied().unwrap_or(0.0),
            PathSpec::Hermite { t_s, .. } => t_s.last().copied().unwrap_or(0.0),
        }
    }

    /// The wire form of a planned path.
    pub fn from_planned(path: &PlannedPath) -> Self {
        match path {
            PlannedPath::Knots(t) => PathSpec::Polynomial {
                times_s: t.knot_times_s().to_vec(),
                coefficients: (0..t.segment_count())
                    .map(|s| *t.segment_coefficients(s).expect("in range"))
                    .collect(),
            },
            PlannedPath::Line(t) => Self::from_hermite(&HermitePath::from(t)),
        }
    }

    /// The wire form of a sampled joint path (a straight line's).
    pub fn from_hermite(path: &HermitePath) -> Self {
        let (mut t_s, mut q_rad, mut qd_rad_s) = (Vec::new(), Vec::new(), Vec::new());
        for (t, q, qd) in path.samples() {
            t_s.push(t);
            q_rad.push(q.into());
            qd_rad_s.push(qd.into());
        }
        PathSpec::Hermite {
            t_s,
            q_rad,
            qd_rad_s,
        }
    }
}

/// A controller and, optionally, its gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// One of `pd`, `pd-gravity`, `ct`, `ct-full`, `ct-observer`, `ct-integral`, or a name
    /// of the application's own controllers.
    pub name: String,
    /// PD proportional gains (N m/rad), `pd` and `pd-gravity` only.
    #[serde(default)]
    pub kp_nm_per_rad: Option<[f64; N_JOINTS]>,
    /// PD derivative gains (N m s/rad), `pd` and `pd-gravity` only.
    #[serde(default)]
    pub kd_nm_s_per_rad: Option<[f64; N_JOINTS]>,
    /// Computed-torque position gain a1 (1/s^2), `ct` and `ct-full` only.
    #[serde(default)]
    pub a1_per_s2: Option<f64>,
    /// Computed-torque velocity gain a2 (1/s), `ct` and `ct-full` only.
    #[serde(default)]
    pub a2_per_s: Option<f64>,
}

/// Accepted gain ranges: beyond them the loop would be unstable at 1 kHz or saturate at once.
const KP_MAX: f64 = 20_000.0;
const KD_MAX: f64 = 1_000.0;
const A1_MAX: f64 = 40_000.0;
const A2_MAX: f64 = 400.0;

fn gain(field: &str, v: f64, max: f64, zero_ok: bool) -> Result<f64, TaskError> {
    let low_ok = if zero_ok { v >= 0.0 } else { v > 0.0 };
    if !v.is_finite() || !low_ok || v > max {
        let low = if zero_ok { "[0" } else { "(0" };
        return Err(TaskError::invalid(
            field,
            format!("{v} outside the accepted range {low}, {max}]"),
        ));
    }
    Ok(v)
}

impl ControllerSpec {
    /// The controller with the default (paper) gains.
    pub fn named(name: &str) -> Self {
        Self {
            name: name.to_string(),
            kp_nm_per_rad: None,
            kd_nm_s_per_rad: None,
            a1_per_s2: None,
            a2_per_s: None,
        }
    }

    /// Checks the name and gains and builds the controller from the set `C`: one of the
    /// crate's controllers with the gains given, or one of the set's own by name (which takes
    /// no gains here: its defaults are the lab's).
    pub fn build_in<C: ControllerSet + From<AnyController>>(&self) -> Result<C, TaskError> {
        if ControllerKind::from_name(&self.name).is_ok() {
            return self.build().map(C::from);
        }
        let c = C::by_name(&self.name).map_err(|e| TaskError::invalid("name", e.to_string()))?;
        let gains = self.kp_nm_per_rad.is_some()
            || self.kd_nm_s_per_rad.is_some()
            || self.a1_per_s2.is_some()
            || self.a2_per_s.is_some();
        if gains {
            return Err(TaskError::invalid(
                "gains",
                format!(
                    "controller {} takes no gains through the task API (its defaults are set where it is defined)",
                    self.name
                ),
            ));
        }
        Ok(c)
    }

    /// Checks the name and gains and builds one of the crate's controllers.
    pub fn build(&self) -> Result<AnyController, TaskError> {
        let kind = ControllerKind::from_name(&self.name)
            .map_err(|e| TaskError::invalid("name", e.to_string()))?;
        let pd_gains = self.kp_nm_per_rad.is_some() || self.kd_nm_s_per_rad.is_some();
        let ct_gains = self.a1_per_s2.is_some() || self.a2_per_s.is_some();
        let pd_vec = |field: &str, given: Option<[f64; 6]>, default: JointVector, max, zero_ok| {
            match given {
                None => Ok(default),
                Some(a) => {
                    let mut v = JointVector::zeros();
                    for j in 0..N_JOINTS {
                        v[j] = gain(&format!("{field}[{j}]"), a[j], max, zero_ok)?;
                    }
                    Ok::<_, TaskError>(v)
                }
            }
        };
        let ct = |default: OuterLoopGains| -> Result<OuterLoopGains, TaskError> {
            Ok(OuterLoopGains {
                a1: match self.a1_per_s2 {
                    Some(v) => gain("a1_per_s2", v, A1_MAX, false)?,
                    None => default.a1,
                },
                a2: match self.a2_per_s {
                    Some(v) => gain("a2_per_s", v, A2_MAX, true)?,
                    None => default.a2,
                },
            })
        };
        let refuse = |which: &str| {
            Err(TaskError::invalid(
                which,
                format!("controller {} does not take these gains", self.name),
            ))
        };
        match kind {
            ControllerKind::Pd | ControllerKind::PdGravity => {
                if ct_gains {
                    return refuse("a1_per_s2/a2_per_s");
                }
                let paper = Pd::paper();
                let kp = pd_vec(
                    "kp_nm_per_rad",
                    self.kp_nm_per_rad,
                    *paper.kp(),
                    KP_MAX,
                    false,
                )?;
                let kd = pd_vec(
                    "kd_nm_s_per_rad",
                    self.kd_nm_s_per_rad,
                    *paper.kd(),
                    KD_MAX,
                    true,
                )?;
                Ok(if kind == ControllerKind::Pd {
                    AnyController::Pd(Pd::new(kp, kd))
                } else {
                    AnyController::PdGravity(PdGravity::new(kp, kd))
                })
            }
            ControllerKind::ComputedTorque | ControllerKind::ComputedTorqueFull => {
                if pd_gains {
                    return refuse("kp_nm_per_rad/kd_nm_s_per_rad");
                }
                let g = ct(OuterLoopGains::PAPER)?;
                Ok(if kind == ControllerKind::ComputedTorque {
                    AnyController::ComputedTorque(ComputedTorquePaper::new(g))
                } else {
                    AnyController::ComputedTorqueFull(ComputedTorqueFull::new(g))
                })
            }
            _ => {
                if pd_gains || ct_gains {
                    return refuse("gains");
                }
                Ok(AnyController::from_kind(kind))
            }
        }
    }
}

/// A request to the control node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "command", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ControlRequest {
    /// Power-on calibration.
    Calibrate,
    /// Follow a path that starts at the current setpoint.
    Follow {
        /// The path.
        path: PathSpec,
    },
    /// Controlled stop of any motion, then hold.
    Hold,
    /// Controlled stop of any motion.
    Stop,
    /// Switch controller (bumpless).
    Controller {
        /// Which, and its gains.
        controller: ControllerSpec,
    },
    /// Leave a fault or emergency stop.
    Reset,
    /// Zero the wrist sensor's bias, the arm held at rest: the average of `samples` samples
    /// less the tool's weight.
    Tare {
        /// Samples to average (10 to 10 000; at 1 kHz, 200 is 0.2 s).
        samples: u32,
    },
    /// Follow a path that starts at the current setpoint until the tool touches something:
    /// the loop holds the arm where the force along the guard's direction reaches its
    /// threshold (the motion's cause `contact`).
    FollowUntilContact {
        /// The path.
        path: PathSpec,
        /// When to stop.
        guard: ContactGuard,
    },
    /// Make the motions force-controlled (`null`: position control again, holding where the
    /// arm is).
    ForceTarget {
        /// The target.
        target: Option<ForceTargetSpec>,
    },
    /// Replace the mass and centre of mass (sensor frame) the mounted tool's sensor carries.
    ToolLoad {
        /// Mass (kg).
        mass_kg: f64,
        /// Centre of mass in the sensor's frame (m).
        com_in_sensor_m: [f64; 3],
    },
}

/// A force target as sent between nodes: the task frame's rotation in the base frame, the
/// force-controlled axes by name, and the wrench the tool should apply along them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceTargetSpec {
    /// The task frame's axes in the base frame as a unit quaternion `[w, x, y, z]` (default:
    /// the base frame's axes).
    #[serde(default)]
    pub base_from_task_wxyz: Option<[f64; 4]>,
    /// The force-controlled axes: `x`, `y`, `z`, `rx`, `ry`, `rz` (task frame).
    pub force_axes: Vec<TaskAxis>,
    /// The wrench the tool applies to the world, task axes, moment about the tool centre
    /// point: `[Fx, Fy, Fz]` (N) then `[Tx, Ty, Tz]` (N m).
    pub wrench: [f64; 6],
}

/// Largest force (N) and moment (N m) a force target may ask for: the supervisor's default
/// contact-wrench limits (80 N, 8 N m), which a target must stay inside.
pub const MAX_TARGET_FORCE_N: f64 = 80.0;
/// See [`MAX_TARGET_FORCE_N`].
pub const MAX_TARGET_TORQUE_NM: f64 = 8.0;

impl ForceTargetSpec {
    /// The wire form of a target.
    pub fn from_target(target: &ForceTarget) -> Self {
        let q = target.base_from_task.quaternion();
        let names = [
            TaskAxis::X,
            TaskAxis::Y,
            TaskAxis::Z,
            TaskAxis::Rx,
            TaskAxis::Ry,
            TaskAxis::Rz,
        ];
        Self {
            base_from_task_wxyz: Some([q.w, q.i, q.j, q.k]),
            force_axes: names
                .into_iter()
                .filter(|a| target.force_axes[a.index()])
                .collect(),
            wrench: target.wrench.to_array(),
        }
    }

    /// The target, checked: a unit quaternion (within 1e-6), at least one force axis, no
    /// axis twice, finite wrench components within [`MAX_TARGET_FORCE_N`] and
    /// [`MAX_TARGET_TORQUE_NM`].
    pub fn to_target(&self) -> Result<ForceTarget, TaskError> {
        let base_from_task = match self.base_from_task_wxyz {
            None => nalgebra::UnitQuaternion::identity(),
            Some([w, x, y, z]) => {
                let q = nalgebra::Quaternion::new(w, x, y, z);
                let norm = q.norm();
                if !norm.is_finite() || (norm - 1.0).abs() > 1e-6 {
                    return Err(TaskError::invalid(
                        "base_from_task_wxyz",
                        format!("norm {norm}: expected a unit quaternion"),
                    ));
                }
                nalgebra::UnitQuaternion::from_quaternion(q)
            }
        };
        if self.force_axes.is_empty() {
            return Err(TaskError::invalid(
                "force_axes",
                "empty: name at least one of x, y, z, rx, ry, rz",
            ));
        }
        let mut force_axes = [false; 6];
        for a in &self.force_axes {
            if force_axes[a.index()] {
                return Err(TaskError::invalid(
                    "force_axes",
                    format!("{a:?} given twice"),
                ));
            }
            force_axes[a.index()] = true;
        }
        for (k, v) in self.wrench.iter().enumerate() {
            let limit = if k < 3 {
                MAX_TARGET_FORCE_N
            } else {
                MAX_TARGET_TORQUE_NM
            };
            if !v.is_finite() || v.abs() > limit {
                return Err(TaskError::invalid(
                    &format!("wrench[{k}]"),
                    format!("{v} outside [-{limit}, {limit}]"),
                ));
            }
        }
        Ok(ForceTarget {
            base_from_task,
            force_axes,
            wrench: puma_model::Wrench::from_array(&self.wrench),
        })
    }
}

/// A control request with its envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlEnvelope {
    /// [`API_VERSION`].
    pub version: Option<u32>,
    /// The request.
    #[serde(flatten)]
    pub request: ControlRequest,
}

/// The control node's answer to an accepted request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControlAck {
    /// [`API_VERSION`].
    pub version: u32,
    /// The loop's motion number after the request (the new motion's, for `follow`).
    pub motion_id: u64,
    /// The loop's tick count when the request was done: a state with at least this many ticks
    /// shows its effect.
    pub ticks: u64,
    /// What a calibration found.
    pub calibration: Option<CalibrationSummary>,
    /// What a tare found.
    #[serde(default)]
    pub tare: Option<TareSummary>,
}

/// What a tare found: the wrist sensor's bias in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TareSummary {
    /// Samples averaged.
    pub samples: u32,
    /// The bias (Fx, Fy, Fz in N; Tx, Ty, Tz in N m, sensor frame).
    pub bias: [f64; 6],
}

/// What a calibration found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSummary {
    /// Whether it was already calibrated (nothing was done).
    pub already_calibrated: bool,
    /// Time the run took (s).
    pub duration_s: f64,
    /// Per joint: the encoder offset found (counts), or why the joint was refused.
    pub joints: Vec<Result<i64, String>>,
}

/// The wall clock, ns since the Unix epoch (0 on a clock set before it): what
/// [`ArmState::published_unix_ns`] and the bridges' stamps hold.
pub fn unix_now_ns() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

/// The control node's state, as published on `puma/<arm>/state`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// [`API_VERSION`].
    pub version: u32,
    /// Arm clock (s).
    pub t_s: f64,
    /// Servo state: `powered-off`, `calibrating`, `holding`, `moving`, `streaming`,
    /// `stopping`, `fault`, `emergency-stop`.
    pub state: String,
    /// Fault name when in `fault`.
    pub fault: Option<String>,
    /// Fault details (joint, value, limit) when in `fault`.
    pub fault_detail: Option<String>,
    /// Controller in use.
    pub controller: String,
    /// Measured joint angles (rad).
    pub q_rad: [f64; N_JOINTS],
    /// Measured joint velocities (rad/s).
    pub qd_rad_s: [f64; N_JOINTS],
    /// Desired joint angles (rad).
    pub q_des_rad: [f64; N_JOINTS],
    /// Commanded joint torques (N m).
    pub tau_nm: [f64; N_JOINTS],
    /// Servo ticks so far.
    pub ticks: u64,
    /// Commands the loop has taken.
    pub commands_handled: u64,
    /// Commands the loop refused.
    pub rejected_commands: u64,
    /// The last refusal.
    pub last_rejection: Option<String>,
    /// Log records dropped (0 unless the disk cannot keep up).
    pub log_dropped: u64,
    /// The current or last motion's figures, as the loop accumulates them.
    pub motion: MotionStats,
    /// The current or last fault and what became of the arm after it: per joint the stopping
    /// time and distance, every violation seen until the arm was at rest.
    #[serde(default)]
    pub last_fault: Option<FaultRecord>,
    /// Wall-clock time of publication, ns since the Unix epoch (for latency measurements).
    pub published_unix_ns: u128,
    /// The wrist sensor, when one is fitted: its reading, tare and the contact wrench (as on
    /// `puma/<arm>/sensors/wrench`).
    #[serde(default)]
    pub wrench: Option<WrenchStatus>,
    /// Whether the motion is force-controlled (a force target is set).
    #[serde(default)]
    pub force_controlled: bool,
    /// The current or last contact phase's figures (a guarded move, or a force-controlled
    /// phase): impact peak, force error, time in and out of contact.
    #[serde(default)]
    pub contact: ContactStats,
}

/// The wrist sensor as published on `puma/<arm>/sensors/wrench`, at the state's rate: the
/// reading in the sensor's frame, the bias the last tare found, the contact wrench the tool
/// applies to the world (base axes, about the tool centre point), freshness and saturation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WrenchMessage {
    /// [`API_VERSION`].
    pub version: u32,
    /// Arm clock (s).
    pub t_s: f64,
    /// Whether the motion is force-controlled.
    pub force_controlled: bool,
    /// The sensor's figures.
    #[serde(flatten)]
    pub wrench: WrenchStatus,
}

impl WrenchMessage {
    /// The published form of a loop status's wrist sensor, if one is fitted.
    pub fn from_status(s: &Status) -> Option<Self> {
        s.wrench.fitted.then_some(Self {
            version: API_VERSION,
            t_s: s.t_s,
            force_controlled: s.force_controlled,
            wrench: s.wrench,
        })
    }
}

/// Stable text of a rejection.
pub fn rejection_text(r: &Rejection) -> String {
    match r {
        Rejection::NotCalibrated => "not calibrated: calibrate first".into(),
        Rejection::InFault {
            state: "stopping",
            fault: Some(reason),
        } => format!(
            "stopping for a fault: {} ({reason}): reset once the arm has stopped",
            reason.name()
        ),
        Rejection::InFault {
            fault: Some(reason),
            ..
        } => format!("in a fault: {} ({reason}): reset first", reason.name()),
        Rejection::InFault {
            state: "emergency-stop",
            ..
        } => "in emergency stop: release it, then reset".into(),
        Rejection::InFault { state, .. } => format!("{state}: wait until the arm holds"),
        Rejection::CannotReset => "cannot reset: the emergency stop is pressed or arm power is off".into(),
        Rejection::TrajectoryStartMismatch { joint, distance_rad } => format!(
            "the path does not start at the current setpoint: joint {joint} is {distance_rad:.4} rad away"
        ),
        Rejection::NothingToReset => "nothing to reset".into(),
        Rejection::AlreadyCalibrated => "already calibrated".into(),
        Rejection::Busy { state } => format!("busy: the arm is {state}"),
        Rejection::NoWrenchSensor => "no wrist force/torque sensor is fitted".into(),
        Rejection::NotTared => "the wrist sensor is not tared: run tare first".into(),
        Rejection::InvalidForceTarget => {
            "force target: a number is not finite or the task frame is not a rotation".into()
        }
        Rejection::NoToolMounted => "no tool is mounted on the arm's model".into(),
        Rejection::InvalidToolLoad => {
            "tool load: the mass must be 0 to 20 kg and the centre of mass finite, within 1 m"
                .into()
        }
        Rejection::InvalidContactGuard => {
            "contact guard: the direction is not a unit vector or the threshold not a positive force"
                .into()
        }
        Rejection::NotAtRest { speed_rad_s } => format!(
            "tare needs the arm held at rest: a joint moves at {speed_rad_s:.4} rad/s"
        ),
    }
}

impl ArmState {
    /// The published form of a loop status.
    pub fn from_status(s: &Status) -> Self {
        let (fault, fault_detail) = match s.state {
            ServoState::Fault { reason } => {
                (Some(reason.name().to_string()), Some(reason.to_string()))
            }
            _ => (None, None),
        };
        Self {
            version: API_VERSION,
            t_s: s.t_s,
            state: s.state.name().to_string(),
            fault,
            fault_detail,
            controller: s.controller.to_string(),
            q_rad: s.q,
            qd_rad_s: s.qd,
            q_des_rad: s.q_des,
            tau_nm: s.tau,
            ticks: s.ticks,
            commands_handled: s.commands_handled,
            rejected_commands: s.rejected_commands,
            last_rejection: s.last_rejection.as_ref().map(rejection_text),
            log_dropped: s.log_dropped,
            motion: s.motion,
            last_fault: s.last_fault,
            published_unix_ns: unix_now_ns(),
            wrench: s.wrench.fitted.then_some(s.wrench),
            force_controlled: s.force_controlled,
            contact: s.contact,
        }
    }
}

/// A powered-off state at arm time 0 with the given motion figures, for tests.
#[cfg(test)]
pub(crate) fn test_state(motion: MotionStats) -> ArmState {
    ArmState {
        version: API_VERSION,
        t_s: 0.0,
        state: "powered-off".into(),
        fault: None,
        fault_detail: None,
        controller: "pd".into(),
        q_rad: [0.0; N_JOINTS],
        qd_rad_s: [0.0; N_JOINTS],
        q_des_rad: [0.0; N_JOINTS],
        tau_nm: [0.0; N_JOINTS],
        ticks: 0,
        commands_handled: 0,
        rejected_commands: 0,
        last_rejection: None,
        log_dropped: 0,
        motion,
        last_fault: None,
        published_unix_ns: 0,
        wrench: None,
        force_controlled: false,
        contact: ContactStats::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_in_a_fault_names_the_fault_and_what_to_do() {
        let reason = puma_servo::FaultReason::AmplifierFault { joint: 2 };
        let text = |state, fault| rejection_text(&Rejection::InFault { state, fault });
        let in_fault = text("fault", Some(reason));
        assert!(in_fault.starts_with("in a fault: "), "{in_fault}");
        assert!(
            in_fault.contains("amplifier-fault") && in_fault.contains("joint 2"),
            "{in_fault}"
        );
        assert!(in_fault.ends_with("reset first"), "{in_fault}");
        let stopping = text("stopping", Some(reason));
        assert!(
            stopping.starts_with("stopping for a fault: ") && stopping.contains("amplifier-fault"),
            "{stopping}"
        );
        assert_eq!(
            text("emergency-stop", None),
            "in emergency stop: release it, then reset"
        );
        assert_eq!(text("stopping", None), "stopping: wait until the arm holds");
    }

    #[test]
    fn the_contact_requests_travel_as_json_and_a_bad_target_is_named() {
        let guard = ContactGuard::new([0.0, 0.0, -1.0], 2.0).unwrap();
        let target = ForceTargetSpec::from_target(&ForceTarget::press_down(10.0));
        for request in [
            ControlRequest::FollowUntilContact {
                path: PathSpec::Polynomial {
                    times_s: vec![0.0, 1.0],
                    coefficients: vec![[[0.0; 6]; N_JOINTS]],
                },
                guard,
            },
            ControlRequest::ForceTarget {
                target: Some(target.clone()),
            },
            ControlRequest::ForceTarget { target: None },
            ControlRequest::ToolLoad {
                mass_kg: 0.5,
                com_in_sensor_m: [0.0, 0.0, 0.05],
            },
        ] {
            let text = serde_json::to_string(&ControlEnvelope {
                version: Some(API_VERSION),
                request: request.clone(),
            })
            .unwrap();
            let back: ControlEnvelope = serde_json::from_str(&text).unwrap();
            assert_eq!(back.request, request, "{text}");
        }
        let json = serde_json::to_value(&target).unwrap();
        assert_eq!(json["force_axes"], serde_json::json!(["z"]));
        // The spec gives back the target, and refuses what the loop could not take.
        assert_eq!(target.to_target().unwrap(), ForceTarget::press_down(10.0));
        let mut bad = target.clone();
        bad.wrench[2] = -120.0;
        assert_eq!(
            bad.to_target().unwrap_err().field.as_deref(),
            Some("wrench[2]")
        );
        let mut bad = target.clone();
        bad.base_from_task_wxyz = Some([2.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            bad.to_target().unwrap_err().field.as_deref(),
            Some("base_from_task_wxyz")
        );
        let mut bad = target;
        bad.force_axes = vec![TaskAxis::Z, TaskAxis::Z];
        assert_eq!(
            bad.to_target().unwrap_err().field.as_deref(),
            Some("force_axes")
        );
    }

    #[test]
    fn a_state_before_any_motion_publishes_no_margin_rather_than_a_zero_one() {
        let state = test_state(MotionStats::empty());
        let json = serde_json::to_value(&state).unwrap();
        assert!(
            json["motion"]["min_position_margin_rad"].is_null(),
            "{json}"
        );
        assert!(json["motion"]["stop_cause"].is_null(), "{json}");
        assert_eq!(
            json["motion"]["peak_torque_nm"].as_array().unwrap().len(),
            6
        );
        let back: ArmState = serde_json::from_value(json).unwrap();
        assert_eq!(back, state);
    }
}
