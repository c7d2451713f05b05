//! Where the two parameter sets agree and where they differ, and the mapping between them.
//!
//! Both describe the same arm: Robotics Toolbox's standard-DH consensus model (the reference set)
//! and the Armstrong-Khatib-Burdick 1986 modified-DH model the seed paper's controller used. The
//! AKB file maps its joint angles onto the reference's (`to_reference`: joints 2 and 3 counted
//! from a zero half a turn away, `q2_ref = q2 + 180 deg`, `q3_ref = q3 - 180 deg`) and its frames
//! (`[reference_frames]`: base at the shoulder turned half a turn about the vertical, flange turned
//! half a turn about its z). Through that mapping the forward kinematics agree exactly where the
//! geometry agrees; the AKB forearm is 1.3 mm longer and its shoulder offset 0.05 mm longer,
//! its rotors heavier.

#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Vector3};
use puma_model::{poses, ArmParams, JointVector, Model, NamedPose, Pose, ToReference};
use rand::{Rng, SeedableRng};

/// Random reference-convention joint vectors within the reference model's limits.
fn random_reference_q(count: usize, seed: u64) -> Vec<JointVector> {
    let reference = Model::puma560();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            JointVector::from_fn(|i, _| {
                rng.gen_range(reference.lower_limits()[i]..reference.upper_limits()[i])
            })
        })
        .collect()
}

/// Largest rotation-matrix entry difference and translation distance (m) between two poses.
fn differences(a: &Pose, b: &Pose) -> (f64, f64) {
    let rotation = (a.rotation.matrix() - b.rotation.matrix()).abs().max();
    let position = (a.translation.vector - b.translation.vector).norm();
    (rotation, position)
}

/// The reference model's flange pose of the same posture as `model` at `q`, through the file's
/// mapping: `B * T(q) * F^-1` against `T_ref(to_reference(q))`.
fn through_mapping(model: &Model, q: &JointVector) -> (Pose, Pose) {
    let reference = Model::puma560();
    (
        model.pose_to_reference(&model.fk(q)),
        reference.fk(&model.to_reference(q)),
    )
}

/// The AKB set with the reference set's geometry where the two differ: forearm d4 = 0.4318 m
/// (AKB 0.4331) and shoulder offset d2 + d3 = 0.15005 m (AKB 0.2435 - 0.0934 = 0.1501).
fn akb_with_reference_lengths() -> Model {
    let mut p = ArmParams::akb();
    p.joint[3].d_m = 0.4318;
    p.joint[2].d_m = 0.15005 - p.joint[1].d_m;
    Model::from_params(p).unwrap()
}

/// The same modified-DH arm with joint `j` (0-based) counting the other way. Derivation: insert
/// `Rx(pi) Rx(pi)` after `Tx(a_{j-1})` and use `Rx(pi) Rz(theta) = Rz(-theta) Rx(pi)` and
/// `Rx(pi) Tz(d) = Tz(-d) Rx(pi)`: `alpha_{j-1} += 180 deg`, `d_j = -d_j`, `alpha_j += 180 deg`,
/// `theta_j' = -theta_j`; link frame j turns by `Rx(pi)`, so its centre of mass becomes
/// `(x, -y, -z)` and its products of inertia xy and xz change sign. Limits mirror, and the
/// joint's mapping to the reference becomes `q_ref = -q' + offset`.
fn with_joint_reversed(mut p: ArmParams, j: usize) -> ArmParams {
    p.joint[j].alpha_deg += 180.0;
    p.joint[j].d_m = -p.joint[j].d_m;
    p.joint[j + 1].alpha_deg += 180.0;
    let c = p.joint[j].com_m;
    p.joint[j].com_m = [c[0], -c[1], -c[2]];
    p.joint[j].inertia_kg_m2.xy = -p.joint[j].inertia_kg_m2.xy;
    p.joint[j].inertia_kg_m2.xz = -p.joint[j].inertia_kg_m2.xz;
    let [lo, hi] = p.joint[j].limits_deg;
    p.joint[j].limits_deg = [-hi, -lo];
    let t = p.joint[j].to_reference;
    p.joint[j].to_reference = ToReference {
        sign: -t.sign,
        offset_deg: t.offset_deg,
    };
    p
}

