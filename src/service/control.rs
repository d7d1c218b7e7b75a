//! The mission controller: every decision `rangedock run` makes, pure and step-driven.
//!
//! [`MissionControl::tick`] takes what happened since the last control period (the time, the
//! latest range, the vehicle's messages in arrival order, operator signals, the shell's
//! counters) and returns what to do: MAVLink setpoints and commands, log lines, the step record
//! and whether the mission ended. No clock, no I/O, no runtime: the async shell
//! ([`super::shell`]) moves bytes, this decides. The same controller runs in the service and in
//! `rangedock replay`, which feeds it the recorded inputs and checks every output bit for bit.
//!
//! Phases: wait for vehicle → wait for ranges → ready → [engage = "auto": engaging] → docking
//! ⇄ paused → docked → finishing → exit. The safety gate ([`crate::safety`]) runs every period
//! while docking.
//!
//! Two laws fly inside the same phases, failsafes and engage sequences: the docking law
//! ([`crate::docking`], [`MissionControl::new`]) and one formation agent
//! ([`super::formation_law`], [`MissionControl::formation`]). A formation agent also
//! broadcasts its state every step it flies, takes the in-neighbours' states from the vehicle
//! events, and does not end the mission when it is in formation: it keeps station (the
//! other agents need its broadcasts) until it is stopped; "docked" then means "in formation".

use serde::{Deserialize, Serialize};

use super::formation_law::{FormationLaw, PeerRange, wire_state};
use super::streams::StreamPlan;
use crate::autopilot::formation_wire::FormationState;
use crate::autopilot::translate::{
    AckResult, AutopilotKind, FlightMode, LandedState, VehicleEvent, mode_name,
};
use crate::docking::{Docking, StepInput, StepOutput};
use crate::formation::HoldReason;
use crate::formation::mission::FormationMission;
use crate::geometry::{Dimension, Ned};
use crate::mission::{AutopilotChoice, EndAction, Engage, Mission, ServiceSettings, SystemId};
use crate::safety::{self, Failsafe, GateInputs, GateLimits, Verdict};

/// MAVLink message ids the controller asks for.
const LOCAL_POSITION_NED_ID: u32 = 32;
const ATTITUDE_ID: u32 = 30;
const HOME_POSITION_ID: u32 = 242;
const EXTENDED_SYS_STATE_ID: u32 = 245;
/// MAV_CMD_SET_MESSAGE_INTERVAL, as its COMMAND_ACK names it.
const SET_MESSAGE_INTERVAL_CMD: u16 = 511;
/// EXTENDED_SYS_STATE (the landing detector) is asked for at this rate when it is missing …
const LANDED_STATE_RATE_HZ: f64 = 2.0;
/// … at most this many times; an autopilot that never sends it is judged by altitude alone.
const LANDED_STATE_REQUESTS_MAX: u32 = 5;
/// A landed state older than this counts as missing (s).
const LANDED_STATE_STALE_S: f64 = 3.0;
/// Climbing or sinking faster than this (m/s) is not yet "airborne and settled": a velocity
/// target sent to ArduCopter during its take-off climb replaces the take-off.
const SETTLED_VERTICAL_SPEED_M_S: f64 = 0.3;
/// engage = "auto": NAV_TAKEOFF is sent at most this many times before the engage aborts.
const TAKEOFF_ATTEMPTS_MAX: u32 = 3;

/// Stream requests are repeated this often while the position is not arriving (s).
const STREAM_REQUEST_EVERY_S: f64 = 2.0;
/// A COMMAND_ACK is expected within this long of the first send (s); doubled per retry up to
/// [`ACK_TIMEOUT_MAX_S`]. Autopilots ack in milliseconds; a lossy radio may drop either way.
const ACK_TIMEOUT_S: f64 = 1.0;
const ACK_TIMEOUT_MAX_S: f64 = 4.0;
/// After an ACCEPTED ack, the vehicle's telemetry must show the change within this long (s),
/// or the command is sent again.
const CONFIRM_TIMEOUT_S: f64 = 3.0;
/// … except NAV_TAKEOFF, whose effect shows only once the autopilot's own take-off detection
/// has run: ArduCopter stays landed while its motors spool up (`MOT_SPOOL_TIME`, 0.5 s) and
/// its throttle slews up (`TKOFF_SLEW_TIME`, 2 s; ArduCopter/takeoff.cpp `_AutoTakeoff::run`),
/// and reported landed_state TAKEOFF exactly 3.0 s after its ACK in six of six field take-offs;
/// PX4 spools up for `COM_SPOOLUP_TIME` (1 s) and ramps the take-off over `MPC_TKO_RAMP_T`
/// (3 s; mc_pos_control Takeoff.cpp). 10 s is 2.5x the longer of the two; while the vehicle
/// shows progress (the take-off landed state, a climb) nothing is re-sent at all.
const TAKEOFF_CONFIRM_TIMEOUT_S: f64 = 10.0;
/// IN_PROGRESS: wait this long for the final ack before sending again (s).
const IN_PROGRESS_TIMEOUT_S: f64 = 10.0;
/// A refused command is retried after this back-off (s), doubled per attempt up to the max.
const REFUSED_BACKOFF_S: f64 = 1.0;
const REFUSED_BACKOFF_MAX_S: f64 = 8.0;
/// ArduPilot accepts NAV_TAKEOFF only from the ground: below this altitude (m) it is "on the
/// ground" for the engage sequence.
const ON_GROUND_ALTITUDE_M: f64 = 0.3;
/// Airborne for engaging when above this fraction of the take-off altitude.
const AIRBORNE_FRACTION: f64 = 0.8;
/// The end action must be confirmed by telemetry within this long (s).
const FINISH_TIMEOUT_S: f64 = 10.0;
/// Counters are logged this often when they changed (s), and at exit.
const COUNTERS_LOG_EVERY_S: f64 = 30.0;
/// 2-D altitude hold: proportional gain (1/s) and its share of the speed bound U.
const ALTITUDE_HOLD_GAIN: f64 = 1.0;
const ALTITUDE_HOLD_SHARE_OF_U: f64 = 0.5;
/// Docked hold: proportional gain (1/s) towards the estimated docking point, the altitude
/// hold's; the setpoint is saturated to U like every other.
const POSITION_HOLD_GAIN: f64 = ALTITUDE_HOLD_GAIN;

/// How the service ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExitReason {
    /// SIGTERM/SIGINT.
    Shutdown,
    /// Docked and finished with `on_docked`.
    Finished,
    /// Aborted with `on_abort`; the reason's name.
    Aborted(String),
}

/// The mission phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    WaitVehicle,
    WaitRanges,
    Ready,
    Engaging,
    Docking,
    Paused,
    Docked,
    Finishing,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::WaitVehicle => "wait_vehicle",
            Phase::WaitRanges => "wait_ranges",
            Phase::Ready => "ready",
            Phase::Engaging => "engaging",
            Phase::Docking => "docking",
            Phase::Paused => "paused",
            Phase::Docked => "docked",
            Phase::Finishing => "finishing",
        }
    }
}

/// The latest range, on the shell's clock (seconds since the service started).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RangeReading {
    pub range_m: f64,
    pub rx_s: f64,
}

/// A vehicle event with its arrival time (s since the service started).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimedEvent {
    pub at_s: f64,
    /// The sending component (logs written before it was recorded: the autopilot's, 1).
    #[serde(default = "autopilot_component")]
    pub component_id: u8,
    pub event: VehicleEvent,
}

fn autopilot_component() -> u8 {
    1
}

/// The shell's counters, reported to the operator and recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counters {
    /// MAVLink frames received and decoded.
    pub link_rx: u64,
    /// MAVLink frames that failed to parse (bad CRC, unknown id, truncated).
    pub link_parse_errors: u64,
    /// Outgoing MAVLink messages dropped because the link's queue was full.
    pub link_tx_dropped: u64,
    /// MAVLink frames dropped by message signing (unsigned, bad signature, replayed); always 0
    /// with signing off, and then left out of the record.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub link_signature_rejected: u64,
    /// UWB frames decoded.
    pub uwb_frames: u64,
    /// UWB bytes or frames rejected (checksum, length, syntax, overflow, limits).
    pub uwb_errors: u64,
    /// UWB samples dropped because the consumer lagged.
    pub uwb_dropped: u64,
    /// UWB port disconnects.
    pub uwb_disconnects: u64,
    /// Step-log and tlog records lost: the writer lagged, or the disk refused them.
    pub records_dropped: u64,
    /// MAVLink messages of a kind the service reads whose content it refused (NaN positions,
    /// an autopilot stack it does not fly), and datagrams a `udpin` link dropped before it had
    /// heard its autopilot.
    #[serde(default)]
    pub link_refused: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// One control period's inputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickInput {
    /// Seconds since the service started.
    pub t_s: f64,
    /// The latest range sample (the same sample may come again: then it is not new).
    pub range: Option<RangeReading>,
    /// Vehicle events since the last period, in arrival order.
    pub events: Vec<TimedEvent>,
    /// SIGTERM/SIGINT arrived.
    pub shutdown: bool,
    pub counters: Counters,
    /// Formation missions: the tag's latest range to every peer it reports (docking missions
    /// use `range`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub peer_ranges: Vec<PeerRange>,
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
}

