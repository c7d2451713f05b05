//! The loop's clock: absolute deadlines (`start + n * period`, so lateness never accumulates
//! into drift), the lateness of each tick against the wall clock, the measured period, deadline
//! skipping after a stall, and the timing statistics.

use std::time::{Duration, Instant};

use puma_hw::CycleClock;

use crate::stats::TimingStats;

pub(crate) struct TickClock {
    pub period_ns: u64,
    deadline_ns: u64,
    wall_origin: Instant,
    arm_origin_ns: u64,
    /// Whether lateness is measured against the wall clock.
    realtime: bool,
    pub stats: TimingStats,
    /// Ticks run.
    pub ticks: u64,
    /// Arm time of the last tick's inputs (ns).
    pub last_timestamp_ns: Option<u64>,
    /// The last tick's start lateness (us) and whether it was a miss.
    pub last_lateness_us: f64,
    pub last_missed: bool,
    /// The last tick's compute time (us).
    pub last_compute_us: f64,
    /// The last tick's measured period (s), 0 for a tick without inputs.
    pub last_period_s: f64,
    /// Time stamp of the last new sample (ns): a driver repeats its last sample when the
    /// card's reply is lost.
    last_sample_ns: Option<u64>,
    /// This tick's sample is new.
    sample_fresh: bool,
    /// Time between this sample and the previous new one (s).
    sample_period_s: f64,
}

impl TickClock {
    pub fn new(rate_hz: f64, realtime: bool, now_ns: u64, miss_threshold_us: f64) -> Self {
        Self {
            period_ns: (1e9 / rate_hz).round() as u64,
            deadline_ns: now_ns,
            wall_origin: Instant::now(),
            arm_origin_ns: now_ns,
            realtime,
            stats: TimingStats::new(miss_threshold_us),
            ticks: 0,
            last_timestamp_ns: None,
            last_lateness_us: 0.0,
            last_missed: false,
            last_compute_us: 0.0,
            last_period_s: 0.0,
            last_sample_ns: None,
            sample_fresh: true,
            sample_period_s: 0.0,
        }
    }

    pub fn period_s(&self) -> f64 {
        self.period_ns as f64 * 1e-9
    }

    /// Arm time of the last tick (s).
    pub fn now_s(&self) -> f64 {
        self.last_timestamp_ns.unwrap_or(0) as f64 * 1e-9
    }

    /// Records the start of a tick: its lateness (us) and whether it was a miss.
    pub fn start_tick(&mut self, arm: &impl CycleClock, tick_start: Instant) -> (f64, bool) {
        if self.ticks == 0 {
            // The first deadline is the first tick: what happened between the loop's creation
            // and its start (the thread's real-time set-up: locking and prefaulting its memory,
            // tens of ms) is no stall of the loop.
            let now_ns = arm.now_ns();
            self.deadline_ns = now_ns;
            self.arm_origin_ns = now_ns;
            self.wall_origin = tick_start;
        }
        let lateness = if self.realtime {
            let deadline = arm.wall_instant(self.deadline_ns).unwrap_or_else(|| {
                self.wall_origin + Duration::from_nanos(self.deadline_ns - self.arm_origin_ns)
            });
            if tick_start >= deadline {
                (tick_start - deadline).as_secs_f64() * 1e6
            } else {
                0.0
            }
        } else {
            0.0
        };
        let missed = self.stats.record_lateness(lateness);
        self.last_lateness_us = lateness;
        self.last_missed = missed;
        (lateness, missed)
    }

    /// The measured period up to this tick's inputs (s): the nominal one for the first tick or
    /// a clock that did not advance.
    ///
    /// A repeated sample (its time stamp that of the last new one) counts a nominal period on a
    /// virtual clock, so that the setpoint's time keeps pace, and the next new sample's period
    /// is counted from there; the measurement's own period ([`TickClock::sample_period_s`]) is
    /// between new samples.
    pub fn measure_period(&mut self, timestamp_ns: u64) -> f64 {
        self.sample_fresh = self.last_sample_ns != Some(timestamp_ns);
        let dt = match self.last_timestamp_ns {
            Some(last) if timestamp_ns > last => (timestamp_ns - last) as f64 * 1e-9,
            _ => self.period_s(),
        };
        if self.last_timestamp_ns.is_some() {
            self.stats.period.record(dt * 1e6);
        }
        if self.sample_fresh {
            self.sample_period_s = match self.last_sample_ns {
                Some(last) if timestamp_ns > last => (timestamp_ns - last) as f64 * 1e-9,
                _ => self.period_s(),
            };
            self.last_sample_ns = Some(timestamp_ns);
            self.last_timestamp_ns = Some(timestamp_ns);
        } else {
            let virtual_ns = self
                .last_timestamp_ns
                .unwrap_or(timestamp_ns)
                .max(timestamp_ns);
            self.last_timestamp_ns = Some(virtual_ns + self.period_ns);
        }
        self.last_period_s = dt;
        dt
    }

