//! Formation control (Sec. IV) in closed loop: the paper's two formations, the robust kind
//! against the paper's law under realistic sensors, asynchrony, and what an agent does when a
//! leader goes silent. Figures are printed (`cargo test --test formation -- --nocapture`).

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use rangedock::formation::mission::FormationMission;
use rangedock::formation::sim::{self, FormationOutcome, WorstMetrics};
use rangedock::formation::{
    AgentInput, AgentState, FormationAgent, HoldReason, NodeId, RangeSample,
};
use rangedock::geometry::Ned;

const PAPER_2D: &str = include_str!("../config/paper-formation-2d.toml");
const PAPER_3D: &str = include_str!("../config/paper-formation-3d.toml");
const REALISTIC_2D: &str = include_str!("../config/realistic-formation-2d.toml");
const REALISTIC_3D: &str = include_str!("../config/realistic-formation-3d.toml");

fn mission(text: &str, kind: &str) -> FormationMission {
    let text = text
        .replacen("kind = \"paper\"", &format!("kind = \"{kind}\""), 1)
        .replacen("kind = \"robust\"", &format!("kind = \"{kind}\""), 1);
    FormationMission::from_toml_str(&text).unwrap()
}

fn run(m: &FormationMission) -> FormationOutcome {
    sim::run(m, m.sim.as_ref().unwrap()).unwrap()
}

fn show(label: &str, o: &FormationOutcome) -> WorstMetrics {
    for m in o.metrics() {
        println!(
            "{label} agent {}: final {:.3} m, settle<0.5 {:?} s, settle<0.1 {:?} s, lower bound {:.1} s, RMS last 60 s {:.3} m",
            m.id,
            m.final_error_m,
            m.settle_time_0_5m_s,
            m.settle_time_0_1m_s,
            m.lower_bound_s,
            m.rms_error_last_60s_m
        );
    }
    let w = o.worst();
    println!("{label} worst: {w:?}");
    w
}

#[test]
fn the_papers_formations_converge_noise_free() {
    for (label, text, tolerance_m) in [("paper 2-D", PAPER_2D, 0.3), ("paper 3-D", PAPER_3D, 0.6)] {
        let o = run(&mission(text, "paper"));
        show(label, &o);
        for a in &o.agents {
            let first = a.errors_m[0];
            let last = *a.errors_m.last().unwrap();
            // Slow (the reference needs ≈ 1430 s to settle within 0.1 m in 2-D) but converging.
            assert!(last < tolerance_m, "{label} agent {}: {last} m", a.id);
            assert!(
                last < 0.03 * first,
                "{label} agent {}: {first} → {last} m",
                a.id
            );
        }
    }
}

#[test]
fn robust_settles_within_twice_the_lower_bound_on_the_papers_formations() {
    for (label, text) in [("robust 2-D", PAPER_2D), ("robust 3-D", PAPER_3D)] {
        let o = run(&mission(text, "robust"));
        let w = show(label, &o);
        let ratio = w
            .settle_ratio_0_1m
            .expect("every agent settles within 0.1 m");
        assert!(ratio <= 2.0, "{label}: settle/lower bound = {ratio}");
        assert!(w.final_error_m < 0.05, "{label}: {w:?}");
    }
}

#[test]
fn robust_beats_the_paper_by_a_wide_margin_on_realistic_sensors() {
    for (label, text, target_m) in [("2-D", REALISTIC_2D, 0.25), ("3-D", REALISTIC_3D, 0.40)] {
        let robust = show(
            &format!("realistic {label} robust"),
            &run(&mission(text, "robust")),
        );
        let paper = show(
            &format!("realistic {label} paper"),
            &run(&mission(text, "paper")),
        );
        assert!(
            robust.rms_error_last_60s_m <= target_m,
            "{label}: robust RMS {} m",
            robust.rms_error_last_60s_m
        );
        assert!(
            paper.rms_error_last_60s_m > 5.0 * robust.rms_error_last_60s_m,
            "{label}: paper {} m vs robust {} m",
            paper.rms_error_last_60s_m,
            robust.rms_error_last_60s_m
        );
    }
}