/// A line for the operator's log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine {
    pub level: Severity,
    pub text: String,
}

/// One line of the step log: the period's inputs, what the controller decided, and the core's
/// internals for analysis.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    /// Seconds since the service started.
    pub t_s: f64,
    /// Core step index k, when the core was stepped this period.
    pub k: Option<u64>,
    /// Range fed to the core (m, after removing the vertical separation in 2-D).
    pub d_m: Option<f64>,
    /// Whether that range was a new sample.
    pub range_is_new: Option<bool>,
    /// Local position estimate (m, NED).
    pub p_m: Option<[f64; 3]>,
    /// φ fed to the core (m, NED).
    pub phi_m: Option<[f64; 3]>,
    /// q̂ (m).
    pub q_hat_m: Option<[f64; 3]>,
    /// The core's ū (m/s).
    pub u_bar_m_s: Option<[f64; 3]>,
    /// The velocity setpoint sent this period (m/s), if any.
    pub sent_m_s: Option<[f64; 3]>,
    pub xi_m: Option<f64>,
    /// The estimator's own largest std of its landmark estimate (m), when it reports one
    /// (`robust` and `survey`); absent from logs written before it was recorded.
    #[serde(default)]
    pub landmark_std_m: Option<f64>,
    /// The robust estimator's online range bias (m) and its std, when it estimates one
    /// (`estimator.range_bias_std_m` > 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_bias_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_bias_std_m: Option<f64>,
    pub phase: String,
    pub failsafe: Option<String>,
    /// Everything the controller consumed this period (replay feeds it again).
    #[serde(default)]
    pub input: Option<TickInput>,
    /// Everything it sent this period (replay checks it bit for bit).
    #[serde(default)]
    pub sent: Vec<Outgoing>,
}

/// One period's decisions.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput {
    pub sends: Vec<Outgoing>,
    pub logs: Vec<LogLine>,
    pub record: StepRecord,
    pub exit: Option<ExitReason>,
}

/// What the controller knows about the vehicle.
#[derive(Debug, Clone, Default)]
struct Vehicle {
    system_id: Option<u8>,
    kind: Option<AutopilotKind>,
    armed: bool,
    mode: Option<FlightMode>,
    custom_mode: u32,
    heartbeat_at_s: Option<f64>,
    position_m: Option<Ned>,
    position_at_s: Option<f64>,
    time_boot_ms: u32,
    yaw_rad: Option<f64>,
    home_amsl_m: Option<f64>,
    /// Down velocity (m/s) from LOCAL_POSITION_NED.
    down_speed_m_s: f64,
    landed: Option<LandedState>,
    landed_at_s: Option<f64>,
}

impl Vehicle {
    fn is_engaged(&self) -> bool {
        self.armed && self.mode == Some(FlightMode::External)
    }

    fn altitude_m(&self) -> f64 {
        self.position_m.map_or(0.0, |p| -p.z)
    }

    /// The autopilot's landing detector, when it reports one recently.
    fn landed_state(&self, now: f64) -> Option<LandedState> {
        self.landed
            .filter(|_| {
                self.landed_at_s
                    .is_some_and(|t| now - t < LANDED_STATE_STALE_S)
            })
            .filter(|s| *s != LandedState::Undefined)
    }

    fn mode_name(&self) -> String {
        match self.kind {
            Some(kind) => mode_name(kind, self.custom_mode),
            None => "unknown".to_owned(),
        }
    }
}

/// A command in flight: sent, waiting for its COMMAND_ACK, then for telemetry to show it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    command: VehicleCommand,
    sent_at_s: f64,
    attempts: u32,
    ack: Option<(AckResult, f64)>,
}

/// Sends one command at a time, waits on its ACK with retry and back-off, and re-sends an
/// accepted command whose effect the telemetry does not show.
#[derive(Debug, Clone, Default)]
struct CommandTracker {
    pending: Option<Pending>,
}

fn doubled(base: f64, attempts: u32, max: f64) -> f64 {
    (base * f64::from(1u32 << attempts.saturating_sub(1).min(8))).min(max)
}

impl CommandTracker {
    /// Wants `command` to take effect (the caller checks the telemetry and stops calling once it
    /// shows). Returns the command when it is to be sent now, with a log line when it is a
    /// retry.
    fn drive(
        &mut self,
        now_s: f64,
        command: VehicleCommand,
    ) -> Option<(VehicleCommand, Option<LogLine>)> {
        let Some(p) = self.pending.filter(|p| p.command == command) else {
            self.pending = Some(Pending {
                command,
                sent_at_s: now_s,
                attempts: 1,
                ack: None,
            });
            return Some((command, None));
        };
        let retry_why = match p.ack {
            None => (now_s - p.sent_at_s >= doubled(ACK_TIMEOUT_S, p.attempts, ACK_TIMEOUT_MAX_S))
                .then(|| format!("no COMMAND_ACK after {:.1} s", now_s - p.sent_at_s)),
            Some((AckResult::Accepted, at)) => {
                let confirm_s = match command {
                    VehicleCommand::Takeoff { .. } => TAKEOFF_CONFIRM_TIMEOUT_S,
                    _ => CONFIRM_TIMEOUT_S,
                };
                (now_s - at >= confirm_s).then(|| {
                    format!(
                        "accepted, but the vehicle's telemetry does not show it after {confirm_s} s"
                    )
                })
            }
            Some((AckResult::InProgress, at)) => (now_s - at >= IN_PROGRESS_TIMEOUT_S)
                .then(|| format!("still in progress after {IN_PROGRESS_TIMEOUT_S} s")),
            Some((refused, at)) => (now_s - at
                >= doubled(REFUSED_BACKOFF_S, p.attempts, REFUSED_BACKOFF_MAX_S))
            .then(|| format!("refused ({})", refused.name())),
        }?;
        let attempts = p.attempts.saturating_add(1);
        self.pending = Some(Pending {
            command,
            sent_at_s: now_s,
            attempts,
            ack: None,
        });
        Some((
            command,
            Some(LogLine {
                level: Severity::Warning,
                text: format!(
                    "{}: {retry_why}; sending again (attempt {attempts})",
                    command.name()
                ),
            }),
        ))
    }

    /// Takes a COMMAND_ACK; returns a log line for the operator.
    fn on_ack(&mut self, at_s: f64, command_id: u16, result: AckResult) -> Option<LogLine> {
        match &mut self.pending {
            Some(p) if p.command.mav_cmd() == command_id => {
                p.ack = Some((result, at_s));
                Some(match result {
                    AckResult::Accepted => LogLine {
                        level: Severity::Info,
                        text: format!("{} accepted", p.command.name()),
                    },
                    AckResult::InProgress => LogLine {
                        level: Severity::Info,
                        text: format!("{} in progress", p.command.name()),
                    },
                    refused => LogLine {
                        level: Severity::Warning,
                        text: format!(
                            "{} refused by the vehicle: {} (attempt {})",
                            p.command.name(),
                            refused.name(),
                            p.attempts
                        ),
                    },
                })
            }
            _ if result != AckResult::Accepted => Some(LogLine {
                level: Severity::Warning,
                text: format!(
                    "command {command_id} refused by the vehicle: {}",
                    result.name()
                ),
            }),
            _ => None,
        }
    }

    /// Whether [`Self::drive`] would send `command` now (without changing anything).
    fn would_send(&self, now_s: f64, command: VehicleCommand) -> bool {
        self.clone().drive(now_s, command).is_some()
    }

    fn clear(&mut self) {
        self.pending = None;
    }
}

