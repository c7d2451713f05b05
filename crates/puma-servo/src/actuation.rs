//! The controller in the loop: its torque request from the tick's measurement and setpoint,
//! and the bumpless transfer when it is switched (the torque difference at the switch is added
//! and decays with a time constant), and the torque and DAC codes last written.

use puma_control::{ControlInput, Controller};
use puma_hw::N_JOINTS;
use puma_model::{JointVector, Model};

pub(crate) struct Actuation {
    controller: Box<dyn Controller>,
    switch_pending: bool,
    bump_offset: JointVector,
    last_request: JointVector,
    /// Torque commanded this tick after the DAC's clipping (N m); zero when not driving.
    pub tau: JointVector,
    /// DAC codes written this tick.
    pub dac: [i16; N_JOINTS],
}

impl Actuation {
    pub fn new(controller: Box<dyn Controller>) -> Self {
        Self {
            controller,
            switch_pending: false,
            bump_offset: JointVector::zeros(),
            last_request: JointVector::zeros(),
            tau: JointVector::zeros(),
            dac: [0; N_JOINTS],
        }
    }

    pub fn name(&self) -> &'static str {
        self.controller.name()
    }

    /// Switches controller; returns the old one (to be retired).
    pub fn switch(&mut self, controller: Box<dyn Controller>) -> Box<dyn Controller> {
        let old = std::mem::replace(&mut self.controller, controller);
        self.controller.reset();
        self.switch_pending = true;
        old
    }

    /// Forgets the controller's history and any transfer under way (the arm starts being
    /// driven from rest).
    pub fn reset(&mut self) {
        self.controller.reset();
        self.bump_offset = JointVector::zeros();
    }

    /// The controller's request for this tick (N m), with the bumpless transfer.
    pub fn request(
        &mut self,
        model: &Model,
        input: &ControlInput,
        limit: &JointVector,
        time_constant_s: f64,
    ) -> JointVector {
        let mut raw = self.controller.compute(model, input, limit);
        if self.switch_pending {
            // Start the new controller from the old one's torque.
            self.bump_offset = self.last_request - raw;
            self.switch_pending = false;
        }
        raw += self.bump_offset;
        self.bump_offset *= (-input.dt_s / time_constant_s).exp();
        self.last_request = raw;
        raw
    }

    /// Another source (the calibration's servo) drove the arm this tick.
    pub fn track_request(&mut self, request: &JointVector) {
        self.last_request = *request;
    }
}
