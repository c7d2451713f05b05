//! A ROS 2 node as rmw_zenoh puts it on Zenoh: a liveliness token for the node and one for
//! each publisher and subscription (what `ros2 node list` and `ros2 topic list` read), data on
//! `<domain>/<topic>/<type>/<type hash>`, every message with rmw_zenoh's attachment.
//!
//! The formats are rmw_zenoh's (ros2/rmw_zenoh, `docs/design.md`: "Graph Cache" for the
//! liveliness tokens, "Publishers" for the key expressions and the attachment, "Quality of
//! Service" for transient-local topics; the token's fields and QoS string as
//! `rmw_zenoh_cpp/src/detail/liveliness_utils.cpp` writes them, `Entity::Entity` and
//! `qos_to_keyexpr`). ZettaScale's `hiroz-protocol` formats the same strings, but builds only
//! with all of Zenoh's default transports (its reduced build does not compile, version 0.2.1),
//! which would double this workspace's build; the few lines here are checked instead by the
//! tests' independent Python client, which parses every field.

use std::sync::atomic::{AtomicI64, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

use puma_net::zenoh::liveliness::LivelinessToken;
use puma_net::zenoh::qos::CongestionControl;
use puma_net::zenoh::sample::Sample;
use puma_net::zenoh::{Session, Wait};
use puma_rosmsg::{cdr, RosMessage};
use zenoh_ext::{AdvancedPublisher, AdvancedPublisherBuilderExt, CacheConfig, MissDetectionConfig};

/// Highest ROS 2 domain id (REP-2000's DDS port arithmetic caps it at 232; rmw_zenoh keeps
/// the same range so launch files stay portable).
pub const MAX_DOMAIN_ID: u32 = 232;

/// The size of a publisher's GID in the attachment (`RMW_GID_STORAGE_SIZE`, rmw/types.h).
const GID_BYTES: usize = 16;

/// rmw_zenoh_cpp's heartbeat for reliable transient-local publishers, so a subscriber that
/// missed a sample asks again (`rmw_publisher_data.cpp`: `SAMPLE_MISS_DETECTION_HEARTBEAT`).
const MISS_DETECTION_HEARTBEAT: Duration = Duration::from_millis(500);

/// The liveliness tokens' key prefix (`liveliness_utils.cpp`: `ADMIN_SPACE`).
pub const ADMIN_SPACE: &str = "@ros2_lv";
/// What stands for an empty name, and replaces `/` inside names, in a token
/// (`liveliness_utils.cpp`: `EMPTY_NAMESPACE_REPLACEMENT`, `mangle_name`).
const ESCAPE: &str = "%";

/// A topic's QoS as this bridge offers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicQos {
    /// Reliable, volatile, keep the last `depth` (rclcpp's default profile with that depth).
    Stream {
        /// History depth.
        depth: usize,
    },
    /// Reliable, transient local, keep the last one: late subscribers get the last message
    /// (what robot_state_publisher offers `/robot_description` with).
    Latched,
}

/// rmw_zenoh's default history depth, which a token's QoS leaves out (`qos.cpp`:
/// `RMW_ZENOH_DEFAULT_HISTORY_DEPTH`).
const DEFAULT_HISTORY_DEPTH: usize = 42;

impl TopicQos {
    /// The token's QoS string, `reliability:durability:history,depth:deadline:lifespan:
    /// liveliness,lease` with each field empty where it is rmw_zenoh's default (reliable,
    /// volatile, keep last 42, infinite durations, automatic liveliness); rmw's enum values:
    /// transient local 1, volatile 2 (`qos_to_keyexpr`).
    pub fn token(self) -> String {
        let (durability, depth) = match self {
            TopicQos::Stream { depth } => ("", depth),
            TopicQos::Latched => ("1", 1),
        };
        let depth = if depth == DEFAULT_HISTORY_DEPTH {
            String::new()
        } else {
            depth.to_string()
        };
        format!(":{durability}:,{depth}:,:,:,,")
    }
}

/// `/` inside a name as `%`, an empty name as `%`.
fn mangle(name: &str) -> String {
    if name.is_empty() {
        ESCAPE.to_string()
    } else {
        name.replace('/', ESCAPE)
    }
}

/// The node: its identity on the ROS 2 graph and its liveliness token.
pub struct RosNode {
    session: Session,
    domain_id: u32,
    /// `<zid>/<node id>` ... `<namespace>/<name>` of the tokens, with the node id.
    namespace: String,
    name: String,
    next_entity_id: AtomicUsize,
    _token: LivelinessToken,
}

/// The node's own entity id; its endpoints count from 1 (rmw_zenoh counts per context).
const NODE_ID: usize = 0;

/// Which kind of endpoint a token declares (`liveliness_utils.cpp`: `PUB_STR`, `SUB_STR`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EndpointKind {
    Publisher,
    Subscription,
}

impl EndpointKind {
    fn token(self) -> &'static str {
        match self {
            EndpointKind::Publisher => "MP",
            EndpointKind::Subscription => "MS",
        }
    }
}

