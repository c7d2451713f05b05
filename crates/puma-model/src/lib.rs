//! # puma-model: kinematics and dynamics of the PUMA 560
//!
//! The first block of the seed paper's Figure 2 data flow: pure math on a model described by
//! data, with no I/O and no heap allocation in any routine the servo loop calls.
//!
//! * **Parameters as data** ([`params`]): the default set is the standard-DH PUMA 560 of Robotics
//!   Toolbox (`DH.Puma560`, Corke & Armstrong-Helouvry consensus) in `params/puma560.toml`; the
//!   Armstrong-Khatib-Burdick 1986 modified-DH set the seed paper used is `params/akb.toml`. Any
//!   other PUMA-class arm can be loaded from a file of the same schema.
//! * **One arm, many conventions** ([`mod@reference`]): every set says how its joint angles and
//!   frames map onto the reference set's, so named poses ([`poses`], [`Model::named_pose`]) and
//!   Cartesian inputs are physical: READY is the arm straight up whatever the set.
//! * **Model** ([`Model`]): the parameters turned into a chain of constant placements and joint
//!   rotations (one form for both DH conventions), body inertias in joint frames, rotor armature,
//!   friction and limits; optional base, tool and payload.
//! * **Tools** ([`tool`]): a tool file (wrist sensor mount, carried body, tool centre point,
//!   spherical tip) mounted on the model; [`Wrench`] ([`mod@wrench`]) is the one type of a force
//!   and moment, with its frame changes.
//! * **Kinematics** ([`kinematics`]): forward kinematics of every link frame and the flange,
//!   geometric Jacobians in the base and flange frames, and `J_dot q_dot`.
//! * **Inverse kinematics** ([`ik`]): closed-form, all eight solutions with their `l/r u/d n/f`
//!   configuration letters, joint limits, singularities, nearest-solution selection.
//! * **Inverse differential kinematics** ([`diffik`]): joint velocities from a twist, damped near
//!   singularities, with manipulability and condition number.
//! * **Dynamics** ([`dynamics`]): RNEA, CRBA inertia matrix, gravity, Coriolis/centrifugal,
//!   friction, forward dynamics by Cholesky, energies. The mapping onto the paper's equation
//!   `tau = M theta_ddot + B(theta_dot theta_dot) + C(theta_dot^2) + g + S + F theta_dot` is
//!   documented in [`dynamics`].
//!
//! All angles are in rad, lengths in m, torques in N m at the joint (motor-side constants are
//! referred to the joint through the gear ratio), matrices are `nalgebra` fixed-size types.
//!
//! ```
//! use puma_model::{JointVector, Model};
//! let model = Model::puma560();
//! let q = JointVector::new(0.0, 0.5, -2.0, 0.1, 0.6, 0.0);
//! let pose = model.fk(&q);
//! let back = model.ik_nearest(&pose, &q).unwrap();
//! assert!((back.q - q).norm() < 1e-9);
//! let tau = model.rnea(&q, &JointVector::zeros(), &JointVector::zeros());
//! assert!((tau - model.gravity(&q)).norm() < 1e-9);
//! ```

#![deny(missing_docs)]
// Per-joint loops index several parallel arrays (frames, bodies, limits) by joint number; an
// iterator chain over zipped arrays would hide the joint index the math is written in.
#![allow(clippy::needless_range_loop)]

mod aba;
pub mod diffik;
pub mod dynamics;
pub mod ik;
mod isa;
pub mod kinematics;
pub mod ldlt;
pub mod model;
pub mod params;
mod placement;
pub mod reference;
pub mod rotation;
mod symmetric;
pub mod tool;
pub mod wrench;

/// Number of joints of the arm.
pub const N_JOINTS: usize = 6;

/// A value per joint (rad, rad/s, rad/s^2 or N m, as the function says).
pub type JointVector = nalgebra::Vector6<f64>;

/// A rigid transform (rotation matrix and translation in m).
pub type Pose = nalgebra::IsometryMatrix3<f64>;

pub use diffik::{DampingOptions, DiffIkSolution, TwistFrame};
pub use dynamics::DynamicsError;
pub use ik::{ArmSide, Config, Elbow, IkError, IkSolution, IkSolutions, LimitViolation, Wrist};
pub use kinematics::JointFrames;
pub use model::{BodyInertia, Model, Payload};
pub use params::{
    ArmParams, DhConvention, DirectionalTorque, ParamError, Placement, ReferenceFrames, ToReference,
};
pub use poses::NamedPose;
pub use tool::{tool_down_at, MountedTool, Tool, ToolError};
pub use wrench::Wrench;

