//! Cartesian straight-line mode: the flange moves on the straight line between consecutive
//! knot positions, its orientation interpolated by slerp, rest to rest at every knot.
//!
//! 1. [`plan`] solves every knot (branch continuity, the file's task frame), giving each knot's
//!    joint solution; the knot poses are the task frame's [`crate::task_frame::TaskFrame::pose_of`] of each knot,
//!    as `plan` resolves them (`file.frame.resolve(model)`).
//! 2. Per segment `k -> k+1` (duration `h`), with `u = tau / h` and the quintic time scaling
//!    `s(u) = 10u^3 - 15u^4 + 6u^5` (zero velocity and acceleration at both ends):
//!    `p(s) = p_k + s (p_k+1 - p_k)` and `R(s) = slerp(R_k, R_k+1, s)`
//!    `= exp(s log(R_k+1 R_k^T)) R_k` (the shortest rotation). The flange twist in base axes is
//!    `v = (p_k+1 - p_k) ds/dt`, `w = axis * angle * ds/dt` (axis of `R_k+1 R_k^T`, base axes).
//!    **Knot velocities in the file are ignored**: a straight-line move stops at each knot (the
//!    line changes direction there, so any non-zero velocity would need an infinite
//!    acceleration).
//! 3. The path is sampled at (at most) `sample_period_s`: each segment gets
//!    `n = ceil(h / sample_period_s)` equal steps, so every knot time is a sample. Each sample's
//!    joint angles are `Model::ik_nearest` seeded by the previous sample (the segment's first
//!    sample is the planned knot solution); its joint velocities are the twist through
//!    `Model::joint_velocities` (base axes, damped least squares near singularities, so near a
//!    singularity `qd` is not exactly the derivative of `q`). An IK failure, a step of more than
//!    [`MAX_STEP_RAD`] on any joint between consecutive samples (a branch flip or a singularity
//!    crossed), or arriving at a knot on a branch other than the planned one is an error that
//!    names the segment.
//! 4. [`SampledTrajectory`] interpolates between samples with a cubic Hermite per joint (q and
//!    the stored qd at both ends; qdd is the Hermite's second derivative) and never allocates
//!    when sampled.

use nalgebra::{UnitQuaternion, Vector3, Vector6};
use puma_model::{IkError, JointVector, Model, Pose, TwistFrame, N_JOINTS};
use thiserror::Error;

use crate::knots::{Knot, KnotFile};
use crate::plan::{cubic_coefficients, plan, PlanError, PlanOptions, SegmentsError};
use crate::{Setpoint, Trajectory};

/// Shortest interval between two samples of a [`HermitePath`] (s).
pub const MIN_SAMPLE_INTERVAL_S: f64 = 1e-6;

/// Largest joint step allowed between consecutive samples (rad).
pub const MAX_STEP_RAD: f64 = 0.2;

/// Largest difference (rad, any joint) between the joint solution reached at the end of a
/// segment by continuation and the planner's solution of that knot.
pub const KNOT_BRANCH_TOLERANCE_RAD: f64 = 1e-6;

/// Most samples a trajectory may have (guards against a tiny sample period).
pub const MAX_SAMPLES: usize = 20_000_000;

