//! The link to a control node across the network.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use puma_tasks::wire::{ArmState, ControlAck, ControlEnvelope, ControlRequest, API_VERSION};
use puma_tasks::{ArmLink, TaskError};
use zenoh::Wait;

use crate::keys::Keys;

/// A state older than this means the control node is gone.
const STATE_STALE: Duration = Duration::from_secs(1);
/// Heartbeats are sent at most this often.
const BEAT_EVERY: Duration = Duration::from_millis(20);

/// A control node reached through Zenoh: state from its `state` key, requests to its
/// `control` queryable, heartbeats on its `heartbeat` key.
pub struct RemoteArm {
    session: zenoh::Session,
    keys: Keys,
    latest: Arc<Mutex<Option<(ArmState, Instant)>>>,
    _state: zenoh::pubsub::Subscriber<()>,
    heartbeat: zenoh::pubsub::Publisher<'static>,
    teleop: zenoh::pubsub::Publisher<'static>,
    last_beat: Instant,
}

impl RemoteArm {
    /// Subscribes to the control node of `keys` and waits up to `timeout` for its first state.
    pub fn connect(
        session: &zenoh::Session,
        keys: &Keys,
        timeout: Duration,
    ) -> anyhow::Result<Self> {
        let latest: Arc<Mutex<Option<(ArmState, Instant)>>> = Arc::new(Mutex::new(None));
        let sink = latest.clone();
        let state = session
            .declare_subscriber(keys.state())
            .callback(move |sample| {
                if let Ok(s) = serde_json::from_slice::<ArmState>(&sample.payload().to_bytes()) {
                    if s.version == API_VERSION {
                        let mut latest = sink.lock().unwrap_or_else(|e| e.into_inner());
                        // Zenoh may hand samples to callbacks on several threads: keep the
                        // newest by the publication stamp, never an older one delivered late.
                        if latest
                            .as_ref()
                            .is_none_or(|(l, _)| s.published_unix_ns >= l.published_unix_ns)
                        {
                            *latest = Some((s, Instant::now()));
                        }
                    }
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {}: {e}", keys.state()))?;
        let heartbeat = session
            .declare_publisher(keys.heartbeat())
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.heartbeat()))?;
        let teleop = session
            .declare_publisher(keys.teleop())
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.teleop()))?;
        let arm = Self {
            session: session.clone(),
            keys: keys.clone(),
            latest,
            _state: state,
            heartbeat,
            teleop,
            last_beat: Instant::now() - BEAT_EVERY,
        };
        let started = Instant::now();
        while arm
            .latest
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_none()
        {
            if started.elapsed() > timeout {
                anyhow::bail!(
                    "no state on {} within {:.1} s: is the control node running and reachable?",
                    keys.state(),
                    timeout.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(arm)
    }

    fn latest(&self) -> Result<ArmState, TaskError> {
        match &*self.latest.lock().unwrap_or_else(|e| e.into_inner()) {
            Some((s, at)) if at.elapsed() < STATE_STALE => Ok(s.clone()),
            Some((_, at)) => Err(TaskError::link(format!(
                "the control node has been silent for {:.1} s",
                at.elapsed().as_secs_f64()
            ))),
            None => Err(TaskError::link("no state from the control node yet")),
        }
    }
}

impl ArmLink for RemoteArm {
    fn state(&mut self) -> Result<ArmState, TaskError> {
        self.latest()
    }

    fn request(&mut self, request: &ControlRequest) -> Result<ControlAck, TaskError> {
        let body = serde_json::to_string(&ControlEnvelope {
            version: Some(API_VERSION),
            request: request.clone(),
        })
        .map_err(|e| TaskError::invalid("request", e.to_string()))?;
        let timeout = match request {
            ControlRequest::Calibrate => Duration::from_secs(300),
            _ => Duration::from_secs(5),
        };
        let replies = self
            .session
            .get(self.keys.control())
            .payload(body)
            .timeout(timeout)
            .wait()
            .map_err(|e| TaskError::link(format!("querying {}: {e}", self.keys.control())))?;
        let reply = replies.recv().map_err(|_| {
            TaskError::link(format!(
                "no control node answered on {} within {} s",
                self.keys.control(),
                timeout.as_secs()
            ))
        })?;
        let sample = reply.result().map_err(|e| {
            TaskError::link(format!("the control node replied with an error: {e:?}"))
        })?;
        let value: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes())
            .map_err(|e| TaskError::link(format!("unreadable reply: {e}")))?;
        if value["ok"] == serde_json::Value::Bool(true) {
            let ack: ControlAck = serde_json::from_value(value["ack"].clone())
                .map_err(|e| TaskError::link(format!("unreadable acknowledgement: {e}")))?;
            // Wait until the published state shows the request's effect (a new motion, the
            // end of a calibration): a state from the acknowledgement's tick on.
            let started = Instant::now();
            loop {
                match self.latest() {
                    Ok(s) if s.ticks >= ack.ticks => break,
                    _ if started.elapsed() > 2 * STATE_STALE => {
                        return Err(TaskError::link(format!(
                            "the control node acknowledged at tick {} but no state from that tick on arrived within 2 s",
                            ack.ticks
                        )))
                    }
                    _ => std::thread::sleep(Duration::from_millis(1)),
                }
            }
            Ok(ack)
        } else {
            Err(serde_json::from_value(value["error"].clone())
                .unwrap_or_else(|_| TaskError::link(format!("unreadable error reply: {value}"))))
        }
    }

    fn beat(&mut self) {
        if self.last_beat.elapsed() >= BEAT_EVERY {
            self.last_beat = Instant::now();
            let _ = self.heartbeat.put("1").wait();
        }
    }

    fn stream(&mut self, twist: [f64; 6]) -> Result<(), TaskError> {
        // The control node checks it as every teleoperation message (finite, within the
        // teleoperation limits) and starts the stream when the arm holds.
        let body = serde_json::to_string(&crate::control::TeleopCommand::twist(twist))
            .map_err(|e| TaskError::invalid("twist", e.to_string()))?;
        self.teleop
            .put(body)
            .wait()
            .map_err(|e| TaskError::link(format!("publishing on {}: {e}", self.keys.teleop())))
    }
}
