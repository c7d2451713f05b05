//! Full computed torque with integral action in the outer loop and anti-windup.

use puma_model::{JointVector, Model};
use serde::{Deserialize, Serialize};

use crate::computed_torque::ComputedTorqueFull;
use crate::friction::FrictionFeedForward;
use crate::{ControlInput, Controller, OuterLoopGains};

/// Gains of the PID outer loop `v = qdd_des + kp e + kd e_dot + ki int(e)` and its anti-windup.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntegralGains {
    /// Position-error gain (1/s^2).
    pub kp: f64,
    /// Velocity-error gain (1/s).
    pub kd: f64,
    /// Integral gain (1/s^3). The error dynamics `s^3 + kd s^2 + kp s + ki` are stable for
    /// `0 < ki < kp kd` (Routh): 8000 with the paper's `kp = 400`, `kd = 20`.
    pub ki: f64,
    /// The integral's torque `M_ii ki int(e_i)` is clamped to this fraction of the joint's torque
    /// limit (0..1).
    pub windup_fraction: f64,
    /// Errors smaller than this (rad) are not integrated; the integral holds its value. Stops
    /// the integral from charging on the last fraction of a milliradian where a joint is held
    /// by static friction, which otherwise ends in stick-slip hunting.
    pub window_rad: f64,
    /// Errors larger than this (rad) are not integrated either ("integral separation"): a
    /// large error is a transient for the PD, and integrating it (after a collision, a
    /// release, a saturated slew) is what makes an integral overshoot. Must stay above the
    /// PD's static-friction band (20 mrad on joint 1) so the integral can free a stuck joint.
    pub band_rad: f64,
}

impl IntegralGains {
    /// Defaults: the paper's `kp = 400`, `kd = 20`; `ki = 2000 1/s^3` (closed-loop poles at
    /// -6.4 and -6.8 +- 16.3j rad/s: the integral is as fast as it can be without moving the PD
    /// pair much); integral torque limited to 50 % of each joint's limit (room for 10 % of any
    /// gravity torque and the static friction of joints 2-6); window 0.2 mrad; band 30 mrad.
    pub const DEFAULT: Self = Self {
        kp: 400.0,
        kd: 20.0,
        ki: 2000.0,
        windup_fraction: 0.5,
        window_rad: 0.2e-3,
        band_rad: 0.03,
    };
}

impl Default for IntegralGains {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Full computed torque with friction feed-forward and integral action on the position error:
///
/// ```text
/// v   = qdd_des + kp e + kd e_dot + ki z,      z = int(e) dt (per joint, clamped)
/// tau = M(q) v + C(q, qd) qd + g(q) + f(qd_des)
/// ```
///
/// The classic cure for what [`ComputedTorqueFull`] leaves as a steady error `d / (M_ii kp)`
/// (10 % heavier links: 1.4 mrad on joint 2): an integral removes any constant disturbance
/// without a model of it. It does not improve dynamic tracking (its pole must stay slower than
/// the PD pair) and it is the runner-up to [`crate::ComputedTorqueObserver`] on the simulator;
/// it is kept because it adds no noise (it integrates positions, not velocity increments), for
/// arms whose velocity signal is poor.
///
/// # Anti-windup
///
/// * **Clamp**: `|M_ii(q) ki z_i| <= windup_fraction * limit_i` every tick, so the integral
///   can never ask for more than that share of the joint's torque (N m), whatever happened
///   before.
/// * **Conditional integration**: a joint whose output torque is at or beyond its limit does
///   not integrate an error that would push it further into saturation (it may still integrate
///   back out). So a blocked or saturated joint does not charge the integrator, and the error
///   recovers at the PD's pace once released.
/// * **Window and band**: errors below [`IntegralGains::window_rad`] or above
///   [`IntegralGains::band_rad`] are not integrated.
///
/// On the arm held by its brakes for 2.5 s (`tests/integration/anti_windup.rs`) the integral holds 6.7 %
/// of the limit; after the release the arm is within 25 mrad in 0.16 s, overshoots 13 mrad
/// and is within 2 mrad in 1.3 s (full computed torque: 0.18 s, 5 mrad, and then stuck at
/// 20 mrad on joint 1 by static friction; a naive integral: 36 times the limit, 1.2 rad of
/// overshoot).
///
/// [`Controller::reset`] empties the integrator (new motion, or on being switched to).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComputedTorqueIntegral {
    gains: IntegralGains,
    friction: FrictionFeedForward,
    integral: JointVector,
}

