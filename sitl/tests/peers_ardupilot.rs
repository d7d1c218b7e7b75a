//! ArduPilot personality against independent peers: pymavlink (GUIDED by hand) and MAVSDK.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::time::Duration;
use support::{Sitl, python, run_peer};

fn ardupilot(name: &str, extra: &[&str]) -> Sitl {
    let mut args = vec![
        "--autopilot",
        "ardupilot",
        "--tcp-listen",
        "127.0.0.1:0",
        "--no-uwb",
    ];
    args.extend_from_slice(extra);
    Sitl::start(name, &args)
}

#[test]
fn pymavlink_flies_ardupilot_guided_and_sees_guid_timeout_stop() {
    let py = python(&["pymavlink"]);
    let sitl = ardupilot("ardupilot-pymavlink-flow", &[]);
    let url = format!("tcp:127.0.0.1:{}", sitl.tcp_port());
    run_peer(
        &py,
        "pymavlink_ardupilot.py",
        &["--connect", &url],
        Duration::from_secs(90),
    );
}

#[test]
fn pymavlink_sets_guid_timeout_and_the_copter_stops_after_the_new_timeout() {
    let py = python(&["pymavlink"]);
    let sitl = ardupilot("ardupilot-guid-timeout", &[]);
    let url = format!("tcp:127.0.0.1:{}", sitl.tcp_port());
    let args = ["--connect", url.as_str(), "--scenario", "guid-timeout"];
    run_peer(
        &py,
        "pymavlink_ardupilot.py",
        &args,
        Duration::from_secs(60),
    );
}

#[test]
fn mavproxy_downloads_every_ardupilot_parameter_and_the_empty_mission() {
    let py = python(&["MAVProxy"]);
    let sitl = ardupilot("ardupilot-mavproxy", &[]);
    let url = format!("tcp:127.0.0.1:{}", sitl.tcp_port());
    let args = ["--master", url.as_str(), "--autopilot", "ardupilot"];
    run_peer(&py, "mavproxy_gcs.py", &args, Duration::from_secs(90));
}

#[test]
fn ardupilot_refuses_to_arm_without_a_position_estimate() {
    let py = python(&["pymavlink"]);
    let sitl = ardupilot("ardupilot-no-position", &["--no-position-until-s", "1000"]);
    let url = format!("tcp:127.0.0.1:{}", sitl.tcp_port());
    let args = ["--connect", url.as_str(), "--scenario", "no-position"];
    run_peer(
        &py,
        "pymavlink_ardupilot.py",
        &args,
        Duration::from_secs(60),
    );
}

#[test]
fn mavsdk_flies_ardupilot_guided_velocity_ned() {
    let py = python(&["mavsdk", "pymavlink"]);
    // MAVSDK asks for position rates but not SYS_STATUS; give the port SRn-like rates as an
    // ArduPilot user would (SR0_EXT_STAT etc.) so that health is reported.
    let sitl = ardupilot("ardupilot-mavsdk", &["--ardupilot-sr-hz", "4"]);
    let url = format!("tcpout://127.0.0.1:{}", sitl.tcp_port());
    let args = ["--connect", url.as_str(), "--autopilot", "ardupilot"];
    run_peer(&py, "mavsdk_flow.py", &args, Duration::from_secs(150));
}

/// AUTO mission started by MAV_CMD_MISSION_START, DO_REPOSITION, a GLOBAL_INT target and RC
/// override in LOITER, by pymavlink in one flight at three times real time.
#[test]
fn pymavlink_flies_ardupilot_auto_reposition_global_targets_and_rc_override() {
    let py = python(&["pymavlink"]);
    let sitl = ardupilot("ardupilot-features", &["--speedup", "3"]);
    let url = format!("tcp:127.0.0.1:{}", sitl.tcp_port());
    run_peer(
        &py,
        "pymavlink_ardupilot_features.py",
        &["--connect", &url],
        Duration::from_secs(90),
    );
}
