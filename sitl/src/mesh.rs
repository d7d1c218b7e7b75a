//! The radio network between the vehicles' companion computers, as a mesh telemetry radio or
//! mavlink-router joining the vehicles' links would carry it: what one companion broadcasts to
//! the other vehicles reaches every other vehicle's link, with the link's loss.
//!
//! Only companion-to-companion traffic is relayed — `V2_EXTENSION`, which rangedock's formation
//! agents broadcast their state in — so that each service still sees exactly one autopilot,
//! its own, as a real per-vehicle link does, and the personalities stay untouched.

use mavlink::dialects::common::MavMessage;

/// How often (simulation seconds) the relay's running totals are logged.
const REPORT_EVERY_S: f64 = 2.0;

/// The relay's running totals, logged every `REPORT_EVERY_S` and at the end, so that a
/// bench can read the shared radio's load (broadcasts per second) from the SITL's log.
#[derive(Debug, Default)]
pub struct RelayCount {
    /// Broadcasts the companions sent (one radio transmission each).
    pub broadcasts: u64,
    /// Copies handed to the other vehicles' links (after loss).
    pub copies: u64,
    next_report_s: f64,
}

impl RelayCount {
    /// Logs the totals if a report is due at simulation time `now_s`.
    pub fn report_if_due(&mut self, now_s: f64) {
        if now_s + 1e-9 >= self.next_report_s {
            self.next_report_s = now_s + REPORT_EVERY_S;
            self.report(now_s);
        }
    }

    /// Logs the totals.
    pub fn report(&self, now_s: f64) {
        tracing::info!(
            time_s = now_s,
            broadcasts = self.broadcasts,
            copies = self.copies,
            "mesh relay totals"
        );
    }
}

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