#[test]
fn masses_and_upper_arm_agree_exactly() {
    let std = Model::puma560();
    let akb = Model::akb();
    for i in 0..6 {
        assert_eq!(
            std.bodies()[i].mass_kg,
            akb.bodies()[i].mass_kg,
            "link {}",
            i + 1
        );
        assert_eq!(std.gear_ratio()[i], akb.gear_ratio()[i]);
    }
    assert_eq!(
        std.params().joint[1].a_m,
        akb.params().joint[2].a_m,
        "a2 = 0.4318 m in both"
    );
}

#[test]
fn the_mapping_is_the_one_the_two_ready_poses_imply() {
    // Independent references: READY is qr = (0, 90, -90, 0, 0, 0) deg in Robotics Toolbox's
    // DH.Puma560 and (0, -90, 90, 0, 0, 0) deg in the MATLAB toolbox's mdl_puma560akb; ZERO of
    // the reference set is the AKB set's (0, -180, 180, 0, 0, 0) (upper arm horizontal, forearm
    // up in both: checked by the forward kinematics below).
    let akb = Model::akb();
    let qr_akb = JointVector::new(0.0, -90.0, 90.0, 0.0, 0.0, 0.0).map(f64::to_radians);
    assert!((akb.named_pose(NamedPose::Ready) - qr_akb).amax() < 1e-15);
    assert!((akb.to_reference(&qr_akb) - poses::ready()).amax() < 1e-15);
    let qz_akb = JointVector::new(0.0, -180.0, 180.0, 0.0, 0.0, 0.0).map(f64::to_radians);
    assert!((akb.named_pose(NamedPose::Zero) - qz_akb).amax() < 1e-15);
    // Joints 2 and 3 count the same way: a small positive step on either set's joint 2 raises
    // the forearm at ZERO (the wrist centre goes up in both reference base frames).
    let reference = Model::puma560();
    let mut step = JointVector::zeros();
    step[1] = 1e-3;
    let up_ref = reference.wrist_centre(&(poses::zero() + step)).z
        - reference.wrist_centre(&poses::zero()).z;
    let lift = |q: &JointVector| {
        (akb.reference_base().inverse() * nalgebra::Point3::from(akb.wrist_centre(q))).z
    };
    let up_akb = lift(&(qz_akb + step)) - lift(&qz_akb);
    assert!(up_ref > 0.0 && up_akb > 0.0, "{up_ref} {up_akb}");
    assert!((up_ref - up_akb).abs() < 1e-6, "{up_ref} {up_akb}");
}

#[test]
fn the_mapping_round_trips() {
    for model in [Model::puma560(), Model::akb()] {
        for q_ref in random_reference_q(500, 11) {
            let q = model.from_reference(&q_ref);
            assert!((model.to_reference(&q) - q_ref).amax() < 1e-12);
            let back = model.from_reference(&model.to_reference(&q));
            assert!((back - q).amax() < 1e-12);
        }
        let pose = Model::puma560().fk(&poses::nominal());
        let there_and_back = model.pose_to_reference(&model.pose_from_reference(&pose));
        let (r, p) = differences(&there_and_back, &pose);
        assert!(r < 1e-15 && p < 1e-15, "{r} {p}");
    }
}

#[test]
fn forward_kinematics_agree_through_the_mapping_where_the_geometry_agrees() {
    // Exactly (1e-12) for the AKB set with the reference set's forearm and shoulder offset.
    let akb_ref_lengths = akb_with_reference_lengths();
    for q_ref in random_reference_q(1000, 7) {
        let q = akb_ref_lengths.from_reference(&q_ref);
        let (mapped, reference) = through_mapping(&akb_ref_lengths, &q);
        let (r, p) = differences(&mapped, &reference);
        assert!(r < 1e-12 && p < 1e-12, "q_ref {q_ref}: {r} {p}");
    }
}

#[test]
fn forward_kinematics_of_the_akb_set_differ_by_its_longer_forearm_only() {
    // The AKB geometry differs by 1.3 mm along the forearm (joint 4's axis) and 0.05 mm along
    // the shoulder offset (the joint-2 axis), two perpendicular directions: the flanges of the
    // same posture are sqrt(1.3^2 + 0.05^2) mm apart at every pose, with the same orientation.
    let akb = Model::akb();
    let expected_m = (0.0013f64.powi(2) + 0.00005f64.powi(2)).sqrt();
    for q_ref in random_reference_q(1000, 8) {
        let q = akb.from_reference(&q_ref);
        let (mapped, reference) = through_mapping(&akb, &q);
        let (r, p) = differences(&mapped, &reference);
        assert!(r < 1e-12, "q_ref {q_ref}: rotation {r}");
        assert!((p - expected_m).abs() < 1e-12, "q_ref {q_ref}: {p} m");
    }
}

