//! The smart-serial port of the emulated card and the 7I73 on it, as LinuxCNC's `sserial.c`
//! talks to them (§7 of `docs/mesa-hostmot2-sources.md`): the command register (reset, local
//! reads, stop, start in setup or normal mode, DoIt), the channel's command/status register, the
//! three interface registers; in setup mode the remote's name, serial number and tables of
//! contents, its memory read byte by byte; in normal mode its process data.
//!
//! The 7I73's analog inputs: eight, 0-3.3 V (`sserial.9` L365), in modes 1 and 2 only (L365-376).
//! Their width, record order and scaling are in no public source (§7.5): this remote serves
//! eight 12-bit unsigned records `analogin0`..`analogin7`, 0-3.3 V, "volts" (the 7I64's pattern,
//! `sserial.h` L283), 96 bits: exactly the stock module's three interface registers (§7.1). A
//! driver that reads the tables, as LinuxCNC's and this project's do, takes whatever the real
//! remote describes.

use puma_mesa::hostmot2::sserial::*;
use puma_mesa::idrom::ModuleAddresses;

/// The remote's serial number (interface register 0 after a start).
pub const SERIAL: u32 = 0x0007_3731;
/// Analog inputs.
pub const ANALOG_INPUTS: usize = 8;
/// Bits per analog input (see the module's note).
pub const ANALOG_BITS: u32 = 12;
/// Full scale (V).
pub const ANALOG_FULL_SCALE_V: f64 = 3.3;
/// The firmware's minor revision (any but 0xAA, the "starting" value; `sserial.c` L687-691).
const MINOR_REVISION: u32 = 0x0E;
/// Where the remote's tables sit in its memory.
const GTOC: u16 = 0x0008;
const PTOC: u16 = 0x0010;
const RECORDS: u16 = 0x0040;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Stopped,
    Setup,
    Normal,
}

/// The port and its remote.
pub struct Remote7i73 {
    mode: Mode,
    /// The mode the channel was started in (CS bits 31:24 before the start; §7.2 step 3).
    remote_mode: u8,
    command: u32,
    data: u32,
    cs_written: u32,
    interface: [u32; 3],
    memory: Vec<u8>,
    analog_v: [f64; ANALOG_INPUTS],
}

impl Default for Remote7i73 {
    fn default() -> Self {
        Self::new()
    }
}

impl Remote7i73 {
    /// A remote at power-on.
    pub fn new() -> Self {
        Self {
            mode: Mode::Stopped,
            remote_mode: 0,
            command: 0,
            data: 0,
            cs_written: 0,
            interface: [0; 3],
            memory: Vec::new(),
            analog_v: [0.0; ANALOG_INPUTS],
        }
    }

    /// The analog inputs' voltages now.
    pub fn sense(&mut self, volts: &[f64; ANALOG_INPUTS]) {
        self.analog_v = *volts;
    }

    /// The remote's memory for a mode: the globals' table (empty), the process data's table and
    /// its records. Mode 0 has no analog inputs.
    fn build_memory(mode: u8) -> Vec<u8> {
        let mut m = vec![0u8; 0x400];
        // GTOC: an empty list (a 0x0000 terminator; §7.2 step 6).
        m[GTOC as usize..GTOC as usize + 2].copy_from_slice(&0u16.to_le_bytes());
        let mut at = RECORDS as usize;
        let mut toc = Vec::new();
        if mode == 1 || mode == 2 {
            for i in 0..ANALOG_INPUTS {
                toc.push(at as u16);
                // An LBP_DATA record (sserial.h L91-102): type, bits, data type, direction,
                // min, max (f32), address (i16), unit, name.
                m[at] = RECORD_DATA;
                m[at + 1] = ANALOG_BITS as u8;
                m[at + 2] = TYPE_UNSIGNED;
                m[at + 3] = DIR_IN;
                m[at + 4..at + 8].copy_from_slice(&0f32.to_le_bytes());
                m[at + 8..at + 12].copy_from_slice(&(ANALOG_FULL_SCALE_V as f32).to_le_bytes());
                m[at + 12..at + 14].copy_from_slice(&0i16.to_le_bytes());
                at += 14;
                for s in ["volts".to_string(), format!("analogin{i}")] {
                    m[at..at + s.len()].copy_from_slice(s.as_bytes());
                    at += s.len() + 1;
                }
            }
        }
        for (i, a) in toc.iter().chain(std::iter::once(&0)).enumerate() {
            let p = PTOC as usize + 2 * i;
            m[p..p + 2].copy_from_slice(&a.to_le_bytes());
        }
        m
    }

