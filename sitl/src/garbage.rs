//! The `--mavlink-garbage-hz` fault: datagrams a corrupted radio link or a confused autopilot
//! could put on the vehicle's link, sent from the vehicle's own address and ids so that they
//! reach the companion past any address or id filter. Each is one of: random bytes, a real
//! frame cut short or with a flipped bit, a LOCAL_POSITION_NED full of NaN, a HEARTBEAT of an
//! autopilot stack nobody flies, a LOCAL_POSITION_NED from seconds ago, far away.

use mavlink::dialects::common::{
    HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState,
    MavType,
};
use mavlink::{MavHeader, MavlinkVersion};
use rangedock::sim::rng::SimRng;

/// How far behind the vehicle's clock the late position is (ms).
pub const LATE_BY_MS: u32 = 3_000;

fn frame(system_id: u8, message: &MavMessage) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(system_id),
        component_id: 1,
        sequence: 0,
    };
    let mut bytes = Vec::new();
    // Encoding a generated message into a Vec cannot fail.
    let _ = mavlink::write_versioned_msg(&mut bytes, MavlinkVersion::V2, header, message);
    bytes
}

fn nan_position(time_boot_ms: u32) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: f32::NAN,
        y: f32::INFINITY,
        z: f32::NAN,
        vx: f32::NAN,
        vy: 0.0,
        vz: 0.0,
    })
}

/// One bad datagram of kind `n % 6`.
pub fn datagram(n: u64, rng: &mut SimRng, system_id: u8, time_boot_ms: u32) -> Vec<u8> {
    match n % 6 {
        0 => (0..1 + rng.next_u64() % 300)
            .map(|_| rng.next_u64() as u8)
            .collect(),
        1 => {
            let mut bytes = frame(system_id, &nan_position(time_boot_ms));
            let keep = 1 + (rng.next_u64() as usize) % (bytes.len() - 1);
            bytes.truncate(keep);
            bytes
        }
        2 => {
            let mut bytes = frame(system_id, &nan_position(time_boot_ms));
            let bit = (rng.next_u64() as usize) % (bytes.len() * 8);
            bytes[bit / 8] ^= 1 << (bit % 8);
            bytes
        }
        3 => frame(system_id, &nan_position(time_boot_ms)),
        4 => frame(
            system_id,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_CRITICAL,
                mavlink_version: 3,
            }),
        ),
        _ => frame(
            system_id,
            &MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: time_boot_ms.saturating_sub(LATE_BY_MS),
                x: -20.0,
                y: 7.0,
                z: -2.5,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
            }),
        ),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_whole_frames_decode_to_what_they_claim() {
        let mut rng = SimRng::derive(1, 2);
        let decode = |bytes: &[u8]| {
            mavlink::MavlinkReader::new(bytes)
                .read_any_message::<MavMessage>()
                .map(|(_, m)| m)
        };
        match decode(&datagram(3, &mut rng, 1, 10_000)).unwrap() {
            MavMessage::LOCAL_POSITION_NED(p) => assert!(p.x.is_nan()),
            other => panic!("{other:?}"),
        }
        match decode(&datagram(5, &mut rng, 1, 10_000)).unwrap() {
            MavMessage::LOCAL_POSITION_NED(p) => assert_eq!(p.time_boot_ms, 7_000),
            other => panic!("{other:?}"),
        }
        assert!(decode(&datagram(1, &mut rng, 1, 10_000)).is_err());
    }
}
