//! The control node: the servo loop on the network.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use puma_control::{AnyController, ControllerSet};
use puma_servo::{ServoRunSummary, Status, StreamVelocity};
use puma_tasks::wire::{
    check_version, ArmState, ControlEnvelope, WrenchMessage, API_VERSION, MAX_MESSAGE_BYTES,
};
use puma_tasks::{LocalArm, TaskError};
use serde::{Deserialize, Serialize};
use zenoh::Wait;

use crate::keys::Keys;

/// Fastest tool speed a teleoperation command may ask for (m/s).
pub const MAX_TELEOP_LINEAR_M_S: f64 = 0.5;
/// Fastest tool rotation a teleoperation command may ask for (rad/s).
pub const MAX_TELEOP_ANGULAR_RAD_S: f64 = 1.5;

/// Fastest joint speed a joint-jog command may ask for (rad/s); the loop caps each joint
/// further at its stream fraction of the joint's limit.
pub const MAX_TELEOP_JOINT_RAD_S: f64 = 3.0;

/// One message on `puma/<arm>/teleop`: the tool point's `twist`, or the joints' velocities
/// `joint_rad_s` (jogging joint by joint), exactly one of the two.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopCommand {
    /// [`API_VERSION`].
    pub version: Option<u32>,
    /// Tool-point velocity in base axes: vx, vy, vz (m/s), wx, wy, wz (rad/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub twist: Option<[f64; 6]>,
    /// Joint velocities (rad/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_rad_s: Option<[f64; 6]>,
}

impl TeleopCommand {
    /// A tool-point twist command.
    pub fn twist(twist: [f64; 6]) -> Self {
        Self {
            version: Some(API_VERSION),
            twist: Some(twist),
            joint_rad_s: None,
        }
    }

    /// A joint-jog command.
    pub fn joints(joint_rad_s: [f64; 6]) -> Self {
        Self {
            version: Some(API_VERSION),
            twist: None,
            joint_rad_s: Some(joint_rad_s),
        }
    }

    /// Parses and checks a teleoperation message.
    pub fn parse(payload: &[u8]) -> Result<Self, TaskError> {
        if payload.len() > 4096 {
            return Err(TaskError::invalid(
                "payload",
                format!("{} bytes; a teleop command is at most 4096", payload.len()),
            ));
        }
        let c: TeleopCommand = serde_json::from_slice(payload)
            .map_err(|e| TaskError::invalid("payload", e.to_string()))?;
        check_version(c.version)?;
        c.velocity().map(|_| c)
    }

    /// The checked velocity the loop streams: each value finite and within its limit.
    pub fn velocity(&self) -> Result<StreamVelocity, TaskError> {
        let check = |field: &str, values: &[f64; 6], max: &dyn Fn(usize) -> f64| {
            for (i, v) in values.iter().enumerate() {
                let max = max(i);
                if !v.is_finite() || v.abs() > max {
                    return Err(TaskError::invalid(
                        &format!("{field}[{i}]"),
                        format!("{v} outside [-{max}, {max}]"),
                    ));
                }
            }
            Ok(())
        };
        match (&self.twist, &self.joint_rad_s) {
            (Some(twist), None) => {
                check("twist", twist, &|i| {
                    if i < 3 {
                        MAX_TELEOP_LINEAR_M_S
                    } else {
                        MAX_TELEOP_ANGULAR_RAD_S
                    }
                })?;
                Ok(StreamVelocity::Twist(*twist))
            }
            (None, Some(qd)) => {
                check("joint_rad_s", qd, &|_| MAX_TELEOP_JOINT_RAD_S)?;
                Ok(StreamVelocity::Joint(*qd))
            }
            (Some(_), Some(_)) => Err(TaskError::invalid(
                "payload",
                "both twist and joint_rad_s: a teleop command has one of them",
            )),
            (None, None) => Err(TaskError::invalid(
                "payload",
                "neither twist nor joint_rad_s: a teleop command has one of them",
            )),
        }
    }
}

