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

use serde::Serialize;

use super::{ReportError, plot_error};
use crate::autopilot::VehicleEvent;
use crate::flightlog::{StepLogHeader, StepRecord};
use crate::geometry::Dimension;
use crate::mission::Mission;
use crate::service::control::Counters;
use draw::draw;

mod draw;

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

impl Summary {
    /// The `phases:` line.
    fn fmt_phases(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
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
        Ok(())
    }

    /// The line on docking: when, ξ, the estimator's std and the estimated docking point.
    fn fmt_docking(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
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
        Ok(())
    }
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
        self.fmt_phases(f)?;
        self.fmt_docking(f)?;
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
    /// The SITL's truth file at `path` for the vehicle `system_id`, moved into the local frame
    /// of `log`: the anchor at `landmark_m` (else the log's simulated one), x* = `offset_m`.
    fn read(
        path: &Path,
        landmark_m: Option<[f64; 3]>,
        log: &FlightLog,
        offset_m: Option<[f64; 3]>,
        system_id: u8,
    ) -> Result<Self, FlightReportError> {
        let landmark = landmark_m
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
        let rows = read_truth(path, u32::from(system_id))?;
        // The local frame's origin is where the vehicle stood when the SITL started.
        let start = rows[0].position_m;
        let anchor_m = sub(&landmark, &start);
        let target_m = [0, 1, 2].map(|k| anchor_m[k] + offset[k]);
        Ok(Self {
            rows: rows
                .iter()
                .map(|r| (r.t_s, sub(&r.position_m, &start)))
                .collect(),
            target_m,
            anchor_m,
        })
    }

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
            Some(path) => Some(TruthFrame::read(
                path,
                options.landmark_m,
                &log,
                offset_m,
                system_id.unwrap_or(1),
            )?),
        };
        let spans = spans_of(&log.records, |r| Some(r.phase.name().to_owned()));
        let failsafe_spans = spans_of(&log.records, |r| r.failsafe.map(|f| f.name().to_owned()));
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
        let first_in = |phase: &str| records.iter().position(|r| r.phase.name() == phase);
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

#[cfg(test)]
mod tests;
