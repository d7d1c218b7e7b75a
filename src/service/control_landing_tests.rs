//! The controller's landing on the estimate (`on_docked = "land"`, `landing = "precision"`):
//! what it asks the autopilot at start, LANDING_TARGET and the hand-over where the autopilot
//! lands precisely, its own descent where it does not — through `tick` only.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use super::control::*;
use super::control_tests::{Bench, PX4_OFFBOARD, commands, logged, mission, setpoints};
use crate::autopilot::translate::{AckResult, AutopilotKind, FlightMode, VehicleEvent};
use crate::vocabulary::vehicle::{LandingTarget, LandingTargetFrame};

const PX4_PRECLAND: u32 = (4 << 16) | (9 << 24);
const APM_GUIDED: u32 = 4;
const APM_LAND: u32 = 9;

/// Docked at the first step (a threshold no estimate misses), landing precisely.
fn landing_bench(kind: AutopilotKind) -> Bench {
    let service = "engage = \"pilot\"\ndocked_threshold_m = 1000.0\ndocked_hold_s = 0.05\n\
                   on_docked = \"land\"";
    Bench::new(kind, &mission(2, service))
}

fn param_reads(out: &TickOutput) -> Vec<String> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::AutopilotParamRead { name, .. } => Some(name.clone()),
            _ => None,
        })
        .collect()
}

fn landing_targets(out: &TickOutput) -> Vec<LandingTarget> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::LandingTarget(t) => Some(*t),
            _ => None,
        })
        .collect()
}

fn answer(b: &mut Bench, name: &str, value: f32) {
    b.event(VehicleEvent::AutopilotParam {
        system_id: 1,
        name: name.to_owned(),
        value,
    });
}

/// Until docked: the parameters asked and answered on the way (`answers`), the flight mode
/// `flying` throughout.
fn fly_to_docked(b: &mut Bench, flying: u32, answers: &[(&str, f32)]) -> Vec<String> {
    let out = b.healthy(flying, true);
    let asked = param_reads(&out);
    for (name, value) in answers {
        answer(b, name, *value);
    }
    b.healthy_until(flying, true, Phase::Docking, 20);
    b.healthy(flying, true);
    b.healthy_until(flying, true, Phase::Docked, 3);
    asked
}

#[test]
fn px4_with_precision_landing_gets_the_target_and_lands_in_precision_land() {
    let mut b = landing_bench(AutopilotKind::Px4);
    let asked = fly_to_docked(&mut b, PX4_OFFBOARD, &[("PLD_BTOUT", 5.0)]);
    assert_eq!(asked, vec!["PLD_BTOUT".to_owned()]);
    // Docked: the landing begins, the target streams from its first period.
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(b.control.phase(), Phase::Landing);
    assert!(logged(&out, "streaming LANDING_TARGET"), "{:?}", out.logs);
    let targets = landing_targets(&out);
    assert_eq!(targets.len(), 1);
    assert_eq!(targets[0].frame, LandingTargetFrame::LocalNed);
    // At the estimated docking point: the step's position − q̂, on the ground (z = 0).
    let q_hat = out.record.q_hat_m.unwrap();
    let p = out.record.p_m.unwrap();
    assert!((targets[0].position_m[0] - (p[0] - q_hat[0])).abs() < 1e-9);
    assert!((targets[0].position_m[1] - (p[1] - q_hat[1])).abs() < 1e-9);
    assert_eq!(targets[0].position_m[2], 0.0);
    // For the lead time the vehicle is held on it, then Precision Land is asked for.
    let mut asked_at = None;
    for _ in 0..40 {
        let t = b.t;
        let out = b.healthy(PX4_OFFBOARD, true);
        assert_eq!(landing_targets(&out).len(), 1, "a target every period");
        if commands(&out)
            == vec![VehicleCommand::SetMode {
                mode: FlightMode::PrecisionLand,
                armed: true,
            }]
        {
            asked_at = Some(t);
            break;
        }
        assert_eq!(setpoints(&out).len(), 1);
    }
    assert!(asked_at.is_some(), "Precision Land never asked for");
    b.ack(176, AckResult::Accepted);
    // In Precision Land: targets only, no setpoints, no commands.
    for _ in 0..10 {
        let out = b.healthy(PX4_PRECLAND, true);
        assert_eq!(landing_targets(&out).len(), 1);
        assert!(setpoints(&out).is_empty() && commands(&out).is_empty());
        assert_eq!(b.control.phase(), Phase::Landing);
    }
    // Touchdown: the vehicle disarms, the mission has finished.
    let out = b.healthy(PX4_PRECLAND, false);
    assert_eq!(out.exit, Some(ExitReason::Finished));
}

