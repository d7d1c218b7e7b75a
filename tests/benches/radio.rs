//! What carrying a late neighbour state to the time it is used buys (issue #23, item 3): the
//! realistic 2-D formation mission with the robust law, and the paper's noise-free one with
//! its own law (in both, vehicle 3 has no landmark range and flies on its neighbours' states
//! alone), in the simulator over a grid of radio loss × latency, with
//! `formation.align_neighbor_states` on (the default) and off. Per cell, 20
//! seeds (`RANGEDOCK_BENCH_RUNS`): the worst agent's RMS error over the last 60 s and that of
//! agent 3, the one the radio feeds, as median / p90 over seeds. Prints a Markdown table;
//! asserts nothing.
//!
//! `cargo bench --bench radio` (about 3 min on two cores).

use rangedock::formation::NodeId;
use rangedock::formation::mission::FormationMission;
use rangedock::formation::sim;
use rangedock::sim::monte_carlo::{Spread, each_seed};

fn runs() -> usize {
    std::env::var("RANGEDOCK_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20)
}

fn mission(config: &str, align: bool) -> FormationMission {
    let path = format!("{}/config/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
        + &format!("\n[formation]\nalign_neighbor_states = {align}\n");
    FormationMission::from_toml_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// (worst agent's RMS, agent 3's RMS) over the seeds of one cell.
fn cell(m: &FormationMission, loss: f64, delay_s: f64) -> (Spread, Spread) {
    let Some(mut world) = m.sim.clone() else {
        panic!("the mission has no [sim]")
    };
    world.message_loss_probability = loss;
    world.message_delay_s = delay_s;
    world.message_jitter_s = 0.0;
    world.message_loss_burst_s = 0.0;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let per_seed = each_seed(runs(), threads, &|_| {}, |i| {
        let mut w = world.clone();
        w.world.seed = world.world.seed.wrapping_add(i as u64);
        let outcome = sim::run(m, &w).unwrap_or_else(|e| panic!("seed {i}: {e}"));
        let metrics = outcome.metrics();
        let worst = metrics
            .iter()
            .map(|a| a.rms_error_last_60s_m)
            .fold(0.0, f64::max);
        let fed = metrics
            .iter()
            .find(|a| a.id == NodeId(3))
            .map(|a| a.rms_error_last_60s_m);
        (worst, fed)
    });
    (
        Spread::of(per_seed.iter().map(|(w, _)| Some(*w))),
        Spread::of(per_seed.iter().map(|(_, f)| *f)),
    )
}

fn show(s: &Spread) -> String {
    let f = |x: Option<f64>| x.map_or("–".to_owned(), |v| format!("{v:.3}"));
    format!("{} / {}", f(s.median), f(s.p90))
}

fn main() {
    let grid = [
        (0.0, 0.0),
        (0.0, 0.1),
        (0.0, 0.3),
        (0.2, 0.0),
        (0.2, 0.2),
        (0.2, 0.3),
        (0.4, 0.3),
    ];
    println!(
        "{} seeds per cell; RMS error over the last 60 s (m), median / p90",
        runs()
    );
    println!();
    println!(
        "| mission (law) | loss | delay | worst agent, aligned | worst agent, as received | agent 3, aligned | agent 3, as received |"
    );
    println!("|---|---|---|---|---|---|---|");
    // The robust law on the realistic mission; the paper's law on its own noise-free mission
    // (under realistic noise it does not hold a formation at all, README's formation table).
    for (config, kind) in [
        ("realistic-formation-2d", "robust"),
        ("paper-formation-2d", "paper"),
    ] {
        let (aligned, received) = (mission(config, true), mission(config, false));
        for (loss, delay_s) in grid {
            let (wa, fa) = cell(&aligned, loss, delay_s);
            let (wr, fr) = cell(&received, loss, delay_s);
            println!(
                "| {config} ({kind}) | {:.0} % | {:.0} ms | {} | {} | {} | {} |",
                loss * 100.0,
                delay_s * 1000.0,
                show(&wa),
                show(&wr),
                show(&fa),
                show(&fr)
            );
        }
    }
}
