//! `rangedock init`: a commented starting mission for one autopilot and one UWB tag protocol,
//! valid as written (the loader accepts it), so a new user edits a few marked lines instead of
//! starting from the paper's Sec. V file.

use std::io::Write;
use std::path::Path;

use crate::mission::Mission;
use crate::uwb::Protocol;

/// The autopilot a mission is written for (`rangedock init --autopilot`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Autopilot {
    Px4,
    #[value(name = "ardupilot", alias = "arducopter")]
    ArduPilot,
}

/// Why `init` did not write the file.
#[derive(Debug, thiserror::Error)]
pub enum InitError {
    #[error("{0} exists; pass --force to overwrite it")]
    Exists(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// The template did not pass the loader: a bug in this module.
    #[error("internal error: the generated mission does not load: {0}")]
    Invalid(String),
}

fn autopilot_section(autopilot: Autopilot) -> &'static str {
    match autopilot {
        Autopilot::Px4 => {
            r#"[autopilot]
# PX4 sends MAVLink to the companion computer over UDP (mavlink-router, or PX4's own
# `mavlink start -o 14540`). For a serial TELEM port use "serial:/dev/ttyAMA0:921600".
url = "udpin:0.0.0.0:14540"                 # connection URL: udpin:/udpout:/tcpin:/tcpout:HOST:PORT or serial:DEVICE:BAUD
kind = "px4"                                # px4, ardupilot or auto (detected from HEARTBEAT)
system_id = 1                               # the vehicle's system id (also ours); only it is obeyed
"#
        }
        Autopilot::ArduPilot => {
            r#"[autopilot]
# ArduPilot on a TELEM port wired to the companion computer (e.g. SERIAL2_PROTOCOL = 2 for
# MAVLink 2, SERIAL2_BAUD = 921). Through mavlink-router use "udpin:0.0.0.0:14550" instead.
url = "serial:/dev/ttyAMA0:921600"          # connection URL: serial:DEVICE:BAUD or udpin:/udpout:/tcpin:/tcpout:HOST:PORT
kind = "ardupilot"                          # px4, ardupilot or auto (detected from HEARTBEAT)
system_id = 1                               # the vehicle's system id (also ours); only it is obeyed
"#
        }
    }
}

fn uwb_section(protocol: Protocol) -> String {
    let (port, what, anchor) = match protocol {
        Protocol::Nlink => (
            "/dev/ttyUSB0",
            "Nooploop LinkTrack in NLink mode (NodeFrame2/TagFrame0)",
            "the anchor's node id as the LinkTrack reports it",
        ),
        Protocol::Dwm1001Shell => (
            "/dev/ttyACM0",
            "Qorvo/Decawave DWM1001 shell output (`les`)",
            "the anchor's 16-bit short address (hex is fine, e.g. 0x1c2d)",
        ),
        Protocol::Dwm1001Tlv => (
            "/dev/ttyACM0",
            "Qorvo/Decawave DWM1001 TLV API (dwm_loc_get)",
            "the anchor's 16-bit short address (hex is fine, e.g. 0x1c2d)",
        ),
        Protocol::Text => (
            "/dev/ttyUSB0",
            "text lines of DW1000 / TREK1000 style firmware",
            "the anchor's index or address as the firmware prints it",
        ),
    };
    format!(
        r#"[uwb]
# The tag on the drone: {what}.
# Wire it, then run `rangedock uwb --port {port} --protocol {name}`
# first: it shows the ids and ranges the tag reports.
port = "{port}"                       # serial device of the tag (CHANGE ME to yours)
protocol = "{name}"{pad}# nlink, dwm1001-shell, dwm1001-tlv or text
baud = {baud}{bpad}# serial speed (bit/s); {baud} is this protocol's usual one
anchor_id = 0                               # {anchor} (CHANGE ME)
"#,
        name = protocol.name(),
        pad = " ".repeat(44usize.saturating_sub(13 + protocol.name().len())),
        baud = protocol.default_baud(),
        bpad = " ".repeat(44usize.saturating_sub(7 + protocol.default_baud().to_string().len())),
    )
}

