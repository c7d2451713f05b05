//! # puma-foxglove: the arm live in Foxglove
//!
//! A WebSocket server of Foxglove's `foxglove.websocket.v1` protocol (the Foxglove SDK) that is
//! a Zenoh client of the arm's nodes like any other: it hears `puma/<arm>/state` and
//! `puma/<arm>/events` and serves
//!
//! * `/robot_description` (`std_msgs/msg/String`, the exported URDF; sent to each client when
//!   it subscribes, as a latched ROS topic is), `/joint_states` (`sensor_msgs/msg/JointState`)
//!   and `/tf` (`tf2_msgs/msg/TFMessage`, every link of the URDF), in `ros2msg` schemas with
//!   CDR messages, the bytes the ROS 2 bridge and the servo log send: Foxglove's 3D panel shows
//!   the arm moving from these alone;
//! * `/puma/tracking` (JSON, [`TrackingMessage`]): per joint the tracking error and the
//!   commanded torque, for the plot panels;
//! * `/puma/events` (`foxglove.Log`): state changes, faults with their reason, refusals and the
//!   tasks' outcomes, for the log panel.
//!
//! It never commands the arm.

#![deny(missing_docs)]

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use foxglove::messages::{log::Level, Log, Timestamp};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema};
use puma_export::ros::{
    joint_state, link_transforms, JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC, TF_TOPIC,
};
use puma_model::{Model, N_JOINTS};
use puma_net::zenoh::{Session, Wait};
use puma_net::Keys;
use puma_rosmsg::{cdr, JointState, MessageType, RosMessage, RosString, TfMessage, Time};
use puma_tasks::wire::{unix_now_ns, ArmState};
use serde::Serialize;

/// Where the server listens by default (Foxglove's own default port).
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";
/// The tracking figures' topic.
pub const TRACKING_TOPIC: &str = "/puma/tracking";
/// The events' topic.
pub const EVENTS_TOPIC: &str = "/puma/events";

/// `/puma/tracking`: what the plot panels show, one message per state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackingMessage {
    /// Arm clock (s).
    pub t_s: f64,
    /// Servo state.
    pub state: String,
    /// Controller in use.
    pub controller: String,
    /// Desired minus measured joint angle (rad).
    pub error_rad: [f64; N_JOINTS],
    /// Commanded joint torque (N m).
    pub tau_nm: [f64; N_JOINTS],
}

/// The JSON schema of [`TrackingMessage`], which Foxglove reads to offer its fields.
const TRACKING_SCHEMA: &str = r#"{
  "title": "puma.Tracking",
  "type": "object",
  "properties": {
    "t_s": {"type": "number", "description": "arm clock (s)"},
    "state": {"type": "string"},
    "controller": {"type": "string"},
    "error_rad": {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6,
                  "description": "desired minus measured joint angle (rad), joints 1-6"},
    "tau_nm": {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6,
               "description": "commanded joint torque (N m), joints 1-6"}
  },
  "required": ["t_s", "state", "controller", "error_rad", "tau_nm"]
}"#;

impl TrackingMessage {
    /// The figures of `state`.
    pub fn of(state: &ArmState) -> Self {
        Self {
            t_s: state.t_s,
            state: state.state.clone(),
            controller: state.controller.clone(),
            error_rad: std::array::from_fn(|j| state.q_des_rad[j] - state.q_rad[j]),
            tau_nm: state.tau_nm,
        }
    }
}

/// What the server did, for its shutdown line.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct FoxgloveSummary {
    /// States turned into messages.
    pub states: u64,
    /// Events passed on.
    pub events: u64,
    /// Messages that did not parse or encode (the first is logged).
    pub refused: u64,
    /// Clients that subscribed to the robot description.
    pub description_subscriptions: u64,
}

#[derive(Default)]
struct Counters {
    states: AtomicU64,
    events: AtomicU64,
    refused: AtomicU64,
    description_subscriptions: AtomicU64,
}

impl Counters {
    fn refuse(&self, what: impl FnOnce() -> String) {
        if self.refused.fetch_add(1, Ordering::Relaxed) == 0 {
            eprintln!("puma foxglove: {} (further ones are counted)", what());
        }
    }
}

/// Sends the latched description to each client that subscribes to it.
struct Latch {
    channel: Arc<RawChannel>,
    bytes: Vec<u8>,
    counters: Arc<Counters>,
}

impl ServerListener for Latch {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        if channel.id() == self.channel.id() {
            self.counters
                .description_subscriptions
                .fetch_add(1, Ordering::Relaxed);
            self.channel.log_to_sink(&self.bytes, client.sink_id());
        }
    }
}

/// The server and the subscriptions feeding it.
pub struct FoxgloveBridge {
    server: foxglove::WebSocketServerHandle,
    /// The channels and the server are registered in it; it must outlive them.
    _context: Arc<Context>,
    _state: puma_net::zenoh::pubsub::Subscriber<()>,
    _events: puma_net::zenoh::pubsub::Subscriber<()>,
    counters: Arc<Counters>,
}

fn ros_channel(
    context: &Arc<Context>,
    topic: &str,
    ty: &MessageType,
) -> anyhow::Result<Arc<RawChannel>> {
    ChannelBuilder::new(topic)
        .context(context)
        .message_encoding("cdr")
        .schema(Schema::new(
            ty.name,
            "ros2msg",
            ty.ros2msg_schema().into_bytes(),
        ))
        .build_raw()
        .map_err(|e| anyhow::anyhow!("the Foxglove channel {topic}: {e}"))
}

