//! Power-on joint calibration from potentiometers and index pulses (the VAL-II start-up
//! routine, on the I/O interface).
//!
//! At power-on the encoder counters start from an arbitrary value, so the joint angles are
//! unknown. For each joint:
//!
//! 1. **Potentiometer.** Hold the arm where it is (brakes released, every joint servoed on its
//!    *relative* encoder position) and average the potentiometer for `settle_s`: a coarse
//!    absolute angle, good to a degree or so.
//! 2. **Index search.** Clear the joint's index latch and move the joint slowly, away from its
//!    nearer soft limit, until the card latches an index pulse (one per motor revolution, i.e.
//!    every 2 pi / |G| of joint angle, at a phase known for the arm).
//! 3. **Pick the index.** The coarse angle at the latch is the potentiometer average plus the
//!    relative motion since; the index whose known angle is nearest is the one that was passed,
//!    provided it is nearer than `index_tolerance` of the index spacing (else the potentiometer
//!    disagrees with the encoders and the joint is refused).
//! 4. **Offset.** The latched count is exactly the count at that index angle, which gives the
//!    encoder offset to within one count.
//! 5. **Stop.** The joint's setpoint slows to rest under the ramp's acceleration; the run ends
//!    once every joint is at rest, so that the loop takes over an arm that is not moving.
//!
//! All selected joints search together, or one after the other (`sequential`). A joint is
//! refused, with the reason, when its potentiometer reads a rail (open circuit), disagrees with
//! the encoders, no index appears within `max_travel_motor_revs` motor revolutions, or the joint
//! does not follow the motion; the others carry on. Loss of arm power, an emergency stop, an
//! amplifier fault or an implausible encoder jump abort the whole calibration with the arm made
//! safe.

use thiserror::Error;

use crate::convert::Conversion;
use crate::encoder::EncoderBank;
use crate::io::{ArmIo, CycleClock, IoError, RawInputs, RawOutputs, N_JOINTS};
use crate::state::VelocityFilter;
use crate::HwFault;

/// The least time the servo holds the stopped setpoints before the run may end (s): about four
/// time constants of its derivative action on joint 1 (`kd / kp` = 29 ms with the default
/// gains), so the stop's transient has died out, and the velocity filter's lag (3 ms) with it.
const SERVO_SETTLE_S: f64 = 0.1;

/// Settings of a calibration run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// Which joints to calibrate.
    pub joints: [bool; N_JOINTS],
    /// One joint at a time (true) or all together (false).
    pub sequential: bool,
    /// Control period (s).
    pub period_s: f64,
    /// Time the arm is held still while the potentiometers are averaged (s).
    pub settle_s: f64,
    /// Joint speed during the index search (rad/s).
    pub search_speed_rad_s: [f64; N_JOINTS],
    /// Motor revolutions travelled without an index before the joint is refused.
    pub max_travel_motor_revs: f64,
    /// After this long in the search, a joint that has moved less than a quarter of the
    /// commanded distance is refused as not moving (s).
    pub stall_time_s: f64,
    /// Largest accepted distance between the coarse angle and the chosen index, as a fraction of
    /// the index spacing.
    pub index_tolerance: f64,
    /// Proportional gain of the holding/search servo (N m/rad).
    pub kp: [f64; N_JOINTS],
    /// Derivative gain (N m s/rad).
    pub kd: [f64; N_JOINTS],
    /// Integral gain (N m/(rad s)).
    pub ki: [f64; N_JOINTS],
    /// Time after which the whole run is abandoned (s).
    pub timeout_s: f64,
    /// Acceleration of the search setpoint when it starts and stops (rad/s^2): the setpoint
    /// reaches the search speed in about 0.1 s instead of stepping to it, so it stays within
    /// the supervisor's setpoint acceleration and jerk bounds.
    pub ramp_acceleration_rad_s2: f64,
    /// The run ends once every joint's setpoint has stopped and every joint is slower than
    /// this (rad/s), so that whoever takes over holds an arm at rest: a handover while a joint
    /// still slides steps its torque from the search's to the hold's, and the collision
    /// observer cannot tell the joint sticking from an obstacle. A joint dithering by a count
    /// does not keep the run going: `settle_s` after the setpoints stopped it ends anyway.
    pub rest_speed_rad_s: f64,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        Self {
            joints: [true; N_JOINTS],
            sequential: false,
            period_s: 1e-3,
            settle_s: 0.3,
            // About one index spacing (3.3-6.7 deg) in two seconds or less.
            search_speed_rad_s: [0.06, 0.04, 0.06, 0.05, 0.05, 0.05],
            max_travel_motor_revs: 1.1,
            stall_time_s: 0.8,
            index_tolerance: 0.4,
            // The seed paper's Table 1 PD gains, with a little integral action against gravity
            // and stiction.
            kp: [700.0, 1100.0, 400.0, 40.0, 30.0, 40.0],
            kd: [20.0, 20.0, 20.0, 5.0, 5.0, 5.0],
            ki: [1400.0, 2200.0, 800.0, 80.0, 60.0, 80.0],
            timeout_s: 60.0,
            ramp_acceleration_rad_s2: 0.5,
            rest_speed_rad_s: 0.01,
        }
    }
}

