//! The position charts the docking and the formation plots share, in the style of the paper's
//! Figs. 4–8: (north, east) in 2-D; (north, down, east) in 3-D with down drawn upwards (plotters'
//! 3-D y axis is the vertical one). Errors are plotters' messages.

use plotters::coord::Shift;
use plotters::coord::ranged3d::Cartesian3d;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::padded_range;
use crate::geometry::Ned;

/// The figure's size (px).
pub(crate) const SIZE: (u32, u32) = (900, 800);

pub(crate) type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
pub(crate) type Chart3d<'a, DB> =
    ChartContext<'a, DB, Cartesian3d<RangedCoordf64, RangedCoordf64, RangedCoordf64>>;

fn s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// A drawing backend whose errors the plots can report as text.
pub(crate) trait Backend: DrawingBackend<ErrorType: 'static> {}
impl<B: DrawingBackend<ErrorType: 'static>> Backend for B {}

/// A chart's coordinates, 2-D or 3-D, that positions are projected into.
pub(crate) trait Coords: CoordTranslate<From: Clone + 'static> {}
impl<C: CoordTranslate<From: Clone + 'static>> Coords for C {}

/// A position path as a line of `colour` at the points `project` gives, with its legend entry.
pub(crate) fn path<'a, 'p, DB: Backend + 'a, CT: Coords>(
    chart: &mut ChartContext<'a, DB, CT>,
    points: impl IntoIterator<Item = &'p Ned>,
    project: impl Fn(&Ned) -> CT::From,
    colour: RGBColor,
    label: String,
) -> Result<(), String> {
    chart
        .draw_series(LineSeries::new(
            points.into_iter().map(project),
            colour.stroke_width(2),
        ))
        .map_err(s)?
        .label(label)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
    Ok(())
}

/// Both charts' caption and margin.
fn builder<'a, 'b, DB: Backend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: &str,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(root);
    builder.caption(caption, ("sans-serif", 22)).margin(20);
    builder
}

/// The 2-D chart, north across and east up, covering `all` with a margin.
pub(crate) fn chart_2d<'a, DB: Backend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: &str,
    all: &[Ned],
) -> Result<Chart2d<'a, DB>, String> {
    let mut chart = builder(root, caption)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(
            padded_range(all.iter().map(|p| p.x)),
            padded_range(all.iter().map(|p| p.y)),
        )
        .map_err(s)?;
    chart
        .configure_mesh()
        .x_desc("north (m)")
        .y_desc("east (m)")
        .draw()
        .map_err(s)?;
    Ok(chart)
}

/// The 3-D chart of (north, down, east), covering `all` with a margin.
pub(crate) fn chart_3d<'a, DB: Backend>(
    root: &'a DrawingArea<DB, Shift>,
    caption: &str,
    all: &[Ned],
) -> Result<Chart3d<'a, DB>, String> {
    let mut chart = builder(root, caption)
        .build_cartesian_3d(
            padded_range(all.iter().map(|p| p.x)),
            padded_range(all.iter().map(|p| p.z)),
            padded_range(all.iter().map(|p| p.y)),
        )
        .map_err(s)?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.6;
        pb.pitch = 0.35;
        pb.scale = 0.85;
        pb.into_matrix()
    });
    chart.configure_axes().draw().map_err(s)?;
    Ok(chart)
}

/// (north, east): where a 2-D chart draws `p`.
pub(crate) fn ne(p: &Ned) -> (f64, f64) {
    (p.x, p.y)
}

/// (north, down, east): where a 3-D chart draws `p`.
pub(crate) fn nde(p: &Ned) -> (f64, f64, f64) {
    (p.x, p.z, p.y)
}

/// The landmark p* as a cross at `at`, with its legend entry.
pub(crate) fn landmark<'a, DB: Backend + 'a, CT: Coords>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: CT::From,
) -> Result<(), String> {
    chart
        .draw_series([Cross::new(at, 8, BLACK.stroke_width(2))])
        .map_err(s)?
        .label("landmark p*")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK));
    Ok(())
}

/// The legend box both plots draw.
pub(crate) fn legend<'a, DB: Backend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(s)
}
