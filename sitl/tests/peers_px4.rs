//! PX4 personality against independent peers: pymavlink by hand and MAVSDK-Python.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::time::Duration;
use support::{Peer, Sitl, python, udp_sink};

/// Starts `script` listening on a UDP port it binds itself (`udpin:…:0`), then a PX4 SITL that
/// sends there, and waits for the script to pass.
fn px4_to_listening_peer(py: &str, name: &str, args: &[&str], extra: &[&str]) {
    let mut peer_args = vec!["--connect", "udpin:127.0.0.1:0"];
    peer_args.extend_from_slice(args);
    let peer = Peer::spawn(py, "pymavlink_px4.py", &peer_args);
    let port = peer.wait_line("LISTENING ", Duration::from_secs(30));
    let remote = format!("127.0.0.1:{port}");
    let mut sitl_args = vec![
        "--autopilot",
        "px4",
        "--udp-remote",
        &remote,
        "--udp-bind",
        "127.0.0.1:0",
        "--no-uwb",
    ];
    sitl_args.extend_from_slice(extra);
    let _sitl = Sitl::start(name, &sitl_args);
    peer.finish(Duration::from_secs(90));
}

#[test]
fn pymavlink_flies_px4_offboard_and_sees_offboard_loss_hold() {
    let py = python(&["pymavlink"]);
    px4_to_listening_peer(&py, "px4-pymavlink-flow", &[], &[]);
}

#[test]
fn px4_refuses_to_arm_without_a_position_estimate() {
    let py = python(&["pymavlink"]);
    let extra = ["--no-position-until-s", "1000"];
    px4_to_listening_peer(
        &py,
        "px4-no-position",
        &["--scenario", "no-position"],
        &extra,
    );
}

#[test]
fn px4_disarms_when_not_taking_off_within_ten_seconds() {
    let py = python(&["pymavlink"]);
    let args = ["--scenario", "preflight-disarm"];
    px4_to_listening_peer(&py, "px4-preflight-disarm", &args, &["--speedup", "4"]);
}

/// A PX4 SITL for a peer that connects out to it (PX4 latches onto the first peer that talks
/// to it); until then the simulator sends to a sink held in the returned tuple. Returns the
/// simulator's bound address.
fn px4_for_connecting_peer(name: &str) -> (std::net::UdpSocket, Sitl, String) {
    px4_for_connecting_peer_with(name, &[])
}

/// [`px4_for_connecting_peer`] with `extra` simulator arguments.
fn px4_for_connecting_peer_with(name: &str, extra: &[&str]) -> (std::net::UdpSocket, Sitl, String) {
    let (sink, sink_addr) = udp_sink();
    let mut args = vec![
        "--autopilot",
        "px4",
        "--udp-remote",
        &sink_addr,
        "--udp-bind",
        "127.0.0.1:0",
        "--no-uwb",
    ];
    args.extend_from_slice(extra);
    let sitl = Sitl::start(name, &args);
    let bound = sitl.mavlink[0].2.to_string();
    (sink, sitl, bound)
}

#[test]
fn mavsdk_flies_px4_offboard_velocity_ned() {
    let py = python(&["mavsdk", "pymavlink"]);
    let (_sink, _sitl, bound) = px4_for_connecting_peer("px4-mavsdk");
    let url = format!("udpout://{bound}");
    let args = ["--connect", url.as_str(), "--autopilot", "px4"];
    support::run_peer(&py, "mavsdk_flow.py", &args, Duration::from_secs(150));
}

#[test]
fn mavsdk_set_takeoff_altitude_is_the_altitude_px4_takes_off_to() {
    let py = python(&["mavsdk", "pymavlink"]);
    let (_sink, _sitl, bound) = px4_for_connecting_peer("px4-mavsdk-takeoff-alt");
    let url = format!("udpout://{bound}");
    let args = [
        "--connect",
        &url,
        "--autopilot",
        "px4",
        "--takeoff-alt",
        "3.0",
    ];
    support::run_peer(&py, "mavsdk_flow.py", &args, Duration::from_secs(150));
}

#[test]
fn mavproxy_downloads_every_px4_parameter_and_the_empty_mission() {
    let py = python(&["MAVProxy"]);
    let (_sink, _sitl, bound) = px4_for_connecting_peer("px4-mavproxy");
    let url = format!("udpout:{bound}");
    let args = ["--master", url.as_str(), "--autopilot", "px4"];
    support::run_peer(&py, "mavproxy_gcs.py", &args, Duration::from_secs(90));
}

/// The ground-station features beyond take-off and offboard velocity, through MAVSDK in one
/// flight at three times real time: GPS and IMU telemetry, a mission, goto, orbit, offboard
/// attitude, manual control and its loss, follow-me, the log list, GPS failure injection.
#[test]
fn mavsdk_flies_px4_missions_goto_orbit_attitude_sticks_follow_me_and_failures() {
    let py = python(&["mavsdk", "pymavlink"]);
    let (_sink, _sitl, bound) =
        px4_for_connecting_peer_with("px4-mavsdk-features", &["--speedup", "3"]);
    let url = format!("udpout://{bound}");
    let args = ["--connect", url.as_str()];
    support::run_peer(&py, "mavsdk_features.py", &args, Duration::from_secs(150));
}
