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
//! | 3a | `card-watchdog` | the I/O card's own hardware watchdog has bitten (the card dropped the enables itself) | immediate, calibration lost; the reset re-arms the card |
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
//! | 15a | `excess-force` | contact wrench (wrist sensor, tared, tool weight removed) beyond 80 N / 8 N m on an axis | controlled stop |
//! | 15b | `wrench-saturated` | wrist sensor at the end of its range on an axis | controlled stop |
//! | 15c | `wrench-stale` | no new wrist-sensor sample for 5 ms while the motion is force-controlled or guarded | controlled stop |
//! | 16 | `non-finite-torque` | controller output NaN or infinite | immediate |
//! | 17 | `torque-saturation` | requested torque beyond the actuator limit for 0.25 s | controlled stop; immediate during a stop |
//! | - | `io-failure` | the card does not answer (found by the loop, before any check) | immediate, calibration lost |
//! | - | `io-link-lost` | the card's packets lost on too many consecutive ticks (the driver's count) | immediate, calibration lost |
//! | - | `encoder-signal` | an encoder input's own error (a quadrature sequence the card could not decode) | immediate, calibration lost |
//!
//! The collision check (13) subtracts the joint torques the measured contact explains
//! (`J^T w` at the tool centre point, filtered as the observer's residual is), so pressing on
//! the table with the tool is not a collision while an unexpected contact elsewhere on the arm
//! still is. A stop or fault drops the motion's force target (a stop never pushes); losing
//! contact during a force-controlled motion is an event for the task's evaluation, not a fault.
//!
//! Checks 1-15c look at the measurement and the setpoint ([`Supervisor::check_measurement`]),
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

use puma_control::{MomentumObserver, MomentumSample};
use puma_hw::{
    Conversion, DacCommand, PositionOverflowTest, RawInputs, RawOutputs, VelocityTest, N_JOINTS,
};
use puma_model::{JointVector, Model, Wrench};
use puma_traj::Setpoint;

use crate::safety::{exceeds, FaultReason, Reaction, SafetyLimits, ViolationSet, WrenchAxis};
use crate::wrench::WrenchStatus;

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
    /// The wrist sensor this tick.
    pub wrench: &'a WrenchStatus,
    /// The wrench the world applies to the tool as the sensor measures it (base axes, moment
    /// about the tool centre point; zero without a sensor).
    pub contact_on_tool: &'a Wrench,
    /// Whether the motion is force-controlled (a force target is set).
    pub force_controlled: bool,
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
    stuck: [StuckWatch; N_JOINTS],
    saturated_s: [f64; N_JOINTS],
    last_setpoint_qdd: Option<JointVector>,
    /// Check 13's state: the momentum observer and its threshold.
    collision: CollisionCheck,
}

impl Supervisor {
    /// Replaces the mounted tool's carried load in the collision observer's model, as
    /// [`Model::set_carried_load`] does; `false` when that model has no tool mounted.
    pub(crate) fn set_carried_load(
        &mut self,
        mass_kg: f64,
        com_in_sensor_m: nalgebra::Vector3<f64>,
    ) -> bool {
        self.model.set_carried_load(mass_kg, com_in_sensor_m)
    }

