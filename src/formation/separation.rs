//! The separation guard (`formation.min_separation_m`): an agent backs off an in-neighbour
//! vehicle whose measured range is, or is about to be, below the guard distance d_min; once the
//! separation is restored the law of (23) resumes. It is not part of the paper, whose
//! convergence proof (Sec. IV) says nothing about the paths between start and formation.
//!
//! **Who can act.** On an edge j → i of the DAG only the out-neighbour i measures d^ij; j has
//! no range to i and nothing in the broadcast states tells it that i is close (the graph is
//! acyclic, so j never ranges i). So the out-neighbour alone backs off; its in-neighbour keeps
//! flying its law, unaware. Vehicles that do not range each other are outside the guard: the
//! mission warns when their targets are closer than d_min, nothing prevents their paths from
//! crossing on the way. Ranges to the landmark are not guarded.
//!
//! **Per edge, every step**, with d_low the smallest of the newest [`SMALLEST_OF`] ranges to j
//! (non-line-of-sight errors only lengthen a range, so the smallest is the safe reading):
//! - **away from j** is u = p̂^ij/‖p̂^ij‖, the gradient of d^ij with respect to p^i, where the
//!   law has an estimate p̂^ij of the relative position (the paper kind's (21) always; the
//!   robust kind once the edge's estimator tracks). Before that, the guard estimates the part
//!   of the gradient the ranges reveal: over the last [`RANGES_KEPT`] ranges, flown by the law
//!   throughout, the range changed by Δd while s^i − s^j moved by Δ, so sign(Δd)·Δ/‖Δ‖ is the
//!   gradient projected on the relative path ("back the way we came" while closing). A
//!   straight relative path cannot tell on which side of it the other vehicle is; this
//!   projection does not need to.
//! - **the prediction**: d_pred = d_low − c·[`LOOKAHEAD_S`], with c the larger of the law's
//!   closing speed −uᵀ(ū − v^j) (ū of (23), v^j the velocity j broadcast) and the range's
//!   measured rate of decrease, so the guard engages while the vehicles are still closing, early
//!   enough for the vehicle's velocity lag to take effect.
//! - **hysteresis**: the edge engages when d_pred < d_min and releases when d_pred ≥ d_min +
//!   [`HYSTERESIS_M`], so one noisy range does not toggle it.
//!
//! **While engaged** the agent flies U·(Σu)/‖Σu‖ over the engaged edges: straight away from
//! the neighbours it is too close to, at the speed bound U of (23). Where no direction is known
//! yet the agent holds (zero velocity) instead. The guard acts only while the law flies: an
//! agent already holding for a missing in-neighbour stays put.

use std::collections::VecDeque;

use super::{AgentParams, NodeId, RangeSample};
use crate::geometry::{Dimension, Ned};

/// Ranges kept per in-neighbour vehicle: enough to see the range change over about a second
/// at 10 Hz.
pub const RANGES_KEPT: usize = 10;
/// The guard's reading of a range is the smallest of this many newest ones.
pub const SMALLEST_OF: usize = 3;
/// How far ahead the guard predicts the range at the current closing speed (s): the velocity
/// lag of a multicopter (≈ 0.3 s) and a range period (0.1–0.2 s).
pub const LOOKAHEAD_S: f64 = 0.5;
/// The smallest range change over the window that updates the direction range changes reveal
/// (m): twice the realistic UWB noise σ.
pub const MIN_RANGE_CHANGE_M: f64 = 0.2;
/// The guard releases only once the predicted range is this far above d_min (m).
pub const HYSTERESIS_M: f64 = 0.25;

/// Reported in [`super::AgentOutput::separation`] while the guard overrides the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeparationGuardActive {
    /// The closest in-neighbour the guard backs off from.
    pub peer: NodeId,
    /// Its smallest recent range (m).
    pub range_m: f64,
    /// `false` when the direction away from some engaged neighbour is unknown and the agent
    /// holds instead of backing off.
    pub backing_off: bool,
}

