//! Contact as the loop watches it: the guard that ends a move when the tool touches something
//! ([`ContactGuard`]), and the figures of the current or last contact phase ([`ContactStats`]):
//! a guarded move from its start (its impact peak, where contact was made), or a
//! force-controlled phase from its force target or from the motion that started under it (the
//! force error, the time in and out of contact, the position error in the motion directions).
//!
//! Both are tick-rate work: a guard checked every 20 ms by a task over the network would let a
//! 20 mm/s approach press 0.4 mm further into a surface (8 N more on the rubber pad, 80 N on a
//! hard one) before it stopped; the loop stops it within one sensor sample. A loss of contact
//! during a force-controlled phase is an event the figures count and the tick log marks (its
//! `in_contact` column), not a fault: the arm keeps regulating and usually touches again.

use nalgebra::{UnitQuaternion, Vector3};
use puma_control::ForceTarget;
use puma_model::{JointVector, Model, Wrench, N_JOINTS};
use serde::{Deserialize, Serialize};

/// Force along the pressing direction above which the tool is in contact (N): ten times the
/// simulated wrist sensor's noise on Fz (`puma_sim::WrenchSensorSimConfig::reference`), so
/// noise alone never counts as contact, and a fifth of the usual 10 N set-point.
pub const CONTACT_THRESHOLD_N: f64 = 1.0;

/// Time constant of the low-pass on the normal force that decides contact (s): one sample's
/// spike (the wrist's stick-slip shakes the tool, about 1 N for a tick on the simulated arm)
/// moves it a fifth of the way, a contact's steady force passes within a few milliseconds.
pub const CONTACT_FILTER_S: f64 = 0.005;

/// Consecutive ticks the force must stay at a guard's threshold to trip it: two, so one
/// sample's spike does not end an approach, at the cost of one more millisecond of pressing
/// (0.02 mm at 20 mm/s).
pub const GUARD_TICKS: u32 = 2;

/// The condition that ends a guarded move: the force the tool applies to the world along
/// `direction` (base axes, usually the direction of the approach) reaching `threshold_n`.
/// When it trips, the loop holds the arm where it is measured that tick (the setpoint jumps to
/// the measurement, so the position loop stops pushing) and the motion ends with the cause
/// `contact`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactGuard {
    /// Unit vector in base axes.
    pub direction: [f64; 3],
    /// Force along it that ends the move (N, > 0).
    pub threshold_n: f64,
}

impl ContactGuard {
    /// A guard along `direction` (normalised here) at `threshold_n`; `None` if the direction
    /// is zero or not finite or the threshold not a finite positive force.
    pub fn new(direction: [f64; 3], threshold_n: f64) -> Option<Self> {
        let d = Vector3::from(direction);
        let norm = d.norm();
        let ok = norm.is_finite() && norm > 1e-9 && threshold_n.is_finite() && threshold_n > 0.0;
        ok.then(|| Self {
            direction: (d / norm).into(),
            threshold_n,
        })
    }

    /// Whether every number is valid (a command may come from anywhere).
    pub fn is_valid(&self) -> bool {
        let norm = Vector3::from(self.direction).norm();
        norm.is_finite()
            && (norm - 1.0).abs() < 1e-6
            && self.threshold_n.is_finite()
            && self.threshold_n > 0.0
    }

    /// The force the tool applies along the guard's direction (N).
    pub fn force_along(&self, applied: &Wrench) -> f64 {
        applied.force_n.dot(&Vector3::from(self.direction))
    }
}

/// What a contact phase is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ContactPhaseKind {
    /// No phase yet.
    #[default]
    None,
    /// A guarded move, from its start to the next phase.
    Guarded,
    /// A force-controlled phase: the force target set, or a motion started under one.
    ForceControlled,
}

