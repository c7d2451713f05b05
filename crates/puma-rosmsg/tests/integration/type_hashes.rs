//! REP-2016 type hashes against rosbags' (an independent Python implementation of the same
//! standard, which computes them from its own copies of the ROS 2 definitions), and the
//! third-party capture of `/joint_states` on a ROS 2 Jazzy system.

use puma_rosmsg::{JointState, JointTrajectory, RosMessage, RosString, TfMessage, HEADER, TIME};

/// `rosbags 0.10.11`: `get_typestore(Stores.ROS2_JAZZY).hash_rihs01(name)` (the same for
/// `Stores.ROS2_KILTED`); the Python test asks rosbags again at run time.
const ROSBAGS: [(&str, &str); 4] = [
    (
        "sensor_msgs/msg/JointState",
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    ),
    (
        "std_msgs/msg/String",
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    ),
    (
        "trajectory_msgs/msg/JointTrajectory",
        "RIHS01_179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e",
    ),
];

#[test]
fn the_type_hashes_are_the_ones_rosbags_computes() {
    let ours = [
        (JointState::TYPE.name, JointState::TYPE.type_hash().unwrap()),
        (RosString::TYPE.name, RosString::TYPE.type_hash().unwrap()),
        (TfMessage::TYPE.name, TfMessage::TYPE.type_hash().unwrap()),
        (
            JointTrajectory::TYPE.name,
            JointTrajectory::TYPE.type_hash().unwrap(),
        ),
    ];
    for ((name, hash), (ref_name, ref_hash)) in ours.iter().zip(ROSBAGS) {
        assert_eq!(*name, ref_name);
        assert_eq!(hash, ref_hash, "{name}");
    }
}

#[test]
fn the_referenced_types_are_every_nested_one_once_sorted() {
    let names: Vec<_> = JointTrajectory::TYPE
        .referenced()
        .iter()
        .map(|t| t.name)
        .collect();
    assert_eq!(
        names,
        [
            "builtin_interfaces/msg/Duration",
            "builtin_interfaces/msg/Time",
            "std_msgs/msg/Header",
            "trajectory_msgs/msg/JointTrajectoryPoint",
        ]
    );
    let tf: Vec<_> = TfMessage::TYPE
        .referenced()
        .iter()
        .map(|t| t.name)
        .collect();
    assert_eq!(tf.len(), 6, "{tf:?}");
    assert!(HEADER.referenced().iter().all(|t| t.name == TIME.name));
}

#[test]
fn the_dds_names_are_rmw_zenohs() {
    assert_eq!(
        JointState::TYPE.dds_name(),
        "sensor_msgs::msg::dds_::JointState_"
    );
    assert_eq!(
        TfMessage::TYPE.dds_name(),
        "tf2_msgs::msg::dds_::TFMessage_"
    );
}

#[test]
fn the_ros2msg_schema_carries_every_referenced_definition() {
    let schema = JointState::TYPE.ros2msg_schema();
    assert!(schema.starts_with("std_msgs/Header header\n"));
    let separator = format!("{}\nMSG: ", "=".repeat(80));
    assert_eq!(schema.matches(&separator).count(), 2, "{schema}");
    assert!(schema.contains("MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n"));
    assert!(schema.contains("MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"));
}

#[test]
fn a_field_naming_a_type_outside_the_dependencies_is_refused() {
    static BROKEN: puma_rosmsg::MessageType = puma_rosmsg::MessageType {
        name: "test_msgs/msg/Broken",
        definition: "int32 a\nstd_msgs/Header header\n",
        depends: &[],
    };
    let e = BROKEN.type_hash().unwrap_err().to_string();
    assert!(e.contains("test_msgs/msg/Broken line 2"), "{e}");
    assert!(e.contains("std_msgs/msg/Header"), "{e}");
}
