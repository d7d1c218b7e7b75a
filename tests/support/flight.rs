//! One docking flight of `rangedock run` against `rangedock-sitl` (PX4 personality over loopback
//! UDP, the UWB tag on a pty), and the checks of what it recorded: the step log line by line,
//! the tlog frame by frame (walked by hand from the wire layout, and read by pymavlink).
//! Shared by `tests/records_integrity.rs` and the soak (`tests/support/soak.rs`).

#![allow(dead_code)] // each includer uses a part

use std::io::{Read, Write};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub type Result<T> = std::result::Result<T, String>;

/// The binaries: ours (built by cargo for this test or bench) and the SITL beside it.
#[derive(Clone)]
pub struct Binaries {
    pub rangedock: PathBuf,
    pub sitl: PathBuf,
}

impl Binaries {
    pub fn beside(rangedock: &str) -> Result<Self> {
        let rangedock = PathBuf::from(rangedock);
        let sitl = rangedock.with_file_name("rangedock-sitl");
        if !sitl.exists() {
            return Err(format!(
                "{} not built: run `cargo build -p rangedock-sitl` (with --release for a bench) first",
                sitl.display()
            ));
        }
        Ok(Self { rangedock, sitl })
    }
}

pub fn temp_dir(name: &str) -> PathBuf {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "rangedock-records-{name}-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::create_dir_all(&dir);
    dir
}

/// A running SITL, killed on drop.
pub struct Sitl {
    pub child: Child,
    /// Its bound MAVLink address: `udpout:` clients send here, and it latches onto the first.
    pub local: String,
    pub uwb_link: PathBuf,
    pub truth: PathBuf,
    pub setpoints: PathBuf,
    pub log: PathBuf,
    /// Where it sends until a client talks to it; held so the port is never reused.
    _sink: UdpSocket,
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn start_sitl(bin: &Binaries, dir: &Path, extra: &[String]) -> Result<Sitl> {
    let uwb_link = dir.join("tag");
    let truth = dir.join("truth.csv");
    let setpoints = dir.join("setpoints.csv");
    let log = dir.join("sitl.log");
    let sink = UdpSocket::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let remote = sink.local_addr().map_err(|e| e.to_string())?.to_string();
    let mut child = Command::new(&bin.sitl)
        .args(["--autopilot", "px4", "--seed", "7"])
        .args(["--udp-remote", &remote, "--udp-bind", "127.0.0.1:0"])
        .arg("--uwb-link")
        .arg(&uwb_link)
        .arg("--truth-out")
        .arg(&truth)
        .arg("--setpoint-log")
        .arg(&setpoints)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::from(
            std::fs::File::create(&log).map_err(|e| e.to_string())?,
        ))
        .spawn()
        .map_err(|e| format!("{}: {e}", bin.sitl.display()))?;
    let stdout = child.stdout.take().ok_or("no SITL stdout")?;
    // Killed on drop, also when the start-up fails below.
    let mut sitl = Sitl {
        child,
        local: String::new(),
        uwb_link,
        truth,
        setpoints,
        log,
        _sink: sink,
    };
    sitl.local = rangedock::demo::wait_for_sitl(stdout, Duration::from_secs(30))?
        .into_iter()
        .find(|e| e.vehicle == 1 && e.remote.is_some())
        .map(|e| e.address)
        .ok_or("the SITL printed no MAVLINK line")?;
    Ok(sitl)
}

/// The true docking point of the missions below: the SITL's default landmark (5, 5) plus the
/// offset (6, −3).
pub const DOCKING_POINT: [f64; 2] = [11.0, 2.0];

/// A 2-D docking mission for the SITL. `service` is appended to `[service]` (one key a line).
pub fn mission_text(url: &str, uwb: &Path, logs: &Path, period_s: f64, service: &str) -> String {
    rangedock::demo::sitl_mission_toml(
        &format!("dimension = 2\noffset_m = [6.0, -3.0]\nperiod_s = {period_s}"),
        url,
        uwb,
        logs,
        service,
    )
}

