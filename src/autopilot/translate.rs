//! Pure translation between MAVLink messages and rangedock's vehicle events and commands.
//! No I/O: the link task feeds received messages in and sends what these functions build.

use super::formation_wire::{self, FormationState};
use crate::geometry::Ned;
use crate::vocabulary::vehicle::{
    APM_BRAKE, APM_GUIDED, APM_LAND, APM_RTL, LandingTarget, LandingTargetFrame, PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD, PX4_SUB_LAND, PX4_SUB_LOITER, PX4_SUB_PRECLAND, PX4_SUB_RTL,
};
pub use crate::vocabulary::vehicle::{
    AckResult, AutopilotKind, FlightMode, GcsRequest, LandedState, Outgoing, Severity,
    VehicleCommand, VehicleEvent, mode_name,
};
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LANDING_TARGET_DATA, LandingTargetType,
    MavAutopilot, MavBool, MavCmd, MavComponent, MavFrame, MavLandedState, MavMessage, MavModeFlag,
    MavParamType, MavResult, MavSeverity, MavState, MavType, NAMED_VALUE_FLOAT_DATA,
    PARAM_REQUEST_READ_DATA, PARAM_VALUE_DATA, PositionTargetTypemask,
    SET_POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA, V2_EXTENSION_DATA,
};

/// DO_SET_MODE params 2 and 3 for `mode`, if the service ever requests it.
fn set_mode_params(mode: FlightMode, kind: AutopilotKind) -> Option<(f32, f32)> {
    match (kind, mode) {
        (AutopilotKind::Px4, FlightMode::External) => Some((PX4_MAIN_OFFBOARD as f32, 0.0)),
        (AutopilotKind::Px4, FlightMode::Hold) => {
            Some((PX4_MAIN_AUTO as f32, PX4_SUB_LOITER as f32))
        }
        (AutopilotKind::Px4, FlightMode::Land) => Some((PX4_MAIN_AUTO as f32, PX4_SUB_LAND as f32)),
        (AutopilotKind::Px4, FlightMode::PrecisionLand) => {
            Some((PX4_MAIN_AUTO as f32, PX4_SUB_PRECLAND as f32))
        }
        (AutopilotKind::Px4, FlightMode::ReturnToLaunch) => {
            Some((PX4_MAIN_AUTO as f32, PX4_SUB_RTL as f32))
        }
        (AutopilotKind::ArduPilot, FlightMode::External) => Some((APM_GUIDED as f32, 0.0)),
        (AutopilotKind::ArduPilot, FlightMode::Hold) => Some((APM_BRAKE as f32, 0.0)),
        (AutopilotKind::ArduPilot, FlightMode::Land) => Some((APM_LAND as f32, 0.0)),
        (AutopilotKind::ArduPilot, FlightMode::ReturnToLaunch) => Some((APM_RTL as f32, 0.0)),
        _ => None,
    }
}

/// COMMAND_ACK.result in the vocabulary.
fn ack_result(result: MavResult) -> AckResult {
    match result {
        MavResult::MAV_RESULT_ACCEPTED => AckResult::Accepted,
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => AckResult::TemporarilyRejected,
        MavResult::MAV_RESULT_DENIED => AckResult::Denied,
        MavResult::MAV_RESULT_UNSUPPORTED => AckResult::Unsupported,
        MavResult::MAV_RESULT_FAILED => AckResult::Failed,
        MavResult::MAV_RESULT_IN_PROGRESS => AckResult::InProgress,
        MavResult::MAV_RESULT_CANCELLED => AckResult::Cancelled,
        other => AckResult::Other(other as u8),
    }
}

/// The vocabulary's result as the MAV_RESULT a COMMAND_ACK carries.
fn mav_result(result: AckResult) -> MavResult {
    match result {
        AckResult::Accepted => MavResult::MAV_RESULT_ACCEPTED,
        AckResult::TemporarilyRejected => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        AckResult::Denied => MavResult::MAV_RESULT_DENIED,
        AckResult::Unsupported => MavResult::MAV_RESULT_UNSUPPORTED,
        AckResult::Failed => MavResult::MAV_RESULT_FAILED,
        AckResult::InProgress => MavResult::MAV_RESULT_IN_PROGRESS,
        AckResult::Cancelled => MavResult::MAV_RESULT_CANCELLED,
        AckResult::Other(_) => MavResult::MAV_RESULT_FAILED,
    }
}

