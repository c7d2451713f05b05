//! The physical side of the emulated card: the simulated arm wired to its pins as the lab's
//! wiring file says. The card's analog outputs become the amplifiers' input volts (then the
//! simulated arm's DAC codes), its enables and relays the amplifiers' enable and the brakes; the
//! arm's encoders, index pulses, fault lines, power and e-stop come back as the card's inputs,
//! the potentiometers' volts through their dividers as the 7I73's analog inputs.

use crate::card::{Card, PinsIn, PinsOut};
use puma_hw::{ArmIo, RawInputs, RawOutputs};
use puma_mesa::wiring::Wiring;
use puma_sim::SimulatedArm;

/// The simulated arm behind the card.
pub struct ArmSide {
    arm: SimulatedArm,
    wiring: Wiring,
    last_inputs: RawInputs,
    last_outputs: RawOutputs,
}

impl ArmSide {
    /// Wires `arm` to a card as `wiring` says.
    pub fn new(arm: SimulatedArm, wiring: Wiring) -> Self {
        Self {
            arm,
            wiring,
            last_inputs: RawInputs::default(),
            last_outputs: RawOutputs::SAFE,
        }
    }

    /// The arm (its truth, for tests and summaries).
    pub fn arm(&self) -> &SimulatedArm {
        &self.arm
    }

    /// The arm, to inject faults into.
    pub fn arm_mut(&mut self) -> &mut SimulatedArm {
        &mut self.arm
    }

    /// The arm's signals as last read (before the card).
    pub fn last_inputs(&self) -> &RawInputs {
        &self.last_inputs
    }

    /// What the card's outputs last made of the arm's inputs (amplifier codes, enable, brakes).
    pub fn last_outputs(&self) -> &RawOutputs {
        &self.last_outputs
    }

    /// Lets the arm move on to `t_ns` of its own time.
    pub fn advance_to(&mut self, t_ns: u64) {
        use puma_hw::CycleClock;
        let now = self.arm.now_ns();
        if t_ns > now {
            self.arm.advance((t_ns - now) as f64 * 1e-9);
        }
    }

    /// The arm's signals into the card's pins.
    pub fn sense(&mut self, card: &mut Card) {
        // The simulated arm's reads cannot fail; a failed one keeps the last signals.
        if let Ok(inputs) = self.arm.read_inputs() {
            self.last_inputs = inputs;
        }
        let inputs = &self.last_inputs;
        let conversion = self.arm.conversion();
        let mut pins = PinsIn::default();
        for (j, w) in self.wiring.joint.iter().enumerate() {
            let ch = w.encoder as usize;
            pins.encoder_counts[ch] = inputs.encoder_counts[j] as u16;
            if inputs.index_latched[j] {
                pins.index_passed[ch] = Some(inputs.index_latch_counts[j] as u16);
            }
            // The amplifier's fault line drives current while it trips.
            if inputs.amplifier_fault[j] {
                pins.inputs_on |= 1 << w.amplifier_fault_input;
            }
            pins.remote_analog_v[w.pot_input as usize] =
                conversion.adc_to_volts(inputs.pot_adc[j]) * self.wiring.pots.divider;
        }
        let level = |input: puma_mesa::wiring::InputWiring, value: bool| {
            if value != input.active_low {
                1u16 << input.input
            } else {
                0
            }
        };
        pins.inputs_on |= level(self.wiring.inputs.arm_power_on, inputs.arm_power_on);
        pins.inputs_on |= level(self.wiring.inputs.estop_pressed, inputs.estop_pressed);
        card.sense(&pins);
    }

    /// The card's outputs onto the arm.
    pub fn actuate(&mut self, out: &PinsOut) {
        let conversion = self.arm.conversion();
        let mut outputs = RawOutputs::SAFE;
        let mut all_enabled = true;
        for (j, w) in self.wiring.joint.iter().enumerate() {
            let ch = w.analog_out as usize;
            let volts = if w.analog_out_invert {
                -out.analog_v[ch]
            } else {
                out.analog_v[ch]
            };
            outputs.dac_codes[j] = conversion.volts_to_dac(volts);
            all_enabled &= out.enabled[ch];
            outputs.clear_index_latch[j] = out.latch_armed[w.encoder as usize];
        }
        // The amplifiers run with their supply on and every enable active.
        outputs.amplifiers_enabled =
            all_enabled && out.relays[self.wiring.outputs.amplifier_power as usize];
        outputs.brakes_released = out.relays[self.wiring.outputs.brake_release as usize];
        // The simulated arm's writes cannot fail.
        let _ = self.arm.write_outputs(&outputs);
        self.last_outputs = outputs;
    }
}
