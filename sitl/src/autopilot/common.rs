//! The skeleton both personalities share, written once: the heartbeat, the telemetry streams,
//! command dispatch (arm/disarm, set mode, land, return, message intervals and requests,
//! reboot), arming bookkeeping, mode entry, and the return-to-launch descent once over home.
//!
//! What a flight stack does differently is a [`Personality`] hook: its mode numbers
//! ([`FlightMode`]), take-off semantics, stream-rate rules, setpoint handling (PX4 OFFBOARD,
//! ArduPilot GUIDED), failsafes and auto-disarm rules, and the MAV_RESULTs it answers with
//! ([`Refusal`]).

use mavlink::MavHeader;
use mavlink::dialects::common::{
    FILE_TRANSFER_PROTOCOL_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag,
    MavResult, MavSeverity, MavState, MavType,
};
use rangedock::geometry::Ned;

use super::messages::{self, StreamTable, TelemetryContext, id};
use super::mission::{Home, MissionStore};
use super::params::{Changed, Encoding, ParamTable};
use super::pilot::Pilot;
use super::setpoint::Pose;
use super::{AUTOPILOT_COMPONENT_ID, AutopilotParams, Command, FORCE_ARM_MAGIC, Outbox};
use crate::world::{Guidance, SimVehicle, VehicleEvent};

/// Flight-mode numbering of one stack.
pub trait FlightMode: Copy + PartialEq {
    /// The mode MAV_CMD_NAV_LAND switches to.
    const LAND: Self;
    /// The mode MAV_CMD_NAV_RETURN_TO_LAUNCH switches to; over home it descends.
    const RETURN: Self;

    /// Name as the stack prints it.
    fn name(self) -> &'static str;

    /// HEARTBEAT.custom_mode.
    fn custom_mode(self) -> u32;

    /// HEARTBEAT.base_mode flags other than CUSTOM_MODE_ENABLED and SAFETY_ARMED.
    fn base_mode_flags(self) -> MavModeFlag;
}

/// How a stack answers an arm command while already armed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rearm {
    /// Accepted without looking further.
    Accept,
    /// The pre-arm checks run again, and may refuse.
    CheckAgain,
}

/// A refusal the two stacks answer with different MAV_RESULTs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Arming refused by a pre-arm check.
    ArmingCheck,
    /// Disarming refused while flying.
    DisarmInAir,
    /// Reboot refused while armed.
    RebootWhileArmed,
    /// REQUEST_MESSAGE for a message that cannot be produced now.
    MessageUnavailable,
}

/// What a stack says it is.
#[derive(Debug, Clone, Copy)]
pub struct Identity {
    /// HEARTBEAT.autopilot.
    pub autopilot: MavAutopilot,
    /// AUTOPILOT_VERSION.flight_sw_version: major, minor, patch, release type (0xFF official).
    pub flight_sw_version: u32,
    /// How integer parameter values travel (announced in AUTOPILOT_VERSION).
    pub param_encoding: Encoding,
    /// Whether mission item 0 is home (ArduPilot).
    pub mission_has_home: bool,
}

/// AUTOPILOT_VERSION.flight_sw_version of an official release `major.minor.patch`: one byte
/// each, then the release type 0xFF (FIRMWARE_VERSION_TYPE_OFFICIAL).
pub const fn official_release(major: u32, minor: u32, patch: u32) -> u32 {
    (major << 24) | (minor << 16) | (patch << 8) | 0xFF
}

/// Whom a command is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recipient {
    /// This autopilot.
    Me,
    /// Someone else: ignored without an answer.
    Other,
    /// Misaddressed in a way the stack answers with MAV_RESULT_FAILED.
    Refused,
}

/// State every personality keeps.
#[derive(Debug)]
pub struct Core<M> {
    pub system_id: u8,
    pub params: AutopilotParams,
    pub boot_s: f64,
    pub armed: bool,
    pub mode: M,
    pub streams: StreamTable,
    /// Home (m, local NED), set at arming.
    pub home_local_m: Ned,
    /// Time of the last touchdown, until lift-off or an arming change (s).
    pub landed_at_s: Option<f64>,
    pub reboot_requested: bool,
    /// The parameters, as the stack names and types them; the behaviours they name read
    /// their values from here.
    pub param_table: ParamTable,
    pub missions: MissionStore,
    /// Time of the last HEARTBEAT from the ground station (s), for the data-link failsafes.
    pub gcs_heartbeat_s: Option<f64>,
    /// The pilot's sticks (MANUAL_CONTROL, RC override), read by the modes that fly them and
    /// by the stick-override and RC-loss rules.
    pub pilot: Pilot,
}

