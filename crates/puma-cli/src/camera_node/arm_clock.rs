//! The arm's clock as a node on another process or machine reads it: the arm stamps every
//! sample it sends (`t_s`), and the samples arrive late by the transport and the publication
//! period. The smallest delay seen lately is the best estimate of the clocks' offset (the
//! sample that arrived quickest waited least), so the arm's time now is the node's monotonic
//! time minus that offset: the node acts on the arm's time itself rather than on the newest
//! sample's, which lags by up to a publication period (10 ms at the default 100 Hz state).

use std::collections::VecDeque;
use std::time::Instant;

/// How long an offset counts towards the minimum (s): long enough to hold many samples at any
/// state rate the control node serves, short enough to follow a clock that drifts.
const WINDOW_S: f64 = 2.0;

/// An estimate of the arm's clock from its stamped samples.
#[derive(Debug, Clone)]
pub struct ArmClock {
    origin: Instant,
    /// `(local_s, offset_s)` of the samples of the last `WINDOW_S`, offsets increasing from the
    /// front (a monotonic queue: the front is the window's minimum).
    offsets: VecDeque<(f64, f64)>,
    latest_sample_s: Option<f64>,
}

impl Default for ArmClock {
    fn default() -> Self {
        Self {
            origin: Instant::now(),
            offsets: VecDeque::new(),
            latest_sample_s: None,
        }
    }
}

impl ArmClock {
    /// A sample stamped `t_s` on the arm's clock arrived now.
    pub fn sample(&mut self, t_s: f64) {
        self.sample_at(t_s, self.origin.elapsed().as_secs_f64());
    }

    /// A sample stamped `t_s` arrived at `local_s` (s since this clock was made).
    fn sample_at(&mut self, t_s: f64, local_s: f64) {
        if !t_s.is_finite() {
            return;
        }
        let offset_s = local_s - t_s;
        while self.offsets.back().is_some_and(|&(_, o)| o >= offset_s) {
            self.offsets.pop_back();
        }
        self.offsets.push_back((local_s, offset_s));
        while self
            .offsets
            .front()
            .is_some_and(|&(at, _)| local_s - at > WINDOW_S)
            && self.offsets.len() > 1
        {
            self.offsets.pop_front();
        }
        self.latest_sample_s = Some(self.latest_sample_s.map_or(t_s, |l| l.max(t_s)));
    }

    /// The arm's time now (s), `None` before the first sample. Never earlier than the newest
    /// sample.
    pub fn now_s(&self) -> Option<f64> {
        self.now_at(self.origin.elapsed().as_secs_f64())
    }

    fn now_at(&self, local_s: f64) -> Option<f64> {
        let latest = self.latest_sample_s?;
        let offset = self.offsets.front()?.1;
        Some((local_s - offset).max(latest))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quickest_sample_sets_the_offset() {
        let mut clock = ArmClock::default();
        assert_eq!(clock.now_at(0.0), None);
        // The arm's clock runs 100 s ahead of the node's; samples every 10 ms arrive 3 to 9 ms
        // late.
        for (k, delay) in [0.006, 0.003, 0.009, 0.005].iter().enumerate() {
            let t = 100.0 + 0.01 * k as f64;
            clock.sample_at(t, t - 100.0 + delay);
        }
        // The quickest arrived 3 ms late: the arm's time is read 3 ms behind, not the 9 ms of
        // the newest sample's lag nor the period since.
        let now = clock.now_at(0.05).unwrap();
        assert!((now - 100.047).abs() < 1e-12, "{now}");
    }

    #[test]
    fn an_old_minimum_leaves_the_window_and_the_clock_never_goes_before_a_sample() {
        let mut clock = ArmClock::default();
        clock.sample_at(10.0, 0.0); // arrived at once: offset -10
        for k in 1..=300 {
            // Then every sample 5 ms late.
            let t = 10.0 + 0.01 * k as f64;
            clock.sample_at(t, 0.01 * k as f64 + 0.005);
        }
        // 3 s on, the instant arrival is out of the window: the offset is the 5 ms delay.
        let now = clock.now_at(3.005).unwrap();
        assert!((now - 13.0).abs() < 1e-9, "{now}");
        // A sample stamped ahead of the estimate (a clock that jumped) holds it up.
        clock.sample_at(20.0, 3.006);
        assert!(clock.now_at(3.006).unwrap() >= 20.0);
        // Non-finite stamps are ignored.
        clock.sample_at(f64::NAN, 3.007);
        assert!(clock.now_at(3.007).unwrap().is_finite());
    }
}