/// The result for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCalibration {
    /// 1-based joint number.
    pub joint: usize,
    /// Averaged potentiometer angle at the start (rad).
    pub pot_estimate_rad: f64,
    /// Number k of the index passed (its angle is `phase + k * spacing`).
    pub index: i64,
    /// Joint angle of that index (rad).
    pub index_rad: f64,
    /// How far the potentiometer's estimate of the index angle was from it (rad): the
    /// disagreement that was accepted (at most `index_tolerance` of the spacing).
    pub pot_error_rad: f64,
    /// Extended count at joint angle zero, in the frame of [`CalibrationReport::encoders`].
    pub offset_counts: i64,
    /// Time from the start of the run until this joint's index was found (s).
    pub time_s: f64,
}

/// Why one joint, or the whole run, was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CalibrationError {
    /// The potentiometer reads a rail.
    #[error("joint {joint}: potentiometer open circuit (ADC code {code})")]
    PotOpenCircuit {
        /// Joint number, 1 to 6.
        joint: usize,
        /// The code read.
        code: u16,
    },
    /// The coarse angle is too far from every index: potentiometer and encoders disagree.
    #[error(
        "joint {joint}: potentiometer disagrees with the encoders: coarse angle {:.2} deg is \
         {:.2} deg from the nearest index (accepted {:.2} deg)",
        coarse_rad.to_degrees(), distance_rad.to_degrees(), tolerance_rad.to_degrees()
    )]
    PotDisagrees {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Potentiometer angle plus relative motion at the latch (rad).
        coarse_rad: f64,
        /// Distance to the nearest index (rad).
        distance_rad: f64,
        /// Accepted distance (rad).
        tolerance_rad: f64,
    },
    /// No index pulse within the allowed travel.
    #[error(
        "joint {joint}: no index pulse within {travelled_motor_revs:.2} motor revolutions \
         (expected one every revolution)"
    )]
    NoIndex {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Travel before giving up (motor revolutions).
        travelled_motor_revs: f64,
    },
    /// The joint did not follow the search motion.
    #[error(
        "joint {joint}: does not move: {:.3} deg in {waited_s:.1} s for {:.3} deg commanded",
        moved_rad.to_degrees(), commanded_rad.to_degrees()
    )]
    JointDoesNotMove {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Motion seen (rad).
        moved_rad: f64,
        /// Motion commanded (rad).
        commanded_rad: f64,
        /// Time waited (s).
        waited_s: f64,
    },
    /// Arm power is off or was lost.
    #[error("arm power is off")]
    ArmPowerOff,
    /// The emergency stop is pressed.
    #[error("emergency stop pressed")]
    EmergencyStop,
    /// A sensor or amplifier fault.
    #[error("{0}")]
    Fault(HwFault),
    /// The run took longer than the timeout.
    #[error("calibration did not finish within {0:.0} s")]
    Timeout(f64),
    /// The I/O failed.
    #[error("I/O: {0}")]
    Io(#[from] IoError),
    /// The safety supervisor stopped the calibration (the servo loop's fault, by name).
    #[error("stopped by the safety supervisor: {reason}: {message}")]
    Supervisor {
        /// The fault's stable name (`following-error`, ...).
        reason: &'static str,
        /// The fault in words, with joint, value and limit.
        message: String,
    },
    /// The calibration could not start (e.g. the arm is already calibrated, or in a fault).
    #[error("calibration refused: {0}")]
    Refused(String),
}

