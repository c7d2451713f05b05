//! `trajectory_msgs/JointTrajectory` as a path for the `follow` task, with the semantics of
//! ros2_controllers' joint trajectory controller (its topic interface,
//! `joint_trajectory_controller/doc/userdoc.rst`): the trajectory starts from the arm's present
//! position at its header stamp (now when zero or past), each point is reached at its
//! `time_from_start`, all joints are named (`allow_partial_joints_goal` is false by default),
//! a new trajectory replaces the one being followed.
//!
//! Between the points the path is a cubic Hermite curve through the positions with the
//! points' velocities; where a trajectory gives positions only, each inner point's velocity is
//! the mean of its two neighbouring chords' slopes, zero where they differ in sign and at most
//! three times the smaller slope (Fritsch and Carlson's conditions for no overshoot, "Monotone
//! Piecewise Cubic Interpolation", SIAM J. Numer. Anal. 17(2), 1980), and zero at the last
//! point.
//! Accelerations and efforts are not used: the loop's controllers compute the torques. The
//! path's speeds and accelerations are checked against the arm's limits by the task that
//! follows it, as every path is.

use puma_model::N_JOINTS;
use puma_rosmsg::JointTrajectory;
use puma_tasks::wire::PathSpec;

use puma_export::ros::joint_names;

/// Longest wait for a trajectory stamped in the future (s).
pub const MAX_START_DELAY_S: f64 = 60.0;

/// Why a trajectory is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// The joint names are not the arm's six, each once.
    #[error("joint_names {given:?}: expected each of {expected:?} once, in any order")]
    JointNames {
        /// The names given.
        given: Vec<String>,
        /// The arm's.
        expected: Vec<String>,
    },
    /// No points.
    #[error("points: empty; expected at least one")]
    NoPoints,
    /// A point's array has the wrong length.
    #[error("points[{point}].{field}: {len} values; expected {expected}")]
    Arity {
        /// The point.
        point: usize,
        /// `positions` or `velocities`.
        field: &'static str,
        /// Its length.
        len: usize,
        /// The lengths allowed.
        expected: &'static str,
    },
    /// A value is not a finite number.
    #[error("points[{point}].{field}[{joint}] (joint{}): {value} is not finite", joint + 1)]
    NotFinite {
        /// The point.
        point: usize,
        /// The array.
        field: &'static str,
        /// The joint (0-based).
        joint: usize,
        /// The value.
        value: f64,
    },
    /// Times do not increase.
    #[error("points[{point}].time_from_start {time_s} s: must be later than {previous_s} s")]
    Time {
        /// The point.
        point: usize,
        /// Its time (s).
        time_s: f64,
        /// The previous point's, or the start (0).
        previous_s: f64,
    },
    /// The header stamp is too far ahead.
    #[error("header.stamp is {delay_s:.1} s ahead; at most {MAX_START_DELAY_S} s")]
    StartTooLate {
        /// How far ahead (s).
        delay_s: f64,
    },
}

