//! Commands taken from the queue, each accepted (and acted on) or refused with its reason.

use puma_control::Controller;
use puma_hw::{ArmIo, CycleClock, RawInputs, N_JOINTS};

use super::ServoLoop;
use crate::command::{Command, Retired};
use crate::contact::{ContactGuard, Pressing};
use crate::safety::exceeds;
use crate::state::{Rejection, ServoState, StopCause};

impl<A: ArmIo + CycleClock, C: Controller> ServoLoop<A, C> {
    /// The refusal of a command that needs the arm out of a fault or stop: with the state and,
    /// when there is one, the fault, so the one who asked learns why without a second look.
    pub(super) fn in_fault_rejection(&self) -> Rejection {
        let fault = match (self.state, self.pending_stop_cause) {
            (ServoState::Fault { reason }, _) => Some(reason),
            (ServoState::Stopping, Some(StopCause::Fault { reason })) => Some(reason),
            _ => None,
        };
        Rejection::InFault {
            state: self.state.name(),
            fault,
        }
    }

    pub(super) fn handle_command(&mut self, command: Command<C>, inputs: Option<&RawInputs>) {
        self.port.handled += 1;
        let in_fault = self.state.is_fault();
        let uncalibrated = matches!(self.state, ServoState::PoweredOff | ServoState::Calibrating);
        match command {
            Command::Move(trajectory) => self.start_move(trajectory, None),
            Command::MoveUntilContact { trajectory, guard } => {
                if !self.wrench.status().fitted {
                    return self.port.reject(Rejection::NoWrenchSensor);
                }
                if !guard.is_valid() {
                    return self.port.reject(Rejection::InvalidContactGuard);
                }
                if !uncalibrated && !in_fault && !self.wrench.status().tared {
                    return self.port.reject(Rejection::NotTared);
                }
                self.start_move(trajectory, Some(guard))
            }
            Command::Hold | Command::Stop => {
                let is_hold = matches!(command, Command::Hold);
                if is_hold && in_fault {
                    return self.port.reject(self.in_fault_rejection());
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
                    self.port.reject(self.in_fault_rejection())
                }
                ServoState::PoweredOff | ServoState::Calibrating => {
                    self.port.reject(Rejection::NotCalibrated)
                }
                ServoState::Moving | ServoState::Stopping => self.port.reject(Rejection::Busy {
                    state: self.state.name(),
                }),
            },
            Command::Tare { samples } => {
                if !self.wrench.status().fitted {
                    return self.port.reject(Rejection::NoWrenchSensor);
                }
                if in_fault {
                    return self.port.reject(self.in_fault_rejection());
                }
                if self.state != ServoState::Holding {
                    return self.port.reject(Rejection::Busy {
                        state: self.state.name(),
                    });
                }
                let speed = self.measurement.qd.amax();
                if speed > self.config.rest_speed_rad_s {
                    return self
                        .port
                        .reject(Rejection::NotAtRest { speed_rad_s: speed });
                }
                self.wrench.start_tare(samples);
            }
            Command::SetForceTarget(target) => match target {
                None => {
                    if self.force_target.take().is_some() {
                        self.end_contact_phase();
                        if self.state == ServoState::Holding {
                            // Position control again where the arm is, not where the hold
                            // was before it pressed: the release does not jump.
                            self.setpoints.hold_at(self.measurement.q);
                        }
                    }
                }
                Some(target) => {
                    if !self.wrench.status().fitted {
                        return self.port.reject(Rejection::NoWrenchSensor);
                    }
                    if in_fault || self.state == ServoState::Stopping {
                        return self.port.reject(self.in_fault_rejection());
                    }
                    if uncalibrated {
                        return self.port.reject(Rejection::NotCalibrated);
                    }
                    if !self.wrench.status().tared {
                        return self.port.reject(Rejection::NotTared);
                    }
                    if !target.is_valid() {
                        return self.port.reject(Rejection::InvalidForceTarget);
                    }
                    self.force_target = Some(target);
                    self.guard = None;
                    self.start_contact_phase(Pressing::Target(target));
                }
            },
            Command::SetToolLoad {
                mass_kg,
                com_in_sensor_m,
            } => {
                if self.model.mounted_tool().is_none() {
                    return self.port.reject(Rejection::NoToolMounted);
                }
                let com_ok = com_in_sensor_m
                    .iter()
                    .all(|c| c.is_finite() && c.abs() <= 1.0);
                if !(mass_kg.is_finite() && (0.0..=20.0).contains(&mass_kg) && com_ok) {
                    return self.port.reject(Rejection::InvalidToolLoad);
                }
                if in_fault {
                    return self.port.reject(self.in_fault_rejection());
                }
                if self.state != ServoState::Holding
                    || self.force_target.is_some()
                    || self.wrench.taring()
                {
                    return self.port.reject(Rejection::Busy {
                        state: self.state.name(),
                    });
                }
                let com = nalgebra::Vector3::from(com_in_sensor_m);
                // Both models carry the same tool: the loop's (controllers, sensor weight) and
                // the supervisor's (collision observer). In place, no heap.
                let changed = self.model.set_carried_load(mass_kg, com)
                    && self.supervisor.set_carried_load(mass_kg, com);
                debug_assert!(changed, "the supervisor's model mounts the loop's tool");
            }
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
                // A fault the card latched itself (its watchdog) is cleared on the card first;
                // the outputs were safe since the fault. A card that cannot be re-armed keeps
                // the loop in its fault.
                if self.arm.reset_fault().is_err() {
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

    /// Starts following `trajectory`, guarded by `guard` if set: refused in a fault, while
    /// stopping or streaming, uncalibrated, or when it does not start at the setpoint.
    fn start_move(
        &mut self,
        trajectory: Box<dyn puma_traj::Trajectory>,
        guard: Option<ContactGuard>,
    ) {
        if self.state.is_fault() || self.state == ServoState::Stopping {
            return self.port.reject(self.in_fault_rejection());
        }
        if matches!(self.state, ServoState::PoweredOff | ServoState::Calibrating) {
            return self.port.reject(Rejection::NotCalibrated);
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
        self.guard = guard;
        self.guard_ticks = 0;
        match (guard, self.force_target) {
            (Some(guard), _) => self.start_contact_phase(Pressing::Guard(guard)),
            // A motion under a force target has figures of its own (a slide's, after the
            // press that started the phase before it).
            (None, Some(target)) => self.start_contact_phase(Pressing::Target(target)),
            (None, None) => self.end_contact_phase(),
        }
    }

    pub(super) fn resume_holding(&mut self, inputs: &RawInputs) {
        self.retire_trajectory();
        self.setpoints.hold_at(self.measurement.q);
        self.actuation.reset();
        self.supervisor.restart(inputs);
        self.state = ServoState::Holding;
    }
}
