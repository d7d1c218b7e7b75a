//! `kind = "paper"`: the cooperative estimators (21), (22) and the controller (23)–(24), as
//! printed.
//!
//! Order within one step k of agent i (the docking core's order, per edge):
//! 1. φ^j_{k−1} = s^j(t_k) − s^j(t_{k−1}) for each in-neighbour from its broadcasts, aligned to
//!    this agent's step times; φ^ij = φ^i − φ^j (φ⁰ = 0 for the landmark).
//! 2. (22) q̂^i_{k−1} → q̂^i_k with p̂^ij_{k−1} and q̂^j_{k−1} (q̂⁰ = 0, x₀* = 0).
//! 3. (21) p̂^ij_{k−1} → p̂^ij_k from d^ij_{k−1}, d^ij_k and φ^ij_{k−1}.
//! 4. The running sums of (24) absorb φ^ij_{k−1}; an edge may take a trigger at k.
//! 5. (24) ξ^i_k = max_j ξ^ij_k; (9) σ^i_k with period a_i; (23) ū^i_k = proj_U(−βq̂^i_k + C f(ξ^i_k) σ^i_k).
//!
//! A missing range on one edge: that edge's (21) correction waits for the next range and then
//! uses the displacement accumulated since the last one, for which (20) holds just as well.
//! A missing in-neighbour: the agent holds (ū = 0) and its estimators wait; the displacement
//! accumulated while holding enters the next step as one.
//! The initial edge estimates are p̂^ij₀ = x_ij*, the ones consistent with q̂^i₀ = q̂^j₀ = 0 in (22).

use super::StepClock;
use super::separation::{NeighborGeometry, SeparationGuard, SeparationGuardActive};
use super::{
    AgentInput, AgentOutput, AgentParams, AgentState, FormationStepError, NodeId, RangeSample,
};
use crate::docking::controller::{self, TriggerPoint};
use crate::docking::{Excitation, TriggerParams, TriggerSet};
use crate::geometry::Ned;

#[derive(Debug, Clone, PartialEq)]
struct PaperEdge {
    peer: NodeId,
    /// a_ij.
    weight: f64,
    /// x_ij* = x_i* − x_j*.
    offset_m: Ned,
    /// p̂^ij at the last range used by (21).
    p_hat_at_range_m: Ned,
    /// Σφ^ij since that range.
    phi_since_range_m: Ned,
    /// d^ij at the last range.
    last_range_m: Option<f64>,
    triggers: TriggerSet,
    /// s^j(t_{k−1}) and q̂^j_{k−1} as aligned at the previous step.
    previous_neighbor: Option<(Ned, Ned)>,
}

impl PaperEdge {
    /// p̂^ij_k: the estimate at the last range carried forward by the displacements since.
    fn p_hat_m(&self) -> Ned {
        self.p_hat_at_range_m + self.phi_since_range_m
    }
}

/// The paper's formation agent.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperAgent {
    params: AgentParams,
    edges: Vec<PaperEdge>,
    clock: StepClock,
    q_hat_m: Ned,
    excitation: Excitation,
    /// s^i = Σφ^i (m).
    position_m: Ned,
    /// φ^i accumulated while holding.
    pending_m: Ned,
    /// `None` when the mission sets no `formation.min_separation_m`.
    guard: Option<SeparationGuard>,
}

impl PaperAgent {
    pub fn new(params: AgentParams) -> Self {
        let dimension = params.dimension;
        let edges = params
            .neighbors
            .iter()
            .map(|n| PaperEdge {
                peer: n.id,
                weight: n.weight,
                offset_m: params.relative_offset_m(n),
                p_hat_at_range_m: params.relative_offset_m(n),
                phi_since_range_m: Ned::zeros(),
                last_range_m: None,
                triggers: TriggerSet::new(
                    dimension,
                    TriggerParams {
                        count: n.triggers,
                        ..params.triggers
                    },
                ),
                previous_neighbor: None,
            })
            .collect();
        let clock = StepClock::new(&params.neighbors);
        Self {
            edges,
            clock,
            q_hat_m: Ned::zeros(),
            excitation: Excitation::new(dimension, &params.excitation),
            position_m: Ned::zeros(),
            pending_m: Ned::zeros(),
            guard: SeparationGuard::new(&params),
            params,
        }
    }

    pub fn params(&self) -> &AgentParams {
        &self.params
    }

    /// q̂^i after the last step (m).
    pub fn q_hat_m(&self) -> Ned {
        self.q_hat_m
    }

    /// Each edge's neighbour position s^j and estimate q̂^j at t_k: the newest state carried
    /// to t_k with the velocity it broadcast, or as received when `align_neighbor_states` is
    /// off; zeros for a neighbour never heard.
    fn neighbours_at(&self, t: f64) -> Vec<(Ned, Ned)> {
        let dimension = self.params.dimension;
        let align = self.params.align_neighbor_states;
        self.edges
            .iter()
            .map(|e| match self.clock.inbox.track(e.peer) {
                None => (Ned::zeros(), Ned::zeros()),
                Some(track) if !align => {
                    let latest = track.latest();
                    let position = latest.map(|l| l.position_m).unwrap_or_default();
                    let q_hat = latest.and_then(|l| l.q_hat_m).unwrap_or_default();
                    (dimension.project(position), dimension.project(q_hat))
                }
                Some(track) => {
                    let latest = track.latest();
                    let position = track.position_at(t).unwrap_or_default();
                    let q_hat = latest
                        .and_then(|l| l.q_hat_m.map(|q| q + l.velocity_m_s * (t - l.time_s)))
                        .unwrap_or_default();
                    (dimension.project(position), dimension.project(q_hat))
                }
            })
            .collect()
    }

