//! Discovery: the card describes itself in its IDROM (a header, module descriptors, pin
//! descriptors; `hostmot2.h` L150-166, `hostmot2.c` L660-843, `pins.c` L718-818; §2). The
//! driver reads it at start and refuses, with the reason, a card whose firmware lacks a module
//! or enough instances of one ([`discover`]). The emulator serves the stock 7I97 layout
//! ([`Idrom::stock_7i97t`], §8.3).

use crate::hostmot2::{self, gtag};
use thiserror::Error;

/// The IDROM header: 16 little-endian 32-bit words (`hostmot2.h` L150-166; §2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IdromHeader {
    /// IDROM type: 2 or 3.
    pub idrom_type: u32,
    /// Offset of the module descriptors from the IDROM's address (bytes).
    pub offset_to_modules: u32,
    /// Offset of the pin descriptors (bytes).
    pub offset_to_pins: u32,
    /// The board's name, 8 ASCII bytes ("MESA7I97").
    pub board_name: [u8; 8],
    /// FPGA size code.
    pub fpga_size: u32,
    /// FPGA pins.
    pub fpga_pins: u32,
    /// I/O connectors.
    pub io_ports: u32,
    /// I/O pins in all.
    pub io_width: u32,
    /// Pins per connector.
    pub port_width: u32,
    /// The low clock (Hz).
    pub clock_low_hz: u32,
    /// The high clock (Hz).
    pub clock_high_hz: u32,
    /// Instance strides 0 and 1 (bytes).
    pub instance_stride: [u32; 2],
    /// Register strides 0 and 1 (bytes).
    pub register_stride: [u32; 2],
}

impl IdromHeader {
    /// Decodes the 64 bytes at the IDROM's address.
    pub fn parse(bytes: &[u8; hostmot2::IDROM_HEADER_BYTES]) -> Self {
        let w = |i: usize| u32::from_le_bytes(bytes[4 * i..4 * i + 4].try_into().unwrap());
        let mut board_name = [0; 8];
        board_name.copy_from_slice(&bytes[12..20]);
        Self {
            idrom_type: w(0),
            offset_to_modules: w(1),
            offset_to_pins: w(2),
            board_name,
            fpga_size: w(5),
            fpga_pins: w(6),
            io_ports: w(7),
            io_width: w(8),
            port_width: w(9),
            clock_low_hz: w(10),
            clock_high_hz: w(11),
            instance_stride: [w(12), w(13)],
            register_stride: [w(14), w(15)],
        }
    }

    /// Encodes it (the emulator's IDROM).
    pub fn to_bytes(&self) -> [u8; hostmot2::IDROM_HEADER_BYTES] {
        let mut out = [0; hostmot2::IDROM_HEADER_BYTES];
        let words = [
            self.idrom_type,
            self.offset_to_modules,
            self.offset_to_pins,
            u32::from_le_bytes(self.board_name[..4].try_into().unwrap()),
            u32::from_le_bytes(self.board_name[4..].try_into().unwrap()),
            self.fpga_size,
            self.fpga_pins,
            self.io_ports,
            self.io_width,
            self.port_width,
            self.clock_low_hz,
            self.clock_high_hz,
            self.instance_stride[0],
            self.instance_stride[1],
            self.register_stride[0],
            self.register_stride[1],
        ];
        for (i, w) in words.iter().enumerate() {
            out[4 * i..4 * i + 4].copy_from_slice(&w.to_le_bytes());
        }
        out
    }

    /// The board name as text (non-ASCII bytes shown as '?').
    pub fn board_name(&self) -> String {
        self.board_name
            .iter()
            .map(|&b| if b.is_ascii_graphic() { b as char } else { '?' })
            .collect()
    }
}

/// One module descriptor: 12 bytes (`hostmot2.c` L784-826; §2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModuleDescriptor {
    /// Function tag ([`gtag`]); 0 ends the list.
    pub gtag: u8,
    /// Module version.
    pub version: u8,
    /// Clock tag: 1 low, 2 high.
    pub clock_tag: u8,
    /// Instances.
    pub instances: u8,
    /// Base address of register 0 of instance 0.
    pub base_address: u16,
    /// Registers per instance.
    pub num_registers: u8,
    /// Register stride select (0 or 1: the IDROM's `register_stride`).
    pub register_stride_select: u8,
    /// Instance stride select (0 or 1).
    pub instance_stride_select: u8,
    /// Bitmap of the registers that exist once per instance (the others once per module).
    pub multiple_registers: u32,
}

