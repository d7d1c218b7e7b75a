//! The pilot: stick positions as the ground station sends them, and the position-holding stick
//! flight that PX4's Position mode and ArduCopter's LOITER share.
//!
//! Before this module the simulator had no pilot at all: PX4 flew Position mode like Hold and
//! ArduPilot read its throttle channel as the 1000 µs of a SITL without RC
//! (`ardupilot::THROTTLE_NO_RC_US`). The sticks now come from
//! - MANUAL_CONTROL (PX4: x pitch, y roll, r yaw in −1000…1000, z throttle 0…1000 with 500 at
//!   mid-stick; PX4-Autopilot src/modules/mavlink/mavlink_receiver.cpp
//!   `handle_message_manual_control`, MAVLink MANUAL_CONTROL), and
//! - RC_CHANNELS_OVERRIDE (ArduPilot: channels 1–4 roll, pitch, throttle, yaw by the default
//!   `RCMAP_*`; 0 releases a channel, UINT16_MAX leaves it as it is; an override lapses after
//!   `RC_OVERRIDE_TIME`, 3 s; ardupilot.org dev/docs/mavlink-rcinput.html, libraries/RC_Channel
//!   `RC_Channels::set_override`).
//!
//! Both are kept with their arrival time in [`Core::pilot`](super::common::Core), where the
//! modes that fly sticks and the failsafes that watch for the pilot (PX4's stick override and
//! RC loss, ArduCopter's LOITER throttle) read them: one pilot for the whole vehicle model.

use mavlink::dialects::common::{MANUAL_CONTROL_DATA, RC_CHANNELS_OVERRIDE_DATA};
use rangedock::geometry::Ned;

use super::setpoint::body_to_ned;
use crate::world::{AxisTarget, Guidance, SimVehicle, YawTarget};

/// Stick positions: roll (right +), pitch (forward +) and yaw (clockwise +) in −1…1, throttle in
/// 0…1 with 0.5 at mid-stick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sticks {
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub throttle: f64,
}

impl Sticks {
    /// Every stick centred, the throttle at mid-stick.
    pub const CENTRED: Sticks = Sticks {
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
        throttle: 0.5,
    };

    /// The largest deflection of any stick from its centre, 0…1.
    pub fn deflection(&self) -> f64 {
        self.roll
            .abs()
            .max(self.pitch.abs())
            .max(self.yaw.abs())
            .max(2.0 * (self.throttle - 0.5).abs())
    }
}

/// An overridden RC channel: its PWM (µs) and when it was set (s).
type Override = Option<(u16, f64)>;

/// The pilot's inputs as received, with their times.
#[derive(Debug, Clone, Default)]
pub struct Pilot {
    /// The latest MANUAL_CONTROL sticks and their time (s).
    manual: Option<(Sticks, f64)>,
    /// RC override of channels 1–4.
    rc: [Override; 4],
}

/// RC PWM of a stick at its minimum, centre and maximum (µs), ArduPilot's `RCn_MIN/TRIM/MAX`
/// defaults for channels 1–4.
const PWM_MIN: f64 = 1100.0;
const PWM_TRIM: f64 = 1500.0;
const PWM_MAX: f64 = 1900.0;

impl Pilot {
    /// MANUAL_CONTROL as PX4 reads it.
    pub fn manual_control(&mut self, m: &MANUAL_CONTROL_DATA, now_s: f64) {
        let axis = |v: i16| (f64::from(v) / 1000.0).clamp(-1.0, 1.0);
        let sticks = Sticks {
            roll: axis(m.y),
            pitch: axis(m.x),
            yaw: axis(m.r),
            throttle: (f64::from(m.z) / 1000.0).clamp(0.0, 1.0),
        };
        self.manual = Some((sticks, now_s));
    }

    /// The sticks of the latest MANUAL_CONTROL, if it is at most `timeout_s` old.
    pub fn manual_sticks(&self, now_s: f64, timeout_s: f64) -> Option<Sticks> {
        self.manual
            .filter(|(_, t)| now_s - t <= timeout_s + 1e-9)
            .map(|(s, _)| s)
    }

    /// Whether MANUAL_CONTROL was ever received.
    pub fn manual_seen(&self) -> bool {
        self.manual.is_some()
    }

    /// RC_CHANNELS_OVERRIDE as ArduPilot reads channels 1–4.
    pub fn rc_override(&mut self, o: &RC_CHANNELS_OVERRIDE_DATA, now_s: f64) {
        for (slot, raw) in
            self.rc
                .iter_mut()
                .zip([o.chan1_raw, o.chan2_raw, o.chan3_raw, o.chan4_raw])
        {
            match raw {
                0 => *slot = None,
                u16::MAX => {}
                pwm => *slot = Some((pwm, now_s)),
            }
        }
    }

