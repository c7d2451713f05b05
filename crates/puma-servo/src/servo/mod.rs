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

use puma_control::{AnyController, ContactInput, ControlInput, Controller, ForceTarget};
use puma_hw::{
    ArmIo, CalibrationError, CalibrationOptions, CalibrationReport, CalibrationStep, Calibrator,
    Conversion, CycleClock, IoConfig, IoError, RawInputs, RawOutputs, N_JOINTS,
};
use puma_model::{JointVector, Model};
use serde::Serialize;

use crate::actuation::Actuation;
use crate::aftermath::{Aftermath, FaultRecord};
use crate::clock::TickClock;
use crate::command::{CalibrationOutcome, Command, CommandPort, Retired, ServoHandle};
use crate::config::ServoConfig;
use crate::contact::{
    ContactGuard, ContactPhaseKind, ContactStats, ContactTick, Pressing, GUARD_TICKS,
};
use crate::figures::{MotionStats, MotionTick};
use crate::log::{log_ring, LogDrain, LogProducer, LogSummary, TickRecord};
use crate::measure::Measurement;
use crate::safety::{FaultReason, SafetyLimits, ViolationSet};
use crate::setpoint::{SetpointEvent, SetpointGenerator};
use crate::state::{Rejection, ServoState, StopCause, StopCauseName};
use crate::stats::TimingStats;
use crate::supervisor::{Observation, Supervisor};
use crate::wrench::{WrenchMeasurement, WrenchStatus};

mod calibration;
mod commands;
mod reaction;

/// A snapshot of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Status {
    /// Arm clock time (s).
    pub t_s: f64,
    /// The loop's state machine: powered off, calibrating, holding, moving, streaming,
    /// stopping, fault (with its reason) or emergency stop.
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
    /// The current or last motion's figures.
    pub motion: MotionStats,
    /// Why the current or last motion ended early, with its data (the figures carry its name).
    pub stop_cause: Option<StopCause>,
    /// Log records dropped so far because the ring was full.
    pub log_dropped: u64,
    /// The current or last fault and what became of the arm after it.
    pub last_fault: Option<FaultRecord>,
    /// The violations the supervisor found this tick.
    pub violations: ViolationSet,
    /// The wrist sensor: its reading, tare and the contact wrench.
    pub wrench: WrenchStatus,
    /// Whether the motion is force-controlled (a force target is set).
    pub force_controlled: bool,
    /// The current or last contact phase's figures (a guarded move, or a force-controlled
    /// phase).
    pub contact: ContactStats,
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
pub struct ServoLoop<A: ArmIo + CycleClock, C: Controller = AnyController> {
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
    actuation: Actuation<C>,
    calibration: Option<CalibrationRun>,
    /// The outcome of the last calibration run by [`ServoLoop::calibrate`].
    calibration_outcome: Option<CalibrationOutcome>,
    port: CommandPort<C>,
    handle: Option<ServoHandle<C>>,
    clock: TickClock,
    log: LogProducer,
    drain: Option<LogDrain>,
    motion: MotionStats,
    /// Why the last motion ended early, with its data.
    stop_cause: Option<StopCause>,
    pending_stop_cause: Option<StopCause>,
    aftermath: Aftermath,
    violations: ViolationSet,
    /// The wrist sensor's measurement.
    wrench: WrenchMeasurement,
    /// The force target of the motions, while they are force-controlled.
    force_target: Option<ForceTarget>,
    /// The guard of the guarded move under way, and the ticks in a row at its threshold.
    guard: Option<ContactGuard>,
    guard_ticks: u32,
    /// The current or last contact phase's figures, and how it presses while it is active.
    contact: ContactStats,
    pressing: Option<Pressing>,
}

fn arr(v: &JointVector) -> [f64; N_JOINTS] {
    (*v).into()
}

impl<A: ArmIo + CycleClock, C: Controller> ServoLoop<A, C> {
    /// A loop over `arm`, starting powered off (uncalibrated). `model` is the controllers'
    /// model (nominal, whatever the true arm is); `io` the arm's I/O constants.
    pub fn new(
        arm: A,
        model: Model,
        io: &IoConfig,
        controller: C,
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
        // The URDF `puma export urdf` writes, so a log replays the arm in 3D.
        let ros = match config.log.mcap {
            Some(_) => {
                let urdf =
                    puma_export::urdf::urdf(&model, &puma_export::ExportLimits::supervisor(io))
                        .map_err(std::io::Error::other)?;
                Some(crate::log::RosTopics::new(model.clone(), urdf))
            }
            None => None,
        };
        let (log, drain) = log_ring(config.log_capacity, config.log.clone(), ros)?;
        let (port, handle) = CommandPort::new();
        let clock = TickClock::new(
            config.rate_hz,
            // An arm that does not wait for the loop (a real card) is late whenever the loop
            // is: its lateness is measured whether or not the loop runs at real-time priority.
            config.realtime || !arm.plant_waits_for_loop(),
            arm.now_ns(),
            config.miss_threshold_us,
        );
        Ok(Self {
            supervisor: Supervisor::new(
                limits,
                &conversion,
                &model,
                config.rate_hz,
                config.velocity_filter_hz,
            ),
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
            actuation: Actuation::new(controller, config.bumpless_time_constant_s),
            calibration: None,
            calibration_outcome: None,
            port,
            handle: Some(handle),
            clock,
            log,
            drain: Some(drain),
            motion: MotionStats::empty(),
            stop_cause: None,
            pending_stop_cause: None,
            violations: ViolationSet::EMPTY,
            wrench: WrenchMeasurement::new(config.wrench_sensor.clone()),
            force_target: None,
            guard: None,
            guard_ticks: 0,
            contact: ContactStats::default(),
            pressing: None,
            config,
        })
    }

