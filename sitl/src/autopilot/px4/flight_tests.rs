//! The PX4 personality flown in a one-vehicle world: take-off, landing, streams, parameters, failsafes.

use super::*;
use crate::autopilot::common::test_support::{
    ARM, Bench, gcs_heartbeat, landing_target, long, param_set, params, velocity_target,
};
use crate::autopilot::precland::Px4PrecLandState;
use mavlink::dialects::common::MavLandedState;
use mavlink::dialects::common::{MavFrame, MavParamType, PARAM_REQUEST_LIST_DATA};

const ACCEPTED: MavResult = MavResult::MAV_RESULT_ACCEPTED;

/// MAV_CMD_NAV_TAKEOFF with only param7 set, as rangedock and pymavlink send it.
fn takeoff_amsl(altitude_amsl_m: f32) -> MavMessage {
    long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [
            f32::NAN,
            0.,
            0.,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            altitude_amsl_m,
        ],
    )
}

#[test]
fn takeoff_below_the_current_amsl_altitude_is_accepted_and_the_vehicle_stays_down() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.out.take();
    // 2.5 read as AMSL: 485.5 m below the ground at 488 m.
    b.send(&takeoff_amsl(2.5));
    let sent = b.out.take();
    assert!(
        sent.iter().any(|m| matches!(m, MavMessage::COMMAND_ACK(a)
            if a.command == MavCmd::MAV_CMD_NAV_TAKEOFF && a.result == ACCEPTED)),
        "{sent:?}"
    );
    assert!(
        sent.iter().any(|m| matches!(m, MavMessage::STATUSTEXT(t)
            if t.text.to_str() == Ok(ALREADY_HIGHER_TEXT)
                && t.severity == MavSeverity::MAV_SEVERITY_CRITICAL)),
        "{sent:?}"
    );
    assert_eq!(
        b.ap.mode(),
        Px4Mode::Hold,
        "the take-off is complete at once"
    );
    b.step(9.0);
    assert!(b.vehicle().is_on_ground());
    assert!(b.vehicle().height_m().abs() < 1e-9);
    assert!(b.ap.is_armed(), "9.5 s after arming: still armed");
    b.out.take();
    b.step(1.0);
    assert!(!b.ap.is_armed(), "COM_DISARM_PRFLT: 10 s after arming");
    let texts = b.texts();
    assert!(
        texts
            .iter()
            .any(|t| t == "Disarmed by auto preflight disarming"),
        "{texts:?}"
    );
}

#[test]
fn takeoff_param7_is_an_amsl_target_and_does_not_change_the_default() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    let ground_amsl = params().origin_alt_amsl_m as f32;
    b.send(&takeoff_amsl(ground_amsl + 4.0));
    b.step(8.0);
    let height_m = b.vehicle().height_m();
    assert!((height_m - 4.0).abs() < 0.15, "{height_m}");
    assert!(!b.texts().iter().any(|t| t == ALREADY_HIGHER_TEXT));
    // Selecting AUTO.TAKEOFF as a mode later climbs MIS_TAKEOFF_ALT, not the last param7.
    b.send(&long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]));
    b.step(8.0);
    assert!(b.vehicle().is_on_ground());
    b.step(3.0);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    let (main, sub) = Px4Mode::Takeoff.main_sub();
    let set_mode = [1.0, f32::from(main), f32::from(sub), 0., 0., 0., 0.];
    b.send(&long(MavCmd::MAV_CMD_DO_SET_MODE, set_mode));
    b.step(8.0);
    let height_m = b.vehicle().height_m();
    assert!((height_m - 2.5).abs() < 0.15, "{height_m}");
}

#[test]
fn a_landed_vehicle_disarms_com_disarm_land_after_touchdown() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&takeoff_amsl(f32::NAN));
    b.step(6.0);
    b.send(&long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]));
    let mut waited_s = 0.0;
    while !b.vehicle().is_on_ground() && waited_s < 10.0 {
        b.step(0.05);
        waited_s += 0.05;
    }
    assert!(b.vehicle().is_on_ground());
    b.out.take();
    b.step(1.8);
    assert!(b.ap.is_armed(), "1.8 s after touchdown");
    b.step(0.4);
    assert!(!b.ap.is_armed(), "COM_DISARM_LAND 2 s");
    let texts = b.texts();
    assert!(
        texts.iter().any(|t| t == "Disarmed by landing"),
        "{texts:?}"
    );
}

