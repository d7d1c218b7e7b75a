//! Steering laws the automatic modes share, each turned into [`Guidance`] for the world's
//! velocity-tracking vehicle every tick: flying to a point at a cruise speed (missions,
//! reposition, follow-me), flying a circle (orbit), and flying an attitude (offboard
//! SET_ATTITUDE_TARGET).

use mavlink::dialects::common::SET_ATTITUDE_TARGET_DATA;
use rangedock::geometry::Ned;

use crate::world::{AxisTarget, GRAVITY_M_S2, Guidance, YawTarget};

/// Gain from position error to approach speed (1/s), as the world's position loop.
const APPROACH_GAIN_PER_S: f64 = 1.0;

/// Flies straight to `target` at up to `speed_m_s` horizontally, slowing in proportion to the
/// distance for the last metres; the altitude is a position target.
pub fn approach(here: Ned, target: Ned, speed_m_s: f64, yaw: YawTarget) -> Guidance {
    let (dn, de) = (target.x - here.x, target.y - here.y);
    let distance = dn.hypot(de);
    let speed = (APPROACH_GAIN_PER_S * distance).min(speed_m_s.max(0.0));
    let (vn, ve) = if distance > 1e-6 {
        (dn / distance * speed, de / distance * speed)
    } else {
        (0.0, 0.0)
    };
    Guidance::Track {
        axes: [
            AxisTarget {
                position_m: None,
                velocity_m_s: Some(vn),
            },
            AxisTarget {
                position_m: None,
                velocity_m_s: Some(ve),
            },
            AxisTarget {
                position_m: Some(target.z),
                velocity_m_s: None,
            },
        ],
        yaw,
    }
}

/// Horizontal distance between two points (m).
pub fn horizontal_distance_m(a: Ned, b: Ned) -> f64 {
    (a.x - b.x).hypot(a.y - b.y)
}

/// Where an orbit keeps its nose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OrbitYaw {
    /// Facing the centre (ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER, PX4's default).
    FrontToCentre,
    /// The heading it had when the orbit started.
    Hold(f64),
    /// Tangent to the circle, flying forward.
    FrontTangent,
}

/// A circle: centre (local north, east), signed radius (negative: counter-clockwise seen from
/// above), tangential speed and altitude (local down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub centre_ne_m: [f64; 2],
    pub radius_m: f64,
    pub speed_m_s: f64,
    pub down_m: f64,
    pub yaw: OrbitYaw,
}

impl Circle {
    /// Flies to the nearest point of the circle and around it: the tangential speed plus a
    /// radial correction proportional to the radius error (capped at `approach_m_s`).
    pub fn guidance(&self, here: Ned, approach_m_s: f64) -> Guidance {
        let (rn, re) = (here.x - self.centre_ne_m[0], here.y - self.centre_ne_m[1]);
        let d = rn.hypot(re).max(1e-3);
        let (un, ue) = (rn / d, re / d);
        let sign = self.radius_m.signum();
        // Clockwise seen from above (north → east): tangent (−ue, un).
        let (tn, te) = (-ue * sign, un * sign);
        let radial =
            (APPROACH_GAIN_PER_S * (self.radius_m.abs() - d)).clamp(-approach_m_s, approach_m_s);
        let blend = (1.0 - ((self.radius_m.abs() - d).abs() / 5.0)).clamp(0.0, 1.0);
        let tangential = self.speed_m_s * blend;
        let yaw = match self.yaw {
            OrbitYaw::FrontToCentre => YawTarget::Angle((-re).atan2(-rn)),
            OrbitYaw::Hold(heading) => YawTarget::Angle(heading),
            OrbitYaw::FrontTangent => YawTarget::Angle(te.atan2(tn)),
        };
        Guidance::Track {
            axes: [
                AxisTarget {
                    position_m: None,
                    velocity_m_s: Some(tn * tangential + un * radial),
                },
                AxisTarget {
                    position_m: None,
                    velocity_m_s: Some(te * tangential + ue * radial),
                },
                AxisTarget {
                    position_m: Some(self.down_m),
                    velocity_m_s: None,
                },
            ],
            yaw,
        }
    }
}

/// `SET_ATTITUDE_TARGET` type_mask bit: ignore the attitude quaternion.
pub const IGNORE_ATTITUDE: u8 = 128;
/// `MPC_THR_HOVER` default: the collective thrust that hovers.
pub const HOVER_THRUST: f64 = 0.5;
/// Linear drag of the attitude model (1/s): a tilted vehicle settles at a speed instead of
/// accelerating for ever.
const DRAG_PER_S: f64 = 0.3;

/// Roll, pitch, yaw (rad) of a unit quaternion [w, x, y, z] (aerospace ZYX order).
pub fn euler_from_quaternion(q: [f32; 4]) -> (f64, f64, f64) {
    let [w, x, y, z] = q.map(f64::from);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    (roll, pitch, yaw)
}

/// An attitude and collective thrust being flown.
///
/// The model: thrust along the body's up axis of `g · thrust / MPC_THR_HOVER` (so the hover
/// thrust holds altitude level), plus gravity, minus a linear drag. This approximates a
/// multicopter whose attitude loop tracks the commanded attitude at once: tilt gives horizontal
/// acceleration, thrust above hover climbs. The acceleration is integrated into the velocity
/// target that the world's vehicle tracks (its velocity lag stands for the attitude loop's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeFlight {
    roll_rad: f64,
    pitch_rad: f64,
    yaw_rad: f64,
    thrust: f64,
    velocity_m_s: Ned,
    at_s: f64,
}