/// A running `rangedock run`, killed on drop. Its stderr is copied through a pipe into
/// `stderr_path` (so a file-size limit on the service never reaches its own log).
pub struct Service {
    pub child: Child,
    pub stderr_path: PathBuf,
    copier: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Service {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `rangedock run --config config`; with `file_size_limit`, under `prlimit --fsize`
/// (RLIMIT_FSIZE: every file the service writes stops growing at that many bytes, as on a full
/// disk; SIGXFSZ is left at its default, so the service must handle it itself).
pub fn start_service(
    bin: &Binaries,
    dir: &Path,
    config: &Path,
    file_size_limit: Option<u64>,
) -> Result<Service> {
    let stderr_path = dir.join("rangedock.log");
    let mut command = match file_size_limit {
        Some(bytes) => {
            let mut c = Command::new("prlimit");
            c.arg(format!("--fsize={bytes}:{bytes}"))
                .arg("--")
                .arg(&bin.rangedock);
            c
        }
        None => Command::new(&bin.rangedock),
    };
    let mut child = command
        .args(["run", "--config"])
        .arg(config)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", bin.rangedock.display()))?;
    let mut stderr = child.stderr.take().ok_or("no stderr")?;
    let mut out = std::fs::File::create(&stderr_path).map_err(|e| e.to_string())?;
    let copier = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = stderr.read(&mut buf) {
            if n == 0 || out.write_all(&buf[..n]).is_err() {
                break;
            }
        }
    });
    Ok(Service {
        child,
        stderr_path,
        copier: Some(copier),
    })
}

impl Service {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    /// Waits until the log contains `text`.
    pub fn wait_for(&mut self, text: &str, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.log().contains(text) {
                return Ok(());
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                return Err(format!(
                    "rangedock exited ({status}) before `{text}`:\n{}",
                    self.log()
                ));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Err(format!("no `{text}` within {timeout:?}:\n{}", self.log()))
    }

    /// Waits for the exit and for its stderr to be copied out.
    pub fn wait_exit(&mut self, timeout: Duration) -> Result<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().map_err(|e| e.to_string())? {
                if let Some(copier) = self.copier.take() {
                    let _ = copier.join();
                }
                return Ok(status);
            }
            if Instant::now() >= deadline {
                let _ = self.child.kill();
                return Err(format!(
                    "rangedock did not exit within {timeout:?}:\n{}",
                    self.log()
                ));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn signal(&self, name: &str) -> Result<()> {
        let status = Command::new("kill")
            .args([&format!("-{name}"), &self.pid().to_string()])
            .status()
            .map_err(|e| e.to_string())?;
        if status.success() {
            Ok(())
        } else {
            Err(format!("kill -{name} failed"))
        }
    }
}

/// The step log and tlog `rangedock run` wrote into `logs`.
pub fn log_files(logs: &Path) -> Result<(PathBuf, PathBuf)> {
    let entries: Vec<PathBuf> = std::fs::read_dir(logs)
        .map_err(|e| format!("{}: {e}", logs.display()))?
        .flatten()
        .map(|e| e.path())
        .collect();
    let steps = entries
        .iter()
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        .ok_or("no step log")?;
    let tlog = entries
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "tlog"))
        .ok_or("no tlog")?;
    Ok((steps.clone(), tlog.clone()))
}

/// What a step log holds, checked line by line.
#[derive(Debug)]
pub struct StepLogCheck {
    /// Records after the header, every one a whole line that parses as a step record.
    pub records: Vec<serde_json::Value>,
    /// The file ended in a line without a newline (a record cut short), which was not counted.
    pub cut_short: bool,
}

/// Every line of the step log must parse: the header as a header, every other line as a step
/// record; only the file's last bytes may be a record cut short (no newline).
pub fn check_step_log(path: &Path) -> Result<StepLogCheck> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let text =
        String::from_utf8(bytes).map_err(|e| format!("{}: not UTF-8: {e}", path.display()))?;
    let mut records = Vec::new();
    let mut cut_short = false;
    for (i, piece) in text.split_inclusive('\n').enumerate() {
        let complete = piece.ends_with('\n');
        if !complete {
            // Only the last piece can lack its newline.
            cut_short = true;
            break;
        }
        if i == 0 {
            let v: serde_json::Value = serde_json::from_str(piece)
                .map_err(|e| format!("{}: header does not parse: {e}", path.display()))?;
            if v.get("header").is_none() {
                return Err(format!("{}: line 1 is not a header", path.display()));
            }
            continue;
        }
        serde_json::from_str::<rangedock::flightlog::StepRecord>(piece).map_err(|e| {
            format!(
                "{}: line {} is not a step record ({e}): {piece}",
                path.display(),
                i + 1
            )
        })?;
        records.push(serde_json::from_str(piece).map_err(|e| e.to_string())?);
    }
    Ok(StepLogCheck { records, cut_short })
}

/// A tlog walked by hand from the wire layout (big-endian u64 µs + one MAVLink 2 frame, repeated),
/// independently of the code that wrote it.
#[derive(Debug)]
pub struct TlogCheck {
    pub frames: u64,
    /// Bytes after the last whole frame (a frame cut short by a kill).
    pub tail_bytes: usize,
    /// Velocity of the last SET_POSITION_TARGET_LOCAL_NED.
    pub last_setpoint: Option<[f32; 3]>,
}

