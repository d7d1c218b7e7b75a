//! `rangedock uwb --port DEV --protocol nlink [--baud N]`: what an integrator runs first when
//! wiring a tag. Prints reader state changes as they happen and, every report interval, one line
//! per peer (last range, rate, signal, age) plus the error counters. Argument parsing stays in
//! the binary; this module only needs [`MonitorOptions`].
//!
//! With [`MonitorOptions::json`] (`rangedock uwb --json`) every line of the output is one JSON
//! object with a `"type"`: `"start"` (port, baud, protocol), `"sample"` (one per decoded range:
//! `t_s` host seconds since the monitor started, `peer`, `role`, `range_m`, `quality_pct`,
//! `fp_rssi_dbm`, `rx_rssi_dbm`, `module_time_ms`; absent values are `null`), `"event"` (reader
//! state changes, with the text line's wording in `"message"`) and `"counters"` (every report
//! interval and at the end: the decoder's counters and per-peer rates).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, sync_channel};
use std::time::{Duration, Instant};

use super::error::UwbError;
use super::limits::RangeLimits;
use super::reader::{
    PortOpener, ReaderEvent, ReaderHandle, ReaderStats, SerialOpener, UnlistedPeers, UwbPortConfig,
    spawn_reader_with,
};
use super::sample::{NodeRole, PeerId, Protocol, RangeSample};

/// Options of the `uwb` subcommand.
#[derive(Debug, Clone, PartialEq)]
pub struct MonitorOptions {
    /// Device path.
    pub port: String,
    /// Tag protocol.
    pub protocol: Protocol,
    /// Baud rate, bit/s; `None` = the protocol's default.
    pub baud: Option<u32>,
    /// Range limits (samples outside are counted, not shown).
    pub limits: RangeLimits,
    /// Time between reports.
    pub report_interval: Duration,
    /// JSON lines instead of text (see the module documentation).
    pub json: bool,
    /// `--calibrate-at-m D [--peer ID]`: collect the peer's ranges and, at the end, print the
    /// range bias ([`super::calibrate`]) and the mission line.
    pub calibrate: Option<Calibration>,
}

/// What `--calibrate-at-m` calibrates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The tape-measured distance from the tag to the anchor (m).
    pub distance_m: f64,
    /// The anchor's id.
    pub peer: PeerId,
}

/// The ranges of the calibrated peer.
struct Collector {
    calibration: Option<Calibration>,
    ranges: Vec<f64>,
}

impl Collector {
    fn record(&mut self, s: &RangeSample) {
        if self.calibration.is_some_and(|c| c.peer == s.peer) {
            self.ranges.push(s.range_m);
        }
    }
}

impl MonitorOptions {
    /// Options with default baud, limits and a 1 s report interval.
    pub fn new(port: impl Into<String>, protocol: Protocol) -> Self {
        Self {
            port: port.into(),
            protocol,
            baud: None,
            limits: RangeLimits::default(),
            report_interval: Duration::from_secs(1),
            json: false,
            calibrate: None,
        }
    }

