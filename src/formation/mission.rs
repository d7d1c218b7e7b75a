//! Formation mission files (`[mission] mode = "formation"`): TOML text → [`FormationMission`],
//! validated once. Pure: the caller reads the file.
//!
//! ```toml
//! [mission]
//! mode = "formation"
//! dimension = 2                 # n
//! period_s = 0.1                # T
//! max_speed_m_s = 0.75          # U
//! neighbor_timeout_s = 1.0      # an in-neighbour state older than this is missing (hold)
//! [estimator]                   # as for docking: kind = "robust" (default) or "paper"
//! [gains]                       # γ, β, C, shaping, as for docking; (25) and (15) are checked
//! [excitation]                  # ρ₀, b₁, b₂ shared by all agents (a_i is per agent)
//! [triggers]                    # policy of (24); count = default n̄_ij of every edge (default n)
//! [[agents]]
//! id = 1
//! offset_m = [0.0, 10.0]        # x_i*
//! excitation_period_steps = 24  # a_i
//! neighbors = [{ id = 0, weight = 0.25 }]   # id 0 = the landmark; optional `triggers` = n̄_ij
//! tag_id = 1                    # its UWB tag's id as the other tags report it (default: id)
//! autopilot = { url = "udpout:127.0.0.1:14580", system_id = 1 }   # this vehicle's own …
//! uwb = { port = "/dev/ttyUSB0" }                                   # … over the shared sections
//! [autopilot] / [uwb] / [service] # as for docking, shared by every vehicle (`rangedock run
//!                               # --agent ID` merges the agent's own tables over them)
//! [sim]                         # the docking [sim] keys, plus:
//! start_m = { 1 = [0.0, 0.0] }  # each agent's start p^i_0
//! message_delay_s = 0.0         # neighbour messages arrive this late …
//! message_jitter_s = 0.0        # … plus up to this much more (uniform) …
//! message_loss_probability = 0.0  # … or not at all (the long-run fraction) …
//! message_loss_burst_s = 0.0    # … in bursts this long on average (0: independently)
//! [formation]                   # optional
//! min_separation_m = 2.0        # the separation guard (see `crate::formation::separation`)
//! align_neighbor_states = true  # carry late neighbour states to the time they are used
//! ```
//!
//! The shared sections are checked by the docking mission's own validation (once per agent,
//! with that agent's x_i*, a_i and start), so a key means the same and is refused the same way
//! in both kinds of mission; errors on per-agent values name `agents[id=I].KEY`.

use serde::Deserialize;

use super::graph::{AgentEdges, Graph, GraphError};
use super::{AgentParams, FormationEstimator, NeighborParams, NodeId};
use crate::docking::{EstimatorParams, Gains};
use crate::geometry::{Dimension, Ned};
use crate::mission::{
    EstimatorSection, ExcitationSection, GainsSection, Mission, MissionError, MissionFile,
    MissionMode, MissionSection, ServiceSettings, SimSection, SimWorld, TriggersSection, positive,
};

mod separation;
mod vehicles;

