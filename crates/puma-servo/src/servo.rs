//! The fixed-rate servo loop and its state machine.
//!
//! Each tick, in order: read all inputs; extend the counters and convert to joint angles;
//! filter the velocities with the measured period; take commands from the lock-free queue;
//! check the inputs (e-stop, power, amplifiers, encoders); sample the setpoint of the current
//! state; run the supervisor's checks; compute the controller torque; clip it to the actuator
//! limits; write all outputs; push the tick's record into the log ring. Deadlines are absolute
//! (`start + n * period`), so lateness never accumulates into drift.
//!
//! ```text
//!  PoweredOff --calibrate--> Calibrating --ok--> Holding <--end of motion-- Moving
//!      ^                                          |  ^  \---Move--------------^  |
//!      | reset (offsets lost)                     |  |                           |
//!      |                                  Stop/fault |  stop done (no fault)     |
//!  Fault <--stop done (fault) / immediate fault-- Stopping <--Stop / fault-------+
//!  EmergencyStop <-- e-stop (any state); Fault/EmergencyStop --reset--> Holding
//! ```
//!
//! Motion is only possible when calibrated; a fault needs an explicit reset.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use puma_control::{ControlInput, Controller};
use puma_hw::{
    calibrate, ArmIo, CalibrationError, CalibrationOptions, CalibrationReport, Calibrator,
    Conversion, CycleClock, EncoderBank, IoConfig, PositionOverflowTest, RawInputs, RawOutputs,
    VelocityFilter, VelocityTest, N_JOINTS,
};
use puma_model::{DampingOptions, JointVector, Model, TwistFrame};
use puma_traj::{Setpoint, Trajectory};
use serde::Serialize;

use crate::log::{log_ring, LogDrain, LogFiles, LogProducer, LogSummary, TickRecord};
use crate::safety::{exceeds, FaultReason, Reaction, SafetyLimits};
use crate::stats::TimingStats;

/// The loop's states.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "kebab-case")]
pub enum ServoState {
    /// Not calibrated: amplifiers off, brakes on; only calibration is possible.
    PoweredOff,
    /// Running the power-on calibration.
    Calibrating,
    /// Servoing a fixed pose.
    Holding,
    /// Following a trajectory.
    Moving,
    /// Following a stream of Cartesian velocity commands (teleoperation) through the
    /// singularity-robust inverse Jacobian; stops by itself when the stream goes stale.
    Streaming,
    /// Decelerating along the path to rest (on request or for a fault).
    Stopping,
    /// Stopped for a fault: amplifiers off, brakes on, until reset.
    Fault {
        /// Why.
        reason: FaultReason,
    },
    /// The emergency stop was pressed: amplifiers off, brakes on, until released and reset.
    EmergencyStop,
}

impl ServoState {
    /// Stable name.
    pub fn name(&self) -> &'static str {
        match self {
            ServoState::PoweredOff => "powered-off",
            ServoState::Calibrating => "calibrating",
            ServoState::Holding => "holding",
            ServoState::Moving => "moving",
            ServoState::Streaming => "streaming",
            ServoState::Stopping => "stopping",
            ServoState::Fault { .. } => "fault",
            ServoState::EmergencyStop => "emergency-stop",
        }
    }

    /// Whether the amplifiers may be on in this state.
    pub fn drives_arm(&self) -> bool {
        matches!(
            self,
            ServoState::Calibrating
                | ServoState::Holding
                | ServoState::Moving
                | ServoState::Streaming
                | ServoState::Stopping
        )
    }
}

/// Commands from the rest of the program.
pub enum Command {
    /// Follow a trajectory; it must start at the current setpoint.
    Move(Box<dyn Trajectory>),
    /// Hold the current setpoint.
    Hold,
    /// Controlled stop along the path, then hold.
    Stop,
    /// Switch controller (bumpless).
    SetController(Box<dyn Controller>),
    /// Leave a fault or emergency stop.
    Reset,
    /// Run the power-on calibration (only when powered off); the outcome arrives on the
    /// handle ([`ServoHandle::take_calibration`]).
    Calibrate(Box<CalibrationOptions>),
    /// Start following the teleoperation stream (only when holding); see [`StreamTarget`].
    StartStream,
}

/// Why a command was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "rejected")]
pub enum Rejection {
    /// The arm is not calibrated.
    NotCalibrated,
    /// The arm is in a fault or emergency stop; reset first.
    InFault,
    /// Reset refused: the emergency stop is still pressed or arm power is off.
    CannotReset,
    /// The trajectory does not start at the current setpoint.
    TrajectoryStartMismatch {
        /// Joint (1-based).
        joint: usize,
        /// Distance (rad).
        distance_rad: f64,
    },
    /// Nothing to reset.
    NothingToReset,
    /// Calibration asked for while calibrated (reset a fault that loses calibration, or
    /// power-cycle, to calibrate again).
    AlreadyCalibrated,
    /// The command does not fit the current motion (e.g. a trajectory while teleoperating).
    Busy {
        /// The state the loop was in.
        state: &'static str,
    },
}

/// Why the last motion (trajectory or stream) ended before its end, or that it did not.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "cause")]
pub enum StopCause {
    /// A Stop or Hold command.
    Requested,
    /// The commanding node's heartbeat stopped during a trajectory.
    HeartbeatLost {
        /// Silence that triggered it (s).
        silent_s: f64,
    },
    /// No fresh teleoperation command within the dead-man time.
    DeadmanTimeout {
        /// The dead-man time (s).
        timeout_s: f64,
    },
    /// A supervisor fault.
    Fault {
        /// The reason.
        reason: FaultReason,
    },
}

/// One teleoperation command as the loop reads it: the desired twist of the tool point in base
/// axes. A new `sequence` number marks it fresh; the loop stops when it stays the same for
/// longer than the dead-man time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StreamTarget {
    /// Increases with every command written.
    pub sequence: u64,
    /// Linear velocity (m/s) then angular velocity (rad/s), base axes.
    pub twist: [f64; 6],
}

/// Figures of the current or last motion, accumulated tick by tick from the moment a
/// trajectory or stream is accepted until the loop holds again (so a controlled stop is
/// included). Plain data: updating it never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionStats {
    /// Increases with every accepted motion; 0 before the first.
    pub motion_id: u64,
    /// Whether the motion is still running (moving, streaming or stopping).
    pub active: bool,
    /// Ticks accumulated.
    pub ticks: u64,
    /// Arm time at the start (s).
    pub start_t_s: f64,
    /// Time from start to the last accumulated tick (s).
    pub duration_s: f64,
    /// Sum of squared tracking errors q_des - q (rad^2), for the RMS.
    pub sum_sq_error_rad2: [f64; N_JOINTS],
    /// Largest |q_des - q| (rad).
    pub max_error_rad: [f64; N_JOINTS],
    /// Sum of squared commanded torques (N^2 m^2), for the RMS.
    pub sum_sq_torque_nm2: [f64; N_JOINTS],
    /// Largest |tau| (N m).
    pub max_torque_nm: [f64; N_JOINTS],
    /// Mechanical work of the actuators, `int |tau . qd| dt` (J).
    pub energy_j: f64,
    /// Smallest distance of a measured angle to its soft limit (rad).
    pub min_position_margin_rad: [f64; N_JOINTS],
    /// Largest |qd| as a fraction of the velocity limit.
    pub max_velocity_fraction: [f64; N_JOINTS],
    /// Largest |tau| as a fraction of the torque limit.
    pub max_torque_fraction: [f64; N_JOINTS],
    /// Largest tick start lateness (us); 0 when not measured against the wall clock.
    pub max_lateness_us: f64,
    /// Largest tick compute time (us).
    pub max_compute_us: f64,
    /// Sum of tick compute times (us), for the mean.
    pub sum_compute_us: f64,
    /// Ticks that started later than the miss threshold.
    pub deadline_misses: u64,
    /// Why it ended early, if it did.
    pub stop_cause: Option<StopCause>,
}

