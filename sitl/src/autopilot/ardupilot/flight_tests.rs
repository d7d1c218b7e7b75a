//! The ArduCopter personality flown in a one-vehicle world: GUIDED take-off, landing, streams, parameters, failsafes, the hold modes.

use super::*;
use crate::autopilot::common::test_support::{
    ARM, Bench, gcs_heartbeat, landing_target, long, param_set, velocity_target,
};
use mavlink::dialects::common::{
    MavCmd, MavFrame, MavLandedState, PositionTargetTypemask, SET_POSITION_TARGET_GLOBAL_INT_DATA,
};
use mavlink::dialects::common::{MavParamType, REQUEST_DATA_STREAM_DATA};

const ACCEPTED: MavResult = MavResult::MAV_RESULT_ACCEPTED;

/// GUIDED, armed, NAV_TAKEOFF to `altitude_m`: the pilot's sequence (all accepted).
fn guided_takeoff(altitude_m: f32) -> Bench<ArduPilot> {
    let mut b = Bench::new(ArduPilot::boot);
    b.step(0.5);
    b.send(&set_mode(CopterMode::Guided));
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0., 0., 0., 0., 0., 0., altitude_m],
    ));
    let acks = b.acks();
    assert!(
        acks.len() == 3 && acks.iter().all(|(_, r)| *r == ACCEPTED),
        "{acks:?}"
    );
    b
}

#[test]
fn velocity_targets_during_the_spool_up_replace_the_takeoff_and_the_copter_disarms() {
    let mut b = guided_takeoff(3.0);
    // A companion streaming zero velocity at 20 Hz from the take-off on.
    b.step_sending(2.0, &velocity_target(0.0, 0.0, 0.0), 0.05);
    assert!(b.vehicle().is_on_ground());
    assert!(b.vehicle().height_m().abs() < 1e-9);
    // It keeps streaming; velocity control does nothing while landed.
    b.step_sending(5.0, &velocity_target(1.0, 0.0, -1.0), 0.05);
    assert!(b.vehicle().is_on_ground(), "landed: targets do nothing");
    assert!(b.ap.is_armed());
    b.out.take();
    // DISARM_DELAY counts from arming here (the first target came with the take-off, before
    // any spool-up): still armed 9.85 s after arming, disarmed 10.05 s after.
    b.step(2.85);
    assert!(b.ap.is_armed());
    b.step(0.2);
    assert!(!b.ap.is_armed(), "DISARM_DELAY");
    assert!(b.texts().iter().any(|t| t == "Disarming motors"));
}

#[test]
fn a_global_int_target_also_replaces_a_spooling_takeoff() {
    let mut b = guided_takeoff(3.0);
    b.step(0.2);
    b.send(&MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
        SET_POSITION_TARGET_GLOBAL_INT_DATA {
            type_mask: PositionTargetTypemask::from_bits_retain(3527),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        },
    ));
    b.step(3.0);
    assert!(b.vehicle().is_on_ground());
}

/// Time from the NAV_TAKEOFF ACK to lift-off: spool-up, throttle slew, land detector.
const LANDED_AFTER_ACK_S: f64 = SPOOL_UP_S + TAKEOFF_SLEW_S + TAKEOFF_DETECT_S;

#[test]
fn without_targets_the_takeoff_waits_for_the_spool_up_then_climbs() {
    let mut b = guided_takeoff(3.0);
    assert!((LANDED_AFTER_ACK_S - 3.0).abs() < 1e-12);
    b.step(LANDED_AFTER_ACK_S - 0.05);
    assert!(b.vehicle().is_on_ground(), "landed while spooling up");
    // A second take-off meanwhile is refused, as ArduCopter refused rangedock's re-send.
    b.send(&long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0., 0., 0., 0., 0., 0., 3.0],
    ));
    assert_eq!(
        b.acks(),
        [(MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_FAILED)]
    );
    b.step(0.1);
    assert!(!b.vehicle().is_on_ground());
    b.step(8.0);
    let height_m = b.vehicle().height_m();
    assert!((height_m - 3.0).abs() < 0.15, "{height_m}");
}

