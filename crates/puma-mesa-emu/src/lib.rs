//! # puma-mesa-emu: the Mesa 7I97T + 7I73, emulated at the protocol level
//!
//! A UDP server on loopback that answers LBP16 as the card does, with a register file, the stock
//! firmware's IDROM and the modules' behaviour as LinuxCNC's hostmot2 driver and Mesa's regmap
//! describe them; its physical side is the simulated arm of `puma-sim`. The real driver
//! (`puma-mesa`'s) then runs the whole stack over real UDP, with no card on the desk:
//!
//! * [`card`]: the register file and the modules (watchdog, I/O ports, encoders, PWM, SSR,
//!   input multiplexer);
//! * [`remote`]: the smart-serial port and the 7I73 with the potentiometers;
//! * [`arm_side`]: the simulated arm wired to the card's pins by the lab's wiring file;
//! * [`server`]: the UDP thread, the arm in wall time, faults of the link.
//!
//! What it cannot tell: the timing of a real card and network, the analog filter's ripple and
//! delay, the 7I73's real process-data layout (not in any public source; see [`remote`]).

#![deny(missing_docs)]

pub mod arm_side;
pub mod card;
pub mod remote;
pub mod server;

pub use server::{Emulator, EmulatorStatus, LinkFaults};
