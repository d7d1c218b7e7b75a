//! The MAVLink link task against a peer on a real loopback UDP socket: it heartbeats as an
//! onboard controller (component 191), accepts MAVLink 1 as well as 2, and translates what it
//! receives.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use std::time::Duration;

use mavlink::dialects::common::{
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType,
};
use mavlink::{MavHeader, MavlinkVersion};
use rangedock::autopilot::link::{self, LinkConfig, LinkEvent, Receive};
use rangedock::autopilot::udp_peer::Identity;
use rangedock::autopilot::{AutopilotKind, FlightMode, VehicleEvent};
use rangedock::flightlog::recorder::Recorder;

fn frame(version: MavlinkVersion, message: &MavMessage) -> Vec<u8> {
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 7,
    };
    let mut bytes = Vec::new();
    mavlink::write_versioned_msg(&mut bytes, version, header, message).unwrap();
    bytes
}

fn px4_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 393_216, // OFFBOARD
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

async fn next_vehicle_event(events: &mut tokio::sync::mpsc::Receiver<LinkEvent>) -> VehicleEvent {
    loop {
        match tokio::time::timeout(Duration::from_secs(5), events.recv()).await {
            Ok(Some(LinkEvent::Vehicle { event, .. })) => return event,
            Ok(Some(_)) => continue,
            Ok(None) => panic!("link ended"),
            Err(_) => panic!("no vehicle event within 5 s"),
        }
    }
}

/// A link task sending to a peer socket the test holds on loopback.
async fn link_to_a_peer() -> (
    tokio::net::UdpSocket,
    tokio_util::task::TaskTracker,
    rangedock::autopilot::link::LinkHandle,
) {
    link_to_a_peer_reading(Receive::PerMessage).await
}

async fn link_to_a_peer_reading(
    receive: Receive,
) -> (
    tokio::net::UdpSocket,
    tokio_util::task::TaskTracker,
    rangedock::autopilot::link::LinkHandle,
) {
    let peer = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let port = peer.local_addr().unwrap().port();
    let tracker = tokio_util::task::TaskTracker::new();
    let handle = link::spawn(
        LinkConfig {
            url: format!("udpout:127.0.0.1:{port}"),
            system_id: 1,
            autopilot: Identity {
                system_id: None,
                component_id: 1,
            },
            signing: None,
            receive,
        },
        Recorder::disabled(),
        &tracker,
    )
    .unwrap();
    (peer, tracker, handle)
}

#[tokio::test]
async fn heartbeats_as_companion_and_accepts_mavlink_1_and_2() {
    let (peer, _tracker, mut handle) = link_to_a_peer().await;
    // The companion's HEARTBEAT arrives first: MAVLink 2, component 191, onboard controller.
    let mut buf = [0u8; 512];
    let (n, from) = tokio::time::timeout(Duration::from_secs(3), peer.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(buf[0], 0xFD, "MAVLink 2");
    assert_eq!(buf[6], 191, "component id");
    assert_eq!(n, 21, "a HEARTBEAT v2 frame is 21 bytes");
    assert_eq!(&buf[7..10], &[0, 0, 0], "message id 0 (HEARTBEAT)");
    assert_eq!(
        buf[10 + 4],
        MavType::MAV_TYPE_ONBOARD_CONTROLLER as u8,
        "mavtype"
    );
    // A MAVLink 1 HEARTBEAT from a PX4 autopilot is understood …
    peer.send_to(&frame(MavlinkVersion::V1, &px4_heartbeat()), from)
        .await
        .unwrap();
    let event = next_vehicle_event(&mut handle.events).await;
    assert_eq!(
        event,
        VehicleEvent::Heartbeat {
            system_id: 1,
            kind: AutopilotKind::Px4,
            armed: true,
            custom_mode: 393_216,
            mode: FlightMode::External
        }
    );
    // … and so is a MAVLink 2 LOCAL_POSITION_NED.
    let position = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: 1234,
        x: 1.5,
        y: -2.0,
        z: -3.0,
        vx: 0.1,
        vy: 0.0,
        vz: 0.0,
    });
    peer.send_to(&frame(MavlinkVersion::V2, &position), from)
        .await
        .unwrap();
    match next_vehicle_event(&mut handle.events).await {
        VehicleEvent::Position {
            time_boot_ms,
            position_m,
            ..
        } => {
            assert_eq!(time_boot_ms, 1234);
            assert_eq!(position_m, [1.5, -2.0, -3.0]);
        }
        other => panic!("{other:?}"),
    }
    // Garbage on the wire is skipped, not fatal: the next valid frame still arrives.
    peer.send_to(&[0xFD, 0x09, 0x00, 0x13, 0x37, 0xFF], from)
        .await
        .unwrap();
    peer.send_to(&frame(MavlinkVersion::V2, &px4_heartbeat()), from)
        .await
        .unwrap();
    assert!(matches!(
        next_vehicle_event(&mut handle.events).await,
        VehicleEvent::Heartbeat { .. }
    ));
}

