//! The emulated 7I97T: the hostmot2 register file behind LBP16, with the modules' behaviour as
//! LinuxCNC's driver and Mesa's regmap describe it (§ numbers of
//! `docs/mesa-hostmot2-sources.md`): the IDROM, the watchdog that bites, the I/O ports whose
//! direction registers decide whether a module drives its pins, the encoders' counters and index
//! latch, the PWM generators' duty, the SSR outputs, the input multiplexer, and the smart-serial
//! port with its 7I73 ([`crate::remote`]).
//!
//! The card knows nothing of the arm: its pins are [`PinsIn`] (what the world drives into it)
//! and [`PinsOut`] (what it drives), exchanged by [`crate::arm_side`].

use crate::remote::Remote7i73;
use puma_mesa::hostmot2::{self, encoder, inmux, ioport, pwmgen, ssr, watchdog};
use puma_mesa::idrom::{discover, CardLayout, Idrom, Needs};
use puma_mesa::lbp16::{Lbp16Error, Requests, Space, MAX_DATAGRAM_BYTES};

/// Encoder channels and PWM generators of the card.
pub const CHANNELS: usize = 6;

/// What the world drives into the card's pins.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PinsIn {
    /// Each encoder's count (the quadrature decoder's result for the motor's angle; wraps at
    /// 16 bits).
    pub encoder_counts: [u16; CHANNELS],
    /// An index pulse has passed since the card last armed the channel's latch, and the count
    /// there.
    pub index_passed: [Option<u16>; CHANNELS],
    /// Current flows through each isolated input.
    pub inputs_on: u16,
    /// The 7I73's analog inputs (V).
    pub remote_analog_v: [f64; 8],
}

/// What the card drives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PinsOut {
    /// Each analog output (V): the filtered PWM in offset mode, 50 % = 0 V.
    pub analog_v: [f64; CHANNELS],
    /// Each analog output's enable line is active (its /ENA pin driven low).
    pub enabled: [bool; CHANNELS],
    /// Each solid-state relay is closed.
    pub relays: [bool; CHANNELS],
    /// Channels whose index latch was armed since the last exchange (the world reports the
    /// next index pulse after it).
    pub latch_armed: [bool; CHANNELS],
    /// The watchdog has bitten.
    pub watchdog_bitten: bool,
}

/// The MAC address the emulated card answers with (locally administered).
pub const MAC: [u8; 6] = [0x02, 0x00, 0x7A, 0x97, 0x00, 0x01];

/// The emulated card.
pub struct Card {
    regs: Box<[u32]>,
    layout: CardLayout,
    /// The info area's board name (space 7), NUL padded as `hm2_eth.c` L1492 compares it.
    board_name: [u8; 16],
    /// Timer space: the scratch words of the sequence check (§1.5).
    timer_scratch: [u8; 32],
    analog_full_scale_v: f64,
    last_pet_ns: u64,
    bitten: bool,
    latch_armed: [bool; CHANNELS],
    last_counts: [u16; CHANNELS],
    count_stamps: [u16; CHANNELS],
    remote: Remote7i73,
    now_ns: u64,
    /// Datagrams answered, malformed ones refused.
    pub datagrams: u64,
    /// Malformed datagrams (not answered).
    pub malformed: u64,
}

const PWM_PINS: [usize; CHANNELS] = [0, 1, 2, 3, 4, 6];
/// The /ENA pin of each analog output: AN_ENA0..3 is driven by PWM0's enable alone (IO 8), 4 and
/// 5 have their own (IO 5, IO 7) (§4.5).
const ENABLE_PINS: [usize; CHANNELS] = [8, 8, 8, 8, 5, 7];
const ENABLE_BITS: [usize; CHANNELS] = [0, 0, 0, 0, 4, 5];
const SSR_PINS: [usize; CHANNELS] = [19, 20, 21, 22, 23, 24];

