//! The `[autopilot]`, `[uwb]` and `[service]` sections: how `rangedock run` reaches the flight
//! controller and the tag, and how it flies the mission, validated into [`ServiceSettings`].

use serde::Deserialize;

use super::{MissionError, MissionFile, invalid, non_negative, positive};

/// `service.docked_threshold_m`'s default: ξ below which the vehicle counts as docked (m).
pub const DEFAULT_DOCKED_THRESHOLD_M: f64 = 0.15;
/// `service.docked_hold_s`'s default: how long ξ must stay below it (s).
pub const DEFAULT_DOCKED_HOLD_S: f64 = 3.0;

/// `[autopilot]`: how `rangedock run` reaches the flight controller.

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct AutopilotSection {
    /// Connection URL; default `udpin:0.0.0.0:14540` (PX4's onboard link).
    pub url: Option<String>,
    /// "auto" (from HEARTBEAT, default), "px4" or "ardupilot".
    pub kind: Option<AutopilotChoice>,
    /// The vehicle's MAVLink system id, which rangedock also uses as its own (a companion
    /// shares its vehicle's id); default 1, both stacks' default (PX4 `MAV_SYS_ID`, ArduPilot
    /// `SYSID_THISMAV`). Only that system is obeyed, and a `udpin` link pins only its
    /// heartbeat's sender. `"first-heard"`: rangedock calls itself 1 and pins the first
    /// autopilot heartbeat's system, whoever sends it (warned at start).
    pub system_id: Option<VehicleSystem>,
    /// The autopilot's component id; default 1 (MAV_COMP_ID_AUTOPILOT1, both stacks' flight
    /// controller). Vehicle state and acks from any other component are ignored.
    pub component_id: Option<SystemId>,
    /// MAVLink 2 signing: a file holding the 32-byte secret (32 raw bytes, or 64 hex digits
    /// and at most one newline), mode 0600 or 0400. Unset: no signing.
    pub signing_key_file: Option<String>,
    /// Where the signing timestamp is persisted; default `<signing_key_file>.timestamp`.
    pub signing_timestamp_file: Option<String>,
}

/// `[uwb]`: the tag.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UwbSection {
    /// Serial device, e.g. "/dev/ttyUSB0". A section without it configures no tag (a simulated
    /// mission may still give `range_bias_m`).
    pub port: Option<String>,
    /// Baud rate; default the protocol's usual one.
    pub baud: Option<u32>,
    /// "nlink" (default), "dwm1001-shell", "dwm1001-tlv" or "text".
    pub protocol: Option<ProtocolName>,
    /// The landmark's anchor id as the tag reports it; default 0.
    pub anchor_id: Option<u32>,
    /// Known constant bias of the ranges to the anchor (m), e.g. from `rangedock uwb
    /// --calibrate-at-m`: subtracted from every range before anything uses it; default 0.
    pub range_bias_m: Option<f64>,
}

/// Largest |bias| accepted for `uwb.range_bias_m` and `sim.range_bias_m` (m); defined with the
/// calibration that measures it.
pub use crate::uwb::calibrate::MAX_RANGE_BIAS_M;

/// A range bias: finite and within ±[`MAX_RANGE_BIAS_M`].
pub(super) fn range_bias(key: &str, value: f64) -> Result<f64, MissionError> {
    if value.is_finite() && value.abs() <= MAX_RANGE_BIAS_M {
        Ok(value)
    } else {
        Err(invalid(
            key,
            value,
            format!("must be finite with |b| ≤ {MAX_RANGE_BIAS_M} m"),
        ))
    }
}

/// `uwb.range_bias_m`, validated; 0 without a `[uwb]` section.
pub(super) fn known_range_bias(uwb: Option<&UwbSection>) -> Result<f64, MissionError> {
    range_bias(
        "uwb.range_bias_m",
        uwb.and_then(|u| u.range_bias_m).unwrap_or(0.0),
    )
}