#[test]
fn robust_survives_late_and_lost_messages() {
    let mut m = mission(REALISTIC_2D, "robust");
    let world = m.sim.as_mut().unwrap();
    world.message_delay_s = 0.3;
    world.message_loss_probability = 0.3;
    let o = run(&m);
    let w = show("realistic 2-D robust, 0.3 s delay, 30 % loss", &o);
    assert!(w.rms_error_last_60s_m < 0.25, "{w:?}");
    assert!(o.agents.iter().all(|a| a.held_steps < 100), "held too long");
}

/// Agent 3 of the paper's 2-D formation, at its target, with its leaders at theirs.
fn follower_at_target(kind: &str) -> (FormationAgent, [AgentState; 2], [RangeSample; 2]) {
    let m = mission(PAPER_2D, kind);
    let agent = FormationAgent::new(m.agents[2].clone(), m.estimator);
    let landmark = Ned::new(5.0, 5.0, 0.0);
    let place = |i: usize| landmark + m.agents[i].offset_m;
    let leader = |i: usize| AgentState {
        id: m.agents[i].id,
        time_s: 0.0,
        position_m: Ned::zeros(),
        velocity_m_s: Ned::zeros(),
        q_hat_m: Some(Ned::zeros()),
        q_std_m: Some(0.01),
    };
    let ranges =
        [0, 1].map(|i| RangeSample::measured(m.agents[i].id, (place(2) - place(i)).norm()));
    (agent, [leader(0), leader(1)], ranges)
}

#[test]
fn a_silent_leader_makes_its_follower_hold() {
    for kind in ["paper", "robust"] {
        let (mut agent, mut leaders, ranges) = follower_at_target(kind);
        let step = |agent: &mut FormationAgent, k: usize, leaders: &[AgentState]| {
            agent
                .step(&AgentInput {
                    time_s: 0.1 * k as f64,
                    displacement_m: Ned::zeros(),
                    ranges: &ranges,
                    neighbors: leaders,
                })
                .unwrap()
        };
        for k in 0..50 {
            leaders.iter_mut().for_each(|l| l.time_s = 0.1 * k as f64);
            assert_eq!(step(&mut agent, k, &leaders).hold, None, "{kind}");
        }
        // Leader 1 stops broadcasting; leader 2 goes on. After the 1 s timeout: hold, zero.
        let mut held = 0;
        for k in 50..80 {
            leaders[1].time_s = 0.1 * k as f64;
            let out = step(&mut agent, k, &leaders);
            if out.hold.is_some() {
                assert_eq!(out.hold, Some(HoldReason::NeighborMissing(NodeId(1))));
                assert_eq!(
                    out.velocity_m_s,
                    Ned::zeros(),
                    "{kind}: drifts while holding"
                );
                assert_eq!(out.broadcast.velocity_m_s, Ned::zeros());
                held += 1;
            }
        }
        assert!((19..=21).contains(&held), "{kind}: held {held} of 30 steps");
    }
}

#[test]
fn states_from_strangers_are_ignored_and_counted() {
    for kind in ["paper", "robust"] {
        let (mut agent, leaders, ranges) = follower_at_target(kind);
        let mut stranger = leaders[0];
        stranger.id = NodeId(9);
        let mut step = |t: f64, stranger_time_s: f64| {
            let mut states = [leaders[0], leaders[1], stranger];
            states.iter_mut().for_each(|s| s.time_s = t);
            states[2].time_s = stranger_time_s;
            agent
                .step(&AgentInput {
                    time_s: t,
                    displacement_m: Ned::zeros(),
                    ranges: &ranges,
                    neighbors: &states,
                })
                .unwrap()
        };
        let out = step(0.0, 0.0);
        assert_eq!(out.ignored_states, 1, "{kind}");
        assert_eq!(out.hold, None, "{kind}");
        // The same newest state handed over again is not a new one; a newer one is.
        assert_eq!(step(0.1, 0.0).ignored_states, 1, "{kind}");
        assert_eq!(step(0.2, 0.2).ignored_states, 2, "{kind}");
    }
}

#[test]
fn the_core_refuses_time_going_backwards() {
    let (mut agent, leaders, ranges) = follower_at_target("paper");
    let input = |t: f64| AgentInput {
        time_s: t,
        displacement_m: Ned::zeros(),
        ranges: &ranges,
        neighbors: &leaders,
    };
    agent.step(&input(1.0)).unwrap();
    let before = agent.clone();
    assert!(agent.step(&input(1.0)).is_err());
    assert!(agent.step(&input(f64::NAN)).is_err());
    assert_eq!(agent, before);
}

