//! The arm's model in other ecosystems' formats, generated from the one parameter set and never
//! written by hand: URDF ([`urdf`]: ROS 2's `robot_description`, Pinocchio, RViz, Foxglove)
//! and MJCF ([`mjcf`]: MuJoCo).
//!
//! Both read the built [`puma_model::Model`] (its joint placements, bodies, armature, friction and limits),
//! so a format says exactly what `puma model` computes with. What a format cannot carry is said
//! where it is written: URDF has no rotor armature (`Jm G^2`), and neither has direction-
//! dependent Coulomb friction (the mean of the two directions is written). MuJoCo refuses
//! inertia tensors that break the triangle inequality, which two of the reference set's links
//! do; [`inertia::consistent_params`] makes the smallest change that fixes them and says what
//! it changed.
//!
//! The names are a contract: joints `joint1`..`joint6`, links `base_link`, `link1`..`link6`
//! and `flange` (URDF), a site `flange` at the flange frame (MJCF).

#![deny(missing_docs)]

pub mod geometry;
pub mod inertia;
pub mod mjcf;
pub mod ros;
pub mod urdf;
mod xml;

use puma_model::JointVector;
use thiserror::Error;

/// The joints' speed and torque limits a format records beside the model's position limits:
/// the servo supervisor's (they come from the amplifiers and encoders, not the model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExportLimits {
    /// Largest joint speed (rad/s).
    pub velocity_rad_s: JointVector,
    /// Largest joint torque (N m).
    pub effort_nm: JointVector,
}

impl ExportLimits {
    /// The supervisor's limits for the arm of `io`: the speeds its encoders and the torques its
    /// amplifiers allow (what `puma_servo::SafetyLimits` takes by default).
    pub fn supervisor(io: &puma_hw::IoConfig) -> Self {
        let conversion = puma_hw::Conversion::new(io);
        Self {
            velocity_rad_s: JointVector::from(conversion.max_velocity_rad_s),
            effort_nm: JointVector::from(conversion.max_joint_torque_nm),
        }
    }

    /// Checks that every limit is finite and positive.
    pub fn validate(&self) -> Result<(), ExportError> {
        for i in 0..puma_model::N_JOINTS {
            for (what, value) in [
                ("velocity_rad_s", self.velocity_rad_s[i]),
                ("effort_nm", self.effort_nm[i]),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ExportError::Limit {
                        joint: i + 1,
                        what,
                        value,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Each joint's Coulomb friction as both formats hold it, one value for both directions: the
/// mean of the model's two magnitudes (N m).
pub fn mean_coulomb_nm(model: &puma_model::Model) -> JointVector {
    let (positive, negative) = model.coulomb_friction();
    positive
        .abs()
        .zip_map(&negative.abs(), |p, n| (p + n) / 2.0)
}

/// Why an export failed.
#[derive(Debug, Error)]
pub enum ExportError {
    /// A limit that is not finite and positive.
    #[error("joint {joint}: {what} = {value}: a limit must be finite and positive")]
    Limit {
        /// Joint number (1-based).
        joint: usize,
        /// Which limit.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// A link's inertia that no small change makes physical (a negative principal moment).
    #[error("link {link}: {why}")]
    Inertia {
        /// Link number (1-based).
        link: usize,
        /// What is wrong.
        why: String,
    },
    /// The parameter set does not build a model.
    #[error("the parameter set: {0}")]
    Params(#[from] puma_model::ParamError),
    /// Writing the XML failed.
    #[error("writing XML: {0}")]
    Xml(#[from] std::io::Error),
}
