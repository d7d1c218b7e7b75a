//! PX4 personality against independent peers: pymavlink by hand and MAVSDK-Python.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::time::Duration;
use support::{Sitl, free_udp_port, python, run_peer};

fn px4(name: &str, extra: &[&str]) -> (Sitl, u16) {
    let port = free_udp_port();
    let remote = format!("127.0.0.1:{port}");
    let mut args = vec![
        "--autopilot",
        "px4",
        "--udp-remote",
        &remote,
        "--udp-bind",
        "127.0.0.1:0",
        "--no-uwb",
    ];
    args.extend_from_slice(extra);
    (Sitl::start(name, &args), port)
}

#[test]
fn pymavlink_flies_px4_offboard_and_sees_offboard_loss_hold() {
    let Some(py) = python(&["pymavlink"]) else {
        return;
    };
    let (_sitl, port) = px4("px4-pymavlink-flow", &[]);
    let url = format!("udpin:127.0.0.1:{port}");
    run_peer(
        &py,
        "pymavlink_px4.py",
        &["--connect", &url],
        Duration::from_secs(90),
    );
}

#[test]
fn px4_refuses_to_arm_without_a_position_estimate() {
    let Some(py) = python(&["pymavlink"]) else {
        return;
    };
    let (_sitl, port) = px4("px4-no-position", &["--no-position-until-s", "1000"]);
    let url = format!("udpin:127.0.0.1:{port}");
    let args = ["--connect", url.as_str(), "--scenario", "no-position"];
    run_peer(&py, "pymavlink_px4.py", &args, Duration::from_secs(60));
}

#[test]
fn px4_disarms_when_not_taking_off_within_ten_seconds() {
    let Some(py) = python(&["pymavlink"]) else {
        return;
    };
    let (_sitl, port) = px4("px4-preflight-disarm", &["--speedup", "4"]);
    let url = format!("udpin:127.0.0.1:{port}");
    let args = ["--connect", url.as_str(), "--scenario", "preflight-disarm"];
    run_peer(&py, "pymavlink_px4.py", &args, Duration::from_secs(60));
}

#[test]
fn mavsdk_flies_px4_offboard_velocity_ned() {
    let Some(py) = python(&["mavsdk", "pymavlink"]) else {
        return;
    };
    let (_sitl, port) = px4("px4-mavsdk", &[]);
    let url = format!("udpin://127.0.0.1:{port}");
    let grpc = support::free_tcp_port().to_string();
    let args = [
        "--connect",
        url.as_str(),
        "--autopilot",
        "px4",
        "--grpc-port",
        &grpc,
    ];
    run_peer(&py, "mavsdk_flow.py", &args, Duration::from_secs(150));
}
