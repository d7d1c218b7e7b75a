//! Raw sensor telemetry: GPS_RAW_INT from the simulated receiver and HIGHRES_IMU from the
//! simulated accelerometer, gyroscope, magnetometer and barometer.
//!
//! PX4 streams both on its onboard link from boot (HIGHRES_IMU at 50 Hz, GPS_RAW_INT with
//! every GPS update; PX4-Autopilot src/modules/mavlink/mavlink_main.cpp
//! `Mavlink::configure_streams_to_default`, MAVLINK_MODE_ONBOARD) and both answer
//! SET_MESSAGE_INTERVAL for them. The receiver is the truth of the world (a 3-D fix with 10
//! satellites, 0.8 m horizontal accuracy) until a failure injection switches it off; then it
//! reports no fix.

use mavlink::dialects::common::{
    GPS_RAW_INT_DATA, GpsFixType, HIGHRES_IMU_DATA, HighresImuUpdatedFlags, MavMessage,
};
use rangedock::geometry::Ned;

use super::AutopilotParams;
use super::geo::to_geodetic;
use crate::world::{GRAVITY_M_S2, SimVehicle};

/// The Earth's field near the default origin (Zurich), NED (gauss): about 0.21 north,
/// 0.43 down (NOAA World Magnetic Model, rounded).
const EARTH_FIELD_GAUSS: [f64; 3] = [0.21, 0.005, 0.43];
/// Sea-level standard pressure (hPa) and the barometric formula's constants.
const SEA_LEVEL_HPA: f64 = 1013.25;

/// GPS_RAW_INT: the vehicle's true position (its receiver's fix), or no fix while the receiver
/// is off.
pub fn gps_raw_int(v: &SimVehicle, params: &AutopilotParams, now_s: f64) -> MavMessage {
    let time_usec = (now_s * 1e6) as u64;
    if !v.gps_on() {
        return MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            time_usec,
            fix_type: GpsFixType::GPS_FIX_TYPE_NO_FIX,
            eph: u16::MAX,
            epv: u16::MAX,
            vel: u16::MAX,
            cog: u16::MAX,
            ..Default::default()
        });
    }
    let local = v.true_position_m() - v.start_m();
    let (lat, lon, alt) = to_geodetic(params, &local);
    let vel = v.velocity_m_s();
    let ground_speed = vel.x.hypot(vel.y);
    let cog_deg = vel.y.atan2(vel.x).to_degrees().rem_euclid(360.0);
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec,
        lat: (lat * 1e7).round() as i32,
        lon: (lon * 1e7).round() as i32,
        alt: (alt * 1000.0).round() as i32,
        eph: 80,
        epv: 120,
        vel: (ground_speed * 100.0).round() as u16,
        cog: (cog_deg * 100.0).round() as u16,
        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
        satellites_visible: 10,
        alt_ellipsoid: (alt * 1000.0).round() as i32,
        h_acc: 800,
        v_acc: 1200,
        vel_acc: 200,
        hdg_acc: 0,
        yaw: 0,
    })
}

/// Rotates a NED vector into the body's forward-right-down axes by heading `yaw_rad` (level
/// attitude; the tilt of a few degrees the model flies with is neglected).
fn ned_to_frd(v: &Ned, yaw_rad: f64) -> [f64; 3] {
    let (s, c) = yaw_rad.sin_cos();
    [c * v.x + s * v.y, -s * v.x + c * v.y, v.z]
}

/// HIGHRES_IMU: specific force (acceleration minus gravity), yaw rate, the Earth's field and
/// the standard-atmosphere pressure at the vehicle's altitude, in the body frame.
pub fn highres_imu(v: &SimVehicle, params: &AutopilotParams, now_s: f64) -> MavMessage {
    let a = v.acceleration_m_s2();
    let specific_force = Ned::new(a.x, a.y, a.z - GRAVITY_M_S2);
    let [ax, ay, az] = ned_to_frd(&specific_force, v.yaw_rad());
    let field = Ned::new(
        EARTH_FIELD_GAUSS[0],
        EARTH_FIELD_GAUSS[1],
        EARTH_FIELD_GAUSS[2],
    );
    let [mx, my, mz] = ned_to_frd(&field, v.yaw_rad());
    let alt_amsl_m = params.origin_alt_amsl_m - (v.true_position_m().z - v.start_m().z);
    let pressure_hpa = SEA_LEVEL_HPA * (1.0 - 2.255_77e-5 * alt_amsl_m).powf(5.255_88);
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: (now_s * 1e6) as u64,
        xacc: ax as f32,
        yacc: ay as f32,
        zacc: az as f32,
        xgyro: 0.0,
        ygyro: 0.0,
        zgyro: v.yaw_rate_rad_s() as f32,
        xmag: mx as f32,
        ymag: my as f32,
        zmag: mz as f32,
        abs_pressure: pressure_hpa as f32,
        diff_pressure: 0.0,
        pressure_alt: alt_amsl_m as f32,
        temperature: 20.0,
        fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0x1FFF),
        id: 0,
    })
}