impl ComputedTorqueIntegral {
    /// Explicit gains, full friction feed-forward.
    pub fn new(gains: IntegralGains) -> Self {
        Self {
            gains,
            friction: FrictionFeedForward::new(),
            integral: JointVector::zeros(),
        }
    }

    /// Outer loop `kp = wn^2`, `kd = 2 zeta wn` (wn in rad/s) with the default `ki`, clamp and
    /// window.
    pub fn from_natural_frequency(wn_rad_s: f64, zeta: f64) -> Self {
        let g = OuterLoopGains::from_natural_frequency(wn_rad_s, zeta);
        Self::new(IntegralGains {
            kp: g.a1,
            kd: g.a2,
            ..IntegralGains::DEFAULT
        })
    }

    /// The same with another friction feed-forward.
    pub fn with_friction(mut self, friction: FrictionFeedForward) -> Self {
        self.friction = friction;
        self
    }

    /// The outer loop's gains and anti-windup settings this controller runs with.
    pub fn gains(&self) -> &IntegralGains {
        &self.gains
    }

    /// The integrator state `z = int(e) dt` (rad s).
    pub fn integral(&self) -> &JointVector {
        &self.integral
    }

    /// The torque the integral contributes on each joint's own axis, `M_ii(q) ki z_i` (N m).
    pub fn integral_torque(&self, model: &Model, q: &JointVector) -> JointVector {
        model.inertia(q).diagonal().component_mul(&self.integral) * self.gains.ki
    }
}

impl Default for ComputedTorqueIntegral {
    fn default() -> Self {
        Self::new(IntegralGains::DEFAULT)
    }
}

impl Controller for ComputedTorqueIntegral {
    fn name(&self) -> &'static str {
        "ct-integral"
    }

    fn compute(
        &mut self,
        model: &Model,
        input: &ControlInput,
        torque_limit_nm: &JointVector,
    ) -> JointVector {
        let g = &self.gains;
        let e = input.position_error();
        let v0 = input.qdd_des + e * g.kp + input.velocity_error() * g.kd;
        let base = ComputedTorqueFull::new(OuterLoopGains { a1: g.kp, a2: g.kd })
            .with_friction(self.friction)
            .torque_for(model, input, &v0);
        let m = model.inertia(&input.q);

        let dt = if input.dt_s.is_finite() && input.dt_s > 0.0 {
            input.dt_s
        } else {
            0.0
        };
        // Tentative integration (outside the window), then hold back joints that would wind
        // further into saturation, then clamp.
        let mut z = self.integral;
        for i in 0..6 {
            if e[i].abs() >= g.window_rad && e[i].abs() <= g.band_rad {
                z[i] += e[i] * dt;
            }
        }
        let tentative = base + m * (z * g.ki);
        for i in 0..6 {
            let limit = torque_limit_nm[i].abs();
            if tentative[i].abs() >= limit && tentative[i] * e[i] > 0.0 {
                z[i] = self.integral[i];
            }
            let per_rad_s = m[(i, i)] * g.ki;
            if per_rad_s > 0.0 && limit.is_finite() {
                let zmax = g.windup_fraction * limit / per_rad_s;
                z[i] = z[i].clamp(-zmax, zmax);
            }
        }
        self.integral = z;
        base + m * (z * g.ki)
    }

    fn reset(&mut self) {
        self.integral = JointVector::zeros();
    }
}
