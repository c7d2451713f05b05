//! The hostmot2 firmware's fixed addresses, function tags, module versions and register bits:
//! what the driver writes and the emulator answers. Module base addresses are not here: they
//! come from the card's own IDROM ([`crate::idrom`]).
//!
//! Each constant cites LinuxCNC's `src/hal/drivers/mesa-hostmot2/` (file and line) or Mesa's
//! firmware `regmap`; `docs/mesa-hostmot2-sources.md` quotes them (its section in §).

/// Address of the I/O cookie (`hostmot2.h` L65).
pub const ADDR_IOCOOKIE: u16 = 0x0100;
/// The cookie's value (`hostmot2.h` L66, `HM2_IOCOOKIE`).
pub const IOCOOKIE: u32 = 0x55AA_CAFE;
/// Address of the 8-byte configuration name (`hostmot2.h` L67).
pub const ADDR_CONFIGNAME: u16 = 0x0104;
/// The configuration name, no terminator (`hostmot2.h` L68; firmware `IDROMConst.vhd` L91-92).
pub const CONFIGNAME: &[u8; 8] = b"HOSTMOT2";
/// Address of the word whose low 16 bits are the IDROM's address (`hostmot2.h` L70;
/// `hostmot2.c` L667-671).
pub const ADDR_IDROM_OFFSET: u16 = 0x010C;
/// Where the stock firmware puts its IDROM (`IDROMAddr x"04"` → 0x0400, `IDROMConst.vhd` L89).
pub const STOCK_IDROM_ADDRESS: u16 = 0x0400;
/// IDROM types the driver accepts (`hostmot2.c` L682-688).
pub const IDROM_TYPES: [u32; 2] = [2, 3];
/// The most module descriptors read (`hostmot2.h` L76, `HM2_MAX_MODULE_DESCRIPTORS`).
pub const MAX_MODULE_DESCRIPTORS: usize = 48;
/// Size of a module descriptor (bytes; `hostmot2.c` L768-843).
pub const MODULE_DESCRIPTOR_BYTES: usize = 12;
/// Size of the IDROM header (bytes; `hostmot2.h` L150-166).
pub const IDROM_HEADER_BYTES: usize = 64;

/// Function tags of the module descriptors (`hostmot2.h` L94-136; §2.5).
pub mod gtag {
    /// The hardware watchdog.
    pub const WATCHDOG: u8 = 2;
    /// General-purpose I/O ports (the primary function of every pin).
    pub const IOPORT: u8 = 3;
    /// Plain quadrature encoder.
    pub const ENCODER: u8 = 4;
    /// PWM generator.
    pub const PWMGEN: u8 = 6;
    /// Multiplexed quadrature encoder (the 7I97's, §3).
    pub const MUXED_ENCODER: u8 = 12;
    /// The multiplexed encoders' select line.
    pub const MUXED_ENCODER_SELECT: u8 = 13;
    /// The scanned input multiplexer of the 16 isolated inputs (`hostmot2.h` L121).
    pub const INMUX: u8 = 30;
    /// LEDs.
    pub const LED: u8 = 128;
    /// Smart-serial ports.
    pub const SSERIAL: u8 = 193;
    /// Solid-state relay outputs (firmware `XfrmrOutTag`).
    pub const SSR: u8 = 195;

    /// A name for messages.
    pub fn name(tag: u8) -> &'static str {
        match tag {
            WATCHDOG => "watchdog",
            IOPORT => "ioport",
            ENCODER => "encoder",
            PWMGEN => "pwmgen",
            MUXED_ENCODER => "muxed encoder",
            MUXED_ENCODER_SELECT => "muxed encoder select",
            INMUX => "inmux",
            LED => "led",
            SSERIAL => "smart serial",
            SSR => "ssr",
            _ => "unknown",
        }
    }
}

/// Clock tags of a module descriptor (`hostmot2.c` L794-801).
pub mod clock_tag {
    /// The module runs on the IDROM's `clock_low`.
    pub const LOW: u8 = 1;
    /// The module runs on `clock_high`.
    pub const HIGH: u8 = 2;
}