    /// The command handle (once).
    pub fn take_handle(&mut self) -> Option<ServoHandle<C>> {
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

    /// The last tick as the motion figures take it, for figures over a window of one's own
    /// with [`MotionStats::accumulate`] (the experiment's phases): the same inputs the loop
    /// accumulates into [`Status::motion`], the compute time being the latest measured.
    pub fn last_tick(&self) -> MotionTick {
        self.motion_tick(self.clock.now_s(), self.clock.last_period_s)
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
            stop_cause: self.stop_cause,
            log_dropped: self.log.dropped(),
            last_fault: self.aftermath.record().copied(),
            violations: self.violations,
            wrench: *self.wrench.status(),
            force_controlled: self.force_target.is_some(),
            contact: self.contact,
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

    /// Handles a command from the loop's own thread (bypassing the queue), e.g. the stop at
    /// shutdown.
    pub(crate) fn push_own_command(&mut self, command: Command<C>) {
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
        let mut inputs = match self.arm.read_inputs() {
            Ok(inputs) => inputs,
            Err(e) => return self.io_failure(&e, tick_start, lateness_us),
        };
        let dt = self.clock.measure_period(inputs.timestamp_ns);
        let now = self.clock.now_s();

        while let Ok(command) = self.port.commands.pop() {
            let reset = matches!(command, Command::Reset);
            self.handle_command(command, Some(&inputs));
            if reset && !self.state.is_fault() {
                // The reset re-armed the card (ArmIo::reset_fault): this tick's reading of its
                // watchdog predates it.
                inputs.card_watchdog_bitten = false;
            }
        }

        // A sample repeated by the driver (the card's reply lost this tick) is no new
        // measurement: the encoders and the velocity filter skip it rather than read a stop.
        let encoder_fault = if self.clock.sample_is_fresh() {
            self.measurement
                .update(&inputs, self.clock.sample_period_s())
        } else {
            None
        };
        if encoder_fault.is_some() {
            self.calibration_trusted = false;
        }
        let calibration_torque = self.advance_setpoint(&inputs, dt, now);
        self.wrench
            .update(&inputs, now, &self.model, &self.measurement.q);
        if self.wrench.taring()
            && (self.state != ServoState::Holding
                || self.measurement.qd.amax() > self.config.rest_speed_rad_s)
        {
            // A tare needs the arm at rest: it starts again when asked again.
            self.wrench.abort_tare();
        }
        if !matches!(
            self.state,
            ServoState::Holding | ServoState::Moving | ServoState::Streaming
        ) {
            // Stops, faults and power-off drop the force target: a stop never pushes.
            self.force_target = None;
            self.guard = None;
        }
        self.watch_guard();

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
            wrench: self.wrench.status(),
            contact_on_tool: self.wrench.on_tool_base(),
            // A guarded move relies on the sensor as much as a force-controlled one.
            force_controlled: self.force_target.is_some() || self.guard.is_some(),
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
        self.account_contact(now, dt);
        self.push_log(inputs.timestamp_ns, lateness_us);
        self.account_motion(now, dt);
        self.clock.end_tick(tick_start);
    }

    /// Ends a guarded move whose guard tripped this tick: the arm held where it is measured,
    /// the motion's cause `contact`.
    fn watch_guard(&mut self) {
        let Some(guard) = self.guard else { return };
        if self.state != ServoState::Moving {
            self.guard = None;
            return;
        }
        let stale_limit_s = self.supervisor.limits().wrench_stale_s;
        let Some(applied) = self.wrench.applied(stale_limit_s) else {
            return;
        };
        let force_n = guard.force_along(&applied);
        self.guard_ticks = if force_n >= guard.threshold_n {
            self.guard_ticks + 1
        } else {
            0
        };
        if self.guard_ticks >= GUARD_TICKS {
            self.guard = None;
            self.retire_trajectory();
            self.setpoints.hold_at(self.measurement.q);
            self.state = ServoState::Holding;
            self.pending_stop_cause = Some(StopCause::ContactMade { force_n });
        }
    }

    /// Starts a contact phase pressing as `pressing` (a guarded move or a force target).
    fn start_contact_phase(&mut self, pressing: Pressing) {
        let kind = match pressing {
            Pressing::Guard(_) => ContactPhaseKind::Guarded,
            Pressing::Target(_) => ContactPhaseKind::ForceControlled,
        };
        self.contact =
            ContactStats::start(self.contact.phase_id, kind, &pressing, self.clock.now_s());
        self.pressing = Some(pressing);
    }

    fn end_contact_phase(&mut self) {
        self.contact.end();
        self.pressing = None;
    }

    /// Adds this tick to the contact phase's figures while the loop drives the arm; a phase
    /// ends when the arm is no longer driven, or a force-controlled one when its target was
    /// dropped (a stop, a fault).
    fn account_contact(&mut self, now: f64, dt: f64) {
        let Some(pressing) = self.pressing else {
            return;
        };
        let target_dropped = matches!(pressing, Pressing::Target(_)) && self.force_target.is_none();
        if !self.state.drives_arm() || target_dropped {
            return self.end_contact_phase();
        }
        let tick = ContactTick {
            t_s: now,
            dt_s: dt,
            q: &self.measurement.q,
            q_des: &self.setpoints.setpoint.q,
            tau_nm: &self.actuation.tau,
            applied: self.wrench.applied(self.supervisor.limits().wrench_stale_s),
        };
        self.contact.accumulate(&tick, &pressing, &self.model);
    }

    /// The card did not answer: amplifiers off and brakes on (as far as the card still
    /// listens), the fault recorded (named after the driver's error) and the tick logged with
    /// the last measurement.
    fn io_failure(&mut self, error: &IoError, tick_start: Instant, lateness_us: f64) {
        let now = self.clock.now_s();
        let reason = match *error {
            IoError::LinkLost { consecutive, limit } => {
                FaultReason::IoLinkLost { consecutive, limit }
            }
            IoError::Encoder { joint, .. } => FaultReason::EncoderSignal { joint },
            IoError::Timeout { .. } | IoError::Device(_) => FaultReason::IoFailure,
        };
        self.enter_fault(reason, now);
        self.violations = ViolationSet::EMPTY;
        self.violations.insert(&reason);
        self.actuation.tau = JointVector::zeros();
        self.actuation.dac = [0; N_JOINTS];
        let _ = self.arm.write_outputs(&RawOutputs::SAFE);
        let t_ns = self.clock.last_timestamp_ns.unwrap_or(0);
        // No measurement this tick, so no time over which the actuators did work.
        self.clock.last_period_s = 0.0;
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
            contact: ContactInput {
                applied: self.wrench.applied(self.supervisor.limits().wrench_stale_s),
                target: self.force_target,
            },
        };
        let limit = JointVector::from(self.supervisor.limits().max_torque_nm);
        self.actuation.request(&self.model, &input, &limit)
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

    fn retire_trajectory(&mut self) {
        if let Some(t) = self.setpoints.trajectory.take() {
            self.port.retire(Retired::Trajectory(t));
        }
    }

    /// Starts a controlled stop (for a fault if `reason` is set).
    fn begin_stop(&mut self, reason: Option<FaultReason>, now: f64) {
        // A stop never pushes: the force target goes with the motion.
        self.force_target = None;
        self.guard = None;
        if let Some(run) = self.calibration.as_mut() {
            run.calibrator.stop();
        }
        let moving = matches!(self.state, ServoState::Moving | ServoState::Streaming)
            || self.calibration.is_some();
        self.setpoints
            .begin_stop(now, moving, reason, self.supervisor.limits());
        self.state = ServoState::Stopping;
    }

    fn start_motion(&mut self) {
        self.pending_stop_cause = None;
        self.stop_cause = None;
        self.motion = MotionStats::start(self.motion.motion_id, self.clock.now_s());
    }

    fn end_motion(&mut self, cause: Option<StopCause>) {
        self.motion.end(cause.as_ref().map(StopCauseName::from));
        self.stop_cause = cause;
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
        let tick = self.motion_tick(now, dt);
        self.motion.accumulate(&tick, self.supervisor.limits());
    }

    /// The tick's figures input at arm time `t_s`, `dt_s` after the previous tick.
    fn motion_tick(&self, t_s: f64, dt_s: f64) -> MotionTick {
        MotionTick {
            t_s,
            dt_s,
            q_des_rad: arr(&self.setpoints.setpoint.q),
            q_rad: arr(&self.measurement.q),
            qd_rad_s: arr(&self.measurement.qd),
            tau_nm: arr(&self.actuation.tau),
            lateness_us: self.clock.last_lateness_us,
            compute_us: self.clock.last_compute_us,
            missed: self.clock.last_missed,
        }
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
            violations: self.violations.bits(),
            wrench_reading: self.wrench.status().reading,
            wrench_applied: self.wrench.status().applied_base,
            force_controlled: self.force_target.is_some(),
            in_contact: self.contact.active && self.contact.in_contact,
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
