//! ArduPilot Copter personality (`mavlink.md` §2, §6.3): MAV_AUTOPILOT_ARDUPILOTMEGA heartbeat
//! with Copter mode numbers, GUIDED that ignores velocity targets until airborne (takeoff
//! first), `GUID_TIMEOUT` → stop, type_mask group semantics, and no telemetry streams until a
//! GCS asks for them (SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM).

use mavlink::MavHeader;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavCmd, MavDataStream, MavMessage, MavModeFlag, MavResult,
    MavSeverity, MavState, MavType,
};
use rangedock::geometry::Ned;

use super::messages::{self, StreamTable, TelemetryContext, id};
use super::setpoint::{ArduPilotTarget, Pose, ardupilot_target};
use super::{AUTOPILOT_COMPONENT_ID, AutopilotParams, Command, FORCE_ARM_MAGIC, Outbox, finite};
use crate::world::{Guidance, SimVehicle, VehicleEvent};

/// `GUID_TIMEOUT` default (s).
pub const GUIDED_TIMEOUT_S: f64 = 3.0;
/// `DISARM_DELAY` default (s): auto-disarm after this long armed on the ground.
pub const DISARM_DELAY_S: f64 = 10.0;
/// Time from touchdown in LAND to disarm (s).
pub const LAND_DISARM_S: f64 = 1.0;
/// flight_sw_version: Copter 4.6.0 official.
const FLIGHT_SW_VERSION: u32 = (4 << 24) | (6 << 16) | 0xFF;

/// ArduCopter flight modes implemented here (HEARTBEAT.custom_mode numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CopterMode {
    Stabilize = 0,
    AltHold = 2,
    Guided = 4,
    Loiter = 5,
    Rtl = 6,
    Land = 9,
    Brake = 17,
}

