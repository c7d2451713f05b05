//! The fixed-rate servo loop: one tick, in order, and the state machine around it.
//!
//! Each tick: read all inputs; take commands from the lock-free queue; extend the counters and
//! convert to joint angles and velocities (measured period); advance the setpoint of the current
//! state (trajectory, stop, stream, hold, or the calibration's search); run the supervisor's
//! checks on the measurement; compute the controller's torque (or the calibration servo's) and
//! run the supervisor's checks on it; write all outputs, which are safe (amplifiers off, brakes
//! on) in any tick where the arm is not driven, the tick of an immediate fault included; follow
//! the arm after a fault; push the tick's record into the log ring. Deadlines are absolute.
//!
//! The states and their transitions are in [`crate::state`]; every check and reaction is in
//! [`crate::supervisor`].

use std::time::Instant;

use puma_control::{ControlInput, Controller};
use puma_hw::{
    ArmIo, CalibrationError, CalibrationOptions, CalibrationReport, CalibrationStep, Calibrator,
    Conversion, CycleClock, HwFault, IoConfig, RawInputs, RawOutputs, N_JOINTS,
};
use puma_model::{JointVector, Model};
use puma_traj::Setpoint;
use serde::Serialize;

use crate::actuation::Actuation;
use crate::aftermath::{Aftermath, FaultRecord};
use crate::clock::TickClock;
use crate::command::{CalibrationOutcome, Command, CommandPort, Retired, ServoHandle};
use crate::config::ServoConfig;
use crate::figures::{MotionStats, MotionTick};
use crate::log::{log_ring, LogDrain, LogProducer, LogSummary, TickRecord};
use crate::measure::Measurement;
use crate::safety::{exceeds, FaultReason, SafetyLimits, ViolationSet};
use crate::setpoint::{SetpointEvent, SetpointGenerator};
use crate::state::{Rejection, ServoState, StopCause};
use crate::stats::TimingStats;
use crate::supervisor::{Findings, Observation, Phase, Supervisor, Verdict};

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
    /// The current or last fault and what became of the arm after it.
    pub last_fault: Option<FaultRecord>,
    /// The violations the supervisor found this tick.
    pub violations: ViolationSet,
}

/// The calibration under way, and who waits for its outcome.
struct CalibrationRun {
    calibrator: Calibrator,
    /// Asked for by command: the outcome goes to the handle.
    by_command: bool,
    /// This tick's step.
    step: Option<CalibrationStep>,
}