impl AttitudeFlight {
    /// The target of `sp` (`None` if it ignores the attitude), starting from `velocity_m_s`.
    pub fn new(sp: &SET_ATTITUDE_TARGET_DATA, velocity_m_s: Ned, now_s: f64) -> Option<Self> {
        if sp.type_mask.bits() & IGNORE_ATTITUDE != 0 {
            return None;
        }
        let (roll_rad, pitch_rad, yaw_rad) = euler_from_quaternion(sp.q);
        Some(Self {
            roll_rad,
            pitch_rad,
            yaw_rad,
            thrust: f64::from(sp.thrust).clamp(0.0, 1.0),
            velocity_m_s,
            at_s: now_s,
        })
    }

    /// Takes the attitude and thrust of a newer target, keeping the velocity flown so far.
    pub fn update(&mut self, newer: &AttitudeFlight) {
        self.roll_rad = newer.roll_rad;
        self.pitch_rad = newer.pitch_rad;
        self.yaw_rad = newer.yaw_rad;
        self.thrust = newer.thrust;
    }

    /// Acceleration (m/s², NED) of the attitude and thrust at velocity `v`.
    pub fn acceleration_m_s2(&self, v: Ned) -> Ned {
        let (sr, cr) = self.roll_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        let (sy, cy) = self.yaw_rad.sin_cos();
        // The body's down axis in NED (third column of the ZYX rotation).
        let body_down = Ned::new(cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr);
        let thrust_m_s2 = GRAVITY_M_S2 * self.thrust / HOVER_THRUST;
        -body_down * thrust_m_s2 + Ned::new(0.0, 0.0, GRAVITY_M_S2) - v * DRAG_PER_S
    }

    /// Advances the velocity target to `now_s` and returns the guidance; on the ground a thrust
    /// that does not lift leaves the vehicle idle.
    pub fn guidance(&mut self, now_s: f64, on_ground: bool) -> Guidance {
        let dt = (now_s - self.at_s).clamp(0.0, 0.1);
        self.at_s = now_s;
        let a = self.acceleration_m_s2(self.velocity_m_s);
        if on_ground && a.z >= 0.0 {
            self.velocity_m_s = Ned::zeros();
            return Guidance::Idle;
        }
        self.velocity_m_s += a * dt;
        let v = self.velocity_m_s;
        let axis = |velocity: f64| AxisTarget {
            position_m: None,
            velocity_m_s: Some(velocity),
        };
        Guidance::Track {
            axes: [axis(v.x), axis(v.y), axis(v.z)],
            yaw: YawTarget::Angle(self.yaw_rad),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::AttitudeTargetTypemask;

    fn attitude(roll_deg: f64, thrust: f32) -> SET_ATTITUDE_TARGET_DATA {
        let half = roll_deg.to_radians() / 2.0;
        SET_ATTITUDE_TARGET_DATA {
            q: [half.cos() as f32, half.sin() as f32, 0.0, 0.0],
            thrust,
            type_mask: AttitudeTargetTypemask::from_bits_retain(7),
            ..Default::default()
        }
    }

    #[test]
    fn hover_thrust_level_holds_more_climbs_and_a_roll_right_goes_east() {
        let level = AttitudeFlight::new(&attitude(0.0, 0.5), Ned::zeros(), 0.0).unwrap();
        assert!(level.acceleration_m_s2(Ned::zeros()).norm() < 1e-9);
        let up = AttitudeFlight::new(&attitude(0.0, 0.7), Ned::zeros(), 0.0).unwrap();
        assert!(up.acceleration_m_s2(Ned::zeros()).z < -3.0);
        let right = AttitudeFlight::new(&attitude(30.0, 0.6), Ned::zeros(), 0.0).unwrap();
        let a = right.acceleration_m_s2(Ned::zeros());
        assert!(a.y > 5.0 && a.x.abs() < 1e-9, "{a:?}");
        let mut ignored = attitude(0.0, 0.5);
        ignored.type_mask = AttitudeTargetTypemask::from_bits_retain(IGNORE_ATTITUDE);
        assert!(AttitudeFlight::new(&ignored, Ned::zeros(), 0.0).is_none());
    }

    #[test]
    fn an_orbit_flies_clockwise_tangent_on_its_circle() {
        let circle = Circle {
            centre_ne_m: [0.0, 0.0],
            radius_m: 10.0,
            speed_m_s: 2.0,
            down_m: -10.0,
            yaw: OrbitYaw::FrontToCentre,
        };
        // On the circle, north of the centre: clockwise is east, facing south.
        let g = circle.guidance(Ned::new(10.0, 0.0, -10.0), 5.0);
        let Guidance::Track { axes, yaw } = g else {
            panic!("{g:?}")
        };
        assert!(axes[0].velocity_m_s.unwrap().abs() < 1e-9);
        assert!((axes[1].velocity_m_s.unwrap() - 2.0).abs() < 1e-9);
        assert!(
            matches!(yaw, YawTarget::Angle(a) if (a.abs() - std::f64::consts::PI).abs() < 1e-9)
        );
        // Far outside: heads in at the approach speed.
        let Guidance::Track { axes, .. } = circle.guidance(Ned::new(40.0, 0.0, -10.0), 5.0) else {
            panic!()
        };
        assert!((axes[0].velocity_m_s.unwrap() + 5.0).abs() < 1e-9);
    }
}
