//! The controller and the ground station: start/abort/pause commands and their acks, who is
//! obeyed, the parameter protocol, the telemetry rate — through `tick` only.

#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly by design

use super::control::*;
use super::control_tests::{
    Bench, PX4_OFFBOARD, PX4_POSCTL, commands, logged, mission, mission_toml, offboard_request,
    setpoints,
};
use crate::autopilot::translate::{AckResult, AutopilotKind, GcsRequest, VehicleEvent};
use crate::mission::params::ParamSource;
use crate::mission::{Mission, params};

/// A ground station's system and component (QGroundControl's defaults).
const GCS: (u8, u8) = (255, 190);

fn bench(service: &str) -> Bench {
    let text = mission_toml(2, service);
    let m = Mission::from_toml_str(&text).unwrap();
    let mut b = Bench::new(AutopilotKind::Px4, &m);
    let source = ParamSource {
        mission_toml: text,
        overrides: Vec::new(),
        overlay: Vec::new(),
    };
    b.control = MissionControl::new(&m).with_parameters(source, &m);
    b
}

/// Queues a request from `from` to rangedock (system 1, component 191).
fn request_from(b: &mut Bench, from: (u8, u8), target_component: u8, request: GcsRequest) {
    b.events.push(TimedEvent {
        at_s: b.t,
        component_id: from.1,
        event: VehicleEvent::Gcs {
            system_id: from.0,
            target_system: 1,
            target_component,
            request,
        },
    });
}

fn command(b: &mut Bench, command: u16, param1: f32) {
    request_from(b, GCS, 191, GcsRequest::Command { command, param1 });
}

/// Queues a PARAM_SET of `name` to rangedock from the ground station.
fn set_param(b: &mut Bench, name: &str, value: f32) {
    let request = GcsRequest::ParamSet {
        name: name.to_owned(),
        value,
    };
    request_from(b, GCS, 191, request);
}

/// The COMMAND_ACKs of a period: (to, command, result).
fn acks(out: &TickOutput) -> Vec<((u8, u8), u16, AckResult)> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::CommandAck {
                target_system,
                target_component,
                command,
                result,
            } => Some(((*target_system, *target_component), *command, *result)),
            _ => None,
        })
        .collect()
}

fn param_values(out: &TickOutput) -> Vec<(String, f32, u16, u16)> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::ParamValue {
                name,
                value,
                index,
                count,
            } => Some((name.clone(), *value, *index, *count)),
            _ => None,
        })
        .collect()
}

fn status_texts(out: &TickOutput) -> Vec<String> {
    out.sends
        .iter()
        .filter_map(|s| match s {
            Outgoing::StatusText { text, .. } => Some(text.clone()),
            _ => None,
        })
        .collect()
}

/// Armed in POSCTL at 2.5 m, ranges fresh: ready and airborne (settled for the hold time).
fn ready_and_airborne(b: &mut Bench) {
    b.healthy_until(PX4_POSCTL, true, Phase::Ready, 20);
    for _ in 0..15 {
        b.healthy(PX4_POSCTL, true);
    }
}

/// engage = "gcs", started from the ground station and docking under OFFBOARD.
fn docking_after_start(service: &str) -> Bench {
    let mut b = bench(&format!("engage = \"gcs\"\n{service}"));
    ready_and_airborne(&mut b);
    command(&mut b, CMD_START, 0.0);
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_START, AckResult::Accepted)]);
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
    b
}

/// The fastest horizontal setpoint over `periods` healthy periods under OFFBOARD (m/s).
fn fastest_over(b: &mut Bench, periods: usize) -> f64 {
    let mut fastest: f64 = 0.0;
    for _ in 0..periods {
        for v in setpoints(&b.healthy(PX4_OFFBOARD, true)) {
            fastest = fastest.max(v[0].hypot(v[1]));
        }
    }
    fastest
}

#[test]
fn gcs_engage_waits_for_the_start_and_refuses_it_until_armed_and_airborne() {
    let mut b = bench("engage = \"gcs\"");
    b.healthy_until(PX4_POSCTL, false, Phase::Ready, 20);
    command(&mut b, CMD_START, 0.0);
    let out = b.healthy(PX4_POSCTL, false);
    assert_eq!(
        acks(&out),
        vec![(GCS, CMD_START, AckResult::TemporarilyRejected)]
    );
    assert!(
        status_texts(&out).iter().any(|t| t.contains("not armed")),
        "{out:?}"
    );
    // A pilot's OFFBOARD is not a start with engage = "gcs": nothing is taken.
    for _ in 0..30 {
        b.healthy(PX4_OFFBOARD, true);
    }
    assert_eq!(b.control.phase(), Phase::Ready);
    // Armed and airborne in POSCTL: the start is accepted and rangedock asks for OFFBOARD.
    ready_and_airborne(&mut b);
    command(&mut b, CMD_START, 0.0);
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_START, AckResult::Accepted)]);
    let mut asked = commands(&out);
    for _ in 0..3 {
        asked.extend(commands(&b.healthy(PX4_POSCTL, true)));
    }
    assert_eq!(asked.first().copied(), offboard_request().first().copied());
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 20);
}

