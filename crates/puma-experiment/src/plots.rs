//! The experiment's figures: the paper's Figures 5-9 (desired trajectory; tracking error and
//! applied torque of the PD and the computed-torque controller, joints 1-3 and 4-6 in separate
//! panels, joints 1 and 4 solid, 2 and 5 dash-dot, 3 and 6 dashed, as the paper), the same pair
//! for every other controller run, and two overlays comparing the controllers.
//!
//! Every figure is written as PNG (1200 x 900) and SVG. Text is drawn with the DejaVu Sans font
//! embedded in the binary (`assets/DejaVuSans.ttf`, Bitstream Vera licence, see
//! `assets/LICENSE-DejaVu.txt`) through plotters' `ab_glyph` font backend, so nothing depends
//! on the fonts installed on the machine. Lines are decimated (min/max per bucket, so peaks are
//! kept) to at most [`MAX_POINTS`] points per series; dash patterns are laid out in pixels.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::Context as _;
use plotters::coord::Shift;
use plotters::prelude::*;
use puma_traj::knots::Interpolation;

mod history;
mod learn;
mod vision;
pub use history::{five_numbers, write_history_figure, PerformanceGroup};
pub use learn::{write_learn_figures, LearnSeries};
pub use vision::write_visual_servo_figures;

/// One controller's run of the experiment, sampled every servo tick; time from the start of
/// the trajectory (s), angles in rad, torques in N m.
pub struct Series {
    /// Time of each sample from the start of the trajectory (s).
    pub t_s: Vec<f64>,
    /// Desired joint angles per sample (rad).
    pub q_des: Vec<[f64; 6]>,
    /// Measured joint angles per sample (rad).
    pub q: Vec<[f64; 6]>,
    /// Commanded joint torques per sample (N m).
    pub tau: Vec<[f64; 6]>,
}

/// One controller's run, as the figures draw it.
pub struct Run {
    /// The controller's name: "pd", "ct", "pd-gravity", "ct-full", "ct-observer",
    /// "ct-integral", or a lab controller's.
    pub controller: String,
    /// Its samples.
    pub series: Series,
}

/// Figure size in pixels (PNG and SVG).
const SIZE: (u32, u32) = (1200, 900);
/// At most this many points are drawn per line.
pub const MAX_POINTS: usize = 2000;

const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Joint colours (1/4, 2/5, 3/6); the line styles carry the paper's distinction.
const JOINT_COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];
/// Controller colours of the overlays, in run order.
const RUN_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];
const KNOT_COLOR: RGBColor = RGBColor(90, 90, 90);
/// Window of the moving RMS in `overlay_torque` (s).
const TORQUE_RMS_WINDOW_S: f64 = 0.1;

/// Writes every figure as PNG (1200x900) and SVG into `dir` (created if missing); returns the
/// paths written, PNG then SVG for each figure.
///
/// Figures: `fig5_desired` (desired angles of the first run, knot times dotted),
/// `fig6_pd_error`, `fig7_pd_torque` (run "pd"), `fig8_ct_error`, `fig9_ct_torque` (run "ct"),
/// `fig_X_error`, `fig_X_torque` for every other controller X, `overlay_error` (norm of the
/// tracking error over joints 1-3 and over 4-6, log scale) and `overlay_torque` (RMS torque over
/// joints 1-3 and over 4-6, and over a moving 0.1 s window). A missing "pd" or "ct" run skips its paper figures; no runs write
/// nothing.
pub fn write_figures(
    dir: &Path,
    runs: &[Run],
    knot_times_s: &[f64],
    interpolation: Interpolation,
) -> anyhow::Result<Vec<PathBuf>> {
    register_bundled_font()?;
    let figures = build_figures(runs, knot_times_s, interpolation);
    write_all(dir, &figures)
}

/// Writes only the desired joint trajectory (`fig5_desired`, as PNG and SVG) of `series`, for
/// `puma plan`.
pub fn write_desired_figure(
    dir: &Path,
    series: &Series,
    knot_times_s: &[f64],
    interpolation: Interpolation,
) -> anyhow::Result<Vec<PathBuf>> {
    register_bundled_font()?;
    let knots: Vec<f64> = knot_times_s
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .collect();
    let figure = joint_figure(
        "fig5_desired".into(),
        desired_title(interpolation, None),
        series,
        &knots,
        "desired angle (deg)",
        |s, i, j| s.q_des[i][j].to_degrees(),
    );
    write_all(dir, &[figure])
}

