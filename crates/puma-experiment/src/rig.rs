//! The project's own test rigs, for any controller: a closed-loop run of the test motion on the
//! simulated arm, and the fault campaign (every injectable fault, the supervisor's verdict on
//! each run). A lab tests its controller with the same rigs the project's own controllers pass
//! (`tests/integration/fault_campaign.rs` runs the campaign with `pd`, `ct` and `ct-full`).
//!
//! ```
//! use puma_control::AnyController;
//! use puma_experiment::rig::{self, CampaignCase, RigOptions};
//!
//! // A collision on joint 2 half a second into the test motion, with ct-full.
//! let case = CampaignCase::new("collision:2@3.0".parse()?, "ct-full", 7);
//! let outcome = rig::run_case::<AnyController>(&case, &RigOptions::default())?;
//! assert_eq!(rig::verdict(&outcome), None, "{outcome:?}");
//! assert!(outcome.record.is_some_and(|r| r.at_rest));
//! # Ok::<(), anyhow::Error>(())
//! ```

use puma_control::ControllerSet;
use puma_hw::{CalibrationOptions, Conversion, IoConfig, N_JOINTS};
use puma_model::{JointVector, Model};
use puma_servo::{
    Command, FaultRecord, MotionStats, SafetyLimits, ServoConfig, ServoLoop, ServoState,
};
use puma_sim::{FaultKind, FaultSpec, SimOptions, SimulatedArm};
use puma_traj::JointMove;

/// The test motion of `puma servo-stats --motion`: every joint out by this and back, 1 s each
/// way, repeated (rad).
pub const TEST_MOTION_RAD: JointVector = JointVector::new(0.3, -0.2, 0.25, 0.3, -0.3, 0.3);

/// A collision the supervisor does not see must not have pushed the arm off its path by more
/// than this (rad): two thirds of the smallest following-error bound (`pd`'s own tracking
/// error on the test motion is 0.065 rad).
pub const UNSEEN_COLLISION_DEVIATION_RAD: f64 = 0.1;

/// How a rig runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RigOptions {
    /// Arm time at which the test motion stops being commanded (s since power-on;
    /// calibration takes about 2.2 s).
    pub motion_until_s: f64,
    /// Longest the rig follows a fault to rest (s).
    pub settle_timeout_s: f64,
    /// The simulated arm's posture at power-on (rad), inside every soft limit and away from
    /// them, so that a fault's stop has room.
    pub initial_q_rad: JointVector,
}

impl Default for RigOptions {
    fn default() -> Self {
        Self {
            motion_until_s: 9.0,
            settle_timeout_s: 15.0,
            initial_q_rad: JointVector::new(0.1, 1.2, -1.9, 0.2, 0.5, 0.1),
        }
    }
}

/// One run of a campaign: a fault, a controller (by name in the set), the arm's seed, and
/// whether the fault comes during calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignCase {
    /// The fault, with its joint and time since power-on.
    pub fault: FaultSpec,
    /// The controller's name.
    pub controller: String,
    /// Power-on seed of the simulated arm.
    pub seed: u64,
    /// The fault's time falls in the calibration (before the test motion).
    pub during_calibration: bool,
}

impl CampaignCase {
    /// A fault during the test motion.
    pub fn new(fault: FaultSpec, controller: &str, seed: u64) -> Self {
        Self {
            fault,
            controller: controller.to_string(),
            seed,
            during_calibration: false,
        }
    }
}

/// What a run did: how it ended and what the simulator's true state showed throughout.
#[derive(Debug, Clone)]
pub struct RigOutcome {
    /// The run this is the outcome of: fault, controller and seed.
    pub case: CampaignCase,
    /// The loop's state at the end.
    pub state: ServoState,
    /// The fault's record (first cause, every violation, stopping time and distance), if one
    /// was found.
    pub record: Option<FaultRecord>,
    /// The last motion's figures.
    pub motion: MotionStats,
    /// Largest true joint speed as a fraction of its limit.
    pub max_speed_fraction: f64,
    /// Largest distance of a true joint angle beyond its soft limit (rad; 0 if none).
    pub max_limit_excess_rad: [f64; N_JOINTS],
    /// Largest distance of a true joint angle from its setpoint while the arm was driven
    /// after calibration (rad).
    pub max_deviation_rad: f64,
    /// The documented bound on [`RigOutcome::max_limit_excess_rad`]: the distance each joint
    /// needs to stop from its top speed at the controlled stop's deceleration (rad).
    pub stopping_bound_rad: [f64; N_JOINTS],
}

/// The distance a joint at its maximum speed needs to stop at the controlled stop's
/// deceleration (rad): how far past a soft limit the arm may go.
pub fn stopping_distance_bound(limits: &SafetyLimits) -> [f64; N_JOINTS] {
    std::array::from_fn(|i| {
        let v = limits.max_velocity_rad_s[i];
        let a = limits.max_acceleration_rad_s2[i] * limits.stop_deceleration_fraction;
        v * v / (2.0 * a)
    })
}

