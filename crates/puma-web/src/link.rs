//! The server's side of the network: a Zenoh session of its own (its own credentials), the
//! arm's state and events heard and kept for the pages, task requests and teleoperation sent
//! on their behalf, and a liveliness token per open page so that the task node cancels a
//! page's tasks when it goes away.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use puma_net::zenoh;
use puma_net::Keys;
use puma_tasks::wire::{ArmState, API_VERSION, MAX_MESSAGE_BYTES};
use puma_tasks::TaskError;
use tokio::sync::{broadcast, watch};

/// Longest a task may run before the server stops waiting for its reply (the task goes on;
/// its end is on the events).
pub const TASK_REPLY_TIMEOUT: Duration = Duration::from_secs(900);

/// Events kept for a page that reads them slowly; beyond this it is told how many it missed.
const EVENT_BACKLOG: usize = 256;

/// The newest state, as the pages get it: the message checked, its text as published.
#[derive(Debug, Clone)]
pub struct StateFrame {
    /// Increases with every state heard.
    pub sequence: u64,
    /// The state, parsed (checked).
    pub state: Arc<ArmState>,
    /// `{"type": "state", "state": ...}` for the pages.
    pub text: Arc<str>,
}

/// Counters of what the link refused or failed to send.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// State messages that were not a state of this API version.
    pub bad_states: AtomicU64,
    /// Event messages that were not JSON.
    pub bad_events: AtomicU64,
    /// Teleoperation commands the network did not take.
    pub teleop_failures: AtomicU64,
}

/// The server's link to the arm's nodes.
pub struct ArmLink {
    session: zenoh::Session,
    keys: Keys,
    states: watch::Receiver<Option<StateFrame>>,
    events: broadcast::Sender<Arc<str>>,
    teleop: zenoh::pubsub::Publisher<'static>,
    counters: Arc<LinkCounters>,
    _state_subscriber: zenoh::pubsub::Subscriber<()>,
    _event_subscriber: zenoh::pubsub::Subscriber<()>,
}

/// A page's presence on the network: while it lives, the task node keeps the page's tasks.
pub struct PagePresence {
    /// The page's client id (`web-<hex>`).
    pub client_id: String,
    _token: zenoh::liveliness::LivelinessToken,
}