/// The watchdog (`watchdog.c`; firmware `regmap` L130-146; §5).
pub mod watchdog {
    /// Registers: timer, status, reset (register index).
    pub const REG_TIMER: usize = 0;
    /// Status: bit 0 = has bitten.
    pub const REG_STATUS: usize = 1;
    /// Reset: writing [`PET`] restarts the timeout.
    pub const REG_RESET: usize = 2;
    /// Registers of the module (`watchdog.c` L64).
    pub const NUM_REGISTERS: u8 = 3;
    /// Timer MSb: disabled ("If MSb is set, watchdog is disabled", `regmap` L137).
    pub const TIMER_DISABLED: u32 = 0x8000_0000;
    /// The largest timeout count (`watchdog.c` L215-237).
    pub const TIMER_MAX: u32 = 0x7FFF_FFFF;
    /// The pet: "0x5A written to 8 MSbs will reset watchdog" (`regmap` L141; `watchdog.c`
    /// L209-212).
    pub const PET: u32 = 0x5A00_0000;
    /// Status bit: the watchdog has bitten (`watchdog.c` L47-51).
    pub const STATUS_BITTEN: u32 = 1;
    /// LinuxCNC's default timeout (ns; `watchdog.c` L170, `hostmot2.9` L1359-1362).
    pub const DEFAULT_TIMEOUT_NS: u64 = 5_000_000;

    /// The timer register value for a timeout: `timeout = (N + 1) / ClockLow` (`regmap`
    /// L137-139; `watchdog.c` L215-237).
    pub fn timer_for(timeout_ns: u64, clock_low_hz: u32) -> u32 {
        let n = (timeout_ns as u128 * clock_low_hz as u128 / 1_000_000_000).saturating_sub(1);
        n.min(TIMER_MAX as u128) as u32
    }

    /// The timeout a timer value gives (ns).
    pub fn timeout_ns(timer: u32, clock_low_hz: u32) -> u64 {
        ((timer as u128 + 1) * 1_000_000_000 / clock_low_hz.max(1) as u128) as u64
    }
}

/// The I/O ports (`ioport.c` L42, L75-79; `regmap` L161-210; §6.1). One 32-bit word per
/// connector of 17 pins.
pub mod ioport {
    /// Data: writes set the output latch, reads return the pins.
    pub const REG_DATA: usize = 0;
    /// Direction: 1 = output.
    pub const REG_DDR: usize = 1;
    /// Alternate source: 1 = the pin is driven by its module.
    pub const REG_ALT_SOURCE: usize = 2;
    /// Open drain.
    pub const REG_OPEN_DRAIN: usize = 3;
    /// Output invert.
    pub const REG_OUTPUT_INVERT: usize = 4;
    /// Registers of the module.
    pub const NUM_REGISTERS: u8 = 5;
}

/// The encoders, plain and multiplexed alike (`encoder.c` L418-431; `hostmot2.h` L255-271;
/// `regmap` L652-736; §3).
pub mod encoder {
    /// Counter: bits 15:0 count, 31:16 timestamp of the last change.
    pub const REG_COUNTER: usize = 0;
    /// Latch/control.
    pub const REG_LATCH_CONTROL: usize = 1;
    /// Timestamp divider.
    pub const REG_TIMESTAMP_DIV: usize = 2;
    /// Timestamp count.
    pub const REG_TIMESTAMP_COUNT: usize = 3;
    /// Filter rate (and, multiplexed v4, the demultiplexer's deskew).
    pub const REG_FILTER_RATE: usize = 4;
    /// Registers of the module (`encoder.c` L347-362).
    pub const NUM_REGISTERS: u8 = 5;
    /// Muxed encoder versions accepted (`encoder.c` L347-362: 2 warns, 3, 4).
    pub const MUXED_VERSIONS: [u8; 3] = [2, 3, 4];
    /// Plain encoder versions accepted (`encoder.c` L331-346).
    pub const PLAIN_VERSIONS: [u8; 2] = [2, 3];

