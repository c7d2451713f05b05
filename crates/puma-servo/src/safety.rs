//! The safety supervisor's vocabulary: every fault named ([`FaultReason`], with the joint, the
//! value and the limit), the [`Reaction`] each calls for, the set of faults seen in a tick
//! ([`ViolationSet`]) and the limits ([`SafetyLimits`]). The checks and reactions themselves are
//! in [`crate::supervisor`], in one place.
//!
//! A controlled stop (decelerate along the path within limits, then amplifiers off and brakes
//! on) is the reaction while the arm is still controllable; amplifiers off and brakes on at once
//! when it is not (no power, no trustworthy position, an amplifier down, a controller gone
//! wrong).

use puma_hw::{HwFault, N_JOINTS};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why the supervisor stopped the arm.
#[derive(Debug, Error, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "reason", rename_all = "kebab-case")]
pub enum FaultReason {
    /// The emergency stop was pressed.
    #[error("emergency stop pressed")]
    EmergencyStop,
    /// Arm power dropped.
    #[error("arm power lost")]
    ArmPowerLost,
    /// An amplifier reports a fault.
    #[error("joint {joint}: amplifier fault")]
    AmplifierFault {
        /// Joint number, 1 to 6.
        joint: usize,
    },
    /// An encoder changed by more than physically possible.
    #[error(
        "joint {joint}: encoder jumped {delta_counts} counts in one tick (limit {limit_counts})"
    )]
    EncoderJump {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Change (counts).
        delta_counts: i64,
        /// Plausible maximum (counts).
        limit_counts: i64,
    },
    /// An encoder stopped counting while the potentiometer shows the joint moving.
    #[error("joint {joint}: encoder stuck for {stuck_s:.3} s while the potentiometer moved {pot_moved_rad:.4} rad")]
    EncoderStuck {
        /// Joint number, 1 to 6.
        joint: usize,
        /// How long the count has not changed (s).
        stuck_s: f64,
        /// Potentiometer motion meanwhile (rad).
        pot_moved_rad: f64,
    },
    /// Encoder and potentiometer disagree (position overflow test).
    #[error("joint {joint}: encoder {encoder_rad:.4} rad vs potentiometer {pot_rad:.4} rad (tolerance {tolerance_rad:.4} rad)")]
    EncoderPotMismatch {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Encoder angle (rad).
        encoder_rad: f64,
        /// Potentiometer angle (rad).
        pot_rad: f64,
        /// Tolerance (rad).
        tolerance_rad: f64,
    },
    /// A potentiometer reads a rail (open circuit).
    #[error("joint {joint}: potentiometer open circuit (ADC code {code})")]
    PotOpenCircuit {
        /// Joint number, 1 to 6.
        joint: usize,
        /// The potentiometer's ADC code, at one of the converter's rails.
        code: u16,
    },
    /// Joint outside its soft limits (position overflow test).
    #[error("joint {joint}: position {value_rad:.4} rad outside soft limits [{lower_rad:.4}, {upper_rad:.4}] rad")]
    SoftLimit {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Position (rad).
        value_rad: f64,
        /// Lower limit (rad).
        lower_rad: f64,
        /// Upper limit (rad).
        upper_rad: f64,
    },
    /// Joint faster than its limit (maximum joint velocity test).
    #[error("joint {joint}: speed {value_rad_s:.4} rad/s beyond limit {limit_rad_s:.4} rad/s")]
    Overspeed {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Speed (rad/s).
        value_rad_s: f64,
        /// Limit (rad/s).
        limit_rad_s: f64,
    },
    /// Tracking error beyond its bound.
    #[error("joint {joint}: following error {value_rad:.4} rad beyond {limit_rad:.4} rad")]
    FollowingError {
        /// Joint number, 1 to 6.
        joint: usize,
        /// |q_des - q| (rad).
        value_rad: f64,
        /// Bound (rad).
        limit_rad: f64,
    },
    /// The setpoint accelerates too hard.
    #[error("joint {joint}: setpoint acceleration {value_rad_s2:.3} rad/s^2 beyond {limit_rad_s2:.3} rad/s^2")]
    SetpointAcceleration {
        /// Joint number, 1 to 6.
        joint: usize,
        /// |qdd_des| (rad/s^2).
        value_rad_s2: f64,
        /// Limit (rad/s^2).
        limit_rad_s2: f64,
    },
    /// The setpoint acceleration jumps too far in one tick (jerk).
    #[error("joint {joint}: setpoint acceleration jumped {value_rad_s2:.3} rad/s^2 in one tick (limit {limit_rad_s2:.3})")]
    SetpointJerk {
        /// Joint number, 1 to 6.
        joint: usize,
        /// |delta qdd_des| in one tick (rad/s^2).
        value_rad_s2: f64,
        /// Limit (rad/s^2).
        limit_rad_s2: f64,
    },
    /// The controller asked for more torque than the actuators give, for too long.
    #[error("joint {joint}: torque saturated for {saturated_s:.3} s (requested {requested_nm:.2} N m, limit {limit_nm:.2} N m)")]
    TorqueSaturation {
        /// Joint number, 1 to 6.
        joint: usize,
        /// How long (s).
        saturated_s: f64,
        /// Requested (N m).
        requested_nm: f64,
        /// Limit (N m).
        limit_nm: f64,
    },
    /// The external torque estimate says the arm hit something.
    #[error(
        "joint {joint}: collision: external torque {torque_nm:.2} N m beyond {threshold_nm:.2} N m"
    )]
    Collision {
        /// Joint number, 1 to 6.
        joint: usize,
        /// Estimated external torque (N m).
        torque_nm: f64,
        /// Threshold (N m).
        threshold_nm: f64,
    },
    /// The controller produced NaN or infinity.
    #[error("joint {joint}: controller output is not finite")]
    NonFiniteTorque {
        /// Joint number, 1 to 6.
        joint: usize,
    },
    /// Too many consecutive late ticks or skipped deadlines.
    #[error("watchdog: {misses} consecutive missed deadlines (limit {limit})")]
    Watchdog {
        /// Consecutive misses.
        misses: u64,
        /// Consecutive misses allowed: `SafetyLimits::watchdog_s` in ticks.
        limit: u64,
    },
    /// The controlled stop did not bring the arm to rest in time.
    #[error("controlled stop did not finish within {timeout_s:.2} s")]
    StopTimeout {
        /// Time allowed (s).
        timeout_s: f64,
    },
    /// The I/O card failed.
    #[error("I/O failure")]
    IoFailure,
    /// Packets to or from the card lost on too many consecutive ticks.
    #[error(
        "I/O link lost: {consecutive} consecutive ticks without the card's answer (limit {limit})"
    )]
    IoLinkLost {
        /// Consecutive ticks lost.
        consecutive: u32,
        /// Ticks allowed (the wiring file's `lost_packets_fault`).
        limit: u32,
    },
    /// The card's own hardware watchdog has bitten: it dropped the enables by itself.
    #[error("the card's hardware watchdog has bitten (the loop stalled or its packets stopped)")]
    CardWatchdog,
    /// An encoder input reported a signal error of its own: a quadrature sequence the card could
    /// not decode (a lost edge, noise on the lines).
    #[error("joint {joint}: encoder signal error (quadrature sequence the card could not decode)")]
    EncoderSignal {
        /// Joint number, 1 to 6.
        joint: usize,
    },
    /// The contact wrench (the wrist sensor's reading, tared, less the tool's weight) beyond its
    /// limit on one axis.
    #[error("excess force: {axis} = {value:.2} beyond {limit:.2} ({unit})", unit = axis.unit())]
    ExcessForce {
        /// The sensor axis.
        axis: WrenchAxis,
        /// The contact wrench's component there (N or N m, sensor frame).
        value: f64,
        /// The limit (N or N m).
        limit: f64,
    },
    /// The wrist sensor reads the end of its range on one axis: the true load is unknown.
    #[error("wrist sensor saturated: {axis} reads {value:.2} {unit}, the end of its range", unit = axis.unit())]
    WrenchSaturated {
        /// The sensor axis.
        axis: WrenchAxis,
        /// The reading (N or N m, sensor frame).
        value: f64,
    },
    /// No new sample from the wrist sensor for too long while a motion is force-controlled.
    #[error("wrist sensor stale: no new sample for {since_sample_s:.4} s (limit {limit_s:.4} s)")]
    WrenchStale {
        /// Time since the last new sample (s).
        since_sample_s: f64,
        /// The limit (s).
        limit_s: f64,
    },
}

