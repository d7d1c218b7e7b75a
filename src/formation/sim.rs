//! The offline formation loop: every agent of a mission in one process, each flying its own
//! simulated vehicle (the plant, position-estimate and range models of [`crate::plant`]), their
//! broadcasts passed with a configurable delay and loss. Deterministic for a given seed; no I/O.
//!
//! Within one period the agents step in topological order at the same t_k, so with no delay a
//! follower receives its leaders' states of the same instant — the lockstep of the paper. Every
//! broadcast reaches every other agent (as on a shared radio); agents ignore the ones that are
//! not from in-neighbours. Loss is drawn per message and receiver.

use super::mission::{FormationMission, FormationWorld};
use super::{AgentInput, AgentOutput, AgentState, FormationAgent, FormationStepError, NodeId};
use crate::geometry::Ned;
use crate::plant::{Odometry, PositionEstimate, RangeModel, Vehicle, substeps};
use crate::rng::SimRng;

const RANGE_STREAM: u64 = 1000;
const ODOMETRY_STREAM: u64 = 2000;
const POSITION_STREAM: u64 = 3000;
const MESSAGE_STREAM: u64 = 4000;
/// The radio's jitter and burst draws, apart from the loss draws above so that a mission
/// without jitter or bursts draws exactly what it always did.
const RADIO_STREAM: u64 = 4001;

/// One agent's run.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentTrace {
    pub id: NodeId,
    /// p* + x_i* (m).
    pub target_m: Ned,
    /// True position at each t_k (m).
    pub positions_m: Vec<Ned>,
    /// ‖p^i_k − (p* + x_i*)‖ (m).
    pub errors_m: Vec<f64>,
    /// Steps at which the agent held for a missing neighbour.
    pub held_steps: u64,
    /// Steps at which the separation guard overrode the law.
    pub guarded_steps: u64,
    /// The last step's output.
    pub last_output: Option<AgentOutput>,
}

/// Outcome of one formation run.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationOutcome {
    pub period_s: f64,
    pub max_speed_m_s: f64,
    pub landmark_m: Ned,
    pub seed: u64,
    pub agents: Vec<AgentTrace>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormationSimError {
    #[error("the mission has no [sim] section: simulation needs sim.landmark_m and sim.start_m")]
    NoWorld,
    #[error("agent {agent} rejected step {step}: {source}")]
    Core {
        agent: NodeId,
        step: u64,
        #[source]
        source: FormationStepError,
    },
}

struct InFlight {
    deliver_at_s: f64,
    to: usize,
    state: AgentState,
}

struct SimAgent {
    agent: FormationAgent,
    vehicle: Vehicle,
    estimate: PositionEstimate,
    odometry: Odometry,
    /// One range model per in-neighbour, with the time of its last sample.
    ranges: Vec<(NodeId, RangeModel, Option<f64>)>,
    /// Newest delivered state per sender.
    inbox: Vec<AgentState>,
    trace: AgentTrace,
}

/// Faults injected into a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// (agent, t): the agent's service stops at t — it neither broadcasts nor moves after it.
    pub stopped_from_s: Vec<(NodeId, f64)>,
}

/// Runs all agents for `world.world.duration_s`.
pub fn run(
    mission: &FormationMission,
    world: &FormationWorld,
) -> Result<FormationOutcome, FormationSimError> {
    run_with_faults(mission, world, &Faults::default())
}

