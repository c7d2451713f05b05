//! The plant's physics against analytic results: energy of free fall, stick/slip of Coulomb and
//! static friction, the backlash dead band, and the current loop's first-order response; and the
//! I/O-level effect of every injectable fault.

#![allow(clippy::needless_range_loop)]

use crate::common;
use common::frictionless_params;
use puma_hw::{ArmIo, CycleClock, IoConfig, RawOutputs, N_JOINTS};
use puma_model::{poses, JointVector, Model};
use puma_sim::{Drive, FaultSpec, Plant, PlantConfig, SimOptions, SimulatedArm};

fn idle_drive() -> Drive {
    Drive {
        current_command_a: [0.0; N_JOINTS],
        amplifier_on: [false; N_JOINTS],
        brakes_applied: false,
        external_torque_nm: [0.0; N_JOINTS],
        obstacle_nm: [0.0; N_JOINTS],
    }
}

/// Free fall without friction: the semi-implicit Euler plant keeps total mechanical energy
/// (links, rotors, gear springs) within 0.2 % of the energy exchanged over two seconds.
#[test]
fn free_fall_energy() {
    let mut config = PlantConfig::reference();
    config.gear_damping_nm_s_per_rad = [0.0; N_JOINTS];
    config.hard_stop_margin_deg = 720.0;
    let model = Model::from_params(frictionless_params()).unwrap();
    let q0 = JointVector::new(0.3, 0.4, -1.2, 0.5, 0.8, 0.2);
    let mut plant = Plant::new(model, &IoConfig::puma560(), config, q0);
    let e0 = plant.mechanical_energy();
    let v0 = plant.model().potential_energy(&q0);
    let mut worst: f64 = 0.0;
    let mut max_kinetic: f64 = 0.0;
    for _ in 0..20_000 {
        plant.step(&idle_drive());
        worst = worst.max((plant.mechanical_energy() - e0).abs());
        let s = plant.state();
        max_kinetic = max_kinetic.max(e0 - plant.model().potential_energy(&s.q) - (e0 - v0));
    }
    eprintln!("free fall: worst energy error {worst:.3e} J of {max_kinetic:.2} J exchanged");
    assert!(max_kinetic > 5.0, "the arm fell: {max_kinetic} J exchanged");
    assert!(
        worst < 2e-3 * max_kinetic,
        "energy drift {worst} J of {max_kinetic} J"
    );
}

/// Joint 1 at READY (vertical axis, so no gravity on it; joints 2 and 3 held by their own static
/// friction). Below the static level nothing moves; above it the joint accelerates exactly as
/// `J w' = tau - Tc - B w`, and once the torque is removed it coasts to a stop in
/// `(J/B) ln(1 + B w0 / Tc)` and sticks.
#[test]
fn stick_slip_of_joint_one_matches_analytic_solution() {
    let model = Model::puma560();
    let io = IoConfig::puma560();
    let j = model.inertia(&poses::ready())[(0, 0)];
    let b = model.viscous_friction()[0];
    let tc = model.coulomb_friction().0[0];
    let ts = model.static_friction().0[0];
    let amps_per_nm = 1.0 / (io.joint[0].gear_ratio * io.joint[0].torque_constant_nm_per_a);
    let mut plant = Plant::new(model.clone(), &io, PlantConfig::reference(), poses::ready());
    let dt = plant.substep_s();
    let mut drive = idle_drive();
    drive.amplifier_on[0] = true;

    // Below breakaway: stuck, exactly.
    drive.current_command_a[0] = 0.9 * ts * amps_per_nm;
    for _ in 0..5000 {
        plant.step(&drive);
    }
    assert_eq!(plant.state().qd[0], 0.0);
    assert_eq!(plant.state().q[0], poses::ready()[0]);

    // Above breakaway: first-order velocity rise (the current loop's 0.3 ms lag is the only
    // difference).
    let tau = 50.0;
    drive.current_command_a[0] = tau * amps_per_nm;
    let steps = 2000;
    for _ in 0..steps {
        plant.step(&drive);
    }
    let t = steps as f64 * dt;
    let expected = (tau - tc) / b * (1.0 - (-b * t / j).exp());
    let w0 = plant.state().qd[0];
    assert!(
        (w0 - expected).abs() < 0.01 * expected,
        "{w0} vs {expected}"
    );
    // Joints 2 and 3 stay stuck (the wrist links may swing inside their backlash).
    for i in 1..3 {
        assert_eq!(plant.state().qd[i], 0.0, "joint {} moved", i + 1);
    }

    // Torque off: coast to a stop and stick.
    drive.current_command_a[0] = 0.0;
    let mut stopped_after = None;
    for k in 0..20_000 {
        plant.step(&drive);
        if stopped_after.is_none() && plant.state().qd[0] == 0.0 {
            stopped_after = Some(k as f64 * dt);
        }
    }
    let t_stop = stopped_after.expect("joint 1 stopped");
    let expected = j / b * (1.0 + b * w0 / tc).ln();
    assert!(
        (t_stop - expected).abs() < 0.02 * expected,
        "{t_stop} vs {expected}"
    );
    assert_eq!(plant.state().qd[0], 0.0);
}

