//! Unit tests of `reader.rs`.

use super::*;
use crate::uwb::nlink::tests::docking_node_frame3;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, sync_channel};

const WAIT: Duration = Duration::from_secs(10);

/// A reader on `opener` delivering to `tx`, with its events and its stop flag.
fn spawn_scripted<O: PortOpener + 'static>(
    opener: O,
    config: UwbPortConfig,
    tx: SyncSender<RangeSample>,
) -> (ReaderHandle, Receiver<ReaderEvent>, Arc<AtomicBool>) {
    let (on_event, ev) = events();
    let stop = Arc::new(AtomicBool::new(false));
    let h = spawn_reader_with(
        opener,
        config,
        tx,
        on_event,
        Arc::clone(&stop),
        Instant::now(),
    )
    .unwrap();
    (h, ev, stop)
}

fn events() -> (
    impl FnMut(ReaderEvent) + Send + 'static,
    Receiver<ReaderEvent>,
) {
    let (tx, rx) = std::sync::mpsc::channel();
    (move |e| drop(tx.send(e)), rx)
}

fn wait_event(rx: &Receiver<ReaderEvent>, want: impl Fn(&ReaderEvent) -> bool) -> ReaderEvent {
    let deadline = Instant::now() + WAIT;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(e) if want(&e) => return e,
            Ok(_) => {}
            Err(e) => panic!("no matching event: {e}"),
        }
    }
}

fn config(port: &str, protocol: Protocol) -> UwbPortConfig {
    let mut c = UwbPortConfig::new(port, protocol, PeerId(0));
    c.backoff = Backoff {
        initial: Duration::from_millis(10),
        max: Duration::from_millis(100),
    };
    c
}

/// Scripted stream: yields chunks, then times out (no data) or returns EOF.
struct Script {
    chunks: Vec<Vec<u8>>,
    then_eof: bool,
    written: Arc<Mutex<Vec<u8>>>,
}

impl Read for Script {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.chunks.is_empty() {
            if self.then_eof {
                return Ok(0);
            }
            std::thread::sleep(Duration::from_millis(5));
            return Err(io::ErrorKind::TimedOut.into());
        }
        let c = self.chunks.remove(0);
        let n = c.len().min(buf.len());
        buf[..n].copy_from_slice(&c[..n]);
        Ok(n)
    }
}

