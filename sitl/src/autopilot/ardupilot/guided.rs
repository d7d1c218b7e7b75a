//! What ArduCopter does for a ground station's scripts beyond take-off, landing and local
//! GUIDED targets: GUIDED reposition, AUTO missions, RC override and LOITER's sticks.
//!
//! - MAV_CMD_DO_REPOSITION (COMMAND_INT, or COMMAND_LONG, which 4.6 converts) flies GUIDED to
//!   the point: outside GUIDED it is DENIED unless param2 bit 0 (CHANGE_MODE) asks for GUIDED
//!   (ArduCopter/GCS_Mavlink.cpp `handle_command_int_do_reposition`).
//!   SET_POSITION_TARGET_GLOBAL_INT in GUIDED is a GUIDED target like the LOCAL_NED one, in the
//!   frames GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT and GLOBAL_TERRAIN_ALT_INT
//!   (`handle_set_position_target_global_int`); targets do nothing landed, as for LOCAL_NED.
//! - AUTO (mode 3) flies the mission from item 1 (item 0 is home): it needs a mission beyond
//!   home to be entered, cannot be armed in (`AUTO_OPTIONS` bit 0 clear), and landed it waits
//!   for the mission to be started — MAV_CMD_MISSION_START switches to AUTO and starts it
//!   (`set_auto_armed`), and the first item must be a NAV_TAKEOFF to leave the ground
//!   (ardupilot.org copter/docs/auto-mode.html, ArduCopter/mode_auto.cpp). Waypoints are
//!   reached inside `WPNAV_RADIUS`, flown at `WPNAV_SPEED`; an RTL item hands over to RTL and
//!   a LAND item to LAND (ArduCopter flies both inside AUTO; the path is the same).
//! - RC_CHANNELS_OVERRIDE sets the pilot's sticks ([`Pilot::rc_override`](crate::autopilot::
//!   pilot::Pilot::rc_override)); LOITER and ALT_HOLD fly them every tick: roll and pitch a
//!   horizontal velocity up to `LOIT_SPEED`, the throttle a climb rate with `THR_DZ` and
//!   `PILOT_SPEED_UP/DN`, yaw a rate up to `PILOT_Y_RATE` (copter/docs/loiter-mode.html). With
//!   no override the channels read as a SITL without RC (throttle at its minimum), which is the
//!   sinking LOITER described in [`super`].

use mavlink::MavHeader;
use mavlink::dialects::common::{
    MavCmd, MavFrame, MavMessage, MavResult, PositionTargetTypemask,
    SET_POSITION_TARGET_GLOBAL_INT_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
};

use super::{ArduPilot, CopterMode, THROTTLE_NO_RC_US};
use crate::autopilot::auto_mission::{MissionRules, MissionRun, MissionStep};
use crate::autopilot::common::{self, Now, Personality};
use crate::autopilot::params::{Kind, Spec, spec};
use crate::autopilot::pilot::{StickHold, StickLimits};
use crate::autopilot::{Command, finite, geo};
use crate::world::{Guidance, SimVehicle};

/// The parameters these behaviours read, with ArduCopter 4.6's defaults.
pub(super) const PARAMS: [Spec; 5] = [
    spec("WPNAV_RADIUS", Kind::Real32, 200.0),
    spec("LOIT_SPEED", Kind::Real32, 1250.0),
    spec("PILOT_Y_RATE", Kind::Real32, 202.5),
    spec("RC_OVERRIDE_TIME", Kind::Real32, 3.0),
    spec("AUTO_OPTIONS", Kind::Int32, 0.0),
];

/// State of the behaviours of this module.
#[derive(Debug, Clone, Default)]
pub(super) struct Guided {
    mission: Option<MissionRun>,
    /// Whether the mission may leave the ground (MISSION_START, `auto_armed`).
    auto_armed: bool,
    sticks: StickHold,
}

impl ArduPilot {
    fn mission_rules(&self) -> MissionRules {
        MissionRules {
            acceptance_m: self.core.param("WPNAV_RADIUS", 200.0) / 100.0,
            altitude_acceptance_m: 1.0,
            cruise_m_s: self.core.param("WPNAV_SPEED", 1000.0) / 100.0,
            vertical_takeoff: false,
            first_seq: 1,
            reach_do_items: false,
        }
    }

