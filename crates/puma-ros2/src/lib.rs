//! # puma-ros2: the arm on the ROS 2 graph over rmw_zenoh, without ROS installed
//!
//! A bridge that is a Zenoh client of the arm's nodes, like any other: it hears
//! `puma/<arm>/state` and speaks ROS 2 on the same Zenoh network in rmw_zenoh's wire format
//! ([`graph`]), so a ROS 2 machine with `RMW_IMPLEMENTATION=rmw_zenoh_cpp` connected to the
//! same router sees a node `/openpuma` with
//!
//! * `/joint_states` (`sensor_msgs/msg/JointState`) at the state's rate,
//! * `/robot_description` (`std_msgs/msg/String`, transient local: the exported URDF, what
//!   robot_state_publisher offers),
//! * `/tf` (`tf2_msgs/msg/TFMessage`): every link of the URDF and the flange, so RViz's robot
//!   model needs nothing else ([`puma_export::ros`]),
//!
//! and follows `trajectory_msgs/msg/JointTrajectory` on
//! `/joint_trajectory_controller/joint_trajectory` (the topic interface of ros2_controllers'
//! joint trajectory controller): each becomes a `follow` task on `puma/<arm>/task/follow`
//! ([`trajectory`]), so it passes the same checks, limits and supervisor as every other motion;
//! what is refused, and why, is logged, as is each trajectory's outcome.

#![deny(missing_docs)]

pub mod graph;
pub mod trajectory;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use graph::{RosNode, RosPublisher, RosSubscription, TopicQos};
use puma_export::ros;
use puma_model::{Model, N_JOINTS};
use puma_net::zenoh::{Session, Wait};
use puma_net::Keys;
use puma_rosmsg::{JointState, JointTrajectory, RosString, TfMessage, Time};
use puma_tasks::wire::{unix_now_ns, ArmState, API_VERSION};
use serde::Serialize;

pub use puma_export::ros::{JOINT_STATES_TOPIC, ROBOT_DESCRIPTION_TOPIC, TF_TOPIC};
/// The trajectories' topic by default (ros2_controllers' joint trajectory controller's).
pub const DEFAULT_TRAJECTORY_TOPIC: &str = "/joint_trajectory_controller/joint_trajectory";
/// The node's name by default.
pub const DEFAULT_NODE_NAME: &str = "openpuma";
/// How long past a trajectory's duration the bridge waits for its outcome.
const OUTCOME_MARGIN_S: f64 = 120.0;

/// Where the bridge sits on the ROS 2 graph.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros2Options {
    /// ROS 2 domain (`ROS_DOMAIN_ID`), 0 to [`graph::MAX_DOMAIN_ID`].
    pub domain_id: u32,
    /// The node's namespace (`/` for none).
    pub namespace: String,
    /// The node's name.
    pub node_name: String,
    /// Where trajectories are heard.
    pub trajectory_topic: String,
}

impl Default for Ros2Options {
    fn default() -> Self {
        Self {
            domain_id: 0,
            namespace: "/".into(),
            node_name: DEFAULT_NODE_NAME.into(),
            trajectory_topic: DEFAULT_TRAJECTORY_TOPIC.into(),
        }
    }
}

/// The ROS 2 domain: `flag` if given, else `ROS_DOMAIN_ID` if set, else 0.
pub fn domain_id(flag: Option<u32>) -> anyhow::Result<u32> {
    let id = match (flag, std::env::var("ROS_DOMAIN_ID")) {
        (Some(id), _) => id,
        (None, Ok(text)) if !text.trim().is_empty() => text.trim().parse().map_err(|_| {
            anyhow::anyhow!("ROS_DOMAIN_ID={text:?}: expected a number from 0 to 232")
        })?,
        _ => 0,
    };
    if id > graph::MAX_DOMAIN_ID {
        anyhow::bail!("ROS 2 domain {id}: at most {}", graph::MAX_DOMAIN_ID);
    }
    Ok(id)
}

/// What the bridge did, for its shutdown line.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct Ros2Summary {
    /// `/joint_states` messages published.
    pub joint_states: u64,
    /// `/tf` messages published.
    pub tf: u64,
    /// Publications that failed (the first is logged).
    pub publish_errors: u64,
    /// State messages that did not parse (the first is logged).
    pub states_refused: u64,
    /// Trajectories heard.
    pub trajectories: u64,
    /// Trajectories refused before reaching the task node (each logged with its reason).
    pub trajectories_refused: u64,
    /// Trajectories followed to their end.
    pub trajectories_followed: u64,
    /// Trajectories the task node refused or that did not finish (each logged).
    pub trajectories_failed: u64,
}

