//! Command line and config file → validated [`Settings`]. Every flag can also be given in the
//! TOML file named by `--config` (same names, with `_` instead of `-`); the command line wins.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Parser;
use rangedock::geometry::Ned;
use rangedock::plant::vertical::{HeightErrorParams, VerticalParams};
use rangedock::plant::{PlantParams, PositionErrorParams, RangeModelParams};
use serde::Deserialize;

use crate::autopilot::AutopilotKind;
use crate::uwb::UwbProtocol;

mod endpoints;
mod uwb;
mod values;
use endpoints::{endpoints, gcs_endpoints, vehicle_autopilots};
use uwb::uwb;
pub use values::{Pair, Vec3, Window};
use values::{parse_pair, parse_vec3, parse_window};

/// MAVLink transport of the simulated autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransportKind {
    /// UDP: bind `--udp-bind`, send to `--udp-remote` (PX4 SITL style).
    Udp,
    /// TCP server on `--tcp-listen` (ArduPilot SITL style).
    Tcp,
}

/// rangedock-sitl: a simulated PX4 / ArduPilot Copter and UWB tag for software-in-the-loop
/// tests. Prints `MAVLINK …`, `UWB …` and `READY` lines on stdout when it is listening; logs
/// to stderr (`RUST_LOG` sets the level). Times are simulation seconds.
#[derive(Debug, Default, Parser)]
#[command(name = "rangedock-sitl", version)]
pub struct Cli {
    /// Flight stack to imitate [default: px4].
    #[arg(long, value_enum)]
    pub autopilot: Option<AutopilotKind>,
    /// A mixed fleet: vehicle N (1-based) imitates KIND instead (`2=ardupilot`; repeatable).
    /// Its transport follows its stack unless `--transport` forces one.
    #[arg(long, value_name = "N=KIND")]
    pub vehicle_autopilot: Vec<String>,
    /// Number of vehicles; vehicle i (1-based) has MAVLink system id i [default: 1].
    #[arg(long)]
    pub vehicles: Option<usize>,
    /// UWB anchor (landmark) position N,E,D in metres, true frame [default: 5,5,0].
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub landmark_m: Option<Vec3>,
    /// Start position N,E,D (m, true frame) of the next vehicle; repeat per vehicle. Missing
    /// vehicles start 2 m east of the previous one [default: 0,0,0].
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub start_m: Vec<Vec3>,
    /// Symlink to create for the next vehicle's UWB pty (repeat per vehicle).
    #[arg(long)]
    pub uwb_link: Vec<PathBuf>,
    /// TOML file with any of these settings (flag names with `_`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of every random draw [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulation speed relative to real time [default: 1].
    #[arg(long)]
    pub speedup: Option<f64>,
    /// Stop after this much simulation time (s) [default: run until killed].
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Simulation step (s) [default: 0.005].
    #[arg(long)]
    pub step_s: Option<f64>,

    /// MAVLink transport [default: udp for px4, tcp for ardupilot].
    #[arg(long, value_enum)]
    pub transport: Option<TransportKind>,
    /// UDP: where vehicle 1 sends (vehicle i: port + i − 1); repeat to give each vehicle its
    /// own [default: 127.0.0.1:14540].
    #[arg(long)]
    pub udp_remote: Vec<SocketAddr>,
    /// UDP: local address of vehicle 1 (vehicle i: port + i − 1; port 0 = any)
    /// [default: 127.0.0.1:14580].
    #[arg(long)]
    pub udp_bind: Option<SocketAddr>,
    /// TCP: listening address of vehicle 1 (vehicle i: port + 10·(i − 1); port 0 = any)
    /// [default: 127.0.0.1:5760].
    #[arg(long)]
    pub tcp_listen: Option<SocketAddr>,
    /// UDP: also open each vehicle's ground-station link, as PX4 SITL does (local 18570 + i,
    /// sending to QGroundControl's 14550), with forwarding between it and the onboard link;
    /// this is where it sends [default: none, no ground-station link].
    #[arg(long)]
    pub gcs_udp_remote: Option<SocketAddr>,
    /// UDP: local address of vehicle 1's ground-station link (vehicle i: port + i − 1; port 0
    /// = any) [default: 127.0.0.1:18570].
    #[arg(long)]
    pub gcs_udp_bind: Option<SocketAddr>,
    /// Packet loss on the MAVLink link, each direction, percent [default: 0].
    #[arg(long)]
    pub mavlink_loss_pct: Option<f64>,
    /// ArduPilot: boot-time rate of the EXTENDED_STATUS, POSITION and EXTRA1 stream groups,
    /// like setting `SRn_EXT_STAT`/`SRn_POSITION`/`SRn_EXTRA1` (Hz) [default: 0 = none].
    #[arg(long)]
    pub ardupilot_sr_hz: Option<f64>,
    /// An autopilot parameter's value at boot, `NAME=VALUE` (repeatable), as if set by a
    /// ground station before the flight, e.g. `PLND_ENABLED=1`; every vehicle, every boot.
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub params: Vec<String>,

