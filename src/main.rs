//! The `rangedock` command line: thin wrappers around the library.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use rangedock::docking::{RankFailureAction, Shaping, TriggerPolicy};
use rangedock::geometry::Ned;
use rangedock::mission::{Mission, SimWorld};
use rangedock::{report, sim};

#[derive(Parser)]
#[command(
    name = "rangedock",
    version,
    about = "Range-only relative docking to a UWB beacon"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a mission file and print the derived conditions (14), (15).
    Check {
        #[arg(long)]
        config: PathBuf,
        /// Override a mission key before validation, e.g. `--set gains.gamma=5` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
    },
    /// Run the closed loop offline on the paper's plant (1), as fast as the CPU allows.
    Simulate {
        #[arg(long)]
        config: PathBuf,
        /// Overrides sim.seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Overrides sim.duration_s.
        #[arg(long, allow_negative_numbers = true)]
        duration_s: Option<f64>,
        /// Overrides sim.range_noise_std_m.
        #[arg(long, allow_negative_numbers = true)]
        range_noise_std_m: Option<f64>,
        /// Overrides sim.odometry_noise_std_m.
        #[arg(long, allow_negative_numbers = true)]
        odometry_noise_std_m: Option<f64>,
        /// Print one JSON object with the run's summary.
        #[arg(long)]
        json: bool,
        /// Write the trajectory (k, t, p, q̂, ū, ξ, d) as CSV.
        #[arg(long, value_name = "PATH")]
        csv: Option<PathBuf>,
        /// Draw landmark, target and path as SVG.
        #[arg(long, value_name = "PATH.svg")]
        plot: Option<PathBuf>,
        /// Override a mission key before validation, e.g. `--set estimator.kind=paper` or
        /// `--set sim.outlier_probability=0.1` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Monte-Carlo: run N seeds (seed, seed+1, …) in parallel and report median/p90/max.
        #[arg(long)]
        runs: Option<usize>,
        /// Show a progress bar on stderr during Monte-Carlo runs.
        #[arg(long)]
        progress: bool,
    },
    /// Fly the mission: connect to the autopilot and the UWB tag, dock, finish. Runs as a
    /// systemd service (Type=notify); SIGTERM/SIGINT stop it cleanly.
    Run {
        #[arg(long)]
        config: PathBuf,
        /// Override a mission key before validation (repeatable). With `--agent`: keys
        /// `autopilot.*`, `uwb.*` and `service.*`, for this vehicle only.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        overrides: Vec<String>,
        /// Formation missions: fly the agent with this id (each vehicle's companion runs one).
        #[arg(long, value_name = "ID")]
        agent: Option<u32>,
    },
    /// Start the SITL stub autopilot and fly a 2-D docking mission against it with the real
    /// service; print how close to the true docking point the vehicle got.
    Demo {
        /// Where to put the logs (default: a new temporary directory).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// Re-run the docking core on a recorded step log and check that it reproduces every
    /// setpoint exactly.
    Replay {
        /// A `*.steps.jsonl` file written by `rangedock run`.
        steplog: PathBuf,
    },
    /// Print live ranges per peer from a UWB tag, with rate and error counters: the first thing
    /// to run when wiring a tag.
    Uwb {
        /// Serial device, e.g. /dev/ttyUSB0.
        #[arg(long)]
        port: String,
        /// Tag protocol: nlink, dwm1001-shell, dwm1001-tlv or text.
        #[arg(long, default_value = "nlink")]
        protocol: String,
        /// Baud rate (default: the protocol's usual one).
        #[arg(long)]
        baud: Option<u32>,
        /// Stop after this many seconds (default: run until interrupted).
        #[arg(long)]
        duration_s: Option<f64>,
        /// One JSON object per line: each decoded sample, reader events and periodic counters.
        #[arg(long)]
        json: bool,
        /// Calibrate the range bias: hold the tag still at this tape-measured distance (m) from
        /// the anchor; at the end (--duration-s, default 30 s) print the bias, its standard
        /// error and the `[uwb] range_bias_m` line for the mission.
        #[arg(long, value_name = "D")]
        calibrate_at_m: Option<f64>,
        /// The anchor id calibrated by --calibrate-at-m (the mission's uwb.anchor_id).
        #[arg(long, default_value = "0", requires = "calibrate_at_m")]
        anchor_id: String,
    },
    /// Summarise a flight from its step log and, with --plot, draw it as SVG.
    Report {
        /// A `*.steps.jsonl` file written by `rangedock run`.
        steplog: PathBuf,
        /// Write the picture of the flight here.
        #[arg(long, value_name = "PATH.svg")]
        plot: Option<PathBuf>,
        /// The SITL's --truth-out CSV of the same flight: adds the true errors.
        #[arg(long, value_name = "CSV")]
        truth: Option<PathBuf>,
        /// The anchor's true position for --truth (the SITL's --landmark-m), e.g. 5,5,0.
        #[arg(
            long,
            value_name = "N,E,D",
            requires = "truth",
            allow_hyphen_values = true
        )]
        landmark_m: Option<String>,
        /// Print the summary as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Write a commented starting mission for your autopilot and UWB tag.
    Init {
        /// px4 or ardupilot.
        #[arg(long)]
        autopilot: String,
        /// Tag protocol: nlink, dwm1001-shell, dwm1001-tlv or text.
        #[arg(long)]
        uwb: String,
        /// Where to write the mission file.
        output: PathBuf,
        /// Overwrite the file if it exists.
        #[arg(long)]
        force: bool,
    },
}

