//! The separation guard (`formation.min_separation_m`) in closed loop: two vehicles whose
//! targets make their paths cross, the follower ranging its leader, under the realistic 2-D
//! sensors and vehicles. Figures are printed (`cargo test --test formation_separation --
//! --nocapture`).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use rangedock::formation::NodeId;
use rangedock::formation::mission::FormationMission;
use rangedock::formation::sim::{self, FormationOutcome};

const REALISTIC_2D: &str = include_str!("../config/realistic-formation-2d.toml");

/// Guard distance of the crossing-paths mission (m).
const MIN_SEPARATION_M: f64 = 2.0;

/// The realistic 2-D mission cut to two agents: leader 1 flies from (−3, 8) to its target
/// p* + (8, 3) = (13, 8), follower 2 (ranging the beacon and agent 1) from (8, −3) to
/// p* + (3, 8) = (8, 13): their straight paths cross at (8, 8), 11 m from both starts.
fn crossing_paths(min_separation_m: Option<f64>) -> FormationMission {
    let (head, tail) = REALISTIC_2D.split_once("[[agents]]").unwrap();
    let (_, sim) = tail.split_once("[sim]").unwrap();
    let sim = sim
        .replace(
            "start_m = { 1 = [0.0, 0.0], 2 = [0.0, -2.0], 3 = [-2.0, 0.0] }",
            "start_m = { 1 = [-3.0, 8.0], 2 = [8.0, -3.0] }",
        )
        .replace("duration_s = 600.0", "duration_s = 120.0");
    let agents = r#"
[[agents]]
id = 1
offset_m = [8.0, 3.0]
excitation_period_steps = 24
neighbors = [{ id = 0, weight = 0.25 }]

[[agents]]
id = 2
offset_m = [3.0, 8.0]
excitation_period_steps = 36
neighbors = [{ id = 0, weight = 0.25 }, { id = 1, weight = 0.25 }]
"#;
    let guard = min_separation_m.map_or(String::new(), |d| {
        format!("\n[formation]\nmin_separation_m = {d}\n")
    });
    let text = format!("{head}{agents}\n[sim]{sim}{guard}");
    let m = FormationMission::from_toml_str(&text).unwrap();
    assert_eq!(m.agents.len(), 2);
    assert_eq!(m.sim.as_ref().unwrap().starts_m.len(), 2);
    m
}

fn run(m: &FormationMission) -> FormationOutcome {
    sim::run(m, m.sim.as_ref().unwrap()).unwrap()
}

fn report(label: &str, o: &FormationOutcome) -> f64 {
    let separation = o.min_true_separation_m(NodeId(1), NodeId(2)).unwrap();
    let finals: Vec<String> = o
        .agents
        .iter()
        .map(|a| format!("{:.3}", a.errors_m.last().unwrap()))
        .collect();
    println!(
        "{label}: min true separation {separation:.3} m, final errors {} m, guarded steps {:?}",
        finals.join(" / "),
        o.agents.iter().map(|a| a.guarded_steps).collect::<Vec<_>>()
    );
    separation
}

/// Seeds of the crossing-paths runs: each draws its own noise, outliers and lost messages.
const SEEDS: std::ops::RangeInclusive<u64> = 1..=8;

fn run_seeded(m: &mut FormationMission, seed: u64) -> FormationOutcome {
    m.sim.as_mut().unwrap().world.seed = seed;
    run(m)
}

#[test]
fn crossing_paths_keep_their_separation_with_the_guard_and_lose_it_without() {
    let (mut unguarded, mut guarded) =
        (crossing_paths(None), crossing_paths(Some(MIN_SEPARATION_M)));
    let mut closer_without = 0;
    for seed in SEEDS {
        let without = run_seeded(&mut unguarded, seed);
        let separation_without = report(&format!("seed {seed} without the guard"), &without);
        assert!(without.agents.iter().all(|a| a.guarded_steps == 0));
        if separation_without < MIN_SEPARATION_M - 0.1 {
            closer_without += 1;
        }

        let with = run_seeded(&mut guarded, seed);
        let separation_with = report(&format!("seed {seed} with the guard"), &with);
        assert!(
            separation_with >= MIN_SEPARATION_M - 0.1,
            "seed {seed}: the guard let the vehicles come {separation_with} m apart"
        );
        // Only the follower, which ranges the leader, backs off; the leader is never guarded.
        assert_eq!(with.agents[0].guarded_steps, 0);
        assert!(with.agents[1].guarded_steps > 0, "seed {seed}");
        // Once past each other, the law takes over again and both reach their targets.
        for a in &with.agents {
            let last = *a.errors_m.last().unwrap();
            assert!(
                last < 0.3,
                "seed {seed}: agent {} ends {last} m from its target",
                a.id
            );
            assert!(a.last_output.unwrap().separation.is_none());
        }
    }
    // Without the guard the paths bring the vehicles closer than the guard distance in most
    // runs (how close depends on where each one's acquisition circle leaves it).
    assert!(
        2 * closer_without > SEEDS.count(),
        "only {closer_without} unguarded runs came closer than the guard distance"
    );
}

#[test]
fn the_guard_changes_nothing_where_no_range_falls_below_its_distance() {
    // In the shipped three-vehicle mission the pairs that range each other stay more than 1 m
    // apart: a 0.3 m guard never engages, and the guarded run is the unguarded one, bit for bit.
    let base = FormationMission::from_toml_str(REALISTIC_2D).unwrap();
    let guarded = FormationMission::from_toml_str(&format!(
        "{REALISTIC_2D}\n[formation]\nmin_separation_m = 0.3\n"
    ))
    .unwrap();
    let (a, b) = (run(&base), run(&guarded));
    for follower in [1, 2] {
        let apart_m = a
            .min_true_separation_m(NodeId(follower), NodeId(3))
            .unwrap();
        assert!(
            apart_m > 1.0,
            "agents {follower} and 3 came {apart_m} m apart"
        );
    }
    assert!(b.agents.iter().all(|t| t.guarded_steps == 0));
    assert_eq!(a, b);
}
