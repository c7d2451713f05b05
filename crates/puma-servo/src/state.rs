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

use serde::{Deserialize, Serialize};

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
        /// The fault that stopped the arm, with its joint, value and limit.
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
    /// The arm is in a fault or emergency stop, or stopping; reset first (once stopped).
    InFault {
        /// The state the loop was in: `fault`, `emergency-stop` or `stopping`.
        state: &'static str,
        /// The fault, when the loop is in one or stopping for one.
        fault: Option<FaultReason>,
    },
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
    /// A wrist-sensor command, and no sensor's samples arrive with the arm's inputs.
    NoWrenchSensor,
    /// A force target before the wrist sensor's bias was zeroed (tare first).
    NotTared,
    /// A force target with a non-finite number or a task frame that is not a rotation.
    InvalidForceTarget,
    /// A contact guard whose direction is not a unit vector or whose threshold is not a
    /// finite positive force.
    InvalidContactGuard,
    /// A tool load while no tool is mounted on the loop's model.
    NoToolMounted,
    /// A tool load with a mass outside 0 to 20 kg or a centre of mass not finite or beyond 1 m.
    InvalidToolLoad,
    /// A tare while the arm moves: the tare needs the arm held at rest.
    NotAtRest {
        /// The fastest joint's speed (rad/s).
        speed_rad_s: f64,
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
        /// The fault the supervisor found, with its joint, value and limit.
        reason: FaultReason,
    },
    /// A guarded move's guard tripped: the tool touched something and the loop holds the arm
    /// where it was (the move's goal, not a failure).
    ContactMade {
        /// The force along the guard's direction that tripped it (N).
        force_n: f64,
    },
}

impl StopCause {
    /// The names of the causes that are not faults, as [`StopCause::name`] gives them.
    pub const NAMES: [&'static str; 4] =
        ["requested", "heartbeat-lost", "deadman-timeout", "contact"];

    /// Stable name: `requested`, `heartbeat-lost`, `deadman-timeout`, `contact`, or the fault's name (one
    /// of [`FaultReason::NAMES`]).
    pub fn name(&self) -> &'static str {
        match self {
            StopCause::Requested => "requested",
            StopCause::HeartbeatLost { .. } => "heartbeat-lost",
            StopCause::DeadmanTimeout { .. } => "deadman-timeout",
            StopCause::Fault { reason } => reason.name(),
            StopCause::ContactMade { .. } => "contact",
        }
    }
}

/// The name of a [`StopCause`], as the motion figures carry it: `Copy` and without heap, so
/// the tick can set it, and serialized as the bare name. Deserializing accepts only the known
/// names (those of [`StopCause::NAMES`] and [`FaultReason::NAMES`]); an unknown one is an error
/// that names it, so a reader never carries a cause the loop cannot have given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StopCauseName(&'static str);

impl StopCauseName {
    /// The known name equal to `name`, if there is one.
    pub fn from_name(name: &str) -> Option<Self> {
        StopCause::NAMES
            .iter()
            .chain(FaultReason::NAMES.iter())
            .find(|n| **n == name)
            .map(|n| StopCauseName(n))
    }

    /// The name.
    pub fn as_str(&self) -> &'static str {
        self.0
    }

    /// Whether it names a fault (rather than a request, a lost heartbeat or the dead-man).
    pub fn is_fault(&self) -> bool {
        FaultReason::NAMES.contains(&self.0)
    }
}

impl From<&StopCause> for StopCauseName {
    fn from(cause: &StopCause) -> Self {
        StopCauseName(cause.name())
    }
}

impl std::fmt::Display for StopCauseName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

impl PartialEq<str> for StopCauseName {
    fn eq(&self, other: &str) -> bool {
        self.0 == other
    }
}

impl PartialEq<&str> for StopCauseName {
    fn eq(&self, other: &&str) -> bool {
        self.0 == *other
    }
}

impl Serialize for StopCauseName {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.0)
    }
}

impl<'de> Deserialize<'de> for StopCauseName {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Name;
        impl serde::de::Visitor<'_> for Name {
            type Value = StopCauseName;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("the name of a stop cause")
            }
            fn visit_str<E: serde::de::Error>(self, name: &str) -> Result<StopCauseName, E> {
                StopCauseName::from_name(name).ok_or_else(|| {
                    E::custom(format!(
                        "unknown stop cause {name:?} (expected one of {}, {})",
                        StopCause::NAMES.join(", "),
                        FaultReason::NAMES.join(", ")
                    ))
                })
            }
        }
        deserializer.deserialize_str(Name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stop_cause_has_a_name_the_reader_accepts() {
        let causes = [
            StopCause::Requested,
            StopCause::HeartbeatLost { silent_s: 0.2 },
            StopCause::DeadmanTimeout { timeout_s: 0.1 },
            StopCause::Fault {
                reason: FaultReason::ArmPowerLost,
            },
            StopCause::ContactMade { force_n: 2.1 },
        ];
        for cause in &causes {
            let name = StopCauseName::from(cause);
            let json = serde_json::to_string(&name).unwrap();
            assert_eq!(json, format!("\"{}\"", cause.name()));
            let back: StopCauseName = serde_json::from_str(&json).unwrap();
            assert_eq!(back, name);
            assert_eq!(
                back.is_fault(),
                matches!(cause, StopCause::Fault { .. }),
                "{name}"
            );
        }
        for name in StopCause::NAMES.iter().chain(FaultReason::NAMES.iter()) {
            assert_eq!(StopCauseName::from_name(name).unwrap(), *name);
        }
    }

    #[test]
    fn an_unknown_stop_cause_is_refused_by_name() {
        let err = serde_json::from_str::<StopCauseName>("\"tired\"").unwrap_err();
        let message = err.to_string();
        assert!(
            message.contains("unknown stop cause \"tired\""),
            "{message}"
        );
        assert!(message.contains("deadman-timeout"), "{message}");
        assert!(serde_json::from_str::<StopCauseName>("3").is_err());
    }
}