/// The 2-D law needs the horizontal range: remove the vertical separation to the anchor. When
/// the vehicle is about as high above the anchor as the range itself, the horizontal part is
/// ill-determined (an altitude error of δ shifts it by δ·Δz/d_h); it is clamped at 0.
pub fn horizontal_range(range_m: f64, vertical_separation_m: f64) -> f64 {
    (range_m * range_m - vertical_separation_m * vertical_separation_m)
        .max(0.0)
        .sqrt()
}

/// Saturate to the speed bound U (11), so no setpoint ever exceeds it.
pub fn clamp_speed(v: Ned, max_speed_m_s: f64) -> Ned {
    let norm = v.norm();
    if norm > max_speed_m_s {
        v * (max_speed_m_s / norm)
    } else {
        v
    }
}

fn ned(a: [f64; 3]) -> Ned {
    Ned::new(a[0], a[1], a[2])
}

fn array(v: &Ned) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The autopilot mode an end action hands the vehicle to.
fn end_mode(action: EndAction) -> FlightMode {
    match action {
        EndAction::Hold => FlightMode::Hold,
        EndAction::Land => FlightMode::Land,
        EndAction::ReturnToLaunch => FlightMode::ReturnToLaunch,
    }
}

/// The per-period output being assembled.
struct Out {
    sends: Vec<Outgoing>,
    logs: Vec<LogLine>,
    record: StepRecord,
    exit: Option<ExitReason>,
}

impl Out {
    fn log(&mut self, level: Severity, text: impl Into<String>) {
        self.logs.push(LogLine {
            level,
            text: text.into(),
        });
    }

    /// A log line that also goes to the ground station as STATUSTEXT.
    fn announce(&mut self, level: Severity, text: String) {
        self.sends.push(Outgoing::StatusText {
            severity: level,
            text: format!("rangedock: {text}"),
        });
        self.log(level, text);
    }
}

/// Which law the controller flies.
// One per controller, built once and never moved in the loop: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
enum Law {
    Docking(Docking),
    Formation(Agent),
}

/// A formation agent and what the controller keeps for it.
struct Agent {
    law: FormationLaw,
    peer_ranges: Vec<PeerRange>,
    last_hold: Option<HoldReason>,
    refused_states: u64,
    /// States from senders that are not in-neighbours, as the core counted them.
    ignored_states: u64,
}

/// The service's decisions: phases, failsafes, engage sequences, setpoint shaping.
pub struct MissionControl {
    settings: ServiceSettings,
    dimension: Dimension,
    max_speed_m_s: f64,
    law: Law,
    phase: Phase,
    vehicle: Vehicle,
    last_range_rx_s: Option<f64>,
    last_step_position: Option<Ned>,
    engage_point: Option<Ned>,
    engaged_at_s: Option<f64>,
    engage_started_s: Option<f64>,
    hold_yaw_rad: f64,
    docked_since_s: Option<f64>,
    /// When the docking law docked (`on_docked = "hold"` holds from then on).
    docked_at_s: Option<f64>,
    /// The docking point as the law last estimated it (m, local NED).
    docked_target_m: Option<Ned>,
    last_stream_request_s: Option<f64>,
    stream_plan: StreamPlan,
    finishing_since_s: Option<f64>,
    end_reason: Option<ExitReason>,
    last_failsafe: Option<Failsafe>,
    commands: CommandTracker,
    last_counters: Counters,
    last_counters_log_s: f64,
    /// Since when the vehicle has been airborne and settled (see [`Self::update_airborne`]).
    airborne_since_s: Option<f64>,
    /// engage = "pilot": the conditions of airborne already told to the operator (each once).
    told_airborne_pending: Vec<AirbornePending>,
    seen_armed_while_engaging: bool,
    takeoff_attempts: u32,
    landed_state_requests: u32,
    /// Senders that are not our autopilot, each logged once (bounded).
    foreign_sources: Vec<(u8, u8)>,
    /// Since when the gate has stopped the law without a break.
    stopped_since_s: Option<f64>,
    stuck_range: StuckRange,
    /// The sum of the local frame's resets (m), taken out of every position.
    frame_shift_m: Ned,
    frame_resets: u32,
    late_positions: u64,
}

/// A LOCAL_POSITION_NED whose boot time is behind the last by less than this is late (or
/// replayed); by more, the autopilot has rebooted and its clock restarted.
const REBOOT_TIME_STEP_MS: u32 = 10_000;
/// A position this far (m) from where the last one and the velocities put it is an estimator
/// reset: at 0.75 m/s and 3 m/s² a real vehicle strays a few cm between 30 Hz samples.
const FRAME_RESET_M: f64 = 0.25;
/// Across a longer gap between positions (s) no jump is judged.
const FRAME_RESET_MAX_GAP_S: f64 = 1.0;

/// Fresh samples in a row with one value, and how far (m) the vehicle moved meanwhile, that
/// make a range stuck: at 25 Hz, 0.4 s; a moving vehicle's true range changes by centimetres,
/// more than a tag's millimetre resolution, so a real measurement never repeats that often.
const STUCK_SAMPLES: u32 = 10;
const STUCK_MOVED_M: f64 = 0.2;

/// Watches fresh range samples for a tag that repeats its last value.
#[derive(Debug, Clone, Default)]
struct StuckRange {
    rx_s: Option<f64>,
    value_m: Option<f64>,
    repeats: u32,
    since_position: Option<Ned>,
    moved_m: f64,
}

impl StuckRange {
    fn on_reading(&mut self, reading: RangeReading, position: Option<Ned>) {
        if self.rx_s == Some(reading.rx_s) {
            return;
        }
        self.rx_s = Some(reading.rx_s);
        let range_m = reading.range_m;
        if self.value_m == Some(range_m) {
            self.repeats += 1;
            if let (Some(since), Some(now)) = (self.since_position, position) {
                self.moved_m = self.moved_m.max((now - since).norm());
            }
        } else {
            *self = Self {
                rx_s: Some(reading.rx_s),
                value_m: Some(range_m),
                repeats: 0,
                since_position: position,
                moved_m: 0.0,
            };
        }
    }

    fn is_stuck(&self) -> bool {
        self.repeats >= STUCK_SAMPLES && self.moved_m > STUCK_MOVED_M
    }
}

/// The condition of "airborne and settled" a pilot engage still waits on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AirbornePending {
    /// On the ground by the landing detector (or below the engage altitude without one).
    TakeOff,
    /// Airborne, still climbing or sinking.
    Settle,
    /// Airborne and settled, for less than `airborne_hold_s`.
    Hold,
}

/// How many foreign senders are named in the log; more are ignored silently.
const FOREIGN_SOURCES_LOGGED: usize = 8;

impl MissionControl {
    pub fn new(mission: &Mission) -> Self {
        Self::with_law(
            mission.service.clone(),
            mission.docking.dimension,
            mission.docking.gains.max_speed_m_s,
            Law::Docking(Docking::new(mission.docking, mission.estimator)),
        )
    }

    /// Agent `index` (mission order) of a formation mission; `None` if there is no such agent.
    pub fn formation(mission: &FormationMission, index: usize) -> Option<Self> {
        let law = FormationLaw::new(mission, index)?;
        let vehicle = mission.vehicles.get(index)?;
        Some(Self::with_law(
            vehicle.service.clone(),
            mission.dimension,
            mission.gains().max_speed_m_s,
            Law::Formation(Agent {
                law,
                peer_ranges: Vec::new(),
                last_hold: None,
                refused_states: 0,
                ignored_states: 0,
            }),
        ))
    }

