//! Formation control over a directed acyclic graph, Section IV of Cao, Qiu & Xie (IEEE TCNS
//! 2020), as a pure, step-driven core: one [`FormationAgent`] per robot, no clock, I/O, logging or
//! async (the same rules as [`crate::docking`]). One [`FormationAgent::step`] is one sampling
//! instant k of that robot; robots need not be in lockstep.
//!
//! | paper | here | unit |
//! |---|---|---|
//! | node 0 (the landmark, p⁰ = p*, x₀* = 0, q̂⁰ = 0, φ⁰ = 0) | [`NodeId::LANDMARK`] | — |
//! | i ∈ 𝒱, N̄_i, a_ij | [`AgentParams::id`], [`AgentParams::neighbors`], [`NeighborParams::weight`] | — |
//! | x_i*, x_ij* = x_i* − x_j* | [`AgentParams::offset_m`], [`NeighborParams::offset_m`] | m, NED |
//! | φ^i_{k−1} | [`AgentInput::displacement_m`] | m, NED |
//! | d^ij_k | [`AgentInput::ranges`] | m |
//! | φ^j, q̂^j (communicated, Fig. 3) | [`AgentState`] in [`AgentInput::neighbors`] | m |
//! | p̂^ij, (21) | [`paper`] | m |
//! | q̂^i, (22) | [`AgentOutput::q_hat_m`] | m |
//! | ū^i, (23); ξ^i, ζ^ij, n̄_ij, (24) | [`AgentOutput::velocity_m_s`], [`AgentOutput::xi_m`], [`NeighborParams::triggers`] | m/s, m |
//! | a_i, σ^i, Assumption IV.1 | [`AgentParams::excitation`] | steps |
//! | 𝒱_l (layers by longest path from 0) | [`graph::Graph::layers`] | — |
//! | — (not in the paper: the separation guard) | [`AgentParams::min_separation_m`], [`AgentOutput::separation`] | m |
//!
//! Two kinds ([`FormationEstimator`]):
//! - **`paper`**: (21) per in-neighbour, (22), (23)–(24), exactly as printed (with |·| in ζ^ij as
//!   in (12); the proof's (31) needs it).
//! - **`robust`** (default): the docking core's robust estimator ([`crate::docking::RobustLaw`])
//!   run once per edge on the relative displacement φ^i − φ^j and the range d^ij, then combined
//!   into q̂^i and flown with (23) saturated at U. See [`robust`].
//!
//! **Asynchrony.** Each robot broadcasts an [`AgentState`] (its id, the sender's timestamp, its
//! position in its own odometry frame, its last velocity command and its q̂) every period. A
//! receiver keeps a short history per in-neighbour and forms φ^j from positions aligned to its
//! own step times (interpolated between received states, extrapolated with the sent velocity
//! past the newest one). Timestamps are on a clock shared by the robots (the service's job);
//! an in-neighbour whose newest state is older than `neighbor_timeout_s` — or that was never
//! heard — counts as missing and the agent holds (zero velocity), as for a stale range.
//! States from ids that are not in-neighbours are ignored and counted.
//!
//! **Separation guard** (optional, `formation.min_separation_m`): an agent backs off an
//! in-neighbour vehicle it measures too close, overriding (23) until the separation is restored;
//! see [`separation`] for what it can and cannot see.
//!
//! Besides the agents: [`mission`] (formation mission files, from text), [`sim`] (all agents in
//! one process with delayed and lost messages), and [`summary`] (what a run reports).
//! Reading files, printing and drawing are [`crate::report::formation`]'s.

pub mod graph;
pub mod mission;
mod neighbor;
pub mod paper;
pub mod robust;
pub mod separation;
pub mod sim;
pub mod summary;

use crate::docking::{ExcitationParams, Gains, RobustParams, Shaping, TriggerParams};
use crate::geometry::{Dimension, Ned};

pub use paper::PaperAgent;
pub use robust::RobustAgent;

/// A node of the graph Ḡ: 0 is the landmark (the beacon), agents are 1, 2, ….
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(pub u32);

impl NodeId {
    /// Node 0 of Ḡ: the landmark.
    pub const LANDMARK: NodeId = NodeId(0);

    pub fn is_landmark(self) -> bool {
        self == Self::LANDMARK
    }
}

impl std::fmt::Display for NodeId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// One in-neighbour j ∈ N̄_i of an agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighborParams {
    pub id: NodeId,
    /// a_ij > 0 of (22); Σ_j a_ij < 1 (5).
    pub weight: f64,
    /// x_j* (m, NED); 0 for the landmark.
    pub offset_m: Ned,
    /// n̄_ij ≥ 0: triggering instants of (24) on this edge.
    pub triggers: usize,
}