/// An endpoint: its data key, its liveliness token and its GID.
struct Endpoint {
    key: String,
    gid: [u8; GID_BYTES],
    token: LivelinessToken,
}

impl RosNode {
    /// Declares node `name` in `namespace` (`/` for the root) on ROS 2 domain `domain_id`.
    pub fn declare(
        session: &Session,
        domain_id: u32,
        namespace: &str,
        name: &str,
    ) -> anyhow::Result<Self> {
        if domain_id > MAX_DOMAIN_ID {
            anyhow::bail!("ROS 2 domain {domain_id}: at most {MAX_DOMAIN_ID}");
        }
        check_name("node name", name)?;
        if namespace != "/" {
            check_topic(namespace).map_err(|e| anyhow::anyhow!("namespace: {e}"))?;
        }
        // The root namespace is "/", which mangles to the same "%" an empty one gets.
        let token_key = format!(
            "{ADMIN_SPACE}/{domain_id}/{zid}/{NODE_ID}/{NODE_ID}/NN/{ESCAPE}/{ns}/{name}",
            zid = session.zid(),
            ns = mangle(namespace),
        );
        let token = session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(|e| {
                anyhow::anyhow!("declaring the node's liveliness token {token_key}: {e}")
            })?;
        Ok(Self {
            session: session.clone(),
            domain_id,
            namespace: namespace.to_string(),
            name: name.to_string(),
            next_entity_id: AtomicUsize::new(NODE_ID + 1),
            _token: token,
        })
    }

    fn endpoint<M: RosMessage>(
        &self,
        topic: &str,
        kind: EndpointKind,
        qos: TopicQos,
    ) -> anyhow::Result<Endpoint> {
        check_topic(topic)?;
        let hash = M::TYPE
            .type_hash()
            .map_err(|e| anyhow::anyhow!("{}'s type hash: {e}", M::TYPE.name))?;
        let id = self.next_entity_id.fetch_add(1, Ordering::Relaxed);
        let dds = M::TYPE.dds_name();
        let zid = self.session.zid();
        let key = format!(
            "{}/{}/{dds}/{hash}",
            self.domain_id,
            topic.trim_matches('/')
        );
        let token_key = format!(
            "{ADMIN_SPACE}/{domain}/{zid}/{NODE_ID}/{id}/{kind}/{ESCAPE}/{ns}/{name}/{topic}/{dds}/{hash}/{qos}",
            domain = self.domain_id,
            kind = kind.token(),
            ns = mangle(&self.namespace),
            name = self.name,
            topic = mangle(topic),
            qos = qos.token(),
        );
        let token = self
            .session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(|e| {
                anyhow::anyhow!("declaring {topic}'s liveliness token {token_key}: {e}")
            })?;
        Ok(Endpoint {
            key,
            gid: gid(&zid.to_le_bytes(), id),
            token,
        })
    }

    /// A publisher of `M` on `topic`.
    pub fn publisher<M: RosMessage>(
        &self,
        topic: &str,
        qos: TopicQos,
    ) -> anyhow::Result<RosPublisher<M>> {
        let endpoint = self.endpoint::<M>(topic, EndpointKind::Publisher, qos)?;
        let builder = self
            .session
            .declare_publisher(endpoint.key.clone())
            // Telemetry never blocks the network's threads: a congested link drops a sample
            // (the next one is newer anyway); the latched description is resent on request.
            .congestion_control(CongestionControl::Drop)
            .advanced();
        // What rmw_zenoh's transient-local publishers offer (`rmw_publisher_data.cpp`): a
        // cache of the history depth that late subscribers query, and their detection.
        let builder = match qos {
            TopicQos::Stream { .. } => builder,
            TopicQos::Latched => builder
                .cache(CacheConfig::default().max_samples(1))
                .publisher_detection()
                .sample_miss_detection(
                    MissDetectionConfig::default().sporadic_heartbeat(MISS_DETECTION_HEARTBEAT),
                ),
        };
        let publisher = builder
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the publisher on {}: {e}", endpoint.key))?;
        Ok(RosPublisher {
            publisher,
            gid: endpoint.gid,
            sequence: AtomicI64::new(0),
            buffer: Mutex::new(Vec::with_capacity(1024)),
            key: endpoint.key,
            _token: endpoint.token,
            _message: std::marker::PhantomData,
        })
    }

