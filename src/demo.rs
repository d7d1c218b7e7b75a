//! `rangedock demo`: start the SITL stub autopilot, fly a 2-D docking mission against it with the
//! real service (MAVLink over loopback UDP, the tag on a pty), and report how close to the true
//! docking point the vehicle got.

use std::ffi::OsString;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::Duration;

use crate::autopilot::link::Receive;
use crate::flightlog::StepLogHeader;
use crate::mission::Mission;

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(
        "{0} not found: run the demo through cargo (`cargo run --release -- demo` builds the \
         simulator itself), or build it with `cargo build --release -p rangedock-sitl`"
    )]
    NoSitl(String),
    #[error("building the simulator failed ({0}); try `cargo build --release -p rangedock-sitl`")]
    SitlBuild(String),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("the simulator did not start: {0}")]
    SitlStart(String),
    #[error("mission: {0}")]
    Mission(#[from] crate::mission::MissionError),
    #[error("service: {0}")]
    Service(#[from] crate::service::ServiceError),
    #[error("flight report: {0}")]
    Report(#[from] crate::report::flight::FlightReportError),
}

/// How the demo's flight ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemoOutcome {
    /// The service ended on its own, for this reason.
    Ended(crate::service::ExitReason),
    /// The demo's own deadline stopped the service.
    TimedOut,
}

/// What the demo measured.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoResult {
    pub outcome: DemoOutcome,
    /// True horizontal distance to the docking point when the service declared "docked" and
    /// started landing (m).
    pub docking_error_m: f64,
    /// Seconds from engaging to docked.
    pub seconds: f64,
    /// ‖start − target‖ / U (s).
    pub lower_bound_s: f64,
    pub log_dir: PathBuf,
    /// The flight's picture (`rangedock report --plot`), judged against the SITL's truth.
    pub plot: Option<PathBuf>,
}

const LANDMARK: [f64; 2] = [5.0, 5.0];
const OFFSET: [f64; 2] = [6.0, -3.0];

/// One `MAVLINK` line the SITL prints on start-up: one per vehicle.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SitlEndpoint {
    /// The vehicle's MAVLink system id (1, 2, … in a swarm).
    pub vehicle: u8,
    /// UDP: the SITL's bound address, where `udpout:` clients send. TCP: where it listens.
    pub address: String,
    /// UDP: where the SITL sends until a client talks to it; `None` for TCP.
    pub remote: Option<String>,
}

/// Reads the SITL's stdout up to `READY` (within `timeout`) and returns the endpoints it
/// announced. Its later output is read on a thread and dropped, so the SITL never blocks on
/// a full pipe.
pub fn wait_for_sitl(stdout: ChildStdout, timeout: Duration) -> Result<Vec<SitlEndpoint>, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            // Nobody listens after READY: keep reading anyway.
            let _ = tx.send(line);
        }
    });
    let deadline = std::time::Instant::now() + timeout;
    let mut endpoints = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        let line = rx
            .recv_timeout(left)
            .map_err(|_| format!("the SITL did not print READY within {timeout:?}"))?;
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["MAVLINK", id, "udp", bound, remote] => endpoints.push(SitlEndpoint {
                vehicle: id.parse().map_err(|_| format!("SITL: {line}"))?,
                address: (*bound).to_owned(),
                remote: Some((*remote).to_owned()),
            }),
            ["MAVLINK", id, "tcp", listen] => endpoints.push(SitlEndpoint {
                vehicle: id.parse().map_err(|_| format!("SITL: {line}"))?,
                address: (*listen).to_owned(),
                remote: None,
            }),
            ["READY"] => return Ok(endpoints),
            _ => {}
        }
    }
}

/// The law of [`sitl_mission_toml`]'s missions, as TOML that follows the `[mission]` keys: its
/// speed bound, the robust estimator, the paper's gains (Sec. V) and the excitation period.
pub const SITL_LAW_TOML: &str = r#"max_speed_m_s = 0.75
[estimator]
kind = "robust"
range_std_m = 0.05
[gains]
gamma = 10.0
beta = 2.0
c = 1.0
[excitation]
period_steps = 36
"#;

/// A docking mission against the SITL, as TOML: the robust estimator with the paper's gains
/// (Sec. V), the tag's NLink frames on `uwb`, take-off to 2.5 m and the law engaged by the
/// service, records in `log_dir`. `mission_keys` are the `[mission]` lines (dimension,
/// `offset_m`, `period_s`); `service_keys` more `[service]` lines, one key a line. The demo
/// flies it, and so do the end-to-end tests and the benches.
pub fn sitl_mission_toml(
    mission_keys: &str,
    url: &str,
    uwb: &Path,
    log_dir: &Path,
    service_keys: &str,
) -> String {
    format!(
        r#"[mission]
{mission_keys}
{SITL_LAW_TOML}[autopilot]
url = "{url}"
[uwb]
port = "{uwb}"
protocol = "nlink"
[service]
engage = "auto"
takeoff_alt_m = 2.5
log_dir = "{logs}"
{service_keys}
"#,
        uwb = uwb.display(),
        logs = log_dir.display(),
    )
}

struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> Result<u16, DemoError> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// The simulator binary's name.
const SITL_BIN: &str = "rangedock-sitl";

/// `cargo build` arguments that put the simulator beside `exe`, a binary in
/// `<target dir>/<profile dir>/`: the same target directory and profile.
fn sitl_build_args(exe: &Path, manifest: &Path) -> Option<Vec<String>> {
    let profile_dir = exe.parent()?;
    let target_dir = profile_dir.parent()?;
    let mut args = vec![
        "build".to_owned(),
        "--manifest-path".to_owned(),
        manifest.display().to_string(),
        "-p".to_owned(),
        SITL_BIN.to_owned(),
        "--bin".to_owned(),
        SITL_BIN.to_owned(),
        "--target-dir".to_owned(),
        target_dir.display().to_string(),
    ];
    match profile_dir.file_name()?.to_str()? {
        "debug" => {}
        "release" => args.push("--release".to_owned()),
        other => args.extend(["--profile".to_owned(), other.to_owned()]),
    }
    Some(args)
}

/// What the demo is told by the command line that starts it: how the autopilot link reads,
/// the running binary (the simulator is looked for beside it) and, when it runs through cargo
/// (`cargo run` sets `CARGO` and `CARGO_MANIFEST_DIR`), cargo and the package's folder.
#[derive(Debug, Clone)]
pub struct DemoSetup {
    pub receive: Receive,
    pub exe: PathBuf,
    pub cargo: Option<OsString>,
    pub manifest_dir: Option<OsString>,
}

/// The simulator beside this binary. When it is missing and the demo runs through cargo, it is
/// built first, with the same profile and target directory, so that
/// `cargo run --release -- demo` works on a fresh clone.
pub fn find_or_build_sitl(setup: &DemoSetup) -> Result<PathBuf, DemoError> {
    let exe = &setup.exe;
    let sitl = exe.with_file_name(SITL_BIN);
    if sitl.exists() {
        return Ok(sitl);
    }
    let (Some(cargo), Some(manifest_dir)) = (&setup.cargo, &setup.manifest_dir) else {
        return Err(DemoError::NoSitl(sitl.display().to_string()));
    };
    let manifest = PathBuf::from(manifest_dir).join("Cargo.toml");
    let args = sitl_build_args(exe, &manifest)
        .ok_or_else(|| DemoError::NoSitl(sitl.display().to_string()))?;
    eprintln!(
        "rangedock demo: the simulator is not built yet; building it once: cargo {}",
        args.join(" ")
    );
    let status = Command::new(cargo)
        .args(&args)
        .status()
        .map_err(|e| DemoError::SitlBuild(e.to_string()))?;
    if !status.success() {
        return Err(DemoError::SitlBuild(status.to_string()));
    }
    if sitl.exists() {
        Ok(sitl)
    } else {
        Err(DemoError::NoSitl(sitl.display().to_string()))
    }
}

/// How long the demo's mission may take before the service is stopped.
const DEMO_TIMEOUT: Duration = Duration::from_secs(180);

/// Flies the mission with the real service; at [`DEMO_TIMEOUT`] the service is cancelled as a
/// signal would stop it, and waited for while it shuts down.
async fn fly(
    mission: Mission,
    header: StepLogHeader,
    endpoints: crate::service::Endpoints,
) -> Result<DemoOutcome, crate::service::ServiceError> {
    let cancel = tokio_util::sync::CancellationToken::new();
    let service = crate::service::run(mission, header, endpoints, cancel.clone());
    tokio::pin!(service);
    tokio::select! {
        result = &mut service => result.map(DemoOutcome::Ended),
        () = tokio::time::sleep(DEMO_TIMEOUT) => {
            cancel.cancel();
            if let Err(e) = service.await {
                tracing::warn!("the service, stopped at the demo's timeout: {e}");
            }
            Ok(DemoOutcome::TimedOut)
        }
    }
}

/// Starts the SITL binary `sitl` (PX4 personality) on `port`, its tag at `tag` and its truth in `truth`, and
/// waits until it is ready; it is killed when the guard drops.
fn start_sitl(
    sitl: &Path,
    dir: &Path,
    port: u16,
    tag: &Path,
    truth: &Path,
) -> Result<Guard, DemoError> {
    let mut child = Command::new(sitl)
        .args([
            "--autopilot",
            "px4",
            "--landmark-m",
            "5,5,0",
            "--start-m",
            "0,0,0",
        ])
        .args([
            "--udp-remote",
            &format!("127.0.0.1:{port}"),
            "--udp-bind",
            "127.0.0.1:0",
        ])
        .arg("--uwb-link")
        .arg(tag)
        .arg("--truth-out")
        .arg(truth)
        .stdout(Stdio::piped())
        .stderr(Stdio::from(std::fs::File::create(dir.join("sitl.log"))?))
        .spawn()?;
    let stdout = child
        .stdout
        .take()
        .ok_or_else(|| DemoError::SitlStart("no stdout".to_owned()))?;
    let guard = Guard(child);
    wait_for_sitl(stdout, Duration::from_secs(30)).map_err(|e| {
        DemoError::SitlStart(format!("{e}; see {}", dir.join("sitl.log").display()))
    })?;
    Ok(guard)
}