impl<M> Core<M> {
    /// A freshly booted, disarmed autopilot in `mode` that streams only its 1 Hz HEARTBEAT.
    pub fn boot(
        system_id: u8,
        params: AutopilotParams,
        now_s: f64,
        mode: M,
        identity: &Identity,
        param_table: ParamTable,
    ) -> Self {
        let mut streams = StreamTable::default();
        streams.set(id::HEARTBEAT, Some(1.0), now_s);
        Self {
            system_id,
            params,
            boot_s: now_s,
            armed: false,
            mode,
            streams,
            home_local_m: Ned::zeros(),
            landed_at_s: None,
            reboot_requested: false,
            param_table,
            missions: MissionStore::new(identity.mission_has_home),
            gcs_heartbeat_s: None,
            pilot: Pilot::default(),
        }
    }

    /// Current value of parameter `name`; `fallback` if it is not declared.
    pub fn param(&self, name: &str, fallback: f64) -> f64 {
        self.param_table.get(name).unwrap_or(fallback)
    }

    /// Whether the ground station's heartbeat was seen and has been missing for longer than
    /// `timeout_s`.
    pub fn gcs_link_lost(&self, now_s: f64, timeout_s: f64) -> bool {
        self.gcs_heartbeat_s.is_some_and(|t| now_s - t > timeout_s)
    }

    /// Like [`Core::gcs_link_lost`], once per loss: the heartbeat seen is forgotten, so only a
    /// returning one re-arms the data-link failsafe.
    pub fn take_gcs_link_loss(&mut self, now_s: f64, timeout_s: f64) -> bool {
        let lost = self.gcs_link_lost(now_s, timeout_s);
        if lost {
            self.gcs_heartbeat_s = None;
        }
        lost
    }

    /// The return's first leg: over home at the current altitude `here.z`; once there,
    /// [`Personality::tick`] lands.
    pub fn return_guidance(&self, here: Ned) -> Guidance {
        let home = self.home_local_m;
        Guidance::HoldAt(Ned::new(home.x, home.y, here.z))
    }

    /// HOME_POSITION of the home set at arming, sent at `now_s`.
    pub fn home_position(&self, now_s: f64) -> MavMessage {
        messages::home_position(&self.params, &self.home_local_m, now_s)
    }
}

/// Whether a message addressed to (`target_system`, `target_component`) is for autopilot
/// `system_id`; 0 is a broadcast.
pub fn addressed_to(system_id: u8, target_system: u8, target_component: u8) -> bool {
    (target_system == 0 || target_system == system_id)
        && (target_component == 0 || target_component == AUTOPILOT_COMPONENT_ID)
}

/// Where the vehicle believes it is (origin when it has no estimate).
pub fn here(v: &SimVehicle, now_s: f64) -> Ned {
    v.estimated_position_m(now_s).unwrap_or_default()
}

/// Descend and land where the vehicle is now (`here`, its estimate).
pub fn land_here(here: Ned) -> Guidance {
    Guidance::Land {
        hold_ne_m: [here.x, here.y],
    }
}

/// Estimated position and yaw, for resolving setpoint frames.
pub fn pose(v: &SimVehicle, now_s: f64) -> Pose {
    Pose {
        position_m: here(v, now_s),
        yaw_rad: v.yaw_rad(),
    }
}

/// Implements [`Personality::core`] and [`Personality::core_mut`] over a field named `core`.
macro_rules! core_accessors {
    ($mode:ty) => {
        fn core(&self) -> &Core<$mode> {
            &self.core
        }

        fn core_mut(&mut self) -> &mut Core<$mode> {
            &mut self.core
        }
    };
}
pub(super) use core_accessors;

