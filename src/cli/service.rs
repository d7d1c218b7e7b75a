//! `rangedock run`: the mission flown as a service (Type=notify under systemd), for a docking
//! mission or one agent of a formation; SIGTERM and SIGINT stop it cleanly.

use std::path::{Path, PathBuf};

use tokio_util::sync::CancellationToken;

use rangedock::autopilot::link::Receive;
use rangedock::flightlog::StepLogHeader;
use rangedock::formation::mission::FormationMission;
use rangedock::mission::params::overlay_overrides;
use rangedock::report::formation::FormationFile;
use rangedock::service::{Endpoints, ExitReason, ParamsFile, ServiceError};

use super::mission_file::MissionFile;
use super::{Error, Outcome};

/// The parameter overlay `rangedock run` reads and writes: `--params-file`, or
/// `MISSION.params.toml` beside the mission file; its lines as read now (none if it is absent).
fn params_file(mission: &Path, chosen: Option<PathBuf>) -> Result<ParamsFile, Error> {
    let path = chosen.unwrap_or_else(|| {
        let mut name = mission.file_stem().unwrap_or_default().to_owned();
        name.push(".params.toml");
        mission.with_file_name(name)
    });
    let lines = match std::fs::read_to_string(&path) {
        Ok(text) => overlay_overrides(&text)
            .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(Error::Invalid(format!("{}: {e}", path.display()))),
    };
    Ok(ParamsFile { path, lines })
}

/// `rangedock run --config PATH [--set KEY=VALUE]… [--agent ID] [--params-file PATH]`.
pub fn run(
    path: &Path,
    overrides: &[String],
    agent: Option<u32>,
    params_path: Option<PathBuf>,
) -> Result<Outcome, Error> {
    let file = MissionFile::read(path);
    if let Some(formation) = file.formation() {
        return run_agent(&formation, overrides, agent);
    }
    if agent.is_some() {
        return Err(Error::Invalid(format!(
            "{}: --agent is for formation missions ([mission] mode = \"formation\")",
            path.display()
        )));
    }
    // Every config error is reported before any MAVLink traffic. The overlay's values come
    // after the command line's: they are the ground station's latest word.
    let params = params_file(path, params_path)?;
    let overrides: Vec<String> = overrides.iter().chain(&params.lines).cloned().collect();
    let overrides = overrides.as_slice();
    let mission = file.docking(overrides)?;
    if mission.service.uwb.is_none() {
        return Err(Error::Invalid(format!(
            "{}: uwb.port is missing: rangedock run needs a [uwb] section",
            path.display()
        )));
    }
    let mission_toml = file.text()?;
    init_logging();
    let header = step_log_header(mission_toml, overrides, None);
    let mut endpoints = Endpoints::from_mission(&mission, receive()).map_err(Error::invalid)?;
    endpoints.notify_socket = notify_socket();
    if !params.lines.is_empty() {
        tracing::info!(
            "{} parameter(s) from {}: {}",
            params.lines.len(),
            params.path.display(),
            params.lines.join(", ")
        );
    }
    endpoints.params_file = Some(params);
    let (runtime, cancel) = runtime_with_signals()?;
    outcome(runtime.block_on(rangedock::service::run(mission, header, endpoints, cancel)))
}

/// `rangedock run --agent ID` on a formation mission.
fn run_agent(
    file: &FormationFile,
    overrides: &[String],
    agent: Option<u32>,
) -> Result<Outcome, Error> {
    let path = file.path.display();
    rangedock::mission::check_mission_file_mode(&file.path).map_err(Error::invalid)?;
    let Some(agent) = agent else {
        return Err(Error::Invalid(format!(
            "{path}: a formation mission is flown one vehicle per service: pass --agent ID"
        )));
    };
    let (mission, _) = FormationMission::from_toml_for_agent(&file.text, agent, overrides)
        .map_err(|e| Error::Invalid(format!("{path}: {e}")))?;
    let invalid = |e: rangedock::service::ServiceError| Error::Invalid(format!("{path}: {e}"));
    let flown = rangedock::service::Agent::new(&mission, agent).map_err(invalid)?;
    let mut endpoints = Endpoints::for_agent(&mission, &flown).map_err(invalid)?;
    endpoints.notify_socket = notify_socket();
    init_logging();
    for warning in &mission.warnings {
        tracing::warn!("{warning}");
    }
    let header = step_log_header(file.text.clone(), overrides, Some(agent));
    let (runtime, cancel) = runtime_with_signals()?;
    outcome(runtime.block_on(rangedock::service::run_agent(
        &mission, flown, header, endpoints, cancel,
    )))
}

