//! The vision tasks' requests: `hand-eye`, `visual-servo` and `track`.

use puma_vision::CameraPose;
use serde::{Deserialize, Serialize};

use super::{body, finite_in, in_range};
use crate::error::TaskError;
use crate::wire::MAX_PATH_DURATION_S;

/// The camera's distance from the tag at the default goal and at the hand-eye stations (m).
pub const DEFAULT_VIEW_DISTANCE_M: f64 = 0.4;

/// A hand-eye calibration's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandEyeTask {
    /// The camera (on the flange: `hand`).
    pub camera: String,
    /// The tag looked at; default the scene's first.
    pub tag_id: Option<u16>,
    /// Stations (6 to 30; default 10).
    pub stations: usize,
    /// The camera's distance from the tag at the stations (m, 0.25 to 0.8; default 0.4).
    pub distance_m: f64,
    /// Fraction of the joint limits the moves between stations use ((0, 1]; default 0.3).
    pub speed_fraction: f64,
}

/// The goal of a visual servo.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisualGoal {
    /// The tag's desired pose in the camera frame.
    PoseCamera(CameraPose),
    /// The corners' desired pixels (in the tag's corner order); the pose they imply (through
    /// the camera's intrinsics) gives the depths and the PBVS goal.
    CornersPx([[f64; 2]; 4]),
}

/// Which law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LawName {
    /// Image-based, on the four corners.
    Ibvs,
    /// Position-based, on the tag's pose.
    Pbvs,
}

/// Which hand-eye transform the controller believes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MountChoice {
    /// The last `hand-eye` task's result for the camera, else the nominal mount.
    Calibrated,
    /// The bracket's drawing, whatever was calibrated.
    Nominal,
}

