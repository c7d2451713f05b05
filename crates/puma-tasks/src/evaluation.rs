//! The performance evaluation every motion task returns.

use nalgebra::Vector3;
use puma_model::{JointVector, Model, N_JOINTS};
use puma_servo::{FaultRecord, MotionStats};
use serde::{Deserialize, Serialize};

use crate::wire::ArmState;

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
    /// The figures are the loop's own (see [`MotionStats`]), under the evaluation's names.
    pub fn new(
        model: &Model,
        motion: &MotionStats,
        settled: &ArmState,
        goal_q: &JointVector,
        cancelled: Option<&str>,
    ) -> Self {
        let q = JointVector::from(settled.q_rad);
        let reached = model.fk(&q);
        let goal = model.fk(goal_q);
        let dp: Vector3<f64> = goal.translation.vector - reached.translation.vector;
        let angle = puma_model::rotation::angle_between(&goal.rotation, &reached.rotation);
        // A guarded move that made contact reached its goal.
        let stop_cause = motion.stop_cause.filter(|c| *c != "contact");
        let reason = match (cancelled, stop_cause) {
            (_, Some(c)) if c != "requested" => Some(c.to_string()),
            (Some(why), _) => Some(why.to_string()),
            (None, c) => c.map(|c| c.to_string()),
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
            fault: settled
                .last_fault
                .filter(|_| motion.stop_cause.is_some_and(|c| c.is_fault())),
        }
    }
}

/// The tick-weighted root mean square of per-part RMS figures: exact for figures that are each
/// the RMS over their own ticks.
fn pooled_rms(parts: &[Evaluation], ticks: u64, rms: impl Fn(&Evaluation) -> f64) -> f64 {
    if ticks == 0 {
        return 0.0;
    }
    let sum: f64 = parts
        .iter()
        .map(|p| p.timing.ticks as f64 * rms(p).powi(2))
        .sum();
    (sum / ticks as f64).sqrt()
}

