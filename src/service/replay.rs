//! `rangedock replay`: the mission controller re-run on the inputs a step log recorded, every
//! message it sends compared with what was sent, bit for bit.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use super::control::MissionControl;
use crate::flightlog::{FlightLogError, StepLogHeader, StepRecord, io};
use crate::mission::Mission;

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
    /// The last line had no newline and did not parse: a record cut short by a process killed
    /// while writing it. It was skipped; any other line that does not parse is an error.
    pub truncated_tail: bool,
}

/// Re-runs the mission controller on the inputs a step log recorded and compares everything it
/// sent, setpoints and commands, bit for bit (floats are logged in their shortest exact form).
pub fn replay(path: &Path) -> Result<ReplayReport, FlightLogError> {
    let file = File::open(path).map_err(io(path))?;
    replay_from(BufReader::new(file), path)
}

/// [`replay`] of a step log read from `reader`; `path` names it in errors. The last line may be
/// cut short (no newline, does not parse): it is skipped and flagged
/// ([`ReplayReport::truncated_tail`]).
pub fn replay_from(reader: impl BufRead, path: &Path) -> Result<ReplayReport, FlightLogError> {
    let format = |line: usize, message: String| FlightLogError::Format {
        path: path.display().to_string(),
        line,
        message,
    };
    // Lines with their ending: only the file's last bytes may be a record cut short.
    let mut reader = reader;
    let mut next_line = |buf: &mut String| -> Result<Option<bool>, FlightLogError> {
        buf.clear();
        match reader.read_line(buf).map_err(io(path))? {
            0 => Ok(None),
            _ => {
                let complete = buf.ends_with('\n');
                Ok(Some(complete))
            }
        }
    };
    let mut line = String::new();
    let Some(header_complete) = next_line(&mut line)? else {
        return Err(format(1, "empty log".to_owned()));
    };
    let header = parse_header(&line, header_complete).map_err(|e| format(1, e))?;
    let mut control = control_from_header(&header).map_err(|e| format(1, e))?;
    let mut report = ReplayReport {
        ticks: 0,
        core_steps: 0,
        mismatches: 0,
        first_mismatch: None,
        truncated_tail: false,
    };
    let as_json = |sent: &[super::control::Outgoing]| {
        serde_json::to_string(sent).unwrap_or_else(|e| format!("unserialisable: {e}"))
    };
    let mut number = 1;
    while let Some(complete) = next_line(&mut line)? {
        number += 1;
        if line.trim().is_empty() {
            continue;
        }
        let record: StepRecord = match serde_json::from_str(&line) {
            Ok(r) => r,
            // No newline: the end of the file, written by a process killed mid-write.
            Err(_) if !complete => {
                report.truncated_tail = true;
                break;
            }
            Err(e) => return Err(format(number, e.to_string())),
        };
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

/// The step log's first line: its header (`complete`: the line had its newline).
fn parse_header(line: &str, complete: bool) -> Result<StepLogHeader, String> {
    let header: serde_json::Value = serde_json::from_str(line).map_err(|e| {
        let cut = if complete { "" } else { " (cut short)" };
        format!("{e}{cut}")
    })?;
    serde_json::from_value(header["header"].clone())
        .map_err(|e| format!("not a step-log header: {e}"))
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
    let source = crate::mission::params::ParamSource {
        mission_toml: header.mission_toml.clone(),
        overrides: header.overrides.clone(),
        overlay: Vec::new(),
    };
    Mission::from_toml_with_overrides(&header.mission_toml, &header.overrides)
        .map(|mission| MissionControl::new(&mission).with_parameters(source, &mission))
        .map_err(|e| e.to_string())
}
