//! What the vision tasks need of the cameras: the newest detections of each named camera (a
//! camera node's messages, from across the network or from this process), and what the task
//! side knows of each camera (its nominal intrinsics and mount) and of the targets.
//!
//! The task side never sees a pixel: the camera node runs the detector, and the tasks take its
//! corners and poses, exactly as they would from a camera on another PC.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use puma_vision::{AprilTag, CameraMount, CameraSpec, DetectionsMessage, PinholeCamera};

use crate::error::TaskError;

/// The newest detections of the cameras.
pub trait CameraFeed: Send {
    /// The newest detections message of `camera` that has arrived, if any.
    fn latest(&mut self, camera: &str) -> Option<DetectionsMessage>;
}

/// A feed that keeps the newest message of each camera, written from any thread (a network
/// subscriber's callback, a camera in this process) and read by the task executor.
#[derive(Debug, Clone, Default)]
pub struct LatestDetections(Arc<Mutex<HashMap<String, DetectionsMessage>>>);

impl LatestDetections {
    /// Keeps `message` as `camera`'s newest, unless a newer frame is already kept (messages
    /// may arrive out of order).
    pub fn put(&self, camera: &str, message: DetectionsMessage) {
        let mut latest = self.0.lock().unwrap_or_else(|e| e.into_inner());
        match latest.get(camera) {
            Some(kept) if kept.frame >= message.frame && kept.stamp_s >= message.stamp_s => {}
            _ => {
                latest.insert(camera.to_string(), message);
            }
        }
    }
}

impl CameraFeed for LatestDetections {
    fn latest(&mut self, camera: &str) -> Option<DetectionsMessage> {
        self.0
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(camera)
            .cloned()
    }
}

/// A camera as the task side knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskCamera {
    /// Its name (`hand`, `fixed`).
    pub name: String,
    /// The intrinsics believed (the data sheet's, or a calibration's).
    pub camera: PinholeCamera,
    /// The mount believed before any hand-eye calibration (the bracket's drawing).
    pub mount: CameraMount,
}

/// The cameras and targets the vision tasks may use.
#[derive(Debug, Clone, PartialEq)]
pub struct VisionSetup {
    /// The cameras.
    pub cameras: Vec<TaskCamera>,
    /// The targets (id and printed size).
    pub tags: Vec<AprilTag>,
}

impl VisionSetup {
    /// The simulated arm's: the `hand` and `fixed` cameras' nominal descriptions (their data
    /// sheet and drawings; the simulator hides the truth behind them) and the table's tags.
    pub fn simulated_default() -> Self {
        let described = |spec: CameraSpec| TaskCamera {
            name: spec.name,
            camera: spec.camera,
            mount: spec.mount,
        };
        Self {
            cameras: vec![
                described(CameraSpec::hand(0)),
                described(CameraSpec::fixed(0)),
            ],
            tags: puma_vision::VisualScene::default_table()
                .tags
                .into_iter()
                .map(|t| t.tag)
                .collect(),
        }
    }

    /// The camera `name`.
    pub fn camera(&self, name: &str) -> Result<&TaskCamera, TaskError> {
        self.cameras.iter().find(|c| c.name == name).ok_or_else(|| {
            let names: Vec<&str> = self.cameras.iter().map(|c| c.name.as_str()).collect();
            TaskError::invalid(
                "camera",
                format!("no camera {name:?}; cameras: {}", names.join(", ")),
            )
        })
    }

    /// The tag `id`.
    pub fn tag(&self, id: u16) -> Result<&AprilTag, TaskError> {
        self.tags.iter().find(|t| t.id == id).ok_or_else(|| {
            let ids: Vec<String> = self.tags.iter().map(|t| t.id.to_string()).collect();
            TaskError::invalid(
                "tag_id",
                format!("no tag {id} in the scene; tags: {}", ids.join(", ")),
            )
        })
    }
}
