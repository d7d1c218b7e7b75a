//! Flight records: the step log (JSON lines, one per control period, written by the record writer
//! every quarter second) and the telemetry log in the `.tlog` format MAVProxy writes (each frame
//! preceded by a big-endian u64 of microseconds since the Unix epoch), readable by pymavlink's
//! `mavlogdump.py`. Both are [`RecordFile`]s: every record lands whole or is counted as lost,
//! also on a full disk.
//!
//! The step log's first line is a header holding the mission text, so `rangedock replay` can
//! rebuild the exact docking law and re-run it on the recorded inputs.

pub mod recorder;

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use serde::{Deserialize, Serialize};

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

pub use crate::vocabulary::period::StepRecord;

pub(crate) fn io(path: &Path) -> impl Fn(std::io::Error) -> FlightLogError + '_ {
    move |source| FlightLogError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// What one [`RecordFile::commit`] did.
#[derive(Debug, Default)]
pub struct Commit {
    /// Records now on disk, whole.
    pub written: u64,
    /// Records of the batch that are not on disk (none of their bytes remain in the file).
    pub lost: u64,
    /// Why the batch did not land whole.
    pub error: Option<std::io::Error>,
}

/// An append-only file of whole records. Records are serialised into a batch in memory and
/// written by [`Self::commit`] in one `write(2)` (more only after a short write). A record lands
/// whole or not at all: when a write fails or stops short (a full disk, `RLIMIT_FSIZE`, an I/O
/// error), the file is cut back to the end of the last whole record and the rest of the batch
/// is reported lost; the next commit tries again. If the file cannot be cut back, it is closed
/// for good and every later record is lost, so nothing is ever appended after a partial record.
///
/// Only a process killed inside a `write(2)` can leave a partial record, and only as the file's
/// last bytes (the readers skip it as "the last incomplete record").
pub struct RecordFile {
    path: PathBuf,
    file: Option<File>,
    /// Bytes of whole records in the file.
    len: u64,
    batch: Vec<u8>,
    /// End offset in `batch` of each queued record.
    ends: Vec<usize>,
}

