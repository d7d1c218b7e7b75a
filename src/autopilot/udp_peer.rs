//! A `udpin` link answers only its autopilot.
//!
//! rust-mavlink's `udpin` connection sends to whichever address sent it the latest datagram, so
//! any host that reaches our port, even with one garbage datagram, would receive the setpoints
//! meant for the vehicle. Instead the link listens until a datagram carries a heartbeat of the
//! autopilot the mission names ([`Identity`]), then connects the socket to that address: the
//! kernel drops datagrams from every other address (connect(2) on a datagram socket) and
//! everything rangedock sends goes to the autopilot only. Someone who can forge the autopilot's
//! own address is stopped only by message signing.

use std::io;
use std::net::SocketAddr;

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader};

use super::translate::{Translation, VehicleEvent, classify};

/// The autopilot a link serves: the mission's `[autopilot] system_id` (none: the first one
/// heard) and `component_id`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    pub system_id: Option<u8>,
    pub component_id: u8,
}

impl Identity {
    /// Whether a message from `header` is a heartbeat of this autopilot.
    pub fn is_heartbeat_of(&self, header: &MavHeader, message: &MavMessage) -> bool {
        let Translation::Event(VehicleEvent::Heartbeat { system_id, .. }) =
            classify(header.system_id, message)
        else {
            return false;
        };
        header.component_id == self.component_id && self.system_id.is_none_or(|id| id == system_id)
    }
}

/// Every CRC-valid frame in one datagram (several frames may share one).
pub fn frames_in(datagram: &[u8]) -> Vec<MAVLinkMessageRaw> {
    let mut reader = MavlinkReader::new(datagram);
    let mut frames = Vec::new();
    loop {
        match reader.read_any_raw_message::<MavMessage>() {
            Ok(frame) => frames.push(frame),
            Err(mavlink::error::MessageReadError::Parse(_)) => {}
            Err(_) => return frames,
        }
    }
}

/// Where the autopilot was heard, the socket connected to it, and the messages of the
/// datagram that carried its heartbeat and of those queued behind it.
pub struct FirstContact {
    pub socket: std::net::UdpSocket,
    pub from: SocketAddr,
    pub messages: Vec<(MavHeader, MavMessage)>,
}

/// Listens on `bind` until the autopilot's heartbeat arrives; the returned socket is connected
/// to its sender. `accept` turns a frame into a message, or refuses it (signing: each frame is
/// checked once, here or later, never twice); datagrams before the heartbeat (anyone's) are
/// dropped and `ignored` counts them.
pub async fn wait_for_autopilot(
    bind: &str,
    identity: Identity,
    mut accept: impl FnMut(&MAVLinkMessageRaw) -> Option<(MavHeader, MavMessage)>,
    mut ignored: impl FnMut(),
) -> io::Result<FirstContact> {
    let socket = tokio::net::UdpSocket::bind(bind).await?;
    // MAVLink frames are at most 280 bytes; a datagram may carry several.
    let mut buffer = vec![0u8; 65_536];
    loop {
        let (length, from) = socket.recv_from(&mut buffer).await?;
        let mut messages: Vec<_> = frames_in(&buffer[..length])
            .iter()
            .filter_map(&mut accept)
            .collect();
        if messages
            .iter()
            .any(|(header, message)| identity.is_heartbeat_of(header, message))
        {
            socket.connect(from).await?;
            // connect(2) filters what arrives from now on; what was queued before is read
            // here and only the autopilot's is kept.
            while let Ok((length, sender)) = socket.try_recv_from(&mut buffer) {
                if sender == from {
                    messages.extend(frames_in(&buffer[..length]).iter().filter_map(&mut accept));
                } else {
                    ignored();
                }
            }
            return Ok(FirstContact {
                socket: socket.into_std()?,
                from,
                messages,
            });
        }
        ignored();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType};

    fn heartbeat(autopilot: MavAutopilot) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    }

    fn frame(system_id: u8, component_id: u8, message: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: u32::from(system_id),
            component_id,
            sequence: 0,
        };
        let mut bytes = Vec::new();
        mavlink::write_v2_msg(&mut bytes, header, message).unwrap();
        bytes
    }

    #[tokio::test]
    async fn connects_to_the_named_autopilot_and_drops_everyone_else() {
        let identity = Identity {
            system_id: Some(3),
            component_id: 1,
        };
        let probe = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let bind = probe.local_addr().unwrap().to_string();
        drop(probe);
        let mut ignored = 0;
        let decode = |frame: &MAVLinkMessageRaw| {
            let header = MavHeader {
                system_id: frame.system_id(),
                component_id: frame.component_id(),
                sequence: frame.sequence(),
            };
            <MavMessage as mavlink::Message>::parse(
                frame.version(),
                frame.message_id(),
                frame.payload(),
            )
            .ok()
            .map(|m| (header, m))
        };
        let waiting = wait_for_autopilot(&bind, identity, decode, || ignored += 1);
        let senders = async {
            let garbage = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            let other_vehicle = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            let camera = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            let autopilot = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
            for _ in 0..20 {
                tokio::time::sleep(std::time::Duration::from_millis(20)).await;
                garbage
                    .send_to(b"\xfd\x09 not mavlink", &bind)
                    .await
                    .unwrap();
                let px4 = heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4);
                other_vehicle
                    .send_to(&frame(7, 1, &px4), &bind)
                    .await
                    .unwrap();
                camera.send_to(&frame(3, 100, &px4), &bind).await.unwrap();
                autopilot.send_to(&frame(3, 1, &px4), &bind).await.unwrap();
            }
            (garbage, autopilot)
        };
        let (contact, (garbage, autopilot)) = tokio::join!(waiting, senders);
        let contact = contact.unwrap();
        assert!(!contact.messages.is_empty());
        assert_eq!(contact.from, autopilot.local_addr().unwrap());
        assert!(
            ignored >= 3,
            "the datagrams before the heartbeat: {ignored}"
        );
        // The connected socket hears the autopilot only.
        let socket = tokio::net::UdpSocket::from_std(contact.socket).unwrap();
        garbage.send_to(b"from the spoofer", &bind).await.unwrap();
        autopilot
            .send_to(b"from the autopilot", &bind)
            .await
            .unwrap();
        let mut buffer = [0u8; 64];
        loop {
            let length = socket.recv(&mut buffer).await.unwrap();
            let datagram = &buffer[..length];
            assert_ne!(datagram, b"from the spoofer");
            if datagram == b"from the autopilot" {
                break;
            }
            // The autopilot's heartbeats that were still on their way.
            assert_eq!(&datagram[5..7], &[3, 1]);
        }
        assert!(
            contact
                .messages
                .iter()
                .all(|(h, _)| (h.system_id, h.component_id) == (3, 1))
        );
    }

    #[test]
    fn an_unnamed_system_is_any_autopilot_on_the_configured_component() {
        let any = Identity {
            system_id: None,
            component_id: 1,
        };
        let px4 = heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4);
        let header = |system_id, component_id| MavHeader {
            system_id,
            component_id,
            sequence: 0,
        };
        assert!(any.is_heartbeat_of(&header(9, 1), &px4));
        assert!(!any.is_heartbeat_of(&header(9, 191), &px4));
        let gcs = heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID);
        assert!(!any.is_heartbeat_of(&header(9, 1), &gcs));
        let datagram = [frame(9, 1, &gcs), frame(9, 1, &px4)].concat();
        assert_eq!(frames_in(&datagram).len(), 2);
    }
}