fn write_all(dir: &Path, figures: &[Figure]) -> anyhow::Result<Vec<PathBuf>> {
    if figures.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating the figure directory {}", dir.display()))?;
    let mut written = Vec::with_capacity(2 * figures.len());
    for fig in figures {
        let png = dir.join(format!("{}.png", fig.stem));
        {
            let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
            render(&root, fig, true)
                .and_then(|()| root.present())
                .map_err(|e| anyhow::anyhow!("drawing {}: {e}", png.display()))?;
        }
        written.push(png);
        let svg = dir.join(format!("{}.svg", fig.stem));
        {
            let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
            render(&root, fig, false)
                .and_then(|()| root.present())
                .map_err(|e| anyhow::anyhow!("drawing {}: {e}", svg.display()))?;
        }
        written.push(svg);
    }
    Ok(written)
}

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once per process).
fn register_bundled_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    anyhow::ensure!(ok, "the embedded DejaVu Sans font could not be loaded");
    Ok(())
}

/// One run of the force scenario, sampled every servo tick from the approach's start; NaN
/// where a quantity does not apply (the set-point outside force control, the tangential
/// error outside the slide).
#[derive(Debug, Clone, Default)]
pub struct ForceSeries {
    /// `"<controller>, <surface>"`, e.g. `"hybrid, pad"`.
    pub label: String,
    /// Time from the approach's start (s).
    pub t_s: Vec<f64>,
    /// Normal force the tool applies on the surface (N).
    pub normal_n: Vec<f64>,
    /// The force set-point while force-controlled (N).
    pub set_point_n: Vec<f64>,
    /// The tool point's error in the motion directions during the slide (mm).
    pub tangential_error_mm: Vec<f64>,
    /// Commanded joint torques (N m).
    pub tau: Vec<[f64; 6]>,
}

/// Writes the force scenario's figures as PNG and SVG into `dir`: `force_normal` (normal force
/// against time, one panel per surface, the set-point dashed), `force_tangential_error` (the
/// tool point's error in the motion directions during the slide) and `force_torque_X` (joint
/// torques of run X). Runs are grouped into panels by the surface named after the comma in
/// their label.
pub fn write_force_figures(
    dir: &Path,
    runs: &[ForceSeries],
    set_point_n: f64,
) -> anyhow::Result<Vec<PathBuf>> {
    register_bundled_font()?;
    write_all(dir, &build_force_figures(runs, set_point_n))
}

fn build_force_figures(runs: &[ForceSeries], set_point_n: f64) -> Vec<Figure> {
    if runs.is_empty() {
        return Vec::new();
    }
    let surface_of = |r: &ForceSeries| r.label.split(", ").nth(1).unwrap_or("").to_string();
    let mut surfaces: Vec<String> = Vec::new();
    for r in runs {
        let s = surface_of(r);
        if !surfaces.contains(&s) {
            surfaces.push(s);
        }
    }
    let end = runs
        .iter()
        .filter_map(|r| r.t_s.last().copied())
        .fold(0.0f64, f64::max)
        .max(1e-3);
    let panels =
        |y_desc: &str, value: &dyn Fn(&ForceSeries, usize) -> f64, with_set_point: bool| {
            surfaces
                .iter()
                .map(|surface| {
                    let mut lines: Vec<Line> = runs
                        .iter()
                        .enumerate()
                        .filter(|(_, r)| surface_of(r) == *surface)
                        .map(|(k, r)| Line {
                            label: r.label.clone(),
                            color: RUN_COLORS[k % RUN_COLORS.len()],
                            dash: LineStyle::Solid,
                            points: decimate((0..r.t_s.len()).map(|i| (r.t_s[i], value(r, i)))),
                        })
                        .collect();
                    if with_set_point {
                        if let Some(r) = runs.iter().find(|r| surface_of(r) == *surface) {
                            lines.push(Line {
                                label: format!("set-point {set_point_n} N"),
                                color: KNOT_COLOR,
                                dash: LineStyle::Dashed,
                                points: decimate(
                                    (0..r.t_s.len()).map(|i| (r.t_s[i], r.set_point_n[i])),
                                ),
                            });
                        }
                    }
                    Panel {
                        caption: surface.clone(),
                        y_desc: y_desc.into(),
                        log_y: false,
                        y_fixed: None,
                        lines,
                    }
                })
                .collect::<Vec<_>>()
        };
    let mut figures = vec![
        Figure {
            stem: "force_normal".into(),
            x_desc: "time (s)".into(),
            title: "Normal force: guarded approach, press, slide, hold, retract".into(),
            x_range: (0.0, end),
            knots: Vec::new(),
            panels: panels("normal force (N)", &|r, i| r.normal_n[i], true),
        },
        Figure {
            stem: "force_tangential_error".into(),
            x_desc: "time (s)".into(),
            title: "Tool point error in the motion directions during the slide".into(),
            x_range: (0.0, end),
            knots: Vec::new(),
            panels: panels("error (mm)", &|r, i| r.tangential_error_mm[i], false),
        },
    ];
    for r in runs {
        figures.push(Figure {
            stem: format!("force_torque_{}", sanitize(&r.label.replace(", ", "_"))),
            x_desc: "time (s)".into(),
            title: format!("Joint torques, {}", r.label),
            x_range: (0.0, end),
            knots: Vec::new(),
            panels: [0usize, 3]
                .iter()
                .map(|&j0| Panel {
                    caption: format!("joints {}-{}", j0 + 1, j0 + 3),
                    y_desc: "torque (N m)".into(),
                    log_y: false,
                    y_fixed: None,
                    lines: (j0..j0 + 3)
                        .map(|j| Line {
                            label: format!("joint {}", j + 1),
                            color: JOINT_COLORS[j % 3],
                            dash: LineStyle::of_joint(j),
                            points: decimate((0..r.t_s.len()).map(|i| (r.t_s[i], r.tau[i][j]))),
                        })
                        .collect(),
                })
                .collect(),
        });
    }
    figures
}