/// An axis of the wrist sensor, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WrenchAxis {
    /// Force along x (N).
    Fx,
    /// Force along y (N).
    Fy,
    /// Force along z (N).
    Fz,
    /// Moment about x (N m).
    Tx,
    /// Moment about y (N m).
    Ty,
    /// Moment about z (N m).
    Tz,
}

impl WrenchAxis {
    /// The axes in the sensor's order.
    pub const ALL: [WrenchAxis; 6] = [
        WrenchAxis::Fx,
        WrenchAxis::Fy,
        WrenchAxis::Fz,
        WrenchAxis::Tx,
        WrenchAxis::Ty,
        WrenchAxis::Tz,
    ];

    /// The axis of index `k` in `[Fx, Fy, Fz, Tx, Ty, Tz]`.
    pub fn of_index(k: usize) -> WrenchAxis {
        Self::ALL[k.min(5)]
    }

    /// `N` or `N m`.
    pub fn unit(self) -> &'static str {
        match self {
            WrenchAxis::Fx | WrenchAxis::Fy | WrenchAxis::Fz => "N",
            _ => "N m",
        }
    }
}

impl std::fmt::Display for WrenchAxis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            WrenchAxis::Fx => "Fx",
            WrenchAxis::Fy => "Fy",
            WrenchAxis::Fz => "Fz",
            WrenchAxis::Tx => "Tx",
            WrenchAxis::Ty => "Ty",
            WrenchAxis::Tz => "Tz",
        })
    }
}

