//! The arm's joint angles over the last second, interpolated: what a frame's exposure stamp
//! is paired with, both to expose a simulated frame (the truth) and to bring a detection to now
//! (the measurement).

use std::collections::VecDeque;

use puma_model::JointVector;

/// How far back a history reaches (s): more than a frame's latency and exposure together.
pub const HISTORY_S: f64 = 1.0;

/// Time-stamped joint angles, interpolated linearly between samples.
#[derive(Debug, Default, Clone)]
pub struct JointHistory(VecDeque<(f64, JointVector)>);

impl JointHistory {
    /// Adds a sample and forgets those older than [`HISTORY_S`] before it. A sample not newer
    /// than the newest is ignored (a state delivered twice or late).
    pub fn push(&mut self, t_s: f64, q: JointVector) {
        if !t_s.is_finite() || self.latest_s().is_some_and(|last| t_s <= last) {
            return;
        }
        self.0.push_back((t_s, q));
        while self.0.front().is_some_and(|(t, _)| *t < t_s - HISTORY_S) {
            self.0.pop_front();
        }
    }

    /// How many samples it holds.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The oldest sample's time (s).
    pub fn earliest_s(&self) -> Option<f64> {
        self.0.front().map(|(t, _)| *t)
    }

    /// The newest sample's time (s).
    pub fn latest_s(&self) -> Option<f64> {
        self.0.back().map(|(t, _)| *t)
    }

    /// The newest sample.
    pub fn latest(&self) -> Option<JointVector> {
        self.0.back().map(|(_, q)| *q)
    }

    /// The samples that cover `from_s` to `to_s` (with the one before and the one after, so
    /// that what it interpolates there is what this history does): what a frame's exposure
    /// needs, sent to a thread that renders it.
    pub fn span(&self, from_s: f64, to_s: f64) -> JointHistory {
        if self.0.is_empty() {
            return JointHistory::default();
        }
        let first = self
            .0
            .partition_point(|(t, _)| *t < from_s)
            .saturating_sub(1);
        let last = self
            .0
            .partition_point(|(t, _)| *t <= to_s)
            .min(self.0.len().saturating_sub(1));
        JointHistory(self.0.range(first..=last.max(first)).copied().collect())
    }

    /// The joint angles at `t_s`, if the history covers it.
    pub fn at(&self, t_s: f64) -> Option<JointVector> {
        let (first, last) = (self.0.front()?, self.0.back()?);
        if t_s < first.0 - 1e-9 || t_s > last.0 + 1e-9 {
            return None;
        }
        let k = self.0.partition_point(|(t, _)| *t < t_s);
        if k == 0 {
            return Some(first.1);
        }
        if k >= self.0.len() {
            return Some(last.1);
        }
        let (t0, q0) = self.0[k - 1];
        let (t1, q1) = self.0[k];
        let a = if t1 > t0 { (t_s - t0) / (t1 - t0) } else { 1.0 };
        Some(q0 + (q1 - q0) * a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_between_samples_and_refuses_outside() {
        let mut h = JointHistory::default();
        h.push(1.0, JointVector::repeat(0.0));
        h.push(1.1, JointVector::repeat(1.0));
        h.push(1.05, JointVector::repeat(9.0)); // late: ignored
        assert!((h.at(1.025).unwrap()[3] - 0.25).abs() < 1e-12);
        assert_eq!(h.at(0.99), None);
        assert_eq!(h.at(1.2), None);
        // A span interpolates as the whole does, and covers no more than it.
        h.push(1.2, JointVector::repeat(3.0));
        h.push(1.3, JointVector::repeat(4.0));
        let span = h.span(1.12, 1.18);
        assert_eq!((span.earliest_s(), span.latest_s()), (Some(1.1), Some(1.2)));
        assert_eq!(span.at(1.15), h.at(1.15));
        assert_eq!(h.span(0.5, 5.0).len(), h.len());
        assert!(JointHistory::default().span(0.0, 1.0).is_empty());
        h.push(2.5, JointVector::repeat(2.0));
        assert_eq!(h.earliest_s(), Some(2.5));
    }
}
