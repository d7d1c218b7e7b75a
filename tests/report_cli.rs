//! `rangedock report` on a real recorded step log (a PX4 SITL flight), run as the binary.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn golden() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/sitl-px4-dock.steps.jsonl")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rangedock-report-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn report(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .arg("report")
        .args(args)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn the_recorded_px4_flight_is_summarised_and_drawn() {
    let dir = temp_dir("golden");
    let svg = dir.join("flight.svg");
    let out = report(&[golden().as_os_str(), "--plot".as_ref(), svg.as_os_str()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    for expected in [
        "38.2 s, 383 records",
        "engaging 1.2–8.0 s (6.8 s)",
        "docking 8.0–27.5 s (19.5 s)",
        "docked at 27.5 s, 19.5 s after docking began",
        "ξ = 0.035 m",
        "failsafes: none",
        "UWB: 956 frames, 0 errors",
        "MAVLink: 1959 received, 0 parse errors",
        "plot: ",
    ] {
        assert!(stdout.contains(expected), "{expected:?} missing:\n{stdout}");
    }
    let drawing = std::fs::read_to_string(&svg).unwrap();
    assert!(drawing.starts_with("<svg"), "{}", &drawing[..100]);
    for label in [
        "flown path, local frame (m)",
        "engage point (docking began)",
        "final estimated docking point",
        "range to the anchor (m)",
        "estimate error (m, log scale)",
        "commanded (setpoint sent)",
        "measured (autopilot)",
        "docking: 19.5 s",
    ] {
        assert!(drawing.contains(label), "{label:?} not drawn");
    }
    // The path and three time panels are long polylines, not a handful of points.
    let longest = drawing
        .split("<polyline")
        .skip(1)
        .map(|p| {
            p.split("points=\"")
                .nth(1)
                .map_or(0, |q| q.split(' ').count())
        })
        .max()
        .unwrap_or(0);
    assert!(longest > 150, "longest polyline has {longest} points");
}

#[test]
fn the_json_summary_has_the_phases_in_order_and_the_counters() {
    let out = report(&[golden().as_os_str(), "--json".as_ref()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let phases: Vec<&str> = v["phases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["phase"].as_str().unwrap())
        .collect();
    assert_eq!(
        phases,
        [
            "wait_vehicle",
            "wait_ranges",
            "ready",
            "engaging",
            "docking",
            "docked",
            "landing"
        ]
    );
    assert!(
        (v["docked_at_s"].as_f64().unwrap() - 27.5).abs() < 0.01,
        "{v}"
    );
    assert_eq!(v["counters"]["uwb_frames"], 956);
    // The estimated docking point when docked is p − q̂ of the first "docked" record ...
    let docked: serde_json::Value = std::fs::read_to_string(golden())
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|r| r["phase"] == "docked")
        .unwrap();
    let p = v["docking_point_m"].as_array().unwrap();
    for k in 0..3 {
        let expected = docked["p_m"][k].as_f64().unwrap() - docked["q_hat_m"][k].as_f64().unwrap();
        assert!((p[k].as_f64().unwrap() - expected).abs() < 1e-9, "{v}");
    }
    // ... next to the SITL's (5, 5) + (6, −3).
    let (n, e) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
    assert!(((n - 11.0).powi(2) + (e - 2.0).powi(2)).sqrt() < 0.1, "{v}");
    assert!(v["plot"].is_null(), "no --plot, no plot: {v}");
}

#[test]
fn a_last_line_cut_short_by_a_killed_service_is_skipped() {
    let dir = temp_dir("truncated");
    let log = dir.join("cut.steps.jsonl");
    let full = std::fs::read_to_string(golden()).unwrap();
    // Cut in the middle of the last record, as a SIGKILL between two writes leaves it.
    let body = full.trim_end();
    let last_start = body.rfind('\n').unwrap() + 1;
    std::fs::write(&log, &body[..last_start + (body.len() - last_start) / 2]).unwrap();
    let out = report(&[log.as_os_str()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert!(
        stdout.contains("382 records (last line cut short: skipped)"),
        "{stdout}"
    );
}

#[test]
fn a_malformed_line_is_an_error_naming_its_line_never_a_panic() {
    let dir = temp_dir("malformed");
    let full = std::fs::read_to_string(golden()).unwrap();
    let mut lines: Vec<&str> = full.lines().collect();
    lines[49] = r#"{"t_s": 4.8, "phase": "#;
    let log = dir.join("bad.steps.jsonl");
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let out = report(&[log.as_os_str()]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("bad.steps.jsonl:50: not a step record"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");

    // A complete last line of the wrong shape is not a cut-short one: still an error.
    let mut lines: Vec<&str> = full.lines().collect();
    let last = lines.len();
    *lines.last_mut().unwrap() = r#"{"t_s": 30.0, "phase": 7}"#;
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let out = report(&[log.as_os_str()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains(&format!(":{last}: not a step record")),
        "{}",
        text(&out.stderr)
    );

    // Not a step log at all.
    std::fs::write(&log, "t_s,vehicle,n_m,e_m,d_m\n0,1,0,0,0\n").unwrap();
    let out = report(&[log.as_os_str()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains(":1: not a step-log header"),
        "{}",
        text(&out.stderr)
    );
}

/// A truth CSV in the SITL's format, built from the positions the autopilot reported during
/// the recorded flight and shifted by `bias_m` north, as if its estimate had been off by that.
fn truth_from_log(path: &Path, bias_m: f64) {
    let mut csv = String::from("t_s,vehicle,n_m,e_m,d_m\n");
    for line in std::fs::read_to_string(golden()).unwrap().lines().skip(1) {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        for e in v["input"]["events"].as_array().unwrap() {
            if let Some(p) = e["event"].get("Position") {
                let t = p["time_boot_ms"].as_f64().unwrap() / 1000.0;
                let q = p["position_m"].as_array().unwrap();
                let q: Vec<f64> = q.iter().map(|x| x.as_f64().unwrap()).collect();
                csv.push_str(&format!("{t},1,{},{},{}\n", q[0] + bias_m, q[1], q[2]));
            }
        }
    }
    std::fs::write(path, csv).unwrap();
}

#[test]
fn with_the_sitl_truth_the_true_errors_are_reported_and_drawn() {
    let dir = temp_dir("truth");
    let truth = dir.join("truth.csv");
    truth_from_log(&truth, 0.5);
    let svg = dir.join("flight.svg");
    let out = report(&[
        golden().as_os_str(),
        "--truth".as_ref(),
        truth.as_os_str(),
        "--landmark-m".as_ref(),
        "5,5,0".as_ref(),
        "--plot".as_ref(),
        svg.as_os_str(),
        "--json".as_ref(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The truth CSV starts 0.5 m north, so the local frame's true docking point is
    // (11, 2) − (0.5, 0): the vehicle, docked near (11, 2), is ≈ 0.5 m from it.
    let docked = v["truth"]["docked_error_m"].as_f64().unwrap();
    assert!((docked - 0.5).abs() < 0.1, "{v}");
    let estimate = v["truth"]["docked_estimate_error_m"].as_f64().unwrap();
    assert!((estimate - 0.5).abs() < 0.1, "{v}");
    let drawing = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "true path (SITL)",
        "true docking point (SITL)",
        "true error of the estimated docking point",
    ] {
        assert!(drawing.contains(label), "{label:?} not drawn");
    }

    // The golden mission has no [sim] landmark: without --landmark-m the truth cannot be used.
    let out = report(&[golden().as_os_str(), "--truth".as_ref(), truth.as_os_str()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("--landmark-m"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn the_library_call_for_the_demo_writes_the_plot_and_returns_the_summary() {
    let dir = temp_dir("library");
    let svg = dir.join("demo-flight.svg");
    let summary = rangedock::report::flight::plot_flight(&golden(), &svg).unwrap();
    assert_eq!(summary.plot.as_deref(), Some(svg.as_path()));
    assert!(std::fs::metadata(&svg).unwrap().len() > 10_000);
    assert_eq!(summary.records, 383);
    assert!(
        summary.to_string().contains("docked at 27.5 s"),
        "{summary}"
    );
    let missing = rangedock::report::flight::plot_flight(&dir.join("nope.jsonl"), &svg);
    assert!(matches!(
        missing,
        Err(rangedock::report::flight::FlightReportError::Read { .. })
    ));
}

/// A demo flight (`rangedock demo`: PX4 SITL, anchor at (5, 5, 0), x* = (6, −3)) recorded with
/// the SITL's own `--truth-out`, by a rangedock that logs the estimator's std.
#[test]
fn a_recorded_demo_flight_is_judged_against_its_own_truth() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    let (log, truth) = (
        root.join("sitl-px4-demo.steps.jsonl"),
        root.join("sitl-px4-demo.truth.csv"),
    );
    let dir = temp_dir("demo");
    let svg = dir.join("flight.svg");
    let out = report(&[
        log.as_os_str(),
        "--truth".as_ref(),
        truth.as_os_str(),
        "--landmark-m".as_ref(),
        "5,5,0".as_ref(),
        "--plot".as_ref(),
        svg.as_os_str(),
        "--json".as_ref(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The demo judges docking by the last truth row against (5, 5) + (6, −3); so must we.
    let last = std::fs::read_to_string(&truth).unwrap();
    let last: Vec<f64> = last
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let expected = ((last[2] - 11.0).powi(2) + (last[3] - 2.0).powi(2)).sqrt();
    let final_error = v["truth"]["final_error_m"].as_f64().unwrap();
    assert!(
        (final_error - expected).abs() < 1e-6,
        "{final_error} vs {expected}"
    );
    assert!(
        v["truth"]["docked_estimate_error_m"].as_f64().unwrap() < 0.05,
        "{v}"
    );
    let std = v["docked_std_m"].as_f64().unwrap();
    assert!(std > 0.0 && std < 0.1, "{v}");
    let drawing = std::fs::read_to_string(&svg).unwrap();
    assert!(drawing.contains("estimator std of the anchor estimate"));
}
