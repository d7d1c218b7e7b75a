//! Footprint benchmark: `rangedock run` against the SITL (PX4 personality, MAVLink over loopback
//! UDP, the UWB tag on a pty, step log + tlog on), side by side with the peers a user would run
//! instead — a minimal pymavlink loop and `mavsdk_server` driven by a MAVSDK-Python client —
//! at each docking rate. Prints tables; asserts nothing.
//!
//! ```text
//! cargo build --release --workspace        # rangedock and rangedock-sitl
//! RANGEDOCK_PYTHON=target/ci-venv/bin/python cargo bench --bench footprint
//! cargo bench --bench footprint -- --duration-s 15 --rates 50 --no-variants   # a short run
//! cargo bench --bench footprint -- --duration-s 40 --rates 50 --no-variants --no-peers --bare
//! ```
//!
//! The variants include a bare loop (`--bare` adds it alone): this bench's own binary, run as
//! a process that does only what a once-per-period service must on this link (see
//! [`bare_loop`]), to show what the machine charges for the wake-ups themselves.
//!
//! Per process, over a steady-state window (default 60 s, `--duration-s` or
//! `FOOTPRINT_DURATION_S`) that starts `--settle-s` after the loop is running (rangedock: phase
//! `docking`; the peers: they print `STEADY` after arming, take-off and OFFBOARD):
//! - RSS median / max, sampling `/proc/PID/status` VmRSS every 250 ms;
//! - CPU mean, % of one core: utime + stime from `/proc/PID/stat` over the window's wall time;
//! - setpoints the SITL received per second, and the period between them (p50 / p99 / max), as
//!   stamped by the SITL's reader thread (`rangedock-sitl --setpoint-log`);
//! - for rangedock, from its step log: the period between ticks that sent a setpoint, and the
//!   age of the newest position and range at that moment (p50 / p99 / max), against the bound
//!   one period + the sensor's own interval; and which of its threads used the CPU, with their
//!   wake-ups (context switches) per second.
//!
//! The service sets the autopilot's streams to what it reads (`src/service/streams.rs`:
//! GLOBAL_POSITION_INT and SYS_STATUS off, ATTITUDE at 10 Hz). "rangedock, PX4's default
//! streams" is the same service with the bench, as a ground station would on the side, putting
//! them back to PX4's onboard defaults once docking runs: it shows what the trim saves.
//!
//! Every child is killed when the bench ends, also on a panic, and each one is bounded on its
//! own (SITL `--duration-s`, the peers `--max-s`), so nothing outlives a killed bench for long.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant, SystemTime};

use mavlink::dialects::common::{MavCmd, MavMessage};
use mavlink::{MavHeader, MavlinkVersion};
use rangedock::autopilot::translate::VehicleEvent;
use rangedock::flightlog::StepRecord;
use rangedock::geometry::Ned;
use rangedock::service::streams::PLAN;

type Result<T> = std::result::Result<T, String>;

/// The SITL's UWB frame rate (Hz), passed explicitly: the range age bound is one period plus
/// this interval (the step log only shows the samples a tick happened to see, too few at 10 Hz
/// to give the tag's own interval).
const UWB_RATE_HZ: f64 = 25.0;
/// LOCAL_POSITION_NED's rate, as the service asks for it (`src/service/streams.rs`). Read per
/// tick, position events carry the time they were drained, so their own gaps do not give the
/// autopilot's interval.
const POSITION_RATE_HZ: f64 = 30.0;

/// What to run.
struct Options {
    duration_s: f64,
    settle_s: f64,
    rates_hz: Vec<f64>,
    peers: bool,
    /// Also the variants that show what the trim and the per-tick reads save.
    variants: bool,
    /// Also the bare loop (with the variants, or alone with `--bare`).
    bare: bool,
    python: Option<String>,
}

fn options() -> Result<Options> {
    let mut o = Options {
        duration_s: std::env::var("FOOTPRINT_DURATION_S")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(60.0),
        settle_s: 3.0,
        rates_hz: vec![10.0, 50.0],
        peers: true,
        variants: true,
        bare: false,
        python: std::env::var("RANGEDOCK_PYTHON")
            .ok()
            .filter(|p| !p.is_empty()),
    };
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or(format!("{name} needs a value"));
        match a.as_str() {
            // cargo bench passes this to harness = false benches.
            "--bench" => {}
            "--duration-s" => {
                o.duration_s = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?;
            }
            "--settle-s" => o.settle_s = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?,
            "--rates" => {
                o.rates_hz = value(&a)?
                    .split(',')
                    .map(|r| r.trim().parse::<f64>().map_err(|e| format!("{a}: {e}")))
                    .collect::<Result<_>>()?;
            }
            "--no-peers" => o.peers = false,
            "--no-variants" => o.variants = false,
            "--bare" => o.bare = true,
            other => {
                return Err(format!(
                    "unknown argument {other:?}; flags: --duration-s S, --settle-s S, \
                     --rates 10,50, --no-peers, --no-variants"
                ));
            }
        }
    }
    let rate_ok = |r: &f64| *r > 0.0 && *r <= 200.0;
    if o.duration_s.is_nan() || o.duration_s <= 0.0 || !o.rates_hz.iter().all(rate_ok) {
        return Err("--duration-s must be > 0 and every rate in (0, 200] Hz".to_owned());
    }
    Ok(o)
}

