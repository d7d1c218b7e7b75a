//! rangedock operated from a ground station end to end: an independent ground station
//! (pymavlink, `tests/peers/gcs.py`) on the ArduPilot SITL's TCP port reaches rangedock
//! (component 191) through the autopilot's routing, lists and sets its parameters, watches its
//! telemetry, starts it with `engage = "gcs"`, pauses, continues and aborts it; a refused value
//! keeps the old one, an unpermitted sender is ignored, and an accepted value persists across a
//! restart.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

#[path = "../sitl/tests/support/python.rs"]
mod peers_python;
use peers_python::python;
mod support;
use support::sitl_flight::*;

/// A SITL of `autopilot` with a ground-station port, and the pymavlink URL that reaches it:
/// ArduPilot's TCP port (its clients are its MAVLink ports), PX4's ground-station UDP link.
fn sitl_with_gcs_port(dir: &Path, autopilot: &str) -> (Sitl, String) {
    if autopilot == "ardupilot" {
        let sitl = start_sitl(dir, autopilot, &[]);
        let url = format!("tcp:{}", sitl.local);
        return (sitl, url);
    }
    let port = free_udp_port();
    let remote = format!("127.0.0.1:{port}");
    let sitl = start_sitl(
        dir,
        autopilot,
        &["--gcs-udp-remote", &remote, "--gcs-udp-bind", "127.0.0.1:0"],
    );
    (sitl, format!("udpin:{remote}"))
}

/// Runs the peer script `tests/peers/NAME` with an interpreter that has `module`; its printed
/// lines (the run must succeed).
fn run_peer(name: &str, module: &str, args: &[&str]) -> Vec<String> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/peers")
        .join(name);
    let out = Command::new(python(&[module]))
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{name} failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    stdout.lines().map(str::to_owned).collect()
}

/// The ground station (pymavlink) at `url` with `args`.
fn ground_station(url: &str, args: &[&str]) -> Vec<String> {
    let mut all = vec!["--url", url];
    all.extend_from_slice(args);
    run_peer("gcs.py", "pymavlink", &all)
}

/// The line starting with `prefix ` (its rest).
fn line<'a>(lines: &'a [String], prefix: &str) -> &'a str {
    lines
        .iter()
        .find_map(|l| l.strip_prefix(&format!("{prefix} ")))
        .unwrap_or_else(|| panic!("no `{prefix}` line in {lines:#?}"))
}

/// `name=value` of the parameter list line.
fn listed(lines: &[String], name: &str) -> f64 {
    line(lines, "PARAMS")
        .split_whitespace()
        .find_map(|kv| kv.strip_prefix(&format!("{name}=")))
        .unwrap_or_else(|| panic!("{name} not listed"))
        .parse()
        .unwrap()
}

fn gcs_mission(dir: &Path, sitl: &Sitl) -> PathBuf {
    let config = mission(dir, sitl, MISSION_2D);
    let text = std::fs::read_to_string(&config).unwrap().replace(
        "engage = \"auto\"",
        "engage = \"gcs\"\ngcs_system_ids = [255]",
    );
    std::fs::write(&config, text).unwrap();
    config
}

/// The fastest horizontal setpoint the step log shows (m/s).
fn fastest_setpoint(dir: &Path) -> f64 {
    records(dir)
        .iter()
        .filter_map(|r| r["sent_m_s"].as_array().cloned())
        .map(|v| v[0].as_f64().unwrap().hypot(v[1].as_f64().unwrap()))
        .fold(0.0, f64::max)
}

#[test]
fn a_ground_station_sets_starts_pauses_and_aborts_rangedock_through_ardupilot() {
    operate_from_the_ground_station("ardupilot");
}

#[test]
fn a_ground_station_sets_starts_pauses_and_aborts_rangedock_through_px4() {
    operate_from_the_ground_station("px4");
}

