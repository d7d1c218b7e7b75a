//! The vehicle vocabulary: what an autopilot tells rangedock and what rangedock tells it, in the
//! terms both the MAVLink adapter ([`crate::autopilot::translate`]) and the mission controller
//! ([`crate::service::control`]) speak. The adapter maps MAVLink to these types and back; the
//! controller decides in them; neither imports the other. Pure data and the stacks' documented
//! mode numbers and names: no MAVLink, no I/O.

use serde::{Deserialize, Serialize};

/// rangedock's own MAVLink component: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const RANGEDOCK_COMPONENT_ID: u8 = 191;

/// Which autopilot firmware the vehicle runs (from HEARTBEAT.autopilot, or forced in config).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotKind {
    Px4,
    ArduPilot,
}

/// The flight modes the service cares about, decoded from HEARTBEAT.custom_mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FlightMode {
    /// PX4 OFFBOARD or ArduPilot GUIDED: external setpoints fly the vehicle.
    External,
    /// A mode that keeps the vehicle where it is whatever the sticks say: PX4 AUTO.LOITER
    /// ("Hold": position and altitude held, sticks ignored unless moved past
    /// `MAN_OVERRIDE_SPD`/`COM_RC_OVERRIDE`, docs.px4.io flight_modes_mc/hold.html) or ArduCopter
    /// BRAKE (stops and holds, "does not accept any input from the pilot",
    /// ardupilot.org copter/docs/brake-mode.html). ArduCopter LOITER is not one: it flies the
    /// throttle stick as a climb rate (a stick at its minimum descends at `PILOT_SPEED_DN`).
    Hold,
    Land,
    /// PX4 AUTO.PRECLAND (main mode 4, sub mode 9): Land on the landing target LANDING_TARGET
    /// reports (navigator's precland, "Required" mode). ArduCopter has no such mode: its LAND
    /// uses the target itself when `PLND_ENABLED`.
    PrecisionLand,
    ReturnToLaunch,
    Takeoff,
    /// Anything else (manual, position control, missions …), with the raw custom_mode.
    Other(u32),
}

/// PX4 main/sub modes (px4_custom_mode.h).
pub(crate) const PX4_MAIN_AUTO: u32 = 4;
pub(crate) const PX4_MAIN_OFFBOARD: u32 = 6;
pub(crate) const PX4_SUB_TAKEOFF: u32 = 2;
pub(crate) const PX4_SUB_LOITER: u32 = 3;
pub(crate) const PX4_SUB_RTL: u32 = 5;
pub(crate) const PX4_SUB_LAND: u32 = 6;
pub(crate) const PX4_SUB_PRECLAND: u32 = 9;
/// ArduCopter mode numbers.
pub(crate) const APM_GUIDED: u32 = 4;
pub(crate) const APM_RTL: u32 = 6;
pub(crate) const APM_LAND: u32 = 9;
pub(crate) const APM_BRAKE: u32 = 17;

impl FlightMode {
    pub fn decode(kind: AutopilotKind, custom_mode: u32) -> Self {
        match kind {
            AutopilotKind::Px4 => {
                let main = (custom_mode >> 16) & 0xFF;
                let sub = (custom_mode >> 24) & 0xFF;
                match (main, sub) {
                    (PX4_MAIN_OFFBOARD, _) => FlightMode::External,
                    (PX4_MAIN_AUTO, PX4_SUB_LOITER) => FlightMode::Hold,
                    (PX4_MAIN_AUTO, PX4_SUB_LAND) => FlightMode::Land,
                    (PX4_MAIN_AUTO, PX4_SUB_PRECLAND) => FlightMode::PrecisionLand,
                    (PX4_MAIN_AUTO, PX4_SUB_RTL) => FlightMode::ReturnToLaunch,
                    (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF) => FlightMode::Takeoff,
                    _ => FlightMode::Other(custom_mode),
                }
            }
            AutopilotKind::ArduPilot => match custom_mode {
                APM_GUIDED => FlightMode::External,
                APM_BRAKE => FlightMode::Hold,
                APM_LAND => FlightMode::Land,
                APM_RTL => FlightMode::ReturnToLaunch,
                other => FlightMode::Other(other),
            },
        }
    }
}