/// [`run`] with faults.
pub fn run_with_faults(
    mission: &FormationMission,
    world: &FormationWorld,
    faults: &Faults,
) -> Result<FormationOutcome, FormationSimError> {
    let gains = *mission.gains();
    let period_s = gains.period_s;
    let w = &world.world;
    let steps = (w.duration_s / period_s).round().max(1.0) as usize;
    let substeps = substeps(period_s);
    let dt = period_s / f64::from(substeps);
    let mut agents = build_agents(mission, world, steps);
    let ids: Vec<NodeId> = mission.agents.iter().map(|a| a.id).collect();
    let order = mission.graph.topological_order();
    let mut message_rng = SimRng::derive(w.seed, MESSAGE_STREAM);
    let mut radio = Radio::new(
        world,
        period_s,
        ids.len(),
        SimRng::derive(w.seed, RADIO_STREAM),
    );
    let mut in_flight: Vec<InFlight> = Vec::new();

    for k in 0..steps {
        let t = k as f64 * period_s;
        let truths: Vec<Ned> = agents.iter().map(|a| a.vehicle.position_m).collect();
        let position_of = |id: NodeId| {
            if id.is_landmark() {
                w.landmark_m
            } else {
                ids.iter()
                    .position(|&i| i == id)
                    .map_or(w.landmark_m, |j| truths[j])
            }
        };
        let mut commands = vec![Ned::zeros(); agents.len()];
        for &i in &order {
            // Deliver what has arrived by now (with no delay: this instant's leaders' states).
            deliver_arrived(&mut in_flight, &mut agents, t);
            let a = &mut agents[i];
            let truth = truths[i];
            if faults.is_stopped(a.trace.id, t) {
                // A stopped service: no step, no broadcast, the vehicle hovers.
                a.trace.record(truth);
                continue;
            }
            let output = a.step(k, t, truth, &position_of)?;
            commands[i] = output.velocity_m_s;
            for to in (0..ids.len()).filter(|&to| to != i) {
                let Some(delay_s) = radio.carry(i, to, &mut message_rng) else {
                    continue;
                };
                in_flight.push(InFlight {
                    deliver_at_s: t + delay_s,
                    to,
                    state: output.broadcast,
                });
            }
        }
        for (a, command) in agents.iter_mut().zip(&commands) {
            for _ in 0..substeps {
                a.vehicle.step(command, dt);
                a.estimate.advance(dt);
            }
        }
    }

    Ok(FormationOutcome {
        period_s,
        max_speed_m_s: gains.max_speed_m_s,
        landmark_m: w.landmark_m,
        seed: w.seed,
        agents: agents.into_iter().map(|a| a.trace).collect(),
    })
}

impl Faults {
    /// Whether agent `id`'s service has stopped by `t`.
    fn is_stopped(&self, id: NodeId, t: f64) -> bool {
        self.stopped_from_s
            .iter()
            .any(|&(stopped, from)| stopped == id && t >= from - 1e-9)
    }
}

/// Every agent with its vehicle, position estimate and one range model per in-neighbour, each
/// drawing from its own seeded stream.
fn build_agents(mission: &FormationMission, world: &FormationWorld, steps: usize) -> Vec<SimAgent> {
    let w = &world.world;
    let range_params = w.range_model_params();
    let dimension = mission.dimension;
    mission
        .agents
        .iter()
        .enumerate()
        .map(|(i, params)| {
            let stream = |base: u64| SimRng::derive(w.seed, base + 64 * i as u64);
            SimAgent {
                agent: FormationAgent::new(params.clone(), mission.estimator),
                vehicle: Vehicle::new(w.plant, dimension.project(world.starts_m[i])),
                estimate: PositionEstimate::new(
                    w.position_error,
                    dimension,
                    stream(POSITION_STREAM),
                ),
                odometry: Odometry::new(w.odometry_noise_std_m, dimension, stream(ODOMETRY_STREAM)),
                ranges: params
                    .neighbors
                    .iter()
                    .enumerate()
                    .map(|(e, nb)| {
                        let rng = SimRng::derive(w.seed, RANGE_STREAM + 64 * i as u64 + e as u64);
                        (nb.id, RangeModel::new(range_params, rng), None)
                    })
                    .collect(),
                inbox: Vec::new(),
                trace: AgentTrace {
                    id: params.id,
                    target_m: w.landmark_m + params.offset_m,
                    positions_m: Vec::with_capacity(steps),
                    errors_m: Vec::with_capacity(steps),
                    held_steps: 0,
                    guarded_steps: 0,
                    last_output: None,
                },
            }
        })
        .collect()
}

