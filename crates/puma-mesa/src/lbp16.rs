//! LBP16, the protocol of Mesa's Ethernet cards over UDP: 16-bit command words, each with a
//! 16-bit address and, for writes, its data; many commands batched into one datagram; a read
//! answered by the bare data of every read of the datagram, concatenated in order.
//!
//! Constants from LinuxCNC's `src/hal/drivers/mesa-hostmot2/lbp16.h` and `hm2_eth.c`; the
//! section numbers (§) are those of `docs/mesa-hostmot2-sources.md`, which quotes each line.
//! Everything on the wire is little-endian (`lbp16.h` L159-164 puts the low byte first despite
//! the field names `cmd_hi`/`addr_hi`; §1.2).
//!
//! Both ends live here: the driver builds datagrams with [`Datagram`] and slices the reply with
//! [`ReadSlot`]; the emulator walks a received datagram with [`Requests`]. No allocation: a
//! datagram is a fixed buffer of [`MAX_DATAGRAM_BYTES`].

use thiserror::Error;

/// The card's UDP port (`lbp16.h` L25).
pub const UDP_PORT: u16 = 27181;
/// The cards' factory address (`lbp16.h` L26).
pub const DEFAULT_BOARD_IP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(192, 168, 1, 121);
/// The most elements one command moves (`lbp16.h` L34, `LBP16_MAX_PACKET_DATA_SIZE`; every
/// command macro masks the count with 0x7F, L72-95).
pub const MAX_COUNT: u8 = 0x7F;
/// The largest datagram either direction carries (`hm2_eth.h` L30: `read_packet[1400]`,
/// `write_packet[1400]`).
pub const MAX_DATAGRAM_BYTES: usize = 1400;

/// Bit 15: a write (`LBP16_WRITE`, `lbp16.h` L62).
const WRITE: u16 = 0x8000;
/// Bit 14: an address word follows (`LBP16_ADDR`, L60).
const ADDRESS: u16 = 0x4000;
/// Bit 13: the info area of the space rather than its data (`LBP16_INFO_ACC`, L58).
const INFO_AREA: u16 = 0x2000;
/// Bit 7: the address steps by the element size after each element (`LBP16_ADDR_AUTO_INC`,
/// L45).
const AUTO_INCREMENT: u16 = 0x0080;

/// An LBP16 memory space, bits 12-10 of the command word (`lbp16.h` L50-56).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Space {
    /// The FPGA's hostmot2 registers (`LBP16_SPACE_HM2`, 0x0000).
    HostMot2,
    /// The Ethernet chip's registers (`LBP16_SPACE_ETH_CHIP`, 0x0400).
    EthernetChip,
    /// The Ethernet EEPROM: MAC and IP address (`LBP16_SPACE_ETH_EEPROM`, 0x0800).
    Eeprom,
    /// The FPGA's configuration flash (`LBP16_SPACE_FPGA_FLASH`, 0x0C00).
    FpgaFlash,
    /// Timers and the scratch words of the sequence check (`LBP16_SPACE_TIMER`, 0x1000).
    Timer,
    /// Communication control and status (`LBP16_SPACE_COMM_CTRL`, 0x1800).
    CommControl,
    /// Board information: the name (`LBP16_SPACE_BOARD_INFO`, 0x1C00).
    BoardInfo,
}

impl Space {
    /// The 3-bit field value.
    pub const fn code(self) -> u16 {
        match self {
            Space::HostMot2 => 0,
            Space::EthernetChip => 1,
            Space::Eeprom => 2,
            Space::FpgaFlash => 3,
            Space::Timer => 4,
            Space::CommControl => 6,
            Space::BoardInfo => 7,
        }
    }

    fn from_code(code: u16) -> Option<Space> {
        Some(match code {
            0 => Space::HostMot2,
            1 => Space::EthernetChip,
            2 => Space::Eeprom,
            3 => Space::FpgaFlash,
            4 => Space::Timer,
            6 => Space::CommControl,
            7 => Space::BoardInfo,
            _ => return None,
        })
    }
}

/// The size of each element a command moves, bits 9-8 (`lbp16.h` L46-49).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ElementSize {
    /// 8 bits.
    Bits8,
    /// 16 bits.
    Bits16,
    /// 32 bits: every hostmot2 register.
    Bits32,
    /// 64 bits.
    Bits64,
}

impl ElementSize {
    /// Bytes per element.
    pub const fn bytes(self) -> usize {
        match self {
            ElementSize::Bits8 => 1,
            ElementSize::Bits16 => 2,
            ElementSize::Bits32 => 4,
            ElementSize::Bits64 => 8,
        }
    }

