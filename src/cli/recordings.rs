//! The commands on recorded UWB data: `fit-range-model` (the range-error model of one or more
//! recordings) and `estimate` (a docking estimator replayed on a flight recording). Files are
//! read here; the parsing, the fit and the replay are pure library code.

use std::path::{Path, PathBuf};

use rangedock::plant::range_fit::{self, RangeFit};
use rangedock::plant::recording::{self, RangeSeries};
use rangedock::sim::replay::{self, AnchorEstimate, ReplayOutcome, ReplayPoint, ReplaySetup};

use super::{Error, Outcome};

/// The flags of `rangedock fit-range-model`.
#[derive(clap::Args)]
pub struct FitArgs {
    /// Recordings: per-range CSVs (`ranges.csv`) or flight CSVs (`flight-*.csv`), fitted
    /// together (each link of each file is one pair).
    #[arg(required = true, value_name = "FILE.csv")]
    pub files: Vec<PathBuf>,
    /// Print the fit as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The contents of `path`; unreadable is a runtime error.
fn read_text(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|e| Error::runtime(format!("{}: {e}", path.display())))
}

/// Every series of every file, their ids prefixed with the file's name.
fn series_of(files: &[PathBuf]) -> Result<Vec<RangeSeries>, Error> {
    let mut all = Vec::new();
    for path in files {
        let text = read_text(path)?;
        let series = recording::parse_series(&text)
            .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?;
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        all.extend(series.into_iter().map(|s| RangeSeries {
            id: format!("{name}:{}", s.id),
            ..s
        }));
    }
    Ok(all)
}

/// The fit of `files`.
fn fit_files(files: &[PathBuf]) -> Result<RangeFit, Error> {
    range_fit::fit(&series_of(files)?).map_err(Error::invalid)
}

/// `rangedock fit-range-model FILE.csv… [--json]`.
pub fn fit_range_model(args: FitArgs) -> Result<Outcome, Error> {
    let fit = fit_files(&args.files)?;
    if args.json {
        println!("{}", serde_json::to_string(&fit).map_err(Error::runtime)?);
        return Ok(Outcome::Done);
    }
    let m = fit.model;
    let (b, n) = (m.bias, m.noise);
    println!(
        "{} samples in {} series ({} with a distance span for a slope of their own)",
        fit.samples, fit.series, fit.sloped_series
    );
    println!(
        "bias b0 = {:+.4} m (spread {:.4}), b1 = {:+.5} m/m (spread {:.5})",
        b.intercept_m, b.intercept_spread_m, b.slope, b.slope_spread
    );
    println!(
        "noise sigma = {:.4} m, lag-1 rho = {:.3} at dt = {:.4} s",
        n.std_m, n.lag1_correlation, n.fit_interval_s
    );
    for (name, o) in [("short", m.short_bursts), ("long", m.long_bursts)] {
        println!(
            "{name} bursts: start p = {:.5}, mean length {:.2} samples, onset {:.3} m, mean excess {:.3} m",
            o.start_probability, o.mean_length_samples, o.onset_m, o.mean_excess_m
        );
    }
    Ok(Outcome::Done)
}

/// The missions `estimate` takes its law's parameters from without `--config`.
const DEFAULT_MISSION_3D: &str = include_str!("../../config/realistic-3d.toml");
const DEFAULT_MISSION_2D: &str = include_str!("../../config/realistic-2d.toml");

/// Which estimator `estimate` replays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EstimatorArg {
    /// The paper's adaptive estimator (8).
    Paper,
    /// The survey-then-fly baseline.
    Survey,
    /// The engineered robust estimator.
    Robust,
}

impl EstimatorArg {
    fn kind(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Survey => "survey",
            Self::Robust => "robust",
        }
    }
}

/// The flags of `rangedock estimate`.
#[derive(clap::Args)]
pub struct EstimateArgs {
    /// A flight recording (`flight-*.csv`: tag trajectory, anchor, measured and true range).
    #[arg(long, value_name = "FLIGHT.csv")]
    pub recording: PathBuf,
    /// The anchor to estimate, as the recording's `anchor` column spells it.
    #[arg(long, value_name = "ID")]
    pub anchor: String,
    /// The estimator.
    #[arg(long, value_enum, default_value = "robust")]
    pub estimator: EstimatorArg,
    /// The mission whose gains and estimator settings are used (default: realistic-3d, or
    /// realistic-2d with --dimension 2).
    #[arg(long, value_name = "MISSION.toml", conflicts_with = "dimension")]
    pub config: Option<PathBuf>,
    /// 3: estimate the anchor in 3-D; 2: in the horizontal plane, given the anchor's
    /// surveyed height (ranges reduced to horizontal ones). A --config mission sets it instead.
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=3))]
    pub dimension: Option<u8>,
    /// Pass the trajectory through the mission's drifting position estimate, with this seed.
    #[arg(long, value_name = "N")]
    pub drift_seed: Option<u64>,
    /// Print the error every this many seconds of the recording.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub every_s: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The mission `args` names, with its estimator kind set.
fn estimate_mission(args: &EstimateArgs) -> Result<rangedock::mission::Mission, Error> {
    use rangedock::mission::Mission;
    let kind = vec![format!("estimator.kind={}", args.estimator.kind())];
    match &args.config {
        Some(path) => Mission::load_with_overrides(path, &kind),
        None if args.dimension == Some(2) => {
            Mission::from_toml_with_overrides(DEFAULT_MISSION_2D, &kind)
        }
        None => Mission::from_toml_with_overrides(DEFAULT_MISSION_3D, &kind),
    }
    .map_err(Error::invalid)
}

