//! # puma-traj: trajectories
//!
//! The trajectory block of the seed paper's Figure 2: something the servo loop samples every
//! tick for the desired joint angles, velocities and accelerations. [`Trajectory`] is the
//! interface; [`Hold`] keeps a pose and [`JointMove`] is a rest-to-rest point-to-point motion
//! (quintic, time chosen so joint velocity and acceleration limits hold).
//!
//! Cartesian knot points (the seed paper's Table 2) go through [`knots`] (the knot file, TOML
//! or JSON), [`task_frame`] (where the knots are measured from) and [`oat`] (Unimation's O, A, T
//! hand angles) into [`plan`] (inverse kinematics with branch continuity, inverse Jacobian for
//! knot velocities, one cubic per joint per segment), and [`validate`] checks the result against
//! joint, speed, acceleration and torque limits before anything moves; [`continuity`] checks
//! one tick's setpoint against the next as the servo loop's supervisor will.
//!
//! A lab's own generator implements [`Trajectory`]; its documentation says what the loop
//! requires of it and how to check a generator before it moves the arm.
//!
//! Sampling never allocates: trajectories are built outside the servo loop and handed to it.
//!
//! A point-to-point move of the waist by 0.5 rad within 1 rad/s and 2 rad/s^2: the quintic's
//! peak acceleration `10/sqrt(3) |dq| / T^2` sets its duration (the speed alone would allow
//! `1.875 |dq| / 1 = 0.94 s`); it starts and ends at rest and passes the midpoint at peak speed.
//!
//! ```
//! use puma_model::JointVector;
//! use puma_traj::{JointMove, Trajectory};
//! let start = JointVector::new(0.0, 1.5, -1.5, 0.0, 0.0, 0.0);
//! let goal = start + JointVector::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
//! let limits = (JointVector::repeat(1.0), JointVector::repeat(2.0));
//! let motion = JointMove::within_limits(start, goal, &limits.0, &limits.1, 0.0).unwrap();
//! let duration_s = (10.0 / 3f64.sqrt() * 0.5 / 2.0).sqrt();
//! assert!((motion.duration_s() - duration_s).abs() < 1e-12);
//!
//! let first = motion.sample(0.0);
//! assert_eq!((first.q, first.qd, first.qdd), (start, JointVector::zeros(), JointVector::zeros()));
//! let last = motion.sample(motion.duration_s());
//! assert_eq!((last.q, last.qd, last.qdd), (goal, JointVector::zeros(), JointVector::zeros()));
//! let middle = motion.sample(duration_s / 2.0);
//! assert!((middle.q - (start + goal) / 2.0).norm() < 1e-12);
//! assert!((middle.qd[0] - 1.875 * 0.5 / duration_s).abs() < 1e-12);
//! ```

#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

pub mod cartesian;
pub mod continuity;
pub mod knots;
pub mod line;
pub mod oat;
pub mod plan;
pub mod task_frame;
pub mod validate;

use puma_model::{JointVector, N_JOINTS};
use thiserror::Error;

/// Desired joint state at one instant (rad, rad/s, rad/s^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// Joint angles (rad).
    pub q: JointVector,
    /// Joint velocities (rad/s).
    pub qd: JointVector,
    /// Joint accelerations (rad/s^2).
    pub qdd: JointVector,
}

impl Setpoint {
    /// At rest at `q`.
    pub fn rest(q: JointVector) -> Self {
        Self {
            q,
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
        }
    }
}

