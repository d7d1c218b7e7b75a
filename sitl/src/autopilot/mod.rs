//! Autopilot personalities: what a PX4 or ArduPilot Copter flight stack says and does on its
//! MAVLink link, for the features rangedock uses (`mavlink.md` §1, §2, §6.3).
//!
//! A personality is a pure state machine over one vehicle of the [`World`](crate::world::World):
//! [`Autopilot::handle`] takes one received message, [`Autopilot::tick`] runs once per simulation
//! step (timeouts, streams, behaviours) and both append the messages to send to an outbox. The
//! transport (UDP/TCP, packet loss) lives in [`crate::link`].
//!
//! Both personalities are one skeleton ([`common::Personality`]: heartbeat, telemetry streams,
//! command dispatch, arming, mode entry, the return descent) with per-firmware hooks for what
//! differs: mode numbers, take-off semantics, stream-rate rules, OFFBOARD/GUIDED setpoints,
//! failsafes and auto-disarm.

pub mod ardupilot;
pub mod auto_mission;
pub mod common;
pub mod geo;
pub mod messages;
pub mod mission;
pub mod motion;
pub mod params;
pub mod pilot;
pub mod precland;
pub mod px4;
pub mod sensors;
pub mod setpoint;

use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, MavCmd, MavFrame, MavMessage, MavResult, MavSeverity, STATUSTEXT_DATA,
};

use crate::world::{SimVehicle, VehicleEvent};
use common::{Now, Personality};

/// Which flight stack to imitate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotKind {
    /// PX4: MAV_AUTOPILOT_PX4, main/sub custom modes, OFFBOARD.
    Px4,
    /// ArduPilot Copter: MAV_AUTOPILOT_ARDUPILOTMEGA, mode numbers, GUIDED.
    Ardupilot,
}

/// Component id of the autopilot (MAV_COMP_ID_AUTOPILOT1).
pub const AUTOPILOT_COMPONENT_ID: u8 = 1;

/// `param2` value that forces arming/disarming (bypasses checks).
pub const FORCE_ARM_MAGIC: f32 = 21196.0;

/// Parameters common to both personalities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutopilotParams {
    /// Default takeoff altitude above home (m): PX4 `MIS_TAKEOFF_ALT` 2.5; used by ArduPilot
    /// when a takeoff command carries no altitude.
    pub takeoff_altitude_m: f64,
    /// Geodetic position of this vehicle's local origin: latitude, longitude (deg) and altitude
    /// AMSL (m).
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    pub origin_alt_amsl_m: f64,
    /// ArduPilot: boot-time rate of the EXTENDED_STATUS, POSITION, EXTRA1 groups (Hz, 0 = off).
    pub stream_group_rate_hz: f64,
}

/// A command from COMMAND_LONG or COMMAND_INT, reduced to what the personalities need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub command: MavCmd,
    /// params 1–7 (COMMAND_INT x/y arrive as degrees·1e7 cast to f32, z as is).
    pub params: [f32; 7],
    pub target_system: u8,
    pub target_component: u8,
    /// COMMAND_INT: its frame and its x/y exactly (degrees·1e7 in the global frames);
    /// `None` for COMMAND_LONG, whose positions are degrees and metres AMSL.
    pub int_position: Option<(MavFrame, [i32; 2])>,
}

impl Command {
    /// Extracts a command from COMMAND_LONG / COMMAND_INT; `None` for other messages.
    pub fn from_message(msg: &MavMessage) -> Option<Self> {
        match msg {
            MavMessage::COMMAND_LONG(c) => Some(Self {
                command: c.command,
                params: [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ],
                target_system: c.target_system,
                target_component: c.target_component,
                int_position: None,
            }),
            MavMessage::COMMAND_INT(c) => Some(Self {
                command: c.command,
                params: [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ],
                target_system: c.target_system,
                target_component: c.target_component,
                int_position: Some((c.frame, [c.x, c.y])),
            }),
            _ => None,
        }
    }
}

/// Messages produced by a personality (all sent from `AUTOPILOT_COMPONENT_ID`).
#[derive(Debug, Default)]
pub struct Outbox {
    pub messages: Vec<MavMessage>,
}

impl Outbox {
    pub fn push(&mut self, msg: MavMessage) {
        self.messages.push(msg);
    }