/// The outcome of a run: per joint a result or the reason it was refused, and the encoder bank
/// whose extended counts the offsets refer to.
#[derive(Debug, Clone)]
pub struct CalibrationReport {
    /// Per joint (only selected joints have entries other than `None`).
    pub joints: [Option<Result<JointCalibration, CalibrationError>>; N_JOINTS],
    /// The counters as extended during the run; keep updating them to keep the offsets valid.
    pub encoders: EncoderBank,
    /// Simulated or wall time the run took (s).
    pub duration_s: f64,
}

impl CalibrationReport {
    /// True when every selected joint was calibrated.
    pub fn all_ok(&self) -> bool {
        self.joints.iter().all(|j| !matches!(j, Some(Err(_))))
    }

    /// Offsets of all joints if every joint was calibrated.
    pub fn offsets(&self) -> Option<[i64; N_JOINTS]> {
        let mut out = [0; N_JOINTS];
        for (i, j) in self.joints.iter().enumerate() {
            match j {
                Some(Ok(c)) => out[i] = c.offset_counts,
                _ => return None,
            }
        }
        Some(out)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum JointPhase {
    Idle,
    Waiting,
    Searching {
        started_s: f64,
        start_rad: f64,
        direction: f64,
        ticks: u32,
    },
    Done,
}

/// Gravity (or any) feed-forward torque from approximate joint angles (rad) -> (N m).
pub type Feedforward<'a> = &'a dyn Fn(&[f64; N_JOINTS]) -> [f64; N_JOINTS];

/// The setpoint of one joint's holding/search servo, in relative coordinates (rad from where the
/// joint was at the first tick): position, velocity and acceleration, changed only under the
/// ramp acceleration so that the supervisor's setpoint checks hold during calibration too.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Ramp {
    q_rad: f64,
    qd_rad_s: f64,
    qdd_rad_s2: f64,
}

impl Ramp {
    /// Moves towards `velocity_rad_s` under `acceleration_rad_s2`, for one tick of `dt` (s).
    fn advance(&mut self, velocity_rad_s: f64, acceleration_rad_s2: f64, dt: f64) {
        let change = (velocity_rad_s - self.qd_rad_s)
            .clamp(-acceleration_rad_s2 * dt, acceleration_rad_s2 * dt);
        let qd = self.qd_rad_s + change;
        self.q_rad += 0.5 * (self.qd_rad_s + qd) * dt;
        self.qdd_rad_s2 = if dt > 0.0 { change / dt } else { 0.0 };
        self.qd_rad_s = qd;
    }