#[test]
fn extended_sys_state_streams_at_5_hz_with_the_landed_state_and_can_be_requested() {
    use MavLandedState::*;
    let mut b = Bench::new(Px4::boot);
    b.step(1.0);
    let states = b.landed_states();
    assert!((5..=6).contains(&states.len()), "{states:?}");
    assert!(states.iter().all(|s| *s == MAV_LANDED_STATE_ON_GROUND));
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&takeoff_amsl(f32::NAN));
    b.step(1.0);
    assert!(b.landed_states().contains(&MAV_LANDED_STATE_TAKEOFF));
    b.step(6.0);
    assert_eq!(b.landed_states().last(), Some(&MAV_LANDED_STATE_IN_AIR));
    // 20 Hz on request; REQUEST_MESSAGE answers with an ACK and one message.
    let interval = [id::EXTENDED_SYS_STATE as f32, 50_000.0, 0., 0., 0., 0., 0.];
    b.send(&long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, interval));
    assert_eq!(b.acks(), [(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, ACCEPTED)]);
    b.step(1.0);
    let n = b.landed_states().len();
    assert!((20..=21).contains(&n), "{n}");
    b.request_landed_state_in_air_then_land();
}

#[test]
fn takeoff_climbs_to_the_default_altitude_then_holds() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&long(MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]));
    let want = [
        (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ACCEPTED),
        (MavCmd::MAV_CMD_NAV_TAKEOFF, ACCEPTED),
    ];
    assert_eq!(b.acks(), want);
    assert_eq!(b.ap.mode(), Px4Mode::Takeoff);
    b.step(6.0);
    assert_eq!(b.ap.mode(), Px4Mode::Hold);
    let height_m = b.vehicle().height_m();
    assert!((height_m - 2.5).abs() < 0.15, "{height_m}");
    b.step(5.0);
    let height_m = b.vehicle().height_m();
    assert!((height_m - 2.5).abs() < 0.15, "{height_m}");
    assert!(b.ap.is_armed());
}

#[test]
fn holding_on_the_ground_does_not_hop() {
    let mut b = Bench::new(Px4::boot);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.step(5.0);
    assert!(b.vehicle().is_on_ground());
    assert!(b.ap.is_armed());
    b.step(6.0);
    assert!(!b.ap.is_armed(), "COM_DISARM_PRFLT");
}

#[test]
fn capabilities_request_is_acknowledged_as_itself_then_answered() {
    let mut b = Bench::new(Px4::boot);
    let command = MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES;
    b.send(&long(command, [1.0, 0., 0., 0., 0., 0., 0.]));
    let sent = b.out.take();
    assert!(
        matches!(
            sent.as_slice(),
            [MavMessage::COMMAND_ACK(a), MavMessage::AUTOPILOT_VERSION(v)]
                if a.command == command
                    && a.result == ACCEPTED
                    && v.flight_sw_version == IDENTITY.flight_sw_version
        ),
        "{sent:?}"
    );
}

fn set_real(b: &mut Bench<Px4>, name: &str, value: f32) {
    b.send(&param_set(name, value, MavParamType::MAV_PARAM_TYPE_REAL32));
    let echo = b.param_values();
    assert_eq!(echo.len(), 1, "{echo:?}");
    assert_eq!((echo[0].0.as_str(), echo[0].1), (name, value));
}

fn set_int(b: &mut Bench<Px4>, name: &str, value: i32) {
    // PX4 packs INT32 values bytewise into the float field.
    let field = f32::from_bits(value as u32);
    b.send(&param_set(name, field, MavParamType::MAV_PARAM_TYPE_INT32));
    let echo = b.param_values();
    assert_eq!(echo[0].1.to_bits(), value as u32, "{echo:?}");
}

