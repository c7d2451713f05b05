//! Figures of a motion, accumulated tick by tick: what the task evaluations, the network's
//! state messages and the command line report of a trajectory or a stream.

use puma_hw::N_JOINTS;
use puma_model::JointVector;
use serde::Serialize;

use crate::safety::SafetyLimits;
use crate::state::StopCause;

/// Figures of the current or last motion, accumulated tick by tick from the moment a
/// trajectory or stream is accepted until the loop holds again (so a controlled stop is
/// included). Plain data: updating it never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MotionStats {
    /// Increases with every accepted motion; 0 before the first.
    pub motion_id: u64,
    /// Whether the motion is still running (moving, streaming or stopping).
    pub active: bool,
    /// Ticks accumulated.
    pub ticks: u64,
    /// Arm time at the start (s).
    pub start_t_s: f64,
    /// Time from start to the last accumulated tick (s).
    pub duration_s: f64,
    /// Sum of squared tracking errors q_des - q (rad^2), for the RMS.
    pub sum_sq_error_rad2: [f64; N_JOINTS],
    /// Largest |q_des - q| (rad).
    pub max_error_rad: [f64; N_JOINTS],
    /// Sum of squared commanded torques (N^2 m^2), for the RMS.
    pub sum_sq_torque_nm2: [f64; N_JOINTS],
    /// Largest |tau| (N m).
    pub max_torque_nm: [f64; N_JOINTS],
    /// Mechanical work of the actuators, `int |tau . qd| dt` (J).
    pub energy_j: f64,
    /// Smallest distance of a measured angle to its soft limit (rad).
    pub min_position_margin_rad: [f64; N_JOINTS],
    /// Largest |qd| as a fraction of the velocity limit.
    pub max_velocity_fraction: [f64; N_JOINTS],
    /// Largest |tau| as a fraction of the torque limit.
    pub max_torque_fraction: [f64; N_JOINTS],
    /// Largest tick start lateness (us); 0 when not measured against the wall clock.
    pub max_lateness_us: f64,
    /// Largest tick compute time (us).
    pub max_compute_us: f64,
    /// Sum of tick compute times (us), for the mean.
    pub sum_compute_us: f64,
    /// Ticks that started later than the miss threshold.
    pub deadline_misses: u64,
    /// Why it ended early, if it did.
    pub stop_cause: Option<StopCause>,
}

impl MotionStats {
    /// No motion yet: nothing accumulated (margins infinite until the first tick).
    pub fn empty() -> Self {
        Self {
            motion_id: 0,
            active: false,
            ticks: 0,
            start_t_s: 0.0,
            duration_s: 0.0,
            sum_sq_error_rad2: [0.0; N_JOINTS],
            max_error_rad: [0.0; N_JOINTS],
            sum_sq_torque_nm2: [0.0; N_JOINTS],
            max_torque_nm: [0.0; N_JOINTS],
            energy_j: 0.0,
            min_position_margin_rad: [f64::INFINITY; N_JOINTS],
            max_velocity_fraction: [0.0; N_JOINTS],
            max_torque_fraction: [0.0; N_JOINTS],
            max_lateness_us: 0.0,
            max_compute_us: 0.0,
            sum_compute_us: 0.0,
            deadline_misses: 0,
            stop_cause: None,
        }
    }

    /// RMS tracking error per joint (rad).
    pub fn rms_error_rad(&self) -> [f64; N_JOINTS] {
        let n = self.ticks.max(1) as f64;
        self.sum_sq_error_rad2.map(|s| (s / n).sqrt())
    }

    /// RMS torque per joint (N m).
    pub fn rms_torque_nm(&self) -> [f64; N_JOINTS] {
        let n = self.ticks.max(1) as f64;
        self.sum_sq_torque_nm2.map(|s| (s / n).sqrt())
    }

    /// Mean tick compute time (us).
    pub fn mean_compute_us(&self) -> f64 {
        self.sum_compute_us / self.ticks.max(1) as f64
    }
}

/// One tick of a running motion, as [`MotionStats::accumulate`] adds it.
pub(crate) struct MotionTick<'a> {
    pub t_s: f64,
    pub dt_s: f64,
    pub q_des: &'a JointVector,
    pub q: &'a JointVector,
    pub qd: &'a JointVector,
    pub tau: &'a JointVector,
    pub lateness_us: f64,
    pub compute_us: f64,
    pub missed: bool,
}

impl MotionStats {
    /// A new motion, started at `t_s`.
    pub(crate) fn start(previous_id: u64, t_s: f64) -> Self {
        Self {
            motion_id: previous_id + 1,
            active: true,
            start_t_s: t_s,
            ..Self::empty()
        }
    }

    /// Closes the figures, with the cause if the motion ended early.
    pub(crate) fn end(&mut self, cause: Option<StopCause>) {
        self.active = false;
        self.stop_cause = cause;
    }

    /// Adds one tick.
    pub(crate) fn accumulate(&mut self, tick: &MotionTick<'_>, limits: &SafetyLimits) {
        self.ticks += 1;
        self.duration_s = tick.t_s - self.start_t_s;
        let mut power = 0.0;
        for i in 0..N_JOINTS {
            let e = tick.q_des[i] - tick.q[i];
            self.sum_sq_error_rad2[i] += e * e;
            self.max_error_rad[i] = self.max_error_rad[i].max(e.abs());
            let tau = tick.tau[i];
            self.sum_sq_torque_nm2[i] += tau * tau;
            self.max_torque_nm[i] = self.max_torque_nm[i].max(tau.abs());
            power += tau * tick.qd[i];
            let margin = (tick.q[i] - limits.lower_rad[i]).min(limits.upper_rad[i] - tick.q[i]);
            self.min_position_margin_rad[i] = self.min_position_margin_rad[i].min(margin);
            self.max_velocity_fraction[i] =
                self.max_velocity_fraction[i].max(tick.qd[i].abs() / limits.max_velocity_rad_s[i]);
            self.max_torque_fraction[i] =
                self.max_torque_fraction[i].max(tau.abs() / limits.max_torque_nm[i]);
        }
        self.energy_j += power.abs() * tick.dt_s;
        self.max_lateness_us = self.max_lateness_us.max(tick.lateness_us);
        self.max_compute_us = self.max_compute_us.max(tick.compute_us);
        self.sum_compute_us += tick.compute_us;
        if tick.missed {
            self.deadline_misses += 1;
        }
    }
}