/// `[service]`: how `rangedock run` flies the mission.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceSection {
    /// "pilot" (default: the pilot engages OFFBOARD/GUIDED; never arm on our own), "auto", or
    /// "gcs" (the ground station starts it with MAV_CMD_USER_1 to component 191).
    pub engage: Option<Engage>,
    /// Take-off altitude for engage = "auto" (m above home); default 2.5.
    pub takeoff_alt_m: Option<f64>,
    /// 2-D missions: flight altitude held by a vertical P-controller (m above the EKF origin);
    /// default takeoff_alt_m.
    pub altitude_m: Option<f64>,
    /// The anchor's altitude above the EKF origin (m); default 0. Its vertical separation is
    /// removed from the 3-D range before the 2-D law uses it.
    pub anchor_altitude_m: Option<f64>,
    /// "hold" (default) or "land".
    pub on_docked: Option<EndAction>,
    /// "hold" (default), "land" or "rtl".
    pub on_abort: Option<EndAction>,
    /// `on_docked = "land"`: "precision" (default: LANDING_TARGET to the autopilot's precision
    /// landing, or rangedock's own descent on its estimate where the autopilot has none) or
    /// "plain" (LAND where the vehicle docked).
    pub landing: Option<Landing>,
    /// rangedock's own descent: LAND is commanded below this height (m above the EKF
    /// origin); default 0.5.
    pub landing_handover_alt_m: Option<f64>,
    /// rangedock's own descent: its vertical speed (m/s); default 0.3.
    pub landing_descent_m_s: Option<f64>,
    /// A range older than this stops the vehicle (s); default 0.5.
    pub uwb_timeout_s: Option<f64>,
    /// A position older than this stops the vehicle (s); default 0.5.
    pub position_timeout_s: Option<f64>,
    /// No HEARTBEAT for this long = link lost (s); default 3.
    pub link_timeout_s: Option<f64>,
    /// Geofence: distance from the engage point (m); default 50.
    pub max_distance_m: Option<f64>,
    /// Abort if not docked this long after engaging (s); default 600.
    pub mission_timeout_s: Option<f64>,
    /// engage = "auto": abort if the vehicle is not engaged (armed, airborne, OFFBOARD/GUIDED)
    /// this long after the first engage command (s); default 60.
    pub engage_timeout_s: Option<f64>,
    /// How long (s) the service may hold the vehicle on a stale or stuck input (range,
    /// position, link) before it ends the mission with `on_abort`; default 5.
    pub hold_limit_s: Option<f64>,
    /// Airborne, for engaging, needs at least this altitude (m above the EKF origin) when the
    /// autopilot sends no landed state; default 1.
    pub min_engage_altitude_m: Option<f64>,
    /// … and to be airborne and settled (not climbing) this long (s); default 1.
    pub airborne_hold_s: Option<f64>,
    /// Docked when ξ stays below this (m) …; default 0.15.
    pub docked_threshold_m: Option<f64>,
    /// … for this long (s); default 3.
    pub docked_hold_s: Option<f64>,
    /// `on_docked = "hold"`: how long (s) rangedock itself holds the vehicle on the docking
    /// point as it keeps estimating it, before the autopilot's own hold takes over (PX4 Hold,
    /// ArduCopter BRAKE); default 10, 0 hands over at once. A pilot who takes the vehicle
    /// meanwhile ends it.
    pub docked_hold_after_s: Option<f64>,
    /// Directory for the step log and the telemetry log; default none (no records).
    pub log_dir: Option<String>,
    /// NAMED_VALUE_FLOAT telemetry to the ground station (Hz); default 5, 0 sends none.
    pub telemetry_hz: Option<f64>,
    /// The ground-station system ids whose commands and parameter sets rangedock obeys;
    /// default: every sender the autopilot link admits (with signing on, signed frames only).
    pub gcs_system_ids: Option<Vec<u8>>,
}

/// What to do when the mission ends or aborts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum EndAction {
    Hold,
    Land,
    ReturnToLaunch,
}
named_choice!(EndAction { "hold" => Hold, "land" => Land, "rtl" => ReturnToLaunch });