/// True when `value` is beyond `limit` or is NaN: a measurement that cannot be compared fails
/// the check.
pub(crate) fn exceeds(value: f64, limit: f64) -> bool {
    !matches!(
        value.partial_cmp(&limit),
        Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
    )
}

/// What the supervisor does about a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reaction {
    /// Decelerate along the path within limits, then amplifiers off and brakes on.
    ControlledStop,
    /// Amplifiers off and brakes on now.
    Immediate,
}

impl FaultReason {
    /// The reaction this fault calls for.
    pub fn reaction(&self) -> Reaction {
        use FaultReason::*;
        match self {
            EmergencyStop
            | ArmPowerLost
            | AmplifierFault { .. }
            | EncoderJump { .. }
            | EncoderStuck { .. }
            | EncoderPotMismatch { .. }
            | NonFiniteTorque { .. }
            | StopTimeout { .. }
            | IoFailure
            | IoLinkLost { .. }
            | CardWatchdog
            | EncoderSignal { .. } => Reaction::Immediate,
            PotOpenCircuit { .. }
            | SoftLimit { .. }
            | Overspeed { .. }
            | FollowingError { .. }
            | SetpointAcceleration { .. }
            | SetpointJerk { .. }
            | TorqueSaturation { .. }
            | Collision { .. }
            | Watchdog { .. }
            | ExcessForce { .. }
            | WrenchSaturated { .. }
            | WrenchStale { .. } => Reaction::ControlledStop,
        }
    }

