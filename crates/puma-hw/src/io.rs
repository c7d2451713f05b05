//! The arm's I/O in raw units, as the interface cards expose it, and the trait every arm
//! (simulated or real) implements.

use thiserror::Error;

/// Number of joints.
pub const N_JOINTS: usize = 6;

/// Everything the cards report, read in one call per servo tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawInputs {
    /// Time of this sample on the arm's clock (ns since the arm's power-on; for a real card, the
    /// monotonic clock when the inputs were latched).
    pub timestamp_ns: u64,
    /// Encoder counter values, `counter_bits` wide: they wrap.
    pub encoder_counts: [u32; N_JOINTS],
    /// True once an index pulse has passed since the latch was last cleared.
    pub index_latched: [bool; N_JOINTS],
    /// Counter value captured at that index pulse (valid when `index_latched`).
    pub index_latch_counts: [u32; N_JOINTS],
    /// Potentiometer ADC codes (`adc_bits` wide, 0 = 0 V).
    pub pot_adc: [u16; N_JOINTS],
    /// Amplifier fault (over-current trip) status lines.
    pub amplifier_fault: [bool; N_JOINTS],
    /// Arm power is on (the operator's ARM POWER switch and the safety chain are closed).
    pub arm_power_on: bool,
    /// An emergency-stop button is pressed.
    pub estop_pressed: bool,
    /// The wrist force/torque sensor's latest sample, when one is fitted (its own sequence and
    /// timestamp tell whether it is new).
    pub wrench: Option<crate::wrench::RawWrench>,
    /// The wrist sensor is fitted but its device reported an error on this read.
    pub wrench_device_error: bool,
    /// The card's own hardware watchdog has bitten (the loop stalled or its packets stopped):
    /// the card has dropped every enable by itself and keeps them off until
    /// [`ArmIo::reset_fault`]. Always false for a card without one.
    pub card_watchdog_bitten: bool,
}

/// Everything written to the cards, in one call per servo tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawOutputs {
    /// DAC codes to the current servos, two's complement, `dac_bits` wide (for 12 bits:
    /// -2048..=2047 for -10 V..+10 V).
    pub dac_codes: [i16; N_JOINTS],
    /// Amplifiers enabled: without it the current servos output no current.
    pub amplifiers_enabled: bool,
    /// Brakes released. Brakes are failsafe: they hold whenever this is false or arm power is
    /// off.
    pub brakes_released: bool,
    /// Clears the index latch of these joints (then the next index pulse is captured).
    pub clear_index_latch: [bool; N_JOINTS],
}

impl RawOutputs {
    /// The safe output: zero torque, amplifiers off, brakes on.
    pub const SAFE: RawOutputs = RawOutputs {
        dac_codes: [0; N_JOINTS],
        amplifiers_enabled: false,
        brakes_released: false,
        clear_index_latch: [false; N_JOINTS],
    };
}

/// A failure of the I/O itself (not of the arm).
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum IoError {
    /// The card did not answer within its deadline.
    #[error("I/O card timeout after {waited_us} us")]
    Timeout {
        /// How long the driver waited (us).
        waited_us: u64,
    },
    /// The card reported an error.
    #[error("I/O card error: {0}")]
    Device(String),
    /// Packets to or from the card lost on too many consecutive ticks.
    #[error(
        "I/O link lost: {consecutive} consecutive ticks without the card's answer (limit {limit})"
    )]
    LinkLost {
        /// Consecutive ticks lost.
        consecutive: u32,
        /// Ticks allowed.
        limit: u32,
    },
    /// An encoder input reported an error of its own (a quadrature sequence error).
    #[error("joint {joint}: encoder {detail}")]
    Encoder {
        /// Joint number, 1 to 6.
        joint: usize,
        /// What the card reported.
        detail: &'static str,
    },
}

/// The arm at the I/O level. Reading all inputs and writing all outputs are one call each per
/// servo tick; neither may allocate or block beyond the card's own transfer time.
pub trait ArmIo {
    /// Reads all inputs.
    fn read_inputs(&mut self) -> Result<RawInputs, IoError>;
    /// Writes all outputs.
    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError>;
    /// Clears a fault the card latched by itself ([`RawInputs::card_watchdog_bitten`]) and sets its
    /// outputs up again, safe. Called by the supervisor's reset only, with the arm at rest and
    /// the safe outputs written; a card without such faults has nothing to do.
    fn reset_fault(&mut self) -> Result<(), IoError> {
        Ok(())
    }
}

/// The time base a control loop runs on: the wall clock for a real arm, the simulation's own
/// clock for a simulated one (which then advances the plant instead of sleeping).
pub trait CycleClock {
    /// Current time (ns, same origin as [`RawInputs::timestamp_ns`]).
    fn now_ns(&self) -> u64;
    /// Waits until `deadline_ns` (a simulation integrates up to it).
    fn wait_until(&mut self, deadline_ns: u64);
    /// The wall-clock instant of a deadline, when this clock is tied to the wall clock (a real
    /// arm, or a simulation paced to it); `None` for a simulation running as fast as it can.
    /// The loop measures its lateness against it.
    fn wall_instant(&self, _deadline_ns: u64) -> Option<std::time::Instant> {
        None
    }
    /// Whether the arm waits for the loop (a simulation advanced tick by tick): then a late
    /// tick is no hazard to the arm, deadlines are not skipped and the watchdog does not apply.
    /// A real arm goes on moving whatever the loop does: `false`.
    fn plant_waits_for_loop(&self) -> bool {
        false
    }
}

