//! What PX4 does for a ground station's scripts beyond take-off, landing and offboard
//! position/velocity setpoints: offboard attitude, Hold's reposition (goto), Orbit, Follow
//! Target, missions (AUTO.MISSION), the pilot's sticks (Position mode, stick override, RC
//! loss), the log list, and the GPS failure injection.
//!
//! - SET_ATTITUDE_TARGET is an offboard setpoint like SET_POSITION_TARGET_LOCAL_NED: it keeps
//!   the offboard signal alive and, in OFFBOARD, is flown by the attitude model of
//!   [`AttitudeFlight`] (PX4-Autopilot src/modules/mavlink/mavlink_receiver.cpp
//!   `handle_message_set_attitude_target` publishes `offboard_control_mode` with `attitude`
//!   set; docs.px4.io flight_modes/offboard.html "Attitude").
//! - MAV_CMD_DO_REPOSITION: with param2 bit 0 (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) the vehicle
//!   switches to Hold and flies to param5/6/7 (latitude, longitude, altitude AMSL for
//!   COMMAND_LONG and frame GLOBAL; NaN keeps the current value) at param1 m/s (≤ 0:
//!   `MPC_XY_CRUISE`), turning to param4 (deg, NaN keeps the heading); without the flag it is
//!   flown only when already in Hold (Commander.cpp `VEHICLE_CMD_DO_REPOSITION`,
//!   navigator_main.cpp's reposition triplet; MAVLink MAV_CMD_DO_REPOSITION).
//! - MAV_CMD_DO_ORBIT: the Orbit mode (custom mode POSCTL/ORBIT) flies to the nearest point of
//!   the circle and around it: param1 radius (negative counter-clockwise, 1–1000 m), param2
//!   tangential speed (NaN: 1 m/s, at most 10 m/s and 2 m/s² centripetal), param3 yaw
//!   behaviour, param5/6/7 centre and altitude (NaN: here) (docs.px4.io
//!   flight_modes_mc/orbit.html; FlightTaskOrbit). Refused on the ground.
//! - AUTO.FOLLOW_TARGET flies `FLW_TGT_DST` from the target given by FOLLOW_TARGET at
//!   `FLW_TGT_FA` from its course, `FLW_TGT_HT` above home, at most `FLW_TGT_MAX_VEL`, facing
//!   it (docs.px4.io flight_modes_mc/follow_me.html).
//! - AUTO.MISSION flies the uploaded mission ([`MissionRun`]); landed without a take-off item
//!   it climbs vertically to the first item's altitude first (navigator mission.cpp
//!   `do_need_vertical_takeoff`); an RTL item hands over to Return, a LAND item to Land; after
//!   the last item it holds there (flight_modes_mc/mission.html). MAV_CMD_MISSION_START selects
//!   the mode too.
//! - MANUAL_CONTROL sticks fly Position mode ([`StickHold`], `MPC_VEL_MANUAL`,
//!   `MPC_Z_VEL_MAX_UP/DN`, `MPC_HOLD_DZ`, `MPC_MAN_Y_MAX`); sticks moved more than
//!   `COM_RC_STICK_OV` % in an auto mode (`COM_RC_OVERRIDE` bit 0, the default) or in OFFBOARD
//!   (bit 1) switch to Position ("Pilot took over position control using sticks",
//!   flight_modes_mc/position.html, commander_params.yaml); sticks silent for `COM_RC_LOSS_T`
//!   in Position mode trigger the RC-loss failsafe `NAV_RCL_ACT`.
//! - The log list and log download serve a ULog per arming ([`flight_log`]).
//! - MAV_CMD_INJECT_FAILURE is refused (DENIED, "Failure injection disabled") unless
//!   `SYS_FAILURE_EN` is 1; then a GPS "off" stops the receiver's fixes (GPS_RAW_INT: no fix),
//!   EKF2 dead-reckons for `EKF2_NOAID_TOUT` (5 s) and loses the position, and the failsafe
//!   lands; "ok" restores it. Other units and types are UNSUPPORTED (docs.px4.io
//!   debug/failure_injection.html, commander `VEHICLE_CMD_INJECT_FAILURE`).