/// Everything that defines one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentParams {
    pub id: NodeId,
    pub dimension: Dimension,
    /// x_i*: this agent's place relative to the landmark (m, NED).
    pub offset_m: Ned,
    /// γ, β, C, T, U; (25) γ(2TU)² < 2 and (15) are checked at mission load.
    pub gains: Gains,
    /// a_i and ρ₀, b₁, b₂ of this agent's excitation (9).
    pub excitation: ExcitationParams,
    /// Trigger policy of (24); `count` is replaced per edge by [`NeighborParams::triggers`].
    pub triggers: TriggerParams,
    pub shaping: Shaping,
    /// N̄_i, in the mission's order.
    pub neighbors: Vec<NeighborParams>,
    /// An in-neighbour whose newest state is older than this counts as missing (s).
    pub neighbor_timeout_s: f64,
    /// `formation.min_separation_m` (m): the distance below which the separation guard backs
    /// this agent off its vehicle in-neighbours; `None` = no guard, the law alone.
    pub min_separation_m: Option<f64>,
    /// `formation.align_neighbor_states` (default true): a neighbour's state is carried to the
    /// time it is used — the paper law extrapolates the newest state with the velocity it
    /// broadcast, the robust law interpolates between the states around each range's time
    /// (waiting for the later one). False uses the newest state as received: the switch that
    /// measures what alignment buys under a late radio (`cargo bench --bench radio`).
    pub align_neighbor_states: bool,
}

impl AgentParams {
    /// x_ij* = x_i* − x_j* (m).
    pub fn relative_offset_m(&self, neighbor: &NeighborParams) -> Ned {
        self.dimension.project(self.offset_m - neighbor.offset_m)
    }
}

/// Which law the agents fly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FormationEstimator {
    /// (21), (22), (23)–(24) as printed.
    Paper,
    /// The docking robust estimator per edge; see [`robust`].
    Robust(RobustParams),
}

/// What an agent broadcasts every period, and what it receives from each in-neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentState {
    /// Sender.
    pub id: NodeId,
    /// When the sender took the step this state comes from, on the shared clock (s).
    pub time_s: f64,
    /// s^j: the sender's position in its own odometry frame, Σφ^j since its first step (m, NED).
    pub position_m: Ned,
    /// ū^j: the velocity the sender commanded at that step (m/s, NED); used to extrapolate
    /// s^j past `time_s`.
    pub velocity_m_s: Ned,
    /// q̂^j at `time_s` (m, NED); `None` while the sender has no estimate yet.
    pub q_hat_m: Option<Ned>,
    /// Largest standard deviation of q̂^j (m); `None` for the paper's law.
    pub q_std_m: Option<f64>,
}

/// A range measured at this step to one in-neighbour (or to the landmark).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeSample {
    pub peer: NodeId,
    /// d^ij_k (m).
    pub range_m: f64,
    /// How far the range moves per metre of height-estimate error, when the caller made it
    /// horizontal with that estimate (the 2-D law's landmark range:
    /// [`crate::docking::StepInput::height_sensitivity`]); 0 otherwise. Finite, ≥ 0.
    pub height_sensitivity: f64,
}

impl RangeSample {
    /// A range as measured, not made horizontal (sensitivity 0).
    pub fn measured(peer: NodeId, range_m: f64) -> Self {
        Self {
            peer,
            range_m,
            height_sensitivity: 0.0,
        }
    }
}

/// The measurements and messages of one sampling instant of one agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentInput<'a> {
    /// t_k on the clock shared with the other agents (s); strictly increasing.
    pub time_s: f64,
    /// φ^i_{k−1} = s^i_k − s^i_{k−1} from the vehicle's own position estimate (m, NED). Ignored
    /// at the first step.
    pub displacement_m: Ned,
    /// Fresh ranges this period; any in-neighbour may be missing.
    pub ranges: &'a [RangeSample],
    /// The newest state received from each in-neighbour (repeating an old one is harmless).
    pub neighbors: &'a [AgentState],
}

/// Why an agent commands zero velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldReason {
    /// This in-neighbour was never heard, or its newest state is older than the timeout.
    NeighborMissing(NodeId),
}

/// Everything observable about one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentOutput {
    /// k of this agent.
    pub step: u64,
    /// ū^i_k, ‖ū‖ ≤ U (m/s, NED); zero while holding.
    pub velocity_m_s: Ned,
    /// q̂^i_k (m, NED): the target is at −q̂ from the vehicle; `None` while acquiring (robust).
    pub q_hat_m: Option<Ned>,
    /// Largest std of q̂^i (m), robust kind only.
    pub q_std_m: Option<f64>,
    /// ξ^i_k of (24) (m); `None` for the robust kind.
    pub xi_m: Option<f64>,
    /// `Some` when holding.
    pub hold: Option<HoldReason>,
    /// The state to broadcast to the out-neighbours now.
    pub broadcast: AgentState,
    /// States received so far from ids that are not in-neighbours (ignored).
    pub ignored_states: u64,
    /// `Some` while the separation guard overrides the law; `velocity_m_s` is then the guard's.
    pub separation: Option<separation::SeparationGuardActive>,
}

