//! The flight records, written off the control loop: the loop and the link hand records to a
//! bounded channel and never wait; one writer thread owns the files. A full channel drops the
//! record and counts it (a setpoint is never delayed for a log line).
//!
//! The writer wakes every `DRAIN_EVERY` (250 ms) and writes what has queued meanwhile, instead of
//! blocking on the channel: a receiver blocked on the channel is woken by every record (a futex
//! call on the sender's side, a context switch and a `write(2)` per file on the writer's, about
//! 250 times a second at 50 Hz with PX4's streams). A crash loses at most that much more.
//!
//! When the disk refuses (full, a file-size limit, an I/O error), each record still lands whole
//! or not at all ([`crate::flightlog::RecordFile`]); the lost ones are added to the same counter
//! as the queue's drops ([`Recorder::dropped`], `records_dropped` in every step record), the log
//! says so once, and the next drain tries again. The control loop never waits for any of it.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::time::{Duration, SystemTime};

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use tracing::warn;

use super::{FlightLogError, StepLog, StepLogHeader, StepRecord, TelemetryLog};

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
    /// A step record was dropped here: the step log must stop (it keeps a gap-free prefix).
    step_gap: Arc<AtomicBool>,
}

impl Recorder {
    pub fn disabled() -> Self {
        Self {
            tx: None,
            dropped: Arc::new(AtomicU64::new(0)),
            step_gap: Arc::new(AtomicBool::new(false)),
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
                Err(TrySendError::Full(record) | TrySendError::Disconnected(record)) => {
                    if matches!(record, Record::Step(_)) {
                        self.step_gap.store(true, Ordering::Relaxed);
                    }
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
    /// Step records and frames handed to the writer.
    pub steps: u64,
    pub frames: u64,
    /// Of those, not in the files (a write failed: full disk, file-size limit, I/O error; or a
    /// frame that could not be encoded).
    pub steps_lost: u64,
    pub frames_lost: u64,
    /// Failed writes (one per file per drain at most).
    pub write_errors: u64,
}

impl RecordWriter {
    /// Waits for the writer to drain the queue and close the files.
    pub fn join(self) -> Option<WriterStats> {
        self.thread.join().ok()
    }
}

/// Creates `rangedock-<unix seconds>.steps.jsonl` and `.tlog` in `dir` and starts the writer.
/// Records the files cannot take later are counted in [`Recorder::dropped`] with those the queue
/// could not; a file that cannot be created now is an error (nothing has flown yet).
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
    let dropped = Arc::new(AtomicU64::new(0));
    let lost = Arc::clone(&dropped);
    let step_gap = Arc::new(AtomicBool::new(false));
    let files = Files {
        steps,
        tlog,
        lost,
        stats: WriterStats::default(),
        said_so: false,
        step_gap: Arc::clone(&step_gap),
        steps_stopped: false,
    };
    let thread = std::thread::Builder::new()
        .name("rangedock-records".to_owned())
        .spawn(move || files.write_all(&rx))
        .map_err(|source| FlightLogError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    Ok((
        Recorder {
            tx: Some(tx),
            dropped,
            step_gap,
        },
        RecordWriter { thread, prefix },
    ))
}

/// The writer thread's state.
struct Files {
    steps: StepLog,
    tlog: TelemetryLog,
    /// Shared with the [`Recorder`]s: every record that does not reach its file.
    lost: Arc<AtomicU64>,
    stats: WriterStats,
    /// The log has said that records are being lost (it says so once).
    said_so: bool,
    /// Set by a [`Recorder`] that dropped a step record from a full queue.
    step_gap: Arc<AtomicBool>,
    steps_stopped: bool,
}

impl Files {
    fn queue(&mut self, record: Record) {
        match record {
            Record::Step(r) => {
                self.stats.steps += 1;
                if self.step_gap.swap(false, Ordering::Relaxed) {
                    self.steps.mark_gap();
                }
                if !self.steps.write(&r) {
                    self.stats.steps_lost += 1;
                    self.lost.fetch_add(1, Ordering::Relaxed);
                }
            }
            Record::Frame {
                at,
                header,
                message,
            } => {
                self.stats.frames += 1;
                if self.tlog.record_at(at, header, &message).is_err() {
                    self.stats.frames_lost += 1;
                    self.lost.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Writes what was queued: one `write(2)` per file.
    fn commit(&mut self) {
        let steps = self.steps.flush();
        let frames = self.tlog.flush();
        self.stats.steps_lost += steps.lost;
        self.stats.frames_lost += frames.lost;
        self.lost
            .fetch_add(steps.lost + frames.lost, Ordering::Relaxed);
        let errors: Vec<String> = [("step log", &steps), ("tlog", &frames)]
            .iter()
            .filter_map(|(name, c)| c.error.as_ref().map(|e| format!("{name}: {e}")))
            .collect();
        self.stats.write_errors += errors.len() as u64;
        if self.steps.is_closed() && !self.steps_stopped {
            self.steps_stopped = true;
            warn!(
                "the step log stops at its last whole record (a record was lost), so what it holds replays; later step records are counted as lost"
            );
        }
        if steps.lost + frames.lost > 0 && !self.said_so {
            // Once per run: the counters (every 30 s in the service's log, and in every step
            // record that is written) and the exit line carry the rest.
            self.said_so = true;
            warn!(
                "cannot write the flight records ({}): the flight goes on; lost records are counted (records dropped)",
                errors.join("; ")
            );
        }
    }

    fn write_all(mut self, rx: &Receiver<Record>) -> WriterStats {
        let mut open = true;
        while open {
            // Sleeping, not blocking on the channel: senders then never have a receiver to wake.
            std::thread::sleep(DRAIN_EVERY);
            loop {
                match rx.try_recv() {
                    Ok(record) => self.queue(record),
                    Err(TryRecvError::Empty) => break,
                    // Every sender is gone and the queue is empty: close the files.
                    Err(TryRecvError::Disconnected) => {
                        open = false;
                        break;
                    }
                }
            }
            self.commit();
        }
        self.stats
    }
}
