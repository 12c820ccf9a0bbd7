//! The paper's figures (§V, Figs. 1–3 (a)–(e)) as SVG, drawn with `plotters` (SVG backend
//! only), and the `summary.md` table. This is the only part of the crate besides the CLI
//! and the server that writes files.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{Metrics, Trace};

/// Points per plotted series (traces are decimated to this many).
pub const POINTS_PER_SERIES: usize = 1200;
/// Figure size (px).
const SIZE: (u32, u32) = (960, 420);
/// Start of the noisy error plots (s): the paper shows asymptotic errors.
const NOISY_FROM_S: f64 = 10.0;

/// Why writing failed.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct FigureError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub message: String,
}

fn err(path: &Path, e: impl std::fmt::Display) -> FigureError {
    FigureError { path: path.display().to_string(), message: e.to_string() }
}

/// The four traces of one paper scenario: (direction, range) × (noise-free, noisy).
pub struct ScenarioTraces<'a> {
    /// File name base, e.g. `paper-1`.
    pub base: &'a str,
    /// Title, e.g. "Scenario 1".
    pub title: &'a str,
    /// Noise-free direction run.
    pub direction: &'a Trace,
    /// Noise-free range run.
    pub range: &'a Trace,
    /// Noisy direction run.
    pub direction_noisy: &'a Trace,
    /// Noisy range run.
    pub range_noisy: &'a Trace,
}

const TRUTH: RGBColor = RGBColor(0, 0, 0);
const DIRECTION: RGBColor = RGBColor(31, 119, 180);
const RANGE: RGBColor = RGBColor(214, 39, 40);
const COMPONENTS: [RGBColor; 3] = [RGBColor(31, 119, 180), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];

fn stride(len: usize) -> usize {
    (len / POINTS_PER_SERIES).max(1)
}

