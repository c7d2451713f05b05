//! The link from the task layer to the control node: a trait, so that the same tasks run
//! against a servo loop in this process ([`LocalArm`]) or one across the network.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use puma_control::{AnyController, ControllerSet};
use puma_servo::{Command, Heartbeat, ServoHandle, ServoThread, StatusReader};

use crate::error::TaskError;
use crate::wire::{rejection_text, ArmState, CalibrationSummary, ControlAck, ControlRequest};

/// What a task needs of the control node.
pub trait ArmLink: Send {
    /// The newest state.
    fn state(&mut self) -> Result<ArmState, TaskError>;
    /// Sends a request and waits until the loop has taken or refused it (a calibration: until
    /// it is done).
    fn request(&mut self, request: &ControlRequest) -> Result<ControlAck, TaskError>;
    /// Tells the control node this commander is alive (while a trajectory it sent runs).
    fn beat(&mut self);
    /// Streams a twist of the tool point in base axes (m/s, then rad/s; finite, the caller
    /// validates) through the loop's teleoperation path, with its dead-man, speed and
    /// acceleration shaping and the supervisor; starts the stream if the arm is holding.
    fn stream(&mut self, twist: [f64; 6]) -> Result<(), TaskError>;
}

/// How long the loop may take to pick up a command before the link gives up (s).
const COMMAND_TIMEOUT: Duration = Duration::from_secs(2);
/// Longest calibration waited for.
const CALIBRATION_TIMEOUT: Duration = Duration::from_secs(300);

