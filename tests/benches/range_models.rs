//! The estimators under the range-error models fitted to recorded data: the realistic 2-D and
//! 3-D missions flown with their own synthetic range model and with each fitted preset
//! (`sim.range_model`, the synthetic terms set to 0), paper law, survey baseline and robust
//! estimator on the same seeds, beside the oracle floor of those seeds. Prints a Markdown
//! table; asserts nothing.
//!
//! The metric is the README's estimator table's: RMS docking error over the last 60 s of the
//! 600 s run, median / p90 over the seeds. The oracle floor is the one of the estimators bench's
//! paired section: an estimator that knows the landmark exactly on arrival at 20 s and sees the
//! radial direction perfectly afterwards is left with the tangential drift of the position
//! estimate since then, replayed from each seed's own position stream. That stream does not
//! depend on the range model, so one floor serves every model of a mission. Extra columns: the
//! robust estimator with the opt-in online bias estimate (`estimator.range_bias_std_m = 0.2`,
//! a constant b in its state) and with b₀ + b₁·d in its state (`range_bias_slope_std = 0.01`
//! besides), their final b̂ at the docking range, robust ÷ floor (median ÷ median, p90 ÷ p90),
//! the bias b = b₀ + b₁·‖x*‖ the preset drew for each seed at the docking range, and the floor
//! of an estimator that knew everything but that bias, √(floor² + b²) seed by seed.
//!
//! `cargo bench --bench range_models`. `RANGEDOCK_BENCH_RUNS` (default 60) seeds per cell,
//! `RANGEDOCK_BENCH_KINDS` (comma-separated, of `paper`, `survey`, `robust`, `online`, `slope`)
//! restricts the columns, `RANGEDOCK_BENCH_MODELS` (comma-separated, `synthetic` or preset
//! names) the rows,
//! `RANGEDOCK_BENCH_THREADS` the worker threads (default: every core), and
//! `RANGEDOCK_BENCH_SET="KEY=VALUE;…"` adds mission overrides to every cell;
//! `RANGEDOCK_BENCH_FAR_START=1` starts every flight 35 m from the landmark (see [`far_start`]);
//! then a second table splits robust's error (and the online variants') along and across x*
//! (`RANGEDOCK_BENCH_SPLIT=0` skips it).

use std::path::Path;

use rangedock::mission::{Mission, SimWorld};
use rangedock::plant::{PositionEstimate, RangeModel};
use rangedock::sim::monte_carlo::{Spread, Summary, each_seed, run_many};
use rangedock::sim::rng::SimRng;

/// The simulator's streams (`src/sim/mod.rs`, `RANGE_STREAM`, `POSITION_STREAM`).
const RANGE_STREAM: u64 = 1;
const POSITION_STREAM: u64 = 3;

/// Prior std of b for the online estimate (m), as in the estimators bench's bias table.
const BIAS_PRIOR_STD: &str = "estimator.range_bias_std_m=0.2";

/// Prior std of b₁ for the online estimate of b₀ + b₁·d (m per m): the fitted presets' b₁ is
/// 4.5–9.4 mm/m, spread up to 8 mm/m between pairs.
const BIAS_SLOPE_PRIOR_STD: &str = "estimator.range_bias_slope_std=0.01";

const MISSIONS: [&str; 2] = ["realistic-2d", "realistic-3d"];
const MODELS: [&str; 4] = [
    "synthetic",
    "dw1000-outdoor-static",
    "dwm1001-outdoor-moving",
    "indoor-trolley-moving",
];
const KINDS: [&str; 5] = ["paper", "survey", "robust", "online", "slope"];

fn env_usize(key: &str, default: usize) -> usize {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn runs() -> usize {
    env_usize("RANGEDOCK_BENCH_RUNS", 60)
}

fn threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    env_usize("RANGEDOCK_BENCH_THREADS", cores)
}