#[test]
fn a_joint_counting_the_other_way_maps_with_sign_minus_one() {
    // The AKB set with joint 3 reversed, a set no file ships: its mapping is sign -1. FK, the
    // gravity torques (tau' = sign * tau) and the named poses must follow.
    let akb = Model::akb();
    let reversed = Model::from_params(with_joint_reversed(ArmParams::akb(), 2)).unwrap();
    assert_eq!(reversed.reference_signs()[2], -1.0);
    for q_ref in random_reference_q(500, 9) {
        let q_akb = akb.from_reference(&q_ref);
        let q_rev = reversed.from_reference(&q_ref);
        assert!((q_rev[2] + q_akb[2]).abs() < 1e-12);
        let (r, p) = differences(&reversed.fk(&q_rev), &akb.fk(&q_akb));
        assert!(r < 1e-12 && p < 1e-12, "q_ref {q_ref}: {r} {p}");
        let g_akb = akb.gravity(&q_akb);
        let g_rev = reversed.gravity(&q_rev);
        let expected = reversed.reference_signs().component_mul(&g_akb);
        assert!((g_rev - expected).amax() < 1e-9, "{g_rev} vs {expected}");
    }
    for pose in NamedPose::ALL {
        let q = reversed.named_pose(pose);
        assert!(reversed.within_limits(&q, 0.0), "{pose:?}: {q}");
        let (r, p) = differences(&reversed.fk(&q), &akb.fk(&akb.named_pose(pose)));
        assert!(r < 1e-12 && p < 1e-12, "{pose:?}");
    }
}

#[test]
fn named_poses_are_one_posture_in_every_set_and_within_its_limits() {
    let reference = Model::puma560();
    for model in [Model::puma560(), Model::akb(), akb_with_reference_lengths()] {
        for pose in NamedPose::ALL {
            let q = model.named_pose(pose);
            assert!(
                model.within_limits(&q, 0.0),
                "{} {pose:?}: {q}",
                model.params().name
            );
            // The same flange pose as the reference set's, to the 1.3 mm of the AKB forearm.
            let (r, p) = differences(
                &model.pose_to_reference(&model.fk(&q)),
                &reference.fk(&pose.reference_q()),
            );
            assert!(r < 1e-12 && p < 1.31e-3, "{pose:?}: {r} {p}");
            // And the inverse kinematics solve it, the pose itself among the solutions.
            let target = model.fk(&q);
            let solutions = model.ik(&target).unwrap();
            assert!(!solutions.is_empty(), "{pose:?}");
            for s in &solutions {
                let (r, p) = differences(&model.fk(&s.q), &target);
                assert!(r < 1e-9 && p < 1e-9, "{pose:?} {}", s.config);
            }
            assert!(
                solutions.iter().any(|s| (s.q - q).amax() < 1e-9),
                "{pose:?}"
            );
        }
    }
    // READY is the arm straight up: in the reference base frame the AKB flange is on the
    // vertical through the reference READY flange, higher by the 1.3 mm longer forearm.
    let akb = Model::akb();
    let ready = akb.pose_to_reference(&akb.fk(&akb.named_pose(NamedPose::Ready)));
    let want = reference.fk(&poses::ready());
    let d = ready.translation.vector - want.translation.vector;
    assert!(
        d.x.abs() < 1e-12 && (d.y + 0.00005).abs() < 1e-12 && (d.z - 0.0013).abs() < 1e-12,
        "{d}"
    );
    assert!((ready.rotation.matrix() - Matrix3::identity()).abs().max() < 1e-12);
}

#[test]
fn ready_pose_gravity_agrees_and_height_differs_by_pedestal_and_forearm() {
    let std = Model::puma560();
    let akb = Model::akb();
    let qr = poses::ready();
    let qr_akb = akb.named_pose(NamedPose::Ready);
    // With the arm vertical only the link 2/3 centre-of-mass offsets along the arm matter, and
    // the two sets carry the same ones: gravity torques agree to rounding.
    let g_std = std.gravity(&qr);
    let g_akb = akb.gravity(&qr_akb);
    assert!((g_std - g_akb).amax() < 1e-12, "{g_std} vs {g_akb}");
    // Flange height above the shoulder: a2 + d4 = 0.8636 (standard, after removing the
    // 0.67183 m pedestal) against 0.4318 + 0.4331 = 0.8649 m (AKB).
    let z_std = std.fk(&qr).translation.vector.z - 0.67183;
    let z_akb = akb.fk(&qr_akb).translation.vector.z;
    assert!((z_std - 0.8636).abs() < 1e-12);
    assert!((z_akb - 0.8649).abs() < 1e-12);
    // The shoulder offset is on the other side of the waist axis in the AKB base frame, which
    // is turned half a turn about the vertical.
    let y_std = std.fk(&qr).translation.vector.y;
    let y_akb = akb.fk(&qr_akb).translation.vector.y;
    assert!((y_std + 0.15005).abs() < 1e-12 && (y_akb - 0.1501).abs() < 1e-12);
}