    fn port_config(&self) -> UwbPortConfig {
        let mut c = UwbPortConfig::new(self.port.clone(), self.protocol, PeerId(0));
        c.baud = self.baud.unwrap_or_else(|| self.protocol.default_baud());
        c.limits = self.limits;
        // Bring-up: show every peer the tag hears.
        c.unlisted_peers = UnlistedPeers::Deliver;
        c
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct PeerStats {
    last_range_m: f64,
    last_rx: Duration,
    fp_dbm: Option<f64>,
    rx_dbm: Option<f64>,
    quality_pct: Option<u8>,
    total: u64,
    in_window: u64,
}

/// Per-peer statistics and the report text; pure so it is tested without a port.
#[derive(Debug, Clone, Default)]
pub struct PeerTable {
    peers: BTreeMap<(Option<u8>, PeerId), PeerStats>,
}

fn role_name(role: Option<NodeRole>) -> String {
    match role {
        None => "-".into(),
        Some(NodeRole::NODE) => "node".into(),
        Some(NodeRole::ANCHOR) => "anchor".into(),
        Some(NodeRole::TAG) => "tag".into(),
        Some(NodeRole::CONSOLE) => "console".into(),
        Some(NodeRole(r)) => format!("role{r}"),
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}"))
}

impl PeerTable {
    /// Records one sample.
    pub fn record(&mut self, s: &RangeSample) {
        let e = self
            .peers
            .entry((s.peer_role.map(|r| r.0), s.peer))
            .or_default();
        e.last_range_m = s.range_m;
        e.last_rx = s.rx_time;
        e.fp_dbm = s.signal.and_then(|q| q.fp_rssi_dbm);
        e.rx_dbm = s.signal.and_then(|q| q.rx_rssi_dbm);
        e.quality_pct = s.signal.and_then(|q| q.quality_pct);
        e.total = e.total.saturating_add(1);
        e.in_window = e.in_window.saturating_add(1);
    }

    /// Report text for the window of length `window` ending at `now` (same epoch as the
    /// samples' `rx_time`); resets the per-window counts.
    pub fn report(&mut self, now: Duration, window: Duration, stats: &ReaderStats) -> String {
        let mut s = String::new();
        let state = if stats.is_connected {
            "connected"
        } else {
            "disconnected"
        };
        // `writeln!` into a String cannot fail (here and below).
        let _ = writeln!(
            s,
            "t={:.1}s {state}, {} peer(s)",
            now.as_secs_f64(),
            self.peers.len()
        );
        if !self.peers.is_empty() {
            // Cannot fail: a String sink.
            let _ = writeln!(
                s,
                "  {:>10} {:>8} {:>9} {:>8} {:>8} {:>7} {:>7} {:>4} {:>7}",
                "peer", "role", "range_m", "rate_hz", "samples", "fp_dbm", "rx_dbm", "qf", "age_ms"
            );
        }
        let secs = window.as_secs_f64();
        for ((role, peer), p) in &mut self.peers {
            let rate = if secs > 0.0 {
                p.in_window as f64 / secs
            } else {
                0.0
            };
            let age_ms = now.saturating_sub(p.last_rx).as_millis();
            let qf = p.quality_pct.map_or_else(|| "-".into(), |q| q.to_string());
            // Cannot fail: a String sink.
            let _ = writeln!(
                s,
                "  {:>10} {:>8} {:>9.3} {:>8.1} {:>8} {:>7} {:>7} {:>4} {:>7}",
                format!("{peer} ({:#x})", peer.0),
                role_name(role.map(NodeRole)),
                p.last_range_m,
                rate,
                p.total,
                opt(p.fp_dbm),
                opt(p.rx_dbm),
                qf,
                age_ms
            );
            p.in_window = 0;
        }
        let c = &stats.decoder;
        let l = &c.limits;
        // Cannot fail: a String sink.
        let _ = writeln!(
            s,
            "  frames {} | errors: checksum {} length {} syntax {} overflow {} device {} corrupt {} | \
             rejected: marker {} zero {} negative {} below_min {} above_max {} non_finite {} | \
             skipped {} B | dropped {} | reconnects {}",
            c.frames_ok,
            c.checksum_errors,
            c.length_errors,
            c.syntax_errors,
            c.overflow_errors,
            c.device_errors,
            c.corrupted_entries,
            l.invalid_marker,
            l.zero,
            l.negative,
            l.below_min,
            l.above_max,
            l.non_finite,
            c.bytes_skipped,
            stats.samples_dropped,
            stats.disconnects
        );
        s
    }
}

impl PeerTable {
    /// The `"counters"` object for the window of length `window` ending at `now`; resets the
    /// per-window counts like [`Self::report`].
    pub fn report_json(
        &mut self,
        now: Duration,
        window: Duration,
        stats: &ReaderStats,
    ) -> serde_json::Value {
        let secs = window.as_secs_f64();
        let peers: Vec<serde_json::Value> = self
            .peers
            .iter_mut()
            .map(|((role, peer), p)| {
                let rate = if secs > 0.0 {
                    p.in_window as f64 / secs
                } else {
                    0.0
                };
                p.in_window = 0;
                serde_json::json!({
                    "peer": peer.0,
                    "role": role.map(|r| role_name(Some(NodeRole(r)))),
                    "last_range_m": p.last_range_m,
                    "rate_hz": rate,
                    "samples": p.total,
                    "age_ms": now.saturating_sub(p.last_rx).as_millis() as u64,
                })
            })
            .collect();
        let c = &stats.decoder;
        let l = &c.limits;
        serde_json::json!({
            "type": "counters",
            "t_s": now.as_secs_f64(),
            "connected": stats.is_connected,
            "peers": peers,
            "frames": c.frames_ok,
            "samples": c.samples_ok,
            "bytes_in": c.bytes_in,
            "bytes_skipped": c.bytes_skipped,
            "errors": {
                "checksum": c.checksum_errors,
                "length": c.length_errors,
                "syntax": c.syntax_errors,
                "overflow": c.overflow_errors,
                "device": c.device_errors,
                "corrupt": c.corrupted_entries,
            },
            "rejected": {
                "invalid_marker": l.invalid_marker,
                "not_measured": l.not_measured,
                "zero": l.zero,
                "negative": l.negative,
                "below_min": l.below_min,
                "above_max": l.above_max,
                "non_finite": l.non_finite,
            },
            "dropped": stats.samples_dropped,
            "connects": stats.connects,
            "disconnects": stats.disconnects,
        })
    }
}

/// The `"sample"` object of one decoded range.
pub fn sample_json(s: &RangeSample) -> serde_json::Value {
    let signal = s.signal.unwrap_or_default();
    serde_json::json!({
        "type": "sample",
        "t_s": s.rx_time.as_secs_f64(),
        "peer": s.peer.0,
        "role": s.peer_role.map(|r| role_name(Some(r))),
        "range_m": s.range_m,
        "quality_pct": signal.quality_pct,
        "fp_rssi_dbm": signal.fp_rssi_dbm,
        "rx_rssi_dbm": signal.rx_rssi_dbm,
        "module_time_ms": s.module_time_ms,
    })
}

fn event_json(e: &ReaderEvent, now: Duration) -> serde_json::Value {
    let kind = match e {
        ReaderEvent::Connected { .. } => "connected",
        ReaderEvent::OpenFailed { .. } => "open_failed",
        ReaderEvent::Disconnected { .. } => "disconnected",
        ReaderEvent::ModulePhase { .. } => "module_phase",
        ReaderEvent::SamplesDropped { .. } => "samples_dropped",
        ReaderEvent::Stopped => "stopped",
    };
    let message = describe(e);
    serde_json::json!({
        "type": "event",
        "t_s": now.as_secs_f64(),
        "event": kind,
        "message": message.trim_start_matches("# "),
    })
}

/// Writes the output lines of either format.
struct Printer {
    json: bool,
}

impl Printer {
    fn event(&self, out: &mut impl Write, e: &ReaderEvent, now: Duration) -> std::io::Result<()> {
        if self.json {
            writeln!(out, "{}", event_json(e, now))
        } else {
            writeln!(out, "{}", describe(e))
        }
    }

    fn sample(&self, out: &mut impl Write, s: &RangeSample) -> std::io::Result<()> {
        if self.json {
            writeln!(out, "{}", sample_json(s))?;
        }
        Ok(())
    }

    fn report(
        &self,
        out: &mut impl Write,
        table: &mut PeerTable,
        now: Duration,
        window: Duration,
        stats: &ReaderStats,
    ) -> std::io::Result<()> {
        if self.json {
            writeln!(out, "{}", table.report_json(now, window, stats))?;
        } else {
            out.write_all(table.report(now, window, stats).as_bytes())?;
        }
        out.flush()
    }
}

fn describe(e: &ReaderEvent) -> String {
    match e {
        ReaderEvent::Connected { port } => format!("# connected {port}"),
        ReaderEvent::OpenFailed {
            port,
            error,
            retry_in,
        } => format!("# cannot open {port}: {error} (retrying every ≤ {retry_in:?})"),
        ReaderEvent::Disconnected { port, reason } => format!("# disconnected {port}: {reason:?}"),
        ReaderEvent::ModulePhase { phase } => format!("# module start-up: {phase:?}"),
        ReaderEvent::SamplesDropped { total } => format!("# monitor too slow: {total} dropped"),
        ReaderEvent::Stopped => "# reader stopped".into(),
    }
}

/// Runs the monitor on the configured serial port until `stop` is set.
pub fn run_monitor(
    opts: MonitorOptions,
    out: &mut impl Write,
    stop: &AtomicBool,
) -> Result<ReaderStats, UwbError> {
    let opener = SerialOpener::new(&opts.port_config());
    run_monitor_with(opener, opts, out, stop)
}

/// [`run_monitor`] with a custom opener.
pub fn run_monitor_with<O: PortOpener + 'static>(
    opener: O,
    opts: MonitorOptions,
    out: &mut impl Write,
    stop: &AtomicBool,
) -> Result<ReaderStats, UwbError> {
    let config = opts.port_config();
    let printer = Printer { json: opts.json };
    print_start(out, &config, opts.json)?;
    let (tx, rx) = sync_channel(1024);
    let (ev_tx, ev_rx) = std::sync::mpsc::channel();
    let reader_stop = Arc::new(AtomicBool::new(false));
    let epoch = Instant::now();
    let handle = spawn_reader_with(
        opener,
        config,
        tx,
        // The receiver lives until the reader is joined below; a failed send means the monitor
        // is already returning, with nothing left to print the event to.
        move |e| drop(ev_tx.send(e)),
        Arc::clone(&reader_stop),
        epoch,
    )?;
    let mut live = Live {
        printer,
        table: PeerTable::default(),
        collector: Collector {
            calibration: opts.calibrate,
            ranges: Vec::new(),
        },
        epoch,
        window_start: epoch.elapsed(),
    };
    let result = live.watch(&rx, &ev_rx, &handle, opts.report_interval, out, stop);
    reader_stop.store(true, Ordering::Relaxed);
    let stats = handle.join()?;
    live.drain(&rx, &ev_rx, out)?;
    live.report(out, epoch.elapsed(), &stats)?;
    result?;
    if let Some(c) = live.collector.calibration {
        print_calibration(out, &c, &live.collector.ranges, opts.json)?;
    }
    Ok(stats)
}

/// The first line: port, baud rate and protocol.
fn print_start(out: &mut impl Write, config: &UwbPortConfig, json: bool) -> std::io::Result<()> {
    if json {
        let start = serde_json::json!({
            "type": "start",
            "port": config.port,
            "baud": config.baud,
            "protocol": config.protocol.to_string(),
        });
        writeln!(out, "{start}")
    } else {
        writeln!(
            out,
            "# rangedock uwb: {} at {} bit/s, protocol {}",
            config.port, config.baud, config.protocol
        )
    }
}

/// The bias estimate of `rangedock uwb --calibrate-at-m`, or why there is none.
fn print_calibration(
    out: &mut impl Write,
    c: &Calibration,
    ranges: &[f64],
    json: bool,
) -> Result<(), UwbError> {
    let Some(estimate) = super::calibrate::estimate_bias(ranges, c.distance_m) else {
        return Err(UwbError::CalibrationStarved {
            peer: c.peer.0,
            samples: ranges.len(),
            needed: super::calibrate::MIN_SAMPLES,
        });
    };
    if json {
        writeln!(out, "{}", estimate.to_json(c.peer.0))?;
    } else {
        out.write_all(estimate.report(c.peer).as_bytes())?;
    }
    out.flush()?;
    Ok(())
}

/// What the monitor keeps while the reader runs.
struct Live {
    printer: Printer,
    table: PeerTable,
    collector: Collector,
    epoch: Instant,
    window_start: Duration,
}

impl Live {
    /// Prints samples, events and a report every `interval` until `stop` or the reader ends.
    fn watch(
        &mut self,
        rx: &Receiver<RangeSample>,
        ev_rx: &Receiver<ReaderEvent>,
        handle: &ReaderHandle,
        interval: Duration,
        out: &mut impl Write,
        stop: &AtomicBool,
    ) -> Result<(), UwbError> {
        while !stop.load(Ordering::Relaxed) {
            let now = self.epoch.elapsed();
            let due = self.window_start.saturating_add(interval);
            // Short waits keep the stop flag responsive.
            let wait = due.saturating_sub(now).min(Duration::from_millis(100));
            match rx.recv_timeout(wait) {
                Ok(s) => {
                    self.sample(out, &s)?;
                    // Everything already decoded, then one flush: live when piped.
                    for s in rx.try_iter() {
                        self.sample(out, &s)?;
                    }
                    out.flush()?;
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            self.events(ev_rx, out)?;
            let now = self.epoch.elapsed();
            if now >= due {
                self.report(out, now, &handle.stats())?;
            }
        }
        Ok(())
    }

    fn sample(&mut self, out: &mut impl Write, s: &RangeSample) -> std::io::Result<()> {
        self.table.record(s);
        self.collector.record(s);
        self.printer.sample(out, s)
    }

    fn events(&self, ev_rx: &Receiver<ReaderEvent>, out: &mut impl Write) -> std::io::Result<()> {
        for e in ev_rx.try_iter() {
            self.printer.event(out, &e, self.epoch.elapsed())?;
        }
        Ok(())
    }

    /// What is left in the channels once the reader has stopped.
    fn drain(
        &mut self,
        rx: &Receiver<RangeSample>,
        ev_rx: &Receiver<ReaderEvent>,
        out: &mut impl Write,
    ) -> std::io::Result<()> {
        for s in rx.try_iter() {
            self.sample(out, &s)?;
        }
        self.events(ev_rx, out)
    }

    /// The report of the window ending at `now`; starts the next window.
    fn report(
        &mut self,
        out: &mut impl Write,
        now: Duration,
        stats: &ReaderStats,
    ) -> std::io::Result<()> {
        let window = now.saturating_sub(self.window_start);
        self.printer
            .report(out, &mut self.table, now, window, stats)?;
        self.window_start = now;
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::nlink::tests::vendor_node_frame2;
    use std::io::{self, Read};

    #[test]
    fn report_lists_each_peer_with_rate_and_counters() {
        let mut t = PeerTable::default();
        for i in 0..10u64 {
            t.record(&RangeSample {
                peer: PeerId(7),
                peer_role: Some(NodeRole::ANCHOR),
                range_m: 2.5,
                module_time_ms: None,
                rx_time: Duration::from_millis(100 * i),
                signal: None,
                protocol: Protocol::Nlink,
            });
        }
        let mut stats = ReaderStats {
            is_connected: true,
            ..ReaderStats::default()
        };
        stats.decoder.checksum_errors = 3;
        let r = t.report(Duration::from_millis(1000), Duration::from_secs(1), &stats);
        assert!(r.contains("connected, 1 peer(s)"), "{r}");
        assert!(r.contains("7 (0x7)"), "{r}");
        assert!(r.contains("2.500"), "{r}");
        assert!(r.contains("10.0"), "{r}");
        assert!(r.contains("checksum 3"), "{r}");
        let again = t.report(Duration::from_millis(2000), Duration::from_secs(1), &stats);
        assert!(again.contains(" 0.0 "), "window count resets: {again}");
    }

    /// Serves one NLink frame, then sets the stop flag on the next read.
    struct OneFrame {
        frame: Option<Vec<u8>>,
        stop: Arc<AtomicBool>,
    }

    impl Read for OneFrame {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            match self.frame.take() {
                Some(f) => {
                    buf[..f.len()].copy_from_slice(&f);
                    Ok(f.len())
                }
                None => {
                    self.stop.store(true, Ordering::Relaxed);
                    std::thread::sleep(Duration::from_millis(5));
                    Err(io::ErrorKind::TimedOut.into())
                }
            }
        }
    }

    impl Write for OneFrame {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn monitor_prints_ranges_of_all_peers_until_stopped() {
        let stop = Arc::new(AtomicBool::new(false));
        let mut once = Some(OneFrame {
            frame: Some(vendor_node_frame2()),
            stop: Arc::clone(&stop),
        });
        let opener = move || once.take().ok_or_else(|| io::Error::other("gone"));
        let mut out = Vec::new();
        let stats = run_monitor_with(
            opener,
            MonitorOptions::new("fake", Protocol::Nlink),
            &mut out,
            &stop,
        )
        .unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(stats.samples_sent, 4, "{text}");
        assert!(text.contains("# connected fake"), "{text}");
        for peer in ["0 (0x0)", "1 (0x1)", "2 (0x2)", "3 (0x3)"] {
            assert!(text.contains(peer), "{peer} missing: {text}");
        }
        assert!(text.contains("6.728"), "{text}");
    }
}
