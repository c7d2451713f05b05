//! Extending the cards' finite-width counters to 64 bits, every tick, so that position is never
//! lost when they wrap; and rejecting physically impossible jumps as a sensor fault.

use crate::io::N_JOINTS;
use crate::HwFault;

/// One wrapping counter extended to 64 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CounterExtender {
    bits: u32,
    last_raw: u32,
    extended: i64,
}

impl CounterExtender {
    /// Starts at the counter's current raw value, which becomes extended count `raw`
    /// (sign-extended so a counter that powers up at zero stays near zero).
    pub fn new(bits: u32, raw: u32) -> Self {
        let mask = Self::mask_of(bits);
        let raw = raw & mask;
        Self {
            bits,
            last_raw: raw,
            extended: Self::sign_extend(bits, raw),
        }
    }

    fn mask_of(bits: u32) -> u32 {
        if bits >= 32 {
            u32::MAX
        } else {
            (1u32 << bits) - 1
        }
    }

    fn sign_extend(bits: u32, raw: u32) -> i64 {
        let shift = 64 - bits;
        ((raw as i64) << shift) >> shift
    }

    /// The signed change from the last raw value, assuming it is less than half the counter
    /// range (the only interpretation a wrapping counter allows).
    #[inline]
    pub fn delta(&self, raw: u32) -> i64 {
        let mask = Self::mask_of(self.bits);
        Self::sign_extend(self.bits, raw.wrapping_sub(self.last_raw) & mask)
    }

    /// Accepts a new raw value; returns the signed change.
    #[inline]
    pub fn update(&mut self, raw: u32) -> i64 {
        let d = self.delta(raw);
        self.last_raw = raw & Self::mask_of(self.bits);
        self.extended += d;
        d
    }

    /// Takes `raw` as the counter's new value without changing the extended count (the change
    /// since the last value is discarded).
    #[inline]
    pub fn rebase(&mut self, raw: u32) {
        self.last_raw = raw & Self::mask_of(self.bits);
    }

    /// The 64-bit count.
    #[inline]
    pub fn extended(&self) -> i64 {
        self.extended
    }

    /// The extended count a raw latch value (taken at most half a counter range away from the
    /// current position) corresponds to.
    #[inline]
    pub fn extend_nearby(&self, raw: u32) -> i64 {
        self.extended + self.delta(raw)
    }
}

/// The six counters, with the per-tick plausibility check.
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderBank {
    counters: [CounterExtender; N_JOINTS],
    /// Largest plausible change per tick (counts): maximum speed times the tick period, with
    /// margin.
    max_delta_counts: [i64; N_JOINTS],
}

impl EncoderBank {
    /// Starts from the current raw values. `max_velocity_rad_s`, `counts_per_joint_rad` and the
    /// nominal `period_s` set the jump threshold: twice the counts the joint can move at its
    /// maximum speed in two periods (a late tick), plus two counts of quantisation.
    pub fn new(
        bits: u32,
        raw: &[u32; N_JOINTS],
        max_velocity_rad_s: &[f64; N_JOINTS],
        counts_per_joint_rad: &[f64; N_JOINTS],
        period_s: f64,
    ) -> Self {
        let mut max_delta_counts = [0; N_JOINTS];
        for i in 0..N_JOINTS {
            let per_tick = max_velocity_rad_s[i] * counts_per_joint_rad[i].abs() * 2.0 * period_s;
            max_delta_counts[i] = (2.0 * per_tick).ceil() as i64 + 2;
        }
        Self {
            counters: raw.map(|r| CounterExtender::new(bits, r)),
            max_delta_counts,
        }
    }

    /// Largest plausible per-tick change (counts) of each joint.
    pub fn max_delta_counts(&self) -> &[i64; N_JOINTS] {
        &self.max_delta_counts
    }

    /// Scales the jump threshold for a tick that came `elapsed_periods` periods after the last
    /// one (a late tick legitimately moves further).
    fn threshold(&self, joint: usize, elapsed_periods: f64) -> i64 {
        let scale = elapsed_periods.max(1.0);
        ((self.max_delta_counts[joint] - 2) as f64 * scale).ceil() as i64 + 2
    }

    /// Accepts new raw values. A change beyond the plausible maximum is a sensor fault; the
    /// counter is then not advanced (the last good position is kept).
    pub fn update(
        &mut self,
        raw: &[u32; N_JOINTS],
        elapsed_periods: f64,
    ) -> Result<[i64; N_JOINTS], HwFault> {
        for i in 0..N_JOINTS {
            let d = self.counters[i].delta(raw[i]);
            let limit = self.threshold(i, elapsed_periods);
            if d.abs() > limit {
                return Err(HwFault::EncoderJump {
                    joint: i + 1,
                    delta_counts: d,
                    limit_counts: limit,
                });
            }
        }
        for i in 0..N_JOINTS {
            self.counters[i].update(raw[i]);
        }
        Ok(self.extended())
    }