// ---------------------------------------------------------------------------------------------
// Figure descriptions (data only, decimated), rendered to both backends.

#[derive(Clone, Copy, PartialEq, Debug)]
enum LineStyle {
    Solid,
    DashDot,
    Dashed,
    Dotted,
}

impl LineStyle {
    /// On/off lengths in pixels, starting with "on"; empty = solid.
    fn pattern(self) -> &'static [f64] {
        match self {
            LineStyle::Solid => &[],
            LineStyle::DashDot => &[14.0, 5.0, 3.0, 5.0],
            LineStyle::Dashed => &[10.0, 6.0],
            LineStyle::Dotted => &[2.0, 5.0],
        }
    }

    /// The paper's styles: joints 1, 4 solid; 2, 5 dash-dot; 3, 6 dashed.
    fn of_joint(j: usize) -> LineStyle {
        match j % 3 {
            0 => LineStyle::Solid,
            1 => LineStyle::DashDot,
            _ => LineStyle::Dashed,
        }
    }
}

struct Line {
    label: String,
    color: RGBColor,
    dash: LineStyle,
    /// (t, value); finite values only.
    points: Vec<(f64, f64)>,
}

struct Panel {
    caption: String,
    y_desc: String,
    log_y: bool,
    /// A fixed y range (bottom, top), which may run downwards (an image's rows); else the data's.
    y_fixed: Option<(f64, f64)>,
    lines: Vec<Line>,
}

struct Figure {
    stem: String,
    /// The x axis's description (time for every figure but the image plane's).
    x_desc: String,
    title: String,
    x_range: (f64, f64),
    knots: Vec<f64>,
    panels: Vec<Panel>,
}

/// The title of Fig. 5, from the knot file's interpolation, and the run it shows if any.
pub fn desired_title(interpolation: Interpolation, run: Option<&str>) -> String {
    let how = match interpolation {
        Interpolation::Cubic => "cubic through the knots",
        Interpolation::Quintic => "quintic through the knots",
        Interpolation::CartesianLine => "straight lines between the knots (cartesian-line)",
    };
    match run {
        Some(r) => format!("Fig. 5 - Desired joint trajectory ({how}; run {r})"),
        None => format!("Fig. 5 - Desired joint trajectory ({how})"),
    }
}

fn build_figures(runs: &[Run], knot_times_s: &[f64], interpolation: Interpolation) -> Vec<Figure> {
    let Some(first) = runs.first() else {
        return Vec::new();
    };
    let knots: Vec<f64> = knot_times_s
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .collect();
    let mut figures = Vec::new();

    figures.push(joint_figure(
        "fig5_desired".into(),
        desired_title(interpolation, Some(&first.controller)),
        &first.series,
        &knots,
        "desired angle (deg)",
        |s, i, j| s.q_des[i][j].to_degrees(),
    ));

    let paper = [
        ("pd", 6, "PD controller (paper Table 1 gains)"),
        (
            "ct",
            8,
            "computed torque (paper: g + diag M, a1 = 400, a2 = 20)",
        ),
    ];
    for (name, fig_no, what) in paper {
        if let Some(run) = runs.iter().find(|r| r.controller == name) {
            figures.extend(error_torque_pair(
                run,
                &knots,
                (
                    format!("fig{fig_no}_{name}_error"),
                    format!("fig{}_{name}_torque", fig_no + 1),
                ),
                (
                    format!("Fig. {fig_no} - Tracking error, {what}"),
                    format!("Fig. {} - Applied torque, {what}", fig_no + 1),
                ),
            ));
        }
    }

    let mut used_stems: Vec<String> = Vec::new();
    for run in runs
        .iter()
        .filter(|r| r.controller != "pd" && r.controller != "ct")
    {
        let mut stem = sanitize(&run.controller);
        let mut n = 2;
        while used_stems.contains(&stem) {
            stem = format!("{}_{n}", sanitize(&run.controller));
            n += 1;
        }
        used_stems.push(stem.clone());
        let what = describe(&run.controller);
        figures.extend(error_torque_pair(
            run,
            &knots,
            (format!("fig_{stem}_error"), format!("fig_{stem}_torque")),
            (
                format!("Tracking error, {what}"),
                format!("Applied torque, {what}"),
            ),
        ));
    }

    figures.push(overlay(
        runs,
        &knots,
        "overlay_error".into(),
        "Tracking-error norm |q_des - q| per controller (log scale)".into(),
        "|q_des - q| (deg)",
        true,
        None,
        |s, i, js| {
            js.clone()
                .map(|j| (s.q_des[i][j] - s.q[i][j]).to_degrees().powi(2))
                .sum::<f64>()
                .sqrt()
        },
    ));
    figures.push(overlay(
        runs,
        &knots,
        "overlay_torque".into(),
        format!(
            "RMS applied torque per controller (over the joints and a {:.1} s window)",
            TORQUE_RMS_WINDOW_S
        ),
        "RMS torque (N m)",
        false,
        Some(TORQUE_RMS_WINDOW_S),
        |s, i, js| {
            let n = js.len() as f64;
            js.clone().map(|j| s.tau[i][j].powi(2)).sum::<f64>() / n
        },
    ));
    figures
}

