//! Closed-loop scenarios on the paper's plant (1) with the Sec. V parameters.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use rangedock::docking::robust::AcquisitionWeave;
use rangedock::mission::Mission;
use rangedock::sim;

/// A shipped mission from `config/`.
fn shipped(file: &str) -> Mission {
    let path = format!("{}/config/{file}", env!("CARGO_MANIFEST_DIR"));
    Mission::load(std::path::Path::new(&path)).unwrap()
}

fn paper(dimension: u8) -> Mission {
    shipped(&format!("paper-{dimension}d.toml"))
}

#[test]
fn paper_2d_docks_noise_free_within_600_s() {
    // WHEN the 2-D paper mission runs noise-free for its 600 s
    let mission = paper(2);
    let world = mission.sim.unwrap();
    let outcome = sim::run(&mission, &world).unwrap();
    // THEN the vehicle ends within 0.1 m of p* + x* and stays there, the law never exceeds U
    assert_eq!(outcome.trajectory.len(), 6000);
    let settle = outcome.settle_time_s(0.1).expect("settles within 0.1 m");
    assert!(settle < 600.0);
    assert!(outcome.final_error_m() < 0.1, "{}", outcome.final_error_m());
    assert!(outcome.max_commanded_speed_m_s() <= 0.75 + 1e-12);
    // and it is slower than a vehicle that knew the target (the lower bound ~18 s)
    assert!(settle > outcome.lower_bound_s());
}

#[test]
fn paper_3d_docks_noise_free() {
    // The 3-D law is slow (~2000 s to settle within 0.1 m), so run 3000 s.
    let mission = paper(3);
    let mut world = mission.sim.unwrap();
    world.duration_s = 3000.0;
    let outcome = sim::run(&mission, &world).unwrap();
    let error_at = |t: f64| {
        let k = (t / outcome.period_s) as usize;
        outcome.trajectory[k].docking_error_m
    };
    assert!(error_at(0.0) > 15.0);
    assert!(error_at(600.0) < 1.0, "{}", error_at(600.0));
    assert!(outcome.final_error_m() < 0.1, "{}", outcome.final_error_m());
    assert!(outcome.settle_time_s(0.1).is_some());
    assert!(outcome.max_commanded_speed_m_s() <= 0.75 + 1e-12);
}

#[test]
fn estimate_converges_to_the_true_relative_position() {
    // q̂_k → q_k: the estimator (8) learns p_k − (p* + x*) from ranges and displacements alone.
    let mission = paper(2);
    let world = mission.sim.unwrap();
    let outcome = sim::run(&mission, &world).unwrap();
    let last = outcome.trajectory.last().unwrap();
    let q = last.position_m - outcome.target_m;
    assert!((last.output.unwrap().q_hat_m - q).norm() < 0.1);
    // and early on it was far off (q̂₀ = 0 while ‖q₀‖ ≈ 13.7 m)
    let first = &outcome.trajectory[0];
    assert!((first.output.unwrap().q_hat_m - (first.position_m - outcome.target_m)).norm() > 10.0);
}

#[test]
fn triggers_are_taken_and_pass_the_rank_check() {
    let mission = paper(3);
    let world = mission.sim.unwrap();
    let outcome = sim::run(&mission, &world).unwrap();
    let last = outcome.trajectory.last().unwrap().output.unwrap().triggers;
    assert_eq!(last.taken, 3);
    assert_eq!(last.is_rank_ok, Some(true));
    let taken_at: Vec<u64> = outcome
        .trajectory
        .iter()
        .filter_map(|p| p.output)
        .filter(|o| o.triggers.triggered_now)
        .map(|o| o.step)
        .collect();
    assert_eq!(taken_at, vec![0, 9, 18]);
}

#[test]
fn noisy_sec_v_case_ends_in_a_neighbourhood_of_the_target() {
    // Sec. V: zero-mean Gaussian noise of variance 1e-4 on range and odometry. The paper reports
    // convergence "to a small neighbourhood"; with this law that is measured at 0.2–1.3 m after
    // 600 s (seeds 1–5), against 13.7 m at the start.
    let mission = paper(2);
    let mut world = mission.sim.unwrap();
    world.range_noise_std_m = 0.01;
    world.odometry_noise_std_m = 0.01;
    for seed in 1..=3 {
        world.seed = seed;
        let outcome = sim::run(&mission, &world).unwrap();
        assert!(
            outcome.final_error_m() < 1.5,
            "seed {seed}: {}",
            outcome.final_error_m()
        );
    }
}