/// Wrist joint 6 with its rotor held by static friction: a small torque on the link turns it
/// through half the dead band plus the mesh deflection tau/k; the opposite torque takes it to
/// the other side, a full dead band away.
#[test]
fn backlash_dead_band() {
    let config = PlantConfig::reference();
    let half = 0.5 * config.backlash_deg[5].to_radians();
    let k = config.gear_stiffness_nm_per_rad[5];
    let mut plant = Plant::new(
        Model::puma560(),
        &IoConfig::puma560(),
        config,
        poses::ready(),
    );
    let mut drive = idle_drive();
    drive.brakes_applied = true;
    let tau = 0.1;
    let mut deflection = |torque: f64, plant: &mut Plant| {
        drive.external_torque_nm[5] = torque;
        for _ in 0..10_000 {
            plant.step(&drive);
        }
        let s = plant.state();
        s.q[5] - s.rotor_q[5]
    };
    let rotor_before = plant.state().rotor_q[5];
    let plus = deflection(tau, &mut plant);
    let minus = deflection(-tau, &mut plant);
    assert!((plus - (half + tau / k)).abs() < 1e-7, "{plus}");
    assert!((minus + (half + tau / k)).abs() < 1e-7, "{minus}");
    // The rotor stays (all but the nanoradians the first mesh impact slips it).
    assert!((plant.state().rotor_q[5] - rotor_before).abs() < 1e-6);
}

/// The analog current servo is a first-order lag: after a step the current is
/// `I (1 - exp(-t / tau))` with `tau = 1 / (2 pi f)` at every sub-step.
#[test]
fn current_loop_step_response_is_first_order() {
    let io = IoConfig::puma560();
    let tau = 1.0 / (std::f64::consts::TAU * io.joint[1].current_loop_bandwidth_hz);
    let mut plant = Plant::new(
        Model::puma560(),
        &io,
        PlantConfig::reference(),
        poses::ready(),
    );
    let dt = plant.substep_s();
    let mut drive = idle_drive();
    drive.brakes_applied = true;
    drive.amplifier_on[1] = true;
    drive.current_command_a[1] = 2.0;
    for n in 1..=40 {
        plant.step(&drive);
        let expected = 2.0 * (1.0 - (-(n as f64) * dt / tau).exp());
        let got = plant.state().current_a[1];
        assert!(
            (got - expected).abs() < 1e-12,
            "step {n}: {got} vs {expected}"
        );
    }
}

