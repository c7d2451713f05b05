//! The Foxglove server's own conversions: events as log lines at the right level, tracking
//! figures from a state. (The server itself is checked by an independent WebSocket client in
//! `puma-cli`'s network tests.)

use foxglove::messages::log::Level;
use puma_foxglove::{event_log, TrackingMessage};
use serde_json::json;

#[test]
fn faults_are_errors_refusals_warnings_and_the_rest_information() {
    let cases = [
        (
            json!({"event": "state", "from": "moving", "to": "fault", "detail": "joint 2 speed 3.1 rad/s over 2.5"}),
            Level::Error,
            "moving -> fault: joint 2 speed 3.1 rad/s over 2.5",
        ),
        (
            json!({"event": "state", "from": "powered-off", "to": "calibrating", "detail": null}),
            Level::Info,
            "powered-off -> calibrating",
        ),
        (
            json!({"event": "rejected", "reason": "not calibrated"}),
            Level::Warning,
            "rejected: ",
        ),
        (
            json!({"event": "task-finished", "outcome": {"ok": false}}),
            Level::Warning,
            "task-finished: ",
        ),
        (
            json!({"event": "task-finished", "outcome": {"ok": true}}),
            Level::Info,
            "task-finished: ",
        ),
        (
            json!({"event": "fault-settled", "fault": {}}),
            Level::Error,
            "fault-settled: ",
        ),
    ];
    for (event, level, start) in cases {
        let log = event_log(&event, 1_700_000_000_500_000_000);
        assert_eq!(log.level, level as i32, "{event}");
        assert!(
            log.message.starts_with(start),
            "{:?} for {event}",
            log.message
        );
        assert_eq!(log.name, "openpuma");
    }
}

#[test]
fn the_tracking_error_is_desired_minus_measured() {
    let state: puma_tasks::wire::ArmState = serde_json::from_value(json!({
        "version": 1, "t_s": 2.5, "state": "moving", "fault": null, "fault_detail": null,
        "controller": "ct", "q_rad": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        "qd_rad_s": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "q_des_rad": [0.15, 0.2, 0.25, 0.4, 0.5, 0.7],
        "tau_nm": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], "ticks": 1, "commands_handled": 0,
        "rejected_commands": 0, "last_rejection": null, "log_dropped": 0,
        "motion": serde_json::to_value(puma_servo::MotionStats::default()).unwrap(),
        "published_unix_ns": 1u64,
    }))
    .unwrap();
    let t = TrackingMessage::of(&state);
    for j in 0..6 {
        assert_eq!(t.error_rad[j], state.q_des_rad[j] - state.q_rad[j]);
    }
    assert_eq!(t.tau_nm, state.tau_nm);
    assert_eq!(
        (t.state.as_str(), t.controller.as_str(), t.t_s),
        ("moving", "ct", 2.5)
    );
}