/// Why a straight-line trajectory cannot be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CartesianLineError {
    /// Straight-line mode needs every knot to be Cartesian.
    #[error(
        "knot {knot} (t = {t_s} s) is a joint knot: straight-line mode needs Cartesian knots only"
    )]
    JointKnot {
        /// 0-based index of the first joint knot.
        knot: usize,
        /// Its time (s).
        t_s: f64,
    },
    /// The sample period is not a positive finite number, or gives too many samples.
    #[error("sample period {value_s} s: expected a positive finite period giving at most {MAX_SAMPLES} samples")]
    BadSamplePeriod {
        /// The value (s).
        value_s: f64,
    },
    /// Planning the knots failed (file invalid, a knot unreachable, ...).
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// A point of the line has no IK solution within the joint limits.
    #[error("segment {segment} (knot {segment} -> {}), t = {t_s:.4} s: straight line unreachable: {source}", segment + 1)]
    Unreachable {
        /// 0-based segment index (= index of its first knot).
        segment: usize,
        /// Time of the sample (s).
        t_s: f64,
        /// The IK error.
        source: IkError,
    },
    /// A joint moves more than [`MAX_STEP_RAD`] between consecutive samples.
    #[error("segment {segment} (knot {segment} -> {}), t = {t_s:.4} s: joint {joint} steps {step_rad:.4} rad between samples, more than {limit_rad} rad (branch flip or singularity crossed)", segment + 1)]
    Jump {
        /// 0-based segment index.
        segment: usize,
        /// Time of the later sample (s).
        t_s: f64,
        /// 1-based joint.
        joint: usize,
        /// The step (rad, signed).
        step_rad: f64,
        /// The limit (rad).
        limit_rad: f64,
    },
    /// The line arrives at a knot on another IK branch than the planner chose for it.
    #[error("segment {segment} (knot {segment} -> {knot}): the line arrives with joint {joint} = {continued_rad:.6} rad, the planned knot solution has {planned_rad:.6} rad")]
    BranchMismatch {
        /// 0-based segment index.
        segment: usize,
        /// The knot arrived at.
        knot: usize,
        /// 1-based joint.
        joint: usize,
        /// Joint angle reached by continuation (rad).
        continued_rad: f64,
        /// Joint angle the planner chose (rad).
        planned_rad: f64,
    },
}

/// One precomputed sample of a straight-line trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianSample {
    /// Time from the start (s).
    pub t_s: f64,
    /// 0-based segment (the last sample of a segment, at its end knot, belongs to it).
    pub segment: usize,
    /// Commanded flange pose in the base frame.
    pub pose: Pose,
    /// Joint angles (rad), exact IK of `pose`.
    pub q: JointVector,
    /// Joint velocities (rad/s) from the twist through the (damped) inverse Jacobian.
    pub qd: JointVector,
    /// Damping used for `qd` (m); zero means the exact inverse.
    pub damping_m: f64,
}

/// The line-and-slerp path of one segment.
#[derive(Debug, Clone, Copy)]
struct Segment {
    t0: f64,
    h: f64,
    p0: Vector3<f64>,
    dp: Vector3<f64>,
    r0: UnitQuaternion<f64>,
    /// Rotation `R1 R0^T` as a scaled axis (base axes, rad).
    rotvec: Vector3<f64>,
}

impl Segment {
    fn new(t0: f64, t1: f64, a: &Pose, b: &Pose) -> Self {
        let r0 = UnitQuaternion::from_rotation_matrix(&a.rotation);
        let r1 = UnitQuaternion::from_rotation_matrix(&b.rotation);
        // Shortest rotation (scaled_axis takes the quaternion with non-negative scalar).
        let rotvec = (r1 * r0.inverse()).scaled_axis();
        Self {
            t0,
            h: t1 - t0,
            p0: a.translation.vector,
            dp: b.translation.vector - a.translation.vector,
            r0,
            rotvec,
        }
    }

    /// Pose and base-frame twist at `u` in [0, 1].
    fn at(&self, u: f64) -> (Pose, Vector6<f64>) {
        let (u2, u3) = (u * u, u * u * u);
        let s = u3 * (10.0 - 15.0 * u + 6.0 * u2);
        let ds = 30.0 * u2 * (1.0 - u) * (1.0 - u) / self.h;
        let p = self.p0 + self.dp * s;
        let r = UnitQuaternion::from_scaled_axis(self.rotvec * s) * self.r0;
        let v = self.dp * ds;
        let w = self.rotvec * ds;
        (
            Pose::from_parts(p.into(), r.to_rotation_matrix()),
            Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z),
        )
    }
}

/// A joint trajectory precomputed at a fixed period along Cartesian straight lines.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledTrajectory {
    samples: Vec<CartesianSample>,
    knot_times_s: Vec<f64>,
}

impl SampledTrajectory {
    /// The precomputed samples, times increasing, the first at 0 and the last at the end.
    pub fn samples(&self) -> &[CartesianSample] {
        &self.samples
    }

    /// Knot times (s).
    pub fn knot_times_s(&self) -> &[f64] {
        &self.knot_times_s
    }
}

impl Trajectory for SampledTrajectory {
    fn duration_s(&self) -> f64 {
        self.samples[self.samples.len() - 1].t_s
    }