/// How long `rangedock uwb --calibrate-at-m` collects without `--duration-s` (s).
const CALIBRATION_DEFAULT_S: f64 = 30.0;

/// Exit codes: 0 success, 1 runtime failure, 2 invalid mission or usage.
const EXIT_RUNTIME: u8 = 1;
const EXIT_INVALID: u8 = 2;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { config, overrides } => check(&config, &overrides),
        Command::Run {
            config,
            overrides,
            agent,
        } => run_service(&config, &overrides, agent),
        Command::Replay { steplog } => replay(&steplog),
        Command::Demo { dir } => demo(dir),
        Command::Uwb {
            port,
            protocol,
            baud,
            duration_s,
            json,
            calibrate_at_m,
            anchor_id,
        } => uwb_monitor(
            port,
            &protocol,
            baud,
            duration_s,
            json,
            calibrate_at_m.map(|d| (d, anchor_id)),
        ),
        Command::Report {
            steplog,
            plot,
            truth,
            landmark_m,
            json,
        } => rangedock::report::flight::cli(&steplog, plot.as_deref(), truth, landmark_m, json),
        Command::Init {
            autopilot,
            uwb,
            output,
            force,
        } => rangedock::init::cli(&autopilot, &uwb, &output, force),
        Command::Simulate {
            config,
            seed,
            duration_s,
            range_noise_std_m,
            odometry_noise_std_m,
            json,
            csv,
            plot,
            overrides,
            runs,
            progress,
        } => {
            let sim_overrides = SimOverrides {
                seed,
                duration_s,
                range_noise_std_m,
                odometry_noise_std_m,
            };
            let outputs = Outputs {
                json,
                csv,
                plot,
                runs,
                progress,
            };
            simulate(&config, &overrides, &sim_overrides, outputs)
        }
    }
}

fn load(path: &std::path::Path, overrides: &[String]) -> Result<Mission, ExitCode> {
    Mission::load_with_overrides(path, overrides).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_INVALID)
    })
}

fn fmt_vec(v: &Ned, n: usize) -> String {
    let parts: Vec<String> = v.as_slice()[..n]
        .iter()
        .map(|x| format!("{x:.4}"))
        .collect();
    format!("[{}]", parts.join(", "))
}