/// How `on_docked = "land"` lands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum Landing {
    /// On the estimate, kept up to date during the descent: the autopilot's precision landing
    /// fed with LANDING_TARGET, or rangedock's own descent where the autopilot has none.
    Precision,
    /// LAND where the vehicle docked; the estimate is not used any more.
    Plain,
}
named_choice!(Landing { "precision" => Precision, "plain" => Plain });

/// `on_docked = "land"`: how, and rangedock's own descent where the autopilot cannot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandingSettings {
    pub landing: Landing,
    pub handover_alt_m: f64,
    pub descent_m_s: f64,
}

fn landing_settings(s: &ServiceSection) -> Result<LandingSettings, MissionError> {
    Ok(LandingSettings {
        landing: s.landing.unwrap_or(Landing::Precision),
        handover_alt_m: positive(
            "service.landing_handover_alt_m",
            s.landing_handover_alt_m.unwrap_or(0.5),
        )?,
        descent_m_s: positive(
            "service.landing_descent_m_s",
            s.landing_descent_m_s.unwrap_or(0.3),
        )?,
    })
}

/// How the mission is engaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum Engage {
    /// The pilot switches to OFFBOARD/GUIDED; the service never arms.
    Pilot,
    /// The service sets the mode, arms and takes off (SITL and tests).
    Auto,
    /// The pilot flies the vehicle to the start; the ground station starts docking
    /// (MAV_CMD_USER_1), and the service then switches to OFFBOARD/GUIDED itself.
    Gcs,
}
named_choice!(Engage { "pilot" => Pilot, "auto" => Auto, "gcs" => Gcs });

/// Forced or detected autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum AutopilotChoice {
    Detect,
    Px4,
    ArduPilot,
}
named_choice!(AutopilotChoice { "auto" => Detect, "px4" => Px4, "ardupilot" => ArduPilot });

/// `[autopilot] system_id`: the vehicle's id, or `"first-heard"` (pin the first autopilot
/// heartbeat, whoever sends it; only when a mission says so explicitly).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "IdOrName")]
pub enum VehicleSystem {
    Id(SystemId),
    FirstHeard,
}

impl VehicleSystem {
    /// The id to obey; `None`: the first autopilot heard.
    pub fn id(self) -> Option<SystemId> {
        match self {
            VehicleSystem::Id(id) => Some(id),
            VehicleSystem::FirstHeard => None,
        }
    }
}

/// What `system_id` may be written as in TOML.
#[derive(Deserialize)]
#[serde(untagged)]
enum IdOrName {
    Id(i64),
    Name(String),
}

impl TryFrom<IdOrName> for VehicleSystem {
    type Error = String;

    fn try_from(value: IdOrName) -> Result<Self, String> {
        match value {
            IdOrName::Id(id) => SystemId::try_from(id).map(Self::Id),
            IdOrName::Name(name) if name == "first-heard" => Ok(Self::FirstHeard),
            IdOrName::Name(name) => Err(format!(
                "\"{name}\" is not a MAVLink id 1..=255 nor \"first-heard\""
            )),
        }
    }
}

/// A MAVLink system id: 1..=255 (0 is the broadcast address, never a sender's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize)]
#[serde(try_from = "i64")]
pub struct SystemId(u8);

impl SystemId {
    /// By convention the companion uses the vehicle's system id, and vehicles default to 1.
    pub const DEFAULT: Self = Self(1);

    pub fn get(self) -> u8 {
        self.0
    }
}

impl TryFrom<i64> for SystemId {
    type Error = String;

    fn try_from(value: i64) -> Result<Self, String> {
        match u8::try_from(value) {
            Ok(id) if id > 0 => Ok(Self(id)),
            _ => Err(format!("MAVLink id {value} must be 1..=255")),
        }
    }
}

/// A UWB protocol name, checked by the decoder's own parser.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub struct ProtocolName(pub crate::uwb::Protocol);

impl TryFrom<String> for ProtocolName {
    type Error = String;

    fn try_from(name: String) -> Result<Self, String> {
        name.parse()
            .map(Self)
            .map_err(|e: crate::uwb::UwbError| e.to_string())
    }
}

