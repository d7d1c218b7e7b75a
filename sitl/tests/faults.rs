//! Fault injection seen from a rust-mavlink client over real loopback UDP.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod support;

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader};
use support::Sitl;

/// A UDP "GCS" socket that the simulator sends to.
fn listener() -> (UdpSocket, String) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    let addr = socket.local_addr().unwrap().to_string();
    (socket, addr)
}

/// Receives messages until `deadline`, calling `f` on each; stops early when `f` is true.
fn receive_until(
    socket: &UdpSocket,
    deadline: Duration,
    mut f: impl FnMut(&MavHeader, &MavMessage, Duration) -> bool,
) -> bool {
    let start = Instant::now();
    let mut buf = [0u8; 2048];
    while start.elapsed() < deadline {
        let Ok(n) = socket.recv(&mut buf) else {
            continue;
        };
        let mut reader = MavlinkReader::new(&buf[..n]);
        while let Ok((h, m)) = reader.read_any_message::<MavMessage>() {
            if f(&h, &m, start.elapsed()) {
                return true;
            }
        }
    }
    false
}

fn start(name: &str, remote: &str, extra: &[&str]) -> Sitl {
    let mut args = vec![
        "--udp-remote",
        remote,
        "--udp-bind",
        "127.0.0.1:0",
        "--no-uwb",
    ];
    args.extend_from_slice(extra);
    Sitl::start(name, &args)
}

#[test]
fn reboot_goes_silent_then_boots_fresh() {
    let (socket, remote) = listener();
    let _sitl = start(
        "fault-reboot",
        &remote,
        &["--reboot-at-s", "1.5", "--reboot-silence-s", "1.5"],
    );
    // WHEN the reboot fault fires THEN heartbeats stop for about the silence …
    let mut last_heartbeat: Option<Duration> = None;
    let mut longest_gap = Duration::ZERO;
    let mut boot_ms_after_gap = None;
    receive_until(&socket, Duration::from_secs(6), |_, m, t| {
        if let MavMessage::HEARTBEAT(_) = m {
            if let Some(prev) = last_heartbeat {
                longest_gap = longest_gap.max(t - prev);
            }
            last_heartbeat = Some(t);
        }
        if let MavMessage::ATTITUDE(a) = m
            && longest_gap > Duration::from_secs(1)
            && boot_ms_after_gap.is_none()
        {
            boot_ms_after_gap = Some(a.time_boot_ms);
        }
        false
    });
    assert!(
        longest_gap >= Duration::from_millis(1400) && longest_gap <= Duration::from_millis(3200),
        "heartbeat gap {longest_gap:?}"
    );
    // … and the fresh boot restarts time_boot_ms.
    let boot_ms = boot_ms_after_gap.expect("telemetry after the reboot");
    assert!(boot_ms < 1500, "time_boot_ms {boot_ms} after reboot");
}

#[test]
fn packet_loss_drops_about_the_configured_share_of_frames() {
    let (socket, remote) = listener();
    let _sitl = start(
        "fault-loss",
        &remote,
        &["--mavlink-loss-pct", "50", "--seed", "4"],
    );
    let mut count = 0u32;
    receive_until(&socket, Duration::from_secs(3), |_, m, t| {
        if matches!(m, MavMessage::LOCAL_POSITION_NED(_)) && t > Duration::from_secs(1) {
            count += 1;
        }
        false
    });
    // 30 Hz for 2 s = 60 frames; half of them lost.
    assert!(
        (18..=42).contains(&count),
        "{count} LOCAL_POSITION_NED in 2 s"
    );
}

#[test]
fn estimate_jump_shifts_the_reported_local_position() {
    let (socket, remote) = listener();
    let _sitl = start(
        "fault-jump",
        &remote,
        &[
            "--estimate-jump-at-s",
            "1.0",
            "--estimate-jump-m",
            "2,-1,0",
            "--pos-white-std-m",
            "0",
            "--pos-drift-m-per-sqrt-s",
            "0",
        ],
    );
    let mut before = None;
    let jumped = receive_until(&socket, Duration::from_secs(4), |_, m, _| {
        if let MavMessage::LOCAL_POSITION_NED(p) = m {
            if p.time_boot_ms < 900 {
                before = Some((p.x, p.y));
            } else if p.time_boot_ms > 1100 {
                let (x0, y0) = before.expect("a position before the jump");
                assert!((p.x - x0 - 2.0).abs() < 1e-3, "x {x0} → {}", p.x);
                assert!((p.y - y0 + 1.0).abs() < 1e-3, "y {y0} → {}", p.y);
                return true;
            }
        }
        false
    });
    assert!(jumped, "no position after the jump");
}

#[test]
fn help_documents_every_flag() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rangedock-sitl"))
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8(out.stdout).unwrap();
    for flag in [
        "--autopilot",
        "--vehicles",
        "--landmark-m",
        "--start-m",
        "--uwb-link",
        "--config",
        "--seed",
        "--speedup",
        "--mavlink-loss-pct",
        "--uwb-dropout",
        "--reboot-at-s",
        "--estimate-jump-at-s",
        "--uwb-stuck",
    ] {
        assert!(help.contains(flag), "--help lacks {flag}");
    }
}