/// Inputs the core refuses; the state is left untouched.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FormationStepError {
    #[error("time {time_s} s is not finite or not after the previous step")]
    InvalidTime { time_s: f64 },
    #[error("displacement is not finite")]
    InvalidDisplacement,
    #[error("range {range_m} m to {peer} is not a finite non-negative number")]
    InvalidRange { peer: NodeId, range_m: f64 },
    #[error(
        "height sensitivity {sensitivity} of the range to {peer} is not a finite non-negative number"
    )]
    InvalidHeightSensitivity { peer: NodeId, sensitivity: f64 },
    #[error("state from {id} is not finite")]
    InvalidState { id: NodeId },
}

impl AgentOutput {
    /// Step k's output: the velocity and the estimate it commands are the ones it broadcasts;
    /// holding for `missing` when that neighbour is missing.
    pub(crate) fn broadcasting(
        step: u64,
        broadcast: AgentState,
        xi_m: Option<f64>,
        missing: Option<NodeId>,
        ignored_states: u64,
    ) -> Self {
        AgentOutput {
            step,
            velocity_m_s: broadcast.velocity_m_s,
            q_hat_m: broadcast.q_hat_m,
            q_std_m: broadcast.q_std_m,
            xi_m,
            hold: missing.map(HoldReason::NeighborMissing),
            broadcast,
            ignored_states,
            separation: None,
        }
    }
}

/// What every agent keeps between steps besides its law: the neighbours' states received, the
/// last step's time and the next step's index.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StepClock {
    pub(crate) inbox: neighbor::Inbox,
    last_time_s: Option<f64>,
    next_step: u64,
}

impl StepClock {
    pub(crate) fn new(neighbors: &[NeighborParams]) -> Self {
        StepClock {
            inbox: neighbor::Inbox::new(neighbors),
            last_time_s: None,
            next_step: 0,
        }
    }

    /// The start of every agent's step: the input checked against the last step's time, the
    /// neighbours' states received, the step counted; returns k, t_k and φ^i_k, this step's
    /// displacement in the law's dimension (zero at k = 0, where there is none yet).
    pub(crate) fn begin(
        &mut self,
        input: &AgentInput<'_>,
        dimension: Dimension,
    ) -> Result<(u64, f64, Ned), FormationStepError> {
        validate_input(input, self.last_time_s)?;
        let k = self.next_step;
        let t = input.time_s;
        self.inbox.receive(input.neighbors);
        let phi = if k == 0 {
            Ned::zeros()
        } else {
            dimension.project(input.displacement_m)
        };
        self.last_time_s = Some(t);
        self.next_step = k + 1;
        Ok((k, t, phi))
    }
}

/// Rejects malformed input before any state changes.
fn validate_input(
    input: &AgentInput<'_>,
    last_time_s: Option<f64>,
) -> Result<(), FormationStepError> {
    let t = input.time_s;
    if !t.is_finite() || last_time_s.is_some_and(|last| t <= last) {
        return Err(FormationStepError::InvalidTime { time_s: t });
    }
    if !input.displacement_m.iter().all(|v| v.is_finite()) {
        return Err(FormationStepError::InvalidDisplacement);
    }
    for r in input.ranges {
        if !(r.range_m.is_finite() && r.range_m >= 0.0) {
            return Err(FormationStepError::InvalidRange {
                peer: r.peer,
                range_m: r.range_m,
            });
        }
        if !(r.height_sensitivity.is_finite() && r.height_sensitivity >= 0.0) {
            return Err(FormationStepError::InvalidHeightSensitivity {
                peer: r.peer,
                sensitivity: r.height_sensitivity,
            });
        }
    }
    for s in input.neighbors {
        let finite = s.time_s.is_finite()
            && s.position_m.iter().all(|v| v.is_finite())
            && s.velocity_m_s.iter().all(|v| v.is_finite())
            && s.q_hat_m.is_none_or(|q| q.iter().all(|v| v.is_finite()))
            && s.q_std_m.is_none_or(f64::is_finite);
        if !finite {
            return Err(FormationStepError::InvalidState { id: s.id });
        }
    }
    Ok(())
}

/// One agent of either kind, stepped the same way.
#[derive(Debug, Clone, PartialEq)]
pub enum FormationAgent {
    Paper(PaperAgent),
    Robust(RobustAgent),
}

impl FormationAgent {
    pub fn new(params: AgentParams, estimator: FormationEstimator) -> Self {
        match estimator {
            FormationEstimator::Paper => FormationAgent::Paper(PaperAgent::new(params)),
            FormationEstimator::Robust(r) => FormationAgent::Robust(RobustAgent::new(params, r)),
        }
    }

    /// One sampling instant of this agent.
    pub fn step(&mut self, input: &AgentInput<'_>) -> Result<AgentOutput, FormationStepError> {
        match self {
            FormationAgent::Paper(a) => a.step(input),
            FormationAgent::Robust(a) => a.step(input),
        }
    }
}
