//! The graph Ḡ of Sec. II-B and Assumption II.3: checks, and the layer partition
//! 𝒱_l = {i : the longest path from 0 to i has length l}.

use super::NodeId;

/// One agent's row of the adjacency: its id and its in-neighbours (id, a_ij).
#[derive(Debug, Clone, PartialEq)]
pub struct AgentEdges {
    pub id: NodeId,
    pub neighbors: Vec<(NodeId, f64)>,
}

/// Why a graph is refused. Indices are positions in the mission's `[[agents]]` list and in that
/// agent's `neighbors`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("no agents")]
    Empty,
    #[error("id 0 is the landmark, agents are numbered from 1")]
    LandmarkId { agent: usize },
    #[error("duplicate agent id {id}")]
    DuplicateId { agent: usize, id: NodeId },
    #[error(
        "agent {id} lists no neighbours, so it is not reachable from the landmark (Assumption II.3)"
    )]
    NoNeighbors { agent: usize, id: NodeId },
    #[error("agent {id} lists itself: Ḡ has no self loops (a_ii = 0)")]
    SelfLoop {
        agent: usize,
        neighbor: usize,
        id: NodeId,
    },
    #[error("no agent has id {neighbor_id}")]
    UnknownNeighbor {
        agent: usize,
        neighbor: usize,
        neighbor_id: NodeId,
    },
    #[error("neighbour {neighbor_id} is listed twice")]
    DuplicateNeighbor {
        agent: usize,
        neighbor: usize,
        neighbor_id: NodeId,
    },
    #[error("weight a_ij = {weight} must be finite and > 0")]
    NonPositiveWeight {
        agent: usize,
        neighbor: usize,
        weight: f64,
    },
    #[error("Σ_j a_ij = {sum} violates (5) Σ_j a_ij < 1")]
    Condition5 { agent: usize, sum: f64 },
    #[error("cycle {}: Ḡ must be acyclic with the landmark as root (Assumption II.3)", format_cycle(.cycle))]
    Cycle { agent: usize, cycle: Vec<NodeId> },
}

fn format_cycle(cycle: &[NodeId]) -> String {
    let parts: Vec<String> = cycle.iter().map(|id| id.to_string()).collect();
    parts.join(" → ")
}

/// A checked graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    agents: Vec<AgentEdges>,
    /// Layer l of each agent (same order as `agents`), l ≥ 1.
    layer: Vec<usize>,
}

impl Graph {
    /// Checks ids, self loops, neighbours, weights and (5), then acyclicity and reachability
    /// from node 0 (Assumption II.3), in that order; the first violation is returned.
    pub fn new(agents: Vec<AgentEdges>) -> Result<Self, GraphError> {
        if agents.is_empty() {
            return Err(GraphError::Empty);
        }
        for (i, a) in agents.iter().enumerate() {
            if a.id.is_landmark() {
                return Err(GraphError::LandmarkId { agent: i });
            }
            if agents[..i].iter().any(|b| b.id == a.id) {
                return Err(GraphError::DuplicateId { agent: i, id: a.id });
            }
        }
        for (i, a) in agents.iter().enumerate() {
            if a.neighbors.is_empty() {
                return Err(GraphError::NoNeighbors { agent: i, id: a.id });
            }
            for (j, &(id, weight)) in a.neighbors.iter().enumerate() {
                if id == a.id {
                    return Err(GraphError::SelfLoop {
                        agent: i,
                        neighbor: j,
                        id,
                    });
                }
                if !id.is_landmark() && !agents.iter().any(|b| b.id == id) {
                    return Err(GraphError::UnknownNeighbor {
                        agent: i,
                        neighbor: j,
                        neighbor_id: id,
                    });
                }
                if a.neighbors[..j].iter().any(|&(other, _)| other == id) {
                    return Err(GraphError::DuplicateNeighbor {
                        agent: i,
                        neighbor: j,
                        neighbor_id: id,
                    });
                }
                if !(weight.is_finite() && weight > 0.0) {
                    return Err(GraphError::NonPositiveWeight {
                        agent: i,
                        neighbor: j,
                        weight,
                    });
                }
            }
            let sum: f64 = a.neighbors.iter().map(|&(_, w)| w).sum();
            if sum >= 1.0 {
                return Err(GraphError::Condition5 { agent: i, sum });
            }
        }
        let layer = layers(&agents)?;
        Ok(Self { agents, layer })
    }

    pub fn agents(&self) -> &[AgentEdges] {
        &self.agents
    }

