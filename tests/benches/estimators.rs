//! The estimator comparison table: paper law, survey baseline and robust estimator on the same
//! seeds, 20 Monte-Carlo runs per cell. Prints a Markdown table; asserts nothing.
//!
//! Then the range-bias table: each kind on the realistic configs with a constant range bias
//! b ∈ {0, 0.05, 0.1, 0.2} m (`sim.range_bias_m`), and the robust estimator estimating b online
//! (`estimator.range_bias_std_m = 0.2`), with how much the acquisition circle alone tells about b.
//!
//! Then the noise-free settle ratio on random geometries (landmark, offset, start; 2-D and 3-D),
//! and the realistic runs against a floor paired seed by seed with the simulated drift.
//!
//! `cargo bench --bench estimators` (a few minutes on two cores). `RANGEDOCK_BENCH_ONLY` takes a
//! comma-separated list of sections: `floor`, `table` (or one row of it: `paper-2d`, `paper-3d`,
//! `realistic-2d`, `realistic-3d`, `outliers`, `t002`), `bias`, `geometry`, `paired`.
//! `RANGEDOCK_BENCH_KINDS=robust` (comma-separated) restricts the table to some kinds.

use std::path::Path;

use rangedock::geometry::{Dimension, Ned};
use rangedock::mission::Mission;
use rangedock::plant::PositionEstimate;
use rangedock::sim::monte_carlo::{Spread, Summary, run_many};
use rangedock::sim::rng::SimRng;