/// A running control node. Dropping it undeclares its keys; [`ControlNode::shutdown`] also
/// stops the arm and closes the log. `C` is the served loop's controller set (see
/// [`LocalArm`]): the `controller` request selects any of its names.
pub struct ControlNode<C: ControllerSet + From<AnyController> = AnyController> {
    arm: Arc<LocalArm<C>>,
    stop: Arc<AtomicBool>,
    publisher: Option<JoinHandle<()>>,
    _queryable: zenoh::query::Queryable<()>,
    _heartbeat: zenoh::pubsub::Subscriber<()>,
    _teleop: zenoh::pubsub::Subscriber<()>,
}

fn reply_json(query: &zenoh::query::Query, value: &serde_json::Value) {
    let key = query.key_expr().clone();
    if let Err(e) = query.reply(key, value.to_string()).wait() {
        eprintln!("control node: reply failed: {e}");
    }
}

fn error_json(error: &TaskError) -> serde_json::Value {
    serde_json::json!({"version": API_VERSION, "ok": false, "error": error})
}

/// Turns the differences between two statuses into events.
fn events_between(before: &Status, now: &Status) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    if before.state != now.state {
        let (fault, detail) = match now.state {
            puma_servo::ServoState::Fault { reason } => {
                (Some(reason.name()), Some(reason.to_string()))
            }
            _ => (None, None),
        };
        out.push(serde_json::json!({
            "version": API_VERSION, "t_s": now.t_s, "event": "state",
            "from": before.state.name(), "to": now.state.name(),
            "fault": fault, "detail": detail,
        }));
    }
    // The loop followed the arm to rest after a fault: what became of it.
    if let Some(record) = now.last_fault.filter(|r| r.closed()) {
        let new = before
            .last_fault
            .is_none_or(|b| !b.closed() || b.t_s != record.t_s);
        if new {
            out.push(serde_json::json!({
                "version": API_VERSION, "t_s": now.t_s, "event": "fault-settled",
                "fault": record,
            }));
        }
    }
    if now.motion.motion_id != before.motion.motion_id && now.motion.active {
        out.push(serde_json::json!({
            "version": API_VERSION, "t_s": now.t_s, "event": "motion-started",
            "motion_id": now.motion.motion_id,
        }));
    }
    if before.motion.active
        && (!now.motion.active || now.motion.motion_id != before.motion.motion_id)
    {
        out.push(serde_json::json!({
            "version": API_VERSION, "t_s": now.t_s, "event": "motion-ended",
            "motion_id": before.motion.motion_id,
            "stop_cause": now.motion.stop_cause.filter(|_| now.motion.motion_id == before.motion.motion_id),
        }));
    }
    if now.rejected_commands > before.rejected_commands {
        out.push(serde_json::json!({
            "version": API_VERSION, "t_s": now.t_s, "event": "rejected",
            "reason": now.last_rejection.as_ref().map(puma_tasks::wire::rejection_text),
        }));
    }
    if now.log_dropped > before.log_dropped {
        out.push(serde_json::json!({
            "version": API_VERSION, "t_s": now.t_s, "event": "log-dropped",
            "dropped": now.log_dropped,
        }));
    }
    out
}

