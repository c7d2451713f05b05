//! What happens after a fault, recorded: from the tick the supervisor finds the first violation
//! until every joint has been at rest for a while with the amplifiers off (brakes holding joints
//! 1-3, the brakeless wrist coasting to rest), or a timeout. Per joint, the stopping time and
//! the stopping distance; every kind of violation seen meanwhile. The loop keeps reading and
//! logging all along, so nothing of an incident is missing from the log.

use puma_hw::N_JOINTS;
use puma_model::JointVector;
use serde::{Deserialize, Deserializer, Serialize};

use crate::safety::{FaultReason, ViolationSet};
use crate::state::ServoState;

/// A fault and its course: the record a lab needs after an incident. Plain data, the same from
/// the loop to the network.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// The cause: the first violation found.
    pub reason: FaultReason,
    /// Arm time when it was found (s).
    pub t_s: f64,
    /// The state the loop was in then.
    pub state_before: StateName,
    /// Every kind of violation found from then until the record closed, the cause included.
    pub violations: ViolationSet,
    /// Measured joint angles when it was found (rad).
    pub q_at_fault_rad: [f64; N_JOINTS],
    /// Measured joint velocities when it was found (rad/s).
    pub qd_at_fault_rad_s: [f64; N_JOINTS],
    /// Per joint, the time from the fault until the joint last moved faster than the rest
    /// speed (s).
    pub stopping_time_s: [f64; N_JOINTS],
    /// Per joint, the largest distance from where it was at the fault (rad).
    pub stopping_distance_rad: [f64; N_JOINTS],
    /// Largest measured speed after the fault (rad/s).
    pub max_speed_after_rad_s: [f64; N_JOINTS],
    /// Every joint was at rest, amplifiers off, for the configured time: the record is complete.
    pub at_rest: bool,
    /// The watch ended without the arm coming to rest within the timeout.
    pub timed_out: bool,
}

/// A state's name, one of [`ServoState::NAMES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct StateName(pub &'static str);

impl<'de> Deserialize<'de> for StateName {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        ServoState::NAMES
            .iter()
            .find(|n| **n == name)
            .map(|n| StateName(n))
            .ok_or_else(|| serde::de::Error::custom(format!("unknown state {name:?}")))
    }
}

impl FaultRecord {
    /// Whether the watch is over (at rest, or timed out).
    pub fn closed(&self) -> bool {
        self.at_rest || self.timed_out
    }
}

/// Watches the arm after a fault until it is at rest.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Aftermath {
    record: Option<FaultRecord>,
    /// Since when every joint has been at rest with the amplifiers off (s).
    resting_since_s: Option<f64>,
    rest_s: f64,
    timeout_s: f64,
    rest_speed_rad_s: f64,
}

impl Aftermath {
    pub fn new(rest_s: f64, timeout_s: f64, rest_speed_rad_s: f64) -> Self {
        Self {
            record: None,
            resting_since_s: None,
            rest_s,
            timeout_s,
            rest_speed_rad_s,
        }
    }

    /// The current or last fault's record.
    pub fn record(&self) -> Option<&FaultRecord> {
        self.record.as_ref()
    }

    /// Whether a fault's watch is running.
    pub fn watching(&self) -> bool {
        self.record.is_some_and(|r| !r.closed())
    }

    /// A new fault was found (its cause first): starts a record unless one is open.
    pub fn begin(
        &mut self,
        reason: FaultReason,
        t_s: f64,
        state_before: &'static str,
        q: &JointVector,
        qd: &JointVector,
    ) {
        if self.watching() {
            return;
        }
        let mut violations = ViolationSet::EMPTY;
        violations.insert(&reason);
        self.record = Some(FaultRecord {
            reason,
            t_s,
            state_before: StateName(state_before),
            violations,
            q_at_fault_rad: (*q).into(),
            qd_at_fault_rad_s: (*qd).into(),
            stopping_time_s: [0.0; N_JOINTS],
            stopping_distance_rad: [0.0; N_JOINTS],
            max_speed_after_rad_s: qd.abs().into(),
            at_rest: false,
            timed_out: false,
        });
        self.resting_since_s = None;
    }

