//! The behaviours of [`super`] flown in a one-vehicle world.

use super::*;
use crate::autopilot::common::test_support::{ARM, Bench, long, params};
use crate::autopilot::messages::to_geodetic;
use mavlink::dialects::common::{
    COMMAND_INT_DATA, MISSION_COUNT_DATA, MISSION_ITEM_INT_DATA, MavMissionType,
    RC_CHANNELS_OVERRIDE_DATA,
};
use rangedock::geometry::Ned;

const ACCEPTED: MavResult = MavResult::MAV_RESULT_ACCEPTED;

fn set_mode(mode: CopterMode) -> MavMessage {
    long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, mode as u32 as f32, 0., 0., 0., 0., 0.],
    )
}

/// GUIDED, armed, taken off to 5 m and hovering.
fn hovering() -> Bench<ArduPilot> {
    let mut b = Bench::new(ArduPilot::boot);
    b.step(0.5);
    b.send(&set_mode(CopterMode::Guided));
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0., 0., 0., 0., 0., 0., 5.0],
    ));
    b.step(10.0);
    assert!((b.vehicle().height_m() - 5.0).abs() < 0.2);
    b.out.take();
    b
}

fn lat_lon_e7(p: Ned) -> [i32; 2] {
    let (lat, lon, _) = to_geodetic(&params(), &p);
    [(lat * 1e7).round() as i32, (lon * 1e7).round() as i32]
}

#[test]
fn a_reposition_flies_guided_and_outside_guided_needs_the_change_mode_flag() {
    let mut b = hovering();
    let target = Ned::new(15.0, 10.0, -8.0);
    let [x, y] = lat_lon_e7(target);
    let reposition = |flags: f32| {
        MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: -1.0,
            param2: flags,
            param4: f32::NAN,
            x,
            y,
            z: 8.0,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        })
    };
    b.send(&set_mode(CopterMode::Brake));
    b.send(&reposition(0.0));
    assert_eq!(
        b.acks().last(),
        Some(&(MavCmd::MAV_CMD_DO_REPOSITION, MavResult::MAV_RESULT_DENIED))
    );
    b.send(&reposition(1.0));
    assert_eq!(
        b.acks().last(),
        Some(&(MavCmd::MAV_CMD_DO_REPOSITION, ACCEPTED))
    );
    assert_eq!(b.ap.core.mode, CopterMode::Guided);
    b.step(15.0);
    let p = b.vehicle().true_position_m();
    assert!((p - target).norm() < 0.3, "{p:?}");
}

#[test]
fn a_global_int_position_target_is_flown_in_guided() {
    let mut b = hovering();
    let target = Ned::new(-12.0, 6.0, -3.0);
    let [lat_int, lon_int] = lat_lon_e7(target);
    b.send(&MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
        SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int,
            lon_int,
            alt: 3.0,
            type_mask: PositionTargetTypemask::from_bits_retain(0x0DF8),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ..Default::default()
        },
    ));
    b.step(12.0);
    let p = b.vehicle().true_position_m();
    assert!((p - target).norm() < 0.3, "{p:?}");
}

fn item(seq: u16, command: MavCmd, p: Ned) -> MISSION_ITEM_INT_DATA {
    let [x, y] = lat_lon_e7(p);
    MISSION_ITEM_INT_DATA {
        x,
        y,
        z: -p.z as f32,
        seq,
        command,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        autocontinue: 1,
        ..Default::default()
    }
}

#[test]
fn auto_needs_a_mission_and_mission_start_flies_it_from_the_ground() {
    let mut b = Bench::new(ArduPilot::boot);
    b.step(0.5);
    b.send(&set_mode(CopterMode::Auto));
    assert_eq!(
        b.acks(),
        vec![(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_FAILED)]
    );
    let items = [
        item(0, MavCmd::MAV_CMD_NAV_WAYPOINT, Ned::zeros()),
        item(1, MavCmd::MAV_CMD_NAV_TAKEOFF, Ned::new(0.0, 0.0, -6.0)),
        item(2, MavCmd::MAV_CMD_NAV_WAYPOINT, Ned::new(25.0, 0.0, -6.0)),
        item(3, MavCmd::MAV_CMD_NAV_LAND, Ned::new(25.0, 0.0, 0.0)),
    ];
    b.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 4,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    for i in &items {
        b.send(&MavMessage::MISSION_ITEM_INT(i.clone()));
    }
    b.send(&set_mode(CopterMode::Guided));
    b.send(&long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, ARM));
    b.send(&long(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]));
    assert_eq!(
        b.acks().last(),
        Some(&(MavCmd::MAV_CMD_MISSION_START, ACCEPTED))
    );
    assert_eq!(b.ap.core.mode, CopterMode::Auto);
    b.step(30.0);
    let reached: Vec<u16> = b
        .out
        .take()
        .iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ITEM_REACHED(r) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert_eq!(reached, vec![1, 2, 3]);
    assert_eq!(b.ap.core.mode, CopterMode::Land);
    assert!(b.vehicle().is_on_ground());
    let p = b.vehicle().true_position_m();
    assert!((p.x - 25.0).abs() < 2.0, "{p:?}");
}

fn rc(roll: u16, pitch: u16, throttle: u16) -> MavMessage {
    MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: roll,
        chan2_raw: pitch,
        chan3_raw: throttle,
        chan4_raw: 1500,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

#[test]
fn rc_override_flies_loiter_sticks_and_its_lapse_sinks_again() {
    let mut b = hovering();
    b.send(&set_mode(CopterMode::Loiter));
    // Mid-stick throttle: the altitude is held instead of sinking.
    b.step_sending(3.0, &rc(1500, 1500, 1500), 0.1);
    assert!(
        (b.vehicle().height_m() - 5.0).abs() < 0.3,
        "{}",
        b.vehicle().height_m()
    );
    // Pitch forward (low PWM): north; throttle high: up.
    b.step_sending(3.0, &rc(1500, 1100, 1900), 0.1);
    let v = b.vehicle().velocity_m_s();
    assert!(v.x > 8.0 && v.z < -1.0, "{v:?}");
    // Sticks centred: LOITER stops and holds.
    b.step_sending(6.0, &rc(1500, 1500, 1500), 0.1);
    assert!(b.vehicle().velocity_m_s().norm() < 0.2);
    // No more overrides: after RC_OVERRIDE_TIME the throttle reads its minimum again.
    let h = b.vehicle().height_m();
    b.step(4.0);
    assert!(
        b.vehicle().height_m() < h - 1.5,
        "{h} → {}",
        b.vehicle().height_m()
    );
}
