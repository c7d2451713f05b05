//! The loop's states, why a command was refused, and why a motion ended early: the words the
//! rest of the program (tasks, the network, the command line) reads the loop in.
//!
//! ```text
//!  PoweredOff --calibrate--> Calibrating --ok--> Holding <--end of motion-- Moving
//!      ^                         |                |  ^  \---Move--------------^  |
//!      | reset (offsets lost)    | fault          |  |                           |
//!      |                         v        Stop/fault |  stop done (no fault)     |
//!  Fault <--stop done (fault) / immediate fault-- Stopping <--Stop / fault-------+
//!  EmergencyStop <-- e-stop (any state); Fault/EmergencyStop --reset--> Holding
//! ```
//!
//! Motion is only possible when calibrated; a fault needs an explicit reset.

use serde::Serialize;

use crate::safety::FaultReason;

/// The loop's states.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "kebab-case")]
pub enum ServoState {
    /// Not calibrated: amplifiers off, brakes on; only calibration is possible.
    PoweredOff,
    /// Running the power-on calibration (under the supervisor, as every driven state).
    Calibrating,
    /// Servoing a fixed pose.
    Holding,
    /// Following a trajectory.
    Moving,
    /// Following a stream of Cartesian velocity commands (teleoperation) through the
    /// singularity-robust inverse Jacobian; stops by itself when the stream goes stale.
    Streaming,
    /// Decelerating to rest (on request or for a fault; along the path when there is one).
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

    /// Every state's name, as [`ServoState::name`] gives them.
    pub const NAMES: [&'static str; 8] = [
        "powered-off",
        "calibrating",
        "holding",
        "moving",
        "streaming",
        "stopping",
        "fault",
        "emergency-stop",
    ];

    /// A fault or an emergency stop: only a reset leaves it.
    pub fn is_fault(&self) -> bool {
        matches!(self, ServoState::Fault { .. } | ServoState::EmergencyStop)
    }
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