    /// Takeoff altitude when a takeoff command gives none (m) [default: 2.5, PX4 MIS_TAKEOFF_ALT].
    #[arg(long)]
    pub takeoff_alt_m: Option<f64>,
    /// Geodetic position of the true-frame origin: LAT,LON (deg),ALT AMSL (m)
    /// [default: 47.397742,8.545594,488].
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub origin: Option<Vec3>,
    /// Velocity-tracking time constant τ (s) [default: 0.3].
    #[arg(long)]
    pub velocity_lag_s: Option<f64>,
    /// Acceleration limit (m/s²) [default: 3].
    #[arg(long)]
    pub max_accel_m_s2: Option<f64>,
    /// Speed limit (m/s) [default: 12].
    #[arg(long)]
    pub max_speed_m_s: Option<f64>,

    /// Position estimate: white noise std per axis (m) [default: 0.02].
    #[arg(long)]
    pub pos_white_std_m: Option<f64>,
    /// Position estimate: Gauss–Markov error std per axis (m) [default: 0].
    #[arg(long)]
    pub pos_markov_std_m: Option<f64>,
    /// Position estimate: Gauss–Markov correlation time (s) [default: 10].
    #[arg(long)]
    pub pos_markov_tau_s: Option<f64>,
    /// Position estimate: random-walk drift (m/√s) [default: 0.002].
    #[arg(long)]
    pub pos_drift_m_per_sqrt_s: Option<f64>,
    /// The vehicle's vertical response: "multicopter" (the lag across and along, default) or
    /// "px4-multicopter" (PX4's vertical velocity loop with its default gains and asymmetric
    /// limits, as rangedock's simulator models it).
    #[arg(long)]
    pub plant: Option<SitlPlant>,
    /// Height estimate: white noise std (m), on top of the position's [default: 0].
    #[arg(long)]
    pub height_white_std_m: Option<f64>,
    /// Height estimate: barometer-like Gauss–Markov error std (m) [default: 0].
    #[arg(long)]
    pub height_markov_std_m: Option<f64>,
    /// Height estimate: that error's correlation time (s) [default: 5].
    #[arg(long)]
    pub height_markov_tau_s: Option<f64>,
    /// Height estimate: ω (rad/s) of the estimator's height fusion that error passes through,
    /// a second-order low-pass (EKF2's defaults give 0.67) [default: 0, none].
    #[arg(long)]
    pub height_filter_rad_s: Option<f64>,
    /// Fault: no position estimate until this time (s); arming is refused before it
    /// [default: 0].
    #[arg(long)]
    pub no_position_until_s: Option<f64>,
    /// Fault: at this time (s) the position estimate jumps (EKF reset) by `--estimate-jump-m`.
    #[arg(long)]
    pub estimate_jump_at_s: Option<f64>,
    /// Size of the estimate jump N,E,D (m) [default: 1,0,0].
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub estimate_jump_m: Option<Vec3>,
    /// Fault: at this time (s) the autopilot reboots: silence, then a fresh boot (disarmed;
    /// a flying vehicle falls).
    #[arg(long)]
    pub reboot_at_s: Option<f64>,
    /// Silence of a reboot (s) [default: 3].
    #[arg(long)]
    pub reboot_silence_s: Option<f64>,
    /// Fault: the link also carries this many bad datagrams per second (Hz), as a corrupted
    /// radio or a confused autopilot would: random bytes, truncated frames, NaN local
    /// positions, heartbeats of an unknown autopilot, positions from seconds ago [default: 0].
    #[arg(long)]
    pub mavlink_garbage_hz: Option<f64>,
    /// The radio between the companions: every relayed formation broadcast arrives this late
    /// (ms) … [default: 0].
    #[arg(long)]
    pub radio_delay_ms: Option<f64>,
    /// … plus a uniform jitter in [0, this) ms [default: 0].
    #[arg(long)]
    pub radio_jitter_ms: Option<f64>,
    /// Loss of the relayed broadcasts alone, percent (the vehicles' own links keep
    /// `--mavlink-loss-pct`) [default: `--mavlink-loss-pct`] …
    #[arg(long)]
    pub radio_loss_pct: Option<f64>,
    /// … in bursts of this mean length (ms) per sender → receiver pair; 0: each copy on its
    /// own [default: 0].
    #[arg(long)]
    pub radio_burst_ms: Option<f64>,