/// Armed, climbed by MAV_CMD_NAV_TAKEOFF, then in OFFBOARD with a 10 Hz stream of `vn`
/// m/s north for `seconds`.
fn offboard_north(b: &mut Bench<Px4>, vn: f32, seconds: f64) {
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&takeoff_amsl(f32::NAN));
    b.step(8.0);
    let sp = velocity_target(vn, 0.0, 0.0);
    b.step_sending(1.0, &sp, 0.1);
    b.send(&long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 6.0, 0., 0., 0., 0., 0.],
    ));
    b.step_sending(seconds, &sp, 0.1);
    assert_eq!(b.ap.mode(), Px4Mode::Offboard);
    b.out.take();
}

#[test]
fn the_parameter_list_has_px4_names_and_int32_values_bytewise() {
    let mut b = Bench::new(Px4::boot);
    b.send(&MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }));
    let list = b.param_values();
    let count = list.len();
    assert!(count >= 10);
    for name in [
        "MIS_TAKEOFF_ALT",
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "MPC_XY_VEL_MAX",
        "NAV_DLL_ACT",
    ] {
        assert!(list.iter().any(|p| p.0 == name), "{name} missing");
    }
    let sys_id = list.iter().find(|p| p.0 == "MAV_SYS_ID").unwrap();
    assert_eq!(sys_id.1.to_bits(), 1, "INT32 1 bytewise");
    assert!(
        list.iter()
            .enumerate()
            .all(|(i, p)| p.2 as usize == i && p.3 as usize == count)
    );
}

#[test]
fn mis_takeoff_alt_set_by_a_client_is_the_height_a_takeoff_without_altitude_climbs_to() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    set_real(&mut b, "MIS_TAKEOFF_ALT", 3.0);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&takeoff_amsl(f32::NAN));
    b.step(10.0);
    let h = b.vehicle().height_m();
    assert!((h - 3.0).abs() < 0.15, "{h}");
}

#[test]
fn com_of_loss_t_and_com_obl_rc_act_set_when_and_how_offboard_loss_is_handled() {
    let mut b = Bench::new(Px4::boot);
    set_real(&mut b, "COM_OF_LOSS_T", 3.0);
    set_int(&mut b, "COM_OBL_RC_ACT", 4);
    offboard_north(&mut b, 0.5, 1.0);
    // Silent: still OFFBOARD after 2.5 s (the default would have acted after 1 s).
    b.step(2.5);
    assert_eq!(b.ap.mode(), Px4Mode::Offboard);
    b.step(1.0);
    assert_eq!(b.ap.mode(), Px4Mode::Land, "COM_OBL_RC_ACT 4: Land");
}

#[test]
fn mpc_xy_vel_max_limits_offboard_velocity() {
    let mut b = Bench::new(Px4::boot);
    set_real(&mut b, "MPC_XY_VEL_MAX", 1.0);
    offboard_north(&mut b, 3.0, 4.0);
    let v = b.vehicle().velocity_m_s();
    assert!((v.x - 1.0).abs() < 0.1, "{v:?}");
}

#[test]
fn nav_dll_act_acts_once_the_ground_station_heartbeat_is_lost() {
    for (action, expected) in [(0, Px4Mode::Offboard), (2, Px4Mode::ReturnToLaunch)] {
        let mut b = Bench::new(Px4::boot);
        set_int(&mut b, "NAV_DLL_ACT", action);
        set_int(&mut b, "COM_DL_LOSS_T", 2);
        offboard_north(&mut b, 0.2, 0.5);
        // A GCS is seen, then goes quiet while offboard setpoints keep coming.
        b.send(&gcs_heartbeat());
        let sp = velocity_target(0.2, 0.0, 0.0);
        b.step_sending(1.5, &sp, 0.1);
        assert_eq!(b.ap.mode(), Px4Mode::Offboard, "within COM_DL_LOSS_T");
        b.step_sending(1.0, &sp, 0.1);
        assert_eq!(b.ap.mode(), expected, "NAV_DLL_ACT {action}");
    }
}