/// Moves every message due by `t` into its receiver's inbox (the newest state per sender).
/// The radio between the companions: fixed delay plus uniform jitter, and losses that are
/// independent or, with a burst length, come in bursts (a two-state Gilbert–Elliott channel per
/// sender → receiver link whose long-run loss fraction is the mission's probability).
struct Radio {
    delay_s: f64,
    jitter_s: f64,
    loss: f64,
    /// Per message: P(good → burst) and P(burst → good); `None` without bursts.
    burst: Option<(f64, f64)>,
    /// Whether each directed link is in a burst.
    in_burst: Vec<bool>,
    agents: usize,
    rng: SimRng,
}

impl Radio {
    fn new(world: &FormationWorld, period_s: f64, agents: usize, rng: SimRng) -> Self {
        let p = world.message_loss_probability;
        let burst = (world.message_loss_burst_s > 0.0 && p > 0.0).then(|| {
            // Mean burst length L messages: leave with 1/L; enter so that the burst share is p.
            let length = (world.message_loss_burst_s / period_s).max(1.0);
            let leave = 1.0 / length;
            (leave * p / (1.0 - p), leave)
        });
        Self {
            delay_s: world.message_delay_s,
            jitter_s: world.message_jitter_s,
            loss: p,
            burst,
            in_burst: vec![false; agents * agents],
            agents,
            rng,
        }
    }

    /// The delay of one message from `from` to `to`, or `None` when it is lost.
    fn carry(&mut self, from: usize, to: usize, loss_rng: &mut SimRng) -> Option<f64> {
        let lost = match self.burst {
            None => self.loss > 0.0 && loss_rng.bernoulli(self.loss),
            Some((enter, leave)) => {
                let state = &mut self.in_burst[from * self.agents + to];
                *state = if *state {
                    !self.rng.bernoulli(leave)
                } else {
                    self.rng.bernoulli(enter)
                };
                *state
            }
        };
        if lost {
            return None;
        }
        let jitter = if self.jitter_s > 0.0 {
            self.rng.uniform_in(0.0, self.jitter_s)
        } else {
            0.0
        };
        Some(self.delay_s + jitter)
    }
}

fn deliver_arrived(in_flight: &mut Vec<InFlight>, agents: &mut [SimAgent], t: f64) {
    in_flight.retain(|m| {
        if m.deliver_at_s <= t + 1e-9 {
            let inbox = &mut agents[m.to].inbox;
            match inbox.iter_mut().find(|s| s.id == m.state.id) {
                Some(s) if s.time_s < m.state.time_s => *s = m.state,
                Some(_) => {}
                None => inbox.push(m.state),
            }
            false
        } else {
            true
        }
    });
}

impl AgentTrace {
    /// Records the true position at one t_k.
    fn record(&mut self, truth: Ned) {
        self.positions_m.push(truth);
        self.errors_m.push((truth - self.target_m).norm());
    }
}

impl SimAgent {
    /// Step `k` at `t` of a running agent at `truth` (`position_of` gives every peer's true
    /// position now): odometry, new ranges, the law, the trace.
    fn step(
        &mut self,
        k: usize,
        t: f64,
        truth: Ned,
        position_of: &dyn Fn(NodeId) -> Ned,
    ) -> Result<AgentOutput, FormationSimError> {
        let estimate = self.estimate.read(&truth);
        let displacement = self.odometry.displacement(estimate);
        let mut ranges = Vec::with_capacity(self.ranges.len());
        for (peer, model, last) in &mut self.ranges {
            let true_range = (truth - position_of(*peer)).norm();
            if let Some(r) = model.latest_at(true_range, t)
                && *last != Some(r.measured_at_s)
            {
                *last = Some(r.measured_at_s);
                // The simulator's 2-D agents fly level with their landmark: nothing to project.
                ranges.push(super::RangeSample::measured(*peer, r.range_m));
            }
        }
        let output = self
            .agent
            .step(&AgentInput {
                time_s: t,
                displacement_m: displacement,
                ranges: &ranges,
                neighbors: &self.inbox,
            })
            .map_err(|source| FormationSimError::Core {
                agent: self.trace.id,
                step: k as u64,
                source,
            })?;
        if output.hold.is_some() {
            self.trace.held_steps += 1;
        }
        if output.separation.is_some() {
            self.trace.guarded_steps += 1;
        }
        self.trace.record(truth);
        self.trace.last_output = Some(output);
        Ok(output)
    }
}

