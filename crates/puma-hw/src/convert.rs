//! Conversion between the cards' raw units and SI: counts <-> joint rad, DAC code <-> volts <->
//! motor current <-> joint torque, potentiometer ADC code <-> volts <-> joint rad.
//!
//! Kept apart from the [`crate::ArmIo`] trait: the trait moves raw words, this layer knows the
//! arm's constants ([`IoConfig`]).

use std::f64::consts::TAU;

use crate::config::IoConfig;
use crate::io::N_JOINTS;

/// Precomputed per-joint conversion constants.
#[derive(Debug, Clone, PartialEq)]
pub struct Conversion {
    counter_bits: u32,
    adc_max_code: u16,
    adc_volts_per_code: f64,
    dac_min_code: i16,
    dac_max_code: i16,
    dac_codes_per_volt: f64,
    /// Encoder counts per joint radian (signed by gear ratio and encoder wiring).
    pub counts_per_joint_rad: [f64; N_JOINTS],
    /// Counts per motor revolution (lines x 4).
    pub counts_per_motor_rev: [u32; N_JOINTS],
    /// Joint angle between two index pulses, 2 pi / |G| (rad).
    pub index_spacing_rad: [f64; N_JOINTS],
    /// Joint angle of the index pulse nearest zero, in `[0, index_spacing)` (rad).
    pub index_phase_joint_rad: [f64; N_JOINTS],
    /// Joint torque per motor ampere, `G Km` (N m/A, signed).
    pub joint_torque_per_amp: [f64; N_JOINTS],
    /// Largest joint torque magnitude the amplifier current limit allows (N m).
    pub max_joint_torque_nm: [f64; N_JOINTS],
    transconductance_a_per_v: [f64; N_JOINTS],
    pot_volts_at_zero: [f64; N_JOINTS],
    pot_volts_per_rad: [f64; N_JOINTS],
    /// Maximum joint speed (rad/s).
    pub max_velocity_rad_s: [f64; N_JOINTS],
}

/// A torque converted to a DAC code, and whether the DAC (or the amplifier's current limit)
/// clipped it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DacCommand {
    /// Codes to write.
    pub codes: [i16; N_JOINTS],
    /// Joints whose requested torque was beyond what the DAC range and current limit allow.
    pub saturated: [bool; N_JOINTS],
    /// Torque the codes actually command (N m), after quantisation and clipping.
    pub commanded_nm: [f64; N_JOINTS],
}

impl Conversion {
    /// Derives the constants from a validated configuration.
    pub fn new(config: &IoConfig) -> Self {
        let mut c = Self {
            counter_bits: config.counter_bits,
            adc_max_code: ((1u32 << config.adc_bits) - 1) as u16,
            adc_volts_per_code: config.adc_reference_v / (1u32 << config.adc_bits) as f64,
            dac_min_code: -(1i32 << (config.dac_bits - 1)) as i16,
            dac_max_code: ((1i32 << (config.dac_bits - 1)) - 1) as i16,
            dac_codes_per_volt: (1u32 << (config.dac_bits - 1)) as f64 / config.dac_full_scale_v,
            counts_per_joint_rad: [0.0; N_JOINTS],
            counts_per_motor_rev: [0; N_JOINTS],
            index_spacing_rad: [0.0; N_JOINTS],
            index_phase_joint_rad: [0.0; N_JOINTS],
            joint_torque_per_amp: [0.0; N_JOINTS],
            max_joint_torque_nm: [0.0; N_JOINTS],
            transconductance_a_per_v: [0.0; N_JOINTS],
            pot_volts_at_zero: [0.0; N_JOINTS],
            pot_volts_per_rad: [0.0; N_JOINTS],
            max_velocity_rad_s: [0.0; N_JOINTS],
        };
        for (i, j) in config.joint.iter().enumerate() {
            let per_rev = j.encoder_lines * 4;
            c.counts_per_motor_rev[i] = per_rev;
            c.counts_per_joint_rad[i] = j.encoder_sign as f64 * per_rev as f64 * j.gear_ratio / TAU;
            let spacing = TAU / j.gear_ratio.abs();
            c.index_spacing_rad[i] = spacing;
            c.index_phase_joint_rad[i] =
                (j.index_phase_motor_deg.to_radians() / j.gear_ratio).rem_euclid(spacing);
            c.joint_torque_per_amp[i] = j.gear_ratio * j.torque_constant_nm_per_a;
            // The DAC's full scale and the amplifier's current limit both bound the current.
            let dac_limit_a = j.transconductance_a_per_v * config.dac_full_scale_v;
            c.max_joint_torque_nm[i] =
                j.current_limit_a.min(dac_limit_a) * c.joint_torque_per_amp[i].abs();
            c.transconductance_a_per_v[i] = j.transconductance_a_per_v;
            c.pot_volts_at_zero[i] = j.pot_volts_at_zero;
            c.pot_volts_per_rad[i] = j.pot_volts_per_rad;
            c.max_velocity_rad_s[i] = j.max_velocity_rad_s;
        }
        c
    }

