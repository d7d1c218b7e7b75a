//! ArduPilot Copter personality (`mavlink.md` §2, §6.3): MAV_AUTOPILOT_ARDUPILOTMEGA heartbeat
//! with Copter mode numbers, GUIDED that ignores velocity targets until airborne (takeoff
//! first), `GUID_TIMEOUT` → stop, type_mask group semantics, and no telemetry streams until a
//! GCS asks for them (SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM).
//!
//! On the ground it behaves as ArduCopter does there:
//! - A GUIDED MAV_CMD_NAV_TAKEOFF first spools the motors up for `MOT_SPOOL_TIME` (0.5 s),
//!   then slews the throttle up over `TKOFF_SLEW_TIME` (2 s) before the land detector lets go;
//!   the copter stays landed (landed_state ON_GROUND) until then, and a second NAV_TAKEOFF
//!   meanwhile is refused (ArduPilot ArduCopter/takeoff.cpp `_AutoTakeoff::run`: "aircraft
//!   stays in landed state until rotor speed run up has finished", then the throttle slew;
//!   libraries/AP_Motors/AP_MotorsMulticopter.h `AP_MOTORS_SPOOL_UP_TIME_DEFAULT` 0.5 s).
//!   With the 0.5 s the climb takes to clear the land detector this is the 3.0 s from ACK to
//!   landed_state TAKEOFF that ArduCopter V4.7.0-dev SITL showed in six of six take-offs
//!   flown against rangedock.
//! - LOITER flies the pilot's throttle stick as a climb rate, as ALT_HOLD does: inside the
//!   dead zone (`THR_DZ`, ±10 % around mid-stick) it holds the altitude, below it it descends
//!   in proportion down to `PILOT_SPEED_DN` (0: `PILOT_SPEED_UP`, 2.5 m/s) at the stick's
//!   minimum (ardupilot.org copter/docs/altholdmode.html "Controls"; ArduCopter/Attitude.cpp
//!   `get_pilot_desired_climb_rate`). Without RC_CHANNELS_OVERRIDE (`ardupilot/guided.rs`) this stub has
//!   no RC: its throttle channel reads 1000 µs,
//!   the minimum, which is what ArduCopter's SITL reads with no RC and what a pilot's stick is
//!   after flying in GUIDED; so a vehicle left in LOITER sinks to the ground. BRAKE holds
//!   where it stopped and ignores the sticks (copter/docs/brake-mode.html).
//! - A SET_POSITION_TARGET_LOCAL_NED or SET_POSITION_TARGET_GLOBAL_INT in GUIDED switches the
//!   guided sub-mode away from the take-off: a take-off in progress is replaced. While landed the
//!   new sub-mode does nothing (`is_disarmed_or_landed()`, ArduPilot
//!   ArduCopter/mode_guided.cpp @0013253, `mavlink.md` §2.2), so the copter stays on the ground;
//!   in the air the target is flown (GLOBAL_INT targets too, see `ardupilot/guided.rs`).
//! - Armed and landed with no take-off in progress for `DISARM_DELAY` (10 s), it disarms with
//!   "Disarming motors" (ArduPilot ArduCopter/motors.cpp `Copter::auto_disarm_check`
//!   @015b4d9: the timer restarts while not landed).
//! - EXTENDED_SYS_STATE is in the EXTENDED_STATUS stream group and is sent on
//!   SET_MESSAGE_INTERVAL / REQUEST_MESSAGE, landed_state ON_GROUND (also during the spool-up)
//!   / TAKEOFF / IN_AIR / LANDING as `GCS_MAVLINK_Copter::landed_state` reports it
//!   (ArduPilot ArduCopter/GCS_Mavlink.cpp: land_complete first, then landing, then
//!   taking off).

use mavlink::MavHeader;
use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavDataStream, MavMessage, MavModeFlag, MavResult, MavSeverity,
};