impl ArmLink {
    /// Starts hearing the arm `keys` names on `session`.
    pub async fn start(session: zenoh::Session, keys: Keys) -> anyhow::Result<Self> {
        let counters = Arc::new(LinkCounters::default());
        let (state_tx, states) = watch::channel(None);
        let sequence = AtomicU64::new(0);
        let state_subscriber = {
            let counters = counters.clone();
            session
                .declare_subscriber(keys.state())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    match parse_state(&bytes) {
                        Some((state, raw)) => {
                            let frame = StateFrame {
                                sequence: sequence.fetch_add(1, Ordering::Relaxed) + 1,
                                state: Arc::new(state),
                                text: format!(r#"{{"type":"state","state":{raw}}}"#).into(),
                            };
                            state_tx.send_replace(Some(frame));
                        }
                        None => {
                            if counters.bad_states.fetch_add(1, Ordering::Relaxed) == 0 {
                                eprintln!("puma web: a state message refused (not a state of API version {API_VERSION}); further ones are counted");
                            }
                        }
                    }
                })
                .await
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.state()))?
        };
        let (events, _) = broadcast::channel(EVENT_BACKLOG);
        let event_subscriber = {
            let events = events.clone();
            let counters = counters.clone();
            session
                .declare_subscriber(keys.events())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    match serde_json::from_slice::<serde_json::Value>(&bytes) {
                        Ok(value) if value.is_object() => {
                            let text = format!(r#"{{"type":"event","event":{value}}}"#);
                            // No page open: nobody to tell.
                            let _ = events.send(text.into());
                        }
                        _ => {
                            if counters.bad_events.fetch_add(1, Ordering::Relaxed) == 0 {
                                eprintln!("puma web: an event message refused (not a JSON object); further ones are counted");
                            }
                        }
                    }
                })
                .await
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.events()))?
        };
        let teleop = session
            .declare_publisher(keys.teleop())
            .await
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.teleop()))?;
        Ok(Self {
            session,
            keys,
            states,
            events,
            teleop,
            counters,
            _state_subscriber: state_subscriber,
            _event_subscriber: event_subscriber,
        })
    }

    /// The arm's keys.
    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// The newest state and its changes.
    pub fn states(&self) -> watch::Receiver<Option<StateFrame>> {
        self.states.clone()
    }

    /// The events from now on.
    pub fn events(&self) -> broadcast::Receiver<Arc<str>> {
        self.events.subscribe()
    }

    /// What the link refused so far.
    pub fn counters(&self) -> &LinkCounters {
        &self.counters
    }

    /// Declares a page's presence (its liveliness token under `puma/<arm>/clients/`).
    pub async fn page_presence(&self) -> anyhow::Result<PagePresence> {
        let client_id = format!("web-{}", crate::login::random_token()?);
        let token = self
            .session
            .liveliness()
            .declare_token(self.keys.client(&client_id))
            .await
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", self.keys.client(&client_id)))?;
        Ok(PagePresence {
            client_id,
            _token: token,
        })
    }

    /// Sends one teleoperation command (already checked).
    pub async fn teleop(&self, body: String) -> Result<(), TaskError> {
        self.teleop.put(body).await.map_err(|e| {
            self.counters
                .teleop_failures
                .fetch_add(1, Ordering::Relaxed);
            TaskError::link(format!("publishing on {}: {e}", self.keys.teleop()))
        })
    }

    /// Sends a task request (already checked) and waits for its reply: the task node's JSON.
    pub async fn task(&self, name: &str, body: String) -> Result<String, TaskError> {
        let key = self.keys.task(name);
        let replies = self
            .session
            .get(&key)
            .payload(body)
            .timeout(TASK_REPLY_TIMEOUT)
            .await
            .map_err(|e| TaskError::link(format!("querying {key}: {e}")))?;
        let reply = replies.recv_async().await.map_err(|_| {
            TaskError::link(format!(
                "no task node answered on {key} (is `puma serve` or `puma node task` running, and may this server query it?)"
            ))
        })?;
        match reply.result() {
            Ok(sample) => {
                let bytes = sample.payload().to_bytes();
                if bytes.len() > MAX_MESSAGE_BYTES {
                    return Err(TaskError::link(format!(
                        "the reply on {key} is {} bytes, over {MAX_MESSAGE_BYTES}",
                        bytes.len()
                    )));
                }
                String::from_utf8(bytes.into_owned())
                    .map_err(|_| TaskError::link(format!("the reply on {key} is not UTF-8")))
            }
            Err(e) => Err(TaskError::link(format!(
                "the query on {key} failed: {}",
                e.payload().try_to_string().unwrap_or_default()
            ))),
        }
    }
}

/// A state message, checked: parsed as a state of this API version; with its text.
fn parse_state(bytes: &[u8]) -> Option<(ArmState, &str)> {
    let raw = std::str::from_utf8(bytes).ok()?;
    let state: ArmState = serde_json::from_str(raw).ok()?;
    (state.version == API_VERSION).then_some((state, raw.trim()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_state_of_this_version_is_taken() {
        assert!(parse_state(b"{}").is_none());
        assert!(parse_state(b"\xff").is_none());
        let state = puma_tasks::wire::ArmState {
            version: API_VERSION + 1,
            ..serde_json::from_str(&sample_state()).unwrap()
        };
        assert!(parse_state(serde_json::to_string(&state).unwrap().as_bytes()).is_none());
        let text = sample_state();
        let (parsed, raw) = parse_state(text.as_bytes()).unwrap();
        assert_eq!(parsed.state, "holding");
        assert_eq!(raw, text.trim());
    }

    /// A state as `puma serve` published it.
    fn sample_state() -> String {
        include_str!("../tests/data/state.json").to_string()
    }
}