#[test]
fn commands_it_does_not_implement_are_answered_unsupported_on_both_stacks() {
    use crate::autopilot::ardupilot::ArduPilot;
    let unknown = long(
        MavCmd::MAV_CMD_DO_SET_SERVO,
        [9.0, 1500.0, 0., 0., 0., 0., 0.],
    );
    let mut px4 = Bench::new(Px4::boot);
    px4.send(&unknown);
    assert_eq!(
        px4.acks(),
        vec![(
            MavCmd::MAV_CMD_DO_SET_SERVO,
            MavResult::MAV_RESULT_UNSUPPORTED
        )]
    );
    let mut ap = Bench::new(ArduPilot::boot);
    ap.send(&unknown);
    assert_eq!(
        ap.acks(),
        vec![(
            MavCmd::MAV_CMD_DO_SET_SERVO,
            MavResult::MAV_RESULT_UNSUPPORTED
        )]
    );
}

/// Airborne at MIS_TAKEOFF_ALT, then Precision Land with `target` streamed at 10 Hz for 30 s.
fn precision_land_with(target: &MavMessage) -> Bench<Px4> {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&takeoff_amsl(f32::NAN));
    b.step(8.0);
    b.send(target);
    b.send(&long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 9.0, 0., 0., 0., 0.],
    ));
    assert_eq!(b.ap.mode(), Px4Mode::PrecLand);
    b.step_sending(30.0, target, 0.1);
    b
}

#[test]
fn precision_land_flies_to_a_local_ned_target_and_lands_on_it() {
    let b = precision_land_with(&landing_target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        3.0,
        1.0,
        0.0,
    ));
    assert!(b.vehicle().is_on_ground());
    let p = b.vehicle().true_position_m();
    let off = ((p.x - 3.0).powi(2) + (p.y - 1.0).powi(2)).sqrt();
    // Within the acceptance radius plus the estimate's error.
    assert!(off < 0.25, "landed {off:.3} m from the target at {p:?}");
}

#[test]
fn precision_land_without_a_usable_target_falls_back_to_landing_where_it_is() {
    let mut b = precision_land_with(&landing_target(MavFrame::MAV_FRAME_BODY_FRD, 3.0, 1.0, 2.0));
    assert!(b.vehicle().is_on_ground());
    let p = b.vehicle().true_position_m();
    assert!(p.x.hypot(p.y) < 0.2, "moved to {p:?}");
    let texts = b.texts();
    // Said once (the stream is refused 300 times).
    assert_eq!(
        texts
            .iter()
            .filter(|t| *t == "landing target: coordinate frame 12 unsupported")
            .count(),
        1,
        "{texts:?}"
    );
}

/// (The search climb of Required mode is not modelled: with no target left, Start falls back.)
#[test]
fn a_target_lost_high_up_ends_in_a_normal_landing_where_the_vehicle_is() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    set_real(&mut b, "MIS_TAKEOFF_ALT", 12.0);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&takeoff_amsl(f32::NAN));
    b.step(20.0);
    let target = landing_target(MavFrame::MAV_FRAME_LOCAL_NED, 1.0, 0.0, 0.0);
    b.send(&target);
    b.send(&long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 4.0, 9.0, 0., 0., 0., 0.],
    ));
    // Approach (≈ 2 s within 0.2 m), then descend for a while.
    b.step_sending(5.0, &target, 0.1);
    assert!(
        matches!(b.ap.precland.state, Px4PrecLandState::DescendAboveTarget),
        "{:?}",
        b.ap.precland.state
    );
    // The target stops: still descending on it until PLD_BTOUT (5 s) …
    b.step(4.5);
    assert!(matches!(
        b.ap.precland.state,
        Px4PrecLandState::DescendAboveTarget
    ));
    // … then, high above the target, it is lost: a normal landing follows.
    b.step(1.0);
    assert!(b.vehicle().height_m() > 1.0);
    assert!(matches!(b.ap.precland.state, Px4PrecLandState::Fallback));
    b.step(20.0);
    assert!(b.vehicle().is_on_ground());
}