    /// The layer l of the agent at `index` (𝒱_l, l ≥ 1).
    pub fn layer_of(&self, index: usize) -> usize {
        self.layer[index]
    }

    /// 𝒱_1, …, 𝒱_L (ids, in mission order within a layer); 𝒱_0 = {0} is not listed.
    pub fn layers(&self) -> Vec<Vec<NodeId>> {
        let depth = self.layer.iter().copied().max().unwrap_or(0);
        (1..=depth)
            .map(|l| {
                self.agents
                    .iter()
                    .zip(&self.layer)
                    .filter(|&(_, &al)| al == l)
                    .map(|(a, _)| a.id)
                    .collect()
            })
            .collect()
    }

    /// Agent indices in an order where every agent comes after its in-neighbours.
    pub fn topological_order(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..self.agents.len()).collect();
        order.sort_by_key(|&i| self.layer[i]);
        order
    }
}

/// Longest-path layers by depth-first search; a back edge is a cycle.
fn layers(agents: &[AgentEdges]) -> Result<Vec<usize>, GraphError> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        OnPath,
        Done(usize),
    }
    fn visit(
        i: usize,
        agents: &[AgentEdges],
        marks: &mut [Mark],
        path: &mut Vec<usize>,
    ) -> Result<usize, GraphError> {
        match marks[i] {
            Mark::Done(l) => return Ok(l),
            Mark::OnPath => {
                let start = path.iter().position(|&p| p == i).unwrap_or(0);
                let mut cycle: Vec<NodeId> = path[start..].iter().map(|&p| agents[p].id).collect();
                cycle.push(agents[i].id);
                return Err(GraphError::Cycle {
                    agent: path[start],
                    cycle,
                });
            }
            Mark::New => {}
        }
        marks[i] = Mark::OnPath;
        path.push(i);
        let mut layer = 0;
        for &(id, _) in &agents[i].neighbors {
            let from = if id.is_landmark() {
                0
            } else {
                let j = agents.iter().position(|a| a.id == id).unwrap_or(i);
                visit(j, agents, marks, path)?
            };
            layer = layer.max(from + 1);
        }
        path.pop();
        marks[i] = Mark::Done(layer);
        Ok(layer)
    }
    let mut marks = vec![Mark::New; agents.len()];
    let mut out = Vec::with_capacity(agents.len());
    for i in 0..agents.len() {
        let mut path = Vec::new();
        out.push(visit(i, agents, &mut marks, &mut path)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: u32, neighbors: &[(u32, f64)]) -> AgentEdges {
        AgentEdges {
            id: NodeId(id),
            neighbors: neighbors.iter().map(|&(j, w)| (NodeId(j), w)).collect(),
        }
    }

    #[test]
    fn the_paper_graph_has_two_layers() {
        // (28) with a10 = a20 = 1/4.
        let g = Graph::new(vec![
            row(1, &[(0, 0.25)]),
            row(2, &[(0, 0.25)]),
            row(3, &[(1, 0.25), (2, 0.25)]),
        ])
        .unwrap();
        assert_eq!(
            g.layers(),
            vec![vec![NodeId(1), NodeId(2)], vec![NodeId(3)]]
        );
        assert_eq!(g.topological_order().last(), Some(&2));
    }

    #[test]
    fn longest_path_decides_the_layer() {
        // 3 hears both the landmark and 2, which hears 1: 3 is in 𝒱_3, not 𝒱_1.
        let g = Graph::new(vec![
            row(3, &[(0, 0.2), (2, 0.2)]),
            row(2, &[(1, 0.5)]),
            row(1, &[(0, 0.5)]),
        ])
        .unwrap();
        assert_eq!(g.layer_of(0), 3);
        assert_eq!(g.topological_order(), vec![2, 1, 0]);
    }

    #[test]
    fn a_cycle_is_named() {
        let err = Graph::new(vec![
            row(1, &[(0, 0.5)]),
            row(2, &[(3, 0.5)]),
            row(3, &[(2, 0.5)]),
        ])
        .unwrap_err();
        match err {
            GraphError::Cycle { cycle, .. } => {
                assert_eq!(cycle, vec![NodeId(2), NodeId(3), NodeId(2)]);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn condition_5_is_strict() {
        let err = Graph::new(vec![row(1, &[(0, 0.5)]), row(2, &[(0, 0.5), (1, 0.5)])]);
        assert!(matches!(
            err,
            Err(GraphError::Condition5 { agent: 1, sum }) if sum == 1.0
        ));
    }
}
