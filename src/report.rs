//! Reports of a simulated run: the JSON summary, the trajectory CSV and an SVG plot in the style
//! of the paper's Figs. 4–6 (landmark, docking target, path); [`flight`] draws a flown mission
//! from its step log.

pub mod flight;
pub mod formation;
mod plot;

use std::io::Write;
use std::path::Path;

use plotters::prelude::*;

use crate::geometry::{Dimension, Ned};
use crate::sim::SimOutcome;

/// Errors writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("writing {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("drawing {path}: {message}")]
    Plot { path: String, message: String },
}

/// The JSON summary of one run.
pub fn summary_json(outcome: &SimOutcome) -> serde_json::Value {
    let last = outcome.trajectory.last();
    let mut summary = serde_json::json!({
        "final_error_m": outcome.final_error_m(),
        "settle_time_0_5m_s": outcome.settle_time_s(0.5),
        "settle_time_0_1m_s": outcome.settle_time_s(0.1),
        "settle_time_0_01m_s": outcome.settle_time_s(0.01),
        "lower_bound_s": outcome.lower_bound_s(),
        "steps": outcome.trajectory.len(),
        "duration_s": outcome.duration_s(),
        "final_xi_m": last.and_then(|p| p.output).map(|o| o.xi_m),
        "rms_error_last_60s_m": outcome.rms_error_last_s(60.0),
        "final_position_m": last.map(|p| p.position_m.as_slice().to_vec()),
        "target_m": outcome.target_m.as_slice().to_vec(),
        "max_commanded_speed_m_s": outcome.max_commanded_speed_m_s(),
        "seed": outcome.world.seed,
        "range_noise_std_m": outcome.world.range_noise_std_m,
        "odometry_noise_std_m": outcome.world.odometry_noise_std_m,
    });
    // Only when the robust estimator estimates a range bias, so other summaries keep their keys.
    if let Some((bias, std)) = outcome.final_range_bias()
        && let Some(map) = summary.as_object_mut()
    {
        map.insert("range_bias_m".into(), bias.into());
        map.insert("range_bias_std_m".into(), std.into());
    }
    summary
}

pub(crate) fn io_error(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Writes the trajectory: k, t, p, q̂, ū, ξ, d (one column per component in the mission's
/// dimension).
pub fn write_csv(
    outcome: &SimOutcome,
    dimension: Dimension,
    path: &Path,
) -> Result<(), ReportError> {
    let file = std::fs::File::create(path).map_err(io_error(path))?;
    let mut out = std::io::BufWriter::new(file);
    let axes = &["n", "e", "d"][..dimension.n()];
    let mut header = vec!["k".to_owned(), "t_s".to_owned()];
    for prefix in ["p", "q_hat", "u_bar"] {
        header.extend(axes.iter().map(|a| format!("{prefix}_{a}")));
    }
    header.extend(["xi_m".to_owned(), "d_m".to_owned()]);
    writeln!(out, "{}", header.join(",")).map_err(io_error(path))?;
    let nan = Ned::repeat(f64::NAN);
    for (k, point) in outcome.trajectory.iter().enumerate() {
        let mut row = vec![k.to_string(), format!("{:.3}", point.t_s)];
        let (q_hat, velocity, xi) = match &point.output {
            Some(o) => (o.q_hat_m, o.velocity_m_s, o.xi_m),
            None => (nan, Ned::zeros(), f64::NAN),
        };
        for v in [&point.position_m, &q_hat, &velocity] {
            row.extend(dimension.components(v).iter().map(|x| x.to_string()));
        }
        row.push(xi.to_string());
        row.push(point.measured_range_m.to_string());
        writeln!(out, "{}", row.join(",")).map_err(io_error(path))?;
    }
    out.flush().map_err(io_error(path))
}

pub(crate) fn plot_error(path: &Path) -> impl Fn(String) -> ReportError + '_ {
    move |message| ReportError::Plot {
        path: path.display().to_string(),
        message,
    }
}

/// Rewrites the SVG plotters wrote at `path` so that renderers other than browsers draw it as
/// browsers do: plotters marks every polyline `opacity="1"` (the default anyway), and
/// ImageMagick's own SVG renderer then fills the polyline's area black.
pub(crate) fn tidy_svg(path: &Path) -> Result<(), ReportError> {
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
    let tidy = text.replace(
        "<polyline fill=\"none\" opacity=\"1\" ",
        "<polyline fill=\"none\" ",
    );
    if tidy != text {
        std::fs::write(path, tidy).map_err(io_error(path))?;
    }
    Ok(())
}

/// Bounds of the points, padded by 10 % (and at least 1 m).
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let pad = ((hi - lo) * 0.1).max(1.0);
    (lo - pad)..(hi + pad)
}

/// Draws landmark p*, target p* + x*, start and path as an SVG file.
pub fn write_plot(
    outcome: &SimOutcome,
    dimension: Dimension,
    path: &Path,
) -> Result<(), ReportError> {
    let err = plot_error(path);
    let root = SVGBackend::new(path, plot::SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let path_points: Vec<Ned> = outcome.trajectory.iter().map(|p| p.position_m).collect();
    let mut all = path_points.clone();
    all.extend([outcome.world.landmark_m, outcome.target_m]);
    let caption = format!(
        "rangedock: {}-D relative docking, final error {:.3} m",
        dimension.n(),
        outcome.final_error_m()
    );
    match dimension {
        Dimension::Two => {
            let mut chart = plot::chart_2d(&root, &caption, &all).map_err(&err)?;
            draw_docking(&mut chart, outcome, &path_points, plot::ne).map_err(&err)?;
            if let (Some(first), Some(last)) = (path_points.first(), path_points.last()) {
                chart
                    .draw_series([
                        TriangleMarker::new(plot::ne(first), 8, BLUE.filled()),
                        TriangleMarker::new(plot::ne(last), 6, RED.filled()),
                    ])
                    .map_err(|e| err(e.to_string()))?;
            }
            plot::legend(&mut chart).map_err(&err)?;
        }
        Dimension::Three => {
            let mut chart = plot::chart_3d(&root, &caption, &all).map_err(&err)?;
            draw_docking(&mut chart, outcome, &path_points, plot::nde).map_err(&err)?;
            plot::legend(&mut chart).map_err(&err)?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))?;
    drop(root);
    tidy_svg(path)
}

/// The path, the landmark and the target, each with its legend entry, drawn where `project`
/// puts a position.
fn draw_docking<'a, DB: plot::Backend + 'a, CT: plot::Coords>(
    chart: &mut ChartContext<'a, DB, CT>,
    outcome: &SimOutcome,
    path_points: &[Ned],
    project: impl Fn(&Ned) -> CT::From,
) -> Result<(), String> {
    plot::path(chart, path_points, &project, GREEN, "path".into())?;
    plot::landmark(chart, project(&outcome.world.landmark_m))?;
    chart
        .draw_series([Circle::new(
            project(&outcome.target_m),
            8,
            RED.stroke_width(2),
        )])
        .map_err(|e| e.to_string())?
        .label("target p* + x*")
        .legend(|(x, y)| Circle::new((x + 10, y), 6, RED));
    Ok(())
}