/// PX4 main mode names (px4_custom_mode.h: `PX4_CUSTOM_MAIN_MODE_*`), index = main mode.
const PX4_MAIN_NAMES: [&str; 11] = [
    "",
    "MANUAL",
    "ALTCTL",
    "POSCTL",
    "AUTO",
    "ACRO",
    "OFFBOARD",
    "STABILIZED",
    "RATTITUDE",
    "SIMPLE",
    "TERMINATION",
];
/// PX4 AUTO sub-mode names (`PX4_CUSTOM_SUB_MODE_AUTO_*`), index = sub mode.
const PX4_AUTO_NAMES: [&str; 11] = [
    "",
    "READY",
    "TAKEOFF",
    "LOITER",
    "MISSION",
    "RTL",
    "LAND",
    "",
    "FOLLOW_TARGET",
    "PRECLAND",
    "VTOL_TAKEOFF",
];
/// ArduCopter flight mode names (Copter's `Mode::Number`), index = custom_mode.
const COPTER_NAMES: [&str; 29] = [
    "STABILIZE",
    "ACRO",
    "ALT_HOLD",
    "AUTO",
    "GUIDED",
    "LOITER",
    "RTL",
    "CIRCLE",
    "",
    "LAND",
    "",
    "DRIFT",
    "",
    "SPORT",
    "FLIP",
    "AUTOTUNE",
    "POSHOLD",
    "BRAKE",
    "THROW",
    "AVOID_ADSB",
    "GUIDED_NOGPS",
    "SMART_RTL",
    "FLOWHOLD",
    "FOLLOW",
    "ZIGZAG",
    "SYSTEMID",
    "AUTOROTATE",
    "AUTO_RTL",
    "TURTLE",
];

/// The documented name of a HEARTBEAT custom_mode (`PX4 AUTO.LOITER`, `GUIDED`, …), for logs
/// and STATUSTEXT; unknown numbers are shown as such.
pub fn mode_name(kind: AutopilotKind, custom_mode: u32) -> String {
    let named = |names: &[&'static str], index: u32| {
        names
            .get(index as usize)
            .copied()
            .filter(|name| !name.is_empty())
    };
    match kind {
        AutopilotKind::Px4 => {
            let main = (custom_mode >> 16) & 0xFF;
            let sub = (custom_mode >> 24) & 0xFF;
            match (named(&PX4_MAIN_NAMES, main), main) {
                (Some(m), PX4_MAIN_AUTO) => match named(&PX4_AUTO_NAMES, sub) {
                    Some(s) => format!("{m}.{s}"),
                    None => format!("{m}.{sub}"),
                },
                (Some(m), _) => m.to_owned(),
                (None, _) => format!("PX4 mode {custom_mode:#x}"),
            }
        }
        AutopilotKind::ArduPilot => named(&COPTER_NAMES, custom_mode)
            .map_or_else(|| format!("Copter mode {custom_mode}"), str::to_owned),
    }
}

/// MAV_LANDED_STATE, from EXTENDED_SYS_STATE.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LandedState {
    Undefined,
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

/// COMMAND_ACK.result, as the service reasons about it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AckResult {
    Accepted,
    TemporarilyRejected,
    Denied,
    Unsupported,
    Failed,
    InProgress,
    Cancelled,
    /// Any other MAV_RESULT, by number.
    Other(u8),
}

impl AckResult {
    /// The MAV_RESULT name, for operators.
    pub fn name(self) -> String {
        match self {
            AckResult::Accepted => "MAV_RESULT_ACCEPTED".to_owned(),
            AckResult::TemporarilyRejected => "MAV_RESULT_TEMPORARILY_REJECTED".to_owned(),
            AckResult::Denied => "MAV_RESULT_DENIED".to_owned(),
            AckResult::Unsupported => "MAV_RESULT_UNSUPPORTED".to_owned(),
            AckResult::Failed => "MAV_RESULT_FAILED".to_owned(),
            AckResult::InProgress => "MAV_RESULT_IN_PROGRESS".to_owned(),
            AckResult::Cancelled => "MAV_RESULT_CANCELLED".to_owned(),
            AckResult::Other(n) => format!("MAV_RESULT {n}"),
        }
    }
}

