//! Recorded UWB ranges with ground truth, read from text (no I/O here: the caller hands over the
//! file's contents). Two CSV layouts are understood, told apart by their header:
//!
//! - **per-range** (`ranges.csv`): `t_s, pair, measured_range_m, true_distance_m` and a
//!   `segment_id` or `segment` column; one series per (segment, pair).
//! - **flight** (`flight-*.csv`): `t_s, tag_n_m, tag_e_m, tag_d_m, anchor, anchor_n_m,
//!   anchor_e_m, anchor_d_m, range_m, true_range_m`; one series per anchor, and the tag's true
//!   trajectory with every row, so that an estimator can be replayed on it.
//!
//! Other columns are ignored. A malformed line is a typed error naming its line and column.

use crate::geometry::Ned;

/// One measured range and the true distance it measured (m), at `t_s` (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeSample {
    pub t_s: f64,
    pub measured_m: f64,
    pub true_m: f64,
}

/// The samples of one link in one continuous recording, in file order.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSeries {
    /// `segment/pair` for per-range files, the anchor id for flight files.
    pub id: String,
    pub samples: Vec<RangeSample>,
}

/// One row of a flight file.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightRow {
    pub t_s: f64,
    /// True tag position at the range (m, NED).
    pub tag_m: Ned,
    /// The anchor's id, as the file spells it.
    pub anchor: String,
    /// The anchor's surveyed position (m, NED).
    pub anchor_m: Ned,
    /// The range the tag reported (m).
    pub range_m: f64,
    /// |tag − anchor| (m).
    pub true_range_m: f64,
}

/// What can be wrong with a recording's text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordingError {
    #[error("the recording is empty")]
    Empty,
    #[error("header has no `{0}` column (neither a per-range nor a flight recording)")]
    MissingColumn(&'static str),
    #[error("line {line}: `{column}` = {value:?} is not a finite number")]
    BadNumber {
        line: usize,
        column: &'static str,
        value: String,
    },
    #[error("line {line}: {found} fields, the header has {expected}")]
    FieldCount {
        line: usize,
        found: usize,
        expected: usize,
    },
    #[error("the recording has a header but no rows")]
    NoRows,
}

/// The header's column positions, looked up by name.
struct Header<'a> {
    names: Vec<&'a str>,
}

impl<'a> Header<'a> {
    fn column(&self, name: &'static str) -> Result<usize, RecordingError> {
        self.names
            .iter()
            .position(|n| *n == name)
            .ok_or(RecordingError::MissingColumn(name))
    }

    fn has(&self, name: &str) -> bool {
        self.names.contains(&name)
    }
}

/// A data line's 1-based number and its fields.
type Line<'a> = (usize, Vec<&'a str>);

/// The data lines of `text`, split into fields, with their 1-based line numbers.
fn rows(text: &str) -> Result<(Header<'_>, Vec<Line<'_>>), RecordingError> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or(RecordingError::Empty)?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut out = Vec::new();
    for (index, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != names.len() {
            return Err(RecordingError::FieldCount {
                line: index + 1,
                found: fields.len(),
                expected: names.len(),
            });
        }
        out.push((index + 1, fields));
    }
    if out.is_empty() {
        return Err(RecordingError::NoRows);
    }
    Ok((Header { names }, out))
}

fn number(
    fields: &[&str],
    at: usize,
    line: usize,
    column: &'static str,
) -> Result<f64, RecordingError> {
    let text = fields[at];
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| RecordingError::BadNumber {
            line,
            column,
            value: text.to_owned(),
        })
}

/// Whether `text`'s header is the flight layout.
pub fn is_flight(text: &str) -> bool {
    text.lines()
        .find(|l| !l.trim().is_empty())
        .is_some_and(|h| h.split(',').any(|c| c.trim() == "tag_n_m"))
}

/// The rows of a flight recording.
pub fn parse_flight(text: &str) -> Result<Vec<FlightRow>, RecordingError> {
    let (header, lines) = rows(text)?;
    const VECTORS: [[&str; 3]; 2] = [
        ["tag_n_m", "tag_e_m", "tag_d_m"],
        ["anchor_n_m", "anchor_e_m", "anchor_d_m"],
    ];
    let t = header.column("t_s")?;
    let anchor = header.column("anchor")?;
    let range = header.column("range_m")?;
    let truth = header.column("true_range_m")?;
    let mut vectors = [[0usize; 3]; 2];
    for (columns, names) in vectors.iter_mut().zip(VECTORS) {
        for (c, name) in columns.iter_mut().zip(names) {
            *c = header.column(name)?;
        }
    }
    let vector = |fields: &[&str], which: usize, line: usize| -> Result<Ned, RecordingError> {
        let mut v = Ned::zeros();
        for axis in 0..3 {
            v[axis] = number(fields, vectors[which][axis], line, VECTORS[which][axis])?;
        }
        Ok(v)
    };
    lines
        .iter()
        .map(|(line, fields)| {
            Ok(FlightRow {
                t_s: number(fields, t, *line, "t_s")?,
                tag_m: vector(fields, 0, *line)?,
                anchor: fields[anchor].to_owned(),
                anchor_m: vector(fields, 1, *line)?,
                range_m: number(fields, range, *line, "range_m")?,
                true_range_m: number(fields, truth, *line, "true_range_m")?,
            })
        })
        .collect()
}

