//! Telemetry the personalities stream, and their per-message stream scheduler.

use std::collections::BTreeMap;

use mavlink::MessageData;
use mavlink::dialects::common::{
    ATTITUDE_DATA, AUTOPILOT_VERSION_DATA, EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA,
    HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavLandedState, MavMessage, MavProtocolCapability,
    MavSysStatusSensor, MavSysStatusSensorExtended, MavVtolState, SYS_STATUS_DATA,
};
use rangedock::geometry::Ned;

use super::AutopilotParams;
use crate::world::{LandedState, SimVehicle};

/// Message ids the personalities can stream or send on request.
pub mod id {
    use super::*;
    pub const HEARTBEAT: u32 = 0;
    pub const SYS_STATUS: u32 = SYS_STATUS_DATA::ID;
    pub const ATTITUDE: u32 = ATTITUDE_DATA::ID;
    pub const LOCAL_POSITION_NED: u32 = LOCAL_POSITION_NED_DATA::ID;
    pub const GLOBAL_POSITION_INT: u32 = GLOBAL_POSITION_INT_DATA::ID;
    pub const AUTOPILOT_VERSION: u32 = AUTOPILOT_VERSION_DATA::ID;
    pub const HOME_POSITION: u32 = HOME_POSITION_DATA::ID;
    pub const EXTENDED_SYS_STATE: u32 = EXTENDED_SYS_STATE_DATA::ID;
    pub const GPS_RAW_INT: u32 = mavlink::dialects::common::GPS_RAW_INT_DATA::ID;
    pub const HIGHRES_IMU: u32 = mavlink::dialects::common::HIGHRES_IMU_DATA::ID;
}

/// Which messages are streamed, and when each is due next (simulation seconds).
#[derive(Debug, Clone, Default)]
pub struct StreamTable {
    streams: BTreeMap<u32, (f64, f64)>,
}

impl StreamTable {
    /// Streams `message_id` every `interval_s`, or stops it (`None`).
    pub fn set(&mut self, message_id: u32, interval_s: Option<f64>, now_s: f64) {
        match interval_s {
            Some(interval) if interval > 0.0 => {
                self.streams.insert(message_id, (interval, now_s));
            }
            _ => {
                self.streams.remove(&message_id);
            }
        }
    }

    /// Current interval of a stream (s).
    pub fn interval_s(&self, message_id: u32) -> Option<f64> {
        self.streams.get(&message_id).map(|(interval, _)| *interval)
    }

    /// Ids of the streams due at `now_s`; each is rescheduled one interval later (without
    /// accumulating a backlog when the caller is late).
    pub fn due(&mut self, now_s: f64) -> Vec<u32> {
        let mut due = Vec::new();
        for (id, (interval, next)) in &mut self.streams {
            if *next <= now_s + 1e-9 {
                due.push(*id);
                *next += *interval;
                if *next < now_s {
                    *next = now_s + *interval;
                }
            }
        }
        due
    }

    pub fn clear(&mut self) {
        self.streams.clear();
    }
}

/// Milliseconds since boot, as carried in `time_boot_ms` fields.
pub fn time_boot_ms(now_s: f64, boot_s: f64) -> u32 {
    ((now_s - boot_s).max(0.0) * 1000.0) as u64 as u32
}

pub use super::geo::to_geodetic;

pub fn local_position_ned(v: &SimVehicle, now_s: f64, boot_s: f64) -> Option<MavMessage> {
    let p = v.estimated_position_m(now_s)?;
    let vel = v.velocity_m_s();
    Some(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(now_s, boot_s),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: vel.x as f32,
        vy: vel.y as f32,
        vz: vel.z as f32,
    }))
}

pub fn global_position_int(
    v: &SimVehicle,
    params: &AutopilotParams,
    now_s: f64,
    boot_s: f64,
) -> Option<MavMessage> {
    let p = v.estimated_position_m(now_s)?;
    let (lat, lon, alt) = to_geodetic(params, &p);
    let vel = v.velocity_m_s();
    let hdg = (v.yaw_rad().to_degrees().rem_euclid(360.0) * 100.0) as u16;
    Some(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: time_boot_ms(now_s, boot_s),
        lat: (lat * 1e7) as i32,
        lon: (lon * 1e7) as i32,
        alt: (alt * 1000.0) as i32,
        relative_alt: (-p.z * 1000.0) as i32,
        vx: (vel.x * 100.0) as i16,
        vy: (vel.y * 100.0) as i16,
        vz: (vel.z * 100.0) as i16,
        hdg,
    }))
}

pub fn attitude(v: &SimVehicle, now_s: f64, boot_s: f64) -> MavMessage {
    let (roll, pitch) = v.roll_pitch_rad();
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: time_boot_ms(now_s, boot_s),
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: v.yaw_rad() as f32,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        yawspeed: v.yaw_rate_rad_s() as f32,
    })
}

pub fn extended_sys_state(v: &SimVehicle) -> MavMessage {
    let landed_state = match v.landed_state() {
        LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
        LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
        LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
    };
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state,
    })
}