impl<C: ControllerSet + From<AnyController>> ControlNode<C> {
    /// Serves `arm` on `session`: state at `state_rate_hz` (1 to 1000 Hz), events, the control
    /// queryable, teleoperation and the heartbeat.
    pub fn start(
        session: &zenoh::Session,
        keys: &Keys,
        arm: Arc<LocalArm<C>>,
        state_rate_hz: f64,
    ) -> anyhow::Result<Self> {
        if !(1.0..=1000.0).contains(&state_rate_hz) {
            anyhow::bail!("state rate {state_rate_hz} Hz: expected 1 to 1000 Hz");
        }
        let state_pub = session
            .declare_publisher(keys.state())
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.state()))?;
        let events_pub = session
            .declare_publisher(keys.events())
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.events()))?;
        let events_pub = Arc::new(events_pub);
        let wrench_pub = session
            .declare_publisher(keys.wrench())
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.wrench()))?;
        let stop = Arc::new(AtomicBool::new(false));

        // State and events: the status is read every millisecond (so that no transition is
        // missed), the state published every `1/state_rate_hz`.
        let publisher = {
            let arm = arm.clone();
            let stop = stop.clone();
            let events_pub = events_pub.clone();
            let every = (1000.0 / state_rate_hz).round().max(1.0) as u64;
            std::thread::Builder::new()
                .name("puma-state".into())
                .spawn(move || {
                    let period = Duration::from_millis(1);
                    let start = Instant::now();
                    let mut last = arm.status();
                    let mut n: u64 = 0;
                    while !stop.load(Ordering::Acquire) {
                        let now = arm.status();
                        for e in events_between(&last, &now) {
                            let _ = events_pub.put(e.to_string()).wait();
                        }
                        if n.is_multiple_of(every) {
                            let state = ArmState::from_status(&now);
                            if let Ok(text) = serde_json::to_string(&state) {
                                let _ = state_pub.put(text).wait();
                            }
                            if let Some(wrench) = WrenchMessage::from_status(&now) {
                                if let Ok(text) = serde_json::to_string(&wrench) {
                                    let _ = wrench_pub.put(text).wait();
                                }
                            }
                        }
                        last = now;
                        n += 1;
                        let next = start + period * (n as u32);
                        let now_i = Instant::now();
                        if next > now_i {
                            std::thread::sleep(next - now_i);
                        }
                    }
                })?
        };

        let queryable = {
            let arm = arm.clone();
            session
                .declare_queryable(keys.control())
                .callback(move |query| {
                    let payload = query
                        .payload()
                        .map(|p| p.to_bytes().into_owned())
                        .unwrap_or_default();
                    let request = if payload.len() > MAX_MESSAGE_BYTES {
                        Err(TaskError::invalid(
                            "payload",
                            format!("{} bytes; at most {MAX_MESSAGE_BYTES}", payload.len()),
                        ))
                    } else {
                        serde_json::from_slice::<ControlEnvelope>(&payload)
                            .map_err(|e| TaskError::invalid("payload", e.to_string()))
                            .and_then(|env| check_version(env.version).map(|_| env.request))
                    };
                    let request = match request {
                        Ok(r) => r,
                        Err(e) => return reply_json(&query, &error_json(&e)),
                    };
                    let slow = matches!(request, puma_tasks::wire::ControlRequest::Calibrate);
                    let arm = arm.clone();
                    let answer = move |query: zenoh::query::Query| match arm.request(&request) {
                        Ok(ack) => reply_json(
                            &query,
                            &serde_json::json!({"version": API_VERSION, "ok": true, "ack": ack}),
                        ),
                        Err(e) => reply_json(&query, &error_json(&e)),
                    };
                    if slow {
                        // Calibration takes seconds: not on Zenoh's callback thread.
                        std::thread::spawn(move || answer(query));
                    } else {
                        answer(query);
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.control()))?
        };

        let heartbeat = {
            let beat = arm.heartbeat();
            session
                .declare_subscriber(keys.heartbeat())
                .callback(move |_sample| beat.beat())
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.heartbeat()))?
        };

        let teleop = {
            let arm = arm.clone();
            let events_pub = events_pub.clone();
            session
                .declare_subscriber(keys.teleop())
                .callback(move |sample| {
                    let payload = sample.payload().to_bytes();
                    let result = TeleopCommand::parse(&payload)
                        .and_then(|c| c.velocity())
                        .and_then(|v| arm.stream_velocity(v));
                    if let Err(e) = result {
                        let event = serde_json::json!({
                            "version": API_VERSION, "event": "teleop-refused", "error": e,
                        });
                        let _ = events_pub.put(event.to_string()).wait();
                    }
                })
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring {}: {e}", keys.teleop()))?
        };

        Ok(Self {
            arm,
            stop,
            publisher: Some(publisher),
            _queryable: queryable,
            _heartbeat: heartbeat,
            _teleop: teleop,
        })
    }

    /// The arm this node serves.
    pub fn arm(&self) -> &Arc<LocalArm<C>> {
        &self.arm
    }

    /// Stops publishing, brings the arm to a controlled stop, switches it off and closes the
    /// log; returns the loop's summary (log records written and dropped, timing).
    pub fn shutdown(mut self) -> anyhow::Result<Option<ServoRunSummary>> {
        self.stop.store(true, Ordering::Release);
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
        Ok(self.arm.shutdown()?)
    }
}

