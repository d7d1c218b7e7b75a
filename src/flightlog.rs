//! Flight records: the step log (JSON lines, one per control period, flushed by the record writer
//! every quarter second) and the telemetry log in the `.tlog` format MAVProxy writes (each frame
//! preceded by a big-endian u64 of microseconds since the Unix epoch), readable by pymavlink's
//! `mavlogdump.py`.
//!
//! The step log's first line is a header holding the mission text, so `rangedock replay` can
//! rebuild the exact docking law and re-run it on the recorded inputs.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use serde::{Deserialize, Serialize};

use crate::mission::Mission;
use crate::service::control::MissionControl;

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
    /// Formation missions: the agent this service flew (`--agent`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<u32>,
}

pub use crate::service::control::StepRecord;

fn io(path: &Path) -> impl Fn(std::io::Error) -> FlightLogError + '_ {
    move |source| FlightLogError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Buffer of each log file: holds what the record writer drains at once (a quarter of a second
/// of 50 Hz step records with their inputs is some 20 KiB), so each drain is one `write(2)`.
const WRITE_BUFFER_BYTES: usize = 64 * 1024;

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
            out: BufWriter::with_capacity(WRITE_BUFFER_BYTES, file),
        };
        log.write_json(&serde_json::json!({ "header": header }))?;
        Ok(log)
    }

    fn write_json(&mut self, value: &serde_json::Value) -> Result<(), FlightLogError> {
        writeln!(self.out, "{value}").map_err(io(&self.path))?;
        self.flush()
    }

    /// Appends one record (buffered: call [`Self::flush`]; the record writer flushes after each
    /// drain of its queue, so a crash loses at most the records of one drain interval).
    pub fn write(&mut self, record: &StepRecord) -> Result<(), FlightLogError> {
        serde_json::to_writer(&mut self.out, record).map_err(|e| FlightLogError::Format {
            path: self.path.display().to_string(),
            line: 0,
            message: e.to_string(),
        })?;
        self.out.write_all(b"\n").map_err(io(&self.path))
    }

    pub fn flush(&mut self) -> Result<(), FlightLogError> {
        self.out.flush().map_err(io(&self.path))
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
            out: BufWriter::with_capacity(WRITE_BUFFER_BYTES, file),
            epoch: std::time::SystemTime::now(),
            started: std::time::Instant::now(),
            scratch: Vec::with_capacity(300),
            errors: 0,
        })
    }

    /// Appends one frame (as MAVLink 2) and flushes.
    pub fn record(&mut self, header: MavHeader, message: &MavMessage) {
        let now = self.epoch + self.started.elapsed();
        self.record_at(now, header, message);
        if self.out.flush().is_err() {
            self.errors += 1;
        }
    }

    /// Appends one frame stamped `at` (the time it crossed the link), without flushing.
    pub fn record_at(
        &mut self,
        at: std::time::SystemTime,
        header: MavHeader,
        message: &MavMessage,
    ) {
        let micros = at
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
            && self.out.write_all(&self.scratch).is_ok();
        if !ok {
            self.errors += 1;
        }
    }

    /// Flushes buffered frames to the file.
    pub fn flush(&mut self) {
        if self.out.flush().is_err() {
            self.errors += 1;
        }
    }
}

/// Result of replaying a step log.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Control periods re-run.
    pub ticks: u64,
    /// Periods in which the docking core stepped.
    pub core_steps: u64,
    /// Periods whose sent messages differ from the recorded ones (bit for bit).
    pub mismatches: u64,
    /// The first mismatch: (t_s, recorded, replayed), as JSON.
    pub first_mismatch: Option<(f64, String, String)>,
}

/// Re-runs the mission controller on the inputs a step log recorded and compares everything it
/// sent, setpoints and commands, bit for bit (floats are logged in their shortest exact form).
pub fn replay(path: &Path) -> Result<ReplayReport, FlightLogError> {
    let file = File::open(path).map_err(io(path))?;
    replay_from(BufReader::new(file), path)
}

/// [`replay`] of a step log read from `reader`; `path` names it in errors.
pub fn replay_from(reader: impl BufRead, path: &Path) -> Result<ReplayReport, FlightLogError> {
    let format = |line: usize, message: String| FlightLogError::Format {
        path: path.display().to_string(),
        line,
        message,
    };
    let mut lines = reader.lines();
    let first = lines
        .next()
        .ok_or_else(|| format(1, "empty log".to_owned()))?
        .map_err(io(path))?;
    let header: serde_json::Value =
        serde_json::from_str(&first).map_err(|e| format(1, e.to_string()))?;
    let header: StepLogHeader = serde_json::from_value(header["header"].clone())
        .map_err(|e| format(1, format!("not a step-log header: {e}")))?;
    let mut control = control_from_header(&header).map_err(|e| format(1, e))?;
    let mut report = ReplayReport {
        ticks: 0,
        core_steps: 0,
        mismatches: 0,
        first_mismatch: None,
    };
    let as_json = |sent: &[crate::service::control::Outgoing]| {
        serde_json::to_string(sent).unwrap_or_else(|e| format!("unserialisable: {e}"))
    };
    for (index, line) in lines.enumerate() {
        let number = index + 2;
        let line = line.map_err(io(path))?;
        if line.trim().is_empty() {
            continue;
        }
        let record: StepRecord =
            serde_json::from_str(&line).map_err(|e| format(number, e.to_string()))?;
        let Some(input) = record.input else {
            return Err(format(
                number,
                "the record has no inputs (written by a rangedock before 0.2?)".to_owned(),
            ));
        };
        let output = control.tick(input);
        report.ticks += 1;
        if output.record.k.is_some() {
            report.core_steps += 1;
        }
        if output.record.k != record.k {
            return Err(format(
                number,
                format!("step {:?} replayed as {:?}", record.k, output.record.k),
            ));
        }
        let (recorded, replayed) = (as_json(&record.sent), as_json(&output.sends));
        if recorded != replayed {
            report.mismatches += 1;
            report
                .first_mismatch
                .get_or_insert((record.t_s, recorded, replayed));
        }
    }
    Ok(report)
}

/// The controller the log was written by: a docking mission's, or the recorded agent's of a
/// formation mission.
fn control_from_header(header: &StepLogHeader) -> Result<MissionControl, String> {
    if let Some(agent) = header.agent {
        let (mission, index) = crate::formation::mission::FormationMission::from_toml_for_agent(
            &header.mission_toml,
            agent,
            &header.overrides,
        )
        .map_err(|e| e.to_string())?;
        return MissionControl::formation(&mission, index)
            .ok_or_else(|| format!("the mission has no agent {agent}"));
    }
    Mission::from_toml_with_overrides(&header.mission_toml, &header.overrides)
        .map(|mission| MissionControl::new(&mission))
        .map_err(|e| e.to_string())
}
