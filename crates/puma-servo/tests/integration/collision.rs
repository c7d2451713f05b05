//! Check 13 (collision): the threshold's derivation against the models, the smallest collision
//! detected per joint at speed and near rest, the simulator's default collision on every joint
//! at several times of a motion and while holding, and no false positive in the experiment.

use puma_control::AnyController;
use puma_hw::{CalibrationOptions, Conversion, IoConfig, N_JOINTS};
use puma_model::{JointVector, Model, Payload};
use puma_servo::{Command, FaultRecord, ServoConfig, ServoLoop, ServoState};
use puma_sim::{FaultKind, SimOptions, SimulatedArm};
use puma_traj::JointMove;

/// The servo tests' motion: every joint 0.4-0.7 rad in 2 s.
const MOTION: JointVector = JointVector::new(0.7, -0.6, 0.5, 0.4, -0.4, 0.5);
const MOTION_S: f64 = 2.0;
/// How long after a collision starts (0.5 s long) it must have been found (s).
const WATCH_S: f64 = 0.8;

/// When the collision starts: this far into the motion, or holding after it.
#[derive(Debug, Clone, Copy)]
enum When {
    Moving(f64),
    Holding,
}

impl When {
    fn seconds_after_start(self) -> f64 {
        match self {
            When::Moving(t) => t,
            // 1.5 s after the motion ends: settled.
            When::Holding => MOTION_S + 1.5,
        }
    }
}

/// A calibrated loop with `controller` that has run the motion until `when`, then a collision of
/// `fraction` of the joint's torque range on `joint` (1-based), watched for `WATCH_S`. Returns the
/// fault record (if any) and the joint's speed when the collision started (rad/s).
fn probe(controller: &str, joint: usize, fraction: f64, when: When) -> (Option<FaultRecord>, f64) {
    let arm = SimulatedArm::new(SimOptions {
        seed: 7,
        initial_q: Some(JointVector::new(0.1, 1.2, -1.9, 0.2, 0.5, 0.1)),
        ..SimOptions::default()
    });
    let mut s = ServoLoop::new(
        arm,
        Model::puma560(),
        &IoConfig::puma560(),
        AnyController::by_name(controller).unwrap(),
        ServoConfig::default(),
    )
    .unwrap();
    s.calibrate(CalibrationOptions::default()).unwrap();
    assert_eq!(s.state(), ServoState::Holding, "{controller}: calibration");
    let mut h = s.take_handle().unwrap();
    let from = JointVector::from(s.status().q_des);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        from,
        from + MOTION,
        MOTION_S,
    ))))
    .ok()
    .unwrap();
    s.run_for(when.seconds_after_start());
    assert!(
        s.last_fault().is_none(),
        "{controller}: fault before the collision: {:?}",
        s.last_fault()
    );
    let speed = s.status().qd[joint - 1];
    s.arm_mut().set_collision_torque_fraction(fraction).unwrap();
    s.arm_mut().inject_now(FaultKind::Collision, Some(joint));
    s.run_for(WATCH_S);
    (s.last_fault().copied(), speed)
}

fn found_collision(record: &Option<FaultRecord>) -> bool {
    record
        .as_ref()
        .is_some_and(|r| r.violations.contains_name("collision"))
}

fn default_collision_everywhere(controller: &str) {
    let mut missed = Vec::new();
    let mut accepted_other = Vec::new();
    for joint in 1..=N_JOINTS {
        for when in [
            When::Moving(0.3),
            When::Moving(1.0),
            When::Moving(1.7),
            When::Holding,
        ] {
            let (record, speed) = probe(controller, joint, 0.4, when);
            eprintln!(
                "{controller} joint {joint} {when:?} (speed {speed:.3} rad/s): {:?}",
                record.map(|r| (
                    r.reason.to_string(),
                    r.violations.names().collect::<Vec<_>>()
                ))
            );
            if found_collision(&record) {
                continue;
            }
            // Near rest (slower than 0.2 rad/s when it starts) a collision can show as
            // something else or as nothing, and physics says why:
            let near_rest = speed.abs() < 0.2;
            let accepted = match &record {
                // Wrist: the rotor, which carries the encoder, is held by its stiction while the
                // collision twists the link through the 500 N m/rad gear (9 N m: more than
                // 1 deg): the potentiometer on the link moves while the encoder does not.
                Some(r) if joint >= 4 => near_rest && r.violations.names().eq(["encoder-stuck"]),
                // The simulator's collision is an obstacle: it resists the link's motion and
                // never drives it, so on a joint at rest it exerts nothing, and a slow joint it
                // stops within the observer's 20 ms is then held by stiction and the controller
                // with torques that friction alone could explain (half the static range from
                // its middle): as far as any model can tell, nothing happened, and the arm
                // stopped short.
                None => near_rest,
                Some(_) => false,
            };
            if !accepted {
                missed.push(format!("joint {joint} {when:?}: {record:?}"));
            } else {
                accepted_other.push(format!("joint {joint} {when:?}"));
            }
        }
    }
    eprintln!(
        "{controller}: {} of 24 found as collisions; near rest otherwise: {accepted_other:?}",
        24 - accepted_other.len() - missed.len()
    );
    assert!(missed.is_empty(), "{controller}: missed {missed:#?}");
    // Every case at speed must be found as a collision (the exceptions are near rest only:
    // holding, and the end of the motion).
    assert!(
        accepted_other.len() <= 12,
        "{controller}: {accepted_other:?}"
    );
}

