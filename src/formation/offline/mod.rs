//! Offline tooling for formation missions, behind `rangedock check` and `rangedock simulate`:
//! reading the file, the check report, JSON summaries, Monte-Carlo runs and the plot. This is
//! the only part of `src/formation/` that does I/O; the core above it stays pure.

pub mod plot;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::mission::{FormationMission, FormationWorld};
use super::sim::{self, AgentMetrics, FormationSimError, WorstMetrics};
use crate::mission::MissionError;
use crate::sim::monte_carlo::Spread;

/// Exit codes, as `rangedock`'s: 1 runtime failure, 2 invalid mission or usage.
const EXIT_RUNTIME: u8 = 1;
const EXIT_INVALID: u8 = 2;

/// Whether the file at `path` is a formation mission (unreadable files are not: the caller's
/// own loader reports them).
pub fn is_formation_file(path: &Path) -> bool {
    std::fs::read_to_string(path).is_ok_and(|t| super::mission::is_formation(&t))
}

/// Reads and validates a formation mission file.
pub fn load(path: &Path) -> Result<FormationMission, MissionError> {
    let label = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| MissionError::Load {
        path: label.clone(),
        message: e.to_string(),
    })?;
    FormationMission::from_toml_str(&text).map_err(|e| match e {
        MissionError::Load { message, .. } => MissionError::Load {
            path: label,
            message,
        },
        other => other,
    })
}

fn load_or_exit(path: &Path) -> Result<FormationMission, ExitCode> {
    load(path).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(EXIT_INVALID)
    })
}

fn fmt_vec(v: &crate::geometry::Ned, n: usize) -> String {
    let parts: Vec<String> = v.as_slice()[..n]
        .iter()
        .map(|x| format!("{x:.4}"))
        .collect();
    format!("[{}]", parts.join(", "))
}

