//! What a law's velocity becomes on the wire: the 2-D altitude hold, the saturation to the speed
//! bound U (11), the held heading, and the zero setpoint every stop sends.

use super::*;

/// 2-D altitude hold: proportional gain (1/s) and its share of the speed bound U.
pub(super) const ALTITUDE_HOLD_GAIN: f64 = 1.0;

pub(super) const ALTITUDE_HOLD_SHARE_OF_U: f64 = 0.5;

/// Docked hold: proportional gain (1/s) towards the estimated docking point, the altitude
/// hold's; the setpoint is saturated to U like every other.
pub(super) const POSITION_HOLD_GAIN: f64 = ALTITUDE_HOLD_GAIN;

pub use crate::geometry::horizontal_range;

/// Saturate to the speed bound U with the law's own projection (11), so no setpoint ever
/// exceeds it.
pub fn clamp_speed(v: Ned, max_speed_m_s: f64) -> Ned {
    crate::docking::controller::project_to_speed_bound(&v, max_speed_m_s).0
}

impl MissionControl {
    pub(super) fn setpoint(&self, velocity: Ned, yaw_rad: f64, out: &mut Out) {
        if let Some(target_system) = self.vehicle.system_id {
            out.sends.push(Outgoing::Setpoint {
                target_system,
                time_boot_ms: self.vehicle.time_boot_ms,
                velocity_m_s: array(&velocity),
                yaw_rad,
            });
        }
    }

    pub(super) fn zero_setpoint(&self, out: &mut Out) {
        let yaw = self.vehicle.yaw_rad.unwrap_or(self.hold_yaw_rad);
        self.setpoint(Ned::zeros(), yaw, out);
    }

    /// A law's velocity as it is sent: in 2-D the vertical part is the altitude hold's (a
    /// P-controller to `altitude_m`, within its share of U), and the whole is saturated to U
    /// (11), so no setpoint ever exceeds it.
    pub(super) fn shape_setpoint(&self, velocity: Ned, position: Ned) -> Ned {
        let u_max = self.max_speed_m_s;
        let mut command = velocity;
        if self.dimension == Dimension::Two {
            let target_down = -self.settings.altitude_m;
            let limit = ALTITUDE_HOLD_SHARE_OF_U * u_max;
            command.z = (ALTITUDE_HOLD_GAIN * (target_down - position.z)).clamp(-limit, limit);
        }
        clamp_speed(command, u_max)
    }
}
