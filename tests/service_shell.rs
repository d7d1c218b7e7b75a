//! The async shell of `rangedock run` with injected endpoints: a scripted PX4 on a loopback UDP
//! socket (real MAVLink bytes) and ranges handed in through a `watch`. Checks that the shell
//! carries out the controller's decisions and that one cancellation ends everything, with the
//! final zero setpoint on the wire and the records closed.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType,
};
use mavlink::{MavHeader, MavlinkVersion};
use rangedock::autopilot::link::{LinkConfig, Receive};
use rangedock::autopilot::udp_peer::Identity;
use rangedock::demo::SITL_LAW_TOML;
use rangedock::flightlog::StepLogHeader;
use rangedock::mission::Mission;
use rangedock::service::{self, Endpoints, ExitReason, UwbEndpoint};
use rangedock::uwb::{PeerId, Protocol, RangeSample};
use tokio::net::UdpSocket;
use tokio_util::sync::CancellationToken;

/// The demo's law, flown with the pilot engaging.
fn mission_toml() -> String {
    format!(
        r#"[mission]
dimension = 2
offset_m = [6.0, -3.0]
period_s = 0.05
{SITL_LAW_TOML}[autopilot]
url = "udpout:127.0.0.1:14550"  # not used: the test injects its own endpoint
[uwb]
port = "/dev/null"
[service]
engage = "pilot"
"#
    )
}

/// The message of one datagram's first frame.
fn decode(bytes: &[u8]) -> Option<MavMessage> {
    let mut reader = mavlink::MavlinkReader::new(bytes);
    reader
        .read_any_message::<MavMessage>()
        .ok()
        .map(|(_, message)| message)
}

fn frame(message: &MavMessage) -> Vec<u8> {
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let mut bytes = Vec::new();
    mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, header, message).unwrap();
    bytes
}

fn px4_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 3 << 16, // POSCTL: the pilot has not engaged
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn position() -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: 1000,
        x: 0.0,
        y: 0.0,
        z: -2.5,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
    })
}

/// The message id of a MAVLink 2 frame.
fn message_id(bytes: &[u8]) -> Option<u32> {
    (bytes.len() > 10 && bytes[0] == 0xFD)
        .then(|| u32::from_le_bytes([bytes[7], bytes[8], bytes[9], 0]))
}

#[tokio::test]
async fn injected_endpoints_carry_decisions_and_one_cancel_ends_everything() {
    let autopilot = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut mission = Mission::from_toml_str(&mission_toml()).unwrap();
    let logs = std::env::temp_dir().join(format!("rangedock-shell-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&logs);
    mission.service.log_dir = Some(logs.clone());
    // systemd's notification socket, injected as systemd would hand it over.
    std::fs::create_dir_all(&logs).unwrap();
    let notify_path = logs.join("notify.sock");
    let notify = std::os::unix::net::UnixDatagram::bind(&notify_path).unwrap();
    let epoch = Instant::now();
    let (ranges, samples) = tokio::sync::watch::channel(None::<RangeSample>);
    let endpoints = Endpoints {
        mavlink: LinkConfig {
            url: format!("udpout:{}", autopilot.local_addr().unwrap()),
            system_id: 1,
            autopilot: Identity {
                system_id: None,
                component_id: 1,
            },
            signing: None,
            // As the service reads a UDP link.
            receive: Receive::PerTick,
        },
        uwb: UwbEndpoint::Samples { samples, epoch },
        log_dir: Some(logs.clone()),
        notify_socket: Some(notify_path.clone()),
        params_file: None,
    };
    let header = StepLogHeader {
        rangedock_version: "test".to_owned(),
        mission_toml: mission_toml(),
        overrides: Vec::new(),
        agent: None,
    };
    let cancel = CancellationToken::new();
    let service = tokio::spawn(service::run(mission, header, endpoints, cancel.clone()));

    // Play PX4: answer the companion, stream heartbeat + position, hand in ranges; count the
    // setpoints the service streams in Ready (zero velocity, so OFFBOARD could be accepted).
    let mut buf = [0u8; 512];
    let (_, companion) =
        tokio::time::timeout(Duration::from_secs(5), autopilot.recv_from(&mut buf))
            .await
            .expect("no companion heartbeat")
            .unwrap();
    let mut zero_setpoints = 0;
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    while zero_setpoints < 10 {
        assert!(Instant::now() < deadline, "no setpoint stream in Ready");
        tick.tick().await;
        autopilot
            .send_to(&frame(&px4_heartbeat()), companion)
            .await
            .unwrap();
        autopilot
            .send_to(&frame(&position()), companion)
            .await
            .unwrap();
        ranges.send_replace(Some(RangeSample {
            peer: PeerId(0),
            peer_role: None,
            range_m: 7.0,
            module_time_ms: None,
            rx_time: epoch.elapsed(),
            signal: None,
            protocol: Protocol::Nlink,
        }));
        while let Ok(Ok((n, _))) =
            tokio::time::timeout(Duration::from_millis(1), autopilot.recv_from(&mut buf)).await
        {
            if message_id(&buf[..n]) == Some(84) {
                zero_setpoints += 1;
            }
        }
    }

    // One cancel: the service sends its last zero setpoint, joins every task and returns.
    cancel.cancel();
    let cancelled_at = Instant::now();
    let outcome = tokio::time::timeout(Duration::from_secs(5), service)
        .await
        .expect("run did not return after cancel")
        .unwrap();
    assert_eq!(outcome.unwrap(), ExitReason::Shutdown);
    assert!(cancelled_at.elapsed() < Duration::from_secs(4));
    // On the wire after the cancel: the last zero setpoint, then nothing (every task joined).
    let mut after_cancel = Vec::new();
    while let Ok(Ok((n, _))) =
        tokio::time::timeout(Duration::from_millis(300), autopilot.recv_from(&mut buf)).await
    {
        after_cancel.push(buf[..n].to_vec());
    }
    let last_setpoint = after_cancel
        .iter()
        .rev()
        .find_map(|bytes| match decode(bytes) {
            Some(MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp)) => Some([sp.vx, sp.vy, sp.vz]),
            _ => None,
        })
        .expect("no setpoint on the wire after the cancel");
    assert_eq!(last_setpoint, [0.0; 3]);
    let late = autopilot.try_recv_from(&mut buf);
    assert!(late.is_err(), "the service sent after it returned");
    // systemd was told the service is ready, then that it stops.
    notify.set_nonblocking(true).unwrap();
    let mut states = Vec::new();
    let mut datagram = [0u8; 64];
    while let Ok(n) = notify.recv(&mut datagram) {
        states.push(String::from_utf8_lossy(&datagram[..n]).into_owned());
    }
    assert_eq!(
        states.first().map(String::as_str),
        Some("READY=1"),
        "{states:?}"
    );
    assert!(states.iter().any(|s| s == "STOPPING=1"), "{states:?}");
    // Everything the records writer got is on disk and ends with the shutdown period.
    let step_log = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".steps.jsonl"))
        .expect("no step log");
    let text = std::fs::read_to_string(step_log).unwrap();
    let last: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(last["input"]["shutdown"], true, "{last}");
    assert_eq!(last["sent_m_s"], serde_json::json!([0.0, 0.0, 0.0]));
    let _ = std::fs::remove_dir_all(&logs);
}