    /// Counter width (bits).
    pub fn counter_bits(&self) -> u32 {
        self.counter_bits
    }

    /// Joint angle (rad) of an extended count, given the calibrated offset (the extended count
    /// at joint angle zero).
    #[inline]
    pub fn counts_to_rad(&self, joint: usize, extended_counts: i64, offset_counts: i64) -> f64 {
        (extended_counts - offset_counts) as f64 / self.counts_per_joint_rad[joint]
    }

    /// Joint angle difference (rad) of a count difference.
    #[inline]
    pub fn delta_counts_to_rad(&self, joint: usize, delta_counts: f64) -> f64 {
        delta_counts / self.counts_per_joint_rad[joint]
    }

    /// Joint angle (rad) as counts relative to the offset.
    #[inline]
    pub fn rad_to_counts(&self, joint: usize, rad: f64) -> f64 {
        rad * self.counts_per_joint_rad[joint]
    }

    /// DAC codes for joint torques (N m), clipped to the DAC range and the current limit.
    pub fn torque_to_dac(&self, torque_nm: &[f64; N_JOINTS]) -> DacCommand {
        let mut out = DacCommand {
            codes: [0; N_JOINTS],
            saturated: [false; N_JOINTS],
            commanded_nm: [0.0; N_JOINTS],
        };
        for i in 0..N_JOINTS {
            let tau = if torque_nm[i].is_finite() {
                torque_nm[i]
            } else {
                0.0
            };
            let limit = self.max_joint_torque_nm[i];
            let clipped = tau.clamp(-limit, limit);
            let amps = clipped / self.joint_torque_per_amp[i];
            let volts = amps / self.transconductance_a_per_v[i];
            let code = (volts * self.dac_codes_per_volt).round();
            let code = code.clamp(self.dac_min_code as f64, self.dac_max_code as f64) as i16;
            out.codes[i] = code;
            out.saturated[i] = tau.abs() > limit || !torque_nm[i].is_finite();
            out.commanded_nm[i] = self.dac_to_torque(i, code);
        }
        out
    }

    /// Joint torque (N m) a DAC code commands from an ideal current servo.
    #[inline]
    pub fn dac_to_torque(&self, joint: usize, code: i16) -> f64 {
        self.dac_to_amps(joint, code) * self.joint_torque_per_amp[joint]
    }

    /// Motor current (A) a DAC code commands.
    #[inline]
    pub fn dac_to_amps(&self, joint: usize, code: i16) -> f64 {
        code as f64 / self.dac_codes_per_volt * self.transconductance_a_per_v[joint]
    }

    /// The DAC's output voltage (V) for a code.
    #[inline]
    pub fn dac_to_volts(&self, code: i16) -> f64 {
        code as f64 / self.dac_codes_per_volt
    }

    /// The DAC code nearest to a voltage, clamped to the DAC's range (what an amplifier input
    /// driven by another converter amounts to in this DAC's codes).
    #[inline]
    pub fn volts_to_dac(&self, volts: f64) -> i16 {
        let code = if volts.is_finite() {
            (volts * self.dac_codes_per_volt).round()
        } else {
            0.0
        };
        code.clamp(self.dac_min_code as f64, self.dac_max_code as f64) as i16
    }

    /// Potentiometer voltage (V) of an ADC code (centre of the code's interval).
    #[inline]
    pub fn adc_to_volts(&self, code: u16) -> f64 {
        (code as f64 + 0.5) * self.adc_volts_per_code
    }