// ---------------------------------------------------------------------------------------------
// Processes

/// Children killed (SIGKILL) and reaped on drop, in reverse start order: also on a panic.
#[derive(Default)]
struct Procs {
    children: Vec<(String, Child)>,
}

impl Procs {
    fn add(&mut self, name: &str, child: Child) -> u32 {
        let pid = child.id();
        self.children.push((name.to_owned(), child));
        pid
    }

    /// Fails if a child has exited.
    fn check_alive(&mut self) -> Result<()> {
        for (name, child) in &mut self.children {
            if let Ok(Some(status)) = child.try_wait() {
                return Err(format!("{name} exited early ({status})"));
            }
        }
        Ok(())
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for (_, child) in self.children.iter_mut().rev() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Lines of a child's stdout, read on a thread (which keeps draining it).
fn lines_of(stdout: ChildStdout) -> Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(|l| l.ok()) {
            if tx.send(line).is_err() {
                // Nobody listens any more; keep draining so the child never blocks.
                continue;
            }
        }
    });
    rx
}

/// The first line containing `needle`, with what follows it.
fn wait_line(rx: &Receiver<String>, needle: &str, timeout: Duration) -> Result<String> {
    let deadline = Instant::now() + timeout;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(line) => {
                if let Some(i) = line.find(needle) {
                    return Ok(line[i + needle.len()..].trim().to_owned());
                }
            }
            Err(_) => return Err(format!("no `{needle}` within {timeout:?}")),
        }
    }
}

fn wait_file_contains(
    path: &Path,
    needle: &str,
    timeout: Duration,
    procs: &mut Procs,
) -> Result<()> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if std::fs::read_to_string(path).is_ok_and(|t| t.contains(needle)) {
            return Ok(());
        }
        procs.check_alive()?;
        std::thread::sleep(Duration::from_millis(100));
    }
    Err(format!(
        "no `{needle}` in {} within {timeout:?}",
        path.display()
    ))
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

struct Binaries {
    rangedock: PathBuf,
    sitl: PathBuf,
}

