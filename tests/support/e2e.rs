//! Helpers for the end-to-end tests that fly `rangedock run` against `rangedock-sitl` (the
//! style of `tests/service_sitl.rs`): real processes, loopback UDP/TCP, the tag on a pty.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The SITL binary sits next to ours when `cargo test --workspace` builds both.
pub fn sitl_binary() -> PathBuf {
    let ours = PathBuf::from(env!("CARGO_BIN_EXE_rangedock"));
    let sitl = ours.with_file_name("rangedock-sitl");
    assert!(
        sitl.exists(),
        "{} not built: run the tests with `cargo test --workspace`",
        sitl.display()
    );
    sitl
}

pub fn temp_dir(name: &str) -> PathBuf {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "rangedock-e2e-{name}-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes a signing key file (`bytes` 32 raw bytes or 64 hex digits) with mode 0600.
pub fn key_file(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

/// A running SITL.
pub struct Sitl {
    pub child: Child,
    /// What `rangedock run` connects to.
    pub url: String,
    /// The SITL's MAVLink socket address (UDP bound address, or TCP listening address).
    pub local: String,
    pub uwb_link: PathBuf,
    pub truth: PathBuf,
    pub log: PathBuf,
    /// PX4: the SITL's first remote, held until the service makes the SITL latch onto it.
    _first_remote: Option<std::net::UdpSocket>,
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn start_sitl(dir: &Path, autopilot: &str, extra: &[&str]) -> Sitl {
    let uwb_link = dir.join("tag");
    let truth = dir.join("truth.csv");
    let log = dir.join("sitl.log");
    let mut command = Command::new(sitl_binary());
    command
        .args(["--autopilot", autopilot, "--seed", "7"])
        .arg("--uwb-link")
        .arg(&uwb_link)
        .arg("--truth-out")
        .arg(&truth)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::from(std::fs::File::create(&log).unwrap()));
    let mut first_remote = None;
    if autopilot == "px4" {
        let sink = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        command.args([
            "--udp-remote",
            &sink.local_addr().unwrap().to_string(),
            "--udp-bind",
            "127.0.0.1:0",
        ]);
        first_remote = Some(sink);
    } else {
        command.args(["--tcp-listen", "127.0.0.1:0"]);
    }
    let mut child = command.spawn().unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut local = String::new();
    let mut url = String::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx.recv_timeout(left).unwrap_or_else(|_| {
            panic!(
                "SITL did not print READY:\n{}",
                std::fs::read_to_string(&log).unwrap_or_default()
            )
        });
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["MAVLINK", "1", "udp", bound, _remote] => {
                local = (*bound).to_owned();
                url = format!("udpout:{bound}");
            }
            ["MAVLINK", "1", "tcp", listen] => {
                local = (*listen).to_owned();
                url = format!("tcpout:{listen}");
            }
            ["READY"] => break,
            _ => {}
        }
    }
    assert!(!url.is_empty(), "SITL printed no MAVLINK line");
    Sitl {
        child,
        url,
        local,
        uwb_link,
        truth,
        log,
        _first_remote: first_remote,
    }
}

/// Every true position the SITL wrote (m, true NED).
pub fn truth_rows(path: &Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.starts_with('t') && !l.trim().is_empty())
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            (v.len() >= 5).then(|| [v[2], v[3], v[4]])
        })
        .collect()
}

pub const LANDMARK: [f64; 3] = [5.0, 5.0, 0.0];
pub const MISSION_2D: &str = "dimension = 2\noffset_m = [6.0, -3.0]";

/// A 2-D docking mission for `sitl`, with `autopilot_extra` lines added to `[autopilot]`.
pub fn mission(dir: &Path, sitl: &Sitl, autopilot_extra: &str) -> PathBuf {
    let text = format!(
        r#"[mission]
{MISSION_2D}
period_s = 0.1
max_speed_m_s = 0.75
[estimator]
kind = "robust"
range_std_m = 0.05
[gains]
gamma = 10.0
beta = 2.0
c = 1.0
[excitation]
period_steps = 36
[autopilot]
url = "{url}"
{autopilot_extra}
[uwb]
port = "{uwb}"
protocol = "nlink"
[service]
engage = "auto"
takeoff_alt_m = 2.5
on_docked = "land"
log_dir = "{logs}"
"#,
        url = sitl.url,
        uwb = sitl.uwb_link.display(),
        logs = dir.join("logs").display(),
    );
    let path = dir.join("mission.toml");
    std::fs::write(&path, text).unwrap();
    path
}

pub struct Run {
    pub child: Child,
    pub stderr_path: PathBuf,
}

pub fn start_service(dir: &Path, config: &Path) -> Run {
    let stderr_path = dir.join("rangedock.log");
    let child = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(["run", "--config"])
        .arg(config)
        .stdout(Stdio::null())
        .stderr(Stdio::from(std::fs::File::create(&stderr_path).unwrap()))
        .spawn()
        .unwrap();
    Run { child, stderr_path }
}

impl Run {
    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    /// Waits until the log contains `text`.
    pub fn wait_for(&mut self, text: &str, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.log().contains(text) {
                return;
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                panic!(
                    "rangedock exited ({status}) before `{text}`:\n{}",
                    self.log()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("no `{text}` within {timeout:?}:\n{}", self.log());
    }

    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        panic!("rangedock did not exit within {timeout:?}:\n{}", self.log());
    }

    /// SIGTERM, then the exit status.
    pub fn terminate(&mut self, timeout: Duration) -> ExitStatus {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        self.wait_exit(timeout)
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn step_log(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        .expect("no step log")
}

/// Every complete step record (the header line skipped).
pub fn records(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(step_log(dir)).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

pub fn docking_error(truth: [f64; 3], offset: [f64; 3], dimension: usize) -> f64 {
    (0..dimension)
        .map(|i| (truth[i] - (LANDMARK[i] + offset[i])).powi(2))
        .sum::<f64>()
        .sqrt()
}