    /// Write every vehicle's true position (t_s,vehicle,n_m,e_m,d_m, true frame) to this CSV at
    /// 10 Hz, flushed per line: the ground truth tests judge docking against.
    #[arg(long)]
    pub truth_out: Option<PathBuf>,
    /// Write one line per setpoint received (SET_POSITION_TARGET_LOCAL_NED/GLOBAL_INT,
    /// SET_ATTITUDE_TARGET): `unix_time_s,vehicle`, stamped by the reader thread as the frame
    /// is parsed, flushed per line. For footprint benchmarks (rate and jitter as received).
    #[arg(long)]
    pub setpoint_log: Option<PathBuf>,
    /// Enforce MAVLink 2 signing with the key in this file (the format and mode rangedock's
    /// `[autopilot] signing_key_file` takes: 32 raw bytes or 64 hex digits, mode 0600/0400).
    /// Unsigned and badly signed input is ignored (ArduPilot: except RADIO_STATUS), output is
    /// signed.
    #[arg(long)]
    pub signing_key_file: Option<PathBuf>,

    /// Disable the UWB tag emulator.
    #[arg(long)]
    pub no_uwb: bool,
    /// UWB serial protocol [default: nodeframe2].
    #[arg(long, value_enum)]
    pub uwb_protocol: Option<UwbProtocol>,
    /// UWB frame rate (Hz) [default: 25].
    #[arg(long)]
    pub uwb_rate_hz: Option<f64>,
    /// UWB range noise std (m) [default: 0.05].
    #[arg(long)]
    pub uwb_noise_std_m: Option<f64>,
    /// UWB constant range bias (m) added to every range each tag reports, as an uncalibrated
    /// tag has (antenna delays); |b| <= 1 [default: 0].
    #[arg(long, allow_hyphen_values = true)]
    pub uwb_range_bias_m: Option<f64>,
    /// UWB NLOS outlier probability per sample [default: 0].
    #[arg(long)]
    pub uwb_outlier_prob: Option<f64>,
    /// UWB outlier excess range, lower bound (m) [default: 1].
    #[arg(long)]
    pub uwb_outlier_min_m: Option<f64>,
    /// UWB outlier excess range, upper bound (m) [default: 5].
    #[arg(long)]
    pub uwb_outlier_max_m: Option<f64>,
    /// UWB per-sample dropout probability [default: 0].
    #[arg(long)]
    pub uwb_dropout_prob: Option<f64>,
    /// Fault: UWB silent (no frames) in START:END (s); repeatable; END may be empty (forever).
    #[arg(long, value_parser = parse_window)]
    pub uwb_dropout: Vec<Window>,
    /// Fault: UWB ranges frozen at their value at START, during START:END (s).
    #[arg(long, value_parser = parse_window)]
    pub uwb_stuck: Option<Window>,
    /// Fault: the tag is unplugged at START (its pty closed, the `--uwb-link` symlink removed)
    /// and plugged back at END (a new pty, the symlink re-created), START:END (s).
    #[arg(long, value_parser = parse_window)]
    pub uwb_unplug: Option<Window>,
    /// UWB: a pair of nodes out of each other's range, `A-B` with 0 = the anchor and k = the
    /// tag of vehicle k (repeatable), e.g. `3-0`: vehicle 3 cannot range to the landmark.
    #[arg(long, value_parser = parse_pair)]
    pub uwb_blocked: Vec<Pair>,
}

