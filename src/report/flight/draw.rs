//! The flight report's picture: the map of the flown path beside the phase legend and the
//! summary, over three time panels (range, estimate error, speed) that share one time axis,
//! phases shaded behind and failsafes drawn on top.

use std::fmt;
use std::ops::Range;
use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::{Flight, Summary, TruthFrame, norm, opt_m, sub};
use crate::geometry::Dimension;

const FONT: &str = "sans-serif";
const WIDTH: u32 = 1400;
const HEIGHT: u32 = 1500;
const MAP_HEIGHT: u32 = 640;
const MAP_WIDTH: u32 = 820;

fn s<E: fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Background colour of each phase.
fn phase_color(phase: &str) -> RGBColor {
    match phase {
        "wait_vehicle" => RGBColor(215, 215, 215),
        "wait_ranges" => RGBColor(190, 190, 190),
        "ready" => RGBColor(170, 200, 240),
        "engaging" => RGBColor(250, 220, 130),
        "docking" => RGBColor(170, 225, 170),
        "paused" => RGBColor(250, 170, 90),
        "docked" => RGBColor(60, 170, 80),
        "finishing" => RGBColor(200, 170, 230),
        _ => RGBColor(240, 240, 240),
    }
}

/// The time panels' x axis.
const TIME_AXIS: &str = "time since the service started (s)";

const FAILSAFE: RGBColor = RGBColor(220, 30, 30);
const PATH_COLOR: RGBColor = RGBColor(30, 90, 200);
const TRUTH_COLOR: RGBColor = RGBColor(120, 120, 120);
const ESTIMATE_COLOR: RGBColor = RGBColor(200, 30, 30);
const STD_COLOR: RGBColor = RGBColor(230, 130, 0);
const XI_COLOR: RGBColor = RGBColor(120, 40, 170);
const DISTANCE_COLOR: RGBColor = RGBColor(0, 150, 140);

/// Colour of an estimate at fraction `w` of the flight: light early, dark late.
fn estimate_shade(w: f64) -> RGBColor {
    let w = w.clamp(0.0, 1.0);
    let mix = |a: f64, b: f64| (a + w * (b - a)).round() as u8;
    RGBColor(mix(255.0, 150.0), mix(200.0, 0.0), mix(200.0, 0.0))
}

