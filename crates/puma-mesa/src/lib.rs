//! # puma-mesa: the Mesa 7I97T card at the protocol level
//!
//! A lab retrofitting a PUMA 560 today buys a Mesa Ethernet card with hostmot2 firmware, as
//! LinuxCNC retrofits do: the 7I97T has the six encoders with index, six analog outputs with
//! enables, isolated inputs, solid-state outputs and a hardware watchdog an arm needs, over
//! plain UDP; a 7I73 smart-serial remote on its RS-422 port reads the potentiometers. This
//! crate is what the driver and its protocol-level emulator share:
//!
//! * [`lbp16`]: the LBP16 protocol: command words, batched datagrams, the reply's layout;
//! * [`hostmot2`]: the firmware's fixed addresses, function tags, module versions and register
//!   bits;
//! * [`idrom`]: discovery: the IDROM's header, module and pin descriptors, checked against
//!   what the arm needs, giving every register address the driver uses;
//! * [`pwm`]: the analog outputs: volts <-> PWM value words in offset mode;
//! * [`driver`]: [`driver::MesaArm`], the card behind `puma-hw`'s `ArmIo`;
//! * [`wiring`]: the lab's wiring file: which channel each of the arm's signals is on.
//!
//! Every constant cites LinuxCNC's hostmot2 driver or Mesa's firmware sources by file and line;
//! `docs/mesa-hostmot2-sources.md` quotes them. The code follows those sources and has run
//! against this project's emulator, not against a physical card.

#![deny(missing_docs)]

pub mod driver;
pub mod hostmot2;
pub mod idrom;
pub mod lbp16;
pub mod pwm;
pub mod wiring;
