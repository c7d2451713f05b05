//! The safety supervisor: every check of the servo loop and every reaction, in one place.
//!
//! Modelled on libfranka's reflexes and VAL-II's checks. Every tick in which the arm is driven
//! (calibration, holding, moving, streaming, stopping) **every** check below runs, in this
//! order, and every violation is recorded; the first one found is the cause of the fault. Where
//! the arm is not driven (powered off, in a fault) only the input lines are watched, so an
//! emergency stop always shows.
//!
//! | # | reason | check | reaction |
//! |---|---|---|---|
//! | 1 | `emergency-stop` | e-stop input line | immediate, state emergency-stop |
//! | 2 | `arm-power-lost` | arm power input line | immediate |
//! | 3 | `amplifier-fault` | amplifier fault lines | immediate |
//! | 4 | `encoder-jump` | counter change beyond the joint's maximum speed | immediate, calibration lost |
//! | 5 | `encoder-stuck` | count unchanged while the potentiometer moves 1.5 deg | immediate, calibration lost |
//! | 6 | `encoder-pot-mismatch` | encoder and potentiometer differ by more than 4 deg | immediate, calibration lost |
//! | 7 | `pot-open-circuit` | potentiometer ADC on a rail | controlled stop |
//! | 8 | `soft-limit` | joint outside its soft limits (during calibration: the coarse angle, limits widened by the potentiometer tolerance) | controlled stop |
//! | 9 | `overspeed` | joint speed (encoder differences) beyond its limit | controlled stop |
//! | 10 | `following-error` | setpoint minus measured angle beyond 0.15 rad (joints 1-3) / 0.3 rad (wrist) | controlled stop; immediate during a stop |
//! | 11 | `setpoint-acceleration` | desired acceleration beyond its limit | controlled stop |
//! | 12 | `setpoint-jerk` | desired acceleration changing too much in one tick | controlled stop |
//! | 13 | `collision` | momentum observer's external torque beyond its threshold | controlled stop |
//! | 14 | `watchdog` | consecutive missed deadlines for longer than 20 ms | controlled stop |
//! | 15 | `stop-timeout` | a controlled stop not at rest within its time | immediate |
//! | 16 | `non-finite-torque` | controller output NaN or infinite | immediate |
//! | 17 | `torque-saturation` | requested torque beyond the actuator limit for 0.25 s | controlled stop; immediate during a stop |
//! | - | `io-failure` | the card does not answer (found by the loop, before any check) | immediate |
//!
//! Checks 1-15 look at the measurement and the setpoint ([`Supervisor::check_measurement`]),
//! checks 16-17 at the controller's request ([`Supervisor::check_command`]).
//! [`Supervisor::decide`] turns a tick's violations into the one reaction:
//!
//! * an **immediate** violation (or, during any stop, a following error or a saturation: the
//!   arm does not follow the stop) means amplifiers off and brakes on **in this tick**: the
//!   outputs written in the tick where it is found are [`RawOutputs::SAFE`]
//!   ([`Supervisor::outputs`]);
//! * a **controlled-stop** violation starts a stop (the path time-scaled to rest within half the
//!   acceleration limits; during calibration the search ramps down), after which amplifiers go
//!   off and brakes on. A stop under way for a fault keeps its first cause; a requested stop
//!   becomes a stop for the fault;
//! * the most severe reaction of the tick wins; the cause is the first violation found.

use nalgebra::Matrix6;
use puma_hw::{
    Conversion, DacCommand, PositionOverflowTest, RawInputs, RawOutputs, VelocityTest, N_JOINTS,
};
use puma_model::{JointVector, Model};
use puma_traj::Setpoint;

use crate::safety::{exceeds, FaultReason, Reaction, SafetyLimits, ViolationSet};

/// Below this measured speed the direction (and level, up to breakaway) of friction is
/// uncertain, so the collision threshold includes the whole static friction range (rad/s).
const COLLISION_FRICTION_BAND_RAD_S: f64 = 0.2;
/// ... and for this long after leaving the band, while the observer's residual (time constant
/// 1/K = 20 ms) forgets the friction it could not model (s).
const COLLISION_FRICTION_HOLD_S: f64 = 0.06;
/// Violations kept in full per tick (the kinds of all of them are kept in the set).
const FINDINGS_KEPT: usize = 8;

