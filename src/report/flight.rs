//! The report of one flown mission, from the step log `rangedock run` wrote: a short text
//! summary for the operator and an SVG picture of the flight.
//!
//! The picture has four panels sharing one time axis (seconds since the service started):
//!
//! - the flown path in the local frame (north up, east right, metres, equal scale), with the
//!   start, the engage point (where docking began), the estimated docking point at every step
//!   (light = early, dark = late), the final estimate and the anchor it implies;
//! - the range to the anchor, measured and as fed to the docking law, against ‖x*‖ (the range
//!   once docked);
//! - the estimate's error, log scale: the error indicator ξ of (12), the estimator's own std of
//!   its landmark estimate (when the estimator reports one), and, given the SITL's ground truth,
//!   the true error of the estimated docking point and the true distance to the docking point;
//! - the commanded and the measured speed (horizontal for 2-D missions) against the bound U.
//!
//! Phases are shaded behind every time panel and failsafes drawn as red spans on top.
//!
//! Entry points: [`plot_flight`] (what `rangedock demo` calls), [`report_flight`] (with options,
//! and with or without a plot) and [`read_step_log`] (the parser alone).

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::ranged1d::AsRangedCoord;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use serde::Serialize;

use super::{ReportError, plot_error};
use crate::autopilot::VehicleEvent;
use crate::flightlog::{StepLogHeader, StepRecord};
use crate::geometry::Dimension;
use crate::mission::Mission;
use crate::service::control::Counters;

/// Why a flight could not be reported.
#[derive(Debug, thiserror::Error)]
pub enum FlightReportError {
    #[error("{path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A line that is not what the file format says; `line` counts from 1.
    #[error("{path}:{line}: {message}")]
    Malformed {
        path: String,
        line: usize,
        message: String,
    },
    #[error("{path}: no step records after the header")]
    NoRecords { path: String },
    /// Options that cannot be honoured (e.g. a truth file without a known landmark).
    #[error("{0}")]
    Options(String),
    #[error(transparent)]
    Write(#[from] ReportError),
}

impl FlightReportError {
    /// True when the input files are at fault (bad format or options), not the system.
    pub fn is_invalid_input(&self) -> bool {
        matches!(
            self,
            Self::Malformed { .. } | Self::NoRecords { .. } | Self::Options(_)
        )
    }
}

/// A parsed step log.
#[derive(Debug, Clone)]
pub struct FlightLog {
    pub header: StepLogHeader,
    /// The mission rebuilt from the header, when this rangedock still accepts it.
    pub mission: Option<Mission>,
    pub records: Vec<StepRecord>,
    /// The last line was cut short (the service was killed mid-write) and was skipped.
    pub truncated_tail: bool,
}

/// Splits a file into numbered lines, telling whether the last one ended with a newline.
fn numbered_lines(text: &str) -> (Vec<(usize, &str)>, bool) {
    let complete = text.ends_with('\n');
    let lines = text.lines().enumerate().map(|(i, l)| (i + 1, l)).collect();
    (lines, complete)
}

fn read_text(path: &Path) -> Result<String, FlightReportError> {
    std::fs::read_to_string(path).map_err(|source| FlightReportError::Read {
        path: path.display().to_string(),
        source,
    })
}

/// Reads a `*.steps.jsonl` step log. A last line that does not parse and was cut short (no
/// final newline, or JSON that ends early) is skipped and flagged in
/// [`FlightLog::truncated_tail`]; any other line that does not parse is a
/// [`FlightReportError::Malformed`] naming its line number.
pub fn read_step_log(path: &Path) -> Result<FlightLog, FlightReportError> {
    let text = read_text(path)?;
    let malformed = |line: usize, message: String| FlightReportError::Malformed {
        path: path.display().to_string(),
        line,
        message,
    };
    let (lines, complete) = numbered_lines(&text);
    let last = lines.len();
    let Some(&(_, first)) = lines.first() else {
        return Err(FlightReportError::NoRecords {
            path: path.display().to_string(),
        });
    };
    #[derive(serde::Deserialize)]
    struct HeaderLine {
        header: StepLogHeader,
    }
    let header = match serde_json::from_str::<HeaderLine>(first) {
        Ok(h) => h.header,
        Err(_) if last == 1 && !complete => {
            return Err(FlightReportError::NoRecords {
                path: path.display().to_string(),
            });
        }
        Err(e) => {
            return Err(malformed(1, format!("not a step-log header: {e}")));
        }
    };
    let mission = Mission::from_toml_with_overrides(&header.mission_toml, &header.overrides).ok();
    let mut records = Vec::with_capacity(last.saturating_sub(1));
    let mut truncated_tail = false;
    for &(number, line) in &lines[1..] {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<StepRecord>(line) {
            Ok(r) => records.push(r),
            Err(e) if number == last && (!complete || e.is_eof()) => truncated_tail = true,
            Err(e) => return Err(malformed(number, format!("not a step record: {e}"))),
        }
    }
    if records.is_empty() {
        return Err(FlightReportError::NoRecords {
            path: path.display().to_string(),
        });
    }
    Ok(FlightLog {
        header,
        mission,
        records,
        truncated_tail,
    })
}

/// One row of the SITL's `--truth-out` CSV: true position (m, NED, the SITL's world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// SITL time (s); the autopilot's `time_boot_ms` counts the same clock.
    pub t_s: f64,
    pub position_m: [f64; 3],
}