fn describe(controller: &str) -> String {
    let what = match controller {
        "pd" => "PD (paper Table 1 gains)",
        "ct" => "computed torque (paper: g + diag M)",
        "pd-gravity" => "PD with gravity compensation",
        "ct-full" => "full computed torque with friction feed-forward",
        "ct-observer" => "full computed torque with disturbance observer",
        "ct-integral" => "full computed torque with integral action",
        _ => return format!("controller {controller}"),
    };
    format!("{controller}: {what}")
}

fn sanitize(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "unnamed".into()
    } else {
        s
    }
}

/// Number of samples usable in every vector of the series.
fn sample_count(s: &Series) -> usize {
    s.t_s
        .len()
        .min(s.q_des.len())
        .min(s.q.len())
        .min(s.tau.len())
}

fn time_range(runs: &[&Series], knots: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in runs {
        for &t in &s.t_s[..sample_count(s)] {
            if t.is_finite() {
                lo = lo.min(t);
                hi = hi.max(t);
            }
        }
    }
    for &t in knots {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    (lo, hi)
}

/// A two-panel figure (joints 1-3, 4-6) of one per-joint quantity of one run.
fn joint_figure(
    stem: String,
    title: String,
    s: &Series,
    knots: &[f64],
    y_desc: &str,
    value: impl Fn(&Series, usize, usize) -> f64,
) -> Figure {
    let n = sample_count(s);
    let panels = [0usize, 3]
        .iter()
        .map(|&j0| Panel {
            caption: format!("joints {}-{}", j0 + 1, j0 + 3),
            y_desc: y_desc.into(),
            log_y: false,
            y_fixed: None,
            lines: (j0..j0 + 3)
                .map(|j| Line {
                    label: format!("joint {}", j + 1),
                    color: JOINT_COLORS[j % 3],
                    dash: LineStyle::of_joint(j),
                    points: decimate((0..n).map(|i| (s.t_s[i], value(s, i, j)))),
                })
                .collect(),
        })
        .collect();
    Figure {
        stem,
        x_desc: "time (s)".into(),
        title,
        x_range: time_range(&[s], knots),
        knots: knots.to_vec(),
        panels,
    }
}

fn error_torque_pair(
    run: &Run,
    knots: &[f64],
    stems: (String, String),
    titles: (String, String),
) -> [Figure; 2] {
    [
        joint_figure(
            stems.0,
            titles.0,
            &run.series,
            knots,
            "tracking error q_des - q (deg)",
            |s, i, j| (s.q_des[i][j] - s.q[i][j]).to_degrees(),
        ),
        joint_figure(
            stems.1,
            titles.1,
            &run.series,
            knots,
            "applied torque (N m)",
            |s, i, j| s.tau[i][j],
        ),
    ]
}

/// A two-panel figure (joints 1-3, 4-6) of one per-sample scalar over a joint group, one line
/// per run. With `rms_window_s`, `value` is a mean square and the line is the root of its
/// centred moving mean over that window.
#[allow(clippy::too_many_arguments)]
fn overlay(
    runs: &[Run],
    knots: &[f64],
    stem: String,
    title: String,
    y_desc: &str,
    log_y: bool,
    rms_window_s: Option<f64>,
    value: impl Fn(&Series, usize, std::ops::Range<usize>) -> f64,
) -> Figure {
    let panels = [0usize, 3]
        .iter()
        .map(|&j0| Panel {
            caption: format!("joints {}-{}", j0 + 1, j0 + 3),
            y_desc: y_desc.into(),
            log_y,
            y_fixed: None,
            lines: runs
                .iter()
                .enumerate()
                .map(|(k, run)| {
                    let s = &run.series;
                    let n = sample_count(s);
                    let mut v: Vec<f64> = (0..n).map(|i| value(s, i, j0..j0 + 3)).collect();
                    if let Some(w) = rms_window_s {
                        v = moving_mean(&s.t_s[..n], &v, w);
                        v.iter_mut().for_each(|x| *x = x.sqrt());
                    }
                    Line {
                        label: run.controller.clone(),
                        color: RUN_COLORS[k % RUN_COLORS.len()],
                        dash: LineStyle::Solid,
                        points: decimate(s.t_s[..n].iter().copied().zip(v)),
                    }
                })
                .collect(),
        })
        .collect();
    let series: Vec<&Series> = runs.iter().map(|r| &r.series).collect();
    Figure {
        stem,
        x_desc: "time (s)".into(),
        title,
        x_range: time_range(&series, knots),
        knots: knots.to_vec(),
        panels,
    }
}

/// Centred moving mean of `v` over `[t - w/2, t + w/2]` (finite values only; NaN where none).
fn moving_mean(t: &[f64], v: &[f64], w: f64) -> Vec<f64> {
    let n = t.len().min(v.len());
    let mut sum = vec![0.0; n + 1];
    let mut cnt = vec![0usize; n + 1];
    for i in 0..n {
        let ok = v[i].is_finite() && t[i].is_finite();
        sum[i + 1] = sum[i] + if ok { v[i] } else { 0.0 };
        cnt[i + 1] = cnt[i] + usize::from(ok);
    }
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        // Times are non-decreasing in a servo log; the window indices only move forward.
        while lo < i && t[lo] < t[i] - 0.5 * w {
            lo += 1;
        }
        hi = hi.max(i);
        while hi + 1 < n && t[hi + 1] <= t[i] + 0.5 * w {
            hi += 1;
        }
        let c = cnt[hi + 1] - cnt[lo];
        out.push(if c == 0 {
            f64::NAN
        } else {
            (sum[hi + 1] - sum[lo]) / c as f64
        });
    }
    out
}

