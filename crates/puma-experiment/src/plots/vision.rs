//! The visual-servo scenario's figures: the corners' paths in the image plane (the classic
//! IBVS plot), the feature error against time on a log scale, the camera's commanded velocity,
//! and the hand-eye stations' residuals.

use std::path::{Path, PathBuf};

use super::{
    decimate, register_bundled_font, write_all, Figure, Line, LineStyle, Panel, JOINT_COLORS,
    KNOT_COLOR, RUN_COLORS,
};
use crate::visual::ServoSeries;

/// Writes `vs_image_plane`, `vs_feature_error`, `vs_camera_velocity` and
/// `vs_hand_eye_residuals` (PNG and SVG) into `dir`. `runs` are the scenario's series (IBVS,
/// PBVS, tracking); `image_size` the camera's (px); `residuals` each station's (mm, deg).
pub fn write_visual_servo_figures(
    dir: &Path,
    runs: &[ServoSeries],
    image_size: (usize, usize),
    threshold_px: f64,
    residuals: &[(f64, f64)],
) -> anyhow::Result<Vec<PathBuf>> {
    register_bundled_font()?;
    write_all(dir, &build(runs, image_size, threshold_px, residuals))
}

fn square(corners: &[[f64; 2]; 4]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = corners.iter().map(|c| (c[0], c[1])).collect();
    pts.push(pts[0]);
    pts
}

fn build(
    runs: &[ServoSeries],
    (width, height): (usize, usize),
    threshold_px: f64,
    residuals: &[(f64, f64)],
) -> Vec<Figure> {
    let servo_runs: Vec<&ServoSeries> = runs.iter().filter(|r| r.name != "tracking").collect();
    let mut figures = Vec::new();
    // The image plane: each corner's path, the start's square dotted, the goal's dashed. Rows
    // grow downwards, as in the image.
    let image_panels = servo_runs
        .iter()
        .map(|run| {
            let mut lines: Vec<Line> = (0..4)
                .map(|k| Line {
                    label: format!("corner {}", k + 1),
                    color: JOINT_COLORS[k % 3],
                    dash: if k == 3 {
                        LineStyle::DashDot
                    } else {
                        LineStyle::Solid
                    },
                    points: run
                        .samples
                        .iter()
                        .filter_map(|s| s.corners_px.map(|c| (c[k][0], c[k][1])))
                        .collect(),
                })
                .collect();
            if let Some(first) = run.samples.iter().find_map(|s| s.corners_px) {
                lines.push(Line {
                    label: "start".into(),
                    color: KNOT_COLOR,
                    dash: LineStyle::Dotted,
                    points: square(&first),
                });
            }
            lines.push(Line {
                label: "goal".into(),
                color: KNOT_COLOR,
                dash: LineStyle::Dashed,
                points: square(&run.goal_px),
            });
            Panel {
                caption: run.name.to_uppercase(),
                y_desc: "v (px)".into(),
                log_y: false,
                y_fixed: Some((height as f64 - 0.5, -0.5)),
                lines,
            }
        })
        .collect();
    figures.push(Figure {
        stem: "vs_image_plane".into(),
        x_desc: "u (px)".into(),
        title: "The tag's corners in the image, from the offset start to the goal".into(),
        x_range: (-0.5, width as f64 - 0.5),
        knots: Vec::new(),
        panels: image_panels,
    });
    // The feature error, log scale.
    let end = runs
        .iter()
        .filter_map(|r| r.samples.last().map(|s| s.t_s))
        .fold(1e-3f64, f64::max);
    let mut error_lines: Vec<Line> = runs
        .iter()
        .enumerate()
        .map(|(k, run)| Line {
            label: run.name.to_uppercase(),
            color: RUN_COLORS[k % RUN_COLORS.len()],
            dash: LineStyle::Solid,
            points: decimate(run.samples.iter().map(|s| (s.t_s, s.mean_error_px))),
        })
        .collect();
    error_lines.push(Line {
        label: format!("{threshold_px} px"),
        color: KNOT_COLOR,
        dash: LineStyle::Dashed,
        points: vec![(0.0, threshold_px), (end, threshold_px)],
    });
    figures.push(Figure {
        stem: "vs_feature_error".into(),
        x_desc: "time (s)".into(),
        title: "Mean corner error (detected against the goal's pixels)".into(),
        x_range: (0.0, end),
        knots: Vec::new(),
        panels: vec![Panel {
            caption: "IBVS, PBVS and tracking".into(),
            y_desc: "mean corner error (px)".into(),
            log_y: true,
            y_fixed: None,
            lines: error_lines,
        }],
    });
    // The camera's commanded velocity.
    let servo_end = servo_runs
        .iter()
        .filter_map(|r| r.samples.last().map(|s| s.t_s))
        .fold(1e-3f64, f64::max);
    let mut velocity_panels = Vec::new();
    for run in &servo_runs {
        for (part, unit, offset) in [("linear", "m/s", 0), ("angular", "rad/s", 3)] {
            velocity_panels.push(Panel {
                caption: format!("{}, {part}", run.name.to_uppercase()),
                y_desc: format!("camera {part} velocity ({unit})"),
                log_y: false,
                y_fixed: None,
                lines: ["x", "y", "z"]
                    .iter()
                    .enumerate()
                    .map(|(a, axis)| Line {
                        label: axis.to_string(),
                        color: JOINT_COLORS[a],
                        dash: LineStyle::of_joint(a),
                        points: decimate(
                            run.samples
                                .iter()
                                .map(|s| (s.t_s, s.camera_twist[offset + a])),
                        ),
                    })
                    .collect(),
            });
        }
    }
    figures.push(Figure {
        stem: "vs_camera_velocity".into(),
        x_desc: "time (s)".into(),
        title: "The camera's velocity the laws commanded (camera frame, before saturation)".into(),
        x_range: (0.0, servo_end),
        knots: Vec::new(),
        panels: velocity_panels,
    });
    // The hand-eye stations' residuals.
    let stations = residuals.len().max(1) as f64;
    let bars = |value: &dyn Fn(&(f64, f64)) -> f64| {
        residuals
            .iter()
            .enumerate()
            .flat_map(|(k, r)| {
                let x = k as f64 + 1.0;
                [(x, 0.0), (x, value(r)), (x + 0.5, value(r)), (x + 0.5, 0.0)]
            })
            .collect::<Vec<_>>()
    };
    figures.push(Figure {
        stem: "vs_hand_eye_residuals".into(),
        x_desc: "station".into(),
        title: "Hand-eye calibration: each station's distance from the tag's mean place".into(),
        x_range: (0.5, stations + 1.0),
        knots: Vec::new(),
        panels: vec![
            Panel {
                caption: "translation".into(),
                y_desc: "residual (mm)".into(),
                log_y: false,
                y_fixed: None,
                lines: vec![Line {
                    label: "translation".into(),
                    color: RUN_COLORS[0],
                    dash: LineStyle::Solid,
                    points: bars(&|r| r.0),
                }],
            },
            Panel {
                caption: "rotation".into(),
                y_desc: "residual (deg)".into(),
                log_y: false,
                y_fixed: None,
                lines: vec![Line {
                    label: "rotation".into(),
                    color: RUN_COLORS[1],
                    dash: LineStyle::Solid,
                    points: bars(&|r| r.1),
                }],
            },
        ],
    });
    figures
}
