//! Which arm a command drives (`--io`): the simulated arm (`sim`, the default), a Mesa 7I97T
//! card on the network (`mesa:ADDRESS[,wiring=FILE]`), or that card's emulator with the
//! simulated arm behind it (`mesa-emulator[,wiring=FILE]`: the whole stack through the real
//! driver over UDP on loopback). [`Arm`] is any of them behind `ArmIo` and `CycleClock`, so the
//! servo loop and everything above it are the same for all three.

use crate::setup::simulated_arm;
use anyhow::{bail, Context};
use puma_hw::{ArmIo, CycleClock, IoConfig, IoError, RawInputs, RawOutputs};
use puma_mesa::driver::MesaArm;
use puma_mesa::wiring::Wiring;
use puma_mesa_emu::{Emulator, LinkFaults};
use puma_model::ArmParams;
use puma_sim::{Pacing, SimOptions, SimulatedArm, TruthSample};
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;

/// The `--io` choice.
#[derive(Debug, Clone, PartialEq)]
pub enum IoSelection {
    /// The simulated arm, in process.
    Sim,
    /// A 7I97T at this address (port 27181 unless given), with this wiring file (the sample's
    /// without one).
    Mesa {
        /// The card.
        address: SocketAddr,
        /// The wiring file.
        wiring: Option<PathBuf>,
    },
    /// The emulated 7I97T on loopback, the simulated arm behind it.
    MesaEmulator {
        /// The wiring file.
        wiring: Option<PathBuf>,
    },
}

impl IoSelection {
    /// The wiring file's contents, or the sample.
    pub fn wiring(&self) -> anyhow::Result<Wiring> {
        match self {
            IoSelection::Sim => Ok(Wiring::sample()),
            IoSelection::Mesa { wiring, .. } | IoSelection::MesaEmulator { wiring } => match wiring
            {
                Some(path) => Ok(Wiring::from_file(path)?),
                None => Ok(Wiring::sample()),
            },
        }
    }
}

impl std::str::FromStr for IoSelection {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let mut parts = text.split(',');
        let head = parts.next().unwrap_or("");
        let mut wiring = None;
        for option in parts {
            match option.split_once('=') {
                Some(("wiring", path)) if !path.is_empty() => wiring = Some(PathBuf::from(path)),
                _ => {
                    return Err(format!(
                        "{text:?}: unknown option {option:?} (the only option is wiring=FILE)"
                    ))
                }
            }
        }
        match head {
            "sim" if wiring.is_none() => Ok(IoSelection::Sim),
            "sim" => Err(format!("{text:?}: the simulated arm takes no wiring file")),
            "mesa-emulator" => Ok(IoSelection::MesaEmulator { wiring }),
            _ => {
                let Some(address) = head.strip_prefix("mesa:") else {
                    return Err(format!(
                        "{text:?}: expected sim, mesa:ADDRESS[,wiring=FILE] or mesa-emulator[,wiring=FILE]"
                    ));
                };
                let address = address
                    .parse::<SocketAddr>()
                    .or_else(|_| address.parse::<IpAddr>().map(|ip| SocketAddr::new(ip, puma_mesa::lbp16::UDP_PORT)))
                    .map_err(|_| format!("{text:?}: {address:?} is not an IP address (the card's, e.g. 192.168.1.121)"))?;
                Ok(IoSelection::Mesa { address, wiring })
            }
        }
    }
}

/// A card and, when emulated, its emulator (kept running as long as the arm is).
pub struct MesaRig {
    driver: MesaArm,
    emulator: Option<Emulator>,
}

impl MesaRig {
    /// The driver.
    pub fn driver(&self) -> &MesaArm {
        &self.driver
    }

    /// The emulator, when the card is emulated.
    pub fn emulator(&self) -> Option<&Emulator> {
        self.emulator.as_ref()
    }
}

/// The arm a command drives.
pub enum Arm {
    /// The simulated arm.
    Sim(Box<SimulatedArm>),
    /// A 7I97T, real or emulated.
    Mesa(Box<MesaRig>),
}

impl Arm {
    /// Opens the arm `selection` names: the simulated arm `plant` with `options` (directly, or
    /// behind the emulator, which advances it in wall time itself: its pacing is the emulator's),
    /// or a card (refused with faults to inject: a real arm has none to take). `loop_io` is the
    /// I/O constants the loop converts with (the driver's DAC and ADC ranges).
    pub fn open(
        selection: &IoSelection,
        plant: &ArmParams,
        options: SimOptions,
        loop_io: &IoConfig,
    ) -> anyhow::Result<Arm> {
        Self::open_tapped(selection, plant, options, loop_io, None).map(|(arm, _)| arm)
    }

