//! UWB tag emulator read through its pty by an independent Python decoder.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::time::Duration;
use support::{Sitl, python, run_peer, udp_sink};

#[test]
fn python_decodes_nodeframe2_ranges_that_match_truth_within_noise() {
    let py = python(&["serial"]);
    // The MAVLink side is unused here; it sends to a socket this test holds.
    let (_sink_socket, sink) = udp_sink();
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let link = dir.join(format!("uwb-{}", std::process::id()));
    let link_s = link.to_str().unwrap();
    let sitl = Sitl::start(
        "uwb-nodeframe2",
        &[
            "--udp-remote",
            &sink,
            "--udp-bind",
            "127.0.0.1:0",
            "--landmark-m",
            "5,5,0",
            "--start-m",
            "1,2,0",
            "--uwb-noise-std-m",
            "0.05",
            "--uwb-link",
            link_s,
            "--seed",
            "11",
        ],
    );
    assert_eq!(
        std::fs::read_link(&link).unwrap().to_str().unwrap(),
        sitl.uwb[0].1,
        "--uwb-link points at the printed pty"
    );
    // Vehicle on the ground at (1,2,0), anchor at (5,5,0): 5 m.
    let args = [
        "--device",
        link_s,
        "--truth-m",
        "5.0",
        "--noise-m",
        "0.05",
        "--seconds",
        "2",
    ];
    run_peer(&py, "uwb_nodeframe2.py", &args, Duration::from_secs(30));
}

#[test]
fn uwb_dropout_window_silences_the_tag() {
    let py = python(&["serial"]);
    // The MAVLink side is unused here; it sends to a socket this test holds.
    let (_sink_socket, sink) = udp_sink();
    let sitl = Sitl::start(
        "uwb-dropout",
        &[
            "--udp-remote",
            &sink,
            "--udp-bind",
            "127.0.0.1:0",
            "--uwb-dropout",
            "0:",
        ],
    );
    let device = sitl.uwb[0].1.clone();
    let args = [
        "--device",
        device.as_str(),
        "--expect-silence",
        "--seconds",
        "1",
    ];
    run_peer(&py, "uwb_nodeframe2.py", &args, Duration::from_secs(30));
}