#[test]
fn a_target_after_lift_off_replaces_the_climb() {
    let mut b = guided_takeoff(3.0);
    b.step(LANDED_AFTER_ACK_S + 1.0);
    let lifted_m = b.vehicle().height_m();
    assert!(lifted_m > 0.3 && lifted_m < 2.0, "{lifted_m}");
    b.step_sending(5.0, &velocity_target(0.0, 0.0, 0.0), 0.05);
    let height_m = b.vehicle().height_m();
    assert!(height_m < lifted_m + 0.5, "{height_m} vs {lifted_m}");
}

#[test]
fn extended_sys_state_is_sent_on_request_with_the_landed_state() {
    use MavLandedState::*;
    let mut b = Bench::new(ArduPilot::boot);
    b.step(1.0);
    assert!(b.landed_states().is_empty(), "nothing streamed until asked");
    let interval = [id::EXTENDED_SYS_STATE as f32, 100_000.0, 0., 0., 0., 0., 0.];
    b.send(&long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, interval));
    assert_eq!(b.acks(), [(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, ACCEPTED)]);
    b.step(1.0);
    let states = b.landed_states();
    assert!((10..=11).contains(&states.len()), "{states:?}");
    assert!(states.iter().all(|s| *s == MAV_LANDED_STATE_ON_GROUND));
    b.send(&set_mode(CopterMode::Guided));
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0., 0., 0., 0., 0., 0., 3.0],
    ));
    // ON_GROUND through the spool-up and the throttle slew (3.0 s from the ACK).
    b.step(2.9);
    assert_eq!(b.landed_states().last(), Some(&MAV_LANDED_STATE_ON_GROUND));
    b.step(1.0);
    assert_eq!(b.landed_states().last(), Some(&MAV_LANDED_STATE_TAKEOFF));
    b.step(8.0);
    assert_eq!(b.landed_states().last(), Some(&MAV_LANDED_STATE_IN_AIR));
    b.request_landed_state_in_air_then_land();
}

fn set_mode(mode: CopterMode) -> MavMessage {
    let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
    let number = mode as u32 as f32;
    long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [custom, number, 0., 0., 0., 0., 0.],
    )
}

#[test]
fn guided_takeoff_climbs_to_param7_and_land_disarms_after_touchdown() {
    let mut b = guided_takeoff(4.0);
    b.step(10.0);
    let height_m = b.vehicle().height_m();
    assert!((height_m - 4.0).abs() < 0.15, "{height_m}");
    assert!(b.ap.is_armed());
    b.send(&long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]));
    assert_eq!(b.ap.mode(), CopterMode::Land);
    b.step(20.0);
    assert!(b.vehicle().is_on_ground());
    assert!(!b.ap.is_armed(), "disarmed after touching down in LAND");
}

#[test]
fn takeoff_outside_guided_fails_and_arming_twice_is_accepted() {
    let mut b = Bench::new(ArduPilot::boot);
    b.step(0.5);
    let arm = long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM);
    b.send(&arm);
    b.send(&arm);
    b.send(&long(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]));
    let results: Vec<_> = b.acks().into_iter().map(|(_, r)| r).collect();
    assert_eq!(
        results,
        [
            MavResult::MAV_RESULT_ACCEPTED,
            MavResult::MAV_RESULT_ACCEPTED,
            MavResult::MAV_RESULT_FAILED
        ]
    );
    b.out.take();
    b.step(9.9);
    assert!(b.ap.is_armed(), "9.9 s after arming");
    b.step(0.2);
    assert!(!b.ap.is_armed(), "DISARM_DELAY on the ground");
    assert!(b.texts().iter().any(|t| t == "Disarming motors"));
}

fn set(b: &mut Bench<ArduPilot>, name: &str, value: f32, kind: MavParamType) {
    b.send(&param_set(name, value, kind));
    let echo = b.param_values();
    assert_eq!(echo.len(), 1, "{echo:?}");
    // ArduPilot casts integers to float: the field holds the value itself.
    assert_eq!((echo[0].0.as_str(), echo[0].1), (name, value));
}