/// A MAVLink char array's text, without its padding (empty if it is not UTF-8).
fn chars<const N: usize>(t: &mavlink::types::CharArray<N>) -> String {
    t.to_str().unwrap_or("").trim_end_matches('\0').to_owned()
}

/// A request with a target (a command, the parameter protocol), as the controller reads it.
fn gcs_event(system_id: u8, message: &MavMessage) -> Option<VehicleEvent> {
    let text = chars::<16>;
    let (target_system, target_component, request) = match message {
        MavMessage::COMMAND_LONG(c) => (
            c.target_system,
            c.target_component,
            GcsRequest::Command {
                command: c.command as u16,
                param1: c.param1,
            },
        ),
        MavMessage::PARAM_REQUEST_LIST(r) => {
            (r.target_system, r.target_component, GcsRequest::ParamList)
        }
        MavMessage::PARAM_REQUEST_READ(r) => (
            r.target_system,
            r.target_component,
            GcsRequest::ParamRead {
                name: text(&r.param_id),
                index: r.param_index,
            },
        ),
        MavMessage::PARAM_SET(r) => (
            r.target_system,
            r.target_component,
            GcsRequest::ParamSet {
                name: text(&r.param_id),
                value: r.param_value,
            },
        ),
        _ => return None,
    };
    Some(VehicleEvent::Gcs {
        system_id,
        target_system,
        target_component,
        request,
    })
}

/// What one received message means to the service.
#[derive(Debug, Clone, PartialEq)]
pub enum Translation {
    Event(VehicleEvent),
    /// A message the service does not read, or a heartbeat of a non-autopilot (GCS,
    /// companion, camera): normal traffic on a shared link.
    NotForUs,
    /// A message the service reads whose content it refuses (non-finite values, an autopilot
    /// heartbeat of a stack we do not fly, a system id beyond MAVLink's 8 bits): counted.
    Refused(&'static str),
}

/// Translates one received message; `None` for everything that is not a [`VehicleEvent`].
/// Which component sent it is the mission controller's business (it pins the autopilot's).
pub fn translate(system_id: u32, message: &MavMessage) -> Option<VehicleEvent> {
    match classify(system_id, message) {
        Translation::Event(event) => Some(event),
        Translation::NotForUs | Translation::Refused(_) => None,
    }
}

/// [`translate`], telling ignored traffic from refused content.
pub fn classify(system_id: u32, message: &MavMessage) -> Translation {
    match event_of(system_id, message) {
        Ok(Some(event)) => Translation::Event(event),
        Ok(None) => Translation::NotForUs,
        Err(reason) => Translation::Refused(reason),
    }
}

fn finite(values: &[f32], reason: &'static str) -> Result<(), &'static str> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(reason)
    }
}

/// A HEARTBEAT: an autopilot's, or nothing for a GCS, companion or peripheral (they announce
/// no autopilot); refused for a stack rangedock does not fly.
fn heartbeat_event(
    system_id: u8,
    h: &HEARTBEAT_DATA,
) -> Result<Option<VehicleEvent>, &'static str> {
    let kind = match h.autopilot {
        MavAutopilot::MAV_AUTOPILOT_PX4 => AutopilotKind::Px4,
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => AutopilotKind::ArduPilot,
        MavAutopilot::MAV_AUTOPILOT_INVALID => return Ok(None),
        _ => return Err("heartbeat of an autopilot stack rangedock does not fly"),
    };
    Ok(Some(VehicleEvent::Heartbeat {
        system_id,
        kind,
        armed: h
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        custom_mode: h.custom_mode,
        mode: FlightMode::decode(kind, h.custom_mode),
    }))
}

