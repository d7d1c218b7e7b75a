//! Serial reader: one std thread per tag that opens the port, decodes ranges and hands them to
//! consumers through a bounded `std::sync::mpsc::SyncSender`, reopening the port with bounded
//! exponential backoff after an unplug, EIO or EOF.
//!
//! I/O errors are sorted into three classes: read timeouts, `WouldBlock` and `Interrupted` mean
//! "no data" and the loop goes on; any other read/write error or EOF is a disconnect and the
//! port is reopened; malformed content is counted by the [`RangeDecoder`] and never ends the
//! loop. Each state change is reported once through the event callback, never per byte.
//!
//! Channel policy: samples are sent with `try_send`. When the channel is full the **newest**
//! sample is dropped and counted (`std::sync::mpsc` cannot drop the oldest from the sending
//! side); the reader never blocks on a slow consumer, so the serial buffer never backs up.
//! A consumer that wants only the latest range should drain the channel each cycle.

use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};

use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::watch;

use super::decoder::{RangeDecoder, UwbCounters};
use super::dwm1001::{Dwm1001Link, Dwm1001Mode, StartupPhase};
use super::error::UwbError;
use super::limits::RangeLimits;
use super::sample::{PeerId, Protocol, RangeSample};

/// Where the reader delivers samples: a bounded channel (every sample, the newest dropped when
/// full) or a `watch` (latest wins: what a control loop that samples once per period needs).
pub trait SampleSink: Send {
    /// Offers one sample.
    fn offer(&mut self, sample: RangeSample) -> Offer;
}

/// What became of an offered sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    Taken,
    /// The consumer lags; the sample was dropped.
    Full,
    /// Every consumer is gone: the reader stops.
    Closed,
}

impl SampleSink for SyncSender<RangeSample> {
    fn offer(&mut self, sample: RangeSample) -> Offer {
        match self.try_send(sample) {
            Ok(()) => Offer::Taken,
            Err(TrySendError::Full(_)) => Offer::Full,
            Err(TrySendError::Disconnected(_)) => Offer::Closed,
        }
    }
}

impl SampleSink for watch::Sender<Option<RangeSample>> {
    fn offer(&mut self, sample: RangeSample) -> Offer {
        match self.send(Some(sample)) {
            Ok(()) => Offer::Taken,
            Err(_) => Offer::Closed,
        }
    }
}

/// The latest sample per peer (a formation agent ranges several).
impl SampleSink for watch::Sender<std::collections::BTreeMap<PeerId, RangeSample>> {
    fn offer(&mut self, sample: RangeSample) -> Offer {
        if self.is_closed() {
            return Offer::Closed;
        }
        self.send_modify(|latest| {
            latest.insert(sample.peer, sample);
        });
        Offer::Taken
    }
}

/// What to do with samples from peers that are neither the anchor nor a listed neighbour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnlistedPeers {
    /// Count them (`ReaderStats::unlisted_peer_samples`) and drop them.
    Drop,
    /// Deliver them (monitor, bring-up).
    Deliver,
}

/// Reopen backoff: starts at `initial`, doubles per failed attempt, capped at `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    /// First delay.
    pub initial: Duration,
    /// Largest delay.
    pub max: Duration,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            initial: Duration::from_millis(100),
            max: Duration::from_secs(2),
        }
    }
}

/// `[uwb]` configuration of one tag.
#[derive(Debug, Clone, PartialEq)]
pub struct UwbPortConfig {
    /// Device path, e.g. `/dev/ttyUSB0` (a stable `/dev/serial/by-id/…` link survives re-plugs).
    pub port: String,
    /// Baud rate, bit/s.
    pub baud: u32,
    /// Tag protocol.
    pub protocol: Protocol,
    /// The docking landmark's anchor id.
    pub anchor_id: PeerId,
    /// Neighbour tag ids (formation).
    pub neighbour_ids: Vec<PeerId>,
    /// Policy for other peers.
    pub unlisted_peers: UnlistedPeers,
    /// Range sanity limits.
    pub limits: RangeLimits,
    /// Known constant bias of the anchor's ranges (m, `uwb.range_bias_m`): subtracted from
    /// every anchor sample (floored at 0) before it is delivered. Neighbour ranges are left as
    /// they are (their bias belongs to another pair).
    pub range_bias_m: f64,
    /// Serial read timeout; bounds the stop-flag latency.
    pub read_timeout: Duration,
    /// Reopen backoff.
    pub backoff: Backoff,
}

impl UwbPortConfig {
    /// Configuration with the protocol's default baud rate and default limits, timeouts and
    /// backoff; unlisted peers are dropped.
    pub fn new(port: impl Into<String>, protocol: Protocol, anchor_id: PeerId) -> Self {
        Self {
            port: port.into(),
            baud: protocol.default_baud(),
            protocol,
            anchor_id,
            neighbour_ids: Vec::new(),
            unlisted_peers: UnlistedPeers::Drop,
            limits: RangeLimits::default(),
            range_bias_m: 0.0,
            read_timeout: Duration::from_millis(50),
            backoff: Backoff::default(),
        }
    }