/// Runs per cell: 20 as the table asks; `RANGEDOCK_BENCH_RUNS=60` for tighter tails.
fn runs() -> usize {
    std::env::var("RANGEDOCK_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}
const KINDS: [&str; 3] = ["paper", "survey", "robust"];

/// The kinds the table is run for (`RANGEDOCK_BENCH_KINDS`, default all three).
fn kinds() -> Vec<&'static str> {
    match std::env::var("RANGEDOCK_BENCH_KINDS") {
        Ok(list) => KINDS
            .into_iter()
            .filter(|k| list.split(',').any(|w| w.trim() == *k))
            .collect(),
        Err(_) => KINDS.to_vec(),
    }
}

/// Whether a section (or one of its groups) was asked for; everything runs when
/// `RANGEDOCK_BENCH_ONLY` is unset.
fn selected(names: &[&str]) -> bool {
    match std::env::var("RANGEDOCK_BENCH_ONLY") {
        Ok(list) => list
            .split(',')
            .any(|w| names.iter().any(|n| w.trim() == *n)),
        Err(_) => true,
    }
}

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

/// Geometries per dimension in the random-geometry sweep (`RANGEDOCK_BENCH_GEOMETRIES`).
fn geometries() -> usize {
    std::env::var("RANGEDOCK_BENCH_GEOMETRIES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100)
}

/// One random docking geometry: the landmark p*, the offset x* and the start p₀ (m, NED).
#[derive(Debug, Clone, Copy)]
struct Geometry {
    landmark: Ned,
    offset: Ned,
    start: Ned,
}

fn random_unit(rng: &mut SimRng, dimension: Dimension) -> Ned {
    loop {
        let v = dimension.project(Ned::from_fn(|_, _| rng.normal(1.0)));
        if v.norm() > 1e-3 {
            return v.normalize();
        }
    }
}

/// p* anywhere in a 20 m box (20 m tall in 3-D: anchors above and below the vehicle), ‖x*‖ ∈
/// [2, 15] m in any direction, and the start 2–50 m from the docking point in any direction, at
/// least 1 m from the landmark.
fn random_geometry(rng: &mut SimRng, dimension: Dimension) -> Geometry {
    loop {
        let landmark = dimension.project(Ned::new(
            rng.uniform_in(-10.0, 10.0),
            rng.uniform_in(-10.0, 10.0),
            rng.uniform_in(-10.0, 10.0),
        ));
        let offset = random_unit(rng, dimension) * rng.uniform_in(2.0, 15.0);
        let start = landmark + offset + random_unit(rng, dimension) * rng.uniform_in(2.0, 50.0);
        if (start - landmark).norm() >= 1.0 {
            return Geometry {
                landmark,
                offset,
                start,
            };
        }
    }
}

fn toml_vector(v: &Ned, dimension: Dimension) -> String {
    match dimension {
        Dimension::Two => format!("[{}, {}]", v.x, v.y),
        Dimension::Three => format!("[{}, {}, {}]", v.x, v.y, v.z),
    }
}

/// Lower bound from which a start counts as far in the geometry sweep (s).
const FAR_BOUND_S: f64 = 20.0;

/// Noise-free settle < 0.1 m ÷ lower bound on random geometries: the paper's plant (1) and
/// sensors of `paper-2d`/`paper-3d`, with the landmark, offset and start drawn by
/// [`random_geometry`] from a fixed seed. Prints the worst, p90 and median ratio per dimension
/// and kind, and the worst geometry.
fn print_geometry_sweep() {
    let count = geometries();
    println!(
        "\n| noise-free, random geometry | kind | worst | p90 | median | never settled | worst, lower bound ≥ 20 s (count) | worst geometry (p*, x*, p₀) | worst after a local search from it |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (config, dimension) in [("paper-2d", Dimension::Two), ("paper-3d", Dimension::Three)] {
        let mut rng = SimRng::seed_from(0x5EED_0000 + dimension.n() as u64);
        let cases: Vec<Geometry> = (0..count)
            .map(|_| random_geometry(&mut rng, dimension))
            .collect();
        for kind in kinds().into_iter().filter(|k| *k != "paper") {
            let runs: Vec<(Option<f64>, f64)> = cases
                .iter()
                .map(|g| noise_free_ratio(config, kind, dimension, g))
                .collect();
            let ratios: Vec<Option<f64>> = runs.iter().map(|r| r.0).collect();
            // The far starts alone: the time lost before the first fit is trusted is about the
            // same wherever the start is, so it weighs less against a longer lower bound.
            let far = Spread::of(runs.iter().filter(|r| r.1 >= FAR_BOUND_S).map(|r| r.0));
            let far_count = runs.iter().filter(|r| r.1 >= FAR_BOUND_S).count();
            let spread = Spread::of(ratios.iter().copied());
            let never = ratios.iter().filter(|r| r.is_none()).count();
            let ratio = |x: Option<f64>| x.map_or("never".to_owned(), |v| format!("{v:.2}×"));
            let worst_index = ratios
                .iter()
                .enumerate()
                .max_by(|a, b| ratio_order(*a.1).total_cmp(&ratio_order(*b.1)))
                .map_or(0, |(i, _)| i);
            let worst = describe(&cases[worst_index], dimension);
            let (searched, searched_bound, found) = search_worse(
                config,
                kind,
                dimension,
                cases[worst_index],
                runs[worst_index],
            );
            println!(
                "| {}-D | {kind} | {} | {} | {} | {never} | {} ({far_count}) | {worst} | {} (bound {searched_bound:.1} s) at {} |",
                dimension.n(),
                ratio(spread.max),
                ratio(spread.p90),
                ratio(spread.median),
                ratio(far.max),
                ratio(searched),
                describe(&found, dimension),
            );
        }
    }
    println!(
        "\n{count} geometries per dimension (seeded), noise-free plant (1), 300 s each; ratio = settle < 0.1 m ÷ ‖p₀ − (p* + x*)‖/U."
    );
}

/// Settle < 0.1 m ÷ lower bound of one noise-free run of `g` (`None`: never settled), and the
/// lower bound ‖p₀ − (p* + x*)‖/U (s).
fn noise_free_ratio(
    config: &str,
    kind: &str,
    dimension: Dimension,
    g: &Geometry,
) -> (Option<f64>, f64) {
    let overrides = [
        format!("mission.offset_m={}", toml_vector(&g.offset, dimension)),
        format!("sim.landmark_m={}", toml_vector(&g.landmark, dimension)),
        format!("sim.start_m={}", toml_vector(&g.start, dimension)),
        "sim.duration_s=300".to_owned(),
    ];
    let extra: Vec<&str> = overrides.iter().map(String::as_str).collect();
    let m = mission(config, kind, &extra);
    let world = m.sim.unwrap_or_else(|| panic!("{config} has no [sim]"));
    let outcome = rangedock::sim::run(&m, &world).unwrap_or_else(|e| panic!("{config}: {e}"));
    let bound = outcome.lower_bound_s();
    (outcome.settle_time_s(0.1).map(|t| t / bound), bound)
}

/// Never settling is the worst ratio of all.
fn ratio_order(ratio: Option<f64>) -> f64 {
    ratio.unwrap_or(f64::INFINITY)
}

/// Perturbations tried around the sweep's worst geometry (`RANGEDOCK_BENCH_SEARCH`).
fn search_steps() -> usize {
    std::env::var("RANGEDOCK_BENCH_SEARCH")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60)
}

/// A local search for a worse geometry than `start`: each step moves p*, x* and p₀ of the worst
/// so far by a random 1 m (std) each and keeps the move when the ratio gets worse, so that the
/// worst case is looked for, not only sampled. Returns the worst ratio, its bound and geometry.
fn search_worse(
    config: &str,
    kind: &str,
    dimension: Dimension,
    start: Geometry,
    start_result: (Option<f64>, f64),
) -> (Option<f64>, f64, Geometry) {
    let mut rng = SimRng::seed_from(0x5EA4_C400 + dimension.n() as u64);
    let (mut worst, mut worst_result) = (start, start_result);
    for _ in 0..search_steps() {
        if worst_result.0.is_none() {
            break;
        }
        let mut moved = |v: Ned| v + dimension.project(Ned::from_fn(|_, _| rng.normal(1.0)));
        let candidate = Geometry {
            landmark: moved(worst.landmark),
            offset: moved(worst.offset),
            start: moved(worst.start),
        };
        if (candidate.start - candidate.landmark).norm() < 1.0 || candidate.offset.norm() < 1.0 {
            continue;
        }
        let result = noise_free_ratio(config, kind, dimension, &candidate);
        if ratio_order(result.0) > ratio_order(worst_result.0) {
            (worst, worst_result) = (candidate, result);
        }
    }
    (worst_result.0, worst_result.1, worst)
}

/// p*, x*, p₀ rounded to centimetres, for the table.
fn describe(g: &Geometry, dimension: Dimension) -> String {
    format!(
        "{}, {}, {}",
        toml_vector(&round(g.landmark), dimension),
        toml_vector(&round(g.offset), dimension),
        toml_vector(&round(g.start), dimension)
    )
}

fn round(v: Ned) -> Ned {
    v.map(|x| (x * 100.0).round() / 100.0)
}

/// The simulator's stream for the position estimate (`src/sim/mod.rs`, `POSITION_STREAM`).
const POSITION_STREAM: u64 = 3;

/// One realistic run against its own floor: the oracle of [`drift_floor`] (θ known on arrival at
/// 20 s, the radial direction seen perfectly afterwards), but with the run's own drift and
/// Gauss–Markov draws instead of fresh ones. Returns (run RMS, floor drift alone, floor drift +
/// Gauss–Markov, run radial RMS, run tangential RMS, tangential RMS not explained by the drift
/// since 20 s, and its part normal to the approach plane, the plane through the landmark, the
/// start and the docking point; 0 in 2-D), over the last 60 s, m.
fn paired_run(m: &Mission, world: &rangedock::mission::SimWorld) -> [f64; 7] {
    let outcome = rangedock::sim::run(m, world).unwrap_or_else(|e| panic!("{e}"));
    let dimension = m.docking.dimension;
    let period = m.docking.gains.period_s;
    // The simulator's sub-steps, the same expression as `src/sim/mod.rs`.
    let substeps = (period / 0.02).ceil().max(1.0) as u32;
    let dt = period / f64::from(substeps);
    // The run's position-estimate error, replayed from its seed: its Gauss–Markov and drift
    // parts depend only on the seed and the sub-steps, not on how often it is read.
    let mut replay = PositionEstimate::new(
        world.position_error,
        dimension,
        SimRng::derive(world.seed, POSITION_STREAM),
    );
    let radial = dimension.project(m.docking.offset_m).normalize();
    let tangential = |v: Ned| v - radial * radial.dot(&v);
    let normal = match dimension {
        Dimension::Two => Ned::zeros(),
        Dimension::Three => (world.start_m - world.landmark_m)
            .cross(&radial)
            .try_normalize(1e-9)
            .unwrap_or_else(Ned::zeros),
    };
    let start = outcome.duration_s() - 60.0 - 1e-9;
    let arrival = 20.0;
    let mut drift_at_arrival = None;
    let mut sums = [0.0; 7];
    let mut count = 0usize;
    for point in &outcome.trajectory {
        let drift = replay.drift_m();
        if point.t_s >= arrival && drift_at_arrival.is_none() {
            drift_at_arrival = Some(drift);
        }
        if point.t_s >= start {
            let since = tangential(drift - drift_at_arrival.unwrap_or(drift));
            let error = point.position_m - outcome.target_m;
            let error_tangential = tangential(error);
            sums[0] += error.norm_squared();
            sums[1] += since.norm_squared();
            sums[2] += (since + replay.markov_m()).norm_squared();
            sums[3] += radial.dot(&error).powi(2);
            sums[4] += error_tangential.norm_squared();
            // The vehicle holds its estimated position, so the drift moves it by −Δdrift.
            sums[5] += (error_tangential + since).norm_squared();
            sums[6] += normal.dot(&(error_tangential + since)).powi(2);
            count += 1;
        }
        for _ in 0..substeps {
            replay.advance(dt);
        }
    }
    sums.map(|s| (s / count.max(1) as f64).sqrt())
}

/// The realistic cases against floors paired seed by seed (see [`paired_run`]).
fn print_paired() {
    println!(
        "\n| robust, paired with its own drift | RMS | floor, drift | floor, drift + GM | RMS ÷ floor (drift), median / p90 | radial RMS | tangential RMS | tangential not drift | … normal to the approach plane |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let cases: [(&str, &str, &[&str]); 3] = [
        ("realistic-2d", "realistic-2d", &[]),
        ("realistic-3d", "realistic-3d", &[]),
        (
            "realistic-2d, T = 0.02 s",
            "realistic-2d",
            &["mission.period_s=0.02"],
        ),
    ];
    let mut rms_by_case: Vec<Vec<f64>> = Vec::new();
    for (label, config, extra) in cases {
        let m = mission(config, "robust", extra);
        let world = m.sim.unwrap_or_else(|| panic!("{config} has no [sim]"));
        let rows: Vec<[f64; 7]> = (1..=runs() as u64)
            .map(|seed| paired_run(&m, &rangedock::mission::SimWorld { seed, ..world }))
            .collect();
        rms_by_case.push(rows.iter().map(|r| r[0]).collect());
        let column = |i: usize| Spread::of(rows.iter().map(|r| Some(r[i])));
        let pair = |s: Spread| format!("{} / {}", show(s.median, 3), show(s.p90, 3));
        let ratio = Spread::of(rows.iter().map(|r| Some(r[0] / r[1])));
        println!(
            "| {label} | {} | {} | {} | {} / {} | {} | {} | {} | {} |",
            pair(column(0)),
            pair(column(1)),
            pair(column(2)),
            show(ratio.median, 2),
            show(ratio.p90, 2),
            pair(column(3)),
            pair(column(4)),
            pair(column(5)),
            pair(column(6)),
        );
    }
    println!(
        "\n{} seeds; RMS over the last 60 s (m), median / p90. The floors use each run's own drift and Gauss–Markov draws.",
        runs()
    );
    // The position estimate's correlated error depends on the seed only, not on the period, so
    // T = 0.02 s and T = 0.1 s fly through the same drift and compare seed by seed.
    let (slow, fast) = (&rms_by_case[0], &rms_by_case[2]);
    let ratio = Spread::of(slow.iter().zip(fast).map(|(s, f)| Some(f / s)));
    let worse = slow.iter().zip(fast).filter(|(s, f)| f > s).count();
    println!(
        "T = 0.02 s ÷ T = 0.1 s, realistic-2d, seed by seed (the same drift): median {} / p90 {}; worse on {worse} of {} seeds",
        show(ratio.median, 3),
        show(ratio.p90, 3),
        slow.len()
    );
}

fn main() {
    let start = std::time::Instant::now();
    if selected(&["floor"]) {
        print_floor();
    }
    let table_rows = [
        "table",
        "paper-2d",
        "paper-3d",
        "realistic-2d",
        "realistic-3d",
        "outliers",
        "t002",
    ];
    if selected(&table_rows) {
        print_table();
    }
    if selected(&["bias"]) {
        print_bias_table();
        print_bias_observability();
    }
    if selected(&["geometry"]) {
        print_geometry_sweep();
    }
    if selected(&["paired"]) {
        print_paired();
    }
    println!(
        "\n{} runs per cell, seeds 1–{}, 600 s each (3000 s noise-free); {:.1} s wall",
        runs(),
        runs(),
        start.elapsed().as_secs_f64()
    );
}

fn print_table() {
    let kinds = kinds();
    println!();
    println!("| case | what | {} |", kinds.join(" | "));
    println!("|---|---|{}", "---|".repeat(kinds.len()));
    for config in ["paper-2d", "paper-3d"] {
        if !selected(&["table", config]) {
            continue;
        }
        let cells: Vec<String> = kinds
            .iter()
            .map(|k| settle_ratio(&summary(config, k, &["sim.duration_s=3000"]), true))
            .collect();
        println!(
            "| {config} noise-free | settle < 0.1 m ÷ lower bound | {} |",
            cells.join(" | ")
        );
    }
    let cases: [(&str, &str, &str, &[&str]); 4] = [
        ("realistic-2d", "realistic-2d", "realistic-2d", &[]),
        ("realistic-3d", "realistic-3d", "realistic-3d", &[]),
        (
            "outliers",
            "realistic-2d with 10 % outliers",
            "realistic-2d",
            &["sim.outlier_probability=0.1"],
        ),
        (
            "t002",
            "realistic-2d at T = 0.02 s",
            "realistic-2d",
            &["mission.period_s=0.02"],
        ),
    ];
    for (name, label, config, extra) in cases {
        if !selected(&["table", name]) {
            continue;
        }
        let summaries: Vec<Summary> = kinds.iter().map(|k| summary(config, k, extra)).collect();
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
}