use mavlink::MavHeader;
use mavlink::dialects::common::{
    FOLLOW_TARGET_DATA, MavCmd, MavFrame, MavMessage, MavResult, MavSeverity,
};
use rangedock::geometry::Ned;

use super::{Px4, Px4Mode};
use crate::autopilot::auto_mission::{MissionRules, MissionRun, MissionStep};
use crate::autopilot::common::{self, FlightMode, Now, Personality};
use crate::autopilot::motion::{AttitudeFlight, Circle, OrbitYaw, approach};
use crate::autopilot::params::{Kind, Spec, spec};
use crate::autopilot::pilot::{StickHold, StickLimits};
use crate::autopilot::{Command, finite, geo};
use crate::world::{Guidance, SimVehicle, YawTarget};

/// `EKF2_NOAID_TOUT` default (s): dead reckoning without GPS before the position is invalid.
const NO_AID_TIMEOUT_S: f64 = 5.0;
/// MAV_CMD_INJECT_FAILURE: FAILURE_UNIT_SENSOR_GPS, FAILURE_TYPE_OK / OFF.
const FAILURE_UNIT_GPS: f32 = 4.0;
const FAILURE_TYPE_OK: f32 = 0.0;
const FAILURE_TYPE_OFF: f32 = 1.0;
/// Orbit limits: radius (m), default and maximum speed (m/s), centripetal acceleration (m/s²).
const ORBIT_RADIUS_M: (f64, f64) = (1.0, 1000.0);
const ORBIT_SPEED_M_S: (f64, f64) = (1.0, 10.0);
const ORBIT_CENTRIPETAL_M_S2: f64 = 2.0;

/// The parameters these behaviours read, with PX4 v1.15's defaults.
pub(super) const PARAMS: [Spec; 17] = [
    spec("SYS_FAILURE_EN", Kind::Int32, 0.0),
    spec("NAV_ACC_RAD", Kind::Real32, 10.0),
    spec("NAV_MC_ALT_RAD", Kind::Real32, 0.8),
    spec("MPC_VEL_MANUAL", Kind::Real32, 10.0),
    spec("MPC_HOLD_DZ", Kind::Real32, 0.1),
    spec("MPC_MAN_Y_MAX", Kind::Real32, 150.0),
    spec("MPC_THR_HOVER", Kind::Real32, 0.5),
    spec("COM_RC_LOSS_T", Kind::Real32, 0.5),
    spec("COM_RC_OVERRIDE", Kind::Int32, 1.0),
    spec("COM_RC_STICK_OV", Kind::Real32, 30.0),
    spec("FLW_TGT_HT", Kind::Real32, 8.0),
    spec("FLW_TGT_DST", Kind::Real32, 8.0),
    spec("FLW_TGT_FA", Kind::Real32, 180.0),
    spec("FLW_TGT_ALT_M", Kind::Int32, 0.0),
    spec("FLW_TGT_MAX_VEL", Kind::Real32, 5.0),
    spec("FLW_TGT_RS", Kind::Real32, 0.1),
    spec("EKF2_NOAID_TOUT", Kind::Int32, NO_AID_TIMEOUT_S * 1e6),
];

/// The last FOLLOW_TARGET: position (local), velocity (NED) and course (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Target {
    position_m: Ned,
    course_rad: f64,
}

/// State of the behaviours of this module.
#[derive(Debug, Clone, Default)]
pub(super) struct Guided {
    /// The attitude flown in OFFBOARD, while attitude targets are the latest setpoints.
    attitude: Option<AttitudeFlight>,
    /// Hold's reposition target and speed.
    reposition: Option<(Ned, f64, YawTarget)>,
    orbit: Option<Circle>,
    mission: Option<MissionRun>,
    /// A mission its items handed over to Return or Land: still reported, as complete.
    completed_mission: Option<MissionRun>,
    target: Option<Target>,
    sticks: StickHold,
    /// When the GPS was switched off and the position not yet lost.
    gps_off_at_s: Option<f64>,
    pub(super) logs: flight_log::FlightLogs,
}