    /// Checks values that would make the reader useless.
    pub fn validate(&self) -> Result<(), UwbError> {
        if self.baud == 0 {
            return Err(UwbError::InvalidBaud { baud: self.baud });
        }
        Ok(())
    }

    fn is_listed(&self, peer: PeerId) -> bool {
        peer == self.anchor_id || self.neighbour_ids.contains(&peer)
    }
}

/// Why a connection ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DisconnectReason {
    /// The device returned end of file (e.g. pty master closed).
    EndOfFile,
    /// A read or write failed (EIO after unplug, hang-up, …).
    Io {
        /// Error kind.
        kind: io::ErrorKind,
        /// Error text.
        message: String,
    },
}

/// Reader state changes, each reported once.
#[derive(Debug, Clone, PartialEq)]
pub enum ReaderEvent {
    /// The port was opened.
    Connected {
        /// Device path.
        port: String,
    },
    /// Opening failed; reported again only when the error changes.
    OpenFailed {
        /// Device path.
        port: String,
        /// Error text.
        error: String,
        /// Delay before the next attempt.
        retry_in: Duration,
    },
    /// The connection ended; the port will be reopened.
    Disconnected {
        /// Device path.
        port: String,
        /// Why.
        reason: DisconnectReason,
    },
    /// DWM1001 start-up phase change.
    ModulePhase {
        /// New phase.
        phase: StartupPhase,
    },
    /// The channel was full and samples started being dropped (reported once per episode).
    SamplesDropped {
        /// Samples dropped so far in total.
        total: u64,
    },
    /// The reader stopped (stop flag or all receivers gone).
    Stopped,
}

/// Reader counters, shared with the owner through [`ReaderHandle::stats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReaderStats {
    /// Decoder counters, cumulative over connections.
    pub decoder: UwbCounters,
    /// Successful opens.
    pub connects: u64,
    /// Connections lost.
    pub disconnects: u64,
    /// Samples handed to the channel.
    pub samples_sent: u64,
    /// Samples dropped because the channel was full.
    pub samples_dropped: u64,
    /// Samples from unlisted peers dropped by [`UnlistedPeers::Drop`].
    pub unlisted_peer_samples: u64,
    /// True while the port is open.
    pub is_connected: bool,
}

/// Opens the byte stream the reader works on; implemented for closures so tests can use pipes
/// or scripted readers instead of hardware.
pub trait PortOpener: Send {
    /// The opened stream. Reads must time out (returning `TimedOut`/`WouldBlock`) rather
    /// than block forever, or the stop flag is only seen when data arrives.
    type Link: Read + Write;

    /// Opens the stream.
    fn open(&mut self) -> io::Result<Self::Link>;
}

impl<F, L> PortOpener for F
where
    F: FnMut() -> io::Result<L> + Send,
    L: Read + Write,
{
    type Link = L;

    fn open(&mut self) -> io::Result<L> {
        self()
    }
}

/// Opens a real serial port, 8N1, no flow control.
#[derive(Debug, Clone)]
pub struct SerialOpener {
    port: String,
    baud: u32,
    read_timeout: Duration,
}

impl SerialOpener {
    /// Opener for `config.port` at `config.baud`.
    pub fn new(config: &UwbPortConfig) -> Self {
        Self {
            port: config.port.clone(),
            baud: config.baud,
            read_timeout: config.read_timeout,
        }
    }
}

impl PortOpener for SerialOpener {
    type Link = Box<dyn serialport::SerialPort>;

