//! The arm at a state as ROS 2 messages: `sensor_msgs/JointState` with the URDF's joint names,
//! and the transforms of every link of the URDF (what robot_state_publisher would compute from
//! the two), so RViz and Foxglove show the arm from `/robot_description` and `/tf` alone. The
//! ROS 2 bridge publishes them live and the servo log writes them into its MCAP files.

use nalgebra::UnitQuaternion;
use puma_model::{Model, Pose, N_JOINTS};
use puma_rosmsg::{
    Header, JointState, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3,
};

use crate::urdf::{joint_name, link_name, BASE_LINK, FLANGE_LINK};

/// The joint states' topic (robot_state_publisher's input).
pub const JOINT_STATES_TOPIC: &str = "/joint_states";
/// The URDF's topic (robot_state_publisher's output).
pub const ROBOT_DESCRIPTION_TOPIC: &str = "/robot_description";
/// The transforms' topic (tf2's).
pub const TF_TOPIC: &str = "/tf";

/// The joint names of the exported URDF, in the joints' order.
pub fn joint_names() -> [String; N_JOINTS] {
    std::array::from_fn(joint_name)
}

/// A joint state at `stamp`: measured positions (rad) and velocities (rad/s), and as efforts
/// the commanded torques (N m; the arm has no joint torque sensors).
pub fn joint_state(
    stamp: Time,
    q_rad: &[f64; N_JOINTS],
    qd_rad_s: &[f64; N_JOINTS],
    tau_nm: &[f64; N_JOINTS],
) -> JointState {
    JointState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        name: joint_names().to_vec(),
        position: q_rad.to_vec(),
        velocity: qd_rad_s.to_vec(),
        effort: tau_nm.to_vec(),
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