#[test]
fn the_core_refuses_a_range_or_height_sensitivity_that_is_not_a_finite_non_negative_number() {
    for kind in ["paper", "robust"] {
        let (mut agent, leaders, ranges) = follower_at_target(kind);
        agent
            .step(&AgentInput {
                time_s: 1.0,
                displacement_m: Ned::zeros(),
                ranges: &ranges,
                neighbors: &leaders,
            })
            .unwrap();
        let before = agent.clone();
        let bad = |edit: &dyn Fn(&mut RangeSample)| {
            let mut bad = ranges;
            edit(&mut bad[0]);
            bad
        };
        for (ranges, what) in [
            (bad(&|r| r.range_m = f64::NAN), "range NaN"),
            (bad(&|r| r.range_m = -1.0), "range < 0"),
            (
                bad(&|r| r.height_sensitivity = f64::INFINITY),
                "sensitivity ∞",
            ),
            (bad(&|r| r.height_sensitivity = -0.1), "sensitivity < 0"),
        ] {
            let refused = agent.step(&AgentInput {
                time_s: 1.1,
                displacement_m: Ned::zeros(),
                ranges: &ranges,
                neighbors: &leaders,
            });
            assert!(refused.is_err(), "{kind}: {what} accepted");
            assert_eq!(agent, before, "{kind}: {what} changed the state");
        }
    }
}

#[test]
fn a_stopped_leader_makes_its_follower_hold_in_closed_loop() {
    for kind in ["paper", "robust"] {
        let m = mission(PAPER_2D, kind);
        // Leader 1 stops at 15 s, while follower 3 is still on its way.
        let faults = sim::Faults {
            stopped_from_s: vec![(NodeId(1), 15.0)],
        };
        let o = sim::run_with_faults(&m, m.sim.as_ref().unwrap(), &faults).unwrap();
        let follower = &o.agents[2];
        // Timeout 1 s after the last state (14.9 s): from 16.0 s on the follower holds.
        let from = 160;
        let held_at = follower.positions_m[from];
        assert!(
            (follower.positions_m[from - 20] - held_at).norm() > 0.1,
            "{kind}: the follower was not moving before the stop"
        );
        for (k, p) in follower.positions_m.iter().enumerate().skip(from) {
            assert_eq!(*p, held_at, "{kind}: follower moved at step {k}");
        }
        assert_eq!(
            follower.held_steps as usize,
            follower.positions_m.len() - from
        );
        // The other leader does not depend on agent 1 and finishes.
        assert!(o.agents[1].errors_m.last().unwrap() < &0.2, "{kind}");
    }
}

#[test]
fn a_moving_leaders_late_states_are_time_aligned() {
    // Follower 2 of a two-agent chain hears leader 1 only, 0.35 s late; the leader circles
    // forever. Noise-free, the follower's estimate must match the truth to the millimetre: a
    // range paired with the leader's newest (instead of its simultaneous) position would be off
    // by up to U·0.1 s and more with lost messages.
    let text = PAPER_2D
        .replacen("kind = \"paper\"", "kind = \"robust\"", 1)
        .replacen(
            "neighbors = [{ id = 0, weight = 0.25 }]     # a_20",
            "neighbors = [{ id = 1, weight = 0.25 }]     # a_20",
            1,
        );
    let m = FormationMission::from_toml_str(&text).unwrap();
    let params = m.agents[1].clone();
    let mut follower = FormationAgent::new(params.clone(), m.estimator);
    let landmark = Ned::new(5.0, 5.0, 0.0);
    let (period, delay_steps) = (0.1, 4usize);
    let leader_start = Ned::new(3.0, 0.0, 0.0);
    let leader_at = |k: usize| {
        let angle = 0.25 * k as f64 * period; // 0.75 m/s on a 3 m circle
        Ned::new(3.0 * angle.cos(), 3.0 * angle.sin(), 0.0)
    };
    let leader_target = landmark + m.agents[0].offset_m;
    let leader_state = |k: usize| AgentState {
        id: NodeId(1),
        time_s: k as f64 * period,
        position_m: leader_at(k) - leader_start,
        velocity_m_s: (leader_at(k + 1) - leader_at(k)) / period,
        q_hat_m: Some(leader_at(k) - leader_target),
        q_std_m: Some(0.0),
    };
    let mut position = Ned::new(-2.0, -3.0, 0.0);
    let mut displacement = Ned::zeros();
    let target = landmark + params.offset_m;
    let mut error = f64::NAN;
    for k in 0..900usize {
        // Every third message is lost: the newest state is 0.4–0.6 s old.
        let newest = (0..=k.saturating_sub(delay_steps))
            .rev()
            .find(|j| j % 3 != 2)
            .unwrap_or(0);
        let states = [leader_state(newest)];
        let ranges = [RangeSample::measured(
            NodeId(1),
            (position - leader_at(k)).norm(),
        )];
        let out = follower
            .step(&AgentInput {
                time_s: k as f64 * period,
                displacement_m: displacement,
                ranges: &ranges,
                neighbors: if k >= delay_steps { &states } else { &[] },
            })
            .unwrap();
        if let Some(q_hat) = out.q_hat_m {
            error = (q_hat - (position - target)).norm();
        }
        displacement = out.velocity_m_s * period;
        position += displacement;
    }
    assert!(error < 1e-3, "estimate off by {error} m");
    assert!((position - target).norm() < 0.05, "{position:?}");
}

