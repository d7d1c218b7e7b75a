//! The engineered estimators against the paper's law on short Monte-Carlo runs (a few seeds).
//! The full 20-run tables are a benchmark: `cargo bench --bench estimators`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use rangedock::mission::Mission;
use rangedock::sim::{self, monte_carlo::Spread};

fn mission(name: &str, overrides: &[&str]) -> Mission {
    let path = format!("{}/config/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Mission::load_with_overrides(std::path::Path::new(&path), &overrides).unwrap()
}

/// Median RMS error over the last 60 s, and whether every run settled within 0.5 m.
fn median_rms(name: &str, kind: &str, extra: &[&str], seeds: u64) -> (f64, bool) {
    let set_kind = format!("estimator.kind={kind}");
    let mut overrides = vec![set_kind.as_str(), "sim.duration_s=300"];
    overrides.extend_from_slice(extra);
    let m = mission(name, &overrides);
    let world = m.sim.unwrap();
    let summary = sim::monte_carlo::run_many(&m, &world, seeds as usize, 2, &|_| {}).unwrap();
    let spread = Spread::of(summary.runs.iter().map(|r| Some(r.rms_error_last_60s_m)));
    (spread.median.unwrap(), summary.converged_fraction() == 1.0)
}

#[test]
fn robust_docks_noise_free_near_the_lower_bound() {
    for name in ["paper-2d", "paper-3d"] {
        let m = mission(name, &["estimator.kind=robust", "sim.duration_s=60"]);
        let outcome = sim::run(&m, &m.sim.unwrap()).unwrap();
        let ratio = outcome.settle_time_s(0.1).unwrap() / outcome.lower_bound_s();
        // measured 1.04× (2-D) and 1.10× (3-D); the paper's law needs 26× / ≈ 94×
        assert!(ratio < 1.15, "{name}: {ratio}");
        assert!(
            outcome.final_error_m() < 1e-6,
            "{name}: {}",
            outcome.final_error_m()
        );
    }
}

#[test]
fn survey_docks_noise_free() {
    for name in ["paper-2d", "paper-3d"] {
        let m = mission(name, &["estimator.kind=survey", "sim.duration_s=60"]);
        let outcome = sim::run(&m, &m.sim.unwrap()).unwrap();
        assert!(
            outcome.final_error_m() < 1e-6,
            "{name}: {}",
            outcome.final_error_m()
        );
        assert!(outcome.max_commanded_speed_m_s() <= 0.75 + 1e-12);
    }
}

#[test]
fn robust_beats_the_paper_law_on_realistic_sensors_and_matches_the_survey() {
    for name in ["realistic-2d", "realistic-3d"] {
        let (paper, _) = median_rms(name, "paper", &[], 3);
        let (survey, survey_converged) = median_rms(name, "survey", &[], 3);
        let (robust, robust_converged) = median_rms(name, "robust", &[], 3);
        // WHEN flown with σ = 0.1 m, 2 % outliers, a drifting estimate and a lagging vehicle
        // THEN the robust estimator is several times more accurate than the paper's law
        assert!(
            robust < 0.2 * paper,
            "{name}: robust {robust} vs paper {paper}"
        );
        // and no worse than the survey baseline (a small margin for three seeds)
        assert!(
            robust < 1.25 * survey,
            "{name}: robust {robust} vs survey {survey}"
        );
        assert!(robust_converged && survey_converged, "{name}");
    }
}

#[test]
fn robust_survives_ten_percent_outliers() {
    let (robust, converged) = median_rms(
        "realistic-2d",
        "robust",
        &["sim.outlier_probability=0.1"],
        3,
    );
    assert!(robust < 0.3, "{robust}");
    assert!(converged);
}

#[test]
fn robust_never_commands_above_the_speed_bound() {
    let m = mission("realistic-3d", &["sim.duration_s=120"]);
    let outcome = sim::run(&m, &m.sim.unwrap()).unwrap();
    assert!(outcome.max_commanded_speed_m_s() <= 0.75 + 1e-12);
}

#[test]
fn a_range_bias_moves_the_docking_point_and_the_known_bias_removes_it() {
    let run = |overrides: &[&str]| {
        let mut all = vec!["estimator.kind=robust", "sim.duration_s=120"];
        all.extend_from_slice(overrides);
        let m = mission("paper-2d", &all);
        sim::run(&m, &m.sim.unwrap()).unwrap().final_error_m()
    };
    let clean = run(&[]);
    let biased = run(&["sim.range_bias_m=0.1"]);
    let calibrated = run(&["sim.range_bias_m=0.1", "uwb.range_bias_m=0.1"]);
    assert!(clean < 1e-3, "{clean}");
    // The radial error a bias leaves when nothing models it: about b.
    assert!(biased > 0.05, "{biased}");
    assert!(calibrated < 1e-3, "{calibrated}");
}

#[test]
fn online_bias_estimate_recovers_most_of_a_biased_realistic_run() {
    // 4 seeds, 300 s: the bench has the 20-seed table.
    let bias = ["sim.range_bias_m=0.1"];
    let online = ["sim.range_bias_m=0.1", "estimator.range_bias_std_m=0.2"];
    let (plain, _) = median_rms("realistic-2d", "robust", &bias, 4);
    let (estimated, converged) = median_rms("realistic-2d", "robust", &online, 4);
    assert!(converged);
    assert!(estimated < 0.8 * plain, "{estimated} vs {plain}");
    let m = mission(
        "realistic-2d",
        &[
            "sim.range_bias_m=0.1",
            "estimator.range_bias_std_m=0.2",
            "sim.duration_s=300",
        ],
    );
    let outcome = sim::run(&m, &m.sim.unwrap()).unwrap();
    let (b, std) = outcome.final_range_bias().unwrap();
    assert!(
        (b - 0.1).abs() < 3.0 * std + 0.01 && std < 0.05,
        "{b} ± {std}"
    );
}

#[test]
fn a_bias_that_grows_with_distance_is_followed_on_a_long_approach_by_b0_plus_b1_d() {
    // The indoor preset's bias is b₀ + b₁·d (0.16 m + 9.4 mm/m, spread between pairs). On an
    // approach from 35 m to the 10-m docking range a constant b̂ settles on the bias of the
    // distances it saw, not of the docking range; b₁ in the state follows it (60-seed bench
    // figures in README). 8 seeds, 300 s.
    let world = [
        "sim.start_m=[-20.0, -20.0]",
        "sim.range_model=indoor-trolley-moving",
        "sim.range_noise_std_m=0",
        "sim.outlier_probability=0",
        "estimator.range_bias_std_m=0.2",
    ];
    let mut with_slope = world.to_vec();
    with_slope.push("estimator.range_bias_slope_std=0.01");
    let (constant, _) = median_rms("realistic-2d", "robust", &world, 8);
    let (slope, converged) = median_rms("realistic-2d", "robust", &with_slope, 8);
    assert!(converged);
    assert!(slope < 0.7 * constant, "{slope} vs {constant}");
}

/// Worst RMS error over the last 60 s across `seeds` runs (m).
fn worst_rms(name: &str, extra: &[&str], seeds: u64) -> f64 {
    let mut overrides = vec!["sim.duration_s=300"];
    overrides.extend_from_slice(extra);
    let m = mission(name, &overrides);
    let world = m.sim.unwrap();
    let summary = sim::monte_carlo::run_many(&m, &world, seeds as usize, 2, &|_| {}).unwrap();
    summary
        .runs
        .iter()
        .map(|r| r.rms_error_last_60s_m)
        .fold(0.0, f64::max)
}

#[test]
fn in_3d_from_35_m_out_the_shipped_acquisition_threshold_keeps_the_first_fits_error_small() {
    // A straight approach cannot see a rotation of the landmark about its own line, so in 3-D
    // the first fit's error in that direction stays to the end; the DW1000 preset's bias,
    // growing with distance, puts metres there when the fit is taken from less than half a
    // helix turn 36 m out (README: "3-D from far away"). 20 seeds, 300 s.
    let far = [
        "sim.start_m=[-20.0, -20.0, 0.0]",
        "sim.range_model=dw1000-outdoor-static",
        "sim.range_noise_std_m=0",
        "sim.outlier_probability=0",
    ];
    let shipped = worst_rms("realistic-3d", &far, 20);
    let mut loose = far.to_vec();
    loose.push("estimator.init_max_std_m=1.0");
    let before = worst_rms("realistic-3d", &loose, 20);
    assert!(shipped < 0.8, "worst {shipped} m");
    assert!(before > 1.5 * shipped, "{before} vs {shipped}");
}

#[test]
fn a_track_that_keeps_disagreeing_with_the_ranges_is_dropped_and_acquired_again() {
    // realistic-3d-px4, seed 18: the first fit lands in the wrong place; twenty ranges in a row
    // disagree with it. Widening the track's covariance instead of starting over let the
    // estimate run off with the vehicle (101 m RMS error over the last 60 s, 111 m off at the
    // end of 300 s); acquiring again docks it (0.81 m RMS, most of it the height error).
    let m = mission("realistic-3d-px4", &[]);
    let world = rangedock::mission::SimWorld {
        seed: 18,
        ..m.sim.unwrap()
    };
    let outcome = sim::run(&m, &world).unwrap();
    let rms = outcome.rms_error_last_s(60.0);
    assert!(rms < 2.0, "RMS over the last 60 s {rms} m");
    assert!(outcome.final_error_m() < 2.0, "{}", outcome.final_error_m());
}