/// When the service drops its sender, the link sends what is still queued (the final zero
/// setpoint) and ends: the shutdown path relies on this ordering.
#[tokio::test]
async fn sends_what_is_queued_then_ends_when_the_service_lets_go() {
    let (peer, tracker, handle) = link_to_a_peer().await;
    let mut buf = [0u8; 512];
    // Connected once its first heartbeat arrives.
    tokio::time::timeout(Duration::from_secs(3), peer.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    let last = rangedock::autopilot::translate::velocity_setpoint(
        1,
        0,
        &rangedock::geometry::Ned::zeros(),
        0.0,
    );
    handle.send(last);
    let rangedock::autopilot::link::LinkHandle {
        outgoing, events, ..
    } = handle;
    drop(outgoing);
    tracker.close();
    let mut got_setpoint = false;
    while !got_setpoint {
        let (n, _) = tokio::time::timeout(Duration::from_secs(3), peer.recv_from(&mut buf))
            .await
            .expect("the queued setpoint was never sent")
            .unwrap();
        // SET_POSITION_TARGET_LOCAL_NED is message 84.
        got_setpoint = n > 10 && buf[7] == 84 && buf[8] == 0 && buf[9] == 0;
    }
    tokio::time::timeout(Duration::from_secs(3), tracker.wait())
        .await
        .expect("the link did not end after its sender was dropped");
    drop(events);
}

/// A `udpin` link (rust-mavlink's own replies to whoever sent last) answers only its
/// autopilot: neither garbage nor another vehicle's heartbeat sent to our port, before or after
/// the autopilot is heard, diverts what we send; the other vehicle's messages are not even
/// received once the link is connected to the autopilot's address.
#[tokio::test]
async fn a_udpin_link_answers_its_autopilot_only_whoever_else_writes_to_the_port() {
    let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = probe.local_addr().unwrap().port();
    drop(probe);
    let tracker = tokio_util::task::TaskTracker::new();
    let mut handle = link::spawn(
        LinkConfig {
            url: format!("udpin:127.0.0.1:{port}"),
            system_id: 1,
            autopilot: Identity {
                system_id: None,
                component_id: 1,
            },
            signing: None,
            receive: Receive::PerMessage,
        },
        Recorder::disabled(),
        &tracker,
    )
    .unwrap();
    let ours = format!("127.0.0.1:{port}");
    let autopilot = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let spoofer = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut other_vehicle = px4_heartbeat();
    if let MavMessage::HEARTBEAT(h) = &mut other_vehicle {
        h.custom_mode = 0;
    }
    let other = |message: &MavMessage| {
        let mut bytes = Vec::new();
        let header = MavHeader {
            system_id: 7,
            component_id: 1,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut bytes, header, message).unwrap();
        bytes
    };
    // Before the autopilot: garbage, then another vehicle's heartbeat from a component that is
    // not an autopilot's (component 191), then ours. The garbage is sent until the link has
    // counted one dropped datagram: then it listens.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    let dropped = || {
        handle
            .counters
            .before_autopilot
            .load(std::sync::atomic::Ordering::Relaxed)
    };
    while dropped() == 0 {
        assert!(
            tokio::time::Instant::now() < deadline,
            "the link never listened"
        );
        spoofer.send_to(b"\xfd\x01garbage", &ours).await.unwrap();
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let mut not_autopilot = Vec::new();
    mavlink::write_v2_msg(
        &mut not_autopilot,
        MavHeader {
            system_id: 1,
            component_id: 191,
            sequence: 0,
        },
        &px4_heartbeat(),
    )
    .unwrap();
    spoofer.send_to(&not_autopilot, &ours).await.unwrap();
    autopilot
        .send_to(&frame(MavlinkVersion::V2, &px4_heartbeat()), &ours)
        .await
        .unwrap();
    assert!(matches!(
        next_vehicle_event(&mut handle.events).await,
        VehicleEvent::Heartbeat { system_id: 1, .. }
    ));
    // After it: the spoofer writes again, then we send.
    for _ in 0..3 {
        spoofer
            .send_to(&other(&other_vehicle), &ours)
            .await
            .unwrap();
        spoofer.send_to(b"more garbage", &ours).await.unwrap();
    }
    handle.send(rangedock::autopilot::translate::velocity_setpoint(
        1,
        0,
        &rangedock::geometry::Ned::new(0.5, 0.0, 0.0),
        0.0,
    ));
    let mut buf = [0u8; 512];
    let mut setpoint_at_autopilot = false;
    while !setpoint_at_autopilot {
        let (n, _) = tokio::time::timeout(Duration::from_secs(3), autopilot.recv_from(&mut buf))
            .await
            .expect("the setpoint never reached the autopilot")
            .unwrap();
        setpoint_at_autopilot = n > 10 && buf[7] == 84;
    }
    // The spoofer got nothing at all, not even our heartbeat.
    let heard =
        tokio::time::timeout(Duration::from_millis(1500), spoofer.recv_from(&mut buf)).await;
    assert!(heard.is_err(), "the spoofer received {:?}", heard);
    // And nothing of the other vehicle reached the service.
    autopilot
        .send_to(&frame(MavlinkVersion::V2, &px4_heartbeat()), &ours)
        .await
        .unwrap();
    assert!(matches!(
        next_vehicle_event(&mut handle.events).await,
        VehicleEvent::Heartbeat { system_id: 1, .. }
    ));
    assert!(
        handle
            .counters
            .before_autopilot
            .load(std::sync::atomic::Ordering::Relaxed)
            >= 2
    );
}

fn position_at(time_boot_ms: u32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: 1.0,
        y: 2.0,
        z: -3.0,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
    })
}