/// One flight stack: the hooks it must supply, and the shared skeleton built on them.
pub trait Personality {
    type Mode: FlightMode;
    const IDENTITY: Identity;
    /// How an arm command is answered while already armed.
    const REARM: Rearm;
    /// STATUSTEXT sent with a refused in-air disarm, if any.
    const DISARM_IN_AIR_TEXT: Option<&'static str> = None;

    fn core(&self) -> &Core<Self::Mode>;
    fn core_mut(&mut self) -> &mut Core<Self::Mode>;

    // ---- What differs between the stacks -------------------------------------------------

    /// The MAV_RESULT for `refusal`.
    fn refusal(refusal: Refusal) -> MavResult;

    /// Whether a command is for this autopilot.
    fn recipient(&self, cmd: &Command) -> Recipient;

    /// Why arming would be refused now, if it would.
    fn arming_denial(&self, v: &SimVehicle, now_s: f64) -> Option<&'static str>;

    /// What the vehicle does on entering `mode` (also on re-entering it at arming).
    fn mode_guidance(&mut self, mode: Self::Mode, v: &SimVehicle, now_s: f64) -> Guidance;

    /// STATUSTEXT announcing a mode change.
    fn mode_change_text(mode: Self::Mode) -> String;

    /// STATUSTEXT announcing an arming change made for reason `why`.
    fn arming_text(armed: bool, why: &str) -> String;

    /// Bookkeeping when the motors were just armed (home already set) or disarmed.
    fn on_arming(&mut self, armed: bool, now_s: f64, out: &mut Outbox);