    fn addresses(s: &ModuleAddresses) -> [u16; 6] {
        [
            s.register(REG_COMMAND, 0),
            s.register(REG_DATA, 0),
            s.register(REG_CS, 0),
            s.register(REG_INTERFACE0, 0),
            s.register(REG_INTERFACE1, 0),
            s.register(REG_INTERFACE2, 0),
        ]
    }

    /// A read of one of the port's registers (`None`: not the port's).
    pub fn read(&self, s: &ModuleAddresses, address: u16) -> Option<u32> {
        let a = Self::addresses(s);
        let i = a.iter().position(|&x| x == address)?;
        Some(match i {
            0 => self.command,
            1 => self.data,
            // Status, not the command written: 0 = done, no error (§7.6).
            2 => 0,
            n => self.interface[n - 3],
        })
    }

    /// A write to one of the port's registers; `false`: not the port's.
    pub fn write(&mut self, s: &ModuleAddresses, address: u16, value: u32) -> bool {
        let a = Self::addresses(s);
        let Some(i) = a.iter().position(|&x| x == address) else {
            return false;
        };
        match i {
            0 => self.command(value),
            1 => self.data = value,
            2 => self.cs_written = value,
            n => self.interface[n - 3] = value,
        }
        true
    }

    /// Executes a command at once (it reads back 0: done).
    fn command(&mut self, value: u32) {
        // Bit 31 set: "mask pointless writes" (sserial.c L66): ignored, the register keeps its
        // value.
        if value & CMD_IGNORED != 0 {
            return;
        }
        let mask = value & 0xFF;
        match value & 0xFF00 {
            _ if value == CMD_RESET => {
                self.mode = Mode::Stopped;
                self.interface = [0; 3];
            }
            _ if value == CMD_CLEAR => {}
            0x2000..=0x27FF if value & 0xF800 == CMD_READ_LOCAL => {
                self.data = if value & 0x7FF == LOCAL_MINOR_REVISION {
                    MINOR_REVISION
                } else {
                    0
                };
            }
            0x0800 => self.mode = Mode::Stopped,
            0x0F00 if mask & 1 == 1 => {
                self.remote_mode = (self.cs_written >> 24) as u8;
                self.memory = Self::build_memory(self.remote_mode);
                self.mode = Mode::Setup;
                self.interface = [
                    SERIAL,
                    u32::from_le_bytes(*b"7I73"),
                    (GTOC as u32) << 16 | PTOC as u32,
                ];
            }
            0x0900 if mask & 1 == 1 => {
                self.remote_mode = (self.cs_written >> 24) as u8;
                self.memory = Self::build_memory(self.remote_mode);
                self.mode = Mode::Normal;
            }
            0x1000..=0x10FF if mask & 1 == 1 => self.doit(),
            _ => {}
        }
        self.command = 0;
    }

    fn doit(&mut self) {
        self.data = 0;
        match self.mode {
            Mode::Setup => {
                if self.cs_written & 0xFF00_0000 == CS_READ_REMOTE_BYTE {
                    let addr = (self.cs_written & 0xFFFF) as usize;
                    self.interface[0] = *self.memory.get(addr).unwrap_or(&0) as u32;
                }
            }
            Mode::Normal => {
                self.interface = [0; 3];
                if self.remote_mode == 1 || self.remote_mode == 2 {
                    let max = (1u32 << ANALOG_BITS) - 1;
                    for (i, v) in self.analog_v.iter().enumerate() {
                        let raw = (v / ANALOG_FULL_SCALE_V * max as f64)
                            .round()
                            .clamp(0.0, max as f64) as u32;
                        let bit = i as u32 * ANALOG_BITS;
                        let (reg, shift) = ((bit / 32) as usize, bit % 32);
                        self.interface[reg] |= raw << shift;
                        if shift + ANALOG_BITS > 32 {
                            self.interface[reg + 1] |= raw >> (32 - shift);
                        }
                    }
                }
            }
            // No remote running on the channel: the DoIt fails on it.
            Mode::Stopped => self.data = 1,
        }
    }
}