fn event_of(system_id: u32, message: &MavMessage) -> Result<Option<VehicleEvent>, &'static str> {
    let Ok(system_id) = u8::try_from(system_id) else {
        return Err("system id beyond 255");
    };
    let event = match message {
        MavMessage::HEARTBEAT(h) => return heartbeat_event(system_id, h),
        MavMessage::LOCAL_POSITION_NED(p) => {
            finite(
                &[p.x, p.y, p.z, p.vx, p.vy, p.vz],
                "non-finite local position",
            )?;
            VehicleEvent::Position {
                system_id,
                time_boot_ms: p.time_boot_ms,
                position_m: [f64::from(p.x), f64::from(p.y), f64::from(p.z)],
                velocity_m_s: [f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)],
            }
        }
        MavMessage::ATTITUDE(a) => {
            finite(&[a.yaw], "non-finite yaw")?;
            VehicleEvent::Yaw {
                system_id,
                yaw_rad: f64::from(a.yaw),
            }
        }
        MavMessage::EXTENDED_SYS_STATE(e) => VehicleEvent::Landed {
            system_id,
            state: match e.landed_state {
                MavLandedState::MAV_LANDED_STATE_ON_GROUND => LandedState::OnGround,
                MavLandedState::MAV_LANDED_STATE_IN_AIR => LandedState::InAir,
                MavLandedState::MAV_LANDED_STATE_TAKEOFF => LandedState::Takeoff,
                MavLandedState::MAV_LANDED_STATE_LANDING => LandedState::Landing,
                _ => LandedState::Undefined,
            },
        },
        MavMessage::HOME_POSITION(h) => VehicleEvent::Home {
            system_id,
            altitude_amsl_m: f64::from(h.altitude) / 1000.0,
        },
        // An ack addressed to another component (a ground station's, routed past us) is not an
        // answer to our command; an ack with no target (0) is taken, as before extensions.
        MavMessage::COMMAND_ACK(a)
            if a.target_component != 0
                && a.target_component != crate::vocabulary::vehicle::RANGEDOCK_COMPONENT_ID =>
        {
            return Ok(None);
        }
        MavMessage::COMMAND_ACK(a) => VehicleEvent::CommandAck {
            system_id,
            command: a.command as u16,
            result: ack_result(a.result),
        },
        MavMessage::V2_EXTENSION(x) if x.message_type == formation_wire::MESSAGE_TYPE => {
            match formation_wire::decode(&x.payload) {
                Ok(state) => VehicleEvent::FormationState { system_id, state },
                Err(e) => VehicleEvent::FormationStateRefused {
                    system_id,
                    reason: e.to_string(),
                },
            }
        }
        MavMessage::PARAM_VALUE(p) => VehicleEvent::AutopilotParam {
            system_id,
            name: chars(&p.param_id),
            value: p.param_value,
        },
        MavMessage::STATUSTEXT(t) => VehicleEvent::StatusText {
            system_id,
            text: chars(&t.text),
        },
        other => return Ok(gcs_event(system_id, other)),
    };
    Ok(Some(event))
}

/// Velocity + absolute yaw, everything else ignored: 455 + 2048 = 2503 (what MAVSDK
/// `set_velocity_ned` sends; ArduPilot's group semantics read it the same way).
pub fn velocity_yaw_mask() -> PositionTargetTypemask {
    PositionTargetTypemask::from_bits_truncate(2503)
}

/// SET_POSITION_TARGET_LOCAL_NED carrying a velocity (m/s, LOCAL_NED) and a heading (rad).
pub fn velocity_setpoint(
    target_system: u8,
    time_boot_ms: u32,
    velocity_m_s: &Ned,
    yaw_rad: f64,
) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms,
        target_system,
        target_component: MavComponent::MAV_COMP_ID_AUTOPILOT1 as u8,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: velocity_yaw_mask(),
        x: 0.0,
        y: 0.0,
        z: 0.0,
        vx: velocity_m_s.x as f32,
        vy: velocity_m_s.y as f32,
        vz: velocity_m_s.z as f32,
        afx: 0.0,
        afy: 0.0,
        afz: 0.0,
        yaw: yaw_rad as f32,
        yaw_rate: 0.0,
    })
}

