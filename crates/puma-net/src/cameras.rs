//! The cameras as the task node hears them: every camera node's detections on
//! `puma/<arm>/sensors/camera/*/detections`, checked, the newest of each camera kept for the
//! vision tasks.

use std::collections::HashSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use puma_tasks::LatestDetections;
use puma_vision::DetectionsMessage;
use zenoh::Wait;

use crate::keys::Keys;

/// A subscription to every camera's detections. Dropping it ends the subscription.
pub struct CameraSubscriber {
    feed: LatestDetections,
    refused: Arc<AtomicU64>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl CameraSubscriber {
    /// Subscribes to the detections of `keys`' arm. A message that does not parse is refused
    /// and counted, and the first refusal of each camera is printed with its reason.
    pub fn start(session: &zenoh::Session, keys: &Keys) -> anyhow::Result<Self> {
        let feed = LatestDetections::default();
        let refused = Arc::new(AtomicU64::new(0));
        let key = keys.camera_detections("*");
        let (sink, count) = (feed.clone(), refused.clone());
        let reported: Mutex<HashSet<String>> = Mutex::default();
        let subscriber = session
            .declare_subscriber(&key)
            .callback(move |sample| {
                // `puma/<arm>/sensors/camera/<name>/detections`: the name is the next to last.
                let key = sample.key_expr().as_str();
                let Some(name) = key.rsplit('/').nth(1) else {
                    return;
                };
                match DetectionsMessage::parse(&sample.payload().to_bytes()) {
                    Ok(message) => sink.put(name, message),
                    Err(e) => {
                        count.fetch_add(1, Ordering::Relaxed);
                        let mut seen = reported.lock().unwrap_or_else(|e| e.into_inner());
                        if seen.insert(name.to_string()) {
                            eprintln!("task node: refused a message on {key} (first of this camera; all are counted): {e}");
                        }
                    }
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
        Ok(Self {
            feed,
            refused,
            _subscriber: subscriber,
        })
    }

    /// The feed the vision tasks read.
    pub fn feed(&self) -> LatestDetections {
        self.feed.clone()
    }

    /// Messages refused so far.
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }
}