    /// Short stable name (`following-error`, ...), as logged.
    pub fn name(&self) -> &'static str {
        use FaultReason::*;
        match self {
            EmergencyStop => "emergency-stop",
            ArmPowerLost => "arm-power-lost",
            AmplifierFault { .. } => "amplifier-fault",
            EncoderJump { .. } => "encoder-jump",
            EncoderStuck { .. } => "encoder-stuck",
            EncoderPotMismatch { .. } => "encoder-pot-mismatch",
            PotOpenCircuit { .. } => "pot-open-circuit",
            SoftLimit { .. } => "soft-limit",
            Overspeed { .. } => "overspeed",
            FollowingError { .. } => "following-error",
            SetpointAcceleration { .. } => "setpoint-acceleration",
            SetpointJerk { .. } => "setpoint-jerk",
            TorqueSaturation { .. } => "torque-saturation",
            Collision { .. } => "collision",
            NonFiniteTorque { .. } => "non-finite-torque",
            Watchdog { .. } => "watchdog",
            StopTimeout { .. } => "stop-timeout",
            IoFailure => "io-failure",
            ExcessForce { .. } => "excess-force",
            WrenchSaturated { .. } => "wrench-saturated",
            WrenchStale { .. } => "wrench-stale",
            IoLinkLost { .. } => "io-link-lost",
            CardWatchdog => "card-watchdog",
            EncoderSignal { .. } => "encoder-signal",
        }
    }

    /// Every reason's name, in the order of [`FaultReason::code`].
    pub const NAMES: [&'static str; 24] = [
        "emergency-stop",
        "arm-power-lost",
        "amplifier-fault",
        "encoder-jump",
        "encoder-stuck",
        "encoder-pot-mismatch",
        "pot-open-circuit",
        "soft-limit",
        "overspeed",
        "following-error",
        "setpoint-acceleration",
        "setpoint-jerk",
        "torque-saturation",
        "collision",
        "non-finite-torque",
        "watchdog",
        "stop-timeout",
        "io-failure",
        "excess-force",
        "wrench-saturated",
        "wrench-stale",
        "io-link-lost",
        "card-watchdog",
        "encoder-signal",
    ];

    /// A small number per reason (its index in [`FaultReason::NAMES`]), for sets of reasons.
    pub fn code(&self) -> u8 {
        use FaultReason::*;
        match self {
            EmergencyStop => 0,
            ArmPowerLost => 1,
            AmplifierFault { .. } => 2,
            EncoderJump { .. } => 3,
            EncoderStuck { .. } => 4,
            EncoderPotMismatch { .. } => 5,
            PotOpenCircuit { .. } => 6,
            SoftLimit { .. } => 7,
            Overspeed { .. } => 8,
            FollowingError { .. } => 9,
            SetpointAcceleration { .. } => 10,
            SetpointJerk { .. } => 11,
            TorqueSaturation { .. } => 12,
            Collision { .. } => 13,
            NonFiniteTorque { .. } => 14,
            Watchdog { .. } => 15,
            StopTimeout { .. } => 16,
            IoFailure => 17,
            ExcessForce { .. } => 18,
            WrenchSaturated { .. } => 19,
            WrenchStale { .. } => 20,
            IoLinkLost { .. } => 21,
            CardWatchdog => 22,
            EncoderSignal { .. } => 23,
        }
    }

    /// The joint (1-based) the fault concerns, if it concerns one.
    pub fn joint(&self) -> Option<usize> {
        use FaultReason::*;
        match *self {
            AmplifierFault { joint }
            | EncoderJump { joint, .. }
            | EncoderStuck { joint, .. }
            | EncoderPotMismatch { joint, .. }
            | PotOpenCircuit { joint, .. }
            | SoftLimit { joint, .. }
            | Overspeed { joint, .. }
            | FollowingError { joint, .. }
            | SetpointAcceleration { joint, .. }
            | SetpointJerk { joint, .. }
            | TorqueSaturation { joint, .. }
            | Collision { joint, .. }
            | EncoderSignal { joint, .. }
            | NonFiniteTorque { joint } => Some(joint),
            EmergencyStop
            | ArmPowerLost
            | Watchdog { .. }
            | StopTimeout { .. }
            | IoFailure
            | IoLinkLost { .. }
            | CardWatchdog
            | ExcessForce { .. }
            | WrenchSaturated { .. }
            | WrenchStale { .. } => None,
        }
    }

    /// Whether the encoder offsets are still trusted after this fault (else the arm must be
    /// calibrated again).
    pub fn keeps_calibration(&self) -> bool {
        !matches!(
            self,
            FaultReason::EncoderJump { .. }
                | FaultReason::EncoderStuck { .. }
                | FaultReason::EncoderPotMismatch { .. }
                | FaultReason::IoFailure
                | FaultReason::IoLinkLost { .. }
                | FaultReason::CardWatchdog
                | FaultReason::EncoderSignal { .. }
        )
    }
}