use super::common::{
    self, Core, FlightMode, Identity, Now, Personality, Rearm, Recipient, Refusal, core_accessors,
};
use super::messages::id;
use super::params::{Changed, Encoding, Kind, ParamTable, spec};
use super::pilot::climb_rate_m_s;
use super::precland::{ArduPrecLand, ArduPrecLandParams};
use super::setpoint::{ArduPilotTarget, ardupilot_target};
use super::{AutopilotParams, Command, Outbox, finite};
use crate::world::{AxisTarget, Guidance, SimVehicle, VehicleEvent, YawTarget};

/// `GUID_TIMEOUT` default (s).
pub const GUIDED_TIMEOUT_S: f64 = 3.0;
/// `DISARM_DELAY` default (s): auto-disarm after this long armed on the ground.
pub const DISARM_DELAY_S: f64 = 10.0;
/// `MOT_SPOOL_TIME` default (s): spool-up before a take-off leaves the ground.
pub const SPOOL_UP_S: f64 = 0.5;
/// `TKOFF_SLEW_TIME` default (s): the take-off throttle's slew after the spool-up.
pub const TAKEOFF_SLEW_S: f64 = 2.0;
/// From the end of the slew until the land detector reports the climb (s): the rest of the
/// 3.0 s measured on ArduCopter V4.7.0-dev SITL, not a documented parameter.
pub const TAKEOFF_DETECT_S: f64 = 0.5;
/// The throttle channel with no RC (µs): its minimum.
pub const THROTTLE_NO_RC_US: f64 = 1000.0;
/// `PILOT_SPEED_UP` default (cm/s); `PILOT_SPEED_DN` 0 means "the same".
pub const PILOT_SPEED_UP_CM_S: f64 = 250.0;
/// `THR_DZ` default: the dead zone around mid-stick, in throttle units of 0–1000.
pub const THROTTLE_DEAD_ZONE: f64 = 100.0;
/// Time from touchdown in LAND to disarm (s).
pub const LAND_DISARM_S: f64 = 1.0;

/// ArduCopter flight modes implemented here (HEARTBEAT.custom_mode numbers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CopterMode {
    Stabilize = 0,
    AltHold = 2,
    Auto = 3,
    Guided = 4,
    Loiter = 5,
    Rtl = 6,
    Land = 9,
    Brake = 17,
}

/// Each mode with the name ArduCopter prints.
const COPTER_MODES: [(CopterMode, &str); 8] = [
    (CopterMode::Stabilize, "STABILIZE"),
    (CopterMode::AltHold, "ALT_HOLD"),
    (CopterMode::Auto, "AUTO"),
    (CopterMode::Guided, "GUIDED"),
    (CopterMode::Loiter, "LOITER"),
    (CopterMode::Rtl, "RTL"),
    (CopterMode::Land, "LAND"),
    (CopterMode::Brake, "BRAKE"),
];

/// MAV_AUTOPILOT_ARDUPILOTMEGA, flight_sw_version Copter 4.6.0 official.
const IDENTITY: Identity = Identity {
    autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
    flight_sw_version: common::official_release(4, 6, 0),
    param_encoding: Encoding::CCast,
    mission_has_home: true,
};

/// `FS_GCS_TIMEOUT` default (s): GCS heartbeat silence that triggers the GCS failsafe.
pub const GCS_FAILSAFE_TIMEOUT_S: f64 = 5.0;
/// `SYSID_MYGCS` default: the system id whose heartbeats count as the ground station's.
pub const GCS_SYSTEM_ID: f64 = 255.0;
/// Serial ports with stream-rate parameters (SITL's SERIAL0–2); the simulated link is port 0.
const STREAM_PORTS: usize = 3;
/// The stream groups of `SRn_<group>`, and the REQUEST_DATA_STREAM id each answers to.
const STREAM_GROUPS: [(&str, Option<MavDataStream>); 10] = [
    ("RAW_SENS", Some(MavDataStream::MAV_DATA_STREAM_RAW_SENSORS)),
    (
        "EXT_STAT",
        Some(MavDataStream::MAV_DATA_STREAM_EXTENDED_STATUS),
    ),
    ("RC_CHAN", Some(MavDataStream::MAV_DATA_STREAM_RC_CHANNELS)),
    (
        "RAW_CTRL",
        Some(MavDataStream::MAV_DATA_STREAM_RAW_CONTROLLER),
    ),
    ("POSITION", Some(MavDataStream::MAV_DATA_STREAM_POSITION)),
    ("EXTRA1", Some(MavDataStream::MAV_DATA_STREAM_EXTRA1)),
    ("EXTRA2", Some(MavDataStream::MAV_DATA_STREAM_EXTRA2)),
    ("EXTRA3", Some(MavDataStream::MAV_DATA_STREAM_EXTRA3)),
    ("PARAMS", None),
    ("ADSB", None),
];

