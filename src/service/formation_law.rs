//! The formation law as the mission controller flies it: one [`FormationAgent`] (Section IV)
//! fed from the vehicle's tag and the MAVLink network, pure like the controller around it.
//!
//! What it adds to the core:
//! - **Tag ids → nodes.** The tag reports peers by tag id; the mission maps them to agent ids
//!   (the landmark's anchor id is node 0). Ranges from peers that are not in-neighbours are
//!   ignored; only samples newer than the last step are fed (the tag is faster or slower than
//!   the loop).
//! - **Clocks.** A sender stamps its state with its own service clock. The receiver maps it to
//!   its own with a one-way offset estimate: the smallest (arrival − sender time) seen so far,
//!   allowed to creep up by [`CLOCK_DRIFT_ALLOWANCE`] per second so that crystal drift between
//!   companions is followed. The estimate is off by the network's smallest latency (≈ ms on a
//!   radio, µs on loopback), never by the spread of the latencies, so no shared clock (NTP,
//!   PTP, GPS time) is needed between the vehicles.
//! - **Staleness** is the core's: a neighbour whose newest state is older than
//!   `neighbor_timeout_s` on the receiver's clock counts as missing and the agent holds.

use crate::autopilot::formation_wire::FormationState;
use crate::formation::mission::FormationMission;
use crate::formation::{
    AgentInput, AgentOutput, AgentState, FormationAgent, FormationStepError, NodeId, RangeSample,
};
use crate::geometry::Ned;
pub use crate::vocabulary::period::PeerRange;

/// How fast the clock-offset estimate may rise (s per s): 100 ppm, well above the few tens of
/// ppm two crystals drift apart.
pub const CLOCK_DRIFT_ALLOWANCE: f64 = 1e-4;
/// A sender's timestamps going back by more than this (s) mean its service restarted with a
/// new clock, not a reordered datagram: its offset is measured afresh (else the min-offset
/// filter would keep the old one and date every new state far in the past).
pub const SENDER_RESTART_BACKSTEP_S: f64 = 1.0;
/// Senders remembered (in-neighbours and others, the latter only to be counted by the core).
const MAX_SENDERS: usize = 64;

#[derive(Debug, Clone, PartialEq)]
struct Sender {
    id: NodeId,
    /// Estimated (receiver clock − sender clock) and when it was last updated (receiver s).
    offset_s: f64,
    updated_at_s: f64,
    /// The newest state's timestamp on the sender's own clock.
    sender_time_s: f64,
    /// The newest state, on the receiver's clock.
    latest: AgentState,
}

/// One agent and the bookkeeping between it and the vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationLaw {
    agent: FormationAgent,
    id: NodeId,
    /// (tag id, node) of every in-neighbour.
    peers: Vec<(u32, NodeId)>,
    /// Arrival time of the last range fed, per in-neighbour tag id.
    last_fed_rx_s: Vec<(u32, f64)>,
    senders: Vec<Sender>,
    /// Our own broadcasts echoed back by the network (ignored).
    pub echoes: u64,
    /// Senders seen to restart their clock (their offset measured afresh).
    pub restarts: u64,
}

impl FormationLaw {
    /// Agent `index` of `mission`.
    pub fn new(mission: &FormationMission, index: usize) -> Option<Self> {
        let params = mission.agents.get(index)?.clone();
        let vehicle = mission.vehicles.get(index)?;
        let anchor = vehicle.service.uwb.as_ref().map_or(0, |u| u.anchor_id.0);
        let peers = params
            .neighbors
            .iter()
            .map(|nb| {
                let tag = if nb.id.is_landmark() {
                    Some(anchor)
                } else {
                    mission
                        .agents
                        .iter()
                        .zip(&mission.vehicles)
                        .find(|(a, _)| a.id == nb.id)
                        .map(|(_, v)| v.tag_id)
                };
                tag.map(|t| (t, nb.id))
            })
            .collect::<Option<Vec<_>>>()?;
        Some(Self {
            id: params.id,
            agent: FormationAgent::new(params, mission.estimator),
            peers,
            last_fed_rx_s: Vec::new(),
            senders: Vec::new(),
            echoes: 0,
            restarts: 0,
        })
    }