    /// One sampling instant; see the module doc for the order.
    pub fn step(&mut self, input: &AgentInput<'_>) -> Result<AgentOutput, FormationStepError> {
        let dimension = self.params.dimension;
        let (k, t, phi_i) = self.clock.begin(input, dimension)?;
        self.position_m += phi_i;
        self.pending_m += phi_i;

        let timeout = self.params.neighbor_timeout_s;
        if let Some(missing) = self.clock.inbox.first_missing(t, timeout) {
            return Ok(self.output(k, t, Ned::zeros(), None, Some(missing)));
        }
        let phi_i = std::mem::take(&mut self.pending_m);

        // Step 1: neighbour positions and estimates aligned to t_k (or as received).
        let aligned = self.neighbours_at(t);

        // Step 2: (22), with p̂^ij_{k−1} and q̂^j_{k−1}.
        if k > 0 {
            let x_i = self.params.offset_m;
            let mut consensus = Ned::zeros();
            for (e, n) in self.edges.iter().zip(&self.params.neighbors) {
                let q_hat_j = e.previous_neighbor.map_or(Ned::zeros(), |(_, q)| q);
                consensus += (e.p_hat_m() - (self.q_hat_m + x_i - q_hat_j - n.offset_m)) * e.weight;
            }
            self.q_hat_m = dimension.project(self.q_hat_m + phi_i + consensus);
        }

        // Steps 3–4: (21) and the running sums of (24), per edge.
        let gamma = self.params.gains.gamma;
        let q_hat_i = self.q_hat_m;
        let mut xi = 0.0f64;
        for (e, (position_j, q_hat_j)) in self.edges.iter_mut().zip(&aligned) {
            let range = input
                .ranges
                .iter()
                .find(|r| r.peer == e.peer)
                .map(|r| r.range_m);
            let phi_j = e
                .previous_neighbor
                .map_or(Ned::zeros(), |(previous, _)| position_j - previous);
            let phi_ij = if k == 0 { Ned::zeros() } else { phi_i - phi_j };
            e.phi_since_range_m += phi_ij;
            e.triggers.accumulate(&phi_ij);
            if let Some(d) = range {
                if let Some(previous_d) = e.last_range_m {
                    // (21): ε^ij = ½(d_k² − d_{k−1}² − ‖φ^ij‖²) − φ^ijᵀ p̂^ij_{k−1}.
                    let phi = e.phi_since_range_m;
                    let epsilon = 0.5 * (d * d - previous_d * previous_d - phi.norm_squared())
                        - phi.dot(&e.p_hat_at_range_m);
                    e.p_hat_at_range_m =
                        dimension.project(e.p_hat_at_range_m + phi + phi * (gamma * epsilon));
                } else {
                    e.p_hat_at_range_m = e.p_hat_m();
                }
                e.phi_since_range_m = Ned::zeros();
                e.last_range_m = Some(d);
            }
            e.previous_neighbor = Some((*position_j, *q_hat_j));
            // (24): ξ^ij = max(ζ^ij, |d^ij − ‖x_ij*‖|), ζ^ij over the n̄_ij triggers.
            if let Some(d) = e.last_range_m {
                let q_hat_ij = q_hat_i - q_hat_j;
                e.triggers.update(k, d, &q_hat_ij, &e.offset_m);
                let points: &[TriggerPoint] = e.triggers.points();
                xi = xi.max(controller::error_indicator(d, &e.offset_m, points).xi_m);
            }
        }

        // Step 5: (23) with ξ^i of (24) and this agent's σ^i.
        let g = &self.params.gains;
        let sigma = self.excitation.sigma();
        let unsaturated = controller::control_input(
            &self.q_hat_m,
            g.beta,
            g.c,
            self.params.shaping.apply(xi),
            &sigma,
        );
        let (velocity, _) = controller::project_to_speed_bound(&unsaturated, g.max_speed_m_s);
        self.excitation.advance();
        let (velocity, separation) = self.guarded(t, input.ranges, dimension.project(velocity));
        let mut output = self.output(k, t, velocity, Some(xi), None);
        output.separation = separation;
        Ok(output)
    }

    /// The separation guard over (23)'s velocity, with p̂^ij of (21) as the relative positions.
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
                NeighborGeometry {
                    relative_m: Some(e.p_hat_m()),
                    ..NeighborGeometry::heard(e.peer, track, t, self.position_m, dimension)
                }
            })
            .collect();
        guard.apply(t, ranges, velocity, &geometry)
    }

    fn output(
        &self,
        k: u64,
        t: f64,
        velocity: Ned,
        xi: Option<f64>,
        missing: Option<NodeId>,
    ) -> AgentOutput {
        let broadcast = AgentState {
            id: self.params.id,
            time_s: t,
            position_m: self.position_m,
            velocity_m_s: velocity,
            q_hat_m: Some(self.q_hat_m + self.pending_m),
            q_std_m: None,
        };
        AgentOutput::broadcasting(k, broadcast, xi, missing, self.clock.inbox.ignored())
    }
}