    /// PWM of RC channel `channel` (1–4) while its override is at most `timeout_s` old.
    pub fn rc_pwm(&self, channel: usize, now_s: f64, timeout_s: f64) -> Option<u16> {
        self.rc
            .get(channel.checked_sub(1)?)
            .copied()
            .flatten()
            .filter(|(_, t)| now_s - t <= timeout_s + 1e-9)
            .map(|(pwm, _)| pwm)
    }

    /// ArduPilot's sticks from channels 1–4: overridden channels as sent, the others as a SITL
    /// without RC reads them (centred, throttle `no_rc_throttle_us`). Pitch is reversed: a low
    /// PWM is the stick pushed forward.
    pub fn rc_sticks(&self, now_s: f64, timeout_s: f64, no_rc_throttle_us: f64) -> Sticks {
        let pwm =
            |ch: usize, default: f64| self.rc_pwm(ch, now_s, timeout_s).map_or(default, f64::from);
        let centred = |us: f64| ((us - PWM_TRIM) / (PWM_MAX - PWM_TRIM)).clamp(-1.0, 1.0);
        Sticks {
            roll: centred(pwm(1, PWM_TRIM)),
            pitch: -centred(pwm(2, PWM_TRIM)),
            throttle: ((pwm(3, no_rc_throttle_us) - PWM_MIN) / (PWM_MAX - PWM_MIN)).clamp(0.0, 1.0),
            yaw: centred(pwm(4, PWM_TRIM)),
        }
    }
}

/// How far the sticks fly the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StickLimits {
    /// Horizontal speed at full deflection (m/s).
    pub horizontal_m_s: f64,
    /// Climb and descent rates at full throttle and at zero throttle (m/s).
    pub up_m_s: f64,
    pub down_m_s: f64,
    /// Yaw rate at full deflection (rad/s).
    pub yaw_rate_rad_s: f64,
    /// Dead zone of roll, pitch and yaw (fraction of full deflection).
    pub dead_zone: f64,
    /// Dead zone of the throttle around mid-stick (fraction of the half range).
    pub throttle_dead_zone: f64,
}

/// The climb rate a throttle stick asks for (m/s, up +): zero inside the dead zone around
/// mid-stick, in proportion outside it, full `up_m_s` / `down_m_s` at the ends (PX4
/// `MPC_HOLD_DZ`; ArduCopter `get_pilot_desired_climb_rate` with `THR_DZ`).
pub fn climb_rate_m_s(throttle: f64, dead_zone: f64, up_m_s: f64, down_m_s: f64) -> f64 {
    let dz = 0.5 * dead_zone.clamp(0.0, 0.8);
    let (bottom, top) = (0.5 - dz, 0.5 + dz);
    if throttle < bottom {
        -down_m_s * (bottom - throttle) / bottom
    } else if throttle > top {
        up_m_s * (throttle - top) / (1.0 - top)
    } else {
        0.0
    }
}

/// Position-holding stick flight: sticks in their dead zones hold the point and the altitude
/// where they were centred; deflected, they fly a velocity (horizontal sticks in the body
/// frame), a climb rate (throttle) and a yaw rate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StickHold {
    ne_m: Option<[f64; 2]>,
    down_m: Option<f64>,
}

impl StickHold {
    /// [`StickHold::guidance`] for vehicle `v` as its autopilot sees it at `now_s`.
    pub fn fly(
        &mut self,
        sticks: &Sticks,
        limits: &StickLimits,
        v: &SimVehicle,
        now_s: f64,
    ) -> Guidance {
        let here = v.estimated_position_m(now_s).unwrap_or_default();
        self.guidance(
            sticks,
            limits,
            here,
            v.velocity_m_s(),
            v.yaw_rad(),
            v.is_on_ground(),
        )
    }

