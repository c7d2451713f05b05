//! Commands into the loop and what comes back: the lock-free queues between the loop's thread
//! and everyone else. [`ServoHandle`] is the sending side; `CommandPort` the loop's side,
//! which also hands retired trajectories and controllers back so they are freed outside the
//! real-time thread.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use puma_control::AnyController;
use puma_hw::{CalibrationError, CalibrationOptions, CalibrationReport};
use puma_traj::Trajectory;

use crate::state::Rejection;

/// Commands from the rest of the program. `C` is the loop's controller type.
pub enum Command<C = AnyController> {
    /// Follow a trajectory; it must start at the current setpoint.
    Move(Box<dyn Trajectory>),
    /// Follow a trajectory until the tool touches something: when the force the tool applies
    /// along the guard's direction reaches its threshold, the loop holds the arm where it is
    /// measured and the motion ends with the cause `contact`; the arm's figures of the
    /// approach and the impact are in [`crate::Status::contact`]. Needs a tared wrist sensor.
    MoveUntilContact {
        /// The approach; it must start at the current setpoint.
        trajectory: Box<dyn Trajectory>,
        /// When to stop.
        guard: crate::contact::ContactGuard,
    },
    /// Hold the current setpoint.
    Hold,
    /// Controlled stop along the path, then hold.
    Stop,
    /// Switch controller (bumpless). Boxed so the queue's slots stay small; the loop swaps
    /// the new controller into its own slot and sends the box, holding the old one, back to be
    /// freed outside the tick.
    SetController(Box<C>),
    /// Leave a fault or emergency stop.
    Reset,
    /// Run the power-on calibration (only when powered off); the outcome arrives on the
    /// handle ([`ServoHandle::take_calibration`]).
    Calibrate(Box<CalibrationOptions>),
    /// Start following the teleoperation stream (only when holding); see [`StreamTarget`].
    StartStream,
    /// Zero the wrist sensor's bias over its next `samples` samples (only while holding at
    /// rest); [`crate::WrenchStatus::tared`] tells when it is done.
    Tare {
        /// Samples to average (at 1 kHz, 200 is 0.2 s).
        samples: u32,
    },
    /// Make the motions force-controlled along the target's force axes (`None`: position
    /// control everywhere again, holding where the arm is measured). Kept across trajectories
    /// and holds until replaced; dropped by any stop, fault or power-off, so a stop never
    /// pushes. Needs a tared wrist sensor. Starts a contact phase, as does every motion started
    /// under a force target ([`crate::Status::contact`]).
    SetForceTarget(Option<puma_control::ForceTarget>),
    /// Replace what the mounted tool's sensor carries (mass, centre of mass in the sensor's
    /// frame), as a tool identification found it, in the loop's model and the supervisor's:
    /// the weight compensation of the wrist sensor and the dynamics follow. Only while holding
    /// without a force target; tare again afterwards (the bias was found with the old weight).
    SetToolLoad {
        /// Mass (kg, 0 to 20).
        mass_kg: f64,
        /// Centre of mass in the sensor's frame (m, each within 1 m).
        com_in_sensor_m: [f64; 3],
    },
}

/// What a teleoperation command asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StreamVelocity {
    /// The tool point's twist: linear velocity (m/s) then angular velocity (rad/s), in the
    /// reference set's base axes (the loop maps them into its model's frames).
    Twist([f64; 6]),
    /// Each joint's velocity (rad/s): jogging joint by joint.
    Joint([f64; 6]),
}

impl Default for StreamVelocity {
    fn default() -> Self {
        Self::Twist([0.0; 6])
    }
}

