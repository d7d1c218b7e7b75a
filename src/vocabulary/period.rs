//! One control period as the mission controller sees it and the step log records it: the
//! inputs (the latest range, the vehicle's events with their arrival times, the shell's
//! counters), the record of what was decided, and how a mission ended. `rangedock replay` feeds
//! recorded inputs to the controller again, so these types keep their serialised names.

use serde::{Deserialize, Serialize};

use super::vehicle::{Outgoing, Severity, VehicleEvent};
use crate::safety::Failsafe;

/// The mission phase, recorded by its name (`wait_vehicle`, `docking`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    WaitVehicle,
    WaitRanges,
    Ready,
    Engaging,
    Docking,
    Paused,
    Docked,
    /// `on_docked = "land"` on the estimate (`service.landing = "precision"`).
    Landing,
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
            Phase::Landing => "landing",
            Phase::Finishing => "finishing",
        }
    }
}

/// How the service ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExitReason {
    /// SIGTERM/SIGINT.
    Shutdown,
    /// Docked and finished with `on_docked`.
    Finished,
    /// Aborted with `on_abort`.
    Aborted(AbortReason),
}

impl std::fmt::Display for ExitReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExitReason::Shutdown => f.write_str("shutdown"),
            ExitReason::Finished => f.write_str("finished"),
            ExitReason::Aborted(why) => write!(f, "aborted: {why}"),
        }
    }
}

/// Why a mission was aborted. Serialised, displayed and parsed by its name (`engage_timeout`,
/// `geofence`, …), the names the records and logs carried when it was a string.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum AbortReason {
    /// engage = "auto" did not engage within `engage_timeout_s`.
    EngageTimeout,
    /// The vehicle disarmed itself while engaging (never re-armed).
    DisarmedWhileEngaging,
    /// NAV_TAKEOFF sent the most times allowed without a take-off.
    TakeoffFailed,
    /// The vehicle disarmed during the mission.
    VehicleDisarmed,
    /// The vehicle landed during the mission.
    VehicleLanded,
    /// The ground station aborted it (MAV_CMD_USER_2 to component 191).
    Operator,
    /// A formation in-neighbour announced that its mission ended.
    NeighbourEnded,
    /// A failsafe that ends the mission (geofence, mission timeout, an input held stale for
    /// longer than `hold_limit_s`, …).
    Failsafe(Failsafe),
}

const ABORT_NAMES: [(AbortReason, &str); 7] = [
    (AbortReason::EngageTimeout, "engage_timeout"),
    (
        AbortReason::DisarmedWhileEngaging,
        "disarmed_while_engaging",
    ),
    (AbortReason::TakeoffFailed, "takeoff_failed"),
    (AbortReason::VehicleDisarmed, "vehicle_disarmed"),
    (AbortReason::VehicleLanded, "vehicle_landed"),
    (AbortReason::Operator, "operator"),
    (AbortReason::NeighbourEnded, "neighbour_ended"),
];

impl AbortReason {
    pub fn name(self) -> &'static str {
        match self {
            AbortReason::Failsafe(failsafe) => failsafe.name(),
            reason => ABORT_NAMES
                .iter()
                .find(|(r, _)| *r == reason)
                .map_or("", |(_, name)| name),
        }
    }
}

impl std::fmt::Display for AbortReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl From<AbortReason> for String {
    fn from(reason: AbortReason) -> Self {
        reason.name().to_owned()
    }
}

impl TryFrom<String> for AbortReason {
    type Error = String;

    fn try_from(name: String) -> Result<Self, String> {
        ABORT_NAMES
            .iter()
            .find(|(_, n)| *n == name)
            .map(|(r, _)| *r)
            .or_else(|| Failsafe::from_name(&name).map(AbortReason::Failsafe))
            .ok_or_else(|| format!("unknown abort reason \"{name}\""))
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
    pub phase: Phase,
    pub failsafe: Option<Failsafe>,
    /// Everything the controller consumed this period (replay feeds it again).
    #[serde(default)]
    pub input: Option<TickInput>,
    /// Everything it sent this period (replay checks it bit for bit).
    #[serde(default)]
    pub sent: Vec<Outgoing>,
}

/// The latest range to one peer, as the tag reported it (peer by tag id).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PeerRange {
    /// The peer's tag id (the landmark's anchor id, or another vehicle's tag).
    pub peer: u32,
    pub range_m: f64,
    /// Arrival on the shell's clock (s since the service started).
    pub rx_s: f64,
}
