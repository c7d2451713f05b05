//! The measurement: counters extended to 64 bits every tick (a jump reported, discarded and
//! counting continued, so motion after an encoder fault is still seen), joint angles from the
//! calibrated offsets (or, during calibration, the coarse angles), velocities from encoder
//! differences with the measured period, and accelerations.

use puma_hw::{Conversion, EncoderBank, RawInputs, VelocityFilter, N_JOINTS};
use puma_model::JointVector;

use crate::safety::FaultReason;

/// What the angles are measured from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Zero {
    /// Nothing known: angles are reported as zero.
    Unknown,
    /// The count at joint angle zero, to within the potentiometers' accuracy (calibration
    /// under way, or calibration lost).
    Coarse([f64; N_JOINTS]),
    /// The calibrated count at joint angle zero.
    Calibrated([i64; N_JOINTS]),
}

pub(crate) struct Measurement {
    conversion: Conversion,
    period_s: f64,
    encoders: Option<EncoderBank>,
    zero: Zero,
    velocity: VelocityFilter,
    /// Joint angles (rad).
    pub q: JointVector,
    /// Joint velocities (rad/s).
    pub qd: JointVector,
    /// Joint accelerations: the velocity differenced over the tick (rad/s^2).
    pub qdd: JointVector,
}

impl Measurement {
    pub fn new(conversion: &Conversion, period_s: f64, velocity_filter_hz: f64) -> Self {
        Self {
            conversion: conversion.clone(),
            period_s,
            encoders: None,
            zero: Zero::Unknown,
            velocity: VelocityFilter::new(velocity_filter_hz),
            q: JointVector::zeros(),
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
        }
    }

    /// The extended counters (from the first tick on).
    pub fn encoders(&self) -> Option<&EncoderBank> {
        self.encoders.as_ref()
    }

    /// Whether the angles come from a calibration.
    pub fn calibrated(&self) -> bool {
        matches!(self.zero, Zero::Calibrated(_))
    }

    /// One tick's counters, `dt` (s) after the last: returns an implausible jump if there was
    /// one.
    pub fn update(&mut self, inputs: &RawInputs, dt: f64) -> Option<FaultReason> {
        let conv = &self.conversion;
        let (ext, fault) = match self.encoders.as_mut() {
            None => {
                let bank = self.encoders.insert(EncoderBank::new(
                    conv.counter_bits(),
                    &inputs.encoder_counts,
                    &conv.max_velocity_rad_s,
                    &conv.counts_per_joint_rad,
                    self.period_s,
                ));
                (bank.extended(), None)
            }
            Some(bank) => bank.update_rebasing(&inputs.encoder_counts, dt / self.period_s),
        };
        // Velocities from the relative angle, whatever the zero: changing the zero (end of
        // calibration) is not motion.
        let relative: [f64; N_JOINTS] =
            std::array::from_fn(|i| conv.delta_counts_to_rad(i, ext[i] as f64));
        let qd = JointVector::from(self.velocity.update(&relative, dt));
        if dt > 0.0 {
            self.qdd = (qd - self.qd) / dt;
        }
        self.qd = qd;
        self.q = match self.zero {
            Zero::Unknown => JointVector::zeros(),
            Zero::Coarse(zero) => {
                JointVector::from_fn(|i, _| conv.delta_counts_to_rad(i, ext[i] as f64 - zero[i]))
            }
            Zero::Calibrated(offsets) => {
                JointVector::from_fn(|i, _| conv.counts_to_rad(i, ext[i], offsets[i]))
            }
        };
        fault.map(FaultReason::from)
    }

    /// During calibration: this tick's coarse angles (rad) become the measurement.
    pub fn set_coarse(&mut self, coarse_q_rad: &[f64; N_JOINTS]) {
        let Some(bank) = self.encoders.as_ref() else {
            return;
        };
        let ext = bank.extended();
        let zero = std::array::from_fn(|i| {
            ext[i] as f64 - self.conversion.rad_to_counts(i, coarse_q_rad[i])
        });
        self.zero = Zero::Coarse(zero);
        self.q = JointVector::from(*coarse_q_rad);
    }

    /// The calibration's offsets (counts at joint angle zero, in this bank's counts).
    pub fn set_calibrated(&mut self, offsets: [i64; N_JOINTS]) {
        self.zero = Zero::Calibrated(offsets);
        if let Some(bank) = self.encoders.as_ref() {
            let ext = bank.extended();
            self.q =
                JointVector::from_fn(|i, _| self.conversion.counts_to_rad(i, ext[i], offsets[i]));
        }
    }

    /// The offsets are no longer trusted: angles go on from the same zero, as coarse ones.
    pub fn forget_calibration(&mut self) {
        if let Zero::Calibrated(offsets) = self.zero {
            self.zero = Zero::Coarse(offsets.map(|o| o as f64));
        }
    }
}