impl MotionStats {
    fn empty() -> Self {
        Self {
            motion_id: 0,
            active: false,
            ticks: 0,
            start_t_s: 0.0,
            duration_s: 0.0,
            sum_sq_error_rad2: [0.0; N_JOINTS],
            max_error_rad: [0.0; N_JOINTS],
            sum_sq_torque_nm2: [0.0; N_JOINTS],
            max_torque_nm: [0.0; N_JOINTS],
            energy_j: 0.0,
            min_position_margin_rad: [f64::INFINITY; N_JOINTS],
            max_velocity_fraction: [0.0; N_JOINTS],
            max_torque_fraction: [0.0; N_JOINTS],
            max_lateness_us: 0.0,
            max_compute_us: 0.0,
            sum_compute_us: 0.0,
            deadline_misses: 0,
            stop_cause: None,
        }
    }

    /// RMS tracking error per joint (rad).
    pub fn rms_error_rad(&self) -> [f64; N_JOINTS] {
        let n = self.ticks.max(1) as f64;
        self.sum_sq_error_rad2.map(|s| (s / n).sqrt())
    }

    /// RMS torque per joint (N m).
    pub fn rms_torque_nm(&self) -> [f64; N_JOINTS] {
        let n = self.ticks.max(1) as f64;
        self.sum_sq_torque_nm2.map(|s| (s / n).sqrt())
    }

    /// Mean tick compute time (us).
    pub fn mean_compute_us(&self) -> f64 {
        self.sum_compute_us / self.ticks.max(1) as f64
    }
}

/// Loop settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoConfig {
    /// Tick rate (Hz): 200 (the paper) to 10 000 and beyond.
    pub rate_hz: f64,
    /// Measure lateness against the wall clock (a real arm, or a simulation paced to it).
    pub realtime: bool,
    /// Supervisor limits; `None` derives the defaults from the model and I/O constants.
    pub limits: Option<SafetyLimits>,
    /// Velocity filter corner (Hz).
    pub velocity_filter_hz: f64,
    /// Log files.
    pub log: LogFiles,
    /// Log ring capacity (records).
    pub log_capacity: usize,
    /// A tick starting later than this is a deadline miss (us).
    pub miss_threshold_us: f64,
    /// Time constant of the bumpless transfer between controllers (s).
    pub bumpless_time_constant_s: f64,
    /// When set, a trajectory runs only while the commanding node's heartbeat
    /// ([`ServoHandle::heartbeat`]) keeps beating: silence for this long stops it (s).
    pub heartbeat_timeout_s: Option<f64>,
    /// Teleoperation dead-man time: no fresh stream command for this long stops the arm (s).
    pub deadman_s: f64,
    /// Teleoperation joint speed as a fraction of the supervisor's velocity limits.
    pub stream_speed_fraction: f64,
    /// Teleoperation joint acceleration as a fraction of the supervisor's limits.
    pub stream_acceleration_fraction: f64,
    /// Teleoperation keeps this far inside the soft joint limits (rad).
    pub stream_limit_margin_rad: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            realtime: false,
            limits: None,
            velocity_filter_hz: 100.0,
            log: LogFiles::default(),
            log_capacity: 1 << 16,
            miss_threshold_us: 200.0,
            bumpless_time_constant_s: 0.1,
            heartbeat_timeout_s: None,
            deadman_s: 0.1,
            stream_speed_fraction: 0.25,
            stream_acceleration_fraction: 0.25,
            stream_limit_margin_rad: 0.05,
        }
    }
}

/// The sending side for commands, and the receiving side for objects the loop retired (so
/// they are freed outside the real-time thread).
pub struct ServoHandle {
    commands: rtrb::Producer<Command>,
    retired: rtrb::Consumer<Retired>,
    calibrations: rtrb::Consumer<Result<CalibrationReport, CalibrationError>>,
    stream: triple_buffer::Input<StreamTarget>,
    stream_sequence: u64,
    heartbeat: Heartbeat,
}

/// The heartbeat of the node commanding trajectories: cheap to clone and to beat from any
/// thread (one atomic increment); the loop only reads it.
#[derive(Debug, Clone, Default)]
pub struct Heartbeat(Arc<AtomicU64>);

impl Heartbeat {
    /// One beat.
    pub fn beat(&self) {
        self.0.fetch_add(1, Ordering::Relaxed);
    }