    /// A mode was entered (before its guidance is worked out).
    pub(super) fn guided_on_mode(&mut self, mode: CopterMode, v: &SimVehicle) {
        self.guided.sticks = StickHold::default();
        if mode == CopterMode::Auto {
            let items = self.core.missions.mission_items();
            self.guided.mission = Some(MissionRun::start(
                items,
                self.mission_rules(),
                v.is_on_ground(),
            ));
        } else {
            self.guided.mission = None;
            self.guided.auto_armed = false;
        }
    }

    /// Whether `mode` may be entered now (AUTO needs a mission beyond home).
    pub(super) fn guided_mode_allowed(&self, mode: CopterMode) -> bool {
        mode != CopterMode::Auto
            || MissionRun::is_flyable(self.core.missions.mission_items(), &self.mission_rules())
    }

    /// The messages of this module; `true` when `msg` was handled.
    pub(super) fn guided_message(
        &mut self,
        _header: &MavHeader,
        msg: &MavMessage,
        now: &mut Now<'_>,
    ) -> bool {
        match msg {
            MavMessage::RC_CHANNELS_OVERRIDE(o)
                if self.is_for_me(o.target_system, o.target_component) =>
            {
                self.core.pilot.rc_override(o, now.t_s);
                true
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(sp)
                if self.is_for_me(sp.target_system, sp.target_component) =>
            {
                if let Some(local) = self.local_target(sp) {
                    self.guided_target(&local, now.v, now.t_s);
                } else if self.core.mode == CopterMode::Guided {
                    self.leave_takeoff(now.v);
                }
                true
            }
            _ => false,
        }
    }

    /// A SET_POSITION_TARGET_GLOBAL_INT as the equivalent LOCAL_NED target; `None` for frames
    /// ArduCopter does not take.
    fn local_target(
        &self,
        sp: &SET_POSITION_TARGET_GLOBAL_INT_DATA,
    ) -> Option<SET_POSITION_TARGET_LOCAL_NED_DATA> {
        use MavFrame::*;
        if !matches!(
            sp.coordinate_frame,
            MAV_FRAME_GLOBAL_INT
                | MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                | MAV_FRAME_GLOBAL_TERRAIN_ALT_INT
        ) {
            return None;
        }
        let home = self.core.home_local_m;
        let p = geo::to_local(
            &self.core.params,
            &home,
            sp.coordinate_frame,
            sp.lat_int,
            sp.lon_int,
            f64::from(sp.alt),
        )?;
        Some(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: sp.time_boot_ms,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            vx: sp.vx,
            vy: sp.vy,
            vz: sp.vz,
            afx: sp.afx,
            afy: sp.afy,
            afz: sp.afz,
            yaw: sp.yaw,
            yaw_rate: sp.yaw_rate,
            type_mask: sp.type_mask,
            target_system: sp.target_system,
            target_component: sp.target_component,
            coordinate_frame: MAV_FRAME_LOCAL_NED,
        })
    }

