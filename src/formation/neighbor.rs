//! What an agent keeps of one in-neighbour's broadcasts: a short, time-ordered history, from
//! which positions at the agent's own step times are formed (the robots are not in lockstep).

use std::collections::VecDeque;

use super::{AgentState, NeighborParams, NodeId};
use crate::geometry::Ned;

/// States kept per in-neighbour: a few seconds at the usual 10 Hz, enough to bracket a range
/// that waits for a delayed message.
const HISTORY: usize = 64;

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct NeighborTrack {
    pub id: NodeId,
    history: VecDeque<AgentState>,
}

impl NeighborTrack {
    pub fn new(id: NodeId) -> Self {
        Self {
            id,
            history: VecDeque::with_capacity(HISTORY),
        }
    }

    /// Keeps `state` if it is newer than every state already kept (repeats and reordered
    /// late arrivals are dropped).
    pub fn offer(&mut self, state: &AgentState) {
        if self.latest().is_some_and(|l| state.time_s <= l.time_s) {
            return;
        }
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(*state);
    }

    pub fn latest(&self) -> Option<&AgentState> {
        self.history.back()
    }

    /// Whether the newest state is at most `timeout_s` old at `now_s`.
    pub fn is_fresh(&self, now_s: f64, timeout_s: f64) -> bool {
        self.latest()
            .is_some_and(|l| now_s - l.time_s <= timeout_s + 1e-9)
    }

    /// s^j(t): linear between the two states around t, or the newest state extrapolated with
    /// its velocity when t is after it. `None` before the oldest kept state.
    pub fn position_at(&self, t_s: f64) -> Option<Ned> {
        let latest = self.latest()?;
        if t_s >= latest.time_s {
            return Some(latest.position_m + latest.velocity_m_s * (t_s - latest.time_s));
        }
        self.interpolated(t_s)
    }

    /// s^j(t) between two kept states at most `max_gap_s` apart (no extrapolation): `Wait` if
    /// no state at or after t has arrived yet, `Never` if t falls before the kept history or
    /// in a longer gap (the neighbour's path there is unknown).
    pub fn bracketed_position_at(&self, t_s: f64, max_gap_s: f64) -> Bracketed {
        let Some(latest) = self.latest() else {
            return Bracketed::Wait;
        };
        if t_s > latest.time_s {
            return Bracketed::Wait;
        }
        let Some(after) = self.history.iter().position(|s| s.time_s >= t_s) else {
            return Bracketed::Wait;
        };
        let b = &self.history[after];
        if b.time_s == t_s {
            return Bracketed::At(b.position_m);
        }
        match after.checked_sub(1).map(|i| &self.history[i]) {
            Some(a) if b.time_s - a.time_s <= max_gap_s + 1e-9 => {
                let w = (t_s - a.time_s) / (b.time_s - a.time_s);
                Bracketed::At(a.position_m + (b.position_m - a.position_m) * w)
            }
            _ => Bracketed::Never,
        }
    }

    fn interpolated(&self, t_s: f64) -> Option<Ned> {
        let after = self.history.iter().position(|s| s.time_s >= t_s)?;
        let b = &self.history[after];
        if after == 0 {
            return (b.time_s == t_s).then_some(b.position_m);
        }
        let a = &self.history[after - 1];
        let w = (t_s - a.time_s) / (b.time_s - a.time_s);
        Some(a.position_m + (b.position_m - a.position_m) * w)
    }
}

/// Senders that are not in-neighbours remembered, to count each of their states once.
const MAX_STRANGERS: usize = 64;

/// Everything an agent keeps of what it received: one track per in-neighbour (not the
/// landmark), and a count of states from anyone else.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Inbox {
    tracks: Vec<NeighborTrack>,
    /// Newest timestamp seen per sender that is not an in-neighbour.
    strangers: VecDeque<(NodeId, f64)>,
    ignored: u64,
}

impl Inbox {
    pub fn new(neighbors: &[NeighborParams]) -> Self {
        Self {
            tracks: neighbors
                .iter()
                .filter(|nb| !nb.id.is_landmark())
                .map(|nb| NeighborTrack::new(nb.id))
                .collect(),
            strangers: VecDeque::new(),
            ignored: 0,
        }
    }

    /// Files each state under its sender; a state from a stranger is counted once (the same
    /// newest state handed over again is not a new one).
    pub fn receive(&mut self, states: &[AgentState]) {
        for state in states {
            if let Some(track) = self.tracks.iter_mut().find(|t| t.id == state.id) {
                track.offer(state);
                continue;
            }
            match self.strangers.iter_mut().find(|(id, _)| *id == state.id) {
                Some((_, newest)) if state.time_s <= *newest => {}
                Some((_, newest)) => {
                    *newest = state.time_s;
                    self.ignored += 1;
                }
                None => {
                    if self.strangers.len() == MAX_STRANGERS {
                        self.strangers.pop_front();
                    }
                    self.strangers.push_back((state.id, state.time_s));
                    self.ignored += 1;
                }
            }
        }
    }

    pub fn track(&self, id: NodeId) -> Option<&NeighborTrack> {
        self.tracks.iter().find(|t| t.id == id)
    }

    /// The first in-neighbour never heard or silent for longer than `timeout_s` at `now_s`.
    pub fn first_missing(&self, now_s: f64, timeout_s: f64) -> Option<NodeId> {
        self.tracks
            .iter()
            .find(|t| !t.is_fresh(now_s, timeout_s))
            .map(|t| t.id)
    }

    /// States received from senders that are not in-neighbours.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }
}

/// A neighbour's position at a past instant, see [`NeighborTrack::bracketed_position_at`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Bracketed {
    At(Ned),
    Wait,
    Never,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(t: f64, x: f64, v: f64) -> AgentState {
        AgentState {
            id: NodeId(1),
            time_s: t,
            position_m: Ned::new(x, 0.0, 0.0),
            velocity_m_s: Ned::new(v, 0.0, 0.0),
            q_hat_m: None,
            q_std_m: None,
        }
    }

    #[test]
    fn interpolates_between_and_extrapolates_past_the_newest_state() {
        let mut track = NeighborTrack::new(NodeId(1));
        assert_eq!(track.position_at(0.0), None);
        track.offer(&state(1.0, 10.0, 0.0));
        track.offer(&state(2.0, 12.0, 4.0));
        track.offer(&state(1.5, 99.0, 0.0)); // late and out of order: dropped
        assert_eq!(track.position_at(1.25).map(|p| p.x), Some(10.5));
        assert_eq!(track.position_at(2.5).map(|p| p.x), Some(14.0));
        assert_eq!(track.bracketed_position_at(2.5, 1.0), Bracketed::Wait);
        assert_eq!(
            track.bracketed_position_at(2.0, 1.0),
            Bracketed::At(Ned::new(12.0, 0.0, 0.0))
        );
        assert_eq!(
            track.bracketed_position_at(1.5, 1.0),
            Bracketed::At(Ned::new(11.0, 0.0, 0.0))
        );
        // A gap longer than the timeout: the path inside it is unknown.
        assert_eq!(track.bracketed_position_at(1.5, 0.5), Bracketed::Never);
        assert_eq!(track.bracketed_position_at(0.5, 1.0), Bracketed::Never);
        assert_eq!(track.position_at(0.5), None);
        assert!(track.is_fresh(2.4, 0.5));
        assert!(!track.is_fresh(2.6, 0.5));
    }
}
