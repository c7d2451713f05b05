//! The 7I73 on the smart-serial port: found, described by its own tables and started, as
//! LinuxCNC's `sserial.c` does (§7.2 of `docs/mesa-hostmot2-sources.md`); then each tick's
//! process data decoded into the potentiometers' voltages.

use super::link::{Link, LinkError};
use crate::hostmot2::sserial::*;
use crate::idrom::ModuleAddresses;
use crate::lbp16::Datagram;
use std::time::{Duration, Instant};
use thiserror::Error;

/// The channel the 7I73 is on (the stock 7I97 firmware has one; §8.2).
pub const CHANNEL: usize = 0;
/// The remote's mode with analog inputs (`sserial.9` L365-376: modes 1 and 2).
pub const ANALOG_MODE: u32 = 1;
/// Interface registers of a channel (§7.1).
pub const INTERFACE_REGISTERS: usize = 3;
/// How long a start may take (`sserial.c` waits up to 8 s for a start; §7.2 step 3).
const START_TIMEOUT: Duration = Duration::from_secs(8);
const POLL: Duration = Duration::from_millis(50);

/// Why the 7I73 cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RemoteError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A command did not complete.
    #[error("smart serial: command 0x{command:04X} not done after {waited_ms} ms")]
    Stuck {
        /// The command.
        command: u32,
        /// The wait.
        waited_ms: u64,
    },
    /// No remote answers on the channel.
    #[error("smart serial channel {CHANNEL}: no remote (is the 7I73 powered and cabled?)")]
    NoRemote,
    /// Another remote than a 7I73.
    #[error("smart serial channel {CHANNEL}: the remote is {name:?}, not a 7I73")]
    NotA7i73 {
        /// Its name.
        name: String,
    },
    /// The remote's tables lack an analog input the wiring needs.
    #[error("the 7I73 has no {name} in its process data (analog inputs need its mode 1; are its mode jumpers set?)")]
    MissingInput {
        /// The record's name.
        name: String,
    },
    /// A table that does not parse.
    #[error("the 7I73's tables: {0}")]
    BadTable(String),
}

/// Where one analog input is in the process data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogInput {
    /// First bit.
    pub bit: u32,
    /// Bits.
    pub bits: u32,
    /// Volts at the largest code (`ParmMax`; LBP_UNSIGNED: `raw * max / (2^len - 1)`,
    /// `sserial.c` L1954-1965).
    pub full_scale_v: f64,
}

impl AnalogInput {
    /// The voltage in a tick's interface registers.
    pub fn volts(&self, interface: &[u32; INTERFACE_REGISTERS]) -> f64 {
        let mut raw: u64 = 0;
        for k in 0..self.bits {
            let b = self.bit + k;
            let word = interface[(b / 32) as usize % INTERFACE_REGISTERS];
            raw |= (((word >> (b % 32)) & 1) as u64) << k;
        }
        raw as f64 * self.full_scale_v / ((1u64 << self.bits) - 1) as f64
    }
}

/// The 7I73 found and running.
#[derive(Debug, Clone)]
pub struct Remote {
    /// The port's registers.
    pub port: ModuleAddresses,
    /// Its serial number.
    pub serial: u32,
    /// The analog inputs 0-7 (`analogin0`..), where the remote has them.
    pub analog: [Option<AnalogInput>; 8],
    /// Interface registers the process data fills.
    pub read_registers: usize,
}

struct Port<'l> {
    link: &'l mut Link,
    port: ModuleAddresses,
}

impl Port<'_> {
    fn write(&mut self, register: usize, value: u32) -> Result<(), RemoteError> {
        let mut d = Datagram::new();
        let channel = if register >= REG_CS { CHANNEL } else { 0 };
        let address = self.port.register(register, 0) + channel as u16 * CHANNEL_STRIDE;
        d.write_registers(address, &[value])
            .map_err(LinkError::from)?;
        self.link.send(&d)?;
        Ok(())
    }

    fn read(&mut self, register: usize) -> Result<u32, RemoteError> {
        let mut d = Datagram::new();
        let channel = if register >= REG_CS { CHANNEL } else { 0 };
        let address = self.port.register(register, 0) + channel as u16 * CHANNEL_STRIDE;
        let slot = d.read_registers(address, 1).map_err(LinkError::from)?;
        let reply = self.link.transact(&d, Duration::from_millis(200), 5)?;
        Ok(slot.u32_at(reply, 0).unwrap_or(0))
    }

    /// Writes a command and waits for the register to read 0 (`hm2_sserial_waitfor`,
    /// `sserial.c` L84-103).
    fn command(&mut self, command: u32, timeout: Duration) -> Result<(), RemoteError> {
        self.write(REG_COMMAND, command)?;
        let start = Instant::now();
        loop {
            if self.read(REG_COMMAND)? == 0 {
                return Ok(());
            }
            if start.elapsed() > timeout {
                return Err(RemoteError::Stuck {
                    command,
                    waited_ms: timeout.as_millis() as u64,
                });
            }
            std::thread::sleep(Duration::from_micros(50));
        }
    }

    /// One byte of the remote's memory (`hm2_sserial_get_bytes`, `sserial.c` L270-312).
    fn byte(&mut self, address: u16) -> Result<u8, RemoteError> {
        self.write(REG_CS, CS_READ_REMOTE_BYTE | address as u32)?;
        self.command(CMD_DOIT | 1 << CHANNEL, POLL)?;
        Ok((self.read(REG_INTERFACE0)? & 0xFF) as u8)
    }

    fn string(&mut self, mut address: u16) -> Result<(String, u16), RemoteError> {
        let mut s = String::new();
        for _ in 0..48 {
            let b = self.byte(address)?;
            address = address.wrapping_add(1);
            if b == 0 {
                return Ok((s, address));
            }
            s.push((b as char).to_ascii_lowercase());
        }
        Err(RemoteError::BadTable(format!(
            "a string at 0x{address:04X} without its end"
        )))
    }
}