/// Adds `sample` to the series named `id`, creating it at the end on first use.
fn push(series: &mut Vec<RangeSeries>, id: &str, sample: RangeSample) {
    match series.iter_mut().find(|s| s.id == id) {
        Some(s) => s.samples.push(sample),
        None => series.push(RangeSeries {
            id: id.to_owned(),
            samples: vec![sample],
        }),
    }
}

/// The per-link series of either layout.
pub fn parse_series(text: &str) -> Result<Vec<RangeSeries>, RecordingError> {
    let mut series: Vec<RangeSeries> = Vec::new();
    if is_flight(text) {
        for row in parse_flight(text)? {
            let sample = RangeSample {
                t_s: row.t_s,
                measured_m: row.range_m,
                true_m: row.true_range_m,
            };
            push(&mut series, &row.anchor, sample);
        }
        return Ok(series);
    }
    let (header, lines) = rows(text)?;
    let segment = if header.has("segment_id") {
        header.column("segment_id")?
    } else {
        header.column("segment")?
    };
    let (t, pair) = (header.column("t_s")?, header.column("pair")?);
    let measured = header.column("measured_range_m")?;
    let truth = header.column("true_distance_m")?;
    for (line, fields) in &lines {
        let sample = RangeSample {
            t_s: number(fields, t, *line, "t_s")?,
            measured_m: number(fields, measured, *line, "measured_range_m")?,
            true_m: number(fields, truth, *line, "true_distance_m")?,
        };
        push(
            &mut series,
            &format!("{}/{}", fields[segment], fields[pair]),
            sample,
        );
    }
    Ok(series)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FLIGHT: &str =
        "t_s,tag_n_m,tag_e_m,tag_d_m,anchor,anchor_n_m,anchor_e_m,anchor_d_m,range_m,true_range_m
0.000,-4.25,-2.578,-1.003,A9,-0.87,2.5775,-0.5,6.1537,6.1847
0.001,-4.25,-2.578,-1.003,A5,-0.87,2.5775,-1.97,6.1537,6.2396
0.100,-4.20,-2.578,-1.003,A9,-0.87,2.5775,-0.5,6.1,6.15
";

    #[test]
    fn flight_rows_keep_tag_anchor_and_both_ranges() {
        let rows = parse_flight(FLIGHT).unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[1].anchor, "A5");
        assert_eq!(rows[1].anchor_m, Ned::new(-0.87, 2.5775, -1.97));
        assert_eq!(rows[2].tag_m, Ned::new(-4.2, -2.578, -1.003));
        assert_eq!((rows[0].range_m, rows[0].true_range_m), (6.1537, 6.1847));
    }

    #[test]
    fn flight_series_are_one_per_anchor_in_order_of_appearance() {
        let series = parse_series(FLIGHT).unwrap();
        let ids: Vec<&str> = series.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(ids, ["A9", "A5"]);
        assert_eq!(series[0].samples.len(), 2);
        assert_eq!(series[0].samples[1].t_s, 0.1);
    }

    #[test]
    fn per_range_series_are_keyed_by_segment_and_pair() {
        let text = "segment_id,t_s,pair,measured_range_m,true_distance_m,los_label\n\
                    0,0.00,A12,10.0374,10.0000,1\n1,0.00,A12,12.1,12.0,1\n0,0.14,A12,10.1,10.0,1\n";
        let series = parse_series(text).unwrap();
        assert_eq!(series.len(), 2);
        assert_eq!(series[0].id, "0/A12");
        assert_eq!(series[0].samples.len(), 2);
        assert_eq!(series[1].samples[0].measured_m, 12.1);
    }

    #[test]
    fn a_bad_number_names_its_line_and_column() {
        let text = FLIGHT.replace("6.1,6.15", "six,6.15");
        assert_eq!(
            parse_flight(&text),
            Err(RecordingError::BadNumber {
                line: 4,
                column: "range_m",
                value: "six".into()
            })
        );
    }

    #[test]
    fn malformed_recordings_are_errors_not_panics() {
        assert_eq!(parse_series(""), Err(RecordingError::Empty));
        assert_eq!(parse_series("t_s,pair\n"), Err(RecordingError::NoRows));
        assert_eq!(
            parse_series("t_s,pair\n1,A\n"),
            Err(RecordingError::MissingColumn("segment"))
        );
        assert!(matches!(
            parse_series("t_s,pair\n1\n"),
            Err(RecordingError::FieldCount { line: 2, .. })
        ));
        let nan = FLIGHT.replace("6.1,6.15", "NaN,6.15");
        assert!(matches!(
            parse_flight(&nan),
            Err(RecordingError::BadNumber { .. })
        ));
    }
}
