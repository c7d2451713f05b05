//! The key expressions of one arm.

/// The keys under `puma/<arm>/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// The arm's name (default `puma560`).
    pub arm: String,
}

impl Keys {
    /// Keys of `arm` (a single key chunk: no `/`, `*`, `$`, `?` or `#`).
    pub fn new(arm: &str) -> anyhow::Result<Self> {
        if arm.is_empty() || arm.contains(['/', '*', '$', '?', '#']) {
            anyhow::bail!("arm name {arm:?}: expected a non-empty name without / * $ ? #");
        }
        Ok(Self { arm: arm.into() })
    }

    fn key(&self, tail: &str) -> String {
        format!("puma/{}/{tail}", self.arm)
    }

    /// Joint state, published.
    pub fn state(&self) -> String {
        self.key("state")
    }
    /// The wrist force/torque sensor, published at the state's rate when one is fitted.
    pub fn wrench(&self) -> String {
        self.key("sensors/wrench")
    }
    /// State changes and faults, published.
    pub fn events(&self) -> String {
        self.key("events")
    }
    /// One primitive task's queryable.
    pub fn task(&self, name: &str) -> String {
        self.key(&format!("task/{name}"))
    }
    /// Teleoperation stream, subscribed by the control node.
    pub fn teleop(&self) -> String {
        self.key("teleop")
    }
    /// The control node's queryable for the other nodes.
    pub fn control(&self) -> String {
        self.key("control")
    }
    /// The commanding node's heartbeat.
    pub fn heartbeat(&self) -> String {
        self.key("heartbeat")
    }
    /// Camera `name`'s detections, one message a frame.
    pub fn camera_detections(&self, name: &str) -> String {
        self.key(&format!("sensors/camera/{name}/detections"))
    }
    /// Camera `name`'s images, for viewers.
    pub fn camera_image(&self, name: &str) -> String {
        self.key(&format!("sensors/camera/{name}/image"))
    }
    /// Liveliness tokens of clients that want their tasks cancelled if they vanish.
    pub fn client(&self, id: &str) -> String {
        self.key(&format!("clients/{id}"))
    }
}
