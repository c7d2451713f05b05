//! Faults of the vision side that a simulation can inject, as the arm's faults are injected
//! into the simulated arm: a camera that freezes (its driver stuck, delivering its last frame
//! again and again, the same number and stamp), a camera that drops out (a cable pulled, its
//! node dead), and the target occluded for a while (a hand, a box in the way).
//!
//! On the command line, with the arm's faults: `--inject camera-freeze@T`, `camera-drop@T`,
//! `target-occluded@T` (for 1 s) or `target-occluded@T:D` (for `D` s), `T` and `D` in seconds of
//! the arm's clock.

use crate::scene::Interval;

/// A camera fault, from a time on (s, the arm's clock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraFault {
    /// From this time on, the camera delivers its last frame again and again (a stuck driver):
    /// the same frame number and stamp.
    Freeze {
        /// From (s).
        from_s: f64,
    },
    /// From this time on, no frame arrives (a cable pulled, a node dead).
    Drop {
        /// From (s).
        from_s: f64,
    },
}

impl CameraFault {
    /// When it starts (s).
    pub fn from_s(&self) -> f64 {
        match self {
            Self::Freeze { from_s } | Self::Drop { from_s } => *from_s,
        }
    }
}

/// A vision fault to inject.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VisionFault {
    /// Every camera of the process fails so.
    Camera(CameraFault),
    /// Every target is hidden from every camera in this interval.
    Occlusion(Interval),
}

/// How long `target-occluded@T` lasts without a duration (s).
pub const DEFAULT_OCCLUSION_S: f64 = 1.0;

/// The names [`parse_vision_fault`] knows.
pub const VISION_FAULT_NAMES: [&str; 3] = ["camera-freeze", "camera-drop", "target-occluded"];

fn seconds(what: &str, text: &str) -> Result<f64, String> {
    let t: f64 = text
        .parse()
        .map_err(|_| format!("{what} {text:?} is not a number of seconds"))?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(format!("{what} {t} must be a finite number >= 0"));
    }
    Ok(t)
}

/// Parses `camera-freeze@T`, `camera-drop@T`, `target-occluded@T` or `target-occluded@T:D`;
/// `None` when `text` names none of them (an arm fault, for the simulated arm's parser).
pub fn parse_vision_fault(text: &str) -> Option<Result<VisionFault, String>> {
    let (name, rest) = text.split_once('@').unwrap_or((text, ""));
    if !VISION_FAULT_NAMES.contains(&name) {
        return None;
    }
    let parsed = (|| {
        if rest.is_empty() {
            return Err(format!("{name} needs a time: {name}@SECONDS"));
        }
        match name {
            "camera-freeze" | "camera-drop" => {
                let from_s = seconds("time", rest)?;
                Ok(VisionFault::Camera(if name == "camera-freeze" {
                    CameraFault::Freeze { from_s }
                } else {
                    CameraFault::Drop { from_s }
                }))
            }
            _ => {
                let (at, duration) = match rest.split_once(':') {
                    Some((a, d)) => (a, seconds("duration", d)?),
                    None => (rest, DEFAULT_OCCLUSION_S),
                };
                let from_s = seconds("time", at)?;
                if duration <= 0.0 {
                    return Err(format!("duration {duration} must be above 0"));
                }
                Ok(VisionFault::Occlusion(Interval {
                    from_s,
                    until_s: from_s + duration,
                }))
            }
        }
    })();
    Some(parsed.map_err(|e| format!("--inject {text}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_three_faults_and_refuses_bad_times() {
        assert_eq!(
            parse_vision_fault("camera-freeze@2.5"),
            Some(Ok(VisionFault::Camera(CameraFault::Freeze { from_s: 2.5 })))
        );
        assert_eq!(
            parse_vision_fault("camera-drop@0"),
            Some(Ok(VisionFault::Camera(CameraFault::Drop { from_s: 0.0 })))
        );
        assert_eq!(
            parse_vision_fault("target-occluded@3:0.5"),
            Some(Ok(VisionFault::Occlusion(Interval {
                from_s: 3.0,
                until_s: 3.5
            })))
        );
        assert_eq!(
            parse_vision_fault("target-occluded@3"),
            Some(Ok(VisionFault::Occlusion(Interval {
                from_s: 3.0,
                until_s: 4.0
            })))
        );
        assert_eq!(parse_vision_fault("encoder-stuck:2@1"), None);
        for (text, expected) in [
            ("camera-drop", "needs a time"),
            ("camera-freeze@soon", "\"soon\" is not a number"),
            (
                "target-occluded@1:-2",
                "duration -2 must be a finite number >= 0",
            ),
            ("target-occluded@1:0", "must be above 0"),
            ("camera-drop@inf", "must be a finite number"),
        ] {
            let e = parse_vision_fault(text).unwrap().unwrap_err();
            assert!(e.contains(expected) && e.contains(text), "{text}: {e}");
        }
    }
}