pub(super) fn draw(
    flight: &Flight,
    summary: &Summary,
    title: &str,
    out: &Path,
) -> Result<(), String> {
    let root = SVGBackend::new(out, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(s)?;
    let root = root.titled(title, (FONT, 26)).map_err(s)?;
    let (top, bottom) = root.split_vertically(MAP_HEIGHT);
    let (map, side) = top.split_horizontally(MAP_WIDTH);
    draw_map(flight, &map)?;
    draw_side(flight, summary, &side)?;
    let panels = bottom.split_evenly((3, 1));
    let t0 = flight.records.first().map_or(0.0, |r| r.t_s);
    let t1 = flight.records.last().map_or(1.0, |r| r.t_s).max(t0 + 1.0);
    if let [range, error, speed] = panels.as_slice() {
        let panel = |area| TimePanel {
            flight,
            area,
            t: t0..t1,
        };
        panel(range).draw_range()?;
        panel(error).draw_error()?;
        panel(speed).draw_speed()?;
    }
    root.present().map_err(s)
}

/// Ranges that give both axes the same metres per pixel in a `w × h` plot.
fn equal_scale(
    east: std::ops::Range<f64>,
    north: std::ops::Range<f64>,
    w: f64,
    h: f64,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let scale = ((east.end - east.start) / w).max((north.end - north.start) / h);
    let centre = |r: &std::ops::Range<f64>| (r.start + r.end) / 2.0;
    let (ce, cn) = (centre(&east), centre(&north));
    (
        ce - scale * w / 2.0..ce + scale * w / 2.0,
        cn - scale * h / 2.0..cn + scale * h / 2.0,
    )
}

/// (east, north): a local position where the map draws it (east right, north up).
fn en(p: &[f64; 3]) -> (f64, f64) {
    (p[1], p[0])
}

/// What the map draws besides the truth.
struct MapPoints {
    /// The flown path, (east, north).
    path: Vec<(f64, f64)>,
    /// The estimated docking point at each record that has one, with the record's index.
    estimates: Vec<(usize, [f64; 3])>,
    final_estimate: Option<[f64; 3]>,
    /// The anchor the final estimate implies (docking point − x*).
    anchor_estimate: Option<[f64; 3]>,
    /// Where docking began.
    engage: Option<[f64; 3]>,
}

impl MapPoints {
    fn of(flight: &Flight) -> Self {
        let records = &flight.records;
        let path = records
            .iter()
            .filter_map(|r| r.p_m.as_ref().map(en))
            .collect();
        let estimates: Vec<(usize, [f64; 3])> = (0..records.len())
            .filter_map(|i| flight.docking_point(i).map(|p| (i, p)))
            .collect();
        let final_estimate = estimates.last().map(|(_, p)| *p);
        let anchor_estimate = final_estimate
            .zip(flight.offset_m)
            .map(|(p, o)| sub(&p, &o));
        let engage = records
            .iter()
            .find(|r| r.phase == crate::vocabulary::period::Phase::Docking)
            .and_then(|r| r.p_m);
        Self {
            path,
            estimates,
            final_estimate,
            anchor_estimate,
            engage,
        }
    }

    /// The map's axes for a `w × h` pixel panel, equal scale: the path, the final estimates
    /// and the truth; early wild estimates may fall outside.
    fn axes(&self, flight: &Flight, (w, h): (u32, u32)) -> (Range<f64>, Range<f64>) {
        let mut points: Vec<(f64, f64)> = self.path.clone();
        points.extend(
            self.final_estimate
                .iter()
                .chain(self.anchor_estimate.iter())
                .map(en),
        );
        if let Some(t) = &flight.truth {
            points.extend(t.rows.iter().map(|(_, p)| en(p)));
            points.extend([t.target_m, t.anchor_m].iter().map(en));
        }
        if points.is_empty() {
            points.push((0.0, 0.0));
        }
        let east = crate::report::padded_range(points.iter().map(|p| p.0));
        let north = crate::report::padded_range(points.iter().map(|p| p.1));
        // Plot area: the panel less margins (15 each side), label areas and the caption.
        equal_scale(
            east,
            north,
            f64::from(w.saturating_sub(30 + 60)),
            f64::from(h.saturating_sub(30 + 45 + 30)),
        )
    }
}

fn draw_map<DB: DrawingBackend>(
    flight: &Flight,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let points = MapPoints::of(flight);
    let (east, north) = points.axes(flight, area.dim_in_pixel());
    let mut chart = ChartBuilder::on(area)
        .caption("flown path, local frame (m)", (FONT, 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(east.clone(), north.clone())
        .map_err(s)?;
    mesh(&mut chart, "east (m)", "north (m)", false)?;
    draw_paths(&mut chart, flight, &points)?;
    let inside = |p: &(f64, f64)| east.contains(&p.0) && north.contains(&p.1);
    let n = flight.records.len().max(2) as f64 - 1.0;
    chart
        .draw_series(
            points
                .estimates
                .iter()
                .map(|(i, p)| (en(p), *i))
                .filter(|(p, _)| inside(p))
                .map(|(p, i)| Circle::new(p, 2, estimate_shade(i as f64 / n).filled())),
        )
        .map_err(s)?
        .label("estimated docking point over time (light = early)")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, estimate_shade(0.5).filled()));
    draw_flown_markers(&mut chart, &points)?;
    if let Some(t) = &flight.truth {
        draw_truth_markers(&mut chart, t)?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}

/// The true path (given the truth) and the flown one.
fn draw_paths<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB, RangedCoordf64>,
    flight: &Flight,
    points: &MapPoints,
) -> Result<(), String> {
    if let Some(t) = &flight.truth {
        chart
            .draw_series(LineSeries::new(
                t.rows.iter().map(|(_, p)| en(p)),
                TRUTH_COLOR.stroke_width(1),
            ))
            .map_err(s)?
            .label("true path (SITL)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], TRUTH_COLOR));
    }
    chart
        .draw_series(LineSeries::new(
            points.path.iter().copied(),
            PATH_COLOR.stroke_width(2),
        ))
        .map_err(s)?
        .label("flown path (autopilot estimate)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], PATH_COLOR.stroke_width(2)));
    Ok(())
}

/// The start, the engage point, the final estimate and the anchor it implies.
fn draw_flown_markers<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB, RangedCoordf64>,
    points: &MapPoints,
) -> Result<(), String> {
    if let Some(p) = points.path.first() {
        chart
            .draw_series([Circle::new(*p, 6, BLACK.stroke_width(2))])
            .map_err(s)?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    }
    if let Some(p) = points.engage {
        chart
            .draw_series([TriangleMarker::new(en(&p), 9, PATH_COLOR.filled())])
            .map_err(s)?
            .label("engage point (docking began)")
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, PATH_COLOR.filled()));
    }
    if let Some(p) = points.final_estimate {
        chart
            .draw_series([Circle::new(en(&p), 9, ESTIMATE_COLOR.stroke_width(3))])
            .map_err(s)?
            .label("final estimated docking point")
            .legend(|(x, y)| Circle::new((x + 10, y), 6, ESTIMATE_COLOR.stroke_width(2)));
    }
    if let Some(p) = points.anchor_estimate {
        chart
            .draw_series([Cross::new(en(&p), 8, ESTIMATE_COLOR.stroke_width(2))])
            .map_err(s)?
            .label("estimated anchor (docking point − x*)")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, ESTIMATE_COLOR.stroke_width(2)));
    }
    Ok(())
}

