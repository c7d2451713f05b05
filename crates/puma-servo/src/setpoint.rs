//! Where the setpoint comes from in each driven state: the trajectory (moving), the controlled
//! stop (the path time-scaled to rest, or the stream's last velocity scaled to zero), the
//! teleoperation stream (streaming) and the held pose (holding); and the two watches that end a
//! motion by themselves (the commanding node's heartbeat, the stream's dead-man).

use puma_hw::N_JOINTS;
use puma_model::{DampingOptions, JointVector, Model, TwistFrame};
use puma_traj::{Setpoint, Trajectory};

use crate::command::{StreamTarget, StreamVelocity};
use crate::config::ServoConfig;
use crate::safety::{FaultReason, SafetyLimits};
use crate::state::StopCause;

/// What a tick's setpoint update asks of the state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum SetpointEvent {
    /// Nothing: the motion goes on.
    None,
    /// The trajectory reached its end: hold there.
    TrajectoryDone,
    /// The controlled stop is at rest: hold, or the fault it was for.
    StopDone {
        /// The fault the stop was for.
        fault: Option<FaultReason>,
    },
    /// A watch ended the motion: start a controlled stop.
    StopFor(StopCause),
}

/// The setpoint generator's state.
pub(crate) struct SetpointGenerator {
    /// The trajectory followed (moving, or stopping along it).
    pub trajectory: Option<Box<dyn Trajectory>>,
    /// This tick's setpoint.
    pub setpoint: Setpoint,
    /// The pose held.
    pub hold: Setpoint,
    path_time_s: f64,
    /// Time scale of the path: 1 while moving, down to 0 over a controlled stop.
    path_rate: f64,
    stop_rate_per_s: f64,
    /// Without a path, the velocity the stop scales down to zero.
    stop_from_qd: JointVector,
    /// When the controlled stop under way must be at rest (s).
    pub stop_deadline_s: Option<f64>,
    /// The fault the stop under way is for.
    pub stop_fault: Option<FaultReason>,
    stream_sequence: u64,
    stream_stale_s: f64,
    heartbeat_seen: u64,
    heartbeat_silent_s: f64,
}

impl SetpointGenerator {
    pub fn new() -> Self {
        Self {
            trajectory: None,
            setpoint: Setpoint::rest(JointVector::zeros()),
            hold: Setpoint::rest(JointVector::zeros()),
            path_time_s: 0.0,
            path_rate: 1.0,
            stop_rate_per_s: 0.0,
            stop_from_qd: JointVector::zeros(),
            stop_deadline_s: None,
            stop_fault: None,
            stream_sequence: 0,
            stream_stale_s: 0.0,
            heartbeat_seen: 0,
            heartbeat_silent_s: 0.0,
        }
    }

    /// Holds still at `q` (rad).
    pub fn hold_at(&mut self, q: JointVector) {
        self.hold = Setpoint::rest(q);
        self.setpoint = self.hold;
        self.stop_deadline_s = None;
        self.stop_fault = None;
    }

    /// Starts following `trajectory` (already checked to start at the setpoint); returns the
    /// previous one, to be retired.
    pub fn start_trajectory(
        &mut self,
        trajectory: Box<dyn Trajectory>,
        heartbeat_count: u64,
    ) -> Option<Box<dyn Trajectory>> {
        self.path_time_s = 0.0;
        self.path_rate = 1.0;
        self.heartbeat_seen = heartbeat_count;
        self.heartbeat_silent_s = 0.0;
        self.trajectory.replace(trajectory)
    }

    /// Starts following the stream from its current command.
    pub fn start_stream(&mut self, sequence: u64) {
        self.stream_sequence = sequence;
        self.stream_stale_s = 0.0;
    }