/// At speed the back-EMF leaves less voltage to drive current: joint 1 spinning at 2.6 rad/s
/// (37 V of back-EMF on a 40 V supply) gets only (40 - 37.1) / 1.6 = 1.8 A forwards.
#[test]
fn back_emf_limits_the_current_at_speed() {
    let io = IoConfig::puma560();
    let j = &io.joint[0];
    let mut plant = Plant::new(
        Model::puma560(),
        &io,
        PlantConfig::reference(),
        poses::ready(),
    );
    let mut s = *plant.state();
    s.qd[0] = 2.6;
    s.rotor_qd[0] = 2.6;
    plant.set_state(s);
    let mut drive = idle_drive();
    drive.amplifier_on[0] = true;
    // Negative G: positive joint speed is negative motor speed; forwards is negative current.
    drive.current_command_a[0] = -j.current_limit_a;
    for _ in 0..16 {
        plant.step(&drive);
    }
    let motor_speed = j.gear_ratio * plant.state().qd[0];
    let limit = (-j.supply_voltage_v - j.torque_constant_nm_per_a * motor_speed)
        / j.armature_resistance_ohm;
    assert!(limit > -2.0 && limit < -1.5, "{limit}");
    let i = plant.state().current_a[0];
    assert!((i - limit).abs() < 0.05 * limit.abs(), "{i} vs {limit}");
}

fn arm_with(faults: &[&str]) -> SimulatedArm {
    SimulatedArm::new(SimOptions {
        seed: 11,
        initial_q: Some(poses::nominal()),
        faults: faults
            .iter()
            .map(|f| f.parse::<FaultSpec>().unwrap())
            .collect(),
        ..SimOptions::default()
    })
}

fn run_for(arm: &mut SimulatedArm, outputs: &RawOutputs, seconds: f64) {
    arm.write_outputs(outputs).unwrap();
    let deadline = arm.now_ns() + (seconds * 1e9) as u64;
    arm.wait_until(deadline);
}

fn moving_outputs(arm: &SimulatedArm, joint: usize, torque: f64) -> RawOutputs {
    let mut t = [0.0; N_JOINTS];
    t[joint] = torque;
    RawOutputs {
        dac_codes: arm.conversion().torque_to_dac(&t).codes,
        amplifiers_enabled: true,
        brakes_released: true,
        clear_index_latch: [false; N_JOINTS],
    }
}

#[test]
fn encoder_faults_show_in_the_counters() {
    let mut stuck = arm_with(&["encoder-stuck:4@0.1"]);
    let out = moving_outputs(&stuck, 3, 8.0);
    run_for(&mut stuck, &out, 0.1);
    let at_fault = stuck.read_inputs().unwrap().encoder_counts[3];
    run_for(&mut stuck, &out, 0.2);
    let later = stuck.read_inputs().unwrap().encoder_counts[3];
    assert_eq!(at_fault, later);
    assert!(
        (stuck.true_q()[3] - poses::nominal()[3]).abs() > 0.01,
        "the joint did move"
    );

    let mut jump = arm_with(&["encoder-jump:2@0.05"]);
    let before = jump.read_inputs().unwrap().encoder_counts[1];
    run_for(&mut jump, &RawOutputs::SAFE, 0.1);
    let after = jump.read_inputs().unwrap().encoder_counts[1];
    let d = (after.wrapping_sub(before) & 0xFFFF) as i64;
    assert_eq!(d, PlantConfig::reference().encoder_jump_counts);
}

#[test]
fn potentiometer_open_circuit_reads_full_scale() {
    let mut a = arm_with(&["pot-open:3@0.01"]);
    assert!(a.read_inputs().unwrap().pot_adc[2] < 4095);
    run_for(&mut a, &RawOutputs::SAFE, 0.02);
    assert_eq!(a.read_inputs().unwrap().pot_adc[2], 4095);
}

#[test]
fn amplifier_fault_cuts_current_and_sets_the_fault_line() {
    let mut a = arm_with(&["amp-fault:2@0.05"]);
    let out = moving_outputs(&a, 1, 20.0);
    run_for(&mut a, &out, 0.04);
    assert!(a.plant().state().current_a[1].abs() > 0.1);
    run_for(&mut a, &out, 0.06);
    assert!(a.read_inputs().unwrap().amplifier_fault[1]);
    assert!(a.plant().state().current_a[1].abs() < 1e-6);
}