    /// The guidance for `sticks` now, with the vehicle at `here` moving at `velocity_m_s`,
    /// heading `yaw_rad`.
    pub fn guidance(
        &mut self,
        sticks: &Sticks,
        limits: &StickLimits,
        here: Ned,
        velocity_m_s: Ned,
        yaw_rad: f64,
        on_ground: bool,
    ) -> Guidance {
        let climb = climb_rate_m_s(
            sticks.throttle,
            limits.throttle_dead_zone,
            limits.up_m_s,
            limits.down_m_s,
        );
        if on_ground && climb <= 0.0 {
            *self = Self::default();
            return Guidance::Idle;
        }
        let dz = limits.dead_zone;
        let (fwd, right) = (sticks.pitch, sticks.roll);
        let centred = fwd.abs() <= dz && right.abs() <= dz;
        let braking = centred && self.ne_m.is_none() && velocity_m_s.x.hypot(velocity_m_s.y) > 0.3;
        let horizontal = if braking {
            // Centred while moving: brake first, then hold where it stopped.
            [(None, Some(0.0)), (None, Some(0.0))]
        } else if centred {
            let ne = *self.ne_m.get_or_insert([here.x, here.y]);
            [(Some(ne[0]), None), (Some(ne[1]), None)]
        } else {
            self.ne_m = None;
            let v = body_to_ned(
                &Ned::new(
                    fwd * limits.horizontal_m_s,
                    right * limits.horizontal_m_s,
                    0.0,
                ),
                yaw_rad,
            );
            [(None, Some(v.x)), (None, Some(v.y))]
        };
        let vertical = if climb == 0.0 {
            (Some(*self.down_m.get_or_insert(here.z)), None)
        } else {
            self.down_m = None;
            (None, Some(-climb))
        };
        let yaw = if sticks.yaw.abs() > dz {
            YawTarget::Rate(sticks.yaw * limits.yaw_rate_rad_s)
        } else {
            YawTarget::Hold
        };
        let axis = |(position_m, velocity_m_s)| AxisTarget {
            position_m,
            velocity_m_s,
        };
        Guidance::Track {
            axes: [axis(horizontal[0]), axis(horizontal[1]), axis(vertical)],
            yaw,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: StickLimits = StickLimits {
        horizontal_m_s: 10.0,
        up_m_s: 3.0,
        down_m_s: 1.0,
        yaw_rate_rad_s: 1.0,
        dead_zone: 0.1,
        throttle_dead_zone: 0.2,
    };

    #[test]
    fn the_throttle_flies_a_climb_rate_with_a_dead_zone_at_mid_stick() {
        assert_eq!(climb_rate_m_s(0.5, 0.2, 3.0, 1.0), 0.0);
        assert_eq!(climb_rate_m_s(0.55, 0.2, 3.0, 1.0), 0.0);
        assert!((climb_rate_m_s(1.0, 0.2, 3.0, 1.0) - 3.0).abs() < 1e-12);
        assert!((climb_rate_m_s(0.0, 0.2, 3.0, 1.0) + 1.0).abs() < 1e-12);
        assert!(climb_rate_m_s(0.3, 0.2, 3.0, 1.0) < 0.0);
    }

    #[test]
    fn centred_sticks_hold_and_deflected_ones_fly_in_the_body_frame() {
        let mut hold = StickHold::default();
        let here = Ned::new(1.0, 2.0, -5.0);
        let g = hold.guidance(&Sticks::CENTRED, &LIMITS, here, Ned::zeros(), 0.0, false);
        let Guidance::Track { axes, .. } = g else {
            panic!("{g:?}")
        };
        assert_eq!(axes[0].position_m, Some(1.0));
        assert_eq!(axes[2].position_m, Some(-5.0));
        // Full forward while facing east: 10 m/s east.
        let forward = Sticks {
            pitch: 1.0,
            ..Sticks::CENTRED
        };
        let g = hold.guidance(
            &forward,
            &LIMITS,
            here,
            Ned::zeros(),
            std::f64::consts::FRAC_PI_2,
            false,
        );
        let Guidance::Track { axes, .. } = g else {
            panic!("{g:?}")
        };
        assert!(axes[0].velocity_m_s.unwrap().abs() < 1e-9);
        assert!((axes[1].velocity_m_s.unwrap() - 10.0).abs() < 1e-9);
        // Landed with the throttle low: idle.
        let low = Sticks {
            throttle: 0.0,
            ..Sticks::CENTRED
        };
        assert_eq!(
            hold.guidance(&low, &LIMITS, here, Ned::zeros(), 0.0, true),
            Guidance::Idle
        );
    }

    #[test]
    fn rc_overrides_map_pwm_to_sticks_release_and_lapse() {
        let mut p = Pilot::default();
        let o = RC_CHANNELS_OVERRIDE_DATA {
            chan1_raw: 1900,
            chan2_raw: 1100,
            chan3_raw: 1500,
            chan4_raw: u16::MAX,
            ..Default::default()
        };
        p.rc_override(&o, 0.0);
        let s = p.rc_sticks(1.0, 3.0, 1000.0);
        assert_eq!((s.roll, s.pitch, s.yaw), (1.0, 1.0, 0.0));
        assert!((s.throttle - 0.5).abs() < 1e-12);
        // After RC_OVERRIDE_TIME: no RC again, throttle at its minimum.
        assert_eq!(p.rc_sticks(3.5, 3.0, 1000.0).throttle, 0.0);
        p.rc_override(
            &RC_CHANNELS_OVERRIDE_DATA {
                chan3_raw: 0,
                chan1_raw: u16::MAX,
                chan2_raw: u16::MAX,
                chan4_raw: u16::MAX,
                ..Default::default()
            },
            1.0,
        );
        assert_eq!(p.rc_pwm(3, 1.0, 3.0), None, "0 releases the channel");
        assert_eq!(p.rc_pwm(1, 1.0, 3.0), Some(1900), "UINT16_MAX leaves it");
    }
}