/// The validated `[autopilot]`, `[uwb]` and `[service]` sections.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceSettings {
    pub url: String,
    pub autopilot: AutopilotChoice,
    pub system_id: SystemId,
    /// The autopilot's system id (`[autopilot] system_id`, default 1); `None` only when the
    /// mission says `"first-heard"` (the first autopilot heartbeat is pinned).
    pub vehicle_system_id: Option<SystemId>,
    /// The autopilot's component id (default MAV_COMP_ID_AUTOPILOT1).
    pub vehicle_component_id: SystemId,
    /// MAVLink 2 signing on the autopilot link; the key was read and checked at load.
    pub signing: Option<SigningSettings>,
    pub uwb: Option<UwbSettings>,
    pub engage: Engage,
    pub takeoff_alt_m: f64,
    pub altitude_m: f64,
    pub anchor_altitude_m: f64,
    pub on_docked: EndAction,
    pub on_abort: EndAction,
    pub landing: LandingSettings,
    pub uwb_timeout_s: f64,
    pub position_timeout_s: f64,
    pub link_timeout_s: f64,
    pub max_distance_m: f64,
    pub mission_timeout_s: f64,
    pub engage_timeout_s: f64,
    pub hold_limit_s: f64,
    pub min_engage_altitude_m: f64,
    pub airborne_hold_s: f64,
    pub docked_threshold_m: f64,
    pub docked_hold_s: f64,
    /// `on_docked = "hold"`: rangedock's own hold on the docking estimate before the hand-over (s).
    pub docked_hold_after_s: f64,
    pub log_dir: Option<std::path::PathBuf>,
    /// NAMED_VALUE_FLOAT rate (Hz); 0: none.
    pub telemetry_hz: f64,
    /// `None`: every sender the link admits.
    pub gcs_system_ids: Option<Vec<u8>>,
}

/// The validated signing keys of `[autopilot]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SigningSettings {
    pub key_file: std::path::PathBuf,
    /// The key itself (Debug prints nothing of it).
    pub key: crate::autopilot::signing::SigningKey,
    pub timestamp_file: std::path::PathBuf,
}

/// Reads and checks `autopilot.signing_key_file` (permissions and format) at load, so a bad key
/// is a config error before any traffic.
fn signing_settings(a: &AutopilotSection) -> Result<Option<SigningSettings>, MissionError> {
    use crate::autopilot::signing;
    let Some(key_file) = &a.signing_key_file else {
        if let Some(ts) = &a.signing_timestamp_file {
            return Err(invalid(
                "autopilot.signing_timestamp_file",
                format!("{ts:?}"),
                "needs autopilot.signing_key_file",
            ));
        }
        return Ok(None);
    };
    if key_file.trim().is_empty() {
        return Err(invalid(
            "autopilot.signing_key_file",
            "\"\"",
            "must name a file",
        ));
    }
    let key_file = std::path::PathBuf::from(key_file);
    let key = signing::load_key(&key_file).map_err(|e| MissionError::Load {
        path: "autopilot.signing_key_file".to_owned(),
        message: e.to_string(),
    })?;
    let timestamp_file = a
        .signing_timestamp_file
        .as_ref()
        .map_or_else(|| signing::default_timestamp_path(&key_file), Into::into);
    Ok(Some(SigningSettings {
        key_file,
        key,
        timestamp_file,
    }))
}

/// The validated `[uwb]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct UwbSettings {
    pub port: String,
    pub baud: Option<u32>,
    pub protocol: crate::uwb::Protocol,
    pub anchor_id: crate::uwb::PeerId,
    /// `uwb.range_bias_m`: subtracted from every range to the anchor where it is read.
    pub range_bias_m: f64,
}

/// `on_docked` may not be "rtl": the vehicle is where it was sent, next to the beacon.
fn docked_action(value: Option<EndAction>) -> Result<EndAction, MissionError> {
    match value.unwrap_or(EndAction::Hold) {
        EndAction::ReturnToLaunch => Err(invalid(
            "service.on_docked",
            "rtl",
            "must be \"hold\" or \"land\"",
        )),
        action => Ok(action),
    }
}

/// Long enough for a late-converging estimate to move the vehicle closer after "docked", short
/// enough that the autopilot's own hold soon takes over from a companion that may fail.
const DEFAULT_DOCKED_HOLD_AFTER_S: f64 = 10.0;

