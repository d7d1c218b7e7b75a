//! The fitted range-error presets: `[sim] range_model` is validated with the key named, it
//! excludes the synthetic range keys it replaces, and each preset's numbers are what the fit
//! gives on the shipped recording it is named after (so they are fitted, not typed in).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;

use rangedock::mission::Mission;
use rangedock::plant::range_fit::{self, RangeFit};
use rangedock::plant::recording::{self, RangeSeries};
use rangedock::plant::{FittedRangeModel, RangePreset};
use rangedock::sim;

const PAPER_2D: &str = include_str!("../config/paper-2d.toml");

/// The shipped recordings, beside the repository (`shared/data/uwb-real/`).
fn data(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/uwb-real")
        .join(relative)
}

fn series(files: &[PathBuf]) -> Vec<RangeSeries> {
    files
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{f:?}: {e}"));
            recording::parse_series(&text).unwrap()
        })
        .collect()
}

/// The flight files a folder's index.csv lists.
fn flights(folder: &str) -> Vec<PathBuf> {
    let index = std::fs::read_to_string(data(&format!("{folder}/index.csv"))).unwrap();
    index
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').next())
        .map(|name| data(&format!("{folder}/{name}")))
        .collect()
}

fn recordings_of(preset: RangePreset) -> Vec<PathBuf> {
    match preset {
        RangePreset::Dw1000OutdoorStatic => vec![data("hanyang-static/ranges.csv")],
        RangePreset::Dwm1001OutdoorMoving => flights("hanyang-dynamic"),
        RangePreset::IndoorTrolleyMoving => flights("cuhksz-planar"),
    }
}

/// Every parameter, named, in one list.
fn fields(m: &FittedRangeModel) -> Vec<(&'static str, f64)> {
    let (b, n, s, l) = (m.bias, m.noise, m.short_bursts, m.long_bursts);
    vec![
        ("b0", b.intercept_m),
        ("b0 spread", b.intercept_spread_m),
        ("b1", b.slope),
        ("b1 spread", b.slope_spread),
        ("sigma", n.std_m),
        ("rho", n.lag1_correlation),
        ("dt", n.fit_interval_s),
        ("short start", s.start_probability),
        ("short length", s.mean_length_samples),
        ("short onset", s.onset_m),
        ("short excess", s.mean_excess_m),
        ("long start", l.start_probability),
        ("long length", l.mean_length_samples),
        ("long onset", l.onset_m),
        ("long excess", l.mean_excess_m),
    ]
}

#[test]
fn each_preset_is_the_fit_of_its_recording() {
    for preset in RangePreset::ALL {
        let RangeFit { model, .. } = range_fit::fit(&series(&recordings_of(preset))).unwrap();
        let fitted = fields(&model);
        // The constants carry four significant digits.
        for ((name, want), (_, got)) in fields(&preset.model()).into_iter().zip(fitted) {
            assert!(
                (got - want).abs() <= 1e-3 * want.abs() + 1e-9,
                "{}: {name} fitted {got}, preset {want}",
                preset.name()
            );
        }
    }
}

fn with_range_model(extra: &[&str]) -> Result<Mission, String> {
    let overrides: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    Mission::from_toml_with_overrides(PAPER_2D, &overrides).map_err(|e| e.to_string())
}

#[test]
fn an_unknown_range_model_is_rejected_with_its_key_and_the_names() {
    let message = with_range_model(&["sim.range_model=dw1000"]).unwrap_err();
    assert!(
        message.starts_with("sim.range_model = \"dw1000\""),
        "{message}"
    );
    for preset in RangePreset::ALL {
        assert!(message.contains(preset.name()), "{message}");
    }
}

#[test]
fn a_range_model_beside_a_key_it_replaces_is_rejected_naming_that_key() {
    for key in [
        "sim.range_noise_std_m=0.1",
        "sim.range_bias_m=0.05",
        "sim.outlier_probability=0.02",
    ] {
        let message =
            with_range_model(&["sim.range_model=dwm1001-outdoor-moving", key]).unwrap_err();
        let name = key.split('=').next().unwrap();
        assert!(message.starts_with(name), "{message}");
        assert!(
            message.contains("conflicts with sim.range_model"),
            "{message}"
        );
    }
    // The tag's own rate is not part of the model: it may be set beside it.
    let mission = with_range_model(&[
        "sim.range_model=dwm1001-outdoor-moving",
        "sim.range_rate_hz=10",
    ])
    .unwrap();
    assert_eq!(
        mission.sim.unwrap().range_model,
        Some(RangePreset::Dwm1001OutdoorMoving)
    );
}

#[test]
fn a_preset_puts_its_bias_and_noise_into_the_simulated_ranges() {
    let run = |extra: &[&str]| {
        let mut all = vec!["sim.duration_s=20"];
        all.extend_from_slice(extra);
        let mission = with_range_model(&all).unwrap();
        let outcome = sim::run(&mission, &mission.sim.unwrap()).unwrap();
        let landmark = outcome.world.landmark_m;
        let errors: Vec<f64> = outcome
            .trajectory
            .iter()
            .map(|p| p.measured_range_m - (p.position_m - landmark).norm())
            .collect();
        errors
    };
    let clean = run(&[]);
    assert!(
        clean.iter().all(|e| e.abs() < 1e-9),
        "paper-2d is noise-free"
    );
    let fitted = run(&["sim.range_model=indoor-trolley-moving"]);
    let mean = fitted.iter().sum::<f64>() / fitted.len() as f64;
    // WHEN flown with the indoor preset THEN the ranges read long by its bias (b0 ≈ 0.16 m
    // plus ≈ 0.01 m/m at 5–10 m, give or take the pair's draw) and are noisy
    assert!(mean > 0.0 && mean < 0.6, "{mean}");
    let spread = fitted.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / fitted.len() as f64;
    assert!(spread.sqrt() > 0.02, "{}", spread.sqrt());
}