fn check(path: &std::path::Path, overrides: &[String]) -> ExitCode {
    if let Some(file) = rangedock::report::formation::FormationFile::read_if_formation(path) {
        return rangedock::report::formation::check(&file, overrides);
    }
    let mission = match load(path, overrides) {
        Ok(m) => m,
        Err(code) => return code,
    };
    let p = &mission.docking;
    let g = &p.gains;
    let n = p.dimension.n();
    println!("mission OK: {}", path.display());
    println!(
        "  n = {n}, T = {} s, U = {} m/s, x* = {} (‖x*‖ = {:.4} m), estimator {:?}",
        g.period_s,
        g.max_speed_m_s,
        fmt_vec(&p.offset_m, n),
        p.offset_m.norm(),
        mission.estimator
    );
    println!("  (14) γ(TU)² = {:.6} < 2", g.condition_14());
    println!(
        "  (15) C = {} < β = {} < 1/T = {}",
        g.c,
        g.beta,
        g.inverse_period()
    );
    let shaping = match p.shaping {
        Shaping::Identity => "f(x) = x".to_owned(),
        Shaping::Tanh { scale_m } => format!("f(x) = {scale_m}·tanh(x/{scale_m})"),
    };
    println!("  Assumption III.1: {shaping}");
    let a = p.excitation.period_steps;
    println!(
        "  (9) a = {a}: Π rotates by 360°/{a}, τ₀ = a/2 = {} steps = {:.3} s, ρ₀ = {:?}{}",
        a / 2,
        f64::from(a / 2) * g.period_s,
        p.excitation.rho0,
        if n == 3 {
            format!(", b₁ = {}, b₂ = {}", p.excitation.b1, p.excitation.b2)
        } else {
            String::new()
        }
    );
    let policy = match p.triggers.policy {
        TriggerPolicy::Initial => "initial (k = 0 … n̄−1)".to_owned(),
        TriggerPolicy::Spaced { spacing_steps } => format!("spaced every {spacing_steps} steps"),
    };
    let action = match p.triggers.on_rank_failure {
        RankFailureAction::Report => "report".to_owned(),
        RankFailureAction::Retrigger { max_retriggers } => {
            format!("retrigger (≤ {max_retriggers})")
        }
    };
    println!(
        "  (12) n̄ = {} ≥ n = {n}, policy {policy}, Assumption III.4 check: conditioning ≥ {} else {action}",
        p.triggers.count, p.triggers.min_conditioning
    );
    if let Some(world) = &mission.sim {
        let target = world.landmark_m + p.offset_m;
        let distance = (world.start_m - target).norm();
        println!(
            "  sim: p* = {}, p₀ = {}, p* + x* = {}, lower bound ‖p₀ − (p*+x*)‖/U = {:.3} s, {} s simulated",
            fmt_vec(&world.landmark_m, n),
            fmt_vec(&world.start_m, n),
            fmt_vec(&target, n),
            distance / g.max_speed_m_s,
            world.duration_s
        );
    }
    ExitCode::SUCCESS
}

struct SimOverrides {
    seed: Option<u64>,
    duration_s: Option<f64>,
    range_noise_std_m: Option<f64>,
    odometry_noise_std_m: Option<f64>,
}

impl SimOverrides {
    fn apply(&self, world: &mut SimWorld) {
        if let Some(seed) = self.seed {
            world.seed = seed;
        }
        if let Some(d) = self.duration_s {
            world.duration_s = d;
        }
        if let Some(s) = self.range_noise_std_m {
            world.range_noise_std_m = s;
        }
        if let Some(s) = self.odometry_noise_std_m {
            world.odometry_noise_std_m = s;
        }
    }
}

struct Outputs {
    json: bool,
    csv: Option<PathBuf>,
    plot: Option<PathBuf>,
    runs: Option<usize>,
    progress: bool,
}

fn simulate(
    path: &std::path::Path,
    key_overrides: &[String],
    overrides: &SimOverrides,
    outputs: Outputs,
) -> ExitCode {
    let Outputs {
        json,
        csv,
        plot,
        runs,
        progress,
    } = outputs;
    if let Some(file) = rangedock::report::formation::FormationFile::read_if_formation(path) {
        let args = rangedock::report::formation::SimulateArgs {
            seed: overrides.seed,
            duration_s: overrides.duration_s,
            range_noise_std_m: overrides.range_noise_std_m,
            odometry_noise_std_m: overrides.odometry_noise_std_m,
            json,
            csv,
            plot,
            runs,
            progress,
        };
        return rangedock::report::formation::simulate(&file, key_overrides, &args);
    }
    let mission = match load(path, key_overrides) {
        Ok(m) => m,
        Err(code) => return code,
    };
    let Some(mut world) = mission.sim else {
        eprintln!("error: {}: {}", path.display(), sim::SimError::NoWorld);
        return ExitCode::from(EXIT_INVALID);
    };
    overrides.apply(&mut world);
    if let Err(e) = world.validate() {
        eprintln!("error: {e} (from a command-line flag)");
        return ExitCode::from(EXIT_INVALID);
    }
    if let Some(runs) = runs {
        return monte_carlo(&mission, &world, runs, json, progress);
    }
    let outcome = match sim::run(&mission, &world) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    let dimension = mission.dimension();
    if let Some(csv) = csv
        && let Err(e) = report::write_csv(&outcome, dimension, &csv)
    {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_RUNTIME);
    }
    if let Some(plot) = plot
        && let Err(e) = report::write_plot(&outcome, dimension, &plot)
    {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_RUNTIME);
    }
    let summary = report::summary_json(&outcome);
    if json {
        println!("{summary}");
    } else {
        let show = |v: Option<f64>| v.map_or("never".to_owned(), |t| format!("{t:.1} s"));
        println!(
            "{} steps ({} s): final error {:.4} m, RMS last 60 s {:.4} m; settled within 0.1 m at {}, within 0.01 m at {}; lower bound {:.1} s",
            outcome.trajectory.len(),
            outcome.duration_s(),
            outcome.final_error_m(),
            outcome.rms_error_last_s(60.0),
            show(outcome.settle_time_s(0.1)),
            show(outcome.settle_time_s(0.01)),
            outcome.lower_bound_s()
        );
    }
    ExitCode::SUCCESS
}

