//! The lab's wiring file: which channel of the 7I97T and the 7I73 each PUMA signal is on, the
//! polarities, the potentiometers' dividers and the card's timing (`config/mesa_7i97t.toml`
//! is the sample, for a PUMA 560 Mark III arm cable; `docs/hardware.md` its table). The arm's
//! own constants (gear ratios, encoder direction, amplifier volts-to-amps) stay in the I/O
//! constants file (`puma-hw`'s `puma560_io.toml`): this file says only how the card is wired.

use serde::Deserialize;
use std::net::Ipv4Addr;
use thiserror::Error;

/// Joints.
pub const N_JOINTS: usize = 6;
/// The 7I97T's isolated inputs (§6.3: the input multiplexer scans 16).
pub const CARD_INPUTS: u8 = 16;
/// The 7I97T's solid-state outputs (§6.2, §8.2: SSR 0-5).
pub const CARD_OUTPUTS: u8 = 6;
/// The 7I73's analog inputs (`sserial.9` L365: "up to eight").
pub const REMOTE_ANALOG_INPUTS: u8 = 8;
/// The 7I73's analog input range (V; `sserial.9` L365: 0.0 V to 3.3 V).
pub const REMOTE_ANALOG_FULL_SCALE_V: f64 = 3.3;

/// The wiring of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointWiring {
    /// Encoder channel (0-5; the muxed encoders' numbering, TB1/TB2).
    pub encoder: u8,
    /// PWM generator driving the amplifier's input (0-5; TB3).
    pub analog_out: u8,
    /// The amplifier's input is wired reversed: the card's volts are negated.
    #[serde(default)]
    pub analog_out_invert: bool,
    /// The 7I73 analog input of the potentiometer (0-7).
    pub pot_input: u8,
    /// The isolated input of the amplifier's fault line (0-15).
    pub amplifier_fault_input: u8,
}

/// One isolated input and the level that means "true".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputWiring {
    /// Input (0-15).
    pub input: u8,
    /// The signal is true when the input is off (no current through its opto-isolator).
    #[serde(default)]
    pub active_low: bool,
}

/// The card's own settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardSettings {
    /// The card's IP address (its jumpers or EEPROM; 192.168.1.121 by default).
    pub address: Ipv4Addr,
    /// The hardware watchdog's timeout (ms): without a pet for this long the card drops every
    /// enable by itself.
    pub watchdog_timeout_ms: f64,
    /// How long a tick waits for the card's reply (us) before counting the packet lost.
    pub reply_timeout_us: u64,
    /// Consecutive lost packets that are a fault (`io-link-lost`); fewer are counted and the
    /// tick reuses the last inputs.
    pub lost_packets_fault: u32,
    /// PWM frequency of the analog outputs (Hz).
    pub pwm_frequency_hz: u32,
    /// The analog outputs' volts at 100 % duty (offset mode: 50 % is 0 V, 0 % is minus this).
    pub analog_full_scale_v: f64,
}

/// The potentiometers' path to the 7I73.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PotWiring {
    /// Volts at the 7I73 per volt at the potentiometer (the divider that brings the pots'
    /// 0-10 V into the 7I73's 0-3.3 V).
    pub divider: f64,
}

/// The arm's power and safety signals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyInputs {
    /// Arm power is on (the contactor's auxiliary contact).
    pub arm_power_on: InputWiring,
    /// An emergency stop is pressed (the e-stop chain is open).
    pub estop_pressed: InputWiring,
}

/// The solid-state outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outputs {
    /// Releases the brakes of joints 1-3 (the solenoids' supply).
    pub brake_release: u8,
    /// Switches the amplifiers' supply on (beside their enables on the analog outputs).
    pub amplifier_power: u8,
}

/// A whole wiring file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wiring {
    /// The card.
    pub card: CardSettings,
    /// The potentiometers.
    pub pots: PotWiring,
    /// Power and e-stop.
    pub inputs: SafetyInputs,
    /// Brakes and amplifier power.
    pub outputs: Outputs,
    /// Joints 1-6.
    pub joint: Vec<JointWiring>,
}

/// What is wrong with a wiring file; the message names the key.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WiringError {
    /// The file could not be read.
    #[error("{path}: {detail}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        detail: String,
    },
    /// Not valid TOML, or a key missing, unknown or of the wrong type.
    #[error("wiring file: {0}")]
    Syntax(String),
    /// A value outside its range.
    #[error("wiring file: {key} = {value}: {why}")]
    OutOfRange {
        /// The key (`joint 3 encoder`, `card.watchdog_timeout_ms`).
        key: String,
        /// Its value.
        value: String,
        /// The range, or the conflict.
        why: String,
    },
}