/// ArduCopter's parameters for what this stub models, and the ones ground stations and MAVSDK
/// touch; names, types and defaults as in ArduCopter 4.6's parameter list (ArduCopter/
/// Parameters.cpp, libraries/AC_WPNav, libraries/GCS_MAVLink/GCS_Common.cpp). The stream-rate
/// parameters are listed under their 4.6 names `SRn_*` and also answer to the names 4.7 gave
/// them, `MAV(n+1)_*`; `SYSID_MYGCS` also answers to `MAV_GCS_SYSID`.
fn param_table(system_id: u8, params: &AutopilotParams) -> ParamTable {
    let mut table = ParamTable::new(
        Encoding::CCast,
        [
            // Modelled: read by the behaviour they name.
            spec("GUID_TIMEOUT", Kind::Real32, GUIDED_TIMEOUT_S),
            spec("FS_GCS_ENABLE", Kind::Int8, 0.0),
            spec("FS_GCS_TIMEOUT", Kind::Real32, GCS_FAILSAFE_TIMEOUT_S),
            spec("SYSID_MYGCS", Kind::Int16, GCS_SYSTEM_ID),
            spec("DISARM_DELAY", Kind::Int8, DISARM_DELAY_S),
            spec("MOT_SPOOL_TIME", Kind::Real32, SPOOL_UP_S),
            spec("TKOFF_SLEW_TIME", Kind::Real32, TAKEOFF_SLEW_S),
            spec("PILOT_SPEED_UP", Kind::Int16, PILOT_SPEED_UP_CM_S),
            spec("PILOT_SPEED_DN", Kind::Int16, 0.0),
            spec("THR_DZ", Kind::Int16, THROTTLE_DEAD_ZONE),
            // Listed for clients; their behaviour is not modelled.
            spec("WPNAV_SPEED", Kind::Real32, 1000.0),
            spec("WPNAV_SPEED_UP", Kind::Real32, 250.0),
            spec("WPNAV_SPEED_DN", Kind::Real32, 150.0),
            spec("LAND_SPEED", Kind::Int16, 50.0),
            // Precision landing (libraries/AC_PrecLand/AC_PrecLand.cpp var_info): off by default.
            spec("PLND_ENABLED", Kind::Int8, 0.0),
            spec("PLND_TYPE", Kind::Int8, 0.0),
            spec("PLND_XY_DIST_MAX", Kind::Real32, 2.5),
            spec("RTL_ALT", Kind::Int32, 1500.0),
            spec("FENCE_ENABLE", Kind::Int8, 0.0),
            spec("FRAME_CLASS", Kind::Int8, 1.0),
            spec("SYSID_THISMAV", Kind::Int16, f64::from(system_id)),
        ]
        .into_iter()
        .chain(guided::PARAMS),
    );
    table.alias("SYSID_MYGCS".into(), "MAV_GCS_SYSID".into());
    let boot_rate = |group: &str| match group {
        "EXT_STAT" | "POSITION" | "EXTRA1" => params.stream_group_rate_hz,
        _ => 0.0,
    };
    for port in 0..STREAM_PORTS {
        for (group, _) in STREAM_GROUPS {
            let rate = if port == 0 { boot_rate(group) } else { 0.0 };
            let name = format!("SR{port}_{group}");
            table.push(name.clone(), Kind::Int16, rate);
            table.alias(name, format!("MAV{}_{group}", port + 1));
        }
    }
    table
}