fn operate_from_the_ground_station(autopilot: &str) {
    let dir = temp_dir(&format!("gcs-{autopilot}"));
    let (sitl, url) = sitl_with_gcs_port(&dir, autopilot);
    let config = gcs_mission(&dir, &sitl);
    let mission_text = std::fs::read_to_string(&config).unwrap();
    let mut run = start_service(&dir, &config);
    run.wait_for("wait_ranges -> ready", Duration::from_secs(30));
    let lines = ground_station(
        &url,
        &[
            "--autopilot",
            autopilot,
            "--set",
            "RD_SPEED_MAX=0.5",
            "--set",
            "RD_FENCE_M=-1",
            "--fly",
            "--foreign-system",
            "42",
        ],
    );
    eprintln!("ground station: {lines:#?}");
    // The whole list, with the mission's values.
    let count: usize = line(&lines, "PARAMS")
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(count >= 20, "{count} parameters");
    assert_eq!(listed(&lines, "RD_SPEED_MAX"), 0.75);
    assert_eq!(listed(&lines, "RD_ENGAGE"), 2.0);
    // Accepted, and refused with the old value kept.
    assert!(
        lines.contains(&"SET RD_SPEED_MAX 0.5".to_owned()),
        "{lines:#?}"
    );
    assert!(
        lines.contains(&"SET RD_FENCE_M 50".to_owned()),
        "{lines:#?}"
    );
    assert!(
        run.log().contains("RD_FENCE_M = -1 refused"),
        "{}",
        run.log()
    );
    let hz: f64 = line(&lines, "TELEMETRY").parse().unwrap();
    assert!((4.0..=6.0).contains(&hz), "telemetry at {hz} Hz");
    // System 42 is not permitted: no answer at all; the ground station's start is accepted.
    assert!(
        lines.contains(&"ACK 31010 none 42".to_owned()),
        "{lines:#?}"
    );
    assert!(lines.contains(&"ACK 31010 0 255".to_owned()), "{lines:#?}");
    assert!(lines.contains(&"PHASE 4".to_owned()) && lines.contains(&"PHASE 5".to_owned()));
    assert_eq!(
        lines.iter().filter(|l| *l == "ACK 31012 0 255").count(),
        2,
        "{lines:#?}"
    );
    assert!(lines.contains(&"ACK 31011 0 255".to_owned()), "{lines:#?}");
    // on_abort (BRAKE, PX4 Hold) within a second of the ACK (T = 0.1 s; the autopilot reports
    // its mode in its next heartbeat).
    let aborted_s: f64 = line(&lines, "ABORTED").parse().unwrap();
    assert!(aborted_s < 1.5, "BRAKE {aborted_s} s after the ACK");
    run.wait_exit(Duration::from_secs(20));
    assert!(
        run.log().contains("mission ended: aborted: operator"),
        "{}",
        run.log()
    );
    // The set value flew: no setpoint above 0.5 m/s (the mission's bound is 0.75).
    let fastest = fastest_setpoint(&dir);
    assert!(
        fastest > 0.1 && fastest <= 0.5 + 1e-9,
        "fastest setpoint {fastest} m/s"
    );
    // … and persists: the overlay beside the mission, read back by the next start.
    let overlay = std::fs::read_to_string(dir.join("mission.params.toml")).unwrap();
    assert!(
        overlay.contains("mission.max_speed_m_s = 0.5\n"),
        "{overlay}"
    );
    assert!(!overlay.contains("max_distance_m"), "{overlay}");
    let mut again = start_service(&dir, &config);
    again.wait_for("1 parameter(s) from", Duration::from_secs(10));
    if autopilot == "ardupilot" {
        // (The PX4 personality's onboard link stays latched to the first service's port, as
        // PX4's does: the restarted one is not heard there, so only ArduPilot lists again.)
        again.wait_for("wait_ranges -> ready", Duration::from_secs(30));
        let lines = ground_station(&url, &[]);
        assert_eq!(listed(&lines, "RD_SPEED_MAX"), 0.5);
    }
    // The mission file itself is never rewritten.
    assert_eq!(std::fs::read_to_string(&config).unwrap(), mission_text);
}

/// MAVProxy's console script against the SITL's ground-station port.
fn mavproxy(url: &str, set: &str) -> Vec<String> {
    run_peer(
        "mavproxy_params.py",
        "MAVProxy",
        &["--master", url, "--set", set],
    )
}

/// MAVProxy, unchanged (`--target-component 191`), lists every rangedock parameter through the
/// SITL's ground-station port, sets one, and the next start flies with it.
fn mavproxy_fetches_and_sets(autopilot: &str) {
    let dir = temp_dir(&format!("mavproxy-{autopilot}"));
    let (sitl, url) = sitl_with_gcs_port(&dir, autopilot);
    let config = gcs_mission(&dir, &sitl);
    let mut run = start_service(&dir, &config);
    run.wait_for("wait_ranges -> ready", Duration::from_secs(30));
    let lines = mavproxy(&url, "RD_SPEED_MAX=0.6");
    let mission = rangedock::mission::Mission::load(&config).unwrap();
    let expected: Vec<&str> = rangedock::mission::params::applicable(&mission)
        .iter()
        .map(|p| p.name)
        .collect();
    assert_eq!(line(&lines, "PARAMS"), expected.len().to_string());
    let mut names: Vec<&str> = line(&lines, "NAMES").split_whitespace().collect();
    names.sort_unstable();
    let mut sorted = expected.clone();
    sorted.sort_unstable();
    assert_eq!(names, sorted);
    let shown = line(&lines, "SHOW").strip_prefix("RD_SPEED_MAX ").unwrap();
    // MAVProxy prints the float32 as a double: 0.6000000238418579.
    assert!(
        (shown.parse::<f64>().unwrap() - 0.6).abs() < 1e-6,
        "shown {shown}"
    );
    assert!(
        run.log().contains("RD_SPEED_MAX = 0.6: applies now"),
        "{}",
        run.log()
    );
    run.terminate(Duration::from_secs(10));
    let mut again = start_service(&dir, &config);
    again.wait_for("mission.max_speed_m_s=0.6", Duration::from_secs(10));
}

#[test]
fn mavproxy_fetches_and_sets_rangedocks_parameters_through_ardupilot() {
    mavproxy_fetches_and_sets("ardupilot");
}

#[test]
fn mavproxy_fetches_and_sets_rangedocks_parameters_through_px4() {
    mavproxy_fetches_and_sets("px4");
}