    /// Accepts new raw values whatever they are, and reports the first implausible change. A
    /// counter that jumped keeps its last good extended count and continues from the new raw
    /// value: the jump itself is discarded, so motion after the fault is still measured (what
    /// the supervisor needs to see the arm come to rest), while the absolute position of that
    /// joint is no longer to be trusted (the fault says so and costs the calibration).
    pub fn update_rebasing(
        &mut self,
        raw: &[u32; N_JOINTS],
        elapsed_periods: f64,
    ) -> ([i64; N_JOINTS], Option<HwFault>) {
        let mut fault = None;
        for i in 0..N_JOINTS {
            let d = self.counters[i].delta(raw[i]);
            let limit = self.threshold(i, elapsed_periods);
            if d.abs() > limit {
                fault.get_or_insert(HwFault::EncoderJump {
                    joint: i + 1,
                    delta_counts: d,
                    limit_counts: limit,
                });
                self.counters[i].rebase(raw[i]);
            } else {
                self.counters[i].update(raw[i]);
            }
        }
        (self.extended(), fault)
    }

    /// The 64-bit counts.
    pub fn extended(&self) -> [i64; N_JOINTS] {
        let mut out = [0; N_JOINTS];
        for i in 0..N_JOINTS {
            out[i] = self.counters[i].extended();
        }
        out
    }

    /// The counter of one joint.
    pub fn counter(&self, joint: usize) -> &CounterExtender {
        &self.counters[joint]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_jump_is_reported_and_discarded_and_counting_goes_on() {
        let mut bank = EncoderBank::new(
            16,
            &[100; N_JOINTS],
            &[1.0; N_JOINTS],
            &[10_000.0; N_JOINTS],
            1e-3,
        );
        let mut raw = [100u32; N_JOINTS];
        raw[2] += 5000;
        let (ext, fault) = bank.update_rebasing(&raw, 1.0);
        assert!(matches!(
            fault,
            Some(HwFault::EncoderJump {
                joint: 3,
                delta_counts: 5000,
                ..
            })
        ));
        assert_eq!(ext[2], 100);
        raw[2] += 7;
        raw[0] += 3;
        let (ext, fault) = bank.update_rebasing(&raw, 1.0);
        assert_eq!(fault, None);
        assert_eq!(ext[2], 107);
        assert_eq!(ext[0], 103);
    }

    #[test]
    fn wraps_forwards_and_backwards() {
        let mut c = CounterExtender::new(16, 65530);
        assert_eq!(c.extended(), -6);
        assert_eq!(c.update(3), 9);
        assert_eq!(c.extended(), 3);
        assert_eq!(c.update(65535), -4);
        assert_eq!(c.extended(), -1);
    }

    /// Millions of ticks of a joint moving back and forth across many wraps: the extended
    /// count equals the true count exactly at every tick.
    #[test]
    fn no_drift_over_millions_of_ticks() {
        let bits = 16;
        let mask = (1u64 << bits) - 1;
        let mut truth: i64 = 12_345;
        let mut c = CounterExtender::new(bits, (truth as u64 & mask) as u32);
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        for tick in 0..3_000_000u64 {
            // Speed varies slowly between -600 and +600 counts/tick, with jitter.
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let jitter = (state % 21) as i64 - 10;
            let speed = ((tick as f64 / 40_000.0).sin() * 600.0) as i64 + jitter;
            truth += speed;
            c.update((truth as u64 & mask) as u32);
            assert_eq!(c.extended(), truth, "tick {tick}");
        }
    }

    #[test]
    fn impossible_jump_is_a_fault_and_position_is_kept() {
        let max_v = [1.5; 6];
        let cpr = [17159.3; 6];
        let mut bank = EncoderBank::new(16, &[100; 6], &max_v, &cpr, 1e-3);
        let limit = bank.max_delta_counts()[1];
        assert!(limit > 100 && limit < 300, "{limit}");
        let ok = bank.update(&[110, 90, 100, 100, 100, 100], 1.0).unwrap();
        assert_eq!(ok[0], 110);
        let err = bank
            .update(&[110, 90 + 5000, 100, 100, 100, 100], 1.0)
            .unwrap_err();
        assert!(matches!(
            err,
            HwFault::EncoderJump {
                joint: 2,
                delta_counts: 5000,
                ..
            }
        ));
        assert_eq!(bank.extended()[1], 90);
        // A tick that came three periods late may move three times as far.
        let late = 90 + 2 * (limit as u32);
        assert!(bank.update(&[110, late, 100, 100, 100, 100], 3.0).is_ok());
    }

    proptest! {
        /// Any sequence of per-tick moves below half the range is tracked exactly, for any
        /// counter width.
        #[test]
        fn tracks_any_bounded_motion(bits in 8u32..=32, start in any::<i32>(),
                                     moves in prop::collection::vec(-100i64..100, 1..500)) {
            let mask: u64 = if bits == 32 { u32::MAX as u64 } else { (1u64 << bits) - 1 };
            let half = 1i64 << (bits - 1);
            let mut truth = start as i64;
            let mut c = CounterExtender::new(bits, (truth as u64 & mask) as u32);
            let offset = c.extended() - truth;
            for m in moves {
                let m = m.clamp(-(half - 1), half - 1);
                truth += m;
                c.update((truth as u64 & mask) as u32);
                prop_assert_eq!(c.extended() - offset, truth);
            }
        }
    }
}
