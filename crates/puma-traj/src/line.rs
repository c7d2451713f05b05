//! A straight line of the tool centre point at a set speed, its orientation held: the path of a
//! guarded approach (20 mm/s down to a surface) and of a slide along one.
//!
//! Contact tasks want a constant speed, not the rest-to-rest quintic of the knot planner
//! ([`crate::cartesian`]): an impact grows with the speed at contact, and a slide's friction
//! with the speed along the surface. The speed profile is a cruise between two smooth ramps,
//! `v(t) = v_max (1 - cos(pi t / T_r)) / 2` over the ramp time `T_r` (zero acceleration at both
//! ends of each ramp, largest acceleration `pi v_max / (2 T_r)`); a line too short for both
//! ramps at `v_max` is run at the lower cruise speed `L / T_r`, two ramps and no cruise.
//!
//! The line is sampled every `sample_period_s`: each sample's joint angles are
//! [`Model::ik_nearest`] seeded by the previous sample, its joint velocities the twist through
//! [`Model::joint_velocities`] (base axes, damped least squares), and the samples become a
//! [`HermitePath`]. An unreachable sample or a joint step above [`crate::cartesian::MAX_STEP_RAD`]
//! (a branch flip, a singularity crossed) is an error that says when.

use nalgebra::{Vector3, Vector6};
use puma_model::{DampingOptions, IkError, JointVector, Model, Pose, TwistFrame, N_JOINTS};
use thiserror::Error;

use crate::cartesian::{HermitePath, MAX_STEP_RAD};

/// Most samples a line may have (a 600 s line at 10 ms).
pub const MAX_LINE_SAMPLES: usize = 60_001;

/// Why a line cannot be planned.
#[derive(Debug, Error, PartialEq)]
pub enum LineError {
    /// A setting out of range.
    #[error("{what}: {value} is not allowed ({expected})")]
    BadSetting {
        /// Which setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// A sample cannot be reached with the held orientation.
    #[error("the line leaves the workspace at t = {t_s:.3} s: {source}")]
    Unreachable {
        /// Time along the line (s).
        t_s: f64,
        /// The inverse kinematics' reason.
        source: IkError,
    },
    /// Consecutive samples a joint step apart that no continuous motion makes.
    #[error(
        "joint {joint} steps {step_rad:.3} rad at t = {t_s:.3} s (at most {limit_rad} rad): the \
         line crosses a singularity or flips a branch"
    )]
    Jump {
        /// Time along the line (s).
        t_s: f64,
        /// Joint (1-based).
        joint: usize,
        /// The step (rad).
        step_rad: f64,
        /// The largest step allowed (rad).
        limit_rad: f64,
    },
}

/// The speed profile of a line: its length, cruise speed and ramp time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineProfile {
    /// Length (m).
    pub length_m: f64,
    /// Cruise speed (m/s).
    pub speed_m_s: f64,
    /// Duration of each ramp (s).
    pub ramp_s: f64,
}

impl LineProfile {
    /// The profile of a line `length_m` long at up to `speed_m_s`, ramps of `ramp_s`.
    pub fn new(length_m: f64, speed_m_s: f64, ramp_s: f64) -> Self {
        // Two ramps cover v T_r: a shorter line cruises slower.
        let speed_m_s = speed_m_s.min(length_m / ramp_s);
        Self {
            length_m,
            speed_m_s,
            ramp_s,
        }
    }

    /// Total duration (s).
    pub fn duration_s(&self) -> f64 {
        if self.length_m <= 0.0 {
            return 0.0;
        }
        self.ramp_s + self.length_m / self.speed_m_s
    }

    /// Distance travelled (m) and speed (m/s) at time `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        let (v, r) = (self.speed_m_s, self.ramp_s);
        let total = self.duration_s();
        let ramp_distance = v * r / 2.0;
        let w = std::f64::consts::PI / r;
        if t_s <= 0.0 || total == 0.0 {
            (0.0, 0.0)
        } else if t_s < r {
            (
                v / 2.0 * (t_s - (w * t_s).sin() / w),
                v / 2.0 * (1.0 - (w * t_s).cos()),
            )
        } else if t_s <= total - r {
            (ramp_distance + v * (t_s - r), v)
        } else if t_s < total {
            let u = total - t_s;
            (
                self.length_m - v / 2.0 * (u - (w * u).sin() / w),
                v / 2.0 * (1.0 - (w * u).cos()),
            )
        } else {
            (self.length_m, 0.0)
        }
    }
}