#[test]
fn stuck_dac_keeps_its_last_code() {
    let mut a = arm_with(&["dac-stuck:6@0.05"]);
    let out = moving_outputs(&a, 5, 2.0);
    run_for(&mut a, &out, 0.06);
    let i_before = a.plant().state().current_a[5];
    run_for(
        &mut a,
        &RawOutputs {
            amplifiers_enabled: true,
            brakes_released: true,
            ..RawOutputs::SAFE
        },
        0.05,
    );
    let i_after = a.plant().state().current_a[5];
    assert!(i_before.abs() > 0.1);
    assert!((i_after - i_before).abs() < 1e-3 * i_before.abs());
}

#[test]
fn power_loss_and_estop_drop_power_and_brake() {
    for (fault, estop) in [("power-loss@0.05", false), ("estop@0.05", true)] {
        let mut a = arm_with(&[fault]);
        let out = moving_outputs(&a, 0, 30.0);
        run_for(&mut a, &out, 0.2);
        let inputs = a.read_inputs().unwrap();
        assert!(!inputs.arm_power_on, "{fault}");
        assert_eq!(inputs.estop_pressed, estop, "{fault}");
        assert!(a.plant().state().current_a[0].abs() < 1e-6);
        let q = a.true_q();
        run_for(&mut a, &out, 0.5);
        // Brakes hold joints 1-3 although the controller still asks for torque.
        for i in 0..3 {
            assert!(
                (a.true_q()[i] - q[i]).abs() < 1e-4,
                "{fault} joint {}",
                i + 1
            );
        }
    }
}

#[test]
fn collision_pushes_against_the_motion() {
    let mut free = arm_with(&[]);
    let mut hit = arm_with(&["collision:1@0.2"]);
    let out = moving_outputs(&free, 0, 40.0);
    run_for(&mut free, &out, 0.4);
    run_for(&mut hit, &out, 0.4);
    assert!(free.plant().state().qd[0] > 0.1);
    assert!(hit.plant().state().qd[0] < free.plant().state().qd[0] - 0.05);
}

/// An obstacle stops the link but never drives it back: a wrist joint (no brake) with the
/// amplifiers off, hit while coasting, comes to rest instead of being flung the other way.
#[test]
fn a_collision_resists_motion_and_never_drives_the_joint_back() {
    let mut hit = arm_with(&["collision:6@0.2"]);
    let out = moving_outputs(&hit, 5, 0.5);
    run_for(&mut hit, &out, 0.2);
    let q_hit = hit.true_q()[5];
    let v_hit = hit.plant().state().qd[5];
    assert!(v_hit > 0.1 && v_hit < 2.0, "joint 6 moving at {v_hit}");
    // Amplifiers off from the hit on: only the obstacle, friction and gravity act.
    run_for(&mut hit, &RawOutputs::SAFE, 0.4);
    let qd = hit.plant().state().qd[5];
    assert!(qd.abs() < 0.05, "joint 6 at {qd} rad/s after the hit");
    // It stopped short ahead of where it was hit, not behind it.
    let q = hit.true_q()[5];
    assert!(q >= q_hit - 1e-3, "driven back from {q_hit} to {q}");
}

#[test]
fn same_seed_same_arm_different_seed_different_power_on() {
    let mut a = SimulatedArm::new(SimOptions {
        seed: 5,
        ..SimOptions::default()
    });
    let mut b = SimulatedArm::new(SimOptions {
        seed: 5,
        ..SimOptions::default()
    });
    let c = SimulatedArm::new(SimOptions {
        seed: 6,
        ..SimOptions::default()
    });
    assert_eq!(a.true_q(), b.true_q());
    assert_ne!(a.true_q(), c.true_q());
    for _ in 0..50 {
        a.advance(1e-3);
        b.advance(1e-3);
        assert_eq!(a.read_inputs().unwrap(), b.read_inputs().unwrap());
    }
}

#[test]
fn wall_clock_pacing_takes_real_time() {
    // The arm's wall clock starts when it is built: measure from before that.
    let start = std::time::Instant::now();
    let mut a = SimulatedArm::new(SimOptions {
        pacing: puma_sim::Pacing::WallClock,
        ..SimOptions::default()
    });
    let deadline = a.now_ns() + 50_000_000;
    a.wait_until(deadline);
    assert!(start.elapsed() >= std::time::Duration::from_millis(50));
    assert_eq!(a.now_ns(), deadline);
}

