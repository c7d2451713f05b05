//! The messages, as Rust structs whose field order is the `.msg` files' (CDR is positional),
//! each with its [`MessageType`]. Definitions from ROS 2 Jazzy's packages (the same in Kilted
//! and Rolling): `builtin_interfaces` (ros2/rcl_interfaces), `std_msgs`, `geometry_msgs`,
//! `sensor_msgs`, `trajectory_msgs` (ros2/common_interfaces), `tf2_msgs` (ros2/geometry2).

use serde::{Deserialize, Serialize};

use crate::description::MessageType;

/// A Rust type that is one ROS 2 message type.
pub trait RosMessage: Serialize + for<'de> Deserialize<'de> {
    /// Its definition.
    const TYPE: &'static MessageType;
}

macro_rules! ros_message {
    ($rust:ident, $const:ident, $name:literal, [$($dep:ident),*], $definition:literal) => {
        #[doc = concat!("`", $name, "`.")]
        pub static $const: MessageType = MessageType {
            name: $name,
            definition: $definition,
            depends: &[$(&$dep),*],
        };
        impl RosMessage for $rust {
            const TYPE: &'static MessageType = &$const;
        }
    };
}

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, 0 to 999 999 999.
    pub nanosec: u32,
}
ros_message!(
    Time,
    TIME,
    "builtin_interfaces/msg/Time",
    [],
    "int32 sec\nuint32 nanosec\n"
);

impl Time {
    /// The time `unix_ns` nanoseconds after the epoch (saturating at the i32 seconds' range).
    pub fn from_unix_ns(unix_ns: u128) -> Self {
        let sec = (unix_ns / 1_000_000_000).min(i32::MAX as u128) as i32;
        Self {
            sec,
            nanosec: (unix_ns % 1_000_000_000) as u32,
        }
    }

    /// Nanoseconds since the epoch.
    pub fn unix_ns(&self) -> i128 {
        self.sec as i128 * 1_000_000_000 + self.nanosec as i128
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds (may be negative).
    pub sec: i32,
    /// Nanoseconds added to `sec`, 0 to 999 999 999.
    pub nanosec: u32,
}
ros_message!(
    Duration,
    DURATION,
    "builtin_interfaces/msg/Duration",
    [],
    "int32 sec\nuint32 nanosec\n"
);

impl Duration {
    /// The duration in seconds.
    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// `seconds` rounded to the nanosecond (saturating at the i32 seconds' range).
    pub fn from_seconds(seconds: f64) -> Self {
        let ns = (seconds * 1e9).round();
        let sec = (ns / 1e9).floor();
        Self {
            sec: sec.clamp(i32::MIN as f64, i32::MAX as f64) as i32,
            nanosec: (ns - sec * 1e9).clamp(0.0, 999_999_999.0) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}
ros_message!(
    Header,
    HEADER,
    "std_msgs/msg/Header",
    [TIME],
    "builtin_interfaces/Time stamp\nstring frame_id\n"
);

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RosString {
    /// The text.
    pub data: String,
}
ros_message!(
    RosString,
    STRING,
    "std_msgs/msg/String",
    [],
    "string data\n"
);

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp and frame (empty).
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (rad).
    pub position: Vec<f64>,
    /// Velocities (rad/s).
    pub velocity: Vec<f64>,
    /// Efforts (N m).
    pub effort: Vec<f64>,
}
ros_message!(
    JointState,
    JOINT_STATE,
    "sensor_msgs/msg/JointState",
    [HEADER],
    "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
);

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}
ros_message!(
    Vector3,
    VECTOR3,
    "geometry_msgs/msg/Vector3",
    [],
    "float64 x\nfloat64 y\nfloat64 z\n"
);

/// `geometry_msgs/msg/Quaternion` (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}
ros_message!(
    Quaternion,
    QUATERNION,
    "geometry_msgs/msg/Quaternion",
    [],
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
);

impl Default for Quaternion {
    /// The identity, as the definition's defaults say.
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Transform`: a child frame's pose in its parent's (m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// The child's origin in the parent's axes (m).
    pub translation: Vector3,
    /// The child's axes in the parent's.
    pub rotation: Quaternion,
}
ros_message!(
    Transform,
    TRANSFORM,
    "geometry_msgs/msg/Transform",
    [VECTOR3, QUATERNION],
    "Vector3 translation\nQuaternion rotation\n"
);

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's pose in the parent.
    pub transform: Transform,
}
ros_message!(
    TransformStamped,
    TRANSFORM_STAMPED,
    "geometry_msgs/msg/TransformStamped",
    [HEADER, TRANSFORM],
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
);

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}
ros_message!(
    TfMessage,
    TF_MESSAGE,
    "tf2_msgs/msg/TFMessage",
    [TRANSFORM_STAMPED],
    "geometry_msgs/TransformStamped[] transforms\n"
);

/// `trajectory_msgs/msg/JointTrajectoryPoint`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTrajectoryPoint {
    /// Positions (rad), one per joint name.
    pub positions: Vec<f64>,
    /// Velocities (rad/s): none, or one per joint name.
    pub velocities: Vec<f64>,
    /// Accelerations (rad/s^2): none, or one per joint name.
    pub accelerations: Vec<f64>,
    /// Efforts (N m): none, or one per joint name.
    pub effort: Vec<f64>,
    /// When the point is to be reached, from the trajectory's start.
    pub time_from_start: Duration,
}
ros_message!(
    JointTrajectoryPoint,
    JOINT_TRAJECTORY_POINT,
    "trajectory_msgs/msg/JointTrajectoryPoint",
    [DURATION],
    "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\nfloat64[] effort\nbuiltin_interfaces/Duration time_from_start\n"
);

/// `trajectory_msgs/msg/JointTrajectory`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointTrajectory {
    /// Stamp (the start; zero for "now") and frame.
    pub header: Header,
    /// The joints the points' arrays refer to, in their order.
    pub joint_names: Vec<String>,
    /// The points, in time order.
    pub points: Vec<JointTrajectoryPoint>,
}
ros_message!(
    JointTrajectory,
    JOINT_TRAJECTORY,
    "trajectory_msgs/msg/JointTrajectory",
    [HEADER, JOINT_TRAJECTORY_POINT],
    "std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points\n"
);