    /// ADC code of a voltage (what the converter would read), clamped to its range.
    #[inline]
    pub fn volts_to_adc(&self, volts: f64) -> u16 {
        let code = (volts / self.adc_volts_per_code).floor();
        code.clamp(0.0, self.adc_max_code as f64) as u16
    }

    /// Joint angle (rad) from a potentiometer ADC code, by the linear fit of the config.
    #[inline]
    pub fn pot_to_rad(&self, joint: usize, code: u16) -> f64 {
        (self.adc_to_volts(code) - self.pot_volts_at_zero[joint]) / self.pot_volts_per_rad[joint]
    }

    /// Potentiometer voltage (V) of a joint angle by the linear fit.
    #[inline]
    pub fn rad_to_pot_volts(&self, joint: usize, rad: f64) -> f64 {
        self.pot_volts_at_zero[joint] + self.pot_volts_per_rad[joint] * rad
    }

    /// True if an ADC code sits on a rail, the signature of an open potentiometer circuit (the
    /// wiper floats to a rail through the input's bias resistor).
    #[inline]
    pub fn pot_code_on_rail(&self, code: u16) -> bool {
        code == 0 || code >= self.adc_max_code
    }

    /// Joint angles of the index pulses nearest `rad` (the k-th pulse is at
    /// `phase + k * spacing`); returns the nearest one.
    pub fn nearest_index_rad(&self, joint: usize, rad: f64) -> f64 {
        let spacing = self.index_spacing_rad[joint];
        let phase = self.index_phase_joint_rad[joint];
        phase + ((rad - phase) / spacing).round() * spacing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_per_radian_match_reference_sheet() {
        // PUMA560_IO.md section 1.3: 9964.9, 17159.3, 8547.6, 12101.6, 11446.9, 12205.0 counts
        // per joint radian (magnitudes; joints 1 and 3 count backwards).
        let c = Conversion::new(&IoConfig::puma560());
        let expected = [9964.9, 17159.3, 8547.6, 12101.6, 11446.9, 12205.0];
        for i in 0..6 {
            assert!(
                (c.counts_per_joint_rad[i].abs() - expected[i]).abs() < 0.1,
                "joint {i}"
            );
        }
        assert!(c.counts_per_joint_rad[0] < 0.0 && c.counts_per_joint_rad[2] < 0.0);
        // Index spacing of joint 2: 3.339 deg.
        assert!((c.index_spacing_rad[1].to_degrees() - 3.339).abs() < 1e-3);
    }

    #[test]
    fn dac_volts_are_the_bipolar_12_bit_range() {
        // The constants file: 12 bits over +-10 V: 204.8 codes per volt.
        let c = Conversion::new(&IoConfig::puma560());
        assert_eq!(c.dac_to_volts(-2048), -10.0);
        assert_eq!(c.dac_to_volts(1024), 5.0);
        for code in [-2048i16, -1, 0, 1, 777, 2047] {
            assert_eq!(c.volts_to_dac(c.dac_to_volts(code)), code);
        }
        assert_eq!(c.volts_to_dac(11.0), 2047);
        assert_eq!(c.volts_to_dac(-11.0), -2048);
        assert_eq!(c.volts_to_dac(f64::NAN), 0);
    }

    #[test]
    fn torque_dac_round_trip_and_saturation() {
        let c = Conversion::new(&IoConfig::puma560());
        // Joint 2 torque limit: 3.95 A * 0.228 N m/A * 107.815 = 97.1 N m (RVC3's 97.0).
        assert!((c.max_joint_torque_nm[1] - 97.1).abs() < 0.1);
        let cmd = c.torque_to_dac(&[10.0, -20.0, 5.0, 1.0, -0.5, 200.0]);
        for i in 0..5 {
            let quantum = c.max_joint_torque_nm[i] / 2048.0;
            let want = [10.0, -20.0, 5.0, 1.0, -0.5][i];
            assert!(
                (cmd.commanded_nm[i] - want).abs() <= quantum / 2.0 + 1e-12,
                "joint {i}"
            );
            assert!(!cmd.saturated[i]);
        }
        assert!(cmd.saturated[5]);
        assert_eq!(cmd.codes[5].abs(), 2047);
        let nan = c.torque_to_dac(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(nan.codes[0], 0);
        assert!(nan.saturated[0]);
    }

    #[test]
    fn pot_round_trip_within_one_code() {
        let c = Conversion::new(&IoConfig::puma560());
        for joint in 0..6 {
            for rad in [-1.0, -0.2, 0.0, 0.7, 1.3] {
                let code = c.volts_to_adc(c.rad_to_pot_volts(joint, rad));
                let back = c.pot_to_rad(joint, code);
                let lsb = 10.0 / 4096.0 / 1.55_f64.min(0.95);
                assert!((back - rad).abs() <= lsb, "joint {joint} {rad} -> {back}");
            }
        }
    }

    #[test]
    fn nearest_index_is_on_the_index_grid() {
        let c = Conversion::new(&IoConfig::puma560());
        for joint in 0..6 {
            let r = c.nearest_index_rad(joint, 0.3);
            let k = (r - c.index_phase_joint_rad[joint]) / c.index_spacing_rad[joint];
            assert!((k - k.round()).abs() < 1e-9);
            assert!((r - 0.3).abs() <= c.index_spacing_rad[joint] / 2.0 + 1e-12);
        }
    }

    #[test]
    fn constants_in_another_convention_describe_the_same_arm() {
        // A convention that reverses joints 2 and 5 and moves every zero: q_file = s q + o.
        let file = IoConfig::puma560();
        let sign = [1.0, -1.0, 1.0, 1.0, -1.0, 1.0];
        let offset = [
            0.3,
            std::f64::consts::PI,
            -std::f64::consts::PI,
            0.0,
            -0.7,
            1.9,
        ];
        let other = file.in_convention(&sign, &offset).unwrap();
        let (a, b) = (Conversion::new(&file), Conversion::new(&other));
        for joint in 0..6 {
            for q in [-2.0, -0.4, 0.0, 0.9, 2.5] {
                let q_file = sign[joint] * q + offset[joint];
                // The encoder counts from each convention's zero differ by the count at the new
                // zero: the same motor angle.
                let from_file_zero = a.rad_to_counts(joint, q_file);
                let from_new_zero =
                    b.rad_to_counts(joint, q) + a.rad_to_counts(joint, offset[joint]);
                assert!(
                    (from_file_zero - from_new_zero).abs() < 1e-6,
                    "joint {joint} q {q}"
                );
                // The potentiometer reads the same voltage.
                let (va, vb) = (
                    a.rad_to_pot_volts(joint, q_file),
                    b.rad_to_pot_volts(joint, q),
                );
                assert!((va - vb).abs() < 1e-12, "joint {joint} q {q}: {va} {vb}");
                // The index pulses are at the same physical angles.
                let ia = a.nearest_index_rad(joint, q_file);
                let ib = b.nearest_index_rad(joint, q);
                assert!(
                    (sign[joint] * (ia - offset[joint]) - ib).abs() < 1e-9,
                    "joint {joint} q {q}: {ia} {ib}"
                );
            }
            // The same current gives the same torque, counted in the joint's direction.
            assert!(
                (b.joint_torque_per_amp[joint] - sign[joint] * a.joint_torque_per_amp[joint]).abs()
                    < 1e-12
            );
            assert_eq!(b.max_joint_torque_nm[joint], a.max_joint_torque_nm[joint]);
            assert_eq!(b.max_velocity_rad_s[joint], a.max_velocity_rad_s[joint]);
        }
        // Identity is the identity.
        let same = file.in_convention(&[1.0; 6], &[0.0; 6]).unwrap();
        assert_eq!(Conversion::new(&same), a);
        // A sign that is not +-1 and a non-finite offset are refused by joint.
        let err = file
            .in_convention(&[1.0, 0.5, 1.0, 1.0, 1.0, 1.0], &[0.0; 6])
            .unwrap_err();
        assert!(err.to_string().contains("joint 2"), "{err}");
        let err = file
            .in_convention(&[1.0; 6], &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0])
            .unwrap_err();
        assert!(err.to_string().contains("joint 3"), "{err}");
    }
}