impl RecordFile {
    pub fn create(path: &Path) -> Result<Self, FlightLogError> {
        let file = File::create(path).map_err(io(path))?;
        Ok(Self {
            path: path.to_owned(),
            file: Some(file),
            len: 0,
            batch: Vec::with_capacity(WRITE_BUFFER_BYTES),
            ends: Vec::new(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queues one record that `encode` appends to the buffer it is given; an encoding error
    /// queues nothing.
    pub fn push<E>(&mut self, encode: impl FnOnce(&mut Vec<u8>) -> Result<(), E>) -> Result<(), E> {
        let start = self.batch.len();
        match encode(&mut self.batch) {
            Ok(()) => {
                self.ends.push(self.batch.len());
                Ok(())
            }
            Err(e) => {
                self.batch.truncate(start);
                Err(e)
            }
        }
    }

    /// Records queued and not yet committed.
    pub fn pending(&self) -> usize {
        self.ends.len()
    }

    /// Writes the queued records; see the type's documentation for what a failure leaves.
    pub fn commit(&mut self) -> Commit {
        let queued = self.ends.len() as u64;
        if queued == 0 {
            return Commit::default();
        }
        let Some(file) = self.file.as_mut() else {
            self.batch.clear();
            self.ends.clear();
            return Commit {
                written: 0,
                lost: queued,
                error: Some(std::io::Error::other(
                    "closed after a partial record could not be removed",
                )),
            };
        };
        let mut done = 0;
        let mut error = None;
        while done < self.batch.len() {
            match file.write(&self.batch[done..]) {
                Ok(0) => {
                    error = Some(std::io::Error::from(std::io::ErrorKind::WriteZero));
                    break;
                }
                Ok(n) => done += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    error = Some(e);
                    break;
                }
            }
        }
        let whole = self.ends.partition_point(|&end| end <= done);
        let whole_bytes = whole.checked_sub(1).map_or(0, |i| self.ends[i]);
        if whole_bytes < done {
            // Part of a record landed: cut it off, and continue from the last whole record.
            let keep = self.len + whole_bytes as u64;
            let cut = file
                .set_len(keep)
                .and_then(|()| file.seek(SeekFrom::Start(keep)).map(|_| ()));
            if cut.is_err() {
                self.file = None;
            }
        }
        self.len += whole_bytes as u64;
        self.batch.clear();
        self.ends.clear();
        Commit {
            written: whole as u64,
            lost: queued - whole as u64,
            error,
        }
    }
}

/// Initial batch buffer of each log file: holds what the record writer drains at once (a
/// quarter of a second of 50 Hz step records with their inputs is some 20 KiB), so each drain
/// is one `write(2)`.
const WRITE_BUFFER_BYTES: usize = 64 * 1024;

/// Writer of the step log: one JSON object per line, each line whole or not at all.
///
/// The step log is a prefix of the flight: once a record is lost (the disk refused it, or
/// [`Self::mark_gap`]), nothing more is appended, so every line it holds replays in order.
/// Later records are reported lost.
pub struct StepLog {
    file: RecordFile,
    closed: bool,
    /// Stop once what is queued is written.
    closed_after_pending: bool,
}

impl StepLog {
    /// Creates the file and writes the header line.
    pub fn create(path: &Path, header: &StepLogHeader) -> Result<Self, FlightLogError> {
        let mut file = RecordFile::create(path)?;
        let header = serde_json::json!({ "header": header });
        let _ = file.push(|out| {
            serde_json::to_writer(&mut *out, &header)?;
            out.push(b'\n');
            Ok::<(), serde_json::Error>(())
        });
        if let Some(source) = file.commit().error {
            return Err(FlightLogError::Io {
                path: path.display().to_string(),
                source,
            });
        }
        Ok(Self {
            file,
            closed: false,
            closed_after_pending: false,
        })
    }

    /// Whether the log has stopped at a lost record.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// A record was lost before it reached this writer: stop after what is queued.
    pub fn mark_gap(&mut self) {
        self.closed_after_pending = true;
    }

    /// Queues one record (written by [`Self::flush`]; the record writer flushes after each
    /// drain of its queue, so a crash loses at most the records of one drain interval). Returns
    /// `false` when the record is lost at once (the log has stopped, or it does not serialise).
    pub fn write(&mut self, record: &StepRecord) -> bool {
        if self.closed || self.closed_after_pending {
            return false;
        }
        let queued = self.file.push(|out| {
            serde_json::to_writer(&mut *out, record)?;
            out.push(b'\n');
            Ok::<(), serde_json::Error>(())
        });
        if queued.is_err() {
            self.closed_after_pending = true;
        }
        queued.is_ok()
    }

    /// Writes the queued records.
    pub fn flush(&mut self) -> Commit {
        let commit = self.file.commit();
        if commit.lost > 0 || self.closed_after_pending {
            self.closed = true;
        }
        commit
    }
}

/// Writer of the telemetry log: each frame with its timestamp whole or not at all.
pub struct TelemetryLog {
    file: RecordFile,
}

impl TelemetryLog {
    pub fn create(path: &Path) -> Result<Self, FlightLogError> {
        Ok(Self {
            file: RecordFile::create(path)?,
        })
    }

    /// Queues one frame stamped `at` (the time it crossed the link), as MAVLink 2; written by
    /// [`Self::flush`]. A message that cannot be encoded queues nothing and is an error.
    pub fn record_at(
        &mut self,
        at: std::time::SystemTime,
        header: MavHeader,
        message: &MavMessage,
    ) -> Result<(), mavlink::error::MessageWriteError> {
        let micros = at
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_micros() as u64);
        self.file.push(|out| {
            out.extend_from_slice(&micros.to_be_bytes());
            mavlink::write_versioned_msg(out, MavlinkVersion::V2, header, message).map(|_| ())
        })
    }

    /// Writes the queued frames.
    pub fn flush(&mut self) -> Commit {
        self.file.commit()
    }
}
