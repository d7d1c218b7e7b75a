//! PX4 personality (`mavlink.md` §1, §6.3): MAV_AUTOPILOT_PX4 heartbeat with main/sub custom
//! modes, the commands MAVSDK and pymavlink scripts use, OFFBOARD entry that needs a live
//! setpoint stream, offboard loss → Hold after `COM_OF_LOSS_T`, auto-disarm when not taking off
//! within `COM_DISARM_PRFLT`, and the onboard link's default streams.

use mavlink::MavHeader;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavSeverity,
    MavState, MavType,
};
use rangedock::geometry::Ned;

use super::messages::{self, StreamTable, TelemetryContext, id};
use super::setpoint::{Pose, px4_guidance};
use super::{AUTOPILOT_COMPONENT_ID, AutopilotParams, Command, FORCE_ARM_MAGIC, Outbox, finite};
use crate::world::{Guidance, SimVehicle, VehicleEvent};

/// `COM_OF_LOSS_T` default (s).
pub const OFFBOARD_LOSS_TIMEOUT_S: f64 = 1.0;
/// A setpoint stream counts as present while setpoints arrive faster than 2 Hz (s).
pub const OFFBOARD_SIGNAL_MAX_GAP_S: f64 = 0.5;
/// `COM_DISARM_PRFLT` default (s).
pub const PREFLIGHT_DISARM_S: f64 = 10.0;
/// `COM_DISARM_LAND` default (s).
pub const LAND_DISARM_S: f64 = 2.0;
/// flight_sw_version reported in AUTOPILOT_VERSION: 1.15.0 release (major, minor, patch, type).
const FLIGHT_SW_VERSION: u32 = (1 << 24) | (15 << 16) | 0xFF;

/// PX4 flight modes this stub implements, with their (main, sub) custom mode numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Px4Mode {
    /// POSCTL (3, 0); without RC it behaves like Hold here.
    Position,
    /// AUTO.LOITER (4, 3), "Hold".
    Hold,
    /// AUTO.TAKEOFF (4, 2).
    Takeoff,
    /// AUTO.LAND (4, 6).
    Land,
    /// AUTO.RTL (4, 5).
    ReturnToLaunch,
    /// OFFBOARD (6, 0).
    Offboard,
}

impl Px4Mode {
    /// (main_mode, sub_mode).
    pub fn main_sub(self) -> (u8, u8) {
        match self {
            Px4Mode::Position => (3, 0),
            Px4Mode::Hold => (4, 3),
            Px4Mode::Takeoff => (4, 2),
            Px4Mode::Land => (4, 6),
            Px4Mode::ReturnToLaunch => (4, 5),
            Px4Mode::Offboard => (6, 0),
        }
    }

    pub fn from_main_sub(main: u8, sub: u8) -> Option<Self> {
        Some(match (main, sub) {
            (3, _) => Px4Mode::Position,
            (4, 3) => Px4Mode::Hold,
            (4, 2) => Px4Mode::Takeoff,
            (4, 6) => Px4Mode::Land,
            (4, 5) => Px4Mode::ReturnToLaunch,
            (6, _) => Px4Mode::Offboard,
            _ => return None,
        })
    }

    /// HEARTBEAT.custom_mode: main mode in bits 16..23, sub mode in bits 24..31.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.main_sub();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        Self::from_main_sub(
            ((custom_mode >> 16) & 0xFF) as u8,
            (custom_mode >> 24) as u8,
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            Px4Mode::Position => "Position",
            Px4Mode::Hold => "Hold",
            Px4Mode::Takeoff => "Takeoff",
            Px4Mode::Land => "Land",
            Px4Mode::ReturnToLaunch => "Return",
            Px4Mode::Offboard => "Offboard",
        }
    }
}

/// Arrival times of offboard setpoints (simulation s).
#[derive(Debug, Clone, Copy, Default)]
struct SetpointStream {
    last_s: Option<f64>,
}