/// The config-file form of [`Cli`].
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SitlFile {
    autopilot: Option<AutopilotKind>,
    vehicles: Option<usize>,
    landmark_m: Option<Vec3>,
    #[serde(default)]
    start_m: Vec<Vec3>,
    #[serde(default)]
    uwb_link: Vec<PathBuf>,
    seed: Option<u64>,
    speedup: Option<f64>,
    duration_s: Option<f64>,
    step_s: Option<f64>,
    transport: Option<TransportKind>,
    udp_remote: Option<SocketAddr>,
    udp_bind: Option<SocketAddr>,
    tcp_listen: Option<SocketAddr>,
    mavlink_loss_pct: Option<f64>,
    ardupilot_sr_hz: Option<f64>,
    #[serde(default)]
    params: Vec<String>,
    takeoff_alt_m: Option<f64>,
    origin: Option<Vec3>,
    velocity_lag_s: Option<f64>,
    max_accel_m_s2: Option<f64>,
    max_speed_m_s: Option<f64>,
    pos_white_std_m: Option<f64>,
    pos_markov_std_m: Option<f64>,
    pos_markov_tau_s: Option<f64>,
    pos_drift_m_per_sqrt_s: Option<f64>,
    plant: Option<SitlPlant>,
    height_white_std_m: Option<f64>,
    height_markov_std_m: Option<f64>,
    height_markov_tau_s: Option<f64>,
    height_filter_rad_s: Option<f64>,
    no_position_until_s: Option<f64>,
    estimate_jump_at_s: Option<f64>,
    estimate_jump_m: Option<Vec3>,
    reboot_at_s: Option<f64>,
    reboot_silence_s: Option<f64>,
    truth_out: Option<PathBuf>,
    setpoint_log: Option<PathBuf>,
    signing_key_file: Option<PathBuf>,
    #[serde(default)]
    no_uwb: bool,
    uwb_protocol: Option<UwbProtocol>,
    uwb_rate_hz: Option<f64>,
    uwb_noise_std_m: Option<f64>,
    uwb_range_bias_m: Option<f64>,
    uwb_outlier_prob: Option<f64>,
    uwb_outlier_min_m: Option<f64>,
    uwb_outlier_max_m: Option<f64>,
    uwb_dropout_prob: Option<f64>,
    #[serde(default)]
    uwb_dropout: Vec<Window>,
    uwb_stuck: Option<Window>,
    uwb_unplug: Option<Window>,
    mavlink_garbage_hz: Option<f64>,
    #[serde(default)]
    uwb_blocked: Vec<Pair>,
}

/// Errors in the settings; each names the offending key.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{key} = {value}: {reason}")]
    Invalid {
        key: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("signing_key_file: {0}")]
    Signing(String),
}

/// Fault injection schedule.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Faults {
    /// Probability of losing one MAVLink frame, per direction.
    pub mavlink_loss: f64,
    pub no_position_until_s: f64,
    pub estimate_jump: Option<(f64, Ned)>,
    /// (time, silence) of a scheduled reboot (s).
    pub reboot: Option<(f64, f64)>,
    pub reboot_silence_s: f64,
    pub uwb_dropouts: Vec<Window>,
    pub uwb_stuck: Option<Window>,
    pub uwb_unplug: Option<Window>,
    /// Bad datagrams per second on the link.
    pub mavlink_garbage_hz: f64,
    /// Latency of the relayed companion broadcasts: fixed part and uniform jitter (s).
    pub radio_delay_s: f64,
    pub radio_jitter_s: f64,
    /// Probability of losing one relayed broadcast …
    pub radio_loss: f64,
    /// … in bursts of this mean length (s); 0: independently.
    pub radio_burst_s: f64,
}