impl<C: ControllerSet + From<AnyController>> Drop for ControlNode<C> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use puma_control::AnyController;
    use puma_hw::IoConfig;
    use puma_servo::{ServoConfig, ServoLoop};
    use puma_sim::{SimOptions, SimulatedArm};

    #[test]
    fn a_teleop_command_is_a_twist_or_joint_velocities_each_checked() {
        let twist = TeleopCommand::parse(br#"{"version": 1, "twist": [0.1, 0, 0, 0, 0, 0.2]}"#);
        assert_eq!(
            twist.unwrap().velocity().unwrap(),
            StreamVelocity::Twist([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
        );
        let joints =
            TeleopCommand::parse(br#"{"version": 1, "joint_rad_s": [0, -0.5, 0, 0, 0, 0]}"#);
        assert_eq!(
            joints.unwrap().velocity().unwrap(),
            StreamVelocity::Joint([0.0, -0.5, 0.0, 0.0, 0.0, 0.0])
        );
        let refused = |body: &str| {
            TeleopCommand::parse(body.as_bytes())
                .unwrap_err()
                .to_string()
        };
        let e = refused(r#"{"version": 1, "joint_rad_s": [0, 0, 3.5, 0, 0, 0]}"#);
        assert!(
            e.contains("joint_rad_s[2]") && e.contains("3.5 outside [-3, 3]"),
            "{e}"
        );
        let e = refused(r#"{"version": 1, "twist": [0.6, 0, 0, 0, 0, 0]}"#);
        assert!(
            e.contains("twist[0]") && e.contains("0.6 outside [-0.5, 0.5]"),
            "{e}"
        );
        let e = refused(r#"{"version": 1}"#);
        assert!(e.contains("neither twist nor joint_rad_s"), "{e}");
        let e = refused(r#"{"version": 1, "twist": [0,0,0,0,0,0], "joint_rad_s": [0,0,0,0,0,0]}"#);
        assert!(e.contains("both twist and joint_rad_s"), "{e}");
        // The wire form of the constructors round-trips.
        let text = serde_json::to_string(&TeleopCommand::joints([0.0, 0.1, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(
            text.unwrap(),
            r#"{"version":1,"joint_rad_s":[0.0,0.1,0.0,0.0,0.0,0.0]}"#
        );
    }

    /// A fault's record is published once, when the loop has followed the arm to rest.
    #[test]
    fn a_fault_settled_event_carries_the_record_once_the_arm_is_at_rest() {
        let arm = SimulatedArm::new(SimOptions {
            faults: vec!["power-loss@3.0".parse().unwrap()],
            ..SimOptions::default()
        });
        let mut s = ServoLoop::new(
            arm,
            puma_model::Model::puma560(),
            &IoConfig::puma560(),
            AnyController::by_name("pd-gravity").unwrap(),
            ServoConfig::default(),
        )
        .unwrap();
        s.calibrate(Default::default()).unwrap();
        let mut settled = Vec::new();
        let mut before = s.status();
        for _ in 0..3000 {
            s.run_ticks(1);
            let now = s.status();
            for e in events_between(&before, &now) {
                if e["event"] == "fault-settled" {
                    settled.push(e);
                }
            }
            before = now;
        }
        assert_eq!(settled.len(), 1, "{settled:?}");
        let fault = &settled[0]["fault"];
        assert_eq!(fault["reason"]["reason"], "arm-power-lost");
        assert_eq!(fault["at_rest"], true);
        assert_eq!(fault["stopping_time_s"].as_array().unwrap().len(), 6);
    }
}
