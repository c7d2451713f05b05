//! Cartesian impedance and hybrid position/force control at the tool centre point.
//!
//! * [`CartesianImpedance`] (`impedance`): `tau = J^T w + g(q) + f(qd_des)` with
//!   `w = K e + D e_dot` in the task frame (a spring and damper between the desired and the
//!   measured tool centre point). Along a force target's axes the spring is replaced by the
//!   set-point pushed open loop, `w = f_des + D e_dot`: impedance control has no force feedback,
//!   so the force the world feels is the set-point less whatever the joints' friction takes.
//! * [`HybridForcePosition`] (`hybrid`, `hybrid-osc`): Raibert–Craig's selection in the task
//!   frame. The position-controlled axes follow the trajectory, by a stiff Cartesian PD
//!   (`hybrid`) or by operational-space inverse dynamics with the full model (`hybrid-osc`,
//!   Khatib: `tau = M J^-1 (xdd_ref - J_dot qd) + b(q, qd)`, the task-space law written through
//!   the square Jacobian); the force-controlled axes regulate the measured wrench with a PI on
//!   its error plus the set-point fed forward and a damping on the axis's velocity:
//!   `w = f_des + Kp (f_des - f) + Ki int(f_des - f) - D v`. Without a force target both act
//!   on every axis as position control.
//!
//! The measured wrench and the target come in [`crate::ControlInput::contact`]; wrenches are
//! the ones the tool applies to the world (pressing down on a table is `-z`). The friction
//! feed-forward is the model's at the desired joint velocity ([`FrictionFeedForward`]): the
//! limiting effect for force control on this arm is the joints' friction and how well its
//! feed-forward matches (`../shared/reference/FORCE_TARGETS.md`).

use nalgebra::{Matrix6, Vector6, LU};
use puma_model::{JointVector, Model};
use serde::{Deserialize, Serialize};

use crate::task_space::{to_base, to_task, TaskError, TaskTick};
use crate::{ControlInput, Controller, FrictionFeedForward};

/// Diagonal stiffness and damping in the task frame: `[x, y, z]` in N/m and N s/m,
/// `[rx, ry, rz]` in N m/rad and N m s/rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CartesianGains {
    /// Stiffness per task axis.
    pub stiffness: [f64; 6],
    /// Damping per task axis.
    pub damping: [f64; 6],
}

impl CartesianGains {
    /// The impedance default: 3000 N/m and 100 N m/rad, damped at a ratio of about 0.7 against
    /// the arm's effective mass at the tip (about 6 kg, `FORCE_TARGETS.md`) and an assumed
    /// 0.05 kg m^2 of effective rotational inertia: `D = 2 * 0.7 * sqrt(K m)`.
    pub fn compliant() -> Self {
        Self {
            stiffness: [3000.0, 3000.0, 3000.0, 100.0, 100.0, 100.0],
            damping: [190.0, 190.0, 190.0, 3.1, 3.1, 3.1],
        }
    }

    /// The position part of hybrid control: 2e4 N/m and 300 N m/rad (stiff enough that the
    /// friction of a 10 N slide, 3 N, deflects the tip 0.15 mm), damping ratio about 0.7
    /// against the same masses.
    pub fn stiff() -> Self {
        Self {
            stiffness: [2.0e4, 2.0e4, 2.0e4, 300.0, 300.0, 300.0],
            damping: [485.0, 485.0, 485.0, 5.4, 5.4, 5.4],
        }
    }

