//! The "true" arm against the controllers' model: `SimOptions::friction_scale` scales the
//! friction the plant applies, and `SimOptions::payload` loads its flange with a mass at its
//! centre of mass; each checked against a reference computed from the parameter set itself.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Point3, Vector3};
use puma_hw::N_JOINTS;
use puma_model::{poses, ArmParams, JointVector, Model, Payload, Tool};
use puma_sim::{Drive, PlantConfig, SimOptions, SimulatedArm};

fn idle_drive() -> Drive {
    Drive {
        current_command_a: [0.0; N_JOINTS],
        amplifier_on: [false; N_JOINTS],
        brakes_applied: false,
        external_torque_nm: [0.0; N_JOINTS],
        obstacle_nm: [0.0; N_JOINTS],
    }
}

/// Joint velocities fast enough to slide on every joint, both directions (rad/s).
fn sliding_qd() -> JointVector {
    JointVector::new(0.3, -0.4, 0.5, -0.6, 0.7, -0.8)
}

/// The sliding friction of the reference sheet at joint velocity `qd`, joint side, straight
/// from the parameter file: viscous `B G^2 qd` plus the Coulomb level `Tc |G|` of the direction.
fn nominal_friction(qd: &JointVector) -> JointVector {
    let p = ArmParams::puma560();
    JointVector::from_fn(|i, _| {
        let j = &p.joint[i];
        let g = j.gear_ratio;
        let coulomb = if qd[i] > 0.0 {
            j.coulomb_motor_nm.positive
        } else {
            j.coulomb_motor_nm.negative
        };
        j.viscous_motor_nm_s_per_rad * g * g * qd[i] + coulomb * g.abs()
    })
}

/// The friction the plant of a simulated arm with `friction_scale` applies while every joint
/// slides at `qd`, measured from one sub-step without drive: on joints without backlash
/// `f = -(M qdd + b)` from the link's acceleration, on backlash joints (the friction acts on
/// the free rotor there, the gear in its dead band) `f = -J_rotor qdd_rotor`.
fn friction_felt(friction_scale: f64, qd: &JointVector) -> JointVector {
    let q = poses::nominal();
    let arm = SimulatedArm::new(SimOptions {
        friction_scale,
        initial_q: Some(q),
        tool: None,
        ..SimOptions::default()
    });
    let mut plant = arm.plant().clone();
    let mut state = *plant.state();
    state.q = q;
    state.qd = *qd;
    state.rotor_q = q;
    state.rotor_qd = *qd;
    state.current_a = [0.0; N_JOINTS];
    plant.set_state(state);
    plant.step(&idle_drive());
    let dt = plant.substep_s();
    let next = *plant.state();
    let qdd = (next.qd - qd) / dt;
    let rotor_qdd = (next.rotor_qd - qd) / dt;
    let model = plant.model();
    let link = -(model.inertia(&q) * qdd + model.rnea(&q, qd, &JointVector::zeros()));
    let rotor = Model::puma560().rotor_armature().component_mul(&rotor_qdd) * -1.0;
    let backlash = PlantConfig::reference().backlash_deg;
    JointVector::from_fn(|i, _| if backlash[i] > 0.0 { rotor[i] } else { link[i] })
}

/// With `friction_scale` 1.2 every joint's sliding friction (viscous and Coulomb, both
/// directions) is 1.2 times the parameter sheet's; with 1 it is the sheet's (the measurement
/// itself is right).
#[test]
fn friction_scale_scales_the_sliding_friction_the_plant_applies() {
    for qd in [sliding_qd(), -sliding_qd()] {
        let nominal = nominal_friction(&qd);
        for scale in [1.0, 1.2] {
            let felt = friction_felt(scale, &qd);
            for i in 0..N_JOINTS {
                assert!(nominal[i].abs() > 0.1, "joint {} has friction", i + 1);
                let expected = scale * nominal[i];
                assert!(
                    (felt[i] - expected).abs() < 1e-6 * expected.abs().max(1.0),
                    "scale {scale}, joint {}, qd {}: felt {} N m, expected {expected} N m",
                    i + 1,
                    qd[i],
                    felt[i]
                );
            }
        }
    }
}