    const fn code(self) -> u16 {
        match self {
            ElementSize::Bits8 => 0,
            ElementSize::Bits16 => 1,
            ElementSize::Bits32 => 2,
            ElementSize::Bits64 => 3,
        }
    }
}

/// One LBP16 command word, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Command {
    /// A write (data follows the address) or a read (data comes back in the reply).
    pub write: bool,
    /// An address word follows the command; without one the card goes on from where the
    /// previous command of the space left its address pointer.
    pub has_address: bool,
    /// The info area of the space rather than its data.
    pub info_area: bool,
    /// The memory space.
    pub space: Space,
    /// The element size.
    pub size: ElementSize,
    /// The address steps by the element size after each element.
    pub auto_increment: bool,
    /// Elements moved, 1..=[`MAX_COUNT`].
    pub count: u8,
}

impl Command {
    /// A read of `count` 32-bit hostmot2 registers from consecutive addresses, with address:
    /// `CMD_READ_HOSTMOT2_ADDR32_INCR(n)` = `0x4280 | n` (`lbp16.h` L64-95, §1.1).
    pub const fn read_hostmot2(count: u8) -> Command {
        Command::new(false, Space::HostMot2, ElementSize::Bits32, count)
    }

    /// The matching write: `CMD_WRITE_HOSTMOT2_ADDR32_INCR(n)` = `0xC280 | n`.
    pub const fn write_hostmot2(count: u8) -> Command {
        Command::new(true, Space::HostMot2, ElementSize::Bits32, count)
    }

    /// A command with an address and auto-increment, as every command hm2_eth sends.
    pub const fn new(write: bool, space: Space, size: ElementSize, count: u8) -> Command {
        Command {
            write,
            has_address: true,
            info_area: false,
            space,
            size,
            auto_increment: true,
            count,
        }
    }

    /// The 16-bit command word.
    pub const fn word(&self) -> u16 {
        let mut w =
            (self.space.code() << 10) | (self.size.code() << 8) | (self.count as u16 & 0x7F);
        if self.write {
            w |= WRITE;
        }
        if self.has_address {
            w |= ADDRESS;
        }
        if self.info_area {
            w |= INFO_AREA;
        }
        if self.auto_increment {
            w |= AUTO_INCREMENT;
        }
        w
    }

    /// Decodes a command word; refuses an unused space (5) and a count of zero.
    pub fn from_word(word: u16) -> Result<Command, Lbp16Error> {
        let space =
            Space::from_code((word >> 10) & 0x7).ok_or(Lbp16Error::UnknownSpace { word })?;
        let size = match (word >> 8) & 0x3 {
            0 => ElementSize::Bits8,
            1 => ElementSize::Bits16,
            2 => ElementSize::Bits32,
            _ => ElementSize::Bits64,
        };
        let count = (word & 0x7F) as u8;
        if count == 0 {
            return Err(Lbp16Error::ZeroCount { word });
        }
        Ok(Command {
            write: word & WRITE != 0,
            has_address: word & ADDRESS != 0,
            info_area: word & INFO_AREA != 0,
            space,
            size,
            auto_increment: word & AUTO_INCREMENT != 0,
            count,
        })
    }

    /// Bytes of data the command moves (written after it, or read back for it).
    pub const fn data_bytes(&self) -> usize {
        self.count as usize * self.size.bytes()
    }
}

/// What is wrong with a datagram, or with what a datagram is asked to hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum Lbp16Error {
    /// The command would not fit in [`MAX_DATAGRAM_BYTES`] (or its reply would not).
    #[error("LBP16 datagram full: {needed} bytes needed, {free} free of {MAX_DATAGRAM_BYTES}")]
    Full {
        /// Bytes the command (or its reply data) needs.
        needed: usize,
        /// Bytes left.
        free: usize,
    },
    /// A count outside 1..=127.
    #[error("LBP16 command count {count}: must be 1..=127")]
    BadCount {
        /// The count asked for.
        count: usize,
    },
    /// The data of a write is not the command's count times its element size.
    #[error("LBP16 write of {expected} bytes given {given}")]
    DataLength {
        /// Bytes the command moves.
        expected: usize,
        /// Bytes given.
        given: usize,
    },
    /// A command word names memory space 5, which no card has.
    #[error("LBP16 command 0x{word:04X}: unknown memory space")]
    UnknownSpace {
        /// The word.
        word: u16,
    },
    /// A command word with a count of zero.
    #[error("LBP16 command 0x{word:04X}: count 0")]
    ZeroCount {
        /// The word.
        word: u16,
    },
    /// The datagram ends inside a command, its address or its data.
    #[error("LBP16 datagram truncated at byte {at}: {needed} more bytes expected")]
    Truncated {
        /// Offset of the incomplete part.
        at: usize,
        /// Bytes missing.
        needed: usize,
    },
}

