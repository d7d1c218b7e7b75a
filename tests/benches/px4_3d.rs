//! 3-D on a PX4-like vehicle, end to end (issue #22, item 5): `config/realistic-2d-px4.toml` and
//! `config/realistic-3d-px4.toml` (the landmark on the ground, engaged 2.5 m up, the docking
//! point 4 m above the landmark) flown by `rangedock run` against `rangedock-sitl --autopilot
//! px4` with the realistic sensors, PX4's vertical velocity loop (`--plant px4-multicopter`)
//! and the barometer-like height error of the simulator's px4-multicopter preset (Gauss–Markov,
//! 0.5 m, 5 s, followed through EKF2's height fusion at 0.67 rad/s), N seeds per row. Per flight, from the service's step log: the time from the
//! first docking step to the first landmark estimate, and to the phase `docked` (the service's
//! rule: ξ < 0.15 m held for 3 s). Prints a Markdown table; asserts nothing.
//!
//! ```text
//! cargo build --release --workspace        # rangedock and rangedock-sitl
//! cargo bench --bench px4_3d               # about 9 min; -- --seeds N, --rows 0,2
//! RANGEDOCK_BENCH_KEEP=1 cargo bench …       # keep each flight's logs in the temp dir
//! ```

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "support/sitl_run.rs"]
mod sitl_run;
use sitl_run::{
    Killed, Result, binaries, fly_rows, median_and_worst, mission_law, start_sitl, step_records,
};

/// Flights run side by side (each is two light processes in real time).
const PARALLEL: usize = 4;
/// A flight that has not docked by then counts as not docked (s after the service started).
const FLIGHT_BOUND_S: u64 = 330;

/// The height error of the simulator's px4-multicopter preset (`src/mission/sim.rs`).
const PX4_LIKE: [&str; 8] = [
    "--plant",
    "px4-multicopter",
    "--height-markov-std-m",
    "0.5",
    "--height-markov-tau-s",
    "5",
    "--height-filter-rad-s",
    "0.67",
];

/// The same error stepping with the Gauss–Markov process itself (the SITL's model before the
/// fusion's low-pass): `PX4_LIKE` without its last flag.
const PX4_LIKE_UNFOLLOWED: &[&str] = PX4_LIKE.as_slice().split_at(6).0;

struct Row {
    label: &'static str,
    mission: &'static str,
    sitl_args: &'static [&'static str],
    overrides: &'static [&'static str],
}

const ROWS: [Row; 9] = [
    Row {
        label: "2-D (realistic-2d-px4)",
        mission: "realistic-2d-px4.toml",
        sitl_args: &PX4_LIKE,
        overrides: &[],
    },
    Row {
        label: "3-D as shipped (realistic-3d-px4: height_std_m = 0.5, every-turn, advance 0.5)",
        mission: "realistic-3d-px4.toml",
        sitl_args: &PX4_LIKE,
        overrides: &[],
    },
    Row {
        label: "3-D as shipped before the advance (acquisition_advance = 0)",
        mission: "realistic-3d-px4.toml",
        sitl_args: &PX4_LIKE,
        overrides: &["estimator.acquisition_advance=0"],
    },
    Row {
        label: "3-D without the three (height_std_m = 0, first-quarter-turn, no advance)",
        mission: "realistic-3d-px4.toml",
        sitl_args: &PX4_LIKE,
        overrides: &WITHOUT_THE_OPTIONS,
    },
    Row {
        label: "3-D as shipped, the height error not followed through the fusion",
        mission: "realistic-3d-px4.toml",
        sitl_args: PX4_LIKE_UNFOLLOWED,
        overrides: &[],
    },
    Row {
        label: "3-D as shipped, no height error in the SITL",
        mission: "realistic-3d-px4.toml",
        sitl_args: &["--plant", "px4-multicopter"],
        overrides: &[],
    },
    Row {
        // The service projects each range onto the horizontal with its height estimate, so in
        // the SITL (unlike the simulator's 2-D) the height error reaches the 2-D ranges too.
        label: "2-D, no height error in the SITL",
        mission: "realistic-2d-px4.toml",
        sitl_args: &["--plant", "px4-multicopter"],
        overrides: &[],
    },
    Row {
        label: "2-D before the projection's weighing (height_std_m = 0, 1-m circle)",
        mission: "realistic-2d-px4.toml",
        sitl_args: &PX4_LIKE,
        overrides: &[
            "estimator.height_std_m=0",
            "estimator.acquisition_radius_m=1",
        ],
    },
    Row {
        label: "2-D with the projection's weighing and the 1-m circle it had before",
        mission: "realistic-2d-px4.toml",
        sitl_args: &PX4_LIKE,
        overrides: &["estimator.acquisition_radius_m=1"],
    },
];