    fn open(&mut self) -> io::Result<Self::Link> {
        serialport::new(&self.port, self.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(self.read_timeout)
            .open()
            .map_err(io::Error::from)
    }
}

/// A running reader thread.
#[derive(Debug)]
pub struct ReaderHandle {
    thread: JoinHandle<()>,
    stats: Arc<Mutex<ReaderStats>>,
}

impl ReaderHandle {
    /// Snapshot of the counters.
    pub fn stats(&self) -> ReaderStats {
        *self.stats.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Waits for the thread to end (set the stop flag first).
    pub fn join(self) -> Result<ReaderStats, UwbError> {
        let stats = Arc::clone(&self.stats);
        self.thread
            .join()
            .map_err(|_| UwbError::Thread("reader thread panicked".into()))?;
        Ok(*stats.lock().unwrap_or_else(PoisonError::into_inner))
    }

    /// True once the thread has ended.
    pub fn is_finished(&self) -> bool {
        self.thread.is_finished()
    }
}

/// Spawns the reader for a real serial port. `rx_time` of every sample is measured from
/// `epoch`. Stops when `stop` is set or every receiver is dropped.
pub fn spawn_reader(
    config: UwbPortConfig,
    samples: impl SampleSink + 'static,
    on_event: impl FnMut(ReaderEvent) + Send + 'static,
    stop: Arc<AtomicBool>,
    epoch: Instant,
) -> Result<ReaderHandle, UwbError> {
    let opener = SerialOpener::new(&config);
    spawn_reader_with(opener, config, samples, on_event, stop, epoch)
}

/// [`spawn_reader`] with a custom opener (tests, pty, TCP bridges).
pub fn spawn_reader_with<O: PortOpener + 'static>(
    mut opener: O,
    config: UwbPortConfig,
    mut samples: impl SampleSink + 'static,
    mut on_event: impl FnMut(ReaderEvent) + Send + 'static,
    stop: Arc<AtomicBool>,
    epoch: Instant,
) -> Result<ReaderHandle, UwbError> {
    config.validate()?;
    let stats = Arc::new(Mutex::new(ReaderStats::default()));
    let shared = Arc::clone(&stats);
    let thread = std::thread::Builder::new()
        .name(format!("uwb-reader {}", config.port))
        .spawn(move || {
            run_reader(
                &mut opener,
                &config,
                &mut samples,
                &mut on_event,
                &shared,
                &stop,
                epoch,
            );
        })
        .map_err(|e| UwbError::Thread(e.to_string()))?;
    Ok(ReaderHandle { thread, stats })
}

/// How a connection ended.
enum Served {
    Stop,
    Disconnected(DisconnectReason),
}

/// Sleeps up to `d` in short steps; returns false if `stop` was set.
fn pause(d: Duration, stop: &AtomicBool) -> bool {
    let until = Instant::now() + d;
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= until {
            return true;
        }
        std::thread::sleep((until - now).min(Duration::from_millis(20)));
    }
    false
}

fn is_no_data(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
    )
}

fn io_reason(e: &io::Error) -> DisconnectReason {
    DisconnectReason::Io {
        kind: e.kind(),
        message: e.to_string(),
    }
}

/// The reader's loop, on the calling thread: open, serve, reopen with backoff, until `stop`.
pub fn run_reader<O: PortOpener>(
    opener: &mut O,
    config: &UwbPortConfig,
    samples: &mut dyn SampleSink,
    on_event: &mut dyn FnMut(ReaderEvent),
    stats: &Mutex<ReaderStats>,
    stop: &AtomicBool,
    epoch: Instant,
) {
    let mut decoder = RangeDecoder::new(config.protocol, config.limits);
    let mut retry = Retry::new(config.backoff);
    let mut dropping = false;
    while !stop.load(Ordering::Relaxed) {
        let link = match opener.open() {
            Ok(link) => link,
            Err(e) => {
                retry.open_failed(&config.port, &e, on_event);
                if !pause(retry.delay, stop) {
                    break;
                }
                retry.back_off();
                continue;
            }
        };
        retry.opened();
        update(stats, |s| {
            s.connects = s.connects.saturating_add(1);
            s.is_connected = true;
        });
        on_event(ReaderEvent::Connected {
            port: config.port.clone(),
        });
        decoder.reset_stream();
        let mut ctx = Serve {
            config,
            decoder: &mut decoder,
            samples: &mut *samples,
            on_event: &mut *on_event,
            stats,
            stop,
            epoch,
            dropping: &mut dropping,
            delivered: false,
        };
        let served = ctx.serve(link);
        let delivered = ctx.delivered;
        update(stats, |s| {
            s.is_connected = false;
            s.decoder = *decoder.counters();
        });
        let Served::Disconnected(reason) = served else {
            break;
        };
        update(stats, |s| s.disconnects = s.disconnects.saturating_add(1));
        on_event(ReaderEvent::Disconnected {
            port: config.port.clone(),
            reason,
        });
        retry.connection_ended(delivered);
        if !pause(retry.delay, stop) {
            break;
        }
    }
    on_event(ReaderEvent::Stopped);
}

/// Applies `change` to the shared counters (a poisoned lock still holds usable counters).
fn update(stats: &Mutex<ReaderStats>, change: impl FnOnce(&mut ReaderStats)) {
    change(&mut stats.lock().unwrap_or_else(PoisonError::into_inner));
}

/// The reopen delay and the open error last reported, across connections.
struct Retry {
    backoff: Backoff,
    delay: Duration,
    last_open_error: Option<String>,
}

impl Retry {
    fn new(backoff: Backoff) -> Self {
        Self {
            backoff,
            delay: backoff.initial,
            last_open_error: None,
        }
    }

