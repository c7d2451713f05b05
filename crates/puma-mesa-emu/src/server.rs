//! The emulator as a UDP server: the card on a loopback port, the simulated arm moving in wall
//! time behind it. One thread: it waits for a datagram at most [`POLL`], then lets the arm and
//! the card's watchdog catch up with the wall clock, takes the arm's signals in, answers the
//! datagram and puts the card's outputs on the arm. Faults of the link (lost requests, lost or
//! reordered replies) can be injected between the driver and the card.

use crate::arm_side::ArmSide;
use crate::card::{Card, PinsOut};
use puma_mesa::lbp16::MAX_DATAGRAM_BYTES;
use puma_mesa::wiring::Wiring;
use puma_sim::SimulatedArm;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The longest the thread waits for a datagram before the arm and the watchdog move on.
pub const POLL: Duration = Duration::from_micros(200);

/// Faults of the link between the driver and the card.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkFaults {
    /// Every n-th datagram from the driver is lost before the card sees it.
    pub drop_request_every: Option<u32>,
    /// Every n-th reply of the card is lost.
    pub drop_reply_every: Option<u32>,
    /// Every n-th reply is held back and sent after the next one (reordering).
    pub swap_reply_every: Option<u32>,
}

/// What the emulator has seen and done, and the card's pins now.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EmulatorStatus {
    /// Datagrams received.
    pub received: u64,
    /// Datagrams answered or executed.
    pub executed: u64,
    /// Malformed datagrams (not executed).
    pub malformed: u64,
    /// Requests lost by [`LinkFaults`].
    pub requests_dropped: u64,
    /// Replies lost by [`LinkFaults`].
    pub replies_dropped: u64,
    /// Replies reordered by [`LinkFaults`].
    pub replies_swapped: u64,
    /// The card's outputs as last driven.
    pub pins: PinsOut,
    /// Times the watchdog bit.
    pub bites: u64,
    /// The arm's signals as the card last took them in.
    pub arm_inputs: puma_hw::RawInputs,
    /// What the card's outputs amounted to at the arm.
    pub arm_outputs: puma_hw::RawOutputs,
    /// The arm's true joint angles (rad).
    pub true_q_rad: [f64; 6],
    /// The arm's true encoder counts from its joint zeros ([`SimulatedArm::true_counts`]), at
    /// the instant the card last took its inputs in: what a perfect calibration measures
    /// against.
    pub true_counts: [i64; 6],
    /// The arm's time (s).
    pub arm_time_s: f64,
}

/// A running emulator.
pub struct Emulator {
    address: SocketAddr,
    stop: Arc<AtomicBool>,
    status: Arc<Mutex<EmulatorStatus>>,
    faults: Arc<Mutex<LinkFaults>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Emulator {
    /// Starts the card on `bind` (127.0.0.1:0 for any free port) with `arm` wired to it.
    pub fn start(
        bind: SocketAddr,
        arm: SimulatedArm,
        wiring: Wiring,
        faults: LinkFaults,
    ) -> std::io::Result<Self> {
        Self::start_with(bind, arm, wiring, faults, None)
    }

    /// As [`Emulator::start`], the card answering discovery with `idrom` instead of the stock
    /// one (a firmware that lacks something, a malformed table), its behaviour unchanged.
    pub fn start_with(
        bind: SocketAddr,
        arm: SimulatedArm,
        wiring: Wiring,
        faults: LinkFaults,
        idrom: Option<puma_mesa::idrom::Idrom>,
    ) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_read_timeout(Some(POLL))?;
        let address = socket.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let status = Arc::new(Mutex::new(EmulatorStatus::default()));
        let mut card = Card::new(wiring.card.analog_full_scale_v);
        if let Some(idrom) = &idrom {
            card.serve_idrom(idrom);
        }
        let side = ArmSide::new(arm, wiring);
        let faults = Arc::new(Mutex::new(faults));
        let thread = {
            let (stop, status, faults) = (stop.clone(), status.clone(), faults.clone());
            std::thread::Builder::new()
                .name("mesa-emulator".into())
                .spawn(move || serve(socket, card, side, &faults, &stop, &status))?
        };
        Ok(Self {
            address,
            stop,
            status,
            faults,
            thread: Some(thread),
        })
    }

    /// Where the card listens.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Changes the link's faults from now on.
    pub fn set_link_faults(&self, faults: LinkFaults) {
        *self.faults.lock().unwrap_or_else(|e| e.into_inner()) = faults;
    }

    /// A snapshot of the status.
    pub fn status(&self) -> EmulatorStatus {
        *self.status.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Stops the card; returns its last status.
    pub fn stop(mut self) -> EmulatorStatus {
        self.shutdown();
        self.status()
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn every(n: Option<u32>, count: u64) -> bool {
    matches!(n, Some(n) if n > 0 && count.is_multiple_of(n as u64))
}

fn serve(
    socket: UdpSocket,
    mut card: Card,
    mut side: ArmSide,
    faults: &Mutex<LinkFaults>,
    stop: &AtomicBool,
    status: &Mutex<EmulatorStatus>,
) {
    let start = Instant::now();
    let mut buf = [0u8; MAX_DATAGRAM_BYTES + 64];
    let mut reply = [0u8; MAX_DATAGRAM_BYTES];
    let mut held: Option<(Vec<u8>, SocketAddr)> = None;
    let mut s = EmulatorStatus::default();
    let mut was_bitten = false;
    let mut replies = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let received = socket.recv_from(&mut buf);
        let faults = *faults.lock().unwrap_or_else(|e| e.into_inner());
        let now_ns = start.elapsed().as_nanos() as u64;
        side.advance_to(now_ns);
        card.advance(now_ns);
        side.sense(&mut card);
        if let Ok((n, peer)) = received {
            s.received += 1;
            if every(faults.drop_request_every, s.received) {
                s.requests_dropped += 1;
            } else {
                match card.handle(&buf[..n], &mut reply) {
                    Ok(len) => {
                        s.executed += 1;
                        if len > 0 {
                            replies += 1;
                            if every(faults.drop_reply_every, replies) {
                                s.replies_dropped += 1;
                            } else if every(faults.swap_reply_every, replies) && held.is_none() {
                                held = Some((reply[..len].to_vec(), peer));
                                s.replies_swapped += 1;
                            } else {
                                let _ = socket.send_to(&reply[..len], peer);
                                if let Some((late, to)) = held.take() {
                                    let _ = socket.send_to(&late, to);
                                }
                            }
                        }
                    }
                    // A malformed datagram is not answered: the driver counts it lost.
                    Err(_) => s.malformed += 1,
                }
            }
        }
        let pins = card.drive();
        side.actuate(&pins);
        if card.bitten() && !was_bitten {
            s.bites += 1;
        }
        was_bitten = card.bitten();
        s.pins = pins;
        s.arm_inputs = *side.last_inputs();
        s.arm_outputs = *side.last_outputs();
        s.true_q_rad = side.arm().true_q().into();
        s.true_counts = std::array::from_fn(|i| side.arm().true_counts(i));
        s.arm_time_s = now_ns as f64 * 1e-9;
        if let Ok(mut shared) = status.lock() {
            *shared = s;
        }
    }
}