/// The figures of the current or last contact phase, accumulated by the loop every tick it
/// drives the arm. Plain data: updating it never allocates.
///
/// "Normal force" is the force the tool applies along the phase's pressing direction: the
/// guard's direction, or the direction of the target's force in its force-controlled axes.
/// The force error is the norm of the target's force less the measured one over the
/// force-controlled translation axes of the task frame (moments are not counted); the
/// position error is the norm of the tool centre point's error (desired less measured, from
/// the forward kinematics of both) over the translation axes that stay position-controlled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct ContactStats {
    /// Increases with every phase; 0 before the first.
    pub phase_id: u64,
    /// What the phase is.
    pub kind: ContactPhaseKind,
    /// Still accumulating.
    pub active: bool,
    /// Arm time at the start (s).
    pub start_t_s: f64,
    /// Time from the start to the last tick accumulated (s).
    pub duration_s: f64,
    /// Ticks accumulated.
    pub ticks: u64,
    /// The set-point of the normal force (N; 0 for a guarded move).
    pub set_point_n: f64,
    /// The normal force of the last tick (N; 0 without a usable sample).
    pub normal_force_n: f64,
    /// The normal force low-passed over [`CONTACT_FILTER_S`] (N): what decides contact.
    pub normal_force_filtered_n: f64,
    /// Whether the last tick was in contact (the filtered normal force at or above
    /// [`CONTACT_THRESHOLD_N`]).
    pub in_contact: bool,
    /// Arm time of the first tick in contact (s).
    pub contact_t_s: Option<f64>,
    /// The tool centre point (base frame, m) at the first tick in contact; for a guarded move
    /// the tick the guard tripped.
    pub contact_point_m: Option<[f64; 3]>,
    /// Largest normal force (N): after a guarded move's contact, its impact peak.
    pub peak_force_n: f64,
    /// RMS force error (N) over the ticks since the phase started.
    pub force_rms_error_n: f64,
    /// Largest force error (N).
    pub force_max_error_n: f64,
    /// Time in contact (s).
    pub in_contact_s: f64,
    /// Time out of contact after the first contact (s).
    pub contact_lost_s: f64,
    /// Times contact was lost after it was made.
    pub contact_losses: u64,
    /// RMS position error in the motion directions (m).
    pub position_rms_error_m: f64,
    /// Largest position error in the motion directions (m).
    pub position_max_error_m: f64,
    /// Largest |tau| per joint (N m).
    pub peak_torque_nm: [f64; N_JOINTS],
}

/// How a phase presses: the guard, or the force target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Pressing {
    Guard(ContactGuard),
    Target(ForceTarget),
}

/// One tick as a contact phase takes it.
pub(crate) struct ContactTick<'a> {
    pub t_s: f64,
    pub dt_s: f64,
    pub q: &'a JointVector,
    pub q_des: &'a JointVector,
    pub tau_nm: &'a JointVector,
    /// The wrench the tool applies to the world; `None` without a usable sample.
    pub applied: Option<Wrench>,
}

/// The target's force axes (translations) and the unit direction of its force in them, in
/// task axes.
fn target_directions(target: &ForceTarget) -> ([bool; 3], Vector3<f64>) {
    let axes = [
        target.force_axes[0],
        target.force_axes[1],
        target.force_axes[2],
    ];
    let mut f = target.wrench.force_n;
    for k in 0..3 {
        if !axes[k] {
            f[k] = 0.0;
        }
    }
    let norm = f.norm();
    let direction = if norm > 1e-9 {
        f / norm
    } else {
        Vector3::zeros()
    };
    (axes, direction)
}

impl ContactStats {
    /// A new phase after the one numbered `previous_id`.
    pub(crate) fn start(
        previous_id: u64,
        kind: ContactPhaseKind,
        pressing: &Pressing,
        t_s: f64,
    ) -> Self {
        let set_point_n = match pressing {
            Pressing::Guard(_) => 0.0,
            Pressing::Target(target) => {
                let (_, direction) = target_directions(target);
                target.wrench.force_n.dot(&direction)
            }
        };
        Self {
            phase_id: previous_id + 1,
            kind,
            active: true,
            start_t_s: t_s,
            set_point_n,
            ..Self::default()
        }
    }