/// Write the five figures of a scenario into `dir`; returns the files written.
pub fn write_scenario(dir: &Path, s: &ScenarioTraces<'_>) -> Result<Vec<PathBuf>, FigureError> {
    let files = [
        dir.join(format!("{}-trajectory.svg", s.base)),
        dir.join(format!("{}-bias.svg", s.base)),
        dir.join(format!("{}-lyapunov.svg", s.base)),
        dir.join(format!("{}-noisy-bias-error.svg", s.base)),
        dir.join(format!("{}-noisy-position-error.svg", s.base)),
    ];
    trajectory(&files[0], s).map_err(|e| err(&files[0], e))?;
    lyapunov(&files[2], s).map_err(|e| err(&files[2], e))?;
    let panels = [
        (1, "velocity bias estimate â(t) (noise-free)", s.direction, s.range, Panel::Bias),
        (3, "velocity bias error a − â (noisy)", s.direction_noisy, s.range_noisy, Panel::BiasError),
        (4, "position error x − x̂ (noisy)", s.direction_noisy, s.range_noisy, Panel::PositionError),
    ];
    for (i, what, left, right, panel) in panels {
        two_panels(&files[i], &format!("{}: {what}", s.title), left, right, panel).map_err(|e| err(&files[i], e))?;
    }
    Ok(files.to_vec())
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn bounds(points: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        points.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Fig. (a): the source points, `x(t)` and both estimates, in 3-D.
fn trajectory(path: &Path, s: &ScenarioTraces<'_>) -> DrawResult {
    let root = SVGBackend::new(path, (720, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    // The truth last, thin, so that it stays visible on top of a converged estimate.
    let series: [(&str, &[Vector3<f64>], RGBColor, u32); 3] = [
        ("x̂(t), directions", &s.direction.estimate, DIRECTION, 3),
        ("x̂(t), ranges", &s.range.estimate, RANGE, 2),
        ("x(t)", &s.direction.position, TRUTH, 1),
    ];
    let all = || {
        series
            .iter()
            .flat_map(|(_, p, _, _)| p.iter().copied())
            .chain(s.direction.sources.iter().copied())
            .chain(s.range.sources.iter().copied())
    };
    let (x0, x1) = bounds(all().map(|p| p.x));
    let (y0, y1) = bounds(all().map(|p| p.y));
    let (z0, z1) = bounds(all().map(|p| p.z));
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: trajectories of x and of its estimates (noise-free)", s.title), ("sans-serif", 18))
        .margin(10)
        .build_cartesian_3d(x0..x1, z0..z1, y0..y1)?;
    chart.with_projection(|mut p| {
        p.pitch = 0.45;
        p.yaw = 0.6;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart.configure_axes().draw()?;
    for (label, points, colour, width) in series {
        let step = stride(points.len());
        chart
            .draw_series(LineSeries::new(
                points.iter().step_by(step).map(|p| (p.x, p.z, p.y)),
                colour.stroke_width(width),
            ))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    let sources: Vec<Vector3<f64>> = s.range.sources.iter().chain(&s.direction.sources).copied().collect();
    chart
        .draw_series(sources.iter().map(|z| Circle::new((z.x, z.z, z.y), 5, TRUTH.filled())))?
        .label("source points")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, TRUTH.filled()));
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

/// Fig. (c): `ln 𝒱(t)` of both observers.
fn lyapunov(path: &Path, s: &ScenarioTraces<'_>) -> DrawResult {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let log = |t: &Trace| -> Vec<(f64, f64)> {
        let step = stride(t.t_s.len());
        t.t_s.iter().zip(&t.lyapunov).step_by(step).filter(|(_, v)| **v > 0.0).map(|(t, v)| (*t, v.ln())).collect()
    };
    let (d, r) = (log(s.direction), log(s.range));
    let (lo, hi) = bounds(d.iter().chain(&r).map(|p| p.1));
    let t_end = s.direction.t_s.last().copied().unwrap_or(1.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{}: ln of the Lyapunov functions 𝒱 = x̃ᵀP⁻¹x̃ (noise-free)", s.title), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, lo..hi)?;
    chart.configure_mesh().x_desc("t (s)").y_desc("ln 𝒱").draw()?;
    for (label, points, colour) in [("directions", d, DIRECTION), ("ranges", r, RANGE)] {
        chart
            .draw_series(LineSeries::new(points, colour.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

#[derive(Clone, Copy)]
enum Panel {
    Bias,
    BiasError,
    PositionError,
}

/// Figs. (b), (d), (e): three components over time, directions left, ranges right.
fn two_panels(path: &Path, title: &str, left: &Trace, right: &Trace, panel: Panel) -> DrawResult {
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 18))?;
    let areas = root.split_evenly((1, 2));
    for (area, (trace, name)) in areas.iter().zip([(left, "directions"), (right, "ranges")]) {
        component_panel(area, trace, name, panel)?;
    }
    root.present()?;
    Ok(())
}

fn component_panel(area: &DrawingArea<SVGBackend<'_>, Shift>, trace: &Trace, name: &str, panel: Panel) -> DrawResult {
    let value = |i: usize| -> Vector3<f64> {
        match panel {
            Panel::Bias => trace.bias_estimate[i],
            Panel::BiasError => trace.bias - trace.bias_estimate[i],
            Panel::PositionError => trace.position[i] - trace.estimate[i],
        }
    };
    let from_s = if matches!(panel, Panel::Bias) { 0.0 } else { NOISY_FROM_S };
    let step = stride(trace.t_s.len());
    let indices: Vec<usize> = (0..trace.t_s.len()).step_by(step).filter(|&i| trace.t_s[i] >= from_s).collect();
    let (lo, hi) = bounds(indices.iter().flat_map(|&i| value(i).iter().copied().collect::<Vec<_>>()));
    let t_end = trace.t_s.last().copied().unwrap_or(1.0);
    let unit = if matches!(panel, Panel::PositionError) { "m" } else { "m/s" };
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("sans-serif", 15))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(55)
        .build_cartesian_2d(from_s..t_end, lo..hi)?;
    chart.configure_mesh().x_desc("t (s)").y_desc(unit).draw()?;
    for (k, colour) in COMPONENTS.iter().enumerate() {
        let label = match panel {
            Panel::Bias => format!("â{}", k + 1),
            Panel::BiasError => format!("ã{}", k + 1),
            Panel::PositionError => format!("x̃{}", k + 1),
        };
        let colour = *colour;
        chart
            .draw_series(LineSeries::new(indices.iter().map(|&i| (trace.t_s[i], value(i)[k])), colour.stroke_width(1)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        if matches!(panel, Panel::Bias) {
            let a = trace.bias[k];
            chart.draw_series(DashedLineSeries::new(vec![(from_s, a), (t_end, a)], 6, 4, colour.stroke_width(1)))?;
        }
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    Ok(())
}

/// One row of the summary table.
pub struct SummaryRow<'a> {
    /// Scenario base name.
    pub base: &'a str,
    /// Model name.
    pub model: &'a str,
    /// Number of sources.
    pub sources: usize,
    /// Noise-free metrics.
    pub clean: Metrics,
    /// Noisy metrics.
    pub noisy: Metrics,
    /// docs/design.md §6 reference rate, where it gives one.
    pub reference_rate: Option<f64>,
    /// The excitation verdict of the noise-free run (after the first window).
    pub flagged_unobservable: bool,
}

/// The `summary.md` text.
pub fn summary(rows: &[SummaryRow<'_>], figures: &[PathBuf]) -> String {
    let mut s = String::from(
        "# Paper simulations (§V) through the engine\n\n\
         Generated by `riccati-pnt reproduce`. Paper settings: a = (0.33, 0.66, 0.99) m/s, x(0) = (5, 0, 4), \
         x̂(0) = (4, 6, 12), â(0) = 0, k = 1, P(0) = 100 I, Q = 1.5 I, V as in §V, 1 kHz for 60 s. \
         Rate: −slope of ln 𝒱 over 2–30 s (noise-free). Noisy: σ 0.1 m/s on u, σ 0.05 m on the position \
         the measurements are computed from; RMS over 30–60 s. Reference rates: docs/design.md §6.\n\n\
         | scenario | model | sources | fitted rate (1/s) | reference (1/s) | \\|x̃\\| at 30 s (m) | \\|ã\\| at 30 s (m/s) | noisy RMS \\|x̃\\| (m) | noisy RMS \\|ã\\| (m/s) | uniformly observable |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.3} | {} | {:.2e} | {:.2e} | {:.4} | {:.4} | {} |\n",
            r.base,
            r.model,
            r.sources,
            r.clean.fitted_rate,
            r.reference_rate.map_or("—".to_string(), |v| format!("{v:.2}")),
            r.clean.error_at_30_s_m,
            r.clean.bias_error_at_30_s,
            r.noisy.steady_rms_m,
            r.noisy.steady_bias_rms,
            if r.flagged_unobservable { "**no (flagged)**" } else { "yes" },
        ));
    }
    s.push_str("\n## Figures\n\n");
    for f in figures {
        let name = f.file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or_default();
        s.push_str(&format!("- [{name}]({name})\n"));
    }
    s
}