/// One teleoperation command as the loop reads it: the desired twist of the tool point in base
/// axes, or the joints' velocities. A new `sequence` number marks it fresh; the loop stops when
/// it stays the same for longer than the dead-man time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StreamTarget {
    /// Increases with every command written.
    pub sequence: u64,
    /// The velocity asked for.
    pub velocity: StreamVelocity,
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

    pub(crate) fn count(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// An object the loop no longer needs, sent back to be freed by the handle's owner.
pub(crate) enum Retired<C> {
    Trajectory(#[allow(dead_code)] Box<dyn Trajectory>),
    Controller(#[allow(dead_code)] Box<C>),
}

/// The outcome of a calibration asked for by command.
pub(crate) type CalibrationOutcome = Result<CalibrationReport, CalibrationError>;

/// The sending side for commands, and the receiving side for objects the loop retired (so
/// they are freed outside the real-time thread).
pub struct ServoHandle<C = AnyController> {
    commands: rtrb::Producer<Command<C>>,
    retired: rtrb::Consumer<Retired<C>>,
    calibrations: rtrb::Consumer<CalibrationOutcome>,
    stream: triple_buffer::Input<StreamTarget>,
    stream_sequence: u64,
    heartbeat: Heartbeat,
}

impl<C> ServoHandle<C> {
    /// Queues a command (fails, returning it, if the queue is full).
    pub fn send(&mut self, command: Command<C>) -> Result<(), Command<C>> {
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
    pub fn take_calibration(&mut self) -> Option<CalibrationOutcome> {
        self.calibrations.pop().ok()
    }

    /// Writes a fresh teleoperation command (twist of the tool point in base axes: m/s, then
    /// rad/s). Values must be finite; the caller validates them.
    pub fn stream(&mut self, twist: [f64; 6]) {
        self.stream_velocity(StreamVelocity::Twist(twist));
    }

    /// Writes a fresh teleoperation command of either kind. Values must be finite; the caller
    /// validates them (the loop caps the speeds it asks for at the stream's limits).
    pub fn stream_velocity(&mut self, velocity: StreamVelocity) {
        self.stream_sequence += 1;
        self.stream.write(StreamTarget {
            sequence: self.stream_sequence,
            velocity,
        });
    }

    /// The heartbeat the loop watches (see [`crate::ServoConfig::heartbeat_timeout_s`]).
    pub fn heartbeat(&self) -> Heartbeat {
        self.heartbeat.clone()
    }
}

/// The loop's side of the queues, with the counts a sender reads in the status.
pub(crate) struct CommandPort<C> {
    pub commands: rtrb::Consumer<Command<C>>,
    retired: rtrb::Producer<Retired<C>>,
    calibrations: rtrb::Producer<CalibrationOutcome>,
    pub stream: triple_buffer::Output<StreamTarget>,
    pub heartbeat: Heartbeat,
    /// The last rejected command and why.
    pub last_rejection: Option<Rejection>,
    /// Commands rejected so far.
    pub rejected: u64,
    /// Commands taken from the queue so far.
    pub handled: u64,
    /// Retired objects freed in the loop because nobody collected them.
    pub freed_in_loop: u64,
}

impl<C> CommandPort<C> {
    /// The two ends.
    pub fn new() -> (CommandPort<C>, ServoHandle<C>) {
        let (command_tx, commands) = rtrb::RingBuffer::new(64);
        let (retired, retired_rx) = rtrb::RingBuffer::new(64);
        let (calibrations, calibrations_rx) = rtrb::RingBuffer::new(4);
        let (stream_tx, stream) = triple_buffer::triple_buffer(&StreamTarget::default());
        let heartbeat = Heartbeat::default();
        (
            CommandPort {
                commands,
                retired,
                calibrations,
                stream,
                heartbeat: heartbeat.clone(),
                last_rejection: None,
                rejected: 0,
                handled: 0,
                freed_in_loop: 0,
            },
            ServoHandle {
                commands: command_tx,
                retired: retired_rx,
                calibrations: calibrations_rx,
                stream: stream_tx,
                stream_sequence: 0,
                heartbeat,
            },
        )
    }

    pub fn reject(&mut self, why: Rejection) {
        self.last_rejection = Some(why);
        self.rejected += 1;
    }

    pub fn retire(&mut self, object: Retired<C>) {
        if let Err(rtrb::PushError::Full(r)) = self.retired.push(object) {
            // Nobody is collecting: free it here, and count it.
            drop(r);
            self.freed_in_loop += 1;
        }
    }

    pub fn report_calibration(&mut self, outcome: CalibrationOutcome) {
        // A full queue means nobody asked for four results: the newest is dropped.
        let _ = self.calibrations.push(outcome);
    }
}