    fn count(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

enum Retired {
    Trajectory(#[allow(dead_code)] Box<dyn Trajectory>),
    Controller(#[allow(dead_code)] Box<dyn Controller>),
}

impl ServoHandle {
    /// Queues a command (fails, returning it, if the queue is full).
    pub fn send(&mut self, command: Command) -> Result<(), Command> {
        self.collect_garbage();
        self.commands
            .push(command)
            .map_err(|rtrb::PushError::Full(c)| c)
    }

    /// Frees what the loop retired.
    pub fn collect_garbage(&mut self) {
        while let Ok(r) = self.retired.pop() {
            drop(r);
        }
    }

    /// The outcome of a calibration asked for with [`Command::Calibrate`], once it is done.
    pub fn take_calibration(&mut self) -> Option<Result<CalibrationReport, CalibrationError>> {
        self.calibrations.pop().ok()
    }

    /// Writes a fresh teleoperation command (twist of the tool point in base axes: m/s, then
    /// rad/s). Values must be finite; the caller validates them.
    pub fn stream(&mut self, twist: [f64; 6]) {
        self.stream_sequence += 1;
        self.stream.write(StreamTarget {
            sequence: self.stream_sequence,
            twist,
        });
    }

    /// The heartbeat the loop watches (see [`ServoConfig::heartbeat_timeout_s`]).
    pub fn heartbeat(&self) -> Heartbeat {
        self.heartbeat.clone()
    }
}

/// A snapshot of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Status {
    /// Arm clock time (s).
    pub t_s: f64,
    /// State.
    pub state: ServoState,
    /// Measured angles (rad).
    pub q: [f64; N_JOINTS],
    /// Measured velocities (rad/s).
    pub qd: [f64; N_JOINTS],
    /// Desired angles (rad).
    pub q_des: [f64; N_JOINTS],
    /// Commanded torque (N m).
    pub tau: [f64; N_JOINTS],
    /// Controller name.
    pub controller: &'static str,
    /// Ticks run.
    pub ticks: u64,
    /// The last rejected command and why.
    pub last_rejection: Option<Rejection>,
    /// Commands rejected so far.
    pub rejected_commands: u64,
    /// Retired trajectories or controllers the loop had to free itself because nobody collected
    /// them from the handle (each a heap free inside a tick).
    pub freed_in_loop: u64,
    /// Commands taken from the queue so far (accepted or rejected): a sender compares it with
    /// `rejected_commands` to learn the fate of its command.
    pub commands_handled: u64,
    /// The current or last motion.
    pub motion: MotionStats,
    /// Log records dropped so far because the ring was full.
    pub log_dropped: u64,
}

/// Below this measured speed the direction (and level, up to breakaway) of friction is
/// uncertain, so the collision threshold includes the whole static friction range (rad/s).
const COLLISION_FRICTION_BAND_RAD_S: f64 = 0.2;
/// ... and for this long after leaving the band, while the observer's residual (time constant
/// 1/K = 20 ms) forgets the friction it could not model (s).
const COLLISION_FRICTION_HOLD_S: f64 = 0.06;

/// Generalised-momentum observer (De Luca & Mattone 2003):
/// `r = K (p - p0 - int(tau + C^T qd - g - f + r) dt)` with `p = M(q) qd` converges to the
/// external joint torque at bandwidth K without differentiating velocities. `C^T qd` comes from
/// `M_dot qd - C qd`, with `M_dot` differenced over one tick.
#[derive(Debug, Clone, Copy)]
struct MomentumObserver {
    residual: JointVector,
    integral: JointVector,
    p0: Option<JointVector>,
    last_inertia: Option<nalgebra::Matrix6<f64>>,
}

impl MomentumObserver {
    fn new() -> Self {
        Self {
            residual: JointVector::zeros(),
            integral: JointVector::zeros(),
            p0: None,
            last_inertia: None,
        }
    }

    fn update(
        &mut self,
        model: &Model,
        q: &JointVector,
        qd: &JointVector,
        tau_applied: &JointVector,
        dt: f64,
        gain: f64,
    ) -> JointVector {
        let m = model.inertia(q);
        let p = m * qd;
        let Some(p0) = self.p0 else {
            self.p0 = Some(p);
            self.last_inertia = Some(m);
            return JointVector::zeros();
        };
        let m_dot_qd = match self.last_inertia {
            Some(last) if dt > 0.0 => (m - last) / dt * qd,
            _ => JointVector::zeros(),
        };
        let ct_qd = m_dot_qd - model.coriolis(q, qd);
        let drive = tau_applied + ct_qd - model.gravity(q) - model.friction(qd) + self.residual;
        self.integral += drive * dt;
        self.residual = (p - p0 - self.integral) * gain;
        self.last_inertia = Some(m);
        self.residual
    }
}

/// The servo loop over an arm.
pub struct ServoLoop<A: ArmIo + CycleClock> {
    arm: A,
    model: Model,
    conversion: Conversion,
    config: ServoConfig,
    limits: SafetyLimits,
    state: ServoState,
    encoders: Option<EncoderBank>,
    offsets: [i64; N_JOINTS],
    velocity: VelocityFilter,
    controller: Box<dyn Controller>,
    switch_pending: bool,
    bump_offset: JointVector,
    last_raw_tau: JointVector,
    trajectory: Option<Box<dyn Trajectory>>,
    path_time_s: f64,
    path_rate: f64,
    stop_rate_per_s: f64,
    stop_deadline_s: f64,
    stop_fault: Option<FaultReason>,
    stop_from_qd: JointVector,
    hold: Setpoint,
    last_qdd_des: Option<JointVector>,
    saturation_s: [f64; N_JOINTS],
    /// Per joint: raw count at its last change, the potentiometer angle then, and the time.
    stuck: [(u32, f64, f64); N_JOINTS],
    observer: MomentumObserver,
    /// Per joint, the arm time when the joint was last inside the friction band (s).
    in_friction_band_s: [f64; N_JOINTS],
    stats: TimingStats,
    log: LogProducer,
    drain: Option<LogDrain>,
    commands: rtrb::Consumer<Command>,
    retired: rtrb::Producer<Retired>,
    handle: Option<ServoHandle>,
    ticks: u64,
    last_timestamp_ns: Option<u64>,
    period_ns: u64,
    deadline_ns: u64,
    wall_origin: Instant,
    arm_origin_ns: u64,
    last_compute_us: f64,
    q: JointVector,
    qd: JointVector,
    qdd: JointVector,
    setpoint: Setpoint,
    tau: JointVector,
    dac: [i16; N_JOINTS],
    last_rejection: Option<Rejection>,
    rejected_commands: u64,
    dropped_retired: u64,
    commands_handled: u64,
    calibration_request: Option<CalibrationOptions>,
    calibrations: rtrb::Producer<Result<CalibrationReport, CalibrationError>>,
    stream: triple_buffer::Output<StreamTarget>,
    stream_sequence: u64,
    stream_stale_s: f64,
    heartbeat: Heartbeat,
    heartbeat_seen: u64,
    heartbeat_silent_s: f64,
    motion: MotionStats,
    pending_stop_cause: Option<StopCause>,
    last_lateness_us: f64,
    last_missed: bool,
}

fn arr(v: &JointVector) -> [f64; N_JOINTS] {
    (*v).into()
}

impl<A: ArmIo + CycleClock> ServoLoop<A> {
    /// A loop over `arm`, starting powered off (uncalibrated). `model` is the controllers'
    /// model (nominal, whatever the true arm is); `io` the arm's I/O constants.
    pub fn new(
        arm: A,
        model: Model,
        io: &IoConfig,
        controller: Box<dyn Controller>,
        config: ServoConfig,
    ) -> std::io::Result<Self> {
        let conversion = Conversion::new(io);
        let limits = config.limits.unwrap_or_else(|| {
            SafetyLimits::puma560(
                (*model.lower_limits()).into(),
                (*model.upper_limits()).into(),
                conversion.max_velocity_rad_s,
                conversion.max_joint_torque_nm,
            )
        });
        let (log, drain) = log_ring(config.log_capacity, config.log.clone())?;
        let (command_tx, commands) = rtrb::RingBuffer::new(64);
        let (retired, retired_rx) = rtrb::RingBuffer::new(64);
        let (calibrations, calibrations_rx) = rtrb::RingBuffer::new(4);
        let (stream_tx, stream) = triple_buffer::triple_buffer(&StreamTarget::default());
        let heartbeat = Heartbeat::default();
        let period_ns = (1e9 / config.rate_hz).round() as u64;
        let now = arm.now_ns();
        Ok(Self {
            velocity: VelocityFilter::new(config.velocity_filter_hz),
            stats: TimingStats::new(config.miss_threshold_us),
            observer: MomentumObserver::new(),
            in_friction_band_s: [0.0; N_JOINTS],
            arm,
            model,
            conversion,
            limits,
            state: ServoState::PoweredOff,
            encoders: None,
            offsets: [0; N_JOINTS],
            controller,
            switch_pending: false,
            bump_offset: JointVector::zeros(),
            last_raw_tau: JointVector::zeros(),
            trajectory: None,
            path_time_s: 0.0,
            path_rate: 1.0,
            stop_rate_per_s: 0.0,
            stop_deadline_s: 0.0,
            stop_fault: None,
            stop_from_qd: JointVector::zeros(),
            hold: Setpoint::rest(JointVector::zeros()),
            last_qdd_des: None,
            saturation_s: [0.0; N_JOINTS],
            stuck: [(0, 0.0, 0.0); N_JOINTS],
            log,
            drain: Some(drain),
            commands,
            retired,
            handle: Some(ServoHandle {
                commands: command_tx,
                retired: retired_rx,
                calibrations: calibrations_rx,
                stream: stream_tx,
                stream_sequence: 0,
                heartbeat: heartbeat.clone(),
            }),
            commands_handled: 0,
            calibration_request: None,
            calibrations,
            stream,
            stream_sequence: 0,
            stream_stale_s: 0.0,
            heartbeat,
            heartbeat_seen: 0,
            heartbeat_silent_s: 0.0,
            motion: MotionStats::empty(),
            pending_stop_cause: None,
            last_lateness_us: 0.0,
            last_missed: false,
            ticks: 0,
            last_timestamp_ns: None,
            period_ns,
            deadline_ns: now,
            wall_origin: Instant::now(),
            arm_origin_ns: now,
            last_compute_us: 0.0,
            q: JointVector::zeros(),
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
            setpoint: Setpoint::rest(JointVector::zeros()),
            tau: JointVector::zeros(),
            dac: [0; N_JOINTS],
            last_rejection: None,
            rejected_commands: 0,
            dropped_retired: 0,
            config,
        })
    }

    /// The command handle (once).
    pub fn take_handle(&mut self) -> Option<ServoHandle> {
        self.handle.take()
    }

    /// The arm (e.g. the simulator's truth).
    pub fn arm(&self) -> &A {
        &self.arm
    }

    /// The arm, mutably.
    pub fn arm_mut(&mut self) -> &mut A {
        &mut self.arm
    }

    /// The controllers' model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The supervisor's limits in force.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// The supervisor's limits, to adjust before a run.
    pub fn limits_mut(&mut self) -> &mut SafetyLimits {
        &mut self.limits
    }

    /// The current state.
    pub fn state(&self) -> ServoState {
        self.state
    }

    /// Timing statistics so far.
    pub fn timing(&self) -> &TimingStats {
        &self.stats
    }

    /// The period (s).
    pub fn period_s(&self) -> f64 {
        self.period_ns as f64 * 1e-9
    }

    /// A snapshot of the loop.
    pub fn status(&self) -> Status {
        Status {
            t_s: self.last_timestamp_ns.unwrap_or(0) as f64 * 1e-9,
            state: self.state,
            q: arr(&self.q),
            qd: arr(&self.qd),
            q_des: arr(&self.setpoint.q),
            tau: arr(&self.tau),
            controller: self.controller.name(),
            ticks: self.ticks,
            last_rejection: self.last_rejection,
            rejected_commands: self.rejected_commands,
            freed_in_loop: self.dropped_retired,
            commands_handled: self.commands_handled,
            motion: self.motion,
            log_dropped: self.log.dropped(),
        }
    }

    /// Starts the timing statistics afresh (e.g. after calibration, to measure a run alone).
    pub fn reset_timing(&mut self) {
        self.stats = TimingStats::new(self.config.miss_threshold_us);
    }

    /// Records dropped from the log ring so far (also in the final summary).
    pub fn log_dropped(&self) -> u64 {
        self.log.dropped()
    }

    /// Runs the power-on calibration inside the loop's timing (state Calibrating). On success
    /// the loop holds the arm where it is; on failure it stays powered off (or in the fault
    /// the failure was), with the arm safe.
    pub fn calibrate(
        &mut self,
        options: CalibrationOptions,
    ) -> Result<CalibrationReport, CalibrationError> {
        self.state = ServoState::Calibrating;
        let options = CalibrationOptions {
            period_s: self.period_s(),
            ..options
        };
        // The calibrator borrows these for the whole run, while the loop's own state is updated
        // tick by tick: work on copies (made once, before the first tick).
        let model = self.model.clone();
        let conversion = self.conversion.clone();
        let gravity = |q: &[f64; N_JOINTS]| -> [f64; N_JOINTS] {
            model.gravity(&JointVector::from(*q)).into()
        };
        let mut calibrator = Calibrator::new(
            &conversion,
            options,
            self.limits.lower_rad,
            self.limits.upper_rad,
            Some(&gravity),
        );
        let outcome = loop {
            let tick_start = Instant::now();
            let lateness = self.lateness_us(tick_start);
            self.stats.record_lateness(lateness);
            let inputs = match self.arm.read_inputs() {
                Ok(i) => i,
                Err(e) => break Err(CalibrationError::Io(e)),
            };
            let step = match calibrator.tick(&inputs) {
                Ok(s) => s,
                Err(e) => break Err(e),
            };
            if let Err(e) = self.arm.write_outputs(&step.outputs) {
                break Err(CalibrationError::Io(e));
            }
            self.dac = step.outputs.dac_codes;
            self.last_timestamp_ns = Some(inputs.timestamp_ns);
            self.push_log(inputs.timestamp_ns, lateness, "");
            self.ticks += 1;
            self.last_compute_us = tick_start.elapsed().as_secs_f64() * 1e6;
            self.stats.compute.record(self.last_compute_us);
            if step.finished {
                break Ok(());
            }
            self.wait_next_tick();
        };
        let _ = self.arm.write_outputs(&RawOutputs::SAFE);
        match outcome {
            Ok(()) => {
                let report = calibrator.into_report();
                match report.offsets() {
                    Some(offsets) => {
                        self.offsets = offsets;
                        self.encoders = Some(report.encoders.clone());
                        self.velocity.reset();
                        let inputs = self.arm.read_inputs().map_err(CalibrationError::Io)?;
                        let bank = self.encoders.as_mut().expect("set");
                        let ext = bank
                            .update(&inputs.encoder_counts, 1.0)
                            .map_err(CalibrationError::Fault)?;
                        self.q = JointVector::from_fn(|i, _| {
                            self.conversion.counts_to_rad(i, ext[i], self.offsets[i])
                        });
                        self.hold = Setpoint::rest(self.q);
                        self.setpoint = self.hold;
                        self.controller.reset();
                        self.last_qdd_des = None;
                        self.observer = MomentumObserver::new();
                        for i in 0..N_JOINTS {
                            let pot = self.conversion.pot_to_rad(i, inputs.pot_adc[i]);
                            self.stuck[i] = (inputs.encoder_counts[i], pot, 0.0);
                        }
                        self.state = ServoState::Holding;
                    }
                    None => self.state = ServoState::PoweredOff,
                }
                self.wait_next_tick();
                Ok(report)
            }
            Err(e) => {
                self.state = match e {
                    CalibrationError::EmergencyStop => ServoState::EmergencyStop,
                    CalibrationError::ArmPowerOff => ServoState::Fault {
                        reason: FaultReason::ArmPowerLost,
                    },
                    _ => ServoState::PoweredOff,
                };
                Err(e)
            }
        }
    }

    fn lateness_us(&self, tick_start: Instant) -> f64 {
        if !self.config.realtime {
            return 0.0;
        }
        let deadline = self.arm.wall_instant(self.deadline_ns).unwrap_or_else(|| {
            self.wall_origin + Duration::from_nanos(self.deadline_ns - self.arm_origin_ns)
        });
        if tick_start >= deadline {
            (tick_start - deadline).as_secs_f64() * 1e6
        } else {
            0.0
        }
    }

    pub(crate) fn wait_next_tick(&mut self) {
        self.deadline_ns += self.period_ns;
        // After a stall of more than a period, skip the deadlines that passed (counting them as
        // misses) instead of running the ticks back to back: the controller uses the measured
        // period, and a burst of catch-up ticks helps nobody.
        if self.config.realtime {
            if let Some(wall) = self.arm.wall_instant(self.deadline_ns) {
                let now = Instant::now();
                if now > wall + Duration::from_nanos(self.period_ns) {
                    let behind = (now - wall).as_nanos() as u64 / self.period_ns;
                    self.deadline_ns += behind * self.period_ns;
                    self.stats.record_skipped(behind);
                }
            }
        }
        self.arm.wait_until(self.deadline_ns);
    }

    /// Runs `n` ticks.
    pub fn run_ticks(&mut self, n: u64) {
        for _ in 0..n {
            self.tick();
            self.service_calibration();
            self.wait_next_tick();
        }
    }

    /// Runs for `seconds` of arm time.
    pub fn run_for(&mut self, seconds: f64) {
        let n = (seconds * self.config.rate_hz).round() as u64;
        self.run_ticks(n);
    }

    /// Runs until `done` says so or `max_seconds` pass; returns whether `done` was met.
    pub fn run_until(&mut self, max_seconds: f64, mut done: impl FnMut(&Self) -> bool) -> bool {
        let n = (max_seconds * self.config.rate_hz).round() as u64;
        for _ in 0..n {
            self.tick();
            self.service_calibration();
            self.wait_next_tick();
            if done(self) {
                return true;
            }
        }
        false
    }

    fn reject(&mut self, why: Rejection) {
        self.last_rejection = Some(why);
        self.rejected_commands += 1;
    }

    fn retire_trajectory(&mut self) {
        if let Some(t) = self.trajectory.take() {
            if let Err(rtrb::PushError::Full(r)) = self.retired.push(Retired::Trajectory(t)) {
                // Nobody is collecting: free it here, and count it.
                drop(r);
                self.dropped_retired += 1;
            }
        }
    }

    fn handle_command(&mut self, command: Command) {
        self.commands_handled += 1;
        let in_fault = matches!(
            self.state,
            ServoState::Fault { .. } | ServoState::EmergencyStop
        );
        match command {
            Command::Move(trajectory) => {
                if in_fault {
                    return self.reject(Rejection::InFault);
                }
                if matches!(self.state, ServoState::PoweredOff | ServoState::Calibrating) {
                    return self.reject(Rejection::NotCalibrated);
                }
                if self.state == ServoState::Stopping {
                    return self.reject(Rejection::InFault);
                }
                if self.state == ServoState::Streaming {
                    return self.reject(Rejection::Busy {
                        state: self.state.name(),
                    });
                }
                let start = trajectory.sample(0.0).q;
                for i in 0..N_JOINTS {
                    let d = (start[i] - self.setpoint.q[i]).abs();
                    if exceeds(d, 1e-3) {
                        return self.reject(Rejection::TrajectoryStartMismatch {
                            joint: i + 1,
                            distance_rad: d,
                        });
                    }
                }
                self.retire_trajectory();
                self.trajectory = Some(trajectory);
                self.path_time_s = 0.0;
                self.path_rate = 1.0;
                if self.state == ServoState::Moving {
                    self.end_motion(Some(StopCause::Requested));
                }
                self.state = ServoState::Moving;
                self.heartbeat_seen = self.heartbeat.count();
                self.heartbeat_silent_s = 0.0;
                self.start_motion();
            }
            Command::Hold => {
                if in_fault {
                    return self.reject(Rejection::InFault);
                }
                if matches!(self.state, ServoState::PoweredOff | ServoState::Calibrating) {
                    return self.reject(Rejection::NotCalibrated);
                }
                if matches!(self.state, ServoState::Moving | ServoState::Streaming) {
                    self.pending_stop_cause = Some(StopCause::Requested);
                    self.begin_stop(None);
                }
            }
            Command::Stop => {
                if matches!(self.state, ServoState::Moving | ServoState::Streaming) {
                    self.pending_stop_cause = Some(StopCause::Requested);
                    self.begin_stop(None);
                }
            }
            Command::Calibrate(options) => match self.state {
                ServoState::PoweredOff => {
                    self.calibration_request = Some(*options);
                    // Published as calibrating from this tick on.
                    self.state = ServoState::Calibrating;
                }
                ServoState::Fault { .. } | ServoState::EmergencyStop => {
                    self.reject(Rejection::InFault)
                }
                ServoState::Calibrating => self.reject(Rejection::Busy {
                    state: self.state.name(),
                }),
                _ => self.reject(Rejection::AlreadyCalibrated),
            },
            Command::StartStream => match self.state {
                ServoState::Holding => {
                    self.stream_sequence = self.stream.read().sequence;
                    self.stream_stale_s = 0.0;
                    self.state = ServoState::Streaming;
                    self.start_motion();
                }
                ServoState::Streaming => {}
                ServoState::Fault { .. } | ServoState::EmergencyStop => {
                    self.reject(Rejection::InFault)
                }
                ServoState::PoweredOff | ServoState::Calibrating => {
                    self.reject(Rejection::NotCalibrated)
                }
                ServoState::Moving | ServoState::Stopping => self.reject(Rejection::Busy {
                    state: self.state.name(),
                }),
            },
            Command::SetController(controller) => {
                let old = std::mem::replace(&mut self.controller, controller);
                self.controller.reset();
                self.switch_pending = true;
                if let Err(rtrb::PushError::Full(r)) = self.retired.push(Retired::Controller(old)) {
                    drop(r);
                    self.dropped_retired += 1;
                }
            }
            Command::Reset => match self.state {
                ServoState::Fault { reason } => {
                    if !self.inputs_allow_reset() {
                        return self.reject(Rejection::CannotReset);
                    }
                    if reason.keeps_calibration() && self.encoders.is_some() {
                        self.resume_holding();
                    } else {
                        self.encoders = None;
                        self.state = ServoState::PoweredOff;
                    }
                }
                ServoState::EmergencyStop => {
                    if !self.inputs_allow_reset() {
                        return self.reject(Rejection::CannotReset);
                    }
                    if self.encoders.is_some() {
                        self.resume_holding();
                    } else {
                        self.state = ServoState::PoweredOff;
                    }
                }
                _ => self.reject(Rejection::NothingToReset),
            },
        }
    }

    fn inputs_allow_reset(&mut self) -> bool {
        match self.arm.read_inputs() {
            Ok(i) => i.arm_power_on && !i.estop_pressed,
            Err(_) => false,
        }
    }

    fn resume_holding(&mut self) {
        self.retire_trajectory();
        self.hold = Setpoint::rest(self.q);
        self.setpoint = self.hold;
        self.controller.reset();
        self.bump_offset = JointVector::zeros();
        self.saturation_s = [0.0; N_JOINTS];
        self.last_qdd_des = None;
        self.stop_fault = None;
        self.observer = MomentumObserver::new();
        self.state = ServoState::Holding;
    }

    /// Starts a controlled stop along the current path (for a fault if `reason` is set).
    fn begin_stop(&mut self, reason: Option<FaultReason>) {
        let now = self.last_timestamp_ns.unwrap_or(0) as f64 * 1e-9;
        let mut duration: f64 = 0.02;
        if matches!(self.state, ServoState::Moving | ServoState::Streaming) {
            for i in 0..N_JOINTS {
                let a =
                    self.limits.max_acceleration_rad_s2[i] * self.limits.stop_deceleration_fraction;
                duration = duration.max(self.setpoint.qd[i].abs() / a);
            }
        }
        // Without a path (teleoperation) the stop scales the velocity it started from down to
        // zero, so the tool keeps its direction while it slows.
        self.stop_from_qd = if self.trajectory.is_some() {
            JointVector::zeros()
        } else {
            self.setpoint.qd
        };
        self.path_rate = 1.0;
        self.stop_rate_per_s = 1.0 / duration;
        self.stop_deadline_s = now + duration + self.limits.stop_timeout_margin_s;
        self.stop_fault = reason;
        self.state = ServoState::Stopping;
    }

    /// Reacts to a fault: immediate ones brake now, the others stop along the path first.
    fn fault(&mut self, reason: FaultReason) {
        match self.state {
            ServoState::Fault { .. } | ServoState::EmergencyStop => return,
            ServoState::PoweredOff | ServoState::Calibrating => {
                if reason == FaultReason::EmergencyStop {
                    self.state = ServoState::EmergencyStop;
                }
                return;
            }
            _ => {}
        }
        if reason == FaultReason::EmergencyStop {
            self.state = ServoState::EmergencyStop;
            return;
        }
        match reason.reaction() {
            Reaction::Immediate => self.state = ServoState::Fault { reason },
            Reaction::ControlledStop => {
                let stopping_for_fault =
                    self.state == ServoState::Stopping && self.stop_fault.is_some();
                if !stopping_for_fault {
                    self.begin_stop(Some(reason));
                } else if matches!(
                    reason,
                    FaultReason::FollowingError { .. } | FaultReason::TorqueSaturation { .. }
                ) {
                    // The arm does not follow the stop (an actuator is not doing what it is
                    // told): brake now, keeping the first reason.
                    let first = self.stop_fault.take().unwrap_or(reason);
                    self.retire_trajectory();
                    self.state = ServoState::Fault { reason: first };
                }
                // Otherwise the stop under way keeps its first reason.
            }
        }
    }

    /// Runs one tick without waiting for the next deadline or advancing a simulated arm: the
    /// whole per-tick computation (I/O, trajectory sample, supervisor, controller, log), for
    /// benchmarks. Loops use [`ServoLoop::run_ticks`].
    pub fn tick_only(&mut self) {
        self.tick();
    }

    /// One tick; the caller then waits for the next deadline (see [`ServoLoop::run_ticks`]).
    pub(crate) fn tick(&mut self) {
        let tick_start = Instant::now();
        let lateness = self.lateness_us(tick_start);
        let missed = self.stats.record_lateness(lateness);
        let inputs = match self.arm.read_inputs() {
            Ok(i) => i,
            Err(_) => {
                self.fault(FaultReason::IoFailure);
                self.state = ServoState::Fault {
                    reason: FaultReason::IoFailure,
                };
                let _ = self.arm.write_outputs(&RawOutputs::SAFE);
                return;
            }
        };
        let dt = match self.last_timestamp_ns {
            Some(last) if inputs.timestamp_ns > last => (inputs.timestamp_ns - last) as f64 * 1e-9,
            _ => self.period_s(),
        };
        if self.last_timestamp_ns.is_some() {
            self.stats.period.record(dt * 1e6);
        }
        self.last_timestamp_ns = Some(inputs.timestamp_ns);
        let now = inputs.timestamp_ns as f64 * 1e-9;

        while let Ok(command) = self.commands.pop() {
            self.handle_command(command);
        }

        self.measure(&inputs, dt);
        self.check_inputs(&inputs, missed);
        self.advance_setpoint(dt, now);
        // A calibration asked for this tick runs after it, on its own; until then the arm stays
        // switched off.
        let drives = |s: &Self| s.state.drives_arm() && s.calibration_request.is_none();
        if drives(self) {
            self.supervise(&inputs, dt);
        }

        let outputs = if drives(self) {
            self.control(dt, now);
            RawOutputs {
                dac_codes: self.dac,
                amplifiers_enabled: true,
                brakes_released: true,
                clear_index_latch: [false; N_JOINTS],
            }
        } else {
            self.tau = JointVector::zeros();
            self.dac = [0; N_JOINTS];
            RawOutputs::SAFE
        };
        if self.arm.write_outputs(&outputs).is_err() {
            self.state = ServoState::Fault {
                reason: FaultReason::IoFailure,
            };
        }
        let fault_name = match (self.state, self.stop_fault) {
            (ServoState::Fault { reason }, _) => reason.name(),
            (ServoState::EmergencyStop, _) => "emergency-stop",
            (ServoState::Stopping, Some(reason)) => reason.name(),
            _ => "",
        };
        self.push_log(inputs.timestamp_ns, lateness, fault_name);
        self.ticks += 1;
        self.last_lateness_us = lateness;
        self.last_missed = missed;
        self.account_motion(now, dt);
        self.last_compute_us = tick_start.elapsed().as_secs_f64() * 1e6;
        self.stats.compute.record(self.last_compute_us);
    }

    fn measure(&mut self, inputs: &RawInputs, dt: f64) {
        let periods = dt / self.period_s();
        let Some(bank) = self.encoders.as_mut() else {
            return;
        };
        match bank.update(&inputs.encoder_counts, periods) {
            Ok(ext) => {
                for i in 0..N_JOINTS {
                    self.q[i] = self.conversion.counts_to_rad(i, ext[i], self.offsets[i]);
                }
                let qd = JointVector::from(self.velocity.update(&arr(&self.q), dt));
                self.qdd = (qd - self.qd) / dt;
                self.qd = qd;
            }
            Err(e) => self.fault(e.into()),
        }
    }

    fn check_inputs(&mut self, inputs: &RawInputs, missed: bool) {
        if inputs.estop_pressed {
            self.fault(FaultReason::EmergencyStop);
        } else if !inputs.arm_power_on {
            self.fault(FaultReason::ArmPowerLost);
        } else if let Some(j) = inputs.amplifier_fault.iter().position(|&f| f) {
            self.fault(FaultReason::AmplifierFault { joint: j + 1 });
        }
        let limit = (self.limits.watchdog_s * self.config.rate_hz)
            .ceil()
            .max(1.0) as u64;
        if missed && self.stats.consecutive_misses > limit {
            self.fault(FaultReason::Watchdog {
                misses: self.stats.consecutive_misses,
                limit,
            });
        }
    }

    fn advance_setpoint(&mut self, dt: f64, now: f64) {
        match self.state {
            ServoState::Moving => {
                self.path_time_s += dt;
                let t = self.trajectory.as_ref().expect("moving has a trajectory");
                if self.path_time_s >= t.duration_s() {
                    self.hold = t.sample(t.duration_s());
                    self.hold = Setpoint::rest(self.hold.q);
                    self.setpoint = self.hold;
                    self.retire_trajectory();
                    self.state = ServoState::Holding;
                } else {
                    self.setpoint = t.sample(self.path_time_s);
                }
            }
            ServoState::Stopping => {
                let rate = (self.path_rate - self.stop_rate_per_s * dt).max(0.0);
                let rate_dot = if self.path_rate > 0.0 {
                    -self.stop_rate_per_s
                } else {
                    0.0
                };
                self.path_rate = rate;
                if let Some(t) = self.trajectory.as_ref() {
                    self.path_time_s = (self.path_time_s + rate * dt).min(t.duration_s());
                    let s = t.sample(self.path_time_s);
                    self.setpoint = Setpoint {
                        q: s.q,
                        qd: s.qd * rate,
                        qdd: s.qdd * (rate * rate) + s.qd * rate_dot,
                    };
                } else {
                    let qd = self.stop_from_qd * rate;
                    self.setpoint = Setpoint {
                        q: self.setpoint.q + (self.setpoint.qd + qd) * (0.5 * dt),
                        qd,
                        qdd: self.stop_from_qd * rate_dot,
                    };
                }
                let at_rest = rate == 0.0 && self.qd.amax() < 0.02;
                if at_rest {
                    self.hold = Setpoint::rest(self.setpoint.q);
                    self.setpoint = self.hold;
                    self.retire_trajectory();
                    self.state = match self.stop_fault.take() {
                        Some(reason) => ServoState::Fault { reason },
                        None => ServoState::Holding,
                    };
                } else if now > self.stop_deadline_s {
                    let reason = self.stop_fault.take().unwrap_or(FaultReason::StopTimeout {
                        timeout_s: self.stop_deadline_s,
                    });
                    self.retire_trajectory();
                    self.state = ServoState::Fault { reason };
                }
            }
            ServoState::Streaming => self.advance_stream(dt),
            ServoState::Holding => self.setpoint = self.hold,
            _ => {}
        }
        if self.state == ServoState::Moving {
            if let Some(timeout_s) = self.config.heartbeat_timeout_s {
                let count = self.heartbeat.count();
                if count != self.heartbeat_seen {
                    self.heartbeat_seen = count;
                    self.heartbeat_silent_s = 0.0;
                } else {
                    self.heartbeat_silent_s += dt;
                    if self.heartbeat_silent_s > timeout_s {
                        self.pending_stop_cause = Some(StopCause::HeartbeatLost {
                            silent_s: self.heartbeat_silent_s,
                        });
                        self.begin_stop(None);
                    }
                }
            }
        }
    }

    /// Teleoperation: the stream's twist through the singularity-robust inverse Jacobian at the
    /// setpoint, scaled (keeping its direction) to the stream's speed limits, slowed near the
    /// soft joint limits so that braking at the stream's acceleration stops short of them, and
    /// reached under the stream's acceleration limits. A stale stream is a controlled stop.
    fn advance_stream(&mut self, dt: f64) {
        let target = *self.stream.read();
        if target.sequence != self.stream_sequence {
            self.stream_sequence = target.sequence;
            self.stream_stale_s = 0.0;
        } else {
            self.stream_stale_s += dt;
        }
        if self.stream_stale_s > self.config.deadman_s {
            self.pending_stop_cause = Some(StopCause::DeadmanTimeout {
                timeout_s: self.config.deadman_s,
            });
            self.begin_stop(None);
            return;
        }
        let twist = nalgebra::Vector6::from(target.twist);
        let solution = self.model.joint_velocities(
            &self.setpoint.q,
            &twist,
            TwistFrame::Base,
            DampingOptions::default(),
        );
        let l = &self.limits;
        let mut speed_scale: f64 = 1.0;
        let mut accel = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let vmax = l.max_velocity_rad_s[i] * self.config.stream_speed_fraction;
            let v = solution.qd[i].abs();
            if v > vmax {
                speed_scale = speed_scale.min(vmax / v);
            }
            accel[i] = l.max_acceleration_rad_s2[i] * self.config.stream_acceleration_fraction;
        }
        let qd_goal = solution.qd * speed_scale;
        let change = qd_goal - self.setpoint.qd;
        let mut accel_scale: f64 = 1.0;
        for i in 0..N_JOINTS {
            let most = accel[i] * dt;
            if change[i].abs() > most {
                accel_scale = accel_scale.min(most / change[i].abs());
            }
        }
        let mut qd = self.setpoint.qd + change * accel_scale;
        let margin = self.config.stream_limit_margin_rad;
        let mut q = self.setpoint.q;
        for i in 0..N_JOINTS {
            let (low, high) = (l.lower_rad[i] + margin, l.upper_rad[i] - margin);
            // Braking at `accel` from the speed allowed here stops before the limit: the speed
            // is capped on the braking curve sqrt(2 a d), d the room left after this tick.
            let q_next = self.setpoint.q[i] + 0.5 * (self.setpoint.qd[i] + qd[i]) * dt;
            let up = (2.0 * accel[i] * (high - q_next).max(0.0)).sqrt();
            let down = (2.0 * accel[i] * (q_next - low).max(0.0)).sqrt();
            qd[i] = qd[i].clamp(-down, up);
            q[i] = (self.setpoint.q[i] + 0.5 * (self.setpoint.qd[i] + qd[i]) * dt).clamp(low, high);
        }
        self.setpoint = Setpoint {
            q,
            qdd: (qd - self.setpoint.qd) / dt,
            qd,
        };
    }

    fn start_motion(&mut self) {
        let now = self.last_timestamp_ns.unwrap_or(0) as f64 * 1e-9;
        self.pending_stop_cause = None;
        self.motion = MotionStats {
            motion_id: self.motion.motion_id + 1,
            active: true,
            start_t_s: now,
            ..MotionStats::empty()
        };
    }

    fn end_motion(&mut self, cause: Option<StopCause>) {
        self.motion.active = false;
        self.motion.stop_cause = cause;
        self.pending_stop_cause = None;
    }

    /// Adds this tick to the motion's figures, or closes them when the motion is over.
    fn account_motion(&mut self, now: f64, dt: f64) {
        if !self.motion.active {
            return;
        }
        match self.state {
            ServoState::Moving | ServoState::Streaming | ServoState::Stopping => {}
            ServoState::Fault { reason } => {
                return self.end_motion(Some(StopCause::Fault { reason }));
            }
            ServoState::EmergencyStop => {
                return self.end_motion(Some(StopCause::Fault {
                    reason: FaultReason::EmergencyStop,
                }));
            }
            _ => {
                let cause = self.pending_stop_cause.take();
                return self.end_motion(cause);
            }
        }
        let l = &self.limits;
        let m = &mut self.motion;
        m.ticks += 1;
        m.duration_s = now - m.start_t_s;
        let mut power = 0.0;
        for i in 0..N_JOINTS {
            let e = self.setpoint.q[i] - self.q[i];
            m.sum_sq_error_rad2[i] += e * e;
            m.max_error_rad[i] = m.max_error_rad[i].max(e.abs());
            let tau = self.tau[i];
            m.sum_sq_torque_nm2[i] += tau * tau;
            m.max_torque_nm[i] = m.max_torque_nm[i].max(tau.abs());
            power += tau * self.qd[i];
            let margin = (self.q[i] - l.lower_rad[i]).min(l.upper_rad[i] - self.q[i]);
            m.min_position_margin_rad[i] = m.min_position_margin_rad[i].min(margin);
            m.max_velocity_fraction[i] =
                m.max_velocity_fraction[i].max(self.qd[i].abs() / l.max_velocity_rad_s[i]);
            m.max_torque_fraction[i] = m.max_torque_fraction[i].max(tau.abs() / l.max_torque_nm[i]);
        }
        m.energy_j += power.abs() * dt;
        m.max_lateness_us = m.max_lateness_us.max(self.last_lateness_us);
        m.max_compute_us = m.max_compute_us.max(self.last_compute_us);
        m.sum_compute_us += self.last_compute_us;
        if self.last_missed {
            m.deadline_misses += 1;
        }
    }

    /// Handles a command from the loop's own thread (bypassing the queue), e.g. the stop at
    /// shutdown.
    pub(crate) fn push_own_command(&mut self, command: Command) {
        self.handle_command(command);
    }

    /// Whether a calibration asked for by command waits to run.
    pub fn calibration_pending(&self) -> bool {
        self.calibration_request.is_some()
    }

    /// Runs a calibration asked for with [`Command::Calibrate`] (between ticks, in the loop's
    /// timing) and queues its outcome for [`ServoHandle::take_calibration`].
    pub fn service_calibration(&mut self) {
        if let Some(options) = self.calibration_request.take() {
            let outcome = self.calibrate(options);
            // A full queue means nobody asked for four results: the newest is dropped.
            let _ = self.calibrations.push(outcome);
        }
    }

    fn supervise(&mut self, inputs: &RawInputs, dt: f64) {
        let l = self.limits;
        let q = arr(&self.q);
        let mut pot = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            if self.conversion.pot_code_on_rail(inputs.pot_adc[i]) {
                return self.fault(FaultReason::PotOpenCircuit {
                    joint: i + 1,
                    code: inputs.pot_adc[i],
                });
            }
            pot[i] = self.conversion.pot_to_rad(i, inputs.pot_adc[i]);
        }
        let overflow = PositionOverflowTest {
            lower_rad: l.lower_rad,
            upper_rad: l.upper_rad,
            pot_tolerance_rad: l.pot_tolerance_rad,
        };
        if let Err(e) = overflow.check(&q, Some(&pot)) {
            return self.fault(e.into());
        }
        if let Err(e) = (VelocityTest {
            limit_rad_s: l.max_velocity_rad_s,
        })
        .check(&arr(&self.qd))
        {
            return self.fault(e.into());
        }
        for i in 0..N_JOINTS {
            let e = (self.setpoint.q[i] - self.q[i]).abs();
            if exceeds(e, l.max_following_error_rad[i]) {
                return self.fault(FaultReason::FollowingError {
                    joint: i + 1,
                    value_rad: e,
                    limit_rad: l.max_following_error_rad[i],
                });
            }
            let a = self.setpoint.qdd[i].abs();
            if exceeds(a, l.max_acceleration_rad_s2[i]) {
                return self.fault(FaultReason::SetpointAcceleration {
                    joint: i + 1,
                    value_rad_s2: a,
                    limit_rad_s2: l.max_acceleration_rad_s2[i],
                });
            }
            if let Some(last) = self.last_qdd_des {
                let step = (self.setpoint.qdd[i] - last[i]).abs();
                if exceeds(step, l.max_acceleration_step_rad_s2[i]) {
                    return self.fault(FaultReason::SetpointJerk {
                        joint: i + 1,
                        value_rad_s2: step,
                        limit_rad_s2: l.max_acceleration_step_rad_s2[i],
                    });
                }
            }
            // Encoder stuck: no count change while the potentiometer moves.
            let raw = inputs.encoder_counts[i];
            let (last_raw, pot_then, since) = self.stuck[i];
            if raw != last_raw {
                self.stuck[i] = (raw, pot[i], 0.0);
            } else {
                self.stuck[i].2 = since + dt;
                let moved = (pot[i] - pot_then).abs();
                if moved > l.stuck_pot_motion_rad {
                    return self.fault(FaultReason::EncoderStuck {
                        joint: i + 1,
                        stuck_s: since + dt,
                        pot_moved_rad: moved,
                    });
                }
            }
        }
        self.last_qdd_des = Some(self.setpoint.qdd);

        // Collision: the external torque the momentum observer sees, beyond what friction
        // uncertainty can explain.
        let external = self.observer.update(
            &self.model,
            &self.q,
            &self.qd,
            &self.tau,
            dt,
            l.collision_observer_gain,
        );
        let (static_pos, static_neg) = self.model.static_friction();
        let now = self.last_timestamp_ns.unwrap_or(0) as f64 * 1e-9;
        for i in 0..N_JOINTS {
            let mut threshold = l.collision_threshold_nm[i];
            if self.qd[i].abs() < COLLISION_FRICTION_BAND_RAD_S {
                self.in_friction_band_s[i] = now;
            }
            if now - self.in_friction_band_s[i] < COLLISION_FRICTION_HOLD_S {
                // Friction anywhere between the two breakaway levels.
                threshold += static_pos[i] - static_neg[i];
            }
            if external[i].abs() > threshold {
                return self.fault(FaultReason::Collision {
                    joint: i + 1,
                    torque_nm: external[i],
                    threshold_nm: threshold,
                });
            }
        }
    }

    fn control(&mut self, dt: f64, now: f64) {
        let input = ControlInput {
            t_s: now,
            dt_s: dt,
            q: self.q,
            qd: self.qd,
            q_des: self.setpoint.q,
            qd_des: self.setpoint.qd,
            qdd_des: self.setpoint.qdd,
        };
        let limit = JointVector::from(self.limits.max_torque_nm);
        let mut raw = self.controller.compute(&self.model, &input, &limit);
        if self.switch_pending {
            // Bumpless transfer: start the new controller from the old one's torque.
            self.bump_offset = self.last_raw_tau - raw;
            self.switch_pending = false;
        }
        raw += self.bump_offset;
        self.bump_offset *= (-dt / self.config.bumpless_time_constant_s).exp();
        self.last_raw_tau = raw;
        let mut tau = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            if !raw[i].is_finite() {
                self.fault(FaultReason::NonFiniteTorque { joint: i + 1 });
                self.tau = JointVector::zeros();
                self.dac = [0; N_JOINTS];
                return;
            }
            tau[i] = raw[i];
        }
        let command = self.conversion.torque_to_dac(&tau);
        for i in 0..N_JOINTS {
            if command.saturated[i] {
                self.saturation_s[i] += dt;
                if self.saturation_s[i] > self.limits.max_saturation_s {
                    self.fault(FaultReason::TorqueSaturation {
                        joint: i + 1,
                        saturated_s: self.saturation_s[i],
                        requested_nm: tau[i],
                        limit_nm: self.limits.max_torque_nm[i],
                    });
                }
            } else {
                self.saturation_s[i] = 0.0;
            }
        }
        if !self.state.drives_arm() {
            // An immediate fault raised above: no torque this tick.
            self.tau = JointVector::zeros();
            self.dac = [0; N_JOINTS];
            return;
        }
        self.tau = JointVector::from(command.commanded_nm);
        self.dac = command.codes;
    }