/// The violations of one tick: the first few in full, in the order found, and the kinds of all.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Findings {
    kept: [Option<FaultReason>; FINDINGS_KEPT],
    count: usize,
    kinds: ViolationSet,
}

impl Findings {
    /// No violation.
    pub const NONE: Findings = Findings {
        kept: [None; FINDINGS_KEPT],
        count: 0,
        kinds: ViolationSet::EMPTY,
    };

    fn push(&mut self, reason: FaultReason) {
        if self.count < FINDINGS_KEPT {
            self.kept[self.count] = Some(reason);
        }
        self.count += 1;
        self.kinds.insert(&reason);
    }

    /// The first violation found: the cause.
    pub fn cause(&self) -> Option<FaultReason> {
        self.kept[0]
    }

    /// How many violations were found.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The kinds found.
    pub fn kinds(&self) -> ViolationSet {
        self.kinds
    }

    /// The violations kept in full, in the order found.
    pub fn iter(&self) -> impl Iterator<Item = &FaultReason> {
        self.kept
            .iter()
            .take(self.count.min(FINDINGS_KEPT))
            .flatten()
    }

    /// All of `other`'s violations after this tick's.
    pub fn extend(&mut self, other: &Findings) {
        for r in other.iter() {
            self.push(*r);
        }
        self.kinds = self.kinds.union(other.kinds);
        self.count = self.count.max(other.count);
    }
}

/// What the loop is doing, as far as the reaction to a fault goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Amplifiers off (powered off, fault, emergency stop).
    NotDriving,
    /// Holding, moving, streaming or calibrating.
    Driving,
    /// A controlled stop, for a fault if `fault` is set.
    Stopping {
        /// The fault the stop is for.
        fault: Option<FaultReason>,
    },
}

/// The one reaction to a tick's violations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Nothing to do (no violation, or one that the stop under way already answers).
    Continue,
    /// The emergency stop: amplifiers off, brakes on, state emergency-stop.
    EmergencyStop,
    /// Start (or turn a requested stop into) a controlled stop for this fault.
    ControlledStop(FaultReason),
    /// Amplifiers off and brakes on in this tick, for this cause.
    Brake(FaultReason),
}

/// What the supervisor sees of a tick before the controller runs.
pub struct Observation<'a> {
    /// This tick's inputs.
    pub inputs: &'a RawInputs,
    /// Arm time (s).
    pub t_s: f64,
    /// Measured period (s).
    pub dt_s: f64,
    /// Measured joint angles (rad): from the calibrated encoders, or during calibration the
    /// coarse angles (potentiometer average plus relative encoder motion).
    pub q: &'a JointVector,
    /// Joint velocities from encoder differences (rad/s).
    pub qd: &'a JointVector,
    /// This tick's setpoint (in the same angles as `q`).
    pub setpoint: &'a Setpoint,
    /// The torque commanded in the previous tick (N m), for the momentum observer.
    pub tau_applied: &'a JointVector,
    /// An implausible encoder change found by the measurement this tick.
    pub encoder_fault: Option<FaultReason>,
    /// Consecutive missed deadlines so far.
    pub consecutive_misses: u64,
    /// Whether the offsets are still unknown (calibration): position bounds then allow for the
    /// coarse angle's uncertainty.
    pub calibrating: bool,
    /// The time by which a controlled stop under way must be at rest (s).
    pub stop_deadline_s: Option<f64>,
}

/// Per joint: raw count at its last change, the potentiometer angle then, and how long since.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct StuckWatch {
    raw: u32,
    pot_rad: f64,
    unchanged_s: f64,
}

