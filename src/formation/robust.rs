//! `kind = "robust"`: the docking core's robust estimator run once per edge, combined into q̂^i,
//! flown with (23) saturated at U.
//!
//! **Per edge.** Let s^i be agent i's position in its own odometry frame (Σφ^i) and s^j the
//! neighbour's in its frame. Then p^ij = s^i − s^j + o^ij with o^ij a constant (the difference of
//! the frames' origins, slowly moved by drift), and d^ij = ‖p^ij‖ = ‖(s^i − s^j) − θ‖ with
//! θ = −o^ij: the landmark problem of [`crate::docking::robust`] with the relative displacement
//! φ^ij = φ^i − φ^j in place of φ. So each edge is a [`RobustLaw`] fed (d^ij, Δ(s^i − s^j)) with
//! offset x_ij*; its q̂ + x_ij* is p̂^ij at the fed instant, which gives ô^ij. For the landmark
//! s⁰ = 0 and this is exactly the docking estimator. The edge law's own controller output is
//! not used.
//!
//! **Time alignment.** A range to neighbour j taken at t waits until a state of j at or after t
//! has arrived; s^j(t) is then interpolated between the two states around t. A delayed or lost
//! message delays that edge's update, never misaligns it; a range taken while j was silent for
//! longer than `neighbor_timeout_s` is dropped.
//!
//! **Combination.** With c^j = s^j − q̂^j (where j thinks its target is, in its frame; constant
//! once j's estimate is), q^i = p^ij − x_ij* + q^j gives q̂^i = s^i + ô^ij − x_ij* − c^j: the
//! neighbour's *current* position cancels, so the control uses only this agent's own newest
//! position. Edges are combined by inverse variance (edge std² + the neighbour's q̂ std²) — the
//! fixed point of (22) with the weights a_ij replaced by the estimates' information.
//!
//! **Control.** While no edge is usable (its estimator still acquiring, or the neighbour has no
//! q̂ yet) the agent flies the docking core's acquisition pattern; then (23) with the excitation
//! amplitude f(min(‖q̂^i‖, κ·std(q̂^i))), as the docking robust law's f(min(ξ̂, κσ_θ)) (‖q‖ bounds
//! ξ by (31)).

use std::collections::VecDeque;

use super::StepClock;
use super::neighbor::Bracketed;
use super::separation::{NeighborGeometry, SeparationGuard, SeparationGuardActive};
use super::{
    AgentInput, AgentOutput, AgentParams, AgentState, FormationStepError, NodeId, RangeSample,
};
use crate::docking::survey::pattern_velocity;
use crate::docking::{
    DockingParams, RobustLaw, RobustParams, StepInput, TriggerParams, controller,
};
use crate::geometry::Ned;

/// Ranges kept per edge while waiting for the neighbour state that brackets them.
const MAX_PENDING: usize = 256;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Observation {
    time_s: f64,
    /// s^i at `time_s`.
    position_m: Ned,
    range_m: f64,
    height_sensitivity: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct RobustEdge {
    peer: NodeId,
    /// x_ij*.
    offset_m: Ned,
    law: RobustLaw,
    pending: VecDeque<Observation>,
    last_fed_relative_m: Option<Ned>,
    /// ô^ij and the std of the edge estimate, once the edge law tracks.
    frame_offset: Option<(Ned, f64)>,
}

impl RobustEdge {
    /// One range with the relative position s^i − s^j at the instant it was taken, and its
    /// sensitivity to the height estimate ([`RangeSample::height_sensitivity`]).
    fn feed(&mut self, relative_m: Ned, range_m: f64, height_sensitivity: f64) {
        let displacement = self
            .last_fed_relative_m
            .map_or(Ned::zeros(), |last| relative_m - last);
        self.last_fed_relative_m = Some(relative_m);
        // Inputs were validated by the agent; the edge law cannot refuse them.
        let input = StepInput {
            height_sensitivity,
            ..StepInput::fresh(range_m, displacement)
        };
        if let Ok(out) = self.law.step(input)
            && let Some(std) = out.landmark_std_m
        {
            let p_hat = out.q_hat_m + self.offset_m;
            self.frame_offset = Some((p_hat - relative_m, std));
        }
    }
}

/// The robust formation agent.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustAgent {
    params: AgentParams,
    robust: RobustParams,
    edges: Vec<RobustEdge>,
    clock: StepClock,
    excitation: crate::docking::Excitation,
    position_m: Ned,
    acquisition_steps: u64,
    /// `None` when the mission sets no `formation.min_separation_m`.
    guard: Option<SeparationGuard>,
}

