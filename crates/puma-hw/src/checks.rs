//! The VAL-II safety checks, rewritten on the I/O layer: the joint position overflow test and
//! the maximum joint velocity test. Both are pure functions of one tick's state, so the servo
//! loop's safety supervisor runs them every tick.

use crate::io::N_JOINTS;
use crate::HwFault;

/// `lo <= x <= hi`, false for NaN (so a NaN measurement fails every check).
fn within(x: f64, lo: f64, hi: f64) -> bool {
    x >= lo && x <= hi
}

/// Joint position overflow test: every joint within its soft limits, and (when the
/// potentiometers are read) the encoder angle within `pot_tolerance_rad` of the potentiometer
/// angle, which catches lost counts and a mishandled counter wrap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionOverflowTest {
    /// Lower soft limits (rad).
    pub lower_rad: [f64; N_JOINTS],
    /// Upper soft limits (rad).
    pub upper_rad: [f64; N_JOINTS],
    /// Largest accepted encoder-potentiometer difference (rad).
    pub pot_tolerance_rad: [f64; N_JOINTS],
}

impl PositionOverflowTest {
    /// Checks encoder positions and, optionally, potentiometer positions; the first violation.
    pub fn check(
        &self,
        encoder_rad: &[f64; N_JOINTS],
        pot_rad: Option<&[f64; N_JOINTS]>,
    ) -> Result<(), HwFault> {
        let mut first = None;
        self.for_each_violation(encoder_rad, pot_rad, |f| {
            first.get_or_insert(f);
        });
        first.map_or(Ok(()), Err)
    }

    /// Checks every joint and reports every violation, joint by joint (the supervisor records
    /// them all, not only the first). A potentiometer given as NaN (e.g. open circuit) is not
    /// compared.
    pub fn for_each_violation(
        &self,
        encoder_rad: &[f64; N_JOINTS],
        pot_rad: Option<&[f64; N_JOINTS]>,
        mut violation: impl FnMut(HwFault),
    ) {
        for i in 0..N_JOINTS {
            let q = encoder_rad[i];
            if !within(q, self.lower_rad[i], self.upper_rad[i]) {
                violation(HwFault::SoftLimit {
                    joint: i + 1,
                    position_rad: q,
                    lower_rad: self.lower_rad[i],
                    upper_rad: self.upper_rad[i],
                });
            }
            if let Some(pot) = pot_rad.filter(|p| !p[i].is_nan()) {
                let tolerance = self.pot_tolerance_rad[i];
                if !within(q - pot[i], -tolerance, tolerance) {
                    violation(HwFault::EncoderPotMismatch {
                        joint: i + 1,
                        encoder_rad: q,
                        pot_rad: pot[i],
                        tolerance_rad: self.pot_tolerance_rad[i],
                    });
                }
            }
        }
    }
}

/// Maximum joint velocity test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityTest {
    /// Speed limits (rad/s).
    pub limit_rad_s: [f64; N_JOINTS],
}

impl VelocityTest {
    /// Checks joint speeds (a NaN speed fails too); the first violation.
    pub fn check(&self, velocity_rad_s: &[f64; N_JOINTS]) -> Result<(), HwFault> {
        let mut first = None;
        self.for_each_violation(velocity_rad_s, |f| {
            first.get_or_insert(f);
        });
        first.map_or(Ok(()), Err)
    }

    /// Checks every joint and reports every violation.
    pub fn for_each_violation(
        &self,
        velocity_rad_s: &[f64; N_JOINTS],
        mut violation: impl FnMut(HwFault),
    ) {
        for i in 0..N_JOINTS {
            let limit = self.limit_rad_s[i];
            if !within(velocity_rad_s[i], -limit, limit) {
                violation(HwFault::Overspeed {
                    joint: i + 1,
                    velocity_rad_s: velocity_rad_s[i],
                    limit_rad_s: self.limit_rad_s[i],
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test() -> PositionOverflowTest {
        PositionOverflowTest {
            lower_rad: [-1.0; 6],
            upper_rad: [1.0; 6],
            pot_tolerance_rad: [0.05; 6],
        }
    }

    #[test]
    fn soft_limit_names_the_joint() {
        let mut q = [0.0; 6];
        assert!(test().check(&q, None).is_ok());
        q[3] = 1.01;
        assert!(matches!(
            test().check(&q, None),
            Err(HwFault::SoftLimit { joint: 4, .. })
        ));
        q[3] = f64::NAN;
        assert!(matches!(
            test().check(&q, None),
            Err(HwFault::SoftLimit { joint: 4, .. })
        ));
    }

    #[test]
    fn lost_wrap_shows_as_pot_mismatch() {
        // A 16-bit wrap mishandled on joint 2 shifts it by 65536 counts = 3.82 rad; even a few
        // hundred lost counts exceed the tolerance.
        let q = [0.0, 0.3, 0.0, 0.0, 0.0, 0.0];
        let pot = [0.0, 0.3 + 0.06, 0.0, 0.0, 0.0, 0.0];
        let err = test().check(&q, Some(&pot)).unwrap_err();
        assert!(
            matches!(err, HwFault::EncoderPotMismatch { joint: 2, .. }),
            "{err}"
        );
    }

    #[test]
    fn overspeed_is_detected() {
        let t = VelocityTest {
            limit_rad_s: [1.5; 6],
        };
        assert!(t.check(&[1.4, -1.4, 0.0, 0.0, 0.0, 0.0]).is_ok());
        assert!(matches!(
            t.check(&[0.0, 0.0, -1.6, 0.0, 0.0, 0.0]),
            Err(HwFault::Overspeed { joint: 3, .. })
        ));
    }
}