    /// Holds still at `q_rad` (the joint's measured position: the servo stops pushing).
    fn stop_at(&mut self, q_rad: f64) {
        *self = Ramp {
            q_rad,
            ..Ramp::default()
        };
    }
}

/// The calibration as a state machine: feed it each tick's inputs and the extended encoder
/// counts, apply the torque it asks for (the servo loop does so through its safety supervisor).
///
/// Until the offsets are known, its coarse angles (potentiometer average plus relative encoder
/// motion, good to about a degree) are the only absolute position there is: the supervisor
/// checks soft limits, following error and collisions on them.
pub struct Calibrator {
    conversion: Conversion,
    options: CalibrationOptions,
    lower_rad: [f64; N_JOINTS],
    upper_rad: [f64; N_JOINTS],
    started: bool,
    start_counts: [i64; N_JOINTS],
    first_timestamp_ns: u64,
    last_timestamp_ns: u64,
    ramp: [Ramp; N_JOINTS],
    integral: [f64; N_JOINTS],
    velocity: VelocityFilter,
    pot_sum: [f64; N_JOINTS],
    pot_samples: u32,
    pot_estimate: [f64; N_JOINTS],
    phase: [JointPhase; N_JOINTS],
    results: [Option<Result<JointCalibration, CalibrationError>>; N_JOINTS],
    settled: bool,
    stopped: bool,
    /// When every joint's search was over and every setpoint had stopped (s since the start).
    at_rest_since_s: Option<f64>,
}

/// What one tick asks for, and what it saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationStep {
    /// Outputs to write this tick (the torque below through the DAC, amplifiers on).
    pub outputs: RawOutputs,
    /// Joint torque the servo asks for (N m), before the DAC's clipping.
    pub torque_nm: [f64; N_JOINTS],
    /// Coarse joint angles: potentiometer average plus relative encoder motion (rad).
    pub coarse_q_rad: [f64; N_JOINTS],
    /// Joint velocities from encoder differences (rad/s).
    pub qd_rad_s: [f64; N_JOINTS],
    /// The servo's setpoint in the same coarse angles (rad), its velocity (rad/s) and
    /// acceleration (rad/s^2).
    pub target_q_rad: [f64; N_JOINTS],
    /// Setpoint velocity (rad/s).
    pub target_qd_rad_s: [f64; N_JOINTS],
    /// Setpoint acceleration (rad/s^2).
    pub target_qdd_rad_s2: [f64; N_JOINTS],
    /// Set when the run is over.
    pub finished: bool,
}

impl Calibrator {
    /// A new run. `lower_rad`/`upper_rad` are the soft limits (the search moves away from the
    /// nearer one).
    pub fn new(
        conversion: &Conversion,
        options: CalibrationOptions,
        lower_rad: [f64; N_JOINTS],
        upper_rad: [f64; N_JOINTS],
    ) -> Self {
        Self {
            conversion: conversion.clone(),
            options,
            lower_rad,
            upper_rad,
            started: false,
            start_counts: [0; N_JOINTS],
            first_timestamp_ns: 0,
            last_timestamp_ns: 0,
            ramp: [Ramp::default(); N_JOINTS],
            integral: [0.0; N_JOINTS],
            velocity: VelocityFilter::new(50.0),
            pot_sum: [0.0; N_JOINTS],
            pot_samples: 0,
            pot_estimate: [0.0; N_JOINTS],
            phase: options.joints.map(|on| {
                if on {
                    JointPhase::Waiting
                } else {
                    JointPhase::Idle
                }
            }),
            results: [const { None }; N_JOINTS],
            settled: false,
            stopped: false,
            at_rest_since_s: None,
        }
    }

    /// Time since the first tick (s).
    fn elapsed_s(&self) -> f64 {
        (self.last_timestamp_ns - self.first_timestamp_ns) as f64 * 1e-9
    }

    fn fail(&mut self, joint: usize, error: CalibrationError, rel_rad: f64) {
        self.results[joint] = Some(Err(error));
        self.phase[joint] = JointPhase::Done;
        self.ramp[joint].stop_at(rel_rad);
    }

    /// Ends every search where the joints are and holds them there (a controlled stop asked for
    /// by the supervisor): the run will not finish; the caller switches the arm off once it is at
    /// rest.
    pub fn stop(&mut self) {
        self.stopped = true;
    }