    /// A mode request by HEARTBEAT custom_mode number (SET_MODE, MAV_CMD_DO_SET_MODE).
    fn request_custom_mode(&mut self, custom_mode: u32, now: &mut Now<'_>) -> MavResult;

    /// The custom_mode a MAV_CMD_DO_SET_MODE asks for (params 2 and 3).
    fn commanded_custom_mode(params: &[f32; 7]) -> u32;

    /// MAV_CMD_NAV_TAKEOFF with param7 `altitude_param`.
    fn takeoff(&mut self, altitude_param: f32, now: &mut Now<'_>) -> MavResult;

    /// Stream interval (s) for a SET_MESSAGE_INTERVAL of `interval_us` (0 = the stack's
    /// default, negative = stop); `None` stops the stream.
    fn stream_interval_s(message_id: u32, interval_us: f32) -> Option<f64>;

    /// Any message other than a command or SET_MODE (setpoints, stream requests).
    fn on_message(&mut self, header: &MavHeader, msg: &MavMessage, now: &mut Now<'_>);

    /// Reaction to a vehicle event (after the shared touchdown bookkeeping).
    fn on_vehicle_event(&mut self, event: VehicleEvent, now: &mut Now<'_>);

    /// Setpoint-loss failsafes, once per tick while armed.
    fn failsafes(&mut self, now: &mut Now<'_>);

    /// Automatic disarming, once per tick while armed (after the return descent).
    fn auto_disarm(&mut self, now: &mut Now<'_>);

    /// Whether a HEARTBEAT with this header and body comes from the ground station whose loss
    /// the data-link failsafe watches.
    fn is_gcs_heartbeat(&self, header: &MavHeader, heartbeat: &HEARTBEAT_DATA) -> bool;

    /// Reaction to a parameter a client just set (the table already holds the new value).
    fn on_param_changed(&mut self, _changed: &Changed, _now: &mut Now<'_>) {}

    /// A command the shared dispatch does not know (reposition, orbit, failure injection …):
    /// its result, or `None` for MAV_RESULT_UNSUPPORTED.
    fn extra_command(
        &mut self,
        _header: &MavHeader,
        _cmd: &Command,
        _now: &mut Now<'_>,
    ) -> Option<MavResult> {
        None
    }

    /// The behaviours that steer every tick while armed (missions, orbits, the pilot's
    /// sticks, precision landing), before the failsafes run.
    fn behave(&mut self, _now: &mut Now<'_>) {}

    /// The message sent for a REQUEST_MESSAGE of `message_id`, if it can be produced now.
    fn requested_message(&self, message_id: u32, v: &SimVehicle, now_s: f64) -> Option<MavMessage> {
        self.message(message_id, v, now_s)
    }

    // ---- The shared skeleton --------------------------------------------------------------

    fn system_id(&self) -> u8 {
        self.core().system_id
    }

    fn is_armed(&self) -> bool {
        self.core().armed
    }

    fn mode(&self) -> Self::Mode {
        self.core().mode
    }

    fn custom_mode(&self) -> u32 {
        self.core().mode.custom_mode()
    }

    /// Whether a reboot was commanded (MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN); clears the flag.
    fn take_reboot_request(&mut self) -> bool {
        std::mem::take(&mut self.core_mut().reboot_requested)
    }

    fn heartbeat(&self) -> MavMessage {
        let core = self.core();
        let mut base_mode =
            MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | core.mode.base_mode_flags();
        if core.armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: core.mode.custom_mode(),
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: Self::IDENTITY.autopilot,
            base_mode,
            system_status: if core.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn telemetry<'a>(&'a self, v: &SimVehicle, now_s: f64) -> TelemetryContext<'a> {
        let core = self.core();
        TelemetryContext {
            params: &core.params,
            home_local_m: core.home_local_m,
            now_s,
            boot_s: core.boot_s,
            armable: self.arming_denial(v, now_s).is_none(),
            flight_sw_version: Self::IDENTITY.flight_sw_version,
            capabilities: Self::IDENTITY.param_encoding.capability(),
            system_id: core.system_id,
        }
    }

    /// Message `message_id` as streamed now (HEARTBEAT included).
    fn message(&self, message_id: u32, v: &SimVehicle, now_s: f64) -> Option<MavMessage> {
        if message_id == id::HEARTBEAT {
            Some(self.heartbeat())
        } else {
            messages::build(message_id, v, &self.telemetry(v, now_s))
        }
    }

    /// Enters `mode` and starts its behaviour.
    fn enter_mode(&mut self, mode: Self::Mode, now: &mut Now<'_>) {
        let changed = mode != self.core().mode;
        self.core_mut().mode = mode;
        let guidance = self.mode_guidance(mode, now.v, now.t_s);
        now.v.set_guidance(guidance);
        if changed {
            tracing::info!(
                system = self.core().system_id,
                autopilot = ?Self::IDENTITY.autopilot,
                mode = mode.name(),
                "mode change"
            );
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &Self::mode_change_text(mode),
            );
        }
    }

    fn set_armed(&mut self, armed: bool, now: &mut Now<'_>, why: &str) {
        if armed == self.core().armed {
            return;
        }
        let core = self.core_mut();
        core.armed = armed;
        core.landed_at_s = None;
        now.v.set_motors(armed);
        if armed {
            core.home_local_m = here(now.v, now.t_s);
            self.on_arming(true, now.t_s, now.out);
            // Re-enter the mode so that its behaviour (take-off, setpoints) starts with the
            // motors.
            self.enter_mode(self.core().mode, now);
        } else {
            now.v.set_guidance(Guidance::Idle);
            self.on_arming(false, now.t_s, now.out);
        }
        now.out.statustext(
            MavSeverity::MAV_SEVERITY_INFO,
            &Self::arming_text(armed, why),
        );
    }

    fn handle(&mut self, header: &MavHeader, msg: &MavMessage, now: &mut Now<'_>) {
        if self.handle_service(header, msg, now) {
            return;
        }
        if let Some(cmd) = Command::from_message(msg) {
            self.handle_command(header, &cmd, now);
        } else if let MavMessage::SET_MODE(m) = msg {
            if m.target_system == self.core().system_id {
                let result = self.request_custom_mode(m.custom_mode, now);
                now.out.ack(MavCmd::MAV_CMD_DO_SET_MODE, result, header);
            }
        } else {
            self.on_message(header, msg, now);
        }
    }

    /// The protocols that are the same on both stacks: heartbeats seen (for the data-link
    /// failsafes), parameters and missions. Returns whether `msg` was one of theirs.
    fn handle_service(&mut self, header: &MavHeader, msg: &MavMessage, now: &mut Now<'_>) -> bool {
        let system_id = self.core().system_id;
        let for_me = |s, c| addressed_to(system_id, s, c);
        let from = (
            u8::try_from(header.system_id).unwrap_or(0),
            header.component_id,
        );
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                if self.is_gcs_heartbeat(header, hb) {
                    self.core_mut().gcs_heartbeat_s = Some(now.t_s);
                }
                true
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(ftp)
                if for_me(ftp.target_system, ftp.target_component) =>
            {
                now.out.push(ftp_unsupported(ftp, from));
                true
            }
            MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_) => {
                let changed =
                    self.core_mut()
                        .param_table
                        .handle(msg, for_me, &mut now.out.messages);
                if let Some(changed) = changed {
                    tracing::info!(
                        system = system_id,
                        "parameter {} set to {}",
                        changed.name,
                        changed.value
                    );
                    self.on_param_changed(&changed, now);
                }
                true
            }
            // Home is worked out only for the mission protocol, not for every setpoint.
            _ if MissionStore::is_protocol(msg) => {
                let home = self.home_item();
                let t_s = now.t_s;
                self.core_mut().missions.handle(
                    msg,
                    from,
                    for_me,
                    &home,
                    t_s,
                    &mut now.out.messages,
                );
                true
            }
            _ => false,
        }
    }

    /// Home as the mission protocol's item 0 (geodetic).
    fn home_item(&self) -> Home {
        let core = self.core();
        let (lat_deg, lon_deg, alt_amsl_m) =
            messages::to_geodetic(&core.params, &core.home_local_m);
        Home {
            lat_deg,
            lon_deg,
            alt_amsl_m,
        }
    }

    fn handle_command(&mut self, header: &MavHeader, cmd: &Command, now: &mut Now<'_>) {
        match self.recipient(cmd) {
            Recipient::Me => {}
            Recipient::Other => return,
            Recipient::Refused => {
                now.out
                    .ack(cmd.command, MavResult::MAV_RESULT_FAILED, header);
                return;
            }
        }
        let p = cmd.params;
        let result = match cmd.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(&p, now),
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let base = p[0] as u32;
                if base & MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32 == 0 {
                    MavResult::MAV_RESULT_UNSUPPORTED
                } else {
                    self.request_custom_mode(Self::commanded_custom_mode(&p), now)
                }
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => self.takeoff(p[6], now),
            MavCmd::MAV_CMD_NAV_LAND => {
                self.request_custom_mode(Self::Mode::LAND.custom_mode(), now)
            }
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
                self.request_custom_mode(Self::Mode::RETURN.custom_mode(), now)
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let message_id = p[0] as u32;
                if !messages::is_buildable(message_id) || message_id == id::AUTOPILOT_VERSION {
                    MavResult::MAV_RESULT_DENIED
                } else {
                    let interval_s = Self::stream_interval_s(message_id, p[1]);
                    self.core_mut().streams.set(message_id, interval_s, now.t_s);
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE | MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                let message_id = if cmd.command == MavCmd::MAV_CMD_REQUEST_MESSAGE {
                    p[0] as u32
                } else {
                    id::AUTOPILOT_VERSION
                };
                match self.requested_message(message_id, now.v, now.t_s) {
                    Some(m) => {
                        // The ACK first, then the message, as both stacks do.
                        now.out
                            .ack(cmd.command, MavResult::MAV_RESULT_ACCEPTED, header);
                        now.out.push(m);
                        return;
                    }
                    None => Self::refusal(Refusal::MessageUnavailable),
                }
            }
            MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN => {
                if self.core().armed {
                    Self::refusal(Refusal::RebootWhileArmed)
                } else if p[0] == 1.0 {
                    self.core_mut().reboot_requested = true;
                    MavResult::MAV_RESULT_ACCEPTED
                } else {
                    MavResult::MAV_RESULT_UNSUPPORTED
                }
            }
            _ => self
                .extra_command(header, cmd, now)
                .unwrap_or(MavResult::MAV_RESULT_UNSUPPORTED),
        };
        now.out.ack(cmd.command, result, header);
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM: param1 ≥ 0.5 arms; param2 = 21196 forces.
    fn arm_disarm(&mut self, p: &[f32; 7], now: &mut Now<'_>) -> MavResult {
        let force = p[1] == FORCE_ARM_MAGIC;
        if p[0] >= 0.5 {
            if self.core().armed && Self::REARM == Rearm::Accept {
                return MavResult::MAV_RESULT_ACCEPTED;
            }
            match self.arming_denial(now.v, now.t_s) {
                Some(reason) if !force => {
                    now.out
                        .statustext(MavSeverity::MAV_SEVERITY_CRITICAL, reason);
                    Self::refusal(Refusal::ArmingCheck)
                }
                _ => {
                    self.set_armed(true, now, "external command");
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
        } else if self.core().armed && !now.v.is_on_ground() && !force {
            if let Some(text) = Self::DISARM_IN_AIR_TEXT {
                now.out.statustext(MavSeverity::MAV_SEVERITY_CRITICAL, text);
            }
            Self::refusal(Refusal::DisarmInAir)
        } else {
            self.set_armed(false, now, "external command");
            MavResult::MAV_RESULT_ACCEPTED
        }
    }

    /// Reacts to what the vehicle did during the last step.
    fn on_event(&mut self, event: VehicleEvent, now: &mut Now<'_>) {
        match event {
            VehicleEvent::LiftOff => self.core_mut().landed_at_s = None,
            VehicleEvent::TouchDown => self.core_mut().landed_at_s = Some(now.t_s),
            VehicleEvent::ClimbComplete => {}
        }
        self.on_vehicle_event(event, now);
    }

    /// Runs timeouts, behaviours and due streams at simulation time `now_s`.
    fn tick(&mut self, now: &mut Now<'_>) {
        if self.core().armed {
            self.behave(now);
            self.failsafes(now);
            self.descend_over_home(now.v, now.t_s);
            self.auto_disarm(now);
        }
        self.core_mut()
            .missions
            .tick(now.t_s, &mut now.out.messages);
        let due = self.core_mut().streams.due(now.t_s);
        for message_id in due {
            if let Some(m) = self.message(message_id, now.v, now.t_s) {
                now.out.push(m);
            }
        }
    }

    /// Returning: once within 0.3 m of home horizontally, land there.
    fn descend_over_home(&mut self, v: &mut SimVehicle, now_s: f64) {
        if self.core().mode == Self::Mode::RETURN
            && let Guidance::HoldAt(target) = v.guidance()
            && let Some(p) = v.estimated_position_m(now_s)
            && Ned::new(p.x - target.x, p.y - target.y, 0.0).norm() < 0.3
        {
            v.set_guidance(Guidance::Land {
                hold_ne_m: [target.x, target.y],
            });
        }
    }
}

/// The MAVLink FTP answer to every request: a NAK with error UnknownCommand, since this stub
/// implements no FTP operation. Clients (MAVProxy's parameter download, for one) then fall back
/// to the plain protocols at once instead of waiting for a timeout. Payload layout as the
/// MAVLink FTP service defines it: seq (u16), session, opcode, size, req_opcode,
/// burst_complete, padding, offset (u32), data.
fn ftp_unsupported(request: &FILE_TRANSFER_PROTOCOL_DATA, to: (u8, u8)) -> MavMessage {
    const NAK: u8 = 129;
    const UNKNOWN_COMMAND: u8 = 7;
    let p = &request.payload;
    let mut payload = [0u8; 251];
    let seq = u16::from_le_bytes([p[0], p[1]]).wrapping_add(1);
    payload[0..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = p[2];
    payload[3] = NAK;
    payload[4] = 1;
    payload[5] = p[3];
    payload[12] = UNKNOWN_COMMAND;
    MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: to.0,
        target_component: to.1,
        payload,
    })
}

/// One simulation instant as a personality sees it: its vehicle, the time, and the outbox.
#[derive(Debug)]
pub struct Now<'a> {
    pub v: &'a mut SimVehicle,
    /// Simulation time (s).
    pub t_s: f64,
    pub out: &'a mut Outbox,
}

impl<'a> Now<'a> {
    pub fn new(v: &'a mut SimVehicle, t_s: f64, out: &'a mut Outbox) -> Self {
        Self { v, t_s, out }
    }
}

/// A one-vehicle world, a GCS and a stepping loop for driving a personality in unit tests.
#[cfg(test)]
#[allow(clippy::unwrap_used)]
pub(crate) mod test_support;