/// The SITL's true anchor and docking point.
fn draw_truth_markers<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB, RangedCoordf64>,
    truth: &TruthFrame,
) -> Result<(), String> {
    chart
        .draw_series([Cross::new(en(&truth.anchor_m), 8, BLACK.stroke_width(2))])
        .map_err(s)?
        .label("true anchor (SITL)")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
    let (e, n) = en(&truth.target_m);
    chart
        .draw_series([Rectangle::new(
            [(e - 0.15, n - 0.15), (e + 0.15, n + 0.15)],
            BLACK.stroke_width(2),
        )])
        .map_err(s)?
        .label("true docking point (SITL)")
        .legend(|(x, y)| Rectangle::new([(x + 5, y - 5), (x + 15, y + 5)], BLACK.stroke_width(2)));
    Ok(())
}

/// The phase legend and the summary, as text beside the map.
fn draw_side<DB: DrawingBackend>(
    flight: &Flight,
    summary: &Summary,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), String> {
    let text = TextStyle::from((FONT, 16).into_font()).color(&BLACK);
    let bold = TextStyle::from((FONT, 18).into_font().style(FontStyle::Bold)).color(&BLACK);
    let mut y = 30;
    area.draw_text("phases (shaded in the time panels)", &bold, (10, y))
        .map_err(s)?;
    y += 28;
    for (colour, line) in phase_legend(flight, summary) {
        area.draw(&Rectangle::new(
            [(10, y - 2), (34, y + 16)],
            colour.filled(),
        ))
        .map_err(s)?;
        area.draw_text(&line, &text, (44, y)).map_err(s)?;
        y += 24;
    }
    y += 20;
    area.draw_text("summary", &bold, (10, y)).map_err(s)?;
    y += 28;
    for line in summary_lines(summary) {
        area.draw_text(&line, &text, (10, y)).map_err(s)?;
        y += 24;
    }
    Ok(())
}