    /// The in-neighbours' tag ids with their nodes.
    pub fn peers(&self) -> &[(u32, NodeId)] {
        &self.peers
    }

    /// The newest range among the in-neighbours (for the phases and the safety gate: the tag
    /// is alive and ranging something this agent needs).
    pub fn newest_range<'a>(&self, ranges: &'a [PeerRange]) -> Option<&'a PeerRange> {
        ranges
            .iter()
            .filter(|r| self.node_of(r.peer).is_some())
            .max_by(|a, b| a.rx_s.total_cmp(&b.rx_s))
    }

    fn node_of(&self, tag: u32) -> Option<NodeId> {
        self.peers.iter().find(|(t, _)| *t == tag).map(|(_, n)| *n)
    }

    /// A state received at `at_s` (receiver clock).
    pub fn receive(&mut self, at_s: f64, state: &FormationState) {
        let id = NodeId(state.agent_id);
        if id == self.id {
            self.echoes += 1;
            return;
        }
        let sample = at_s - state.time_s;
        let position = Ned::from(state.position_m);
        let velocity = Ned::from(state.velocity_m_s);
        let converted = |offset_s: f64| AgentState {
            id,
            time_s: state.time_s + offset_s,
            position_m: position,
            velocity_m_s: velocity,
            q_hat_m: state.q_hat_m.map(Ned::from),
            q_std_m: state.q_std_m,
        };
        match self.senders.iter_mut().find(|s| s.id == id) {
            Some(s) if state.time_s + SENDER_RESTART_BACKSTEP_S < s.sender_time_s => {
                s.offset_s = sample;
                s.updated_at_s = at_s;
                s.sender_time_s = state.time_s;
                s.latest = converted(sample);
                self.restarts += 1;
            }
            Some(s) => {
                let allowed = s.offset_s + CLOCK_DRIFT_ALLOWANCE * (at_s - s.updated_at_s).max(0.0);
                s.offset_s = sample.min(allowed);
                s.sender_time_s = s.sender_time_s.max(state.time_s);
                s.updated_at_s = at_s;
                s.latest = converted(s.offset_s);
            }
            None => {
                if self.senders.len() == MAX_SENDERS {
                    self.senders.remove(0);
                }
                self.senders.push(Sender {
                    id,
                    offset_s: sample,
                    updated_at_s: at_s,
                    sender_time_s: state.time_s,
                    latest: converted(sample),
                });
            }
        }
    }

    /// One step at `now_s` (receiver clock). `ranges` are the tag's latest per peer; those new
    /// since the last step and from in-neighbours are fed, the landmark's through
    /// `landmark_range`, which gives the range the law takes and its sensitivity to the height
    /// estimate (the 2-D law removes the vertical separation).
    pub fn step(
        &mut self,
        now_s: f64,
        displacement_m: Ned,
        ranges: &[PeerRange],
        landmark_range: impl Fn(f64) -> (f64, f64),
    ) -> Result<(AgentOutput, Option<f64>), FormationStepError> {
        let mut fed = Vec::new();
        let mut landmark_m = None;
        let mut fed_rx = Vec::new();
        for r in ranges {
            let Some(node) = self.node_of(r.peer) else {
                continue;
            };
            let last = self
                .last_fed_rx_s
                .iter()
                .find(|(t, _)| *t == r.peer)
                .map(|(_, rx)| *rx);
            if last.is_some_and(|rx| r.rx_s <= rx)
                || fed.iter().any(|s: &RangeSample| s.peer == node)
            {
                continue;
            }
            let sample = if node.is_landmark() {
                let (d, height_sensitivity) = landmark_range(r.range_m);
                landmark_m = Some(d);
                RangeSample {
                    peer: node,
                    range_m: d,
                    height_sensitivity,
                }
            } else {
                RangeSample::measured(node, r.range_m)
            };
            fed.push(sample);
            fed_rx.push((r.peer, r.rx_s));
        }
        let states: Vec<AgentState> = self.senders.iter().map(|s| s.latest).collect();
        let output = self.agent.step(&AgentInput {
            time_s: now_s,
            displacement_m,
            ranges: &fed,
            neighbors: &states,
        })?;
        for (tag, rx) in fed_rx {
            match self.last_fed_rx_s.iter_mut().find(|(t, _)| *t == tag) {
                Some(entry) => entry.1 = rx,
                None => self.last_fed_rx_s.push((tag, rx)),
            }
        }
        Ok((output, landmark_m))
    }
}

