//! The formation table of issue #9: the paper's law and the robust kind on the four shipped
//! formation missions, 20 Monte-Carlo runs per cell (the worst agent's figures per run, then
//! median / p90 over runs), against the targets. Prints a Markdown table and the cost
//! of one agent step; asserts nothing.
//!
//! `cargo bench --bench formation` (`RANGEDOCK_BENCH_RUNS=60` for tighter tails).

use std::path::Path;
use std::time::Instant;

use rangedock::formation::mission::FormationMission;
use rangedock::formation::summary::FormationSummary;
use rangedock::report::formation::run_many;
use rangedock::sim::monte_carlo::Spread;
use rangedock::sim::rng::SimRng;

fn runs() -> usize {
    std::env::var("RANGEDOCK_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}

fn mission(config: &str, kind: &str) -> FormationMission {
    let path = format!("{}/config/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    let text = match std::fs::read_to_string(Path::new(&path)) {
        Ok(t) => t,
        Err(e) => panic!("{path}: {e}"),
    };
    // One file flies either kind: swap the kind line.
    let text = text
        .replacen("kind = \"paper\"", &format!("kind = \"{kind}\""), 1)
        .replacen("kind = \"robust\"", &format!("kind = \"{kind}\""), 1);
    match FormationMission::from_toml_str(&text) {
        Ok(m) => m,
        Err(e) => panic!("{path}: {e}"),
    }
}

fn summary(config: &str, kind: &str) -> (FormationSummary, f64) {
    let m = mission(config, kind);
    let world = m
        .sim
        .clone()
        .unwrap_or_else(|| panic!("{config} has no [sim]"));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let start = Instant::now();
    let s = match run_many(&m, &world, runs(), threads, &|_| {}) {
        Ok(s) => s,
        Err(e) => panic!("{config}: {e}"),
    };
    let agent_steps =
        runs() as f64 * m.agents.len() as f64 * world.world.duration_s / m.gains().period_s;
    (
        s,
        start.elapsed().as_secs_f64() * threads as f64 / agent_steps,
    )
}

fn show(x: Option<f64>, digits: usize) -> String {
    x.map_or("never".to_owned(), |v| format!("{v:.digits$}"))
}

fn pair(s: &Spread, digits: usize, unit: &str) -> String {
    format!("{} / {}{unit}", show(s.median, digits), show(s.p90, digits))
}

/// An oracle's floor for one agent (m, RMS over the last 60 s of 600 s): it knows its target
/// exactly on arrival at 20 s and keeps the ranged direction exact afterwards, so only its
/// position estimate's error remains: the random-walk drift (5 mm/√s) across the n − 1
/// unobserved axes and the Gauss–Markov error (3 cm, τ = 2 s) on all n. The docking table's
/// floor, per agent; a follower also inherits its leaders' errors, so the worst of N such
/// independent agents is a lower bound for the formation's worst agent.
fn agent_floor_m(n: usize, rng: &mut SimRng) -> f64 {
    let (dt, duration, arrival, tau, markov_std) = (0.1, 600.0, 20.0, 2.0, 0.03);
    let decay = f64::exp(-dt / tau);
    let innovation = markov_std * (1.0 - decay * decay).sqrt();
    let mut drift = vec![0.0; n - 1];
    let mut markov: Vec<f64> = (0..n).map(|_| rng.normal(markov_std)).collect();
    let (mut sum, mut count) = (0.0, 0usize);
    for k in 1..=(duration / dt) as usize {
        let t = k as f64 * dt;
        if t > arrival {
            for d in &mut drift {
                *d += rng.normal(0.005 * dt.sqrt());
            }
        }
        for m in &mut markov {
            *m = *m * decay + rng.normal(innovation);
        }
        if t >= duration - 60.0 {
            sum += drift.iter().chain(&markov).map(|e| e * e).sum::<f64>();
            count += 1;
        }
    }
    (sum / count as f64).sqrt()
}

fn worst_agent_floor(n: usize, agents: usize, runs: usize) -> Spread {
    Spread::of((0..runs as u64).map(|seed| {
        let mut rng = SimRng::seed_from(seed);
        Some(
            (0..agents)
                .map(|_| agent_floor_m(n, &mut rng))
                .fold(0.0, f64::max),
        )
    }))
}

fn main() {
    println!(
        "formation table, {} runs per cell (worst agent per run; median / p90 over runs)\n",
        runs()
    );
    println!("| case | what | paper | robust | target (robust) |");
    println!("|---|---|---|---|---|");
    let mut costs = Vec::new();
    for (config, target) in [
        ("paper-formation-2d", "≤ 2×"),
        ("paper-formation-3d", "≤ 2×"),
    ] {
        let (paper, _) = summary(config, "paper");
        let (robust, cost) = summary(config, "robust");
        costs.push((config, cost));
        let ratio = |s: &FormationSummary| pair(&s.spread(|w| w.settle_ratio_0_1m), 2, "×");
        println!(
            "| {config}, noise-free | worst settle < 0.1 m ÷ its lower bound | {} | {} | {target} |",
            ratio(&paper),
            ratio(&robust)
        );
        let final_error =
            |s: &FormationSummary| pair(&s.spread(|w| Some(w.final_error_m)), 3, " m");
        println!(
            "| {config}, noise-free | worst final error at 600 s | {} | {} | — |",
            final_error(&paper),
            final_error(&robust)
        );
    }
    for (config, target) in [
        ("realistic-formation-2d", "≤ 0.15 / 0.25 m"),
        ("realistic-formation-3d", "≤ 0.25 / 0.40 m"),
    ] {
        let (paper, _) = summary(config, "paper");
        let (robust, cost) = summary(config, "robust");
        costs.push((config, cost));
        let rms = |s: &FormationSummary| pair(&s.spread(|w| Some(w.rms_error_last_60s_m)), 3, " m");
        println!(
            "| {config} | worst RMS error last 60 s | {} | {} | {target} |",
            rms(&paper),
            rms(&robust)
        );
        let n = if config.ends_with("2d") { 2 } else { 3 };
        println!(
            "| {config} | floor: worst of 3 oracle agents (400 draws) | — | {} | — |",
            pair(&worst_agent_floor(n, 3, 400), 3, " m")
        );
        let settle = |s: &FormationSummary| pair(&s.spread(|w| w.settle_time_0_5m_s), 1, " s");
        println!(
            "| {config} | worst settle < 0.5 m | {} | {} | — |",
            settle(&paper),
            settle(&robust)
        );
    }
    println!();
    for (config, cost) in costs {
        println!(
            "robust, {config}: {:.1} µs per agent step (closed loop incl. plant and sensors)",
            cost * 1e6
        );
    }
}
