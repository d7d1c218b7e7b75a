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

/// Losses in bursts on each sender → receiver pair: a two-state channel (in a burst every copy
/// is lost) in continuous time, leaving a burst at rate 1/`burst_s` and entering one at the
/// rate that makes the long-run share of time in bursts the loss probability `p`; the state
/// is carried across the time between two copies exactly, whatever the broadcast rate.
#[derive(Debug)]
pub struct BurstChannel {
    p: f64,
    /// a + b: the entry and exit rates together (1/s).
    rate: f64,
    /// Per pair (from · n + to): in a burst, and when last asked.
    links: Vec<(bool, f64)>,
    vehicles: usize,
}

impl BurstChannel {
    pub fn new(p: f64, burst_s: f64, vehicles: usize) -> Self {
        let leave = 1.0 / burst_s;
        let enter = leave * p / (1.0 - p);
        Self {
            p,
            rate: enter + leave,
            links: vec![(false, 0.0); vehicles * vehicles],
            vehicles,
        }
    }

    /// Whether the copy from `from` to `to` at `now_s` is lost; `draw` is uniform in [0, 1).
    pub fn lost(&mut self, from: usize, to: usize, now_s: f64, draw: f64) -> bool {
        let Some((in_burst, at)) = self.links.get_mut(from * self.vehicles + to) else {
            return false;
        };
        let decay = (-self.rate * (now_s - *at).max(0.0)).exp();
        // P(burst at now | state at `at`) of the two-state chain with stationary share p.
        let p_burst = if *in_burst {
            self.p + (1.0 - self.p) * decay
        } else {
            self.p * (1.0 - decay)
        };
        *in_burst = draw < p_burst;
        *at = now_s;
        *in_burst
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
    fn bursts_keep_the_loss_share_and_their_length() {
        let mut rng = rangedock::sim::rng::SimRng::derive(5, 1);
        let mut channel = BurstChannel::new(0.2, 0.5, 2);
        // 10 Hz broadcasts for 20 000 s: 0.5 s bursts are five copies long on average.
        let (mut lost, mut runs, mut previous) = (0u32, 0u32, false);
        for k in 0..200_000 {
            let now = channel.lost(0, 1, f64::from(k) * 0.1, rng.uniform());
            lost += u32::from(now);
            runs += u32::from(now && !previous);
            previous = now;
        }
        let share = f64::from(lost) / 200_000.0;
        let mean_run = f64::from(lost) / f64::from(runs);
        assert!((share - 0.2).abs() < 0.01, "{share}");
        // A run of lost copies at 10 Hz: 1 / (1 − e^(−0.1/0.5)) ≈ 5.5 copies.
        assert!((mean_run - 5.5).abs() < 0.3, "{mean_run}");
    }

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