/// A joint-space trajectory the servo loop samples: the extension point for a lab's own
/// trajectory generator.
///
/// # Writing a generator
///
/// A generator is any `Send` type that can say, for any time, where the joints should be and
/// how they should be moving. Build everything (solve for coefficients, run inverse kinematics,
/// allocate tables) **before** the motion, in the generator's constructor: the servo loop calls
/// [`Trajectory::sample`] inside its real-time tick, where nothing may allocate, lock or block.
/// Cartesian knots become joint knots as the project's planner does it ([`plan::plan`]: inverse
/// kinematics nearest the previous knot, keeping the configuration letters; its
/// [`plan::Plan::knots`] are the joint knots, at the knot file's times), so a generator that only
/// interpolates differently takes those knots and leaves the kinematics to the planner.
///
/// What the loop requires of the samples, and what happens otherwise:
///
/// * **Units and frame**: joint angles (rad), velocities (rad/s) and accelerations (rad/s^2)
///   of the model the loop runs (its joint convention and zero), [`Setpoint::q`], `qd` and
///   `qdd`. `qd` must be the derivative of `q` and `qdd` that of `qd`: the controllers use them
///   as feed-forward (computed torque applies `M(q) qdd`).
/// * **Start**: `sample(0.0).q` within 1 mrad of the pose the loop holds, or the command is
///   refused (`Rejection::TrajectoryStartMismatch`, with the joint and the distance). A
///   trajectory starts from the setpoint held before it, at rest.
/// * **Any time, not just ticks**: the loop samples at its tick times, and a controlled stop
///   (a cancel, a fault's stop) replays the path slower to rest, sampling between ticks. Times
///   before 0 are sampled as 0, times beyond [`Trajectory::duration_s`] as the end.
/// * **End**: when the path time reaches `duration_s()` the loop holds `sample(duration_s()).q`
///   at rest, so a trajectory ends at rest (`qd = qdd = 0`) or its setpoint jumps.
/// * **Limits, every tick**: the supervisor stops the arm (controlled stop, then amplifiers off
///   and brakes on) when the setpoint's acceleration exceeds `SafetyLimits::max_acceleration_rad_s2`
///   (`setpoint-acceleration`) or changes by more than `max_acceleration_step_rad_s2` from one
///   tick to the next (`setpoint-jerk`, 6 rad/s^2 on joints 1-3 and 12 on the wrist by default:
///   the step from the hold into the first sample and out of the last one count), when the
///   measured speed exceeds the speed limits (`overspeed`), the arm lags the setpoint by more
///   than the following-error bound (`following-error`), a joint leaves its soft limits
///   (`soft-limit`) or the torque saturates for 0.25 s (`torque-saturation`). The table of every
///   check is in `puma_servo::supervisor`. A generator is never trusted: whatever it returns,
///   NaN included, the supervisor reacts the same way.
///
/// # Checking a generator before it moves the arm
///
/// Two checks, both on any `&dyn Trajectory`, find these problems before the motion instead of
/// as a stop in the middle of it:
///
/// * [`validate::validate_trajectory`] samples it every millisecond against the joint limits,
///   speed, acceleration and the model's torque `rnea(q, qd, qdd)`, with the limits the
///   supervisor enforces (`puma_tasks::planning::plan_limits`, or `puma_tasks::planning::validate_path`
///   in one call); every violation names the segment, joint, time, value and limit;
/// * [`continuity::check_continuity`] samples it at the loop's period from the held pose to the
///   hold after its end and checks every step: the start, the acceleration step (the
///   supervisor's jerk check), velocity jumps, and that the velocities are the positions'
///   derivative.
///
/// `openpuma::Arm::check` runs both with the limits of the loop it is about to run on.
///
/// ```
/// use puma_model::JointVector;
/// use puma_traj::continuity::{check_continuity, ContinuityLimits};
/// use puma_traj::{Setpoint, Trajectory};
///
/// /// Joint 1 swings by `amplitude_rad` and back: q = a (1 - cos(2 pi t / T)) / 2.
/// struct Swing {
///     start: JointVector,
///     amplitude_rad: f64,
///     period_s: f64,
/// }
///
/// impl Trajectory for Swing {
///     fn duration_s(&self) -> f64 {
///         self.period_s
///     }
///     fn sample(&self, t_s: f64) -> Setpoint {
///         let w = std::f64::consts::TAU / self.period_s;
///         let t = t_s.clamp(0.0, self.period_s);
///         let mut s = Setpoint::rest(self.start);
///         s.q[0] += 0.5 * self.amplitude_rad * (1.0 - (w * t).cos());
///         s.qd[0] = 0.5 * self.amplitude_rad * w * (w * t).sin();
///         s.qdd[0] = 0.5 * self.amplitude_rad * w * w * (w * t).cos();
///         s
///     }
/// }
///
/// let held = JointVector::zeros();
/// let limits = ContinuityLimits::new(1e-3, JointVector::repeat(8.0), JointVector::repeat(6.0));
/// // Its acceleration starts at a w^2 / 2 = 0.79 rad/s^2: a step from the hold's zero that the
/// // supervisor accepts (below 6 rad/s^2).
/// let swing = Swing { start: held, amplitude_rad: 0.2, period_s: 2.0 };
/// assert!(check_continuity(&swing, &held, &limits).is_ok());
/// // Four times faster, it starts at 12.6 rad/s^2, beyond the acceleration step limit: the
/// // loop would stop it in its first tick.
/// let fast = Swing { start: held, amplitude_rad: 0.2, period_s: 0.5 };
/// let refused = check_continuity(&fast, &held, &limits).unwrap_err();
/// assert!(refused.to_string().contains("acceleration-step"), "{refused}");
/// ```
pub trait Trajectory: Send {
    /// Duration (s); sampling beyond it returns the final setpoint at rest.
    fn duration_s(&self) -> f64;
    /// The setpoint at `t_s` seconds from the start (clamped to `[0, duration]`).
    fn sample(&self, t_s: f64) -> Setpoint;
}