impl Card {
    /// A card with the stock 7I97T firmware (`Idrom::stock_7i97t`) and a 7I73 on its RS-422
    /// port; its analog outputs reach `analog_full_scale_v` at full duty.
    pub fn new(analog_full_scale_v: f64) -> Self {
        let idrom = Idrom::stock_7i97t();
        let all = Needs {
            encoders: 6,
            pwm_generators: 6,
            ssr_outputs: 6,
            inputs: 16,
            sserial_channels: 1,
        };
        let layout = discover(&idrom, &all).expect("the stock layout serves the arm");
        let mut regs = vec![0u32; 0x10000 / 4].into_boxed_slice();
        regs[(hostmot2::ADDR_IOCOOKIE / 4) as usize] = hostmot2::IOCOOKIE;
        for (i, chunk) in hostmot2::CONFIGNAME.chunks(4).enumerate() {
            regs[(hostmot2::ADDR_CONFIGNAME / 4) as usize + i] =
                u32::from_le_bytes(chunk.try_into().unwrap());
        }
        regs[(hostmot2::ADDR_IDROM_OFFSET / 4) as usize] = hostmot2::STOCK_IDROM_ADDRESS as u32;
        let mut board_name = [0u8; 16];
        board_name[..5].copy_from_slice(b"7I97T");
        let mut card = Self {
            regs,
            layout,
            board_name,
            timer_scratch: [0; 32],
            analog_full_scale_v,
            last_pet_ns: 0,
            bitten: false,
            latch_armed: [false; CHANNELS],
            last_counts: [0; CHANNELS],
            count_stamps: [0; CHANNELS],
            remote: Remote7i73::new(),
            now_ns: 0,
            datagrams: 0,
            malformed: 0,
        };
        card.serve_idrom(&idrom);
        // Power-on: the watchdog disabled until the driver sets it (§5), the input multiplexer
        // scanning 16 inputs (MaxBit 15, read only; §6.3), every PWM at 50 %.
        card.set(
            card.layout.watchdog.register(watchdog::REG_TIMER, 0),
            watchdog::TIMER_DISABLED,
        );
        card.set(card.layout.inmux.register(inmux::REG_CONTROL, 0), 15);
        card
    }

    /// Answers discovery with `idrom` (its behaviour stays the stock firmware's).
    pub fn serve_idrom(&mut self, idrom: &Idrom) {
        let base = hostmot2::STOCK_IDROM_ADDRESS as usize / 4;
        self.regs[base..0x0800 / 4].fill(0);
        for (i, chunk) in idrom.header.to_bytes().chunks(4).enumerate() {
            self.regs[base + i] = u32::from_le_bytes(chunk.try_into().unwrap());
        }
        let md = base + idrom.header.offset_to_modules as usize / 4;
        for (i, m) in idrom.modules.iter().enumerate() {
            self.regs[md + 3 * i..md + 3 * i + 3].copy_from_slice(&m.to_words());
        }
        let pins = base + idrom.header.offset_to_pins as usize / 4;
        for (i, p) in idrom.pins.iter().enumerate() {
            if let Some(r) = self.regs.get_mut(pins + i) {
                *r = p.to_word();
            }
        }
    }

    /// The addresses the card's IDROM gives.
    pub fn layout(&self) -> &CardLayout {
        &self.layout
    }

    fn get(&self, address: u16) -> u32 {
        self.regs[(address / 4) as usize]
    }

    fn set(&mut self, address: u16, value: u32) {
        self.regs[(address / 4) as usize] = value;
    }

    /// Whether the watchdog has bitten.
    pub fn bitten(&self) -> bool {
        self.bitten
    }

    /// Lets time pass: the watchdog bites when it has not been petted within its timeout.
    pub fn advance(&mut self, now_ns: u64) {
        self.now_ns = now_ns;
        let timer = self.get(self.layout.watchdog.register(watchdog::REG_TIMER, 0));
        if timer & watchdog::TIMER_DISABLED == 0 && !self.bitten {
            let timeout = watchdog::timeout_ns(timer, self.layout.clock_low_hz);
            if now_ns.saturating_sub(self.last_pet_ns) > timeout {
                self.bite();
            }
        }
    }