/// The replay `args` asks for.
fn replay_recording(args: &EstimateArgs) -> Result<ReplayOutcome, Error> {
    let mission = estimate_mission(args)?;
    let drift = match args.drift_seed {
        None => None,
        Some(seed) => {
            let world = mission.sim.ok_or_else(|| {
                Error::invalid(
                    "--drift-seed: the mission has no [sim] section to take the drift from",
                )
            })?;
            Some((world.position_error, seed))
        }
    };
    let setup = ReplaySetup {
        anchor: args.anchor.clone(),
        docking: mission.docking,
        estimator: mission.estimator,
        drift,
    };
    let path = &args.recording;
    let rows = recording::parse_flight(&read_text(path)?)
        .map_err(|e| Error::invalid(format!("{}: {e}", path.display())))?;
    replay::replay(&rows, &setup).map_err(|e| Error::invalid(format!("{}: {e}", path.display())))
}

fn vector(v: &rangedock::geometry::Ned) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// `rangedock estimate --recording FLIGHT.csv --anchor ID [--estimator …] [--json]`.
pub fn estimate(args: EstimateArgs) -> Result<Outcome, Error> {
    if !(args.every_s.is_finite() && args.every_s > 0.0) {
        return Err(Error::Invalid(format!(
            "--every-s {}: must be finite and > 0",
            args.every_s
        )));
    }
    let outcome = replay_recording(&args)?;
    let last = outcome
        .last()
        .ok_or_else(|| Error::invalid("the anchor has no ranges"))?;
    if args.json {
        println!("{}", estimate_json(&args, &outcome, &last));
    } else {
        print_estimate(&args, &outcome, &last);
    }
    Ok(Outcome::Done)
}

/// The one JSON object of `estimate --json`.
fn estimate_json(
    args: &EstimateArgs,
    outcome: &ReplayOutcome,
    last: &AnchorEstimate,
) -> serde_json::Value {
    let ls = outcome.least_squares;
    let history: Vec<serde_json::Value> = sampled(outcome, args.every_s)
        .map(|p| {
            serde_json::json!({
                "t_s": p.t_s,
                "anchor_error_m": p.anchor.error_m,
                "anchor_error_horizontal_m": p.anchor.horizontal_error_m,
            })
        })
        .collect();
    serde_json::json!({
        "recording": args.recording.display().to_string(),
        "anchor": args.anchor,
        "estimator": args.estimator.kind(),
        "ranges": outcome.points.len(),
        "period_s": outcome.period_s,
        "anchor_m": vector(&outcome.anchor_m),
        "final_estimate_m": vector(&last.estimate_m),
        "final_anchor_error_m": last.error_m,
        "final_anchor_error_horizontal_m": last.horizontal_error_m,
        "final_landmark_std_m": outcome.points.last().and_then(|p| p.landmark_std_m),
        "ls_estimate_m": vector(&ls.estimate_m),
        "ls_anchor_error_m": ls.error_m,
        "ls_anchor_error_horizontal_m": ls.horizontal_error_m,
        "history": history,
    })
}

/// The text of `estimate`: the error every few seconds, the final one beside least squares.
fn print_estimate(args: &EstimateArgs, outcome: &ReplayOutcome, last: &AnchorEstimate) {
    let a = outcome.anchor_m;
    println!(
        "{} ranges to anchor {} at ({:.3}, {:.3}, {:.3}) m, period {:.3} s, estimator {}",
        outcome.points.len(),
        args.anchor,
        a.x,
        a.y,
        a.z,
        outcome.period_s,
        args.estimator.kind()
    );
    println!("{:>8} {:>10} {:>12}", "t_s", "error_m", "horizontal_m");
    for p in sampled(outcome, args.every_s) {
        println!(
            "{:>8.1} {:>10.3} {:>12.3}",
            p.t_s, p.anchor.error_m, p.anchor.horizontal_error_m
        );
    }
    let ls = outcome.least_squares;
    println!(
        "final: error {:.3} m, horizontal {:.3} m; least squares: {:.3} m, horizontal {:.3} m",
        last.error_m, last.horizontal_error_m, ls.error_m, ls.horizontal_error_m
    );
    let has_estimate = outcome
        .points
        .last()
        .is_some_and(|p| p.landmark_std_m.is_some());
    if args.estimator != EstimatorArg::Paper && !has_estimate {
        println!(
            "no estimate at the end (q̂ = 0: the error is the tag's distance to the anchor); in 3-D a nearly flat path leaves the anchor's height ambiguous, try --dimension 2"
        );
    }
}

/// The first point at or after each multiple of `every_s`, and the last.
fn sampled(outcome: &ReplayOutcome, every_s: f64) -> impl Iterator<Item = &ReplayPoint> {
    let last = outcome.points.len().saturating_sub(1);
    let mut next_s = f64::NEG_INFINITY;
    outcome.points.iter().enumerate().filter_map(move |(i, p)| {
        if p.t_s >= next_s || i == last {
            next_s = (p.t_s / every_s).floor() * every_s + every_s;
            Some(p)
        } else {
            None
        }
    })
}
