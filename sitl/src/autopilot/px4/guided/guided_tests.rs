//! The behaviours of [`super`] flown in a one-vehicle world.

use super::*;
use crate::autopilot::common::test_support::{ARM, Bench, long, param_set, params};
use crate::autopilot::messages::{id, to_geodetic};
use mavlink::dialects::common::{
    AttitudeTargetTypemask, COMMAND_INT_DATA, MANUAL_CONTROL_DATA, MISSION_COUNT_DATA,
    MISSION_ITEM_INT_DATA, MavMissionType, MavParamType, SET_ATTITUDE_TARGET_DATA,
};

const ACCEPTED: MavResult = MavResult::MAV_RESULT_ACCEPTED;

/// PX4 armed and hovering at 2.5 m in Hold after its take-off.
fn hovering() -> Bench<Px4> {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&long(MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]));
    b.step(6.0);
    assert_eq!(b.ap.core.mode, Px4Mode::Hold);
    b.out.take();
    b
}

/// A COMMAND_INT in frame GLOBAL_INT at the local point `p` (altitude AMSL).
fn command_int(command: MavCmd, params4: [f32; 4], p: Ned) -> MavMessage {
    let (lat, lon, alt) = to_geodetic(&params(), &p);
    MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: params4[0],
        param2: params4[1],
        param3: params4[2],
        param4: params4[3],
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: alt as f32,
        command,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        ..Default::default()
    })
}

fn set_mode(mode: Px4Mode) -> MavMessage {
    let (main, sub) = mode.main_sub();
    long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, f32::from(main), f32::from(sub), 0., 0., 0., 0.],
    )
}

fn attitude(roll_deg: f32, thrust: f32) -> MavMessage {
    let half = f64::from(roll_deg).to_radians() / 2.0;
    MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [half.cos() as f32, half.sin() as f32, 0.0, 0.0],
        thrust,
        type_mask: AttitudeTargetTypemask::from_bits_retain(7),
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

#[test]
fn attitude_targets_are_an_offboard_signal_and_fly_tilt_and_thrust() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.step_sending(0.5, &attitude(0.0, 0.0), 0.05);
    b.send(&set_mode(Px4Mode::Offboard));
    assert_eq!(
        b.acks().last(),
        Some(&(MavCmd::MAV_CMD_DO_SET_MODE, ACCEPTED))
    );
    b.step_sending(2.0, &attitude(0.0, 0.7), 0.05);
    assert!(b.vehicle().height_m() > 1.5, "{} m", b.vehicle().height_m());
    b.step_sending(2.0, &attitude(30.0, 0.6), 0.05);
    let v = b.vehicle().velocity_m_s();
    assert!(v.y > 2.0 && v.x.abs() < 0.5, "rolled right: east, {v:?}");
    assert_eq!(b.ap.core.mode, Px4Mode::Offboard);
    // The stream stops: offboard loss as for position setpoints.
    b.step(1.5);
    assert_eq!(b.ap.core.mode, Px4Mode::Hold);
}

#[test]
fn gps_raw_int_and_highres_imu_stream_from_boot_and_answer_message_intervals() {
    let mut b = Bench::new(Px4::boot);
    b.step(1.0);
    let gps = b.count_sent(id::GPS_RAW_INT);
    assert!((9..=11).contains(&gps), "{gps}");
    let interval = [id::HIGHRES_IMU as f32, 5000.0, 0., 0., 0., 0., 0.];
    b.send(&long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, interval));
    assert_eq!(
        b.acks(),
        vec![(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, ACCEPTED)]
    );
    b.step(1.0);
    let imu = b.count_sent(id::HIGHRES_IMU);
    assert!((195..=205).contains(&imu), "{imu}");
}

#[test]
fn a_reposition_switches_to_hold_and_flies_to_the_point() {
    let mut b = hovering();
    b.send(&set_mode(Px4Mode::Position));
    b.out.take();
    let target = Ned::new(30.0, -10.0, -12.0);
    let reposition = command_int(
        MavCmd::MAV_CMD_DO_REPOSITION,
        [-1.0, 1.0, 0.0, f32::NAN],
        target,
    );
    b.send(&reposition);
    assert_eq!(b.acks(), vec![(MavCmd::MAV_CMD_DO_REPOSITION, ACCEPTED)]);
    assert_eq!(b.ap.core.mode, Px4Mode::Hold);
    b.step(20.0);
    let p = b.vehicle().true_position_m();
    assert!((p - target).norm() < 0.5, "{p:?}");
}

