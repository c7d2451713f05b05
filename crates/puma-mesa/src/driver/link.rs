//! The UDP link to the card: one socket connected to it; a datagram with reads sent and its
//! reply awaited, a datagram of writes sent unanswered; the sequence counters hm2_eth adds to
//! detect lost packets (`hm2_eth.c` L919-971, L1129-1160, L1001-1059; §1.5 of
//! `docs/mesa-hostmot2-sources.md`).

use crate::lbp16::{
    Command, Datagram, ElementSize, Lbp16Error, ReadSlot, Space, MAX_DATAGRAM_BYTES,
};
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};
use thiserror::Error;

/// Timer-space address of the read counter's scratch word (`hm2_eth.c` L950).
const READ_COUNT_ADDRESS: u16 = 0x10;
/// Timer-space address of the write counter's scratch word (`hm2_eth.c` L1144).
const WRITE_COUNT_ADDRESS: u16 = 0x14;

/// What the link has seen (counted, never dropped silently).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct LinkStats {
    /// Read datagrams sent.
    pub reads: u64,
    /// Write datagrams sent.
    pub writes: u64,
    /// Ticks whose reply did not come in time.
    pub lost_replies: u64,
    /// Replies of an earlier datagram (late or reordered) discarded.
    pub stale_replies: u64,
    /// Replies of the wrong length discarded.
    pub bad_replies: u64,
    /// Write datagrams the card did not receive (its write counter behind).
    pub lost_writes: u64,
}

/// A failure of the link.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum LinkError {
    /// The socket failed.
    #[error("UDP to the card at {card}: {detail}")]
    Socket {
        /// The card.
        card: SocketAddr,
        /// The error.
        detail: String,
    },
    /// No reply within the time allowed.
    #[error("the card at {card} did not answer within {waited_us} us")]
    NoReply {
        /// The card.
        card: SocketAddr,
        /// The wait (us).
        waited_us: u64,
    },
    /// A datagram could not be built.
    #[error(transparent)]
    Protocol(#[from] Lbp16Error),
}

/// The read and write counters' trailer of a tick's read datagram.
#[derive(Debug, Clone, Copy)]
pub struct Sequence {
    /// Offset of the read counter's data in the datagram (patched each tick).
    read_count_at: usize,
    /// Where the card's copies of both counters come back.
    echo: ReadSlot,
}

/// The socket to one card.
pub struct Link {
    socket: UdpSocket,
    card: SocketAddr,
    reply: [u8; MAX_DATAGRAM_BYTES],
    read_count: u32,
    write_count: u32,
    has_written: bool,
    /// What the link has seen.
    pub stats: LinkStats,
    /// When the last tick's read was sent: the card samples its inputs as it executes the
    /// request, a network hop later, not when the reply is taken in (that adds the driver
    /// thread's own wake-up delay, which would show as velocity noise).
    pub last_read_sent: Instant,
}

impl Link {
    /// Opens a socket to the card.
    pub fn open(card: SocketAddr) -> Result<Self, LinkError> {
        let err = |e: std::io::Error| LinkError::Socket {
            card,
            detail: e.to_string(),
        };
        let local: SocketAddr = if card.ip().is_loopback() {
            "127.0.0.1:0"
        } else {
            "0.0.0.0:0"
        }
        .parse()
        .expect("a socket address");
        let socket = UdpSocket::bind(local).map_err(err)?;
        socket.connect(card).map_err(err)?;
        Ok(Self {
            socket,
            card,
            reply: [0; MAX_DATAGRAM_BYTES],
            read_count: 0,
            write_count: 0,
            has_written: false,
            stats: LinkStats::default(),
            last_read_sent: Instant::now(),
        })
    }

    /// The card's address.
    pub fn card(&self) -> SocketAddr {
        self.card
    }

    fn socket_error(&self, e: std::io::Error) -> LinkError {
        LinkError::Socket {
            card: self.card,
            detail: e.to_string(),
        }
    }

    /// Sends a datagram of reads and waits for its reply (start-up reads: tried `tries` times,
    /// `timeout` each, as hm2_eth's non-real-time reads; `hm2_eth.c` L869-911). The read
    /// counter's trailer is appended to a copy, so that a late or reordered reply of an earlier
    /// read is never taken for this one's; the reply returned holds `d`'s reads only.
    pub fn transact(
        &mut self,
        d: &Datagram,
        timeout: Duration,
        tries: u32,
    ) -> Result<&[u8], LinkError> {
        let mut with_sequence = d.clone();
        let sequence = Self::append_read_sequence(&mut with_sequence)?;
        for _ in 0..tries.max(1) {
            self.read_count = self.read_count.wrapping_add(1);
            with_sequence.patch(sequence.read_count_at, &self.read_count.to_le_bytes());
            self.socket
                .send(with_sequence.as_bytes())
                .map_err(|e| self.socket_error(e))?;
            let deadline = Instant::now() + timeout;
            while let Some(n) = self.receive_until(deadline)? {
                if n != with_sequence.reply_len() {
                    self.stats.bad_replies += 1;
                } else if sequence.echo.u32_at(&self.reply[..n], 0) != Some(self.read_count) {
                    self.stats.stale_replies += 1;
                } else {
                    return Ok(&self.reply[..d.reply_len()]);
                }
            }
            self.stats.lost_replies += 1;
        }
        Err(LinkError::NoReply {
            card: self.card,
            waited_us: timeout.as_micros() as u64 * tries.max(1) as u64,
        })
    }