impl ModuleDescriptor {
    /// Decodes three words.
    pub fn from_words(w: [u32; 3]) -> Self {
        Self {
            gtag: (w[0] & 0xFF) as u8,
            version: ((w[0] >> 8) & 0xFF) as u8,
            clock_tag: ((w[0] >> 16) & 0xFF) as u8,
            instances: ((w[0] >> 24) & 0xFF) as u8,
            base_address: (w[1] & 0xFFFF) as u16,
            num_registers: ((w[1] >> 16) & 0xFF) as u8,
            register_stride_select: ((w[1] >> 24) & 0xF) as u8,
            instance_stride_select: ((w[1] >> 28) & 0xF) as u8,
            multiple_registers: w[2],
        }
    }

    /// Encodes it.
    pub fn to_words(&self) -> [u32; 3] {
        [
            self.gtag as u32
                | (self.version as u32) << 8
                | (self.clock_tag as u32) << 16
                | (self.instances as u32) << 24,
            self.base_address as u32
                | (self.num_registers as u32) << 16
                | (self.register_stride_select as u32 & 0xF) << 24
                | (self.instance_stride_select as u32 & 0xF) << 28,
            self.multiple_registers,
        ]
    }
}

/// One pin descriptor: 4 bytes (`pins.c` L741-744; §2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PinDescriptor {
    /// The pin within its secondary function; bit 7 = an output.
    pub sec_pin: u8,
    /// Secondary function's tag (0 = a plain GPIO).
    pub sec_tag: u8,
    /// Instance of the secondary function (0x80 = all).
    pub sec_unit: u8,
    /// Primary function: always the I/O port (3).
    pub primary_tag: u8,
}

impl PinDescriptor {
    /// Decodes a word.
    pub fn from_word(d: u32) -> Self {
        Self {
            sec_pin: (d & 0xFF) as u8,
            sec_tag: ((d >> 8) & 0xFF) as u8,
            sec_unit: ((d >> 16) & 0xFF) as u8,
            primary_tag: ((d >> 24) & 0xFF) as u8,
        }
    }

    /// Encodes it.
    pub fn to_word(&self) -> u32 {
        self.sec_pin as u32
            | (self.sec_tag as u32) << 8
            | (self.sec_unit as u32) << 16
            | (self.primary_tag as u32) << 24
    }
}

/// A whole IDROM as read from a card (or served by the emulator).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Idrom {
    /// The header.
    pub header: IdromHeader,
    /// The module descriptors up to (not including) the terminating one.
    pub modules: Vec<ModuleDescriptor>,
    /// One descriptor per I/O pin.
    pub pins: Vec<PinDescriptor>,
}

