//! The formation drawn like the paper's Figs. 7–8: each robot's path, its desired position
//! p* + x_i* (circle), where it ended (filled triangle) and the landmark (cross). Renders to an
//! SVG string; the caller writes it.

use plotters::prelude::*;

use super::sim::FormationOutcome;
use crate::geometry::{Dimension, Ned};

const COLOURS: [RGBColor; 6] = [
    RGBColor(0, 128, 0),
    RGBColor(0, 90, 200),
    RGBColor(200, 120, 0),
    RGBColor(140, 0, 160),
    RGBColor(0, 150, 150),
    RGBColor(120, 120, 120),
];

fn padded(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let pad = ((hi - lo) * 0.1).max(1.0);
    (lo - pad)..(hi + pad)
}

/// The SVG document. In 3-D the axes are (north, down, east) with down drawn upwards, as in
/// the docking plot. Errors are plotters' messages.
pub fn render_svg(outcome: &FormationOutcome, dimension: Dimension) -> Result<String, String> {
    let mut svg = String::new();
    draw(outcome, dimension, &mut svg)?;
    Ok(svg)
}

fn draw(outcome: &FormationOutcome, dimension: Dimension, svg: &mut String) -> Result<(), String> {
    let err = |message: String| message;
    let root = SVGBackend::with_string(svg, (900, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let landmark = outcome.landmark_m;
    let mut all: Vec<Ned> = vec![landmark];
    for a in &outcome.agents {
        all.extend(a.positions_m.iter().copied());
        all.push(a.target_m);
    }
    let worst = outcome.worst();
    let caption = format!(
        "rangedock: {}-D formation of {}, worst final error {:.3} m",
        dimension.n(),
        outcome.agents.len(),
        worst.final_error_m
    );
    // Project to the chart's coordinates: (north, east) in 2-D, (north, down, east) in 3-D.
    let p2 = |p: &Ned| (p.x, p.y);
    let p3 = |p: &Ned| (p.x, p.z, p.y);
    macro_rules! draw_all {
        ($chart:expr, $project:expr) => {{
            let chart = $chart;
            for (i, a) in outcome.agents.iter().enumerate() {
                let colour = COLOURS[i % COLOURS.len()];
                chart
                    .draw_series(LineSeries::new(
                        a.positions_m.iter().map($project),
                        colour.stroke_width(2),
                    ))
                    .map_err(|e| err(e.to_string()))?
                    .label(format!("agent {}", a.id))
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
                chart
                    .draw_series([Circle::new($project(&a.target_m), 8, RED.stroke_width(2))])
                    .map_err(|e| err(e.to_string()))?;
                if let Some(last) = a.positions_m.last() {
                    chart
                        .draw_series([TriangleMarker::new($project(last), 6, RED.filled())])
                        .map_err(|e| err(e.to_string()))?;
                }
            }
            chart
                .draw_series([Cross::new($project(&landmark), 8, BLACK.stroke_width(2))])
                .map_err(|e| err(e.to_string()))?
                .label("landmark p*")
                .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK));
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(e.to_string()))?;
        }};
    }
    match dimension {
        Dimension::Two => {
            let mut chart = ChartBuilder::on(&root)
                .caption(caption, ("sans-serif", 22))
                .margin(20)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d(
                    padded(all.iter().map(|p| p.x)),
                    padded(all.iter().map(|p| p.y)),
                )
                .map_err(|e| err(e.to_string()))?;
            chart
                .configure_mesh()
                .x_desc("north (m)")
                .y_desc("east (m)")
                .draw()
                .map_err(|e| err(e.to_string()))?;
            draw_all!(&mut chart, p2);
        }
        Dimension::Three => {
            let mut chart = ChartBuilder::on(&root)
                .caption(caption, ("sans-serif", 22))
                .margin(20)
                .build_cartesian_3d(
                    padded(all.iter().map(|p| p.x)),
                    padded(all.iter().map(|p| p.z)),
                    padded(all.iter().map(|p| p.y)),
                )
                .map_err(|e| err(e.to_string()))?;
            chart.with_projection(|mut pb| {
                pb.yaw = 0.6;
                pb.pitch = 0.35;
                pb.scale = 0.85;
                pb.into_matrix()
            });
            chart
                .configure_axes()
                .draw()
                .map_err(|e| err(e.to_string()))?;
            draw_all!(&mut chart, p3);
        }
    }
    root.present().map_err(|e| err(e.to_string()))
}