impl From<HwFault> for FaultReason {
    fn from(f: HwFault) -> Self {
        match f {
            HwFault::EncoderJump {
                joint,
                delta_counts,
                limit_counts,
            } => FaultReason::EncoderJump {
                joint,
                delta_counts,
                limit_counts,
            },
            HwFault::SoftLimit {
                joint,
                position_rad,
                lower_rad,
                upper_rad,
            } => FaultReason::SoftLimit {
                joint,
                value_rad: position_rad,
                lower_rad,
                upper_rad,
            },
            HwFault::EncoderPotMismatch {
                joint,
                encoder_rad,
                pot_rad,
                tolerance_rad,
            } => FaultReason::EncoderPotMismatch {
                joint,
                encoder_rad,
                pot_rad,
                tolerance_rad,
            },
            HwFault::Overspeed {
                joint,
                velocity_rad_s,
                limit_rad_s,
            } => FaultReason::Overspeed {
                joint,
                value_rad_s: velocity_rad_s,
                limit_rad_s,
            },
            HwFault::PotOpenCircuit { joint, code } => FaultReason::PotOpenCircuit { joint, code },
            HwFault::AmplifierFault { joint } => FaultReason::AmplifierFault { joint },
        }
    }
}

/// A set of fault reasons by kind (one bit per [`FaultReason::code`]): every violation the
/// supervisor found in a tick, or over a fault's course. Serialised as the list of names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ViolationSet(u32);

impl ViolationSet {
    /// The empty set.
    pub const EMPTY: ViolationSet = ViolationSet(0);

    /// Adds a reason's kind.
    pub fn insert(&mut self, reason: &FaultReason) {
        self.0 |= 1 << reason.code();
    }

    /// Whether a reason of this name is in the set.
    pub fn contains_name(&self, name: &str) -> bool {
        self.names().any(|n| n == name)
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// All the kinds of `other` added to this set.
    pub fn union(self, other: ViolationSet) -> ViolationSet {
        ViolationSet(self.0 | other.0)
    }

    /// The bits, one per [`FaultReason::code`] (as logged).
    pub fn bits(&self) -> u32 {
        self.0
    }

    /// The names, in code order.
    pub fn names(&self) -> impl Iterator<Item = &'static str> + '_ {
        FaultReason::NAMES
            .iter()
            .enumerate()
            .filter(|(i, _)| self.0 & (1 << i) != 0)
            .map(|(_, n)| *n)
    }
}

impl Serialize for ViolationSet {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.names())
    }
}

impl<'de> Deserialize<'de> for ViolationSet {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let names = Vec::<String>::deserialize(deserializer)?;
        let mut bits = 0u32;
        for name in &names {
            let code = FaultReason::NAMES
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| {
                    serde::de::Error::custom(format!(
                        "unknown fault reason {name:?} (expected one of {})",
                        FaultReason::NAMES.join(", ")
                    ))
                })?;
            bits |= 1 << code;
        }
        Ok(ViolationSet(bits))
    }
}