    /// Adds one tick of the phase pressing as `pressing`.
    pub(crate) fn accumulate(&mut self, tick: &ContactTick, pressing: &Pressing, model: &Model) {
        self.ticks += 1;
        let n = self.ticks as f64;
        self.duration_s = tick.t_s - self.start_t_s;
        let here = model.fk(tick.q).translation.vector;
        let wanted = model.fk(tick.q_des).translation.vector;
        let (base_from_task, position_axes, normal_force, force_error) = match pressing {
            Pressing::Guard(guard) => {
                let normal = tick.applied.map_or(0.0, |w| guard.force_along(&w));
                (UnitQuaternion::identity(), [true; 3], normal, 0.0)
            }
            Pressing::Target(target) => {
                let (axes, direction) = target_directions(target);
                let r_inv = target.base_from_task.inverse();
                let measured = tick.applied.map_or(Vector3::zeros(), |w| r_inv * w.force_n);
                let mut error = Vector3::zeros();
                for k in 0..3 {
                    if axes[k] {
                        error[k] = target.wrench.force_n[k] - measured[k];
                    }
                }
                (
                    target.base_from_task,
                    [!axes[0], !axes[1], !axes[2]],
                    measured.dot(&direction),
                    error.norm(),
                )
            }
        };
        let error_task = base_from_task.inverse() * (wanted - here);
        let mut position_error = 0.0f64;
        for k in 0..3 {
            if position_axes[k] {
                position_error += error_task[k] * error_task[k];
            }
        }
        let position_error = position_error.sqrt();
        self.position_rms_error_m = running_rms(self.position_rms_error_m, position_error, n);
        self.position_max_error_m = self.position_max_error_m.max(position_error);
        if matches!(pressing, Pressing::Target(_)) {
            self.force_rms_error_n = running_rms(self.force_rms_error_n, force_error, n);
            self.force_max_error_n = self.force_max_error_n.max(force_error);
        }

        let was_in_contact = self.in_contact;
        self.normal_force_n = normal_force;
        let alpha = if self.ticks == 1 {
            1.0
        } else {
            tick.dt_s / (CONTACT_FILTER_S + tick.dt_s)
        };
        self.normal_force_filtered_n += alpha * (normal_force - self.normal_force_filtered_n);
        self.in_contact = self.normal_force_filtered_n >= CONTACT_THRESHOLD_N;
        self.peak_force_n = self.peak_force_n.max(normal_force);
        if self.in_contact {
            self.in_contact_s += tick.dt_s;
            if self.contact_t_s.is_none() {
                self.contact_t_s = Some(tick.t_s);
                self.contact_point_m = Some(here.into());
            }
        } else if self.contact_t_s.is_some() {
            self.contact_lost_s += tick.dt_s;
            if was_in_contact {
                self.contact_losses += 1;
            }
        }
        for i in 0..N_JOINTS {
            self.peak_torque_nm[i] = self.peak_torque_nm[i].max(tick.tau_nm[i].abs());
        }
    }

    /// Closes the figures.
    pub(crate) fn end(&mut self) {
        self.active = false;
    }
}

