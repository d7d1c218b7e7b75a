//! The commands around a flight: `uwb` (wiring and calibrating a tag), `report`, `replay`,
//! `init` and `demo`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use rangedock::demo::{DemoError, DemoSetup};
use rangedock::init::{Autopilot, InitError};
use rangedock::report::flight::{FlightOptions, parse_position, report_flight};
use rangedock::uwb::monitor::{Calibration, MonitorOptions, run_monitor};
use rangedock::uwb::{PeerId, Protocol};

use super::{Error, Outcome, ProtocolArg};

/// How long `rangedock uwb --calibrate-at-m` collects without `--duration-s` (s).
const CALIBRATION_DEFAULT_S: f64 = 30.0;

/// The flags of `rangedock uwb`.
#[derive(clap::Args)]
pub struct UwbArgs {
    /// Serial device, e.g. /dev/ttyUSB0.
    #[arg(long)]
    pub port: String,
    /// Tag protocol: nlink, dwm1001-shell, dwm1001-tlv or text.
    #[arg(
        long,
        value_enum,
        ignore_case = true,
        hide_possible_values = true,
        default_value = "nlink"
    )]
    pub protocol: ProtocolArg,
    /// Baud rate (default: the protocol's usual one).
    #[arg(long)]
    pub baud: Option<u32>,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// One JSON object per line: each decoded sample, reader events and periodic counters.
    #[arg(long)]
    pub json: bool,
    /// Calibrate the range bias: hold the tag still at this tape-measured distance (m) from
    /// the anchor; at the end (--duration-s, default 30 s) print the bias, its standard
    /// error and the `[uwb] range_bias_m` line for the mission.
    #[arg(long, value_name = "D")]
    pub calibrate_at_m: Option<f64>,
    /// The anchor id calibrated by --calibrate-at-m (the mission's uwb.anchor_id).
    #[arg(long, default_value = "0", requires = "calibrate_at_m")]
    pub anchor_id: String,
}

/// `rangedock uwb --port DEV …`: live ranges per peer, until interrupted or for a duration.
pub fn uwb_monitor(args: UwbArgs) -> Result<Outcome, Error> {
    let mut options = MonitorOptions::new(args.port, args.protocol.into());
    options.baud = args.baud;
    options.json = args.json;
    let calibrating = args.calibrate_at_m.is_some();
    if let Some(distance_m) = args.calibrate_at_m {
        options.calibrate = Some(calibration(distance_m, &args.anchor_id)?);
    }
    // Calibrating ends by itself: the estimate is printed when the collection stops.
    let duration_s = args
        .duration_s
        .or(calibrating.then_some(CALIBRATION_DEFAULT_S));
    let stop = Arc::new(AtomicBool::new(false));
    if let Some(seconds) = duration_s {
        if !(seconds.is_finite() && seconds > 0.0) {
            return Err(Error::Invalid(format!(
                "--duration-s {seconds}: must be finite and > 0"
            )));
        }
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_secs_f64(seconds));
            stop.store(true, Ordering::Relaxed);
        });
    }
    let mut out = std::io::stdout();
    run_monitor(options, &mut out, &stop).map_err(Error::runtime)?;
    Ok(Outcome::Done)
}

/// `--calibrate-at-m D --anchor-id ID`, checked.
fn calibration(distance_m: f64, anchor: &str) -> Result<Calibration, Error> {
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(Error::Invalid(format!(
            "--calibrate-at-m {distance_m}: must be finite and > 0"
        )));
    }
    let peer = anchor
        .parse::<PeerId>()
        .map_err(|e| Error::Invalid(format!("--anchor-id {anchor}: {e}")))?;
    Ok(Calibration { distance_m, peer })
}

/// `rangedock report STEPLOG [--plot PATH.svg] [--truth CSV [--landmark-m N,E,D]] [--json]`:
/// prints the summary (text, or one JSON object) and writes the plot. A file that cannot be
/// read or written is a runtime error; malformed input or options that do not fit are invalid.
pub fn report(
    steplog: &Path,
    plot: Option<&Path>,
    truth: Option<PathBuf>,
    landmark_m: Option<String>,
    json: bool,
) -> Result<Outcome, Error> {
    let landmark_m = landmark_m
        .as_deref()
        .map(parse_position)
        .transpose()
        .map_err(|e| Error::Invalid(format!("--landmark-m {e}")))?;
    let options = FlightOptions { truth, landmark_m };
    let summary = report_flight(steplog, plot, &options).map_err(|e| {
        if e.is_invalid_input() {
            Error::invalid(e)
        } else {
            Error::runtime(e)
        }
    })?;
    if json {
        let text = serde_json::to_string(&summary).map_err(Error::runtime)?;
        println!("{text}");
    } else {
        print!("{summary}");
    }
    Ok(Outcome::Done)
}

/// `rangedock init --autopilot A --uwb P OUTPUT [--force]`: an existing file is invalid usage,
/// an I/O error a runtime one.
pub fn init(
    autopilot: Autopilot,
    protocol: Protocol,
    output: &Path,
    force: bool,
) -> Result<Outcome, Error> {
    match rangedock::init::write(autopilot, protocol, output, force) {
        Ok(()) => {
            println!(
                "wrote {}: edit the lines marked CHANGE ME, then `rangedock check --config {}`",
                output.display(),
                output.display()
            );
            Ok(Outcome::Done)
        }
        Err(e @ InitError::Exists(_)) => Err(Error::invalid(e)),
        Err(e) => Err(Error::runtime(e)),
    }
}

/// `rangedock replay STEPLOG`: fails when any replayed period differs from the record.
pub fn replay(path: &Path) -> Result<Outcome, Error> {
    let report = rangedock::service::replay::replay(path).map_err(Error::invalid)?;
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
    Ok(if report.mismatches == 0 {
        Outcome::Done
    } else {
        Outcome::Failed
    })
}

/// `rangedock demo [--dir DIR]`: fails unless the vehicle finished docked.
pub fn demo(dir: Option<PathBuf>) -> Result<Outcome, Error> {
    super::service::init_logging();
    let dir = dir.unwrap_or_else(|| {
        std::env::temp_dir().join(format!("rangedock-demo-{}", std::process::id()))
    });
    println!(
        "rangedock demo: SITL PX4 + UWB tag, 2-D mission x* = [6, -3] m from the anchor at (5, 5); logs in {}",
        dir.display()
    );
    let exe = std::env::current_exe().map_err(|e| Error::runtime(DemoError::from(e)))?;
    let setup = DemoSetup {
        receive: super::service::receive(),
        exe,
        cargo: std::env::var_os("CARGO"),
        manifest_dir: std::env::var_os("CARGO_MANIFEST_DIR"),
    };
    let result = rangedock::demo::run(&dir, &setup).map_err(Error::runtime)?;
    println!(
        "outcome {}: docked (ξ below threshold for the hold time) {:.1} s after engaging; a vehicle that knew the target needs {:.1} s; true docking error {:.3} m",
        match result.outcome {
            rangedock::demo::DemoOutcome::Ended(reason) => format!("{reason:?}"),
            rangedock::demo::DemoOutcome::TimedOut => "demo timeout".to_owned(),
        },
        result.seconds,
        result.lower_bound_s,
        result.docking_error_m
    );
    println!("step log and tlog: {}", result.log_dir.display());
    if let Some(plot) = &result.plot {
        println!("flight plot: {}", plot.display());
    }
    Ok(
        if result.outcome
            == rangedock::demo::DemoOutcome::Ended(rangedock::service::ExitReason::Finished)
        {
            Outcome::Done
        } else {
            Outcome::Failed
        },
    )
}
