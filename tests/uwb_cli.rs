//! `rangedock uwb` against a real pseudo-terminal: what an integrator sees when wiring a tag.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::io::{Read, Write};

use serialport::SerialPort;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The vendor's NodeFrame2 test vector (uwb.md §1.6 (a)): tag 1 ranging anchors 0..3 at
/// 3.179, 5.548, 6.728 and 4.651 m.
const NODE_FRAME2: &str = include_str!("vectors/nlink-nodeframe2.hex");

fn frame() -> Vec<u8> {
    NODE_FRAME2
        .split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect()
}

/// Runs `rangedock uwb ARGS --port PTY` for 3 s while the pty's other end sends garbage, then
/// NodeFrame2 at ~20 Hz; returns whether it succeeded and its stdout.
fn monitor_on_a_pty(args: &[&str]) -> (bool, String) {
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let slave_path = slave.name().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(["uwb", "--protocol", "nlink", "--duration-s", "3"])
        .args(args)
        .arg("--port")
        .arg(&slave_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Garbage first, then frames at ~20 Hz until the monitor exits.
    let done = Arc::new(AtomicBool::new(false));
    let writer = {
        let done = Arc::clone(&done);
        std::thread::spawn(move || {
            let _ = master.write_all(&[0x55, 0x04, 0xff, 0x00, 0x13, 0x37]);
            let bytes = frame();
            while !done.load(Ordering::Relaxed) {
                if master.write_all(&bytes).is_err() {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            drop(slave);
        })
    };
    let mut stdout = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    let status = child.wait().unwrap();
    done.store(true, Ordering::Relaxed);
    writer.join().unwrap();
    (status.success(), stdout)
}

#[test]
fn monitor_prints_live_ranges_per_peer_from_a_pty() {
    let (ok, stdout) = monitor_on_a_pty(&[]);
    assert!(ok, "{stdout}");
    for range in ["3.179", "5.548", "6.728", "4.651"] {
        assert!(
            stdout.contains(range),
            "range {range} missing from:\n{stdout}"
        );
    }
    assert!(stdout.contains("rate_hz"), "{stdout}");
}

#[test]
fn json_monitor_prints_one_object_per_sample_and_periodic_counters() {
    let (ok, stdout) = monitor_on_a_pty(&["--json"]);
    assert!(ok, "{stdout}");
    let objects: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l:?}")))
        .collect();
    let of_type = |t: &str| {
        objects
            .iter()
            .filter(|o| o["type"] == t)
            .collect::<Vec<_>>()
    };
    assert_eq!(of_type("start").len(), 1, "{stdout}");
    assert_eq!(objects[0]["protocol"], "nlink");
    assert!(
        of_type("event").iter().any(|e| e["event"] == "connected"),
        "{stdout}"
    );
    let samples = of_type("sample");
    // ~3 s at 20 Hz of four ranges each.
    assert!(samples.len() >= 4 * 20, "{} samples", samples.len());
    for (peer, range) in [(0, 3.179), (1, 5.548), (2, 6.728), (3, 4.651)] {
        let s = samples
            .iter()
            .find(|s| s["peer"] == peer)
            .unwrap_or_else(|| panic!("no sample of peer {peer}: {stdout}"));
        assert_eq!(s["range_m"].as_f64(), Some(range), "{s}");
        assert_eq!(s["role"], "anchor", "{s}");
        assert!(s["fp_rssi_dbm"].as_f64().is_some(), "{s}");
        assert!(s["t_s"].as_f64().unwrap() > 0.0, "{s}");
    }
    // Samples arrive in time order.
    let times: Vec<f64> = samples.iter().map(|s| s["t_s"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "{times:?}");
    // One counters object per second and one at the end.
    let counters = of_type("counters");
    assert!(counters.len() >= 3, "{stdout}");
    let last = counters.last().unwrap();
    assert!(last["frames"].as_u64().unwrap() >= 20, "{last}");
    assert_eq!(last["peers"].as_array().unwrap().len(), 4, "{last}");
    assert!(
        last["bytes_skipped"].as_u64().unwrap() > 0,
        "the leading garbage is counted: {last}"
    );
}

#[test]
fn monitor_rejects_an_unknown_protocol() {
    let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(["uwb", "--port", "/dev/null", "--protocol", "morse"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr).unwrap().contains("morse"));
}

/// `rangedock-sitl`, built beside `rangedock` by `cargo test --workspace`.
fn sitl_binary() -> std::path::PathBuf {
    let sitl =
        std::path::PathBuf::from(env!("CARGO_BIN_EXE_rangedock")).with_file_name("rangedock-sitl");
    assert!(
        sitl.exists(),
        "{} not built: run the tests with `cargo test --workspace`",
        sitl.display()
    );
    sitl
}

/// A SITL whose vehicle stands 5 m from the anchor (start 0,0,0, landmark 3,4,0) with a tag
/// that reads `bias_m` long; killed on drop.
struct Tag {
    child: std::process::Child,
    pty: String,
    _sink: std::net::UdpSocket,
}

impl Drop for Tag {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn sitl_tag(bias_m: &str) -> Tag {
    use std::io::BufRead;
    let sink = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut child = Command::new(sitl_binary())
        .args(["--autopilot", "px4", "--seed", "3"])
        .args(["--landmark-m", "3,4,0", "--start-m", "0,0,0"])
        .args(["--uwb-noise-std-m", "0.05", "--uwb-outlier-prob", "0.05"])
        .args(["--uwb-range-bias-m", bias_m])
        .args(["--udp-bind", "127.0.0.1:0", "--udp-remote"])
        .arg(sink.local_addr().unwrap().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut pty = None;
    for line in std::io::BufReader::new(stdout)
        .lines()
        .map_while(Result::ok)
    {
        if let Some(rest) = line.strip_prefix("UWB 1 ") {
            pty = rest.split_whitespace().next().map(str::to_owned);
        }
        if line == "READY" {
            break;
        }
    }
    Tag {
        child,
        pty: pty.expect("the SITL printed no UWB line"),
        _sink: sink,
    }
}

fn calibrate(tag: &Tag, extra: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rangedock"))
        .args(["uwb", "--port", &tag.pty, "--calibrate-at-m", "5.0"])
        .args(["--duration-s", "3"])
        .args(extra)
        .output()
        .unwrap();
    (out.status.success(), String::from_utf8(out.stdout).unwrap())
}

#[test]
fn calibration_on_the_sitl_tag_recovers_its_bias_and_prints_the_mission_line() {
    for bias in [0.15, -0.04] {
        let tag = sitl_tag(&bias.to_string());
        let (ok, stdout) = calibrate(&tag, &[]);
        assert!(ok, "{stdout}");
        let line = stdout
            .lines()
            .find(|l| l.starts_with("range_bias_m = "))
            .unwrap_or_else(|| panic!("no mission line in:\n{stdout}"));
        let printed: f64 = line.trim_start_matches("range_bias_m = ").parse().unwrap();
        // ~75 samples of σ = 0.05 m: a standard error of about 6 mm.
        assert!((printed - bias).abs() < 0.025, "{bias}: {stdout}");
        assert!(stdout.contains("[uwb]"), "{stdout}");
        assert!(stdout.contains("rejected as outliers"), "{stdout}");
        // The JSON form says the same, with its uncertainty.
        let (ok, stdout) = calibrate(&tag, &["--json"]);
        assert!(ok, "{stdout}");
        let result: serde_json::Value = stdout
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .find(|o| o["type"] == "calibration")
            .unwrap_or_else(|| panic!("no calibration object in:\n{stdout}"));
        let (b, se) = (
            result["bias_m"].as_f64().unwrap(),
            result["std_error_m"].as_f64().unwrap(),
        );
        assert!(
            (b - bias).abs() < 0.025 && se > 0.002 && se < 0.015,
            "{result}"
        );
        assert!(result["samples"].as_u64().unwrap() >= 40, "{result}");
    }
}

#[test]
fn calibration_without_samples_from_the_anchor_fails() {
    let tag = sitl_tag("0.1");
    let (ok, stdout) = calibrate(&tag, &["--anchor-id", "9", "--duration-s", "1"]);
    assert!(!ok, "{stdout}");
    assert!(!stdout.contains("range_bias_m ="), "{stdout}");
}