impl Idrom {
    /// The stock 7I97 firmware's layout (`PIN_7I97D_51.vhd` L75-169, `TopEthernet16HostMot2.vhd`
    /// L368-380, `i97_x9card.vhd` L76-82, `IDROMConst.vhd`; §2.2, §8.3): watchdog, 3 I/O ports,
    /// 6 multiplexed encoders (v4), the encoder select, 1 smart-serial port, 6 PWM generators
    /// (here v1, with dither, which pncconf's `setp ... dither 1` for the 7I97 needs; §4.6),
    /// the SSR outputs, the input multiplexer and the LEDs. The 7I97T's own firmware source is
    /// not public; its driver treats it as the 7I97 (`hm2_eth.c` L1465-1517).
    pub fn stock_7i97t() -> Self {
        let header = IdromHeader {
            idrom_type: 3,
            offset_to_modules: 64,
            offset_to_pins: 448,
            board_name: *b"MESA7I97",
            fpga_size: 9,
            fpga_pins: 144,
            io_ports: 3,
            io_width: 51,
            port_width: 17,
            clock_low_hz: 100_000_000,
            clock_high_hz: 200_000_000,
            instance_stride: [4, 64],
            register_stride: [256, 256],
        };
        let md = |w0: u32, w1: u32, w2: u32| ModuleDescriptor::from_words([w0, w1, w2]);
        let modules = vec![
            md(0x0101_0002, 0x0003_0C00, 0x0000_0000), // watchdog
            md(0x0301_0003, 0x0005_1000, 0x0000_001F), // ioport x3
            md(0x0601_040C, 0x0005_3600, 0x0000_0003), // muxed encoder v4 x6
            md(0x0101_000D, 0x0000_0000, 0x0000_0000), // muxed encoder select
            md(0x0101_00C1, 0x1006_5B00, 0x0000_003C), // smart serial x1
            md(0x0602_0106, 0x0005_4100, 0x0000_0003), // pwmgen v1 x6 (clock high)
            md(0x0101_00C3, 0x0002_7D00, 0x0000_0003), // ssr
            md(0x0101_001E, 0x0005_8000, 0x0000_001F), // inmux
            md(0x0101_0080, 0x0001_0200, 0x0000_0000), // led
        ];
        let mut pin_words = vec![
            // IO 0-8: PWM 0-4 out, PWM4 /ENA, PWM5 out, PWM5 /ENA, PWM0 /ENA (AN_ENA0..3).
            0x0300_0681,
            0x0301_0681,
            0x0302_0681,
            0x0303_0681,
            0x0304_0681,
            0x0304_0683,
            0x0305_0681,
            0x0305_0683,
            0x0300_0683,
            // IO 9-17: muxed encoder units 0-2: A, B, index.
            0x0300_0C01,
            0x0300_0C02,
            0x0300_0C03,
            0x0301_0C01,
            0x0301_0C02,
            0x0301_0C03,
            0x0302_0C01,
            0x0302_0C02,
            0x0302_0C03,
            // IO 18: the mux select.
            0x0300_0D81,
            // IO 19-25: SSR outputs 0-5 and the reference.
            0x0300_C381,
            0x0300_C382,
            0x0300_C383,
            0x0300_C384,
            0x0300_C385,
            0x0300_C386,
            0x0300_C3A0,
            // IO 26-30: the input mux address 0-3, data.
            0x0300_1E81,
            0x0300_1E82,
            0x0300_1E83,
            0x0300_1E84,
            0x0300_1E01,
            // IO 31-33: smart serial RX0, TX0, TXEN0.
            0x0300_C101,
            0x0300_C181,
            0x0300_C191,
        ];
        // IO 34-50: the DB25's plain GPIO.
        pin_words.extend(std::iter::repeat_n(0x0300_0000, 17));
        Self {
            header,
            modules,
            pins: pin_words
                .into_iter()
                .map(PinDescriptor::from_word)
                .collect(),
        }
    }
}

/// How to find a register: base + register × register stride + instance × instance stride
/// (every module parser, e.g. `pwmgen.c` L428-432; §2.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModuleAddresses {
    /// Base address.
    pub base: u16,
    /// Register stride (bytes).
    pub register_stride: u16,
    /// Instance stride (bytes).
    pub instance_stride: u16,
    /// Instances on the card.
    pub instances: u8,
    /// Module version.
    pub version: u8,
}

impl ModuleAddresses {
    /// Address of `register` of `instance`.
    pub fn register(&self, register: usize, instance: usize) -> u16 {
        self.base
            .wrapping_add((register as u16).wrapping_mul(self.register_stride))
            .wrapping_add((instance as u16).wrapping_mul(self.instance_stride))
    }
}

/// What the arm needs of the card: instances of each function (from the wiring file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Needs {
    /// Encoders (one per joint).
    pub encoders: u8,
    /// PWM generators used as analog outputs (one per joint).
    pub pwm_generators: u8,
    /// Solid-state relay outputs (brakes, amplifier power, ...).
    pub ssr_outputs: u8,
    /// Isolated inputs (e-stop chain, arm power, amplifier faults): not in the IDROM, the
    /// input multiplexer's control register says how many it scans ([`check_inputs`]).
    pub inputs: u8,
    /// Smart-serial channels (the 7I73 with the potentiometers).
    pub sserial_channels: u8,
}