/// The per-agent figures of issue #9's JSON.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentMetrics {
    pub id: NodeId,
    pub final_error_m: f64,
    pub settle_time_0_5m_s: Option<f64>,
    pub settle_time_0_1m_s: Option<f64>,
    /// ‖p^i_0 − (p* + x_i*)‖ / U (s).
    pub lower_bound_s: f64,
    pub rms_error_last_60s_m: f64,
}

impl AgentMetrics {
    /// settle < 0.1 m ÷ lower bound; `None` if never settled.
    pub fn settle_ratio_0_1m(&self) -> Option<f64> {
        self.settle_time_0_1m_s.map(|t| t / self.lower_bound_s)
    }
}

impl AgentTrace {
    /// The time after which the error stays below `threshold_m` to the end; `None` if it is
    /// not below at the end.
    pub fn settle_time_s(&self, threshold_m: f64, period_s: f64) -> Option<f64> {
        match self.errors_m.iter().rposition(|&e| e >= threshold_m) {
            None => Some(0.0),
            Some(i) if i + 1 == self.errors_m.len() => None,
            Some(i) => Some((i + 1) as f64 * period_s),
        }
    }

    /// RMS error over the last `window_s` (m).
    pub fn rms_error_last_s(&self, window_s: f64, period_s: f64) -> f64 {
        let count = ((window_s / period_s).round() as usize).clamp(1, self.errors_m.len().max(1));
        let tail = &self.errors_m[self.errors_m.len().saturating_sub(count)..];
        (tail.iter().map(|e| e * e).sum::<f64>() / tail.len().max(1) as f64).sqrt()
    }

    pub fn metrics(&self, period_s: f64, max_speed_m_s: f64) -> AgentMetrics {
        AgentMetrics {
            id: self.id,
            final_error_m: self.errors_m.last().copied().unwrap_or(f64::NAN),
            settle_time_0_5m_s: self.settle_time_s(0.5, period_s),
            settle_time_0_1m_s: self.settle_time_s(0.1, period_s),
            lower_bound_s: self.errors_m.first().copied().unwrap_or(f64::NAN) / max_speed_m_s,
            rms_error_last_60s_m: self.rms_error_last_s(60.0, period_s),
        }
    }
}

/// The worst agent for each key (never settled is worst).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorstMetrics {
    pub final_error_m: f64,
    pub settle_time_0_5m_s: Option<f64>,
    pub settle_time_0_1m_s: Option<f64>,
    /// The largest lower bound.
    pub lower_bound_s: f64,
    pub rms_error_last_60s_m: f64,
    /// The largest settle < 0.1 m ÷ own lower bound.
    pub settle_ratio_0_1m: Option<f64>,
}

fn worst_option(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let mut worst = Some(f64::NEG_INFINITY);
    for v in values {
        worst = match (worst, v) {
            (Some(w), Some(x)) => Some(w.max(x)),
            _ => None,
        };
    }
    worst.filter(|w| w.is_finite())
}

