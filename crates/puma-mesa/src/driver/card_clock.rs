//! The inputs' time stamps from the card's own clock.
//!
//! The card samples its inputs when it executes the read request, which can be later than the
//! host sent it by however long the network, the card (or, for the emulator, the host's
//! scheduler) took. A stamp taken on the host at sending carries that delay's jitter into
//! every period the loop measures, and the velocity estimate divides by that period: 0.2 ms of
//! jitter in a 1 ms tick is a 20 % velocity error for that tick, which the collision observer
//! differentiates into tens of N m. The encoder module's timestamp count (TSC), read in the same
//! request as the counters, says when the card sampled: 16 bits at ClockLow / (TSDiv + 2),
//! 2 MHz as set up here (`encoder.c` L258-262, firmware `regmap` L707-712), so it wraps every
//! 32.768 ms.
//!
//! [`CardClock`] extends the count (the host's own elapsed time decides the whole wraps, good
//! to half a wrap, 16 ms) and keeps the stamps on the host's clock in the long run: each stamp
//! is the last one plus the card's elapsed time, pulled toward the host's send time by a small
//! share of their difference. The card's period reaches the loop unchanged but for that share
//! of the host's jitter (0.1 %), and a crystal differing from the host's by 100 ppm leaves the
//! stamps 0.1 ms behind or ahead of the host's at 1 kHz, not ever further.

/// Share of the difference between the host's time and the card-time prediction taken per
/// sample: a time constant of 1000 samples (1 s at 1 kHz).
const PULL_PER_SAMPLE: f64 = 1e-3;

/// The card's timestamp count extended and put on the host's clock.
#[derive(Debug, Clone, Copy)]
pub struct CardClock {
    tick_ns: f64,
    last: Option<Last>,
}

#[derive(Debug, Clone, Copy)]
struct Last {
    count: u16,
    stamp_ns: f64,
    host_ns: u64,
}

impl CardClock {
    /// A clock counting at `clock_low_hz / (ts_div + 2)`.
    pub fn new(clock_low_hz: u32, ts_div: u32) -> Self {
        Self {
            tick_ns: (ts_div as f64 + 2.0) * 1e9 / clock_low_hz as f64,
            last: None,
        }
    }

    /// The stamp (ns on the host's clock) of a sample whose timestamp count is `count`, its
    /// request sent at `host_ns`. The first sample is stamped `host_ns`; stamps never go back.
    pub fn stamp(&mut self, count: u16, host_ns: u64) -> u64 {
        let stamp_ns = match self.last {
            None => host_ns as f64,
            Some(last) => {
                let wrap_ns = 65_536.0 * self.tick_ns;
                let within_wrap_ns = count.wrapping_sub(last.count) as f64 * self.tick_ns;
                let host_elapsed_ns = host_ns.saturating_sub(last.host_ns) as f64;
                let wraps = ((host_elapsed_ns - within_wrap_ns) / wrap_ns)
                    .round()
                    .max(0.0);
                let predicted = last.stamp_ns + within_wrap_ns + wraps * wrap_ns;
                let pulled = predicted + PULL_PER_SAMPLE * (host_ns as f64 - predicted);
                pulled.max(last.stamp_ns)
            }
        };
        self.last = Some(Last {
            count,
            stamp_ns,
            host_ns,
        });
        stamp_ns.round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 7I97T's 100 MHz ClockLow with the driver's TSDiv (48): 2 MHz.
    fn clock() -> CardClock {
        CardClock::new(100_000_000, 48)
    }

    fn count_at(t_ns: f64) -> u16 {
        ((t_ns / 500.0).floor() as u64 & 0xFFFF) as u16
    }

    #[test]
    fn the_card_counts_at_two_megahertz() {
        assert!((clock().tick_ns - 500.0).abs() < 1e-12);
    }

    #[test]
    fn the_periods_are_the_cards_whatever_the_hosts_send_jitter() {
        let mut c = clock();
        // The card samples every 1 ms exactly; the host's send times jitter by up to 0.3 ms.
        let jitter = [0.0, 300e3, -250e3, 120e3, 0.0, -300e3, 280e3];
        let mut stamps = Vec::new();
        for k in 0..2000u64 {
            let card_t = 5e9 + k as f64 * 1e6;
            let host = (card_t + jitter[k as usize % jitter.len()]) as u64;
            stamps.push(c.stamp(count_at(card_t), host));
        }
        for w in stamps.windows(2).skip(1) {
            let period = (w[1] - w[0]) as f64;
            // The card's 1 ms, off by at most the pull's share of the jitter and a tick.
            assert!((period - 1e6).abs() < 0.6e3 + 500.0, "{period} ns");
        }
    }

    #[test]
    fn a_stall_longer_than_a_wrap_counts_its_whole_wraps() {
        let mut c = clock();
        let t0 = 1e9;
        c.stamp(count_at(t0), t0 as u64);
        // 100.25 ms later (three wraps and 2 ms): the host saw it 1.5 ms late.
        let t1 = t0 + 100.25e6;
        let s = c.stamp(count_at(t1), (t1 + 1.5e6) as u64);
        let elapsed = s as f64 - t0;
        assert!((elapsed - 100.25e6).abs() < 5e3, "{elapsed} ns");
    }

    #[test]
    fn a_card_crystal_off_by_100_ppm_stays_near_the_hosts_clock() {
        let mut c = clock();
        let mut last = 0;
        for k in 0..20_000u64 {
            let host = 1e9 + k as f64 * 1e6;
            // The card's clock runs 100 ppm fast.
            let card_t = host * (1.0 + 100e-6);
            last = c.stamp(count_at(card_t), host as u64);
            if k == 19_999 {
                let offset = last as f64 - host;
                // Steady state: drift x period / pull = 0.1 ms.
                assert!(offset.abs() < 0.15e6, "{offset} ns from the host's clock");
            }
        }
        assert!(last > 0);
    }

    #[test]
    fn stamps_never_go_back() {
        let mut c = clock();
        let a = c.stamp(1000, 10_000_000);
        // The same count again (a repeated sample), the host's time earlier.
        let b = c.stamp(1000, 9_000_000);
        assert!(b >= a);
    }
}