    /// Latch/control bit 15: quadrature error (read); write 1 to clear it.
    pub const QUADRATURE_ERROR: u32 = 1 << 15;
    /// Bit 11: input filter of 15 clocks rather than 3.
    pub const FILTER: u32 = 1 << 11;
    /// Bit 10: up/down counter mode instead of quadrature.
    pub const COUNTER_MODE: u32 = 1 << 10;
    /// Bit 6: latch on the next index only (JustOnce).
    pub const INDEX_JUSTONCE: u32 = 1 << 6;
    /// Bit 5: clear the count on index.
    pub const CLEAR_ON_INDEX: u32 = 1 << 5;
    /// Bit 4: latch the count on index; the firmware clears it once latched (with JustOnce).
    pub const LATCH_ON_INDEX: u32 = 1 << 4;
    /// Bit 3: index active low.
    pub const INDEX_POLARITY: u32 = 1 << 3;
    /// Bits 2-0: live index, B, A.
    pub const LIVE_INDEX: u32 = 1 << 2;
    /// The control bits of the register (`HM2_ENCODER_CONTROL_MASK`).
    pub const CONTROL_MASK: u32 = 0x0000_FFFF;
}

/// The PWM generators (`pwmgen.c` L364-373, L428-432, L606-674; `regmap` L850-912; §4).
pub mod pwmgen {
    /// Value: 16.16 fixed point, bits 27:16 the duty count, bit 31 direction.
    pub const REG_VALUE: usize = 0;
    /// Mode.
    pub const REG_MODE: usize = 1;
    /// The PWM master rate DDS (one register for all).
    pub const REG_PWM_RATE: usize = 2;
    /// The PDM rate DDS.
    pub const REG_PDM_RATE: usize = 3;
    /// Enable: one bit per generator; '1' drives its /ENA pin low.
    pub const REG_ENABLE: usize = 4;
    /// Registers of the module.
    pub const NUM_REGISTERS: u8 = 5;
    /// Versions accepted: 0, and 1 with dither (`pwmgen.c` L364-373).
    pub const VERSIONS: [u8; 2] = [0, 1];
    /// Value bit 31: negative (direction).
    pub const VALUE_DIRECTION: u32 = 1 << 31;
    /// Mode bits 1:0: width 9, 10, 11, 12 bits.
    pub const MODE_WIDTH_12_BITS: u32 = 0b11;
    /// Mode bit 5: double buffered.
    pub const MODE_DOUBLE_BUFFERED: u32 = 1 << 5;
    /// Mode bit 6: dither (version 1).
    pub const MODE_DITHER: u32 = 1 << 6;
    /// LinuxCNC's default PWM frequency (Hz; `pwmgen.c` L467).
    pub const DEFAULT_FREQUENCY_HZ: u32 = 20_000;
}

/// The solid-state relay outputs (`ssr.c`; `regmap` L2012-2022; §6.2).
pub mod ssr {
    /// Data: one bit per output, 1 = on.
    pub const REG_DATA: usize = 0;
    /// Rate: bits 11:0 divisor, bit 12 enable.
    pub const REG_RATE: usize = 1;
    /// Registers of the module.
    pub const NUM_REGISTERS: u8 = 2;
    /// Rate bit 12: the relays' drive on.
    pub const RATE_ENABLE: u32 = 1 << 12;
    /// The drive frequency the driver sets by default (Hz; `ssr.c` L229-267).
    pub const DEFAULT_RATE_HZ: u32 = 1_000_000;
}

/// The input multiplexer of the isolated inputs (`inmux.c`; `regmap` L2025-2050; §6.3).
pub mod inmux {
    /// Control: bits 4:0 the highest input number (read only), bit 5 global invert, 15:6 scan
    /// rate divisor, 21:16 short filter, 31:22 long filter.
    pub const REG_CONTROL: usize = 0;
    /// Per-input filter select.
    pub const REG_FILTER_SELECT: usize = 1;
    /// Filtered inputs.
    pub const REG_FILTERED: usize = 2;
    /// Raw inputs.
    pub const REG_RAW: usize = 3;
    /// MPG counters.
    pub const REG_MPG: usize = 4;
    /// Registers of the module.
    pub const NUM_REGISTERS: u8 = 5;
    /// Control bits 4:0: the highest input (inputs = it + 1; `inmux.c` L164-168).
    pub const CONTROL_MAX_BIT_MASK: u32 = 0x1F;
    /// Control bit 5: invert every input (`inmux.c` L389-393 always sets it).
    pub const CONTROL_GLOBAL_INVERT: u32 = 1 << 5;
}