use separation::GuardSection;
use vehicles::vehicles;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FormationFile {
    mission: FormationSection,
    #[serde(default)]
    estimator: EstimatorSection,
    gains: GainsSection,
    #[serde(default)]
    excitation: SharedExcitationSection,
    #[serde(default)]
    triggers: TriggersSection,
    agents: Vec<AgentSection>,
    #[serde(default)]
    autopilot: Option<toml::Table>,
    #[serde(default)]
    uwb: Option<toml::Table>,
    #[serde(default)]
    service: Option<toml::Table>,
    #[serde(default)]
    formation: GuardSection,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FormationSection {
    mode: String,
    dimension: u8,
    period_s: f64,
    max_speed_m_s: f64,
    #[serde(default)]
    neighbor_timeout_s: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SharedExcitationSection {
    #[serde(default)]
    rho0: Option<Vec<f64>>,
    #[serde(default)]
    b1: Option<f64>,
    #[serde(default)]
    b2: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct AgentSection {
    id: u32,
    offset_m: Vec<f64>,
    excitation_period_steps: u32,
    neighbors: Vec<NeighborSection>,
    #[serde(default)]
    tag_id: Option<u32>,
    #[serde(default)]
    autopilot: Option<toml::Table>,
    #[serde(default)]
    uwb: Option<toml::Table>,
    #[serde(default)]
    service: Option<toml::Table>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct NeighborSection {
    id: u32,
    weight: f64,
    #[serde(default)]
    triggers: Option<u32>,
}

/// The simulated world of a formation mission.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationWorld {
    /// Landmark, noise, plant, seed and duration as for docking (`start_m` unused).
    pub world: SimWorld,
    /// p^i_0 per agent, in mission order (m, NED).
    pub starts_m: Vec<Ned>,
    /// Delay of every neighbour message (s) …
    pub message_delay_s: f64,
    /// … plus a uniform jitter in [0, this) (s).
    pub message_jitter_s: f64,
    /// Probability that one neighbour message is lost (the long-run fraction) …
    pub message_loss_probability: f64,
    /// … in bursts of this mean length (s) per sender → receiver link; 0: each message on its
    /// own.
    pub message_loss_burst_s: f64,
}

/// What `rangedock run --agent ID` needs of one vehicle besides its law.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentVehicle {
    /// The id its UWB tag has in the other tags' reports (`tag_id`, default the agent id).
    pub tag_id: u32,
    /// `[autopilot]`, `[uwb]`, `[service]` with the agent's own tables merged over the shared
    /// ones; the MAVLink system id defaults to the agent id.
    pub service: ServiceSettings,
}

/// A validated formation mission.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationMission {
    pub dimension: Dimension,
    pub estimator: FormationEstimator,
    /// Per agent, in mission order.
    pub agents: Vec<AgentParams>,
    /// Per agent, in mission order.
    pub vehicles: Vec<AgentVehicle>,
    pub graph: Graph,
    pub sim: Option<FormationWorld>,
    /// Conditions that may fail but are not refused (Assumption IV.2).
    pub warnings: Vec<String>,
}

impl FormationMission {
    pub fn gains(&self) -> &Gains {
        &self.agents[0].gains
    }

    /// `formation.min_separation_m`: the separation guard's distance (m), `None` when off.
    pub fn min_separation_m(&self) -> Option<f64> {
        self.agents[0].min_separation_m
    }

    /// ‖p^i_0 − (p* + x_i*)‖ / U for agent `index` (s): a vehicle that knew its target.
    pub fn lower_bound_s(&self, index: usize) -> Option<f64> {
        let sim = self.sim.as_ref()?;
        let target = sim.world.landmark_m + self.agents[index].offset_m;
        Some((sim.starts_m[index] - target).norm() / self.gains().max_speed_m_s)
    }
}

fn invalid(
    key: impl Into<String>,
    value: impl std::fmt::Display,
    reason: impl Into<String>,
) -> MissionError {
    MissionError::Invalid {
        key: key.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

fn load_error(message: impl Into<String>) -> MissionError {
    MissionError::Load {
        path: "<formation mission>".to_owned(),
        message: message.into(),
    }
}

/// Whether TOML text is a formation mission (`[mission] mode = "formation"`).
pub fn is_formation(text: &str) -> bool {
    toml::from_str::<toml::Table>(text).is_ok_and(|t| {
        t.get("mission")
            .and_then(|m| m.get("mode"))
            .and_then(|m| m.as_str())
            == Some("formation")
    })
}

/// Keys of `[sim]` that only formation missions have.
const FORMATION_SIM_KEYS: [&str; 5] = [
    "start_m",
    "message_delay_s",
    "message_jitter_s",
    "message_loss_probability",
    "message_loss_burst_s",
];

impl FormationMission {
    /// Parses and validates a formation mission from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, MissionError> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| load_error(e.to_string()))?;
        let sim_table = match table.remove("sim") {
            None => None,
            Some(toml::Value::Table(t)) => Some(t),
            Some(_) => return Err(load_error("[sim] must be a table")),
        };
        let file: FormationFile = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| load_error(e.to_string()))?;
        build(file, sim_table)
    }

    /// Parses a formation mission for `rangedock run --agent ID`: `overrides` (`KEY=VALUE`,
    /// keys `autopilot.*`, `uwb.*` or `service.*`) are set in that agent's own tables, so they
    /// win over the file for this vehicle only. Returns the mission and the agent's index.
    pub fn from_toml_for_agent(
        text: &str,
        agent_id: u32,
        overrides: &[String],
    ) -> Result<(Self, usize), MissionError> {
        let mut table: toml::Table = toml::from_str(text).map_err(|e| load_error(e.to_string()))?;
        let index = table
            .get("agents")
            .and_then(toml::Value::as_array)
            .and_then(|agents| {
                agents.iter().position(|a| {
                    a.get("id").and_then(toml::Value::as_integer) == Some(i64::from(agent_id))
                })
            })
            .ok_or_else(|| invalid("--agent", agent_id, "no [[agents]] has this id"))?;
        for item in overrides {
            let (key, value) = parse_override(item)?;
            let Some((section, field)) = key.split_once('.') else {
                return Err(invalid("--set", item, OVERRIDE_KEYS));
            };
            if !["autopilot", "uwb", "service"].contains(&section) || field.contains('.') {
                return Err(invalid("--set", item, OVERRIDE_KEYS));
            }
            let agent = table
                .get_mut("agents")
                .and_then(toml::Value::as_array_mut)
                .and_then(|a| a.get_mut(index))
                .and_then(toml::Value::as_table_mut)
                .ok_or_else(|| invalid("--agent", agent_id, "no [[agents]] has this id"))?;
            let own = agent
                .entry(section.to_owned())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            let Some(own) = own.as_table_mut() else {
                return Err(invalid(
                    format!("{}.{section}", label(agent_id)),
                    "…",
                    "must be a table",
                ));
            };
            own.insert(field.to_owned(), value);
        }
        let text = toml::to_string(&table).map_err(|e| load_error(e.to_string()))?;
        Ok((Self::from_toml_str(&text)?, index))
    }
}

const OVERRIDE_KEYS: &str =
    "formation missions take --set autopilot.KEY=…, uwb.KEY=… or service.KEY=… (for --agent)";

/// `KEY=VALUE`, VALUE a TOML value (a bare word is a string).
fn parse_override(item: &str) -> Result<(String, toml::Value), MissionError> {
    let Some((key, raw)) = item.split_once('=') else {
        return Err(invalid("--set", item, "expected KEY=VALUE"));
    };
    let raw = raw.trim();
    let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_owned()));
    Ok((key.trim().to_owned(), value))
}