impl RobustAgent {
    pub fn new(params: AgentParams, robust: RobustParams) -> Self {
        let dimension = params.dimension;
        let n = dimension.n();
        let edges = params
            .neighbors
            .iter()
            .map(|nb| {
                let offset_m = params.relative_offset_m(nb);
                // Two position estimates' errors add on an edge between two vehicles.
                let edge_robust = if nb.id.is_landmark() {
                    robust
                } else {
                    RobustParams {
                        position_std_m: robust.position_std_m * std::f64::consts::SQRT_2,
                        drift_m_per_sqrt_s: robust.drift_m_per_sqrt_s * std::f64::consts::SQRT_2,
                        ..robust
                    }
                };
                RobustEdge {
                    peer: nb.id,
                    offset_m,
                    law: RobustLaw::new(
                        DockingParams {
                            dimension,
                            offset_m,
                            gains: params.gains,
                            excitation: params.excitation,
                            triggers: TriggerParams {
                                count: n,
                                ..params.triggers
                            },
                            shaping: params.shaping,
                            initial_q_hat_m: Ned::zeros(),
                        },
                        edge_robust,
                    ),
                    pending: VecDeque::new(),
                    last_fed_relative_m: None,
                    frame_offset: None,
                }
            })
            .collect();
        let clock = StepClock::new(&params.neighbors);
        Self {
            edges,
            clock,
            excitation: crate::docking::Excitation::new(dimension, &params.excitation),
            position_m: Ned::zeros(),
            acquisition_steps: 0,
            guard: SeparationGuard::new(&params),
            robust,
            params,
        }
    }

    pub fn params(&self) -> &AgentParams {
        &self.params
    }

    /// Feeds each neighbour edge's queued ranges once the neighbour's position at the range's
    /// time is known (interpolated between the states around it), or at once with the newest
    /// state when `align_neighbor_states` is off; ranges that cannot be aligned are dropped.
    fn feed_aligned_ranges(&mut self) {
        let dimension = self.params.dimension;
        let max_gap_s = self.params.neighbor_timeout_s;
        let align = self.params.align_neighbor_states;
        for edge in self.edges.iter_mut().filter(|e| !e.peer.is_landmark()) {
            let Some(track) = self.clock.inbox.track(edge.peer) else {
                continue;
            };
            while let Some(obs) = edge.pending.front().copied() {
                let aligned = match track.latest() {
                    Some(latest) if !align => Bracketed::At(latest.position_m),
                    _ => track.bracketed_position_at(obs.time_s, max_gap_s),
                };
                match aligned {
                    Bracketed::Wait => break,
                    // Before the kept history, or inside a silence: cannot be aligned.
                    Bracketed::Never => {
                        edge.pending.pop_front();
                    }
                    Bracketed::At(position_j) => {
                        edge.pending.pop_front();
                        edge.feed(
                            dimension.project(obs.position_m - position_j),
                            obs.range_m,
                            obs.height_sensitivity,
                        );
                    }
                }
            }
        }
    }