impl CopterMode {
    pub fn from_number(n: u32) -> Option<Self> {
        Some(match n {
            0 => CopterMode::Stabilize,
            2 => CopterMode::AltHold,
            4 => CopterMode::Guided,
            5 => CopterMode::Loiter,
            6 => CopterMode::Rtl,
            9 => CopterMode::Land,
            17 => CopterMode::Brake,
            _ => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            CopterMode::Stabilize => "STABILIZE",
            CopterMode::AltHold => "ALT_HOLD",
            CopterMode::Guided => "GUIDED",
            CopterMode::Loiter => "LOITER",
            CopterMode::Rtl => "RTL",
            CopterMode::Land => "LAND",
            CopterMode::Brake => "BRAKE",
        }
    }

    fn requires_position(self) -> bool {
        matches!(
            self,
            CopterMode::Guided | CopterMode::Loiter | CopterMode::Rtl | CopterMode::Brake
        )
    }

    fn allows_arming(self) -> bool {
        !matches!(self, CopterMode::Rtl | CopterMode::Land | CopterMode::Brake)
    }
}

/// State of one simulated ArduCopter.
#[derive(Debug)]
pub struct ArduPilot {
    system_id: u8,
    params: AutopilotParams,
    boot_s: f64,
    armed: bool,
    mode: CopterMode,
    streams: StreamTable,
    /// Time of the last accepted velocity target, while one is active (s).
    velocity_target_s: Option<f64>,
    on_ground_since_s: f64,
    landed_at_s: Option<f64>,
    home_local_m: Ned,
    reboot_requested: bool,
}

impl ArduPilot {
    pub fn boot(system_id: u8, params: AutopilotParams, now_s: f64) -> Self {
        let mut streams = StreamTable::default();
        streams.set(id::HEARTBEAT, Some(1.0), now_s);
        let mut ap = Self {
            system_id,
            params,
            boot_s: now_s,
            armed: false,
            mode: CopterMode::Stabilize,
            streams,
            velocity_target_s: None,
            on_ground_since_s: now_s,
            landed_at_s: None,
            home_local_m: Ned::zeros(),
            reboot_requested: false,
        };
        let hz = params.stream_group_rate_hz;
        if hz > 0.0 {
            for group in [
                MavDataStream::MAV_DATA_STREAM_EXTENDED_STATUS,
                MavDataStream::MAV_DATA_STREAM_POSITION,
                MavDataStream::MAV_DATA_STREAM_EXTRA1,
            ] {
                ap.request_data_stream(group, hz, true, now_s);
            }
        }
        ap
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    pub fn is_armed(&self) -> bool {
        self.armed
    }

    pub fn mode(&self) -> CopterMode {
        self.mode
    }

    pub fn custom_mode(&self) -> u32 {
        self.mode as u32
    }

    /// Whether a reboot was commanded; clears the flag.
    pub fn take_reboot_request(&mut self) -> bool {
        std::mem::take(&mut self.reboot_requested)
    }

    fn heartbeat(&self) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
        if self.mode == CopterMode::Guided {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        if self.armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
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

    fn arming_denial(&self, v: &SimVehicle, now_s: f64) -> Option<&'static str> {
        if !v.has_position_estimate(now_s) {
            Some("PreArm: Need Position Estimate")
        } else if !self.mode.allows_arming() {
            Some("Arm: Mode not armable")
        } else {
            None
        }
    }

    fn here(v: &SimVehicle, now_s: f64) -> Ned {
        v.estimated_position_m(now_s).unwrap_or_default()
    }

    fn enter_mode(&mut self, mode: CopterMode, v: &mut SimVehicle, now_s: f64, out: &mut Outbox) {
        let changed = mode != self.mode;
        self.mode = mode;
        self.velocity_target_s = None;
        let here = Self::here(v, now_s);
        let guidance = if !self.armed || (v.is_on_ground() && mode != CopterMode::Land) {
            Guidance::Idle
        } else {
            match mode {
                CopterMode::Land => Guidance::Land {
                    hold_ne_m: [here.x, here.y],
                },
                CopterMode::Rtl => {
                    Guidance::HoldAt(Ned::new(self.home_local_m.x, self.home_local_m.y, here.z))
                }
                _ => Guidance::HoldAt(here),
            }
        };
        v.set_guidance(guidance);
        if changed {
            tracing::info!(
                system = self.system_id,
                mode = mode.name(),
                "ArduPilot mode change"
            );
            out.statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("Mode {}", mode.name()),
            );
        }
    }