/// systemd's notification socket, when systemd started the service (Type=notify).
fn notify_socket() -> Option<std::path::PathBuf> {
    std::env::var_os("NOTIFY_SOCKET").map(std::path::PathBuf::from)
}

/// How the autopilot link reads: one wake-up per period on a UDP link, or with
/// `RANGEDOCK_RECEIVE=per_message` each message as it arrives (for comparing the two in the
/// footprint bench).
pub fn receive() -> Receive {
    match std::env::var("RANGEDOCK_RECEIVE").as_deref() {
        Ok("per_message") => Receive::PerMessage,
        _ => Receive::PerTick,
    }
}

fn step_log_header(
    mission_toml: String,
    overrides: &[String],
    agent: Option<u32>,
) -> StepLogHeader {
    StepLogHeader {
        rangedock_version: env!("CARGO_PKG_VERSION").to_owned(),
        mission_toml,
        overrides: overrides.to_vec(),
        agent,
    }
}

/// What the service's end comes to.
fn outcome(result: Result<ExitReason, ServiceError>) -> Result<Outcome, Error> {
    match result {
        Ok(ExitReason::Aborted(why)) => Ok(Outcome::Aborted(why)),
        Ok(_) => Ok(Outcome::Done),
        Err(e) => Err(Error::runtime(e)),
    }
}

/// Logs on stderr, coloured on a terminal.
pub fn init_logging() {
    use std::io::IsTerminal;
    // Fails only when a subscriber is already installed, which is then the one in use.
    let _ = tracing_subscriber::fmt()
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// Tokio's single-threaded runtime with a task that cancels the token on SIGTERM or SIGINT.
fn runtime_with_signals() -> Result<(tokio::runtime::Runtime, CancellationToken), Error> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Error::Runtime(format!("tokio runtime: {e}")))?;
    ignore_file_size_signal(&runtime);
    let cancel = CancellationToken::new();
    let on_signal = cancel.clone();
    runtime.spawn(async move {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = term.recv() => {}
                    _ = tokio::signal::ctrl_c() => {}
                }
            }
            Err(e) => {
                // Still stop on Ctrl-C; systemd's SIGKILL after TimeoutStopSec remains.
                tracing::error!("cannot install the SIGTERM handler ({e}); only SIGINT stops the service cleanly");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
        on_signal.cancel();
    });
    Ok((runtime, cancel))
}

/// SIGXFSZ, raised by a write past `RLIMIT_FSIZE` (e.g. systemd's `LimitFSIZE=`).
#[cfg(any(target_arch = "mips", target_arch = "mips64"))]
const SIGXFSZ: i32 = 31;
#[cfg(not(any(target_arch = "mips", target_arch = "mips64")))]
const SIGXFSZ: i32 = 25;

/// A write past the file-size limit raises SIGXFSZ, whose default action kills the process:
/// catch it (a handler, never unregistered), so the write fails with EFBIG instead, the records
/// writer counts the lost records and the vehicle keeps being flown.
fn ignore_file_size_signal(runtime: &tokio::runtime::Runtime) {
    let _context = runtime.enter();
    if let Err(e) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::from_raw(SIGXFSZ))
    {
        tracing::warn!("cannot catch SIGXFSZ ({e}): a file-size limit would kill the service");
    }
}