/// What a received message tells the service. Serialisable: the step log records every event
/// the mission controller consumed, so `rangedock replay` can feed them again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum VehicleEvent {
    Heartbeat {
        system_id: u8,
        kind: AutopilotKind,
        armed: bool,
        custom_mode: u32,
        mode: FlightMode,
    },
    /// LOCAL_POSITION_NED (m, m/s).
    Position {
        system_id: u8,
        time_boot_ms: u32,
        position_m: [f64; 3],
        velocity_m_s: [f64; 3],
    },
    /// ATTITUDE yaw (rad), used to hold the heading.
    Yaw {
        system_id: u8,
        yaw_rad: f64,
    },
    /// EXTENDED_SYS_STATE.landed_state: the autopilot's own landing detector.
    Landed {
        system_id: u8,
        state: LandedState,
    },
    /// HOME_POSITION altitude (m AMSL): PX4 reads NAV_TAKEOFF's altitude as AMSL.
    Home {
        system_id: u8,
        altitude_amsl_m: f64,
    },
    CommandAck {
        system_id: u8,
        /// MAV_CMD number.
        command: u16,
        result: AckResult,
    },
    StatusText {
        system_id: u8,
        text: String,
    },
    /// A formation agent's broadcast (`V2_EXTENSION`, `autopilot::formation_wire`), from any system on
    /// the network.
    FormationState {
        system_id: u8,
        state: FormationState,
    },
    /// A formation payload that did not decode; the reason, for the operator.
    FormationStateRefused {
        system_id: u8,
        reason: String,
    },
    /// PARAM_VALUE from the autopilot: one of its parameters, as rangedock asked for it (the
    /// float as sent: ArduPilot sends integers as their value, PX4 bytewise).
    AutopilotParam {
        system_id: u8,
        name: String,
        value: f32,
    },
    /// A request from a ground station (or any sender) with a target: a command or the
    /// parameter protocol. The controller obeys only those addressed to rangedock itself.
    Gcs {
        system_id: u8,
        target_system: u8,
        target_component: u8,
        request: GcsRequest,
    },
}

/// What a ground station asks of a component, as the controller reasons about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GcsRequest {
    /// COMMAND_LONG: the MAV_CMD number and its first parameter.
    Command { command: u16, param1: f32 },
    /// PARAM_REQUEST_LIST.
    ParamList,
    /// PARAM_REQUEST_READ: by name, or by index when the index is not -1.
    ParamRead { name: String, index: i16 },
    /// PARAM_SET.
    ParamSet { name: String, value: f32 },
}

impl VehicleEvent {
    /// The sender's system id.
    pub fn system_id(&self) -> u8 {
        match self {
            Self::Heartbeat { system_id, .. }
            | Self::Position { system_id, .. }
            | Self::Yaw { system_id, .. }
            | Self::Landed { system_id, .. }
            | Self::Home { system_id, .. }
            | Self::CommandAck { system_id, .. }
            | Self::StatusText { system_id, .. }
            | Self::FormationState { system_id, .. }
            | Self::FormationStateRefused { system_id, .. }
            | Self::AutopilotParam { system_id, .. }
            | Self::Gcs { system_id, .. } => *system_id,
        }
    }
}

/// A command the controller sends to the autopilot (the shell encodes it as COMMAND_LONG).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum VehicleCommand {
    SetMode {
        mode: FlightMode,
        armed: bool,
    },
    Arm,
    /// NAV_TAKEOFF; `param7_m` as the firmware reads it (PX4: AMSL; ArduPilot: above home).
    Takeoff {
        param7_m: f64,
    },
    Land,
    /// SET_MESSAGE_INTERVAL; `rate_hz` 0 stops the stream.
    MessageInterval {
        message_id: u32,
        rate_hz: f64,
    },
    RequestMessage {
        message_id: u32,
    },
}