/// Drops non-finite points and, above [`MAX_POINTS`], keeps the minimum and the maximum of
/// each of `MAX_POINTS / 2` equal buckets (in time order), so no peak is lost.
fn decimate(points: impl Iterator<Item = (f64, f64)>) -> Vec<(f64, f64)> {
    let pts: Vec<(f64, f64)> = points
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .collect();
    let n = pts.len();
    if n <= MAX_POINTS {
        return pts;
    }
    let buckets = MAX_POINTS / 2;
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for b in 0..buckets {
        let (i0, i1) = (b * n / buckets, (b + 1) * n / buckets);
        if i0 >= i1 {
            continue;
        }
        let (mut imin, mut imax) = (i0, i0);
        for i in i0..i1 {
            if pts[i].1 < pts[imin].1 {
                imin = i;
            }
            if pts[i].1 > pts[imax].1 {
                imax = i;
            }
        }
        let (a, b) = (imin.min(imax), imin.max(imax));
        out.push(pts[a]);
        if b != a {
            out.push(pts[b]);
        }
    }
    if out.last() != pts.last() {
        out.push(pts[n - 1]);
    }
    out
}

/// The y range of a panel: data with 5 % margins; log panels whole decades from the smallest
/// positive value (but at most 6 decades below the largest).
fn y_range(panel: &Panel) -> (f64, f64) {
    let values = panel
        .lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1));
    if panel.log_y {
        let hi = values.clone().fold(f64::NEG_INFINITY, f64::max);
        if hi.is_nan() || hi <= 0.0 {
            return (1e-3, 1.0);
        }
        let lo = values
            .filter(|v| *v > 0.0)
            .fold(f64::INFINITY, f64::min)
            .max(hi * 1e-6);
        // Whole decades, so both ends carry a label.
        // (A hair wider, so rounding does not drop the end labels.)
        let lo = 10f64.powf(lo.log10().floor()) * 0.999;
        let hi = 10f64.powf((hi * 1.05).log10().ceil()) * 1.001;
        return (lo, hi);
    }
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span < 1e-9 * (1.0 + lo.abs().max(hi.abs())) {
        let pad = (0.1 * lo.abs()).max(1e-3);
        return (lo - pad, hi + pad);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

// ---------------------------------------------------------------------------------------------
// Rendering (any plotters backend).

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

const LEGEND_FONT: u32 = 18;
const LEGEND_SAMPLE_PX: i32 = 48;

/// `bitmap`: draw lines segment by segment (plotters fills a wide polyline as one polygon,
/// which a noisy signal turns into spikes); SVG keeps polylines.
fn render<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    bitmap: bool,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    // The title, shrunk until it fits.
    let (w, _) = root.dim_in_pixel();
    let mut title_size = 28u32;
    while title_size > 14 {
        let (tw, _) =
            root.estimate_text_size(&fig.title, &(FONT, title_size).into_text_style(root))?;
        if tw + 40 <= w {
            break;
        }
        title_size -= 1;
    }
    let body = root
        .margin(6, 0, 0, 0)
        .titled(&fig.title, (FONT, title_size))?;

    // One legend column for the whole figure, wide enough for the longest label.
    let legend_style: TextStyle = (FONT, LEGEND_FONT).into_font().color(&BLACK);
    let mut label_w = 0;
    for line in fig.panels.iter().flat_map(|p| &p.lines) {
        label_w = label_w.max(root.estimate_text_size(&line.label, &legend_style)?.0);
    }
    let legend_w = (label_w as i32 + LEGEND_SAMPLE_PX + 44).max(150);

    let rows = body.split_evenly((fig.panels.len().max(1), 1));
    for (panel, area) in fig.panels.iter().zip(rows) {
        let (aw, _) = area.dim_in_pixel();
        let (plot_area, legend_area) = area.split_horizontally(aw as i32 - legend_w);
        let y = panel.y_fixed.unwrap_or_else(|| y_range(panel));
        let mut builder = ChartBuilder::on(&plot_area);
        builder
            .caption(&panel.caption, (FONT, 20))
            .margin(8)
            .margin_right(4)
            .x_label_area_size(48)
            .y_label_area_size(86);
        let x = fig.x_range;
        let plot_top;
        if panel.log_y {
            let mut chart = builder.build_cartesian_2d(x.0..x.1, (y.0..y.1).log_scale())?;
            chart
                .configure_mesh()
                .x_desc(fig.x_desc.as_str())
                .y_desc(panel.y_desc.as_str())
                .label_style((FONT, 16))
                .axis_desc_style((FONT, 18))
                .bold_line_style(RGBColor(205, 205, 205))
                .light_line_style(RGBColor(238, 238, 238))
                .x_labels(14)
                .y_labels(10)
                .x_label_formatter(&|v| format_label(*v))
                .y_label_formatter(&|v| format_log_label(*v))
                .draw()?;
            plot_top = chart.plotting_area().get_pixel_range().1.start;
            draw_panel_lines(chart.plotting_area(), fig, panel, y, bitmap)?;
        } else {
            let mut chart = builder.build_cartesian_2d(x.0..x.1, y.0..y.1)?;
            chart
                .configure_mesh()
                .x_desc(fig.x_desc.as_str())
                .y_desc(panel.y_desc.as_str())
                .label_style((FONT, 16))
                .axis_desc_style((FONT, 18))
                .bold_line_style(RGBColor(205, 205, 205))
                .light_line_style(RGBColor(238, 238, 238))
                .x_labels(14)
                .y_labels(9)
                .x_label_formatter(&|v| format_label(*v))
                .y_label_formatter(&|v| format_label(*v))
                .draw()?;
            plot_top = chart.plotting_area().get_pixel_range().1.start;
            draw_panel_lines(chart.plotting_area(), fig, panel, y, bitmap)?;
        }
        let top = plot_top - legend_area.get_base_pixel().1;
        draw_legend(&legend_area, panel, &legend_style, top.max(0), bitmap)?;
    }
    Ok(())
}