/// SYS_STATUS: IMU, GPS and position sensors present; position health follows the estimate;
/// the pre-arm bit is healthy when arming checks would pass (MAVSDK `is_armable`).
pub fn sys_status(position_ok: bool, armable: bool) -> MavMessage {
    let present = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK
        | MavSysStatusSensor::MAV_SYS_STATUS_AHRS;
    let mut health = present;
    if !position_ok {
        health.remove(
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_VISION_POSITION
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL,
        );
    }
    if !armable {
        health.remove(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
    }
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: health,
        load: 200,
        voltage_battery: 16_200,
        current_battery: 1_000,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: 90,
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    })
}

/// HOME_POSITION for a home at `home_local_m` (m, local NED).
pub fn home_position(params: &AutopilotParams, home_local_m: &Ned, now_s: f64) -> MavMessage {
    let (lat, lon, alt) = to_geodetic(params, home_local_m);
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: (lat * 1e7) as i32,
        longitude: (lon * 1e7) as i32,
        altitude: (alt * 1000.0) as i32,
        x: home_local_m.x as f32,
        y: home_local_m.y as f32,
        z: home_local_m.z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: (now_s * 1e6) as u64,
    })
}

/// AUTOPILOT_VERSION with the capabilities both stacks report for what we implement, plus the
/// stack's own (`extra`: its parameter encoding).
pub fn autopilot_version(
    flight_sw_version: u32,
    system_id: u8,
    extra: MavProtocolCapability,
) -> MavMessage {
    let capabilities = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | extra;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities,
        uid: 0x5175_0000 + u64::from(system_id),
        flight_sw_version,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

/// What a telemetry builder needs besides the vehicle.
#[derive(Debug, Clone, Copy)]
pub struct TelemetryContext<'a> {
    pub params: &'a AutopilotParams,
    /// Home (m, local NED).
    pub home_local_m: Ned,
    pub now_s: f64,
    pub boot_s: f64,
    /// Whether arming checks would pass now.
    pub armable: bool,
    /// AUTOPILOT_VERSION.flight_sw_version.
    pub flight_sw_version: u32,
    /// Capabilities of this stack beyond the common ones (its parameter encoding).
    pub capabilities: MavProtocolCapability,
    pub system_id: u8,
}

/// Builds message `message_id` (anything but HEARTBEAT); `None` if this stub cannot produce it,
/// or it has no valid content now (no position estimate).
pub fn build(message_id: u32, v: &SimVehicle, ctx: &TelemetryContext<'_>) -> Option<MavMessage> {
    let position_ok = v.has_position_estimate(ctx.now_s);
    match message_id {
        id::SYS_STATUS => Some(sys_status(position_ok, ctx.armable)),
        id::ATTITUDE => Some(attitude(v, ctx.now_s, ctx.boot_s)),
        id::LOCAL_POSITION_NED => local_position_ned(v, ctx.now_s, ctx.boot_s),
        id::GLOBAL_POSITION_INT => global_position_int(v, ctx.params, ctx.now_s, ctx.boot_s),
        id::HOME_POSITION => {
            position_ok.then(|| home_position(ctx.params, &ctx.home_local_m, ctx.now_s))
        }
        id::EXTENDED_SYS_STATE => Some(extended_sys_state(v)),
        id::GPS_RAW_INT => Some(super::sensors::gps_raw_int(v, ctx.params, ctx.now_s)),
        id::HIGHRES_IMU => Some(super::sensors::highres_imu(v, ctx.params, ctx.now_s)),
        id::AUTOPILOT_VERSION => Some(autopilot_version(
            ctx.flight_sw_version,
            ctx.system_id,
            ctx.capabilities,
        )),
        _ => None,
    }
}

/// Whether [`build`] knows message `message_id` at all (for SET_MESSAGE_INTERVAL answers).
pub fn is_buildable(message_id: u32) -> bool {
    matches!(
        message_id,
        id::SYS_STATUS
            | id::ATTITUDE
            | id::LOCAL_POSITION_NED
            | id::GLOBAL_POSITION_INT
            | id::HOME_POSITION
            | id::EXTENDED_SYS_STATE
            | id::GPS_RAW_INT
            | id::HIGHRES_IMU
            | id::AUTOPILOT_VERSION
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_fire_at_their_interval_without_backlog() {
        let mut t = StreamTable::default();
        t.set(32, Some(0.1), 0.0);
        assert_eq!(t.due(0.0), vec![32]);
        assert!(t.due(0.05).is_empty());
        assert_eq!(t.due(0.1), vec![32]);
        // Late by many intervals: one message, not a burst.
        assert_eq!(t.due(5.0), vec![32]);
        assert!(t.due(5.05).is_empty());
        t.set(32, None, 5.0);
        assert!(t.due(10.0).is_empty());
    }

    #[test]
    fn geodetic_conversion_moves_north_by_latitude() {
        let params = AutopilotParams {
            takeoff_altitude_m: 2.5,
            origin_lat_deg: 47.0,
            origin_lon_deg: 8.0,
            origin_alt_amsl_m: 488.0,
            stream_group_rate_hz: 0.0,
        };
        let (lat, lon, alt) = to_geodetic(&params, &Ned::new(111.19, 0.0, -10.0));
        assert!((lat - 47.001).abs() < 1e-5, "{lat}");
        assert_eq!(lon, 8.0);
        assert_eq!(alt, 498.0);
    }
}