fn label(id: u32) -> String {
    format!("agents[id={id}]")
}

/// Renames the docking validation's keys to the formation file's, for agent `id`.
fn rename_key(e: MissionError, id: u32) -> MissionError {
    match e {
        MissionError::Invalid { key, value, reason } => {
            let key = match key.as_str() {
                "mission.offset_m" => format!("{}.offset_m", label(id)),
                "excitation.period_steps" => format!("{}.excitation_period_steps", label(id)),
                "sim.start_m" => format!("sim.start_m.{id}"),
                _ => key,
            };
            MissionError::Invalid { key, value, reason }
        }
        other => other,
    }
}

fn graph_error(e: GraphError, file: &FormationFile) -> MissionError {
    let reason = e.to_string();
    let agent_id = |i: usize| file.agents[i].id;
    let neighbor_key =
        |i: usize, j: usize, field: &str| format!("{}.neighbors[{j}].{field}", label(agent_id(i)));
    match e {
        GraphError::Empty => invalid("agents", "[]", "a formation needs at least one [[agents]]"),
        GraphError::LandmarkId { agent } | GraphError::DuplicateId { agent, .. } => {
            invalid(format!("agents[{agent}].id"), agent_id(agent), reason)
        }
        GraphError::NoNeighbors { agent, .. } => invalid(
            format!("{}.neighbors", label(agent_id(agent))),
            "[]",
            reason,
        ),
        GraphError::SelfLoop {
            agent,
            neighbor,
            id,
            ..
        } => invalid(neighbor_key(agent, neighbor, "id"), id, reason),
        GraphError::UnknownNeighbor {
            agent,
            neighbor,
            neighbor_id,
        }
        | GraphError::DuplicateNeighbor {
            agent,
            neighbor,
            neighbor_id,
        } => invalid(neighbor_key(agent, neighbor, "id"), neighbor_id, reason),
        GraphError::NonPositiveWeight {
            agent,
            neighbor,
            weight,
        } => invalid(neighbor_key(agent, neighbor, "weight"), weight, reason),
        GraphError::Condition5 { agent, sum } => invalid(
            format!("{}.neighbors", label(agent_id(agent))),
            format!("Σ weight = {sum}"),
            reason,
        ),
        GraphError::Cycle { agent, .. } => {
            invalid(format!("{}.neighbors", label(agent_id(agent))), "…", reason)
        }
    }
}