    /// One sampling instant.
    pub fn step(&mut self, input: &AgentInput<'_>) -> Result<AgentOutput, FormationStepError> {
        let dimension = self.params.dimension;
        let (k, t, phi_i) = self.clock.begin(input, dimension)?;
        if k > 0 {
            self.position_m += phi_i;
        }

        // Ranges: the landmark's at once (s⁰ = 0), the neighbours' once aligned.
        for r in input.ranges {
            let Some(edge) = self.edges.iter_mut().find(|e| e.peer == r.peer) else {
                continue;
            };
            if edge.peer.is_landmark() {
                edge.feed(self.position_m, r.range_m, r.height_sensitivity);
            } else {
                if edge.pending.len() == MAX_PENDING {
                    edge.pending.pop_front();
                }
                edge.pending.push_back(Observation {
                    time_s: t,
                    position_m: self.position_m,
                    range_m: r.range_m,
                    height_sensitivity: r.height_sensitivity,
                });
            }
        }
        self.feed_aligned_ranges();

        let timeout = self.params.neighbor_timeout_s;
        let missing = self.clock.inbox.first_missing(t, timeout);
        let estimate = self.combined_estimate();
        let g = &self.params.gains;
        let velocity = match (missing, estimate) {
            (Some(_), _) => Ned::zeros(),
            (None, None) => {
                let v = pattern_velocity(
                    dimension,
                    self.robust.acquisition_radius_m,
                    g.max_speed_m_s,
                    g.period_s,
                    self.acquisition_steps,
                );
                self.acquisition_steps += 1;
                v
            }
            (None, Some((q_hat, std))) => {
                let sigma = self.excitation.sigma();
                // ‖q̂‖ bounds ξ (31), so min(‖q̂‖, κσ) is the docking law's min(ξ̂, κσ_θ):
                // no excitation once at the estimated target, little once the estimate is good.
                let level = q_hat
                    .norm()
                    .min(self.robust.excitation_uncertainty_gain * std);
                let u = controller::control_input(
                    &q_hat,
                    g.beta,
                    g.c,
                    self.params.shaping.apply(level),
                    &sigma,
                );
                self.excitation.advance();
                controller::project_to_speed_bound(&u, g.max_speed_m_s).0
            }
        };
        let (velocity, separation) = match missing {
            None => self.guarded(t, input.ranges, dimension.project(velocity)),
            Some(_) => (dimension.project(velocity), None),
        };
        let (q_hat, q_std) = (estimate.map(|e| e.0), estimate.map(|e| e.1));
        let broadcast = AgentState {
            id: self.params.id,
            time_s: t,
            position_m: self.position_m,
            velocity_m_s: velocity,
            q_hat_m: q_hat,
            q_std_m: q_std,
        };
        let ignored = self.clock.inbox.ignored();
        let mut output = AgentOutput::broadcasting(k, broadcast, None, missing, ignored);
        output.separation = separation;
        Ok(output)
    }

    /// The separation guard over the law's velocity, with p̂^ij = s^i − s^j(t) + ô^ij from each
    /// edge that tracks (none while acquiring).
    fn guarded(
        &mut self,
        t: f64,
        ranges: &[RangeSample],
        velocity: Ned,
    ) -> (Ned, Option<SeparationGuardActive>) {
        let Some(guard) = &mut self.guard else {
            return (velocity, None);
        };
        let dimension = self.params.dimension;
        let geometry: Vec<NeighborGeometry> = self
            .edges
            .iter()
            .filter(|e| !e.peer.is_landmark())
            .map(|e| {
                let track = self.clock.inbox.track(e.peer);
                let heard = NeighborGeometry::heard(e.peer, track, t, self.position_m, dimension);
                NeighborGeometry {
                    relative_m: e
                        .frame_offset
                        .and_then(|(offset, _)| Some(heard.odometry_relative_m? + offset)),
                    ..heard
                }
            })
            .collect();
        guard.apply(t, ranges, velocity, &geometry)
    }

    /// q̂^i and its std from every usable edge, by inverse variance; `None` if none is usable.
    fn combined_estimate(&self) -> Option<(Ned, f64)> {
        let mut information = 0.0;
        let mut weighted = Ned::zeros();
        for edge in &self.edges {
            let Some((frame_offset, edge_std)) = edge.frame_offset else {
                continue;
            };
            let (target_point, neighbor_var) = if edge.peer.is_landmark() {
                (Ned::zeros(), 0.0)
            } else {
                let Some(latest) = self.clock.inbox.track(edge.peer).and_then(|tr| tr.latest())
                else {
                    continue;
                };
                let Some(q_hat_j) = latest.q_hat_m else {
                    continue;
                };
                (
                    latest.position_m - q_hat_j,
                    latest.q_std_m.unwrap_or(0.0).powi(2),
                )
            };
            let estimate = self.position_m + frame_offset - edge.offset_m - target_point;
            let w = 1.0 / (edge_std * edge_std + neighbor_var).max(1e-8);
            information += w;
            weighted += estimate * w;
        }
        (information > 0.0).then(|| {
            (
                self.params.dimension.project(weighted / information),
                (1.0 / information).sqrt(),
            )
        })
    }
}