/// Tick labels of a linear axis: the shortest of six decimals, no "-0".
fn format_label(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// Tick labels of a log axis: plain decimals from 0.01 to 10^5, else scientific.
fn format_log_label(v: f64) -> String {
    let a = v.abs();
    if (1e-2..1e5).contains(&a) {
        format_label(v)
    } else {
        format!("{v:.0e}")
    }
}

/// Knot lines (dotted) and the panel's lines, in plotting-area pixels.
fn draw_panel_lines<DB: DrawingBackend, CT: CoordTranslate<From = (f64, f64)>>(
    area: &DrawingArea<DB, CT>,
    fig: &Figure,
    panel: &Panel,
    y: (f64, f64),
    bitmap: bool,
) -> DrawResult<DB> {
    let flat = area.strip_coord_spec();
    let base = area.get_base_pixel();
    let to_px = |p: &(f64, f64)| {
        let (px, py) = area.map_coordinate(p);
        (px - base.0, py - base.1)
    };
    for &t in &fig.knots {
        if t < fig.x_range.0 || t > fig.x_range.1 {
            continue;
        }
        let pts = [to_px(&(t, y.0)), to_px(&(t, y.1))];
        draw_dashed(
            &flat,
            &pts,
            LineStyle::Dotted,
            KNOT_COLOR.stroke_width(1),
            bitmap,
        )?;
    }
    for line in &panel.lines {
        let pts: Vec<(i32, i32)> = line
            .points
            .iter()
            .map(|&(t, v)| if panel.log_y { (t, v.max(y.0)) } else { (t, v) })
            .map(|p| to_px(&p))
            .collect();
        draw_dashed(&flat, &pts, line.dash, line.color.stroke_width(2), bitmap)?;
    }
    Ok(())
}

/// Draws the polyline `pts` (pixels of `area`) with the dash pattern laid out along its length;
/// `segments`: one path per segment.
fn draw_dashed<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    pts: &[(i32, i32)],
    dash: LineStyle,
    style: ShapeStyle,
    segments: bool,
) -> DrawResult<DB> {
    // Consecutive duplicates add nothing.
    let mut clean: Vec<(i32, i32)> = Vec::with_capacity(pts.len());
    for &p in pts {
        if clean.last() != Some(&p) {
            clean.push(p);
        }
    }
    if clean.len() < 2 {
        return Ok(());
    }
    let pattern = dash.pattern();
    let pieces = if pattern.is_empty() {
        vec![clean]
    } else {
        dash_pieces(&clean, pattern)
    };
    for piece in pieces {
        if segments && style.stroke_width > 1 {
            for w in piece.windows(2) {
                area.draw(&PathElement::new(vec![w[0], w[1]], style))?;
            }
        } else {
            area.draw(&PathElement::new(piece, style))?;
        }
    }
    Ok(())
}