/// The phase legend's entries: each phase flown (in the order first flown) with its total
/// time, then the failsafes.
fn phase_legend(flight: &Flight, summary: &Summary) -> Vec<(RGBAColor, String)> {
    let mut seen: Vec<&str> = Vec::new();
    for span in &flight.spans {
        if !seen.contains(&span.phase.as_str()) {
            seen.push(&span.phase);
        }
    }
    let mut entries: Vec<(RGBAColor, String)> = seen
        .iter()
        .map(|phase| {
            let total: f64 = flight
                .spans
                .iter()
                .filter(|p| p.phase == *phase)
                .map(|p| p.end_s - p.start_s)
                .sum();
            (
                phase_color(phase).mix(0.6),
                format!("{phase}: {total:.1} s"),
            )
        })
        .collect();
    let failsafes = if summary.failsafes.is_empty() {
        "failsafe: none".to_owned()
    } else {
        format!(
            "failsafe: {}",
            summary
                .failsafes
                .iter()
                .map(|(n, c)| format!("{n} ×{}", c.episodes))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    entries.push((FAILSAFE.mix(0.5), failsafes));
    entries
}

/// The summary's lines beside the map.
fn summary_lines(summary: &Summary) -> Vec<String> {
    let mut lines = vec![format!(
        "duration {:.1} s, {} records{}",
        summary.duration_s,
        summary.records,
        if summary.truncated_tail {
            " (last cut short)"
        } else {
            ""
        }
    )];
    match (summary.docked_at_s, summary.engaged_at_s) {
        (Some(d), Some(e)) => {
            lines.push(format!("docked at {d:.1} s, {:.1} s after engaging", d - e))
        }
        (Some(d), None) => lines.push(format!("docked at {d:.1} s")),
        (None, _) => lines.push("not docked".to_owned()),
    }
    lines.push(match summary.docked_std_m {
        Some(std) => format!(
            "ξ {} · estimator std {std:.3} m",
            opt_m(summary.docked_xi_m)
        ),
        None => format!(
            "ξ {} (no estimator std in this log)",
            opt_m(summary.docked_xi_m)
        ),
    });
    if let Some(t) = &summary.truth {
        lines.push(format!(
            "true distance to docking point {}",
            opt_m(t.docked_error_m)
        ));
        lines.push(format!(
            "true estimate error {}",
            opt_m(t.docked_estimate_error_m)
        ));
    }
    let c = &summary.counters;
    lines.push(format!(
        "UWB {} frames, {} errors, {} disconnects",
        c.uwb_frames, c.uwb_errors, c.uwb_disconnects
    ));
    lines.push(format!(
        "MAVLink {} rx, {} parse errors, {} tx drops",
        c.link_rx, c.link_parse_errors, c.link_tx_dropped
    ));
    lines
}

/// A chart whose x axis is plain metres or seconds.
type Chart2d<'a, DB, Y> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>;

/// The grid and axis labels every panel draws the same way; `plain_y_labels` prints the y
/// values as they are (the log-scale panel).
fn mesh<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64> + ValueFormatter<f64>>(
    chart: &mut Chart2d<'a, DB, Y>,
    x_desc: &str,
    y_desc: &str,
    plain_y_labels: bool,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let mut mesh = chart.configure_mesh();
    mesh.label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .x_desc(x_desc)
        .y_desc(y_desc);
    if plain_y_labels {
        mesh.y_label_formatter(&|v| format!("{v}"));
    }
    mesh.light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(s)
}

/// Phase spans behind, failsafe spans over the whole height of a time panel.
fn shade<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart2d<'a, DB, Y>,
    flight: &Flight,
    lo: f64,
    hi: f64,
) -> Result<(), String> {
    chart
        .draw_series(flight.spans.iter().map(|p| {
            Rectangle::new(
                [(p.start_s, lo), (p.end_s, hi)],
                phase_color(&p.phase).mix(0.35).filled(),
            )
        }))
        .map_err(s)?;
    chart
        .draw_series(flight.failsafe_spans.iter().map(|p| {
            Rectangle::new(
                [(p.start_s, lo), (p.end_s.max(p.start_s + 0.05), hi)],
                FAILSAFE.mix(0.35).filled(),
            )
        }))
        .map_err(s)?;
    Ok(())
}

/// Runs of consecutive `Some` values, so a line breaks where the quantity was not available.
fn runs(values: impl Iterator<Item = (f64, Option<f64>)>) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current = Vec::new();
    for (t, v) in values {
        match v {
            Some(v) if v.is_finite() => current.push((t, v)),
            _ => {
                if !current.is_empty() {
                    out.push(std::mem::take(&mut current));
                }
            }
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// Draws `values` as a line (broken where missing) with one legend entry.
fn line<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart2d<'a, DB, Y>,
    values: Vec<(f64, Option<f64>)>,
    style: ShapeStyle,
    label: &str,
) -> Result<(), String> {
    let pieces = runs(values.into_iter());
    if pieces.is_empty() {
        return Ok(());
    }
    let mut first = true;
    for piece in pieces {
        let series = chart
            .draw_series(LineSeries::new(piece, style))
            .map_err(s)?;
        if first {
            series
                .label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
            first = false;
        }
    }
    Ok(())
}

/// [`line`] for each (values, style, label), in order.
fn lines<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>, const N: usize>(
    chart: &mut Chart2d<'a, DB, Y>,
    series: [(Series, ShapeStyle, &str); N],
) -> Result<(), String> {
    for (values, style, label) in series {
        line(chart, values, style, label)?;
    }
    Ok(())
}

/// A dashed horizontal line at `value` across the time axis `t`, with its legend entry.
fn level<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart2d<'a, DB, Y>,
    t: &std::ops::Range<f64>,
    value: f64,
    style: ShapeStyle,
    label: &str,
) -> Result<(), String> {
    chart
        .draw_series(DashedLineSeries::new(
            [(t.start, value), (t.end, value)],
            8,
            5,
            style,
        ))
        .map_err(s)?
        .label(label)
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
    Ok(())
}

fn legend<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart2d<'a, DB, Y>,
    position: SeriesLabelPosition,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(s)
}

