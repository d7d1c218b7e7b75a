//! MAVLink 2 message signing end to end, with real MAVLink bytes on loopback:
//! - rangedock and the SITL signing with the same key → it docks;
//! - a different key on each side → the SITL obeys nothing (the vehicle never moves), and the
//!   service says so once and counts the drops in every step record (`input.counters`);
//! - pymavlink, the independent implementation, verifies the SITL's signatures (the SITL signs
//!   with rangedock's signing module) and is obeyed with the key, and ignored with a wrong key
//!   or none.
//!
//! The pure rules (timestamps across a restart, replay, key formats) are unit tests in
//! `src/autopilot/signing.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::process::Command;
use std::time::{Duration, Instant, SystemTime};

#[path = "../sitl/tests/support/python.rs"]
mod peers_python;
mod support;

use support::sitl_flight::*;

const KEY_A: &str = "6b1a4e0c2d9f8a7b3c5e6d4f1a2b3c4d5e6f708192a3b4c5d6e7f8091a2b3c4d";
const KEY_B: &str = "0f0e0d0c0b0a09080706050403020100f0e0d0c0b0a090807060504030201000";

fn signing_lines(key: &std::path::Path, timestamp: &std::path::Path) -> String {
    format!(
        "signing_key_file = \"{}\"\nsigning_timestamp_file = \"{}\"",
        key.display(),
        timestamp.display()
    )
}

/// GIVEN rangedock and the SITL (PX4, UDP) with the same key WHEN the service runs THEN it
/// docks, no frame is rejected, and the persisted timestamp is a current one.
#[test]
fn signed_on_both_sides_it_docks() {
    let dir = temp_dir("signing-dock");
    let key = key_file(&dir, "key.hex", format!("{KEY_A}\n").as_bytes());
    let sitl = start_sitl(&dir, "px4", &["--signing-key-file", key.to_str().unwrap()]);
    let stamp = dir.join("signing.timestamp");
    let config = mission_with_autopilot(&dir, &sitl, &signing_lines(&key, &stamp));
    let started = rangedock::autopilot::signing::timestamp_from_unix(
        SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap(),
    );
    let mut run = start_service(&dir, &config);
    let status = run.wait_exit(Duration::from_secs(120));
    let log = run.log();
    assert!(status.success(), "{status}:\n{log}");
    assert!(log.contains("MAVLink signing on"), "{log}");
    assert!(log.contains("docking -> docked"), "{log}");
    assert!(!log.contains("MAVLink signing: dropped"), "{log}");
    let last = *truth_rows(&sitl.truth).last().expect("no truth");
    let error = docking_error(last, [6.0, -3.0, 0.0], 2);
    assert!(error < 0.3, "true docking error {error} m\n{log}");
    for record in records(&dir) {
        let rejected = &record["input"]["counters"]["link_signature_rejected"];
        assert!(rejected.is_null(), "rejections recorded: {record}");
    }
    let persisted: u64 = std::fs::read_to_string(&stamp)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(
        persisted > started,
        "persisted {persisted}, before start {started}"
    );
    assert!(
        !std::fs::read_to_string(dir.join("sitl.log"))
            .unwrap()
            .contains("MAVLink signing: ignoring"),
        "the SITL dropped some of rangedock's frames"
    );
}

/// GIVEN the SITL (ArduPilot, TCP) with key B and rangedock with key A WHEN the service runs
/// for a few seconds THEN the vehicle never moves, the service logs the drop once (not per
/// message) and its step records count the drops.
#[test]
fn with_a_wrong_key_nothing_is_obeyed_and_the_drops_are_logged_and_counted() {
    let dir = temp_dir("signing-wrong-key");
    let sitl_key = key_file(&dir, "sitl.key", &hex(KEY_B));
    let our_key = key_file(&dir, "our.key", &hex(KEY_A));
    let sitl = start_sitl(
        &dir,
        "ardupilot",
        &["--signing-key-file", sitl_key.to_str().unwrap()],
    );
    let stamp = dir.join("signing.timestamp");
    let config = mission_with_autopilot(&dir, &sitl, &signing_lines(&our_key, &stamp));
    let mut run = start_service(&dir, &config);
    run.wait_for("MAVLink signing: dropped", Duration::from_secs(20));
    let t0 = Instant::now();
    // Long enough for the counters line (every 5 s when they change) and several summaries'
    // worth of heartbeats; the vehicle would have taken off within it.
    while t0.elapsed() < Duration::from_secs(6) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = run.terminate(Duration::from_secs(10));
    let log = run.log();
    assert_eq!(
        log.matches("MAVLink signing: dropped a").count(),
        1,
        "the first drop is logged once:\n{log}"
    );
    assert!(log.contains("bad signature"), "the reason is given:\n{log}");
    let rejected: Vec<u64> = records(&dir)
        .iter()
        .filter_map(|r| r["input"]["counters"]["link_signature_rejected"].as_u64())
        .collect();
    assert!(
        rejected.last().copied().unwrap_or(0) > 0,
        "no rejection counted in the step records"
    );
    assert!(log.contains("signature_rejected"), "counters line:\n{log}");
    // The SITL ignored everything rangedock sent: the vehicle stayed where it started.
    let rows = truth_rows(&sitl.truth);
    assert!(rows.len() > 20, "truth too short: {}", rows.len());
    let first = rows[0];
    for row in &rows {
        let moved = (0..3)
            .map(|i| (row[i] - first[i]).abs())
            .fold(0.0, f64::max);
        assert!(moved < 1e-6, "the vehicle moved {moved} m");
    }
    let sitl_log = std::fs::read_to_string(&sitl.log).unwrap();
    assert!(
        sitl_log.contains("MAVLink signing: ignoring"),
        "the SITL did not say it ignored input:\n{sitl_log}"
    );
}

fn hex(text: &str) -> Vec<u8> {
    text.as_bytes().to_vec()
}

fn peer(url: &str, key: &str, expect: &str) -> std::process::Output {
    let observer = ["--observer-key", KEY_A];
    let python = peers_python::python(&["pymavlink"]);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/peers/signing_peer.py");
    let mut child = Command::new(python)
        .arg(script)
        .args(["--connect", url, "--key", key, "--expect", expect])
        .args(if expect == "ignored" {
            &observer[..]
        } else {
            &[]
        })
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "signing_peer.py hung");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

/// GIVEN the SITL (ArduPilot) enforcing signing WHEN pymavlink talks to it with the key, with a
/// wrong key and unsigned THEN pymavlink verifies every SITL signature and is obeyed with the
/// key only.
#[test]
fn pymavlink_verifies_the_sitl_and_is_obeyed_only_with_the_key() {
    let dir = temp_dir("signing-pymavlink");
    let key = key_file(&dir, "key", &hex(KEY_A));
    let sitl = start_sitl(
        &dir,
        "ardupilot",
        &["--signing-key-file", key.to_str().unwrap()],
    );
    let url = format!("tcp:{}", sitl.local);
    for (key, expect) in [(KEY_B, "ignored"), ("none", "ignored"), (KEY_A, "obeyed")] {
        let out = peer(&url, key, expect);
        assert!(
            out.status.success(),
            "pymavlink with key {key}, expected {expect}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}