pub fn check_tlog(path: &Path) -> Result<TlogCheck> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut at = 0;
    let mut frames = 0;
    let mut last_setpoint = None;
    while at + 8 + 12 <= bytes.len() {
        let frame = &bytes[at + 8..];
        if frame[0] != 0xFD {
            return Err(format!("not a MAVLink 2 frame at offset {}", at + 8));
        }
        let payload_len = usize::from(frame[1]);
        let signed = frame[2] & 1 == 1;
        let total = 12 + payload_len + if signed { 13 } else { 0 };
        if frame.len() < total {
            break;
        }
        let message_id = u32::from(frame[7]) | u32::from(frame[8]) << 8 | u32::from(frame[9]) << 16;
        if message_id == 84 {
            let mut full = frame[10..10 + payload_len].to_vec();
            full.resize(53, 0);
            let f = |o: usize| f32::from_le_bytes([full[o], full[o + 1], full[o + 2], full[o + 3]]);
            last_setpoint = Some([f(16), f(20), f(24)]);
        }
        frames += 1;
        at += 8 + total;
    }
    Ok(TlogCheck {
        frames,
        tail_bytes: bytes.len() - at,
        last_setpoint,
    })
}

/// pymavlink's reading of a tlog: messages and BAD_DATA (anything it could not parse).
#[derive(Debug)]
pub struct PymavlinkRead {
    pub messages: u64,
    pub bad_data: u64,
}

pub fn pymavlink_read(python: &str, path: &Path) -> Result<PymavlinkRead> {
    let script = r#"
import sys
from pymavlink import mavutil
m = mavutil.mavlink_connection(sys.argv[1])
n = 0
bad = 0
while True:
    msg = m.recv_match()
    if msg is None:
        break
    if msg.get_type() == 'BAD_DATA':
        bad += 1
    else:
        n += 1
print(n, bad)
"#;
    let out = Command::new(python)
        .args(["-c", script])
        .arg(path)
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!(
            "pymavlink failed on {}: {text}{}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let mut words = text.split_whitespace().map(|w| w.parse::<u64>());
    match (words.next(), words.next()) {
        (Some(Ok(messages)), Some(Ok(bad_data))) => Ok(PymavlinkRead { messages, bad_data }),
        _ => Err(format!("pymavlink printed {text:?}")),
    }
}

/// The writer's own account, from the service's last `records closed:` line: (steps, steps
/// lost, frames, frames lost).
pub fn records_closed(log: &str) -> Option<(u64, u64, u64, u64)> {
    let line = log.lines().rev().find(|l| l.contains("records closed: "))?;
    let rest = line.split("records closed: ").nth(1)?;
    let numbers: Vec<u64> = rest
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .filter_map(|w| w.parse().ok())
        .collect();
    match numbers.as_slice() {
        [steps, steps_lost, frames, frames_lost, ..] => {
            Some((*steps, *steps_lost, *frames, *frames_lost))
        }
        _ => None,
    }
}

/// The SITL's `--setpoint-log`: the Unix time each setpoint was received.
pub fn setpoint_times(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split(',').next()?.trim().parse::<f64>().ok())
        .collect()
}

/// The SITL's `--truth-out`: (t_s, n, e, d) of vehicle 1.
pub fn truth_rows(path: &Path) -> Vec<[f64; 4]> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('t'))
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.trim().parse::<f64>())
                .collect::<std::result::Result<_, _>>()
                .ok()?;
            (v.len() == 5 && v[1] == 1.0).then(|| [v[0], v[2], v[3], v[4]])
        })
        .collect()
}

/// Horizontal distance from the docking point of a truth row.
pub fn docking_error(row: &[f64; 4]) -> f64 {
    ((row[1] - DOCKING_POINT[0]).powi(2) + (row[2] - DOCKING_POINT[1]).powi(2)).sqrt()
}

/// `rangedock replay`: (periods replayed, mismatches, the last record cut short).
pub fn replay(bin: &Binaries, steps: &Path) -> Result<(u64, u64, bool)> {
    let out = Command::new(&bin.rangedock)
        .arg("replay")
        .arg(steps)
        .output()
        .map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        return Err(format!(
            "replay failed: {text}{}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let number = |after: &str| -> Option<u64> {
        text.split(after)
            .next()?
            .split_whitespace()
            .last()?
            .trim_start_matches('(')
            .parse()
            .ok()
    };
    let ticks = number(" periods replayed").ok_or(format!("replay printed {text}"))?;
    let mismatches = number(" differ in what was sent").ok_or(format!("replay printed {text}"))?;
    Ok((ticks, mismatches, text.contains("cut short")))
}