#[test]
fn the_default_collision_is_found_on_every_joint_with_pd() {
    default_collision_everywhere("pd");
}

#[test]
fn the_default_collision_is_found_on_every_joint_with_ct() {
    default_collision_everywhere("ct");
}

#[test]
fn the_default_collision_is_found_on_every_joint_with_ct_full() {
    default_collision_everywhere("ct-full");
}

fn scaled(scale: f64) -> Model {
    let mut params = Model::puma560().params().clone();
    for j in params.joint.iter_mut() {
        j.mass_kg *= scale;
        j.inertia_kg_m2.xx *= scale;
        j.inertia_kg_m2.yy *= scale;
        j.inertia_kg_m2.zz *= scale;
        j.inertia_kg_m2.xy *= scale;
        j.inertia_kg_m2.yz *= scale;
        j.inertia_kg_m2.xz *= scale;
    }
    Model::from_params(params).unwrap()
}

#[test]
fn the_collision_threshold_covers_the_model_mismatch_of_the_experiment_plants() {
    let nominal = Model::puma560();
    let heavy = scaled(1.1);
    let mut loaded = Model::puma560();
    loaded.set_payload(Some(Payload {
        mass_kg: 1.0,
        com_in_flange_m: nalgebra::Vector3::zeros(),
        inertia_com_kg_m2: nalgebra::Matrix3::zeros(),
    }));
    let conv = Conversion::new(&IoConfig::puma560());
    let lo = *nominal.lower_limits();
    let hi = *nominal.upper_limits();
    let acc = [8.0, 8.0, 8.0, 16.0, 16.0, 16.0];
    let mut seed = 3u64;
    let mut uniform = move |a: f64, b: f64| {
        // 64-bit linear congruential generator (Knuth's MMIX constants), top 53 bits.
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        a + (b - a) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
    };
    let mut dg_heavy = [0.0f64; 6];
    let mut dg_load = [0.0f64; 6];
    let mut dm = [0.0f64; 6];
    let mut dc = [0.0f64; 6];
    let mut g = [0.0f64; 6];
    for _ in 0..5000 {
        let q = JointVector::from_fn(|i, _| uniform(lo[i], hi[i]));
        // Up to 1 rad/s per joint, either way.
        let qd = JointVector::from_fn(|_, _| uniform(-1.0, 1.0));
        let cn = nominal.coriolis(&q, &qd);
        let ch = heavy.coriolis(&q, &qd);
        let cl = loaded.coriolis(&q, &qd);
        let gn = nominal.gravity(&q);
        let gh = heavy.gravity(&q);
        let gl = loaded.gravity(&q);
        let mn = nominal.inertia(&q);
        let mh = heavy.inertia(&q);
        let ml = loaded.inertia(&q);
        for i in 0..6 {
            g[i] = g[i].max(gn[i].abs());
            dc[i] = dc[i].max((ch[i] - cn[i]).abs()).max((cl[i] - cn[i]).abs());
            dg_heavy[i] = dg_heavy[i].max((gh[i] - gn[i]).abs());
            dg_load[i] = dg_load[i].max((gl[i] - gn[i]).abs());
            let mut a = 0.0;
            for j in 0..6 {
                a +=
                    ((mh[(i, j)] - mn[(i, j)]).abs()).max((ml[(i, j)] - mn[(i, j)]).abs()) * acc[j];
            }
            dm[i] = dm[i].max(a);
        }
    }
    // The constant part covers, with its 1.25 margin, the larger gravity mismatch, the current
    // loops' lag (K tau_c of a full swing) and the DAC step; the inertia and Coriolis errors the
    // supervisor scales per tick cover the sampled ones (and not by far more).
    let limits = puma_servo::SafetyLimits::puma560(
        (*nominal.lower_limits()).into(),
        (*nominal.upper_limits()).into(),
        conv.max_velocity_rad_s,
        conv.max_joint_torque_nm,
    );
    let k = limits.collision_observer_gain;
    for i in 0..N_JOINTS {
        let max = conv.max_joint_torque_nm[i];
        let lag = k / (std::f64::consts::TAU * 500.0) * 2.0 * max;
        let bound = dg_heavy[i].max(dg_load[i]) + lag + 2.0 * max / 4096.0;
        let threshold = limits.collision_threshold_nm[i];
        let (inertia, coriolis) = (
            limits.collision_inertia_error_nm[i],
            limits.collision_coriolis_error_nm[i],
        );
        eprintln!(
            "joint {}: |g| {:.2}, dg {:.3}/{:.3}, lag {:.2}: bound {bound:.2}, threshold {threshold:.2}; \
             dM qdd {:.4} (limit {inertia}), dC qd {:.4} (limit {coriolis})",
            i + 1, g[i], dg_heavy[i], dg_load[i], lag, dm[i], dc[i]
        );
        assert!(
            threshold >= 1.249 * bound && threshold <= 1.3 * bound,
            "joint {}: threshold {threshold} against bound {bound}",
            i + 1
        );
        assert!(
            inertia >= dm[i] && inertia <= 1.02 * dm[i] + 0.008,
            "joint {}: inertia error {inertia} against {}",
            i + 1,
            dm[i]
        );
        assert!(
            coriolis >= dc[i] && coriolis <= 1.05 * dc[i] + 0.001,
            "joint {}: Coriolis error {coriolis} against {}",
            i + 1,
            dc[i]
        );
    }
}