#[test]
fn start_is_denied_in_the_other_engage_modes_but_abort_always_works() {
    let mut b = bench("engage = \"pilot\"");
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 40);
    command(&mut b, CMD_START, 0.0);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_START, AckResult::Denied)]);
    assert!(
        status_texts(&out)
            .iter()
            .any(|t| t.contains("engage is \"pilot\""))
    );
    command(&mut b, CMD_ABORT, 0.0);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_ABORT, AckResult::Accepted)]);
    assert_eq!(b.control.phase(), Phase::Finishing);
    // on_abort = "hold" is asked for in the very period of the ACK.
    let hold = VehicleCommand::SetMode {
        mode: FlightMode::Hold,
        armed: true,
    };
    assert!(commands(&out).contains(&hold), "{:?}", commands(&out));
}

#[test]
fn abort_before_the_vehicle_is_taken_ends_without_commanding_it() {
    let mut b = bench("engage = \"gcs\"");
    ready_and_airborne(&mut b);
    command(&mut b, CMD_ABORT, 0.0);
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_ABORT, AckResult::Accepted)]);
    assert_eq!(out.exit, Some(ExitReason::Aborted(AbortReason::Operator)));
    assert!(commands(&out).is_empty(), "{:?}", commands(&out));
}

#[test]
fn pause_holds_still_without_stepping_the_law_and_continue_resumes() {
    let mut b = docking_after_start("");
    command(&mut b, CMD_PAUSE, 0.0);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_PAUSE, AckResult::Accepted)]);
    for _ in 0..10 {
        let out = b.healthy(PX4_OFFBOARD, true);
        assert_eq!(b.control.phase(), Phase::Paused);
        assert_eq!(out.record.k, None, "the law was stepped while paused");
        assert!(setpoints(&out).iter().all(|v| v[0] == 0.0 && v[1] == 0.0));
    }
    command(&mut b, CMD_PAUSE, 1.0);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_PAUSE, AckResult::Accepted)]);
    assert_eq!(b.control.phase(), Phase::Docking);
    assert!(out.record.k.is_some());
}

#[test]
fn pause_outside_docking_is_rejected_and_unknown_commands_are_unsupported() {
    let mut b = bench("engage = \"gcs\"");
    b.healthy_until(PX4_POSCTL, true, Phase::Ready, 20);
    command(&mut b, CMD_PAUSE, 0.0);
    command(&mut b, 31013, 0.0);
    let out = b.healthy(PX4_POSCTL, true);
    assert_eq!(
        acks(&out),
        vec![
            (GCS, CMD_PAUSE, AckResult::TemporarilyRejected),
            (GCS, 31013, AckResult::Unsupported)
        ]
    );
}

#[test]
fn only_permitted_senders_and_requests_addressed_to_rangedock_are_obeyed() {
    let mut b = bench("engage = \"pilot\"\ngcs_system_ids = [255]");
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 40);
    let abort = GcsRequest::Command {
        command: CMD_ABORT,
        param1: 0.0,
    };
    request_from(&mut b, (42, 190), 191, abort.clone());
    // Addressed to the autopilot, or a command to every component: not ours.
    request_from(&mut b, GCS, 1, abort.clone());
    request_from(&mut b, GCS, 0, abort);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert!(acks(&out).is_empty(), "{:?}", acks(&out));
    assert_eq!(b.control.phase(), Phase::Docking);
    assert!(logged(&out, "system 42: not in service.gcs_system_ids"));
    // The permitted one is obeyed.
    command(&mut b, CMD_ABORT, 0.0);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(acks(&out), vec![(GCS, CMD_ABORT, AckResult::Accepted)]);
}