    /// Starts a controlled stop at `now_s`, from `moving` (a trajectory or stream) or from a
    /// held pose, for `fault` if set: the path is time-scaled to rest within
    /// `stop_deceleration_fraction` of the acceleration limits.
    pub fn begin_stop(
        &mut self,
        now_s: f64,
        moving: bool,
        fault: Option<FaultReason>,
        limits: &SafetyLimits,
    ) {
        let mut duration: f64 = 0.02;
        if moving {
            for i in 0..N_JOINTS {
                let a = limits.max_acceleration_rad_s2[i] * limits.stop_deceleration_fraction;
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
        self.stop_deadline_s = Some(now_s + duration + limits.stop_timeout_margin_s);
        self.stop_fault = fault;
    }

    /// The next setpoint of a trajectory.
    pub fn advance_trajectory(&mut self, dt: f64) -> SetpointEvent {
        self.path_time_s += dt;
        let Some(t) = self.trajectory.as_ref() else {
            return SetpointEvent::TrajectoryDone;
        };
        if self.path_time_s >= t.duration_s() {
            let end = t.sample(t.duration_s());
            self.hold_at(end.q);
            SetpointEvent::TrajectoryDone
        } else {
            self.setpoint = t.sample(self.path_time_s);
            SetpointEvent::None
        }
    }

    /// The heartbeat watch of a trajectory: silence for `timeout_s` stops it.
    pub fn watch_heartbeat(&mut self, count: u64, dt: f64, timeout_s: f64) -> SetpointEvent {
        if count != self.heartbeat_seen {
            self.heartbeat_seen = count;
            self.heartbeat_silent_s = 0.0;
            return SetpointEvent::None;
        }
        self.heartbeat_silent_s += dt;
        if self.heartbeat_silent_s > timeout_s {
            SetpointEvent::StopFor(StopCause::HeartbeatLost {
                silent_s: self.heartbeat_silent_s,
            })
        } else {
            SetpointEvent::None
        }
    }

    /// The next setpoint of a controlled stop; done once the path rate is zero and the arm
    /// (measured speed `max_speed_rad_s`) is at rest.
    pub fn advance_stop(&mut self, dt: f64, max_speed_rad_s: f64) -> SetpointEvent {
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
        if rate == 0.0 && max_speed_rad_s < 0.02 {
            let fault = self.stop_fault;
            self.hold_at(self.setpoint.q);
            SetpointEvent::StopDone { fault }
        } else {
            SetpointEvent::None
        }
    }

    /// Teleoperation: the stream's twist through the singularity-robust inverse Jacobian at the
    /// setpoint (or the joint velocities it asks for), scaled (keeping its direction) to the
    /// stream's speed limits, slowed near the soft joint limits so that braking at the
    /// stream's acceleration stops short of them, and reached under the stream's acceleration
    /// limits. A stale stream is a controlled stop.
    pub fn advance_stream(
        &mut self,
        target: StreamTarget,
        dt: f64,
        model: &Model,
        limits: &SafetyLimits,
        config: &ServoConfig,
    ) -> SetpointEvent {
        if target.sequence != self.stream_sequence {
            self.stream_sequence = target.sequence;
            self.stream_stale_s = 0.0;
        } else {
            self.stream_stale_s += dt;
        }
        if self.stream_stale_s > config.deadman_s {
            return SetpointEvent::StopFor(StopCause::DeadmanTimeout {
                timeout_s: config.deadman_s,
            });
        }
        let qd_asked = match target.velocity {
            StreamVelocity::Twist(twist) => {
                // The stream's twist is in the reference set's base axes, one physical
                // direction whatever parameter set the model is (the identity for the
                // reference set).
                let twist = model.twist_from_reference(&nalgebra::Vector6::from(twist));
                model
                    .joint_velocities(
                        &self.setpoint.q,
                        &twist,
                        TwistFrame::Base,
                        DampingOptions::default(),
                    )
                    .qd
            }
            StreamVelocity::Joint(qd) => JointVector::from(qd),
        };
        let l = limits;
        let mut speed_scale: f64 = 1.0;
        let mut accel = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let vmax = l.max_velocity_rad_s[i] * config.stream_speed_fraction;
            let v = qd_asked[i].abs();
            if v > vmax {
                speed_scale = speed_scale.min(vmax / v);
            }
            accel[i] = l.max_acceleration_rad_s2[i] * config.stream_acceleration_fraction;
        }
        let qd_goal = qd_asked * speed_scale;
        let change = qd_goal - self.setpoint.qd;
        let mut accel_scale: f64 = 1.0;
        for i in 0..N_JOINTS {
            let most = accel[i] * dt;
            if change[i].abs() > most {
                accel_scale = accel_scale.min(most / change[i].abs());
            }
        }
        let mut qd = self.setpoint.qd + change * accel_scale;
        let margin = config.stream_limit_margin_rad;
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
        SetpointEvent::None
    }
}
