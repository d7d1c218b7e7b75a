//! A one-vehicle world, a GCS and a stepping loop for driving a personality in unit tests.

use mavlink::MavHeader;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag,
    MavParamType, MavResult, MavState, MavType, PARAM_SET_DATA, PositionTargetTypemask,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use rangedock::geometry::Ned;
use rangedock::plant::{PlantParams, PositionErrorParams};

use super::{Now, Personality};
use crate::autopilot::messages::id;
use crate::autopilot::{AutopilotParams, Outbox};
use crate::world::{FlightParams, SimVehicle, VehicleSpec, World, WorldSpec};

/// COMMAND_LONG params that arm.
pub(crate) const ARM: [f32; 7] = [1.0, 0., 0., 0., 0., 0., 0.];

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

fn world() -> World {
    World::new(&WorldSpec {
        vehicles: vec![VehicleSpec {
            start_m: Ned::zeros(),
            yaw_rad: 0.0,
        }],
        anchor_m: Ned::new(5.0, 5.0, 0.0),
        plant: PlantParams::default_multicopter(),
        estimate_error: PositionErrorParams {
            white_std_m: 0.02,
            drift_m_per_sqrt_s: 0.002,
            ..Default::default()
        },
        height_error: Default::default(),
        flight: FlightParams::default(),
        seed: 3,
    })
}

pub(crate) fn params() -> AutopilotParams {
    AutopilotParams {
        takeoff_altitude_m: 2.5,
        origin_lat_deg: 47.0,
        origin_lon_deg: 8.0,
        origin_alt_amsl_m: 488.0,
        stream_group_rate_hz: 0.0,
    }
}

/// PARAM_SET of `name` with the float field `field` (already encoded for the stack).
pub(crate) fn param_set(name: &str, field: f32, kind: MavParamType) -> MavMessage {
    MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: field,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: kind,
    })
}

/// A ground station's HEARTBEAT.
pub(crate) fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A COMMAND_LONG to system 1's autopilot, as rangedock builds it.
pub(crate) fn long(command: MavCmd, params: [f32; 7]) -> MavMessage {
    rangedock::autopilot::translate::command(1, command, params)
}

/// SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, velocity only without yaw (mask 3527), as a
/// companion streams it.
pub(crate) fn velocity_target(north_m_s: f32, east_m_s: f32, down_m_s: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: north_m_s,
        vy: east_m_s,
        vz: down_m_s,
        type_mask: PositionTargetTypemask::from_bits_retain(3527),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    })
}

/// One personality flying in [`world`], with its outbox.
pub(crate) struct Bench<P> {
    pub(crate) ap: P,
    pub(crate) w: World,
    pub(crate) out: Outbox,
}

impl<P: Personality> Bench<P> {
    /// `boot` run at time 0 with [`params`].
    pub(crate) fn new(boot: fn(u8, AutopilotParams, f64) -> P) -> Self {
        Self {
            ap: boot(1, params(), 0.0),
            w: world(),
            out: Outbox::default(),
        }
    }

    /// Hands `msg` from the GCS to the autopilot at the world's current time.
    pub(crate) fn send(&mut self, msg: &MavMessage) {
        let t_s = self.w.time_s();
        let v = self.w.vehicle_mut(0).unwrap();
        self.ap
            .handle(&GCS, msg, &mut Now::new(v, t_s, &mut self.out));
    }

    /// Runs the world and the autopilot for `seconds` in 5 ms steps.
    pub(crate) fn step(&mut self, seconds: f64) {
        for _ in 0..(seconds / 0.005).round() as usize {
            let events = self.w.step(0.005);
            let t_s = self.w.time_s();
            let now = &mut Now::new(self.w.vehicle_mut(0).unwrap(), t_s, &mut self.out);
            for (_, e) in events {
                self.ap.on_event(e, now);
            }
            self.ap.tick(now);
        }
    }

    /// Like [`Bench::step`], handing `msg` to the autopilot every `period_s`.
    pub(crate) fn step_sending(&mut self, seconds: f64, msg: &MavMessage, period_s: f64) {
        for _ in 0..(seconds / period_s).round() as usize {
            self.send(msg);
            self.step(period_s);
        }
    }