#[test]
fn an_orbit_circles_the_centre_at_its_radius_and_speed() {
    let mut b = hovering();
    let centre = Ned::new(10.0, 0.0, -5.0);
    b.send(&command_int(
        MavCmd::MAV_CMD_DO_ORBIT,
        [6.0, 2.0, 0.0, f32::NAN],
        centre,
    ));
    assert_eq!(b.acks(), vec![(MavCmd::MAV_CMD_DO_ORBIT, ACCEPTED)]);
    assert_eq!(b.ap.core.mode, Px4Mode::Orbit);
    b.step(20.0);
    let p = b.vehicle().true_position_m();
    let r = (p.x - centre.x).hypot(p.y - centre.y);
    assert!((r - 6.0).abs() < 0.5, "radius {r}");
    assert!((p.z - centre.z).abs() < 0.3, "{p:?}");
    let v = b.vehicle().velocity_m_s();
    assert!((v.x.hypot(v.y) - 2.0).abs() < 0.3, "{v:?}");
    // On the ground it is refused.
    let mut ground = Bench::new(Px4::boot);
    ground.step(0.5);
    ground.send(&command_int(
        MavCmd::MAV_CMD_DO_ORBIT,
        [6.0, 2.0, 0.0, 0.0],
        centre,
    ));
    assert_eq!(
        ground.acks(),
        vec![(
            MavCmd::MAV_CMD_DO_ORBIT,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )]
    );
}

/// Uploads `items` as the mission, through the mission protocol.
fn upload(b: &mut Bench<Px4>, items: &[MISSION_ITEM_INT_DATA]) {
    b.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    for item in items {
        b.send(&MavMessage::MISSION_ITEM_INT(item.clone()));
    }
    assert!(
        b.out
            .take()
            .iter()
            .any(|m| matches!(m, MavMessage::MISSION_ACK(_)))
    );
}

fn waypoint(seq: u16, p: Ned) -> MISSION_ITEM_INT_DATA {
    let (lat, lon, _) = to_geodetic(&params(), &p);
    MISSION_ITEM_INT_DATA {
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: -p.z as f32,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        autocontinue: 1,
        ..Default::default()
    }
}

#[test]
fn a_mission_takes_off_flies_its_items_and_returns() {
    let mut b = Bench::new(Px4::boot);
    b.step(0.5);
    b.send(&set_mode(Px4Mode::Mission));
    assert_eq!(
        b.acks(),
        vec![(
            MavCmd::MAV_CMD_DO_SET_MODE,
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        )],
        "no mission yet"
    );
    let rtl = MISSION_ITEM_INT_DATA {
        seq: 2,
        command: MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    };
    upload(
        &mut b,
        &[
            waypoint(0, Ned::new(0.0, 30.0, -10.0)),
            waypoint(1, Ned::new(30.0, 30.0, -10.0)),
            rtl,
        ],
    );
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&set_mode(Px4Mode::Mission));
    b.step(40.0);
    let sent = b.out.take();
    let reached: Vec<u16> = sent
        .iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert_eq!(reached, vec![0, 1]);
    assert_eq!(b.ap.core.mode, Px4Mode::ReturnToLaunch);
    // Handed over to Return by its RTL item, the mission is reported complete.
    let last_state = sent.iter().rev().find_map(|m| match m {
        MavMessage::MISSION_CURRENT(c) => Some((c.seq, c.mission_state)),
        _ => None,
    });
    assert_eq!(
        last_state,
        Some((
            2,
            mavlink::dialects::common::MissionState::MISSION_STATE_COMPLETE
        ))
    );
    b.step(40.0);
    assert!(!b.ap.is_armed(), "landed at home and disarmed");
    let p = b.vehicle().true_position_m();
    assert!(p.x.hypot(p.y) < 1.0, "{p:?}");
}

fn sticks(pitch: i16, throttle: i16) -> MavMessage {
    MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
        x: pitch,
        z: throttle,
        target: 1,
        ..Default::default()
    })
}