/// Reads the rows of `vehicle` (1-based, the SITL's numbering) from a `--truth-out` CSV
/// (`t_s,vehicle,n_m,e_m,d_m`). A cut-short last line is skipped; other bad lines are
/// [`FlightReportError::Malformed`].
pub fn read_truth(path: &Path, vehicle: u32) -> Result<Vec<TruthRow>, FlightReportError> {
    let text = read_text(path)?;
    let (lines, complete) = numbered_lines(&text);
    let last = lines.len();
    let mut rows = Vec::new();
    for &(number, line) in &lines {
        if number == 1 && line.starts_with("t_s") || line.trim().is_empty() {
            continue;
        }
        let fields: Result<Vec<f64>, _> = line.split(',').map(|f| f.trim().parse()).collect();
        match fields {
            Ok(v) if v.len() == 5 => {
                if v[1] == f64::from(vehicle) {
                    rows.push(TruthRow {
                        t_s: v[0],
                        position_m: [v[2], v[3], v[4]],
                    });
                }
            }
            _ if number == last && !complete => {}
            _ => {
                return Err(FlightReportError::Malformed {
                    path: path.display().to_string(),
                    line: number,
                    message: "expected t_s,vehicle,n_m,e_m,d_m (five numbers)".to_owned(),
                });
            }
        }
    }
    if rows.is_empty() {
        return Err(FlightReportError::Options(format!(
            "{}: no rows for vehicle {vehicle}",
            path.display()
        )));
    }
    Ok(rows)
}

/// Options of [`report_flight`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlightOptions {
    /// The SITL's `--truth-out` CSV of the same flight.
    pub truth: Option<PathBuf>,
    /// The anchor's true position in the SITL's world frame (its `--landmark-m`, m, NED). With a
    /// truth file and no landmark, the mission's `[sim] landmark_m` is used when it has one.
    pub landmark_m: Option<[f64; 3]>,
}

/// One stretch of time spent in one phase.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PhaseSpan {
    pub phase: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// How often and how long one failsafe was active.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FailsafeCount {
    /// Separate activations.
    pub episodes: u32,
    /// Total time active (s).
    pub seconds: f64,
}

/// What the SITL's ground truth says about the flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TruthSummary {
    /// True distance to the docking point when the service declared docked (m).
    pub docked_error_m: Option<f64>,
    /// True distance to the docking point at the end of the log (m).
    pub final_error_m: Option<f64>,
    /// Distance between the estimated and the true docking point when docked (m).
    pub docked_estimate_error_m: Option<f64>,
}

/// The text summary of a flight (its `Display` is what `rangedock report` prints).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub steplog: PathBuf,
    /// Step records read.
    pub records: usize,
    /// First to last record (s).
    pub duration_s: f64,
    pub truncated_tail: bool,
    pub phases: Vec<PhaseSpan>,
    /// Docking began (first record in phase "docking"), s since the service started.
    pub engaged_at_s: Option<f64>,
    /// First record in phase "docked".
    pub docked_at_s: Option<f64>,
    /// ξ when docked, or the last ξ if never docked (m): the law's own docking-error estimate.
    pub docked_xi_m: Option<f64>,
    /// The estimator's std of its landmark estimate at that moment (m), when it reports one.
    pub docked_std_m: Option<f64>,
    /// The estimated docking point then, local frame (m, NED).
    pub docking_point_m: Option<[f64; 3]>,
    pub failsafes: BTreeMap<String, FailsafeCount>,
    /// The service's counters in the last record.
    pub counters: Counters,
    pub max_commanded_speed_m_s: Option<f64>,
    pub truth: Option<TruthSummary>,
    /// Where the plot was written.
    pub plot: Option<PathBuf>,
}