/// Keep still at a pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// The pose (rad).
    pub q: JointVector,
}

impl Trajectory for Hold {
    fn duration_s(&self) -> f64 {
        0.0
    }
    fn sample(&self, _t_s: f64) -> Setpoint {
        Setpoint::rest(self.q)
    }
}

/// Why a move cannot be planned.
#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum MoveError {
    /// An input is NaN or infinite.
    #[error("move: joint {joint}: {what} is not finite")]
    NotFinite {
        /// 1-based joint.
        joint: usize,
        /// Which input.
        what: &'static str,
    },
    /// A limit is not positive.
    #[error("move: joint {joint}: {what} limit {value} must be positive")]
    BadLimit {
        /// 1-based joint.
        joint: usize,
        /// Which limit.
        what: &'static str,
        /// The value given (rad/s or rad/s^2).
        value: f64,
    },
}

/// Rest-to-rest quintic from `start` to `goal`: `s(u) = 10u^3 - 15u^4 + 6u^5`, `u = t / T`.
/// Peak speed is `1.875 |dq| / T` and peak acceleration `5.7735 |dq| / T^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMove {
    start: JointVector,
    delta: JointVector,
    duration_s: f64,
}

/// Peak of `ds/du` of the quintic blend.
const QUINTIC_PEAK_VELOCITY: f64 = 1.875;
/// Peak of `|d2s/du2|` of the quintic blend (10 / sqrt(3)).
const QUINTIC_PEAK_ACCELERATION: f64 = 5.773_502_691_896_258;

impl JointMove {
    /// A move of exactly `duration_s`.
    pub fn with_duration(start: JointVector, goal: JointVector, duration_s: f64) -> Self {
        Self {
            start,
            delta: goal - start,
            duration_s: duration_s.max(0.0),
        }
    }

    /// The shortest move whose peak joint speeds and accelerations stay within the limits
    /// (rad/s, rad/s^2), and at least `min_duration_s` long.
    pub fn within_limits(
        start: JointVector,
        goal: JointVector,
        max_velocity: &JointVector,
        max_acceleration: &JointVector,
        min_duration_s: f64,
    ) -> Result<Self, MoveError> {
        let mut duration = min_duration_s.max(0.0);
        for i in 0..N_JOINTS {
            for (what, v) in [("start", start[i]), ("goal", goal[i])] {
                if !v.is_finite() {
                    return Err(MoveError::NotFinite { joint: i + 1, what });
                }
            }
            for (what, v) in [
                ("velocity", max_velocity[i]),
                ("acceleration", max_acceleration[i]),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(MoveError::BadLimit {
                        joint: i + 1,
                        what,
                        value: v,
                    });
                }
            }
            let d = (goal[i] - start[i]).abs();
            duration = duration
                .max(QUINTIC_PEAK_VELOCITY * d / max_velocity[i])
                .max((QUINTIC_PEAK_ACCELERATION * d / max_acceleration[i]).sqrt());
        }
        Ok(Self::with_duration(start, goal, duration))
    }

    /// The goal pose.
    pub fn goal(&self) -> JointVector {
        self.start + self.delta
    }
}

impl Trajectory for JointMove {
    fn duration_s(&self) -> f64 {
        self.duration_s
    }