    /// COMMAND_ACK addressed to the sender of the command.
    pub fn ack(&mut self, command: MavCmd, result: MavResult, to: &MavHeader) {
        self.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: u8::try_from(to.system_id).unwrap_or(0),
            target_component: to.component_id,
        }));
    }

    /// STATUSTEXT, truncated to the 50 characters of one chunk.
    pub fn statustext(&mut self, severity: MavSeverity, text: &str) {
        let mut t = text.to_owned();
        while t.len() > 50 {
            t.pop();
        }
        tracing::info!(severity = ?severity, "STATUSTEXT {t}");
        self.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: t.as_str().into(),
            id: 0,
            chunk_seq: 0,
        }));
    }

    pub fn take(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.messages)
    }
}

/// A personality for one vehicle.
#[derive(Debug)]
pub enum Autopilot {
    Px4(px4::Px4),
    ArduPilot(ardupilot::ArduPilot),
}

impl Autopilot {
    /// A freshly booted autopilot for system `system_id`, booting at `now_s`.
    pub fn boot(kind: AutopilotKind, system_id: u8, params: AutopilotParams, now_s: f64) -> Self {
        match kind {
            AutopilotKind::Px4 => Autopilot::Px4(px4::Px4::boot(system_id, params, now_s)),
            AutopilotKind::Ardupilot => {
                Autopilot::ArduPilot(ardupilot::ArduPilot::boot(system_id, params, now_s))
            }
        }
    }

    /// Sets parameters as a ground station would before the flight; the first name this stack
    /// has no parameter for is the error (those before it are set).
    pub fn preset_params(&mut self, presets: &[(String, f64)]) -> Result<(), String> {
        let table = match self {
            Autopilot::Px4(a) => &mut a.core_mut().param_table,
            Autopilot::ArduPilot(a) => &mut a.core_mut().param_table,
        };
        for (name, value) in presets {
            table.set(name, *value).ok_or_else(|| name.clone())?;
        }
        Ok(())
    }

    pub fn system_id(&self) -> u8 {
        match self {
            Autopilot::Px4(a) => a.system_id(),
            Autopilot::ArduPilot(a) => a.system_id(),
        }
    }

    /// Handles one received message at simulation time `now_s`.
    pub fn handle(
        &mut self,
        header: &MavHeader,
        msg: &MavMessage,
        vehicle: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        let now = &mut Now::new(vehicle, now_s, out);
        match self {
            Autopilot::Px4(a) => a.handle(header, msg, now),
            Autopilot::ArduPilot(a) => a.handle(header, msg, now),
        }
    }

    /// Reacts to what the vehicle did during the last step.
    pub fn on_event(
        &mut self,
        event: VehicleEvent,
        vehicle: &mut SimVehicle,
        now_s: f64,
        out: &mut Outbox,
    ) {
        let now = &mut Now::new(vehicle, now_s, out);
        match self {
            Autopilot::Px4(a) => a.on_event(event, now),
            Autopilot::ArduPilot(a) => a.on_event(event, now),
        }
    }

    /// Runs timeouts, behaviours and due streams at simulation time `now_s`.
    pub fn tick(&mut self, vehicle: &mut SimVehicle, now_s: f64, out: &mut Outbox) {
        let now = &mut Now::new(vehicle, now_s, out);
        match self {
            Autopilot::Px4(a) => a.tick(now),
            Autopilot::ArduPilot(a) => a.tick(now),
        }
    }

    pub fn is_armed(&self) -> bool {
        match self {
            Autopilot::Px4(a) => a.is_armed(),
            Autopilot::ArduPilot(a) => a.is_armed(),
        }
    }

    /// Whether a reboot was commanded over MAVLink; clears the request.
    pub fn take_reboot_request(&mut self) -> bool {
        match self {
            Autopilot::Px4(a) => a.take_reboot_request(),
            Autopilot::ArduPilot(a) => a.take_reboot_request(),
        }
    }

    /// HEARTBEAT custom_mode as currently reported.
    pub fn custom_mode(&self) -> u32 {
        match self {
            Autopilot::Px4(a) => a.custom_mode(),
            Autopilot::ArduPilot(a) => a.custom_mode(),
        }
    }
}

/// Whether `value` is a usable number (MAVLink uses NaN for "not set").
pub fn finite(value: f32) -> Option<f64> {
    value.is_finite().then_some(f64::from(value))
}