/// Splits a polyline into its "on" pieces for an on/off pattern (pixels).
fn dash_pieces(pts: &[(i32, i32)], pattern: &[f64]) -> Vec<Vec<(i32, i32)>> {
    let round = |(x, y): (f64, f64)| (x.round() as i32, y.round() as i32);
    let mut pieces = Vec::new();
    let mut idx = 0usize;
    let mut left = pattern[0];
    let mut current: Vec<(i32, i32)> = vec![pts[0]];
    for w in pts.windows(2) {
        let a = (w[0].0 as f64, w[0].1 as f64);
        let b = (w[1].0 as f64, w[1].1 as f64);
        let d = (b.0 - a.0).hypot(b.1 - a.1);
        let mut pos = 0.0;
        while d - pos > left {
            pos += left;
            let p = round((a.0 + (b.0 - a.0) * pos / d, a.1 + (b.1 - a.1) * pos / d));
            if idx & 1 == 0 {
                current.push(p);
                if current.len() >= 2 {
                    pieces.push(std::mem::take(&mut current));
                } else {
                    current.clear();
                }
            } else {
                current = vec![p];
            }
            idx = (idx + 1) % pattern.len();
            left = pattern[idx];
        }
        left -= d - pos;
        if idx & 1 == 0 {
            current.push(w[1]);
        }
    }
    if idx & 1 == 0 && current.len() >= 2 {
        pieces.push(current);
    }
    pieces
}