/// Everything the driver addresses, found in the IDROM.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CardLayout {
    /// The low clock (Hz): the watchdog's, the encoders' timestamps.
    pub clock_low_hz: u32,
    /// The high clock (Hz): the PWM generators'.
    pub clock_high_hz: u32,
    /// The watchdog.
    pub watchdog: ModuleAddresses,
    /// The I/O ports.
    pub ioport: ModuleAddresses,
    /// The encoders (multiplexed on the 7I97; plain encoders serve as well).
    pub encoders: ModuleAddresses,
    /// The PWM generators.
    pub pwmgen: ModuleAddresses,
    /// The solid-state relays.
    pub ssr: ModuleAddresses,
    /// SSR outputs brought out to pins.
    pub ssr_outputs: u8,
    /// The input multiplexer.
    pub inmux: ModuleAddresses,
    /// Smart serial, when needed.
    pub sserial: Option<ModuleAddresses>,
    /// Smart-serial channels of instance 0 brought out to pins.
    pub sserial_channels: u8,
}

/// Why a card cannot drive the arm, found at start.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DiscoveryError {
    /// The word at 0x0100 is not the hostmot2 cookie: not a hostmot2 card, or not answering.
    #[error("no hostmot2 firmware: cookie at 0x0100 is 0x{found:08X}, expected 0x55AACAFE")]
    BadCookie {
        /// What was read.
        found: u32,
    },
    /// The configuration name is not "HOSTMOT2".
    #[error("configuration name at 0x0104 is {found:?}, expected \"HOSTMOT2\"")]
    BadConfigName {
        /// What was read.
        found: String,
    },
    /// An IDROM type other than 2 or 3.
    #[error("IDROM type {found}: only types 2 and 3 are known")]
    BadIdromType {
        /// What was read.
        found: u32,
    },
    /// The header contradicts itself or the board.
    #[error("IDROM header: {0}")]
    BadHeader(String),
    /// A module descriptor uses a stride select or clock tag no IDROM defines.
    #[error("{function} module descriptor: {detail}")]
    BadDescriptor {
        /// The module.
        function: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// The firmware has fewer instances of a function than the arm needs (or none).
    #[error("the firmware has {found} {function} instance(s), the arm needs {needed}")]
    Missing {
        /// The function.
        function: &'static str,
        /// Instances needed.
        needed: u8,
        /// Instances found.
        found: u8,
    },
    /// A module version the driver does not know.
    #[error("{function} module version {version}: this driver knows versions {accepted:?}")]
    UnsupportedVersion {
        /// The function.
        function: &'static str,
        /// The version found.
        version: u8,
        /// The versions accepted.
        accepted: &'static [u8],
    },
    /// A module descriptor whose register count or strides differ from the register map's
    /// (LinuxCNC's "inconsistent Module Descriptor", `hostmot2.c` L909-929).
    #[error("{function} module descriptor: {field} is {found}, expected {expected}")]
    Inconsistent {
        /// The function.
        function: &'static str,
        /// The field.
        field: &'static str,
        /// Expected value.
        expected: u32,
        /// Found value.
        found: u32,
    },
    /// A pin whose primary function is not the I/O port (`pins.c` L746-764).
    #[error("pin {pin}: primary function tag {tag}, expected 3 (ioport)")]
    BadPin {
        /// Pin number.
        pin: usize,
        /// Its primary tag.
        tag: u8,
    },
    /// The card did not answer a discovery read, or answered it short.
    #[error("discovery read at 0x{address:04X}: {detail}")]
    Read {
        /// The address read.
        address: u16,
        /// What went wrong.
        detail: String,
    },
}