/// Named postures of the arm: READY, ZERO, NOMINAL, STRETCHED (Robotics Toolbox's `qr`, `qz`,
/// `qn`, `qs`).
///
/// A named pose is a physical posture, the same whatever the parameter set: it is defined once
/// in the reference convention (the standard-DH `puma560` set's joint angles, which the free
/// functions below return) and mapped into a set's own with [`crate::Model::named_pose`]. Code
/// that moves an arm asks the model (`model.named_pose(NamedPose::Ready)`); the free functions
/// are the reference set's vectors, e.g. for tests on `Model::puma560()`.
pub mod poses {
    use super::JointVector;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// A named posture of the arm.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub enum NamedPose {
        /// `qr`: READY, the arm straight up.
        Ready,
        /// `qz`: the reference set's zero angles (upper arm horizontal, forearm up: L-shaped).
        Zero,
        /// `qn`: nominal non-singular table-top picking pose.
        Nominal,
        /// `qs`: arm stretched out horizontally along the reference base x axis.
        Stretched,
    }

    impl NamedPose {
        /// Every named pose, READY first.
        pub const ALL: [NamedPose; 4] = [
            NamedPose::Ready,
            NamedPose::Zero,
            NamedPose::Nominal,
            NamedPose::Stretched,
        ];

        /// Short name: `qr`, `qz`, `qn`, `qs`.
        pub fn short_name(self) -> &'static str {
            match self {
                NamedPose::Ready => "qr",
                NamedPose::Zero => "qz",
                NamedPose::Nominal => "qn",
                NamedPose::Stretched => "qs",
            }
        }

        /// Long name: `ready`, `zero`, `nominal`, `stretched`.
        pub fn long_name(self) -> &'static str {
            match self {
                NamedPose::Ready => "ready",
                NamedPose::Zero => "zero",
                NamedPose::Nominal => "nominal",
                NamedPose::Stretched => "stretched",
            }
        }

        /// Looks a pose up by its short or long name.
        pub fn by_name(name: &str) -> Option<Self> {
            Self::ALL
                .into_iter()
                .find(|p| p.short_name() == name || p.long_name() == name)
        }

        /// The pose's joint angles in the reference convention (rad).
        pub fn reference_q(self) -> JointVector {
            match self {
                NamedPose::Ready => JointVector::new(0.0, FRAC_PI_2, -FRAC_PI_2, 0.0, 0.0, 0.0),
                NamedPose::Zero => JointVector::zeros(),
                NamedPose::Nominal => JointVector::new(0.0, FRAC_PI_4, -PI, 0.0, FRAC_PI_4, 0.0),
                NamedPose::Stretched => JointVector::new(0.0, 0.0, -FRAC_PI_2, 0.0, 0.0, 0.0),
            }
        }
    }

    /// `qr` in the reference convention: the vertical READY configuration (arm straight up).
    pub fn ready() -> JointVector {
        NamedPose::Ready.reference_q()
    }
    /// `qz` in the reference convention: all joint angles zero (L-shaped).
    pub fn zero() -> JointVector {
        NamedPose::Zero.reference_q()
    }
    /// `qn` in the reference convention: nominal non-singular table-top picking pose.
    pub fn nominal() -> JointVector {
        NamedPose::Nominal.reference_q()
    }
    /// `qs` in the reference convention: arm stretched out horizontally along x.
    pub fn stretched() -> JointVector {
        NamedPose::Stretched.reference_q()
    }
    /// Looks a named pose up by its short name (`qr`, `qz`, `qn`, `qs`) or long name (`ready`,
    /// `zero`, `nominal`, `stretched`): its reference-convention joint angles.
    pub fn by_name(name: &str) -> Option<JointVector> {
        NamedPose::by_name(name).map(NamedPose::reference_q)
    }
    /// All named poses in the reference convention: (short name, long name, q).
    pub fn all() -> [(&'static str, &'static str, JointVector); 4] {
        NamedPose::ALL.map(|p| (p.short_name(), p.long_name(), p.reference_q()))
    }
}