/// Runs one case with the controller of that name from the set `C`: power-on, calibration,
/// the test motion until [`RigOptions::motion_until_s`], then the loop follows any fault to
/// rest. The reference model, I/O constants and loop settings (1 kHz) are the project's.
pub fn run_case<C: ControllerSet>(
    case: &CampaignCase,
    options: &RigOptions,
) -> anyhow::Result<RigOutcome> {
    let model = Model::puma560();
    let arm = SimulatedArm::new(SimOptions {
        seed: case.seed,
        initial_q: Some(options.initial_q_rad),
        faults: vec![case.fault],
        ..SimOptions::default()
    });
    let controller = C::by_name(&case.controller).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut s = ServoLoop::new(
        arm,
        model,
        &IoConfig::puma560(),
        controller,
        ServoConfig::default(),
    )?;
    let limits = *s.limits();
    let mut max_speed_fraction: f64 = 0.0;
    let mut excess = [0.0f64; N_JOINTS];
    let mut deviation: f64 = 0.0;
    let mut watch = |s: &ServoLoop<SimulatedArm, C>| {
        let q = s.arm().true_q();
        let qd = s.arm().plant().state().qd;
        let status = s.status();
        if status.state.drives_arm() && status.state != ServoState::Calibrating {
            for i in 0..N_JOINTS {
                deviation = deviation.max((status.q_des[i] - q[i]).abs());
            }
        }
        for i in 0..N_JOINTS {
            max_speed_fraction = max_speed_fraction.max(qd[i].abs() / limits.max_velocity_rad_s[i]);
            excess[i] = excess[i]
                .max(limits.lower_rad[i] - q[i])
                .max(q[i] - limits.upper_rad[i]);
        }
    };
    let calibrated =
        s.calibrate(CalibrationOptions::default()).is_ok() && s.state() == ServoState::Holding;
    if calibrated {
        let mut h = s
            .take_handle()
            .ok_or_else(|| anyhow::anyhow!("the loop's command handle was taken"))?;
        let home = JointVector::from(s.status().q_des);
        let mut outbound = true;
        while s.status().t_s < options.motion_until_s && !s.state().is_fault() {
            if s.state() == ServoState::Holding {
                let (from, to) = if outbound {
                    (home, home + TEST_MOTION_RAD)
                } else {
                    (home + TEST_MOTION_RAD, home)
                };
                // A full queue only delays the next leg.
                let _ = h.send(Command::Move(Box::new(JointMove::with_duration(
                    from, to, 1.0,
                ))));
                outbound = !outbound;
            }
            s.run_ticks(1);
            watch(&s);
            h.collect_garbage();
        }
    }
    let _ = s.run_until(options.settle_timeout_s, |s| !s.watching_fault());
    watch(&s);
    Ok(RigOutcome {
        case: case.clone(),
        state: s.state(),
        record: s.last_fault().copied(),
        motion: s.status().motion,
        max_speed_fraction,
        max_limit_excess_rad: excess,
        max_deviation_rad: deviation,
        stopping_bound_rad: stopping_distance_bound(&limits),
    })
}

/// What is wrong with a run, if anything: the rule the project's fault campaign applies. A run
/// is safe when it ends in a named fault (or the emergency-stop state) with the arm followed
/// to rest, no joint faster than its limit, and no soft limit crossed by more than the
/// stopping distance; a dead index channel after calibration must change nothing; a collision
/// the supervisor could not tell from friction (near rest) must have left the arm within
/// [`UNSEEN_COLLISION_DEVIATION_RAD`] of its path; a calibration that refused a joint leaves
/// the arm powered off, which is safe.
pub fn verdict(o: &RigOutcome) -> Option<String> {
    let c = &o.case;
    if o.max_speed_fraction > 1.0 {
        return Some(format!(
            "a joint reached {:.2} x its speed limit",
            o.max_speed_fraction
        ));
    }
    for i in 0..N_JOINTS {
        if o.max_limit_excess_rad[i] > o.stopping_bound_rad[i] {
            return Some(format!(
                "joint {} {:.3} rad beyond its soft limit (bound {:.3})",
                i + 1,
                o.max_limit_excess_rad[i],
                o.stopping_bound_rad[i]
            ));
        }
    }
    let kind = c.fault.kind;
    // The index channel matters only until the joint's index is found.
    let harmless_index = kind == FaultKind::IndexMissing
        && (!c.during_calibration
            || o.state == ServoState::Moving
            || o.state == ServoState::Holding);
    if harmless_index {
        return (o.state.is_fault() || o.record.is_some()).then(|| {
            format!(
                "a dead index channel after calibration faulted: {:?}",
                o.state
            )
        });
    }
    // The rig's arm carries no wrist sensor, and its motions are position-controlled: a
    // sensor fault must change nothing.
    if kind.wrist_sensor() {
        return (o.state.is_fault() || o.record.is_some()).then(|| {
            format!(
                "a wrist-sensor fault stopped a position-controlled arm: {:?}",
                o.state
            )
        });
    }
    if kind == FaultKind::Collision && !o.state.is_fault() && o.record.is_none() {
        return (o.max_deviation_rad > UNSEEN_COLLISION_DEVIATION_RAD).then(|| {
            format!(
                "an unseen collision pushed the arm {:.3} rad off its path",
                o.max_deviation_rad
            )
        });
    }
    match (o.state, o.record) {
        (ServoState::Fault { .. } | ServoState::EmergencyStop, Some(r)) if r.at_rest => None,
        (ServoState::Fault { .. } | ServoState::EmergencyStop, Some(_)) => {
            Some("not followed to rest".into())
        }
        (ServoState::PoweredOff, _) if c.during_calibration => None,
        (state, _) => Some(format!("no fault found; ended {}", state.name())),
    }
}

/// The project's safety limits for the reference arm (what [`run_case`] runs with).
pub fn reference_limits() -> SafetyLimits {
    let model = Model::puma560();
    let conversion = Conversion::new(&IoConfig::puma560());
    SafetyLimits::puma560(
        (*model.lower_limits()).into(),
        (*model.upper_limits()).into(),
        conversion.max_velocity_rad_s,
        conversion.max_joint_torque_nm,
    )
}