impl FoxgloveBridge {
    /// Serves the arm `keys` (model `model`, URDF `urdf`) on `address`.
    pub fn start(
        session: &Session,
        keys: &Keys,
        model: Model,
        urdf: String,
        address: SocketAddr,
    ) -> anyhow::Result<Self> {
        let context = Context::new();
        let counters = Arc::new(Counters::default());
        let description = ros_channel(&context, ROBOT_DESCRIPTION_TOPIC, RosString::TYPE)?;
        let joint_states = ros_channel(&context, JOINT_STATES_TOPIC, JointState::TYPE)?;
        let tf = ros_channel(&context, TF_TOPIC, TfMessage::TYPE)?;
        let tracking = ChannelBuilder::new(TRACKING_TOPIC)
            .context(&context)
            .message_encoding("json")
            .schema(Schema::new(
                "puma.Tracking",
                "jsonschema",
                TRACKING_SCHEMA.as_bytes(),
            ))
            .build_raw()
            .map_err(|e| anyhow::anyhow!("the Foxglove channel {TRACKING_TOPIC}: {e}"))?;
        let events: Channel<Log> = ChannelBuilder::new(EVENTS_TOPIC).context(&context).build();
        let latch = Arc::new(Latch {
            channel: description.clone(),
            bytes: cdr::encode(&RosString { data: urdf })?,
            counters: counters.clone(),
        });
        let server = foxglove::WebSocketServer::new()
            .name("openpuma")
            .context(&context)
            .bind(address.ip().to_string(), address.port())
            .listener(latch)
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("starting the Foxglove server on {address}: {e}"))?;
        let state = {
            let counters = counters.clone();
            let key = keys.state();
            // One encoding buffer, reused: the callbacks of one subscriber do not overlap.
            let buffer = std::sync::Mutex::new(Vec::with_capacity(1024));
            session
                .declare_subscriber(&key)
                .callback(move |sample| {
                    let state =
                        match serde_json::from_slice::<ArmState>(&sample.payload().to_bytes()) {
                            Ok(s) => s,
                            Err(e) => {
                                return counters.refuse(|| format!("a state message refused: {e}"))
                            }
                        };
                    let log_time = state.published_unix_ns as u64;
                    let meta = PartialMetadata::with_log_time(log_time);
                    let stamp = Time::from_unix_ns(state.published_unix_ns);
                    let mut buffer = buffer.lock().unwrap_or_else(|e| e.into_inner());
                    let sent = cdr::encode_into(
                        &joint_state(stamp, &state.q_rad, &state.qd_rad_s, &state.tau_nm),
                        &mut buffer,
                    )
                    .map(|()| joint_states.log_with_meta(&buffer, meta))
                    .and_then(|()| {
                        cdr::encode_into(&link_transforms(&model, &state.q_rad, stamp), &mut buffer)
                    })
                    .map(|()| tf.log_with_meta(&buffer, meta));
                    if let Err(e) = sent {
                        return counters.refuse(|| e.to_string());
                    }
                    match serde_json::to_vec(&TrackingMessage::of(&state)) {
                        Ok(json) => tracking.log_with_meta(&json, meta),
                        Err(e) => return counters.refuse(|| e.to_string()),
                    }
                    counters.states.fetch_add(1, Ordering::Relaxed);
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?
        };
        let events_sub = {
            let counters = counters.clone();
            let key = keys.events();
            session
                .declare_subscriber(&key)
                .callback(move |sample| {
                    match serde_json::from_slice::<serde_json::Value>(&sample.payload().to_bytes())
                    {
                        Ok(event) => {
                            events.log(&event_log(&event, unix_now_ns()));
                            counters.events.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(e) => counters.refuse(|| format!("an event refused: {e}")),
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?
        };
        Ok(Self {
            server,
            _context: context,
            _state: state,
            _events: events_sub,
            counters,
        })
    }

    /// The port the server listens on (the one asked for, or the system's choice for port 0).
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Stops the server, saying what it did.
    pub fn shutdown(self) -> FoxgloveSummary {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        let summary = FoxgloveSummary {
            states: get(&self.counters.states),
            events: get(&self.counters.events),
            refused: get(&self.counters.refused),
            description_subscriptions: get(&self.counters.description_subscriptions),
        };
        self.server.stop().wait_blocking();
        summary
    }
}

/// An event of `puma/<arm>/events` as a log line: faults and refusals as errors and warnings,
/// everything else as information; the message is the event in one line.
pub fn event_log(event: &serde_json::Value, unix_ns: u128) -> Log {
    let kind = event["event"].as_str().unwrap_or("event");
    let level = match kind {
        "state" if event["to"] == "fault" || event["to"] == "emergency-stop" => Level::Error,
        "fault-settled" => Level::Error,
        "rejected" | "teleop-refused" | "log-dropped" => Level::Warning,
        "task-finished" if event["outcome"]["ok"] == false => Level::Warning,
        _ => Level::Info,
    };
    let message = match kind {
        "state" => match event["detail"].as_str() {
            Some(detail) => format!("{} -> {}: {detail}", event["from"], event["to"]),
            None => format!("{} -> {}", event["from"], event["to"]),
        }
        .replace('"', ""),
        _ => format!("{kind}: {event}"),
    };
    Log {
        timestamp: Some(Timestamp::new(
            (unix_ns / 1_000_000_000) as u32,
            (unix_ns % 1_000_000_000) as u32,
        )),
        level: level as i32,
        message,
        name: "openpuma".into(),
        file: String::new(),
        line: 0,
    }
}