/// Checks an IDROM against what the arm needs and finds every address the driver uses.
pub fn discover(idrom: &Idrom, needs: &Needs) -> Result<CardLayout, DiscoveryError> {
    let h = &idrom.header;
    if !hostmot2::IDROM_TYPES.contains(&h.idrom_type) {
        return Err(DiscoveryError::BadIdromType {
            found: h.idrom_type,
        });
    }
    // The header checks of `hm2_read_idrom` (`hostmot2.c` L706-754).
    if h.io_width != h.io_ports * h.port_width {
        return Err(DiscoveryError::BadHeader(format!(
            "io_width {} is not io_ports {} x port_width {}",
            h.io_width, h.io_ports, h.port_width
        )));
    }
    if h.io_width > 1000 {
        return Err(DiscoveryError::BadHeader(format!(
            "io_width {} over 1000",
            h.io_width
        )));
    }
    for (name, hz) in [
        ("clock_low", h.clock_low_hz),
        ("clock_high", h.clock_high_hz),
    ] {
        if hz < 1_000_000 {
            return Err(DiscoveryError::BadHeader(format!(
                "{name} {hz} Hz under 1 MHz"
            )));
        }
    }
    if idrom.pins.len() != h.io_width as usize {
        return Err(DiscoveryError::BadHeader(format!(
            "{} pin descriptors for io_width {}",
            idrom.pins.len(),
            h.io_width
        )));
    }
    for (pin, d) in idrom.pins.iter().enumerate() {
        if d.primary_tag != gtag::IOPORT {
            return Err(DiscoveryError::BadPin {
                pin,
                tag: d.primary_tag,
            });
        }
    }

    let find = |tags: &[u8]| idrom.modules.iter().find(|m| tags.contains(&m.gtag));
    let watchdog = module(
        h,
        find(&[gtag::WATCHDOG]),
        "watchdog",
        1,
        &[0],
        hostmot2::watchdog::NUM_REGISTERS,
    )?;
    let ioport = module(
        h,
        find(&[gtag::IOPORT]),
        "ioport",
        1,
        &[0],
        hostmot2::ioport::NUM_REGISTERS,
    )?;
    if ioport.instances as u32 != h.io_ports {
        // `ioport.c` L60-67.
        return Err(DiscoveryError::Inconsistent {
            function: "ioport",
            field: "instances",
            expected: h.io_ports,
            found: ioport.instances as u32,
        });
    }
    // Multiplexed encoders are the 7I97's; a card with plain ones of the same register map
    // serves as well. The one with enough instances is taken.
    let encoders = {
        let muxed = find(&[gtag::MUXED_ENCODER]);
        let plain = find(&[gtag::ENCODER]);
        let enough = |m: &&ModuleDescriptor| m.instances >= needs.encoders;
        match (muxed.filter(enough), plain.filter(enough)) {
            (Some(m), _) => module(
                h,
                Some(m),
                "muxed encoder",
                needs.encoders,
                &hostmot2::encoder::MUXED_VERSIONS,
                hostmot2::encoder::NUM_REGISTERS,
            )?,
            (None, Some(p)) => module(
                h,
                Some(p),
                "encoder",
                needs.encoders,
                &hostmot2::encoder::PLAIN_VERSIONS,
                hostmot2::encoder::NUM_REGISTERS,
            )?,
            (None, None) => {
                return Err(DiscoveryError::Missing {
                    function: "encoder",
                    needed: needs.encoders,
                    found: muxed
                        .map_or(0, |m| m.instances)
                        .max(plain.map_or(0, |m| m.instances)),
                })
            }
        }
    };
    let pwmgen = module(
        h,
        find(&[gtag::PWMGEN]),
        "pwmgen",
        needs.pwm_generators,
        &hostmot2::pwmgen::VERSIONS,
        hostmot2::pwmgen::NUM_REGISTERS,
    )?;
    let ssr = module(
        h,
        find(&[gtag::SSR]),
        "ssr",
        1,
        &[0],
        hostmot2::ssr::NUM_REGISTERS,
    )?;
    // SSR outputs are its output pins numbered 1..=31 (the reference pin is 0x20 | 0x80 and
    // hidden: `ssr.c` L151-156).
    let ssr_outputs = idrom
        .pins
        .iter()
        .filter(|p| {
            p.sec_tag == gtag::SSR && p.sec_unit == 0 && (1..=31).contains(&(p.sec_pin & 0x7F))
        })
        .count() as u8;
    if ssr_outputs < needs.ssr_outputs {
        return Err(DiscoveryError::Missing {
            function: "ssr output",
            needed: needs.ssr_outputs,
            found: ssr_outputs,
        });
    }
    let inmux = module(
        h,
        find(&[gtag::INMUX]),
        "inmux",
        1,
        &[0],
        hostmot2::inmux::NUM_REGISTERS,
    )?;
    let (sserial, sserial_channels) = if needs.sserial_channels > 0 {
        let s = module(
            h,
            find(&[gtag::SSERIAL]),
            "smart serial",
            1,
            &[0],
            hostmot2::sserial::NUM_REGISTERS,
        )?;
        // Channels: the highest `sec_pin & 0x0F` of the port's pins (`sserial.c` L647-652).
        let channels = idrom
            .pins
            .iter()
            .filter(|p| p.sec_tag == gtag::SSERIAL && p.sec_unit == 0)
            .map(|p| p.sec_pin & 0x0F)
            .max()
            .unwrap_or(0);
        if channels < needs.sserial_channels {
            return Err(DiscoveryError::Missing {
                function: "smart-serial channel",
                needed: needs.sserial_channels,
                found: channels,
            });
        }
        (Some(s), channels)
    } else {
        (None, 0)
    };
    Ok(CardLayout {
        clock_low_hz: h.clock_low_hz,
        clock_high_hz: h.clock_high_hz,
        watchdog,
        ioport,
        encoders,
        pwmgen,
        ssr,
        ssr_outputs,
        inmux,
        sserial,
        sserial_channels,
    })
}

