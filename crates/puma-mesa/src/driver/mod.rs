//! The driver: the 7I97T + 7I73 behind [`ArmIo`]. At start it identifies the card, reads its
//! IDROM, refuses one that lacks what the wiring needs ([`crate::idrom::discover`]), sets every
//! module up as LinuxCNC's hostmot2 does and starts the 7I73. Then each tick is one datagram
//! each way: the read (encoders, index latches, inputs, watchdog status, the 7I73's process
//! data, the sequence counters) answered by the card; the write (analog outputs, enables,
//! relays, index re-arms, the watchdog's pet, the 7I73's next transfer) unanswered. Lost
//! packets are counted; [`CardSettings::lost_packets_fault`] consecutive lost ticks are
//! [`IoError::LinkLost`]. The card's own watchdog is the second safety layer: if the loop stops
//! petting it, the card drops the enables by itself; the driver reports it in
//! [`RawInputs::card_watchdog_bitten`] until the supervisor's reset calls
//! [`ArmIo::reset_fault`].

mod card_clock;
pub mod link;
pub mod remote;

use crate::hostmot2::{self, encoder, inmux, ioport, pwmgen, ssr, watchdog};
use crate::idrom::{
    check_inputs, discover, CardLayout, DiscoveryError, Idrom, IdromHeader, ModuleDescriptor,
    PinDescriptor,
};
use crate::lbp16::{Command, Datagram, ElementSize, Lbp16Error, ReadSlot, Space, UDP_PORT};
use crate::pwm;
use crate::wiring::{CardSettings, Wiring};
use card_clock::CardClock;
use link::{Link, LinkError, LinkStats, Sequence};
use puma_hw::{
    ArmIo, Conversion, CycleClock, IoConfig, IoError, RawInputs, RawOutputs, WallClock, N_JOINTS,
};
use remote::{AnalogInput, Remote, RemoteError, INTERFACE_REGISTERS};
use std::net::{SocketAddr, SocketAddrV4};
use std::time::Duration;
use thiserror::Error;