    /// Whether every gain is finite and not negative.
    pub fn is_valid(&self) -> bool {
        self.stiffness
            .iter()
            .chain(&self.damping)
            .all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// The force loop of hybrid control on each force-controlled axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForceGains {
    /// Proportional gain on the force error (dimensionless).
    pub kp: f64,
    /// Integral gain on the force error (1/s).
    pub ki: f64,
    /// Damping on the axis's velocity (N s/m; N m s/rad on rotations).
    pub damping: f64,
    /// Bound of the integral term's contribution (N; N m on rotations), the anti-windup.
    pub integral_limit: f64,
}

impl ForceGains {
    /// The sanity simulation's integral gain and damping (`FORCE_TARGETS.md`: Ki 30 s^-1,
    /// damping 600 N s/m) with a proportional gain of 4 rather than its 1, the integral bounded
    /// at 30 N (three times the experiment's set-point). On this project's plant the slide's
    /// force error is set by the joints breaking away from stiction as it starts (a spike of
    /// 7-8 N at Kp 1): `puma experiment --scenario force` measured RMS / largest error on the pad
    /// and on the hard table of 1.19 / 7.8 and 1.33 / 5.8 N at Kp 1, 1.03 / 6.1 and 0.96 / 5.0 at
    /// Kp 2, 0.94 / 4.4 and 1.13 / 8.5 at Kp 3, 0.88 / 4.0 and 1.03 / 7.2 at Kp 4. With the
    /// arm's effective mass at the tip (about 6 kg) on the hard table (2e5 N/m) the loop's
    /// contact mode is then near 65 Hz, well inside the 1 kHz loop. A 10 N integral bound did
    /// worse (1.51 / 8.0, 1.45 / 10.2 at Kp 1).
    pub fn reference() -> Self {
        Self {
            kp: 4.0,
            ki: 30.0,
            damping: 600.0,
            integral_limit: 30.0,
        }
    }

    /// Whether every gain is finite and not negative.
    pub fn is_valid(&self) -> bool {
        [self.kp, self.ki, self.damping, self.integral_limit]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
    }
}

/// `tau = J^T w + g + f_ff` with the mass of the arm's links seen through the Jacobian.
fn joint_torque(
    model: &Model,
    e: &TaskError,
    w_base: &Vector6<f64>,
    input: &ControlInput,
    friction: &FrictionFeedForward,
) -> JointVector {
    e.jacobian.transpose() * w_base
        + model.gravity(&input.q)
        + friction.torque(model, &input.qd_des)
}

/// Cartesian impedance control (`impedance`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianImpedance {
    /// Stiffness and damping in the task frame (the base frame without a force target).
    pub gains: CartesianGains,
    /// Joint friction feed-forward at the desired velocity.
    pub friction: FrictionFeedForward,
}

impl Default for CartesianImpedance {
    fn default() -> Self {
        Self {
            gains: CartesianGains::compliant(),
            friction: FrictionFeedForward::new(),
        }
    }
}

impl Controller for CartesianImpedance {
    fn name(&self) -> &'static str {
        "impedance"
    }

    fn compute(
        &mut self,
        model: &Model,
        input: &ControlInput,
        _limit: &JointVector,
    ) -> JointVector {
        let TaskTick {
            error: e,
            target,
            frame,
            pose,
            velocity,
            ..
        } = TaskTick::of(model, input);
        let wanted =
            target.map(|t| crate::task_space::stack(&t.wrench.force_n, &t.wrench.torque_nm));
        let mut w = Vector6::zeros();
        for k in 0..6 {
            let damping = self.gains.damping[k] * velocity[k];
            w[k] = match (target, wanted) {
                (Some(t), Some(f)) if t.force_axes[k] => f[k] + damping,
                _ => self.gains.stiffness[k] * pose[k] + damping,
            };
        }
        joint_torque(model, &e, &to_base(&frame, &w), input, &self.friction)
    }

    fn reset(&mut self) {}
}

/// How the position-controlled axes of hybrid control follow the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionLaw {
    /// A stiff Cartesian PD through `J^T` with gravity compensation (`hybrid`).
    Stiffness,
    /// Operational-space inverse dynamics with the full model (`hybrid-osc`).
    OperationalSpace,
}

/// Hybrid position/force control (`hybrid`, `hybrid-osc`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HybridForcePosition {
    /// How the position-controlled axes follow the trajectory.
    pub motion: MotionLaw,
    /// Stiffness and damping of the position-controlled axes (for the operational-space law
    /// they are per unit mass: `xdd_ref = xdd_d + (K e + D e_dot) / m` with `m` = 6 kg and
    /// 0.05 kg m^2, the effective masses the gains were sized for).
    pub gains: CartesianGains,
    /// The force loop.
    pub force: ForceGains,
    /// Joint friction feed-forward at the desired velocity.
    pub friction: FrictionFeedForward,
    /// The force error's integral per task axis (N s; N m s).
    integral: [f64; 6],
}

impl HybridForcePosition {
    /// The defaults with `motion`.
    pub fn new(motion: MotionLaw) -> Self {
        Self {
            motion,
            gains: CartesianGains::stiff(),
            force: ForceGains::reference(),
            friction: FrictionFeedForward::new(),
            integral: [0.0; 6],
        }
    }