    /// The STATUSTEXTs sent so far (the outbox is emptied).
    pub(crate) fn texts(&mut self) -> Vec<String> {
        self.out
            .take()
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_owned()),
                _ => None,
            })
            .collect()
    }

    /// The landed states of the EXTENDED_SYS_STATEs sent so far (the outbox is emptied).
    pub(crate) fn landed_states(&mut self) -> Vec<MavLandedState> {
        self.out
            .take()
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::EXTENDED_SYS_STATE(s) => Some(s.landed_state),
                _ => None,
            })
            .collect()
    }

    /// In the air: REQUEST_MESSAGE of EXTENDED_SYS_STATE is answered with the ACK, then the
    /// state IN_AIR; NAV_LAND then shows LANDING, and ON_GROUND once down.
    pub(crate) fn request_landed_state_in_air_then_land(&mut self) {
        use MavLandedState::*;
        let request = [id::EXTENDED_SYS_STATE as f32, 0., 0., 0., 0., 0., 0.];
        self.send(&long(MavCmd::MAV_CMD_REQUEST_MESSAGE, request));
        let sent = self.out.take();
        assert!(
            matches!(sent.as_slice(),
                [MavMessage::COMMAND_ACK(a), MavMessage::EXTENDED_SYS_STATE(s)]
                    if a.result == MavResult::MAV_RESULT_ACCEPTED
                        && s.landed_state == MAV_LANDED_STATE_IN_AIR),
            "{sent:?}"
        );
        self.send(&long(MavCmd::MAV_CMD_NAV_LAND, [0.0; 7]));
        self.step(1.0);
        assert_eq!(self.landed_states().last(), Some(&MAV_LANDED_STATE_LANDING));
        self.step(10.0);
        assert_eq!(
            self.landed_states().last(),
            Some(&MAV_LANDED_STATE_ON_GROUND)
        );
    }

    pub(crate) fn vehicle(&self) -> &SimVehicle {
        self.w.vehicle(0).unwrap()
    }

    /// The COMMAND_ACKs sent so far (the outbox is emptied).
    pub(crate) fn acks(&mut self) -> Vec<(MavCmd, MavResult)> {
        acks(&mut self.out)
    }

    /// The PARAM_VALUEs sent so far as (name, field, index, count); the outbox is emptied.
    pub(crate) fn param_values(&mut self) -> Vec<(String, f32, u16, u16)> {
        self.out
            .take()
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::PARAM_VALUE(v) => Some((
                    v.param_id.to_str().unwrap_or("").to_owned(),
                    v.param_value,
                    v.param_index,
                    v.param_count,
                )),
                _ => None,
            })
            .collect()
    }

    /// How many messages with id `message_id` were sent so far (the outbox is emptied).
    pub(crate) fn count_sent(&mut self, message_id: u32) -> usize {
        use mavlink::Message;
        self.out
            .take()
            .into_iter()
            .filter(|m| m.message_id() == message_id)
            .count()
    }
}

/// The COMMAND_ACKs sent so far (the outbox is emptied).
fn acks(out: &mut Outbox) -> Vec<(MavCmd, MavResult)> {
    out.take()
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
            _ => None,
        })
        .collect()
}

/// LANDING_TARGET with a valid position (x, y, z) in `frame`, `distance` its length.
pub(crate) fn landing_target(frame: MavFrame, north: f32, east: f32, down: f32) -> MavMessage {
    use mavlink::dialects::common::{LANDING_TARGET_DATA, LandingTargetType, MavBool};
    let distance = (north * north + east * east + down * down).sqrt();
    MavMessage::LANDING_TARGET(LANDING_TARGET_DATA {
        time_usec: 0,
        angle_x: 0.0,
        angle_y: 0.0,
        distance,
        size_x: 0.0,
        size_y: 0.0,
        target_num: 0,
        frame,
        x: north,
        y: east,
        z: down,
        q: [1.0, 0.0, 0.0, 0.0],
        mavtype: LandingTargetType::LANDING_TARGET_TYPE_RADIO_BEACON,
        position_valid: MavBool::MAV_BOOL_TRUE,
    })
}