    /// Whether [`Calibrator::stop`] was called.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// One tick. `encoders` holds this tick's extended counts (the caller updates the bank
    /// first and handles implausible jumps). A global fault (power, e-stop, amplifier) is an
    /// `Err`; the caller must then make the arm safe.
    pub fn tick(
        &mut self,
        inputs: &RawInputs,
        encoders: &EncoderBank,
        feedforward: Option<Feedforward<'_>>,
    ) -> Result<CalibrationStep, CalibrationError> {
        if inputs.estop_pressed {
            return Err(CalibrationError::EmergencyStop);
        }
        if !inputs.arm_power_on {
            return Err(CalibrationError::ArmPowerOff);
        }
        if let Some(j) = inputs.amplifier_fault.iter().position(|&f| f) {
            return Err(CalibrationError::Fault(HwFault::AmplifierFault {
                joint: j + 1,
            }));
        }
        let ext = encoders.extended();
        let dt = if !self.started {
            self.started = true;
            self.first_timestamp_ns = inputs.timestamp_ns;
            self.start_counts = ext;
            for i in 0..N_JOINTS {
                self.pot_estimate[i] = self.conversion.pot_to_rad(i, inputs.pot_adc[i]);
            }
            self.options.period_s
        } else {
            (inputs.timestamp_ns.saturating_sub(self.last_timestamp_ns)) as f64 * 1e-9
        };
        self.last_timestamp_ns = inputs.timestamp_ns;
        let now = self.elapsed_s();
        if now > self.options.timeout_s {
            return Err(CalibrationError::Timeout(self.options.timeout_s));
        }
        let mut rel = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            rel[i] = self
                .conversion
                .delta_counts_to_rad(i, (ext[i] - self.start_counts[i]) as f64);
        }
        let qd = self.velocity.update(&rel, dt);

        // Potentiometers: open-circuit check every tick for joints still to calibrate; average
        // while settling.
        for i in 0..N_JOINTS {
            if matches!(
                self.phase[i],
                JointPhase::Waiting | JointPhase::Searching { .. }
            ) && self.conversion.pot_code_on_rail(inputs.pot_adc[i])
            {
                self.fail(
                    i,
                    CalibrationError::PotOpenCircuit {
                        joint: i + 1,
                        code: inputs.pot_adc[i],
                    },
                    rel[i],
                );
            }
        }
        if !self.settled {
            self.pot_samples += 1;
            for i in 0..N_JOINTS {
                // Refer each sample back to the start position.
                self.pot_sum[i] += self.conversion.pot_to_rad(i, inputs.pot_adc[i]) - rel[i];
                self.pot_estimate[i] = self.pot_sum[i] / self.pot_samples as f64;
            }
            if now >= self.options.settle_s {
                self.settled = true;
            }
        }

        let mut clear = [false; N_JOINTS];
        if self.stopped {
            for r in self.ramp.iter_mut() {
                r.advance(0.0, self.options.ramp_acceleration_rad_s2, dt);
            }
        } else if self.settled {
            self.advance_searches(inputs, encoders, &rel, now, dt, &mut clear);
        }

