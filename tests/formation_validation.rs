//! Formation missions refused at load: each invalid graph or gain names its key and the
//! condition it breaks, in one line.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use rangedock::formation::NodeId;
use rangedock::formation::mission::FormationMission;

const PAPER_2D: &str = include_str!("../config/paper-formation-2d.toml");

fn with(replacements: &[(&str, &str)]) -> String {
    let mut text = PAPER_2D.to_owned();
    for (from, to) in replacements {
        assert!(text.contains(from), "fixture lacks {from:?}");
        text = text.replacen(from, to, 1);
    }
    text
}

/// The error for a variant of the paper's 2-D mission, checked to be one line naming `key`
/// and mentioning `condition`.
fn refused(replacements: &[(&str, &str)], key: &str, condition: &str) {
    let text = with(replacements);
    let err = FormationMission::from_toml_str(&text)
        .expect_err("the mission should be refused")
        .to_string();
    assert!(!err.contains('\n'), "not one line: {err}");
    assert!(err.starts_with(key), "does not name {key}: {err}");
    assert!(err.contains(condition), "does not say {condition:?}: {err}");
}

#[test]
fn the_shipped_formation_missions_load() {
    let m = FormationMission::from_toml_str(PAPER_2D).unwrap();
    assert_eq!(
        m.graph.layers(),
        vec![vec![NodeId(1), NodeId(2)], vec![NodeId(3)]]
    );
    assert_eq!(m.agents[1].excitation.period_steps, 36);
    assert_eq!(m.agents[2].neighbors.len(), 2);
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
    for text in [
        include_str!("../config/paper-formation-3d.toml"),
        include_str!("../config/realistic-formation-2d.toml"),
        include_str!("../config/realistic-formation-3d.toml"),
    ] {
        let m = FormationMission::from_toml_str(text).unwrap();
        assert_eq!(m.agents.len(), 3);
        assert!(m.sim.is_some());
    }
}

#[test]
fn a_cycle_is_refused() {
    refused(
        &[(
            "neighbors = [{ id = 0, weight = 0.25 }]     # a_20",
            "neighbors = [{ id = 3, weight = 0.25 }]     # a_20",
        )],
        "agents[id=2].neighbors",
        "acyclic",
    );
}

#[test]
fn an_unknown_neighbour_is_refused() {
    refused(
        &[("{ id = 2, weight = 0.25 }]", "{ id = 7, weight = 0.25 }]")],
        "agents[id=3].neighbors[1].id",
        "no agent has id 7",
    );
}

#[test]
fn a_self_loop_is_refused() {
    refused(
        &[("{ id = 2, weight = 0.25 }]", "{ id = 3, weight = 0.25 }]")],
        "agents[id=3].neighbors[1].id",
        "self loops",
    );
}

#[test]
fn a_duplicate_agent_id_is_refused() {
    refused(
        &[("id = 2\noffset_m", "id = 1\noffset_m")],
        "agents[1].id",
        "duplicate agent id 1",
    );
}

#[test]
fn the_landmark_id_is_not_an_agent() {
    refused(
        &[("id = 2\noffset_m", "id = 0\noffset_m")],
        "agents[1].id",
        "landmark",
    );
}

#[test]
fn an_agent_without_neighbours_is_unreachable() {
    refused(
        &[(
            "neighbors = [{ id = 0, weight = 0.25 }]     # a_20",
            "neighbors = []     # a_20",
        )],
        "agents[id=2].neighbors",
        "not reachable",
    );
}

#[test]
fn weights_summing_to_one_violate_5() {
    refused(
        &[(
            "{ id = 1, weight = 0.25 }, { id = 2, weight = 0.25 }",
            "{ id = 1, weight = 0.5 }, { id = 2, weight = 0.5 }",
        )],
        "agents[id=3].neighbors",
        "(5)",
    );
}

#[test]
fn a_gain_that_keeps_14_but_breaks_25_is_refused() {
    // γ(TU)² = 80·0.005625 = 0.45 < 2 but γ(2TU)² = 1.8 … use 100: 0.5625 < 2, 2.25 ≥ 2.
    refused(
        &[("gamma = 10.0 ", "gamma = 100.0 ")],
        "gains.gamma",
        "(25)",
    );
}