    /// As [`Arm::open`], with the simulated arm's truth tapped ([`SimulatedArm::tap_truth`],
    /// a ring of `truth_capacity` samples) where there is a simulated arm: what simulated
    /// cameras picture. A real card has none (`None`).
    pub fn open_tapped(
        selection: &IoSelection,
        plant: &ArmParams,
        mut options: SimOptions,
        loop_io: &IoConfig,
        truth_capacity: Option<usize>,
    ) -> anyhow::Result<(Arm, Option<rtrb::Consumer<TruthSample>>)> {
        let simulated = |options: SimOptions| -> anyhow::Result<_> {
            let mut arm = simulated_arm(plant, options)?;
            let truth = truth_capacity.map(|n| arm.tap_truth(n));
            Ok((arm, truth))
        };
        match selection {
            IoSelection::Sim => {
                let (arm, truth) = simulated(options)?;
                Ok((Arm::Sim(Box::new(arm)), truth))
            }
            IoSelection::Mesa { address, .. } => {
                if !options.faults.is_empty() {
                    bail!("--inject: faults are injected into the simulated arm; --io {selection:?} has none");
                }
                let wiring = selection.wiring()?;
                let driver = MesaArm::connect(*address, wiring, loop_io)
                    .with_context(|| format!("--io mesa:{address}"))?;
                let rig = MesaRig {
                    driver,
                    emulator: None,
                };
                Ok((Arm::Mesa(Box::new(rig)), None))
            }
            IoSelection::MesaEmulator { .. } => {
                let wiring = selection.wiring()?;
                options.pacing = Pacing::AsFastAsPossible;
                let (arm, truth) = simulated(options)?;
                let emulator = Emulator::start(
                    "127.0.0.1:0".parse().expect("a socket address"),
                    arm,
                    wiring.clone(),
                    LinkFaults::default(),
                )
                .context("--io mesa-emulator: starting the emulated card")?;
                let driver = MesaArm::connect(emulator.address(), wiring, loop_io)
                    .context("--io mesa-emulator: the driver against the emulated card")?;
                let rig = MesaRig {
                    driver,
                    emulator: Some(emulator),
                };
                Ok((Arm::Mesa(Box::new(rig)), truth))
            }
        }
    }

    /// The simulated arm, when it is driven directly.
    pub fn simulated(&self) -> Option<&SimulatedArm> {
        match self {
            Arm::Sim(a) => Some(a),
            Arm::Mesa(_) => None,
        }
    }

    /// The card, when there is one.
    pub fn mesa(&self) -> Option<&MesaRig> {
        match self {
            Arm::Mesa(m) => Some(m),
            Arm::Sim(_) => None,
        }
    }

    /// The arm's true joint angles, where it is simulated (directly or behind the emulator).
    pub fn true_q_rad(&self) -> Option<[f64; 6]> {
        match self {
            Arm::Sim(a) => Some(a.true_q().into()),
            Arm::Mesa(m) => m.emulator.as_ref().map(|e| e.status().true_q_rad),
        }
    }

    /// The arm's true encoder counts from its joint zeros, where it is simulated: behind the
    /// emulator, as of the card's last input sample (read the arm's inputs first, at rest).
    pub fn true_counts(&self) -> Option<[i64; 6]> {
        match self {
            Arm::Sim(a) => Some(std::array::from_fn(|i| a.true_counts(i))),
            Arm::Mesa(m) => m.emulator.as_ref().map(|e| e.status().true_counts),
        }
    }
}

impl ArmIo for Arm {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        match self {
            Arm::Sim(a) => a.read_inputs(),
            Arm::Mesa(m) => m.driver.read_inputs(),
        }
    }

    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError> {
        match self {
            Arm::Sim(a) => a.write_outputs(outputs),
            Arm::Mesa(m) => m.driver.write_outputs(outputs),
        }
    }

    fn reset_fault(&mut self) -> Result<(), IoError> {
        match self {
            Arm::Sim(a) => a.reset_fault(),
            Arm::Mesa(m) => m.driver.reset_fault(),
        }
    }
}

impl CycleClock for Arm {
    fn now_ns(&self) -> u64 {
        match self {
            Arm::Sim(a) => a.now_ns(),
            Arm::Mesa(m) => m.driver.now_ns(),
        }
    }

    fn wait_until(&mut self, deadline_ns: u64) {
        match self {
            Arm::Sim(a) => a.wait_until(deadline_ns),
            Arm::Mesa(m) => m.driver.wait_until(deadline_ns),
        }
    }

    fn wall_instant(&self, deadline_ns: u64) -> Option<std::time::Instant> {
        match self {
            Arm::Sim(a) => a.wall_instant(deadline_ns),
            Arm::Mesa(m) => m.driver.wall_instant(deadline_ns),
        }
    }

    fn plant_waits_for_loop(&self) -> bool {
        match self {
            Arm::Sim(a) => a.plant_waits_for_loop(),
            Arm::Mesa(m) => m.driver.plant_waits_for_loop(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn io_selections_parse_and_bad_ones_say_why() {
        assert_eq!("sim".parse::<IoSelection>(), Ok(IoSelection::Sim));
        assert_eq!(
            "mesa:192.168.1.121".parse::<IoSelection>(),
            Ok(IoSelection::Mesa {
                address: "192.168.1.121:27181".parse().unwrap(),
                wiring: None
            })
        );
        assert_eq!(
            "mesa:10.0.0.2:5000,wiring=lab.toml".parse::<IoSelection>(),
            Ok(IoSelection::Mesa {
                address: "10.0.0.2:5000".parse().unwrap(),
                wiring: Some("lab.toml".into())
            })
        );
        assert_eq!(
            "mesa-emulator,wiring=w.toml".parse::<IoSelection>(),
            Ok(IoSelection::MesaEmulator {
                wiring: Some("w.toml".into())
            })
        );
        let e = "mesa:card.local".parse::<IoSelection>().unwrap_err();
        assert!(e.contains("not an IP address"), "{e}");
        let e = "mesa-emulator,speed=3".parse::<IoSelection>().unwrap_err();
        assert!(e.contains("unknown option \"speed=3\""), "{e}");
        let e = "real".parse::<IoSelection>().unwrap_err();
        assert!(e.contains("expected sim, mesa:ADDRESS"), "{e}");
        assert!("sim,wiring=x".parse::<IoSelection>().is_err());
    }
}
