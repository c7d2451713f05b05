//! The evaluation history's performance figure: for each way the motions ran (controller and
//! speed), box plots of their final position error and their duration.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{register_bundled_font, FONT, RUN_COLORS, SIZE};

/// The motions that ran one way, as the figure draws them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PerformanceGroup {
    /// The way they ran, e.g. `ct@0.75` (controller at speed fraction).
    pub label: String,
    /// Each motion's final position error of the tool point (mm).
    pub final_position_error_mm: Vec<f64>,
    /// Each motion's duration (s).
    pub duration_s: Vec<f64>,
    /// The motions that ran this way and failed (a fault, a refusal at run time): counted in
    /// the label, not drawn (a motion cut short has no final error to compare).
    pub failed: usize,
}

/// A box plot's figures: the smallest value, the first quartile, the median, the third
/// quartile and the largest value, the quartiles interpolated linearly between order
/// statistics (Hyndman & Fan's type 7, as numpy's and R's default). `None` for no finite value.
pub fn five_numbers(values: &[f64]) -> Option<[f64; 5]> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| {
        let h = p * (v.len() - 1) as f64;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        v[lo] + (h - lo as f64) * (v[hi] - v[lo])
    };
    Some([v[0], at(0.25), at(0.5), at(0.75), v[v.len() - 1]])
}

/// Writes `<stem>.png` and `<stem>.svg`: two panels, the final position error (mm) and the
/// duration (s), one box per group of the motions that succeeded (whiskers to the extremes,
/// the median a thick line; the label counts them and the failures). Returns the files
/// written.
pub fn write_history_figure(
    stem: &Path,
    title: &str,
    groups: &[PerformanceGroup],
) -> anyhow::Result<Vec<PathBuf>> {
    anyhow::ensure!(!groups.is_empty(), "no motions with an evaluation to draw");
    register_bundled_font()?;
    if let Some(dir) = stem.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the figure directory {}", dir.display()))?;
    }
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        draw(&root, title, groups)
            .and_then(|()| root.present())
            .map_err(|e| anyhow::anyhow!("drawing {}: {e}", png.display()))?;
    }
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw(&root, title, groups)
            .and_then(|()| root.present())
            .map_err(|e| anyhow::anyhow!("drawing {}: {e}", svg.display()))?;
    }
    Ok(vec![png, svg])
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    groups: &[PerformanceGroup],
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT, 26))?;
    let panels = root.split_evenly((2, 1));
    let error: Vec<&[f64]> = groups
        .iter()
        .map(|g| g.final_position_error_mm.as_slice())
        .collect();
    let duration: Vec<&[f64]> = groups.iter().map(|g| g.duration_s.as_slice()).collect();
    panel(&panels[0], "final position error (mm)", groups, &error)?;
    panel(&panels[1], "duration (s)", groups, &duration)?;
    Ok(())
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    y_label: &str,
    groups: &[PerformanceGroup],
    values: &[&[f64]],
) -> DrawResult<DB> {
    let boxes: Vec<Option<[f64; 5]>> = values.iter().map(|v| five_numbers(v)).collect();
    let top = boxes.iter().flatten().map(|b| b[4]).fold(0.0_f64, f64::max);
    let top = if top > 0.0 { top * 1.1 } else { 1.0 };
    let n = groups.len();
    let labels: Vec<String> = groups
        .iter()
        .zip(values)
        .map(|(g, v)| {
            let n = v.iter().filter(|x| x.is_finite()).count();
            match g.failed {
                0 => format!("{} ({n})", g.label),
                f => format!("{} ({n} + {f} failed)", g.label),
            }
        })
        .collect();
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < labels.len() {
                labels[i as usize].clone()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 17))
        .draw()?;
    for (i, b) in boxes.iter().enumerate() {
        let Some([low, q1, median, q3, high]) = *b else {
            continue;
        };
        let x = i as f64;
        let colour = RUN_COLORS[i % RUN_COLORS.len()];
        let half = 0.3;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - half, q1), (x + half, q3)],
            colour.mix(0.25).filled(),
        )))?;
        chart.draw_series(std::iter::once(Rectangle::new(
            [(x - half, q1), (x + half, q3)],
            colour.stroke_width(2),
        )))?;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(x - half, median), (x + half, median)],
            colour.stroke_width(4),
        )))?;
        for (from, to) in [(q1, low), (q3, high)] {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x, from), (x, to)],
                colour.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - half / 2.0, to), (x + half / 2.0, to)],
                colour.stroke_width(2),
            )))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_five_numbers_are_numpys_type_7_quartiles() {
        // numpy.percentile([1, 2, 3, 4, 10], [0, 25, 50, 75, 100]) = 1, 2, 3, 4, 10.
        assert_eq!(
            five_numbers(&[10.0, 1.0, 3.0, 2.0, 4.0]),
            Some([1.0, 2.0, 3.0, 4.0, 10.0])
        );
        // numpy.percentile([1, 2, 3, 4], [25, 50, 75]) = 1.75, 2.5, 3.25.
        assert_eq!(
            five_numbers(&[4.0, 3.0, 2.0, 1.0]),
            Some([1.0, 1.75, 2.5, 3.25, 4.0])
        );
        assert_eq!(five_numbers(&[7.0]), Some([7.0; 5]));
        assert_eq!(five_numbers(&[f64::NAN]), None);
        assert_eq!(five_numbers(&[]), None);
    }

    #[test]
    fn the_figure_is_written_as_png_and_svg_with_every_group_labelled() {
        let dir = std::env::temp_dir().join(format!("puma-history-figure-{}", std::process::id()));
        let groups = [
            PerformanceGroup {
                label: "pd@0.5".into(),
                final_position_error_mm: vec![2.1, 3.4, 2.8, 4.0],
                duration_s: vec![5.0, 5.5, 6.1, 5.2],
                failed: 1,
            },
            PerformanceGroup {
                label: "ct-full@1".into(),
                final_position_error_mm: vec![0.3, 0.2],
                duration_s: vec![2.5, 2.4],
                failed: 0,
            },
        ];
        let written = write_history_figure(&dir.join("performance"), "history", &groups).unwrap();
        assert_eq!(written.len(), 2);
        let svg = std::fs::read_to_string(&written[1]).unwrap();
        assert!(
            svg.contains("pd@0.5 (4 + 1 failed)") && svg.contains("ct-full@1 (2)"),
            "labels"
        );
        assert!(std::fs::metadata(&written[0]).unwrap().len() > 10_000);
        let _ = std::fs::remove_dir_all(&dir);
        assert!(write_history_figure(&dir.join("x"), "none", &[]).is_err());
    }
}