    /// One tick after the fault: the measured state, whether the amplifiers are on, and the
    /// violations found this tick.
    pub fn update(
        &mut self,
        t_s: f64,
        q: &JointVector,
        qd: &JointVector,
        driving: bool,
        violations: ViolationSet,
    ) {
        let Some(r) = self.record.as_mut().filter(|r| !r.closed()) else {
            return;
        };
        r.violations = r.violations.union(violations);
        let mut all_at_rest = !driving;
        for i in 0..N_JOINTS {
            let speed = qd[i].abs();
            r.max_speed_after_rad_s[i] = r.max_speed_after_rad_s[i].max(speed);
            r.stopping_distance_rad[i] =
                r.stopping_distance_rad[i].max((q[i] - r.q_at_fault_rad[i]).abs());
            // A NaN speed is not rest.
            if speed.is_nan() || speed > self.rest_speed_rad_s {
                r.stopping_time_s[i] = t_s - r.t_s;
                all_at_rest = false;
            }
        }
        if all_at_rest {
            let since = *self.resting_since_s.get_or_insert(t_s);
            if t_s - since >= self.rest_s {
                r.at_rest = true;
            }
        } else {
            self.resting_since_s = None;
        }
        if !r.at_rest && t_s - r.t_s > self.timeout_s {
            r.timed_out = true;
        }
    }

    /// A reset: the record stays readable; the next fault starts a new one.
    pub fn close_for_reset(&mut self) {
        if let Some(r) = self.record.as_mut() {
            if !r.closed() {
                r.timed_out = !r.at_rest;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_stopping_time_and_distance_until_rest() {
        let mut a = Aftermath::new(0.5, 10.0, 0.01);
        let q0 = JointVector::zeros();
        let mut qd = JointVector::zeros();
        qd[1] = 1.0;
        a.begin(FaultReason::ArmPowerLost, 1.0, "moving", &q0, &qd);
        // Joint 2 decelerates uniformly at 2 rad/s^2 for 0.5 s: 0.25 rad.
        let dt = 1e-3;
        let mut q = q0;
        let mut t = 1.0;
        while a.watching() {
            t += dt;
            qd[1] = (qd[1] - 2.0 * dt).max(0.0);
            q[1] += qd[1] * dt;
            a.update(t, &q, &qd, false, ViolationSet::EMPTY);
            assert!(t < 3.0, "never at rest");
        }
        let r = a.record().unwrap();
        assert!(r.at_rest && !r.timed_out);
        // Below 0.01 rad/s 5 ms before the end of the deceleration.
        assert!(
            (r.stopping_time_s[1] - 0.495).abs() < 2e-3,
            "{}",
            r.stopping_time_s[1]
        );
        assert!((r.stopping_distance_rad[1] - 0.25).abs() < 2e-3);
        assert_eq!(r.stopping_time_s[0], 0.0);
        // Closed 0.5 s after the last motion.
        assert!((t - (1.0 + 0.495 + 0.5)).abs() < 3e-3, "{t}");
    }

    #[test]
    fn the_record_goes_over_the_wire_and_comes_back_the_same() {
        let mut a = Aftermath::new(0.5, 10.0, 0.01);
        let q = JointVector::new(0.1, 0.2, 0.3, 0.4, 0.5, 0.6);
        let reason = FaultReason::Collision {
            joint: 2,
            torque_nm: 31.5,
            threshold_nm: 24.0,
        };
        a.begin(reason, 4.5, "moving", &q, &q);
        let mut also = ViolationSet::EMPTY;
        also.insert(&FaultReason::FollowingError {
            joint: 2,
            value_rad: 0.2,
            limit_rad: 0.15,
        });
        // Times exactly representable, so the text gives them back to the bit.
        a.update(4.75, &q, &q, false, also);
        let record = *a.record().unwrap();
        let text = serde_json::to_string(&record).unwrap();
        assert!(
            text.contains(r#""violations":["following-error","collision"]"#),
            "{text}"
        );
        let back: FaultRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(back, record);
        let bad = text.replace("\"moving\"", "\"flying\"");
        assert!(serde_json::from_str::<FaultRecord>(&bad).is_err());
    }

    #[test]
    fn never_at_rest_while_driven_and_times_out() {
        let mut a = Aftermath::new(0.5, 2.0, 0.01);
        let z = JointVector::zeros();
        a.begin(FaultReason::IoFailure, 0.0, "holding", &z, &z);
        let mut t = 0.0;
        while a.watching() {
            t += 0.01;
            a.update(t, &z, &z, true, ViolationSet::EMPTY);
        }
        assert!(a.record().unwrap().timed_out);
        assert!(t > 2.0 && t < 2.05);
    }
}