/// Where one read's data sits in the reply of its datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadSlot {
    /// Offset in the reply (bytes).
    pub offset: usize,
    /// Length (bytes).
    pub len: usize,
}

impl ReadSlot {
    /// The slot's bytes in `reply` (`None` if the reply is too short).
    pub fn bytes<'r>(&self, reply: &'r [u8]) -> Option<&'r [u8]> {
        reply.get(self.offset..self.offset + self.len)
    }

    /// The `index`-th little-endian 32-bit word of the slot.
    pub fn u32_at(&self, reply: &[u8], index: usize) -> Option<u32> {
        let at = self.offset + 4 * index;
        if 4 * index + 4 > self.len {
            return None;
        }
        reply
            .get(at..at + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
}

/// A datagram being built: commands appended in order, the length of its reply kept.
#[derive(Clone)]
pub struct Datagram {
    buf: [u8; MAX_DATAGRAM_BYTES],
    len: usize,
    reply_len: usize,
}

impl Default for Datagram {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for Datagram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Datagram")
            .field("bytes", &self.as_bytes())
            .field("reply_len", &self.reply_len)
            .finish()
    }
}

impl Datagram {
    /// An empty datagram.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_DATAGRAM_BYTES],
            len: 0,
            reply_len: 0,
        }
    }

    /// Empties it for the next tick.
    pub fn clear(&mut self) {
        self.len = 0;
        self.reply_len = 0;
    }

    /// The bytes to send.
    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    /// Whether nothing was appended.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The length the card's reply must have: the data of every read, in order (§1.3).
    pub fn reply_len(&self) -> usize {
        self.reply_len
    }

    /// Overwrites bytes already appended: a counter that changes every tick in a datagram
    /// built once. `at..at + bytes.len()` must lie within the datagram.
    pub fn patch(&mut self, at: usize, bytes: &[u8]) {
        assert!(at + bytes.len() <= self.len, "patch beyond the datagram");
        self.buf[at..at + bytes.len()].copy_from_slice(bytes);
    }

    /// Appends a read; returns where its data will be in the reply.
    pub fn read(&mut self, command: Command, address: u16) -> Result<ReadSlot, Lbp16Error> {
        debug_assert!(!command.write);
        let data = command.data_bytes();
        if self.reply_len + data > MAX_DATAGRAM_BYTES {
            return Err(Lbp16Error::Full {
                needed: data,
                free: MAX_DATAGRAM_BYTES - self.reply_len,
            });
        }
        self.push_header(command, address, 0)?;
        let slot = ReadSlot {
            offset: self.reply_len,
            len: data,
        };
        self.reply_len += data;
        Ok(slot)
    }

    /// Appends a write of `data` (the command's count times its element size, little-endian).
    pub fn write(&mut self, command: Command, address: u16, data: &[u8]) -> Result<(), Lbp16Error> {
        debug_assert!(command.write);
        if data.len() != command.data_bytes() {
            return Err(Lbp16Error::DataLength {
                expected: command.data_bytes(),
                given: data.len(),
            });
        }
        self.push_header(command, address, data.len())?;
        self.buf[self.len..self.len + data.len()].copy_from_slice(data);
        self.len += data.len();
        Ok(())
    }

    /// Appends a read of `count` consecutive 32-bit hostmot2 registers from `address`.
    pub fn read_registers(&mut self, address: u16, count: usize) -> Result<ReadSlot, Lbp16Error> {
        Self::check_count(count)?;
        self.read(Command::read_hostmot2(count as u8), address)
    }

    /// Appends a write of consecutive 32-bit hostmot2 registers from `address`.
    pub fn write_registers(&mut self, address: u16, words: &[u32]) -> Result<(), Lbp16Error> {
        Self::check_count(words.len())?;
        let command = Command::write_hostmot2(words.len() as u8);
        self.push_header(command, address, 4 * words.len())?;
        for w in words {
            self.buf[self.len..self.len + 4].copy_from_slice(&w.to_le_bytes());
            self.len += 4;
        }
        Ok(())
    }

    fn check_count(count: usize) -> Result<(), Lbp16Error> {
        if count == 0 || count > MAX_COUNT as usize {
            return Err(Lbp16Error::BadCount { count });
        }
        Ok(())
    }

    fn push_header(
        &mut self,
        command: Command,
        address: u16,
        data: usize,
    ) -> Result<(), Lbp16Error> {
        let header = if command.has_address { 4 } else { 2 };
        let needed = header + data;
        if self.len + needed > MAX_DATAGRAM_BYTES {
            return Err(Lbp16Error::Full {
                needed,
                free: MAX_DATAGRAM_BYTES - self.len,
            });
        }
        self.buf[self.len..self.len + 2].copy_from_slice(&command.word().to_le_bytes());
        if command.has_address {
            self.buf[self.len + 2..self.len + 4].copy_from_slice(&address.to_le_bytes());
        }
        self.len += header;
        Ok(())
    }
}