    /// The commands of this module; `None` for others.
    pub(super) fn guided_command(
        &mut self,
        _header: &MavHeader,
        cmd: &Command,
        now: &mut Now<'_>,
    ) -> Option<MavResult> {
        Some(match cmd.command {
            MavCmd::MAV_CMD_DO_REPOSITION => self.reposition(cmd, now),
            MavCmd::MAV_CMD_MISSION_START => {
                if self.request_custom_mode(CopterMode::Auto as u32, now)
                    != MavResult::MAV_RESULT_ACCEPTED
                {
                    return Some(MavResult::MAV_RESULT_FAILED);
                }
                self.guided.auto_armed = true;
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => return None,
        })
    }

    fn reposition(&mut self, cmd: &Command, now: &mut Now<'_>) -> MavResult {
        let change_mode = (cmd.params[1] as u32) & 1 != 0;
        if self.core.mode != CopterMode::Guided {
            if !change_mode {
                return MavResult::MAV_RESULT_DENIED;
            }
            if self.request_custom_mode(CopterMode::Guided as u32, now)
                != MavResult::MAV_RESULT_ACCEPTED
            {
                return MavResult::MAV_RESULT_FAILED;
            }
        }
        let here = common::here(now.v, now.t_s);
        let home = self.core.home_local_m;
        let params = self.core.params;
        let p = cmd.params;
        let (frame, lat_lon) = match cmd.int_position {
            Some((frame, xy)) => (frame, Some(xy)),
            None => (
                MavFrame::MAV_FRAME_GLOBAL,
                finite(p[4])
                    .zip(finite(p[5]))
                    .map(|(a, b)| [(a * 1e7).round() as i32, (b * 1e7).round() as i32]),
            ),
        };
        let Some([x, y]) = lat_lon else {
            return MavResult::MAV_RESULT_FAILED;
        };
        let Some(target) = geo::to_local(&params, &home, frame, x, y, f64::from(p[6])) else {
            return MavResult::MAV_RESULT_FAILED;
        };
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: target.x as f32,
            y: target.y as f32,
            z: if p[6].is_finite() {
                target.z as f32
            } else {
                here.z as f32
            },
            // Position only, yaw held.
            type_mask: PositionTargetTypemask::from_bits_retain(0x0DF8),
            target_system: self.core.system_id,
            target_component: crate::autopilot::AUTOPILOT_COMPONENT_ID,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        self.guided_target(&sp, now.v, now.t_s);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Every tick while armed: AUTO's mission and the sticks of LOITER / ALT_HOLD.
    pub(super) fn guided_behave(&mut self, now: &mut Now<'_>) {
        match self.core.mode {
            CopterMode::Auto => self.fly_mission(now),
            CopterMode::Loiter | CopterMode::AltHold => self.fly_sticks(now),
            _ => {}
        }
    }

    fn fly_sticks(&mut self, now: &mut Now<'_>) {
        if self.spooling_takeoff.is_some() {
            return;
        }
        let timeout_s = self.core.param("RC_OVERRIDE_TIME", 3.0);
        let sticks = self
            .core
            .pilot
            .rc_sticks(now.t_s, timeout_s, THROTTLE_NO_RC_US);
        let (up, down) = self.pilot_speeds_m_s();
        let limits = StickLimits {
            horizontal_m_s: self.core.param("LOIT_SPEED", 1250.0) / 100.0,
            up_m_s: up,
            down_m_s: down,
            yaw_rate_rad_s: self.core.param("PILOT_Y_RATE", 202.5).to_radians(),
            // RCn_DZ (20 µs of the 400 µs half range).
            dead_zone: 0.05,
            throttle_dead_zone: self
                .core
                .param("THR_DZ", super::THROTTLE_DEAD_ZONE)
                .clamp(0.0, 400.0)
                / 500.0,
        };
        let g = self.guided.sticks.fly(&sticks, &limits, now.v, now.t_s);
        now.v.set_guidance(g);
    }

    fn fly_mission(&mut self, now: &mut Now<'_>) {
        let home = self.core.home_local_m;
        let params = self.core.params;
        let here = common::here(now.v, now.t_s);
        let auto_armed = self.guided.auto_armed;
        let Some(run) = self.guided.mission.as_mut() else {
            return;
        };
        if now.v.is_on_ground()
            && (!auto_armed || run.current_command() != Some(MavCmd::MAV_CMD_NAV_TAKEOFF))
        {
            now.v.set_guidance(Guidance::Idle);
            return;
        }
        match run.step(&params, &home, here, now.t_s, &mut now.out.messages) {
            MissionStep::Fly(g) => now.v.set_guidance(g),
            MissionStep::ReturnToLaunch => self.enter_mode(CopterMode::Rtl, now),
            MissionStep::Land => self.enter_mode(CopterMode::Land, now),
            MissionStep::Finished => {
                if !matches!(now.v.guidance(), Guidance::HoldAt(_)) {
                    now.v.set_guidance(Guidance::HoldAt(here));
                }
            }
        }
    }

    /// `PILOT_SPEED_UP` and `PILOT_SPEED_DN` (0: the same as up), m/s.
    pub(super) fn pilot_speeds_m_s(&self) -> (f64, f64) {
        let up_cm_s = self
            .core
            .param("PILOT_SPEED_UP", super::PILOT_SPEED_UP_CM_S);
        let down_cm_s = match self.core.param("PILOT_SPEED_DN", 0.0) {
            d if d > 0.0 => d,
            _ => up_cm_s,
        };
        (up_cm_s / 100.0, down_cm_s / 100.0)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod guided_tests;