    /// Sends a datagram nobody answers (writes).
    pub fn send(&mut self, d: &Datagram) -> Result<(), LinkError> {
        self.socket
            .send(d.as_bytes())
            .map_err(|e| self.socket_error(e))?;
        Ok(())
    }

    /// Receives one datagram before `deadline` (`None` when it passes).
    fn receive_until(&mut self, deadline: Instant) -> Result<Option<usize>, LinkError> {
        let now = Instant::now();
        if now >= deadline {
            return Ok(None);
        }
        // A zero timeout would block for ever.
        let wait = (deadline - now).max(Duration::from_micros(1));
        self.socket
            .set_read_timeout(Some(wait))
            .map_err(|e| self.socket_error(e))?;
        match self.socket.recv(&mut self.reply) {
            Ok(n) => Ok(Some(n)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            // A card not yet listening answers a loopback send with ICMP port unreachable.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(None),
            Err(e) => Err(self.socket_error(e)),
        }
    }

    /// Appends the read datagram's trailer: this tick's read counter written to the card's
    /// timer scratch, then both counters read back (`hm2_eth.c` L950-963).
    pub fn append_read_sequence(d: &mut Datagram) -> Result<Sequence, Lbp16Error> {
        let write = Command::new(true, Space::Timer, ElementSize::Bits16, 2);
        let read_count_at = d.as_bytes().len() + 4;
        d.write(write, READ_COUNT_ADDRESS, &[0; 4])?;
        let echo = d.read(
            Command::new(false, Space::Timer, ElementSize::Bits16, 4),
            READ_COUNT_ADDRESS,
        )?;
        Ok(Sequence {
            read_count_at,
            echo,
        })
    }

    /// Appends the write datagram's trailer: the write counter (`hm2_eth.c` L1143-1144).
    pub fn append_write_sequence(&mut self, d: &mut Datagram) -> Result<(), Lbp16Error> {
        self.write_count = self.write_count.wrapping_add(1);
        let write = Command::new(true, Space::Timer, ElementSize::Bits16, 2);
        d.write(write, WRITE_COUNT_ADDRESS, &self.write_count.to_le_bytes())
    }

    /// One tick's read: the datagram (built once, its read counter patched here) sent, replies
    /// of earlier ticks discarded until this one's comes or `timeout` passes. `Ok(None)`: lost.
    pub fn tick_read(
        &mut self,
        d: &mut Datagram,
        sequence: &Sequence,
        timeout: Duration,
    ) -> Result<Option<&[u8]>, LinkError> {
        self.read_count = self.read_count.wrapping_add(1);
        d.patch(sequence.read_count_at, &self.read_count.to_le_bytes());
        self.last_read_sent = Instant::now();
        self.socket
            .send(d.as_bytes())
            .map_err(|e| self.socket_error(e))?;
        self.stats.reads += 1;
        let deadline = Instant::now() + timeout;
        while let Some(n) = self.receive_until(deadline)? {
            if n != d.reply_len() {
                self.stats.bad_replies += 1;
                continue;
            }
            let echoed_read = sequence.echo.u32_at(&self.reply[..n], 0);
            if echoed_read != Some(self.read_count) {
                // A reply to an earlier tick's datagram, late or reordered (hm2_eth.c
                // L1044-1045 receives again).
                self.stats.stale_replies += 1;
                continue;
            }
            let echoed_write = sequence.echo.u32_at(&self.reply[..n], 1);
            if self.has_written && echoed_write != Some(self.write_count) {
                self.stats.lost_writes += 1;
            }
            return Ok(Some(&self.reply[..n]));
        }
        self.stats.lost_replies += 1;
        Ok(None)
    }

    /// Sends one tick's writes (the write counter already appended).
    pub fn tick_write(&mut self, d: &Datagram) -> Result<(), LinkError> {
        self.send(d)?;
        self.stats.writes += 1;
        self.has_written = true;
        Ok(())
    }

    /// Whether the card's echo of the write counter showed the last write lost (checked by
    /// [`Link::tick_read`]; for the caller's consecutive count).
    pub fn lost_writes(&self) -> u64 {
        self.stats.lost_writes
    }
}