fn monte_carlo(
    mission: &Mission,
    world: &SimWorld,
    runs: usize,
    json: bool,
    progress: bool,
) -> ExitCode {
    if runs == 0 {
        eprintln!("error: --runs must be ≥ 1");
        return ExitCode::from(EXIT_INVALID);
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let show = |done: usize| {
        if progress {
            let width = 30;
            let filled = done * width / runs;
            eprint!(
                "\r[{}{}] {done}/{runs}",
                "#".repeat(filled),
                ".".repeat(width - filled)
            );
            if done == runs {
                eprintln!();
            }
        }
    };
    let summary = match sim::monte_carlo::run_many(mission, world, runs, threads, &show) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    let value = summary.to_json();
    if json {
        println!("{value}");
    } else {
        match serde_json::to_string_pretty(&value) {
            Ok(text) => println!("{text}"),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_RUNTIME);
            }
        }
    }
    ExitCode::SUCCESS
}

fn uwb_monitor(
    port: String,
    protocol: &str,
    baud: Option<u32>,
    duration_s: Option<f64>,
    json: bool,
    calibrate: Option<(f64, String)>,
) -> ExitCode {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    let protocol: rangedock::uwb::Protocol = match protocol.parse() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: --protocol {protocol}: {e}");
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let mut options = rangedock::uwb::monitor::MonitorOptions::new(port, protocol);
    options.baud = baud;
    options.json = json;
    let calibrating = calibrate.is_some();
    if let Some((distance_m, anchor)) = calibrate {
        if !(distance_m.is_finite() && distance_m > 0.0) {
            eprintln!("error: --calibrate-at-m {distance_m}: must be finite and > 0");
            return ExitCode::from(EXIT_INVALID);
        }
        let peer = match anchor.parse::<rangedock::uwb::PeerId>() {
            Ok(p) => p,
            Err(e) => {
                eprintln!("error: --anchor-id {anchor}: {e}");
                return ExitCode::from(EXIT_INVALID);
            }
        };
        options.calibrate = Some(rangedock::uwb::monitor::Calibration { distance_m, peer });
    }
    // Calibrating ends by itself: the estimate is printed when the collection stops.
    let duration_s = duration_s.or(calibrating.then_some(CALIBRATION_DEFAULT_S));
    let stop = Arc::new(AtomicBool::new(false));
    if let Some(seconds) = duration_s {
        if !(seconds.is_finite() && seconds > 0.0) {
            eprintln!("error: --duration-s {seconds}: must be finite and > 0");
            return ExitCode::from(EXIT_INVALID);
        }
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs_f64(seconds));
            stop.store(true, Ordering::Relaxed);
        });
    }
    let mut out = std::io::stdout();
    match rangedock::uwb::monitor::run_monitor(options, &mut out, &stop) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

fn init_logging() {
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// Tokio's single-threaded runtime with a task that cancels `cancel` on SIGTERM or SIGINT.
fn runtime_with_signals()
-> Result<(tokio::runtime::Runtime, tokio_util::sync::CancellationToken), ExitCode> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| {
            eprintln!("error: tokio runtime: {e}");
            ExitCode::from(EXIT_RUNTIME)
        })?;
    ignore_file_size_signal(&runtime);
    let cancel = tokio_util::sync::CancellationToken::new();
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