#[test]
fn manual_control_flies_position_mode_overrides_hold_and_its_loss_returns() {
    let mut b = hovering();
    // Centred sticks in Hold change nothing.
    b.step_sending(1.0, &sticks(0, 500), 0.1);
    assert_eq!(b.ap.core.mode, Px4Mode::Hold);
    // Pitch forward: the pilot takes over, and flies north.
    b.step_sending(3.0, &sticks(800, 500), 0.1);
    assert_eq!(b.ap.core.mode, Px4Mode::Position);
    assert!(
        b.vehicle().velocity_m_s().x > 5.0,
        "{:?}",
        b.vehicle().velocity_m_s()
    );
    let height = b.vehicle().height_m();
    b.step_sending(4.0, &sticks(0, 1000), 0.1);
    assert!(
        b.vehicle().height_m() > height + 4.0,
        "full throttle climbs: {height} → {} m",
        b.vehicle().height_m()
    );
    // The sticks go silent: RC loss after COM_RC_LOSS_T, NAV_RCL_ACT 2 → Return.
    b.step(1.0);
    assert_eq!(b.ap.core.mode, Px4Mode::ReturnToLaunch);
    assert!(b.texts().iter().any(|t| t.contains("manual control lost")));
}

#[test]
fn follow_target_flies_behind_the_target_at_the_follow_height() {
    let mut b = hovering();
    b.send(&set_mode(Px4Mode::FollowTarget));
    let target = Ned::new(20.0, 20.0, 0.0);
    let (lat, lon, alt) = to_geodetic(&params(), &target);
    let follow = MavMessage::FOLLOW_TARGET(mavlink::dialects::common::FOLLOW_TARGET_DATA {
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: alt as f32,
        ..Default::default()
    });
    b.step_sending(20.0, &follow, 0.1);
    // FLW_TGT_FA 180: behind a target heading north, i.e. south of it; FLW_TGT_HT 8 m.
    let p = b.vehicle().true_position_m();
    assert!((p - Ned::new(12.0, 20.0, -8.0)).norm() < 0.5, "{p:?}");
}

#[test]
fn the_log_list_is_answered_with_no_logs() {
    let mut b = Bench::new(Px4::boot);
    b.send(&MavMessage::LOG_REQUEST_LIST(
        mavlink::dialects::common::LOG_REQUEST_LIST_DATA {
            start: 0,
            end: u16::MAX,
            target_system: 1,
            target_component: 1,
        },
    ));
    let sent = b.out.take();
    assert!(
        matches!(sent.as_slice(), [MavMessage::LOG_ENTRY(e)] if e.num_logs == 0),
        "{sent:?}"
    );
}

#[test]
fn a_gps_failure_needs_sys_failure_en_and_then_loses_the_position_and_lands() {
    let mut b = hovering();
    let gps_off = long(
        MavCmd::MAV_CMD_INJECT_FAILURE,
        [4.0, 1.0, 0., 0., 0., 0., 0.],
    );
    b.send(&gps_off);
    assert_eq!(
        b.acks(),
        vec![(MavCmd::MAV_CMD_INJECT_FAILURE, MavResult::MAV_RESULT_DENIED)]
    );
    b.send(&param_set(
        "SYS_FAILURE_EN",
        f32::from_bits(1),
        MavParamType::MAV_PARAM_TYPE_INT32,
    ));
    b.send(&gps_off);
    assert_eq!(b.acks(), vec![(MavCmd::MAV_CMD_INJECT_FAILURE, ACCEPTED)]);
    b.step(1.0);
    let fixes: Vec<_> = b
        .out
        .take()
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::GPS_RAW_INT(g) => Some(g.fix_type),
            _ => None,
        })
        .collect();
    assert!(
        !fixes.is_empty()
            && fixes
                .iter()
                .all(|f| *f == mavlink::dialects::common::GpsFixType::GPS_FIX_TYPE_NO_FIX)
    );
    assert_eq!(b.ap.core.mode, Px4Mode::Hold, "dead reckoning for 5 s");
    b.step(4.5);
    assert_eq!(b.ap.core.mode, Px4Mode::Land);
    assert!(!b.vehicle().has_position_estimate(b.w.time_s()));
    b.step(6.0);
    assert!(b.vehicle().is_on_ground());
}
