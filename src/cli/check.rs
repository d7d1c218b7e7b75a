//! `rangedock check`: validate a mission file and print the derived conditions (14), (15).

use std::path::Path;

use rangedock::docking::{RankFailureAction, Shaping, TriggerPolicy};
use rangedock::formation::summary::check_report;
use rangedock::geometry::Ned;
use rangedock::mission::Mission;
use rangedock::report::formation::FormationFile;

use super::mission_file::MissionFile;
use super::{Error, Outcome};

/// `rangedock check --config PATH [--set KEY=VALUE]…`.
pub fn check(path: &Path, overrides: &[String]) -> Result<Outcome, Error> {
    let file = MissionFile::read(path);
    if let Some(formation) = file.formation() {
        return check_formation(&formation, overrides);
    }
    let mission = file.docking(overrides)?;
    println!("mission OK: {}", path.display());
    print_law(&mission);
    print_excitation_and_triggers(&mission);
    print_sim(&mission);
    Ok(Outcome::Done)
}

/// `--set` is not implemented for formation missions: refuse it rather than ignore it.
pub fn refuse_formation_overrides(overrides: &[String]) -> Result<(), Error> {
    match overrides.first() {
        None => Ok(()),
        Some(first) => Err(Error::Invalid(format!(
            "--set {first}: overrides are not supported for formation missions; edit the file"
        ))),
    }
}

/// `rangedock check` on a formation mission.
fn check_formation(file: &FormationFile, overrides: &[String]) -> Result<Outcome, Error> {
    refuse_formation_overrides(overrides)?;
    let mission = file.mission().map_err(Error::invalid)?;
    println!("formation mission OK: {}", file.path.display());
    for line in check_report(&mission) {
        println!("{line}");
    }
    Ok(Outcome::Done)
}

fn fmt_vec(v: &Ned, n: usize) -> String {
    let parts: Vec<String> = v.as_slice()[..n]
        .iter()
        .map(|x| format!("{x:.4}"))
        .collect();
    format!("[{}]", parts.join(", "))
}

/// The law's dimension, gains and shaping, and conditions (14), (15).
fn print_law(mission: &Mission) {
    let p = &mission.docking;
    let g = &p.gains;
    let n = p.dimension.n();
    println!(
        "  n = {n}, T = {} s, U = {} m/s, x* = {} (‖x*‖ = {:.4} m), estimator {:?}",
        g.period_s,
        g.max_speed_m_s,
        fmt_vec(&p.offset_m, n),
        p.offset_m.norm(),
        mission.estimator
    );
    println!("  (14) γ(TU)² = {:.6} < 2", g.condition_14());
    println!(
        "  (15) C = {} < β = {} < 1/T = {}",
        g.c,
        g.beta,
        g.inverse_period()
    );
    let shaping = match p.shaping {
        Shaping::Identity => "f(x) = x".to_owned(),
        Shaping::Tanh { scale_m } => format!("f(x) = {scale_m}·tanh(x/{scale_m})"),
    };
    println!("  Assumption III.1: {shaping}");
}

/// The excitation (9) and the triggers (12).
fn print_excitation_and_triggers(mission: &Mission) {
    let p = &mission.docking;
    let g = &p.gains;
    let n = p.dimension.n();
    let a = p.excitation.period_steps;
    println!(
        "  (9) a = {a}: Π rotates by 360°/{a}, τ₀ = a/2 = {} steps = {:.3} s, ρ₀ = {:?}{}",
        a / 2,
        f64::from(a / 2) * g.period_s,
        p.excitation.rho0,
        if n == 3 {
            format!(", b₁ = {}, b₂ = {}", p.excitation.b1, p.excitation.b2)
        } else {
            String::new()
        }
    );
    let policy = match p.triggers.policy {
        TriggerPolicy::Initial => "initial (k = 0 … n̄−1)".to_owned(),
        TriggerPolicy::Spaced { spacing_steps } => format!("spaced every {spacing_steps} steps"),
    };
    let action = match p.triggers.on_rank_failure {
        RankFailureAction::Report => "report".to_owned(),
        RankFailureAction::Retrigger { max_retriggers } => {
            format!("retrigger (≤ {max_retriggers})")
        }
    };
    println!(
        "  (12) n̄ = {} ≥ n = {n}, policy {policy}, Assumption III.4 check: conditioning ≥ {} else {action}",
        p.triggers.count, p.triggers.min_conditioning
    );
}

/// The simulated world, when the mission has one.
fn print_sim(mission: &Mission) {
    let Some(world) = &mission.sim else {
        return;
    };
    let p = &mission.docking;
    let n = p.dimension.n();
    let target = world.landmark_m + p.offset_m;
    let distance = (world.start_m - target).norm();
    println!(
        "  sim: p* = {}, p₀ = {}, p* + x* = {}, lower bound ‖p₀ − (p*+x*)‖/U = {:.3} s, {} s simulated",
        fmt_vec(&world.landmark_m, n),
        fmt_vec(&world.start_m, n),
        fmt_vec(&target, n),
        distance / p.gains.max_speed_m_s,
        world.duration_s
    );
}