/// The "true" arm can be perturbed against the controllers' model: masses and inertias +10 %
/// scale every gravity torque by exactly 1.1, and a payload adds its weight.
#[test]
fn perturbed_plant_differs_from_the_nominal_model() {
    let nominal = Model::puma560();
    let heavy = SimulatedArm::new(SimOptions {
        inertia_scale: 1.1,
        ..SimOptions::default()
    });
    let q = poses::nominal();
    let g_nominal = nominal.gravity(&q);
    let g_heavy = heavy.plant().model().gravity(&q);
    for i in 0..N_JOINTS {
        assert!(
            (g_heavy[i] - 1.1 * g_nominal[i]).abs() < 1e-12,
            "joint {}",
            i + 1
        );
    }
    let loaded = SimulatedArm::new(SimOptions {
        payload: Some(puma_model::Payload {
            mass_kg: 2.0,
            com_in_flange_m: nalgebra::Vector3::new(0.0, 0.0, 0.1),
            inertia_com_kg_m2: nalgebra::Matrix3::zeros(),
        }),
        ..SimOptions::default()
    });
    assert!(loaded.plant().model().gravity(&q)[1] > g_nominal[1] + 5.0);
}

/// A joint driven into its hard stop at full torque stays there, a few degrees past the soft
/// limit, without the integration going unstable.
#[test]
fn hard_stop_holds_a_joint_driven_into_it() {
    let mut a = SimulatedArm::new(SimOptions {
        initial_q: Some(JointVector::new(0.0, 1.57, -1.57, 2.8, 0.0, 0.0)),
        ..SimOptions::default()
    });
    let conv = a.conversion().clone();
    let mut tau = [0.0; N_JOINTS];
    tau[3] = conv.max_joint_torque_nm[3];
    let out = RawOutputs {
        dac_codes: conv.torque_to_dac(&tau).codes,
        amplifiers_enabled: true,
        brakes_released: false,
        clear_index_latch: [false; N_JOINTS],
    };
    a.write_outputs(&out).unwrap();
    let upper = Model::puma560().upper_limits()[3];
    let stop = upper + PlantConfig::reference().hard_stop_margin_deg.to_radians();
    for _ in 0..300 {
        a.advance(0.01);
        let q = a.true_q()[3];
        assert!(q.is_finite() && q < stop + 0.2, "{}", q.to_degrees());
    }
    assert!(a.true_q()[3] > stop - 0.01, "the joint reached the stop");
    assert!(a.plant().state().qd[3].abs() < 0.05);
}

#[test]
fn collision_size_is_set_per_arm_and_bad_sizes_are_refused() {
    // The velocity a collision takes off in 0.2 s scales with its size: against the free run,
    // half the default torque loses about half the speed (friction is the same in all three).
    let out_free = {
        let free = arm_with(&[]);
        moving_outputs(&free, 0, 40.0)
    };
    let lost = |fraction: Option<f64>| {
        let mut free = arm_with(&[]);
        let mut hit = arm_with(&["collision:1@0.2"]);
        if let Some(f) = fraction {
            hit.set_collision_torque_fraction(f).unwrap();
            assert_eq!(hit.collision_torque_fraction(), f);
        }
        run_for(&mut free, &out_free, 0.4);
        run_for(&mut hit, &out_free, 0.4);
        free.plant().state().qd[0] - hit.plant().state().qd[0]
    };
    let default = lost(None);
    let half = lost(Some(0.2));
    assert!(default > 0.05, "default collision took off {default} rad/s");
    assert!(
        (half / default - 0.5).abs() < 0.1,
        "half-size collision took off {half} rad/s against {default}"
    );
    let mut arm = arm_with(&[]);
    for bad in [f64::NAN, -0.1, 11.0] {
        let e = arm.set_collision_torque_fraction(bad).unwrap_err();
        assert!(e.to_string().contains("collision_torque_fraction"), "{e}");
    }
    assert_eq!(arm.collision_torque_fraction(), 0.4);
}
