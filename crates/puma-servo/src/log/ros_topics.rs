//! The ROS 2 topics each MCAP file also carries, so `ros2 bag` tools read the joint states and
//! Foxglove's 3D panel replays the arm: `/robot_description` (`std_msgs/msg/String`, the URDF,
//! once at the start of every file, as a latched topic is recorded), `/joint_states`
//! (`sensor_msgs/msg/JointState`) and `/tf` (`tf2_msgs/msg/TFMessage`, every link of the URDF)
//! at [`ROS_TOPICS_RATE_HZ`], in `ros2msg` schemas with CDR messages as rosbag2 writes them.
//! Their stamps are the arm's clock, the same as the MCAP log times, so a player's transforms
//! line up with the timeline.

use puma_export::ros::{
    joint_state, link_transforms, JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC, TF_TOPIC,
};
use puma_model::Model;
use puma_rosmsg::{cdr, JointState, RosMessage, RosString, TfMessage, Time};

use super::record::TickRecord;

/// How often `/joint_states` and `/tf` are written (Hz of the arm's clock): what a viewer needs
/// to show the motion smoothly, a tenth of the tick log's volume at 1 kHz.
pub const ROS_TOPICS_RATE_HZ: f64 = 100.0;

/// What the log needs to write the topics: the model (for the transforms) and its URDF.
#[derive(Debug, Clone)]
pub struct RosTopics {
    model: Model,
    urdf: String,
}

/// The channels of one file.
#[derive(Debug, Clone, Copy)]
pub(super) struct RosChannels {
    joint_states: u16,
    tf: u16,
    description: u16,
    /// The description is written with the file's first record.
    described: bool,
    /// Arm time of the next joint state and transforms (s).
    next_t_s: f64,
}

/// One message ready for the file: channel and CDR bytes.
pub(super) struct RosMessageOut<'a> {
    pub channel: u16,
    pub bytes: &'a [u8],
}

impl RosTopics {
    /// The topics of the arm `model`, whose URDF is `urdf`.
    pub fn new(model: Model, urdf: String) -> Self {
        Self { model, urdf }
    }

    /// Adds the three schemas and channels to a new file.
    pub(super) fn add_channels<W: std::io::Write + std::io::Seek>(
        &self,
        writer: &mut mcap::Writer<W>,
    ) -> mcap::McapResult<RosChannels> {
        let mut channel = |topic: &str, ty: &puma_rosmsg::MessageType| {
            let schema = writer.add_schema(ty.name, "ros2msg", ty.ros2msg_schema().as_bytes())?;
            writer.add_channel(schema, topic, "cdr", &Default::default())
        };
        Ok(RosChannels {
            description: channel(ROBOT_DESCRIPTION_TOPIC, RosString::TYPE)?,
            joint_states: channel(JOINT_STATES_TOPIC, JointState::TYPE)?,
            tf: channel(TF_TOPIC, TfMessage::TYPE)?,
            described: false,
            next_t_s: f64::NEG_INFINITY,
        })
    }

    /// The messages `record` brings to a file with `channels`, encoded one after the other
    /// into `buf` (reused): the description with the file's first record, the joint state and
    /// transforms when they are due. `emit` gets each in turn.
    pub(super) fn messages(
        &self,
        channels: &mut RosChannels,
        record: &TickRecord,
        buf: &mut Vec<u8>,
        mut emit: impl FnMut(RosMessageOut<'_>) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        let encode_error = |e: puma_rosmsg::RosMsgError| std::io::Error::other(e.to_string());
        if !channels.described {
            cdr::encode_into(
                &RosString {
                    data: self.urdf.clone(),
                },
                buf,
            )
            .map_err(encode_error)?;
            emit(RosMessageOut {
                channel: channels.description,
                bytes: buf,
            })?;
            channels.described = true;
        }
        if record.t_s < channels.next_t_s {
            return Ok(());
        }
        // On a grid of the arm's clock, so the rate holds whatever the tick rate.
        let period = 1.0 / ROS_TOPICS_RATE_HZ;
        channels.next_t_s = ((record.t_s / period).floor() + 1.0) * period;
        let stamp = Time::from_unix_ns((record.t_s.max(0.0) * 1e9) as u128);
        cdr::encode_into(&joint_state(stamp, &record.q, &record.qd, &record.tau), buf)
            .map_err(encode_error)?;
        emit(RosMessageOut {
            channel: channels.joint_states,
            bytes: buf,
        })?;
        cdr::encode_into(&link_transforms(&self.model, &record.q, stamp), buf)
            .map_err(encode_error)?;
        emit(RosMessageOut {
            channel: channels.tf,
            bytes: buf,
        })
    }
}