/// The smallest collision found within `WATCH_S` on `joint`, as a fraction of its torque range, by
/// bisection between 0 and 1 (5 probes: to 1/32).
fn smallest_found(controller: &str, joint: usize, when: When) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..5 {
        let mid = 0.5 * (lo + hi);
        if found_collision(&probe(controller, joint, mid, when).0) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

#[test]
fn sensitivity_per_joint_at_speed_and_near_rest() {
    let conv = Conversion::new(&IoConfig::puma560());
    eprintln!("| joint | at speed (1.0 s into the motion) | slow (0.1 s into the motion) |");
    eprintln!("|---|---|---|");
    let mut table = Vec::new();
    for joint in 1..=N_JOINTS {
        let at_speed = smallest_found("pd", joint, When::Moving(1.0));
        // Near rest: the motion's start (0.05-0.1 rad/s). A joint at rest meets no obstacle.
        let holding = smallest_found("pd", joint, When::Moving(0.1));
        let max = conv.max_joint_torque_nm[joint - 1];
        eprintln!(
            "| {joint} | {:.0} % ({:.1} N m) | {:.0} % ({:.1} N m) |",
            100.0 * at_speed,
            at_speed * max,
            100.0 * holding,
            holding * max
        );
        table.push((joint, at_speed, holding));
    }
    for (joint, at_speed, holding) in table {
        // The default collision (40 %) is found at speed on every joint ...
        assert!(at_speed <= 0.4, "joint {joint}: at speed {at_speed}");
        // ... and nothing below 3 % is (that would be noise, not sensitivity).
        assert!(at_speed >= 0.03, "joint {joint}: at speed {at_speed}");
        // Slow, a collision must beat stiction as well: found below the whole range, except on
        // joint 1, whose static friction is 53 % of its torque range and which moves at
        // 0.01 rad/s there: the obstacle stops it at once, and stiction then holds it with
        // torques friction alone explains.
        if joint > 1 {
            assert!(holding < 1.0, "joint {joint}: slow {holding}");
        }
    }
}

/// A plant whose friction is 20 % off its model (either way) runs the power-on calibration,
/// the servo tests' motion and a hold without a collision once the supervisor is told the
/// friction is that uncertain (`SafetyLimits::collision_friction_uncertainty` 0.2).
#[test]
fn friction_off_by_a_fifth_is_no_collision() {
    for scale in [0.8, 1.2] {
        for controller in ["pd", "ct-full"] {
            let arm = SimulatedArm::new(SimOptions {
                seed: 4,
                friction_scale: scale,
                initial_q: Some(JointVector::new(0.1, 1.2, -1.9, 0.2, 0.5, 0.1)),
                ..SimOptions::default()
            });
            let chosen = AnyController::by_name(controller).unwrap();
            let mut servo = ServoLoop::new(
                arm,
                Model::puma560(),
                &IoConfig::puma560(),
                chosen,
                ServoConfig::default(),
            )
            .unwrap();
            let mut limits = *servo.limits();
            limits.collision_friction_uncertainty = 0.2;
            servo.set_limits(limits);
            let mut handle = servo.take_handle().unwrap();
            let calibrated = servo.calibrate(CalibrationOptions::default());
            assert!(
                calibrated.is_ok(),
                "{controller} x{scale}: {calibrated:?} {:?}",
                servo.last_fault()
            );
            let start = JointVector::from(servo.status().q_des);
            assert!(handle
                .send(Command::Move(Box::new(JointMove::with_duration(
                    start,
                    start + MOTION,
                    MOTION_S
                ))))
                .is_ok());
            servo.run_for(MOTION_S + 1.0);
            assert_eq!(
                servo.state(),
                ServoState::Holding,
                "{controller} x{scale}: {:?}",
                servo.last_fault()
            );
        }
    }
}
