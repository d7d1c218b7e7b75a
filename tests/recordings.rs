//! The estimators replayed on every shipped flight recording (`rangedock estimate`): each
//! anchor of each `flight-*.csv` its folder's `index.csv` lists. The vehicles there are ground
//! vehicles, so the anchors' height is not observable and only horizontal errors are judged,
//! against the least-squares anchor from the same ranges and trajectory.
//!
//! Judged, with the factors measured over all 48 anchor replays (README "Replayed on real
//! recordings"), against max(LS horizontal error, 5 cm) — below 5 cm the RTK truth and the
//! range bias decide which of two good estimates is closer:
//! - `survey` in 3-D: worst 2.0× (measured), allowed 2.5×;
//! - `robust` in 2-D, given the anchor's surveyed height: worst 3.4×, allowed 4×.
//!
//! Not judged: `robust` in 3-D never leaves acquisition on these nearly planar trajectories
//! (the mirror image of the anchor explains the ranges as well, so it declines to estimate),
//! and the paper's law (8), which needs the excitation it flies itself, ends metres off.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::PathBuf;
use std::process::Command;

use rangedock::mission::Mission;
use rangedock::plant::recording::{self, FlightRow};
use rangedock::sim::replay::{ReplayOutcome, ReplaySetup, replay};

const REALISTIC_2D: &str = include_str!("../config/realistic-2d.toml");
const REALISTIC_3D: &str = include_str!("../config/realistic-3d.toml");

/// Below this LS error the comparison is made against this instead (m).
const LS_FLOOR_M: f64 = 0.05;

fn data(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/uwb-real")
        .join(relative)
}

/// (file, anchors) for every flight of a folder's index.csv.
fn flights(folder: &str) -> Vec<(PathBuf, Vec<String>)> {
    let index = std::fs::read_to_string(data(&format!("{folder}/index.csv"))).unwrap();
    let mut lines = index.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let anchors = header.iter().position(|c| *c == "anchors").unwrap();
    lines
        .map(|l| {
            let fields: Vec<&str> = l.split(',').collect();
            let ids = fields[anchors].split(';').map(str::to_owned).collect();
            (data(&format!("{folder}/{}", fields[0])), ids)
        })
        .collect()
}

fn replayed(rows: &[FlightRow], anchor: &str, mission: &str, kind: &str) -> ReplayOutcome {
    let m =
        Mission::from_toml_with_overrides(mission, &[format!("estimator.kind={kind}")]).unwrap();
    let setup = ReplaySetup {
        anchor: anchor.to_owned(),
        docking: m.docking,
        estimator: m.estimator,
        drift: None,
    };
    replay(rows, &setup).unwrap()
}