/// UWB tag emulator settings.
#[derive(Debug, Clone, PartialEq)]
pub struct UwbSettings {
    pub protocol: UwbProtocol,
    pub rate_hz: f64,
    pub range: RangeModelParams,
    /// Symlink per vehicle index (missing = none).
    pub links: Vec<PathBuf>,
    /// Pairs out of each other's range.
    pub blocked: Vec<Pair>,
}

impl UwbSettings {
    /// The peers vehicle `vehicle` (0-based) cannot range to.
    pub fn hidden_peers(&self, vehicle: usize) -> Vec<crate::world::Node> {
        let me = vehicle + 1;
        let node = |k: usize| match k {
            0 => crate::world::Node::Anchor,
            k => crate::world::Node::Tag(k - 1),
        };
        self.blocked
            .iter()
            .filter_map(|&Pair(a, b)| {
                if a == me {
                    Some(node(b))
                } else if b == me {
                    Some(node(a))
                } else {
                    None
                }
            })
            .collect()
    }
}

/// Where vehicle i's MAVLink link lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Udp {
        bind: SocketAddr,
        remote: SocketAddr,
    },
    Tcp {
        listen: SocketAddr,
    },
}

/// Validated settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub autopilot: AutopilotKind,
    /// Each vehicle's stack (`autopilot`, unless `--vehicle-autopilot` says otherwise).
    pub autopilots: Vec<AutopilotKind>,
    /// Start positions (m, true NED), one per vehicle.
    pub starts_m: Vec<Ned>,
    pub landmark_m: Ned,
    pub seed: u64,
    pub speedup: f64,
    pub duration_s: Option<f64>,
    pub step_s: f64,
    /// One per vehicle.
    pub endpoints: Vec<Endpoint>,
    /// One per vehicle, when the ground-station links are open (UDP only).
    pub gcs_endpoints: Vec<Endpoint>,
    pub takeoff_alt_m: f64,
    /// ArduPilot boot-time stream group rate (Hz), 0 = none.
    pub ardupilot_sr_hz: f64,
    /// `--param`: parameter values set at every boot.
    pub param_presets: Vec<(String, f64)>,
    /// Latitude, longitude (deg), altitude AMSL (m) of the true-frame origin.
    pub origin: [f64; 3],
    pub plant: PlantParams,
    pub estimate_error: PositionErrorParams,
    /// The height estimate's own error (inactive by default).
    pub height_error: HeightErrorParams,
    pub faults: Faults,
    /// Ground-truth CSV, if requested.
    pub truth_out: Option<PathBuf>,
    /// Setpoint arrival log, if requested.
    pub setpoint_log: Option<PathBuf>,
    /// MAVLink 2 signing key, when signing is enforced.
    pub signing_key: Option<rangedock::autopilot::signing::SigningKey>,
    /// `None` when the emulator is disabled.
    pub uwb: Option<UwbSettings>,
}

fn check(
    key: &'static str,
    value: f64,
    ok: impl Fn(f64) -> bool,
    reason: &'static str,
) -> Result<f64, SettingsError> {
    if value.is_finite() && ok(value) {
        Ok(value)
    } else {
        Err(SettingsError::Invalid {
            key,
            value: value.to_string(),
            reason,
        })
    }
}

