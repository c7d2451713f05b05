//! The tool's contact with the scene through the whole arm, against statics: a tip pushed on
//! the table with a known force settles where the surface's spring balances it, the joint
//! torques of the contact are `J^T f`, and the wrist sensor reads the carried weight plus the
//! contact, in its own frame.

use crate::common;
use common::frictionless_params;
use nalgebra::{Point3, Rotation3, Vector3};
use puma_hw::{ArmIo, IoConfig, N_JOINTS};
use puma_model::{JointVector, Model, Pose, Tool, Wrench};
use puma_sim::{Drive, Plant, PlantConfig, Scene, SimOptions, SimulatedArm};

/// The probe pointing straight down with its tip's centre at `tip` (base frame).
fn probe_down_at(model: &Model, tip: Vector3<f64>) -> JointVector {
    let target = Pose::from_parts(
        tip.into(),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    let guess = JointVector::new(0.0, 0.8, 3.0, 0.0, 0.6, 0.0);
    model.ik_nearest(&target, &guess).expect("reachable").q
}

#[test]
fn a_pushed_tip_settles_where_the_table_balances_it() {
    let tool = Tool::probe();
    let mut model = Model::from_params(frictionless_params()).unwrap();
    model.mount_tool(&tool);
    // Tip's centre just above the table (top at z = 0.372, tip radius 5 mm).
    let q0 = probe_down_at(&model, Vector3::new(0.55, -0.15, 0.372 + 0.0051));
    let mut config = PlantConfig::reference();
    config.backlash_deg = [0.0; N_JOINTS];
    let mut plant = Plant::new(model.clone(), &IoConfig::puma560(), config, q0);
    plant.set_scene(&Scene::table()).unwrap();
    let push_n = 10.0;
    let mut drive = Drive {
        current_command_a: [0.0; N_JOINTS],
        amplifier_on: [false; N_JOINTS],
        brakes_applied: false,
        external_torque_nm: [0.0; N_JOINTS],
        obstacle_nm: [0.0; N_JOINTS],
    };
    // Gravity compensation, a downward push at the tip through J^T, and joint damping so the
    // free directions come to rest.
    for _ in 0..30_000 {
        let s = *plant.state();
        let push = Wrench::force_at(Vector3::new(0.0, 0.0, -push_n), Vector3::zeros());
        let tau =
            model.gravity(&s.q) + model.jacobian(&s.q).transpose() * push.to_vector() - s.qd * 2.0;
        drive.external_torque_nm = tau.into();
        plant.step(&drive);
    }
    let contact = *plant.contact();
    let s = *plant.state();
    assert!(s.qd.amax() < 1e-4, "at rest: {:?}", s.qd);
    assert!(contact.in_contact());
    // The table answers the push: 10 N up, sunk 10 N / 2e5 N/m.
    assert!(
        (contact.force_n - Vector3::new(0.0, 0.0, push_n)).norm() < 0.01,
        "{contact:?}"
    );
    assert!(
        (contact.depth_m - push_n / 2.0e5).abs() < 1e-7,
        "{}",
        contact.depth_m
    );
    // The contact's joint torques are J^T f at the tip (moment about the centre is zero here).
    let expected = model.jacobian(&s.q).transpose()
        * Wrench::force_at(contact.force_n, Vector3::zeros()).to_vector();
    assert!((plant.contact_torque_nm() - expected).norm() < 1e-9);
    // The sensor bears the probe's weight and the contact, in its own frame: pointing down,
    // the sensor's z is world -z, so the weight (down) and the contact (up) are +z and -z.
    let load = plant.sensor_load();
    let weight = 0.5 * 9.81;
    let expected_fz = weight - contact.force_n.z;
    assert!(
        (load.force_n - Vector3::new(0.0, 0.0, expected_fz)).norm() < 0.02,
        "{load:?}"
    );
    assert!(
        load.torque_nm.norm() < 0.01,
        "both forces on the axis: {load:?}"
    );
}

#[test]
fn the_sensor_reads_the_probe_weight_at_rest_in_its_own_frame() {
    // A tilted pose in the air: the reading minus its bias is the weight's wrench in the
    // sensor frame, as the model's mounted tool computes it, within the noise.
    let q = JointVector::new(0.2, -0.4, 0.3, 0.5, -0.9, 0.4);
    let mut arm = SimulatedArm::new(SimOptions {
        initial_q: Some(q),
        tool: Some(Tool::probe()),
        ..SimOptions::default()
    });
    let sensor = arm
        .wrench_sensor()
        .expect("the probe sits on a sensor")
        .clone();
    let config = sensor.sensor_config().clone();
    let mut model = Model::puma560();
    model.mount_tool(&Tool::probe());
    let mounted = model.mounted_tool().unwrap().clone();
    let world_from_sensor = model.fk(&q) * mounted.tcp_from_sensor();
    let expected =
        mounted.weight_at_sensor(&world_from_sensor.rotation, &model.gravity_acceleration());
    let mut sum = [0.0; 6];
    let n = 200;
    for _ in 0..n {
        arm.advance(0.001);
        let raw = arm.read_inputs().unwrap().wrench.expect("sample");
        let si = config.to_si(&raw);
        let bias = arm.wrench_sensor().unwrap().bias_si();
        for k in 0..6 {
            sum[k] += (si[k] - bias[k]) / n as f64;
        }
    }
    let got = Wrench::from_array(&sum);
    // The arm sags a little with the brakes on; noise 0.1 N / sqrt(200).
    assert!(
        (got.force_n - expected.force_n).norm() < 0.05,
        "{got:?} vs {expected:?}"
    );
    assert!(
        (got.torque_nm - expected.torque_nm).norm() < 0.005,
        "{got:?} vs {expected:?}"
    );
    assert!(expected.force_n.norm() > 4.0);
}

#[test]
fn without_a_tool_nothing_touches_and_no_sensor_reads() {
    let mut arm = SimulatedArm::new(SimOptions::default());
    assert!(arm.wrench_sensor().is_none());
    let inputs = arm.read_inputs().unwrap();
    assert_eq!(inputs.wrench, None);
    assert!(!inputs.wrench_device_error);
    let _ = Point3::<f64>::origin();
}