#[test]
fn every_flight_recording_replays_within_a_factor_of_least_squares() {
    let judged = [("survey", REALISTIC_3D, 2.5), ("robust", REALISTIC_2D, 4.0)];
    let mut failures = Vec::new();
    let mut replays = 0;
    for folder in ["hanyang-dynamic", "cuhksz-planar"] {
        for (file, anchors) in flights(folder) {
            let rows = recording::parse_flight(&std::fs::read_to_string(&file).unwrap()).unwrap();
            for anchor in &anchors {
                let mut line = format!("{} {anchor}", file.file_name().unwrap().display());
                for (kind, mission, factor) in judged {
                    let outcome = replayed(&rows, anchor, mission, kind);
                    let ls = outcome.least_squares.horizontal_error_m;
                    let last = outcome.last().unwrap().horizontal_error_m;
                    let ratio = last / ls.max(LS_FLOOR_M);
                    line += &format!(" | {kind} {last:.3} (LS {ls:.3}, {ratio:.2}×)");
                    if ratio.is_nan() || ratio > factor {
                        failures.push(format!("{line}: above {factor}×"));
                    }
                    replays += 1;
                }
                println!("{line}");
            }
        }
    }
    assert_eq!(replays, 2 * (8 * 4 + 2 * 8), "every anchor of every flight");
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn least_squares_reference_is_the_folders_own() {
    // The folder README's best-cost LS for flight-LOS_A_1.csv, anchor A3: 0.686 m (0.140 m
    // horizontal); for flight-dyn_mid_t0.csv, a5: 0.289 m (0.280 m).
    for (file, anchor, error_m, horizontal_m) in [
        ("hanyang-dynamic/flight-LOS_A_1.csv", "A3", 0.686, 0.140),
        ("cuhksz-planar/flight-dyn_mid_t0.csv", "a5", 0.289, 0.280),
    ] {
        let rows = recording::parse_flight(&std::fs::read_to_string(data(file)).unwrap()).unwrap();
        let ls = replayed(&rows, anchor, REALISTIC_3D, "survey").least_squares;
        assert!(
            (ls.error_m - error_m).abs() < 0.002,
            "{file}: {}",
            ls.error_m
        );
        assert!(
            (ls.horizontal_error_m - horizontal_m).abs() < 0.002,
            "{file}: {}",
            ls.horizontal_error_m
        );
    }
}

fn estimate(extra: &[&str]) -> (i32, String, String) {
    let recording = data("hanyang-dynamic/flight-LOS_B_3.csv");
    let output = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .arg("estimate")
        .arg("--recording")
        .arg(&recording)
        .args(extra)
        .output()
        .unwrap();
    (
        output.status.code().unwrap(),
        String::from_utf8(output.stdout).unwrap(),
        String::from_utf8(output.stderr).unwrap(),
    )
}

#[test]
fn estimate_json_has_the_final_errors_and_the_reference() {
    let (code, out, err) = estimate(&["--anchor", "A5", "--estimator", "survey", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in [
        "final_anchor_error_m",
        "final_anchor_error_horizontal_m",
        "ls_anchor_error_m",
        "ls_anchor_error_horizontal_m",
    ] {
        assert!(v[key].as_f64().unwrap() >= 0.0, "{key}: {out}");
    }
    assert!(v["final_anchor_error_horizontal_m"].as_f64().unwrap() < 0.3);
    assert!(v["history"].as_array().unwrap().len() > 10);
}

#[test]
fn drift_seed_replays_the_same_drift_for_the_same_seed() {
    let final_of = |extra: &[&str]| {
        let mut args = vec!["--anchor", "A5", "--estimator", "survey", "--json"];
        args.extend_from_slice(extra);
        let (code, out, err) = estimate(&args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        v["final_estimate_m"].clone()
    };
    let drifting = final_of(&["--drift-seed", "4"]);
    assert_eq!(drifting, final_of(&["--drift-seed", "4"]));
    assert_ne!(drifting, final_of(&[]));
}

#[test]
fn an_unknown_anchor_is_invalid_and_lists_the_recordings_anchors() {
    let (code, _, err) = estimate(&["--anchor", "A7"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("\"A7\"") && err.contains("A12, A3, A5, A9"),
        "{err}"
    );
}

#[test]
fn fit_range_model_prints_the_fit_as_json() {
    let output = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .arg("fit-range-model")
        .arg(data("cuhksz-planar/flight-dyn_mid_t0.csv"))
        .arg("--json")
        .output()
        .unwrap();
    assert!(output.status.success());
    let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(v["series"], 8);
    let slope = v["model"]["bias"]["slope"].as_f64().unwrap();
    assert!(slope > 0.0 && slope < 0.03, "{slope}");
}

#[test]
fn estimate_text_ends_with_the_final_errors_and_says_when_there_was_no_estimate() {
    // WHEN the robust estimator is replayed in 3-D on a flat ground-vehicle path
    let (code, out, err) = estimate(&["--anchor", "A5", "--every-s", "60"]);
    assert_eq!(code, 0, "{err}");
    // THEN the report has a line per minute, the final errors beside LS, and the reason
    let rows = out
        .lines()
        .filter(|l| l.starts_with(' ') && l.trim_start().starts_with(char::is_numeric));
    assert_eq!(rows.count(), 5, "{out}");
    assert!(
        out.contains("final: error") && out.contains("least squares:"),
        "{out}"
    );
    assert!(out.contains("no estimate at the end"), "{out}");
    let (_, out, _) = estimate(&["--anchor", "A5", "--dimension", "2"]);
    assert!(!out.contains("no estimate"), "{out}");
}
