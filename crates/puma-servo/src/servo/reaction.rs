//! The supervisor's verdicts applied to the state machine: a controlled stop, the brakes now, or
//! the emergency stop, with the fault's record started.

use puma_control::Controller;
use puma_hw::{ArmIo, CycleClock};

use super::ServoLoop;
use crate::safety::FaultReason;
use crate::state::ServoState;
use crate::supervisor::{Findings, Phase, Supervisor, Verdict};

impl<A: ArmIo + CycleClock, C: Controller> ServoLoop<A, C> {
    /// The supervisor's reaction to this tick's findings, applied.
    pub(super) fn react(&mut self, findings: &Findings, now: f64) {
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
    pub(super) fn enter_fault(&mut self, reason: FaultReason, now: f64) {
        if self.state.is_fault() {
            return;
        }
        if !reason.keeps_calibration() {
            self.calibration_trusted = false;
        }
        self.begin_record(reason, now);
        self.force_target = None;
        self.guard = None;
        self.abandon_calibration(reason);
        self.retire_trajectory();
        self.state = ServoState::Fault { reason };
    }

    pub(super) fn begin_record(&mut self, reason: FaultReason, now: f64) {
        self.aftermath.begin(
            reason,
            now,
            self.state.name(),
            &self.measurement.q,
            &self.measurement.qd,
        );
    }
}
