//! The arm's state as ROS 2 messages: `sensor_msgs/JointState` and the transforms of every link
//! of the exported URDF (what robot_state_publisher would compute from the two), so RViz and
//! Foxglove show the arm from `/robot_description` and `/tf` alone.

use nalgebra::UnitQuaternion;
use puma_export::urdf::{joint_name, link_name, BASE_LINK, FLANGE_LINK};
use puma_model::{Model, Pose, N_JOINTS};
use puma_rosmsg::{
    Header, JointState, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3,
};
use puma_tasks::wire::ArmState;

/// The joint names of the exported URDF, in the joints' order.
pub fn joint_names() -> [String; N_JOINTS] {
    std::array::from_fn(joint_name)
}

/// `/joint_states` from the arm's state: measured positions and velocities, the commanded
/// torques as efforts (the arm has no torque sensors), stamped with the state's publication
/// time (ROS 2's clock is the wall clock unless a simulation clock is in use).
pub fn joint_state(state: &ArmState) -> JointState {
    JointState {
        header: Header {
            stamp: Time::from_unix_ns(state.published_unix_ns),
            frame_id: String::new(),
        },
        name: joint_names().to_vec(),
        position: state.q_rad.to_vec(),
        velocity: state.qd_rad_s.to_vec(),
        effort: state.tau_nm.to_vec(),
    }
}

/// A pose as a ROS transform.
pub fn transform(pose: &Pose) -> Transform {
    let t = pose.translation.vector;
    let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
    Transform {
        translation: Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        rotation: Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    }
}

/// The URDF's link frames at `q_rad`, each in its parent (`base_link` to `link1`, ..., `link6`
/// to `flange`), with `stamp`.
pub fn link_transforms(model: &Model, q_rad: &[f64; N_JOINTS], stamp: Time) -> TfMessage {
    let stamped = |parent: String, child: String, pose: &Pose| TransformStamped {
        header: Header {
            stamp,
            frame_id: parent,
        },
        child_frame_id: child,
        transform: transform(pose),
    };
    let mut transforms = Vec::with_capacity(N_JOINTS + 1);
    for (i, q) in q_rad.iter().enumerate() {
        let parent = if i == 0 {
            BASE_LINK.to_string()
        } else {
            link_name(i - 1)
        };
        transforms.push(stamped(parent, link_name(i), &model.joint_transform(i, *q)));
    }
    transforms.push(stamped(
        link_name(N_JOINTS - 1),
        FLANGE_LINK.to_string(),
        model.flange_in_joint6(),
    ));
    TfMessage { transforms }
}
