use puma_export::ros::{joint_state, link_transforms};
use puma_model::{ArmParams, JointVector, Model};
use puma_rosmsg::Time;

fn model() -> Model {
    Model::from_params(ArmParams::puma560()).unwrap()
}

fn pose_of(t: &puma_rosmsg::Transform) -> puma_model::Pose {
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        t.rotation.w,
        t.rotation.x,
        t.rotation.y,
        t.rotation.z,
    ));
    puma_model::Pose::from_parts(
        nalgebra::Translation3::new(t.translation.x, t.translation.y, t.translation.z),
        q.to_rotation_matrix(),
    )
}

#[test]
fn the_link_transforms_compose_to_the_models_flange_pose() {
    let model = model();
    for q in [
        [0.0; 6],
        [0.3, -0.7, 1.1, -2.0, 0.4, 2.9],
        [-2.5, 1.2, -0.3, 4.0, -1.5, -4.2],
    ] {
        let tf = link_transforms(&model, &q, Time { sec: 3, nanosec: 4 });
        assert_eq!(tf.transforms.len(), 7);
        let composed = tf
            .transforms
            .iter()
            .fold(puma_model::Pose::identity(), |acc, t| {
                acc * pose_of(&t.transform)
            });
        let fk = model.fk(&JointVector::from(q));
        let diff = (composed.to_homogeneous() - fk.to_homogeneous())
            .abs()
            .max();
        assert!(diff < 1e-12, "{q:?}: {diff}");
        // Each link is in its parent, and every transform carries the stamp.
        assert_eq!(tf.transforms[0].header.frame_id, "base_link");
        assert_eq!(tf.transforms[6].child_frame_id, "flange");
        for pair in tf.transforms.windows(2) {
            assert_eq!(pair[1].header.frame_id, pair[0].child_frame_id);
        }
        assert!(tf
            .transforms
            .iter()
            .all(|t| t.header.stamp == Time { sec: 3, nanosec: 4 }));
    }
}

#[test]
fn a_joint_state_carries_the_figures_in_the_urdfs_joint_order() {
    let stamp = Time {
        sec: 1_700_000_000,
        nanosec: 250_000_000,
    };
    let q = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
    let qd = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let tau = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0];
    let js = joint_state(stamp, &q, &qd, &tau);
    assert_eq!(
        js.name,
        ["joint1", "joint2", "joint3", "joint4", "joint5", "joint6"]
    );
    assert_eq!(js.position, q);
    assert_eq!(js.velocity, qd);
    assert_eq!(js.effort, tau);
    assert_eq!(js.header.stamp, stamp);
}