#[test]
fn ardupilot_with_plnd_enabled_gets_the_target_relative_to_it_and_lands_in_land() {
    let mut b = landing_bench(AutopilotKind::ArduPilot);
    let asked = fly_to_docked(
        &mut b,
        APM_GUIDED,
        &[("PLND_ENABLED", 1.0), ("PLND_TYPE", 1.0)],
    );
    assert_eq!(
        asked,
        vec!["PLND_ENABLED".to_owned(), "PLND_TYPE".to_owned()]
    );
    let out = b.healthy(APM_GUIDED, true);
    let target = landing_targets(&out)[0];
    assert_eq!(target.frame, LandingTargetFrame::LocalFrd);
    // Relative to the vehicle (heading north): the estimate's offset, and its height below.
    let q_hat = out.record.q_hat_m.unwrap();
    assert!((target.position_m[0] + q_hat[0]).abs() < 1e-9);
    assert!((target.position_m[1] + q_hat[1]).abs() < 1e-9);
    assert!((target.position_m[2] - 2.5).abs() < 1e-9);
    let norm = target.position_m.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((target.distance_m - norm).abs() < 1e-9);
    let mut landed = false;
    for _ in 0..40 {
        let out = b.healthy(APM_GUIDED, true);
        if commands(&out) == vec![VehicleCommand::Land] {
            landed = true;
            break;
        }
    }
    assert!(landed, "LAND never commanded");
    b.ack(21, AckResult::Accepted);
    let out = b.healthy(APM_LAND, true);
    assert_eq!(landing_targets(&out).len(), 1);
    assert!(setpoints(&out).is_empty());
}

#[test]
fn without_precision_landing_rangedock_descends_on_its_estimate_then_lands() {
    let mut b = landing_bench(AutopilotKind::ArduPilot);
    b.healthy(APM_GUIDED, true);
    answer(&mut b, "PLND_ENABLED", 0.0);
    answer(&mut b, "PLND_TYPE", 0.0);
    let out = b.healthy(APM_GUIDED, true);
    assert!(
        logged(
            &out,
            "precision landing: the autopilot has none (PLND_ENABLED = 0"
        ),
        "{:?}",
        out.logs
    );
    b.healthy_until(APM_GUIDED, true, Phase::Docked, 30);
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(b.control.phase(), Phase::Landing);
    assert!(landing_targets(&out).is_empty());
    // Down at the descent speed (0.3 m/s), towards the estimate.
    let sent = setpoints(&out)[0];
    assert!((sent[2] - 0.3).abs() < 1e-9, "{sent:?}");
    // Below the hand-over height: LAND.
    b.position[2] = -0.45;
    b.healthy(APM_GUIDED, true);
    assert_eq!(b.control.phase(), Phase::Finishing);
    let out = b.healthy(APM_GUIDED, true);
    assert_eq!(commands(&out), vec![VehicleCommand::Land]);
}

#[test]
fn an_autopilot_that_does_not_answer_has_no_precision_landing() {
    let mut b = landing_bench(AutopilotKind::Px4);
    let mut reads = 0;
    let mut told = false;
    for _ in 0..80 {
        let out = b.healthy(PX4_OFFBOARD, true);
        reads += param_reads(&out).len();
        told |= logged(
            &out,
            "PX4 without precision landing (no PLD_BTOUT parameter)",
        );
    }
    assert_eq!(reads, 3, "asked three times");
    assert!(told);
}

#[test]
fn a_refused_precision_land_leaves_the_descent_to_rangedock() {
    let mut b = landing_bench(AutopilotKind::Px4);
    fly_to_docked(&mut b, PX4_OFFBOARD, &[("PLD_BTOUT", 5.0)]);
    let mut asked = false;
    for _ in 0..40 {
        let out = b.healthy(PX4_OFFBOARD, true);
        if !commands(&out).is_empty() {
            asked = true;
            break;
        }
    }
    assert!(asked);
    b.ack(176, AckResult::Denied);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert!(
        logged(&out, "refused its precision landing"),
        "{:?}",
        out.logs
    );
    let out = b.healthy(PX4_OFFBOARD, true);
    assert!((setpoints(&out)[0][2] - 0.3).abs() < 1e-9);
    assert!(landing_targets(&out).is_empty());
}

#[test]
fn plain_landing_asks_nothing_and_lands_where_it_docked() {
    let service = "engage = \"pilot\"\ndocked_threshold_m = 1000.0\ndocked_hold_s = 0.05\n\
                   on_docked = \"land\"\nlanding = \"plain\"";
    let mut b = Bench::new(AutopilotKind::Px4, &mission(2, service));
    for _ in 0..30 {
        let out = b.healthy(PX4_OFFBOARD, true);
        assert!(param_reads(&out).is_empty());
        assert!(landing_targets(&out).is_empty());
        assert_ne!(b.control.phase(), Phase::Landing);
    }
}

/// Defect (fault matrix, PX4 estimator reset during the landing): rangedock takes the reset's
/// jump out of its own positions, so the target it sent was off by the jump in the autopilot's
/// frame, and PX4 landed 1 m from the docking point.
#[test]
fn the_target_is_sent_in_the_autopilots_frame_after_an_estimator_reset() {
    let mut b = landing_bench(AutopilotKind::Px4);
    fly_to_docked(&mut b, PX4_OFFBOARD, &[("PLD_BTOUT", 5.0)]);
    let before = landing_targets(&b.healthy(PX4_OFFBOARD, true))[0].position_m;
    // The autopilot's local position jumps 1 m north at rest (a reset, not motion).
    b.position[0] += 1.0;
    b.last_reported = None;
    let out = b.healthy(PX4_OFFBOARD, true);
    assert!(logged(&out, "estimator reset"), "{:?}", out.logs);
    let after = landing_targets(&out)[0].position_m;
    assert!(
        (after[0] - before[0] - 1.0).abs() < 0.02,
        "{before:?} → {after:?}"
    );
    assert!(
        (after[1] - before[1]).abs() < 0.02,
        "{before:?} → {after:?}"
    );
}