impl Evaluation {
    /// One evaluation for a task made of several motions, `parts` in the order they ran (a
    /// composite task's, e.g. [`crate::sequence::TaskSequence`]); `None` without parts.
    ///
    /// * `success` only if every part succeeded; `reason` and `fault` are the first failed
    ///   part's;
    /// * durations, ticks, energy and deadline misses add up;
    /// * the largest errors, torques, velocity and torque fractions, lateness and compute time
    ///   are the largest of the parts', the position margin the smallest (null only if no part
    ///   measured one);
    /// * RMS errors, RMS torques and the mean compute time are pooled over all the parts'
    ///   ticks (each part's figure weighted by its ticks), so they equal the figures the loop
    ///   would have accumulated over the parts' ticks as one motion;
    /// * the final errors are the last part's (where the task ended);
    /// * `controller` is the controller that ran, or the distinct ones joined by `+`.
    pub fn combine(parts: &[Evaluation]) -> Option<Evaluation> {
        let last = parts.last()?;
        let failed = parts.iter().find(|p| !p.success);
        let ticks: u64 = parts.iter().map(|p| p.timing.ticks).sum();
        let per_joint_max = |f: fn(&Evaluation) -> &[f64; N_JOINTS]| -> [f64; N_JOINTS] {
            std::array::from_fn(|j| parts.iter().map(|p| f(p)[j]).fold(0.0, f64::max))
        };
        let per_joint_rms = |f: fn(&Evaluation) -> &[f64; N_JOINTS]| -> [f64; N_JOINTS] {
            std::array::from_fn(|j| pooled_rms(parts, ticks, |p| f(p)[j]))
        };
        let position_rad = parts
            .iter()
            .filter_map(|p| p.margins.position_rad)
            .reduce(|a, b| std::array::from_fn(|j| a[j].min(b[j])));
        let mean_compute_us = if ticks == 0 {
            0.0
        } else {
            parts
                .iter()
                .map(|p| p.timing.ticks as f64 * p.timing.mean_compute_us)
                .sum::<f64>()
                / ticks as f64
        };
        let mut controllers: Vec<&str> = Vec::new();
        for p in parts {
            if !controllers.contains(&p.controller.as_str()) {
                controllers.push(&p.controller);
            }
        }
        Some(Evaluation {
            success: failed.is_none(),
            reason: failed.and_then(|p| p.reason.clone()),
            duration_s: parts.iter().map(|p| p.duration_s).sum(),
            rms_error_rad: per_joint_rms(|p| &p.rms_error_rad),
            max_error_rad: per_joint_max(|p| &p.max_error_rad),
            final_error_rad: last.final_error_rad,
            final_position_error_m: last.final_position_error_m,
            final_orientation_error_rad: last.final_orientation_error_rad,
            peak_torque_nm: per_joint_max(|p| &p.peak_torque_nm),
            rms_torque_nm: per_joint_rms(|p| &p.rms_torque_nm),
            energy_j: parts.iter().map(|p| p.energy_j).sum(),
            margins: MotionMargins {
                position_rad,
                velocity_fraction: per_joint_max(|p| &p.margins.velocity_fraction),
                torque_fraction: per_joint_max(|p| &p.margins.torque_fraction),
            },
            timing: TimingFigures {
                ticks,
                max_lateness_us: parts
                    .iter()
                    .map(|p| p.timing.max_lateness_us)
                    .fold(0.0, f64::max),
                max_compute_us: parts
                    .iter()
                    .map(|p| p.timing.max_compute_us)
                    .fold(0.0, f64::max),
                mean_compute_us,
                deadline_misses: parts.iter().map(|p| p.timing.deadline_misses).sum(),
            },
            controller: controllers.join("+"),
            fault: failed.and_then(|p| p.fault),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::test_state;
    use puma_servo::{StopCause, StopCauseName};

    /// Figures with a different value in every field, so a mix-up shows.
    fn figures() -> MotionStats {
        MotionStats {
            motion_id: 3,
            active: false,
            ticks: 1234,
            start_t_s: 5.0,
            duration_s: 1.234,
            rms_error_rad: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06],
            max_error_rad: [0.11, 0.12, 0.13, 0.14, 0.15, 0.16],
            rms_torque_nm: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            peak_torque_nm: [11.0, 12.0, 13.0, 14.0, 15.0, 16.0],
            energy_j: 7.5,
            min_position_margin_rad: Some([0.5, 0.6, 0.7, 0.8, 0.9, 1.0]),
            max_velocity_fraction: [0.21, 0.22, 0.23, 0.24, 0.25, 0.26],
            max_torque_fraction: [0.31, 0.32, 0.33, 0.34, 0.35, 0.36],
            max_lateness_us: 42.0,
            max_compute_us: 9.5,
            mean_compute_us: 2.25,
            deadline_misses: 2,
            stop_cause: None,
        }
    }

    #[test]
    fn the_evaluation_takes_the_loops_figures_under_its_documented_names() {
        let model = Model::puma560();
        let m = figures();
        let settled = test_state(m);
        let goal = JointVector::from(settled.q_rad);
        let e = Evaluation::new(&model, &m, &settled, &goal, None);
        let json = serde_json::to_value(&e).unwrap();
        let keys = |v: &serde_json::Value| {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort_unstable();
            k.join(" ")
        };
        assert_eq!(
            keys(&json),
            "controller duration_s energy_j fault final_error_rad final_orientation_error_rad \
             final_position_error_m margins max_error_rad peak_torque_nm reason rms_error_rad \
             rms_torque_nm success timing"
        );
        assert_eq!(
            keys(&json["margins"]),
            "position_rad torque_fraction velocity_fraction"
        );
        assert_eq!(
            keys(&json["timing"]),
            "deadline_misses max_compute_us max_lateness_us mean_compute_us ticks"
        );
        assert!(e.success && e.reason.is_none());
        assert_eq!(e.duration_s, m.duration_s);
        assert_eq!(e.rms_error_rad, m.rms_error_rad);
        assert_eq!(e.max_error_rad, m.max_error_rad);
        assert_eq!(e.peak_torque_nm, m.peak_torque_nm);
        assert_eq!(e.rms_torque_nm, m.rms_torque_nm);
        assert_eq!(e.energy_j, m.energy_j);
        assert_eq!(e.margins.position_rad, m.min_position_margin_rad);
        assert_eq!(e.margins.velocity_fraction, m.max_velocity_fraction);
        assert_eq!(e.margins.torque_fraction, m.max_torque_fraction);
        assert_eq!(
            e.timing,
            TimingFigures {
                ticks: 1234,
                max_lateness_us: 42.0,
                max_compute_us: 9.5,
                mean_compute_us: 2.25,
                deadline_misses: 2,
            }
        );
        assert_eq!(e.final_error_rad, [0.0; N_JOINTS]);
        // A motion that ran no tick has no margin (null), not a zero one.
        let none = Evaluation::new(&model, &MotionStats::empty(), &settled, &goal, None);
        assert!(serde_json::to_value(&none).unwrap()["margins"]["position_rad"].is_null());
    }

    #[test]
    fn the_evaluation_names_why_a_motion_ended_early() {
        let model = Model::puma560();
        let with = |cause: Option<StopCause>, cancelled: Option<&str>| {
            let mut m = figures();
            m.stop_cause = cause.as_ref().map(StopCauseName::from);
            let settled = test_state(m);
            let goal = JointVector::from(settled.q_rad);
            Evaluation::new(&model, &m, &settled, &goal, cancelled)
        };
        let fault = StopCause::Fault {
            reason: puma_servo::FaultReason::ArmPowerLost,
        };
        let e = with(Some(fault), Some("cancelled by task 2"));
        assert_eq!(e.reason.as_deref(), Some("arm-power-lost"));
        assert!(!e.success);
        let e = with(Some(StopCause::Requested), Some("cancelled by task 2"));
        assert_eq!(e.reason.as_deref(), Some("cancelled by task 2"));
        let e = with(Some(StopCause::Requested), None);
        assert_eq!(e.reason.as_deref(), Some("requested"));
        let e = with(Some(StopCause::DeadmanTimeout { timeout_s: 0.1 }), None);
        assert_eq!(e.reason.as_deref(), Some("deadman-timeout"));
        assert!(e.fault.is_none());
    }

    /// `n` ticks of a made-up motion, different at every tick and joint, from tick `from`.
    fn ticks(from: usize, n: usize) -> Vec<puma_servo::MotionTick> {
        (from..from + n)
            .map(|k| {
                let x = k as f64;
                puma_servo::MotionTick {
                    t_s: 1.0 + 1e-3 * x,
                    dt_s: 1e-3,
                    q_des_rad: std::array::from_fn(|j| (0.01 * x + j as f64).sin()),
                    q_rad: std::array::from_fn(|j| (0.01 * x + j as f64).sin() * 0.99),
                    qd_rad_s: std::array::from_fn(|j| (0.02 * x - j as f64).cos()),
                    tau_nm: std::array::from_fn(|j| 10.0 * (0.03 * x + 0.5 * j as f64).sin()),
                    lateness_us: (x * 7.0) % 13.0,
                    compute_us: 1.0 + (x * 3.0) % 5.0,
                    missed: k % 97 == 0,
                }
            })
            .collect()
    }

    fn accumulated(ticks: &[puma_servo::MotionTick]) -> MotionStats {
        let limits = puma_servo::SafetyLimits::puma560(
            [-3.0; N_JOINTS],
            [3.0; N_JOINTS],
            [2.0; N_JOINTS],
            [50.0; N_JOINTS],
        );
        let mut m = MotionStats::start(0, ticks[0].t_s - 1e-3);
        for t in ticks {
            m.accumulate(t, &limits);
        }
        m.end(None);
        m
    }

    #[test]
    fn a_combined_evaluation_is_the_loops_figures_over_all_the_parts_ticks() {
        let model = Model::puma560();
        let all = ticks(0, 1700);
        let (a, rest) = all.split_at(400);
        let (b, c) = rest.split_at(900);
        let evaluate = |ticks: &[puma_servo::MotionTick]| {
            let m = accumulated(ticks);
            let settled = test_state(m);
            Evaluation::new(
                &model,
                &m,
                &settled,
                &JointVector::from(settled.q_rad),
                None,
            )
        };
        let parts = [evaluate(a), evaluate(b), evaluate(c)];
        let combined = Evaluation::combine(&parts).unwrap();
        // The independent reference: the loop's own accumulator over every tick as one motion.
        let whole = evaluate(&all);
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (1.0 + y.abs());
        for j in 0..N_JOINTS {
            assert!(close(combined.rms_error_rad[j], whole.rms_error_rad[j]));
            assert!(close(combined.rms_torque_nm[j], whole.rms_torque_nm[j]));
            assert_eq!(combined.max_error_rad[j], whole.max_error_rad[j]);
            assert_eq!(combined.peak_torque_nm[j], whole.peak_torque_nm[j]);
            assert_eq!(
                combined.margins.velocity_fraction[j],
                whole.margins.velocity_fraction[j]
            );
            assert_eq!(
                combined.margins.torque_fraction[j],
                whole.margins.torque_fraction[j]
            );
            assert_eq!(
                combined.margins.position_rad.unwrap()[j],
                whole.margins.position_rad.unwrap()[j]
            );
        }
        assert!(close(combined.energy_j, whole.energy_j));
        assert!(close(
            combined.timing.mean_compute_us,
            whole.timing.mean_compute_us
        ));
        assert_eq!(combined.timing.ticks, 1700);
        assert_eq!(
            combined.timing.deadline_misses,
            whole.timing.deadline_misses
        );
        assert_eq!(
            combined.timing.max_lateness_us,
            whole.timing.max_lateness_us
        );
        assert_eq!(combined.timing.max_compute_us, whole.timing.max_compute_us);
        // Durations add (each part's from its start to its last tick).
        let sum: f64 = parts.iter().map(|p| p.duration_s).sum();
        assert_eq!(combined.duration_s, sum);
        assert!(close(sum, 1.7));
        assert!(combined.success && combined.reason.is_none());
        assert_eq!(combined.controller, "pd");
        assert!(Evaluation::combine(&[]).is_none());
    }

    #[test]
    fn a_combined_evaluation_fails_with_the_first_failed_part() {
        let model = Model::puma560();
        let part = |cause: Option<StopCause>, controller: &str| {
            let mut m = figures();
            m.stop_cause = cause.as_ref().map(StopCauseName::from);
            let mut settled = test_state(m);
            settled.controller = controller.into();
            Evaluation::new(
                &model,
                &m,
                &settled,
                &JointVector::from(settled.q_rad),
                None,
            )
        };
        let amp = StopCause::Fault {
            reason: puma_servo::FaultReason::AmplifierFault { joint: 2 },
        };
        let parts = [
            part(None, "pd"),
            part(Some(amp), "ct-full"),
            part(Some(StopCause::Requested), "pd"),
        ];
        let combined = Evaluation::combine(&parts).unwrap();
        assert!(!combined.success);
        assert_eq!(combined.reason.as_deref(), Some("amplifier-fault"));
        assert_eq!(combined.controller, "pd+ct-full");
        // The successful part alone is a success.
        let combined = Evaluation::combine(&parts[..1]).unwrap();
        assert!(combined.success);
        let margins_free = Evaluation::new(
            &model,
            &MotionStats::empty(),
            &test_state(MotionStats::empty()),
            &JointVector::zeros(),
            None,
        );
        let combined = Evaluation::combine(&[margins_free.clone(), margins_free]).unwrap();
        assert!(combined.margins.position_rad.is_none());
        assert_eq!(combined.rms_error_rad, [0.0; N_JOINTS]);
    }
}