impl Guided {
    /// A mode was entered: the behaviours of other modes end.
    pub(super) fn on_mode(&mut self, mode: Px4Mode) {
        if mode != Px4Mode::Hold {
            self.reposition = None;
        }
        if mode != Px4Mode::Orbit {
            self.orbit = None;
        }
        if mode != Px4Mode::Mission {
            self.mission = None;
        } else {
            self.completed_mission = None;
        }
        self.sticks = StickHold::default();
    }
}

impl Px4 {
    fn mission_rules(&self) -> MissionRules {
        MissionRules {
            acceptance_m: self.core.param("NAV_ACC_RAD", 10.0),
            altitude_acceptance_m: self.core.param("NAV_MC_ALT_RAD", 0.8),
            cruise_m_s: self.core.param("MPC_XY_CRUISE", 5.0),
            vertical_takeoff: true,
            first_seq: 0,
            reach_do_items: true,
        }
    }

    /// The messages of this module; `true` when `msg` was fully handled.
    pub(super) fn guided_message(
        &mut self,
        _header: &MavHeader,
        msg: &MavMessage,
        now: &mut Now<'_>,
    ) -> bool {
        let me = self.core.system_id;
        match msg {
            MavMessage::SET_ATTITUDE_TARGET(sp) if sp.target_system == me => {
                self.attitude_target(sp, now);
                true
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(_) => {
                // A position/velocity setpoint replaces the attitude ones.
                self.guided.attitude = None;
                false
            }
            MavMessage::MANUAL_CONTROL(m) if m.target == me || m.target == 0 => {
                self.core.pilot.manual_control(m, now.t_s);
                true
            }
            MavMessage::FOLLOW_TARGET(t) => {
                self.follow_target(t);
                true
            }
            MavMessage::LOG_REQUEST_LIST(r) if r.target_system == me => {
                now.out.messages.extend(self.guided.logs.entries());
                true
            }
            MavMessage::LOG_REQUEST_DATA(r) if r.target_system == me => {
                let data = self.guided.logs.data(r.id, r.ofs, r.count);
                now.out.messages.extend(data);
                true
            }
            MavMessage::LOG_REQUEST_END(r) if r.target_system == me => true,
            _ => false,
        }
    }

    fn attitude_target(
        &mut self,
        sp: &mavlink::dialects::common::SET_ATTITUDE_TARGET_DATA,
        now: &mut Now<'_>,
    ) {
        let Some(flight) = AttitudeFlight::new(sp, now.v.velocity_m_s(), now.t_s) else {
            return;
        };
        self.setpoints.last_s = Some(now.t_s);
        match self.guided.attitude.as_mut() {
            Some(current) => current.update(&flight),
            None => self.guided.attitude = Some(flight),
        }
        if self.core.mode == Px4Mode::Offboard {
            self.last_setpoint = None;
        }
    }

    fn follow_target(&mut self, t: &FOLLOW_TARGET_DATA) {
        let home = self.core.home_local_m;
        let Some(position_m) = geo::to_local(
            &self.core.params,
            &home,
            MavFrame::MAV_FRAME_GLOBAL_INT,
            t.lat,
            t.lon,
            f64::from(t.alt),
        ) else {
            return;
        };
        let (vn, ve) = (f64::from(t.vel[0]), f64::from(t.vel[1]));
        let previous = self.guided.target.map(|p| p.course_rad).unwrap_or(0.0);
        let course_rad = if vn.is_finite() && ve.is_finite() && vn.hypot(ve) > 0.5 {
            ve.atan2(vn)
        } else {
            previous
        };
        self.guided.target = Some(Target {
            position_m,
            course_rad,
        });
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
            MavCmd::MAV_CMD_DO_ORBIT => self.orbit(cmd, now),
            MavCmd::MAV_CMD_INJECT_FAILURE => self.inject_failure(cmd, now),
            MavCmd::MAV_CMD_MISSION_START => self.request_mode(Px4Mode::Mission, now),
            _ => return None,
        })
    }

    /// The point a command's params 5–7 name, NaN fields from `here`.
    fn command_point(&self, cmd: &Command, here: Ned) -> Ned {
        let params = &self.core.params;
        let home = self.core.home_local_m;
        let p = cmd.params;
        let (frame, lat_lon) = match cmd.int_position {
            Some((frame, [x, y])) => (frame, (x != 0 || y != 0).then_some((x, y))),
            None => {
                let both = finite(p[4]).zip(finite(p[5]));
                let e7 =
                    both.map(|(lat, lon)| ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32));
                (MavFrame::MAV_FRAME_GLOBAL, e7)
            }
        };
        let down = finite(p[6])
            .and_then(|alt| geo::to_local_down(params, &home, frame, alt))
            .unwrap_or(here.z);
        let [n, e] = lat_lon.map_or([here.x, here.y], |(x, y)| {
            geo::to_local_ne(params, f64::from(x) * 1e-7, f64::from(y) * 1e-7)
        });
        Ned::new(n, e, down)
    }

    fn reposition(&mut self, cmd: &Command, now: &mut Now<'_>) -> MavResult {
        if !now.v.has_position_estimate(now.t_s) {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        let change_mode = (cmd.params[1] as u32) & 1 != 0;
        if !change_mode && self.core.mode != Px4Mode::Hold {
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        let here = common::here(now.v, now.t_s);
        let target = self.command_point(cmd, here);
        let speed = finite(cmd.params[0])
            .filter(|s| *s > 0.0)
            .unwrap_or(self.core.param("MPC_XY_CRUISE", 5.0));
        let yaw =
            finite(cmd.params[3]).map_or(YawTarget::Hold, |deg| YawTarget::Angle(deg.to_radians()));
        if self.core.mode != Px4Mode::Hold {
            self.enter_mode(Px4Mode::Hold, now);
        }
        self.guided.reposition = Some((target, speed, yaw));
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn orbit(&mut self, cmd: &Command, now: &mut Now<'_>) -> MavResult {
        if !now.v.has_position_estimate(now.t_s) || !self.core.armed || now.v.is_on_ground() {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        let here = common::here(now.v, now.t_s);
        let centre = self.command_point(cmd, here);
        let p = cmd.params;
        let radius = finite(p[0]).unwrap_or(ORBIT_RADIUS_M.0);
        let magnitude = radius.abs().clamp(ORBIT_RADIUS_M.0, ORBIT_RADIUS_M.1);
        let speed = finite(p[1])
            .map_or(ORBIT_SPEED_M_S.0, f64::abs)
            .min(ORBIT_SPEED_M_S.1)
            .min((ORBIT_CENTRIPETAL_M_S2 * magnitude).sqrt());
        let yaw = match p[2] as i32 {
            1 => OrbitYaw::Hold(now.v.yaw_rad()),
            3 => OrbitYaw::FrontTangent,
            _ => OrbitYaw::FrontToCentre,
        };
        self.enter_mode(Px4Mode::Orbit, now);
        self.guided.orbit = Some(Circle {
            centre_ne_m: [centre.x, centre.y],
            radius_m: magnitude.copysign(radius),
            speed_m_s: speed,
            down_m: centre.z,
            yaw,
        });
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn inject_failure(&mut self, cmd: &Command, now: &mut Now<'_>) -> MavResult {
        if self.core.param("SYS_FAILURE_EN", 0.0) != 1.0 {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Failure injection disabled",
            );
            return MavResult::MAV_RESULT_DENIED;
        }
        let [unit, kind, ..] = cmd.params;
        if unit != FAILURE_UNIT_GPS {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        }
        if kind == FAILURE_TYPE_OFF {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "CMD_INJECT_FAILURE, GPS off",
            );
            now.v.set_gps_on(false);
            self.guided.gps_off_at_s = Some(now.t_s);
        } else if kind == FAILURE_TYPE_OK {
            now.out
                .statustext(MavSeverity::MAV_SEVERITY_INFO, "CMD_INJECT_FAILURE, GPS ok");
            now.v.set_gps_on(true);
            now.v.invalidate_estimate_until(now.t_s);
            self.guided.gps_off_at_s = None;
        } else {
            return MavResult::MAV_RESULT_UNSUPPORTED;
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// A mode this module adds, or one whose entry it checks; `None`: the usual rules apply.
    pub(super) fn guided_mode_request(
        &mut self,
        mode: Px4Mode,
        now: &mut Now<'_>,
    ) -> Option<MavResult> {
        match mode {
            Px4Mode::Mission
                if !MissionRun::is_flyable(
                    self.core.missions.mission_items(),
                    &self.mission_rules(),
                ) =>
            {
                now.out.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "Mission rejected: no valid mission",
                );
                Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
            }
            _ => None,
        }
    }

    /// Guidance on entering the modes of this module.
    pub(super) fn guided_mode_guidance(
        &mut self,
        mode: Px4Mode,
        v: &SimVehicle,
        now_s: f64,
    ) -> Guidance {
        let here = common::here(v, now_s);
        if mode == Px4Mode::Mission && self.core.armed {
            let rules = self.mission_rules();
            let items = self.core.missions.mission_items();
            self.guided.mission = Some(MissionRun::start(items, rules, v.is_on_ground()));
        }
        if v.is_on_ground() {
            Guidance::Idle
        } else {
            Guidance::HoldAt(here)
        }
    }

    /// Every tick while armed: the stick rules, then the behaviour of the current mode.
    pub(super) fn guided_behave(&mut self, now: &mut Now<'_>) {
        let estimate = now.v.estimated_position_m(now.t_s);
        let (boot_s, velocity) = (self.core.boot_s, now.v.velocity_m_s());
        self.guided.logs.sample(now.t_s, boot_s, estimate, velocity);
        self.gps_failsafe(now);
        if self.stick_rules(now) {
            return;
        }
        let here = common::here(now.v, now.t_s);
        match self.core.mode {
            Px4Mode::Offboard => {
                if let Some(flight) = self.guided.attitude.as_mut() {
                    let g = flight.guidance(now.t_s, now.v.is_on_ground());
                    now.v.set_guidance(g);
                }
            }
            Px4Mode::Hold => {
                if let Some((target, speed, yaw)) = self.guided.reposition {
                    now.v.set_guidance(approach(here, target, speed, yaw));
                }
            }
            Px4Mode::Orbit => {
                if let Some(circle) = self.guided.orbit {
                    let max = self.core.param("MPC_XY_CRUISE", 5.0);
                    now.v.set_guidance(circle.guidance(here, max));
                }
            }
            Px4Mode::FollowTarget => self.follow(here, now),
            Px4Mode::Mission => self.fly_mission(here, now),
            _ => {}
        }
        if let Some(done) = self.guided.completed_mission.as_mut() {
            done.report_current(now.t_s, &mut now.out.messages);
        }
    }

    fn follow(&mut self, here: Ned, now: &mut Now<'_>) {
        let Some(target) = self.guided.target else {
            return;
        };
        let distance = self.core.param("FLW_TGT_DST", 8.0).max(1.0);
        let angle = self.core.param("FLW_TGT_FA", 180.0).to_radians() + target.course_rad;
        let height = self.core.param("FLW_TGT_HT", 8.0).max(8.0);
        let speed = self.core.param("FLW_TGT_MAX_VEL", 5.0);
        let spot = Ned::new(
            target.position_m.x + distance * angle.cos(),
            target.position_m.y + distance * angle.sin(),
            self.core.home_local_m.z - height,
        );
        let facing = (target.position_m.y - here.y).atan2(target.position_m.x - here.x);
        now.v
            .set_guidance(approach(here, spot, speed, YawTarget::Angle(facing)));
    }

    fn fly_mission(&mut self, here: Ned, now: &mut Now<'_>) {
        let home = self.core.home_local_m;
        let params = self.core.params;
        let Some(run) = self.guided.mission.as_mut() else {
            return;
        };
        let handover = match run.step(&params, &home, here, now.t_s, &mut now.out.messages) {
            MissionStep::Fly(g) => {
                now.v.set_guidance(g);
                None
            }
            MissionStep::ReturnToLaunch => Some(Px4Mode::ReturnToLaunch),
            MissionStep::Land => Some(Px4Mode::Land),
            MissionStep::Finished => {
                if !matches!(now.v.guidance(), Guidance::HoldAt(_)) {
                    now.v.set_guidance(Guidance::HoldAt(here));
                }
                None
            }
        };
        if let Some(mode) = handover {
            let mut done = self.guided.mission.take();
            if let Some(run) = done.as_mut() {
                run.complete();
            }
            self.enter_mode(mode, now);
            self.guided.completed_mission = done;
        }
    }

    /// Position mode flies the sticks; sticks moved in an auto mode or OFFBOARD take over;
    /// lost sticks in Position mode are the RC-loss failsafe. `true` when the sticks steer.
    fn stick_rules(&mut self, now: &mut Now<'_>) -> bool {
        let loss_s = self.core.param("COM_RC_LOSS_T", 0.5);
        let Some(sticks) = self.core.pilot.manual_sticks(now.t_s, loss_s) else {
            if self.core.mode == Px4Mode::Position && self.core.pilot.manual_seen() {
                self.core.pilot = Default::default();
                let mode = match self.core.param("NAV_RCL_ACT", 2.0) as i64 {
                    1 => Some(Px4Mode::Hold),
                    3 => Some(Px4Mode::Land),
                    6 => None,
                    _ => Some(Px4Mode::ReturnToLaunch),
                };
                self.take_failsafe_action(mode, "manual control lost", now);
            }
            return false;
        };
        let flags = self.core.param("COM_RC_OVERRIDE", 1.0) as u32;
        let overridable = match self.core.mode {
            Px4Mode::Offboard => flags & 2 != 0,
            Px4Mode::Position | Px4Mode::Orbit => false,
            _ => flags & 1 != 0,
        };
        let threshold = self.core.param("COM_RC_STICK_OV", 30.0) / 100.0;
        let moved = sticks
            .roll
            .abs()
            .max(sticks.pitch.abs())
            .max(sticks.yaw.abs())
            > threshold;
        if overridable && moved && !now.v.is_on_ground() {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                "Pilot took over position control using sticks",
            );
            self.enter_mode(Px4Mode::Position, now);
        }
        if self.core.mode != Px4Mode::Position {
            return false;
        }
        let limits = StickLimits {
            horizontal_m_s: self.core.param("MPC_VEL_MANUAL", 10.0),
            up_m_s: self.core.param("MPC_Z_VEL_MAX_UP", 3.0),
            down_m_s: self.core.param("MPC_Z_VEL_MAX_DN", 1.5),
            yaw_rate_rad_s: self.core.param("MPC_MAN_Y_MAX", 150.0).to_radians(),
            dead_zone: self.core.param("MPC_HOLD_DZ", 0.1),
            throttle_dead_zone: self.core.param("MPC_HOLD_DZ", 0.1),
        };
        let g = self.guided.sticks.fly(&sticks, &limits, now.v, now.t_s);
        now.v.set_guidance(g);
        true
    }

    /// GPS off for `EKF2_NOAID_TOUT`: the position estimate is lost and the vehicle lands where
    /// it was (PX4's failsafe without a position: Land, descending blind).
    fn gps_failsafe(&mut self, now: &mut Now<'_>) {
        let timeout_s = self.core.param("EKF2_NOAID_TOUT", NO_AID_TIMEOUT_S * 1e6) * 1e-6;
        let Some(off_at) = self.guided.gps_off_at_s else {
            return;
        };
        if now.t_s - off_at < timeout_s {
            return;
        }
        self.guided.gps_off_at_s = None;
        let here = common::here(now.v, now.t_s);
        now.v.invalidate_estimate_until(f64::INFINITY);
        now.out.statustext(
            MavSeverity::MAV_SEVERITY_CRITICAL,
            &format!("Failsafe: no global position, {}", Px4Mode::Land.name()),
        );
        self.guided.on_mode(Px4Mode::Land);
        self.core.mode = Px4Mode::Land;
        now.v.set_guidance(common::land_here(here));
    }
}

mod flight_log;

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod guided_tests;
