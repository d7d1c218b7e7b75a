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

/// Receives messages, calling `f` on each, until `f` returns true (→ true) or `timeout` of wall
/// time passes (→ false). The timeout only bounds the test; every assertion is made on
/// simulated time carried by the messages, or on the order in which they arrive.
fn receive_until(
    socket: &UdpSocket,
    timeout: Duration,
    mut f: impl FnMut(&MavHeader, &MavMessage) -> bool,
) -> bool {
    let deadline = Instant::now() + timeout;
    let mut buf = [0u8; 2048];
    while Instant::now() < deadline {
        let Ok(n) = socket.recv(&mut buf) else {
            continue;
        };
        let mut reader = MavlinkReader::new(&buf[..n]);
        while let Ok((h, m)) = reader.read_any_message::<MavMessage>() {
            if f(&h, &m) {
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
    // At 4× speed: nothing below depends on how fast the simulation runs.
    let _sitl = start(
        "fault-reboot",
        &remote,
        &[
            "--reboot-at-s",
            "1.5",
            "--reboot-silence-s",
            "1.5",
            "--speedup",
            "4",
        ],
    );
    // ATTITUDE (100 Hz) carries time since boot; HOME_POSITION.time_usec the simulation clock.
    let mut last_before_ms = None;
    let mut first_after_ms = None;
    let mut heartbeat_after = false;
    let mut home_after_us = None;
    let rebooted = receive_until(&socket, Duration::from_secs(10), |_, m| {
        match m {
            MavMessage::ATTITUDE(a) if first_after_ms.is_none() => match last_before_ms {
                Some(last) if a.time_boot_ms < last => first_after_ms = Some(a.time_boot_ms),
                _ => last_before_ms = Some(a.time_boot_ms),
            },
            MavMessage::HEARTBEAT(_) if first_after_ms.is_some() => heartbeat_after = true,
            MavMessage::HOME_POSITION(h) if first_after_ms.is_some() => {
                home_after_us = Some(h.time_usec);
            }
            _ => {}
        }
        heartbeat_after && home_after_us.is_some()
    });
    assert!(
        rebooted,
        "no fresh boot seen: last {last_before_ms:?}, first {first_after_ms:?}"
    );
    // WHEN the fault fires at 1.5 s THEN telemetry stops there …
    let last = last_before_ms.unwrap();
    assert!(
        (1450..=1500).contains(&last),
        "last time_boot_ms {last} before the reboot"
    );
    // … the fresh boot restarts time_boot_ms and heartbeats …
    let first = first_after_ms.unwrap();
    assert!(first <= 20, "first time_boot_ms {first} after the reboot");
    // … and it comes after 1.5 s of simulated silence (booted at 1.5 + 1.5 = 3 s).
    let home_us = home_after_us.unwrap();
    assert!(
        (3_000_000..3_050_000).contains(&home_us),
        "fresh boot at simulated {home_us} µs"
    );
}

#[test]
fn packet_loss_drops_about_the_configured_share_of_frames() {
    let (socket, remote) = listener();
    let _sitl = start(
        "fault-loss",
        &remote,
        &["--mavlink-loss-pct", "50", "--seed", "4", "--speedup", "4"],
    );
    // Count the positions stamped within simulated seconds 1 to 3, until one stamped later.
    let mut count = 0u32;
    let done = receive_until(&socket, Duration::from_secs(10), |_, m| {
        let MavMessage::LOCAL_POSITION_NED(p) = m else {
            return false;
        };
        if (1000..3000).contains(&p.time_boot_ms) {
            count += 1;
        }
        p.time_boot_ms >= 3000
    });
    assert!(done, "no position after simulated 3 s");
    // 30 Hz for 2 s = 60 frames; half of them lost.
    assert!(
        (18..=42).contains(&count),
        "{count} LOCAL_POSITION_NED in 2 simulated s"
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
    let jumped = receive_until(&socket, Duration::from_secs(10), |_, m| {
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
        "--uwb-range-bias-m",
    ] {
        assert!(help.contains(flag), "--help lacks {flag}");
    }
}