    fn sample(&self, t_s: f64) -> Setpoint {
        if self.duration_s <= 0.0 || t_s >= self.duration_s {
            return Setpoint::rest(self.goal());
        }
        let t = t_s.max(0.0);
        let big_t = self.duration_s;
        let u = t / big_t;
        let (u2, u3) = (u * u, u * u * u);
        let s = u3 * (10.0 - 15.0 * u + 6.0 * u2);
        let ds = 30.0 * u2 * (1.0 - u) * (1.0 - u) / big_t;
        let dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (big_t * big_t);
        Setpoint {
            q: self.start + self.delta * s,
            qd: self.delta * ds,
            qdd: self.delta * dds,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quintic_meets_limits_and_ends_at_rest() {
        let start = JointVector::zeros();
        let goal = JointVector::new(1.0, -0.5, 0.2, 0.0, 0.3, -1.2);
        let vmax = JointVector::repeat(0.5);
        let amax = JointVector::repeat(1.0);
        let m = JointMove::within_limits(start, goal, &vmax, &amax, 0.0).unwrap();
        let mut peak_v: f64 = 0.0;
        let mut peak_a: f64 = 0.0;
        let n = 10_000;
        for k in 0..=n {
            let s = m.sample(m.duration_s() * k as f64 / n as f64);
            peak_v = peak_v.max(s.qd.amax());
            peak_a = peak_a.max(s.qdd.amax());
        }
        assert!(
            peak_v <= 0.5 + 1e-9 && peak_a <= 1.0 + 1e-6,
            "{peak_v} {peak_a}"
        );
        // One of the two limits is reached (the move is as short as allowed).
        assert!(peak_v > 0.499 || peak_a > 0.999);
        let end = m.sample(m.duration_s() + 1.0);
        assert_eq!(end.q, goal);
        assert_eq!(end.qd, JointVector::zeros());
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let m = JointMove::with_duration(
            JointVector::zeros(),
            JointVector::new(1.0, 2.0, 3.0, -1.0, -2.0, -3.0),
            2.0,
        );
        let h = 1e-6;
        for t in [0.1, 0.7, 1.3, 1.9] {
            let fd_v = (m.sample(t + h).q - m.sample(t - h).q) / (2.0 * h);
            let fd_a = (m.sample(t + h).qd - m.sample(t - h).qd) / (2.0 * h);
            assert!((fd_v - m.sample(t).qd).amax() < 1e-6);
            assert!((fd_a - m.sample(t).qdd).amax() < 1e-5);
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let z = JointVector::zeros();
        let mut bad = z;
        bad[2] = f64::NAN;
        let v = JointVector::repeat(1.0);
        assert!(matches!(
            JointMove::within_limits(z, bad, &v, &v, 0.0),
            Err(MoveError::NotFinite { joint: 3, .. })
        ));
        let mut zero_v = v;
        zero_v[4] = 0.0;
        assert!(matches!(
            JointMove::within_limits(z, z, &zero_v, &v, 0.0),
            Err(MoveError::BadLimit { joint: 5, .. })
        ));
    }
}

/// A planned trajectory of either kind, as the servo loop and tools use it.
#[derive(Debug, Clone, PartialEq)]
pub enum PlannedPath {
    /// Polynomials per joint through the knots (cubic or quintic).
    Knots(plan::KnotTrajectory),
    /// Straight lines of the flange, sampled.
    Line(cartesian::SampledTrajectory),
}

impl Trajectory for PlannedPath {
    fn duration_s(&self) -> f64 {
        match self {
            PlannedPath::Knots(t) => t.duration_s(),
            PlannedPath::Line(t) => t.duration_s(),
        }
    }
    fn sample(&self, t_s: f64) -> Setpoint {
        match self {
            PlannedPath::Knots(t) => t.sample(t_s),
            PlannedPath::Line(t) => t.sample(t_s),
        }
    }
}

/// Plans a knot file as its `interpolation` says: polynomials per joint, or straight lines
/// sampled every `line_sample_period_s`. Also returns the joint-space plan (knot solutions).
pub fn plan_path(
    model: &puma_model::Model,
    file: &knots::KnotFile,
    options: &plan::PlanOptions,
    line_sample_period_s: f64,
) -> Result<(plan::Plan, PlannedPath), String> {
    let planned = plan::plan(model, file, options).map_err(|e| e.to_string())?;
    let path = match file.interpolation {
        knots::Interpolation::CartesianLine => PlannedPath::Line(
            cartesian::plan_cartesian_line(model, file, options, line_sample_period_s)
                .map_err(|e| e.to_string())?,
        ),
        _ => PlannedPath::Knots(planned.trajectory.clone()),
    };
    Ok((planned, path))
}