        // Servo every joint on its relative target.
        let mut coarse = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            coarse[i] = self.pot_estimate[i] + rel[i];
        }
        let ff = feedforward.map(|f| f(&coarse)).unwrap_or([0.0; N_JOINTS]);
        let mut torque = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let o = &self.options;
            let e = self.ramp[i].q_rad - rel[i];
            let limit = 0.3 * self.conversion.max_joint_torque_nm[i];
            self.integral[i] = (self.integral[i] + o.ki[i] * e * dt).clamp(-limit, limit);
            torque[i] =
                o.kp[i] * e + o.kd[i] * (self.ramp[i].qd_rad_s - qd[i]) + self.integral[i] + ff[i];
        }
        let dac = self.conversion.torque_to_dac(&torque);
        let searches_over = !self.stopped
            && self
                .phase
                .iter()
                .all(|p| matches!(p, JointPhase::Idle | JointPhase::Done))
            && self.ramp.iter().all(|r| r.qd_rad_s == 0.0);
        let finished = if searches_over {
            let since = *self.at_rest_since_s.get_or_insert(now);
            let held_s = now - since;
            (held_s >= SERVO_SETTLE_S && qd.iter().all(|v| v.abs() < self.options.rest_speed_rad_s))
                || held_s >= self.options.settle_s
        } else {
            self.at_rest_since_s = None;
            false
        };
        Ok(CalibrationStep {
            outputs: RawOutputs {
                dac_codes: dac.codes,
                amplifiers_enabled: true,
                brakes_released: true,
                clear_index_latch: clear,
            },
            torque_nm: torque,
            coarse_q_rad: coarse,
            qd_rad_s: qd,
            target_q_rad: std::array::from_fn(|i| self.pot_estimate[i] + self.ramp[i].q_rad),
            target_qd_rad_s: self.ramp.map(|r| r.qd_rad_s),
            target_qdd_rad_s2: self.ramp.map(|r| r.qdd_rad_s2),
            finished,
        })
    }

    fn advance_searches(
        &mut self,
        inputs: &RawInputs,
        encoders: &EncoderBank,
        rel: &[f64; N_JOINTS],
        now: f64,
        dt: f64,
        clear: &mut [bool; N_JOINTS],
    ) {
        let searching = self
            .phase
            .iter()
            .any(|p| matches!(p, JointPhase::Searching { .. }));
        let accel = self.options.ramp_acceleration_rad_s2;
        for i in 0..N_JOINTS {
            match self.phase[i] {
                JointPhase::Waiting if !self.options.sequential || !searching => {
                    // Move away from the nearer soft limit.
                    let coarse = self.pot_estimate[i] + rel[i];
                    let direction = if coarse - self.lower_rad[i] < self.upper_rad[i] - coarse {
                        1.0
                    } else {
                        -1.0
                    };
                    self.phase[i] = JointPhase::Searching {
                        started_s: now,
                        start_rad: rel[i],
                        direction,
                        ticks: 0,
                    };
                    self.ramp[i].stop_at(self.ramp[i].q_rad);
                    clear[i] = true;
                    if self.options.sequential {
                        // The others keep holding this tick.
                        for r in self.ramp.iter_mut() {
                            r.advance(0.0, accel, dt);
                        }
                        return;
                    }
                }
                JointPhase::Searching {
                    started_s,
                    start_rad,
                    direction,
                    ticks,
                } => {
                    let elapsed = now - started_s;
                    self.ramp[i].advance(direction * self.options.search_speed_rad_s[i], accel, dt);
                    let commanded = (self.ramp[i].q_rad - start_rad).abs();
                    self.phase[i] = JointPhase::Searching {
                        started_s,
                        start_rad,
                        direction,
                        ticks: ticks + 1,
                    };
                    let moved = rel[i] - start_rad;
                    // The latch cleared by this search's first write shows from the second read.
                    if ticks >= 2 && inputs.index_latched[i] {
                        self.latch_found(i, inputs, encoders, rel[i], now);
                        continue;
                    }
                    let conv = &self.conversion;
                    let travelled_revs =
                        (conv.rad_to_counts(i, moved)).abs() / conv.counts_per_motor_rev[i] as f64;
                    if travelled_revs > self.options.max_travel_motor_revs {
                        self.fail(
                            i,
                            CalibrationError::NoIndex {
                                joint: i + 1,
                                travelled_motor_revs: travelled_revs,
                            },
                            rel[i],
                        );
                    } else if elapsed > self.options.stall_time_s && moved.abs() < 0.25 * commanded
                    {
                        self.fail(
                            i,
                            CalibrationError::JointDoesNotMove {
                                joint: i + 1,
                                moved_rad: moved,
                                commanded_rad: commanded,
                                waited_s: elapsed,
                            },
                            rel[i],
                        );
                    }
                }
                _ => self.ramp[i].advance(0.0, accel, dt),
            }
        }
    }

    /// The index of joint `i` was latched: pick it, or refuse the joint.
    fn latch_found(
        &mut self,
        i: usize,
        inputs: &RawInputs,
        encoders: &EncoderBank,
        rel_rad: f64,
        now: f64,
    ) {
        let conv = &self.conversion;
        let latch = encoders
            .counter(i)
            .extend_nearby(inputs.index_latch_counts[i]);
        let latch_rel = conv.delta_counts_to_rad(i, (latch - self.start_counts[i]) as f64);
        let coarse = self.pot_estimate[i] + latch_rel;
        let index_rad = conv.nearest_index_rad(i, coarse);
        let spacing = conv.index_spacing_rad[i];
        let distance = (coarse - index_rad).abs();
        let tolerance = self.options.index_tolerance * spacing;
        if distance > tolerance {
            self.fail(
                i,
                CalibrationError::PotDisagrees {
                    joint: i + 1,
                    coarse_rad: coarse,
                    distance_rad: distance,
                    tolerance_rad: tolerance,
                },
                rel_rad,
            );
            return;
        }
        let k = ((index_rad - conv.index_phase_joint_rad[i]) / spacing).round();
        let offset = latch as f64 - conv.rad_to_counts(i, index_rad);
        self.results[i] = Some(Ok(JointCalibration {
            joint: i + 1,
            pot_estimate_rad: self.pot_estimate[i],
            index: k as i64,
            index_rad,
            pot_error_rad: coarse - index_rad,
            offset_counts: offset.round() as i64,
            time_s: now,
        }));
        // The joint's setpoint slows down under the ramp's acceleration from here (the last
        // arm of `advance_searches`): a stop at once would step the torque while the joint
        // slides. It slows from where the joint is, not from where the setpoint had got to
        // (ahead by the servo's lag, which depends on the arm): the arm comes to rest the
        // ramp's stopping distance past the index, whatever its dynamics.
        self.ramp[i].q_rad = rel_rad;
        self.phase[i] = JointPhase::Done;
    }

    /// The report (call once the run is finished), with the encoder bank whose extended counts
    /// the offsets refer to.
    pub fn into_report(self, encoders: &EncoderBank) -> CalibrationReport {
        let duration_s = if self.started { self.elapsed_s() } else { 0.0 };
        CalibrationReport {
            joints: self.results,
            encoders: encoders.clone(),
            duration_s,
        }
    }
}