#[test]
fn condition_15_is_checked() {
    refused(&[("beta = 2.0 ", "beta = 0.5 ")], "gains.beta", "(15)");
}

#[test]
fn a_per_agent_value_names_the_agent() {
    refused(
        &[(
            "excitation_period_steps = 36",
            "excitation_period_steps = 35",
        )],
        "agents[id=2].excitation_period_steps",
        "even integer",
    );
    refused(
        &[("offset_m = [10.0, 0.0] ", "offset_m = [10.0, 0.0, 1.0] ")],
        "agents[id=3].offset_m",
        "dimension is 2",
    );
}

#[test]
fn every_agent_needs_a_start_and_starts_name_agents() {
    refused(&[(", 3 = [0.0, 0.0] }", " }")], "sim.start_m.3", "start");
    refused(
        &[(", 3 = [0.0, 0.0] }", ", 3 = [0.0, 0.0], 9 = [1.0, 1.0] }")],
        "sim.start_m.9",
        "no agent",
    );
}

#[test]
fn too_few_triggers_for_assumption_iv2_is_a_warning() {
    // Agent 1 has one neighbour (the landmark) and so needs n triggers; with none it cannot
    // satisfy Assumption IV.2. Agent 3's neighbours' offsets give one direction, plus 1 trigger.
    let text = with(&[(
        "neighbors = [{ id = 0, weight = 0.25 }]     # a_10",
        "neighbors = [{ id = 0, weight = 0.25, triggers = 0 }]     # a_10",
    )]);
    let m = FormationMission::from_toml_str(&text).unwrap();
    assert_eq!(m.warnings.len(), 1, "{:?}", m.warnings);
    assert!(m.warnings[0].starts_with("agents[id=1].neighbors: Assumption IV.2"));
    let text = with(&[(
        "{ id = 1, weight = 0.25 }, { id = 2, weight = 0.25 }",
        "{ id = 1, weight = 0.25, triggers = 1 }, { id = 2, weight = 0.25, triggers = 0 }",
    )]);
    let m = FormationMission::from_toml_str(&text).unwrap();
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

#[test]
fn the_separation_guard_distance_is_optional_positive_and_finite() {
    let m = FormationMission::from_toml_str(PAPER_2D).unwrap();
    assert_eq!(m.min_separation_m(), None);
    let guarded = format!("{PAPER_2D}\n[formation]\nmin_separation_m = 2.5\n");
    let m = FormationMission::from_toml_str(&guarded).unwrap();
    assert_eq!(m.min_separation_m(), Some(2.5));
    assert!(m.agents.iter().all(|a| a.min_separation_m == Some(2.5)));
    for bad in ["0.0", "-1.0", "nan", "inf"] {
        let text = format!("{PAPER_2D}\n[formation]\nmin_separation_m = {bad}\n");
        let err = FormationMission::from_toml_str(&text)
            .expect_err("the mission should be refused")
            .to_string();
        assert!(!err.contains('\n'), "not one line: {err}");
        assert!(
            err.starts_with("formation.min_separation_m") && err.contains("finite and > 0"),
            "{bad}: {err}"
        );
    }
    let unknown = format!("{PAPER_2D}\n[formation]\nmin_distance_m = 2.5\n");
    let err = FormationMission::from_toml_str(&unknown).unwrap_err();
    assert!(err.to_string().contains("min_distance_m"), "{err}");
}

#[test]
fn aligning_neighbour_states_is_on_unless_the_mission_turns_it_off() {
    let m = FormationMission::from_toml_str(PAPER_2D).unwrap();
    assert!(m.agents.iter().all(|a| a.align_neighbor_states));
    let off = format!("{PAPER_2D}\n[formation]\nalign_neighbor_states = false\n");
    let m = FormationMission::from_toml_str(&off).unwrap();
    assert!(m.agents.iter().all(|a| !a.align_neighbor_states));
    let wrong = format!("{PAPER_2D}\n[formation]\nalign_neighbor_states = \"no\"\n");
    let err = FormationMission::from_toml_str(&wrong).unwrap_err();
    assert!(err.to_string().contains("align_neighbor_states"), "{err}");
}