    /// Whether this tick's sample is new (not the driver's repeat of the last one).
    pub fn sample_is_fresh(&self) -> bool {
        self.sample_fresh
    }

    /// Time between this tick's sample and the previous new one (s).
    pub fn sample_period_s(&self) -> f64 {
        self.sample_period_s
    }

    /// Ends a tick: counts it and records its compute time.
    pub fn end_tick(&mut self, tick_start: Instant) {
        self.ticks += 1;
        self.last_compute_us = tick_start.elapsed().as_secs_f64() * 1e6;
        self.stats.compute.record(self.last_compute_us);
    }

    /// Waits for the next deadline.
    pub fn wait_next_tick(&mut self, arm: &mut impl CycleClock) {
        self.deadline_ns += self.period_ns;
        // After a stall of more than a period, skip the deadlines that passed (counting them as
        // misses) instead of running the ticks back to back: the controller uses the measured
        // period, and a burst of catch-up ticks helps nobody.
        if self.realtime && !arm.plant_waits_for_loop() {
            if let Some(wall) = arm.wall_instant(self.deadline_ns) {
                let now = Instant::now();
                if now > wall + Duration::from_nanos(self.period_ns) {
                    let behind = (now - wall).as_nanos() as u64 / self.period_ns;
                    self.deadline_ns += behind * self.period_ns;
                    self.stats.record_skipped(behind);
                }
            }
        }
        arm.wait_until(self.deadline_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_sample_keeps_the_setpoint_time_and_the_measurement_skips_it() {
        let mut c = TickClock::new(1000.0, false, 0, 500.0);
        assert!((c.measure_period(1_000_000) - 0.001).abs() < 1e-12);
        assert!(c.sample_is_fresh());
        // The card's reply lost: the driver repeats its sample.
        assert!((c.measure_period(1_000_000) - 0.001).abs() < 1e-12);
        assert!(!c.sample_is_fresh());
        assert!(
            (c.now_s() - 0.002).abs() < 1e-12,
            "the setpoint's time goes on"
        );
        // The next new sample, 2 ms after the last new one: 1 ms more for the setpoint (3 ms
        // in all for 3 ms of time), 2 ms for the measurement.
        let dt = c.measure_period(3_000_000);
        assert!(c.sample_is_fresh());
        assert!((dt - 0.001).abs() < 1e-12, "{dt}");
        assert!((c.sample_period_s() - 0.002).abs() < 1e-12);
        assert!((c.now_s() - 0.003).abs() < 1e-12);
    }

    /// A wall clock (as a card's driver has) that the test sets.
    struct Wall(u64);

    impl CycleClock for Wall {
        fn now_ns(&self) -> u64 {
            self.0
        }
        fn wait_until(&mut self, deadline_ns: u64) {
            self.0 = self.0.max(deadline_ns);
        }
    }

    #[test]
    fn the_time_between_the_loops_creation_and_its_first_tick_is_no_stall() {
        let mut wall = Wall(0);
        let mut c = TickClock::new(1000.0, true, wall.now_ns(), 500.0);
        // 34 ms of set-up (the thread's memory locked and prefaulted) before the first tick.
        wall.0 = 34_000_000;
        let started = Instant::now();
        let (lateness_us, missed) = c.start_tick(&wall, started);
        assert_eq!(lateness_us, 0.0);
        assert!(!missed);
        c.end_tick(started);
        c.wait_next_tick(&mut wall);
        assert_eq!(
            wall.0, 35_000_000,
            "the next deadline a period after the first tick"
        );
        assert_eq!(c.stats.consecutive_misses, 0);
        // A stall once running is one: 5 ms late.
        let (lateness_us, missed) = c.start_tick(&wall, started + Duration::from_millis(6));
        assert!((lateness_us - 5000.0).abs() < 1.0, "{lateness_us}");
        assert!(missed);
    }
}
