//! Benchmark of the docking core and the offline simulator. Prints numbers; asserts nothing.
//!
//! `cargo bench --bench core`. Each figure is the median of several timed batches.

use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

use rangedock::docking::{Docking, DockingLaw, EstimatorParams, RobustParams, StepInput};
use rangedock::geometry::Ned;
use rangedock::mission::Mission;
use rangedock::sim;

fn load(name: &str) -> Mission {
    let path = format!("{}/config/{name}", env!("CARGO_MANIFEST_DIR"));
    match Mission::load(Path::new(&path)) {
        Ok(m) => m,
        Err(e) => panic!("{path}: {e}"),
    }
}

fn median(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples[samples.len() / 2]
}

/// ns per `DockingLaw::step`, stepping the core on the paper plant's own trajectory (so the
/// branches taken are the real ones), with the plant update excluded from the timing as far as a
/// shared loop allows.
fn ns_per_core_step(mission: &Mission) -> f64 {
    let world = mission.sim.unwrap_or_else(|| panic!("config has no [sim]"));
    let steps = 200_000u64;
    let batches = 7;
    let mut samples = Vec::new();
    for _ in 0..batches {
        let mut law = DockingLaw::new(mission.docking);
        let mut position = world.start_m;
        let mut displacement = Ned::zeros();
        let start = Instant::now();
        for _ in 0..steps {
            let range_m = (position - world.landmark_m).norm();
            let out = law.step(black_box(StepInput::fresh(range_m, displacement)));
            let velocity = match out {
                Ok(o) => o.velocity_m_s,
                Err(e) => panic!("{e}"),
            };
            displacement = velocity * mission.docking.gains.period_s;
            position += displacement;
        }
        black_box(position);
        samples.push(start.elapsed().as_nanos() as f64 / steps as f64);
    }
    median(samples)
}

/// Simulated steps per second of `sim::run` (core + plant + noise + trajectory recording).
fn simulated_steps_per_s(mission: &Mission, noisy: bool) -> (f64, f64) {
    let mut world = mission.sim.unwrap_or_else(|| panic!("config has no [sim]"));
    if noisy {
        world.range_noise_std_m = 0.01;
        world.odometry_noise_std_m = 0.01;
    }
    let mut rates = Vec::new();
    let mut walls = Vec::new();
    for _ in 0..7 {
        let start = Instant::now();
        let outcome = match sim::run(mission, black_box(&world)) {
            Ok(o) => o,
            Err(e) => panic!("{e}"),
        };
        let wall = start.elapsed().as_secs_f64();
        rates.push(outcome.trajectory.len() as f64 / wall);
        walls.push(wall);
    }
    (median(rates), median(walls))
}

/// ns per step of the robust estimator (EKF + controller), on the same closed loop. The
/// acquisition phase (a batch fit per range) is the first second or two of a run; the figure is
/// dominated by tracking, as a flight is.
fn ns_per_robust_step(mission: &Mission) -> f64 {
    let world = mission.sim.unwrap_or_else(|| panic!("config has no [sim]"));
    let steps = 100_000u64;
    let mut samples = Vec::new();
    for _ in 0..5 {
        let mut law = Docking::new(
            mission.docking,
            EstimatorParams::Robust(RobustParams::default()),
        );
        let mut position = world.start_m;
        let mut displacement = Ned::zeros();
        let start = Instant::now();
        for _ in 0..steps {
            let range_m = (position - world.landmark_m).norm();
            let velocity = match law.step(black_box(StepInput::fresh(range_m, displacement))) {
                Ok(o) => o.velocity_m_s,
                Err(e) => panic!("{e}"),
            };
            displacement = velocity * mission.docking.gains.period_s;
            position += displacement;
        }
        black_box(position);
        samples.push(start.elapsed().as_nanos() as f64 / steps as f64);
    }
    median(samples)
}

fn main() {
    // `cargo bench` passes --bench; nothing to parse.
    for (label, name) in [("2-D", "paper-2d.toml"), ("3-D", "paper-3d.toml")] {
        let mission = load(name);
        let ns = ns_per_core_step(&mission);
        let (rate, wall) = simulated_steps_per_s(&mission, false);
        let (noisy_rate, _) = simulated_steps_per_s(&mission, true);
        println!(
            "{label}: robust estimator step {:.1} ns",
            ns_per_robust_step(&mission)
        );
        println!(
            "{label}: core step {ns:.1} ns; simulate {rate:.3e} steps/s noise-free ({:.2} ms for 600 s simulated), {noisy_rate:.3e} steps/s with Sec. V noise",
            wall * 1e3
        );
    }
}
