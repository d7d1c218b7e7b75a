//! SET_POSITION_TARGET_LOCAL_NED → [`Guidance`], as each stack interprets frame and type_mask
//! (`mavlink.md` §1.4 for PX4, §2.4 for ArduPilot).

use mavlink::dialects::common::{MavFrame, SET_POSITION_TARGET_LOCAL_NED_DATA};
use rangedock::geometry::Ned;

use crate::world::{AxisTarget, Guidance, YawTarget};

/// type_mask bits (1 = ignore the field).
pub mod mask {
    pub const X: u16 = 1;
    pub const Y: u16 = 2;
    pub const Z: u16 = 4;
    pub const VX: u16 = 8;
    pub const VY: u16 = 16;
    pub const VZ: u16 = 32;
    pub const AX: u16 = 64;
    pub const AY: u16 = 128;
    pub const AZ: u16 = 256;
    pub const FORCE_SET: u16 = 512;
    pub const YAW: u16 = 1024;
    pub const YAW_RATE: u16 = 2048;
    pub const POSITION: u16 = X | Y | Z;
    pub const VELOCITY: u16 = VX | VY | VZ;
    pub const ACCELERATION: u16 = AX | AY | AZ;
}

/// Why a setpoint was not applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SetpointRejection {
    #[error("coordinate frame {0} unsupported")]
    Frame(u32),
    #[error("force setpoints unsupported")]
    Force,
    #[error("acceleration-only setpoints are not simulated")]
    AccelerationOnly,
    #[error("invalid type_mask combination {0:#06x}")]
    Combination(u16),
}

/// Rotates a body-frame (forward, right, down) vector into NED by heading `yaw_rad`.
pub fn body_to_ned(v: &Ned, yaw_rad: f64) -> Ned {
    let (s, c) = yaw_rad.sin_cos();
    Ned::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

fn finite(v: f32) -> Option<f64> {
    v.is_finite().then_some(f64::from(v))
}

/// Where the vehicle is and points, for relative frames (m, local NED; rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position_m: Ned,
    pub yaw_rad: f64,
}

/// `guidance` with its horizontal velocity targets scaled down to at most `max_m_s` (PX4
/// `MPC_XY_VEL_MAX`: the position controller limits the horizontal velocity setpoint of every
/// mode, offboard included). Position targets and other guidance pass unchanged.
pub fn clamp_horizontal_speed(guidance: Guidance, max_m_s: f64) -> Guidance {
    let Guidance::Track { mut axes, yaw } = guidance else {
        return guidance;
    };
    let (Some(vn), Some(ve)) = (axes[0].velocity_m_s, axes[1].velocity_m_s) else {
        return guidance;
    };
    let speed = vn.hypot(ve);
    if speed > max_m_s && max_m_s >= 0.0 {
        let k = max_m_s / speed;
        axes[0].velocity_m_s = Some(vn * k);
        axes[1].velocity_m_s = Some(ve * k);
    }
    Guidance::Track { axes, yaw }
}

/// PX4: only LOCAL_NED and BODY_NED; each field is used unless its own bit is set; BODY_NED
/// rotates by the heading (PX4 v1.12 rotated by the full attitude — level flight here).
pub fn px4_guidance(
    sp: &SET_POSITION_TARGET_LOCAL_NED_DATA,
    pose: &Pose,
) -> Result<Guidance, SetpointRejection> {
    let bits = sp.type_mask.bits();
    let body = match sp.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => false,
        MavFrame::MAV_FRAME_BODY_NED => true,
        other => return Err(SetpointRejection::Frame(other as u32)),
    };
    let accel_used = bits & mask::ACCELERATION != mask::ACCELERATION;
    if bits & mask::FORCE_SET != 0 && accel_used {
        return Err(SetpointRejection::Force);
    }
    let pick = |bit: u16, value: f32| (bits & bit == 0).then(|| finite(value)).flatten();
    let mut position = [
        pick(mask::X, sp.x),
        pick(mask::Y, sp.y),
        pick(mask::Z, sp.z),
    ];
    let mut velocity = [
        pick(mask::VX, sp.vx),
        pick(mask::VY, sp.vy),
        pick(mask::VZ, sp.vz),
    ];
    if accel_used && position.iter().chain(&velocity).all(Option::is_none) {
        return Err(SetpointRejection::AccelerationOnly);
    }
    if body {
        let rotate = |xyz: [Option<f64>; 3], offset: Option<&Ned>| -> [Option<f64>; 3] {
            let v = Ned::new(
                xyz[0].unwrap_or(0.0),
                xyz[1].unwrap_or(0.0),
                xyz[2].unwrap_or(0.0),
            );
            let mut r = body_to_ned(&v, pose.yaw_rad);
            if let Some(o) = offset {
                r += o;
            }
            let horizontal = xyz[0].is_some() || xyz[1].is_some();
            [
                horizontal.then_some(r.x),
                horizontal.then_some(r.y),
                xyz[2].map(|_| r.z),
            ]
        };
        velocity = rotate(velocity, None);
        position = rotate(position, Some(&pose.position_m));
    }
    let yaw_offset = if body { pose.yaw_rad } else { 0.0 };
    let yaw = if let Some(yaw) = pick(mask::YAW, sp.yaw) {
        YawTarget::Angle(yaw + yaw_offset)
    } else if let Some(rate) = pick(mask::YAW_RATE, sp.yaw_rate) {
        YawTarget::Rate(rate)
    } else {
        YawTarget::Hold
    };
    Ok(Guidance::Track {
        axes: std::array::from_fn(|k| AxisTarget {
            position_m: position[k],
            velocity_m_s: velocity[k],
        }),
        yaw,
    })
}