    fn with_law(
        settings: ServiceSettings,
        dimension: Dimension,
        max_speed_m_s: f64,
        law: Law,
    ) -> Self {
        Self {
            settings,
            dimension,
            max_speed_m_s,
            law,
            phase: Phase::WaitVehicle,
            vehicle: Vehicle::default(),
            last_range_rx_s: None,
            last_step_position: None,
            engage_point: None,
            engaged_at_s: None,
            engage_started_s: None,
            hold_yaw_rad: 0.0,
            docked_since_s: None,
            docked_at_s: None,
            docked_target_m: None,
            last_stream_request_s: None,
            stream_plan: StreamPlan::default(),
            finishing_since_s: None,
            end_reason: None,
            last_failsafe: None,
            commands: CommandTracker::default(),
            last_counters: Counters::default(),
            last_counters_log_s: 0.0,
            airborne_since_s: None,
            told_airborne_pending: Vec::new(),
            seen_armed_while_engaging: false,
            takeoff_attempts: 0,
            landed_state_requests: 0,
            foreign_sources: Vec::new(),
            stopped_since_s: None,
            stuck_range: StuckRange::default(),
            frame_shift_m: Ned::zeros(),
            frame_resets: 0,
            late_positions: 0,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Formation agents: the tag ids of the in-neighbours (the anchor's for the landmark);
    /// `None` for docking.
    pub fn formation_peer_tags(&self) -> Option<Vec<u32>> {
        match &self.law {
            Law::Docking(_) => None,
            Law::Formation(agent) => Some(agent.law.peers().iter().map(|(t, _)| *t).collect()),
        }
    }

    /// One control period.
    pub fn tick(&mut self, input: TickInput) -> TickOutput {
        let now = input.t_s;
        let mut out = Out {
            sends: Vec::new(),
            logs: Vec::new(),
            record: StepRecord {
                t_s: now,
                k: None,
                d_m: None,
                range_is_new: None,
                p_m: None,
                phi_m: None,
                q_hat_m: None,
                u_bar_m_s: None,
                sent_m_s: None,
                xi_m: None,
                landmark_std_m: None,
                range_bias_m: None,
                range_bias_std_m: None,
                phase: String::new(),
                failsafe: None,
                input: None,
                sent: Vec::new(),
            },
            exit: None,
        };
        for timed in &input.events {
            self.on_event(timed, &mut out);
        }
        out.record.p_m = self.vehicle.position_m.as_ref().map(array);
        let range = match &mut self.law {
            Law::Docking(_) => input.range,
            Law::Formation(agent) => {
                agent.peer_ranges.clone_from(&input.peer_ranges);
                agent
                    .law
                    .newest_range(&agent.peer_ranges)
                    .map(|r| RangeReading {
                        range_m: r.range_m,
                        rx_s: r.rx_s,
                    })
            }
        };
        if let Some(reading) = range {
            self.stuck_range
                .on_reading(reading, self.vehicle.position_m);
        }
        if input.shutdown {
            self.shut_down(&mut out);
        } else {
            self.request_streams(now, &mut out);
            self.step_phase(now, range, &mut out);
        }
        self.report_counters(now, input.counters, out.exit.is_some(), &mut out);
        out.record.phase = self.phase.name().to_owned();
        out.record.sent_m_s = out.sends.iter().rev().find_map(|s| match s {
            Outgoing::Setpoint { velocity_m_s, .. } => Some(*velocity_m_s),
            _ => None,
        });
        out.record.sent = out.sends.clone();
        out.record.input = Some(input);
        TickOutput {
            sends: out.sends,
            logs: out.logs,
            record: out.record,
            exit: out.exit,
        }
    }

    /// Whether a sender may be our autopilot: its component is the configured one, its system
    /// the configured one (when the mission names it, or in a formation, where every vehicle's
    /// autopilot is heard and ours has our id) or else the one pinned at the first heartbeat.
    fn may_be_our_autopilot(&self, system_id: u8, component_id: u8) -> bool {
        if component_id != self.settings.vehicle_component_id.get() {
            return false;
        }
        let named = match (&self.law, self.settings.vehicle_system_id) {
            (Law::Formation(_), _) => Some(self.settings.system_id.get()),
            (Law::Docking(_), named) => named.map(SystemId::get),
        };
        match (named, self.vehicle.system_id) {
            (Some(named), _) => system_id == named,
            (None, Some(pinned)) => system_id == pinned,
            (None, None) => true,
        }
    }

    /// Logs a sender that is not our autopilot, once per sender.
    fn note_foreign(&mut self, system_id: u8, component_id: u8, out: &mut Out) {
        let source = (system_id, component_id);
        if self.foreign_sources.contains(&source)
            || self.foreign_sources.len() >= FOREIGN_SOURCES_LOGGED
        {
            return;
        }
        self.foreign_sources.push(source);
        let ours = match (self.settings.vehicle_system_id, self.vehicle.system_id) {
            (Some(id), _) => id.get().to_string(),
            (None, Some(id)) => id.to_string(),
            (None, None) => "not yet pinned".to_owned(),
        };
        out.log(
            Severity::Warning,
            format!(
                "ignoring vehicle state from system {system_id} component {component_id}: not \
                 the autopilot rangedock flies (system {ours} component {})",
                self.settings.vehicle_component_id.get()
            ),
        );
    }

    fn on_event(&mut self, timed: &TimedEvent, out: &mut Out) {
        let at = timed.at_s;
        let (system_id, component_id) = (timed.event.system_id(), timed.component_id);
        let from_others = matches!(
            timed.event,
            VehicleEvent::FormationState { .. } | VehicleEvent::FormationStateRefused { .. }
        );
        if !from_others && !self.may_be_our_autopilot(system_id, component_id) {
            // In a formation the other vehicles' autopilots are expected on the network.
            if !matches!(self.law, Law::Formation(_)) {
                self.note_foreign(system_id, component_id, out);
            }
            return;
        }
        let pinned = |sys: u8, vehicle: &Vehicle| vehicle.system_id == Some(sys);
        match &timed.event {
            &VehicleEvent::Heartbeat {
                system_id,
                kind,
                armed,
                custom_mode,
                mode,
            } => {
                let kind = match self.settings.autopilot {
                    AutopilotChoice::Detect => kind,
                    AutopilotChoice::Px4 => AutopilotKind::Px4,
                    AutopilotChoice::ArduPilot => AutopilotKind::ArduPilot,
                };
                if self.vehicle.kind.is_none() {
                    out.log(
                        Severity::Info,
                        format!("vehicle {system_id} found: {kind:?}"),
                    );
                }
                let changed = self.vehicle.custom_mode != custom_mode
                    || self.vehicle.mode.is_none()
                    || self.vehicle.armed != armed;
                self.vehicle.system_id = Some(system_id);
                self.vehicle.kind = Some(kind);
                self.vehicle.armed = armed;
                self.vehicle.mode = Some(mode);
                self.vehicle.custom_mode = custom_mode;
                self.vehicle.heartbeat_at_s = Some(at);
                if changed {
                    out.log(
                        Severity::Info,
                        format!(
                            "vehicle mode {}, {}",
                            self.vehicle.mode_name(),
                            if armed { "armed" } else { "disarmed" }
                        ),
                    );
                }
            }
            &VehicleEvent::Position {
                system_id,
                time_boot_ms,
                position_m,
                velocity_m_s,
            } if pinned(system_id, &self.vehicle) => {
                self.on_position(time_boot_ms, ned(position_m), ned(velocity_m_s), out);
                self.vehicle.down_speed_m_s = velocity_m_s[2];
                self.vehicle.position_at_s = Some(at);
            }
            &VehicleEvent::Landed { system_id, state } if pinned(system_id, &self.vehicle) => {
                if self.vehicle.landed != Some(state) {
                    out.log(Severity::Info, format!("vehicle landed state {state:?}"));
                }
                self.vehicle.landed = Some(state);
                self.vehicle.landed_at_s = Some(at);
            }
            &VehicleEvent::Yaw { system_id, yaw_rad } if pinned(system_id, &self.vehicle) => {
                self.vehicle.yaw_rad = Some(yaw_rad);
            }
            &VehicleEvent::Home {
                system_id,
                altitude_amsl_m,
            } if pinned(system_id, &self.vehicle) && altitude_amsl_m.is_finite() => {
                if self.vehicle.home_amsl_m.is_none() {
                    out.log(
                        Severity::Info,
                        format!("home altitude {altitude_amsl_m:.2} m AMSL"),
                    );
                }
                self.vehicle.home_amsl_m = Some(altitude_amsl_m);
            }
            &VehicleEvent::CommandAck {
                system_id,
                command,
                result,
            } if pinned(system_id, &self.vehicle) => {
                if command == SET_MESSAGE_INTERVAL_CMD
                    && let Some(line) = self.stream_plan.on_ack(result)
                {
                    out.logs.push(line);
                }
                if let Some(line) = self.commands.on_ack(at, command, result) {
                    out.logs.push(line);
                }
            }
            VehicleEvent::StatusText { system_id, text } if pinned(*system_id, &self.vehicle) => {
                out.log(Severity::Info, format!("vehicle says: {text}"));
            }
            VehicleEvent::FormationState { state, .. } => {
                if let Law::Formation(agent) = &mut self.law {
                    agent.law.receive(at, state);
                }
            }
            VehicleEvent::FormationStateRefused { system_id, reason } => {
                if let Law::Formation(agent) = &mut self.law {
                    agent.refused_states += 1;
                    if agent.refused_states.is_power_of_two() {
                        out.log(
                            Severity::Warning,
                            format!(
                                "formation state from system {system_id} refused: {reason} ({} so far)",
                                agent.refused_states
                            ),
                        );
                    }
                }
            }
            _ => {}
        }
    }

    /// Takes one LOCAL_POSITION_NED: a late one (its boot time a little behind the last) is
    /// dropped; a jump its velocity cannot explain (an estimator reset moves the local frame's
    /// origin, not the vehicle) is taken out, so that the law and the gates go on in one
    /// continuous frame: docking is relative, only displacements matter.
    fn on_position(&mut self, time_boot_ms: u32, reported: Ned, velocity: Ned, out: &mut Out) {
        let last_ms = self.vehicle.time_boot_ms;
        if self.vehicle.position_m.is_some()
            && time_boot_ms < last_ms
            && last_ms - time_boot_ms < REBOOT_TIME_STEP_MS
        {
            self.late_positions += 1;
            if self.late_positions.is_power_of_two() {
                out.log(
                    Severity::Warning,
                    format!(
                        "local position from {time_boot_ms} ms after one from {last_ms} ms: \
                         dropped ({} so far)",
                        self.late_positions
                    ),
                );
            }
            return;
        }
        let position = reported - self.frame_shift_m;
        if let Some(previous) = self.vehicle.position_m {
            let dt_s = f64::from(time_boot_ms.wrapping_sub(last_ms)) / 1000.0;
            if time_boot_ms >= last_ms && dt_s <= FRAME_RESET_MAX_GAP_S {
                // The velocity estimate is continuous across a reset, the position is not.
                let predicted = previous + velocity * dt_s;
                let jump = position - predicted;
                if jump.norm() > FRAME_RESET_M {
                    self.frame_shift_m += jump;
                    self.frame_resets += 1;
                    out.log(
                        Severity::Warning,
                        format!(
                            "local position jumped {:.2} m in {:.0} ms (estimator reset): \
                             taken out, the mission goes on in its own frame ({} so far)",
                            jump.norm(),
                            dt_s * 1000.0,
                            self.frame_resets
                        ),
                    );
                }
            }
        }
        self.vehicle.position_m = Some(reported - self.frame_shift_m);
        self.vehicle.time_boot_ms = time_boot_ms;
    }

    fn set_phase(&mut self, phase: Phase, out: &mut Out) {
        if phase != self.phase {
            out.announce(
                Severity::Info,
                format!("{} -> {}", self.phase.name(), phase.name()),
            );
            self.phase = phase;
        }
    }

    fn send_command(&mut self, command: VehicleCommand, out: &mut Out) {
        let (Some(target_system), Some(kind)) = (self.vehicle.system_id, self.vehicle.kind) else {
            return;
        };
        out.sends.push(Outgoing::Command {
            target_system,
            kind,
            command,
        });
    }

    /// Sends `command` through the tracker (first time, or a due retry).
    fn drive_command(&mut self, now: f64, command: VehicleCommand, out: &mut Out) {
        if let Some((command, retry)) = self.commands.drive(now, command) {
            if let Some(line) = retry {
                out.logs.push(line);
            }
            self.send_command(command, out);
        }
    }

    fn setpoint(&self, velocity: Ned, yaw_rad: f64, out: &mut Out) {
        if let Some(target_system) = self.vehicle.system_id {
            out.sends.push(Outgoing::Setpoint {
                target_system,
                time_boot_ms: self.vehicle.time_boot_ms,
                velocity_m_s: array(&velocity),
                yaw_rad,
            });
        }
    }

    fn zero_setpoint(&self, out: &mut Out) {
        let yaw = self.vehicle.yaw_rad.unwrap_or(self.hold_yaw_rad);
        self.setpoint(Ned::zeros(), yaw, out);
    }

    /// Before docking PX4 needs a setpoint stream (OFFBOARD is refused without one): zero, or,
    /// once under OFFBOARD in the air below the take-off altitude, a climb to it with the
    /// altitude hold's gain and bound (a take-off PX4 cut short is finished here).
    fn px4_engage_setpoint(&self, out: &mut Out) {
        let v = &self.vehicle;
        let climbing_under_offboard = v.is_engaged()
            && v.altitude_m() >= ON_GROUND_ALTITUDE_M
            && self.settings.engage == Engage::Auto;
        if !climbing_under_offboard {
            self.zero_setpoint(out);
            return;
        }
        let limit = ALTITUDE_HOLD_SHARE_OF_U * self.max_speed_m_s;
        let down = (ALTITUDE_HOLD_GAIN * (v.altitude_m() - self.settings.takeoff_alt_m))
            .clamp(-limit, limit);
        let yaw = v.yaw_rad.unwrap_or(self.hold_yaw_rad);
        self.setpoint(Ned::new(0.0, 0.0, down), yaw, out);
    }

    fn shut_down(&mut self, out: &mut Out) {
        out.log(Severity::Info, "shutdown requested");
        // A zero setpoint, then hand the vehicle to its own hold if we were flying it.
        self.zero_setpoint(out);
        if self.vehicle.is_engaged() {
            self.send_command(
                VehicleCommand::SetMode {
                    mode: FlightMode::Hold,
                    armed: true,
                },
                out,
            );
        }
        out.exit = Some(ExitReason::Shutdown);
    }

    fn request_streams(&mut self, now: f64, out: &mut Out) {
        if self.vehicle.kind.is_none() {
            return;
        }
        let (planned, line) = self.stream_plan.poll(now);
        out.logs.extend(line);
        if let Some(command) = planned {
            self.send_command(command, out);
        }
        let due = self
            .last_stream_request_s
            .is_none_or(|t| now - t > STREAM_REQUEST_EVERY_S);
        if !due {
            return;
        }
        let position_fresh = self.vehicle.position_at_s.is_some_and(|t| now - t < 1.0);
        let landed_missing = self.vehicle.landed_state(now).is_none()
            && self.landed_state_requests < LANDED_STATE_REQUESTS_MAX;
        let mut wanted = Vec::new();
        if !position_fresh {
            // LOCAL_POSITION_NED at 30 Hz, ATTITUDE at 10 Hz; fire and forget, repeated.
            wanted.extend([(LOCAL_POSITION_NED_ID, 30.0), (ATTITUDE_ID, 10.0)]);
        }
        if landed_missing {
            self.landed_state_requests += 1;
            if self.landed_state_requests == LANDED_STATE_REQUESTS_MAX {
                out.log(
                    Severity::Info,
                    "the vehicle sends no EXTENDED_SYS_STATE: airborne is judged by altitude alone",
                );
            }
            wanted.push((EXTENDED_SYS_STATE_ID, LANDED_STATE_RATE_HZ));
        }
        if wanted.is_empty() {
            return;
        }
        for (message_id, rate_hz) in wanted {
            self.send_command(
                VehicleCommand::MessageInterval {
                    message_id,
                    rate_hz,
                },
                out,
            );
        }
        self.last_stream_request_s = Some(now);
    }

    fn age(now: f64, at: Option<f64>) -> Option<f64> {
        at.map(|t| (now - t).max(0.0))
    }

    fn step_phase(&mut self, now: f64, range: Option<RangeReading>, out: &mut Out) {
        let range_age = range.map(|r| (now - r.rx_s).max(0.0));
        let position_age = Self::age(now, self.vehicle.position_at_s);
        let heartbeat_age = Self::age(now, self.vehicle.heartbeat_at_s);
        self.update_airborne(now);
        match self.phase {
            Phase::WaitVehicle => {
                if heartbeat_age.is_some_and(|a| a < self.settings.link_timeout_s) {
                    self.set_phase(Phase::WaitRanges, out);
                }
            }
            Phase::WaitRanges => {
                if range_age.is_some_and(|a| a < self.settings.uwb_timeout_s)
                    && position_age.is_some_and(|a| a < self.settings.position_timeout_s)
                {
                    self.set_phase(Phase::Ready, out);
                }
            }
            Phase::Ready | Phase::Engaging => self.engage(now, out),
            Phase::Docking | Phase::Paused => {
                self.dock(now, range, range_age, position_age, heartbeat_age, out);
            }
            // A formation agent in formation keeps station: the others need its broadcasts.
            Phase::Docked if matches!(self.law, Law::Formation(_)) => {
                self.dock(now, range, range_age, position_age, heartbeat_age, out);
            }
            Phase::Docked => self.hold_docked(now, range, range_age, position_age, out),
            Phase::Finishing => self.finishing(now, out),
        }
    }

    /// Airborne and settled: the autopilot's landing detector says IN_AIR (or, where it sends
    /// none, the altitude is above `min_engage_altitude_m`), and the vehicle has stopped
    /// climbing, for `airborne_hold_s`. Until then nothing is sent that could change a guided
    /// sub-mode (ArduCopter replaces its take-off with the first velocity target).
    fn update_airborne(&mut self, now: f64) {
        let v = &self.vehicle;
        let up = match v.landed_state(now) {
            Some(state) => state == LandedState::InAir,
            None => v.altitude_m() >= self.settings.min_engage_altitude_m,
        };
        let settled = v.down_speed_m_s.abs() < SETTLED_VERTICAL_SPEED_M_S;
        if up && settled && v.armed {
            self.airborne_since_s.get_or_insert(now);
        } else {
            self.airborne_since_s = None;
        }
    }

    fn is_airborne(&self, now: f64) -> bool {
        self.airborne_since_s
            .is_some_and(|t| now - t >= self.settings.airborne_hold_s)
    }

    /// Which condition of [`Self::is_airborne`] is still pending, in the operator's words.
    fn airborne_pending(&self, now: f64) -> Option<(AirbornePending, String)> {
        let v = &self.vehicle;
        let mode = v.mode_name();
        let on_ground = match v.landed_state(now) {
            Some(LandedState::InAir) => None,
            Some(state) => Some(format!("landed state {state:?}")),
            None if v.altitude_m() < self.settings.min_engage_altitude_m => Some(format!(
                "altitude {:.2} m, below min_engage_altitude_m {:.2} m (no landed state)",
                v.altitude_m(),
                self.settings.min_engage_altitude_m
            )),
            None => None,
        };
        if let Some(why) = on_ground {
            return Some((
                AirbornePending::TakeOff,
                format!("armed in {mode} but not airborne yet ({why}): waiting for take-off"),
            ));
        }
        let vz = v.down_speed_m_s;
        if vz.abs() >= SETTLED_VERTICAL_SPEED_M_S {
            let moving = if vz < 0.0 { "climbing" } else { "sinking" };
            return Some((
                AirbornePending::Settle,
                format!(
                    "armed in {mode} and airborne, waiting for the climb to settle: {moving} at \
                     {:.1} m/s (vz {vz:+.1} m/s down, settled below {SETTLED_VERTICAL_SPEED_M_S})",
                    vz.abs()
                ),
            ));
        }
        let held_s = self.airborne_since_s.map_or(0.0, |t| now - t);
        (held_s < self.settings.airborne_hold_s).then(|| {
            (
                AirbornePending::Hold,
                format!(
                    "armed in {mode}, airborne and settled: docking after {:.1} s more",
                    self.settings.airborne_hold_s - held_s
                ),
            )
        })
    }

    fn is_airborne_enough(&self, now: f64) -> bool {
        self.is_airborne(now)
            && match self.settings.engage {
                Engage::Pilot => true,
                Engage::Auto => {
                    self.vehicle.altitude_m() > AIRBORNE_FRACTION * self.settings.takeoff_alt_m
                }
            }
    }

    fn engage(&mut self, now: f64, out: &mut Out) {
        // PX4 accepts OFFBOARD only after setpoints have streamed; stream zero velocity.
        // Not to ArduPilot: a velocity target in GUIDED would cut its take-off short.
        if self.vehicle.kind == Some(AutopilotKind::Px4) {
            self.px4_engage_setpoint(out);
        }
        if self.vehicle.is_engaged() && self.is_airborne_enough(now) {
            self.commands.clear();
            self.engage_point = self.vehicle.position_m;
            self.engaged_at_s = Some(now);
            self.hold_yaw_rad = self.vehicle.yaw_rad.unwrap_or(0.0);
            self.set_phase(Phase::Docking, out);
            return;
        }
        if self.settings.engage != Engage::Auto {
            if self.vehicle.is_engaged()
                && let Some((pending, text)) = self.airborne_pending(now)
                && !self.told_airborne_pending.contains(&pending)
            {
                self.told_airborne_pending.push(pending);
                out.announce(Severity::Info, text);
            }
            return;
        }
        let started = *self.engage_started_s.get_or_insert(now);
        self.set_phase(Phase::Engaging, out);
        if now - started > self.settings.engage_timeout_s {
            out.announce(
                Severity::Error,
                format!(
                    "engage timed out after {:.0} s: mode {}, {}, altitude {:.2} m of {:.2} m",
                    self.settings.engage_timeout_s,
                    self.vehicle.mode_name(),
                    if self.vehicle.armed {
                        "armed"
                    } else {
                        "disarmed"
                    },
                    self.vehicle.altitude_m(),
                    self.settings.takeoff_alt_m
                ),
            );
            self.finish(now, ExitReason::Aborted("engage_timeout".to_owned()), out);
            return;
        }
        if self.seen_armed_while_engaging && !self.vehicle.armed {
            // Re-arming a vehicle that disarmed itself would hide why it did (a failed
            // take-off, an auto-disarm on the ground, a pre-arm failure).
            out.announce(
                Severity::Error,
                format!(
                    "the vehicle disarmed itself while engaging (mode {}): not re-arming",
                    self.vehicle.mode_name()
                ),
            );
            self.finish(
                now,
                ExitReason::Aborted("disarmed_while_engaging".to_owned()),
                out,
            );
            return;
        }
        self.seen_armed_while_engaging |= self.vehicle.armed;
        let Some(command) = self.next_engage_command(now) else {
            return;
        };
        if matches!(command, VehicleCommand::Takeoff { .. })
            && self.commands.would_send(now, command)
        {
            if self.takeoff_attempts >= TAKEOFF_ATTEMPTS_MAX {
                out.announce(
                    Severity::Error,
                    format!(
                        "take-off failed after {TAKEOFF_ATTEMPTS_MAX} attempts: altitude {:.2} m, mode {}",
                        self.vehicle.altitude_m(),
                        self.vehicle.mode_name()
                    ),
                );
                self.finish(now, ExitReason::Aborted("takeoff_failed".to_owned()), out);
                return;
            }
            self.takeoff_attempts += 1;
        }
        self.drive_command(now, command, out);
    }

    /// The autopilot shows a take-off in progress: its landing detector says TAKEOFF, or the
    /// vehicle climbs (also while the landed state lags behind).
    fn is_taking_off(&self, now: f64) -> bool {
        self.vehicle.landed_state(now) == Some(LandedState::Takeoff)
            || -self.vehicle.down_speed_m_s > SETTLED_VERTICAL_SPEED_M_S
    }

    /// engage = "auto": the next command of each autopilot's documented sequence, or `None`
    /// while waiting (climbing).
    fn next_engage_command(&self, now: f64) -> Option<VehicleCommand> {
        let kind = self.vehicle.kind?;
        let v = &self.vehicle;
        let on_ground = match v.landed_state(now) {
            Some(state) => state == LandedState::OnGround,
            None => v.altitude_m() < ON_GROUND_ALTITUDE_M,
        };
        let guided = VehicleCommand::SetMode {
            mode: FlightMode::External,
            armed: v.armed,
        };
        match kind {
            // ArduCopter: GUIDED, arm, NAV_TAKEOFF (param7 m above home), then fly.
            AutopilotKind::ArduPilot => {
                if v.mode != Some(FlightMode::External) {
                    Some(guided)
                } else if !v.armed {
                    Some(VehicleCommand::Arm)
                } else if on_ground && !self.is_taking_off(now) {
                    // Only from the ground: a second take-off while climbing is refused.
                    Some(VehicleCommand::Takeoff {
                        param7_m: self.settings.takeoff_alt_m,
                    })
                } else {
                    None
                }
            }
            // PX4: arm, NAV_TAKEOFF (param7 m AMSL = home + altitude), then OFFBOARD.
            AutopilotKind::Px4 => {
                let taking_off = v.mode == Some(FlightMode::Takeoff) || self.is_taking_off(now);
                let high_enough = v.altitude_m() > AIRBORNE_FRACTION * self.settings.takeoff_alt_m;
                if !v.armed {
                    Some(VehicleCommand::Arm)
                } else if self.is_airborne_enough(now) || (!on_ground && !taking_off) {
                    // Up and settled: OFFBOARD. Also when held in the air short of the
                    // altitude: PX4 answers a NAV_TAKEOFF that reaches it airborne (a re-send
                    // after a lost ACK) by switching to Hold where it is, and another would do
                    // the same; under OFFBOARD the engage setpoint climbs the rest.
                    let settling_up_there = high_enough && !self.is_airborne_enough(now);
                    (v.mode != Some(FlightMode::External) && !settling_up_there).then_some(guided)
                } else if taking_off {
                    // Climbing (AUTO.TAKEOFF, landed state TAKEOFF, or going up while the
                    // heartbeat that shows the mode is lost): never a second NAV_TAKEOFF.
                    None
                } else {
                    Some(match v.home_amsl_m {
                        Some(home) => VehicleCommand::Takeoff {
                            param7_m: home + self.settings.takeoff_alt_m,
                        },
                        None => VehicleCommand::RequestMessage {
                            message_id: HOME_POSITION_ID,
                        },
                    })
                }
            }
        }
    }

    fn finish(&mut self, now: f64, reason: ExitReason, out: &mut Out) {
        self.commands.clear();
        self.end_reason = Some(reason);
        self.finishing_since_s = Some(now);
        self.set_phase(Phase::Finishing, out);
    }

    fn end_action(&self) -> EndAction {
        if self.end_reason == Some(ExitReason::Finished) {
            self.settings.on_docked
        } else {
            self.settings.on_abort
        }
    }

    fn finishing(&mut self, now: f64, out: &mut Out) {
        let action = self.end_action();
        // Done when the vehicle shows the mode; a disarmed vehicle needs no hand-over (a landed
        // vehicle disarms, which also completes a landing).
        let done = self.vehicle.mode == Some(end_mode(action)) || !self.vehicle.armed;
        let waited = self
            .finishing_since_s
            .is_some_and(|t| now - t > FINISH_TIMEOUT_S);
        if done || waited {
            if waited && !done {
                out.log(
                    Severity::Warning,
                    format!(
                        "the end action was not confirmed by the vehicle within {FINISH_TIMEOUT_S} s (mode {})",
                        self.vehicle.mode_name()
                    ),
                );
            }
            if let Some(reason) = self.end_reason.clone() {
                self.end(reason, out);
            }
            return;
        }
        let command = match action {
            EndAction::Land => VehicleCommand::Land,
            _ => VehicleCommand::SetMode {
                mode: end_mode(action),
                armed: self.vehicle.armed,
            },
        };
        self.drive_command(now, command, out);
    }

    /// The mission ends this period.
    fn end(&mut self, reason: ExitReason, out: &mut Out) {
        out.log(Severity::Info, format!("mission ended: {reason:?}"));
        out.exit = Some(reason);
    }

    fn dock(
        &mut self,
        now: f64,
        range: Option<RangeReading>,
        range_age: Option<f64>,
        position_age: Option<f64>,
        heartbeat_age: Option<f64>,
        out: &mut Out,
    ) {
        // A vehicle that disarmed or landed is not "overridden by the pilot": the mission is over
        // (no end action is needed for a disarmed vehicle).
        let ended = if !self.vehicle.armed {
            Some((
                "vehicle_disarmed",
                "the vehicle disarmed during the mission",
            ))
        } else if self.vehicle.landed_state(now) == Some(LandedState::OnGround) {
            Some(("vehicle_landed", "the vehicle landed during the mission"))
        } else {
            None
        };
        if let Some((reason, text)) = ended
            && heartbeat_age.is_some_and(|a| a <= self.settings.link_timeout_s)
        {
            out.announce(Severity::Warning, format!("{text}: ending it"));
            self.finish(now, ExitReason::Aborted(reason.to_owned()), out);
            return;
        }
        let position = self.vehicle.position_m.unwrap_or(Ned::repeat(f64::NAN));
        let distance = self
            .engage_point
            .map_or(0.0, |p| self.dimension.project(position - p).norm());
        let range_m = range.map_or(f64::NAN, |r| r.range_m);
        let inputs = GateInputs {
            heartbeat_age_s: heartbeat_age,
            position_age_s: position_age,
            range_age_s: range_age,
            is_engaged: self.vehicle.is_engaged(),
            distance_from_engage_m: distance,
            seconds_since_engage: self.engaged_at_s.map_or(0.0, |t| now - t),
            inputs_are_finite: position.iter().all(|v| v.is_finite()) && range_m.is_finite(),
            range_is_stuck: self.stuck_range.is_stuck(),
        };
        let limits = GateLimits {
            link_timeout_s: self.settings.link_timeout_s,
            position_timeout_s: self.settings.position_timeout_s,
            uwb_timeout_s: self.settings.uwb_timeout_s,
            max_distance_m: self.settings.max_distance_m,
            mission_timeout_s: self.settings.mission_timeout_s,
        };
        let verdict = match safety::assess(&inputs, &limits) {
            // A stop that outlasts `hold_limit_s` ends the mission: holding forever on a dead
            // sensor is not docking.
            Verdict::Stop(f)
                if self
                    .stopped_since_s
                    .is_some_and(|since| now - since > self.settings.hold_limit_s) =>
            {
                Verdict::Abort(f)
            }
            verdict => verdict,
        };
        match verdict {
            Verdict::Stop(_) => {
                self.stopped_since_s.get_or_insert(now);
            }
            _ => self.stopped_since_s = None,
        }
        let failsafe = match verdict {
            Verdict::Fly => None,
            Verdict::Stop(f) | Verdict::Release(f) | Verdict::Abort(f) => Some(f),
        };
        if failsafe != self.last_failsafe {
            match failsafe {
                Some(f) => out.announce(Severity::Warning, format!("failsafe {}", f.name())),
                None => out.announce(Severity::Info, "failsafe cleared".to_owned()),
            }
            self.last_failsafe = failsafe;
        }
        out.record.failsafe = failsafe.map(|f| f.name().to_owned());
        match verdict {
            Verdict::Release(_) => {
                // Never fight the pilot: no docking setpoints. PX4 needs a live stream to accept
                // OFFBOARD again, and zero velocity is inert outside OFFBOARD, so keep that.
                if self.vehicle.kind == Some(AutopilotKind::Px4) {
                    self.zero_setpoint(out);
                }
                self.set_phase(Phase::Paused, out);
            }
            Verdict::Stop(_) => {
                self.zero_setpoint(out);
                if self.phase == Phase::Paused && self.vehicle.is_engaged() {
                    self.set_phase(Phase::Docking, out);
                }
            }
            Verdict::Abort(f) => {
                self.zero_setpoint(out);
                self.finish(now, ExitReason::Aborted(f.name().to_owned()), out);
            }
            Verdict::Fly => {
                if self.phase == Phase::Paused {
                    out.announce(Severity::Info, "re-engaged".to_owned());
                    self.engage_point = self.engage_point.or(Some(position));
                    self.set_phase(Phase::Docking, out);
                }
                if let Some(range) = range {
                    self.fly(now, range, position, out);
                }
            }
        }
    }

    fn fly(&mut self, now: f64, range: RangeReading, position: Ned, out: &mut Out) {
        if matches!(self.law, Law::Formation(_)) {
            return self.fly_formation(now, position, out);
        }
        let Some(output) = self.step_docking_law(range, position, out) else {
            return;
        };
        let command = self.shape_setpoint(output.velocity_m_s, position);
        self.setpoint(command, self.hold_yaw_rad, out);
        if output.xi_m < self.settings.docked_threshold_m {
            let since = *self.docked_since_s.get_or_insert(now);
            if now - since >= self.settings.docked_hold_s {
                out.announce(Severity::Notice, format!("docked: xi {:.3} m", output.xi_m));
                self.docked_at_s = Some(now);
                self.set_phase(Phase::Docked, out);
            }
        } else {
            self.docked_since_s = None;
        }
    }

    /// Steps the docking law on this period's range and position and records its internals;
    /// also keeps the estimated docking point in the local frame. `None` (after a zero
    /// setpoint) when the core refused the inputs.
    fn step_docking_law(
        &mut self,
        range: RangeReading,
        position: Ned,
        out: &mut Out,
    ) -> Option<StepOutput> {
        let range_is_new = self.last_range_rx_s != Some(range.rx_s);
        self.last_range_rx_s = Some(range.rx_s);
        let anchor_down_m = -self.settings.anchor_altitude_m;
        let range_m = match self.dimension {
            Dimension::Two => horizontal_range(range.range_m, position.z - anchor_down_m),
            Dimension::Three => range.range_m,
        };
        let phi = match self.last_step_position {
            Some(previous) => position - previous,
            None => Ned::zeros(),
        };
        let Law::Docking(law) = &mut self.law else {
            return None;
        };
        let stepped = law.step(StepInput {
            range_m,
            displacement_m: phi,
            range_is_new,
        });
        let output = match stepped {
            Ok(o) => o,
            Err(e) => {
                out.log(Severity::Warning, format!("core refused the step: {e}"));
                self.zero_setpoint(out);
                return None;
            }
        };
        self.last_step_position = Some(position);
        // q̂_k = p_k − (p* + x*): the docking point is at −q̂_k from the vehicle.
        self.docked_target_m = Some(position - output.q_hat_m);
        out.record.k = Some(output.step);
        out.record.d_m = Some(range_m);
        out.record.range_is_new = Some(range_is_new);
        out.record.phi_m = Some(array(&phi));
        out.record.q_hat_m = Some(array(&output.q_hat_m));
        out.record.u_bar_m_s = Some(array(&output.velocity_m_s));
        out.record.xi_m = Some(output.xi_m);
        out.record.landmark_std_m = output.landmark_std_m;
        out.record.range_bias_m = output.range_bias_m;
        out.record.range_bias_std_m = output.range_bias_std_m;
        Some(output)
    }

    /// A law's velocity as it is sent: in 2-D the vertical part is the altitude hold's (a
    /// P-controller to `altitude_m`, within its share of U), and the whole is saturated to U
    /// (11), so no setpoint ever exceeds it.
    fn shape_setpoint(&self, velocity: Ned, position: Ned) -> Ned {
        let u_max = self.max_speed_m_s;
        let mut command = velocity;
        if self.dimension == Dimension::Two {
            let target_down = -self.settings.altitude_m;
            let limit = ALTITUDE_HOLD_SHARE_OF_U * u_max;
            command.z = (ALTITUDE_HOLD_GAIN * (target_down - position.z)).clamp(-limit, limit);
        }
        clamp_speed(command, u_max)
    }

    /// Docked with `on_docked = "hold"`: for `docked_hold_after_s` the vehicle is held on the
    /// docking point as the law keeps estimating it (a late-converging estimate still moves it
    /// closer instead of freezing an early one), then handed to the autopilot's own hold. A
    /// pilot who takes the vehicle meanwhile has it: nothing more is sent.
    fn hold_docked(
        &mut self,
        now: f64,
        range: Option<RangeReading>,
        range_age: Option<f64>,
        position_age: Option<f64>,
        out: &mut Out,
    ) {
        let held_s = self.docked_at_s.map_or(f64::INFINITY, |t| now - t);
        if self.settings.on_docked != EndAction::Hold || held_s >= self.settings.docked_hold_after_s
        {
            self.zero_setpoint(out);
            self.finish(now, ExitReason::Finished, out);
            return;
        }
        if !self.vehicle.is_engaged() {
            out.announce(
                Severity::Notice,
                format!(
                    "the vehicle left rangedock's hold at the docking point after {held_s:.1} s \
                     (mode {}, {}): it is the pilot's",
                    self.vehicle.mode_name(),
                    if self.vehicle.armed {
                        "armed"
                    } else {
                        "disarmed"
                    }
                ),
            );
            self.end(ExitReason::Finished, out);
            return;
        }
        let fresh = |age: Option<f64>, limit: f64| age.is_some_and(|a| a < limit);
        let position = self
            .vehicle
            .position_m
            .filter(|_| fresh(position_age, self.settings.position_timeout_s));
        let Some(position) = position else {
            self.zero_setpoint(out);
            return;
        };
        if let Some(range) = range.filter(|_| fresh(range_age, self.settings.uwb_timeout_s))
            && self.step_docking_law(range, position, out).is_none()
        {
            return;
        }
        let Some(target) = self.docked_target_m else {
            self.zero_setpoint(out);
            return;
        };
        let towards = self.dimension.project(target - position) * POSITION_HOLD_GAIN;
        let command = self.shape_setpoint(towards, position);
        self.setpoint(command, self.hold_yaw_rad, out);
    }

    /// One formation step: (22)–(24) or the robust law per edge in [`crate::formation`], fed by
    /// [`FormationLaw`]; the same altitude hold, bound U and records as docking, plus the
    /// broadcast of this agent's state.
    fn fly_formation(&mut self, now: f64, position: Ned, out: &mut Out) {
        let Law::Formation(agent) = &mut self.law else {
            return;
        };
        let phi = match self.last_step_position {
            Some(previous) => position - previous,
            None => Ned::zeros(),
        };
        let dimension = self.dimension;
        let anchor_down_m = -self.settings.anchor_altitude_m;
        let landmark_range = |d: f64| match dimension {
            Dimension::Two => horizontal_range(d, position.z - anchor_down_m),
            Dimension::Three => d,
        };
        let ranges = std::mem::take(&mut agent.peer_ranges);
        let stepped = agent.law.step(now, phi, &ranges, landmark_range);
        agent.peer_ranges = ranges;
        let (output, landmark_m) = match stepped {
            Ok(o) => o,
            Err(e) => {
                out.log(Severity::Warning, format!("core refused the step: {e}"));
                self.zero_setpoint(out);
                return;
            }
        };
        agent.ignored_states = output.ignored_states;
        if output.hold != agent.last_hold {
            match output.hold {
                Some(HoldReason::NeighborMissing(id)) => out.announce(
                    Severity::Warning,
                    format!("holding: no fresh state from in-neighbour {id}"),
                ),
                None => out.announce(Severity::Info, "all in-neighbours heard: flying".to_owned()),
            }
            agent.last_hold = output.hold;
        }
        out.sends
            .push(Outgoing::FormationState(wire_state(&output.broadcast)));
        self.last_step_position = Some(position);
        let command = self.shape_setpoint(output.velocity_m_s, position);
        self.setpoint(command, self.hold_yaw_rad, out);
        out.record.k = Some(output.step);
        out.record.d_m = landmark_m;
        out.record.phi_m = Some(array(&phi));
        out.record.q_hat_m = output.q_hat_m.as_ref().map(array);
        out.record.u_bar_m_s = Some(array(&output.velocity_m_s));
        out.record.xi_m = output.xi_m;
        // In formation: the estimated distance to the target, ξ (paper) or ‖q̂‖ (robust: the
        // target is at −q̂), below the threshold for the hold time, and not holding.
        let error_m = output.xi_m.or(output.q_hat_m.map(|q| q.norm()));
        let formed =
            output.hold.is_none() && error_m.is_some_and(|e| e < self.settings.docked_threshold_m);
        if !formed {
            self.docked_since_s = None;
            return;
        }
        let since = *self.docked_since_s.get_or_insert(now);
        if now - since >= self.settings.docked_hold_s && self.phase != Phase::Docked {
            out.announce(
                Severity::Notice,
                format!(
                    "in formation: estimated error {:.3} m",
                    error_m.unwrap_or(f64::NAN)
                ),
            );
            // Keeping station has no deadline: the mission timeout bounds reaching it.
            self.engaged_at_s = None;
            self.set_phase(Phase::Docked, out);
        }
    }

    fn report_counters(&mut self, now: f64, counters: Counters, exiting: bool, out: &mut Out) {
        let due = now - self.last_counters_log_s >= COUNTERS_LOG_EVERY_S
            && counters != self.last_counters;
        if due || exiting {
            let c = counters;
            let level = if c.link_parse_errors
                + c.uwb_errors
                + c.uwb_dropped
                + c.records_dropped
                + c.link_tx_dropped
                + c.link_signature_rejected
                > 0
            {
                Severity::Warning
            } else {
                Severity::Info
            };
            out.log(
                level,
                format!(
                    "counters: MAVLink rx {} parse_errors {} tx_dropped {}{}; uwb frames {} errors {} dropped {} disconnects {}; records dropped {}",
                    c.link_rx,
                    c.link_parse_errors,
                    c.link_tx_dropped,
                    if c.link_signature_rejected > 0 {
                        format!(" signature_rejected {}", c.link_signature_rejected)
                    } else {
                        String::new()
                    },
                    c.uwb_frames,
                    c.uwb_errors,
                    c.uwb_dropped,
                    c.uwb_disconnects,
                    c.records_dropped
                ),
            );
            if let Law::Formation(agent) = &self.law {
                out.log(
                    Severity::Info,
                    format!(
                        "formation states: {} ignored (not from in-neighbours), {} refused, {} own echoes",
                        agent.ignored_states, agent.refused_states, agent.law.echoes
                    ),
                );
            }
            self.last_counters = counters;
            self.last_counters_log_s = now;
        }
    }
}