fn service_section(autopilot: Autopilot) -> String {
    let mode = match autopilot {
        Autopilot::Px4 => "OFFBOARD",
        Autopilot::ArduPilot => "GUIDED",
    };
    format!(
        r#"[service]
# How `rangedock run` flies. With engage = "pilot" the pilot takes off, then switches to
# {mode}; rangedock never arms. Switching out of {mode} or disarming stops rangedock at
# once (failsafe pilot_override).
engage = "pilot"                            # pilot (real vehicles) or auto (set mode, arm, take off: SITL only)
takeoff_alt_m = 2.5                         # take-off altitude for engage = "auto" (m above home)
altitude_m = 2.5                            # 2-D missions: altitude held while docking (m above the EKF origin)
anchor_altitude_m = 0.0                     # the anchor's height above the EKF origin (m); removed from 2-D ranges
on_docked = "hold"                          # once docked: hold or land
on_abort = "hold"                           # on a failsafe that ends the mission: hold, land or rtl
uwb_timeout_s = 0.5                         # a range older than this stops the vehicle (s)
position_timeout_s = 0.5                    # a local position older than this stops the vehicle (s)
link_timeout_s = 3.0                        # no HEARTBEAT for this long = link lost (s)
max_distance_m = 30.0                       # geofence: farthest allowed from the engage point (m)
mission_timeout_s = 600.0                   # abort if not docked this long after engaging (s)
docked_threshold_m = 0.15                   # docked when ξ, the law's error indicator, stays below this (m) ...
docked_hold_s = 3.0                         # ... for this long (s)
docked_hold_after_s = 10.0                  # on_docked = "hold": rangedock holds the docking point this long, then PX4 Hold / ArduCopter BRAKE (s)
landing = "precision"                       # on_docked = "land": on the estimate (LANDING_TARGET to the autopilot's precision landing, or rangedock's own descent); "plain": LAND where it docked
landing_handover_alt_m = 0.5                # rangedock's own descent: LAND below this height (m above the EKF origin)
landing_descent_m_s = 0.3                   # rangedock's own descent: its speed (m/s)
log_dir = "/var/lib/rangedock"              # step log + tlog directory (the systemd unit's StateDirectory)
"#
    )
}

/// The mission text for `autopilot` and the tag `protocol` (2-D, robust estimator).
pub fn template(autopilot: Autopilot, protocol: Protocol) -> String {
    let header = format!(
        r#"# rangedock mission: {ap} autopilot, {tag} UWB tag, 2-D docking (north/east; the service
# holds the altitude). Written by `rangedock init`; check it with
#   rangedock check --config THIS_FILE
# and try it offline with `rangedock simulate` after adding a [sim] section (see config/).
# Lines marked CHANGE ME depend on your hardware. Units are in the key names: _m metres,
# _s seconds, _m_s metres per second. Frames are local NED: north, east, down.

[mission]
mode = "docking"                            # single-vehicle relative docking to one UWB anchor
dimension = 2                               # n: 2 (north, east) or 3 (north, east, down; vectors get 3 values)
offset_m = [3.0, 0.0]                       # x*: where to dock, relative to the anchor (m, north/east) (CHANGE ME)
period_s = 0.1                              # T: control period (s); ranges should arrive at least this often
max_speed_m_s = 0.5                         # U: the speed bound of every setpoint (m/s)

[estimator]
kind = "robust"                             # robust (recommended), paper (the paper's law (8)) or survey
range_std_m = 0.1                           # expected UWB range noise, one std (m)
position_std_m = 0.03                       # expected short-term error of the autopilot's position (m)
drift_m_per_sqrt_s = 0.005                  # expected drift of the autopilot's position (m/√s)
gate_sigma = 3.5                            # ranges off by more than this many std are rejected (NLOS)

[gains]
gamma = 10.0                                # γ, Γ = γI: the estimator gain in (8); needs γ(TU)² < 2, condition (14)
beta = 2.0                                  # β in the controller (10) (1/s); needs C < β < 1/T, condition (15)
c = 1.0                                     # C in the controller (10) (1/s)

[excitation]
period_steps = 36                           # a: the excitation turns once every a periods (a·T = 3.6 s)

[triggers]
policy = "spaced"                           # spaced (one trigger every spacing_steps) or initial
spacing_steps = 9                           # periods between triggering points; a/4 is a quarter turn

"#,
        ap = match autopilot {
            Autopilot::Px4 => "PX4",
            Autopilot::ArduPilot => "ArduPilot",
        },
        tag = protocol.name(),
    );
    format!(
        "{header}{}\n{}\n{}",
        autopilot_section(autopilot),
        uwb_section(protocol),
        service_section(autopilot)
    )
}

/// Writes [`template`] to `path`; an existing file is kept unless `force`. The text is checked
/// with the mission loader before anything is written.
pub fn write(
    autopilot: Autopilot,
    protocol: Protocol,
    path: &Path,
    force: bool,
) -> Result<(), InitError> {
    let text = template(autopilot, protocol);
    Mission::from_toml_str(&text).map_err(|e| InitError::Invalid(e.to_string()))?;
    let io = |source| InitError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut options = std::fs::OpenOptions::new();
    options.write(true);
    if force {
        options.create(true).truncate(true);
    } else {
        options.create_new(true);
    }
    let mut file = options.open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            InitError::Exists(path.display().to_string())
        } else {
            io(e)
        }
    })?;
    file.write_all(text.as_bytes()).map_err(io)?;
    file.flush().map_err(io)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn every_combination_loads_and_names_its_autopilot_and_protocol() {
        for autopilot in [Autopilot::Px4, Autopilot::ArduPilot] {
            for protocol in [
                Protocol::Nlink,
                Protocol::Dwm1001Shell,
                Protocol::Dwm1001Tlv,
                Protocol::Text,
            ] {
                let text = template(autopilot, protocol);
                let mission = Mission::from_toml_str(&text)
                    .unwrap_or_else(|e| panic!("{autopilot:?} {protocol:?}: {e}\n{text}"));
                assert_eq!(mission.service.uwb.as_ref().unwrap().protocol, protocol);
                assert_eq!(
                    mission.service.uwb.as_ref().unwrap().baud,
                    Some(protocol.default_baud())
                );
            }
        }
    }
}