/// The supervisor's state between ticks.
pub struct Supervisor {
    limits: SafetyLimits,
    conversion: Conversion,
    /// The nominal model the collision observer runs on.
    model: Model,
    /// The most consecutive missed deadlines accepted.
    watchdog_ticks: u64,
    /// Per joint, the width of the static friction range, positive to negative breakaway (N m).
    static_friction_range_nm: [f64; N_JOINTS],
    stuck: [StuckWatch; N_JOINTS],
    saturated_s: [f64; N_JOINTS],
    last_setpoint_qdd: Option<JointVector>,
    observer: MomentumObserver,
    /// Per joint, the arm time when the joint was last inside the friction band (s).
    in_friction_band_s: [f64; N_JOINTS],
}

impl Supervisor {
    /// A supervisor with `limits` for a loop at `rate_hz`; `model` is the nominal model the
    /// collision observer runs on.
    pub fn new(limits: SafetyLimits, conversion: &Conversion, model: &Model, rate_hz: f64) -> Self {
        let (static_pos, static_neg) = model.static_friction();
        Self {
            watchdog_ticks: Self::watchdog_ticks(&limits, rate_hz),
            limits,
            conversion: conversion.clone(),
            model: model.clone(),
            static_friction_range_nm: std::array::from_fn(|i| static_pos[i] - static_neg[i]),
            stuck: [StuckWatch::default(); N_JOINTS],
            saturated_s: [0.0; N_JOINTS],
            last_setpoint_qdd: None,
            observer: MomentumObserver::new(),
            in_friction_band_s: [0.0; N_JOINTS],
        }
    }

    fn watchdog_ticks(limits: &SafetyLimits, rate_hz: f64) -> u64 {
        (limits.watchdog_s * rate_hz).ceil().max(1.0) as u64
    }

    /// The limits in force.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// Changes the limits (before a run, or between runs).
    pub fn set_limits(&mut self, limits: SafetyLimits, rate_hz: f64) {
        self.watchdog_ticks = Self::watchdog_ticks(&limits, rate_hz);
        self.limits = limits;
    }

    /// The momentum observer's external-torque estimate (N m), as logged.
    pub fn external_torque_nm(&self) -> &JointVector {
        &self.observer.residual
    }