    /// A subscription to `M` on `topic`: `on_message` gets every sample's decoded message, or
    /// the reason it is not one (a payload that does not decode, another definition of the
    /// type).
    pub fn subscription<M: RosMessage + 'static>(
        &self,
        topic: &str,
        on_message: impl Fn(Result<M, String>) + Send + Sync + 'static,
    ) -> anyhow::Result<RosSubscription> {
        let endpoint = self.endpoint::<M>(
            topic,
            EndpointKind::Subscription,
            TopicQos::Stream { depth: 10 },
        )?;
        // Any type hash, so that a publisher with another definition of the type is told so
        // instead of being silently unheard.
        let (prefix, our_hash) = endpoint
            .key
            .rsplit_once('/')
            .map(|(p, h)| (p.to_string(), h.to_string()))
            .ok_or_else(|| anyhow::anyhow!("key {}: no type hash", endpoint.key))?;
        let any_hash = format!("{prefix}/*");
        let subscriber = self
            .session
            .declare_subscriber(any_hash.clone())
            .callback(move |sample: Sample| {
                let hash = sample.key_expr().as_str().rsplit('/').next().unwrap_or("");
                // Humble's rmw_zenoh sends this in place of a hash (it has none).
                if hash != our_hash && hash != "TypeHashNotSupported" {
                    on_message(Err(format!(
                        "type hash {hash} is not {our_hash}: another definition of {}",
                        M::TYPE.name
                    )));
                    return;
                }
                on_message(
                    cdr::decode::<M>(&sample.payload().to_bytes()).map_err(|e| e.to_string()),
                );
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {any_hash}: {e}"))?;
        Ok(RosSubscription {
            _subscriber: subscriber,
            _token: endpoint.token,
            key: endpoint.key,
        })
    }
}

/// The GID rmw_zenoh sends in the attachment: 16 bytes unique to the endpoint (the session's
/// id and the entity's, hashed twice by the standard library's SipHash with two salts;
/// rmw_zenoh hashes its token with XXH3-128, any unique 16 bytes serve).
fn gid(zid: &[u8], entity_id: usize) -> [u8; GID_BYTES] {
    use std::hash::{Hash, Hasher};
    let mut out = [0u8; GID_BYTES];
    for (half, salt) in out.chunks_mut(8).zip([0u8, 1]) {
        let mut h = std::collections::hash_map::DefaultHasher::new();
        salt.hash(&mut h);
        zid.hash(&mut h);
        entity_id.hash(&mut h);
        half.copy_from_slice(&h.finish().to_le_bytes());
    }
    out
}

/// A publisher: CDR payloads with the attachment rmw_zenoh subscribers require.
pub struct RosPublisher<M: RosMessage> {
    publisher: AdvancedPublisher<'static>,
    gid: [u8; GID_BYTES],
    sequence: AtomicI64,
    buffer: Mutex<Vec<u8>>,
    key: String,
    _token: LivelinessToken,
    _message: std::marker::PhantomData<fn(&M)>,
}

impl<M: RosMessage> RosPublisher<M> {
    /// The data key expression.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Publishes `message` stamped with the wall clock's `unix_ns`.
    pub fn publish(&self, message: &M, unix_ns: i64) -> anyhow::Result<()> {
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let mut buffer = self.buffer.lock().unwrap_or_else(|e| e.into_inner());
        cdr::encode_into(message, &mut buffer)?;
        self.publisher
            .put(buffer.as_slice())
            .attachment(attachment(sequence, unix_ns, &self.gid))
            .wait()
            .map_err(|e| anyhow::anyhow!("publishing on {}: {e}", self.key))
    }
}

/// rmw_zenoh's attachment (`docs/design.md`, "Publishers"; `attachment_helpers.cpp` since
/// Jazzy's 0.2.4): the sequence number (i64), the source timestamp (i64 ns since the Unix
/// epoch) and the GID (16 bytes, length-prefixed), in Zenoh's own serialization format; 33
/// bytes.
pub fn attachment(sequence: i64, unix_ns: i64, gid: &[u8; GID_BYTES]) -> Vec<u8> {
    let mut serializer = zenoh_ext::ZSerializer::new();
    serializer.serialize(sequence);
    serializer.serialize(unix_ns);
    serializer.serialize(*gid);
    serializer.finish().to_bytes().into_owned()
}

/// A subscription and its liveliness token.
pub struct RosSubscription {
    _subscriber: puma_net::zenoh::pubsub::Subscriber<()>,
    _token: LivelinessToken,
    key: String,
}

impl RosSubscription {
    /// The data key expression for our definition of the type.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// A node name: letters, digits and underscores, not starting with a digit (ROS 2's rule,
/// rmw's `rmw_validate_node_name`).
fn check_name(what: &str, name: &str) -> anyhow::Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 255
        && !name.starts_with(|c: char| c.is_ascii_digit())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if !ok {
        anyhow::bail!("{what} {name:?}: letters, digits and _ only, not starting with a digit");
    }
    Ok(())
}

/// A fully qualified topic name: `/`-separated tokens of letters, digits and underscores
/// (rcl's `rcl_validate_topic_name`, absolute form).
pub fn check_topic(topic: &str) -> anyhow::Result<()> {
    let Some(rest) = topic.strip_prefix('/') else {
        anyhow::bail!("topic {topic:?}: must be absolute (start with /)");
    };
    for token in rest.split('/') {
        if token.is_empty()
            || token.starts_with(|c: char| c.is_ascii_digit())
            || !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        {
            anyhow::bail!(
                "topic {topic:?}: each part letters, digits and _ only, not empty, not starting with a digit"
            );
        }
    }
    Ok(())
}
