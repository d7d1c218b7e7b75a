//! `rangedock simulate`: the closed loop offline, once or over many seeds, for docking and
//! formation missions.

use std::path::PathBuf;

use rangedock::formation::mission::{FormationMission, FormationWorld};
use rangedock::formation::sim::FormationSimError;
use rangedock::mission::{Mission, SimWorld};
use rangedock::report::formation::{FormationFile, run_many};
use rangedock::{report, sim};

use super::check::refuse_formation_overrides;
use super::mission_file::MissionFile;
use super::{Error, Outcome};

/// The flags of `rangedock simulate`.
#[derive(clap::Args)]
pub struct SimulateArgs {
    #[arg(long)]
    pub config: PathBuf,
    /// Overrides sim.seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Overrides sim.duration_s.
    #[arg(long, allow_negative_numbers = true)]
    pub duration_s: Option<f64>,
    /// Overrides sim.range_noise_std_m.
    #[arg(long, allow_negative_numbers = true)]
    pub range_noise_std_m: Option<f64>,
    /// Overrides sim.odometry_noise_std_m.
    #[arg(long, allow_negative_numbers = true)]
    pub odometry_noise_std_m: Option<f64>,
    /// Print one JSON object with the run's summary.
    #[arg(long)]
    pub json: bool,
    /// Write the trajectory (k, t, p, q̂, ū, ξ, d) as CSV.
    #[arg(long, value_name = "PATH")]
    pub csv: Option<PathBuf>,
    /// Draw landmark, target and path as SVG.
    #[arg(long, value_name = "PATH.svg")]
    pub plot: Option<PathBuf>,
    /// Override a mission key before validation, e.g. `--set estimator.kind=paper` or
    /// `--set sim.outlier_probability=0.1` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Monte-Carlo: run N seeds (seed, seed+1, …) in parallel and report median/p90/max.
    #[arg(long)]
    pub runs: Option<usize>,
    /// Show a progress bar on stderr during Monte-Carlo runs.
    #[arg(long)]
    pub progress: bool,
}

impl SimulateArgs {
    /// The world with the flags that override it applied, checked as a whole.
    fn apply(&self, world: &mut SimWorld) -> Result<(), Error> {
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
        world
            .validate()
            .map_err(|e| Error::Invalid(format!("{e} (from a command-line flag)")))
    }

    /// The value of `--runs`, which must be at least 1.
    fn runs(&self) -> Result<Option<usize>, Error> {
        match self.runs {
            Some(0) => Err(Error::invalid("--runs must be ≥ 1")),
            runs => Ok(runs),
        }
    }
}

/// `rangedock simulate --config PATH …`.
pub fn simulate(args: SimulateArgs) -> Result<Outcome, Error> {
    let (path, overrides) = (args.config.as_path(), args.overrides.as_slice());
    let file = MissionFile::read(path);
    if let Some(formation) = file.formation() {
        return simulate_formation(&formation, overrides, &args);
    }
    let mission = file.docking(overrides)?;
    let Some(mut world) = mission.sim else {
        return Err(Error::Invalid(format!(
            "{}: {}",
            path.display(),
            sim::SimError::NoWorld
        )));
    };
    args.apply(&mut world)?;
    if let Some(runs) = args.runs()? {
        return monte_carlo(&mission, &world, runs, args.json, args.progress);
    }
    let outcome = sim::run(&mission, &world).map_err(Error::runtime)?;
    let dimension = mission.dimension();
    if let Some(csv) = &args.csv {
        report::write_csv(&outcome, dimension, csv).map_err(Error::runtime)?;
    }
    if let Some(plot) = &args.plot {
        report::write_plot(&outcome, dimension, plot).map_err(Error::runtime)?;
    }
    if args.json {
        println!("{}", report::summary_json(&outcome));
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
    Ok(Outcome::Done)
}

/// The threads Monte-Carlo runs use.
fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn monte_carlo(
    mission: &Mission,
    world: &SimWorld,
    runs: usize,
    json: bool,
    progress: bool,
) -> Result<Outcome, Error> {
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
    let summary = sim::monte_carlo::run_many(mission, world, runs, threads(), &show)
        .map_err(Error::runtime)?;
    let value = summary.to_json();
    if json {
        println!("{value}");
    } else {
        let text = serde_json::to_string_pretty(&value).map_err(Error::runtime)?;
        println!("{text}");
    }
    Ok(Outcome::Done)
}

/// `rangedock simulate` on a formation mission.
fn simulate_formation(
    file: &FormationFile,
    overrides: &[String],
    args: &SimulateArgs,
) -> Result<Outcome, Error> {
    refuse_formation_overrides(overrides)?;
    if args.csv.is_some() {
        return Err(Error::invalid(
            "--csv is not supported for formation missions; use --json or --plot",
        ));
    }
    let mission = file.mission().map_err(Error::invalid)?;
    let world = formation_world(file, &mission, args)?;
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
    if let Some(runs) = args.runs()? {
        let show = |done: usize| {
            if args.progress {
                eprint!("\r{done}/{runs}");
                if done == runs {
                    eprintln!();
                }
            }
        };
        let summary = run_many(&mission, &world, runs, threads(), &show).map_err(Error::runtime)?;
        print(summary.to_json());
        return Ok(Outcome::Done);
    }
    let outcome = rangedock::formation::sim::run(&mission, &world).map_err(Error::runtime)?;
    if let Some(plot) = &args.plot {
        rangedock::report::formation::render_svg(&outcome, mission.dimension)
            .map_err(|message| format!("drawing {}: {message}", plot.display()))
            .and_then(|svg| {
                std::fs::write(plot, svg).map_err(|e| format!("writing {}: {e}", plot.display()))
            })
            .map_err(Error::Runtime)?;
    }
    print(rangedock::formation::summary::summary_json(&outcome));
    Ok(Outcome::Done)
}

/// The formation's world with the flags that override it applied, checked as a whole.
fn formation_world(
    file: &FormationFile,
    mission: &FormationMission,
    args: &SimulateArgs,
) -> Result<FormationWorld, Error> {
    let Some(mut world) = mission.sim.clone() else {
        return Err(Error::Invalid(format!(
            "{}: {}",
            file.path.display(),
            FormationSimError::NoWorld
        )));
    };
    if let Some(d) = args.duration_s
        && !(d.is_finite() && d > 0.0)
    {
        return Err(Error::Invalid(format!(
            "--duration-s {d}: must be finite and > 0"
        )));
    }
    args.apply(&mut world.world)?;
    Ok(world)
}