/// A take-off to a few metres takes PX4 and ArduCopter 5–15 s; a minute covers slow climbs and
/// retried commands, and bounds an engage that cannot succeed.
const DEFAULT_ENGAGE_TIMEOUT_S: f64 = 60.0;
/// Well above the few decimetres an altitude estimate drifts on the ground with motors spinning,
/// well below any docking altitude.
const DEFAULT_MIN_ENGAGE_ALTITUDE_M: f64 = 1.0;
/// What a ground station's live plot needs, at a cost too small to measure (README
/// "Performance").
const DEFAULT_TELEMETRY_HZ: f64 = 5.0;
/// Long enough to see a take-off climb end, short against a mission.
const DEFAULT_AIRBORNE_HOLD_S: f64 = 1.0;

/// `autopilot.url` parsed fully at load, so a typo is an error now rather than a link that
/// retries forever: `udpin:`/`udpout:`/`udpbcast:`/`tcpin:`/`tcpout:` need `host:port` with a
/// port in 1..=65535 (0 for `udpin:`/`tcpin:` is refused too: the autopilot must know where to
/// send), `serial:` needs `device:baud`.
pub fn check_link_url(url: &str) -> Result<(), MissionError> {
    let fail = |why: &str| Err(invalid("autopilot.url", url, why));
    let Some((scheme, rest)) = url.split_once(':') else {
        return fail(
            "must be SCHEME:ADDRESS, e.g. udpin:0.0.0.0:14540 or serial:/dev/ttyAMA0:921600",
        );
    };
    match scheme {
        "udpin" | "udpout" | "udpbcast" | "tcpin" | "tcpout" => {
            let Some((host, port)) = rest.rsplit_once(':') else {
                return fail("needs HOST:PORT after the scheme");
            };
            let host = host.trim_start_matches('[').trim_end_matches(']');
            if host.is_empty() || host.chars().any(char::is_whitespace) {
                return fail("has an empty or malformed host");
            }
            match port.parse::<u16>() {
                Ok(p) if p > 0 => Ok(()),
                _ => fail("has a port that is not 1..=65535"),
            }
        }
        "serial" => {
            let Some((device, baud)) = rest.rsplit_once(':') else {
                return fail("needs DEVICE:BAUD after serial:");
            };
            match baud.parse::<u32>() {
                Ok(b) if b > 0 && !device.is_empty() => Ok(()),
                _ => fail("needs a device and a baud rate > 0 (serial:/dev/ttyAMA0:921600)"),
            }
        }
        _ => fail("must start with udpin:, udpout:, udpbcast:, tcpin:, tcpout: or serial:"),
    }
}

pub(super) fn service_settings(file: &MissionFile) -> Result<ServiceSettings, MissionError> {
    service_settings_from(&file.autopilot, file.uwb.as_ref(), &file.service)
}

/// Validates the `[autopilot]`, `[uwb]` and `[service]` sections (formation missions build one
/// set per agent from the shared sections and the agent's own).
/// The validated `[uwb]` section; `None` without a tag port.
fn uwb_settings(uwb: Option<&UwbSection>) -> Result<Option<UwbSettings>, MissionError> {
    let range_bias_m = known_range_bias(uwb)?;
    let Some((u, port)) = uwb.and_then(|u| u.port.as_ref().map(|port| (u, port))) else {
        return Ok(None);
    };
    let protocol = u.protocol.map_or(crate::uwb::Protocol::Nlink, |p| p.0);
    if port.trim().is_empty() {
        return Err(invalid("uwb.port", "\"\"", "must name a serial device"));
    }
    Ok(Some(UwbSettings {
        port: port.clone(),
        baud: u.baud,
        protocol,
        anchor_id: crate::uwb::PeerId(u.anchor_id.unwrap_or(0)),
        range_bias_m,
    }))
}

/// `value` if it is finite and ≥ 0 (the error names `key`).
fn at_least_zero(key: &str, value: f64) -> Result<f64, MissionError> {
    non_negative(key, value).map(|()| value)
}