    /// A supervisor with `limits` for a loop at `rate_hz`; `model` is the nominal model the
    /// collision observer runs on.
    /// `velocity_filter_hz` is the corner of the loop's velocity filter, whose error the
    /// collision threshold allows for.
    pub fn new(
        limits: SafetyLimits,
        conversion: &Conversion,
        model: &Model,
        rate_hz: f64,
        velocity_filter_hz: f64,
    ) -> Self {
        Self {
            watchdog_ticks: Self::watchdog_ticks(&limits, rate_hz),
            limits,
            conversion: conversion.clone(),
            model: model.clone(),
            stuck: [StuckWatch::default(); N_JOINTS],
            saturated_s: [0.0; N_JOINTS],
            last_setpoint_qdd: None,
            collision: CollisionCheck::new(conversion, model, rate_hz, velocity_filter_hz),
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
        self.collision.observer.estimate_nm()
    }

    /// Forgets the history of every check (when the arm starts being driven, or its angles
    /// change frame at the end of calibration).
    pub fn restart(&mut self, inputs: &RawInputs) {
        self.saturated_s = [0.0; N_JOINTS];
        self.last_setpoint_qdd = None;
        self.collision.restart();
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
        // 3a: the card's own watchdog (it has already dropped the enables).
        if o.inputs.card_watchdog_bitten {
            found.push(FaultReason::CardWatchdog);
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
        // Relative rounding allowed on the jerk check's limit.
        const JERK_ROUNDING: f64 = 1e-9;
        if let Some(last) = self.last_setpoint_qdd {
            for i in 0..N_JOINTS {
                let step = (o.setpoint.qdd[i] - last[i]).abs();
                // A generator that steps by exactly the limit (the stream's stop reversing an
                // acceleration at the stream's limit) lands on it to rounding: a step within
                // JERK_ROUNDING of the limit is the limit.
                if exceeds(
                    step,
                    l.max_acceleration_step_rad_s2[i] * (1.0 + JERK_ROUNDING),
                ) {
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
        // model's uncertainty can explain (see `CollisionCheck`).
        self.collision.check(&self.model, o, &l, &mut found);

        // 15a-15c: the wrist sensor. Saturation first: a clipped reading understates the load.
        if o.wrench.fitted {
            for k in 0..6 {
                if o.wrench.saturated[k] {
                    found.push(FaultReason::WrenchSaturated {
                        axis: WrenchAxis::of_index(k),
                        value: o.wrench.reading[k],
                    });
                }
            }
            if o.wrench.since_sample_s <= l.wrench_stale_s {
                for k in 0..6 {
                    let value = o.wrench.external_sensor[k];
                    if exceeds(value.abs(), l.max_contact_wrench[k]) {
                        found.push(FaultReason::ExcessForce {
                            axis: WrenchAxis::of_index(k),
                            value,
                            limit: l.max_contact_wrench[k],
                        });
                    }
                }
            }
            if o.force_controlled && exceeds(o.wrench.since_sample_s, l.wrench_stale_s) {
                found.push(FaultReason::WrenchStale {
                    since_sample_s: o.wrench.since_sample_s,
                    limit_s: l.wrench_stale_s,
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

/// Check 13: the momentum observer's external-torque estimate against a threshold built from
/// what else the residual contains (the derivation, with the numbers, is at
/// [`SafetyLimits::collision_threshold_nm`]).
///
/// The residual obeys, tick by tick, `r_k = (1 - K dt) r_(k-1) + K dt (tau_ext + e_k)` plus the
/// error of the momentum `p = M qd` itself, where `e_k` is whatever the nominal model gets wrong
/// (friction, inertia, gravity, the current loops' lag). Friction, inertia and Coriolis errors
/// change their bounds with the state: friction's sign and level are unknown while the joint
/// is slower than its velocity estimate's error, the inertia error scales with the
/// acceleration and the Coriolis error with the square of the speed. So the threshold of
/// joint `i` is
///
/// `base_i + margin * (u_i + n_i)`
///
/// * `base_i` ([`SafetyLimits::collision_threshold_nm`]): gravity mismatch, current lag,
///   backlash, DAC quantisation, with the margin;
/// * `u_i`: the state-dependent bound `b_k` passed through the observer's own recursion,
///   `u_k = (1 - K dt) u_(k-1) + K dt b_k`. `b_k` is the sum of: half the static friction
///   range (the observer models friction near rest as the middle of the range) while the
///   measured speed is below the velocity error `ev_i`, or the viscous term of that error
///   `B ev_i` above it; the friction mismatch
///   ([`SafetyLimits::collision_friction_uncertainty`] `u`, 0 by default) of the model's friction at
///   the measured speed, or near rest the half range widened by `u` of itself and its middle
///   moved by `u` of itself (friction scaled by `1 +- u`); the inertia error at the acceleration limits
///   ([`SafetyLimits::collision_inertia_error_nm`]) times the setpoint's largest acceleration
///   as a fraction of its limit (a bound: `sum_j |dM_ij| |qdd_j| <= s sum_j |dM_ij| a_j` when
///   every `|qdd_j| <= s a_j`); the Coriolis error at 1 rad/s
///   ([`SafetyLimits::collision_coriolis_error_nm`]) times the square of the largest measured
///   speed (rad/s; `C(q, s u) s u = s^2 C(q, u) u`). Since the observer filters the model's
///   error through exactly this recursion, `|r_model| <= u_i` holds at every tick: no fixed
///   "hold" time after leaving the friction band or after an acceleration ends, and near rest
///   the threshold is not held up by an acceleration the arm is not making;
/// * `n_i = K sum_j |M_ij(q)| ev_j`: the momentum's error from the velocity estimate's error
///   `ev_j` (encoder quantum through the loop's velocity filter, plus its lag times the
///   setpoint's acceleration);
/// * `margin` ([`SafetyLimits::collision_margin`]).
#[derive(Debug, Clone, Copy)]
struct CollisionCheck {
    observer: MomentumObserver,
    /// Joint-side viscous coefficients `B G^2` (N m s/rad).
    viscous_nm_s_per_rad: [f64; N_JOINTS],
    /// Friction the observer assumes while the direction of motion is unknown: the middle of the
    /// static range (N m).
    rest_friction_nm: [f64; N_JOINTS],
    /// Half the static friction range, the most the true friction can differ from
    /// `rest_friction_nm` there (N m).
    rest_uncertainty_nm: [f64; N_JOINTS],

    /// One encoder count at the joint (rad).
    quantum_rad: [f64; N_JOINTS],
    /// The loop's velocity filter: fraction of the raw difference taken per tick at the nominal
    /// rate, and its time constant plus half a tick (the raw difference is the mean velocity over
    /// the last tick) (s).
    velocity_filter_alpha: f64,
    velocity_lag_s: f64,
    /// The bound `u` on the model's error as the observer's recursion filters it (N m).
    model_bound_nm: [f64; N_JOINTS],
    /// The joint torques the measured contact explains, filtered as the residual is (N m).
    explained_nm: JointVector,
}

impl CollisionCheck {
    fn new(conversion: &Conversion, model: &Model, rate_hz: f64, corner_hz: f64) -> Self {
        let (static_pos, static_neg) = model.static_friction();
        let viscous = model.viscous_friction();
        // The velocity estimate of the loop (`measure.rs`): encoder differences through a
        // first-order filter at `corner_hz` (`ServoConfig::velocity_filter_hz`).
        let period_s = 1.0 / rate_hz;
        Self {
            observer: MomentumObserver::new(),
            viscous_nm_s_per_rad: std::array::from_fn(|i| viscous[i]),
            rest_friction_nm: std::array::from_fn(|i| 0.5 * (static_pos[i] + static_neg[i])),
            rest_uncertainty_nm: std::array::from_fn(|i| 0.5 * (static_pos[i] - static_neg[i])),
            quantum_rad: std::array::from_fn(|i| 1.0 / conversion.counts_per_joint_rad[i].abs()),
            velocity_filter_alpha: 1.0 - (-std::f64::consts::TAU * corner_hz * period_s).exp(),
            velocity_lag_s: 1.0 / (std::f64::consts::TAU * corner_hz) + 0.5 * period_s,
            model_bound_nm: [0.0; N_JOINTS],
            explained_nm: JointVector::zeros(),
        }
    }

    fn restart(&mut self) {
        self.observer = MomentumObserver::new();
        self.model_bound_nm = [0.0; N_JOINTS];
        self.explained_nm = JointVector::zeros();
    }

    /// One tick: updates the observer and pushes a violation per joint beyond its threshold.
    fn check(
        &mut self,
        model: &Model,
        o: &Observation<'_>,
        l: &SafetyLimits,
        found: &mut Findings,
    ) {
        let dt = o.dt_s;
        // Velocity error bound per joint (rad/s): the encoder quantum of the raw difference (the
        // filter passes at most `alpha` of it), and the lag of the estimate at the setpoint's
        // acceleration.
        let velocity_error: [f64; N_JOINTS] = std::array::from_fn(|i| {
            let quantum = if dt > 0.0 {
                self.velocity_filter_alpha * self.quantum_rad[i] / dt
            } else {
                0.0
            };
            quantum + self.velocity_lag_s * o.setpoint.qdd[i].abs()
        });
        // The setpoint's acceleration as a fraction of its limits and the speed against
        // 1 rad/s: the model's inertia and Coriolis errors scale with them (see
        // `SafetyLimits::collision_inertia_error_nm`).
        let mut acceleration_fraction: f64 = 0.0;
        let mut speed_rad_s: f64 = 0.0;
        for j in 0..N_JOINTS {
            acceleration_fraction =
                acceleration_fraction.max(o.setpoint.qdd[j].abs() / l.max_acceleration_rad_s2[j]);
            speed_rad_s = speed_rad_s.max(o.qd[j].abs());
        }
        // Friction the observer assumes, and the bound on the model's error this tick.
        let mut friction = model.friction(o.qd);
        let mut bound = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let viscous_error = self.viscous_nm_s_per_rad[i] * velocity_error[i];
            // The arm's friction may differ from the model's by a share of it (identification,
            // temperature, wear).
            let mismatch = l.collision_friction_uncertainty;
            if o.qd[i].abs() <= velocity_error[i] {
                // The joint may be stuck anywhere between its breakaway levels, or sliding
                // either way: the middle of the range is off by at most half of it.
                friction[i] = self.viscous_nm_s_per_rad[i] * o.qd[i] + self.rest_friction_nm[i];
                // Friction scaled by (1 +- u) moves the range's middle by u times it and widens
                // the half range by u times it.
                bound[i] = self.rest_uncertainty_nm[i] * (1.0 + mismatch)
                    + mismatch * self.rest_friction_nm[i].abs()
                    + viscous_error;
            } else {
                bound[i] = viscous_error + mismatch * friction[i].abs();
            }
            bound[i] += l.collision_inertia_error_nm[i] * acceleration_fraction.min(1.0)
                + l.collision_coriolis_error_nm[i] * speed_rad_s * speed_rad_s;
        }
        let gain = l.collision_observer_gain;
        let sample = MomentumSample::of(model, o.q, o.qd);
        let m = sample.inertia;
        let external =
            *self
                .observer
                .update(sample, &(o.tau_applied - friction), dt, gain, |_, _| false);
        // The residual's own recursion applied to the bound, and to the torques the measured
        // contact explains (`J^T w` at the tool centre point: the tool pressing on the world is
        // not a collision).
        let step = (gain * dt).clamp(0.0, 1.0);
        let explained = if o.wrench.fitted && o.wrench.since_sample_s <= l.wrench_stale_s {
            model.jacobian(o.q).transpose() * o.contact_on_tool.to_vector()
        } else {
            JointVector::zeros()
        };
        self.explained_nm += (explained - self.explained_nm) * step;
        for i in 0..N_JOINTS {
            self.model_bound_nm[i] += step * (bound[i] - self.model_bound_nm[i]);
            let mut momentum_error = 0.0;
            for j in 0..N_JOINTS {
                momentum_error += m[(i, j)].abs() * velocity_error[j];
            }
            let threshold = l.collision_threshold_nm[i]
                + l.collision_margin * (self.model_bound_nm[i] + gain * momentum_error);
            let unexplained = external[i] - self.explained_nm[i];
            if exceeds(unexplained.abs(), threshold) {
                found.push(FaultReason::Collision {
                    joint: i + 1,
                    torque_nm: unexplained,
                    threshold_nm: threshold,
                });
            }
        }
    }
}