#[test]
fn stream_rate_parameters_start_and_stop_streams_under_both_names() {
    let mut b = Bench::new(ArduPilot::boot);
    b.step(1.0);
    assert_eq!(
        b.count_sent(id::LOCAL_POSITION_NED),
        0,
        "nothing streamed at boot"
    );
    set(
        &mut b,
        "SR0_POSITION",
        10.0,
        MavParamType::MAV_PARAM_TYPE_INT16,
    );
    b.step(2.0);
    let n = b.count_sent(id::LOCAL_POSITION_NED);
    assert!((19..=21).contains(&n), "10 Hz for 2 s: {n}");
    // The 4.7 name reaches the same parameter.
    set(
        &mut b,
        "MAV1_POSITION",
        0.0,
        MavParamType::MAV_PARAM_TYPE_INT16,
    );
    b.step(1.0);
    assert_eq!(b.count_sent(id::LOCAL_POSITION_NED), 0);
    // REQUEST_DATA_STREAM sets the parameter, as ArduPilot does.
    b.send(&MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
        req_message_rate: 4,
        target_system: 1,
        target_component: 1,
        req_stream_id: MavDataStream::MAV_DATA_STREAM_EXTRA1,
        start_stop: 1,
    }));
    assert_eq!(b.ap.core.param_table.get("SR0_EXTRA1"), Some(4.0));
}

#[test]
fn guid_timeout_set_by_a_client_is_when_the_copter_stops() {
    for (timeout_s, moving_after_2_s) in [(1.0, false), (4.0, true)] {
        let mut b = guided_takeoff(3.0);
        set(
            &mut b,
            "GUID_TIMEOUT",
            timeout_s,
            MavParamType::MAV_PARAM_TYPE_REAL32,
        );
        b.step(6.0);
        b.step_sending(2.0, &velocity_target(1.0, 0.0, 0.0), 0.1);
        b.step(2.0);
        let v = b.vehicle().velocity_m_s().x;
        assert_eq!(v > 0.5, moving_after_2_s, "GUID_TIMEOUT {timeout_s}: {v}");
    }
}

#[test]
fn fs_gcs_enable_returns_when_the_ground_station_goes_quiet() {
    for (enable, expected) in [
        (0.0, CopterMode::Guided),
        (1.0, CopterMode::Rtl),
        (5.0, CopterMode::Land),
    ] {
        let mut b = guided_takeoff(3.0);
        set(
            &mut b,
            "FS_GCS_ENABLE",
            enable,
            MavParamType::MAV_PARAM_TYPE_INT8,
        );
        b.step(6.0);
        b.send(&gcs_heartbeat());
        b.step(4.0);
        assert_eq!(b.ap.mode(), CopterMode::Guided, "within FS_GCS_TIMEOUT");
        b.step(2.0);
        assert_eq!(b.ap.mode(), expected, "FS_GCS_ENABLE {enable}");
    }
}

#[test]
fn disarm_delay_zero_disables_the_auto_disarm() {
    let mut b = Bench::new(ArduPilot::boot);
    set(
        &mut b,
        "DISARM_DELAY",
        0.0,
        MavParamType::MAV_PARAM_TYPE_INT8,
    );
    b.step(0.5);
    b.send(&set_mode(CopterMode::Guided));
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.step(15.0);
    assert!(b.ap.is_armed());
}

/// Airborne in GUIDED at 3 m, then switched to `mode`.
fn hovering_then(mode: CopterMode) -> Bench<ArduPilot> {
    let mut b = guided_takeoff(3.0);
    b.step(LANDED_AFTER_ACK_S + 8.0);
    assert!((b.vehicle().height_m() - 3.0).abs() < 0.15);
    b.send(&set_mode(mode));
    b.step(0.05);
    b
}

/// Field defect: rangedock's "hold" was LOITER, and LOITER with the throttle channel at
/// its minimum (no RC) descends at PILOT_SPEED_DN, to the ground.
#[test]
fn loiter_with_the_throttle_low_sinks_to_the_ground_and_brake_holds() {
    let mut b = hovering_then(CopterMode::Loiter);
    let start = b.vehicle().height_m();
    b.step(1.0);
    let after_1_s = b.vehicle().height_m();
    assert!(after_1_s < start - 1.0, "{start} m → {after_1_s} m");
    b.step(3.0);
    assert!(b.vehicle().is_on_ground(), "{} m", b.vehicle().height_m());
    let mut b = hovering_then(CopterMode::Brake);
    let start = b.vehicle().true_position_m();
    b.step(10.0);
    let moved = (b.vehicle().true_position_m() - start).norm();
    assert!(moved < 0.05, "BRAKE moved {moved} m");
}