    fn request_mode(
        &mut self,
        number: u32,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) -> MavResult {
        let Some(mode) = CopterMode::from_number(number) else {
            out.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Flight mode change failed",
            );
            return MavResult::MAV_RESULT_FAILED;
        };
        if mode.requires_position() && !v.has_position_estimate(now_s) {
            out.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "Flight mode change failed: {} requires position",
                    mode.name()
                ),
            );
            return MavResult::MAV_RESULT_FAILED;
        }
        self.enter_mode(mode, v, now_s, out);
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn set_armed(&mut self, armed: bool, v: &mut SimVehicle, now_s: f64, out: &mut Outbox) {
        if armed == self.armed {
            return;
        }
        self.armed = armed;
        v.set_motors(armed);
        self.on_ground_since_s = now_s;
        self.landed_at_s = None;
        if armed {
            self.home_local_m = Self::here(v, now_s);
            out.push(messages::home_position(
                &self.params,
                &self.home_local_m,
                now_s,
            ));
            self.enter_mode(self.mode, v, now_s, out);
            out.statustext(MavSeverity::MAV_SEVERITY_INFO, "Arming motors");
        } else {
            v.set_guidance(Guidance::Idle);
            self.velocity_target_s = None;
            out.statustext(MavSeverity::MAV_SEVERITY_INFO, "Disarming motors");
        }
    }

    fn is_for_me(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.system_id)
            && (target_component == 0 || target_component == AUTOPILOT_COMPONENT_ID)
    }

    fn handle_command(
        &mut self,
        header: &MavHeader,
        cmd: &Command,
        v: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        if !self.is_for_me(cmd.target_system, cmd.target_component) {
            return;
        }
        let p = cmd.params;
        let result = match cmd.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let force = p[1] == FORCE_ARM_MAGIC;
                if p[0] >= 0.5 {
                    if self.armed {
                        MavResult::MAV_RESULT_ACCEPTED
                    } else {
                        match self.arming_denial(v, now_s) {
                            Some(reason) if !force => {
                                out.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, reason);
                                MavResult::MAV_RESULT_FAILED
                            }
                            _ => {
                                self.set_armed(true, v, now_s, out);
                                MavResult::MAV_RESULT_ACCEPTED
                            }
                        }
                    }
                } else if self.armed && !v.is_on_ground() && !force {
                    MavResult::MAV_RESULT_FAILED
                } else {
                    self.set_armed(false, v, now_s, out);
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let base = p[0] as u32;
                if base & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32 == 0 {
                    MavResult::MAV_RESULT_UNSUPPORTED
                } else {
                    self.request_mode(p[1] as u32, v, now_s, out)
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                if self.mode != CopterMode::Guided || !self.armed || !v.is_on_ground() {
                    MavResult::MAV_RESULT_FAILED
                } else {
                    let altitude_m = finite(p[6])
                        .filter(|a| *a > 0.0)
                        .unwrap_or(self.params.takeoff_altitude_m);
                    let here = Self::here(v, now_s);
                    v.set_guidance(Guidance::Climb {
                        altitude_m,
                        hold_ne_m: [here.x, here.y],
                    });
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_NAV_LAND => self.request_mode(CopterMode::Land as u32, v, now_s, out),
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.request_mode(CopterMode::Rtl as u32, v, now_s, out)
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let message_id = p[0] as u32;
                if !messages::is_buildable(message_id) || message_id == id::AUTOPILOT_VERSION {
                    MavResult::MAV_RESULT_DENIED
                } else {
                    let interval = p[1];
                    // ArduPilot: 0 → default (none streamed by default here), −1 → stop.
                    let interval_s = (interval > 0.0).then(|| f64::from(interval) * 1e-6);
                    self.streams.set(message_id, interval_s, now_s);
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE | MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                let message_id = if cmd.command == MavCmd::MAV_CMD_REQUEST_MESSAGE {
                    p[0] as u32
                } else {
                    id::AUTOPILOT_VERSION
                };
                let msg = if message_id == id::HEARTBEAT {
                    Some(self.heartbeat())
                } else if message_id == id::HOME_POSITION {
                    Some(messages::home_position(
                        &self.params,
                        &self.home_local_m,
                        now_s,
                    ))
                } else {
                    messages::build(message_id, v, &self.telemetry(v, now_s))
                };
                match msg {
                    Some(m) => {
                        out.ack(cmd.command, MavResult::MAV_RESULT_ACCEPTED, header);
                        out.push(m);
                        return;
                    }
                    None => MavResult::MAV_RESULT_FAILED,
                }
            }
            MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => {
                if self.armed {
                    MavResult::MAV_RESULT_FAILED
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

    fn request_data_stream(
        &mut self,
        stream: MavDataStream,
        rate_hz: f64,
        start: bool,
        now_s: f64,
    ) {
        let members: &[u32] = match stream {
            MavDataStream::MAV_DATA_STREAM_ALL => &[
                id::SYS_STATUS,
                id::EXTENDED_SYS_STATE,
                id::GLOBAL_POSITION_INT,
                id::LOCAL_POSITION_NED,
                id::ATTITUDE,
            ],
            MavDataStream::MAV_DATA_STREAM_EXTENDED_STATUS => {
                &[id::SYS_STATUS, id::EXTENDED_SYS_STATE]
            }
            MavDataStream::MAV_DATA_STREAM_POSITION => {
                &[id::GLOBAL_POSITION_INT, id::LOCAL_POSITION_NED]
            }
            MavDataStream::MAV_DATA_STREAM_EXTRA1 => &[id::ATTITUDE],
            _ => &[],
        };
        let interval_s = (start && rate_hz > 0.0).then(|| 1.0 / rate_hz);
        for m in members {
            self.streams.set(*m, interval_s, now_s);
        }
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
                if !self.is_for_me(sp.target_system, sp.target_component)
                    || self.mode != CopterMode::Guided
                {
                    return;
                }
                // `is_disarmed_or_landed()`: targets do nothing on the ground (take off first).
                if !self.armed || v.is_on_ground() {
                    return;
                }
                let pose = Pose {
                    position_m: Self::here(v, now_s),
                    yaw_rad: v.yaw_rad(),
                };
                match ardupilot_target(sp, &pose) {
                    ArduPilotTarget::Track {
                        guidance,
                        has_velocity,
                    } => {
                        v.set_guidance(guidance);
                        self.velocity_target_s = has_velocity.then_some(now_s);
                    }
                    ArduPilotTarget::Stop(why) => {
                        tracing::warn!(system = self.system_id, "guided target rejected: {why}");
                        v.set_guidance(Guidance::HoldAt(pose.position_m));
                        self.velocity_target_s = None;
                    }
                }
            }
            MavMessage::SET_MODE(m) => {
                if m.target_system != self.system_id {
                    return;
                }
                let result = self.request_mode(m.custom_mode, v, now_s, out);
                out.ack(MavCmd::MAV_CMD_DO_SET_MODE, result, header);
            }
            MavMessage::REQUEST_DATA_STREAM(r)
                if self.is_for_me(r.target_system, r.target_component) =>
            {
                self.request_data_stream(
                    r.req_stream_id,
                    f64::from(r.req_message_rate),
                    r.start_stop != 0,
                    now_s,
                );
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
            VehicleEvent::LiftOff => self.landed_at_s = None,
            VehicleEvent::ClimbComplete => {
                let here = Self::here(v, now_s);
                v.set_guidance(Guidance::HoldAt(here));
            }
            VehicleEvent::TouchDown => {
                self.on_ground_since_s = now_s;
                self.landed_at_s = Some(now_s);
                if self.mode == CopterMode::Guided {
                    v.set_guidance(Guidance::Idle);
                }
                let _ = out;
            }
        }
    }

    pub fn tick(&mut self, v: &mut SimVehicle, now_s: f64, out: &mut Outbox) {
        if self.armed {
            if let Some(t) = self.velocity_target_s
                && now_s - t > GUIDED_TIMEOUT_S
            {
                // GUID_TIMEOUT: velocity and acceleration targets zeroed; the copter stops.
                tracing::info!(system = self.system_id, "GUID_TIMEOUT: stopping");
                v.set_guidance(Guidance::HoldAt(Self::here(v, now_s)));
                self.velocity_target_s = None;
            }
            if self.mode == CopterMode::Rtl
                && let Guidance::HoldAt(target) = v.guidance()
                && let Some(p) = v.estimated_position_m(now_s)
                && Ned::new(p.x - target.x, p.y - target.y, 0.0).norm() < 0.3
            {
                v.set_guidance(Guidance::Land {
                    hold_ne_m: [target.x, target.y],
                });
            }
            if let Some(landed) = self.landed_at_s
                && matches!(self.mode, CopterMode::Land | CopterMode::Rtl)
                && now_s - landed > LAND_DISARM_S
            {
                self.set_armed(false, v, now_s, out);
            } else if v.is_on_ground() && now_s - self.on_ground_since_s > DISARM_DELAY_S {
                self.set_armed(false, v, now_s, out);
            }
            if !v.is_on_ground() {
                self.on_ground_since_s = now_s;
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
    fn copter_mode_numbers_match_arducopter() {
        assert_eq!(CopterMode::Guided as u32, 4);
        assert_eq!(CopterMode::Loiter as u32, 5);
        assert_eq!(CopterMode::Land as u32, 9);
        assert_eq!(CopterMode::Brake as u32, 17);
        assert_eq!(CopterMode::from_number(4), Some(CopterMode::Guided));
        assert_eq!(CopterMode::from_number(3), None);
    }
}