impl Settings {
    /// Reads `--config` (if any) and merges it under the command line.
    pub fn from_cli(cli: Cli) -> Result<Self, SettingsError> {
        let file = match &cli.config {
            None => SitlFile::default(),
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| SettingsError::Read {
                    path: path.clone(),
                    source,
                })?;
                toml_from_str(&text).map_err(|message| SettingsError::Parse {
                    path: path.clone(),
                    message,
                })?
            }
        };
        Self::merge(cli, file)
    }

    fn merge(mut cli: Cli, mut file: SitlFile) -> Result<Self, SettingsError> {
        let autopilot = cli
            .autopilot
            .or(file.autopilot)
            .unwrap_or(AutopilotKind::Px4);
        let starts_m = starts(&mut cli, &mut file)?;
        let landmark_m = cli
            .landmark_m
            .or(file.landmark_m)
            .unwrap_or(Vec3([5.0, 5.0, 0.0]))
            .ned();
        let (speedup, step_s, duration_s) = clock(&cli, &file)?;
        let autopilots = vehicle_autopilots(&cli, autopilot, starts_m.len())?;
        let endpoints = endpoints(&mut cli, &file, &autopilots);
        let gcs_endpoints = gcs_endpoints(&cli, &endpoints)?;
        let plant = plant(&cli, &file)?;
        let estimate_error = estimate_error(&cli, &file)?;
        let height_error = height_error(&cli, &file)?;
        let faults = faults(&mut cli, &mut file)?;
        let uwb = uwb(&mut cli, &mut file)?;
        let origin = cli
            .origin
            .or(file.origin)
            .unwrap_or(Vec3([47.397742, 8.545594, 488.0]));
        check(
            "origin",
            origin.0[0],
            |v| (-89.0..=89.0).contains(&v),
            "latitude must be in [-89, 89]",
        )?;
        Ok(Self {
            autopilot,
            autopilots,
            starts_m,
            landmark_m,
            seed: cli.seed.or(file.seed).unwrap_or(1),
            speedup,
            duration_s,
            step_s,
            endpoints,
            gcs_endpoints,
            takeoff_alt_m: check(
                "takeoff_alt_m",
                cli.takeoff_alt_m.or(file.takeoff_alt_m).unwrap_or(2.5),
                |v| v > 0.0 && v < 1000.0,
                "must be in (0, 1000)",
            )?,
            ardupilot_sr_hz: check(
                "ardupilot_sr_hz",
                cli.ardupilot_sr_hz.or(file.ardupilot_sr_hz).unwrap_or(0.0),
                |v| (0.0..=100.0).contains(&v),
                "must be in [0, 100]",
            )?,
            param_presets: values::parse_param_presets(&list(&mut cli.params, &mut file.params))?,
            origin: origin.0,
            plant,
            estimate_error,
            height_error,
            faults,
            truth_out: cli.truth_out.or(file.truth_out),
            setpoint_log: cli.setpoint_log.or(file.setpoint_log),
            signing_key: match cli.signing_key_file.or(file.signing_key_file) {
                None => None,
                Some(path) => Some(
                    rangedock::autopilot::signing::load_key(&path)
                        .map_err(|e| SettingsError::Signing(e.to_string()))?,
                ),
            },
            uwb,
        })
    }
}

/// The command line's list if it gives one, else the config file's.
fn list<T>(cli: &mut Vec<T>, file: &mut Vec<T>) -> Vec<T> {
    if cli.is_empty() {
        std::mem::take(file)
    } else {
        std::mem::take(cli)
    }
}

/// `vehicles` start positions: those given, then each 2 m east of the previous one.
fn starts(cli: &mut Cli, file: &mut SitlFile) -> Result<Vec<Ned>, SettingsError> {
    let vehicles = cli.vehicles.or(file.vehicles).unwrap_or(1);
    if !(1..=250).contains(&vehicles) {
        return Err(SettingsError::Invalid {
            key: "vehicles",
            value: vehicles.to_string(),
            reason: "must be 1..=250",
        });
    }
    let given = list(&mut cli.start_m, &mut file.start_m);
    let mut starts_m: Vec<Ned> = given.iter().take(vehicles).map(|v| v.ned()).collect();
    while starts_m.len() < vehicles {
        let next = starts_m
            .last()
            .map_or(Ned::zeros(), |p| p + Ned::new(0.0, 2.0, 0.0));
        starts_m.push(next);
    }
    Ok(starts_m)
}