/// One command of a received datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Request<'d> {
    /// The command.
    pub command: Command,
    /// Its address, if it carried one.
    pub address: Option<u16>,
    /// A write's data (empty for a read).
    pub data: &'d [u8],
}

/// The commands of a received datagram, in order (what a card does with them).
pub struct Requests<'d> {
    bytes: &'d [u8],
    at: usize,
}

impl<'d> Requests<'d> {
    /// Walks `bytes`.
    pub fn new(bytes: &'d [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'d [u8], Lbp16Error> {
        let rest = self.bytes.len() - self.at;
        if rest < n {
            return Err(Lbp16Error::Truncated {
                at: self.at,
                needed: n - rest,
            });
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
}

impl<'d> Iterator for Requests<'d> {
    type Item = Result<Request<'d>, Lbp16Error>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.at >= self.bytes.len() {
            return None;
        }
        let result = (|| {
            let w = self.take(2)?;
            let command = Command::from_word(u16::from_le_bytes([w[0], w[1]]))?;
            let address = if command.has_address {
                let a = self.take(2)?;
                Some(u16::from_le_bytes([a[0], a[1]]))
            } else {
                None
            };
            let data = if command.write {
                self.take(command.data_bytes())?
            } else {
                &[][..]
            };
            Ok(Request {
                command,
                address,
                data,
            })
        })();
        if result.is_err() {
            // Nothing after a malformed command can be trusted.
            self.at = self.bytes.len();
        }
        Some(result)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The command words hm2_eth uses, computed by hand from the macros of `lbp16.h` (L45-95):
    // CMD_READ_HOSTMOT2_ADDR32_INCR(n) = LBP16_ADDR | LBP16_SPACE_HM2 | LBP16_ARGS_32BIT |
    // LBP16_ADDR_AUTO_INC | n = 0x4000 | 0x0000 | 0x0200 | 0x0080 | n.
    #[test]
    fn command_words_are_those_of_lbp16_h() {
        assert_eq!(Command::read_hostmot2(1).word(), 0x4281);
        assert_eq!(Command::write_hostmot2(1).word(), 0xC281);
        assert_eq!(Command::read_hostmot2(127).word(), 0x42FF);
        // CMD_READ_BOARD_INFO_ADDR16_INCR(8): 0x4000 | 0x1C00 | 0x0100 | 0x0080 | 8.
        assert_eq!(
            Command::new(false, Space::BoardInfo, ElementSize::Bits16, 8).word(),
            0x5D88
        );
        // CMD_WRITE_TIMER_ADDR16_INCR(2): 0x8000 | 0x4000 | 0x1000 | 0x0100 | 0x0080 | 2.
        assert_eq!(
            Command::new(true, Space::Timer, ElementSize::Bits16, 2).word(),
            0xD182
        );
        // CMD_READ_TIMER_ADDR16_INCR(4) and fetch_hwaddr's literal 0x4983 (hm2_eth.c L801):
        // EEPROM space, 16 bits, auto-increment, 3 words.
        assert_eq!(
            Command::new(false, Space::Timer, ElementSize::Bits16, 4).word(),
            0x5184
        );
        assert_eq!(
            Command::new(false, Space::Eeprom, ElementSize::Bits16, 3).word(),
            0x4983
        );
        // CMD_READ_COMM_CTRL_ADDR16(1): no auto-increment: 0x4000 | 0x1800 | 0x0100 | 1.
        let c = Command {
            auto_increment: false,
            ..Command::new(false, Space::CommControl, ElementSize::Bits16, 1)
        };
        assert_eq!(c.word(), 0x5901);
        for word in [0x4281u16, 0xC2FF, 0x5D88, 0xD182, 0x5184, 0x4983, 0x5901] {
            assert_eq!(Command::from_word(word).unwrap().word(), word);
        }
    }

    // §1.2: the cookie read is `81 42 00 01`, a watchdog pet `81 C2 00 0E 00 00 00 5A`,
    // hm2_eth_reset's bite `81 C2 00 0C 01 00 00 00` (hm2_eth.c L1061-1072).
    #[test]
    fn packets_are_little_endian_on_the_wire() {
        let mut d = Datagram::new();
        let slot = d.read_registers(0x0100, 1).unwrap();
        assert_eq!(d.as_bytes(), &[0x81, 0x42, 0x00, 0x01]);
        assert_eq!(slot, ReadSlot { offset: 0, len: 4 });
        assert_eq!(slot.u32_at(&[0xFE, 0xCA, 0xAA, 0x55], 0), Some(0x55AA_CAFE));
        d.clear();
        d.write_registers(0x0E00, &[0x5A00_0000]).unwrap();
        assert_eq!(
            d.as_bytes(),
            &[0x81, 0xC2, 0x00, 0x0E, 0x00, 0x00, 0x00, 0x5A]
        );
        d.clear();
        d.write_registers(0x0C00, &[1]).unwrap();
        assert_eq!(
            d.as_bytes(),
            &[0x81, 0xC2, 0x00, 0x0C, 0x01, 0x00, 0x00, 0x00]
        );
        assert_eq!(d.reply_len(), 0, "a write is not answered");
    }

    #[test]
    fn reads_and_writes_batch_into_one_datagram_and_the_reply_is_sliced_in_order() {
        let mut d = Datagram::new();
        let a = d.read_registers(0x3600, 6).unwrap();
        d.write_registers(0x4100, &[0x0800_0000; 6]).unwrap();
        let b = d.read_registers(0x1000, 3).unwrap();
        assert_eq!(a, ReadSlot { offset: 0, len: 24 });
        assert_eq!(
            b,
            ReadSlot {
                offset: 24,
                len: 12
            }
        );
        assert_eq!(d.reply_len(), 36);
        assert_eq!(d.as_bytes().len(), 4 + (4 + 24) + 4);
        let requests: Vec<_> = Requests::new(d.as_bytes())
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(requests.len(), 3);
        assert_eq!(requests[0].address, Some(0x3600));
        assert_eq!(requests[0].command.count, 6);
        assert!(requests[1].command.write);
        assert_eq!(requests[1].data.len(), 24);
        assert_eq!(&requests[1].data[..4], &[0, 0, 0, 8]);
        assert_eq!(requests[2].address, Some(0x1000));
    }

    #[test]
    fn a_full_datagram_and_bad_counts_are_refused() {
        let mut d = Datagram::new();
        // 127 registers = 508 bytes of reply each: the third does not fit in 1400.
        d.read_registers(0, 127).unwrap();
        d.read_registers(0, 127).unwrap();
        assert!(matches!(
            d.read_registers(0, 127),
            Err(Lbp16Error::Full { .. })
        ));
        assert_eq!(
            d.read_registers(0, 0),
            Err(Lbp16Error::BadCount { count: 0 })
        );
        assert_eq!(
            d.write_registers(0, &[0; 128]),
            Err(Lbp16Error::BadCount { count: 128 })
        );
        let mut w = Datagram::new();
        for _ in 0..2 {
            w.write_registers(0, &[0; 127]).unwrap();
        }
        assert!(matches!(
            w.write_registers(0, &[0; 127]),
            Err(Lbp16Error::Full { .. })
        ));
    }

    #[test]
    fn malformed_datagrams_are_named_and_end_the_walk() {
        // A write of two registers with only one register's data.
        let bytes = [0x82, 0xC2, 0x00, 0x41, 1, 2, 3, 4];
        let mut r = Requests::new(&bytes);
        assert_eq!(
            r.next(),
            Some(Err(Lbp16Error::Truncated { at: 4, needed: 4 }))
        );
        assert_eq!(r.next(), None);
        // Space 5.
        let bytes = 0x5481u16.to_le_bytes();
        assert!(matches!(
            Requests::new(&bytes).next(),
            Some(Err(Lbp16Error::UnknownSpace { word: 0x5481 }))
        ));
        // Count 0.
        let bytes = 0x4280u16.to_le_bytes();
        assert!(matches!(
            Requests::new(&bytes).next(),
            Some(Err(Lbp16Error::ZeroCount { .. }))
        ));
        // An odd trailing byte.
        let bytes = [0x81, 0x42, 0x00, 0x01, 0x81];
        let all: Vec<_> = Requests::new(&bytes).collect();
        assert!(all[0].is_ok());
        assert_eq!(all[1], Err(Lbp16Error::Truncated { at: 4, needed: 1 }));
    }
}