    /// The force error's integral per task axis (N s).
    pub fn integral(&self) -> &[f64; 6] {
        &self.integral
    }
}

/// The damping of the operational-space law's least-squares inverse (`lambda^2`, in the
/// Jacobian's mixed units): small against `J^T J` away from singular postures, it bounds the
/// joint accelerations near them (without it the closed-loop test motion asked joint 2 for
/// 1238 N m where it passes near the straight wrist; with it, 30 N m).
const OSC_DAMPING_SQUARED: f64 = 1e-4;

/// Effective masses the operational-space gains are divided by (kg; kg m^2).
const OSC_UNIT_MASS: [f64; 6] = [6.0, 6.0, 6.0, 0.05, 0.05, 0.05];

impl Controller for HybridForcePosition {
    fn name(&self) -> &'static str {
        match self.motion {
            MotionLaw::Stiffness => "hybrid",
            MotionLaw::OperationalSpace => "hybrid-osc",
        }
    }

    fn compute(
        &mut self,
        model: &Model,
        input: &ControlInput,
        _limit: &JointVector,
    ) -> JointVector {
        let TaskTick {
            error: e,
            target,
            frame,
            pose,
            velocity,
            twist,
        } = TaskTick::of(model, input);
        let measured = input
            .contact
            .applied
            .map(|w| to_task(&frame, &crate::task_space::stack(&w.force_n, &w.torque_nm)));

        // The force-controlled axes: PI on the measured wrench, set-point fed forward, damped.
        let mut force_w = Vector6::zeros();
        let mut force_axis = [false; 6];
        match target {
            Some(t) => {
                let wanted = crate::task_space::stack(&t.wrench.force_n, &t.wrench.torque_nm);
                for k in 0..6 {
                    if !t.force_axes[k] {
                        self.integral[k] = 0.0;
                        continue;
                    }
                    force_axis[k] = true;
                    let feedback = match measured {
                        Some(f) => {
                            let error = wanted[k] - f[k];
                            let limit = self.force.integral_limit;
                            if self.force.ki > 0.0 {
                                self.integral[k] = (self.integral[k] + error * input.dt_s)
                                    .clamp(-limit / self.force.ki, limit / self.force.ki);
                            }
                            self.force.kp * error + self.force.ki * self.integral[k]
                        }
                        // No usable sample: the set-point alone (the supervisor stops a
                        // force-controlled motion whose sensor stays stale).
                        None => self.force.ki * self.integral[k],
                    };
                    force_w[k] = wanted[k] + feedback - self.force.damping * twist[k];
                }
            }
            None => self.integral = [0.0; 6],
        }

        // The stiffness law: the force axes' wrench, a Cartesian PD on the others, through J^T.
        let mut stiff = force_w;
        for k in 0..6 {
            if !force_axis[k] {
                stiff[k] = self.gains.stiffness[k] * pose[k] + self.gains.damping[k] * velocity[k];
            }
        }
        let stiffness_torque =
            || joint_torque(model, &e, &to_base(&frame, &stiff), input, &self.friction);
        match self.motion {
            MotionLaw::Stiffness => stiffness_torque(),
            MotionLaw::OperationalSpace => {
                // The desired acceleration of the tool centre point and the reference one:
                // xdd_d = J(q_d) qdd_d + J_dot(q_d) qd_d, plus the PD per unit mass on the
                // position axes, none on the force axes (their motion is the force loop's).
                let xdd_des = to_task(
                    &frame,
                    &(e.jacobian_des * input.qdd_des
                        + model.jdot_qdot(&input.q_des, &input.qd_des)),
                );
                let mut a = Vector6::zeros();
                for k in 0..6 {
                    if !force_axis[k] {
                        a[k] = xdd_des[k]
                            + (self.gains.stiffness[k] * pose[k]
                                + self.gains.damping[k] * velocity[k])
                                / OSC_UNIT_MASS[k];
                    }
                }
                let a_base = to_base(&frame, &a) - model.jdot_qdot(&input.q, &input.qd);
                // Damped least squares rather than J^-1: near a singular posture (the wrist
                // straight, q5 = 0) the exact inverse asks for unbounded joint accelerations.
                let j = e.jacobian;
                let damped = j.transpose() * j + Matrix6::identity() * OSC_DAMPING_SQUARED;
                match LU::new(damped).solve(&(j.transpose() * a_base)) {
                    Some(qdd) => {
                        model.rnea(&input.q, &input.qd, &qdd)
                            + e.jacobian.transpose() * to_base(&frame, &force_w)
                            + self.friction.torque(model, &input.qd_des)
                    }
                    // At a singular posture the task-space law has no inverse: the stiffness
                    // law keeps the arm where it is.
                    None => stiffness_torque(),
                }
            }
        }
    }

    fn reset(&mut self) {
        self.integral = [0.0; 6];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ContactInput, ForceTarget};
    use puma_model::Wrench;

    fn input_at(q: JointVector, contact: ContactInput) -> ControlInput {
        ControlInput {
            t_s: 0.0,
            dt_s: 0.001,
            q,
            qd: JointVector::zeros(),
            q_des: q,
            qd_des: JointVector::zeros(),
            qdd_des: JointVector::zeros(),
            contact,
        }
    }

    fn posture() -> JointVector {
        JointVector::new(0.1, 0.9, 2.9, 0.1, 0.7, 0.2)
    }

    #[test]
    fn on_target_at_rest_every_law_is_gravity_alone() {
        let model = Model::puma560();
        let q = posture();
        let limit = JointVector::repeat(100.0);
        let g = model.gravity(&q);
        for mut c in [
            AnyController::by_name("impedance").unwrap(),
            AnyController::by_name("hybrid").unwrap(),
            AnyController::by_name("hybrid-osc").unwrap(),
        ] {
            let tau = c.compute(&model, &input_at(q, ContactInput::NONE), &limit);
            assert!((tau - g).norm() < 1e-9, "{}: {}", c.name(), tau - g);
        }
    }

    #[test]
    fn a_met_force_target_is_its_set_point_through_j_transpose() {
        // Pressing 10 N down with the sensor reading exactly 10 N: the force loop adds
        // nothing, the set-point goes through J^T, the position axes hold.
        let model = Model::puma560();
        let q = posture();
        let limit = JointVector::repeat(100.0);
        let target = ForceTarget::press_down(10.0);
        let contact = ContactInput {
            applied: Some(target.wrench),
            target: Some(target),
        };
        let expected =
            model.jacobian(&q).transpose() * target.wrench.to_vector() + model.gravity(&q);
        for name in ["hybrid", "hybrid-osc", "impedance"] {
            let mut c = AnyController::by_name(name).unwrap();
            let tau = c.compute(&model, &input_at(q, contact), &limit);
            assert!((tau - expected).norm() < 1e-9, "{name}: {}", tau - expected);
        }
    }

    #[test]
    fn the_force_loop_pushes_harder_when_the_world_pushes_back_less() {
        let model = Model::puma560();
        let q = posture();
        let limit = JointVector::repeat(100.0);
        let target = ForceTarget::press_down(10.0);
        let weak = Wrench {
            force_n: nalgebra::Vector3::new(0.0, 0.0, -6.0),
            torque_nm: nalgebra::Vector3::zeros(),
        };
        let contact = ContactInput {
            applied: Some(weak),
            target: Some(target),
        };
        let mut c = HybridForcePosition::new(MotionLaw::Stiffness);
        let j = model.jacobian(&q);
        let g = model.gravity(&q);
        // First tick: -10 + 4 * (-10 - -6) + 30 * (-4 * 0.001) = -26.12 N along z.
        let tau = c.compute(&model, &input_at(q, contact), &limit);
        let w = j.transpose().lu().solve(&(tau - g)).unwrap();
        assert!((w[2] - (-26.12)).abs() < 1e-9, "{w}");
        assert!(w.fixed_rows::<2>(0).norm() < 1e-9 && w.fixed_rows::<3>(3).norm() < 1e-9);
        // The integral winds up to its bound and no further.
        for _ in 0..100_000 {
            c.compute(&model, &input_at(q, contact), &limit);
        }
        assert!((c.integral()[2] * c.force.ki - (-30.0)).abs() < 1e-9);
        c.reset();
        assert_eq!(c.integral(), &[0.0; 6]);
    }

    use crate::AnyController;
}