/// The lines `rangedock check` prints for a formation mission.
pub fn check_report(mission: &FormationMission) -> Vec<String> {
    let g = mission.gains();
    let n = mission.dimension.n();
    let mut lines = vec![format!(
        "  n = {n}, T = {} s, U = {} m/s, {} agents, estimator {:?}",
        g.period_s,
        g.max_speed_m_s,
        mission.agents.len(),
        mission.estimator
    )];
    lines.push(format!(
        "  (25) γ(2TU)² = {:.6} < 2",
        g.gamma * (2.0 * g.period_s * g.max_speed_m_s).powi(2)
    ));
    lines.push(format!(
        "  (15) C = {} < β = {} < 1/T = {}",
        g.c,
        g.beta,
        g.inverse_period()
    ));
    let mut layers = vec!["𝒱_0 = {0 (landmark)}".to_owned()];
    for (l, layer) in mission.graph.layers().iter().enumerate() {
        let ids: Vec<String> = layer.iter().map(|id| id.to_string()).collect();
        layers.push(format!("𝒱_{} = {{{}}}", l + 1, ids.join(", ")));
    }
    lines.push(format!("  layers (Assumption II.3): {}", layers.join(", ")));
    for (i, a) in mission.agents.iter().enumerate() {
        let neighbors: Vec<String> = a
            .neighbors
            .iter()
            .map(|nb| format!("{} (a = {}, n̄ = {})", nb.id, nb.weight, nb.triggers))
            .collect();
        let sum: f64 = a.neighbors.iter().map(|nb| nb.weight).sum();
        let bound = mission
            .lower_bound_s(i)
            .map_or(String::new(), |b| format!(", lower bound {b:.3} s"));
        lines.push(format!(
            "  agent {}: layer {}, x* = {}, a = {}, neighbours {}, (5) Σa = {sum} < 1{bound}",
            a.id,
            mission.graph.layer_of(i),
            fmt_vec(&a.offset_m, n),
            a.excitation.period_steps,
            neighbors.join(", ")
        ));
    }
    if let Some(sim) = &mission.sim {
        lines.push(format!(
            "  sim: p* = {}, message delay {} s, loss {}, {} s simulated",
            fmt_vec(&sim.world.landmark_m, n),
            sim.message_delay_s,
            sim.message_loss_probability,
            sim.world.duration_s
        ));
    }
    for w in &mission.warnings {
        lines.push(format!("  warning: {w}"));
    }
    lines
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
pub fn check(path: &Path, overrides: &[String]) -> ExitCode {
    if let Err(code) = refuse_overrides(overrides) {
        return code;
    }
    let mission = match load_or_exit(path) {
        Ok(m) => m,
        Err(code) => return code,
    };
    println!("formation mission OK: {}", path.display());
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

fn metrics_json(m: &AgentMetrics) -> serde_json::Value {
    serde_json::json!({
        "id": m.id.0,
        "final_error_m": m.final_error_m,
        "settle_time_0_5m_s": m.settle_time_0_5m_s,
        "settle_time_0_1m_s": m.settle_time_0_1m_s,
        "lower_bound_s": m.lower_bound_s,
        "rms_error_last_60s_m": m.rms_error_last_60s_m,
    })
}

fn worst_json(w: &WorstMetrics) -> serde_json::Value {
    serde_json::json!({
        "final_error_m": w.final_error_m,
        "settle_time_0_5m_s": w.settle_time_0_5m_s,
        "settle_time_0_1m_s": w.settle_time_0_1m_s,
        "lower_bound_s": w.lower_bound_s,
        "rms_error_last_60s_m": w.rms_error_last_60s_m,
        "settle_time_0_1m_s_over_lower_bound": w.settle_ratio_0_1m,
    })
}

/// The JSON summary of one run: `agents: [{id, …}]` and `worst: {…}`.
pub fn summary_json(outcome: &sim::FormationOutcome) -> serde_json::Value {
    let metrics = outcome.metrics();
    serde_json::json!({
        "agents": metrics.iter().map(metrics_json).collect::<Vec<_>>(),
        "worst": worst_json(&WorstMetrics::of(&metrics)),
        "seed": outcome.seed,
        "duration_s": outcome.agents.first().map(|a| a.errors_m.len() as f64 * outcome.period_s),
        "held_steps": outcome.agents.iter().map(|a| a.held_steps).collect::<Vec<_>>(),
    })
}

/// The worst agent's figures over N runs.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationSummary {
    pub seeds: Vec<u64>,
    pub worst: Vec<WorstMetrics>,
}

impl FormationSummary {
    pub fn spread(&self, f: fn(&WorstMetrics) -> Option<f64>) -> Spread {
        Spread::of(self.worst.iter().map(f))
    }

    pub fn to_json(&self) -> serde_json::Value {
        let s = |f: fn(&WorstMetrics) -> Option<f64>| self.spread(f).to_json();
        serde_json::json!({
            "runs": self.worst.len(),
            "worst": {
                "final_error_m": s(|w| Some(w.final_error_m)),
                "settle_time_0_5m_s": s(|w| w.settle_time_0_5m_s),
                "settle_time_0_1m_s": s(|w| w.settle_time_0_1m_s),
                "settle_time_0_1m_s_over_lower_bound": s(|w| w.settle_ratio_0_1m),
                "rms_error_last_60s_m": s(|w| Some(w.rms_error_last_60s_m)),
                "lower_bound_s": self.worst.first().map(|w| w.lower_bound_s),
            },
            "seeds": self.seeds,
        })
    }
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
pub fn simulate(path: &Path, overrides: &[String], args: &SimulateArgs) -> ExitCode {
    if let Err(code) = refuse_overrides(overrides) {
        return code;
    }
    if args.csv.is_some() {
        eprintln!("error: --csv is not supported for formation missions; use --json or --plot");
        return ExitCode::from(EXIT_INVALID);
    }
    let mission = match load_or_exit(path) {
        Ok(m) => m,
        Err(code) => return code,
    };
    let Some(mut world) = mission.sim.clone() else {
        eprintln!("error: {}: {}", path.display(), FormationSimError::NoWorld);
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
    if let Some(plot) = &args.plot
        && let Err(e) = plot::write_plot(&outcome, mission.dimension, plot)
    {
        eprintln!("error: {e}");
        return ExitCode::from(EXIT_RUNTIME);
    }
    print(summary_json(&outcome));
    ExitCode::SUCCESS
}