/// `target/release/rangedock` is built by `cargo bench` itself; the SITL, another package of
/// the workspace, is built here if it is missing.
fn binaries() -> Result<Binaries> {
    let rangedock = PathBuf::from(env!("CARGO_BIN_EXE_rangedock"));
    let sitl = rangedock.with_file_name("rangedock-sitl");
    if !sitl.exists() {
        eprintln!("{} missing: building it", sitl.display());
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
        let status = Command::new(cargo)
            .args(["build", "--release", "-p", "rangedock-sitl"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .status()
            .map_err(|e| format!("cargo build: {e}"))?;
        if !status.success() || !sitl.exists() {
            return Err(format!(
                "cannot build {}: run `cargo build --release --workspace`",
                sitl.display()
            ));
        }
    }
    Ok(Binaries { rangedock, sitl })
}

fn scratch_dir(name: &str) -> Result<PathBuf> {
    let dir =
        std::env::temp_dir().join(format!("rangedock-footprint-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(dir)
}

/// A running SITL (PX4 personality over UDP).
struct Sitl {
    /// Its bound MAVLink address (`udpout:` clients send here; it latches onto the first).
    local: String,
    uwb_link: PathBuf,
    setpoints: PathBuf,
    /// Where it sends until a client talks to it; held so the port is never reused.
    _sink: Option<UdpSocket>,
}

fn start_sitl(
    bin: &Binaries,
    dir: &Path,
    remote: Option<&str>,
    uwb: bool,
    bound_s: f64,
    procs: &mut Procs,
) -> Result<Sitl> {
    let uwb_link = dir.join("tag");
    let setpoints = dir.join("setpoints.csv");
    let (sink, remote) = match remote {
        Some(r) => (None, r.to_owned()),
        None => {
            let sink = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
            let addr = sink.local_addr().map_err(|e| e.to_string())?.to_string();
            (Some(sink), addr)
        }
    };
    let log = std::fs::File::create(dir.join("sitl.log")).map_err(|e| e.to_string())?;
    let mut command = Command::new(&bin.sitl);
    command
        .args([
            "--autopilot",
            "px4",
            "--seed",
            "7",
            "--udp-bind",
            "127.0.0.1:0",
        ])
        .args(["--udp-remote", &remote])
        .arg("--setpoint-log")
        .arg(&setpoints)
        .args(["--duration-s", &format!("{bound_s:.0}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log));
    if uwb {
        command.arg("--uwb-link").arg(&uwb_link);
        command.args(["--uwb-rate-hz", &UWB_RATE_HZ.to_string()]);
    } else {
        command.arg("--no-uwb");
    }
    let mut child = command
        .spawn()
        .map_err(|e| format!("{}: {e}", bin.sitl.display()))?;
    let stdout = child.stdout.take().ok_or("no SITL stdout")?;
    procs.add("rangedock-sitl", child);
    let local = rangedock::demo::wait_for_sitl(stdout, Duration::from_secs(30))?
        .into_iter()
        .find(|e| e.vehicle == 1)
        .map(|e| e.address);
    Ok(Sitl {
        local: local.ok_or("the SITL printed no MAVLINK line")?,
        uwb_link,
        setpoints,
        _sink: sink,
    })
}

// ---------------------------------------------------------------------------------------------
// /proc sampling

/// utime + stime (clock ticks) and the thread's name, from a `stat` file.
fn stat_ticks(path: &Path) -> Option<(String, u64)> {
    let text = std::fs::read_to_string(path).ok()?;
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let name = text[open + 1..close].to_owned();
    // Fields after the name start at field 3 (state); utime and stime are fields 14 and 15.
    let fields: Vec<&str> = text[close + 2..].split_whitespace().collect();
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some((name, utime + stime))
}

fn status_field(path: &Path, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    line[key.len()..].split_whitespace().next()?.parse().ok()
}

/// Per thread of `pid`: name, CPU ticks, context switches (voluntary + not).
fn threads(pid: u32) -> HashMap<u32, (String, u64, u64)> {
    let mut out = HashMap::new();
    let Ok(dir) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return out;
    };
    for entry in dir.flatten() {
        let Some(tid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let path = entry.path();
        if let Some((name, ticks)) = stat_ticks(&path.join("stat")) {
            let status = path.join("status");
            let switches = status_field(&status, "voluntary_ctxt_switches:").unwrap_or(0)
                + status_field(&status, "nonvoluntary_ctxt_switches:").unwrap_or(0);
            out.insert(tid, (name, ticks, switches));
        }
    }
    out
}

fn clock_ticks_per_s() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(100.0)
}

/// One process over the window.
#[derive(Default, Clone)]
struct Usage {
    rss_median_mib: f64,
    rss_max_mib: f64,
    cpu_pct: f64,
    /// name → (CPU % of a core, wake-ups per second), per thread name.
    threads: Vec<(String, f64, f64)>,
}

struct Window {
    unix_start: f64,
    unix_end: f64,
    usage: Vec<Usage>,
}

/// Samples `pids` for `duration_s`.
fn measure(pids: &[u32], duration_s: f64, procs: &mut Procs) -> Result<Window> {
    let tck = clock_ticks_per_s();
    let before: Vec<_> = pids.iter().map(|p| threads(*p)).collect();
    let cpu0: Vec<u64> = pids
        .iter()
        .map(|p| stat_ticks(Path::new(&format!("/proc/{p}/stat"))).map_or(0, |s| s.1))
        .collect();
    let unix_start = unix_now();
    let started = Instant::now();
    let mut rss: Vec<Vec<f64>> = vec![Vec::new(); pids.len()];
    while started.elapsed().as_secs_f64() < duration_s {
        for (i, p) in pids.iter().enumerate() {
            if let Some(kib) = status_field(Path::new(&format!("/proc/{p}/status")), "VmRSS:") {
                rss[i].push(kib as f64 / 1024.0);
            }
        }
        procs.check_alive()?;
        std::thread::sleep(Duration::from_millis(250));
    }
    let cpu1: Vec<u64> = pids
        .iter()
        .map(|p| stat_ticks(Path::new(&format!("/proc/{p}/stat"))).map_or(0, |s| s.1))
        .collect();
    let after: Vec<_> = pids.iter().map(|p| threads(*p)).collect();
    let wall = started.elapsed().as_secs_f64();
    let unix_end = unix_now();
    let usage = (0..pids.len())
        .map(|i| {
            let mut by_name: HashMap<String, (f64, f64)> = HashMap::new();
            for (tid, (name, ticks, switches)) in &after[i] {
                let (t0, s0) = before[i].get(tid).map_or((0, 0), |b| (b.1, b.2));
                let e = by_name.entry(name.clone()).or_default();
                e.0 += (ticks - t0.min(*ticks)) as f64 / tck / wall * 100.0;
                e.1 += (switches - s0.min(*switches)) as f64 / wall;
            }
            let mut threads: Vec<_> = by_name.into_iter().map(|(n, (c, w))| (n, c, w)).collect();
            threads.sort_by(|a, b| b.1.total_cmp(&a.1));
            Usage {
                rss_median_mib: percentile(&rss[i], 50.0),
                rss_max_mib: rss[i].iter().copied().fold(0.0, f64::max),
                cpu_pct: (cpu1[i].saturating_sub(cpu0[i])) as f64 / tck / wall * 100.0,
                threads,
            }
        })
        .collect();
    Ok(Window {
        unix_start,
        unix_end,
        usage,
    })
}

fn percentile(values: &[f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * (v.len() - 1) as f64).round() as usize;
    v[rank.min(v.len() - 1)]
}

/// p50 / p99 / max of `values`.
#[derive(Clone, Copy)]
struct Spread {
    p50: f64,
    p99: f64,
    max: f64,
}

impl Spread {
    fn of(values: &[f64]) -> Self {
        Self {
            p50: percentile(values, 50.0),
            p99: percentile(values, 99.0),
            max: values.iter().copied().fold(f64::NAN, f64::max),
        }
    }

    fn ms(&self) -> String {
        format!("{:.1} / {:.1} / {:.1}", self.p50, self.p99, self.max)
    }
}

/// Setpoints the SITL stamped inside the window: (per second, periods in ms).
fn received(path: &Path, window: &Window) -> (f64, Spread) {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let times: Vec<f64> = text
        .lines()
        .filter_map(|l| l.split(',').next()?.parse::<f64>().ok())
        .filter(|t| *t >= window.unix_start && *t <= window.unix_end)
        .collect();
    let periods: Vec<f64> = times.windows(2).map(|w| (w[1] - w[0]) * 1e3).collect();
    let rate = times.len() as f64 / (window.unix_end - window.unix_start);
    (rate, Spread::of(&periods))
}

// ---------------------------------------------------------------------------------------------
// The step log

/// What rangedock's step log says about the window.
struct Ages {
    /// Period between ticks that sent a setpoint (ms).
    send_period: Spread,
    position_age: Spread,
    range_age: Spread,
    /// The sensors' own intervals (ms): position from the step log's events (median), range
    /// from the tag's configured rate.
    position_interval_ms: f64,
    range_interval_ms: f64,
    /// Setpoints whose position / range was older than the bound.
    position_late: usize,
    range_late: usize,
    setpoints: usize,
}

fn step_log(dir: &Path) -> Result<PathBuf> {
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    entries
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        .ok_or_else(|| format!("no step log in {}", dir.display()))
}

/// `epoch_unix`: the wall time the service started (its `t_s` = 0), near enough for choosing the
/// window's records.
/// `drained`: positions were read per tick, so each is stamped up to one period after it
/// arrived; a position then counts as late when its stamped age plus one period is over the
/// bound.
fn ages(
    path: &Path,
    epoch_unix: f64,
    window: &Window,
    period_ms: f64,
    drained: bool,
) -> Result<Ages> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut last_position_s: Option<f64> = None;
    let (mut send_t, mut position_age, mut range_age) = (Vec::new(), Vec::new(), Vec::new());
    for line in BufReader::new(file).lines().skip(1).map_while(|l| l.ok()) {
        // The last line may be cut short by the kill.
        let Ok(record) = serde_json::from_str::<StepRecord>(&line) else {
            continue;
        };
        let Some(input) = &record.input else {
            continue;
        };
        let inside = {
            let at = epoch_unix + record.t_s;
            at >= window.unix_start && at <= window.unix_end
        };
        for event in &input.events {
            if let VehicleEvent::Position { .. } = event.event {
                last_position_s = Some(event.at_s);
            }
        }
        if !inside {
            continue;
        }
        if record.sent_m_s.is_none() {
            continue;
        }
        send_t.push(record.t_s);
        if let Some(p) = last_position_s {
            position_age.push((record.t_s - p) * 1e3);
        }
        if let Some(r) = input.range {
            range_age.push((record.t_s - r.rx_s) * 1e3);
        }
    }
    let position_interval_ms = 1e3 / POSITION_RATE_HZ;
    let range_interval_ms = 1e3 / UWB_RATE_HZ;
    let late =
        |ages: &[f64], interval: f64| ages.iter().filter(|a| **a > period_ms + interval).count();
    let drain_allowance_ms = if drained { period_ms } else { 0.0 };
    let positions_with_allowance: Vec<f64> = position_age
        .iter()
        .map(|a| a + drain_allowance_ms)
        .collect();
    Ok(Ages {
        send_period: Spread::of(
            &send_t
                .windows(2)
                .map(|w| (w[1] - w[0]) * 1e3)
                .collect::<Vec<_>>(),
        ),
        position_late: late(&positions_with_allowance, position_interval_ms),
        range_late: late(&range_age, range_interval_ms),
        position_age: Spread::of(&position_age),
        range_age: Spread::of(&range_age),
        position_interval_ms,
        range_interval_ms,
        setpoints: send_t.len(),
    })
}

// ---------------------------------------------------------------------------------------------
// Scenarios

/// One row of the table.
struct Row {
    process: String,
    rate_hz: f64,
    usage: Usage,
    /// Setpoints received by the SITL per second and their periods; `None` for a row that sends
    /// nothing itself (the MAVSDK client's setpoints are counted on the server's row).
    received: Option<(f64, Spread)>,
    ages: Option<Ages>,
}

fn mission_text(sitl: &Sitl, period_s: f64, logs: &Path) -> String {
    rangedock::demo::sitl_mission_toml(
        &format!("dimension = 2\noffset_m = [6.0, -3.0]\nperiod_s = {period_s}"),
        &format!("udpout:{}", sitl.local),
        &sitl.uwb_link,
        logs,
        // Never "docked": the loop stays in its steady state for the whole window.
        "on_docked = \"hold\"\ndocked_hold_s = 3600.0",
    )
}

/// Asks the SITL, from a socket of our own, to send the streams rangedock trimmed at PX4's
/// onboard default rates again (interval 0; the replies go to rangedock, which ignores them).
fn restore_default_streams(sitl: &Sitl) -> Result<()> {
    let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let header = MavHeader {
        system_id: 254,
        component_id: 190,
        sequence: 0,
    };
    // (message id, interval µs; 0 = the stack's default)
    let wanted: [(u32, f32); 3] = [(33, 0.0), (1, 0.0), (30, 0.0)];
    for (id, interval_us) in wanted {
        let message = rangedock::autopilot::translate::command(
            1,
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        socket
            .send_to(&frame(header, &message)?, &sitl.local)
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// `message` as one MAVLink 2 frame.
fn frame(header: MavHeader, message: &MavMessage) -> Result<Vec<u8>> {
    let mut frame = Vec::with_capacity(64);
    mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, message)
        .map_err(|e| e.to_string())?;
    Ok(frame)
}

/// How the service is run.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Variant {
    /// As shipped.
    Shipped,
    /// With PX4's default streams put back once docking runs.
    DefaultStreams,
    /// Reading each message as it arrives (`RANGEDOCK_RECEIVE=per_message`).
    PerMessage,
    /// Without the ground station's telemetry (`service.telemetry_hz = 0`): what its
    /// NAMED_VALUE_FLOAT at the default 5 Hz costs.
    NoTelemetry,
}

impl Variant {
    fn label(self) -> &'static str {
        match self {
            Variant::Shipped => "`rangedock run`",
            Variant::DefaultStreams => "`rangedock run`, PX4's default streams",
            Variant::PerMessage => "`rangedock run`, read per message",
            Variant::NoTelemetry => "`rangedock run`, no telemetry",
        }
    }
}

fn run_rangedock(bin: &Binaries, o: &Options, rate_hz: f64, variant: Variant) -> Result<Row> {
    let mut procs = Procs::default();
    let dir = scratch_dir(&format!("rangedock-{rate_hz}-{variant:?}"))?;
    let bound_s = o.duration_s + o.settle_s + 120.0;
    let sitl = start_sitl(bin, &dir, None, true, bound_s, &mut procs)?;
    let logs = dir.join("logs");
    let mission = dir.join("mission.toml");
    std::fs::write(&mission, mission_text(&sitl, 1.0 / rate_hz, &logs))
        .map_err(|e| e.to_string())?;
    let stderr_path = dir.join("rangedock.log");
    let stderr = std::fs::File::create(&stderr_path).map_err(|e| e.to_string())?;
    let epoch_unix = unix_now();
    let mut command = Command::new(&bin.rangedock);
    if variant == Variant::PerMessage {
        command.env("RANGEDOCK_RECEIVE", "per_message");
    }
    command.args(["run", "--config"]).arg(&mission);
    if variant == Variant::NoTelemetry {
        command.args(["--set", "service.telemetry_hz=0"]);
    }
    let child = command
        .stdout(Stdio::null())
        .stderr(Stdio::from(stderr))
        .spawn()
        .map_err(|e| format!("{}: {e}", bin.rangedock.display()))?;
    let pid = procs.add("rangedock", child);
    wait_file_contains(
        &stderr_path,
        "-> docking",
        Duration::from_secs(90),
        &mut procs,
    )
    .map_err(|e| format!("{e}; see {}", stderr_path.display()))?;
    if variant == Variant::DefaultStreams {
        restore_default_streams(&sitl)?;
    }
    std::thread::sleep(Duration::from_secs_f64(o.settle_s));
    let window = measure(&[pid], o.duration_s, &mut procs)?;
    drop(procs);
    let drained = variant != Variant::PerMessage;
    let ages = ages(
        &step_log(&logs)?,
        epoch_unix,
        &window,
        1e3 / rate_hz,
        drained,
    )?;
    let received = received(&sitl.setpoints, &window);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Row {
        process: variant.label().to_owned(),
        rate_hz,
        usage: window.usage[0].clone(),
        received: Some(received),
        ages: Some(ages),
    })
}

/// Settles, measures `pid` over the window, and makes its row from what the SITL received.
fn measured_row(
    o: &Options,
    pid: u32,
    mut procs: Procs,
    sitl: &Sitl,
    dir: &Path,
    process: &str,
    rate_hz: f64,
) -> Result<Row> {
    std::thread::sleep(Duration::from_secs_f64(o.settle_s));
    let window = measure(&[pid], o.duration_s, &mut procs)?;
    drop(procs);
    let received = received(&sitl.setpoints, &window);
    let _ = std::fs::remove_dir_all(dir);
    Ok(Row {
        process: process.to_owned(),
        rate_hz,
        usage: window.usage[0].clone(),
        received: Some(received),
        ages: None,
    })
}

/// `--bare-loop ADDRESS RATE_HZ MAX_S` (the bench runs itself so, as a process of its own):
/// the least a service that wakes once per period does on this link, and nothing else. It asks
/// the SITL for the streams rangedock asks for ([`PLAN`]), then each period sleeps to its
/// deadline, drains the socket and decodes every frame as rangedock does, and sends one
/// zero-velocity setpoint; a heartbeat every second. No UWB tag, law, controller, records or
/// tokio: what it costs is a floor under any design that keeps one wake-up per period here.
fn bare_loop(address: &str, rate_hz: f64, max_s: f64) -> Result<()> {
    use rangedock::autopilot::translate::{
        companion_heartbeat, message_interval, velocity_setpoint,
    };
    use rangedock::autopilot::{signing, udp_peer};
    let socket = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    socket.connect(address).map_err(|e| e.to_string())?;
    socket.set_nonblocking(true).map_err(|e| e.to_string())?;
    let mut sequence = 0u8;
    let mut send = |message: &MavMessage| -> Result<()> {
        let header = MavHeader {
            system_id: 1,
            component_id: rangedock::autopilot::link::COMPANION_COMPONENT_ID,
            sequence,
        };
        sequence = sequence.wrapping_add(1);
        match socket.send(&frame(header, message)?) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    };
    // As the service encodes them (`None`, off: rate 0).
    let stream_requests: Vec<MavMessage> = PLAN
        .iter()
        .map(|&(id, rate)| message_interval(1, id, rate.unwrap_or(0.0)))
        .collect();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    let mut deadline = start;
    let mut buffer = vec![0u8; 65_536];
    let mut frames = 0u64;
    let mut last_second = None;
    while start.elapsed().as_secs_f64() < max_s {
        deadline += period;
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        loop {
            match socket.recv(&mut buffer) {
                Ok(length) => {
                    for frame in udp_peer::frames_in(&buffer[..length]) {
                        if signing::decode(&frame).is_ok() {
                            frames += 1;
                        }
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                // Nobody listening yet (the SITL not up): keep the pace.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => break,
                Err(e) => return Err(e.to_string()),
            }
        }
        let second = start.elapsed().as_secs();
        if last_second != Some(second) {
            last_second = Some(second);
            send(&companion_heartbeat())?;
            // The stream requests, once a second for the first three (no ACK is awaited).
            if second < 3 {
                for request in &stream_requests {
                    send(request)?;
                }
            } else if second == 3 {
                println!("STEADY {frames}");
            }
        }
        let time_boot_ms = (start.elapsed().as_secs_f64() * 1e3) as u32;
        send(&velocity_setpoint(1, time_boot_ms, &Ned::zeros(), 0.0))?;
    }
    Ok(())
}

fn run_bare_loop(bin: &Binaries, o: &Options, rate_hz: f64) -> Result<Row> {
    let mut procs = Procs::default();
    let dir = scratch_dir(&format!("bare-{rate_hz}"))?;
    let bound_s = o.duration_s + o.settle_s + 60.0;
    let sitl = start_sitl(bin, &dir, None, false, bound_s, &mut procs)?;
    let me = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut child = Command::new(me)
        .args([
            "--bare-loop",
            &sitl.local,
            &rate_hz.to_string(),
            &format!("{bound_s:.0}"),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| e.to_string())?;
    let lines = lines_of(child.stdout.take().ok_or("no bare-loop stdout")?);
    let pid = procs.add("bare loop", child);
    let steady = wait_line(&lines, "STEADY", Duration::from_secs(30))?;
    if steady.trim() == "STEADY 0" {
        return Err("the bare loop heard nothing from the SITL".to_owned());
    }
    measured_row(o, pid, procs, &sitl, &dir, BARE_LOOP, rate_hz)
}

/// The bare loop's row label.
const BARE_LOOP: &str =
    "bare loop: sleep to the tick, drain and decode, one setpoint (no tag, law, records, tokio)";

fn peer_script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/benches/peers")
        .join(name)
}

fn run_pymavlink(bin: &Binaries, o: &Options, python: &str, rate_hz: f64) -> Result<Row> {
    let mut procs = Procs::default();
    let dir = scratch_dir(&format!("pymavlink-{rate_hz}"))?;
    let bound_s = o.duration_s + o.settle_s + 120.0;
    let stderr = std::fs::File::create(dir.join("peer.log")).map_err(|e| e.to_string())?;
    let mut child = Command::new(python)
        .arg(peer_script("pymavlink_loop.py"))
        .args([
            "--connect",
            "udpin:127.0.0.1:0",
            "--rate-hz",
            &rate_hz.to_string(),
        ])
        .args(["--max-s", &format!("{bound_s:.0}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::from(stderr))
        .spawn()
        .map_err(|e| format!("{python}: {e}"))?;
    let stdout = child.stdout.take().ok_or("no stdout")?;
    let pid = procs.add("pymavlink loop", child);
    let lines = lines_of(stdout);
    let port = wait_line(&lines, "LISTENING ", Duration::from_secs(30))?;
    let sitl = start_sitl(
        bin,
        &dir,
        Some(&format!("127.0.0.1:{port}")),
        false,
        bound_s,
        &mut procs,
    )?;
    wait_line(&lines, "STEADY", Duration::from_secs(90)).map_err(|e| {
        format!(
            "pymavlink loop: {e}; see {}",
            dir.join("peer.log").display()
        )
    })?;
    measured_row(o, pid, procs, &sitl, &dir, "pymavlink loop", rate_hz)
}

fn run_mavsdk(bin: &Binaries, o: &Options, python: &str, rate_hz: f64) -> Result<Vec<Row>> {
    let mut procs = Procs::default();
    let dir = scratch_dir(&format!("mavsdk-{rate_hz}"))?;
    let bound_s = o.duration_s + o.settle_s + 120.0;
    let sitl = start_sitl(bin, &dir, None, false, bound_s, &mut procs)?;
    let server_bin = Command::new(python)
        .args([
            "-c",
            "import os, mavsdk; print(os.path.join(os.path.dirname(mavsdk.__file__), 'bin', 'mavsdk_server'))",
        ])
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    let server_bin = String::from_utf8_lossy(&server_bin.stdout)
        .trim()
        .to_owned();
    if !Path::new(&server_bin).exists() {
        return Err(format!("no mavsdk_server in the venv of {python}"));
    }
    let mut server = Command::new(&server_bin)
        .args(["-p", "0", &format!("udpout://{}", sitl.local)])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("{server_bin}: {e}"))?;
    let server_out = server.stdout.take().ok_or("no stdout")?;
    let server_pid = procs.add("mavsdk_server", server);
    let server_lines = lines_of(server_out);
    let port = wait_line(
        &server_lines,
        "Server set to listen on",
        Duration::from_secs(30),
    )?;
    // "Server set to listen on 0.0.0.0:PORT (grpc_server.cpp:…)"
    let port = port
        .split_whitespace()
        .next()
        .and_then(|address| address.rsplit(':').next())
        .map(|p| {
            p.chars()
                .take_while(char::is_ascii_digit)
                .collect::<String>()
        })
        .unwrap_or_default();
    let stderr = std::fs::File::create(dir.join("client.log")).map_err(|e| e.to_string())?;
    let mut client = Command::new(python)
        .arg(peer_script("mavsdk_loop.py"))
        .args(["--port", &port, "--rate-hz", &rate_hz.to_string()])
        .args(["--max-s", &format!("{bound_s:.0}")])
        .stdout(Stdio::piped())
        .stderr(Stdio::from(stderr))
        .spawn()
        .map_err(|e| format!("{python}: {e}"))?;
    let client_out = client.stdout.take().ok_or("no stdout")?;
    let client_pid = procs.add("MAVSDK-Python client", client);
    wait_line(&lines_of(client_out), "STEADY", Duration::from_secs(120)).map_err(|e| {
        format!(
            "MAVSDK client: {e}; see {}",
            dir.join("client.log").display()
        )
    })?;
    std::thread::sleep(Duration::from_secs_f64(o.settle_s));
    let window = measure(&[server_pid, client_pid], o.duration_s, &mut procs)?;
    drop(procs);
    let received = received(&sitl.setpoints, &window);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(vec![
        Row {
            process: "`mavsdk_server` (offboard velocity)".to_owned(),
            rate_hz,
            usage: window.usage[0].clone(),
            received: Some(received),
            ages: None,
        },
        Row {
            process: "MAVSDK-Python client".to_owned(),
            rate_hz,
            usage: window.usage[1].clone(),
            received: None,
            ages: None,
        },
    ])
}

// ---------------------------------------------------------------------------------------------
// Report

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".to_owned());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let load: Vec<&str> = load.split_whitespace().take(3).collect();
    format!("{cores} CPUs ({cpu}), load average {}", load.join(" "))
}

fn print_tables(rows: &[Row], o: &Options) {
    println!();
    println!(
        "| process | rate | RSS median / max (MiB) | CPU (% of one core) | setpoints received /s | received period p50 / p99 / max (ms) |"
    );
    println!("|---|---|---|---|---|---|");
    for r in rows {
        let (rate, period) = match &r.received {
            Some((rate, p)) => (format!("{rate:.1}"), p.ms()),
            None => ("(via the server)".to_owned(), "".to_owned()),
        };
        println!(
            "| {} | {:.0} Hz | {:.1} / {:.1} | {:.2} | {} | {} |",
            r.process,
            r.rate_hz,
            r.usage.rss_median_mib,
            r.usage.rss_max_mib,
            r.usage.cpu_pct,
            rate,
            period
        );
    }
    println!();
    println!(
        "rangedock, from its step log: period between setpoints as sent, and the age of the newest position / range when each setpoint was sent (bound: one period + the sensor's own interval: LOCAL_POSITION_NED's 30 Hz, the tag's 25 Hz; read per tick, a position's stamp is its drain time, up to one period after it arrived, so it counts as late when its age + one period is over the bound)"
    );
    println!();
    println!(
        "| process | rate | setpoints | sent period p50 / p99 / max (ms) | position age p50 / p99 / max (ms) | bound, older | range age p50 / p99 / max (ms) | bound, older |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for r in rows {
        if let Some(a) = &r.ages {
            let period = 1e3 / r.rate_hz;
            println!(
                "| {} | {:.0} Hz | {} | {} | {} | {:.1}, {} | {} | {:.1}, {} |",
                r.process,
                r.rate_hz,
                a.setpoints,
                a.send_period.ms(),
                a.position_age.ms(),
                period + a.position_interval_ms,
                a.position_late,
                a.range_age.ms(),
                period + a.range_interval_ms,
                a.range_late,
            );
        }
    }
    println!();
    println!(
        "rangedock's threads (and the bare loop's): CPU (% of one core) and wake-ups (context switches) per second"
    );
    println!();
    for r in rows
        .iter()
        .filter(|r| r.ages.is_some() || r.process == BARE_LOOP)
    {
        let threads: Vec<String> = r
            .usage
            .threads
            .iter()
            .map(|(name, cpu, wakes)| format!("{name} {cpu:.2} % / {wakes:.0}/s"))
            .collect();
        println!(
            "- {} {:.0} Hz: {}",
            r.process,
            r.rate_hz,
            threads.join("; ")
        );
    }
    targets(rows, o);
}

/// The issue's targets, each judged within this run.
fn targets(rows: &[Row], o: &Options) {
    println!();
    println!("targets (this run):");
    let find = |name: &str, rate: f64| {
        rows.iter()
            .find(|r| r.process.starts_with(name) && (r.rate_hz - rate).abs() < 1e-9)
    };
    let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
    for &rate in &o.rates_hz {
        let Some(ours) =
            find("`rangedock run`", rate).filter(|r| r.process == Variant::Shipped.label())
        else {
            continue;
        };
        let py = find("pymavlink", rate);
        let cpu = ours.usage.cpu_pct;
        let ratio = py.map(|p| p.usage.cpu_pct / cpu);
        if (rate - 50.0).abs() < 1e-9 {
            println!(
                "- CPU at 50 Hz {cpu:.2} % ≤ 0.6 %: {}; {} lighter than the pymavlink loop (≥ 5×)",
                verdict(cpu <= 0.6),
                ratio.map_or("?".to_owned(), |r| format!(
                    "{r:.1}× ({})",
                    verdict(r >= 5.0)
                ))
            );
        }
        println!(
            "- {rate:.0} Hz: RSS max {:.1} MiB ≤ 6 MiB: {}",
            ours.usage.rss_max_mib,
            verdict(ours.usage.rss_max_mib <= 6.0)
        );
        if let Some(a) = &ours.ages {
            println!(
                "- {rate:.0} Hz: setpoints older than one period + the sensor's interval: position {} of {}, range {} of {}: {}",
                a.position_late,
                a.setpoints,
                a.range_late,
                a.setpoints,
                verdict(a.position_late == 0 && a.range_late == 0)
            );
        }
        if let (Some((_, ours_p)), Some((_, py_p))) =
            (&ours.received, py.and_then(|p| p.received.as_ref()))
        {
            println!(
                "- {rate:.0} Hz: p99 period as received {:.1} ms vs the pymavlink loop's {:.1} ms: {}",
                ours_p.p99,
                py_p.p99,
                verdict(ours_p.p99 <= py_p.p99)
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--bare-loop") {
        let run = || -> Result<()> {
            let [_, _, address, rate, max_s] = &args[..] else {
                return Err("--bare-loop ADDRESS RATE_HZ MAX_S".to_owned());
            };
            let rate: f64 = rate.parse().map_err(|e| format!("{rate}: {e}"))?;
            let max_s: f64 = max_s.parse().map_err(|e| format!("{max_s}: {e}"))?;
            bare_loop(address, rate, max_s)
        };
        if let Err(e) = run() {
            eprintln!("bare loop: {e}");
            std::process::exit(2);
        }
        return;
    }
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("footprint: {e}");
            std::process::exit(2);
        }
    };
    let bin = match binaries() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("footprint: {e}");
            std::process::exit(2);
        }
    };
    println!(
        "footprint: {} s of steady state per process (after {} s settling), rates {:?} Hz, SITL px4 over loopback UDP",
        o.duration_s, o.settle_s, o.rates_hz
    );
    println!("machine: {}", machine());
    let python = if o.peers {
        if o.python.is_none() {
            println!(
                "peers skipped: set RANGEDOCK_PYTHON to a python with pymavlink and mavsdk (sitl/ci.sh installs one)"
            );
        }
        o.python.clone()
    } else {
        None
    };
    let mut rows = Vec::new();
    let mut push = |what: &str, rate: f64, result: Result<Vec<Row>>| match result {
        Ok(r) => {
            for row in &r {
                eprintln!(
                    "  {} {rate:.0} Hz: CPU {:.2} %, RSS {:.1} MiB",
                    row.process, row.usage.cpu_pct, row.usage.rss_max_mib
                );
            }
            rows.extend(r);
        }
        Err(e) => println!("{what} at {rate} Hz failed: {e}"),
    };
    for &rate in &o.rates_hz {
        let variants = if o.variants {
            vec![
                Variant::Shipped,
                Variant::DefaultStreams,
                Variant::PerMessage,
                Variant::NoTelemetry,
            ]
        } else {
            vec![Variant::Shipped]
        };
        for variant in variants {
            eprintln!("{} at {rate} Hz …", variant.label());
            push(
                variant.label(),
                rate,
                run_rangedock(&bin, &o, rate, variant).map(|r| vec![r]),
            );
        }
        if o.variants || o.bare {
            eprintln!("bare loop at {rate} Hz …");
            push(
                BARE_LOOP,
                rate,
                run_bare_loop(&bin, &o, rate).map(|r| vec![r]),
            );
        }
        if let Some(py) = &python {
            eprintln!("pymavlink loop at {rate} Hz …");
            push(
                "pymavlink loop",
                rate,
                run_pymavlink(&bin, &o, py, rate).map(|r| vec![r]),
            );
            eprintln!("mavsdk_server + client at {rate} Hz …");
            push("mavsdk", rate, run_mavsdk(&bin, &o, py, rate));
        }
    }
    print_tables(&rows, &o);
}
