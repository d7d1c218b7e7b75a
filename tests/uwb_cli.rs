//! `rangedock uwb` against a real pseudo-terminal: what an integrator sees when wiring a tag.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::io::{Read, Write};

use serialport::SerialPort;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The vendor's NodeFrame2 test vector (uwb.md §1.6 (a)): tag 1 ranging anchors 0..3 at
/// 3.179, 5.548, 6.728 and 4.651 m.
const NODE_FRAME2: &str =
    "55 04 ac 00 02 01 ba 66 1d 00 06 09 ff de 0a 00 df ff ff e8 03 00 fa ff ff 1a 00 00
00 00 00 c0 12 00 00 00 00 00 00 00 27 ac e2 3c 56 ed 1c 3c d2 70 3b bd 32 57 66 3e
3b cb 1b 41 93 70 61 bd 25 b2 6b 41 a1 22 6c 41 da da 6b 41 6d 23 e9 23 70 dd db f7
30 3f 5f d6 31 3f ba 81 1e 3e 47 69 e2 bd 91 9b 40 40 c5 23 00 00 40 40 5c d5 1c 00
00 00 1d 00 6d 13 04 01 00 6b 0c 00 b1 9f a6 66 1d 00 16 45 01 01 ac 15 00 b4 a1 a6
66 1d 00 d3 01 01 02 48 1a 00 ca 9f a6 66 1d 00 38 ba 01 03 2b 12 00 c6 a0 a6 66 1d
00 64 40 25";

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