#[test]
fn same_seed_reproduces_the_run_and_another_seed_does_not() {
    let mission = paper(2);
    let mut world = mission.sim.unwrap();
    world.range_noise_std_m = 0.01;
    world.duration_s = 60.0;
    let a = sim::run(&mission, &world).unwrap();
    let b = sim::run(&mission, &world).unwrap();
    assert_eq!(a, b);
    world.seed += 1;
    let c = sim::run(&mission, &world).unwrap();
    assert_ne!(a.trajectory, c.trajectory);
}

#[test]
fn settle_time_is_measured_to_the_end_of_the_run() {
    let mission = paper(2);
    let mut world = mission.sim.unwrap();
    world.duration_s = 10.0;
    let outcome = sim::run(&mission, &world).unwrap();
    // 10 s is less than the 18 s lower bound: cannot have settled.
    assert_eq!(outcome.settle_time_s(0.1), None);
    // Every point is below a threshold larger than the initial error: settled from t = 0.
    assert_eq!(outcome.settle_time_s(100.0), Some(0.0));
}

/// The estimator's options of realistic-3d-px4 that these scenarios switch.
#[derive(Clone, Copy)]
struct Px4Options {
    height_std_m: f64,
    acquisition_weave: AcquisitionWeave,
    acquisition_advance: f64,
}

const OPTIONS_OFF: Px4Options = Px4Options {
    height_std_m: 0.0,
    acquisition_weave: AcquisitionWeave::FirstQuarterTurn,
    acquisition_advance: 0.0,
};

/// Medians over seeds 1…9 (120 s each) of realistic-3d-px4's time to the first estimate and to
/// docked (the service's rule, ξ < 0.15 m for 3 s), in s (infinite when never), with `plant`,
/// `height_error` and the estimator's options replaced.
fn px4_3d_medians_s(
    plant: Option<rangedock::plant::PlantParams>,
    height_error: Option<rangedock::plant::HeightErrorParams>,
    options: Px4Options,
) -> (f64, f64) {
    let mut mission = shipped("realistic-3d-px4.toml");
    if let rangedock::docking::EstimatorParams::Robust(robust) = &mut mission.estimator {
        robust.height_std_m = options.height_std_m;
        robust.acquisition_weave = options.acquisition_weave;
        robust.acquisition_advance = options.acquisition_advance;
    }
    let mut world = mission.sim.unwrap();
    world.plant = plant.unwrap_or(world.plant);
    world.height_error = height_error.unwrap_or(world.height_error);
    world.duration_s = 120.0;
    let (mut firsts, mut dockeds): (Vec<f64>, Vec<f64>) = (1..=9)
        .map(|seed| {
            let world = rangedock::mission::SimWorld { seed, ..world };
            let outcome = sim::run(&mission, &world).unwrap();
            (
                outcome.first_estimate_s().unwrap_or(f64::INFINITY),
                outcome.docked_s(0.15, 3.0).unwrap_or(f64::INFINITY),
            )
        })
        .unzip();
    firsts.sort_by(f64::total_cmp);
    dockeds.sort_by(f64::total_cmp);
    (firsts[firsts.len() / 2], dockeds[dockeds.len() / 2])
}

#[test]
fn px4_height_error_delays_the_first_3d_estimate_and_height_std_brings_it_forward() {
    // WHEN realistic-3d-px4 is flown on the symmetric multicopter with a clean height, on the
    // px4-multicopter preset, and on the preset with the estimator told of its height error
    // and weaving on every turn
    let (clean, _) = px4_3d_medians_s(
        Some(rangedock::plant::PlantParams::default_multicopter()),
        Some(rangedock::plant::HeightErrorParams::default()),
        OPTIONS_OFF,
    );
    let (px4, _) = px4_3d_medians_s(None, None, OPTIONS_OFF);
    let told = Px4Options {
        height_std_m: 0.5,
        acquisition_weave: AcquisitionWeave::EveryTurn,
        ..OPTIONS_OFF
    };
    let (told, _) = px4_3d_medians_s(None, None, told);
    // THEN the preset's height error delays the first estimate, and modelling it brings it
    // forward
    assert!(px4 > 1.3 * clean, "px4 {px4} s, clean {clean} s");
    assert!(told < 0.7 * px4, "told {told} s, px4 {px4} s");
}