fn build(
    file: FormationFile,
    sim_table: Option<toml::Table>,
) -> Result<FormationMission, MissionError> {
    let (dimension, neighbor_timeout_s) = formation_header(&file)?;
    let min_separation_m = file.formation.min_separation_m()?;
    let align_neighbor_states = file.formation.align_neighbor_states();
    let n = dimension.n();
    if file.agents.is_empty() {
        return Err(invalid(
            "agents",
            "[]",
            "a formation needs at least one [[agents]]",
        ));
    }
    // The graph first: per-agent checks below look up neighbours by id.
    let graph = formation_graph(&file)?;

    let (shared_sim, starts, radio) = formation_sim(sim_table.as_ref(), &file)?;

    let AgentLaws {
        mut agents,
        estimator,
        world,
        starts_m,
    } = agent_laws(
        &file,
        shared_sim.as_ref(),
        starts.as_ref(),
        dimension,
        neighbor_timeout_s,
    )?;

    check_condition_25(&agents[0].gains)?;

    let mut warnings = connect_neighbors(&mut agents, &file, n);
    for agent in &mut agents {
        agent.min_separation_m = min_separation_m;
        agent.align_neighbor_states = align_neighbor_states;
    }
    if let Some(min_separation_m) = min_separation_m {
        warnings.extend(separation::warnings(&agents, min_separation_m));
    }

    let vehicles = vehicles(&file)?;
    let sim = world.map(|world| FormationWorld {
        world,
        starts_m,
        message_delay_s: radio.delay_s,
        message_jitter_s: radio.jitter_s,
        message_loss_probability: radio.loss_probability,
        message_loss_burst_s: radio.loss_burst_s,
    });
    Ok(FormationMission {
        dimension,
        estimator,
        agents,
        vehicles,
        graph,
        sim,
        warnings,
    })
}

/// The DAG of the `[[agents]]`' neighbour lists.
fn formation_graph(file: &FormationFile) -> Result<Graph, MissionError> {
    Graph::new(
        file.agents
            .iter()
            .map(|a| AgentEdges {
                id: NodeId(a.id),
                neighbors: a
                    .neighbors
                    .iter()
                    .map(|nb| (NodeId(nb.id), nb.weight))
                    .collect(),
            })
            .collect(),
    )
    .map_err(|e| graph_error(e, file))
}

/// Each agent's law (neighbours not yet connected), the estimator they share, and the
/// simulated world with each agent's start where the mission has a `[sim]`.
struct AgentLaws {
    agents: Vec<AgentParams>,
    estimator: FormationEstimator,
    world: Option<SimWorld>,
    starts_m: Vec<Ned>,
}

fn agent_laws(
    file: &FormationFile,
    shared_sim: Option<&toml::Table>,
    starts: Option<&toml::Table>,
    dimension: Dimension,
    neighbor_timeout_s: f64,
) -> Result<AgentLaws, MissionError> {
    let mut agents = Vec::with_capacity(file.agents.len());
    let mut estimator = None;
    let mut world = None;
    let mut starts_m = Vec::new();
    for a in &file.agents {
        let docking = agent_docking(a, file, shared_sim, starts)?;
        if let Some(w) = docking.sim {
            starts_m.push(w.start_m);
            world.get_or_insert(w);
        }
        estimator = Some(formation_estimator(docking.estimator)?);
        let p = docking.docking;
        agents.push(AgentParams {
            id: NodeId(a.id),
            dimension,
            offset_m: p.offset_m,
            gains: p.gains,
            excitation: p.excitation,
            triggers: p.triggers,
            shaping: p.shaping,
            neighbors: Vec::new(),
            neighbor_timeout_s,
            min_separation_m: None,
            align_neighbor_states: true,
        });
    }
    let Some(estimator) = estimator else {
        return Err(invalid(
            "agents",
            "[]",
            "a formation needs at least one [[agents]]",
        ));
    };
    Ok(AgentLaws {
        agents,
        estimator,
        world,
        starts_m,
    })
}

/// The `[sim]` keys a formation shares (all but the per-agent starts and the radio's delay
/// and loss), the starts by agent id, and the radio's message delay and loss probability.
type FormationSimParts = (Option<toml::Table>, Option<toml::Table>, Radio);