    fn push_log(&mut self, timestamp_ns: u64, lateness_us: f64, fault: &'static str) {
        let record = TickRecord {
            tick: self.ticks,
            t_s: timestamp_ns as f64 * 1e-9,
            state: self.state.name(),
            controller: self.controller.name(),
            q_des: arr(&self.setpoint.q),
            qd_des: arr(&self.setpoint.qd),
            qdd_des: arr(&self.setpoint.qdd),
            q: arr(&self.q),
            qd: arr(&self.qd),
            qdd: arr(&self.qdd),
            error: arr(&(self.setpoint.q - self.q)),
            tau: arr(&self.tau),
            dac: self.dac,
            external_nm: arr(&self.observer.residual),
            lateness_us,
            compute_us: self.last_compute_us,
            fault,
        };
        self.log.push(record);
    }

    /// Ends the run: makes the arm safe, closes the log and returns its summary with the
    /// timing figures.
    pub fn finish(mut self) -> std::io::Result<(A, LogSummary, TimingStats)> {
        let _ = self.arm.write_outputs(&RawOutputs::SAFE);
        let drain = self.drain.take().expect("drain present until finish");
        let ServoLoop {
            arm, log, stats, ..
        } = self;
        drop(log);
        let summary = drain.finish()?;
        Ok((arm, summary, stats))
    }
}

/// Calibrates a fresh arm outside any loop (for tools such as `puma calibrate`), with the
/// model's gravity as feed-forward, leaving it safe.
pub fn calibrate_arm<A: ArmIo + CycleClock>(
    arm: &mut A,
    model: &Model,
    conversion: &Conversion,
    options: CalibrationOptions,
) -> Result<CalibrationReport, CalibrationError> {
    let gravity =
        |q: &[f64; N_JOINTS]| -> [f64; N_JOINTS] { model.gravity(&JointVector::from(*q)).into() };
    calibrate(
        arm,
        conversion,
        options,
        (*model.lower_limits()).into(),
        (*model.upper_limits()).into(),
        Some(&gravity),
    )
}