/// The wall clock as a [`CycleClock`], for a real arm: time since `origin`, deadlines slept to
/// (the last [`SPIN_MARGIN`] spun). A driver stamps its inputs with [`WallClock::now_ns`] of
/// the same clock, so that the loop's periods are the card's.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    origin: std::time::Instant,
    last_deadline_ns: u64,
}

impl WallClock {
    /// A clock whose zero is now.
    pub fn new() -> Self {
        Self {
            origin: std::time::Instant::now(),
            last_deadline_ns: 0,
        }
    }
}

impl WallClock {
    /// The time of `instant` on this clock (ns; 0 for instants before its zero).
    pub fn ns_at(&self, instant: std::time::Instant) -> u64 {
        instant.saturating_duration_since(self.origin).as_nanos() as u64
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl CycleClock for WallClock {
    fn now_ns(&self) -> u64 {
        self.origin.elapsed().as_nanos() as u64
    }

    fn wait_until(&mut self, deadline_ns: u64) {
        let period_ns = deadline_ns.saturating_sub(self.last_deadline_ns);
        self.last_deadline_ns = deadline_ns;
        // Spin at most a fifth of the period (150 us at 1 kHz).
        let spin = SPIN_MARGIN.min(std::time::Duration::from_nanos(period_ns / 5));
        sleep_until(
            self.origin + std::time::Duration::from_nanos(deadline_ns),
            spin,
        );
    }

    fn wall_instant(&self, deadline_ns: u64) -> Option<std::time::Instant> {
        Some(self.origin + std::time::Duration::from_nanos(deadline_ns))
    }

    fn plant_waits_for_loop(&self) -> bool {
        false
    }
}

/// The longest stretch before a deadline that [`sleep_until`] spins instead of sleeping: the
/// kernel wakes a sleeping thread some microseconds late (timer interrupt, scheduling), so the
/// last stretch is spent polling the clock.
pub const SPIN_MARGIN: std::time::Duration = std::time::Duration::from_micros(150);

/// Sleeps until `spin` before `deadline`, then spins until it: median wake-up within a few
/// microseconds of the deadline, at the price of the core being busy for `spin` per tick. Keep
/// `spin` a small fraction of the period: a thread that never sleeps can be throttled by the
/// host's CPU quota (seen on this project's VMs as 50 ms stalls every 100 ms).
///
/// The sleep is on an absolute deadline (`clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, the
/// clock behind [`std::time::Instant`] on Linux), so a preemption between reading the clock and
/// entering the kernel does not push the wake-up back as a relative sleep would. No allocation,
/// no lock.
pub fn sleep_until(deadline: std::time::Instant, spin: std::time::Duration) {
    let wake = deadline.checked_sub(spin).unwrap_or(deadline);
    sleep_absolute(wake);
    while std::time::Instant::now() < deadline {
        std::hint::spin_loop();
    }
}

/// Sleeps until `wake` (returns at once if it has passed), resuming after signals.
#[cfg(target_os = "linux")]
fn sleep_absolute(wake: std::time::Instant) {
    let now = std::time::Instant::now();
    if wake <= now {
        return;
    }
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec for the duration of the call.
    if unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) } != 0 {
        std::thread::sleep(wake - now);
        return;
    }
    // `Instant` is CLOCK_MONOTONIC on Linux: the same instant on the kernel's clock is the clock's
    // reading now plus what remains until `wake` (the two reads are a few tens of ns apart).
    let remaining = wake - now;
    let total_ns = ts.tv_nsec as u128 + remaining.subsec_nanos() as u128;
    let target = libc::timespec {
        tv_sec: ts.tv_sec
            + remaining.as_secs() as libc::time_t
            + (total_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (total_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `target` is a valid timespec; the remainder pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &target,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Sleeps until `wake` (returns at once if it has passed).
#[cfg(not(target_os = "linux"))]
fn sleep_absolute(wake: std::time::Instant) {
    let now = std::time::Instant::now();
    if wake > now {
        std::thread::sleep(wake - now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn the_wall_clock_waits_for_its_deadlines() {
        let mut clock = WallClock::new();
        let start = clock.now_ns();
        clock.wait_until(start + 2_000_000);
        assert!(clock.now_ns() >= start + 2_000_000);
        assert!(!clock.plant_waits_for_loop());
        assert!(clock.wall_instant(5).is_some());
    }

    #[test]
    fn sleep_until_never_returns_before_the_deadline() {
        // Behaviour, not timing: whatever the spin split, the call returns at or after the
        // deadline (how late is the benchmark's business). Deadlines in the past return at once.
        for (ahead_us, spin_us) in [(0, 0), (300, 0), (300, 150), (2_000, 150), (50, 200)] {
            let deadline = Instant::now() + Duration::from_micros(ahead_us);
            sleep_until(deadline, Duration::from_micros(spin_us));
            assert!(
                Instant::now() >= deadline,
                "{ahead_us} us ahead, {spin_us} us spin"
            );
        }
        let past = Instant::now() - Duration::from_millis(5);
        sleep_until(past, SPIN_MARGIN);
    }
}
