//! The learn scenario's figures: how often the requirement was met and at what cost, trial by
//! trial (moving averages), for the coordinator, the oracle and the fixed choices on the same
//! tasks; the coordinator's entropy; its probability of each alternative.

use std::path::{Path, PathBuf};

use super::{
    register_bundled_font, write_all, Figure, Line, LineStyle, Panel, KNOT_COLOR, RUN_COLORS,
};

/// One run's trials as the performance figure draws them, one value per trial.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnSeries {
    /// The run (`coordinator`, `oracle (ct-observer@0.75)`, `always pd@0.5`).
    pub label: String,
    /// Moving average of meeting the requirement (0 to 1).
    pub success_rate: Vec<f64>,
    /// Moving average of the cost (NaN where no trial of the window had one).
    pub cost: Vec<f64>,
}

/// `(trial number from 1, value)` of the finite values.
fn per_trial(values: &[f64]) -> Vec<(f64, f64)> {
    values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(i, v)| ((i + 1) as f64, *v))
        .collect()
}

/// Writes `learn_performance` (success rate and cost, moving averages), `learn_entropy` (the
/// coordinator's entropy after each trial, with its initial value and the target's quarter of
/// it) and `learn_probabilities` (the coordinator's probability of each alternative at each
/// decision) as PNG and SVG into `dir`. `probabilities[k]` lists the alternatives' in the order
/// of `names`.
pub fn write_learn_figures(
    dir: &Path,
    runs: &[LearnSeries],
    entropy_bits: &[f64],
    entropy_initial_bits: f64,
    names: &[String],
    probabilities: &[Vec<f64>],
) -> anyhow::Result<Vec<PathBuf>> {
    register_bundled_font()?;
    let trials = runs
        .iter()
        .map(|r| r.success_rate.len())
        .chain([entropy_bits.len(), probabilities.len()])
        .max()
        .unwrap_or(0)
        .max(1) as f64;
    let style = |k: usize| match k {
        0 => LineStyle::Solid,
        1 => LineStyle::Dashed,
        2 => LineStyle::DashDot,
        _ => LineStyle::Dotted,
    };
    let lines_of = |value: &dyn Fn(&LearnSeries) -> &[f64]| -> Vec<Line> {
        runs.iter()
            .enumerate()
            .map(|(k, r)| Line {
                label: r.label.clone(),
                color: RUN_COLORS[k % RUN_COLORS.len()],
                dash: style(k),
                points: per_trial(value(r)),
            })
            .collect()
    };
    let performance = Figure {
        stem: "learn_performance".into(),
        x_desc: "trial".into(),
        title: "Requirements met and their cost, the same tasks run each way (moving average)"
            .into(),
        x_range: (1.0, trials),
        knots: Vec::new(),
        panels: vec![
            Panel {
                caption: "share of the requirements met".into(),
                y_desc: "success rate".into(),
                log_y: false,
                y_fixed: Some((0.0, 1.05)),
                lines: lines_of(&|r| &r.success_rate),
            },
            Panel {
                caption: "cost of each task (duration + energy / 50 J)".into(),
                y_desc: "cost (s)".into(),
                log_y: false,
                y_fixed: None,
                lines: lines_of(&|r| &r.cost),
            },
        ],
    };
    let flat = |label: &str, v: f64, dash: LineStyle| Line {
        label: label.into(),
        color: KNOT_COLOR,
        dash,
        points: vec![(1.0, v), (trials, v)],
    };
    let entropy = Figure {
        stem: "learn_entropy".into(),
        x_desc: "trial".into(),
        title: "The coordinator's entropy: what it still has to learn".into(),
        x_range: (1.0, trials),
        knots: Vec::new(),
        panels: vec![Panel {
            caption: "entropy of the probabilities after each trial".into(),
            y_desc: "entropy (bits)".into(),
            log_y: false,
            y_fixed: Some((0.0, 1.05 * entropy_initial_bits.max(1e-3))),
            lines: vec![
                Line {
                    label: "coordinator".into(),
                    color: RUN_COLORS[0],
                    dash: LineStyle::Solid,
                    points: per_trial(entropy_bits),
                },
                flat("initial", entropy_initial_bits, LineStyle::Dashed),
                flat(
                    "a quarter of it",
                    0.25 * entropy_initial_bits,
                    LineStyle::Dotted,
                ),
            ],
        }],
    };
    // Each alternative's probability; the ones that ever reached 0.1 named in the legend
    // with colours of their own, the others thin grey dots.
    let mut lines = Vec::new();
    let mut named = 0;
    for (a, name) in names.iter().enumerate() {
        let series: Vec<f64> = probabilities
            .iter()
            .map(|p| p.get(a).copied().unwrap_or(f64::NAN))
            .collect();
        let peak = series
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        let (label, color, dash) = if peak >= 0.1 {
            named += 1;
            (
                name.clone(),
                RUN_COLORS[(named - 1) % RUN_COLORS.len()],
                style(named - 1),
            )
        } else {
            (String::new(), KNOT_COLOR, LineStyle::Dotted)
        };
        lines.push(Line {
            label,
            color,
            dash,
            points: per_trial(&series),
        });
    }
    let probability = Figure {
        stem: "learn_probabilities".into(),
        x_desc: "trial".into(),
        title: "The coordinator's probability of each alternative at each decision".into(),
        x_range: (1.0, trials),
        knots: Vec::new(),
        panels: vec![Panel {
            caption: format!(
                "{} alternatives; those that never reached 0.1 dotted grey",
                names.len()
            ),
            y_desc: "probability".into(),
            log_y: false,
            y_fixed: Some((0.0, 1.05)),
            lines,
        }],
    };
    write_all(dir, &[performance, entropy, probability])
}