fn opt_m(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.3} m"))
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "flight {}: {:.1} s, {} records{}",
            self.steplog.display(),
            self.duration_s,
            self.records,
            if self.truncated_tail {
                " (last line cut short: skipped)"
            } else {
                ""
            }
        )?;
        let phases: Vec<String> = self
            .phases
            .iter()
            .map(|p| {
                format!(
                    "{} {:.1}–{:.1} s ({:.1} s)",
                    p.phase,
                    p.start_s,
                    p.end_s,
                    p.end_s - p.start_s
                )
            })
            .collect();
        writeln!(f, "phases: {}", phases.join(", "))?;
        match (self.docked_at_s, self.engaged_at_s) {
            (Some(d), Some(e)) => {
                write!(f, "docked at {d:.1} s, {:.1} s after docking began", d - e)?
            }
            (Some(d), None) => write!(f, "docked at {d:.1} s")?,
            (None, Some(e)) => write!(f, "not docked (docking began at {e:.1} s); last")?,
            (None, None) => write!(f, "never docked; last")?,
        }
        write!(f, ": ξ = {}", opt_m(self.docked_xi_m))?;
        if let Some(std) = self.docked_std_m {
            write!(f, ", estimator std = {std:.3} m")?;
        }
        if let Some(p) = self.docking_point_m {
            write!(
                f,
                ", estimated docking point N {:.2} E {:.2} m (local)",
                p[0], p[1]
            )?;
        }
        writeln!(f)?;
        if self.failsafes.is_empty() {
            writeln!(f, "failsafes: none")?;
        } else {
            let list: Vec<String> = self
                .failsafes
                .iter()
                .map(|(name, c)| format!("{name} ×{} ({:.1} s)", c.episodes, c.seconds))
                .collect();
            writeln!(f, "failsafes: {}", list.join(", "))?;
        }
        let c = &self.counters;
        writeln!(
            f,
            "UWB: {} frames, {} errors, {} dropped, {} disconnects | MAVLink: {} received, {} parse errors, {} send drops | records dropped: {}",
            c.uwb_frames,
            c.uwb_errors,
            c.uwb_dropped,
            c.uwb_disconnects,
            c.link_rx,
            c.link_parse_errors,
            c.link_tx_dropped,
            c.records_dropped
        )?;
        if let Some(t) = &self.truth {
            writeln!(
                f,
                "truth: distance to the docking point {} when docked, {} at the end; estimated docking point off by {} when docked",
                opt_m(t.docked_error_m),
                opt_m(t.final_error_m),
                opt_m(t.docked_estimate_error_m)
            )?;
        }
        if let Some(p) = &self.plot {
            writeln!(f, "plot: {}", p.display())?;
        }
        Ok(())
    }
}

/// Per-record quantities the summary and the plot share.
struct Flight {
    dimension: Dimension,
    /// x* (m, NED), when the mission is known.
    offset_m: Option<[f64; 3]>,
    max_speed_m_s: Option<f64>,
    docked_threshold_m: Option<f64>,
    records: Vec<StepRecord>,
    /// Measured velocity at each record (the last one reported so far).
    velocity_m_s: Vec<Option<[f64; 3]>>,
    /// SITL time of each record, from the autopilot's `time_boot_ms`.
    sitl_t_s: Vec<Option<f64>>,
    spans: Vec<PhaseSpan>,
    failsafe_spans: Vec<PhaseSpan>,
    truth: Option<TruthFrame>,
}

/// The ground truth moved into the local frame.
struct TruthFrame {
    /// (SITL time, true local position).
    rows: Vec<(f64, [f64; 3])>,
    /// True docking point, local frame.
    target_m: [f64; 3],
    /// True anchor, local frame.
    anchor_m: [f64; 3],
}

impl TruthFrame {
    /// True local position at SITL time `t` (linear between rows, held at the ends).
    fn at(&self, t: f64) -> Option<[f64; 3]> {
        let i = self.rows.partition_point(|(rt, _)| *rt < t);
        match (
            i.checked_sub(1).and_then(|j| self.rows.get(j)),
            self.rows.get(i),
        ) {
            (Some(&(t0, a)), Some(&(t1, b))) if t1 > t0 => {
                let w = (t - t0) / (t1 - t0);
                Some([0, 1, 2].map(|k| a[k] + w * (b[k] - a[k])))
            }
            (_, Some(&(_, b))) => Some(b),
            (Some(&(_, a)), None) => Some(a),
            (None, None) => None,
        }
    }
}