fn check(
    what: &'static str,
    value: f64,
    ok: bool,
    expected: &'static str,
) -> Result<(), LineError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(LineError::BadSetting {
            what,
            value,
            expected,
        })
    }
}

/// The tool centre point from where it is at `start` along `displacement_m` (base axes) at up
/// to `speed_m_s`, ramps of `ramp_s`, the orientation of `start` held; sampled every
/// `sample_period_s`. Returns the joint path and the profile it follows.
pub fn straight_line(
    model: &Model,
    start: &JointVector,
    displacement_m: &Vector3<f64>,
    speed_m_s: f64,
    ramp_s: f64,
    sample_period_s: f64,
) -> Result<(HermitePath, LineProfile), LineError> {
    let length_m = displacement_m.norm();
    check(
        "length (m)",
        length_m,
        length_m > 1e-6 && length_m <= 5.0,
        "more than 1 um and at most 5 m",
    )?;
    check(
        "speed (m/s)",
        speed_m_s,
        speed_m_s > 0.0 && speed_m_s <= 1.0,
        "more than 0 and at most 1 m/s",
    )?;
    check(
        "ramp time (s)",
        ramp_s,
        ramp_s > 0.0 && ramp_s <= 10.0,
        "more than 0 and at most 10 s",
    )?;
    check(
        "sample period (s)",
        sample_period_s,
        (1e-4..=0.1).contains(&sample_period_s),
        "0.1 ms to 100 ms",
    )?;
    let profile = LineProfile::new(length_m, speed_m_s, ramp_s);
    let duration = profile.duration_s();
    // A last interval shorter than half a period joins the one before it: a duration that is
    // a whole number of periods in decimal (2 s at 10 ms) is one in binary only up to rounding,
    // and an interval of 1e-16 s between two samples would ask the Hermite for an infinite
    // acceleration.
    let steps = ((duration / sample_period_s) - 0.5).ceil().max(1.0) as usize;
    if steps + 1 > MAX_LINE_SAMPLES {
        return Err(LineError::BadSetting {
            what: "duration (s)",
            value: duration,
            expected: "at most 60 001 samples",
        });
    }
    let direction = displacement_m / length_m;
    let origin: Pose = model.fk(start);
    let mut samples = Vec::with_capacity(steps + 1);
    samples.push((0.0, *start, JointVector::zeros()));
    let mut previous = *start;
    for i in 1..=steps {
        let t_s = if i == steps {
            duration
        } else {
            i as f64 * sample_period_s
        };
        let (s, v) = profile.at(t_s);
        let mut pose = origin;
        pose.translation.vector = origin.translation.vector + direction * s;
        let q = model
            .ik_nearest(&pose, &previous)
            .map_err(|source| LineError::Unreachable { t_s, source })?
            .q;
        for j in 0..N_JOINTS {
            let step_rad = q[j] - previous[j];
            if step_rad.abs() > MAX_STEP_RAD {
                return Err(LineError::Jump {
                    t_s,
                    joint: j + 1,
                    step_rad,
                    limit_rad: MAX_STEP_RAD,
                });
            }
        }
        let qd = if i == steps {
            JointVector::zeros()
        } else {
            let twist = Vector6::new(
                direction.x * v,
                direction.y * v,
                direction.z * v,
                0.0,
                0.0,
                0.0,
            );
            model
                .joint_velocities(&q, &twist, TwistFrame::Base, DampingOptions::default())
                .qd
        };
        samples.push((t_s, q, qd));
        previous = q;
    }
    let path = HermitePath::new(&samples).map_err(|_| LineError::BadSetting {
        what: "sample period (s)",
        value: sample_period_s,
        expected: "samples at increasing times",
    })?;
    Ok((path, profile))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Trajectory;

    #[test]
    fn the_profile_reaches_its_length_at_its_speed_smoothly() {
        let p = LineProfile::new(0.2, 0.05, 0.2);
        assert!((p.duration_s() - 4.2).abs() < 1e-12);
        // Distance is the integral of the speed: check by the trapezoid rule.
        let n = 42_000;
        let dt = p.duration_s() / n as f64;
        let mut integral = 0.0;
        for k in 0..n {
            integral += 0.5 * (p.at(k as f64 * dt).1 + p.at((k + 1) as f64 * dt).1) * dt;
        }
        assert!((integral - 0.2).abs() < 1e-6, "{integral}");
        assert_eq!(p.at(p.duration_s()), (0.2, 0.0));
        assert!((p.at(2.0).1 - 0.05).abs() < 1e-12);
        // Continuous at the ramps' ends.
        for t in [0.2, 4.0] {
            let (a, b) = (p.at(t - 1e-9), p.at(t + 1e-9));
            assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-6, "{t}");
        }
        // Too short to cruise at 50 mm/s: two ramps at L / T_r.
        let short = LineProfile::new(0.005, 0.05, 0.2);
        assert!((short.speed_m_s - 0.025).abs() < 1e-12);
        assert!((short.duration_s() - 0.4).abs() < 1e-12);
        assert!((short.at(0.4).0 - 0.005).abs() < 1e-12);
    }

    #[test]
    fn the_tool_point_follows_the_line_with_its_orientation_held() {
        let model = Model::puma560();
        let start = JointVector::new(0.2, -0.7, 0.5, 0.1, 0.6, -0.2);
        let d = Vector3::new(0.1, -0.05, -0.03);
        let (path, profile) = straight_line(&model, &start, &d, 0.05, 0.2, 0.01).unwrap();
        assert!((path.duration_s() - profile.duration_s()).abs() < 1e-12);
        let origin = model.fk(&start);
        let dir = d / d.norm();
        for k in 0..=50 {
            let t = profile.duration_s() * k as f64 / 50.0;
            let sp = path.sample(t);
            let pose = model.fk(&sp.q);
            let (s, v) = profile.at(t);
            let expected = origin.translation.vector + dir * s;
            // Between samples the Hermite is within a few micrometres of the line.
            assert!(
                (pose.translation.vector - expected).norm() < 2e-5,
                "t {t}: {}",
                (pose.translation.vector - expected).norm()
            );
            assert!(pose.rotation.angle_to(&origin.rotation) < 1e-4);
            // The velocity is the twist: J qd = v dir (finite difference of the path too).
            let jv = model.jacobian(&sp.q) * sp.qd;
            let lin = Vector3::new(jv[0], jv[1], jv[2]);
            assert!((lin - dir * v).norm() < 1e-4, "t {t}: {lin} vs {}", dir * v);
        }
        let end = model.fk(&path.sample(profile.duration_s()).q);
        assert!((end.translation.vector - (origin.translation.vector + d)).norm() < 1e-9);
    }

    #[test]
    fn a_duration_of_whole_periods_has_no_sliver_of_an_interval() {
        let model = Model::puma560();
        let q = JointVector::new(0.0, -0.7, 0.5, 0.0, 0.6, 0.0);
        // 0.5 s ramp + 0.03 m at 20 mm/s: 2.0 s, 200 periods of 10 ms up to rounding.
        let (path, profile) =
            straight_line(&model, &q, &Vector3::new(0.0, 0.0, 0.03), 0.02, 0.5, 0.01).unwrap();
        assert!((profile.duration_s() - 2.0).abs() < 1e-12);
        let times: Vec<f64> = path.samples().map(|s| s.0).collect();
        assert_eq!(times.len(), 201);
        for w in times.windows(2) {
            assert!(w[1] - w[0] > 0.005, "{w:?}");
        }
        // Finite all along, the last interval included.
        for k in 0..=400 {
            let sp = path.sample(1.99 + k as f64 * 0.01 / 400.0);
            assert!(
                sp.qdd.iter().all(|v| v.is_finite() && v.abs() < 10.0),
                "{sp:?}"
            );
        }
    }

    #[test]
    fn bad_settings_and_unreachable_lines_are_named() {
        let model = Model::puma560();
        let q = JointVector::new(0.0, -0.7, 0.5, 0.0, 0.6, 0.0);
        let e = straight_line(&model, &q, &Vector3::new(0.0, 0.0, -0.1), 0.0, 0.2, 0.01);
        assert!(matches!(
            e,
            Err(LineError::BadSetting {
                what: "speed (m/s)",
                ..
            })
        ));
        let e = straight_line(&model, &q, &Vector3::zeros(), 0.02, 0.2, 0.01);
        assert!(matches!(
            e,
            Err(LineError::BadSetting {
                what: "length (m)",
                ..
            })
        ));
        let e = straight_line(&model, &q, &Vector3::new(3.0, 0.0, 0.0), 0.5, 0.2, 0.01);
        assert!(matches!(e, Err(LineError::Unreachable { .. })), "{e:?}");
    }
}