/// Runs a whole calibration on an arm, paced by its clock, and leaves the arm safe (amplifiers
/// off, brakes on) whatever the outcome.
///
/// This is the I/O-level routine on its own, **without the safety supervisor**: it exists to
/// test the routine against an arm model at the I/O layer. Programs that move an arm calibrate
/// through the servo loop (`puma_servo::ServoLoop::calibrate`), where every check of the
/// supervisor runs during the calibration too.
pub fn calibrate<A: ArmIo + CycleClock>(
    arm: &mut A,
    conversion: &Conversion,
    options: CalibrationOptions,
    lower_rad: [f64; N_JOINTS],
    upper_rad: [f64; N_JOINTS],
    feedforward: Option<Feedforward<'_>>,
) -> Result<CalibrationReport, CalibrationError> {
    let mut calibrator = Calibrator::new(conversion, options, lower_rad, upper_rad);
    let period_ns = (options.period_s * 1e9).round() as u64;
    let mut deadline = arm.now_ns();
    let mut encoders: Option<EncoderBank> = None;
    let mut last_timestamp_ns = 0;
    let outcome = loop {
        let inputs = match arm.read_inputs() {
            Ok(i) => i,
            Err(e) => break Err(CalibrationError::Io(e)),
        };
        let bank = match encoders.as_mut() {
            None => encoders.insert(EncoderBank::new(
                conversion.counter_bits(),
                &inputs.encoder_counts,
                &conversion.max_velocity_rad_s,
                &conversion.counts_per_joint_rad,
                options.period_s,
            )),
            Some(bank) => {
                let dt = inputs.timestamp_ns.saturating_sub(last_timestamp_ns) as f64 * 1e-9;
                if let Err(e) = bank.update(&inputs.encoder_counts, dt / options.period_s) {
                    break Err(CalibrationError::Fault(e));
                }
                bank
            }
        };
        last_timestamp_ns = inputs.timestamp_ns;
        match calibrator.tick(&inputs, bank, feedforward) {
            Ok(step) => {
                if let Err(e) = arm.write_outputs(&step.outputs) {
                    break Err(CalibrationError::Io(e));
                }
                if step.finished {
                    break Ok(());
                }
            }
            Err(e) => break Err(e),
        }
        deadline += period_ns;
        arm.wait_until(deadline);
    };
    // Make the arm safe before reporting anything.
    let safe = arm.write_outputs(&RawOutputs::SAFE);
    outcome?;
    safe?;
    let bank = encoders.expect("a finished run has read the arm at least once");
    Ok(calibrator.into_report(&bank))
}