/// What ArduCopter GUIDED does with one setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ArduPilotTarget {
    /// Track position and/or velocity (the velocity part is subject to GUID_TIMEOUT).
    Track {
        guidance: Guidance,
        /// Whether the target contains a velocity (times out after GUID_TIMEOUT).
        has_velocity: bool,
    },
    /// Invalid frame or combination: `mode_guided.init(true)` — stop and hold.
    Stop(SetpointRejection),
}

/// ArduCopter: any bit of a group set ignores the whole group; pos+vel, vel, pos accepted
/// (accel-only is not simulated); LOCAL_OFFSET_NED / BODY_* positions are relative to the
/// vehicle, BODY_* rotate x/y by the heading and make yaw relative.
pub fn ardupilot_target(sp: &SET_POSITION_TARGET_LOCAL_NED_DATA, pose: &Pose) -> ArduPilotTarget {
    let bits = sp.type_mask.bits();
    let (body, offset) = match sp.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => (false, false),
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => (false, true),
        MavFrame::MAV_FRAME_BODY_NED | MavFrame::MAV_FRAME_BODY_OFFSET_NED => (true, true),
        other => return ArduPilotTarget::Stop(SetpointRejection::Frame(other as u32)),
    };
    let pos_ignore = bits & mask::POSITION != 0;
    let vel_ignore = bits & mask::VELOCITY != 0;
    let acc_ignore = bits & mask::ACCELERATION != 0;
    let force = bits & mask::FORCE_SET != 0;
    if force && !acc_ignore {
        return ArduPilotTarget::Stop(SetpointRejection::Force);
    }
    let use_pos = !pos_ignore;
    let use_vel = !vel_ignore;
    if !use_pos && !use_vel {
        return ArduPilotTarget::Stop(if acc_ignore {
            SetpointRejection::Combination(bits)
        } else {
            SetpointRejection::AccelerationOnly
        });
    }
    let values = |x: f32, y: f32, z: f32| {
        Ned::new(
            finite(x).unwrap_or(0.0),
            finite(y).unwrap_or(0.0),
            finite(z).unwrap_or(0.0),
        )
    };
    let mut position = values(sp.x, sp.y, sp.z);
    let mut velocity = values(sp.vx, sp.vy, sp.vz);
    if body {
        position = body_to_ned(&position, pose.yaw_rad);
        velocity = body_to_ned(&velocity, pose.yaw_rad);
    }
    if offset {
        position += pose.position_m;
    }
    let yaw_offset = if body { pose.yaw_rad } else { 0.0 };
    let yaw = if bits & mask::YAW == 0 && sp.yaw.is_finite() {
        YawTarget::Angle(f64::from(sp.yaw) + yaw_offset)
    } else if bits & mask::YAW_RATE == 0 && sp.yaw_rate.is_finite() {
        YawTarget::Rate(f64::from(sp.yaw_rate))
    } else {
        // WP_YAW_BEHAVIOR would turn the copter toward travel; hold heading here.
        YawTarget::Hold
    };
    let axes = std::array::from_fn(|k| AxisTarget {
        position_m: use_pos.then_some(position[k]),
        velocity_m_s: use_vel.then_some(velocity[k]),
    });
    ArduPilotTarget::Track {
        guidance: Guidance::Track { axes, yaw },
        has_velocity: use_vel,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::PositionTargetTypemask;

    fn setpoint(frame: MavFrame, type_mask: u16) -> SET_POSITION_TARGET_LOCAL_NED_DATA {
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: 0,
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.5,
            vy: -0.5,
            vz: 0.0,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 0.3,
            yaw_rate: 0.1,
            type_mask: PositionTargetTypemask::from_bits_retain(type_mask),
            target_system: 1,
            target_component: 1,
            coordinate_frame: frame,
        }
    }

    const POSE: Pose = Pose {
        position_m: Ned::new(10.0, 0.0, -2.0),
        yaw_rad: std::f64::consts::FRAC_PI_2,
    };

    #[test]
    fn masks_match_the_documented_values() {
        assert_eq!(mask::POSITION | mask::ACCELERATION | mask::YAW_RATE, 2503);
        assert_eq!(mask::POSITION | mask::ACCELERATION | mask::YAW, 1479);
        assert_eq!(
            mask::POSITION | mask::ACCELERATION | mask::YAW | mask::YAW_RATE,
            3527
        );
    }

    #[test]
    fn px4_velocity_with_yaw_uses_velocity_and_yaw_only() {
        let g = px4_guidance(&setpoint(MavFrame::MAV_FRAME_LOCAL_NED, 2503), &POSE).unwrap();
        let Guidance::Track { axes, yaw } = g else {
            panic!("{g:?}")
        };
        assert_eq!(axes[0].position_m, None);
        assert_eq!(axes[0].velocity_m_s, Some(0.5));
        assert_eq!(axes[1].velocity_m_s, Some(-0.5));
        assert!(matches!(yaw, YawTarget::Angle(a) if (a - 0.3).abs() < 1e-6));
    }

    #[test]
    fn px4_rejects_frames_other_than_local_and_body_ned() {
        let r = px4_guidance(&setpoint(MavFrame::MAV_FRAME_LOCAL_OFFSET_NED, 3527), &POSE);
        assert_eq!(r, Err(SetpointRejection::Frame(7)));
    }

    #[test]
    fn px4_body_velocity_is_rotated_by_heading() {
        let g = px4_guidance(&setpoint(MavFrame::MAV_FRAME_BODY_NED, 1479), &POSE).unwrap();
        let Guidance::Track { axes, yaw } = g else {
            panic!("{g:?}")
        };
        // forward 0.5, right −0.5 while facing east → north 0.5, east 0.5
        assert!((axes[0].velocity_m_s.unwrap() - 0.5).abs() < 1e-6);
        assert!((axes[1].velocity_m_s.unwrap() - 0.5).abs() < 1e-6);
        assert!(matches!(yaw, YawTarget::Rate(r) if (r - 0.1).abs() < 1e-6));
    }

    #[test]
    fn ardupilot_ignores_a_group_when_any_of_its_bits_is_set() {
        // Only VX ignored → the whole velocity group is ignored → position-only target.
        let t = ardupilot_target(
            &setpoint(MavFrame::MAV_FRAME_LOCAL_NED, 8 | 448 | 3072),
            &POSE,
        );
        let ArduPilotTarget::Track {
            guidance: Guidance::Track { axes, .. },
            has_velocity,
        } = t
        else {
            panic!("{t:?}")
        };
        assert!(!has_velocity);
        assert_eq!(axes[0].velocity_m_s, None);
        assert_eq!(axes[0].position_m, Some(1.0));
    }

    #[test]
    fn ardupilot_stops_on_unsupported_frames_and_combinations() {
        let t = ardupilot_target(&setpoint(MavFrame::MAV_FRAME_GLOBAL, 3527), &POSE);
        assert!(matches!(
            t,
            ArduPilotTarget::Stop(SetpointRejection::Frame(0))
        ));
        let t = ardupilot_target(&setpoint(MavFrame::MAV_FRAME_LOCAL_NED, 0x0FFF), &POSE);
        assert!(matches!(t, ArduPilotTarget::Stop(_)));
    }

    #[test]
    fn ardupilot_offset_frame_positions_are_relative_to_the_vehicle() {
        let t = ardupilot_target(&setpoint(MavFrame::MAV_FRAME_LOCAL_OFFSET_NED, 3576), &POSE);
        let ArduPilotTarget::Track {
            guidance: Guidance::Track { axes, .. },
            ..
        } = t
        else {
            panic!("{t:?}")
        };
        assert_eq!(axes[0].position_m, Some(11.0));
        assert_eq!(axes[2].position_m, Some(-5.0));
    }
}