impl Write for Script {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.written.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn reconnects_after_eof_and_reports_each_change_once() {
    let frame = docking_node_frame3();
    let mut opens = 0;
    let f = frame.clone();
    let opener = move || {
        opens += 1;
        match opens {
            1 => Err(io::Error::new(io::ErrorKind::NotFound, "no such device")),
            2 => Err(io::Error::new(io::ErrorKind::NotFound, "no such device")),
            3 => Ok(Script {
                chunks: vec![f.clone()],
                then_eof: true,
                written: Default::default(),
            }),
            _ => Ok(Script {
                chunks: vec![f[..10].to_vec(), f[10..].to_vec()],
                then_eof: false,
                written: Default::default(),
            }),
        }
    };
    let (tx, rx) = sync_channel(16);
    let (h, ev, stop) = spawn_scripted(opener, config("script", Protocol::Nlink), tx);
    for _ in 0..2 {
        let s = rx.recv_timeout(WAIT).unwrap();
        assert_eq!((s.peer, s.range_m), (PeerId(0), 2.5));
    }
    stop.store(true, Ordering::Relaxed);
    let stats = h.join().unwrap();
    let all: Vec<_> = ev.try_iter().collect();
    let open_failed = all
        .iter()
        .filter(|e| matches!(e, ReaderEvent::OpenFailed { .. }))
        .count();
    assert_eq!(open_failed, 1, "{all:?}");
    assert!(matches!(all[1], ReaderEvent::Connected { .. }), "{all:?}");
    assert!(
        matches!(
            all[2],
            ReaderEvent::Disconnected {
                reason: DisconnectReason::EndOfFile,
                ..
            }
        ),
        "{all:?}"
    );
    assert!(matches!(all.last(), Some(ReaderEvent::Stopped)));
    assert_eq!(
        (stats.connects, stats.disconnects, stats.samples_sent),
        (2, 1, 2)
    );
}

#[test]
fn full_channel_drops_newest_and_reports_once() {
    let frame = docking_node_frame3();
    let chunks = vec![frame.clone(); 5];
    let mut once = Some(Script {
        chunks,
        then_eof: false,
        written: Default::default(),
    });
    let opener = move || once.take().ok_or_else(|| io::Error::other("gone"));
    let (tx, rx) = sync_channel(2);
    let (h, ev, stop) = spawn_scripted(opener, config("script", Protocol::Nlink), tx);
    wait_event(&ev, |e| {
        matches!(e, ReaderEvent::SamplesDropped { total: 1 })
    });
    let deadline = Instant::now() + WAIT;
    while h.stats().samples_dropped < 3 {
        assert!(Instant::now() < deadline);
        std::thread::yield_now();
    }
    stop.store(true, Ordering::Relaxed);
    let stats = h.join().unwrap();
    assert_eq!((stats.samples_sent, stats.samples_dropped), (2, 3));
    assert_eq!(rx.try_iter().count(), 2);
    assert!(
        ev.try_iter()
            .all(|e| !matches!(e, ReaderEvent::SamplesDropped { .. }))
    );
}

/// Reads the vendor NodeFrame3 (peers 0..3; peer 3 listed as a neighbour) once through a
/// reader configured by `configure`, and returns the first `want` samples and the stats.
fn read_vendor_frame3(
    want: usize,
    configure: impl FnOnce(&mut UwbPortConfig),
) -> (Vec<RangeSample>, ReaderStats) {
    let mut once = Some(Script {
        chunks: vec![crate::uwb::nlink::tests::vendor_node_frame3()],
        then_eof: false,
        written: Default::default(),
    });
    let opener = move || once.take().ok_or_else(|| io::Error::other("gone"));
    let mut c = config("script", Protocol::Nlink);
    c.neighbour_ids = vec![PeerId(3)];
    configure(&mut c);
    let (tx, rx) = sync_channel(16);
    let stop = Arc::new(AtomicBool::new(false));
    let h = spawn_reader_with(opener, c, tx, |_| {}, Arc::clone(&stop), Instant::now()).unwrap();
    let got: Vec<_> = (0..want).map(|_| rx.recv_timeout(WAIT).unwrap()).collect();
    stop.store(true, Ordering::Relaxed);
    (got, h.join().unwrap())
}

#[test]
fn unlisted_peers_are_dropped_unless_configured() {
    for (policy, want) in [(UnlistedPeers::Drop, 2), (UnlistedPeers::Deliver, 4)] {
        let (samples, stats) = read_vendor_frame3(want, |c| c.unlisted_peers = policy);
        let got: Vec<_> = samples.iter().map(|s| s.peer).collect();
        assert_eq!(stats.samples_sent, want as u64);
        if policy == UnlistedPeers::Drop {
            assert_eq!(got, vec![PeerId(0), PeerId(3)]);
            assert_eq!(stats.unlisted_peer_samples, 2);
        }
    }
}

#[test]
fn known_bias_comes_off_the_anchor_ranges_only() {
    let read = |bias: f64| -> Vec<(PeerId, f64)> {
        let (samples, _) = read_vendor_frame3(2, |c| c.range_bias_m = bias);
        samples.iter().map(|s| (s.peer, s.range_m)).collect()
    };
    let plain = read(0.0);
    let biased = read(0.25);
    assert_eq!(plain[0].0, PeerId(0));
    assert!(
        (plain[0].1 - biased[0].1 - 0.25).abs() < 1e-12,
        "{plain:?} {biased:?}"
    );
    assert_eq!(plain[1], biased[1], "the neighbour's range is untouched");
}

#[test]
fn dwm1001_tlv_reader_probes_then_polls() {
    let written: Arc<Mutex<Vec<u8>>> = Default::default();
    let w = Arc::clone(&written);
    let response = crate::uwb::test_support::hex(
        "40 01 00 41 0d d2 04 00 00 29 09 00 00 37 02 00 00 55 49 15 01
         51 11 29 09 00 00 64 00 00 00 00 00 00 00 00 d0 07 00 00 64",
    );
    // A module that answers every loc_get request it has been sent.
    struct Module {
        written: Arc<Mutex<Vec<u8>>>,
        answered: usize,
        response: Vec<u8>,
    }
    impl Read for Module {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            let requests = self.written.lock().unwrap().len() / 2;
            if requests > self.answered {
                self.answered += 1;
                buf[..self.response.len()].copy_from_slice(&self.response);
                return Ok(self.response.len());
            }
            std::thread::sleep(Duration::from_millis(5));
            Err(io::ErrorKind::TimedOut.into())
        }
    }
    impl Write for Module {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.written.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }
    let mut once = Some(Module {
        written: w,
        answered: 0,
        response,
    });
    let opener = move || once.take().ok_or_else(|| io::Error::other("gone"));
    let mut c = config("script", Protocol::Dwm1001Tlv);
    c.anchor_id = PeerId(0x1151);
    let (tx, rx) = sync_channel(16);
    let (h, ev, stop) = spawn_scripted(opener, c, tx);
    wait_event(&ev, |e| {
        matches!(
            e,
            ReaderEvent::ModulePhase {
                phase: StartupPhase::Ready
            }
        )
    });
    for _ in 0..3 {
        let s = rx.recv_timeout(WAIT).unwrap();
        assert_eq!((s.peer, s.range_m), (PeerId(0x1151), 2.345));
    }
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let w = written.lock().unwrap();
    assert!(w.chunks(2).all(|c| c == LOC_GET));
}
const LOC_GET: [u8; 2] = crate::uwb::dwm1001::LOC_GET_REQUEST;