impl WorstMetrics {
    pub fn of(agents: &[AgentMetrics]) -> Self {
        let max = |f: fn(&AgentMetrics) -> f64| agents.iter().map(f).fold(f64::NAN, f64::max);
        Self {
            final_error_m: max(|m| m.final_error_m),
            settle_time_0_5m_s: worst_option(agents.iter().map(|m| m.settle_time_0_5m_s)),
            settle_time_0_1m_s: worst_option(agents.iter().map(|m| m.settle_time_0_1m_s)),
            lower_bound_s: max(|m| m.lower_bound_s),
            rms_error_last_60s_m: max(|m| m.rms_error_last_60s_m),
            settle_ratio_0_1m: worst_option(agents.iter().map(AgentMetrics::settle_ratio_0_1m)),
        }
    }
}

impl FormationOutcome {
    pub fn metrics(&self) -> Vec<AgentMetrics> {
        self.agents
            .iter()
            .map(|a| a.metrics(self.period_s, self.max_speed_m_s))
            .collect()
    }

    pub fn worst(&self) -> WorstMetrics {
        WorstMetrics::of(&self.metrics())
    }

    /// The smallest true distance between agents `a` and `b` over the run (m); `None` if
    /// either is not in the run.
    pub fn min_true_separation_m(&self, a: NodeId, b: NodeId) -> Option<f64> {
        let trace = |id: NodeId| self.agents.iter().find(|t| t.id == id);
        let (a, b) = (trace(a)?, trace(b)?);
        a.positions_m
            .iter()
            .zip(&b.positions_m)
            .map(|(p, q)| (p - q).norm())
            .reduce(f64::min)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn radio(loss: f64, burst_s: f64, jitter_s: f64) -> Radio {
        let text = include_str!("../../config/realistic-formation-2d.toml");
        let mission = FormationMission::from_toml_str(text).unwrap();
        let mut world = mission.sim.unwrap();
        world.message_loss_probability = loss;
        world.message_loss_burst_s = burst_s;
        world.message_delay_s = 0.2;
        world.message_jitter_s = jitter_s;
        Radio::new(&world, 0.1, 2, SimRng::derive(3, RADIO_STREAM))
    }

    /// Loss fraction and mean length of the runs of lost messages over `n` messages 0 → 1.
    fn losses(r: &mut Radio, n: usize) -> (f64, f64) {
        let mut loss_rng = SimRng::derive(3, MESSAGE_STREAM);
        let (mut lost, mut runs, mut previous) = (0usize, 0usize, false);
        for _ in 0..n {
            let now = r.carry(0, 1, &mut loss_rng).is_none();
            lost += usize::from(now);
            runs += usize::from(now && !previous);
            previous = now;
        }
        (lost as f64 / n as f64, lost as f64 / runs.max(1) as f64)
    }

    #[test]
    fn bursts_keep_the_loss_fraction_and_last_as_long_as_asked() {
        // Independent: runs about 1 / (1 − p) long.
        let (fraction, run) = losses(&mut radio(0.2, 0.0, 0.0), 200_000);
        assert!((fraction - 0.2).abs() < 0.005, "{fraction}");
        assert!((run - 1.25).abs() < 0.05, "{run}");
        // Bursts of 0.5 s at T = 0.1 s: five messages on average, the same 20 % lost.
        let (fraction, run) = losses(&mut radio(0.2, 0.5, 0.0), 200_000);
        assert!((fraction - 0.2).abs() < 0.01, "{fraction}");
        assert!((run - 5.0).abs() < 0.25, "{run}");
    }

    #[test]
    fn delays_are_the_fixed_part_plus_a_bounded_jitter() {
        let mut r = radio(0.0, 0.0, 0.1);
        let mut loss_rng = SimRng::derive(3, MESSAGE_STREAM);
        let delays: Vec<f64> = (0..10_000)
            .map(|_| r.carry(0, 1, &mut loss_rng).unwrap())
            .collect();
        assert!(delays.iter().all(|d| (0.2..0.3).contains(d)));
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        assert!((mean - 0.25).abs() < 0.005, "{mean}");
    }
}