/// The static (breakaway) levels are scaled too: joint 1 at rest at READY (no gravity on it)
/// under 1.1 times the sheet's breakaway torque slips on the nominal plant and stays put with
/// `friction_scale` 1.2, in both directions; and the plant's model reports every joint's
/// static levels 1.2 times the sheet's.
#[test]
fn friction_scale_scales_the_breakaway_levels() {
    let p = ArmParams::puma560();
    let scaled = SimulatedArm::new(SimOptions {
        friction_scale: 1.2,
        ..SimOptions::default()
    });
    let (sp, sn) = scaled.plant().model().static_friction();
    for i in 0..N_JOINTS {
        let j = &p.joint[i];
        let g = j.gear_ratio.abs();
        assert!((sp[i] - 1.2 * j.static_friction_motor_nm.positive * g).abs() < 1e-12);
        assert!((sn[i] - 1.2 * j.static_friction_motor_nm.negative * g).abs() < 1e-12);
    }
    let j1 = &p.joint[0];
    let breakaway = [
        j1.static_friction_motor_nm.positive * j1.gear_ratio.abs(),
        j1.static_friction_motor_nm.negative * j1.gear_ratio.abs(),
    ];
    for level in breakaway {
        for (scale, slips) in [(1.0, true), (1.2, false)] {
            let q = poses::ready();
            let arm = SimulatedArm::new(SimOptions {
                friction_scale: scale,
                initial_q: Some(q),
                ..SimOptions::default()
            });
            let mut plant = arm.plant().clone();
            let mut state = *plant.state();
            state.rotor_q = state.q;
            plant.set_state(state);
            let mut drive = idle_drive();
            drive.external_torque_nm[0] = 1.1 * level;
            plant.step(&drive);
            let qd = plant.state().qd[0];
            assert_eq!(
                qd != 0.0,
                slips,
                "scale {scale}, torque {} N m: joint 1 at {qd} rad/s",
                1.1 * level
            );
            if slips {
                assert_eq!(qd.signum(), level.signum());
            }
        }
    }
}

/// The gravity torques `dV/dq` of a point mass `m` at `point` (flange frame, m) on the
/// reference arm, by central differences of its potential energy `-m g . p(q)` with `p(q)` the
/// point in the world by the nominal model's forward kinematics.
fn point_gravity(q: &JointVector, mass_kg: f64, point: Vector3<f64>) -> JointVector {
    let model = Model::puma560();
    let g = model.gravity_acceleration();
    let potential = |q: &JointVector| -mass_kg * g.dot(&(model.fk(q) * Point3::from(point)).coords);
    let h = 1e-6;
    JointVector::from_fn(|i, _| {
        let mut up = *q;
        let mut down = *q;
        up[i] += h;
        down[i] -= h;
        (potential(&up) - potential(&down)) / (2.0 * h)
    })
}

fn postures() -> [JointVector; 3] {
    [
        poses::nominal(),
        JointVector::new(0.3, -0.8, 0.5, 1.1, 0.7, -0.4),
        JointVector::new(-1.0, 0.4, -1.2, -0.5, -1.3, 2.0),
    ]
}

/// A payload of 1 kg at (0, 0, 0.1) m in the flange frame changes the plant's gravity torques
/// by exactly those of that point mass (its centre of mass honoured, not the flange origin's),
/// with and without a tool on the flange (the tool's own mass is then in both).
#[test]
fn payload_adds_the_gravity_of_its_centre_of_mass() {
    let com = Vector3::new(0.0, 0.0, 0.1);
    let payload = Payload {
        mass_kg: 1.0,
        com_in_flange_m: com,
        inertia_com_kg_m2: Matrix3::zeros(),
    };
    for tool in [None, Some(Tool::probe())] {
        let bare = SimulatedArm::new(SimOptions {
            tool: tool.clone(),
            ..SimOptions::default()
        });
        let loaded = SimulatedArm::new(SimOptions {
            tool: tool.clone(),
            payload: Some(payload),
            ..SimOptions::default()
        });
        for q in postures() {
            let change = loaded.plant().model().gravity(&q) - bare.plant().model().gravity(&q);
            let expected = point_gravity(&q, 1.0, com);
            let at_origin = point_gravity(&q, 1.0, Vector3::zeros());
            assert!(
                (expected - at_origin).amax() > 0.05,
                "the offset matters here"
            );
            for i in 0..N_JOINTS {
                assert!(
                    (change[i] - expected[i]).abs() < 1e-7,
                    "tool {}, q {q:?}, joint {}: {} N m, expected {} N m",
                    tool.is_some(),
                    i + 1,
                    change[i],
                    expected[i]
                );
            }
        }
    }
}

/// `SimulatedArm::with_params` refuses friction scales that are not finite and positive with
/// an error naming the option (no panic), and builds the scaled plant for a valid one.
#[test]
fn friction_scale_is_checked_by_with_params() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = SimulatedArm::with_params(
            ArmParams::puma560(),
            SimOptions {
                friction_scale: bad,
                ..SimOptions::default()
            },
        )
        .err()
        .expect("refused");
        assert!(err.to_string().contains("friction_scale"), "{err}");
    }
    let arm = SimulatedArm::with_params(
        ArmParams::puma560(),
        SimOptions {
            friction_scale: 2.0,
            ..SimOptions::default()
        },
    )
    .expect("a valid scale");
    let reference = Model::puma560();
    assert!(
        (arm.plant().model().viscous_friction() - reference.viscous_friction() * 2.0).amax()
            < 1e-12
    );
}