/// The running RMS after the `n`-th value `x`, as [`crate::figures`] keeps its own.
fn running_rms(rms: f64, x: f64, n: f64) -> f64 {
    (rms * rms + (x * x - rms * rms) / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick<'a>(
        t_s: f64,
        q: &'a JointVector,
        q_des: &'a JointVector,
        tau: &'a JointVector,
        applied_z_n: Option<f64>,
    ) -> ContactTick<'a> {
        ContactTick {
            t_s,
            dt_s: 0.001,
            q,
            q_des,
            tau_nm: tau,
            applied: applied_z_n.map(|f| Wrench {
                force_n: Vector3::new(0.3, -0.2, f),
                torque_nm: Vector3::zeros(),
            }),
        }
    }

    #[test]
    fn a_guard_trips_along_its_direction_only() {
        let guard = ContactGuard::new([0.0, 0.0, -2.0], 2.0).unwrap();
        assert!(guard.is_valid());
        let down = |f: f64| Wrench {
            force_n: Vector3::new(5.0, 0.0, -f),
            torque_nm: Vector3::zeros(),
        };
        assert!((guard.force_along(&down(2.5)) - 2.5).abs() < 1e-12);
        assert!(
            guard.force_along(&down(-3.0)) < 0.0,
            "a pull is not contact"
        );
        assert!(ContactGuard::new([0.0; 3], 2.0).is_none());
        assert!(ContactGuard::new([0.0, 0.0, 1.0], 0.0).is_none());
        assert!(ContactGuard::new([f64::NAN, 0.0, 1.0], 1.0).is_none());
        let bad = ContactGuard {
            direction: [0.0, 0.0, 2.0],
            threshold_n: 1.0,
        };
        assert!(!bad.is_valid());
    }

    /// Figures over chosen ticks against the same sums done by hand: a press at 10 N whose
    /// measured force is 10 N for 20 ticks, 0 for 20 (contact lost once the 5 ms low-pass has
    /// fallen below 1 N: 10 (5/6)^k < 1 from the 13th tick), 10 N for 20 again.
    #[test]
    fn force_figures_are_the_sums_of_the_ticks() {
        let model = Model::puma560();
        let target = ForceTarget::press_down(10.0);
        let pressing = Pressing::Target(target);
        let mut s = ContactStats::start(3, ContactPhaseKind::ForceControlled, &pressing, 1.0);
        assert_eq!(s.phase_id, 4);
        assert!((s.set_point_n - 10.0).abs() < 1e-12);
        let q_des = JointVector::new(0.1, -0.6, 0.7, 0.0, 0.5, 0.0);
        // The measured pose 1 mrad off on joint 1 alone: a horizontal error of r * 1e-3.
        let q = q_des + JointVector::new(1e-3, 0.0, 0.0, 0.0, 0.0, 0.0);
        let tau = JointVector::new(1.0, -50.0, 20.0, 0.5, -0.3, 0.1);
        let forces: Vec<f64> = (0..60)
            .map(|k| if (20..40).contains(&k) { 0.0 } else { 10.0 })
            .collect();
        let mut peak_seen = 0.0f64;
        for (k, f) in forces.iter().enumerate() {
            s.accumulate(
                &tick(1.001 + 0.001 * k as f64, &q, &q_des, &tau, Some(-f)),
                &pressing,
                &model,
            );
            peak_seen = peak_seen.max(*f);
            if k == 31 {
                assert!(s.in_contact, "12 ticks at 0 N: still above 1 N filtered");
            }
            if k == 32 {
                assert!(!s.in_contact, "13 ticks at 0 N: 10 (5/6)^13 = 0.93 N");
            }
        }
        // The error is 10 N over the 20 ticks at 0 N.
        let rms = (20.0 * 100.0 / 60.0f64).sqrt();
        assert!((s.force_rms_error_n - rms).abs() < 1e-9, "{s:?}");
        assert!((s.force_max_error_n - 10.0).abs() < 1e-12);
        assert!((s.peak_force_n - peak_seen).abs() < 1e-12);
        assert!((s.normal_force_n - 10.0).abs() < 1e-12 && s.in_contact);
        // Lost for 8 ticks (the 13th to the 20th at 0 N), once; in contact the other 52.
        assert!((s.in_contact_s - 0.052).abs() < 1e-12, "{s:?}");
        assert!((s.contact_lost_s - 0.008).abs() < 1e-12, "{s:?}");
        assert_eq!(s.contact_losses, 1);
        assert!((s.contact_t_s.unwrap() - 1.001).abs() < 1e-12);
        assert_eq!(s.ticks, 60);
        assert!((s.duration_s - 0.060).abs() < 1e-12);
        // The position error is horizontal (x, y position-controlled, z pressed).
        let a = model.fk(&q).translation.vector;
        let b = model.fk(&q_des).translation.vector;
        let horizontal = ((b - a).x.powi(2) + (b - a).y.powi(2)).sqrt();
        assert!(horizontal > 1e-4);
        assert!((s.position_rms_error_m - horizontal).abs() < 1e-12, "{s:?}");
        assert!((s.position_max_error_m - horizontal).abs() < 1e-12);
        assert_eq!(s.peak_torque_nm, [1.0, 50.0, 20.0, 0.5, 0.3, 0.1]);
    }

    #[test]
    fn a_guarded_phase_records_where_contact_was_made_and_the_impact_peak() {
        let model = Model::puma560();
        let guard = ContactGuard::new([0.0, 0.0, -1.0], 2.0).unwrap();
        let pressing = Pressing::Guard(guard);
        let mut s = ContactStats::start(0, ContactPhaseKind::Guarded, &pressing, 0.0);
        let q = JointVector::new(0.0, -0.5, 0.5, 0.0, 0.4, 0.0);
        let tau = JointVector::zeros();
        for (k, f) in [None, Some(0.2), Some(1.5), Some(6.0), Some(3.0)]
            .into_iter()
            .enumerate()
        {
            s.accumulate(
                &tick(0.001 * (k + 1) as f64, &q, &q, &tau, f.map(|f: f64| -f)),
                &pressing,
                &model,
            );
        }
        // Filtered: 0, 0.03, 0.28, 1.23 N: contact from the fourth tick.
        assert!((s.contact_t_s.unwrap() - 0.004).abs() < 1e-12, "{s:?}");
        let p: [f64; 3] = model.fk(&q).translation.vector.into();
        assert_eq!(s.contact_point_m, Some(p));
        assert!((s.peak_force_n - 6.0).abs() < 1e-12);
        assert_eq!(s.force_rms_error_n, 0.0);
        assert_eq!(s.contact_losses, 0);
        assert_eq!(s.position_max_error_m, 0.0);
    }
}