/// Why the driver could not start.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StartError {
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The card is not a 7I97(T).
    #[error("the card at {card} is {name:?}, not a 7I97T")]
    NotA7i97 {
        /// The card.
        card: SocketAddr,
        /// Its name.
        name: String,
    },
    /// Its firmware cannot drive the arm.
    #[error("the card at {card}: {reason}")]
    Discovery {
        /// The card.
        card: SocketAddr,
        /// Why (in the message, not a separate source: one line says it once).
        reason: DiscoveryError,
    },
    /// The 7I73.
    #[error(transparent)]
    Remote(#[from] RemoteError),
    /// The PWM frequency cannot be set on this card's clock.
    #[error("PWM frequency {frequency_hz} Hz: not reachable with 9-12 bit PWM on a {clock_high_hz} Hz clock")]
    PwmFrequency {
        /// Asked.
        frequency_hz: u32,
        /// The card's high clock.
        clock_high_hz: u32,
    },
    /// A datagram could not be built.
    #[error(transparent)]
    Protocol(#[from] Lbp16Error),
}

/// Where a tick's read data lands in the reply.
#[derive(Debug, Clone, Copy)]
struct ReadSlots {
    counters: ReadSlot,
    controls: ReadSlot,
    inputs: ReadSlot,
    watchdog: ReadSlot,
    timestamp: ReadSlot,
    remote: ReadSlot,
    sequence: Sequence,
}

/// The card, found and set up.
pub struct MesaArm {
    link: Link,
    layout: CardLayout,
    card: CardSettings,
    wiring: Wiring,
    conversion: Conversion,
    pwm_bits: u32,
    dither: bool,
    remote: Remote,
    pots: [AnalogInput; N_JOINTS],
    read: Datagram,
    slots: ReadSlots,
    write: Datagram,
    clock: WallClock,
    card_clock: CardClock,
    last: RawInputs,
    /// Index latched since the loop last cleared it, and the count there.
    latched: [Option<u32>; N_JOINTS],
    /// Encoder channels whose index latch is armed and has not latched yet.
    pending: [bool; 6],
    /// The control words must be written again (a re-arm, or a write the card lost).
    controls_dirty: bool,
    consecutive_lost: u32,
    lost_writes_seen: u64,
    remote_failures: u64,
    bitten: bool,
    /// The watchdog's timer is set (by the first write after start or after a reset).
    watchdog_armed: bool,
}

/// Pins of the ports (17 per connector, §8.1).
const PINS_PER_PORT: usize = 17;

impl MesaArm {
    /// Connects to the card at `address` (port 27181 unless given), sets it up for `wiring`,
    /// with the arm's I/O constants `io` (DAC and ADC ranges).
    pub fn connect(address: SocketAddr, wiring: Wiring, io: &IoConfig) -> Result<Self, StartError> {
        let mut link = Link::open(address)?;
        let card = link.card();
        // Identification: the board name of the info area (hm2_eth.c L1206-1212, L1465, L1492).
        let mut d = Datagram::new();
        let name_slot = d.read(
            Command::new(false, Space::BoardInfo, ElementSize::Bits16, 8),
            0,
        )?;
        let reply = link.transact(&d, Duration::from_millis(200), 5)?;
        let name_bytes = name_slot.bytes(reply).unwrap_or(&[]);
        let name: String = name_bytes
            .iter()
            .take_while(|&&b| b != 0)
            .map(|&b| b as char)
            .collect();
        if name != "7I97T" && name != "7I97" {
            return Err(StartError::NotA7i97 { card, name });
        }
        let idrom = read_idrom(&mut link).map_err(|e| match e {
            ReadIdromError::Link(l) => StartError::Link(l),
            ReadIdromError::Discovery(reason) => StartError::Discovery { card, reason },
        })?;
        let needs = wiring.needs();
        let layout =
            discover(&idrom, &needs).map_err(|reason| StartError::Discovery { card, reason })?;
        let inmux_control = read_word(&mut link, layout.inmux.register(inmux::REG_CONTROL, 0))?;
        check_inputs(inmux_control, &needs)
            .map_err(|reason| StartError::Discovery { card, reason })?;
        let (dds, pwm_bits) = pwm::rate_dds(wiring.card.pwm_frequency_hz, layout.clock_high_hz)
            .ok_or(StartError::PwmFrequency {
                frequency_hz: wiring.card.pwm_frequency_hz,
                clock_high_hz: layout.clock_high_hz,
            })?;
        let dither = layout.pwmgen.version >= 1;
        setup_modules(&mut link, &layout, &idrom, dds, pwm_bits, dither, &wiring)?;
        let port = layout.sserial.ok_or(StartError::Discovery {
            card,
            reason: DiscoveryError::Missing {
                function: "smart serial",
                needed: 1,
                found: 0,
            },
        })?;
        let remote = Remote::start(&mut link, port)?;
        let mut pots = [AnalogInput {
            bit: 0,
            bits: 1,
            full_scale_v: 1.0,
        }; N_JOINTS];
        for (j, w) in wiring.joint.iter().enumerate() {
            pots[j] = remote.input(w.pot_input)?;
        }
        let (read, slots) = build_read(&layout, &remote)?;
        let arm = Self {
            link,
            layout,
            card: wiring.card,
            wiring,
            conversion: Conversion::new(io),
            pwm_bits,
            dither,
            remote,
            pots,
            read,
            slots,
            write: Datagram::new(),
            clock: WallClock::new(),
            card_clock: CardClock::new(layout.clock_low_hz, timestamp_divider(&layout)),
            last: RawInputs::default(),
            latched: [None; N_JOINTS],
            // The set-up armed every latch.
            pending: [true; 6],
            controls_dirty: false,
            consecutive_lost: 0,
            lost_writes_seen: 0,
            remote_failures: 0,
            bitten: false,
            watchdog_armed: false,
        };
        // The watchdog stays disabled until the loop's first write sets it (as hm2's
        // watchdog.c L215-237 does): whatever the loop does between this and its first tick
        // (its log, its thread set-up) is not a stall.
        Ok(arm)
    }

    /// The default address: the card's factory IP on the LBP16 port.
    pub fn default_address() -> SocketAddr {
        SocketAddr::V4(SocketAddrV4::new(crate::lbp16::DEFAULT_BOARD_IP, UDP_PORT))
    }

    /// What the link has seen.
    pub fn link_stats(&self) -> LinkStats {
        self.link.stats
    }

    /// Ticks whose 7I73 transfer failed (the pots keep their last reading).
    pub fn remote_failures(&self) -> u64 {
        self.remote_failures
    }

    /// The card's layout.
    pub fn layout(&self) -> &CardLayout {
        &self.layout
    }

    /// The 7I73's serial number.
    pub fn remote_serial(&self) -> u32 {
        self.remote.serial
    }

    /// The watchdog's timer for the wiring's timeout.
    fn watchdog_timer(&self) -> u32 {
        watchdog::timer_for(
            (self.card.watchdog_timeout_ms * 1e6) as u64,
            self.layout.clock_low_hz,
        )
    }

    /// A tick's inputs from its reply. `trust_latches`: the last write reached the card (a
    /// lost re-arm would leave an old latch looking new).
    fn decode(&mut self, reply: &[u8], trust_latches: bool) -> Result<RawInputs, IoError> {
        let s = self.slots;
        let word = |slot: ReadSlot, i: usize| slot.u32_at(reply, i).unwrap_or(0);
        // A bitten watchdog: the card still reads its inputs; its outputs are off until the
        // supervisor's reset (reset_fault).
        let bitten = word(s.watchdog, 0) & watchdog::STATUS_BITTEN != 0;
        self.bitten |= bitten;
        let mut inputs = RawInputs {
            // When the card sampled, on its own clock, kept on the host's (card_clock.rs).
            timestamp_ns: self.card_clock.stamp(
                word(s.timestamp, 0) as u16,
                self.clock.ns_at(self.link.last_read_sent),
            ),
            card_watchdog_bitten: bitten,
            ..RawInputs::default()
        };
        let filtered = word(s.inputs, 0);
        let on = |input: u8| (filtered >> input) & 1 == 1;
        for (j, w) in self.wiring.joint.iter().enumerate() {
            let ch = w.encoder as usize;
            inputs.encoder_counts[j] = word(s.counters, ch) & 0xFFFF;
            let control = word(s.controls, ch);
            if control & encoder::QUADRATURE_ERROR != 0 {
                return Err(IoError::Encoder {
                    joint: j + 1,
                    detail: "quadrature error (an edge sequence the card could not decode)",
                });
            }
            // Armed (bit 4 written) and the card has cleared it: the index latched its count in
            // bits 31:16 (encoder.c L831-855).
            if trust_latches && self.pending[ch] && control & encoder::LATCH_ON_INDEX == 0 {
                self.pending[ch] = false;
                self.latched[j] = Some(control >> 16);
            }
            if let Some(at) = self.latched[j] {
                inputs.index_latched[j] = true;
                inputs.index_latch_counts[j] = at;
            }
            inputs.amplifier_fault[j] = on(w.amplifier_fault_input);
        }
        let level = |w: crate::wiring::InputWiring| on(w.input) != w.active_low;
        inputs.arm_power_on = level(self.wiring.inputs.arm_power_on);
        inputs.estop_pressed = level(self.wiring.inputs.estop_pressed);
        // The 7I73: the previous tick's DoIt done (command register 0) and no channel failed
        // (data bits 7:0, sserial.c L1759-1775); else the pots keep their last reading.
        let command = word(s.remote, 0);
        let failed = word(s.remote, 1) & 0xFF;
        if command == 0 && failed == 0 {
            let mut interface = [0u32; INTERFACE_REGISTERS];
            for (k, r) in interface
                .iter_mut()
                .enumerate()
                .take(self.remote.read_registers)
            {
                *r = word(s.remote, 2 + k);
            }
            for j in 0..N_JOINTS {
                let volts = self.pots[j].volts(&interface) / self.wiring.pots.divider;
                inputs.pot_adc[j] = self.conversion.volts_to_adc(volts);
            }
        } else {
            self.remote_failures += 1;
            inputs.pot_adc = self.last.pot_adc;
        }
        Ok(inputs)
    }
}

fn read_word(link: &mut Link, address: u16) -> Result<u32, LinkError> {
    let mut d = Datagram::new();
    let slot = d.read_registers(address, 1)?;
    let reply = link.transact(&d, Duration::from_millis(200), 5)?;
    Ok(slot.u32_at(reply, 0).unwrap_or(0))
}

fn read_words(link: &mut Link, address: u16, count: usize) -> Result<Vec<u32>, LinkError> {
    let mut out = Vec::with_capacity(count);
    let mut at = address;
    while out.len() < count {
        let n = (count - out.len()).min(crate::lbp16::MAX_COUNT as usize);
        let mut d = Datagram::new();
        let slot = d.read_registers(at, n)?;
        let reply = link.transact(&d, Duration::from_millis(200), 5)?;
        out.extend((0..n).map(|i| slot.u32_at(reply, i).unwrap_or(0)));
        at = at.wrapping_add(4 * n as u16);
    }
    Ok(out)
}

enum ReadIdromError {
    Link(LinkError),
    Discovery(DiscoveryError),
}

impl From<LinkError> for ReadIdromError {
    fn from(e: LinkError) -> Self {
        ReadIdromError::Link(e)
    }
}

/// The cookie, the configuration name and the IDROM (`hostmot2.c` L1480-1523, L660-843;
/// `pins.c` L718-818).
fn read_idrom(link: &mut Link) -> Result<Idrom, ReadIdromError> {
    let head = read_words(link, hostmot2::ADDR_IOCOOKIE, 4)?;
    if head[0] != hostmot2::IOCOOKIE {
        return Err(ReadIdromError::Discovery(DiscoveryError::BadCookie {
            found: head[0],
        }));
    }
    let mut name = [0u8; 8];
    name[..4].copy_from_slice(&head[1].to_le_bytes());
    name[4..].copy_from_slice(&head[2].to_le_bytes());
    if &name != hostmot2::CONFIGNAME {
        return Err(ReadIdromError::Discovery(DiscoveryError::BadConfigName {
            found: String::from_utf8_lossy(&name).into_owned(),
        }));
    }
    let base = (head[3] & 0xFFFF) as u16;
    let words = read_words(link, base, hostmot2::IDROM_HEADER_BYTES / 4)?;
    let mut bytes = [0u8; hostmot2::IDROM_HEADER_BYTES];
    for (i, w) in words.iter().enumerate() {
        bytes[4 * i..4 * i + 4].copy_from_slice(&w.to_le_bytes());
    }
    let header = IdromHeader::parse(&bytes);
    if header.io_width > 1000 {
        return Err(ReadIdromError::Discovery(DiscoveryError::BadHeader(
            format!("io_width {} over 1000", header.io_width),
        )));
    }
    let md_words = read_words(
        link,
        base.wrapping_add(header.offset_to_modules as u16),
        3 * hostmot2::MAX_MODULE_DESCRIPTORS,
    )?;
    let modules = md_words
        .chunks(3)
        .map(|w| ModuleDescriptor::from_words([w[0], w[1], w[2]]))
        .take_while(|m| m.gtag != 0)
        .collect();
    let pins = read_words(
        link,
        base.wrapping_add(header.offset_to_pins as u16),
        header.io_width as usize,
    )?
    .into_iter()
    .map(PinDescriptor::from_word)
    .collect();
    Ok(Idrom {
        header,
        modules,
        pins,
    })
}

/// Every module set up as LinuxCNC's `hm2_force_write` does, the I/O ports' directions last
/// (`hostmot2.c` L1826-1851, `ioport.c` L528-539): PWM at 0 V with the enables off, the
/// encoders filtered with their index latches armed, the relays off, the inputs' invert on.
fn setup_modules(
    link: &mut Link,
    l: &CardLayout,
    idrom: &Idrom,
    dds: u32,
    bits: u32,
    dither: bool,
    wiring: &Wiring,
) -> Result<(), LinkError> {
    let mut d = Datagram::new();
    // The watchdog disabled while the card is set up.
    d.write_registers(
        l.watchdog.register(watchdog::REG_TIMER, 0),
        &[watchdog::TIMER_DISABLED],
    )?;
    let zero = pwm::value_word(0.0, wiring.card.analog_full_scale_v, bits, dither);
    d.write_registers(l.pwmgen.register(pwmgen::REG_PWM_RATE, 0), &[dds])?;
    d.write_registers(l.pwmgen.register(pwmgen::REG_PDM_RATE, 0), &[0])?;
    d.write_registers(
        l.pwmgen.register(pwmgen::REG_MODE, 0),
        &[pwm::mode_word(bits, dither); 6],
    )?;
    d.write_registers(l.pwmgen.register(pwmgen::REG_VALUE, 0), &[zero; 6])?;
    d.write_registers(l.pwmgen.register(pwmgen::REG_ENABLE, 0), &[0])?;
    // Encoders: 2 MHz timestamps, LinuxCNC's 8 MHz mux sampling, the 15-clock filter
    // (encoder.c L159-184, L258-262, L707).
    d.write_registers(
        l.encoders.register(encoder::REG_TIMESTAMP_DIV, 0),
        &[timestamp_divider(l)],
    )?;
    d.write_registers(
        l.encoders.register(encoder::REG_FILTER_RATE, 0),
        &[(l.clock_low_hz / 8_000_000).saturating_sub(2)],
    )?;
    d.write_registers(
        l.encoders.register(encoder::REG_LATCH_CONTROL, 0),
        &[encoder::FILTER
            | encoder::LATCH_ON_INDEX
            | encoder::INDEX_JUSTONCE
            | encoder::QUADRATURE_ERROR; 6],
    )?;
    // Relays off, driven at 1 MHz (ssr.c L229-267).
    d.write_registers(l.ssr.register(ssr::REG_DATA, 0), &[0])?;
    d.write_registers(
        l.ssr.register(ssr::REG_RATE, 0),
        &[(l.clock_low_hz / (2 * ssr::DEFAULT_RATE_HZ)).saturating_sub(2) | ssr::RATE_ENABLE],
    )?;
    d.write_registers(
        l.inmux.register(inmux::REG_CONTROL, 0),
        &[inmux::CONTROL_GLOBAL_INVERT],
    )?;
    link.send(&d)?;
    write_directions(link, l, idrom)
}

/// The I/O ports: every pin with a module function given to it, the module's outputs driven
/// (`pins.c` L943-1033). After a watchdog bite the directions are cleared and must be written
/// again.
fn write_directions(link: &mut Link, l: &CardLayout, idrom: &Idrom) -> Result<(), LinkError> {
    let ports = l.ioport.instances as usize;
    let mut alt = vec![0u32; ports];
    let mut ddr = vec![0u32; ports];
    for (i, p) in idrom.pins.iter().enumerate() {
        let (port, bit) = (i / PINS_PER_PORT, i % PINS_PER_PORT);
        if p.sec_tag != 0 && port < ports {
            alt[port] |= 1 << bit;
            if p.sec_pin & 0x80 != 0 {
                ddr[port] |= 1 << bit;
            }
        }
    }
    let mut d = Datagram::new();
    d.write_registers(
        l.ioport.register(ioport::REG_OUTPUT_INVERT, 0),
        &vec![0; ports],
    )?;
    d.write_registers(
        l.ioport.register(ioport::REG_OPEN_DRAIN, 0),
        &vec![0; ports],
    )?;
    d.write_registers(l.ioport.register(ioport::REG_ALT_SOURCE, 0), &alt)?;
    d.write_registers(l.ioport.register(ioport::REG_DDR, 0), &ddr)?;
    link.send(&d)
}

/// The tick's read datagram, built once (only its read counter changes).
/// TSDiv for the encoders' 2 MHz timestamp count, LinuxCNC's default (`encoder.c` L258-262).
fn timestamp_divider(l: &CardLayout) -> u32 {
    l.clock_low_hz / 2_000_000 - 2
}

fn build_read(l: &CardLayout, remote: &Remote) -> Result<(Datagram, ReadSlots), Lbp16Error> {
    let mut d = Datagram::new();
    let counters = d.read_registers(l.encoders.register(encoder::REG_COUNTER, 0), 6)?;
    let controls = d.read_registers(l.encoders.register(encoder::REG_LATCH_CONTROL, 0), 6)?;
    let inputs = d.read_registers(l.inmux.register(inmux::REG_FILTERED, 0), 1)?;
    let watchdog = d.read_registers(l.watchdog.register(watchdog::REG_STATUS, 0), 1)?;
    // When the card sampled (card_clock.rs).
    let timestamp = d.read_registers(l.encoders.register(encoder::REG_TIMESTAMP_COUNT, 0), 1)?;
    // The 7I73: command and data registers, then the channel's interface registers.
    let p = remote.port;
    let cmd = d.read_registers(p.register(hostmot2::sserial::REG_COMMAND, 0), 1)?;
    let data = d.read_registers(p.register(hostmot2::sserial::REG_DATA, 0), 1)?;
    let mut remote_slot = ReadSlot {
        offset: cmd.offset,
        len: cmd.len + data.len,
    };
    for k in 0..remote.read_registers.max(1) {
        let s = d.read_registers(p.register(hostmot2::sserial::REG_INTERFACE0 + k, 0), 1)?;
        remote_slot.len += s.len;
    }
    let sequence = Link::append_read_sequence(&mut d)?;
    Ok((
        d,
        ReadSlots {
            counters,
            controls,
            inputs,
            watchdog,
            timestamp,
            remote: remote_slot,
            sequence,
        },
    ))
}

impl ArmIo for MesaArm {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        let timeout = Duration::from_micros(self.card.reply_timeout_us);
        let sequence = self.slots.sequence;
        let reply = match self.link.tick_read(&mut self.read, &sequence, timeout) {
            Ok(r) => r.map(|r| {
                let mut copy = [0u8; crate::lbp16::MAX_DATAGRAM_BYTES];
                copy[..r.len()].copy_from_slice(r);
                (copy, r.len())
            }),
            Err(e) => return Err(IoError::Device(e.to_string())),
        };
        let lost_write = self.link.lost_writes() != self.lost_writes_seen;
        self.lost_writes_seen = self.link.lost_writes();
        match reply {
            Some((bytes, n)) if !lost_write => {
                self.consecutive_lost = 0;
                let inputs = self.decode(&bytes[..n], true)?;
                self.last = inputs;
                Ok(inputs)
            }
            other => {
                self.consecutive_lost += 1;
                if self.consecutive_lost >= self.card.lost_packets_fault {
                    return Err(IoError::LinkLost {
                        consecutive: self.consecutive_lost,
                        limit: self.card.lost_packets_fault,
                    });
                }
                // The reply came but the last write was lost: its inputs are good, its latches
                // not (a re-arm may be among what was lost: written again).
                if let Some((bytes, n)) = other {
                    self.controls_dirty = true;
                    let inputs = self.decode(&bytes[..n], false)?;
                    self.last = inputs;
                    return Ok(inputs);
                }
                // Lost: the last inputs again, with their own time stamp.
                Ok(self.last)
            }
        }
    }

    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError> {
        let l = self.layout;
        let fs = self.card.analog_full_scale_v;
        let mut values = [pwm::value_word(0.0, fs, self.pwm_bits, self.dither); 6];
        for (j, w) in self.wiring.joint.iter().enumerate() {
            let volts = self.conversion.dac_to_volts(outputs.dac_codes[j]);
            let volts = if w.analog_out_invert { -volts } else { volts };
            values[w.analog_out as usize] = pwm::value_word(volts, fs, self.pwm_bits, self.dither);
            if outputs.clear_index_latch[j] {
                self.latched[j] = None;
                self.pending[w.encoder as usize] = true;
                self.controls_dirty = true;
            }
        }
        let enables = if outputs.amplifiers_enabled { 0x3F } else { 0 };
        let mut relays = 0u32;
        if outputs.brakes_released {
            relays |= 1 << self.wiring.outputs.brake_release;
        }
        if outputs.amplifiers_enabled {
            relays |= 1 << self.wiring.outputs.amplifier_power;
        }
        let timer = self.watchdog_timer();
        let d = &mut self.write;
        d.clear();
        let build = (|| -> Result<(), Lbp16Error> {
            d.write_registers(l.pwmgen.register(pwmgen::REG_VALUE, 0), &values)?;
            d.write_registers(l.pwmgen.register(pwmgen::REG_ENABLE, 0), &[enables])?;
            d.write_registers(l.ssr.register(ssr::REG_DATA, 0), &[relays])?;
            // The control words only when they change (as hm2's encoder.c L206-210): each
            // channel still waiting keeps bit 4, a latched one is not armed again.
            if self.controls_dirty {
                let mut controls = [encoder::FILTER | encoder::INDEX_JUSTONCE; 6];
                for (c, pending) in controls.iter_mut().zip(self.pending) {
                    if pending {
                        *c |= encoder::LATCH_ON_INDEX;
                    }
                }
                d.write_registers(
                    l.encoders.register(encoder::REG_LATCH_CONTROL, 0),
                    &controls,
                )?;
            }
            if !self.watchdog_armed {
                // The first write: "has bitten" cleared, the timeout set, then petted.
                d.write_registers(l.watchdog.register(watchdog::REG_STATUS, 0), &[0])?;
                d.write_registers(l.watchdog.register(watchdog::REG_TIMER, 0), &[timer])?;
            }
            d.write_registers(
                l.watchdog.register(watchdog::REG_RESET, 0),
                &[watchdog::PET],
            )?;
            let cmd = self.remote.port.register(hostmot2::sserial::REG_COMMAND, 0);
            d.write_registers(cmd, &[hostmot2::sserial::CMD_DOIT | 1 << remote::CHANNEL])?;
            Ok(())
        })();
        build
            .and_then(|_| self.link.append_write_sequence(&mut self.write))
            .map_err(|e| IoError::Device(e.to_string()))?;
        self.link
            .tick_write(&self.write)
            .map_err(|e| IoError::Device(e.to_string()))?;
        self.controls_dirty = false;
        self.watchdog_armed = true;
        Ok(())
    }

    fn reset_fault(&mut self) -> Result<(), IoError> {
        if !self.bitten {
            return Ok(());
        }
        // The bite cleared the directions: outputs safe first, then the ports again, then the
        // watchdog (hm2_watchdog_write's recovery, watchdog.c L256-280).
        self.watchdog_armed = true;
        self.write_outputs(&RawOutputs::SAFE)?;
        let idrom = read_idrom(&mut self.link).map_err(|e| match e {
            ReadIdromError::Link(l) => IoError::Device(l.to_string()),
            ReadIdromError::Discovery(d) => IoError::Device(d.to_string()),
        })?;
        write_directions(&mut self.link, &self.layout, &idrom)
            .map_err(|e| IoError::Device(e.to_string()))?;
        // The next write sets the watchdog again (and clears "has bitten").
        self.watchdog_armed = false;
        self.bitten = false;
        Ok(())
    }
}

/// A real card runs on the wall clock; its inputs are stamped with the same clock.
impl CycleClock for MesaArm {
    fn now_ns(&self) -> u64 {
        self.clock.now_ns()
    }

    fn wait_until(&mut self, deadline_ns: u64) {
        self.clock.wait_until(deadline_ns)
    }

    fn wall_instant(&self, deadline_ns: u64) -> Option<std::time::Instant> {
        self.clock.wall_instant(deadline_ns)
    }

    fn plant_waits_for_loop(&self) -> bool {
        false
    }
}
