//! The analog outputs: PWM generators in offset mode, filtered on the card to a voltage
//! (§4 of `docs/mesa-hostmot2-sources.md`). 50 % duty is 0 V, 0 % and 100 % are minus and plus
//! the wiring file's full scale. The value register is 16.16 fixed point: bits 27:16 the duty
//! count of the 12-bit PWM, bits 15:0 a fraction that the dither of version-1 firmware turns
//! into finer steps (`pwmgen.c` L606-674; `hostmot2.9` L705-711).
//!
//! Resolution: 12-bit PWM gives 2048 steps per polarity, 4.88 mV at +-10 V: the same step as
//! the 12-bit DAC of the I/O constants file, so a DAC code maps to a whole duty count and back
//! exactly. With dither the fraction carries the rest.

use crate::hostmot2::pwmgen;

/// The PWM's width (bits) at the driver's frequency (§4.3: 12 bits at 20 kHz and 200 MHz).
pub const PWM_BITS: u32 = 12;

/// The PWM generators' setup for a frequency: the master rate DDS and the width, as LinuxCNC
/// picks them (`hm2_pwmgen_handle_pwm_frequency`, `pwmgen.c` L33-106): the widest of 12..9 bits
/// whose DDS fits 16 bits.
pub fn rate_dds(frequency_hz: u32, clock_high_hz: u32) -> Option<(u32, u32)> {
    (9..=PWM_BITS).rev().find_map(|bits| {
        let dds = frequency_hz as u64 * 65536 * (1u64 << bits) / clock_high_hz as u64;
        (dds < 65536 && dds > 0).then_some((dds as u32, bits))
    })
}

/// The mode register: the width, double buffered, dither where the firmware has it (§4.3).
pub fn mode_word(bits: u32, dither: bool) -> u32 {
    let width = bits.clamp(9, 12) - 9;
    width | pwmgen::MODE_DOUBLE_BUFFERED | if dither { pwmgen::MODE_DITHER } else { 0 }
}

/// The value register for `volts` at `full_scale_v`, offset mode: duty count
/// 2^(bits-1) × (1 + volts / full scale), clamped below 2^bits by LinuxCNC's "topdrop"
/// (1.0625 with dither, 1 without; `pwmgen.c` L640-660); bit 31 set when negative.
pub fn value_word(volts: f64, full_scale_v: f64, bits: u32, dither: bool) -> u32 {
    let s = if volts.is_finite() {
        (volts / full_scale_v).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let half = (1u64 << (bits - 1)) as f64;
    let topdrop = if dither { 1.0625 } else { 1.0 };
    let mut count = half * (1.0 + s);
    if !dither {
        count = count.round();
    }
    let count = count.clamp(0.0, 2.0 * half - topdrop);
    let mut word = (count * 65536.0) as u32;
    if s < 0.0 {
        word |= pwmgen::VALUE_DIRECTION;
    }
    word
}

/// The voltage a value register gives (what the card's filter outputs).
pub fn volts_of(word: u32, full_scale_v: f64, bits: u32, dither: bool) -> f64 {
    let count = if dither {
        (word & 0x0FFF_FFFF) as f64 / 65536.0
    } else {
        ((word >> 16) & 0x0FFF) as f64
    };
    (2.0 * count / (1u64 << bits) as f64 - 1.0) * full_scale_v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_is_linuxcncs_for_20_khz() {
        // DDS = 20000 * 65536 * 4096 / 200 MHz = 26843 with 12 bits (§4.3).
        assert_eq!(rate_dds(20_000, 200_000_000), Some((26_843, 12)));
        // 100 kHz does not fit 12 bits: 11 bits would need 67108, 10 bits 33554.
        assert_eq!(rate_dds(100_000, 200_000_000), Some((33_554, 10)));
        assert_eq!(mode_word(12, true), 0b11 | 1 << 5 | 1 << 6);
    }

    #[test]
    fn offset_mode_words_are_those_worked_out_from_pwmgen_c() {
        // §4.4: 12-bit offset mode: 0 V is 50 % (0x08000000), +full scale 0x0FFF0000, minus full
        // scale count 0 with the direction bit (LinuxCNC's formula gives 1: it scales by 2047;
        // this driver by 2048, so that a DAC code is a whole count).
        assert_eq!(value_word(0.0, 10.0, 12, false), 0x0800_0000);
        assert_eq!(value_word(10.0, 10.0, 12, false), 0x0FFF_0000);
        assert_eq!(value_word(-10.0, 10.0, 12, false), 0x8000_0000);
        assert_eq!(value_word(5.0, 10.0, 12, false), 0x0C00_0000);
        assert_eq!(value_word(f64::NAN, 10.0, 12, false), 0x0800_0000);
        // Every 12-bit DAC code (+-10 V) comes back exactly, without and with dither.
        for code in -2048i32..=2046 {
            let volts = code as f64 * 10.0 / 2048.0;
            for dither in [false, true] {
                let back = volts_of(value_word(volts, 10.0, 12, dither), 10.0, 12, dither);
                assert!(
                    (back - volts).abs() < 1e-9,
                    "code {code} dither {dither}: {back}"
                );
            }
        }
        // With dither a fraction of a count is kept: 1/4 of a step.
        let quarter = 10.0 / 2048.0 / 4.0;
        let w = value_word(quarter, 10.0, 12, true);
        assert_eq!(w, 0x0800_4000);
        assert!((volts_of(w, 10.0, 12, true) - quarter).abs() < 1e-12);
    }
}