/// What the law knows of one in-neighbour vehicle at this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct NeighborGeometry {
    pub peer: NodeId,
    /// p̂^ij = p^i − p^j (m, NED); `None` while the law has no estimate.
    pub relative_m: Option<Ned>,
    /// s^i − s^j(t), the difference of the two vehicles' odometry positions (m, NED): p^ij up
    /// to a constant; `None` while j has not been heard.
    pub odometry_relative_m: Option<Ned>,
    /// v^j, the velocity j broadcast last (m/s, NED).
    pub velocity_m_s: Ned,
}

impl NeighborGeometry {
    /// What the neighbour's broadcasts tell at `t_s`: s^i − s^j(t) from its track and our own
    /// odometry position `own_m`, and its last velocity, in the mission's dimension; the law
    /// adds its own p̂^ij.
    pub(crate) fn heard(
        peer: NodeId,
        track: Option<&super::neighbor::NeighborTrack>,
        t_s: f64,
        own_m: Ned,
        dimension: Dimension,
    ) -> Self {
        Self {
            peer,
            relative_m: None,
            odometry_relative_m: track
                .and_then(|tr| tr.position_at(t_s))
                .map(|s_j| dimension.project(own_m - s_j)),
            velocity_m_s: track
                .and_then(|tr| tr.latest())
                .map_or(Ned::zeros(), |l| dimension.project(l.velocity_m_s)),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct RangeRecord {
    time_s: f64,
    range_m: f64,
    odometry_relative_m: Option<Ned>,
    /// Whether the law, not the guard, commanded the step before this range.
    law_flown: bool,
}

/// Which way is away from one in-neighbour, and how fast the law would close on it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Away {
    /// Unit vector along which p^ij grows; `None` when unknown.
    direction: Option<Ned>,
    /// max(0, −ḋ^ij) if the law is flown (m/s).
    closing_m_s: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct GuardedEdge {
    peer: NodeId,
    ranges: VecDeque<RangeRecord>,
    /// The last direction the range changes revealed (see [`GuardedEdge::observed_direction`]).
    observed_direction: Option<Ned>,
    engaged: bool,
}

fn smallest(records: impl Iterator<Item = RangeRecord>) -> Option<f64> {
    records.map(|r| r.range_m).reduce(f64::min)
}

impl GuardedEdge {
    /// The smallest of the newest [`SMALLEST_OF`] ranges.
    fn low_m(&self) -> Option<f64> {
        smallest(self.ranges.iter().rev().take(SMALLEST_OF).copied())
    }

    /// The change of the range over the kept window (smallest of the oldest against smallest
    /// of the newest), the window's duration and the relative displacement Δ(s^i − s^j) in it.
    fn window_change(&self, dimension: Dimension) -> Option<(f64, f64, Option<Ned>)> {
        if self.ranges.len() < 2 * SMALLEST_OF {
            return None;
        }
        let (old, new) = (self.ranges.front()?, self.ranges.back()?);
        let old_low = smallest(self.ranges.iter().take(SMALLEST_OF).copied())?;
        let change_m = self.low_m()? - old_low;
        let displacement = match (old.odometry_relative_m, new.odometry_relative_m) {
            (Some(a), Some(b)) => Some(dimension.project(b - a)),
            _ => None,
        };
        Some((change_m, new.time_s - old.time_s, displacement))
    }

    /// Updates the direction range changes reveal: the range's gradient projected on the
    /// relative displacement Δ(s^i − s^j) of the window, sign(Δd)·Δ/‖Δ‖. Only a window flown
    /// by the law throughout (the guard's own manoeuvre bends the relative path and the sign
    /// then says little) and a change of [`MIN_RANGE_CHANGE_M`] or more (a smaller one is within
    /// the range noise) update it; otherwise the last direction stands.
    /// A straight relative path leaves the side of the other vehicle unknown: this is the
    /// along-path part of the gradient only, the part that tells "back the way we came".
    fn observe_direction(&mut self, dimension: Dimension) {
        if self.ranges.iter().all(|r| r.law_flown)
            && let Some((change_m, _, Some(displacement))) = self.window_change(dimension)
            && change_m.abs() >= MIN_RANGE_CHANGE_M
            && displacement.norm() > 1e-3
        {
            self.observed_direction = Some(displacement.normalize() * change_m.signum());
        }
    }

    /// Away from j: along u = p̂^ij/‖p̂^ij‖, the range's gradient, where the law has p̂^ij,
    /// otherwise along the direction range changes revealed; the law's closing speed
    /// −uᵀ(ū − v^j), or the range's own rate of decrease if that is larger.
    fn away(
        &self,
        geometry: Option<&NeighborGeometry>,
        law_velocity: Ned,
        dimension: Dimension,
    ) -> Away {
        let estimated = geometry
            .and_then(|g| g.relative_m)
            .map(|p| dimension.project(p))
            .filter(|p| p.norm() > 1e-6)
            .map(|p| p.normalize());
        let direction = estimated.or(self.observed_direction);
        let v_j = geometry.map_or(Ned::zeros(), |g| g.velocity_m_s);
        let law_closing_m_s = direction.map_or(0.0, |u| -u.dot(&(law_velocity - v_j)));
        let measured_closing_m_s = self
            .window_change(dimension)
            .filter(|&(_, duration_s, _)| duration_s > 0.0)
            .map_or(0.0, |(change_m, duration_s, _)| -change_m / duration_s);
        Away {
            direction,
            closing_m_s: law_closing_m_s.max(measured_closing_m_s).max(0.0),
        }
    }
}

/// One agent's guard over its in-neighbour vehicles.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SeparationGuard {
    min_separation_m: f64,
    /// Ranges older than this are forgotten (the agent's `neighbor_timeout_s`).
    range_timeout_s: f64,
    max_speed_m_s: f64,
    dimension: Dimension,
    edges: Vec<GuardedEdge>,
    /// Whether the guard overrode the law at the last step.
    overrode_last_step: bool,
}

impl SeparationGuard {
    /// The guard of an agent, `None` when its mission sets no `min_separation_m` or it has no
    /// in-neighbour vehicle.
    pub(crate) fn new(params: &AgentParams) -> Option<Self> {
        let min_separation_m = params.min_separation_m?;
        let edges: Vec<GuardedEdge> = params
            .neighbors
            .iter()
            .filter(|nb| !nb.id.is_landmark())
            .map(|nb| GuardedEdge {
                peer: nb.id,
                ranges: VecDeque::with_capacity(RANGES_KEPT),
                observed_direction: None,
                engaged: false,
            })
            .collect();
        (!edges.is_empty()).then_some(Self {
            min_separation_m,
            range_timeout_s: params.neighbor_timeout_s,
            max_speed_m_s: params.gains.max_speed_m_s,
            dimension: params.dimension,
            edges,
            overrode_last_step: false,
        })
    }

    /// Keeps this step's ranges to in-neighbour vehicles, each with s^i − s^j at `t_s`, and
    /// forgets those older than the timeout.
    fn record(&mut self, t_s: f64, ranges: &[RangeSample], geometry: &[NeighborGeometry]) {
        for edge in &mut self.edges {
            if let Some(r) = ranges.iter().find(|r| r.peer == edge.peer) {
                if edge.ranges.len() == RANGES_KEPT {
                    edge.ranges.pop_front();
                }
                let odometry_relative_m = geometry
                    .iter()
                    .find(|g| g.peer == edge.peer)
                    .and_then(|g| g.odometry_relative_m);
                edge.ranges.push_back(RangeRecord {
                    time_s: t_s,
                    range_m: r.range_m,
                    odometry_relative_m,
                    law_flown: !self.overrode_last_step,
                });
            }
            edge.ranges
                .retain(|r| t_s - r.time_s <= self.range_timeout_s + 1e-9);
            edge.observe_direction(self.dimension);
        }
    }

    /// The velocity to fly at `t_s` given this step's `ranges` and the law's `law_velocity`:
    /// the law's own, untouched, unless some edge is engaged (see the module doc).
    pub(crate) fn apply(
        &mut self,
        t_s: f64,
        ranges: &[RangeSample],
        law_velocity: Ned,
        geometry: &[NeighborGeometry],
    ) -> (Ned, Option<SeparationGuardActive>) {
        self.record(t_s, ranges, geometry);
        let mut away_sum = Ned::zeros();
        let mut direction_unknown = false;
        let mut closest: Option<(NodeId, f64)> = None;
        for edge in &mut self.edges {
            let Some(low_m) = edge.low_m() else {
                edge.engaged = false;
                continue;
            };
            let g = geometry.iter().find(|g| g.peer == edge.peer);
            let away = edge.away(g, law_velocity, self.dimension);
            let predicted_m = low_m - away.closing_m_s * LOOKAHEAD_S;
            let threshold_m = if edge.engaged {
                self.min_separation_m + HYSTERESIS_M
            } else {
                self.min_separation_m
            };
            edge.engaged = predicted_m < threshold_m;
            if !edge.engaged {
                continue;
            }
            match away.direction {
                Some(u) => away_sum += u,
                None => direction_unknown = true,
            }
            if closest.is_none_or(|(_, d)| low_m < d) {
                closest = Some((edge.peer, low_m));
            }
        }
        self.overrode_last_step = closest.is_some();
        let Some((peer, range_m)) = closest else {
            return (law_velocity, None);
        };
        let backing_off = !direction_unknown && away_sum.norm() > 1e-9;
        let velocity = if backing_off {
            self.dimension
                .project(away_sum.normalize() * self.max_speed_m_s)
        } else {
            Ned::zeros()
        };
        let active = SeparationGuardActive {
            peer,
            range_m,
            backing_off,
        };
        (velocity, Some(active))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 m guard at U = 0.75 m/s over one in-neighbour, agent 1.
    fn guard() -> SeparationGuard {
        SeparationGuard {
            min_separation_m: 2.0,
            range_timeout_s: 1.0,
            max_speed_m_s: 0.75,
            dimension: Dimension::Two,
            edges: vec![GuardedEdge {
                peer: NodeId(1),
                ranges: VecDeque::new(),
                observed_direction: None,
                engaged: false,
            }],
            overrode_last_step: false,
        }
    }

    fn step(
        guard: &mut SeparationGuard,
        t: f64,
        range_m: f64,
        relative: Option<Ned>,
    ) -> (Ned, Option<SeparationGuardActive>) {
        let ranges = [RangeSample::measured(NodeId(1), range_m)];
        let geometry = [NeighborGeometry {
            peer: NodeId(1),
            relative_m: relative,
            odometry_relative_m: None,
            velocity_m_s: Ned::zeros(),
        }];
        guard.apply(t, &ranges, Ned::zeros(), &geometry)
    }

    #[test]
    fn backs_off_along_the_relative_position_until_past_the_hysteresis() {
        let mut g = guard();
        let east = Some(Ned::new(0.0, 1.0, 0.0));
        assert_eq!(step(&mut g, 0.0, 2.1, east), (Ned::zeros(), None));
        let (v, active) = step(&mut g, 0.1, 1.9, east);
        assert_eq!(v, Ned::new(0.0, 0.75, 0.0));
        assert_eq!(
            active.map(|a| (a.peer, a.backing_off)),
            Some((NodeId(1), true))
        );
        // The smallest of the newest three ranges is read: 1.9 holds it engaged two more steps,
        // and between d_min and d_min + hysteresis it stays engaged.
        for t in [0.2, 0.3, 0.4, 0.5] {
            assert!(step(&mut g, t, 2.2, east).1.is_some(), "released at {t}");
        }
        for t in [0.6, 0.7] {
            assert!(step(&mut g, t, 2.3, east).1.is_some(), "released at {t}");
        }
        assert_eq!(step(&mut g, 0.8, 2.3, east), (Ned::zeros(), None));
    }

    #[test]
    fn holds_where_the_direction_is_unknown() {
        let mut g = guard();
        let (v, active) = step(&mut g, 0.0, 1.5, None);
        assert_eq!(v, Ned::zeros());
        assert_eq!(active.map(|a| a.backing_off), Some(false));
    }
}
