//! `[formation] min_separation_m`: the separation guard's distance, validated, and the warnings
//! `rangedock check` prints for pairs of targets closer than it.

use serde::Deserialize;

use super::invalid;
use crate::formation::AgentParams;
use crate::mission::MissionError;

/// The optional `[formation]` table of a formation mission.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct GuardSection {
    #[serde(default)]
    min_separation_m: Option<f64>,
    /// See [`crate::formation::AgentParams::align_neighbor_states`]; default on.
    #[serde(default)]
    align_neighbor_states: Option<bool>,
}

impl GuardSection {
    pub(super) fn align_neighbor_states(&self) -> bool {
        self.align_neighbor_states.unwrap_or(true)
    }

    /// The guard's distance (m): absent = guard off; present, it must be finite and > 0.
    pub(super) fn min_separation_m(&self) -> Result<Option<f64>, MissionError> {
        match self.min_separation_m {
            None => Ok(None),
            Some(d) if d.is_finite() && d > 0.0 => Ok(Some(d)),
            Some(d) => Err(invalid(
                "formation.min_separation_m",
                d,
                "must be finite and > 0",
            )),
        }
    }
}

/// Whether `a` measures the range to `b` (b is one of a's in-neighbours).
fn ranges(a: &AgentParams, b: &AgentParams) -> bool {
    a.neighbors.iter().any(|nb| nb.id == b.id)
}

/// One warning per pair of agents whose targets x_i*, x_j* lie closer than `min_separation_m`:
/// if neither ranges the other the guard cannot see them at all; if one does, the guard keeps
/// that one from its place in the formation.
pub(super) fn warnings(agents: &[AgentParams], min_separation_m: f64) -> Vec<String> {
    let mut out = Vec::new();
    for (index, a) in agents.iter().enumerate() {
        for b in &agents[index + 1..] {
            let apart_m = a.dimension.project(a.offset_m - b.offset_m).norm();
            if apart_m >= min_separation_m {
                continue;
            }
            let pair = format!(
                "agents {} and {}: their targets are {apart_m:.2} m apart, closer than formation.min_separation_m = {min_separation_m} m",
                a.id, b.id
            );
            let follower = if ranges(b, a) {
                Some(b)
            } else if ranges(a, b) {
                Some(a)
            } else {
                None
            };
            out.push(match follower {
                None => format!(
                    "{pair}, and they do not range each other: the separation guard cannot keep them apart"
                ),
                Some(f) => format!(
                    "{pair}: agent {} ranges the other and its separation guard will keep it from its place",
                    f.id
                ),
            });
        }
    }
    out
}