#[test]
fn the_formation_is_an_equilibrium_of_the_papers_law() {
    // Every agent at p* + x_i* with exact ranges and its leaders at theirs: with q̂₀ = 0 and
    // p̂^ij₀ = x_ij*, (21) sees ε = 0, (22) no disagreement, (24) ξ = 0, so (23) commands 0.
    let m = mission(PAPER_2D, "paper");
    let landmark = Ned::new(5.0, 5.0, 0.0);
    let place = |id: NodeId| {
        m.agents
            .iter()
            .find(|a| a.id == id)
            .map_or(landmark, |a| landmark + a.offset_m)
    };
    for params in &m.agents {
        let mut agent = FormationAgent::new(params.clone(), m.estimator);
        let ranges: Vec<RangeSample> = params
            .neighbors
            .iter()
            .map(|nb| RangeSample::measured(nb.id, (place(params.id) - place(nb.id)).norm()))
            .collect();
        for k in 0..100 {
            let t = 0.1 * k as f64;
            let leaders: Vec<AgentState> = params
                .neighbors
                .iter()
                .filter(|nb| !nb.id.is_landmark())
                .map(|nb| AgentState {
                    id: nb.id,
                    time_s: t,
                    position_m: Ned::zeros(),
                    velocity_m_s: Ned::zeros(),
                    q_hat_m: Some(Ned::zeros()),
                    q_std_m: None,
                })
                .collect();
            let out = agent
                .step(&AgentInput {
                    time_s: t,
                    displacement_m: Ned::zeros(),
                    ranges: &ranges,
                    neighbors: &leaders,
                })
                .unwrap();
            assert!(
                out.velocity_m_s.norm() < 1e-12,
                "agent {} k = {k}: {out:?}",
                params.id
            );
            assert!(out.xi_m.unwrap() < 1e-12);
            assert!(out.q_hat_m.unwrap().norm() < 1e-12);
        }
    }
}

/// `formation.align_neighbor_states`: with 300 ms of radio latency, carrying each late
/// neighbour state to the step's time keeps the paper's noise-free formation far tighter than
/// using the states as received (`cargo bench --bench radio`: 0.28 against 0.54 m).
#[test]
fn aligning_late_neighbour_states_is_what_keeps_a_late_radio_cheap() {
    let late = |align: bool| {
        let text = format!("{PAPER_2D}\n[formation]\nalign_neighbor_states = {align}\n");
        let m = mission(&text, "paper");
        let mut world = m.sim.clone().unwrap();
        world.message_delay_s = 0.3;
        let o = sim::run(&m, &world).unwrap();
        let agent_3 = o.metrics().into_iter().find(|a| a.id == NodeId(3)).unwrap();
        agent_3.rms_error_last_60s_m
    };
    let (aligned, received) = (late(true), late(false));
    println!("agent 3, 300 ms late: aligned {aligned:.3} m, as received {received:.3} m");
    assert!(
        aligned < 0.6 * received,
        "aligned {aligned} m, as received {received} m"
    );
}
