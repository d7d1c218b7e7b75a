//! Mission files: TOML → [`MissionFile`] (serde DTO, unknown keys rejected) → [`Mission`]
//! (validated domain types). Validation happens once, here; nothing else reads configuration.
//!
//! Key names follow the paper's symbols: `offset_m` is x*, `period_s` is T, `max_speed_m_s` is
//! U, `gains.gamma/beta/c` are γ, β, C, `excitation.period_steps` is a, `triggers.count` is n̄;
//! `[sim]` holds the world the vehicle cannot see (p*, p₀, noise) and is read only by simulation.

use std::path::Path;

use serde::Deserialize;

use crate::docking::{
    DockingParams, EstimatorParams, ExcitationParams, GainError, Gains, RankFailureAction,
    RobustParams, Shaping, SurveyParams, TriggerParams, TriggerPolicy,
};
use crate::geometry::{Dimension, Ned};
use crate::plant::{PlantParams, PositionErrorParams, RangeModelParams};

/// Why a mission file was not accepted. Messages are one line and name the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    #[error("{path}: {message}")]
    Load { path: String, message: String },
    #[error("{key} = {value}: {reason}")]
    Invalid {
        key: String,
        value: String,
        reason: String,
    },
}

fn invalid(key: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> MissionError {
    MissionError::Invalid {
        key: key.to_owned(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// The TOML document as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionFile {
    pub mission: MissionSection,
    #[serde(default)]
    pub estimator: EstimatorSection,
    pub gains: GainsSection,
    pub excitation: ExcitationSection,
    #[serde(default)]
    pub triggers: TriggersSection,
    #[serde(default)]
    pub sim: Option<SimSection>,
    #[serde(default)]
    pub autopilot: AutopilotSection,
    #[serde(default)]
    pub uwb: Option<UwbSection>,
    #[serde(default)]
    pub service: ServiceSection,
}

/// `[autopilot]`: how `rangedock run` reaches the flight controller.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AutopilotSection {
    /// Connection URL; default `udpin:0.0.0.0:14540` (PX4's onboard link).
    #[serde(default)]
    pub url: Option<String>,
    /// "auto" (from HEARTBEAT, default), "px4" or "ardupilot".
    #[serde(default)]
    pub kind: Option<AutopilotChoice>,
    /// The vehicle's MAVLink system id, which rangedock also uses as its own (a companion
    /// shares its vehicle's id); default 1, both stacks' default (PX4 `MAV_SYS_ID`, ArduPilot
    /// `SYSID_THISMAV`). Only that system is obeyed, and a `udpin` link pins only its
    /// heartbeat's sender. `"first-heard"`: rangedock calls itself 1 and pins the first
    /// autopilot heartbeat's system, whoever sends it (warned at start).
    #[serde(default)]
    pub system_id: Option<VehicleSystem>,
    /// The autopilot's component id; default 1 (MAV_COMP_ID_AUTOPILOT1, both stacks' flight
    /// controller). Vehicle state and acks from any other component are ignored.
    #[serde(default)]
    pub component_id: Option<SystemId>,
    /// MAVLink 2 signing: a file holding the 32-byte secret (32 raw bytes, or 64 hex digits
    /// and at most one newline), mode 0600 or 0400. Unset: no signing.
    #[serde(default)]
    pub signing_key_file: Option<String>,
    /// Where the signing timestamp is persisted; default `<signing_key_file>.timestamp`.
    #[serde(default)]
    pub signing_timestamp_file: Option<String>,
}

/// `[uwb]`: the tag.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UwbSection {
    /// Serial device, e.g. "/dev/ttyUSB0". A section without it configures no tag (a simulated
    /// mission may still give `range_bias_m`).
    #[serde(default)]
    pub port: Option<String>,
    /// Baud rate; default the protocol's usual one.
    #[serde(default)]
    pub baud: Option<u32>,
    /// "nlink" (default), "dwm1001-shell", "dwm1001-tlv" or "text".
    #[serde(default)]
    pub protocol: Option<ProtocolName>,
    /// The landmark's anchor id as the tag reports it; default 0.
    #[serde(default)]
    pub anchor_id: Option<u32>,
    /// Known constant bias of the ranges to the anchor (m), e.g. from `rangedock uwb
    /// --calibrate-at-m`: subtracted from every range before anything uses it; default 0.
    #[serde(default)]
    pub range_bias_m: Option<f64>,
}

/// Largest |bias| accepted for `uwb.range_bias_m` and `sim.range_bias_m` (m); defined with the
/// calibration that measures it.
pub use crate::uwb::calibrate::MAX_RANGE_BIAS_M;

/// A range bias: finite and within ±[`MAX_RANGE_BIAS_M`].
fn range_bias(key: &str, value: f64) -> Result<f64, MissionError> {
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
fn known_range_bias(uwb: Option<&UwbSection>) -> Result<f64, MissionError> {
    range_bias(
        "uwb.range_bias_m",
        uwb.and_then(|u| u.range_bias_m).unwrap_or(0.0),
    )
}

/// `[service]`: how `rangedock run` flies the mission.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ServiceSection {
    /// "pilot" (default: the pilot engages OFFBOARD/GUIDED; never arm on our own) or "auto".
    #[serde(default)]
    pub engage: Option<Engage>,
    /// Take-off altitude for engage = "auto" (m above home); default 2.5.
    #[serde(default)]
    pub takeoff_alt_m: Option<f64>,
    /// 2-D missions: flight altitude held by a vertical P-controller (m above the EKF origin);
    /// default takeoff_alt_m.
    #[serde(default)]
    pub altitude_m: Option<f64>,
    /// The anchor's altitude above the EKF origin (m); default 0. Its vertical separation is
    /// removed from the 3-D range before the 2-D law uses it.
    #[serde(default)]
    pub anchor_altitude_m: Option<f64>,
    /// "hold" (default) or "land".
    #[serde(default)]
    pub on_docked: Option<EndAction>,
    /// "hold" (default), "land" or "rtl".
    #[serde(default)]
    pub on_abort: Option<EndAction>,
    /// A range older than this stops the vehicle (s); default 0.5.
    #[serde(default)]
    pub uwb_timeout_s: Option<f64>,
    /// A position older than this stops the vehicle (s); default 0.5.
    #[serde(default)]
    pub position_timeout_s: Option<f64>,
    /// No HEARTBEAT for this long = link lost (s); default 3.
    #[serde(default)]
    pub link_timeout_s: Option<f64>,
    /// Geofence: distance from the engage point (m); default 50.
    #[serde(default)]
    pub max_distance_m: Option<f64>,
    /// Abort if not docked this long after engaging (s); default 600.
    #[serde(default)]
    pub mission_timeout_s: Option<f64>,
    /// engage = "auto": abort if the vehicle is not engaged (armed, airborne, OFFBOARD/GUIDED)
    /// this long after the first engage command (s); default 60.
    #[serde(default)]
    pub engage_timeout_s: Option<f64>,
    /// How long (s) the service may hold the vehicle on a stale or stuck input (range,
    /// position, link) before it ends the mission with `on_abort`; default 5.
    #[serde(default)]
    pub hold_limit_s: Option<f64>,
    /// Airborne, for engaging, needs at least this altitude (m above the EKF origin) when the
    /// autopilot sends no landed state; default 1.
    #[serde(default)]
    pub min_engage_altitude_m: Option<f64>,
    /// … and to be airborne and settled (not climbing) this long (s); default 1.
    #[serde(default)]
    pub airborne_hold_s: Option<f64>,
    /// Docked when ξ stays below this (m) …; default 0.15.
    #[serde(default)]
    pub docked_threshold_m: Option<f64>,
    /// … for this long (s); default 3.
    #[serde(default)]
    pub docked_hold_s: Option<f64>,
    /// `on_docked = "hold"`: how long (s) rangedock itself holds the vehicle on the docking
    /// point as it keeps estimating it, before the autopilot's own hold takes over (PX4 Hold,
    /// ArduCopter BRAKE); default 10, 0 hands over at once. A pilot who takes the vehicle
    /// meanwhile ends it.
    #[serde(default)]
    pub docked_hold_after_s: Option<f64>,
    /// Directory for the step log and the telemetry log; default none (no records).
    #[serde(default)]
    pub log_dir: Option<String>,
}

/// Parses the closed set of names of a mission enum, with a message listing them.
macro_rules! named_choice {
    ($type:ident { $($name:literal => $variant:ident),+ $(,)? }) => {
        impl TryFrom<String> for $type {
            type Error = String;

            fn try_from(name: String) -> Result<Self, String> {
                match name.as_str() {
                    $($name => Ok($type::$variant),)+
                    other => Err(format!(
                        "\"{other}\" is not one of {}",
                        [$(concat!("\"", $name, "\"")),+].join(", ")
                    )),
                }
            }
        }
    };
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

/// How the mission is engaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum Engage {
    /// The pilot switches to OFFBOARD/GUIDED; the service never arms.
    Pilot,
    /// The service sets the mode, arms and takes off (SITL and tests).
    Auto,
}
named_choice!(Engage { "pilot" => Pilot, "auto" => Auto });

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

/// A TOML file's contents already read, as a configuration source that parses them as
/// `config::File` does when it reads the file: the UTF-8 byte-order mark skipped, invalid UTF-8
/// replaced, and values and errors located at the path relative to the working directory.
#[derive(Debug, Clone)]
struct ReadFile {
    uri: String,
    text: String,
}

impl ReadFile {
    fn new(path: &Path, contents: &[u8]) -> Self {
        let cwd = std::env::current_dir().ok();
        let absolute = match &cwd {
            Some(base) if !path.is_absolute() => base.join(path),
            _ => path.to_owned(),
        };
        let uri = cwd
            .and_then(|base| pathdiff::diff_paths(&absolute, base))
            .unwrap_or(absolute);
        let contents = contents.strip_prefix(b"\xef\xbb\xbf").unwrap_or(contents);
        Self {
            uri: uri.to_string_lossy().into_owned(),
            text: String::from_utf8_lossy(contents).into_owned(),
        }
    }
}

impl config::Source for ReadFile {
    fn clone_into_box(&self) -> Box<dyn config::Source + Send + Sync> {
        Box::new(self.clone())
    }

    fn collect(&self) -> Result<config::Map<String, config::Value>, config::ConfigError> {
        use config::Format;
        let uri = Some(self.uri.clone());
        config::FileFormat::Toml
            .parse(uri.as_ref(), &self.text)
            .map_err(|cause| config::ConfigError::FileParse { uri, cause })
    }
}

/// A mission file that group or others may write could be edited into steering the vehicle
/// elsewhere: refused, naming the file, its mode and the fix.
pub fn check_mission_file_mode(path: &Path) -> Result<(), MissionError> {
    use std::os::unix::fs::PermissionsExt;
    let Ok(meta) = std::fs::metadata(path) else {
        return Ok(()); // A missing file is reported by the loader.
    };
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(MissionError::Load {
            path: path.display().to_string(),
            message: format!(
                "the mission file has mode {mode:04o}, writable by group or others; run `chmod go-w {}` (e.g. `chmod 644` or `chmod 600`)",
                path.display()
            ),
        });
    }
    Ok(())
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

fn service_settings(file: &MissionFile) -> Result<ServiceSettings, MissionError> {
    service_settings_from(&file.autopilot, file.uwb.as_ref(), &file.service)
}

/// Validates the `[autopilot]`, `[uwb]` and `[service]` sections (formation missions build one
/// set per agent from the shared sections and the agent's own).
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
    let vehicle_system_id = match a.system_id {
        None => Some(SystemId::DEFAULT),
        Some(VehicleSystem::Id(id)) => Some(id),
        Some(VehicleSystem::FirstHeard) => None,
    };
    let system_id = vehicle_system_id.unwrap_or(SystemId::DEFAULT);
    let signing = signing_settings(a)?;
    let range_bias_m = known_range_bias(uwb)?;
    let uwb = match uwb.and_then(|u| u.port.as_ref().map(|port| (u, port))) {
        None => None,
        Some((u, port)) => {
            let protocol = u.protocol.map_or(crate::uwb::Protocol::Nlink, |p| p.0);
            if port.trim().is_empty() {
                return Err(invalid("uwb.port", "\"\"", "must name a serial device"));
            }
            Some(UwbSettings {
                port: port.clone(),
                baud: u.baud,
                protocol,
                anchor_id: crate::uwb::PeerId(u.anchor_id.unwrap_or(0)),
                range_bias_m,
            })
        }
    };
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
            s.docked_threshold_m.unwrap_or(0.15),
        )?,
        docked_hold_s: positive("service.docked_hold_s", s.docked_hold_s.unwrap_or(3.0))?,
        docked_hold_after_s: {
            let hold_s = s.docked_hold_after_s.unwrap_or(DEFAULT_DOCKED_HOLD_AFTER_S);
            non_negative("service.docked_hold_after_s", hold_s)?;
            hold_s
        },
        log_dir: s.log_dir.as_ref().map(std::path::PathBuf::from),
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum MissionMode {
    /// Single-vehicle relative docking (Sec. III).
    #[default]
    Docking,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSection {
    #[serde(default)]
    pub mode: MissionMode,
    /// n: 2 or 3.
    pub dimension: u8,
    /// x* (m, local NED north/east[/down]).
    pub offset_m: Vec<f64>,
    /// T (s).
    pub period_s: f64,
    /// U (m/s).
    pub max_speed_m_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// The paper's adaptive estimator (8), unchanged.
    Paper,
    /// The engineered estimator (`docking::robust`), the default for new missions.
    #[default]
    Robust,
    /// Survey pattern, robust fit, then fly (`docking::survey`).
    Survey,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct EstimatorSection {
    /// "robust" (default), "paper" or "survey".
    #[serde(default)]
    pub kind: EstimatorKind,
    /// q̂₀ (m); default 0 as in Sec. V. Paper only.
    #[serde(default)]
    pub initial_q_hat_m: Option<Vec<f64>>,
    /// Assumed range noise std (m); robust and survey. Default 0.1.
    #[serde(default)]
    pub range_std_m: Option<f64>,
    /// Assumed short-term position-estimate error std (m); robust. Default 0.03.
    #[serde(default)]
    pub position_std_m: Option<f64>,
    /// Assumed position-estimate drift (m/√s); robust. Default 0.005.
    #[serde(default)]
    pub drift_m_per_sqrt_s: Option<f64>,
    /// Innovation gate (standard deviations); robust. Default 3.5.
    #[serde(default)]
    pub gate_sigma: Option<f64>,
    /// Prior std of a constant range bias estimated online (m); robust. Default 0 (off).
    #[serde(default)]
    pub range_bias_std_m: Option<f64>,
    /// Std below which the initial fit is accepted (m); robust. Default 1.0.
    #[serde(default)]
    pub init_max_std_m: Option<f64>,
    /// Minimum spread of the acquisition positions, in residual standard deviations, before the
    /// initial fit is trusted; robust. Default 3.
    #[serde(default)]
    pub init_min_spread_sigmas: Option<f64>,
    /// κ: excitation bounded by κ × the estimate's std; robust. Default 1.0.
    #[serde(default)]
    pub excitation_uncertainty_gain: Option<f64>,
    /// 3-D acquisition helix radius (m); robust. Default 1.
    #[serde(default)]
    pub acquisition_radius_m: Option<f64>,
    /// Survey pattern radius (m). Default 2.
    #[serde(default)]
    pub survey_radius_m: Option<f64>,
    /// Survey pattern turns. Default 1.
    #[serde(default)]
    pub survey_turns: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ShapingKind {
    #[default]
    Identity,
    Tanh,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsSection {
    /// γ, Γ = γI.
    pub gamma: f64,
    /// β (1/s).
    pub beta: f64,
    /// C (1/s).
    pub c: f64,
    /// f of (10): "identity" (default) or "tanh".
    #[serde(default)]
    pub shaping: ShapingKind,
    /// s in f(x) = s·tanh(x/s) (m); only with shaping = "tanh". Default 1 m.
    #[serde(default)]
    pub tanh_scale_m: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExcitationSection {
    /// a.
    pub period_steps: u32,
    /// ρ₀, default [1, 0].
    #[serde(default)]
    pub rho0: Option<Vec<f64>>,
    /// b₁, default 1 (3-D only).
    #[serde(default)]
    pub b1: Option<f64>,
    /// b₂, default 1 (3-D only).
    #[serde(default)]
    pub b2: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    Initial,
    #[default]
    Spaced,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RankFailureKind {
    #[default]
    Report,
    Retrigger,
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TriggersSection {
    /// n̄ ≥ n; default n.
    #[serde(default)]
    pub count: Option<u32>,
    /// "spaced" (default) or "initial".
    #[serde(default)]
    pub policy: PolicyKind,
    /// Steps between triggers for "spaced"; default a/4.
    #[serde(default)]
    pub spacing_steps: Option<u32>,
    /// Threshold of the estimated rank check, in (0, 1); default 0.001.
    #[serde(default)]
    pub min_conditioning: Option<f64>,
    /// "report" (default) or "retrigger".
    #[serde(default)]
    pub on_rank_failure: RankFailureKind,
    /// Bound on re-triggers; default 4.
    #[serde(default)]
    pub max_retriggers: Option<u32>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// p*: landmark position (m, NED).
    pub landmark_m: Vec<f64>,
    /// p₀: start position (m, NED); default the origin.
    #[serde(default)]
    pub start_m: Option<Vec<f64>>,
    /// Std of additive Gaussian range noise (m); default 0.
    #[serde(default)]
    pub range_noise_std_m: f64,
    /// Std of additive Gaussian noise per axis on each measured displacement (m); default 0.
    #[serde(default)]
    pub odometry_noise_std_m: f64,
    /// Seed of every random draw; default 0.
    #[serde(default)]
    pub seed: u64,
    /// Simulated duration (s); default 600.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// "integrator" (the paper's plant (1), default) or "multicopter".
    #[serde(default)]
    pub plant: PlantKind,
    /// Multicopter velocity-tracking time constant (s); default 0.3.
    #[serde(default)]
    pub velocity_lag_s: Option<f64>,
    /// Multicopter acceleration limit (m/s²); default 3.
    #[serde(default)]
    pub max_accel_m_s2: Option<f64>,
    /// Constant bias of every range the simulated tag reports (m), as an uncalibrated tag has;
    /// default 0.
    #[serde(default)]
    pub range_bias_m: f64,
    /// Probability that a range sample is an NLOS outlier; default 0.
    #[serde(default)]
    pub outlier_probability: f64,
    /// Outlier excess range, uniform in [min, max] (m); default [1, 5].
    #[serde(default)]
    pub outlier_min_m: Option<f64>,
    #[serde(default)]
    pub outlier_max_m: Option<f64>,
    /// Tag sample rate (Hz); default one fresh sample per control period.
    #[serde(default)]
    pub range_rate_hz: Option<f64>,
    /// Position-estimate white error std (m); default 0.
    #[serde(default)]
    pub position_white_std_m: f64,
    /// Position-estimate Gauss–Markov error std (m); default 0.
    #[serde(default)]
    pub position_markov_std_m: f64,
    /// Gauss–Markov correlation time (s); default 2.
    #[serde(default)]
    pub position_markov_tau_s: Option<f64>,
    /// Position-estimate random-walk drift (m/√s); default 0.
    #[serde(default)]
    pub position_drift_m_per_sqrt_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PlantKind {
    #[default]
    Integrator,
    Multicopter,
}

/// The simulated world: what the vehicle cannot see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimWorld {
    /// p* (m, NED).
    pub landmark_m: Ned,
    /// p₀ (m, NED).
    pub start_m: Ned,
    /// Std of Gaussian range noise (m).
    pub range_noise_std_m: f64,
    /// Std of Gaussian noise added to each measured displacement, per axis (m) (Sec. V).
    pub odometry_noise_std_m: f64,
    pub seed: u64,
    pub duration_s: f64,
    pub plant: PlantParams,
    /// Constant bias of every simulated range (m).
    pub range_bias_m: f64,
    pub outlier_probability: f64,
    pub outlier_min_m: f64,
    pub outlier_max_m: f64,
    pub range_rate_hz: Option<f64>,
    pub position_error: PositionErrorParams,
}

impl SimWorld {
    /// The simulated tag's range model: this world's bias, noise, outliers and rate, no dropouts.
    pub fn range_model_params(&self) -> RangeModelParams {
        RangeModelParams {
            bias_m: self.range_bias_m,
            noise_std_m: self.range_noise_std_m,
            outlier_probability: self.outlier_probability,
            outlier_min_m: self.outlier_min_m,
            outlier_max_m: self.outlier_max_m,
            dropout_probability: 0.0,
            rate_hz: self.range_rate_hz,
        }
    }

    /// Checks the values that flags may override.
    pub fn validate(&self) -> Result<(), MissionError> {
        non_negative("sim.range_noise_std_m", self.range_noise_std_m)?;
        non_negative("sim.odometry_noise_std_m", self.odometry_noise_std_m)?;
        range_bias("sim.range_bias_m", self.range_bias_m)?;
        if !(0.0..=1.0).contains(&self.outlier_probability) {
            return Err(invalid(
                "sim.outlier_probability",
                self.outlier_probability,
                "must lie in [0, 1]",
            ));
        }
        non_negative("sim.outlier_min_m", self.outlier_min_m)?;
        if !(self.outlier_max_m.is_finite() && self.outlier_max_m >= self.outlier_min_m) {
            return Err(invalid(
                "sim.outlier_max_m",
                self.outlier_max_m,
                "must be finite and ≥ sim.outlier_min_m",
            ));
        }
        if let Some(rate) = self.range_rate_hz
            && !(rate.is_finite() && rate > 0.0)
        {
            return Err(invalid("sim.range_rate_hz", rate, "must be finite and > 0"));
        }
        let e = &self.position_error;
        non_negative("sim.position_white_std_m", e.white_std_m)?;
        non_negative("sim.position_markov_std_m", e.markov_std_m)?;
        non_negative("sim.position_drift_m_per_sqrt_s", e.drift_m_per_sqrt_s)?;
        if !(e.markov_tau_s.is_finite() && e.markov_tau_s > 0.0) {
            return Err(invalid(
                "sim.position_markov_tau_s",
                e.markov_tau_s,
                "must be finite and > 0",
            ));
        }
        if let PlantParams::Multicopter {
            velocity_lag_s,
            max_accel_m_s2,
            ..
        } = self.plant
        {
            if !(velocity_lag_s.is_finite() && velocity_lag_s > 0.0) {
                return Err(invalid(
                    "sim.velocity_lag_s",
                    velocity_lag_s,
                    "must be finite and > 0",
                ));
            }
            if !(max_accel_m_s2.is_finite() && max_accel_m_s2 > 0.0) {
                return Err(invalid(
                    "sim.max_accel_m_s2",
                    max_accel_m_s2,
                    "must be finite and > 0",
                ));
            }
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(invalid(
                "sim.duration_s",
                self.duration_s,
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// A validated mission.
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    pub docking: DockingParams,
    pub estimator: EstimatorParams,
    pub sim: Option<SimWorld>,
    pub service: ServiceSettings,
    /// `uwb.range_bias_m` (m): the known bias subtracted from every range, by the service where
    /// the tag is read and by the simulator, whether or not the mission names a tag port.
    pub range_bias_m: f64,
}

impl Mission {
    /// Reads and validates a mission file.
    pub fn load(path: &Path) -> Result<Self, MissionError> {
        Self::load_with_overrides(path, &[])
    }

    /// Reads a mission file, applies `key=value` overrides (dotted keys as in the file, e.g.
    /// `sim.outlier_probability=0.1`; values are TOML scalars or arrays), then validates the
    /// result as a whole, so an override is checked exactly like a value in the file.
    pub fn load_with_overrides(path: &Path, overrides: &[String]) -> Result<Self, MissionError> {
        let label = Self::check_file(path)?;
        let source = config::File::from(path).format(config::FileFormat::Toml);
        Self::build(source, overrides, label)
    }

    /// [`Self::load_with_overrides`] on the contents of the file at `path`, already read by the
    /// caller (which reads a mission file once): the same checks in the same order, and errors
    /// worded and located as when the loader reads the file itself.
    pub fn load_read_with_overrides(
        path: &Path,
        contents: &[u8],
        overrides: &[String],
    ) -> Result<Self, MissionError> {
        let label = Self::check_file(path)?;
        Self::build(ReadFile::new(path, contents), overrides, label)
    }

    /// The file's label for errors, once it is known to exist and to have a safe mode.
    fn check_file(path: &Path) -> Result<String, MissionError> {
        let label = path.display().to_string();
        if !path.is_file() {
            return Err(MissionError::Load {
                path: label,
                message: "no such file".to_owned(),
            });
        }
        check_mission_file_mode(path)?;
        Ok(label)
    }

    /// Parses and validates a mission from TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, MissionError> {
        Self::from_toml_with_overrides(text, &[])
    }

    /// [`Self::from_toml_str`] with `key=value` overrides, as [`Self::load_with_overrides`].
    pub fn from_toml_with_overrides(
        text: &str,
        overrides: &[String],
    ) -> Result<Self, MissionError> {
        let source = config::File::from_str(text, config::FileFormat::Toml);
        Self::build(source, overrides, "<string>".to_owned())
    }

    fn build<S>(source: S, overrides: &[String], label: String) -> Result<Self, MissionError>
    where
        S: config::Source + Send + Sync + 'static,
    {
        let load_error = |message: String| MissionError::Load {
            path: label.clone(),
            message,
        };
        let mut builder = config::Config::builder().add_source(source);
        for item in overrides {
            let (key, value) = parse_override(item)?;
            builder = builder
                .set_override(key.as_str(), value)
                .map_err(|e| load_error(e.to_string()))?;
        }
        let file: MissionFile = builder
            .build()
            .and_then(|c| c.try_deserialize())
            .map_err(|e| load_error(e.to_string()))?;
        Self::try_from(file)
    }

    pub fn dimension(&self) -> Dimension {
        self.docking.dimension
    }
}

/// Parses `key=value` where value is a TOML scalar or array.
fn parse_override(item: &str) -> Result<(String, config::Value), MissionError> {
    let Some((key, raw)) = item.split_once('=') else {
        return Err(invalid("--set", item, "expected KEY=VALUE"));
    };
    let key = key.trim();
    let document = format!("value = {}", raw.trim());
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&document) {
        Ok(mut table) => table.remove("value").unwrap_or(toml::Value::Boolean(false)),
        // A bare word is taken as a string: --set estimator.kind=paper.
        Err(_) => toml::Value::String(raw.trim().to_owned()),
    };
    Ok((key.to_owned(), toml_to_config(parsed)))
}

fn toml_to_config(value: toml::Value) -> config::Value {
    let kind = match value {
        toml::Value::String(s) => config::ValueKind::String(s),
        toml::Value::Integer(i) => config::ValueKind::I64(i),
        toml::Value::Float(f) => config::ValueKind::Float(f),
        toml::Value::Boolean(b) => config::ValueKind::Boolean(b),
        toml::Value::Array(items) => {
            config::ValueKind::Array(items.into_iter().map(toml_to_config).collect())
        }
        toml::Value::Datetime(d) => config::ValueKind::String(d.to_string()),
        toml::Value::Table(t) => {
            config::ValueKind::Table(t.into_iter().map(|(k, v)| (k, toml_to_config(v))).collect())
        }
    };
    config::Value::new(None, kind)
}

fn positive(key: &str, value: f64) -> Result<f64, MissionError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(invalid(key, value, "must be finite and > 0"))
    }
}

fn non_negative(key: &str, value: f64) -> Result<(), MissionError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "must be finite and ≥ 0"))
    }
}

fn format_vector(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| x.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

fn vector(key: &str, dimension: Dimension, components: &[f64]) -> Result<Ned, MissionError> {
    let v = dimension.vector_from(components).ok_or_else(|| {
        invalid(
            key,
            format_vector(components),
            format!(
                "has {} components, the mission dimension is {}",
                components.len(),
                dimension.n()
            ),
        )
    })?;
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(invalid(key, format_vector(components), "must be finite"))
    }
}

fn gain_error(e: GainError, file: &MissionFile) -> MissionError {
    let g = &file.gains;
    let m = &file.mission;
    let reason = e.to_string();
    match e {
        GainError::NonPositivePeriod { .. } => invalid("mission.period_s", m.period_s, reason),
        GainError::NonPositiveSpeed { .. } => {
            invalid("mission.max_speed_m_s", m.max_speed_m_s, reason)
        }
        GainError::NonPositiveGamma { .. } | GainError::Condition14 { .. } => {
            invalid("gains.gamma", g.gamma, reason)
        }
        GainError::NonPositiveC { .. } => invalid("gains.c", g.c, reason),
        GainError::Condition15Lower { .. } | GainError::Condition15Upper { .. } => {
            invalid("gains.beta", g.beta, reason)
        }
    }
}

/// The parameters of the selected estimator kind. Keys that belong to the other kinds are
/// accepted and ignored, so that one mission file can be flown with any kind
/// (`--set estimator.kind=paper`).
fn estimator_params(e: &EstimatorSection) -> Result<EstimatorParams, MissionError> {
    let range_std_m = match e.range_std_m {
        Some(v) => positive("estimator.range_std_m", v)?,
        None => 0.1,
    };
    match e.kind {
        EstimatorKind::Paper => Ok(EstimatorParams::Paper),
        EstimatorKind::Robust => {
            let d = RobustParams::default();
            let position_std_m = e.position_std_m.unwrap_or(d.position_std_m);
            non_negative("estimator.position_std_m", position_std_m)?;
            let drift = e.drift_m_per_sqrt_s.unwrap_or(d.drift_m_per_sqrt_s);
            non_negative("estimator.drift_m_per_sqrt_s", drift)?;
            let kappa = e
                .excitation_uncertainty_gain
                .unwrap_or(d.excitation_uncertainty_gain);
            non_negative("estimator.excitation_uncertainty_gain", kappa)?;
            Ok(EstimatorParams::Robust(RobustParams {
                range_std_m,
                position_std_m,
                drift_m_per_sqrt_s: drift,
                gate_sigma: positive("estimator.gate_sigma", e.gate_sigma.unwrap_or(d.gate_sigma))?,
                init_max_std_m: positive(
                    "estimator.init_max_std_m",
                    e.init_max_std_m.unwrap_or(d.init_max_std_m),
                )?,
                init_min_spread_sigmas: {
                    let v = e.init_min_spread_sigmas.unwrap_or(d.init_min_spread_sigmas);
                    non_negative("estimator.init_min_spread_sigmas", v)?;
                    v
                },
                excitation_uncertainty_gain: kappa,
                acquisition_radius_m: positive(
                    "estimator.acquisition_radius_m",
                    e.acquisition_radius_m.unwrap_or(d.acquisition_radius_m),
                )?,
                range_bias_std_m: {
                    let v = e.range_bias_std_m.unwrap_or(d.range_bias_std_m);
                    non_negative("estimator.range_bias_std_m", v)?;
                    if v > MAX_RANGE_BIAS_M {
                        return Err(invalid(
                            "estimator.range_bias_std_m",
                            v,
                            format!("must be ≤ {MAX_RANGE_BIAS_M} m"),
                        ));
                    }
                    v
                },
            }))
        }
        EstimatorKind::Survey => {
            let d = SurveyParams::default();
            Ok(EstimatorParams::Survey(SurveyParams {
                radius_m: positive(
                    "estimator.survey_radius_m",
                    e.survey_radius_m.unwrap_or(d.radius_m),
                )?,
                turns: positive("estimator.survey_turns", e.survey_turns.unwrap_or(d.turns))?,
                range_std_m,
                refit_every_steps: d.refit_every_steps,
            }))
        }
    }
}

impl TryFrom<MissionFile> for Mission {
    type Error = MissionError;

    fn try_from(file: MissionFile) -> Result<Self, Self::Error> {
        let m = &file.mission;
        let dimension = Dimension::try_from(m.dimension)
            .map_err(|_| invalid("mission.dimension", m.dimension, "must be 2 or 3"))?;
        let n = dimension.n();
        let offset_m = vector("mission.offset_m", dimension, &m.offset_m)?;
        let gains = Gains {
            gamma: file.gains.gamma,
            beta: file.gains.beta,
            c: file.gains.c,
            period_s: m.period_s,
            max_speed_m_s: m.max_speed_m_s,
        }
        .checked()
        .map_err(|e| gain_error(e, &file))?;

        let shaping = shaping(&file.gains)?;

        let excitation = excitation(&file.excitation, dimension)?;
        let a = excitation.period_steps;

        let triggers = triggers(&file.triggers, n, a)?;

        let initial_q_hat_m = match &file.estimator.initial_q_hat_m {
            Some(v) => vector("estimator.initial_q_hat_m", dimension, v)?,
            None => Ned::zeros(),
        };
        let estimator = estimator_params(&file.estimator)?;
        let service = service_settings(&file)?;
        let range_bias_m = known_range_bias(file.uwb.as_ref())?;

        let sim = file
            .sim
            .as_ref()
            .map(|s| sim_world(s, dimension))
            .transpose()?;

        Ok(Mission {
            docking: DockingParams {
                dimension,
                offset_m,
                gains,
                excitation,
                triggers,
                shaping,
                initial_q_hat_m,
            },
            estimator,
            sim,
            service,
            range_bias_m,
        })
    }
}

/// `[gains] shaping` and its scale: f in (10), Assumption III.1.
fn shaping(g: &GainsSection) -> Result<Shaping, MissionError> {
    let shaping = match g.shaping {
        ShapingKind::Identity => {
            if let Some(scale) = g.tanh_scale_m {
                return Err(invalid(
                    "gains.tanh_scale_m",
                    scale,
                    "only applies with gains.shaping = \"tanh\"",
                ));
            }
            Shaping::Identity
        }
        ShapingKind::Tanh => {
            let scale_m = g.tanh_scale_m.unwrap_or(1.0);
            if !(scale_m.is_finite() && scale_m > 0.0) {
                return Err(invalid(
                    "gains.tanh_scale_m",
                    scale_m,
                    "must be finite and > 0 (Assumption III.1)",
                ));
            }
            Shaping::Tanh { scale_m }
        }
    };
    Ok(shaping)
}

/// `[excitation]`: a, ρ₀, b₁, b₂ of (9) and Remark III.3.
fn excitation(
    e: &ExcitationSection,
    dimension: Dimension,
) -> Result<ExcitationParams, MissionError> {
    let a = e.period_steps;
    let min_a = if dimension == Dimension::Three { 6 } else { 4 };
    if a < min_a || !a.is_multiple_of(2) {
        return Err(invalid(
            "excitation.period_steps",
            a,
            format!(
                "a must be an even integer ≥ {min_a} (Remark III.3{})",
                if min_a == 6 {
                    "; in 3-D a = 4 gives σ spanning only a plane, violating Assumption III.2"
                } else {
                    ""
                }
            ),
        ));
    }
    let rho0_components = e.rho0.clone().unwrap_or_else(|| vec![1.0, 0.0]);
    let rho0 = match rho0_components.as_slice() {
        [r1, r2] if ((r1 * r1 + r2 * r2).sqrt() - 1.0).abs() < 1e-9 => [*r1, *r2],
        _ => {
            return Err(invalid(
                "excitation.rho0",
                format_vector(&rho0_components),
                "ρ₀ must have 2 components and ‖ρ₀‖ = 1 (Remark III.3)",
            ));
        }
    };
    let b1 = e.b1.unwrap_or(1.0);
    let b2 = e.b2.unwrap_or(1.0);
    if dimension == Dimension::Three {
        for (key, value) in [("excitation.b1", b1), ("excitation.b2", b2)] {
            if !(value.is_finite() && value != 0.0) {
                return Err(invalid(
                    key,
                    value,
                    "must be finite and ≠ 0 so that σ spans ℝ³ (Assumption III.2)",
                ));
            }
        }
        if b1 * b1 + b2 * b2 < 1.0 {
            return Err(invalid(
                "excitation.b1",
                b1,
                format!(
                    "b₁² + b₂² = {} < 1 lets ‖σ‖ exceed 1, violating Assumption III.2",
                    b1 * b1 + b2 * b2
                ),
            ));
        }
    } else if e.b1.is_some() || e.b2.is_some() {
        return Err(invalid(
            if e.b1.is_some() {
                "excitation.b1"
            } else {
                "excitation.b2"
            },
            e.b1.or(e.b2).unwrap_or_default(),
            "b₁, b₂ apply only to 3-D missions (Remark III.3)",
        ));
    }
    Ok(ExcitationParams {
        period_steps: a,
        rho0,
        b1,
        b2,
    })
}

/// `[triggers]`: n̄ of (12), the policy and the rank check.
fn triggers(t: &TriggersSection, n: usize, a: u32) -> Result<TriggerParams, MissionError> {
    let count = t.count.unwrap_or(n as u32);
    if (count as usize) < n {
        return Err(invalid(
            "triggers.count",
            count,
            format!("(12) requires n̄ ≥ n = {n}"),
        ));
    }
    let policy = match t.policy {
        PolicyKind::Initial => {
            if let Some(s) = t.spacing_steps {
                return Err(invalid(
                    "triggers.spacing_steps",
                    s,
                    "only applies with triggers.policy = \"spaced\"",
                ));
            }
            TriggerPolicy::Initial
        }
        PolicyKind::Spaced => {
            let spacing_steps = t.spacing_steps.unwrap_or((a / 4).max(1));
            if spacing_steps == 0 {
                return Err(invalid("triggers.spacing_steps", 0, "must be ≥ 1"));
            }
            TriggerPolicy::Spaced { spacing_steps }
        }
    };
    let min_conditioning = t.min_conditioning.unwrap_or(1e-3);
    if !(min_conditioning > 0.0 && min_conditioning < 1.0) {
        return Err(invalid(
            "triggers.min_conditioning",
            min_conditioning,
            "must lie in (0, 1)",
        ));
    }
    let on_rank_failure = match t.on_rank_failure {
        RankFailureKind::Report => {
            if let Some(r) = t.max_retriggers {
                return Err(invalid(
                    "triggers.max_retriggers",
                    r,
                    "only applies with triggers.on_rank_failure = \"retrigger\"",
                ));
            }
            RankFailureAction::Report
        }
        RankFailureKind::Retrigger => RankFailureAction::Retrigger {
            max_retriggers: t.max_retriggers.unwrap_or(4),
        },
    };
    Ok(TriggerParams {
        count: count as usize,
        policy,
        min_conditioning,
        on_rank_failure,
    })
}

/// `[sim]`: the offline world.
fn sim_world(s: &SimSection, dimension: Dimension) -> Result<SimWorld, MissionError> {
    let world = SimWorld {
        landmark_m: vector("sim.landmark_m", dimension, &s.landmark_m)?,
        start_m: match &s.start_m {
            Some(v) => vector("sim.start_m", dimension, v)?,
            None => Ned::zeros(),
        },
        range_noise_std_m: s.range_noise_std_m,
        odometry_noise_std_m: s.odometry_noise_std_m,
        seed: s.seed,
        duration_s: s.duration_s.unwrap_or(600.0),
        plant: match s.plant {
            PlantKind::Integrator => PlantParams::Integrator,
            PlantKind::Multicopter => PlantParams::Multicopter {
                velocity_lag_s: s.velocity_lag_s.unwrap_or(0.3),
                max_accel_m_s2: s.max_accel_m_s2.unwrap_or(3.0),
                max_speed_m_s: 12.0,
            },
        },
        range_bias_m: s.range_bias_m,
        outlier_probability: s.outlier_probability,
        outlier_min_m: s.outlier_min_m.unwrap_or(1.0),
        outlier_max_m: s.outlier_max_m.unwrap_or(5.0),
        range_rate_hz: s.range_rate_hz,
        position_error: PositionErrorParams {
            white_std_m: s.position_white_std_m,
            markov_std_m: s.position_markov_std_m,
            markov_tau_s: s.position_markov_tau_s.unwrap_or(2.0),
            drift_m_per_sqrt_s: s.position_drift_m_per_sqrt_s,
        },
    };
    world.validate()?;
    Ok(world)
}