/// The flight drawn at `dir/flight.svg` from the step log in `logs`, if there is one.
fn plot(dir: &Path, logs: &Path, truth: &Path) -> Result<Option<PathBuf>, DemoError> {
    let Some(steps) = step_log(logs)? else {
        return Ok(None);
    };
    let out = dir.join("flight.svg");
    let options = crate::report::flight::FlightOptions {
        truth: Some(truth.to_owned()),
        landmark_m: Some([LANDMARK[0], LANDMARK[1], 0.0]),
    };
    crate::report::flight::report_flight(&steps, Some(&out), &options)?;
    Ok(Some(out))
}

/// Runs the demo in `dir` (created if needed).
pub fn run(dir: &Path, setup: &DemoSetup) -> Result<DemoResult, DemoError> {
    let sitl = find_or_build_sitl(setup)?;
    std::fs::create_dir_all(dir)?;
    let port = free_port()?;
    let tag = dir.join("tag");
    let truth = dir.join("truth.csv");
    let guard = start_sitl(&sitl, dir, port, &tag, &truth)?;
    let logs = dir.join("logs");
    let text = sitl_mission_toml(
        &format!(
            "dimension = 2\noffset_m = [{}, {}]\nperiod_s = 0.1",
            OFFSET[0], OFFSET[1]
        ),
        &format!("udpin:127.0.0.1:{port}"),
        &tag,
        &logs,
        "on_docked = \"land\"",
    );
    let mission = Mission::from_toml_str(&text)?;
    let header = StepLogHeader {
        rangedock_version: env!("CARGO_PKG_VERSION").to_owned(),
        mission_toml: text,
        overrides: Vec::new(),
        agent: None,
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let endpoints = crate::service::Endpoints::from_mission(&mission, setup.receive)?;
    let outcome = runtime.block_on(fly(mission, header, endpoints))?;
    drop(guard);
    let (docking_error_m, seconds) = judge(&truth, &logs)?;
    let target = [LANDMARK[0] + OFFSET[0], LANDMARK[1] + OFFSET[1]];
    Ok(DemoResult {
        outcome,
        docking_error_m,
        seconds,
        lower_bound_s: (target[0].powi(2) + target[1].powi(2)).sqrt() / 0.75,
        plot: plot(dir, &logs, &truth)?,
        log_dir: logs,
    })
}

/// The step log the service wrote in `logs`, if any.
fn step_log(logs: &Path) -> Result<Option<PathBuf>, DemoError> {
    Ok(std::fs::read_dir(logs)?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl")))
}

/// The true docking error at the moment the step log leaves the docking phase, and how long the
/// docking phase lasted.
fn judge(truth: &Path, logs: &Path) -> Result<(f64, f64), DemoError> {
    let mut engaged_at = None;
    let mut docked_at = None;
    if let Some(log) = step_log(logs)? {
        for line in std::fs::read_to_string(log)?.lines().skip(1) {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                continue;
            };
            let t = v["t_s"].as_f64().unwrap_or(0.0);
            match v["phase"].as_str() {
                Some("docking") if engaged_at.is_none() => engaged_at = Some(t),
                Some("docked") | Some("finishing") if docked_at.is_none() => docked_at = Some(t),
                _ => {}
            }
        }
    }
    let rows: Vec<(f64, f64, f64)> = std::fs::read_to_string(truth)?
        .lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<f64> = l.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            (v.len() == 5).then(|| (v[0], v[2], v[3]))
        })
        .collect();
    let target = [LANDMARK[0] + OFFSET[0], LANDMARK[1] + OFFSET[1]];
    let error =
        |(_, n, e): (f64, f64, f64)| ((n - target[0]).powi(2) + (e - target[1]).powi(2)).sqrt();
    let seconds = match (engaged_at, docked_at) {
        (Some(a), Some(b)) => b - a,
        _ => f64::NAN,
    };
    // Landing keeps the horizontal position, so the last truth row judges the docking point.
    let final_error = rows.last().map_or(f64::NAN, |r| error(*r));
    Ok((final_error, seconds))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulator_is_built_with_the_running_binary_s_profile_and_target_dir() {
        let manifest = Path::new("/src/rangedock/Cargo.toml");
        let args = |exe: &str| sitl_build_args(Path::new(exe), manifest).unwrap_or_default();
        let release = args("/t/release/rangedock");
        assert!(
            release.ends_with(&["/t".to_owned(), "--release".to_owned()]),
            "{release:?}"
        );
        assert!(release.contains(&"rangedock-sitl".to_owned()));
        let debug = args("/t/debug/rangedock");
        assert_eq!(debug.last().map(String::as_str), Some("/t"));
        let custom = args("/x/target/bench/rangedock");
        assert!(
            custom.ends_with(&["--profile".to_owned(), "bench".to_owned()]),
            "{custom:?}"
        );
    }
}
