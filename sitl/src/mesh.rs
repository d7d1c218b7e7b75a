//! The radio network between the vehicles' companion computers, as a mesh telemetry radio or
//! mavlink-router joining the vehicles' links would carry it: what one companion broadcasts to
//! the other vehicles reaches every other vehicle's link, with the link's loss.
//!
//! Only companion-to-companion traffic is relayed — `V2_EXTENSION`, which rangedock's formation
//! agents broadcast their state in — so that each service still sees exactly one autopilot,
//! its own, as a real per-vehicle link does, and the personalities stay untouched.

use mavlink::dialects::common::MavMessage;

/// Whether a message that arrived on one vehicle's link goes to every other vehicle's link
/// (and not to that vehicle's autopilot).
pub fn is_relayed(message: &MavMessage) -> bool {
    matches!(message, MavMessage::V2_EXTENSION(_))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, V2_EXTENSION_DATA};

    #[test]
    fn relays_companion_broadcasts_only() {
        assert!(is_relayed(&MavMessage::V2_EXTENSION(
            V2_EXTENSION_DATA::default()
        )));
        assert!(!is_relayed(&MavMessage::HEARTBEAT(
            HEARTBEAT_DATA::default()
        )));
    }
}