/// The supervisor's limits. Defaults: the model's soft limits and the I/O file's speed limits
/// (filled in by the servo loop), and the bounds below.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SafetyLimits {
    /// Lower soft limits (rad).
    pub lower_rad: [f64; N_JOINTS],
    /// Upper soft limits (rad).
    pub upper_rad: [f64; N_JOINTS],
    /// Speed limits (rad/s).
    pub max_velocity_rad_s: [f64; N_JOINTS],
    /// Setpoint acceleration limits (rad/s^2).
    pub max_acceleration_rad_s2: [f64; N_JOINTS],
    /// Largest setpoint acceleration change in one tick (rad/s^2), the jerk check. A per-tick
    /// bound rather than a derivative: cubic segments have acceleration steps at their knots.
    pub max_acceleration_step_rad_s2: [f64; N_JOINTS],
    /// Actuator torque limits (N m).
    pub max_torque_nm: [f64; N_JOINTS],
    /// Longest accepted continuous torque saturation (s).
    pub max_saturation_s: f64,
    /// Following-error bounds (rad).
    pub max_following_error_rad: [f64; N_JOINTS],
    /// Encoder-potentiometer tolerance (rad).
    pub pot_tolerance_rad: [f64; N_JOINTS],
    /// An encoder whose count does not change while the potentiometer (an independent
    /// sensor) moves by more than this is stuck (rad). Motion against stiction cannot fake it:
    /// a joint held by friction does not move its potentiometer either.
    pub stuck_pot_motion_rad: f64,
    /// Collision threshold's constant part on the momentum observer's external-torque estimate
    /// (N m): the bound of what the residual contains besides an external torque whatever the
    /// motion, times [`SafetyLimits::collision_margin`]. The supervisor adds the
    /// state-dependent parts (friction near rest, inertia error times the acceleration,
    /// Coriolis error times the speed squared, the velocity estimate's error; see
    /// `supervisor::CollisionCheck`). Per joint, bounded from the model and the simulator's
    /// documented parameters (the test `collision.rs` recomputes each over 5000 poses):
    ///
    /// | joint | gravity: +10 % links / 1 kg payload | current loops' lag `2 K tau_c tau_max` | DAC step | sum | x 1.25 |
    /// |---|---|---|---|---|---|
    /// | 1 | 0 / 0 | 1.79 | 0.03 | 1.82 | 2.27 |
    /// | 2 | 4.60 / 8.47 | 3.09 | 0.05 | 11.6 | 14.5 |
    /// | 3 | 0.88 / 4.24 | 1.54 | 0.02 | 5.80 | 7.25 |
    /// | 4-6 | < 0.003 | 0.69-0.73 | 0.01 | 0.70-0.74 | 0.88-0.93 |
    ///
    /// * gravity: the experiment's plants with every link mass and inertia +10 %
    ///   (`--inertia-scale 1.1`) or a 1 kg payload at the flange, against the nominal model the
    ///   observer runs on; the larger of the two;
    /// * the current servos' first-order lag (`tau_c = 1/(2 pi 500 Hz)`): the torque the
    ///   observer integrates runs ahead of the motor's by `tau_c` times its rate, which the
    ///   residual turns into at most `K tau_c` (0.016 at K = 50) of a full swing `2 tau_max`;
    /// * the 12-bit DAC's step `2 tau_max / 4096`;
    /// * backlash (wrist, 0.1 deg): the rotors (`Jm G^2`, 99 % of the wrist's inertia) carry the
    ///   encoders, and taking up the gap gives the link an impulse `J_link v` (at most 1.6e-3
    ///   kg m^2 x 5 rad/s), `K J_link v` < 0.4 N m in the residual at the wrist's top speed,
    ///   within the wrist's margin (0.18 N m) only below 2.4 rad/s, which the test motions and
    ///   Table 2 stay under.
    ///
    /// Friction near rest is not in this figure: the supervisor adds half the static range (the
    /// observer takes the middle of the range there), filtered as the residual is, instead of the
    /// whole range for a fixed time (that rule hid the simulator's default collision on joint 3,
    /// which slows the joint into the band). Nor is the inertia error at the acceleration
    /// limits: a constant for it held the threshold up near rest, where a slow joint stopped by
    /// an obstacle went unseen (issue 10's command-line campaign).
    pub collision_threshold_nm: [f64; N_JOINTS],
    /// The model's inertia error `max_q sum_j |dM_ij(q)| a_j` at the setpoint acceleration
    /// limits `a_j` (N m, no margin), the larger of the +10 % plant and the 1 kg payload
    /// (`collision.rs` recomputes it over 5000 poses): 6.27, 10.01, 5.01 N m on joints 1-3,
    /// under 0.008 on the wrist. The supervisor scales it by the setpoint's acceleration.
    pub collision_inertia_error_nm: [f64; N_JOINTS],
    /// The model's Coriolis error `max |dC(q, qd) qd|` with every joint at up to 1 rad/s (N m,
    /// no margin; same plants and poses): 1.06, 0.63, 0.38 N m on joints 1-3, under 0.001 on
    /// the wrist. The supervisor scales it by the square of the largest measured speed.
    pub collision_coriolis_error_nm: [f64; N_JOINTS],
    /// Gain of the momentum observer (1/s): the bandwidth of the external-torque estimate.
    pub collision_observer_gain: f64,
    /// Factor on the state-dependent bounds of the collision threshold (friction near rest,
    /// the velocity estimate's error).
    pub collision_margin: f64,
    /// How far the arm's friction may be from the model's, as a fraction of the model's
    /// (default 0: the model's friction is the arm's): the supervisor adds this share of the
    /// model's friction at the measured speed to the collision threshold (near rest it widens
    /// the breakaway range's half by this share of itself and adds this share of its middle).
    /// Set it to what the friction identification is worth: with 0.2, a plant with 20 % more
    /// friction than its model (`puma experiment --friction-scale 1.2`, which sets it so) runs
    /// without a false collision, where with 0 joint 1 "collides" during calibration (friction
    /// is most of its torque). It costs sensitivity in proportion: at 0.2 the smallest
    /// collision found on joint 1 at speed goes from 16 % to 28 % of its torque range, and near
    /// rest joints 1 and 5 no longer tell a slow obstacle from stiction (`collision.rs`).
    pub collision_friction_uncertainty: f64,
    /// How long the loop may run late (consecutive missed deadlines, skipped ones included)
    /// before the watchdog trips (s). libfranka stops after 20 lost packets at 1 kHz.
    pub watchdog_s: f64,
    /// Deceleration of a controlled stop as a fraction of the acceleration limits.
    pub stop_deceleration_fraction: f64,
    /// Extra time a controlled stop may take beyond its planned duration before the arm is
    /// braked regardless (s).
    pub stop_timeout_margin_s: f64,
    /// Limits of the contact wrench on each sensor axis (Fx, Fy, Fz in N; Tx, Ty, Tz in N m):
    /// the `excess-force` check. Defaults 80 N and 8 N m, below the ATI Gamma SI-130-10's
    /// range (130 N on x and y, 10 N m) so the check fires on a reading the sensor still
    /// resolves, and 8x the force experiment's 10 N set-point (an operator's bound, not a
    /// physical one: lower it for a fragile part).
    pub max_contact_wrench: [f64; 6],
    /// Longest gap between new wrist-sensor samples accepted while a motion is
    /// force-controlled (s): five samples at the sensor's 1 kHz.
    pub wrench_stale_s: f64,
}