#[derive(Default)]
struct Counters {
    joint_states: AtomicU64,
    tf: AtomicU64,
    publish_errors: AtomicU64,
    states_refused: AtomicU64,
    trajectories: AtomicU64,
    trajectories_refused: AtomicU64,
    trajectories_followed: AtomicU64,
    trajectories_failed: AtomicU64,
}

impl Counters {
    fn summary(&self) -> Ros2Summary {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        Ros2Summary {
            joint_states: get(&self.joint_states),
            tf: get(&self.tf),
            publish_errors: get(&self.publish_errors),
            states_refused: get(&self.states_refused),
            trajectories: get(&self.trajectories),
            trajectories_refused: get(&self.trajectories_refused),
            trajectories_followed: get(&self.trajectories_followed),
            trajectories_failed: get(&self.trajectories_failed),
        }
    }

    /// Counts an error, logging the first of its kind.
    fn error(&self, counter: &AtomicU64, what: impl FnOnce() -> String) {
        if counter.fetch_add(1, Ordering::Relaxed) == 0 {
            eprintln!("puma ros2: {} (further ones are counted)", what());
        }
    }
}

/// The data key expressions of the bridge's topics, as rmw_zenoh spells them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Ros2Keys {
    /// `/joint_states`.
    pub joint_states: String,
    /// `/robot_description`.
    pub robot_description: String,
    /// `/tf`.
    pub tf: String,
    /// The trajectories' topic.
    pub trajectory: String,
}

/// The bridge: its node, publishers and subscriptions live as long as it does.
pub struct Ros2Bridge {
    _node: RosNode,
    _description: RosPublisher<RosString>,
    _state: puma_net::zenoh::pubsub::Subscriber<()>,
    _trajectory: RosSubscription,
    keys: Ros2Keys,
    counters: Arc<Counters>,
}

impl Ros2Bridge {
    /// Joins ROS 2 domain `options.domain_id` on `session` as the bridge of arm `keys`, whose
    /// model is `model` and URDF `urdf`.
    pub fn start(
        session: &Session,
        keys: &Keys,
        model: Model,
        urdf: String,
        options: &Ros2Options,
    ) -> anyhow::Result<Self> {
        let node = RosNode::declare(
            session,
            options.domain_id,
            &options.namespace,
            &options.node_name,
        )?;
        let counters = Arc::new(Counters::default());
        let description =
            node.publisher::<RosString>(ROBOT_DESCRIPTION_TOPIC, TopicQos::Latched)?;
        description.publish(&RosString { data: urdf }, unix_now_ns() as i64)?;
        let joint_states =
            node.publisher::<JointState>(JOINT_STATES_TOPIC, TopicQos::Stream { depth: 10 })?;
        // tf2's TransformBroadcaster offers depth 100.
        let tf = node.publisher::<TfMessage>(TF_TOPIC, TopicQos::Stream { depth: 100 })?;
        let keys_out = Ros2Keys {
            joint_states: joint_states.key().to_string(),
            robot_description: description.key().to_string(),
            tf: tf.key().to_string(),
            trajectory: String::new(),
        };
        let present: Arc<Mutex<Option<[f64; N_JOINTS]>>> = Arc::default();
        let trajectory = {
            let session = session.clone();
            let follow_key = keys.task("follow");
            let present = present.clone();
            let counters = counters.clone();
            node.subscription::<JointTrajectory>(&options.trajectory_topic, move |message| {
                counters.trajectories.fetch_add(1, Ordering::Relaxed);
                let q = *present.lock().unwrap_or_else(|e| e.into_inner());
                match message.and_then(|m| {
                    let q = q.ok_or_else(|| "no arm state heard yet".to_string())?;
                    trajectory::follow_path(&m, q, unix_now_ns()).map_err(|e| e.to_string())
                }) {
                    Ok(path) => send_follow(&session, &follow_key, path, counters.clone()),
                    Err(reason) => {
                        counters
                            .trajectories_refused
                            .fetch_add(1, Ordering::Relaxed);
                        eprintln!("puma ros2: trajectory refused: {reason}");
                    }
                }
            })?
        };
        let state = {
            let counters = counters.clone();
            let state_key = keys.state();
            session
                .declare_subscriber(&state_key)
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    let state = match serde_json::from_slice::<ArmState>(&bytes) {
                        Ok(s) if s.q_rad.iter().chain(&s.qd_rad_s).all(|v| v.is_finite()) => s,
                        Ok(_) => {
                            return counters.error(&counters.states_refused, || {
                                "a state with non-finite joint values refused".into()
                            })
                        }
                        Err(e) => {
                            return counters.error(&counters.states_refused, || {
                                format!("a state message refused: {e}")
                            })
                        }
                    };
                    *present.lock().unwrap_or_else(|e| e.into_inner()) = Some(state.q_rad);
                    let stamp_ns = state.published_unix_ns as i64;
                    // Stamped with the state's publication time: ROS 2's clock is the wall clock
                    // unless a simulation clock is in use.
                    let stamp = Time::from_unix_ns(state.published_unix_ns);
                    let message =
                        ros::joint_state(stamp, &state.q_rad, &state.qd_rad_s, &state.tau_nm);
                    let published = joint_states
                        .publish(&message, stamp_ns)
                        .map(|_| counters.joint_states.fetch_add(1, Ordering::Relaxed))
                        .and_then(|_| {
                            tf.publish(&ros::link_transforms(&model, &state.q_rad, stamp), stamp_ns)
                        })
                        .map(|_| counters.tf.fetch_add(1, Ordering::Relaxed));
                    if let Err(e) = published {
                        counters.error(&counters.publish_errors, || e.to_string());
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("subscribing to {state_key}: {e}"))?
        };
        let keys = Ros2Keys {
            trajectory: trajectory.key().to_string(),
            ..keys_out
        };
        Ok(Self {
            _node: node,
            _description: description,
            _state: state,
            _trajectory: trajectory,
            keys,
            counters,
        })
    }