/// The names of `all` listed in `key` (comma-separated), or all of them when it is unset.
fn chosen(key: &str, all: &[&'static str]) -> Vec<&'static str> {
    match std::env::var(key) {
        Ok(list) => all
            .iter()
            .copied()
            .filter(|name| list.split(',').any(|w| w.trim() == *name))
            .collect(),
        Err(_) => all.to_vec(),
    }
}

/// The overrides that fly `model`: nothing for the mission's own, else the preset with the
/// synthetic terms it replaces set to 0 (a preset beside them is refused).
fn model_overrides(model: &str) -> Vec<String> {
    if model == "synthetic" {
        return Vec::new();
    }
    vec![
        format!("sim.range_model={model}"),
        "sim.range_noise_std_m=0".to_owned(),
        "sim.outlier_probability=0".to_owned(),
    ]
}

/// `RANGEDOCK_BENCH_SET`: `KEY=VALUE` overrides (separated by `;`) applied to every cell, to
/// try a setting against the whole table.
fn extra_overrides() -> Vec<String> {
    std::env::var("RANGEDOCK_BENCH_SET")
        .map(|list| {
            list.split(';')
                .map(str::trim)
                .filter(|w| !w.is_empty())
                .map(str::to_owned)
                .collect()
        })
        .unwrap_or_default()
}

/// The mission `config` flown by `kind` (`online`: robust with the online estimate of a
/// constant bias; `slope`: of b₀ + b₁·d) under the range model `model`.
fn mission(config: &str, kind: &str, model: &str) -> Mission {
    let path = format!("{}/config/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    let estimator = if matches!(kind, "online" | "slope") {
        "robust"
    } else {
        kind
    };
    let mut overrides = vec![format!("estimator.kind={estimator}")];
    if matches!(kind, "online" | "slope") {
        overrides.push(BIAS_PRIOR_STD.to_owned());
    }
    if kind == "slope" {
        overrides.push(BIAS_SLOPE_PRIOR_STD.to_owned());
    }
    overrides.extend(model_overrides(model));
    if far_start() {
        overrides.push(
            match config {
                "realistic-3d" => "sim.start_m=[-20.0, -20.0, 0.0]",
                _ => "sim.start_m=[-20.0, -20.0]",
            }
            .to_owned(),
        );
    }
    overrides.extend(extra_overrides());
    Mission::load_with_overrides(Path::new(&path), &overrides)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn world(m: &Mission) -> SimWorld {
    m.sim.unwrap_or_else(|| panic!("the mission has no [sim]"))
}

fn summary(config: &str, kind: &str, model: &str) -> Summary {
    let m = mission(config, kind, model);
    run_many(&m, &world(&m), runs(), threads(), &|_| {}).unwrap_or_else(|e| panic!("{config}: {e}"))
}

fn show(x: Option<f64>, digits: usize) -> String {
    x.map_or("—".to_owned(), |v| format!("{v:.digits$}"))
}

fn pair(values: impl Iterator<Item = f64>, digits: usize) -> String {
    let s = Spread::of(values.map(Some));
    format!("{} / {}", show(s.median, digits), show(s.p90, digits))
}

fn rms_values(s: &Summary) -> Vec<f64> {
    s.runs.iter().map(|r| r.rms_error_last_60s_m).collect()
}

/// `RANGEDOCK_BENCH_FAR_START=1`: every mission starts 35 m from the landmark, on the side away
/// from the docking point (10 m from it), so the approach spans 35 → 10 m and the bias's share
/// of the distance b₁·d changes by 25·b₁ on the way in (the shipped missions' approach spans
/// 7 → 10 m). The vehicle then arrives at about 55 s instead of 20 s.
fn far_start() -> bool {
    std::env::var("RANGEDOCK_BENCH_FAR_START").as_deref() == Ok("1")
}

fn arrival_s() -> f64 {
    if far_start() { 55.0 } else { 20.0 }
}

/// The oracle floor of one seed (see the file's header): RMS over the last 60 s of the
/// tangential drift accumulated since arrival (at 20 s; 55 s from the far start), the position estimate replayed step by
/// step exactly as the simulator advances it (m).
fn oracle_floor(m: &Mission, world: &SimWorld) -> f64 {
    let dimension = m.docking.dimension;
    let period = m.docking.gains.period_s;
    let substeps = rangedock::plant::substeps(period);
    let dt = period / f64::from(substeps);
    let steps = (world.duration_s / period).round().max(1.0) as u64;
    let window_start = steps as f64 * period - 60.0 - 1e-9;
    let radial = dimension.project(m.docking.offset_m).normalize();
    let mut replay = PositionEstimate::new(
        world.position_error,
        dimension,
        SimRng::derive(world.seed, POSITION_STREAM),
    );
    let (mut at_arrival, mut sum, mut count) = (None, 0.0, 0usize);
    for k in 0..steps {
        let t = k as f64 * period;
        let drift = replay.drift_m();
        if t >= arrival_s() && at_arrival.is_none() {
            at_arrival = Some(drift);
        }
        if t >= window_start {
            let since = drift - at_arrival.unwrap_or(drift);
            sum += (since - radial * radial.dot(&since)).norm_squared();
            count += 1;
        }
        for _ in 0..substeps {
            replay.advance(dt);
        }
    }
    (sum / count.max(1) as f64).sqrt()
}

/// The oracle floor of every seed of the table, in seed order.
fn floors(config: &str) -> Vec<f64> {
    let m = mission(config, "robust", "synthetic");
    let base = world(&m);
    let mut rows = each_seed(runs(), threads(), &|_| {}, |i| {
        let seed = base.seed.wrapping_add(i as u64);
        (seed, oracle_floor(&m, &SimWorld { seed, ..base }))
    });
    rows.sort_by_key(|r| r.0);
    rows.into_iter().map(|r| r.1).collect()
}

/// The bias b₀ + b₁·‖x*‖ the preset drew for each seed, at the docking range (m); empty for the
/// synthetic model, whose bias is the mission's constant (0 here).
fn docking_range_biases(config: &str, model: &str) -> Vec<f64> {
    let m = mission(config, "robust", model);
    let base = world(&m);
    let distance = m.docking.dimension.project(m.docking.offset_m).norm();
    (0..runs() as u64)
        .filter_map(|i| {
            let seed = base.seed.wrapping_add(i);
            let w = SimWorld { seed, ..base };
            let sensor =
                RangeModel::new(w.range_model_params(), SimRng::derive(seed, RANGE_STREAM));
            sensor.bias_line().map(|(b0, b1)| b0 + b1 * distance)
        })
        .collect()
}

/// `a`'s median and p90 each divided by `b`'s (the way the issue states its floor targets).
fn spread_ratio(a: &[f64], b: &[f64]) -> String {
    let (a, b) = (
        Spread::of(a.iter().map(|x| Some(*x))),
        Spread::of(b.iter().map(|x| Some(*x))),
    );
    let ratio = |x: Option<f64>, y: Option<f64>| x.zip(y).map(|(x, y)| x / y);
    format!(
        "{}× / {}×",
        show(ratio(a.median, b.median), 2),
        show(ratio(a.p90, b.p90), 2)
    )
}

/// One row: every chosen kind's RMS, the floor, robust ÷ floor, the floor with the drawn bias
/// added across it, the online b̂ and the drawn bias.
fn row(config: &str, model: &str, kinds: &[&str], floor: &[f64]) -> String {
    let mut cells = Vec::new();
    let mut robust = None;
    let mut online_biases = Vec::new();
    for kind in kinds {
        let s = summary(config, kind, model);
        let rms = rms_values(&s);
        cells.push(pair(rms.iter().copied(), 3));
        match *kind {
            "robust" => robust = Some(rms),
            "online" | "slope" => {
                let estimates = s.runs.iter().filter_map(|r| r.range_bias.map(|b| b.0));
                online_biases.push(pair(estimates, 3));
            }
            _ => {}
        }
    }
    cells.push(pair(floor.iter().copied(), 3));
    cells.push(robust.map_or("—".to_owned(), |rms| spread_ratio(&rms, floor)));
    let biases = docking_range_biases(config, model);
    // An estimator that knew everything but the bias would dock about b off, radially, on top
    // of the tangential drift: √(floor² + b²) seed by seed.
    let with_bias: Vec<f64> = if biases.is_empty() {
        floor.to_vec()
    } else {
        floor
            .iter()
            .zip(&biases)
            .map(|(f, b)| f.hypot(*b))
            .collect()
    };
    cells.push(pair(with_bias.into_iter(), 3));
    cells.push(if online_biases.is_empty() {
        "—".to_owned()
    } else {
        online_biases.join(" · ")
    });
    cells.push(if biases.is_empty() {
        "0".to_owned()
    } else {
        pair(biases.into_iter(), 3)
    });
    format!("| {config} | {model} | {} |", cells.join(" | "))
}

/// `kind`'s error over the last 60 s split along x* (radial: where a range bias or a slow range
/// error moves the vehicle) and across it (tangential: the drift), RMS per seed (m).
fn radial_tangential(config: &str, kind: &str, model: &str) -> (Vec<f64>, Vec<f64>) {
    let m = mission(config, kind, model);
    let base = world(&m);
    let radial = m.docking.dimension.project(m.docking.offset_m).normalize();
    let mut rows = each_seed(runs(), threads(), &|_| {}, |i| {
        let seed = base.seed.wrapping_add(i as u64);
        let outcome = rangedock::sim::run(&m, &SimWorld { seed, ..base })
            .unwrap_or_else(|e| panic!("{config}: {e}"));
        let start = outcome.duration_s() - 60.0 - 1e-9;
        let (mut r2, mut t2, mut count) = (0.0, 0.0, 0usize);
        for p in outcome.trajectory.iter().filter(|p| p.t_s >= start) {
            let error = p.position_m - outcome.target_m;
            let along = radial.dot(&error);
            r2 += along * along;
            t2 += (error - radial * along).norm_squared();
            count += 1;
        }
        let n = count.max(1) as f64;
        (seed, (r2 / n).sqrt(), (t2 / n).sqrt())
    });
    rows.sort_by_key(|r| r.0);
    (
        rows.iter().map(|r| r.1).collect(),
        rows.iter().map(|r| r.2).collect(),
    )
}

/// Unless `RANGEDOCK_BENCH_SPLIT=0`: robust's error (and with each online bias estimate
/// chosen) split radially and tangentially, per row.
fn print_split(models: &[&str], kinds: &[&str]) {
    let split_kinds: Vec<&str> = ["robust", "online", "slope"]
        .into_iter()
        .filter(|k| kinds.contains(k))
        .collect();
    let names: Vec<String> = split_kinds
        .iter()
        .map(|k| format!("{}: radial RMS | tangential RMS", kind_header(k)))
        .collect();
    println!("\n| mission | range model | {} |", names.join(" | "));
    println!("|---|---|{}", "---|---|".repeat(split_kinds.len()));
    for config in MISSIONS {
        for model in models {
            let cells: Vec<String> = split_kinds
                .iter()
                .flat_map(|kind| {
                    let (radial, tangential) = radial_tangential(config, kind, model);
                    [pair(radial.into_iter(), 3), pair(tangential.into_iter(), 3)]
                })
                .collect();
            println!("| {config} | {model} | {} |", cells.join(" | "));
        }
    }
}

/// A kind's column name.
fn kind_header(kind: &str) -> &str {
    match kind {
        "online" => "robust, b online",
        "slope" => "robust, b₀ + b₁·d online",
        other => other,
    }
}

fn main() {
    let start = std::time::Instant::now();
    let kinds = chosen("RANGEDOCK_BENCH_KINDS", &KINDS);
    let models = chosen("RANGEDOCK_BENCH_MODELS", &MODELS);
    let headers: Vec<&str> = kinds.iter().map(|k| kind_header(k)).collect();
    println!(
        "| mission | range model | {} | oracle floor | robust ÷ floor | floor with the bias, √(floor² + b²) | b̂ online (b · b₀ + b₁·d) | b(‖x*‖) drawn |",
        headers.join(" | ")
    );
    println!("|---|---|{}", "---|".repeat(kinds.len() + 5));
    for config in MISSIONS {
        let floor = floors(config);
        for model in &models {
            println!("{}", row(config, model, &kinds, &floor));
        }
    }
    if std::env::var("RANGEDOCK_BENCH_SPLIT").as_deref() != Ok("0") {
        print_split(&models, &kinds);
    }
    println!(
        "\nRMS docking error over the last 60 s (m), median / p90 over {} seeds (1–{}), the same seeds in every cell; {:.1} s wall",
        runs(),
        runs(),
        start.elapsed().as_secs_f64()
    );
}