    /// "All watchdog does is clear GPIO DDR, and OpenDrain registers setting all GPIO to inputs
    /// (high with pullups)" (regmap L133-135): every module's outputs stop reaching their pins.
    fn bite(&mut self) {
        self.bitten = true;
        self.set(
            self.layout.watchdog.register(watchdog::REG_STATUS, 0),
            watchdog::STATUS_BITTEN,
        );
        for port in 0..self.layout.ioport.instances as usize {
            self.set(self.layout.ioport.register(ioport::REG_DDR, port), 0);
            self.set(self.layout.ioport.register(ioport::REG_OPEN_DRAIN, port), 0);
        }
    }

    /// Whether `pin` is an output driven by its module (direction and alternate source set).
    fn module_drives(&self, pin: usize) -> bool {
        let (port, bit) = (pin / 17, pin % 17);
        let ddr = self.get(self.layout.ioport.register(ioport::REG_DDR, port));
        let alt = self.get(self.layout.ioport.register(ioport::REG_ALT_SOURCE, port));
        (ddr >> bit) & 1 == 1 && (alt >> bit) & 1 == 1
    }

    /// Takes the world's side of the pins in.
    pub fn sense(&mut self, pins: &PinsIn) {
        let l = self.layout;
        // The timestamp count, at ClockLow / (TSDiv + 2) (regmap L707-712).
        let tsdiv = self.get(l.encoders.register(encoder::REG_TIMESTAMP_DIV, 0)) & 0xFFFF;
        let tsc = ((self.now_ns as u128 * l.clock_low_hz as u128 / 1_000_000_000)
            / (tsdiv as u128 + 2)) as u16;
        self.set(
            l.encoders.register(encoder::REG_TIMESTAMP_COUNT, 0),
            tsc as u32,
        );
        for ch in 0..CHANNELS {
            let count = pins.encoder_counts[ch];
            if count != self.last_counts[ch] {
                self.count_stamps[ch] = tsc;
                self.last_counts[ch] = count;
            }
            self.set(
                l.encoders.register(encoder::REG_COUNTER, ch),
                count as u32 | (self.count_stamps[ch] as u32) << 16,
            );
            let control_addr = l.encoders.register(encoder::REG_LATCH_CONTROL, ch);
            let mut control = self.get(control_addr) & encoder::CONTROL_MASK;
            // Index latch with JustOnce: the count at the index into bits 31:16, bit 4 cleared
            // (encoder.c L831-855; §3.3).
            if control & encoder::LATCH_ON_INDEX != 0 {
                if let Some(at) = pins.index_passed[ch] {
                    control &= !encoder::LATCH_ON_INDEX;
                    control |= (at as u32) << 16;
                } else {
                    control |= self.get(control_addr) & 0xFFFF_0000;
                }
            } else {
                control |= self.get(control_addr) & 0xFFFF_0000;
            }
            self.set(control_addr, control);
        }
        // The isolated inputs read low while current flows; the driver's global invert turns
        // them into true-when-on (inmux.c L389-393).
        let control = self.get(l.inmux.register(inmux::REG_CONTROL, 0));
        let raw: u16 = !pins.inputs_on;
        let filtered = if control & inmux::CONTROL_GLOBAL_INVERT != 0 {
            !raw
        } else {
            raw
        };
        self.set(l.inmux.register(inmux::REG_RAW, 0), raw as u32);
        self.set(l.inmux.register(inmux::REG_FILTERED, 0), filtered as u32);
        self.remote.sense(&pins.remote_analog_v);
    }

    /// What the card drives now.
    pub fn drive(&mut self) -> PinsOut {
        let l = self.layout;
        let mut out = PinsOut {
            watchdog_bitten: self.bitten,
            latch_armed: std::mem::take(&mut self.latch_armed),
            ..PinsOut::default()
        };
        let enables = self.get(l.pwmgen.register(pwmgen::REG_ENABLE, 0));
        let rate_enabled = self.get(l.ssr.register(ssr::REG_RATE, 0)) & ssr::RATE_ENABLE != 0;
        let relays = self.get(l.ssr.register(ssr::REG_DATA, 0));
        for ch in 0..CHANNELS {
            if self.module_drives(PWM_PINS[ch]) {
                out.analog_v[ch] = self.pwm_volts(ch);
            }
            // /ENA is active low: a pin not driven floats high (pulled up): disabled.
            out.enabled[ch] =
                self.module_drives(ENABLE_PINS[ch]) && (enables >> ENABLE_BITS[ch]) & 1 == 1;
            out.relays[ch] =
                self.module_drives(SSR_PINS[ch]) && rate_enabled && (relays >> ch) & 1 == 1;
        }
        out
    }