/// The servo loop over an arm.
pub struct ServoLoop<A: ArmIo + CycleClock> {
    arm: A,
    model: Model,
    conversion: Conversion,
    config: ServoConfig,
    state: ServoState,
    measurement: Measurement,
    /// The offsets survive every fault recorded since the calibration.
    calibration_trusted: bool,
    supervisor: Supervisor,
    setpoints: SetpointGenerator,
    actuation: Actuation,
    calibration: Option<CalibrationRun>,
    /// The outcome of the last calibration run by [`ServoLoop::calibrate`].
    calibration_outcome: Option<CalibrationOutcome>,
    port: CommandPort,
    handle: Option<ServoHandle>,
    clock: TickClock,
    log: LogProducer,
    drain: Option<LogDrain>,
    motion: MotionStats,
    pending_stop_cause: Option<StopCause>,
    aftermath: Aftermath,
    violations: ViolationSet,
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
        let (port, handle) = CommandPort::new();
        let clock = TickClock::new(
            config.rate_hz,
            config.realtime,
            arm.now_ns(),
            config.miss_threshold_us,
        );
        Ok(Self {
            supervisor: Supervisor::new(limits, &conversion, &model, config.rate_hz),
            measurement: Measurement::new(&conversion, clock.period_s(), config.velocity_filter_hz),
            aftermath: Aftermath::new(
                config.aftermath_rest_s,
                config.aftermath_timeout_s,
                config.rest_speed_rad_s,
            ),
            arm,
            model,
            conversion,
            state: ServoState::PoweredOff,
            calibration_trusted: false,
            setpoints: SetpointGenerator::new(),
            actuation: Actuation::new(controller),
            calibration: None,
            calibration_outcome: None,
            port,
            handle: Some(handle),
            clock,
            log,
            drain: Some(drain),
            motion: MotionStats::empty(),
            pending_stop_cause: None,
            violations: ViolationSet::EMPTY,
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
        self.supervisor.limits()
    }

    /// Changes the supervisor's limits (before a run).
    pub fn set_limits(&mut self, limits: SafetyLimits) {
        self.supervisor.set_limits(limits, self.config.rate_hz);
    }

    /// The current state.
    pub fn state(&self) -> ServoState {
        self.state
    }

    /// Timing statistics so far.
    pub fn timing(&self) -> &TimingStats {
        &self.clock.stats
    }

    /// The period (s).
    pub fn period_s(&self) -> f64 {
        self.clock.period_s()
    }

    /// The current or last fault's record.
    pub fn last_fault(&self) -> Option<&FaultRecord> {
        self.aftermath.record()
    }

    /// Whether the loop is still following the arm after a fault (not yet at rest).
    pub fn watching_fault(&self) -> bool {
        self.aftermath.watching()
    }

    /// A snapshot of the loop.
    pub fn status(&self) -> Status {
        Status {
            t_s: self.clock.now_s(),
            state: self.state,
            q: arr(&self.measurement.q),
            qd: arr(&self.measurement.qd),
            q_des: arr(&self.setpoints.setpoint.q),
            tau: arr(&self.actuation.tau),
            controller: self.actuation.name(),
            ticks: self.clock.ticks,
            last_rejection: self.port.last_rejection,
            rejected_commands: self.port.rejected,
            freed_in_loop: self.port.freed_in_loop,
            commands_handled: self.port.handled,
            motion: self.motion,
            log_dropped: self.log.dropped(),
            last_fault: self.aftermath.record().copied(),
            violations: self.violations,
        }
    }

    /// Starts the timing statistics afresh (e.g. after calibration, to measure a run alone).
    pub fn reset_timing(&mut self) {
        self.clock.stats = TimingStats::new(self.config.miss_threshold_us);
    }

    /// Records dropped from the log ring so far (also in the final summary).
    pub fn log_dropped(&self) -> u64 {
        self.log.dropped()
    }

    /// Runs the power-on calibration in the loop's ticks, under the supervisor (state
    /// Calibrating). On success the loop holds the arm where it is; on failure it stays powered
    /// off, or in the fault the supervisor found, with the arm safe.
    pub fn calibrate(
        &mut self,
        options: CalibrationOptions,
    ) -> Result<CalibrationReport, CalibrationError> {
        self.calibration_outcome = None;
        let inputs = self.arm.read_inputs().ok();
        self.start_calibration(options, false, inputs.as_ref());
        if self.calibration.is_none() {
            return Err(CalibrationError::Refused(
                self.port
                    .last_rejection
                    .map_or("the loop is not powered off".to_string(), |r| {
                        format!("{r:?}")
                    }),
            ));
        }
        // Bounded by the calibration's own timeout and the supervisor's stop timeout.
        let limit_s =
            options.timeout_s + 2.0 * self.supervisor.limits().stop_timeout_margin_s + 10.0;
        let ticks = (limit_s / self.period_s()).ceil() as u64;
        for _ in 0..ticks {
            self.tick();
            self.wait_next_tick();
            if let Some(outcome) = self.calibration_outcome.take() {
                return outcome;
            }
        }
        Err(CalibrationError::Timeout(options.timeout_s))
    }

    pub(crate) fn wait_next_tick(&mut self) {
        self.clock.wait_next_tick(&mut self.arm);
    }

    /// Runs `n` ticks.
    pub fn run_ticks(&mut self, n: u64) {
        for _ in 0..n {
            self.tick();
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
            self.wait_next_tick();
            if done(self) {
                return true;
            }
        }
        false
    }

    /// After a fault, keeps reading and logging until the arm is at rest (the fault record
    /// closes) or `max_seconds` pass; returns whether no fault watch is left running.
    pub fn run_until_settled(&mut self, max_seconds: f64) -> bool {
        !self.watching_fault() || self.run_until(max_seconds, |s| !s.watching_fault())
    }

    /// Whether a calibration asked for by command is under way.
    pub fn calibration_pending(&self) -> bool {
        self.calibration.is_some()
    }

    /// Handles a command from the loop's own thread (bypassing the queue), e.g. the stop at
    /// shutdown.
    pub(crate) fn push_own_command(&mut self, command: Command) {
        let inputs = self.arm.read_inputs().ok();
        self.handle_command(command, inputs.as_ref());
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
        let (lateness_us, _) = self.clock.start_tick(&self.arm, tick_start);
        let inputs = match self.arm.read_inputs() {
            Ok(inputs) => inputs,
            Err(_) => return self.io_failure(tick_start, lateness_us),
        };
        let dt = self.clock.measure_period(inputs.timestamp_ns);
        let now = inputs.timestamp_ns as f64 * 1e-9;

        while let Ok(command) = self.port.commands.pop() {
            self.handle_command(command, Some(&inputs));
        }

        let encoder_fault = self.measurement.update(&inputs, dt);
        if encoder_fault.is_some() {
            self.calibration_trusted = false;
        }
        let calibration_torque = self.advance_setpoint(&inputs, dt, now);

        // The supervisor's checks on the measurement and the setpoint.
        let observation = Observation {
            inputs: &inputs,
            t_s: now,
            dt_s: dt,
            q: &self.measurement.q,
            qd: &self.measurement.qd,
            setpoint: &self.setpoints.setpoint,
            tau_applied: &self.actuation.tau,
            encoder_fault,
            // An arm that waits for the loop cannot run away from it: the watchdog guards arms
            // that do not.
            consecutive_misses: if self.arm.plant_waits_for_loop() {
                0
            } else {
                self.clock.stats.consecutive_misses
            },
            calibrating: self.calibration.is_some(),
            stop_deadline_s: match self.state {
                ServoState::Stopping => self.setpoints.stop_deadline_s,
                _ => None,
            },
        };
        let mut findings = self
            .supervisor
            .check_measurement(&observation, self.state.drives_arm());
        self.react(&findings, now);

        // The command, and the supervisor's checks on it.
        let mut dac = [0; N_JOINTS];
        self.actuation.tau = JointVector::zeros();
        if self.state.drives_arm() {
            let requested = match calibration_torque {
                Some(torque) => {
                    self.actuation.track_request(&torque);
                    torque
                }
                None => self.controller_request(dt, now),
            };
            let finite: [f64; N_JOINTS] = std::array::from_fn(|i| {
                if requested[i].is_finite() {
                    requested[i]
                } else {
                    0.0
                }
            });
            let command = self.conversion.torque_to_dac(&finite);
            let command_findings = self.supervisor.check_command(&requested, &command, dt);
            self.react(&command_findings, now);
            findings.extend(&command_findings);
            if self.state.drives_arm() {
                self.actuation.tau = JointVector::from(command.commanded_nm);
                dac = command.codes;
            }
        }
        let mut outputs = Supervisor::outputs(self.state.drives_arm(), dac);
        if let Some(step) = self.calibration.as_ref().and_then(|c| c.step.as_ref()) {
            outputs.clear_index_latch = step.outputs.clear_index_latch;
        }
        self.actuation.dac = outputs.dac_codes;
        if self.arm.write_outputs(&outputs).is_err() {
            self.enter_fault(FaultReason::IoFailure, now);
        }
        self.violations = findings.kinds();
        self.aftermath.update(
            now,
            &self.measurement.q,
            &self.measurement.qd,
            self.state.drives_arm(),
            self.violations,
        );
        self.push_log(inputs.timestamp_ns, lateness_us);
        self.account_motion(now, dt);
        self.clock.end_tick(tick_start);
    }

    /// The card did not answer: amplifiers off and brakes on (as far as the card still
    /// listens), the fault recorded and the tick logged with the last measurement.
    fn io_failure(&mut self, tick_start: Instant, lateness_us: f64) {
        let now = self.clock.now_s();
        self.enter_fault(FaultReason::IoFailure, now);
        self.actuation.tau = JointVector::zeros();
        self.actuation.dac = [0; N_JOINTS];
        let _ = self.arm.write_outputs(&RawOutputs::SAFE);
        let t_ns = self.clock.last_timestamp_ns.unwrap_or(0);
        self.push_log(t_ns, lateness_us);
        self.account_motion(now, 0.0);
        self.clock.end_tick(tick_start);
    }

    fn controller_request(&mut self, dt: f64, now: f64) -> JointVector {
        let setpoint = &self.setpoints.setpoint;
        let input = ControlInput {
            t_s: now,
            dt_s: dt,
            q: self.measurement.q,
            qd: self.measurement.qd,
            q_des: setpoint.q,
            qd_des: setpoint.qd,
            qdd_des: setpoint.qdd,
        };
        let limit = JointVector::from(self.supervisor.limits().max_torque_nm);
        self.actuation.request(
            &self.model,
            &input,
            &limit,
            self.config.bumpless_time_constant_s,
        )
    }

    /// The setpoint of the current state; during calibration, the calibration servo's torque.
    fn advance_setpoint(&mut self, inputs: &RawInputs, dt: f64, now: f64) -> Option<JointVector> {
        if self.calibration.is_some() {
            return self.advance_calibration(inputs);
        }
        let event = match self.state {
            ServoState::Moving => {
                let event = self.setpoints.advance_trajectory(dt);
                match (event, self.config.heartbeat_timeout_s) {
                    (SetpointEvent::None, Some(timeout_s)) => {
                        self.setpoints
                            .watch_heartbeat(self.port.heartbeat.count(), dt, timeout_s)
                    }
                    _ => event,
                }
            }
            ServoState::Stopping => self.setpoints.advance_stop(dt, self.measurement.qd.amax()),
            ServoState::Streaming => {
                let target = *self.port.stream.read();
                self.setpoints.advance_stream(
                    target,
                    dt,
                    &self.model,
                    self.supervisor.limits(),
                    &self.config,
                )
            }
            ServoState::Holding => {
                self.setpoints.setpoint = self.setpoints.hold;
                SetpointEvent::None
            }
            _ => SetpointEvent::None,
        };
        match event {
            SetpointEvent::None => {}
            SetpointEvent::TrajectoryDone => {
                self.retire_trajectory();
                self.state = ServoState::Holding;
            }
            SetpointEvent::StopDone { fault } => {
                self.retire_trajectory();
                self.state = match fault {
                    Some(reason) => ServoState::Fault { reason },
                    None => ServoState::Holding,
                };
            }
            SetpointEvent::StopFor(cause) => {
                self.pending_stop_cause = Some(cause);
                self.begin_stop(None, now);
            }
        }
        None
    }

    /// One tick of the calibration: its servo's setpoint in coarse angles becomes the loop's,
    /// its coarse angles the measurement, and its torque the request the supervisor checks.
    fn advance_calibration(&mut self, inputs: &RawInputs) -> Option<JointVector> {
        let run = self.calibration.as_mut()?;
        let bank = self.measurement.encoders()?;
        let model = &self.model;
        let gravity = |q: &[f64; N_JOINTS]| -> [f64; N_JOINTS] {
            model.gravity(&JointVector::from(*q)).into()
        };
        match run.calibrator.tick(inputs, bank, Some(&gravity)) {
            Ok(step) => {
                self.measurement.set_coarse(&step.coarse_q_rad);
                self.setpoints.setpoint = Setpoint {
                    q: JointVector::from(step.target_q_rad),
                    qd: JointVector::from(step.target_qd_rad_s),
                    qdd: JointVector::from(step.target_qdd_rad_s2),
                };
                let torque = JointVector::from(step.torque_nm);
                let stopped = run.calibrator.is_stopped();
                run.step = Some(step);
                if stopped {
                    // A stop for a fault: done once the ramps and the arm are at rest.
                    let ramps_at_rest = step.target_qd_rad_s.iter().all(|v| *v == 0.0);
                    if ramps_at_rest && self.measurement.qd.amax() < 0.02 {
                        let reason = self.setpoints.stop_fault.unwrap_or(FaultReason::IoFailure);
                        self.end_calibration(Err(calibration_error(&reason)));
                        self.state = ServoState::Fault { reason };
                        return None;
                    }
                } else if step.finished {
                    self.finish_calibration(inputs);
                    return None;
                }
                Some(torque)
            }
            // The supervisor finds the input lines itself, in this tick, and reacts.
            Err(
                CalibrationError::EmergencyStop
                | CalibrationError::ArmPowerOff
                | CalibrationError::Fault(HwFault::AmplifierFault { .. }),
            ) => run.step.map(|s| JointVector::from(s.torque_nm)),
            Err(e) => {
                // The run cannot go on (timeout): switch the arm off at once.
                self.end_calibration(Err(e));
                self.state = ServoState::PoweredOff;
                None
            }
        }
    }

    /// The calibration's last tick: the offsets are adopted and the arm held where it is.
    fn finish_calibration(&mut self, inputs: &RawInputs) {
        let Some(run) = self.calibration.take() else {
            return;
        };
        let bank = self
            .measurement
            .encoders()
            .cloned()
            .expect("a calibration has read the counters");
        let report = run.calibrator.into_report(&bank);
        match report.offsets() {
            Some(offsets) => {
                self.measurement.set_calibrated(offsets);
                self.calibration_trusted = true;
                self.resume_holding(inputs);
            }
            None => self.state = ServoState::PoweredOff,
        }
        self.deliver_calibration(run.by_command, Ok(report));
    }

    /// Drops the run and hands its outcome to whoever asked.
    fn end_calibration(&mut self, outcome: CalibrationOutcome) {
        if let Some(run) = self.calibration.take() {
            self.deliver_calibration(run.by_command, outcome);
        }
    }

    fn deliver_calibration(&mut self, by_command: bool, outcome: CalibrationOutcome) {
        if by_command {
            self.port.report_calibration(outcome);
        } else {
            self.calibration_outcome = Some(outcome);
        }
    }

    fn start_calibration(
        &mut self,
        options: CalibrationOptions,
        by_command: bool,
        inputs: Option<&RawInputs>,
    ) {
        match self.state {
            ServoState::PoweredOff => {}
            ServoState::Fault { .. } | ServoState::EmergencyStop => {
                return self.port.reject(Rejection::InFault)
            }
            ServoState::Calibrating => {
                return self.port.reject(Rejection::Busy {
                    state: self.state.name(),
                })
            }
            _ => return self.port.reject(Rejection::AlreadyCalibrated),
        }
        let options = CalibrationOptions {
            period_s: self.period_s(),
            ..options
        };
        let l = self.supervisor.limits();
        self.calibration = Some(CalibrationRun {
            calibrator: Calibrator::new(&self.conversion, options, l.lower_rad, l.upper_rad),
            by_command,
            step: None,
        });
        self.actuation.reset();
        if let Some(inputs) = inputs {
            self.supervisor.restart(inputs);
        }
        self.state = ServoState::Calibrating;
    }

    fn retire_trajectory(&mut self) {
        if let Some(t) = self.setpoints.trajectory.take() {
            self.port.retire(Retired::Trajectory(t));
        }
    }

    fn handle_command(&mut self, command: Command, inputs: Option<&RawInputs>) {
        self.port.handled += 1;
        let in_fault = self.state.is_fault();
        let uncalibrated = matches!(self.state, ServoState::PoweredOff | ServoState::Calibrating);
        match command {
            Command::Move(trajectory) => {
                if in_fault {
                    return self.port.reject(Rejection::InFault);
                }
                if uncalibrated {
                    return self.port.reject(Rejection::NotCalibrated);
                }
                if self.state == ServoState::Stopping {
                    return self.port.reject(Rejection::InFault);
                }
                if self.state == ServoState::Streaming {
                    return self.port.reject(Rejection::Busy {
                        state: self.state.name(),
                    });
                }
                let start = trajectory.sample(0.0).q;
                for i in 0..N_JOINTS {
                    let d = (start[i] - self.setpoints.setpoint.q[i]).abs();
                    if exceeds(d, 1e-3) {
                        return self.port.reject(Rejection::TrajectoryStartMismatch {
                            joint: i + 1,
                            distance_rad: d,
                        });
                    }
                }
                let count = self.port.heartbeat.count();
                if let Some(old) = self.setpoints.start_trajectory(trajectory, count) {
                    self.port.retire(Retired::Trajectory(old));
                }
                if self.state == ServoState::Moving {
                    self.end_motion(Some(StopCause::Requested));
                }
                self.state = ServoState::Moving;
                self.start_motion();
            }
            Command::Hold | Command::Stop => {
                let is_hold = matches!(command, Command::Hold);
                if is_hold && in_fault {
                    return self.port.reject(Rejection::InFault);
                }
                if is_hold && uncalibrated {
                    return self.port.reject(Rejection::NotCalibrated);
                }
                if matches!(self.state, ServoState::Moving | ServoState::Streaming) {
                    self.pending_stop_cause = Some(StopCause::Requested);
                    self.begin_stop(None, self.clock.now_s());
                }
            }
            Command::Calibrate(options) => self.start_calibration(*options, true, inputs),
            Command::StartStream => match self.state {
                ServoState::Holding => {
                    self.setpoints
                        .start_stream(self.port.stream.read().sequence);
                    self.state = ServoState::Streaming;
                    self.start_motion();
                }
                ServoState::Streaming => {}
                ServoState::Fault { .. } | ServoState::EmergencyStop => {
                    self.port.reject(Rejection::InFault)
                }
                ServoState::PoweredOff | ServoState::Calibrating => {
                    self.port.reject(Rejection::NotCalibrated)
                }
                ServoState::Moving | ServoState::Stopping => self.port.reject(Rejection::Busy {
                    state: self.state.name(),
                }),
            },
            Command::SetController(controller) => {
                let old = self.actuation.switch(controller);
                self.port.retire(Retired::Controller(old));
            }
            Command::Reset => {
                if !in_fault {
                    return self.port.reject(Rejection::NothingToReset);
                }
                let allowed = inputs.is_some_and(|i| i.arm_power_on && !i.estop_pressed);
                if !allowed {
                    return self.port.reject(Rejection::CannotReset);
                }
                self.aftermath.close_for_reset();
                if self.calibration_trusted && self.measurement.calibrated() {
                    if let Some(inputs) = inputs {
                        self.resume_holding(inputs);
                    }
                } else {
                    self.measurement.forget_calibration();
                    self.calibration_trusted = false;
                    self.state = ServoState::PoweredOff;
                }
            }
        }
    }

    fn resume_holding(&mut self, inputs: &RawInputs) {
        self.retire_trajectory();
        self.setpoints.hold_at(self.measurement.q);
        self.actuation.reset();
        self.supervisor.restart(inputs);
        self.state = ServoState::Holding;
    }

    /// Starts a controlled stop (for a fault if `reason` is set).
    fn begin_stop(&mut self, reason: Option<FaultReason>, now: f64) {
        if let Some(run) = self.calibration.as_mut() {
            run.calibrator.stop();
        }
        let moving = matches!(self.state, ServoState::Moving | ServoState::Streaming)
            || self.calibration.is_some();
        self.setpoints
            .begin_stop(now, moving, reason, self.supervisor.limits());
        self.state = ServoState::Stopping;
    }

    /// The supervisor's reaction to this tick's findings, applied.
    fn react(&mut self, findings: &Findings, now: f64) {
        if findings.iter().any(|r| !r.keeps_calibration()) {
            self.calibration_trusted = false;
        }
        let phase = match self.state {
            s if !s.drives_arm() => Phase::NotDriving,
            ServoState::Stopping => Phase::Stopping {
                fault: self.setpoints.stop_fault,
            },
            _ => Phase::Driving,
        };
        match Supervisor::decide(phase, findings) {
            Verdict::Continue => {}
            Verdict::EmergencyStop => {
                if matches!(
                    self.state,
                    ServoState::Fault { .. } | ServoState::EmergencyStop
                ) {
                    return;
                }
                self.begin_record(FaultReason::EmergencyStop, now);
                self.abandon_calibration(FaultReason::EmergencyStop);
                self.retire_trajectory();
                self.state = ServoState::EmergencyStop;
            }
            Verdict::Brake(reason) => self.enter_fault(reason, now),
            Verdict::ControlledStop(reason) => {
                self.begin_record(reason, now);
                if self.state == ServoState::Stopping {
                    // A requested stop becomes a stop for the fault, at its own deceleration.
                    self.setpoints.stop_fault = Some(reason);
                } else {
                    self.begin_stop(Some(reason), now);
                }
            }
        }
    }

    /// Amplifiers off and brakes on from this tick, for `reason`.
    fn enter_fault(&mut self, reason: FaultReason, now: f64) {
        if self.state.is_fault() {
            return;
        }
        if !reason.keeps_calibration() {
            self.calibration_trusted = false;
        }
        self.begin_record(reason, now);
        self.abandon_calibration(reason);
        self.retire_trajectory();
        self.state = ServoState::Fault { reason };
    }

    fn begin_record(&mut self, reason: FaultReason, now: f64) {
        self.aftermath.begin(
            reason,
            now,
            self.state.name(),
            &self.measurement.q,
            &self.measurement.qd,
        );
    }

    /// A calibration under way ends with the fault.
    fn abandon_calibration(&mut self, reason: FaultReason) {
        if self.calibration.is_some() {
            self.end_calibration(Err(calibration_error(&reason)));
        }
    }

    fn start_motion(&mut self) {
        self.pending_stop_cause = None;
        self.motion = MotionStats::start(self.motion.motion_id, self.clock.now_s());
    }

    fn end_motion(&mut self, cause: Option<StopCause>) {
        self.motion.end(cause);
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
        let tick = MotionTick {
            t_s: now,
            dt_s: dt,
            q_des: &self.setpoints.setpoint.q,
            q: &self.measurement.q,
            qd: &self.measurement.qd,
            tau: &self.actuation.tau,
            lateness_us: self.clock.last_lateness_us,
            compute_us: self.clock.last_compute_us,
            missed: self.clock.last_missed,
        };
        self.motion.accumulate(&tick, self.supervisor.limits());
    }

    fn push_log(&mut self, timestamp_ns: u64, lateness_us: f64) {
        let fault = match (self.state, self.setpoints.stop_fault) {
            (ServoState::Fault { reason }, _) => reason.name(),
            (ServoState::EmergencyStop, _) => "emergency-stop",
            (ServoState::Stopping, Some(reason)) => reason.name(),
            _ => "",
        };
        let m = &self.measurement;
        let setpoint = &self.setpoints.setpoint;
        let record = TickRecord {
            tick: self.clock.ticks,
            t_s: timestamp_ns as f64 * 1e-9,
            state: self.state.name(),
            controller: self.actuation.name(),
            q_des: arr(&setpoint.q),
            qd_des: arr(&setpoint.qd),
            qdd_des: arr(&setpoint.qdd),
            q: arr(&m.q),
            qd: arr(&m.qd),
            qdd: arr(&m.qdd),
            error: arr(&(setpoint.q - m.q)),
            tau: arr(&self.actuation.tau),
            dac: self.actuation.dac,
            external_nm: arr(self.supervisor.external_torque_nm()),
            lateness_us,
            compute_us: self.clock.last_compute_us,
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
            arm, log, clock, ..
        } = self;
        drop(log);
        let summary = drain.finish()?;
        Ok((arm, summary, clock.stats))
    }
}

/// What a calibration ended by the supervisor reports.
fn calibration_error(reason: &FaultReason) -> CalibrationError {
    match *reason {
        FaultReason::EmergencyStop => CalibrationError::EmergencyStop,
        FaultReason::ArmPowerLost => CalibrationError::ArmPowerOff,
        FaultReason::AmplifierFault { joint } => {
            CalibrationError::Fault(HwFault::AmplifierFault { joint })
        }
        FaultReason::EncoderJump {
            joint,
            delta_counts,
            limit_counts,
        } => CalibrationError::Fault(HwFault::EncoderJump {
            joint,
            delta_counts,
            limit_counts,
        }),
        other => CalibrationError::Supervisor {
            reason: other.name(),
            message: other.to_string(),
        },
    }
}