    /// The data key expressions.
    pub fn keys(&self) -> &Ros2Keys {
        &self.keys
    }

    /// What the bridge has done so far.
    pub fn summary(&self) -> Ros2Summary {
        self.counters.summary()
    }
}

/// Asks the task node to follow `path` (pre-empting what runs, as a new trajectory replaces
/// the one a joint trajectory controller follows) and logs the outcome when it comes.
fn send_follow(
    session: &Session,
    follow_key: &str,
    path: puma_tasks::wire::PathSpec,
    counters: Arc<Counters>,
) {
    let duration_s = path.duration_s();
    let request = serde_json::json!({
        "version": API_VERSION, "mode": "preempt", "path": path, "approach": true,
    });
    // Logged once, when the query ends: with the reply, or without one.
    struct Outcome {
        counters: Arc<Counters>,
        logged: bool,
    }
    impl Outcome {
        fn log(&mut self, text: &[u8]) {
            self.logged = true;
            let reply: serde_json::Value = serde_json::from_slice(text).unwrap_or_default();
            if reply["ok"] == serde_json::Value::Bool(true) {
                self.counters
                    .trajectories_followed
                    .fetch_add(1, Ordering::Relaxed);
                eprintln!("puma ros2: trajectory followed (task {})", reply["task_id"]);
            } else {
                self.counters
                    .trajectories_failed
                    .fetch_add(1, Ordering::Relaxed);
                eprintln!(
                    "puma ros2: trajectory not followed: {}",
                    if reply["error"].is_null() {
                        String::from_utf8_lossy(text).into_owned()
                    } else {
                        reply["error"].to_string()
                    }
                );
            }
        }
    }
    impl Drop for Outcome {
        fn drop(&mut self) {
            if !self.logged {
                self.counters
                    .trajectories_failed
                    .fetch_add(1, Ordering::Relaxed);
                eprintln!("puma ros2: trajectory sent, but no outcome came from the task node");
            }
        }
    }
    let outcome = Mutex::new(Outcome {
        counters: counters.clone(),
        logged: false,
    });
    let sent = session
        .get(follow_key)
        .payload(request.to_string())
        .timeout(Duration::from_secs_f64(duration_s + OUTCOME_MARGIN_S))
        .callback(move |reply| {
            let mut outcome = outcome.lock().unwrap_or_else(|e| e.into_inner());
            match reply.result() {
                Ok(sample) => outcome.log(&sample.payload().to_bytes()),
                Err(e) => outcome.log(&e.payload().to_bytes()),
            }
        })
        .wait();
    if let Err(e) = sent {
        counters.trajectories_failed.fetch_add(1, Ordering::Relaxed);
        eprintln!("puma ros2: asking {follow_key} to follow a trajectory: {e}");
    }
}