    /// Doubles the delay, up to the cap.
    fn back_off(&mut self) {
        self.delay = self.delay.saturating_mul(2).min(self.backoff.max);
    }

    /// Reports a failed open, unless it failed the same way last time.
    fn open_failed(&mut self, port: &str, e: &io::Error, on_event: &mut dyn FnMut(ReaderEvent)) {
        let error = e.to_string();
        if self.last_open_error.as_deref() != Some(error.as_str()) {
            on_event(ReaderEvent::OpenFailed {
                port: port.to_owned(),
                error: error.clone(),
                retry_in: self.delay,
            });
            self.last_open_error = Some(error);
        }
    }

    fn opened(&mut self) {
        self.last_open_error = None;
    }

    /// A connection that delivered frames was healthy: retry quickly. One that failed at once
    /// (device that opens but errors) keeps backing off so the loop never spins.
    fn connection_ended(&mut self, delivered: bool) {
        if delivered {
            self.delay = self.backoff.initial;
        } else {
            self.back_off();
        }
    }
}

struct Serve<'a> {
    config: &'a UwbPortConfig,
    decoder: &'a mut RangeDecoder,
    samples: &'a mut dyn SampleSink,
    on_event: &'a mut dyn FnMut(ReaderEvent),
    stats: &'a Mutex<ReaderStats>,
    stop: &'a AtomicBool,
    epoch: Instant,
    dropping: &'a mut bool,
    delivered: bool,
}

impl Serve<'_> {
    fn serve<L: Read + Write>(&mut self, mut link: L) -> Served {
        let mut driver = match self.config.protocol {
            Protocol::Dwm1001Shell => Some(Dwm1001Link::new(
                Dwm1001Mode::ShellStream,
                self.epoch.elapsed(),
            )),
            Protocol::Dwm1001Tlv => Some(Dwm1001Link::new(
                Dwm1001Mode::TlvPolling,
                self.epoch.elapsed(),
            )),
            Protocol::Nlink | Protocol::Text => None,
        };
        let mut buf = vec![0u8; 4096];
        let mut out = Vec::new();
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Served::Stop;
            }
            if let Some(d) = &mut driver {
                let now = self.epoch.elapsed();
                if let Some(w) = d.poll_transmit(now) {
                    // One write per command: the modules reject requests split across bursts.
                    if let Err(e) = link.write_all(w).and_then(|()| link.flush())
                        && !is_no_data(&e)
                    {
                        return Served::Disconnected(io_reason(&e));
                    }
                }
                if let Some(phase) = d.take_phase_change() {
                    (self.on_event)(ReaderEvent::ModulePhase { phase });
                }
            }
            let n = match link.read(&mut buf) {
                Ok(0) => return Served::Disconnected(DisconnectReason::EndOfFile),
                Ok(n) => n,
                Err(e) if is_no_data(&e) => continue,
                Err(e) => return Served::Disconnected(io_reason(&e)),
            };
            let bytes = buf.get(..n).unwrap_or(&[]);
            let rx_time = self.epoch.elapsed();
            if let Some(d) = &mut driver
                && !d.is_ready()
            {
                d.on_bytes(bytes, rx_time);
                continue;
            }
            let frames = self.decoder.decode(bytes, rx_time, &mut out);
            if frames > 0 {
                self.delivered = true;
                if let Some(d) = &mut driver {
                    d.on_valid_frame(rx_time);
                }
            }
            if self.deliver(&mut out) {
                return Served::Stop;
            }
        }
    }

    /// Sends decoded samples; returns true when every receiver is gone.
    fn deliver(&mut self, out: &mut Vec<RangeSample>) -> bool {
        // A poisoned lock still holds usable counters.
        let mut s = self.stats.lock().unwrap_or_else(PoisonError::into_inner);
        s.decoder = *self.decoder.counters();
        let mut gone = false;
        for mut sample in out.drain(..) {
            if sample.peer == self.config.anchor_id && self.config.range_bias_m != 0.0 {
                sample.range_m = (sample.range_m - self.config.range_bias_m).max(0.0);
            }
            if self.config.unlisted_peers == UnlistedPeers::Drop
                && !self.config.is_listed(sample.peer)
            {
                s.unlisted_peer_samples = s.unlisted_peer_samples.saturating_add(1);
                continue;
            }
            match self.samples.offer(sample) {
                Offer::Taken => {
                    s.samples_sent = s.samples_sent.saturating_add(1);
                    *self.dropping = false;
                }
                Offer::Full => {
                    s.samples_dropped = s.samples_dropped.saturating_add(1);
                    if !*self.dropping {
                        *self.dropping = true;
                        let total = s.samples_dropped;
                        (self.on_event)(ReaderEvent::SamplesDropped { total });
                    }
                }
                Offer::Closed => gone = true,
            }
        }
        gone
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
#[path = "reader_tests.rs"]
mod tests;