/// A servo loop running on a thread of this process. Shareable (`&self` everywhere): the
/// command side and the status side have locks of their own, held for microseconds, and never
/// by the loop itself.
///
/// `C` is the loop's controller set: the crate's controllers by default, or
/// [`puma_control::Extended`] with a lab's own, which the task API's `controller` request
/// then selects by name like the built-in ones.
pub struct LocalArm<C = AnyController> {
    thread: Mutex<Option<ServoThread>>,
    handle: Mutex<ServoHandle<C>>,
    status: Mutex<StatusReader>,
    heartbeat: Heartbeat,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic while holding one of these locks leaves plain data behind: keep going.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl<C: ControllerSet + From<AnyController>> LocalArm<C> {
    /// Wraps a running loop thread.
    pub fn new(thread: ServoThread, handle: ServoHandle<C>, status: StatusReader) -> Self {
        let heartbeat = handle.heartbeat();
        Self {
            thread: Mutex::new(Some(thread)),
            handle: Mutex::new(handle),
            status: Mutex::new(status),
            heartbeat,
        }
    }

    /// The raw newest loop status.
    pub fn status(&self) -> puma_servo::Status {
        lock(&self.status).read()
    }

    /// The heartbeat the loop watches (for a network node relaying a remote commander's).
    pub fn heartbeat(&self) -> Heartbeat {
        self.heartbeat.clone()
    }

    /// Writes a teleoperation command and starts streaming if the arm is holding. The twist
    /// must be finite (the caller validates).
    pub fn stream(&self, twist: [f64; 6]) -> Result<(), TaskError> {
        self.stream_velocity(puma_servo::StreamVelocity::Twist(twist))
    }

    /// Writes a teleoperation command of either kind (a twist, or joint velocities) and starts
    /// streaming if the arm is holding. Values must be finite (the caller validates).
    pub fn stream_velocity(&self, velocity: puma_servo::StreamVelocity) -> Result<(), TaskError> {
        lock(&self.handle).stream_velocity(velocity);
        let s = self.status();
        if s.state == puma_servo::ServoState::Streaming {
            return Ok(());
        }
        self.command(Command::StartStream).map(|_| ())
    }

    /// Stops the loop thread (controlled stop, amplifiers off, brakes on, logs drained).
    pub fn shutdown(&self) -> std::io::Result<Option<puma_servo::ServoRunSummary>> {
        let thread = lock(&self.thread).take();
        match thread {
            Some(t) => t.shutdown().map(Some),
            None => Ok(None),
        }
    }

    /// Waits (at most the command timeout) until the published status satisfies `done`, and
    /// returns that status; on timeout the error says the loop did not `what`.
    fn wait_for_state(
        &self,
        what: &str,
        done: impl Fn(&puma_servo::Status) -> bool,
    ) -> Result<puma_servo::Status, TaskError> {
        let started = Instant::now();
        loop {
            let now = self.status();
            if done(&now) {
                return Ok(now);
            }
            if lock(&self.thread).as_ref().is_none_or(|t| !t.is_running()) {
                return Err(TaskError::link("the servo loop is not running"));
            }
            if started.elapsed() > COMMAND_TIMEOUT {
                return Err(TaskError::link(format!(
                    "the servo loop did not {what} within {} s",
                    COMMAND_TIMEOUT.as_secs()
                )));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    /// Sends a command and waits until the loop has taken it; a refusal is an error.
    pub fn command(&self, command: Command<C>) -> Result<(), TaskError> {
        // One sender at a time, so that the counters below describe this command.
        let mut handle = lock(&self.handle);
        let before = self.status();
        if handle.send(command).is_err() {
            return Err(TaskError::busy("the servo loop's command queue is full"));
        }
        let now = self.wait_for_state("take the command", |now| {
            now.commands_handled > before.commands_handled
        })?;
        if now.rejected_commands > before.rejected_commands {
            let why = now
                .last_rejection
                .as_ref()
                .map(rejection_text)
                .unwrap_or_else(|| "refused".into());
            return Err(TaskError::rejected(why));
        }
        Ok(())
    }
}

/// The link to a [`LocalArm`], which others (e.g. a network node serving it too) may share.
impl<C: ControllerSet + From<AnyController>> ArmLink for Arc<LocalArm<C>> {
    fn state(&mut self) -> Result<ArmState, TaskError> {
        Ok(LocalArm::state(self))
    }

    fn request(&mut self, request: &ControlRequest) -> Result<ControlAck, TaskError> {
        LocalArm::request(self, request)
    }

    fn beat(&mut self) {
        self.heartbeat.beat();
    }

    fn stream(&mut self, twist: [f64; 6]) -> Result<(), TaskError> {
        LocalArm::stream(self, twist)
    }
}

impl<C> Drop for LocalArm<C> {
    fn drop(&mut self) {
        // Stops the loop thread as `shutdown` does.
        if let Some(t) = lock(&self.thread).take() {
            let _ = t.shutdown();
        }
    }
}

impl<C: ControllerSet + From<AnyController>> LocalArm<C> {
    /// The newest state, as published.
    pub fn state(&self) -> ArmState {
        ArmState::from_status(&self.status())
    }

    /// Carries out a control request: see [`ArmLink::request`].
    pub fn request(&self, request: &ControlRequest) -> Result<ControlAck, TaskError> {
        if let ControlRequest::Tare { samples } = request {
            let tare = self.tare(*samples)?;
            let status = self.status();
            return Ok(ControlAck {
                version: crate::wire::API_VERSION,
                motion_id: status.motion.motion_id,
                ticks: status.ticks,
                calibration: None,
                tare: Some(tare),
            });
        }
        let calibration = self.request_inner(request)?;
        let status = self.status();
        Ok(ControlAck {
            version: crate::wire::API_VERSION,
            motion_id: status.motion.motion_id,
            ticks: status.ticks,
            calibration,
            tare: None,
        })
    }

    /// Zeroes the wrist sensor's bias and waits until the loop has averaged its samples (at
    /// most 10 s beyond their own time); a tare the loop dropped because the arm moved is an
    /// error.
    fn tare(&self, samples: u32) -> Result<crate::wire::TareSummary, TaskError> {
        if !(10..=10_000).contains(&samples) {
            return Err(TaskError::invalid(
                "samples",
                format!("{samples}: expected 10 to 10000"),
            ));
        }
        let before = self.status().wrench.tares_done;
        self.command(Command::Tare { samples })?;
        let started = Instant::now();
        let limit = Duration::from_secs(10) + Duration::from_millis(samples as u64);
        loop {
            let status = self.status();
            if status.wrench.tares_done > before {
                return Ok(crate::wire::TareSummary {
                    samples,
                    bias: status.wrench.bias,
                });
            }
            if !status.wrench.taring {
                return Err(TaskError::fault(
                    "tare dropped: the arm moved or stopped holding before the samples were in",
                ));
            }
            if started.elapsed() > limit {
                return Err(TaskError::link(format!(
                    "the tare did not finish in {} s",
                    limit.as_secs()
                )));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn request_inner(
        &self,
        request: &ControlRequest,
    ) -> Result<Option<CalibrationSummary>, TaskError> {
        match request {
            ControlRequest::Calibrate => {
                match self.command(Command::Calibrate(Box::default())) {
                    Ok(()) => {}
                    Err(e) if e.message == "already calibrated" => {
                        return Ok(Some(CalibrationSummary {
                            already_calibrated: true,
                            duration_s: 0.0,
                            joints: Vec::new(),
                        }))
                    }
                    Err(e) => return Err(e),
                }
                let started = Instant::now();
                loop {
                    let outcome = lock(&self.handle).take_calibration();
                    if let Some(outcome) = outcome {
                        // The loop hands the outcome over inside its tick and publishes that
                        // tick's status after it: the reply waits for the status that shows
                        // the calibration over, so a task sent next sees the arm holding.
                        self.wait_for_state("publish the calibration's end", |s| {
                            s.state != puma_servo::ServoState::Calibrating
                        })?;
                        return match outcome {
                            Ok(report) => {
                                let summary = CalibrationSummary {
                                    already_calibrated: false,
                                    duration_s: report.duration_s,
                                    joints: report
                                        .joints
                                        .iter()
                                        .map(|j| match j {
                                            Some(Ok(c)) => Ok(c.offset_counts),
                                            Some(Err(e)) => Err(e.to_string()),
                                            None => Err("not selected".into()),
                                        })
                                        .collect(),
                                };
                                if report.all_ok() {
                                    Ok(Some(summary))
                                } else {
                                    let refused: Vec<String> = summary
                                        .joints
                                        .iter()
                                        .enumerate()
                                        .filter_map(|(i, j)| {
                                            j.as_ref()
                                                .err()
                                                .map(|e| format!("joint {}: {e}", i + 1))
                                        })
                                        .collect();
                                    Err(TaskError::fault(format!(
                                        "calibration refused: {}",
                                        refused.join("; ")
                                    )))
                                }
                            }
                            Err(e) => Err(TaskError::fault(format!("calibration failed: {e}"))),
                        };
                    }
                    if started.elapsed() > CALIBRATION_TIMEOUT {
                        return Err(TaskError::link("calibration did not finish in 300 s"));
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
            ControlRequest::Follow { path } => {
                let path = path.to_path()?;
                self.command(Command::Move(Box::new(path))).map(|_| None)
            }
            ControlRequest::FollowUntilContact { path, guard } => {
                let path = path.to_path()?;
                self.command(Command::MoveUntilContact {
                    trajectory: Box::new(path),
                    guard: *guard,
                })
                .map(|_| None)
            }
            ControlRequest::ForceTarget { target } => {
                let target = target.as_ref().map(|t| t.to_target()).transpose()?;
                self.command(Command::SetForceTarget(target)).map(|_| None)
            }
            ControlRequest::ToolLoad {
                mass_kg,
                com_in_sensor_m,
            } => self
                .command(Command::SetToolLoad {
                    mass_kg: *mass_kg,
                    com_in_sensor_m: *com_in_sensor_m,
                })
                .map(|_| None),
            ControlRequest::Hold => self.command(Command::Hold).map(|_| None),
            // `request` answers a tare with its summary; here only its success counts.
            ControlRequest::Tare { samples } => self.tare(*samples).map(|_| None),
            ControlRequest::Stop => self.command(Command::Stop).map(|_| None),
            ControlRequest::Controller { controller } => {
                let c: Box<C> = Box::new(controller.build_in::<C>()?);
                self.command(Command::SetController(c)).map(|_| None)
            }
            ControlRequest::Reset => self.command(Command::Reset).map(|_| None),
        }
    }
}