/// The `follow` task's path for `message`, starting from `present_q_rad` (the arm's measured
/// joint angles) at the message's stamp, `now_unix_ns` being the wall clock.
pub fn follow_path(
    message: &JointTrajectory,
    present_q_rad: [f64; N_JOINTS],
    now_unix_ns: u128,
) -> Result<PathSpec, TrajectoryError> {
    let order = joint_order(&message.joint_names)?;
    if message.points.is_empty() {
        return Err(TrajectoryError::NoPoints);
    }
    let stamp_ns = message.header.stamp.unix_ns();
    let delay_s = if stamp_ns > 0 {
        ((stamp_ns - now_unix_ns as i128) as f64 * 1e-9).max(0.0)
    } else {
        0.0
    };
    if delay_s > MAX_START_DELAY_S {
        return Err(TrajectoryError::StartTooLate { delay_s });
    }
    let reorder = |values: &[f64], point: usize, field: &'static str| {
        let mut out = [0.0; N_JOINTS];
        for (j, slot) in out.iter_mut().enumerate() {
            let value = values[order[j]];
            if !value.is_finite() {
                return Err(TrajectoryError::NotFinite {
                    point,
                    field,
                    joint: j,
                    value,
                });
            }
            *slot = value;
        }
        Ok(out)
    };
    let velocities_given = message.points.iter().any(|p| !p.velocities.is_empty());
    let (mut t_s, mut q_rad, mut qd_rad_s) = (Vec::new(), Vec::new(), Vec::new());
    let mut previous_s = 0.0;
    for (k, point) in message.points.iter().enumerate() {
        if point.positions.len() != N_JOINTS {
            return Err(TrajectoryError::Arity {
                point: k,
                field: "positions",
                len: point.positions.len(),
                expected: "6",
            });
        }
        let expected_velocities = if velocities_given { N_JOINTS } else { 0 };
        if point.velocities.len() != expected_velocities {
            return Err(TrajectoryError::Arity {
                point: k,
                field: "velocities",
                len: point.velocities.len(),
                expected: "6 in every point, or none in any",
            });
        }
        let time_s = point.time_from_start.seconds();
        let first_at_start = k == 0 && time_s == 0.0;
        if !time_s.is_finite() || (time_s <= previous_s && !first_at_start) {
            return Err(TrajectoryError::Time {
                point: k,
                time_s,
                previous_s,
            });
        }
        previous_s = time_s;
        t_s.push(delay_s + time_s);
        q_rad.push(reorder(&point.positions, k, "positions")?);
        if velocities_given {
            qd_rad_s.push(reorder(&point.velocities, k, "velocities")?);
        }
    }
    // From the present position, held until the stamp, unless the first point is at the start.
    if t_s[0] > 0.0 {
        if delay_s > 0.0 && t_s[0] > delay_s {
            t_s.insert(0, delay_s);
            q_rad.insert(0, present_q_rad);
            if velocities_given {
                qd_rad_s.insert(0, [0.0; N_JOINTS]);
            }
        }
        t_s.insert(0, 0.0);
        q_rad.insert(0, present_q_rad);
        if velocities_given {
            qd_rad_s.insert(0, [0.0; N_JOINTS]);
        }
    }
    if !velocities_given {
        qd_rad_s = chord_velocities(&t_s, &q_rad);
    }
    Ok(PathSpec::Hermite {
        t_s,
        q_rad,
        qd_rad_s,
    })
}

/// For each of the arm's joints, the index of its value in the message's arrays.
fn joint_order(names: &[String]) -> Result<[usize; N_JOINTS], TrajectoryError> {
    let expected = joint_names();
    let error = || TrajectoryError::JointNames {
        given: names.to_vec(),
        expected: expected.to_vec(),
    };
    if names.len() != N_JOINTS {
        return Err(error());
    }
    let mut order = [0; N_JOINTS];
    for (j, name) in expected.iter().enumerate() {
        let mut found = names.iter().enumerate().filter(|(_, n)| *n == name);
        match (found.next(), found.next()) {
            (Some((index, _)), None) => order[j] = index,
            _ => return Err(error()),
        }
    }
    Ok(order)
}

/// Velocities for positions-only points: zero at the ends, inside the mean of the two chords'
/// slopes limited to three times the smaller, or zero where they differ in sign or one is
/// zero.
fn chord_velocities(t_s: &[f64], q_rad: &[[f64; N_JOINTS]]) -> Vec<[f64; N_JOINTS]> {
    let n = t_s.len();
    let mut qd = vec![[0.0; N_JOINTS]; n];
    for k in 1..n.saturating_sub(1) {
        for j in 0..N_JOINTS {
            let before = (q_rad[k][j] - q_rad[k - 1][j]) / (t_s[k] - t_s[k - 1]);
            let after = (q_rad[k + 1][j] - q_rad[k][j]) / (t_s[k + 1] - t_s[k]);
            qd[k][j] = if before * after > 0.0 {
                let limit = 3.0 * before.abs().min(after.abs());
                (0.5 * (before + after)).clamp(-limit, limit)
            } else {
                0.0
            };
        }
    }
    qd
}