#[test]
fn the_parameter_list_has_every_applicable_parameter_once_in_index_order() {
    let mut b = bench("engage = \"pilot\"");
    b.tick();
    // Ground stations ask every component (0) for its list.
    request_from(&mut b, GCS, 0, GcsRequest::ParamList);
    let out = b.tick();
    let values = param_values(&out);
    let m = mission(2, "engage = \"pilot\"");
    let expected = params::applicable(&m);
    assert_eq!(values.len(), expected.len());
    for (i, (name, value, index, count)) in values.iter().enumerate() {
        assert_eq!(usize::from(*index), i);
        assert_eq!(usize::from(*count), expected.len());
        assert!(name.len() <= 16 && name.starts_with("RD_"), "{name}");
        assert_eq!(Some(*value), expected[i].value(&m), "{name}");
    }
    assert_eq!(values[0].0, "RD_SPEED_MAX");
    assert_eq!(values[0].1, 0.75);
    // By name and by index.
    request_from(
        &mut b,
        GCS,
        191,
        GcsRequest::ParamRead {
            name: "RD_FENCE_M".into(),
            index: -1,
        },
    );
    request_from(
        &mut b,
        GCS,
        191,
        GcsRequest::ParamRead {
            name: String::new(),
            index: 1,
        },
    );
    let out = b.tick();
    let read = param_values(&out);
    assert_eq!(read[0].0, "RD_FENCE_M");
    assert_eq!(read[0].1, 50.0);
    assert_eq!(read[1].0, "RD_GAMMA");
}

#[test]
fn a_parameter_set_before_flight_applies_now_and_is_persisted() {
    let mut b = bench("engage = \"pilot\"");
    b.tick();
    set_param(&mut b, "RD_SPEED_MAX", 0.3);
    let out = b.tick();
    assert_eq!(param_values(&out)[0].1, 0.3);
    let overlay = out.overlay.clone().expect("the overlay is rewritten");
    assert!(
        overlay.contains("mission.max_speed_m_s = 0.3\n"),
        "{overlay}"
    );
    assert_eq!(
        params::overlay_overrides(&overlay).unwrap(),
        vec!["mission.max_speed_m_s=0.3"]
    );
    // The law docks under the new bound.
    b.healthy_until(PX4_OFFBOARD, true, Phase::Docking, 40);
    let fastest = fastest_over(&mut b, 100);
    assert!(fastest > 0.2 && fastest <= 0.3 + 1e-9, "fastest {fastest}");
}

#[test]
fn a_refused_parameter_set_keeps_the_value_and_names_the_rule() {
    let mut b = bench("engage = \"pilot\"");
    b.tick();
    set_param(&mut b, "RD_FENCE_M", -1.0);
    set_param(&mut b, "RD_ON_DOCKED", 2.0);
    let out = b.tick();
    let values = param_values(&out);
    assert_eq!(values[0].0, "RD_FENCE_M");
    assert_eq!(values[0].1, 50.0);
    assert_eq!(values[1].0, "RD_ON_DOCKED");
    assert_eq!(values[1].1, 0.0);
    assert_eq!(out.overlay, None);
    let texts = status_texts(&out).join("\n");
    assert!(texts.contains("service.max_distance_m"), "{texts}");
    // on_docked = "rtl" is what the loader refuses: the same rule, not a copy of it.
    assert!(texts.contains("RD_ON_DOCKED = 2 refused"), "{texts}");
}

#[test]
fn a_parameter_set_while_docking_is_saved_for_the_next_start_not_applied() {
    let mut b = docking_after_start("");
    set_param(&mut b, "RD_SPEED_MAX", 0.3);
    let out = b.healthy(PX4_OFFBOARD, true);
    assert_eq!(param_values(&out)[0].1, 0.3);
    assert!(out.overlay.is_some());
    assert!(
        status_texts(&out)
            .iter()
            .any(|t| t.contains("applies at the next start"))
    );
    let fastest = fastest_over(&mut b, 100);
    assert!(
        fastest > 0.3 + 1e-6,
        "the law in flight changed: fastest {fastest}"
    );
}

#[test]
fn telemetry_goes_out_at_its_rate_and_not_at_all_at_zero() {
    // T = 0.1 s: 5 Hz is every second period.
    let mut b = bench("engage = \"pilot\"");
    let sent: Vec<usize> = (0..10)
        .map(|_| b.healthy(PX4_POSCTL, true).telemetry.len())
        .collect();
    assert_eq!(sent, vec![5, 0, 5, 0, 5, 0, 5, 0, 5, 0]);
    let out = b.healthy(PX4_POSCTL, true);
    let names: Vec<&str> = out.telemetry.iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        vec!["RD_RANGE", "RD_DIST", "RD_XI", "RD_STD", "RD_PHASE"]
    );
    assert_eq!(out.telemetry[4].1, phase_number(Phase::Ready));
    assert!((out.telemetry[0].1 - 7.0).abs() < 0.01);
    // Not recorded: replay checks what flew the vehicle.
    assert!(
        out.record
            .sent
            .iter()
            .all(|s| !matches!(s, Outgoing::ParamValue { .. }))
    );
    let mut off = bench("engage = \"pilot\"\ntelemetry_hz = 0");
    assert!((0..10).all(|_| off.healthy(PX4_POSCTL, true).telemetry.is_empty()));
}
