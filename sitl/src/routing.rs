//! MAVLink routing between the clients of one vehicle's link, as an ArduPilot flight
//! controller routes between its MAVLink ports (ardupilot.org
//! dev/docs/mavlink-routing-in-ardupilot.html, `libraries/GCS_MAVLink/MAVLink_routing.cpp`;
//! the rules are mavlink.io guide/routing.html's): a message is processed by the autopilot when
//! it is addressed to it (its system, component 1 or every component), and forwarded to the
//! other ports when it is addressed to anyone else or to everyone (broadcasts, component 0).
//! So a ground station on one port reaches a companion (component 191) on another, and sees
//! the companion's heartbeat, STATUSTEXT and NAMED_VALUE_FLOAT, which it sends untargeted.
//!
//! PX4 forwards the same way between its MAVLink instances that have forwarding on
//! (`mavlink start … -f`, as PX4 SITL starts its ground-station link on 18570 + i and its
//! onboard link on 14580 + i; `MAV_X_FORWARD`, docs.px4.io peripherals/mavlink_peripherals):
//! with `--gcs-udp-remote` the PX4 personality opens that ground-station link beside its
//! onboard link and routes between the two.
//!
//! The simulator's TCP listener stands for ArduPilot's ports (each connected client is one), so
//! the routing applies between its clients. One simplification: an addressed message goes to
//! every other client, where ArduPilot sends it only where its target has been heard; with a
//! ground station and a companion connected the two are the same.

use mavlink::Message;
use mavlink::dialects::common::MavMessage;

use crate::autopilot::AUTOPILOT_COMPONENT_ID;

/// Where a message from one client goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Route {
    /// To the autopilot's own handlers.
    pub to_autopilot: bool,
    /// To the link's other clients.
    pub to_others: bool,
}

/// The route of `message` arriving at the autopilot of system `own_system`.
pub fn route(message: &MavMessage, own_system: u8) -> Route {
    let (Some(system), component) = (message.target_system_id(), message.target_component_id())
    else {
        // No target: a broadcast (heartbeat, status text, telemetry).
        return Route {
            to_autopilot: true,
            to_others: true,
        };
    };
    let our_system = system == own_system || system == 0;
    match component {
        // A message with a target system only (e.g. SET_MODE, MANUAL_CONTROL): the autopilot's.
        None => Route {
            to_autopilot: our_system,
            to_others: !our_system || system == 0,
        },
        Some(component) => Route {
            to_autopilot: our_system && (component == AUTOPILOT_COMPONENT_ID || component == 0),
            to_others: !(our_system && component == AUTOPILOT_COMPONENT_ID) || system == 0,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{COMMAND_LONG_DATA, HEARTBEAT_DATA, PARAM_REQUEST_LIST_DATA};

    fn command_to(system: u8, component: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: system,
            target_component: component,
            ..COMMAND_LONG_DATA::default()
        })
    }

    #[test]
    fn routes_by_target_as_ardupilot_does() {
        let both = Route {
            to_autopilot: true,
            to_others: true,
        };
        // Broadcasts go everywhere.
        assert_eq!(
            route(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()), 1),
            both
        );
        // The autopilot's own: processed, not forwarded.
        assert_eq!(
            route(&command_to(1, 1), 1),
            Route {
                to_autopilot: true,
                to_others: false
            }
        );
        // The companion's: forwarded only.
        assert_eq!(
            route(&command_to(1, 191), 1),
            Route {
                to_autopilot: false,
                to_others: true
            }
        );
        // Every component of ours (a ground station's parameter list request): both.
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 0,
        });
        assert_eq!(route(&list, 1), both);
        // Another system's: forwarded only.
        assert_eq!(
            route(&command_to(2, 1), 1),
            Route {
                to_autopilot: false,
                to_others: true
            }
        );
    }
}