fn exit_code(
    outcome: Result<rangedock::service::ExitReason, rangedock::service::ServiceError>,
) -> ExitCode {
    match outcome {
        Ok(rangedock::service::ExitReason::Aborted(why)) => {
            eprintln!("mission aborted: {why}");
            ExitCode::from(3)
        }
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}

/// `rangedock run --agent ID` on a formation mission.
fn run_agent(path: &std::path::Path, overrides: &[String], agent: Option<u32>) -> ExitCode {
    if let Err(e) = rangedock::mission::check_mission_file_mode(path) {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_INVALID);
    }
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let Some(agent) = agent else {
        eprintln!(
            "error: {}: a formation mission is flown one vehicle per service: pass --agent ID",
            path.display()
        );
        return ExitCode::from(EXIT_INVALID);
    };
    let mission = match rangedock::formation::mission::FormationMission::from_toml_for_agent(
        &text, agent, overrides,
    ) {
        Ok((m, _)) => m,
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let endpoints = match rangedock::service::Endpoints::for_agent(&mission, agent) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(EXIT_INVALID);
        }
    };
    init_logging();
    for warning in &mission.warnings {
        tracing::warn!("{warning}");
    }
    let header = rangedock::flightlog::StepLogHeader {
        rangedock_version: env!("CARGO_PKG_VERSION").to_owned(),
        mission_toml: text,
        overrides: overrides.to_vec(),
        agent: Some(agent),
    };
    let (runtime, cancel) = match runtime_with_signals() {
        Ok(r) => r,
        Err(code) => return code,
    };
    exit_code(runtime.block_on(rangedock::service::run_agent(
        &mission, agent, header, endpoints, cancel,
    )))
}

fn run_service(path: &std::path::Path, overrides: &[String], agent: Option<u32>) -> ExitCode {
    if rangedock::report::formation::FormationFile::read_if_formation(path).is_some() {
        return run_agent(path, overrides, agent);
    }
    if agent.is_some() {
        eprintln!(
            "error: {}: --agent is for formation missions ([mission] mode = \"formation\")",
            path.display()
        );
        return ExitCode::from(EXIT_INVALID);
    }
    // Every config error is reported before any MAVLink traffic.
    let mission = match load(path, overrides) {
        Ok(m) => m,
        Err(code) => return code,
    };
    if mission.service.uwb.is_none() {
        eprintln!(
            "error: {}: uwb.port is missing: rangedock run needs a [uwb] section",
            path.display()
        );
        return ExitCode::from(EXIT_INVALID);
    }
    let mission_toml = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(EXIT_INVALID);
        }
    };
    init_logging();
    let header = rangedock::flightlog::StepLogHeader {
        rangedock_version: env!("CARGO_PKG_VERSION").to_owned(),
        mission_toml,
        overrides: overrides.to_vec(),
        agent: None,
    };
    let endpoints = match rangedock::service::Endpoints::from_mission(&mission) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_INVALID);
        }
    };
    let (runtime, cancel) = match runtime_with_signals() {
        Ok(r) => r,
        Err(code) => return code,
    };
    exit_code(runtime.block_on(rangedock::service::run(mission, header, endpoints, cancel)))
}

fn replay(path: &std::path::Path) -> ExitCode {
    match rangedock::service::replay::replay(path) {
        Ok(report) => {
            println!(
                "{} periods replayed ({} core steps), {} differ in what was sent{}{}",
                report.ticks,
                report.core_steps,
                report.mismatches,
                report
                    .first_mismatch
                    .map(|(t, a, b)| format!(" (first at t = {t} s: recorded {a}, replayed {b})"))
                    .unwrap_or_default(),
                if report.truncated_tail {
                    "; the last record was cut short and skipped"
                } else {
                    ""
                }
            );
            if report.mismatches == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_RUNTIME)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_INVALID)
        }
    }
}

fn demo(dir: Option<PathBuf>) -> ExitCode {
    init_logging();
    let dir = dir.unwrap_or_else(|| {
        std::env::temp_dir().join(format!("rangedock-demo-{}", std::process::id()))
    });
    println!(
        "rangedock demo: SITL PX4 + UWB tag, 2-D mission x* = [6, -3] m from the anchor at (5, 5); logs in {}",
        dir.display()
    );
    match rangedock::demo::run(&dir) {
        Ok(result) => {
            println!(
                "outcome {:?}: docked (ξ below threshold for the hold time) {:.1} s after engaging; a vehicle that knew the target needs {:.1} s; true docking error {:.3} m",
                result.outcome, result.seconds, result.lower_bound_s, result.docking_error_m
            );
            println!("step log and tlog: {}", result.log_dir.display());
            if let Some(plot) = &result.plot {
                println!("flight plot: {}", plot.display());
            }
            if result.outcome == rangedock::service::ExitReason::Finished {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(EXIT_RUNTIME)
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_RUNTIME)
        }
    }
}