#[test]
fn an_advancing_acquisition_docks_the_3d_px4_mission_sooner() {
    // WHEN realistic-3d-px4 is flown with the height options, its acquisition helix closed or
    // advancing toward x* at half the speed bound (as shipped)
    let closed = Px4Options {
        height_std_m: 0.5,
        acquisition_weave: AcquisitionWeave::EveryTurn,
        acquisition_advance: 0.0,
    };
    let advancing = Px4Options {
        acquisition_advance: 0.5,
        ..closed
    };
    let (_, closed_s) = px4_3d_medians_s(None, None, closed);
    let (_, advancing_s) = px4_3d_medians_s(None, None, advancing);
    // THEN it docks sooner by seconds (the simulator's 60 seeds: 34.9 → 28.9 s median)
    assert!(
        advancing_s < closed_s - 3.0,
        "advancing {advancing_s} s, closed {closed_s} s"
    );
}

/// realistic-2d-px4 over seeds 1…20 (120 s each) with the estimator's `height_std_m` replaced:
/// the worst RMS docking error over the last 60 s (m, infinite when a run ends beyond 0.5 m or
/// never docks) and the number of runs that docked by the service's rule.
fn px4_2d_worst_rms_m(height_std_m: f64) -> (f64, usize) {
    let mut mission = shipped("realistic-2d-px4.toml");
    if let rangedock::docking::EstimatorParams::Robust(robust) = &mut mission.estimator {
        robust.height_std_m = height_std_m;
    }
    let mut world = mission.sim.unwrap();
    world.duration_s = 120.0;
    (1..=20).fold((0.0_f64, 0), |(worst, docked), seed| {
        let world = rangedock::mission::SimWorld { seed, ..world };
        let outcome = sim::run(&mission, &world).unwrap();
        let rms = if outcome.final_error_m() < 0.5 {
            outcome.rms_error_last_s(60.0)
        } else {
            f64::INFINITY
        };
        (
            worst.max(rms),
            docked + usize::from(outcome.docked_s(0.15, 3.0).is_some()),
        )
    })
}

#[test]
fn in_2d_on_px4_the_projected_height_error_is_weighed_and_every_run_docks() {
    // GIVEN realistic-2d-px4: the vehicle 2.5 m above the landmark, its ranges made horizontal
    // with a height estimate that wanders by 0.5 m (about 0.19 m in each horizontal range)
    let world = shipped("realistic-2d-px4.toml").sim.unwrap();
    assert_eq!(world.altitude_m, 2.5);
    // WHEN the estimator weighs each range by the projection's height sensitivity (as
    // shipped, height_std_m = 0.5) or takes every range as the range noise alone
    let (weighed_m, weighed_docked) = px4_2d_worst_rms_m(0.5);
    let (unweighed_m, _) = px4_2d_worst_rms_m(0.0);
    // THEN weighed, all 20 dock and none ends far off (the simulator's 60 seeds: worst RMS
    // 0.54 m against 1.13 m)
    assert_eq!(weighed_docked, 20);
    assert!(weighed_m < 0.7, "weighed: worst RMS {weighed_m} m");
    assert!(
        unweighed_m > 1.5 * weighed_m,
        "unweighed {unweighed_m} m, weighed {weighed_m} m"
    );
}

#[test]
fn a_2d_vehicle_above_the_landmark_ranges_slant_and_the_law_gets_them_made_horizontal() {
    let mission = shipped("realistic-2d-px4.toml");
    let exact = rangedock::mission::SimWorld {
        range_noise_std_m: 0.0,
        outlier_probability: 0.0,
        duration_s: 60.0,
        ..mission.sim.unwrap()
    };
    // Deviation of each range the law got from the true horizontal distance (m).
    let deviations = |world: &rangedock::mission::SimWorld| -> Vec<f64> {
        sim::run(&mission, world)
            .unwrap()
            .trajectory
            .iter()
            .filter(|p| p.measured_range_m.is_finite())
            .map(|p| p.measured_range_m - (p.position_m - world.landmark_m).norm())
            .collect()
    };
    let rms = |v: &[f64]| (v.iter().map(|d| d * d).sum::<f64>() / v.len() as f64).sqrt();
    // WHEN the height estimate is exact, the projection is: the horizontal distance itself
    let clean = rangedock::mission::SimWorld {
        height_error: rangedock::plant::HeightErrorParams::default(),
        ..exact
    };
    assert!(
        rms(&deviations(&clean)) < 1e-9,
        "{}",
        rms(&deviations(&clean))
    );
    // WHEN it wanders as PX4's does (0.5 m), the horizontal ranges are off by decimetres:
    // about Δz/d_h (0.2–0.5 on this flight) times the height error
    let wandering = rms(&deviations(&exact));
    assert!((0.05..0.4).contains(&wandering), "{wandering}");
    // WHEN the vehicle flies at the landmark's height there is nothing to project
    let level = rangedock::mission::SimWorld {
        altitude_m: 0.0,
        ..exact
    };
    assert!(rms(&deviations(&level)) < 1e-9);
}