/// COMMAND_LONG addressed to the autopilot component (PX4 refuses other targets).
pub fn command(target_system: u8, command: MavCmd, params: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system,
        target_component: MavComponent::MAV_COMP_ID_AUTOPILOT1 as u8,
        command,
        confirmation: 0,
        param1: params[0],
        param2: params[1],
        param3: params[2],
        param4: params[3],
        param5: params[4],
        param6: params[5],
        param7: params[6],
    })
}

/// The value for COMMAND_LONG parameters a command does not use: NaN for PX4, 0 for ArduPilot
/// (as MAVSDK sends them to each).
fn unused_param(kind: AutopilotKind) -> f32 {
    match kind {
        AutopilotKind::Px4 => f32::NAN,
        AutopilotKind::ArduPilot => 0.0,
    }
}

/// DO_SET_MODE (176) for `mode`; `None` if the mode cannot be requested.
pub fn set_mode(
    kind: AutopilotKind,
    target_system: u8,
    mode: FlightMode,
    armed: bool,
) -> Option<MavMessage> {
    let (main, sub) = set_mode_params(mode, kind)?;
    let base = if armed { 129.0 } else { 1.0 };
    let unused = unused_param(kind);
    Some(command(
        target_system,
        MavCmd::MAV_CMD_DO_SET_MODE,
        [base, main, sub, unused, unused, unused, unused],
    ))
}

/// ARM/DISARM (400).
pub fn arm(target_system: u8, arm: bool) -> MavMessage {
    command(
        target_system,
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [if arm { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// NAV_TAKEOFF (22) with `param7_m` as the firmware reads it: metres AMSL on PX4, metres
/// above home on ArduPilot (the caller decides which; see the mission controller).
pub fn takeoff(kind: AutopilotKind, target_system: u8, param7_m: f64) -> MavMessage {
    let unused = unused_param(kind);
    command(
        target_system,
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, unused, unused, unused, param7_m as f32],
    )
}

/// REQUEST_MESSAGE (512): ask for one message now (HOME_POSITION before a PX4 take-off).
pub fn request_message(target_system: u8, message_id: u32) -> MavMessage {
    command(
        target_system,
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [message_id as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )
}

/// NAV_LAND (21) at the current position.
pub fn land(kind: AutopilotKind, target_system: u8) -> MavMessage {
    let unused = unused_param(kind);
    command(
        target_system,
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, unused, unused, unused, unused],
    )
}

/// SET_MESSAGE_INTERVAL (511) for message `id` at `rate_hz`.
pub fn message_interval(target_system: u8, message_id: u32, rate_hz: f64) -> MavMessage {
    command(
        target_system,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [
            message_id as f32,
            // −1 stops the stream (MAVLink common, MAV_CMD_SET_MESSAGE_INTERVAL param2).
            if rate_hz > 0.0 {
                (1e6 / rate_hz) as f32
            } else {
                -1.0
            },
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    )
}

/// A formation state broadcast to every system and component (`V2_EXTENSION`, see
/// [`formation_wire`]).
pub fn formation_state(state: &FormationState) -> MavMessage {
    MavMessage::V2_EXTENSION(V2_EXTENSION_DATA {
        message_type: formation_wire::MESSAGE_TYPE,
        target_network: 0,
        target_system: 0,
        target_component: 0,
        payload: formation_wire::encode(state),
    })
}

/// Encodes what the mission controller decided to send; `None` for a mode that cannot be
/// requested.
pub fn encode(outgoing: &Outgoing) -> Option<MavMessage> {
    Some(match *outgoing {
        Outgoing::Setpoint {
            target_system,
            time_boot_ms,
            velocity_m_s: [n, e, d],
            yaw_rad,
        } => velocity_setpoint(target_system, time_boot_ms, &Ned::new(n, e, d), yaw_rad),
        Outgoing::Command {
            target_system,
            kind,
            command,
        } => match command {
            // `None` for a mode without DO_SET_MODE numbers (take-off, "other"): nothing is sent.
            VehicleCommand::SetMode { mode, armed } => {
                return set_mode(kind, target_system, mode, armed);
            }
            VehicleCommand::Arm => arm(target_system, true),
            VehicleCommand::Takeoff { param7_m } => takeoff(kind, target_system, param7_m),
            VehicleCommand::Land => land(kind, target_system),
            VehicleCommand::MessageInterval {
                message_id,
                rate_hz,
            } => message_interval(target_system, message_id, rate_hz),
            VehicleCommand::RequestMessage { message_id } => {
                request_message(target_system, message_id)
            }
        },
        Outgoing::StatusText { severity, ref text } => status_text(
            match severity {
                Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
                Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
                Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
                Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
            },
            text,
        ),
        Outgoing::FormationState(ref state) => formation_state(state),
        Outgoing::CommandAck {
            target_system,
            target_component,
            command,
            result,
        } => MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: num_traits::FromPrimitive::from_u16(command)?,
            result: mav_result(result),
            progress: 0,
            result_param2: 0,
            target_system,
            target_component,
        }),
        Outgoing::AutopilotParamRead {
            target_system,
            ref name,
        } => MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system,
            target_component: MavComponent::MAV_COMP_ID_AUTOPILOT1 as u8,
            param_id: name.as_str().into(),
        }),
        Outgoing::LandingTarget(ref target) => landing_target(target),
        Outgoing::ParamValue {
            ref name,
            value,
            index,
            count,
        } => MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: count,
            param_index: index,
            param_id: name.as_str().into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }),
    })
}