/// The sample wiring (`config/mesa_7i97t.toml`), built in.
pub const SAMPLE: &str = include_str!("../config/mesa_7i97t.toml");

impl Wiring {
    /// The sample wiring.
    pub fn sample() -> Self {
        Self::from_toml_str(SAMPLE).expect("the sample wiring file is valid")
    }

    /// Parses and checks a wiring file's text.
    pub fn from_toml_str(text: &str) -> Result<Self, WiringError> {
        let wiring: Wiring =
            toml::from_str(text).map_err(|e| WiringError::Syntax(e.to_string()))?;
        wiring.validate()?;
        Ok(wiring)
    }

    /// Reads and checks a wiring file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, WiringError> {
        let text = std::fs::read_to_string(path).map_err(|e| WiringError::Io {
            path: path.display().to_string(),
            detail: e.to_string(),
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            WiringError::Syntax(d) => WiringError::Syntax(format!("{}: {d}", path.display())),
            other => other,
        })
    }

    /// Checks every channel in range, none used twice, every figure finite and positive.
    pub fn validate(&self) -> Result<(), WiringError> {
        let bad = |key: String, value: String, why: String| {
            Err(WiringError::OutOfRange { key, value, why })
        };
        if self.joint.len() != N_JOINTS {
            return bad(
                "joint".into(),
                self.joint.len().to_string(),
                format!("{N_JOINTS} [[joint]] tables expected"),
            );
        }
        let c = &self.card;
        if !(c.watchdog_timeout_ms.is_finite()
            && c.watchdog_timeout_ms > 0.0
            && c.watchdog_timeout_ms <= 1000.0)
        {
            return bad(
                "card.watchdog_timeout_ms".into(),
                c.watchdog_timeout_ms.to_string(),
                "in (0, 1000] ms".into(),
            );
        }
        if !(10..=100_000).contains(&c.reply_timeout_us) {
            return bad(
                "card.reply_timeout_us".into(),
                c.reply_timeout_us.to_string(),
                "10 to 100000 us".into(),
            );
        }
        if !(1..=1000).contains(&c.lost_packets_fault) {
            return bad(
                "card.lost_packets_fault".into(),
                c.lost_packets_fault.to_string(),
                "1 to 1000".into(),
            );
        }
        if !(1_000..=200_000).contains(&c.pwm_frequency_hz) {
            return bad(
                "card.pwm_frequency_hz".into(),
                c.pwm_frequency_hz.to_string(),
                "1 kHz to 200 kHz".into(),
            );
        }
        if !(c.analog_full_scale_v.is_finite()
            && c.analog_full_scale_v > 0.0
            && c.analog_full_scale_v <= 12.0)
        {
            return bad(
                "card.analog_full_scale_v".into(),
                c.analog_full_scale_v.to_string(),
                "in (0, 12] V".into(),
            );
        }
        if !(self.pots.divider.is_finite() && self.pots.divider > 0.0 && self.pots.divider <= 1.0) {
            return bad(
                "pots.divider".into(),
                self.pots.divider.to_string(),
                "in (0, 1]".into(),
            );
        }
        // Each channel once: (kind, channel) -> the key that took it.
        let mut taken: Vec<(&'static str, u8, String)> = Vec::new();
        let mut take =
            |kind: &'static str, channel: u8, limit: u8, key: String| -> Result<(), WiringError> {
                if channel >= limit {
                    return Err(WiringError::OutOfRange {
                        key,
                        value: channel.to_string(),
                        why: format!("the card has {kind}s 0 to {}", limit - 1),
                    });
                }
                if let Some((_, _, other)) =
                    taken.iter().find(|(k, ch, _)| *k == kind && *ch == channel)
                {
                    return Err(WiringError::OutOfRange {
                        key,
                        value: channel.to_string(),
                        why: format!("{kind} {channel} is already {other}"),
                    });
                }
                taken.push((kind, channel, key));
                Ok(())
            };
        for (i, j) in self.joint.iter().enumerate() {
            let n = i + 1;
            take(
                "encoder",
                j.encoder,
                N_JOINTS as u8,
                format!("joint {n} encoder"),
            )?;
            take(
                "analog output",
                j.analog_out,
                N_JOINTS as u8,
                format!("joint {n} analog_out"),
            )?;
            take(
                "7I73 analog input",
                j.pot_input,
                REMOTE_ANALOG_INPUTS,
                format!("joint {n} pot_input"),
            )?;
            take(
                "input",
                j.amplifier_fault_input,
                CARD_INPUTS,
                format!("joint {n} amplifier_fault_input"),
            )?;
        }
        take(
            "input",
            self.inputs.arm_power_on.input,
            CARD_INPUTS,
            "inputs.arm_power_on".into(),
        )?;
        take(
            "input",
            self.inputs.estop_pressed.input,
            CARD_INPUTS,
            "inputs.estop_pressed".into(),
        )?;
        take(
            "output",
            self.outputs.brake_release,
            CARD_OUTPUTS,
            "outputs.brake_release".into(),
        )?;
        take(
            "output",
            self.outputs.amplifier_power,
            CARD_OUTPUTS,
            "outputs.amplifier_power".into(),
        )?;
        Ok(())
    }

    /// What the arm needs of the card, for discovery.
    pub fn needs(&self) -> crate::idrom::Needs {
        let max_input = self
            .joint
            .iter()
            .map(|j| j.amplifier_fault_input)
            .chain([
                self.inputs.arm_power_on.input,
                self.inputs.estop_pressed.input,
            ])
            .max()
            .unwrap_or(0);
        let max_output = self.outputs.brake_release.max(self.outputs.amplifier_power);
        let max = |f: fn(&JointWiring) -> u8| self.joint.iter().map(f).max().unwrap_or(0) + 1;
        crate::idrom::Needs {
            encoders: max(|j| j.encoder),
            pwm_generators: max(|j| j.analog_out),
            ssr_outputs: max_output + 1,
            inputs: max_input + 1,
            sserial_channels: 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sample_is_valid_and_needs_the_whole_card() {
        let w = Wiring::sample();
        assert_eq!(w.card.address, Ipv4Addr::new(192, 168, 1, 121));
        let n = w.needs();
        assert_eq!(
            (n.encoders, n.pwm_generators, n.sserial_channels),
            (6, 6, 1)
        );
        assert!(n.inputs <= CARD_INPUTS && n.ssr_outputs <= CARD_OUTPUTS);
        // The stock firmware has all of it.
        crate::idrom::discover(&crate::idrom::Idrom::stock_7i97t(), &n).unwrap();
    }

    fn with(edit: impl Fn(&str) -> String) -> Result<Wiring, WiringError> {
        Wiring::from_toml_str(&edit(SAMPLE))
    }

    #[test]
    fn a_bad_wiring_is_refused_naming_the_key() {
        // A channel out of range.
        let e = with(|s| s.replacen("encoder = 2", "encoder = 6", 1)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "wiring file: joint 3 encoder = 6: the card has encoders 0 to 5"
        );
        // A channel taken twice.
        let e = with(|s| s.replacen("pot_input = 1", "pot_input = 0", 1)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "wiring file: joint 2 pot_input = 0: 7I73 analog input 0 is already joint 1 pot_input"
        );
        // An input shared by a joint's fault and the e-stop.
        let e = with(|s| s.replacen("input = 7", "input = 0", 1)).unwrap_err();
        assert!(
            e.to_string()
                .contains("input 0 is already joint 1 amplifier_fault_input"),
            "{e}"
        );
        // Figures.
        let e = with(|s| s.replacen("divider = 0.32", "divider = 1.5", 1)).unwrap_err();
        assert!(
            e.to_string().starts_with("wiring file: pots.divider = 1.5"),
            "{e}"
        );
        let e = with(|s| {
            s.replacen(
                "watchdog_timeout_ms = 10.0",
                "watchdog_timeout_ms = -1.0",
                1,
            )
        })
        .unwrap_err();
        assert!(e.to_string().contains("card.watchdog_timeout_ms"), "{e}");
        // Unknown keys and a missing joint.
        assert!(matches!(
            with(|s| s.replacen("[pots]", "[pots]\nextra = 1", 1)),
            Err(WiringError::Syntax(_))
        ));
        let five = SAMPLE.rsplit_once("[[joint]]").unwrap().0.to_string();
        let e = Wiring::from_toml_str(&five).unwrap_err();
        assert_eq!(
            e.to_string(),
            "wiring file: joint = 5: 6 [[joint]] tables expected"
        );
        assert!(matches!(
            Wiring::from_file(std::path::Path::new("/nonexistent/wiring.toml")),
            Err(WiringError::Io { .. })
        ));
    }
}