    fn sample(&self, t_s: f64) -> Setpoint {
        hermite_at(
            t_s,
            self.samples.len(),
            |i| self.samples[i].t_s,
            |i| (self.samples[i].q, self.samples[i].qd),
        )
    }
}

/// Plans `file` in Cartesian straight-line mode (see the module documentation), sampled every
/// `sample_period_s` seconds at most.
pub fn plan_cartesian_line(
    model: &Model,
    file: &KnotFile,
    options: &PlanOptions,
    sample_period_s: f64,
) -> Result<SampledTrajectory, CartesianLineError> {
    if let Some((knot, k)) = file
        .knots
        .iter()
        .enumerate()
        .find(|(_, k)| matches!(k, Knot::Joint(_)))
    {
        return Err(CartesianLineError::JointKnot { knot, t_s: k.t_s() });
    }
    let bad_period = CartesianLineError::BadSamplePeriod {
        value_s: sample_period_s,
    };
    if !(sample_period_s.is_finite() && sample_period_s > 0.0) {
        return Err(bad_period);
    }
    let planned = plan(model, file, options)?;
    let frame = file.frame.resolve(model);
    let poses: Vec<Pose> = file
        .knots
        .iter()
        .map(|k| match k {
            Knot::Cartesian(c) => frame.pose_of(c),
            Knot::Joint(_) => unreachable!("joint knots refused above"),
        })
        .collect();
    let times: Vec<f64> = planned.knots.iter().map(|k| k.t_s).collect();
    let steps: Vec<usize> = times
        .windows(2)
        .map(|w| ((w[1] - w[0]) / sample_period_s).ceil().max(1.0))
        .map(|n| {
            if n < MAX_SAMPLES as f64 {
                n as usize
            } else {
                MAX_SAMPLES
            }
        })
        .collect();
    let total: usize = steps.iter().sum::<usize>() + 1;
    if total > MAX_SAMPLES {
        return Err(bad_period);
    }

    let mut samples = Vec::with_capacity(total);
    samples.push(CartesianSample {
        t_s: 0.0,
        segment: 0,
        pose: poses[0],
        q: planned.knots[0].q,
        qd: JointVector::zeros(),
        damping_m: 0.0,
    });
    for seg in 0..times.len() - 1 {
        let path = Segment::new(times[seg], times[seg + 1], &poses[seg], &poses[seg + 1]);
        let n = steps[seg];
        let mut previous = planned.knots[seg].q;
        for i in 1..=n {
            let u = i as f64 / n as f64;
            let t_s = if i == n {
                times[seg + 1]
            } else {
                path.t0 + path.h * u
            };
            let (pose, twist) = if i == n {
                (poses[seg + 1], Vector6::zeros())
            } else {
                path.at(u)
            };
            let q = model
                .ik_nearest(&pose, &previous)
                .map_err(|source| CartesianLineError::Unreachable {
                    segment: seg,
                    t_s,
                    source,
                })?
                .q;
            for j in 0..N_JOINTS {
                let step = q[j] - previous[j];
                if step.abs() > MAX_STEP_RAD {
                    return Err(CartesianLineError::Jump {
                        segment: seg,
                        t_s,
                        joint: j + 1,
                        step_rad: step,
                        limit_rad: MAX_STEP_RAD,
                    });
                }
            }
            let (qd, damping_m) = if i == n {
                (JointVector::zeros(), 0.0)
            } else {
                let sol = model.joint_velocities(&q, &twist, TwistFrame::Base, options.damping);
                (sol.qd, sol.damping)
            };
            if i == n {
                let want = planned.knots[seg + 1].q;
                for j in 0..N_JOINTS {
                    if (q[j] - want[j]).abs() > KNOT_BRANCH_TOLERANCE_RAD {
                        return Err(CartesianLineError::BranchMismatch {
                            segment: seg,
                            knot: seg + 1,
                            joint: j + 1,
                            continued_rad: q[j],
                            planned_rad: want[j],
                        });
                    }
                }
            }
            // The knot sample carries the planned solution (equal within the tolerance).
            let q = if i == n { planned.knots[seg + 1].q } else { q };
            samples.push(CartesianSample {
                t_s,
                segment: seg,
                pose,
                q,
                qd,
                damping_m,
            });
            previous = q;
        }
    }
    Ok(SampledTrajectory {
        samples,
        knot_times_s: times,
    })
}

