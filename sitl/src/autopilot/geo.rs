//! Local NED positions as geodetic ones and back, flat-earth around the origin: the telemetry's
//! latitudes and longitudes ([`to_geodetic`]), and the points of ground-station commands
//! (degrees·1e7, altitudes in one of MAVLink's frames) in a vehicle's local frame.

use mavlink::dialects::common::MavFrame;
use rangedock::geometry::Ned;

use super::AutopilotParams;

/// Mean Earth radius of the flat-earth conversion (m).
const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Local NED (m) → latitude, longitude (deg), altitude AMSL (m), flat-earth around the origin.
pub fn to_geodetic(params: &AutopilotParams, local_m: &Ned) -> (f64, f64, f64) {
    let lat0 = params.origin_lat_deg;
    let lat = lat0 + (local_m.x / EARTH_RADIUS_M).to_degrees();
    let lon = params.origin_lon_deg
        + (local_m.y / (EARTH_RADIUS_M * lat0.to_radians().cos())).to_degrees();
    (lat, lon, params.origin_alt_amsl_m - local_m.z)
}

/// Latitude, longitude (deg) → local north, east (m).
pub fn to_local_ne(params: &AutopilotParams, lat_deg: f64, lon_deg: f64) -> [f64; 2] {
    let lat0 = params.origin_lat_deg;
    let north = (lat_deg - lat0).to_radians() * EARTH_RADIUS_M;
    let east =
        (lon_deg - params.origin_lon_deg).to_radians() * EARTH_RADIUS_M * lat0.to_radians().cos();
    [north, east]
}

/// Local down coordinate (m) of altitude `alt_m` given in `frame`: AMSL for the GLOBAL frames,
/// above home for the RELATIVE_ALT ones (terrain is flat and at home's height here); `None`
/// for frames that carry no geodetic altitude.
pub fn to_local_down(
    params: &AutopilotParams,
    home_local_m: &Ned,
    frame: MavFrame,
    alt_m: f64,
) -> Option<f64> {
    use MavFrame::*;
    match frame {
        MAV_FRAME_GLOBAL | MAV_FRAME_GLOBAL_INT => Some(params.origin_alt_amsl_m - alt_m),
        MAV_FRAME_GLOBAL_RELATIVE_ALT
        | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        | MAV_FRAME_GLOBAL_TERRAIN_ALT
        | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => Some(home_local_m.z - alt_m),
        _ => None,
    }
}

/// A geodetic point (degrees·1e7, altitude in `frame`) in the local frame; `None` if the frame
/// is not a global one.
pub fn to_local(
    params: &AutopilotParams,
    home_local_m: &Ned,
    frame: MavFrame,
    lat_e7: i32,
    lon_e7: i32,
    alt_m: f64,
) -> Option<Ned> {
    let down = to_local_down(params, home_local_m, frame, alt_m)?;
    let [n, e] = to_local_ne(params, f64::from(lat_e7) * 1e-7, f64::from(lon_e7) * 1e-7);
    Some(Ned::new(n, e, down))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_points_survive_the_round_trip_through_geodetic() {
        let params = crate::autopilot::common::test_support::params();
        let home = Ned::new(0.0, 0.0, 0.0);
        let p = Ned::new(-42.0, 17.5, -25.0);
        let (lat, lon, alt) = to_geodetic(&params, &p);
        let back = to_local(
            &params,
            &home,
            MavFrame::MAV_FRAME_GLOBAL_INT,
            (lat * 1e7).round() as i32,
            (lon * 1e7).round() as i32,
            alt,
        )
        .unwrap();
        assert!((back - p).norm() < 0.02, "{back:?}");
        let relative = to_local_down(
            &params,
            &Ned::new(0.0, 0.0, -1.0),
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            10.0,
        );
        assert_eq!(relative, Some(-11.0));
        assert_eq!(
            to_local_down(&params, &home, MavFrame::MAV_FRAME_LOCAL_NED, 1.0),
            None
        );
    }
}