/// A temp directory holding a symlink the reader is configured with.
struct LinkDir(PathBuf);

impl LinkDir {
    fn new() -> Self {
        let d = std::env::temp_dir().join(format!(
            "uwb-pty-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        // A directory left by an earlier run may or may not be there.
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
    fn path(&self) -> PathBuf {
        self.0.join("tag")
    }
    fn point_to(&self, target: &str) {
        // The link may not exist yet.
        let _ = std::fs::remove_file(self.path());
        std::os::unix::fs::symlink(target, self.path()).unwrap();
    }
}

impl Drop for LinkDir {
    fn drop(&mut self) {
        // Best-effort clean-up of a temp directory; a leftover is harmless.
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn pty() -> (serialport::TTYPort, serialport::TTYPort, String) {
    use serialport::SerialPort;
    let (master, slave) = serialport::TTYPort::pair().unwrap();
    let name = slave.name().unwrap();
    (master, slave, name)
}

/// Writes a frame on the master until a sample arrives (the reader may still be opening).
fn write_until_sample(master: &mut serialport::TTYPort, rx: &Receiver<RangeSample>) -> RangeSample {
    let deadline = Instant::now() + WAIT;
    loop {
        master.write_all(&docking_node_frame3()).unwrap();
        if let Ok(s) = rx.recv_timeout(Duration::from_millis(100)) {
            return s;
        }
        assert!(Instant::now() < deadline, "no sample from pty");
    }
}

#[test]
fn reader_survives_pty_close_and_reopen() {
    let dir = LinkDir::new();
    let (mut master, slave, name) = pty();
    dir.point_to(&name);
    let port = dir.path().to_string_lossy().into_owned();
    let (tx, rx) = sync_channel(64);
    let (on_event, ev) = events();
    let stop = Arc::new(AtomicBool::new(false));
    let h = spawn_reader(
        config(&port, Protocol::Nlink),
        tx,
        on_event,
        Arc::clone(&stop),
        Instant::now(),
    )
    .unwrap();
    wait_event(&ev, |e| matches!(e, ReaderEvent::Connected { .. }));
    let s = write_until_sample(&mut master, &rx);
    assert_eq!(
        (s.peer, s.range_m, s.module_time_ms),
        (PeerId(0), 2.5, Some(123_456))
    );

    // WHEN the pty goes away (unplug)
    drop(master);
    drop(slave);
    // THEN the reader reports one disconnect
    wait_event(&ev, |e| matches!(e, ReaderEvent::Disconnected { .. }));

    // WHEN a new device appears at the configured path
    let (mut master2, _slave2, name2) = pty();
    dir.point_to(&name2);
    // THEN the reader reconnects and delivers again
    wait_event(&ev, |e| matches!(e, ReaderEvent::Connected { .. }));
    while rx.try_recv().is_ok() {}
    let s = write_until_sample(&mut master2, &rx);
    assert_eq!(s.range_m, 2.5);

    stop.store(true, Ordering::Relaxed);
    let stats = h.join().unwrap();
    assert!(stats.connects >= 2 && stats.disconnects >= 1, "{stats:?}");
    assert_eq!(stats.decoder.decode_errors(), 0);
}
