//! The performance evaluation every motion task returns.

use nalgebra::Vector3;
use puma_model::{JointVector, Model, N_JOINTS};
use puma_servo::{FaultReason, FaultRecord};
use serde::{Deserialize, Serialize};

use crate::wire::{ArmState, MotionReport};

/// Loop timing over the task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingFigures {
    /// Servo ticks.
    pub ticks: u64,
    /// Largest tick start lateness (us); 0 on an arm simulated faster than real time.
    pub max_lateness_us: f64,
    /// Largest tick compute time (us).
    pub max_compute_us: f64,
    /// Mean tick compute time (us).
    pub mean_compute_us: f64,
    /// Ticks late beyond the miss threshold.
    pub deadline_misses: u64,
}

/// Limit margins reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionMargins {
    /// Smallest distance to a soft joint limit (rad); null when the motion ran no tick.
    pub position_rad: Option<[f64; N_JOINTS]>,
    /// Largest speed / velocity limit.
    pub velocity_fraction: [f64; N_JOINTS],
    /// Largest torque / torque limit.
    pub torque_fraction: [f64; N_JOINTS],
}

/// How a motion went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Reached the end of the path without stop or fault.
    pub success: bool,
    /// Why not: `requested`, `cancelled`, `heartbeat-lost`, `deadman-timeout` or a fault name.
    pub reason: Option<String>,
    /// Motion time, including a controlled stop (s).
    pub duration_s: f64,
    /// RMS tracking error q_des - q per joint (rad).
    pub rms_error_rad: [f64; N_JOINTS],
    /// Largest tracking error per joint (rad).
    pub max_error_rad: [f64; N_JOINTS],
    /// Goal minus measured angle after settling (rad).
    pub final_error_rad: [f64; N_JOINTS],
    /// Distance of the tool point from the goal's after settling (m).
    pub final_position_error_m: f64,
    /// Angle between the tool orientation and the goal's after settling (rad).
    pub final_orientation_error_rad: f64,
    /// Peak commanded torque (N m).
    pub peak_torque_nm: [f64; N_JOINTS],
    /// RMS commanded torque (N m).
    pub rms_torque_nm: [f64; N_JOINTS],
    /// Mechanical work `int |tau . qd| dt` (J).
    pub energy_j: f64,
    /// Limit margins.
    pub margins: MotionMargins,
    /// Loop timing.
    pub timing: TimingFigures,
    /// Controller that ran.
    pub controller: String,
    /// When the motion ended in a fault: the fault and what became of the arm after it (per
    /// joint the stopping time and distance, every violation until the arm was at rest).
    pub fault: Option<FaultRecord>,
}

impl Evaluation {
    /// From the loop's motion figures and the settled state, against the goal `goal_q` (rad).
    pub fn new(
        model: &Model,
        motion: &MotionReport,
        settled: &ArmState,
        goal_q: &JointVector,
        cancelled: Option<&str>,
    ) -> Self {
        let q = JointVector::from(settled.q_rad);
        let reached = model.fk(&q);
        let goal = model.fk(goal_q);
        let dp: Vector3<f64> = goal.translation.vector - reached.translation.vector;
        let angle = goal.rotation.angle_to(&reached.rotation);
        let reason = match (cancelled, &motion.stop_cause) {
            (_, Some(c)) if c != "requested" => Some(c.clone()),
            (Some(why), _) => Some(why.to_string()),
            (None, c) => c.clone(),
        };
        Self {
            success: reason.is_none(),
            reason,
            duration_s: motion.duration_s,
            rms_error_rad: motion.rms_error_rad,
            max_error_rad: motion.max_error_rad,
            final_error_rad: (goal_q - q).into(),
            final_position_error_m: dp.norm(),
            final_orientation_error_rad: angle,
            peak_torque_nm: motion.peak_torque_nm,
            rms_torque_nm: motion.rms_torque_nm,
            energy_j: motion.energy_j,
            margins: MotionMargins {
                position_rad: motion.min_position_margin_rad,
                velocity_fraction: motion.max_velocity_fraction,
                torque_fraction: motion.max_torque_fraction,
            },
            timing: TimingFigures {
                ticks: motion.ticks,
                max_lateness_us: motion.max_lateness_us,
                max_compute_us: motion.max_compute_us,
                mean_compute_us: motion.mean_compute_us,
                deadline_misses: motion.deadline_misses,
            },
            controller: settled.controller.clone(),
            // The motion's stop cause names the fault that ended it.
            fault: settled.last_fault.filter(|_| {
                motion
                    .stop_cause
                    .as_deref()
                    .is_some_and(|c| FaultReason::NAMES.contains(&c))
            }),
        }
    }
}