/// The messages of a stream group that this stub can send.
fn group_members(group: &str) -> &'static [u32] {
    match group {
        "EXT_STAT" => &[id::SYS_STATUS, id::EXTENDED_SYS_STATE],
        "POSITION" => &[id::GLOBAL_POSITION_INT, id::LOCAL_POSITION_NED],
        "EXTRA1" => &[id::ATTITUDE],
        _ => &[],
    }
}

impl CopterMode {
    pub fn from_number(n: u32) -> Option<Self> {
        COPTER_MODES
            .iter()
            .map(|(mode, _)| *mode)
            .find(|mode| *mode as u32 == n)
    }

    fn requires_position(self) -> bool {
        matches!(
            self,
            CopterMode::Guided
                | CopterMode::Loiter
                | CopterMode::Rtl
                | CopterMode::Brake
                | CopterMode::Auto
        )
    }

    fn allows_arming(self) -> bool {
        !matches!(
            self,
            CopterMode::Rtl | CopterMode::Land | CopterMode::Brake | CopterMode::Auto
        )
    }
}

impl FlightMode for CopterMode {
    const LAND: Self = CopterMode::Land;
    const RETURN: Self = CopterMode::Rtl;

    fn name(self) -> &'static str {
        COPTER_MODES
            .iter()
            .find(|(mode, _)| *mode == self)
            .map_or("", |(_, name)| name)
    }

    fn custom_mode(self) -> u32 {
        self as u32
    }

    fn base_mode_flags(self) -> MavModeFlag {
        if self == CopterMode::Guided {
            MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
        } else {
            MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        }
    }
}

/// State of one simulated ArduCopter.
#[derive(Debug)]
pub struct ArduPilot {
    core: Core<CopterMode>,
    /// Time of the last accepted velocity target, while one is active (s).
    velocity_target_s: Option<f64>,
    on_ground_since_s: f64,
    /// A GUIDED take-off whose motors are spooling up: (climb starts at, climb).
    spooling_takeoff: Option<(f64, Guidance)>,
    precland: ArduPrecLand,
    /// AUTO missions and the pilot's sticks (`guided.rs`).
    guided: Box<guided::Guided>,
}

impl ArduPilot {
    /// LAND aims at an acquired precision-landing target.
    fn precision_land(&mut self, now: &mut Now<'_>) {
        if self.core.mode == CopterMode::Land && !now.v.is_on_ground() {
            let params = self.precland_params();
            self.precland.land(params, now.v, now.t_s, now.out);
        }
    }

    /// `PLND_ENABLED` = 1 with `PLND_TYPE` = 1 (MAVLink) lands on LANDING_TARGET.
    fn precland_params(&self) -> ArduPrecLandParams {
        ArduPrecLandParams {
            enabled: self.core.param("PLND_ENABLED", 0.0) == 1.0
                && self.core.param("PLND_TYPE", 0.0) == 1.0,
            xy_dist_max_m: self.core.param("PLND_XY_DIST_MAX", 2.5),
        }
    }

    pub fn boot(system_id: u8, params: AutopilotParams, now_s: f64) -> Self {
        let table = param_table(system_id, &params);
        let mut ap = Self {
            core: Core::boot(
                system_id,
                params,
                now_s,
                CopterMode::Stabilize,
                &IDENTITY,
                table,
            ),
            velocity_target_s: None,
            on_ground_since_s: now_s,
            spooling_takeoff: None,
            precland: ArduPrecLand::default(),
            guided: Box::default(),
        };
        // The boot values of the port-0 stream rates start their streams.
        for (group, _) in STREAM_GROUPS {
            ap.apply_stream_rate(group, now_s);
        }
        ap
    }

    /// Streams the members of `group` at the rate its `SR0_` parameter holds (0: off).
    fn apply_stream_rate(&mut self, group: &str, now_s: f64) {
        let rate_hz = self.core.param(&format!("SR0_{group}"), 0.0);
        let interval_s = (rate_hz > 0.0).then(|| 1.0 / rate_hz);
        for m in group_members(group) {
            self.core.streams.set(*m, interval_s, now_s);
        }
    }

