//! The bridges to other ecosystems a node can run beside the arm's nodes: ROS 2 over
//! rmw_zenoh's wire format (`--ros2`) and a Foxglove WebSocket server (`--foxglove`).

use puma_model::Model;
use puma_net::Keys;

/// The arm's URDF as `puma export urdf` writes it, with the supervisor's limits: what the
/// bridges publish and the web page draws.
pub fn arm_urdf(model: &Model) -> anyhow::Result<String> {
    Ok(puma_export::urdf::urdf(
        model,
        &puma_export::ExportLimits::supervisor(&puma_hw::IoConfig::puma560()),
    )?)
}

/// `--ros2` and its options.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct BridgeArgs {
    /// Put the arm on the ROS 2 graph (rmw_zenoh's wire format on this Zenoh network): a node
    /// `/openpuma` publishing /joint_states, /robot_description and /tf, following
    /// JointTrajectory messages on --ros2-trajectory-topic.
    #[arg(long)]
    pub ros2: bool,
    /// The ROS 2 domain (default: ROS_DOMAIN_ID, else 0).
    #[arg(long, value_name = "N", requires = "ros2")]
    pub ros2_domain: Option<u32>,
    /// Where trajectory_msgs/msg/JointTrajectory messages are followed.
    #[arg(long, value_name = "TOPIC", requires = "ros2", default_value = puma_ros2::DEFAULT_TRAJECTORY_TOPIC)]
    pub ros2_trajectory_topic: String,
    /// Serve Foxglove's WebSocket protocol on ADDR (default 127.0.0.1:8765): the URDF, joint
    /// states and transforms for the 3D panel, tracking errors and torques, events. Open it in
    /// Foxglove with "Open connection" -> ws://ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = puma_foxglove::DEFAULT_ADDRESS)]
    pub foxglove: Option<std::net::SocketAddr>,
}

/// The running bridges.
pub struct Bridges {
    ros2: Option<puma_ros2::Ros2Bridge>,
    foxglove: Option<puma_foxglove::FoxgloveBridge>,
}

impl Bridges {
    /// Starts the bridges `args` asks for on `session`, for the arm `keys` whose model is
    /// `model`.
    pub fn start(
        session: &puma_net::zenoh::Session,
        keys: &Keys,
        model: &Model,
        args: &BridgeArgs,
    ) -> anyhow::Result<Self> {
        // Written once for both bridges.
        let urdf = if Self::asked(args) {
            arm_urdf(model)?
        } else {
            String::new()
        };
        let ros2 = if args.ros2 {
            let options = puma_ros2::Ros2Options {
                domain_id: puma_ros2::domain_id(args.ros2_domain)?,
                trajectory_topic: args.ros2_trajectory_topic.clone(),
                ..puma_ros2::Ros2Options::default()
            };
            let bridge =
                puma_ros2::Ros2Bridge::start(session, keys, model.clone(), urdf.clone(), &options)?;
            eprintln!(
                "puma ros2: node {}{} on domain {}: {}",
                if options.namespace == "/" { "/" } else { "" },
                options.node_name,
                options.domain_id,
                serde_json::to_string(bridge.keys())?
            );
            Some(bridge)
        } else {
            None
        };
        let foxglove = match args.foxglove {
            Some(address) => {
                let server = puma_foxglove::FoxgloveBridge::start(
                    session,
                    keys,
                    model.clone(),
                    urdf,
                    address,
                )?;
                eprintln!(
                    "puma foxglove: serving ws://{}:{} (Foxglove WebSocket protocol, foxglove.sdk.v1)",
                    address.ip(),
                    server.port()
                );
                Some(server)
            }
            None => None,
        };
        Ok(Self { ros2, foxglove })
    }

    /// Whether any bridge is asked for.
    pub fn asked(args: &BridgeArgs) -> bool {
        args.ros2 || args.foxglove.is_some()
    }

    /// Stops the bridges, saying what they did.
    pub fn finish(self) -> anyhow::Result<()> {
        if let Some(bridge) = self.ros2 {
            eprintln!("puma ros2: {}", serde_json::to_string(&bridge.summary())?);
        }
        if let Some(server) = self.foxglove {
            eprintln!(
                "puma foxglove: {}",
                serde_json::to_string(&server.shutdown())?
            );
        }
        Ok(())
    }
}