fn time_chart<'a, DB: DrawingBackend + 'a, R: AsRangedCoord<Value = f64>>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    t: std::ops::Range<f64>,
    y: R,
) -> Result<Chart2d<'a, DB, R::CoordDescType>, String>
where
    R::CoordDescType: Ranged<ValueType = f64>,
{
    ChartBuilder::on(area)
        .caption(caption, (FONT, 18))
        .margin(12)
        .margin_right(25)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(t, y)
        .map_err(s)
}

/// (time, value) at every record; `None` where the value is not known.
type Series = Vec<(f64, Option<f64>)>;

/// (time, value) at every record.
fn over_time(flight: &Flight, value: impl Fn(usize) -> Option<f64>) -> Series {
    flight
        .records
        .iter()
        .enumerate()
        .map(|(i, r)| (r.t_s, value(i)))
        .collect()
}

/// A time panel's last layer: the dashed level (value, style, label) when there is one, then
/// the legend at `position`.
fn level_and_legend<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut Chart2d<'a, DB, Y>,
    t: &std::ops::Range<f64>,
    level_at: Option<(f64, ShapeStyle, &str)>,
    position: SeriesLabelPosition,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    if let Some((value, style, label)) = level_at {
        level(chart, t, value, style, label)?;
    }
    legend(chart, position)
}

fn axis_max(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    values.filter(|v| v.is_finite()).fold(floor, f64::max) * 1.12
}

/// One of the three time panels: its flight, its area and the shared time axis.
struct TimePanel<'f, 'a, DB: DrawingBackend> {
    flight: &'f Flight,
    area: &'a DrawingArea<DB, Shift>,
    t: std::ops::Range<f64>,
}

