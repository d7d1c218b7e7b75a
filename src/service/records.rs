//! The flight records, written off the control loop: the loop and the link hand records to a
//! bounded channel and never wait; one writer thread owns the files. A full channel drops the
//! record and counts it (a setpoint is never delayed for a log line).
//!
//! The writer wakes every `DRAIN_EVERY` (250 ms) and writes what has queued meanwhile, instead of
//! blocking on the channel: a receiver blocked on the channel is woken by every record (a futex
//! call on the sender's side, a context switch and a `write(2)` per file on the writer's, about
//! 250 times a second at 50 Hz with PX4's streams). A crash loses at most that much more.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::time::{Duration, SystemTime};

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;

use crate::flightlog::{FlightLogError, StepLog, StepLogHeader, StepRecord, TelemetryLog};

/// Records queued at most; at 50 Hz with ~200 frames/s that is several seconds of a stalled disk.
const QUEUE_CAPACITY: usize = 4096;
/// How often the writer drains the queue and flushes the files (≈ 60 records at 50 Hz with
/// PX4's default streams, far below [`QUEUE_CAPACITY`]).
const DRAIN_EVERY: Duration = Duration::from_millis(250);

/// One record for the writer.
pub enum Record {
    Step(Box<StepRecord>),
    /// A MAVLink frame that crossed the link at `at`.
    Frame {
        at: SystemTime,
        header: MavHeader,
        message: Box<MavMessage>,
    },
}

/// The senders' side; cheap to clone. A disabled recorder (no `log_dir`) drops nothing and
/// counts nothing.
#[derive(Clone)]
pub struct Recorder {
    tx: Option<SyncSender<Record>>,
    dropped: Arc<AtomicU64>,
}

impl Recorder {
    pub fn disabled() -> Self {
        Self {
            tx: None,
            dropped: Arc::new(AtomicU64::new(0)),
        }
    }

    pub fn is_enabled(&self) -> bool {
        self.tx.is_some()
    }

    /// Queues `record`, or drops and counts it when the writer lags.
    pub fn record(&self, record: Record) {
        if let Some(tx) = &self.tx {
            match tx.try_send(record) {
                Ok(()) => {}
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// The writer thread; ends when every [`Recorder`] clone is dropped.
pub struct RecordWriter {
    thread: std::thread::JoinHandle<WriterStats>,
    pub prefix: PathBuf,
}

/// What the writer did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriterStats {
    pub steps: u64,
    pub frames: u64,
    pub write_errors: u64,
}

impl RecordWriter {
    /// Waits for the writer to drain the queue and close the files.
    pub fn join(self) -> Option<WriterStats> {
        self.thread.join().ok()
    }

    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }
}

/// Creates `rangedock-<unix seconds>.steps.jsonl` and `.tlog` in `dir` and starts the writer.
pub fn start(
    dir: &Path,
    header: &StepLogHeader,
) -> Result<(Recorder, RecordWriter), FlightLogError> {
    std::fs::create_dir_all(dir).map_err(|source| FlightLogError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let stamp = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let prefix = dir.join(format!("rangedock-{stamp}"));
    let steps = StepLog::create(&prefix.with_extension("steps.jsonl"), header)?;
    let tlog = TelemetryLog::create(&prefix.with_extension("tlog"))?;
    let (tx, rx) = sync_channel(QUEUE_CAPACITY);
    let thread = std::thread::Builder::new()
        .name("rangedock-records".to_owned())
        .spawn(move || write_all(&rx, steps, tlog))
        .map_err(|source| FlightLogError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    Ok((
        Recorder {
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
        },
        RecordWriter { thread, prefix },
    ))
}

fn write_one(
    record: Record,
    steps: &mut StepLog,
    tlog: &mut TelemetryLog,
    stats: &mut WriterStats,
) {
    match record {
        Record::Step(r) => {
            stats.steps += 1;
            if steps.write(&r).is_err() {
                stats.write_errors += 1;
            }
        }
        Record::Frame {
            at,
            header,
            message,
        } => {
            stats.frames += 1;
            tlog.record_at(at, header, &message);
        }
    }
}

fn write_all(rx: &Receiver<Record>, mut steps: StepLog, mut tlog: TelemetryLog) -> WriterStats {
    let mut stats = WriterStats::default();
    let mut open = true;
    while open {
        // Sleeping, not blocking on the channel: senders then never have a receiver to wake.
        std::thread::sleep(DRAIN_EVERY);
        let mut wrote = false;
        loop {
            match rx.try_recv() {
                Ok(record) => {
                    write_one(record, &mut steps, &mut tlog, &mut stats);
                    wrote = true;
                }
                Err(TryRecvError::Empty) => break,
                // Every sender is gone and the queue is empty: close the files.
                Err(TryRecvError::Disconnected) => {
                    open = false;
                    break;
                }
            }
        }
        if wrote {
            // One write(2) per file per drain.
            if steps.flush().is_err() {
                stats.write_errors += 1;
            }
            tlog.flush();
        }
    }
    stats.write_errors += tlog.errors;
    stats
}