impl SafetyLimits {
    /// Defaults for the PUMA 560 with the given soft, speed and torque limits.
    pub fn puma560(
        lower_rad: [f64; N_JOINTS],
        upper_rad: [f64; N_JOINTS],
        max_velocity_rad_s: [f64; N_JOINTS],
        max_torque_nm: [f64; N_JOINTS],
    ) -> Self {
        Self {
            lower_rad,
            upper_rad,
            max_velocity_rad_s,
            max_acceleration_rad_s2: [8.0, 8.0, 8.0, 16.0, 16.0, 16.0],
            max_acceleration_step_rad_s2: [6.0, 6.0, 6.0, 12.0, 12.0, 12.0],
            max_torque_nm,
            max_saturation_s: 0.25,
            max_following_error_rad: [0.15, 0.15, 0.15, 0.3, 0.3, 0.3],
            pot_tolerance_rad: [4f64.to_radians(); N_JOINTS],
            stuck_pot_motion_rad: 1.5f64.to_radians(),
            collision_threshold_nm: std::array::from_fn(|i| {
                // Gravity mismatch (N m, table above) plus the current lag and the DAC step of
                // this joint's torque range.
                const GRAVITY_MISMATCH_NM: [f64; N_JOINTS] = [0.0, 8.47, 4.24, 0.003, 0.003, 0.0];
                let lag = 2.0 * 50.0 / (std::f64::consts::TAU * 500.0) * max_torque_nm[i];
                let dac = 2.0 * max_torque_nm[i] / 4096.0;
                1.25 * (GRAVITY_MISMATCH_NM[i] + lag + dac)
            }),
            collision_inertia_error_nm: [6.27, 10.01, 5.01, 0.008, 0.008, 0.008],
            collision_coriolis_error_nm: [1.06, 0.63, 0.38, 0.001, 0.001, 0.001],
            collision_observer_gain: 50.0,
            collision_margin: 1.25,
            collision_friction_uncertainty: 0.0,
            watchdog_s: 0.02,
            stop_deceleration_fraction: 0.5,
            stop_timeout_margin_s: 1.0,
            max_contact_wrench: [80.0, 80.0, 80.0, 8.0, 8.0, 8.0],
            wrench_stale_s: 0.005,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_names_agree() {
        let samples = [
            FaultReason::EmergencyStop,
            FaultReason::ArmPowerLost,
            FaultReason::AmplifierFault { joint: 1 },
            FaultReason::EncoderJump {
                joint: 1,
                delta_counts: 1,
                limit_counts: 0,
            },
            FaultReason::EncoderStuck {
                joint: 1,
                stuck_s: 0.0,
                pot_moved_rad: 0.0,
            },
            FaultReason::EncoderPotMismatch {
                joint: 1,
                encoder_rad: 0.0,
                pot_rad: 0.0,
                tolerance_rad: 0.0,
            },
            FaultReason::PotOpenCircuit { joint: 1, code: 0 },
            FaultReason::SoftLimit {
                joint: 1,
                value_rad: 0.0,
                lower_rad: 0.0,
                upper_rad: 0.0,
            },
            FaultReason::Overspeed {
                joint: 1,
                value_rad_s: 0.0,
                limit_rad_s: 0.0,
            },
            FaultReason::FollowingError {
                joint: 1,
                value_rad: 0.0,
                limit_rad: 0.0,
            },
            FaultReason::SetpointAcceleration {
                joint: 1,
                value_rad_s2: 0.0,
                limit_rad_s2: 0.0,
            },
            FaultReason::SetpointJerk {
                joint: 1,
                value_rad_s2: 0.0,
                limit_rad_s2: 0.0,
            },
            FaultReason::TorqueSaturation {
                joint: 1,
                saturated_s: 0.0,
                requested_nm: 0.0,
                limit_nm: 0.0,
            },
            FaultReason::Collision {
                joint: 1,
                torque_nm: 0.0,
                threshold_nm: 0.0,
            },
            FaultReason::NonFiniteTorque { joint: 1 },
            FaultReason::Watchdog {
                misses: 0,
                limit: 0,
            },
            FaultReason::StopTimeout { timeout_s: 0.0 },
            FaultReason::IoFailure,
            FaultReason::ExcessForce {
                axis: WrenchAxis::Fz,
                value: -90.0,
                limit: 80.0,
            },
            FaultReason::WrenchSaturated {
                axis: WrenchAxis::Tx,
                value: 10.0,
            },
            FaultReason::WrenchStale {
                since_sample_s: 0.006,
                limit_s: 0.005,
            },
            FaultReason::IoLinkLost {
                consecutive: 3,
                limit: 3,
            },
            FaultReason::CardWatchdog,
            FaultReason::EncoderSignal { joint: 2 },
        ];
        assert_eq!(samples.len(), FaultReason::NAMES.len());
        assert_eq!(
            serde_json::to_string(&samples[18]).unwrap(),
            r#"{"reason":"excess-force","axis":"fz","value":-90.0,"limit":80.0}"#
        );
        assert_eq!(
            samples[18].to_string(),
            "excess force: Fz = -90.00 beyond 80.00 (N)"
        );
        for (i, r) in samples.iter().enumerate() {
            assert_eq!(r.code() as usize, i);
            assert_eq!(FaultReason::NAMES[i], r.name());
        }
        let mut set = ViolationSet::EMPTY;
        set.insert(&samples[13]);
        set.insert(&samples[3]);
        assert_eq!(
            set.names().collect::<Vec<_>>(),
            ["encoder-jump", "collision"]
        );
        assert_eq!(
            serde_json::to_string(&set).unwrap(),
            r#"["encoder-jump","collision"]"#
        );
    }
}