impl Remote {
    /// Finds the 7I73 on the port, reads its process data's description and starts it in mode
    /// 1 (§7.2 steps 2-8).
    pub fn start(link: &mut Link, port: ModuleAddresses) -> Result<Remote, RemoteError> {
        let mut p = Port { link, port };
        p.write(REG_COMMAND, CMD_RESET)?;
        p.command(CMD_CLEAR, POLL)?;
        p.command(CMD_READ_LOCAL | LOCAL_MINOR_REVISION, POLL)?;
        // Stop, set the mode, start in setup mode.
        p.command(CMD_STOP_ALL, POLL)?;
        p.write(REG_CS, ANALOG_MODE << 24)?;
        p.command(CMD_START_SETUP | 1 << CHANNEL, START_TIMEOUT)?;
        let serial = p.read(REG_INTERFACE0)?;
        let name_word = p.read(REG_INTERFACE1)?;
        let tables = p.read(REG_INTERFACE2)?;
        let ptoc = (tables & 0xFFFF) as u16;
        if ptoc == 0 {
            return Err(RemoteError::NoRemote);
        }
        let name: String = name_word.to_le_bytes().iter().map(|&b| b as char).collect();
        if !name.eq_ignore_ascii_case("7I73") {
            return Err(RemoteError::NotA7i73 { name });
        }
        // The process data's records, in order; inputs packed from bit 0 upwards (§7.3).
        let mut analog = [None; 8];
        let mut in_bits = 0u32;
        let mut at = ptoc;
        for _ in 0..64 {
            let record = p.byte(at)? as u16 | (p.byte(at + 1)? as u16) << 8;
            at += 2;
            if record == 0 {
                break;
            }
            if p.byte(record)? != RECORD_DATA {
                continue;
            }
            let mut head = [0u8; 14];
            for (k, b) in head.iter_mut().enumerate() {
                *b = p.byte(record + k as u16)?;
            }
            let bits = head[1] as u32;
            let (data_type, direction) = (head[2], head[3]);
            let max = f32::from_le_bytes(head[8..12].try_into().unwrap()) as f64;
            let (_unit, next) = p.string(record + 14)?;
            let (name, _) = p.string(next)?;
            if direction & DIR_OUT != 0 {
                continue;
            }
            if let Some(n) = name
                .strip_prefix("analogin")
                .and_then(|n| n.parse::<usize>().ok())
            {
                if n < 8 {
                    if data_type != TYPE_UNSIGNED || bits == 0 || bits > 32 {
                        return Err(RemoteError::BadTable(format!("{name}: type {data_type}, {bits} bits (an unsigned of 1-32 bits expected)")));
                    }
                    analog[n] = Some(AnalogInput {
                        bit: in_bits,
                        bits,
                        full_scale_v: if max > 0.0 { max } else { 1.0 },
                    });
                }
            }
            in_bits += bits;
        }
        let read_registers = in_bits.div_ceil(32) as usize;
        if read_registers > INTERFACE_REGISTERS {
            return Err(RemoteError::BadTable(format!(
                "{in_bits} bits of process data, more than the port's {INTERFACE_REGISTERS} registers"
            )));
        }
        // Normal mode, and a first transfer so that the first tick has data.
        p.command(CMD_STOP_ALL, POLL)?;
        p.write(REG_CS, ANALOG_MODE << 24)?;
        p.command(CMD_START_NORMAL | 1 << CHANNEL, START_TIMEOUT)?;
        p.command(CMD_DOIT | 1 << CHANNEL, POLL)?;
        Ok(Remote {
            port,
            serial,
            analog,
            read_registers,
        })
    }

    /// The input `n`, or the reason it is missing.
    pub fn input(&self, n: u8) -> Result<AnalogInput, RemoteError> {
        self.analog
            .get(n as usize)
            .copied()
            .flatten()
            .ok_or(RemoteError::MissingInput {
                name: format!("analogin{n}"),
            })
    }
}