/// A visual servo's (`visual-servo`) or a tracking's (`track`) settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisualServoTask {
    /// The camera (on the flange: `hand`).
    pub camera: String,
    /// The tag servoed on; default the scene's first.
    pub tag_id: Option<u16>,
    /// The law (default IBVS).
    pub law: LawName,
    /// The goal (default the tag 0.4 m ahead, centred, square to the camera).
    pub goal: VisualGoal,
    /// Converged under this mean corner error (px, (0, 50]; default 1) ...
    pub threshold_px: f64,
    /// ... held this long (s, (0, 10]; default 0.5).
    pub settle_s: f64,
    /// `visual-servo`: give up after this long (s; default 10). `track`: stop after this long
    /// (s; default: until cancelled).
    pub time_limit_s: Option<f64>,
    /// The law's gain (1/s, (0, 10]; default 2).
    pub gain_per_s: f64,
    /// The camera's fastest linear speed (m/s, (0, 0.5]; default 0.15).
    pub max_linear_m_s: f64,
    /// Its fastest rotation (rad/s, (0, 1.5]; default 0.6).
    pub max_angular_rad_s: f64,
    /// The hand-eye transform used (default `calibrated`).
    pub mount: MountChoice,
    /// The oldest frame that may move the arm (s from its exposure, (0, 0.5]; default 0.1):
    /// older data, or none for this long, stops the arm. A camera with more latency, or a
    /// slower network, needs more.
    pub max_data_age_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HandEyeBody {
    #[serde(default)]
    camera: Option<String>,
    #[serde(default)]
    tag_id: Option<u16>,
    #[serde(default)]
    stations: Option<usize>,
    #[serde(default)]
    distance_m: Option<f64>,
    #[serde(default)]
    speed_fraction: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GoalBody {
    #[serde(default)]
    pose_camera: Option<CameraPose>,
    #[serde(default)]
    corners_px: Option<[[f64; 2]; 4]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct VisualServoBody {
    #[serde(default)]
    camera: Option<String>,
    #[serde(default)]
    tag_id: Option<u16>,
    #[serde(default)]
    law: Option<LawName>,
    #[serde(default)]
    goal: Option<GoalBody>,
    #[serde(default)]
    threshold_px: Option<f64>,
    #[serde(default)]
    settle_s: Option<f64>,
    #[serde(default)]
    timeout_s: Option<f64>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    gain_per_s: Option<f64>,
    #[serde(default)]
    max_linear_m_s: Option<f64>,
    #[serde(default)]
    max_angular_rad_s: Option<f64>,
    #[serde(default)]
    mount: Option<MountChoice>,
    #[serde(default)]
    max_data_age_s: Option<f64>,
}

fn camera_name(name: Option<String>) -> Result<String, TaskError> {
    let name = name.unwrap_or_else(|| "hand".into());
    if name.is_empty()
        || name.len() > 32
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(TaskError::invalid(
            "camera",
            format!("{name:?}: expected 1 to 32 letters, digits, - or _"),
        ));
    }
    Ok(name)
}

/// `hand-eye`'s body.
pub(super) fn parse_hand_eye(rest: serde_json::Value) -> Result<HandEyeTask, TaskError> {
    let b: HandEyeBody = body(rest)?;
    let stations = b.stations.unwrap_or(10);
    if !(6..=30).contains(&stations) {
        return Err(TaskError::invalid(
            "stations",
            format!("{stations}: expected 6 to 30"),
        ));
    }
    Ok(HandEyeTask {
        camera: camera_name(b.camera)?,
        tag_id: b.tag_id,
        stations,
        distance_m: finite_in(
            "distance_m",
            b.distance_m.unwrap_or(DEFAULT_VIEW_DISTANCE_M),
            0.25,
            0.8,
            false,
        )?,
        speed_fraction: in_range("speed_fraction", b.speed_fraction, 0.3, 0.0, 1.0)?,
    })
}

/// `visual-servo`'s (`tracking` false) or `track`'s body.
pub(super) fn parse_visual_servo(
    rest: serde_json::Value,
    tracking: bool,
) -> Result<VisualServoTask, TaskError> {
    let b: VisualServoBody = body(rest)?;
    let goal = match b.goal {
        None => VisualGoal::PoseCamera(CameraPose {
            position_m: [0.0, 0.0, DEFAULT_VIEW_DISTANCE_M],
            quaternion_xyzw: [0.0, 0.0, 0.0, 1.0],
        }),
        Some(GoalBody {
            pose_camera: Some(p),
            corners_px: None,
        }) => {
            let pose = p
                .to_pose()
                .map_err(|e| TaskError::invalid("goal.pose_camera", e.to_string()))?;
            finite_in(
                "goal.pose_camera.position_m[2]",
                pose.translation.vector.z,
                0.05,
                3.0,
                false,
            )?;
            VisualGoal::PoseCamera(p)
        }
        Some(GoalBody {
            pose_camera: None,
            corners_px: Some(c),
        }) => {
            for (k, [x, y]) in c.iter().enumerate() {
                finite_in(
                    &format!("goal.corners_px[{k}][0]"),
                    *x,
                    -1.0,
                    10_000.0,
                    false,
                )?;
                finite_in(
                    &format!("goal.corners_px[{k}][1]"),
                    *y,
                    -1.0,
                    10_000.0,
                    false,
                )?;
            }
            VisualGoal::CornersPx(c)
        }
        Some(_) => {
            return Err(TaskError::invalid(
                "goal",
                "give either pose_camera or corners_px",
            ))
        }
    };
    let time_limit_s = match (tracking, b.timeout_s, b.duration_s) {
        (false, t, None) => Some(finite_in("timeout_s", t.unwrap_or(10.0), 0.0, 120.0, true)?),
        (true, None, d) => d
            .map(|d| finite_in("duration_s", d, 0.0, MAX_PATH_DURATION_S, true))
            .transpose()?,
        (false, _, Some(_)) => {
            return Err(TaskError::invalid(
                "duration_s",
                "visual-servo ends when converged: its limit is timeout_s",
            ))
        }
        (true, Some(_), _) => {
            return Err(TaskError::invalid(
                "timeout_s",
                "track runs until cancelled or for duration_s",
            ))
        }
    };
    Ok(VisualServoTask {
        camera: camera_name(b.camera)?,
        tag_id: b.tag_id,
        law: b.law.unwrap_or(LawName::Ibvs),
        goal,
        threshold_px: in_range("threshold_px", b.threshold_px, 1.0, 0.0, 50.0)?,
        settle_s: in_range("settle_s", b.settle_s, 0.5, 0.0, 10.0)?,
        time_limit_s,
        gain_per_s: in_range("gain_per_s", b.gain_per_s, 2.0, 0.0, 10.0)?,
        max_linear_m_s: in_range("max_linear_m_s", b.max_linear_m_s, 0.15, 0.0, 0.5)?,
        max_angular_rad_s: in_range("max_angular_rad_s", b.max_angular_rad_s, 0.6, 0.0, 1.5)?,
        mount: b.mount.unwrap_or(MountChoice::Calibrated),
        max_data_age_s: in_range("max_data_age_s", b.max_data_age_s, 0.1, 0.0, 0.5)?,
    })
}

#[cfg(test)]
mod tests {
    use crate::requests::{parse_task, Task};

    fn error_of(name: &str, body: &str) -> String {
        let body = body.replacen('{', r#"{"version": 1, "#, 1);
        let e = parse_task(name, body.as_bytes()).unwrap_err();
        format!("{}: {}", e.field.unwrap_or_default(), e.message)
    }

    #[test]
    fn defaults_and_refusals() {
        let Task::VisualServo(v) = parse_task("visual-servo", br#"{"version": 1}"#)
            .unwrap()
            .task
        else {
            panic!("not a visual servo")
        };
        assert_eq!(v.camera, "hand");
        assert_eq!(v.time_limit_s, Some(10.0));
        let Task::Track(t) = parse_task("track", br#"{"version": 1, "law": "pbvs"}"#)
            .unwrap()
            .task
        else {
            panic!("not a track")
        };
        assert_eq!(t.time_limit_s, None);
        let Task::HandEye(h) = parse_task("hand-eye", br#"{"version": 1, "stations": 8}"#)
            .unwrap()
            .task
        else {
            panic!("not a hand-eye")
        };
        assert_eq!(h.stations, 8);
        for (name, body, expected) in [
            (
                "hand-eye",
                r#"{"stations": 3}"#,
                "stations: 3: expected 6 to 30",
            ),
            ("visual-servo", r#"{"law": "magic"}"#, "body"),
            (
                "visual-servo",
                r#"{"gain_per_s": 0}"#,
                "gain_per_s: 0 outside (0, 10]",
            ),
            ("visual-servo", r#"{"duration_s": 5}"#, "duration_s"),
            ("track", r#"{"timeout_s": 5}"#, "timeout_s"),
            ("visual-servo", r#"{"camera": "a b"}"#, "camera"),
            (
                "visual-servo",
                r#"{"goal": {"pose_camera": {"position_m": [0, 0, 0.01], "quaternion_xyzw": [0, 0, 0, 1]}}}"#,
                "goal.pose_camera.position_m[2]",
            ),
            (
                "visual-servo",
                r#"{"goal": {"corners_px": [[1, 2], [3, 4], [5, 6], [7, 1e9]]}}"#,
                "goal.corners_px[3][1]",
            ),
            ("visual-servo", r#"{"goal": {}}"#, "goal: give either"),
        ] {
            let e = error_of(name, body);
            assert!(e.starts_with(expected), "{name} {body}: {e}");
        }
    }
}