/// `speedup`, `step_s` and `duration_s`.
fn clock(cli: &Cli, file: &SitlFile) -> Result<(f64, f64, Option<f64>), SettingsError> {
    let speedup = check(
        "speedup",
        cli.speedup.or(file.speedup).unwrap_or(1.0),
        |v| v > 0.0 && v <= 1000.0,
        "must be in (0, 1000]",
    )?;
    let step_s = check(
        "step_s",
        cli.step_s.or(file.step_s).unwrap_or(0.005),
        |v| (1e-4..=0.1).contains(&v),
        "must be in [0.0001, 0.1]",
    )?;
    let duration_s = match cli.duration_s.or(file.duration_s) {
        Some(d) => Some(check("duration_s", d, |v| v > 0.0, "must be > 0")?),
        None => None,
    };
    Ok((speedup, step_s, duration_s))
}

fn positive(v: f64) -> bool {
    v > 0.0
}

fn non_negative(v: f64) -> bool {
    v >= 0.0
}

fn probability(v: f64) -> bool {
    (0.0..=1.0).contains(&v)
}

/// `--plant`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SitlPlant {
    Multicopter,
    Px4Multicopter,
}

/// The multicopter's velocity lag and limits, with PX4's vertical loop along down when asked.
fn plant(cli: &Cli, file: &SitlFile) -> Result<PlantParams, SettingsError> {
    let across = multicopter(cli, file)?;
    Ok(match (cli.plant.or(file.plant), across) {
        (
            Some(SitlPlant::Px4Multicopter),
            PlantParams::Multicopter {
                velocity_lag_s,
                max_accel_m_s2,
                max_speed_m_s,
            },
        ) => PlantParams::Px4Multicopter {
            velocity_lag_s,
            max_accel_m_s2,
            max_speed_m_s,
            vertical: VerticalParams::PX4_DEFAULT,
        },
        _ => across,
    })
}

/// The height estimate's error: the same model as the simulator's `[sim] height_*` keys.
fn height_error(cli: &Cli, file: &SitlFile) -> Result<HeightErrorParams, SettingsError> {
    Ok(HeightErrorParams {
        white_std_m: check(
            "height_white_std_m",
            cli.height_white_std_m
                .or(file.height_white_std_m)
                .unwrap_or(0.0),
            non_negative,
            "must be >= 0",
        )?,
        markov_std_m: check(
            "height_markov_std_m",
            cli.height_markov_std_m
                .or(file.height_markov_std_m)
                .unwrap_or(0.0),
            non_negative,
            "must be >= 0",
        )?,
        markov_tau_s: check(
            "height_markov_tau_s",
            cli.height_markov_tau_s
                .or(file.height_markov_tau_s)
                .unwrap_or(5.0),
            positive,
            "must be > 0",
        )?,
        filter_rad_s: check(
            "height_filter_rad_s",
            cli.height_filter_rad_s
                .or(file.height_filter_rad_s)
                .unwrap_or(0.0),
            non_negative,
            "must be >= 0",
        )?,
    })
}

fn multicopter(cli: &Cli, file: &SitlFile) -> Result<PlantParams, SettingsError> {
    Ok(PlantParams::Multicopter {
        velocity_lag_s: check(
            "velocity_lag_s",
            cli.velocity_lag_s.or(file.velocity_lag_s).unwrap_or(0.3),
            positive,
            "must be > 0",
        )?,
        max_accel_m_s2: check(
            "max_accel_m_s2",
            cli.max_accel_m_s2.or(file.max_accel_m_s2).unwrap_or(3.0),
            positive,
            "must be > 0",
        )?,
        max_speed_m_s: check(
            "max_speed_m_s",
            cli.max_speed_m_s.or(file.max_speed_m_s).unwrap_or(12.0),
            positive,
            "must be > 0",
        )?,
    })
}

