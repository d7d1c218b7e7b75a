//! What the end-to-end tests against the SITL share: starting the SITL and `rangedock run`
//! as real processes, a mission for them, waiting on observable conditions, reading the step
//! log and the SITL's ground truth.

#![allow(dead_code)] // each test crate uses its own subset

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavCmd, MavMessage};
use mavlink::{MavHeader, MavlinkVersion};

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

/// A running SITL.
pub struct Sitl {
    pub child: Child,
    /// What `rangedock run` connects to.
    pub url: String,
    /// Where the SITL's MAVLink socket is (UDP: its bound address, for a "pilot" to talk to).
    pub local: String,
    pub uwb_link: PathBuf,
    pub truth: PathBuf,
    /// The SITL's stderr.
    pub log: PathBuf,
    /// PX4: the SITL's first remote, a socket held open (so no port is ever reused) until the
    /// service's first datagram makes the SITL latch onto the service, as PX4 does.
    _first_remote: Option<std::net::UdpSocket>,
}

impl Drop for Sitl {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn start_sitl(dir: &Path, autopilot: &str, extra: &[&str]) -> Sitl {
    start_sitl_for(dir, autopilot, extra, None)
}

/// A free loopback UDP port (bound once and released).
pub fn free_udp_port() -> u16 {
    let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    probe.local_addr().unwrap().port()
}

/// [`start_sitl`]; with `udpin_port` (PX4 only) the SITL sends to that port and the service
/// listens there (`udpin:`), as on a real PX4 onboard link.
pub fn start_sitl_for(
    dir: &Path,
    autopilot: &str,
    extra: &[&str],
    udpin_port: Option<u16>,
) -> Sitl {
    let uwb_link = dir.join("tag");
    let truth = dir.join("truth.csv");
    let mut command = Command::new(sitl_binary());
    command
        .args(["--autopilot", autopilot, "--seed", "7"])
        .arg("--uwb-link")
        .arg(&uwb_link)
        .arg("--truth-out")
        .arg(&truth)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::from(
            std::fs::File::create(dir.join("sitl.log")).unwrap(),
        ));
    let log = dir.join("sitl.log");
    let mut first_remote = None;
    if let Some(port) = udpin_port {
        command.args([
            "--udp-remote",
            &format!("127.0.0.1:{port}"),
            "--udp-bind",
            "127.0.0.1:0",
        ]);
    } else if autopilot == "px4" {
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
    // Killed on drop, also when the start-up fails below.
    let mut sitl = Sitl {
        child,
        url: String::new(),
        local: String::new(),
        uwb_link,
        truth,
        log,
        _first_remote: first_remote,
    };
    let endpoints = rangedock::demo::wait_for_sitl(stdout, Duration::from_secs(30))
        .unwrap_or_else(|e| panic!("{e}"));
    let e = endpoints
        .into_iter()
        .find(|e| e.vehicle == 1)
        .expect("SITL printed no MAVLINK line");
    sitl.url = match (&e.remote, udpin_port) {
        (Some(remote), Some(_)) => format!("udpin:{remote}"),
        (Some(_), None) => format!("udpout:{}", e.address),
        (None, _) => format!("tcpout:{}", e.address),
    };
    sitl.local = e.address;
    sitl
}

/// Every true position the SITL wrote with its simulation time: (t_s, [n, e, d] m).
pub fn truth_timed(path: &Path) -> Vec<(f64, [f64; 3])> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('t') && !l.trim().is_empty())
        .filter_map(|l| {
            let v: Vec<f64> = l
                .split(',')
                .map(|x| x.trim().parse().ok())
                .collect::<Option<_>>()?;
            (v.len() == 5).then(|| (v[0], [v[2], v[3], v[4]]))
        })
        .collect()
}

/// Every true position the SITL wrote (m, true NED).
pub fn truth_rows(path: &Path) -> Vec<[f64; 3]> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('t') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            [v[2], v[3], v[4]]
        })
        .collect()
}

/// Differs from the mission default and the SITL's MIS_TAKEOFF_ALT (both 2.5 m).
pub const TAKEOFF_ALT_M: f64 = 4.0;

/// The last true position the SITL wrote (m, true NED).
pub fn last_truth(path: &Path) -> [f64; 3] {
    let text = std::fs::read_to_string(path).unwrap();
    let line = text
        .lines()
        .rev()
        .find(|l| !l.starts_with('t') && !l.trim().is_empty())
        .expect("no truth written");
    // t_s, vehicle, n_m, e_m, d_m
    let v: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
    [v[2], v[3], v[4]]
}