/// A joint trajectory through timed samples of position and velocity, cubic Hermite between
/// them: the joint-space form of a [`SampledTrajectory`] (what is sent over the network).
#[derive(Debug, Clone, PartialEq)]
pub struct HermitePath {
    times_s: Vec<f64>,
    q: Vec<JointVector>,
    qd: Vec<JointVector>,
}

impl HermitePath {
    /// From samples `(t (s), q (rad), qd (rad/s))`, times from 0 and increasing, each at least
    /// [`MIN_SAMPLE_INTERVAL_S`] after the one before (a sliver of an interval would make the
    /// Hermite's acceleration unbounded).
    pub fn new(samples: &[(f64, JointVector, JointVector)]) -> Result<Self, SegmentsError> {
        if samples.len() < 2 {
            return Err(SegmentsError::Arity {
                times: samples.len(),
                segments: samples.len().saturating_sub(1),
            });
        }
        for (index, (t, q, qd)) in samples.iter().enumerate() {
            if !t.is_finite() {
                return Err(SegmentsError::NotFinite {
                    what: "sample time",
                    index,
                });
            }
            if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
                return Err(SegmentsError::NotFinite {
                    what: "joint value of sample",
                    index,
                });
            }
            let ok = if index == 0 {
                *t == 0.0
            } else {
                *t >= samples[index - 1].0 + MIN_SAMPLE_INTERVAL_S
            };
            if !ok {
                return Err(SegmentsError::NotIncreasing { index, t_s: *t });
            }
        }
        Ok(Self {
            times_s: samples.iter().map(|s| s.0).collect(),
            q: samples.iter().map(|s| s.1).collect(),
            qd: samples.iter().map(|s| s.2).collect(),
        })
    }

    /// The samples `(t, q, qd)`.
    pub fn samples(&self) -> impl Iterator<Item = (f64, JointVector, JointVector)> + '_ {
        (0..self.times_s.len()).map(|i| (self.times_s[i], self.q[i], self.qd[i]))
    }
}

impl From<&SampledTrajectory> for HermitePath {
    fn from(t: &SampledTrajectory) -> Self {
        Self {
            times_s: t.samples.iter().map(|s| s.t_s).collect(),
            q: t.samples.iter().map(|s| s.q).collect(),
            qd: t.samples.iter().map(|s| s.qd).collect(),
        }
    }
}

impl Trajectory for HermitePath {
    fn duration_s(&self) -> f64 {
        self.times_s[self.times_s.len() - 1]
    }

    fn sample(&self, t_s: f64) -> Setpoint {
        hermite_at(
            t_s,
            self.times_s.len(),
            |i| self.times_s[i],
            |i| (self.q[i], self.qd[i]),
        )
    }
}

/// Cubic Hermite interpolation at `t_s` between `n >= 2` samples with increasing times `time(i)`
/// and values `(q, qd)(i)`; at rest at the last sample beyond the end, the first before the
/// start (NaN counts as the start).
fn hermite_at(
    t_s: f64,
    n: usize,
    time: impl Fn(usize) -> f64,
    value: impl Fn(usize) -> (JointVector, JointVector),
) -> Setpoint {
    let t = if t_s.is_nan() { 0.0 } else { t_s.max(0.0) };
    if t >= time(n - 1) {
        return Setpoint::rest(value(n - 1).0);
    }
    // First sample with time > t; t < last time so 1 <= i <= n - 1.
    let (mut lo, mut hi) = (0usize, n);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if time(mid) <= t {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    let i = lo.clamp(1, n - 1);
    let (t0, t1) = (time(i - 1), time(i));
    let ((q0, qd0), (q1, qd1)) = (value(i - 1), value(i));
    let h = t1 - t0;
    let tau = t - t0;
    let mut sp = Setpoint::rest(JointVector::zeros());
    for j in 0..N_JOINTS {
        let c = cubic_coefficients(q0[j], qd0[j], q1[j], qd1[j], h);
        sp.q[j] = c[0] + tau * (c[1] + tau * (c[2] + tau * c[3]));
        sp.qd[j] = c[1] + tau * (2.0 * c[2] + tau * 3.0 * c[3]);
        sp.qdd[j] = 2.0 * c[2] + tau * 6.0 * c[3];
    }
    sp
}