/// Smart serial (`sserial.c`, `sserial.h`; `regmap` L1341-1346; §7).
pub mod sserial {
    /// Command register (per instance).
    pub const REG_COMMAND: usize = 0;
    /// Data register (per instance): after a DoIt, bits 7:0 = failed channels.
    pub const REG_DATA: usize = 1;
    /// Per channel: command/status.
    pub const REG_CS: usize = 2;
    /// Per channel: interface registers 0, 1, 2.
    pub const REG_INTERFACE0: usize = 3;
    /// Interface register 1.
    pub const REG_INTERFACE1: usize = 4;
    /// Interface register 2.
    pub const REG_INTERFACE2: usize = 5;
    /// Registers of the module (rev 22+; `sserial.c` L587).
    pub const NUM_REGISTERS: u8 = 6;
    /// Channels' registers step by 4 bytes within an instance (`sserial.c` L990-998).
    pub const CHANNEL_STRIDE: u16 = 4;

    /// Command: reset (then [`CMD_CLEAR`]; `sserial.c` L679-686).
    pub const CMD_RESET: u32 = 0x4000;
    /// Command: the clear after a reset.
    pub const CMD_CLEAR: u32 = 0x0001;
    /// Command: read local parameter `a` (`READ_LOCAL_CMD`, `sserial.h` L39).
    pub const CMD_READ_LOCAL: u32 = 0x2000;
    /// Command: stop all channels.
    pub const CMD_STOP_ALL: u32 = 0x0800;
    /// Command: start the channels of the mask in setup mode (`sserial.c` L697).
    pub const CMD_START_SETUP: u32 = 0x0F00;
    /// Command: start the channels of the mask in normal mode (`sserial.c` L806).
    pub const CMD_START_NORMAL: u32 = 0x0900;
    /// Command: DoIt, one transfer on the channels of the mask (`sserial.c` L290, L1862).
    pub const CMD_DOIT: u32 = 0x1000;
    /// Command bit 31: ignored ("mask pointless writes"; `sserial.c` L66).
    pub const CMD_IGNORED: u32 = 0x8000_0000;
    /// CS: read remote byte at the low 16 bits (`sserial.c` L270-312, `0x4C000000 | addr`).
    pub const CS_READ_REMOTE_BYTE: u32 = 0x4C00_0000;
    /// CS bits 15:8: busy / not done (`get_bytes` waits for them to clear).
    pub const CS_BUSY_MASK: u32 = 0x0000_FF00;
    /// Local parameter: the firmware's minor revision (`SSLBPMINORREVISIONLOC`,
    /// `sserial.h` L54-57); 0xAA while it starts.
    pub const LOCAL_MINOR_REVISION: u32 = 3;

    /// Process data record type (`sserial.h` L72).
    pub const RECORD_DATA: u8 = 0xA0;
    /// Mode record type (`sserial.h` L73).
    pub const RECORD_MODE: u8 = 0xB0;
    /// Data types (`sserial.h` L75-87) the driver here reads.
    pub const TYPE_PAD: u8 = 0x00;
    /// Bits.
    pub const TYPE_BITS: u8 = 0x01;
    /// Unsigned, scaled `raw * max / (2^len - 1)`.
    pub const TYPE_UNSIGNED: u8 = 0x02;
    /// Signed.
    pub const TYPE_SIGNED: u8 = 0x03;
    /// Direction of a record: in (remote to host), `sserial.h` L68-70.
    pub const DIR_IN: u8 = 0x00;
    /// In and out.
    pub const DIR_IO: u8 = 0x40;
    /// Out.
    pub const DIR_OUT: u8 = 0x80;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdog_timer_follows_the_regmap_formula() {
        // (N + 1) / ClockLow: LinuxCNC's 5 ms at the 7I97's 100 MHz is N = 499 999 (§5).
        assert_eq!(watchdog::timer_for(5_000_000, 100_000_000), 499_999);
        assert_eq!(watchdog::timeout_ns(499_999, 100_000_000), 5_000_000);
        // 10 ms, the default.
        assert_eq!(watchdog::timer_for(10_000_000, 100_000_000), 999_999);
        // hm2_eth_reset's value 1 bites in 20 ns.
        assert_eq!(watchdog::timeout_ns(1, 100_000_000), 20);
        // Clamped below the disable bit.
        assert_eq!(
            watchdog::timer_for(u64::MAX / 2, 100_000_000),
            watchdog::TIMER_MAX
        );
    }
}