/// The position estimate's error model.
fn estimate_error(cli: &Cli, file: &SitlFile) -> Result<PositionErrorParams, SettingsError> {
    Ok(PositionErrorParams {
        white_std_m: check(
            "pos_white_std_m",
            cli.pos_white_std_m.or(file.pos_white_std_m).unwrap_or(0.02),
            non_negative,
            "must be >= 0",
        )?,
        markov_std_m: check(
            "pos_markov_std_m",
            cli.pos_markov_std_m
                .or(file.pos_markov_std_m)
                .unwrap_or(0.0),
            non_negative,
            "must be >= 0",
        )?,
        markov_tau_s: check(
            "pos_markov_tau_s",
            cli.pos_markov_tau_s
                .or(file.pos_markov_tau_s)
                .unwrap_or(10.0),
            positive,
            "must be > 0",
        )?,
        drift_m_per_sqrt_s: check(
            "pos_drift_m_per_sqrt_s",
            cli.pos_drift_m_per_sqrt_s
                .or(file.pos_drift_m_per_sqrt_s)
                .unwrap_or(0.002),
            non_negative,
            "must be >= 0",
        )?,
    })
}

/// The fault schedule.
fn faults(cli: &mut Cli, file: &mut SitlFile) -> Result<Faults, SettingsError> {
    let loss_pct = check(
        "mavlink_loss_pct",
        cli.mavlink_loss_pct
            .or(file.mavlink_loss_pct)
            .unwrap_or(0.0),
        |v| (0.0..=100.0).contains(&v),
        "must be in [0, 100]",
    )?;
    let reboot_silence_s = check(
        "reboot_silence_s",
        cli.reboot_silence_s
            .or(file.reboot_silence_s)
            .unwrap_or(3.0),
        positive,
        "must be > 0",
    )?;
    Ok(Faults {
        mavlink_loss: loss_pct / 100.0,
        no_position_until_s: check(
            "no_position_until_s",
            cli.no_position_until_s
                .or(file.no_position_until_s)
                .unwrap_or(0.0),
            non_negative,
            "must be >= 0",
        )?,
        estimate_jump: cli.estimate_jump_at_s.or(file.estimate_jump_at_s).map(|t| {
            let jump = cli
                .estimate_jump_m
                .or(file.estimate_jump_m)
                .unwrap_or(Vec3([1.0, 0.0, 0.0]));
            (t, jump.ned())
        }),
        reboot: cli
            .reboot_at_s
            .or(file.reboot_at_s)
            .map(|t| (t, reboot_silence_s)),
        reboot_silence_s,
        uwb_dropouts: list(&mut cli.uwb_dropout, &mut file.uwb_dropout),
        uwb_stuck: cli.uwb_stuck.or(file.uwb_stuck),
        uwb_unplug: cli.uwb_unplug.or(file.uwb_unplug),
        mavlink_garbage_hz: check(
            "mavlink_garbage_hz",
            cli.mavlink_garbage_hz
                .or(file.mavlink_garbage_hz)
                .unwrap_or(0.0),
            non_negative,
            "must be >= 0",
        )?,
        radio_delay_s: check(
            "radio_delay_ms",
            cli.radio_delay_ms.unwrap_or(0.0),
            |v| (0.0..=10_000.0).contains(&v),
            "must be in [0, 10000]",
        )? / 1000.0,
        radio_jitter_s: check(
            "radio_jitter_ms",
            cli.radio_jitter_ms.unwrap_or(0.0),
            |v| (0.0..=10_000.0).contains(&v),
            "must be in [0, 10000]",
        )? / 1000.0,
        radio_loss: check(
            "radio_loss_pct",
            cli.radio_loss_pct.unwrap_or(loss_pct),
            |v| (0.0..=100.0).contains(&v),
            "must be in [0, 100]",
        )? / 100.0,
        radio_burst_s: check(
            "radio_burst_ms",
            cli.radio_burst_ms.unwrap_or(0.0),
            |v| (0.0..=60_000.0).contains(&v),
            "must be in [0, 60000]",
        )? / 1000.0,
    })
}

fn toml_from_str(text: &str) -> Result<SitlFile, String> {
    config::Config::builder()
        .add_source(config::File::from_str(text, config::FileFormat::Toml))
        .build()
        .and_then(|c| c.try_deserialize::<SitlFile>())
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests;
