//! Shared set-up of the simulator's tests.
#![allow(dead_code)]

use puma_model::{ArmParams, DirectionalTorque};

/// The reference parameter set without joint friction, for tests against frictionless
/// analytic results.
pub fn frictionless_params() -> ArmParams {
    let mut p = ArmParams::puma560();
    for j in p.joint.iter_mut() {
        j.viscous_motor_nm_s_per_rad = 0.0;
        j.coulomb_motor_nm = DirectionalTorque {
            positive: 0.0,
            negative: 0.0,
        };
        j.static_friction_motor_nm = j.coulomb_motor_nm;
    }
    p
}