fn norm(v: &[f64; 3], dimension: Dimension) -> f64 {
    let n = dimension.n();
    v[..n].iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Consecutive records with the same label, as spans from the first record's time to the next
/// span's first record (the last span ends at the last record).
fn spans_of(
    records: &[StepRecord],
    label: impl Fn(&StepRecord) -> Option<String>,
) -> Vec<PhaseSpan> {
    let mut spans: Vec<PhaseSpan> = Vec::new();
    let mut open: Option<PhaseSpan> = None;
    for r in records {
        let l = label(r);
        if open.as_ref().map(|s| &s.phase) != l.as_ref() {
            if let Some(mut s) = open.take() {
                s.end_s = r.t_s;
                spans.push(s);
            }
            open = l.map(|phase| PhaseSpan {
                phase,
                start_s: r.t_s,
                end_s: r.t_s,
            });
        }
    }
    if let (Some(mut s), Some(last)) = (open, records.last()) {
        s.end_s = last.t_s;
        spans.push(s);
    }
    spans
}

impl Flight {
    fn new(log: FlightLog, options: &FlightOptions) -> Result<Self, FlightReportError> {
        let dimension = log
            .mission
            .as_ref()
            .map_or(Dimension::Two, |m| m.dimension());
        let offset_m = log.mission.as_ref().map(|m| {
            let o = m.docking.offset_m;
            [o.x, o.y, o.z]
        });
        let mut velocity = None;
        let mut clock_offset = None;
        let mut system_id = None;
        let mut velocity_m_s = Vec::with_capacity(log.records.len());
        let mut sitl_t_s = Vec::with_capacity(log.records.len());
        for r in &log.records {
            for e in r.input.iter().flat_map(|i| &i.events) {
                if let VehicleEvent::Position {
                    system_id: id,
                    time_boot_ms,
                    velocity_m_s,
                    ..
                } = e.event
                {
                    velocity = Some(velocity_m_s);
                    clock_offset = Some(f64::from(time_boot_ms) / 1000.0 - e.at_s);
                    system_id.get_or_insert(id);
                }
            }
            velocity_m_s.push(velocity);
            sitl_t_s.push(clock_offset.map(|o| r.t_s + o));
        }
        let truth = match &options.truth {
            None => None,
            Some(path) => {
                let landmark = options
                    .landmark_m
                    .or_else(|| {
                        log.mission
                            .as_ref()
                            .and_then(|m| m.sim.as_ref())
                            .map(|s| [s.landmark_m.x, s.landmark_m.y, s.landmark_m.z])
                    })
                    .ok_or_else(|| {
                        FlightReportError::Options(
                            "--truth needs the anchor's true position: pass --landmark-m N,E,D (the SITL's --landmark-m)"
                                .to_owned(),
                        )
                    })?;
                let offset = offset_m.ok_or_else(|| {
                    FlightReportError::Options(
                        "--truth needs x*, but the log's mission does not load".to_owned(),
                    )
                })?;
                let rows = read_truth(path, u32::from(system_id.unwrap_or(1)))?;
                // The local frame's origin is where the vehicle stood when the SITL started.
                let start = rows[0].position_m;
                let anchor_m = sub(&landmark, &start);
                let target_m = [0, 1, 2].map(|k| anchor_m[k] + offset[k]);
                Some(TruthFrame {
                    rows: rows
                        .iter()
                        .map(|r| (r.t_s, sub(&r.position_m, &start)))
                        .collect(),
                    target_m,
                    anchor_m,
                })
            }
        };
        let spans = spans_of(&log.records, |r| Some(r.phase.clone()));
        let failsafe_spans = spans_of(&log.records, |r| r.failsafe.clone());
        Ok(Self {
            dimension,
            offset_m,
            max_speed_m_s: log.mission.as_ref().map(|m| m.docking.gains.max_speed_m_s),
            docked_threshold_m: log.mission.as_ref().map(|m| m.service.docked_threshold_m),
            records: log.records,
            velocity_m_s,
            sitl_t_s,
            spans,
            failsafe_spans,
            truth,
        })
    }

    /// The estimated docking point p − q̂ at record `i` (local frame).
    fn docking_point(&self, i: usize) -> Option<[f64; 3]> {
        let r = &self.records[i];
        Some(sub(&r.p_m?, &r.q_hat_m?))
    }

    fn commanded_speed(&self, i: usize) -> Option<f64> {
        self.records[i].sent_m_s.map(|v| norm(&v, self.dimension))
    }

    fn measured_speed(&self, i: usize) -> Option<f64> {
        self.velocity_m_s[i].map(|v| norm(&v, self.dimension))
    }

    /// True distance to the docking point at record `i`.
    fn true_error(&self, i: usize) -> Option<f64> {
        let truth = self.truth.as_ref()?;
        let p = truth.at(self.sitl_t_s[i]?)?;
        Some(norm(&sub(&p, &truth.target_m), self.dimension))
    }

    /// Distance between the estimated and the true docking point at record `i`.
    fn estimate_error(&self, i: usize) -> Option<f64> {
        let truth = self.truth.as_ref()?;
        Some(norm(
            &sub(&self.docking_point(i)?, &truth.target_m),
            self.dimension,
        ))
    }

    fn summary(&self, steplog: &Path, truncated_tail: bool) -> Summary {
        let records = &self.records;
        let t0 = records.first().map_or(0.0, |r| r.t_s);
        let t1 = records.last().map_or(0.0, |r| r.t_s);
        let first_in = |phase: &str| records.iter().position(|r| r.phase == phase);
        let docked = first_in("docked");
        let estimate_at = docked.or_else(|| records.iter().rposition(|r| r.xi_m.is_some()));
        let mut failsafes: BTreeMap<String, FailsafeCount> = BTreeMap::new();
        for s in &self.failsafe_spans {
            let c = failsafes.entry(s.phase.clone()).or_default();
            c.episodes += 1;
            c.seconds += s.end_s - s.start_s;
        }
        let truth = self.truth.as_ref().map(|_| TruthSummary {
            docked_error_m: docked.and_then(|i| self.true_error(i)),
            final_error_m: records
                .len()
                .checked_sub(1)
                .and_then(|i| self.true_error(i)),
            docked_estimate_error_m: docked.and_then(|i| self.estimate_error(i)),
        });
        Summary {
            steplog: steplog.to_owned(),
            records: records.len(),
            duration_s: t1 - t0,
            truncated_tail,
            phases: self.spans.clone(),
            engaged_at_s: first_in("docking").map(|i| records[i].t_s),
            docked_at_s: docked.map(|i| records[i].t_s),
            docked_xi_m: estimate_at.and_then(|i| records[i].xi_m),
            docked_std_m: estimate_at.and_then(|i| records[i].landmark_std_m),
            docking_point_m: estimate_at.and_then(|i| self.docking_point(i)),
            failsafes,
            counters: records
                .iter()
                .rev()
                .find_map(|r| r.input.as_ref().map(|i| i.counters))
                .unwrap_or_default(),
            max_commanded_speed_m_s: (0..records.len())
                .filter_map(|i| self.commanded_speed(i))
                .reduce(f64::max),
            truth,
            plot: None,
        }
    }
}

/// Reads the step log at `steps_path`, draws the flight as SVG at `out_path` and returns the
/// summary (its `Display` is the operator's text summary; its `plot` field is `out_path`).
///
/// This is the call for `rangedock demo` and other tools: no ground truth is needed. To add
/// the SITL's truth, or to skip the plot, use [`report_flight`].
///
/// Errors: the log cannot be read ([`FlightReportError::Read`]), a line other than a cut-short
/// last one does not parse ([`FlightReportError::Malformed`], with its 1-based line number),
/// the log holds no records ([`FlightReportError::NoRecords`]), or the SVG cannot be written
/// ([`FlightReportError::Write`]). It never panics on a bad file.
pub fn plot_flight(steps_path: &Path, out_path: &Path) -> Result<Summary, FlightReportError> {
    report_flight(steps_path, Some(out_path), &FlightOptions::default())
}

/// [`plot_flight`] with options; `out_path = None` only summarises.
pub fn report_flight(
    steps_path: &Path,
    out_path: Option<&Path>,
    options: &FlightOptions,
) -> Result<Summary, FlightReportError> {
    let log = read_step_log(steps_path)?;
    let truncated = log.truncated_tail;
    let flight = Flight::new(log, options)?;
    let mut summary = flight.summary(steps_path, truncated);
    if let Some(out) = out_path {
        let title = format!(
            "rangedock flight {}",
            steps_path
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
        );
        draw(&flight, &summary, &title, out).map_err(plot_error(out))?;
        super::tidy_svg(out)?;
        summary.plot = Some(out.to_owned());
    }
    Ok(summary)
}

/// Parses `N,E,D` (or `N,E`: D = 0), metres.
pub fn parse_position(text: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{text:?}: {e}"))?;
    match v.as_slice() {
        [n, e] if n.is_finite() && e.is_finite() => Ok([*n, *e, 0.0]),
        [n, e, d] if n.is_finite() && e.is_finite() && d.is_finite() => Ok([*n, *e, *d]),
        _ => Err(format!("{text:?}: expected N,E or N,E,D in metres")),
    }
}

// ---------------------------------------------------------------------------------------------
// Drawing.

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

fn draw(flight: &Flight, summary: &Summary, title: &str, out: &Path) -> Result<(), String> {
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
        draw_range(flight, range, t0..t1)?;
        draw_error(flight, error, t0..t1)?;
        draw_speed(flight, speed, t0..t1)?;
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

fn draw_map<DB: DrawingBackend>(
    flight: &Flight,
    area: &DrawingArea<DB, Shift>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let records = &flight.records;
    let path: Vec<(f64, f64)> = records
        .iter()
        .filter_map(|r| r.p_m.map(|p| (p[1], p[0])))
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
        .find(|r| r.phase == "docking")
        .and_then(|r| r.p_m);
    // Axes: the path, the final estimates and the truth; early wild estimates may fall outside.
    let mut points: Vec<(f64, f64)> = path.clone();
    points.extend(
        final_estimate
            .iter()
            .chain(anchor_estimate.iter())
            .map(|p| (p[1], p[0])),
    );
    if let Some(t) = &flight.truth {
        points.extend(t.rows.iter().map(|(_, p)| (p[1], p[0])));
        points.extend([t.target_m, t.anchor_m].iter().map(|p| (p[1], p[0])));
    }
    if points.is_empty() {
        points.push((0.0, 0.0));
    }
    let east = super::padded_range(points.iter().map(|p| p.0));
    let north = super::padded_range(points.iter().map(|p| p.1));
    let (w, h) = area.dim_in_pixel();
    // Plot area: the panel less margins (15 each side), label areas and the caption.
    let (east, north) = equal_scale(
        east,
        north,
        f64::from(w.saturating_sub(30 + 60)),
        f64::from(h.saturating_sub(30 + 45 + 30)),
    );
    let mut chart = ChartBuilder::on(area)
        .caption("flown path, local frame (m)", (FONT, 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(east.clone(), north.clone())
        .map_err(s)?;
    chart
        .configure_mesh()
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .x_desc("east (m)")
        .y_desc("north (m)")
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(s)?;
    let inside = |p: &(f64, f64)| east.contains(&p.0) && north.contains(&p.1);
    if let Some(t) = &flight.truth {
        chart
            .draw_series(LineSeries::new(
                t.rows.iter().map(|(_, p)| (p[1], p[0])),
                TRUTH_COLOR.stroke_width(1),
            ))
            .map_err(s)?
            .label("true path (SITL)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], TRUTH_COLOR));
    }
    chart
        .draw_series(LineSeries::new(
            path.iter().copied(),
            PATH_COLOR.stroke_width(2),
        ))
        .map_err(s)?
        .label("flown path (autopilot estimate)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], PATH_COLOR.stroke_width(2)));
    let n = records.len().max(2) as f64 - 1.0;
    chart
        .draw_series(
            estimates
                .iter()
                .map(|(i, p)| ((p[1], p[0]), *i))
                .filter(|(p, _)| inside(p))
                .map(|(p, i)| Circle::new(p, 2, estimate_shade(i as f64 / n).filled())),
        )
        .map_err(s)?
        .label("estimated docking point over time (light = early)")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, estimate_shade(0.5).filled()));
    if let Some(p) = path.first() {
        chart
            .draw_series([Circle::new(*p, 6, BLACK.stroke_width(2))])
            .map_err(s)?
            .label("start")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
    }
    if let Some(p) = engage {
        chart
            .draw_series([TriangleMarker::new((p[1], p[0]), 9, PATH_COLOR.filled())])
            .map_err(s)?
            .label("engage point (docking began)")
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, PATH_COLOR.filled()));
    }
    if let Some(p) = final_estimate {
        chart
            .draw_series([Circle::new((p[1], p[0]), 9, ESTIMATE_COLOR.stroke_width(3))])
            .map_err(s)?
            .label("final estimated docking point")
            .legend(|(x, y)| Circle::new((x + 10, y), 6, ESTIMATE_COLOR.stroke_width(2)));
    }
    if let Some(p) = anchor_estimate {
        chart
            .draw_series([Cross::new((p[1], p[0]), 8, ESTIMATE_COLOR.stroke_width(2))])
            .map_err(s)?
            .label("estimated anchor (docking point − x*)")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, ESTIMATE_COLOR.stroke_width(2)));
    }
    if let Some(t) = &flight.truth {
        chart
            .draw_series([Cross::new(
                (t.anchor_m[1], t.anchor_m[0]),
                8,
                BLACK.stroke_width(2),
            )])
            .map_err(s)?
            .label("true anchor (SITL)")
            .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
        chart
            .draw_series([Rectangle::new(
                [
                    (t.target_m[1] - 0.15, t.target_m[0] - 0.15),
                    (t.target_m[1] + 0.15, t.target_m[0] + 0.15),
                ],
                BLACK.stroke_width(2),
            )])
            .map_err(s)?
            .label("true docking point (SITL)")
            .legend(|(x, y)| {
                Rectangle::new([(x + 5, y - 5), (x + 15, y + 5)], BLACK.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(s)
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
    let mut seen: Vec<&str> = Vec::new();
    for span in &flight.spans {
        if !seen.contains(&span.phase.as_str()) {
            seen.push(&span.phase);
        }
    }
    for phase in &seen {
        let total: f64 = flight
            .spans
            .iter()
            .filter(|p| p.phase == *phase)
            .map(|p| p.end_s - p.start_s)
            .sum();
        area.draw(&Rectangle::new(
            [(10, y - 2), (34, y + 16)],
            phase_color(phase).mix(0.6).filled(),
        ))
        .map_err(s)?;
        area.draw_text(&format!("{phase}: {total:.1} s"), &text, (44, y))
            .map_err(s)?;
        y += 24;
    }
    area.draw(&Rectangle::new(
        [(10, y - 2), (34, y + 16)],
        FAILSAFE.mix(0.5).filled(),
    ))
    .map_err(s)?;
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
    area.draw_text(&failsafes, &text, (44, y)).map_err(s)?;
    y += 44;
    area.draw_text("summary", &bold, (10, y)).map_err(s)?;
    y += 28;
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
    for line in lines {
        area.draw_text(&line, &text, (10, y)).map_err(s)?;
        y += 24;
    }
    Ok(())
}

type TimeChart<'a, DB, Y> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>;

/// Phase spans behind, failsafe spans over the whole height of a time panel.
fn shade<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut TimeChart<'a, DB, Y>,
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
    chart: &mut TimeChart<'a, DB, Y>,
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

/// A dashed horizontal line at `value` across the time axis `t`, with its legend entry.
fn level<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut TimeChart<'a, DB, Y>,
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
    chart: &mut TimeChart<'a, DB, Y>,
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
) -> Result<TimeChart<'a, DB, R::CoordDescType>, String>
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

fn axis_max(values: impl Iterator<Item = f64>, floor: f64) -> f64 {
    values.filter(|v| v.is_finite()).fold(floor, f64::max) * 1.12
}

fn draw_range<DB: DrawingBackend>(
    flight: &Flight,
    area: &DrawingArea<DB, Shift>,
    t: std::ops::Range<f64>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let records = &flight.records;
    let measured: Vec<(f64, Option<f64>)> = records
        .iter()
        .map(|r| {
            (
                r.t_s,
                r.input.as_ref().and_then(|i| i.range).map(|g| g.range_m),
            )
        })
        .collect();
    let fed: Vec<(f64, Option<f64>)> = records.iter().map(|r| (r.t_s, r.d_m)).collect();
    let target = flight.offset_m.map(|o| norm(&o, flight.dimension));
    let hi = axis_max(
        measured
            .iter()
            .chain(&fed)
            .filter_map(|(_, v)| *v)
            .chain(target),
        1.0,
    );
    let mut chart = time_chart(area, "range to the anchor (m)", t.clone(), 0.0..hi)?;
    chart
        .configure_mesh()
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .x_desc("time since the service started (s)")
        .y_desc("range (m)")
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(s)?;
    shade(&mut chart, flight, 0.0, hi)?;
    line(
        &mut chart,
        measured,
        PATH_COLOR.stroke_width(1),
        "measured (tag)",
    )?;
    line(
        &mut chart,
        fed,
        BLACK.stroke_width(2),
        "fed to the law (horizontal in 2-D)",
    )?;
    if let Some(r) = target {
        level(
            &mut chart,
            &t,
            r,
            ESTIMATE_COLOR.stroke_width(1),
            "‖x*‖: the range once docked",
        )?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight)
}

fn draw_error<DB: DrawingBackend>(
    flight: &Flight,
    area: &DrawingArea<DB, Shift>,
    t: std::ops::Range<f64>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let records = &flight.records;
    let n = records.len();
    let xi: Vec<(f64, Option<f64>)> = records.iter().map(|r| (r.t_s, r.xi_m)).collect();
    let std: Vec<(f64, Option<f64>)> = records.iter().map(|r| (r.t_s, r.landmark_std_m)).collect();
    let estimate: Vec<(f64, Option<f64>)> = (0..n)
        .map(|i| (records[i].t_s, flight.estimate_error(i)))
        .collect();
    let truth: Vec<(f64, Option<f64>)> = (0..n)
        .map(|i| (records[i].t_s, flight.true_error(i)))
        .collect();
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
        area,
        "estimate error (m, log scale)",
        t.clone(),
        (lo..hi).log_scale(),
    )?;
    chart
        .configure_mesh()
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .x_desc("time since the service started (s)")
        .y_desc("error (m)")
        .y_label_formatter(&|v| format!("{v}"))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(s)?;
    shade(&mut chart, flight, lo, hi)?;
    let positive = |v: Vec<(f64, Option<f64>)>| {
        v.into_iter()
            .map(|(t, v)| (t, v.map(|v| v.max(lo))))
            .collect::<Vec<_>>()
    };
    line(
        &mut chart,
        positive(xi),
        XI_COLOR.stroke_width(2),
        "ξ, the law's error indicator (12)",
    )?;
    line(
        &mut chart,
        positive(std),
        STD_COLOR.stroke_width(2),
        "estimator std of the anchor estimate",
    )?;
    line(
        &mut chart,
        positive(estimate),
        ESTIMATE_COLOR.stroke_width(2),
        "true error of the estimated docking point",
    )?;
    line(
        &mut chart,
        positive(truth),
        DISTANCE_COLOR.stroke_width(2),
        "true distance to the docking point",
    )?;
    if let Some(d) = flight.docked_threshold_m {
        level(
            &mut chart,
            &t,
            d,
            BLACK.stroke_width(1),
            "docked threshold on ξ",
        )?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerLeft)
}

fn draw_speed<DB: DrawingBackend>(
    flight: &Flight,
    area: &DrawingArea<DB, Shift>,
    t: std::ops::Range<f64>,
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let records = &flight.records;
    let n = records.len();
    let commanded: Vec<(f64, Option<f64>)> = (0..n)
        .map(|i| (records[i].t_s, flight.commanded_speed(i)))
        .collect();
    let measured: Vec<(f64, Option<f64>)> = (0..n)
        .map(|i| (records[i].t_s, flight.measured_speed(i)))
        .collect();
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
    let mut chart = time_chart(area, caption, t.clone(), 0.0..hi)?;
    chart
        .configure_mesh()
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .x_desc("time since the service started (s)")
        .y_desc("speed (m/s)")
        .light_line_style(RGBColor(244, 244, 244))
        .draw()
        .map_err(s)?;
    shade(&mut chart, flight, 0.0, hi)?;
    line(
        &mut chart,
        measured,
        PATH_COLOR.stroke_width(2),
        "measured (autopilot)",
    )?;
    line(
        &mut chart,
        commanded,
        ESTIMATE_COLOR.stroke_width(1),
        "commanded (setpoint sent)",
    )?;
    if let Some(u) = flight.max_speed_m_s {
        level(
            &mut chart,
            &t,
            u,
            BLACK.stroke_width(1),
            "U, the speed bound",
        )?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerMiddle)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn truth_is_interpolated_between_rows_and_held_at_the_ends() {
        let t = TruthFrame {
            rows: vec![(0.0, [0.0, 0.0, 0.0]), (1.0, [2.0, 4.0, 0.0])],
            target_m: [0.0; 3],
            anchor_m: [0.0; 3],
        };
        assert_eq!(t.at(0.5), Some([1.0, 2.0, 0.0]));
        assert_eq!(t.at(-1.0), Some([0.0, 0.0, 0.0]));
        assert_eq!(t.at(3.0), Some([2.0, 4.0, 0.0]));
    }

    #[test]
    fn positions_parse_with_two_or_three_components() {
        assert_eq!(parse_position("5,5"), Ok([5.0, 5.0, 0.0]));
        assert_eq!(parse_position(" 1, -2 ,3"), Ok([1.0, -2.0, 3.0]));
        assert!(parse_position("1").is_err());
        assert!(parse_position("1,x").is_err());
        assert!(parse_position("1,NaN").is_err());
    }
}