/// LANDING_TARGET with a valid position: a radio beacon, no angles or size.
fn landing_target(t: &LandingTarget) -> MavMessage {
    let [x, y, z] = t.position_m;
    MavMessage::LANDING_TARGET(LANDING_TARGET_DATA {
        time_usec: t.time_usec,
        angle_x: 0.0,
        angle_y: 0.0,
        distance: t.distance_m as f32,
        size_x: 0.0,
        size_y: 0.0,
        target_num: 0,
        frame: match t.frame {
            LandingTargetFrame::LocalNed => MavFrame::MAV_FRAME_LOCAL_NED,
            LandingTargetFrame::LocalFrd => MavFrame::MAV_FRAME_LOCAL_FRD,
        },
        x: x as f32,
        y: y as f32,
        z: z as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        mavtype: LandingTargetType::LANDING_TARGET_TYPE_RADIO_BEACON,
        position_valid: MavBool::MAV_BOOL_TRUE,
    })
}

/// NAMED_VALUE_FLOAT for the ground station's live plots (names clipped to the field's ten
/// bytes).
pub fn named_value(time_boot_ms: u32, name: &str, value: f32) -> MavMessage {
    let clipped: String = name.chars().take(10).collect();
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms,
        value,
        name: clipped.as_str().into(),
    })
}