    /// The climb rate the throttle stick asks for (m/s, up), as ArduCopter's
    /// `get_pilot_desired_climb_rate`: zero inside `THR_DZ` around mid-stick, proportional
    /// outside it, full `PILOT_SPEED_DN` at the stick's minimum.
    fn pilot_climb_rate_m_s(&self) -> f64 {
        // RC3 1100–1900 µs (its default RC3_MIN/MAX) onto the throttle's 0–1.
        let throttle = ((THROTTLE_NO_RC_US - 1100.0) / 800.0).clamp(0.0, 1.0);
        let dead_zone = self
            .core
            .param("THR_DZ", THROTTLE_DEAD_ZONE)
            .clamp(0.0, 400.0)
            / 500.0;
        let (up_m_s, down_m_s) = self.pilot_speeds_m_s();
        climb_rate_m_s(throttle, dead_zone, up_m_s, down_m_s)
    }

    fn is_for_me(&self, target_system: u8, target_component: u8) -> bool {
        common::addressed_to(self.core.system_id, target_system, target_component)
    }

    /// `DISARM_DELAY`; 0 disables the auto-disarm (ArduCopter motors.cpp).
    fn disarm_delay_s(&self) -> Option<f64> {
        let s = self.core.param("DISARM_DELAY", DISARM_DELAY_S);
        (s > 0.0).then_some(s)
    }

    /// REQUEST_DATA_STREAM: like ArduPilot, it sets the port's stream-rate parameters of the
    /// group (all groups for MAV_DATA_STREAM_ALL; stopping sets 0), and the streams follow them
    /// (GCS_Common.cpp `handle_request_data_stream`).
    fn request_data_stream(
        &mut self,
        stream: MavDataStream,
        rate_hz: f64,
        start: bool,
        now_s: f64,
    ) {
        let rate_hz = if start { rate_hz } else { 0.0 };
        for (group, id) in STREAM_GROUPS {
            let selected = match id {
                Some(id) => stream == MavDataStream::MAV_DATA_STREAM_ALL || stream == id,
                None => false,
            };
            if selected {
                self.core.param_table.set(&format!("SR0_{group}"), rate_hz);
                self.apply_stream_rate(group, now_s);
            }
        }
    }

    /// The GCS failsafe action for `FS_GCS_ENABLE` (ArduCopter/events.cpp
    /// `failsafe_gcs_on_event`): 1, 2 and 6 RTL; 3 SmartRTL, which falls back to RTL here
    /// (SmartRTL is not modelled); 4 SmartRTL-or-Land and 5 Land: Land; 7 Brake.
    fn gcs_failsafe_mode(action: i64) -> CopterMode {
        match action {
            4 | 5 => CopterMode::Land,
            7 => CopterMode::Brake,
            _ => CopterMode::Rtl,
        }
    }

    /// A GUIDED target (`SET_POSITION_TARGET_LOCAL_NED`).
    fn guided_target(
        &mut self,
        sp: &mavlink::dialects::common::SET_POSITION_TARGET_LOCAL_NED_DATA,
        v: &mut SimVehicle,
        now_s: f64,
    ) {
        if !self.is_for_me(sp.target_system, sp.target_component)
            || self.core.mode != CopterMode::Guided
        {
            return;
        }
        self.leave_takeoff(v);
        // `is_disarmed_or_landed()`: targets do nothing on the ground (take off first).
        if !self.core.armed || v.is_on_ground() {
            return;
        }
        let pose = common::pose(v, now_s);
        match ardupilot_target(sp, &pose) {
            ArduPilotTarget::Track {
                guidance,
                has_velocity,
            } => {
                v.set_guidance(guidance);
                self.velocity_target_s = has_velocity.then_some(now_s);
            }
            ArduPilotTarget::Stop(why) => {
                tracing::warn!(
                    system = self.core.system_id,
                    "guided target rejected: {why}"
                );
                v.set_guidance(Guidance::HoldAt(pose.position_m));
                self.velocity_target_s = None;
            }
        }
    }

