//! What the vision tasks return: a visual servo's or a tracking's performance evaluation, and a
//! hand-eye calibration's result with its residuals.

use serde::{Deserialize, Serialize};

use crate::requests::LawName;
use puma_vision::CameraPose;

/// How a `visual-servo` or `track` went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VisionEvaluation {
    /// The camera.
    pub camera: String,
    /// The tag.
    pub tag_id: u16,
    /// The law.
    pub law: LawName,
    /// The loop's controller during the servo (the arm's tracking of the stream is part of the
    /// result: `ct-full` compensates the friction that makes the others stick and slip at
    /// these speeds).
    pub controller: String,
    /// The hand-eye transform used: `calibrated` (the last `hand-eye` task's) or `nominal`.
    pub mount: String,
    /// Why it ended: `converged`, `target-lost`, `time`, `cancelled`, `fault`, or
    /// `stream-ended` (the arm left the stream by itself: its dead-man, a limit).
    pub ended: String,
    /// Whether the mean corner error stayed under the threshold for the settle time.
    pub converged: bool,
    /// From the start to the first frame of the final stretch under the threshold (s).
    pub convergence_s: Option<f64>,
    /// From the start to the end of the servo (s, arm clock).
    pub duration_s: f64,
    /// The mean corner error in the last frame the servo acted on (px).
    pub final_corner_error_px: Option<f64>,
    /// The largest corner error in it (px).
    pub max_corner_error_px: Option<f64>,
    /// The mean corner error in a frame exposed after the arm came to rest, the stream stopped
    /// and the loop holding (px): the servo's result as the hold keeps it.
    pub rest_corner_error_px: Option<f64>,
    /// The goal's corners (px).
    pub goal_corners_px: [[f64; 2]; 4],
    /// The true camera's distance from its goal pose relative to the tag at rest (mm):
    /// from the simulator's truth, so only with a simulated camera.
    pub final_position_error_mm: Option<f64>,
    /// Its rotation from the goal (deg), likewise.
    pub final_rotation_error_deg: Option<f64>,
    /// The camera's path length (m; the measured joints through the mount used).
    pub path_length_m: f64,
    /// The fastest joint speed measured (rad/s).
    pub peak_joint_speed_rad_s: f64,
    /// Frames whose detection moved the arm.
    pub frames_used: u64,
    /// Frames without a usable detection (the tag not seen, or the frame too old).
    pub frames_dropped: u64,
    /// Mean time from a frame's exposure to its use (s, arm clock).
    pub detection_latency_s: Option<f64>,
    /// The oldest data a streamed command was computed from (s since its exposure), counting
    /// the twist re-sent between frames.
    pub max_data_age_s: f64,
    /// When the target was declared lost (s from the start).
    pub lost_at_s: Option<f64>,
    /// The age of the newest usable data then (s): at most the limit (0.1 s) plus one poll.
    pub data_age_at_loss_s: Option<f64>,
    /// How far the camera moved from that moment until the arm was at rest (m).
    pub travel_after_lost_m: Option<f64>,
    /// Tracking: RMS of the mean corner error after the first second (px).
    pub rms_lag_px: Option<f64>,
    /// Tracking: its largest (px).
    pub max_lag_px: Option<f64>,
    /// The target's speed the controller estimated at the end (m/s).
    pub target_speed_m_s: f64,
}

/// One station's residual: how far the tag's place seen from it is from the solution's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StationResidualReport {
    /// Translation (mm).
    pub translation_mm: f64,
    /// Rotation (deg).
    pub rotation_deg: f64,
}

/// What a `hand-eye` task found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandEyeReport {
    /// The camera.
    pub camera: String,
    /// The tag.
    pub tag_id: u16,
    /// The camera's frame in the flange frame (what the next visual servos use).
    pub flange_from_camera: CameraPose,
    /// The tag's frame in the base frame, as the solution places it.
    pub base_from_tag: CameraPose,
    /// Stations planned.
    pub stations_planned: usize,
    /// Stations used (the tag seen, the pose reachable).
    pub stations_used: usize,
    /// Per station used, its residual.
    pub residuals: Vec<StationResidualReport>,
    /// RMS of the residuals' translations (mm).
    pub rms_station_translation_mm: f64,
    /// RMS of their rotations (deg).
    pub rms_station_rotation_deg: f64,
    /// How far the result is from the nominal mount (mm): what the calibration changed.
    pub change_from_nominal_mm: f64,
    /// Its rotation from the nominal (deg).
    pub change_from_nominal_deg: f64,
}
