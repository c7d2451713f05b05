//! The tool centre point's pose and velocity errors in a task frame: what every Cartesian
//! controller (impedance, hybrid position/force, operational space) starts from.

use nalgebra::{Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use puma_model::{JointVector, Model, Pose};

use crate::{ControlInput, ForceTarget};

/// The desired and measured tool centre point of one tick, and the errors between them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TaskError {
    /// Geometric Jacobian at the measured posture (base axes).
    pub jacobian: Matrix6<f64>,
    /// Geometric Jacobian at the desired posture (base axes).
    pub jacobian_des: Matrix6<f64>,
    /// Pose error `[p_d - p; theta k]` with `theta k` the rotation vector of `R_d R^T`, base axes.
    pub pose: Vector6<f64>,
    /// Velocity error `J(q_d) qd_d - J(q) qd`, base axes.
    pub velocity: Vector6<f64>,
    /// The measured twist `J(q) qd`, base axes.
    pub twist: Vector6<f64>,
}

impl TaskError {
    /// The errors of this tick.
    pub fn of(
        model: &Model,
        q: &JointVector,
        qd: &JointVector,
        q_des: &JointVector,
        qd_des: &JointVector,
    ) -> Self {
        let actual: Pose = model.fk(q);
        let desired: Pose = model.fk(q_des);
        let jacobian = model.jacobian(q);
        let twist = jacobian * qd;
        let jacobian_des = model.jacobian(q_des);
        let twist_des = jacobian_des * qd_des;
        let dp = desired.translation.vector - actual.translation.vector;
        let dr =
            puma_model::rotation::rotation_vector(&(desired.rotation * actual.rotation.inverse()));
        Self {
            jacobian,
            jacobian_des,
            pose: stack(&dp, &dr),
            velocity: twist_des - twist,
            twist,
        }
    }
}

/// One tick of a Cartesian controller: the errors, the force target (if it controls any
/// axis) and its task frame (the base frame without one), the errors and the measured twist in
/// that frame's axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TaskTick {
    /// The errors in base axes, and the Jacobian.
    pub error: TaskError,
    /// The force target, when it selects at least one force axis.
    pub target: Option<ForceTarget>,
    /// The task frame's axes in the base frame.
    pub frame: UnitQuaternion<f64>,
    /// Pose error, task axes.
    pub pose: Vector6<f64>,
    /// Velocity error, task axes.
    pub velocity: Vector6<f64>,
    /// Measured twist, task axes.
    pub twist: Vector6<f64>,
}

impl TaskTick {
    /// This tick's errors in the force target's task frame.
    pub fn of(model: &Model, input: &ControlInput) -> Self {
        let error = TaskError::of(model, &input.q, &input.qd, &input.q_des, &input.qd_des);
        let target = input.contact.target.filter(|t| t.any_force_axis());
        let frame = target.map_or_else(UnitQuaternion::identity, |t| t.base_from_task);
        Self {
            pose: to_task(&frame, &error.pose),
            velocity: to_task(&frame, &error.velocity),
            twist: to_task(&frame, &error.twist),
            error,
            target,
            frame,
        }
    }
}

/// `[a; b]`.
pub(crate) fn stack(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
}

/// A base-axes 6-vector in the task frame's axes (both halves rotated).
pub(crate) fn to_task(base_from_task: &UnitQuaternion<f64>, v: &Vector6<f64>) -> Vector6<f64> {
    let r: Rotation3<f64> = base_from_task.inverse().to_rotation_matrix();
    let lin = r * v.fixed_rows::<3>(0).into_owned();
    let ang = r * v.fixed_rows::<3>(3).into_owned();
    stack(&lin, &ang)
}

/// A task-axes 6-vector in base axes.
pub(crate) fn to_base(base_from_task: &UnitQuaternion<f64>, v: &Vector6<f64>) -> Vector6<f64> {
    let r: Rotation3<f64> = base_from_task.to_rotation_matrix();
    let lin = r * v.fixed_rows::<3>(0).into_owned();
    let ang = r * v.fixed_rows::<3>(3).into_owned();
    stack(&lin, &ang)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_velocity_error_is_the_twist_difference_and_rotations_round_trip() {
        let model = Model::puma560();
        let q = JointVector::new(0.1, -0.6, 0.4, 0.2, 0.9, -0.3);
        let qd = JointVector::new(0.2, 0.1, -0.3, 0.4, 0.1, 0.2);
        let e = TaskError::of(&model, &q, &qd, &q, &qd);
        assert!(e.pose.norm() < 1e-12 && e.velocity.norm() < 1e-12);
        // A small joint step: the pose error is J dq to first order.
        let dq = JointVector::new(1e-5, -2e-5, 1e-5, 3e-5, -1e-5, 2e-5);
        let e = TaskError::of(&model, &q, &qd, &(q + dq), &qd);
        assert!(
            (e.pose - e.jacobian * dq).norm() < 1e-8,
            "{}",
            e.pose - e.jacobian * dq
        );
        let frame = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let v = Vector6::new(1.0, 2.0, 3.0, -1.0, 0.5, 0.25);
        assert!((to_base(&frame, &to_task(&frame, &v)) - v).norm() < 1e-12);
    }
}