pub const LANDMARK: [f64; 3] = [5.0, 5.0, 0.0];

pub fn mission(dir: &Path, sitl: &Sitl, body: &str) -> PathBuf {
    let text = rangedock::demo::sitl_mission_toml(
        &format!("{body}\nperiod_s = 0.1"),
        &sitl.url,
        &sitl.uwb_link,
        &dir.join("logs"),
        // The plain LAND where it docked: flights that test the landing itself ask for
        // `landing = "precision"` (the default), which adds its hand-over and approach.
        "on_docked = \"land\"\nlanding = \"plain\"",
    );
    let path = dir.join("mission.toml");
    std::fs::write(&path, text).unwrap();
    path
}

pub const MISSION_2D: &str = "dimension = 2\noffset_m = [6.0, -3.0]";

/// [`mission`] (2-D) with `autopilot_extra` lines added to `[autopilot]`.
pub fn mission_with_autopilot(dir: &Path, sitl: &Sitl, autopilot_extra: &str) -> PathBuf {
    let path = mission(dir, sitl, MISSION_2D);
    let text = std::fs::read_to_string(&path).unwrap().replace(
        "[autopilot]\n",
        &format!("[autopilot]\n{autopilot_extra}\n"),
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Writes a signing key file (`bytes`: 32 raw bytes or 64 hex digits) with mode 0600.
pub fn key_file(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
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

    /// SIGTERM, then the exit status.
    pub fn terminate(&mut self, timeout: Duration) -> ExitStatus {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        self.wait_exit(timeout)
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
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Polls `condition` until it holds, failing after `timeout`.
pub fn wait_until(timeout: Duration, condition: impl Fn() -> bool) {
    let deadline = Instant::now() + timeout;
    while !condition() {
        assert!(
            Instant::now() < deadline,
            "condition not met within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

pub fn step_log(dir: &Path) -> PathBuf {
    std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        .expect("no step log")
}

pub fn records(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(step_log(dir)).unwrap();
    // While the service runs, the last line may be half written: skip what does not parse yet.
    text.lines()
        .skip(1)
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// How many MAVLink commands of `kind` (its name in the step log, e.g. "Takeoff") the service
/// sent, by its step log.
pub fn sent_count(dir: &Path, kind: &str) -> usize {
    records(dir)
        .iter()
        .filter_map(|r| r["sent"].as_array())
        .flatten()
        .filter(|s| s["Command"]["command"].get(kind).is_some())
        .count()
}

pub fn assert_replays_exactly(dir: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .arg("replay")
        .arg(step_log(dir))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "replay: {text}");
    assert!(text.contains(" 0 differ in what was sent"), "{text}");
    let core_steps: u64 = text
        .split(" core steps")
        .next()
        .and_then(|head| head.rsplit('(').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or(0);
    assert!(
        core_steps > 50,
        "replay stepped the core {core_steps} times: {text}"
    );
}

pub fn docking_error(truth: [f64; 3], offset: [f64; 3], dimension: usize) -> f64 {
    (0..dimension)
        .map(|i| (truth[i] - (LANDMARK[i] + offset[i])).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Where the vehicle touched down (m, true NED): the first true position on the ground (within
/// 2 cm of the start's height) after it had flown, waiting up to `timeout` for it.
pub fn touchdown(path: &Path, timeout: Duration) -> [f64; 3] {
    let deadline = Instant::now() + timeout;
    loop {
        let rows = truth_rows(path);
        let ground = rows.first().map_or(0.0, |p| p[2]);
        let flown = rows.iter().position(|p| p[2] < ground - 1.0);
        if let Some(down) = flown.and_then(|f| rows[f..].iter().find(|p| p[2] > ground - 0.02)) {
            return *down;
        }
        assert!(Instant::now() < deadline, "no touchdown in the truth");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Sends one COMMAND_LONG to the SITL as a ground station (system 255) would.
pub fn pilot_command(sitl: &Sitl, command: MavMessage) {
    let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    let mut frame = Vec::new();
    mavlink::write_versioned_msg(&mut frame, MavlinkVersion::V2, header, &command).unwrap();
    socket.send_to(&frame, &sitl.local).unwrap();
}

pub fn px4_set_mode(main: f32, sub: f32) -> MavMessage {
    rangedock::autopilot::translate::command(
        1,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [129.0, main, sub, 0.0, 0.0, 0.0, 0.0],
    )
}
