//! # puma-control: joint-space controllers
//!
//! The controller block of the seed paper's Figure 2: given the measured joint state and the
//! desired trajectory sample of this tick, a joint torque. Every controller implements
//! [`Controller`]; the servo loop calls [`Controller::compute`] once per tick with the measured
//! period, so late ticks are handled, and the loop's safety supervisor clips and checks the
//! result. Nothing here allocates, locks or touches I/O.
//!
//! | name | type | law (e = q_des - q, e_dot = qd_des - qd) |
//! |---|---|---|
//! | `pd` | [`Pd`] | `tau = Kp e + Kd e_dot`, the paper's Table 1 gains |
//! | `pd-gravity` | [`PdGravity`] | `tau = Kp e + Kd e_dot + g(q)` |
//! | `ct` | [`ComputedTorquePaper`] | `tau = diag(M(q)) (qdd_des + a1 e + a2 e_dot) + g(q)`, the paper's section 4 |
//! | `ct-full` | [`ComputedTorqueFull`] | `tau = M(q) v + C(q, qd) qd + g(q) + f(qd_des)` |
//! | `ct-observer` | [`ComputedTorqueObserver`] | `ct-full` plus a momentum disturbance observer's estimate of the torque the model misses (held while a joint is stuck near its target) |
//! | `ct-integral` | [`ComputedTorqueIntegral`] | `ct-full` with `v += Ki int(e)`, clamped, conditional integration (the runner-up to `ct-observer`) |
//! | `impedance` | [`CartesianImpedance`] | `tau = J^T (K e_x + D e_x_dot) + g + f(qd_des)` at the tool centre point; along a force target's axes the set-point pushed open loop |
//! | `hybrid` | [`HybridForcePosition`] | Raibert–Craig selection in the task frame: stiff Cartesian PD on the position axes, PI on the measured wrench with the set-point fed forward and damping on the force axes |
//! | `hybrid-osc` | [`HybridForcePosition`] | the same with operational-space inverse dynamics (full model) on the position axes |
//!
//! [`AnyController`] is one of them chosen by name without a heap allocation;
//! [`ControllerSlot`] holds one controller by value and replaces it at run time without a torque
//! jump (bumpless transfer): the servo loop's controller lives in one. [`ControllerSet`] and
//! [`Extended`] open the set to a lab's own controllers.
//!
//! Units everywhere: rad, rad/s, rad/s^2 at the joint; torques in N m at the joint (the motor
//! side is the servo loop's business: current = torque / (G Km)). Outputs are not clamped: the
//! caller (the servo loop, its supervisor) clamps to the actuators' limits; controllers with
//! internal state use `torque_limit_nm` for their anti-windup.
//!
//! On the simulated arm (`tests/integration/closed_loop.rs`, six joints moving 25-35 deg in 1.5 s, 1 kHz,
//! true motor-side state) the RMS tracking error on joints 1-3 is 43 mrad for `pd`, 30 mrad for
//! `ct`, 0.51 mrad for `ct-full` and 0.15 mrad for `ct-observer`; with every link 10 % heavier
//! `ct-full` rises to 1.47 mrad and `ct-observer` stays at 0.16 mrad.

#![deny(missing_docs)]
#![allow(clippy::needless_range_loop)]

mod computed_torque;
mod contact;
mod force;
mod friction;
mod integral;
mod momentum;
mod observer;
mod pd;
mod set;
mod slot;
mod switch;
mod task_space;
mod transfer;

pub use computed_torque::{ComputedTorqueFull, ComputedTorquePaper, OuterLoopGains};
pub use contact::{ContactInput, ForceTarget, TaskAxis};
pub use force::{CartesianGains, CartesianImpedance, ForceGains, HybridForcePosition, MotionLaw};
pub use friction::FrictionFeedForward;
pub use integral::{ComputedTorqueIntegral, IntegralGains};
pub use momentum::{MomentumObserver, MomentumSample};
pub use observer::ComputedTorqueObserver;
pub use pd::{Pd, PdGravity};
pub use set::{ControllerSet, Either, Extended, NamedController};
pub use slot::ControllerSlot;
pub use switch::{AnyController, ControllerKind, UnknownController};
pub use transfer::BumplessTransfer;

use puma_model::{JointVector, Model};

/// Clamps a torque to `+-limit` per joint, as the DAC and the amplifiers' current limit do
/// (N m). Returns the clamped torque and which joints were clamped.
pub fn clamp_torque(tau: &JointVector, limit: &JointVector) -> (JointVector, [bool; 6]) {
    let mut out = *tau;
    let mut clamped = [false; 6];
    for i in 0..6 {
        let l = limit[i].abs();
        if out[i] > l {
            out[i] = l;
            clamped[i] = true;
        } else if out[i] < -l {
            out[i] = -l;
            clamped[i] = true;
        }
    }
    (out, clamped)
}

/// One tick's input to a controller. Angles in rad, velocities in rad/s, accelerations in
/// rad/s^2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// Time since the start of the current motion (s).
    pub t_s: f64,
    /// Measured period since the previous tick (s); use it, not the nominal period.
    pub dt_s: f64,
    /// Measured joint angles.
    pub q: JointVector,
    /// Measured (estimated) joint velocities.
    pub qd: JointVector,
    /// Desired joint angles.
    pub q_des: JointVector,
    /// Desired joint velocities.
    pub qd_des: JointVector,
    /// Desired joint accelerations.
    pub qdd_des: JointVector,
    /// The measured contact wrench and the motion's force target, for force control
    /// ([`ContactInput::NONE`] without a sensor and a target).
    pub contact: ContactInput,
}

impl ControlInput {
    /// Position error `e = q_des - q` (rad).
    #[inline]
    pub fn position_error(&self) -> JointVector {
        self.q_des - self.q
    }

    /// Velocity error `e_dot = qd_des - qd` (rad/s).
    #[inline]
    pub fn velocity_error(&self) -> JointVector {
        self.qd_des - self.qd
    }
}

/// A joint-space controller.
pub trait Controller: Send {
    /// Short stable name (`pd`, `pd-gravity`, `ct`, `ct-full`, ...).
    fn name(&self) -> &'static str;
    /// The joint torque (N m) for this tick. `torque_limit_nm` is the largest torque the
    /// actuators can produce per joint; controllers that integrate must not wind up beyond it.
    fn compute(
        &mut self,
        model: &Model,
        input: &ControlInput,
        torque_limit_nm: &JointVector,
    ) -> JointVector;
    /// Forgets internal state (integrators, filters), e.g. when a new motion starts.
    fn reset(&mut self);
}