/// The legend of a panel, to the right of its plot, from `top` (pixels of `area`).
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    style: &TextStyle,
    top: i32,
    bitmap: bool,
) -> DrawResult<DB> {
    // A line without a label has no row (the many thin ones of a crowded panel).
    let labelled: Vec<&Line> = panel.lines.iter().filter(|l| !l.label.is_empty()).collect();
    if labelled.is_empty() {
        return Ok(());
    }
    let (w, _) = area.dim_in_pixel();
    let row_h = LEGEND_FONT as i32 + 12;
    let h = row_h * labelled.len() as i32 + 12;
    let (x0, y0) = (6, top);
    area.draw(&Rectangle::new(
        [(x0, y0), (w as i32 - 8, y0 + h)],
        RGBColor(150, 150, 150).stroke_width(1),
    ))?;
    let text_style = style.pos(plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Left,
        plotters::style::text_anchor::VPos::Center,
    ));
    for (k, line) in labelled.iter().enumerate() {
        let cy = y0 + 6 + row_h * k as i32 + row_h / 2;
        let sx = x0 + 10;
        draw_dashed(
            area,
            &[(sx, cy), (sx + LEGEND_SAMPLE_PX, cy)],
            line.dash,
            line.color.stroke_width(2),
            bitmap,
        )?;
        area.draw_text(&line.label, &text_style, (sx + LEGEND_SAMPLE_PX + 10, cy))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(controller: &str, n: usize, scale: f64) -> Run {
        let mut s = Series {
            t_s: Vec::new(),
            q_des: Vec::new(),
            q: Vec::new(),
            tau: Vec::new(),
        };
        for i in 0..n {
            let t = i as f64 * 0.005;
            let mut qd = [0.0; 6];
            let mut q = [0.0; 6];
            let mut tau = [0.0; 6];
            for j in 0..6 {
                qd[j] = (0.3 * t + j as f64).sin();
                q[j] = qd[j] - scale * 0.01 * (2.0 * t + j as f64).cos();
                tau[j] = 40.0 / (1.0 + j as f64) * (1.3 * t + j as f64).sin();
            }
            s.t_s.push(t);
            s.q_des.push(qd);
            s.q.push(q);
            s.tau.push(tau);
        }
        Run {
            controller: controller.into(),
            series: s,
        }
    }

    #[test]
    fn decimation_keeps_peaks_and_bounds_points() {
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|i| (i as f64, if i == 4321 { 99.0 } else { 0.0 }))
            .collect();
        let d = decimate(pts.into_iter());
        assert!(d.len() <= MAX_POINTS + 1);
        assert!(d.iter().any(|p| p.1 == 99.0));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn moving_mean_is_centred_and_skips_non_finite() {
        let t: Vec<f64> = (0..10).map(|i| i as f64 * 0.01).collect();
        let mut v = vec![1.0; 10];
        v[5] = 7.0;
        v[9] = f64::NAN;
        let m = moving_mean(&t, &v, 0.021);
        assert!((m[0] - 1.0).abs() < 1e-12);
        assert!((m[4] - 3.0).abs() < 1e-12, "{m:?}");
        assert!((m[5] - 3.0).abs() < 1e-12, "{m:?}");
        assert!((m[9] - 1.0).abs() < 1e-12, "{m:?}");
    }

    #[test]
    fn dash_pieces_follow_the_pattern() {
        let pieces = dash_pieces(&[(0, 0), (100, 0)], &[10.0, 5.0]);
        assert_eq!(pieces.len(), 7);
        assert_eq!(pieces[0], vec![(0, 0), (10, 0)]);
        assert_eq!(pieces[1], vec![(15, 0), (25, 0)]);
    }

    #[test]
    fn writes_every_figure_and_skips_missing_paper_runs() {
        let dir = std::env::temp_dir().join(format!("puma-plots-test-{}", std::process::id()));
        let runs = vec![synthetic("pd", 600, 1.0), synthetic("ct-full", 600, 0.1)];
        let files = write_figures(&dir, &runs, &[0.0, 1.0, 2.0], Interpolation::Cubic).unwrap();
        let names: Vec<String> = files
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        for stem in [
            "fig5_desired",
            "fig6_pd_error",
            "fig7_pd_torque",
            "fig_ct-full_error",
            "fig_ct-full_torque",
            "overlay_error",
            "overlay_torque",
        ] {
            assert!(
                names.contains(&format!("{stem}.png")),
                "{stem} in {names:?}"
            );
            assert!(
                names.contains(&format!("{stem}.svg")),
                "{stem} in {names:?}"
            );
        }
        assert!(!names.iter().any(|n| n.starts_with("fig8")), "{names:?}");
        for f in &files {
            assert!(
                std::fs::metadata(f).unwrap().len() > 1000,
                "{}",
                f.display()
            );
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn degenerate_series_render() {
        let dir = std::env::temp_dir().join(format!("puma-plots-degen-{}", std::process::id()));
        let empty = Run {
            controller: "ct".into(),
            series: Series {
                t_s: vec![],
                q_des: vec![],
                q: vec![],
                tau: vec![],
            },
        };
        let mut constant = synthetic("pd", 3, 0.0);
        constant.series.tau.iter_mut().for_each(|t| *t = [0.0; 6]);
        constant.series.q_des[1][0] = f64::NAN;
        let mut one = synthetic("odd name/with space", 1, 1.0);
        one.series.tau.clear();
        let files = write_figures(
            &dir,
            &[empty, constant, one],
            &[0.0, f64::NAN, 5.0],
            Interpolation::Quintic,
        )
        .unwrap();
        assert!(files
            .iter()
            .any(|p| p.ends_with("fig_odd_name_with_space_error.png")));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn no_runs_write_nothing_and_bad_dir_is_an_error() {
        let dir = std::env::temp_dir().join("puma-plots-test-none");
        assert!(write_figures(&dir, &[], &[], Interpolation::Cubic)
            .unwrap()
            .is_empty());
        let file = std::env::temp_dir().join(format!("puma-plots-file-{}", std::process::id()));
        std::fs::write(&file, b"x").unwrap();
        let runs = vec![synthetic("pd", 50, 1.0)];
        assert!(write_figures(&file.join("sub"), &runs, &[], Interpolation::Cubic).is_err());
        std::fs::remove_file(&file).ok();
    }

    #[test]
    fn fig5_is_titled_by_the_knot_files_interpolation() {
        let runs = vec![synthetic("ct", 20, 1.0)];
        for (interpolation, words) in [
            (Interpolation::Cubic, "cubic through the knots"),
            (Interpolation::Quintic, "quintic through the knots"),
            (
                Interpolation::CartesianLine,
                "straight lines between the knots (cartesian-line)",
            ),
        ] {
            let figures = build_figures(&runs, &[0.0, 0.05], interpolation);
            let fig5 = figures.iter().find(|f| f.stem == "fig5_desired").unwrap();
            assert_eq!(
                fig5.title,
                format!("Fig. 5 - Desired joint trajectory ({words}; run ct)")
            );
            assert_eq!(
                desired_title(interpolation, None),
                format!("Fig. 5 - Desired joint trajectory ({words})")
            );
        }
        // No other interpolation's word in another's title.
        let quintic = desired_title(Interpolation::Quintic, None);
        assert!(!quintic.contains("cubic"), "{quintic}");
    }
}
