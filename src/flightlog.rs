//! Flight records: the step log (JSON lines, one per control period, flushed every line) and the
//! telemetry log in the `.tlog` format MAVProxy writes (each frame preceded by a big-endian u64
//! of microseconds since the Unix epoch), readable by pymavlink's `mavlogdump.py`.
//!
//! The step log's first line is a header holding the mission text, so `rangedock replay` can
//! rebuild the exact docking law and re-run it on the recorded inputs.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use serde::{Deserialize, Serialize};

use crate::docking::{Docking, StepInput};
use crate::geometry::Ned;
use crate::mission::Mission;

/// Errors of the flight records.
#[derive(Debug, thiserror::Error)]
pub enum FlightLogError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Format {
        path: String,
        line: usize,
        message: String,
    },
}

/// The first line of a step log.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepLogHeader {
    pub rangedock_version: String,
    /// The mission file's text.
    pub mission_toml: String,
    /// `--set` overrides applied to it.
    pub overrides: Vec<String>,
}

/// One control period.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    /// Seconds since the service started.
    pub t_s: f64,
    /// Core step index k, when the core was stepped this period.
    pub k: Option<u64>,
    /// Range fed to the core (m, after removing the vertical separation in 2-D).
    pub d_m: Option<f64>,
    /// Whether that range was a new sample.
    pub range_is_new: Option<bool>,
    /// Local position estimate (m, NED).
    pub p_m: Option<[f64; 3]>,
    /// φ fed to the core (m, NED).
    pub phi_m: Option<[f64; 3]>,
    /// q̂ (m).
    pub q_hat_m: Option<[f64; 3]>,
    /// The core's ū (m/s).
    pub u_bar_m_s: Option<[f64; 3]>,
    /// What was actually sent (m/s), if anything.
    pub sent_m_s: Option<[f64; 3]>,
    pub xi_m: Option<f64>,
    pub phase: String,
    pub failsafe: Option<String>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> FlightLogError + '_ {
    move |source| FlightLogError::Io {
        path: path.display().to_string(),
        source,
    }
}

pub fn array(v: &Ned) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Writer of the step log.
pub struct StepLog {
    path: PathBuf,
    out: BufWriter<File>,
}

impl StepLog {
    pub fn create(path: &Path, header: &StepLogHeader) -> Result<Self, FlightLogError> {
        let file = File::create(path).map_err(io(path))?;
        let mut log = Self {
            path: path.to_owned(),
            out: BufWriter::new(file),
        };
        log.write_json(&serde_json::json!({ "header": header }))?;
        Ok(log)
    }

    fn write_json(&mut self, value: &serde_json::Value) -> Result<(), FlightLogError> {
        let path = self.path.clone();
        writeln!(self.out, "{value}").map_err(io(&path))?;
        // One line per period, flushed: a crash loses at most the period in flight.
        self.out.flush().map_err(io(&path))
    }

    pub fn write(&mut self, record: &StepRecord) -> Result<(), FlightLogError> {
        let value = serde_json::to_value(record).map_err(|e| FlightLogError::Format {
            path: self.path.display().to_string(),
            line: 0,
            message: e.to_string(),
        })?;
        self.write_json(&value)
    }
}

/// Writer of the telemetry log.
pub struct TelemetryLog {
    out: BufWriter<File>,
    epoch: std::time::SystemTime,
    started: std::time::Instant,
    scratch: Vec<u8>,
    /// Write errors so far (recording never stops the flight).
    pub errors: u64,
}

impl TelemetryLog {
    pub fn create(path: &Path) -> Result<Self, FlightLogError> {
        let file = File::create(path).map_err(io(path))?;
        Ok(Self {
            out: BufWriter::new(file),
            epoch: std::time::SystemTime::now(),
            started: std::time::Instant::now(),
            scratch: Vec::with_capacity(300),
            errors: 0,
        })
    }

    /// Appends one frame (as MAVLink 2) and flushes.
    pub fn record(&mut self, header: MavHeader, message: &MavMessage) {
        let now = self.epoch + self.started.elapsed();
        let micros = now
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        self.scratch.clear();
        if mavlink::write_versioned_msg(&mut self.scratch, MavlinkVersion::V2, header, message)
            .is_err()
        {
            self.errors += 1;
            return;
        }
        let ok = self.out.write_all(&micros.to_be_bytes()).is_ok()
            && self.out.write_all(&self.scratch).is_ok()
            && self.out.flush().is_ok();
        if !ok {
            self.errors += 1;
        }
    }
}

/// Result of replaying a step log.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Core steps re-run.
    pub steps: u64,
    /// Steps whose ū differs from the recorded one (bit for bit).
    pub mismatches: u64,
    /// The first mismatch: (k, recorded, replayed).
    pub first_mismatch: Option<(u64, [f64; 3], [f64; 3])>,
}

/// Re-runs the docking core on the inputs a step log recorded and compares every ū.
pub fn replay(path: &Path) -> Result<ReplayReport, FlightLogError> {
    let file = File::open(path).map_err(io(path))?;
    let format = |line: usize, message: String| FlightLogError::Format {
        path: path.display().to_string(),
        line,
        message,
    };
    let mut lines = BufReader::new(file).lines();
    let first = lines
        .next()
        .ok_or_else(|| format(1, "empty log".to_owned()))?
        .map_err(io(path))?;
    let header: serde_json::Value =
        serde_json::from_str(&first).map_err(|e| format(1, e.to_string()))?;
    let header: StepLogHeader = serde_json::from_value(header["header"].clone())
        .map_err(|e| format(1, format!("not a step-log header: {e}")))?;
    let mission = mission_from_header(&header).map_err(|e| format(1, e))?;
    let mut law = Docking::new(mission.docking, mission.estimator);
    let mut report = ReplayReport {
        steps: 0,
        mismatches: 0,
        first_mismatch: None,
    };
    for (index, line) in lines.enumerate() {
        let number = index + 2;
        let line = line.map_err(io(path))?;
        if line.trim().is_empty() {
            continue;
        }
        let record: StepRecord =
            serde_json::from_str(&line).map_err(|e| format(number, e.to_string()))?;
        let (Some(k), Some(d), Some(phi), Some(recorded)) =
            (record.k, record.d_m, record.phi_m, record.u_bar_m_s)
        else {
            continue;
        };
        let output = law
            .step(StepInput {
                range_m: d,
                displacement_m: Ned::new(phi[0], phi[1], phi[2]),
                range_is_new: record.range_is_new.unwrap_or(true),
            })
            .map_err(|e| format(number, e.to_string()))?;
        if output.step != k {
            return Err(format(
                number,
                format!("step {k} replayed as {}", output.step),
            ));
        }
        report.steps += 1;
        let replayed = array(&output.velocity_m_s);
        if replayed != recorded {
            report.mismatches += 1;
            report.first_mismatch.get_or_insert((k, recorded, replayed));
        }
    }
    Ok(report)
}

fn mission_from_header(header: &StepLogHeader) -> Result<Mission, String> {
    Mission::from_toml_with_overrides(&header.mission_toml, &header.overrides)
        .map_err(|e| e.to_string())
}