/// The wire form of a broadcast.
pub fn wire_state(state: &AgentState) -> FormationState {
    let a = |v: Ned| [v.x, v.y, v.z];
    FormationState {
        agent_id: state.id.0,
        time_s: state.time_s,
        position_m: a(state.position_m),
        velocity_m_s: a(state.velocity_m_s),
        q_hat_m: state.q_hat_m.map(a),
        q_std_m: state.q_std_m,
        ended: false,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn state(time_s: f64) -> FormationState {
        FormationState {
            agent_id: 1,
            time_s,
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            q_hat_m: None,
            q_std_m: None,
            ended: false,
        }
    }

    fn law() -> FormationLaw {
        let text = include_str!("../../config/realistic-formation-2d.toml");
        let mission = FormationMission::from_toml_str(text).unwrap();
        FormationLaw::new(&mission, 2).unwrap()
    }

    #[test]
    fn the_clock_offset_is_the_smallest_latency_and_follows_drift() {
        let mut law = law();
        // Sender clock 100 s behind; latencies 30, 5, 20 ms.
        law.receive(100.030, &state(0.0));
        law.receive(100.105, &state(0.1));
        law.receive(100.220, &state(0.2));
        let s = &law.senders[0];
        // (it may have crept up by 100 ppm of the 0.115 s since the smallest sample)
        assert!((s.offset_s - 100.005).abs() < 2e-5, "{}", s.offset_s);
        assert!((s.latest.time_s - 100.205).abs() < 2e-5);
        // A sender clock that runs slow by 50 ppm: after 1000 s the offset has grown by 50 ms
        // and the estimate follows (within the smallest latency).
        for k in 1..=10_000 {
            let t = 0.2 + 0.1 * f64::from(k);
            law.receive(100.005 + t * (1.0 + 50e-6), &state(t));
        }
        let s = &law.senders[0];
        let truth = 100.005 + 1000.2 * 50e-6;
        assert!(
            (s.offset_s - truth).abs() < 2e-3,
            "{} vs {truth}",
            s.offset_s
        );
    }

    #[test]
    fn a_sender_that_restarts_its_clock_is_dated_afresh_not_far_in_the_past() {
        let mut law = law();
        // Sender clock 100 s behind, 5 ms latency, for a minute.
        for k in 0..600 {
            let t = 0.1 * f64::from(k);
            law.receive(100.005 + t, &state(t));
        }
        // Its service restarts 5 s later: its clock starts again from 0.
        law.receive(165.005, &state(0.0));
        let s = &law.senders[0];
        assert_eq!(law.restarts, 1);
        assert!(
            (s.latest.time_s - 165.005).abs() < 1e-9,
            "{}",
            s.latest.time_s
        );
        // A datagram reordered by less than a second is not a restart.
        law.receive(165.2, &state(0.2));
        law.receive(165.25, &state(0.1));
        assert_eq!(law.restarts, 1);
    }

    #[test]
    fn maps_tags_to_in_neighbours_only() {
        let law = law();
        // Agent 3 listens to agents 1 and 2 (tags 1 and 2), not to the landmark (anchor 0).
        assert_eq!(law.peers(), &[(1, NodeId(1)), (2, NodeId(2))]);
        let ranges = [
            PeerRange {
                peer: 0,
                range_m: 5.0,
                rx_s: 3.0,
            },
            PeerRange {
                peer: 2,
                range_m: 2.0,
                rx_s: 1.0,
            },
        ];
        assert_eq!(law.newest_range(&ranges).map(|r| r.peer), Some(2));
    }
}
