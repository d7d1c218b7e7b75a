//! The estimator comparison table: paper law, survey baseline and robust estimator on the same
//! seeds, 20 Monte-Carlo runs per cell. Prints a Markdown table; asserts nothing.
//!
//! Then the range-bias table: each kind on the realistic configs with a constant range bias
//! b ∈ {0, 0.05, 0.1, 0.2} m (`sim.range_bias_m`), and the robust estimator estimating b online
//! (`estimator.range_bias_std_m = 0.2`), with how much the acquisition circle alone tells about b.
//!
//! `cargo bench --bench estimators` (a few minutes on two cores).

use std::path::Path;

use rangedock::mission::Mission;
use rangedock::sim::monte_carlo::{Spread, Summary, run_many};

/// Runs per cell: 20 as the table asks; `RANGEDOCK_BENCH_RUNS=60` for tighter tails.
fn runs() -> usize {
    std::env::var("RANGEDOCK_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}
const KINDS: [&str; 3] = ["paper", "survey", "robust"];

fn summary(config: &str, kind: &str, extra: &[&str]) -> Summary {
    let mission = mission(config, kind, extra);
    let world = mission
        .sim
        .unwrap_or_else(|| panic!("{config} has no [sim]"));
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    run_many(&mission, &world, runs(), threads, &|_| {}).unwrap_or_else(|e| panic!("{config}: {e}"))
}

fn show(x: Option<f64>, digits: usize) -> String {
    x.map_or("never".to_owned(), |v| format!("{v:.digits$}"))
}

fn mission(config: &str, kind: &str, extra: &[&str]) -> Mission {
    let path = format!("{}/config/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut overrides = vec![format!("estimator.kind={kind}")];
    overrides.extend(extra.iter().map(|s| s.to_string()));
    Mission::load_with_overrides(Path::new(&path), &overrides)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The biases of the table (m).
const BIASES: [f64; 4] = [0.0, 0.05, 0.1, 0.2];
/// Prior std of b for the online estimate (m): the public data set's biases lie within it.
const BIAS_PRIOR_STD: &str = "estimator.range_bias_std_m=0.2";

fn print_bias_table() {
    println!(
        "\n| config | b (m) | paper law | survey | robust | robust, b online | b̂ ± std (median) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for config in ["realistic-2d", "realistic-3d"] {
        for b in BIASES {
            let bias = format!("sim.range_bias_m={b}");
            let mut cells: Vec<String> = KINDS
                .iter()
                .map(|k| rms(&summary(config, k, &[bias.as_str()])))
                .collect();
            let online = summary(config, "robust", &[bias.as_str(), BIAS_PRIOR_STD]);
            cells.push(rms(&online));
            let estimates = Spread::of(online.runs.iter().map(|r| r.range_bias.map(|e| e.0)));
            let stds = Spread::of(online.runs.iter().map(|r| r.range_bias.map(|e| e.1)));
            cells.push(format!(
                "{} ± {}",
                show(estimates.median, 3),
                show(stds.median, 3)
            ));
            println!("| {config} | {b:.2} | {} |", cells.join(" | "));
        }
    }
    println!("\nRMS error last 60 s (m), median / p90; the same seeds in every cell.");
}

/// What the geometry tells about b: the filter's std of b when the acquisition fit is trusted
/// (the circle's curvature plus the 0.2 m prior), after the approach, and at the end; and the
/// information the circle alone carries, 1/σ² − 1/σ_prior², as an equivalent std.
fn print_bias_observability() {
    use rangedock::sim::run;
    println!(
        "\n| config, b = 0.1 m | σ_b at trust | circle alone (no prior) | σ_b at 40 s | σ_b at end | b̂ at end |"
    );
    println!("|---|---|---|---|---|---|");
    for config in ["realistic-2d", "realistic-3d"] {
        let m = mission(config, "robust", &["sim.range_bias_m=0.1", BIAS_PRIOR_STD]);
        let world = m.sim.unwrap_or_else(|| panic!("{config} has no [sim]"));
        let mut rows: [Vec<f64>; 5] = Default::default();
        for seed in 1..=runs() as u64 {
            let outcome = run(&m, &rangedock::mission::SimWorld { seed, ..world })
                .unwrap_or_else(|e| panic!("{config}: {e}"));
            let stds: Vec<(f64, f64, f64)> = outcome
                .trajectory
                .iter()
                .filter_map(|p| {
                    let o = p.output?;
                    Some((p.t_s, o.range_bias_m?, o.range_bias_std_m?))
                })
                .collect();
            let Some(first) = stds.first() else { continue };
            let at_40 = stds.iter().find(|s| s.0 >= 40.0).unwrap_or(first);
            let last = stds.last().unwrap_or(first);
            let data_information = (first.2.powi(-2) - 0.2f64.powi(-2)).max(1e-12);
            rows[0].push(first.2);
            rows[1].push(data_information.powf(-0.5));
            rows[2].push(at_40.2);
            rows[3].push(last.2);
            rows[4].push(last.1);
        }
        let cells: Vec<String> = rows
            .iter()
            .map(|v| {
                let s = Spread::of(v.iter().map(|x| Some(*x)));
                format!("{} m", show(s.median, 3))
            })
            .collect();
        println!("| {config} | {} |", cells.join(" | "));
    }
    println!("\nMedians over the seeds; σ_b is the filter's own std of b.");
}

fn rms(s: &Summary) -> String {
    let spread = Spread::of(s.runs.iter().map(|r| Some(r.rms_error_last_60s_m)));
    format!("{} / {}", show(spread.median, 3), show(spread.p90, 3))
}

fn settle_ratio(s: &Summary, threshold_0_1: bool) -> String {
    let spread = Spread::of(s.runs.iter().map(|r| {
        let t = if threshold_0_1 {
            r.settle_time_0_1m_s
        } else {
            r.settle_time_0_5m_s
        };
        t.map(|t| t / r.lower_bound_s)
    }));
    spread
        .median
        .map_or("never".to_owned(), |v| format!("{v:.2}×"))
}

/// The floor the position-estimate model forces on any estimator that holds the vehicle at the
/// docking point (docs/robust-estimator.md): an oracle knows θ exactly on arrival at 20 s and
/// sees the radial direction perfectly afterwards; the tangential random-walk drift
/// (5 mm/√s, n − 1 axes) and, optionally, the Gauss–Markov error (3 cm, τ = 2 s, n axes) remain.
fn drift_floor(n: usize, with_markov: bool, seed: u64) -> f64 {
    use rangedock::sim::rng::SimRng;
    let mut rng = SimRng::seed_from(seed);
    let (dt, duration, arrival) = (0.1, 600.0, 20.0);
    let decay = f64::exp(-dt / 2.0);
    let markov_innovation = 0.03 * (1.0 - decay * decay).sqrt();
    let mut drift = vec![0.0; n - 1];
    let mut markov: Vec<f64> = (0..n).map(|_| rng.normal(0.03)).collect();
    let (mut sum, mut count) = (0.0, 0usize);
    let steps = (duration / dt) as usize;
    for k in 1..=steps {
        let t = k as f64 * dt;
        if t > arrival {
            drift
                .iter_mut()
                .for_each(|d| *d += rng.normal(0.005 * dt.sqrt()));
        }
        markov
            .iter_mut()
            .for_each(|m| *m = *m * decay + rng.normal(markov_innovation));
        if t >= duration - 60.0 {
            let mut e2: f64 = drift.iter().map(|d| d * d).sum();
            if with_markov {
                e2 += markov.iter().map(|m| m * m).sum::<f64>();
            }
            sum += e2;
            count += 1;
        }
    }
    (sum / count as f64).sqrt()
}

fn print_floor() {
    println!("\n| floor (oracle, 400 seeds) | median | p90 |\n|---|---|---|");
    for n in [2, 3] {
        for with_markov in [false, true] {
            let spread = Spread::of((0..400).map(|s| Some(drift_floor(n, with_markov, s))));
            println!(
                "| {n}-D, drift{} | {} m | {} m |",
                if with_markov {
                    " + Gauss–Markov"
                } else {
                    " alone"
                },
                show(spread.median, 3),
                show(spread.p90, 3)
            );
        }
    }
}

fn main() {
    let start = std::time::Instant::now();
    // `RANGEDOCK_BENCH_ONLY=bias`: the range-bias tables alone.
    if std::env::var("RANGEDOCK_BENCH_ONLY").as_deref() == Ok("bias") {
        print_bias_table();
        print_bias_observability();
        println!(
            "\n{} runs per cell, seeds 1–{}; {:.1} s wall",
            runs(),
            runs(),
            start.elapsed().as_secs_f64()
        );
        return;
    }
    print_floor();
    println!();
    println!("| case | what | paper law | survey | robust |");
    println!("|---|---|---|---|---|");
    for config in ["paper-2d", "paper-3d"] {
        let cells: Vec<String> = KINDS
            .iter()
            .map(|k| settle_ratio(&summary(config, k, &["sim.duration_s=3000"]), true))
            .collect();
        println!(
            "| {config} noise-free | settle < 0.1 m ÷ lower bound | {} |",
            cells.join(" | ")
        );
    }
    let cases: [(&str, &str, &[&str]); 4] = [
        ("realistic-2d", "realistic-2d", &[]),
        ("realistic-3d", "realistic-3d", &[]),
        (
            "realistic-2d with 10 % outliers",
            "realistic-2d",
            &["sim.outlier_probability=0.1"],
        ),
        (
            "realistic-2d at T = 0.02 s",
            "realistic-2d",
            &["mission.period_s=0.02"],
        ),
    ];
    for (label, config, extra) in cases {
        let summaries: Vec<Summary> = KINDS.iter().map(|k| summary(config, k, extra)).collect();
        let cells: Vec<String> = summaries.iter().map(rms).collect();
        println!(
            "| {label} | RMS error last 60 s (m), median / p90 | {} |",
            cells.join(" | ")
        );
        if config == "realistic-2d" && extra.is_empty() {
            let cells: Vec<String> = summaries.iter().map(|s| settle_ratio(s, false)).collect();
            println!(
                "| {label} | settle < 0.5 m ÷ lower bound, median | {} |",
                cells.join(" | ")
            );
            let cells: Vec<String> = summaries
                .iter()
                .map(|s| format!("{:.2}", s.converged_fraction()))
                .collect();
            println!(
                "| {label} | fraction within 0.5 m at the end | {} |",
                cells.join(" | ")
            );
        }
    }
    print_bias_table();
    print_bias_observability();
    println!(
        "\n{} runs per cell, seeds 1–{}, 600 s each (3000 s noise-free); {:.1} s wall",
        runs(),
        runs(),
        start.elapsed().as_secs_f64()
    );
}