/// The `[sim]` keys of the radio between the vehicles' companions.
#[derive(Debug, Clone, Copy, Default)]
struct Radio {
    delay_s: f64,
    jitter_s: f64,
    loss_probability: f64,
    loss_burst_s: f64,
}

/// Splits a formation's `[sim]` table: see [`FormationSimParts`].
fn formation_sim(
    sim_table: Option<&toml::Table>,
    file: &FormationFile,
) -> Result<FormationSimParts, MissionError> {
    Ok(match sim_table {
        None => (None, None, Radio::default()),
        Some(t) => {
            let mut shared = t.clone();
            for key in FORMATION_SIM_KEYS {
                shared.remove(key);
            }
            let starts = match t.get("start_m") {
                None => toml::Table::new(),
                Some(toml::Value::Table(s)) => s.clone(),
                Some(other) => {
                    return Err(invalid(
                        "sim.start_m",
                        other,
                        "must be a table of agent id = start position",
                    ));
                }
            };
            for key in starts.keys() {
                if !file.agents.iter().any(|a| a.id.to_string() == *key) {
                    return Err(invalid(
                        format!("sim.start_m.{key}"),
                        key,
                        "no agent has this id",
                    ));
                }
            }
            let number = |key: &str| -> Result<f64, MissionError> {
                match t.get(key) {
                    None => Ok(0.0),
                    Some(v) => v
                        .as_float()
                        .or_else(|| v.as_integer().map(|i| i as f64))
                        .ok_or_else(|| invalid(format!("sim.{key}"), v, "must be a number")),
                }
            };
            let non_negative = |key: &str| -> Result<f64, MissionError> {
                let value = number(key)?;
                if value.is_finite() && value >= 0.0 {
                    Ok(value)
                } else {
                    Err(invalid(
                        format!("sim.{key}"),
                        value,
                        "must be finite and ≥ 0",
                    ))
                }
            };
            let delay = non_negative("message_delay_s")?;
            let jitter = non_negative("message_jitter_s")?;
            let burst = non_negative("message_loss_burst_s")?;
            let loss = number("message_loss_probability")?;
            if !(0.0..1.0).contains(&loss) {
                return Err(invalid(
                    "sim.message_loss_probability",
                    loss,
                    "must lie in [0, 1)",
                ));
            }
            let radio = Radio {
                delay_s: delay,
                jitter_s: jitter,
                loss_probability: loss,
                loss_burst_s: burst,
            };
            (Some(shared), Some(starts), radio)
        }
    })
}

/// Agent `a`'s own docking mission: the shared sections with its offset, excitation period and
/// start (its law is validated by exactly the docking mission's rules).
fn agent_docking(
    a: &AgentSection,
    file: &FormationFile,
    shared_sim: Option<&toml::Table>,
    starts: Option<&toml::Table>,
) -> Result<Mission, MissionError> {
    let m = &file.mission;
    let sim = match (shared_sim, starts) {
        (Some(shared), Some(starts)) => {
            let mut t = shared.clone();
            let start = starts.get(&a.id.to_string()).cloned().ok_or_else(|| {
                invalid(
                    format!("sim.start_m.{}", a.id),
                    "missing",
                    "every agent needs a start",
                )
            })?;
            t.insert("start_m".to_owned(), start);
            let section: SimSection = toml::Value::Table(t)
                .try_into()
                .map_err(|e: toml::de::Error| load_error(format!("[sim]: {e}")))?;
            Some(section)
        }
        _ => None,
    };
    let docking_file = MissionFile {
        mission: MissionSection {
            mode: MissionMode::Docking,
            dimension: m.dimension,
            offset_m: a.offset_m.clone(),
            period_s: m.period_s,
            max_speed_m_s: m.max_speed_m_s,
        },
        estimator: file.estimator.clone(),
        gains: file.gains.clone(),
        excitation: ExcitationSection {
            period_steps: a.excitation_period_steps,
            rho0: file.excitation.rho0.clone(),
            b1: file.excitation.b1,
            b2: file.excitation.b2,
        },
        triggers: TriggersSection {
            count: None,
            ..file.triggers.clone()
        },
        sim,
        autopilot: Default::default(),
        uwb: None,
        service: Default::default(),
    };
    Mission::try_from(docking_file).map_err(|e| rename_key(e, a.id))
}