    /// Forgets the history of every check (when the arm starts being driven, or its angles
    /// change frame at the end of calibration).
    pub fn restart(&mut self, inputs: &RawInputs) {
        self.saturated_s = [0.0; N_JOINTS];
        self.last_setpoint_qdd = None;
        self.observer = MomentumObserver::new();
        self.in_friction_band_s = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            self.stuck[i] = StuckWatch {
                raw: inputs.encoder_counts[i],
                pot_rad: self.conversion.pot_to_rad(i, inputs.pot_adc[i]),
                unchanged_s: 0.0,
            };
        }
    }

    /// Checks 1-15 on the measurement and the setpoint. With `driving` false, only the input
    /// lines (1-3).
    pub fn check_measurement(&mut self, o: &Observation<'_>, driving: bool) -> Findings {
        let l = self.limits;
        let mut found = Findings::NONE;
        // 1-3: input lines.
        if o.inputs.estop_pressed {
            found.push(FaultReason::EmergencyStop);
        }
        if !o.inputs.arm_power_on {
            found.push(FaultReason::ArmPowerLost);
        }
        for (i, &fault) in o.inputs.amplifier_fault.iter().enumerate() {
            if fault {
                found.push(FaultReason::AmplifierFault { joint: i + 1 });
            }
        }
        if !driving {
            return found;
        }

        // 4: encoder jump, found while extending the counters.
        if let Some(jump) = o.encoder_fault {
            found.push(jump);
        }

        // 5: encoder stuck: no count change while the potentiometer (an independent sensor)
        // moves. A joint held by friction does not move its potentiometer either.
        let mut pot = [f64::NAN; N_JOINTS];
        for i in 0..N_JOINTS {
            let code = o.inputs.pot_adc[i];
            if !self.conversion.pot_code_on_rail(code) {
                pot[i] = self.conversion.pot_to_rad(i, code);
            }
            let raw = o.inputs.encoder_counts[i];
            let watch = &mut self.stuck[i];
            if raw != watch.raw || pot[i].is_nan() {
                *watch = StuckWatch {
                    raw,
                    pot_rad: pot[i],
                    unchanged_s: 0.0,
                };
            } else {
                watch.unchanged_s += o.dt_s;
                let moved = (pot[i] - watch.pot_rad).abs();
                if moved > l.stuck_pot_motion_rad {
                    found.push(FaultReason::EncoderStuck {
                        joint: i + 1,
                        stuck_s: watch.unchanged_s,
                        pot_moved_rad: moved,
                    });
                }
            }
        }

        // 6 and 8: encoder against potentiometer, and soft limits (the position overflow
        // test). Before the offsets are known the angle is the coarse one, good to about the
        // potentiometer's tolerance, so the limits are widened by it.
        let widen = if o.calibrating {
            l.pot_tolerance_rad
        } else {
            [0.0; N_JOINTS]
        };
        let overflow = PositionOverflowTest {
            lower_rad: std::array::from_fn(|i| l.lower_rad[i] - widen[i]),
            upper_rad: std::array::from_fn(|i| l.upper_rad[i] + widen[i]),
            pot_tolerance_rad: l.pot_tolerance_rad,
        };
        let mut soft_limits = Findings::NONE;
        overflow.for_each_violation(&(*o.q).into(), Some(&pot), |f| {
            let reason = FaultReason::from(f);
            if matches!(reason, FaultReason::SoftLimit { .. }) {
                soft_limits.push(reason);
            } else {
                found.push(reason);
            }
        });

        // 7: potentiometer open circuit.
        for i in 0..N_JOINTS {
            let code = o.inputs.pot_adc[i];
            if self.conversion.pot_code_on_rail(code) {
                found.push(FaultReason::PotOpenCircuit { joint: i + 1, code });
            }
        }
        found.extend(&soft_limits);

        // 9: overspeed (the maximum joint velocity test).
        VelocityTest {
            limit_rad_s: l.max_velocity_rad_s,
        }
        .for_each_violation(&(*o.qd).into(), |f| found.push(f.into()));

        // 10-12: following error, setpoint acceleration and jerk.
        for i in 0..N_JOINTS {
            let e = (o.setpoint.q[i] - o.q[i]).abs();
            if exceeds(e, l.max_following_error_rad[i]) {
                found.push(FaultReason::FollowingError {
                    joint: i + 1,
                    value_rad: e,
                    limit_rad: l.max_following_error_rad[i],
                });
            }
        }
        for i in 0..N_JOINTS {
            let a = o.setpoint.qdd[i].abs();
            if exceeds(a, l.max_acceleration_rad_s2[i]) {
                found.push(FaultReason::SetpointAcceleration {
                    joint: i + 1,
                    value_rad_s2: a,
                    limit_rad_s2: l.max_acceleration_rad_s2[i],
                });
            }
        }
        if let Some(last) = self.last_setpoint_qdd {
            for i in 0..N_JOINTS {
                let step = (o.setpoint.qdd[i] - last[i]).abs();
                if exceeds(step, l.max_acceleration_step_rad_s2[i]) {
                    found.push(FaultReason::SetpointJerk {
                        joint: i + 1,
                        value_rad_s2: step,
                        limit_rad_s2: l.max_acceleration_step_rad_s2[i],
                    });
                }
            }
        }
        self.last_setpoint_qdd = Some(o.setpoint.qdd);

        // 13: collision: the external torque the momentum observer sees, beyond what the
        // friction's uncertainty can explain.
        let external = self.observer.update(
            &self.model,
            o.q,
            o.qd,
            o.tau_applied,
            o.dt_s,
            l.collision_observer_gain,
        );
        for i in 0..N_JOINTS {
            let mut threshold = l.collision_threshold_nm[i];
            if o.qd[i].abs() < COLLISION_FRICTION_BAND_RAD_S {
                self.in_friction_band_s[i] = o.t_s;
            }
            if o.t_s - self.in_friction_band_s[i] < COLLISION_FRICTION_HOLD_S {
                // Friction anywhere between the two breakaway levels.
                threshold += self.static_friction_range_nm[i];
            }
            if exceeds(external[i].abs(), threshold) {
                found.push(FaultReason::Collision {
                    joint: i + 1,
                    torque_nm: external[i],
                    threshold_nm: threshold,
                });
            }
        }

        // 14: watchdog.
        if o.consecutive_misses > self.watchdog_ticks {
            found.push(FaultReason::Watchdog {
                misses: o.consecutive_misses,
                limit: self.watchdog_ticks,
            });
        }

        // 15: a controlled stop that does not end in time.
        if let Some(deadline) = o.stop_deadline_s {
            if o.t_s > deadline {
                found.push(FaultReason::StopTimeout {
                    timeout_s: deadline,
                });
            }
        }
        found
    }

    /// Checks 16-17 on the controller's request (N m) and its conversion for the DAC.
    pub fn check_command(
        &mut self,
        requested_nm: &JointVector,
        command: &DacCommand,
        dt_s: f64,
    ) -> Findings {
        let mut found = Findings::NONE;
        for i in 0..N_JOINTS {
            if !requested_nm[i].is_finite() {
                found.push(FaultReason::NonFiniteTorque { joint: i + 1 });
            }
        }
        for i in 0..N_JOINTS {
            if command.saturated[i] || !requested_nm[i].is_finite() {
                self.saturated_s[i] += dt_s;
                if self.saturated_s[i] > self.limits.max_saturation_s {
                    found.push(FaultReason::TorqueSaturation {
                        joint: i + 1,
                        saturated_s: self.saturated_s[i],
                        requested_nm: requested_nm[i],
                        limit_nm: self.limits.max_torque_nm[i],
                    });
                }
            } else {
                self.saturated_s[i] = 0.0;
            }
        }
        found
    }

    /// The one reaction to a tick's violations in `phase`.
    pub fn decide(phase: Phase, found: &Findings) -> Verdict {
        let Some(cause) = found.cause() else {
            return Verdict::Continue;
        };
        if found.iter().any(|r| *r == FaultReason::EmergencyStop) {
            return Verdict::EmergencyStop;
        }
        if phase == Phase::NotDriving {
            return Verdict::Continue;
        }
        let immediate = found.iter().any(|r| r.reaction() == Reaction::Immediate);
        let stopping_fault = match phase {
            Phase::Stopping { fault } => Some(fault),
            _ => None,
        };
        // A stop the arm does not follow: an actuator is not doing what it is told.
        let stop_not_followed = stopping_fault.is_some()
            && found.iter().any(|r| {
                matches!(
                    r,
                    FaultReason::FollowingError { .. } | FaultReason::TorqueSaturation { .. }
                )
            });
        // A stop for a fault keeps that fault as its cause.
        let cause = stopping_fault.flatten().unwrap_or(cause);
        if immediate || stop_not_followed {
            return Verdict::Brake(cause);
        }
        match stopping_fault {
            Some(Some(_)) => Verdict::Continue,
            _ => Verdict::ControlledStop(cause),
        }
    }

    /// The outputs of this tick: the DAC codes with amplifiers on and brakes released while the
    /// arm is driven, otherwise amplifiers off, brakes on and zero codes.
    pub fn outputs(driving: bool, dac_codes: [i16; N_JOINTS]) -> RawOutputs {
        if driving {
            RawOutputs {
                dac_codes,
                amplifiers_enabled: true,
                brakes_released: true,
                clear_index_latch: [false; N_JOINTS],
            }
        } else {
            RawOutputs::SAFE
        }
    }
}

/// Generalised-momentum observer (De Luca & Mattone 2003):
/// `r = K (p - p0 - int(tau + C^T qd - g - f + r) dt)` with `p = M(q) qd` converges to the
/// external joint torque at bandwidth K without differentiating velocities. `C^T qd` comes from
/// `M_dot qd - C qd`, with `M_dot` differenced over one tick.
#[derive(Debug, Clone, Copy)]
struct MomentumObserver {
    residual: JointVector,
    integral: JointVector,
    p0: Option<JointVector>,
    last_inertia: Option<Matrix6<f64>>,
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