pub fn service_settings_from(
    a: &AutopilotSection,
    uwb: Option<&UwbSection>,
    s: &ServiceSection,
) -> Result<ServiceSettings, MissionError> {
    let url = a
        .url
        .clone()
        .unwrap_or_else(|| "udpin:0.0.0.0:14540".to_owned());
    check_link_url(&url)?;
    let autopilot = a.kind.unwrap_or(AutopilotChoice::Detect);
    let vehicle_system_id = a
        .system_id
        .map_or(Some(SystemId::DEFAULT), VehicleSystem::id);
    let system_id = vehicle_system_id.unwrap_or(SystemId::DEFAULT);
    let signing = signing_settings(a)?;
    let uwb = uwb_settings(uwb)?;
    let engage = s.engage.unwrap_or(Engage::Pilot);
    let takeoff_alt_m = positive("service.takeoff_alt_m", s.takeoff_alt_m.unwrap_or(2.5))?;
    let altitude_m = positive("service.altitude_m", s.altitude_m.unwrap_or(takeoff_alt_m))?;
    let anchor_altitude_m = s.anchor_altitude_m.unwrap_or(0.0);
    if !anchor_altitude_m.is_finite() {
        return Err(invalid(
            "service.anchor_altitude_m",
            anchor_altitude_m,
            "must be finite",
        ));
    }
    Ok(ServiceSettings {
        url,
        autopilot,
        system_id,
        vehicle_system_id,
        vehicle_component_id: a.component_id.unwrap_or(SystemId::DEFAULT),
        signing,
        uwb,
        engage,
        takeoff_alt_m,
        altitude_m,
        anchor_altitude_m,
        on_docked: docked_action(s.on_docked)?,
        on_abort: s.on_abort.unwrap_or(EndAction::Hold),
        landing: landing_settings(s)?,
        uwb_timeout_s: positive("service.uwb_timeout_s", s.uwb_timeout_s.unwrap_or(0.5))?,
        position_timeout_s: positive(
            "service.position_timeout_s",
            s.position_timeout_s.unwrap_or(0.5),
        )?,
        link_timeout_s: positive("service.link_timeout_s", s.link_timeout_s.unwrap_or(3.0))?,
        max_distance_m: positive("service.max_distance_m", s.max_distance_m.unwrap_or(50.0))?,
        mission_timeout_s: positive(
            "service.mission_timeout_s",
            s.mission_timeout_s.unwrap_or(600.0),
        )?,
        hold_limit_s: positive("service.hold_limit_s", s.hold_limit_s.unwrap_or(5.0))?,
        engage_timeout_s: positive(
            "service.engage_timeout_s",
            s.engage_timeout_s.unwrap_or(DEFAULT_ENGAGE_TIMEOUT_S),
        )?,
        min_engage_altitude_m: positive(
            "service.min_engage_altitude_m",
            s.min_engage_altitude_m
                .unwrap_or(DEFAULT_MIN_ENGAGE_ALTITUDE_M),
        )?,
        airborne_hold_s: positive(
            "service.airborne_hold_s",
            s.airborne_hold_s.unwrap_or(DEFAULT_AIRBORNE_HOLD_S),
        )?,
        docked_threshold_m: positive(
            "service.docked_threshold_m",
            s.docked_threshold_m.unwrap_or(DEFAULT_DOCKED_THRESHOLD_M),
        )?,
        docked_hold_s: positive(
            "service.docked_hold_s",
            s.docked_hold_s.unwrap_or(DEFAULT_DOCKED_HOLD_S),
        )?,
        docked_hold_after_s: at_least_zero(
            "service.docked_hold_after_s",
            s.docked_hold_after_s.unwrap_or(DEFAULT_DOCKED_HOLD_AFTER_S),
        )?,
        log_dir: s.log_dir.as_ref().map(std::path::PathBuf::from),
        telemetry_hz: at_least_zero(
            "service.telemetry_hz",
            s.telemetry_hz.unwrap_or(DEFAULT_TELEMETRY_HZ),
        )?,
        gcs_system_ids: s.gcs_system_ids.clone(),
    })
}