#[test]
fn the_pilot_climb_rate_follows_the_stick_and_its_dead_zone() {
    let mut b = Bench::new(ArduPilot::boot);
    b.step(0.1);
    // The stick at its minimum: the full PILOT_SPEED_DN (0 → PILOT_SPEED_UP).
    assert!((b.ap.pilot_climb_rate_m_s() + 2.5).abs() < 1e-9);
    b.send(&param_set(
        "PILOT_SPEED_DN",
        150.0,
        MavParamType::MAV_PARAM_TYPE_INT16,
    ));
    assert!((b.ap.pilot_climb_rate_m_s() + 1.5).abs() < 1e-9);
}

/// Hovering at 4 m in GUIDED, precision landing set by `enabled`/`kind`; then LAND, with
/// `target(bench)` sent at 10 Hz, 2.5 s before and 25 s after.
fn land_streaming(
    enabled: f32,
    kind: f32,
    target: impl Fn(&Bench<ArduPilot>) -> MavMessage,
) -> Bench<ArduPilot> {
    let mut b = guided_takeoff(4.0);
    b.step(10.0);
    set(
        &mut b,
        "PLND_ENABLED",
        enabled,
        MavParamType::MAV_PARAM_TYPE_INT8,
    );
    set(&mut b, "PLND_TYPE", kind, MavParamType::MAV_PARAM_TYPE_INT8);
    for k in 0..275 {
        if k == 25 {
            b.send(&long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]));
        }
        let message = target(&b);
        b.send(&message);
        b.step(0.1);
    }
    assert!(b.vehicle().is_on_ground());
    b
}

/// A pad at (3, 1) on the ground, as a companion sees it from the copter (heading north):
/// LOCAL_FRD from the copter's estimated position.
fn pad_seen_from(b: &Bench<ArduPilot>) -> MavMessage {
    let p = b.vehicle().estimated_position_m(b.w.time_s()).unwrap();
    landing_target(
        MavFrame::MAV_FRAME_LOCAL_FRD,
        (3.0 - p.x) as f32,
        (1.0 - p.y) as f32,
        (-p.z).max(0.05) as f32,
    )
}

fn horizontal_from(b: &Bench<ArduPilot>, north: f64, east: f64) -> f64 {
    let p = b.vehicle().true_position_m();
    (p.x - north).hypot(p.y - east)
}

#[test]
fn plnd_enabled_with_the_mavlink_type_lands_on_the_target() {
    let mut b = land_streaming(1.0, 1.0, pad_seen_from);
    let off = horizontal_from(&b, 3.0, 1.0);
    assert!(off < 0.2, "landed {off:.3} m from the target");
    let texts = b.texts();
    for said in ["PrecLand: Target Found", "PrecLand: Init Complete"] {
        assert!(texts.iter().any(|t| t == said), "{texts:?}");
    }
}

#[test]
fn without_plnd_enabled_land_ignores_the_target_and_lands_where_it_is() {
    for (enabled, kind) in [(0.0, 1.0), (1.0, 2.0)] {
        let b = land_streaming(enabled, kind, pad_seen_from);
        let off = horizontal_from(&b, 0.0, 0.0);
        assert!(off < 0.2, "PLND {enabled}/{kind}: moved {off:.3} m");
    }
}

#[test]
fn a_local_ned_target_is_not_a_frame_arducopter_reads() {
    let ned = |_: &Bench<ArduPilot>| landing_target(MavFrame::MAV_FRAME_LOCAL_NED, 3.0, 1.0, 0.0);
    let mut b = land_streaming(1.0, 1.0, ned);
    assert!(horizontal_from(&b, 0.0, 0.0) < 0.2);
    let texts = b.texts();
    let refused = texts
        .iter()
        .filter(|t| *t == "Plnd: Frame not supported")
        .count();
    assert_eq!(refused, 1, "{texts:?}");
}