/// The companion's own HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, autopilot INVALID).
pub fn companion_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// STATUSTEXT for the ground station (truncated to the 50-byte field).
pub fn status_text(severity: MavSeverity, text: &str) -> MavMessage {
    let mut clipped = String::new();
    for c in text.chars() {
        if clipped.len() + c.len_utf8() > 50 {
            break;
        }
        clipped.push(c);
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: clipped.as_str().into(),
        id: 0,
        chunk_seq: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_documented_custom_modes() {
        use AutopilotKind::{ArduPilot, Px4};
        let documented = [
            (Px4, 393_216, FlightMode::External),
            (Px4, 50_593_792, FlightMode::Hold),
            (Px4, 100_925_440, FlightMode::Land),
            (Px4, 33_816_576, FlightMode::Takeoff),
            (Px4, 196_608, FlightMode::Other(196_608)),
            (ArduPilot, 4, FlightMode::External),
            (ArduPilot, 17, FlightMode::Hold),
            (ArduPilot, 9, FlightMode::Land),
        ];
        for (kind, custom_mode, mode) in documented {
            assert_eq!(
                FlightMode::decode(kind, custom_mode),
                mode,
                "{kind:?} {custom_mode}"
            );
        }
    }

    /// The COMMAND_LONG that switches system 1 to `mode`.
    fn set_mode_command(kind: AutopilotKind, mode: FlightMode, armed: bool) -> COMMAND_LONG_DATA {
        let Some(MavMessage::COMMAND_LONG(c)) = set_mode(kind, 1, mode, armed) else {
            panic!("no command");
        };
        c
    }

    #[test]
    fn set_mode_uses_the_documented_parameters() {
        let c = set_mode_command(AutopilotKind::Px4, FlightMode::External, true);
        assert_eq!(c.command, MavCmd::MAV_CMD_DO_SET_MODE);
        assert_eq!((c.param1, c.param2, c.param3), (129.0, 6.0, 0.0));
        assert_eq!(c.target_component, 1);
        let c = set_mode_command(AutopilotKind::ArduPilot, FlightMode::External, false);
        assert_eq!((c.param1, c.param2, c.param4), (1.0, 4.0, 0.0));
    }

    #[test]
    fn hold_on_ardupilot_is_brake_not_the_stick_flown_loiter() {
        let c = set_mode_command(AutopilotKind::ArduPilot, FlightMode::Hold, true);
        assert_eq!(c.param2, 17.0, "BRAKE");
        // LOITER descends with the throttle stick low: it does not confirm a hold.
        assert_eq!(
            FlightMode::decode(AutopilotKind::ArduPilot, 5),
            FlightMode::Other(5)
        );
    }

    #[test]
    fn velocity_setpoint_is_velocity_only_with_yaw() {
        let MavMessage::SET_POSITION_TARGET_LOCAL_NED(s) =
            velocity_setpoint(1, 10, &Ned::new(0.5, -0.25, 0.1), 1.0)
        else {
            panic!("wrong message");
        };
        assert_eq!(s.type_mask.bits(), 2503);
        assert_eq!(s.coordinate_frame, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!((s.vx, s.vy, s.vz, s.yaw), (0.5, -0.25, 0.1, 1.0));
    }

    fn px4_heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 393_216,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn accepts_the_autopilot_components_heartbeat() {
        assert_eq!(
            translate(1, &px4_heartbeat()),
            Some(VehicleEvent::Heartbeat {
                system_id: 1,
                kind: AutopilotKind::Px4,
                armed: true,
                custom_mode: 393_216,
                mode: FlightMode::External,
            })
        );
    }

    #[test]
    fn refuses_absurd_content_of_messages_it_reads() {
        let mut generic = px4_heartbeat();
        if let MavMessage::HEARTBEAT(h) = &mut generic {
            h.autopilot = MavAutopilot::MAV_AUTOPILOT_GENERIC;
        }
        assert!(matches!(classify(1, &generic), Translation::Refused(_)));
        let nan =
            MavMessage::LOCAL_POSITION_NED(mavlink::dialects::common::LOCAL_POSITION_NED_DATA {
                x: f32::NAN,
                ..Default::default()
            });
        assert!(matches!(classify(1, &nan), Translation::Refused(_)));
        assert!(matches!(
            classify(256, &px4_heartbeat()),
            Translation::Refused(_)
        ));
        assert_eq!(classify(1, &companion_heartbeat()), Translation::NotForUs);
    }

    #[test]
    fn ignores_heartbeats_of_non_autopilots() {
        assert_eq!(translate(1, &companion_heartbeat()), None);
    }

    #[test]
    fn names_the_documented_modes() {
        assert_eq!(mode_name(AutopilotKind::ArduPilot, 4), "GUIDED");
        assert_eq!(mode_name(AutopilotKind::ArduPilot, 0), "STABILIZE");
        assert_eq!(mode_name(AutopilotKind::ArduPilot, 17), "BRAKE");
        assert_eq!(mode_name(AutopilotKind::ArduPilot, 8), "Copter mode 8");
        assert_eq!(mode_name(AutopilotKind::Px4, 393_216), "OFFBOARD");
        assert_eq!(mode_name(AutopilotKind::Px4, 50_593_792), "AUTO.LOITER");
        assert_eq!(mode_name(AutopilotKind::Px4, 33_816_576), "AUTO.TAKEOFF");
        assert_eq!(mode_name(AutopilotKind::Px4, 196_608), "POSCTL");
    }

    #[test]
    fn decodes_home_altitude_and_acks() {
        let home = MavMessage::HOME_POSITION(mavlink::dialects::common::HOME_POSITION_DATA {
            altitude: 488_250,
            ..Default::default()
        });
        assert_eq!(
            translate(1, &home),
            Some(VehicleEvent::Home {
                system_id: 1,
                altitude_amsl_m: 488.25
            })
        );
        let ack = MavMessage::COMMAND_ACK(mavlink::dialects::common::COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            result: MavResult::MAV_RESULT_DENIED,
            ..Default::default()
        });
        assert_eq!(
            translate(1, &ack),
            Some(VehicleEvent::CommandAck {
                system_id: 1,
                command: 22,
                result: AckResult::Denied
            })
        );
    }

    #[test]
    fn acks_routed_to_a_ground_station_are_not_ours_and_its_requests_are_read() {
        let ack_to = |component| {
            MavMessage::COMMAND_ACK(mavlink::dialects::common::COMMAND_ACK_DATA {
                command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
                target_system: 255,
                target_component: component,
                ..Default::default()
            })
        };
        assert_eq!(translate(1, &ack_to(190)), None);
        assert!(matches!(
            translate(1, &ack_to(191)),
            Some(VehicleEvent::CommandAck { command: 512, .. })
        ));
        let set = MavMessage::PARAM_SET(mavlink::dialects::common::PARAM_SET_DATA {
            param_value: 0.5,
            target_system: 1,
            target_component: 191,
            param_id: "RD_SPEED_MAX".into(),
            ..Default::default()
        });
        assert_eq!(
            translate(255, &set),
            Some(VehicleEvent::Gcs {
                system_id: 255,
                target_system: 1,
                target_component: 191,
                request: GcsRequest::ParamSet {
                    name: "RD_SPEED_MAX".into(),
                    value: 0.5
                }
            })
        );
    }

    #[test]
    fn status_text_is_clipped_to_fifty_bytes() {
        let MavMessage::STATUSTEXT(t) =
            status_text(MavSeverity::MAV_SEVERITY_INFO, &"x".repeat(80))
        else {
            panic!("wrong message");
        };
        assert_eq!(t.text.to_str().unwrap_or("").len(), 50);
    }

    fn formation_sample() -> FormationState {
        FormationState {
            agent_id: 2,
            time_s: 31.4,
            position_m: [3.0, -1.5, 0.0],
            velocity_m_s: [0.5, 0.0, 0.0],
            q_hat_m: None,
            q_std_m: None,
            ended: false,
        }
    }

    #[test]
    fn formation_state_survives_mavlink2_framing_with_trimmed_zeros() {
        // WHEN the state is framed as MAVLink 2 (which trims the payload's trailing zeros) and
        // parsed back from the bytes
        let message = formation_state(&formation_sample());
        let header = mavlink::MavHeader {
            system_id: 2,
            component_id: 191,
            sequence: 9,
        };
        let mut bytes = Vec::new();
        mavlink::write_v2_msg(&mut bytes, header, &message).unwrap();
        assert!(bytes.len() < 12 + 5 + 249, "trailing zeros are trimmed");
        let mut reader = mavlink::MavlinkReader::new(bytes.as_slice());
        let (h, parsed) = reader.read_any_message::<MavMessage>().unwrap();
        // THEN it is the same state, from the sender's system id
        assert_eq!(
            translate(h.system_id, &parsed),
            Some(VehicleEvent::FormationState {
                system_id: 2,
                state: formation_sample()
            })
        );
    }

    #[test]
    fn a_malformed_formation_payload_is_reported_not_dropped_silently() {
        let MavMessage::V2_EXTENSION(mut x) = formation_state(&formation_sample()) else {
            panic!("wrong message");
        };
        x.payload[0] = 9;
        assert_eq!(
            translate(2, &MavMessage::V2_EXTENSION(x)),
            Some(VehicleEvent::FormationStateRefused {
                system_id: 2,
                reason: "unknown layout version 9 (this build reads version 1)".to_owned()
            })
        );
    }

    #[test]
    fn other_v2_extension_types_are_ignored() {
        let MavMessage::V2_EXTENSION(mut x) = formation_state(&formation_sample()) else {
            panic!("wrong message");
        };
        x.message_type = 1;
        assert_eq!(translate(2, &MavMessage::V2_EXTENSION(x)), None);
    }
}
