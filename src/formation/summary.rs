//! What a formation run reports: the lines of `rangedock check`, the JSON of issue #9
//! (`agents: [{id, …}]`, `worst: {…}`) and its median / p90 / max over N runs. Pure: the
//! caller prints ([`crate::report::formation`]).

use super::mission::FormationMission;
use super::sim::{self, AgentMetrics, WorstMetrics};
use crate::sim::monte_carlo::Spread;

fn fmt_vec(v: &crate::geometry::Ned, n: usize) -> String {
    let parts: Vec<String> = v.as_slice()[..n]
        .iter()
        .map(|x| format!("{x:.4}"))
        .collect();
    format!("[{}]", parts.join(", "))
}

/// The lines `rangedock check` prints for a formation mission.
pub fn check_report(mission: &FormationMission) -> Vec<String> {
    let g = mission.gains();
    let n = mission.dimension.n();
    let mut lines = vec![format!(
        "  n = {n}, T = {} s, U = {} m/s, {} agents, estimator {:?}",
        g.period_s,
        g.max_speed_m_s,
        mission.agents.len(),
        mission.estimator
    )];
    lines.push(format!(
        "  (25) γ(2TU)² = {:.6} < 2",
        g.gamma * (2.0 * g.period_s * g.max_speed_m_s).powi(2)
    ));
    lines.push(format!(
        "  (15) C = {} < β = {} < 1/T = {}",
        g.c,
        g.beta,
        g.inverse_period()
    ));
    let mut layers = vec!["𝒱_0 = {0 (landmark)}".to_owned()];
    for (l, layer) in mission.graph.layers().iter().enumerate() {
        let ids: Vec<String> = layer.iter().map(|id| id.to_string()).collect();
        layers.push(format!("𝒱_{} = {{{}}}", l + 1, ids.join(", ")));
    }
    lines.push(format!("  layers (Assumption II.3): {}", layers.join(", ")));
    for (i, a) in mission.agents.iter().enumerate() {
        let neighbors: Vec<String> = a
            .neighbors
            .iter()
            .map(|nb| format!("{} (a = {}, n̄ = {})", nb.id, nb.weight, nb.triggers))
            .collect();
        let sum: f64 = a.neighbors.iter().map(|nb| nb.weight).sum();
        let bound = mission
            .lower_bound_s(i)
            .map_or(String::new(), |b| format!(", lower bound {b:.3} s"));
        lines.push(format!(
            "  agent {}: layer {}, x* = {}, a = {}, neighbours {}, (5) Σa = {sum} < 1{bound}",
            a.id,
            mission.graph.layer_of(i),
            fmt_vec(&a.offset_m, n),
            a.excitation.period_steps,
            neighbors.join(", ")
        ));
    }
    for (a, v) in mission.agents.iter().zip(&mission.vehicles) {
        let s = &v.service;
        lines.push(format!(
            "  vehicle of agent {}: tag {}, system id {}, autopilot {}, tag port {}",
            a.id,
            v.tag_id,
            s.system_id.get(),
            s.url,
            s.uwb
                .as_ref()
                .map_or("(none: --set uwb.port=…)", |u| u.port.as_str())
        ));
    }
    if let Some(sim) = &mission.sim {
        lines.push(format!(
            "  sim: p* = {}, message delay {} s, loss {}, {} s simulated",
            fmt_vec(&sim.world.landmark_m, n),
            sim.message_delay_s,
            sim.message_loss_probability,
            sim.world.duration_s
        ));
    }
    if let Some(d) = mission.min_separation_m() {
        lines.push(format!(
            "  separation guard: {d} m; only vehicles that range each other are guarded (the out-neighbour backs off)"
        ));
    }
    for w in &mission.warnings {
        lines.push(format!("  warning: {w}"));
    }
    lines
}

fn metrics_json(m: &AgentMetrics) -> serde_json::Value {
    serde_json::json!({
        "id": m.id.0,
        "final_error_m": m.final_error_m,
        "settle_time_0_5m_s": m.settle_time_0_5m_s,
        "settle_time_0_1m_s": m.settle_time_0_1m_s,
        "lower_bound_s": m.lower_bound_s,
        "rms_error_last_60s_m": m.rms_error_last_60s_m,
    })
}

fn worst_json(w: &WorstMetrics) -> serde_json::Value {
    serde_json::json!({
        "final_error_m": w.final_error_m,
        "settle_time_0_5m_s": w.settle_time_0_5m_s,
        "settle_time_0_1m_s": w.settle_time_0_1m_s,
        "lower_bound_s": w.lower_bound_s,
        "rms_error_last_60s_m": w.rms_error_last_60s_m,
        "settle_time_0_1m_s_over_lower_bound": w.settle_ratio_0_1m,
    })
}

/// The JSON summary of one run: `agents: [{id, …}]` and `worst: {…}`.
pub fn summary_json(outcome: &sim::FormationOutcome) -> serde_json::Value {
    let metrics = outcome.metrics();
    serde_json::json!({
        "agents": metrics.iter().map(metrics_json).collect::<Vec<_>>(),
        "worst": worst_json(&WorstMetrics::of(&metrics)),
        "seed": outcome.seed,
        "duration_s": outcome.agents.first().map(|a| a.errors_m.len() as f64 * outcome.period_s),
        "held_steps": outcome.agents.iter().map(|a| a.held_steps).collect::<Vec<_>>(),
    })
}

/// The worst agent's figures over N runs.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationSummary {
    pub seeds: Vec<u64>,
    pub worst: Vec<WorstMetrics>,
}

impl FormationSummary {
    pub fn spread(&self, f: fn(&WorstMetrics) -> Option<f64>) -> Spread {
        Spread::of(self.worst.iter().map(f))
    }

    pub fn to_json(&self) -> serde_json::Value {
        let s = |f: fn(&WorstMetrics) -> Option<f64>| self.spread(f).to_json();
        serde_json::json!({
            "runs": self.worst.len(),
            "worst": {
                "final_error_m": s(|w| Some(w.final_error_m)),
                "settle_time_0_5m_s": s(|w| w.settle_time_0_5m_s),
                "settle_time_0_1m_s": s(|w| w.settle_time_0_1m_s),
                "settle_time_0_1m_s_over_lower_bound": s(|w| w.settle_ratio_0_1m),
                "rms_error_last_60s_m": s(|w| Some(w.rms_error_last_60s_m)),
                "lower_bound_s": self.worst.first().map(|w| w.lower_bound_s),
            },
            "seeds": self.seeds,
        })
    }
}