    /// The filtered output of PWM generator `ch` (V): duty = value / 2^width, 16.16 fixed point
    /// when dithered (§4.2-4.4); offset mode's 50 % is 0 V.
    fn pwm_volts(&self, ch: usize) -> f64 {
        let l = self.layout;
        let mode = self.get(l.pwmgen.register(pwmgen::REG_MODE, ch));
        let value = self.get(l.pwmgen.register(pwmgen::REG_VALUE, ch));
        let bits = 9 + (mode & 0b11);
        puma_mesa::pwm::volts_of(
            value,
            self.analog_full_scale_v,
            bits,
            mode & pwmgen::MODE_DITHER != 0,
        )
    }

    /// Answers one datagram: executes its commands in order and writes the reply (the data of
    /// every read, concatenated) into `reply`; returns the reply's length (0: no reads, no
    /// reply). A malformed datagram is not executed at all.
    pub fn handle(
        &mut self,
        datagram: &[u8],
        reply: &mut [u8; MAX_DATAGRAM_BYTES],
    ) -> Result<usize, Lbp16Error> {
        // Validate the whole datagram before acting on any of it.
        let mut reply_len = 0;
        for r in Requests::new(datagram) {
            let r = r.inspect_err(|_| self.malformed += 1)?;
            if !r.command.write {
                reply_len += r.command.data_bytes();
            }
        }
        if reply_len > MAX_DATAGRAM_BYTES {
            self.malformed += 1;
            return Err(Lbp16Error::Full {
                needed: reply_len,
                free: MAX_DATAGRAM_BYTES,
            });
        }
        let mut at = 0;
        let mut pointer = [0u16; 8];
        for r in Requests::new(datagram).flatten() {
            let c = r.command;
            let space = space_index(c.space);
            let mut address = r.address.unwrap_or(pointer[space]);
            let step = if c.auto_increment {
                c.size.bytes() as u16
            } else {
                0
            };
            for e in 0..c.count as usize {
                let n = c.size.bytes();
                if c.write {
                    self.write_element(c.space, address, &r.data[e * n..e * n + n]);
                } else {
                    self.read_element(c.space, address, &mut reply[at..at + n]);
                    at += n;
                }
                address = address.wrapping_add(step);
            }
            pointer[space] = address;
        }
        self.datagrams += 1;
        Ok(at)
    }

    fn read_element(&mut self, space: Space, address: u16, out: &mut [u8]) {
        match space {
            Space::HostMot2 => {
                let word = self.read_register(address & !3);
                let bytes = word.to_le_bytes();
                let off = (address & 3) as usize;
                for (i, b) in out.iter_mut().enumerate() {
                    *b = *bytes.get(off + i).unwrap_or(&0);
                }
            }
            Space::BoardInfo => copy_from(&self.board_name, address, out),
            // The MAC at EEPROM 0x0002, as fetch_hwaddr reads it (hm2_eth.c L798-816): the
            // driver reverses the six bytes.
            Space::Eeprom => {
                let mut eeprom = [0u8; 16];
                for i in 0..6 {
                    eeprom[2 + i] = MAC[5 - i];
                }
                copy_from(&eeprom, address, out)
            }
            Space::Timer => copy_from(&self.timer_scratch, address, out),
            // Comm control: packet counters LinuxCNC reads and never uses (§1.5).
            Space::CommControl => {
                let mut status = [0u8; 32];
                status[8..10].copy_from_slice(&(self.datagrams as u16).to_le_bytes());
                copy_from(&status, address, out)
            }
            Space::EthernetChip | Space::FpgaFlash => out.fill(0),
        }
    }

    fn write_element(&mut self, space: Space, address: u16, data: &[u8]) {
        match space {
            // Registers are written whole; narrower writes are not used by hostmot2 drivers.
            Space::HostMot2 if data.len() == 4 => {
                self.write_register(address & !3, u32::from_le_bytes(data.try_into().unwrap()));
            }
            Space::Timer => {
                let a = address as usize;
                if a + data.len() <= self.timer_scratch.len() {
                    self.timer_scratch[a..a + data.len()].copy_from_slice(data);
                }
            }
            // The board's name, MAC and flash are not written by the driver here.
            _ => {}
        }
    }