impl VehicleCommand {
    /// The MAV_CMD number, to match COMMAND_ACK.
    pub fn mav_cmd(self) -> u16 {
        match self {
            VehicleCommand::SetMode { .. } => 176,
            VehicleCommand::Arm => 400,
            VehicleCommand::Takeoff { .. } => 22,
            VehicleCommand::Land => 21,
            VehicleCommand::MessageInterval { .. } => 511,
            VehicleCommand::RequestMessage { .. } => 512,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            VehicleCommand::SetMode { .. } => "DO_SET_MODE",
            VehicleCommand::Arm => "COMPONENT_ARM_DISARM",
            VehicleCommand::Takeoff { .. } => "NAV_TAKEOFF",
            VehicleCommand::Land => "NAV_LAND",
            VehicleCommand::MessageInterval { .. } => "SET_MESSAGE_INTERVAL",
            VehicleCommand::RequestMessage { .. } => "REQUEST_MESSAGE",
        }
    }
}

/// STATUSTEXT severity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Severity {
    Info,
    Notice,
    Warning,
    Error,
}

/// What the shell sends on the MAVLink link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Outgoing {
    /// SET_POSITION_TARGET_LOCAL_NED, velocity and heading only.
    Setpoint {
        target_system: u8,
        time_boot_ms: u32,
        velocity_m_s: [f64; 3],
        yaw_rad: f64,
    },
    Command {
        target_system: u8,
        kind: AutopilotKind,
        command: VehicleCommand,
    },
    StatusText {
        severity: Severity,
        text: String,
    },
    /// This formation agent's state, broadcast to the other vehicles.
    FormationState(FormationState),
    /// COMMAND_ACK to the ground station that sent a command to rangedock.
    CommandAck {
        target_system: u8,
        target_component: u8,
        command: u16,
        result: AckResult,
    },
    /// PARAM_REQUEST_READ of one of the autopilot's parameters, by name.
    AutopilotParamRead {
        target_system: u8,
        name: String,
    },
    /// LANDING_TARGET with `position_valid = 1`: the estimated docking point for the
    /// autopilot's precision landing, in the frame its stack reads.
    LandingTarget(LandingTarget),
    /// PARAM_VALUE of one of rangedock's parameters (always MAV_PARAM_TYPE_REAL32).
    ParamValue {
        name: String,
        value: f32,
        index: u16,
        count: u16,
    },
}

/// A LANDING_TARGET as the controller decided it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandingTarget {
    pub target_system: u8,
    /// The autopilot's clock (µs since its boot), from its last LOCAL_POSITION_NED.
    pub time_usec: u64,
    pub frame: LandingTargetFrame,
    /// x, y, z (m) in `frame`.
    pub position_m: [f64; 3],
    /// ‖x, y, z‖ (m): ArduPilot takes the direction (x, y, z) / distance and this as the range.
    pub distance_m: f64,
}

/// The LANDING_TARGET frames the two stacks read with `position_valid = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LandingTargetFrame {
    /// MAV_FRAME_LOCAL_NED (1): the target's position in the local frame. The only frame PX4's
    /// receiver takes with a valid position (its handle_message_landing_target).
    LocalNed,
    /// MAV_FRAME_LOCAL_FRD (20): the target relative to the vehicle, forward/right along its
    /// heading, down. ArduPilot takes this frame or BODY_FRD, not LOCAL_NED
    /// (AC_PrecLand_MAVLink::handle_msg).
    LocalFrd,
}

/// One formation agent's broadcast, as carried on the wire (`autopilot::formation_wire` encodes
/// and decodes it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FormationState {
    /// Sender agent id (not its MAVLink system id).
    pub agent_id: u32,
    /// When the sender took the step this state comes from, on the sender's clock (s).
    pub time_s: f64,
    /// The sender's position in its own odometry frame (m, NED).
    pub position_m: [f64; 3],
    /// The velocity the sender commanded at that step (m/s, NED).
    pub velocity_m_s: [f64; 3],
    /// The sender's q̂ (m, NED), once it has one.
    pub q_hat_m: Option<[f64; 3]>,
    /// Largest std of that q̂ (m), when the sender's law has one.
    pub q_std_m: Option<f64>,
    /// The sender's mission has ended (its vehicle landed, disarmed, or it aborted): its
    /// out-neighbours end theirs with `on_abort` instead of holding for it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ended: bool,
}