impl<'a, DB: DrawingBackend + 'a> TimePanel<'_, 'a, DB>
where
    DB::ErrorType: 'static,
{
    /// A panel with a linear y axis from 0 to `hi`: the grid, then the phases shaded behind.
    fn linear_chart(
        &self,
        caption: &str,
        hi: f64,
        y_desc: &str,
    ) -> Result<Chart2d<'a, DB, RangedCoordf64>, String> {
        let mut chart = time_chart(self.area, caption, self.t.clone(), 0.0..hi)?;
        mesh(&mut chart, TIME_AXIS, y_desc, false)?;
        shade(&mut chart, self.flight, 0.0, hi)?;
        Ok(chart)
    }

    fn draw_range(&self) -> Result<(), String> {
        let (flight, t) = (self.flight, &self.t);
        let records = &flight.records;
        let measured = over_time(flight, |i| {
            records[i]
                .input
                .as_ref()
                .and_then(|i| i.range)
                .map(|g| g.range_m)
        });
        let fed = over_time(flight, |i| records[i].d_m);
        let target = flight.offset_m.map(|o| norm(&o, flight.dimension));
        let hi = axis_max(
            measured
                .iter()
                .chain(&fed)
                .filter_map(|(_, v)| *v)
                .chain(target),
            1.0,
        );
        let mut chart = self.linear_chart("range to the anchor (m)", hi, "range (m)")?;
        lines(
            &mut chart,
            [
                (measured, PATH_COLOR.stroke_width(1), "measured (tag)"),
                (
                    fed,
                    BLACK.stroke_width(2),
                    "fed to the law (horizontal in 2-D)",
                ),
            ],
        )?;
        let style = ESTIMATE_COLOR.stroke_width(1);
        let level = target.map(|r| (r, style, "‖x*‖: the range once docked"));
        level_and_legend(&mut chart, t, level, SeriesLabelPosition::LowerRight)
    }

    fn draw_error(&self) -> Result<(), String> {
        let (flight, t) = (self.flight, &self.t);
        let records = &flight.records;
        let xi = over_time(flight, |i| records[i].xi_m);
        let std = over_time(flight, |i| records[i].landmark_std_m);
        let estimate = over_time(flight, |i| flight.estimate_error(i));
        let truth = over_time(flight, |i| flight.true_error(i));
        let values = || {
            xi.iter()
                .chain(&std)
                .chain(&estimate)
                .chain(&truth)
                .filter_map(|(_, v)| *v)
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        let lo = values()
            .fold(f64::INFINITY, f64::min)
            .max(1e-3)
            .min(flight.docked_threshold_m.unwrap_or(0.1))
            / 1.5;
        let hi = values().fold(1.0, f64::max) * 1.5;
        let mut chart = time_chart(
            self.area,
            "estimate error (m, log scale)",
            t.clone(),
            (lo..hi).log_scale(),
        )?;
        mesh(&mut chart, TIME_AXIS, "error (m)", true)?;
        shade(&mut chart, flight, lo, hi)?;
        let positive = |v: Vec<(f64, Option<f64>)>| {
            v.into_iter()
                .map(|(t, v)| (t, v.map(|v| v.max(lo))))
                .collect::<Vec<_>>()
        };
        lines(
            &mut chart,
            [
                (
                    positive(xi),
                    XI_COLOR.stroke_width(2),
                    "ξ, the law's error indicator (12)",
                ),
                (
                    positive(std),
                    STD_COLOR.stroke_width(2),
                    "estimator std of the anchor estimate",
                ),
                (
                    positive(estimate),
                    ESTIMATE_COLOR.stroke_width(2),
                    "true error of the estimated docking point",
                ),
                (
                    positive(truth),
                    DISTANCE_COLOR.stroke_width(2),
                    "true distance to the docking point",
                ),
            ],
        )?;
        let threshold = flight.docked_threshold_m;
        let level = threshold.map(|d| (d, BLACK.stroke_width(1), "docked threshold on ξ"));
        level_and_legend(&mut chart, t, level, SeriesLabelPosition::LowerLeft)
    }

    fn draw_speed(&self) -> Result<(), String> {
        let (flight, t) = (self.flight, &self.t);
        let commanded = over_time(flight, |i| flight.commanded_speed(i));
        let measured = over_time(flight, |i| flight.measured_speed(i));
        let hi = axis_max(
            commanded
                .iter()
                .chain(&measured)
                .filter_map(|(_, v)| *v)
                .chain(flight.max_speed_m_s),
            0.5,
        );
        let caption = match flight.dimension {
            Dimension::Two => "horizontal speed (m/s)",
            Dimension::Three => "speed (m/s)",
        };
        let mut chart = self.linear_chart(caption, hi, "speed (m/s)")?;
        lines(
            &mut chart,
            [
                (measured, PATH_COLOR.stroke_width(2), "measured (autopilot)"),
                (
                    commanded,
                    ESTIMATE_COLOR.stroke_width(1),
                    "commanded (setpoint sent)",
                ),
            ],
        )?;
        let bound = flight.max_speed_m_s;
        let level = bound.map(|u| (u, BLACK.stroke_width(1), "U, the speed bound"));
        level_and_legend(&mut chart, t, level, SeriesLabelPosition::LowerMiddle)
    }
}