#[test]
fn gravity_agrees_through_the_mapping_to_the_sets_centre_of_mass_differences() {
    // Away from READY the sets' centres of mass of the same posture differ: link 4's by 36.7 mm
    // along the forearm (AKB puts it 19 mm short of the wrist centre, the consensus set 19 mm
    // beyond it, less the 1.3 mm longer AKB forearm), links 5 and 6 by the 1.3 mm forearm, link
    // 3 by the 0.05 mm shoulder offset. Mapped (tau_ref = sign * tau), the gravity torques
    // differ by at most the weight of those shifts on joints 2 and 3, and agree on joint 1.
    let std = Model::puma560();
    let akb = Model::akb();
    let mass = |i: usize| std.bodies()[i].mass_kg;
    let bound = 9.81 * (mass(3) * 0.0367 + (mass(4) + mass(5)) * 0.0013 + mass(2) * 0.00005);
    let mut worst = JointVector::zeros();
    for q_ref in random_reference_q(2000, 10) {
        let g_ref = std.gravity(&q_ref);
        let g_akb = akb.gravity(&akb.from_reference(&q_ref));
        let mapped = akb.reference_signs().component_mul(&g_akb);
        worst = worst.sup(&(mapped - g_ref).abs());
    }
    assert!(worst[1] <= bound && worst[2] <= bound, "{worst} vs {bound}");
    // Link 4's shift is most of it: the poses that carry the forearm horizontal show it.
    assert!(worst[1] > 0.9 * 9.81 * mass(3) * 0.0367, "{worst}");
    assert!(worst[0] < 1e-9, "joint 1 turns about the vertical: {worst}");
}

#[test]
fn rotor_inertias_differ_by_armstrongs_measurements() {
    let std = Model::puma560();
    let akb = Model::akb();
    // Jm (AKB) / Jm (consensus) = 291/200, 409/200, 299/200, 35/33 for the wrist.
    let ratios = [
        291.0 / 200.0,
        409.0 / 200.0,
        299.0 / 200.0,
        35.0 / 33.0,
        35.0 / 33.0,
        35.0 / 33.0,
    ];
    for i in 0..6 {
        let r = akb.armature()[i] / std.armature()[i];
        assert!((r - ratios[i]).abs() < 1e-12, "joint {}: {r}", i + 1);
    }
    // Hence the shoulder's effective inertia at READY is 45 % larger in the AKB set.
    let m_std = std.inertia(&poses::ready())[(1, 1)];
    let m_akb = akb.inertia(&akb.named_pose(NamedPose::Ready))[(1, 1)];
    assert!(
        m_akb / m_std > 1.4 && m_akb / m_std < 1.5,
        "{m_std} vs {m_akb}"
    );
}

#[test]
fn reach_agrees_within_two_millimetres() {
    // Shoulder-to-wrist reach: the distance from the shoulder (where the joint-2 axis meets the
    // waist axis) to the wrist centre in the stretched pose, measured in the reference base.
    let reach = |m: &Model| {
        let wrist = m.reference_base().inverse()
            * nalgebra::Point3::from(m.wrist_centre(&m.named_pose(NamedPose::Stretched)));
        let shoulder = Vector3::new(0.0, 0.0, 0.67183);
        let horizontal = ((wrist.x - shoulder.x).powi(2) + (wrist.y - shoulder.y).powi(2)
            - 0.15005f64.powi(2))
        .max(0.0)
        .sqrt();
        (horizontal * horizontal + (wrist.z - shoulder.z).powi(2)).sqrt()
    };
    let r_std = reach(&Model::puma560());
    let r_akb = reach(&Model::akb());
    assert!((r_std - r_akb).abs() < 2e-3, "{r_std} vs {r_akb}");
}