/// Issue 13: a UDP link read per tick wakes the service once per period. Nothing is read until
/// the service drains; a drain then delivers everything that arrived, in order (MAVLink 1 and
/// 2, several frames in one datagram), and a drain with nothing new returns at once.
#[tokio::test]
async fn a_per_tick_link_reads_only_when_drained_and_delivers_everything_in_order() {
    let (peer, _tracker, mut handle) = link_to_a_peer_reading(Receive::PerTick).await;
    assert!(handle.reads_per_tick());
    let mut buf = [0u8; 512];
    let (_, from) = tokio::time::timeout(Duration::from_secs(3), peer.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    peer.send_to(&frame(MavlinkVersion::V1, &px4_heartbeat()), from)
        .await
        .unwrap();
    peer.send_to(&frame(MavlinkVersion::V2, &position_at(1)), from)
        .await
        .unwrap();
    let mut two = frame(MavlinkVersion::V2, &position_at(2));
    two.extend(frame(MavlinkVersion::V2, &position_at(3)));
    peer.send_to(&two, from).await.unwrap();
    // For 300 ms, nothing of it is delivered (the events that do come are the link's own).
    while let Ok(Some(event)) =
        tokio::time::timeout(Duration::from_millis(300), handle.events.recv()).await
    {
        assert!(
            !matches!(event, LinkEvent::Vehicle { .. }),
            "read before a drain: {event:?}"
        );
    }
    let mut drained = Vec::new();
    tokio::time::timeout(
        Duration::from_secs(3),
        handle.drain(|event| {
            if let LinkEvent::Vehicle { event, .. } = event {
                drained.push(event);
            }
        }),
    )
    .await
    .expect("the drain was not answered")
    .unwrap();
    let times: Vec<Option<u32>> = drained
        .iter()
        .map(|e| match e {
            VehicleEvent::Position { time_boot_ms, .. } => Some(*time_boot_ms),
            _ => None,
        })
        .collect();
    assert_eq!(times, vec![None, Some(1), Some(2), Some(3)], "{drained:?}");
    assert!(matches!(
        drained[0],
        VehicleEvent::Heartbeat { system_id: 1, .. }
    ));
    let mut more = 0;
    tokio::time::timeout(Duration::from_secs(1), handle.drain(|_| more += 1))
        .await
        .expect("an empty drain was not answered")
        .unwrap();
    assert_eq!(more, 0);
}