/// The estimator's defaults, which the 3-D PX4 mission overrides.
const WITHOUT_THE_OPTIONS: [&str; 3] = [
    "estimator.height_std_m=0",
    "estimator.acquisition_weave=first-quarter-turn",
    "estimator.acquisition_advance=0",
];

/// Seconds from the first docking step to the first estimate and to `docked`.
#[derive(Clone, Copy)]
struct Flown {
    first_estimate_s: Option<f64>,
    docked_s: Option<f64>,
}

/// Reads the flight's step log: (first docking step, first estimate, docked) times.
fn timeline(logs: &Path) -> Option<Flown> {
    let (mut start, mut estimate, mut docked) = (None, None, None);
    for r in step_records(logs)? {
        let t = r["t_s"].as_f64()?;
        let phase = r["phase"].as_str().unwrap_or("");
        if start.is_none() && phase == "docking" {
            start = Some(t);
        }
        if estimate.is_none() && start.is_some() && r["landmark_std_m"].is_number() {
            estimate = Some(t);
        }
        if docked.is_none() && phase == "docked" {
            docked = Some(t);
        }
    }
    let start = start?;
    Some(Flown {
        first_estimate_s: estimate.map(|t| t - start),
        docked_s: docked.map(|t| t - start),
    })
}

fn fly(index: usize, row: &Row, seed: u64) -> Result<Flown> {
    let (rangedock, sitl) = binaries()?;
    let dir = std::env::temp_dir().join(format!(
        "rangedock-px4-3d-bench-{}-row{index}-{seed}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let tag = dir.join("tag");
    let seed_text = seed.to_string();
    let bound = (FLIGHT_BOUND_S + 60).to_string();
    let mut args = vec!["--seed", &seed_text, "--duration-s", &bound];
    args.extend(sitl_run::REALISTIC_SENSORS);
    args.extend(row.sitl_args);
    let (_sitl, url) = start_sitl(&sitl, "px4", &tag, &args)?;
    let logs = dir.join("logs");
    let config = dir.join("mission.toml");
    let text = format!(
        "{}\n[autopilot]\nurl = \"{url}\"\n[uwb]\nport = \"{}\"\nprotocol = \"nlink\"\n\
         [service]\nengage = \"auto\"\ntakeoff_alt_m = 2.5\non_docked = \"hold\"\n\
         log_dir = \"{}\"\n",
        mission_law(row.mission)?,
        tag.display(),
        logs.display()
    );
    std::fs::write(&config, text).map_err(|e| e.to_string())?;
    let stderr_path = dir.join("rangedock.log");
    let mut command = Command::new(&rangedock);
    command.args(["run", "--config"]).arg(&config);
    for o in row.overrides {
        command.args(["--set", o]);
    }
    let service = command
        .stdout(Stdio::null())
        .stderr(Stdio::from(
            std::fs::File::create(&stderr_path).map_err(|e| e.to_string())?,
        ))
        .spawn()
        .map_err(|e| e.to_string())?;
    let mut service = Killed(service);
    let deadline = Instant::now() + Duration::from_secs(FLIGHT_BOUND_S);
    while Instant::now() < deadline {
        if let Some(status) = service.0.try_wait().map_err(|e| e.to_string())? {
            return Err(format!(
                "seed {seed}: rangedock exited {status} ({})",
                stderr_path.display()
            ));
        }
        let log = std::fs::read_to_string(&stderr_path).unwrap_or_default();
        if log.contains("-> docked") {
            break;
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    // The records writer drains its queue every 250 ms.
    std::thread::sleep(Duration::from_millis(600));
    drop(service);
    let flown =
        timeline(&logs).ok_or_else(|| format!("seed {seed}: no step log in {}", logs.display()));
    if std::env::var_os("RANGEDOCK_BENCH_KEEP").is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    flown
}

fn main() -> Result<()> {
    let (seeds, results, elapsed) = fly_rows(5, &ROWS, PARALLEL, |row| row.label.to_owned(), fly)?;
    println!(
        "PX4 SITL, px4-multicopter plant, {seeds} seeds per row, seconds after the first docking step ({:.0} s)",
        elapsed.as_secs_f64()
    );
    println!();
    println!(
        "| mission | docked within {FLIGHT_BOUND_S} s | first estimate, median / worst | docked, median / worst |"
    );
    println!("|---|---|---|---|");
    for (row, flights) in ROWS.iter().zip(results).filter(|(_, f)| !f.is_empty()) {
        let flown: Vec<Flown> = flights.iter().flatten().copied().collect();
        let docked: Vec<f64> = flown.iter().filter_map(|f| f.docked_s).collect();
        let first: Vec<f64> = flown.iter().filter_map(|f| f.first_estimate_s).collect();
        println!(
            "| {} | {}/{} | {} | {} |",
            row.label,
            docked.len(),
            flights.len(),
            median_and_worst(&first, 1, " s"),
            median_and_worst(&docked, 1, " s"),
        );
    }
    Ok(())
}