/// The formation's gain condition (25): γ(2TU)² < 2.
fn check_condition_25(gains: &Gains) -> Result<(), MissionError> {
    let value_25 = gains.gamma * (2.0 * gains.period_s * gains.max_speed_m_s).powi(2);
    if value_25 >= 2.0 {
        return Err(invalid(
            "gains.gamma",
            gains.gamma,
            format!("violates (25) γ(2TU)² < 2: γ(2TU)² = {value_25:.6}"),
        ));
    }
    Ok(())
}

/// Each agent's in-neighbours with their offsets and trigger counts; the warnings of those
/// whose Assumption IV.2 cannot hold.
fn connect_neighbors(agents: &mut [AgentParams], file: &FormationFile, n: usize) -> Vec<String> {
    let default_triggers = file.triggers.count.unwrap_or(n as u32) as usize;
    let offsets: Vec<(NodeId, Ned)> = agents.iter().map(|a| (a.id, a.offset_m)).collect();
    let offset_of = |id: NodeId| {
        offsets
            .iter()
            .find(|(i, _)| *i == id)
            .map_or(Ned::zeros(), |(_, o)| *o)
    };
    let mut warnings = Vec::new();
    for (agent, section) in agents.iter_mut().zip(&file.agents) {
        agent.neighbors = section
            .neighbors
            .iter()
            .map(|nb| NeighborParams {
                id: NodeId(nb.id),
                weight: nb.weight,
                offset_m: offset_of(NodeId(nb.id)),
                triggers: nb.triggers.map_or(default_triggers, |t| t as usize),
            })
            .collect();
        if let Some(w) = assumption_iv2_warning(agent) {
            warnings.push(w);
        }
    }
    warnings
}

/// The `[mission]` of a formation: its mode, dimension and neighbour timeout.
fn formation_header(file: &FormationFile) -> Result<(Dimension, f64), MissionError> {
    let m = &file.mission;
    if m.mode != "formation" {
        return Err(invalid(
            "mission.mode",
            &m.mode,
            "a formation mission has mode = \"formation\"",
        ));
    }
    let dimension = Dimension::try_from(m.dimension)
        .map_err(|_| invalid("mission.dimension", m.dimension, "must be 2 or 3"))?;
    let neighbor_timeout_s = positive(
        "mission.neighbor_timeout_s",
        m.neighbor_timeout_s.unwrap_or(1.0),
    )?;
    Ok((dimension, neighbor_timeout_s))
}

/// The formation laws fly the paper's estimator or the robust one, not the survey.
fn formation_estimator(estimator: EstimatorParams) -> Result<FormationEstimator, MissionError> {
    match estimator {
        EstimatorParams::Paper => Ok(FormationEstimator::Paper),
        EstimatorParams::Robust(r) => Ok(FormationEstimator::Robust(r)),
        EstimatorParams::Survey(_) => Err(invalid(
            "estimator.kind",
            "survey",
            "formation missions fly kind = \"paper\" or \"robust\"",
        )),
    }
}

/// Assumption IV.2 needs Rank[x_jm*, …, p^ij_kχ + x_im*, …] = n. The x_jm* (j, m ∈ N̄_i) are
/// known; each trigger adds at most one direction. If even their sum falls short of n, the
/// assumption cannot hold.
fn assumption_iv2_warning(agent: &AgentParams) -> Option<String> {
    let n = agent.dimension.n();
    let mut gram = nalgebra::Matrix3::<f64>::zeros();
    for (a, j) in agent.neighbors.iter().enumerate() {
        for m in &agent.neighbors[a + 1..] {
            let v = agent.dimension.project(j.offset_m - m.offset_m);
            if v.norm() > 1e-9 {
                let u = v / v.norm();
                gram += u * u.transpose();
            }
        }
    }
    let rank = gram
        .symmetric_eigenvalues()
        .iter()
        .filter(|&&e| e > 1e-9)
        .count();
    let triggers: usize = agent.neighbors.iter().map(|nb| nb.triggers).sum();
    (rank + triggers < n).then(|| {
        format!(
            "{}.neighbors: Assumption IV.2 cannot hold: the neighbours' offsets span {rank} of n = {n} directions and the edges have {triggers} triggers in all; set `triggers` on a neighbour or [triggers].count",
            label(agent.id.0)
        )
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
#[path = "mission_tests.rs"]
mod tests;