impl SetpointStream {
    fn is_present(&self, now_s: f64) -> bool {
        self.last_s
            .is_some_and(|t| now_s - t <= OFFBOARD_SIGNAL_MAX_GAP_S + 1e-9)
    }

    fn silent_for_s(&self, now_s: f64) -> f64 {
        self.last_s.map_or(f64::INFINITY, |t| now_s - t)
    }
}

/// State of one simulated PX4.
#[derive(Debug)]
pub struct Px4 {
    system_id: u8,
    params: AutopilotParams,
    boot_s: f64,
    armed: bool,
    armed_at_s: f64,
    took_off_since_arming: bool,
    landed_at_s: Option<f64>,
    mode: Px4Mode,
    streams: StreamTable,
    setpoints: SetpointStream,
    last_setpoint: Option<Guidance>,
    home_local_m: Ned,
    unsupported_frame_reported: bool,
    reboot_requested: bool,
}

impl Px4 {
    pub fn boot(system_id: u8, params: AutopilotParams, now_s: f64) -> Self {
        let mut streams = StreamTable::default();
        streams.set(id::HEARTBEAT, Some(1.0), now_s);
        // PX4 `configure_streams_to_default`, MAVLINK_MODE_ONBOARD (subset we can produce).
        for (message_id, rate_hz) in [
            (id::LOCAL_POSITION_NED, 30.0),
            (id::ATTITUDE, 100.0),
            (id::GLOBAL_POSITION_INT, 50.0),
            (id::EXTENDED_SYS_STATE, 5.0),
            (id::SYS_STATUS, 5.0),
            (id::HOME_POSITION, 0.5),
        ] {
            streams.set(message_id, Some(1.0 / rate_hz), now_s);
        }
        Self {
            system_id,
            params,
            boot_s: now_s,
            armed: false,
            armed_at_s: now_s,
            took_off_since_arming: false,
            landed_at_s: None,
            mode: Px4Mode::Hold,
            streams,
            setpoints: SetpointStream::default(),
            last_setpoint: None,
            home_local_m: Ned::zeros(),
            unsupported_frame_reported: false,
            reboot_requested: false,
        }
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    pub fn is_armed(&self) -> bool {
        self.armed
    }

    pub fn mode(&self) -> Px4Mode {
        self.mode
    }

    pub fn custom_mode(&self) -> u32 {
        self.mode.custom_mode()
    }

    /// Whether a reboot was commanded (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN); clears the flag.
    pub fn take_reboot_request(&mut self) -> bool {
        std::mem::take(&mut self.reboot_requested)
    }

    fn default_rate_s(message_id: u32) -> Option<f64> {
        let hz = match message_id {
            id::LOCAL_POSITION_NED => 30.0,
            id::ATTITUDE => 100.0,
            id::GLOBAL_POSITION_INT => 50.0,
            id::EXTENDED_SYS_STATE => 5.0,
            id::SYS_STATUS => 5.0,
            id::HOME_POSITION => 0.5,
            _ => return None,
        };
        Some(1.0 / hz)
    }

    fn heartbeat(&self) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        base_mode |= match self.mode {
            Px4Mode::Position => {
                MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
            }
            _ => {
                MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
            }
        };
        if self.armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn telemetry<'a>(&'a self, v: &SimVehicle, now_s: f64) -> TelemetryContext<'a> {
        TelemetryContext {
            params: &self.params,
            home_local_m: self.home_local_m,
            now_s,
            boot_s: self.boot_s,
            armable: self.arming_denial(v, now_s).is_none(),
            flight_sw_version: FLIGHT_SW_VERSION,
            system_id: self.system_id,
        }
    }

    /// Why arming would be refused now, if it would.
    fn arming_denial(&self, v: &SimVehicle, now_s: f64) -> Option<&'static str> {
        if !v.has_position_estimate(now_s) {
            return Some("Arming denied: no position estimate");
        }
        match self.mode {
            Px4Mode::Land | Px4Mode::ReturnToLaunch => Some("Arming denied: mode not armable"),
            Px4Mode::Offboard if !self.setpoints.is_present(now_s) => {
                Some("Arming denied: no offboard signal")
            }
            _ => None,
        }
    }

    fn pose(v: &SimVehicle, now_s: f64) -> Pose {
        Pose {
            position_m: v.estimated_position_m(now_s).unwrap_or_default(),
            yaw_rad: v.yaw_rad(),
        }
    }

    /// Enters `mode` and starts its behaviour.
    fn enter_mode(&mut self, mode: Px4Mode, v: &mut SimVehicle, now_s: f64, out: &mut Outbox) {
        let changed = mode != self.mode;
        self.mode = mode;
        let here = v.estimated_position_m(now_s).unwrap_or_default();
        let guidance = match mode {
            Px4Mode::Position | Px4Mode::Hold if v.is_on_ground() => Guidance::Idle,
            Px4Mode::Position | Px4Mode::Hold => Guidance::HoldAt(here),
            Px4Mode::Takeoff => Guidance::Climb {
                altitude_m: self.params.takeoff_altitude_m,
                hold_ne_m: [here.x, here.y],
            },
            Px4Mode::Land => Guidance::Land {
                hold_ne_m: [here.x, here.y],
            },
            Px4Mode::ReturnToLaunch => {
                Guidance::HoldAt(Ned::new(self.home_local_m.x, self.home_local_m.y, here.z))
            }
            Px4Mode::Offboard => self.last_setpoint.unwrap_or(Guidance::HoldAt(here)),
        };
        v.set_guidance(guidance);
        if changed {
            tracing::info!(
                system = self.system_id,
                mode = mode.name(),
                "PX4 mode change"
            );
            out.statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Flight mode: {}", mode.name()),
            );
        }
    }

    fn set_armed(
        &mut self,
        armed: bool,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
        why: &str,
    ) {
        if armed == self.armed {
            return;
        }
        self.armed = armed;
        v.set_motors(armed);
        if armed {
            self.armed_at_s = now_s;
            self.took_off_since_arming = false;
            self.landed_at_s = None;
            self.home_local_m = v.estimated_position_m(now_s).unwrap_or_default();
            // Re-enter the mode so that Takeoff/Offboard behaviours start with the motors.
            self.enter_mode(self.mode, v, now_s, out);
            out.statustext(MavSeverity::MAV_SEVERITY_INFO, &format!("Armed by {why}"));
        } else {
            v.set_guidance(Guidance::Idle);
            out.statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Disarmed by {why}"),
            );
        }
    }

    fn command_target_ok(&self, cmd: &Command) -> bool {
        let component_ok =
            cmd.target_component == AUTOPILOT_COMPONENT_ID || cmd.target_component == 0;
        match cmd.command {
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES | MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                cmd.target_system == 0 || cmd.target_system == self.system_id
            }
            _ => cmd.target_system == self.system_id && component_ok,
        }
    }

    fn handle_command(
        &mut self,
        header: &MavHeader,
        cmd: &Command,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        if !self.command_target_ok(cmd) {
            out.ack(cmd.command, MavResult::MAV_RESULT_FAILED, header);
            return;
        }
        let p = cmd.params;
        let result = match cmd.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let force = p[1] == FORCE_ARM_MAGIC;
                if p[0] >= 0.5 {
                    match self.arming_denial(v, now_s) {
                        Some(reason) if !force => {
                            out.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, reason);
                            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                        }
                        _ => {
                            self.set_armed(true, v, now_s, out, "external command");
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                    }
                } else if self.armed && !v.is_on_ground() && !force {
                    out.statustext(
                        MavSeverity::MAV_SEVERITY_CRITICAL,
                        "Disarming denied: not landed",
                    );
                    MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                } else {
                    self.set_armed(false, v, now_s, out, "external command");
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let base = p[0] as u32;
                if base & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32 == 0 {
                    MavResult::MAV_RESULT_UNSUPPORTED
                } else {
                    match Px4Mode::from_main_sub(p[1] as u8, finite(p[2]).unwrap_or(0.0) as u8) {
                        Some(mode) => self.request_mode(mode, v, now_s, out),
                        None => MavResult::MAV_RESULT_UNSUPPORTED,
                    }
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                if !v.has_position_estimate(now_s) {
                    MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                } else if !v.is_on_ground() {
                    // Already flying: PX4 accepts and holds; we do the same.
                    self.enter_mode(Px4Mode::Hold, v, now_s, out);
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    // param7 is an AMSL altitude in PX4; NaN means MIS_TAKEOFF_ALT.
                    if let Some(amsl) = finite(p[6]) {
                        let above_home = amsl - self.params.origin_alt_amsl_m;
                        if above_home > 0.5 {
                            self.params.takeoff_altitude_m = above_home;
                        }
                    }
                    self.enter_mode(Px4Mode::Takeoff, v, now_s, out);
                    if !self.armed {
                        v.set_guidance(Guidance::Idle);
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_NAV_LAND => self.request_mode(Px4Mode::Land, v, now_s, out),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.request_mode(Px4Mode::ReturnToLaunch, v, now_s, out)
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let message_id = p[0] as u32;
                let interval_us = p[1];
                if !messages::is_buildable(message_id) || message_id == id::AUTOPILOT_VERSION {
                    MavResult::MAV_RESULT_DENIED
                } else {
                    let interval_s = if interval_us == 0.0 {
                        Self::default_rate_s(message_id)
                    } else if interval_us < 0.0 {
                        None
                    } else {
                        Some(f64::from(interval_us) * 1e-6)
                    };
                    self.streams.set(message_id, interval_s, now_s);
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => {
                let message_id = p[0] as u32;
                self.request_message(message_id, header, v, now_s, out);
                return;
            }
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.request_message(id::AUTOPILOT_VERSION, header, v, now_s, out);
                return;
            }
            MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => {
                if self.armed {
                    MavResult::MAV_RESULT_DENIED
                } else if p[0] == 1.0 {
                    self.reboot_requested = true;
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_UNSUPPORTED
                }
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        out.ack(cmd.command, result, header);
    }

    fn request_message(
        &mut self,
        message_id: u32,
        header: &MavHeader,
        v: &SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        let command = MavCmd::MAV_CMD_REQUEST_MESSAGE;
        let msg = if message_id == id::HEARTBEAT {
            Some(self.heartbeat())
        } else {
            messages::build(message_id, v, &self.telemetry(v, now_s))
        };
        match msg {
            Some(m) => {
                out.ack(command, MavResult::MAV_RESULT_ACCEPTED, header);
                out.push(m);
            }
            None => out.ack(command, MavResult::MAV_RESULT_DENIED, header),
        }
    }

    fn request_mode(
        &mut self,
        mode: Px4Mode,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) -> MavResult {
        if !v.has_position_estimate(now_s) {
            out.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Switching mode denied: no position estimate",
            );
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if mode == Px4Mode::Offboard && !self.setpoints.is_present(now_s) {
            out.statustext(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "Switching to Offboard is currently not available",
            );
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if mode == Px4Mode::Takeoff && !v.is_on_ground() {
            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if !self.armed && matches!(mode, Px4Mode::Land | Px4Mode::ReturnToLaunch) {
            // PX4 accepts these while disarmed; nothing moves.
            self.mode = mode;
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        self.enter_mode(mode, v, now_s, out);
        if !self.armed {
            v.set_guidance(Guidance::Idle);
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    pub fn handle(
        &mut self,
        header: &MavHeader,
        msg: &MavMessage,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        if let Some(cmd) = Command::from_message(msg) {
            self.handle_command(header, &cmd, v, now_s, out);
            return;
        }
        match msg {
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                let system_ok = sp.target_system == 0 || sp.target_system == self.system_id;
                if !system_ok {
                    return;
                }
                match px4_guidance(sp, &Self::pose(v, now_s)) {
                    Ok(guidance) => {
                        self.setpoints.last_s = Some(now_s);
                        self.last_setpoint = Some(guidance);
                        if self.mode == Px4Mode::Offboard && self.armed {
                            v.set_guidance(guidance);
                        }
                    }
                    Err(why) => {
                        tracing::warn!(system = self.system_id, "setpoint dropped: {why}");
                        if !self.unsupported_frame_reported {
                            self.unsupported_frame_reported = true;
                            out.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, &why.to_string());
                        }
                    }
                }
            }
            MavMessage::SET_MODE(m) => {
                if u32::from(m.target_system) != u32::from(self.system_id) {
                    return;
                }
                let result = match Px4Mode::from_custom_mode(m.custom_mode) {
                    Some(mode) => self.request_mode(mode, v, now_s, out),
                    None => MavResult::MAV_RESULT_UNSUPPORTED,
                };
                out.ack(MavCmd::MAV_CMD_DO_SET_MODE, result, header);
            }
            _ => {}
        }
    }

    pub fn on_event(
        &mut self,
        event: VehicleEvent,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        match event {
            VehicleEvent::LiftOff => {
                self.took_off_since_arming = true;
                self.landed_at_s = None;
                out.statustext(MavSeverity::MAV_SEVERITY_INFO, "Takeoff detected");
            }
            VehicleEvent::ClimbComplete => {
                if self.mode == Px4Mode::Takeoff {
                    self.enter_mode(Px4Mode::Hold, v, now_s, out);
                }
            }
            VehicleEvent::TouchDown => {
                self.landed_at_s = Some(now_s);
                out.statustext(MavSeverity::MAV_SEVERITY_INFO, "Landing detected");
            }
        }
    }

    pub fn tick(&mut self, v: &mut SimVehicle, now_s: f64, out: &mut Outbox) {
        if self.armed {
            // COM_OF_LOSS_T: offboard loss → Hold (COM_OBL_RC_ACT Position falls back to Hold
            // without RC).
            if self.mode == Px4Mode::Offboard
                && self.setpoints.silent_for_s(now_s) > OFFBOARD_LOSS_TIMEOUT_S
            {
                out.statustext(
                    MavSeverity::MAV_SEVERITY_CRITICAL,
                    "Failsafe: no offboard signal, Hold",
                );
                self.enter_mode(Px4Mode::Hold, v, now_s, out);
            }
            if self.mode == Px4Mode::ReturnToLaunch
                && let Guidance::HoldAt(target) = v.guidance()
                && let Some(p) = v.estimated_position_m(now_s)
                && (Ned::new(p.x - target.x, p.y - target.y, 0.0)).norm() < 0.3
            {
                v.set_guidance(Guidance::Land {
                    hold_ne_m: [target.x, target.y],
                });
            }
            if v.is_on_ground()
                && !self.took_off_since_arming
                && now_s - self.armed_at_s > PREFLIGHT_DISARM_S
            {
                self.set_armed(false, v, now_s, out, "auto preflight disarming");
            }
            if let Some(landed) = self.landed_at_s
                && v.is_on_ground()
                && now_s - landed > LAND_DISARM_S
            {
                self.set_armed(false, v, now_s, out, "landing");
                if matches!(self.mode, Px4Mode::Land | Px4Mode::ReturnToLaunch) {
                    self.mode = Px4Mode::Hold;
                }
            }
        }
        let due = self.streams.due(now_s);
        let ctx = self.telemetry(v, now_s);
        for message_id in due {
            if message_id == id::HEARTBEAT {
                out.push(self.heartbeat());
            } else if let Some(m) = messages::build(message_id, v, &ctx) {
                out.push(m);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_match_the_documented_numbers() {
        assert_eq!(Px4Mode::Offboard.custom_mode(), 393_216);
        assert_eq!(Px4Mode::Position.custom_mode(), 196_608);
        assert_eq!(Px4Mode::Takeoff.custom_mode(), 33_816_576);
        assert_eq!(Px4Mode::Hold.custom_mode(), 50_593_792);
        assert_eq!(Px4Mode::Land.custom_mode(), 100_925_440);
        for m in [
            Px4Mode::Position,
            Px4Mode::Hold,
            Px4Mode::Takeoff,
            Px4Mode::Land,
            Px4Mode::ReturnToLaunch,
            Px4Mode::Offboard,
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), Some(m));
        }
    }
}

#[cfg(test)]
mod flight_tests {
    use super::*;
    use crate::world::{FlightParams, VehicleSpec, World, WorldSpec};
    use mavlink::dialects::common::{COMMAND_LONG_DATA, MavMessage};
    use rangedock::plant::{PlantParams, PositionErrorParams};

    pub(crate) fn world() -> World {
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

    pub(crate) fn long(command: MavCmd, params: [f32; 7]) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        })
    }

    const GCS: MavHeader = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };

    fn step(ap: &mut Px4, w: &mut World, seconds: f64, out: &mut Outbox) {
        for _ in 0..(seconds / 0.005).round() as usize {
            let events = w.step(0.005);
            let now = w.time_s();
            let v = w.vehicle_mut(0).unwrap();
            for (_, e) in events {
                ap.on_event(e, v, now, out);
            }
            ap.tick(v, now, out);
        }
    }

    fn acks(out: &mut Outbox) -> Vec<(MavCmd, MavResult)> {
        out.take()
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_ACK(a) => Some((a.command, a.result)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn takeoff_climbs_to_the_default_altitude_then_holds() {
        let mut w = world();
        let mut out = Outbox::default();
        let mut ap = Px4::boot(1, params(), 0.0);
        step(&mut ap, &mut w, 0.5, &mut out);
        let now = w.time_s();
        let v = w.vehicle_mut(0).unwrap();
        ap.handle(
            &GCS,
            &long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0., 0., 0., 0., 0., 0.],
            ),
            v,
            now,
            &mut out,
        );
        ap.handle(
            &GCS,
            &long(MavCmd::MAV_CMD_NAV_TAKEOFF, [f32::NAN; 7]),
            v,
            now,
            &mut out,
        );
        assert_eq!(
            acks(&mut out),
            vec![
                (
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    MavResult::MAV_RESULT_ACCEPTED
                ),
                (MavCmd::MAV_CMD_NAV_TAKEOFF, MavResult::MAV_RESULT_ACCEPTED)
            ]
        );
        assert_eq!(ap.mode(), Px4Mode::Takeoff);
        step(&mut ap, &mut w, 6.0, &mut out);
        assert_eq!(ap.mode(), Px4Mode::Hold);
        let v = w.vehicle(0).unwrap();
        assert!((v.height_m() - 2.5).abs() < 0.15, "{}", v.height_m());
        step(&mut ap, &mut w, 5.0, &mut out);
        let v = w.vehicle(0).unwrap();
        assert!((v.height_m() - 2.5).abs() < 0.15, "{}", v.height_m());
        assert!(ap.is_armed());
    }

    #[test]
    fn holding_on_the_ground_does_not_hop() {
        let mut w = world();
        let mut out = Outbox::default();
        let mut ap = Px4::boot(1, params(), 0.0);
        let v = w.vehicle_mut(0).unwrap();
        ap.handle(
            &GCS,
            &long(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0., 0., 0., 0., 0., 0.],
            ),
            v,
            0.0,
            &mut out,
        );
        step(&mut ap, &mut w, 5.0, &mut out);
        assert!(w.vehicle(0).unwrap().is_on_ground());
        assert!(ap.is_armed());
        step(&mut ap, &mut w, 6.0, &mut out);
        assert!(!ap.is_armed(), "COM_DISARM_PRFLT");
    }
}