/// Checks the input multiplexer's width, read from its control register (bits 4:0: the highest
/// input; `inmux.c` L164-168), against what the arm needs; returns the inputs scanned.
pub fn check_inputs(control: u32, needs: &Needs) -> Result<u8, DiscoveryError> {
    let inputs = (control & hostmot2::inmux::CONTROL_MAX_BIT_MASK) as u8 + 1;
    if inputs < needs.inputs {
        return Err(DiscoveryError::Missing {
            function: "isolated input",
            needed: needs.inputs,
            found: inputs,
        });
    }
    Ok(inputs)
}

fn module(
    h: &IdromHeader,
    descriptor: Option<&ModuleDescriptor>,
    function: &'static str,
    needed: u8,
    versions: &'static [u8],
    num_registers: u8,
) -> Result<ModuleAddresses, DiscoveryError> {
    let Some(m) = descriptor else {
        return Err(DiscoveryError::Missing {
            function,
            needed,
            found: 0,
        });
    };
    if m.instances < needed {
        return Err(DiscoveryError::Missing {
            function,
            needed,
            found: m.instances,
        });
    }
    if !versions.contains(&m.version) {
        return Err(DiscoveryError::UnsupportedVersion {
            function,
            version: m.version,
            accepted: versions,
        });
    }
    if m.num_registers != num_registers {
        return Err(DiscoveryError::Inconsistent {
            function,
            field: "num_registers",
            expected: num_registers as u32,
            found: m.num_registers as u32,
        });
    }
    if m.clock_tag != hostmot2::clock_tag::LOW && m.clock_tag != hostmot2::clock_tag::HIGH {
        return Err(DiscoveryError::BadDescriptor {
            function,
            detail: format!("clock tag {} (1 low, 2 high)", m.clock_tag),
        });
    }
    let stride = |select: u8, strides: [u32; 2], what: &str| match select {
        0 | 1 => {
            u16::try_from(strides[select as usize]).map_err(|_| DiscoveryError::BadDescriptor {
                function,
                detail: format!("{what} stride {} over 16 bits", strides[select as usize]),
            })
        }
        s => Err(DiscoveryError::BadDescriptor {
            function,
            detail: format!("{what} stride select {s} (0 or 1)"),
        }),
    };
    let addresses = ModuleAddresses {
        base: m.base_address,
        register_stride: stride(m.register_stride_select, h.register_stride, "register")?,
        instance_stride: stride(m.instance_stride_select, h.instance_stride, "instance")?,
        instances: m.instances,
        version: m.version,
    };
    // Every register of every instance within the 16-bit address space.
    let last = addresses.base as u32
        + (num_registers as u32 - 1) * addresses.register_stride as u32
        + (m.instances as u32).saturating_sub(1) * addresses.instance_stride as u32;
    if last > 0xFFFC {
        return Err(DiscoveryError::BadDescriptor {
            function,
            detail: format!("registers reach 0x{last:X}, beyond the 16-bit address space"),
        });
    }
    Ok(addresses)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARM: Needs = Needs {
        encoders: 6,
        pwm_generators: 6,
        ssr_outputs: 3,
        inputs: 9,
        sserial_channels: 1,
    };

    #[test]
    fn the_stock_layout_gives_the_register_map_of_the_7i97_firmware() {
        let layout = discover(&Idrom::stock_7i97t(), &ARM).unwrap();
        // Addresses of the firmware's regmap (IDROMConst.vhd L203-278, regmap L130-2050; §3.1,
        // §4.1, §5, §6, §7.1).
        assert_eq!(
            layout.watchdog.register(hostmot2::watchdog::REG_TIMER, 0),
            0x0C00
        );
        assert_eq!(
            layout.watchdog.register(hostmot2::watchdog::REG_STATUS, 0),
            0x0D00
        );
        assert_eq!(
            layout.watchdog.register(hostmot2::watchdog::REG_RESET, 0),
            0x0E00
        );
        assert_eq!(layout.ioport.register(hostmot2::ioport::REG_DDR, 2), 0x1108);
        assert_eq!(
            layout.encoders.register(hostmot2::encoder::REG_COUNTER, 5),
            0x3614
        );
        assert_eq!(
            layout
                .encoders
                .register(hostmot2::encoder::REG_LATCH_CONTROL, 0),
            0x3700
        );
        assert_eq!(
            layout
                .encoders
                .register(hostmot2::encoder::REG_FILTER_RATE, 0),
            0x3A00
        );
        assert_eq!(
            layout.pwmgen.register(hostmot2::pwmgen::REG_VALUE, 3),
            0x410C
        );
        assert_eq!(
            layout.pwmgen.register(hostmot2::pwmgen::REG_ENABLE, 0),
            0x4500
        );
        assert_eq!(layout.ssr.register(hostmot2::ssr::REG_RATE, 0), 0x7E00);
        assert_eq!(
            layout.inmux.register(hostmot2::inmux::REG_FILTERED, 0),
            0x8200
        );
        let s = layout.sserial.unwrap();
        assert_eq!(s.instance_stride, 0x40);
        assert_eq!(s.register(hostmot2::sserial::REG_CS, 0), 0x5D00);
        assert_eq!(s.register(hostmot2::sserial::REG_INTERFACE2, 0), 0x6000);
        assert_eq!(layout.ssr_outputs, 6);
        assert_eq!(layout.sserial_channels, 1);
        assert_eq!(layout.encoders.version, 4);
        assert_eq!(layout.pwmgen.version, 1);
        assert_eq!(layout.clock_low_hz, 100_000_000);
    }

    #[test]
    fn descriptors_round_trip_through_their_words() {
        let idrom = Idrom::stock_7i97t();
        let bytes = idrom.header.to_bytes();
        assert_eq!(IdromHeader::parse(&bytes), idrom.header);
        assert_eq!(&bytes[12..20], b"MESA7I97");
        assert_eq!(idrom.header.board_name(), "MESA7I97");
        for m in &idrom.modules {
            assert_eq!(ModuleDescriptor::from_words(m.to_words()), *m);
        }
        // The smart-serial descriptor of §8.3: instance stride select 1 (64 bytes).
        let s = idrom
            .modules
            .iter()
            .find(|m| m.gtag == gtag::SSERIAL)
            .unwrap();
        assert_eq!((s.instance_stride_select, s.register_stride_select), (1, 0));
        for p in &idrom.pins {
            assert_eq!(PinDescriptor::from_word(p.to_word()), *p);
        }
    }

    #[test]
    fn a_card_without_what_the_arm_needs_is_refused_with_the_reason() {
        let mut no_watchdog = Idrom::stock_7i97t();
        no_watchdog.modules.retain(|m| m.gtag != gtag::WATCHDOG);
        assert_eq!(
            discover(&no_watchdog, &ARM),
            Err(DiscoveryError::Missing {
                function: "watchdog",
                needed: 1,
                found: 0
            })
        );
        let mut four_pwm = Idrom::stock_7i97t();
        four_pwm
            .modules
            .iter_mut()
            .find(|m| m.gtag == gtag::PWMGEN)
            .unwrap()
            .instances = 4;
        let e = discover(&four_pwm, &ARM).unwrap_err();
        assert_eq!(
            e.to_string(),
            "the firmware has 4 pwmgen instance(s), the arm needs 6"
        );
        let mut five_encoders = Idrom::stock_7i97t();
        five_encoders
            .modules
            .iter_mut()
            .find(|m| m.gtag == gtag::MUXED_ENCODER)
            .unwrap()
            .instances = 5;
        assert_eq!(
            discover(&five_encoders, &ARM),
            Err(DiscoveryError::Missing {
                function: "encoder",
                needed: 6,
                found: 5
            })
        );
        let mut old_pwm = Idrom::stock_7i97t();
        old_pwm
            .modules
            .iter_mut()
            .find(|m| m.gtag == gtag::PWMGEN)
            .unwrap()
            .version = 7;
        assert!(matches!(
            discover(&old_pwm, &ARM),
            Err(DiscoveryError::UnsupportedVersion {
                function: "pwmgen",
                version: 7,
                ..
            })
        ));
        // Without the 7I73's port the arm has no potentiometers.
        let mut no_sserial = Idrom::stock_7i97t();
        no_sserial
            .pins
            .iter_mut()
            .filter(|p| p.sec_tag == gtag::SSERIAL)
            .for_each(|p| *p = PinDescriptor::from_word(0x0300_0000));
        assert_eq!(
            discover(&no_sserial, &ARM),
            Err(DiscoveryError::Missing {
                function: "smart-serial channel",
                needed: 1,
                found: 0
            })
        );
        // Six SSR outputs on the stock pins, seven needed.
        let mut needs = ARM;
        needs.ssr_outputs = 7;
        assert!(matches!(
            discover(&Idrom::stock_7i97t(), &needs),
            Err(DiscoveryError::Missing {
                function: "ssr output",
                needed: 7,
                found: 6
            })
        ));
    }

    #[test]
    fn the_input_count_comes_from_the_inmux_control_register() {
        // MaxBit 15: 16 inputs, with the global invert the driver sets (§6.3).
        assert_eq!(check_inputs(0x0000_002F, &ARM), Ok(16));
        assert_eq!(
            check_inputs(0x0000_0007, &ARM),
            Err(DiscoveryError::Missing {
                function: "isolated input",
                needed: 9,
                found: 8
            })
        );
    }

    #[test]
    fn malformed_idroms_are_refused() {
        let mut bad_type = Idrom::stock_7i97t();
        bad_type.header.idrom_type = 4;
        assert_eq!(
            discover(&bad_type, &ARM),
            Err(DiscoveryError::BadIdromType { found: 4 })
        );
        let mut bad_width = Idrom::stock_7i97t();
        bad_width.header.io_width = 50;
        assert!(matches!(
            discover(&bad_width, &ARM),
            Err(DiscoveryError::BadHeader(_))
        ));
        let mut slow = Idrom::stock_7i97t();
        slow.header.clock_low_hz = 999_999;
        assert!(discover(&slow, &ARM)
            .unwrap_err()
            .to_string()
            .contains("clock_low 999999 Hz"));
        let mut bad_pin = Idrom::stock_7i97t();
        bad_pin.pins[7].primary_tag = 6;
        assert_eq!(
            discover(&bad_pin, &ARM),
            Err(DiscoveryError::BadPin { pin: 7, tag: 6 })
        );
        let mut regs = Idrom::stock_7i97t();
        regs.modules
            .iter_mut()
            .find(|m| m.gtag == gtag::WATCHDOG)
            .unwrap()
            .num_registers = 2;
        assert!(matches!(
            discover(&regs, &ARM),
            Err(DiscoveryError::Inconsistent {
                function: "watchdog",
                field: "num_registers",
                expected: 3,
                found: 2
            })
        ));
        let mut stride = Idrom::stock_7i97t();
        stride
            .modules
            .iter_mut()
            .find(|m| m.gtag == gtag::PWMGEN)
            .unwrap()
            .instance_stride_select = 2;
        assert!(discover(&stride, &ARM)
            .unwrap_err()
            .to_string()
            .contains("instance stride select 2"));
        let mut clock = Idrom::stock_7i97t();
        clock
            .modules
            .iter_mut()
            .find(|m| m.gtag == gtag::SSR)
            .unwrap()
            .clock_tag = 0;
        assert!(discover(&clock, &ARM)
            .unwrap_err()
            .to_string()
            .contains("clock tag 0"));
        let mut high = Idrom::stock_7i97t();
        high.modules
            .iter_mut()
            .find(|m| m.gtag == gtag::INMUX)
            .unwrap()
            .base_address = 0xFC00;
        assert!(discover(&high, &ARM)
            .unwrap_err()
            .to_string()
            .contains("beyond the 16-bit"));
    }
}
