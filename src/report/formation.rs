//! `rangedock check` and `rangedock simulate` on formation missions: reading the file, printing
//! what [`crate::formation::summary`] says, Monte-Carlo runs on threads, writing the plot. The
//! I/O half of [`crate::formation`], which stays pure.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::formation::mission::{FormationMission, FormationWorld};
use crate::formation::sim::{self, FormationSimError, WorstMetrics};
use crate::formation::summary::{FormationSummary, check_report, summary_json};
use crate::mission::MissionError;

/// Exit codes, as `rangedock`'s: 1 runtime failure, 2 invalid mission or usage.
const EXIT_RUNTIME: u8 = 1;
const EXIT_INVALID: u8 = 2;

/// A formation mission file as read from disk.
#[derive(Debug, Clone)]
pub struct FormationFile {
    pub path: PathBuf,
    pub text: String,
}

impl FormationFile {
    /// The file at `path` if it is a formation mission (`[mission] mode = "formation"`);
    /// `None` otherwise, also when it cannot be read (the docking loader reports that).
    pub fn read_if_formation(path: &Path) -> Option<Self> {
        let text = std::fs::read_to_string(path).ok()?;
        crate::formation::mission::is_formation(&text).then(|| Self {
            path: path.to_owned(),
            text,
        })
    }

    /// Validates the mission; load errors name the file.
    pub fn mission(&self) -> Result<FormationMission, MissionError> {
        crate::mission::check_mission_file_mode(&self.path)?;
        FormationMission::from_toml_str(&self.text).map_err(|e| match e {
            MissionError::Load { message, .. } => MissionError::Load {
                path: self.path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    fn mission_or_exit(&self) -> Result<FormationMission, ExitCode> {
        self.mission().map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_INVALID)
        })
    }
}

/// `--set` is not implemented for formation missions: refuse it rather than ignore it.
fn refuse_overrides(overrides: &[String]) -> Result<(), ExitCode> {
    match overrides.first() {
        None => Ok(()),
        Some(first) => {
            eprintln!(
                "error: --set {first}: overrides are not supported for formation missions; edit the file"
            );
            Err(ExitCode::from(EXIT_INVALID))
        }
    }
}

/// `rangedock check` on a formation mission.
pub fn check(file: &FormationFile, overrides: &[String]) -> ExitCode {
    if let Err(code) = refuse_overrides(overrides) {
        return code;
    }
    let mission = match file.mission_or_exit() {
        Ok(m) => m,
        Err(code) => return code,
    };
    println!("formation mission OK: {}", file.path.display());
    for line in check_report(&mission) {
        println!("{line}");
    }
    ExitCode::SUCCESS
}

/// The `rangedock simulate` flags a formation run uses.
#[derive(Debug, Clone, Default)]
pub struct SimulateArgs {
    pub seed: Option<u64>,
    pub duration_s: Option<f64>,
    pub range_noise_std_m: Option<f64>,
    pub odometry_noise_std_m: Option<f64>,
    pub json: bool,
    /// Not supported for formations (refused).
    pub csv: Option<PathBuf>,
    pub plot: Option<PathBuf>,
    pub runs: Option<usize>,
    pub progress: bool,
}

/// Runs seeds `world.seed`, `world.seed + 1`, … on `threads` threads.
pub fn run_many(
    mission: &FormationMission,
    world: &FormationWorld,
    runs: usize,
    threads: usize,
    on_done: &(dyn Fn(usize) + Sync),
) -> Result<FormationSummary, FormationSimError> {
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let results: Mutex<Vec<Result<(u64, WorstMetrics), FormationSimError>>> =
        Mutex::new(Vec::with_capacity(runs));
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, runs.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= runs {
                        break;
                    }
                    let mut w = world.clone();
                    w.world.seed = world.world.seed.wrapping_add(i as u64);
                    let r = sim::run(mission, &w).map(|o| (o.seed, o.worst()));
                    if let Ok(mut all) = results.lock() {
                        all.push(r);
                    }
                    on_done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    let mut collected = results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
    collected.sort_by_key(|(seed, _)| *seed);
    Ok(FormationSummary {
        seeds: collected.iter().map(|(s, _)| *s).collect(),
        worst: collected.into_iter().map(|(_, w)| w).collect(),
    })
}

/// `rangedock simulate` on a formation mission.
pub fn simulate(file: &FormationFile, overrides: &[String], args: &SimulateArgs) -> ExitCode {
    if let Err(code) = refuse_overrides(overrides) {
        return code;
    }
    if args.csv.is_some() {
        eprintln!("error: --csv is not supported for formation missions; use --json or --plot");
        return ExitCode::from(EXIT_INVALID);
    }
    let mission = match file.mission_or_exit() {
        Ok(m) => m,
        Err(code) => return code,
    };
    let Some(mut world) = mission.sim.clone() else {
        eprintln!(
            "error: {}: {}",
            file.path.display(),
            FormationSimError::NoWorld
        );
        return ExitCode::from(EXIT_INVALID);
    };
    if let Some(seed) = args.seed {
        world.world.seed = seed;
    }
    if let Some(d) = args.duration_s {
        if !(d.is_finite() && d > 0.0) {
            eprintln!("error: --duration-s {d}: must be finite and > 0");
            return ExitCode::from(EXIT_INVALID);
        }
        world.world.duration_s = d;
    }
    if let Some(s) = args.range_noise_std_m {
        world.world.range_noise_std_m = s;
    }
    if let Some(s) = args.odometry_noise_std_m {
        world.world.odometry_noise_std_m = s;
    }
    if let Err(e) = world.world.validate() {
        eprintln!("error: {e} (from a command-line flag)");
        return ExitCode::from(EXIT_INVALID);
    }
    let print = |value: serde_json::Value| {
        if args.json {
            println!("{value}");
        } else {
            println!(
                "{}",
                serde_json::to_string_pretty(&value).unwrap_or_default()
            );
        }
    };
    if let Some(runs) = args.runs {
        if runs == 0 {
            eprintln!("error: --runs must be ≥ 1");
            return ExitCode::from(EXIT_INVALID);
        }
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let show = |done: usize| {
            if args.progress {
                eprint!("\r{done}/{runs}");
                if done == runs {
                    eprintln!();
                }
            }
        };
        return match run_many(&mission, &world, runs, threads, &show) {
            Ok(summary) => {
                print(summary.to_json());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(EXIT_RUNTIME)
            }
        };
    }
    let outcome = match sim::run(&mission, &world) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    };
    if let Some(plot) = &args.plot {
        let written = crate::formation::plot::render_svg(&outcome, mission.dimension)
            .map_err(|message| format!("drawing {}: {message}", plot.display()))
            .and_then(|svg| {
                std::fs::write(plot, svg).map_err(|e| format!("writing {}: {e}", plot.display()))
            });
        if let Err(e) = written {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_RUNTIME);
        }
    }
    print(summary_json(&outcome));
    ExitCode::SUCCESS
}