    fn read_register(&mut self, address: u16) -> u32 {
        if let Some(s) = self.layout.sserial {
            if let Some(v) = self.remote.read(&s, address) {
                return v;
            }
        }
        let l = self.layout;
        if l.inmux.register(inmux::REG_CONTROL, 0) == address {
            // MaxBit is read only.
            return (self.get(address) & !inmux::CONTROL_MAX_BIT_MASK) | 15;
        }
        for port in 0..l.ioport.instances as usize {
            if address == l.ioport.register(ioport::REG_DATA, port) {
                return self.pin_levels(port);
            }
        }
        self.get(address)
    }

    /// The levels of a port's pins: outputs as driven, inputs pulled up.
    fn pin_levels(&self, port: usize) -> u32 {
        let l = self.layout;
        let ddr = self.get(l.ioport.register(ioport::REG_DDR, port));
        let latch = self.get(l.ioport.register(ioport::REG_DATA, port));
        ((latch & ddr) | !ddr) & 0x1FFFF
    }

    fn write_register(&mut self, address: u16, value: u32) {
        let l = self.layout;
        if let Some(s) = l.sserial {
            if self.remote.write(&s, address, value) {
                return;
            }
        }
        if address == l.watchdog.register(watchdog::REG_RESET, 0) {
            if value & 0xFF00_0000 == watchdog::PET {
                self.last_pet_ns = self.now_ns;
            }
            return;
        }
        if address == l.watchdog.register(watchdog::REG_STATUS, 0) {
            // Writing 0 clears "has bitten" (watchdog.c L244-245); the pins stay inputs until
            // the driver writes the directions again.
            if value & watchdog::STATUS_BITTEN == 0 {
                self.bitten = false;
                self.last_pet_ns = self.now_ns;
            }
            self.set(address, value & watchdog::STATUS_BITTEN);
            return;
        }
        if address == l.watchdog.register(watchdog::REG_TIMER, 0) {
            self.last_pet_ns = self.now_ns;
        }
        if address == l.inmux.register(inmux::REG_CONTROL, 0) {
            self.set(address, (value & !inmux::CONTROL_MAX_BIT_MASK) | 15);
            return;
        }
        for ch in 0..CHANNELS {
            if address == l.encoders.register(encoder::REG_COUNTER, ch) {
                // "Writes to counter register clear the counter" (regmap L656-658): the world's
                // counter is the arm's; the driver here never writes it.
                return;
            }
            if address == l.encoders.register(encoder::REG_LATCH_CONTROL, ch) {
                let old = self.get(address);
                let mut control = value & encoder::CONTROL_MASK & !encoder::QUADRATURE_ERROR;
                // Bit 15 written 1 clears the error; written 0 keeps it.
                if value & encoder::QUADRATURE_ERROR == 0 {
                    control |= old & encoder::QUADRATURE_ERROR;
                }
                if control & encoder::LATCH_ON_INDEX != 0 && old & encoder::LATCH_ON_INDEX == 0 {
                    self.latch_armed[ch] = true;
                }
                self.set(address, control | (old & 0xFFFF_0000));
                return;
            }
        }
        // Writes to the IDROM and the cookie are ignored (read only).
        if (hostmot2::ADDR_IOCOOKIE..0x0800).contains(&address) {
            return;
        }
        self.set(address, value);
    }

    /// Sets an encoder's quadrature-error flag (a lost edge on a noisy line).
    pub fn inject_quadrature_error(&mut self, ch: usize) {
        let a = self
            .layout
            .encoders
            .register(encoder::REG_LATCH_CONTROL, ch);
        let v = self.get(a);
        self.set(a, v | encoder::QUADRATURE_ERROR);
    }
}

fn space_index(space: Space) -> usize {
    space.code() as usize
}

fn copy_from(area: &[u8], address: u16, out: &mut [u8]) {
    for (i, b) in out.iter_mut().enumerate() {
        *b = *area.get(address as usize + i).unwrap_or(&0);
    }
}