    /// A guided target switches the sub-mode away from the take-off: a spooling take-off is
    /// dropped, and a landed copter idles.
    fn leave_takeoff(&mut self, v: &mut SimVehicle) {
        if self.spooling_takeoff.take().is_some() {
            tracing::info!(
                system = self.core.system_id,
                "guided target replaces the take-off"
            );
        }
        if v.is_on_ground() {
            v.set_guidance(Guidance::Idle);
        }
    }
}

impl Personality for ArduPilot {
    type Mode = CopterMode;
    core_accessors!(CopterMode);
    const IDENTITY: Identity = IDENTITY;
    const REARM: Rearm = Rearm::Accept;

    /// ArduPilot answers every refusal MAV_RESULT_FAILED.
    fn refusal(_: Refusal) -> MavResult {
        MavResult::MAV_RESULT_FAILED
    }

    /// System and component may each be 0 (broadcast); commands for others are ignored.
    fn recipient(&self, cmd: &Command) -> Recipient {
        if self.is_for_me(cmd.target_system, cmd.target_component) {
            Recipient::Me
        } else {
            Recipient::Other
        }
    }

    fn arming_denial(&self, v: &SimVehicle, now_s: f64) -> Option<&'static str> {
        if !v.has_position_estimate(now_s) {
            Some("PreArm: Need Position Estimate")
        } else if !self.core.mode.allows_arming() {
            Some("Arm: Mode not armable")
        } else {
            None
        }
    }

    fn mode_guidance(&mut self, mode: CopterMode, v: &SimVehicle, now_s: f64) -> Guidance {
        self.guided_on_mode(mode, v);
        self.velocity_target_s = None;
        self.spooling_takeoff = None;
        let here = common::here(v, now_s);
        if !self.core.armed || (v.is_on_ground() && mode != CopterMode::Land) {
            return Guidance::Idle;
        }
        match mode {
            CopterMode::Land => common::land_here(here),
            CopterMode::Rtl => self.core.return_guidance(here),
            // The horizontal position held, the throttle stick flown as a climb rate.
            CopterMode::Loiter | CopterMode::AltHold => Guidance::Track {
                axes: [
                    AxisTarget {
                        position_m: Some(here.x),
                        velocity_m_s: None,
                    },
                    AxisTarget {
                        position_m: Some(here.y),
                        velocity_m_s: None,
                    },
                    AxisTarget {
                        position_m: None,
                        velocity_m_s: Some(-self.pilot_climb_rate_m_s()),
                    },
                ],
                yaw: YawTarget::Hold,
            },
            _ => Guidance::HoldAt(here),
        }
    }

    fn mode_change_text(mode: CopterMode) -> String {
        format!("Mode {}", mode.name())
    }

    fn arming_text(armed: bool, _why: &str) -> String {
        if armed {
            "Arming motors"
        } else {
            "Disarming motors"
        }
        .to_owned()
    }

    /// Arming announces the new home (HOME_POSITION) at once.
    fn on_arming(&mut self, armed: bool, now_s: f64, out: &mut Outbox) {
        self.on_ground_since_s = now_s;
        if armed {
            out.push(self.core.home_position(now_s));
        } else {
            self.velocity_target_s = None;
            self.spooling_takeoff = None;
        }
    }

    fn request_custom_mode(&mut self, number: u32, now: &mut Now<'_>) -> MavResult {
        let Some(mode) = CopterMode::from_number(number) else {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                "Flight mode change failed",
            );
            return MavResult::MAV_RESULT_FAILED;
        };
        if mode.requires_position() && !now.v.has_position_estimate(now.t_s) {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!(
                    "Flight mode change failed: {} requires position",
                    mode.name()
                ),
            );
            return MavResult::MAV_RESULT_FAILED;
        }
        if !self.guided_mode_allowed(mode) {
            now.out.statustext(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("Flight mode change failed: {}", mode.name()),
            );
            return MavResult::MAV_RESULT_FAILED;
        }
        self.enter_mode(mode, now);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// param2 is the Copter mode number.
    fn commanded_custom_mode(p: &[f32; 7]) -> u32 {
        p[1] as u32
    }

    /// Only in GUIDED, armed and on the ground; param7 is the altitude above home (0 or NaN:
    /// the default).
    fn takeoff(&mut self, altitude_param: f32, now: &mut Now<'_>) -> MavResult {
        if self.core.mode != CopterMode::Guided
            || !self.core.armed
            || !now.v.is_on_ground()
            || self.spooling_takeoff.is_some()
        {
            return MavResult::MAV_RESULT_FAILED;
        }
        let altitude_m = finite(altitude_param)
            .filter(|a| *a > 0.0)
            .unwrap_or(self.core.params.takeoff_altitude_m);
        let here = common::here(now.v, now.t_s);
        let climb = Guidance::Climb {
            altitude_m,
            hold_ne_m: [here.x, here.y],
        };
        // Landed until the motors have spooled up and the throttle has slewed up (takeoff.cpp);
        // the climb starts in `failsafes`.
        self.velocity_target_s = None;
        let spool_up_s = self.core.param("MOT_SPOOL_TIME", SPOOL_UP_S).max(0.0);
        let slew_s = self.core.param("TKOFF_SLEW_TIME", TAKEOFF_SLEW_S).max(0.0);
        let landed_s = spool_up_s + slew_s + TAKEOFF_DETECT_S;
        self.spooling_takeoff = Some((now.t_s + landed_s, climb));
        now.v.set_guidance(Guidance::Idle);
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// ArduPilot: 0 → default (none streamed by default here), −1 → stop.
    fn stream_interval_s(_message_id: u32, interval_us: f32) -> Option<f64> {
        (interval_us > 0.0).then(|| f64::from(interval_us) * 1e-6)
    }

    fn on_message(&mut self, header: &MavHeader, msg: &MavMessage, now: &mut Now<'_>) {
        if self.guided_message(header, msg, now) {
            return;
        }
        match msg {
            MavMessage::LANDING_TARGET(t) => {
                let params = self.precland_params();
                self.precland.on_target(t, params, now.v, now.t_s, now.out);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => self.guided_target(sp, now.v, now.t_s),
            MavMessage::REQUEST_DATA_STREAM(r)
                if self.is_for_me(r.target_system, r.target_component) =>
            {
                self.request_data_stream(
                    r.req_stream_id,
                    f64::from(r.req_message_rate),
                    r.start_stop != 0,
                    now.t_s,
                );
            }
            _ => {}
        }
    }

    fn on_vehicle_event(&mut self, event: VehicleEvent, now: &mut Now<'_>) {
        match event {
            VehicleEvent::LiftOff => {}
            VehicleEvent::ClimbComplete => now
                .v
                .set_guidance(Guidance::HoldAt(common::here(now.v, now.t_s))),
            VehicleEvent::TouchDown => {
                self.on_ground_since_s = now.t_s;
                // Landed in GUIDED, or in LOITER/ALT_HOLD with the stick low: ground idle.
                if matches!(
                    self.core.mode,
                    CopterMode::Guided | CopterMode::Loiter | CopterMode::AltHold
                ) {
                    now.v.set_guidance(Guidance::Idle);
                }
            }
        }
    }

    /// GUID_TIMEOUT: velocity and acceleration targets zeroed; the copter stops. Also starts the
    /// climb of a take-off once its motors have spooled up.
    fn failsafes(&mut self, now: &mut Now<'_>) {
        if let Some((climb_at_s, climb)) = self.spooling_takeoff
            && now.t_s >= climb_at_s - 1e-9
        {
            self.spooling_takeoff = None;
            now.v.set_guidance(climb);
        }
        let guided_timeout_s = self.core.param("GUID_TIMEOUT", GUIDED_TIMEOUT_S);
        if let Some(t) = self.velocity_target_s
            && now.t_s - t > guided_timeout_s
        {
            tracing::info!(system = self.core.system_id, "GUID_TIMEOUT: stopping");
            now.v
                .set_guidance(Guidance::HoldAt(common::here(now.v, now.t_s)));
            self.velocity_target_s = None;
        }
        let gcs_action = self.core.param("FS_GCS_ENABLE", 0.0) as i64;
        let gcs_timeout_s = self.core.param("FS_GCS_TIMEOUT", GCS_FAILSAFE_TIMEOUT_S);
        if gcs_action != 0 && self.core.take_gcs_link_loss(now.t_s, gcs_timeout_s) {
            now.out
                .statustext(MavSeverity::MAV_SEVERITY_CRITICAL, "GCS Failsafe");
            if now.v.is_on_ground() {
                self.set_armed(false, now, "GCS failsafe");
            } else {
                self.enter_mode(Self::gcs_failsafe_mode(gcs_action), now);
            }
        }
    }

    /// Disarm after touching down in LAND/RTL, or after `DISARM_DELAY` landed with no take-off
    /// spooling up (motors.cpp `auto_disarm_check`).
    fn auto_disarm(&mut self, now: &mut Now<'_>) {
        if self.spooling_takeoff.is_some() {
            self.on_ground_since_s = now.t_s;
        }
        if let Some(landed) = self.core.landed_at_s
            && matches!(self.core.mode, CopterMode::Land | CopterMode::Rtl)
            && now.t_s - landed > LAND_DISARM_S
        {
            self.set_armed(false, now, "landing");
        } else if now.v.is_on_ground()
            && self
                .disarm_delay_s()
                .is_some_and(|delay| now.t_s - self.on_ground_since_s > delay)
        {
            self.set_armed(false, now, "disarm delay");
        }
        if !now.v.is_on_ground() {
            self.on_ground_since_s = now.t_s;
        }
    }

    fn extra_command(
        &mut self,
        header: &MavHeader,
        cmd: &Command,
        now: &mut Now<'_>,
    ) -> Option<MavResult> {
        self.guided_command(header, cmd, now)
    }

    fn behave(&mut self, now: &mut Now<'_>) {
        self.guided_behave(now);
        self.precision_land(now);
    }

    /// ArduPilot's GCS is whoever sends with system id `SYSID_MYGCS` (GCS_Common.cpp
    /// `handle_heartbeat`, `sysid_myggcs_seen`).
    fn is_gcs_heartbeat(&self, header: &MavHeader, _heartbeat: &HEARTBEAT_DATA) -> bool {
        f64::from(header.system_id) == self.core.param("SYSID_MYGCS", GCS_SYSTEM_ID)
    }

    /// A port-0 stream-rate parameter restarts its streams at the new rate.
    fn on_param_changed(&mut self, changed: &Changed, now: &mut Now<'_>) {
        if let Some(group) = changed.name.strip_prefix("SR0_") {
            self.apply_stream_rate(group, now.t_s);
        }
    }

    /// HOME_POSITION is answered even before there is a position estimate.
    fn requested_message(&self, message_id: u32, v: &SimVehicle, now_s: f64) -> Option<MavMessage> {
        if message_id == id::HOME_POSITION {
            Some(self.core.home_position(now_s))
        } else {
            self.message(message_id, v, now_s)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn copter_mode_numbers_match_arducopter() {
        assert_eq!(CopterMode::Guided as u32, 4);
        assert_eq!(CopterMode::Loiter as u32, 5);
        assert_eq!(CopterMode::Land as u32, 9);
        assert_eq!(CopterMode::Brake as u32, 17);
        assert_eq!(CopterMode::from_number(4), Some(CopterMode::Guided));
        assert_eq!(CopterMode::from_number(1), None);
        assert_eq!(CopterMode::from_number(3), Some(CopterMode::Auto));
        assert_eq!(CopterMode::from_number(17), Some(CopterMode::Brake));
        assert_eq!(CopterMode::AltHold.name(), "ALT_HOLD");
        assert_eq!(CopterMode::Guided.name(), "GUIDED");
        // Copter 4.6.0, official release.
        assert_eq!(IDENTITY.flight_sw_version, 0x0406_00FF);
    }
}

mod guided;

#[cfg(test)]
mod flight_tests;
